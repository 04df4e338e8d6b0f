//! The simulated robot: one physics step (`poll` at 50 Hz) and the synthetic cameras (each 640x480
//! rgb8 frame must stay well under the 20 ms tick; the target is < 2 ms per frame).

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use untether::kinematics::ArmModel;
use untether::robot::sim::{SceneRenderer, SceneState};
use untether::robot::{CameraMode, Robot, SimRobot};
use untether::teleop::Side;

/// CPU time of this thread (s): honest per-frame cost even when other jobs share the cores.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec; CLOCK_THREAD_CPUTIME_ID always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn cpu_per_call(name: &str, n: u32, mut f: impl FnMut()) {
    let t0 = thread_cpu_s();
    for _ in 0..n {
        f();
    }
    println!(
        "{name}: {:.3} ms CPU per call (mean of {n})",
        (thread_cpu_s() - t0) / n as f64 * 1e3
    );
}

fn bench(c: &mut Criterion) {
    let arm = ArmModel::vx300s();
    let r = SceneRenderer::new(&arm);
    let mut q = arm.poses.home;
    q[0] = 0.3;
    q[1] = -0.5;
    let s = SceneState {
        t: 1.0,
        q: [arm.poses.home, q],
        gripper: [arm.gripper.open, arm.gripper.closed],
        base: [0.1, 0.05, 0.2],
    };
    cpu_per_call("sim/render cam_high", 200, || {
        black_box(r.render_top(black_box(&s)));
    });
    cpu_per_call("sim/render wrist", 200, || {
        black_box(r.render_wrist(black_box(&s), 1));
    });
    c.bench_function("sim/render cam_high", |b| {
        b.iter(|| black_box(r.render_top(black_box(&s))))
    });
    c.bench_function("sim/render wrist", |b| {
        b.iter(|| black_box(r.render_wrist(black_box(&s), 1)))
    });
    c.bench_function("sim/render all three", |b| {
        b.iter(|| black_box(r.render_all(black_box(&s), 0)))
    });
    let mut robot = SimRobot::new(arm.clone(), CameraMode::Off);
    let mut t = 0.0f64;
    c.bench_function("sim/poll + commands (one 50 Hz tick)", |b| {
        b.iter(|| {
            t += 0.02;
            q[0] = (t * 0.7).sin();
            robot.command_arm(Side::Right, &q);
            robot.command_base(0.1, 0.2);
            black_box(robot.poll(t))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
