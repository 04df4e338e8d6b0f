//! data file rules: schema against info.json, every column decoded (image bytes too: each PNG frame
//! decoded and its size and channels compared with the feature's shape), indices, timestamps,
//! episode rows and their files.

use super::episodes::Episodes;
use super::images;
use super::InfoDoc;
use super::{read_all, rel, Report, TS_TOL};
use crate::dataset::columns::{series, Series};
use crate::dataset::layout::{format_template, parquet_files, Layout, DATA_DIR, INFO};
use crate::dataset::meta::{Feature, FeatureKind};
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

/// The element type of a numeric dtype as Hugging Face `datasets` builds it.
fn declared_element(dtype: &str) -> Option<DataType> {
    Some(match dtype {
        "float16" => DataType::Float16,
        "float32" => DataType::Float32,
        "float64" => DataType::Float64,
        "int8" => DataType::Int8,
        "int16" => DataType::Int16,
        "int32" => DataType::Int32,
        "int64" => DataType::Int64,
        "uint8" => DataType::UInt8,
        "uint16" => DataType::UInt16,
        "uint32" => DataType::UInt32,
        "uint64" => DataType::UInt64,
        "bool" => DataType::Boolean,
        _ => return None,
    })
}

/// The loader casts a column of type `got` to the declared `want` exactly (every value survives).
fn widens_exactly(got: &DataType, want: &DataType) -> bool {
    use DataType::*;
    matches!(
        (got, want),
        (Float16, Float32 | Float64)
            | (Float32, Float64)
            | (Int8, Int16 | Int32 | Int64 | Float32 | Float64)
            | (Int16, Int32 | Int64 | Float32 | Float64)
            | (Int32, Int64 | Float64)
            | (
                UInt8,
                UInt16 | UInt32 | UInt64 | Int16 | Int32 | Int64 | Float32 | Float64
            )
            | (UInt16, UInt32 | UInt64 | Int32 | Int64 | Float32 | Float64)
            | (UInt32, UInt64 | Int64 | Float64)
    )
}

/// A numeric column against its declaration. lerobot builds the column's type from info.json (shape
/// [n] a list of n, [1] a scalar, more dimensions a nested array) and casts the data to it: a cast
/// that fails (another width, a flat list for a 2-D shape) fails the loader; one that loses values
/// (float32 data declared float16) returns silently wrong data; one that widens exactly loads.
fn check_numeric_column(rep: &mut Report, file: &str, feat: &Feature, got: &DataType) {
    let Some(want_el) = declared_element(&feat.dtype) else {
        return; // an unknown dtype is an info-features error
    };
    let (got_el, got_width) = match got {
        DataType::FixedSizeList(c, n) => (c.data_type().clone(), Some(*n as usize)),
        DataType::List(c) | DataType::LargeList(c) => (c.data_type().clone(), None),
        other => (other.clone(), Some(1)),
    };
    let is_list = !matches!(got_width, Some(1)) || matches!(got, DataType::FixedSizeList(..));
    let bad = |rep: &mut Report, what: String| {
        rep.err(
            "data-types",
            file.to_string(),
            what,
            "write the column with the declared dtype/shape ([n] → FixedSizeList<Float32>[n], [1] → scalar) or fix info.json",
        )
    };
    match feat.shape.as_slice() {
        [] | [1] if is_list => {
            return bad(
                rep,
                format!(
                    "column '{}' is {got} but info.json declares a scalar {} {:?}",
                    feat.key, feat.dtype, feat.shape
                ),
            )
        }
        [] | [1] => {}
        [n] if got_width == Some(*n) || (got_width.is_none() && is_list) => {
            if got_width.is_none() {
                rep.warn(
                    "data-types",
                    file.to_string(),
                    format!(
                        "column '{}' is {got}; lerobot writes fixed_size_list",
                        feat.key
                    ),
                    "write [n] features as FixedSizeList<Float32>[n]",
                );
            }
        }
        [_] => {
            return bad(
                rep,
                format!(
                    "column '{}' is {got} but info.json declares {} {:?}",
                    feat.key, feat.dtype, feat.shape
                ),
            )
        }
        shape => {
            // lerobot never writes more than one dimension as a flat list; the cast fails.
            if !matches!(got_el, DataType::FixedSizeList(..) | DataType::List(_)) {
                return bad(
                    rep,
                    format!(
                        "column '{}' is a flat {got} but info.json declares shape {shape:?} (the loader builds a {}-D array and cannot cast to it)",
                        feat.key,
                        shape.len()
                    ),
                );
            }
            return;
        }
    }
    if got_el == want_el {
        return;
    }
    if widens_exactly(&got_el, &want_el) {
        rep.warn(
            "data-dtype-width",
            file.to_string(),
            format!(
                "column '{}' holds {got_el}, info.json declares {}: the loader widens every value exactly (lerobot writes the declared type)",
                feat.key, feat.dtype
            ),
            "declare the dtype the column holds, or rewrite the column with the declared one",
        );
    } else {
        bad(
            rep,
            format!(
                "column '{}' holds {got_el} but info.json declares {}: the loader's cast fails or changes the values",
                feat.key, feat.dtype
            ),
        );
    }
}

pub(super) fn check_data(
    rep: &mut Report,
    root: &Path,
    info: &InfoDoc,
    eps: &Episodes,
    tasks: &BTreeMap<i64, String>,
    decode: bool,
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
    for path in &files {
        let file = rel(root, path);
        // Every column, the images' too: a page that does not decode fails the loader wherever it is.
        let Some((schema, batches)) = read_all(rep, "data-unreadable", root, path, &[]) else {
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
                    check_numeric_column(rep, &file, feat, fld.data_type());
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
        for feat in info
            .features
            .as_slice()
            .iter()
            .filter(|f| f.kind() == FeatureKind::Image)
        {
            images::check_images(rep, &file, feat, &batches, decode);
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
