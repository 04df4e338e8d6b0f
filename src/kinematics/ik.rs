//! Inverse kinematics: Modern Robotics' Newton–Raphson `IKinSpace` (same update, stopping rule and
//! 20-iteration cap, so iteration counts match the reference library); as a second solver, damped least
//! squares J# = W⁻¹Jᵀ(JW⁻¹Jᵀ + C⁻¹)⁻¹ on the space twist with a null-space homing term; and as a third,
//! the G4 thesis' task-space solver [G4 §3.3.1, Table 3.1]: the same regularised least squares over
//! stacked tasks (EE position, EE orientation, homing), with the homing task a task, not a null-space term.

use super::chain::{fk_and_jacobian, fkin_space};
use super::lie::{
    adjoint, matrix_log3, matrix_log6, rot, se3_to_vec, so3_to_vec, trans, trans_inv, vec_to_so3,
};
use nalgebra::{Matrix4, Matrix6, Vector6};
use serde::{Deserialize, Serialize};

/// Tolerances and cap: eomg rad, ev m, at most `max_iterations` updates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkTolerance {
    pub eomg: f64,
    pub ev: f64,
    pub max_iterations: usize,
}

impl Default for IkTolerance {
    fn default() -> Self {
        IkTolerance {
            eomg: 0.01,
            ev: 0.001,
            max_iterations: 20,
        }
    }
}

/// Parameters of the damped least-squares solver (all diagonal).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DlsParams {
    /// Joint weights W (larger = that joint moves less).
    pub joint_weight: [f64; 6],
    /// Task precision C per twist component (ω then v); C⁻¹ is the damping.
    pub task_precision: [f64; 6],
    /// Gain of the homing task projected into the null space of J.
    pub homing_gain: f64,
    /// Joint vector the homing task pulls toward.
    pub home: [f64; 6],
}

impl Default for DlsParams {
    fn default() -> Self {
        DlsParams {
            joint_weight: [1.0; 6],
            task_precision: [1e4; 6],
            homing_gain: 0.0,
            home: [0.0, -0.96, 1.16, 0.0, -0.3, 0.0],
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Raw solver output, not wrapped into the joint limits.
    pub q: Vector6<f64>,
    /// Whether the final error met both tolerances.
    pub ok: bool,
    /// Updates performed.
    pub iterations: usize,
    pub err_omg: f64,
    pub err_v: f64,
}

/// The space-frame error twist Vs = Ad(Tsb) · log(Tsb⁻¹ T), exactly as IKinSpace computes it.
pub fn space_error(
    slist: &Matrix6<f64>,
    m: &Matrix4<f64>,
    target: &Matrix4<f64>,
    q: &Vector6<f64>,
) -> Vector6<f64> {
    error_at(&fkin_space(m, slist, q), target)
}

fn error_at(tsb: &Matrix4<f64>, target: &Matrix4<f64>) -> Vector6<f64> {
    adjoint(tsb) * se3_to_vec(&matrix_log6(&(trans_inv(tsb) * target)))
}

fn err_norms(vs: &Vector6<f64>) -> (f64, f64) {
    let w = (vs[0] * vs[0] + vs[1] * vs[1] + vs[2] * vs[2]).sqrt();
    let v = (vs[3] * vs[3] + vs[4] * vs[4] + vs[5] * vs[5]).sqrt();
    (w, v)
}

/// pinv(J)·Vs. For a non-singular J an LU solve equals numpy's SVD pseudo-inverse to ~1e-12 and is
/// ~20x cheaper; a singular J falls back to the SVD pseudo-inverse with numpy's relative cutoff (1e-15).
fn pinv_solve(j: &Matrix6<f64>, vs: &Vector6<f64>) -> Vector6<f64> {
    if let Some(x) = j.lu().solve(vs) {
        if x.iter().all(|v| v.is_finite()) {
            return x;
        }
    }
    let svd = j.svd(true, true);
    let smax = svd.singular_values.max();
    let cutoff = 1e-15 * smax;
    match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => {
            let mut y = u.transpose() * vs;
            for i in 0..6 {
                let s = svd.singular_values[i];
                y[i] = if s > cutoff { y[i] / s } else { 0.0 };
            }
            vt.transpose() * y
        }
        _ => Vector6::zeros(),
    }
}

/// The iteration the solvers share, in Modern Robotics' order: error at θ; while it exceeds the
/// tolerances and fewer than `max_iterations` updates were made, θ += update(θ, T(θ), J(θ), error). FK
/// and J come from one pass. `measure` gives the 6-vector whose first three components are checked
/// against `eomg` and last three against `ev` (the space error twist for Newton and DLS, the EE pose
/// error for G4). `update` returning `None` stops the loop (a singular system).
fn iterate(
    slist: &Matrix6<f64>,
    m: &Matrix4<f64>,
    target: &Matrix4<f64>,
    q0: &Vector6<f64>,
    tol: &IkTolerance,
    measure: fn(&Matrix4<f64>, &Matrix4<f64>) -> Vector6<f64>,
    mut update: impl FnMut(
        &Vector6<f64>,
        &Matrix4<f64>,
        &Matrix6<f64>,
        &Vector6<f64>,
    ) -> Option<Vector6<f64>>,
) -> IkSolution {
    let mut q = *q0;
    let (mut tsb, mut js) = fk_and_jacobian(m, slist, &q);
    let mut vs = measure(&tsb, target);
    let (mut ew, mut ev) = err_norms(&vs);
    let mut i = 0;
    // Written as "within" rather than "err > tol": a NaN error (FK of a huge q, an overflowing target)
    // is never within the tolerances, so it can never be reported as converged.
    let within = |ew: f64, ev: f64| ew <= tol.eomg && ev <= tol.ev;
    let mut converged = within(ew, ev);
    // A non-finite error stops the loop: no update can recover from it, and a NaN Jacobian is no input
    // for an SVD.
    while !converged && ew.is_finite() && ev.is_finite() && i < tol.max_iterations {
        let Some(dq) = update(&q, &tsb, &js, &vs) else {
            break;
        };
        q += dq;
        i += 1;
        (tsb, js) = fk_and_jacobian(m, slist, &q);
        vs = measure(&tsb, target);
        (ew, ev) = err_norms(&vs);
        converged = within(ew, ev);
    }
    IkSolution {
        q,
        ok: converged && q.iter().all(|v| v.is_finite()),
        iterations: i,
        err_omg: ew,
        err_v: ev,
    }
}

/// Newton–Raphson IKinSpace, as in Modern Robotics 1.1.1: θ += pinv(J(θ))·Vs.
pub fn ikin_space(
    slist: &Matrix6<f64>,
    m: &Matrix4<f64>,
    target: &Matrix4<f64>,
    q0: &Vector6<f64>,
    tol: &IkTolerance,
) -> IkSolution {
    iterate(slist, m, target, q0, tol, error_at, |_, _, js, vs| {
        Some(pinv_solve(js, vs))
    })
}

/// Damped least squares with null-space homing:
/// Δq = J#·Vs + (I − J#J)·k·(q_home − q), J# = W⁻¹Jᵀ(JW⁻¹Jᵀ + C⁻¹)⁻¹.
pub fn ikin_dls(
    slist: &Matrix6<f64>,
    m: &Matrix4<f64>,
    target: &Matrix4<f64>,
    q0: &Vector6<f64>,
    tol: &IkTolerance,
    p: &DlsParams,
) -> IkSolution {
    let winv = Matrix6::from_diagonal(&Vector6::from_iterator(
        p.joint_weight.iter().map(|w| 1.0 / w),
    ));
    let cinv = Matrix6::from_diagonal(&Vector6::from_iterator(
        p.task_precision.iter().map(|c| 1.0 / c),
    ));
    let home = Vector6::from_column_slice(&p.home);
    iterate(slist, m, target, q0, tol, error_at, |q, _, j, vs| {
        let ainv = (j * winv * j.transpose() + cinv).try_inverse()?;
        let jsharp = winv * j.transpose() * ainv;
        let null = Matrix6::identity() - jsharp * j;
        Some(jsharp * vs + null * ((home - q) * p.homing_gain))
    })
}

/// Parameters of the G4 task-space solver (all diagonal). Units: a task precision is 1/(error unit)²
/// and the joint regularisation 1/rad², so a precision c against a regularisation w says that an error
/// of 1/√c costs as much as a joint step of 1/√w. Only the ratios matter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct G4Params {
    /// C of the EE position task (three rows, error p* − p in metres), 1/m².
    pub position_precision: f64,
    /// C of the EE orientation task (three rows, error log(R* Rᵀ) in rad, space frame), 1/rad².
    pub orientation_precision: f64,
    /// C of the homing task (six rows, error q_home − q), 1/rad². Always active, so it biases the
    /// converged EE pose by about homing/position precision: keep it small.
    pub homing_precision: f64,
    /// W: the cost of a joint step ‖Δq‖²_W of one update (larger = that joint moves less per update;
    /// bounds the step near singularities), 1/rad².
    pub joint_regularisation: [f64; 6],
    /// Joint vector the homing task pulls toward (the arm's home pose).
    pub home: [f64; 6],
}

impl Default for G4Params {
    /// The values of `[ik.g4]` in src/config/teleop.toml (a test keeps them equal). With W = 1 a position
    /// precision of 1e4 and an orientation precision of 1e3 converge like Newton (error ratio per update
    /// ≈ w/(c·σ²) ≈ 1e-3 for the ViperX's typical singular values), while an update is bounded by
    /// √c/(2√w)·|e|: 50 rad per metre of position error (0.1 rad for a 2 mm teleop tick) wherever J is
    /// singular. A homing precision of 1e-3 biases the converged EE pose by 9 µm on average and at most
    /// 0.14 mm / 0.19 mrad (near singularities) over random reachable poses: well inside ev = 1 mm and
    /// eomg = 0.01 rad (1e-2 would reach 1.2 mm at worst).
    fn default() -> Self {
        G4Params {
            position_precision: 1e4,
            orientation_precision: 1e3,
            homing_precision: 1e-3,
            joint_regularisation: [1.0; 6],
            home: [0.0, -0.96, 1.16, 0.0, -0.3, 0.0],
        }
    }
}

/// The EE pose error G4's tasks use: (log(R* Rᵀ) as a space-frame rotation vector, p* − p), rad and m.
/// Its norms are what G4's stopping rule compares with `eomg` and `ev`.
pub fn ee_pose_error(
    slist: &Matrix6<f64>,
    m: &Matrix4<f64>,
    target: &Matrix4<f64>,
    q: &Vector6<f64>,
) -> Vector6<f64> {
    ee_error_at(&fkin_space(m, slist, q), target)
}

fn ee_error_at(tsb: &Matrix4<f64>, target: &Matrix4<f64>) -> Vector6<f64> {
    let w = so3_to_vec(&matrix_log3(&(rot(target) * rot(tsb).transpose())));
    let p = trans(target) - trans(tsb);
    Vector6::new(w[0], w[1], w[2], p[0], p[1], p[2])
}

/// The EE task Jacobian: the space Jacobian's angular rows (they map q̇ to the space angular velocity,
/// the rate of log(R* Rᵀ)'s argument) over the EE point's linear velocity ṗ = v_s + ω_s × p.
fn ee_jacobian(tsb: &Matrix4<f64>, js: &Matrix6<f64>) -> Matrix6<f64> {
    let jw: Matrix3x6 = js.fixed_rows::<3>(0).into_owned();
    let jv: Matrix3x6 = js.fixed_rows::<3>(3).into_owned();
    let jp = jv - vec_to_so3(&trans(tsb)) * jw;
    let mut j = Matrix6::zeros();
    j.fixed_rows_mut::<3>(0).copy_from(&jw);
    j.fixed_rows_mut::<3>(3).copy_from(&jp);
    j
}

type Matrix3x6 = nalgebra::Matrix3x6<f64>;

fn g4_ee_precision(p: &G4Params) -> Vector6<f64> {
    let (w, v) = (p.orientation_precision, p.position_precision);
    Vector6::new(w, w, w, v, v, v)
}

/// One G4 update in the 6×6 normal form Δq = (JᵀCJ + W)⁻¹JᵀC e over the stacked tasks
/// J = [J_ee; I], e = [e_ee; q_home − q], C = diag(C_ee, c_h I). The identity block makes JᵀCJ =
/// J_eeᵀC_eeJ_ee + c_h I, so the whole update is one 6×6 symmetric positive definite Cholesky solve.
/// The Woodbury form W⁻¹Jᵀ(JW⁻¹Jᵀ + C⁻¹)⁻¹e (SPEC §6) is the same number but inverts a 12×12 matrix
/// (the stacked task space is twice the joint space): about 8× the flops, so the normal form it is
/// (a unit test checks they agree). `None` only when the system is not positive definite (a NaN).
fn g4_update(
    p: &G4Params,
    q: &Vector6<f64>,
    j_ee: &Matrix6<f64>,
    e_ee: &Vector6<f64>,
) -> Option<Vector6<f64>> {
    let c = g4_ee_precision(p);
    let home = Vector6::from_column_slice(&p.home);
    let jtc = j_ee.transpose() * Matrix6::from_diagonal(&c);
    let mut a = jtc * j_ee;
    for i in 0..6 {
        a[(i, i)] += p.homing_precision + p.joint_regularisation[i];
    }
    let b = jtc * e_ee + (home - q) * p.homing_precision;
    let dq = a.cholesky()?.solve(&b);
    dq.iter().all(|v| v.is_finite()).then_some(dq)
}

/// G4's task-space IK [G4 §3.3.1, eq. 3.4–3.6, Table 3.1]: per update, the regularised least squares
/// argmin ‖φ(q) − y*‖²_C + ‖Δq‖²_W over the stacked tasks EE position (3 rows), EE orientation (3 rows,
/// log-map error) and homing toward `p.home` (6 rows, always active: it keeps the arm out of strange
/// configurations and bounds the update near singularities). G4's gripper task is not here: on the
/// ViperX the gripper is its own 1-DoF joint, commanded directly. Iterates like the other solvers until
/// the EE errors (`ee_pose_error`: rotation angle ≤ eomg, EE position ≤ ev) meet the tolerances or
/// `max_iterations` updates were made; `err_omg` / `err_v` report those EE errors.
pub fn ikin_g4(
    slist: &Matrix6<f64>,
    m: &Matrix4<f64>,
    target: &Matrix4<f64>,
    q0: &Vector6<f64>,
    tol: &IkTolerance,
    p: &G4Params,
) -> IkSolution {
    iterate(slist, m, target, q0, tol, ee_error_at, |q, tsb, js, e| {
        g4_update(p, q, &ee_jacobian(tsb, js), e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::ArmModel;
    use nalgebra::Vector3;

    /// A small deterministic generator (splitmix64) for reproducible random poses.
    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn between(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.uniform()
        }
    }

    fn random_q(rng: &mut Rng, arm: &ArmModel) -> Vector6<f64> {
        Vector6::from_fn(|i, _| {
            rng.between(arm.limits.buffered_lower(i), arm.limits.buffered_upper(i))
        })
    }

    fn params(arm: &ArmModel) -> G4Params {
        G4Params {
            home: arm.poses.home,
            ..G4Params::default()
        }
    }

    /// A NaN error compares false with `>`: it must still never count as converged (the review's
    /// `q0 = 1e308` came back as `iterations 0, ok: true`), for any solver.
    #[test]
    fn a_nan_error_never_converges() {
        let arm = ArmModel::vx300s();
        let tol = IkTolerance::default();
        let target = arm.fk(&Vector6::new(0.0, -0.5, 0.6, 0.0, 0.3, 0.0));
        let huge = Vector6::new(1e308, 0.0, 0.0, 0.0, 0.0, 0.0);
        let far = {
            let mut t = target;
            t[(0, 3)] = 1e308;
            t
        };
        let dls = DlsParams {
            home: arm.poses.home,
            ..DlsParams::default()
        };
        for (t, q0) in [(target, huge), (far, Vector6::zeros())] {
            let sols = [
                ikin_space(&arm.slist, &arm.m, &t, &q0, &tol),
                ikin_dls(&arm.slist, &arm.m, &t, &q0, &tol, &dls),
                ikin_g4(&arm.slist, &arm.m, &t, &q0, &tol, &params(&arm)),
            ];
            for sol in sols {
                assert!(!sol.ok, "{sol:?}");
            }
        }
    }

    /// Rotation angle and position distance between FK(q) and the target, computed independently of
    /// `ee_pose_error` (trace formula, no log map).
    fn pose_distance(arm: &ArmModel, q: &Vector6<f64>, target: &Matrix4<f64>) -> (f64, f64) {
        let t = arm.fk(q);
        let c = ((rot(&t).transpose() * rot(target)).trace() - 1.0) / 2.0;
        (
            c.clamp(-1.0, 1.0).acos(),
            (trans(&t) - trans(target)).norm(),
        )
    }

    #[test]
    fn g4_reaches_fk_targets_from_nearby_seeds() {
        let arm = ArmModel::vx300s();
        let tol = IkTolerance::default();
        let p = params(&arm);
        for (noise, n, need) in [(0.1, 1000, 1000), (0.3, 1000, 990)] {
            let mut rng = Rng(7);
            let (mut ok_g4, mut ok_newton, mut iters) = (0, 0, 0);
            for _ in 0..n {
                let qt = random_q(&mut rng, &arm);
                let t = arm.fk(&qt);
                let q0 = qt + Vector6::from_fn(|_, _| rng.between(-noise, noise));
                let g = ikin_g4(&arm.slist, &arm.m, &t, &q0, &tol, &p);
                if g.ok {
                    ok_g4 += 1;
                    iters += g.iterations;
                    let (w, v) = pose_distance(&arm, &g.q, &t);
                    assert!(
                        w <= tol.eomg + 1e-12 && v <= tol.ev + 1e-12,
                        "reported success {w} rad, {v} m off"
                    );
                    assert!((w - g.err_omg).abs() < 1e-9 && (v - g.err_v).abs() < 1e-12);
                }
                if ikin_space(&arm.slist, &arm.m, &t, &q0, &tol).ok {
                    ok_newton += 1;
                }
            }
            assert!(
                ok_g4 >= need && ok_g4 >= ok_newton,
                "noise {noise}: g4 reached {ok_g4} of {n} (newton {ok_newton})"
            );
            // As few updates as Newton needs (measured: 1.8 at σ 0.1, 2.9 at 0.3).
            assert!(
                (iters as f64) < 3.5 * ok_g4 as f64,
                "noise {noise}: {iters} updates"
            );
        }
    }

    #[test]
    fn the_homing_bias_of_the_converged_pose_stays_inside_the_tolerances() {
        let arm = ArmModel::vx300s();
        let tight = IkTolerance {
            eomg: 0.0,
            ev: 0.0,
            max_iterations: 200,
        };
        let worst = |homing_precision: f64| {
            let p = G4Params {
                homing_precision,
                ..params(&arm)
            };
            let mut rng = Rng(11);
            let (mut wv, mut ww) = (0.0f64, 0.0f64);
            for _ in 0..300 {
                let qt = random_q(&mut rng, &arm);
                let t = arm.fk(&qt);
                let g = ikin_g4(&arm.slist, &arm.m, &t, &qt, &tight, &p);
                let (w, v) = pose_distance(&arm, &g.q, &t);
                (ww, wv) = (ww.max(w), wv.max(v));
            }
            (ww, wv)
        };
        let tol = IkTolerance::default();
        // The default (1e-3): measured worst 0.14 mm and 0.19 mrad (near singularities), mean 9 µm.
        let (w, v) = worst(G4Params::default().homing_precision);
        assert!(
            w < tol.eomg / 5.0 && v < tol.ev / 5.0,
            "bias {w} rad, {v} m"
        );
        // A homing task as strong as the joint regularisation visibly pulls the EE off the target.
        let (w, v) = worst(1.0);
        assert!(w > tol.eomg && v > tol.ev, "bias {w} rad, {v} m");
    }

    #[test]
    fn at_the_stretched_arm_the_g4_step_stays_bounded_where_newton_jumps() {
        let arm = ArmModel::vx300s();
        let p = params(&arm);
        let one = IkTolerance {
            eomg: 0.0,
            ev: 0.0,
            max_iterations: 1,
        };
        // Elbow 1 mrad from straightening the arm (the forearm in line with the shoulder-elbow link).
        let q0 = Vector6::new(0.0, -0.3, -1.3735, 0.0, -0.3, 0.0);
        let smin = arm.jacobian(&q0).singular_values().min();
        assert!(smin < 1e-3, "not near the singularity: σmin {smin}");
        let t0 = arm.fk(&q0);
        let radial = (trans(&t0) - Vector3::new(0.0, 0.0, 0.12705)).normalize();
        for d in [0.005, -0.005] {
            // 5 mm out of reach (d > 0) or back toward the shoulder (d < 0).
            let mut t = t0;
            for k in 0..3 {
                t[(k, 3)] += d * radial[k];
            }
            let newton = ikin_space(&arm.slist, &arm.m, &t, &q0, &one);
            let g4 = ikin_g4(&arm.slist, &arm.m, &t, &q0, &one, &p);
            // |Δq| ≤ √c_p·|e|/(2√w) for a damped least-squares step (measured: 0.006 and 0.008 rad).
            let bound = p.position_precision.sqrt() * d.abs() / 2.0;
            assert!(
                (newton.q - q0).amax() > 10.0,
                "newton: {}",
                (newton.q - q0).amax()
            );
            assert!(
                (g4.q - q0).norm() <= bound,
                "g4 step {} > {bound}",
                (g4.q - q0).norm()
            );
            let g4 = ikin_g4(&arm.slist, &arm.m, &t, &q0, &IkTolerance::default(), &p);
            assert!((g4.q - q0).amax() < 0.5, "{}", (g4.q - q0).amax());
            if d < 0.0 {
                // Reachable: g4 gets there with a joint motion the jump check accepts; Newton's
                // converged answer is tens of radians away.
                assert!(g4.ok, "{g4:?}");
                let newton = ikin_space(&arm.slist, &arm.m, &t, &q0, &IkTolerance::default());
                assert!((newton.q - q0).amax() > 10.0);
            } else {
                assert!(!g4.ok);
            }
        }
    }

    #[test]
    fn homing_pulls_toward_home_when_the_task_precisions_are_small() {
        let arm = ArmModel::vx300s();
        let weak = G4Params {
            position_precision: 1e-9,
            orientation_precision: 1e-9,
            homing_precision: 1.0,
            ..params(&arm)
        };
        let home = Vector6::from_column_slice(&arm.poses.home);
        let q0 = Vector6::new(0.8, 0.2, -0.5, 0.6, 1.0, -1.2);
        let t = arm.fk(&Vector6::new(-0.5, 0.1, 0.2, 0.0, 0.3, 0.4));
        let mut last = (q0 - home).norm();
        for k in 1..=20 {
            let tol = IkTolerance {
                max_iterations: k,
                ..IkTolerance::default()
            };
            let d = (ikin_g4(&arm.slist, &arm.m, &t, &q0, &tol, &weak).q - home).norm();
            // c_h / (c_h + w) = 1/2 of the way home per update.
            assert!(
                (d - last / 2.0).abs() < 1e-6 * last + 1e-9,
                "update {k}: {d} after {last}"
            );
            last = d;
        }
        assert!(last < 1e-5);
        // With the default precisions the target wins: from a seed near its solution the arm goes
        // there, not home.
        let near = Vector6::new(-0.3, 0.3, 0.0, 0.2, 0.1, 0.6);
        let g = ikin_g4(
            &arm.slist,
            &arm.m,
            &t,
            &near,
            &IkTolerance::default(),
            &params(&arm),
        );
        let (w, v) = pose_distance(&arm, &g.q, &t);
        assert!(g.ok && w < 0.01 && v < 0.001, "{g:?}");
    }

    #[test]
    fn the_normal_form_equals_the_woodbury_form() {
        use nalgebra::{SMatrix, SVector};
        let arm = ArmModel::vx300s();
        let mut rng = Rng(3);
        for k in 0..200 {
            let p = G4Params {
                position_precision: 10f64.powf(rng.between(2.0, 6.0)),
                orientation_precision: 10f64.powf(rng.between(1.0, 5.0)),
                homing_precision: 10f64.powf(rng.between(-4.0, 0.0)),
                joint_regularisation: [(); 6].map(|_| rng.between(0.1, 10.0)),
                home: arm.poses.home,
            };
            let q = random_q(&mut rng, &arm);
            let t = arm.fk(&(q + Vector6::from_fn(|_, _| rng.between(-0.2, 0.2))));
            let (tsb, js) = fk_and_jacobian(&arm.m, &arm.slist, &q);
            let (j_ee, e_ee) = (ee_jacobian(&tsb, &js), ee_error_at(&tsb, &t));
            let normal = g4_update(&p, &q, &j_ee, &e_ee).unwrap();
            // Stacked: J = [J_ee; I] (12×6), e = [e_ee; home − q], Δq = W⁻¹Jᵀ(JW⁻¹Jᵀ + C⁻¹)⁻¹e.
            let mut j = SMatrix::<f64, 12, 6>::zeros();
            j.fixed_rows_mut::<6>(0).copy_from(&j_ee);
            j.fixed_rows_mut::<6>(6).copy_from(&Matrix6::identity());
            let home = Vector6::from_column_slice(&p.home);
            let mut e = SVector::<f64, 12>::zeros();
            e.fixed_rows_mut::<6>(0).copy_from(&e_ee);
            e.fixed_rows_mut::<6>(6).copy_from(&(home - q));
            let c = g4_ee_precision(&p);
            let cinv = SVector::<f64, 12>::from_fn(|i, _| {
                1.0 / if i < 6 { c[i] } else { p.homing_precision }
            });
            let winv = Matrix6::from_fn(|r, cc| {
                if r == cc {
                    1.0 / p.joint_regularisation[r]
                } else {
                    0.0
                }
            });
            let inner = j * winv * j.transpose() + SMatrix::<f64, 12, 12>::from_diagonal(&cinv);
            let woodbury = winv * j.transpose() * inner.try_inverse().unwrap() * e;
            assert!(
                (normal - woodbury).norm() <= 1e-8 * (1.0 + woodbury.norm()),
                "case {k}: {normal:?} vs {woodbury:?}"
            );
        }
    }
}
