//! The LeRobot v3.0 writer's placement: which data, episodes and video file an episode goes into
//! (many episodes per file under lerobot's size caps and chunk rules), and when a file is rewritten.
//! The bytes come from `encode`, the durable commit from `commit`.
//!
//! Two modes. *Durable* (the recorder): every episode is committed on its own — new versions of the
//! touched files are staged as `*.tmp` beside their targets (a data file is rewritten by copying its
//! existing row groups byte for byte and adding the new one), a journal listing the renames is written
//! atomically, then the renames run; `repair` rolls an interrupted commit forward. *Batch* (delete):
//! files are written straight into a fresh folder and closed at the end.

use super::commit::{
    commit_staged, move_or_copy, sync_path, tmp_path, write_file, write_synced, Staged,
};
use super::encode::{
    append_row_group, data_schema, episode_batch, episodes_batch, numeric_stats, parquet_bytes,
    stats_json, tasks_bytes, DataFileWriter, RowGroupSource,
};
use super::error::DatasetError;
use super::layout::{format_template, Layout, DEFAULT_FEATURES, EPISODES_PATH, INFO, STATS, TASKS};
use super::meta::{EpisodeFrames, EpisodeMeta, Info, VideoLoc};
use super::stats::FeatureStats;
use arrow_array::{ArrayRef, Float32Array, Int64Array};
use arrow_schema::SchemaRef;
use std::path::{Path, PathBuf};
use std::sync::Arc;

// ------------------------------------------------------------------------------------------ the writer

fn next_index(chunk: u64, file: u64, chunks_size: u64) -> (u64, u64) {
    if file + 1 >= chunks_size.max(1) {
        (chunk + 1, 0)
    } else {
        (chunk, file + 1)
    }
}

fn file_len(path: &Path) -> u64 {
    std::fs::metadata(path).map(|m| m.len()).unwrap_or(0)
}

/// The current file of one video feature.
#[derive(Debug, Clone)]
struct VideoTrack {
    key: String,
    /// `None` until the first segment of this writer (or of the dataset) lands.
    current: Option<(u64, u64)>,
    frames: u64,
    bytes: u64,
}

/// Writes episodes into a dataset folder.
pub struct DatasetWriter {
    root: PathBuf,
    pub info: Info,
    pub tasks: Vec<String>,
    pub episodes: Vec<EpisodeMeta>,
    schema: SchemaRef,
    durable: bool,
    data_current: Option<(u64, u64)>,
    data_bytes: u64,
    /// Batch mode: the data file being written.
    open: Option<DataFileWriter>,
    videos: Vec<VideoTrack>,
    staged: Vec<Staged>,
    tasks_dirty: bool,
    /// Where ffmpeg is (for concatenation).
    ffmpeg: String,
}

impl DatasetWriter {
    /// Start a dataset in `root` (which may hold only untether's state folder).
    pub fn create(root: &Path, info: Info, durable: bool) -> Result<DatasetWriter, DatasetError> {
        let schema = data_schema(&info, &Layout::new(root).info_json())?;
        let videos = info
            .features
            .video_keys()
            .into_iter()
            .map(|key| VideoTrack {
                key,
                current: None,
                frames: 0,
                bytes: 0,
            })
            .collect();
        std::fs::create_dir_all(root).map_err(|e| DatasetError::io("create folder", root, e))?;
        Ok(DatasetWriter {
            root: root.to_path_buf(),
            info,
            tasks: Vec::new(),
            episodes: Vec::new(),
            schema,
            durable,
            data_current: None,
            data_bytes: 0,
            open: None,
            videos,
            staged: Vec::new(),
            tasks_dirty: true,
            ffmpeg: super::video::ffmpeg_bin(),
        })
    }

    /// Continue an existing dataset (durable mode): new episodes go into its last files while they are
    /// under the size caps.
    pub fn open(root: &Path) -> Result<DatasetWriter, DatasetError> {
        let info = Info::load(root)?;
        let tasks = super::load::tasks_in_order(root)?;
        let episodes = super::load::read_episodes(root, &info)?;
        let mut w = DatasetWriter::create(root, info, true)?;
        w.tasks = tasks;
        w.tasks_dirty = false;
        if let Some(last) = episodes.last() {
            w.data_current = Some((last.data_chunk, last.data_file));
            w.data_bytes = file_len(&root.join(w.info.data_file(last.data_chunk, last.data_file)));
            for t in &mut w.videos {
                if let Some(loc) = last.video(&t.key) {
                    t.current = Some((loc.chunk, loc.file));
                    t.frames = (loc.to_timestamp * w.info.fps as f64).round() as u64;
                    t.bytes = file_len(&root.join(w.info.video_file(&t.key, loc.chunk, loc.file)));
                }
            }
        }
        w.episodes = episodes;
        Ok(w)
    }

    /// `open` if `root` holds a dataset, else a new one with `info`.
    pub fn open_or_new(root: &Path, info: Info) -> Result<DatasetWriter, DatasetError> {
        if Layout::new(root).info_json().exists() {
            DatasetWriter::open(root)
        } else {
            DatasetWriter::create(root, info, true)
        }
    }

    /// The next segment of `key` starts a new file (e.g. the codec changed).
    pub fn force_new_video_file(&mut self, key: &str) {
        for t in &mut self.videos {
            if t.key == key {
                t.bytes = u64::MAX / 2;
            }
        }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Bytes the durable commit of the next episode needs on disk beyond what is already there:
    /// `segments` (key, bytes of the finished segment so far) and `data_bytes` (its frames' raw size).
    /// An append rewrites the current file as a `.tmp` (its size plus the new part); a new video file
    /// is a rename of the segment (no space); the metadata files are rewritten whole. An upper bound.
    pub fn commit_need(&self, segments: &[(String, u64)], data_bytes: u64) -> u64 {
        let cap = self.info.video_files_size_in_mb * 1024 * 1024;
        let video: u64 = segments
            .iter()
            .map(
                |(key, seg)| match self.videos.iter().find(|t| &t.key == key) {
                    Some(t) if t.current.is_some() && t.bytes.saturating_add(*seg) < cap => {
                        t.bytes + seg
                    }
                    _ => 0,
                },
            )
            .sum();
        let data_cap = self.info.data_files_size_in_mb * 1024 * 1024;
        let data = if self.data_current.is_some() && self.data_bytes + data_bytes < data_cap {
            self.data_bytes + data_bytes
        } else {
            data_bytes
        };
        let meta: u64 = [
            Layout::new(&self.root).info_json(),
            self.root.join(STATS),
            self.root.join(TASKS),
        ]
        .iter()
        .map(|p| file_len(p))
        .sum::<u64>()
            + self
                .episodes
                .last()
                .map(|e| {
                    file_len(&self.root.join(format_template(
                        EPISODES_PATH,
                        "",
                        e.meta_chunk,
                        e.meta_file,
                    )))
                })
                .unwrap_or(0);
        // Headroom for the episode's own rows in the metadata and the filesystem's rounding.
        video + data + 2 * meta + (1 << 20)
    }

    /// After a failed save: remove the staged `.tmp` files (the dataset on disk is still the last
    /// commit; the caller reopens the writer from it).
    pub fn discard_staged(&mut self) {
        for s in self.staged.drain(..) {
            let _ = std::fs::remove_file(&s.tmp);
        }
    }

    pub fn total_frames(&self) -> u64 {
        self.episodes
            .last()
            .map(|e| e.dataset_to_index)
            .unwrap_or(0)
    }

    fn task_index(&mut self, task: &str) -> i64 {
        if let Some(i) = self.tasks.iter().position(|t| t == task) {
            return i as i64;
        }
        self.tasks.push(task.to_string());
        self.tasks_dirty = true;
        (self.tasks.len() - 1) as i64
    }

    fn stage(&mut self, tmp: PathBuf, target: PathBuf) {
        self.staged.retain(|s| s.target != target);
        self.staged.push(Staged { tmp, target });
    }

    /// Place one video segment (`frames` frames, a complete MP4) of feature `key` into the dataset:
    /// appended to the current file under the cap, else into a new file. Returns (chunk, file, first
    /// frame of the segment inside that file). `new_file` forces a new file.
    pub fn add_video_segment(
        &mut self,
        key: &str,
        segment: &Path,
        frames: u64,
        new_file: bool,
    ) -> Result<(u64, u64, u64), DatasetError> {
        let cap = self.info.video_files_size_in_mb * 1024 * 1024;
        let chunks_size = self.info.chunks_size;
        let seg_bytes = file_len(segment);
        let ti = self
            .videos
            .iter()
            .position(|t| t.key == key)
            .ok_or_else(|| {
                DatasetError::invalid(
                    segment,
                    format!("{key} is not a video feature"),
                    "report this bug",
                )
            })?;
        let t = self.videos[ti].clone();
        let (chunk, file, append) = match t.current {
            Some((c, f)) if !new_file && t.bytes.saturating_add(seg_bytes) < cap => (c, f, true),
            Some((c, f)) => {
                let (c, f) = next_index(c, f, chunks_size);
                (c, f, false)
            }
            None => (0, 0, false),
        };
        let target = self.root.join(self.info.video_file(key, chunk, file));
        if let Some(dir) = target.parent() {
            std::fs::create_dir_all(dir).map_err(|e| DatasetError::io("create folder", dir, e))?;
        }
        let first = if append { t.frames } else { 0 };
        let staged_tmp = self
            .staged
            .iter()
            .find(|s| s.target == target)
            .map(|s| s.tmp.clone());
        if append {
            // The current version is the staged one, if this commit already touched the file.
            let base = staged_tmp.clone().unwrap_or_else(|| target.clone());
            let tmp = tmp_path(&target);
            let out = if staged_tmp.is_some() {
                tmp_path(&tmp)
            } else {
                tmp.clone()
            };
            super::video::concat(&self.ffmpeg, &[base.as_path(), segment], &out)?;
            if staged_tmp.is_some() {
                std::fs::rename(&out, &tmp).map_err(|e| DatasetError::io("rename", &tmp, e))?;
            }
            if self.durable {
                sync_path(&tmp)?;
                self.stage(tmp.clone(), target.clone());
            } else {
                std::fs::rename(&tmp, &target)
                    .map_err(|e| DatasetError::io("rename into place", &target, e))?;
            }
        } else if self.durable {
            let tmp = tmp_path(&target);
            move_or_copy(segment, &tmp)?;
            sync_path(&tmp)?;
            self.stage(tmp, target.clone());
        } else {
            move_or_copy(segment, &target)?;
        }
        let bytes = if self.durable {
            file_len(&tmp_path(&target))
        } else {
            file_len(&target)
        };
        self.videos[ti] = VideoTrack {
            key: key.to_string(),
            current: Some((chunk, file)),
            frames: first + frames,
            bytes,
        };
        Ok((chunk, file, first))
    }

    /// Add one episode whose video segments are already placed (`videos`), with the statistics of its
    /// visual features (`visual_stats`). Durable mode commits it at once.
    pub fn add_episode(
        &mut self,
        data: &EpisodeFrames,
        videos: Vec<VideoLoc>,
        visual_stats: Vec<(String, FeatureStats)>,
    ) -> Result<&EpisodeMeta, DatasetError> {
        self.add_rows(data, None, videos, visual_stats)
    }

    /// Batch mode: add one episode whose rows are a row group of a source data file, copied column
    /// chunk by column chunk (`CopiedRows`); `data` holds only its frames' tasks (no value columns),
    /// `stats` the statistics of its value and visual features (the five default features' are
    /// computed here, from the values written).
    pub fn add_copied_episode(
        &mut self,
        data: &EpisodeFrames,
        rows: CopiedRows<'_>,
        videos: Vec<VideoLoc>,
        stats: Vec<(String, FeatureStats)>,
    ) -> Result<&EpisodeMeta, DatasetError> {
        if self.durable {
            return Err(DatasetError::invalid(
                &self.root,
                "a copied episode in a durable commit",
                "report this bug",
            ));
        }
        self.add_rows(data, Some(rows), videos, stats)
    }

    fn add_rows(
        &mut self,
        data: &EpisodeFrames,
        copied: Option<CopiedRows<'_>>,
        videos: Vec<VideoLoc>,
        visual_stats: Vec<(String, FeatureStats)>,
    ) -> Result<&EpisodeMeta, DatasetError> {
        let n = data.len() as u64;
        if n == 0 {
            return Err(DatasetError::invalid(
                &self.root,
                "an episode needs at least one frame",
                "record at least one frame before saving",
            ));
        }
        let episode_index = self.episodes.len() as u64;
        let index_from = self.total_frames();
        let task_map: Vec<i64> = data
            .tasks
            .iter()
            .map(|t| self.task_index(t))
            .collect::<Vec<_>>();
        let task_index: Vec<i64> = data
            .task_of_frame
            .iter()
            .map(|&t| task_map.get(t as usize).copied().unwrap_or(0))
            .collect();
        let mut ep_tasks: Vec<String> = Vec::new();
        for &t in &data.task_of_frame {
            if let Some(s) = data.tasks.get(t as usize) {
                if !ep_tasks.contains(s) {
                    ep_tasks.push(s.clone());
                }
            }
        }
        let info_path = Layout::new(&self.root).info_json();
        let batch = match &copied {
            None => Some(episode_batch(
                &self.schema,
                data,
                episode_index,
                index_from,
                self.info.fps,
                &task_index,
                &info_path,
            )?),
            Some(_) => None,
        };

        // Data file: lerobot's rule — a new file once the current one would reach the cap.
        let cap = self.info.data_files_size_in_mb * 1024 * 1024;
        let ep_bytes = match &copied {
            Some(c) => c.src.meta.row_group(c.row_group).compressed_size() as u64,
            None => data.approx_bytes() / 3, // snappy + dictionary pages shrink it roughly this much
        };
        let (chunk, file, append) = match self.data_current {
            Some((c, f)) if self.data_bytes + ep_bytes < cap => (c, f, true),
            Some((c, f)) => {
                let (c, f) = next_index(c, f, self.info.chunks_size);
                (c, f, false)
            }
            None => (0, 0, false),
        };
        let target = self.root.join(self.info.data_file(chunk, file));
        if let Some(dir) = target.parent() {
            std::fs::create_dir_all(dir).map_err(|e| DatasetError::io("create folder", dir, e))?;
        }
        if let (true, Some(batch)) = (self.durable, &batch) {
            let tmp = tmp_path(&target);
            if append && target.exists() {
                append_row_group(&target, &tmp, &self.schema, batch)?;
            } else {
                write_synced(
                    &tmp,
                    &parquet_bytes(&self.schema, std::slice::from_ref(batch), &target)?,
                )?;
            }
            self.data_bytes = file_len(&tmp);
            self.stage(tmp, target);
        } else {
            if !append || self.open.is_none() {
                self.close_open_data()?;
                self.open = Some(DataFileWriter::create(&target, &self.schema)?);
            }
            if let Some(w) = self.open.as_mut() {
                match (&batch, &copied) {
                    (Some(b), _) => w.write_batch(b)?,
                    (None, Some(c)) => {
                        let fresh = c.fresh(episode_index, index_from, self.info.fps, &task_index);
                        let fresh: Vec<(&str, ArrayRef)> =
                            fresh.iter().map(|(k, a)| (*k, a.clone())).collect();
                        w.copy_row_group(c.src, c.row_group, &fresh)?;
                    }
                    (None, None) => {}
                }
                self.data_bytes = w.bytes_written();
            }
        }
        self.data_current = Some((chunk, file));

        let mut stats = numeric_stats(&self.info, data, episode_index, index_from, &task_index);
        // A copied episode's value features come with their statistics (`data` has no values).
        stats.retain(|(k, _)| !visual_stats.iter().any(|(v, _)| v == k));
        stats.extend(visual_stats);
        // Feature order, as lerobot writes the stats/* columns.
        let order = self.info.features.keys();
        stats.sort_by_key(|(k, _)| order.iter().position(|o| o == k).unwrap_or(usize::MAX));
        let (meta_chunk, meta_file) = self
            .episodes
            .last()
            .map(|e| (e.meta_chunk, e.meta_file))
            .unwrap_or((0, 0));
        self.episodes.push(EpisodeMeta {
            episode_index,
            tasks: ep_tasks,
            length: n,
            data_chunk: chunk,
            data_file: file,
            dataset_from_index: index_from,
            dataset_to_index: index_from + n,
            videos,
            stats,
            meta_chunk,
            meta_file,
        });
        if self.durable {
            self.commit()?;
        }
        self.episodes.last().ok_or_else(|| {
            DatasetError::invalid(
                &self.root,
                "the episode just saved is missing",
                "run `untether dataset check`",
            )
        })
    }

    fn close_open_data(&mut self) -> Result<(), DatasetError> {
        match self.open.take() {
            Some(w) => w.close(),
            None => Ok(()),
        }
    }

    /// Row groups of a data file with this footer can be copied into this dataset's data files
    /// (`add_copied_episode`): the same columns, paths and types.
    pub fn copyable_from(&self, src: &parquet::schema::types::SchemaDescriptor) -> bool {
        DataFileWriter::copyable_from(&self.schema, src)
    }

    /// Stage the metadata files for the current episode list.
    fn stage_meta(&mut self) -> Result<(), DatasetError> {
        let n_eps = self.episodes.len() as u64;
        let frames = self.total_frames();
        self.info.set_totals(n_eps, frames, self.tasks.len() as u64);
        let root = self.root.clone();
        let durable = self.durable;
        let put =
            |w: &mut DatasetWriter, rel: String, bytes: Vec<u8>| -> Result<(), DatasetError> {
                let target = root.join(rel);
                if durable {
                    let tmp = tmp_path(&target);
                    write_synced(&tmp, &bytes)?;
                    w.stage(tmp, target);
                    Ok(())
                } else {
                    // Batch mode builds a whole new dataset: the edit syncs it as one tree before it
                    // replaces anything (an `--out` result is not synced).
                    write_file(&target, &bytes)
                }
            };
        // The episodes file holding the newest episode (older files are left as they are).
        let (mc, mf) = self
            .episodes
            .last()
            .map(|e| (e.meta_chunk, e.meta_file))
            .unwrap_or((0, 0));
        let rel = format_template(EPISODES_PATH, "", mc, mf);
        let rows: Vec<EpisodeMeta> = self
            .episodes
            .iter()
            .filter(|e| (e.meta_chunk, e.meta_file) == (mc, mf))
            .cloned()
            .collect();
        let path = root.join(&rel);
        let batch = episodes_batch(&self.info, &rows, &path)?;
        let bytes = parquet_bytes(&batch.schema(), &[batch], &path)?;
        put(self, rel, bytes)?;
        if self.tasks_dirty {
            let bytes = tasks_bytes(&self.tasks, &Layout::new(&root).tasks())?;
            put(self, TASKS.into(), bytes)?;
            self.tasks_dirty = false;
        }
        let stats = stats_json(&self.info, &self.episodes);
        put(self, STATS.into(), stats.into_bytes())?;
        let info = self.info.to_json();
        put(self, INFO.into(), info.into_bytes())?;
        Ok(())
    }

    /// Durable commit: journal the staged renames, run them, drop the journal.
    fn commit(&mut self) -> Result<(), DatasetError> {
        self.stage_meta()?;
        commit_staged(&self.root, &self.staged)?;
        self.staged.clear();
        Ok(())
    }

    /// Batch mode: close the data file and write the metadata.
    pub fn finish(mut self) -> Result<Vec<EpisodeMeta>, DatasetError> {
        self.close_open_data()?;
        if !self.durable {
            self.stage_meta()?;
        }
        Ok(self.episodes)
    }
}

/// One episode's rows as a source data file holds them: row group `row_group` of `src`, and the five
/// default columns' values there. The writer copies every column chunk whose values stay what they
/// were and encodes the others anew (`episode_index` and `index` after a deleted episode,
/// `task_index` when the tasks are renumbered, `frame_index`/`timestamp` when the source's are not
/// exactly 0.. and frame/fps).
pub struct CopiedRows<'a> {
    pub src: &'a RowGroupSource,
    pub row_group: usize,
    pub timestamp: &'a [f32],
    pub frame_index: &'a [i64],
    pub episode_index: &'a [i64],
    pub index: &'a [i64],
    pub task_index: &'a [i64],
}

impl CopiedRows<'_> {
    /// The default columns whose new values differ from the source's, as arrays to encode.
    fn fresh(
        &self,
        episode_index: u64,
        index_from: u64,
        fps: u32,
        task_index: &[i64],
    ) -> Vec<(&'static str, ArrayRef)> {
        let n = self.frame_index.len();
        let mut out: Vec<(&'static str, ArrayRef)> = Vec::new();
        let ts: Vec<f32> = (0..n).map(|i| (i as f64 / fps as f64) as f32).collect();
        if !ts
            .iter()
            .zip(self.timestamp)
            .all(|(a, b)| a.to_bits() == b.to_bits())
            || self.timestamp.len() != n
        {
            out.push(("timestamp", Arc::new(Float32Array::from(ts))));
        }
        let mut int = |name: &'static str, new: Vec<i64>, old: &[i64]| {
            if new != old {
                out.push((name, Arc::new(Int64Array::from(new)) as ArrayRef));
            }
        };
        int("frame_index", (0..n as i64).collect(), self.frame_index);
        int(
            "episode_index",
            vec![episode_index as i64; n],
            self.episode_index,
        );
        int(
            "index",
            (0..n as i64).map(|i| i + index_from as i64).collect(),
            self.index,
        );
        int("task_index", task_index.to_vec(), self.task_index);
        out
    }
}

/// `DEFAULT_FEATURES` are computed by the writer; this is used by callers that build `EpisodeFrames`.
pub fn is_default_feature(key: &str) -> bool {
    DEFAULT_FEATURES.contains(&key)
}
