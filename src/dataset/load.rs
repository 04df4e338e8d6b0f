//! Strict reads of what `write` (or the real lerobot) wrote: tasks in order, episode rows with their
//! stats, and the frames of data files. Used by resume, repair, delete and `dataset info`. Any
//! deviation is an error (the lenient reader for review and check is `read`).

use super::columns::{
    binary_at, column, flat_numbers, read_batches, strict_floats as floats, strict_ints as ints,
};
use super::error::DatasetError;
use super::layout::{parquet_files, Layout};
use super::meta::{EpisodeFrames, EpisodeMeta, ImageCell, Info, Parse, Values, VideoLoc};
use super::read::read_tasks;
use super::stats::{FeatureStats, QUANTILES};
use arrow_array::cast::AsArray;
use arrow_array::Array;
use arrow_schema::DataType;
use std::path::Path;

/// Tasks in task_index order (`read::read_tasks` in `Parse::Strict`: exactly 0..N-1).
pub fn tasks_in_order(dir: &Path) -> Result<Vec<String>, DatasetError> {
    Ok(read_tasks(&Layout::new(dir).tasks(), Parse::Strict)?
        .into_values()
        .collect())
}

/// Every episode row, in episode order, with the stats of every feature that has them.
pub fn read_episodes(dir: &Path, info: &Info) -> Result<Vec<EpisodeMeta>, DatasetError> {
    let mut eps = Vec::new();
    for path in parquet_files(&Layout::new(dir).episodes_dir()) {
        for b in read_batches(&path)? {
            let get = |name: &str| -> Result<Vec<i64>, DatasetError> {
                ints(column(&b, name, &path)?.as_ref(), &path, name)
            };
            let idx = get("episode_index")?;
            let length = get("length")?;
            let dc = get("data/chunk_index")?;
            let df = get("data/file_index")?;
            let from = get("dataset_from_index")?;
            let to = get("dataset_to_index")?;
            let (mc, mf) = match (
                b.column_by_name("meta/episodes/chunk_index"),
                b.column_by_name("meta/episodes/file_index"),
            ) {
                (Some(c), Some(f)) => (
                    ints(c.as_ref(), &path, "meta")?,
                    ints(f.as_ref(), &path, "meta")?,
                ),
                _ => (vec![0; b.num_rows()], vec![0; b.num_rows()]),
            };
            let tasks_col = column(&b, "tasks", &path)?;
            let mut videos: Vec<Vec<VideoLoc>> = vec![Vec::new(); b.num_rows()];
            for key in info.features.video_keys() {
                let c = get(&format!("videos/{key}/chunk_index"))?;
                let f = get(&format!("videos/{key}/file_index"))?;
                let name_from = format!("videos/{key}/from_timestamp");
                let name_to = format!("videos/{key}/to_timestamp");
                let fr = floats(column(&b, &name_from, &path)?.as_ref(), &path, &name_from)?;
                let tt = floats(column(&b, &name_to, &path)?.as_ref(), &path, &name_to)?;
                for (i, v) in videos.iter_mut().enumerate() {
                    v.push(VideoLoc {
                        key: key.clone(),
                        chunk: c[i] as u64,
                        file: f[i] as u64,
                        from_timestamp: fr[i],
                        to_timestamp: tt[i],
                    });
                }
            }
            for i in 0..b.num_rows() {
                let tl = match tasks_col.data_type() {
                    DataType::List(_) => {
                        let l = tasks_col.as_list::<i32>();
                        let v = l.value(i);
                        v.as_string_opt::<i32>()
                            .map(|s| s.iter().map(|x| x.unwrap_or("").to_string()).collect())
                            .unwrap_or_default()
                    }
                    _ => Vec::new(),
                };
                let mut stats = Vec::new();
                for (key, f) in info.features.iter() {
                    if !f.has_stats() {
                        continue;
                    }
                    let mut s = FeatureStats::default();
                    let mut complete = true;
                    for name in ["min", "max", "mean", "std"]
                        .into_iter()
                        .chain(QUANTILES.iter().map(|(q, _)| *q))
                    {
                        let cname = format!("stats/{key}/{name}");
                        match b.column_by_name(&cname) {
                            Some(col) => {
                                let (v, nested) =
                                    flat_numbers(col.slice(i, 1).as_ref(), &path, &cname)?;
                                s.image |= nested || f.is_visual();
                                if let Some(slot) = s.get_mut(name) {
                                    *slot = v;
                                }
                            }
                            None if name.starts_with('q') => {}
                            None => complete = false,
                        }
                    }
                    let cname = format!("stats/{key}/count");
                    if let Some(col) = b.column_by_name(&cname) {
                        let (v, _) = flat_numbers(col.slice(i, 1).as_ref(), &path, &cname)?;
                        s.count = v.first().copied().unwrap_or(0.0) as u64;
                    } else {
                        s.count = length[i] as u64;
                    }
                    if complete {
                        stats.push((key.to_string(), s));
                    }
                }
                eps.push(EpisodeMeta {
                    episode_index: idx[i] as u64,
                    tasks: tl,
                    length: length[i] as u64,
                    data_chunk: dc[i] as u64,
                    data_file: df[i] as u64,
                    dataset_from_index: from[i] as u64,
                    dataset_to_index: to[i] as u64,
                    videos: std::mem::take(&mut videos[i]),
                    stats,
                    meta_chunk: mc[i] as u64,
                    meta_file: mf[i] as u64,
                });
            }
        }
    }
    eps.sort_by_key(|e| e.episode_index);
    for (i, e) in eps.iter().enumerate() {
        if e.episode_index != i as u64 {
            return Err(DatasetError::invalid(
                &Layout::new(dir).episodes_dir(),
                format!(
                    "episode indices are not 0..N-1 (found {} at position {i})",
                    e.episode_index
                ),
                "run `untether dataset check`",
            ));
        }
    }
    Ok(eps)
}

/// The frames of the episodes stored in one data file, keyed by episode index, as `EpisodeFrames`
/// (tasks resolved to strings through `tasks`).
pub fn read_data_file(
    path: &Path,
    info: &Info,
    tasks: &[String],
) -> Result<Vec<(u64, EpisodeFrames)>, DatasetError> {
    let mut out: Vec<(u64, EpisodeFrames)> = Vec::new();
    for b in read_batches(path)? {
        let ep = ints(
            column(&b, "episode_index", path)?.as_ref(),
            path,
            "episode_index",
        )?;
        let task = ints(column(&b, "task_index", path)?.as_ref(), path, "task_index")?;
        let mut cols: Vec<(String, usize, Values)> = Vec::new();
        for key in info.features.value_keys() {
            let Some(f) = info.features.get(&key) else {
                continue;
            };
            let a = column(&b, &key, path)?;
            let (flat, _) = flat_numbers(a.as_ref(), path, &key)?;
            let w = f.width();
            if flat.len() != w * b.num_rows() {
                return Err(DatasetError::invalid(
                    path,
                    format!(
                        "column {key:?} has {} values for {} rows of width {w}",
                        flat.len(),
                        b.num_rows()
                    ),
                    "run `untether dataset check`",
                ));
            }
            let v = match f.dtype.as_str() {
                "float32" => Values::F32(flat.iter().map(|&x| x as f32).collect()),
                "int64" => Values::I64(flat.iter().map(|&x| x as i64).collect()),
                _ => Values::F64(flat),
            };
            cols.push((key, w, v));
        }
        // Image features: the PNG bytes and file names, carried as they are.
        let mut images: Vec<(String, Vec<ImageCell>)> = Vec::new();
        for (key, f) in info.features.iter() {
            if f.dtype != "image" {
                continue;
            }
            let a = column(&b, key, path)?;
            let names = a
                .as_struct_opt()
                .and_then(|s| s.column_by_name("path").cloned());
            let cells = (0..b.num_rows())
                .map(|r| ImageCell {
                    bytes: binary_at(a.as_ref(), r),
                    path: names
                        .as_ref()
                        .and_then(|n| n.as_string_opt::<i32>())
                        .and_then(|n| (!n.is_null(r)).then(|| n.value(r).to_string())),
                })
                .collect();
            images.push((key.to_string(), cells));
        }
        for row in 0..b.num_rows() {
            let e = ep[row] as u64;
            if out.last().map(|(i, _)| *i) != Some(e) {
                let d = EpisodeFrames {
                    columns: cols
                        .iter()
                        .map(|(k, w, v)| {
                            let empty = match v {
                                Values::F32(_) => Values::F32(Vec::new()),
                                Values::F64(_) => Values::F64(Vec::new()),
                                Values::I64(_) => Values::I64(Vec::new()),
                            };
                            (k.clone(), *w, empty)
                        })
                        .collect(),
                    images: images
                        .iter()
                        .map(|(k, _)| (k.clone(), Vec::new()))
                        .collect(),
                    ..Default::default()
                };
                out.push((e, d));
            }
            let Some((_, d)) = out.last_mut() else {
                continue;
            };
            for ((_, w, dst), (_, _, src)) in d.columns.iter_mut().zip(cols.iter()) {
                let r = row * *w..(row + 1) * *w;
                match (dst, src) {
                    (Values::F32(a), Values::F32(b)) => a.extend_from_slice(&b[r]),
                    (Values::F64(a), Values::F64(b)) => a.extend_from_slice(&b[r]),
                    (Values::I64(a), Values::I64(b)) => a.extend_from_slice(&b[r]),
                    _ => {}
                }
            }
            for ((_, dst), (_, src)) in d.images.iter_mut().zip(images.iter_mut()) {
                dst.push(std::mem::take(&mut src[row]));
            }
            let t = tasks
                .get(task[row].max(0) as usize)
                .cloned()
                .unwrap_or_default();
            let local = match d.tasks.iter().position(|x| *x == t) {
                Some(i) => i,
                None => {
                    d.tasks.push(t);
                    d.tasks.len() - 1
                }
            };
            d.task_of_frame.push(local as u32);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::{ArrayRef, Int64Array, RecordBatch, StringArray};
    use parquet::arrow::ArrowWriter;
    use std::sync::Arc;

    fn tasks_file(cols: Vec<(&str, ArrayRef)>) -> (tempfile::TempDir, std::path::PathBuf) {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        std::fs::create_dir_all(dir.join("meta")).unwrap();
        let b = RecordBatch::try_from_iter(cols).unwrap();
        let f = std::fs::File::create(dir.join("meta/tasks.parquet")).unwrap();
        let mut w = ArrowWriter::try_new(f, b.schema(), None).unwrap();
        w.write(&b).unwrap();
        w.close().unwrap();
        (tmp, dir)
    }

    fn ints(v: Vec<i64>) -> ArrayRef {
        Arc::new(Int64Array::from(v))
    }

    fn strs(v: Vec<&str>) -> ArrayRef {
        Arc::new(StringArray::from(v))
    }

    #[test]
    fn strict_tasks_come_in_index_order() {
        let (_t, dir) = tasks_file(vec![
            ("task_index", ints(vec![1, 0])),
            ("task", strs(vec!["b", "a"])),
        ]);
        assert_eq!(tasks_in_order(&dir).unwrap(), vec!["a", "b"]);
    }

    #[test]
    fn strict_tasks_reject_a_repeated_task_index() {
        // 0, 1, 1 has every index of 0..2 but three rows: not what lerobot writes.
        let (_t, dir) = tasks_file(vec![
            ("task_index", ints(vec![0, 1, 1])),
            ("task", strs(vec!["a", "b", "c"])),
        ]);
        let e = tasks_in_order(&dir).unwrap_err().to_string();
        assert!(e.contains("tasks.parquet: task_index values are not 0..N-1; run `untether dataset check`; the tasks file was edited by another tool"), "{e}");
    }

    #[test]
    fn strict_tasks_name_the_broken_column() {
        let (_t, dir) = tasks_file(vec![("task", strs(vec!["a"]))]);
        let e = tasks_in_order(&dir).unwrap_err().to_string();
        assert!(e.contains("tasks.parquet: column \"task_index\" is missing; the file was not written by lerobot v3.0 (or untether); run `untether dataset check`"), "{e}");

        let (_t, dir) = tasks_file(vec![
            (
                "task_index",
                Arc::new(StringArray::from(vec!["0"])) as ArrayRef,
            ),
            ("task", strs(vec!["a"])),
        ]);
        let e = tasks_in_order(&dir).unwrap_err().to_string();
        assert!(e.contains("tasks.parquet: column \"task_index\" is Utf8, expected int64; run `untether dataset check`"), "{e}");

        // pandas' index column alone is not enough for the strict reader (the lenient one takes it).
        let (_t, dir) = tasks_file(vec![
            ("task_index", ints(vec![0])),
            ("__index_level_0__", strs(vec!["a"])),
        ]);
        let e = tasks_in_order(&dir).unwrap_err().to_string();
        assert!(e.contains("column \"task\" is missing"), "{e}");

        let (_t, dir) = tasks_file(vec![("task_index", ints(vec![0])), ("task", ints(vec![7]))]);
        let e = tasks_in_order(&dir).unwrap_err().to_string();
        assert!(
            e.contains("tasks.parquet: column task is Int64; expected strings"),
            "{e}"
        );

        std::fs::write(dir.join("meta/tasks.parquet"), b"not parquet").unwrap();
        let e = tasks_in_order(&dir).unwrap_err().to_string();
        assert!(
            e.contains("tasks.parquet: not a readable parquet file ("),
            "{e}"
        );
        assert!(
            e.contains("restore it from a backup or delete the dataset folder"),
            "{e}"
        );
    }
}
