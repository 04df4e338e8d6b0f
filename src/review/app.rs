//! The pure core of `untether review`: `update(&mut ReviewApp, Msg) -> Vec<Effect>`.
//! No I/O, no clock, no terminal: keys arrive as [`Key`]s (resolved through the keymap held
//! here), background results as messages; loading, decoding, saving and deleting leave as
//! [`Effect`]s for the executor in `run.rs`.

use crate::dataset::check::{Problem, Report, Severity};
use crate::dataset::meta::{EpisodeMeta, Feature};
use crate::dataset::metrics::EpisodeMetrics;
use crate::dataset::read::EpisodeSeries;
use crate::dataset::sidecar::{Decision, Sidecar};
use crate::dataset::video::Frame;
use crate::keymap::action::{Action, Key, ReviewAction};
use crate::keymap::{Context, Keymap};
use crate::ui::Theme;
use crossterm::event::KeyCode;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SortKey {
    Index,
    Length,
    Task,
    Decision,
    Flags,
    Idle,
    Jerk,
    Lag,
}

impl SortKey {
    pub const ALL: [SortKey; 8] = [
        SortKey::Index,
        SortKey::Length,
        SortKey::Task,
        SortKey::Decision,
        SortKey::Flags,
        SortKey::Idle,
        SortKey::Jerk,
        SortKey::Lag,
    ];
    pub fn name(self) -> &'static str {
        match self {
            SortKey::Index => "index",
            SortKey::Length => "length",
            SortKey::Task => "task",
            SortKey::Decision => "decision",
            SortKey::Flags => "flags",
            SortKey::Idle => "idle",
            SortKey::Jerk => "jerk",
            SortKey::Lag => "lag",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Mode {
    Normal,
    Help,
    Problems,
    /// Typing a filter.
    Filter(String),
    /// Typing the note of an episode.
    Note {
        episode: i64,
        text: String,
    },
    /// Asking before deleting these episodes and trimming these (episode, frames `[from, to)`).
    ConfirmDelete(Vec<u64>, Vec<(u64, [u64; 2])>),
    /// The rewrite runs: progress 0..1.
    Applying(f64),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Table,
    Detail,
}

#[derive(Debug, Clone)]
pub enum Pending<T> {
    Loading,
    Ready(T),
    Failed(String),
}

#[derive(Debug, Clone)]
pub struct Detail {
    pub episode: EpisodeMeta,
    pub data: Pending<EpisodeSeries>,
    pub frame: usize,
    pub playing: bool,
    /// Index into `ReviewApp::signals`.
    pub feature: usize,
    /// None = every dimension.
    pub dim: Option<usize>,
    /// Index into `ReviewApp::cameras`.
    pub camera: usize,
    /// The last decoded frame: (frame number, camera key, image or error).
    pub image: Option<(usize, String, Result<Frame, String>)>,
    /// Fractional frames accumulated by ticks while playing.
    pub play_accum: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    LoadEpisode(EpisodeMeta),
    DecodeFrame {
        episode: EpisodeMeta,
        camera: String,
        frame: usize,
    },
    SaveSidecar(Sidecar),
    /// Delete these episodes and trim these, in one rebuild.
    ApplyDeletions(Vec<u64>, Vec<(u64, [u64; 2])>),
    Quit,
}

#[derive(Debug, Clone)]
pub enum Msg {
    Key(Key),
    /// Wall time passed (drives playback).
    Tick {
        dt_s: f64,
    },
    MetricsProgress(f64),
    MetricsDone(Result<Vec<EpisodeMetrics>, String>),
    CheckDone(Report),
    EpisodeLoaded {
        episode_index: u64,
        result: Result<EpisodeSeries, String>,
    },
    FrameDecoded {
        episode_index: u64,
        camera: String,
        frame: usize,
        result: Result<Frame, String>,
    },
    DeleteProgress(f64),
    /// The rewrite finished: the new episode list (or why it failed; the original is untouched).
    /// The apply finished: (deleted, trimmed, the new episodes) or why it failed.
    DeleteDone(Result<Applied, String>),
}

pub struct ReviewApp {
    pub title: String,
    pub fps: f64,
    pub episodes: Vec<EpisodeMeta>,
    pub signals: Vec<Feature>,
    pub cameras: Vec<Feature>,
    /// Same order as `episodes`.
    pub metrics: Vec<Option<EpisodeMetrics>>,
    pub metrics_progress: Option<f64>,
    pub metrics_error: Option<String>,
    pub problems: Option<Vec<Problem>>,
    /// Reader warnings (shown with the problems).
    pub warnings: Vec<String>,
    pub sidecar: Sidecar,
    pub sort: SortKey,
    pub descending: bool,
    pub filter: String,
    pub flagged_only: bool,
    /// Row positions into `episodes`, in display order.
    pub visible: Vec<usize>,
    /// Cursor into `visible`.
    pub selected: usize,
    pub view: View,
    pub mode: Mode,
    pub detail: Option<Detail>,
    pub status: String,
    pub keymap: Keymap,
    pub theme: Theme,
    pub quit: bool,
}

impl ReviewApp {
    pub fn new(
        title: String,
        fps: f64,
        episodes: Vec<EpisodeMeta>,
        features: &[Feature],
        sidecar: Sidecar,
        keymap: Keymap,
        theme: Theme,
    ) -> ReviewApp {
        let n = episodes.len();
        // The state first, then the action, then the rest as info.json lists them.
        let rank = |k: &str| match k {
            "observation.state" => 0,
            "action" => 1,
            _ => 2,
        };
        let mut signals: Vec<Feature> =
            features.iter().filter(|f| f.is_signal()).cloned().collect();
        signals.sort_by_key(|f| rank(&f.key));
        let mut app = ReviewApp {
            title,
            fps,
            episodes,
            signals,
            cameras: features.iter().filter(|f| f.is_camera()).cloned().collect(),
            metrics: vec![None; n],
            metrics_progress: Some(0.0),
            metrics_error: None,
            problems: None,
            warnings: Vec::new(),
            sidecar,
            sort: SortKey::Index,
            descending: false,
            filter: String::new(),
            flagged_only: false,
            visible: Vec::new(),
            selected: 0,
            view: View::Table,
            mode: Mode::Normal,
            detail: None,
            status: String::new(),
            keymap,
            theme,
            quit: false,
        };
        app.refresh_visible();
        app
    }

    pub fn selected_row(&self) -> Option<usize> {
        self.visible.get(self.selected).copied()
    }

    pub fn selected_episode(&self) -> Option<&EpisodeMeta> {
        self.selected_row().and_then(|r| self.episodes.get(r))
    }

    pub fn error_count(&self) -> usize {
        self.problems
            .as_ref()
            .map(|p| p.iter().filter(|p| p.severity == Severity::Error).count())
            .unwrap_or(0)
    }

    fn flags_of(&self, row: usize) -> usize {
        self.metrics
            .get(row)
            .and_then(|m| m.as_ref())
            .map(|m| m.flags.len())
            .unwrap_or(0)
    }

    /// Text a filter matches against: task, note, label, decision, flags.
    fn haystack(&self, row: usize) -> String {
        let e = &self.episodes[row];
        let notes = self.sidecar.get(e.episode_i64());
        let mut s = e.task_label();
        if let Some(n) = notes {
            s.push(' ');
            s.push_str(&n.note);
            s.push(' ');
            s.push_str(&n.label);
            if let Some(d) = n.decision {
                s.push(' ');
                s.push_str(d.label());
            }
        }
        if let Some(Some(m)) = self.metrics.get(row) {
            for f in &m.flags {
                s.push(' ');
                s.push_str(f.label());
            }
        }
        s.to_lowercase()
    }

    pub fn refresh_visible(&mut self) {
        let keep_ep = self.selected_episode().map(|e| e.episode_index);
        let needle = self.filter.to_lowercase();
        let mut rows: Vec<usize> = (0..self.episodes.len())
            .filter(|&r| !self.flagged_only || self.flags_of(r) > 0)
            .filter(|&r| {
                needle.is_empty()
                    || self.episodes[r].episode_i64().to_string() == needle
                    || self.haystack(r).contains(&needle)
            })
            .collect();
        let metric = |r: usize, f: &dyn Fn(&EpisodeMetrics) -> Option<f64>| -> f64 {
            self.metrics
                .get(r)
                .and_then(|m| m.as_ref())
                .and_then(f)
                .unwrap_or(f64::NEG_INFINITY)
        };
        let decision_rank = |r: usize| match self
            .sidecar
            .get(self.episodes[r].episode_i64())
            .and_then(|n| n.decision)
        {
            Some(Decision::Delete) => 0,
            Some(Decision::NeedsReview) => 1,
            None => 2,
            Some(Decision::Keep) => 3,
        };
        match self.sort {
            SortKey::Index => rows.sort_by_key(|&r| self.episodes[r].episode_i64()),
            SortKey::Length => rows.sort_by_key(|&r| self.episodes[r].length),
            SortKey::Task => rows.sort_by_key(|&r| self.episodes[r].task_label()),
            SortKey::Decision => rows.sort_by_key(|&r| decision_rank(r)),
            SortKey::Flags => rows.sort_by_key(|&r| std::cmp::Reverse(self.flags_of(r))),
            SortKey::Idle => rows.sort_by(|&a, &b| {
                metric(a, &|m| m.idle_fraction).total_cmp(&metric(b, &|m| m.idle_fraction))
            }),
            SortKey::Jerk => rows.sort_by(|&a, &b| {
                metric(a, &|m| m.jerk_rms).total_cmp(&metric(b, &|m| m.jerk_rms))
            }),
            SortKey::Lag => {
                rows.sort_by(|&a, &b| metric(a, &|m| m.lag_s).total_cmp(&metric(b, &|m| m.lag_s)))
            }
        }
        if self.descending {
            rows.reverse();
        }
        self.visible = rows;
        self.selected = keep_ep
            .and_then(|e| {
                self.visible
                    .iter()
                    .position(|&r| self.episodes[r].episode_index == e)
            })
            .unwrap_or(0)
            .min(self.visible.len().saturating_sub(1));
    }

    fn move_cursor(&mut self, delta: isize) {
        if self.visible.is_empty() {
            return;
        }
        let max = self.visible.len() as isize - 1;
        self.selected = (self.selected as isize + delta).clamp(0, max) as usize;
    }

    fn decide(&mut self, d: Decision) -> Vec<Effect> {
        // The episode on screen: the open one in the detail view, else the highlighted row (never a
        // detail left open behind the table).
        let Some(e) = self.current_episode_index() else {
            return vec![];
        };
        self.sidecar.edit(e, |n| {
            n.decision = if n.decision == Some(d) { None } else { Some(d) };
        });
        self.status = format!(
            "episode {e}: {}",
            self.sidecar
                .get(e)
                .and_then(|n| n.decision)
                .map(|d| d.label())
                .unwrap_or("undecided")
        );
        vec![Effect::SaveSidecar(self.sidecar.clone())]
    }

    /// The episode_index as the file holds it (negative ones too): the sidecar's key.
    fn current_episode_index(&self) -> Option<i64> {
        match (&self.view, &self.detail) {
            (View::Detail, Some(d)) => Some(d.episode.episode_i64()),
            _ => self.selected_episode().map(EpisodeMeta::episode_i64),
        }
    }

    fn open_detail(&mut self) -> Vec<Effect> {
        let Some(ep) = self.selected_episode().cloned() else {
            return vec![];
        };
        let keep_feature = self.detail.as_ref().map(|d| (d.feature, d.dim, d.camera));
        let (feature, dim, camera) = keep_feature.unwrap_or((0, None, 0));
        self.detail = Some(Detail {
            episode: ep.clone(),
            data: Pending::Loading,
            frame: 0,
            playing: false,
            feature: feature.min(self.signals.len().saturating_sub(1)),
            dim,
            camera: camera.min(self.cameras.len().saturating_sub(1)),
            image: None,
            play_accum: 0.0,
        });
        self.view = View::Detail;
        let mut fx = vec![Effect::LoadEpisode(ep)];
        fx.extend(self.frame_effect());
        fx
    }

    fn frame_effect(&self) -> Option<Effect> {
        let d = self.detail.as_ref()?;
        let cam = self.cameras.get(d.camera)?;
        Some(Effect::DecodeFrame {
            episode: d.episode.clone(),
            camera: cam.key.clone(),
            frame: d.frame,
        })
    }

    fn seek(&mut self, delta: i64) -> Vec<Effect> {
        let Some(d) = self.detail.as_mut() else {
            return vec![];
        };
        let last = d.episode.length.saturating_sub(1) as i64;
        let f = (d.frame as i64 + delta).clamp(0, last.max(0)) as usize;
        if f == d.frame {
            return vec![];
        }
        d.frame = f;
        self.frame_effect().into_iter().collect()
    }

    fn dim_count(&self) -> usize {
        self.detail
            .as_ref()
            .and_then(|d| self.signals.get(d.feature))
            .map(|f| f.dim())
            .unwrap_or(0)
    }

    fn on_action(&mut self, action: Action) -> Vec<Effect> {
        let page = 10;
        let in_detail = self.view == View::Detail;
        match action {
            Action::Quit => {
                self.quit = true;
                vec![Effect::Quit]
            }
            Action::Help => {
                self.mode = Mode::Help;
                vec![]
            }
            Action::ToggleTheme => {
                self.theme = self.theme.toggled();
                vec![]
            }
            Action::Back => {
                if in_detail {
                    self.view = View::Table;
                    if let Some(d) = self.detail.as_mut() {
                        d.playing = false;
                    }
                }
                vec![]
            }
            Action::Up
            | Action::Down
            | Action::PageUp
            | Action::PageDown
            | Action::First
            | Action::Last => {
                let delta = match action {
                    Action::Up => -1,
                    Action::Down => 1,
                    Action::PageUp => -page,
                    Action::PageDown => page,
                    Action::First => isize::MIN / 2,
                    _ => isize::MAX / 2,
                };
                self.move_cursor(delta);
                // In the detail view the list keys move to the neighbouring episode.
                if in_detail {
                    return self.open_detail();
                }
                vec![]
            }
            Action::PlayPause if in_detail => {
                if let Some(d) = self.detail.as_mut() {
                    d.playing = !d.playing;
                    if d.frame + 1 >= d.episode.length as usize {
                        d.frame = 0;
                    }
                }
                vec![]
            }
            Action::StepForward if in_detail => self.seek(1),
            Action::StepBack if in_detail => self.seek(-1),
            Action::NextCamera if in_detail => {
                let n = self.cameras.len();
                if let Some(d) = self.detail.as_mut() {
                    if n > 0 {
                        d.camera = (d.camera + 1) % n;
                    }
                }
                self.frame_effect().into_iter().collect()
            }
            Action::Label(l) => {
                let Some(e) = self.current_episode_index() else {
                    return vec![];
                };
                self.sidecar.edit(e, |n| n.set_label(l));
                vec![Effect::SaveSidecar(self.sidecar.clone())]
            }
            Action::MarkDelete => self.decide(Decision::Delete),
            Action::ApplyDeletions => {
                let del = self.sidecar.to_delete();
                let trims = self.sidecar.to_trim();
                if del.is_empty() && trims.is_empty() {
                    self.status = "no episode is marked for deletion or trimming".into();
                } else if del.len() >= self.episodes.len() {
                    self.status =
                        "every episode is marked: a dataset must keep at least one".into();
                } else {
                    self.mode = Mode::ConfirmDelete(del, trims);
                }
                vec![]
            }
            Action::Review(r) => self.on_review(r),
            _ => vec![],
        }
    }

    fn on_review(&mut self, r: ReviewAction) -> Vec<Effect> {
        let in_detail = self.view == View::Detail;
        let fps = self.fps.max(1.0).round() as i64;
        match r {
            ReviewAction::Open if !in_detail => self.open_detail(),
            ReviewAction::Sort => {
                let i = SortKey::ALL
                    .iter()
                    .position(|&s| s == self.sort)
                    .unwrap_or(0);
                self.sort = SortKey::ALL[(i + 1) % SortKey::ALL.len()];
                self.refresh_visible();
                self.status = format!("sorted by {}", self.sort.name());
                vec![]
            }
            ReviewAction::Reverse => {
                self.descending = !self.descending;
                self.refresh_visible();
                vec![]
            }
            ReviewAction::Filter => {
                self.mode = Mode::Filter(self.filter.clone());
                vec![]
            }
            ReviewAction::FlaggedOnly => {
                self.flagged_only = !self.flagged_only;
                self.refresh_visible();
                vec![]
            }
            ReviewAction::Keep => self.decide(Decision::Keep),
            ReviewAction::NeedsReview => self.decide(Decision::NeedsReview),
            ReviewAction::Note => {
                if let Some(e) = self.current_episode_index() {
                    let text = self
                        .sidecar
                        .get(e)
                        .map(|n| n.note.clone())
                        .unwrap_or_default();
                    self.mode = Mode::Note { episode: e, text };
                }
                vec![]
            }
            ReviewAction::NextFeature | ReviewAction::PrevFeature if in_detail => {
                let n = self.signals.len();
                if let Some(d) = self.detail.as_mut() {
                    if n > 0 {
                        d.feature = if r == ReviewAction::NextFeature {
                            (d.feature + 1) % n
                        } else {
                            (d.feature + n - 1) % n
                        };
                        d.dim = None;
                    }
                }
                vec![]
            }
            ReviewAction::NextDim | ReviewAction::PrevDim if in_detail => {
                let n = self.dim_count();
                if let Some(d) = self.detail.as_mut() {
                    if n > 0 {
                        d.dim = Some(match (d.dim, r) {
                            (None, ReviewAction::NextDim) => 0,
                            (None, _) => n - 1,
                            (Some(x), ReviewAction::NextDim) => (x + 1) % n,
                            (Some(x), _) => (x + n - 1) % n,
                        });
                    }
                }
                vec![]
            }
            ReviewAction::AllDims => {
                if let Some(d) = self.detail.as_mut() {
                    d.dim = None;
                }
                vec![]
            }
            ReviewAction::JumpForward if in_detail => self.seek(fps),
            ReviewAction::JumpBack if in_detail => self.seek(-fps),
            ReviewAction::Problems => {
                self.mode = Mode::Problems;
                vec![]
            }
            ReviewAction::TrimStart | ReviewAction::TrimEnd if in_detail => {
                let Some(d) = self.detail.as_ref() else {
                    return vec![];
                };
                let (e, len, f) = (d.episode.episode_index, d.episode.length, d.frame as u64);
                let [a, b] = self.sidecar.get(e).and_then(|n| n.trim).unwrap_or([0, len]);
                let [a, b] = if r == ReviewAction::TrimStart {
                    [f.min(b.saturating_sub(1)), b]
                } else {
                    [a, (f + 1).max(a + 1).min(len)]
                };
                let whole = [a, b] == [0, len];
                self.sidecar
                    .edit(e, |n| n.trim = (!whole).then_some([a, b]));
                let fps = self.fps.max(1.0);
                self.status = if whole {
                    "trim mark cleared: the whole episode is kept".into()
                } else {
                    format!(
                        "trim: keep frames {a}..{b} ({:.2}–{:.2} s of {:.2} s); applied with the deletions",
                        a as f64 / fps,
                        b as f64 / fps,
                        len as f64 / fps
                    )
                };
                vec![Effect::SaveSidecar(self.sidecar.clone())]
            }
            _ => vec![],
        }
    }

    fn on_text_key(&mut self, key: &Key) -> Vec<Effect> {
        let (text, is_note) = match &mut self.mode {
            Mode::Filter(t) => (t, false),
            Mode::Note { text, .. } => (text, true),
            _ => return vec![],
        };
        match key.code {
            KeyCode::Char(c) if !key.ctrl && !key.alt => {
                text.push(c);
                if !is_note {
                    self.filter = text.clone();
                    self.refresh_visible();
                }
                vec![]
            }
            KeyCode::Backspace => {
                text.pop();
                if !is_note {
                    self.filter = text.clone();
                    self.refresh_visible();
                }
                vec![]
            }
            KeyCode::Esc => {
                if !is_note {
                    self.filter.clear();
                    self.refresh_visible();
                }
                self.mode = Mode::Normal;
                vec![]
            }
            KeyCode::Enter => {
                let mode = std::mem::replace(&mut self.mode, Mode::Normal);
                match mode {
                    Mode::Note { episode, text } => {
                        self.sidecar
                            .edit(episode, |n| n.note = text.trim().to_string());
                        self.status = format!("episode {episode}: note saved");
                        vec![Effect::SaveSidecar(self.sidecar.clone())]
                    }
                    _ => vec![],
                }
            }
            _ => vec![],
        }
    }

    /// Frames to advance for `dt_s` of playback.
    fn on_tick(&mut self, dt_s: f64) -> Vec<Effect> {
        let fps = self.fps;
        let Some(d) = self.detail.as_mut() else {
            return vec![];
        };
        if !d.playing || self.view != View::Detail || !(dt_s > 0.0) {
            return vec![];
        }
        d.play_accum += dt_s * fps;
        let step = d.play_accum.floor() as i64;
        if step < 1 {
            return vec![];
        }
        d.play_accum -= step as f64;
        let last = d.episode.length.saturating_sub(1) as usize;
        if d.frame >= last {
            d.playing = false;
            return vec![];
        }
        let before = d.frame;
        let fx = self.seek(step);
        if let Some(d) = self.detail.as_mut() {
            if d.frame == before || d.frame >= last {
                d.playing = d.frame < last;
            }
        }
        fx
    }
}

/// A finished apply: the episodes deleted, those trimmed (episode, frames kept), the new episodes.
pub type Applied = (Vec<u64>, Vec<(u64, [u64; 2])>, Vec<EpisodeMeta>);

/// The review state machine.
pub fn update(app: &mut ReviewApp, msg: Msg) -> Vec<Effect> {
    match msg {
        Msg::Key(key) => match &app.mode {
            Mode::Filter(_) | Mode::Note { .. } => app.on_text_key(&key),
            Mode::Help | Mode::Problems => {
                app.mode = Mode::Normal;
                vec![]
            }
            Mode::ConfirmDelete(del, trims) => {
                let (del, trims) = (del.clone(), trims.clone());
                match app.keymap.lookup(Context::Confirm, &key).map(|b| b.run) {
                    Some(Action::ConfirmYes) => {
                        app.mode = Mode::Applying(0.0);
                        app.status = format!(
                            "deleting {} and trimming {} episode(s)…",
                            del.len(),
                            trims.len()
                        );
                        vec![Effect::ApplyDeletions(del, trims)]
                    }
                    Some(Action::ConfirmNo) => {
                        app.mode = Mode::Normal;
                        app.status = "deletion cancelled".into();
                        vec![]
                    }
                    _ => vec![],
                }
            }
            // Keys wait while the rewrite runs (quitting mid-way is safe but confusing).
            Mode::Applying(_) => vec![],
            Mode::Normal => match app.keymap.lookup(Context::Review, &key).map(|b| b.run) {
                Some(a) => app.on_action(a),
                None => vec![],
            },
        },
        Msg::Tick { dt_s } => app.on_tick(dt_s),
        Msg::MetricsProgress(p) => {
            app.metrics_progress = Some(p.clamp(0.0, 1.0));
            vec![]
        }
        Msg::MetricsDone(r) => {
            app.metrics_progress = None;
            match r {
                Ok(all) => {
                    for m in all {
                        if let Some(row) = app
                            .episodes
                            .iter()
                            .position(|e| e.episode_index == m.episode_index)
                        {
                            app.metrics[row] = Some(m);
                        }
                    }
                }
                Err(e) => app.metrics_error = Some(e),
            }
            app.refresh_visible();
            vec![]
        }
        Msg::CheckDone(rep) => {
            let n = rep.errors();
            app.problems = Some(rep.problems);
            if n > 0 {
                app.status = format!("check: {n} problem(s) — press the problems key to see them");
            }
            vec![]
        }
        Msg::EpisodeLoaded {
            episode_index,
            result,
        } => {
            if let Some(d) = app.detail.as_mut() {
                if d.episode.episode_index == episode_index {
                    d.data = match result {
                        Ok(x) => Pending::Ready(x),
                        Err(e) => Pending::Failed(e),
                    };
                }
            }
            vec![]
        }
        Msg::FrameDecoded {
            episode_index,
            camera,
            frame,
            result,
        } => {
            if let Some(d) = app.detail.as_mut() {
                if d.episode.episode_index == episode_index {
                    d.image = Some((frame, camera, result));
                }
            }
            vec![]
        }
        Msg::DeleteProgress(p) => {
            if matches!(app.mode, Mode::Applying(_)) {
                app.mode = Mode::Applying(p.clamp(0.0, 1.0));
            }
            vec![]
        }
        Msg::DeleteDone(r) => {
            app.mode = Mode::Normal;
            match r {
                Ok((deleted, trimmed, episodes)) => {
                    app.sidecar.apply_trims(&trimmed);
                    app.sidecar.renumber_after_delete(&deleted);
                    app.status = format!(
                        "deleted {} and trimmed {} episode(s); {} remain (checked before the swap)",
                        deleted.len(),
                        trimmed.len(),
                        episodes.len()
                    );
                    app.metrics = vec![None; episodes.len()];
                    app.metrics_progress = Some(0.0);
                    app.episodes = episodes;
                    app.detail = None;
                    app.view = View::Table;
                    app.refresh_visible();
                    vec![Effect::SaveSidecar(app.sidecar.clone())]
                }
                Err(e) => {
                    app.status = format!("deletion failed, dataset unchanged: {e}");
                    vec![]
                }
            }
        }
    }
}
