//! Pose teleoperation (SPEC §6, the G4 system): tracker sensors → a hand pose in the robot frame →
//! an EE target per arm. The math is pure functions (hand pose from an index–thumb pair or one body,
//! the gripper from the pinch, the reference-fixed clutch mapping, the human-fixed sphere mapping);
//! [`PoseDriver`] is the per-arm clutch state the step runs every tick. No I/O, no clock.

use super::config::{HandSensors, TeleopConfig};
use super::types::*;
use crate::kinematics::lie::{matrix_log3, rot, so3_to_vec, trans};
use crate::kinematics::sphere::{fit_sphere, SphereFit};
use nalgebra::{Matrix3, Matrix4, Quaternion, UnitQuaternion, Vector3};

/// A hand in the robot frame (tracker frame rotated by T_RS).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPose {
    pub p: Vector3<f64>,
    pub r: Matrix3<f64>,
    /// Index–thumb distance (m) for a pair; `None` for a single body.
    pub pinch: Option<f64>,
}

/// The rotation of a quaternion [x, y, z, w] (normalised here).
pub fn quat_rot(q: &[f64; 4]) -> Matrix3<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]))
        .to_rotation_matrix()
        .into_inner()
}

/// G4 §4.2.1: position = the midpoint of index and thumb; ŷ along index − thumb, x̂ the index sensor's
/// x axis made orthogonal to ŷ, ẑ = x̂ × ŷ. `None` when the two sensors coincide or the index x axis
/// lies along ŷ (no orientation can be had).
pub fn hand_from_pair(
    index: &SensorReading,
    thumb: &SensorReading,
    rs: &Matrix3<f64>,
) -> Option<HandPose> {
    let pi = rs * Vector3::from(index.p);
    let pt = rs * Vector3::from(thumb.p);
    let d = pi - pt;
    let pinch = d.norm();
    if pinch < 1e-4 {
        return None;
    }
    let y = d / pinch;
    let xi = rs * quat_rot(&index.q) * Vector3::x();
    let x = xi - y * y.dot(&xi);
    if x.norm() < 1e-3 {
        return None;
    }
    let x = x.normalize();
    let z = x.cross(&y);
    Some(HandPose {
        p: (pi + pt) / 2.0,
        r: Matrix3::from_columns(&[x, y, z]),
        pinch: Some(pinch),
    })
}

/// One rigid body per hand: its pose, rotated into the robot frame.
pub fn hand_from_body(body: &SensorReading, rs: &Matrix3<f64>) -> HandPose {
    HandPose {
        p: rs * Vector3::from(body.p),
        r: rs * quat_rot(&body.q),
        pinch: None,
    }
}

/// The gripper opening (0 closed … 1 open) from the index–thumb distance, linear between the
/// calibrated closed and open distances.
pub fn pinch_opening(pinch: f64, closed: f64, open: f64) -> f64 {
    ((pinch - closed) / (open - closed)).clamp(0.0, 1.0)
}

/// What the clutch captured on engage: the hand pose and the arm's commanded EE pose (arm frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    pub hand_p: Vector3<f64>,
    pub hand_r: Matrix3<f64>,
    pub ee: Matrix4<f64>,
    /// The motion scale the anchor was taken with (a scale change re-anchors).
    pub scale: f64,
}

fn pose(r: &Matrix3<f64>, p: &Vector3<f64>) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    t.fixed_view_mut::<3, 1>(0, 3).copy_from(p);
    t
}

/// Rz(yaw): robot frame → an arm mounted with that yaw is `rz(yaw)ᵀ`.
pub fn rz(yaw: f64) -> Matrix3<f64> {
    let (s, c) = yaw.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Reference-fixed mapping (SPEC §6): e* = e0 + k·(p − p0), R* = (R·R0ᵀ)·R_E0, the hand's motion
/// taken from the robot frame into the arm's base frame (mount yaw `mount_yaw`).
pub fn reference_target(a: &Anchor, hand: &HandPose, mount_yaw: f64) -> Matrix4<f64> {
    let m = rz(mount_yaw);
    let dp = m.transpose() * (hand.p - a.hand_p) * a.scale;
    let dr = m.transpose() * (hand.r * a.hand_r.transpose()) * m;
    pose(&(dr * rot(&a.ee)), &(trans(&a.ee) + dp))
}

/// Human-fixed mapping (SPEC §6): u = (p − ŝ)/r̂, e* = s_robot + r_robot·u, with `p` in the body frame
/// and the result in the arm's base frame.
pub fn human_position(
    p_body: &Vector3<f64>,
    cal: &ArmCalibration,
    shoulder: &Vector3<f64>,
    reach: f64,
    mount_yaw: f64,
) -> Vector3<f64> {
    let u = (p_body - Vector3::from(cal.center)) / cal.radius;
    shoulder + rz(mount_yaw).transpose() * u * reach
}

/// The hand pose in the body frame the human mapping uses: relative to the chest sensor when there is
/// one, else the robot frame itself.
pub fn body_frame(hand: &HandPose, chest: Option<&HandPose>) -> Vector3<f64> {
    match chest {
        Some(c) => c.r.transpose() * (hand.p - c.p),
        None => hand.p,
    }
}

/// The yaw that makes the hand's heading (its x axis, horizontal part) robot +x, added to the current
/// frame yaw. `None` when the hand points straight up or down.
pub fn forward_yaw(hand: &HandPose, current_yaw: f64) -> Option<f64> {
    let x = hand.r * Vector3::x();
    let h = (x[0] * x[0] + x[1] * x[1]).sqrt();
    if h < 0.2 {
        return None;
    }
    let y = current_yaw - x[1].atan2(x[0]);
    Some((y + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI)
}

/// The twist that moves `from` toward `to` within one tick of `dt`, each part capped by the
/// speeds (m/s, rad/s): linear velocity in the arm frame, `spin` an angular velocity in the arm frame.
pub fn chase(
    from: &Matrix4<f64>,
    to: &Matrix4<f64>,
    dt: f64,
    max_lin: f64,
    max_ang: f64,
) -> ([f64; 3], [f64; 3]) {
    if dt <= 0.0 {
        return ([0.0; 3], [0.0; 3]);
    }
    let dp = trans(to) - trans(from);
    let w = so3_to_vec(&matrix_log3(&(rot(to) * rot(from).transpose())));
    let cap = |v: Vector3<f64>, max: f64| {
        let n = v.norm() / dt;
        let v = v / dt;
        if n > max {
            v * (max / n)
        } else {
            v
        }
    };
    (cap(dp, max_lin).into(), cap(w, max_ang).into())
}

/// The sensors a side's hand needs under this config.
pub fn hand_roles(side: Side, hands: HandSensors) -> &'static [SensorRole] {
    match (side, hands) {
        (Side::Left, HandSensors::Pair) => &[SensorRole::LeftIndex, SensorRole::LeftThumb],
        (Side::Right, HandSensors::Pair) => &[SensorRole::RightIndex, SensorRole::RightThumb],
        (Side::Left, HandSensors::Body) => &[SensorRole::LeftHand],
        (Side::Right, HandSensors::Body) => &[SensorRole::RightHand],
    }
}

/// The hand of `side` from this tick's sensors, or the first required sensor that is missing or bad.
pub fn hand_of(
    side: Side,
    cfg: &TeleopConfig,
    snap: Option<&TrackerSnapshot>,
    rs: &Matrix3<f64>,
) -> Result<HandPose, (SensorRole, SensorState)> {
    let roles = hand_roles(side, cfg.tracker.hands);
    let Some(snap) = snap else {
        return Err((roles[0], SensorState::Lost));
    };
    let mut got = Vec::with_capacity(2);
    for &r in roles {
        match snap.get(r) {
            Some(s) if s.state == SensorState::Ok => got.push(*s),
            Some(s) => return Err((r, s.state)),
            None => return Err((r, SensorState::Lost)),
        }
    }
    match got.as_slice() {
        [body] => Ok(hand_from_body(body, rs)),
        [index, thumb] => hand_from_pair(index, thumb, rs).ok_or((roles[0], SensorState::Frozen)),
        _ => Err((roles[0], SensorState::Lost)),
    }
}

/// Per-arm clutch state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Clutch {
    /// Engaged: the anchor of this engagement.
    pub anchor: Option<Anchor>,
    /// A fault, a block or a stop ended the engagement: the clutch must be released and pressed
    /// again before this arm follows the hand (it will not resume on its own).
    pub needs_release: bool,
    /// The clutch's latch from the keyboard (a toggle: terminals do not report key releases).
    pub latched: bool,
    /// Why the last engagement ended or was refused (for the console).
    pub why: Option<ClutchHold>,
}

/// The calibration sweep in progress (human-fixed mapping).
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    pub side: Side,
    pub points: Vec<[f64; 3]>,
    pub fit: Option<SphereFit>,
}

/// Samples closer than this (m) to the previous one are skipped: a still arm adds nothing.
pub const SWEEP_SPACING_M: f64 = 0.005;

impl Sweep {
    pub fn new(side: Side) -> Sweep {
        Sweep {
            side,
            points: Vec::new(),
            fit: None,
        }
    }

    /// Adds a hand position (body frame) when it moved far enough; refits every few samples.
    pub fn add(&mut self, p: &Vector3<f64>, cfg: &TeleopConfig) {
        let far = self
            .points
            .last()
            .is_none_or(|l| (Vector3::from(*l) - p).norm() >= SWEEP_SPACING_M);
        if far {
            self.points.push((*p).into());
            let n = self.points.len();
            if n >= cfg.calibration.min_samples && (n.is_multiple_of(5) || self.fit.is_none()) {
                self.fit = Some(fit_sphere(&self.points, &cfg.calibration));
            }
        }
    }

    /// The final fit over every sample.
    pub fn finish(&self, cfg: &TeleopConfig) -> SphereFit {
        fit_sphere(&self.points, &cfg.calibration)
    }
}

impl Sweep {
    pub fn status(&self) -> SweepStatus {
        SweepStatus {
            side: self.side,
            samples: self.points.len(),
            rms: self.fit.as_ref().map(|f| f.rms),
            radius: self.fit.as_ref().map(|f| f.radius),
            planarity: self.fit.as_ref().map(|f| f.planarity),
            ok: self.fit.as_ref().is_some_and(|f| f.ok),
            reason: match &self.fit {
                Some(f) => f.reason.clone(),
                None => "sweep the straight arm: up and down, then left and right".into(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::lie::axis_angle;

    fn reading(p: [f64; 3], q: [f64; 4]) -> SensorReading {
        SensorReading {
            p,
            q,
            state: SensorState::Ok,
            age: 0.0,
            rate_hz: 120.0,
            count: 1,
        }
    }

    fn close(a: &Matrix4<f64>, b: &Matrix4<f64>, tol: f64) -> bool {
        (a - b).amax() < tol
    }

    #[test]
    fn a_pair_gives_the_midpoint_the_pinch_and_g4s_axes() {
        let id = Matrix3::identity();
        // Index above-left of the thumb; index sensor's x axis along robot x.
        let index = reading([0.30, 0.04, 1.0], [0.0, 0.0, 0.0, 1.0]);
        let thumb = reading([0.30, -0.04, 1.0], [0.0, 0.0, 0.0, 1.0]);
        let h = hand_from_pair(&index, &thumb, &id).unwrap();
        assert!((h.p - Vector3::new(0.30, 0.0, 1.0)).norm() < 1e-12);
        assert!((h.pinch.unwrap() - 0.08).abs() < 1e-12);
        assert!((h.r - Matrix3::identity()).amax() < 1e-12, "{}", h.r);
        // The index x axis tilted toward ŷ is made orthogonal: still x̂ = robot x.
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3);
        let qv = [q.i, q.j, q.k, q.w];
        let h = hand_from_pair(&reading(index.p, qv), &thumb, &id).unwrap();
        assert!((h.r - Matrix3::identity()).amax() < 1e-12);
        // A signed permutation frame (tracker x = robot −y …) rotates everything.
        let rs = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let h2 = hand_from_pair(&index, &thumb, &rs).unwrap();
        assert!((h2.p - rs * Vector3::new(0.30, 0.0, 1.0)).norm() < 1e-12);
        assert!((h2.r - rs).amax() < 1e-12);
        assert_eq!(
            hand_from_pair(&index, &reading(index.p, [0.0, 0.0, 0.0, 1.0]), &id),
            None
        );
        assert!((pinch_opening(0.055, 0.02, 0.09) - 0.5).abs() < 1e-12);
        assert_eq!(pinch_opening(0.0, 0.02, 0.09), 0.0);
        assert_eq!(pinch_opening(0.2, 0.02, 0.09), 1.0);
    }

    /// Hand-computed: the anchor at hand (0.3, 0, 1), EE at (0.4, 0.1, 0.2) tool-down. The hand moves
    /// +5 cm x, −2 cm z and turns 0.2 rad about z: the EE moves the same (scale 1) or half (0.5), and
    /// turns 0.2 rad about the base z axis, whatever its own orientation.
    #[test]
    fn reference_mapping_moves_and_turns_by_the_hand_delta() {
        let ee_r = axis_angle(&Vector3::y(), 1.2);
        let ee = pose(&ee_r, &Vector3::new(0.4, 0.1, 0.2));
        let a = Anchor {
            hand_p: Vector3::new(0.3, 0.0, 1.0),
            hand_r: axis_angle(&Vector3::x(), 0.4),
            ee,
            scale: 1.0,
        };
        // No motion: exactly the anchor (no jump on engage).
        let still = HandPose {
            p: a.hand_p,
            r: a.hand_r,
            pinch: None,
        };
        assert!(close(&reference_target(&a, &still, 0.0), &ee, 1e-12));
        let turn = axis_angle(&Vector3::z(), 0.2);
        let moved = HandPose {
            p: a.hand_p + Vector3::new(0.05, 0.0, -0.02),
            r: turn * a.hand_r,
            pinch: None,
        };
        let t = reference_target(&a, &moved, 0.0);
        let want = pose(&(turn * ee_r), &Vector3::new(0.45, 0.1, 0.18));
        assert!(close(&t, &want, 1e-12), "{t}");
        let half = Anchor { scale: 0.5, ..a };
        let t = reference_target(&half, &moved, 0.0);
        assert!((trans(&t) - Vector3::new(0.425, 0.1, 0.19)).norm() < 1e-12);
        // An arm mounted turned 90° left: robot +x is the arm's −y.
        let t = reference_target(&a, &moved, std::f64::consts::FRAC_PI_2);
        assert!(
            (trans(&t) - Vector3::new(0.4, 0.05, 0.18)).norm() < 1e-12,
            "{t}"
        );
        // Re-anchoring at the moved hand and the new EE: no jump again.
        let again = Anchor {
            hand_p: moved.p,
            hand_r: moved.r,
            ee: t,
            scale: 1.0,
        };
        assert!(close(
            &reference_target(&again, &moved, std::f64::consts::FRAC_PI_2),
            &t,
            1e-12
        ));
    }

    #[test]
    fn human_mapping_scales_the_operator_sphere_onto_the_reach() {
        let cal = ArmCalibration {
            center: [0.0, -0.2, 1.4],
            radius: 0.6,
            rms: 0.003,
        };
        let shoulder = Vector3::new(0.0, 0.0, 0.127);
        // Straight ahead at full reach → the robot's full reach ahead of its shoulder.
        let p = Vector3::new(0.6, -0.2, 1.4);
        let e = human_position(&p, &cal, &shoulder, 0.75, 0.0);
        assert!((e - Vector3::new(0.75, 0.0, 0.127)).norm() < 1e-12);
        // Half-way down in front: (0.3, 0, −0.3)/0.6 · 0.75.
        let p = Vector3::new(0.3, -0.2, 1.1);
        let e = human_position(&p, &cal, &shoulder, 0.75, 0.0);
        assert!((e - Vector3::new(0.375, 0.0, 0.127 - 0.375)).norm() < 1e-12);
        // In the chest frame: for a chest turned 90° left, a hand at robot +y is straight ahead.
        let chest = HandPose {
            p: Vector3::new(0.0, 0.0, 1.4),
            r: axis_angle(&Vector3::z(), std::f64::consts::FRAC_PI_2),
            pinch: None,
        };
        let hand = HandPose {
            p: Vector3::new(0.0, 0.6, 1.4),
            r: Matrix3::identity(),
            pinch: None,
        };
        assert!((body_frame(&hand, Some(&chest)) - Vector3::new(0.6, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn forward_reset_turns_the_hand_heading_onto_robot_x() {
        let h = HandPose {
            p: Vector3::zeros(),
            r: axis_angle(&Vector3::z(), 0.5),
            pinch: None,
        };
        let y = forward_yaw(&h, 0.1).unwrap();
        assert!((y - (0.1 - 0.5)).abs() < 1e-12);
        // Applying it: the heading seen through the new yaw is +x.
        let seen = rz(y - 0.1) * h.r * Vector3::x();
        assert!((seen - Vector3::x()).norm() < 1e-12);
        let up = HandPose {
            r: axis_angle(&Vector3::y(), -std::f64::consts::FRAC_PI_2),
            ..h
        };
        assert_eq!(forward_yaw(&up, 0.0), None);
    }

    #[test]
    fn chase_caps_each_part_and_reaches_a_near_target() {
        let from = Matrix4::identity();
        let to = pose(
            &axis_angle(&Vector3::z(), 0.01),
            &Vector3::new(0.003, 0.0, 0.0),
        );
        let (v, w) = chase(&from, &to, 0.02, 0.5, 2.0);
        assert!((Vector3::from(v) * 0.02 - Vector3::new(0.003, 0.0, 0.0)).norm() < 1e-12);
        assert!((Vector3::from(w) * 0.02 - Vector3::new(0.0, 0.0, 0.01)).norm() < 1e-12);
        let far = pose(
            &axis_angle(&Vector3::x(), 1.0),
            &Vector3::new(0.3, 0.4, 0.0),
        );
        let (v, w) = chase(&from, &far, 0.02, 0.5, 2.0);
        assert!((Vector3::from(v).norm() - 0.5).abs() < 1e-12);
        assert!((Vector3::from(w).norm() - 2.0).abs() < 1e-12);
        assert!((Vector3::from(v).normalize() - Vector3::new(0.6, 0.8, 0.0)).norm() < 1e-12);
    }
}
