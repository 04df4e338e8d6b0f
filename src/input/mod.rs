//! Input devices: everything the operator does arrives as an `InputSnapshot` (a virtual PS4 pad plus
//! one-shot actions). Keyboard, gilrs gamepads and headless scripts (and ROS `/joy`, which lives in
//! `robot::ros2::joy`) implement `InputDevice`; the control loop polls each device once per tick and
//! merges them (`merge`). Local devices only: no ROS, no UI; the keymap's pad section comes from `keymap`.

pub mod gamepad;
pub mod gesture;
pub mod keyboard;
pub mod script;
pub mod tracker;

use crate::teleop::config::InputConfig;
use crate::teleop::{CoreAction, InputSnapshot, PadState, TapCommand};

/// Connection state of a device, for the console's device list.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceState {
    Connected,
    /// Present but nothing heard recently (the console shows it dim).
    Idle,
    /// The device was lost (unplugged pad, dead publisher, closed script); it contributes nothing.
    Lost,
    /// Never seen (e.g. no gamepad on this machine).
    Absent,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceStatus {
    pub name: String,
    pub state: DeviceState,
    /// Free text for the console, e.g. "DualShock 4 (hidraw)", "release events", "auto-repeat hold".
    pub detail: String,
}

pub trait InputDevice: Send {
    /// This tick's snapshot. Never blocks. `now` is the loop's clock (s).
    fn snapshot(&mut self, now: f64) -> InputSnapshot;
    fn status(&self) -> DeviceStatus;

    /// True once the device asks the session to end (a script's `end`, or its last event plus a short
    /// linger). Live devices never end a session by themselves.
    fn ended(&self) -> bool {
        false
    }

    /// Faults for the simulated robot that came due since the last call (headless scripts' `"sim"`
    /// lines); the control loop hands each to `Robot::inject`. Live devices have none.
    fn take_faults(&mut self) -> Vec<script::SimFault> {
        Vec::new()
    }

    /// The core's tap-detector routine commands (record / test), for a device that carries the foot
    /// sensor; others ignore them.
    fn tap(&mut self, _cmd: TapCommand, _now: f64) {}

    /// Runs the foot-tap detector (with a saved, tested template, operational at once) on the foot
    /// sensor of a device that carries one; others ignore it.
    fn tap_setup(&mut self, _cfg: gesture::TapConfig, _template: Option<gesture::TapTemplate>) {}

    /// What reached the device's tracker bank before its last snapshot (its samples and tap commands,
    /// in order, and the time the snapshot was judged at), once: the input log keeps it so a re-run
    /// judges the sensors again. Devices without trackers have none.
    fn take_tracker_log(&mut self) -> Option<tracker::BankLog> {
        None
    }

    /// A tap template that just passed its test, once (the app saves it in the operator file).
    fn take_tap_template(&mut self) -> Option<gesture::TapTemplate> {
        None
    }

    /// The wrist F/T samples this device plays per arm at `now` (headless scripts' `"wrench"` lines);
    /// the runtime puts them into `Feedback::wrench` where the robot has none. Live devices have none.
    fn wrench(&self, _now: f64) -> [Option<crate::teleop::WrenchReading>; 2] {
        [None, None]
    }
}

/// Merges the snapshots of every device polled each tick into the one the core sees.
///
/// A device whose stamp is missing or older than `staleness_s` contributes no pad state (its held
/// buttons and sticks are ignored). Among live devices buttons are OR-ed and each axis takes the value
/// of largest magnitude. The stamp is the freshest one reported (a stale one if no device is live, so
/// the core sees staleness; `None` if no device reports one). One-shot actions are events that arrived
/// since the last tick and are kept from every device, in device order. Tracker sensors come from the
/// first device that has them (one tracker source per session); their health is their own, so a
/// tracker device never counts as driving the pad.
///
/// One memory (review C3): a device that was *driving* (live, with a button held or a stick beyond the
/// deadzone) and then goes stale or lost makes the whole merged input stale (stamp `None`: arms hold,
/// base zero, home moves pause, "Input lost or stale") even while another device such as the keyboard
/// is live: what the lost device drove must not continue on the other's word. That lasts until the
/// device is live again, or until the operator presses stop (`CoreAction::Stop`) on a live device,
/// which takes over. Devices are told apart by their position in `snaps` (fixed for a session).
#[derive(Debug, Clone, PartialEq)]
pub struct InputMerge {
    staleness_s: f64,
    deadzone: f64,
    /// Per device: live and off neutral on the last tick.
    driving: Vec<bool>,
    /// Per device: lost while driving and not back yet.
    holding: Vec<bool>,
}

impl InputMerge {
    pub fn new(input: &InputConfig) -> InputMerge {
        InputMerge {
            staleness_s: input.staleness_s,
            deadzone: input.deadzone,
            driving: Vec::new(),
            holding: Vec::new(),
        }
    }

    /// Positions of the devices whose loss holds the input now.
    pub fn holding(&self) -> Vec<usize> {
        (0..self.holding.len())
            .filter(|&i| self.holding[i])
            .collect()
    }

    fn off_neutral(&self, pad: &PadState) -> bool {
        pad.buttons.0 != 0 || pad.axes.iter().any(|v| !(v.abs() <= self.deadzone))
    }

    pub fn merge(&mut self, snaps: &[InputSnapshot], now: f64) -> InputSnapshot {
        self.driving.resize(snaps.len(), false);
        self.holding.resize(snaps.len(), false);
        let mut out = InputSnapshot::default();
        for (i, s) in snaps.iter().enumerate() {
            out.actions.extend(s.actions.iter().copied());
            let live = s.stamp.is_some_and(|stamp| now - stamp <= self.staleness_s);
            if live {
                self.holding[i] = false;
                self.driving[i] = self.off_neutral(&s.pad);
            } else {
                if self.driving[i] {
                    self.holding[i] = true;
                }
                self.driving[i] = false;
            }
            if out.tracker.is_none() {
                out.tracker = s.tracker;
            }
            let Some(stamp) = s.stamp else { continue };
            if out.stamp.is_none_or(|best| stamp > best) {
                out.stamp = Some(stamp);
            }
            if !live {
                continue;
            }
            out.pad.buttons.0 |= s.pad.buttons.0;
            for (m, v) in out.pad.axes.iter_mut().zip(s.pad.axes) {
                if v.abs() > m.abs() {
                    *m = v;
                }
            }
        }
        if out.actions.contains(&CoreAction::Stop) {
            self.holding.iter_mut().for_each(|h| *h = false);
        }
        if self.holding.iter().any(|h| *h) {
            out.pad = PadState::default();
            out.stamp = None;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::{ArmSelection, Axis, Button, TeleopConfig};

    fn merge(snaps: &[InputSnapshot], now: f64, staleness_s: f64) -> InputSnapshot {
        let mut input = TeleopConfig::default().input;
        input.staleness_s = staleness_s;
        InputMerge::new(&input).merge(snaps, now)
    }

    fn snap(stamp: Option<f64>, buttons: &[Button], axes: [f64; 4]) -> InputSnapshot {
        let mut s = InputSnapshot {
            stamp,
            ..Default::default()
        };
        for b in buttons {
            s.pad.buttons.set(*b, true);
        }
        s.pad.axes = axes;
        s
    }

    #[test]
    fn live_devices_or_buttons_and_take_the_largest_axis() {
        let mut a = snap(Some(0.99), &[Button::L2], [0.3, -0.9, 0.0, 0.0]);
        a.actions.push(CoreAction::SpeedUp);
        let mut b = snap(Some(1.0), &[Button::R1], [-0.5, 0.2, 0.0, 0.1]);
        b.actions.push(CoreAction::SelectArm(ArmSelection::Left));
        let m = merge(&[a, b], 1.0, 0.15);
        assert!(m.pad.held(Button::L2) && m.pad.held(Button::R1));
        assert_eq!(m.pad.axis(Axis::LeftX), -0.5);
        assert_eq!(m.pad.axis(Axis::LeftY), -0.9);
        assert_eq!(m.pad.axis(Axis::RightY), 0.1);
        assert_eq!(m.stamp, Some(1.0));
        assert_eq!(
            m.actions,
            vec![
                CoreAction::SpeedUp,
                CoreAction::SelectArm(ArmSelection::Left)
            ]
        );
    }

    #[test]
    fn a_stale_or_lost_device_contributes_no_pad_state() {
        let stale = snap(Some(0.5), &[Button::L2], [1.0, 1.0, 1.0, 1.0]);
        let lost = snap(None, &[Button::R2], [1.0, 1.0, 1.0, 1.0]);
        let live = snap(Some(1.0), &[], [0.0, 0.2, 0.0, 0.0]);
        let m = merge(&[stale.clone(), lost.clone(), live], 1.0, 0.15);
        assert_eq!(m.pad.buttons.0, 0);
        assert_eq!(m.pad.axes, [0.0, 0.2, 0.0, 0.0]);
        // Only stale devices: the stale stamp passes through so the core sees staleness.
        let m = merge(&[stale, lost.clone()], 1.0, 0.15);
        assert_eq!(m.stamp, Some(0.5));
        assert_eq!(m.pad.buttons.0, 0);
        assert_eq!(m.pad.axes, [0.0; 4]);
        let m = merge(&[lost], 1.0, 0.15);
        assert_eq!(m.stamp, None);
        assert_eq!(merge(&[], 1.0, 0.15), InputSnapshot::default());
    }

    /// Review C3: keyboard and gamepad in the console. The pad drives the base (L2 + right stick)
    /// and is lost while the keyboard stays alive. The merged input goes stale on the same tick (the
    /// core holds the arms, zeroes the base and says so once), a keyboard key does not revive it, and
    /// it ends when the pad is back or the operator presses stop on the keyboard.
    #[test]
    fn a_lost_driving_pad_makes_the_merged_input_stale_while_the_keyboard_lives() {
        use crate::input::keyboard::{HoldAction, HoldWindows, KeyMode, KeyboardDevice};
        use crate::kinematics::ArmModel;
        use crate::teleop::{step, Feedback, TeleopState};
        use crossterm::event::KeyCode;
        const HOME: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];
        let cfg = TeleopConfig::default();
        let dt = cfg.dt();
        let (mut kb, feeder) = KeyboardDevice::new(KeyMode::ReleaseEvents, HoldWindows::default());
        let mut m = InputMerge::new(&cfg.input);
        let mut core =
            TeleopState::new(cfg.clone(), ArmModel::vx300s(), [HOME; 2], [1.0; 2], 0.0).unwrap();
        let driving = snap(None, &[Button::L2], [0.0, 0.0, 0.0, 1.0]).pad;
        let mut now = 0.0;
        let mut lost_msgs = 0;
        // One tick: the keyboard device as the loop polls it, then the pad's snapshot.
        let mut tick = |pad: Option<InputSnapshot>, now: f64| {
            feeder.heartbeat();
            let kbs = kb.snapshot(now);
            assert_eq!(kbs.stamp, Some(now), "the keyboard stays alive throughout");
            let snaps = [kbs, pad.unwrap_or_default()];
            let input = m.merge(&snaps, now);
            let (c, status) = step(&mut core, &input, &Feedback::default(), now);
            lost_msgs += c
                .messages
                .iter()
                .filter(|x| x.text.starts_with("Input lost or stale"))
                .count();
            (input, c, status, m.holding(), lost_msgs)
        };
        let pad_at = |t: f64| InputSnapshot {
            pad: driving,
            stamp: Some(t),
            actions: Vec::new(),
            tracker: None,
        };
        while now < 1.0 {
            now += dt;
            let (_, c, status, _, _) = tick(Some(pad_at(now)), now);
            assert!(!status.input_stale);
            if now > 0.9 {
                assert!(c.base.v > 0.0, "the pad drives the base");
            }
        }
        // The pad is lost (gilrs: stamp None and a neutral pad). The keyboard holds a key.
        feeder.press(
            KeyCode::Char('w'),
            HoldAction::Axis {
                axis: Axis::LeftY,
                value: 1.0,
                with: None,
            },
        );
        for _ in 0..50 {
            now += dt;
            let (input, c, status, holding, _) = tick(None, now);
            assert_eq!(input.stamp, None);
            assert!(status.input_stale, "the keyboard kept the input fresh");
            assert_eq!((c.base.v, c.base.w), (0.0, 0.0));
            assert_eq!(holding, vec![1], "held for the gamepad");
        }
        now += dt;
        let (.., said) = tick(None, now);
        assert_eq!(said, 1, "said once");
        // The pad comes back: the input is live again.
        now += dt;
        let (input, _, status, holding, _) = tick(Some(pad_at(now)), now);
        assert!(!status.input_stale && holding.is_empty());
        assert!(input.pad.held(Button::L2));

        // A pad whose thread died: its stamp ages into staleness. Space on the keyboard takes over.
        let last = now;
        for _ in 0..20 {
            now += dt;
            let (input, _, status, _, _) = tick(Some(pad_at(last)), now);
            if now - last > cfg.input.staleness_s {
                assert!(status.input_stale && input.stamp.is_none());
            }
        }
        feeder.press(
            KeyCode::Char('w'),
            HoldAction::Axis {
                axis: Axis::LeftY,
                value: 1.0,
                with: None,
            },
        );
        now += dt;
        let (_, _, status, ..) = tick(Some(pad_at(last)), now);
        assert!(status.input_stale, "a keyboard key does not take over");
        feeder.action(CoreAction::Stop);
        now += dt;
        let (input, _, status, holding, _) = tick(Some(pad_at(last)), now);
        assert!(holding.is_empty(), "stop on a live device takes over");
        assert!(!status.input_stale);
        assert_eq!(input.pad.axis(Axis::LeftY), 1.0, "the keyboard drives");
        assert!(
            !input.pad.held(Button::L2),
            "the stale pad contributes nothing"
        );
    }

    /// A device that was at rest when it was lost holds nothing: the keyboard keeps driving.
    #[test]
    fn a_lost_device_at_rest_does_not_hold_the_input() {
        let mut m = InputMerge::new(&TeleopConfig::default().input);
        let dz = TeleopConfig::default().input.deadzone;
        let rest = snap(Some(1.0), &[], [dz, -dz, 0.0, 0.0]);
        let kb = snap(Some(1.0), &[], [0.0, 1.0, 0.0, 0.0]);
        assert_eq!(m.merge(&[kb.clone(), rest], 1.0).stamp, Some(1.0));
        let kb2 = snap(Some(1.02), &[], [0.0, 1.0, 0.0, 0.0]);
        let out = m.merge(&[kb2, snap(None, &[], [0.0; 4])], 1.02);
        assert_eq!(out.stamp, Some(1.02));
        assert_eq!(out.pad.axis(Axis::LeftY), 1.0);
    }
}
