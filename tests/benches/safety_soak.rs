//! The safety soak at scale: 10⁶ control ticks (500 random scripts of 40 s with random faults) through
//! the real loop on the simulated robot and clock, every tick checked (tests/support/soak.rs). Prints the
//! worst numbers seen and the loop's speed; fails (exit 1) on any broken rule.
//! `cargo bench --bench safety_soak` (SOAK_SCRIPTS=N to change the count).

#[path = "../support/soak.rs"]
mod soak;

use std::time::Instant;

fn main() {
    let scripts: u64 = std::env::var("SOAK_SCRIPTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(500);
    let t0 = Instant::now();
    let (mut ticks, mut worst_step, mut worst_lead, mut min_clear) =
        (0u64, 0.0f64, 0.0f64, f64::INFINITY);
    let mut failed = Vec::new();
    for seed in 1..=scripts {
        let r = soak::run_soak(soak::random_script(1_000_000 + seed, 40.0));
        ticks += r.ticks;
        worst_step = worst_step.max(r.worst_step_ratio);
        worst_lead = worst_lead.max(r.worst_lead);
        min_clear = min_clear.min(r.min_clearance);
        if !r.violations.is_empty() {
            failed.push((1_000_000 + seed, r.violations));
        }
    }
    let s = t0.elapsed().as_secs_f64();
    println!(
        "safety soak: {ticks} ticks in {s:.1} s ({:.1} µs per tick), {scripts} scripts",
        s / ticks as f64 * 1e6
    );
    println!(
        "worst joint step {:.3} of the velocity limit · tick, worst lead {worst_lead:.3} rad, \
         closest arms {min_clear:.3} m",
        worst_step
    );
    if !failed.is_empty() {
        for (seed, v) in &failed {
            eprintln!("seed {seed}: {v:#?}");
        }
        std::process::exit(1);
    }
}
