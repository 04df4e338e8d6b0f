//! Salvage of a parquet file its writer never closed: lerobot 0.6.1 keeps the data file's
//! `ParquetWriter` open across episodes, so a recording that crashes (or is killed) leaves the row
//! groups of every saved episode on disk but no footer, and no reader opens the file. The pages are
//! all there, each behind a Thrift page header (the `thrift` crate reads them); the schema is the one
//! info.json describes (`encode::data_schema`). `footerless` walks the pages, groups them into column
//! chunks (pyarrow, as lerobot calls it, starts every chunk with a dictionary page), the chunks into
//! whole row groups (one chunk per leaf column), and writes the file again with a footer the parquet
//! crate builds (`ParquetMetaDataWriter`). A row group cut short by the crash is left out.

use parquet::arrow::ArrowSchemaConverter;
use parquet::basic::{Compression, Encoding};
use parquet::file::metadata::{
    ColumnChunkMetaData, FileMetaData, KeyValue, ParquetMetaData, ParquetMetaDataWriter,
    RowGroupMetaData,
};
use std::io::{Cursor, Write};
use std::path::Path;
use std::sync::Arc;
use thrift::protocol::{TCompactInputProtocol, TInputProtocol, TType};

const MAGIC: &[u8; 4] = b"PAR1";

/// A page header's fields that salvage needs.
#[derive(Debug, Clone, Copy, Default)]
struct Page {
    /// Offset of the header in the file.
    offset: u64,
    header_len: u64,
    kind: i32,
    compressed: u64,
    uncompressed: u64,
    /// Values (leaf values with nulls) of a data page; entries of a dictionary page.
    values: i64,
    encoding: i32,
}

const DATA_PAGE: i32 = 0;
const DICTIONARY_PAGE: i32 = 2;
const DATA_PAGE_V2: i32 = 3;

/// True when `path` starts as a parquet file but has no footer (its last 4 bytes are not `PAR1`).
/// Reads 8 bytes, never the file.
pub fn is_footerless(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let read = || -> std::io::Result<bool> {
        let mut f = std::fs::File::open(path)?;
        let len = f.metadata()?.len();
        let mut head = [0u8; 4];
        f.read_exact(&mut head)?;
        if &head != MAGIC {
            return Ok(false);
        }
        if len < 12 {
            return Ok(true);
        }
        let mut tail = [0u8; 4];
        f.seek(SeekFrom::End(-4))?;
        f.read_exact(&mut tail)?;
        Ok(&tail != MAGIC)
    };
    read().unwrap_or(false)
}

/// Skip one value of type `t`. Thrift's own `skip` reads binaries as UTF-8 strings and fails on the
/// statistics' min/max bytes; these are read as bytes here.
fn skip<P: TInputProtocol>(p: &mut P, t: TType) -> thrift::Result<()> {
    match t {
        TType::String => p.read_bytes().map(|_| ()),
        TType::Struct => {
            p.read_struct_begin()?;
            loop {
                let f = p.read_field_begin()?;
                if f.field_type == TType::Stop {
                    break;
                }
                skip(p, f.field_type)?;
                p.read_field_end()?;
            }
            p.read_struct_end()
        }
        TType::List => {
            let l = p.read_list_begin()?;
            for _ in 0..l.size {
                skip(p, l.element_type)?;
            }
            p.read_list_end()
        }
        TType::Set => {
            let l = p.read_set_begin()?;
            for _ in 0..l.size {
                skip(p, l.element_type)?;
            }
            p.read_set_end()
        }
        TType::Map => {
            let m = p.read_map_begin()?;
            for _ in 0..m.size {
                skip(p, m.key_type.unwrap_or(TType::Stop))?;
                skip(p, m.value_type.unwrap_or(TType::Stop))?;
            }
            p.read_map_end()
        }
        other => p.skip(other),
    }
}

/// One struct's i32 fields by id (the rest skipped).
fn read_ints<P: TInputProtocol>(p: &mut P, want: &mut [(i16, &mut i64)]) -> thrift::Result<()> {
    p.read_struct_begin()?;
    loop {
        let f = p.read_field_begin()?;
        if f.field_type == TType::Stop {
            break;
        }
        match want.iter_mut().find(|(id, _)| Some(*id) == f.id) {
            Some((_, v)) if f.field_type == TType::I32 => **v = p.read_i32()? as i64,
            _ => skip(p, f.field_type)?,
        }
        p.read_field_end()?;
    }
    p.read_struct_end()
}

/// The page header at `offset` of `bytes`.
fn page_at(bytes: &[u8], offset: u64) -> Result<Page, String> {
    let body = bytes.get(offset as usize..).ok_or("past the end")?;
    let mut cur = Cursor::new(body);
    let mut p = TCompactInputProtocol::new(&mut cur);
    let e = |e: thrift::Error| e.to_string();
    let (mut kind, mut unc, mut comp) = (-1i64, -1i64, -1i64);
    let (mut values, mut encoding) = (-1i64, -1i64);
    p.read_struct_begin().map_err(e)?;
    loop {
        let f = p.read_field_begin().map_err(e)?;
        if f.field_type == TType::Stop {
            break;
        }
        match (f.id, f.field_type) {
            (Some(1), TType::I32) => kind = p.read_i32().map_err(e)? as i64,
            (Some(2), TType::I32) => unc = p.read_i32().map_err(e)? as i64,
            (Some(3), TType::I32) => comp = p.read_i32().map_err(e)? as i64,
            // data_page_header, dictionary_page_header: num_values (1), encoding (2);
            // data_page_header_v2: num_values (1), encoding (4).
            (Some(5), TType::Struct) | (Some(7), TType::Struct) => {
                read_ints(&mut p, &mut [(1, &mut values), (2, &mut encoding)]).map_err(e)?
            }
            (Some(8), TType::Struct) => {
                read_ints(&mut p, &mut [(1, &mut values), (4, &mut encoding)]).map_err(e)?
            }
            (_, t) => skip(&mut p, t).map_err(e)?,
        }
        p.read_field_end().map_err(e)?;
    }
    p.read_struct_end().map_err(e)?;
    drop(p);
    if kind < 0 || unc < 0 || comp < 0 || values < 0 {
        return Err(format!(
            "an incomplete page header (type {kind}, sizes {unc}/{comp}, {values} values)"
        ));
    }
    Ok(Page {
        offset,
        header_len: cur.position(),
        kind: kind as i32,
        compressed: comp as u64,
        uncompressed: unc as u64,
        values,
        encoding: encoding as i32,
    })
}

/// The metadata of row group `g` from its column chunks (one per leaf, in schema order), and the
/// offset where it ends.
fn row_group(
    descr: &parquet::schema::types::SchemaDescPtr,
    g: usize,
    chunks: &[Vec<Page>],
) -> Result<(RowGroupMetaData, u64), String> {
    let mut cols = Vec::with_capacity(chunks.len());
    let mut rows: Option<i64> = None;
    let start = chunks[0][0].offset;
    let mut size = 0i64;
    let mut end = start;
    for (l, c) in chunks.iter().enumerate() {
        let col = descr.column(l);
        let first = c[0];
        let Some(data) = c.iter().find(|p| p.kind != DICTIONARY_PAGE) else {
            return Err(format!(
                "column {} of row group {g} has no data page",
                col.path()
            ));
        };
        let total_c: u64 = c.iter().map(|p| p.header_len + p.compressed).sum();
        let total_u: u64 = c.iter().map(|p| p.header_len + p.uncompressed).sum();
        let values: i64 = c
            .iter()
            .filter(|p| p.kind != DICTIONARY_PAGE)
            .map(|p| p.values)
            .sum();
        if col.max_rep_level() == 0 {
            match rows {
                None => rows = Some(values),
                Some(r) if r != values => {
                    return Err(format!(
                        "row group {g}: column {} holds {values} values, the first column {r}",
                        col.path()
                    ))
                }
                _ => {}
            }
        }
        let mut encodings = vec![Encoding::PLAIN, Encoding::RLE];
        if c.iter().any(|p| p.encoding == 8 || p.encoding == 2) {
            encodings.push(Encoding::RLE_DICTIONARY);
        }
        let compression = if c.iter().all(|p| p.compressed == p.uncompressed) {
            Compression::UNCOMPRESSED
        } else {
            Compression::SNAPPY
        };
        cols.push(
            ColumnChunkMetaData::builder(col.clone())
                .set_compression(compression)
                .set_encodings(encodings)
                .set_dictionary_page_offset(Some(first.offset as i64))
                .set_data_page_offset(data.offset as i64)
                .set_total_compressed_size(total_c as i64)
                .set_total_uncompressed_size(total_u as i64)
                .set_num_values(values)
                .build()
                .map_err(|e| e.to_string())?,
        );
        size += total_u as i64;
        end = first.offset + total_c;
    }
    let rows = rows.ok_or("the schema has no top-level column to count rows by")?;
    let rg = RowGroupMetaData::builder(descr.clone())
        .set_num_rows(rows)
        .set_total_byte_size(size)
        .set_file_offset(start as i64)
        .set_ordinal(g as i32)
        .set_column_metadata(cols)
        .build()
        .map_err(|e| e.to_string())?;
    Ok((rg, end))
}

/// What `footerless` recovered.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Salvaged {
    pub row_groups: usize,
    pub rows: u64,
    /// Bytes after the last whole row group (a row group the crash cut short), left out.
    pub dropped_bytes: u64,
}

/// Write `out`: the whole row groups of the footerless parquet `src`, read with `schema` (the arrow
/// schema its writer used), and a footer. `Err` names what stops the salvage.
pub fn footerless(
    src: &Path,
    schema: &arrow_schema::Schema,
    out: &Path,
) -> Result<Salvaged, String> {
    let bytes = std::fs::read(src).map_err(|e| e.to_string())?;
    if bytes.len() < 4 || &bytes[..4] != MAGIC {
        return Err("it does not start as a parquet file".into());
    }
    let descr = Arc::new(
        ArrowSchemaConverter::new()
            .convert(schema)
            .map_err(|e| format!("the schema from info.json: {e}"))?,
    );
    let leaves = descr.num_columns();
    // Every page whose header and body are whole.
    let mut pages = Vec::new();
    let mut at = 4u64;
    while let Ok(p) = page_at(&bytes, at) {
        let end = at + p.header_len + p.compressed;
        if end > bytes.len() as u64 || !matches!(p.kind, DATA_PAGE | DICTIONARY_PAGE | DATA_PAGE_V2)
        {
            break;
        }
        pages.push(p);
        at = end;
    }
    // Column chunks: each starts at a dictionary page.
    let mut chunks: Vec<Vec<Page>> = Vec::new();
    for p in pages {
        if p.kind == DICTIONARY_PAGE || chunks.is_empty() {
            if p.kind != DICTIONARY_PAGE {
                return Err("its first page is not a dictionary page: the column chunks cannot be told apart".into());
            }
            chunks.push(Vec::new());
        }
        if let Some(c) = chunks.last_mut() {
            c.push(p);
        }
    }
    // Row groups: one chunk per leaf column, in schema order. The last one may have lost pages to the
    // crash: its top-level columns then disagree on the row count, and it is left out.
    let whole_groups = chunks.len() / leaves;
    let mut groups = Vec::new();
    let mut rows_total = 0u64;
    let mut end_of_data = 4u64;
    for g in 0..whole_groups {
        let group = &chunks[g * leaves..(g + 1) * leaves];
        match row_group(&descr, g, group) {
            Ok((rg, end)) => {
                rows_total += rg.num_rows() as u64;
                end_of_data = end;
                groups.push(rg);
            }
            Err(_) if g + 1 == whole_groups => break,
            Err(e) => return Err(e),
        }
    }
    if groups.is_empty() {
        return Err("not one row group is whole".into());
    }
    let mut kv: Vec<KeyValue> = schema
        .metadata()
        .iter()
        .map(|(k, v)| KeyValue::new(k.clone(), v.clone()))
        .collect();
    kv.push(KeyValue::new(
        "ARROW:schema".into(),
        parquet::arrow::encode_arrow_schema(schema),
    ));
    let file = FileMetaData::new(
        2,
        rows_total as i64,
        Some("untether dataset repair (footer rebuilt)".into()),
        Some(kv),
        descr,
        None,
    );
    let meta = ParquetMetaData::new(file, groups.clone());
    let io = |e: std::io::Error| format!("writing {}: {e}", out.display());
    let mut o = std::fs::File::create(out).map_err(io)?;
    o.write_all(&bytes[..end_of_data as usize]).map_err(io)?;
    ParquetMetaDataWriter::new(&mut o, &meta)
        .finish()
        .map_err(|e| format!("writing the footer: {e}"))?;
    o.sync_all().map_err(io)?;
    Ok(Salvaged {
        row_groups: groups.len(),
        rows: rows_total,
        dropped_bytes: bytes.len() as u64 - end_of_data,
    })
}
