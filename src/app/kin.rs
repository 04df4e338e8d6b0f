//! `untether kin fk|ik`: kinematics over JSON lines, for tests, cross-checks and debugging.
//! One output line per input line, in order; a bad line gets `{"error":"…"}` and the rest continue.
//! For the default (newton) solver, `q` is the raw Newton result exactly as Modern Robotics returns it.
//! The I/O edge of `kinematics` (which stays pure math): stdin, stdout and the description file.

use crate::cli::KinCommand;
use crate::kinematics::{ikin_dls, ikin_space, ArmModel, DlsParams, IkTolerance};
use nalgebra::{Matrix4, Vector6};
use serde::Deserialize;
use serde_json::json;
use std::io::{BufRead, BufWriter, Write};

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
) -> serde_json::Value {
    match serde_json::from_str::<IkLine>(line) {
        Ok(l) => {
            let t = Matrix4::from_fn(|r, c| l.t[r][c]);
            if (0..3).any(|c| t[(3, c)] != 0.0) || t[(3, 3)] != 1.0 {
                return json!({ "error": "T: the last row of a homogeneous transform must be [0,0,0,1]" });
            }
            let q0 = Vector6::from_column_slice(&l.q0);
            let sol = match l.solver {
                Solver::Newton => ikin_space(&arm.slist, &arm.m, &t, &q0, tol),
                Solver::Dls => ikin_dls(&arm.slist, &arm.m, &t, &q0, tol, dls),
            };
            let q: Vec<f64> = sol.q.iter().copied().collect();
            json!({ "q": q, "ok": sol.ok, "iterations": sol.iterations })
        }
        Err(e) => json!({
            "error": format!("expected {{\"T\":[[4x4]],\"q0\":[6],\"solver\":\"newton\"|\"dls\"}}: {e}")
        }),
    }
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
    let stdin = std::io::stdin();
    let mut out = BufWriter::with_capacity(1 << 16, std::io::stdout().lock());
    for line in stdin.lock().lines() {
        let line = line?;
        let v = if is_fk {
            fk_line(&arm, &line)
        } else {
            ik_line(&arm, &line, &tol, &dls)
        };
        serde_json::to_writer(&mut out, &v)?;
        out.write_all(b"\n")?;
    }
    out.flush()?;
    Ok(0)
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
        );
        assert!(e["error"].as_str().unwrap().contains("last row"));
    }

    #[test]
    fn fk_then_ik_round_trips() {
        let arm = ArmModel::vx300s();
        let t = fk_line(&arm, "{\"q\":[0.1,-0.5,0.6,0.1,0.3,-0.2]}");
        let line = format!("{{\"T\":{},\"q0\":[0,-0.4,0.5,0,0.2,0]}}", t["T"]);
        let r = ik_line(&arm, &line, &IkTolerance::default(), &DlsParams::default());
        assert_eq!(r["ok"], true, "{r}");
    }
}
