//! `untether` / `untether teleop`: builds the robot, input devices, recorder and console (or the headless
//! script and trace) for a session, runs the control loop and prints the session summary. Wiring only:
//! every decision is in the runtime and the teleop core.

use super::operator;
use crate::cli::{InputKind, MappingKind, RobotKind, TeleopArgs};
use crate::input::script::ScriptDevice;
use crate::input::tracker::HealthConfig;
use crate::input::InputDevice;
use crate::keymap::pad::PadRemap;
use crate::kinematics::ArmModel;
use crate::robot::sim::SimParams;
use crate::robot::{CameraMode, Robot, SimRobot};
use crate::runtime::inputlog::TrackerStart;
use crate::runtime::stats::quantile;
use crate::runtime::trace::TraceWriter;
use crate::runtime::{self, ExitReason, RecorderSink, RuntimeParts, SimClock, WallClock};
use crate::teleop::config::TrackerMapping;
use crate::teleop::{ArmCalibration, InputMode, TeleopConfig};
use anyhow::Context;

pub fn run_teleop(args: TeleopArgs) -> anyhow::Result<i32> {
    if args.headless {
        return run_headless(args);
    }
    run_console(args)
}

/// `untether` / `untether teleop`: the console on the chosen robot, driven by the keyboard.
/// Config errors in files named on the command line stop here, before the terminal is touched; broken
/// files in the default location are shown in the console, which then runs on the defaults.
pub fn run_console(args: TeleopArgs) -> anyhow::Result<i32> {
    run_console_with(args, None)
}

/// The console, optionally replaying a recorded episode (`untether replay`: nothing is recorded).
pub fn run_console_with(
    args: TeleopArgs,
    replay: Option<crate::teleop::replay::ReplayPlan>,
) -> anyhow::Result<i32> {
    use crate::input::keyboard::KeyboardDevice;
    use crate::keymap;
    use crate::ui::{run, theme, Console};
    if args.script.is_some() {
        anyhow::bail!("--script drives a headless session: add --headless");
    }
    let cfg = load_teleop_config(&args)?;
    let arm = load_arm(&args)?;
    let dir = crate::config::config_dir();
    let keymap = keymap::load_keymap(args.keymap.as_deref(), dir.as_deref())?;
    let theme = theme::load_theme(args.theme.as_deref(), dir.as_deref())?;
    let remap = PadRemap::from_keymap(&keymap.value, &cfg.input);
    let mut tracker = tracker_setup(&args, &cfg)?;
    let mode = SessionMode {
        // A replay records nothing: no default dataset folder.
        default_dir: replay.is_none(),
        ..SessionMode::CONSOLE
    };
    let session = Session::build(&args, &cfg, &arm, remap.clone(), mode, tracker.start())?;
    let mut guard = run::TerminalGuard::enter().context("cannot set up the terminal")?;
    let (device, feeder) = KeyboardDevice::new(guard.key_mode, keymap.value.hold);
    let mut parts = RuntimeParts::new(session.robot, cfg.clone(), arm.clone());
    parts.devices.push(Box::new(device));
    // Cues off the screen: rumble on the pad, the bell in this terminal, speech (`[cues]`).
    // The pad may be on this machine (gilrs) or on the robot (the joy node's feedback): both rumble.
    let (rumble_tx, rumble_rx) = crossbeam_channel::bounded(8);
    let bell = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut pad_on_robot = session.pad_rumble;
    let (cues, cue_thread) = crate::app::cues::spawn_player(
        cfg.cues.clone(),
        crate::app::cues::CueSinks {
            rumble: Some(Box::new(move |p| {
                let _ = rumble_tx.try_send(p);
                if let Some(r) = &mut pad_on_robot {
                    r(p);
                }
            })),
            bell: Some(bell.clone()),
        },
    )
    .context("cannot start the cue thread")?;
    parts.cues = Some(cues);
    // A gamepad on this machine (none in containers: its status says "no gamepad").
    parts.devices.push(Box::new(
        crate::input::gamepad::GamepadDevice::start_with_rumble(
            crate::input::gamepad::GamepadConfig {
                remap,
                ..crate::input::gamepad::GamepadConfig::with_input(cfg.input)
            },
            Some(rumble_rx),
        ),
    ));
    parts.devices.extend(session.devices);
    parts.recorder = session.recorder;
    parts.input_log = session.input_log.as_ref().and_then(|l| l.sender());
    let input_log = session.input_log;
    parts.task = args.task.clone().unwrap_or_default();
    parts.replay = replay;
    parts.require_task = true;
    parts.task_hints = crate::runtime::control::TaskHints {
        pad: keymap.value.task_pick_hint().map(|h| h.long),
        key: keymap
            .value
            .key_label(keymap::Context::Record, &keymap::action::Action::EditTask),
    };
    parts.keep_periods = true;
    // The camera preview's frames (a latest-only slot; the preview thread shrinks them off the loop).
    parts.publish_frames = true;
    tracker.install(&mut parts);
    let handle = runtime::spawn(parts)?;
    let preview = crate::runtime::preview::Preview::spawn(handle.frame_slot())
        .context("cannot start the camera preview thread")?;
    handle.stop_on_signals()?;
    let before = SavedSoFar::of(&handle.snapshot().recording);
    let mut console = Console::new(keymap.value, theme.value, guard.key_mode, &cfg).with_arm(&arm);
    console.bell = Some(bell);
    if let Some(p) = crate::app::cues::speech_problem(&cfg.cues) {
        console.add_notice(p);
    }
    for w in [keymap.warning, theme.warning].into_iter().flatten() {
        console.notices.push(format!(
            "{w}\n  (running on the defaults until the file is fixed)"
        ));
    }
    let ui = run::run_console(&mut guard, &mut console, &feeder, &handle, Some(&preview));
    drop(preview);
    // The keyboard stops vouching (everything released), then the terminal comes back.
    drop(feeder);
    drop(guard);
    handle.stop();
    let exit = handle.join();
    if let Some(p) = &exit.periods {
        eprintln!(
            "untether: console session ended after {} ticks; loop period {}, {} overruns",
            exit.stats.ticks,
            timing_summary(p),
            exit.stats.overruns
        );
    }
    tracker.finish();
    finish_input_log(input_log);
    if let Some(line) = before.summary() {
        eprintln!("untether: {line}");
    }
    for p in &exit.recorder_problems {
        eprintln!("untether: error: {p}");
    }
    // The loop (the cue sender's owner) is gone: the player drains and ends.
    let _ = cue_thread.join();
    ui.context("console terminal I/O failed")?;
    Ok(match exit.reason {
        ExitReason::Panicked(p) => {
            eprintln!("untether: the control loop panicked ({p}); the robot was held");
            1
        }
        // A take lost or refused (a full disk): the session did not do what it was asked.
        _ if !exit.recorder_problems.is_empty() => 1,
        _ => 0,
    })
}

/// The input log's last lines reach the disk; a failure is said (the takes themselves are saved).
fn finish_input_log(log: Option<crate::runtime::inputlog::InputLogWriter>) {
    if let Some(l) = log {
        let path = l.path.clone();
        if let Err(e) = l.finish() {
            eprintln!(
                "untether: warning: the input log {} is incomplete ({e}); `untether resim` cannot replay the takes after that point",
                path.display()
            );
        }
    }
}

/// What the dataset held when the session started, to say at the end what the session saved.
struct SavedSoFar {
    dir: Option<std::path::PathBuf>,
    episodes: u64,
    frames: u64,
}

impl SavedSoFar {
    fn of(rec: &crate::runtime::RecordingSnapshot) -> SavedSoFar {
        SavedSoFar {
            dir: rec.dataset.as_ref().map(std::path::PathBuf::from),
            episodes: rec.episodes.len() as u64,
            frames: rec.episodes.iter().map(|e| e.length).sum(),
        }
    }

    /// "3 episodes, 1.4 min saved to DIR (12 episodes in all)" (seconds below a minute), read from the dataset on disk after
    /// the loop finalized it; "nothing recorded" when the session saved no take.
    fn summary(&self) -> Option<String> {
        let dir = self.dir.as_ref()?;
        let info = match crate::dataset::Info::load(dir) {
            Ok(i) => i,
            Err(_) if self.episodes == 0 => return Some("nothing recorded".into()),
            Err(e) => return Some(format!("cannot read what was saved: {e}")),
        };
        let n = info.total_episodes.saturating_sub(self.episodes);
        let frames = info.total_frames.saturating_sub(self.frames);
        let secs = frames as f64 / info.fps.max(1) as f64;
        let took = if secs < 60.0 {
            format!("{secs:.1} s")
        } else {
            format!("{:.1} min", secs / 60.0)
        };
        let all = if self.episodes > 0 {
            format!(" ({} episodes in all)", info.total_episodes)
        } else {
            String::new()
        };
        Some(format!(
            "{n} episode{}, {took} saved to {}{all}",
            if n == 1 { "" } else { "s" },
            dir.display()
        ))
    }
}

/// `--input` / `--mapping` / `--operator`: the input mode, the operator's saved calibration, and the
/// thread that saves new ones (`None` in pad mode).
pub struct TrackerSetup {
    pub mode: InputMode,
    pub calibration: [Option<ArmCalibration>; 2],
    pub stencil: Option<crate::teleop::StencilPoints>,
    /// The foot-tap detector's tunables and the operator's saved template (tracker mode).
    pub tap: Option<(
        crate::input::gesture::TapConfig,
        Option<crate::input::gesture::TapTemplate>,
    )>,
    pub sink: Option<crossbeam_channel::Sender<crate::teleop::Effect>>,
    pub saver: Option<std::thread::JoinHandle<Result<(), String>>>,
    pub path: Option<std::path::PathBuf>,
}

pub fn tracker_setup(args: &TeleopArgs, cfg: &TeleopConfig) -> anyhow::Result<TrackerSetup> {
    if args.input == InputKind::Pad {
        if args.mapping.is_some() {
            anyhow::bail!("--mapping is for tracker input: add --input tracker");
        }
        return Ok(TrackerSetup {
            mode: InputMode::Pad,
            calibration: [None; 2],
            stencil: None,
            tap: None,
            sink: None,
            saver: None,
            path: None,
        });
    }
    let mapping = match args.mapping {
        Some(MappingKind::Reference) => TrackerMapping::Reference,
        Some(MappingKind::Human) => TrackerMapping::Human,
        None => cfg.tracker.mapping,
    };
    let name = operator::operator_name(args.operator.as_deref())?;
    let path = operator::operator_path(&crate::config::data_dir(), &name);
    let file = operator::load(&path)?;
    let calibration = file.arms();
    let stencil = file.stencil;
    let tap_cfg = crate::input::tracker::FootTap::config(&cfg.gesture);
    let template = operator::load_tap(&operator::tap_path(&path), &tap_cfg)?;
    let (sink, saver) = operator::spawn_saver(path.clone(), file)?;
    Ok(TrackerSetup {
        mode: InputMode::Tracker(mapping),
        calibration,
        stencil,
        tap: Some((tap_cfg, template)),
        sink: Some(sink),
        saver: Some(saver),
        path: Some(path),
    })
}

impl TrackerSetup {
    /// What the core starts with in tracker input, for the input log.
    fn start(&self) -> Option<TrackerStart> {
        match self.mode {
            InputMode::Tracker(mapping) => Some(TrackerStart {
                mapping,
                calibration: self.calibration,
                stencil: self.stencil,
                tap_template: self
                    .tap
                    .as_ref()
                    .and_then(|(_, t)| t.as_ref())
                    .map(|t| t.to_json_lines()),
            }),
            InputMode::Pad => None,
        }
    }

    fn install(&mut self, parts: &mut RuntimeParts) {
        parts.input_mode = self.mode;
        parts.calibration = self.calibration;
        parts.stencil = self.stencil;
        parts.tap = self.tap.take();
        parts.calibration_sink = self.sink.take();
    }

    /// After the session: a failed save is reported (the calibration was used, but is not on disk).
    fn finish(self) {
        if let (Some(t), Some(path)) = (self.saver, self.path) {
            match t.join() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => eprintln!(
                    "untether: the calibration was not saved to {}: {e}",
                    path.display()
                ),
                Err(_) => eprintln!(
                    "untether: the calibration saver failed; {} may be stale",
                    path.display()
                ),
            }
        }
    }
}

/// The teleop config: the named file (fails loudly), else the embedded defaults.
/// `--config FILE`, else `$XDG_CONFIG_HOME/untether/teleop.toml` when it exists, else the embedded
/// defaults; a file needs only the keys it changes. A broken file in the default location is an error
/// too (not a fallback to the defaults): it may hold tighter limits than the defaults.
pub fn load_teleop_config(args: &TeleopArgs) -> anyhow::Result<TeleopConfig> {
    teleop_config_from(args.config.as_deref())
}

/// `explicit`, else the user file, else the embedded defaults (`load_teleop_config`).
pub fn teleop_config_from(explicit: Option<&std::path::Path>) -> anyhow::Result<TeleopConfig> {
    let user = crate::config::config_dir()
        .map(|d| d.join("teleop.toml"))
        .filter(|p| p.exists());
    Ok(match explicit.map(std::path::Path::to_path_buf).or(user) {
        Some(p) => TeleopConfig::load(&p)?,
        None => TeleopConfig::default(),
    })
}

pub fn load_arm(args: &TeleopArgs) -> anyhow::Result<ArmModel> {
    Ok(match &args.robot_description {
        Some(p) => ArmModel::load(p)?,
        None => ArmModel::vx300s(),
    })
}

/// The recorder for `--dataset` (the console without `--dataset` records into a new timestamped folder
/// under `$XDG_DATA_HOME/untether/datasets/`). `lossless`: a simulated-clock session waits for the
/// recorder instead of dropping ticks (its clock does not run away).
type RecorderParts = (
    Option<Box<dyn RecorderSink>>,
    Option<crate::runtime::inputlog::InputLogWriter>,
);

fn recorder_for(
    args: &TeleopArgs,
    teleop: &TeleopConfig,
    mode: SessionMode,
    lossless: bool,
    ros_cameras: Option<Vec<(String, u32, u32)>>,
    tracker: Option<TrackerStart>,
) -> anyhow::Result<RecorderParts> {
    use crate::recorder::{reserve_default_dataset_dir, utc_stamp, Recorder, RecorderConfig};
    let default_dir = mode.default_dir;
    let dir = match (&args.dataset, default_dir) {
        (Some(d), _) => d.clone(),
        (None, true) => {
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            reserve_default_dataset_dir(now)?
        }
        (None, false) => return Ok((None, None)),
    };
    let cameras = match args.robot {
        RobotKind::Sim => crate::robot::sim::CAMERAS
            .iter()
            .map(|c| {
                (
                    c.to_string(),
                    crate::robot::sim::WIDTH,
                    crate::robot::sim::HEIGHT,
                )
            })
            .collect(),
        RobotKind::Ros2 => match ros_cameras {
            Some(c) => c,
            None => anyhow::bail!("--robot ros2: connect before building the recorder"),
        },
    };
    let mut cfg = RecorderConfig::new(&dir, cameras, args.task.as_deref().unwrap_or(""));
    cfg.fps = teleop.rate_hz.round() as u32;
    (cfg.min_free_bytes, cfg.warn_free_bytes) = teleop.recording.disk_bytes();
    cfg.min_rate_hz = teleop.recording.min_rate_hz;
    cfg.refuse_slow = teleop.recording.refuse_slow;
    cfg.lossless = lossless;
    cfg.remove_if_unused = args.dataset.is_none();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let log_name = format!("{}-{}.jsonl", utc_stamp(now), std::process::id());
    cfg.input_log = Some(log_name.clone());
    let (rec, report) =
        Recorder::start(cfg).with_context(|| format!("cannot record into {}", dir.display()))?;
    eprintln!("untether: recording into {}", dir.display());
    if !report.is_empty() {
        eprintln!("untether: {}: {report}", dir.display());
    }
    // The operator's raw input beside the dataset (the loader never reads .untether/): `untether resim`.
    let header = crate::runtime::inputlog::LogHeader {
        untether_input_log: crate::runtime::inputlog::FORMAT,
        version: env!("CARGO_PKG_VERSION").into(),
        robot: match args.robot {
            RobotKind::Sim => "sim".into(),
            RobotKind::Ros2 => "ros2".into(),
        },
        clock: if mode.realtime { "wall" } else { "sim" }.into(),
        input_mode: match args.input {
            InputKind::Pad => "pad".into(),
            InputKind::Tracker => "tracker".into(),
        },
        teleop_config: toml::to_string(teleop)
            .context("cannot write the teleop config into the input log")?,
        robot_description: match &args.robot_description {
            Some(p) => Some(
                std::fs::read_to_string(p)
                    .with_context(|| format!("cannot read {}", p.display()))?,
            ),
            None => None,
        },
        task: args.task.clone().unwrap_or_default(),
        tracker,
    };
    let log_path = dir
        .join(crate::dataset::STATE_DIR)
        .join(crate::runtime::inputlog::INPUTS_DIR)
        .join(&log_name);
    let log = crate::runtime::inputlog::InputLogWriter::create(&log_path, &header)
        .with_context(|| format!("cannot create the input log {}", log_path.display()))?;
    Ok((Some(Box::new(rec)), Some(log)))
}

/// `--robot ros2`: the ROS config (`--ros-config FILE`, else the embedded defaults), then connect,
/// counting down on stderr until both arms report joint states. Also the `/joy` device when the
/// config enables it, and with `tracker` the ROS tracker device on the same node.
pub fn connect_ros2(
    args: &TeleopArgs,
    arm: &ArmModel,
    remap: Option<PadRemap>,
    tracker: Option<HealthConfig>,
) -> anyhow::Result<(crate::robot::ros2::Ros2Robot, Vec<Box<dyn InputDevice>>)> {
    use crate::robot::ros2::{stderr_countdown, Ros2Robot, RosConfig};
    let cfg = RosConfig::load_or_default(args.ros_config.as_deref())?;
    eprintln!(
        "untether: ROS 2 on DDS domain {} ({})",
        cfg.domain_id,
        args.ros_config
            .as_ref()
            .map_or("embedded ros.toml".to_string(), |p| p.display().to_string())
    );
    let robot =
        Ros2Robot::connect_with_tracker(cfg, arm.limits.clone(), tracker, &mut stderr_countdown)?;
    let mut devices: Vec<Box<dyn InputDevice>> = Vec::new();
    if let Some(j) = robot.joy_device() {
        devices.push(Box::new(j.with_remap(remap)));
    }
    if let Some(t) = robot.tracker_device() {
        devices.push(Box::new(t));
    }
    Ok((robot, devices))
}

/// The ROS 2 tracker source's health thresholds when this session reads its sensors from ROS 2
/// PoseStamped topics: `--input tracker` and no sensor lines in the script.
fn ros_tracker(args: &TeleopArgs, cfg: &TeleopConfig, mode: SessionMode) -> Option<HealthConfig> {
    (args.input == InputKind::Tracker && !mode.script_trackers)
        .then(|| HealthConfig::from_config(&cfg.tracker))
}

/// The ROS cameras as the recorder needs them (name, width, height), from their first frames. When
/// recording, a camera that sent nothing is an error (its video could not be written).
fn ros2_cameras(
    robot: &mut crate::robot::ros2::Ros2Robot,
    recording: bool,
) -> anyhow::Result<Vec<(String, u32, u32)>> {
    let frames = robot.latest_frames();
    let mut out = Vec::new();
    for name in robot.cameras() {
        match frames.iter().find(|f| f.camera == name) {
            Some(f) => out.push((name, f.width, f.height)),
            None if recording => anyhow::bail!(
                "camera {name} sent no image yet, so it cannot be recorded: check its topic in the \
                 ROS config ([cameras]), or remove it there to record without it"
            ),
            None => {}
        }
    }
    Ok(out)
}

/// `untether teleop --headless --script FILE [--trace FILE] [--realtime]`: the same control loop
/// without the TUI, driven by a script, on a simulated clock unless `--realtime`.
pub fn run_headless(args: TeleopArgs) -> anyhow::Result<i32> {
    run_headless_with(args, None)
}

/// A headless session, optionally replaying a recorded episode (then `--script` is optional: the
/// session ends once the arms are at rest).
pub fn run_headless_with(
    args: TeleopArgs,
    replay: Option<crate::teleop::replay::ReplayPlan>,
) -> anyhow::Result<i32> {
    if args.script.is_none() && replay.is_none() {
        anyhow::bail!("--headless needs --script FILE (see docs/HEADLESS.md)");
    }
    refuse_trace_over_an_input(&args)?;
    let cfg = load_teleop_config(&args)?;
    let arm = load_arm(&args)?;
    let health = crate::input::tracker::HealthConfig::from_config(&cfg.tracker);
    if !(args.max_session_s.is_finite() && args.max_session_s > 0.0) {
        anyhow::bail!(
            "--max-session-s {}: must be a positive number of seconds",
            args.max_session_s
        );
    }
    let device = match &args.script {
        Some(script) => ScriptDevice::load_with(script, health, args.max_session_s)?,
        // A replay without a script: an idle pad until the replay is over (the core quits then),
        // bounded by the replay's own length.
        None => {
            let len = replay.as_ref().map_or(0.0, |p| p.duration_s());
            let t = len + 4.0 * cfg.home.duration_s + 60.0;
            ScriptDevice::from_events(
                "replay",
                vec![crate::input::script::TimedEvent {
                    t,
                    event: crate::input::script::ScriptEvent::End,
                    line: 0,
                }],
            )
        }
    };
    let remap = match args.robot {
        RobotKind::Sim => None,
        // The keymap's [gamepad] section also remaps /joy.
        RobotKind::Ros2 => {
            let dir = crate::config::config_dir();
            let keymap = crate::keymap::load_keymap(args.keymap.as_deref(), dir.as_deref())?;
            PadRemap::from_keymap(&keymap.value, &cfg.input)
        }
    };
    // A real robot lives on the wall clock: --robot ros2 implies --realtime.
    let realtime = args.realtime || args.robot == RobotKind::Ros2;
    let mode = SessionMode {
        default_dir: false,
        realtime,
        script_trackers: device.has_tracker(),
    };
    if device.has_tracker() && args.input != InputKind::Tracker {
        eprintln!(
            "untether: the script has tracker sensor lines, which drive nothing without --input tracker"
        );
    }
    let mut tracker = tracker_setup(&args, &cfg)?;
    let session = Session::build(&args, &cfg, &arm, remap, mode, tracker.start())?;
    // The pad on the robot (ROS joy feedback) rumbles the cues of a headless session too; the bell
    // and speech are the console's.
    let cue_player = match session.pad_rumble {
        Some(r) if cfg.cues.rumble => {
            let cues_cfg = crate::teleop::cues::CueConfig {
                bell: false,
                speech: false,
                ..cfg.cues.clone()
            };
            let sinks = crate::app::cues::CueSinks {
                rumble: Some(r),
                bell: None,
            };
            Some(
                crate::app::cues::spawn_player(cues_cfg, sinks)
                    .context("cannot start the cue thread")?,
            )
        }
        _ => None,
    };
    let mut parts = RuntimeParts::new(session.robot, cfg, arm);
    let cue_thread = cue_player.map(|(tx, h)| {
        parts.cues = Some(tx);
        h
    });
    tracker.install(&mut parts);
    parts.devices.push(Box::new(device));
    parts.devices.extend(session.devices);
    parts.recorder = session.recorder;
    parts.input_log = session.input_log.as_ref().and_then(|l| l.sender());
    let input_log = session.input_log;
    parts.task = args.task.clone().unwrap_or_default();
    parts.replay = replay;
    parts.keep_periods = realtime;
    parts.clock = if realtime {
        Box::new(WallClock::new())
    } else {
        Box::new(SimClock::new())
    };
    if let Some(trace) = &args.trace {
        let w = TraceWriter::create(trace)
            .with_context(|| format!("cannot create the trace file {}", trace.display()))?;
        parts.observer = Some(Box::new(w));
    }
    let handle = runtime::spawn(parts)?;
    handle.stop_on_signals()?;
    let exit = handle.join();
    tracker.finish();
    finish_input_log(input_log);
    if let Some(h) = cue_thread {
        let _ = h.join();
    }
    let s = &exit.stats;
    let mut summary = format!(
        "untether: headless session ended ({}) after {} ticks",
        match &exit.reason {
            ExitReason::Quit => "quit",
            ExitReason::Stopped => "stopped",
            ExitReason::InputEnded => "script ended",
            ExitReason::Panicked(_) => "control loop panicked",
        },
        s.ticks
    );
    if let Some(p) = &exit.priority {
        summary += &format!("; {p}");
    }
    if let Some(p) = &exit.periods {
        summary += &format!(
            "; loop period {}, {} overruns",
            timing_summary(p),
            s.overruns
        );
    }
    if let Some(c) = &exit.compute {
        summary += &format!("; compute per tick {}", timing_summary(c));
    }
    eprintln!("{summary}");
    for p in &exit.recorder_problems {
        eprintln!("untether: error: {p}");
    }
    if let Some(e) = exit.observer_error {
        anyhow::bail!(e);
    }
    Ok(match exit.reason {
        // A take lost or refused (a full disk): the session did not do what it was asked.
        ExitReason::Quit | ExitReason::InputEnded if !exit.recorder_problems.is_empty() => 1,
        ExitReason::Quit | ExitReason::InputEnded => 0,
        ExitReason::Stopped => 130,
        ExitReason::Panicked(p) => {
            eprintln!("untether: the control loop panicked ({p}); the robot was held");
            1
        }
    })
}

/// Creating the trace truncates its file: refuse a `--trace` that is one of the session's own input files
/// (the same path, or the same file through a symlink or a hard link), before anything is opened.
fn refuse_trace_over_an_input(args: &TeleopArgs) -> anyhow::Result<()> {
    let Some(trace) = &args.trace else {
        return Ok(());
    };
    let theme = args.theme.as_ref().map(std::path::PathBuf::from);
    let inputs = [
        ("--script", args.script.as_ref()),
        ("--config", args.config.as_ref()),
        ("--robot-description", args.robot_description.as_ref()),
        ("--ros-config", args.ros_config.as_ref()),
        ("--keymap", args.keymap.as_ref()),
        ("--theme", theme.as_ref()),
    ];
    for (flag, input) in inputs {
        if let Some(input) = input {
            if same_file(trace, input) {
                anyhow::bail!(
                    "--trace {} is the same file as {flag} {}: writing the trace would overwrite it; \
                     give --trace another path",
                    trace.display(),
                    input.display()
                );
            }
        }
    }
    Ok(())
}

/// Whether two paths name one file: equal device and inode when both exist (symlinks followed, hard
/// links included), else equal canonical paths of their folders and equal names.
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) {
        return ma.dev() == mb.dev() && ma.ino() == mb.ino();
    }
    let canonical = |p: &std::path::Path| {
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => std::path::Path::new("."),
        };
        Some((std::fs::canonicalize(dir).ok()?, p.file_name()?.to_owned()))
    };
    a == b || matches!((canonical(a), canonical(b)), (Some(x), Some(y)) if x == y)
}

/// How a session runs: `default_dir` records into a new timestamped folder when no `--dataset` is given
/// (the console); `realtime` is the wall clock (a simulated clock makes the recorder lossless and renders
/// camera frames on demand).
#[derive(Debug, Clone, Copy)]
struct SessionMode {
    default_dir: bool,
    realtime: bool,
    /// The script plays the tracker sensors (no ROS 2 tracker source then).
    script_trackers: bool,
}

impl SessionMode {
    const CONSOLE: SessionMode = SessionMode {
        default_dir: true,
        realtime: true,
        script_trackers: false,
    };
}

/// The robot, its recorder and the input devices the robot brings (ROS `/joy`) for one session.
struct Session {
    robot: Box<dyn Robot>,
    recorder: Option<Box<dyn RecorderSink>>,
    /// The raw input log beside the recorder's dataset (`runtime::inputlog`).
    input_log: Option<crate::runtime::inputlog::InputLogWriter>,
    devices: Vec<Box<dyn InputDevice>>,
    /// The pad on the robot (ROS joy node feedback), where rumble cues also go.
    pad_rumble: Option<RumbleSink>,
}

type RumbleSink = Box<dyn FnMut(&'static [crate::teleop::cues::Pulse]) + Send>;

impl Session {
    /// `--robot sim|ros2` and `--dataset`. ROS connects here (with its countdown on stderr), before the
    /// console takes over the terminal; `remap` is the keymap's [gamepad] section, also used for `/joy`.
    fn build(
        args: &TeleopArgs,
        cfg: &TeleopConfig,
        arm: &ArmModel,
        remap: Option<PadRemap>,
        mode: SessionMode,
        tracker: Option<TrackerStart>,
    ) -> anyhow::Result<Session> {
        match args.robot {
            RobotKind::Sim => {
                let (recorder, input_log) =
                    recorder_for(args, cfg, mode, !mode.realtime, None, tracker)?;
                // Cameras only matter when someone records them; live sessions render off the loop thread.
                let cameras = match (&recorder, mode.realtime) {
                    (None, _) => CameraMode::Off,
                    (Some(_), true) => CameraMode::Thread { hz: cfg.rate_hz },
                    (Some(_), false) => CameraMode::OnDemand,
                };
                // A tracker against the simulated robot: the poses on a ROS 2 node of their own.
                let mut devices: Vec<Box<dyn InputDevice>> = Vec::new();
                if let Some(health) = ros_tracker(args, cfg, mode) {
                    let ros =
                        crate::robot::ros2::RosConfig::load_or_default(args.ros_config.as_deref())?;
                    devices.push(Box::new(crate::robot::ros2::tracker::TrackerDevice::start(
                        &ros, health,
                    )?));
                }
                Ok(Session {
                    // The sim's arms stand where the config's [mounts] put them (contacts, cameras).
                    robot: Box::new(SimRobot::with_params(
                        arm.clone(),
                        cameras,
                        SimParams::from_config(cfg),
                    )),
                    recorder,
                    input_log,
                    devices,
                    pad_rumble: None,
                })
            }
            RobotKind::Ros2 => {
                let (mut robot, devices) =
                    connect_ros2(args, arm, remap, ros_tracker(args, cfg, mode))?;
                let cams = ros2_cameras(&mut robot, args.dataset.is_some())?;
                // Wall clock: the recorder must never hold up the loop (lossless is for simulated time).
                let (recorder, input_log) =
                    recorder_for(args, cfg, mode, false, Some(cams), tracker)?;
                Ok(Session {
                    pad_rumble: robot.pad_rumble(),
                    robot: Box::new(robot),
                    recorder,
                    input_log,
                    devices,
                })
            }
        }
    }
}

/// "median 1.234 ms, p99 2.345 ms, worst 3.456 ms" over measured durations (s).
fn timing_summary(durations: &[f64]) -> String {
    let mut v = durations.to_vec();
    v.sort_by(f64::total_cmp);
    format!(
        "median {:.3} ms, p99 {:.3} ms, worst {:.3} ms",
        quantile(&v, 0.5) * 1e3,
        quantile(&v, 0.99) * 1e3,
        v.last().copied().unwrap_or(0.0) * 1e3
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::config::DEFAULT_TELEOP_TOML;

    /// docs/robots/mobile-aloha.teleop.toml loads as a --config file, is the shipped defaults but for
    /// the real robot's mounts (0.50 m apart, docs/ROBOT.md), and the simulator takes those mounts.
    #[test]
    fn the_mobile_aloha_config_parses_and_differs_from_the_defaults_only_in_its_mounts() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("docs/robots/mobile-aloha.teleop.toml");
        let cfg = TeleopConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let m = cfg.mounts;
        assert_eq!((m.left.xyz, m.left.yaw), ([0.0, 0.25, 0.0], 0.0));
        assert_eq!((m.right.xyz, m.right.yaw), ([0.0, -0.25, 0.0], 0.0));
        let mut same = cfg.clone();
        same.mounts = TeleopConfig::default().mounts;
        assert_eq!(
            same,
            TeleopConfig::default(),
            "keep the file in step with src/config/teleop.toml"
        );
        assert_eq!(SimParams::from_config(&cfg).mounts, [m.left, m.right]);
        // Every key of the shipped defaults is written out in the file (a key left to its serde
        // default would still compare equal above, but the file would no longer show it).
        fn keys(t: &toml::Table, at: &str, out: &mut Vec<String>) {
            for (k, v) in t {
                let key = format!("{at}{k}");
                match v {
                    toml::Value::Table(inner) => keys(inner, &format!("{key}."), out),
                    _ => out.push(key),
                }
            }
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let (mut ours, mut shipped) = (Vec::new(), Vec::new());
        keys(&text.parse().unwrap(), "", &mut ours);
        keys(&DEFAULT_TELEOP_TOML.parse().unwrap(), "", &mut shipped);
        assert_eq!(
            ours, shipped,
            "keep the file in step with src/config/teleop.toml"
        );
    }

    #[test]
    fn timing_summary_sorts_and_reports_milliseconds() {
        let s = timing_summary(&[0.003, 0.001, 0.002]);
        assert_eq!(s, "median 2.000 ms, p99 3.000 ms, worst 3.000 ms");
    }
}
