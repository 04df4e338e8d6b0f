//! The human-fixed mapping's calibration (SPEC §6, G4 eq. 4.2): fit a sphere (the shoulder centre s and the
//! arm radius r) to hand positions d_i recorded while the operator sweeps a straight arm. Minimising
//! Σ(‖s − d_i‖² − r²)² is linear in (s, k = ‖s‖² − r²): each sample gives [2d_iᵀ, −1]·[s; k] = ‖d_i‖², a
//! least-squares problem in four unknowns, solved here by SVD; r = sqrt(‖s‖² − k). One planar circle does
//! not determine a sphere, so the samples must span two planes. Quality gates refuse a fit with what to
//! redo. Pure math.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The quality gates (teleop config `[calibration]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SphereGates {
    /// Fewest samples a fit is tried on.
    pub min_samples: usize,
    /// Largest RMS geometric residual | ‖d_i − s‖ − r | (m).
    pub max_rms_m: f64,
    /// Smallest λ_min/λ_max of the samples' covariance: below it the sweep was one plane.
    pub min_planarity: f64,
    /// The arm radius must lie in this range (m).
    pub radius_min_m: f64,
    pub radius_max_m: f64,
}

impl Default for SphereGates {
    fn default() -> Self {
        SphereGates {
            min_samples: 10,
            max_rms_m: 0.010,
            min_planarity: 0.05,
            radius_min_m: 0.45,
            radius_max_m: 0.85,
        }
    }
}

/// A fit and its verdict. `center`/`radius` are the least-squares values even when refused (NaN when
/// no fit was possible), so the console can show what went wrong.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SphereFit {
    pub center: [f64; 3],
    pub radius: f64,
    /// RMS geometric residual (m).
    pub rms: f64,
    /// λ_min/λ_max of the samples' covariance.
    pub planarity: f64,
    pub ok: bool,
    /// Why it was refused and what to redo; empty when accepted.
    pub reason: String,
}

/// Fits a sphere to `points` and applies the gates.
pub fn fit_sphere(points: &[[f64; 3]], gates: &SphereGates) -> SphereFit {
    let refused = |reason: String| SphereFit {
        center: [f64::NAN; 3],
        radius: f64::NAN,
        rms: f64::NAN,
        planarity: f64::NAN,
        ok: false,
        reason,
    };
    let n = points.len();
    if n < gates.min_samples.max(4) {
        return refused(format!(
            "{n} samples: need at least {} (sweep the straight arm in two planes)",
            gates.min_samples.max(4)
        ));
    }
    if points.iter().flatten().any(|x| !x.is_finite()) {
        return refused("a sample is not a finite number".into());
    }
    let planarity = planarity(points);
    let a = DMatrix::from_fn(n, 4, |i, j| if j < 3 { 2.0 * points[i][j] } else { -1.0 });
    let b = DVector::from_fn(n, |i, _| points[i].iter().map(|x| x * x).sum::<f64>());
    let svd = a.svd(true, true);
    let Ok(x) = svd.solve(&b, 1e-12) else {
        return refused("the samples do not determine a sphere".into());
    };
    let s = Vector3::new(x[0], x[1], x[2]);
    let r2 = s.norm_squared() - x[3];
    let radius = if r2 > 0.0 { r2.sqrt() } else { f64::NAN };
    let rms = (points
        .iter()
        .map(|p| ((Vector3::from(*p) - s).norm() - radius).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt();
    let mut fit = SphereFit {
        center: [s.x, s.y, s.z],
        radius,
        rms,
        planarity,
        ok: false,
        reason: String::new(),
    };
    fit.reason = if !(planarity >= gates.min_planarity) {
        format!(
            "the sweep lies in one plane (planarity {planarity:.3} < {}): sweep a second plane",
            gates.min_planarity
        )
    } else if !radius.is_finite() {
        "no sphere fits these samples: keep the arm straight and sweep again".into()
    } else if !(rms <= gates.max_rms_m) {
        format!(
            "residual {:.1} mm > {:.1} mm: keep the arm straight and the shoulder still",
            rms * 1e3,
            gates.max_rms_m * 1e3
        )
    } else if !(gates.radius_min_m..=gates.radius_max_m).contains(&radius) {
        format!(
            "arm radius {radius:.3} m outside {}..{} m: sweep with the arm straight, the sensor on the hand",
            gates.radius_min_m, gates.radius_max_m
        )
    } else {
        String::new()
    };
    fit.ok = fit.reason.is_empty();
    fit
}

/// λ_min/λ_max of the samples' covariance (0: all on a line or a plane; 1: spread evenly).
fn planarity(points: &[[f64; 3]]) -> f64 {
    let n = points.len() as f64;
    let mean = points
        .iter()
        .fold(Vector3::zeros(), |m, p| m + Vector3::from(*p))
        / n;
    let cov = points.iter().fold(Matrix3::zeros(), |c, p| {
        let d = Vector3::from(*p) - mean;
        c + d * d.transpose()
    }) / n;
    let ev = cov.symmetric_eigenvalues();
    let (lo, hi) = (ev.min(), ev.max());
    if hi > 0.0 {
        (lo / hi).max(0.0)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic standard normal samples (Box–Muller on an LCG).
    struct Noise(u64);
    impl Noise {
        fn unit(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (u, v) = (self.unit(), self.unit());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    /// Arcs of a straight-arm sweep: in the vertical plane in front (pitch from −60° to +60°) and in the
    /// horizontal plane (yaw from −60° to +60°), `noise` m of Gaussian noise on each coordinate.
    fn sweeps(c: [f64; 3], r: f64, noise: f64, planes: usize, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = Noise(seed);
        let mut out = Vec::new();
        for plane in 0..planes {
            for k in 0..60 {
                let a = (-60.0 + 2.0 * k as f64).to_radians();
                let d = if plane == 0 {
                    [a.cos(), 0.0, a.sin()]
                } else {
                    [a.cos(), a.sin(), 0.0]
                };
                out.push(std::array::from_fn(|i| {
                    c[i] + r * d[i] + noise * rng.normal()
                }));
            }
        }
        out
    }

    #[test]
    fn recovers_a_known_sphere_from_noisy_two_plane_arcs() {
        let (c, r) = ([0.12, -0.31, 1.42], 0.68);
        for seed in 1..=20 {
            let f = fit_sphere(&sweeps(c, r, 0.002, 2, seed), &SphereGates::default());
            assert!(f.ok, "seed {seed}: {}", f.reason);
            let err = (0..3)
                .map(|i| (f.center[i] - c[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(err < 0.005, "seed {seed}: centre off by {err} m");
            assert!(
                (f.radius - r).abs() < 0.005,
                "seed {seed}: radius {}",
                f.radius
            );
            assert!(f.rms > 0.001 && f.rms < 0.004, "rms {}", f.rms);
        }
        // Noise-free: exact.
        let f = fit_sphere(&sweeps(c, r, 0.0, 2, 1), &SphereGates::default());
        assert!((f.radius - r).abs() < 1e-9 && (f.center[2] - c[2]).abs() < 1e-9);
    }

    #[test]
    fn refuses_one_plane_a_bent_arm_a_wrong_radius_and_too_few_samples() {
        let g = SphereGates::default();
        let one = fit_sphere(&sweeps([0.0, 0.0, 1.4], 0.7, 0.002, 1, 3), &g);
        assert!(
            !one.ok && one.reason.contains("second plane"),
            "{}",
            one.reason
        );
        // A bent, wobbling arm: 2 cm of noise.
        let bent = fit_sphere(&sweeps([0.0, 0.0, 1.4], 0.7, 0.02, 2, 3), &g);
        assert!(
            !bent.ok && bent.reason.contains("keep the arm straight"),
            "{}",
            bent.reason
        );
        // A wrist flick, not an arm sweep.
        let small = fit_sphere(&sweeps([0.0, 0.0, 1.4], 0.2, 0.0005, 2, 3), &g);
        assert!(
            !small.ok && small.reason.contains("arm radius 0.200"),
            "{}",
            small.reason
        );
        let few = fit_sphere(&sweeps([0.0, 0.0, 1.4], 0.7, 0.0, 2, 3)[..5], &g);
        assert!(
            !few.ok && few.reason.contains("5 samples"),
            "{}",
            few.reason
        );
        let nan = fit_sphere(&[[f64::NAN, 0.0, 0.0]; 20], &g);
        assert!(!nan.ok && nan.reason.contains("finite"));
    }
}
