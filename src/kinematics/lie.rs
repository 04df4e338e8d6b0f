//! Lie-group helpers for rigid motions, ported from Modern Robotics (Lynch & Park) so that results match
//! the reference library bit for bit where its branches matter (MatrixLog3's `acosinput` tests, NearZero).
//! Pure functions on nalgebra fixed-size matrices; no allocation.

use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};

/// Modern Robotics' `NearZero` threshold.
pub const NEAR_ZERO: f64 = 1e-6;

pub fn near_zero(z: f64) -> bool {
    z.abs() < NEAR_ZERO
}

/// ω → [ω] (skew-symmetric).
pub fn vec_to_so3(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w[2], w[1], w[2], 0.0, -w[0], -w[1], w[0], 0.0)
}

/// [ω] → ω.
pub fn so3_to_vec(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// V = (ω, v) → [V] ∈ se(3).
pub fn vec_to_se3(v: &Vector6<f64>) -> Matrix4<f64> {
    let w = vec_to_so3(&Vector3::new(v[0], v[1], v[2]));
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
    m[(0, 3)] = v[3];
    m[(1, 3)] = v[4];
    m[(2, 3)] = v[5];
    m
}

/// [V] ∈ se(3) → V = (ω, v).
pub fn se3_to_vec(m: &Matrix4<f64>) -> Vector6<f64> {
    Vector6::new(
        m[(2, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(0, 3)],
        m[(1, 3)],
        m[(2, 3)],
    )
}

pub fn rot(t: &Matrix4<f64>) -> Matrix3<f64> {
    t.fixed_view::<3, 3>(0, 0).into_owned()
}

pub fn trans(t: &Matrix4<f64>) -> Vector3<f64> {
    Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)])
}

pub fn rp_to_trans(r: &Matrix3<f64>, p: &Vector3<f64>) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    t[(0, 3)] = p[0];
    t[(1, 3)] = p[1];
    t[(2, 3)] = p[2];
    t
}

/// Inverse of a homogeneous transform: (Rᵀ, −Rᵀp).
pub fn trans_inv(t: &Matrix4<f64>) -> Matrix4<f64> {
    let rt = rot(t).transpose();
    let p = -(rt * trans(t));
    rp_to_trans(&rt, &p)
}

/// The 6×6 adjoint [Ad_T] = [[R, 0], [[p]R, R]].
pub fn adjoint(t: &Matrix4<f64>) -> Matrix6<f64> {
    let r = rot(t);
    let pr = vec_to_so3(&trans(t)) * r;
    let mut a = Matrix6::zeros();
    a.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    a.fixed_view_mut::<3, 3>(3, 0).copy_from(&pr);
    a.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
    a
}

/// exp([ω]θ) by Rodrigues' formula.
pub fn matrix_exp3(so3: &Matrix3<f64>) -> Matrix3<f64> {
    let omgtheta = so3_to_vec(so3);
    let theta = omgtheta.norm();
    if near_zero(theta) {
        return Matrix3::identity();
    }
    let omgmat = so3 / theta;
    Matrix3::identity() + omgmat * theta.sin() + (omgmat * omgmat) * (1.0 - theta.cos())
}

/// exp([S]θ) for a twist matrix in se(3).
pub fn matrix_exp6(se3: &Matrix4<f64>) -> Matrix4<f64> {
    let so3 = rot(se3);
    let v = trans(se3);
    let omgtheta = so3_to_vec(&so3);
    let theta = omgtheta.norm();
    if near_zero(theta) {
        return rp_to_trans(&Matrix3::identity(), &v);
    }
    let omgmat = so3 / theta;
    let r = matrix_exp3(&so3);
    let g = Matrix3::identity() * theta
        + omgmat * (1.0 - theta.cos())
        + (omgmat * omgmat) * (theta - theta.sin());
    rp_to_trans(&r, &(g * v / theta))
}

/// The trace test exactly as Modern Robotics computes it: `(R00 + R11 + R22 - 1) / 2.0`.
fn acos_input(r: &Matrix3<f64>) -> f64 {
    (r[(0, 0)] + r[(1, 1)] + r[(2, 2)] - 1.0) / 2.0
}

/// log(R) ∈ so(3), following the library's branches (`>= 1` → zero, `<= -1` → the π branch).
pub fn matrix_log3(r: &Matrix3<f64>) -> Matrix3<f64> {
    let c = acos_input(r);
    if c >= 1.0 {
        Matrix3::zeros()
    } else if c <= -1.0 {
        let omg = if !near_zero(1.0 + r[(2, 2)]) {
            Vector3::new(r[(0, 2)], r[(1, 2)], 1.0 + r[(2, 2)])
                * (1.0 / (2.0 * (1.0 + r[(2, 2)])).sqrt())
        } else if !near_zero(1.0 + r[(1, 1)]) {
            Vector3::new(r[(0, 1)], 1.0 + r[(1, 1)], r[(2, 1)])
                * (1.0 / (2.0 * (1.0 + r[(1, 1)])).sqrt())
        } else {
            Vector3::new(1.0 + r[(0, 0)], r[(1, 0)], r[(2, 0)])
                * (1.0 / (2.0 * (1.0 + r[(0, 0)])).sqrt())
        };
        vec_to_so3(&(omg * std::f64::consts::PI))
    } else {
        let theta = c.acos();
        (r - r.transpose()) * (theta / 2.0 / theta.sin())
    }
}

/// log(T) ∈ se(3).
pub fn matrix_log6(t: &Matrix4<f64>) -> Matrix4<f64> {
    let r = rot(t);
    let p = trans(t);
    let omgmat = matrix_log3(&r);
    let mut out = Matrix4::zeros();
    if omgmat == Matrix3::zeros() {
        out[(0, 3)] = p[0];
        out[(1, 3)] = p[1];
        out[(2, 3)] = p[2];
        return out;
    }
    // The library takes arccos of the raw input; clamping only differs where it would produce NaN.
    let theta = acos_input(&r).clamp(-1.0, 1.0).acos();
    let g = Matrix3::identity() - omgmat / 2.0
        + (omgmat * omgmat) * ((1.0 / theta - 1.0 / (theta / 2.0).tan() / 2.0) / theta);
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&omgmat);
    let v = g * p;
    out[(0, 3)] = v[0];
    out[(1, 3)] = v[1];
    out[(2, 3)] = v[2];
    out
}

/// Interpolates in SE(3) along the geodesic: `from · exp(s · log(from⁻¹ · to))`.
pub fn interpolate(from: &Matrix4<f64>, to: &Matrix4<f64>, s: f64) -> Matrix4<f64> {
    let rel = matrix_log6(&(trans_inv(from) * to));
    from * matrix_exp6(&(rel * s))
}

/// Re-orthonormalises a rotation that accumulated floating-point drift (polar projection via SVD).
pub fn project_to_so3(r: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = r.svd(true, true);
    match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => {
            let mut p = u * vt;
            if p.determinant() < 0.0 {
                let mut u2 = u;
                u2.column_mut(2).neg_mut();
                p = u2 * vt;
            }
            p
        }
        _ => *r,
    }
}

/// How far `RᵀR` may be from `I` (largest entry) for a matrix to count as a rotation: enough for a
/// rotation printed with 7 significant digits, far below any real distortion.
pub const SE3_TOLERANCE: f64 = 1e-6;

/// Why a 4×4 matrix is not a rigid transform (SE(3)), in words a user can act on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NotSe3 {
    #[error("entry [{row}][{col}] is not finite")]
    NonFinite { row: usize, col: usize },
    #[error("the last row must be 0 0 0 1, got {0:?}")]
    LastRow([f64; 4]),
    #[error(
        "the rotation block is not orthonormal (|RᵀR−I| = {defect:.3e}, allowed {allowed:.0e})"
    )]
    NotOrthonormal { defect: f64, allowed: f64 },
    #[error("the rotation block has det = {0:.3}: a reflection, not a rotation")]
    Reflection(f64),
}

/// Checks that `t` is a homogeneous rigid transform: finite, last row `0 0 0 1`, an orthonormal rotation
/// block (largest entry of |RᵀR − I| at most `tolerance`) with det +1.
pub fn check_se3(t: &Matrix4<f64>, tolerance: f64) -> Result<(), NotSe3> {
    for row in 0..4 {
        for col in 0..4 {
            if !t[(row, col)].is_finite() {
                return Err(NotSe3::NonFinite { row, col });
            }
        }
    }
    let last = [t[(3, 0)], t[(3, 1)], t[(3, 2)], t[(3, 3)]];
    if last != [0.0, 0.0, 0.0, 1.0] {
        return Err(NotSe3::LastRow(last));
    }
    let r = rot(t);
    // Entries of 1e300 overflow RᵀR to infinity: still a defect, and `!(d <= tol)` catches a NaN too.
    let defect = (r.transpose() * r - Matrix3::identity()).abs().max();
    if !(defect <= tolerance) {
        return Err(NotSe3::NotOrthonormal {
            defect,
            allowed: tolerance,
        });
    }
    let det = r.determinant();
    if det < 0.0 {
        return Err(NotSe3::Reflection(det));
    }
    Ok(())
}

/// Rotation about a unit axis by angle (Rodrigues).
pub fn axis_angle(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    matrix_exp3(&vec_to_so3(&(axis * angle)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn twist() -> impl Strategy<Value = Vector6<f64>> {
        proptest::array::uniform6(-3.0f64..3.0).prop_map(|a| Vector6::from_column_slice(&a))
    }

    #[test]
    fn check_se3_names_what_is_wrong() {
        let good = rp_to_trans(
            &axis_angle(&Vector3::new(0.0, 0.6, 0.8), 1.1),
            &Vector3::new(0.3, 0.0, 0.2),
        );
        assert_eq!(check_se3(&good, SE3_TOLERANCE), Ok(()));
        let mut zero = good;
        zero.fixed_view_mut::<3, 3>(0, 0).fill(0.0);
        assert!(matches!(
            check_se3(&zero, SE3_TOLERANCE),
            Err(NotSe3::NotOrthonormal { .. })
        ));
        let twice = rp_to_trans(&(Matrix3::identity() * 2.0), &Vector3::zeros());
        let e = check_se3(&twice, SE3_TOLERANCE).unwrap_err().to_string();
        assert!(
            e.contains("not orthonormal") && e.contains("3.000e0"),
            "{e}"
        );
        let mirror = rp_to_trans(
            &Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0)),
            &Vector3::zeros(),
        );
        let e = check_se3(&mirror, SE3_TOLERANCE).unwrap_err().to_string();
        assert!(e.contains("det = -1"), "{e}");
        let huge = rp_to_trans(&(Matrix3::identity() * 1e300), &Vector3::zeros());
        let e = check_se3(&huge, SE3_TOLERANCE).unwrap_err().to_string();
        assert!(e.contains("not orthonormal") && e.contains("inf"), "{e}");
        let mut row = good;
        row[(3, 3)] = 2.0;
        assert!(check_se3(&row, SE3_TOLERANCE)
            .unwrap_err()
            .to_string()
            .contains("last row"));
        let mut nan = good;
        nan[(1, 3)] = f64::NAN;
        assert_eq!(
            check_se3(&nan, SE3_TOLERANCE),
            Err(NotSe3::NonFinite { row: 1, col: 3 })
        );
    }

    proptest! {
        #[test]
        fn log_inverts_exp_away_from_pi(v in twist()) {
            prop_assume!(Vector3::new(v[0], v[1], v[2]).norm() < 3.1);
            let t = matrix_exp6(&vec_to_se3(&v));
            let back = matrix_exp6(&matrix_log6(&t));
            prop_assert!((back - t).abs().max() < 1e-9);
        }

        #[test]
        fn trans_inv_is_an_inverse(v in twist()) {
            let t = matrix_exp6(&vec_to_se3(&v));
            prop_assert!((trans_inv(&t) * t - Matrix4::identity()).abs().max() < 1e-12);
        }

        #[test]
        fn adjoint_maps_twists_like_conjugation(v in twist(), s in twist()) {
            // [Ad_T V] = T [V] T⁻¹
            let t = matrix_exp6(&vec_to_se3(&v));
            let lhs = vec_to_se3(&(adjoint(&t) * s));
            let rhs = t * vec_to_se3(&s) * trans_inv(&t);
            prop_assert!((lhs - rhs).abs().max() < 1e-9);
        }

        #[test]
        fn interpolation_hits_both_ends(a in twist(), b in twist()) {
            // Each rotation below ~1.04 rad, so the relative one stays below π (log is unique there).
            let ta = matrix_exp6(&vec_to_se3(&(a * 0.2)));
            let tb = matrix_exp6(&vec_to_se3(&(b * 0.2)));
            prop_assert!((interpolate(&ta, &tb, 0.0) - ta).abs().max() < 1e-9);
            prop_assert!((interpolate(&ta, &tb, 1.0) - tb).abs().max() < 1e-9);
        }
    }

    #[test]
    fn projection_repairs_drift() {
        let r = axis_angle(&Vector3::new(0.0, 0.6, 0.8), 1.2) * 1.001;
        let p = project_to_so3(&r);
        assert!((p.transpose() * p - Matrix3::identity()).abs().max() < 1e-12);
        assert!((p.determinant() - 1.0).abs() < 1e-12);
    }
}
