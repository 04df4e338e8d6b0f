//! `untether gesture tap`: G4's foot-tap matched filter (`input::gesture`) over JSON lines. Foot samples
//! `{"t":s,"p":[x,y,z],"q":[x,y,z,w]}` on stdin, one `{"t":s,"score":c}` line per tap on stdout,
//! flushed per line so a live pipe sees each tap at once. A bad stdin line goes to stderr with its line
//! number and is skipped: a user piping a live stream wants the detector to keep running (the filter's
//! gap rule keeps a window from spanning the missing samples). Blank lines and `#` comments are skipped.
//! Exit 0 at the end of input; a refused template or threshold is an error (exit 2).

use crate::cli::GestureCommand;
use crate::input::gesture::{parse_sample_line, TapConfig, TapDetector, TapTemplate};
use anyhow::{anyhow, Context};
use std::io::{BufRead, Write};

/// What a stream did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StreamSummary {
    pub samples: u64,
    pub taps: u64,
    pub bad_lines: u64,
}

/// Runs the detector over `input`, writing taps to `out` (flushed per tap) and bad lines to `err`.
pub fn run_stream(
    detector: &mut TapDetector,
    input: impl BufRead,
    mut out: impl Write,
    mut err: impl Write,
) -> anyhow::Result<StreamSummary> {
    let mut s = StreamSummary::default();
    for (i, line) in input.lines().enumerate() {
        let line = line.context("reading stdin")?;
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        match parse_sample_line(l) {
            Ok((t, p, q)) => {
                s.samples += 1;
                if let Some(ev) = detector.push(t, p, q) {
                    s.taps += 1;
                    serde_json::to_writer(
                        &mut out,
                        &serde_json::json!({"t": ev.t, "score": ev.score}),
                    )?;
                    out.write_all(b"\n")?;
                    out.flush()?;
                }
            }
            Err(e) => {
                s.bad_lines += 1;
                writeln!(
                    err,
                    "untether gesture tap: stdin line {}: {e} (skipped)",
                    i + 1
                )?;
            }
        }
    }
    Ok(s)
}

pub fn run(cmd: GestureCommand) -> anyhow::Result<i32> {
    let GestureCommand::Tap(args) = cmd;
    let mut cfg = TapConfig::default();
    if let Some(x) = args.threshold {
        cfg.threshold = x;
    }
    cfg.validate().map_err(|e| anyhow!("--threshold: {e}"))?;
    let path = args.template.display().to_string();
    let text = std::fs::read_to_string(&args.template)
        .with_context(|| format!("reading the tap template {path}"))?;
    let template = TapTemplate::from_json_lines(&text, &path, &cfg).map_err(|e| anyhow!("{e}"))?;
    let mut detector = TapDetector::new(cfg, template);
    run_stream(
        &mut detector,
        std::io::stdin().lock(),
        std::io::stdout().lock(),
        std::io::stderr().lock(),
    )?;
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(t: f64, z: f64) -> String {
        format!("{{\"t\":{t},\"p\":[0.3,0.2,{z}],\"q\":[0,0,0,1]}}\n")
    }

    fn lift(t: f64, t0: f64) -> f64 {
        let bump = |a: f64| {
            if (0.0..=0.2).contains(&(t - a)) {
                0.03 * (std::f64::consts::PI * (t - a) / 0.2).sin().powi(2)
            } else {
                0.0
            }
        };
        bump(t0) + bump(t0 + 0.25)
    }

    #[test]
    fn taps_are_printed_and_bad_lines_named_and_skipped() {
        let cfg = TapConfig::default();
        let tpl: String = (0..180)
            .map(|k| line(k as f64 / 120.0, 0.1 + lift(k as f64 / 120.0, 0.4)))
            .collect();
        let tpl = TapTemplate::from_json_lines(&tpl, "t.jsonl", &cfg).unwrap();
        let mut d = TapDetector::new(cfg, tpl);
        let mut input = String::from("# a foot\n");
        for k in 0..480 {
            let t = k as f64 / 120.0;
            input += &line(t, 0.1 + lift(t, 2.0));
            if k == 100 {
                input += "{\"t\":1,\"p\":[0,0]}\n";
            }
        }
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let s = run_stream(&mut d, input.as_bytes(), &mut out, &mut err).unwrap();
        assert_eq!(
            s,
            StreamSummary {
                samples: 480,
                taps: 1,
                bad_lines: 1
            }
        );
        let out = String::from_utf8(out).unwrap();
        let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
        let t = v["t"].as_f64().unwrap();
        assert!(
            t > 2.25 && t < 2.7 && v["score"].as_f64().unwrap() >= 0.85,
            "{out}"
        );
        let err = String::from_utf8(err).unwrap();
        assert!(
            err.contains("stdin line 103:") && err.contains("(skipped)"),
            "{err}"
        );
    }
}
