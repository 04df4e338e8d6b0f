//! Deleting episodes is a rewrite, never an edit in place: a complete new dataset is built beside the
//! original (renumbered episode_index / index / task_index, statistics recomputed and re-pooled, video
//! files that mix kept and dropped episodes re-encoded frame-exact, untouched files linked or copied),
//! and only when it is complete (and, with `DeleteOptions::verify`, passes `check`) does it replace the
//! original (or land at `--out`), all under the dataset lock. A failure at any point leaves the
//! original as it was. This is the one delete path: the CLI, the console's recorder and review use it.

use super::check::{self, CheckOptions, Severity};
use super::error::DatasetError;
use super::layout::{Layout, STATE_DIR};
use super::load::{read_data_file, read_episodes, tasks_in_order};
use super::meta::EpisodeFrames;
use super::meta::{EpisodeMeta, Info, VideoLoc};
use super::repair;
use super::sidecar::Sidecar;
use super::video::{copy_ranges, probe, reencode_frames, VideoConfig, SVT_MIN_SIDE};
use super::write::DatasetWriter;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// What a delete did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DeleteReport {
    /// Where the result is (the original folder, or `--out`).
    pub dir: PathBuf,
    pub deleted: Vec<u64>,
    pub episodes: u64,
    pub frames: u64,
    /// Video files that mixed kept and deleted episodes, cut by copying the kept packets (no decode,
    /// frames bit-identical).
    pub cut_files: u64,
    /// Video files re-encoded because a kept run did not start on a keyframe.
    pub reencoded_files: u64,
    /// Video files carried over unchanged.
    pub copied_files: u64,
    /// What the operator should know: a file re-encoded, and with which encoder and why.
    pub notes: Vec<String>,
}

/// How to delete.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeleteOptions {
    /// Run `check` (with videos) on the rebuilt dataset and refuse the swap unless it is clean.
    pub verify: bool,
}

/// Delete `episodes` from the dataset in `dir`, holding its lock throughout. With `out`, the result is
/// written there and `dir` is left untouched; without, `dir` is replaced once the new dataset is
/// complete. `progress` gets 0..1.
pub fn delete_episodes(
    dir: &Path,
    episodes: &[u64],
    out: Option<&Path>,
    opts: DeleteOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<DeleteReport, DatasetError> {
    let _lock = repair::lock(dir)?;
    delete_locked(dir, episodes, out, opts, progress)
}

/// `delete_episodes` for a caller that already holds the dataset's lock (the recorder).
pub fn delete_locked(
    dir: &Path,
    episodes: &[u64],
    out: Option<&Path>,
    opts: DeleteOptions,
    progress: &mut dyn FnMut(f64),
) -> Result<DeleteReport, DatasetError> {
    let info = Info::load(dir)?;
    let tasks = tasks_in_order(dir)?;
    let eps = read_episodes(dir, &info)?;
    let total = eps.len() as u64;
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
    if let Some(o) = out {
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
    }
    let final_dir = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| dir.to_path_buf());
    let build = sibling(&final_dir, "untether-delete-new");
    if build.exists() {
        std::fs::remove_dir_all(&build).map_err(|e| DatasetError::io("remove", &build, e))?;
    }
    let result = build_without(dir, &build, &info, &tasks, &eps, &deleted, progress);
    let (episodes_left, frames, counts) = match result {
        Ok(v) => v,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&build);
            return Err(e);
        }
    };
    let swapped = finish_build(dir, &build, &final_dir, &deleted, out.is_none(), opts);
    if swapped.is_err() {
        let _ = std::fs::remove_dir_all(&build);
    }
    let _new_lock = swapped?;
    progress(1.0);
    Ok(DeleteReport {
        dir: final_dir,
        deleted,
        episodes: episodes_left,
        frames,
        cut_files: counts.cut,
        reencoded_files: counts.reencoded,
        copied_files: counts.copied,
        notes: counts.notes,
    })
}

/// Carry the notes over, verify if asked, and swap `build` into place. The rebuilt dataset is locked
/// before it replaces the original, so it is never unlocked while this delete runs.
fn finish_build(
    dir: &Path,
    build: &Path,
    final_dir: &Path,
    deleted: &[u64],
    replace: bool,
    opts: DeleteOptions,
) -> Result<repair::DatasetLock, DatasetError> {
    // The notes travel with their episodes.
    let mut sidecar = Sidecar::load(dir)?;
    sidecar.renumber_after_delete(deleted);
    sidecar.save(build)?;
    if opts.verify {
        let rep = check::check(build, CheckOptions::default());
        if !rep.is_clean() {
            let first = rep
                .problems
                .iter()
                .find(|p| p.severity == Severity::Error)
                .map(|p| p.to_string())
                .unwrap_or_default();
            return Err(DatasetError::invalid(
                dir,
                format!(
                    "the rewritten dataset failed the check ({} error(s), e.g. {first})",
                    rep.errors()
                ),
                "nothing was changed",
            ));
        }
    }
    let lock = repair::lock(build)?;
    swap_into_place(build, final_dir, replace)?;
    Ok(lock)
}

fn sibling(dir: &Path, tag: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dataset".into());
    dir.with_file_name(format!(".{name}.{tag}"))
}

fn swap_into_place(build: &Path, target: &Path, replace: bool) -> Result<(), DatasetError> {
    if !replace {
        if target.exists() {
            // An empty --out folder: replace it.
            std::fs::remove_dir(target).map_err(|e| DatasetError::io("replace", target, e))?;
        }
        return std::fs::rename(build, target)
            .map_err(|e| DatasetError::io("move into place", target, e));
    }
    let old = sibling(target, "untether-delete-old");
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(|e| DatasetError::io("remove", &old, e))?;
    }
    std::fs::rename(target, &old).map_err(|e| DatasetError::io("move aside", target, e))?;
    if let Err(e) = std::fs::rename(build, target) {
        // Put the original back: nothing is lost.
        let _ = std::fs::rename(&old, target);
        return Err(DatasetError::io("move into place", target, e));
    }
    std::fs::remove_dir_all(&old).map_err(|e| DatasetError::io("remove the old copy", &old, e))
}

/// One source video file of a rebuild: what to keep of it and where the segment goes.
struct FileJob<'a> {
    key: String,
    path: PathBuf,
    seg: PathBuf,
    /// Every episode of the file is kept: link or copy it as it is.
    untouched: bool,
    /// The kept episodes' frame ranges, in file order.
    ranges: Vec<(u64, u64)>,
    keep: Vec<&'a EpisodeMeta>,
    cfg: VideoConfig,
}

enum How {
    Untouched,
    Copied,
    /// Re-encoded, and what to tell the operator.
    Reencoded(String),
}

struct Cut {
    frames: u64,
    how: How,
}

/// Make `job`'s segment: the file as it is, its kept packets copied, or (only where a kept run starts
/// inside a GOP) its kept frames re-encoded with its own codec.
fn cut(job: &FileJob, fps: u32) -> Result<Cut, DatasetError> {
    let (path, seg) = (&job.path, &job.seg);
    if job.untouched {
        if std::fs::hard_link(path, seg).is_err() {
            std::fs::copy(path, seg).map_err(|e| DatasetError::io("copy", path, e))?;
        }
        return Ok(Cut {
            frames: probe(seg)?.frames(),
            how: How::Untouched,
        });
    }
    let want: u64 = job.keep.iter().map(|e| e.length).sum();
    let src_probe = probe(path)?;
    if let Some(frames) = copy_ranges(path, &src_probe, &job.ranges, seg)? {
        return Ok(Cut {
            frames,
            how: How::Copied,
        });
    }
    let cfg = job.cfg.for_source(&src_probe);
    reencode_frames(path, &job.ranges, seg, fps, &cfg)?;
    let got = probe(seg)?.frames();
    if got != want {
        return Err(DatasetError::Ffmpeg {
            what: format!("cutting {}", path.display()),
            detail: format!("kept {got} frames, expected {want}"),
        });
    }
    let why = if cfg.encoder() == "libaom-av1" {
        format!(
            " with libaom-av1: libsvtav1 needs frames of at least {SVT_MIN_SIDE} px, these are {}x{}",
            src_probe.width, src_probe.height
        )
    } else {
        format!(" with {}", cfg.encoder())
    };
    Ok(Cut {
        frames: got,
        how: How::Reencoded(format!(
            "{}: a kept episode does not start on a keyframe, so the file was re-encoded{why}",
            path.display()
        )),
    })
}

/// What happened to the video files of a rebuild.
#[derive(Debug, Clone, Default)]
struct FileCounts {
    cut: u64,
    reencoded: u64,
    copied: u64,
    notes: Vec<String>,
}

/// Write the kept episodes of `src` into `dst`: (episodes, frames, what happened to the video files).
fn build_without(
    src: &Path,
    dst: &Path,
    info: &Info,
    tasks: &[String],
    eps: &[EpisodeMeta],
    deleted: &[u64],
    progress: &mut dyn FnMut(f64),
) -> Result<(u64, u64, FileCounts), DatasetError> {
    let kept: Vec<&EpisodeMeta> = eps
        .iter()
        .filter(|e| !deleted.contains(&e.episode_index))
        .collect();
    let mut new_info = info.clone();
    new_info.set_totals(0, 0, 0);
    let mut w = DatasetWriter::create(dst, new_info, false)?;
    std::fs::create_dir_all(dst.join(STATE_DIR))
        .map_err(|e| DatasetError::io("create folder", dst, e))?;
    let fps = info.fps as f64;
    let staging = dst.join(STATE_DIR).join("delete");
    std::fs::create_dir_all(&staging)
        .map_err(|e| DatasetError::io("create folder", &staging, e))?;

    // Videos first, file by file: old episode index -> its new location per camera. The cuts (ffprobe,
    // the packet copy or a re-encode) run two at a time; the segments are then placed in order.
    let mut locs: HashMap<u64, Vec<VideoLoc>> = HashMap::new();
    let mut counts = FileCounts::default();
    let video_keys = info.features.video_keys();
    let mut jobs: Vec<FileJob> = Vec::new();
    for key in &video_keys {
        let cfg =
            VideoConfig::from_info_block(info.features.get(key).and_then(|f| f.info.as_ref()));
        let mut by_file: BTreeMap<(u64, u64), Vec<&EpisodeMeta>> = BTreeMap::new();
        for e in eps {
            let l = e.video(key).ok_or_else(|| {
                DatasetError::invalid(
                    &Layout::new(src).episodes_dir(),
                    format!("episode {} has no location for {key}", e.episode_index),
                    "run `untether dataset check`",
                )
            })?;
            by_file.entry((l.chunk, l.file)).or_default().push(e);
        }
        for ((chunk, file), mut in_file) in by_file {
            in_file.sort_by(|a, b| {
                let fa = a.video(key).map(|l| l.from_timestamp).unwrap_or(0.0);
                let fb = b.video(key).map(|l| l.from_timestamp).unwrap_or(0.0);
                fa.total_cmp(&fb)
            });
            let whole = in_file.len();
            let keep: Vec<&EpisodeMeta> = in_file
                .into_iter()
                .filter(|e| !deleted.contains(&e.episode_index))
                .collect();
            if keep.is_empty() {
                continue;
            }
            let start_of = |e: &EpisodeMeta| -> u64 {
                e.video(key)
                    .map(|l| (l.from_timestamp * fps).round() as u64)
                    .unwrap_or(0)
            };
            jobs.push(FileJob {
                key: key.clone(),
                path: src.join(info.video_file(key, chunk, file)),
                seg: staging.join(format!("{}-{chunk}-{file}.mp4", key.replace('/', "_"))),
                untouched: keep.len() == whole,
                ranges: keep
                    .iter()
                    .map(|e| (start_of(e), start_of(e) + e.length))
                    .collect(),
                keep,
                cfg: cfg.clone(),
            });
        }
    }
    let n_jobs = jobs.len().max(1);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<Cut, DatasetError>> = {
        let next = std::sync::atomic::AtomicUsize::new(0);
        let slots: Vec<std::sync::Mutex<Option<Result<Cut, DatasetError>>>> =
            jobs.iter().map(|_| std::sync::Mutex::new(None)).collect();
        std::thread::scope(|sc| {
            for _ in 0..2.min(jobs.len()) {
                sc.spawn(|| loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let r = cut(job, info.fps);
                    let failed = r.is_err();
                    *slots[i].lock().unwrap_or_else(|p| p.into_inner()) = Some(r);
                    done.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if failed {
                        // The others finish their file; no new one starts.
                        next.store(usize::MAX / 2, std::sync::atomic::Ordering::Relaxed);
                    }
                });
            }
            // Progress from this thread while the workers cut.
            loop {
                let d = done.load(std::sync::atomic::Ordering::Relaxed);
                progress(0.7 * d as f64 / n_jobs as f64);
                if d >= jobs.len()
                    || next.load(std::sync::atomic::Ordering::Relaxed) >= usize::MAX / 2
                {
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
    };
    for (k, (job, r)) in jobs.iter().zip(results).enumerate() {
        progress(0.7 + 0.1 * k as f64 / n_jobs as f64);
        let c = r?;
        let (ch, f, _) = w.add_video_segment(&job.key, &job.seg, c.frames, true)?;
        match c.how {
            How::Untouched => {
                counts.copied += 1;
                for e in &job.keep {
                    let l = e
                        .video(&job.key)
                        .cloned()
                        .unwrap_or_else(|| empty_loc(&job.key));
                    locs.entry(e.episode_index).or_default().push(VideoLoc {
                        chunk: ch,
                        file: f,
                        ..l
                    });
                }
                continue;
            }
            How::Copied => counts.cut += 1,
            How::Reencoded(note) => {
                counts.reencoded += 1;
                counts.notes.push(note);
            }
        }
        let mut offset = 0u64;
        for e in &job.keep {
            locs.entry(e.episode_index).or_default().push(VideoLoc {
                key: job.key.clone(),
                chunk: ch,
                file: f,
                from_timestamp: offset as f64 / fps,
                to_timestamp: (offset + e.length) as f64 / fps,
            });
            offset += e.length;
        }
    }

    // Then the frames, episode by episode in order, renumbered by the writer.
    let mut cache: Option<CachedFile> = None;
    for (n, e) in kept.iter().enumerate() {
        progress(0.8 + 0.2 * n as f64 / kept.len() as f64);
        let key = (e.data_chunk, e.data_file);
        if cache.as_ref().map(|c| c.0) != Some(key) {
            let path = src.join(info.data_file(e.data_chunk, e.data_file));
            cache = Some((key, read_data_file(&path, info, tasks)?));
        }
        let rows = cache
            .as_ref()
            .and_then(|c| c.1.iter().find(|(i, _)| *i == e.episode_index))
            .map(|(_, d)| d)
            .ok_or_else(|| {
                DatasetError::invalid(
                    &src.join(info.data_file(e.data_chunk, e.data_file)),
                    format!("episode {} has no rows in its data file", e.episode_index),
                    "run `untether dataset check`",
                )
            })?;
        if rows.len() as u64 != e.length {
            return Err(DatasetError::invalid(
                &src.join(info.data_file(e.data_chunk, e.data_file)),
                format!(
                    "episode {} has {} rows but length {}",
                    e.episode_index,
                    rows.len(),
                    e.length
                ),
                "run `untether dataset check`",
            ));
        }
        let visual: Vec<_> = e
            .stats
            .iter()
            .filter(|(k, _)| info.features.get(k).is_some_and(|f| f.is_visual()))
            .cloned()
            .collect();
        let mut v = locs.remove(&e.episode_index).unwrap_or_default();
        v.sort_by_key(|l| video_keys.iter().position(|k| *k == l.key));
        w.add_episode(rows, v, visual)?;
    }
    let written = w.finish()?;
    let _ = std::fs::remove_dir_all(&staging);
    let frames = written.last().map(|e| e.dataset_to_index).unwrap_or(0);
    Ok((written.len() as u64, frames, counts))
}

/// The frames of one source data file, keyed by (chunk, file).
type CachedFile = ((u64, u64), Vec<(u64, EpisodeFrames)>);

fn empty_loc(key: &str) -> VideoLoc {
    VideoLoc {
        key: key.to_string(),
        chunk: 0,
        file: 0,
        from_timestamp: 0.0,
        to_timestamp: 0.0,
    }
}
