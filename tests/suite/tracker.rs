//! Pose teleoperation (issue 11, SPEC §6) through the pure core with plain values: the clutch moves the
//! EE by the hand's motion (translation, rotation, scale), freezes on release and never jumps on
//! engage; every sensor fault G4 met holds the arm on the tick it is seen and the arm stays held until
//! the clutch is pressed again; the human-fixed mapping's calibration sweep and mapping; forward reset.

use nalgebra::{Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3, Vector6};
use untether::kinematics::lie::{matrix_log3, rot, so3_to_vec, trans};
use untether::kinematics::ArmModel;
use untether::teleop::config::TrackerMapping;
use untether::teleop::{
    step, Button, ClutchHold, Commands, CoreAction, Effect, Feedback, InputMode, InputSnapshot,
    PadState, SensorReading, SensorRole, SensorState, Side, TapStatus, TeleopConfig, TeleopState,
    TeleopStatus, TrackerSnapshot,
};

const HOME: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];

/// One hand: the index and thumb sensors of a hand at `p` with orientation `r` and pinch `d`.
#[derive(Clone, Copy)]
struct Hand {
    p: Vector3<f64>,
    r: Matrix3<f64>,
    pinch: f64,
    state: SensorState,
}

impl Hand {
    fn at(p: [f64; 3]) -> Hand {
        Hand {
            p: Vector3::from(p),
            r: Matrix3::identity(),
            pinch: 0.06,
            state: SensorState::Ok,
        }
    }
    fn sensors(&self, count: u64) -> [SensorReading; 2] {
        let half = self.r * Vector3::new(0.0, self.pinch / 2.0, 0.0);
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.r));
        let reading = |p: Vector3<f64>, state| SensorReading {
            p: p.into(),
            q: [q.i, q.j, q.k, q.w],
            state,
            age: 0.004,
            rate_hz: 120.0,
            count,
        };
        [
            reading(self.p + half, self.state),
            reading(self.p - half, SensorState::Ok),
        ]
    }
}

/// The core with a tracker source: both hands each tick, the pad (clutches) fresh.
struct Rig {
    st: TeleopState,
    now: f64,
    pad: PadState,
    hands: [Hand; 2],
    actions: Vec<CoreAction>,
    count: u64,
    chest: Option<SensorReading>,
    foot: Option<SensorReading>,
    tap: Option<TapStatus>,
}

impl Rig {
    fn new(mapping: TrackerMapping) -> Rig {
        let mut st = TeleopState::new(
            TeleopConfig::default(),
            ArmModel::vx300s(),
            [HOME; 2],
            [1.0; 2],
            0.0,
        )
        .unwrap();
        st.set_input_mode(InputMode::Tracker(mapping));
        Rig {
            st,
            now: 0.0,
            pad: PadState::default(),
            hands: [Hand::at([0.3, 0.2, 1.1]), Hand::at([0.3, -0.2, 1.1])],
            actions: Vec::new(),
            count: 0,
            chest: None,
            foot: None,
            tap: None,
        }
    }
    fn snapshot(&mut self) -> TrackerSnapshot {
        self.count += 1;
        let mut s = TrackerSnapshot::default();
        let [li, lt] = self.hands[0].sensors(self.count);
        let [ri, rt] = self.hands[1].sensors(self.count);
        s.sensors[SensorRole::LeftIndex.index()] = Some(li);
        s.sensors[SensorRole::LeftThumb.index()] = Some(lt);
        s.sensors[SensorRole::RightIndex.index()] = Some(ri);
        s.sensors[SensorRole::RightThumb.index()] = Some(rt);
        s.sensors[SensorRole::Chest.index()] = self.chest;
        s.sensors[SensorRole::Foot.index()] = self.foot.map(|mut f| {
            f.count = self.count;
            f
        });
        s.tap = self.tap;
        s
    }
    fn tick(&mut self) -> (Commands, TeleopStatus) {
        self.now += 0.02;
        let input = InputSnapshot {
            pad: self.pad,
            stamp: Some(self.now),
            actions: std::mem::take(&mut self.actions),
            tracker: Some(self.snapshot()),
        };
        step(&mut self.st, &input, &Feedback::default(), self.now)
    }
    fn ticks(&mut self, n: usize) -> (Commands, TeleopStatus) {
        let mut last = self.tick();
        for _ in 1..n {
            last = self.tick();
        }
        last
    }
    fn clutch(&mut self, b: Button, on: bool) {
        self.pad.buttons.set(b, on);
    }
    /// FK of the commanded joints of `side`.
    fn ee(&self, side: Side) -> Matrix4<f64> {
        let q = self.st.commanded_q()[side.index()];
        ArmModel::vx300s().fk(&Vector6::from_column_slice(&q))
    }
    /// Moves a hand linearly (and turning about robot z) over `secs`, one tick at a time.
    fn sweep_hand(&mut self, side: Side, by: [f64; 3], turn_z: f64, secs: f64) {
        let n = (secs / 0.02).round() as usize;
        let (p0, r0) = (self.hands[side.index()].p, self.hands[side.index()].r);
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let h = &mut self.hands[side.index()];
            h.p = p0 + Vector3::from(by) * s;
            h.r = *Rotation3::from_axis_angle(&Vector3::z_axis(), turn_z * s).matrix() * r0;
            self.tick();
        }
    }
}

fn angle_between(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    so3_to_vec(&matrix_log3(&(a * b.transpose()))).norm()
}

#[test]
fn the_clutch_moves_the_ee_by_the_hand_motion_freezes_on_release_and_never_jumps() {
    let mut rig = Rig::new(TrackerMapping::Reference);
    rig.ticks(5);
    let e0 = rig.ee(Side::Right);
    let left0 = rig.st.commanded_q()[0];
    // Engage with the hand still: nothing moves (no jump on engage).
    rig.clutch(Button::R1, true);
    for _ in 0..10 {
        let (_, s) = rig.tick();
        assert!(s.arms[1].clutch, "engaged");
        assert!((rig.ee(Side::Right) - e0).amax() < 1e-9, "jumped on engage");
    }
    // 10 cm forward, 5 cm down, turning 0.3 rad about z, over 1 s; then still for 1 s.
    rig.sweep_hand(Side::Right, [0.10, 0.0, -0.05], 0.3, 1.0);
    rig.ticks(50);
    let e1 = rig.ee(Side::Right);
    let moved = trans(&e1) - trans(&e0);
    assert!(
        (moved - Vector3::new(0.10, 0.0, -0.05)).norm() < 0.003,
        "EE moved {moved:?}"
    );
    let want_r = *Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3).matrix() * rot(&e0);
    assert!(
        angle_between(&rot(&e1), &want_r) < 0.01,
        "EE turned {:.4} rad off",
        angle_between(&rot(&e1), &want_r)
    );
    assert_eq!(
        rig.st.commanded_q()[0],
        left0,
        "the left arm was not engaged"
    );

    // Release: the arm freezes on that tick and stays while the hand keeps moving.
    rig.clutch(Button::R1, false);
    let q_before = rig.st.commanded_q()[1];
    let (_, s) = rig.tick();
    assert!(!s.arms[1].clutch);
    assert_eq!(rig.st.commanded_q()[1], q_before, "froze on release");
    rig.sweep_hand(Side::Right, [0.05, 0.05, 0.0], 0.0, 0.5);
    assert_eq!(
        rig.st.commanded_q()[1],
        q_before,
        "released: does not follow"
    );

    // Re-engage: re-anchored where the hand is now: no jump, then it follows from there.
    rig.clutch(Button::R1, true);
    for _ in 0..10 {
        rig.tick();
        assert!(
            (rig.ee(Side::Right) - e1).amax() < 1e-6,
            "jumped on re-engage"
        );
    }
    rig.sweep_hand(Side::Right, [0.0, -0.06, 0.0], 0.0, 0.6);
    rig.ticks(40);
    let d = trans(&rig.ee(Side::Right)) - trans(&e1);
    assert!(
        (d - Vector3::new(0.0, -0.06, 0.0)).norm() < 0.003,
        "after re-engage {d:?}"
    );
}

#[test]
fn the_precision_modifier_halves_the_motion_and_both_hands_drive_both_arms() {
    let mut rig = Rig::new(TrackerMapping::Reference);
    rig.ticks(2);
    let (l0, r0) = (rig.ee(Side::Left), rig.ee(Side::Right));
    rig.clutch(Button::L1, true);
    rig.clutch(Button::R1, true);
    rig.clutch(Button::R2, true);
    rig.tick();
    let n = 50;
    for k in 1..=n {
        let s = k as f64 / n as f64;
        rig.hands[0].p = Vector3::new(0.3, 0.2, 1.1 + 0.08 * s);
        rig.hands[1].p = Vector3::new(0.3 + 0.08 * s, -0.2, 1.1);
        rig.tick();
    }
    rig.ticks(40);
    let dl = trans(&rig.ee(Side::Left)) - trans(&l0);
    let dr = trans(&rig.ee(Side::Right)) - trans(&r0);
    assert!((dl - Vector3::new(0.0, 0.0, 0.04)).norm() < 0.003, "{dl:?}");
    assert!((dr - Vector3::new(0.04, 0.0, 0.0)).norm() < 0.003, "{dr:?}");
}

#[test]
fn the_pinch_drives_the_gripper_at_the_gripper_rate() {
    let mut rig = Rig::new(TrackerMapping::Reference);
    let arm = ArmModel::vx300s();
    let g = arm.gripper;
    rig.clutch(Button::R1, true);
    rig.hands[1].pinch = 0.02; // closed
    let (c, _) = rig.ticks(60);
    assert!(
        (c.arms[1].gripper - g.closed).abs() < 1e-9,
        "{}",
        c.arms[1].gripper
    );
    rig.hands[1].pinch = 0.09; // open
    let (c, _) = rig.tick();
    let step = TeleopConfig::default().gripper.step;
    assert!(
        (c.arms[1].gripper - g.closed).abs() <= step + 1e-12,
        "rate-limited"
    );
    let (c, _) = rig.ticks(80);
    assert!((c.arms[1].gripper - g.open).abs() < 1e-9);
    assert_eq!(
        c.arms[0].gripper,
        1.0f64.clamp(g.closed.min(g.open), g.closed.max(g.open))
    );
}

/// Frozen, flipped, lost and stale: the arm holds on the tick the state is seen, says why, and stays
/// held after the sensor recovers until its clutch is released and pressed again (then no jump).
#[test]
fn every_sensor_fault_holds_the_arm_within_one_tick_until_the_clutch_is_pressed_again() {
    for fault in [
        SensorState::Frozen,
        SensorState::Flipped,
        SensorState::Lost,
        SensorState::Stale,
    ] {
        let mut rig = Rig::new(TrackerMapping::Reference);
        rig.clutch(Button::R1, true);
        rig.tick();
        // Moving when the fault comes.
        rig.sweep_hand(Side::Right, [0.05, 0.0, 0.0], 0.0, 0.3);
        let q_before = rig.st.commanded_q()[1];
        rig.hands[1].state = fault;
        rig.hands[1].p += Vector3::new(0.02, 0.0, 0.0);
        let (c, s) = rig.tick();
        assert_eq!(
            rig.st.commanded_q()[1],
            q_before,
            "{fault:?}: held on the tick it was seen"
        );
        assert!(!s.arms[1].clutch);
        assert_eq!(
            s.arms[1].clutch_note,
            Some(ClutchHold::Sensor(SensorRole::RightIndex, fault))
        );
        let said: Vec<_> = c.messages.iter().map(|m| m.text.clone()).collect();
        assert!(
            said.iter()
                .any(|m| m.starts_with("RIGHT arm holding: right_index")),
            "{said:?}"
        );
        // Recovered, clutch still held: still holds.
        rig.hands[1].state = SensorState::Ok;
        rig.sweep_hand(Side::Right, [0.03, 0.0, 0.0], 0.0, 0.2);
        assert_eq!(
            rig.st.commanded_q()[1],
            q_before,
            "{fault:?}: no resume on its own"
        );
        // Release and press: follows again from here, without a jump.
        rig.clutch(Button::R1, false);
        rig.tick();
        rig.clutch(Button::R1, true);
        let e = rig.ee(Side::Right);
        rig.ticks(5);
        assert!(
            (rig.ee(Side::Right) - e).amax() < 1e-6,
            "{fault:?}: jump on re-engage"
        );
        rig.sweep_hand(Side::Right, [0.0, 0.0, 0.03], 0.0, 0.3);
        rig.ticks(30);
        let d = trans(&rig.ee(Side::Right)) - trans(&e);
        assert!(
            (d - Vector3::new(0.0, 0.0, 0.03)).norm() < 0.003,
            "{fault:?}: {d:?}"
        );
    }
}

#[test]
fn the_keyboard_clutch_latches_and_a_stop_ends_the_engagement() {
    let mut rig = Rig::new(TrackerMapping::Reference);
    rig.actions.push(CoreAction::ToggleClutch(Side::Left));
    let (_, s) = rig.tick();
    assert!(s.arms[0].clutch && !s.arms[1].clutch);
    rig.sweep_hand(Side::Left, [0.0, 0.03, 0.0], 0.0, 0.3);
    rig.actions.push(CoreAction::Stop);
    let q = rig.st.commanded_q()[0];
    let (_, s) = rig.tick();
    assert_eq!(rig.st.commanded_q()[0], q);
    assert_eq!(s.arms[0].clutch_note, Some(ClutchHold::Stopped));
    rig.actions.push(CoreAction::Resume);
    rig.sweep_hand(Side::Left, [0.0, 0.03, 0.0], 0.0, 0.3);
    assert_eq!(
        rig.st.commanded_q()[0],
        q,
        "a resume does not re-engage by itself"
    );
    rig.actions.push(CoreAction::ToggleClutch(Side::Left));
    rig.tick();
    rig.actions.push(CoreAction::ToggleClutch(Side::Left));
    let (_, s) = rig.tick();
    assert!(s.arms[0].clutch, "toggled off and on again: engaged");
}

/// One rigid body per hand (`hands = "body"`): the body's pose drives the arm (orientation from the
/// body itself), the gripper comes from the pad (triangle opens).
#[test]
fn a_single_body_tracker_per_hand_drives_the_arm_and_the_pad_drives_its_gripper() {
    let mut cfg = TeleopConfig::default();
    cfg.tracker.hands = untether::teleop::config::HandSensors::Body;
    let mut st = TeleopState::new(cfg, ArmModel::vx300s(), [HOME; 2], [1.0; 2], 0.0).unwrap();
    st.set_input_mode(InputMode::Tracker(TrackerMapping::Reference));
    let body = |p: [f64; 3], yaw: f64| {
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        let mut s = TrackerSnapshot::default();
        s.sensors[SensorRole::RightHand.index()] = Some(SensorReading {
            p,
            q: [q.i, q.j, q.k, q.w],
            state: SensorState::Ok,
            age: 0.004,
            rate_hz: 100.0,
            count: 1,
        });
        s
    };
    let mut pad = PadState::default();
    pad.buttons.set(Button::R1, true);
    let mut now = 0.0;
    let mut go = |st: &mut TeleopState, p: [f64; 3], yaw: f64, pad: PadState| {
        now += 0.02;
        let input = InputSnapshot {
            pad,
            stamp: Some(now),
            actions: Vec::new(),
            tracker: Some(body(p, yaw)),
        };
        step(st, &input, &Feedback::default(), now)
    };
    go(&mut st, [0.3, -0.2, 1.1], 0.0, pad);
    let q0 = st.commanded_q()[1];
    let e0 = ArmModel::vx300s().fk(&Vector6::from_column_slice(&q0));
    for k in 1..=50 {
        let s = k as f64 / 50.0;
        go(&mut st, [0.3 + 0.05 * s, -0.2, 1.1], 0.2 * s, pad);
    }
    let mut open = pad;
    open.buttons.set(Button::Triangle, true);
    let mut last = (
        Commands {
            arms: [untether::teleop::ArmCommand {
                q: HOME,
                gripper: 0.0,
            }; 2],
            base: Default::default(),
            effects: vec![],
            messages: vec![],
        },
        None,
    );
    for _ in 0..40 {
        let (c, s) = go(&mut st, [0.35, -0.2, 1.1], 0.2, open);
        last = (c, Some(s));
    }
    let e1 = ArmModel::vx300s().fk(&Vector6::from_column_slice(&st.commanded_q()[1]));
    let d = trans(&e1) - trans(&e0);
    assert!((d - Vector3::new(0.05, 0.0, 0.0)).norm() < 0.003, "{d:?}");
    let want_r = *Rotation3::from_axis_angle(&Vector3::z_axis(), 0.2).matrix() * rot(&e0);
    assert!(angle_between(&rot(&e1), &want_r) < 0.01);
    let g = ArmModel::vx300s().gripper;
    assert!(
        (last.0.arms[1].gripper - g.open).abs() < 1e-9,
        "triangle opened the gripper"
    );
    assert!(last.1.unwrap().arms[1].clutch);
}

/// Points on a sphere (centre c, radius r) swept in two planes, as a straight arm does.
fn two_plane_sweep(c: Vector3<f64>, r: f64) -> Vec<Vector3<f64>> {
    let mut pts = Vec::new();
    for k in 0..60 {
        let a = -0.8 + 1.6 * k as f64 / 59.0;
        pts.push(c + Vector3::new(a.cos(), 0.0, a.sin()) * r); // up and down
    }
    for k in 0..60 {
        let a = -0.8 + 1.6 * k as f64 / 59.0;
        pts.push(c + Vector3::new(a.cos(), a.sin(), 0.0) * r); // left and right
    }
    pts
}

#[test]
fn the_human_mapping_calibrates_from_a_sweep_and_maps_the_sphere_onto_the_reach() {
    let mut rig = Rig::new(TrackerMapping::Reference);
    let c = Vector3::new(0.0, -0.2, 1.4);
    // One plane only: refused with the reason, the sweep continues.
    rig.hands[1].p = two_plane_sweep(c, 0.6)[0];
    rig.tick();
    rig.actions.push(CoreAction::Calibrate(Side::Right));
    rig.tick();
    for p in two_plane_sweep(c, 0.6).into_iter().take(60) {
        rig.hands[1].p = p;
        rig.tick();
    }
    let (_, s) = rig.tick();
    let sw = s.tracker.as_ref().unwrap().sweep.clone().unwrap();
    assert!(sw.samples >= 50 && !sw.ok, "{sw:?}");
    rig.actions.push(CoreAction::CalibrateAccept);
    let (cmd, s) = rig.tick();
    assert!(cmd
        .messages
        .iter()
        .any(|m| m.text.starts_with("Calibration refused")));
    assert!(
        s.tracker.as_ref().unwrap().sweep.is_some(),
        "keeps sweeping"
    );
    // The second plane: accepted, saved, used.
    for p in two_plane_sweep(c, 0.6).into_iter().skip(60) {
        rig.hands[1].p = p;
        rig.tick();
    }
    rig.actions.push(CoreAction::CalibrateAccept);
    let (cmd, s) = rig.tick();
    let saved = cmd.effects.iter().find_map(|e| match e {
        Effect::SaveCalibration(Side::Right, cal) => Some(*cal),
        _ => None,
    });
    let cal = saved.expect("saved");
    assert!((Vector3::from(cal.center) - c).norm() < 1e-6 && (cal.radius - 0.6).abs() < 1e-6);
    assert_eq!(s.tracker.as_ref().unwrap().calibrated, [false, true]);

    // Human mapping: the hand at u = (0.5, 0, 0.1) of its sphere → shoulder + 0.75·u, approached at
    // no more than tracker.max_linear_speed.
    rig.actions
        .push(CoreAction::SetMapping(TrackerMapping::Human));
    rig.hands[1].p = c + Vector3::new(0.5, 0.0, 0.1) * 0.6;
    rig.tick();
    rig.clutch(Button::R1, true);
    let max_step = TeleopConfig::default().tracker.max_linear_speed * 0.02;
    let mut last = trans(&rig.ee(Side::Right));
    for _ in 0..150 {
        let (_, s) = rig.tick();
        let p = trans(&rig.ee(Side::Right));
        assert!((p - last).norm() <= max_step + 1e-9, "ramped");
        last = p;
        assert_eq!(s.arms[1].clutch_note, None);
    }
    let want = Vector3::new(0.0, 0.0, 0.12705) + Vector3::new(0.5, 0.0, 0.1) * 0.75;
    assert!((last - want).norm() < 0.003, "{last:?} vs {want:?}");
    // The left arm is not calibrated: pressing its clutch holds it and says why.
    rig.clutch(Button::L1, true);
    let (_, s) = rig.tick();
    assert_eq!(s.arms[0].clutch_note, Some(ClutchHold::NotCalibrated));
}

#[test]
fn forward_reset_turns_the_hand_heading_into_robot_forward() {
    let mut rig = Rig::new(TrackerMapping::Reference);
    // The operator faces 0.5 rad left of the tracker's x axis.
    let yaw = 0.5;
    rig.hands[1].r = *Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).matrix();
    rig.tick();
    rig.actions.push(CoreAction::ForwardReset);
    let (c, s) = rig.tick();
    assert!((s.tracker.unwrap().frame_yaw + yaw).abs() < 1e-9);
    assert!(c
        .messages
        .iter()
        .any(|m| m.text.starts_with("Forward reset")));
    let e0 = rig.ee(Side::Right);
    rig.clutch(Button::R1, true);
    rig.tick();
    // Moving the hand along its own heading moves the EE along robot +x.
    let heading = Vector3::new(yaw.cos(), yaw.sin(), 0.0) * 0.06;
    rig.sweep_hand(Side::Right, heading.into(), 0.0, 0.6);
    rig.ticks(30);
    let d = trans(&rig.ee(Side::Right)) - trans(&e0);
    assert!((d - Vector3::new(0.06, 0.0, 0.0)).norm() < 0.003, "{d:?}");
}

#[test]
fn in_pad_mode_the_trackers_drive_nothing_and_l1_selects() {
    let mut rig = Rig::new(TrackerMapping::Reference);
    rig.st.set_input_mode(InputMode::Pad);
    rig.clutch(Button::L1, true);
    let q0 = rig.st.commanded_q();
    let (_, s) = rig.tick();
    assert_eq!(s.selected, untether::teleop::ArmSelection::Left);
    rig.sweep_hand(Side::Left, [0.05, 0.0, 0.0], 0.0, 0.3);
    assert_eq!(rig.st.commanded_q(), q0);
    assert!(s.tracker.is_none() && !s.arms[0].clutch);
}

/// The real binary, headless, with tracker lines in the script (pose_pub.py's format): the trace's
/// `input`, per-arm `clutch` and `sensors.<role>` fields, and what the arm did.
mod drive;
mod tap;

mod headless_runs {
    use super::super::headless::{arm, at, q6, run_script, run_script_env, t_of, vec3, Run};
    use crate::support::Script;
    use serde_json::Value;

    /// Keyframes of a hand pair at `p` (index +y, thumb −y of it, 6 cm apart, identity orientation).
    fn hand(s: Script, side: &str, t: f64, p: [f64; 3]) -> Script {
        let line = |role: &str, dy: f64| {
            format!(
                "{{\"t\":{t},\"sensor\":\"{side}_{role}\",\"p\":[{},{},{}],\"q\":[0,0,0,1]}}",
                p[0],
                p[1] + dy,
                p[2]
            )
        };
        s.raw(&line("index", 0.03)).raw(&line("thumb", -0.03))
    }

    fn target_at(r: &Run, t: f64) -> [f64; 3] {
        vec3(&arm(&r.ticks[at(r, t)], "right")["target"])
    }

    fn delta(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [b[0] - a[0], b[1] - a[1], b[2] - a[2]]
    }

    fn near(d: [f64; 3], want: [f64; 3], tol: f64) -> bool {
        (0..3).all(|i| (d[i] - want[i]).abs() <= tol)
    }

    fn state<'a>(tick: &'a Value, role: &str) -> &'a str {
        tick["sensors"][role]["state"].as_str().unwrap_or("absent")
    }

    #[test]
    fn a_hand_trace_moves_the_ee_under_the_clutch_freezes_on_release_and_reengages_without_a_jump()
    {
        let mut s = Script::new();
        for (t, p) in [
            (0.0, [0.30, -0.20, 1.10]),
            (1.0, [0.30, -0.20, 1.10]),
            (2.0, [0.38, -0.20, 1.07]), // engaged: +8 cm x, −3 cm z
            (4.5, [0.38, -0.20, 1.07]),
            (5.5, [0.38, -0.15, 1.07]), // released: +5 cm y
            (6.5, [0.38, -0.15, 1.07]),
            (7.5, [0.38, -0.15, 1.12]), // engaged again: +5 cm z
        ] {
            s = hand(s, "right", t, p);
        }
        let s = s
            .press(0.5, "r1")
            .release(4.0, "r1")
            .press(6.0, "r1")
            .end(9.0);
        let r = run_script(&s, &["--input", "tracker"]);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        let t0 = r.ticks[at(&r, 0.2)].clone();
        assert_eq!(t0["input"], "tracker");
        assert_eq!(state(&t0, "right_index"), "ok");
        assert_eq!(state(&t0, "right_thumb"), "ok");
        assert_eq!(arm(&r.ticks[at(&r, 1.5)], "right")["clutch"], true);
        assert_eq!(arm(&r.ticks[at(&r, 1.5)], "left")["clutch"], false);
        let d = delta(target_at(&r, 0.9), target_at(&r, 3.9));
        assert!(
            near(d, [0.08, 0.0, -0.03], 0.003),
            "engaged: target moved {d:?}"
        );
        let ee = |t: f64| vec3(&arm(&r.ticks[at(&r, t)], "right")["ee"]);
        let d_ee = delta(ee(0.9), ee(3.9));
        assert!(
            near(d_ee, [0.08, 0.0, -0.03], 0.01),
            "measured EE moved {d_ee:?}"
        );
        // Released from 4.0: the commanded joints stand still while the hand moves 5 cm.
        let q_rel = q6(&arm(&r.ticks[at(&r, 4.02)], "right")["q"]);
        for k in at(&r, 4.02)..at(&r, 5.98) {
            assert_eq!(
                q6(&arm(&r.ticks[k], "right")["q"]),
                q_rel,
                "moved while released at t = {}",
                t_of(&r.ticks[k])
            );
            assert_eq!(arm(&r.ticks[k], "right")["clutch"], false);
        }
        // Re-engaged at 6.0 with the hand 5 cm away from where it was: no jump (only the noise).
        let before = target_at(&r, 5.98);
        for k in at(&r, 6.0)..at(&r, 6.48) {
            let d = delta(before, vec3(&arm(&r.ticks[k], "right")["target"]));
            assert!(near(d, [0.0; 3], 0.003), "jump on re-engage: {d:?}");
        }
        let d = delta(target_at(&r, 6.48), target_at(&r, 8.5));
        assert!(near(d, [0.0, 0.0, 0.05], 0.003), "after re-engage {d:?}");
    }

    /// The first tick a fault shows in the trace, and the command holds from that tick on.
    fn held_from_detection(r: &Run, role: &str, fault: &str, until: f64) -> f64 {
        let k = r
            .ticks
            .iter()
            .position(|t| state(t, role) == fault)
            .unwrap_or_else(|| panic!("{role} never {fault}"));
        let q = q6(&arm(&r.ticks[k - 1], "right")["q"]);
        for tick in &r.ticks[k..at(r, until)] {
            assert_eq!(
                q6(&arm(tick, "right")["q"]),
                q,
                "{fault}: moved at t = {} (detected at {})",
                t_of(tick),
                t_of(&r.ticks[k])
            );
            assert_eq!(arm(tick, "right")["clutch"], false);
        }
        t_of(&r.ticks[k])
    }

    #[test]
    fn frozen_flipped_lost_and_stale_sensors_hold_the_arm_from_the_tick_they_are_seen() {
        for (fault, on, off, state_seen) in [
            (
                "freeze",
                "{\"t\":2.0,\"sensor\":\"right_index\",\"freeze\":true}",
                "{\"t\":3.0,\"sensor\":\"right_index\",\"freeze\":false}",
                "frozen",
            ),
            (
                "flip",
                "{\"t\":2.0,\"sensor\":\"right_index\",\"flip\":true}",
                "{\"t\":3.0,\"sensor\":\"right_index\",\"flip\":false}",
                "flipped",
            ),
            (
                "lost",
                "{\"t\":2.0,\"sensor\":\"right_thumb\",\"lost\":true}",
                "{\"t\":3.5,\"sensor\":\"right_thumb\",\"found\":true}",
                "stale",
            ),
        ] {
            // The hand keeps moving forward from 1 s to 6 s; the clutch is held from 0.5 s to 4.5 s.
            let mut s = hand(Script::new(), "right", 0.0, [0.30, -0.2, 1.1]);
            s = hand(s, "right", 1.0, [0.30, -0.2, 1.1]);
            s = hand(s, "right", 6.0, [0.40, -0.2, 1.1]);
            let s = s
                .raw(on)
                .raw(off)
                .press(0.5, "r1")
                .release(4.5, "r1")
                .press(5.0, "r1")
                .end(6.5);
            let r = run_script(&s, &["--input", "tracker"]);
            assert_eq!(r.code, Some(0), "{}", r.stderr);
            let role = if fault == "lost" {
                "right_thumb"
            } else {
                "right_index"
            };
            let seen = held_from_detection(&r, role, state_seen, 4.5);
            assert!(seen < 2.0 + 0.2, "{fault}: seen at {seen}");
            if fault == "lost" {
                // …and it goes on to lost after 1 s without samples.
                assert_eq!(state(&r.ticks[at(&r, 3.1)], role), "lost");
            }
            let said = r
                .messages
                .iter()
                .any(|(_, m)| m.starts_with(&format!("RIGHT arm holding: {role} {state_seen}")));
            assert!(said, "{fault}: {:?}", r.messages);
            // Pressed again at 5.0 (the sensor is fine by then): it follows again, without a jump.
            let before = target_at(&r, 4.98);
            let d = delta(before, target_at(&r, 5.06));
            assert!(near(d, [0.0; 3], 0.003), "{fault}: jump {d:?}");
            assert!(
                target_at(&r, 6.4)[0] > before[0] + 0.01,
                "{fault}: follows again"
            );
        }
    }

    /// The calibration flow headless: a straight-arm sweep in two planes, accepted, saved for the
    /// operator; a second session with `--mapping human` loads it and maps the hand onto the reach.
    #[test]
    fn a_calibration_is_saved_for_the_operator_and_used_by_the_next_session() {
        let data = tempfile::tempdir().unwrap();
        let env = [("XDG_DATA_HOME", data.path())];
        let (c, radius) = ([0.0, -0.2, 1.4], 0.62);
        let mut s = Script::new().raw("{\"t\":0.3,\"action\":\"calibrate\",\"arg\":\"right\"}");
        let mut t = 0.0;
        // Each plane from straight ahead: up to +0.8 rad, down to −0.8, back ahead (the arm stays on
        // its sphere between the planes, as a straight arm does).
        let path: Vec<f64> = (0..=20)
            .map(|k| 0.04 * k as f64)
            .chain((0..=40).map(|k| 0.8 - 0.04 * k as f64))
            .chain((0..=20).map(|k| -0.8 + 0.04 * k as f64))
            .collect();
        for plane in 0..2 {
            for &a in &path {
                let u = if plane == 0 {
                    [a.cos(), 0.0, a.sin()]
                } else {
                    [a.cos(), a.sin(), 0.0]
                };
                let p = [
                    c[0] + radius * u[0],
                    c[1] + radius * u[1],
                    c[2] + radius * u[2],
                ];
                s = hand(s, "right", 0.5 + t, p);
                t += 0.05;
            }
        }
        let s = s
            .raw(&format!(
                "{{\"t\":{},\"action\":\"calibrate_accept\"}}",
                0.6 + t
            ))
            .end(1.0 + t);
        let r = run_script_env(&s, &["--input", "tracker", "--operator", "ada"], &env);
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        assert!(
            r.messages
                .iter()
                .any(|(_, m)| m.starts_with("RIGHT arm calibrated")),
            "{:?}",
            r.messages
        );
        let file = data.path().join("untether/operators/ada.toml");
        let saved: toml::Table = std::fs::read_to_string(&file)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()))
            .parse()
            .unwrap();
        let right = saved["right"].as_table().unwrap();
        let center: Vec<f64> = right["center"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_float().unwrap())
            .collect();
        let rad = right["radius"].as_float().unwrap();
        assert!(
            (0..3).all(|i| (center[i] - c[i]).abs() < 0.005) && (rad - radius).abs() < 0.005,
            "{center:?} {rad}"
        );
        assert!(saved.get("left").is_none());

        // Next session, human mapping: the hand at u = (0.5, 0, 0.1) → shoulder + 0.75·u.
        let u = [0.5, 0.0, 0.1];
        let p = [c[0] + radius * u[0], c[1], c[2] + radius * u[2]];
        let s = hand(Script::new(), "right", 0.0, p)
            .press(0.5, "r1")
            .end(3.0);
        let r = run_script_env(
            &s,
            &[
                "--input",
                "tracker",
                "--mapping",
                "human",
                "--operator",
                "ada",
            ],
            &env,
        );
        assert_eq!(r.code, Some(0), "{}", r.stderr);
        let want = [0.375, 0.0, 0.12705 + 0.075];
        let got = target_at(&r, 2.9);
        assert!(near(got, want, 0.005), "{got:?} vs {want:?}");
        assert!(
            !r.messages.iter().any(|(_, m)| m.contains("not calibrated")),
            "{:?}",
            r.messages
        );
    }
}
