//! The foot-tap gesture (SPEC §6, G4 §4.1) on recorded-style traces (tests/support/foot.rs): operators of
//! random style each record a template and double-tap; the ROC (detection rate, false triggers per 10
//! minutes of walking in place, shifting weight, single taps and standing) at thresholds 0.75..0.95, the
//! same with one operator's template for every style, and the time per pushed sample. Fails (exit 1) when
//! the default threshold misses the targets (≥ 95 % detected, ≤ 1 false trigger per 10 minutes).
//! `cargo bench --bench gesture_tap` (TAP_OPERATORS=N, TAP_PER_OPERATOR=N, TAP_ACTIVITY_S=S).

#[path = "../support/foot.rs"]
mod foot;

use std::time::Instant;
use untether::input::gesture::{TapConfig, TapDetector};

fn var(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let n_ops = var("TAP_OPERATORS", 20.0) as u64;
    let per_op = var("TAP_PER_OPERATOR", 12.0) as usize;
    let act_s = var("TAP_ACTIVITY_S", 100.0);
    let base = TapConfig::default();
    let t0 = Instant::now();
    let ops: Vec<foot::Operator> = (1..=n_ops)
        .map(|s| foot::Operator::new(s, &base, per_op, act_s))
        .collect();
    println!(
        "generated {n_ops} operators in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    let thresholds = [0.75, 0.80, 0.85, 0.90, 0.95];
    println!("own template (each operator's taps against the template they recorded):");
    println!(
        "threshold  detected          false  non-tap time  false/10 min  false by activity ({})",
        foot::ACTIVITIES.join(", ")
    );
    let rows = foot::roc(&ops, base, &thresholds);
    for r in &rows {
        println!(
            "{:9.2}  {:4}/{:4} {:6.1} %  {:5}  {:8.1} min  {:12.2}  {:?}",
            r.threshold,
            r.detected,
            r.taps,
            100.0 * r.rate(),
            r.false_hits,
            r.non_tap_s / 60.0,
            r.false_per_10min(),
            r.false_by_activity
        );
    }
    // One template (operator 1's) for every style: how much the template's tempo matters.
    println!("one template (operator 1's) for every operator's taps:");
    for &th in &thresholds {
        let cfg = TapConfig {
            threshold: th,
            ..base
        };
        let (mut hit, mut n) = (0, 0);
        for op in &ops {
            let ev = foot::detect(cfg, &ops[0].template, op.taps.samples());
            hit += foot::score_events(&ev, op.taps.taps()).0;
            n += op.taps.taps().len();
        }
        println!(
            "{th:9.2}  {hit:4}/{n:4} {:6.1} %",
            100.0 * hit as f64 / n as f64
        );
    }
    // Sensitivity: operators twice as sloppy as the template (tempo ±24 %, lift ±50 %, …), and the
    // tracker's receipt times jittered by ±2 ms (a bridge under load).
    let sloppy: Vec<foot::Operator> = (1..=n_ops)
        .map(|s| foot::Operator::new_with(s, &base, per_op, 4.0, 2.0))
        .collect();
    println!("sloppy operators (2x the per-tap spread) | receipt jitter ±2 ms (own template):");
    for &th in &thresholds {
        let cfg = TapConfig {
            threshold: th,
            ..base
        };
        let (mut hs, mut hj, mut n) = (0, 0, 0);
        for (op, sl) in ops.iter().zip(&sloppy) {
            hs += foot::score_events(
                &foot::detect(cfg, &sl.template, sl.taps.samples()),
                sl.taps.taps(),
            )
            .0;
            let jit = foot::with_receipt_jitter(op.taps.samples(), 0.002, 9);
            hj += foot::score_events(&foot::detect(cfg, &op.template, &jit), op.taps.taps()).0;
            n += op.taps.taps().len();
        }
        println!(
            "{th:9.2}  {hs:4}/{n:4} {:6.1} %  |  {hj:4}/{n:4} {:6.1} %",
            100.0 * hs as f64 / n as f64,
            100.0 * hj as f64 / n as f64
        );
    }
    // Time per pushed sample: every operator's activity trace through their detector.
    let (mut samples, mut best) = (0usize, f64::INFINITY);
    for _ in 0..5 {
        let t = Instant::now();
        let mut n = 0;
        for op in &ops {
            // One detector per trace: each trace's clock starts at 0.
            for g in &op.activity {
                let mut d = TapDetector::new(base, op.template.clone());
                for &(t, p, q) in g.samples() {
                    std::hint::black_box(d.push(t, p, q));
                    n += 1;
                }
            }
        }
        samples = n;
        best = best.min(t.elapsed().as_secs_f64() / n as f64);
    }
    let lens: Vec<usize> = ops.iter().map(|o| o.template.samples.len()).collect();
    println!(
        "push: {:.3} µs per sample (best of 5 runs over {samples} samples; windows {}..{} samples)",
        best * 1e6,
        lens.iter().min().unwrap_or(&0),
        lens.iter().max().unwrap_or(&0)
    );
    let def = rows.iter().find(|r| r.threshold == base.threshold).unwrap();
    if def.rate() < 0.95 || def.false_per_10min() > 1.0 {
        println!(
            "FAIL: at {} the targets are ≥ 95 % and ≤ 1 false / 10 min",
            base.threshold
        );
        std::process::exit(1);
    }
}
