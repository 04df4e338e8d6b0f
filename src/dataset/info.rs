//! `untether dataset info DIR [--json]`: what is in a dataset, as text for people or JSON for machines.

use super::error::DatasetError;
use super::layout::Layout;
use super::load::{read_episodes, tasks_in_order};
use super::meta::Info;
use super::sidecar::Sidecar;
use serde::Serialize;
use std::path::Path;

#[derive(Debug, Clone, Serialize)]
pub struct FeatureSummary {
    pub name: String,
    pub dtype: String,
    pub shape: Vec<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub codec: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EpisodeSummary {
    pub index: u64,
    pub length: u64,
    pub duration_s: f64,
    pub tasks: Vec<String>,
    pub label: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    pub flags: Vec<String>,
    pub marked_delete: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct DatasetSummary {
    pub dir: String,
    pub codebase_version: String,
    pub robot_type: Option<String>,
    pub fps: u32,
    pub episodes: u64,
    pub frames: u64,
    pub duration_s: f64,
    pub tasks: Vec<String>,
    pub features: Vec<FeatureSummary>,
    pub data_files: usize,
    pub video_files: usize,
    pub size_bytes: u64,
    pub episode_list: Vec<EpisodeSummary>,
}

pub fn summarize(dir: &Path) -> Result<DatasetSummary, DatasetError> {
    let info = Info::load(dir)?;
    let tasks = tasks_in_order(dir)?;
    let eps = read_episodes(dir, &info)?;
    let sidecar = Sidecar::load(dir).unwrap_or_default();
    let (mut data_files, mut video_files, mut size) = (0, 0, 0u64);
    walk(&Layout::new(dir).data_dir(), &mut |p, len| {
        if p.extension().is_some_and(|e| e == "parquet") {
            data_files += 1;
        }
        size += len;
    });
    walk(&Layout::new(dir).videos_dir(), &mut |p, len| {
        if p.extension().is_some_and(|e| e == "mp4") {
            video_files += 1;
        }
        size += len;
    });
    walk(&dir.join(super::layout::META_DIR), &mut |_, len| {
        size += len
    });
    let fps = info.fps as f64;
    Ok(DatasetSummary {
        dir: dir.display().to_string(),
        codebase_version: info.codebase_version.clone(),
        robot_type: info.robot_type.clone(),
        fps: info.fps,
        episodes: info.total_episodes,
        frames: info.total_frames,
        duration_s: info.total_frames as f64 / fps,
        tasks,
        features: info
            .features
            .iter()
            .map(|(k, f)| FeatureSummary {
                name: k.to_string(),
                dtype: f.dtype.clone(),
                shape: f.shape.clone(),
                codec: f
                    .info
                    .as_ref()
                    .and_then(|i| i.get("video.codec"))
                    .and_then(|c| c.as_str())
                    .map(String::from),
            })
            .collect(),
        data_files,
        video_files,
        size_bytes: size,
        episode_list: eps
            .iter()
            .map(|e| {
                let note = sidecar
                    .episodes
                    .get(&e.episode_index)
                    .cloned()
                    .unwrap_or_default();
                EpisodeSummary {
                    index: e.episode_index,
                    length: e.length,
                    duration_s: e.length as f64 / fps,
                    tasks: e.tasks.clone(),
                    marked_delete: note.marked_delete(),
                    label: note.label,
                    rate_hz: note.rate_hz,
                    flags: note.flags.iter().map(ToString::to_string).collect(),
                }
            })
            .collect(),
    })
}

fn walk(dir: &Path, f: &mut dyn FnMut(&Path, u64)) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            walk(&p, f);
        } else if let Ok(m) = e.metadata() {
            f(&p, m.len());
        }
    }
}

/// The text form.
pub fn render(s: &DatasetSummary) -> String {
    let mut out = String::new();
    let line = |out: &mut String, t: String| {
        out.push_str(&t);
        out.push('\n');
    };
    line(&mut out, format!("dataset   {}", s.dir));
    line(
        &mut out,
        format!(
            "format    LeRobot {}  robot {}  {} fps",
            s.codebase_version,
            s.robot_type.as_deref().unwrap_or("?"),
            s.fps
        ),
    );
    line(
        &mut out,
        format!(
            "content   {} episodes, {} frames, {:.1} s; {} data + {} video files, {:.1} MB",
            s.episodes,
            s.frames,
            s.duration_s,
            s.data_files,
            s.video_files,
            s.size_bytes as f64 / 1e6
        ),
    );
    line(&mut out, format!("tasks     {}", s.tasks.len()));
    for (i, t) in s.tasks.iter().enumerate() {
        line(&mut out, format!("  {i:>3}  {t}"));
    }
    line(&mut out, "features".into());
    for f in &s.features {
        let codec = f
            .codec
            .as_ref()
            .map(|c| format!("  ({c})"))
            .unwrap_or_default();
        line(
            &mut out,
            format!("  {:<36} {:<8} {:?}{codec}", f.name, f.dtype, f.shape),
        );
    }
    line(&mut out, "episodes".into());
    line(
        &mut out,
        format!(
            "  {:>5} {:>7} {:>8} {:>7}  {:<8} task / flags",
            "index", "frames", "seconds", "rate", "label"
        ),
    );
    for e in &s.episode_list {
        let rate = e
            .rate_hz
            .map(|r| format!("{r:.1}"))
            .unwrap_or_else(|| "-".into());
        let mut flags = e.flags.clone();
        if e.marked_delete {
            flags.push("marked for deletion".into());
        }
        let flags = if flags.is_empty() {
            String::new()
        } else {
            format!("  [{}]", flags.join(", "))
        };
        line(
            &mut out,
            format!(
                "  {:>5} {:>7} {:>8.2} {:>7}  {:<8} {}{flags}",
                e.index,
                e.length,
                e.duration_s,
                rate,
                if e.label.is_empty() { "-" } else { &e.label },
                e.tasks.join(" | ")
            ),
        );
    }
    out
}
