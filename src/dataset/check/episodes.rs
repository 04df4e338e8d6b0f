//! meta/episodes rules: readable files, column types, index bookkeeping, tasks, totals and splits.

use super::InfoDoc;
use super::{read_all, rel, Report, REGEN};
use crate::dataset::columns::cell_json;
use crate::dataset::layout::{parquet_files, Layout, EPISODES_DIR, INFO};
use crate::dataset::meta::EpisodeMeta;
use crate::dataset::read;
use arrow_schema::DataType;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// Everything `check` needs from the episodes metadata.
#[derive(Default)]
pub(super) struct Episodes {
    pub(super) rows: Vec<BTreeMap<String, Value>>,
    pub(super) meta: Vec<EpisodeMeta>,
    /// Episodes file per row.
    pub(super) files: Vec<String>,
}

pub(super) fn check_episodes(
    rep: &mut Report,
    root: &Path,
    info: &InfoDoc,
    tasks: &BTreeMap<i64, String>,
) -> Episodes {
    let mut eps = Episodes::default();
    let files = parquet_files(&Layout::new(root).episodes_dir());
    if files.is_empty() {
        rep.err(
            "episodes-missing",
            EPISODES_DIR,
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
                    let dt = fld.data_type();
                    let ok = match *ty {
                        "int64" => dt == &DataType::Int64,
                        "float64" => dt == &DataType::Float64,
                        _ => match dt {
                            DataType::List(c) | DataType::LargeList(c) => {
                                matches!(c.data_type(), DataType::Utf8 | DataType::LargeUtf8)
                            }
                            _ => false,
                        },
                    };
                    // Another integer width for an integer, a narrower float for a float: the real
                    // loader (pandas) reads it correctly, so it is only not what lerobot writes.
                    let loads = match *ty {
                        "int64" => dt.is_integer(),
                        "float64" => dt.is_floating(),
                        _ => false,
                    };
                    if !ok && loads {
                        rep.warn(
                            "episodes-column-width",
                            file.clone(),
                            format!(
                                "column '{name}' is {dt}, lerobot writes {ty} (it loads correctly)"
                            ),
                            "rewrite the metadata with lerobot's types if other tools need them",
                        );
                    } else if !ok {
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
        match read::read_episode_file(path, info, info.fps()) {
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
            EPISODES_DIR,
            format!("episode_index rows are {shown:?}…, not 0..{n} in order"),
            "renumber episodes 0..N-1 (and the data's episode_index) in file order",
        );
    }
    if let Some(t) = info.total("total_episodes") {
        if t as usize != n {
            rep.err(
                "totals-episodes",
                INFO,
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
            // The loader reads every frame's task from task_index, but the episode's own list is what
            // lerobot's tools (and the validator) trust: an empty or null list disagrees with its frames.
            Some(Value::Array(a)) if a.is_empty() => rep.err(
                "episodes-tasks",
                file.clone(),
                format!("episode {e} has no tasks ([]), but its frames have a task_index"),
                "set the episode's tasks to the task(s) its frames use: `untether dataset tasks DIR --set TEXT --episodes N`",
            ),
            Some(Value::Null) => rep.err(
                "episodes-tasks",
                file.clone(),
                format!("episode {e} has tasks null, not a list of strings"),
                "set the episode's tasks to the task(s) its frames use: `untether dataset tasks DIR --set TEXT --episodes N`",
            ),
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
    if let Some(t) = info.total("total_frames") {
        if total != t as i64 && n > 0 {
            rep.err(
                "totals-frames",
                INFO,
                format!("total_frames is {t} but the episodes' lengths sum to {total}"),
                "set total_frames to the number of data rows".to_string(),
            );
        }
    }
    if let Some(s) = info.raw.get("splits").and_then(|s| s.get("train")) {
        if s.as_str() != Some(&format!("0:{n}")) {
            rep.warn(
                "info-splits",
                INFO,
                format!("splits.train is {s}, not \"0:{n}\""),
                format!("set splits.train to \"0:{n}\""),
            );
        }
    }
    eps
}
