//! The binary's edge: builds the robot, input devices, recorder and UI for a subcommand and runs them.
//! (Filled in by the runtime, dataset and review work; see docs/ARCHITECTURE.md.)

use crate::cli::{DatasetCommand, ReviewArgs, RobotKind, TeleopArgs};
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
    let recorder = recorder_for(&args, cfg.rate_hz, true, false)?;
    let robot: Box<dyn Robot> = match args.robot {
        RobotKind::Sim => {
            let cameras = if recorder.is_some() {
                CameraMode::Thread { hz: cfg.rate_hz }
            } else {
                CameraMode::Off
            };
            Box::new(SimRobot::new(arm.clone(), cameras))
        }
        RobotKind::Ros2 => anyhow::bail!("--robot ros2 is not available in this build yet"),
    };
    let mut guard = run::TerminalGuard::enter().context("cannot set up the terminal")?;
    let (device, feeder) = KeyboardDevice::new(guard.key_mode, HoldWindows::default());
    let mut parts = RuntimeParts::new(robot, cfg.clone(), arm);
    parts.devices.push(Box::new(device));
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
) -> anyhow::Result<Option<Box<dyn RecorderSink>>> {
    use crate::dataset::{default_dataset_dir, Recorder, RecorderConfig};
    let dir = match (&args.dataset, default_dir) {
        (Some(d), _) => d.clone(),
        (None, true) => {
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            default_dataset_dir(now)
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
        RobotKind::Ros2 => anyhow::bail!("--robot ros2 is not available in this build yet"),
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

/// `untether teleop --headless --script FILE [--trace FILE] [--realtime]`: the same control loop
/// without the TUI, driven by a script, on a simulated clock unless `--realtime`.
pub fn run_headless(args: TeleopArgs) -> anyhow::Result<i32> {
    let Some(script) = &args.script else {
        anyhow::bail!("--headless needs --script FILE (see docs/HEADLESS.md)");
    };
    let cfg = load_teleop_config(&args)?;
    let arm = load_arm(&args)?;
    let device = ScriptDevice::load(script)?;
    let recorder = recorder_for(&args, cfg.rate_hz, false, !args.realtime)?;
    let robot: Box<dyn Robot> = match args.robot {
        RobotKind::Sim => {
            // Cameras only matter when someone records them; live sessions render off the loop thread.
            let cameras = match (&recorder, args.realtime) {
                (None, _) => CameraMode::Off,
                (Some(_), true) => CameraMode::Thread { hz: cfg.rate_hz },
                (Some(_), false) => CameraMode::OnDemand,
            };
            Box::new(SimRobot::new(arm.clone(), cameras))
        }
        RobotKind::Ros2 => {
            anyhow::bail!("--robot ros2 is not available in this build yet")
        }
    };
    let mut parts = RuntimeParts::new(robot, cfg, arm);
    parts.devices.push(Box::new(device));
    parts.recorder = recorder;
    parts.task = args.task.clone().unwrap_or_default();
    parts.keep_periods = args.realtime;
    parts.clock = if args.realtime {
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

pub fn run_dataset(cmd: DatasetCommand) -> anyhow::Result<i32> {
    match cmd {
        DatasetCommand::Check { dir, json } => crate::dataset::check::run_cli(&dir, json),
        DatasetCommand::Info { dir, json } => crate::dataset::info::run_info(&dir, json),
        DatasetCommand::Delete { dir, episodes, out } => {
            crate::dataset::delete::run_delete(&dir, &episodes, out.as_deref())
        }
    }
}
