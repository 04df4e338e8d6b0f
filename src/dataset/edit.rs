//! Every dataset edit is one rebuild, never an edit in place. A `Plan` names the episodes of the new
//! dataset (which source episode, which of its frames, under which task) and the features it drops;
//! `rebuild` writes a complete new dataset beside the original (renumbered episode_index / index /
//! task_index, statistics recomputed and re-pooled, video files copied packet for packet where every
//! kept run starts on a keyframe; where one does not, only its frames up to the next keyframe are
//! re-encoded with the file's own codec and spliced before the copied rest (the whole run re-encoded
//! where the file does not allow that, and the report says why); untouched files linked), and only when it is complete (and, with `EditOptions::verify`, passes
//! `check`) does it replace the original (or land at `--out`), all under the dataset lock. The
//! replacement is `swap::swap_into_place` (journaled, finished by the next opener after a crash);
//! paths are made canonical first, so the staging folder always sits in the dataset's real parent. A
//! failure, a signal (`EditOptions::cancel`) or a kill at any point leaves the original as it was.
//! delete, trim, split, retitle and remove-feature are plans over this one path; the CLI, the
//! console's recorder and review use it.

use super::check::{self, CheckOptions, Severity};
use super::error::DatasetError;
use super::layout::{Layout, DEFAULT_FEATURES, STATE_DIR};
use super::load::{read_data_file, read_episodes, tasks_in_order};
use super::meta::{EpisodeFrames, EpisodeMeta, Features, Info, Values, VideoLoc};
use super::repair;
use super::sidecar::{InputRef, Sidecar};
use super::stats::FeatureStats;
use super::swap::{self, canonical_dir, sibling};
use super::timing;
use super::video::{
    copy_ranges, cut_inside_gops, probe, range_histogram, reencode_frames, stream_format,
    VideoConfig, SVT_MIN_SIDE,
};
use super::write::{CopiedRows, DatasetWriter};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// What an edit did.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct EditReport {
    /// Where the result is (the original folder, or `--out`).
    pub dir: PathBuf,
    /// Source episodes left out (delete, split).
    pub deleted: Vec<u64>,
    pub episodes: u64,
    pub frames: u64,
    /// Video files that lost frames, cut by copying the kept packets (no decode, frames
    /// bit-identical).
    pub cut_files: u64,
    /// Video files some of whose frames were re-encoded because a kept run did not start on a
    /// keyframe: only the frames up to the next keyframe where the file allows it, else the run.
    pub reencoded_files: u64,
    /// Frames re-encoded, over all files (the rest were copied or linked).
    pub reencoded_frames: u64,
    /// Video files carried over unchanged.
    pub copied_files: u64,
    /// What the operator should know: a file re-encoded, and with which encoder and why.
    pub notes: Vec<String>,
}

/// `dataset delete`'s report (the same fields).
pub type DeleteReport = EditReport;

/// How to edit.
#[derive(Debug, Clone, Copy, Default)]
pub struct EditOptions {
    /// Run `check` (with videos) on the rebuilt dataset and refuse the swap unless it is clean.
    pub verify: bool,
    /// Set (by a signal handler) to stop the edit: it is looked at between files, and for the last
    /// time just before the swap; once the swap starts it runs to the end. A stopped edit removes its
    /// unfinished copy and returns `DatasetError::Cancelled`, the original untouched.
    pub cancel: Option<&'static EditStop>,
}

/// How a signal handler stops an edit (`EditOptions::cancel`): it asks, and ends the process itself
/// only while the edit has nothing to clean up (before its staging folder exists).
#[derive(Debug, Default)]
pub struct EditStop {
    requested: AtomicBool,
    /// The edit has begun its staging folder (or swap): it must stop itself, cleaning up.
    building: AtomicBool,
}

impl EditStop {
    pub const fn new() -> EditStop {
        EditStop {
            requested: AtomicBool::new(false),
            building: AtomicBool::new(false),
        }
    }

    /// Ask the edit to stop. `true`: nothing has been written yet, so the caller may end the process
    /// right away; `false`: the edit stops at its next file (or finishes its swap) by itself.
    pub fn request(&self) -> bool {
        self.requested.store(true, Ordering::SeqCst);
        !self.building.load(Ordering::SeqCst)
    }

    pub fn requested(&self) -> bool {
        self.requested.load(Ordering::SeqCst)
    }
}

impl PartialEq for EditOptions {
    fn eq(&self, other: &Self) -> bool {
        self.verify == other.verify
            && match (self.cancel, other.cancel) {
                (Some(a), Some(b)) => std::ptr::eq(a, b),
                (None, None) => true,
                _ => false,
            }
    }
}

impl Eq for EditOptions {}

impl EditOptions {
    /// Stop here if the edit was asked to stop (`dir`: the dataset being edited, for the message).
    fn go_on(&self, dir: &Path) -> Result<(), DatasetError> {
        match self.cancel {
            Some(c) if c.requested() => Err(DatasetError::Cancelled {
                dir: dir.to_path_buf(),
            }),
            _ => Ok(()),
        }
    }

    /// From here the edit writes (its staging folder): a signal no longer ends the process, it asks
    /// the edit to stop. Checked after the mark, so a signal just before it is not lost.
    fn start_building(&self, dir: &Path) -> Result<(), DatasetError> {
        if let Some(c) = self.cancel {
            c.building.store(true, Ordering::SeqCst);
        }
        self.go_on(dir)
    }

    fn stop_asked(&self) -> bool {
        self.cancel.is_some_and(|c| c.requested())
    }
}

/// `delete_episodes`' options (the same).
pub type DeleteOptions = EditOptions;

/// One episode of the new dataset.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Take {
    /// The source dataset (an index into the sources; 0 for every edit but merge).
    pub source: usize,
    /// The source episode.
    pub episode: u64,
    /// The frames kept, relative to the episode's first frame (half-open); `None`: all of them.
    pub frames: Option<(u64, u64)>,
    /// A task for every frame, replacing the source's.
    pub task: Option<String>,
}

impl Take {
    pub fn whole(episode: u64) -> Take {
        Take {
            source: 0,
            episode,
            frames: None,
            task: None,
        }
    }
}

/// What the new dataset holds, in order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Plan {
    pub takes: Vec<Take>,
    /// Features left out of the new dataset (never a default one).
    pub drop_features: Vec<String>,
    /// Task texts renamed everywhere (old, new).
    pub rename_tasks: Vec<(String, String)>,
    /// Recompute every camera's statistics from its decoded frames (not only the trimmed ones').
    pub restat_videos: bool,
}

/// A dataset as the rebuild reads it.
struct Source {
    /// Where the files are read from.
    dir: PathBuf,
    /// The dataset folder an in-place edit replaces (`dir`, but for a salvaged twin).
    home: PathBuf,
    info: Info,
    tasks: Vec<String>,
    eps: Vec<EpisodeMeta>,
}

impl Source {
    fn load(dir: &Path) -> Result<Source, DatasetError> {
        let info = Info::load(dir)?;
        let tasks = tasks_in_order(dir)?;
        let eps = read_episodes(dir, &info)?;
        Ok(Source {
            dir: dir.to_path_buf(),
            home: dir.to_path_buf(),
            info,
            tasks,
            eps,
        })
    }
}

/// Delete `episodes` from the dataset in `dir`, holding its lock throughout. With `out`, the result is
/// written there and `dir` is left untouched; without, `dir` is replaced once the new dataset is
/// complete. `progress` gets 0..1.
pub fn delete_episodes(
    dir: &Path,
    episodes: &[u64],
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<EditReport, DatasetError> {
    timing::mark("delete: start");
    let (dir, lock) = open_source(dir, out.is_some())?;
    let r = delete_locked(&dir, episodes, out, opts, progress)?;
    Ok(noted(&lock, r))
}

/// `delete_episodes` for a caller that already holds the dataset's lock (the recorder).
pub fn delete_locked(
    dir: &Path,
    episodes: &[u64],
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<EditReport, DatasetError> {
    delete_and_trim_locked(dir, episodes, &[], out, opts, progress)
}

/// Where each kept episode goes when `deleted` (of `total`) are removed: (old, new), ascending. The
/// rewrite numbers the kept episodes 0.. in their old order.
pub fn index_map(total: u64, deleted: &[u64]) -> Vec<(u64, u64)> {
    (0..total)
        .filter(|e| !deleted.contains(e))
        .enumerate()
        .map(|(new, old)| (old, new as u64))
        .collect()
}

/// An index map as runs, for people: "0-2 unchanged, 4-9 → 3-8, 11 → 9".
pub fn index_map_text(map: &[(u64, u64)]) -> String {
    let mut runs: Vec<[u64; 3]> = Vec::new(); // [first old, last old, first new]
    for &(old, new) in map {
        match runs.last_mut() {
            Some(r) if r[1] + 1 == old && r[2] + (old - r[0]) == new => r[1] = old,
            _ => runs.push([old, old, new]),
        }
    }
    let span = |a: u64, b: u64| {
        if a == b {
            a.to_string()
        } else {
            format!("{a}-{b}")
        }
    };
    runs.iter()
        .map(|&[a, b, n]| {
            if a == n {
                format!("{} unchanged", span(a, b))
            } else {
                format!("{} → {}", span(a, b), span(n, n + (b - a)))
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Review's apply: delete `episodes` and trim others (`trims`: source episode, frames `[from, to)`)
/// in one rebuild.
pub fn delete_and_trim(
    dir: &Path,
    episodes: &[u64],
    trims: &[(u64, [u64; 2])],
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<EditReport, DatasetError> {
    let (dir, lock) = open_source(dir, out.is_some())?;
    let r = delete_and_trim_locked(&dir, episodes, trims, out, opts, progress)?;
    Ok(noted(&lock, r))
}

fn delete_and_trim_locked(
    dir: &Path,
    episodes: &[u64],
    trims: &[(u64, [u64; 2])],
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<EditReport, DatasetError> {
    timing::mark("delete: locked");
    let dir = &canonical_dir(dir)?;
    let src = Source::load(dir)?;
    timing::mark("delete: source loaded");
    let total = src.eps.len() as u64;
    let mut deleted: Vec<u64> = episodes.to_vec();
    deleted.sort_unstable();
    deleted.dedup();
    if let Some(&bad) = deleted.iter().find(|&&e| e >= total) {
        return Err(DatasetError::NoSuchEpisode {
            dir: dir.to_path_buf(),
            episode: bad,
            total,
        });
    }
    if deleted.len() as u64 == total {
        return Err(DatasetError::invalid(
            dir,
            "deleting every episode would leave no dataset",
            "delete the folder itself instead",
        ));
    }
    let plan = Plan {
        takes: (0..total)
            .filter(|e| !deleted.contains(e))
            .map(|e| Take {
                frames: trims
                    .iter()
                    .find(|(t, _)| *t == e)
                    .map(|(_, [a, b])| (*a, *b)),
                ..Take::whole(e)
            })
            .collect(),
        ..Plan::default()
    };
    let mut r = apply_locked(std::slice::from_ref(&src), &plan, out, opts, progress)?;
    r.deleted = deleted;
    Ok(r)
}

/// Apply `plan` to the dataset in `dir`, holding its lock: the result at `out`, or in place.
pub fn apply(
    dir: &Path,
    plan: &Plan,
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<EditReport, DatasetError> {
    let (dir, lock) = open_source(dir, out.is_some())?;
    let src = Source::load(&dir)?;
    let r = apply_locked(std::slice::from_ref(&src), plan, out, opts, progress)?;
    Ok(noted(&lock, r))
}

/// The dataset an edit reads, by its canonical path (so that the staging folder lands in its real
/// parent whatever `.`, `..` or symlink named it), locked once any interrupted swap beside it is
/// finished (`swap::recover_swap`, inside `repair::lock`).
fn open_source(
    dir: &Path,
    read_only: bool,
) -> Result<(PathBuf, repair::DatasetLock), DatasetError> {
    let dir = canonical_dir(dir)?;
    // A source the edit only reads (`--out`, a split, a dry run) gets nothing created in it
    // (`repair::lock_to_read`).
    let lock = if read_only {
        repair::lock_to_read(&dir)?
    } else {
        repair::lock(&dir)?
    };
    Ok((dir, lock))
}

/// `r` with what the lock's recovery did first, if anything.
fn noted(lock: &repair::DatasetLock, mut r: EditReport) -> EditReport {
    if let Some(m) = &lock.recovered {
        r.notes.insert(0, m.clone());
    }
    r
}

/// Apply `plan` over `srcs` (one source for every edit but merge; the result's info is the first
/// source's).
fn apply_locked(
    srcs: &[Source],
    plan: &Plan,
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<EditReport, DatasetError> {
    validate_plan(srcs, plan)?;
    let src = &srcs[0];
    let dir = src.home.as_path();
    let out = out.map(canonical_dir).transpose()?;
    if let Some(o) = &out {
        if let Some(s) = srcs.iter().find(|s| o.starts_with(&s.home)) {
            return Err(DatasetError::invalid(
                o,
                format!(
                    "the --out folder is the dataset {} or inside it",
                    s.home.display()
                ),
                "pass a folder outside the dataset for the result",
            ));
        }
        refuse_nonempty_out(o)?;
    } else {
        let old = sibling(dir, swap::OLD_TAG);
        if old.symlink_metadata().is_ok() {
            return Err(DatasetError::invalid(
                &old,
                format!(
                    "is left over from an earlier edit of {} and untether cannot tell whether it is the only copy of something",
                    dir.display()
                ),
                "check it (`untether dataset check`), keep what you need and remove it, then run the edit again; nothing was changed",
            ));
        }
    }
    let final_dir = out.clone().unwrap_or_else(|| dir.to_path_buf());
    let build = sibling(&final_dir, swap::NEW_TAG);
    if build.exists() {
        std::fs::remove_dir_all(&build).map_err(|e| DatasetError::io("remove", &build, e))?;
    }
    opts.start_building(dir)?;
    // Locked from the start: an opener that finds it (`swap::recover_swap`) leaves a live build alone.
    std::fs::create_dir_all(&build).map_err(|e| DatasetError::io("create folder", &build, e))?;
    let build_lock = match repair::lock_only(&build) {
        Ok(l) => l,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&build);
            return Err(e);
        }
    };
    let (episodes, frames, counts) = match rebuild(srcs, &build, plan, &opts, progress) {
        Ok(v) => v,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&build);
            return Err(e);
        }
    };
    let swapped = finish_build(
        srcs,
        &build,
        &final_dir,
        plan,
        out.is_none(),
        opts,
        build_lock,
    );
    if swapped.is_err() {
        let _ = std::fs::remove_dir_all(&build);
    }
    let _new_lock = swapped?;
    progress(1.0);
    let kept: Vec<u64> = plan
        .takes
        .iter()
        .filter(|t| t.source == 0)
        .map(|t| t.episode)
        .collect();
    Ok(EditReport {
        dir: final_dir,
        deleted: (0..src.eps.len() as u64)
            .filter(|e| !kept.contains(e))
            .collect(),
        episodes,
        frames,
        cut_files: counts.cut,
        reencoded_files: counts.reencoded,
        reencoded_frames: counts.reencoded_frames,
        copied_files: counts.copied,
        notes: counts.notes,
    })
}

/// Refuse a plan that names what is not there or would leave nothing.
fn validate_plan(srcs: &[Source], plan: &Plan) -> Result<(), DatasetError> {
    let src = &srcs[0];
    let dir = src.home.as_path();
    if plan.takes.is_empty() {
        return Err(DatasetError::invalid(
            dir,
            "the edit would leave no episode",
            "keep at least one episode (or delete the folder itself)",
        ));
    }
    let mut seen = std::collections::HashSet::new();
    for t in &plan.takes {
        let Some(src) = srcs.get(t.source) else {
            return Err(DatasetError::invalid(
                dir,
                format!("an edit names source {} of {}", t.source, srcs.len()),
                "report this bug",
            ));
        };
        let dir = src.home.as_path();
        if !seen.insert((t.source, t.episode)) {
            return Err(DatasetError::invalid(
                dir,
                format!("episode {} is named twice", t.episode),
                "name each episode once",
            ));
        }
        let Some(e) = src.eps.get(t.episode as usize) else {
            return Err(DatasetError::NoSuchEpisode {
                dir: dir.to_path_buf(),
                episode: t.episode,
                total: src.eps.len() as u64,
            });
        };
        if let Some((a, b)) = t.frames {
            if a >= b || b > e.length {
                return Err(DatasetError::invalid(
                    dir,
                    format!(
                        "episode {} has frames 0..{}; frames {a}..{b} would be empty or beyond its end",
                        t.episode, e.length
                    ),
                    "pick a start before the end, both within the episode",
                ));
            }
        }
        if t.task.as_deref().is_some_and(|s| s.trim().is_empty()) {
            return Err(DatasetError::invalid(
                dir,
                "the new task text is empty",
                "give the task a text (language-conditioned policies train on it)",
            ));
        }
    }
    for key in &plan.drop_features {
        if DEFAULT_FEATURES.contains(&key.as_str()) {
            return Err(DatasetError::invalid(
                dir,
                format!("{key:?} is one of the five features every LeRobot dataset has"),
                "remove one of the dataset's own features instead",
            ));
        }
        if src.info.features.get(key).is_none() {
            return Err(DatasetError::invalid(
                dir,
                format!(
                    "there is no feature {key:?}; the features are: {}",
                    src.info
                        .features
                        .keys()
                        .into_iter()
                        .filter(|k| !DEFAULT_FEATURES.contains(&k.as_str()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                "pass one of these names",
            ));
        }
    }
    for (old, new) in &plan.rename_tasks {
        if !src.tasks.contains(old) {
            return Err(DatasetError::invalid(
                dir,
                format!(
                    "no episode has the task {old:?}; the tasks are: {}",
                    src.tasks
                        .iter()
                        .map(|t| format!("{t:?}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                "pass one of these texts exactly",
            ));
        }
        if new.trim().is_empty() {
            return Err(DatasetError::invalid(
                dir,
                "the new task text is empty",
                "give the task a text (language-conditioned policies train on it)",
            ));
        }
    }
    Ok(())
}

fn refuse_nonempty_out(o: &Path) -> Result<(), DatasetError> {
    if o.exists()
        && std::fs::read_dir(o)
            .map(|mut d| d.next().is_some())
            .unwrap_or(true)
    {
        return Err(DatasetError::invalid(
            o,
            "the --out folder already exists and is not empty",
            "pass a new folder for the result",
        ));
    }
    Ok(())
}

/// Carry the notes over, verify if asked, and swap `build` into place (journaled: `swap`). The rebuilt
/// dataset is locked (`lock`) from the start of its build, so it is never unlocked while this edit
/// runs.
fn finish_build(
    srcs: &[Source],
    build: &Path,
    final_dir: &Path,
    plan: &Plan,
    replace: bool,
    opts: EditOptions,
    lock: repair::DatasetLock,
) -> Result<repair::DatasetLock, DatasetError> {
    // The notes travel with their episodes.
    let src = &srcs[0];
    let olds = srcs
        .iter()
        .map(|s| Sidecar::load(&s.home))
        .collect::<Result<Vec<_>, _>>()?;
    let mut sidecar = Sidecar {
        episodes: BTreeMap::new(),
        ..olds[0].clone()
    };
    for (i, t) in plan.takes.iter().enumerate() {
        if let Some(n) = olds[t.source].episodes.get(&t.episode) {
            let mut n = n.clone();
            if let Some((a, b)) = t.frames {
                n.trimmed_to(a, b);
            }
            // The session's input log goes with the take (`untether resim`).
            if let Some(input) = &n.input {
                copy_input_log(&srcs[t.source].home, build, input)?;
            }
            sidecar.episodes.insert(i as u64, n);
        }
    }
    sidecar.save_if_needed(build)?;
    timing::mark("finish: notes");
    opts.go_on(&src.home)?;
    if opts.verify {
        let rep = check::check(build, CheckOptions::default());
        timing::mark("finish: check");
        if !rep.is_clean() {
            let first = rep
                .problems
                .iter()
                .find(|p| p.severity == Severity::Error)
                .map(|p| p.to_string())
                .unwrap_or_default();
            return Err(DatasetError::invalid(
                &src.home,
                format!(
                    "the rewritten dataset failed the check ({} error(s), e.g. {first})",
                    rep.errors()
                ),
                "nothing was changed",
            ));
        }
    }
    if replace {
        // The original goes once the new one is in place: the new one must be on disk first.
        crate::dataset::commit::sync_tree(build)?;
        // The last look at a signal: from here the swap runs to the end (or a crash is recovered).
        opts.go_on(&src.home)?;
        timing::mark("finish: synced");
        swap::swap_into_place(build, final_dir, opts.verify)?;
    } else {
        opts.go_on(&src.home)?;
        move_to_out(build, final_dir)?;
    }
    timing::mark("finish: in place");
    Ok(lock)
}

/// One session's input log into the build (once: several takes share a log). A hard link where the
/// file system allows it (the logs are never changed once written), else a copy; a log that is gone
/// is left out (resim then says so for that episode).
fn copy_input_log(src: &Path, build: &Path, input: &InputRef) -> Result<(), DatasetError> {
    let (from, to) = (input.path(src), input.path(build));
    if to.exists() || !from.is_file() {
        return Ok(());
    }
    if let Some(parent) = to.parent() {
        std::fs::create_dir_all(parent).map_err(|e| DatasetError::io("create", parent, e))?;
    }
    if std::fs::hard_link(&from, &to).is_err() {
        std::fs::copy(&from, &to).map_err(|e| DatasetError::io("copy", &from, e))?;
    }
    Ok(())
}

/// `--out`: the new dataset is renamed to the (new or empty) folder; nothing is replaced.
fn move_to_out(build: &Path, target: &Path) -> Result<(), DatasetError> {
    if target.exists() {
        // An empty --out folder: replace it.
        std::fs::remove_dir(target).map_err(|e| DatasetError::io("replace", target, e))?;
    }
    if let Some(parent) = target.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .map_err(|e| DatasetError::io("create folder", parent, e))?;
    }
    std::fs::rename(build, target).map_err(|e| DatasetError::io("move into place", target, e))
}

/// One kept run of a video file: the take (index into the plan) and its frames in the file.
#[derive(Debug, Clone, Copy)]
struct Run {
    take: usize,
    episode: u64,
    from: u64,
    to: u64,
    /// Its visual statistics are recomputed from the kept frames (trimmed, or asked for).
    restat: bool,
}

/// One source video file of a rebuild: what to keep of it and where the segments go.
struct FileJob {
    key: String,
    path: PathBuf,
    /// The segments' stem in the staging folder.
    seg: PathBuf,
    /// Every frame of the file is kept, in order: link or copy it as it is.
    untouched: bool,
    /// The kept runs, in file order.
    runs: Vec<Run>,
    cfg: VideoConfig,
}

#[derive(Debug, Clone, PartialEq)]
enum How {
    Untouched,
    Copied,
    /// Re-encoded (`frames` of them), and what to tell the operator; the other frames of the piece
    /// are the source's packets.
    Reencoded {
        frames: u64,
        note: String,
    },
}

/// One segment made of a source file: a new video file of the result holding `runs` (indices into
/// the job's runs), in order.
struct Piece {
    seg: PathBuf,
    frames: u64,
    runs: Vec<usize>,
    how: How,
}

struct Cut {
    pieces: Vec<Piece>,
    /// Recomputed statistics of the trimmed runs: (take, stats).
    stats: Vec<(usize, FeatureStats)>,
}

/// Make `job`'s segments: the file as it is; else the runs that start on a keyframe copied packet for
/// packet (no decode), and of a run that starts inside a GOP (a trimmed head) only the frames up to
/// the next keyframe re-encoded with the file's own codec, spliced before the rest of its frames'
/// packets, all in one file (`cut_inside_gops`). Where the file does not allow that splice, those
/// runs are re-encoded whole into a file of their own, and the note says why.
fn cut(job: &FileJob, fps: u32) -> Result<Cut, DatasetError> {
    let path = &job.path;
    let seg = |tag: &str| PathBuf::from(format!("{}.{tag}.mp4", job.seg.display()));
    let src_probe = probe(path)?;
    let mut stats = Vec::new();
    for r in job.runs.iter().filter(|r| r.restat) {
        let h = range_histogram(path, r.from, r.to, src_probe.width, src_probe.height)?;
        stats.push((r.take, h.stats()));
    }
    // Kept whole only when the runs are all the file holds (a crashed writer may have left the frames
    // of an episode it never saved at the end: those are cut off).
    let whole = job.runs.first().map(|r| r.from) == Some(0)
        && job.runs.last().map(|r| r.to) == Some(src_probe.frames());
    if job.untouched && whole {
        let s = seg("whole");
        if std::fs::hard_link(path, &s).is_err() {
            std::fs::copy(path, &s).map_err(|e| DatasetError::io("copy", path, e))?;
        }
        return Ok(Cut {
            pieces: vec![Piece {
                frames: src_probe.frames(),
                seg: s,
                runs: (0..job.runs.len()).collect(),
                how: How::Untouched,
            }],
            stats,
        });
    }
    let on_key = |r: &Run| src_probe.key.get(r.from as usize).copied().unwrap_or(false);
    let eps_of = |runs: &[usize]| -> String {
        runs.iter()
            .map(|&i| job.runs[i].episode.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let cfg = job.cfg.for_source(&src_probe);
    let with = if cfg.encoder() == "libaom-av1" {
        format!(
            " with libaom-av1: libsvtav1 needs frames of at least {SVT_MIN_SIDE} px, these are {}x{}",
            src_probe.width, src_probe.height
        )
    } else {
        format!(" with {}", cfg.encoder())
    };
    let mut pieces = Vec::new();
    let copyable: Vec<usize> = (0..job.runs.len())
        .filter(|&i| on_key(&job.runs[i]))
        .collect();
    let mut rest: Vec<usize> = (0..job.runs.len())
        .filter(|&i| !on_key(&job.runs[i]))
        .collect();
    let all_ranges: Vec<(u64, u64)> = job.runs.iter().map(|r| (r.from, r.to)).collect();
    // Why the frames after the next keyframe could not be copied, when they could not.
    let mut whole_why = None;
    if !rest.is_empty() {
        let s = seg("splice");
        match cut_inside_gops(path, &src_probe, &all_ranges, &s, fps, &cfg)? {
            Ok(c) => {
                let entries = if c.entries > 1 {
                    " (a second sample description holds their codec configuration)"
                } else {
                    ""
                };
                return Ok(Cut {
                    pieces: vec![Piece {
                        seg: s,
                        frames: c.frames,
                        runs: (0..job.runs.len()).collect(),
                        how: How::Reencoded {
                            frames: c.reencoded,
                            note: format!(
                                "{}: the kept frames of episode(s) {} do not start on a keyframe, so the {} frame(s) up to the next keyframe were re-encoded{with}{entries}; every other frame was copied without re-encoding",
                                path.display(),
                                eps_of(&rest),
                                c.reencoded
                            ),
                        },
                    }],
                    stats,
                });
            }
            Err(why) => whole_why = Some(why),
        }
    }
    if !copyable.is_empty() {
        let ranges: Vec<(u64, u64)> = copyable
            .iter()
            .map(|&i| (job.runs[i].from, job.runs[i].to))
            .collect();
        let s = seg("copy");
        match copy_ranges(path, &src_probe, &ranges, &s)? {
            Some(frames) => pieces.push(Piece {
                seg: s,
                frames,
                runs: copyable,
                how: How::Copied,
            }),
            // The copy did not give exactly the kept frames: re-encode them all.
            None => rest = (0..job.runs.len()).collect(),
        }
    }
    if !rest.is_empty() {
        let ranges: Vec<(u64, u64)> = rest
            .iter()
            .map(|&i| (job.runs[i].from, job.runs[i].to))
            .collect();
        let want: u64 = ranges.iter().map(|(a, b)| b - a).sum();
        let s = seg("encode");
        reencode_frames(path, &ranges, &s, fps, &cfg)?;
        let got = probe(&s)?.frames();
        if got != want {
            return Err(DatasetError::Ffmpeg {
                what: format!("cutting {}", path.display()),
                detail: format!("kept {got} frames, expected {want}"),
            });
        }
        let others = if pieces.is_empty() {
            String::new()
        } else {
            "; the other episodes were copied without re-encoding".to_string()
        };
        let why = whole_why
            .map(|w| {
                format!(" (whole: the frames after the next keyframe could not be copied: {w})")
            })
            .unwrap_or_default();
        pieces.push(Piece {
            seg: s,
            frames: got,
            how: How::Reencoded {
                frames: got,
                note: format!(
                    "{}: the kept frames of episode(s) {} do not start on a keyframe, so they were re-encoded{with}{why}{others}",
                    path.display(),
                    eps_of(&rest)
                ),
            },
            runs: rest,
        });
    }
    Ok(Cut { pieces, stats })
}

/// What happened to the video files of a rebuild.
#[derive(Debug, Clone, Default)]
struct FileCounts {
    cut: u64,
    reencoded: u64,
    reencoded_frames: u64,
    copied: u64,
    notes: Vec<String>,
}

/// The task rename of `plan` applied to `t`.
fn renamed(plan: &Plan, t: &str) -> String {
    plan.rename_tasks
        .iter()
        .find(|(old, _)| old == t)
        .map(|(_, new)| new.clone())
        .unwrap_or_else(|| t.to_string())
}

/// The rows `a..b` of `d` (frames), without the dropped columns, under the plan's tasks.
fn edit_frames(d: &EpisodeFrames, take: &Take, plan: &Plan) -> EpisodeFrames {
    let (a, b) = take.frames.unwrap_or((0, d.len() as u64));
    let (a, b) = (a as usize, b as usize);
    let columns = d
        .columns
        .iter()
        .filter(|(k, _, _)| !plan.drop_features.contains(k))
        .map(|(k, w, v)| {
            let (s, e) = (a * w, b * w);
            let v = match v {
                Values::F32(x) => Values::F32(x[s..e].to_vec()),
                Values::F64(x) => Values::F64(x[s..e].to_vec()),
                Values::I64(x) => Values::I64(x[s..e].to_vec()),
            };
            (k.clone(), *w, v)
        })
        .collect();
    let images = d
        .images
        .iter()
        .filter(|(k, _)| !plan.drop_features.contains(k))
        .map(|(k, cells)| (k.clone(), cells[a..b].to_vec()))
        .collect();
    match &take.task {
        Some(t) => EpisodeFrames {
            columns,
            tasks: vec![t.clone()],
            task_of_frame: vec![0; b - a],
            images,
        },
        None => EpisodeFrames {
            columns,
            tasks: d.tasks.iter().map(|t| renamed(plan, t)).collect(),
            task_of_frame: d.task_of_frame[a..b].to_vec(),
            images,
        },
    }
}

/// Write the plan's episodes of `src` into `dst`: (episodes, frames, what happened to the video files).
fn rebuild(
    srcs: &[Source],
    dst: &Path,
    plan: &Plan,
    opts: &EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<(u64, u64, FileCounts), DatasetError> {
    let home = srcs[0].home.as_path();
    let info = &srcs[0].info;
    let mut new_info = info.clone();
    new_info.features = info
        .features
        .iter()
        .filter(|(k, _)| !plan.drop_features.iter().any(|d| d == k))
        .map(|(k, f)| (k.to_string(), f.clone()))
        .collect::<Features>();
    if new_info.features.video_keys().is_empty() {
        // As lerobot writes a dataset without videos.
        new_info.video_path = None;
    }
    new_info.set_totals(0, 0, 0);
    let mut w = DatasetWriter::create(dst, new_info.clone(), false)?;
    std::fs::create_dir_all(dst.join(STATE_DIR))
        .map_err(|e| DatasetError::io("create folder", dst, e))?;
    let fps = info.fps as f64;
    let staging = dst.join(STATE_DIR).join("edit");
    std::fs::create_dir_all(&staging)
        .map_err(|e| DatasetError::io("create folder", &staging, e))?;

    // Videos first, file by file: take -> its new location per camera. The cuts (ffprobe, the packet
    // copy or a re-encode) run two at a time; the segments are then placed in order.
    let mut locs: HashMap<usize, Vec<VideoLoc>> = HashMap::new();
    let mut visual: HashMap<usize, Vec<(String, FeatureStats)>> = HashMap::new();
    let mut counts = FileCounts::default();
    let video_keys = new_info.features.video_keys();
    let mut jobs: Vec<FileJob> = Vec::new();
    for (si, src) in srcs.iter().enumerate() {
        let info = &src.info;
        for key in &video_keys {
            let cfg =
                VideoConfig::from_info_block(info.features.get(key).and_then(|f| f.info.as_ref()));
            // Every source episode by file, in file order, and the takes that use each.
            let mut by_file: BTreeMap<(u64, u64), Vec<&EpisodeMeta>> = BTreeMap::new();
            for e in &src.eps {
                let l = e.video(key).ok_or_else(|| {
                    DatasetError::invalid(
                        &Layout::new(&src.dir).episodes_dir(),
                        format!("episode {} has no location for {key}", e.episode_index),
                        "run `untether dataset check`",
                    )
                })?;
                by_file.entry((l.chunk, l.file)).or_default().push(e);
            }
            let start_of = |e: &EpisodeMeta| -> u64 {
                e.video(key)
                    .map(|l| (l.from_timestamp * fps).round() as u64)
                    .unwrap_or(0)
            };
            for ((chunk, file), mut in_file) in by_file {
                in_file.sort_by_key(|e| start_of(e));
                let mut runs = Vec::new();
                for e in &in_file {
                    for (ti, t) in plan.takes.iter().enumerate() {
                        if t.source != si || t.episode != e.episode_index {
                            continue;
                        }
                        let (a, b) = t.frames.unwrap_or((0, e.length));
                        runs.push(Run {
                            take: ti,
                            episode: e.episode_index,
                            from: start_of(e) + a,
                            to: start_of(e) + b,
                            restat: plan.restat_videos
                                || t.frames.is_some_and(|f| f != (0, e.length)),
                        });
                    }
                }
                if runs.is_empty() {
                    continue;
                }
                // In the new dataset the runs follow the plan's order; a file's segment holds its runs in
                // file order, which is the plan's order for every edit but a reordering one.
                let whole = in_file
                    .iter()
                    .map(|e| (start_of(e), start_of(e) + e.length));
                let untouched =
                    runs.len() == in_file.len() && runs.iter().map(|r| (r.from, r.to)).eq(whole);
                jobs.push(FileJob {
                    key: key.clone(),
                    path: src.dir.join(info.video_file(key, chunk, file)),
                    seg: staging.join(format!("{si}-{}-{chunk}-{file}", key.replace('/', "_"))),
                    untouched,
                    runs,
                    cfg: cfg.clone(),
                });
            }
        }
    }
    timing::mark("rebuild: jobs planned");
    let results = run_jobs(&jobs, info.fps, &srcs[0].dir, opts, progress);
    timing::mark("rebuild: video cuts");
    // A stop asked for while the cuts ran wins over the "did not run" of the cuts it skipped.
    opts.go_on(home)?;
    swap::pause_for_signal("edit-pause-after-cuts", &|| opts.stop_asked());
    opts.go_on(home)?;
    let n_jobs = jobs.len().max(1);
    for (k, (job, r)) in jobs.iter().zip(results).enumerate() {
        progress(0.7 + 0.1 * k as f64 / n_jobs as f64);
        let c = r?;
        for (take, s) in c.stats {
            visual.entry(take).or_default().push((job.key.clone(), s));
        }
        let hows: Vec<&How> = c.pieces.iter().map(|p| &p.how).collect();
        if hows.contains(&&How::Untouched) {
            counts.copied += 1;
        }
        if hows.contains(&&How::Copied) {
            counts.cut += 1;
        }
        if hows.iter().any(|h| matches!(h, How::Reencoded { .. })) {
            counts.reencoded += 1;
        }
        for piece in c.pieces {
            let (ch, f, _) = w.add_video_segment(&job.key, &piece.seg, piece.frames, true)?;
            let mut offset = 0u64;
            for &i in &piece.runs {
                let r = job.runs[i];
                let from = match piece.how {
                    // Linked as it is: the episode's own timestamps still hold.
                    How::Untouched => r.from,
                    _ => offset,
                };
                locs.entry(r.take).or_default().push(VideoLoc {
                    key: job.key.clone(),
                    chunk: ch,
                    file: f,
                    from_timestamp: from as f64 / fps,
                    to_timestamp: (from + r.to - r.from) as f64 / fps,
                });
                offset += r.to - r.from;
            }
            if let How::Reencoded { frames, note } = piece.how {
                counts.reencoded_frames += frames;
                counts.notes.push(note);
            }
        }
    }

    timing::mark("rebuild: video segments placed");
    // Then the frames, take by take in order, renumbered by the writer. A whole episode whose rows
    // are one row group of its source file is copied column chunk by column chunk (no decode), with
    // the statistics of its value features as the source has them; the others are decoded and
    // written anew.
    let mut cache: Option<CachedFile> = None;
    let mut copy_src: Option<((usize, u64, u64), Option<CopySource>)> = None;
    let n_takes = plan.takes.len();
    for (n, t) in plan.takes.iter().enumerate() {
        opts.go_on(home)?;
        progress(0.8 + 0.2 * n as f64 / n_takes as f64);
        let src = &srcs[t.source];
        let info = &src.info;
        let e = &src.eps[t.episode as usize];
        let key = (t.source, e.data_chunk, e.data_file);
        let whole = t.frames.is_none_or(|f| f == (0, e.length));
        if whole && !plan.restat_videos {
            if copy_src.as_ref().map(|c| c.0) != Some(key) {
                let path = src.dir.join(info.data_file(e.data_chunk, e.data_file));
                copy_src = Some((key, CopySource::open(&path, &w)));
            }
            let copy = copy_src.as_ref().and_then(|c| c.1.as_ref());
            if let Some((cs, rg)) = copy.and_then(|c| c.row_group_of(e).map(|rg| (c, rg))) {
                if let Some(value_stats) = carried_stats(&new_info, e) {
                    let rows = cs.rows(rg);
                    let frames = EpisodeFrames {
                        tasks: Vec::new(),
                        task_of_frame: Vec::new(),
                        columns: Vec::new(),
                        images: Vec::new(),
                    };
                    let frames = edit_frames(&cs.tasks_of(rg, &src.tasks, frames), t, plan);
                    let mut stats = visual.remove(&n).unwrap_or_default();
                    for (k, s) in &e.stats {
                        let is_visual = new_info.features.get(k).is_some_and(|f| f.is_visual());
                        if is_visual && !stats.iter().any(|(sk, _)| sk == k) {
                            stats.push((k.clone(), s.clone()));
                        }
                    }
                    stats.extend(value_stats);
                    let mut v = locs.remove(&n).unwrap_or_default();
                    v.sort_by_key(|l| video_keys.iter().position(|k| *k == l.key));
                    w.add_copied_episode(&frames, rows, v, stats)?;
                    continue;
                }
            }
        }
        if cache.as_ref().map(|c| c.0) != Some(key) {
            let path = src.dir.join(info.data_file(e.data_chunk, e.data_file));
            cache = Some((key, read_data_file(&path, info, &src.tasks)?));
            timing::mark("rebuild: data file read");
        }
        let rows = cache
            .as_ref()
            .and_then(|c| c.1.iter().find(|(i, _)| *i == e.episode_index))
            .map(|(_, d)| d)
            .ok_or_else(|| {
                DatasetError::invalid(
                    &src.dir.join(info.data_file(e.data_chunk, e.data_file)),
                    format!("episode {} has no rows in its data file", e.episode_index),
                    "run `untether dataset check`",
                )
            })?;
        if rows.len() as u64 != e.length {
            return Err(DatasetError::invalid(
                &src.dir.join(info.data_file(e.data_chunk, e.data_file)),
                format!(
                    "episode {} has {} rows but length {}",
                    e.episode_index,
                    rows.len(),
                    e.length
                ),
                "run `untether dataset check`",
            ));
        }
        let rows = edit_frames(rows, t, plan);
        let mut stats: Vec<(String, FeatureStats)> = visual.remove(&n).unwrap_or_default();
        if plan.restat_videos || t.frames.is_some_and(|f| f != (0, e.length)) {
            // Image features: recomputed from the kept PNGs, as the video runs from their frames.
            let path = src.dir.join(info.data_file(e.data_chunk, e.data_file));
            for (k, cells) in &rows.images {
                stats.push((k.clone(), image_stats(&path, cells)?));
            }
        }
        for (k, s) in &e.stats {
            let is_visual = new_info.features.get(k).is_some_and(|f| f.is_visual());
            if is_visual && !stats.iter().any(|(sk, _)| sk == k) {
                stats.push((k.clone(), s.clone()));
            }
        }
        stats.sort_by_key(|(k, _)| new_info.features.keys().iter().position(|x| x == k));
        let mut v = locs.remove(&n).unwrap_or_default();
        v.sort_by_key(|l| video_keys.iter().position(|k| *k == l.key));
        w.add_episode(&rows, v, stats)?;
    }
    timing::mark("rebuild: data rows written");
    let written = w.finish()?;
    timing::mark("rebuild: data closed, metadata written");
    let _ = std::fs::remove_dir_all(&staging);
    let frames = written.last().map(|e| e.dataset_to_index).unwrap_or(0);
    Ok((written.len() as u64, frames, counts))
}

/// The visual statistics of PNG frames (sampled as a video run's are).
fn image_stats(
    path: &Path,
    cells: &[crate::dataset::meta::ImageCell],
) -> Result<FeatureStats, DatasetError> {
    let mut h = crate::dataset::stats::ImageHistogram::default();
    for c in cells {
        let bytes = c.bytes.as_deref().ok_or_else(|| {
            DatasetError::invalid(
                path,
                "an image cell holds no bytes",
                "run `untether dataset check`",
            )
        })?;
        let f = crate::dataset::video::decode_png(path, bytes)?;
        h.add_frame(&f.rgb, f.width as usize, f.height as usize, 4);
    }
    Ok(h.stats())
}

/// Run the cuts two at a time (ffprobe, ffmpeg and the disk overlap), reporting progress from this
/// thread. After a failure no new cut starts.
fn run_jobs(
    jobs: &[FileJob],
    fps: u32,
    src: &Path,
    opts: &EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Vec<Result<Cut, DatasetError>> {
    let stop_asked = || opts.stop_asked();
    use std::sync::atomic::AtomicUsize;
    use std::sync::Mutex;
    const STOPPED: usize = usize::MAX / 2;
    let n_jobs = jobs.len().max(1);
    let done = AtomicUsize::new(0);
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<Result<Cut, DatasetError>>>> =
        jobs.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|sc| {
        for _ in 0..2.min(jobs.len()) {
            sc.spawn(|| loop {
                if stop_asked() {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(i) else { break };
                let r = cut(job, fps);
                let failed = r.is_err();
                *slots[i].lock().unwrap_or_else(|p| p.into_inner()) = Some(r);
                done.fetch_add(1, Ordering::Relaxed);
                if failed {
                    // The others finish their file; no new one starts.
                    next.store(STOPPED, Ordering::Relaxed);
                }
            });
        }
        loop {
            let d = done.load(Ordering::Relaxed);
            progress(0.7 * d as f64 / n_jobs as f64);
            if stop_asked() {
                // The cuts under way finish their file; no new one starts.
                next.store(STOPPED, Ordering::Relaxed);
            }
            if d >= jobs.len() || next.load(Ordering::Relaxed) >= STOPPED {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    });
    slots
        .into_iter()
        .map(|m| {
            m.into_inner()
                .unwrap_or_else(|p| p.into_inner())
                .unwrap_or_else(|| {
                    Err(DatasetError::invalid(
                        src,
                        "a video cut did not run (an earlier one failed)",
                        "see the first error",
                    ))
                })
        })
        .collect()
}

/// The frames of one source data file, keyed by (source, chunk, file).
type CachedFile = ((usize, u64, u64), Vec<(u64, EpisodeFrames)>);

/// A source data file whose row groups can be copied into the new dataset: its footer, the five
/// default columns decoded (the only ones read), and the row group of each episode that has one to
/// itself.
struct CopySource {
    file: super::encode::RowGroupSource,
    /// First row of each row group.
    starts: Vec<usize>,
    timestamp: Vec<f32>,
    frame_index: Vec<i64>,
    episode_index: Vec<i64>,
    index: Vec<i64>,
    task_index: Vec<i64>,
    /// Episode → the row group holding its rows and nothing else.
    by_episode: HashMap<u64, usize>,
}

impl CopySource {
    /// `None` when the file's row groups cannot be copied (its columns differ from the writer's, a
    /// default column holds nulls or another type, it does not read): its episodes are then decoded
    /// and written anew, which reports what is wrong.
    fn open(path: &Path, w: &DatasetWriter) -> Option<CopySource> {
        use arrow_array::cast::AsArray;
        use arrow_array::types::{Float32Type, Int64Type};
        use arrow_array::Array;
        let builder = super::columns::open_parquet(path).ok()?;
        if !w.copyable_from(builder.parquet_schema()) {
            return None;
        }
        let meta = builder.metadata().clone();
        let names = [
            "timestamp",
            "frame_index",
            "episode_index",
            "index",
            "task_index",
        ];
        let roots: Vec<usize> = names
            .iter()
            .map(|n| builder.schema().index_of(n).ok())
            .collect::<Option<_>>()?;
        let mask = parquet::arrow::ProjectionMask::roots(builder.parquet_schema(), roots);
        let reader = builder
            .with_projection(mask)
            .with_batch_size(64 * 1024)
            .build()
            .ok()?;
        let mut cs = CopySource {
            file: super::encode::RowGroupSource {
                path: path.to_path_buf(),
                file: std::fs::File::open(path).ok()?,
                meta: meta.clone(),
            },
            starts: Vec::new(),
            timestamp: Vec::new(),
            frame_index: Vec::new(),
            episode_index: Vec::new(),
            index: Vec::new(),
            task_index: Vec::new(),
            by_episode: HashMap::new(),
        };
        for b in reader {
            let b = b.ok()?;
            let ints = |name: &str| -> Option<Vec<i64>> {
                let a = b.column_by_name(name)?.as_primitive_opt::<Int64Type>()?;
                (a.null_count() == 0).then(|| a.values().to_vec())
            };
            let ts = b
                .column_by_name("timestamp")?
                .as_primitive_opt::<Float32Type>()?;
            if ts.null_count() != 0 {
                return None;
            }
            cs.timestamp.extend_from_slice(ts.values());
            cs.frame_index.extend(ints("frame_index")?);
            cs.episode_index.extend(ints("episode_index")?);
            cs.index.extend(ints("index")?);
            cs.task_index.extend(ints("task_index")?);
        }
        // A row group is an episode's when it holds that episode's rows and no other rows, and the
        // episode has no rows anywhere else in the file.
        let mut rows_of: HashMap<i64, usize> = HashMap::new();
        for &e in &cs.episode_index {
            *rows_of.entry(e).or_default() += 1;
        }
        let mut at = 0usize;
        for (i, rg) in meta.row_groups().iter().enumerate() {
            cs.starts.push(at);
            let n = rg.num_rows() as usize;
            let eps = cs.episode_index.get(at..at + n)?;
            if let Some(&first) = eps.first() {
                if first >= 0 && eps.iter().all(|&x| x == first) && rows_of.get(&first) == Some(&n)
                {
                    cs.by_episode.insert(first as u64, i);
                }
            }
            at += n;
        }
        if at != cs.episode_index.len() {
            return None;
        }
        Some(cs)
    }

    /// The row group holding exactly `e`'s rows, all of them.
    fn row_group_of(&self, e: &EpisodeMeta) -> Option<usize> {
        let rg = *self.by_episode.get(&e.episode_index)?;
        (self.file.meta.row_group(rg).num_rows() as u64 == e.length).then_some(rg)
    }

    fn span(&self, rg: usize) -> std::ops::Range<usize> {
        let a = self.starts[rg];
        a..a + self.file.meta.row_group(rg).num_rows() as usize
    }

    fn rows(&self, rg: usize) -> CopiedRows<'_> {
        let r = self.span(rg);
        CopiedRows {
            src: &self.file,
            row_group: rg,
            timestamp: &self.timestamp[r.clone()],
            frame_index: &self.frame_index[r.clone()],
            episode_index: &self.episode_index[r.clone()],
            index: &self.index[r.clone()],
            task_index: &self.task_index[r],
        }
    }

    /// `frames` with the tasks of row group `rg`'s frames (texts from `tasks`, the source's table),
    /// as `load::read_data_file` gives them.
    fn tasks_of(&self, rg: usize, tasks: &[String], mut frames: EpisodeFrames) -> EpisodeFrames {
        for &t in &self.task_index[self.span(rg)] {
            let t = tasks.get(t.max(0) as usize).cloned().unwrap_or_default();
            let local = match frames.tasks.iter().position(|x| *x == t) {
                Some(i) => i,
                None => {
                    frames.tasks.push(t);
                    frames.tasks.len() - 1
                }
            };
            frames.task_of_frame.push(local as u32);
        }
        frames
    }
}

/// The statistics of `e`'s value features (every numeric data feature of `info` but the five
/// defaults) as the source's episodes table holds them; `None` when one is missing or does not
/// count the episode's frames (its rows are then decoded and the statistics computed).
fn carried_stats(info: &Info, e: &EpisodeMeta) -> Option<Vec<(String, FeatureStats)>> {
    info.features
        .value_keys()
        .into_iter()
        .filter(|k| info.features.get(k).is_some_and(|f| f.has_stats()))
        .map(|k| {
            let s = e
                .stats
                .iter()
                .find(|(sk, _)| *sk == k)
                .map(|(_, s)| s.clone())
                .filter(|s| s.count == e.length && !s.image)?;
            Some((k, s))
        })
        .collect()
}

/// Where `dataset trim` cuts an episode, in frames of the episode (half-open `start..end`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct TrimCut {
    pub episode: u64,
    pub length: u64,
    pub start: u64,
    pub end: u64,
}

impl TrimCut {
    /// "episode 3: cut 1.20 s of 8.00 s at the head and 0.50 s at the tail, keeps frames 60..375".
    pub fn describe(&self, fps: f64) -> String {
        let s = |f: u64| f as f64 / fps;
        format!(
            "episode {}: cut {:.2} s at the head and {:.2} s at the tail of {:.2} s, keeps frames {}..{} ({:.2} s)",
            self.episode,
            s(self.start),
            s(self.length - self.end),
            s(self.length),
            self.start,
            self.end,
            s(self.end - self.start)
        )
    }
}

/// Motion shorter than this is not the start of a task: a servo settling after power-up, a bump.
pub const MIN_MOTION_S: f64 = 0.2;

/// The idle head and tail of an episode: the frames before the first and after the last sustained
/// motion (any dimension of `key`, the state, moving at `idle_speed` or faster for at least
/// `MIN_MOTION_S`), widened by `margin_s` on each side so that the start of a motion is never clipped.
/// `None` when the episode never moves that long.
pub fn idle_cut(
    rows: &EpisodeFrames,
    key: &str,
    fps: f64,
    idle_speed: f64,
    margin_s: f64,
) -> Option<(u64, u64)> {
    let (_, w, v) = rows.columns.iter().find(|(k, _, _)| k == key)?;
    let x = v.as_f64();
    let n = rows.len();
    let w = *w;
    if n < 2 || w == 0 || x.len() != n * w {
        return None;
    }
    // Step i moves frame i to i + 1.
    let moving: Vec<bool> = (0..n - 1)
        .map(|i| (0..w).any(|d| ((x[(i + 1) * w + d] - x[i * w + d]) * fps).abs() >= idle_speed))
        .collect();
    let min_run = ((MIN_MOTION_S * fps).round() as usize).max(1);
    let mut runs = Vec::new();
    let mut i = 0;
    while i < moving.len() {
        if moving[i] {
            let a = i;
            while i < moving.len() && moving[i] {
                i += 1;
            }
            if i - a >= min_run {
                runs.push((a, i));
            }
        } else {
            i += 1;
        }
    }
    let first = runs.first()?.0;
    let last = runs.last()?.1; // the frame the last moving step ends on
    let margin = (margin_s * fps).round() as usize;
    Some((
        first.saturating_sub(margin) as u64,
        (last + 1 + margin).min(n) as u64,
    ))
}

/// How to trim one episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Trim {
    /// Keep `start_s..end_s` (seconds from the episode's start; `None`: from the start / to the end).
    Times {
        start_s: Option<f64>,
        end_s: Option<f64>,
    },
    /// Cut the idle head and tail (the state slower than `idle_speed` everywhere), keeping `margin_s`.
    Auto { idle_speed: f64, margin_s: f64 },
}

/// Where `trim` would cut `episode` of the dataset in `dir` (the preview; nothing is changed).
pub fn trim_preview(dir: &Path, episode: u64, how: Trim) -> Result<TrimCut, DatasetError> {
    let src = Source::load(dir)?;
    trim_cut(&src, episode, how)
}

fn trim_cut(src: &Source, episode: u64, how: Trim) -> Result<TrimCut, DatasetError> {
    let total = src.eps.len() as u64;
    let e = src
        .eps
        .get(episode as usize)
        .ok_or_else(|| DatasetError::NoSuchEpisode {
            dir: src.dir.clone(),
            episode,
            total,
        })?;
    let fps = src.info.fps as f64;
    let (start, end) = match how {
        Trim::Times { start_s, end_s } => {
            let len_s = e.length as f64 / fps;
            let frame = |s: f64, what: &str| -> Result<u64, DatasetError> {
                if !s.is_finite() || s < 0.0 || s > len_s + 0.5 / fps {
                    return Err(DatasetError::invalid(
                        &src.dir,
                        format!(
                            "--{what} {s} is not a time in episode {episode}, which is {len_s:.2} s long"
                        ),
                        "give seconds from the episode's start, e.g. --start 1.5",
                    ));
                }
                Ok(((s * fps).round() as u64).min(e.length))
            };
            let a = start_s.map(|s| frame(s, "start")).transpose()?.unwrap_or(0);
            let b = end_s
                .map(|s| frame(s, "end"))
                .transpose()?
                .unwrap_or(e.length);
            if a >= b {
                return Err(DatasetError::invalid(
                    &src.dir,
                    format!(
                        "episode {episode} is {:.2} s long; keeping {:.2} s..{:.2} s leaves no frame",
                        e.length as f64 / fps,
                        a as f64 / fps,
                        b as f64 / fps
                    ),
                    "pick a --start before the --end, both within the episode",
                ));
            }
            (a, b)
        }
        Trim::Auto {
            idle_speed,
            margin_s,
        } => {
            let path = src.dir.join(src.info.data_file(e.data_chunk, e.data_file));
            let data = read_data_file(&path, &src.info, &src.tasks)?;
            let rows = data
                .iter()
                .find(|(i, _)| *i == episode)
                .map(|(_, d)| d)
                .ok_or_else(|| {
                    DatasetError::invalid(
                        &path,
                        format!("episode {episode} has no rows in its data file"),
                        "run `untether dataset check`",
                    )
                })?;
            let key = state_key(&src.info).ok_or_else(|| {
                DatasetError::invalid(
                    &src.dir,
                    "the dataset has no observation.state to measure stillness on",
                    "trim with --start/--end instead",
                )
            })?;
            idle_cut(rows, &key, fps, idle_speed, margin_s).ok_or_else(|| {
                DatasetError::invalid(
                    &src.dir,
                    format!(
                        "episode {episode} never moves faster than {idle_speed} per second: it is idle from start to end"
                    ),
                    "delete it instead, or trim with --start/--end",
                )
            })?
        }
    };
    Ok(TrimCut {
        episode,
        length: e.length,
        start,
        end,
    })
}

/// The state feature stillness is measured on: `observation.state`, else the first signal whose key
/// ends in `.state`.
fn state_key(info: &Info) -> Option<String> {
    if info.features.get("observation.state").is_some() {
        return Some("observation.state".into());
    }
    info.features
        .value_keys()
        .into_iter()
        .find(|k| k.ends_with(".state"))
}

/// Trim one episode (`how`), keeping every other episode as it is.
pub fn trim_episode(
    dir: &Path,
    episode: u64,
    how: Trim,
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<(TrimCut, EditReport), DatasetError> {
    let (dir, lock) = open_source(dir, out.is_some())?;
    let src = Source::load(&dir)?;
    let c = trim_cut(&src, episode, how)?;
    let plan = Plan {
        takes: (0..src.eps.len() as u64)
            .map(|e| Take {
                frames: (e == episode).then_some((c.start, c.end)),
                ..Take::whole(e)
            })
            .collect(),
        ..Plan::default()
    };
    let r = apply_locked(std::slice::from_ref(&src), &plan, out, opts, progress)?;
    Ok((c, noted(&lock, r)))
}

/// Which episodes get a new task text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TaskEdit {
    /// Every frame of these episodes (all, when `None`) gets `text`.
    Set {
        text: String,
        episodes: Option<Vec<u64>>,
    },
    /// The task `old` becomes `new` wherever it appears.
    Replace { old: String, new: String },
}

/// Change task texts; frames and videos are kept as they are (video files are linked).
pub fn edit_tasks(
    dir: &Path,
    edit: &TaskEdit,
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<EditReport, DatasetError> {
    let (dir, lock) = open_source(dir, out.is_some())?;
    let dir = dir.as_path();
    let src = Source::load(dir)?;
    let n = src.eps.len() as u64;
    let plan = match edit {
        TaskEdit::Set { text, episodes } => {
            if let Some(&bad) = episodes.iter().flatten().find(|&&e| e >= n) {
                return Err(DatasetError::NoSuchEpisode {
                    dir: dir.to_path_buf(),
                    episode: bad,
                    total: n,
                });
            }
            Plan {
                takes: (0..n)
                    .map(|e| Take {
                        task: episodes
                            .as_ref()
                            .is_none_or(|l| l.contains(&e))
                            .then(|| text.clone()),
                        ..Take::whole(e)
                    })
                    .collect(),
                ..Plan::default()
            }
        }
        TaskEdit::Replace { old, new } => Plan {
            takes: (0..n).map(Take::whole).collect(),
            rename_tasks: vec![(old.clone(), new.clone())],
            ..Plan::default()
        },
    };
    let r = apply_locked(std::slice::from_ref(&src), &plan, out, opts, progress)?;
    Ok(noted(&lock, r))
}

/// Remove features (a camera or a signal) from every episode.
pub fn remove_features(
    dir: &Path,
    keys: &[String],
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<EditReport, DatasetError> {
    let (dir, lock) = open_source(dir, out.is_some())?;
    let src = Source::load(&dir)?;
    let plan = Plan {
        takes: (0..src.eps.len() as u64).map(Take::whole).collect(),
        drop_features: keys.to_vec(),
        ..Plan::default()
    };
    let r = apply_locked(std::slice::from_ref(&src), &plan, out, opts, progress)?;
    Ok(noted(&lock, r))
}

/// Split the dataset into parts (name, episodes), each written to `out_root/name` once it is complete;
/// the original is never touched. Every name and episode is checked before the first part is built.
pub fn split(
    dir: &Path,
    parts: &[(String, Vec<u64>)],
    out_root: &Path,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<Vec<EditReport>, DatasetError> {
    let (dir, lock) = open_source(dir, true)?;
    let dir = dir.as_path();
    let out_root = &canonical_dir(out_root)?;
    let src = Source::load(dir)?;
    let n = src.eps.len() as u64;
    let mut seen: HashMap<u64, &str> = HashMap::new();
    for (name, eps) in parts {
        if name.is_empty() || name.contains(['/', '\\']) || name == "." || name == ".." {
            return Err(DatasetError::invalid(
                dir,
                format!("{name:?} cannot be a part's folder name"),
                "name each part with a plain folder name, e.g. train=0,1,2",
            ));
        }
        for &e in eps {
            if e >= n {
                return Err(DatasetError::NoSuchEpisode {
                    dir: dir.to_path_buf(),
                    episode: e,
                    total: n,
                });
            }
            if let Some(other) = seen.insert(e, name) {
                if other != name {
                    return Err(DatasetError::invalid(
                        dir,
                        format!("episode {e} is in both {other:?} and {name:?}"),
                        "put each episode in one part",
                    ));
                }
            }
        }
        refuse_nonempty_out(&out_root.join(name))?;
    }
    let mut reports = Vec::new();
    let k = parts.len().max(1) as f64;
    for (i, (name, eps)) in parts.iter().enumerate() {
        let mut eps = eps.clone();
        eps.sort_unstable();
        eps.dedup();
        let plan = Plan {
            takes: eps.into_iter().map(Take::whole).collect(),
            ..Plan::default()
        };
        let mut sub = |p: f64| progress((i as f64 + p) / k);
        reports.push(apply_locked(
            std::slice::from_ref(&src),
            &plan,
            Some(&out_root.join(name)),
            opts,
            &mut sub,
        )?);
    }
    if let Some(first) = reports.first_mut() {
        *first = noted(&lock, std::mem::take(first));
    }
    Ok(reports)
}

/// What `repair_dataset` found: the episodes it keeps (a verified prefix) and why each dropped one was
/// dropped.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RepairFinding {
    pub episodes: u64,
    pub keep: u64,
    /// (episode, why), for the first bad episode and every one after it.
    pub dropped: Vec<(u64, String)>,
    /// What untether's own crash repair did first (a journal rolled forward, temp files removed).
    pub rolled: Vec<String>,
    /// What was salvaged of a dataset another writer never finalized (data files without a footer,
    /// episodes metadata rebuilt from the data and the videos).
    pub salvaged: Vec<String>,
}

/// A crashed dataset's readable twin beside it (`.DIR.untether-salvage`), removed when dropped.
struct Shadow(PathBuf);

impl Drop for Shadow {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The source of a dataset another writer never finalized — lerobot 0.6.1 keeps the data file's
/// parquet writer open across episodes and buffers the episodes metadata, so a crash leaves data files
/// without a footer and no episodes metadata: the data files salvaged (`salvage::footerless`) into a
/// twin beside the dataset (the rest linked), and the episodes rebuilt from the data rows and the video
/// files (each camera's files hold the episodes end to end, in order) when their metadata does not
/// read. `None` when the dataset needs neither.
fn salvage_source(dir: &Path) -> Result<Option<(Source, Shadow, Vec<String>)>, DatasetError> {
    use crate::dataset::layout::{chunk_file_of, parquet_files};
    use crate::dataset::salvage;
    let info = Info::load(dir)?;
    let lay = Layout::new(dir);
    let data_files = parquet_files(&lay.data_dir());
    let eps = read_episodes(dir, &info).and_then(|e| {
        if e.is_empty() && !data_files.is_empty() {
            Err(DatasetError::invalid(
                &lay.episodes_dir(),
                "is missing (lerobot writes it when recording ends)",
                "",
            ))
        } else {
            Ok(e)
        }
    });
    if eps.is_ok() && !data_files.iter().any(|p| salvage::is_footerless(p)) {
        return Ok(None);
    }
    let tasks = tasks_in_order(dir)?;
    let shadow = Shadow(sibling(dir, swap::SALVAGE_TAG));
    let sh = shadow.0.clone();
    if sh.exists() {
        std::fs::remove_dir_all(&sh).map_err(|e| DatasetError::io("remove", &sh, e))?;
    }
    let io = |what: &'static str, p: &Path| {
        let p = p.to_path_buf();
        move |e| DatasetError::io(what, &p, e)
    };
    std::fs::create_dir_all(sh.join("meta")).map_err(io("create folder", &sh))?;
    let videos = lay.videos_dir();
    if videos.exists() {
        let abs = std::fs::canonicalize(&videos).map_err(io("find", &videos))?;
        std::os::unix::fs::symlink(&abs, sh.join("videos")).map_err(io("link", &sh))?;
    }
    let schema = crate::dataset::encode::data_schema(&info, &lay.info_json())?;
    let mut notes = Vec::new();
    for f in &data_files {
        let rel = f.strip_prefix(dir).unwrap_or(f);
        let target = sh.join(rel);
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).map_err(io("create folder", parent))?;
        }
        if !salvage::is_footerless(f) {
            if std::fs::hard_link(f, &target).is_err() {
                std::fs::copy(f, &target).map_err(io("copy", f))?;
            }
            continue;
        }
        match salvage::footerless(f, &schema, &target) {
            Ok(s) => notes.push(format!(
                "{}: no footer (its writer never closed it): {} row group(s), {} rows salvaged{}",
                rel.display(),
                s.row_groups,
                s.rows,
                if s.dropped_bytes > 0 {
                    format!(
                        "; {} bytes of a half-written row group after them left out",
                        s.dropped_bytes
                    )
                } else {
                    String::new()
                }
            )),
            Err(why) => notes.push(format!(
                "{}: no footer, and nothing could be salvaged: {why}",
                rel.display()
            )),
        }
    }
    let eps = match eps {
        Ok(eps) => eps,
        Err(e) => {
            let why = match &e {
                DatasetError::Invalid { problem, .. } => problem.clone(),
                other => other.to_string(),
            };
            notes.push(format!(
                "meta/episodes {why}: rebuilt from the data rows and the video files"
            ));
            let mut eps: Vec<EpisodeMeta> = Vec::new();
            let mut next = 0u64;
            'files: for f in parquet_files(&Layout::new(&sh).data_dir()) {
                let (chunk, file) = chunk_file_of(&f);
                let rows = match read_data_file(&f, &info, &tasks) {
                    Ok(r) => r,
                    Err(e) => {
                        notes.push(format!(
                            "{} does not read ({e}): the episodes from it on are left out",
                            f.display()
                        ));
                        break;
                    }
                };
                for (ep, d) in rows {
                    if ep != eps.len() as u64 {
                        notes.push(format!(
                            "episode {ep} comes where episode {} should: the episodes from there on are left out",
                            eps.len()
                        ));
                        break 'files;
                    }
                    let n = d.len() as u64;
                    eps.push(EpisodeMeta {
                        episode_index: ep,
                        tasks: d.tasks,
                        length: n,
                        data_chunk: chunk,
                        data_file: file,
                        dataset_from_index: next,
                        dataset_to_index: next + n,
                        videos: Vec::new(),
                        stats: Vec::new(),
                        meta_chunk: 0,
                        meta_file: 0,
                    });
                    next += n;
                }
            }
            let fps = info.fps.max(1) as f64;
            for key in info.features.video_keys() {
                let files =
                    crate::dataset::layout::chunk_files(&sh.join("videos").join(&key), "mp4");
                let (mut fi, mut used) = (0usize, 0u64);
                let mut frames: HashMap<usize, Option<u64>> = HashMap::new();
                let mut keep = eps.len();
                for (i, e) in eps.iter_mut().enumerate() {
                    let placed = loop {
                        let Some(f) = files.get(fi) else { break None };
                        let Some(n) = *frames
                            .entry(fi)
                            .or_insert_with(|| probe(f).ok().map(|p| p.frames()))
                        else {
                            break None;
                        };
                        if used + e.length <= n {
                            break Some((f, used));
                        }
                        if used == n {
                            fi += 1;
                            used = 0;
                            continue;
                        }
                        break None;
                    };
                    let Some((f, from)) = placed else {
                        keep = i;
                        break;
                    };
                    let (chunk, file) = chunk_file_of(f);
                    e.videos.push(VideoLoc {
                        key: key.clone(),
                        chunk,
                        file,
                        from_timestamp: from as f64 / fps,
                        to_timestamp: (from + e.length) as f64 / fps,
                    });
                    used += e.length;
                }
                if keep < eps.len() {
                    notes.push(format!(
                        "{key}: the video files hold the frames of episodes 0..{keep} only; the rest are left out"
                    ));
                    eps.truncate(keep);
                }
            }
            eps
        }
    };
    let src = Source {
        dir: sh,
        home: dir.to_path_buf(),
        info,
        tasks,
        eps,
    };
    Ok(Some((src, shadow, notes)))
}

/// A data file's rows per episode, or why it does not read.
type RowCounts = Result<HashMap<u64, u64>, String>;

/// Why episode `e` of `src` cannot be trusted, if it cannot: its rows missing or not `length` of them,
/// a video file that does not open, or its frames beyond the file's end.
fn episode_fault(
    src: &Source,
    e: &EpisodeMeta,
    data: &mut HashMap<(u64, u64), RowCounts>,
    videos: &mut HashMap<PathBuf, Result<u64, String>>,
) -> Option<String> {
    let info = &src.info;
    let rel = info.data_file(e.data_chunk, e.data_file);
    let rows = data.entry((e.data_chunk, e.data_file)).or_insert_with(|| {
        read_data_file(&src.dir.join(&rel), info, &src.tasks)
            .map(|v| v.into_iter().map(|(i, d)| (i, d.len() as u64)).collect())
            .map_err(|e| e.to_string())
    });
    match rows {
        Err(why) => return Some(format!("its data file does not read: {why}")),
        Ok(m) => match m.get(&e.episode_index) {
            None => return Some(format!("{} has no rows of it", rel)),
            Some(&n) if n != e.length => {
                return Some(format!("{} has {n} of its {} rows", rel, e.length))
            }
            _ => {}
        },
    }
    let fps = info.fps as f64;
    for key in info.features.video_keys() {
        let Some(l) = e.video(&key) else {
            return Some(format!("no location for {key}"));
        };
        let rel = info.video_file(&key, l.chunk, l.file);
        let path = src.dir.join(&rel);
        let frames = videos
            .entry(path.clone())
            .or_insert_with(|| probe(&path).map(|p| p.frames()).map_err(|e| e.to_string()));
        let to = (l.to_timestamp * fps).round() as u64;
        let from = (l.from_timestamp * fps).round() as u64;
        match frames {
            Err(why) => return Some(format!("{} does not open: {why}", rel)),
            Ok(n) if to > *n => {
                return Some(format!(
                    "its {key} frames {from}..{to} run past the end of {} ({n} frames)",
                    rel
                ))
            }
            Ok(_) if to.saturating_sub(from) != e.length => {
                return Some(format!(
                    "its {key} run holds {} frames, not its {}",
                    to.saturating_sub(from),
                    e.length
                ))
            }
            _ => {}
        }
    }
    None
}

/// Repair a dataset another writer left broken (a crash mid-episode: rows or video frames missing, a
/// video file that does not open, totals and statistics that disagree): keep the longest prefix of
/// episodes whose rows and frames are all there, rebuilt as a consistent dataset (totals, stats, task
/// list); the report names every dropped episode and why. `dry_run` only finds. Datasets whose
/// info.json, tasks or episodes metadata do not read are refused with the reason.
pub fn repair_dataset(
    dir: &Path,
    out: Option<&Path>,
    dry_run: bool,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<(RepairFinding, Option<EditReport>), DatasetError> {
    let (dir, lock) = open_source(dir, dry_run || out.is_some())?;
    let dir = dir.as_path();
    let mut rolled: Vec<String> = lock.recovered.iter().cloned().collect();
    if !dry_run {
        rolled.extend(repair::repair(dir)?.actions);
    }
    let (src, _shadow, salvaged) = match salvage_source(dir)? {
        Some((src, shadow, notes)) => (src, Some(shadow), notes),
        None => (Source::load(dir)?, None, Vec::new()),
    };
    let mut data = HashMap::new();
    let mut videos = HashMap::new();
    let mut dropped = Vec::new();
    let mut keep = src.eps.len() as u64;
    for e in &src.eps {
        if let Some(why) = episode_fault(&src, e, &mut data, &mut videos) {
            keep = e.episode_index;
            dropped.push((e.episode_index, why));
            break;
        }
    }
    for e in src.eps.iter().skip(keep as usize + 1) {
        let why = episode_fault(&src, e, &mut data, &mut videos)
            .unwrap_or_else(|| "it follows a dropped episode (the prefix ends there)".into());
        dropped.push((e.episode_index, why));
    }
    let finding = RepairFinding {
        episodes: src.eps.len() as u64,
        keep,
        dropped,
        rolled,
        salvaged,
    };
    if keep == 0 {
        let why = finding
            .dropped
            .first()
            .map(|d| format!("episode 0: {}", d.1))
            .unwrap_or_else(|| format!("no episode was found ({})", finding.salvaged.join("; ")));
        return Err(DatasetError::invalid(
            dir,
            format!("not one episode is whole: {why}"),
            "nothing can be kept; the folder holds no usable recording",
        ));
    }
    // A whole dataset is rebuilt only when check finds something to repair.
    let salvaging = _shadow.is_some();
    let clean = !salvaging
        && keep == src.eps.len() as u64
        && check::check(dir, CheckOptions::default()).is_clean();
    if dry_run || clean {
        return Ok((finding, None));
    }
    let plan = Plan {
        takes: (0..keep).map(Take::whole).collect(),
        // Salvaged episodes have no statistics of their own: all recomputed, the cameras' from frames.
        restat_videos: salvaging,
        ..Plan::default()
    };
    // A salvaged twin's rebuild replaces (or sits beside) the crashed dataset: `src.home`.
    let r = apply_locked(std::slice::from_ref(&src), &plan, out, opts, progress)?;
    Ok((finding, Some(r)))
}

/// One feature whose pooled statistics `recompute_stats` changed: the largest relative change of its
/// mean, std, min or max.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StatChange {
    pub feature: String,
    pub stat: String,
    pub before: f64,
    pub after: f64,
}

/// Recompute every statistic from the data and the decoded frames (per episode, then pooled), frames
/// and videos kept as they are (linked). Returns the report and the pooled statistics that moved by
/// more than 1e-4 (relative) or were missing.
pub fn recompute_stats(
    dir: &Path,
    out: Option<&Path>,
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<(EditReport, Vec<StatChange>), DatasetError> {
    let (dir, lock) = open_source(dir, out.is_some())?;
    let dir = dir.as_path();
    let src = Source::load(dir)?;
    let read = |d: &Path| -> serde_json::Value {
        std::fs::read(Layout::new(d).stats())
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or(serde_json::Value::Null)
    };
    let before = read(dir);
    let plan = Plan {
        takes: (0..src.eps.len() as u64).map(Take::whole).collect(),
        restat_videos: true,
        ..Plan::default()
    };
    let r = apply_locked(std::slice::from_ref(&src), &plan, out, opts, progress)?;
    let r = noted(&lock, r);
    let after = read(&r.dir);
    let mut changes = Vec::new();
    let nums = |v: &serde_json::Value| -> Vec<f64> {
        fn flat(v: &serde_json::Value, out: &mut Vec<f64>) {
            match v {
                serde_json::Value::Array(a) => a.iter().for_each(|x| flat(x, out)),
                serde_json::Value::Number(n) => out.extend(n.as_f64()),
                _ => {}
            }
        }
        let mut out = Vec::new();
        flat(v, &mut out);
        out
    };
    if let Some(feats) = after.as_object() {
        for (k, a) in feats {
            for stat in ["mean", "std", "min", "max"] {
                let x = nums(&a[stat]);
                let y = nums(&before[k][stat]);
                let worst = if x.len() != y.len() {
                    Some((f64::NAN, x.first().copied().unwrap_or(f64::NAN)))
                } else {
                    x.iter()
                        .zip(&y)
                        .filter(|(p, q)| (*p - *q).abs() > 1e-4 * q.abs().max(1e-3))
                        .max_by(|(p, q), (u, v)| (*p - *q).abs().total_cmp(&(*u - *v).abs()))
                        .map(|(p, q)| (*q, *p))
                };
                if let Some((b, a)) = worst {
                    changes.push(StatChange {
                        feature: k.clone(),
                        stat: stat.into(),
                        before: b,
                        after: a,
                    });
                }
            }
        }
    }
    Ok((r, changes))
}

/// What keeps `other` from being merged into `first`: fps, robot type, features (present, dtype,
/// shape, names), the video features' format (as info.json says and as the first file is). Empty:
/// they merge.
fn merge_differences(first: &Source, other: &Source) -> Result<Vec<String>, DatasetError> {
    let (a, b) = (&first.info, &other.info);
    let (na, nb) = (first.dir.display(), other.dir.display());
    let mut d = Vec::new();
    if a.fps != b.fps {
        d.push(format!("fps: {} in {na}, {} in {nb}", a.fps, b.fps));
    }
    if a.robot_type != b.robot_type {
        d.push(format!(
            "robot_type: {:?} in {na}, {:?} in {nb}",
            a.robot_type, b.robot_type
        ));
    }
    let (ka, kb) = (a.features.keys(), b.features.keys());
    for k in ka.iter().filter(|k| !kb.contains(k)) {
        d.push(format!("feature {k:?} is in {na} but not in {nb}"));
    }
    for k in kb.iter().filter(|k| !ka.contains(k)) {
        d.push(format!("feature {k:?} is in {nb} but not in {na}"));
    }
    for k in ka.iter().filter(|k| kb.contains(k)) {
        let (Some(fa), Some(fb)) = (a.features.get(k), b.features.get(k)) else {
            continue;
        };
        if fa.dtype != fb.dtype {
            d.push(format!(
                "{k}: dtype {} in {na}, {} in {nb}",
                fa.dtype, fb.dtype
            ));
        }
        if fa.shape != fb.shape {
            d.push(format!(
                "{k}: shape {:?} in {na}, {:?} in {nb}",
                fa.shape, fb.shape
            ));
        }
        if fa.names != fb.names {
            d.push(format!(
                "{k}: names {} in {na}, {} in {nb}",
                fa.names, fb.names
            ));
        }
        if fa.is_video() && fb.is_video() {
            for field in [
                "video.codec",
                "video.pix_fmt",
                "video.height",
                "video.width",
            ] {
                let va = fa.info.as_ref().and_then(|i| i.get(field));
                let vb = fb.info.as_ref().and_then(|i| i.get(field));
                if va != vb {
                    d.push(format!(
                        "{k}: {field} {} in {na}, {} in {nb} (info.json)",
                        va.map(|v| v.to_string()).unwrap_or("missing".into()),
                        vb.map(|v| v.to_string()).unwrap_or("missing".into())
                    ));
                }
            }
            let file = |s: &Source| -> Result<Option<(String, String, u64, u64)>, DatasetError> {
                let Some(l) = s.eps.first().and_then(|e| e.video(k)) else {
                    return Ok(None);
                };
                stream_format(&s.dir.join(s.info.video_file(k, l.chunk, l.file))).map(Some)
            };
            if let (Some(x), Some(y)) = (file(first)?, file(other)?) {
                if x != y {
                    d.push(format!(
                        "{k}: the video files are {} {} {}x{} in {na}, {} {} {}x{} in {nb}",
                        x.0, x.1, x.2, x.3, y.0, y.1, y.2, y.3
                    ));
                }
            }
        }
    }
    Ok(d)
}

/// Merge `sources` (in order) into a new dataset at `out`: every episode of each, renumbered, tasks
/// unified by text, statistics re-pooled, video files copied as they are. The sources must agree on
/// fps, robot type and features (names, shapes, dtypes, video formats); the error lists every
/// difference. The sources are locked and never changed.
pub fn merge(
    out: &Path,
    sources: &[PathBuf],
    opts: EditOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<EditReport, DatasetError> {
    if sources.len() < 2 {
        return Err(DatasetError::invalid(
            out,
            "merge needs at least two source datasets",
            "name the datasets to merge after the output folder",
        ));
    }
    let out = &canonical_dir(out)?;
    let mut seen = Vec::new();
    for s in sources {
        let c = canonical_dir(s)?;
        if seen.contains(&c) {
            return Err(DatasetError::invalid(
                s,
                "this dataset is named twice",
                "name each source once",
            ));
        }
        seen.push(c);
    }
    if seen.contains(out) {
        return Err(DatasetError::invalid(
            out,
            "the output folder is one of the sources",
            "merge into a new folder",
        ));
    }
    refuse_nonempty_out(out)?;
    let locks = seen
        .iter()
        .map(|s| repair::lock_to_read(s))
        .collect::<Result<Vec<_>, _>>()?;
    let srcs = seen
        .iter()
        .map(|s| Source::load(s))
        .collect::<Result<Vec<_>, _>>()?;
    let mut diffs = Vec::new();
    for other in &srcs[1..] {
        diffs.extend(merge_differences(&srcs[0], other)?);
    }
    if !diffs.is_empty() {
        return Err(DatasetError::invalid(
            &srcs[0].dir,
            format!(
                "the datasets cannot be merged: {} difference(s): {}",
                diffs.len(),
                diffs.join("; ")
            ),
            "merge datasets recorded with the same robot, fps, features and video settings (`untether dataset remove-feature` drops an extra camera)",
        ));
    }
    let plan = Plan {
        takes: srcs
            .iter()
            .enumerate()
            .flat_map(|(si, s)| {
                (0..s.eps.len() as u64).map(move |e| Take {
                    source: si,
                    ..Take::whole(e)
                })
            })
            .collect(),
        ..Plan::default()
    };
    let mut r = apply_locked(&srcs, &plan, Some(out), opts, progress)?;
    r.deleted.clear();
    for l in locks.iter().rev() {
        r = noted(l, r);
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_map_follows_the_renumbering_and_reads_as_runs() {
        let m = index_map(12, &[3, 10]);
        assert_eq!(m.len(), 10);
        assert_eq!(&m[..4], &[(0, 0), (1, 1), (2, 2), (4, 3)]);
        assert_eq!(m.last(), Some(&(11, 9)));
        assert_eq!(index_map_text(&m), "0-2 unchanged, 4-9 → 3-8, 11 → 9");
        assert_eq!(index_map_text(&index_map(3, &[0])), "1-2 → 0-1");
        assert_eq!(index_map_text(&index_map(3, &[2])), "0-1 unchanged");
    }

    fn rows(xs: &[f64]) -> EpisodeFrames {
        EpisodeFrames {
            columns: vec![(
                "observation.state".into(),
                2,
                Values::F32(xs.iter().flat_map(|&x| [x as f32, 0.0]).collect()),
            )],
            tasks: vec!["t".into()],
            task_of_frame: vec![0; xs.len()],
            images: Vec::new(),
        }
    }

    #[test]
    fn idle_cut_keeps_the_motion_and_the_margin() {
        // At 50 fps: 10 frames still, a 3-step twitch (a servo settling), still, 12 frames moving 0.1
        // per frame (5 units/s), 10 still.
        let mut xs = vec![0.0; 10];
        xs.extend([0.05, 0.1, 0.12]);
        xs.extend(std::iter::repeat_n(0.12, 7));
        for i in 1..=12 {
            xs.push(0.12 + 0.1 * i as f64);
        }
        let end = *xs.last().unwrap();
        xs.extend(std::iter::repeat_n(end, 10));
        assert_eq!(xs.len(), 42);
        let r = rows(&xs);
        let cut = |speed: f64, margin: f64| idle_cut(&r, "observation.state", 50.0, speed, margin);
        // The twitch (3 steps < 0.2 s) is not motion; the first real move is from frame 19 to 20, the
        // last from 30 to 31.
        assert_eq!(cut(0.05, 0.0), Some((19, 32)));
        // 0.1 s of margin = 5 frames each side, clipped at the ends.
        assert_eq!(cut(0.05, 0.1), Some((14, 37)));
        assert_eq!(cut(0.05, 1.0), Some((0, 42)));
        // Slower than the threshold everywhere: idle from start to end.
        assert_eq!(cut(10.0, 0.0), None);
        assert_eq!(idle_cut(&r, "no.such", 50.0, 0.05, 0.0), None);
    }

    #[test]
    fn edit_frames_slices_every_column_and_retitles() {
        let r = rows(&[0.0, 1.0, 2.0, 3.0]);
        let take = Take {
            source: 0,
            episode: 0,
            frames: Some((1, 3)),
            task: Some("new".into()),
        };
        let e = edit_frames(&r, &take, &Plan::default());
        assert_eq!(e.columns[0].2, Values::F32(vec![1.0, 0.0, 2.0, 0.0]));
        assert_eq!(
            (e.tasks, e.task_of_frame),
            (vec!["new".to_string()], vec![0, 0])
        );
        let plan = Plan {
            rename_tasks: vec![("t".into(), "u".into())],
            drop_features: vec!["observation.state".into()],
            ..Plan::default()
        };
        let e = edit_frames(&r, &Take::whole(0), &plan);
        assert!(e.columns.is_empty());
        assert_eq!(e.tasks, vec!["u".to_string()]);
        assert_eq!(e.len(), 4);
    }
}
