//! Cues off the screen (the AG paper's operator stands at the robot, not at the laptop): which events
//! the operator should feel or hear, found as rising edges of the status the core reports each tick
//! (and the recorder's take events), each with a short rumble pattern distinct from the others, a bell
//! and a spoken prompt. Pure: `CueWatch` turns statuses into `CueEvent`s (with a per-event refractory
//! time so a wall touched ten times a second buzzes once), `Cue::pattern` is the rumble. The pad thread
//! plays the patterns through gilrs force feedback, the console rings the bell and runs the speech
//! command, off the control loop (`crate::app::cues`).

pub use super::config::{Cue, CueConfig};
use super::types::{Side, TeleopStatus};
use std::collections::HashMap;

impl Cue {
    /// The rumble: short (≤ 0.5 s), and told apart by rhythm and motor, not only by strength (a
    /// DualShock's strong motor is the low-frequency one).
    pub fn pattern(self) -> &'static [Pulse] {
        const fn p(strong: f32, weak: f32, on_ms: u32, off_ms: u32) -> Pulse {
            Pulse {
                strong,
                weak,
                on_ms,
                off_ms,
            }
        }
        const LIMIT: &[Pulse] = &[p(0.0, 0.6, 70, 0)];
        const FALLBACK: &[Pulse] = &[p(0.6, 0.0, 60, 70), p(0.6, 0.0, 60, 0)];
        const BLOCKED: &[Pulse] = &[p(1.0, 0.4, 320, 0)];
        const STALE: &[Pulse] = &[p(0.0, 0.5, 50, 60), p(0.0, 0.5, 50, 60), p(0.0, 0.5, 50, 0)];
        const SINGULAR: &[Pulse] = &[p(0.3, 0.0, 220, 0)];
        const STARTED: &[Pulse] = &[p(0.0, 0.6, 90, 70), p(0.8, 0.0, 110, 0)];
        const SAVED: &[Pulse] = &[p(0.7, 0.3, 140, 90), p(0.7, 0.3, 140, 0)];
        const DISCARDED: &[Pulse] = &[p(0.8, 0.0, 110, 70), p(0.0, 0.6, 90, 0)];
        const SUCCESS: &[Pulse] = &[p(0.0, 0.4, 60, 40), p(0.0, 0.7, 60, 40), p(0.0, 1.0, 90, 0)];
        const FAILURE: &[Pulse] = &[p(0.9, 0.0, 200, 80), p(0.4, 0.0, 60, 0)];
        const MARKED_DELETE: &[Pulse] = &[
            p(1.0, 0.0, 40, 40),
            p(1.0, 0.0, 40, 40),
            p(1.0, 0.0, 40, 40),
            p(1.0, 0.0, 40, 0),
        ];
        const TASK: &[Pulse] = &[p(0.5, 0.5, 40, 120), p(0.5, 0.5, 40, 0)];
        match self {
            // One light tick.
            Cue::LimitContact => LIMIT,
            // Two quick strong knocks.
            Cue::IkFallback => FALLBACK,
            // One long hard buzz.
            Cue::Blocked => BLOCKED,
            // Three light ticks.
            Cue::InputStale => STALE,
            // A soft low hum.
            Cue::Singularity => SINGULAR,
            // Light then strong: rising.
            Cue::RecordingStarted => STARTED,
            // Two long even pulses.
            Cue::TakeSaved => SAVED,
            // Strong then light: falling.
            Cue::TakeDiscarded => DISCARDED,
            // Three light ticks growing: rising, on the weak motor.
            Cue::TakeSuccess => SUCCESS,
            // A long low buzz and a short one.
            Cue::TakeFailure => FAILURE,
            // Four hard quick knocks.
            Cue::TakeMarkedDelete => MARKED_DELETE,
            // Two short even clicks on both motors, well apart: a list moved on.
            Cue::TaskChosen => TASK,
        }
    }
}

/// One pulse of a rumble pattern: motor strengths (0..1) for `on_ms`, then `off_ms` of rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pulse {
    pub strong: f32,
    pub weak: f32,
    pub on_ms: u32,
    pub off_ms: u32,
}

/// One motor's part of a rumble pattern, as a force-feedback device plays it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MotorEffect {
    /// The strong (low-frequency) motor, else the weak one.
    pub strong: bool,
    pub magnitude: u16,
    pub after_ms: u32,
    pub play_ms: u32,
}

/// `pattern` as motor effects (one per motor and pulse, scheduled from the pattern's start) and its
/// whole length (ms): what gilrs' `EffectBuilder` is given, played once.
pub fn motor_effects(pattern: &[Pulse]) -> (Vec<MotorEffect>, u32) {
    let mut out = Vec::new();
    let mut at = 0u32;
    for p in pattern {
        for (strong, m) in [(true, p.strong), (false, p.weak)] {
            if m > 0.0 {
                out.push(MotorEffect {
                    strong,
                    magnitude: (m.clamp(0.0, 1.0) * u16::MAX as f32).round() as u16,
                    after_ms: at,
                    play_ms: p.on_ms,
                });
            }
        }
        at += p.on_ms + p.off_ms;
    }
    (out, at)
}

/// `pattern` for a pad with one rumble motor behind a joy node (ROS `joy/set_feedback`): the
/// intensity to set and how long to keep it (ms), in order; each pulse is the stronger of its two
/// motors and ends with an explicit 0 (the node keeps a rumble going for up to 1 s).
pub fn one_motor_steps(pattern: &[Pulse]) -> Vec<(f32, u32)> {
    let mut out = Vec::new();
    for p in pattern {
        out.push((p.strong.max(p.weak).clamp(0.0, 1.0), p.on_ms));
        out.push((0.0, p.off_ms));
    }
    out
}

/// One cue to give: the event, the arm it is about, the episode of a take event.
#[derive(Debug, Clone, PartialEq)]
pub struct CueEvent {
    pub cue: Cue,
    pub side: Option<Side>,
    pub episode: Option<u64>,
    /// What to say instead of the event's own words ("task 2: wipe the table").
    pub say: Option<String>,
}

impl CueEvent {
    /// The spoken prompt: "left arm blocked", "recording episode 12".
    pub fn spoken(&self) -> String {
        if let Some(s) = &self.say {
            return s.clone();
        }
        let arm = match self.side {
            Some(Side::Left) => "left arm ",
            Some(Side::Right) => "right arm ",
            None => "",
        };
        let ep = |what: &str| match self.episode {
            Some(e) => format!("{what} episode {e}"),
            None => what.to_string(),
        };
        match self.cue {
            Cue::LimitContact => format!("{arm}at the limit"),
            Cue::IkFallback => format!("{arm}falling back"),
            Cue::Blocked => format!("{arm}blocked"),
            Cue::InputStale => "input lost".into(),
            Cue::Singularity => format!("{arm}slowed near a singularity"),
            Cue::RecordingStarted => ep("recording"),
            Cue::TakeSaved => match self.episode {
                Some(e) => format!("episode {e} saved"),
                None => "saved".into(),
            },
            Cue::TakeDiscarded => "take not saved".into(),
            Cue::TakeSuccess | Cue::TakeFailure | Cue::TakeMarkedDelete => {
                let what = match self.cue {
                    Cue::TakeSuccess => "success",
                    Cue::TakeFailure => "failure",
                    _ => "marked for deletion",
                };
                match self.episode {
                    Some(e) => format!("episode {e} {what}"),
                    None => what.into(),
                }
            }
            Cue::TaskChosen => "task chosen".into(),
        }
    }
}

/// The flags whose rising edges are cues.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Flags {
    at_wall: [bool; 2],
    fallback: [bool; 2],
    blocked: [bool; 2],
    slowed: [bool; 2],
    input_stale: bool,
    recording: bool,
}

impl Flags {
    fn of(st: &TeleopStatus) -> Flags {
        let a = &st.arms;
        Flags {
            at_wall: [a[0].at_wall, a[1].at_wall],
            fallback: [a[0].fallback_active, a[1].fallback_active],
            blocked: [a[0].blocked, a[1].blocked],
            slowed: [a[0].slowed, a[1].slowed],
            input_stale: st.input_stale,
            recording: st.recording,
        }
    }
}

/// Finds the cues in a stream of statuses.
#[derive(Debug, Clone, Default)]
pub struct CueWatch {
    prev: Option<Flags>,
    last: HashMap<(Cue, Option<Side>), f64>,
}

impl CueWatch {
    /// The cues of this status (its rising edges since the last one). The first status only sets
    /// what "before" was: a session that starts with an arm at a wall does not buzz.
    pub fn status(&mut self, cfg: &CueConfig, st: &TeleopStatus) -> Vec<CueEvent> {
        let now = Flags::of(st);
        let Some(prev) = self.prev.replace(now) else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for (i, side) in Side::BOTH.into_iter().enumerate() {
            for (cue, was, is) in [
                (Cue::Blocked, prev.blocked[i], now.blocked[i]),
                (Cue::IkFallback, prev.fallback[i], now.fallback[i]),
                (Cue::LimitContact, prev.at_wall[i], now.at_wall[i]),
                (Cue::Singularity, prev.slowed[i], now.slowed[i]),
            ] {
                if is && !was {
                    out.extend(self.fire(cfg, cue, Some(side), None, st.t));
                }
            }
        }
        if now.input_stale && !prev.input_stale {
            out.extend(self.fire(cfg, Cue::InputStale, None, None, st.t));
        }
        if now.recording && !prev.recording {
            out.extend(self.fire(cfg, Cue::RecordingStarted, None, None, st.t));
        }
        out
    }

    /// The cue of a verdict on a saved episode (`teleop::label`).
    pub fn verdict(
        &mut self,
        cfg: &CueConfig,
        v: super::label::TakeVerdict,
        episode: u64,
        t: f64,
    ) -> Option<CueEvent> {
        use super::label::TakeVerdict;
        let cue = match v {
            TakeVerdict::Success => Cue::TakeSuccess,
            TakeVerdict::Failure => Cue::TakeFailure,
            TakeVerdict::Delete => Cue::TakeMarkedDelete,
        };
        self.fire(cfg, cue, None, Some(episode), t)
    }

    /// The cue of a task chosen from the list (`index` from 0): "task 2: wipe the table".
    pub fn task(&mut self, cfg: &CueConfig, index: usize, task: &str, t: f64) -> Option<CueEvent> {
        self.fire(cfg, Cue::TaskChosen, None, None, t)
            .map(|e| e.saying(format!("task {}: {task}", index + 1)))
    }

    /// The cue of a take that could not start because it has no task; `pad_list`: the pad can choose one.
    pub fn no_task(&mut self, cfg: &CueConfig, pad_list: bool, t: f64) -> Option<CueEvent> {
        self.fire(cfg, Cue::TakeDiscarded, None, None, t).map(|e| {
            e.saying(if pad_list {
                "not recording: no task. R2 and D-pad up chooses one".into()
            } else {
                "not recording: no task".into()
            })
        })
    }

    /// The cue of a take the recorder saved (or discarded) at time `t`.
    pub fn take(
        &mut self,
        cfg: &CueConfig,
        saved: bool,
        episode: Option<u64>,
        t: f64,
    ) -> Option<CueEvent> {
        let cue = if saved {
            Cue::TakeSaved
        } else {
            Cue::TakeDiscarded
        };
        self.fire(cfg, cue, None, episode, t)
    }

    fn fire(
        &mut self,
        cfg: &CueConfig,
        cue: Cue,
        side: Option<Side>,
        episode: Option<u64>,
        t: f64,
    ) -> Option<CueEvent> {
        if cfg.off.contains(&cue) {
            return None;
        }
        // Take events always cue: each is a different take.
        let take = matches!(
            cue,
            Cue::TakeSaved
                | Cue::TakeDiscarded
                | Cue::RecordingStarted
                | Cue::TakeSuccess
                | Cue::TakeFailure
                | Cue::TakeMarkedDelete
                | Cue::TaskChosen
        );
        let key = (cue, side);
        if !take {
            if let Some(&at) = self.last.get(&key) {
                if t - at < cfg.refractory_s && t >= at {
                    return None;
                }
            }
        }
        self.last.insert(key, t);
        Some(CueEvent {
            cue,
            side,
            episode,
            say: None,
        })
    }
}

impl CueEvent {
    fn saying(self, say: String) -> CueEvent {
        CueEvent {
            say: Some(say),
            ..self
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motor_effects_follow_the_pattern_in_time() {
        let (fx, total) = motor_effects(Cue::IkFallback.pattern());
        assert_eq!(total, 60 + 70 + 60);
        let m = (0.6f32 * 65535.0).round() as u16;
        assert_eq!(
            fx,
            vec![
                MotorEffect {
                    strong: true,
                    magnitude: m,
                    after_ms: 0,
                    play_ms: 60
                },
                MotorEffect {
                    strong: true,
                    magnitude: m,
                    after_ms: 130,
                    play_ms: 60
                },
            ]
        );
    }

    #[test]
    fn one_motor_steps_end_every_pulse_and_keep_the_patterns_apart() {
        let steps = one_motor_steps(Cue::InputStale.pattern());
        assert_eq!(
            steps,
            vec![
                (0.5, 50),
                (0.0, 60),
                (0.5, 50),
                (0.0, 60),
                (0.5, 50),
                (0.0, 0)
            ]
        );
        // On a one-motor pad the strong/weak split is gone: timing and intensity must still differ.
        for (i, a) in Cue::ALL.iter().enumerate() {
            for b in &Cue::ALL[i + 1..] {
                assert_ne!(
                    one_motor_steps(a.pattern()),
                    one_motor_steps(b.pattern()),
                    "{} and {} feel the same through a joy node",
                    a.name(),
                    b.name()
                );
            }
        }
    }

    #[test]
    fn a_chosen_task_is_said_with_its_number_and_every_choice_cues() {
        let cfg = CueConfig::default();
        let mut w = CueWatch::default();
        let e = w.task(&cfg, 1, "wipe the table", 1.0).unwrap();
        assert_eq!(e.cue, Cue::TaskChosen);
        assert_eq!(e.spoken(), "task 2: wipe the table");
        // Quick presses through the list: each one is said (no refractory time).
        assert_eq!(
            w.task(&cfg, 2, "open the drawer", 1.1).unwrap().spoken(),
            "task 3: open the drawer"
        );
        let e = w.no_task(&cfg, true, 2.0).unwrap();
        assert!(
            e.spoken().contains("no task") && e.spoken().contains("R2"),
            "{}",
            e.spoken()
        );
        let off = CueConfig {
            off: vec![Cue::TaskChosen],
            ..CueConfig::default()
        };
        assert_eq!(w.task(&off, 0, "pick", 3.0), None);
    }

    #[test]
    fn every_pattern_is_short_and_no_two_feel_the_same() {
        for c in Cue::ALL {
            let total: u32 = c.pattern().iter().map(|p| p.on_ms + p.off_ms).sum();
            assert!(total > 0 && total <= 500, "{}: {total} ms", c.name());
            for p in c.pattern() {
                assert!((0.0..=1.0).contains(&p.strong) && (0.0..=1.0).contains(&p.weak));
                assert!(
                    p.strong > 0.0 || p.weak > 0.0,
                    "{}: a silent pulse",
                    c.name()
                );
            }
        }
        for (i, a) in Cue::ALL.iter().enumerate() {
            for b in &Cue::ALL[i + 1..] {
                assert_ne!(a.pattern(), b.pattern(), "{} and {}", a.name(), b.name());
            }
        }
    }
}
