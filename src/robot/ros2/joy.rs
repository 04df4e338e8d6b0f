//! The pad as the ROS joy node reports it (`sensor_msgs/Joy` on `/mobile_base/joy`, the way AG read
//! its DualShock 4): PS4 indices of SPEC §3 to the virtual pad. The message arrives through the ROS 2
//! backend's node; the stamp is the receipt time of the last message, so a dead publisher goes stale
//! (all-released in the core) without any extra rule here. An input device that lives with the ROS
//! backend because it reads the backend's node; it only reads that node's inbox, never commands the
//! robot, and may not touch teleop state.

use super::config::JoyConfig;
use super::node::Shared;
use crate::input::{DeviceState, DeviceStatus, InputDevice};
use crate::keymap::pad::PadRemap;
use crate::teleop::{Button, ButtonSet, InputSnapshot, PadState};
use std::sync::Arc;

/// Buttons in the joy node's DualShock 4 order (index = position): `Button::ALL` up to R3, the
/// D-pad comes as axes.
pub const PS4_BUTTONS: [Button; 13] = {
    let mut out = [Button::Cross; 13];
    let mut i = 0;
    while i < out.len() {
        out[i] = Button::ALL[i];
        i += 1;
    }
    out
};
/// Axis indices: left X/Y, L2 trigger, right X/Y, R2 trigger, D-pad X/Y.
pub const AXIS_LEFT_X: usize = 0;
pub const AXIS_LEFT_Y: usize = 1;
pub const AXIS_L2: usize = 2;
pub const AXIS_RIGHT_X: usize = 3;
pub const AXIS_RIGHT_Y: usize = 4;
pub const AXIS_R2: usize = 5;
pub const AXIS_DPAD_X: usize = 6;
pub const AXIS_DPAD_Y: usize = 7;

/// A message older than this shows as lost in the console (the core's own staleness rule is 150 ms).
const LOST_AFTER_S: f64 = 0.5;

/// One Joy message to the virtual pad. Out-of-range or non-finite axes are clamped / zeroed; a short
/// message leaves the missing entries released. Trigger axes below `trigger_threshold` hold L2/R2.
pub fn joy_to_pad(axes: &[f32], buttons: &[i32], trigger_threshold: f64) -> PadState {
    let axis = |i: usize| {
        let v = axes.get(i).copied().unwrap_or(0.0) as f64;
        if v.is_finite() {
            v.clamp(-1.0, 1.0)
        } else {
            0.0
        }
    };
    let mut set = ButtonSet::default();
    for (i, b) in PS4_BUTTONS.iter().enumerate() {
        if buttons.get(i).is_some_and(|&v| v != 0) {
            set.set(*b, true);
        }
    }
    // Triggers rest at +1; an absent axis must not count as pressed.
    let trigger = |i: usize| axes.get(i).is_some_and(|&v| (v as f64) < trigger_threshold);
    if trigger(AXIS_L2) {
        set.set(Button::L2, true);
    }
    if trigger(AXIS_R2) {
        set.set(Button::R2, true);
    }
    let dx = axis(AXIS_DPAD_X);
    let dy = axis(AXIS_DPAD_Y);
    set.set(Button::DpadUp, dy > 0.5);
    set.set(Button::DpadDown, dy < -0.5);
    set.set(Button::DpadLeft, dx > 0.5);
    set.set(Button::DpadRight, dx < -0.5);
    PadState {
        axes: [
            axis(AXIS_LEFT_X),
            axis(AXIS_LEFT_Y),
            axis(AXIS_RIGHT_X),
            axis(AXIS_RIGHT_Y),
        ],
        buttons: set,
    }
}

/// `/joy` as an input device. Built by `Ros2Robot::joy_device()` (it shares the robot's DDS node).
pub struct JoyDevice {
    shared: Arc<Shared>,
    cfg: JoyConfig,
    /// Age of the last message as of the last snapshot (s), for `status()`.
    last_age: Option<f64>,
    remap: Option<PadRemap>,
}

impl JoyDevice {
    pub(super) fn new(shared: Arc<Shared>, cfg: JoyConfig) -> JoyDevice {
        JoyDevice {
            shared,
            cfg,
            last_age: None,
            remap: None,
        }
    }

    /// Apply the keymap's `[gamepad]` remapping to this pad too.
    pub fn with_remap(mut self, remap: Option<PadRemap>) -> JoyDevice {
        self.remap = remap;
        self
    }
}

impl InputDevice for JoyDevice {
    fn snapshot(&mut self, now: f64) -> InputSnapshot {
        let t = self.shared.elapsed();
        let sample = self.shared.inbox().joy.clone();
        match sample {
            None => {
                self.last_age = None;
                InputSnapshot::default()
            }
            Some(j) => {
                let age = (t - j.received).max(0.0);
                self.last_age = Some(age);
                let pad = joy_to_pad(&j.axes, &j.buttons, self.cfg.trigger_threshold);
                InputSnapshot {
                    pad: match &self.remap {
                        Some(r) => r.apply(&pad),
                        None => pad,
                    },
                    stamp: Some(now - age),
                    actions: Vec::new(),
                    tracker: None,
                }
            }
        }
    }

    fn status(&self) -> DeviceStatus {
        let (state, detail) = match self.last_age {
            None => (
                DeviceState::Absent,
                format!("no message on {} yet", self.cfg.topic),
            ),
            Some(a) if a <= LOST_AFTER_S => (DeviceState::Connected, self.cfg.topic.clone()),
            Some(a) => (
                DeviceState::Lost,
                format!("{} silent for {a:.1} s", self.cfg.topic),
            ),
        };
        DeviceStatus {
            name: "ros joy".into(),
            state,
            detail,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::Axis;

    fn idle_axes() -> Vec<f32> {
        vec![0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    }

    #[test]
    fn idle_pad_is_all_released() {
        let p = joy_to_pad(&idle_axes(), &[0; 13], 0.0);
        assert_eq!(p, PadState::default());
    }

    #[test]
    fn ps4_order_is_the_joy_nodes() {
        assert_eq!(PS4_BUTTONS[0], Button::Cross);
        assert_eq!(PS4_BUTTONS[3], Button::Square);
        assert_eq!(PS4_BUTTONS[12], Button::R3);
    }

    #[test]
    fn every_button_index_maps_to_its_ps4_name() {
        for (i, b) in PS4_BUTTONS.iter().enumerate() {
            let mut buttons = [0; 13];
            buttons[i] = 1;
            let p = joy_to_pad(&idle_axes(), &buttons, 0.0);
            assert_eq!(p.buttons.iter().collect::<Vec<_>>(), vec![*b], "index {i}");
        }
    }

    #[test]
    fn axes_dpad_and_triggers() {
        let mut a = idle_axes();
        a[AXIS_LEFT_X] = 0.5; // +left
        a[AXIS_LEFT_Y] = -1.0;
        a[AXIS_RIGHT_X] = 0.25;
        a[AXIS_RIGHT_Y] = 2.0; // out of range: clamped
        a[AXIS_DPAD_Y] = 1.0;
        a[AXIS_DPAD_X] = -1.0;
        a[AXIS_L2] = -0.8; // pressed past the threshold, with the button itself not set
        let p = joy_to_pad(&a, &[0; 13], 0.0);
        assert_eq!(p.axis(Axis::LeftX), 0.5);
        assert_eq!(p.axis(Axis::LeftY), -1.0);
        assert_eq!(p.axis(Axis::RightX), 0.25);
        assert_eq!(p.axis(Axis::RightY), 1.0);
        assert!(p.held(Button::DpadUp) && !p.held(Button::DpadDown));
        assert!(p.held(Button::DpadRight) && !p.held(Button::DpadLeft));
        assert!(p.held(Button::L2) && !p.held(Button::R2));
        a[AXIS_L2] = 0.2;
        assert!(!joy_to_pad(&a, &[0; 13], 0.0).held(Button::L2));
    }

    #[test]
    fn an_untouched_trigger_is_not_a_held_deadman_at_the_highest_allowed_threshold() {
        // The joy node reports a trigger as 0.0 until it is first moved; config allows [-1, 0].
        let mut a = idle_axes();
        a[AXIS_L2] = 0.0;
        a[AXIS_R2] = 0.0;
        let p = joy_to_pad(&a, &[0; 13], 0.0);
        assert!(!p.held(Button::L2) && !p.held(Button::R2));
    }

    #[test]
    fn short_or_broken_messages_release_what_is_missing() {
        let p = joy_to_pad(&[f32::NAN], &[1], 0.0);
        assert_eq!(p.axes, [0.0; 4]);
        assert_eq!(p.buttons.iter().collect::<Vec<_>>(), vec![Button::Cross]);
        assert_eq!(joy_to_pad(&[], &[], 0.0), PadState::default());
    }
}
