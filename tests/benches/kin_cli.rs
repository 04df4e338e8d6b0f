//! Throughput of `untether kin fk|ik` over JSON lines: 10,000 lines through the real binary.

#[path = "../support/mod.rs"]
mod support;

use criterion::{criterion_group, criterion_main, Criterion};
use std::io::Write;
use std::process::Stdio;

fn run(sub: &str, input: &[u8]) -> usize {
    let mut child = support::untether_cmd()
        .args(["kin", sub])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut stdin = child.stdin.take().expect("stdin");
    let data = input.to_vec();
    let w = std::thread::spawn(move || stdin.write_all(&data));
    let out = child.wait_with_output().expect("wait");
    w.join().expect("join").expect("write");
    out.stdout.iter().filter(|b| **b == b'\n').count()
}

fn bench(c: &mut Criterion) {
    let mut fk = String::new();
    let mut ik = String::new();
    for i in 0..10_000 {
        let a = ((i % 100) as f64) * 1e-4; // up to 1 cm from the seed
        fk += &format!("{{\"q\":[{a},-0.5,0.6,0.1,0.3,-0.2]}}\n");
        // A target near the seed: the small-noise regime of teleoperation.
        ik += &format!(
            "{{\"T\":[[0.9950041652780257,0.0,-0.09983341664682817,0.25847563505364285],[0.0,1.0,0.0,{a}],[0.0998334166468282,0.0,0.9950041652780257,0.3059529785506995],[0,0,0,1]],\"q0\":[0,-0.96,1.16,0,-0.3,0]}}\n"
        );
    }
    let mut g = c.benchmark_group("kin_cli_10k_lines");
    g.sample_size(10);
    g.bench_function("fk", |b| {
        b.iter(|| assert_eq!(run("fk", fk.as_bytes()), 10_000))
    });
    g.bench_function("ik", |b| {
        b.iter(|| assert_eq!(run("ik", ik.as_bytes()), 10_000))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
