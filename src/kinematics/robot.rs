//! The arm as data: screw axes, home pose, joint limits with safety buffers, named poses and gripper
//! range, loaded from a robot description TOML (the vx300s one is embedded). Nothing else in the
//! program hard-codes a kinematic constant.

use crate::config::{self, ConfigError, TomlFile};
use nalgebra::{Matrix4, Matrix6, Vector6};
use serde::Deserialize;
use std::f64::consts::PI;
use std::path::Path;

pub const VX300S_TOML: &str = include_str!("../config/vx300s.toml");

/// The description file as written; `ArmModel` is what it means (checked by `ArmModel::check`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDescription {
    name: String,
    joint_names: [String; 6],
    screw_axes: [[f64; 6]; 6],
    home_pose: [[f64; 4]; 4],
    limits: RawLimits,
    gripper: GripperRange,
    poses: NamedPoses,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLimits {
    lower: [f64; 6],
    upper: [f64; 6],
    buffer: [f64; 6],
    velocity: [f64; 6],
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperRange {
    pub closed: f64,
    pub open: f64,
    pub finger_closed: f64,
    pub finger_open: f64,
}

impl GripperRange {
    /// Normalised opening in [0, 1] (0 closed, 1 open), as LeRobot's state vector stores it.
    pub fn normalise(&self, g: f64) -> f64 {
        (g - self.closed) / (self.open - self.closed)
    }
    /// The motor joint of a normalised opening (the inverse of `normalise`).
    pub fn denormalise(&self, n: f64) -> f64 {
        self.closed + n * (self.open - self.closed)
    }
    pub fn clamp(&self, g: f64) -> f64 {
        g.clamp(self.closed.min(self.open), self.closed.max(self.open))
    }
    pub fn finger(&self, g: f64) -> f64 {
        self.finger_closed + self.normalise(self.clamp(g)) * (self.finger_open - self.finger_closed)
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedPoses {
    pub home: [f64; 6],
    pub sleep: [f64; 6],
}

/// Joint limits in rad, with the buffered (commandable) range derived from them.
#[derive(Debug, Clone, PartialEq)]
pub struct JointLimits {
    pub lower: [f64; 6],
    pub upper: [f64; 6],
    pub buffer: [f64; 6],
    pub velocity: [f64; 6],
}

impl JointLimits {
    pub fn buffered_lower(&self, i: usize) -> f64 {
        self.lower[i] + self.buffer[i]
    }
    pub fn buffered_upper(&self, i: usize) -> f64 {
        self.upper[i] - self.buffer[i]
    }
    /// Interbotix' `_wrap_theta_list`: wrap into [−π, π), then shift by 2π if that lands outside the
    /// URDF limits.
    pub fn wrap(&self, q: &Vector6<f64>) -> Vector6<f64> {
        let mut out = *q;
        for i in 0..6 {
            let mut x = (q[i] + PI).rem_euclid(2.0 * PI) - PI;
            if x < self.lower[i] {
                x += 2.0 * PI;
            } else if x > self.upper[i] {
                x -= 2.0 * PI;
            }
            out[i] = x;
        }
        out
    }
    /// A *measured* joint reading as the representative (x, x ± 2π) nearest the URDF range: a driver
    /// that reports waist 6.28 reads 0.0, while a reading a few mrad past a hard limit (servos overshoot)
    /// stays where it is — `wrap` would move an elbow at 1.61 to −4.67 and the core would command the
    /// opposite limit. A reading inside the range is returned bit for bit.
    pub fn wrap_measured(&self, q: &Vector6<f64>) -> Vector6<f64> {
        let mut out = *q;
        for i in 0..6 {
            let dist = |x: f64| (self.lower[i] - x).max(x - self.upper[i]).max(0.0);
            let base = (q[i] + PI).rem_euclid(2.0 * PI) - PI;
            let mut best = q[i];
            for x in [base - 2.0 * PI, base, base + 2.0 * PI] {
                if dist(x) < dist(best) - 1e-12 {
                    best = x;
                }
            }
            out[i] = best;
        }
        out
    }
    /// First joint outside the buffered range, if any.
    pub fn first_violation(&self, q: &Vector6<f64>) -> Option<usize> {
        (0..6).find(|&i| !(q[i] >= self.buffered_lower(i) && q[i] <= self.buffered_upper(i)))
    }
    pub fn within_buffered(&self, q: &Vector6<f64>) -> bool {
        self.first_violation(q).is_none()
    }
    /// Distance (rad) from each joint to the nearer buffered limit; negative when outside.
    pub fn margins(&self, q: &Vector6<f64>) -> [f64; 6] {
        std::array::from_fn(|i| (q[i] - self.buffered_lower(i)).min(self.buffered_upper(i) - q[i]))
    }
    pub fn clamp_buffered(&self, q: &Vector6<f64>) -> Vector6<f64> {
        Vector6::from_fn(|i, _| q[i].clamp(self.buffered_lower(i), self.buffered_upper(i)))
    }
}

/// A 6-DoF arm: everything the kinematics and the safety layer need.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmModel {
    pub name: String,
    pub joint_names: [String; 6],
    /// Screw axes as columns (Modern Robotics' `Slist`).
    pub slist: Matrix6<f64>,
    pub m: Matrix4<f64>,
    pub limits: JointLimits,
    pub gripper: GripperRange,
    pub poses: NamedPoses,
}

impl ArmModel {
    /// The embedded ViperX 300s description.
    pub fn vx300s() -> ArmModel {
        // The embedded file is checked by a unit test; failing here is a build defect, not user input.
        Self::from_toml(VX300S_TOML, "<embedded vx300s.toml>").unwrap_or_else(|e| panic!("{e}"))
    }

    pub fn load(path: &Path) -> Result<ArmModel, ConfigError> {
        config::load_toml(path)
    }

    pub fn from_toml(text: &str, path: &str) -> Result<ArmModel, ConfigError> {
        config::parse_toml(text, path)
    }

    /// Checks a parsed description and builds the model; the message names the key and the value.
    fn from_raw(raw: RawDescription) -> Result<ArmModel, String> {
        let mut slist = Matrix6::zeros();
        for (j, axis) in raw.screw_axes.iter().enumerate() {
            let w = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
            if (w - 1.0).abs() > 1e-9 && w > 1e-12 {
                return Err(format!(
                    "screw_axes[{j}] has |ω| = {w}; a revolute axis needs a unit ω (fix the first three numbers)"
                ));
            }
            for (r, v) in axis.iter().enumerate() {
                slist[(r, j)] = *v;
            }
        }
        let m = Matrix4::from_fn(|r, c| raw.home_pose[r][c]);
        if (0..3).any(|c| m[(3, c)] != 0.0) || m[(3, 3)] != 1.0 {
            return Err("home_pose's last row must be [0, 0, 0, 1]".into());
        }
        let l = &raw.limits;
        for i in 0..6 {
            let name = &raw.joint_names[i];
            if !(l.lower[i] < l.upper[i]) {
                return Err(format!(
                    "limits for {name}: lower {} is not below upper {}",
                    l.lower[i], l.upper[i]
                ));
            }
            if !(l.buffer[i] >= 0.0 && l.lower[i] + l.buffer[i] < l.upper[i] - l.buffer[i]) {
                return Err(format!(
                    "limits.buffer for {name} = {} leaves no commandable range (must be ≥ 0 and < half the range)",
                    l.buffer[i]
                ));
            }
            if !(l.velocity[i] > 0.0) {
                return Err(format!(
                    "limits.velocity for {name} = {} must be > 0 rad/s",
                    l.velocity[i]
                ));
            }
        }
        let limits = JointLimits {
            lower: l.lower,
            upper: l.upper,
            buffer: l.buffer,
            velocity: l.velocity,
        };
        for (pose, q) in [("home", raw.poses.home), ("sleep", raw.poses.sleep)] {
            if let Some(i) = limits.first_violation(&Vector6::from_column_slice(&q)) {
                return Err(format!(
                    "poses.{pose}: {} = {} lies outside the buffered limits [{:.4}, {:.4}]",
                    raw.joint_names[i],
                    q[i],
                    limits.buffered_lower(i),
                    limits.buffered_upper(i)
                ));
            }
        }
        if !(raw.gripper.closed != raw.gripper.open) {
            return Err("gripper.closed and gripper.open must differ".into());
        }
        Ok(ArmModel {
            name: raw.name,
            joint_names: raw.joint_names,
            slist,
            m,
            limits,
            gripper: raw.gripper,
            poses: raw.poses,
        })
    }

    pub fn fk(&self, q: &Vector6<f64>) -> Matrix4<f64> {
        super::fkin_space(&self.m, &self.slist, q)
    }
    pub fn jacobian(&self, q: &Vector6<f64>) -> Matrix6<f64> {
        super::jacobian_space(&self.slist, q)
    }
}

impl TomlFile for ArmModel {
    const WHAT: &'static str = "robot description";
    const SHIPPED: &'static str = "src/config/vx300s.toml";
    type Raw = RawDescription;
    fn check(raw: RawDescription) -> Result<ArmModel, String> {
        ArmModel::from_raw(raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measured_readings_wrap_to_the_nearest_representative() {
        let l = ArmModel::vx300s().limits;
        let q = Vector6::new(2.0 * PI + 0.1, -0.5, 1.6106, -2.0 * PI + 0.2, 0.3, 3.2);
        let w = l.wrap_measured(&q);
        assert!((w[0] - 0.1).abs() < 1e-12, "{}", w[0]);
        assert_eq!(w[1], -0.5);
        // Past the elbow's upper limit by 5 mrad: kept (wrap() would give -4.67).
        assert_eq!(w[2], 1.6106);
        assert!(l.wrap(&q)[2] < -4.0);
        assert!((w[3] - 0.2).abs() < 1e-12);
        // Just past +π on wrist_rotate: the representative just above -π is inside the range.
        assert!((w[5] - (3.2 - 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn embedded_description_parses_and_matches_spec() {
        let arm = ArmModel::vx300s();
        assert_eq!(arm.joint_names[0], "waist");
        assert_eq!(arm.m[(0, 3)], 0.536494);
        assert_eq!(arm.slist[(5, 2)], 0.05955);
        assert!(arm
            .limits
            .within_buffered(&Vector6::from_column_slice(&arm.poses.home)));
    }

    #[test]
    fn interbotix_sleep_pose_is_rejected() {
        let bad = VX300S_TOML.replace(
            "sleep = [0.0, -1.70, 1.50, 0.0, -1.70, 0.0]",
            "sleep = [0.0, -2.05, 1.7, 0.0, -2.0, 0.0]",
        );
        let err = ArmModel::from_toml(&bad, "x.toml").unwrap_err().to_string();
        assert!(
            err.contains("poses.sleep") && err.contains("shoulder"),
            "{err}"
        );
    }

    #[test]
    fn wrap_brings_raw_newton_output_back_into_limits() {
        let arm = ArmModel::vx300s();
        let q = Vector6::new(
            0.1 + 4.0 * PI,
            -0.5 - 2.0 * PI,
            0.3,
            3.0 + 2.0 * PI,
            0.2,
            -3.1,
        );
        let w = arm.limits.wrap(&q);
        assert!(
            (w[0] - 0.1).abs() < 1e-9 && (w[1] + 0.5).abs() < 1e-9 && (w[3] - 3.0).abs() < 1e-9
        );
        assert!((w[5] + 3.1).abs() < 1e-12);
    }
}
