//! The raw input log of a recording session: what the core saw each tick, so a take can be re-run
//! through the core later (`untether resim`). One JSON-lines file per session in the dataset's state
//! folder (`.untether/inputs/`, which the lerobot loader never reads): a header (the session's effective
//! teleop config, robot, clock, task), then one line per control tick with its loop time, the merged
//! input snapshot when it changed since the previous line, the simulator faults and script wrenches
//! of the tick, and whether the runtime took the core out of recording (a refused or ended take).
//! Floats are written with serde_json's shortest round-trip form, so a replay reads back exactly what
//! the session had. The loop only sends to an unbounded channel; a thread writes and flushes.

use crate::input::script::SimFault;
use crate::teleop::config::TrackerMapping;
use crate::teleop::{ArmCalibration, InputSnapshot, StencilPoints, WrenchReading};
use crossbeam_channel::{unbounded, Receiver, RecvTimeoutError, Sender};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Duration;

/// The log format's version (the header's `untether_input_log`).
pub const FORMAT: u32 = 1;
/// Folder of the logs inside the dataset's state folder.
pub use crate::dataset::sidecar::INPUTS_DIR;

/// The first line of a log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogHeader {
    pub untether_input_log: u32,
    /// untether's version that wrote it.
    pub version: String,
    /// `sim` or `ros2`: the robot the session drove (a replay runs on the simulator either way).
    pub robot: String,
    /// `sim` (simulated clock: exact times) or `wall`.
    pub clock: String,
    /// `pad` or `tracker`.
    pub input_mode: String,
    /// The session's effective teleop config, as TOML.
    pub teleop_config: String,
    /// The arm description file's text when the session was given one (`None`: the built-in vx300s).
    #[serde(default)]
    pub robot_description: Option<String>,
    /// The task when the session started.
    #[serde(default)]
    pub task: String,
    /// Tracker input: the mapping and the operator's calibrations and stencil when the session started
    /// (the core's pose mapping starts from them; a replay needs the same).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker: Option<TrackerStart>,
}

/// What a tracker session's core started with besides the config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackerStart {
    pub mapping: TrackerMapping,
    pub calibration: [Option<ArmCalibration>; 2],
    pub stencil: Option<StencilPoints>,
    /// The operator's tested tap template the session started with (its JSON lines), for a re-run's
    /// foot-tap detector.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tap_template: Option<String>,
}

/// One control tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct LogTick {
    /// Tick number (from 0) and loop time (s).
    pub k: u64,
    pub t: f64,
    /// The merged input the core saw, when it differs from the previous line's (its stamp aside).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<InputSnapshot>,
    /// The input's stamp when it is not the tick's own time `t` (a live device stamps every tick)...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub s: Option<f64>,
    /// ...or when it has none (no device vouches: lost).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub no_stamp: bool,
    /// Simulator faults injected after this tick's step.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<SimFault>,
    /// Script wrench samples of this tick, per arm (only when a script plays them).
    #[serde(default, skip_serializing_if = "no_wrench")]
    pub wrench: [Option<WrenchReading>; 2],
    /// The runtime took the core out of recording this tick (a take refused or ended by the recorder).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub rec_off: bool,
    /// The recorder's word on the takes that ended, taken up this tick: the episode saved, or `null`
    /// (not saved). It opens the label window, which decides what the pad's label buttons do.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub answers: Vec<Option<u64>>,
    /// Tracker input: every sample and tap command that reached the tracker source since the last
    /// tick, and the time its snapshot was judged at (`input::tracker::BankLog`): a re-run judges the
    /// sensors' health and the foot taps again from them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensors: Option<crate::input::tracker::BankLog>,
    /// A task set in the console (its editor) and taken up this tick.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
}

fn no_wrench(w: &[Option<WrenchReading>; 2]) -> bool {
    w[0].is_none() && w[1].is_none()
}

/// The writing end: the loop's sender and the writer thread.
pub struct InputLogWriter {
    pub path: PathBuf,
    tx: Option<Sender<LogTick>>,
    thread: Option<JoinHandle<Result<(), String>>>,
}

impl InputLogWriter {
    /// Create `path` (and its folder), write the header, start the writer thread.
    pub fn create(path: &Path, header: &LogHeader) -> std::io::Result<InputLogWriter> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
        serde_json::to_writer(&mut f, header)?;
        f.write_all(b"\n")?;
        f.flush()?;
        let (tx, rx) = unbounded();
        let thread = std::thread::Builder::new()
            .name("untether-inputlog".into())
            .spawn(move || write_lines(f, rx))?;
        Ok(InputLogWriter {
            path: path.to_path_buf(),
            tx: Some(tx),
            thread: Some(thread),
        })
    }

    /// The loop's end of the channel (never blocks).
    pub fn sender(&self) -> Option<Sender<LogTick>> {
        self.tx.clone()
    }

    /// Close the channel (every sender must be gone for the thread to end) and wait for the last write.
    pub fn finish(mut self) -> Result<(), String> {
        self.tx.take();
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err("the input log writer panicked".into()),
            None => Ok(()),
        }
    }
}

fn write_lines(
    mut f: std::io::BufWriter<std::fs::File>,
    rx: Receiver<LogTick>,
) -> Result<(), String> {
    let mut failed: Option<String> = None;
    loop {
        match rx.recv_timeout(Duration::from_secs(1)) {
            Ok(line) => {
                if failed.is_none() {
                    let r = serde_json::to_writer(&mut f, &line)
                        .map_err(|e| e.to_string())
                        .and_then(|_| f.write_all(b"\n").map_err(|e| e.to_string()));
                    if let Err(e) = r {
                        failed = Some(e);
                    }
                }
            }
            // A second without a tick (or a slow one): what is there reaches the disk.
            Err(RecvTimeoutError::Timeout) => {
                let _ = f.flush();
            }
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    let r = f
        .flush()
        .and_then(|_| f.get_ref().sync_all())
        .map_err(|e| e.to_string());
    match failed {
        Some(e) => Err(e),
        None => r,
    }
}

/// What the loop keeps to write only changed inputs.
#[derive(Debug, Default)]
pub struct LogState {
    last: Option<InputSnapshot>,
}

impl LogState {
    /// This tick's line: the input only when it changed. `events` carries the tick's faults, wrenches,
    /// `rec_off` and answers; its time, input and stamp are filled in here.
    pub fn line(&mut self, k: u64, t: f64, input: &InputSnapshot, events: LogTick) -> LogTick {
        // The stamp moves every tick: it is written apart, and only when it is not `t` itself.
        let bare = InputSnapshot {
            stamp: None,
            ..input.clone()
        };
        let changed = self.last.as_ref() != Some(&bare);
        let (s, no_stamp) = match input.stamp {
            Some(x) if x.to_bits() == t.to_bits() => (None, false),
            Some(x) => (Some(x), false),
            None => (None, true),
        };
        LogTick {
            k,
            t,
            input: changed.then(|| {
                self.last = Some(bare.clone());
                bare
            }),
            s,
            no_stamp,
            ..events
        }
    }
}

/// A log read back: the header and every tick, each with its full input (carried forward).
#[derive(Debug, Clone)]
pub struct InputLog {
    pub header: LogHeader,
    /// Indexed by tick number.
    pub ticks: Vec<LogTick>,
}

/// Read a log; errors name the file and the line.
pub fn read_log(path: &Path) -> Result<InputLog, String> {
    let f = std::fs::File::open(path)
        .map_err(|e| format!("cannot open the input log {}: {e}", path.display()))?;
    let mut lines = std::io::BufReader::new(f).lines();
    let bad = |n: usize, e: &dyn std::fmt::Display| format!("{} line {n}: {e}", path.display());
    let head = lines
        .next()
        .ok_or_else(|| format!("{} is empty: not an input log", path.display()))?
        .map_err(|e| bad(1, &e))?;
    let header: LogHeader = serde_json::from_str(&head).map_err(|e| bad(1, &e))?;
    if header.untether_input_log != FORMAT {
        return Err(format!(
            "{}: input log format {} (this untether reads {FORMAT}); use the untether version that wrote it ({})",
            path.display(),
            header.untether_input_log,
            header.version
        ));
    }
    let mut ticks: Vec<LogTick> = Vec::new();
    let mut input = InputSnapshot::default();
    for (i, line) in lines.enumerate() {
        let n = i + 2;
        let Ok(line) = line else {
            // A crash can cut the last line: everything before it stands.
            break;
        };
        let mut tick: LogTick = match serde_json::from_str(&line) {
            Ok(t) => t,
            // The session was killed mid-line: the log ends with the previous tick.
            Err(_) if line.trim().is_empty() || !line.ends_with('}') => break,
            Err(e) => return Err(bad(n, &e)),
        };
        if tick.k != ticks.len() as u64 {
            return Err(bad(
                n,
                &format!("tick {} where tick {} was expected", tick.k, ticks.len()),
            ));
        }
        if let Some(i) = &tick.input {
            input = i.clone();
        }
        let stamp = if tick.no_stamp {
            None
        } else {
            Some(tick.s.unwrap_or(tick.t))
        };
        tick.input = Some(InputSnapshot {
            stamp,
            ..input.clone()
        });
        ticks.push(tick);
    }
    Ok(InputLog { header, ticks })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::{Axis, Button, CoreAction};

    #[test]
    fn a_log_reads_back_exactly_what_was_written_with_unchanged_inputs_carried() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("inputs/s.jsonl");
        let header = LogHeader {
            untether_input_log: FORMAT,
            version: "test".into(),
            robot: "sim".into(),
            clock: "wall".into(),
            input_mode: "pad".into(),
            teleop_config: "rate_hz = 50.0\n".into(),
            robot_description: None,
            task: "pick".into(),
            tracker: None,
        };
        let w = InputLogWriter::create(&path, &header).unwrap();
        let tx = w.sender().unwrap();
        let mut st = LogState::default();
        let mut a = InputSnapshot {
            stamp: Some(0.0),
            ..Default::default()
        };
        let mut written = Vec::new();
        for k in 0..20u64 {
            // Awkward floats: the wall clock's times and stick values must survive the round trip.
            let t = k as f64 * 0.020_000_137 + 1e-9 / 3.0;
            // A stamp of its own, the tick's time, and none.
            a.stamp = match k {
                0..=4 => Some(0.0),
                15 => None,
                _ => Some(t),
            };
            if k == 5 {
                a.pad.axes[Axis::LeftY.index()] = 0.1 + 0.2;
                a.pad.buttons.set(Button::Circle, true);
            }
            if k == 6 {
                a.actions = vec![CoreAction::SpeedUp];
            }
            if k == 7 {
                a.actions.clear();
            }
            let faults = if k == 9 {
                vec![SimFault::Grasp {
                    side: crate::teleop::Side::Left,
                    width: 1.0 / 3.0,
                }]
            } else {
                vec![]
            };
            let answers = if k == 13 { vec![Some(4), None] } else { vec![] };
            let events = LogTick {
                faults,
                rec_off: k == 12,
                answers,
                ..Default::default()
            };
            tx.send(st.line(k, t, &a, events)).unwrap();
            written.push((t, a.clone()));
        }
        drop(tx);
        w.finish().unwrap();
        let log = read_log(&path).unwrap();
        assert_eq!(log.header, header);
        assert_eq!(log.ticks.len(), 20);
        for (k, (t, a)) in written.iter().enumerate() {
            let l = &log.ticks[k];
            assert_eq!(l.t.to_bits(), t.to_bits(), "tick {k}");
            assert_eq!(l.input.as_ref(), Some(a), "tick {k}");
        }
        assert_eq!(log.ticks[9].faults.len(), 1);
        assert!(log.ticks[12].rec_off && !log.ticks[11].rec_off);
        assert_eq!(log.ticks[13].answers, vec![Some(4), None]);
        // Only changes are written: 20 ticks, 4 inputs (0, 5, 6, 7).
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.matches("\"input\"").count(), 4, "{text}");
    }

    #[test]
    fn a_cut_last_line_ends_the_log_and_a_gap_is_an_error_naming_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("l.jsonl");
        let head = format!(
            "{{\"untether_input_log\":{FORMAT},\"version\":\"x\",\"robot\":\"sim\",\"clock\":\"sim\",\"input_mode\":\"pad\",\"teleop_config\":\"\"}}"
        );
        std::fs::write(
            &p,
            format!("{head}\n{{\"k\":0,\"t\":0.0}}\n{{\"k\":1,\"t\":0.02}}\n{{\"k\":2,\"t\":0.0"),
        )
        .unwrap();
        let log = read_log(&p).unwrap();
        assert_eq!(log.ticks.len(), 2);
        std::fs::write(
            &p,
            format!("{head}\n{{\"k\":0,\"t\":0.0}}\n{{\"k\":2,\"t\":0.04}}\n"),
        )
        .unwrap();
        let e = read_log(&p).unwrap_err();
        assert!(
            e.contains("line 3") && e.contains("tick 2 where tick 1"),
            "{e}"
        );
        std::fs::write(&p, "{\"untether_input_log\":99,\"version\":\"9\",\"robot\":\"sim\",\"clock\":\"sim\",\"input_mode\":\"pad\",\"teleop_config\":\"\"}\n").unwrap();
        let e = read_log(&p).unwrap_err();
        assert!(e.contains("format 99"), "{e}");
    }
}
