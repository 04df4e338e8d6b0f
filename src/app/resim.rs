//! `untether resim DIR --episode N`: a recorded take re-run through the same control loop and core on the
//! simulator, from its session's raw input log (`runtime::inputlog`, referenced by the episode's notes).
//! The replay plays the session from its first tick (the core's state at the take's start depends on
//! everything before it) with the logged loop times and inputs, the simulator faults and script wrenches,
//! and the recorder's refusals; it captures what the loop would have recorded and compares its `action`
//! with the episode's, frame by frame. With nothing changed a simulator take is reproduced bit for bit;
//! with `--teleop-config` (layered over the session's own config) it says how the commanded joints differ:
//! "what would the new limits have done here?".

use crate::cli::ResimArgs;
use crate::dataset::read::Dataset;
use crate::dataset::sidecar::{InputRef, Sidecar};
use crate::input::gesture::{TapConfig, TapTemplate};
use crate::input::script::SimFault;
use crate::input::tracker::{FootTap, HealthConfig, TrackerBank};
use crate::input::{DeviceState, DeviceStatus, InputDevice};
use crate::kinematics::ArmModel;
use crate::robot::sim::{SimParams, SimRobot};
use crate::robot::CameraMode;
use crate::runtime::inputlog::{read_log, InputLog, LogTick};
use crate::runtime::trace::format_tick;
use crate::runtime::{
    Clock, ExitReason, RecorderCommand, RecorderNotice, RecorderSink, RecordingSnapshot,
    RuntimeParts, TakeOutcome, TickObserver, TickView,
};
use crate::teleop::config::TrackerMapping;
use crate::teleop::{
    InputMode, InputSnapshot, Level, SensorRole, TeleopConfig, TrackerSnapshot, WrenchReading,
};
use anyhow::Context;
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// The logged loop times, one per tick; the replay ends after the last one.
struct ReplayClock {
    times: Arc<Vec<f64>>,
    at: Option<usize>,
}

impl Clock for ReplayClock {
    fn now(&self) -> f64 {
        self.times[self.at.unwrap_or(0).min(self.times.len() - 1)]
    }
    fn sleep_until(&mut self, _t: f64) {
        self.at = Some(self.at.map_or(0, |i| (i + 1).min(self.times.len() - 1)));
    }
    fn is_wall(&self) -> bool {
        false
    }
}

/// Plays the logged input of each tick (found by its loop time, whatever order the loop asks in).
struct ReplayDevice {
    log: Arc<InputLog>,
    times: Arc<Vec<f64>>,
    last: usize,
    remap: Option<crate::keymap::pad::PadRemap>,
    served: Option<usize>,
    faults_taken: Option<usize>,
    /// Tracker input with the raw samples logged: a bank with the session's roles and the re-run's
    /// `[tracker]` thresholds judges them again each tick; `tap` is the foot-tap detector it sets up
    /// where the session did (the re-run's `[gesture]`, the session's starting template).
    rejudge: Option<Rejudge>,
}

struct Rejudge {
    bank: TrackerBank,
    tap: Option<(TapConfig, Option<TapTemplate>)>,
    /// The tick last played into the bank, and its snapshot (a tick asked for again is not replayed).
    played: Option<(usize, TrackerSnapshot)>,
    /// Ticks whose judged readings differ from the session's.
    differ: Arc<AtomicU64>,
}

impl ReplayDevice {
    fn tick_at(&self, now: f64) -> Option<&LogTick> {
        let i = self.times.partition_point(|&t| t < now);
        self.log.ticks.get(i).filter(|l| l.t == now)
    }
}

impl InputDevice for ReplayDevice {
    fn snapshot(&mut self, now: f64) -> InputSnapshot {
        let Some(line) = self.tick_at(now) else {
            return InputSnapshot::default();
        };
        let (k, mut input) = (line.k as usize, line.input.clone().unwrap_or_default());
        let raw = line.sensors.clone();
        self.served = Some(k);
        if let Some(r) = &self.remap {
            input.pad = r.apply(&input.pad);
        }
        if let (Some(j), Some(raw)) = (self.rejudge.as_mut(), raw.as_ref()) {
            let snap = match &j.played {
                Some((at, snap)) if *at == k => *snap,
                _ => {
                    let snap = j.bank.replay(raw, j.tap.as_ref());
                    if input.tracker != Some(snap) {
                        j.differ.fetch_add(1, Ordering::Relaxed);
                    }
                    j.played = Some((k, snap));
                    snap
                }
            };
            input.tracker = Some(snap);
        }
        input
    }
    fn take_tap_template(&mut self) -> Option<TapTemplate> {
        self.rejudge.as_mut()?.bank.take_tap_template()
    }
    fn status(&self) -> DeviceStatus {
        DeviceStatus {
            name: "input log".into(),
            state: DeviceState::Connected,
            detail: "resim".into(),
        }
    }
    fn ended(&self) -> bool {
        self.served.is_some_and(|k| k >= self.last)
    }
    fn take_faults(&mut self) -> Vec<SimFault> {
        let Some(k) = self.served else {
            return Vec::new();
        };
        if self.faults_taken == Some(k) {
            return Vec::new();
        }
        self.faults_taken = Some(k);
        self.log.ticks[k].faults.clone()
    }
    fn wrench(&self, now: f64) -> [Option<WrenchReading>; 2] {
        self.tick_at(now).map_or([None, None], |l| l.wrench)
    }
}

/// Stands in for the session's recorder: captures each frame's action by tick, and ends a take where
/// the session's runtime did (a refused start, a full disk).
#[derive(Clone, Default)]
struct Capture(Arc<Mutex<BTreeMap<u64, [f32; 14]>>>);

struct ReplayRecorder {
    capture: Capture,
    rec_off: BTreeSet<u64>,
    /// The recorder's answers on ended takes, by the tick the session's loop took them up: they open
    /// the label window again where it opened (what the pad's label buttons mean depends on it).
    answers: BTreeMap<u64, Vec<Option<u64>>>,
    calls: u64,
    starts: u64,
}

impl RecorderSink for ReplayRecorder {
    fn send(&mut self, cmd: RecorderCommand) {
        match cmd {
            RecorderCommand::Start { .. } => self.starts += 1,
            RecorderCommand::Frame(rec) => {
                if let Ok(mut c) = self.capture.0.lock() {
                    c.insert(rec.tick, rec.action);
                }
            }
            _ => {}
        }
    }
    fn snapshot(&self) -> RecordingSnapshot {
        RecordingSnapshot::default()
    }
    fn take_notices(&mut self) -> Vec<RecorderNotice> {
        // Called once per tick, after the tick's effects: this is tick `calls`.
        let k = self.calls;
        self.calls += 1;
        let mut out = Vec::new();
        if self.rec_off.contains(&k) {
            out.push(RecorderNotice {
                level: Level::Info,
                text: "the recorded session's runtime ended the take here".into(),
                ended_take: Some(self.starts),
                outcome: None,
            });
        }
        for a in self.answers.get(&k).into_iter().flatten() {
            out.push(RecorderNotice {
                level: Level::Info,
                text: String::new(),
                ended_take: None,
                outcome: Some(match a {
                    Some(episode) => TakeOutcome::Saved { episode: *episode },
                    None => TakeOutcome::NotSaved,
                }),
            });
        }
        out
    }
}

/// Writes the tick lines of the episode's frames only (the headless trace format).
struct FrameTrace {
    ticks: BTreeSet<u64>,
    out: std::io::BufWriter<std::fs::File>,
    error: Option<String>,
}

impl TickObserver for FrameTrace {
    fn on_tick(&mut self, tick: &TickView) {
        if self.error.is_some() || !self.ticks.contains(&tick.tick) {
            return;
        }
        if let Some(line) = format_tick(tick).into_iter().next() {
            if let Err(e) = writeln!(self.out, "{line}") {
                self.error = Some(e.to_string());
            }
        }
    }
    fn finish(&mut self) -> Option<String> {
        if let Err(e) = self.out.flush() {
            self.error.get_or_insert(e.to_string());
        }
        self.error.clone()
    }
}

/// How the re-run's commands compare with the recorded ones.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Comparison {
    pub episode: u64,
    pub frames: usize,
    /// Frames whose 14 action values are bit-identical to the recorded ones.
    pub identical: usize,
    /// Frames the re-run did not record (its take started later or ended earlier).
    pub missing: usize,
    /// The first frame that differs, and its time in the episode (s).
    pub first_diff: Option<(usize, f64)>,
    /// Largest |difference| per action dimension (rad for joints, 0..1 for grippers).
    pub max_abs: Vec<(String, f64)>,
    /// The largest difference: dimension, value, frame.
    pub worst: Option<(String, f64, usize)>,
}

impl Comparison {
    pub fn exact(&self) -> bool {
        self.missing == 0 && self.identical == self.frames
    }
}

fn compare(
    episode: u64,
    fps: f64,
    names: &[String],
    recorded: &crate::dataset::read::EpisodeSeries,
    ticks: &[u64],
    captured: &BTreeMap<u64, [f32; 14]>,
) -> anyhow::Result<Comparison> {
    let action = recorded
        .column("action")
        .with_context(|| format!("episode {episode} has no action column"))?;
    if action.dim != 14 {
        anyhow::bail!(
            "episode {episode}'s action has {} values per frame; resim compares untether's 14 (two arms of 6 joints and a gripper)",
            action.dim
        );
    }
    let mut c = Comparison {
        episode,
        frames: action.len(),
        identical: 0,
        missing: 0,
        first_diff: None,
        max_abs: names.iter().map(|n| (n.clone(), 0.0)).collect(),
        worst: None,
    };
    for (i, k) in ticks.iter().enumerate().take(action.len()) {
        let rec = action.row(i);
        let Some(got) = captured.get(k) else {
            c.missing += 1;
            c.first_diff.get_or_insert((i, i as f64 / fps));
            continue;
        };
        if rec.iter().zip(got).all(|(a, b)| a.to_bits() == b.to_bits()) {
            c.identical += 1;
            continue;
        }
        c.first_diff.get_or_insert((i, i as f64 / fps));
        for (j, (a, b)) in rec.iter().zip(got).enumerate() {
            let d = (*a as f64 - *b as f64).abs();
            if d > c.max_abs[j].1 {
                c.max_abs[j].1 = d;
            }
            if c.worst.as_ref().is_none_or(|w| d > w.1) && d > 0.0 {
                c.worst = Some((c.max_abs[j].0.clone(), d, i));
            }
        }
    }
    Ok(c)
}

pub fn run(args: ResimArgs) -> anyhow::Result<i32> {
    let ds = Dataset::open(&args.dir)
        .with_context(|| format!("cannot open the dataset {}", args.dir.display()))?;
    let Some(ep) = ds
        .episodes
        .iter()
        .find(|e| e.episode_index == args.episode)
        .cloned()
    else {
        anyhow::bail!(
            "{}: no episode {} (the dataset has {} episodes)",
            args.dir.display(),
            args.episode,
            ds.episodes.len()
        );
    };
    let sidecar = Sidecar::load(&args.dir)?;
    let Some(input) = sidecar
        .episodes
        .get(&args.episode)
        .and_then(|n| n.input.clone())
    else {
        anyhow::bail!(
            "episode {} of {} has no input log: it was recorded by another tool or before untether logged \
             the operator's input (its notes in .untether/ name none)",
            args.episode,
            args.dir.display()
        );
    };
    let log_path = input.path(&args.dir);
    if input.log.contains('/') || input.log.contains("..") {
        anyhow::bail!(
            "episode {}: input log name {:?} is not a file name",
            args.episode,
            input.log
        );
    }
    let log = read_log(&log_path).map_err(anyhow::Error::msg)?;
    let ticks = input.frame_ticks();
    let Some(&last) = ticks.last() else {
        anyhow::bail!(
            "episode {}: its input reference lists no ticks",
            args.episode
        );
    };
    if last as usize >= log.ticks.len() {
        anyhow::bail!(
            "{} ends at tick {} before episode {}'s last frame (tick {last}): the session ended without \
             flushing its input log; the take cannot be re-run",
            log_path.display(),
            log.ticks.len().saturating_sub(1),
            args.episode
        );
    }
    let tracker_input = match log.header.input_mode.as_str() {
        "pad" => false,
        "tracker" => true,
        other => anyhow::bail!(
            "{}: input mode {other:?} in the log's header: resim re-runs \"pad\" and \"tracker\" sessions",
            log_path.display()
        ),
    };
    if tracker_input && args.script_out.is_some() {
        anyhow::bail!(
            "--script-out writes the pad's part of a session only, and episode {} was recorded with tracker input: its sensors are logged as the core read them each tick, not as the script's sensor lines (leave out --script-out; --trace writes the re-run)",
            args.episode
        );
    }
    // The session's config, with the user's file over it.
    let session_cfg = format!("<the teleop config in {}>", log_path.display());
    let cfg: TeleopConfig = match &args.teleop_config {
        Some(p) => {
            let text = crate::config::read_file(p)?;
            crate::config::parse_toml_over(
                &log.header.teleop_config,
                &text,
                &p.display().to_string(),
            )?
        }
        None => TeleopConfig::from_toml(&log.header.teleop_config, &session_cfg)?,
    };
    // Tracker input: the session's mapping (a --mapping flag wins over the config there, so the log
    // says which), unless the new config changes it; the operator's calibrations and stencil as loaded.
    let input_mode = if tracker_input {
        let logged = TeleopConfig::from_toml(&log.header.teleop_config, &session_cfg)?;
        let mapping = match &log.header.tracker {
            Some(t) if cfg.tracker.mapping == logged.tracker.mapping => t.mapping,
            _ => cfg.tracker.mapping,
        };
        InputMode::Tracker(mapping)
    } else {
        InputMode::Pad
    };
    let arm = match &log.header.robot_description {
        Some(text) => ArmModel::from_toml(text, &session_cfg)?,
        None => ArmModel::vx300s(),
    };
    let remap = match &args.keymap {
        Some(p) => {
            let k = crate::keymap::load_keymap(Some(p), None)?;
            crate::keymap::pad::PadRemap::from_keymap(&k.value, &cfg.input)
        }
        None => None,
    };
    if let Some(p) = &args.script_out {
        // Through the tick after the last frame (the one whose input stopped the take), if logged.
        let script = script_of(&log, (last + 1).min(log.ticks.len() as u64 - 1));
        std::fs::write(p, script).with_context(|| format!("cannot write {}", p.display()))?;
    }
    // The whole session up to the take's last frame.
    let log = Arc::new(InputLog {
        header: log.header,
        ticks: log.ticks[..=last as usize].to_vec(),
    });
    let times: Arc<Vec<f64>> = Arc::new(log.ticks.iter().map(|l| l.t).collect());
    let capture = Capture::default();
    let mut parts = RuntimeParts::new(
        Box::new(SimRobot::with_params(
            arm.clone(),
            CameraMode::Off,
            SimParams::from_config(&cfg),
        )),
        cfg.clone(),
        arm,
    );
    parts.input_mode = input_mode;
    if let Some(t) = &log.header.tracker {
        parts.calibration = t.calibration;
        parts.stencil = t.stencil;
    }
    parts.clock = Box::new(ReplayClock {
        times: times.clone(),
        at: None,
    });
    // The raw samples, when the session logged them (older logs hold only the judged readings).
    let differ = Arc::new(AtomicU64::new(0));
    let rejudge = (tracker_input && log.ticks.iter().any(|l| l.sensors.is_some()))
        .then(|| -> anyhow::Result<Rejudge> {
            let roles: Vec<SensorRole> = log
                .ticks
                .first()
                .and_then(|l| l.input.as_ref())
                .and_then(|i| i.tracker.as_ref())
                .map(|t| {
                    SensorRole::ALL
                        .into_iter()
                        .filter(|r| t.sensors[r.index()].is_some())
                        .collect()
                })
                .unwrap_or_default();
            let tap_cfg = FootTap::config(&cfg.gesture);
            let template = match log
                .header
                .tracker
                .as_ref()
                .and_then(|t| t.tap_template.as_ref())
            {
                Some(text) => Some(
                    TapTemplate::from_json_lines(
                        text,
                        &format!("<the tap template in {}>", log_path.display()),
                        &tap_cfg,
                    )
                    .map_err(|e| anyhow::anyhow!("{e}"))?,
                ),
                None => None,
            };
            Ok(Rejudge {
                bank: TrackerBank::new(&roles, HealthConfig::from_config(&cfg.tracker)),
                tap: Some((tap_cfg, template)),
                played: None,
                differ: differ.clone(),
            })
        })
        .transpose()?;
    let rejudged = rejudge.is_some();
    parts.devices.push(Box::new(ReplayDevice {
        log: log.clone(),
        times,
        last: last as usize,
        remap,
        served: None,
        faults_taken: None,
        rejudge,
    }));
    parts.recorder = Some(Box::new(ReplayRecorder {
        capture: capture.clone(),
        rec_off: log
            .ticks
            .iter()
            .filter(|l| l.rec_off)
            .map(|l| l.k)
            .collect(),
        answers: log
            .ticks
            .iter()
            .filter(|l| !l.answers.is_empty())
            .map(|l| (l.k, l.answers.clone()))
            .collect(),
        calls: 0,
        starts: 0,
    }));
    parts.tasks_at = log
        .ticks
        .iter()
        .filter_map(|l| l.task.clone().map(|t| (l.k, t)))
        .collect();
    parts.task = if log.header.task.is_empty() {
        "resim".into()
    } else {
        log.header.task.clone()
    };
    if let Some(p) = &args.trace {
        let f = std::fs::File::create(p)
            .with_context(|| format!("cannot create the trace file {}", p.display()))?;
        parts.observer = Some(Box::new(FrameTrace {
            ticks: ticks.iter().copied().collect(),
            out: std::io::BufWriter::new(f),
            error: None,
        }));
    }
    let handle = crate::runtime::spawn(parts)?;
    let exit = handle.join();
    if let ExitReason::Panicked(p) = &exit.reason {
        anyhow::bail!("the re-run's control loop panicked: {p}");
    }
    if let Some(e) = exit.observer_error {
        anyhow::bail!(e);
    }
    let recorded = ds
        .load_episode(&ep)
        .with_context(|| format!("cannot read episode {}", args.episode))?;
    let names = action_names(&ds);
    let captured = capture.0.lock().map(|c| c.clone()).unwrap_or_default();
    let c = compare(args.episode, ds.fps, &names, &recorded, &ticks, &captured)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&c)?);
    } else {
        print_report(&c, &input, &log.header.robot, args.teleop_config.is_some());
        if let InputMode::Tracker(m) = input_mode {
            let mapping = match m {
                TrackerMapping::Reference => "reference",
                TrackerMapping::Human => "human",
            };
            if rejudged {
                let n = differ.load(Ordering::Relaxed);
                println!(
                    "  tracker input ({mapping} mapping): the session's raw sensor samples and tap commands were judged again with this config's [tracker] health thresholds and [gesture]; {}",
                    if n == 0 {
                        "every tick's readings are the session's".to_string()
                    } else {
                        format!("the readings of {n} ticks differ from the session's")
                    }
                );
            } else {
                println!(
                    "  tracker input ({mapping} mapping): each tick's sensor readings as the session's tracker source judged them (pose, age, health) drive the core again; this log has no raw samples (an older session), so [tracker] health thresholds and [gesture] are not re-judged"
                );
            }
        }
    }
    Ok(if args.expect_exact && !c.exact() {
        1
    } else {
        0
    })
}

/// The action's dimension names (info.json `names`), else `action[i]`.
fn action_names(ds: &Dataset) -> Vec<String> {
    let names = ds
        .info
        .features
        .get("action")
        .map(|f| f.dim_names())
        .unwrap_or_default();
    (0..14)
        .map(|i| {
            names
                .get(i)
                .cloned()
                .unwrap_or_else(|| format!("action[{i}]"))
        })
        .collect()
}

fn print_report(c: &Comparison, input: &InputRef, robot: &str, changed: bool) {
    let ticks = input.frame_ticks();
    println!(
        "episode {}: {} frames re-run from the input log (ticks {}..{}{})",
        c.episode,
        c.frames,
        ticks.first().copied().unwrap_or(0),
        ticks.last().copied().unwrap_or(0),
        if input.ticks.len() > 1 {
            format!(
                ", {} dropped",
                ticks.last().unwrap_or(&0) + 1 - ticks.first().unwrap_or(&0) - ticks.len() as u64
            )
        } else {
            String::new()
        }
    );
    if robot != "sim" {
        println!(
            "  recorded on the {robot} robot: the simulator stands in for its measured joints, so the commands differ where the robot's feedback mattered"
        );
    }
    if c.exact() {
        println!("  reproduced exactly: every frame's commanded joints and grippers are bit-identical to the recording");
        return;
    }
    println!(
        "  {} of {} frames differ{}{}",
        c.frames - c.identical,
        c.frames,
        c.first_diff
            .map(|(f, t)| format!(", from frame {f} ({t:.2} s)"))
            .unwrap_or_default(),
        if changed { " with the new config" } else { "" }
    );
    if c.missing > 0 {
        println!(
            "  {} frames were not recorded by the re-run (its take started later or ended earlier)",
            c.missing
        );
    }
    if let Some((name, d, f)) = &c.worst {
        println!("  largest difference: {name} by {d:.4} at frame {f}");
    }
    let mut dims: Vec<&(String, f64)> = c.max_abs.iter().filter(|(_, d)| *d > 0.0).collect();
    dims.sort_by(|a, b| b.1.total_cmp(&a.1));
    for (name, d) in dims {
        if *d >= 1e-4 {
            println!("    {name:<24} max |Δ| {d:.4}");
        } else {
            println!("    {name:<24} max |Δ| {d:.1e}");
        }
    }
}

/// A headless script that plays the session from its start through tick `last` (pad edges, stick
/// values, actions, simulator faults) and ends there, for `untether teleop --headless --script`. Times
/// are the logged loop times; a wall-clock session's jitter makes its replay on the simulated clock
/// close, not exact.
fn script_of(log: &InputLog, last: u64) -> String {
    use crate::teleop::{Axis, Button};
    let mut out = String::new();
    let mut prev = InputSnapshot::default();
    let mut line = |v: serde_json::Value| {
        out.push_str(&v.to_string());
        out.push('\n');
    };
    for l in log.ticks.iter().take(last as usize + 1) {
        let t = l.t;
        let cur = l.input.clone().unwrap_or_default();
        for b in Button::ALL {
            match (prev.pad.held(b), cur.pad.held(b)) {
                (false, true) => line(serde_json::json!({"t": t, "press": b.name()})),
                (true, false) => line(serde_json::json!({"t": t, "release": b.name()})),
                _ => {}
            }
        }
        for a in Axis::ALL {
            if prev.pad.axis(a) != cur.pad.axis(a) {
                line(serde_json::json!({"t": t, "axis": a.name(), "value": cur.pad.axis(a)}));
            }
        }
        for a in &cur.actions {
            if let Ok(serde_json::Value::Object(mut m)) = serde_json::to_value(a) {
                m.insert("t".into(), serde_json::json!(t));
                line(serde_json::Value::Object(m));
            }
        }
        for f in &l.faults {
            if let Some(v) = fault_line(t, f) {
                line(v);
            }
        }
        // A one-shot action is on one tick only.
        prev = InputSnapshot {
            actions: Vec::new(),
            ..cur
        };
    }
    // The tick at the end time still runs: the session ends after tick `last`.
    let end = log.ticks.get(last as usize).map_or(0.0, |l| l.t);
    line(serde_json::json!({"t": end, "end": true}));
    out
}

/// A simulator fault as the script format spells it (docs/HEADLESS.md).
fn fault_line(t: f64, f: &SimFault) -> Option<serde_json::Value> {
    use crate::teleop::Side;
    let arm = |s: &Side| match s {
        Side::Left => "left",
        Side::Right => "right",
    };
    Some(match f {
        SimFault::Block(s) => serde_json::json!({"t": t, "sim": "block", "arm": arm(s)}),
        SimFault::Unblock(s) => serde_json::json!({"t": t, "sim": "unblock", "arm": arm(s)}),
        SimFault::TorqueOff(s) => serde_json::json!({"t": t, "sim": "torque_off", "arm": arm(s)}),
        SimFault::TorqueOn(s) => serde_json::json!({"t": t, "sim": "torque_on", "arm": arm(s)}),
        SimFault::StateStop => serde_json::json!({"t": t, "sim": "state_stop"}),
        SimFault::StateResume => serde_json::json!({"t": t, "sim": "state_resume"}),
        SimFault::Grasp { side, width } => {
            serde_json::json!({"t": t, "sim": "grasp", "arm": arm(side), "width": width})
        }
        SimFault::Release(s) => serde_json::json!({"t": t, "sim": "release", "arm": arm(s)}),
        SimFault::Push { side, force } => {
            serde_json::json!({"t": t, "sim": "push", "arm": arm(side), "force": force})
        }
    })
}

/// `Path` of an episode's input log, for tests and tools.
pub fn log_path(dir: &Path, input: &InputRef) -> std::path::PathBuf {
    input.path(dir)
}
