//! Arrow/parquet access, once for the whole library: open a parquet file and read (some of) its columns,
//! turn a column into integers, floats, a [`Series`] or strings, the dtype → arrow type map of
//! info.json features, and one cell as JSON (for check's messages).
//!
//! The readers come in two flavours. Lenient ones return `Option` (None when the column has a type
//! that cannot mean what was asked) and `None` per null row; review and check use them and never fail
//! on odd data. Strict ones (`strict_*`, `read_batches`, `column`) return a [`DatasetError`] naming the
//! file and column; resume and delete use them. Type dispatch is arrow's own (`downcast_integer!`,
//! `AsArray::as_*_opt`), not hand-written ladders. Imports only `error` from the library.

use super::error::DatasetError;
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type};
use arrow_array::{downcast_integer, Array, ArrayRef, ArrowPrimitiveType, RecordBatch};
use arrow_schema::{DataType, Field, FieldRef};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;
use serde_json::Value;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

// ------------------------------------------------------------------------------------------ files

/// Open a parquet file for reading with arrow (lenient reader's errors).
pub fn open_parquet(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<File>, DatasetError> {
    let f = File::open(path).map_err(|e| DatasetError::unreadable(path, e))?;
    ParquetRecordBatchReaderBuilder::try_new(f).map_err(|e| DatasetError::not_parquet(path, e))
}

/// Read the named top-level columns (those that exist) of the given row groups (None = all).
pub fn read_columns(
    path: &Path,
    names: &[&str],
    row_groups: Option<Vec<usize>>,
) -> Result<Vec<RecordBatch>, DatasetError> {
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
    let reader = builder
        .build()
        .map_err(|e| DatasetError::not_parquet(path, e))?;
    let mut out = Vec::new();
    for b in reader {
        out.push(b.map_err(|e| DatasetError::not_parquet(path, e))?);
    }
    Ok(out)
}

/// All record batches of a parquet file (strict reader's errors).
pub fn read_batches(path: &Path) -> Result<Vec<RecordBatch>, DatasetError> {
    let f = File::open(path).map_err(|e| DatasetError::io("open", path, e))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(f)
        .map_err(|e| DatasetError::parquet(path, e))?
        .with_batch_size(65_536)
        .build()
        .map_err(|e| DatasetError::parquet(path, e))?;
    reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| DatasetError::arrow(path, e))
}

/// A column that must be there.
pub fn column<'a>(
    b: &'a RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a ArrayRef, DatasetError> {
    b.column_by_name(name).ok_or_else(|| {
        DatasetError::invalid(
            path,
            format!("column {name:?} is missing"),
            "the file was not written by lerobot v3.0 (or untether); run `untether dataset check`",
        )
    })
}

// ------------------------------------------------------------------------------------------ lenient

/// The values of an integer column of any width, widened to i128 so that every i8..u64 value is exact
/// (None for other types). `ints` then wraps u64 above i64::MAX like `as i64` and `floats` takes the
/// exact value, so odd data stays visible to check and review instead of turning into nulls.
fn integers(a: &dyn Array) -> Option<Vec<Option<i128>>> {
    fn collect<T: ArrowPrimitiveType>(a: &dyn Array) -> Option<Vec<Option<i128>>>
    where
        T::Native: Into<i128>,
    {
        Some(
            a.as_primitive_opt::<T>()?
                .iter()
                .map(|v| v.map(Into::into))
                .collect(),
        )
    }
    macro_rules! typed {
        ($t:ty, $a:expr) => {
            collect::<$t>($a)
        };
    }
    downcast_integer! {
        a.data_type() => (typed, a),
        _ => None,
    }
}

/// Integers of a column, whatever integer or float type it has (None per null or unusable row).
pub fn ints(a: &dyn Array) -> Option<Vec<Option<i64>>> {
    match a.data_type() {
        DataType::Float64 | DataType::Float32 => floats(a).map(|v| {
            v.into_iter()
                .map(|x| x.filter(|f| f.is_finite()).map(|f| f.round() as i64))
                .collect()
        }),
        _ => integers(a).map(|v| v.into_iter().map(|x| x.map(|i| i as i64)).collect()),
    }
}

/// Floats of a scalar numeric (or boolean) column.
pub fn floats(a: &dyn Array) -> Option<Vec<Option<f64>>> {
    if let Some(x) = a.as_primitive_opt::<Float64Type>() {
        return Some(x.iter().collect());
    }
    if let Some(x) = a.as_primitive_opt::<Float32Type>() {
        return Some(x.iter().map(|v| v.map(f64::from)).collect());
    }
    if let Some(x) = a.as_boolean_opt() {
        return Some(
            x.iter()
                .map(|v| v.map(|b| if b { 1.0 } else { 0.0 }))
                .collect(),
        );
    }
    integers(a).map(|v| v.into_iter().map(|x| x.map(|i| i as f64)).collect())
}

/// The rows of a list or large-list column (None per null row).
fn list_rows(a: &dyn Array) -> Option<Vec<Option<ArrayRef>>> {
    if let Some(l) = a.as_list_opt::<i32>() {
        return Some(l.iter().collect());
    }
    a.as_list_opt::<i64>().map(|l| l.iter().collect())
}

/// Strings of a utf8 or large-utf8 column.
fn strings(a: &dyn Array) -> Option<Vec<Option<String>>> {
    if let Some(s) = a.as_string_opt::<i32>() {
        return Some(s.iter().map(|v| v.map(str::to_string)).collect());
    }
    a.as_string_opt::<i64>()
        .map(|s| s.iter().map(|v| v.map(str::to_string)).collect())
}

/// Strings of a list<utf8> (or a plain utf8) column, one Vec per row.
pub fn string_lists(a: &dyn Array) -> Option<Vec<Vec<String>>> {
    if let Some(s) = strings(a) {
        return Some(s.into_iter().map(|x| x.into_iter().collect()).collect());
    }
    let mut out = Vec::new();
    for l in list_rows(a)? {
        match l {
            Some(v) => out.push(strings(v.as_ref())?.into_iter().flatten().collect()),
            None => out.push(Vec::new()),
        }
    }
    Some(out)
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

/// A numeric column (scalar, fixed-size list or list of numbers) as `dim` floats per row.
/// Ragged lists are padded with NaN to the longest row.
pub fn series(a: &dyn Array) -> Option<Series> {
    let nan = |x: Option<f64>| x.map(|f| f as f32).unwrap_or(f32::NAN);
    if let Some(v) = floats(a) {
        return Some(Series {
            dim: 1,
            values: v.into_iter().map(nan).collect(),
        });
    }
    if let Some(l) = a.as_fixed_size_list_opt() {
        let dim = usize::try_from(l.value_length()).ok()?;
        let child = floats(l.values().as_ref())?;
        let offset = l.offset() * dim;
        let mut values = Vec::with_capacity(l.len() * dim);
        for r in 0..l.len() {
            for d in 0..dim {
                let v = if l.is_null(r) {
                    None
                } else {
                    child.get(offset + r * dim + d).copied().flatten()
                };
                values.push(nan(v));
            }
        }
        return Some(Series { dim, values });
    }
    let mut parsed = Vec::new();
    for r in list_rows(a)? {
        parsed.push(match r {
            Some(v) => floats(v.as_ref())?,
            None => Vec::new(),
        });
    }
    let dim = parsed.iter().map(Vec::len).max().unwrap_or(0).max(1);
    let mut values = Vec::with_capacity(parsed.len() * dim);
    for r in parsed {
        for d in 0..dim {
            values.push(nan(r.get(d).copied().flatten()));
        }
    }
    Some(Series { dim, values })
}

/// `ints` of a named column of a batch.
pub fn batch_ints(b: &RecordBatch, name: &str) -> Option<Vec<Option<i64>>> {
    b.column_by_name(name).and_then(|c| ints(c.as_ref()))
}

/// `floats` of a named column of a batch.
pub fn batch_floats(b: &RecordBatch, name: &str) -> Option<Vec<Option<f64>>> {
    b.column_by_name(name).and_then(|c| floats(c.as_ref()))
}

/// The bytes of row `r` of a binary column, or of the `bytes` field of an image struct.
pub fn binary_at(a: &dyn Array, r: usize) -> Option<Vec<u8>> {
    if let Some(s) = a.as_struct_opt() {
        let bytes = s.column_by_name("bytes")?;
        return binary_at(bytes.as_ref(), r);
    }
    if let Some(b) = a.as_binary_opt::<i32>() {
        return (!b.is_null(r)).then(|| b.value(r).to_vec());
    }
    if let Some(b) = a.as_binary_opt::<i64>() {
        return (!b.is_null(r)).then(|| b.value(r).to_vec());
    }
    None
}

/// One cell as JSON: integers, floats, strings, lists of strings, (nested) lists of numbers; anything
/// else as `"<type>"`.
pub fn cell_json(a: &dyn Array, r: usize) -> Value {
    if a.is_null(r) {
        return Value::Null;
    }
    let one = a.slice(r, 1);
    if let Some(v) = integers(one.as_ref()) {
        return v[0].map(|i| Value::from(i as i64)).unwrap_or(Value::Null);
    }
    if let Some(v) = floats(one.as_ref()) {
        return v[0].map(Value::from).unwrap_or(Value::Null);
    }
    if let Some(s) = strings(one.as_ref()) {
        return s[0].clone().map(Value::from).unwrap_or(Value::Null);
    }
    if let Some(s) = string_lists(one.as_ref()) {
        return Value::from(s[0].clone());
    }
    // Lists of numbers (stats): flatten nested lists.
    fn flat(a: &dyn Array, out: &mut Vec<Value>) -> bool {
        if let Some(v) = floats(a) {
            out.extend(
                v.into_iter()
                    .map(|x| x.map(Value::from).unwrap_or(Value::Null)),
            );
            return true;
        }
        if let Some(l) = a.as_list_opt::<i32>() {
            return (0..l.len()).all(|i| flat(l.value(i).as_ref(), out));
        }
        if let Some(l) = a.as_fixed_size_list_opt() {
            return (0..l.len()).all(|i| flat(l.value(i).as_ref(), out));
        }
        if let Some(l) = a.as_list_opt::<i64>() {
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

// ------------------------------------------------------------------------------------------ strict

/// Integer column values (int64 or int32 only).
pub fn strict_ints(a: &dyn Array, path: &Path, name: &str) -> Result<Vec<i64>, DatasetError> {
    match (a.data_type(), integers(a)) {
        (DataType::Int64 | DataType::Int32, Some(v)) => Ok(v
            .into_iter()
            .map(|x| x.unwrap_or_default() as i64)
            .collect()),
        (other, _) => Err(DatasetError::invalid(
            path,
            format!("column {name:?} is {other}, expected int64"),
            "run `untether dataset check`",
        )),
    }
}

/// Number column values (float64, float32, int64 or int32).
pub fn strict_floats(a: &dyn Array, path: &Path, name: &str) -> Result<Vec<f64>, DatasetError> {
    match (a.data_type(), floats(a)) {
        (DataType::Float64 | DataType::Float32 | DataType::Int64 | DataType::Int32, Some(v)) => {
            Ok(v.into_iter().map(Option::unwrap_or_default).collect())
        }
        (other, _) => Err(DatasetError::invalid(
            path,
            format!("column {name:?} is {other}, expected a number"),
            "run `untether dataset check`",
        )),
    }
}

/// Every number inside a (nested) list value, flattened (respecting slices), and whether the value
/// was a list of lists.
pub fn flat_numbers(
    a: &dyn Array,
    path: &Path,
    name: &str,
) -> Result<(Vec<f64>, bool), DatasetError> {
    let nested_child = |t: &DataType| matches!(t, DataType::List(_) | DataType::LargeList(_));
    if let Some(l) = a.as_list_opt::<i32>() {
        let off = l.value_offsets();
        let (start, end) = (off[0] as usize, off[off.len() - 1] as usize);
        let (v, _) = flat_numbers(l.values().slice(start, end - start).as_ref(), path, name)?;
        return Ok((v, nested_child(&l.value_type())));
    }
    if let Some(l) = a.as_list_opt::<i64>() {
        let off = l.value_offsets();
        let (start, end) = (off[0] as usize, off[off.len() - 1] as usize);
        let (v, _) = flat_numbers(l.values().slice(start, end - start).as_ref(), path, name)?;
        return Ok((v, nested_child(&l.value_type())));
    }
    if let Some(l) = a.as_fixed_size_list_opt() {
        // arrow-rs slices the child values of a fixed-size list together with the list.
        return flat_numbers(l.values().as_ref(), path, name);
    }
    Ok((strict_floats(a, path, name)?, false))
}

// ------------------------------------------------------------------------------------------ types

/// The list child field lerobot (pyarrow) writes: `element`, nullable.
pub fn element(dt: DataType) -> FieldRef {
    Arc::new(Field::new("element", dt, true))
}

/// The arrow type of the data column of a feature: `[1]` (or `[]`) → scalar, `[n]` →
/// FixedSizeList<scalar>[n] with child `element`. None for dtypes that are not plain numbers.
pub fn arrow_type(dtype: &str, shape: &[usize]) -> Option<DataType> {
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
    match shape {
        [1] | [] => Some(scalar),
        [n] => Some(DataType::FixedSizeList(element(scalar), *n as i32)),
        _ => None,
    }
}

/// The arrow type untether writes for a feature (1-D float32/float64/int64 only).
pub fn writable_type(dtype: &str, shape: &[usize]) -> Option<DataType> {
    let writable = matches!(dtype, "float32" | "float64" | "int64") && shape.len() == 1;
    writable.then(|| arrow_type(dtype, shape)).flatten()
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::{Int32Array, ListArray, StringArray, UInt8Array};

    #[test]
    fn integers_of_any_width_and_floats_round() {
        let a = UInt8Array::from(vec![Some(3), None]);
        assert_eq!(ints(&a), Some(vec![Some(3), None]));
        let f = arrow_array::Float32Array::from(vec![1.6, f32::NAN]);
        assert_eq!(ints(&f), Some(vec![Some(2), None]));
        assert_eq!(ints(&StringArray::from(vec!["x"])), None);
    }

    #[test]
    fn unsigned_beyond_i64_stays_visible() {
        // As before the fold: `ints` wraps like `as i64` (a negative index check reports), `floats`
        // keeps the exact value; neither turns the row into a null.
        let a = arrow_array::UInt64Array::from(vec![Some(u64::MAX), Some(7), None]);
        assert_eq!(ints(&a), Some(vec![Some(-1), Some(7), None]));
        assert_eq!(
            floats(&a),
            Some(vec![Some(u64::MAX as f64), Some(7.0), None])
        );
        assert_eq!(cell_json(&a, 0), serde_json::json!(-1));
        let n = arrow_array::Int64Array::from(vec![-3]);
        assert_eq!(ints(&n), Some(vec![Some(-3)]));
    }

    #[test]
    fn strict_ints_name_the_column() {
        let a = UInt8Array::from(vec![1]);
        let e = strict_ints(&a, Path::new("f.parquet"), "c").unwrap_err();
        assert!(e.to_string().contains("column \"c\" is UInt8"), "{e}");
        let ok = Int32Array::from(vec![4, 5]);
        assert_eq!(strict_ints(&ok, Path::new("f"), "c").unwrap(), vec![4, 5]);
    }

    #[test]
    fn ragged_lists_pad_with_nan() {
        let l = ListArray::from_iter_primitive::<arrow_array::types::Int64Type, _, _>(vec![
            Some(vec![Some(1), Some(2)]),
            Some(vec![Some(3)]),
        ]);
        let s = series(&l).unwrap();
        assert_eq!(s.dim, 2);
        assert_eq!(s.row(0), &[1.0, 2.0]);
        assert!(s.get(1, 1).unwrap().is_nan());
        assert_eq!(cell_json(&l, 0), serde_json::json!([1.0, 2.0]));
    }

    #[test]
    fn writer_types_are_a_subset() {
        assert_eq!(writable_type("float32", &[1]), Some(DataType::Float32));
        assert_eq!(writable_type("int32", &[1]), None);
        assert_eq!(writable_type("float32", &[]), None);
        assert_eq!(arrow_type("int32", &[]), Some(DataType::Int32));
    }
}
