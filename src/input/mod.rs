//! Input devices: everything the operator does arrives as an `InputSnapshot` (a virtual PS4 pad plus
//! one-shot actions). Keyboard, gilrs gamepads and headless scripts (and ROS `/joy`, which lives in
//! `robot::ros2::joy`) implement `InputDevice`; the control loop polls each device once per tick and
//! merges them (`merge`). Local devices only: no ROS, no UI; the keymap's pad section comes from `keymap`.

pub mod gamepad;
pub mod keyboard;
pub mod script;

use crate::teleop::InputSnapshot;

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
}

/// Merge the snapshots of every device polled this tick into the one the core sees.
/// A device whose stamp is missing or older than `staleness_s` contributes no pad state (its held
/// buttons and sticks are ignored), so a lost pad cannot keep anything moving while another device is
/// live. Among live devices buttons are OR-ed and each axis takes the value of largest magnitude. The
/// stamp is the freshest one reported (a stale one if no device is live, so the core sees staleness;
/// `None` if no device reports one). One-shot actions are events that arrived since the last tick and
/// are kept from every device, in device order.
pub fn merge(snaps: &[InputSnapshot], now: f64, staleness_s: f64) -> InputSnapshot {
    let mut out = InputSnapshot::default();
    for s in snaps {
        out.actions.extend(s.actions.iter().copied());
        let Some(stamp) = s.stamp else { continue };
        if out.stamp.is_none_or(|best| stamp > best) {
            out.stamp = Some(stamp);
        }
        let live = now - stamp <= staleness_s;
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
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::{ArmSelection, Axis, Button, CoreAction};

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
}
