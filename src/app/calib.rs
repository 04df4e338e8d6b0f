//! `untether calib sphere`: the human-fixed mapping's sphere fit (`kinematics::sphere`) over JSON lines:
//! hand positions `{"p":[x,y,z]}` on stdin (blank lines and `#` comments skipped), one result line on
//! stdout. Exit 0 when the fit passes the gates, 1 when refused (the reason says what to redo); a line
//! that is not a sample is an error naming its line number (exit 2).

use crate::cli::CalibCommand;
use crate::kinematics::sphere::fit_sphere;
use crate::teleop::TeleopConfig;
use anyhow::{bail, Context};
use serde::Deserialize;
use std::io::{BufRead, Write};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Sample {
    p: [f64; 3],
}

/// Reads the samples: every non-blank, non-comment line must be `{"p":[x,y,z]}`.
pub fn read_samples(input: impl BufRead) -> anyhow::Result<Vec<[f64; 3]>> {
    let mut out = Vec::new();
    for (i, line) in input.lines().enumerate() {
        let line = line.context("reading stdin")?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        match serde_json::from_str::<Sample>(t) {
            Ok(s) => out.push(s.p),
            Err(e) => bail!(
                "stdin line {}: expected {{\"p\":[x,y,z]}} (metres, one hand position per line): {e}",
                i + 1
            ),
        }
    }
    Ok(out)
}

pub fn run(cmd: CalibCommand) -> anyhow::Result<i32> {
    let CalibCommand::Sphere(args) = cmd;
    let cfg = match &args.config {
        Some(p) => TeleopConfig::load(p)?,
        None => TeleopConfig::default(),
    };
    let samples = read_samples(std::io::stdin().lock())?;
    let fit = fit_sphere(&samples, &cfg.calibration);
    let mut out = std::io::stdout().lock();
    serde_json::to_writer(&mut out, &fit)?;
    out.write_all(b"\n")?;
    Ok(if fit.ok { 0 } else { 1 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_skip_comments_and_a_bad_line_names_its_number() {
        let ok = read_samples("# sweep 1\n{\"p\":[0.1,0.2,0.3]}\n\n{\"p\":[1,2,3]}\n".as_bytes())
            .unwrap();
        assert_eq!(ok, vec![[0.1, 0.2, 0.3], [1.0, 2.0, 3.0]]);
        let e = read_samples("{\"p\":[0,0,0]}\n{\"p\":[0,0]}\n".as_bytes())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("stdin line 2") && e.contains("{\"p\":[x,y,z]}"),
            "{e}"
        );
    }
}
