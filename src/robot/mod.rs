//! The robot behind a small trait: arms, grippers, base and cameras. The simulator (`sim`) is the
//! embedded default; the ROS 2 backend (`ros2`) implements the same trait. Implementations never block
//! the caller: commands are queued, state reads return the latest values received.

pub mod ros2;

pub use crate::input::script::SimFault;
use crate::teleop::{ArmCommand, Side};
use std::sync::Arc;

/// Measured state of one arm.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmReading {
    pub q: [f64; 6],
    pub dq: [f64; 6],
    pub effort: [f64; 6],
    /// Gripper motor joint (rad), its velocity and effort.
    pub gripper: f64,
    pub gripper_dq: f64,
    pub gripper_effort: f64,
    /// When this state was measured (s, the caller's clock as passed to `poll`).
    pub stamp: f64,
}

/// Measured state of the mobile base.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseState {
    /// Odometry twist (m/s, rad/s) and pose (m, m, rad).
    pub v: f64,
    pub w: f64,
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub stamp: f64,
}

/// One RGB camera image, rgb8, row-major, `width * height * 3` bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrame {
    /// Camera name as in SPEC §1 (`cam_high`, `cam_left_wrist`, `cam_right_wrist`).
    pub camera: String,
    pub width: u32,
    pub height: u32,
    pub rgb: Arc<Vec<u8>>,
    /// Capture time (s, caller's clock) and the camera's own frame counter.
    pub stamp: f64,
    pub seq: u64,
}

/// Health of one input stream (topic), for the console.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamHealth {
    pub name: String,
    /// Seconds since the last message, `None` if none arrived yet.
    pub age_s: Option<f64>,
    /// Messages per second over the last second or so (accepted ones only).
    pub rate_hz: f64,
    /// Messages that arrived but were refused (NaN, missing joints, bad image encoding); they do
    /// not count for `age_s` or `rate_hz`.
    pub rejected: u64,
}

/// The latest wrist force/torque sample of one arm (`geometry_msgs/WrenchStamped`, sensor frame,
/// offset- and gravity-compensated by its driver).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WrenchState {
    pub force: [f64; 3],
    pub torque: [f64; 3],
    /// When it was received (s, the caller's clock as passed to `poll`).
    pub stamp: f64,
}

/// Everything measured, as of the last `poll`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RobotState {
    pub arms: [Option<ArmReading>; 2],
    pub base: Option<BaseState>,
    /// Per arm: the F/T sensor's latest sample, `None` without a sensor (or none received yet).
    pub wrench: [Option<WrenchState>; 2],
}

#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("robot backend: {0}")]
    Backend(String),
    #[error("timed out after {waited_s:.1} s waiting for {what}")]
    Timeout { what: String, waited_s: f64 },
}

pub trait Robot: Send {
    /// A short name for the console ("sim", "ros2").
    fn name(&self) -> &str;
    /// Camera names this robot provides, in a fixed order.
    fn cameras(&self) -> Vec<String>;
    /// Advance to `now` (the simulator integrates its physics here) and return the latest measured state.
    fn poll(&mut self, now: f64) -> RobotState;
    /// Command the six arm joints (rad). Must not block. Returns the joints actually sent to the arm
    /// (after any backend limit), `None` when the command was refused: the recorded `action` is this.
    fn command_arm(&mut self, side: Side, q: &[f64; 6]) -> Option<[f64; 6]>;
    /// Command the gripper motor joint (rad). Must not block.
    fn command_gripper(&mut self, side: Side, g: f64);
    /// Command the base twist (m/s, rad/s). Must not block.
    fn command_base(&mut self, v: f64, w: f64);
    /// The latest frame of every camera (cheap: frames are shared). Must not block.
    fn latest_frames(&mut self) -> Vec<Arc<CameraFrame>>;
    /// Per-stream health (empty for a robot that has no streams to go stale).
    fn health(&self, now: f64) -> Vec<StreamHealth>;
    /// Stop everything where it is: arms and grippers keep their last *commanded* goals (a held object
    /// stays held, a P-loop arm does not sag again), the measured pose only where nothing was commanded
    /// yet; base zero. Called on every exit path. Returns what it commanded, per arm.
    fn hold(&mut self) -> [Option<ArmCommand>; 2];
    /// Why the robot's measured state is stale right now (e.g. "joint_states silent for 0.25 s"),
    /// `None` when fresh. The runtime feeds this into `Feedback::robot_stale`: arms hold, base zero.
    fn stale(&self, _now: f64) -> Option<String> {
        None
    }
    /// Contacts the robot reports this instant (the simulator: `"left-right"`, `"left-table"`, …).
    fn contacts(&self) -> Vec<String> {
        Vec::new()
    }
    /// Inject a simulated fault (headless scripts); a real robot refuses.
    fn inject(&mut self, fault: &SimFault) -> Result<(), String> {
        Err(format!(
            "the {} robot cannot simulate faults ({fault:?}); use --robot sim",
            self.name()
        ))
    }
    /// Operator messages from the backend since the last call (warnings, stale / recovered notices).
    fn take_messages(&mut self) -> Vec<crate::teleop::Message> {
        Vec::new()
    }
}

pub mod sim;
pub use sim::{CameraMode, SimRobot};
