//! Tolerant reader of any LeRobot v3.0 dataset (ours, lerobot's, anyone's).
//!
//! Opening reads only `meta/info.json`, `meta/tasks.parquet` and the bookkeeping columns of
//! `meta/episodes/*/*.parquet` (never the per-episode stats), so the episode list of a long dataset
//! shows at once. Per-episode data is loaded on demand from the one data file and the row groups
//! that hold the episode. Camera frames come from ffmpeg (video) or the PNG bytes stored in the
//! data parquet (image). Nothing here panics on malformed data: every failure is a [`ReadError`]
//! naming the file and what to do. This module never writes.

use arrow_array::{
    Array, ArrayRef, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, Float64Array,
    Int16Array, Int32Array, Int64Array, Int8Array, LargeBinaryArray, LargeListArray,
    LargeStringArray, ListArray, RecordBatch, StringArray, StructArray, UInt16Array, UInt32Array,
    UInt64Array, UInt8Array,
};
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;
use parquet::file::statistics::Statistics;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The five columns lerobot adds to every dataset.
pub const DEFAULT_KEYS: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: cannot read it ({message}); check that the file exists and is readable")]
    Io { path: PathBuf, message: String },
    #[error("{path}: not valid JSON ({message}); restore the file from a backup or rewrite it")]
    Json { path: PathBuf, message: String },
    #[error("{path}: not a readable parquet file ({message}); it is truncated or corrupt: restore it from a backup")]
    Parquet { path: PathBuf, message: String },
    #[error("{path}: {what}; {fix}")]
    Invalid {
        path: PathBuf,
        what: String,
        fix: String,
    },
    #[error("{path}: ffmpeg could not decode a frame at {time:.4} s ({message}); check the video with `ffprobe {path}` and that ffmpeg is installed")]
    Decode {
        path: PathBuf,
        time: f64,
        message: String,
    },
}

impl ReadError {
    fn invalid(path: &Path, what: impl Into<String>, fix: impl Into<String>) -> Self {
        ReadError::Invalid {
            path: path.to_path_buf(),
            what: what.into(),
            fix: fix.into(),
        }
    }
    fn parquet(path: &Path, e: impl std::fmt::Display) -> Self {
        ReadError::Parquet {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
    /// The file this error is about.
    pub fn path(&self) -> &Path {
        match self {
            ReadError::Io { path, .. }
            | ReadError::Json { path, .. }
            | ReadError::Parquet { path, .. }
            | ReadError::Invalid { path, .. }
            | ReadError::Decode { path, .. } => path,
        }
    }
}

/// What a feature is, as far as review cares.
#[derive(Debug, Clone, PartialEq)]
pub enum FeatureKind {
    /// A camera stored as MP4 under `videos/`.
    Video,
    /// A camera stored as PNG bytes inside the data parquet.
    Image,
    /// Numbers: `dim` values per frame (1 for scalars).
    Numeric { dim: usize },
    /// Strings or anything we do not plot.
    Other,
}

#[derive(Debug, Clone)]
pub struct Feature {
    pub key: String,
    pub dtype: String,
    pub shape: Vec<usize>,
    /// One name per dimension when info.json gives them (flattened), else empty.
    pub names: Vec<String>,
    pub kind: FeatureKind,
    /// `info` object of video features (codec, pix_fmt, ...), if any.
    pub video_info: Option<Value>,
}

impl Feature {
    pub fn is_camera(&self) -> bool {
        matches!(self.kind, FeatureKind::Video | FeatureKind::Image)
    }
    /// A vector worth plotting: numeric and not one of the five bookkeeping columns.
    pub fn is_signal(&self) -> bool {
        matches!(self.kind, FeatureKind::Numeric { .. })
            && !DEFAULT_KEYS.contains(&self.key.as_str())
    }
    pub fn dim(&self) -> usize {
        match self.kind {
            FeatureKind::Numeric { dim } => dim,
            _ => 0,
        }
    }
    /// Name of dimension `i`: from `names` or `key[i]`.
    pub fn dim_name(&self, i: usize) -> String {
        self.names
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("{}[{i}]", self.key))
    }
    /// (height, width) of a camera from its shape and names.
    pub fn frame_size(&self) -> Option<(usize, usize)> {
        if self.shape.len() != 3 {
            return None;
        }
        if self.names.first().map(String::as_str) == Some("channels") {
            Some((self.shape[1], self.shape[2]))
        } else {
            Some((self.shape[0], self.shape[1]))
        }
    }
}

#[derive(Debug, Clone)]
pub struct Info {
    pub codebase_version: String,
    pub fps: f64,
    /// Features in info.json order.
    pub features: Vec<Feature>,
    pub total_episodes: Option<u64>,
    pub total_frames: Option<u64>,
    pub total_tasks: Option<u64>,
    pub data_path: String,
    pub video_path: Option<String>,
    pub robot_type: Option<String>,
    /// The whole document, for checks that need more.
    pub raw: Value,
}

impl Info {
    pub fn feature(&self, key: &str) -> Option<&Feature> {
        self.features.iter().find(|f| f.key == key)
    }
    pub fn cameras(&self) -> impl Iterator<Item = &Feature> {
        self.features.iter().filter(|f| f.is_camera())
    }
    pub fn signals(&self) -> impl Iterator<Item = &Feature> {
        self.features.iter().filter(|f| f.is_signal())
    }
    /// Cameras stored as video files (not images in parquet).
    pub fn videos(&self) -> impl Iterator<Item = &Feature> {
        self.features
            .iter()
            .filter(|f| f.kind == FeatureKind::Video)
    }
}

/// Where an episode's frames of one camera live.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoRef {
    pub chunk_index: i64,
    pub file_index: i64,
    pub from_timestamp: f64,
    pub to_timestamp: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMeta {
    pub episode_index: i64,
    pub tasks: Vec<String>,
    pub length: u64,
    pub data_chunk: i64,
    pub data_file: i64,
    pub from_index: i64,
    pub to_index: i64,
    /// Per video camera key.
    pub videos: BTreeMap<String, VideoRef>,
}

impl EpisodeMeta {
    pub fn duration_s(&self, fps: f64) -> f64 {
        if fps > 0.0 {
            self.length as f64 / fps
        } else {
            0.0
        }
    }
    pub fn task_label(&self) -> String {
        self.tasks.join(" | ")
    }
}

/// An opened dataset: metadata only.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub root: PathBuf,
    pub info: Info,
    /// task_index -> task string.
    pub tasks: BTreeMap<i64, String>,
    pub episodes: Vec<EpisodeMeta>,
    /// Things that were odd but did not stop the reader (shown by review; `check` has the details).
    pub warnings: Vec<String>,
}

/// One numeric column of an episode: `dim` values per frame, row-major.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    pub dim: usize,
    pub values: Vec<f32>,
}

impl Series {
    pub fn len(&self) -> usize {
        self.values.len().checked_div(self.dim).unwrap_or(0)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn row(&self, i: usize) -> &[f32] {
        let a = (i * self.dim).min(self.values.len());
        let b = (a + self.dim).min(self.values.len());
        &self.values[a..b]
    }
    pub fn get(&self, row: usize, d: usize) -> Option<f32> {
        if d >= self.dim {
            return None;
        }
        self.values.get(row * self.dim + d).copied()
    }
    /// One dimension as a column.
    pub fn channel(&self, d: usize) -> Vec<f32> {
        (0..self.len()).filter_map(|r| self.get(r, d)).collect()
    }
}

/// The numeric columns of one episode (every non-camera column the data file has).
#[derive(Debug, Clone, Default)]
pub struct EpisodeData {
    pub episode_index: i64,
    pub len: usize,
    pub columns: BTreeMap<String, Series>,
}

impl EpisodeData {
    pub fn column(&self, key: &str) -> Option<&Series> {
        self.columns.get(key)
    }
}

/// A decoded RGB frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
}

/// Expand lerobot's path templates: `{chunk_index:03d}`, `{file_index:03d}`, `{video_key}`.
pub fn format_template(template: &str, video_key: &str, chunk: i64, file: i64) -> String {
    let mut out = String::new();
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let Some(close) = rest[open..].find('}') else {
            out.push_str(&rest[open..]);
            return out;
        };
        let inner = &rest[open + 1..open + close];
        let (name, fmt) = match inner.split_once(':') {
            Some((n, f)) => (n, f),
            None => (inner, ""),
        };
        let value = match name {
            "chunk_index" | "episode_chunk" => Some(chunk),
            "file_index" => Some(file),
            _ => None,
        };
        match (name, value) {
            ("video_key", _) => out.push_str(video_key),
            (_, Some(v)) => {
                let width: usize = fmt
                    .trim_start_matches('0')
                    .trim_end_matches('d')
                    .parse()
                    .unwrap_or(0);
                out.push_str(&format!("{v:0width$}"));
            }
            _ => out.push_str(&rest[open..=open + close]),
        }
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    out
}

fn read_json(path: &Path) -> Result<Value, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|e| ReadError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    serde_json::from_str(&text).map_err(|e| ReadError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn flatten_names(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::String(s) => out.push(s.clone()),
        Value::Array(a) => a.iter().for_each(|x| flatten_names(x, out)),
        // Older datasets: {"motors": [...]} or {"axes": [...]}.
        Value::Object(m) => m.values().for_each(|x| flatten_names(x, out)),
        _ => {}
    }
}

fn as_u64(v: Option<&Value>) -> Option<u64> {
    v.and_then(|x| x.as_u64().or_else(|| x.as_f64().map(|f| f as u64)))
}

/// Parse `meta/info.json` tolerantly: only `features` is indispensable.
pub fn parse_info(path: &Path, raw: Value) -> Result<Info, ReadError> {
    let Some(obj) = raw.as_object() else {
        return Err(ReadError::invalid(
            path,
            "the top level is not a JSON object",
            "restore meta/info.json (it must be an object with fps, features, totals)",
        ));
    };
    let Some(feats) = obj.get("features").and_then(Value::as_object) else {
        return Err(ReadError::invalid(
            path,
            "has no \"features\" object",
            "restore meta/info.json: every LeRobot dataset declares its features there",
        ));
    };
    let mut features = Vec::new();
    for (key, f) in feats {
        let dtype = f
            .get("dtype")
            .and_then(Value::as_str)
            .unwrap_or("unknown")
            .to_string();
        let shape: Vec<usize> = f
            .get("shape")
            .and_then(Value::as_array)
            .map(|a| {
                a.iter()
                    .filter_map(|x| x.as_u64().map(|v| v as usize))
                    .collect()
            })
            .unwrap_or_default();
        let mut names = Vec::new();
        if let Some(n) = f.get("names") {
            flatten_names(n, &mut names);
        }
        let kind = match dtype.as_str() {
            "video" => FeatureKind::Video,
            "image" => FeatureKind::Image,
            "string" | "language" | "unknown" => FeatureKind::Other,
            _ => FeatureKind::Numeric {
                dim: shape.iter().product::<usize>().max(1),
            },
        };
        // Names of cameras describe axes, not values.
        if kind == (FeatureKind::Numeric { dim: 1 }) && names.len() != 1 {
            names.clear();
        }
        features.push(Feature {
            key: key.clone(),
            dtype,
            shape,
            names,
            kind,
            video_info: f.get("info").cloned(),
        });
    }
    let fps = obj.get("fps").and_then(Value::as_f64).unwrap_or(0.0);
    Ok(Info {
        codebase_version: obj
            .get("codebase_version")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string(),
        fps,
        features,
        total_episodes: as_u64(obj.get("total_episodes")),
        total_frames: as_u64(obj.get("total_frames")),
        total_tasks: as_u64(obj.get("total_tasks")),
        data_path: obj
            .get("data_path")
            .and_then(Value::as_str)
            .unwrap_or("data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet")
            .to_string(),
        video_path: obj
            .get("video_path")
            .and_then(Value::as_str)
            .map(str::to_string),
        robot_type: obj
            .get("robot_type")
            .and_then(Value::as_str)
            .map(str::to_string),
        raw,
    })
}

/// Files matching `dir/*/*.parquet`, sorted by path (lerobot's order).
pub fn parquet_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(chunks) = std::fs::read_dir(dir) else {
        return out;
    };
    for c in chunks.flatten() {
        let p = c.path();
        if !p.is_dir() {
            continue;
        }
        if let Ok(files) = std::fs::read_dir(&p) {
            for f in files.flatten() {
                let fp = f.path();
                if fp.extension().and_then(|e| e.to_str()) == Some("parquet") {
                    out.push(fp);
                }
            }
        }
    }
    out.sort();
    out
}

/// Open a parquet file for reading with arrow.
pub fn open_parquet(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<File>, ReadError> {
    let f = File::open(path).map_err(|e| ReadError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| ReadError::parquet(path, e))
}

/// Read the named top-level columns (those that exist) of the given row groups (None = all).
pub fn read_columns(
    path: &Path,
    names: &[&str],
    row_groups: Option<Vec<usize>>,
) -> Result<Vec<RecordBatch>, ReadError> {
    let builder = open_parquet(path)?;
    let schema = builder.schema().clone();
    let roots: Vec<usize> = names
        .iter()
        .filter_map(|n| schema.index_of(n).ok())
        .collect();
    let mask = ProjectionMask::roots(builder.parquet_schema(), roots);
    let mut builder = builder.with_projection(mask).with_batch_size(64 * 1024);
    if let Some(rg) = row_groups {
        builder = builder.with_row_groups(rg);
    }
    let reader = builder.build().map_err(|e| ReadError::parquet(path, e))?;
    let mut out = Vec::new();
    for b in reader {
        out.push(b.map_err(|e| ReadError::parquet(path, e))?);
    }
    Ok(out)
}

/// Integers of a column, whatever integer or float type it has (None per null or unusable row).
pub fn int_values(a: &dyn Array) -> Option<Vec<Option<i64>>> {
    macro_rules! ints {
        ($t:ty) => {
            a.as_any().downcast_ref::<$t>().map(|x| {
                (0..x.len())
                    .map(|i| (!x.is_null(i)).then(|| x.value(i) as i64))
                    .collect()
            })
        };
    }
    match a.data_type() {
        DataType::Int64 => ints!(Int64Array),
        DataType::Int32 => ints!(Int32Array),
        DataType::Int16 => ints!(Int16Array),
        DataType::Int8 => ints!(Int8Array),
        DataType::UInt64 => ints!(UInt64Array),
        DataType::UInt32 => ints!(UInt32Array),
        DataType::UInt16 => ints!(UInt16Array),
        DataType::UInt8 => ints!(UInt8Array),
        DataType::Float64 | DataType::Float32 => float_values(a).map(|v| {
            v.into_iter()
                .map(|x| x.filter(|f| f.is_finite()).map(|f| f.round() as i64))
                .collect()
        }),
        _ => None,
    }
}

/// Floats of a scalar numeric column.
pub fn float_values(a: &dyn Array) -> Option<Vec<Option<f64>>> {
    macro_rules! nums {
        ($t:ty) => {
            a.as_any().downcast_ref::<$t>().map(|x| {
                (0..x.len())
                    .map(|i| (!x.is_null(i)).then(|| x.value(i) as f64))
                    .collect()
            })
        };
    }
    match a.data_type() {
        DataType::Float64 => nums!(Float64Array),
        DataType::Float32 => nums!(Float32Array),
        DataType::Int64 => nums!(Int64Array),
        DataType::Int32 => nums!(Int32Array),
        DataType::Int16 => nums!(Int16Array),
        DataType::Int8 => nums!(Int8Array),
        DataType::UInt64 => nums!(UInt64Array),
        DataType::UInt32 => nums!(UInt32Array),
        DataType::UInt16 => nums!(UInt16Array),
        DataType::UInt8 => nums!(UInt8Array),
        DataType::Boolean => a.as_any().downcast_ref::<BooleanArray>().map(|x| {
            (0..x.len())
                .map(|i| (!x.is_null(i)).then(|| if x.value(i) { 1.0 } else { 0.0 }))
                .collect()
        }),
        _ => None,
    }
}

/// Strings of a list<utf8> (or a plain utf8) column, one Vec per row.
pub fn string_lists(a: &dyn Array) -> Option<Vec<Vec<String>>> {
    fn strings(a: &dyn Array) -> Option<Vec<Option<String>>> {
        if let Some(s) = a.as_any().downcast_ref::<StringArray>() {
            return Some(
                (0..s.len())
                    .map(|i| (!s.is_null(i)).then(|| s.value(i).to_string()))
                    .collect(),
            );
        }
        if let Some(s) = a.as_any().downcast_ref::<LargeStringArray>() {
            return Some(
                (0..s.len())
                    .map(|i| (!s.is_null(i)).then(|| s.value(i).to_string()))
                    .collect(),
            );
        }
        None
    }
    if let Some(s) = strings(a) {
        return Some(s.into_iter().map(|x| x.into_iter().collect()).collect());
    }
    let lists: Vec<Option<ArrayRef>> = if let Some(l) = a.as_any().downcast_ref::<ListArray>() {
        (0..l.len())
            .map(|i| (!l.is_null(i)).then(|| l.value(i)))
            .collect()
    } else if let Some(l) = a.as_any().downcast_ref::<LargeListArray>() {
        (0..l.len())
            .map(|i| (!l.is_null(i)).then(|| l.value(i)))
            .collect()
    } else {
        return None;
    };
    let mut out = Vec::with_capacity(lists.len());
    for l in lists {
        match l {
            Some(v) => out.push(strings(v.as_ref())?.into_iter().flatten().collect()),
            None => out.push(Vec::new()),
        }
    }
    Some(out)
}

/// A numeric column (scalar, fixed-size list or list of numbers) as `dim` floats per row.
/// Ragged lists are padded with NaN to the longest row.
pub fn series_values(a: &dyn Array) -> Option<Series> {
    if let Some(v) = float_values(a) {
        return Some(Series {
            dim: 1,
            values: v
                .into_iter()
                .map(|x| x.map(|f| f as f32).unwrap_or(f32::NAN))
                .collect(),
        });
    }
    if let Some(l) = a.as_any().downcast_ref::<FixedSizeListArray>() {
        let dim = usize::try_from(l.value_length()).ok()?;
        let child = float_values(l.values().as_ref())?;
        let offset = l.offset() * dim;
        let mut values = Vec::with_capacity(l.len() * dim);
        for r in 0..l.len() {
            for d in 0..dim {
                let v = if l.is_null(r) {
                    None
                } else {
                    child.get(offset + r * dim + d).copied().flatten()
                };
                values.push(v.map(|f| f as f32).unwrap_or(f32::NAN));
            }
        }
        return Some(Series { dim, values });
    }
    let rows: Vec<Option<ArrayRef>> = if let Some(l) = a.as_any().downcast_ref::<ListArray>() {
        (0..l.len())
            .map(|i| (!l.is_null(i)).then(|| l.value(i)))
            .collect()
    } else if let Some(l) = a.as_any().downcast_ref::<LargeListArray>() {
        (0..l.len())
            .map(|i| (!l.is_null(i)).then(|| l.value(i)))
            .collect()
    } else {
        return None;
    };
    let mut parsed = Vec::with_capacity(rows.len());
    for r in rows {
        parsed.push(match r {
            Some(v) => float_values(v.as_ref())?,
            None => Vec::new(),
        });
    }
    let dim = parsed.iter().map(Vec::len).max().unwrap_or(0).max(1);
    let mut values = Vec::with_capacity(parsed.len() * dim);
    for r in parsed {
        for d in 0..dim {
            values.push(
                r.get(d)
                    .copied()
                    .flatten()
                    .map(|f| f as f32)
                    .unwrap_or(f32::NAN),
            );
        }
    }
    Some(Series { dim, values })
}

fn batch_ints(b: &RecordBatch, name: &str) -> Option<Vec<Option<i64>>> {
    b.column_by_name(name).and_then(|c| int_values(c.as_ref()))
}

fn batch_floats(b: &RecordBatch, name: &str) -> Option<Vec<Option<f64>>> {
    b.column_by_name(name)
        .and_then(|c| float_values(c.as_ref()))
}

impl Dataset {
    /// Open `root`: info, tasks and the episode list. Fast: never touches the data or videos
    /// unless the episodes metadata is missing (then the list is rebuilt from the data files).
    pub fn open(root: &Path) -> Result<Dataset, ReadError> {
        let info_path = root.join("meta/info.json");
        if !info_path.exists() {
            return Err(ReadError::invalid(
                &info_path,
                "does not exist",
                "point at the dataset folder (the one holding meta/info.json)",
            ));
        }
        let info = parse_info(&info_path, read_json(&info_path)?)?;
        let mut warnings = Vec::new();
        let tasks = match read_tasks(&root.join("meta/tasks.parquet")) {
            Ok(t) => t,
            Err(e) => {
                warnings.push(e.to_string());
                BTreeMap::new()
            }
        };
        let ep_files = parquet_files(&root.join("meta/episodes"));
        let mut episodes = Vec::new();
        let mut from_meta = true;
        for p in &ep_files {
            match read_episode_file(p, &info) {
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
                root.join("meta/episodes").display()
            ));
            from_meta = false;
        }
        if !from_meta {
            match episodes_from_data(root, &info, &tasks) {
                Ok(e) if !e.is_empty() => episodes = e,
                Ok(_) => {}
                Err(e) => warnings.push(e.to_string()),
            }
        }
        episodes.sort_by_key(|e| e.episode_index);
        Ok(Dataset {
            root: root.to_path_buf(),
            info,
            tasks,
            episodes,
            warnings,
        })
    }

    pub fn fps(&self) -> f64 {
        self.info.fps
    }

    pub fn total_frames(&self) -> u64 {
        self.episodes.iter().map(|e| e.length).sum()
    }

    pub fn episode(&self, episode_index: i64) -> Option<&EpisodeMeta> {
        self.episodes
            .iter()
            .find(|e| e.episode_index == episode_index)
    }

    pub fn data_file(&self, ep: &EpisodeMeta) -> PathBuf {
        self.root.join(format_template(
            &self.info.data_path,
            "",
            ep.data_chunk,
            ep.data_file,
        ))
    }

    pub fn video_file(&self, camera: &str, v: &VideoRef) -> PathBuf {
        let template = self
            .info
            .video_path
            .as_deref()
            .unwrap_or("videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4");
        self.root.join(format_template(
            template,
            camera,
            v.chunk_index,
            v.file_index,
        ))
    }

    /// Row groups of `path` that may hold global indices [from, to), from the `index` column's
    /// statistics (all row groups when they are missing).
    fn row_groups_for(
        &self,
        path: &Path,
        from: i64,
        to: i64,
    ) -> Result<Option<Vec<usize>>, ReadError> {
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
    pub fn load_episode(&self, ep: &EpisodeMeta) -> Result<EpisodeData, ReadError> {
        let path = self.data_file(ep);
        let names: Vec<&str> = self
            .info
            .features
            .iter()
            .filter(|f| matches!(f.kind, FeatureKind::Numeric { .. }))
            .map(|f| f.key.as_str())
            .collect();
        let rgs = self.row_groups_for(&path, ep.from_index, ep.to_index)?;
        let batches = read_columns(&path, &names, rgs)?;
        let mut data = EpisodeData {
            episode_index: ep.episode_index,
            ..Default::default()
        };
        for b in &batches {
            let keep = row_mask(b, ep);
            for name in &names {
                let Some(col) = b.column_by_name(name) else {
                    continue;
                };
                let Some(s) = series_values(col.as_ref()) else {
                    continue;
                };
                let entry = data.columns.entry(name.to_string()).or_insert(Series {
                    dim: s.dim,
                    values: Vec::new(),
                });
                if entry.dim != s.dim {
                    return Err(ReadError::invalid(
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
    pub fn load_frame(
        &self,
        ep: &EpisodeMeta,
        camera: &str,
        frame: usize,
    ) -> Result<Frame, ReadError> {
        let Some(feature) = self.info.feature(camera) else {
            return Err(ReadError::invalid(
                &self.root.join("meta/info.json"),
                format!("has no feature '{camera}'"),
                "pick a camera declared in info.json",
            ));
        };
        match feature.kind {
            FeatureKind::Video => {
                let Some(v) = ep.videos.get(camera) else {
                    return Err(ReadError::invalid(
                        &self.root.join("meta/episodes"),
                        format!(
                            "episode {} has no videos/{camera}/* columns",
                            ep.episode_index
                        ),
                        "regenerate the episodes metadata",
                    ));
                };
                let path = self.video_file(camera, v);
                let t = v.from_timestamp + frame as f64 / self.fps().max(1.0);
                decode_video_frame(&path, t, self.fps())
            }
            FeatureKind::Image => {
                let png = self.image_bytes(ep, camera, frame)?;
                decode_png(&self.data_file(ep), &png)
            }
            _ => Err(ReadError::invalid(
                &self.root.join("meta/info.json"),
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
    ) -> Result<Vec<u8>, ReadError> {
        let path = self.data_file(ep);
        let target = ep.from_index + frame as i64;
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
                return Err(ReadError::invalid(
                    &path,
                    format!("has no column '{camera}'"),
                    "image features must be stored in the data parquet as struct<bytes, path>",
                ));
            };
            for r in 0..b.num_rows() {
                let hit = match (&idx, &eidx, &fidx) {
                    (Some(i), _, _) => i[r] == Some(target),
                    (None, Some(e), Some(f)) => {
                        e[r] == Some(ep.episode_index) && f[r] == Some(frame as i64)
                    }
                    _ => false,
                };
                if hit {
                    return binary_at(col.as_ref(), r).ok_or_else(|| {
                        ReadError::invalid(
                            &path,
                            format!("column '{camera}' row {r} holds no image bytes"),
                            "image features must be struct<bytes: binary, path: string> with PNG bytes",
                        )
                    });
                }
            }
        }
        Err(ReadError::invalid(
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
        f: &mut dyn FnMut(&EpisodeMeta, EpisodeData),
    ) -> Result<(), ReadError> {
        let mut by_file: BTreeMap<(i64, i64), Vec<&EpisodeMeta>> = BTreeMap::new();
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
                    if let Some(s) = b
                        .column_by_name(name)
                        .and_then(|c| series_values(c.as_ref()))
                    {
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
                        Some(i) => i >= ep.from_index && i < ep.to_index,
                        None => epi[r] == Some(ep.episode_index),
                    })
                    .collect();
                let mut data = EpisodeData {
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
            .map(|i| matches!(i, Some(i) if *i >= ep.from_index && *i < ep.to_index))
            .collect()
    } else if let Some(e) = batch_ints(b, "episode_index") {
        e.iter().map(|i| *i == Some(ep.episode_index)).collect()
    } else {
        vec![false; b.num_rows()]
    }
}

fn binary_at(a: &dyn Array, r: usize) -> Option<Vec<u8>> {
    if let Some(s) = a.as_any().downcast_ref::<StructArray>() {
        let bytes = s.column_by_name("bytes")?;
        return binary_at(bytes.as_ref(), r);
    }
    if let Some(b) = a.as_any().downcast_ref::<BinaryArray>() {
        return (!b.is_null(r)).then(|| b.value(r).to_vec());
    }
    if let Some(b) = a.as_any().downcast_ref::<LargeBinaryArray>() {
        return (!b.is_null(r)).then(|| b.value(r).to_vec());
    }
    None
}

/// Decode PNG (or any format the `image` crate was built with) bytes to RGB8.
pub fn decode_png(source: &Path, bytes: &[u8]) -> Result<Frame, ReadError> {
    let img = image::load_from_memory(bytes).map_err(|e| {
        ReadError::invalid(
            source,
            format!("holds image bytes that do not decode ({e})"),
            "re-save the frame as PNG",
        )
    })?;
    let rgb = img.to_rgb8();
    Ok(Frame {
        width: rgb.width(),
        height: rgb.height(),
        rgb: rgb.into_raw(),
    })
}

/// Decode the frame shown at `t` seconds of `path` with ffmpeg (exact seek; lerobot's GOP of 2
/// keeps it cheap). The seek point sits half a frame early so rounding never skips a frame.
pub fn decode_video_frame(path: &Path, t: f64, fps: f64) -> Result<Frame, ReadError> {
    if !path.exists() {
        return Err(ReadError::invalid(
            path,
            "does not exist",
            "restore the video file or delete the episodes that reference it",
        ));
    }
    let half = if fps > 0.0 { 0.5 / fps } else { 0.0 };
    let seek = (t - half).max(0.0);
    let out = Command::new("ffmpeg")
        .args(["-nostdin", "-v", "error", "-ss"])
        .arg(format!("{seek:.6}"))
        .arg("-i")
        .arg(path)
        .args(["-frames:v", "1", "-f", "image2pipe", "-c:v", "png", "-"])
        .output()
        .map_err(|e| ReadError::Decode {
            path: path.to_path_buf(),
            time: t,
            message: format!("cannot run ffmpeg: {e}"),
        })?;
    if !out.status.success() || out.stdout.is_empty() {
        let msg = String::from_utf8_lossy(&out.stderr).trim().to_string();
        return Err(ReadError::Decode {
            path: path.to_path_buf(),
            time: t,
            message: if msg.is_empty() {
                "no frame at that time (past the end of the file?)".to_string()
            } else {
                msg.lines().last().unwrap_or_default().to_string()
            },
        });
    }
    decode_png(path, &out.stdout)
}

/// `meta/tasks.parquet` -> task_index -> task.
pub fn read_tasks(path: &Path) -> Result<BTreeMap<i64, String>, ReadError> {
    let batches = read_columns(path, &["task_index", "task", "__index_level_0__"], None)?;
    let mut out = BTreeMap::new();
    for b in &batches {
        let idx = batch_ints(b, "task_index").ok_or_else(|| {
            ReadError::invalid(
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
                ReadError::invalid(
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

/// The bookkeeping columns of one `meta/episodes/*/*.parquet` (never the stats columns).
pub fn read_episode_file(path: &Path, info: &Info) -> Result<Vec<EpisodeMeta>, ReadError> {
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
            ReadError::invalid(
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
            let mut videos = BTreeMap::new();
            for (k, [c, fi, ft, tt]) in &vids {
                if let (Some(c), Some(fi), Some(ft)) = (c[r], fi[r], ft[r]) {
                    videos.insert(
                        k.to_string(),
                        VideoRef {
                            chunk_index: c as i64,
                            file_index: fi as i64,
                            from_timestamp: ft,
                            to_timestamp: tt[r].unwrap_or(ft + length as f64 / info.fps.max(1.0)),
                        },
                    );
                }
            }
            out.push(EpisodeMeta {
                episode_index,
                tasks: tasks.get(r).cloned().unwrap_or_default(),
                length,
                data_chunk: dchunk[r].unwrap_or(0),
                data_file: dfile[r].unwrap_or(0),
                from_index,
                to_index,
                videos,
            });
        }
    }
    Ok(out)
}

/// Rebuild the episode list from the data files (when the episodes metadata is missing/broken).
fn episodes_from_data(
    root: &Path,
    info: &Info,
    tasks: &BTreeMap<i64, String>,
) -> Result<Vec<EpisodeMeta>, ReadError> {
    let mut by_ep: BTreeMap<i64, EpisodeMeta> = BTreeMap::new();
    for p in parquet_files(&root.join("data")) {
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
                let m = by_ep.entry(e).or_insert_with(|| EpisodeMeta {
                    episode_index: e,
                    tasks: Vec::new(),
                    length: 0,
                    data_chunk: chunk,
                    data_file: file,
                    from_index: idx[r].unwrap_or(0),
                    to_index: idx[r].unwrap_or(0),
                    videos: BTreeMap::new(),
                });
                m.length += 1;
                if let Some(i) = idx[r] {
                    m.from_index = m.from_index.min(i);
                    m.to_index = m.to_index.max(i + 1);
                }
                if let Some(t) = task[r].and_then(|t| tasks.get(&t)) {
                    if !m.tasks.contains(t) {
                        m.tasks.push(t.clone());
                    }
                }
            }
        }
    }
    // Videos without episodes metadata: assume lerobot's layout (one file, episodes in order).
    let fps = info.fps.max(1.0);
    for f in info.videos() {
        let mut off = 0u64;
        for m in by_ep.values_mut() {
            m.videos.insert(
                f.key.clone(),
                VideoRef {
                    chunk_index: 0,
                    file_index: 0,
                    from_timestamp: off as f64 / fps,
                    to_timestamp: (off + m.length) as f64 / fps,
                },
            );
            off += m.length;
        }
    }
    Ok(by_ep.into_values().collect())
}

/// (chunk, file) numbers from `.../chunk-XXX/file-YYY.ext`.
pub fn chunk_file_of(path: &Path) -> (i64, i64) {
    let num = |s: Option<&std::ffi::OsStr>, prefix: &str| {
        s.and_then(|x| x.to_str())
            .and_then(|x| x.split('.').next())
            .and_then(|x| x.strip_prefix(prefix))
            .and_then(|x| x.parse().ok())
            .unwrap_or(0)
    };
    let file = num(path.file_name(), "file-");
    let chunk = num(path.parent().and_then(Path::file_name), "chunk-");
    (chunk, file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn templates_expand_like_python_format() {
        assert_eq!(
            format_template(
                "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
                "cam",
                1,
                12
            ),
            "videos/cam/chunk-001/file-012.mp4"
        );
        assert_eq!(format_template("a{unknown}b{", "", 0, 0), "a{unknown}b{");
    }

    #[test]
    fn chunk_and_file_from_path() {
        assert_eq!(
            chunk_file_of(Path::new("data/chunk-002/file-010.parquet")),
            (2, 10)
        );
    }

    #[test]
    fn info_without_features_is_an_error_naming_the_file() {
        let e = parse_info(
            Path::new("x/meta/info.json"),
            serde_json::json!({"fps": 50}),
        )
        .unwrap_err();
        assert!(e.to_string().contains("x/meta/info.json"), "{e}");
        assert!(e.to_string().contains("features"), "{e}");
    }
}
