//! The values that cross the teleop core's boundary: what comes in (an input snapshot, measured robot
//! state, the time) and what goes out (commands, effects, operator messages, a status snapshot for the
//! console). Plain data, serialisable, no behaviour beyond small helpers.

use super::config::{DriveMapping, TrackerMapping};
use serde::{Deserialize, Serialize};

/// The two arms. Index 0 = left, 1 = right everywhere (arrays, state vectors, topics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Left,
    Right,
}

impl Side {
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];
    pub fn index(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
    /// As the operator messages spell it: "LEFT", "RIGHT".
    pub fn upper(self) -> &'static str {
        match self {
            Side::Left => "LEFT",
            Side::Right => "RIGHT",
        }
    }
}

/// Which arm(s) the sticks drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArmSelection {
    Left,
    Right,
    Both,
}

impl ArmSelection {
    pub fn includes(self, side: Side) -> bool {
        matches!(
            (self, side),
            (ArmSelection::Both, _)
                | (ArmSelection::Left, Side::Left)
                | (ArmSelection::Right, Side::Right)
        )
    }
    pub fn name(self) -> &'static str {
        match self {
            ArmSelection::Left => "left",
            ArmSelection::Right => "right",
            ArmSelection::Both => "both",
        }
    }
}

/// PS4 buttons (names as in scripts, keymaps and the ROS joy node's DualShock 4 layout).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Button {
    #[serde(alias = "x")]
    Cross,
    Circle,
    Triangle,
    Square,
    L1,
    R1,
    L2,
    R2,
    Share,
    Options,
    Ps,
    L3,
    R3,
    DpadUp,
    DpadDown,
    DpadLeft,
    DpadRight,
}

impl Button {
    pub const ALL: [Button; 17] = [
        Button::Cross,
        Button::Circle,
        Button::Triangle,
        Button::Square,
        Button::L1,
        Button::R1,
        Button::L2,
        Button::R2,
        Button::Share,
        Button::Options,
        Button::Ps,
        Button::L3,
        Button::R3,
        Button::DpadUp,
        Button::DpadDown,
        Button::DpadLeft,
        Button::DpadRight,
    ];
    fn bit(self) -> u32 {
        1 << (self as u32)
    }
    /// Every button name, comma separated (for error messages that list the valid ones).
    pub fn names() -> String {
        Button::ALL
            .iter()
            .map(|b| b.name())
            .collect::<Vec<_>>()
            .join(", ")
    }
    pub fn name(self) -> &'static str {
        match self {
            Button::Cross => "cross",
            Button::Circle => "circle",
            Button::Triangle => "triangle",
            Button::Square => "square",
            Button::L1 => "l1",
            Button::R1 => "r1",
            Button::L2 => "l2",
            Button::R2 => "r2",
            Button::Share => "share",
            Button::Options => "options",
            Button::Ps => "ps",
            Button::L3 => "l3",
            Button::R3 => "r3",
            Button::DpadUp => "dpad_up",
            Button::DpadDown => "dpad_down",
            Button::DpadLeft => "dpad_left",
            Button::DpadRight => "dpad_right",
        }
    }
    /// The name printed on a PS4 pad ("R2", "D-pad ↑"), for hints shown to the operator.
    pub fn label(self) -> &'static str {
        match self {
            Button::Cross => "Cross",
            Button::Circle => "Circle",
            Button::Triangle => "Triangle",
            Button::Square => "Square",
            Button::L1 => "L1",
            Button::R1 => "R1",
            Button::L2 => "L2",
            Button::R2 => "R2",
            Button::Share => "Share",
            Button::Options => "Options",
            Button::Ps => "PS",
            Button::L3 => "L3",
            Button::R3 => "R3",
            Button::DpadUp => "D-pad ↑",
            Button::DpadDown => "D-pad ↓",
            Button::DpadLeft => "D-pad ←",
            Button::DpadRight => "D-pad →",
        }
    }
    pub fn from_name(s: &str) -> Option<Button> {
        let s = s.to_ascii_lowercase();
        if s == "x" {
            return Some(Button::Cross);
        }
        Button::ALL.into_iter().find(|b| b.name() == s)
    }
}

/// Stick axes; +1 = left / up, as the ROS joy node reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    LeftX,
    LeftY,
    RightX,
    RightY,
}

impl Axis {
    pub const ALL: [Axis; 4] = [Axis::LeftX, Axis::LeftY, Axis::RightX, Axis::RightY];
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        match self {
            Axis::LeftX => "left_x",
            Axis::LeftY => "left_y",
            Axis::RightX => "right_x",
            Axis::RightY => "right_y",
        }
    }
    pub fn from_name(s: &str) -> Option<Axis> {
        Axis::ALL
            .into_iter()
            .find(|a| a.name() == s.to_ascii_lowercase())
    }
}

/// Held buttons as a bit set.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ButtonSet(pub u32);

impl ButtonSet {
    pub fn contains(self, b: Button) -> bool {
        self.0 & b.bit() != 0
    }
    pub fn set(&mut self, b: Button, held: bool) {
        if held {
            self.0 |= b.bit();
        } else {
            self.0 &= !b.bit();
        }
    }
    pub fn with(mut self, b: Button) -> Self {
        self.set(b, true);
        self
    }
    /// Buttons held now that were not held in `before` (rising edges).
    pub fn pressed_since(self, before: ButtonSet) -> ButtonSet {
        ButtonSet(self.0 & !before.0)
    }
    pub fn iter(self) -> impl Iterator<Item = Button> {
        Button::ALL.into_iter().filter(move |b| self.contains(*b))
    }
}

/// The state of a (possibly virtual) gamepad: raw stick values in [-1, 1] (no deadzone applied yet:
/// the core applies the one deadzone) and held buttons.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PadState {
    pub axes: [f64; 4],
    pub buttons: ButtonSet,
}

impl PadState {
    pub fn axis(&self, a: Axis) -> f64 {
        self.axes[a.index()]
    }
    pub fn held(&self, b: Button) -> bool {
        self.buttons.contains(b)
    }
}

/// Discrete, one-shot operator actions (from keyboard keys, the UI, or resolved from pad edges).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "action", content = "arg")]
pub enum CoreAction {
    SelectArm(ArmSelection),
    SpeedUp,
    SpeedDown,
    ToggleRecording,
    DiscardTake,
    /// Discard the take (or the last saved episode, while it can be undone) and record the same
    /// episode index again at once (scripts: `{"action":"rerecord"}`).
    Rerecord,
    /// Pause / resume the session's rhythm: no take stops at the limit or starts after the reset
    /// (scripts: `{"action":"pause"}`).
    #[serde(rename = "pause")]
    TogglePause,
    /// Smooth joint-space move of the given arm(s) to the home pose.
    Home(ArmSelection),
    /// Home whatever is selected (the Options button).
    HomeSelected,
    /// Smooth joint-space move to the sleep pose.
    Sleep(ArmSelection),
    /// Latched stop: every arm holds where it is, the base is zero, home/sleep moves are cancelled,
    /// and nothing moves until `Resume` (scripts: `{"action":"stop"}`; `"hold"` is accepted too).
    #[serde(alias = "hold")]
    Stop,
    /// Ends a latched stop (scripts: `{"action":"resume"}`).
    Resume,
    /// Tracker mode: toggles the arm's clutch latch (the keyboard's clutch; L1 / R1 held also engage).
    ToggleClutch(Side),
    /// Tracker mode: sets the tracker frame's yaw so the current hand heading is robot forward.
    ForwardReset,
    /// Tracker mode: switches the mapping (every clutch must be pressed again).
    SetMapping(TrackerMapping),
    /// Starts the human-fixed mapping's calibration sweep for this arm.
    Calibrate(Side),
    /// Accepts the sweep's fit (refused, with the reason, when a quality gate fails).
    CalibrateAccept,
    /// Drops the sweep.
    CalibrateCancel,
    /// Arm ↔ Drive mode (the foot double-tap does the same; L3 on the pad).
    ToggleDrive,
    /// Drive mode's mapping: the stencil or the thumbs-up gesture.
    SetDriveMapping(DriveMapping),
    /// Starts the stencil's 7-point calibration (`CalibrateAccept` takes each point,
    /// `CalibrateCancel` drops it).
    StencilCalibrate,
    /// Starts / stops recording the tap template (the keyboard's latch; D-pad left held does the same).
    TapRecord,
    /// Starts / stops testing the tap template (D-pad right held does the same).
    TapTest,
    /// Two-arm coupling from one pad: none, rigid or mirror (scripts:
    /// `{"action":"coupling","arg":"rigid"}`; docs/TELEOP.md "Two arms from one pad").
    Coupling(Coupling),
    /// The next coupling: none → rigid → mirror → none (`u`; L1 + R1 held and D-pad right on the pad).
    CouplingNext,
    /// The verdict on the take just saved, within its label window (`teleop::label`; scripts:
    /// `{"action":"label_take","arg":"success"}`, `failure`, `delete`).
    LabelTake(super::label::TakeVerdict),
    /// Between takes: the next / previous task of `[recording] tasks` becomes the task of the takes
    /// that follow (`teleop::task`; R2 + D-pad up / down on the pad; scripts:
    /// `{"action":"task","arg":"next"}` or `"previous"`).
    Task(super::task::TaskPick),
}

/// How one pad drives the two arms: each selected arm on its own (`none`), both end effectors as
/// one rigid body about their midpoint frame (`rigid`), or the right arm as the mirror image of the
/// left across the robot's sagittal plane (`mirror`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coupling {
    #[default]
    None,
    Rigid,
    Mirror,
}

impl Coupling {
    pub fn name(self) -> &'static str {
        match self {
            Coupling::None => "none",
            Coupling::Rigid => "rigid",
            Coupling::Mirror => "mirror",
        }
    }
    /// none → rigid → mirror → none.
    pub fn next(self) -> Coupling {
        match self {
            Coupling::None => Coupling::Rigid,
            Coupling::Rigid => Coupling::Mirror,
            Coupling::Mirror => Coupling::None,
        }
    }
}

/// The coupling this tick, for the console and the trace.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CouplingStatus {
    pub mode: Coupling,
    /// Mirror: the right arm is still easing toward the mirror of the left (the left holds).
    pub easing: bool,
    /// The pair held this tick because one arm could not follow (both hold, the coupling is kept).
    pub holding: bool,
}

/// Everything the core sees from the operator on one tick.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InputSnapshot {
    pub pad: PadState,
    /// When the device last vouched for `pad` (seconds, same clock as `now`). `None`: no device, or
    /// the device was lost. Older than `input.staleness_s` counts as all-released.
    pub stamp: Option<f64>,
    /// One-shot actions since the last tick, in order.
    pub actions: Vec<CoreAction>,
    /// 6-DoF tracker sensors (pose teleoperation, SPEC §6), when a tracker source is configured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker: Option<TrackerSnapshot>,
}

/// What a 6-DoF tracker sensor is strapped to (SPEC §6). A hand is either a pair (index + thumb) or a
/// single rigid body (`left_hand` / `right_hand`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorRole {
    LeftIndex,
    LeftThumb,
    RightIndex,
    RightThumb,
    Foot,
    Chest,
    LeftHand,
    RightHand,
}

impl SensorRole {
    pub const ALL: [SensorRole; 8] = [
        SensorRole::LeftIndex,
        SensorRole::LeftThumb,
        SensorRole::RightIndex,
        SensorRole::RightThumb,
        SensorRole::Foot,
        SensorRole::Chest,
        SensorRole::LeftHand,
        SensorRole::RightHand,
    ];
    pub fn index(self) -> usize {
        self as usize
    }
    pub fn name(self) -> &'static str {
        match self {
            SensorRole::LeftIndex => "left_index",
            SensorRole::LeftThumb => "left_thumb",
            SensorRole::RightIndex => "right_index",
            SensorRole::RightThumb => "right_thumb",
            SensorRole::Foot => "foot",
            SensorRole::Chest => "chest",
            SensorRole::LeftHand => "left_hand",
            SensorRole::RightHand => "right_hand",
        }
    }
    pub fn from_name(s: &str) -> Option<SensorRole> {
        SensorRole::ALL.into_iter().find(|r| r.name() == s)
    }
    /// Every role name, comma separated (for error messages).
    pub fn names() -> String {
        SensorRole::ALL
            .iter()
            .map(|r| r.name())
            .collect::<Vec<_>>()
            .join(", ")
    }
    /// The arm a hand sensor drives (`None` for foot and chest).
    pub fn side(self) -> Option<Side> {
        match self {
            SensorRole::LeftIndex | SensorRole::LeftThumb | SensorRole::LeftHand => {
                Some(Side::Left)
            }
            SensorRole::RightIndex | SensorRole::RightThumb | SensorRole::RightHand => {
                Some(Side::Right)
            }
            SensorRole::Foot | SensorRole::Chest => None,
        }
    }
}

/// Health of one tracker sensor (SPEC §6, the faults G4 met). Anything but `Ok` holds what it drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorState {
    Ok,
    /// No sample for longer than `tracker.stale_s` (150 ms).
    Stale,
    /// `tracker.frozen_samples` (12) bit-identical samples in a row: a lost radio link.
    Frozen,
    /// z jumped to ≈ −z with x and y continuous: the magnetic hemisphere flipped.
    Flipped,
    /// Never heard, or silent for longer than `tracker.lost_s`.
    Lost,
}

impl SensorState {
    pub fn name(self) -> &'static str {
        match self {
            SensorState::Ok => "ok",
            SensorState::Stale => "stale",
            SensorState::Frozen => "frozen",
            SensorState::Flipped => "flipped",
            SensorState::Lost => "lost",
        }
    }
}

/// The latest sample of one sensor and its health, as the core sees it on a tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorReading {
    /// Position (m) in the tracker frame, as the sensor reported it.
    pub p: [f64; 3],
    /// Orientation as a unit quaternion [x, y, z, w] in the tracker frame.
    pub q: [f64; 4],
    pub state: SensorState,
    /// Seconds since the latest sample arrived (same clock as `now`; infinite when never heard).
    pub age: f64,
    /// Samples per second over the last second.
    pub rate_hz: f64,
    /// Samples received so far.
    pub count: u64,
}

/// Every configured tracker sensor on one tick, indexed by `SensorRole::index()` (`None`: that role
/// is not part of this source).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackerSnapshot {
    pub sensors: [Option<SensorReading>; 8],
    /// The foot-tap detector, run by the tracker source at the sensor rate (none without a foot).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tap: Option<TapStatus>,
}

/// What the tap detector does now.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TapRoutine {
    /// No template yet: record one.
    #[default]
    NoTemplate,
    /// Capturing the template (the record button is held).
    Recording,
    /// A template was recorded (or a test failed): test it before it toggles anything.
    Untested,
    /// Scoring the operator's taps against the template (the test button is held).
    Testing,
    /// Detecting continuously.
    Operational,
}

/// The outcome of a record or test routine, told once (the core turns it into a message).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum TapOutcome {
    Recorded {
        samples: usize,
        seconds: f64,
    },
    /// The recording was refused: too short, too long, flat (the foot hardly moved) or the foot
    /// sensor went bad while recording.
    Refused {
        why: TapRefusal,
    },
    Tested {
        best: f64,
        passed: bool,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TapRefusal {
    TooShort,
    TooLong,
    Flat,
    FootBad,
    /// A test without a template.
    NoTemplate,
}

impl std::fmt::Display for TapRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(match self {
            TapRefusal::TooShort => "too short: hold the record button through both taps",
            TapRefusal::TooLong => "too long: release the record button right after the second tap",
            TapRefusal::Flat => {
                "the foot hardly moved: tap twice, firmly, lifting the foot a few cm"
            }
            TapRefusal::FootBad => "the foot sensor was not healthy: check it and record again",
            TapRefusal::NoTemplate => {
                "no template to test: record one first (hold D-pad left, or p, and tap twice)"
            }
        })
    }
}

/// The foot-tap detector's state for the core, the console and the trace.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TapStatus {
    pub routine: TapRoutine,
    /// The latest matched-filter score (0..1), live.
    pub score: f64,
    /// Detections since the start (the core toggles the mode on each new one).
    pub detections: u64,
    /// When the last one was detected (s, the loop clock).
    pub last_detection: Option<f64>,
    /// Samples in the template (0: none).
    pub template_samples: usize,
    /// False while the foot sensor is stale, frozen, flipped or lost: nothing is detected.
    pub enabled: bool,
    /// The latest record/test outcome and its sequence number (1, 2, …; 0 = none yet).
    pub outcome: Option<TapOutcome>,
    pub outcome_seq: u64,
}

/// What the core asks the tap detector to do (an effect the runtime hands to the tracker source).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TapCommand {
    StartRecord,
    StopRecord,
    StartTest,
    StopTest,
}

/// Arm teleoperation or driving the base (SPEC §6 "Driving"): in Drive mode the arms hold.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OperateMode {
    #[default]
    Arm,
    Drive,
}

impl OperateMode {
    pub fn name(self) -> &'static str {
        match self {
            OperateMode::Arm => "arm",
            OperateMode::Drive => "drive",
        }
    }
}

/// A calibrated stencil (SPEC §6): seven points in the robot frame, in [`STENCIL_POINTS`] order.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StencilPoints {
    pub points: [[f64; 3]; 7],
}

/// The stencil calibration's points, in order: what to point at, and with what.
pub const STENCIL_POINTS: [&str; 7] = [
    "the black centre (hand)",
    "the forward bound (hand)",
    "the back bound (hand)",
    "the left bound (hand)",
    "the right bound (hand)",
    "the turn-left spot (foot)",
    "the turn-right spot (foot)",
];

/// Which part of the stencil the fingertip is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StencilZone {
    /// Black: nothing moves.
    Centre,
    /// Grey: one axis (forward/back, or turning).
    Band,
    /// White: both.
    Corner,
    /// Above or below the board by more than `drive.plane_tolerance_m`: it does not count.
    Off,
}

/// Drive mode now, for the console and the trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveStatus {
    pub mapping: DriveMapping,
    /// The gesture's command (fractions of full speed, −1..1): forward and turn-left positive.
    pub v: f64,
    pub w: f64,
    /// The stencil zone under the fingertip (stencil only).
    pub zone: Option<StencilZone>,
    /// How long (s) the current command has persisted, against `drive.persistence_s`.
    pub persisted_s: f64,
    /// The command passed the persistence gate (the base may move while the deadman is held).
    pub active: bool,
    /// Why nothing drives (no calibration, a bad sensor, …).
    pub note: Option<String>,
}

/// The stencil calibration in progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StencilCalibStatus {
    /// The point to take next (0-based, of `STENCIL_POINTS`).
    pub step: usize,
    /// The sensor that takes it, where it is now (robot frame), when it is healthy.
    pub at: Option<[f64; 3]>,
    pub note: Option<String>,
}

impl TrackerSnapshot {
    pub fn get(&self, role: SensorRole) -> Option<&SensorReading> {
        self.sensors[role.index()].as_ref()
    }
    /// The reading when the role is configured and healthy.
    pub fn ok(&self, role: SensorRole) -> Option<&SensorReading> {
        self.get(role).filter(|r| r.state == SensorState::Ok)
    }
}

/// What the robot reports, fed back into the core each tick (for status and for seeding).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Feedback {
    /// Measured arm joints, when the robot reports them.
    pub q_meas: [Option<[f64; 6]>; 2],
    pub gripper_meas: [Option<f64>; 2],
    /// Set when the robot's state stream is stale (e.g. joint_states older than 200 ms): arms hold, base zero.
    pub robot_stale: bool,
    /// The latest wrist F/T sample per arm and its age (s) now: the robot's `WrenchStamped`, or a
    /// headless script's wrench lines (the runtime takes the robot's first).
    #[serde(default)]
    pub wrench: [Option<WrenchReading>; 2],
    /// Measured joint efforts and speeds, for the effort-based force estimate.
    #[serde(default)]
    pub effort: [Option<JointEffort>; 2],
}

/// Measured joint torques (N·m) and speeds (rad/s) of one arm.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct JointEffort {
    pub effort: [f64; 6],
    pub dq: [f64; 6],
}

/// One wrist force/torque sample (sensor frame, offset- and gravity-compensated by its driver).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct WrenchReading {
    pub force: [f64; 3],
    pub torque: [f64; 3],
    /// How old the sample is now (s): older than `force.stale_s` is no force source.
    pub age_s: f64,
}

/// Where this tick's force came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForceSource {
    /// A wrist F/T sensor (`WrenchStamped`, or a script's wrench lines).
    Wrench,
    /// Estimated from the joint efforts.
    Effort,
}

impl ForceSource {
    /// Short name for the console and the trace.
    pub fn name(self) -> &'static str {
        match self {
            ForceSource::Wrench => "ft",
            ForceSource::Effort => "effort",
        }
    }
}

/// A command to one arm for this tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmCommand {
    /// Commanded joints (rad), always inside the buffered limits.
    pub q: [f64; 6],
    /// Gripper motor joint (rad).
    pub gripper: f64,
}

/// Base velocity command.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BaseCommand {
    pub v: f64,
    pub w: f64,
}

/// Side effects the edge executes (the recorder, the app). Data, never I/O.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Effect {
    StartEpisode,
    StopEpisode,
    DiscardEpisode,
    /// PS held long enough: the program exits (holding the robot, finalising the dataset).
    Quit,
    /// An accepted calibration: the edge saves it for the operator (off the control loop).
    SaveCalibration(Side, ArmCalibration),
    /// A calibrated stencil: the edge saves it for the operator.
    SaveStencil(StencilPoints),
    /// A foot-tap template passed its test (the runtime emits it for the device that ran it): its
    /// samples (t s, z m, quaternion x), for the operator's `<name>.tap.jsonl`.
    SaveTapTemplate(Vec<[f64; 3]>),
    /// The tap detector's routines (the edge hands it to the tracker source).
    Tap(TapCommand),
    /// The operator's verdict on a saved episode (the edge writes it into the dataset's notes).
    LabelEpisode {
        episode: u64,
        verdict: super::label::TakeVerdict,
    },
    /// A task chosen from `[recording] tasks` (its index from 0): the task of the takes that follow
    /// (the edge hands it to the recorder and says it).
    SetTask {
        index: usize,
        task: String,
    },
}

/// Why an arm in a tracker mode does not follow the hand although its clutch is held. The arm holds
/// until the clutch is released and pressed again (it never resumes by itself).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClutchHold {
    /// A sensor the hand needs is missing or bad.
    Sensor(SensorRole, SensorState),
    InputStale,
    RobotStale,
    Stopped,
    /// This arm's calibration sweep is running.
    Calibrating,
    /// A home / sleep / recovery move is running.
    Moving,
    /// The arm was blocked or re-seeded at its measured pose.
    Blocked,
    /// The human mapping needs this arm's calibration first.
    NotCalibrated,
    /// The mapping changed while the clutch was held.
    MappingChanged,
    /// Drive mode: the arms hold while the base is driven.
    Driving,
}

impl std::fmt::Display for ClutchHold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ClutchHold::Sensor(r, s) => write!(f, "{} {}", r.name(), s.name()),
            ClutchHold::InputStale => write!(f, "input stale"),
            ClutchHold::RobotStale => write!(f, "robot state stale"),
            ClutchHold::Stopped => write!(f, "stopped"),
            ClutchHold::Calibrating => write!(f, "calibrating"),
            ClutchHold::Moving => write!(f, "moving to a named pose"),
            ClutchHold::Blocked => write!(f, "arm blocked or re-seeded"),
            ClutchHold::NotCalibrated => write!(f, "not calibrated for the human mapping"),
            ClutchHold::MappingChanged => write!(f, "mapping changed"),
            ClutchHold::Driving => write!(f, "drive mode"),
        }
    }
}

/// What drives the arms in a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputMode {
    /// Sticks and keys (rate control).
    Pad,
    /// 6-DoF trackers (pose control) with this mapping.
    Tracker(TrackerMapping),
}

impl InputMode {
    pub fn name(self) -> &'static str {
        match self {
            InputMode::Pad => "pad",
            InputMode::Tracker(TrackerMapping::Reference) => "tracker reference",
            InputMode::Tracker(TrackerMapping::Human) => "tracker human",
        }
    }
    /// As the trace spells it: "pad" or "tracker".
    pub fn source(self) -> &'static str {
        match self {
            InputMode::Pad => "pad",
            InputMode::Tracker(_) => "tracker",
        }
    }
}

/// One calibrated arm of the operator for the human-fixed mapping: shoulder centre (m, body frame:
/// the chest sensor's, or the robot frame without one), arm radius (m), and the fit's RMS residual.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmCalibration {
    pub center: [f64; 3],
    pub radius: f64,
    pub rms: f64,
}

/// A calibration sweep in progress, for the console.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepStatus {
    pub side: Side,
    pub samples: usize,
    /// The latest fit over the samples so far (none before `calibration.min_samples`).
    pub rms: Option<f64>,
    pub radius: Option<f64>,
    pub planarity: Option<f64>,
    /// Every quality gate passes: it can be accepted.
    pub ok: bool,
    /// What the fit says, or what to do next.
    pub reason: String,
}

/// Tracker mode status for the console and the trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackerStatus {
    pub sensors: TrackerSnapshot,
    /// The tracker frame's yaw (rad) now (the forward reset changes it).
    pub frame_yaw: f64,
    /// Per arm: calibrated for the human-fixed mapping.
    pub calibrated: [bool; 2],
    pub sweep: Option<SweepStatus>,
    /// The operator's stencil is calibrated.
    pub stencil: bool,
    pub stencil_calib: Option<StencilCalibStatus>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Level {
    Info,
    Warn,
    Error,
}

/// An operator message (throttled by the core, never one per tick).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Message {
    pub level: Level,
    pub text: String,
}

/// The per-arm IK state shown to the operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IkStatus {
    /// Solved and commanded this tick.
    Ok,
    /// Not moving (arm unselected, no input, stale input, or homing finished): holds its joints.
    Hold,
    /// IK failed or was rejected this tick: holding the last good joints.
    Fail,
    /// After repeated failures the target is being pulled back toward the last good pose.
    Fallback,
    /// Executing a joint-space move to a named pose.
    Homing,
}

impl IkStatus {
    pub fn name(self) -> &'static str {
        match self {
            IkStatus::Ok => "ok",
            IkStatus::Hold => "hold",
            IkStatus::Fail => "fail",
            IkStatus::Fallback => "fallback",
            IkStatus::Homing => "homing",
        }
    }
}

/// Per-arm status snapshot for the console.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmStatus {
    pub selected: bool,
    /// Commanded joints and gripper.
    pub q: [f64; 6],
    pub gripper: f64,
    /// Clamped target position (m, arm base frame) and orientation as roll/pitch/yaw (rad, display only).
    pub target: [f64; 3],
    pub target_rpy: [f64; 3],
    /// EE position from FK of the commanded joints.
    pub ee_cmd: [f64; 3],
    /// EE position from FK of the measured joints, when reported.
    pub ee_meas: Option<[f64; 3]>,
    pub q_meas: Option<[f64; 6]>,
    /// Distance (m) from the target to the nearer wall along x, y and z (z uses the z floor at target x).
    pub workspace_margin: [f64; 3],
    /// Distance (rad) from each commanded joint to its nearer buffered limit.
    pub joint_margin: [f64; 6],
    pub ik: IkStatus,
    pub consecutive_fails: u32,
    pub fallback_active: bool,
    /// 2-norm condition number of the space Jacobian at the commanded joints.
    pub condition: f64,
    pub manipulability: f64,
    /// IK iterations used on this tick (0 when IK was not called).
    pub ik_iterations: usize,
    /// The wall(s) the target is pressed against this tick, if any.
    pub at_wall: bool,
    /// How far the command leads the measured joints: max_j |q_cmd − q_meas| (rad; 0 when unmeasured).
    /// Never above `safety.max_lead_rad` by more than one tick's step.
    pub lead: f64,
    /// The arm does not follow its command (pressed against something, held): it holds.
    pub blocked: bool,
    /// Tracker mode: the clutch is engaged (the arm follows the hand).
    pub clutch: bool,
    /// Tracker mode: why the arm does not follow although its clutch is held (a sensor fault, a
    /// block; release and press the clutch again).
    pub clutch_note: Option<ClutchHold>,
    /// The push along the approach axis (N) and where it came from; `None` without a fresh source.
    #[serde(default)]
    pub force: Option<f64>,
    #[serde(default)]
    pub force_source: Option<ForceSource>,
    /// The force is above `force.f_max` this tick.
    #[serde(default)]
    pub force_limited: bool,
    /// How far the force limit has pulled the target back along the approach axis (m, ≥ 0).
    #[serde(default)]
    pub retreat: f64,
    /// The twist was slowed down near a singularity this tick.
    #[serde(default)]
    pub slowed: bool,
    /// At the sleep pose (outside the Cartesian box): the sticks do nothing until Home.
    #[serde(default)]
    pub asleep: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BaseStatus {
    pub v: f64,
    pub w: f64,
    pub deadman: bool,
}

/// The whole status snapshot after one tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TeleopStatus {
    pub tick: u64,
    pub t: f64,
    pub selected: ArmSelection,
    pub speed: f64,
    pub arms: [ArmStatus; 2],
    pub base: BaseStatus,
    /// Input is stale or missing: everything holds.
    pub input_stale: bool,
    pub robot_stale: bool,
    /// A latched stop is active (Stop until Resume): everything holds.
    pub stop: bool,
    /// Minimum distance (m) between the two arms' capsule surfaces for the commanded joints.
    pub arm_distance: f64,
    pub recording: bool,
    /// The episode limit / reset countdown, when `[recording]` sets either.
    pub rhythm: Option<super::rhythm::RhythmStatus>,
    /// Seconds PS has been held (0 when not held), for the console's exit countdown.
    pub ps_held_s: f64,
    pub input_mode: InputMode,
    /// Arm or Drive (SPEC §6).
    pub mode: OperateMode,
    /// Drive mode's gesture command (tracker input, Drive mode).
    pub drive: Option<DriveStatus>,
    /// Tracker mode only.
    pub tracker: Option<TrackerStatus>,
    /// Two arms from one pad: none, rigid or mirror.
    #[serde(default)]
    pub coupling: CouplingStatus,
    /// A recorded episode being replayed (`untether replay`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<super::replay::ReplayStatus>,
    /// The take just saved can be labelled (`teleop::label`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<super::label::LabelStatus>,
    /// The task of the takes that follow and its place in `[recording] tasks` (`teleop::task`); `None`
    /// without a list or a task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<super::task::TaskStatus>,
}

/// The output of one control tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Commands {
    pub arms: [ArmCommand; 2],
    pub base: BaseCommand,
    pub effects: Vec<Effect>,
    pub messages: Vec<Message>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressed_since_is_the_rising_edges() {
        let before = ButtonSet::default().with(Button::Cross).with(Button::L2);
        let now = ButtonSet::default().with(Button::L2).with(Button::Circle);
        let edges: Vec<Button> = now.pressed_since(before).iter().collect();
        assert_eq!(edges, vec![Button::Circle]);
        assert_eq!(before.pressed_since(before), ButtonSet::default());
    }

    #[test]
    fn names_lists_every_button() {
        let names = Button::names();
        assert!(names.starts_with("cross, circle, "), "{names}");
        assert_eq!(names.split(", ").count(), Button::ALL.len());
    }
}
