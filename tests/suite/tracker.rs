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
    PadState, SensorReading, SensorRole, SensorState, Side, TeleopConfig, TeleopState,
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
