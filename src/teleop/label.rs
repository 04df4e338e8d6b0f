//! The "label this take" window: right after a take is saved the operator gives it a verdict from the
//! pad or the keys (success, failure, or the deletion mark) without walking to the laptop; the runtime
//! writes it into the dataset's notes, the one store `untether review` reads. Pure: the runtime says
//! what became of a stopped take (`answer`), the core asks each tick (`tick`) and turns a verdict into
//! an effect. The window opens when the save is confirmed and closes when the next take starts, when
//! the saved episode is discarded, or `[recording] label_window_s` after it opened. A verdict given
//! between the stop and the recorder's answer (a fraction of a second) waits for the answer.
//! May not touch: I/O, clocks (time is an argument).

use serde::{Deserialize, Serialize};

/// What the operator says about the take just saved. The last one given wins: success and failure
/// are the episode's label (and lift a deletion mark given in the same window), `delete` marks it for
/// deletion (review applies the marks) and clears the label.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TakeVerdict {
    Success,
    Failure,
    Delete,
}

impl TakeVerdict {
    pub fn name(self) -> &'static str {
        match self {
            TakeVerdict::Success => "success",
            TakeVerdict::Failure => "failure",
            TakeVerdict::Delete => "marked for deletion",
        }
    }
}

/// Where the window is: waiting for the recorder's answer on a stopped take, open for a verdict, or
/// closed (expired, the next take started, the episode discarded).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelState {
    Awaiting,
    Open,
    Closed,
}

impl LabelState {
    pub fn name(self) -> &'static str {
        match self {
            LabelState::Awaiting => "awaiting",
            LabelState::Open => "open",
            LabelState::Closed => "closed",
        }
    }
}

/// The window, for the console and the trace.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LabelStatus {
    pub state: LabelState,
    /// Open: the episode the verdict goes to; closed: the last window's (`None` before the first).
    pub episode: Option<u64>,
    /// Open: seconds until the window closes.
    pub left_s: Option<f64>,
    /// The verdict given so far (awaiting: the one that waits for the answer; closed: the last
    /// window's, as written).
    pub verdict: Option<TakeVerdict>,
}

impl LabelStatus {
    /// The open window: episode, seconds left, verdict so far.
    pub fn open(&self) -> Option<(u64, f64, Option<TakeVerdict>)> {
        match (self.state, self.episode) {
            (LabelState::Open, Some(e)) => Some((e, self.left_s.unwrap_or(0.0), self.verdict)),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Open {
    episode: u64,
    until: f64,
    verdict: Option<TakeVerdict>,
}

/// The window's state inside the core.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelWindow {
    /// A take was stopped and the recorder has not said yet whether it was saved.
    awaiting: bool,
    /// A verdict given while awaiting: applied when the take is saved, dropped when it is not.
    pending: Option<TakeVerdict>,
    /// The recorder's answer, taken up on the next tick: `Some(episode)` saved, `None` not saved.
    answer: Option<Option<u64>>,
    open: Option<Open>,
    /// The last window that closed: its episode and verdict.
    last: Option<(u64, Option<TakeVerdict>)>,
}

/// What a verdict did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Given {
    /// Goes to this episode now.
    Now(u64),
    /// Waits for the recorder's answer.
    Pending,
    /// Nothing to label: no take was saved just now.
    Refused,
}

impl LabelWindow {
    /// A take was stopped (to be saved): a verdict may come before the answer.
    pub fn take_stopped(&mut self) {
        self.shut();
        self.awaiting = true;
        self.pending = None;
    }

    /// A take started, or the saved episode was discarded: nothing to label any more.
    pub fn close(&mut self) {
        self.shut();
        self.awaiting = false;
        self.pending = None;
        self.answer = None;
    }

    /// Closes the open window, keeping what it was for the status.
    fn shut(&mut self) {
        if let Some(o) = self.open.take() {
            self.last = Some((o.episode, o.verdict));
        }
    }

    /// The recorder's word on the take that ended: saved as `episode`, or not saved (`None`).
    pub fn answer(&mut self, episode: Option<u64>) {
        self.answer = Some(episode);
    }

    /// Each tick: takes up the answer (opening the window unless a take is being recorded or the
    /// window is off), closes an expired window. Returns the pending verdict to write, if the take it
    /// waited for was saved.
    pub fn tick(&mut self, now: f64, window_s: f64, recording: bool) -> Option<(u64, TakeVerdict)> {
        let mut out = None;
        if let Some(answer) = self.answer.take() {
            let pending = self.pending.take();
            self.awaiting = false;
            self.open = match answer {
                Some(episode) if !recording && window_s > 0.0 => Some(Open {
                    episode,
                    until: now + window_s,
                    verdict: pending,
                }),
                _ => None,
            };
            if let (Some(v), Some(o)) = (pending, self.open) {
                out = Some((o.episode, v));
            }
        }
        if self.open.is_some_and(|o| now >= o.until) {
            self.shut();
        }
        out
    }

    /// The operator's verdict.
    pub fn give(&mut self, v: TakeVerdict) -> Given {
        if let Some(o) = &mut self.open {
            o.verdict = Some(v);
            return Given::Now(o.episode);
        }
        if self.awaiting {
            self.pending = Some(v);
            return Given::Pending;
        }
        Given::Refused
    }

    /// A verdict would be taken now (the window is open, or the save is being answered): the pad's
    /// label buttons mean labels only then.
    pub fn accepts(&self) -> bool {
        self.open.is_some() || self.awaiting
    }

    pub fn status(&self, now: f64) -> LabelStatus {
        if let Some(o) = self.open {
            return LabelStatus {
                state: LabelState::Open,
                episode: Some(o.episode),
                left_s: Some((o.until - now).max(0.0)),
                verdict: o.verdict,
            };
        }
        if self.awaiting {
            return LabelStatus {
                state: LabelState::Awaiting,
                episode: None,
                left_s: None,
                verdict: self.pending,
            };
        }
        LabelStatus {
            state: LabelState::Closed,
            episode: self.last.map(|l| l.0),
            left_s: None,
            verdict: self.last.and_then(|l| l.1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_take_opens_the_window_until_it_expires() {
        let mut w = LabelWindow::default();
        assert_eq!(w.give(TakeVerdict::Success), Given::Refused);
        w.take_stopped();
        w.answer(Some(4));
        assert_eq!(w.tick(10.0, 8.0, false), None);
        assert_eq!(w.give(TakeVerdict::Failure), Given::Now(4));
        assert_eq!(w.give(TakeVerdict::Delete), Given::Now(4));
        let (episode, left_s, verdict) = w.status(12.0).open().unwrap();
        assert_eq!((episode, verdict), (4, Some(TakeVerdict::Delete)));
        assert!((left_s - 6.0).abs() < 1e-12);
        w.tick(17.99, 8.0, false);
        assert!(w.accepts());
        w.tick(18.0, 8.0, false);
        assert!(!w.accepts() && w.status(18.0).open().is_none());
        // Closed, it still says what the last window was and what it got.
        let s = w.status(18.0);
        assert_eq!(s.state, LabelState::Closed);
        assert_eq!(
            (s.episode, s.verdict, s.left_s),
            (Some(4), Some(TakeVerdict::Delete), None)
        );
        assert_eq!(w.give(TakeVerdict::Success), Given::Refused);
    }

    #[test]
    fn a_verdict_before_the_answer_waits_and_is_dropped_when_nothing_was_saved() {
        let mut w = LabelWindow::default();
        assert_eq!(w.status(0.0).state, LabelState::Closed);
        assert_eq!(w.status(0.0).episode, None);
        w.take_stopped();
        assert_eq!(w.give(TakeVerdict::Success), Given::Pending);
        let s = w.status(0.5);
        assert_eq!(
            (s.state, s.verdict),
            (LabelState::Awaiting, Some(TakeVerdict::Success))
        );
        w.answer(Some(2));
        assert_eq!(w.tick(1.0, 5.0, false), Some((2, TakeVerdict::Success)));
        assert_eq!(w.status(1.0).verdict, Some(TakeVerdict::Success));
        assert_eq!(w.status(1.0).state, LabelState::Open);

        let mut w = LabelWindow::default();
        w.take_stopped();
        assert_eq!(w.give(TakeVerdict::Failure), Given::Pending);
        // The take was refused (too slow): nothing to label, the verdict goes nowhere.
        w.answer(None);
        assert_eq!(w.tick(1.0, 5.0, false), None);
        assert!(!w.accepts());
        assert_eq!(w.give(TakeVerdict::Failure), Given::Refused);
    }

    #[test]
    fn a_new_take_or_a_late_answer_while_recording_opens_nothing() {
        let mut w = LabelWindow::default();
        w.take_stopped();
        w.answer(Some(0));
        w.tick(1.0, 5.0, false);
        w.close();
        assert!(!w.accepts());
        let s = w.status(1.5);
        assert_eq!(
            (s.state, s.episode, s.verdict),
            (LabelState::Closed, Some(0), None)
        );
        w.take_stopped();
        w.answer(Some(1));
        assert_eq!(w.tick(2.0, 5.0, true), None);
        assert!(!w.accepts());
        // The window switched off.
        w.take_stopped();
        w.answer(Some(2));
        w.tick(3.0, 0.0, false);
        assert!(!w.accepts());
    }
}
