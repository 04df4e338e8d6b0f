//! `untether dataset check`: the SPEC §4 rules that make the real lerobot loader fail, or —
//! worse — load silently wrong data. Each broken rule becomes one [`Problem`] naming the file,
//! what is wrong and how to fix it. Reads everything (every page of every parquet, every PNG frame
//! and every video frame decoded, unless `CheckOptions::decode` is off: `--quick`) but never
//! writes, and never panics on malformed input: an unreadable file is a problem like any other.
//! Errors are what lerobot fails on or reads wrongly; warnings what it reads correctly but does not
//! write (the corpus test `tests/suite/check_corpus.rs` holds check to the real loader's verdict).
//!
//! This file holds the report types, the entry point and the helpers every rule family shares; each
//! family has its own file (`info`, `tasks`, `episodes`, `data`, `stats`, `videos`), in the order
//! they run. Printing and exit codes live in the binary (`app::dataset`).

mod data;
mod episodes;
mod images;
mod info;
mod stats;
mod tasks;
mod videos;

use super::columns::{open_parquet, read_columns};
use super::error::DatasetError;
use super::layout::{Layout, INFO};
use super::meta::{Info, Parse};
use arrow_array::RecordBatch;
use arrow_schema::Schema;
use serde::Serialize;
use serde_json::Value;
use std::fmt;
use std::path::Path;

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
    /// Every video frame and every PNG frame was decoded (false with `--quick`: a damaged frame
    /// can then pass).
    pub decoded: bool,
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
    pub(super) fn push(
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
    pub(super) fn err(
        &mut self,
        rule: &'static str,
        file: impl Into<String>,
        what: impl Into<String>,
        fix: impl Into<String>,
    ) {
        self.push(Severity::Error, rule, file, what, fix)
    }
    pub(super) fn warn(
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
    /// Probe every video (sample tables or ffprobe: frame counts, pts, codec). On by default.
    pub videos: bool,
    /// Decode every video frame (ffmpeg) and every PNG frame of image features: what `dataset check`
    /// does unless `--quick`. Off by default: the edit commands verify their result and review checks
    /// in the background without it (an edit copies packets it has read; decoding three 55-minute
    /// videos would take minutes), and only the PNG headers are read.
    pub decode: bool,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions {
            videos: true,
            decode: false,
        }
    }
}

impl CheckOptions {
    /// Everything, every frame decoded (`untether dataset check` without `--quick`).
    pub fn full() -> Self {
        CheckOptions {
            decode: true,
            ..CheckOptions::default()
        }
    }
}

pub(super) const TS_TOL: f64 = 1e-4;
pub(super) const REGEN: &str =
    "regenerate the metadata with the writer that made the dataset, or re-record";

pub(super) fn rel(root: &Path, p: &Path) -> String {
    p.strip_prefix(root)
        .unwrap_or(p)
        .to_string_lossy()
        .into_owned()
}

pub(super) fn schema_meta_json(schema: &Schema, key: &str) -> Option<Value> {
    schema
        .metadata()
        .get(key)
        .and_then(|s| serde_json::from_str(s).ok())
}

pub(super) fn read_all(
    rep: &mut Report,
    rule: &'static str,
    root: &Path,
    path: &Path,
    skip: &[&str],
) -> Option<(Schema, Vec<RecordBatch>)> {
    let file = rel(root, path);
    let builder = match open_parquet(path) {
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
    match read_columns(path, &names, None) {
        Ok(b) => Some((schema, b)),
        Err(e) => {
            rep.err(rule, file, short(&e), "restore the file from a backup");
            None
        }
    }
}

/// A read error without the path (the problem line names the file already).
pub(super) fn short(e: &DatasetError) -> String {
    match e {
        DatasetError::Unreadable { message, .. } => format!("cannot be read ({message})"),
        DatasetError::NotParquet { message, .. } => {
            format!("is not a readable parquet file ({message}): truncated or corrupt")
        }
        other => other.to_string(),
    }
}

/// info.json as check sees it: the one model (parsed leniently) plus the document itself, for the
/// keys the model fills with defaults (check must know whether they were there).
pub(super) struct InfoDoc {
    info: Info,
    pub(super) raw: Value,
}

impl std::ops::Deref for InfoDoc {
    type Target = Info;
    fn deref(&self) -> &Info {
        &self.info
    }
}

impl InfoDoc {
    /// A total as written (None when missing or not a number).
    pub(super) fn total(&self, key: &str) -> Option<u64> {
        self.raw
            .get(key)
            .and_then(|x| x.as_u64().or_else(|| x.as_f64().map(|f| f as u64)))
    }
    /// fps as written (0 when missing): the checks compute with it even when it is not an integer.
    pub(super) fn fps(&self) -> f64 {
        crate::dataset::read::written_fps(&self.raw)
    }
}

/// Check the dataset at `root`.
pub fn check(root: &Path, opts: CheckOptions) -> Report {
    let mut rep = Report {
        decoded: opts.decode && opts.videos,
        ..Report::default()
    };
    let info_path = Layout::new(root).info_json();
    let info_file = INFO;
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
    let info = match Info::parse(&info_path, &value, Parse::Lenient) {
        Ok(info) => InfoDoc { info, raw: value },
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
    info::check_info(&mut rep, &info);
    let tasks = tasks::check_tasks(&mut rep, root, &info);
    let eps = episodes::check_episodes(&mut rep, root, &info, &tasks);
    crate::dataset::timing::mark("check: info, tasks, episodes");
    // The video files are probed (ffprobe, its own processes) while the data is decoded here.
    let files = if opts.videos {
        videos::video_files(root, &info, &eps)
    } else {
        Vec::new()
    };
    let (data, scans) = std::thread::scope(|sc| {
        let scans = sc.spawn(|| videos::scan_all(&files, opts.decode));
        let data = data::check_data(&mut rep, root, &info, &eps, &tasks, opts.decode);
        crate::dataset::timing::mark("check: data");
        (data, scans.join().unwrap_or_default())
    });
    crate::dataset::timing::mark("check: video scans joined");
    stats::check_stats(&mut rep, root, &info, &eps, &data);
    crate::dataset::timing::mark("check: stats");
    if opts.videos {
        videos::check_videos(&mut rep, root, &info, &eps, &scans, opts.decode);
    }
    rep.episodes = eps.rows.len();
    rep.frames = data.rows;
    rep
}
