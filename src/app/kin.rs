//! `untether kin fk|ik`: kinematics over JSON lines, for tests, cross-checks and debugging.
//! One output line per input line, in order, flushed as soon as no further input line is waiting (a
//! client may send one line and wait for its answer); a bad line (invalid JSON or UTF-8, a T that is not
//! a rigid transform, a non-finite FK) gets `{"error":"…"}` and the rest continue. An IK that fails
//! (no convergence, or an error that is not finite) answers `"ok":false` with a `"reason"`.
//! For the default (newton) solver, `q` is the raw Newton result exactly as Modern Robotics returns it;
//! "dls" and "g4" (G4's task-space solver, the defaults of `[ik.g4]`) home toward the arm's home pose.
//! The I/O edge of `kinematics` (which stays pure math): stdin, stdout and the description file.

use crate::cli::KinCommand;
use crate::kinematics::lie::{check_se3, SE3_TOLERANCE};
use crate::kinematics::{
    ikin_dls, ikin_g4, ikin_space, ArmModel, DlsParams, G4Params, IkSolution, IkTolerance,
};
use nalgebra::{Matrix4, Vector6};
use serde::Deserialize;
use serde_json::json;
use std::io::{BufRead, BufReader, BufWriter, Write};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FkLine {
    q: [f64; 6],
}

#[derive(Deserialize, Clone, Copy, Default)]
#[serde(rename_all = "lowercase")]
enum Solver {
    #[default]
    Newton,
    Dls,
    G4,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IkLine {
    #[serde(rename = "T")]
    t: [[f64; 4]; 4],
    q0: [f64; 6],
    #[serde(default)]
    solver: Solver,
}

/// Processes one input line into one output JSON value.
pub fn fk_line(arm: &ArmModel, line: &str) -> serde_json::Value {
    match serde_json::from_str::<FkLine>(line) {
        Ok(l) => {
            let t = arm.fk(&Vector6::from_column_slice(&l.q));
            if t.iter().any(|v| !v.is_finite()) {
                return json!({ "error": "FK is not finite for this q: joint angles are radians, and angles this large overflow" });
            }
            let rows: Vec<[f64; 4]> = (0..4)
                .map(|r| [t[(r, 0)], t[(r, 1)], t[(r, 2)], t[(r, 3)]])
                .collect();
            json!({ "T": rows })
        }
        Err(e) => json!({ "error": format!("expected {{\"q\":[6 numbers]}}: {e}") }),
    }
}

pub fn ik_line(
    arm: &ArmModel,
    line: &str,
    tol: &IkTolerance,
    dls: &DlsParams,
    g4: &G4Params,
) -> serde_json::Value {
    match serde_json::from_str::<IkLine>(line) {
        Ok(l) => {
            let t = Matrix4::from_fn(|r, c| l.t[r][c]);
            if let Err(e) = check_se3(&t, SE3_TOLERANCE) {
                return json!({ "error": format!("T is not a rigid transform: {e}") });
            }
            let q0 = Vector6::from_column_slice(&l.q0);
            let sol = match l.solver {
                Solver::Newton => ikin_space(&arm.slist, &arm.m, &t, &q0, tol),
                Solver::Dls => ikin_dls(&arm.slist, &arm.m, &t, &q0, tol, dls),
                Solver::G4 => ikin_g4(&arm.slist, &arm.m, &t, &q0, tol, g4),
            };
            ik_answer(&sol, tol)
        }
        Err(e) => json!({
            "error": format!("expected {{\"T\":[[4x4]],\"q0\":[6],\"solver\":\"newton\"|\"dls\"|\"g4\"}}: {e}")
        }),
    }
}

/// One IK answer: `q` (the raw solver output, left out when not finite), `ok`, `iterations`, and for a
/// failure the `reason`. Only a finite, converged solution is `ok`.
fn ik_answer(sol: &IkSolution, tol: &IkTolerance) -> serde_json::Value {
    let q_finite = sol.q.iter().all(|v| v.is_finite());
    let err_finite = sol.err_omg.is_finite() && sol.err_v.is_finite();
    let mut v = json!({ "ok": sol.ok && q_finite && err_finite, "iterations": sol.iterations });
    if q_finite {
        v["q"] = json!(sol.q.iter().copied().collect::<Vec<f64>>());
    }
    if v["ok"] != true {
        v["reason"] = json!(if !q_finite {
            "the solver diverged: q is not finite".to_string()
        } else if !err_finite {
            "the pose error is not finite: FK of q0 or the target overflows (angles in rad, positions in m)"
                .to_string()
        } else {
            format!(
                "no convergence in {} iterations: error {:.3e} rad, {:.3e} m (tolerances {} rad, {} m)",
                sol.iterations, sol.err_omg, sol.err_v, tol.eomg, tol.ev
            )
        });
    }
    v
}

/// Streams stdin to stdout.
pub fn run(cmd: KinCommand) -> anyhow::Result<i32> {
    let (args, is_fk) = match &cmd {
        KinCommand::Fk(a) => (a, true),
        KinCommand::Ik(a) => (a, false),
    };
    let arm = match &args.robot_description {
        Some(p) => ArmModel::load(p)?,
        None => ArmModel::vx300s(),
    };
    let tol = IkTolerance::default();
    let dls = DlsParams {
        home: arm.poses.home,
        ..DlsParams::default()
    };
    let g4 = G4Params {
        home: arm.poses.home,
        ..G4Params::default()
    };
    // One reader over the raw bytes: a line that is not UTF-8 gets an error line instead of ending the
    // stream. Output is flushed whenever no complete input line is buffered, so a line-by-line client
    // gets each answer at once and piped bulk input still writes in large blocks.
    let mut input = BufReader::with_capacity(1 << 16, std::io::stdin().lock());
    let mut out = BufWriter::with_capacity(1 << 16, std::io::stdout().lock());
    let mut buf = Vec::new();
    loop {
        buf.clear();
        if input.read_until(b'\n', &mut buf)? == 0 {
            break;
        }
        let v = match std::str::from_utf8(trim_newline(&buf)) {
            Ok(line) if is_fk => fk_line(&arm, line),
            Ok(line) => ik_line(&arm, line, &tol, &dls, &g4),
            Err(e) => json!({ "error": format!("the line is not valid UTF-8: {e}") }),
        };
        serde_json::to_writer(&mut out, &v)?;
        out.write_all(b"\n")?;
        if !input.buffer().contains(&b'\n') {
            out.flush()?;
        }
    }
    out.flush()?;
    Ok(0)
}

/// The line without its `\n` or `\r\n`, as `lines()` gives it.
fn trim_newline(line: &[u8]) -> &[u8] {
    let line = line.strip_suffix(b"\n").unwrap_or(line);
    line.strip_suffix(b"\r").unwrap_or(line)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_lines_get_an_error_line() {
        let arm = ArmModel::vx300s();
        assert!(fk_line(&arm, "{\"q\":[1,2]}")["error"].is_string());
        assert!(fk_line(&arm, "garbage")["error"].is_string());
        let tol = IkTolerance::default();
        let e = ik_line(
            &arm,
            "{\"T\":[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,2]],\"q0\":[0,0,0,0,0,0]}",
            &tol,
            &DlsParams::default(),
            &G4Params::default(),
        );
        assert!(e["error"].as_str().unwrap().contains("last row"));
    }

    #[test]
    fn fk_then_ik_round_trips() {
        let arm = ArmModel::vx300s();
        let t = fk_line(&arm, "{\"q\":[0.1,-0.5,0.6,0.1,0.3,-0.2]}");
        let line = format!("{{\"T\":{},\"q0\":[0,-0.4,0.5,0,0.2,0]}}", t["T"]);
        let (tol, dls, g4) = (
            IkTolerance::default(),
            DlsParams::default(),
            G4Params::default(),
        );
        let r = ik_line(&arm, &line, &tol, &dls, &g4);
        assert_eq!(r["ok"], true, "{r}");
        // The same target through G4's solver: a pose within the tolerances (not necessarily the
        // same joints).
        let g4_line = line.replacen('}', ",\"solver\":\"g4\"}", 1);
        let g = ik_line(&arm, &g4_line, &tol, &dls, &g4);
        assert_eq!(g["ok"], true, "{g}");
        let q: Vec<f64> = serde_json::from_value(g["q"].clone()).unwrap();
        let e = crate::kinematics::ee_pose_error(
            &arm.slist,
            &arm.m,
            &arm.fk(&Vector6::from_column_slice(&[
                0.1, -0.5, 0.6, 0.1, 0.3, -0.2,
            ])),
            &Vector6::from_column_slice(&q),
        );
        assert!(e.fixed_rows::<3>(0).norm() <= tol.eomg && e.fixed_rows::<3>(3).norm() <= tol.ev);
        let bad = ik_line(
            &arm,
            &line.replacen('}', ",\"solver\":\"g5\"}", 1),
            &tol,
            &dls,
            &g4,
        );
        assert!(bad["error"].as_str().unwrap().contains("\"g4\""), "{bad}");
    }
}
