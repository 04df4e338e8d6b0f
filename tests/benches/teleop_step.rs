//! One full two-arm teleop step at 50 Hz: both arms selected and moving (position and orientation
//! sticks swept sinusoidally so the targets stay inside the box and IK runs on both arms every tick),
//! the base driven with the deadman, measured joints fed back for the status. Target: < 50 µs.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use untether::kinematics::ArmModel;
use untether::teleop::{
    step, Button, ButtonSet, Feedback, IkStatus, InputSnapshot, PadState, TeleopConfig, TeleopState,
};

const HOME: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];

fn bench(c: &mut Criterion) {
    let mut st = TeleopState::new(
        TeleopConfig::default(),
        ArmModel::vx300s(),
        [HOME, HOME],
        [1.0; 2],
        0.0,
    )
    .expect("home pose is valid");
    let fb = Feedback {
        q_meas: [Some(HOME), Some(HOME)],
        gripper_meas: [Some(1.0), Some(1.0)],
        robot_stale: false,
    };
    let mut now = 0.0;
    let mut tick = 0u64;
    let mut orientation_phase = false;
    c.bench_function("teleop_step_two_arms_moving", |b| {
        b.iter(|| {
            now += 0.02;
            tick += 1;
            let ph = now * std::f64::consts::TAU / 4.0;
            // Alternate position-only and orientation (R2) phases, one full stick period (4 s) each,
            // so the motion integrates back to where it started and the arms stay in reach.
            if tick.is_multiple_of(200) {
                orientation_phase = !orientation_phase;
            }
            let mut buttons = ButtonSet::default().with(Button::L2);
            if orientation_phase {
                buttons = buttons.with(Button::R2);
            }
            let input = InputSnapshot {
                pad: PadState {
                    axes: [
                        0.8 * ph.sin(),
                        0.8 * ph.cos(),
                        0.6 * (2.0 * ph).sin(),
                        0.6 * ph.sin(),
                    ],
                    buttons,
                },
                stamp: Some(now),
                actions: Vec::new(),
            };
            let out = step(&mut st, black_box(&input), black_box(&fb), now);
            black_box(out)
        })
    });
    // Check that the benchmark measured what it claims: IK ran on both arms.
    let input = InputSnapshot {
        pad: PadState {
            axes: [0.5, 0.5, 0.0, 0.0],
            buttons: ButtonSet::default(),
        },
        stamp: Some(now + 0.02),
        actions: Vec::new(),
    };
    let (_, s) = step(&mut st, &input, &fb, now + 0.02);
    for a in &s.arms {
        assert_eq!(a.ik, IkStatus::Ok, "IK did not run");
        assert!(a.ik_iterations > 0);
    }
}

/// The sustained-failure path: both arms rolled into the wrist_rotate limit and held there, so every
/// tick runs the fallback pull-back plus an IK solve that is rejected on the joint limit.
fn bench_fallback(c: &mut Criterion) {
    let mut q = HOME;
    q[5] = 2.6;
    let mut st = TeleopState::new(
        TeleopConfig::default(),
        ArmModel::vx300s(),
        [q, q],
        [1.0; 2],
        0.0,
    )
    .expect("valid pose");
    let fb = Feedback::default();
    let mut now = 0.0;
    let input_at = |t: f64| InputSnapshot {
        pad: PadState {
            axes: [0.0, 0.0, -1.0, 0.0],
            buttons: ButtonSet::default(),
        },
        stamp: Some(t),
        actions: Vec::new(),
    };
    for _ in 0..100 {
        now += 0.02;
        step(&mut st, &input_at(now), &fb, now);
    }
    c.bench_function("teleop_step_two_arms_in_fallback", |b| {
        b.iter(|| {
            now += 0.02;
            let input = input_at(now);
            black_box(step(&mut st, black_box(&input), &fb, now))
        })
    });
    now += 0.02;
    let (_, s) = step(&mut st, &input_at(now), &fb, now);
    for a in &s.arms {
        assert_eq!(
            a.ik,
            IkStatus::Fallback,
            "the benchmark must measure the fallback path"
        );
    }
}

criterion_group!(benches, bench, bench_fallback);
criterion_main!(benches);
