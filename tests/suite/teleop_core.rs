//! The teleop core driven with plain values: property tests over long random input sequences (joint
//! limits, joint velocity, workspace box, base acceleration, deadman) and scenario tests for each safety
//! rule of SPEC §2 (walls and message throttling, per-arm fallback, staleness, chord, speed gain, angle
//! wrap, home refused while recording, PS hold).

// Index loops over joints read like the math they check.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, Vector3, Vector6};
use proptest::prelude::*;
use untether::kinematics::ArmModel;
use untether::teleop::{
    step, ArmSelection, Axis, Button, ButtonSet, Commands, CoreAction, Effect, Feedback, IkStatus,
    InputSnapshot, PadState, Side, TeleopConfig, TeleopState, TeleopStatus,
};

const HOME: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];

/// A scripted operator: keeps the clock, stamps the pad fresh unless told otherwise.
struct Op {
    st: TeleopState,
    now: f64,
    dt: f64,
    fb: Feedback,
    pad: PadState,
    stale: bool,
    no_stamp: bool,
    actions: Vec<CoreAction>,
}

impl Op {
    fn new(ql: [f64; 6], qr: [f64; 6]) -> Op {
        Op::with_cfg(TeleopConfig::default(), ql, qr)
    }
    fn with_cfg(cfg: TeleopConfig, ql: [f64; 6], qr: [f64; 6]) -> Op {
        let st = TeleopState::new(cfg, ArmModel::vx300s(), [ql, qr], [1.0, 1.0], 100.0).unwrap();
        Op {
            st,
            now: 100.0,
            dt: 0.02,
            fb: Feedback::default(),
            pad: PadState::default(),
            stale: false,
            no_stamp: false,
            actions: Vec::new(),
        }
    }
    fn home() -> Op {
        Op::new(HOME, HOME)
    }
    fn axis(&mut self, a: Axis, v: f64) -> &mut Self {
        self.pad.axes[a.index()] = v;
        self
    }
    fn press(&mut self, b: Button) -> &mut Self {
        self.pad.buttons.set(b, true);
        self
    }
    fn release(&mut self, b: Button) -> &mut Self {
        self.pad.buttons.set(b, false);
        self
    }
    fn clear(&mut self) -> &mut Self {
        self.pad = PadState::default();
        self
    }
    fn tick(&mut self) -> (Commands, TeleopStatus) {
        self.now += self.dt;
        let input = InputSnapshot {
            pad: self.pad,
            stamp: if self.no_stamp {
                None
            } else if self.stale {
                Some(self.now - 0.2)
            } else {
                Some(self.now)
            },
            actions: std::mem::take(&mut self.actions),
            tracker: None,
        };
        step(&mut self.st, &input, &self.fb, self.now)
    }
    /// Runs n ticks, returning every message text and the last output.
    fn run(&mut self, n: usize) -> (Vec<String>, Commands, TeleopStatus) {
        let mut texts = Vec::new();
        let mut last = None;
        for _ in 0..n {
            let (c, s) = self.tick();
            texts.extend(c.messages.iter().map(|m| m.text.clone()));
            last = Some((c, s));
        }
        let (c, s) = last.unwrap();
        (texts, c, s)
    }
    /// One tick with the button pressed, one with it released.
    fn tap(&mut self, b: Button) -> Commands {
        self.press(b);
        let (c, _) = self.tick();
        self.release(b);
        self.tick();
        c
    }
}

fn count(texts: &[String], needle: &str) -> usize {
    texts.iter().filter(|t| t.contains(needle)).count()
}

fn rot_of(t: &[[f64; 4]; 4]) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| t[r][c])
}

fn pos_of(t: &[[f64; 4]; 4]) -> Vector3<f64> {
    Vector3::new(t[0][3], t[1][3], t[2][3])
}

// ---------------------------------------------------------------- scenarios

/// A stick held for some ticks (with or without R2) to get into position before a wall test.
type PreMove = (Axis, f64, bool, usize);

fn pre_move(op: &mut Op, moves: &[PreMove]) {
    for &(axis, v, r2, n) in moves {
        op.clear();
        if r2 {
            op.press(Button::R2);
        }
        op.axis(axis, v);
        op.run(n);
    }
    // Sticks let go before the next move (a stick held across an R2 change stays latched, A6).
    op.clear().tick();
}

#[test]
fn each_wall_stops_the_target_with_a_throttled_message() {
    let cfg = TeleopConfig::default();
    let w = cfg.workspace;
    // (wall, moves to get near it, stick pushing into it, coordinate, wall value (NaN: the z floor))
    type Case = (&'static str, Vec<PreMove>, (Axis, f64), usize, f64);
    let cases: Vec<Case> = vec![
        ("x_max", vec![], (Axis::LeftY, 1.0), 0, w.x_max),
        (
            "x_min",
            vec![
                (Axis::RightY, 1.0, false, 140),
                (Axis::LeftY, -1.0, true, 100),
            ],
            (Axis::LeftY, -1.0),
            0,
            w.x_min,
        ),
        ("y_max", vec![], (Axis::LeftX, 1.0), 1, w.y_max),
        ("y_min", vec![], (Axis::LeftX, -1.0), 1, w.y_min),
        ("z_max", vec![], (Axis::RightY, 1.0), 2, w.z_max),
        (
            "z_floor",
            vec![(Axis::LeftY, 1.0, false, 200), (Axis::LeftY, 1.0, true, 80)],
            (Axis::RightY, -1.0),
            2,
            f64::NAN,
        ),
    ];
    // The arms far apart: this test is about the box, not the collision guard.
    let mut apart = cfg.clone();
    apart.mounts.left.xyz[1] = 1.5;
    apart.mounts.right.xyz[1] = -1.5;
    for (name, moves, (axis, defl), k, wall) in cases {
        let mut op = Op::with_cfg(apart.clone(), HOME, HOME);
        op.actions.push(CoreAction::SelectArm(ArmSelection::Right));
        pre_move(&mut op, &moves);
        op.axis(axis, defl);
        let mut before = Vec::new();
        for i in 0.. {
            let (c, s) = op.tick();
            assert!(
                s.arms[1].ik == IkStatus::Ok || s.arms[1].ik == IkStatus::Hold,
                "{name}: IK {:?} on the way to the wall at tick {i}: {:?}",
                s.arms[1].ik,
                c.messages
            );
            before.extend(c.messages.iter().map(|m| m.text.clone()));
            if s.arms[1].at_wall {
                break;
            }
            assert!(i < 2000, "{name}: never reached the wall");
        }
        // 120 more ticks of sustained contact.
        let (during, _, s) = op.run(120);
        let p = s.arms[1].target;
        let want = if wall.is_nan() { w.z_floor(p[0]) } else { wall };
        assert!((p[k] - want).abs() < 1e-12, "{name}: target {p:?}");
        assert!(
            s.arms[1].workspace_margin[k].abs() < 1e-12,
            "{name}: margin {:?}",
            s.arms[1].workspace_margin
        );
        assert!(s.arms[1].at_wall && s.arms[1].ik == IkStatus::Hold);
        // The EE (FK of the command) is at the wall within the IK tolerance, and stays there.
        assert!(
            (s.arms[1].ee_cmd[k] - want).abs() < cfg.ik.ev,
            "{name}: ee {:?}",
            s.arms[1].ee_cmd
        );
        // First hit on the tick the wall is touched, then once per 50 ticks of sustained contact
        // (contact ticks 50 and 100 of the 120 that follow).
        assert_eq!(count(&before, "RIGHT arm hit workspace limit"), 1, "{name}");
        assert_eq!(
            count(&during, "RIGHT arm hit workspace limit"),
            2,
            "{name}: {during:?}"
        );
        assert_eq!(
            count(&during, "LEFT arm"),
            0,
            "{name}: left arm is unselected"
        );
        assert_eq!(s.arms[0].q, HOME, "{name}: the unselected arm holds");
        // Letting go ends the contact; pushing again is a new first hit.
        op.clear().tick();
        op.axis(axis, defl);
        let (c, s) = op.tick();
        assert!(s.arms[1].at_wall);
        assert_eq!(c.messages.len(), 1, "{name}");
    }
}

#[test]
fn retracting_along_the_floor_pushes_the_target_up() {
    let w = TeleopConfig::default().workspace;
    let mut op = Op::home();
    pre_move(
        &mut op,
        &[
            (Axis::LeftY, 1.0, false, 200),
            (Axis::LeftY, 1.0, true, 80),
            (Axis::RightY, -1.0, false, 300),
        ],
    );
    let p0 = op.tick().1.arms[0].target;
    assert!(
        (p0[2] - w.z_floor(p0[0])).abs() < 1e-12,
        "on the floor: {p0:?}"
    );
    // Back (−x) while still pushing down: the floor rises under the target.
    op.axis(Axis::LeftY, -1.0).axis(Axis::RightY, -1.0);
    for _ in 0..100 {
        let (_, s) = op.tick();
        let p = s.arms[0].target;
        assert_eq!(s.arms[0].ik, IkStatus::Ok);
        assert!((p[2] - w.z_floor(p[0])).abs() < 1e-12 && s.arms[0].at_wall);
    }
    let p1 = op.tick().1.arms[0].target;
    // The diagonal is gated to full-stick speed (D1): 0.05 m/s × 0.707 for 2 s in x.
    assert!(
        p1[0] < p0[0] - 0.065 && p1[2] > p0[2] + 0.03,
        "{p0:?} -> {p1:?}"
    );
}

#[test]
fn unreachable_orientation_falls_back_on_that_arm_only() {
    // Right wrist_rotate starts 0.2 rad short of its buffered limit: rolling runs it out of range.
    let mut right = HOME;
    right[5] = 2.6;
    let mut op = Op::new(HOME, right);
    assert_eq!(op.st.selected(), ArmSelection::Both);
    op.axis(Axis::RightX, -1.0); // roll
    let q_left0 = op.st.commanded_q()[0];
    let q_right_start = op.st.commanded_q()[1];
    let mut texts = Vec::new();
    let mut right_fallback_ticks = 0;
    let mut right_max_fails = 0;
    for _ in 0..150 {
        let (c, s) = op.tick();
        texts.extend(c.messages.iter().map(|m| m.text.clone()));
        assert!(!s.arms[0].fallback_active, "left must not fall back");
        assert_eq!(s.arms[0].consecutive_fails, 0, "left counter is its own");
        assert_eq!(s.arms[0].ik, IkStatus::Ok, "left keeps solving");
        if s.arms[1].fallback_active {
            right_fallback_ticks += 1;
            assert_eq!(s.arms[1].ik, IkStatus::Fallback);
        }
        right_max_fails = right_max_fails.max(s.arms[1].consecutive_fails);
        // Never past the buffered limit of wrist_rotate (π − 1e-5 − 20°).
        assert!(s.arms[1].q[5] < 2.7925);
    }
    let q_left = op.st.commanded_q()[0];
    // Left rolled ~150 ticks × 0.25 rad/s × 0.02 s = 0.75 rad about its tool axis.
    assert!(
        (q_left[5] - q_left0[5]).abs() > 0.6,
        "left arm kept rolling: {q_left:?}"
    );
    assert!(right_fallback_ticks > 100, "{right_fallback_ticks}");
    assert!(right_max_fails >= 5);
    assert_eq!(
        count(
            &texts,
            "IK solution exceeds wrist_rotate joint limit (right arm)"
        ),
        1
    );
    assert_eq!(
        count(
            &texts,
            "IK fallback: right arm moving back toward reachable zone"
        ),
        1
    );
    assert_eq!(count(&texts, "left arm"), 0, "{texts:?}");
    // Periodic status during sustained failure (every 50 ticks), not every tick.
    let periodic = count(&texts, "RIGHT arm: IK failing");
    assert!((2..=3).contains(&periodic), "{texts:?}");
    assert!(q_right_start[5] < op.st.commanded_q()[1][5]);
    // Letting go: the target is pulled back into reach and the arm recovers.
    op.clear();
    let (texts, _, s) = op.run(20);
    assert!(!s.arms[1].fallback_active && s.arms[1].consecutive_fails == 0);
    assert_eq!(count(&texts, "RIGHT arm back in reachable zone"), 1);
}

#[test]
fn stale_or_missing_input_and_stale_robot_stop_everything() {
    for how in ["old", "none", "robot"] {
        let mut op = Op::home();
        op.axis(Axis::LeftY, 1.0)
            .axis(Axis::RightY, 1.0)
            .press(Button::L2);
        let (_, _, s) = op.run(30);
        assert!(s.base.v > 0.0);
        let q_before = op.st.commanded_q();
        let target_before = op.st.target(Side::Left);
        // The pad keeps claiming full deflection, but the data is stale.
        let (c, s) = match how {
            "old" => {
                op.stale = true;
                op.tick()
            }
            "none" => {
                op.no_stamp = true;
                op.tick()
            }
            _ => {
                op.fb.robot_stale = true;
                op.tick()
            }
        };
        assert_eq!(c.base.v, 0.0, "{how}");
        assert_eq!(c.base.w, 0.0, "{how}");
        assert!(!s.base.deadman);
        if how == "robot" {
            assert!(s.robot_stale && !s.input_stale);
        } else {
            assert!(s.input_stale && !s.robot_stale);
        }
        assert!(c.messages.iter().any(|m| m.text.contains("stale")), "{how}");
        // Arms hold on the same tick: no more motion toward the next target.
        let q_now = [c.arms[0].q, c.arms[1].q];
        for (a, b) in q_now.iter().zip(q_before.iter()) {
            assert_eq!(a, b, "{how}");
        }
        let (texts, c, s) = op.run(50);
        assert_eq!(op.st.target(Side::Left), target_before, "{how}");
        assert_eq!(c.arms[0].q, q_before[0]);
        assert_eq!(s.arms[0].ik, IkStatus::Hold);
        assert!(texts.is_empty(), "no flood while stale: {texts:?}");
    }
}

#[test]
fn buttons_held_across_an_outage_do_not_fire() {
    let mut op = Op::home();
    op.stale = true;
    op.press(Button::Circle).press(Button::L1);
    let (c, _) = op.tick();
    assert!(c.effects.is_empty());
    op.stale = false;
    let (c, s) = op.tick();
    assert!(c.effects.is_empty(), "a held Circle is not a press");
    assert_eq!(s.selected, ArmSelection::Both);
    assert!(!s.recording);
    // A real press after the outage works.
    op.release(Button::Circle).tick();
    let c = op.tap(Button::Circle);
    assert_eq!(c.effects, vec![Effect::StartEpisode]);
}

#[test]
fn l1_r1_chord_does_not_depend_on_release_order() {
    for first_release in [Button::L1, Button::R1] {
        for first_press in [Button::L1, Button::R1] {
            let mut op = Op::home();
            op.actions.push(CoreAction::SelectArm(ArmSelection::Left));
            op.tick();
            let second = if first_press == Button::L1 {
                Button::R1
            } else {
                Button::L1
            };
            op.press(first_press).tick();
            op.press(second);
            assert_eq!(op.tick().1.selected, ArmSelection::Both);
            op.release(first_release);
            assert_eq!(op.tick().1.selected, ArmSelection::Both);
            op.clear();
            assert_eq!(op.tick().1.selected, ArmSelection::Both);
            op.run(5);
            assert_eq!(op.st.selected(), ArmSelection::Both);
        }
    }
    let mut op = Op::home();
    op.tap(Button::L1);
    assert_eq!(op.st.selected(), ArmSelection::Left);
    op.tap(Button::R1);
    assert_eq!(op.st.selected(), ArmSelection::Right);
    // Same-tick chord.
    op.press(Button::L1).press(Button::R1).tick();
    assert_eq!(op.st.selected(), ArmSelection::Both);
}

#[test]
fn unselected_arm_holds_while_the_selected_one_moves() {
    let mut op = Op::home();
    op.tap(Button::R1);
    op.axis(Axis::LeftY, 1.0)
        .press(Button::Triangle)
        .press(Button::DpadUp);
    let (_, c, s) = op.run(50);
    assert_eq!(c.arms[0].q, HOME);
    assert_eq!(c.arms[0].gripper, 1.0);
    assert!(!s.arms[0].selected && s.arms[1].selected);
    assert!(s.arms[1].target[0] > 0.3);
    assert_eq!(c.arms[1].gripper, 1.6214, "opened to the limit and clamped");
}

#[test]
fn speed_gain_steps_and_clamps_at_10_and_100_percent() {
    let mut op = Op::home();
    assert_eq!(op.st.speed(), 0.5);
    for _ in 0..8 {
        op.tap(Button::DpadUp);
    }
    assert_eq!(op.st.speed(), 1.0);
    // Holding is one press, not one per tick.
    op.press(Button::DpadDown);
    op.run(30);
    assert_eq!(op.st.speed(), 0.9);
    op.clear().tick();
    for _ in 0..15 {
        op.actions.push(CoreAction::SpeedDown);
    }
    op.tick();
    assert_eq!(op.st.speed(), 0.1);
    op.actions.push(CoreAction::SpeedUp);
    assert!((op.tick().1.speed - 0.2).abs() < 1e-12);
    // The gain scales the stick: 0.2 × 0.1 m/s × 0.02 s per tick at full deflection.
    let x0 = op.tick().1.arms[0].target[0];
    op.axis(Axis::LeftY, 1.0);
    let x1 = op.tick().1.arms[0].target[0];
    assert!(((x1 - x0) - 0.2 * 0.1 * 0.02).abs() < 1e-12, "{}", x1 - x0);
}

#[test]
fn one_rescaled_deadzone() {
    use untether::teleop::deadzone;
    assert_eq!(deadzone(0.149, 0.15), 0.0);
    assert_eq!(deadzone(1.0, 0.15), 1.0);
    assert!((deadzone(-0.575, 0.15) + 0.5).abs() < 1e-12);
    assert_eq!(deadzone(f64::NAN, 0.15), 0.0);
    assert_eq!(deadzone(3.0, 0.15), 1.0);
}

#[test]
fn rolling_across_pi_never_jumps() {
    // Tool roll starts near +3.0 rad; rolling on crosses the ±π seam of the displayed angle.
    let start = [0.0, -0.96, 1.16, 1.6, 0.6, 1.4];
    let mut op = Op::new(start, start);
    op.axis(Axis::RightX, -1.0).press(Button::DpadUp).tick();
    op.release(Button::DpadUp);
    let mut prev = op.tick().1;
    let mut crossed = false;
    for _ in 0..60 {
        let (_, s) = op.tick();
        for i in 0..2 {
            assert_eq!(s.arms[i].ik, IkStatus::Ok);
            let dq = (0..6)
                .map(|j| (s.arms[i].q[j] - prev.arms[i].q[j]).abs())
                .fold(0.0, f64::max);
            assert!(dq < 0.02, "joint step {dq}");
        }
        if prev.arms[0].target_rpy[0] > 3.0 && s.arms[0].target_rpy[0] < -3.0 {
            crossed = true;
        }
        prev = s;
    }
    assert!(crossed, "the displayed roll wrapped");
}

#[test]
fn pitching_through_vertical_keeps_turning_the_same_way() {
    let mut op = Op::home();
    op.tap(Button::L1);
    op.press(Button::DpadUp).tick();
    op.release(Button::DpadUp);
    op.press(Button::R2).axis(Axis::LeftY, 1.0);
    let step_angle = 0.6 * 0.5 * 0.02;
    let mut r_prev = rot_of(&op.st.target(Side::Left));
    let mut total = 0.0;
    for _ in 0..300 {
        let (_, s) = op.tick();
        if s.arms[0].ik != IkStatus::Ok {
            break;
        }
        let r = rot_of(&op.st.target(Side::Left));
        // Each tick is a pure rotation about the tool y axis by +gain·0.5 rad/s·dt: no flips.
        let rel = r_prev.transpose() * r;
        let expect = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), step_angle);
        assert!((rel - expect.matrix()).norm() < 1e-9);
        total += step_angle;
        r_prev = r;
    }
    // From pitch −0.1 (slightly up) through straight down (+π/2) and beyond.
    assert!(total > 1.8, "pitched {total} rad");
    let x_axis = r_prev.column(0);
    assert!(x_axis[2] < -0.9 || x_axis[0] < 0.0, "{x_axis:?}");
}

#[test]
fn home_is_refused_while_recording_and_smooth_otherwise() {
    let start = [0.3, -0.5, 0.6, 0.2, 0.4, -0.5];
    let mut op = Op::new(start, start);
    assert_eq!(op.tap(Button::Circle).effects, vec![Effect::StartEpisode]);
    let c = op.tap(Button::Options);
    assert!(c
        .messages
        .iter()
        .any(|m| m.text.contains("Home refused while recording")));
    op.actions.push(CoreAction::Home(ArmSelection::Both));
    let (c, s) = op.tick();
    assert!(c.messages.iter().any(|m| m.text.contains("refused")));
    assert!(s.arms.iter().all(|a| a.ik != IkStatus::Homing));
    assert_eq!(c.arms[0].q, start);
    assert_eq!(op.tap(Button::Circle).effects, vec![Effect::StopEpisode]);

    // Now Options homes the selected arm(s) (both by default), as a smooth joint-space move.
    op.press(Button::Options);
    let mut prev = op.st.commanded_q();
    let mut ticks = 0;
    let vmax = std::f64::consts::PI * 0.02;
    loop {
        let (c, s) = op.tick();
        op.release(Button::Options);
        ticks += 1;
        for i in 0..2 {
            for j in 0..6 {
                assert!((c.arms[i].q[j] - prev[i][j]).abs() <= vmax + 1e-12);
            }
        }
        prev = [c.arms[0].q, c.arms[1].q];
        if s.arms[0].ik != IkStatus::Homing {
            assert!(c.messages.iter().any(|m| m.text == "LEFT arm reached home"));
            break;
        }
        assert!(ticks < 1000);
    }
    assert!((195..=205).contains(&ticks), "took {ticks} ticks for ~4 s");
    assert_eq!(op.st.commanded_q(), [HOME, HOME]);
    let fk = ArmModel::vx300s().fk(&Vector6::from_column_slice(&HOME));
    let t = op.st.target(Side::Right);
    assert!((pos_of(&t) - Vector3::new(fk[(0, 3)], fk[(1, 3)], fk[(2, 3)])).norm() < 1e-15);
    // Teleop resumes from there.
    op.axis(Axis::LeftY, 1.0);
    let (_, _, s) = op.run(5);
    assert_eq!(s.arms[1].ik, IkStatus::Ok);
}

#[test]
fn share_homes_both_and_sleep_goes_outside_the_box() {
    let mut op = Op::home();
    op.tap(Button::L1);
    op.actions.push(CoreAction::Sleep(ArmSelection::Both));
    let (_, _, s) = op.run(260);
    assert!(s.arms.iter().all(|a| a.ik == IkStatus::Hold));
    let sleep = ArmModel::vx300s().poses.sleep;
    assert_eq!(op.st.commanded_q(), [sleep, sleep]);
    // Asleep, the EE is behind x_min: the sticks do nothing at all (no IK toward a target the box
    // keeps out of reach: UX S1), and one message says Home first.
    let x0 = op.st.target(Side::Left)[0][3];
    assert!(x0 < TeleopConfig::default().workspace.x_min);
    assert!(s.arms.iter().all(|a| a.asleep));
    for dir in [-1.0, 1.0] {
        op.axis(Axis::LeftY, dir);
        let (texts, _, s) = op.run(20);
        assert_eq!(op.st.target(Side::Left)[0][3], x0);
        assert_eq!(op.st.commanded_q(), [sleep, sleep]);
        assert!(s
            .arms
            .iter()
            .all(|a| !a.fallback_active && a.ik == IkStatus::Hold));
        assert_eq!(count(&texts, "LEFT arm asleep: Home it first"), 1);
        assert_eq!(count(&texts, "LEFT arm hit workspace limit"), 0);
        op.axis(Axis::LeftY, 0.0);
        op.run(2);
    }
    op.clear();
    op.tap(Button::Share);
    op.run(260);
    assert_eq!(op.st.commanded_q(), [HOME, HOME]);
}

#[test]
fn stop_action_cancels_a_home_move() {
    let start = [0.3, -0.5, 0.6, 0.2, 0.4, -0.5];
    let mut op = Op::new(start, start);
    op.actions.push(CoreAction::HomeSelected);
    op.run(50);
    op.actions.push(CoreAction::Stop);
    let (_, c, s) = op.run(1);
    assert!(s.arms.iter().all(|a| a.ik == IkStatus::Hold));
    let q = c.arms[0].q;
    let (_, c, _) = op.run(30);
    assert_eq!(c.arms[0].q, q);
    assert_ne!(q, HOME);
}

#[test]
fn ps_hold_quits_once() {
    let mut op = Op::home();
    op.press(Button::Ps);
    let mut quits = 0;
    let mut first_quit_at = None;
    let mut last_held = 0.0;
    for i in 0..200 {
        let (c, s) = op.tick();
        assert!(s.ps_held_s >= last_held);
        last_held = s.ps_held_s;
        let q = c.effects.iter().filter(|e| **e == Effect::Quit).count();
        if q > 0 && first_quit_at.is_none() {
            first_quit_at = Some(i);
        }
        quits += q;
    }
    assert_eq!(quits, 1);
    // Pressed on tick 0 (held 0 s), 2 s later is tick 100.
    // (The clock is a float sum of 0.02 s steps, so 2 s may land one tick later.)
    assert!(
        matches!(first_quit_at, Some(100) | Some(101)),
        "{first_quit_at:?}"
    );
    op.release(Button::Ps);
    assert_eq!(op.tick().1.ps_held_s, 0.0);
    // A short press does nothing.
    op.press(Button::Ps);
    let (_, c, _) = op.run(50);
    assert!(c.effects.is_empty());
}

#[test]
fn without_a_recorder_the_record_toggle_never_blocks_home() {
    let start = [0.3, -0.5, 0.6, 0.2, 0.4, -0.5];
    let mut op = Op::new(start, start);
    op.st.set_has_recorder(false);
    // Circle and Home on the same tick: the toggle asks (the runtime says nothing is recorded) but
    // the core does not enter the recording state, so Home is not refused.
    op.press(Button::Circle);
    op.actions.push(CoreAction::Home(ArmSelection::Both));
    let (c, s) = op.tick();
    op.release(Button::Circle);
    assert_eq!(c.effects, vec![Effect::StartEpisode]);
    assert!(!op.st.recording() && !s.recording);
    assert!(
        c.messages.iter().all(|m| !m.text.contains("refused")),
        "{:?}",
        c.messages
    );
    assert!(s.arms.iter().all(|a| a.ik == IkStatus::Homing));
    op.actions.push(CoreAction::ToggleRecording);
    op.actions.push(CoreAction::Sleep(ArmSelection::Left));
    let (c, s) = op.tick();
    assert_eq!(
        c.effects,
        vec![Effect::StartEpisode],
        "still not recording: it asks again"
    );
    assert!(!s.recording && c.messages.iter().all(|m| !m.text.contains("refused")));
}

#[test]
fn circle_toggles_recording_and_square_discards() {
    let mut op = Op::home();
    assert_eq!(op.tap(Button::Circle).effects, vec![Effect::StartEpisode]);
    assert!(op.st.recording());
    let c = op.tap(Button::Square);
    assert_eq!(c.effects, vec![Effect::DiscardEpisode]);
    assert!(!op.st.recording());
    assert!(
        c.messages.iter().all(|m| !m.text.contains("discarded")),
        "the recorder says what it discarded, not the core"
    );
    op.actions.push(CoreAction::ToggleRecording);
    assert_eq!(op.tick().0.effects, vec![Effect::StartEpisode]);
    op.actions.push(CoreAction::ToggleRecording);
    assert_eq!(op.tick().0.effects, vec![Effect::StopEpisode]);
}

#[test]
fn deadman_hands_the_right_stick_to_the_base_and_release_stops_it_now() {
    let cfg = TeleopConfig::default();
    let mut op = Op::home();
    op.press(Button::L2)
        .axis(Axis::RightY, 1.0)
        .axis(Axis::RightX, -1.0);
    let z0 = op.st.target(Side::Left)[2][3];
    let r0 = rot_of(&op.st.target(Side::Left));
    let mut v_prev = 0.0;
    for _ in 0..100 {
        let (c, _) = op.tick();
        assert!((c.base.v - v_prev).abs() <= cfg.base.accel_linear * 0.02 + 1e-12);
        v_prev = c.base.v;
    }
    // Reached 0.5 × 0.2 m/s and −0.5 × 0.4 rad/s.
    let (c, s) = op.tick();
    assert!((c.base.v - 0.1).abs() < 1e-12 && (c.base.w + 0.2).abs() < 1e-12);
    assert!(s.base.deadman);
    assert_eq!(
        op.st.target(Side::Left)[2][3],
        z0,
        "arms ignore the right stick"
    );
    assert_eq!(rot_of(&op.st.target(Side::Left)), r0);
    op.release(Button::L2);
    let (c, s) = op.tick();
    assert_eq!((c.base.v, c.base.w), (0.0, 0.0));
    assert!(!s.base.deadman);
    // The still-deflected right stick does not turn into arm z/roll on release (A6)...
    let q0 = op.st.commanded_q();
    op.run(10);
    assert_eq!(op.st.target(Side::Left)[2][3], z0, "release moved the arms");
    assert_eq!(op.st.commanded_q(), q0);
    // ...until it has been let go: then it moves the arms again.
    op.axis(Axis::RightY, 0.0).axis(Axis::RightX, 0.0).tick();
    op.axis(Axis::RightY, 1.0);
    op.run(5);
    assert!(op.st.target(Side::Left)[2][3] > z0);
}

#[test]
fn r2_latches_the_left_stick_until_it_is_let_go() {
    let mut op = Op::home();
    op.axis(Axis::LeftY, 1.0);
    op.run(10);
    let r0 = rot_of(&op.st.target(Side::Left));
    let x0 = op.st.target(Side::Left)[0][3];
    op.press(Button::R2);
    op.run(10);
    assert_eq!(
        rot_of(&op.st.target(Side::Left)),
        r0,
        "R2 turned x into pitch"
    );
    op.release(Button::R2);
    op.run(10);
    assert_eq!(
        op.st.target(Side::Left)[0][3],
        x0,
        "R2 release turned pitch into x"
    );
}

#[test]
fn gripper_opens_and_closes_by_step_within_range() {
    let mut op = Op::home();
    op.press(Button::Cross);
    let (c, _) = op.tick();
    assert!((c.arms[0].gripper - 0.95).abs() < 1e-12);
    let (_, c, _) = op.run(20);
    assert_eq!(c.arms[0].gripper, 0.6197);
    op.press(Button::Triangle);
    let (_, c, _) = op.run(3);
    assert_eq!(c.arms[0].gripper, 0.6197, "both held: nothing");
    op.release(Button::Cross);
    let (_, c, _) = op.run(2);
    assert!((c.arms[1].gripper - 0.7197).abs() < 1e-12);
}

#[test]
fn a_scheduler_hiccup_is_integrated_as_max_dt_at_most() {
    let mut op = Op::home();
    op.axis(Axis::LeftY, 1.0);
    let x0 = op.tick().1.arms[0].target[0];
    op.dt = 1.0; // a one-second stall, with a fresh stamp afterwards
    let x1 = op.tick().1.arms[0].target[0];
    assert!(((x1 - x0) - 0.5 * 0.1 * 0.1).abs() < 1e-12, "{}", x1 - x0);
}

#[test]
fn start_outside_the_buffer_recovers_and_outside_urdf_is_refused() {
    let arm = ArmModel::vx300s();
    let mut q = HOME;
    q[1] = -1.84; // inside the URDF limit, outside the 5° buffer
    let mut op = Op::new(q, HOME);
    let (_, s) = op.tick();
    assert_eq!(s.arms[0].ik, IkStatus::Homing);
    let (_, c, s) = op.run(100);
    assert_eq!(s.arms[0].ik, IkStatus::Hold);
    assert!((c.arms[0].q[1] - arm.limits.buffered_lower(1)).abs() < 1e-12);

    let bad = [0.0, -2.05, 1.7, 0.0, -2.0, 0.0]; // Interbotix' sleep pose
    let e = TeleopState::new(
        TeleopConfig::default(),
        arm.clone(),
        [HOME, bad],
        [1.0; 2],
        0.0,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("right arm") && e.contains("shoulder"), "{e}");
    let e = TeleopState::new(
        TeleopConfig::default(),
        arm.clone(),
        [[f64::NAN; 6], HOME],
        [1.0; 2],
        0.0,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("left arm") && e.contains("finite"), "{e}");
    // Any 2π representative of a valid pose is accepted.
    let mut wrapped = HOME;
    wrapped[0] += 2.0 * std::f64::consts::PI;
    let st =
        TeleopState::new(TeleopConfig::default(), arm, [wrapped, HOME], [1.0; 2], 0.0).unwrap();
    assert!(st.commanded_q()[0][0].abs() < 1e-12);
}

#[test]
fn status_reports_what_the_console_shows() {
    let mut op = Op::home();
    op.fb.q_meas = [Some(HOME), None];
    let (_, s) = op.tick();
    let a = &s.arms[0];
    assert!((a.ee_cmd[0] - 0.2585).abs() < 1e-3 && (a.ee_cmd[2] - 0.3060).abs() < 1e-3);
    assert_eq!(a.ee_meas.map(|p| p[0]), Some(a.ee_cmd[0]));
    assert!(s.arms[1].ee_meas.is_none());
    // Condition number and manipulability of the space Jacobian at home, computed independently
    // (eigenvalues of J Jᵀ = squared singular values); home is well away from any singularity.
    let arm = ArmModel::vx300s();
    let j = arm.jacobian(&Vector6::from_column_slice(&HOME));
    let eig = (j * j.transpose()).symmetric_eigenvalues();
    let (lo, hi) = (eig.min().sqrt(), eig.max().sqrt());
    assert!(
        (a.condition - hi / lo).abs() < 1e-6 * a.condition,
        "{} vs {}",
        a.condition,
        hi / lo
    );
    assert!((a.manipulability - (j * j.transpose()).determinant().sqrt()).abs() < 1e-9);
    assert!(
        a.condition < 300.0,
        "home flagged as near-singular: {}",
        a.condition
    );
    assert_eq!((s.arms[0].lead, s.arms[1].lead), (0.0, 0.0));
    assert!(!s.arms[0].blocked && !s.stop && s.arm_distance > 0.3);
    assert!((a.joint_margin[1] - (-0.96 - (-1.85005 + 0.08727))).abs() < 1e-3);
    assert!((a.workspace_margin[2] - (0.45 - 0.3060)).abs() < 1e-3);
    assert_eq!(s.speed, 0.5);
    assert_eq!(s.selected, ArmSelection::Both);
}

#[test]
fn dls_solver_option_tracks_too() {
    let mut cfg = TeleopConfig::default();
    cfg.ik.solver = untether::teleop::config::IkSolverKind::Dls;
    let arm = ArmModel::vx300s();
    let eomg = cfg.ik.eomg;
    let mut op = Op::with_cfg(cfg.clone(), HOME, HOME);
    op.axis(Axis::LeftY, 1.0).axis(Axis::RightX, 0.5);
    let mut prev = op.st.commanded_q();
    for i in 0..50 {
        let (c, s) = op.tick();
        for a in 0..2 {
            let q = Vector6::from_column_slice(&c.arms[a].q);
            assert!(arm.limits.within_buffered(&q), "tick {i}: {q:?}");
            assert!(max_dev(&c.arms[a].q, &prev[a]) <= cfg.max_joint_speed * 0.02 + 1e-12);
        }
        prev = [c.arms[0].q, c.arms[1].q];
        assert_eq!(s.arms[0].ik, IkStatus::Ok, "tick {i}");
    }
    let (_, s) = op.tick();
    let ee = s.arms[0].ee_cmd;
    let t = s.arms[0].target;
    assert!((Vector3::from(ee) - Vector3::from(t)).norm() < 2e-3);
    // Orientation: the commanded pose's rotation is the target's (rolled 0.5 × 0.5 × 0.5 rad/s × 1 s)
    // within the IK tolerance.
    let fk = arm.fk(&Vector6::from_column_slice(&s.arms[0].q));
    let r_cmd = fk.fixed_view::<3, 3>(0, 0).into_owned();
    let r_tgt = rot_of(&op.st.target(Side::Left));
    let err = ((r_cmd.transpose() * r_tgt).trace() - 1.0) / 2.0;
    assert!(
        err.clamp(-1.0, 1.0).acos() < 2.0 * eomg,
        "orientation off by {}",
        err.acos()
    );
    let roll = untether::teleop::arm::rpy(&r_tgt)[0];
    assert!(roll.abs() > 0.05, "the roll stick did nothing: {roll}");
}

#[test]
fn g4_solver_moves_the_ee_like_newton_and_never_leaves_the_limits() {
    let mut cfg = TeleopConfig::default();
    cfg.ik.solver = untether::teleop::config::IkSolverKind::G4;
    let arm = ArmModel::vx300s();
    let cap = cfg.max_joint_speed * cfg.dt() + 1e-12;
    let mut g4 = Op::with_cfg(cfg.clone(), HOME, HOME);
    let mut newton = Op::home();
    // (left x, left y, right x, right y), R2 held, ticks. The fourth segment drives both arms forward
    // and up into the edge of their reach (IK failures, fallback), the last one back out.
    let script: [([f64; 4], bool, usize); 5] = [
        ([0.0, 1.0, 0.5, 0.0], false, 60),
        ([0.7, 0.0, 0.0, -0.8], false, 60),
        ([0.5, 0.6, 0.0, 0.0], true, 40),
        ([0.0, 1.0, 0.0, 1.0], false, 300),
        ([0.0, -1.0, 0.0, -1.0], false, 150),
    ];
    let mut prev = [HOME, HOME];
    let (mut worst_ee, mut g4_failed) = (0.0f64, 0);
    for (k, (axes, r2, ticks)) in script.iter().enumerate() {
        // The sticks go neutral for three ticks while R2 changes (no mode latch), then deflect.
        for op in [&mut g4, &mut newton] {
            op.pad.axes = [0.0; 4];
            if *r2 {
                op.press(Button::R2);
            } else {
                op.release(Button::R2);
            }
        }
        for i in 0..*ticks {
            if i == 3 {
                g4.pad.axes = *axes;
                newton.pad.axes = *axes;
            }
            let (c, s) = g4.tick();
            let (_, sn) = newton.tick();
            for a in 0..2 {
                let q = Vector6::from_column_slice(&c.arms[a].q);
                assert!(
                    arm.limits.within_buffered(&q),
                    "segment {k} tick {i}: {q:?}"
                );
                assert!(
                    max_dev(&c.arms[a].q, &prev[a]) <= cap,
                    "segment {k} tick {i}"
                );
                if s.arms[a].ik != IkStatus::Ok {
                    g4_failed += 1;
                }
            }
            prev = [c.arms[0].q, c.arms[1].q];
            if k < 3 && i >= 3 {
                // Inside the reach both solvers track every tick and command the same EE pose
                // within the IK tolerances.
                for a in 0..2 {
                    assert_eq!(
                        (s.arms[a].ik, sn.arms[a].ik),
                        (IkStatus::Ok, IkStatus::Ok),
                        "segment {k} tick {i}"
                    );
                    assert_eq!(s.arms[a].target, sn.arms[a].target);
                    let d =
                        (Vector3::from(s.arms[a].ee_cmd) - Vector3::from(sn.arms[a].ee_cmd)).norm();
                    worst_ee = worst_ee.max(d);
                    let (rg, rn) = (
                        arm.fk(&Vector6::from_column_slice(&s.arms[a].q)),
                        arm.fk(&Vector6::from_column_slice(&sn.arms[a].q)),
                    );
                    let r = rg.fixed_view::<3, 3>(0, 0).transpose() * rn.fixed_view::<3, 3>(0, 0);
                    let angle = ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
                    assert!(
                        angle < 2.0 * cfg.ik.eomg,
                        "segment {k} tick {i}: {angle} rad"
                    );
                }
            }
        }
    }
    // Measured: 32 µm at worst.
    assert!(worst_ee < 0.2 * cfg.ik.ev, "EE {worst_ee} m apart");
    assert!(g4_failed > 0, "the reach segment never reached the edge");
    // Back inside, g4 tracks again.
    let (_, s) = g4.tick();
    assert_eq!(s.arms[0].ik, IkStatus::Ok);
    let d = (Vector3::from(s.arms[0].ee_cmd) - Vector3::from(s.arms[0].target)).norm();
    assert!(d < 2e-3, "EE {d} m from the target");
}

// ---------------------------------------------------------------- properties

/// How the simulated arm answers its command during a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Meas {
    /// Follows with a first-order lag (τ = 50 ms), as the servos do.
    Follow,
    /// Blocked: the measured joints stay where they are.
    Blocked,
    /// Torque off: the shoulder and elbow sag toward a fallen pose at 1 rad/s, whatever is commanded.
    Limp,
    /// No joint_states at all.
    Unmeasured,
}

/// One segment of operator behaviour: a pad state held for some ticks, maybe stale, with jittered dt.
#[derive(Debug, Clone)]
struct Segment {
    axes: [f64; 4],
    buttons: u32,
    ticks: usize,
    stale: bool,
    robot_stale: bool,
    /// Send `CoreAction::Stop` on the segment's first tick and `Resume` on its last.
    hold: bool,
    /// Send `CoreAction::Sleep(Both)` on the first tick.
    sleep: bool,
    /// The input's stamp lies this far in the future (s; 0 = fresh).
    future: f64,
    /// The first tick's `now` is NaN.
    bad_now: bool,
    meas: Meas,
    dt: f64,
}

fn segment() -> impl Strategy<Value = Segment> {
    let axis = prop_oneof![
        8 => Just(0.0),
        4 => Just(1.0),
        4 => Just(-1.0),
        1 => Just(f64::NAN),
        12 => -1.0f64..1.0,
    ];
    // Buttons that matter for motion; PS is left out (it only quits).
    let pool = [
        Button::L1,
        Button::R1,
        Button::L2,
        Button::R2,
        Button::Triangle,
        Button::Cross,
        Button::DpadUp,
        Button::DpadDown,
        Button::Options,
        Button::Share,
        Button::Circle,
    ];
    let dt = prop_oneof![
        16 => 0.015f64..0.025,
        2 => Just(0.0),
        1 => -0.05f64..0.0,
        2 => 0.05f64..0.5,
    ];
    let meas = prop_oneof![
        12 => Just(Meas::Follow),
        3 => Just(Meas::Blocked),
        1 => Just(Meas::Limp),
        4 => Just(Meas::Unmeasured),
    ];
    let future = prop_oneof![9 => Just(0.0), 1 => 0.0f64..0.4];
    (
        [axis.clone(), axis.clone(), axis.clone(), axis],
        proptest::collection::vec(proptest::sample::select(pool.to_vec()), 0..3),
        1usize..60,
        (
            proptest::bool::weighted(0.08),
            proptest::bool::weighted(0.04),
        ),
        (
            proptest::bool::weighted(0.04),
            proptest::bool::weighted(0.02),
        ),
        (future, proptest::bool::weighted(0.02)),
        meas,
        dt,
    )
        .prop_map(
            |(
                axes,
                bs,
                ticks,
                (stale, robot_stale),
                (hold, sleep),
                (future, bad_now),
                meas,
                dt,
            )| {
                let mut set = ButtonSet::default();
                for b in bs {
                    // Home buttons are rare: they take 4 s each.
                    if matches!(b, Button::Options | Button::Share) && ticks % 4 != 0 {
                        continue;
                    }
                    set.set(b, true);
                }
                Segment {
                    axes,
                    buttons: set.0,
                    ticks,
                    stale,
                    robot_stale,
                    hold,
                    sleep,
                    future,
                    bad_now,
                    meas,
                    dt,
                }
            },
        )
}

/// A start pose near home (random offsets), inside the buffered limits and the box.
fn start_pose() -> impl Strategy<Value = [f64; 6]> {
    proptest::array::uniform6(-0.6f64..0.6).prop_map(|d| std::array::from_fn(|i| HOME[i] + d[i]))
}

fn inside_box(cfg: &TeleopConfig, q: &[f64; 6]) -> bool {
    let arm = ArmModel::vx300s();
    let v = Vector6::from_column_slice(q);
    let t = arm.fk(&v);
    let w = &cfg.workspace;
    let p = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
    arm.limits.within_buffered(&v)
        && (w.x_min..=w.x_max).contains(&p[0])
        && (w.y_min..=w.y_max).contains(&p[1])
        && p[2] <= w.z_max
        && p[2] >= w.z_floor(p[0])
}

/// How far a target lies outside the box, per coordinate (0 inside).
fn outside(w: &untether::teleop::config::WorkspaceConfig, p: &[f64; 3]) -> [f64; 3] {
    [
        (w.x_min - p[0]).max(p[0] - w.x_max).max(0.0),
        (w.y_min - p[1]).max(p[1] - w.y_max).max(0.0),
        (w.z_floor(p[0]) - p[2]).max(p[2] - w.z_max).max(0.0),
    ]
}

/// The simulated measured joints after one tick of `dt` under the segment's model.
fn measure(model: Meas, m: &mut [f64; 6], cmd: &[f64; 6], dt: f64, arm: &ArmModel) {
    let dt = dt.max(0.0);
    match model {
        Meas::Follow | Meas::Unmeasured => {
            let a = 1.0 - (-dt / 0.05).exp();
            for j in 0..6 {
                m[j] += (cmd[j] - m[j]) * a;
            }
        }
        Meas::Blocked => {}
        Meas::Limp => {
            // Sag toward a pose inside the buffered limits (the arm rests on its own links).
            let fallen = [m[0], -0.2, 0.3, m[3], m[4], m[5]];
            for j in 1..3 {
                let lim = (arm.limits.buffered_lower(j), arm.limits.buffered_upper(j));
                let to = fallen[j].clamp(lim.0, lim.1);
                m[j] += (to - m[j]).clamp(-dt, dt);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, max_global_rejects: 4096, .. ProptestConfig::default() })]

    #[test]
    fn safety_invariants_hold_over_long_random_sessions(
        ql in start_pose(),
        qr in start_pose(),
        segs in proptest::collection::vec(segment(), 60..90),
        solver in 0..8u8,
    ) {
        use untether::teleop::config::IkSolverKind;
        let mut cfg = TeleopConfig::default();
        // A quarter of the sessions on DLS, a quarter on G4, the rest on Newton.
        cfg.ik.solver = match solver {
            0 | 1 => IkSolverKind::Dls,
            2 | 3 => IkSolverKind::G4,
            _ => IkSolverKind::Newton,
        };
        prop_assume!(inside_box(&cfg, &ql) && inside_box(&cfg, &qr));
        let arm = ArmModel::vx300s();
        let mut st = TeleopState::new(cfg.clone(), arm.clone(), [ql, qr], [1.0, 1.0], 0.0).unwrap();
        let mut now: f64 = 0.0;
        let mut last_t = 0.0;
        let mut prev_q = [ql, qr];
        let mut meas = [ql, qr];
        let mut prev_out = [[0.0; 3]; 2];
        let mut prev_p = [[0.0; 3]; 2];
        let mut prev_homing = [false; 2];
        let mut prev_base = (0.0, 0.0);
        let mut ticks = 0usize;
        let w = cfg.workspace;
        let nominal = cfg.dt();
        let min_clear = cfg.collision.min_clearance;
        let mut clear_start = None;
        for seg in &segs {
            for k in 0..seg.ticks {
                now += seg.dt;
                let at = if seg.bad_now && k == 0 { f64::NAN } else { now };
                let fresh_stamp = now + seg.future;
                let input = InputSnapshot {
                    pad: PadState { axes: seg.axes, buttons: ButtonSet(seg.buttons) },
                    stamp: Some(if seg.stale { now - 0.3 } else { fresh_stamp }),
                    actions: [
                        (seg.sleep && k == 0).then_some(CoreAction::Sleep(ArmSelection::Both)),
                        (seg.hold && k == 0).then_some(CoreAction::Stop),
                        (seg.hold && k + 1 == seg.ticks).then_some(CoreAction::Resume),
                    ]
                    .into_iter()
                    .flatten()
                    .collect(),
                    tracker: None,
                };
                let q_meas = if seg.meas == Meas::Unmeasured { [None, None] } else { [Some(meas[0]), Some(meas[1])] };
                let fb = Feedback { robot_stale: seg.robot_stale, q_meas, ..Feedback::default() };
                let (c, s) = step(&mut st, &input, &fb, at);
                ticks += 1;
                let reseeded = c.messages.iter().any(|m| m.text.contains("re-seeded") || m.text.contains("left the command"));
                for i in 0..2 {
                    let q = Vector6::from_column_slice(&c.arms[i].q);
                    prop_assert!(arm.limits.within_buffered(&q), "tick {}: arm {} q {:?}", ticks, i, q);
                    if !reseeded {
                        // Never more than one nominal tick at the velocity limit, whatever dt was (A12),
                        // from the last command or from where the arm is (a blocked arm backs off to
                        // its measured pose: that moves nothing).
                        for j in 0..6 {
                            let from_meas = q_meas[i].map_or(f64::INFINITY, |m| (c.arms[i].q[j] - m[j]).abs());
                            let dq = (c.arms[i].q[j] - prev_q[i][j]).abs().min(from_meas);
                            prop_assert!(dq <= arm.limits.velocity[j] * nominal + 1e-12,
                                "tick {}: arm {} joint {} stepped {} (dt {})", ticks, i, j, dq, seg.dt);
                        }
                    }
                    if let (Some(m), false) = (q_meas[i], seg.robot_stale) {
                        let lead = (0..6).map(|j| (c.arms[i].q[j] - m[j]).abs()).fold(0.0, f64::max);
                        let slack = arm.limits.velocity.iter().fold(0.0f64, |a, v| a.max(*v)) * nominal;
                        prop_assert!(lead <= cfg.safety.max_lead_rad + slack + 1e-9, "tick {}: arm {} leads by {}", ticks, i, lead);
                        prop_assert!((s.arms[i].lead - lead).abs() < 1e-9);
                    }
                    // The target never moves further outside the box, except when a joint move
                    // (which may leave the box, e.g. to sleep) hands over to Cartesian control.
                    let homing = s.arms[i].ik == IkStatus::Homing;
                    let out = outside(&w, &s.arms[i].target);
                    // (A blocked arm that backs off to its measured pose holds exactly there: the same as
                    // a re-seed, its target is FK of where the arm is.)
                    let at_meas = q_meas[i] == Some(c.arms[i].q);
                    if !homing && !prev_homing[i] && !reseeded && !at_meas {
                        let p = s.arms[i].target;
                        let why = format!("tick {}: arm {} target {:?} left the box (was {:?})", ticks, i, p, prev_p[i]);
                        prop_assert!(out[0] <= prev_out[i][0] + 1e-12 && out[1] <= prev_out[i][1] + 1e-12, "{}", why);
                        if p[2] < w.z_floor(p[0]) - 1e-12 {
                            // Below the floor (asleep, or FK within the IK tolerance): may rise, never sink.
                            prop_assert!(prev_out[i][2] > 0.0 && p[2] >= prev_p[i][2] - 1e-12, "{}", why);
                        } else {
                            prop_assert!(out[2] <= prev_out[i][2] + 1e-12, "{}", why);
                        }
                    }
                    prev_p[i] = s.arms[i].target;
                    prev_out[i] = out;
                    prev_homing[i] = homing;
                    let g = c.arms[i].gripper;
                    prop_assert!((arm.gripper.closed..=arm.gripper.open).contains(&g));
                    prev_q[i] = c.arms[i].q;
                    measure(seg.meas, &mut meas[i], &c.arms[i].q, seg.dt, &arm);
                }
                // Starting clear, the arms never come closer than the clearance (unless a limp arm
                // fell there: the core cannot stop a fall, it re-seeds where the arm is).
                if reseeded {
                    clear_start = Some(false);
                }
                let clear = *clear_start.get_or_insert(s.arm_distance >= min_clear);
                if clear {
                    prop_assert!(s.arm_distance >= min_clear - 1e-9, "tick {}: arms {} m apart", ticks, s.arm_distance);
                }
                let (v, om) = (c.base.v, c.base.w);
                if seg.hold && k == 0 {
                    prev_base = (0.0, 0.0); // a stop zeroes the base at once (even if resumed on this tick)
                }
                let l2 = ButtonSet(seg.buttons).contains(Button::L2);
                let input_stale = seg.stale || !at.is_finite() || seg.future > cfg.input.staleness_s;
                prop_assert_eq!(s.input_stale, input_stale);
                prop_assert_eq!(s.stop, seg.hold && k + 1 < seg.ticks);
                let held_off = input_stale || seg.robot_stale || s.stop;
                let deadman = l2 && !held_off;
                // The core integrates from the last finite clock reading (a NaN tick counts as none).
                let dt = if at.is_finite() {
                    let d = at - last_t;
                    last_t = at;
                    if d > 0.0 { d.min(cfg.max_dt_s) } else { 0.0 }
                } else {
                    0.0
                };
                if deadman {
                    prop_assert!((v - prev_base.0).abs() <= cfg.base.accel_linear * dt + 1e-12);
                    prop_assert!((om - prev_base.1).abs() <= cfg.base.accel_angular * dt + 1e-12);
                    // Never faster than the cap; after a speed-gain drop it ramps down at the limit.
                    prop_assert!(v.abs() <= (cfg.base.max_linear * s.speed).max(prev_base.0.abs()) + 1e-12);
                    prop_assert!(om.abs() <= (cfg.base.max_angular * s.speed).max(prev_base.1.abs()) + 1e-12);
                } else {
                    // Released (or stale, or stopped): exactly zero on this very tick.
                    prop_assert_eq!((v, om), (0.0, 0.0));
                }
                prop_assert_eq!(s.base.deadman, deadman);
                prop_assert!(s.speed >= cfg.speed.min - 1e-12 && s.speed <= cfg.speed.max + 1e-12);
                prev_base = (v, om);
            }
        }
        prop_assert!(ticks >= 1000, "only {} ticks", ticks);
    }
}

// ---------------------------------------------------------------- measured vs commanded (A1, A2, C4)

fn max_dev(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    (0..6).map(|j| (a[j] - b[j]).abs()).fold(0.0, f64::max)
}

#[test]
fn a_blocked_arm_holds_within_the_lead_and_says_so() {
    let cfg = TeleopConfig::default();
    let max_lead = cfg.safety.max_lead_rad;
    let mut op = Op::home();
    for _ in 0..5 {
        op.actions.push(CoreAction::SpeedUp);
    }
    op.fb.q_meas = [Some(HOME), Some(HOME)]; // held in place: the measured joints never move
    op.axis(Axis::LeftY, 1.0);
    let mut said_at = None;
    let mut texts = Vec::new();
    for i in 0..150 {
        let (c, s) = op.tick();
        for m in &c.messages {
            texts.push(m.text.clone());
            if m.text == "LEFT arm blocked: holding" && said_at.is_none() {
                said_at = Some(i);
            }
        }
        for a in 0..2 {
            assert!(
                max_dev(&c.arms[a].q, &HOME) <= max_lead + 1e-12,
                "tick {i}: lead {}",
                max_dev(&c.arms[a].q, &HOME)
            );
            assert!((s.arms[a].lead - max_dev(&c.arms[a].q, &HOME)).abs() < 1e-12);
        }
        // No wind-up: the target stays with the command.
        let t = Vector3::from(s.arms[0].target);
        assert!(
            (t - Vector3::from(s.arms[0].ee_cmd)).norm() < 0.01,
            "tick {i}: target ran away"
        );
    }
    let at = said_at.expect("no blocked message");
    assert!(
        at as f64 * 0.02 <= 0.5,
        "blocked message after {} s",
        at as f64 * 0.02
    );
    assert!(
        count(&texts, "LEFT arm blocked: holding") <= 4,
        "not throttled: {texts:?}"
    );
    let (_, s) = op.tick();
    assert!(s.arms[0].blocked && s.arms[1].blocked);
    // Freed: the arm follows its command again and the block clears.
    op.clear();
    for _ in 0..20 {
        let q = op.st.commanded_q();
        op.fb.q_meas = [Some(q[0]), Some(q[1])];
        op.tick();
    }
    let (_, s) = op.tick();
    assert!(!s.arms[0].blocked);
}

#[test]
fn a_limp_arm_is_re_seeded_at_the_measured_pose() {
    let arm = ArmModel::vx300s();
    let mut op = Op::home();
    op.fb.q_meas = [Some(HOME), Some(HOME)];
    op.run(5);
    let mut fallen = HOME;
    fallen[1] += 0.5; // torque off: the shoulder drops
    fallen[2] -= 0.4;
    op.fb.q_meas = [Some(fallen), Some(HOME)];
    let (texts, c, s) = op.run(1);
    assert!(max_dev(&c.arms[0].q, &fallen) < 1e-12, "{:?}", c.arms[0].q);
    assert!(
        count(&texts, "LEFT arm measured joints left the command") == 1,
        "{texts:?}"
    );
    let fk = arm.fk(&Vector6::from_column_slice(&fallen));
    let t = op.st.target(Side::Left);
    assert!((pos_of(&t) - Vector3::new(fk[(0, 3)], fk[(1, 3)], fk[(2, 3)])).norm() < 1e-12);
    assert_eq!(c.arms[1].q, HOME, "the other arm is untouched");
    assert!(s.arms[0].lead < 1e-12);
    // A nudge from there moves smoothly, no IK failure.
    op.axis(Axis::LeftX, 0.5);
    for _ in 0..20 {
        let q = op.st.commanded_q();
        op.fb.q_meas = [Some(q[0]), Some(q[1])];
        let (c, s) = op.tick();
        assert!(max_dev(&c.arms[0].q, &q[0]) < 0.07);
        assert!(!matches!(s.arms[0].ik, IkStatus::Fail | IkStatus::Fallback));
    }
}

#[test]
fn after_a_robot_stale_period_the_command_starts_from_the_measured_pose() {
    let mut op = Op::home();
    op.fb.q_meas = [Some(HOME), Some(HOME)];
    op.run(3);
    op.fb.robot_stale = true;
    op.run(10);
    let mut moved = HOME;
    moved[0] += 0.1; // someone moved the arm during the outage (less than the lead clamp)
    op.fb.q_meas = [Some(moved), Some(HOME)];
    op.fb.robot_stale = false;
    op.axis(Axis::LeftY, 1.0);
    let (texts, c, _) = op.run(1);
    assert!(count(&texts, "LEFT arm re-seeded") == 1, "{texts:?}");
    assert!(max_dev(&c.arms[0].q, &moved) < 0.07, "{:?}", c.arms[0].q);
    assert!(
        (c.arms[0].q[0] - moved[0]).abs() < 0.02,
        "waist snapped back: {}",
        c.arms[0].q[0]
    );
}

#[test]
fn a_freeze_while_the_goal_leads_recovers() {
    // Review C4: near wrist_angle = 0 the IK goal leads the command; a stale tick resets the goal, and
    // the target must agree with it, or the arm is stuck in a fallback that pulls toward itself.
    let mut q = HOME;
    q[4] = -0.05;
    let mut op = Op::new(q, q);
    op.press(Button::R2).axis(Axis::LeftX, 1.0);
    op.run(6);
    op.stale = true;
    op.tick();
    let t = pos_of(&op.st.target(Side::Left));
    let arm = ArmModel::vx300s();
    let fk = arm.fk(&Vector6::from_column_slice(&op.st.commanded_q()[0]));
    let ev = TeleopConfig::default().ik.ev;
    assert!((t - Vector3::new(fk[(0, 3)], fk[(1, 3)], fk[(2, 3)])).norm() < ev);
    op.stale = false;
    let mut ok = false;
    for _ in 0..20 {
        let (_, s) = op.tick();
        if s.arms[0].ik == IkStatus::Ok {
            ok = true;
            break;
        }
    }
    assert!(ok, "no IK success within 20 ticks after the freeze");
}

// ---------------------------------------------------------------- latched stop (A8), A9

#[test]
fn stop_latches_until_resume_and_pad_r3_options_drive_it() {
    let mut op = Op::home();
    op.actions.push(CoreAction::Stop);
    op.press(Button::L2)
        .axis(Axis::RightY, 1.0)
        .axis(Axis::LeftY, 1.0);
    let q0 = op.st.commanded_q();
    for _ in 0..50 {
        let (c, s) = op.tick();
        assert!(s.stop);
        assert_eq!((c.base.v, c.base.w), (0.0, 0.0));
        assert_eq!([c.arms[0].q, c.arms[1].q], q0);
    }
    op.actions.push(CoreAction::Home(ArmSelection::Both));
    let (texts, _, _) = op.run(1);
    assert!(count(&texts, "refused while stopped") == 1, "{texts:?}");
    op.actions.push(CoreAction::Resume);
    let (_, s) = op.tick();
    assert!(!s.stop);
    // Sticks still deflected at resume drive nothing until let go.
    op.run(10);
    assert_eq!(op.st.commanded_q(), q0);
    assert_eq!(op.st.base(), untether::teleop::BaseCommand::default());
    // The pad: R3 stops, Options resumes (and does not home).
    op.clear();
    op.tap(Button::R3);
    assert!(op.st.stopped());
    op.press(Button::Options);
    let (c, s) = op.tick();
    assert!(!s.stop);
    assert!(c
        .messages
        .iter()
        .all(|m| !m.text.contains("moving to home")));
    // Scripts spell them "stop" and "resume".
    let a: CoreAction = serde_json::from_str(r#"{"action":"stop"}"#).unwrap();
    assert_eq!(a, CoreAction::Stop);
    let a: CoreAction = serde_json::from_str(r#"{"action":"resume"}"#).unwrap();
    assert_eq!(a, CoreAction::Resume);
    // The keyboard: Space stops, and some key resumes (the help shows it).
    use untether::keymap::{action::Action, Context, Keymap};
    let k = Keymap::default_keymap();
    let stop = k.keys_for(Context::Teleop, &Action::Core(CoreAction::Stop));
    assert!(stop.iter().any(|k| k.to_string() == "<Space>"), "{stop:?}");
    assert!(!k
        .keys_for(Context::Teleop, &Action::Core(CoreAction::Resume))
        .is_empty());
}

#[test]
fn a_stick_cancels_a_home_move_and_the_next_nudge_is_smooth() {
    let start = [0.3, -0.5, 0.6, 0.2, 0.4, -0.5];
    let mut op = Op::new(start, start);
    op.actions.push(CoreAction::Home(ArmSelection::Both));
    op.run(60);
    op.axis(Axis::LeftX, 0.5);
    let (texts, c, s) = op.run(1);
    assert!(count(&texts, "move cancelled") == 2, "{texts:?}");
    assert_ne!(s.arms[0].ik, IkStatus::Homing);
    let q0 = c.arms[0].q;
    for _ in 0..20 {
        let (c, s) = op.tick();
        assert!(max_dev(&c.arms[0].q, &q0) < 0.3);
        assert!(
            !matches!(s.arms[0].ik, IkStatus::Fail | IkStatus::Fallback),
            "{:?}",
            s.arms[0].ik
        );
    }
    let (_, c, _) = op.run(1);
    assert_ne!(c.arms[0].q, HOME);
}

#[test]
fn stop_during_sleep_leaves_a_consistent_target() {
    // Review §7 (A9): a hold during a sleep move must not leave a target that forces a jump.
    let mut op = Op::home();
    op.actions.push(CoreAction::Sleep(ArmSelection::Both));
    op.run(120);
    op.actions.push(CoreAction::Stop);
    op.tick();
    op.actions.push(CoreAction::Resume);
    op.tick();
    let q0 = op.st.commanded_q();
    op.axis(Axis::LeftY, 0.3);
    let (_, _, s) = op.run(10);
    for i in 0..2 {
        for j in 0..6 {
            assert!(
                (s.arms[i].q[j] - q0[i][j]).abs() < 0.05,
                "arm {i} joint {j} lurched: {:?} -> {:?}",
                q0[i],
                s.arms[i].q
            );
        }
    }
    assert!(
        s.arms
            .iter()
            .all(|a| a.ik != IkStatus::Fail && a.ik != IkStatus::Fallback),
        "{:?}",
        s.arms.map(|a| a.ik)
    );
}

// ---------------------------------------------------------------- inter-arm collision (A3)

#[test]
fn an_arm_reaching_into_the_other_holds_at_the_clearance() {
    let cfg = TeleopConfig::default();
    let min = cfg.collision.min_clearance;
    let mut op = Op::home();
    for _ in 0..5 {
        op.actions.push(CoreAction::SpeedUp);
    }
    op.actions.push(CoreAction::SelectArm(ArmSelection::Right));
    op.axis(Axis::LeftX, 1.0); // the right arm moves left (+y), toward the left arm
    let (_, s) = op.tick();
    assert!(s.arm_distance > min, "{}", s.arm_distance);
    let mut texts = Vec::new();
    let mut closest = f64::INFINITY;
    for _ in 0..400 {
        let (c, s) = op.tick();
        texts.extend(c.messages.iter().map(|m| m.text.clone()));
        closest = closest.min(s.arm_distance);
        assert!(
            s.arm_distance >= min - 1e-9,
            "arms {} m apart",
            s.arm_distance
        );
        assert_eq!(c.arms[0].q, HOME, "the left arm was not asked to move");
    }
    assert!(closest < min + 0.01, "never got close: {closest}");
    let n = count(&texts, "Arms too close: RIGHT arm holding");
    assert!((1..=8).contains(&n), "{n}: {texts:?}");
    // Moving away is never blocked.
    op.axis(Axis::LeftX, -1.0);
    let (_, _, s) = op.run(20);
    assert!(s.arm_distance > closest + 0.01);
}

#[test]
fn a_home_move_that_would_collide_is_refused() {
    // Mounts 0.4 m apart and turned toward each other: at home the grippers meet in the middle.
    // Started turned away from each other, the joint-space path to home must be refused up front.
    let mut cfg = TeleopConfig::default();
    cfg.mounts.left = untether::kinematics::body::Mount {
        xyz: [0.0, 0.2, 0.0],
        yaw: -0.6,
    };
    cfg.mounts.right = untether::kinematics::body::Mount {
        xyz: [0.0, -0.2, 0.0],
        yaw: 0.6,
    };
    let mut l = HOME;
    l[0] = 1.0;
    let mut r = HOME;
    r[0] = -1.0;
    let mut op = Op::with_cfg(cfg, l, r);
    let (_, s) = op.tick();
    assert!(s.arm_distance > 0.03, "{}", s.arm_distance);
    op.actions.push(CoreAction::Home(ArmSelection::Both));
    let (texts, c, s) = op.run(100);
    assert!(
        count(&texts, "Home refused: the arms would pass") == 1,
        "{texts:?}"
    );
    assert_eq!([c.arms[0].q, c.arms[1].q], [l, r]);
    assert!(s.arms.iter().all(|a| a.ik != IkStatus::Homing));
}

// ---------------------------------------------------------------- singularities (A7), table (A10)

#[test]
fn pitch_and_yaw_from_home_keep_every_joint_under_max_joint_speed() {
    // Review §7 (A7): a gentle pitch-down plus a little yaw from the start pose.
    let cfg = TeleopConfig::default();
    let mut op = Op::home();
    op.press(Button::R2)
        .axis(Axis::LeftY, 1.0)
        .axis(Axis::LeftX, 0.45);
    let mut prev = op.st.commanded_q();
    for _ in 0..50 {
        let (c, _) = op.tick();
        for i in 0..2 {
            let step = max_dev(&c.arms[i].q, &prev[i]);
            assert!(
                step <= cfg.max_joint_speed * 0.02 + 1e-12,
                "a joint moved {step} rad in one tick"
            );
        }
        prev = [c.arms[0].q, c.arms[1].q];
    }
    assert!(
        prev[0][3].abs() < 0.5,
        "forearm_roll spun to {}",
        prev[0][3]
    );
}

#[test]
fn the_wrist_and_fingers_stay_above_the_table() {
    // A table at 15 cm: above the box floor under the home pose (12.8 cm), so pushing straight down
    // from home brings the finger tips to the table before the EE point reaches the floor.
    let mut cfg = TeleopConfig::default();
    cfg.workspace.table_z = 0.15;
    let arm = ArmModel::vx300s();
    let mut op = Op::with_cfg(cfg.clone(), HOME, HOME);
    op.axis(Axis::RightY, -1.0);
    let mut texts = Vec::new();
    let mut lowest = f64::INFINITY;
    for _ in 0..400 {
        let (c, _) = op.tick();
        texts.extend(c.messages.iter().map(|m| m.text.clone()));
        let p = untether::kinematics::body::arm_points(&arm, &c.arms[0].q, c.arms[0].gripper);
        for pt in p.low_points() {
            lowest = lowest.min(pt[2]);
            assert!(
                pt[2] >= cfg.workspace.table_z - 1e-9,
                "{pt:?} below the table"
            );
        }
    }
    assert!(
        lowest < cfg.workspace.table_z + 0.01,
        "never got near the table: {lowest} {texts:?}"
    );
    assert!(count(&texts, "below the table") >= 1, "{texts:?}");
}

#[test]
fn discarding_a_saved_episode_takes_a_second_press_within_the_window() {
    use untether::teleop::step::DISCARD_CONFIRM_S;
    let mut op = Op::home();
    op.tap(Button::Circle);
    assert_eq!(op.tap(Button::Circle).effects, vec![Effect::StopEpisode]);
    // One press after the take: nothing is discarded, the operator is asked.
    let c = op.tap(Button::Square);
    assert!(c.effects.is_empty(), "{:?}", c.effects);
    assert!(
        c.messages.iter().any(|m| m
            .text
            .starts_with("Discard the episode saved last? Press discard again")),
        "{:?}",
        c.messages
    );
    // The second press within the window discards it.
    assert_eq!(op.tap(Button::Square).effects, vec![Effect::DiscardEpisode]);
    // A press long after the first one only asks again.
    op.tap(Button::Square);
    let ticks = (DISCARD_CONFIRM_S / 0.02) as usize + 10;
    for _ in 0..ticks {
        op.tick();
    }
    assert!(op.tap(Button::Square).effects.is_empty());
    assert_eq!(op.tap(Button::Square).effects, vec![Effect::DiscardEpisode]);
}

#[test]
fn the_pad_labels_the_take_just_saved_only_in_its_window() {
    use untether::teleop::TakeVerdict;
    let label = |c: &Commands| {
        c.effects.iter().find_map(|e| match e {
            Effect::LabelEpisode { episode, verdict } => Some((*episode, *verdict)),
            _ => None,
        })
    };
    let mut op = Op::home();
    // No take saved yet: the D-pad does nothing.
    assert!(op.tap(Button::DpadRight).effects.is_empty());
    op.tap(Button::Circle);
    op.tap(Button::Circle);
    // Before the recorder's answer a verdict waits; the answer (episode 5) writes it on the next tick.
    assert!(op.tap(Button::DpadLeft).effects.is_empty());
    op.st.take_answered(Some(5));
    let (c, s) = op.tick();
    assert_eq!(label(&c), Some((5, TakeVerdict::Failure)));
    assert_eq!(
        s.label.and_then(|l| l.open()).map(|l| (l.0, l.2)),
        Some((5, Some(TakeVerdict::Failure)))
    );
    assert_eq!(
        label(&op.tap(Button::DpadRight)),
        Some((5, TakeVerdict::Success))
    );
    // R2 + Square marks it; it neither discards nor asks to.
    op.press(Button::R2);
    let c = op.tap(Button::Square);
    op.release(Button::R2);
    assert_eq!(label(&c), Some((5, TakeVerdict::Delete)));
    assert!(!c.effects.contains(&Effect::DiscardEpisode));
    assert!(
        !c.messages.iter().any(|m| m.text.starts_with("Discard")),
        "{:?}",
        c.messages
    );
    // The next take closes the window: the D-pad is free again.
    op.tap(Button::Circle);
    op.tap(Button::Circle);
    op.st.take_answered(None);
    op.tick();
    assert!(label(&op.tap(Button::DpadRight)).is_none());
    // The window closes after label_window_s.
    op.tap(Button::Circle);
    op.tap(Button::Circle);
    op.st.take_answered(Some(6));
    let (_, s) = op.tick();
    assert!(s.label.and_then(|l| l.open()).is_some());
    let n = (TeleopConfig::default().recording.label_window_s / 0.02) as usize + 2;
    let (_, _, s) = op.run(n);
    assert!(s.label.and_then(|l| l.open()).is_none());
    assert_eq!(
        s.label.unwrap().state,
        untether::teleop::label::LabelState::Closed
    );
    assert_eq!(s.label.unwrap().episode, Some(6));
    assert!(label(&op.tap(Button::DpadRight)).is_none());
}

#[test]
fn r2_and_the_d_pad_walk_the_task_list_between_takes_and_change_the_speed_while_recording() {
    let mut cfg = TeleopConfig::default();
    cfg.recording.tasks = vec!["pick the cup".into(), "wipe the table".into()];
    let mut op = Op::with_cfg(cfg, HOME, HOME);
    op.tick();
    let chosen = |c: &Commands| -> Vec<(usize, String)> {
        c.effects
            .iter()
            .filter_map(|e| match e {
                Effect::SetTask { index, task } => Some((*index, task.clone())),
                _ => None,
            })
            .collect()
    };
    op.press(Button::R2);
    op.tick();
    let c = op.tap(Button::DpadUp);
    assert_eq!(chosen(&c), vec![(0, "pick the cup".to_string())]);
    assert!(c
        .messages
        .iter()
        .any(|m| m.text == "Task 1 of 2: pick the cup (the takes that follow)"));
    assert_eq!(
        chosen(&op.tap(Button::DpadUp)),
        vec![(1, "wipe the table".to_string())]
    );
    assert_eq!(chosen(&op.tap(Button::DpadUp))[0].0, 0, "wraps round");
    assert_eq!(chosen(&op.tap(Button::DpadDown))[0].0, 1, "and back");
    // The speed did not change: R2 + D-pad was the list.
    assert_eq!(op.st.speed(), 0.5);
    let (_, s) = op.tick();
    let t = s.task.unwrap();
    assert_eq!(
        (t.text.as_str(), t.index, t.of, t.chosen),
        ("wipe the table", Some(1), 2, 4)
    );
    assert_eq!(op.st.task(), "wipe the table");
    // While recording the same presses change the speed, and a script's choice is refused.
    op.release(Button::R2);
    op.tap(Button::Circle);
    op.press(Button::R2);
    op.tick();
    let c = op.tap(Button::DpadUp);
    assert!(chosen(&c).is_empty());
    assert!((op.st.speed() - 0.6).abs() < 1e-12);
    op.actions
        .push(CoreAction::Task(untether::teleop::task::TaskPick::Next));
    let (c, _) = op.tick();
    assert!(chosen(&c).is_empty());
    assert!(c
        .messages
        .iter()
        .any(|m| m.text.starts_with("Task not changed while recording")));
    // A typed task that is in the list: the next choice goes on from it.
    op.release(Button::R2);
    op.tap(Button::Circle);
    op.st.set_task("pick the cup");
    op.actions
        .push(CoreAction::Task(untether::teleop::task::TaskPick::Next));
    assert_eq!(
        chosen(&op.tick().0),
        vec![(1, "wipe the table".to_string())]
    );

    // Without a list R2 + D-pad up is the speed, as before; a script's choice says how to make one.
    let mut op = Op::home();
    op.tick();
    op.press(Button::R2);
    op.tick();
    op.tap(Button::DpadUp);
    assert!((op.st.speed() - 0.6).abs() < 1e-12);
    op.actions
        .push(CoreAction::Task(untether::teleop::task::TaskPick::Next));
    let (c, s) = op.tick();
    assert!(chosen(&c).is_empty() && s.task.is_none());
    assert!(c
        .messages
        .iter()
        .any(|m| m.text.starts_with("No task list to choose from")));
}
