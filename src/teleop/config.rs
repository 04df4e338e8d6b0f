//! Teleop configuration: the numbers of SPEC §2 as data (defaults embedded from `src/config/teleop.toml`).
//! Reading and error reporting are `config`'s; this file says what the keys mean and which values work.

use crate::config::{self, ConfigError, TomlFile};
use crate::kinematics::body::Mount;
use crate::kinematics::sphere::SphereGates;
use crate::kinematics::G4Params;
use serde::{Deserialize, Serialize};

pub const DEFAULT_TELEOP_TOML: &str = include_str!("../config/teleop.toml");

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeleopConfig {
    pub rate_hz: f64,
    /// Longest measured tick (s) the step integrates over; a longer gap (a scheduler hiccup) counts as
    /// this long, so a stall can never turn into a jump.
    #[serde(default = "default_max_dt_s")]
    pub max_dt_s: f64,
    pub input: InputConfig,
    pub arm: ArmSpeedConfig,
    pub speed: SpeedConfig,
    pub workspace: WorkspaceConfig,
    pub ik: IkConfig,
    pub fallback: FallbackConfig,
    pub gripper: GripperConfig,
    pub base: BaseConfig,
    pub home: HomeConfig,
    pub exit: ExitConfig,
    /// In Cartesian teleop no commanded joint moves faster than this (rad/s): the twist is scaled down
    /// near singularities. Home/sleep moves keep the joints' own velocity limit.
    #[serde(default = "default_max_joint_speed")]
    pub max_joint_speed: f64,
    #[serde(default)]
    pub safety: SafetyConfig,
    #[serde(default)]
    pub collision: CollisionConfig,
    #[serde(default)]
    pub mounts: MountsConfig,
    /// The human-fixed tracker mapping's sphere-fit quality gates (SPEC §6).
    #[serde(default)]
    pub calibration: SphereGates,
    /// Pose teleoperation from 6-DoF trackers (SPEC §6): mapping, sensor health, frame.
    #[serde(default)]
    pub tracker: TrackerConfig,
    /// Drive mode (SPEC §6 "Driving"): the base from hand gestures, through the base chain.
    #[serde(default)]
    pub drive: DriveConfig,
    /// The foot double-tap that toggles Arm ↔ Drive (SPEC §6 "Tap gesture").
    #[serde(default)]
    pub gesture: GestureConfig,
    /// The gripper force limit (SPEC §6, `teleop::force`).
    #[serde(default)]
    pub force: ForceConfig,
    /// Cues off the screen: rumble, bell, speech (`teleop::cues`).
    #[serde(default)]
    pub cues: CueConfig,
    /// The session's rhythm: episode time limit and reset phase (`teleop::rhythm`).
    #[serde(default)]
    pub recording: super::rhythm::RhythmConfig,
}

/// How the hand drives the base in Drive mode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriveMapping {
    /// Pointing on a printed control board, calibrated with 7 points (G4's usable one; the default).
    #[default]
    Stencil,
    /// A thumbs-up fist: tilt forward/back drives, turning it about vertical turns.
    ThumbsUp,
}

impl DriveMapping {
    pub fn name(self) -> &'static str {
        match self {
            DriveMapping::Stencil => "stencil",
            DriveMapping::ThumbsUp => "thumbs_up",
        }
    }
}

/// Which hand drives in Drive mode.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriveHand {
    Left,
    #[default]
    Right,
}

/// `[drive]`: Drive mode's gesture mappings (SPEC §6 "Driving").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveConfig {
    pub mapping: DriveMapping,
    /// The hand that drives ("left" or "right").
    pub hand: DriveHand,
    /// A gesture command must hold this long (s) before the base moves (G4: unintended commands
    /// "while concentrating on opening a door").
    pub persistence_s: f64,
    /// Thumbs-up: tilt of the thumb from vertical (deg) below which nothing moves, and at which the
    /// base reaches full speed; the same for the fist's turn about vertical since Drive was entered.
    pub tilt_deadband_deg: f64,
    pub tilt_full_deg: f64,
    pub yaw_deadband_deg: f64,
    pub yaw_full_deg: f64,
    /// Stencil: the fingertip counts only within this distance (m) of the stencil plane.
    pub plane_tolerance_m: f64,
    /// Stencil: the black centre, as a fraction of each half axis (nothing moves inside it).
    pub centre_fraction: f64,
    /// Stencil: the foot is on a turn spot within this horizontal distance (m) of it.
    pub foot_spot_radius_m: f64,
}

impl DriveConfig {
    pub fn hand_name(&self) -> &'static str {
        match self.hand {
            DriveHand::Left => "left",
            DriveHand::Right => "right",
        }
    }
}

impl Default for DriveConfig {
    fn default() -> Self {
        DriveConfig {
            mapping: DriveMapping::Stencil,
            hand: DriveHand::Right,
            persistence_s: 0.3,
            tilt_deadband_deg: 10.0,
            tilt_full_deg: 40.0,
            yaw_deadband_deg: 10.0,
            yaw_full_deg: 45.0,
            plane_tolerance_m: 0.03,
            centre_fraction: 0.25,
            foot_spot_radius_m: 0.10,
        }
    }
}

/// `[gesture]`: the foot-tap matched filter (SPEC §6 "Tap gesture").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GestureConfig {
    /// Detection needs a score (normalised scalar product, 0..1) of at least this.
    pub threshold: f64,
    /// …and a window whose z spans at least this (m): a still foot never taps.
    pub min_peak_to_peak_m: f64,
    /// …and this long (s) since the last detection.
    pub refractory_s: f64,
}

impl Default for GestureConfig {
    fn default() -> Self {
        GestureConfig {
            threshold: 0.85,
            min_peak_to_peak_m: 0.01,
            refractory_s: 1.0,
        }
    }
}

/// The force limit's largest stable gain (m per N·s), see `ForceConfig::gain`.
pub const MAX_FORCE_GAIN: f64 = 0.002;

/// Where the force limit takes its force from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForceSourceKind {
    /// The F/T sensor while it is fresh, else the effort estimate.
    Auto,
    /// The F/T sensor only (the default: the estimate is opt-in, see docs/TELEOP.md).
    #[default]
    Wrench,
    Effort,
    /// No force limit.
    Off,
}

/// The force limit (`teleop::force` has the law; docs/TELEOP.md the rules).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForceConfig {
    pub source: ForceSourceKind,
    /// The F/T sensor's signed axis along the approach direction ("x", "-z", …): the push is this component.
    pub sensor_axis: String,
    /// The force (N) above which the arm retreats (G4: 6 N).
    pub f_max: f64,
    /// ξ's decay per second (γ; per tick γ^dt), in (0, 1].
    pub decay: f64,
    /// Retreat per unit of ξ (m per N·s).
    pub gain: f64,
    /// ξ's clamp (N·s), the retreat's (m) and its rate limit (m/s).
    pub xi_max: f64,
    pub max_retreat: f64,
    pub max_retreat_speed: f64,
    /// A wrench older than this (s) is no force source.
    pub stale_s: f64,
    /// The effort estimate is refused where J's smallest singular value is below this (near a singularity).
    pub min_singular: f64,
    /// The effort estimate only at rest: every joint slower than this (rad/s).
    pub rest_speed: f64,
}

impl ForceConfig {
    /// The signed sensor axis as (index, sign); `None` when `sensor_axis` is not one.
    pub fn axis(&self) -> Option<(usize, f64)> {
        parse_axis(&self.sensor_axis)
    }
}

/// A signed axis ("x", "-z", "+y") as (index, sign); `None` when it is not one.
pub fn parse_axis(s: &str) -> Option<(usize, f64)> {
    let (sign, a) = match s.strip_prefix('-') {
        Some(a) => (-1.0, a),
        None => (1.0, s.strip_prefix('+').unwrap_or(s)),
    };
    let i = ["x", "y", "z"].iter().position(|n| *n == a)?;
    Some((i, sign))
}

impl Default for ForceConfig {
    fn default() -> Self {
        ForceConfig {
            source: ForceSourceKind::Wrench,
            sensor_axis: "-z".to_string(),
            f_max: 6.0,
            decay: 0.8,
            gain: 0.0015,
            xi_max: 35.0,
            max_retreat: 0.05,
            max_retreat_speed: 0.05,
            stale_s: 0.1,
            min_singular: 0.02,
            rest_speed: 0.05,
        }
    }
}

/// How hand poses become EE targets (SPEC §6).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackerMapping {
    #[default]
    /// A clutch per arm (L1 / R1): on engage the hand and the arm's commanded EE are anchored, and the
    /// EE follows the hand's motion since then (G4's usable mapping; the default).
    Reference,
    /// The hand's position relative to the calibrated shoulder sphere maps onto the arm's reach.
    Human,
}

impl TrackerMapping {
    pub fn name(self) -> &'static str {
        match self {
            TrackerMapping::Reference => "reference",
            TrackerMapping::Human => "human",
        }
    }
}

/// What a hand wears: two sensors (index + thumb: orientation from both, gripper from their distance)
/// or one rigid body (`left_hand` / `right_hand`: orientation from the body, gripper from the pad).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandSensors {
    #[default]
    Pair,
    Body,
}

/// The fixed rotation tracker axes → robot axes ("TransformToRobo", G4 alg. 4.3): a signed axis
/// permutation, then a yaw about robot z (the console's forward reset sets the yaw).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerFrameConfig {
    /// For robot x, y and z: the tracker axis it is, with a sign ("x", "-y", …).
    pub axes: [String; 3],
    /// Rotation about robot z after the permutation (rad).
    pub yaw: f64,
}

impl Default for TrackerFrameConfig {
    fn default() -> Self {
        TrackerFrameConfig {
            axes: ["x".into(), "y".into(), "z".into()],
            yaw: 0.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    pub mapping: TrackerMapping,
    pub hands: HandSensors,
    /// EE motion per hand motion (reference mapping).
    pub scale: f64,
    /// The scale while the precision modifier (R2) is held.
    pub precision_scale: f64,
    /// Fastest the target follows the hand (m/s, rad/s): the engage ramp, and the human mapping's
    /// approach to where the hand points.
    pub max_linear_speed: f64,
    pub max_angular_speed: f64,
    /// Index–thumb distance (m) for a closed and a fully open gripper.
    pub gripper_closed_m: f64,
    pub gripper_open_m: f64,
    /// Robot arm reach (m) the human mapping scales the calibrated arm radius onto.
    pub robot_reach: f64,
    /// Sensor health: older than this (s) is stale, silent longer than `lost_s` is lost.
    pub stale_s: f64,
    pub lost_s: f64,
    /// This many bit-identical samples in a row are a frozen sensor.
    pub frozen_samples: u32,
    /// Hemisphere flip: z jumps to −z (within `flip_tolerance` m) with x and y continuous (within
    /// `flip_tolerance`), detectable only where |z| ≥ `flip_min_z` (m).
    pub flip_min_z: f64,
    pub flip_tolerance: f64,
    pub frame: TrackerFrameConfig,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            mapping: TrackerMapping::Reference,
            hands: HandSensors::Pair,
            scale: 1.0,
            precision_scale: 0.5,
            max_linear_speed: 0.5,
            max_angular_speed: 2.0,
            gripper_closed_m: 0.02,
            gripper_open_m: 0.09,
            robot_reach: 0.75,
            stale_s: 0.15,
            lost_s: 1.0,
            frozen_samples: 12,
            flip_min_z: 0.05,
            flip_tolerance: 0.03,
            frame: TrackerFrameConfig::default(),
        }
    }
}

impl TrackerFrameConfig {
    /// The rotation tracker → robot: rows of the signed permutation, then Rz(yaw). An axis list that is
    /// not a permutation of x, y, z (each once, optionally with "-") is refused with what to write.
    pub fn rotation(&self) -> Result<nalgebra::Matrix3<f64>, String> {
        let mut m = nalgebra::Matrix3::zeros();
        let mut used = [false; 3];
        for (row, a) in self.axes.iter().enumerate() {
            let t = a.trim();
            let (sign, name) = match t.strip_prefix('-') {
                Some(rest) => (-1.0, rest),
                None => (1.0, t.strip_prefix('+').unwrap_or(t)),
            };
            let col = match name {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                _ => {
                    return Err(format!(
                        "tracker.frame.axes[{row}] = \"{a}\": must be one of x, y, z with an optional \"-\""
                    ))
                }
            };
            if used[col] {
                return Err(format!(
                    "tracker.frame.axes = {:?}: each tracker axis once (a signed permutation of x, y, z)",
                    self.axes
                ));
            }
            used[col] = true;
            m[(row, col)] = sign;
        }
        if m.determinant() < 0.0 {
            return Err(format!(
                "tracker.frame.axes = {:?}: a mirror, not a rotation; flip the sign of one axis",
                self.axes
            ));
        }
        if !self.yaw.is_finite() {
            return Err(format!(
                "tracker.frame.yaw = {}: must be a number (rad)",
                self.yaw
            ));
        }
        let (s, c) = self.yaw.sin_cos();
        let rz = nalgebra::Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        Ok(rz * m)
    }
}

fn default_max_joint_speed() -> f64 {
    1.5
}

/// Measured vs commanded: how far the command may lead the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// The commanded joints never lead the measured ones by more than this (rad, any joint).
    pub max_lead_rad: f64,
    /// Measured arm state older than this (s) makes the robot stale: arms hold, base zero. (A backend
    /// may also report stale on its own, e.g. ROS's `safety.stale_after_s`; either one holds.)
    pub robot_stale_s: f64,
    /// At start-up, wait this long (s) for both arms' first state before giving up.
    pub first_state_timeout_s: f64,
    /// After the measured joints left the command (a limp or pushed arm), the command keeps following
    /// the measured pose while any joint moves more than this per tick (rad)…
    pub follow_motion_rad: f64,
    /// …and stops following after this many ticks without such motion.
    pub follow_steady_ticks: u32,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        SafetyConfig {
            max_lead_rad: 0.2,
            robot_stale_s: 0.2,
            first_state_timeout_s: 5.0,
            follow_motion_rad: 0.005,
            follow_steady_ticks: 10,
        }
    }
}

/// The inter-arm collision guard: each arm as capsules (`kinematics::body`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollisionConfig {
    /// The arm moving closer holds when the two arms' surfaces are closer than this (m).
    pub min_clearance: f64,
    /// Radius of every link capsule (m).
    pub link_radius: f64,
}

impl Default for CollisionConfig {
    fn default() -> Self {
        CollisionConfig {
            min_clearance: 0.03,
            link_radius: 0.045,
        }
    }
}

/// Where the two arm bases sit on the robot (robot frame: x forward, y left).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MountsConfig {
    pub left: Mount,
    pub right: Mount,
}

impl Default for MountsConfig {
    fn default() -> Self {
        MountsConfig {
            left: Mount {
                xyz: [0.0, 0.30, 0.0],
                yaw: 0.0,
            },
            right: Mount {
                xyz: [0.0, -0.30, 0.0],
                yaw: 0.0,
            },
        }
    }
}

impl MountsConfig {
    /// Mounts in arm order (left, right).
    pub fn both(&self) -> [Mount; 2] {
        [self.left, self.right]
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputConfig {
    pub deadzone: f64,
    pub staleness_s: f64,
    /// A pad that reports "connected" but sends no event for this long (s) while a stick or the
    /// deadman is off neutral counts as lost (a Bluetooth pad out of range or flat).
    #[serde(default = "default_silent_pad_s")]
    pub silent_pad_s: f64,
    /// A gamepad's analog trigger (0 released … 1 fully pulled) counts as pressed beyond this: L2 is
    /// the base deadman.
    #[serde(default = "default_half")]
    pub trigger_threshold: f64,
    /// A stick bound to a button-type target in the keymap's `[gamepad]` presses it beyond this
    /// deflection.
    #[serde(default = "default_half")]
    pub axis_as_button: f64,
}

fn default_half() -> f64 {
    0.5
}

fn default_silent_pad_s() -> f64 {
    0.5
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSpeedConfig {
    pub linear_speed: f64,
    pub angular_speed: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedConfig {
    pub default: f64,
    pub min: f64,
    pub max: f64,
    pub step: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceConfig {
    pub x_min: f64,
    pub x_max: f64,
    pub y_min: f64,
    pub y_max: f64,
    pub z_max: f64,
    pub z_floor_retracted: f64,
    pub z_floor_extended: f64,
    /// The table plane (m, arm base frame): the wrist centre and the finger tips stay above it.
    #[serde(default = "default_table_z")]
    pub table_z: f64,
    pub message_every_ticks: u32,
}

fn default_table_z() -> f64 {
    -0.05
}

impl WorkspaceConfig {
    /// z_min(x): linear from z_floor_retracted at x_min to z_floor_extended at x_max (x clamped).
    pub fn z_floor(&self, x: f64) -> f64 {
        let xc = x.clamp(self.x_min, self.x_max);
        let slope = (self.z_floor_extended - self.z_floor_retracted) / (self.x_max - self.x_min);
        self.z_floor_retracted + slope * (xc - self.x_min)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IkSolverKind {
    /// Modern Robotics' Newton–Raphson IKinSpace.
    Newton,
    /// Damped least squares on the space twist with null-space homing.
    Dls,
    /// G4's task-space regularised least squares over stacked tasks (EE position, EE orientation,
    /// homing), `[ik.g4]`.
    G4,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkConfig {
    pub solver: IkSolverKind,
    pub eomg: f64,
    pub ev: f64,
    pub max_iterations: usize,
    /// A solution further than this (rad, any joint) from the seed is rejected as a branch jump.
    #[serde(default = "default_max_joint_jump")]
    pub max_joint_jump: f64,
    /// The parameters of `solver = "g4"`.
    #[serde(default)]
    pub g4: IkG4Config,
}

/// `[ik.g4]`: G4's task precisions and joint regularisation (`kinematics::G4Params` without the home
/// pose, which is the arm's own). Precisions in 1/m² (position) and 1/rad², all positive and finite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkG4Config {
    pub position_precision: f64,
    pub orientation_precision: f64,
    pub homing_precision: f64,
    pub joint_regularisation: [f64; 6],
}

impl Default for IkG4Config {
    fn default() -> Self {
        let p = G4Params::default();
        IkG4Config {
            position_precision: p.position_precision,
            orientation_precision: p.orientation_precision,
            homing_precision: p.homing_precision,
            joint_regularisation: p.joint_regularisation,
        }
    }
}

impl IkG4Config {
    /// The solver's parameters, homing toward `home` (the arm's home pose).
    pub fn params(&self, home: [f64; 6]) -> G4Params {
        G4Params {
            position_precision: self.position_precision,
            orientation_precision: self.orientation_precision,
            homing_precision: self.homing_precision,
            joint_regularisation: self.joint_regularisation,
            home,
        }
    }
}

fn default_max_dt_s() -> f64 {
    0.1
}

fn default_max_joint_jump() -> f64 {
    0.5
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FallbackConfig {
    pub max_consecutive_fails: u32,
    pub factor: f64,
    pub status_every_ticks: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperConfig {
    pub step: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseConfig {
    pub max_linear: f64,
    pub max_angular: f64,
    pub accel_linear: f64,
    pub accel_angular: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HomeConfig {
    pub duration_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExitConfig {
    pub ps_hold_s: f64,
}

impl Default for TeleopConfig {
    fn default() -> Self {
        // The embedded defaults are checked by a unit test; a failure here is a build defect.
        Self::from_toml(DEFAULT_TELEOP_TOML, "<embedded teleop.toml>")
            .unwrap_or_else(|e| panic!("{e}"))
    }
}

impl TeleopConfig {
    pub fn dt(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// A user file: only the keys it changes are needed, the rest are the embedded defaults.
    pub fn load(path: &std::path::Path) -> Result<Self, ConfigError> {
        let text = config::read_file(path)?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// `text` over the embedded defaults (a full file, or any part of one).
    pub fn from_toml(text: &str, path: &str) -> Result<Self, ConfigError> {
        config::parse_toml_over(DEFAULT_TELEOP_TOML, text, path)
    }

    /// Checks ranges; the message names the key, quotes the value and says what is allowed.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} = {v}: must be a positive number"))
            }
        };
        pos("rate_hz", self.rate_hz)?;
        self.recording.validate()?;
        if !(self.cues.refractory_s >= 0.0 && self.cues.refractory_s.is_finite()) {
            return Err(format!(
                "cues.refractory_s = {}: must be a number of seconds, 0 or more",
                self.cues.refractory_s
            ));
        }
        pos("max_dt_s", self.max_dt_s)?;
        if !(0.0..1.0).contains(&self.input.deadzone) {
            return Err(format!(
                "input.deadzone = {}: must be in [0, 1)",
                self.input.deadzone
            ));
        }
        pos("input.staleness_s", self.input.staleness_s)?;
        pos("arm.linear_speed", self.arm.linear_speed)?;
        pos("arm.angular_speed", self.arm.angular_speed)?;
        let s = &self.speed;
        if !(s.min > 0.0 && s.min <= s.default && s.default <= s.max && s.step > 0.0) {
            return Err(format!(
                "speed: need 0 < min ({}) <= default ({}) <= max ({}) and step ({}) > 0",
                s.min, s.default, s.max, s.step
            ));
        }
        let w = &self.workspace;
        if !(w.x_min < w.x_max && w.y_min < w.y_max) {
            return Err(format!(
                "workspace: need x_min < x_max ({} < {}) and y_min < y_max ({} < {})",
                w.x_min, w.x_max, w.y_min, w.y_max
            ));
        }
        if !(w.z_floor_retracted < w.z_max && w.z_floor_extended < w.z_max) {
            return Err(format!(
                "workspace: the z floors ({}, {}) must lie below z_max ({})",
                w.z_floor_retracted, w.z_floor_extended, w.z_max
            ));
        }
        pos("ik.eomg", self.ik.eomg)?;
        pos("ik.ev", self.ik.ev)?;
        pos("ik.max_joint_jump", self.ik.max_joint_jump)?;
        if self.ik.max_iterations == 0 {
            return Err("ik.max_iterations = 0: must be at least 1".into());
        }
        let g4 = &self.ik.g4;
        pos("ik.g4.position_precision", g4.position_precision)?;
        pos("ik.g4.orientation_precision", g4.orientation_precision)?;
        pos("ik.g4.homing_precision", g4.homing_precision)?;
        for (i, w) in g4.joint_regularisation.iter().enumerate() {
            pos(&format!("ik.g4.joint_regularisation[{i}]"), *w)?;
        }
        if !(self.fallback.factor > 0.0 && self.fallback.factor <= 1.0) {
            return Err(format!(
                "fallback.factor = {}: must be in (0, 1]",
                self.fallback.factor
            ));
        }
        pos("gripper.step", self.gripper.step)?;
        pos("base.max_linear", self.base.max_linear)?;
        pos("base.max_angular", self.base.max_angular)?;
        pos("base.accel_linear", self.base.accel_linear)?;
        pos("base.accel_angular", self.base.accel_angular)?;
        pos("home.duration_s", self.home.duration_s)?;
        pos("exit.ps_hold_s", self.exit.ps_hold_s)?;
        let tr = &self.tracker;
        pos("tracker.scale", tr.scale)?;
        pos("tracker.precision_scale", tr.precision_scale)?;
        pos("tracker.max_linear_speed", tr.max_linear_speed)?;
        pos("tracker.max_angular_speed", tr.max_angular_speed)?;
        pos("tracker.robot_reach", tr.robot_reach)?;
        pos("tracker.stale_s", tr.stale_s)?;
        pos("tracker.flip_min_z", tr.flip_min_z)?;
        pos("tracker.flip_tolerance", tr.flip_tolerance)?;
        if !(tr.gripper_closed_m >= 0.0 && tr.gripper_open_m > tr.gripper_closed_m) {
            return Err(format!(
                "tracker.gripper_closed_m = {}, gripper_open_m = {}: need 0 <= closed < open (m, index–thumb distance)",
                tr.gripper_closed_m, tr.gripper_open_m
            ));
        }
        if !(tr.lost_s > tr.stale_s && tr.lost_s.is_finite()) {
            return Err(format!(
                "tracker.lost_s = {}: must be longer than tracker.stale_s ({})",
                tr.lost_s, tr.stale_s
            ));
        }
        if tr.frozen_samples < 2 {
            return Err(format!(
                "tracker.frozen_samples = {}: must be at least 2 (G4: 12)",
                tr.frozen_samples
            ));
        }
        tr.frame.rotation()?;
        self.validate_drive()?;
        let f = &self.force;
        if f.axis().is_none() {
            return Err(format!(
                "force.sensor_axis = \"{}\": must be one of x, y, z with an optional \"-\" (the F/T axis along the approach direction)",
                f.sensor_axis
            ));
        }
        pos("force.f_max", f.f_max)?;
        if !(f.decay > 0.0 && f.decay <= 1.0) {
            return Err(format!(
                "force.decay = {}: must be in (0, 1] (ξ's remaining fraction after one second)",
                f.decay
            ));
        }
        pos("force.gain", f.gain)?;
        pos("force.xi_max", f.xi_max)?;
        pos("force.max_retreat", f.max_retreat)?;
        pos("force.max_retreat_speed", f.max_retreat_speed)?;
        pos("force.stale_s", f.stale_s)?;
        pos("force.min_singular", f.min_singular)?;
        pos("force.rest_speed", f.rest_speed)?;
        if f.max_retreat > 0.2 {
            return Err(format!(
                "force.max_retreat = {}: at most 0.2 m (a retreat is a small correction)",
                f.max_retreat
            ));
        }
        // Tested free of oscillation against contacts up to 5000 N/m behind a 50 ms servo lag
        // (teleop::force tests) up to this gain; beyond it a stiff contact overshoots.
        if f.gain > MAX_FORCE_GAIN {
            return Err(format!(
                "force.gain = {}: at most {MAX_FORCE_GAIN} m/(N·s) (a higher gain oscillates against a stiff contact)",
                f.gain
            ));
        }
        let c = &self.calibration;
        if c.min_samples < 4 {
            return Err(format!(
                "calibration.min_samples = {}: must be at least 4 (a sphere has four unknowns)",
                c.min_samples
            ));
        }
        if !(c.max_rms_m > 0.0 && c.max_rms_m <= 0.1) {
            return Err(format!(
                "calibration.max_rms_m = {}: must be in (0, 0.1]",
                c.max_rms_m
            ));
        }
        if !(0.0..1.0).contains(&c.min_planarity) {
            return Err(format!(
                "calibration.min_planarity = {}: must be in [0, 1)",
                c.min_planarity
            ));
        }
        if !(c.radius_min_m > 0.0 && c.radius_min_m < c.radius_max_m && c.radius_max_m <= 2.0) {
            return Err(format!(
                "calibration: need 0 < radius_min_m ({}) < radius_max_m ({}) <= 2 m",
                c.radius_min_m, c.radius_max_m
            ));
        }
        self.validate_safety_bounds()
    }

    fn validate_drive(&self) -> Result<(), String> {
        let d = &self.drive;
        let range = |key: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(format!("{key} = {v}: must be in [{lo}, {hi}]"))
            }
        };
        range("drive.persistence_s", d.persistence_s, 0.0, 2.0)?;
        range("drive.tilt_deadband_deg", d.tilt_deadband_deg, 0.0, 45.0)?;
        range("drive.yaw_deadband_deg", d.yaw_deadband_deg, 0.0, 90.0)?;
        if !(d.tilt_full_deg > d.tilt_deadband_deg && d.tilt_full_deg <= 90.0) {
            return Err(format!(
                "drive.tilt_full_deg = {}: must be above drive.tilt_deadband_deg ({}) and at most 90",
                d.tilt_full_deg, d.tilt_deadband_deg
            ));
        }
        if !(d.yaw_full_deg > d.yaw_deadband_deg && d.yaw_full_deg <= 180.0) {
            return Err(format!(
                "drive.yaw_full_deg = {}: must be above drive.yaw_deadband_deg ({}) and at most 180",
                d.yaw_full_deg, d.yaw_deadband_deg
            ));
        }
        range("drive.plane_tolerance_m", d.plane_tolerance_m, 0.005, 0.2)?;
        range("drive.centre_fraction", d.centre_fraction, 0.0, 0.9)?;
        range("drive.foot_spot_radius_m", d.foot_spot_radius_m, 0.02, 0.5)?;
        let g = &self.gesture;
        range("gesture.threshold", g.threshold, 0.5, 1.0)?;
        range("gesture.min_peak_to_peak_m", g.min_peak_to_peak_m, 0.0, 0.2)?;
        range("gesture.refractory_s", g.refractory_s, 0.2, 10.0)
    }

    /// Upper bounds on the values that switch a safety rule off when they are merely large (a typo of
    /// `staleness_s = 15` would disable the input watchdog). Each message names the key, quotes the
    /// value and gives the allowed range.
    fn validate_safety_bounds(&self) -> Result<(), String> {
        // (key, value, low, high, low end open?)
        let pi = std::f64::consts::PI;
        let w = &self.workspace;
        let checks: [(&str, f64, f64, f64, bool); 34] = [
            (
                "input.trigger_threshold",
                self.input.trigger_threshold,
                0.1,
                0.9,
                false,
            ),
            (
                "input.axis_as_button",
                self.input.axis_as_button,
                0.2,
                0.95,
                false,
            ),
            (
                "safety.robot_stale_s",
                self.safety.robot_stale_s,
                0.0,
                1.0,
                true,
            ),
            (
                "safety.first_state_timeout_s",
                self.safety.first_state_timeout_s,
                0.5,
                120.0,
                false,
            ),
            (
                "safety.follow_motion_rad",
                self.safety.follow_motion_rad,
                0.0,
                0.1,
                true,
            ),
            (
                "safety.follow_steady_ticks",
                self.safety.follow_steady_ticks as f64,
                1.0,
                500.0,
                false,
            ),
            ("input.staleness_s", self.input.staleness_s, 0.0, 1.0, true),
            (
                "input.silent_pad_s",
                self.input.silent_pad_s,
                0.0,
                2.0,
                true,
            ),
            ("max_dt_s", self.max_dt_s, 0.0, 0.25, true),
            ("rate_hz", self.rate_hz, 10.0, 1000.0, false),
            ("speed.max", self.speed.max, 0.0, 1.0, true),
            ("arm.linear_speed", self.arm.linear_speed, 0.0, 0.5, true),
            ("arm.angular_speed", self.arm.angular_speed, 0.0, 2.0, true),
            ("base.max_linear", self.base.max_linear, 0.0, 1.0, true),
            ("base.max_angular", self.base.max_angular, 0.0, 2.0, true),
            ("base.accel_linear", self.base.accel_linear, 0.0, 2.0, true),
            (
                "base.accel_angular",
                self.base.accel_angular,
                0.0,
                4.0,
                true,
            ),
            ("ik.max_joint_jump", self.ik.max_joint_jump, 0.0, 1.0, true),
            ("home.duration_s", self.home.duration_s, 1.0, 60.0, false),
            ("max_joint_speed", self.max_joint_speed, 0.0, pi, true),
            (
                "safety.max_lead_rad",
                self.safety.max_lead_rad,
                0.0,
                0.5,
                true,
            ),
            (
                "collision.min_clearance",
                self.collision.min_clearance,
                0.0,
                0.2,
                false,
            ),
            (
                "collision.link_radius",
                self.collision.link_radius,
                0.0,
                0.15,
                true,
            ),
            ("workspace.x_max", w.x_max, 0.0, 1.0, true),
            ("workspace.z_max", w.z_max, -0.5, 1.0, false),
            ("workspace.table_z", w.table_z, -0.5, w.z_max, false),
            // Without these a floor of -1e308 or a speed step of 1e308 was accepted (D14).
            (
                "workspace.z_floor_retracted",
                w.z_floor_retracted,
                -1.0,
                1.0,
                false,
            ),
            (
                "workspace.z_floor_extended",
                w.z_floor_extended,
                -1.0,
                1.0,
                false,
            ),
            ("speed.step", self.speed.step, 0.0, 1.0, true),
            ("gripper.step", self.gripper.step, 0.0, 0.5, true),
            // A tolerance this loose accepts an IK answer far from the target.
            ("ik.eomg", self.ik.eomg, 0.0, 0.5, true),
            ("ik.ev", self.ik.ev, 0.0, 0.05, true),
            // Every update costs an FK and a Jacobian inside the 50 Hz tick.
            (
                "ik.max_iterations",
                self.ik.max_iterations as f64,
                1.0,
                1000.0,
                false,
            ),
            (
                "tracker.gripper_open_m",
                self.tracker.gripper_open_m,
                0.0,
                0.5,
                true,
            ),
        ];
        for (key, v, lo, hi, open) in checks {
            let ok = v.is_finite() && (if open { v > lo } else { v >= lo }) && v <= hi;
            if !ok {
                let left = if open { '(' } else { '[' };
                // rate_hz = 1e-9 passed the old "positive" check and the loop then waited ~30 years per
                // tick, deaf to SIGTERM: too small is as wrong as too large.
                let why = if v > hi {
                    " (a larger value weakens a safety rule)"
                } else if key == "rate_hz" {
                    " Hz (the control loop's rate; a slower loop reacts too late and stops late)"
                } else {
                    ""
                };
                return Err(format!(
                    "{key} = {}: must be in {left}{lo}, {hi}]{why}",
                    compact(v)
                ));
            }
        }
        if !(w.y_min >= -1.0 && w.y_max <= 1.0 && w.x_min >= 0.0) {
            return Err(format!(
                "workspace: need x_min >= 0 ({}) and -1 <= y_min ({}) < y_max ({}) <= 1 (m, arm base frame)",
                w.x_min, w.y_min, w.y_max
            ));
        }
        Ok(())
    }
}

/// A number as a config message quotes it: exponent form when huge or tiny (`1e-9`, not
/// `0.000000001`).
fn compact(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

impl TomlFile for TeleopConfig {
    const WHAT: &'static str = "teleop config";
    const SHIPPED: &'static str = "src/config/teleop.toml";
    type Raw = TeleopConfig;
    fn check(raw: TeleopConfig) -> Result<TeleopConfig, String> {
        raw.validate()?;
        Ok(raw)
    }
}

/// An event worth a cue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cue {
    /// An arm's target pressed against a workspace wall.
    LimitContact,
    /// An arm's IK fell back toward its last good pose.
    IkFallback,
    /// An arm does not follow its command (pressed against something, held).
    Blocked,
    /// Input lost or stale: everything holds.
    InputStale,
    /// Near a singularity the twist was slowed down.
    Singularity,
    RecordingStarted,
    /// The recorder saved the take (it is on disk).
    TakeSaved,
    /// The take was discarded, refused (too slow) or lost: nothing was saved.
    TakeDiscarded,
    /// The take just saved was labelled success / failure / marked for deletion (`teleop::label`).
    TakeSuccess,
    TakeFailure,
    TakeMarkedDelete,
    /// A task was chosen from `[recording] tasks` (`teleop::task`): said with its number and text.
    TaskChosen,
}

impl Cue {
    pub const ALL: [Cue; 12] = [
        Cue::LimitContact,
        Cue::IkFallback,
        Cue::Blocked,
        Cue::InputStale,
        Cue::Singularity,
        Cue::RecordingStarted,
        Cue::TakeSaved,
        Cue::TakeDiscarded,
        Cue::TakeSuccess,
        Cue::TakeFailure,
        Cue::TakeMarkedDelete,
        Cue::TaskChosen,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Cue::LimitContact => "limit_contact",
            Cue::IkFallback => "ik_fallback",
            Cue::Blocked => "blocked",
            Cue::InputStale => "input_stale",
            Cue::Singularity => "singularity",
            Cue::RecordingStarted => "recording_started",
            Cue::TakeSaved => "take_saved",
            Cue::TakeDiscarded => "take_discarded",
            Cue::TakeSuccess => "take_success",
            Cue::TakeFailure => "take_failure",
            Cue::TakeMarkedDelete => "take_marked_delete",
            Cue::TaskChosen => "task_chosen",
        }
    }
}

/// `[cues]` of the teleop config: which channels, which events.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CueConfig {
    /// Rumble patterns on the gamepad (gilrs force feedback), where the pad has motors.
    pub rumble: bool,
    /// The terminal bell (heard over SSH) for the events in `bell_on`.
    pub bell: bool,
    pub bell_on: Vec<Cue>,
    /// Spoken prompts through `speech_command` (e.g. espeak-ng), when it is installed.
    pub speech: bool,
    pub speech_command: String,
    /// Events that give no cue at all.
    pub off: Vec<Cue>,
    /// The same event (of the same arm) cues again only after this long (s).
    pub refractory_s: f64,
}

impl Default for CueConfig {
    fn default() -> Self {
        CueConfig {
            rumble: true,
            bell: true,
            bell_on: vec![
                Cue::Blocked,
                Cue::InputStale,
                Cue::RecordingStarted,
                Cue::TakeSaved,
                Cue::TakeDiscarded,
            ],
            speech: false,
            speech_command: "espeak-ng".into(),
            off: Vec::new(),
            refractory_s: 1.5,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped defaults with `from` replaced by `to` are refused with a message containing `want`.
    fn assert_refused(from: &str, to: &str, want: &str) {
        assert!(DEFAULT_TELEOP_TOML.contains(from), "{from}");
        let bad = DEFAULT_TELEOP_TOML.replacen(from, to, 1);
        let e = TeleopConfig::from_toml(&bad, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains(want), "{to}: {e}");
    }

    #[test]
    fn numbers_outside_their_sane_range_are_refused() {
        for (from, to, want) in [
            (
                "rate_hz = 50.0",
                "rate_hz = 1e-9",
                "rate_hz = 1e-9: must be in [10, 1000] Hz",
            ),
            (
                "rate_hz = 50.0",
                "rate_hz = 1e9",
                "rate_hz = 1e9: must be in [10, 1000] (a larger value",
            ),
            (
                "rate_hz = 50.0",
                "rate_hz = nan",
                "rate_hz = NaN: must be a positive number",
            ),
            (
                "z_floor_retracted = 0.20",
                "z_floor_retracted = -1e308",
                "workspace.z_floor_retracted = -1e308: must be in [-1, 1]",
            ),
            (
                "z_floor_extended = -0.05",
                "z_floor_extended = -inf",
                "workspace.z_floor_extended = -inf: must be in [-1, 1]",
            ),
            (
                "step = 0.1",
                "step = 1e308",
                "speed.step = 1e308: must be in (0, 1]",
            ),
            (
                "step = 0.05",
                "step = 3.0",
                "gripper.step = 3: must be in (0, 0.5]",
            ),
            (
                "eomg = 0.01",
                "eomg = 10.0",
                "ik.eomg = 10: must be in (0, 0.5]",
            ),
            (
                "ev = 0.001",
                "ev = 1e300",
                "ik.ev = 1e300: must be in (0, 0.05]",
            ),
            (
                "max_iterations = 20",
                "max_iterations = 100000000",
                "ik.max_iterations = 1e8: must be in [1, 1000]",
            ),
            (
                "gripper_open_m = 0.09",
                "gripper_open_m = inf",
                "tracker.gripper_open_m = inf: must be in (0, 0.5]",
            ),
        ] {
            assert_refused(from, to, want);
        }
    }

    #[test]
    fn the_force_limit_keys_are_checked() {
        assert_eq!(TeleopConfig::default().force, ForceConfig::default());
        for (from, to, want) in [
            (
                "sensor_axis = \"-z\"",
                "sensor_axis = \"down\"",
                "force.sensor_axis = \"down\": must be one of x, y, z",
            ),
            (
                "f_max = 6.0",
                "f_max = 0.0",
                "force.f_max = 0: must be a positive number",
            ),
            (
                "decay = 0.8",
                "decay = 1.5",
                "force.decay = 1.5: must be in (0, 1]",
            ),
            (
                "gain = 0.0015",
                "gain = 0.01",
                "force.gain = 0.01: at most 0.002",
            ),
            (
                "max_retreat = 0.05",
                "max_retreat = 0.5",
                "force.max_retreat = 0.5: at most 0.2 m",
            ),
            (
                "stale_s = 0.1 ",
                "stale_s = -1.0 ",
                "force.stale_s = -1: must be a positive number",
            ),
            (
                "\nsource = \"wrench\"",
                "\nsource = \"magic\"",
                "unknown variant `magic`",
            ),
        ] {
            assert_refused(from, to, want);
        }
    }

    #[test]
    fn embedded_defaults_parse() {
        let c = TeleopConfig::default();
        assert_eq!(c.rate_hz, 50.0);
        assert!((c.workspace.z_floor(0.10) - 0.20).abs() < 1e-12);
        assert!((c.workspace.z_floor(0.65) + 0.05).abs() < 1e-12);
        assert!((c.workspace.z_floor(0.375) - (0.20 - 0.4545 * 0.275)).abs() < 1e-4);
        // [ik.g4] is the solver's own default (kin uses that one).
        assert_eq!(c.ik.g4, IkG4Config::default());
        assert_eq!(c.ik.g4.params([0.5; 6]).home, [0.5; 6]);
    }

    #[test]
    fn the_g4_solver_and_its_parameters_are_read_and_checked() {
        let g4 = DEFAULT_TELEOP_TOML.replacen("solver = \"newton\"", "solver = \"g4\"", 1);
        let c = TeleopConfig::from_toml(&g4, "t.toml").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.ik.solver, IkSolverKind::G4);
        for (from, to, want) in [
            (
                "position_precision = 1.0e4",
                "position_precision = 0.0",
                "ik.g4.position_precision = 0: must be a positive number",
            ),
            (
                "orientation_precision = 1.0e3",
                "orientation_precision = -1.0",
                "ik.g4.orientation_precision = -1: must be a positive number",
            ),
            (
                "homing_precision = 1.0e-3",
                "homing_precision = inf",
                "ik.g4.homing_precision = inf: must be a positive number",
            ),
            (
                "joint_regularisation = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]",
                "joint_regularisation = [1.0, 1.0, nan, 1.0, 1.0, 1.0]",
                "ik.g4.joint_regularisation[2] = NaN: must be a positive number",
            ),
        ] {
            assert_refused(from, to, want);
        }
        // A user file written before [ik.g4] existed still loads, with the defaults.
        let start = DEFAULT_TELEOP_TOML.find("\n[ik.g4]").unwrap();
        let end = DEFAULT_TELEOP_TOML.find("\n[fallback]").unwrap();
        let old = format!(
            "{}{}",
            &DEFAULT_TELEOP_TOML[..start],
            &DEFAULT_TELEOP_TOML[end..]
        );
        let c = TeleopConfig::from_toml(&old, "t.toml").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.ik.g4, IkG4Config::default());
    }

    #[test]
    fn safety_values_have_upper_bounds() {
        let cases = [
            (
                "axes = [\"x\", \"y\", \"z\"]",
                "axes = [\"x\", \"y\", \"-z\"]",
                "a mirror, not a rotation",
            ),
            (
                "axes = [\"x\", \"y\", \"z\"]",
                "axes = [\"x\", \"x\", \"z\"]",
                "each tracker axis once",
            ),
            (
                "axes = [\"x\", \"y\", \"z\"]",
                "axes = [\"x\", \"up\", \"z\"]",
                "tracker.frame.axes[1] = \"up\"",
            ),
            (
                "gripper_open_m = 0.09",
                "gripper_open_m = 0.01",
                "need 0 <= closed < open",
            ),
            (
                "lost_s = 1.0",
                "lost_s = 0.1",
                "tracker.lost_s = 0.1: must be longer than tracker.stale_s",
            ),
            (
                "frozen_samples = 12",
                "frozen_samples = 1",
                "tracker.frozen_samples = 1: must be at least 2",
            ),
            (
                "max_linear_speed = 0.5",
                "max_linear_speed = 0.0",
                "tracker.max_linear_speed = 0: must be a positive number",
            ),
            (
                "\nmapping = \"reference\"",
                "\nmapping = \"sideways\"",
                "unknown variant `sideways`",
            ),
            (
                "staleness_s = 0.15",
                "staleness_s = 15",
                "input.staleness_s = 15: must be in (0, 1]",
            ),
            (
                "trigger_threshold = 0.5",
                "trigger_threshold = 0.0",
                "input.trigger_threshold = 0: must be in [0.1, 0.9]",
            ),
            (
                "axis_as_button = 0.5",
                "axis_as_button = 1.0",
                "input.axis_as_button = 1: must be in [0.2, 0.95]",
            ),
            (
                "follow_steady_ticks = 10",
                "follow_steady_ticks = 0",
                "safety.follow_steady_ticks = 0: must be in [1, 500]",
            ),
            (
                "max_dt_s = 0.1",
                "max_dt_s = 0.5",
                "max_dt_s = 0.5: must be in (0, 0.25]",
            ),
            (
                "max = 1.0",
                "max = 10.0",
                "speed.max = 10: must be in (0, 1]",
            ),
            (
                "linear_speed = 0.1",
                "linear_speed = 2.0",
                "arm.linear_speed = 2: must be in (0, 0.5]",
            ),
            (
                "max_joint_jump = 0.5",
                "max_joint_jump = 3.0",
                "ik.max_joint_jump = 3: must be in (0, 1]",
            ),
            (
                "duration_s = 4.0",
                "duration_s = 0.2",
                "home.duration_s = 0.2: must be in [1, 60]",
            ),
            (
                "max_joint_speed = 1.5",
                "max_joint_speed = 9.0",
                "max_joint_speed = 9: must be in (0, 3.14",
            ),
            (
                "max_lead_rad = 0.2",
                "max_lead_rad = 0.0",
                "safety.max_lead_rad = 0: must be in (0, 0.5]",
            ),
            (
                "min_clearance = 0.03",
                "min_clearance = 0.5",
                "collision.min_clearance = 0.5: must be in [0, 0.2]",
            ),
            (
                "link_radius = 0.045",
                "link_radius = 0.3",
                "collision.link_radius = 0.3: must be in (0, 0.15]",
            ),
            (
                "silent_pad_s = 0.5",
                "silent_pad_s = 5.0",
                "input.silent_pad_s = 5: must be in (0, 2]",
            ),
            (
                "max_linear = 0.2",
                "max_linear = 3.0",
                "base.max_linear = 3: must be in (0, 1]",
            ),
            (
                "table_z = -0.05",
                "table_z = 0.9",
                "workspace.table_z = 0.9: must be in [-0.5, 0.45]",
            ),
        ];
        for (from, to, want) in cases {
            assert_refused(from, to, want);
        }
    }

    #[test]
    fn bad_values_name_the_key() {
        let bad = DEFAULT_TELEOP_TOML.replace("deadzone = 0.15", "deadzone = 1.5");
        let e = TeleopConfig::from_toml(&bad, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.toml") && e.contains("input.deadzone = 1.5"),
            "{e}"
        );
        let unknown = format!("{DEFAULT_TELEOP_TOML}\nbogus = 1\n");
        let e = TeleopConfig::from_toml(&unknown, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
    }
}
