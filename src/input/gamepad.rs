//! Gamepads through gilrs: a DualShock 4 by its standard layout, any other pad (Xbox, 8BitDo, ...)
//! through gilrs' SDL mappings (plus `SDL_GAMECONTROLLERCONFIG`), all resolved onto the virtual PS4
//! pad. gilrs is polled on its own thread; a pad held steady sends no events, so the thread vouches
//! for the state on every poll while the pad is connected and neutral. While a control is off neutral
//! (L2 held or a stick beyond the deadzone) it vouches only if the pad sent an event within
//! `input.silent_pad_s` (`SilentPadWatch`): a Bluetooth pad out of range or flat stays "connected"
//! for seconds with its last state cached. A lost or silent pad reads as `stamp: None` at once
//! (all-released in the core). No /dev/input (containers, CI) means zero pads, not an error.
//! It may not touch the robot or teleop state.

use super::{DeviceState, DeviceStatus, InputDevice};
use crate::keymap::pad::PadRemap;
use crate::teleop::config::InputConfig;
use crate::teleop::cues::{motor_effects, Pulse};
use crate::teleop::{Button, ButtonSet, InputSnapshot, PadState, TeleopConfig};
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
    /// The teleop `[input]` table: its deadzone says what "off neutral" is, its `silent_pad_s` how
    /// long an off-neutral pad may go without an event.
    pub input: InputConfig,
}

impl GamepadConfig {
    /// Defaults for the pad, with the session's teleop `[input]` table.
    pub fn with_input(input: InputConfig) -> Self {
        GamepadConfig {
            trigger_threshold: input.trigger_threshold,
            poll_interval: Duration::from_millis(4),
            extra_mappings: String::new(),
            remap: None,
            input,
        }
    }
}

impl Default for GamepadConfig {
    fn default() -> Self {
        Self::with_input(TeleopConfig::default().input)
    }
}

/// Whether a pad that gilrs still calls "connected" is really being heard (review A4). evdev reports
/// only changes, so a pad at rest sends nothing and is vouched for; but a hand on a stick or trigger
/// jitters, so while the virtual pad is off neutral (L2 held or a stick beyond the deadzone) an event
/// must arrive within `silent_pad_s`. A pad that falls silent off neutral stops vouching until its
/// next event. Pure: fed with events and times (s).
#[derive(Debug, Clone, PartialEq)]
pub struct SilentPadWatch {
    silent_pad_s: f64,
    deadzone: f64,
    last_event: Option<f64>,
    silent: bool,
}

impl SilentPadWatch {
    pub fn new(input: &InputConfig) -> Self {
        SilentPadWatch {
            silent_pad_s: input.silent_pad_s,
            deadzone: input.deadzone,
            last_event: None,
            silent: false,
        }
    }

    /// The pad sent an event (a button or axis change) at `t`.
    pub fn event(&mut self, t: f64) {
        self.last_event = Some(t);
        self.silent = false;
    }

    /// Another pad (or a reconnected one) drives from `t`: its arrival counts as its first event.
    pub fn reset(&mut self, t: f64) {
        self.last_event = Some(t);
        self.silent = false;
    }

    /// Would the driving controls move anything (the same test the core's deadzone applies)?
    pub fn off_neutral(&self, pad: &PadState) -> bool {
        pad.held(Button::L2) || pad.axes.iter().any(|v| !(v.abs() <= self.deadzone))
    }

    /// Does the pad vouch for `pad` (its cached virtual state) at `t`?
    pub fn vouches(&mut self, pad: &PadState, t: f64) -> bool {
        if self.silent {
            return false;
        }
        if !self.off_neutral(pad) {
            return true;
        }
        let heard = self.last_event.is_some_and(|e| t - e <= self.silent_pad_s);
        self.silent = !heard;
        heard
    }

    /// Silent since its last event: not vouched for until the next one.
    pub fn is_silent(&self) -> bool {
        self.silent
    }

    pub fn silent_pad_s(&self) -> f64 {
        self.silent_pad_s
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
    /// The virtual pad (after the remap).
    pad: PadState,
    /// When the thread last read a connected, heard pad (s since `epoch`); None = no pad, lost or
    /// silent.
    vouched: Option<f64>,
    state: DeviceState,
    detail: String,
}

/// The gilrs gamepad as an input device.
pub struct GamepadDevice {
    epoch: Instant,
    shared: Arc<Mutex<PadShared>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl GamepadDevice {
    /// Starts the gilrs thread. Never fails: without gamepad support the status says why.
    pub fn start(cfg: GamepadConfig) -> GamepadDevice {
        Self::start_with_rumble(cfg, None)
    }

    /// `start`, and the thread plays the rumble patterns that arrive on `rumble` on the active pad
    /// (force feedback, where the pad and its driver have it; others feel nothing).
    pub fn start_with_rumble(
        cfg: GamepadConfig,
        rumble: Option<crossbeam_channel::Receiver<&'static [Pulse]>>,
    ) -> GamepadDevice {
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
                .spawn(move || poll_thread(cfg, epoch, shared, stop, rumble))
        };
        let thread = match thread {
            Ok(t) => Some(t),
            Err(e) => {
                lock(&shared).detail = format!("no gamepad thread: {e}");
                None
            }
        };
        GamepadDevice {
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

/// Play `pattern` once on pad `id` through gilrs force feedback; `None` where the pad has none.
fn play_rumble(
    gilrs: &mut gilrs::Gilrs,
    id: gilrs::GamepadId,
    pattern: &[Pulse],
) -> Option<(gilrs::ff::Effect, Instant)> {
    use gilrs::ff::{BaseEffect, BaseEffectType, EffectBuilder, Repeat, Replay, Ticks};
    if !gilrs.connected_gamepad(id)?.is_ff_supported() {
        return None;
    }
    let (motors, total_ms) = motor_effects(pattern);
    let mut b = EffectBuilder::new();
    for m in motors {
        let kind = if m.strong {
            BaseEffectType::Strong {
                magnitude: m.magnitude,
            }
        } else {
            BaseEffectType::Weak {
                magnitude: m.magnitude,
            }
        };
        b.add_effect(BaseEffect {
            kind,
            scheduling: Replay {
                after: Ticks::from_ms(m.after_ms),
                play_for: Ticks::from_ms(m.play_ms),
                with_delay: Ticks::from_ms(0),
            },
            envelope: Default::default(),
        });
    }
    let effect = b
        .gamepads(&[id])
        .repeat(Repeat::For(Ticks::from_ms(total_ms)))
        .finish(gilrs)
        .ok()?;
    effect.play().ok()?;
    Some((
        effect,
        Instant::now() + Duration::from_millis(total_ms as u64 + 200),
    ))
}

fn poll_thread(
    cfg: GamepadConfig,
    epoch: Instant,
    shared: Arc<Mutex<PadShared>>,
    stop: Arc<AtomicBool>,
    rumble: Option<crossbeam_channel::Receiver<&'static [Pulse]>>,
) {
    // Effects still playing (gilrs stops an effect when it is dropped), with when they end.
    let mut playing: Vec<(gilrs::ff::Effect, Instant)> = Vec::new();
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
    let mut watch = SilentPadWatch::new(&cfg.input);
    // The pad the watch is timing (a switch of pads restarts it).
    let mut watched: Option<gilrs::GamepadId> = None;
    while !stop.load(Ordering::Relaxed) {
        let t = epoch.elapsed().as_secs_f64();
        while let Some(ev) = gilrs.next_event() {
            match ev.event {
                gilrs::EventType::Disconnected if Some(ev.id) == active => {
                    lost_name = gilrs.gamepad(ev.id).name().to_string();
                    active = None;
                }
                gilrs::EventType::Connected
                | gilrs::EventType::Disconnected
                | gilrs::EventType::Dropped => {}
                // The pad the operator touches last is the one that drives.
                _ => {
                    active = Some(ev.id);
                    if watched == Some(ev.id) {
                        watch.event(t);
                    }
                }
            }
        }
        if active.is_none_or(|id| gilrs.connected_gamepad(id).is_none()) {
            active = gilrs.gamepads().next().map(|(id, _)| id);
        }
        if active != watched {
            watch.reset(t);
            watched = active;
        }
        let mut s = lock(&shared);
        match active.and_then(|id| gilrs.connected_gamepad(id)) {
            Some(pad) => {
                ever_connected = true;
                let phys = pad_from_reading(&read_pad(&pad), cfg.trigger_threshold);
                s.pad = match &cfg.remap {
                    Some(r) => r.apply(&phys),
                    None => phys,
                };
                let heard = watch.vouches(&s.pad, t);
                s.vouched = heard.then_some(t);
                if heard {
                    s.state = DeviceState::Connected;
                    s.detail = format!("{} ({:?} mapping)", pad.name(), pad.mapping_source());
                } else {
                    s.state = DeviceState::Lost;
                    s.detail = format!(
                        "{} silent: no event for {} s with a control held (out of range or flat?)",
                        pad.name(),
                        watch.silent_pad_s()
                    );
                }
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
        if let Some(rx) = &rumble {
            while let Ok(pattern) = rx.try_recv() {
                if let Some(id) = active {
                    if let Some(e) = play_rumble(&mut gilrs, id, pattern) {
                        playing.push(e);
                    }
                }
            }
            let now = Instant::now();
            playing.retain(|(_, until)| *until > now);
        }
        std::thread::sleep(cfg.poll_interval);
    }
}

impl InputDevice for GamepadDevice {
    fn snapshot(&mut self, now: f64) -> InputSnapshot {
        let t = self.epoch.elapsed().as_secs_f64();
        let (pad, vouched) = {
            let s = lock(&self.shared);
            (s.pad, s.vouched)
        };
        InputSnapshot {
            pad,
            // A dead poll thread stops vouching, so its last stamp simply ages into staleness.
            stamp: vouched.map(|v| now - (t - v).max(0.0)),
            actions: Vec::new(),
            tracker: None,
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

    fn watch() -> SilentPadWatch {
        SilentPadWatch::new(&TeleopConfig::default().input)
    }

    fn deadman_and_stick() -> PadState {
        let mut p = PadState::default();
        p.buttons.set(Button::L2, true);
        p.axes[Axis::RightY.index()] = 1.0;
        p
    }

    /// Review A4: L2 held, right stick forward, then the Bluetooth pad goes out of range. gilrs keeps
    /// it "connected" with its last state; the watch stops vouching `silent_pad_s` after the last
    /// event and stays silent until the pad sends again.
    #[test]
    fn an_off_neutral_pad_that_goes_silent_stops_vouching_until_its_next_event() {
        let mut w = watch();
        let silent = TeleopConfig::default().input.silent_pad_s;
        let held = deadman_and_stick();
        w.reset(0.0);
        // The hand jitters: an event every 30 ms keeps the pad heard.
        let mut t = 0.0;
        while t < 2.0 {
            w.event(t);
            assert!(w.vouches(&held, t + 0.004), "heard at {t}");
            t += 0.03;
        }
        let last = t - 0.03;
        assert!(w.vouches(&held, last + silent - 0.01));
        assert!(
            !w.vouches(&held, last + silent + 0.01),
            "silent pad still vouched for"
        );
        assert!(w.is_silent());
        assert!(
            !w.vouches(&held, last + silent + 5.0),
            "stays silent without an event"
        );
        // The pad comes back (in range again): its next event re-arms it.
        w.event(10.0);
        assert!(w.vouches(&held, 10.004));
    }

    #[test]
    fn a_pad_at_rest_is_vouched_for_without_events() {
        let mut w = watch();
        let dz = TeleopConfig::default().input.deadzone;
        w.reset(0.0);
        let mut rest = PadState {
            axes: [dz * 0.9, -dz * 0.5, 0.0, dz],
            ..Default::default()
        };
        rest.buttons.set(Button::Triangle, true); // not a driving control
        assert!(!w.off_neutral(&rest));
        assert!(w.vouches(&rest, 100.0), "resting noise inside the deadzone");
        // A stick beyond the deadzone alone (no L2) is off neutral too.
        let mut stick = PadState::default();
        stick.axes[Axis::LeftX.index()] = -(dz + 0.01);
        assert!(w.off_neutral(&stick));
        assert!(!w.vouches(&stick, 100.0));
        // A stick that never sent an event since the pad appeared is silent as well.
        let mut fresh = watch();
        assert!(!fresh.vouches(&deadman_and_stick(), 0.0));
    }

    #[test]
    fn no_pad_on_this_machine_is_a_status_not_an_error() {
        // CI and containers have no pad (often no /dev/input at all): gilrs starts with zero pads and
        // the device says so. Only a machine with a pad actually plugged in (the status names it) is
        // exempt; an empty /dev/input is checked like a missing one.
        let mut d = GamepadDevice::start(GamepadConfig::default());
        let t0 = Instant::now();
        let mut st = d.status();
        while st.detail.is_empty() && t0.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(5));
            st = d.status();
        }
        if matches!(st.state, DeviceState::Connected | DeviceState::Idle) {
            eprintln!(
                "a gamepad is plugged in here ({}): nothing to check",
                st.detail
            );
            return;
        }
        let s = d.snapshot(10.0);
        assert_eq!(s.stamp, None);
        assert_eq!(s.pad, PadState::default());
        assert_eq!(st.state, DeviceState::Absent, "{st:?}");
        assert!(st.detail.contains("no gamepad"), "{}", st.detail);
    }
}
