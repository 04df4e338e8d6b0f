//! The gripper force limit (SPEC §6, `teleop::force`): the core against scripted forces (nothing below
//! f_max, the retreat along the approach axis above it, a stale source, a spring contact behind a
//! servo lag), the effort estimate on the simulator against known pushes, and a headless script with
//! wrench lines through the real binary.

// Index loops over joints and axes read like the math they check.
#![allow(clippy::needless_range_loop)]

use crate::suite::headless::run_script;
use crate::support::Script;
use nalgebra::{Vector3, Vector6};
use untether::kinematics::gravity::{ArmMasses, VX300S_MASSES};
use untether::kinematics::ArmModel;
use untether::robot::{CameraMode, Robot, SimFault, SimRobot};
use untether::teleop::force::{approach_axis, effort_force};
use untether::teleop::{
    step, Axis, Commands, Feedback, InputSnapshot, PadState, Side, TeleopConfig, TeleopState,
    TeleopStatus, WrenchReading,
};

const HOME: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];
const DT: f64 = 0.02;

/// The core at home with a pad, a force per arm (N along the approach axis, as an F/T sample on the
/// default `-z` axis) and a robot that follows the command after a first-order lag `tau`.
struct Rig {
    st: TeleopState,
    now: f64,
    pad: PadState,
    fb: Feedback,
    q_meas: [[f64; 6]; 2],
    tau: f64,
}

impl Rig {
    fn new() -> Rig {
        let st = TeleopState::new(
            TeleopConfig::default(),
            ArmModel::vx300s(),
            [HOME, HOME],
            [1.0, 1.0],
            0.0,
        )
        .unwrap();
        Rig {
            st,
            now: 0.0,
            pad: PadState::default(),
            fb: Feedback::default(),
            q_meas: [HOME, HOME],
            tau: 0.0,
        }
    }
    /// This tick's push on `side` (N, positive = pushing), `age` s old; `None`: no sensor.
    fn force(&mut self, side: Side, f: Option<f64>, age: f64) {
        self.fb.wrench[side.index()] = f.map(|f| WrenchReading {
            force: [0.0, 0.0, -f],
            torque: [0.0; 3],
            age_s: age,
        });
    }
    fn tick(&mut self) -> (Commands, TeleopStatus) {
        self.now += DT;
        let input = InputSnapshot {
            pad: self.pad,
            stamp: Some(self.now),
            ..InputSnapshot::default()
        };
        self.fb.q_meas = [Some(self.q_meas[0]), Some(self.q_meas[1])];
        let out = step(&mut self.st, &input, &self.fb, self.now);
        let a = if self.tau > 0.0 {
            (DT / self.tau).min(1.0)
        } else {
            1.0
        };
        for i in 0..2 {
            for j in 0..6 {
                self.q_meas[i][j] += a * (out.0.arms[i].q[j] - self.q_meas[i][j]);
            }
        }
        out
    }
}

fn ee(model: &ArmModel, q: &[f64; 6]) -> (Vector3<f64>, Vector3<f64>) {
    let t = model.fk(&Vector6::from_column_slice(q));
    let r = t.fixed_view::<3, 3>(0, 0).into_owned();
    (
        Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]),
        Vector3::from(approach_axis(&r)),
    )
}

#[test]
fn below_f_max_the_commands_are_bit_identical_to_no_force_source() {
    let run = |f: Option<f64>| {
        let mut r = Rig::new();
        let mut out = Vec::new();
        for k in 0..300 {
            // The operator drives both arms forward and up, then sideways.
            r.pad.axes[Axis::LeftY.index()] = if k < 150 { 0.7 } else { 0.0 };
            r.pad.axes[Axis::LeftX.index()] = if k >= 150 { -0.5 } else { 0.0 };
            r.pad.axes[Axis::RightY.index()] = 0.3;
            let force = f.map(|f| f * (k as f64 * 0.1).sin().abs());
            r.force(Side::Left, force, 0.0);
            r.force(Side::Right, force, 0.0);
            let (c, s) = r.tick();
            assert!(!s.arms[0].force_limited && s.arms[0].retreat == 0.0);
            out.push(c.arms);
        }
        out
    };
    let none = run(None);
    assert_eq!(run(Some(5.99)), none, "a force below f_max changes nothing");
    assert_eq!(run(Some(6.0)), none, "f_max itself changes nothing");
}

#[test]
fn above_f_max_the_target_retreats_along_the_approach_axis_and_stops_when_the_force_drops() {
    let model = ArmModel::vx300s();
    let mut r = Rig::new();
    let (p0, ax) = ee(&model, &HOME);
    let mut retreat = Vec::new();
    for k in 0..250 {
        // 12 N for 2 s, then nothing.
        r.force(Side::Left, Some(if k < 100 { 12.0 } else { 0.0 }), 0.0);
        let (c, s) = r.tick();
        let (p, _) = ee(&model, &c.arms[0].q);
        let d = p0 - p;
        let along = d.dot(&ax);
        // The retreat is along the approach axis (sideways < 0.5 mm: the IK tolerance), and the
        // status says how far.
        assert!((d - ax * along).norm() < 5e-4, "tick {k}: sideways {d:?}");
        assert!(
            (s.arms[0].retreat - along).abs() < 1.5e-3,
            "tick {k}: {along} vs {}",
            s.arms[0].retreat
        );
        assert_eq!(s.arms[0].force_limited, k < 100);
        retreat.push(s.arms[0].retreat);
        // The other arm has no force source: it stays where it is.
        assert_eq!(c.arms[1].q, HOME, "tick {k}");
        assert_eq!(s.arms[1].force, None);
    }
    let at_drop = retreat[99];
    assert!(at_drop > 0.003, "retreated only {at_drop} m in 2 s at 12 N");
    // Monotone while pushed, never growing once the force is gone (it returns only as ξ decays).
    assert!(retreat[..100].windows(2).all(|w| w[1] >= w[0]));
    assert!(retreat[100..].windows(2).all(|w| w[1] <= w[0] + 1e-12));
    assert!(retreat[249] < at_drop, "returns as ξ decays");
    eprintln!(
        "step 12 N for 2 s: retreat {:.1} mm after 1 s, {:.1} mm at 2 s, {:.1} mm 3 s after the drop",
        retreat[49] * 1e3,
        at_drop * 1e3,
        retreat[249] * 1e3
    );
}

#[test]
fn a_stale_wrench_is_no_force_source_and_the_retreat_holds() {
    let mut r = Rig::new();
    for _ in 0..50 {
        r.force(Side::Left, Some(15.0), 0.0);
        r.tick();
    }
    let (_, s) = r.tick();
    let held = s.arms[0].retreat;
    assert!(held > 0.0);
    let stale = TeleopConfig::default().force.stale_s + 0.01;
    for _ in 0..100 {
        r.force(Side::Left, Some(50.0), stale);
        let (_, s) = r.tick();
        assert_eq!(s.arms[0].force, None, "stale is no source, not zero force");
        assert!(!s.arms[0].force_limited);
        assert!(
            (s.arms[0].retreat - held).abs() < 1e-9,
            "no growth, no decay"
        );
    }
}

/// The operator presses the gripper 2·f_max/k_env into a spring surface across the approach axis
/// (F = k_env · penetration of the measured EE) behind the robot's lag: the retreat rises without
/// oscillating and the force settles in a band just above f_max.
#[test]
fn against_a_spring_surface_through_the_whole_core_the_force_settles_near_f_max() {
    let model = ArmModel::vx300s();
    let f_max = TeleopConfig::default().force.f_max;
    for (k_env, tau) in [(500.0, 0.025), (2000.0, 0.025), (5000.0, 0.05)] {
        let mut r = Rig::new();
        r.tau = tau;
        let (p0, ax) = ee(&model, &HOME);
        let depth = 2.0 * f_max / k_env;
        let mut fs = Vec::new();
        let mut ds = Vec::new();
        for _ in 0..400 {
            let (p, _) = ee(&model, &r.q_meas[0]);
            let pen = depth - (p0 - p).dot(&ax);
            let f = k_env * pen.max(0.0);
            r.force(Side::Left, Some(f), 0.0);
            let (_, s) = r.tick();
            fs.push(f);
            ds.push(s.arms[0].retreat);
        }
        let f_end = *fs.last().unwrap();
        let reversals = ds
            .windows(3)
            .filter(|w| (w[1] - w[0]) * (w[2] - w[1]) < -1e-15)
            .count();
        let d_end = *ds.last().unwrap();
        let peak = ds.iter().cloned().fold(0.0, f64::max);
        assert!(
            reversals <= 1 && peak <= d_end * 1.01 + 1e-6,
            "k_env {k_env}: {reversals} reversals, peak {peak} vs {d_end}"
        );
        assert!(
            f_end > f_max - 0.3 && f_end < f_max + 2.0,
            "k_env {k_env}: settled at {f_end} N"
        );
        let settle = fs
            .iter()
            .rposition(|f| (f - f_end).abs() > 0.2)
            .map_or(0, |k| k + 1);
        eprintln!(
            "core + spring {k_env} N/m, lag {tau} s: F {:.1} → {f_end:.2} N, retreat {:.1} mm, within 0.2 N after {:.2} s",
            fs[0],
            d_end * 1e3,
            settle as f64 * DT
        );
    }
}

/// The effort estimate on the simulator: known pushes on the EE (a `push` fault, which the servos'
/// effort reflects through Jᵀ) at several poses, after the arm settles; then what breaks it.
#[test]
fn the_effort_estimate_on_the_simulator_against_known_pushes() {
    let model = ArmModel::vx300s();
    let min_sv = TeleopConfig::default().force.min_singular;
    let poses: [[f64; 6]; 4] = [
        HOME,
        [0.3, -0.5, 0.6, 0.0, 0.4, 0.0],
        [-0.4, -0.2, 0.2, 0.3, 0.8, -0.5],
        [0.0, 0.1, -0.2, 0.0, 1.0, 0.0],
    ];
    let settle = |sim: &mut SimRobot, q: &[f64; 6], t: &mut f64, secs: f64| {
        let mut s = sim.poll(*t);
        for _ in 0..(secs / 0.01) as usize {
            sim.command_arm(Side::Left, q);
            *t += 0.01;
            s = sim.poll(*t);
        }
        s.arms[0].unwrap()
    };
    let estimate_with = |a: &untether::robot::ArmReading, masses: &ArmMasses| {
        let (_, ax) = ee(&model, &a.q);
        effort_force(
            &model,
            masses,
            &a.q,
            &a.effort,
            &[ax[0], ax[1], ax[2]],
            min_sv,
        )
    };
    let estimate = |a: &untether::robot::ArmReading| estimate_with(a, &VX300S_MASSES);
    // The same pushes against a gravity model whose link masses are 10 % heavier than the arm's (a real
    // arm's masses are known to about that): how much of the estimate is the model.
    let heavy = ArmMasses {
        upper_arm: VX300S_MASSES.upper_arm * 1.1,
        forearm: VX300S_MASSES.forearm * 1.1,
        hand: VX300S_MASSES.hand * 1.1,
    };
    let mut errs = Vec::new();
    let mut heavy_errs = Vec::new();
    for q in &poses {
        for push in [0.0, 3.0, 6.0, 10.0] {
            let mut sim = SimRobot::new(model.clone(), CameraMode::Off);
            let mut t = 0.0;
            settle(&mut sim, q, &mut t, 0.5);
            let (_, ax) = ee(&model, q);
            // The surface pushes back on the gripper: −push along the approach axis.
            let f = [-push * ax[0], -push * ax[1], -push * ax[2]];
            sim.inject(&SimFault::Push {
                side: Side::Left,
                force: f,
            })
            .unwrap();
            let a = settle(&mut sim, q, &mut t, 1.0);
            let got = estimate(&a).unwrap_or_else(|| panic!("no estimate at {q:?}"));
            errs.push(got - push);
            heavy_errs.push(estimate_with(&a, &heavy).unwrap() - push);
        }
    }
    let n = errs.len() as f64;
    let bias = errs.iter().sum::<f64>() / n;
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    eprintln!(
        "effort estimate at rest, {} poses x 4 pushes (0..10 N): bias {bias:+.3} N, RMS {rms:.3} N",
        poses.len()
    );
    assert!(rms < 0.3 && bias.abs() < 0.3, "bias {bias}, rms {rms}");
    let worst_heavy = heavy_errs.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
    let rms_heavy = (heavy_errs.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    eprintln!(
        "with the model's link masses 10 % heavy: RMS {rms_heavy:.2} N, worst {worst_heavy:.2} N"
    );
    // A wrong mass model is a force error of its own (the estimate is only as good as the model).
    assert!(
        rms_heavy > rms,
        "the mass model matters: {rms_heavy} vs {rms}"
    );

    // What breaks it. A payload (0.3 kg object grasped) reads as a push along gravity.
    let mut sim = SimRobot::new(model.clone(), CameraMode::Off);
    let mut t = 0.0;
    settle(&mut sim, &HOME, &mut t, 0.5);
    sim.inject(&SimFault::Grasp {
        side: Side::Left,
        width: 0.3,
    })
    .unwrap();
    let a = settle(&mut sim, &HOME, &mut t, 1.0);
    let payload = estimate(&a).unwrap();
    eprintln!("a 0.3 kg payload at home, no push: estimate {payload:+.2} N (the weight on the approach axis)");
    // Motion: the servos give the motion's torque too (the core only estimates at rest).
    let mut moving = Vec::new();
    let mut sim = SimRobot::new(model.clone(), CameraMode::Off);
    let mut t = 0.0;
    settle(&mut sim, &HOME, &mut t, 0.5);
    for k in 0..100 {
        let mut q = HOME;
        q[0] += 0.5 * (k as f64 * 0.05).sin();
        q[1] += 0.3 * (k as f64 * 0.05).sin();
        sim.command_arm(Side::Left, &q);
        t += 0.01;
        let a = sim.poll(t).arms[0].unwrap();
        if let Some(f) = estimate(&a) {
            moving.push(f);
        }
    }
    let worst = moving.iter().cloned().fold(0.0_f64, |m, f| m.max(f.abs()));
    eprintln!(
        "moving (waist 0.5 rad, shoulder 0.3 rad sine at 0.8 Hz), no push: |estimate| up to {worst:.1} N"
    );
    assert!(worst > 0.5, "motion does bias the estimate");
    // Where the joints cannot see a force at the gripper the estimate is refused: bent back with the
    // EE point over the waist axis and the wrist straight, no joint feels a sideways push (the
    // smallest singular value of J_v is ≈ 0 here).
    let over_waist = [0.0, -0.48, -0.91, 0.0, 0.0, 0.0];
    let mut sim = SimRobot::new(model.clone(), CameraMode::Off);
    let mut t = 0.0;
    let a = settle(&mut sim, &over_waist, &mut t, 1.5);
    let (p, _) = ee(&model, &a.q);
    assert!(
        p[0].hypot(p[1]) < 0.01,
        "the EE is over the waist axis: {p:?} at {:?}",
        a.q
    );
    assert_eq!(estimate(&a), None, "refused at a singularity");
}

/// A headless script with wrench lines (pose_pub's format) on the simulator: the trace's `force` is
/// the played sample, `force_limited` and the retreat follow it, the other arm shows no source.
#[test]
fn a_headless_script_with_wrench_lines_traces_force_and_force_limited() {
    let s = Script::new()
        .raw(r#"{"t":0.0,"wrench":"/follower_left/ft/wrench","force":[0,0,-2],"torque":[0,0,0]}"#)
        .raw(r#"{"t":1.0,"wrench":"/follower_left/ft/wrench","force":[0,0,-2]}"#)
        .raw(r#"{"t":1.5,"wrench":"/follower_left/ft/wrench","force":[0,0,-14]}"#)
        .raw(r#"{"t":3.0,"wrench":"/follower_left/ft/wrench","force":[0,0,-14]}"#)
        .raw(r#"{"t":3.02,"wrench":"/follower_left/ft/wrench","force":[0,0,0]}"#)
        .end(5.0);
    let r = run_script(&s, &[]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let at = |t: f64| {
        r.ticks
            .iter()
            .find(|k| k["t"].as_f64().unwrap() >= t - 1e-9)
            .unwrap_or_else(|| panic!("no tick at {t}"))
    };
    let left = |t: f64| at(t)["arms"]["left"].clone();
    assert_eq!(left(0.5)["force"].as_f64(), Some(2.0));
    assert_eq!(left(0.5)["force_limited"], false);
    assert_eq!(left(0.5)["retreat"].as_f64(), Some(0.0));
    // Up the ramp: linear interpolation, as pose_pub plays it.
    let tr = at(1.25)["t"].as_f64().unwrap();
    let want = 2.0 + 12.0 * (tr - 1.0) / 0.5;
    assert!((left(1.25)["force"].as_f64().unwrap() - want).abs() < 1e-6);
    assert_eq!(left(2.0)["force_limited"], true);
    let r3 = left(3.0)["retreat"].as_f64().unwrap();
    assert!(r3 > 0.002, "retreat {r3}");
    assert_eq!(left(4.0)["force_limited"], false);
    assert!(left(4.9)["retreat"].as_f64().unwrap() <= r3);
    assert!(at(2.0)["arms"]["right"]["force"].is_null());
    // A wrench topic no arm has is refused with the ones it could be.
    let bad = Script::new()
        .raw(r#"{"t":0.0,"wrench":"/ft/wrench","force":[0,0,-2]}"#)
        .end(1.0);
    let r = run_script(&bad, &[]);
    assert_ne!(r.code, Some(0));
    assert!(
        r.stderr.contains("\"/ft/wrench\" is no arm's F/T topic")
            && r.stderr.contains("/follower_left/ft/wrench"),
        "{}",
        r.stderr
    );
}
