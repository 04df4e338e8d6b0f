//! The one per-episode notes file, `<dataset>/.untether/episodes.json`: what the console's recorder and
//! `untether review` know about each episode beyond the LeRobot files (label, triage decision and note,
//! deletion mark, measured recording rate, flags). Both read and write this one type, so a label set
//! while recording shows in review and the reverse. The lerobot loader never looks inside `.untether/`,
//! and a rewrite (delete) carries the file over, renumbered. Written atomically (`commit::write_atomic`).
//! A `<parent>/<name>.review.json` written by an older review is merged in once; after that this file
//! is authoritative.
//! May not touch: the dataset files themselves (this module only reads and writes the notes).

use super::commit::write_atomic;
use super::error::DatasetError;
use super::layout::{SIDECAR, STATE_DIR};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// A label for a saved episode (console or review).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EpisodeLabel {
    Success,
    Failure,
    Clear,
}

impl EpisodeLabel {
    /// As stored in the notes ("" clears).
    pub fn as_str(self) -> &'static str {
        match self {
            EpisodeLabel::Success => "success",
            EpisodeLabel::Failure => "failure",
            EpisodeLabel::Clear => "",
        }
    }
}

/// A triage decision (review's keep / delete / needs review). `Delete` is also the console's deletion
/// mark: there is one mark, whoever set it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    Keep,
    Delete,
    NeedsReview,
}

impl Decision {
    pub fn label(self) -> &'static str {
        match self {
            Decision::Keep => "keep",
            Decision::Delete => "DELETE",
            Decision::NeedsReview => "review?",
        }
    }
}

/// Something worth a look about an episode. The recorder stores `Slow` and `CameraStall`; the others
/// are shown from the notes (`EpisodeNotes::shown_flags`). `Display` gives the words the console shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EpisodeFlag {
    /// Recorded below 90 % of the dataset's fps.
    #[serde(rename = "slow")]
    Slow,
    /// A camera repeated its frame for more than half a second.
    #[serde(rename = "camera stall")]
    CameraStall,
    /// Some frames were recorded while the robot's measured state was stale (frozen `observation.state`);
    /// `EpisodeNotes::stale_frames` says which.
    #[serde(rename = "robot stale")]
    RobotStale,
    #[serde(rename = "marked for deletion")]
    MarkedForDeletion,
    #[serde(rename = "needs review")]
    NeedsReview,
}

impl EpisodeFlag {
    pub fn as_str(self) -> &'static str {
        match self {
            EpisodeFlag::Slow => "slow",
            EpisodeFlag::CameraStall => "camera stall",
            EpisodeFlag::RobotStale => "robot stale",
            EpisodeFlag::MarkedForDeletion => "marked for deletion",
            EpisodeFlag::NeedsReview => "needs review",
        }
    }
}

impl fmt::Display for EpisodeFlag {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Everything untether keeps about one episode.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(from = "StoredNotes")]
pub struct EpisodeNotes {
    /// "success" / "failure" (`EpisodeLabel`), free text from an older review file.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub label: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision: Option<Decision>,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
    /// Measured recording rate (frames per second of wall time).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Frames that came over 1.5 periods after the one before (late or dropped ticks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub late_frames: Option<u64>,
    /// The longest time between two frames (ms).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_gap_ms: Option<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub flags: Vec<EpisodeFlag>,
    /// Frame ranges `[from, to)` (episode frame index) recorded while the robot's state was stale.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stale_frames: Vec<[u64; 2]>,
    /// Review's trim mark: keep frames `[from, to)` of the episode when the marks are applied.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trim: Option<[u64; 2]>,
    /// Where the operator's raw input of this take is (`untether resim`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<InputRef>,
}

/// An episode's place in its session's input log (`.untether/inputs/LOG`, `runtime::inputlog`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InputRef {
    /// The log's file name in `.untether/inputs/`.
    pub log: String,
    /// The control ticks of the episode's frames, in order, as runs `[from, to)` (a tick the recorder
    /// dropped is a gap between runs).
    pub ticks: Vec<[u64; 2]>,
}

/// Folder of the sessions' input logs inside the dataset's state folder (`.untether/inputs/`).
pub const INPUTS_DIR: &str = "inputs";

impl InputRef {
    /// The log file inside dataset `dir`.
    pub fn path(&self, dir: &Path) -> PathBuf {
        dir.join(STATE_DIR).join(INPUTS_DIR).join(&self.log)
    }

    /// The tick of every frame, in order.
    pub fn frame_ticks(&self) -> Vec<u64> {
        self.ticks.iter().flat_map(|&[a, b]| a..b).collect()
    }

    /// Runs of the given ticks (in order).
    pub fn runs_of(ticks: &[u64]) -> Vec<[u64; 2]> {
        let mut runs: Vec<[u64; 2]> = Vec::new();
        for &k in ticks {
            match runs.last_mut() {
                Some(r) if r[1] == k => r[1] = k + 1,
                _ => runs.push([k, k + 1]),
            }
        }
        runs
    }
}

/// The stored form, which also reads the recorder's old `"marked_delete": true` (now `Decision::Delete`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredNotes {
    #[serde(default)]
    label: String,
    #[serde(default)]
    decision: Option<Decision>,
    #[serde(default)]
    note: String,
    #[serde(default)]
    marked_delete: bool,
    #[serde(default)]
    rate_hz: Option<f64>,
    #[serde(default)]
    late_frames: Option<u64>,
    #[serde(default)]
    max_gap_ms: Option<f64>,
    #[serde(default)]
    flags: Vec<EpisodeFlag>,
    #[serde(default)]
    stale_frames: Vec<[u64; 2]>,
    #[serde(default)]
    trim: Option<[u64; 2]>,
    #[serde(default)]
    input: Option<InputRef>,
}

impl From<StoredNotes> for EpisodeNotes {
    fn from(s: StoredNotes) -> Self {
        let decision = match (s.decision, s.marked_delete) {
            (None, true) => Some(Decision::Delete),
            (d, _) => d,
        };
        EpisodeNotes {
            label: s.label,
            decision,
            note: s.note,
            rate_hz: s.rate_hz,
            late_frames: s.late_frames,
            max_gap_ms: s.max_gap_ms,
            flags: s.flags,
            stale_frames: s.stale_frames,
            trim: s.trim,
            input: s.input,
        }
    }
}

impl EpisodeNotes {
    pub fn is_empty(&self) -> bool {
        self.decision.is_none()
            && self.label.is_empty()
            && self.note.is_empty()
            && self.rate_hz.is_none()
            && self.late_frames.is_none()
            && self.max_gap_ms.is_none()
            && self.flags.is_empty()
            && self.trim.is_none()
            && self.input.is_none()
    }

    /// The episode now holds only frames `a..b` of what it was: the trim mark is done, the stale
    /// ranges move with the frames.
    pub fn trimmed_to(&mut self, a: u64, b: u64) {
        self.trim = None;
        self.stale_frames = self
            .stale_frames
            .iter()
            .filter_map(|&[f, t]| {
                let (f, t) = (f.max(a), t.min(b));
                (f < t).then_some([f - a, t - a])
            })
            .collect();
        if let Some(input) = &mut self.input {
            let ticks = input.frame_ticks();
            let (a, b) = ((a as usize).min(ticks.len()), (b as usize).min(ticks.len()));
            input.ticks = InputRef::runs_of(&ticks[a..b.max(a)]);
        }
    }

    pub fn set_label(&mut self, label: EpisodeLabel) {
        self.label = label.as_str().to_string();
    }

    /// Marked for deletion (the console's mark or review's DELETE decision: the same thing).
    pub fn marked_delete(&self) -> bool {
        self.decision == Some(Decision::Delete)
    }

    /// The console's mark: marking sets the DELETE decision; unmarking clears only a DELETE decision.
    pub fn set_marked_delete(&mut self, marked: bool) {
        if marked {
            self.decision = Some(Decision::Delete);
        } else if self.marked_delete() {
            self.decision = None;
        }
    }

    /// The stored flags plus what the decision says, as the console's episode list shows them.
    pub fn shown_flags(&self) -> Vec<EpisodeFlag> {
        let mut flags = self.flags.clone();
        match self.decision {
            Some(Decision::Delete) => flags.push(EpisodeFlag::MarkedForDeletion),
            Some(Decision::NeedsReview) => flags.push(EpisodeFlag::NeedsReview),
            Some(Decision::Keep) | None => {}
        }
        flags
    }

    /// Fill what `self` lacks from `older` (migration: the newer file wins where both say something).
    fn fill_from(&mut self, older: &EpisodeNotes) {
        if self.label.is_empty() {
            self.label = older.label.clone();
        }
        if self.decision.is_none() {
            self.decision = older.decision;
        }
        if self.note.is_empty() {
            self.note = older.note.clone();
        }
        if self.rate_hz.is_none() {
            self.rate_hz = older.rate_hz;
        }
        if self.flags.is_empty() {
            self.flags = older.flags.clone();
        }
    }
}

/// The notes of every episode of one dataset, keyed by episode_index.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Sidecar {
    #[serde(default = "current_version")]
    pub version: u32,
    #[serde(default)]
    pub episodes: BTreeMap<u64, EpisodeNotes>,
    /// An older `<name>.review.json` was merged in; it is not read again.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub migrated_review_json: bool,
}

fn current_version() -> u32 {
    1
}

impl Sidecar {
    /// `<dataset>/.untether/episodes.json`.
    pub fn path(dir: &Path) -> PathBuf {
        dir.join(STATE_DIR).join(SIDECAR)
    }

    /// Where an older review kept its decisions: `<parent>/<name>.review.json`.
    pub fn legacy_review_path(dir: &Path) -> PathBuf {
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "dataset".into());
        dir.parent()
            .unwrap_or(Path::new("."))
            .join(format!("{name}.review.json"))
    }

    /// The notes of the dataset in `dir`: a missing file is empty, a broken one is an error naming it.
    /// An older `<name>.review.json` beside the dataset is merged in until the merge has been saved.
    pub fn load(dir: &Path) -> Result<Sidecar, DatasetError> {
        let mut sidecar = read(&Sidecar::path(dir))?.unwrap_or_default();
        if !sidecar.migrated_review_json {
            if let Some(old) = read(&Sidecar::legacy_review_path(dir))? {
                for (ep, notes) in old.episodes {
                    sidecar.episodes.entry(ep).or_default().fill_from(&notes);
                }
                sidecar.migrated_review_json = true;
            }
        }
        Ok(sidecar)
    }

    pub fn save(&self, dir: &Path) -> Result<(), DatasetError> {
        let path = Sidecar::path(dir);
        let mut out = self.clone();
        out.version = current_version();
        let text = serde_json::to_string_pretty(&out).map_err(|source| DatasetError::Json {
            path: path.clone(),
            source,
        })?;
        write_atomic(&path, text.as_bytes())
    }

    /// `save`, except that nothing is written (and no `.untether/` created) while there is nothing to
    /// keep and no file yet: review only writes into a dataset once there is a decision or label.
    pub fn save_if_needed(&self, dir: &Path) -> Result<(), DatasetError> {
        if self.is_empty() && !Sidecar::path(dir).exists() {
            return Ok(());
        }
        self.save(dir)
    }

    pub fn is_empty(&self) -> bool {
        self.episodes.values().all(EpisodeNotes::is_empty)
    }

    pub fn get<I: TryInto<u64>>(&self, ep: I) -> Option<&EpisodeNotes> {
        self.episodes.get(&ep.try_into().ok()?)
    }

    /// Change the notes of `ep` (a negative index has none); empty notes are dropped.
    pub fn edit<I: TryInto<u64>>(&mut self, ep: I, f: impl FnOnce(&mut EpisodeNotes)) {
        let Ok(ep) = ep.try_into() else { return };
        let e = self.episodes.entry(ep).or_default();
        f(e);
        if e.is_empty() {
            self.episodes.remove(&ep);
        }
    }

    /// Put back the notes of `ep` as they were (`None`: it had none): review's undo.
    pub fn replace(&mut self, ep: u64, notes: Option<EpisodeNotes>) {
        match notes.filter(|n| !n.is_empty()) {
            Some(n) => {
                self.episodes.insert(ep, n);
            }
            None => {
                self.episodes.remove(&ep);
            }
        }
    }

    /// Episodes marked for deletion, ascending.
    pub fn to_delete(&self) -> Vec<u64> {
        self.episodes
            .iter()
            .filter(|(_, n)| n.marked_delete())
            .map(|(&e, _)| e)
            .collect()
    }

    /// Episodes with a trim mark that are not marked for deletion: (episode, [from, to)).
    pub fn to_trim(&self) -> Vec<(u64, [u64; 2])> {
        self.episodes
            .iter()
            .filter(|(_, n)| !n.marked_delete())
            .filter_map(|(&e, n)| n.trim.map(|t| (e, t)))
            .collect()
    }

    /// After `trims` were applied (old episode indices): each episode's notes follow its frames.
    pub fn apply_trims(&mut self, trims: &[(u64, [u64; 2])]) {
        for &(e, [a, b]) in trims {
            if let Some(n) = self.episodes.get_mut(&e) {
                n.trimmed_to(a, b);
            }
        }
    }

    /// After `deleted` episodes were removed and the rest renumbered 0..: move the notes of the kept
    /// episodes to their new indices (old i becomes i minus the deleted ones below it); drop the others.
    pub fn renumber_after_delete(&mut self, deleted: &[u64]) {
        let mut out = BTreeMap::new();
        for (&i, n) in &self.episodes {
            if deleted.contains(&i) {
                continue;
            }
            let shift = deleted.iter().filter(|&&d| d < i).count() as u64;
            out.insert(i - shift, n.clone());
        }
        self.episodes = out;
    }
}

/// The triage as a training script reads it (`untether dataset keep-list`): the episodes to train
/// on, and where every other one went. Episodes needing review are never in `episodes`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeepList {
    /// `"not_deleted"`: kept and undecided episodes; `"marked_keep"`: only those marked keep.
    pub policy: &'static str,
    pub total_episodes: u64,
    /// The episodes to train on, ascending.
    pub episodes: Vec<u64>,
    pub keep: Vec<u64>,
    pub delete: Vec<u64>,
    pub needs_review: Vec<u64>,
    pub undecided: Vec<u64>,
    /// Trim marks of the episodes in `episodes` not yet applied: the frames `[from, to)` to use.
    pub trims: BTreeMap<u64, [u64; 2]>,
}

impl KeepList {
    /// The keep-list of a dataset of `total` episodes whose notes are `sidecar`.
    pub fn new(sidecar: &Sidecar, total: u64, only_marked_keep: bool) -> KeepList {
        let mut k = KeepList {
            policy: if only_marked_keep {
                "marked_keep"
            } else {
                "not_deleted"
            },
            total_episodes: total,
            episodes: Vec::new(),
            keep: Vec::new(),
            delete: Vec::new(),
            needs_review: Vec::new(),
            undecided: Vec::new(),
            trims: BTreeMap::new(),
        };
        for e in 0..total {
            let n = sidecar.get(e);
            let d = n.and_then(|n| n.decision);
            match d {
                Some(Decision::Keep) => k.keep.push(e),
                Some(Decision::Delete) => k.delete.push(e),
                Some(Decision::NeedsReview) => k.needs_review.push(e),
                None => k.undecided.push(e),
            }
            let train = d == Some(Decision::Keep) || (d.is_none() && !only_marked_keep);
            if train {
                k.episodes.push(e);
                if let Some(t) = n.and_then(|n| n.trim) {
                    k.trims.insert(e, t);
                }
            }
        }
        k
    }

    /// One episode index a line: what a shell loop or `np.loadtxt` reads.
    pub fn to_text(&self) -> String {
        self.episodes.iter().map(|e| format!("{e}\n")).collect()
    }
}

fn read(path: &Path) -> Result<Option<Sidecar>, DatasetError> {
    match std::fs::read_to_string(path) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .map_err(|source| DatasetError::Json {
                path: path.to_path_buf(),
                source,
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(DatasetError::io("read", path, e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renumbering_moves_notes_with_their_episodes() {
        let mut s = Sidecar::default();
        for e in 0..5 {
            s.edit(e, |n| n.note = format!("ep{e}"));
        }
        s.edit(1, |n| n.decision = Some(Decision::Delete));
        s.edit(3, |n| n.set_marked_delete(true));
        assert_eq!(s.to_delete(), vec![1, 3]);
        s.renumber_after_delete(&[1, 3]);
        let notes: Vec<(u64, String)> = s
            .episodes
            .iter()
            .map(|(k, v)| (*k, v.note.clone()))
            .collect();
        assert_eq!(
            notes,
            vec![(0, "ep0".into()), (1, "ep2".into()), (2, "ep4".into())]
        );
    }

    #[test]
    fn save_load_round_trip_and_bad_file_names_itself() {
        let dir = tempfile::tempdir().unwrap();
        let ds = dir.path().join("ds");
        let mut s = Sidecar::default();
        s.edit(2, |n| {
            n.decision = Some(Decision::NeedsReview);
            n.note = "gripper slipped".into();
            n.flags = vec![EpisodeFlag::Slow, EpisodeFlag::CameraStall];
            n.rate_hz = Some(48.5);
        });
        s.save(&ds).unwrap();
        let text = std::fs::read_to_string(Sidecar::path(&ds)).unwrap();
        assert!(text.contains("\"camera stall\""), "{text}");
        let back = Sidecar::load(&ds).unwrap();
        assert_eq!(back.episodes, s.episodes);
        std::fs::write(Sidecar::path(&ds), "{nope").unwrap();
        let e = Sidecar::load(&ds).unwrap_err().to_string();
        assert!(e.contains("episodes.json"), "{e}");
    }

    #[test]
    fn reads_the_recorders_old_delete_mark() {
        let dir = tempfile::tempdir().unwrap();
        let p = Sidecar::path(dir.path());
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(
            &p,
            r#"{"episodes":{"0":{"label":"success","marked_delete":true,"rate_hz":50.0,"flags":["slow"]}}}"#,
        )
        .unwrap();
        let s = Sidecar::load(dir.path()).unwrap();
        let n = s.get(0u64).unwrap();
        assert_eq!(n.label, "success");
        assert!(n.marked_delete());
        assert_eq!(
            n.shown_flags(),
            vec![EpisodeFlag::Slow, EpisodeFlag::MarkedForDeletion]
        );
        assert_eq!(s.to_delete(), vec![0]);
    }

    #[test]
    fn an_old_review_file_is_merged_once() {
        let tmp = tempfile::tempdir().unwrap();
        let ds = tmp.path().join("pick");
        std::fs::create_dir_all(&ds).unwrap();
        let old = Sidecar::legacy_review_path(&ds);
        assert_eq!(old, tmp.path().join("pick.review.json"));
        std::fs::write(
            &old,
            r#"{"version":1,"episodes":{"0":{"decision":"keep","note":"fine"},"1":{"label":"failure","decision":"delete"}}}"#,
        )
        .unwrap();
        // The recorder's own notes: the newer file wins where both say something.
        let mut ours = Sidecar::default();
        ours.edit(1u64, |n| {
            n.label = "success".into();
            n.rate_hz = Some(50.0);
        });
        ours.save(&ds).unwrap();

        let s = Sidecar::load(&ds).unwrap();
        assert!(s.migrated_review_json);
        assert_eq!(s.get(0).unwrap().decision, Some(Decision::Keep));
        assert_eq!(s.get(0).unwrap().note, "fine");
        assert_eq!(s.get(1).unwrap().label, "success");
        assert_eq!(s.get(1).unwrap().decision, Some(Decision::Delete));
        assert_eq!(s.get(1).unwrap().rate_hz, Some(50.0));
        s.save(&ds).unwrap();

        // Saved once: the old file is not read again (a note cleared here stays cleared).
        let mut s = Sidecar::load(&ds).unwrap();
        s.edit(0, |n| n.note.clear());
        s.save(&ds).unwrap();
        assert_eq!(Sidecar::load(&ds).unwrap().get(0).unwrap().note, "");
        assert!(old.exists(), "the old file is left where it was");
    }

    #[test]
    fn nothing_to_save_writes_nothing() {
        let tmp = tempfile::tempdir().unwrap();
        Sidecar::default().save_if_needed(tmp.path()).unwrap();
        assert!(!tmp.path().join(STATE_DIR).exists());
        let mut s = Sidecar::default();
        s.edit(0, |n| n.set_label(EpisodeLabel::Success));
        s.save_if_needed(tmp.path()).unwrap();
        assert!(Sidecar::path(tmp.path()).exists());
    }
}
