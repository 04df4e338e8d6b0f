//! The simulator's arm physics, as pure functions of joints: the gravity torque (`kinematics::gravity`,
//! shared with the teleop core's effort-based force estimate), and how deep an arm is in contact with the other arm
//! (the teleop core's capsules, `kinematics::body::arm_capsules`) or with the table plane. No state and
//! no time: `sim.rs` integrates.

use crate::kinematics::body::{self, Capsule, Mount, CAPSULES_PER_ARM};
pub use crate::kinematics::gravity::{gravity_torque, ArmMasses};
use crate::kinematics::ArmModel;

/// One arm's geometry for contact checks, in the robot frame.
#[derive(Debug, Clone, Copy)]
pub struct ArmBody {
    pub capsules: [Capsule; CAPSULES_PER_ARM],
    /// Lowest z of the wrist centre, EE and finger tips (robot frame, m).
    pub low_z: f64,
}

pub fn arm_body(
    model: &ArmModel,
    mount: &Mount,
    q: &[f64; 6],
    gripper: f64,
    radius: f64,
) -> ArmBody {
    let p = body::arm_points(model, q, gripper);
    let low_z = p
        .low_points()
        .iter()
        .map(|x| mount.to_robot(*x)[2])
        .fold(f64::INFINITY, f64::min);
    ArmBody {
        capsules: body::arm_capsules(model, mount, q, gripper, radius),
        low_z,
    }
}

/// How deep an arm is in each kind of contact (m, 0 when clear).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Penetration {
    /// Into the other arm: minus the capsule clearance when it is negative.
    pub arm: f64,
    /// Into the table: how far the lowest guarded point is below the table plane.
    pub table: f64,
}

impl Penetration {
    pub fn of(me: &ArmBody, other: &ArmBody, table_z: f64) -> Penetration {
        let (clearance, _, _) = body::clearance(&me.capsules, &other.capsules);
        Penetration {
            arm: (-clearance).max(0.0),
            table: (table_z - me.low_z).max(0.0),
        }
    }

    /// A move from `self` to `next` is allowed when it goes no deeper into any contact than it already
    /// is, or than `give` (the links' compliance: how far "touching" reaches).
    pub fn allows(&self, next: &Penetration, give: f64) -> bool {
        next.arm <= self.arm.max(give) && next.table <= self.table.max(give)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::gravity::G;

    const MASSES: ArmMasses = ArmMasses {
        upper_arm: 0.8,
        forearm: 0.65,
        hand: 0.6,
    };

    #[test]
    fn gravity_pulls_a_forward_reaching_arm_down_and_spares_the_waist() {
        let m = ArmModel::vx300s();
        let home = m.poses.home;
        let t = gravity_torque(&m, &MASSES, &home, 0.0);
        // Pitch axes are +y: the forearm and hand in front of the elbow and wrist turn them positive
        // (down); at home the upper arm leans back, so the shoulder carries little.
        assert!(t[2] > 2.0 && t[4] > 0.3 && t[1].abs() < 1.0, "{t:?}");
        let forward = gravity_torque(&m, &MASSES, &[0.0, 0.5, 0.0, 0.0, 0.0, 0.0], 0.0);
        assert!(forward[1] > 3.0, "{forward:?}");
        assert!(
            t[0].abs() < 1e-9 && t[3].abs() < 1e-9 && t[5].abs() < 1e-9,
            "{t:?}"
        );
        // Hand-computed shoulder torque at home: Σ m g x_i (the shoulder axis is +y through x = 0).
        let p = body::arm_points(&m, &home, m.gripper.closed);
        let x = |a: [f64; 3], b: [f64; 3]| 0.5 * (a[0] + b[0]);
        let want = G
            * (0.8 * x(p.shoulder, p.elbow) + 0.65 * x(p.elbow, p.wrist) + 0.6 * x(p.wrist, p.ee));
        assert!((t[1] - want).abs() < 1e-9, "{} vs {want}", t[1]);
        // A payload adds its weight times its reach.
        let loaded = gravity_torque(&m, &MASSES, &home, 0.5);
        assert!((loaded[1] - t[1] - 0.5 * G * p.ee[0]).abs() < 1e-9);
        // Another pose (upper arm vertical), the same formula.
        let up = [
            0.0,
            -std::f64::consts::FRAC_PI_2,
            std::f64::consts::FRAC_PI_2,
            0.0,
            0.0,
            0.0,
        ];
        let pu = body::arm_points(&m, &up, m.gripper.closed);
        let tu = gravity_torque(&m, &MASSES, &up, 0.0);
        let want = G
            * (0.8 * x(pu.shoulder, pu.elbow)
                + 0.65 * x(pu.elbow, pu.wrist)
                + 0.6 * x(pu.wrist, pu.ee));
        assert!((tu[1] - want).abs() < 1e-9);
    }

    #[test]
    fn table_and_arm_penetration() {
        let m = ArmModel::vx300s();
        let [left, right] = crate::teleop::config::MountsConfig::default().both();
        let home = m.poses.home;
        let a = arm_body(&m, &left, &home, m.gripper.open, 0.045);
        let b = arm_body(&m, &right, &home, m.gripper.open, 0.045);
        assert_eq!(Penetration::of(&a, &b, -0.07), Penetration::default());
        let deep = Penetration::of(&a, &b, a.low_z + 0.01);
        assert!((deep.table - 0.01).abs() < 1e-12 && deep.arm == 0.0);
        assert!(!Penetration::default().allows(&deep, 0.002));
        assert!(deep.allows(&Penetration::default(), 0.002));
        assert!(deep.allows(&deep, 0.002));
    }
}
