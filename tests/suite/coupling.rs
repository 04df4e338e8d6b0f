//! Two arms from one pad (issue 14.4), on the pure core: rigid holds the grippers' relative pose
//! under rotations, walls and random sticks; mirror reflects the left arm and eases the right one in
//! without a snap; when one arm must stop (joint-limit buffer, IK, a block, the collision guard) both
//! stop; no command leaves the buffered limits; selection by action, pad combo, and the refusals.

// Index loops over joints read like the math they check.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix4, Vector6};
use proptest::prelude::*;
use untether::kinematics::ArmModel;
use untether::teleop::coupling::{mirror, pose_distance, to_robot};
use untether::teleop::{
    step, ArmSelection, Axis, Button, ButtonSet, Commands, CoreAction, Coupling, Feedback,
    InputSnapshot, PadState, TeleopConfig, TeleopState, TeleopStatus,
};

const HOME: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];

struct Op {
    st: TeleopState,
    now: f64,
    fb: Feedback,
    pad: PadState,
    actions: Vec<CoreAction>,
    stale: bool,
}

impl Op {
    fn new(ql: [f64; 6], qr: [f64; 6]) -> Op {
        let st = TeleopState::new(
            TeleopConfig::default(),
            ArmModel::vx300s(),
            [ql, qr],
            [1.0, 1.0],
            0.0,
        )
        .unwrap();
        Op {
            st,
            now: 0.0,
            fb: Feedback::default(),
            pad: PadState::default(),
            actions: Vec::new(),
            stale: false,
        }
    }
    fn tick(&mut self) -> (Commands, TeleopStatus) {
        self.now += 0.02;
        let input = InputSnapshot {
            pad: self.pad,
            stamp: Some(if self.stale { self.now - 0.3 } else { self.now }),
            actions: std::mem::take(&mut self.actions),
            tracker: None,
        };
        step(&mut self.st, &input, &self.fb, self.now)
    }
    fn act(&mut self, a: CoreAction) -> (Commands, TeleopStatus) {
        self.actions.push(a);
        self.tick()
    }
    fn full_speed(&mut self) {
        for _ in 0..5 {
            self.actions.push(CoreAction::SpeedUp);
        }
        self.tick();
    }
    fn stick(&mut self, a: Axis, v: f64) -> &mut Self {
        self.pad.axes[a.index()] = v;
        self
    }
}

fn texts(c: &Commands) -> Vec<String> {
    c.messages.iter().map(|m| m.text.clone()).collect()
}

/// Both end effectors (FK of the commanded joints) in the robot frame.
fn ee_robot(cfg: &TeleopConfig, c: &Commands) -> [Matrix4<f64>; 2] {
    let arm = ArmModel::vx300s();
    let m = cfg.mounts.both();
    std::array::from_fn(|i| to_robot(&m[i], &arm.fk(&Vector6::from_column_slice(&c.arms[i].q))))
}

/// The right EE's pose seen from the left EE.
fn relative(p: &[Matrix4<f64>; 2]) -> Matrix4<f64> {
    untether::kinematics::lie::trans_inv(&p[0]) * p[1]
}

fn within_buffered(q: &[f64; 6]) -> bool {
    ArmModel::vx300s()
        .limits
        .within_buffered(&Vector6::from_column_slice(q))
}

#[test]
fn rigid_holds_the_relative_pose_through_rotations_and_walls() {
    let cfg = TeleopConfig::default();
    let mut op = Op::new(HOME, HOME);
    op.full_speed();
    let (c, s) = op.act(CoreAction::Coupling(Coupling::Rigid));
    assert_eq!(s.coupling.mode, Coupling::Rigid);
    assert!(texts(&c).iter().any(|t| t.starts_with("Coupling rigid")));
    let rel0 = relative(&ee_robot(&cfg, &c));
    // A fixed pseudo-random stick sequence: translations, roll, pitch and yaw (R2), long enough to
    // reach several walls; 60 segments of 10-60 ticks.
    let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    let (mut walls, mut holds, mut moved) = (0, 0, 0);
    for _ in 0..60 {
        op.pad = PadState::default();
        for a in 0..4 {
            op.pad.axes[a] = if rnd() < 0.4 { 0.0 } else { rnd() * 2.0 - 1.0 };
        }
        if rnd() < 0.35 {
            op.pad.buttons.set(Button::R2, true);
        }
        let n = 10 + (rnd() * 50.0) as usize;
        for _ in 0..n {
            let before = op.st.commanded_q();
            let (c, s) = op.tick();
            for i in 0..2 {
                assert!(within_buffered(&c.arms[i].q), "{:?}", c.arms[i].q);
            }
            let (dp, dr) = pose_distance(&relative(&ee_robot(&cfg, &c)), &rel0);
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
            walls += usize::from(s.arms.iter().any(|a| a.at_wall));
            if s.coupling.holding {
                holds += 1;
                // Both hold: neither command moves on a held tick.
                assert_eq!(op.st.commanded_q(), before);
            } else if op.st.commanded_q() != before {
                moved += 1;
            }
        }
    }
    eprintln!(
        "rigid: max relative-pose drift {:.3} um / {:.3} urad over {moved} moving and {holds} held ticks",
        worst_p * 1e6,
        worst_r * 1e6
    );
    assert!(
        moved > 500 && holds > 10,
        "moved {moved}, held {holds}, walls {walls}"
    );
    // Coupled arms solve IK past its tolerance (1 mm, 0.01 rad on the spatial twist): a micrometre.
    assert!(
        worst_p < 1e-5 && worst_r < 1e-4,
        "{worst_p} m, {worst_r} rad"
    );
}

#[test]
fn rigid_roll_turns_both_grippers_about_their_midpoint() {
    let cfg = TeleopConfig::default();
    let mut op = Op::new(HOME, HOME);
    op.full_speed();
    let (c, _) = op.act(CoreAction::Coupling(Coupling::Rigid));
    let p0 = ee_robot(&cfg, &c);
    let mid0 = (p0[0].fixed_view::<3, 1>(0, 3) + p0[1].fixed_view::<3, 1>(0, 3)) * 0.5;
    // Roll for 0.4 s at full speed (0.5 rad/s): the tray tilts 0.2 rad, the left gripper goes up.
    op.stick(Axis::RightX, -1.0);
    let mut last = None;
    for _ in 0..20 {
        last = Some(op.tick());
    }
    op.stick(Axis::RightX, 0.0);
    let (c, s) = last.unwrap();
    assert!(!s.coupling.holding);
    let p = ee_robot(&cfg, &c);
    let mid = (p[0].fixed_view::<3, 1>(0, 3) + p[1].fixed_view::<3, 1>(0, 3)) * 0.5;
    assert!(
        (mid - mid0).norm() < 2e-3,
        "the midpoint moved {}",
        (mid - mid0).norm()
    );
    // Both grippers turned by the same angle θ about the robot's x axis, and the line between them
    // with them: the left one rose by 0.3 m · sin θ, the right one sank as much.
    let turn = |i: usize| {
        let r = p0[i].fixed_view::<3, 3>(0, 0).transpose() * p[i].fixed_view::<3, 3>(0, 0);
        untether::kinematics::lie::so3_to_vec(&untether::kinematics::lie::matrix_log3(
            &r.into_owned(),
        ))
    };
    let (wl, wr) = (turn(0), turn(1));
    let theta = wl.norm();
    assert!(theta > 0.1 && (wl - wr).norm() < 1e-2, "{wl:?} {wr:?}");
    let dz = [p[0][(2, 3)] - p0[0][(2, 3)], p[1][(2, 3)] - p0[1][(2, 3)]];
    let half = 0.5 * (p0[0][(1, 3)] - p0[1][(1, 3)]);
    assert!(
        (dz[0] - half * theta.sin()).abs() < 3e-3,
        "dz {dz:?}, θ {theta}"
    );
    assert!(
        (dz[1] + half * theta.sin()).abs() < 3e-3,
        "dz {dz:?}, θ {theta}"
    );
}

#[test]
fn mirror_reflects_the_left_arm_across_the_sagittal_plane() {
    let cfg = TeleopConfig::default();
    let mounts = cfg.mounts.both();
    let mut op = Op::new(HOME, HOME);
    op.full_speed();
    let (_, s) = op.act(CoreAction::Coupling(Coupling::Mirror));
    assert_eq!(s.coupling.mode, Coupling::Mirror);
    assert!(!s.coupling.easing, "home is its own mirror image");
    let moves = [
        (Axis::LeftY, 0.8, false),
        (Axis::LeftX, 0.7, false),
        (Axis::RightY, -0.5, false),
        (Axis::RightX, 0.9, false),
        (Axis::LeftX, 0.8, true),  // yaw
        (Axis::LeftY, -0.6, true), // pitch
    ];
    let (mut worst_p, mut worst_r) = (0.0f64, 0.0f64);
    let mut moved = 0.0;
    for (axis, v, r2) in moves {
        op.pad = PadState::default();
        op.pad.buttons.set(Button::R2, r2);
        op.stick(axis, v);
        for _ in 0..30 {
            let (c, _) = op.tick();
            let p = ee_robot(&cfg, &c);
            let (dp, dr) = pose_distance(&p[1], &mirror(&mounts, &p[0]));
            worst_p = worst_p.max(dp);
            worst_r = worst_r.max(dr);
        }
    }
    let (c, _) = op.tick();
    let p = ee_robot(&cfg, &c);
    moved += pose_distance(
        &p[0],
        &to_robot(
            &mounts[0],
            &ArmModel::vx300s().fk(&Vector6::from_column_slice(&HOME)),
        ),
    )
    .0;
    assert!(moved > 0.05, "the left arm hardly moved: {moved}");
    eprintln!(
        "mirror: max deviation from the mirror image {:.3} um / {:.3} urad",
        worst_p * 1e6,
        worst_r * 1e6
    );
    assert!(
        worst_p < 1e-3 && worst_r < 5e-3,
        "{worst_p} m, {worst_r} rad"
    );
    // The joints mirror too: waist, forearm roll and wrist rotate change sign.
    let (ql, qr) = (c.arms[0].q, c.arms[1].q);
    for (j, sign) in [
        (0, -1.0),
        (1, 1.0),
        (2, 1.0),
        (3, -1.0),
        (4, 1.0),
        (5, -1.0),
    ] {
        assert!(
            (qr[j] - sign * ql[j]).abs() < 0.02,
            "joint {j}: {ql:?} vs {qr:?}"
        );
    }
}

#[test]
fn mirror_eases_the_right_arm_in_without_a_snap() {
    let cfg = TeleopConfig::default();
    let mounts = cfg.mounts.both();
    let right = [-0.15, -0.85, 1.05, 0.1, -0.2, 0.15];
    let mut op = Op::new(HOME, right);
    op.full_speed();
    op.stick(Axis::LeftY, 1.0); // the sticks are ignored while easing
    let (c, s) = op.act(CoreAction::Coupling(Coupling::Mirror));
    assert!(s.coupling.easing);
    assert!(texts(&c).iter().any(|t| t.contains("easing the right arm")));
    let left0 = c.arms[0].q;
    let mut prev = ee_robot(&cfg, &c);
    let lin = cfg.arm.linear_speed * op.st.speed();
    let mut done = None;
    let mut said = Vec::new();
    for k in 0..2000 {
        let (c, s) = op.tick();
        said.extend(texts(&c));
        let p = ee_robot(&cfg, &c);
        if s.coupling.easing {
            assert_eq!(
                c.arms[0].q, left0,
                "the left arm holds while the right eases in"
            );
            // The EE's step per tick stays at the Cartesian speed limit (plus the IK tolerance).
            let step = pose_distance(&p[1], &prev[1]).0;
            assert!(
                step <= lin * 0.02 + 2e-3,
                "tick {k}: right EE stepped {step} m"
            );
        } else {
            done = Some(k);
            assert!(
                texts(&c).iter().any(|t| t.contains("mirrors the left")),
                "{said:?}"
            );
            break;
        }
        prev = p;
    }
    let k = done.expect("never eased in");
    eprintln!("eased in after {k} ticks");
    assert!(k > 10, "eased in {k} ticks: a snap");
    // From there the pad drives the left arm and the right one mirrors it.
    for _ in 0..30 {
        let (c, _) = op.tick();
        let p = ee_robot(&cfg, &c);
        assert!(pose_distance(&p[1], &mirror(&mounts, &p[0])).0 < 1e-3);
    }
    assert!(pose_distance(&ee_robot(&cfg, &op.tick().0)[0], &prev[0]).0 > 0.02);
}

#[test]
fn at_a_joint_limit_buffer_both_arms_hold() {
    let arm = ArmModel::vx300s();
    // The left wrist_rotate starts 0.02 rad inside its buffered upper limit (the EE point does not
    // move with it); rolling the pair drives it into the buffer. The right arm is far from every limit.
    let mut left = HOME;
    left[5] = arm.limits.buffered_upper(5) - 0.02;
    let mut op = Op::new(left, HOME);
    op.full_speed();
    op.act(CoreAction::Coupling(Coupling::Rigid));
    op.stick(Axis::RightX, -1.0);
    let mut said = Vec::new();
    let mut held_from = None;
    let mut right_then = None;
    for k in 0..100 {
        let (c, s) = op.tick();
        said.extend(texts(&c));
        for i in 0..2 {
            assert!(within_buffered(&c.arms[i].q));
        }
        if s.coupling.holding && held_from.is_none() {
            held_from = Some(k);
            right_then = Some(c.arms[1].q);
        }
        if let Some(q) = right_then {
            assert_eq!(c.arms[1].q, q, "tick {k}: the right arm moved on");
            assert!(s.coupling.holding);
        }
    }
    assert!(held_from.is_some_and(|k| k > 0), "{held_from:?} {said:?}");
    let n = said
        .iter()
        .filter(|t| t.starts_with("Rigid: LEFT arm IK failed or hit a joint limit buffer"))
        .count();
    assert!((1..=3).contains(&n), "{said:?}");
    // Rolling back is free again.
    op.stick(Axis::RightX, 1.0);
    let (c, s) = op.tick();
    assert!(!s.coupling.holding, "{:?}", texts(&c));
}

#[test]
fn when_one_arm_is_blocked_both_hold() {
    let cfg = TeleopConfig::default();
    let mut op = Op::new(HOME, HOME);
    op.full_speed();
    op.fb.q_meas = [Some(HOME), Some(HOME)];
    op.act(CoreAction::Coupling(Coupling::Rigid));
    op.stick(Axis::LeftY, 1.0);
    let mut said = Vec::new();
    let mut blocked_at = None;
    for k in 0..150 {
        let before = op.st.commanded_q();
        let (c, s) = op.tick();
        said.extend(texts(&c));
        // The left arm is held in place (blocked); the right one follows its command.
        op.fb.q_meas = [Some(HOME), Some(c.arms[1].q)];
        if s.arms[0].blocked && blocked_at.is_none() {
            blocked_at = Some(k);
        }
        if blocked_at.is_some() {
            // From the block on, the right arm never moves on without the left.
            assert!(s.coupling.holding, "tick {k}");
            assert_eq!(c.arms[1].q, before[1], "tick {k}: the right arm moved on");
        }
        let lead = (0..6)
            .map(|j| (c.arms[0].q[j] - HOME[j]).abs())
            .fold(0.0, f64::max);
        assert!(lead <= cfg.safety.max_lead_rad + 1e-9);
    }
    assert!(blocked_at.is_some(), "{said:?}");
    assert!(
        said.iter()
            .any(|t| t == "Rigid: LEFT arm blocked: both arms hold"),
        "{said:?}"
    );
}

#[test]
fn the_collision_guard_holds_both_mirrored_arms() {
    let cfg = TeleopConfig::default();
    let min = cfg.collision.min_clearance;
    let mut op = Op::new(HOME, HOME);
    op.full_speed();
    op.act(CoreAction::Coupling(Coupling::Mirror));
    // The left arm moves right (−y), the right one mirrors it (+y): they meet in the middle.
    op.stick(Axis::LeftX, -1.0);
    let mut said = Vec::new();
    let mut closest = f64::INFINITY;
    let mut frozen_at = None;
    for k in 0..400 {
        let before = op.st.commanded_q();
        let (c, s) = op.tick();
        said.extend(texts(&c));
        closest = closest.min(s.arm_distance);
        assert!(
            s.arm_distance >= min - 1e-9,
            "tick {k}: {} m apart",
            s.arm_distance
        );
        if s.coupling.holding {
            frozen_at.get_or_insert(k);
            assert_eq!(op.st.commanded_q(), before, "tick {k}: an arm moved on");
        }
    }
    assert!(
        frozen_at.is_some() && closest < min + 0.01,
        "closest {closest} {said:?}"
    );
    assert!(
        said.iter()
            .any(|t| t == "Arms too close: both arms holding"),
        "{said:?}"
    );
    // Still mirrored, and moving apart is free.
    let (c, _) = op.tick();
    let p = ee_robot(&cfg, &c);
    assert!(pose_distance(&p[1], &mirror(&cfg.mounts.both(), &p[0])).0 < 1e-3);
    op.stick(Axis::LeftX, 1.0);
    let (_, s) = op.tick();
    assert!(!s.coupling.holding);
}

#[test]
fn stop_and_stale_input_hold_both_and_the_coupling_stays() {
    let mut op = Op::new(HOME, HOME);
    op.act(CoreAction::Coupling(Coupling::Rigid));
    op.stick(Axis::LeftY, 1.0);
    op.tick();
    op.stale = true;
    let q = op.st.commanded_q();
    for _ in 0..10 {
        let (_, s) = op.tick();
        assert!(s.input_stale && s.coupling.mode == Coupling::Rigid);
        assert_eq!(op.st.commanded_q(), q);
    }
    op.stale = false;
    op.act(CoreAction::Stop);
    let q = op.st.commanded_q();
    for _ in 0..10 {
        let (_, s) = op.tick();
        assert!(s.stop);
        assert_eq!(op.st.commanded_q(), q);
    }
    op.act(CoreAction::Resume);
    // A stick held through the resume drives nothing until let go; then it drives the pair.
    op.stick(Axis::LeftY, 0.0);
    op.tick();
    op.stick(Axis::LeftY, 1.0);
    op.tick();
    let (_, s) = op.tick();
    assert!(!s.coupling.holding && op.st.commanded_q() != q);
}

#[test]
fn coupling_is_chosen_by_action_and_pad_and_refused_where_it_would_break() {
    let mut op = Op::new(HOME, HOME);
    let (_, s) = op.tick();
    assert_eq!(s.coupling.mode, Coupling::None);
    // L1 + R1 held (the "both" chord), then D-pad right: the next coupling.
    op.pad.buttons.set(Button::L1, true);
    op.tick();
    op.pad.buttons.set(Button::R1, true);
    op.tick();
    op.pad.buttons.set(Button::DpadRight, true);
    let (_, s) = op.tick();
    assert_eq!(s.coupling.mode, Coupling::Rigid);
    assert_eq!(s.selected, ArmSelection::Both);
    op.pad.buttons.set(Button::DpadRight, false);
    op.tick();
    op.pad.buttons.set(Button::DpadRight, true);
    let (_, s) = op.tick();
    assert_eq!(s.coupling.mode, Coupling::Mirror);
    // D-pad right alone does nothing.
    op.pad = PadState::default();
    op.tick();
    op.pad.buttons.set(Button::DpadRight, true);
    let (_, s) = op.tick();
    assert_eq!(s.coupling.mode, Coupling::Mirror);
    op.pad = PadState::default();
    let (_, s) = op.act(CoreAction::CouplingNext);
    assert_eq!(s.coupling.mode, Coupling::None);
    // Home and sleep are refused while coupled (each arm on its own path would break the grip).
    op.act(CoreAction::Coupling(Coupling::Rigid));
    let (c, _) = op.act(CoreAction::Home(ArmSelection::Both));
    assert!(
        texts(&c)
            .iter()
            .any(|t| t.starts_with("Home refused while coupled (rigid)")),
        "{:?}",
        texts(&c)
    );
    let (c, _) = op.act(CoreAction::Sleep(ArmSelection::Both));
    assert!(texts(&c)
        .iter()
        .any(|t| t.starts_with("Sleep refused while coupled")));
    // Asleep arms cannot be coupled.
    op.act(CoreAction::Coupling(Coupling::None));
    op.act(CoreAction::Sleep(ArmSelection::Both));
    for _ in 0..400 {
        op.tick();
    }
    let (c, s) = op.act(CoreAction::Coupling(Coupling::Mirror));
    assert_eq!(s.coupling.mode, Coupling::None);
    assert!(
        texts(&c)
            .iter()
            .any(|t| t.contains("refused: the left arm is asleep")),
        "{:?}",
        texts(&c)
    );
    // Scripts name it as data: {"action":"coupling","arg":"mirror"}.
    let a: CoreAction = serde_json::from_str(r#"{"action":"coupling","arg":"mirror"}"#).unwrap();
    assert_eq!(a, CoreAction::Coupling(Coupling::Mirror));
    let a: CoreAction = serde_json::from_str(r#"{"action":"coupling_next"}"#).unwrap();
    assert_eq!(a, CoreAction::CouplingNext);
}

// ---------------------------------------------------------------- random sessions

#[derive(Debug, Clone)]
struct Seg {
    axes: [f64; 4],
    r2: bool,
    ticks: usize,
    blocked: bool,
    stale: bool,
    mode: Coupling,
}

fn seg() -> impl Strategy<Value = Seg> {
    let axis = prop_oneof![4 => Just(0.0), 2 => Just(1.0), 2 => Just(-1.0), 6 => -1.0f64..1.0];
    let mode = prop_oneof![
        6 => Just(Coupling::Rigid),
        3 => Just(Coupling::Mirror),
        1 => Just(Coupling::None)
    ];
    (
        [axis.clone(), axis.clone(), axis.clone(), axis],
        proptest::bool::weighted(0.3),
        1usize..50,
        proptest::bool::weighted(0.1),
        proptest::bool::weighted(0.05),
        mode,
    )
        .prop_map(|(axes, r2, ticks, blocked, stale, mode)| Seg {
            axes,
            r2,
            ticks,
            blocked,
            stale,
            mode,
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    /// Over random coupled sessions (mode changes, rotations, walls, blocked arms, stale input):
    /// no command leaves the buffered limits or steps faster than the velocity limit; while rigid
    /// the relative pose is kept (re-anchored only when a block backs an arm off); while mirrored
    /// and eased in, the right arm is the mirror image of the left; on a held tick neither moves.
    #[test]
    fn coupled_sessions_keep_the_limits_and_the_coupling(segs in proptest::collection::vec(seg(), 20..40)) {
        let cfg = TeleopConfig::default();
        let arm = ArmModel::vx300s();
        let mounts = cfg.mounts.both();
        let mut st = TeleopState::new(cfg.clone(), arm.clone(), [HOME, HOME], [1.0; 2], 0.0).unwrap();
        let mut now = 0.0;
        let mut meas = [HOME, HOME];
        let mut rel: Option<Matrix4<f64>> = None;
        let mut prev_q = [HOME, HOME];
        for s in &segs {
            let mut actions = vec![CoreAction::Coupling(s.mode), CoreAction::SpeedUp];
            for k in 0..s.ticks {
                now += 0.02;
                let mut pad = PadState { axes: s.axes, buttons: ButtonSet::default() };
                pad.buttons.set(Button::R2, s.r2);
                let input = InputSnapshot {
                    pad,
                    stamp: Some(if s.stale { now - 0.3 } else { now }),
                    actions: std::mem::take(&mut actions),
                    tracker: None,
                };
                let fb = Feedback { q_meas: [Some(meas[0]), Some(meas[1])], ..Feedback::default() };
                let (c, status) = step(&mut st, &input, &fb, now);
                let reseeded = c.messages.iter().any(|m| m.text.contains("left the command") || m.text.contains("blocked"));
                for i in 0..2 {
                    prop_assert!(within_buffered(&c.arms[i].q), "arm {} {:?}", i, c.arms[i].q);
                    for j in 0..6 {
                        let from_meas = (c.arms[i].q[j] - meas[i][j]).abs();
                        let dq = (c.arms[i].q[j] - prev_q[i][j]).abs().min(from_meas);
                        prop_assert!(dq <= arm.limits.velocity[j] * cfg.dt() + 1e-12);
                    }
                }
                if status.coupling.holding && !reseeded {
                    prop_assert_eq!([c.arms[0].q, c.arms[1].q], prev_q, "a held tick moved");
                }
                let p = ee_robot(&cfg, &c);
                match status.coupling.mode {
                    Coupling::Rigid if !reseeded && !status.arms.iter().any(|a| a.blocked) => {
                        let r = relative(&p);
                        let r0 = *rel.get_or_insert(r);
                        let (dp, dr) = pose_distance(&r, &r0);
                        prop_assert!(dp < 2e-3 && dr < 0.02, "tick {}: drift {} m {} rad", k, dp, dr);
                    }
                    Coupling::Mirror if !status.coupling.easing && !reseeded => {
                        rel = None;
                        let (dp, dr) = pose_distance(&p[1], &mirror(&mounts, &p[0]));
                        prop_assert!(dp < 2e-3 && dr < 0.02, "mirror off by {} m {} rad", dp, dr);
                    }
                    _ => rel = None,
                }
                prev_q = [c.arms[0].q, c.arms[1].q];
                for i in 0..2 {
                    // The left arm is held in place in blocked segments; otherwise both follow.
                    if !(s.blocked && i == 0) {
                        meas[i] = c.arms[i].q;
                    }
                }
            }
        }
    }
}

// ---------------------------------------------------------------- through the binary

#[test]
fn a_headless_mirror_session_mirrors_the_commanded_joints() {
    use super::headless::run_script;
    use crate::support::Script;
    let cfg = TeleopConfig::default();
    let mounts = cfg.mounts.both();
    let arm = ArmModel::vx300s();
    let r = run_script(
        &Script::new()
            .raw(r#"{"t":0.1,"action":"coupling","arg":"mirror"}"#)
            .tap(0.2, "dpad_up", 0.05)
            .tap(0.3, "dpad_up", 0.05)
            .axis(0.5, "left_y", 0.8)
            .axis(1.5, "left_y", 0.0)
            .axis(1.5, "left_x", -0.6)
            .axis(2.5, "left_x", 0.0)
            .axis(2.5, "right_x", 0.7)
            .press(3.0, "r2")
            .axis(3.0, "left_x", 0.5)
            .axis(3.8, "left_x", 0.0)
            .axis(3.8, "right_x", 0.0)
            .release(3.8, "r2")
            .raw(r#"{"t":4.0,"action":"coupling","arg":"rigid"}"#)
            .end(4.2),
        &[],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let q = |v: &serde_json::Value, side: &str| -> Vector6<f64> {
        let a: Vec<f64> = v["arms"][side]["q"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        Vector6::from_column_slice(&a)
    };
    let mut mirrored = 0;
    let mut worst: f64 = 0.0;
    for v in &r.ticks {
        let t = v["t"].as_f64().unwrap();
        let c = v["coupling"].as_str().unwrap();
        let want = if t < 0.1 - 1e-9 {
            "none"
        } else if t < 4.0 - 1e-9 {
            "mirror"
        } else {
            "rigid"
        };
        assert_eq!(c, want, "t {t}");
        if c == "mirror" {
            let l = to_robot(&mounts[0], &arm.fk(&q(v, "left")));
            let rr = to_robot(&mounts[1], &arm.fk(&q(v, "right")));
            let (dp, dr) = pose_distance(&rr, &mirror(&mounts, &l));
            worst = worst.max(dp);
            assert!(
                dp < 1e-3 && dr < 5e-3,
                "t {t}: {dp} m {dr} rad off the mirror"
            );
            mirrored += 1;
        }
    }
    assert!(mirrored > 150, "{mirrored}");
    let first = &r.ticks[0];
    let last = r.ticks.last().unwrap();
    let moved = (q(last, "right") - q(first, "right")).amax();
    assert!(moved > 0.1, "the right arm hardly moved: {moved}");
    assert!(
        r.messages
            .iter()
            .any(|(_, m)| m.starts_with("Coupling mirror")),
        "{:?}",
        r.messages
    );
    eprintln!("headless mirror: worst {:.3} um", worst * 1e6);
}
