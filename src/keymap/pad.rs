//! The keymap's `[gamepad]` section as a function on pad states: which physical control (standard PS4
//! names) drives which virtual one. Pure data; the gamepad and `/joy` devices apply it. No I/O.

use super::{Context, Keymap, PadControl, Trigger};
use crate::keymap::action::Action;
use crate::teleop::config::InputConfig;
use crate::teleop::{Axis, Button, PadState};

/// What one physical control drives.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Target {
    Hold(Button),
    Axis {
        axis: Axis,
        value: f64,
        with: Option<Button>,
    },
}

/// The keymap's `[gamepad]` section as a function from the physical pad (standard PS4 names) to the
/// virtual pad the core reads: `on` the physical control, `run` the virtual one (`hold triangle`,
/// `axis left_y +1`); the core resolves button edges into actions. Controls not in the section do
/// nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct PadRemap {
    bindings: Vec<(PadControl, Target)>,
    /// An axis binding acts only beyond this raw deflection (the teleop `input.deadzone`): below it
    /// the axis reads 0 and its `with` button is not held, so resting stick noise can neither hold
    /// the deadman nor switch the left stick to pitch/yaw (review C6).
    axis_threshold: f64,
    /// A stick bound to a button-type target presses it beyond this deflection (`input.axis_as_button`).
    axis_as_button: f64,
}

impl PadRemap {
    /// From a resolved keymap; an empty `[gamepad]` section means identity (None). `input`: the teleop
    /// `[input]` table (its deadzone, below which an axis binding does nothing, and `axis_as_button`).
    pub fn from_keymap(k: &Keymap, input: &InputConfig) -> Option<PadRemap> {
        let bindings: Vec<(PadControl, Target)> = k
            .section(Context::Gamepad)
            .iter()
            .filter_map(|b| {
                let Trigger::Pad(on) = b.on else { return None };
                let t = match b.run {
                    Action::Hold(v) => Target::Hold(v),
                    Action::Axis { axis, value, with } => Target::Axis { axis, value, with },
                    _ => return None,
                };
                Some((on, t))
            })
            .collect();
        (!bindings.is_empty()).then_some(PadRemap {
            bindings,
            axis_threshold: input.deadzone,
            axis_as_button: input.axis_as_button,
        })
    }

    /// The virtual pad for this physical state.
    pub fn apply(&self, phys: &PadState) -> PadState {
        let mut out = PadState::default();
        let level = |p: &PadState, c: PadControl| match c {
            PadControl::Button(b) => {
                if p.held(b) {
                    1.0
                } else {
                    0.0
                }
            }
            PadControl::Axis(a) => p.axis(a),
        };
        for &(on, target) in &self.bindings {
            let v = level(phys, on);
            let active = v.abs() > self.axis_as_button;
            match target {
                Target::Hold(b) => {
                    if active {
                        out.buttons.set(b, true);
                    }
                }
                Target::Axis { axis, value, with } => {
                    // Inside the deadzone the core would read 0 anyway; here it also keeps the
                    // `with` button from latching on noise.
                    if !(v.abs() > self.axis_threshold) {
                        continue;
                    }
                    let x = (v * value).clamp(-1.0, 1.0);
                    let slot = &mut out.axes[axis.index()];
                    if x.abs() > slot.abs() {
                        *slot = x;
                    }
                    if let (Some(w), true) = (with, x != 0.0) {
                        out.buttons.set(w, true);
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::TeleopConfig;

    const DZ: f64 = 0.15;

    fn input() -> InputConfig {
        InputConfig {
            deadzone: DZ,
            ..TeleopConfig::default().input
        }
    }

    #[test]
    fn a_with_binding_latches_its_button_only_beyond_the_deadzone() {
        // The keymap parser refuses `with` in [gamepad] today; the remap must still be safe if a
        // binding with it is ever built (review C6: noise held the deadman).
        let dz = TeleopConfig::default().input.deadzone;
        let r = PadRemap {
            bindings: vec![(
                PadControl::Axis(Axis::RightY),
                Target::Axis {
                    axis: Axis::RightY,
                    value: 1.0,
                    with: Some(Button::L2),
                },
            )],
            axis_threshold: dz,
            axis_as_button: 0.5,
        };
        let mut phys = PadState::default();
        for noise in [0.004, -0.03, dz] {
            phys.axes[Axis::RightY.index()] = noise;
            let v = r.apply(&phys);
            assert!(
                !v.held(Button::L2),
                "resting noise {noise} holds the deadman"
            );
            assert_eq!(v.axis(Axis::RightY), 0.0);
        }
        phys.axes[Axis::RightY.index()] = -0.4;
        let v = r.apply(&phys);
        assert!(v.held(Button::L2));
        assert_eq!(v.axis(Axis::RightY), -0.4);
    }

    #[test]
    fn default_keymap_is_the_identity_on_used_controls() {
        let r = PadRemap::from_keymap(&Keymap::default_keymap(), &input())
            .expect("a [gamepad] section");
        let mut phys = PadState {
            axes: [0.3, -0.7, 1.0, -0.2],
            ..PadState::default()
        };
        for b in [
            Button::L2,
            Button::Triangle,
            Button::Ps,
            Button::DpadUp,
            Button::L1,
            Button::R3, // the stop button must reach the core
            Button::Options,
            // The label buttons after a take, the coupling chord's and the tap routines' D-pad, L3.
            Button::DpadRight,
            Button::DpadLeft,
            Button::L3,
        ] {
            phys.buttons.set(b, true);
        }
        assert_eq!(r.apply(&phys), phys);
    }

    #[test]
    fn a_user_remap_swaps_controls_and_inverts_axes() {
        let text = r#"
[gamepad]
keymap = [
  { on = "cross", run = "hold triangle" },
  { on = "triangle", run = "hold cross" },
  { on = "r3", run = "hold l2" },
  { on = "left_y", run = "axis left_y -1" },
]
"#;
        let k = Keymap::parse("user.toml", text, Some(&Keymap::default_keymap())).unwrap();
        let r = PadRemap::from_keymap(&k, &input()).unwrap();
        let mut phys = PadState::default();
        phys.buttons.set(Button::Cross, true);
        phys.buttons.set(Button::R3, true);
        phys.axes[Axis::LeftY.index()] = 0.6;
        let v = r.apply(&phys);
        assert!(v.held(Button::Triangle) && !v.held(Button::Cross));
        assert!(v.held(Button::L2), "r3 drives the deadman");
        assert_eq!(v.axis(Axis::LeftY), -0.6);
    }
}
