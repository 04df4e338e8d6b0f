//! The bytes of the LeRobot v3.0 files, exactly as lerobot 0.6.1 writes them: the data batch of an
//! episode with the golden dataset's column types (`[n]` → FixedSizeList<Float32>[n] with child
//! `element`, `[1]` → scalar, int64 indices) and the `huggingface` schema metadata, snappy parquet bytes
//! with one row group per episode (and the byte-for-byte row-group append), the `meta/episodes` rows,
//! `meta/tasks.parquet` with its pandas index metadata, and `meta/stats.json`. Pure encoding: no file
//! placement (that is `write`), no commit (that is `commit`).

use super::columns::{element, writable_type};
use super::error::DatasetError;
use super::meta::{EpisodeFrames, EpisodeMeta, ImageCell, Info, Values, VideoLoc};
use super::stats::FeatureStats;
use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{
    ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch,
    StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema, SchemaRef};
use parquet::arrow::arrow_writer::{compute_leaves, ArrowRowGroupWriterFactory, ArrowWriter};
use parquet::arrow::ArrowSchemaConverter;
use parquet::basic::Compression;
use parquet::column::writer::ColumnCloseResult;
use parquet::file::metadata::{KeyValue, ParquetMetaData};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::SchemaDescriptor;
use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

// ------------------------------------------------------------------------------------------ schemas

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
        if f.dtype == "image" {
            // As lerobot stores a camera of PNG frames (datasets' `Image` feature).
            fields.push(Field::new(&key, image_type(), true));
            hf.push(format!("\"{key}\": {{\"_type\": \"Image\"}}"));
            continue;
        }
        let dt = writable_type(&f.dtype, &f.shape).ok_or_else(|| {
            DatasetError::invalid(
                path,
                format!(
                    "feature {key:?} ({} {:?}) cannot be written",
                    f.dtype, f.shape
                ),
                "untether writes 1-D float32/float64/int64 features, videos and PNG images",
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

/// The column type of an image feature: `struct<bytes: binary, path: string>`.
fn image_type() -> DataType {
    DataType::Struct(Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ]))
}

/// The image column of `cells`.
fn image_array(cells: &[ImageCell]) -> Result<ArrayRef, arrow_schema::ArrowError> {
    let bytes = BinaryArray::from_iter(cells.iter().map(|c| c.bytes.as_deref()));
    let paths = StringArray::from_iter(cells.iter().map(|c| c.path.as_deref()));
    let DataType::Struct(fields) = image_type() else {
        unreachable!("image_type is a struct")
    };
    Ok(Arc::new(StructArray::try_new(
        fields,
        vec![Arc::new(bytes), Arc::new(paths)],
        None,
    )?))
}

fn fingerprint(s: &str) -> u64 {
    // FNV-1a: stable across runs (the value only has to look like the HF fingerprint).
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x1000_0000_01b3)
    })
}

pub fn props(schema: &Schema) -> WriterProperties {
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
    data: &EpisodeFrames,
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
            _ if matches!(field.data_type(), DataType::Struct(_)) => {
                let cells = data
                    .images
                    .iter()
                    .find(|(k, _)| k == name)
                    .map(|(_, c)| c)
                    .filter(|c| c.len() == n)
                    .ok_or_else(|| {
                        DatasetError::invalid(
                            path,
                            format!("episode has no {n} image cells for {name:?}"),
                            "report this bug",
                        )
                    })?;
                image_array(cells).map_err(|e| DatasetError::arrow(path, e))?
            }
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
    data: &EpisodeFrames,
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

/// A data file being written one row group per episode: each row group either encoded from a record
/// batch, or copied from a source file column chunk by column chunk (the encoded pages as they are,
/// no decode), with the columns that change encoded anew.
pub struct DataFileWriter {
    path: PathBuf,
    schema: SchemaRef,
    fw: SerializedFileWriter<File>,
    factory: ArrowRowGroupWriterFactory,
}

/// A source data file whose row groups a `DataFileWriter` can copy: the open file and its footer.
pub struct RowGroupSource {
    pub path: PathBuf,
    pub file: File,
    pub meta: Arc<ParquetMetaData>,
}

impl DataFileWriter {
    pub fn create(path: &Path, schema: &SchemaRef) -> Result<DataFileWriter, DatasetError> {
        let f = File::create(path).map_err(|e| DatasetError::io("create", path, e))?;
        let w = ArrowWriter::try_new(f, schema.clone(), Some(props(schema)))
            .map_err(|e| DatasetError::parquet(path, e))?;
        let (fw, factory) = w
            .into_serialized_writer()
            .map_err(|e| DatasetError::parquet(path, e))?;
        Ok(DataFileWriter {
            path: path.to_path_buf(),
            schema: schema.clone(),
            fw,
            factory,
        })
    }

    pub fn bytes_written(&self) -> u64 {
        self.fw.bytes_written() as u64
    }

    /// `batch` as the next row group (what `ArrowWriter::write` + `flush` write).
    pub fn write_batch(&mut self, batch: &RecordBatch) -> Result<(), DatasetError> {
        let out = &self.path;
        let n = self.fw.flushed_row_groups().len();
        let mut writers = self
            .factory
            .create_column_writers(n)
            .map_err(|e| DatasetError::parquet(out, e))?;
        let mut wi = writers.iter_mut();
        for (field, col) in self.schema.fields().iter().zip(batch.columns()) {
            for leaf in compute_leaves(field, col).map_err(|e| DatasetError::parquet(out, e))? {
                let w = wi.next().ok_or_else(|| {
                    DatasetError::invalid(out, "more leaves than column writers", "report this bug")
                })?;
                w.write(&leaf).map_err(|e| DatasetError::parquet(out, e))?;
            }
        }
        let mut rg = self
            .fw
            .next_row_group()
            .map_err(|e| DatasetError::parquet(out, e))?;
        for w in writers {
            w.close()
                .map_err(|e| DatasetError::parquet(out, e))?
                .append_to_row_group(&mut rg)
                .map_err(|e| DatasetError::parquet(out, e))?;
        }
        rg.close().map_err(|e| DatasetError::parquet(out, e))?;
        Ok(())
    }

    /// Row group `row_group` of `src` as the next row group: every column chunk copied as it is
    /// (pages, dictionary and statistics byte for byte; the offsets moved), except the top-level
    /// columns in `fresh` (name, its `num_rows` values), which are encoded anew. The source's columns
    /// must be ours (`copyable_from`).
    pub fn copy_row_group(
        &mut self,
        src: &RowGroupSource,
        row_group: usize,
        fresh: &[(&str, ArrayRef)],
    ) -> Result<(), DatasetError> {
        let out = &self.path;
        let rg_meta = src.meta.row_group(row_group);
        let rows = rg_meta.num_rows();
        let map = leaf_map(
            self.fw.schema_descr(),
            src.meta.file_metadata().schema_descr(),
        )
        .ok_or_else(|| {
            DatasetError::invalid(
                &src.path,
                "its columns are not the ones this dataset writes",
                "report this bug (such a file is rewritten, not copied)",
            )
        })?;
        let roots: Vec<usize> = (0..map.len())
            .map(|l| self.fw.schema_descr().get_column_root_idx(l))
            .collect();
        let fresh_root = |leaf: usize| -> Option<&ArrayRef> {
            let name = self.schema.field(roots[leaf]).name();
            fresh.iter().find(|(n, _)| *n == name).map(|(_, a)| a)
        };
        let mut writers = if fresh.is_empty() {
            Vec::new()
        } else {
            let n = self.fw.flushed_row_groups().len();
            self.factory
                .create_column_writers(n)
                .map_err(|e| DatasetError::parquet(out, e))?
        };
        // The fresh columns are encoded first (their writers are independent of the row group's).
        let mut encoded: Vec<Option<parquet::arrow::arrow_writer::ArrowColumnChunk>> =
            Vec::with_capacity(map.len());
        let mut writers_iter = writers.drain(..);
        let mut leaf = 0usize;
        while leaf < map.len() {
            let root = roots[leaf];
            match fresh_root(leaf) {
                None => {
                    let _ = writers_iter.next();
                    encoded.push(None);
                    leaf += 1;
                }
                Some(array) => {
                    if array.len() as i64 != rows {
                        return Err(DatasetError::invalid(
                            out,
                            format!("a fresh column has {} values for {rows} rows", array.len()),
                            "report this bug",
                        ));
                    }
                    let field = self.schema.field(root);
                    for l in
                        compute_leaves(field, array).map_err(|e| DatasetError::parquet(out, e))?
                    {
                        let mut w = writers_iter.next().ok_or_else(|| {
                            DatasetError::invalid(
                                out,
                                "more leaves than column writers",
                                "report this bug",
                            )
                        })?;
                        w.write(&l).map_err(|e| DatasetError::parquet(out, e))?;
                        encoded.push(Some(w.close().map_err(|e| DatasetError::parquet(out, e))?));
                        leaf += 1;
                    }
                }
            }
        }
        drop(writers_iter);
        let mut rg = self
            .fw
            .next_row_group()
            .map_err(|e| DatasetError::parquet(out, e))?;
        for (leaf, chunk) in encoded.into_iter().enumerate() {
            match chunk {
                Some(c) => c
                    .append_to_row_group(&mut rg)
                    .map_err(|e| DatasetError::parquet(out, e))?,
                None => {
                    let column = rg_meta.column(map[leaf]);
                    let close = ColumnCloseResult {
                        bytes_written: column.compressed_size() as _,
                        rows_written: rows as _,
                        metadata: column.clone(),
                        bloom_filter: None,
                        column_index: None,
                        offset_index: None,
                    };
                    rg.append_column(&src.file, close)
                        .map_err(|e| DatasetError::parquet(out, e))?;
                }
            }
        }
        rg.close().map_err(|e| DatasetError::parquet(out, e))?;
        Ok(())
    }

    /// Row groups of `src` can be copied into this file: every column of ours is one of its columns,
    /// with the same path and type.
    pub fn copyable_from(schema: &SchemaRef, src: &SchemaDescriptor) -> bool {
        ArrowSchemaConverter::new()
            .convert(schema)
            .ok()
            .and_then(|ours| leaf_map(&ours, src))
            .is_some()
    }

    /// Write the footer (the file is not synced: the edit syncs its whole build at once).
    pub fn close(self) -> Result<(), DatasetError> {
        let p = self.path;
        self.fw
            .into_inner()
            .map_err(|e| DatasetError::parquet(&p, e))?;
        Ok(())
    }
}

/// For each leaf column of `ours`, the leaf of `src` with the same path and the same type; `None` when
/// one is missing or differs.
fn leaf_map(ours: &SchemaDescriptor, src: &SchemaDescriptor) -> Option<Vec<usize>> {
    ours.columns()
        .iter()
        .map(|c| {
            src.columns()
                .iter()
                .position(|s| s.path() == c.path())
                .filter(|&i| src.column(i).as_ref() == c.as_ref())
        })
        .collect()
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
