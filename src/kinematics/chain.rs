//! Product-of-exponentials forward kinematics and the space Jacobian (Modern Robotics ch. 4–5).

use super::lie::{adjoint, matrix_exp6, vec_to_se3};
use nalgebra::{Matrix4, Matrix6, Vector6};

/// FKinSpace: T(θ) = e^[S1]θ1 ⋯ e^[S6]θ6 M. `slist` holds one screw axis per column.
pub fn fkin_space(m: &Matrix4<f64>, slist: &Matrix6<f64>, q: &Vector6<f64>) -> Matrix4<f64> {
    let mut t = *m;
    for i in (0..6).rev() {
        let s: Vector6<f64> = slist.column(i).into_owned();
        t = matrix_exp6(&vec_to_se3(&(s * q[i]))) * t;
    }
    t
}

/// JacobianSpace: column i is Ad(e^[S1]θ1 ⋯ e^[S(i-1)]θ(i-1)) S_i.
pub fn jacobian_space(slist: &Matrix6<f64>, q: &Vector6<f64>) -> Matrix6<f64> {
    let mut js = *slist;
    let mut t = Matrix4::identity();
    for i in 1..6 {
        let s: Vector6<f64> = slist.column(i - 1).into_owned();
        t *= matrix_exp6(&vec_to_se3(&(s * q[i - 1])));
        let col = adjoint(&t) * slist.column(i);
        js.set_column(i, &col);
    }
    js
}

/// Yoshikawa manipulability sqrt(det(J Jᵀ)) and the 2-norm condition number σmax/σmin of J.
pub fn manipulability(j: &Matrix6<f64>) -> (f64, f64) {
    let sv = j.singular_values();
    let smax = sv.max();
    let smin = sv.min();
    let w: f64 = sv.iter().product();
    let cond = if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    };
    (w.abs(), cond)
}
