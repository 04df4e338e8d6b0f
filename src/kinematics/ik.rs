//! Inverse kinematics: Modern Robotics' Newton–Raphson `IKinSpace` (same update, stopping rule and
//! 20-iteration cap, so iteration counts match the reference library) and, as a second solver, the
//! damped least-squares update of the G4 thesis, J# = W⁻¹Jᵀ(JW⁻¹Jᵀ + C⁻¹)⁻¹, with a null-space homing term.

use super::chain::{fk_and_jacobian, fkin_space};
use super::lie::{adjoint, matrix_log6, se3_to_vec, trans_inv};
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

/// The iteration both solvers share, in Modern Robotics' order: error twist at θ; while it exceeds the
/// tolerances and fewer than `max_iterations` updates were made, θ += update(θ, J(θ), Vs). FK and J come
/// from one pass. `update` returning `None` stops the loop (a singular system).
fn iterate(
    slist: &Matrix6<f64>,
    m: &Matrix4<f64>,
    target: &Matrix4<f64>,
    q0: &Vector6<f64>,
    tol: &IkTolerance,
    mut update: impl FnMut(&Vector6<f64>, &Matrix6<f64>, &Vector6<f64>) -> Option<Vector6<f64>>,
) -> IkSolution {
    let mut q = *q0;
    let (mut tsb, mut js) = fk_and_jacobian(m, slist, &q);
    let mut vs = error_at(&tsb, target);
    let (mut ew, mut ev) = err_norms(&vs);
    let mut i = 0;
    let mut err = ew > tol.eomg || ev > tol.ev;
    while err && i < tol.max_iterations {
        let Some(dq) = update(&q, &js, &vs) else {
            break;
        };
        q += dq;
        i += 1;
        (tsb, js) = fk_and_jacobian(m, slist, &q);
        vs = error_at(&tsb, target);
        (ew, ev) = err_norms(&vs);
        err = ew > tol.eomg || ev > tol.ev;
    }
    IkSolution {
        q,
        ok: !err && q.iter().all(|v| v.is_finite()),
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
    iterate(slist, m, target, q0, tol, |_, js, vs| {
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
    iterate(slist, m, target, q0, tol, |q, j, vs| {
        let ainv = (j * winv * j.transpose() + cinv).try_inverse()?;
        let jsharp = winv * j.transpose() * ainv;
        let null = Matrix6::identity() - jsharp * j;
        Some(jsharp * vs + null * ((home - q) * p.homing_gain))
    })
}
