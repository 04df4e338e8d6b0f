//! The pure core of `untether review`: `update(&mut ReviewApp, Msg) -> Vec<Effect>`.
//! No I/O, no clock, no terminal: keys arrive as [`Key`]s (resolved through the keymap held
//! here), background results as messages; loading, decoding, saving and deleting leave as
//! [`Effect`]s for the executor in `run.rs`.

use super::filter::{self, Filter};
use crate::dataset::check::{Problem, Report, Severity};
use crate::dataset::edit::{index_map, index_map_text};
use crate::dataset::meta::{EpisodeMeta, Feature};
use crate::dataset::metrics::EpisodeMetrics;
use crate::dataset::read::EpisodeSeries;
use crate::dataset::sidecar::{Decision, EpisodeLabel, EpisodeNotes, Sidecar};
use crate::dataset::video::Frame;
use crate::keymap::action::{Action, Key, ReviewAction};
use crate::keymap::{Context, Keymap};
use crate::ui::Theme;
use crossterm::event::KeyCode;
use std::sync::Arc;

/// Playback speeds (× the dataset's fps), slowest first.
pub const SPEEDS: [f64; 4] = [0.5, 1.0, 2.0, 4.0];

/// A camera's last decoded frame: (frame number, the image or why there is none).
pub type Shown = (usize, Result<Arc<Frame>, String>);

/// How the detail view shows the cameras.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraLayout {
    /// One camera (`NextCamera` picks which).
    One,
    /// Every camera of the episode at once, on one transport.
    Grid,
}

/// The column the table is sorted by: every column of the table, in its order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SortKey {
    Index,
    Length,
    Duration,
    Decision,
    Label,
    Flags,
    Idle,
    Jerk,
    Lag,
    Grip,
    Drop,
    Task,
    Note,
}

impl SortKey {
    /// In the table's column order: the sort keys move along the header.
    pub const ALL: [SortKey; 13] = [
        SortKey::Index,
        SortKey::Length,
        SortKey::Duration,
        SortKey::Decision,
        SortKey::Label,
        SortKey::Flags,
        SortKey::Idle,
        SortKey::Jerk,
        SortKey::Lag,
        SortKey::Grip,
        SortKey::Drop,
        SortKey::Task,
        SortKey::Note,
    ];
    pub fn name(self) -> &'static str {
        match self {
            SortKey::Index => "episode",
            SortKey::Length => "length",
            SortKey::Duration => "duration",
            SortKey::Decision => "decision",
            SortKey::Label => "label",
            SortKey::Flags => "flags",
            SortKey::Idle => "idle",
            SortKey::Jerk => "jerk",
            SortKey::Lag => "lag",
            SortKey::Grip => "grip",
            SortKey::Drop => "drop",
            SortKey::Task => "task",
            SortKey::Note => "note",
        }
    }
    /// The next (`step` 1) or previous (-1) column, wrapping.
    fn step(self, step: isize) -> SortKey {
        let n = SortKey::ALL.len() as isize;
        let i = SortKey::ALL.iter().position(|&s| s == self).unwrap_or(0) as isize;
        SortKey::ALL[(i + step).rem_euclid(n) as usize]
    }
}

/// A change to the notes that one key applies to one or many episodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    /// Set (or, `None`, clear) the decision.
    Decide(Option<Decision>),
    Label(EpisodeLabel),
}

impl Mark {
    fn describe(self) -> &'static str {
        match self {
            Mark::Decide(Some(d)) => d.label(),
            Mark::Decide(None) => "undecided",
            Mark::Label(EpisodeLabel::Clear) => "label cleared",
            Mark::Label(l) => l.as_str(),
        }
    }
}

/// The rows a decision acts on besides the highlighted one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Selection {
    /// From this position in `visible` to the cursor.
    Range { anchor: usize },
    /// Every visible (filtered) row.
    All,
}

/// A mark touching more episodes than this asks first.
pub const BULK_CONFIRM_ABOVE: usize = 5;
/// Undo levels kept.
pub const UNDO_LEVELS: usize = 100;

/// What one undo restores: the notes of these episodes as they were, and where the cursor was.
#[derive(Debug, Clone, PartialEq)]
pub struct UndoStep {
    pub what: String,
    pub before: Vec<(u64, Option<EpisodeNotes>)>,
    pub cursor: Option<u64>,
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
    /// Asking before applying a mark to more than [`BULK_CONFIRM_ABOVE`] episodes.
    ConfirmBulk(Mark, Vec<i64>),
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
    /// Index into `ReviewApp::cameras`: the camera shown in `CameraLayout::One`.
    pub camera: usize,
    /// The last decoded frame of each camera (same order as `ReviewApp::cameras`): (frame number,
    /// image or why not).
    pub images: Vec<Option<Shown>>,
    /// Fractional frames accumulated by ticks while playing.
    pub play_accum: f64,
    /// Since play started: frames the shown cameras had to show (frames passed × cameras)…
    pub play_due: u64,
    /// …and of those, the ones decoded in time to be drawn (the rest were dropped).
    pub play_shown: u64,
    /// Play was pressed and the frame it starts from is not decoded yet: the clock waits for it
    /// (a cold decoder takes a few hundred ms), like a player buffering, instead of dropping the
    /// first frames.
    pub play_waiting: bool,
    /// The plot's time window, y range and overlay (kept from episode to episode).
    pub plot: PlotView,
}

impl Detail {
    /// The last decoded frame of camera `i`.
    pub fn image(&self, i: usize) -> Option<&Shown> {
        self.images.get(i).and_then(Option::as_ref)
    }

    /// The share of frames dropped since play started (0 before any frame was due).
    pub fn dropped(&self) -> f64 {
        if self.play_due == 0 {
            0.0
        } else {
            1.0 - (self.play_shown.min(self.play_due) as f64 / self.play_due as f64)
        }
    }
}

/// The shortest time window the zoom goes down to, in frames.
pub const MIN_WINDOW_FRAMES: usize = 8;

/// How the plot panel shows its feature. The window follows the cursor: it is centred on it and
/// clamped to the episode, so the cursor is always inside it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlotView {
    /// Frames shown around the cursor; `None` = the whole episode.
    pub window: Option<usize>,
    /// The y axis fits the data inside the window (else the range over the whole episode).
    pub y_fit: bool,
    /// The action and the state of the selected joint drawn together (single-dimension view).
    pub overlay: bool,
}

impl PlotView {
    /// The frames shown, `[from, to)`, of an episode of `len` frames with the cursor at `frame`.
    pub fn frames(&self, frame: usize, len: usize) -> std::ops::Range<usize> {
        match self.window {
            Some(w) if w < len => {
                let from = frame.saturating_sub(w / 2).min(len - w);
                from..from + w
            }
            _ => 0..len,
        }
    }

    /// Halve the window (down to [`MIN_WINDOW_FRAMES`]); an episode that short stays whole.
    pub fn zoom_in(&mut self, len: usize) {
        let w = self.window.unwrap_or(len).min(len);
        let half = (w / 2).max(MIN_WINDOW_FRAMES);
        self.window = (half < len).then_some(half);
    }

    /// Double the window, up to the whole episode.
    pub fn zoom_out(&mut self, len: usize) {
        self.window = self.window.map(|w| w * 2).filter(|&w| w < len);
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    LoadEpisode(EpisodeMeta),
    /// Show this frame of the episode on these cameras (the others stop reading ahead).
    DecodeFrame {
        episode: EpisodeMeta,
        cameras: Vec<String>,
        frame: usize,
        playing: bool,
        speed: f64,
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
        result: Result<Arc<Frame>, String>,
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
    /// The text of the filter in force (the last one that parsed).
    pub filter: String,
    pub filter_pred: Filter,
    /// Why the text being typed does not parse (the filter in force stays).
    pub filter_error: Option<filter::FilterError>,
    /// The filter when the prompt opened: what Enter goes back to when the text does not parse.
    pub filter_committed: String,
    pub flagged_only: bool,
    /// Rows a decision or label acts on besides the highlighted one (table view).
    pub selection: Option<Selection>,
    /// The latest last: each entry undoes one key's change to the notes.
    pub undo: Vec<UndoStep>,
    /// Mark-and-advance: after a decision in the table the cursor moves to the next row.
    pub advance: bool,
    /// What the operator should still see after the screen closes (the index maps of applies).
    pub applied: Vec<String>,
    /// Row positions into `episodes`, in display order.
    pub visible: Vec<usize>,
    /// Cursor into `visible`.
    pub selected: usize,
    pub view: View,
    pub mode: Mode,
    pub detail: Option<Detail>,
    pub camera_layout: CameraLayout,
    /// `--out`: where the next apply writes the kept episodes (the reviewed dataset stays as it is).
    /// After that apply the review goes on in the new dataset, and applies there are in place.
    pub out: Option<std::path::PathBuf>,
    /// The camera panel fills the detail view (no plots).
    pub camera_full: bool,
    /// Index into `SPEEDS` (kept across episodes).
    pub speed: usize,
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
            filter_pred: Filter::default(),
            filter_error: None,
            filter_committed: String::new(),
            flagged_only: false,
            selection: None,
            undo: Vec::new(),
            advance: true,
            applied: Vec::new(),
            visible: Vec::new(),
            selected: 0,
            view: View::Table,
            mode: Mode::Normal,
            detail: None,
            camera_layout: CameraLayout::One,
            out: None,
            camera_full: false,
            speed: 1,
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

    /// Row `r` as the filter sees it.
    fn filter_row(&self, r: usize) -> filter::Row<'_> {
        let e = &self.episodes[r];
        filter::Row {
            episode: e.episode_i64(),
            length: e.length,
            duration_s: e.duration_s(self.fps),
            task: match e.tasks.as_slice() {
                [one] => one.as_str().into(),
                _ => e.task_label().into(),
            },
            metrics: self.metrics.get(r).and_then(|m| m.as_ref()),
            notes: self.sidecar.get(e.episode_i64()),
        }
    }

    /// Rows (positions into `episodes`) the filter and "flagged only" keep, in episode order.
    pub fn matching_rows(&self) -> Vec<usize> {
        (0..self.episodes.len())
            .filter(|&r| !self.flagged_only || self.flags_of(r) > 0)
            .filter(|&r| {
                self.filter_pred.is_empty() || self.filter_pred.matches(&self.filter_row(r))
            })
            .collect()
    }

    /// The order of rows `a`, `b` under the current sort: episodes without the value (metrics not
    /// computed, no label) always last, ties by episode.
    fn compare_rows(&self, a: usize, b: usize) -> std::cmp::Ordering {
        use std::cmp::Ordering;
        let notes = |r: usize| self.sidecar.get(self.episodes[r].episode_i64());
        let metric = |r: usize| self.metrics.get(r).and_then(|m| m.as_ref());
        let num = |r: usize| -> Option<f64> {
            let m = metric(r);
            match self.sort {
                SortKey::Length | SortKey::Duration => Some(self.episodes[r].length as f64),
                SortKey::Flags => m.map(|m| m.flags.len() as f64),
                SortKey::Idle => m.and_then(|m| m.idle_fraction),
                SortKey::Jerk => m.and_then(|m| m.jerk_rms),
                SortKey::Lag => m.and_then(|m| m.lag_s),
                SortKey::Grip => m.and_then(|m| m.gripper_travel),
                SortKey::Drop => m.map(|m| (m.dropped_frames + m.duplicate_frames) as f64),
                SortKey::Decision => notes(r).and_then(|n| n.decision).map(|d| match d {
                    Decision::Delete => 0.0,
                    Decision::NeedsReview => 1.0,
                    Decision::Keep => 2.0,
                }),
                _ => None,
            }
        };
        let text = |r: usize| -> Option<String> {
            let t = match self.sort {
                SortKey::Task => self.episodes[r].task_label(),
                SortKey::Label => notes(r).map(|n| n.label.clone()).unwrap_or_default(),
                SortKey::Note => notes(r).map(|n| n.note.clone()).unwrap_or_default(),
                _ => return None,
            };
            (!t.is_empty()).then(|| t.to_lowercase())
        };
        let ep = |r: usize| self.episodes[r].episode_i64();
        let by_value = match self.sort {
            SortKey::Index => Some(ep(a).cmp(&ep(b))),
            SortKey::Task | SortKey::Label | SortKey::Note => match (text(a), text(b)) {
                (Some(x), Some(y)) => Some(x.cmp(&y)),
                (Some(_), None) => return Ordering::Less,
                (None, Some(_)) => return Ordering::Greater,
                (None, None) => None,
            },
            _ => match (num(a), num(b)) {
                (Some(x), Some(y)) => Some(x.total_cmp(&y)),
                (Some(_), None) => return Ordering::Less,
                (None, Some(_)) => return Ordering::Greater,
                (None, None) => None,
            },
        };
        match by_value {
            Some(o) if o != Ordering::Equal => {
                if self.descending {
                    o.reverse()
                } else {
                    o
                }
            }
            _ => ep(a).cmp(&ep(b)),
        }
    }

    /// Re-filter and re-sort; the highlighted episode stays highlighted when it is still shown. A
    /// selection ends (its rows moved).
    pub fn refresh_visible(&mut self) {
        let keep_ep = self.selected_episode().map(|e| e.episode_index);
        let mut rows = self.matching_rows();
        rows.sort_by(|&a, &b| self.compare_rows(a, b));
        self.visible = rows;
        self.selection = None;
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

    /// The episodes a decision or label acts on: the open one in the detail view, else the selection
    /// (a range or every visible row) or the highlighted row (never a detail left open behind the
    /// table).
    fn targets(&self) -> Vec<i64> {
        if self.view == View::Detail {
            return self.current_episode_index().into_iter().collect();
        }
        let rows: &[usize] = match self.selection {
            Some(Selection::All) => &self.visible,
            Some(Selection::Range { anchor }) if !self.visible.is_empty() => {
                let last = self.visible.len() - 1;
                let (a, b) = (anchor.min(last), self.selected.min(last));
                &self.visible[a.min(b)..=a.max(b)]
            }
            _ => return self.current_episode_index().into_iter().collect(),
        };
        rows.iter()
            .map(|&r| self.episodes[r].episode_i64())
            .collect()
    }

    /// Keep / delete / needs review on the targets. Like one key on one row, the decision toggles:
    /// when every target already has it, it is cleared.
    fn decide(&mut self, d: Decision) -> Vec<Effect> {
        let eps = self.targets();
        if eps.is_empty() {
            return vec![];
        }
        let all_have = eps
            .iter()
            .all(|&e| self.sidecar.get(e).and_then(|n| n.decision) == Some(d));
        self.mark(Mark::Decide((!all_have).then_some(d)), eps)
    }

    /// Apply `m` to `eps`, asking first when they are more than a few.
    fn mark(&mut self, m: Mark, eps: Vec<i64>) -> Vec<Effect> {
        if eps.len() > BULK_CONFIRM_ABOVE {
            self.mode = Mode::ConfirmBulk(m, eps);
            return vec![];
        }
        self.apply_mark(m, &eps)
    }

    fn apply_mark(&mut self, m: Mark, eps: &[i64]) -> Vec<Effect> {
        let bulk = self.selection.is_some() || eps.len() > 1;
        let what = match eps {
            [e] => format!("episode {e}: {}", m.describe()),
            _ => format!("{} episodes: {}", eps.len(), m.describe()),
        };
        self.push_undo(what.clone(), eps);
        for &e in eps {
            self.sidecar.edit(e, |n| match m {
                Mark::Decide(d) => n.decision = d,
                Mark::Label(l) => n.set_label(l),
            });
        }
        self.selection = None;
        self.status = match eps {
            [e] => format!(
                "episode {e}: {}",
                match m {
                    Mark::Decide(d) => d.map(|d| d.label()).unwrap_or("undecided"),
                    Mark::Label(_) => m.describe(),
                }
            ),
            _ => format!("{what} ({} undoes)", self.review_key(ReviewAction::Undo)),
        };
        // Mark-and-advance: a decision set (not cleared) on one row of the table moves on.
        if !bulk && self.advance && self.view == View::Table && matches!(m, Mark::Decide(Some(_))) {
            self.move_cursor(1);
        }
        vec![Effect::SaveSidecar(self.sidecar.clone())]
    }

    fn review_key(&self, r: ReviewAction) -> String {
        self.keymap
            .key_label(Context::Review, &Action::Review(r))
            .unwrap_or_else(|| format!("review {}", r.name()))
    }

    /// Remember the notes of `eps` before a change (`what`), for [`ReviewAction::Undo`].
    fn push_undo(&mut self, what: String, eps: &[i64]) {
        let before = eps
            .iter()
            .filter_map(|&e| u64::try_from(e).ok())
            .map(|e| (e, self.sidecar.get(e).cloned()))
            .collect();
        let cursor = self
            .current_episode_index()
            .and_then(|e| u64::try_from(e).ok());
        self.undo.push(UndoStep {
            what,
            before,
            cursor,
        });
        if self.undo.len() > UNDO_LEVELS {
            self.undo.remove(0);
        }
    }

    fn undo_last(&mut self) -> Vec<Effect> {
        let Some(step) = self.undo.pop() else {
            self.status = "nothing to undo".into();
            return vec![];
        };
        for (e, notes) in step.before {
            self.sidecar.replace(e, notes);
        }
        // Back to where the change was made (mark-and-advance moved on from it).
        if let Some(e) = step.cursor {
            if self.view == View::Table {
                if let Some(p) = self
                    .visible
                    .iter()
                    .position(|&r| self.episodes[r].episode_index == e)
                {
                    self.selected = p;
                }
            }
        }
        self.status = format!("undone: {} ({} more to undo)", step.what, self.undo.len());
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
        let keep_feature = self
            .detail
            .as_ref()
            .map(|d| (d.feature, d.dim, d.camera, d.plot));
        let (feature, dim, camera, plot) = keep_feature.unwrap_or_default();
        self.detail = Some(Detail {
            episode: ep.clone(),
            data: Pending::Loading,
            frame: 0,
            playing: false,
            feature: feature.min(self.signals.len().saturating_sub(1)),
            dim,
            camera: camera.min(self.cameras.len().saturating_sub(1)),
            images: vec![None; self.cameras.len()],
            play_accum: 0.0,
            play_waiting: false,
            play_due: 0,
            play_shown: 0,
            plot,
        });
        self.view = View::Detail;
        let mut fx = vec![Effect::LoadEpisode(ep)];
        fx.extend(self.frame_effect());
        fx
    }

    /// Warnings about the user's own files (a broken keymap or theme: the defaults run), shown at
    /// once on the status line and counted in the header, and listed with the problems (UX S7).
    pub fn add_startup_warnings(&mut self, warnings: Vec<String>) {
        if let Some(first) = warnings.first() {
            self.status = first.clone();
        }
        self.warnings.extend(warnings);
    }

    /// The cameras the detail view shows (indices into `cameras`).
    pub fn shown_cameras(&self) -> Vec<usize> {
        match (self.camera_layout, &self.detail) {
            _ if self.cameras.is_empty() => vec![],
            (CameraLayout::Grid, _) => (0..self.cameras.len()).collect(),
            (CameraLayout::One, Some(d)) => vec![d.camera.min(self.cameras.len() - 1)],
            (CameraLayout::One, None) => vec![0],
        }
    }

    /// Playback speed (× fps).
    pub fn speed(&self) -> f64 {
        SPEEDS[self.speed.min(SPEEDS.len() - 1)]
    }

    pub fn frame_effect(&self) -> Option<Effect> {
        let d = self.detail.as_ref()?;
        let cameras: Vec<String> = self
            .shown_cameras()
            .into_iter()
            .map(|i| self.cameras[i].key.clone())
            .collect();
        if cameras.is_empty() {
            return None;
        }
        Some(Effect::DecodeFrame {
            episode: d.episode.clone(),
            cameras,
            frame: d.frame,
            playing: d.playing,
            speed: self.speed(),
        })
    }

    /// Seconds until playback moves to the next frame (None while not playing): the runner sleeps
    /// at most this long, so that frames are due on time.
    pub fn until_next_frame(&self) -> Option<f64> {
        let d = self.detail.as_ref()?;
        if !d.playing || self.view != View::Detail {
            return None;
        }
        let rate = self.fps.max(1.0) * self.speed();
        Some(((1.0 - d.play_accum).max(0.0) / rate).max(0.0))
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

    /// The curve drawn with dimension `dim` of signal `feature` when the overlay is on: the same
    /// joint of the action (for the state) or of the state (for the action) as (signal, dimension),
    /// matched by name, or by position when a side has no names and both have as many values.
    pub fn overlay_partner(&self, feature: usize, dim: usize) -> Option<(usize, usize)> {
        let f = self.signals.get(feature)?;
        let other = match f.key.as_str() {
            "observation.state" => "action",
            "action" => "observation.state",
            _ => return None,
        };
        let p = self.signals.iter().position(|s| s.key == other)?;
        let (names, partner) = (f.dim_names(), &self.signals[p]);
        let pnames = partner.dim_names();
        let k = if names.is_empty() || pnames.is_empty() {
            (f.dim() == partner.dim() && dim < f.dim()).then_some(dim)?
        } else {
            let name = names.get(dim)?;
            pnames.iter().position(|n| n == name)?
        };
        Some((p, k))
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
                if self.selection.take().is_some() {
                    self.status = "selection cleared".into();
                } else if in_detail {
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
                    d.play_accum = 0.0;
                    d.play_waiting = d.playing;
                    if d.playing {
                        d.play_due = 0;
                        d.play_shown = 0;
                    }
                }
                // The decoders read ahead as far as playback needs.
                self.frame_effect().into_iter().collect()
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
                let eps = self.targets();
                if eps.is_empty() {
                    return vec![];
                }
                self.mark(Mark::Label(l), eps)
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
            ReviewAction::Open if !in_detail => {
                self.selection = None;
                self.open_detail()
            }
            ReviewAction::Sort | ReviewAction::SortPrev | ReviewAction::Reverse => {
                match r {
                    ReviewAction::Sort => self.sort = self.sort.step(1),
                    ReviewAction::SortPrev => self.sort = self.sort.step(-1),
                    _ => self.descending = !self.descending,
                }
                self.refresh_visible();
                self.status = format!(
                    "sorted by {} {}",
                    self.sort.name(),
                    if self.descending { "▼" } else { "▲" }
                );
                vec![]
            }
            ReviewAction::Filter => {
                self.filter_error = None;
                self.filter_committed = self.filter.clone();
                self.mode = Mode::Filter(self.filter.clone());
                vec![]
            }
            ReviewAction::SelectRange if !in_detail && !self.visible.is_empty() => {
                self.selection = match self.selection {
                    Some(Selection::Range { .. }) => None,
                    _ => Some(Selection::Range {
                        anchor: self.selected,
                    }),
                };
                self.status = if self.selection.is_some() {
                    "range: move to its other end, then decide or label".into()
                } else {
                    "selection cleared".into()
                };
                vec![]
            }
            ReviewAction::SelectAll if !in_detail && !self.visible.is_empty() => {
                self.selection = match self.selection {
                    Some(Selection::All) => None,
                    _ => Some(Selection::All),
                };
                self.status = if self.selection.is_some() {
                    format!(
                        "all {} shown episodes selected: decide or label them",
                        self.visible.len()
                    )
                } else {
                    "selection cleared".into()
                };
                vec![]
            }
            ReviewAction::Undo => self.undo_last(),
            ReviewAction::Advance => {
                self.advance = !self.advance;
                self.status = if self.advance {
                    "mark-and-advance on: a decision moves to the next row".into()
                } else {
                    "mark-and-advance off: the cursor stays on the decided row".into()
                };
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
            ReviewAction::CameraGrid if in_detail => {
                if self.cameras.len() < 2 {
                    self.status = "this dataset has one camera".into();
                    return vec![];
                }
                self.camera_layout = match self.camera_layout {
                    CameraLayout::One => CameraLayout::Grid,
                    CameraLayout::Grid => CameraLayout::One,
                };
                self.frame_effect().into_iter().collect()
            }
            ReviewAction::CameraFull if in_detail => {
                if self.cameras.is_empty() {
                    self.status = "this dataset has no camera".into();
                } else {
                    self.camera_full = !self.camera_full;
                }
                vec![]
            }
            ReviewAction::Faster | ReviewAction::Slower if in_detail => {
                let s = if r == ReviewAction::Faster {
                    (self.speed + 1).min(SPEEDS.len() - 1)
                } else {
                    self.speed.saturating_sub(1)
                };
                self.speed = s;
                if let Some(d) = self.detail.as_mut() {
                    d.play_due = 0;
                    d.play_shown = 0;
                }
                self.status = format!("playback {}×", self.speed());
                self.frame_effect().into_iter().collect()
            }
            ReviewAction::Overlay if in_detail => {
                let Some(d) = self.detail.as_mut() else {
                    return vec![];
                };
                d.plot.overlay = !d.plot.overlay;
                let (on, feature, dim) = (d.plot.overlay, d.feature, d.dim);
                let key = self.signals.get(feature).map(|f| f.key.as_str());
                self.status = match (on, dim, key) {
                    (false, ..) => "overlay off".into(),
                    (true, None, _) => format!(
                        "overlay on: it is drawn for one joint at a time ({} picks one)",
                        self.review_key(ReviewAction::NextDim)
                    ),
                    (true, Some(k), Some(key)) => match self.overlay_partner(feature, k) {
                        Some((p, pk)) => format!(
                            "overlay: {} over {} of {}",
                            self.signals[p].key,
                            key,
                            self.signals[p].dim_name(pk)
                        ),
                        None => format!("overlay on, but {key} has no action/state partner"),
                    },
                    (true, Some(_), None) => "overlay on".into(),
                };
                vec![]
            }
            ReviewAction::YFit if in_detail => {
                if let Some(d) = self.detail.as_mut() {
                    d.plot.y_fit = !d.plot.y_fit;
                    self.status = if d.plot.y_fit {
                        "y axis fits the data in the time window".into()
                    } else {
                        "y axis spans the whole episode's range".into()
                    };
                }
                vec![]
            }
            ReviewAction::ZoomIn | ReviewAction::ZoomOut if in_detail => {
                if let Some(d) = self.detail.as_mut() {
                    let len = d.episode.length as usize;
                    let before = d.plot.window;
                    if r == ReviewAction::ZoomIn {
                        d.plot.zoom_in(len);
                    } else {
                        d.plot.zoom_out(len);
                    }
                    let fps = self.fps.max(1.0);
                    let whole = fmt_secs(len as f64 / fps);
                    self.status = match d.plot.window {
                        Some(w) if before == d.plot.window => format!(
                            "window {} s of {whole} s: zoomed in as far as it goes",
                            fmt_secs(w as f64 / fps)
                        ),
                        Some(w) => format!(
                            "window {} s of {whole} s around the cursor",
                            fmt_secs(w as f64 / fps)
                        ),
                        None => format!("the whole episode: {whole} s"),
                    };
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
                self.push_undo(format!("trim of episode {e}"), &[e as i64]);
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
                    let t = text.clone();
                    self.set_filter_text(&t);
                }
                vec![]
            }
            KeyCode::Backspace => {
                text.pop();
                if !is_note {
                    let t = text.clone();
                    self.set_filter_text(&t);
                }
                vec![]
            }
            KeyCode::Esc => {
                if !is_note {
                    self.set_filter_text("");
                }
                self.mode = Mode::Normal;
                vec![]
            }
            KeyCode::Enter => {
                let mode = std::mem::replace(&mut self.mode, Mode::Normal);
                match mode {
                    Mode::Filter(_) => {
                        self.status = match self.filter_error.take() {
                            Some(e) => {
                                // The filter in force before the prompt opened stays.
                                let before = std::mem::take(&mut self.filter_committed);
                                self.set_filter_text(&before);
                                if before.is_empty() {
                                    format!("{e}; no filter")
                                } else {
                                    format!("{e}; still filtering by \"{before}\"")
                                }
                            }
                            None => self.match_summary(),
                        };
                        vec![]
                    }
                    Mode::Note { episode, text } => {
                        self.push_undo(format!("note of episode {episode}"), &[episode]);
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

    /// Filter by `text` when it parses; otherwise keep the filter in force and say why.
    pub fn set_filter_text(&mut self, text: &str) {
        match Filter::parse(text) {
            Ok(f) => {
                self.filter = text.trim().to_string();
                self.filter_pred = f;
                self.filter_error = None;
                self.refresh_visible();
            }
            Err(e) => self.filter_error = Some(e),
        }
    }

    /// "filter "len<30": 12 of 500 episodes" (or "no filter").
    pub fn match_summary(&self) -> String {
        let n = self.visible.len();
        let total = self.episodes.len();
        match (self.filter.is_empty(), self.flagged_only) {
            (true, false) => format!("no filter: all {total} episodes"),
            (true, true) => format!("flagged only: {n} of {total} episodes"),
            (false, f) => format!(
                "filter \"{}\"{}: {n} of {total} episodes",
                self.filter,
                if f { " + flagged only" } else { "" }
            ),
        }
    }

    /// Frames to advance for `dt_s` of playback.
    fn on_tick(&mut self, dt_s: f64) -> Vec<Effect> {
        let fps = self.fps;
        let shown_idx = self.shown_cameras();
        let shown = shown_idx.len() as u64;
        let Some(d) = self.detail.as_mut() else {
            return vec![];
        };
        if !d.playing || self.view != View::Detail || !(dt_s > 0.0) {
            return vec![];
        }
        if d.play_waiting {
            // Every shown camera has the starting frame (or its error): the clock starts now.
            let ready = shown_idx
                .iter()
                .all(|&i| matches!(d.image(i), Some((f, _)) if *f == d.frame));
            if !ready {
                return vec![];
            }
            d.play_waiting = false;
            d.play_accum = 0.0;
            // The starting frame was due, and was shown.
            d.play_due += shown;
            return vec![];
        }
        d.play_accum += dt_s * fps * SPEEDS[self.speed.min(SPEEDS.len() - 1)];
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
        let step = step.min(last as i64 - d.frame as i64);
        d.play_due += step.max(0) as u64 * shown;
        let fx = self.seek(step);
        if let Some(d) = self.detail.as_mut() {
            if d.frame == before || d.frame >= last {
                d.playing = d.frame < last;
            }
        }
        fx
    }
}

/// Seconds as the plot and the status show them: two decimals under 10 s, one above.
pub fn fmt_secs(s: f64) -> String {
    if s < 10.0 {
        format!("{s:.2}")
    } else {
        format!("{s:.1}")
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
            Mode::ConfirmBulk(m, eps) => {
                let (m, eps) = (*m, eps.clone());
                match app.keymap.lookup(Context::Confirm, &key).map(|b| b.run) {
                    Some(Action::ConfirmYes) => {
                        app.mode = Mode::Normal;
                        app.apply_mark(m, &eps)
                    }
                    Some(Action::ConfirmNo) => {
                        app.mode = Mode::Normal;
                        app.status =
                            format!("nothing marked ({} episodes left as they were)", eps.len());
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
            let Some(i) = app.cameras.iter().position(|c| c.key == camera) else {
                return vec![];
            };
            if let Some(d) = app.detail.as_mut() {
                if d.episode.episode_index == episode_index {
                    // In time: the frame the cursor shows now, drawn before the next one is due.
                    if d.playing && frame == d.frame {
                        d.play_shown += 1;
                    }
                    if let Some(slot) = d.images.get_mut(i) {
                        *slot = Some((frame, result));
                    }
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
                    let total = (episodes.len() + deleted.len()) as u64;
                    let map = index_map_text(&index_map(total, &deleted));
                    let whither = match app.out.take() {
                        Some(out) => {
                            let from = std::mem::replace(
                                &mut app.title,
                                out.file_name()
                                    .map(|n| n.to_string_lossy().into_owned())
                                    .unwrap_or_else(|| out.display().to_string()),
                            );
                            format!("written to {} ({from} is unchanged)", out.display())
                        }
                        None => "in place".to_string(),
                    };
                    app.status = format!(
                        "deleted {} and trimmed {} episode(s); {} remain, {whither} · old → new: {map}",
                        deleted.len(),
                        trimmed.len(),
                        episodes.len()
                    );
                    app.applied.push(format!(
                        "deleted episodes {deleted:?}; index map (old → new): {map}"
                    ));
                    // The undo steps name the old indices.
                    app.undo.clear();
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

#[cfg(test)]
mod tests {
    use super::*;

    fn feature(key: &str, names: &[&str]) -> Feature {
        Feature {
            key: key.into(),
            dtype: "float32".into(),
            shape: vec![names.len()],
            names: serde_json::json!(names),
            info: None,
        }
    }

    /// One episode of `len` frames at 50 fps, open in the detail view.
    fn detail_app(len: u64, features: &[Feature]) -> ReviewApp {
        let episodes = vec![EpisodeMeta {
            episode_index: 0,
            length: len,
            ..Default::default()
        }];
        let mut app = ReviewApp::new(
            "t".into(),
            50.0,
            episodes,
            features,
            Sidecar::default(),
            Keymap::default_keymap(),
            Theme::dark(),
        );
        app.on_review(ReviewAction::Open);
        assert_eq!(app.view, View::Detail);
        app
    }

    fn press(app: &mut ReviewApp, r: ReviewAction) {
        app.on_review(r);
    }

    fn set_frame(app: &mut ReviewApp, frame: usize) {
        if let Some(d) = app.detail.as_mut() {
            d.frame = frame;
        }
    }

    fn plot(app: &ReviewApp) -> PlotView {
        app.detail.as_ref().map(|d| d.plot).unwrap_or_default()
    }

    #[test]
    fn the_window_is_centred_on_the_cursor_and_clamped_to_the_episode() {
        let v = PlotView {
            window: Some(20),
            ..Default::default()
        };
        assert_eq!(v.frames(50, 100), 40..60, "centred");
        assert_eq!(v.frames(3, 100), 0..20, "clamped at the start");
        assert_eq!(v.frames(99, 100), 80..100, "clamped at the end");
        assert_eq!(
            v.frames(5, 12),
            0..12,
            "a window as long as the episode is all of it"
        );
        assert_eq!(PlotView::default().frames(7, 30), 0..30);
        for f in 0..100 {
            let r = v.frames(f, 100);
            assert!(r.contains(&f) && r.len() == 20, "{f}: {r:?}");
        }
    }

    #[test]
    fn zoom_halves_and_doubles_within_the_episode() {
        let mut app = detail_app(100, &[feature("observation.state", &["a", "b"])]);
        set_frame(&mut app, 90);
        press(&mut app, ReviewAction::ZoomIn);
        assert_eq!(plot(&app).window, Some(50));
        assert!(
            app.status.contains("window 1.00 s of 2.00 s"),
            "{}",
            app.status
        );
        press(&mut app, ReviewAction::ZoomIn);
        press(&mut app, ReviewAction::ZoomIn);
        assert_eq!(plot(&app).window, Some(12));
        let d = app.detail.as_ref().map(|d| plot(&app).frames(d.frame, 100));
        assert_eq!(d, Some(84..96), "centred on frame 90");
        press(&mut app, ReviewAction::ZoomIn);
        assert_eq!(plot(&app).window, Some(MIN_WINDOW_FRAMES));
        press(&mut app, ReviewAction::ZoomIn);
        assert_eq!(plot(&app).window, Some(MIN_WINDOW_FRAMES), "no shorter");
        assert!(app.status.contains("as far as it goes"), "{}", app.status);
        for w in [Some(16), Some(32), Some(64), None, None] {
            press(&mut app, ReviewAction::ZoomOut);
            assert_eq!(plot(&app).window, w);
        }
        assert!(app.status.contains("whole episode"), "{}", app.status);
        // Near the end the window is clamped to it.
        press(&mut app, ReviewAction::ZoomIn);
        set_frame(&mut app, 99);
        let r = app.detail.as_ref().map(|d| d.plot.frames(d.frame, 100));
        assert_eq!(r, Some(50..100));
    }

    #[test]
    fn an_episode_shorter_than_the_smallest_window_stays_whole() {
        let mut app = detail_app(6, &[feature("action", &["a"])]);
        press(&mut app, ReviewAction::ZoomIn);
        assert_eq!(plot(&app).window, None);
    }

    #[test]
    fn the_plot_view_is_kept_when_moving_to_the_next_episode() {
        let mut app = detail_app(100, &[feature("action", &["a"])]);
        press(&mut app, ReviewAction::ZoomIn);
        press(&mut app, ReviewAction::YFit);
        press(&mut app, ReviewAction::Overlay);
        let before = plot(&app);
        assert!(before.y_fit && before.overlay && before.window == Some(50));
        app.on_action(Action::Down);
        assert_eq!(plot(&app), before);
        press(&mut app, ReviewAction::YFit);
        assert!(!plot(&app).y_fit);
    }

    #[test]
    fn the_overlay_pairs_state_and_action_by_joint_name() {
        let app = detail_app(
            10,
            &[
                feature("action", &["left_waist", "left_gripper", "right_waist"]),
                feature("observation.state", &["right_waist", "left_waist"]),
                feature("observation.teleop", &["left_ik"]),
            ],
        );
        // The state comes first.
        assert_eq!(app.signals[0].key, "observation.state");
        assert_eq!(app.overlay_partner(0, 0), Some((1, 2)), "right_waist");
        assert_eq!(app.overlay_partner(0, 1), Some((1, 0)), "left_waist");
        assert_eq!(app.overlay_partner(1, 0), Some((0, 1)));
        assert_eq!(app.overlay_partner(1, 1), None, "the state has no gripper");
        assert_eq!(app.overlay_partner(2, 0), None, "telemetry has no partner");
        // Without names: by position, when both have as many values.
        let unnamed = |key: &str, n: usize| Feature {
            names: serde_json::Value::Null,
            shape: vec![n],
            ..feature(key, &[])
        };
        let app = detail_app(10, &[unnamed("action", 3), unnamed("observation.state", 3)]);
        assert_eq!(app.overlay_partner(0, 2), Some((1, 2)));
        assert_eq!(app.overlay_partner(0, 3), None);
        let app = detail_app(10, &[unnamed("action", 2), unnamed("observation.state", 3)]);
        assert_eq!(
            app.overlay_partner(0, 1),
            None,
            "different shapes do not pair"
        );
    }

    #[test]
    fn the_overlay_toggle_says_what_it_draws() {
        let mut app = detail_app(
            10,
            &[
                feature("action", &["left_waist"]),
                feature("observation.state", &["left_waist"]),
            ],
        );
        press(&mut app, ReviewAction::Overlay);
        assert!(plot(&app).overlay);
        assert!(app.status.contains("one joint at a time"), "{}", app.status);
        press(&mut app, ReviewAction::NextDim);
        press(&mut app, ReviewAction::Overlay);
        assert!(!plot(&app).overlay);
        press(&mut app, ReviewAction::Overlay);
        assert_eq!(
            app.status,
            "overlay: action over observation.state of left_waist"
        );
        // Outside the detail view the key does nothing.
        app.on_action(Action::Back);
        press(&mut app, ReviewAction::Overlay);
        assert!(plot(&app).overlay);
    }
}
