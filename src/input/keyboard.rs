//! The keyboard as a virtual PS4 pad. The UI thread feeds it terminal key events through a
//! `KeyboardFeeder` (a short mutex, never held across I/O); the control loop polls `KeyboardDevice`
//! once per tick. Events are applied on the loop's clock inside `snapshot(now)`, so all hold timing is
//! pure `HoldTracker` logic with time as an argument.
//!
//! Hold-to-move works two ways (SPEC §7):
//! - key release events (terminals with the kitty keyboard protocol): a key is held from press to
//!   release, and in any case no longer than `release_silence_s` after its press, or
//!   `repeated_silence_s` after its last repeat once the terminal has repeated it (a stalled link
//!   stops the repeats, and the release may never come);
//! - auto-repeat hold (tmux, GNOME Terminal, xterm, plain SSH): a first press holds `first_hold_s`
//!   (longer than the autorepeat delay); once repeats arrive the key stays held while the gaps between
//!   them stay under `repeat_gap_s`. A lone tap therefore moves for `first_hold_s`.
//!
//! The mode starts from terminal detection and switches to release events on the first release seen.
//! The device vouches for its state (stamps `now`) only while the UI thread is alive and feeding it.
//! May not touch the robot or the teleop state.

use super::{DeviceState, DeviceStatus, InputDevice};
use crate::teleop::{Axis, Button, CoreAction, InputSnapshot, PadState};
use crossterm::event::KeyCode;
use std::sync::{Arc, Mutex, MutexGuard};

/// How key holds are detected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyMode {
    ReleaseEvents,
    AutoRepeat,
}

impl KeyMode {
    /// As the console shows it.
    pub fn label(self) -> &'static str {
        match self {
            KeyMode::ReleaseEvents => "key release events",
            KeyMode::AutoRepeat => "auto-repeat hold",
        }
    }
}

/// The windows of the hold logic live in the keymap's `[hold]` table.
pub use crate::keymap::HoldWindows;

/// What a held key does to the virtual pad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HoldAction {
    /// Deflect `axis` by `value`, holding `with` as well (R2 orientation, L2 deadman).
    Axis {
        axis: Axis,
        value: f64,
        with: Option<Button>,
    },
    Button(Button),
}

/// A key's identity for holds: characters compare case-insensitively, so a release reported with a
/// different shift state still ends the hold.
fn key_id(code: KeyCode) -> KeyCode {
    match code {
        KeyCode::Char(c) => KeyCode::Char(c.to_ascii_lowercase()),
        c => c,
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct HeldKey {
    code: KeyCode,
    hold: HoldAction,
    pressed: f64,
    until: f64,
    /// The terminal has sent a repeat event for this key (release-event terminals).
    repeated: bool,
}

/// Pure hold logic: which keys count as held at a given time.
#[derive(Debug, Clone, PartialEq)]
pub struct HoldTracker {
    pub mode: KeyMode,
    pub windows: HoldWindows,
    keys: Vec<HeldKey>,
}

impl HoldTracker {
    pub fn new(mode: KeyMode, windows: HoldWindows) -> Self {
        HoldTracker {
            mode,
            windows,
            keys: Vec::new(),
        }
    }

    /// A press (or, without release events, a press that may be an auto-repeat).
    pub fn press(&mut self, code: KeyCode, hold: HoldAction, now: f64) {
        let id = key_id(code);
        let w = self.windows;
        let mode = self.mode;
        self.keys.retain(|k| k.until > now);
        match self.keys.iter_mut().find(|k| k.code == id) {
            Some(k) => {
                k.hold = hold;
                k.until = Self::refreshed_until(mode, &w, k, now);
            }
            None => self.keys.push(HeldKey {
                code: id,
                hold,
                pressed: now,
                repeated: false,
                until: now
                    + match mode {
                        KeyMode::ReleaseEvents => w.release_silence_s,
                        KeyMode::AutoRepeat => w.first_hold_s,
                    },
            }),
        }
    }

    fn refreshed_until(mode: KeyMode, w: &HoldWindows, k: &HeldKey, now: f64) -> f64 {
        match mode {
            KeyMode::ReleaseEvents if k.repeated => now + w.repeated_silence_s,
            KeyMode::ReleaseEvents => now + w.release_silence_s,
            KeyMode::AutoRepeat => (k.pressed + w.first_hold_s).max(now + w.repeat_gap_s),
        }
    }

    /// An explicit repeat event (release-event terminals report these while a key is held). From
    /// the first one on, the key's silence window is `repeated_silence_s`.
    pub fn repeat(&mut self, code: KeyCode, now: f64) {
        let id = key_id(code);
        let (mode, w) = (self.mode, self.windows);
        self.keys.retain(|k| k.until > now);
        if let Some(k) = self.keys.iter_mut().find(|k| k.code == id) {
            k.repeated = true;
            k.until = Self::refreshed_until(mode, &w, k, now);
        }
    }

    /// A release event. The first one proves the terminal reports releases: switch modes.
    pub fn release(&mut self, code: KeyCode) {
        self.mode = KeyMode::ReleaseEvents;
        let id = key_id(code);
        self.keys.retain(|k| k.code != id);
    }

    pub fn release_all(&mut self) {
        self.keys.clear();
    }

    /// Drop expired holds and return the virtual pad as of `now`.
    pub fn pad(&mut self, now: f64) -> PadState {
        self.keys.retain(|k| k.until > now);
        let mut pad = PadState::default();
        for k in &self.keys {
            match k.hold {
                HoldAction::Axis { axis, value, with } => {
                    let i = axis.index();
                    pad.axes[i] = (pad.axes[i] + value).clamp(-1.0, 1.0);
                    if let Some(b) = with {
                        pad.buttons.set(b, true);
                    }
                }
                HoldAction::Button(b) => pad.buttons.set(b, true),
            }
        }
        pad
    }

    pub fn held_count(&self) -> usize {
        self.keys.len()
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum KeyEv {
    Press(KeyCode, HoldAction),
    Repeat(KeyCode),
    Release(KeyCode),
    ReleaseAll,
}

#[derive(Debug)]
struct Shared {
    events: Vec<KeyEv>,
    actions: Vec<CoreAction>,
    /// Bumped by the feeder on every UI loop iteration.
    heartbeat: u64,
    feeder_alive: bool,
    /// Published by the device for the console.
    mode: KeyMode,
    held: usize,
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A panic while holding this short lock cannot leave Shared inconsistent (plain pushes).
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The UI thread's side: pushes key events, one-shot actions and heartbeats.
#[derive(Debug)]
pub struct KeyboardFeeder {
    shared: Arc<Mutex<Shared>>,
}

impl KeyboardFeeder {
    pub fn press(&self, code: KeyCode, hold: HoldAction) {
        lock(&self.shared).events.push(KeyEv::Press(code, hold));
    }
    pub fn repeat(&self, code: KeyCode) {
        lock(&self.shared).events.push(KeyEv::Repeat(code));
    }
    /// Any key's release (the device ignores releases of keys it does not hold, but learns the mode).
    pub fn release(&self, code: KeyCode) {
        lock(&self.shared).events.push(KeyEv::Release(code));
    }
    /// Let go of everything (an overlay opened, focus lost, quitting).
    pub fn release_all(&self) {
        lock(&self.shared).events.push(KeyEv::ReleaseAll);
    }
    pub fn action(&self, a: CoreAction) {
        lock(&self.shared).actions.push(a);
    }
    /// Call on every UI loop iteration: proves the UI thread is alive and reading keys.
    pub fn heartbeat(&self) {
        let mut s = lock(&self.shared);
        s.heartbeat = s.heartbeat.wrapping_add(1);
    }
    pub fn mode(&self) -> KeyMode {
        lock(&self.shared).mode
    }
    /// Keys held as of the device's last tick.
    pub fn held(&self) -> usize {
        lock(&self.shared).held
    }
}

impl Drop for KeyboardFeeder {
    fn drop(&mut self) {
        let mut s = lock(&self.shared);
        s.feeder_alive = false;
        s.events.push(KeyEv::ReleaseAll);
    }
}

/// The control loop's side.
#[derive(Debug)]
pub struct KeyboardDevice {
    shared: Arc<Mutex<Shared>>,
    tracker: HoldTracker,
    last_heartbeat: u64,
    /// Loop time at which the heartbeat was last seen to change.
    heartbeat_seen_at: Option<f64>,
    status: DeviceStatus,
}

impl KeyboardDevice {
    /// A device and its feeder. `mode`: from terminal detection (`supports_keyboard_enhancement`).
    pub fn new(mode: KeyMode, windows: HoldWindows) -> (KeyboardDevice, KeyboardFeeder) {
        let shared = Arc::new(Mutex::new(Shared {
            events: Vec::new(),
            actions: Vec::new(),
            heartbeat: 0,
            feeder_alive: true,
            mode,
            held: 0,
        }));
        let dev = KeyboardDevice {
            shared: shared.clone(),
            tracker: HoldTracker::new(mode, windows),
            last_heartbeat: 0,
            heartbeat_seen_at: None,
            status: DeviceStatus {
                name: "keyboard".into(),
                state: DeviceState::Idle,
                detail: mode.label().into(),
            },
        };
        (dev, KeyboardFeeder { shared })
    }

    pub fn mode(&self) -> KeyMode {
        self.tracker.mode
    }
}

impl InputDevice for KeyboardDevice {
    fn snapshot(&mut self, now: f64) -> InputSnapshot {
        let (events, actions, heartbeat, alive) = {
            let mut s = lock(&self.shared);
            (
                std::mem::take(&mut s.events),
                std::mem::take(&mut s.actions),
                s.heartbeat,
                s.feeder_alive,
            )
        };
        for ev in events {
            match ev {
                KeyEv::Press(code, hold) => self.tracker.press(code, hold, now),
                KeyEv::Repeat(code) => self.tracker.repeat(code, now),
                KeyEv::Release(code) => self.tracker.release(code),
                KeyEv::ReleaseAll => self.tracker.release_all(),
            }
        }
        if heartbeat != self.last_heartbeat || self.heartbeat_seen_at.is_none() {
            self.last_heartbeat = heartbeat;
            self.heartbeat_seen_at = Some(now);
        }
        let fresh = self
            .heartbeat_seen_at
            .is_some_and(|t| now - t <= self.tracker.windows.feeder_timeout_s);
        let vouch = alive && fresh;
        if !vouch {
            self.tracker.release_all();
        }
        let pad = self.tracker.pad(now);
        let held = self.tracker.held_count();
        {
            let mut s = lock(&self.shared);
            s.mode = self.tracker.mode;
            s.held = held;
        }
        self.status.detail = self.tracker.mode.label().into();
        self.status.state = if !vouch {
            DeviceState::Lost
        } else if held > 0 {
            DeviceState::Connected
        } else {
            DeviceState::Idle
        };
        InputSnapshot {
            pad,
            stamp: vouch.then_some(now),
            actions: if vouch { actions } else { Vec::new() },
            tracker: None,
        }
    }

    fn status(&self) -> DeviceStatus {
        self.status.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: KeyCode = KeyCode::Char('w');
    const FWD: HoldAction = HoldAction::Axis {
        axis: Axis::LeftY,
        value: 1.0,
        with: None,
    };

    fn fwd(t: &mut HoldTracker, now: f64) -> f64 {
        t.pad(now).axes[Axis::LeftY.index()]
    }

    #[test]
    fn auto_repeat_tap_holds_the_first_window_then_stops() {
        let mut t = HoldTracker::new(KeyMode::AutoRepeat, HoldWindows::default());
        t.press(W, FWD, 10.0);
        assert_eq!(fwd(&mut t, 10.0), 1.0);
        assert_eq!(fwd(&mut t, 10.59), 1.0);
        assert_eq!(fwd(&mut t, 10.61), 0.0);
    }

    #[test]
    fn auto_repeat_keeps_holding_while_repeats_arrive_and_stops_soon_after() {
        let mut t = HoldTracker::new(KeyMode::AutoRepeat, HoldWindows::default());
        t.press(W, FWD, 0.0);
        // Autorepeat delay 0.5 s, then a repeat every 33 ms until 2.0 s.
        let mut now = 0.5;
        while now < 2.0 {
            t.press(W, FWD, now);
            assert_eq!(fwd(&mut t, now + 0.02), 1.0, "held at {now}");
            now += 0.033;
        }
        let last = now - 0.033;
        assert_eq!(fwd(&mut t, last + 0.11), 1.0);
        assert_eq!(
            fwd(&mut t, last + 0.121),
            0.0,
            "stops within the repeat gap"
        );
    }

    #[test]
    fn auto_repeat_gap_too_long_ends_the_hold() {
        let mut t = HoldTracker::new(KeyMode::AutoRepeat, HoldWindows::default());
        t.press(W, FWD, 0.0);
        t.press(W, FWD, 0.7); // a second tap after the first window expired: a new hold
        assert_eq!(fwd(&mut t, 1.29), 1.0);
        assert_eq!(fwd(&mut t, 1.31), 0.0);
    }

    #[test]
    fn release_mode_holds_until_release() {
        let mut t = HoldTracker::new(KeyMode::ReleaseEvents, HoldWindows::default());
        t.press(W, FWD, 0.0);
        assert_eq!(fwd(&mut t, 0.9), 1.0, "no repeats yet: the long window");
        t.repeat(W, 0.95);
        t.repeat(W, 1.05);
        assert_eq!(fwd(&mut t, 1.1), 1.0);
        t.release(KeyCode::Char('W'));
        assert_eq!(fwd(&mut t, 1.1), 0.0, "release matches case-insensitively");
    }

    #[test]
    fn release_mode_lost_release_times_out() {
        let mut t = HoldTracker::new(KeyMode::ReleaseEvents, HoldWindows::default());
        t.press(W, FWD, 0.0);
        assert_eq!(fwd(&mut t, 0.99), 1.0);
        assert_eq!(fwd(&mut t, 1.01), 0.0);
    }

    /// Review A11: over a stalled SSH link a release-event terminal sends nothing at all. A key that
    /// has been repeating is released `repeated_silence_s` after its last repeat, not 1 s later.
    #[test]
    fn release_mode_a_repeating_key_is_released_soon_after_its_repeats_stop() {
        let w = HoldWindows::default();
        let base = HoldAction::Axis {
            axis: Axis::RightY,
            value: 1.0,
            with: Some(Button::L2),
        };
        let mut t = HoldTracker::new(KeyMode::ReleaseEvents, w);
        t.press(KeyCode::Up, base, 0.0);
        // Before the first repeat (the terminal's autorepeat delay) the long window holds.
        assert!(t.pad(0.45).held(Button::L2));
        let mut now = 0.5;
        while now < 2.0 {
            t.repeat(KeyCode::Up, now);
            assert!(t.pad(now + 0.03).held(Button::L2), "held at {now}");
            now += 0.033;
        }
        let last = now - 0.033;
        let pad = t.pad(last + w.repeated_silence_s - 0.005);
        assert!(pad.held(Button::L2) && pad.axes[Axis::RightY.index()] == 1.0);
        let pad = t.pad(last + w.repeated_silence_s + 0.005);
        assert!(
            !pad.held(Button::L2) && pad.axes == [0.0; 4],
            "the deadman key is released {} s after its last repeat",
            w.repeated_silence_s
        );
        // The window comes from the config, not from the code.
        let w = HoldWindows {
            repeated_silence_s: 0.3,
            ..w
        };
        let mut t = HoldTracker::new(KeyMode::ReleaseEvents, w);
        t.press(W, FWD, 0.0);
        t.repeat(W, 0.5);
        assert_eq!(fwd(&mut t, 0.79), 1.0);
        assert_eq!(fwd(&mut t, 0.81), 0.0);
    }

    #[test]
    fn release_mode_a_new_press_of_a_repeated_key_keeps_the_short_window() {
        let w = HoldWindows::default();
        let mut t = HoldTracker::new(KeyMode::ReleaseEvents, w);
        t.press(W, FWD, 0.0);
        t.repeat(W, 0.5);
        t.press(W, FWD, 0.6); // the release got lost and the key went down again
        assert_eq!(fwd(&mut t, 0.6 + w.repeated_silence_s - 0.005), 1.0);
        assert_eq!(fwd(&mut t, 0.6 + w.repeated_silence_s + 0.005), 0.0);
    }

    #[test]
    fn first_release_switches_mode() {
        let mut t = HoldTracker::new(KeyMode::AutoRepeat, HoldWindows::default());
        t.release(KeyCode::Char('x'));
        assert_eq!(t.mode, KeyMode::ReleaseEvents);
        t.press(W, FWD, 0.0);
        assert_eq!(fwd(&mut t, 0.9), 1.0, "release mode: no first-hold expiry");
    }

    #[test]
    fn axes_sum_and_clamp_and_modifiers_hold_buttons() {
        let mut t = HoldTracker::new(KeyMode::ReleaseEvents, HoldWindows::default());
        t.press(W, FWD, 0.0);
        t.press(
            KeyCode::Char('s'),
            HoldAction::Axis {
                axis: Axis::LeftY,
                value: -1.0,
                with: None,
            },
            0.0,
        );
        assert_eq!(fwd(&mut t, 0.1), 0.0);
        t.press(
            KeyCode::Up,
            HoldAction::Axis {
                axis: Axis::RightY,
                value: 1.0,
                with: Some(Button::L2),
            },
            0.0,
        );
        t.press(
            KeyCode::Char('t'),
            HoldAction::Button(Button::Triangle),
            0.0,
        );
        let pad = t.pad(0.1);
        assert_eq!(pad.axes[Axis::RightY.index()], 1.0);
        assert!(pad.held(Button::L2) && pad.held(Button::Triangle));
        t.release(KeyCode::Up);
        assert!(
            !t.pad(0.1).held(Button::L2),
            "deadman released with the key"
        );
    }

    #[test]
    fn device_vouches_only_while_the_feeder_lives() {
        let (mut dev, feeder) = KeyboardDevice::new(KeyMode::AutoRepeat, HoldWindows::default());
        feeder.heartbeat();
        feeder.press(W, FWD);
        feeder.action(CoreAction::SpeedUp);
        let s = dev.snapshot(1.0);
        assert_eq!(s.stamp, Some(1.0));
        assert_eq!(s.pad.axes[Axis::LeftY.index()], 1.0);
        assert_eq!(s.actions, vec![CoreAction::SpeedUp]);
        assert_eq!(dev.status().state, DeviceState::Connected);
        assert_eq!(
            dev.snapshot(1.02).actions,
            vec![],
            "one-shot actions are delivered once"
        );
        // The UI thread stops feeding (stalled): after the timeout nothing is vouched for.
        let s = dev.snapshot(1.3);
        assert_eq!(s.stamp, None);
        assert_eq!(s.pad, PadState::default());
        assert_eq!(dev.status().state, DeviceState::Lost);
        feeder.heartbeat();
        assert_eq!(dev.snapshot(1.32).stamp, Some(1.32));
        drop(feeder);
        assert_eq!(dev.snapshot(1.34).stamp, None);
    }
}
