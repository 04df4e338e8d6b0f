//! Drive mode (issue 12, SPEC §6 "Driving") through the pure core: the foot tap (as the tracker source
//! reports it) and the button toggle Arm ↔ Drive and the arms hold in Drive; the stencil's 7-point
//! calibration; every stencil zone and the thumbs-up tilt and yaw give the expected base command, only
//! after 0.3 s of persistence and only under the deadman; release, leaving the board and stale input
//! stop the base at once; the tap routines' buttons become effects for the detector.

use super::*;
use untether::teleop::config::DriveMapping;
use untether::teleop::{
    Axis, OperateMode, StencilPoints, StencilZone, TapCommand, TapOutcome, TapRoutine,
};

fn sgn(x: f64) -> f64 {
    if x == 0.0 {
        0.0
    } else {
        x.signum()
    }
}

/// The board of the stencil tests: 40 × 30 cm, level at z = 0.8 m, forward along robot x; the turn
/// spots on the floor.
const BOARD: [[f64; 3]; 7] = [
    [0.50, 0.0, 0.80],
    [0.70, 0.0, 0.80],
    [0.30, 0.0, 0.80],
    [0.50, 0.15, 0.80],
    [0.50, -0.15, 0.80],
    [0.20, 0.30, 0.0],
    [0.20, -0.30, 0.0],
];

fn foot_at(p: [f64; 3]) -> SensorReading {
    SensorReading {
        p,
        q: [0.0, 0.0, 0.0, 1.0],
        state: SensorState::Ok,
        age: 0.004,
        rate_hz: 120.0,
        count: 0,
    }
}

impl Rig {
    /// Puts the right index fingertip at `tip` (robot frame).
    fn tip_at(&mut self, tip: [f64; 3]) {
        let h = &mut self.hands[1];
        h.p = Vector3::from(tip) - h.r * Vector3::new(0.0, h.pinch / 2.0, 0.0);
    }
    fn tap(&mut self, detections: u64) {
        let mut t = self.tap.unwrap_or(TapStatus {
            routine: TapRoutine::Operational,
            template_samples: 150,
            enabled: true,
            ..TapStatus::default()
        });
        t.detections = detections;
        t.score = 0.93;
        self.tap = Some(t);
    }
    fn act(&mut self, a: CoreAction) -> (Commands, TeleopStatus) {
        self.actions.push(a);
        self.tick()
    }
    /// Runs the 7-point calibration with the fingertip and the foot on the board's points.
    fn calibrate_stencil(&mut self, points: [[f64; 3]; 7]) -> Vec<Effect> {
        let mut fx = Vec::new();
        self.act(CoreAction::StencilCalibrate);
        for (k, p) in points.iter().enumerate() {
            if k < 5 {
                self.tip_at(*p);
            } else {
                self.foot = Some(foot_at(*p));
            }
            self.tick();
            let (c, s) = self.act(CoreAction::CalibrateAccept);
            fx.extend(c.effects);
            let calib = s.tracker.as_ref().unwrap().stencil_calib.clone();
            if k < 6 {
                assert_eq!(calib.map(|c| c.step), Some(k + 1), "{:?}", c.messages);
            }
        }
        // The foot back in the middle, off the spots.
        self.foot = Some(foot_at([0.0, 0.0, 0.0]));
        fx
    }
}

fn drive_rig() -> Rig {
    let mut rig = Rig::new(TrackerMapping::Reference);
    rig.foot = Some(foot_at([0.0, 0.0, 0.0]));
    rig.ticks(3);
    rig
}

#[test]
fn a_tap_or_the_button_toggles_drive_mode_and_the_arms_hold_in_it() {
    let mut rig = drive_rig();
    rig.tap(0);
    rig.ticks(2);
    // Engage the right clutch and move: the arm follows.
    rig.clutch(Button::R1, true);
    rig.sweep_hand(Side::Right, [0.05, 0.0, 0.0], 0.0, 0.5);
    let q_moving = rig.st.commanded_q()[1];
    // A detection: Drive on that tick, the arm stops where it was commanded.
    rig.tap(1);
    let (c, s) = rig.tick();
    assert_eq!(s.mode, OperateMode::Drive);
    assert!(
        c.messages
            .iter()
            .any(|m| m.text.contains("Drive mode (foot tap")),
        "{:?}",
        c.messages
    );
    let q_held = rig.st.commanded_q()[1];
    assert!(
        (Vector6::from(q_held) - Vector6::from(q_moving)).amax() < 0.02,
        "no snap on entering Drive"
    );
    // In Drive the hand moves, the clutch is still held: the arms stay put.
    rig.sweep_hand(Side::Right, [0.08, 0.05, 0.0], 0.0, 0.6);
    assert_eq!(rig.st.commanded_q()[1], q_held, "the arms hold in Drive");
    let (_, s) = rig.tick();
    assert_eq!(s.arms[1].clutch_note, Some(ClutchHold::Driving));
    // The same detection count again is not a new tap.
    rig.ticks(10);
    assert_eq!(rig.st.mode(), OperateMode::Drive);
    // The next tap: back to Arm; the clutch must be pressed again before the arm follows.
    rig.tap(2);
    let (_, s) = rig.tick();
    assert_eq!(s.mode, OperateMode::Arm);
    rig.sweep_hand(Side::Right, [0.03, 0.0, 0.0], 0.0, 0.3);
    assert_eq!(
        rig.st.commanded_q()[1],
        q_held,
        "needs a fresh clutch press"
    );
    rig.clutch(Button::R1, false);
    rig.tick();
    rig.clutch(Button::R1, true);
    rig.sweep_hand(Side::Right, [0.05, 0.0, 0.0], 0.0, 0.5);
    assert_ne!(
        rig.st.commanded_q()[1],
        q_held,
        "follows again after re-engaging"
    );
    // The keyboard and the pad toggle too (b / L3).
    let (_, s) = rig.act(CoreAction::ToggleDrive);
    assert_eq!(s.mode, OperateMode::Drive);
    rig.pad.buttons.set(Button::L3, true);
    let (_, s) = rig.tick();
    assert_eq!(s.mode, OperateMode::Arm);
    rig.pad.buttons.set(Button::L3, false);
    rig.tick();
}

#[test]
fn a_tap_while_stopped_or_on_the_first_report_does_not_toggle() {
    let mut rig = drive_rig();
    // A source that already counted 7 detections before the core started: not a new tap.
    rig.tap(7);
    let (_, s) = rig.tick();
    assert_eq!(s.mode, OperateMode::Arm);
    rig.act(CoreAction::Stop);
    rig.tap(8);
    let (_, s) = rig.tick();
    assert_eq!(
        s.mode,
        OperateMode::Arm,
        "a stopped robot does not change mode"
    );
}

#[test]
fn the_stencil_calibrates_from_seven_points_and_is_saved() {
    let mut rig = drive_rig();
    let fx = rig.calibrate_stencil(BOARD);
    let saved: Vec<_> = fx
        .iter()
        .filter_map(|e| match e {
            Effect::SaveStencil(p) => Some(*p),
            _ => None,
        })
        .collect();
    assert_eq!(saved.len(), 1, "{fx:?}");
    for (got, want) in saved[0].points.iter().zip(BOARD) {
        assert!(
            (Vector3::from(*got) - Vector3::from(want)).norm() < 1e-9,
            "{got:?} {want:?}"
        );
    }
    let (_, s) = rig.tick();
    let tr = s.tracker.unwrap();
    assert!(tr.stencil && tr.stencil_calib.is_none());

    // A board whose left and right bounds coincide is refused with what to redo, and the
    // calibration starts again from the first point.
    let mut bad = BOARD;
    bad[4] = bad[3];
    let mut rig = drive_rig();
    rig.act(CoreAction::StencilCalibrate);
    let mut last = Vec::new();
    for (k, p) in bad.iter().enumerate() {
        if k < 5 {
            rig.tip_at(*p);
        } else {
            rig.foot = Some(foot_at(*p));
        }
        rig.tick();
        let (c, _) = rig.act(CoreAction::CalibrateAccept);
        assert!(!c
            .effects
            .iter()
            .any(|e| matches!(e, Effect::SaveStencil(_))));
        last = c.messages;
    }
    assert!(
        last.iter()
            .any(|m| m.text.contains("left and right bounds")),
        "{last:?}"
    );
    let (_, s) = rig.tick();
    assert_eq!(
        s.tracker.unwrap().stencil_calib.map(|c| c.step),
        Some(0),
        "starts over"
    );
    // A profile's broken stencil is refused by set_stencil.
    assert!(rig
        .st
        .set_stencil(Some(StencilPoints { points: bad }))
        .is_err());

    // A point whose sensor is bad is not taken.
    let mut rig = drive_rig();
    rig.act(CoreAction::StencilCalibrate);
    rig.hands[1].state = SensorState::Frozen;
    let (c, s) = rig.act(CoreAction::CalibrateAccept);
    assert!(c.messages.iter().any(|m| m.text.contains("not taken")));
    assert_eq!(s.tracker.unwrap().stencil_calib.map(|c| c.step), Some(0));
}

/// Base command after holding the fingertip at `tip` for `secs` in Drive mode with the deadman.
fn drive_for(rig: &mut Rig, tip: [f64; 3], secs: f64) -> Vec<(f64, f64)> {
    rig.tip_at(tip);
    let n = (secs / 0.02).round() as usize;
    (0..n)
        .map(|_| {
            let (c, _) = rig.tick();
            (c.base.v, c.base.w)
        })
        .collect()
}

fn stencil_drive_rig() -> Rig {
    let mut rig = drive_rig();
    rig.calibrate_stencil(BOARD);
    rig.tip_at(BOARD[0]);
    rig.act(CoreAction::ToggleDrive);
    rig.pad.buttons.set(Button::L2, true);
    rig.ticks(2);
    rig
}

#[test]
fn every_stencil_zone_drives_the_base_as_printed_after_the_persistence() {
    // (fingertip, expected sign of v, of w, zone)
    let cases = [
        ([0.52, 0.01, 0.80], 0.0, 0.0, StencilZone::Centre),
        ([0.68, 0.0, 0.80], 1.0, 0.0, StencilZone::Band),
        ([0.32, 0.0, 0.80], -1.0, 0.0, StencilZone::Band),
        ([0.50, 0.13, 0.80], 0.0, 1.0, StencilZone::Band),
        ([0.50, -0.13, 0.80], 0.0, -1.0, StencilZone::Band),
        ([0.68, 0.13, 0.80], 1.0, 1.0, StencilZone::Corner),
        ([0.68, -0.13, 0.80], 1.0, -1.0, StencilZone::Corner),
        ([0.32, 0.13, 0.80], -1.0, 1.0, StencilZone::Corner),
        ([0.32, -0.13, 0.80], -1.0, -1.0, StencilZone::Corner),
    ];
    for (tip, sv, sw, zone) in cases {
        let mut rig = stencil_drive_rig();
        let out = drive_for(&mut rig, tip, 1.5);
        let (_, s) = rig.tick();
        let d = s.drive.clone().unwrap();
        assert_eq!(d.zone, Some(zone), "{tip:?}");
        assert_eq!(d.mapping, DriveMapping::Stencil);
        // Nothing moves for the first 0.3 s (the first tick starts the wait, 15 more pass it).
        for (k, (v, w)) in out.iter().take(15).enumerate() {
            assert_eq!((*v, *w), (0.0, 0.0), "{tip:?} tick {k}: moved before 0.3 s");
        }
        let (v, w) = *out.last().unwrap();
        assert_eq!(sgn(v), sv, "{tip:?}: v {v}");
        assert_eq!(sgn(w), sw, "{tip:?}: w {w}");
        // Within the base limits (50 % speed gain).
        assert!(v.abs() <= 0.2 * 0.5 + 1e-12 && w.abs() <= 0.4 * 0.5 + 1e-12);
        if sv != 0.0 || sw != 0.0 {
            assert!(d.active);
        }
    }
}

#[test]
fn the_foot_on_a_turn_spot_turns_the_base_in_place() {
    let mut rig = stencil_drive_rig();
    rig.foot = Some(foot_at([0.21, 0.29, 0.01]));
    let out = drive_for(&mut rig, [0.52, 0.0, 0.80], 1.0);
    let (v, w) = *out.last().unwrap();
    assert_eq!(v, 0.0);
    assert!(w > 0.1, "turns left: {w}");
    rig.foot = Some(foot_at([0.19, -0.31, 0.0]));
    let out = drive_for(&mut rig, [0.52, 0.0, 0.80], 2.0);
    assert!(out.last().unwrap().1 < -0.1);
}

#[test]
fn release_leaving_the_board_and_stale_input_stop_the_base_at_once() {
    let fwd = [0.68, 0.0, 0.80];
    // Deadman released: zero on that tick.
    let mut rig = stencil_drive_rig();
    let out = drive_for(&mut rig, fwd, 1.5);
    assert!(out.last().unwrap().0 > 0.05);
    rig.pad.buttons.set(Button::L2, false);
    let (c, s) = rig.tick();
    assert_eq!((c.base.v, c.base.w), (0.0, 0.0));
    assert!(!s.base.deadman);
    // Without the deadman the stencil drives nothing at all.
    assert!(drive_for(&mut rig, fwd, 1.0)
        .iter()
        .all(|b| *b == (0.0, 0.0)));

    // The fingertip lifted off the board (5 cm): zero on that tick, with the reason.
    let mut rig = stencil_drive_rig();
    drive_for(&mut rig, fwd, 1.5);
    rig.tip_at([0.68, 0.0, 0.85]);
    let (c, s) = rig.tick();
    assert_eq!((c.base.v, c.base.w), (0.0, 0.0));
    let d = s.drive.unwrap();
    assert_eq!(d.zone, Some(StencilZone::Off));
    assert!(d.note.unwrap().contains("off the board"));
    // Back on: the persistence starts again.
    let out = drive_for(&mut rig, fwd, 0.2);
    assert!(out.iter().all(|b| *b == (0.0, 0.0)));

    // A bad hand sensor: zero on that tick.
    let mut rig = stencil_drive_rig();
    drive_for(&mut rig, fwd, 1.5);
    rig.hands[1].state = SensorState::Flipped;
    let (c, s) = rig.tick();
    assert_eq!((c.base.v, c.base.w), (0.0, 0.0));
    assert!(s.drive.unwrap().note.unwrap().contains("flipped"));

    // Stale input: zero, and leaving Drive mode zeroes it too.
    let mut rig = stencil_drive_rig();
    drive_for(&mut rig, fwd, 1.5);
    rig.now += 0.02;
    let input = InputSnapshot {
        pad: rig.pad,
        stamp: Some(rig.now - 0.5),
        actions: Vec::new(),
        tracker: Some(rig.snapshot()),
    };
    let (c, _) = step(&mut rig.st, &input, &Feedback::default(), rig.now);
    assert_eq!((c.base.v, c.base.w), (0.0, 0.0));
    let mut rig = stencil_drive_rig();
    drive_for(&mut rig, fwd, 1.5);
    let (c, s) = rig.act(CoreAction::ToggleDrive);
    assert_eq!(s.mode, OperateMode::Arm);
    assert_eq!((c.base.v, c.base.w), (0.0, 0.0));
}

#[test]
fn without_a_stencil_drive_mode_says_how_to_calibrate_and_does_not_move() {
    let mut rig = drive_rig();
    rig.act(CoreAction::ToggleDrive);
    rig.pad.buttons.set(Button::L2, true);
    let out = drive_for(&mut rig, [0.68, 0.0, 0.80], 1.0);
    assert!(out.iter().all(|b| *b == (0.0, 0.0)));
    let (_, s) = rig.tick();
    assert!(s
        .drive
        .unwrap()
        .note
        .unwrap()
        .contains("not calibrated: press S"));
    // The sticks (L2 + right stick) still drive the base in Drive mode.
    rig.pad.axes[Axis::RightY.index()] = 1.0;
    let (c, _) = rig.ticks(20);
    assert!(c.base.v > 0.0);
}

/// A thumbs-up of the right hand: the fist turned `yaw` about vertical, then the thumb tilted `tilt`
/// rad towards robot +x from vertical.
fn thumbs(rig: &mut Rig, tilt: f64, yaw: f64) {
    // Hand frame: ŷ (index − thumb) points down the thumb; x̂ is the fist's heading.
    let up = Rotation3::from_axis_angle(&Vector3::y_axis(), tilt)
        * Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    let y = up * Vector3::new(0.0, 0.0, -1.0);
    let x = up * Vector3::new(1.0, 0.0, 0.0);
    let z = x.cross(&y);
    rig.hands[1].r = Matrix3::from_columns(&[x, y, z]);
}

#[test]
fn thumbs_up_tilt_drives_and_its_yaw_since_drive_was_entered_turns() {
    let mut rig = drive_rig();
    rig.act(CoreAction::SetDriveMapping(DriveMapping::ThumbsUp));
    // Entered with the fist turned 1 rad: that heading is the reference.
    thumbs(&mut rig, 0.0, 1.0);
    rig.tick();
    rig.act(CoreAction::ToggleDrive);
    rig.pad.buttons.set(Button::L2, true);
    let (c, _) = rig.ticks(30);
    assert_eq!((c.base.v, c.base.w), (0.0, 0.0), "upright and unturned");
    // Tilt forward 30°: forward, after the persistence.
    thumbs(&mut rig, 30f64.to_radians(), 1.0);
    let (c, s) = rig.tick();
    assert_eq!(c.base.v, 0.0);
    let d = s.drive.unwrap();
    assert!(
        (d.v - (30.0 - 10.0) / 30.0).abs() < 1e-6 && d.w.abs() < 1e-9,
        "{d:?}"
    );
    let (c, _) = rig.ticks(40);
    assert!(c.base.v > 0.0 && c.base.w == 0.0, "{:?}", c.base);
    // Tilted back: backward (a new direction waits again).
    thumbs(&mut rig, -30f64.to_radians(), 1.0);
    let (c, _) = rig.ticks(80);
    assert!(c.base.v < 0.0);
    // Upright, turned 30° left of the reference: turns left; right: turns right.
    thumbs(&mut rig, 0.0, 1.0 + 30f64.to_radians());
    let (c, _) = rig.ticks(80);
    assert!(c.base.w > 0.0 && c.base.v.abs() < 1e-9, "{:?}", c.base);
    thumbs(&mut rig, 0.0, 1.0 - 30f64.to_radians());
    let (c, _) = rig.ticks(80);
    assert!(c.base.w < 0.0);
    // A flat hand is not a thumbs-up: zero at once.
    thumbs(&mut rig, 80f64.to_radians(), 1.0);
    let (c, s) = rig.tick();
    assert_eq!((c.base.v, c.base.w), (0.0, 0.0));
    assert!(s.drive.unwrap().note.unwrap().contains("thumbs-up"));
}

#[test]
fn the_tap_routine_buttons_become_detector_commands_and_outcomes_are_told() {
    let mut rig = drive_rig();
    rig.tap(0);
    rig.tick();
    let taps = |c: &Commands| -> Vec<TapCommand> {
        c.effects
            .iter()
            .filter_map(|e| match e {
                Effect::Tap(t) => Some(*t),
                _ => None,
            })
            .collect()
    };
    rig.pad.buttons.set(Button::DpadLeft, true);
    let (c, _) = rig.tick();
    assert_eq!(taps(&c), vec![TapCommand::StartRecord]);
    let (c, _) = rig.ticks(20);
    assert!(taps(&c).is_empty(), "one command per edge");
    rig.pad.buttons.set(Button::DpadLeft, false);
    let (c, _) = rig.tick();
    assert_eq!(taps(&c), vec![TapCommand::StopRecord]);
    // The detector tells its outcome once.
    let mut t = rig.tap.unwrap();
    t.outcome = Some(TapOutcome::Recorded {
        samples: 160,
        seconds: 1.33,
    });
    t.outcome_seq = 1;
    rig.tap = Some(t);
    let (c, _) = rig.tick();
    assert!(c
        .messages
        .iter()
        .any(|m| m.text.contains("Tap template recorded")));
    let (c, _) = rig.tick();
    assert!(!c.messages.iter().any(|m| m.text.contains("Tap template")));
    // The keyboard latches: P starts the test, P again stops it.
    let (c, _) = rig.act(CoreAction::TapTest);
    assert_eq!(taps(&c), vec![TapCommand::StartTest]);
    let (c, _) = rig.act(CoreAction::TapTest);
    assert_eq!(taps(&c), vec![TapCommand::StopTest]);
    // Stale input releases a held routine button like any other.
    rig.pad.buttons.set(Button::DpadRight, true);
    let (c, _) = rig.tick();
    assert_eq!(taps(&c), vec![TapCommand::StartTest]);
    rig.now += 0.02;
    let input = InputSnapshot {
        pad: rig.pad,
        stamp: None,
        actions: Vec::new(),
        tracker: Some(rig.snapshot()),
    };
    let (c, _) = step(&mut rig.st, &input, &Feedback::default(), rig.now);
    assert_eq!(taps(&c), vec![TapCommand::StopTest]);
}
