//! The gravity torque of a ViperX arm from lumped link masses placed on `body`'s points. Shared by the
//! simulator (its servos hold against it) and the teleop core's effort-based force estimate (what the
//! servos must give at rest, so the rest of the effort is an external load).

use super::body;
use super::ArmModel;
use nalgebra::{Vector3, Vector6};

/// Gravitational acceleration (m/s²).
pub const G: f64 = 9.81;

/// Lumped masses of one arm (kg): where each sits and after which joint it rides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMasses {
    /// Upper arm, at the middle of shoulder → elbow (moves with joints 0–1).
    pub upper_arm: f64,
    /// Forearm, at the middle of elbow → wrist centre (moves with joints 0–3).
    pub forearm: f64,
    /// Wrist and gripper, at the middle of wrist centre → EE (moves with joints 0–5).
    pub hand: f64,
}

/// Gravity torque on each joint (N·m, about the joint's positive axis) of an arm at `q` carrying
/// `payload` kg at the EE: the virtual work of each mass's weight through the joint's screw axis
/// (space Jacobian column j = (ω, v); a point p moves at v + ω × p per unit joint rate).
pub fn gravity_torque(
    model: &ArmModel,
    masses: &ArmMasses,
    q: &[f64; 6],
    payload: f64,
) -> [f64; 6] {
    let p = body::arm_points(model, q, model.gripper.closed);
    let v = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
    let mid = |a: [f64; 3], b: [f64; 3]| (v(a) + v(b)) * 0.5;
    // (point, mass, last joint it moves with)
    let loads = [
        (mid(p.shoulder, p.elbow), masses.upper_arm, 1),
        (mid(p.elbow, p.wrist), masses.forearm, 3),
        (mid(p.wrist, p.ee), masses.hand, 5),
        (v(p.ee), payload, 5),
    ];
    let js = model.jacobian(&Vector6::from_column_slice(q));
    let weight = |m: f64| Vector3::new(0.0, 0.0, -m * G);
    std::array::from_fn(|j| {
        let w = Vector3::new(js[(0, j)], js[(1, j)], js[(2, j)]);
        let lin = Vector3::new(js[(3, j)], js[(4, j)], js[(5, j)]);
        loads
            .iter()
            .filter(|(_, m, last)| j <= *last && *m > 0.0)
            .map(|(pt, m, _)| weight(*m).dot(&(lin + w.cross(pt))))
            .sum()
    })
}

/// The ViperX 300s link masses the simulator uses (kg), and the teleop core's gravity model.
pub const VX300S_MASSES: ArmMasses = ArmMasses {
    upper_arm: 0.8,
    forearm: 0.65,
    hand: 0.6,
};
