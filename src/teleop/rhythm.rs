//! The recording rhythm of a session (`[recording]`): an optional episode time limit and a reset phase
//! between takes, like lerobot's record loop (record, reset the scene, record the next) but with teleop
//! live throughout. Pure: the core asks it once per tick, with its own clock, whether a take must stop
//! (the limit) or the next one start (the reset is over), and it says what the console counts down.
//! Nothing here writes: during the reset nothing is recorded. A pause freezes both clocks; a latched stop
//! or stale input or robot never lets a take start on its own.

use serde::{Deserialize, Serialize};

/// `[recording]` of the teleop config. Both 0 (the default): takes start and stop by hand only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RhythmConfig {
    /// A take stops (and is saved) after this long (s); 0 = no limit.
    pub episode_s: f64,
    /// After each take, this long to reset the scene (s); the next take then starts on its own.
    /// 0 = no reset phase: the next take is started by hand.
    pub reset_s: f64,
    /// The recorder's disk margin (MB): a take stops (saved) when the free space of the dataset's disk,
    /// less what saving it needs, falls below this, and none starts below it. Read by the recorder,
    /// not the core.
    pub min_free_mb: f64,
    /// Below this much free space (MB) the recorder warns once per take.
    pub warn_free_mb: f64,
    /// A take recorded below this rate (frames per second of its own span) is flagged `slow`; 0 = 90 %
    /// of the dataset's fps. Read by the recorder.
    pub min_rate_hz: f64,
    /// A slow take is not saved (the recorder says why) instead of being saved with the flag, as
    /// Trossen's collector refuses takes below 30 Hz.
    pub refuse_slow: bool,
    /// After a take is saved, this long (s) to label it from the pad or the keys (success, failure,
    /// delete mark); the next take closes it sooner. 0 = no window.
    pub label_window_s: f64,
    /// The session's task list: between takes R2 + D-pad up / down (scripts `{"action":"task",
    /// "arg":"next"}`) make the next / previous one the task of the takes that follow, so an operator
    /// at the robot never needs the keyboard. Empty: the task is typed (`--task`, the console's editor).
    pub tasks: Vec<String>,
}

/// The longest task accepted (characters), in the list and in the console's editor.
pub const MAX_TASK_CHARS: usize = 200;

impl Default for RhythmConfig {
    fn default() -> Self {
        RhythmConfig {
            episode_s: 0.0,
            reset_s: 0.0,
            min_free_mb: 256.0,
            warn_free_mb: 2048.0,
            min_rate_hz: 0.0,
            refuse_slow: false,
            label_window_s: 10.0,
            tasks: Vec::new(),
        }
    }
}

/// Longest episode limit or reset phase accepted (s): a day.
const MAX_S: f64 = 86_400.0;
/// Largest disk margin accepted (MB): a petabyte would be a typo.
const MAX_FREE_MB: f64 = 1.0e7;
/// Largest take rate floor accepted (Hz): the loop's own bound.
const MAX_RATE_HZ: f64 = 1000.0;
/// Longest label window accepted (s): past it the next take has long started.
const MAX_LABEL_S: f64 = 600.0;

impl RhythmConfig {
    pub fn validate(&self) -> Result<(), String> {
        for (key, v) in [
            ("recording.episode_s", self.episode_s),
            ("recording.reset_s", self.reset_s),
        ] {
            if !(v.is_finite() && (0.0..=MAX_S).contains(&v)) {
                return Err(format!(
                    "{key} = {v}: must be 0 (off) or a number of seconds up to {MAX_S}"
                ));
            }
            if v > 0.0 && v < 1.0 {
                return Err(format!(
                    "{key} = {v}: must be 0 (off) or at least 1 s (shorter is no take or no reset)"
                ));
            }
        }
        for (key, v) in [
            ("recording.min_free_mb", self.min_free_mb),
            ("recording.warn_free_mb", self.warn_free_mb),
        ] {
            if !(v.is_finite() && (0.0..=MAX_FREE_MB).contains(&v)) {
                return Err(format!(
                    "{key} = {v}: must be a number of megabytes from 0 to {MAX_FREE_MB}"
                ));
            }
        }
        if !(self.min_rate_hz.is_finite() && (0.0..=MAX_RATE_HZ).contains(&self.min_rate_hz)) {
            return Err(format!(
                "recording.min_rate_hz = {}: must be 0 (90 % of the dataset's fps) or a rate in Hz up to {MAX_RATE_HZ}",
                self.min_rate_hz
            ));
        }
        if !(self.label_window_s.is_finite() && (0.0..=MAX_LABEL_S).contains(&self.label_window_s))
        {
            return Err(format!(
                "recording.label_window_s = {}: must be 0 (no label window) or a number of seconds up to {MAX_LABEL_S}",
                self.label_window_s
            ));
        }
        for (i, task) in self.tasks.iter().enumerate() {
            if task.trim().is_empty() {
                return Err(format!(
                    "recording.tasks[{i}] = {task:?}: a task cannot be empty (it trains language-conditioned policies on an empty prompt): write what the robot does, e.g. \"pick the cup\", or remove the entry"
                ));
            }
            if task.trim() != task {
                return Err(format!(
                    "recording.tasks[{i}] = {task:?}: remove the spaces at its start or end (the dataset's task text is exactly this string)"
                ));
            }
            if task.chars().count() > MAX_TASK_CHARS {
                return Err(format!(
                    "recording.tasks[{i}] = {:?}…: {} characters, at most {MAX_TASK_CHARS}: shorten it",
                    task.chars().take(40).collect::<String>(),
                    task.chars().count()
                ));
            }
            if task.chars().any(char::is_control) {
                return Err(format!(
                    "recording.tasks[{i}] = {task:?}: a task is one line of text without control characters (tabs, newlines)"
                ));
            }
            if let Some(j) = self.tasks[..i].iter().position(|t| t == task) {
                return Err(format!(
                    "recording.tasks[{i}] = {task:?}: the same task as recording.tasks[{j}]: list each task once"
                ));
            }
        }
        Ok(())
    }

    /// The disk margin and warning level in bytes.
    pub fn disk_bytes(&self) -> (u64, u64) {
        let b = |mb: f64| (mb * 1024.0 * 1024.0) as u64;
        (
            b(self.min_free_mb),
            b(self.warn_free_mb.max(self.min_free_mb)),
        )
    }

    /// The rhythm does anything at all.
    pub fn active(&self) -> bool {
        self.episode_s > 0.0 || self.reset_s > 0.0
    }
}

/// Where the session is between takes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
enum Phase {
    #[default]
    Idle,
    Take {
        since: f64,
    },
    Reset {
        until: f64,
    },
}

/// What the rhythm asks of the core this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ask {
    /// The take reached the episode limit: stop and save it.
    StopTake,
    /// The reset phase is over: start the next take.
    StartTake,
}

/// The phase as the console and the trace show it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PhaseKind {
    #[default]
    Idle,
    Take,
    Reset,
}

/// The rhythm's state for the console (the large countdown) and the trace.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RhythmStatus {
    pub phase: PhaseKind,
    /// Seconds left: of the take under a limit, of the reset phase; `None` without either.
    pub left_s: Option<f64>,
    pub paused: bool,
}

#[derive(Debug, Clone, Default)]
pub struct Rhythm {
    phase: Phase,
    /// When the pause began: both clocks resume from where they stood.
    paused_at: Option<f64>,
}

impl Rhythm {
    /// A take started at `now` (by hand or by the rhythm).
    pub fn take_started(&mut self, now: f64) {
        self.phase = Phase::Take {
            since: self.clock(now),
        };
    }

    /// The take ended at `now` (stopped, saved or discarded): the reset phase when there is one.
    pub fn take_ended(&mut self, cfg: &RhythmConfig, now: f64) {
        self.phase = if cfg.reset_s > 0.0 {
            Phase::Reset {
                until: self.clock(now) + cfg.reset_s,
            }
        } else {
            Phase::Idle
        };
    }

    /// No take after all (the start was refused): back to idle, no countdown.
    pub fn cancel(&mut self) {
        self.phase = Phase::Idle;
    }

    pub fn paused(&self) -> bool {
        self.paused_at.is_some()
    }

    /// Pause or resume at `now`; returns whether it is now paused.
    pub fn toggle_pause(&mut self, now: f64) -> bool {
        match self.paused_at.take() {
            Some(at) => {
                // Everything waits as long as the pause lasted.
                let d = (now - at).max(0.0);
                match &mut self.phase {
                    Phase::Take { since } => *since += d,
                    Phase::Reset { until } => *until += d,
                    Phase::Idle => {}
                }
                false
            }
            None => {
                self.paused_at = Some(now);
                true
            }
        }
    }

    /// The time the phase clocks read: frozen at the pause.
    fn clock(&self, now: f64) -> f64 {
        self.paused_at.map_or(now, |at| at.min(now))
    }

    /// What this tick asks. `recording` is the core's flag; `live` means a take may start on its own
    /// (input and robot fresh, no latched stop).
    pub fn tick(
        &mut self,
        cfg: &RhythmConfig,
        now: f64,
        recording: bool,
        live: bool,
    ) -> Option<Ask> {
        if self.paused() || !now.is_finite() {
            return None;
        }
        match self.phase {
            Phase::Take { since } if recording && cfg.episode_s > 0.0 => {
                (now - since >= cfg.episode_s).then_some(Ask::StopTake)
            }
            // A take that ended some other way (a refused start, the recorder gone) is no take.
            Phase::Take { .. } if !recording => {
                self.phase = Phase::Idle;
                None
            }
            Phase::Reset { until } if !recording && live && now >= until => Some(Ask::StartTake),
            _ => None,
        }
    }

    pub fn status(&self, cfg: &RhythmConfig, now: f64) -> RhythmStatus {
        let t = self.clock(now);
        let (phase, left_s) = match self.phase {
            Phase::Idle => (PhaseKind::Idle, None),
            Phase::Take { since } => (
                PhaseKind::Take,
                (cfg.episode_s > 0.0).then(|| (cfg.episode_s - (t - since)).max(0.0)),
            ),
            Phase::Reset { until } => (PhaseKind::Reset, Some((until - t).max(0.0))),
        };
        RhythmStatus {
            phase,
            left_s,
            paused: self.paused(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(episode_s: f64, reset_s: f64) -> RhythmConfig {
        RhythmConfig {
            episode_s,
            reset_s,
            ..Default::default()
        }
    }

    #[test]
    fn a_take_stops_at_the_limit_and_the_next_starts_after_the_reset() {
        let c = cfg(30.0, 10.0);
        let mut r = Rhythm::default();
        r.take_started(5.0);
        assert_eq!(r.tick(&c, 34.9, true, true), None);
        assert_eq!(r.status(&c, 20.0).left_s, Some(15.0));
        assert_eq!(r.tick(&c, 35.0, true, true), Some(Ask::StopTake));
        r.take_ended(&c, 35.0);
        let s = r.status(&c, 38.0);
        assert_eq!((s.phase, s.left_s), (PhaseKind::Reset, Some(7.0)));
        assert_eq!(r.tick(&c, 44.9, false, true), None);
        // Not while stopped or stale: the take waits for live input.
        assert_eq!(r.tick(&c, 45.0, false, false), None);
        assert_eq!(r.tick(&c, 45.5, false, true), Some(Ask::StartTake));
    }

    #[test]
    fn a_pause_freezes_both_clocks() {
        let c = cfg(30.0, 10.0);
        let mut r = Rhythm::default();
        r.take_ended(&c, 0.0);
        assert!(r.toggle_pause(4.0));
        assert_eq!(r.tick(&c, 100.0, false, true), None);
        assert_eq!(r.status(&c, 100.0).left_s, Some(6.0));
        assert!(r.status(&c, 100.0).paused);
        assert!(!r.toggle_pause(100.0));
        assert_eq!(r.tick(&c, 105.9, false, true), None);
        assert_eq!(r.tick(&c, 106.0, false, true), Some(Ask::StartTake));
        r.take_started(106.0);
        r.toggle_pause(110.0);
        assert_eq!(r.tick(&c, 200.0, true, true), None);
        r.toggle_pause(200.0);
        // 4 s were taken before the pause: 26 s left after it.
        assert_eq!(r.status(&c, 200.0).left_s, Some(26.0));
        assert_eq!(r.tick(&c, 226.0, true, true), Some(Ask::StopTake));
    }

    #[test]
    fn without_a_reset_phase_takes_start_by_hand_and_off_does_nothing() {
        let mut r = Rhythm::default();
        let c = cfg(5.0, 0.0);
        r.take_started(0.0);
        assert_eq!(r.tick(&c, 5.0, true, true), Some(Ask::StopTake));
        r.take_ended(&c, 5.0);
        assert_eq!(r.status(&c, 6.0).phase, PhaseKind::Idle);
        assert_eq!(r.tick(&c, 1e6, false, true), None);
        let off = RhythmConfig::default();
        assert!(!off.active());
        r.take_started(0.0);
        assert_eq!(r.tick(&off, 1e6, true, true), None);
        assert_eq!(r.status(&off, 1e6).left_s, None);
        // A take the core no longer records (a refused start) is no take.
        assert_eq!(r.tick(&off, 1e6, false, true), None);
        assert_eq!(r.status(&off, 1e6).phase, PhaseKind::Idle);
    }

    #[test]
    fn bad_values_are_refused_with_the_key() {
        for (e, r) in [(-1.0, 0.0), (f64::NAN, 0.0), (0.0, 0.5), (0.0, 1e9)] {
            let err = cfg(e, r).validate().unwrap_err();
            assert!(err.starts_with("recording."), "{err}");
        }
        assert!(cfg(30.0, 10.0).validate().is_ok());
    }

    #[test]
    fn a_task_list_of_empty_padded_long_or_repeated_tasks_is_refused_naming_the_entry() {
        let with = |tasks: &[&str]| RhythmConfig {
            tasks: tasks.iter().map(|t| t.to_string()).collect(),
            ..Default::default()
        };
        assert!(with(&["pick the cup", "wipe the table"]).validate().is_ok());
        let long = "x".repeat(MAX_TASK_CHARS + 1);
        for (tasks, want) in [
            (
                vec!["pick", ""],
                "recording.tasks[1] = \"\": a task cannot be empty",
            ),
            (
                vec!["  "],
                "recording.tasks[0] = \"  \": a task cannot be empty",
            ),
            (
                vec![" pick"],
                "recording.tasks[0] = \" pick\": remove the spaces",
            ),
            (vec![long.as_str()], "at most 200"),
            (vec!["a\tb"], "without control characters"),
            (
                vec!["a", "b", "a"],
                "recording.tasks[2] = \"a\": the same task as recording.tasks[0]",
            ),
        ] {
            let err = with(&tasks).validate().unwrap_err();
            assert!(err.contains(want), "{tasks:?}: {err}");
        }
    }
}
