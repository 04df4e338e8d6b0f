//! image feature rules: every frame of an image feature holds PNG bytes that decode to the size and
//! channel count its shape declares. lerobot decodes each frame with PIL when the frame is read: a
//! null, empty, truncated or damaged PNG fails the loader there (in the middle of training), and a
//! frame of another size or channel count comes out with the wrong shape. Without `decode`
//! (`--quick`) only the PNG header (signature and IHDR) is read.

use super::Report;
use crate::dataset::meta::Feature;
use arrow_array::cast::AsArray;
use arrow_array::{Array, RecordBatch};

const PNG_SIGNATURE: &[u8; 8] = b"\x89PNG\r\n\x1a\n";
const FIX: &str = "restore the data file from a backup, or re-save the frame as a PNG of the declared size (height, width, 3 channels)";

/// The bytes of row `r` of an image column (struct<bytes, path> or binary); `None` when the row or
/// its bytes are null.
fn bytes_at(col: &dyn Array, r: usize) -> Option<&[u8]> {
    if col.is_null(r) {
        return None;
    }
    if let Some(s) = col.as_struct_opt() {
        let b = s.column_by_name("bytes")?;
        return bytes_at(b.as_ref(), r);
    }
    if let Some(b) = col.as_binary_opt::<i32>() {
        return Some(b.value(r));
    }
    if let Some(b) = col.as_binary_opt::<i64>() {
        return Some(b.value(r));
    }
    None
}

/// (width, height, channels as PIL hands them to lerobot) from a PNG's IHDR.
fn png_header(b: &[u8]) -> Result<(u32, u32, u32), String> {
    if b.is_empty() {
        return Err("is empty".into());
    }
    if b.len() < 8 || &b[..8] != PNG_SIGNATURE {
        return Err(if b.starts_with(&[0xff, 0xd8, 0xff]) {
            "is JPEG, not PNG (lerobot writes PNG; untether does not decode JPEG)".into()
        } else {
            "is not a PNG (no PNG signature)".into()
        });
    }
    if b.len() < 8 + 8 + 13 || &b[12..16] != b"IHDR" {
        return Err("is cut short before its IHDR header".into());
    }
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let (w, h) = (be(16), be(20));
    // PIL's modes: L, RGB, P (palette indices: one channel), LA, RGBA.
    let channels = match b[25] {
        0 | 3 => 1,
        2 => 3,
        4 => 2,
        6 => 4,
        t => return Err(format!("has PNG colour type {t}, which is not valid")),
    };
    Ok((w, h, channels))
}

/// What is wrong with one frame's bytes, if anything.
fn frame_problem(b: Option<&[u8]>, want: Option<(usize, usize)>, decode: bool) -> Option<String> {
    let Some(b) = b else {
        return Some("holds no image bytes (null)".into());
    };
    let (w, h, c) = match png_header(b) {
        Ok(x) => x,
        Err(e) => return Some(e),
    };
    if let Some((wh, ww)) = want {
        if (w as usize, h as usize) != (ww, wh) {
            return Some(format!("is {w}x{h} but the feature's shape says {ww}x{wh}"));
        }
    }
    if c != 3 {
        return Some(format!(
            "has {c} channel(s); lerobot hands it out as {c}-channel, not the declared RGB"
        ));
    }
    if decode {
        if let Err(e) = decode_png(b) {
            return Some(format!("does not decode ({e})"));
        }
    }
    None
}

/// Decode every pixel the way lerobot's PIL does: a chunk CRC that does not match is ignored (PIL
/// does not check it, so the frame loads as written when only the CRC is damaged); the zlib stream's
/// Adler-32 is checked, so damaged pixel data is found even where PIL would hand it out silently.
fn decode_png(b: &[u8]) -> Result<(), png::DecodingError> {
    let mut opts = png::DecodeOptions::default();
    opts.set_ignore_crc(true);
    opts.set_ignore_adler32(false);
    let mut dec = png::Decoder::new_with_options(std::io::Cursor::new(b), opts);
    // An absurd IHDR (2^31 x 2^31) is refused before anything is allocated.
    dec.set_limits(png::Limits { bytes: 1 << 30 });
    let mut reader = dec.read_info()?;
    let size = reader
        .output_buffer_size()
        .ok_or(png::DecodingError::LimitsExceeded)?;
    let mut buf = vec![0; size];
    // Reads the image data to the end of its zlib stream (Adler-32 included); like PIL, not what
    // follows it (IEND).
    reader.next_frame(&mut buf).map(|_| ())
}

/// Check every frame of image feature `feat` in one data file's batches.
pub(super) fn check_images(
    rep: &mut Report,
    file: &str,
    feat: &Feature,
    batches: &[RecordBatch],
    decode: bool,
) {
    let want = feat.frame_size();
    let mut bad: Vec<(usize, String)> = Vec::new();
    let mut offset = 0usize;
    for b in batches {
        let Some(col) = b.column_by_name(&feat.key) else {
            offset += b.num_rows();
            continue;
        };
        let col = col.as_ref();
        let n = b.num_rows();
        // Two threads: decoding is most of check's time on an image dataset.
        let half = n.div_ceil(2);
        let found: Vec<(usize, String)> = std::thread::scope(|sc| {
            let parts: Vec<_> = [(0, half), (half, n)]
                .into_iter()
                .map(|(lo, hi)| {
                    sc.spawn(move || {
                        (lo..hi)
                            .filter_map(|r| {
                                frame_problem(bytes_at(col, r), want, decode).map(|p| (r, p))
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            parts
                .into_iter()
                .flat_map(|p| p.join().unwrap_or_default())
                .collect()
        });
        bad.extend(found.into_iter().map(|(r, p)| (offset + r, p)));
        offset += n;
    }
    if let Some((row, what)) = bad.first() {
        rep.err(
            "data-images",
            file.to_string(),
            format!(
                "{} frame(s) of image feature '{}' fail to load; the first, row {row}, {what}",
                bad.len(),
                feat.key
            ),
            FIX,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(w: u32, h: u32, color: image::ColorType) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        let n = (w * h) as usize * color.bytes_per_pixel() as usize;
        image::write_buffer_with_format(
            &mut out,
            &vec![7u8; n],
            w,
            h,
            color,
            image::ImageFormat::Png,
        )
        .unwrap();
        out.into_inner()
    }

    #[test]
    fn a_good_frame_passes_and_each_kind_of_damage_is_named() {
        let good = png(4, 3, image::ColorType::Rgb8);
        assert_eq!(frame_problem(Some(&good), Some((3, 4)), true), None);
        let cut = &good[..good.len() / 2];
        assert!(frame_problem(Some(cut), Some((3, 4)), true)
            .unwrap()
            .contains("does not decode"));
        // --quick reads the header only: the cut frame passes.
        assert_eq!(frame_problem(Some(cut), Some((3, 4)), false), None);
        assert!(frame_problem(None, None, true).unwrap().contains("null"));
        assert!(frame_problem(Some(b""), None, true)
            .unwrap()
            .contains("empty"));
        assert!(frame_problem(Some(b"text"), None, true)
            .unwrap()
            .contains("not a PNG"));
        assert!(frame_problem(Some(&good), Some((6, 8)), true)
            .unwrap()
            .contains("is 4x3 but"));
        let rgba = png(4, 3, image::ColorType::Rgba8);
        assert!(frame_problem(Some(&rgba), Some((3, 4)), true)
            .unwrap()
            .contains("4 channel"));
        // Only a CRC damaged: PIL (and so lerobot) loads the frame as written.
        let mut crc = good.clone();
        let at = crc.len() - 14;
        crc[at] ^= 0x01;
        assert_eq!(frame_problem(Some(&crc), Some((3, 4)), true), None);
        let mut flipped = good.clone();
        let last = flipped.len() - 20;
        flipped[last] ^= 0x10;
        assert!(frame_problem(Some(&flipped), Some((3, 4)), true).is_some());
    }
}
