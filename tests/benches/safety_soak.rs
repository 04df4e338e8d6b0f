//! The safety soak at scale: 10⁶ control ticks (500 random scripts of 40 s with random faults) through
//! the real loop on the simulated robot and clock, every tick checked (tests/support/soak.rs), then the
//! same in the tracker modes (random hands with random sensor faults, random clutches; 250 scripts,
//! both mappings). Prints the worst numbers seen and the loop's speed; fails (exit 1) on any broken rule.
//! `cargo bench --bench safety_soak` (SOAK_SCRIPTS=N, SOAK_TRACKER_SCRIPTS=N to change the counts).

#[path = "../support/soak.rs"]
mod soak;

use std::time::Instant;
use untether::teleop::config::TrackerMapping;
use untether::teleop::InputMode;

fn count(var: &str, default: u64) -> u64 {
    std::env::var(var)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let mut failed = Vec::new();
    for (label, scripts, tracker) in [
        ("pad", count("SOAK_SCRIPTS", 500), false),
        ("tracker", count("SOAK_TRACKER_SCRIPTS", 250), true),
    ] {
        let t0 = Instant::now();
        let (mut ticks, mut worst_step, mut worst_lead, mut min_clear, mut engaged) =
            (0u64, 0.0f64, 0.0f64, f64::INFINITY, 0u64);
        for seed in 1..=scripts {
            let seed = 1_000_000 + seed;
            let r = if tracker {
                let mapping = if seed % 2 == 0 {
                    TrackerMapping::Human
                } else {
                    TrackerMapping::Reference
                };
                soak::run_soak_in(
                    soak::random_tracker_script(seed, 40.0),
                    InputMode::Tracker(mapping),
                    seed,
                )
            } else {
                soak::run_soak(soak::random_script(seed, 40.0))
            };
            ticks += r.ticks;
            engaged += r.clutch_ticks;
            worst_step = worst_step.max(r.worst_step_ratio);
            worst_lead = worst_lead.max(r.worst_lead);
            min_clear = min_clear.min(r.min_clearance);
            if !r.violations.is_empty() {
                failed.push((label, seed, r.violations));
            }
        }
        let s = t0.elapsed().as_secs_f64();
        println!(
            "safety soak ({label}): {ticks} ticks in {s:.1} s ({:.1} µs per tick), {scripts} scripts{}",
            s / ticks.max(1) as f64 * 1e6,
            if tracker {
                format!(", {engaged} ticks with a clutch engaged")
            } else {
                String::new()
            }
        );
        println!(
            "  worst joint step {worst_step:.3} of the velocity limit · tick, worst lead \
             {worst_lead:.3} rad, closest arms {min_clear:.3} m"
        );
    }
    if !failed.is_empty() {
        for (label, seed, v) in &failed {
            eprintln!("{label} seed {seed}: {v:#?}");
        }
        std::process::exit(1);
    }
}
