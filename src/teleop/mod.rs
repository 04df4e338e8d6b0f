//! The pure teleop core: `step(&mut TeleopState, &InputSnapshot, &Feedback, now) -> (Commands, status)`.
//! No I/O, no clock reads, no terminal, no ROS: time is an argument. Everything safety-relevant (joint
//! limits, workspace box, IK fallback, deadman, staleness, recording state) lives here.

pub mod arm;
pub mod config;
pub mod coupling;
pub mod cues;
pub mod drive;
pub mod force;
pub mod label;
pub mod replay;
pub mod rhythm;
pub mod step;
pub mod task;
pub mod tracker;
pub mod types;

pub use config::TeleopConfig;
pub use label::{LabelStatus, TakeVerdict};
pub use step::{deadzone, step, TeleopError, TeleopState};
pub use types::*;
