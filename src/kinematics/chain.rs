//! Product-of-exponentials forward kinematics and the space Jacobian (Modern Robotics ch. 4–5).
//! The exponentials are computed in rotation + translation form (no 4×4 generic products), and the IK
//! loop gets FK and Jacobian from one pass (`fk_and_jacobian`): the same mathematics as the library,
//! within a few ulps (the cross-check holds them to 1e-12).

use super::lie::{near_zero, vec_to_so3};
use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};

/// A rigid transform as (R, p): cheaper to compose than a 4×4.
#[derive(Debug, Clone, Copy)]
struct Rp {
    r: Matrix3<f64>,
    p: Vector3<f64>,
}

impl Rp {
    const IDENTITY: Rp = Rp {
        r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        p: Vector3::new(0.0, 0.0, 0.0),
    };

    fn compose(&self, o: &Rp) -> Rp {
        Rp {
            r: self.r * o.r,
            p: self.r * o.p + self.p,
        }
    }

    fn to_matrix(self) -> Matrix4<f64> {
        super::lie::rp_to_trans(&self.r, &self.p)
    }

    fn from_matrix(t: &Matrix4<f64>) -> Rp {
        Rp {
            r: super::lie::rot(t),
            p: super::lie::trans(t),
        }
    }
}

/// exp([S]θ) for one screw axis S = (ω, v), following MatrixExp6's branches (|ω|θ near zero → pure
/// translation).
fn exp_screw(s: &Vector6<f64>, theta: f64) -> Rp {
    let w = Vector3::new(s[0], s[1], s[2]) * theta;
    let v = Vector3::new(s[3], s[4], s[5]) * theta;
    let angle = w.norm();
    if near_zero(angle) {
        return Rp {
            r: Matrix3::identity(),
            p: v,
        };
    }
    let k = vec_to_so3(&(w / angle));
    let k2 = k * k;
    let (sn, cs) = angle.sin_cos();
    let r = Matrix3::identity() + k * sn + k2 * (1.0 - cs);
    let g = Matrix3::identity() * angle + k * (1.0 - cs) + k2 * (angle - sn);
    Rp {
        r,
        p: g * v / angle,
    }
}

/// Ad(P)·S for a transform P = (R, p): (Rω, p × Rω + Rv).
fn adjoint_apply(t: &Rp, s: &Vector6<f64>) -> Vector6<f64> {
    let rw = t.r * Vector3::new(s[0], s[1], s[2]);
    let rv = t.r * Vector3::new(s[3], s[4], s[5]);
    let lin = t.p.cross(&rw) + rv;
    Vector6::new(rw[0], rw[1], rw[2], lin[0], lin[1], lin[2])
}

/// FKinSpace: T(θ) = e^[S1]θ1 ⋯ e^[S6]θ6 M. `slist` holds one screw axis per column.
pub fn fkin_space(m: &Matrix4<f64>, slist: &Matrix6<f64>, q: &Vector6<f64>) -> Matrix4<f64> {
    let mut t = Rp::from_matrix(m);
    for i in (0..6).rev() {
        t = exp_screw(&slist.column(i).into_owned(), q[i]).compose(&t);
    }
    t.to_matrix()
}

/// JacobianSpace: column i is Ad(e^[S1]θ1 ⋯ e^[S(i-1)]θ(i-1)) S_i.
pub fn jacobian_space(slist: &Matrix6<f64>, q: &Vector6<f64>) -> Matrix6<f64> {
    fk_and_jacobian(&Matrix4::identity(), slist, q).1
}

/// FK and the space Jacobian from one pass over the joints (shared prefix products).
pub fn fk_and_jacobian(
    m: &Matrix4<f64>,
    slist: &Matrix6<f64>,
    q: &Vector6<f64>,
) -> (Matrix4<f64>, Matrix6<f64>) {
    let mut js = Matrix6::zeros();
    let mut prefix = Rp::IDENTITY;
    for i in 0..6 {
        let s: Vector6<f64> = slist.column(i).into_owned();
        if i == 0 {
            js.set_column(0, &s);
        } else {
            js.set_column(i, &adjoint_apply(&prefix, &s));
        }
        prefix = prefix.compose(&exp_screw(&s, q[i]));
    }
    (prefix.compose(&Rp::from_matrix(m)).to_matrix(), js)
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
