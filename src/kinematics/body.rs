//! The arm's body as geometry: where its joints, wrist centre, end effector and finger tips are for given
//! joints (FK of a few points), where an arm is mounted on the robot, and the arm as capsules
//! (shoulder → elbow → wrist → finger tips) with the minimum surface distance between two arms. Used by
//! the teleop core's collision guard and table check and by the simulator's contact detection, so both
//! agree on what "touching" means. Pure math.
//!
//! The segment distance is the closest-point routine of Ericson, *Real-Time Collision Detection* §5.1.9
//! (30 lines); a collision crate (parry3d) would pin its own nalgebra and add a large build for it.

use crate::kinematics::lie::{matrix_exp6, vec_to_se3};
use crate::kinematics::ArmModel;
use nalgebra::{Matrix4, Vector3, Vector4, Vector6};
use serde::{Deserialize, Serialize};

/// Where an arm's `base_link` sits in the robot frame (x forward, y left, z up): a translation and a
/// rotation about z.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mount {
    /// Position of the arm base in the robot frame (m).
    pub xyz: [f64; 3],
    /// Heading of the arm's x axis in the robot frame (rad, about z).
    #[serde(default)]
    pub yaw: f64,
}

impl Mount {
    /// A point given in the arm's base frame, in the robot frame.
    pub fn to_robot(&self, p: [f64; 3]) -> [f64; 3] {
        let (s, c) = self.yaw.sin_cos();
        [
            self.xyz[0] + c * p[0] - s * p[1],
            self.xyz[1] + s * p[0] + c * p[1],
            self.xyz[2] + p[2],
        ]
    }
}

/// Named points of one arm in its own base frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPoints {
    pub base: [f64; 3],
    pub shoulder: [f64; 3],
    pub elbow: [f64; 3],
    /// The spherical wrist's centre (where the wrist axes meet).
    pub wrist: [f64; 3],
    /// `ee_gripper_link`'s origin.
    pub ee: [f64; 3],
    /// The two finger tips: the EE point moved ± the finger position along the tool y axis.
    pub fingers: [[f64; 3]; 2],
}

impl ArmPoints {
    /// Every point the table check guards (wrist centre, EE, both finger tips).
    pub fn low_points(&self) -> [[f64; 3]; 4] {
        [self.wrist, self.ee, self.fingers[0], self.fingers[1]]
    }
}

/// FK of the arm's named points for joints `q` and gripper motor joint `gripper` (rad): the point of
/// joint i's axis moves with the joints before it; the fingers open with the gripper.
pub fn arm_points(model: &ArmModel, q: &[f64; 6], gripper: f64) -> ArmPoints {
    let axis_point = |j: usize| -> Vector3<f64> {
        let s = model.slist.column(j);
        let w = Vector3::new(s[0], s[1], s[2]);
        let v = Vector3::new(s[3], s[4], s[5]);
        w.cross(&v)
    };
    let mut t: Matrix4<f64> = Matrix4::identity();
    let mut through: [Matrix4<f64>; 6] = [Matrix4::identity(); 6];
    for (j, tj) in through.iter_mut().enumerate() {
        let s: Vector6<f64> = model.slist.column(j).into();
        t *= matrix_exp6(&vec_to_se3(&(s * q[j])));
        *tj = t;
    }
    let moved = |m: &Matrix4<f64>, p: Vector3<f64>| -> [f64; 3] {
        let r = m * Vector4::new(p.x, p.y, p.z, 1.0);
        [r.x, r.y, r.z]
    };
    let ee: Matrix4<f64> = through[5] * model.m;
    let at = [ee[(0, 3)], ee[(1, 3)], ee[(2, 3)]];
    let half = model.gripper.finger(model.gripper.clamp(gripper));
    let finger =
        |sign: f64| -> [f64; 3] { std::array::from_fn(|k| at[k] + sign * half * ee[(k, 1)]) };
    ArmPoints {
        base: [0.0, 0.0, 0.0],
        shoulder: moved(&through[0], axis_point(1)),
        elbow: moved(&through[1], axis_point(2)),
        wrist: moved(&through[3], axis_point(4)),
        ee: at,
        fingers: [finger(1.0), finger(-1.0)],
    }
}

/// A capsule: the points within `radius` of the segment a–b (robot frame, m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    pub a: [f64; 3],
    pub b: [f64; 3],
    pub radius: f64,
}

/// Number of capsules per arm.
pub const CAPSULES_PER_ARM: usize = 4;

/// One arm as capsules in the robot frame: shoulder→elbow, elbow→wrist, wrist→each finger tip.
pub fn arm_capsules(
    model: &ArmModel,
    mount: &Mount,
    q: &[f64; 6],
    gripper: f64,
    radius: f64,
) -> [Capsule; CAPSULES_PER_ARM] {
    let p = arm_points(model, q, gripper);
    let w = |x: [f64; 3]| mount.to_robot(x);
    let cap = |a: [f64; 3], b: [f64; 3]| Capsule {
        a: w(a),
        b: w(b),
        radius,
    };
    [
        cap(p.shoulder, p.elbow),
        cap(p.elbow, p.wrist),
        cap(p.wrist, p.fingers[0]),
        cap(p.wrist, p.fingers[1]),
    ]
}

/// Distance between the surfaces of two capsules (negative when they overlap).
pub fn capsule_distance(c1: &Capsule, c2: &Capsule) -> f64 {
    segment_distance(c1.a, c1.b, c2.a, c2.b) - c1.radius - c2.radius
}

/// The smallest surface distance between any capsule of one arm and any of the other (m; negative:
/// they overlap), with the indices of the closest pair.
pub fn clearance(a: &[Capsule], b: &[Capsule]) -> (f64, usize, usize) {
    let mut best = (f64::INFINITY, 0, 0);
    for (i, ca) in a.iter().enumerate() {
        for (j, cb) in b.iter().enumerate() {
            let d = capsule_distance(ca, cb);
            if d < best.0 {
                best = (d, i, j);
            }
        }
    }
    best
}

/// Shortest distance between segments p1–q1 and p2–q2 (Ericson §5.1.9; degenerate segments handled).
pub fn segment_distance(p1: [f64; 3], q1: [f64; 3], p2: [f64; 3], q2: [f64; 3]) -> f64 {
    let v = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
    let (p1, q1, p2, q2) = (v(p1), v(q1), v(p2), v(q2));
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    const EPS: f64 = 1e-12;
    let (s, t) = if a <= EPS && e <= EPS {
        (0.0, 0.0)
    } else if a <= EPS {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > EPS {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    let c1 = p1 + d1 * s;
    let c2 = p2 + d2 * t;
    (c1 - c2).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_end_at_the_fk_position_and_fingers_straddle_it() {
        let m = ArmModel::vx300s();
        let q = [0.3, -0.5, 0.7, 0.2, -0.4, 0.1];
        let p = arm_points(&m, &q, m.gripper.open);
        let t = m.fk(&Vector6::from_column_slice(&q));
        for k in 0..3 {
            assert!((p.ee[k] - t[(k, 3)]).abs() < 1e-12);
            let mid = 0.5 * (p.fingers[0][k] + p.fingers[1][k]);
            assert!((mid - p.ee[k]).abs() < 1e-12);
        }
        let gap = segment_distance(p.fingers[0], p.fingers[0], p.fingers[1], p.fingers[1]);
        assert!((gap - 2.0 * m.gripper.finger_open).abs() < 1e-9, "{gap}");
        // At zero joints the wrist centre is SPEC §1.1's (0.35955, 0, 0.42705).
        let z = arm_points(&m, &[0.0; 6], m.gripper.closed);
        assert!((z.wrist[0] - 0.35955).abs() < 1e-9 && (z.wrist[2] - 0.42705).abs() < 1e-9);
    }

    #[test]
    fn segment_distance_cases() {
        // Crossing skew lines 1 m apart.
        let d = segment_distance(
            [-1.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, -1.0, 1.0],
            [0.0, 1.0, 1.0],
        );
        assert!((d - 1.0).abs() < 1e-12);
        // Parallel, overlapping in x, 0.5 apart.
        let d = segment_distance(
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 0.5, 0.0],
            [2.0, 0.5, 0.0],
        );
        assert!((d - 0.5).abs() < 1e-12);
        // End to end along a line.
        let d = segment_distance(
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
            [4.0, 0.0, 0.0],
        );
        assert!((d - 2.0).abs() < 1e-12);
        // Point to segment.
        let d = segment_distance(
            [0.5, 2.0, 0.0],
            [0.5, 2.0, 0.0],
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
        );
        assert!((d - 2.0).abs() < 1e-12);
        // Brute force on a few random pairs.
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _ in 0..200 {
            let p: [[f64; 3]; 4] = std::array::from_fn(|_| [rnd(), rnd(), rnd()]);
            let d = segment_distance(p[0], p[1], p[2], p[3]);
            let mut brute = f64::INFINITY;
            for i in 0..=200 {
                for j in 0..=200 {
                    let (s, t) = (i as f64 / 200.0, j as f64 / 200.0);
                    let a: [f64; 3] = std::array::from_fn(|k| p[0][k] + s * (p[1][k] - p[0][k]));
                    let b: [f64; 3] = std::array::from_fn(|k| p[2][k] + t * (p[3][k] - p[2][k]));
                    let dd =
                        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2))
                            .sqrt();
                    brute = brute.min(dd);
                }
            }
            assert!(d <= brute + 1e-12 && brute - d < 0.02, "{d} vs {brute}");
        }
    }

    #[test]
    fn two_arms_at_home_are_well_apart_and_a_mirrored_reach_closes_the_gap() {
        let m = ArmModel::vx300s();
        let left = Mount {
            xyz: [0.0, 0.30, 0.0],
            yaw: 0.0,
        };
        let right = Mount {
            xyz: [0.0, -0.30, 0.0],
            yaw: 0.0,
        };
        let home = m.poses.home;
        let a = arm_capsules(&m, &left, &home, m.gripper.open, 0.045);
        let b = arm_capsules(&m, &right, &home, m.gripper.open, 0.045);
        let (d, _, _) = clearance(&a, &b);
        // 0.6 m apart, less two finger offsets (0.058 each) and two radii.
        assert!(
            (d - (0.6 - 2.0 * m.gripper.finger_open - 0.09)).abs() < 1e-6,
            "{d}"
        );
        // Both waists turned toward the middle: the arms meet.
        let mut ql = home;
        ql[0] = -1.5;
        let mut qr = home;
        qr[0] = 1.5;
        let a = arm_capsules(&m, &left, &ql, m.gripper.open, 0.045);
        let b = arm_capsules(&m, &right, &qr, m.gripper.open, 0.045);
        let (d, i, j) = clearance(&a, &b);
        assert!(d < 0.0, "{d} {i} {j} {:?} {:?}", a, b);
        // A mount's yaw turns the arm about z.
        let turned = Mount {
            xyz: [1.0, 0.0, 0.0],
            yaw: std::f64::consts::FRAC_PI_2,
        };
        let p = turned.to_robot([1.0, 0.0, 0.5]);
        assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 1.0).abs() < 1e-12 && p[2] == 0.5);
    }
}
