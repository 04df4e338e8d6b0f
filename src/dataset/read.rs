//! Tolerant reader of any LeRobot v3.0 dataset (ours, lerobot's, anyone's).
//!
//! Opening reads only `meta/info.json`, `meta/tasks.parquet` and the bookkeeping columns of
//! `meta/episodes/*/*.parquet` (never the per-episode stats), so the episode list of a long dataset
//! shows at once. Per-episode data is loaded on demand from the one data file and the row groups
//! that hold the episode. Camera frames come from ffmpeg (video) or the PNG bytes stored in the
//! data parquet (image). Nothing here panics on malformed data: every failure is a [`DatasetError`]
//! naming the file and what to do. This module never writes. It reads into the one model of `meta`
//! (`Info` parsed with `Parse::Lenient`, `EpisodeMeta` without stats) through `columns` and `layout`;
//! what review reads of an episode is an [`EpisodeSeries`]. Indices are kept as the file holds them,
//! negative ones too (check reports them). `read_tasks` is the one tasks reader, with a strict mode
//! for resume/delete (`load::tasks_in_order`).

use arrow_array::cast::AsArray;
use arrow_array::RecordBatch;
use parquet::file::statistics::Statistics;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::columns::{
    batch_floats, batch_ints, binary_at, column, open_parquet, read_batches, read_columns, series,
    strict_ints, string_lists, Series,
};
use super::error::DatasetError;
use super::layout::{chunk_file_of, parquet_files, Layout};
use super::meta::{EpisodeMeta, FeatureKind, Info, Parse, VideoLoc};
use super::video::{decode_png, decode_video_frame, Frame};

/// An opened dataset: metadata only.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub root: PathBuf,
    pub info: Info,
    /// task_index -> task string.
    pub tasks: BTreeMap<i64, String>,
    pub episodes: Vec<EpisodeMeta>,
    /// fps as info.json writes it (see [`written_fps`]); `info.fps` is the whole-number model value.
    pub fps: f64,
    /// Things that were odd but did not stop the reader (shown by review; `check` has the details).
    pub warnings: Vec<String>,
}

/// The numeric columns of one episode as review reads them (every non-camera column the data file
/// has). The writer's counterpart is `meta::EpisodeFrames`.
#[derive(Debug, Clone, Default)]
pub struct EpisodeSeries {
    pub episode_index: u64,
    pub len: usize,
    pub columns: BTreeMap<String, Series>,
}

impl EpisodeSeries {
    pub fn column(&self, key: &str) -> Option<&Series> {
        self.columns.get(key)
    }
}

fn read_json(path: &Path) -> Result<Value, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::Unreadable {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    serde_json::from_str(&text).map_err(|e| DatasetError::NotJson {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

impl Dataset {
    /// Open `root`: info, tasks and the episode list. Fast: never touches the data or videos
    /// unless the episodes metadata is missing (then the list is rebuilt from the data files).
    pub fn open(root: &Path) -> Result<Dataset, DatasetError> {
        let layout = Layout::new(root);
        let info_path = layout.info_json();
        if !info_path.exists() {
            return Err(DatasetError::invalid(
                &info_path,
                "does not exist",
                "point at the dataset folder (the one holding meta/info.json)",
            ));
        }
        let raw = read_json(&info_path)?;
        let info = Info::parse(&info_path, &raw, Parse::Lenient)?;
        let fps = written_fps(&raw);
        let mut warnings = Vec::new();
        let tasks = match read_tasks(&layout.tasks(), Parse::Lenient) {
            Ok(t) => t,
            Err(e) => {
                warnings.push(e.to_string());
                BTreeMap::new()
            }
        };
        let ep_files = parquet_files(&layout.episodes_dir());
        let mut episodes = Vec::new();
        let mut from_meta = true;
        for p in &ep_files {
            match read_episode_file(p, &info, fps) {
                Ok(mut e) => episodes.append(&mut e),
                Err(e) => {
                    warnings.push(e.to_string());
                    from_meta = false;
                }
            }
        }
        if ep_files.is_empty() {
            warnings.push(format!(
                "{}: no episodes metadata; the episode list was rebuilt from the data files",
                layout.episodes_dir().display()
            ));
            from_meta = false;
        }
        if !from_meta {
            match episodes_from_data(root, &info, fps, &tasks) {
                Ok(e) if !e.is_empty() => episodes = e,
                Ok(_) => {}
                Err(e) => warnings.push(e.to_string()),
            }
        }
        episodes.sort_by_key(EpisodeMeta::episode_i64);
        Ok(Dataset {
            root: root.to_path_buf(),
            info,
            tasks,
            episodes,
            fps,
            warnings,
        })
    }

    /// fps as written in info.json (29.97 stays 29.97): frame times, durations and playback use it.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    pub fn total_frames(&self) -> u64 {
        self.episodes.iter().map(|e| e.length).sum()
    }

    pub fn episode(&self, episode_index: u64) -> Option<&EpisodeMeta> {
        self.episodes
            .iter()
            .find(|e| e.episode_index == episode_index)
    }

    pub fn data_file(&self, ep: &EpisodeMeta) -> PathBuf {
        Layout::new(&self.root).data_file(&self.info.data_path, ep.data_chunk, ep.data_file)
    }

    pub fn video_file(&self, camera: &str, v: &VideoLoc) -> PathBuf {
        Layout::new(&self.root).video_file(self.info.video_path.as_deref(), camera, v.chunk, v.file)
    }

    /// Row groups of `path` that may hold global indices [from, to), from the `index` column's
    /// statistics (all row groups when they are missing).
    fn row_groups_for(
        &self,
        path: &Path,
        from: i64,
        to: i64,
    ) -> Result<Option<Vec<usize>>, DatasetError> {
        let builder = open_parquet(path)?;
        let md = builder.metadata();
        let schema = builder.parquet_schema();
        let Some(col) =
            (0..schema.num_columns()).find(|&i| schema.column(i).path().string() == "index")
        else {
            return Ok(None);
        };
        let mut out = Vec::new();
        for (i, rg) in md.row_groups().iter().enumerate() {
            let keep = match rg.column(col).statistics() {
                Some(Statistics::Int64(s)) => match (s.min_opt(), s.max_opt()) {
                    (Some(&lo), Some(&hi)) => hi >= from && lo < to,
                    _ => true,
                },
                _ => true,
            };
            if keep {
                out.push(i);
            }
        }
        Ok(Some(out))
    }

    /// Every numeric column of one episode, read from only the row groups that hold it.
    pub fn load_episode(&self, ep: &EpisodeMeta) -> Result<EpisodeSeries, DatasetError> {
        let path = self.data_file(ep);
        let names: Vec<&str> = self
            .info
            .features
            .as_slice()
            .iter()
            .filter(|f| matches!(f.kind(), FeatureKind::Numeric { .. }))
            .map(|f| f.key.as_str())
            .collect();
        let rgs = self.row_groups_for(&path, ep.from_i64(), ep.to_i64())?;
        let batches = read_columns(&path, &names, rgs)?;
        let mut data = EpisodeSeries {
            episode_index: ep.episode_index,
            ..Default::default()
        };
        for b in &batches {
            let keep = row_mask(b, ep);
            for name in &names {
                let Some(col) = b.column_by_name(name) else {
                    continue;
                };
                let Some(s) = series(col.as_ref()) else {
                    continue;
                };
                let entry = data.columns.entry(name.to_string()).or_insert(Series {
                    dim: s.dim,
                    values: Vec::new(),
                });
                if entry.dim != s.dim {
                    return Err(DatasetError::invalid(
                        &path,
                        format!("column '{name}' changes width between row groups"),
                        "rewrite the file with one fixed-size list per feature",
                    ));
                }
                for (r, &k) in keep.iter().enumerate() {
                    if k {
                        entry.values.extend_from_slice(s.row(r));
                    }
                }
            }
            data.len += keep.iter().filter(|&&k| k).count();
        }
        Ok(data)
    }

    /// Decode frame `frame` (0-based within the episode) of `camera`.
    /// Where camera `camera`'s frames of `ep` live in its video file: (file, time of the episode's
    /// first frame, source width and height). `None` for image (PNG) features, which `load_frame` reads.
    pub fn video_run(
        &self,
        ep: &EpisodeMeta,
        camera: &str,
    ) -> Result<Option<(PathBuf, f64, u32, u32)>, DatasetError> {
        let Some(feature) = self.info.feature(camera) else {
            return Err(DatasetError::invalid(
                &Layout::new(&self.root).info_json(),
                format!("has no feature '{camera}'"),
                "pick a camera declared in info.json",
            ));
        };
        if !matches!(feature.kind(), FeatureKind::Video) {
            return Ok(None);
        }
        let Some(v) = ep.video(camera) else {
            return Err(DatasetError::invalid(
                &Layout::new(&self.root).episodes_dir(),
                format!(
                    "episode {} has no videos/{camera}/* columns",
                    ep.episode_index
                ),
                "regenerate the episodes metadata",
            ));
        };
        // The shape is [height, width, channels] as lerobot writes it.
        let (h, w) = match feature.shape.as_slice() {
            [h, w, ..] => (*h as u32, *w as u32),
            _ => (0, 0),
        };
        Ok(Some((self.video_file(camera, v), v.from_timestamp, w, h)))
    }

    pub fn load_frame(
        &self,
        ep: &EpisodeMeta,
        camera: &str,
        frame: usize,
    ) -> Result<Frame, DatasetError> {
        // `video_run` names a missing feature or an episode without the camera's video columns.
        if let Some((path, from_s, _, _)) = self.video_run(ep, camera)? {
            let t = from_s + frame as f64 / self.fps().max(1.0);
            return decode_video_frame(&path, t, self.fps());
        }
        match self.info.feature(camera).map(|f| f.kind()) {
            Some(FeatureKind::Image) => {
                let png = self.image_bytes(ep, camera, frame)?;
                decode_png(&self.data_file(ep), &png)
            }
            _ => Err(DatasetError::invalid(
                &Layout::new(&self.root).info_json(),
                format!("feature '{camera}' is not a camera"),
                "pick a video or image feature",
            )),
        }
    }

    /// The PNG bytes of an image feature for one frame, straight from the data parquet.
    pub fn image_bytes(
        &self,
        ep: &EpisodeMeta,
        camera: &str,
        frame: usize,
    ) -> Result<Vec<u8>, DatasetError> {
        let path = self.data_file(ep);
        let target = ep.from_i64() + frame as i64;
        let rgs = self.row_groups_for(&path, target, target + 1)?;
        let batches = read_columns(
            &path,
            &[camera, "index", "episode_index", "frame_index"],
            rgs,
        )?;
        for b in &batches {
            let idx = batch_ints(b, "index");
            let fidx = batch_ints(b, "frame_index");
            let eidx = batch_ints(b, "episode_index");
            let Some(col) = b.column_by_name(camera) else {
                return Err(DatasetError::invalid(
                    &path,
                    format!("has no column '{camera}'"),
                    "image features must be stored in the data parquet as struct<bytes, path>",
                ));
            };
            for r in 0..b.num_rows() {
                let hit = match (&idx, &eidx, &fidx) {
                    (Some(i), _, _) => i[r] == Some(target),
                    (None, Some(e), Some(f)) => {
                        e[r] == Some(ep.episode_index as i64) && f[r] == Some(frame as i64)
                    }
                    _ => false,
                };
                if hit {
                    return binary_at(col.as_ref(), r).ok_or_else(|| {
                        DatasetError::invalid(
                            &path,
                            format!("column '{camera}' row {r} holds no image bytes"),
                            "image features must be struct<bytes: binary, path: string> with PNG bytes",
                        )
                    });
                }
            }
        }
        Err(DatasetError::invalid(
            &path,
            format!(
                "has no row with index {target} (episode {} frame {frame})",
                ep.episode_index
            ),
            "run `untether dataset check` on the dataset",
        ))
    }

    /// Read every data file once and hand each episode's requested columns to `f`, in order.
    /// `progress` gets the fraction of files done. Used for metrics over the whole dataset.
    pub fn scan_episodes(
        &self,
        columns: &[&str],
        progress: &mut dyn FnMut(f64),
        f: &mut dyn FnMut(&EpisodeMeta, EpisodeSeries),
    ) -> Result<(), DatasetError> {
        let mut by_file: BTreeMap<(u64, u64), Vec<&EpisodeMeta>> = BTreeMap::new();
        for e in &self.episodes {
            by_file
                .entry((e.data_chunk, e.data_file))
                .or_default()
                .push(e);
        }
        let mut names: Vec<&str> = columns.to_vec();
        for k in ["index", "episode_index"] {
            if !names.contains(&k) {
                names.push(k);
            }
        }
        let n_files = by_file.len().max(1);
        for (done, eps) in by_file.values().enumerate() {
            let Some(first) = eps.first() else { continue };
            let path = self.data_file(first);
            let batches = read_columns(&path, &names, None)?;
            // Concatenate each column once, then slice per episode.
            let mut cols: BTreeMap<String, Series> = BTreeMap::new();
            let mut index: Vec<Option<i64>> = Vec::new();
            let mut epi: Vec<Option<i64>> = Vec::new();
            for b in &batches {
                index.extend(batch_ints(b, "index").unwrap_or_else(|| vec![None; b.num_rows()]));
                epi.extend(
                    batch_ints(b, "episode_index").unwrap_or_else(|| vec![None; b.num_rows()]),
                );
                for name in columns {
                    if let Some(s) = b.column_by_name(name).and_then(|c| series(c.as_ref())) {
                        let e = cols.entry(name.to_string()).or_insert(Series {
                            dim: s.dim,
                            values: Vec::new(),
                        });
                        if e.dim == s.dim {
                            e.values.extend(s.values);
                        }
                    }
                }
            }
            for ep in eps {
                let rows: Vec<usize> = (0..index.len())
                    .filter(|&r| match index[r] {
                        Some(i) => i >= ep.from_i64() && i < ep.to_i64(),
                        None => epi[r] == Some(ep.episode_index as i64),
                    })
                    .collect();
                let mut data = EpisodeSeries {
                    episode_index: ep.episode_index,
                    len: rows.len(),
                    columns: BTreeMap::new(),
                };
                // Rows of an episode are contiguous in a well-formed file: slice when they are.
                let contiguous = rows.windows(2).all(|w| w[1] == w[0] + 1);
                for (name, s) in &cols {
                    let values = match (contiguous, rows.first(), rows.last()) {
                        (true, Some(&a), Some(&b)) => s.values[(a * s.dim).min(s.values.len())
                            ..((b + 1) * s.dim).min(s.values.len())]
                            .to_vec(),
                        _ => rows.iter().flat_map(|&r| s.row(r).to_vec()).collect(),
                    };
                    data.columns
                        .insert(name.clone(), Series { dim: s.dim, values });
                }
                f(ep, data);
            }
            progress((done + 1) as f64 / n_files as f64);
        }
        Ok(())
    }
}

fn row_mask(b: &RecordBatch, ep: &EpisodeMeta) -> Vec<bool> {
    if let Some(idx) = batch_ints(b, "index") {
        idx.iter()
            .map(|i| matches!(i, Some(i) if *i >= ep.from_i64() && *i < ep.to_i64()))
            .collect()
    } else if let Some(e) = batch_ints(b, "episode_index") {
        e.iter()
            .map(|i| *i == Some(ep.episode_index as i64))
            .collect()
    } else {
        vec![false; b.num_rows()]
    }
}

/// info.json's `fps` as written, 0 when missing or not a number. The model's `Info::fps` is a whole
/// number (what lerobot writes); review and check compute with this value, so a dataset with
/// `"fps": 29.97` shows and checks as 29.97 fps, not 30.
pub fn written_fps(raw: &Value) -> f64 {
    raw.get("fps").and_then(Value::as_f64).unwrap_or(0.0)
}

/// `meta/tasks.parquet` -> task_index -> task.
///
/// `Parse::Lenient` (review, check) takes any integer `task_index` and a utf8 `task` (or pandas'
/// `__index_level_0__`) column and skips null rows; a repeated task_index keeps its last task.
/// `Parse::Strict` (resume, delete, `dataset info`) wants exactly what lerobot writes: an int64/int32
/// `task_index` and a utf8 `task` column whose indices are exactly 0..N-1 (no repeats), and fails
/// with a message naming the file otherwise.
pub fn read_tasks(path: &Path, mode: Parse) -> Result<BTreeMap<i64, String>, DatasetError> {
    match mode {
        Parse::Lenient => read_tasks_lenient(path),
        Parse::Strict => read_tasks_strict(path),
    }
}

fn read_tasks_lenient(path: &Path) -> Result<BTreeMap<i64, String>, DatasetError> {
    let batches = read_columns(path, &["task_index", "task", "__index_level_0__"], None)?;
    let mut out = BTreeMap::new();
    for b in &batches {
        let idx = batch_ints(b, "task_index").ok_or_else(|| {
            DatasetError::invalid(
                path,
                "has no integer 'task_index' column",
                "rewrite tasks.parquet with task_index (int64) and task (utf8) columns",
            )
        })?;
        let names = b
            .column_by_name("task")
            .or_else(|| b.column_by_name("__index_level_0__"))
            .and_then(|c| string_lists(c.as_ref()))
            .ok_or_else(|| {
                DatasetError::invalid(
                    path,
                    "has no utf8 'task' column",
                    "rewrite tasks.parquet with task_index (int64) and task (utf8) columns",
                )
            })?;
        for (i, t) in idx.iter().zip(names) {
            if let (Some(i), Some(t)) = (i, t.into_iter().next()) {
                out.insert(*i, t);
            }
        }
    }
    Ok(out)
}

fn read_tasks_strict(path: &Path) -> Result<BTreeMap<i64, String>, DatasetError> {
    let mut rows: Vec<(i64, String)> = Vec::new();
    for b in read_batches(path)? {
        let idx = strict_ints(column(&b, "task_index", path)?.as_ref(), path, "task_index")?;
        let task = column(&b, "task", path)?;
        let strings: Vec<String> = if let Some(s) = task.as_string_opt::<i32>() {
            s.iter().map(|s| s.unwrap_or("").to_string()).collect()
        } else if let Some(s) = task.as_string_opt::<i64>() {
            s.iter().map(|s| s.unwrap_or("").to_string()).collect()
        } else {
            return Err(DatasetError::invalid(
                path,
                format!("column task is {}", task.data_type()),
                "expected strings",
            ));
        };
        rows.extend(idx.into_iter().zip(strings));
    }
    rows.sort_by_key(|r| r.0);
    if rows.iter().enumerate().any(|(i, r)| r.0 != i as i64) {
        return Err(DatasetError::invalid(
            path,
            "task_index values are not 0..N-1",
            "run `untether dataset check`; the tasks file was edited by another tool",
        ));
    }
    Ok(rows.into_iter().collect())
}

/// The bookkeeping columns of one `meta/episodes/*/*.parquet` (never the stats columns).
/// `fps` is info.json's as written ([`written_fps`]), for a missing `to_timestamp`.
pub fn read_episode_file(
    path: &Path,
    info: &Info,
    fps: f64,
) -> Result<Vec<EpisodeMeta>, DatasetError> {
    let video_keys: Vec<&str> = info.videos().map(|f| f.key.as_str()).collect();
    let mut names: Vec<String> = [
        "episode_index",
        "tasks",
        "length",
        "data/chunk_index",
        "data/file_index",
        "dataset_from_index",
        "dataset_to_index",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for k in &video_keys {
        for c in [
            "chunk_index",
            "file_index",
            "from_timestamp",
            "to_timestamp",
        ] {
            names.push(format!("videos/{k}/{c}"));
        }
    }
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let batches = read_columns(path, &refs, None)?;
    let mut out = Vec::new();
    for b in &batches {
        let n = b.num_rows();
        let ep = batch_ints(b, "episode_index").ok_or_else(|| {
            DatasetError::invalid(
                path,
                "has no integer 'episode_index' column",
                "regenerate the episodes metadata (lerobot writes episode_index int64)",
            )
        })?;
        let none = vec![None; n];
        let length = batch_ints(b, "length").unwrap_or_else(|| none.clone());
        let from = batch_ints(b, "dataset_from_index").unwrap_or_else(|| none.clone());
        let to = batch_ints(b, "dataset_to_index").unwrap_or_else(|| none.clone());
        let dchunk = batch_ints(b, "data/chunk_index").unwrap_or_else(|| none.clone());
        let dfile = batch_ints(b, "data/file_index").unwrap_or_else(|| none.clone());
        let tasks = b
            .column_by_name("tasks")
            .and_then(|c| string_lists(c.as_ref()))
            .unwrap_or_else(|| vec![Vec::new(); n]);
        let mut vids: Vec<(&str, [Vec<Option<f64>>; 4])> = Vec::new();
        for k in &video_keys {
            let get = |c: &str| {
                batch_floats(b, &format!("videos/{k}/{c}")).unwrap_or_else(|| vec![None; n])
            };
            vids.push((
                k,
                [
                    get("chunk_index"),
                    get("file_index"),
                    get("from_timestamp"),
                    get("to_timestamp"),
                ],
            ));
        }
        for r in 0..n {
            let Some(episode_index) = ep[r] else { continue };
            let (f, t, l) = (from[r], to[r], length[r]);
            let length = l.or_else(|| Some(t? - f?)).unwrap_or(0).max(0) as u64;
            let from_index = f.or_else(|| Some(t? - length as i64)).unwrap_or(0);
            let to_index = t.unwrap_or(from_index + length as i64);
            let mut videos = Vec::new();
            for (k, [c, fi, ft, tt]) in &vids {
                if let (Some(c), Some(fi), Some(ft)) = (c[r], fi[r], ft[r]) {
                    videos.push(VideoLoc {
                        key: k.to_string(),
                        chunk: c as i64 as u64,
                        file: fi as i64 as u64,
                        from_timestamp: ft,
                        to_timestamp: tt[r].unwrap_or(ft + length as f64 / fps.max(1.0)),
                    });
                }
            }
            out.push(EpisodeMeta {
                // As the file has them (see `EpisodeMeta`): check reports a negative index.
                episode_index: episode_index as u64,
                tasks: tasks.get(r).cloned().unwrap_or_default(),
                length,
                data_chunk: dchunk[r].unwrap_or(0) as u64,
                data_file: dfile[r].unwrap_or(0) as u64,
                dataset_from_index: from_index as u64,
                dataset_to_index: to_index as u64,
                videos,
                ..Default::default()
            });
        }
    }
    Ok(out)
}

/// Rebuild the episode list from the data files (when the episodes metadata is missing/broken).
fn episodes_from_data(
    root: &Path,
    info: &Info,
    fps: f64,
    tasks: &BTreeMap<i64, String>,
) -> Result<Vec<EpisodeMeta>, DatasetError> {
    // Indices stay i64 while rows are gathered (the data may hold anything), u64 at the end.
    let mut by_ep: BTreeMap<i64, (EpisodeMeta, i64, i64)> = BTreeMap::new();
    for p in parquet_files(&Layout::new(root).data_dir()) {
        let (chunk, file) = chunk_file_of(&p);
        let batches = read_columns(&p, &["episode_index", "index", "task_index"], None)?;
        for b in &batches {
            let Some(ep) = batch_ints(b, "episode_index") else {
                continue;
            };
            let idx = batch_ints(b, "index").unwrap_or_else(|| vec![None; b.num_rows()]);
            let task = batch_ints(b, "task_index").unwrap_or_else(|| vec![None; b.num_rows()]);
            for r in 0..b.num_rows() {
                let Some(e) = ep[r] else { continue };
                let (m, from, to) = by_ep.entry(e).or_insert_with(|| {
                    let meta = EpisodeMeta {
                        episode_index: e as u64,
                        data_chunk: chunk,
                        data_file: file,
                        ..Default::default()
                    };
                    (meta, idx[r].unwrap_or(0), idx[r].unwrap_or(0))
                });
                m.length += 1;
                if let Some(i) = idx[r] {
                    *from = (*from).min(i);
                    *to = (*to).max(i + 1);
                }
                if let Some(t) = task[r].and_then(|t| tasks.get(&t)) {
                    if !m.tasks.contains(t) {
                        m.tasks.push(t.clone());
                    }
                }
            }
        }
    }
    let mut eps: Vec<EpisodeMeta> = by_ep
        .into_values()
        .map(|(mut m, from, to)| {
            m.dataset_from_index = from as u64;
            m.dataset_to_index = to as u64;
            m
        })
        .collect();
    // Videos without episodes metadata: assume lerobot's layout (one file, episodes in order).
    let fps = fps.max(1.0);
    for f in info.videos() {
        let mut off = 0u64;
        for m in &mut eps {
            m.videos.push(VideoLoc {
                key: f.key.clone(),
                chunk: 0,
                file: 0,
                from_timestamp: off as f64 / fps,
                to_timestamp: (off + m.length) as f64 / fps,
            });
            off += m.length;
        }
    }
    Ok(eps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn info_without_features_is_an_error_naming_the_file() {
        let e = Info::parse(
            Path::new("x/meta/info.json"),
            &serde_json::json!({"fps": 50}),
            Parse::Lenient,
        )
        .unwrap_err();
        assert!(e.to_string().contains("x/meta/info.json"), "{e}");
        assert!(e.to_string().contains("features"), "{e}");
    }
}
