//! The headless trace: one JSON line per control tick and one per operator message (docs/HEADLESS.md).
//! Lines are formatted on the loop thread (a few microseconds) and written by a writer thread, so the
//! loop never touches the disk.

use crate::runtime::control::{TickObserver, TickView};
use crate::teleop::{ArmCommand, SensorRole, Side};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::thread::JoinHandle;

#[derive(Debug, Serialize)]
struct ArmLine {
    q: [f64; 6],
    gripper: f64,
    target: [f64; 3],
    ee: Option<[f64; 3]>,
    ik: &'static str,
    fails: u32,
    q_meas: Option<[f64; 6]>,
    gripper_meas: Option<f64>,
    fallback: bool,
    at_wall: bool,
    /// The joints the backend actually commanded this tick (`null`: refused or not sent).
    sent: Option<[f64; 6]>,
    /// max |q − q_meas| over the joints (rad, 0 when unmeasured).
    lead: f64,
    /// Held because the measured arm does not follow (against an obstacle).
    blocked: bool,
    /// At the sleep pose: the sticks do nothing until Home (only written when true).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    asleep: bool,
    /// Tracker mode: the clutch is engaged (the arm follows the hand).
    clutch: bool,
    /// The push along the approach axis (N; `null` without a fresh force source) and whether it is
    /// above `force.f_max`; the force limit's retreat along the approach axis (m).
    force: Option<f64>,
    force_limited: bool,
    retreat: f64,
}

#[derive(Debug, Serialize)]
struct Arms {
    left: ArmLine,
    right: ArmLine,
}

#[derive(Debug, Serialize)]
struct BaseLine {
    v: f64,
    w: f64,
    deadman: bool,
    v_meas: Option<f64>,
    w_meas: Option<f64>,
}

#[derive(Debug, Serialize)]
struct TickLine<'a> {
    tick: u64,
    t: f64,
    selected: &'static str,
    speed: f64,
    arms: Arms,
    base: BaseLine,
    input_stale: bool,
    recording: bool,
    /// The session's rhythm (`[recording]`): phase, seconds left, paused; absent when it is off.
    #[serde(skip_serializing_if = "Option::is_none")]
    rhythm: Option<crate::teleop::rhythm::RhythmStatus>,
    /// Contacts the simulator reports (`["left-right"]`, `[]` when none).
    contact: &'a [String],
    /// Surface distance between the two arms' capsules at the commanded joints (m).
    arm_distance: f64,
    /// The latched stop is active.
    stop: bool,
    /// What drives the arms: "pad" or "tracker".
    input: &'static str,
    /// Tracker mode: every configured sensor's health, by role.
    #[serde(skip_serializing_if = "Option::is_none")]
    sensors: Option<BTreeMap<&'static str, SensorLine>>,
    /// "arm" or "drive" (SPEC §6).
    mode: &'static str,
    /// Two arms from one pad: "none", "rigid" or "mirror" (docs/TELEOP.md).
    coupling: &'static str,
    /// Drive mode with tracker input: the gesture's command and whether it passed the persistence.
    #[serde(skip_serializing_if = "Option::is_none")]
    drive: Option<DriveLine>,
    /// A foot sensor's tap detector: the live score, the routine, detections so far.
    #[serde(skip_serializing_if = "Option::is_none")]
    tap: Option<TapLine>,
    /// `untether replay`: the episode, phase ("easein", "play", "rest"), the frame commanded.
    #[serde(skip_serializing_if = "Option::is_none")]
    replay: Option<crate::teleop::replay::ReplayStatus>,
    /// The label window after a saved take (`teleop::label`): awaiting the save, open (the episode,
    /// seconds left, the verdict so far) or closed (the last window's episode and verdict); absent
    /// without a dataset or with `[recording] label_window_s = 0`.
    #[serde(skip_serializing_if = "Option::is_none")]
    label: Option<LabelLine>,
    /// The task of the takes that follow: its text and its number in `[recording] tasks` (from 1,
    /// `null` when typed), of how many; absent without a task and a list.
    #[serde(skip_serializing_if = "Option::is_none")]
    task: Option<TaskLine<'a>>,
}

#[derive(Debug, Serialize)]
struct LabelLine {
    state: &'static str,
    episode: Option<u64>,
    left_s: Option<f64>,
    label: Option<&'static str>,
}

#[derive(Debug, Serialize)]
struct TaskLine<'a> {
    text: &'a str,
    number: Option<usize>,
    of: usize,
}

#[derive(Debug, Serialize)]
struct DriveLine {
    mapping: &'static str,
    v: f64,
    w: f64,
    zone: Option<crate::teleop::StencilZone>,
    active: bool,
}

#[derive(Debug, Serialize)]
struct TapLine {
    score: f64,
    routine: crate::teleop::TapRoutine,
    detections: u64,
    /// False while the foot sensor is unhealthy (or there is no template): nothing is detected.
    enabled: bool,
}

#[derive(Debug, Serialize)]
struct SensorLine {
    state: &'static str,
    /// Seconds since its latest sample (`null` when never heard).
    age: Option<f64>,
}

#[derive(Debug, Serialize)]
struct MessageLine<'a> {
    t: f64,
    message: &'a str,
    level: &'static str,
}

/// The tick line and the message lines of one tick, each without a trailing newline.
pub fn format_tick(v: &TickView) -> Vec<String> {
    let arm = |side: Side| {
        let i = side.index();
        let a = &v.status.arms[i];
        ArmLine {
            q: v.commands.arms[i].q,
            gripper: v.commands.arms[i].gripper,
            target: a.target,
            ee: v.ee_meas[i],
            ik: a.ik.name(),
            fails: a.consecutive_fails,
            q_meas: v.robot.arms[i].map(|s| s.q),
            gripper_meas: v.robot.arms[i].map(|s| s.gripper),
            fallback: a.fallback_active,
            at_wall: a.at_wall,
            sent: v.sent[i],
            lead: a.lead,
            blocked: a.blocked,
            asleep: a.asleep,
            clutch: a.clutch,
            force: a.force,
            force_limited: a.force_limited,
            retreat: a.retreat,
        }
    };
    let sensors = v.status.tracker.as_ref().map(|tr| {
        SensorRole::ALL
            .into_iter()
            .filter_map(|r| {
                tr.sensors.get(r).map(|s| {
                    (
                        r.name(),
                        SensorLine {
                            state: s.state.name(),
                            age: s.age.is_finite().then_some(s.age),
                        },
                    )
                })
            })
            .collect()
    });
    let line = TickLine {
        tick: v.tick,
        t: v.t,
        selected: v.status.selected.name(),
        speed: v.status.speed,
        arms: Arms {
            left: arm(Side::Left),
            right: arm(Side::Right),
        },
        base: BaseLine {
            v: v.commands.base.v,
            w: v.commands.base.w,
            deadman: v.status.base.deadman,
            v_meas: v.robot.base.map(|b| b.v),
            w_meas: v.robot.base.map(|b| b.w),
        },
        input_stale: v.status.input_stale,
        recording: v.status.recording,
        rhythm: v.status.rhythm,
        contact: v.contacts,
        arm_distance: v.status.arm_distance,
        stop: v.status.stop,
        input: v.status.input_mode.source(),
        sensors,
        mode: v.status.mode.name(),
        coupling: v.status.coupling.mode.name(),
        replay: v.status.replay,
        label: v.status.label.map(|l| LabelLine {
            state: l.state.name(),
            episode: l.episode,
            left_s: l.left_s,
            label: l.verdict.map(|v| match v {
                crate::teleop::TakeVerdict::Success => "success",
                crate::teleop::TakeVerdict::Failure => "failure",
                crate::teleop::TakeVerdict::Delete => "delete",
            }),
        }),
        task: v.status.task.as_ref().map(|t| TaskLine {
            text: &t.text,
            number: t.index.map(|i| i + 1),
            of: t.of,
        }),
        drive: v.status.drive.as_ref().map(|d| DriveLine {
            mapping: d.mapping.name(),
            v: d.v,
            w: d.w,
            zone: d.zone,
            active: d.active,
        }),
        tap: v
            .status
            .tracker
            .as_ref()
            .and_then(|t| t.sensors.tap)
            .map(|t| TapLine {
                score: t.score,
                routine: t.routine,
                detections: t.detections,
                enabled: t.enabled,
            }),
    };
    let mut out = Vec::with_capacity(1 + v.commands.messages.len());
    // Serialising plain numbers, strings and bools cannot fail; non-finite floats become null.
    out.push(serde_json::to_string(&line).unwrap_or_default());
    for m in &v.commands.messages {
        let level = match m.level {
            crate::teleop::Level::Info => "info",
            crate::teleop::Level::Warn => "warn",
            crate::teleop::Level::Error => "error",
        };
        out.push(
            serde_json::to_string(&MessageLine {
                t: v.t,
                message: &m.text,
                level,
            })
            .unwrap_or_default(),
        );
    }
    out
}

#[derive(Debug, Serialize)]
struct HeldArm {
    q: [f64; 6],
    gripper: f64,
}

#[derive(Debug, Serialize)]
struct HeldArms {
    left: Option<HeldArm>,
    right: Option<HeldArm>,
}

#[derive(Debug, Serialize)]
struct HoldLine {
    t: f64,
    hold: HeldArms,
}

/// The last line of every trace: what the exit hold commanded (`null` for an arm it could not hold).
pub fn format_hold(t: f64, held: &[Option<ArmCommand>; 2]) -> String {
    let arm = |i: usize| {
        held[i].map(|c| HeldArm {
            q: c.q,
            gripper: c.gripper,
        })
    };
    let line = HoldLine {
        t,
        hold: HeldArms {
            left: arm(0),
            right: arm(1),
        },
    };
    serde_json::to_string(&line).unwrap_or_default()
}

/// Writes the trace file from its own thread.
pub struct TraceWriter {
    tx: Option<crossbeam_channel::Sender<Vec<String>>>,
    thread: Option<JoinHandle<std::io::Result<()>>>,
    path: String,
}

impl TraceWriter {
    /// Creates (truncates) the file now, so an unwritable path fails before the session starts.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let file = std::fs::File::create(path)?;
        let (tx, rx) = crossbeam_channel::unbounded::<Vec<String>>();
        let thread = std::thread::Builder::new()
            .name("trace-writer".into())
            .spawn(move || {
                let mut w = std::io::BufWriter::new(file);
                for lines in rx {
                    for l in lines {
                        w.write_all(l.as_bytes())?;
                        w.write_all(b"\n")?;
                    }
                }
                w.flush()
            })?;
        Ok(TraceWriter {
            tx: Some(tx),
            thread: Some(thread),
            path: path.display().to_string(),
        })
    }
}

impl TickObserver for TraceWriter {
    fn on_tick(&mut self, tick: &TickView) {
        if let Some(tx) = &self.tx {
            // If the writer died its error is reported by `finish`.
            let _ = tx.send(format_tick(tick));
        }
    }

    fn on_hold(&mut self, t: f64, held: &[Option<ArmCommand>; 2]) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(vec![format_hold(t, held)]);
        }
    }

    fn finish(&mut self) -> Option<String> {
        self.tx = None;
        let t = self.thread.take()?;
        match t.join() {
            Ok(Ok(())) => None,
            Ok(Err(e)) => Some(format!("writing the trace {}: {e}", self.path)),
            Err(_) => Some(format!("the trace writer for {} crashed", self.path)),
        }
    }
}

impl Drop for TraceWriter {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}
