//! The link from the control loop to a recorder. The loop builds one `TickRecord` per tick while a take is
//! active and hands it to a `RecorderSink`, which must never block (`crate::recorder` implements it
//! with a bounded channel to its own thread).

use crate::dataset::sidecar::EpisodeLabel;
use crate::robot::CameraFrame;
use crate::runtime::RecordingSnapshot;
/// A notice's severity (the recorder names it through the runtime, its port).
pub use crate::teleop::Level;
use crate::teleop::{ArmSelection, IkStatus, OperateMode, TeleopStatus};
use std::sync::Arc;

/// Per arm, in `observation.teleop` (prefixed `left_` / `right_`): the IK status (0 ok, 1 hold, 2 fail,
/// 3 fallback, 4 homing), the fallback pulling the target back (0/1), the target at a workspace wall
/// (0/1), the arm blocked (0/1), the command's lead over the measured joints (rad), the inverse
/// condition number of the Jacobian (1 isotropic, → 0 at a singularity), the tracker clutch (0/1).
pub const TELEOP_ARM_NAMES: [&str; 7] = [
    "ik",
    "fallback",
    "at_wall",
    "blocked",
    "lead",
    "inv_condition",
    "clutch",
];
/// Then, once: the speed gain, the selection (0 left, 1 right, 2 both), input stale, robot stale, the
/// latched stop (0/1), the mode (0 arm, 1 drive).
pub const TELEOP_NAMES: [&str; 6] = [
    "speed",
    "selected",
    "input_stale",
    "robot_stale",
    "stop",
    "mode",
];
pub const TELEOP_LEN: usize = 2 * TELEOP_ARM_NAMES.len() + TELEOP_NAMES.len();

/// The names of `observation.teleop`'s values, in order.
pub fn teleop_names() -> Vec<String> {
    ["left", "right"]
        .iter()
        .flat_map(|side| TELEOP_ARM_NAMES.iter().map(move |n| format!("{side}_{n}")))
        .chain(TELEOP_NAMES.iter().map(|n| n.to_string()))
        .collect()
}

/// One tick's teleop telemetry (`observation.teleop`), in `teleop_names` order.
pub fn teleop_vector(s: &TeleopStatus) -> [f32; TELEOP_LEN] {
    let b = |x: bool| if x { 1.0 } else { 0.0 };
    let mut v = [0.0f32; TELEOP_LEN];
    for (i, a) in s.arms.iter().enumerate() {
        let o = i * TELEOP_ARM_NAMES.len();
        let ik = match a.ik {
            IkStatus::Ok => 0.0,
            IkStatus::Hold => 1.0,
            IkStatus::Fail => 2.0,
            IkStatus::Fallback => 3.0,
            IkStatus::Homing => 4.0,
        };
        let inv_cond = if a.condition.is_finite() && a.condition >= 1.0 {
            1.0 / a.condition
        } else {
            0.0
        };
        let vals = [
            ik,
            b(a.fallback_active),
            b(a.at_wall),
            b(a.blocked),
            a.lead,
            inv_cond,
            b(a.clutch),
        ];
        for (k, x) in vals.into_iter().enumerate() {
            v[o + k] = if x.is_finite() { x as f32 } else { 0.0 };
        }
    }
    let o = 2 * TELEOP_ARM_NAMES.len();
    let sel = match s.selected {
        ArmSelection::Left => 0.0,
        ArmSelection::Right => 1.0,
        ArmSelection::Both => 2.0,
    };
    let mode = match s.mode {
        OperateMode::Arm => 0.0,
        OperateMode::Drive => 1.0,
    };
    let g = [
        if s.speed.is_finite() { s.speed } else { 0.0 },
        sel,
        b(s.input_stale),
        b(s.robot_stale),
        b(s.stop),
        mode,
    ];
    for (k, x) in g.into_iter().enumerate() {
        v[o + k] = x as f32;
    }
    v
}

/// Everything recorded for one control tick (one dataset frame).
#[derive(Debug, Clone, PartialEq)]
pub struct TickRecord {
    /// Loop time of the tick (s) and tick number.
    pub t: f64,
    pub tick: u64,
    /// Per arm: 6 joints then the normalised gripper (0 closed .. 1 open); left arm first.
    pub state: [f32; 14],
    pub velocity: [f32; 14],
    pub effort: [f32; 14],
    /// What the robot was actually sent (after any backend clamp or refusal), same layout as `state`.
    pub action: [f32; 14],
    /// Base command (linear m/s, angular rad/s) and measured odometry twist.
    pub base_cmd: [f32; 2],
    pub base_odom: [f32; 2],
    /// The robot's measured state was stale on this tick (frozen `state`): the take is flagged.
    pub robot_stale: bool,
    /// The teleop telemetry of this tick (`observation.teleop`, `teleop_names` order).
    pub teleop: [f32; TELEOP_LEN],
    /// The latest frame of each camera, in `Robot::cameras()` order.
    pub frames: Vec<Arc<CameraFrame>>,
}

/// Commands from the loop / console to the recorder.
#[derive(Debug, Clone, PartialEq)]
pub enum RecorderCommand {
    /// Start a take with this language task.
    Start {
        task: String,
    },
    Frame(Box<TickRecord>),
    /// Stop the take and save it as an episode.
    Stop,
    /// Drop the take in progress, or (when idle) the episode saved last, if no take started since.
    Discard,
    SetTask(String),
    /// Label a saved episode (or clear its label); kept in the dataset's notes (`dataset::sidecar`).
    Label {
        episode: u64,
        label: EpisodeLabel,
    },
    /// Mark / unmark a saved episode for deletion (applied with a safe rewrite on `ApplyDeletions`).
    MarkDelete {
        episode: u64,
        marked: bool,
    },
    ApplyDeletions,
    /// Stop any take (saving it), flush and close every file. Sent on every exit path.
    Finalize,
}

/// What the recorder tells the loop on its own, between commands: an error the operator must see (a
/// full disk, a failed save), and whether it ended a take the core still believes is running.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderNotice {
    pub level: Level,
    pub text: String,
    /// The take this ended (or refused to start): the n-th `Start` the recorder received, from 1. The
    /// loop lowers the core's recording flag unless it has sent a newer `Start` since.
    pub ended_take: Option<u64>,
    /// What became of a take that ended (stopped by the loop or by the recorder itself): the loop
    /// cues it (saved, or not saved) and opens the label window of a saved one.
    pub outcome: Option<TakeOutcome>,
}

/// A take's end as the recorder saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TakeOutcome {
    /// Saved (durably committed) as this episode.
    Saved { episode: u64 },
    /// Nothing was saved: refused (slower than `[recording] min_rate_hz` with `refuse_slow`), empty,
    /// or lost (a failed save, a dead encoder).
    NotSaved,
}

pub trait RecorderSink: Send {
    /// Never blocks.
    fn send(&mut self, cmd: RecorderCommand);
    /// The recorder's state for the console.
    fn snapshot(&self) -> RecordingSnapshot;
    /// Notices since the last call. Never blocks.
    fn take_notices(&mut self) -> Vec<RecorderNotice> {
        Vec::new()
    }
    /// The end of the session (after the robot's hold): save any take, close every file and wait for
    /// that. Returns what the session lost or failed to save, one line each (empty: all saved).
    fn finish(&mut self) -> Vec<String> {
        self.send(RecorderCommand::Finalize);
        Vec::new()
    }
}
