//! The sample tables of an MP4's video track, read from its `moov` box (mp4-atom decodes the boxes):
//! the frame count, every frame's presentation time and which frames are keyframes, in milliseconds
//! where ffprobe's packet listing of a 55-minute file takes 1.4 s. Files this reader does not take
//! (fragmented, no moov, sample data past the end of the file, a chunk naming a sample description
//! that is not there) are `Err`, and the caller asks ffprobe, whose message then names what is wrong.
//!
//! `copy_runs` writes the frames of kept runs into a new file without ffmpeg: the sample bytes are
//! copied by the kernel (`copy_file_range`), the sample tables are rebuilt for the kept samples and
//! every other box of the source (the sample description with its codec configuration, colour and
//! aspect boxes) is carried over byte for byte. `splice` is the same over runs of several files (a
//! re-encoded head, then the source's packets): a part whose sample entry differs gets a second
//! entry in `stsd`, its chunks pointing at it.

use mp4_atom::{
    Atom, Co64, Ctts, CttsEntry, Decode, Elst, Encode, FourCC, Header, Mdhd, Moov, Mvhd, ReadFrom,
    Stco, Stsc, StscEntry, Stss, Stsz, StszSamples, Stts, SttsEntry, Tkhd, Trak,
};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// One sample (a frame) of the video track, in decode order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Byte offset of its data in the file.
    pub offset: u64,
    pub size: u32,
    /// Its decode duration and composition offset, in the track's timescale.
    pub duration: u32,
    pub cts: i64,
    /// Presentation time in seconds, with the track's edit list applied (as ffmpeg presents it).
    pub pts: f64,
    pub key: bool,
    /// Its sample description: the 1-based index into the track's `stsd` (a spliced file has two
    /// when a re-encoded head's codec configuration differs from the copied frames').
    pub entry: u32,
}

/// The `moov` box of `path` and the file's length. Boxes before and after it are skipped, never
/// read (the `mdat` holds the frames).
pub fn read_moov(path: &Path) -> Result<(Moov, u64), String> {
    read_top(path).map(|t| (t.moov, t.len))
}

/// What `copy_runs` needs of a source file's top level.
struct Top {
    moov: Moov,
    /// The boxes as they are in the file, headers included.
    moov_raw: Vec<u8>,
    ftyp_raw: Vec<u8>,
    len: u64,
}

fn read_top(path: &Path) -> Result<Top, String> {
    let mut f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let len = f.metadata().map_err(|e| e.to_string())?.len();
    let mut pos = 0u64;
    let mut ftyp_raw = Vec::new();
    while pos < len {
        f.seek(SeekFrom::Start(pos)).map_err(|e| e.to_string())?;
        let h = Header::read_from(&mut f).map_err(|e| format!("box at byte {pos}: {e}"))?;
        let head = f.stream_position().map_err(|e| e.to_string())? - pos;
        let body = match h.size {
            Some(s) => s as u64,
            None => len - pos - head,
        };
        if pos + head + body > len {
            return Err(format!(
                "the {} box at byte {pos} runs past the end of the file",
                h.kind
            ));
        }
        if h.kind == FourCC::new(b"ftyp") && body < 4096 {
            f.seek(SeekFrom::Start(pos)).map_err(|e| e.to_string())?;
            ftyp_raw = vec![0u8; (head + body) as usize];
            f.read_exact(&mut ftyp_raw).map_err(|e| e.to_string())?;
        }
        if h.kind == Moov::KIND {
            f.seek(SeekFrom::Start(pos)).map_err(|e| e.to_string())?;
            let mut raw = vec![0u8; (head + body) as usize];
            f.read_exact(&mut raw).map_err(|e| e.to_string())?;
            let mut b: &[u8] = &raw[head as usize..];
            let moov = Moov::decode_body(&mut b).map_err(|e| format!("moov: {e}"))?;
            return Ok(Top {
                moov,
                moov_raw: raw,
                ftyp_raw,
                len,
            });
        }
        if h.kind == FourCC::new(b"moof") {
            return Err("a fragmented MP4".into());
        }
        pos += head + body;
    }
    Err("no moov box".into())
}

/// The first video track of `moov`.
pub fn video_track(moov: &Moov) -> Result<&Trak, String> {
    moov.trak
        .iter()
        .find(|t| t.mdia.hdlr.handler == FourCC::new(b"vide"))
        .ok_or_else(|| "no video track".to_string())
}

/// The samples of `trak` in decode order; `Err` when a table is inconsistent or a sample's data lies
/// past `file_len`.
pub fn samples(trak: &Trak, movie_timescale: u32, file_len: u64) -> Result<Vec<Sample>, String> {
    let stbl = &trak.mdia.minf.stbl;
    let timescale = trak.mdia.mdhd.timescale.max(1) as f64;
    let n_entries = stbl.stsd.codecs.len() as u32;
    if n_entries == 0 {
        return Err("no sample description".into());
    }
    let sizes: Vec<u32> = match &stbl.stsz.samples {
        StszSamples::Identical { count, size } => vec![*size; *count as usize],
        StszSamples::Different { sizes } => sizes.clone(),
    };
    let n = sizes.len();
    // Chunk offsets, then each chunk's sample count from the stsc runs.
    let chunks: Vec<u64> = match (&stbl.co64, &stbl.stco) {
        (Some(c), _) => c.entries.clone(),
        (None, Some(c)) => c.entries.iter().map(|&o| o as u64).collect(),
        (None, None) => return Err("no chunk offsets".into()),
    };
    let mut offsets = Vec::with_capacity(n);
    let mut entries = Vec::with_capacity(n);
    let runs = &stbl.stsc.entries;
    for (ri, r) in runs.iter().enumerate() {
        let first = r.first_chunk.max(1) as usize - 1;
        let end = runs
            .get(ri + 1)
            .map(|x| x.first_chunk.max(1) as usize - 1)
            .unwrap_or(chunks.len())
            .min(chunks.len());
        if !(1..=n_entries).contains(&r.sample_description_index) {
            return Err(format!(
                "chunk {} names sample description {} of {n_entries}",
                r.first_chunk, r.sample_description_index
            ));
        }
        for &chunk in chunks.iter().take(end).skip(first) {
            let mut at = chunk;
            for _ in 0..r.samples_per_chunk {
                let i = offsets.len();
                let Some(&s) = sizes.get(i) else { break };
                offsets.push(at);
                entries.push(r.sample_description_index);
                at += s as u64;
            }
        }
    }
    if offsets.len() != n {
        return Err(format!(
            "the chunk tables place {} of {n} samples",
            offsets.len()
        ));
    }
    // Decode times from stts; composition offsets from ctts.
    let mut dts = Vec::with_capacity(n);
    let mut durations = Vec::with_capacity(n);
    let mut t = 0u64;
    for e in &stbl.stts.entries {
        for _ in 0..e.sample_count {
            dts.push(t);
            durations.push(e.sample_delta);
            t += e.sample_delta as u64;
        }
    }
    if dts.len() != n {
        return Err(format!("the time table has {} of {n} samples", dts.len()));
    }
    let mut cts = vec![0i64; n];
    if let Some(c) = &stbl.ctts {
        let mut i = 0usize;
        for e in &c.entries {
            for _ in 0..e.sample_count {
                if let Some(x) = cts.get_mut(i) {
                    *x = e.sample_offset;
                }
                i += 1;
            }
        }
    }
    // The edit list, as ffmpeg applies it: an empty edit delays the track, the first real edit's
    // media time is the track's start.
    let mut shift = 0f64;
    if let Some(elst) = trak.edts.as_ref().and_then(|e| e.elst.as_ref()) {
        for e in &elst.entries {
            match e.media_time {
                None => shift += e.segment_duration as f64 / movie_timescale.max(1) as f64,
                Some(m) => {
                    shift -= m as f64 / timescale;
                    break;
                }
            }
        }
    }
    let mut key = vec![stbl.stss.is_none(); n];
    if let Some(s) = &stbl.stss {
        for &k in &s.entries {
            if let Some(x) = key.get_mut((k as usize).wrapping_sub(1)) {
                *x = true;
            }
        }
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let end = offsets[i] + sizes[i] as u64;
        if end > file_len {
            return Err(format!(
                "frame {i}'s data ends at byte {end}, past the end of the file ({file_len} bytes)"
            ));
        }
        out.push(Sample {
            offset: offsets[i],
            size: sizes[i],
            duration: durations[i],
            cts: cts[i],
            pts: (dts[i] as i64 + cts[i]) as f64 / timescale + shift,
            key: key[i],
            entry: entries[i],
        });
    }
    Ok(out)
}

/// (codec, pix_fmt, width, height) of `trak` as ffprobe names them, for the sample entries that say
/// all of it: AV1 (its av1C), and H.264 in `avc1` (every parameter set in the avcC: its one sequence
/// parameter set gives the size, the chroma format, the bit depth and the range). `None` for the
/// others and for anything this reading does not cover (HEVC, `avc3`, several SPS, 4:0:0/4:2:2/4:4:4
/// or more than 8 bits, interlaced coding, a `colr` box beside the SPS): the caller asks ffprobe.
///
/// A track with several sample descriptions (a spliced file) has a format when they all give the same.
pub fn stream_format(trak: &Trak) -> Option<(String, String, u64, u64)> {
    let codecs = &trak.mdia.minf.stbl.stsd.codecs;
    let first = entry_format(codecs.first()?)?;
    for c in &codecs[1..] {
        if entry_format(c)? != first {
            return None;
        }
    }
    Some(first)
}

/// `stream_format` of one sample entry.
fn entry_format(codec: &mp4_atom::Codec) -> Option<(String, String, u64, u64)> {
    match codec {
        mp4_atom::Codec::Avc1(a) => {
            if a.colr.is_some() || a.avcc.sequence_parameter_sets.len() != 1 {
                return None;
            }
            let sps = h264_sps(&a.avcc.sequence_parameter_sets[0])?;
            if (sps.width, sps.height) != (a.visual.width as u64, a.visual.height as u64) {
                return None;
            }
            let pix = if sps.full_range {
                "yuvj420p"
            } else {
                "yuv420p"
            };
            Some(("h264".into(), pix.into(), sps.width, sps.height))
        }
        mp4_atom::Codec::Av01(a) => {
            let c = &a.av1c;
            let bits = match (c.high_bitdepth, c.twelve_bit) {
                (false, _) => "",
                (true, false) => "10le",
                (true, true) => "12le",
            };
            let pix = if c.monochrome {
                format!("gray{bits}")
            } else {
                let sub = match (c.chroma_subsampling_x, c.chroma_subsampling_y) {
                    (true, true) => "420",
                    (true, false) => "422",
                    (false, false) => "444",
                    (false, true) => return None,
                };
                format!("yuv{sub}p{bits}")
            };
            Some((
                "av1".into(),
                pix,
                a.visual.width as u64,
                a.visual.height as u64,
            ))
        }
        _ => None,
    }
}

/// What `stream_format` needs of an H.264 sequence parameter set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct H264Sps {
    /// Luma samples after the frame cropping, as the decoder outputs them.
    pub width: u64,
    pub height: u64,
    /// `video_full_range_flag` (ffmpeg's yuvj420p).
    pub full_range: bool,
}

/// Read an H.264 SPS NAL unit (header byte included, emulation prevention bytes in place) far enough
/// for the picture size and the range (ITU-T H.264 §7.3.2.1.1, E.1.1). `None` for what ffprobe
/// should describe instead: not 4:2:0 8-bit progressive frames, or a unit that does not parse.
pub fn h264_sps(nal: &[u8]) -> Option<H264Sps> {
    if nal.first()? & 0x1f != 7 {
        return None;
    }
    // The RBSP: every 0x000003 loses its 0x03.
    let mut rbsp = Vec::with_capacity(nal.len());
    let mut zeros = 0;
    for &b in &nal[1..] {
        if zeros >= 2 && b == 3 {
            zeros = 0;
            continue;
        }
        zeros = if b == 0 { zeros + 1 } else { 0 };
        rbsp.push(b);
    }
    let mut r = Bits {
        data: &rbsp,
        pos: 0,
    };
    let profile = r.u(8)?;
    r.u(16)?; // constraint flags, level
    r.ue()?; // seq_parameter_set_id
    let (mut chroma, mut depth_luma, mut depth_chroma) = (1, 0, 0);
    if matches!(
        profile,
        100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135
    ) {
        chroma = r.ue()?;
        if chroma == 3 {
            r.u(1)?;
        }
        depth_luma = r.ue()?;
        depth_chroma = r.ue()?;
        r.u(1)?; // qpprime_y_zero_transform_bypass_flag
        if r.u(1)? == 1 {
            for i in 0..(if chroma == 3 { 12 } else { 8 }) {
                if r.u(1)? == 1 {
                    let size = if i < 6 { 16 } else { 64 };
                    let (mut last, mut next) = (8i64, 8i64);
                    for _ in 0..size {
                        if next != 0 {
                            next = (last + r.se()? + 256).rem_euclid(256);
                        }
                        if next != 0 {
                            last = next;
                        }
                    }
                }
            }
        }
    }
    if (chroma, depth_luma, depth_chroma) != (1, 0, 0) {
        return None;
    }
    r.ue()?; // log2_max_frame_num_minus4
    match r.ue()? {
        0 => {
            r.ue()?;
        }
        1 => {
            r.u(1)?;
            r.se()?;
            r.se()?;
            for _ in 0..r.ue()? {
                r.se()?;
            }
        }
        _ => {}
    }
    r.ue()?; // max_num_ref_frames
    r.u(1)?; // gaps_in_frame_num_value_allowed_flag
    let mbs_w = r.ue()? + 1;
    let map_units_h = r.ue()? + 1;
    if r.u(1)? != 1 {
        return None; // field or MBAFF coding
    }
    r.u(1)?; // direct_8x8_inference_flag
    let (mut cl, mut cr, mut ct, mut cb) = (0, 0, 0, 0);
    if r.u(1)? == 1 {
        (cl, cr, ct, cb) = (r.ue()?, r.ue()?, r.ue()?, r.ue()?);
    }
    if cl != 0 || ct != 0 {
        return None; // ffmpeg aligns a left or top crop its own way
    }
    // 4:2:0 frames: the crop counts pairs of luma samples.
    let width = (mbs_w * 16).checked_sub(2 * (cl + cr))?;
    let height = (map_units_h * 16).checked_sub(2 * (ct + cb))?;
    if width == 0 || height == 0 {
        return None;
    }
    let mut full_range = false;
    if r.u(1)? == 1 {
        if r.u(1)? == 1 && r.u(8)? == 255 {
            r.u(32)?; // sar_width, sar_height
        }
        if r.u(1)? == 1 {
            r.u(1)?;
        }
        if r.u(1)? == 1 {
            r.u(3)?;
            full_range = r.u(1)? == 1;
        }
    }
    Some(H264Sps {
        width,
        height,
        full_range,
    })
}

/// A big-endian bit reader with Exp-Golomb codes.
struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Bits<'_> {
    fn u(&mut self, n: u32) -> Option<u64> {
        let mut v = 0u64;
        for _ in 0..n {
            let byte = *self.data.get(self.pos / 8)?;
            v = (v << 1) | ((byte >> (7 - self.pos % 8)) & 1) as u64;
            self.pos += 1;
        }
        Some(v)
    }

    fn ue(&mut self) -> Option<u64> {
        let mut zeros = 0;
        while self.u(1)? == 0 {
            zeros += 1;
            if zeros > 31 {
                return None;
            }
        }
        Some((1u64 << zeros) - 1 + self.u(zeros)?)
    }

    fn se(&mut self) -> Option<i64> {
        let k = self.ue()? as i64;
        Some(if k % 2 == 1 { (k + 1) / 2 } else { -(k / 2) })
    }
}

/// The video track's samples of the file at `path`, and the `moov` they came from.
pub fn read_samples(path: &Path) -> Result<(Moov, Vec<Sample>), String> {
    let (moov, len) = read_moov(path)?;
    let s = samples(video_track(&moov)?, moov.mvhd.timescale, len)?;
    Ok((moov, s))
}

/// Sample-table boxes that describe samples one by one and that `copy_runs` cannot carry over a cut.
const PER_SAMPLE: [&[u8; 4]; 8] = [
    b"sbgp", b"subs", b"saiz", b"saio", b"stps", b"stsh", b"padb", b"stdp",
];

/// Write `out`: the frames `runs` (half-open presentation-order frame ranges of `src`, in order, each
/// starting on a keyframe) as one MP4 (ftyp, moov, mdat) whose timestamps start at 0 and run on
/// without gaps. The samples' bytes are the source's. `Err` (nothing left at `out`) when the source is
/// not a file this can cut (more than one track, per-sample side tables, an open GOP across a cut):
/// the caller then asks ffmpeg. Returns the number of frames written.
pub fn copy_runs(src: &Path, runs: &[(u64, u64)], out: &Path) -> Result<u64, String> {
    let parts: Vec<Part> = runs
        .iter()
        .map(|&(from, to)| Part {
            file: src,
            from,
            to,
        })
        .collect();
    splice(src, &parts, out).map(|s| s.frames)
}

/// One run of a splice: frames `from..to` (presentation order, half-open) of `file`, starting on a
/// keyframe.
#[derive(Debug, Clone, Copy)]
pub struct Part<'a> {
    pub file: &'a Path,
    pub from: u64,
    pub to: u64,
}

/// What `splice` wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spliced {
    pub frames: u64,
    /// Sample descriptions in the result's `stsd`: 1 when every part's codec configuration is the
    /// first part's.
    pub entries: usize,
}

/// Write `out`: the `parts` one after the other as one MP4 (ftyp, moov, mdat) whose timestamps start
/// at 0 and run on without gaps. `template` (the source a cut is made of) gives the ftyp and every box
/// of the moov but the sample tables, and its sample entries come first. The samples' bytes are the parts' own, copied. A part
/// from another file (a re-encoded head) whose sample entry differs from the template's gets a second
/// entry in `stsd`, its chunks pointing at it (`stsc` sample_description_index); entries that differ
/// only in their `btrt` (bit rate hints, which no decoder reads) count as one. `Err` (nothing left at
/// `out`) when a file is not one this can cut, or when parts of different files do not share the
/// timing rules a splice needs (composition offsets, edit-list shifts, timescales that do not
/// convert exactly).
pub fn splice(template: &Path, parts: &[Part], out: &Path) -> Result<Spliced, String> {
    let r = splice_inner(template, parts, out);
    if r.is_err() {
        let _ = std::fs::remove_file(out);
    }
    r
}

/// One source file of a splice.
struct Source {
    path: PathBuf,
    top: Top,
    all: Vec<Sample>,
    /// Presentation rank of each decode-order sample.
    rank: Vec<u64>,
    /// Its sample entries as they are in the file (whole boxes).
    entries: Vec<Vec<u8>>,
    timescale: u32,
}

fn open_source(path: &Path) -> Result<Source, String> {
    let top = read_top(path)?;
    if top.moov.trak.len() != 1 || top.moov.mvex.is_some() || top.ftyp_raw.is_empty() {
        return Err(format!(
            "{}: not a single-track, unfragmented MP4",
            path.display()
        ));
    }
    let trak = video_track(&top.moov)?;
    let stbl = &trak.mdia.minf.stbl;
    if !(stbl.sbgp.is_empty()
        && stbl.subs.is_empty()
        && stbl.saiz.is_empty()
        && stbl.saio.is_empty())
    {
        return Err("per-sample side tables".into());
    }
    let all = samples(trak, top.moov.mvhd.timescale, top.len)?;
    let mut order: Vec<usize> = (0..all.len()).collect();
    order.sort_by(|&a, &b| all[a].pts.total_cmp(&all[b].pts));
    let mut rank = vec![0u64; all.len()];
    for (r, &i) in order.iter().enumerate() {
        rank[i] = r as u64;
    }
    let entries = sample_entries(&top.moov_raw)?;
    if entries.len() != stbl.stsd.codecs.len() {
        return Err("the sample descriptions do not add up".into());
    }
    let timescale = trak.mdia.mdhd.timescale.max(1);
    Ok(Source {
        path: path.to_path_buf(),
        top,
        all,
        rank,
        entries,
        timescale,
    })
}

/// A box inside a buffer: (kind, the whole box, its body).
type BoxRef<'a> = ([u8; 4], &'a [u8], &'a [u8]);

/// The boxes of `raw` (a run of whole boxes).
fn children(raw: &[u8]) -> Result<Vec<BoxRef<'_>>, String> {
    let mut out = Vec::new();
    let mut pos = 0usize;
    while pos < raw.len() {
        let mut b = &raw[pos..];
        let h = Header::decode(&mut b).map_err(|e| format!("moov: {e}"))?;
        let head = raw.len() - pos - b.len();
        let end = pos + head + h.size.unwrap_or(raw.len() - pos - head);
        if end > raw.len() {
            return Err(format!("moov: the {} box runs past its parent", h.kind));
        }
        out.push((h.kind.into(), &raw[pos..end], &raw[pos + head..end]));
        pos = end;
    }
    Ok(out)
}

/// The sample entries of the (one) track of `moov_raw`, each a whole box as the file has it.
fn sample_entries(moov_raw: &[u8]) -> Result<Vec<Vec<u8>>, String> {
    let mut body = moov_raw;
    for kind in [b"moov", b"trak", b"mdia", b"minf", b"stbl", b"stsd"] {
        body = children(body)?
            .into_iter()
            .find(|(k, _, _)| k == kind)
            .map(|(_, _, b)| b)
            .ok_or_else(|| format!("no {} box", String::from_utf8_lossy(kind)))?;
    }
    // A full box: version and flags, the entry count, then the entries.
    let entries = body.get(8..).ok_or("a short stsd box")?;
    Ok(children(entries)?
        .into_iter()
        .map(|(_, whole, _)| whole.to_vec())
        .collect())
}

/// What two sample entries are compared by: the entry without its `btrt` boxes (bit rate hints:
/// a re-encoded piece's differ, and no decoder reads them). A visual sample entry's children start
/// after its 8-byte header and 78 bytes of fields.
fn entry_key(entry: &[u8]) -> Vec<u8> {
    const FIELDS: usize = 8 + 78;
    let Some(kids) = entry.get(FIELDS..).and_then(|k| children(k).ok()) else {
        return entry.to_vec();
    };
    let mut key = entry[4..FIELDS].to_vec();
    for (kind, whole, _) in kids {
        if &kind != b"btrt" {
            key.extend_from_slice(whole);
        }
    }
    key
}

/// A sample of the result: where its bytes are and its timing in the template's timescale.
struct Kept {
    source: usize,
    offset: u64,
    size: u32,
    duration: u32,
    cts: i64,
    key: bool,
    /// 1-based index into the result's sample entries.
    entry: u32,
}

fn splice_inner(template: &Path, parts: &[Part], out: &Path) -> Result<Spliced, String> {
    if parts.is_empty() {
        return Err("nothing to write".into());
    }
    let mut sources: Vec<Source> = vec![open_source(template)?];
    let mut source_of = Vec::with_capacity(parts.len());
    for p in parts {
        match sources.iter().position(|s| s.path == p.file) {
            Some(i) => source_of.push(i),
            None => {
                sources.push(open_source(p.file)?);
                source_of.push(sources.len() - 1);
            }
        }
    }
    let template = &sources[0];
    let timescale = template.timescale;
    if sources.len() > 1 {
        // The template's edit list and composition offsets are the result's: a splice of several
        // files needs none (presentation order = decode order, the first frame at 0).
        for s in &sources {
            if s.all.iter().any(|x| x.cts != 0) {
                return Err(format!(
                    "{}: frames are reordered (composition offsets)",
                    s.path.display()
                ));
            }
            if s.all.first().is_some_and(|x| x.pts.abs() > 1e-9) {
                return Err(format!("{}: an edit list shifts it", s.path.display()));
            }
        }
    }
    // The result's sample entries: the template's, then each other one that differs.
    let mut entries: Vec<Vec<u8>> = Vec::new();
    let mut keys: Vec<Vec<u8>> = Vec::new();
    let mut entry_map: Vec<Vec<u32>> = Vec::new();
    for s in &sources {
        let mut map = Vec::new();
        for e in &s.entries {
            let k = entry_key(e);
            let i = match keys.iter().position(|x| *x == k) {
                Some(i) => i,
                None => {
                    if entries.first().is_some_and(|f| f.get(4..8) != e.get(4..8)) {
                        return Err("the parts are in different codecs".into());
                    }
                    keys.push(k);
                    entries.push(e.clone());
                    keys.len() - 1
                }
            };
            map.push(i as u32 + 1);
        }
        entry_map.push(map);
    }
    let rescale = |v: i64, from: u32| -> Result<i64, String> {
        let x = v as i128 * timescale as i128;
        if x % from as i128 != 0 {
            return Err(format!(
                "a time of {v}/{from} s is not a whole tick of 1/{timescale} s"
            ));
        }
        Ok((x / from as i128) as i64)
    };
    // Each part is a contiguous decode range (a closed GOP sequence) starting on a keyframe.
    let mut ks: Vec<Kept> = Vec::new();
    let mut part_of: Vec<usize> = Vec::new();
    for (pi, (p, &si)) in parts.iter().zip(&source_of).enumerate() {
        let s = &sources[si];
        let (a, b) = (p.from, p.to);
        if b <= a || b > s.all.len() as u64 {
            return Err(format!("frames {a}..{b} are not in {}", s.path.display()));
        }
        let idx: Vec<usize> = (0..s.all.len())
            .filter(|&i| (a..b).contains(&s.rank[i]))
            .collect();
        let (lo, hi) = (idx[0], idx[idx.len() - 1]);
        if hi - lo + 1 != idx.len() || !s.all[lo].key {
            return Err(format!("frames {a}..{b} are not a whole run of GOPs"));
        }
        for x in &s.all[lo..=hi] {
            let duration = rescale(x.duration as i64, s.timescale)?;
            ks.push(Kept {
                source: si,
                offset: x.offset,
                size: x.size,
                duration: u32::try_from(duration).map_err(|_| "a frame too long")?,
                cts: rescale(x.cts, s.timescale)?,
                key: x.key,
                entry: entry_map[si][(x.entry - 1) as usize],
            });
            part_of.push(pi);
        }
    }
    // Chunks: a new one where a part starts or the sample entry changes.
    let mut chunk_lens: Vec<u32> = Vec::new();
    let mut chunk_entry: Vec<u32> = Vec::new();
    for (i, k) in ks.iter().enumerate() {
        if i == 0 || part_of[i] != part_of[i - 1] || k.entry != ks[i - 1].entry {
            chunk_lens.push(0);
            chunk_entry.push(k.entry);
        }
        if let Some(n) = chunk_lens.last_mut() {
            *n += 1;
        }
    }
    let trak = video_track(&template.top.moov)?;
    let stbl = &trak.mdia.minf.stbl;

    // The new tables.
    let mut stts: Vec<SttsEntry> = Vec::new();
    for s in &ks {
        match stts.last_mut() {
            Some(e) if e.sample_delta == s.duration => e.sample_count += 1,
            _ => stts.push(SttsEntry {
                sample_count: 1,
                sample_delta: s.duration,
            }),
        }
    }
    let ctts = stbl.ctts.as_ref().map(|_| {
        let mut v: Vec<CttsEntry> = Vec::new();
        for s in &ks {
            match v.last_mut() {
                Some(e) if e.sample_offset == s.cts => e.sample_count += 1,
                _ => v.push(CttsEntry {
                    sample_count: 1,
                    sample_offset: s.cts,
                }),
            }
        }
        Ctts { entries: v }
    });
    let any_stss = sources
        .iter()
        .any(|s| video_track(&s.top.moov).is_ok_and(|t| t.mdia.minf.stbl.stss.is_some()));
    let stss = any_stss.then(|| Stss {
        entries: (0..ks.len())
            .filter(|&i| ks[i].key)
            .map(|i| i as u32 + 1)
            .collect(),
    });
    let stsz = Stsz {
        samples: StszSamples::Different {
            sizes: ks.iter().map(|s| s.size).collect(),
        },
    };
    let mut stsc: Vec<StscEntry> = Vec::new();
    for (c, (&n, &e)) in chunk_lens.iter().zip(&chunk_entry).enumerate() {
        if stsc
            .last()
            .map(|x| (x.samples_per_chunk, x.sample_description_index))
            != Some((n, e))
        {
            stsc.push(StscEntry {
                first_chunk: c as u32 + 1,
                samples_per_chunk: n,
                sample_description_index: e,
            });
        }
    }
    // The template's stsd as it is when its entries are the result's; else a new one.
    let stsd = (entries != template.entries).then(|| {
        let mut body = vec![0u8; 4];
        body.extend_from_slice(&(entries.len() as u32).to_be_bytes());
        for e in &entries {
            body.extend_from_slice(e);
        }
        let mut b = Vec::new();
        boxed(&mut b, FourCC::new(b"stsd"), &body);
        b
    });
    let media: u64 = ks.iter().map(|s| s.duration as u64).sum();
    let movie = (media as u128 * template.top.moov.mvhd.timescale as u128
        / timescale.max(1) as u128) as u64;
    let data: u64 = ks.iter().map(|s| s.size as u64).sum();
    let extra: u64 = entries.iter().map(|e| e.len() as u64).sum();
    let big = data
        + template.top.ftyp_raw.len() as u64
        + template.top.moov_raw.len() as u64
        + extra
        + 1024
        > u32::MAX as u64;
    let mdat_head: u64 = if big { 16 } else { 8 };

    // The moov with placeholder offsets, to learn its size; then with the real ones.
    let tables = |offsets: &[u64]| -> Result<Vec<u8>, String> {
        let mut t = Vec::new();
        let enc = |r: mp4_atom::Result<()>| r.map_err(|e| format!("encoding the tables: {e}"));
        enc(Stts {
            entries: stts.clone(),
        }
        .encode(&mut t))?;
        if let Some(c) = &ctts {
            enc(c.encode(&mut t))?;
        }
        if let Some(k) = &stss {
            enc(k.encode(&mut t))?;
        }
        enc(stsz.encode(&mut t))?;
        enc(Stsc {
            entries: stsc.clone(),
        }
        .encode(&mut t))?;
        if big {
            enc(Co64 {
                entries: offsets.to_vec(),
            }
            .encode(&mut t))?;
        } else {
            let entries = offsets.iter().map(|&o| o as u32).collect();
            enc(Stco { entries }.encode(&mut t))?;
        }
        Ok(t)
    };
    let edit = Edit {
        media,
        movie,
        tables: tables(&vec![0; chunk_lens.len()])?,
        stsd,
    };
    let moov_len = rewrite(&template.top.moov_raw, &edit)?.len() as u64;
    let mut at = template.top.ftyp_raw.len() as u64 + moov_len + mdat_head;
    let mut offsets = Vec::with_capacity(chunk_lens.len());
    let mut i = 0usize;
    for &n in &chunk_lens {
        offsets.push(at);
        at += ks[i..i + n as usize]
            .iter()
            .map(|s| s.size as u64)
            .sum::<u64>();
        i += n as usize;
    }
    let edit = Edit {
        tables: tables(&offsets)?,
        ..edit
    };
    let moov = rewrite(&template.top.moov_raw, &edit)?;
    if moov.len() as u64 != moov_len {
        return Err("the moov changed size between passes".into());
    }

    // ftyp, moov, mdat: the kept bytes in contiguous blocks, copied in the kernel.
    let io = |e: std::io::Error| format!("writing {}: {e}", out.display());
    let mut o = std::fs::File::create(out).map_err(io)?;
    o.write_all(&template.top.ftyp_raw).map_err(io)?;
    o.write_all(&moov).map_err(io)?;
    if big {
        o.write_all(&1u32.to_be_bytes()).map_err(io)?;
        o.write_all(b"mdat").map_err(io)?;
        o.write_all(&(data + 16).to_be_bytes()).map_err(io)?;
    } else {
        o.write_all(&((data + 8) as u32).to_be_bytes())
            .map_err(io)?;
        o.write_all(b"mdat").map_err(io)?;
    }
    let mut files = Vec::with_capacity(sources.len());
    for s in &sources {
        files.push(std::fs::File::open(&s.path).map_err(|e| e.to_string())?);
    }
    let mut blocks: Vec<(usize, u64, u64)> = Vec::new();
    for s in &ks {
        match blocks.last_mut() {
            Some((f, o, l)) if *f == s.source && *o + *l == s.offset => *l += s.size as u64,
            _ => blocks.push((s.source, s.offset, s.size as u64)),
        }
    }
    for (fi, off, len) in blocks {
        let f = &mut files[fi];
        f.seek(SeekFrom::Start(off)).map_err(|e| e.to_string())?;
        let n = std::io::copy(&mut f.take(len), &mut o).map_err(io)?;
        if n != len {
            return Err(format!(
                "{} ended inside a frame",
                sources[fi].path.display()
            ));
        }
    }
    drop(o);
    // Read it back as any reader would: the frames, keyframes, times and entries we meant.
    let (_, got) = read_samples(out)?;
    let mut pts: Vec<f64> = got.iter().map(|s| s.pts).collect();
    pts.sort_by(f64::total_cmp);
    if got.len() != ks.len() || pts.first().is_some_and(|t| t.abs() > 1e-6) {
        return Err(format!(
            "the copy reads back as {} frames starting at {:?} s",
            got.len(),
            pts.first()
        ));
    }
    if got
        .iter()
        .zip(&ks)
        .any(|(g, k)| g.entry != k.entry || g.key != k.key)
    {
        return Err("the copy reads back with other keyframes or sample entries".into());
    }
    Ok(Spliced {
        frames: ks.len() as u64,
        entries: entries.len(),
    })
}

/// What `rewrite` puts into the moov: the new durations and the encoded sample tables.
struct Edit {
    /// In the track's and the movie's timescale.
    media: u64,
    movie: u64,
    tables: Vec<u8>,
    /// A new `stsd` box (whole) when the result's sample entries are not the template's.
    stsd: Option<Vec<u8>>,
}

/// The boxes of `raw` (a run of whole boxes) with the sample tables replaced and the durations set,
/// everything else as it was.
fn rewrite(raw: &[u8], edit: &Edit) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(raw.len());
    let mut pos = 0usize;
    while pos < raw.len() {
        let mut b = &raw[pos..];
        let h = Header::decode(&mut b).map_err(|e| format!("moov: {e}"))?;
        let head = raw.len() - pos - b.len();
        let size = h.size.unwrap_or(raw.len() - pos - head);
        let end = pos + head + size;
        if end > raw.len() {
            return Err(format!("moov: the {} box runs past its parent", h.kind));
        }
        let whole = &raw[pos..end];
        let body = &raw[pos + head..end];
        let kind = h.kind;
        let enc = |r: mp4_atom::Result<()>| r.map_err(|e| format!("moov: {e}"));
        if kind == FourCC::new(b"moov")
            || kind == FourCC::new(b"trak")
            || kind == FourCC::new(b"mdia")
            || kind == FourCC::new(b"minf")
            || kind == FourCC::new(b"edts")
        {
            let inner = rewrite(body, edit)?;
            boxed(&mut out, kind, &inner);
        } else if kind == FourCC::new(b"stbl") {
            // The sample description first, then the new tables, then what else was there.
            let mut inner = Vec::new();
            let mut rest = Vec::new();
            let mut q = 0usize;
            while q < body.len() {
                let mut c = &body[q..];
                let ch = Header::decode(&mut c).map_err(|e| format!("stbl: {e}"))?;
                let chead = body.len() - q - c.len();
                let cend = q + chead + ch.size.unwrap_or(body.len() - q - chead);
                if cend > body.len() {
                    return Err("stbl: a box runs past its parent".into());
                }
                let k = &ch.kind;
                let kb: [u8; 4] = (*k).into();
                if kb == *b"stsd" {
                    match &edit.stsd {
                        Some(new) => inner.extend_from_slice(new),
                        None => inner.extend_from_slice(&body[q..cend]),
                    }
                } else if PER_SAMPLE.iter().any(|p| **p == kb) {
                    return Err(format!("stbl: a {k} box"));
                } else if !matches!(
                    &kb,
                    b"stts"
                        | b"ctts"
                        | b"stss"
                        | b"stsz"
                        | b"stz2"
                        | b"stsc"
                        | b"stco"
                        | b"co64"
                        | b"cslg"
                        | b"sdtp"
                ) {
                    rest.extend_from_slice(&body[q..cend]);
                }
                q = cend;
            }
            inner.extend_from_slice(&edit.tables);
            inner.extend_from_slice(&rest);
            boxed(&mut out, kind, &inner);
        } else if kind == Mvhd::KIND {
            let mut m = Mvhd::decode(&mut &whole[..]).map_err(|e| format!("mvhd: {e}"))?;
            m.duration = edit.movie;
            enc(m.encode(&mut out))?;
        } else if kind == Tkhd::KIND {
            let mut t = Tkhd::decode(&mut &whole[..]).map_err(|e| format!("tkhd: {e}"))?;
            t.duration = edit.movie;
            enc(t.encode(&mut out))?;
        } else if kind == Mdhd::KIND {
            let mut m = Mdhd::decode(&mut &whole[..]).map_err(|e| format!("mdhd: {e}"))?;
            m.duration = edit.media;
            enc(m.encode(&mut out))?;
        } else if kind == Elst::KIND {
            // No delay before the first frame; the one real edit spans the kept frames.
            let mut l = Elst::decode(&mut &whole[..]).map_err(|e| format!("elst: {e}"))?;
            l.entries.retain(|e| e.media_time.is_some());
            l.entries.truncate(1);
            for e in &mut l.entries {
                e.segment_duration = edit.movie;
            }
            enc(l.encode(&mut out))?;
        } else {
            out.extend_from_slice(whole);
        }
        pos = end;
    }
    Ok(out)
}

/// A box of `kind` around `body`, appended to `out`.
fn boxed(out: &mut Vec<u8>, kind: FourCC, body: &[u8]) {
    let size = body.len() as u64 + 8;
    if size > u32::MAX as u64 {
        out.extend_from_slice(&1u32.to_be_bytes());
        out.extend_from_slice(&<[u8; 4]>::from(kind));
        out.extend_from_slice(&(size + 8).to_be_bytes());
    } else {
        out.extend_from_slice(&(size as u32).to_be_bytes());
        out.extend_from_slice(&<[u8; 4]>::from(kind));
    }
    out.extend_from_slice(body);
}
