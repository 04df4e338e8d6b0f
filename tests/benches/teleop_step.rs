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
    // The robot follows perfectly: the measured joints are last tick's command (a measurement stuck at
    // home would be a blocked arm, which holds: no IK to measure).
    let mut fb = Feedback {
        q_meas: [Some(HOME), Some(HOME)],
        gripper_meas: [Some(1.0), Some(1.0)],
        robot_stale: false,
        ..Feedback::default()
    };
    let mut now = 0.0;
    let mut tick = 0u64;
    let mut orientation_phase = false;
    let mut solving = [0u64; 2];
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
                    // Every stick passes through centre when R2 toggles (ph = 2πk): a stick
                    // deflected while L2/R2 changes would be latched (review A6) and drive nothing.
                    axes: [
                        0.8 * ph.sin(),
                        0.8 * (2.0 * ph).sin(),
                        0.6 * (2.0 * ph).sin(),
                        0.6 * ph.sin(),
                    ],
                    buttons,
                },
                stamp: Some(now),
                actions: Vec::new(),
                tracker: None,
            };
            let out = step(&mut st, black_box(&input), black_box(&fb), now);
            fb.q_meas = [Some(out.0.arms[0].q), Some(out.0.arms[1].q)];
            solving[0] += 1;
            if out.1.arms.iter().all(|a| a.ik == IkStatus::Ok) {
                solving[1] += 1;
            }
            black_box(out)
        })
    });
    println!(
        "both arms solved IK on {:.1} % of the measured ticks",
        100.0 * solving[1] as f64 / solving[0].max(1) as f64
    );
    // Check that the benchmark measured what it claims: IK ran on both arms, every tick of a stretch of
    // the same input (sticks back to centre first, so no mode latch from the R2 phase holds them).
    let mut ok_ticks = 0;
    for k in 0..60 {
        now += 0.02;
        let axes = if k < 5 {
            [0.0; 4]
        } else {
            [0.5, 0.5, 0.0, 0.0]
        };
        let input = InputSnapshot {
            pad: PadState {
                axes,
                buttons: ButtonSet::default().with(Button::L2),
            },
            stamp: Some(now),
            actions: Vec::new(),
            tracker: None,
        };
        let (c, s) = step(&mut st, &input, &fb, now);
        fb.q_meas = [Some(c.arms[0].q), Some(c.arms[1].q)];
        if k >= 10
            && s.arms
                .iter()
                .all(|a| a.ik == IkStatus::Ok && a.ik_iterations > 0)
        {
            ok_ticks += 1;
        }
    }
    assert_eq!(ok_ticks, 50, "IK did not run on every tick");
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
        tracker: None,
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

/// Tracker mode (reference mapping): both clutches held, both hands (index + thumb pairs) circling
/// and turning, so both arms follow by IK every tick; the tracker snapshot is built as the script and
/// ROS sources build it (health through `input::tracker::TrackerBank`, 120 Hz samples).
fn bench_tracker(c: &mut Criterion) {
    use untether::input::tracker::{HealthConfig, TrackerBank};
    use untether::teleop::config::TrackerMapping;
    use untether::teleop::{InputMode, SensorRole};
    let mut st = TeleopState::new(
        TeleopConfig::default(),
        ArmModel::vx300s(),
        [HOME, HOME],
        [1.0; 2],
        0.0,
    )
    .expect("home pose is valid");
    st.set_input_mode(InputMode::Tracker(TrackerMapping::Reference));
    let roles = [
        SensorRole::LeftIndex,
        SensorRole::LeftThumb,
        SensorRole::RightIndex,
        SensorRole::RightThumb,
    ];
    let mut bank = TrackerBank::new(&roles, HealthConfig::default());
    let mut fb = Feedback {
        q_meas: [Some(HOME), Some(HOME)],
        gripper_meas: [Some(1.0), Some(1.0)],
        robot_stale: false,
        ..Feedback::default()
    };
    let mut now = 0.0;
    let mut k = 0u64;
    let mut following = [0u64; 2];
    let mut tick = |st: &mut TeleopState, fb: &mut Feedback, now: f64, bank: &mut TrackerBank| {
        // The samples of this tick (120 Hz), hands on 4 cm circles turning ±0.3 rad.
        while k as f64 / 120.0 <= now {
            let t = k as f64 / 120.0;
            let ph = t * std::f64::consts::TAU / 3.0;
            for (i, role) in roles.iter().enumerate() {
                let side = if i < 2 { 0.2 } else { -0.2 };
                let yaw = 0.3 * ph.sin();
                let (s, c) = (yaw / 2.0).sin_cos();
                let off = if i % 2 == 0 { 0.03 } else { -0.03 };
                let p = [
                    0.3 + 0.04 * ph.cos() - yaw.sin() * off,
                    side + 0.04 * ph.sin() + yaw.cos() * off,
                    1.1 + 0.02 * ph.sin(),
                ];
                bank.push(*role, t, p, [0.0, 0.0, s, c]);
            }
            k += 1;
        }
        let input = InputSnapshot {
            pad: PadState {
                axes: [0.0; 4],
                buttons: ButtonSet::default().with(Button::L1).with(Button::R1),
            },
            stamp: Some(now),
            actions: Vec::new(),
            tracker: Some(bank.snapshot(now)),
        };
        let out = step(st, black_box(&input), black_box(fb), now);
        fb.q_meas = [Some(out.0.arms[0].q), Some(out.0.arms[1].q)];
        out
    };
    for _ in 0..50 {
        now += 0.02;
        tick(&mut st, &mut fb, now, &mut bank);
    }
    c.bench_function("teleop_step_tracker_two_arms_following", |b| {
        b.iter(|| {
            now += 0.02;
            let out = tick(&mut st, &mut fb, now, &mut bank);
            following[0] += 1;
            if out.1.arms.iter().all(|a| a.clutch && a.ik == IkStatus::Ok) {
                following[1] += 1;
            }
            black_box(out)
        })
    });
    println!(
        "both arms engaged and solved IK on {:.1} % of the measured ticks",
        100.0 * following[1] as f64 / following[0].max(1) as f64
    );
    assert!(
        following[1] * 10 >= following[0] * 9,
        "the tracker benchmark must measure following arms"
    );
}

criterion_group!(benches, bench, bench_fallback, bench_tracker);
criterion_main!(benches);
