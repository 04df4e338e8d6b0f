//! What the control loop publishes for the console after each tick (the UI renders only from these).

use crate::dataset::sidecar::EpisodeFlag;
use crate::input::DeviceStatus;
use crate::robot::StreamHealth;
use crate::teleop::{Message, TeleopStatus};

/// Timing of the control loop, measured by the loop itself.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopStats {
    /// Ticks since start.
    pub ticks: u64,
    /// Measured rate over the last second (Hz).
    pub rate_hz: f64,
    /// Period statistics over a recent window (s).
    pub period_median: f64,
    pub period_p99: f64,
    /// Worst period since start (s).
    pub period_worst: f64,
    /// Ticks whose deadline was missed by more than one period (skipped).
    pub overruns: u64,
    /// Compute time of the last tick (s).
    pub compute_last: f64,
}

/// One row of the episode list.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    pub index: u64,
    pub length: u64,
    pub duration_s: f64,
    pub task: String,
    /// "success", "failure" or empty.
    pub label: String,
    /// Measured recording rate (frames per second of wall time).
    pub rate_hz: f64,
    /// Flags such as "slow" (rate below 90 % of fps), "camera stall", "marked for deletion".
    pub flags: Vec<EpisodeFlag>,
}

/// Recorder state as the console shows it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordingSnapshot {
    /// Dataset folder, when recording is configured.
    pub dataset: Option<String>,
    pub task: String,
    /// A take is in progress.
    pub active: bool,
    /// Seconds and frames in the current take.
    pub take_s: f64,
    pub take_frames: u64,
    /// Frames waiting for the encoder (backlog).
    pub encode_lag_frames: u64,
    pub episodes: Vec<EpisodeRow>,
    /// Last recorder error, shown until the next success.
    pub error: Option<String>,
    /// Free space on the dataset's filesystem (bytes), measured by the recorder thread about once a
    /// second; `None` before the first reading or when it cannot be read.
    pub free_bytes: Option<u64>,
}

/// Everything the console draws, published by the loop after every tick (the UI keeps only the latest).
#[derive(Debug, Clone, PartialEq)]
pub struct ConsoleSnapshot {
    pub robot: String,
    pub status: TeleopStatus,
    pub loop_stats: LoopStats,
    pub devices: Vec<DeviceStatus>,
    pub health: Vec<StreamHealth>,
    pub recording: RecordingSnapshot,
    /// Operator messages since start, newest last (bounded; the loop keeps the last few hundred).
    pub messages: Vec<(f64, Message)>,
}
