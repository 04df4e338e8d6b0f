//! `untether replay DIR --episode N`: loads the episode's recorded joint commands (`action`, the
//! recorder's 14 joints) and runs the teleop session (console, or headless) with the core replaying
//! them (`teleop::replay`) on the simulator or, with `--robot ros2`, the robot. Wiring only.

use crate::cli::{InputKind, ReplayArgs, ReplayEndArg, TeleopArgs};
use crate::dataset::read::Dataset;
use crate::recorder::features::joint_names;
use crate::teleop::replay::{ReplayEnd, ReplayPlan};
use anyhow::Context;
use std::sync::Arc;

pub fn run(args: ReplayArgs) -> anyhow::Result<i32> {
    let session = TeleopArgs {
        robot: args.robot,
        headless: args.headless,
        script: args.script.clone(),
        trace: args.trace.clone(),
        max_session_s: 86_400.0,
        realtime: args.realtime,
        dataset: None,
        task: None,
        config: args.config.clone(),
        robot_description: args.robot_description.clone(),
        ros_config: args.ros_config.clone(),
        keymap: args.keymap.clone(),
        theme: args.theme.clone(),
        input: InputKind::Pad,
        mapping: None,
        operator: None,
    };
    let arm = super::teleop::load_arm(&session)?;
    let mut plan = load_plan(&args, &arm)?;
    plan.quit_when_done = args.headless;
    // Refused here, before any robot is connected (the core checks again, with the ease-in's path).
    plan.validate(&arm)
        .map_err(|e| anyhow::anyhow!("replay refused: {e}"))?;
    if args.headless {
        super::teleop::run_headless_with(session, Some(plan))
    } else {
        super::teleop::run_console_with(session, Some(plan))
    }
}

/// The episode's `action` rows as both arms' joints and grippers.
fn load_plan(args: &ReplayArgs, arm: &crate::kinematics::ArmModel) -> anyhow::Result<ReplayPlan> {
    let dir = &args.dir;
    let ds = Dataset::open(dir).with_context(|| format!("cannot open {}", dir.display()))?;
    let Some(ep) = ds
        .episodes
        .iter()
        .find(|e| e.episode_i64() == args.episode as i64)
        .cloned()
    else {
        anyhow::bail!(
            "{}: no episode {} (the dataset has {} episodes{})",
            dir.display(),
            args.episode,
            ds.episodes.len(),
            match ds.episodes.len() {
                0 => String::new(),
                n => format!(": 0 to {}", n - 1),
            }
        );
    };
    let want = joint_names(arm);
    let Some(feature) = ds.info.features.get("action") else {
        anyhow::bail!(
            "{}: no `action` feature to replay (replay needs the {} joints {} … {})",
            dir.display(),
            want.len(),
            want[0],
            want[want.len() - 1]
        );
    };
    let names = feature.dim_names();
    if names != want {
        anyhow::bail!(
            "{}: its action is not the two arms' joints this robot replays: it is [{}], a replay needs [{}]",
            dir.display(),
            if names.is_empty() {
                format!("{} unnamed values", feature.dim())
            } else {
                names.join(", ")
            },
            want.join(", ")
        );
    }
    let data = ds
        .load_episode(&ep)
        .with_context(|| format!("cannot read episode {} of {}", args.episode, dir.display()))?;
    let Some(action) = data.column("action") else {
        anyhow::bail!(
            "{}: episode {} has no action column in its data file",
            dir.display(),
            args.episode
        );
    };
    let frames: Vec<[[f64; 7]; 2]> = (0..action.len())
        .map(|k| {
            let r = action.row(k);
            // Six joints, then the gripper as LeRobot stores it (0 closed .. 1 open): the motor joint.
            std::array::from_fn(|a| {
                std::array::from_fn(|j| match j {
                    6 => arm.gripper.denormalise(r[a * 7 + 6] as f64),
                    _ => r[a * 7 + j] as f64,
                })
            })
        })
        .collect();
    Ok(ReplayPlan {
        episode: args.episode,
        fps: ds.fps,
        frames: Arc::new(frames),
        end: match args.end {
            ReplayEndArg::Sleep => ReplayEnd::Sleep,
            ReplayEndArg::Home => ReplayEnd::Home,
            ReplayEndArg::Hold => ReplayEnd::Hold,
        },
        quit_when_done: false,
    })
}
