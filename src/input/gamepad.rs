//! Gamepads through gilrs: a DualShock 4 by its standard layout, any other pad (Xbox, 8BitDo, ...)
//! through gilrs' SDL mappings (plus `SDL_GAMECONTROLLERCONFIG`), all resolved onto the virtual PS4
//! pad. gilrs is polled on its own thread; a pad held steady sends no events, so the thread vouches
//! for the state on every poll while the pad is connected, and a lost pad reads as `stamp: None` at
//! once (all-released in the core). No /dev/input (containers, CI) means zero pads, not an error.
//! It may not touch the robot or teleop state.

use super::{DeviceState, DeviceStatus, InputDevice};
use crate::keymap::pad::PadRemap;
use crate::teleop::{Button, ButtonSet, InputSnapshot, PadState};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How the gamepad is read. Defaults suit a DualShock 4.
#[derive(Debug, Clone, PartialEq)]
pub struct GamepadConfig {
    /// Analog L2/R2 count as held above this travel (0..1).
    pub trigger_threshold: f64,
    /// Poll period of the gilrs thread.
    pub poll_interval: Duration,
    /// Extra SDL mapping lines (SDL_GameControllerDB format) for pads gilrs does not know.
    pub extra_mappings: String,
    /// Physical to virtual controls (the keymap's `[gamepad]` section); identity when None.
    pub remap: Option<PadRemap>,
}

impl Default for GamepadConfig {
    fn default() -> Self {
        GamepadConfig {
            trigger_threshold: 0.5,
            poll_interval: Duration::from_millis(4),
            extra_mappings: String::new(),
            remap: None,
        }
    }
}

/// One reading of a pad in gilrs' standard (SDL) layout, decoupled from gilrs so the mapping is
/// testable without a pad. Sticks: +x right, +y up (gilrs' convention).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PadReading {
    pub left_stick: [f32; 2],
    pub right_stick: [f32; 2],
    /// Analog trigger travel 0..1 (L2, R2).
    pub triggers: [f32; 2],
    /// D-pad reported as axes by some drivers (+x right, +y up).
    pub dpad_axes: [f32; 2],
    pub south: bool,
    pub east: bool,
    pub north: bool,
    pub west: bool,
    pub l1: bool,
    pub r1: bool,
    /// Digital trigger buttons (pads without analog triggers).
    pub l2: bool,
    pub r2: bool,
    pub select: bool,
    pub start: bool,
    pub mode: bool,
    pub l3: bool,
    pub r3: bool,
    pub dpad_up: bool,
    pub dpad_down: bool,
    pub dpad_left: bool,
    pub dpad_right: bool,
}

/// The standard layout onto the virtual PS4 pad (South = Cross, East = Circle, North = Triangle,
/// West = Square, Select = Share, Start = Options, Mode = PS). Sticks flip x (+1 = left), keep y
/// (+1 = up); no deadzone here (the core applies the one deadzone).
pub fn pad_from_reading(r: &PadReading, trigger_threshold: f64) -> PadState {
    let clean = |v: f32| {
        let v = v as f64;
        if v.is_finite() {
            v.clamp(-1.0, 1.0)
        } else {
            0.0
        }
    };
    let mut b = ButtonSet::default();
    let pressed = |t: f32| (t as f64) > trigger_threshold;
    for (held, button) in [
        (r.south, Button::Cross),
        (r.east, Button::Circle),
        (r.north, Button::Triangle),
        (r.west, Button::Square),
        (r.l1, Button::L1),
        (r.r1, Button::R1),
        (r.l2 || pressed(r.triggers[0]), Button::L2),
        (r.r2 || pressed(r.triggers[1]), Button::R2),
        (r.select, Button::Share),
        (r.start, Button::Options),
        (r.mode, Button::Ps),
        (r.l3, Button::L3),
        (r.r3, Button::R3),
        (r.dpad_up || r.dpad_axes[1] > 0.5, Button::DpadUp),
        (r.dpad_down || r.dpad_axes[1] < -0.5, Button::DpadDown),
        (r.dpad_left || r.dpad_axes[0] < -0.5, Button::DpadLeft),
        (r.dpad_right || r.dpad_axes[0] > 0.5, Button::DpadRight),
    ] {
        b.set(button, held);
    }
    PadState {
        axes: [
            -clean(r.left_stick[0]),
            clean(r.left_stick[1]),
            -clean(r.right_stick[0]),
            clean(r.right_stick[1]),
        ],
        buttons: b,
    }
}

#[derive(Debug, Clone)]
struct PadShared {
    pad: PadState,
    /// When the thread last read a connected pad (s since `epoch`); None = no pad / lost.
    vouched: Option<f64>,
    state: DeviceState,
    detail: String,
}

/// The gilrs gamepad as an input device.
pub struct GamepadDevice {
    remap: Option<PadRemap>,
    epoch: Instant,
    shared: Arc<Mutex<PadShared>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl GamepadDevice {
    /// Starts the gilrs thread. Never fails: without gamepad support the status says why.
    pub fn start(cfg: GamepadConfig) -> GamepadDevice {
        let remap = cfg.remap.clone();
        let epoch = Instant::now();
        let shared = Arc::new(Mutex::new(PadShared {
            pad: PadState::default(),
            vouched: None,
            state: DeviceState::Absent,
            detail: "no gamepad".into(),
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (shared, stop) = (shared.clone(), stop.clone());
            std::thread::Builder::new()
                .name("gamepad".into())
                .spawn(move || poll_thread(cfg, epoch, shared, stop))
        };
        let thread = match thread {
            Ok(t) => Some(t),
            Err(e) => {
                lock(&shared).detail = format!("no gamepad thread: {e}");
                None
            }
        };
        GamepadDevice {
            remap,
            epoch,
            shared,
            stop,
            thread,
        }
    }
}

fn lock(m: &Mutex<PadShared>) -> MutexGuard<'_, PadShared> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn read_pad(pad: &gilrs::Gamepad<'_>) -> PadReading {
    use gilrs::{Axis as A, Button as B};
    let trig = |b: B| pad.button_data(b).map_or(0.0, |d| d.value());
    PadReading {
        left_stick: [pad.value(A::LeftStickX), pad.value(A::LeftStickY)],
        right_stick: [pad.value(A::RightStickX), pad.value(A::RightStickY)],
        triggers: [trig(B::LeftTrigger2), trig(B::RightTrigger2)],
        dpad_axes: [pad.value(A::DPadX), pad.value(A::DPadY)],
        south: pad.is_pressed(B::South),
        east: pad.is_pressed(B::East),
        north: pad.is_pressed(B::North),
        west: pad.is_pressed(B::West),
        l1: pad.is_pressed(B::LeftTrigger),
        r1: pad.is_pressed(B::RightTrigger),
        // Analog triggers also report "pressed" at gilrs' own threshold; use only our threshold.
        l2: false,
        r2: false,
        select: pad.is_pressed(B::Select),
        start: pad.is_pressed(B::Start),
        mode: pad.is_pressed(B::Mode),
        l3: pad.is_pressed(B::LeftThumb),
        r3: pad.is_pressed(B::RightThumb),
        dpad_up: pad.is_pressed(B::DPadUp),
        dpad_down: pad.is_pressed(B::DPadDown),
        dpad_left: pad.is_pressed(B::DPadLeft),
        dpad_right: pad.is_pressed(B::DPadRight),
    }
}

fn poll_thread(
    cfg: GamepadConfig,
    epoch: Instant,
    shared: Arc<Mutex<PadShared>>,
    stop: Arc<AtomicBool>,
) {
    // No default filters: their deadzone would stack on the core's (SPEC §2: ONE deadzone).
    let built = gilrs::GilrsBuilder::new()
        .with_default_filters(false)
        .add_mappings(&cfg.extra_mappings)
        .build();
    let mut gilrs = match built {
        Ok(g) => g,
        Err(gilrs::Error::NotImplemented(g)) => {
            lock(&shared).detail = "no gamepad (not supported on this platform)".into();
            g
        }
        Err(e) => {
            lock(&shared).detail = format!("no gamepad ({e})");
            return;
        }
    };
    let mut active: Option<gilrs::GamepadId> = None;
    let mut ever_connected = false;
    let mut lost_name = String::new();
    while !stop.load(Ordering::Relaxed) {
        while let Some(ev) = gilrs.next_event() {
            match ev.event {
                gilrs::EventType::Disconnected if Some(ev.id) == active => {
                    lost_name = gilrs.gamepad(ev.id).name().to_string();
                    active = None;
                }
                gilrs::EventType::Connected | gilrs::EventType::Disconnected => {}
                // The pad the operator touches last is the one that drives.
                _ => active = Some(ev.id),
            }
        }
        if active.is_none_or(|id| gilrs.connected_gamepad(id).is_none()) {
            active = gilrs.gamepads().next().map(|(id, _)| id);
        }
        let t = epoch.elapsed().as_secs_f64();
        let mut s = lock(&shared);
        match active.and_then(|id| gilrs.connected_gamepad(id)) {
            Some(pad) => {
                ever_connected = true;
                s.pad = pad_from_reading(&read_pad(&pad), cfg.trigger_threshold);
                s.vouched = Some(t);
                s.state = DeviceState::Connected;
                s.detail = format!("{} ({:?} mapping)", pad.name(), pad.mapping_source());
            }
            None => {
                s.pad = PadState::default();
                s.vouched = None;
                if ever_connected {
                    s.state = DeviceState::Lost;
                    s.detail = format!("gamepad lost: {lost_name}");
                } else {
                    s.state = DeviceState::Absent;
                    s.detail = "no gamepad".into();
                }
            }
        }
        drop(s);
        std::thread::sleep(cfg.poll_interval);
    }
}

impl InputDevice for GamepadDevice {
    fn snapshot(&mut self, now: f64) -> InputSnapshot {
        let t = self.epoch.elapsed().as_secs_f64();
        let (phys, vouched) = {
            let s = lock(&self.shared);
            (s.pad, s.vouched)
        };
        let pad = match &self.remap {
            Some(r) => r.apply(&phys),
            None => phys,
        };
        InputSnapshot {
            pad,
            // A dead poll thread stops vouching, so its last stamp simply ages into staleness.
            stamp: vouched.map(|v| now - (t - v).max(0.0)),
            actions: Vec::new(),
        }
    }

    fn status(&self) -> DeviceStatus {
        let s = lock(&self.shared);
        DeviceStatus {
            name: "gamepad".into(),
            state: s.state.clone(),
            detail: s.detail.clone(),
        }
    }
}

impl Drop for GamepadDevice {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::Axis;

    #[test]
    fn standard_layout_maps_to_ps4_names() {
        let r = PadReading {
            south: true,
            west: true,
            select: true,
            mode: true,
            dpad_axes: [0.0, 1.0],
            ..Default::default()
        };
        let p = pad_from_reading(&r, 0.5);
        let held: Vec<Button> = p.buttons.iter().collect();
        assert_eq!(
            held,
            vec![
                Button::Cross,
                Button::Square,
                Button::Share,
                Button::Ps,
                Button::DpadUp
            ]
        );
    }

    #[test]
    fn sticks_flip_x_only_and_clamp() {
        let r = PadReading {
            left_stick: [0.5, 0.25],
            right_stick: [-1.5, f32::NAN],
            ..Default::default()
        };
        let p = pad_from_reading(&r, 0.5);
        assert_eq!(p.axis(Axis::LeftX), -0.5);
        assert_eq!(p.axis(Axis::LeftY), 0.25);
        assert_eq!(p.axis(Axis::RightX), 1.0);
        assert_eq!(p.axis(Axis::RightY), 0.0);
    }

    #[test]
    fn analog_triggers_use_the_threshold() {
        let mut r = PadReading {
            triggers: [0.49, 0.51],
            ..Default::default()
        };
        let p = pad_from_reading(&r, 0.5);
        assert!(!p.held(Button::L2) && p.held(Button::R2));
        r.triggers = [0.0, 0.0];
        r.l2 = true; // a pad with digital triggers
        assert!(pad_from_reading(&r, 0.5).held(Button::L2));
    }

    #[test]
    fn no_pad_on_this_machine_is_a_status_not_an_error() {
        // CI and containers have no /dev/input: gilrs starts with zero pads.
        let mut d = GamepadDevice::start(GamepadConfig::default());
        std::thread::sleep(Duration::from_millis(50));
        let s = d.snapshot(10.0);
        if std::path::Path::new("/dev/input").exists() {
            return; // a developer machine may have a pad plugged in
        }
        assert_eq!(s.stamp, None);
        assert_eq!(s.pad, PadState::default());
        let st = d.status();
        assert_eq!(st.state, DeviceState::Absent);
        assert!(st.detail.contains("no gamepad"), "{}", st.detail);
    }
}
