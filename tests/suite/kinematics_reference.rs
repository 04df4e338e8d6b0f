//! Cross-check against the real Modern Robotics library: `../shared/kinematics/vx300s_reference_public.json`
//! (written by modern_robotics 1.1.1). Tolerances are the ones its README gives.

use crate::support;

use nalgebra::{Matrix4, Matrix6, Vector6};
use serde_json::Value;
use untether::kinematics::{self as kin, lie, ArmModel, IkTolerance};

fn reference() -> Value {
    let path = support::shared().join("kinematics/vx300s_reference_public.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "reference data {} is missing ({e}); set UNTETHER_SHARED to the shared/ folder",
            path.display()
        )
    });
    serde_json::from_str(&text).expect("reference JSON parses")
}

fn m4(v: &Value) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| v[r][c].as_f64().unwrap())
}
fn m6(v: &Value) -> Matrix6<f64> {
    Matrix6::from_fn(|r, c| v[r][c].as_f64().unwrap())
}
fn v6(v: &Value) -> Vector6<f64> {
    Vector6::from_fn(|i, _| v[i].as_f64().unwrap())
}
fn max_abs<const R: usize, const C: usize>(
    a: &nalgebra::SMatrix<f64, R, C>,
    b: &nalgebra::SMatrix<f64, R, C>,
) -> f64 {
    (a - b).abs().max()
}

#[test]
fn robot_description_matches_the_library() {
    let r = reference();
    let arm = ArmModel::vx300s();
    assert_eq!(arm.slist, m6(&r["robot"]["Slist"]), "Slist");
    assert_eq!(arm.m, m4(&r["robot"]["M"]), "M");
    let lim = &r["robot"]["joint_limits"];
    for i in 0..6 {
        assert_eq!(arm.limits.lower[i], lim["lower"][i].as_f64().unwrap());
        assert_eq!(arm.limits.upper[i], lim["upper"][i].as_f64().unwrap());
    }
    let start = &r["robot"]["named_poses"]["aloha_start"];
    assert_eq!(
        arm.poses.home.to_vec(),
        start["thetalist"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect::<Vec<_>>()
    );
    assert!(
        max_abs(
            &arm.fk(&Vector6::from_column_slice(&arm.poses.home)),
            &m4(&start["T"])
        ) < 1e-12
    );
}

#[test]
fn fk_matches_to_1e_12() {
    let r = reference();
    let arm = ArmModel::vx300s();
    let cases = r["fk_cases"].as_array().unwrap();
    assert_eq!(cases.len(), 100);
    for c in cases {
        let t = arm.fk(&v6(&c["thetalist"]));
        let e = max_abs(&t, &m4(&c["T"]));
        assert!(e <= 1e-12, "{}: |ΔT| = {e}", c["id"]);
    }
}

#[test]
fn jacobian_matches_to_1e_12() {
    let r = reference();
    let arm = ArmModel::vx300s();
    for c in r["jacobian_cases"].as_array().unwrap() {
        let j = arm.jacobian(&v6(&c["thetalist"]));
        let e = max_abs(&j, &m6(&c["Js"]));
        assert!(e <= 1e-12, "{}: |ΔJ| = {e}", c["id"]);
    }
}

#[test]
fn matrix_log6_matches_to_1e_12_including_edge_branches() {
    let r = reference();
    let cases = r["matrixlog6_cases"].as_array().unwrap();
    assert!(cases
        .iter()
        .any(|c| c["kind"].as_str().unwrap().starts_with("edge:")));
    for c in cases {
        let se3 = lie::matrix_log6(&m4(&c["T"]));
        let e = max_abs(&se3, &m4(&c["se3"]));
        assert!(e <= 1e-12, "{} ({}): |Δlog| = {e}", c["id"], c["kind"]);
        let v = lie::se3_to_vec(&se3);
        assert!(max_abs(&v, &v6(&c["V"])) <= 1e-12, "{}: V", c["id"]);
    }
}

#[test]
fn trans_inv_matches_to_1e_12() {
    let r = reference();
    for c in r["transinv_cases"].as_array().unwrap() {
        let e = max_abs(&lie::trans_inv(&m4(&c["T"])), &m4(&c["T_inv"]));
        assert!(e <= 1e-12, "{}: {e}", c["id"]);
    }
}

#[test]
fn ik_matches_the_library_on_stable_cases_and_meets_tolerance_otherwise() {
    let r = reference();
    let arm = ArmModel::vx300s();
    let tol = IkTolerance::default();
    let (mut stable, mut unstable) = (0, 0);
    for c in r["ik_cases"].as_array().unwrap() {
        assert_eq!(c["eomg"].as_f64().unwrap(), tol.eomg);
        assert_eq!(c["ev"].as_f64().unwrap(), tol.ev);
        let sol = kin::ikin_space(
            &arm.slist,
            &arm.m,
            &m4(&c["T_target"]),
            &v6(&c["thetalist0"]),
            &tol,
        );
        let id = c["id"].as_str().unwrap();
        if c["stable"].as_bool().unwrap() {
            stable += 1;
            assert_eq!(
                sol.ok,
                c["success"].as_bool().unwrap(),
                "{id}: success flag"
            );
            assert_eq!(
                sol.iterations as u64,
                c["iterations"].as_u64().unwrap(),
                "{id}: iterations"
            );
            let e = max_abs(&sol.q, &v6(&c["theta"]));
            assert!(e <= 1e-9, "{id}: |Δθ| = {e}");
        } else {
            unstable += 1;
            if sol.ok {
                let vs = kin::space_error(&arm.slist, &arm.m, &m4(&c["T_target"]), &sol.q);
                let w = vs.fixed_rows::<3>(0).norm();
                let v = vs.fixed_rows::<3>(3).norm();
                assert!(
                    w <= tol.eomg && v <= tol.ev,
                    "{id}: reported success with residual ω {w}, v {v}"
                );
            }
        }
    }
    assert!(
        stable > 100 && unstable > 0,
        "stable {stable}, unstable {unstable}"
    );
}

#[test]
fn dls_solver_converges_on_small_noise_cases() {
    let r = reference();
    let arm = ArmModel::vx300s();
    let tol = IkTolerance {
        max_iterations: 50,
        ..IkTolerance::default()
    };
    let params = kin::DlsParams::default();
    let mut ok = 0;
    let small: Vec<_> = r["ik_cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["noise"] == "small")
        .collect();
    for c in &small {
        let t = m4(&c["T_target"]);
        let sol = kin::ikin_dls(&arm.slist, &arm.m, &t, &v6(&c["thetalist0"]), &tol, &params);
        if sol.ok {
            ok += 1;
            let vs = kin::space_error(&arm.slist, &arm.m, &t, &sol.q);
            assert!(
                vs.fixed_rows::<3>(0).norm() <= tol.eomg && vs.fixed_rows::<3>(3).norm() <= tol.ev
            );
        }
    }
    assert!(
        ok * 100 >= small.len() * 95,
        "DLS converged on {ok} of {} small-noise cases",
        small.len()
    );
}

/// Rotation angle and position distance of FK(q) from `target` (trace formula, independent of the
/// solvers' own error measures).
fn pose_distance(arm: &ArmModel, q: &Vector6<f64>, target: &Matrix4<f64>) -> (f64, f64) {
    let t = arm.fk(q);
    let r = t.fixed_view::<3, 3>(0, 0).transpose() * target.fixed_view::<3, 3>(0, 0);
    let angle = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
    (
        angle,
        (t.fixed_view::<3, 1>(0, 3) - target.fixed_view::<3, 1>(0, 3)).norm(),
    )
}

/// G4's task-space solver reaches the poses the library's Newton reaches (the same poses within the
/// tolerances, not necessarily the same joints), from the same seeds, and fails where it fails.
#[test]
fn g4_reaches_the_poses_the_library_reaches() {
    let r = reference();
    let arm = ArmModel::vx300s();
    let tol = IkTolerance::default();
    let p = kin::G4Params {
        home: arm.poses.home,
        ..kin::G4Params::default()
    };
    let mut tally = std::collections::BTreeMap::<String, (usize, usize)>::new();
    for c in r["ik_cases"].as_array().unwrap() {
        let t = m4(&c["T_target"]);
        let sol = kin::ikin_g4(&arm.slist, &arm.m, &t, &v6(&c["thetalist0"]), &tol, &p);
        let id = c["id"].as_str().unwrap();
        let noise = c["noise"].as_str().unwrap().to_string();
        if noise == "unreachable" {
            assert!(!sol.ok, "{id}: unreachable, yet g4 reported success");
            continue;
        }
        if sol.ok {
            let (w, v) = pose_distance(&arm, &sol.q, &t);
            assert!(
                w <= tol.eomg + 1e-12 && v <= tol.ev + 1e-12,
                "{id}: reported success {w} rad, {v} m off"
            );
        }
        if c["success"] == true {
            let e = tally.entry(noise).or_default();
            e.0 += 1;
            e.1 += usize::from(sol.ok);
        }
    }
    // Measured: small 99 of 99, zero 2 of 2, large (σ 0.8 rad seeds) 19 of 24: G4's bounded updates
    // need more than 20 of them from far seeds, where Newton's full steps get there.
    let (n, ok) = tally["small"];
    assert!(
        ok * 100 >= n * 98,
        "small noise: g4 reached {ok} of the library's {n}"
    );
    let (n, ok) = tally["large"];
    assert!(
        ok * 4 >= n * 3,
        "large noise: g4 reached {ok} of the library's {n}"
    );
    let (n, ok) = tally["zero"];
    assert_eq!(ok, n, "theta0 = q_true");
}

#[test]
fn unreachable_targets_fail() {
    let r = reference();
    let arm = ArmModel::vx300s();
    for c in r["ik_cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["noise"] == "unreachable")
    {
        let sol = kin::ikin_space(
            &arm.slist,
            &arm.m,
            &m4(&c["T_target"]),
            &v6(&c["thetalist0"]),
            &IkTolerance::default(),
        );
        assert!(!sol.ok, "{}", c["id"]);
        assert_eq!(sol.iterations, 20);
    }
}

/// Runs `untether kin <sub>` with `input` on stdin and returns its stdout lines.
fn run_kin(sub: &str, input: &str) -> Vec<Value> {
    use std::io::Write;
    use std::process::Stdio;
    let mut child = support::untether_cmd()
        .args(["kin", sub])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn untether");
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_string();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = child.wait_with_output().expect("wait");
    writer.join().unwrap().unwrap();
    assert!(out.status.success(), "kin {sub} exited {:?}", out.status);
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad output line {l}: {e}")))
        .collect()
}

#[test]
fn kin_cli_fk_matches_the_library_line_by_line() {
    let r = reference();
    let cases = r["fk_cases"].as_array().unwrap();
    let mut input = String::new();
    for (i, c) in cases.iter().enumerate() {
        input += &format!("{{\"q\":{}}}\n", c["thetalist"]);
        if i == 3 {
            input += "this is not json\n";
        }
    }
    let out = run_kin("fk", &input);
    assert_eq!(out.len(), cases.len() + 1, "one output line per input line");
    assert!(
        out[4]["error"].is_string(),
        "the bad line gets an error on its own line: {}",
        out[4]
    );
    let good: Vec<_> = out
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != 4)
        .map(|(_, v)| v)
        .collect();
    for (c, o) in cases.iter().zip(good) {
        assert!(max_abs(&m4(&o["T"]), &m4(&c["T"])) <= 1e-12, "{}", c["id"]);
    }
}

#[test]
fn kin_cli_ik_returns_the_raw_newton_result() {
    let r = reference();
    let cases: Vec<_> = r["ik_cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["stable"] == true)
        .collect();
    let mut input = String::new();
    for c in &cases {
        input += &format!("{{\"T\":{},\"q0\":{}}}\n", c["T_target"], c["thetalist0"]);
    }
    input += "{\"T\":[[1,0,0,0.3],[0,1,0,0],[0,0,1,0.3],[0,0,0,1]],\"q0\":[0,0,0,0,0,0],\"solver\":\"dls\"}\n";
    input += "{\"T\":[[1,0,0,0.3]],\"q0\":[0,0,0,0,0,0]}\n";
    let g4_case = cases
        .iter()
        .find(|c| c["noise"] == "small" && c["success"] == true)
        .unwrap();
    input += &format!(
        "{{\"T\":{},\"q0\":{},\"solver\":\"g4\"}}\n",
        g4_case["T_target"], g4_case["thetalist0"]
    );
    let out = run_kin("ik", &input);
    assert_eq!(out.len(), cases.len() + 3);
    for (c, o) in cases.iter().zip(&out) {
        assert_eq!(o["ok"], c["success"], "{}", c["id"]);
        assert_eq!(o["iterations"], c["iterations"], "{}", c["id"]);
        assert!(
            max_abs(&v6(&o["q"]), &v6(&c["theta"])) <= 1e-9,
            "{}",
            c["id"]
        );
    }
    let dls = &out[cases.len()];
    assert!(
        dls["ok"].is_boolean() && dls["q"].as_array().unwrap().len() == 6,
        "{dls}"
    );
    assert!(out[cases.len() + 1]["error"]
        .as_str()
        .unwrap()
        .contains("T"));
    let g4 = &out[cases.len() + 2];
    assert_eq!(g4["ok"], true, "{g4}");
    let (w, v) = pose_distance(
        &ArmModel::vx300s(),
        &v6(&g4["q"]),
        &m4(&g4_case["T_target"]),
    );
    assert!(w <= 0.01 && v <= 0.001, "g4 line: {w} rad, {v} m off");
}
