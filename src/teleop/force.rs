//! The gripper force limit (SPEC §6 "Force limit", G4 §2.3, §3.3.2, §5.1.1). Pure: no I/O, no clocks.
//!
//! The force F (N) is the push of the gripper along its approach axis (positive: the gripper pushes on
//! something). It comes from a wrist F/T sensor ([`wrench_force`]: the configured signed sensor axis of a
//! `geometry_msgs/WrenchStamped` whose offset and gravity load are compensated upstream, by the sensor
//! driver) or, without one, from the joint efforts ([`effort_force`]). Above `f_max` an integral
//!
//! ```text
//! ξ ← γ^dt · ξ + max(0, F − f_max) · dt        ξ in N·s, γ per second, clamped to [0, xi_max]
//! d  = min(gain · ξ, max_retreat)              m, rate-limited to max_retreat_speed (m/s)
//! ```
//!
//! pulls the arm's IK target back along the approach axis by `d` ([`ForceLimiter`]): gated (nothing
//! below f_max), decayed (γ: the arm returns as ξ decays once the force drops), clamped (ξ, d and its
//! rate). Against a spring contact F = k_env · (x − d) behind a servo lag τ the loop is an integrator
//! through a first-order lag: free of overshoot while k_env · gain ≲ 1/(4τ). The default gain
//! (0.0015 m/(N·s), `MAX_FORCE_GAIN` 0.002) keeps it monotone from 500 to 5000 N/m with τ = 25 ms (the
//! simulator's) and within 0.1 % overshoot at τ = 50 ms (the tests). The leak leaves
//! F − f_max = ln(1/γ) · d / gain at rest: the force settles a little above f_max (≤ 2 N). Without a fresh source ξ holds (no growth, no decay): the arm neither pushes on nor comes
//! back blindly toward what it touched.

use super::config::{ForceConfig, ForceSourceKind};
use crate::kinematics::gravity::{gravity_torque, ArmMasses};
use crate::kinematics::ArmModel;
use nalgebra::{Matrix3, Matrix4, Vector3, Vector6};

pub use super::types::ForceSource;

/// F (N, positive = pushing) from a compensated F/T reading: its component on the configured axis.
pub fn wrench_force(cfg: &ForceConfig, force: &[f64; 3]) -> Option<f64> {
    let (i, sign) = cfg.axis()?;
    let f = sign * force[i];
    f.is_finite().then_some(f)
}

/// F (N, positive = pushing) estimated from the joint efforts: the external force at the EE point
/// f = (J_vᵀ)⁺ (τ_meas − τ_model) (J_v the EE point's linear Jacobian), τ_model the torque the servos must give to hold the arm against
/// gravity (the shared `kinematics::gravity` model, no payload), then the force the gripper exerts,
/// projected on the approach axis `approach` (base frame, unit). `None` near a singularity (the smallest
/// singular value of J_v below `min_singular`, m/rad), or with non-finite inputs. The model holds at rest: while
/// the arm moves the servos also give the motion's torque, and a payload's weight reads as a push down.
pub fn effort_force(
    arm: &ArmModel,
    masses: &ArmMasses,
    q: &[f64; 6],
    effort: &[f64; 6],
    approach: &[f64; 3],
    min_singular: f64,
) -> Option<f64> {
    if q.iter().chain(effort).any(|v| !v.is_finite()) {
        return None;
    }
    let grav = gravity_torque(arm, masses, q, 0.0);
    // At rest: servo + gravity + external = 0, so the external joint torque is −(servo + gravity).
    let tau_ext = Vector6::from_fn(|i, _| -(effort[i] + grav[i]));
    // The contact is taken at the EE point (ee_gripper_link, between the finger tips) with no moment of
    // its own: τ_ext = J_vᵀ f, J_v the EE point's linear Jacobian (rows v + ω × p), 6 equations for
    // the 3 force components, solved by least squares. Its singular values (m/rad) measure how well
    // the joints see a force at the gripper; they vanish at a singularity.
    let qv = Vector6::from_column_slice(q);
    let t = arm.fk(&qv);
    let p = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
    let j = arm.jacobian(&qv);
    let jv_t = nalgebra::Matrix6x3::from_fn(|c, k| {
        let w = Vector3::new(j[(0, c)], j[(1, c)], j[(2, c)]);
        let v = Vector3::new(j[(3, c)], j[(4, c)], j[(5, c)]) + w.cross(&p);
        v[k]
    });
    let svd = jv_t.svd(true, true);
    if svd.singular_values.min() < min_singular {
        return None;
    }
    let w = svd.solve(&tau_ext, 1e-9).ok()?;
    let f_on_arm = [w[0], w[1], w[2]];
    let f = -(f_on_arm[0] * approach[0] + f_on_arm[1] * approach[1] + f_on_arm[2] * approach[2]);
    f.is_finite().then_some(f)
}

/// The approach axis of a target rotation: the EE x axis (out of the gripper, `ee_gripper_link`).
pub fn approach_axis(r: &Matrix3<f64>) -> [f64; 3] {
    [r[(0, 0)], r[(1, 0)], r[(2, 0)]]
}

/// `t` moved back along its approach axis by `d` (m): the retreated target.
pub fn pull_back(t: &Matrix4<f64>, d: f64) -> Matrix4<f64> {
    let mut out = *t;
    for k in 0..3 {
        out[(k, 3)] -= d * t[(k, 0)];
    }
    out
}

/// The per-arm force limit state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ForceLimiter {
    /// The integral ξ (N·s).
    pub xi: f64,
    /// The retreat d (m) the limiter asks for, after the clamp and the rate limit.
    pub retreat: f64,
    /// The retreat the arm's target has actually been pulled back by (m): `retreat` once it is applied.
    pub applied: f64,
    /// This tick's force and its source (`None`: no fresh source).
    pub force: Option<(f64, ForceSource)>,
    /// F > f_max this tick.
    pub limited: bool,
}

impl ForceLimiter {
    /// One tick: `force` is this tick's F and its source, `None` without a fresh source (then ξ and the
    /// retreat hold). Returns the new retreat d (m).
    pub fn update(&mut self, cfg: &ForceConfig, force: Option<(f64, ForceSource)>, dt: f64) -> f64 {
        let force = force.filter(|(f, _)| f.is_finite());
        self.force = force;
        self.limited = false;
        if cfg.source == ForceSourceKind::Off || !(dt > 0.0) {
            return self.retreat;
        }
        let Some((f, _)) = force else {
            return self.retreat;
        };
        self.limited = f > cfg.f_max;
        let over = (f - cfg.f_max).max(0.0);
        self.xi = (cfg.decay.powf(dt) * self.xi + over * dt).clamp(0.0, cfg.xi_max);
        let want = (cfg.gain * self.xi).min(cfg.max_retreat);
        let step = cfg.max_retreat_speed * dt;
        self.retreat += (want - self.retreat).clamp(-step, step);
        self.retreat = self.retreat.clamp(0.0, cfg.max_retreat);
        self.retreat
    }

    /// Forget the retreat (the arm was re-seeded or held where it is: that pose is the new start).
    pub fn reset(&mut self) {
        self.xi = 0.0;
        self.retreat = 0.0;
        self.applied = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::gravity::VX300S_MASSES;
    use crate::teleop::config::{parse_axis, TeleopConfig};

    fn cfg() -> ForceConfig {
        TeleopConfig::default().force
    }

    #[test]
    fn axis_names_parse_with_their_sign() {
        assert_eq!(parse_axis("-z"), Some((2, -1.0)));
        assert_eq!(parse_axis("x"), Some((0, 1.0)));
        assert_eq!(parse_axis("+y"), Some((1, 1.0)));
        assert_eq!(parse_axis("w"), None);
        let c = cfg();
        // pose_pub's example: [0, 0, -6.5] is pushing with 6.5 N.
        assert_eq!(wrench_force(&c, &[0.0, 0.0, -6.5]), Some(6.5));
    }

    #[test]
    fn below_f_max_nothing_grows() {
        let c = cfg();
        let mut l = ForceLimiter::default();
        for _ in 0..500 {
            assert_eq!(
                l.update(&c, Some((c.f_max, ForceSource::Wrench)), 0.02),
                0.0
            );
        }
        assert_eq!(l.xi, 0.0);
        assert!(!l.limited);
    }

    #[test]
    fn a_step_force_gives_a_monotone_retreat_that_settles_and_returns_as_xi_decays() {
        let c = cfg();
        let mut l = ForceLimiter::default();
        let mut prev = 0.0;
        let mut d = Vec::new();
        for _ in 0..2500 {
            let r = l.update(&c, Some((c.f_max + 4.0, ForceSource::Wrench)), 0.02);
            assert!(r >= prev - 1e-15, "monotone: {r} after {prev}");
            assert!(
                r - prev <= c.max_retreat_speed * 0.02 + 1e-12,
                "rate limited"
            );
            prev = r;
            d.push(r);
        }
        let last = *d.last().unwrap();
        assert!(last > 0.005 && last <= c.max_retreat, "{last}");
        let settle = d
            .iter()
            .position(|x| (x - last).abs() < 1e-4)
            .unwrap_or(d.len());
        assert!(settle < 2000, "settled only after {settle} ticks");
        eprintln!(
            "step of f_max + 4 N: retreat {:.1} mm after 1 s, settles at {:.1} mm (±0.1 mm) after {:.1} s",
            d[49] * 1e3,
            last * 1e3,
            settle as f64 * 0.02
        );
        // The force drops: the retreat only shrinks (ξ decays), never grows.
        for _ in 0..2500 {
            let r = l.update(&c, Some((0.0, ForceSource::Wrench)), 0.02);
            assert!(r <= prev + 1e-15);
            prev = r;
        }
        assert!(prev < 0.1 * last, "{prev} vs {last}");
    }

    #[test]
    fn without_a_source_the_retreat_holds() {
        let c = cfg();
        let mut l = ForceLimiter::default();
        for _ in 0..50 {
            l.update(&c, Some((20.0, ForceSource::Wrench)), 0.02);
        }
        let (xi, r) = (l.xi, l.retreat);
        for _ in 0..200 {
            assert_eq!(l.update(&c, None, 0.02), r);
        }
        assert_eq!(l.xi, xi);
        assert!(!l.limited && l.force.is_none());
    }

    /// Closed loop against a spring contact F = k_env · (x_op − d) (the operator pushes x_op into the
    /// surface) behind a first-order servo lag: the retreat rises monotonically, never oscillates, and
    /// the force settles within a band of f_max.
    pub(crate) fn spring_run(k_env: f64, x_op: f64, tau: f64) -> (Vec<f64>, Vec<f64>) {
        let c = cfg();
        let dt = 0.02;
        let mut l = ForceLimiter::default();
        let mut pos = 0.0; // the arm's retreat (lags the command)
        let (mut ds, mut fs) = (Vec::new(), Vec::new());
        for _ in 0..1500 {
            let f = (k_env * (x_op - pos)).max(0.0);
            let d = l.update(&c, Some((f, ForceSource::Wrench)), dt);
            pos += (d - pos) * (dt / tau).min(1.0);
            ds.push(pos);
            fs.push(f);
        }
        (ds, fs)
    }

    #[test]
    fn against_a_spring_the_loop_is_stable_and_settles_near_f_max() {
        let c = cfg();
        for k_env in [500.0, 1000.0, 2000.0, 5000.0] {
            for tau in [0.0001, 0.025, 0.05] {
                // (0.0001: no lag)
                // The operator presses 2 f_max deep.
                let x_op = 2.0 * c.f_max / k_env;
                let (ds, fs) = spring_run(k_env, x_op, tau);
                let reversals = ds
                    .windows(3)
                    .filter(|w| (w[1] - w[0]) * (w[2] - w[1]) < -1e-18)
                    .count();
                let d_end = *ds.last().unwrap();
                let peak = ds.iter().cloned().fold(0.0, f64::max);
                assert!(
                    reversals <= 1 && peak <= d_end * 1.002,
                    "k_env {k_env} tau {tau}: {reversals} reversals, peak {peak} vs {d_end}"
                );
                let f_end = *fs.last().unwrap();
                // The leak leaves F − f_max = ln(1/γ) · d / gain at rest (d the retreat): ≤ 2 N here.
                assert!(
                    f_end > c.f_max && f_end < c.f_max + 2.0,
                    "k_env {k_env} tau {tau}: settled at {f_end} N"
                );
                let settle = fs
                    .iter()
                    .rposition(|f| (f - f_end).abs() > 0.1)
                    .map_or(0, |k| k + 1);
                eprintln!(
                    "spring k_env {k_env} N/m, servo lag {tau} s: F {:.1} → {f_end:.2} N, retreat {:.1} mm, settled (±0.1 N) after {:.2} s",
                    fs[0],
                    d_end * 1e3,
                    settle as f64 * 0.02
                );
                let peak_d = ds.iter().cloned().fold(0.0, f64::max);
                assert!(peak_d <= x_op + 1e-9, "never retreats past the contact");
            }
        }
    }

    #[test]
    fn the_effort_estimate_recovers_a_known_push() {
        let arm = ArmModel::vx300s();
        let q = [0.0, -0.3, 0.4, 0.0, 0.6, 0.0];
        let qv = Vector6::from_column_slice(&q);
        let t = arm.fk(&qv);
        let p = [t[(0, 3)], t[(1, 3)], t[(2, 3)]];
        let r = t.fixed_view::<3, 3>(0, 0).into_owned();
        let ax = approach_axis(&r);
        // The gripper pushes with 8 N along its approach axis: the environment pushes back.
        let f_env = ax.map(|a| -8.0 * a);
        let j = arm.jacobian(&qv);
        let grav = gravity_torque(&arm, &VX300S_MASSES, &q, 0.0);
        let effort: [f64; 6] = std::array::from_fn(|i| {
            let w = nalgebra::Vector3::new(j[(0, i)], j[(1, i)], j[(2, i)]);
            let v = nalgebra::Vector3::new(j[(3, i)], j[(4, i)], j[(5, i)]);
            let pt = nalgebra::Vector3::from(p);
            let ext = nalgebra::Vector3::from(f_env).dot(&(v + w.cross(&pt)));
            -(grav[i] + ext)
        });
        let f = effort_force(&arm, &VX300S_MASSES, &q, &effort, &ax, 1e-3).unwrap();
        assert!((f - 8.0).abs() < 1e-6, "{f}");
        // Gravity alone reads as no push.
        let hold = grav.map(|g| -g);
        let f0 = effort_force(&arm, &VX300S_MASSES, &q, &hold, &ax, 1e-3).unwrap();
        assert!(f0.abs() < 1e-9, "{f0}");
    }
}
