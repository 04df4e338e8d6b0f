//! data file rules: schema against info.json, indices, timestamps, episode rows and their files.

use super::episodes::Episodes;
use super::InfoDoc;
use super::{read_all, rel, Report, TS_TOL};
use crate::dataset::columns::{arrow_type, series, Series};
use crate::dataset::layout::{format_template, parquet_files, Layout, DATA_DIR, INFO};
use crate::dataset::meta::FeatureKind;
use arrow_schema::DataType;
use std::collections::BTreeMap;
use std::path::Path;

/// The data, concatenated in path order.
#[derive(Default)]
pub(super) struct Data {
    pub(super) rows: usize,
    pub(super) columns: BTreeMap<String, Series>,
    /// Data file of every row.
    pub(super) file_of_row: Vec<u32>,
    pub(super) files: Vec<String>,
    /// Global positions of each episode's rows (by the data's episode_index).
    pub(super) ep_rows: BTreeMap<i64, Vec<usize>>,
    /// Some data file could not be read: row-level comparisons would only repeat that.
    pub(super) incomplete: bool,
}

pub(super) fn same_type(a: &DataType, b: &DataType) -> bool {
    match (a, b) {
        (DataType::FixedSizeList(x, n), DataType::FixedSizeList(y, m)) => {
            n == m && x.data_type() == y.data_type()
        }
        _ => a == b,
    }
}

pub(super) fn check_data(
    rep: &mut Report,
    root: &Path,
    info: &InfoDoc,
    eps: &Episodes,
    tasks: &BTreeMap<i64, String>,
) -> Data {
    let mut data = Data::default();
    let files = parquet_files(&Layout::new(root).data_dir());
    if files.is_empty() {
        rep.err(
            "data-missing",
            DATA_DIR,
            "has no chunk-*/file-*.parquet",
            "restore the data files",
        );
        return data;
    }
    let image_keys: Vec<&str> = info
        .features
        .as_slice()
        .iter()
        .filter(|f| f.kind() == FeatureKind::Image)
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
            match (&feat.kind(), present) {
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
                    if let Some(want) = arrow_type(&feat.dtype, &feat.shape) {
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
                .as_slice()
                .iter()
                .filter(|f| matches!(f.kind(), FeatureKind::Numeric { .. }))
            {
                let Some(col) = b.column_by_name(&feat.key) else {
                    continue;
                };
                let Some(s) = series(col.as_ref()) else {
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
    if let Some(t) = info.total("total_frames") {
        if t as usize != data.rows {
            rep.err(
                "totals-frames",
                INFO,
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
    let fps = info.fps();
    for (m, row) in eps.meta.iter().zip(&eps.rows) {
        let want = format_template(&info.data_path, "", m.data_chunk, m.data_file);
        let rows = data
            .ep_rows
            .get(&m.episode_i64())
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
                    m.episode_i64(),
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
                            m.episode_i64(),
                            fi.values[r]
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
                            m.episode_i64(), fi.values[r]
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
                        format!("episode {}: task_index {t} is not in meta/tasks.parquet", m.episode_i64()),
                        "renumber task_index to the rows of tasks.parquet",
                    ),
                    Some(name) if !m.tasks.is_empty() && !m.tasks.contains(name) => rep.err(
                        "data-task-index",
                        file.clone(),
                        format!(
                            "episode {}: task_index {t} ({name:?}) is not one of the episode's tasks {:?}",
                            m.episode_i64(), m.tasks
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
