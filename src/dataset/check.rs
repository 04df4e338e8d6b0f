//! `untether dataset check`: the SPEC §4 rules that make the real lerobot loader fail, or —
//! worse — load silently wrong data. Each broken rule becomes one [`Problem`] naming the file,
//! what is wrong and how to fix it. Reads everything (data, episodes stats, ffprobe of every
//! video) but never writes, and never panics on malformed input: an unreadable file is a problem
//! like any other.

use super::read::{
    self, chunk_file_of, float_values, format_template, int_values, parquet_files, series_values,
    string_lists, FeatureKind, Info, Series, DEFAULT_KEYS,
};
use arrow_array::{Array, RecordBatch};
use arrow_schema::{DataType, Schema};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::process::Command;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// The loader fails or returns wrong data.
    Error,
    /// Loads, but not as lerobot writes it (or policies will be surprised).
    Warning,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Problem {
    pub severity: Severity,
    /// Stable rule id (`tasks-pandas-index`, `data-timestamps`, ...), documented in docs/REVIEW.md.
    pub rule: &'static str,
    /// Path relative to the dataset root.
    pub file: String,
    pub what: String,
    pub fix: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(
            f,
            "{sev}[{}] {}: {} (fix: {})",
            self.rule, self.file, self.what, self.fix
        )
    }
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct Report {
    pub problems: Vec<Problem>,
    pub episodes: usize,
    pub frames: usize,
}

impl Report {
    pub fn errors(&self) -> usize {
        self.problems
            .iter()
            .filter(|p| p.severity == Severity::Error)
            .count()
    }
    pub fn is_clean(&self) -> bool {
        self.errors() == 0
    }
    pub fn has_rule(&self, rule: &str) -> bool {
        self.problems.iter().any(|p| p.rule == rule)
    }
    fn push(
        &mut self,
        severity: Severity,
        rule: &'static str,
        file: impl Into<String>,
        what: impl Into<String>,
        fix: impl Into<String>,
    ) {
        // Many frames can break the same rule: keep one line per (rule, file).
        let file = file.into();
        if self
            .problems
            .iter()
            .any(|p| p.rule == rule && p.file == file)
        {
            return;
        }
        self.problems.push(Problem {
            severity,
            rule,
            file,
            what: what.into(),
            fix: fix.into(),
        });
    }
    fn err(
        &mut self,
        rule: &'static str,
        file: impl Into<String>,
        what: impl Into<String>,
        fix: impl Into<String>,
    ) {
        self.push(Severity::Error, rule, file, what, fix)
    }
    fn warn(
        &mut self,
        rule: &'static str,
        file: impl Into<String>,
        what: impl Into<String>,
        fix: impl Into<String>,
    ) {
        self.push(Severity::Warning, rule, file, what, fix)
    }
}

#[derive(Debug, Clone, Copy)]
pub struct CheckOptions {
    /// Probe every video with ffprobe (frame counts, pts, codec). On by default.
    pub videos: bool,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions { videos: true }
    }
}

const TS_TOL: f64 = 1e-4;
const STAT_NAMES: [&str; 10] = [
    "min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99",
];
const REQUIRED_INFO_KEYS: [&str; 11] = [
    "codebase_version",
    "fps",
    "features",
    "total_episodes",
    "total_frames",
    "total_tasks",
    "chunks_size",
    "data_files_size_in_mb",
    "video_files_size_in_mb",
    "data_path",
    "video_path",
];
const REGEN: &str = "regenerate the metadata with the writer that made the dataset, or re-record";

fn rel(root: &Path, p: &Path) -> String {
    p.strip_prefix(root)
        .unwrap_or(p)
        .to_string_lossy()
        .into_owned()
}

/// Check the dataset at `root`.
pub fn check(root: &Path, opts: CheckOptions) -> Report {
    let mut rep = Report::default();
    let info_path = root.join("meta/info.json");
    let info_file = "meta/info.json";
    let raw = match std::fs::read_to_string(&info_path) {
        Ok(t) => t,
        Err(e) => {
            rep.err(
                "info-missing",
                info_file,
                format!("cannot be read ({e})"),
                "point at the dataset folder (the one holding meta/info.json)",
            );
            return rep;
        }
    };
    let value: Value = match serde_json::from_str(&raw) {
        Ok(v) => v,
        Err(e) => {
            rep.err(
                "info-json",
                info_file,
                format!("is not valid JSON ({e})"),
                "restore meta/info.json from a backup or rewrite it",
            );
            return rep;
        }
    };
    let info = match read::parse_info(&info_path, value) {
        Ok(i) => i,
        Err(e) => {
            rep.err(
                "info-json",
                info_file,
                e.to_string(),
                "restore meta/info.json",
            );
            return rep;
        }
    };
    check_info(&mut rep, &info);
    let tasks = check_tasks(&mut rep, root, &info);
    let eps = check_episodes(&mut rep, root, &info, &tasks);
    let data = check_data(&mut rep, root, &info, &eps, &tasks);
    check_stats(&mut rep, root, &info, &eps, &data);
    if opts.videos {
        check_videos(&mut rep, root, &info, &eps);
    }
    rep.episodes = eps.rows.len();
    rep.frames = data.rows;
    rep
}

fn check_info(rep: &mut Report, info: &Info) {
    let f = "meta/info.json";
    let obj = info.raw.as_object();
    if info.codebase_version != "v3.0" {
        rep.err(
            "info-version",
            f,
            format!(
                "codebase_version is {:?}, not \"v3.0\"",
                info.codebase_version
            ),
            "convert the dataset with lerobot's v2.1→v3.0 converter",
        );
    }
    let missing: Vec<&str> = REQUIRED_INFO_KEYS
        .iter()
        .copied()
        .filter(|k| obj.map(|o| !o.contains_key(*k)).unwrap_or(true))
        .collect();
    if !missing.is_empty() {
        rep.warn(
            "info-keys",
            f,
            format!("missing keys {missing:?}"),
            "add them as lerobot writes them",
        );
    }
    let fps_ok = obj
        .and_then(|o| o.get("fps"))
        .and_then(Value::as_u64)
        .is_some_and(|v| v > 0);
    if !fps_ok {
        rep.err(
            "info-fps",
            f,
            format!(
                "fps is {}, not a positive integer",
                obj.and_then(|o| o.get("fps"))
                    .map(|v| v.to_string())
                    .unwrap_or("missing".into())
            ),
            "set \"fps\" to the recording rate, e.g. 50",
        );
    }
    for k in DEFAULT_KEYS {
        if info.feature(k).is_none() {
            rep.err(
                "info-default-features",
                f,
                format!("feature '{k}' is not declared"),
                "declare the five default features (timestamp float32, frame_index/episode_index/index/task_index int64)",
            );
        }
    }
    for feat in &info.features {
        if feat.key.contains('/') {
            rep.err(
                "info-feature-name",
                f,
                format!("feature name '{}' contains '/'", feat.key),
                "rename the feature ('/' separates the episodes stats columns)",
            );
        }
    }
    if info.videos().next().is_some() && info.video_path.is_none() {
        rep.err(
            "info-video-path",
            f,
            "has video features but video_path is null",
            "set video_path to \"videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4\"",
        );
    }
}

fn schema_meta_json(schema: &Schema, key: &str) -> Option<Value> {
    schema
        .metadata()
        .get(key)
        .and_then(|s| serde_json::from_str(s).ok())
}

fn read_all(
    rep: &mut Report,
    rule: &'static str,
    root: &Path,
    path: &Path,
    skip: &[&str],
) -> Option<(Schema, Vec<RecordBatch>)> {
    let file = rel(root, path);
    let builder = match read::open_parquet(path) {
        Ok(b) => b,
        Err(e) => {
            rep.err(rule, file, short(&e), "restore the file from a backup");
            return None;
        }
    };
    let schema = builder.schema().as_ref().clone();
    let names: Vec<&str> = schema
        .fields()
        .iter()
        .map(|f| f.name().as_str())
        .filter(|n| !skip.contains(n))
        .collect();
    drop(builder);
    match read::read_columns(path, &names, None) {
        Ok(b) => Some((schema, b)),
        Err(e) => {
            rep.err(rule, file, short(&e), "restore the file from a backup");
            None
        }
    }
}

/// A read error without the path (the problem line names the file already).
fn short(e: &read::ReadError) -> String {
    match e {
        read::ReadError::Io { message, .. } => format!("cannot be read ({message})"),
        read::ReadError::Parquet { message, .. } => {
            format!("is not a readable parquet file ({message}): truncated or corrupt")
        }
        other => other.to_string(),
    }
}

fn check_tasks(rep: &mut Report, root: &Path, info: &Info) -> BTreeMap<i64, String> {
    let path = root.join("meta/tasks.parquet");
    let f = "meta/tasks.parquet";
    let mut tasks = BTreeMap::new();
    if !path.exists() {
        rep.err(
            "tasks-missing",
            f,
            "does not exist",
            "write meta/tasks.parquet (task_index int64, task utf8, pandas index 'task')",
        );
        return tasks;
    }
    let Some((schema, batches)) = read_all(rep, "tasks-unreadable", root, &path, &[]) else {
        return tasks;
    };
    let ti = schema.field_with_name("task_index").ok();
    let tt = schema.field_with_name("task").ok();
    if ti
        .map(|x| x.data_type() != &DataType::Int64)
        .unwrap_or(true)
        || tt
            .map(|x| !matches!(x.data_type(), DataType::Utf8 | DataType::LargeUtf8))
            .unwrap_or(true)
    {
        rep.err(
            "tasks-columns",
            f,
            format!(
                "columns are {:?}, need task_index (int64) and task (utf8)",
                schema
                    .fields()
                    .iter()
                    .map(|x| format!("{}: {}", x.name(), x.data_type()))
                    .collect::<Vec<_>>()
            ),
            "rewrite tasks.parquet with exactly these two columns",
        );
    }
    let pandas_ok = schema_meta_json(&schema, "pandas")
        .and_then(|p| p.get("index_columns").cloned())
        .is_some_and(|v| v == serde_json::json!(["task"]));
    if !pandas_ok {
        rep.err(
            "tasks-pandas-index",
            f,
            "lacks pandas metadata index_columns [\"task\"]: lerobot then loads every task as the integer 0",
            "rewrite it from pandas with the task as index (df.set_index(\"task\").to_parquet(...)) or with untether's writer",
        );
    }
    match read::read_tasks(&path) {
        Ok(t) => tasks = t,
        Err(e) => rep.err("tasks-columns", f, e.to_string(), "rewrite tasks.parquet"),
    }
    let n: usize = batches.iter().map(|b| b.num_rows()).sum();
    let idx: Vec<i64> = tasks.keys().copied().collect();
    if idx != (0..n as i64).collect::<Vec<_>>() {
        rep.err(
            "tasks-index",
            f,
            format!("task_index values are {idx:?}, not 0..{n}"),
            "renumber tasks 0..T-1 and the data's task_index with them",
        );
    }
    if let Some(t) = info.total_tasks {
        if t as usize != n {
            rep.err(
                "totals-tasks",
                "meta/info.json",
                format!("total_tasks is {t} but tasks.parquet has {n} rows"),
                format!("set total_tasks to {n}"),
            );
        }
    }
    tasks
}

/// Everything `check` needs from the episodes metadata.
#[derive(Default)]
struct Episodes {
    rows: Vec<BTreeMap<String, Value>>,
    meta: Vec<read::EpisodeMeta>,
    /// Episodes file per row.
    files: Vec<String>,
}

fn cell_json(a: &dyn arrow_array::Array, r: usize) -> Value {
    if a.is_null(r) {
        return Value::Null;
    }
    let one = a.slice(r, 1);
    if let Some(v) = int_values(one.as_ref()) {
        if matches!(
            a.data_type(),
            DataType::Int8
                | DataType::Int16
                | DataType::Int32
                | DataType::Int64
                | DataType::UInt8
                | DataType::UInt16
                | DataType::UInt32
                | DataType::UInt64
        ) {
            return v[0].map(Value::from).unwrap_or(Value::Null);
        }
    }
    if let Some(v) = float_values(one.as_ref()) {
        return v[0].map(Value::from).unwrap_or(Value::Null);
    }
    if let Some(s) = string_lists(one.as_ref()) {
        if matches!(a.data_type(), DataType::Utf8 | DataType::LargeUtf8) {
            return s[0]
                .first()
                .cloned()
                .map(Value::from)
                .unwrap_or(Value::Null);
        }
        return Value::from(s[0].clone());
    }
    // Lists of numbers (stats): flatten nested lists.
    fn flat(a: &dyn arrow_array::Array, out: &mut Vec<Value>) -> bool {
        if let Some(v) = float_values(a) {
            out.extend(
                v.into_iter()
                    .map(|x| x.map(Value::from).unwrap_or(Value::Null)),
            );
            return true;
        }
        if let Some(l) = a.as_any().downcast_ref::<arrow_array::ListArray>() {
            return (0..l.len()).all(|i| flat(l.value(i).as_ref(), out));
        }
        if let Some(l) = a.as_any().downcast_ref::<arrow_array::FixedSizeListArray>() {
            return (0..l.len()).all(|i| flat(l.value(i).as_ref(), out));
        }
        if let Some(l) = a.as_any().downcast_ref::<arrow_array::LargeListArray>() {
            return (0..l.len()).all(|i| flat(l.value(i).as_ref(), out));
        }
        false
    }
    let mut out = Vec::new();
    if flat(one.as_ref(), &mut out) {
        Value::from(out)
    } else {
        Value::String(format!("<{}>", a.data_type()))
    }
}

fn check_episodes(
    rep: &mut Report,
    root: &Path,
    info: &Info,
    tasks: &BTreeMap<i64, String>,
) -> Episodes {
    let mut eps = Episodes::default();
    let files = parquet_files(&root.join("meta/episodes"));
    if files.is_empty() {
        rep.err(
            "episodes-missing",
            "meta/episodes",
            "has no chunk-*/file-*.parquet",
            REGEN,
        );
        return eps;
    }
    let video_keys: Vec<&str> = info.videos().map(|f| f.key.as_str()).collect();
    for path in &files {
        let file = rel(root, path);
        let Some((schema, batches)) = read_all(rep, "episodes-unreadable", root, path, &[]) else {
            continue;
        };
        // Required columns and their types.
        let mut required: Vec<(String, &str)> = vec![
            ("episode_index".into(), "int64"),
            ("tasks".into(), "list<utf8>"),
            ("length".into(), "int64"),
            ("data/chunk_index".into(), "int64"),
            ("data/file_index".into(), "int64"),
            ("dataset_from_index".into(), "int64"),
            ("dataset_to_index".into(), "int64"),
            ("meta/episodes/chunk_index".into(), "int64"),
            ("meta/episodes/file_index".into(), "int64"),
        ];
        for k in &video_keys {
            required.push((format!("videos/{k}/chunk_index"), "int64"));
            required.push((format!("videos/{k}/file_index"), "int64"));
            required.push((format!("videos/{k}/from_timestamp"), "float64"));
            required.push((format!("videos/{k}/to_timestamp"), "float64"));
        }
        let mut missing = Vec::new();
        for (name, ty) in &required {
            match schema.field_with_name(name) {
                Err(_) => missing.push(name.clone()),
                Ok(fld) => {
                    let ok = match *ty {
                        "int64" => fld.data_type() == &DataType::Int64,
                        "float64" => fld.data_type() == &DataType::Float64,
                        _ => match fld.data_type() {
                            DataType::List(c) | DataType::LargeList(c) => {
                                matches!(c.data_type(), DataType::Utf8 | DataType::LargeUtf8)
                            }
                            _ => false,
                        },
                    };
                    if !ok {
                        rep.err(
                            "episodes-column-type",
                            file.clone(),
                            format!(
                                "column '{name}' is {}, lerobot writes {ty}",
                                fld.data_type()
                            ),
                            REGEN,
                        );
                    }
                }
            }
        }
        if !missing.is_empty() {
            rep.err(
                "episodes-columns",
                file.clone(),
                format!("missing columns {missing:?}"),
                REGEN,
            );
        }
        for b in &batches {
            for r in 0..b.num_rows() {
                let mut row = BTreeMap::new();
                for (i, fld) in schema.fields().iter().enumerate() {
                    row.insert(fld.name().clone(), cell_json(b.column(i).as_ref(), r));
                }
                eps.rows.push(row);
                eps.files.push(file.clone());
            }
        }
        match read::read_episode_file(path, info) {
            Ok(mut m) => eps.meta.append(&mut m),
            Err(e) => rep.err("episodes-columns", file.clone(), e.to_string(), REGEN),
        }
    }
    let n = eps.rows.len();
    let order: Vec<i64> = eps
        .rows
        .iter()
        .map(|r| r.get("episode_index").and_then(Value::as_i64).unwrap_or(-1))
        .collect();
    if order != (0..n as i64).collect::<Vec<_>>() {
        let shown: Vec<i64> = order.iter().take(10).copied().collect();
        rep.err(
            "episodes-order",
            "meta/episodes",
            format!("episode_index rows are {shown:?}…, not 0..{n} in order"),
            "renumber episodes 0..N-1 (and the data's episode_index) in file order",
        );
    }
    if let Some(t) = info.total_episodes {
        if t as usize != n {
            rep.err(
                "totals-episodes",
                "meta/info.json",
                format!("total_episodes is {t} but the episodes metadata has {n} rows"),
                format!("set total_episodes to {n} (the loader otherwise tries the Hub)"),
            );
        }
    }
    let mut prev_to = 0i64;
    let mut total = 0i64;
    for (row, file) in eps.rows.iter().zip(&eps.files) {
        let g = |k: &str| row.get(k).and_then(Value::as_i64);
        let e = g("episode_index").unwrap_or(-1);
        let (from, to, len) = (g("dataset_from_index"), g("dataset_to_index"), g("length"));
        if let (Some(from), Some(to), Some(len)) = (from, to, len) {
            if from != prev_to || to - from != len {
                rep.err(
                    "episodes-contiguity",
                    file.clone(),
                    format!(
                        "episode {e}: dataset_from_index {from}, dataset_to_index {to}, length {len} (previous episode ended at {prev_to})"
                    ),
                    "episodes must tile the data: from = previous to, to - from = length",
                );
            }
            prev_to = to;
        }
        total += len.unwrap_or(0);
        if let (Some(c), Some(fi)) = (
            g("meta/episodes/chunk_index"),
            g("meta/episodes/file_index"),
        ) {
            let want = format!("meta/episodes/chunk-{c:03}/file-{fi:03}.parquet");
            if &want != file {
                rep.err(
                    "episodes-meta-pointer",
                    file.clone(),
                    format!("episode {e} says it lives in {want}"),
                    "set meta/episodes/chunk_index and file_index to the file holding the row",
                );
            }
        }
        match row.get("tasks") {
            Some(Value::Array(a)) if a.iter().all(Value::is_string) => {
                for t in a.iter().filter_map(Value::as_str) {
                    if !tasks.is_empty() && !tasks.values().any(|x| x == t) {
                        rep.err(
                            "episodes-tasks",
                            file.clone(),
                            format!(
                                "episode {e} has task {t:?}, which is not in meta/tasks.parquet"
                            ),
                            "add the task to tasks.parquet or fix the episode's tasks",
                        );
                    }
                }
            }
            Some(v) if !v.is_null() => rep.err(
                "episodes-column-type",
                file.clone(),
                format!("episode {e}: tasks is {v}, not a list of strings"),
                REGEN,
            ),
            _ => {}
        }
    }
    if let Some(t) = info.total_frames {
        if total != t as i64 && n > 0 {
            rep.err(
                "totals-frames",
                "meta/info.json",
                format!("total_frames is {t} but the episodes' lengths sum to {total}"),
                "set total_frames to the number of data rows".to_string(),
            );
        }
    }
    if let Some(s) = info.raw.get("splits").and_then(|s| s.get("train")) {
        if s.as_str() != Some(&format!("0:{n}")) {
            rep.warn(
                "info-splits",
                "meta/info.json",
                format!("splits.train is {s}, not \"0:{n}\""),
                format!("set splits.train to \"0:{n}\""),
            );
        }
    }
    eps
}

/// The data, concatenated in path order.
#[derive(Default)]
struct Data {
    rows: usize,
    columns: BTreeMap<String, Series>,
    /// Data file of every row.
    file_of_row: Vec<u32>,
    files: Vec<String>,
    /// Global positions of each episode's rows (by the data's episode_index).
    ep_rows: BTreeMap<i64, Vec<usize>>,
    /// Some data file could not be read: row-level comparisons would only repeat that.
    incomplete: bool,
}

fn expected_type(dtype: &str, shape: &[usize]) -> Option<DataType> {
    let scalar = match dtype {
        "float32" => DataType::Float32,
        "float64" => DataType::Float64,
        "int64" => DataType::Int64,
        "int32" => DataType::Int32,
        "int16" => DataType::Int16,
        "int8" => DataType::Int8,
        "uint8" => DataType::UInt8,
        "bool" => DataType::Boolean,
        _ => return None,
    };
    Some(scalar)
        .map(|s| (s, shape))
        .and_then(|(s, shape)| match shape {
            [1] | [] => Some(s),
            [n] => Some(DataType::FixedSizeList(
                std::sync::Arc::new(arrow_schema::Field::new("element", s, true)),
                *n as i32,
            )),
            _ => None,
        })
}

fn same_type(a: &DataType, b: &DataType) -> bool {
    match (a, b) {
        (DataType::FixedSizeList(x, n), DataType::FixedSizeList(y, m)) => {
            n == m && x.data_type() == y.data_type()
        }
        _ => a == b,
    }
}

fn check_data(
    rep: &mut Report,
    root: &Path,
    info: &Info,
    eps: &Episodes,
    tasks: &BTreeMap<i64, String>,
) -> Data {
    let mut data = Data::default();
    let files = parquet_files(&root.join("data"));
    if files.is_empty() {
        rep.err(
            "data-missing",
            "data",
            "has no chunk-*/file-*.parquet",
            "restore the data files",
        );
        return data;
    }
    let image_keys: Vec<&str> = info
        .features
        .iter()
        .filter(|f| f.kind == FeatureKind::Image)
        .map(|f| f.key.as_str())
        .collect();
    for path in &files {
        let file = rel(root, path);
        let Some((schema, batches)) = read_all(rep, "data-unreadable", root, path, &image_keys)
        else {
            data.incomplete = true;
            continue;
        };
        if !schema.metadata().contains_key("huggingface") {
            rep.warn(
                "data-hf-metadata",
                file.clone(),
                "has no 'huggingface' schema metadata",
                "write it as lerobot does (datasets features JSON); the loader falls back to info.json",
            );
        }
        for feat in &info.features {
            let present = schema.field_with_name(&feat.key).ok();
            match (&feat.kind, present) {
                (FeatureKind::Video, Some(_)) => rep.err(
                    "data-columns",
                    file.clone(),
                    format!("holds video feature '{}' as a column", feat.key),
                    "drop the column: video frames live in videos/",
                ),
                (FeatureKind::Video, None) => {}
                (_, None) => rep.err(
                    "data-columns",
                    file.clone(),
                    format!("has no column for feature '{}'", feat.key),
                    "data columns must be exactly the non-video features of info.json",
                ),
                (FeatureKind::Numeric { .. }, Some(fld)) => {
                    if let Some(want) = expected_type(&feat.dtype, &feat.shape) {
                        let got = fld.data_type();
                        let list_ok = matches!((got, &want), (DataType::List(c), DataType::FixedSizeList(w, _)) if c.data_type() == w.data_type());
                        if list_ok {
                            rep.warn(
                                "data-types",
                                file.clone(),
                                format!(
                                    "column '{}' is {got}; lerobot writes fixed_size_list",
                                    feat.key
                                ),
                                "write [n] features as FixedSizeList<Float32>[n]",
                            );
                        } else if !same_type(got, &want) {
                            rep.err(
                                "data-types",
                                file.clone(),
                                format!(
                                    "column '{}' is {got} but info.json declares {} {:?}",
                                    feat.key, feat.dtype, feat.shape
                                ),
                                "write the column with the declared dtype/shape ([n] → FixedSizeList<Float32>[n], [1] → scalar) or fix info.json",
                            );
                        }
                    }
                }
                (FeatureKind::Image, Some(fld)) => {
                    if !matches!(
                        fld.data_type(),
                        DataType::Struct(_) | DataType::Binary | DataType::LargeBinary
                    ) {
                        rep.err(
                            "data-types",
                            file.clone(),
                            format!("image column '{}' is {}", feat.key, fld.data_type()),
                            "store images as struct<bytes: binary, path: string> holding PNG bytes",
                        );
                    }
                }
                (FeatureKind::Other, Some(_)) => {}
            }
        }
        for fld in schema.fields() {
            if info.feature(fld.name()).is_none() && !fld.name().starts_with("__index_level") {
                rep.err(
                    "data-columns",
                    file.clone(),
                    format!(
                        "has column '{}' that info.json does not declare",
                        fld.name()
                    ),
                    "declare it as a feature in info.json or drop the column",
                );
            }
        }
        let fidx = data.files.len() as u32;
        data.files.push(file.clone());
        let mut n_rows = 0;
        for b in &batches {
            n_rows += b.num_rows();
            for feat in info
                .features
                .iter()
                .filter(|f| matches!(f.kind, FeatureKind::Numeric { .. }))
            {
                let Some(col) = b.column_by_name(&feat.key) else {
                    continue;
                };
                let Some(s) = series_values(col.as_ref()) else {
                    continue;
                };
                let start = data.rows;
                let e = data
                    .columns
                    .entry(feat.key.clone())
                    .or_insert_with(|| Series {
                        dim: s.dim,
                        values: vec![f32::NAN; start * s.dim],
                    });
                if e.dim != s.dim {
                    rep.err(
                        "data-types",
                        file.clone(),
                        format!(
                            "column '{}' has {} values per row, earlier files {}",
                            feat.key, s.dim, e.dim
                        ),
                        "every file must use the declared shape",
                    );
                    continue;
                }
                e.values.resize(start * e.dim, f32::NAN);
                e.values.extend(s.values);
            }
            data.rows += b.num_rows();
        }
        data.file_of_row.extend(std::iter::repeat_n(fidx, n_rows));
        // Bring columns missing from this file up to length.
        for s in data.columns.values_mut() {
            s.values.resize(data.rows * s.dim, f32::NAN);
        }
    }
    if data.incomplete {
        return data;
    }
    let col = |k: &str| data.columns.get(k).filter(|s| s.dim == 1);
    // Global index continuity, in path order.
    if let Some(idx) = col("index") {
        if let Some(r) = (0..data.rows).find(|&r| idx.values[r] as i64 != r as i64) {
            let f = &data.files[data.file_of_row[r] as usize];
            rep.err(
                "data-index",
                f.clone(),
                format!("row {r} (in path order across data files) has index {}, expected {r}", idx.values[r]),
                "rows must be in global index order across files sorted by path; renumber index 0..N-1",
            );
        }
    }
    if let Some(t) = info.total_frames {
        if t as usize != data.rows {
            rep.err(
                "totals-frames",
                "meta/info.json",
                format!(
                    "total_frames is {t} but the data files hold {} rows",
                    data.rows
                ),
                format!(
                    "set total_frames to {} (the loader otherwise tries the Hub)",
                    data.rows
                ),
            );
        }
    }
    if let Some(e) = col("episode_index") {
        for r in 0..data.rows {
            data.ep_rows.entry(e.values[r] as i64).or_default().push(r);
        }
    }
    let fps = info.fps;
    for (m, row) in eps.meta.iter().zip(&eps.rows) {
        let want = format_template(&info.data_path, "", m.data_chunk, m.data_file);
        let rows = data
            .ep_rows
            .get(&m.episode_index)
            .cloned()
            .unwrap_or_default();
        let files_of: Vec<&str> = {
            let mut v: Vec<&str> = rows
                .iter()
                .map(|&r| data.files[data.file_of_row[r] as usize].as_str())
                .collect();
            v.dedup();
            v
        };
        let contiguous = rows.windows(2).all(|w| w[1] == w[0] + 1);
        if rows.len() as u64 != m.length || files_of != [want.as_str()] || !contiguous {
            rep.err(
                "data-episode-rows",
                want.clone(),
                format!(
                    "episode {}: metadata says {} rows in {want}, data has {} rows in {files_of:?}{}",
                    m.episode_index,
                    m.length,
                    rows.len(),
                    if contiguous { "" } else { ", not contiguous" }
                ),
                "rewrite the episode's rows contiguously in the file its metadata names",
            );
        }
        let _ = row;
        let ts = col("timestamp");
        let fi = col("frame_index");
        let ti = col("task_index");
        for (pos, &r) in rows.iter().enumerate() {
            let file = &data.files[data.file_of_row[r] as usize];
            if let Some(fi) = fi {
                if fi.values[r] as i64 != pos as i64 {
                    rep.err(
                        "data-frame-index",
                        file.clone(),
                        format!(
                            "episode {} row {pos} has frame_index {}",
                            m.episode_index, fi.values[r]
                        ),
                        "frame_index must count 0..length-1 within each episode",
                    );
                }
            }
            if let (Some(ts), Some(fi)) = (ts, fi) {
                let want = fi.values[r] as f64 / fps.max(1.0);
                let got = ts.values[r] as f64;
                if !((got - want).abs() <= TS_TOL) {
                    rep.err(
                        "data-timestamps",
                        file.clone(),
                        format!(
                            "episode {} frame {}: timestamp {got:.6} ≠ frame_index/fps = {want:.6} (tolerance 1e-4 s)",
                            m.episode_index, fi.values[r]
                        ),
                        "write timestamp = frame_index / fps exactly (the loader rejects the dataset otherwise)",
                    );
                }
            }
            if let Some(ti) = ti {
                let t = ti.values[r] as i64;
                match tasks.get(&t) {
                    None if !tasks.is_empty() => rep.err(
                        "data-task-index",
                        file.clone(),
                        format!("episode {}: task_index {t} is not in meta/tasks.parquet", m.episode_index),
                        "renumber task_index to the rows of tasks.parquet",
                    ),
                    Some(name) if !m.tasks.is_empty() && !m.tasks.contains(name) => rep.err(
                        "data-task-index",
                        file.clone(),
                        format!(
                            "episode {}: task_index {t} ({name:?}) is not one of the episode's tasks {:?}",
                            m.episode_index, m.tasks
                        ),
                        "fix task_index or the episode's tasks",
                    ),
                    _ => {}
                }
            }
        }
    }
    data
}

#[derive(Debug, Clone)]
struct Moments {
    min: Vec<f64>,
    max: Vec<f64>,
    mean: Vec<f64>,
    std: Vec<f64>,
    count: usize,
}

fn moments(s: &Series, rows: &[usize]) -> Option<Moments> {
    if rows.is_empty() || s.dim == 0 {
        return None;
    }
    let d = s.dim;
    let mut min = vec![f64::INFINITY; d];
    let mut max = vec![f64::NEG_INFINITY; d];
    let mut sum = vec![0.0; d];
    for &r in rows {
        for (i, &v) in s.row(r).iter().enumerate() {
            let v = v as f64;
            min[i] = min[i].min(v);
            max[i] = max[i].max(v);
            sum[i] += v;
        }
    }
    let n = rows.len() as f64;
    let mean: Vec<f64> = sum.iter().map(|x| x / n).collect();
    let mut var = vec![0.0; d];
    for &r in rows {
        for (i, &v) in s.row(r).iter().enumerate() {
            var[i] += (v as f64 - mean[i]).powi(2);
        }
    }
    Some(Moments {
        min,
        max,
        mean,
        std: var.iter().map(|v| (v / n).sqrt()).collect(),
        count: rows.len(),
    })
}

fn flat_numbers(v: &Value, out: &mut Vec<f64>) {
    match v {
        Value::Number(n) => out.push(n.as_f64().unwrap_or(f64::NAN)),
        Value::Array(a) => a.iter().for_each(|x| flat_numbers(x, out)),
        _ => out.push(f64::NAN),
    }
}

/// Compare stored stats (name -> value) with the data; returns what is off, if anything.
fn compare(stored: &dyn Fn(&str) -> Option<Value>, m: &Moments) -> Vec<String> {
    let mut bad = Vec::new();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-4 + 1e-4 * b.abs();
    for (name, want) in [
        ("min", &m.min),
        ("max", &m.max),
        ("mean", &m.mean),
        ("std", &m.std),
    ] {
        let Some(v) = stored(name) else {
            bad.push(format!("missing '{name}'"));
            continue;
        };
        let mut got = Vec::new();
        flat_numbers(&v, &mut got);
        if got.len() != want.len() {
            bad.push(format!(
                "{name} has {} values, data has {}",
                got.len(),
                want.len()
            ));
            continue;
        }
        if let Some(i) = (0..got.len()).find(|&i| !close(got[i], want[i])) {
            bad.push(format!(
                "{name}[{i}] stored {:.6} data {:.6}",
                got[i], want[i]
            ));
        }
    }
    match stored("count") {
        None => bad.push("missing 'count'".into()),
        Some(v) => {
            let mut c = Vec::new();
            flat_numbers(&v, &mut c);
            if c.first().map(|&x| x as usize) != Some(m.count) {
                bad.push(format!("count stored {:?} data {}", c.first(), m.count));
            }
        }
    }
    for q in ["q01", "q10", "q50", "q90", "q99"] {
        let Some(v) = stored(q) else {
            bad.push(format!("missing '{q}'"));
            continue;
        };
        let mut got = Vec::new();
        flat_numbers(&v, &mut got);
        let ok = got.len() == m.min.len()
            && got.iter().enumerate().all(|(i, &x)| {
                let span = (m.max[i] - m.min[i]).max(1e-6);
                x >= m.min[i] - 0.05 * span - 1e-6 && x <= m.max[i] + 0.05 * span + 1e-6
            });
        if !ok {
            bad.push(format!("{q} outside [min, max]"));
        }
    }
    bad
}

fn check_stats(rep: &mut Report, root: &Path, info: &Info, eps: &Episodes, data: &Data) {
    let f = "meta/stats.json";
    let path = root.join(f);
    let recompute = "recompute the stats from the data (population std, pooled over episodes)";
    let bookkeeping = ["index", "episode_index", "task_index"];
    match std::fs::read_to_string(&path) {
        Err(_) => rep.warn(
            "stats-missing",
            f,
            "does not exist (lerobot loads, but policies need it to normalise)",
            recompute,
        ),
        Ok(text) => match serde_json::from_str::<Value>(&text) {
            Err(e) => rep.err(
                "stats-json",
                f,
                format!("is not valid JSON ({e})"),
                recompute,
            ),
            Ok(stats) => {
                for feat in &info.features {
                    if feat.kind == FeatureKind::Other {
                        continue;
                    }
                    let Some(entry) = stats.get(&feat.key) else {
                        rep.warn(
                            "stats-feature-missing",
                            f,
                            format!("has no entry for '{}'", feat.key),
                            recompute,
                        );
                        continue;
                    };
                    if feat.is_camera() {
                        let mut bad = Vec::new();
                        for s in ["min", "max", "mean", "std"] {
                            let mut v = Vec::new();
                            if let Some(x) = entry.get(s) {
                                flat_numbers(x, &mut v);
                            }
                            let shaped = entry.get(s).and_then(Value::as_array).is_some_and(|a| {
                                a.iter().all(|c| {
                                    c.as_array().is_some_and(|r| {
                                        r.len() == 1
                                            && r[0].as_array().is_some_and(|x| x.len() == 1)
                                    })
                                })
                            });
                            if !shaped || v.iter().any(|x| !(*x >= -1e-6 && *x <= 1.0 + 1e-6)) {
                                bad.push(s);
                            }
                        }
                        if !bad.is_empty() {
                            rep.err(
                                "stats-camera",
                                f,
                                format!("'{}' stats {bad:?} are not per-channel (C,1,1) values in [0,1]", feat.key),
                                recompute,
                            );
                        }
                        continue;
                    }
                    let Some(s) = data.columns.get(&feat.key) else {
                        continue;
                    };
                    let all: Vec<usize> = (0..data.rows).collect();
                    let Some(m) = moments(s, &all) else { continue };
                    let bad = compare(&|n| entry.get(n).cloned(), &m);
                    if !bad.is_empty() {
                        let what =
                            format!("'{}' does not match the data: {}", feat.key, bad.join("; "));
                        if bookkeeping.contains(&feat.key.as_str()) {
                            rep.warn("stats-values", f, what, recompute);
                        } else {
                            rep.err("stats-values", f, what, recompute);
                        }
                    }
                }
            }
        },
    }
    // Per-episode stats/* columns.
    for (row, (m, file)) in eps.rows.iter().zip(eps.meta.iter().zip(&eps.files)) {
        let Some(rows) = data.ep_rows.get(&m.episode_index) else {
            continue;
        };
        for feat in info
            .features
            .iter()
            .filter(|f| matches!(f.kind, FeatureKind::Numeric { .. }))
        {
            let Some(s) = data.columns.get(&feat.key) else {
                continue;
            };
            if !row.contains_key(&format!("stats/{}/mean", feat.key)) {
                rep.warn(
                    "episodes-stats-missing",
                    file.clone(),
                    format!("no stats/{}/* columns", feat.key),
                    recompute,
                );
                continue;
            }
            let Some(mo) = moments(s, rows) else { continue };
            let bad = compare(
                &|n| row.get(&format!("stats/{}/{n}", feat.key)).cloned(),
                &mo,
            );
            if !bad.is_empty() {
                let what = format!(
                    "episode {} stats/{} does not match its data: {}",
                    m.episode_index,
                    feat.key,
                    bad.join("; ")
                );
                if bookkeeping.contains(&feat.key.as_str()) {
                    rep.warn("episodes-stats", file.clone(), what, recompute);
                } else {
                    rep.err("episodes-stats", file.clone(), what, recompute);
                }
            }
        }
    }
    let _ = STAT_NAMES;
}

/// What ffprobe says about a video file.
#[derive(Debug, Clone, Default)]
pub struct Probe {
    pub codec: String,
    pub pix_fmt: String,
    pub width: u64,
    pub height: u64,
    /// Presentation times of every packet, sorted, in seconds.
    pub pts: Vec<f64>,
}

/// Run ffprobe on `path` (packets only, no decoding: fast).
pub fn probe_video(path: &Path) -> Result<Probe, String> {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
        .arg("stream=codec_name,pix_fmt,width,height,time_base:packet=pts")
        .args(["-of", "json"])
        .arg(path)
        .output()
        .map_err(|e| format!("cannot run ffprobe: {e}"))?;
    if !out.status.success() {
        let msg = String::from_utf8_lossy(&out.stderr);
        return Err(msg.lines().last().unwrap_or("ffprobe failed").to_string());
    }
    let v: Value =
        serde_json::from_slice(&out.stdout).map_err(|e| format!("ffprobe output: {e}"))?;
    let Some(st) = v.get("streams").and_then(|s| s.get(0)) else {
        return Err("no video stream".into());
    };
    let tb = st
        .get("time_base")
        .and_then(Value::as_str)
        .and_then(|s| s.split_once('/'))
        .and_then(|(a, b)| Some(a.parse::<f64>().ok()? / b.parse::<f64>().ok()?))
        .unwrap_or(0.0);
    let mut pts: Vec<f64> = v
        .get("packets")
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(|p| p.get("pts").and_then(Value::as_i64))
                .map(|p| p as f64 * tb)
                .collect()
        })
        .unwrap_or_default();
    pts.sort_by(f64::total_cmp);
    Ok(Probe {
        codec: st
            .get("codec_name")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string(),
        pix_fmt: st
            .get("pix_fmt")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string(),
        width: st.get("width").and_then(Value::as_u64).unwrap_or(0),
        height: st.get("height").and_then(Value::as_u64).unwrap_or(0),
        pts,
    })
}

fn check_videos(rep: &mut Report, root: &Path, info: &Info, eps: &Episodes) {
    let fps = info.fps.max(1.0);
    let template = info.video_path.clone().unwrap_or_else(|| {
        "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4".into()
    });
    for feat in info.videos() {
        let mut by_file: BTreeMap<(i64, i64), Vec<&read::EpisodeMeta>> = BTreeMap::new();
        for m in &eps.meta {
            if let Some(v) = m.videos.get(&feat.key) {
                by_file
                    .entry((v.chunk_index, v.file_index))
                    .or_default()
                    .push(m);
            }
        }
        for ((c, fi), mut list) in by_file {
            let file = format_template(&template, &feat.key, c, fi);
            let path = root.join(&file);
            if !path.exists() {
                rep.err(
                    "video-missing",
                    file,
                    format!("does not exist but {} episode(s) reference it", list.len()),
                    "restore the video or delete the episodes that use it",
                );
                continue;
            }
            list.sort_by(|a, b| {
                let fa = a
                    .videos
                    .get(&feat.key)
                    .map(|v| v.from_timestamp)
                    .unwrap_or(0.0);
                let fb = b
                    .videos
                    .get(&feat.key)
                    .map(|v| v.from_timestamp)
                    .unwrap_or(0.0);
                fa.total_cmp(&fb)
            });
            let mut end = 0i64;
            for m in &list {
                let Some(v) = m.videos.get(&feat.key) else {
                    continue;
                };
                let start = (v.from_timestamp * fps).round() as i64;
                if !((v.from_timestamp * fps - start as f64).abs() <= 0.01) {
                    rep.err(
                        "video-offsets",
                        file.clone(),
                        format!(
                            "episode {}: from_timestamp {} is not a multiple of 1/fps",
                            m.episode_index, v.from_timestamp
                        ),
                        "from_timestamp must be (frames before the episode in this file) / fps",
                    );
                }
                let span = v.to_timestamp - v.from_timestamp;
                if !((span - m.length as f64 / fps).abs() <= 0.5 / fps) {
                    rep.err(
                        "video-offsets",
                        file.clone(),
                        format!(
                            "episode {}: to_timestamp - from_timestamp = {span:.4} s but length/fps = {:.4} s",
                            m.episode_index,
                            m.length as f64 / fps
                        ),
                        "set to_timestamp = from_timestamp + length / fps",
                    );
                }
                if start < end {
                    rep.err(
                        "video-offsets",
                        file.clone(),
                        format!(
                            "episode {} overlaps the previous episode's frames",
                            m.episode_index
                        ),
                        "episodes in a video file must not share frames",
                    );
                }
                end = end.max(start + m.length as i64);
            }
            let probe = match probe_video(&path) {
                Ok(p) => p,
                Err(e) => {
                    rep.err(
                        "video-unreadable",
                        file,
                        format!("ffprobe cannot read it ({e})"),
                        "restore the video file (truncated or corrupt)",
                    );
                    continue;
                }
            };
            if (probe.pts.len() as i64) < end {
                rep.err(
                    "video-frames",
                    file.clone(),
                    format!(
                        "has {} frames but the episodes reference {end}",
                        probe.pts.len()
                    ),
                    "re-encode the video with every frame, or fix from/to_timestamp",
                );
            } else if probe.pts.len() as i64 > end {
                rep.warn(
                    "video-frames",
                    file.clone(),
                    format!(
                        "has {} frames, {} more than referenced",
                        probe.pts.len(),
                        probe.pts.len() as i64 - end
                    ),
                    "harmless, but lerobot writes exactly the referenced frames",
                );
            }
            let step = 1.0 / fps;
            if let Some(w) = probe
                .pts
                .windows(2)
                .find(|w| !((w[1] - w[0] - step).abs() <= 1e-4))
            {
                rep.err(
                    "video-pts",
                    file.clone(),
                    format!(
                        "frame times jump from {:.4} to {:.4} s (want steps of 1/fps = {step:.4})",
                        w[0], w[1]
                    ),
                    "encode at constant frame rate with pts k/fps",
                );
            }
            if let Some(first) = probe.pts.first() {
                if first.abs() > 1e-4 {
                    rep.err(
                        "video-pts",
                        file.clone(),
                        format!("first frame at {first:.4} s, not 0"),
                        "encode with pts starting at 0",
                    );
                }
            }
            let declared = feat
                .video_info
                .as_ref()
                .and_then(|v| v.get("video.codec"))
                .and_then(Value::as_str);
            if let Some(d) = declared {
                if d != probe.codec {
                    rep.err(
                        "video-codec",
                        "meta/info.json",
                        format!(
                            "'{}' declares video.codec {d:?} but {file} is {:?}",
                            feat.key, probe.codec
                        ),
                        format!("set video.codec to the canonical name {:?}", probe.codec),
                    );
                }
            }
            if probe.pix_fmt != "yuv420p" {
                rep.warn(
                    "video-pix-fmt",
                    file.clone(),
                    format!("pixel format {}, lerobot writes yuv420p", probe.pix_fmt),
                    "re-encode with -pix_fmt yuv420p",
                );
            }
            if let Some((h, w)) = feat.frame_size() {
                if probe.width as usize != w || probe.height as usize != h {
                    rep.err(
                        "video-size",
                        file.clone(),
                        format!(
                            "is {}x{} but info.json says {w}x{h}",
                            probe.width, probe.height
                        ),
                        "fix the feature's shape in info.json",
                    );
                }
            }
            let _ = chunk_file_of(&path);
        }
    }
}

/// Render a report as lines of text (one per problem) plus a summary.
pub fn render_text(rep: &Report) -> String {
    let mut out = String::new();
    for p in &rep.problems {
        out.push_str(&p.to_string());
        out.push('\n');
    }
    let warnings = rep.problems.len() - rep.errors();
    out.push_str(&format!(
        "{}: {} episodes, {} frames, {} error(s), {warnings} warning(s)\n",
        if rep.is_clean() { "ok" } else { "FAIL" },
        rep.episodes,
        rep.frames,
        rep.errors()
    ));
    out
}

/// `untether dataset check DIR [--json]`: prints the report, returns the exit code (0 clean, 1 not).
pub fn run_cli(dir: &Path, json: bool) -> anyhow::Result<i32> {
    let rep = check(dir, CheckOptions::default());
    if json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        print!("{}", render_text(&rep));
    }
    Ok(if rep.is_clean() { 0 } else { 1 })
}
