//! The link from the control loop to a recorder. The loop builds one `TickRecord` per tick while a take is
//! active and hands it to a `RecorderSink`, which must never block (`crate::recorder` implements it
//! with a bounded channel to its own thread).

use crate::dataset::sidecar::EpisodeLabel;
use crate::robot::CameraFrame;
use crate::runtime::RecordingSnapshot;
use std::sync::Arc;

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

pub trait RecorderSink: Send {
    /// Never blocks.
    fn send(&mut self, cmd: RecorderCommand);
    /// The recorder's state for the console.
    fn snapshot(&self) -> RecordingSnapshot;
}
