//! The LeRobot v3.0 writer: data parquet files with the golden dataset's exact column types
//! (`[n]` → FixedSizeList<Float32>[n] with child `element`, `[1]` → scalar, int64 indices, the
//! `huggingface` schema metadata), one row group per episode, many episodes per file under lerobot's
//! size caps and chunk rules, snappy; `meta/episodes`, `meta/tasks.parquet` (pandas index metadata),
//! `meta/stats.json` and `meta/info.json`.
//!
//! Two modes. *Durable* (the recorder): every episode is committed on its own — new versions of the
//! touched files are staged as `*.tmp` beside their targets (a data file is rewritten by copying its
//! existing row groups byte for byte and adding the new one), a journal listing the renames is written
//! atomically, then the renames run; `repair` rolls an interrupted commit forward. *Batch* (delete):
//! files are written straight into a fresh folder and closed at the end.

use super::meta::{format_path, EpisodeMeta, Info, VideoLoc, DEFAULT_FEATURES};
use super::stats::FeatureStats;
use super::{DatasetError, STATE_DIR};
use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{
    ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, FieldRef, Schema, SchemaRef};
use parquet::arrow::arrow_writer::{compute_leaves, ArrowWriter};
use parquet::basic::Compression;
use parquet::column::writer::ColumnCloseResult;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use std::collections::HashMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Values of one data column for the frames of an episode (row-major, `width` per frame).
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    F32(Vec<f32>),
    F64(Vec<f64>),
    I64(Vec<i64>),
}

impl Values {
    pub fn len(&self) -> usize {
        match self {
            Values::F32(v) => v.len(),
            Values::F64(v) => v.len(),
            Values::I64(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn as_f64(&self) -> Vec<f64> {
        match self {
            Values::F32(v) => v.iter().map(|&x| x as f64).collect(),
            Values::F64(v) => v.clone(),
            Values::I64(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }
    fn for_dtype(dtype: &str) -> Option<Values> {
        match dtype {
            "float32" => Some(Values::F32(Vec::new())),
            "float64" => Some(Values::F64(Vec::new())),
            "int64" => Some(Values::I64(Vec::new())),
            _ => None,
        }
    }
}

/// The frames of one episode: the non-default, non-visual columns in feature order, and the task of
/// each frame (an index into `tasks`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EpisodeData {
    pub columns: Vec<(String, usize, Values)>,
    pub tasks: Vec<String>,
    pub task_of_frame: Vec<u32>,
}

impl EpisodeData {
    /// Empty columns for the value features of `info`.
    pub fn for_info(info: &Info, path: &Path) -> Result<EpisodeData, DatasetError> {
        let mut columns = Vec::new();
        for key in info.features.value_keys() {
            let f = info.features.get(&key).ok_or_else(|| {
                DatasetError::invalid(path, format!("feature {key:?} vanished"), "report this bug")
            })?;
            let v = Values::for_dtype(&f.dtype).ok_or_else(|| {
                DatasetError::invalid(
                    path,
                    format!("feature {key:?} has dtype {:?}", f.dtype),
                    "untether handles float32, float64 and int64 features (plus videos)",
                )
            })?;
            if f.shape.len() != 1 {
                return Err(DatasetError::invalid(
                    path,
                    format!("feature {key:?} has shape {:?}", f.shape),
                    "untether handles 1-D numeric features",
                ));
            }
            columns.push((key, f.width(), v));
        }
        Ok(EpisodeData {
            columns,
            tasks: Vec::new(),
            task_of_frame: Vec::new(),
        })
    }

    pub fn len(&self) -> usize {
        self.task_of_frame.len()
    }
    pub fn is_empty(&self) -> bool {
        self.task_of_frame.is_empty()
    }
    /// Bytes this episode takes uncompressed (for the file size caps).
    pub fn approx_bytes(&self) -> u64 {
        let per_frame: usize = self.columns.iter().map(|(_, w, _)| w * 4).sum::<usize>() + 5 * 8;
        (per_frame * self.len()) as u64
    }
}

// ------------------------------------------------------------------------------------------ schemas

fn element(dt: DataType) -> FieldRef {
    Arc::new(Field::new("element", dt, true))
}

fn arrow_type(dtype: &str, shape: &[usize]) -> Option<DataType> {
    let base = match dtype {
        "float32" => DataType::Float32,
        "float64" => DataType::Float64,
        "int64" => DataType::Int64,
        _ => return None,
    };
    match shape {
        [1] => Some(base),
        [n] => Some(DataType::FixedSizeList(element(base), *n as i32)),
        _ => None,
    }
}

fn hf_dtype(dtype: &str, shape: &[usize]) -> String {
    match shape {
        [1] => format!(r#"{{"dtype": "{dtype}", "_type": "Value"}}"#),
        [n] => format!(
            r#"{{"feature": {{"dtype": "{dtype}", "_type": "Value"}}, "length": {n}, "_type": "List"}}"#
        ),
        _ => "{}".into(),
    }
}

/// The arrow schema of the data files (every non-video feature), with the `huggingface` metadata.
pub fn data_schema(info: &Info, path: &Path) -> Result<SchemaRef, DatasetError> {
    let mut fields = Vec::new();
    let mut hf = Vec::new();
    for key in info.features.data_keys() {
        let Some(f) = info.features.get(&key) else {
            continue;
        };
        let dt = arrow_type(&f.dtype, &f.shape).ok_or_else(|| {
            DatasetError::invalid(
                path,
                format!("feature {key:?} ({} {:?}) cannot be written", f.dtype, f.shape),
                "untether writes 1-D float32/float64/int64 features and videos (no PNG image features)",
            )
        })?;
        fields.push(Field::new(&key, dt, true));
        hf.push(format!("\"{key}\": {}", hf_dtype(&f.dtype, &f.shape)));
    }
    let meta = format!(
        r#"{{"info": {{"features": {{{}}}}}, "fingerprint": "{:016x}"}}"#,
        hf.join(", "),
        fingerprint(&hf.join(","))
    );
    let md: HashMap<String, String> = [("huggingface".to_string(), meta)].into();
    Ok(Arc::new(Schema::new(fields).with_metadata(md)))
}

fn fingerprint(s: &str) -> u64 {
    // FNV-1a: stable across runs (the value only has to look like the HF fingerprint).
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x1000_0000_01b3)
    })
}

fn props(schema: &Schema) -> WriterProperties {
    let kv: Vec<KeyValue> = schema
        .metadata()
        .iter()
        .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
        .collect();
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_max_row_group_row_count(None)
        .set_key_value_metadata(if kv.is_empty() { None } else { Some(kv) })
        .build()
}

fn fixed_list(
    dt: DataType,
    width: usize,
    values: ArrayRef,
) -> Result<ArrayRef, arrow_schema::ArrowError> {
    Ok(Arc::new(FixedSizeListArray::try_new(
        element(dt),
        width as i32,
        values,
        None,
    )?))
}

fn column_array(
    dt: &DataType,
    width: usize,
    v: &Values,
) -> Result<ArrayRef, arrow_schema::ArrowError> {
    let flat: ArrayRef = match v {
        Values::F32(x) => Arc::new(Float32Array::from(x.clone())),
        Values::F64(x) => Arc::new(Float64Array::from(x.clone())),
        Values::I64(x) => Arc::new(Int64Array::from(x.clone())),
    };
    match dt {
        DataType::FixedSizeList(child, _) => fixed_list(child.data_type().clone(), width, flat),
        _ => Ok(flat),
    }
}

/// The record batch of one episode: value columns plus the five defaults.
pub fn episode_batch(
    schema: &SchemaRef,
    data: &EpisodeData,
    episode_index: u64,
    index_from: u64,
    fps: u32,
    task_index: &[i64],
    path: &Path,
) -> Result<RecordBatch, DatasetError> {
    let n = data.len();
    let mut cols: Vec<ArrayRef> = Vec::new();
    for field in schema.fields() {
        let name = field.name().as_str();
        let arr: ArrayRef = match name {
            "timestamp" => Arc::new(Float32Array::from(
                (0..n)
                    .map(|i| (i as f64 / fps as f64) as f32)
                    .collect::<Vec<_>>(),
            )),
            "frame_index" => Arc::new(Int64Array::from((0..n as i64).collect::<Vec<_>>())),
            "episode_index" => Arc::new(Int64Array::from(vec![episode_index as i64; n])),
            "index" => Arc::new(Int64Array::from(
                (0..n as i64)
                    .map(|i| i + index_from as i64)
                    .collect::<Vec<_>>(),
            )),
            "task_index" => Arc::new(Int64Array::from(task_index.to_vec())),
            _ => {
                let (_, w, v) =
                    data.columns
                        .iter()
                        .find(|(k, _, _)| k == name)
                        .ok_or_else(|| {
                            DatasetError::invalid(
                                path,
                                format!("episode has no column {name:?}"),
                                "report this bug",
                            )
                        })?;
                if v.len() != n * w {
                    return Err(DatasetError::invalid(
                        path,
                        format!(
                            "column {name:?} has {} values for {n} frames of width {w}",
                            v.len()
                        ),
                        "report this bug",
                    ));
                }
                column_array(field.data_type(), *w, v).map_err(|e| DatasetError::arrow(path, e))?
            }
        };
        cols.push(arr);
    }
    RecordBatch::try_new(schema.clone(), cols).map_err(|e| DatasetError::arrow(path, e))
}

/// Per-episode statistics of every numeric data column (defaults included), keyed by feature.
pub fn numeric_stats(
    info: &Info,
    data: &EpisodeData,
    episode_index: u64,
    index_from: u64,
    task_index: &[i64],
) -> Vec<(String, FeatureStats)> {
    let n = data.len();
    let mut out = Vec::new();
    for key in info.features.data_keys() {
        let Some(f) = info.features.get(&key) else {
            continue;
        };
        if !f.has_stats() || f.is_visual() {
            continue;
        }
        let (vals, w): (Vec<f64>, usize) = match key.as_str() {
            "timestamp" => (
                (0..n)
                    .map(|i| (i as f64 / info.fps as f64) as f32 as f64)
                    .collect(),
                1,
            ),
            "frame_index" => ((0..n).map(|i| i as f64).collect(), 1),
            "episode_index" => (vec![episode_index as f64; n], 1),
            "index" => ((0..n).map(|i| (index_from + i as u64) as f64).collect(), 1),
            "task_index" => (task_index.iter().map(|&t| t as f64).collect(), 1),
            _ => match data.columns.iter().find(|(k, _, _)| *k == key) {
                Some((_, w, v)) => (v.as_f64(), *w),
                None => continue,
            },
        };
        out.push((key, FeatureStats::from_columns(&vals, w)));
    }
    out
}

// ------------------------------------------------------------------------------------------ files

/// Write `bytes` to `path` atomically (temp file + fsync + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    let tmp = tmp_path(path);
    write_synced(&tmp, bytes)?;
    std::fs::rename(&tmp, path).map_err(|e| DatasetError::io("rename into place", path, e))
}

pub fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::io("create folder", dir, e))?;
    }
    let mut f = File::create(path).map_err(|e| DatasetError::io("create", path, e))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .map_err(|e| DatasetError::io("write", path, e))
}

/// `x.parquet` → `x.parquet.tmp`: the loader's `*.parquet` / path lookups never see it.
pub fn tmp_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(".tmp");
    PathBuf::from(s)
}

fn sync_path(path: &Path) -> Result<(), DatasetError> {
    File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| DatasetError::io("sync", path, e))
}

/// Encode record batches (one row group each) into parquet bytes.
pub fn parquet_bytes(
    schema: &SchemaRef,
    batches: &[RecordBatch],
    path: &Path,
) -> Result<Vec<u8>, DatasetError> {
    let mut buf = Vec::new();
    {
        let mut w = ArrowWriter::try_new(&mut buf, schema.clone(), Some(props(schema)))
            .map_err(|e| DatasetError::parquet(path, e))?;
        for b in batches {
            w.write(b).map_err(|e| DatasetError::parquet(path, e))?;
            w.flush().map_err(|e| DatasetError::parquet(path, e))?;
        }
        w.close().map_err(|e| DatasetError::parquet(path, e))?;
    }
    Ok(buf)
}

/// Write `existing`'s row groups (copied without decoding) plus `batch` as one more row group to `out`.
pub fn append_row_group(
    existing: &Path,
    out: &Path,
    schema: &SchemaRef,
    batch: &RecordBatch,
) -> Result<(), DatasetError> {
    let src = File::open(existing).map_err(|e| DatasetError::io("open", existing, e))?;
    let reader = SerializedFileReader::new(
        src.try_clone()
            .map_err(|e| DatasetError::io("open", existing, e))?,
    )
    .map_err(|e| DatasetError::parquet(existing, e))?;
    let md = reader.metadata();
    let file = File::create(out).map_err(|e| DatasetError::io("create", out, e))?;
    let writer = ArrowWriter::try_new(file, schema.clone(), Some(props(schema)))
        .map_err(|e| DatasetError::parquet(out, e))?;
    let (mut fw, factory) = writer
        .into_serialized_writer()
        .map_err(|e| DatasetError::parquet(out, e))?;
    if md.file_metadata().schema_descr().num_columns() != fw.schema_descr().num_columns() {
        return Err(DatasetError::invalid(
            existing,
            "its columns differ from the dataset's features",
            "run `untether dataset check` on the dataset; it was changed by another tool",
        ));
    }
    let n_old = md.num_row_groups();
    for rg in md.row_groups() {
        let mut rg_out = fw
            .next_row_group()
            .map_err(|e| DatasetError::parquet(out, e))?;
        for column in rg.columns() {
            let close = ColumnCloseResult {
                bytes_written: column.compressed_size() as _,
                rows_written: rg.num_rows() as _,
                metadata: column.clone(),
                bloom_filter: None,
                column_index: None,
                offset_index: None,
            };
            rg_out
                .append_column(&src, close)
                .map_err(|e| DatasetError::parquet(out, e))?;
        }
        rg_out.close().map_err(|e| DatasetError::parquet(out, e))?;
    }
    let mut writers = factory
        .create_column_writers(n_old)
        .map_err(|e| DatasetError::parquet(out, e))?;
    let mut wi = writers.iter_mut();
    for (field, col) in schema.fields().iter().zip(batch.columns()) {
        for leaf in compute_leaves(field, col).map_err(|e| DatasetError::parquet(out, e))? {
            let w = wi.next().ok_or_else(|| {
                DatasetError::invalid(out, "more leaves than column writers", "report this bug")
            })?;
            w.write(&leaf).map_err(|e| DatasetError::parquet(out, e))?;
        }
    }
    let mut rg_out = fw
        .next_row_group()
        .map_err(|e| DatasetError::parquet(out, e))?;
    for w in writers {
        w.close()
            .map_err(|e| DatasetError::parquet(out, e))?
            .append_to_row_group(&mut rg_out)
            .map_err(|e| DatasetError::parquet(out, e))?;
    }
    rg_out.close().map_err(|e| DatasetError::parquet(out, e))?;
    let file = fw.into_inner().map_err(|e| DatasetError::parquet(out, e))?;
    file.sync_all()
        .map_err(|e| DatasetError::io("sync", out, e))?;
    Ok(())
}

// ------------------------------------------------------------------------------------------ meta tables

fn list_f64(values: &[Vec<f64>]) -> ArrayRef {
    let mut b = ListBuilder::new(Float64Builder::new()).with_field(element(DataType::Float64));
    for v in values {
        b.values().append_slice(v);
        b.append(true);
    }
    Arc::new(b.finish())
}

fn list_i64(values: &[i64]) -> ArrayRef {
    let mut b = ListBuilder::new(Int64Builder::new()).with_field(element(DataType::Int64));
    for v in values {
        b.values().append_value(*v);
        b.append(true);
    }
    Arc::new(b.finish())
}

/// (C,1,1) per row: list<list<list<double>>>.
fn list3_f64(values: &[Vec<f64>]) -> ArrayRef {
    let inner = || ListBuilder::new(Float64Builder::new()).with_field(element(DataType::Float64));
    let mid_field = element(DataType::List(element(DataType::Float64)));
    let outer_field = element(DataType::List(mid_field.clone()));
    let mut b =
        ListBuilder::new(ListBuilder::new(inner()).with_field(mid_field)).with_field(outer_field);
    for v in values {
        for x in v {
            let mid = b.values();
            mid.values().values().append_value(*x);
            mid.values().append(true);
            mid.append(true);
        }
        b.append(true);
    }
    Arc::new(b.finish())
}

fn i64_col(v: impl Iterator<Item = u64>) -> ArrayRef {
    Arc::new(Int64Array::from(v.map(|x| x as i64).collect::<Vec<_>>()))
}

/// The episodes table (golden column order: indices, videos/*, stats/* in feature order, meta/*).
pub fn episodes_batch(
    info: &Info,
    eps: &[EpisodeMeta],
    path: &Path,
) -> Result<RecordBatch, DatasetError> {
    let mut fields: Vec<Field> = Vec::new();
    let mut cols: Vec<ArrayRef> = Vec::new();
    let mut push = |name: String, col: ArrayRef| {
        fields.push(Field::new(name, col.data_type().clone(), true));
        cols.push(col);
    };
    push(
        "episode_index".into(),
        i64_col(eps.iter().map(|e| e.episode_index)),
    );
    {
        let mut b = ListBuilder::new(StringBuilder::new()).with_field(element(DataType::Utf8));
        for e in eps {
            for t in &e.tasks {
                b.values().append_value(t);
            }
            b.append(true);
        }
        push("tasks".into(), Arc::new(b.finish()));
    }
    push("length".into(), i64_col(eps.iter().map(|e| e.length)));
    push(
        "data/chunk_index".into(),
        i64_col(eps.iter().map(|e| e.data_chunk)),
    );
    push(
        "data/file_index".into(),
        i64_col(eps.iter().map(|e| e.data_file)),
    );
    push(
        "dataset_from_index".into(),
        i64_col(eps.iter().map(|e| e.dataset_from_index)),
    );
    push(
        "dataset_to_index".into(),
        i64_col(eps.iter().map(|e| e.dataset_to_index)),
    );
    for key in info.features.video_keys() {
        let loc = |e: &EpisodeMeta| e.video(&key).cloned();
        let mut missing = None;
        let locs: Vec<VideoLoc> = eps
            .iter()
            .map(|e| {
                loc(e).unwrap_or_else(|| {
                    missing = Some(e.episode_index);
                    VideoLoc {
                        key: key.clone(),
                        chunk: 0,
                        file: 0,
                        from_timestamp: 0.0,
                        to_timestamp: 0.0,
                    }
                })
            })
            .collect();
        if let Some(ep) = missing {
            return Err(DatasetError::invalid(
                path,
                format!("episode {ep} has no video location for {key}"),
                "report this bug",
            ));
        }
        push(
            format!("videos/{key}/chunk_index"),
            i64_col(locs.iter().map(|l| l.chunk)),
        );
        push(
            format!("videos/{key}/file_index"),
            i64_col(locs.iter().map(|l| l.file)),
        );
        push(
            format!("videos/{key}/from_timestamp"),
            Arc::new(Float64Array::from(
                locs.iter().map(|l| l.from_timestamp).collect::<Vec<_>>(),
            )),
        );
        push(
            format!("videos/{key}/to_timestamp"),
            Arc::new(Float64Array::from(
                locs.iter().map(|l| l.to_timestamp).collect::<Vec<_>>(),
            )),
        );
    }
    for (key, f) in info.features.iter() {
        if !f.has_stats() {
            continue;
        }
        let stats: Vec<&FeatureStats> = eps
            .iter()
            .map(|e| e.stats.iter().find(|(k, _)| k == key).map(|(_, s)| s))
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| {
                DatasetError::invalid(
                    path,
                    format!("an episode has no stats for {key}"),
                    "report this bug",
                )
            })?;
        for name in [
            "min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99",
        ] {
            let col = if name == "count" {
                list_i64(&stats.iter().map(|s| s.count as i64).collect::<Vec<_>>())
            } else {
                let v: Vec<Vec<f64>> = stats
                    .iter()
                    .map(|s| s.get(name).cloned().unwrap_or_default())
                    .collect();
                if f.is_visual() {
                    list3_f64(&v)
                } else {
                    list_f64(&v)
                }
            };
            push(format!("stats/{key}/{name}"), col);
        }
    }
    push(
        "meta/episodes/chunk_index".into(),
        i64_col(eps.iter().map(|e| e.meta_chunk)),
    );
    push(
        "meta/episodes/file_index".into(),
        i64_col(eps.iter().map(|e| e.meta_file)),
    );
    RecordBatch::try_new(Arc::new(Schema::new(fields)), cols)
        .map_err(|e| DatasetError::arrow(path, e))
}

/// The pandas metadata lerobot's tasks.parquet carries: without it the task loads as the integer 0.
pub const TASKS_PANDAS_META: &str = r#"{"index_columns": ["task"], "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}], "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null}, {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}], "attributes": {}, "creator": {"library": "pyarrow", "version": "26.0.1"}, "pandas_version": "2.3.3"}"#;

pub fn tasks_bytes(tasks: &[String], path: &Path) -> Result<Vec<u8>, DatasetError> {
    let md: HashMap<String, String> =
        [("pandas".to_string(), TASKS_PANDAS_META.to_string())].into();
    let schema = Arc::new(
        Schema::new(vec![
            Field::new("task_index", DataType::Int64, true),
            Field::new("task", DataType::Utf8, true),
        ])
        .with_metadata(md),
    );
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(Int64Array::from(
                (0..tasks.len() as i64).collect::<Vec<_>>(),
            )),
            Arc::new(StringArray::from(tasks.to_vec())),
        ],
    )
    .map_err(|e| DatasetError::arrow(path, e))?;
    parquet_bytes(&schema, &[batch], path)
}

/// stats.json: the pooled statistics of every feature with stats, in feature order.
pub fn stats_json(info: &Info, eps: &[EpisodeMeta]) -> String {
    let mut m = serde_json::Map::new();
    for (key, f) in info.features.iter() {
        if !f.has_stats() {
            continue;
        }
        let parts: Vec<&FeatureStats> = eps
            .iter()
            .filter_map(|e| e.stats.iter().find(|(k, _)| k == key).map(|(_, s)| s))
            .collect();
        if let Some(s) = FeatureStats::aggregate(&parts) {
            m.insert(key.to_string(), s.to_json());
        }
    }
    serde_json::to_string_pretty(&serde_json::Value::Object(m)).unwrap_or_else(|_| "{}".into())
}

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

/// A staged file: written at `tmp`, renamed to `target` on commit.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Staged {
    pub tmp: PathBuf,
    pub target: PathBuf,
}

pub const JOURNAL: &str = "journal.json";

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
    open: Option<(PathBuf, ArrowWriter<File>)>,
    videos: Vec<VideoTrack>,
    staged: Vec<Staged>,
    tasks_dirty: bool,
    /// Where ffmpeg is (for concatenation).
    ffmpeg: String,
}

impl DatasetWriter {
    /// Start a dataset in `root` (which may hold only untether's state folder).
    pub fn create(root: &Path, info: Info, durable: bool) -> Result<DatasetWriter, DatasetError> {
        let schema = data_schema(&info, &root.join("meta/info.json"))?;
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
        let tasks = super::load::read_tasks(root)?;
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
        if root.join("meta/info.json").exists() {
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
        data: &EpisodeData,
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
        let info_path = self.root.join("meta/info.json");
        let batch = episode_batch(
            &self.schema,
            data,
            episode_index,
            index_from,
            self.info.fps,
            &task_index,
            &info_path,
        )?;

        // Data file: lerobot's rule — a new file once the current one would reach the cap.
        let cap = self.info.data_files_size_in_mb * 1024 * 1024;
        let ep_bytes = data.approx_bytes() / 3; // snappy + dictionary pages shrink it roughly this much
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
        if self.durable {
            let tmp = tmp_path(&target);
            if append && target.exists() {
                append_row_group(&target, &tmp, &self.schema, &batch)?;
            } else {
                write_synced(&tmp, &parquet_bytes(&self.schema, &[batch], &target)?)?;
            }
            self.data_bytes = file_len(&tmp);
            self.stage(tmp, target);
        } else {
            if !append {
                self.close_open_data()?;
                let f =
                    File::create(&target).map_err(|e| DatasetError::io("create", &target, e))?;
                let w = ArrowWriter::try_new(f, self.schema.clone(), Some(props(&self.schema)))
                    .map_err(|e| DatasetError::parquet(&target, e))?;
                self.open = Some((target.clone(), w));
            }
            if let Some((p, w)) = self.open.as_mut() {
                w.write(&batch).map_err(|e| DatasetError::parquet(p, e))?;
                w.flush().map_err(|e| DatasetError::parquet(p, e))?;
                self.data_bytes = w.bytes_written() as u64;
            }
        }
        self.data_current = Some((chunk, file));

        let mut stats = numeric_stats(&self.info, data, episode_index, index_from, &task_index);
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
        if let Some((p, w)) = self.open.take() {
            let f = w.into_inner().map_err(|e| DatasetError::parquet(&p, e))?;
            f.sync_all().map_err(|e| DatasetError::io("sync", &p, e))?;
        }
        Ok(())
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
                    write_synced(&target, &bytes)
                }
            };
        // The episodes file holding the newest episode (older files are left as they are).
        let (mc, mf) = self
            .episodes
            .last()
            .map(|e| (e.meta_chunk, e.meta_file))
            .unwrap_or((0, 0));
        let rel = format_path(
            "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "",
            mc,
            mf,
        );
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
            let bytes = tasks_bytes(&self.tasks, &root.join("meta/tasks.parquet"))?;
            put(self, "meta/tasks.parquet".into(), bytes)?;
            self.tasks_dirty = false;
        }
        let stats = stats_json(&self.info, &self.episodes);
        put(self, "meta/stats.json".into(), stats.into_bytes())?;
        let info = self.info.to_json();
        put(self, "meta/info.json".into(), info.into_bytes())?;
        Ok(())
    }

    /// Durable commit: journal the staged renames, run them, drop the journal.
    fn commit(&mut self) -> Result<(), DatasetError> {
        self.stage_meta()?;
        let journal = self.root.join(STATE_DIR).join(JOURNAL);
        let text = serde_json::to_string(&self.staged).map_err(|source| DatasetError::Json {
            path: journal.clone(),
            source,
        })?;
        prepare_undo(&self.root, &self.staged)?;
        write_atomic(&journal, text.as_bytes())?;
        let staged = std::mem::take(&mut self.staged);
        run_renames(&staged)?;
        std::fs::remove_file(&journal).map_err(|e| DatasetError::io("remove", &journal, e))?;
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

/// Rename every staged file whose temp version still exists (idempotent: safe to redo after a crash).
pub fn run_renames(staged: &[Staged]) -> Result<(), DatasetError> {
    for s in staged {
        if s.tmp.exists() {
            std::fs::rename(&s.tmp, &s.target)
                .map_err(|e| DatasetError::io("rename into place", &s.target, e))?;
        }
    }
    Ok(())
}

fn move_or_copy(from: &Path, to: &Path) -> Result<(), DatasetError> {
    if std::fs::rename(from, to).is_ok() {
        return Ok(());
    }
    std::fs::copy(from, to).map_err(|e| DatasetError::io("copy", to, e))?;
    Ok(())
}

/// `DEFAULT_FEATURES` are computed by the writer; this is used by callers that build `EpisodeData`.
pub fn is_default_feature(key: &str) -> bool {
    DEFAULT_FEATURES.contains(&key)
}

/// Keep the versions a commit is about to replace (hard links, free) so the last episode can be
/// discarded in place: `undo/restore.json` lists what to put back, `undo/new.json` what to remove.
fn prepare_undo(root: &Path, staged: &[Staged]) -> Result<(), DatasetError> {
    use super::repair::UNDO_DIR;
    let undo = root.join(STATE_DIR).join(UNDO_DIR);
    if undo.exists() {
        std::fs::remove_dir_all(&undo).map_err(|e| DatasetError::io("remove", &undo, e))?;
    }
    std::fs::create_dir_all(&undo).map_err(|e| DatasetError::io("create folder", &undo, e))?;
    let mut restore = Vec::new();
    let mut new = Vec::new();
    for (i, s) in staged.iter().enumerate() {
        if s.target.exists() {
            let keep = undo.join(format!("{i}"));
            if std::fs::hard_link(&s.target, &keep).is_err() {
                std::fs::copy(&s.target, &keep).map_err(|e| DatasetError::io("copy", &keep, e))?;
            }
            restore.push(Staged {
                tmp: keep,
                target: s.target.clone(),
            });
        } else {
            new.push(s.target.clone());
        }
    }
    let restore_json = serde_json::to_string(&restore).unwrap_or_else(|_| "[]".into());
    let new_json = serde_json::to_string(&new).unwrap_or_else(|_| "[]".into());
    write_atomic(&undo.join("restore.json"), restore_json.as_bytes())?;
    write_atomic(&undo.join("new.json"), new_json.as_bytes())?;
    Ok(())
}

/// Whether the last commit can be undone (its previous versions are still kept).
pub fn can_undo(root: &Path) -> bool {
    root.join(STATE_DIR)
        .join(super::repair::UNDO_DIR)
        .join("restore.json")
        .exists()
}

/// Put back the files the last commit replaced and remove the ones it created (journaled: an
/// interrupted undo is finished by `repair`).
pub fn undo_last_commit(root: &Path) -> Result<(), DatasetError> {
    use super::repair::{remove_new_files, UNDO_DIR, UNDO_JOURNAL};
    let undo = root.join(STATE_DIR).join(UNDO_DIR);
    let list = undo.join("restore.json");
    let text = std::fs::read_to_string(&list).map_err(|e| DatasetError::io("read", &list, e))?;
    let restore: Vec<Staged> =
        serde_json::from_str(&text).map_err(|source| DatasetError::Json {
            path: list.clone(),
            source,
        })?;
    let journal = root.join(STATE_DIR).join(UNDO_JOURNAL);
    write_atomic(&journal, text.as_bytes())?;
    run_renames(&restore)?;
    remove_new_files(root)?;
    std::fs::remove_file(&journal).map_err(|e| DatasetError::io("remove", &journal, e))?;
    std::fs::remove_dir_all(&undo).map_err(|e| DatasetError::io("remove", &undo, e))?;
    Ok(())
}

/// Forget the undo information (a new take started: the last episode is final).
pub fn drop_undo(root: &Path) {
    let _ = std::fs::remove_dir_all(root.join(STATE_DIR).join(super::repair::UNDO_DIR));
}
