//! The binary's edge: builds the robot, input devices, recorder and UI for a subcommand and runs them.
//! (Filled in by the runtime, dataset and review work; see docs/ARCHITECTURE.md.)

pub mod dataset;
pub use dataset::run_dataset;

use crate::cli::{ReviewArgs, RobotKind, TeleopArgs};
use crate::input::script::ScriptDevice;
use crate::kinematics::ArmModel;
use crate::robot::{CameraMode, Robot, SimRobot};
use crate::runtime::stats::quantile;
use crate::runtime::trace::TraceWriter;
use crate::runtime::{self, ExitReason, RecorderSink, RuntimeParts, SimClock, WallClock};
use crate::teleop::TeleopConfig;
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
    use crate::input::keyboard::{HoldWindows, KeyboardDevice};
    use crate::ui::{config_file, keymap, run, theme, Console};
    if args.script.is_some() {
        anyhow::bail!("--script drives a headless session: add --headless");
    }
    let cfg = load_teleop_config(&args)?;
    let arm = load_arm(&args)?;
    let dir = config_file::config_dir();
    let keymap = keymap::load_keymap(args.keymap.as_deref(), dir.as_deref())?;
    let theme = theme::load_theme(args.theme.as_deref(), dir.as_deref())?;
    let remap = crate::input::gamepad::PadRemap::from_keymap(&keymap.value);
    let mut extra_devices: Vec<Box<dyn crate::input::InputDevice>> = Vec::new();
    let (robot, recorder): (Box<dyn Robot>, _) = match args.robot {
        RobotKind::Sim => {
            let recorder = recorder_for(&args, cfg.rate_hz, true, false, None)?;
            let cameras = if recorder.is_some() {
                CameraMode::Thread { hz: cfg.rate_hz }
            } else {
                CameraMode::Off
            };
            (Box::new(SimRobot::new(arm.clone(), cameras)), recorder)
        }
        RobotKind::Ros2 => {
            // Connects (with its countdown on stderr) before the terminal is taken over.
            let (mut robot, joy) = connect_ros2(&args, remap.clone())?;
            extra_devices.extend(joy);
            let cams = ros2_cameras(&mut robot, args.dataset.is_some())?;
            let recorder = recorder_for(&args, cfg.rate_hz, true, false, Some(cams))?;
            (Box::new(robot), recorder)
        }
    };
    let mut guard = run::TerminalGuard::enter().context("cannot set up the terminal")?;
    let (device, feeder) = KeyboardDevice::new(guard.key_mode, HoldWindows::default());
    let mut parts = RuntimeParts::new(robot, cfg.clone(), arm);
    parts.devices.push(Box::new(device));
    // A gamepad on this machine (none in containers: its status says "no gamepad").
    parts
        .devices
        .push(Box::new(crate::input::gamepad::GamepadDevice::start(
            crate::input::gamepad::GamepadConfig {
                remap,
                ..Default::default()
            },
        )));
    parts.devices.extend(extra_devices);
    parts.recorder = recorder;
    parts.task = args.task.clone().unwrap_or_default();
    parts.keep_periods = true;
    let handle = runtime::spawn(parts)?;
    handle.stop_on_signals()?;
    let mut console = Console::new(keymap.value, theme.value, guard.key_mode, &cfg);
    for w in [keymap.warning, theme.warning].into_iter().flatten() {
        console.notices.push(format!(
            "{w}\n  (running on the defaults until the file is fixed)"
        ));
    }
    let ui = run::run_console(&mut guard, &mut console, &feeder, &handle);
    // The keyboard stops vouching (everything released), then the terminal comes back.
    drop(feeder);
    drop(guard);
    handle.stop();
    let exit = handle.join();
    if let Some(p) = &exit.periods {
        let mut v = p.clone();
        v.sort_by(f64::total_cmp);
        eprintln!(
            "untether: console session ended after {} ticks; loop period median {:.3} ms, p99 {:.3} ms, worst {:.3} ms, {} overruns",
            exit.stats.ticks,
            quantile(&v, 0.5) * 1e3,
            quantile(&v, 0.99) * 1e3,
            v.last().copied().unwrap_or(0.0) * 1e3,
            exit.stats.overruns
        );
    }
    ui.context("console terminal I/O failed")?;
    Ok(match exit.reason {
        ExitReason::Panicked(p) => {
            eprintln!("untether: the control loop panicked ({p}); the robot was held");
            1
        }
        _ => 0,
    })
}

/// The teleop config: the named file (fails loudly), else the embedded defaults.
pub fn load_teleop_config(args: &TeleopArgs) -> anyhow::Result<TeleopConfig> {
    Ok(match &args.config {
        Some(p) => TeleopConfig::load(p)?,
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
fn recorder_for(
    args: &TeleopArgs,
    fps: f64,
    default_dir: bool,
    lossless: bool,
    ros_cameras: Option<Vec<(String, u32, u32)>>,
) -> anyhow::Result<Option<Box<dyn RecorderSink>>> {
    use crate::recorder::{reserve_default_dataset_dir, Recorder, RecorderConfig};
    let dir = match (&args.dataset, default_dir) {
        (Some(d), _) => d.clone(),
        (None, true) => {
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            reserve_default_dataset_dir(now)?
        }
        (None, false) => return Ok(None),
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
    cfg.fps = fps.round() as u32;
    cfg.lossless = lossless;
    cfg.remove_if_unused = args.dataset.is_none();
    let (rec, report) =
        Recorder::start(cfg).with_context(|| format!("cannot record into {}", dir.display()))?;
    eprintln!("untether: recording into {}", dir.display());
    if !report.is_empty() {
        eprintln!("untether: {}: {report}", dir.display());
    }
    Ok(Some(Box::new(rec)))
}

/// `--robot ros2`: the ROS config (`--ros-config FILE`, else the embedded defaults), then connect,
/// counting down on stderr until both arms report joint states. Also the `/joy` device when the
/// config enables it.
pub fn connect_ros2(
    args: &TeleopArgs,
    remap: Option<crate::input::gamepad::PadRemap>,
) -> anyhow::Result<(
    crate::robot::ros2::Ros2Robot,
    Option<Box<dyn crate::input::InputDevice>>,
)> {
    use crate::robot::ros2::{stderr_countdown, Ros2Robot, RosConfig};
    let cfg = RosConfig::load_or_default(args.ros_config.as_deref())?;
    eprintln!(
        "untether: ROS 2 on DDS domain {} ({})",
        cfg.domain_id,
        args.ros_config
            .as_ref()
            .map_or("embedded ros.toml".to_string(), |p| p.display().to_string())
    );
    let robot = Ros2Robot::connect(cfg, &mut stderr_countdown)?;
    let joy = robot
        .joy_device()
        .map(|j| Box::new(j.with_remap(remap)) as Box<dyn crate::input::InputDevice>);
    Ok((robot, joy))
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
    let Some(script) = &args.script else {
        anyhow::bail!("--headless needs --script FILE (see docs/HEADLESS.md)");
    };
    let cfg = load_teleop_config(&args)?;
    let arm = load_arm(&args)?;
    let device = ScriptDevice::load(script)?;
    let mut extra_devices: Vec<Box<dyn crate::input::InputDevice>> = Vec::new();
    let (robot, recorder): (Box<dyn Robot>, _) = match args.robot {
        RobotKind::Sim => {
            let recorder = recorder_for(&args, cfg.rate_hz, false, !args.realtime, None)?;
            // Cameras only matter when someone records them; live sessions render off the loop thread.
            let cameras = match (&recorder, args.realtime) {
                (None, _) => CameraMode::Off,
                (Some(_), true) => CameraMode::Thread { hz: cfg.rate_hz },
                (Some(_), false) => CameraMode::OnDemand,
            };
            (Box::new(SimRobot::new(arm.clone(), cameras)), recorder)
        }
        RobotKind::Ros2 => {
            // The keymap's [gamepad] section also remaps /joy.
            let dir = crate::ui::config_file::config_dir();
            let keymap = crate::ui::keymap::load_keymap(args.keymap.as_deref(), dir.as_deref())?;
            let remap = crate::input::gamepad::PadRemap::from_keymap(&keymap.value);
            let (mut robot, joy) = connect_ros2(&args, remap)?;
            extra_devices.extend(joy);
            let cams = ros2_cameras(&mut robot, args.dataset.is_some())?;
            // Wall clock: the recorder must never hold up the loop (lossless is for simulated time).
            let recorder = recorder_for(&args, cfg.rate_hz, false, false, Some(cams))?;
            (Box::new(robot), recorder)
        }
    };
    // A real robot lives on the wall clock: --robot ros2 implies --realtime.
    let realtime = args.realtime || args.robot == RobotKind::Ros2;
    let mut parts = RuntimeParts::new(robot, cfg, arm);
    parts.devices.push(Box::new(device));
    parts.devices.extend(extra_devices);
    parts.recorder = recorder;
    parts.task = args.task.clone().unwrap_or_default();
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
        let mut v = p.clone();
        v.sort_by(f64::total_cmp);
        summary += &format!(
            "; loop period median {:.3} ms, p99 {:.3} ms, worst {:.3} ms, {} overruns",
            quantile(&v, 0.5) * 1e3,
            quantile(&v, 0.99) * 1e3,
            v.last().copied().unwrap_or(0.0) * 1e3,
            s.overruns
        );
    }
    if let Some(c) = &exit.compute {
        let mut v = c.clone();
        v.sort_by(f64::total_cmp);
        summary += &format!(
            "; compute per tick median {:.3} ms, p99 {:.3} ms, worst {:.3} ms",
            quantile(&v, 0.5) * 1e3,
            quantile(&v, 0.99) * 1e3,
            v.last().copied().unwrap_or(0.0) * 1e3
        );
    }
    eprintln!("{summary}");
    if let Some(e) = exit.observer_error {
        anyhow::bail!(e);
    }
    Ok(match exit.reason {
        ExitReason::Quit | ExitReason::InputEnded => 0,
        ExitReason::Stopped => 130,
        ExitReason::Panicked(p) => {
            eprintln!("untether: the control loop panicked ({p}); the robot was held");
            1
        }
    })
}

pub fn run_review(args: ReviewArgs) -> anyhow::Result<i32> {
    crate::review::run::run(args)
}
