//! A warm decoder for one MP4 video file: one ffmpeg that lives as long as review looks at the file,
//! fed the file's own compressed samples on its stdin (as an H.264 / HEVC Annex-B or AV1 OBU
//! elementary stream, the packets located by `dataset::mp4`'s sample tables) and giving raw RGB
//! frames on its stdout. A jump to any frame anywhere in the file is a write of the packets from the
//! keyframe before it — no new process, no container probe, no seek in ffmpeg — so it costs a few
//! frames of decoding (lerobot's GOP is 2) instead of the ~0.15 s an ffmpeg start takes.
//!
//! Every sample fed gives exactly one frame out, in order (files with B-frames — decode order ≠
//! presentation order — are not taken), so the frame read is known by counting. Anything this cannot
//! vouch for (no sample tables, another codec, reordered frames, ffmpeg saying anything on stderr, a
//! short read) is `Err`/`None`, and the caller decodes with `stream::FrameStream` instead, whose
//! frames are the reference: the frames here are the same bytes (tested).

use super::error::DatasetError;
use super::mp4::{read_samples, video_track, Sample};
use super::stream::collect_stderr;
use super::video::{ffmpeg_bin, tool_command, Frame};
use crossbeam_channel::{bounded, unbounded, Receiver, Sender};
use mp4_atom::{Codec, Colr};
use std::collections::VecDeque;
use std::io::{Read, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex};

/// Samples in flight (fed, frame not yet read): more than any decoder here delays a frame by (1–2),
/// few enough that a jump discards little.
const WINDOW: usize = 8;
/// A seek at most this many samples past what was already fed reads on instead of refeeding from
/// the keyframe.
const REUSE: usize = 16;

/// How the samples of the file become an elementary stream ffmpeg's raw demuxers read.
#[derive(Debug, Clone)]
enum Es {
    /// Length-prefixed NAL units → start codes; the parameter sets (Annex-B) before every keyframe.
    Nal {
        format: &'static str,
        length_size: usize,
        parameter_sets: Vec<u8>,
    },
    /// Low-overhead OBUs: a temporal delimiter before every sample, the sequence header before a
    /// keyframe that lacks one.
    Obu { sequence_header: Vec<u8> },
}

/// One fed sample: its index in the file and the seek generation it was fed for.
#[derive(Debug, Clone, Copy)]
struct Fed {
    sample: usize,
    generation: u64,
}

pub struct LiveDecoder {
    path: PathBuf,
    file: std::fs::File,
    samples: Vec<Sample>,
    es: Es,
    size: (u32, u32),
    child: Child,
    /// Decoded frames as the reader thread takes them off ffmpeg's output (so ffmpeg decodes ahead
    /// while the caller does other work), or why it could not.
    frames: Receiver<Result<Vec<u8>, String>>,
    feed: Option<Sender<Vec<u8>>>,
    stderr: Arc<Mutex<String>>,
    in_flight: VecDeque<Fed>,
    generation: u64,
    /// The next sample to feed.
    next_feed: usize,
    /// The sample the caller gets next, and the end (exclusive) of the run it asked for.
    next_want: usize,
    run_start: usize,
    run_end: usize,
    /// The run's next frame, taken off the output and not handed out yet.
    ready: Option<Frame>,
    /// Samples fed since the decoder started (for the benchmarks and the tests).
    pub fed_total: u64,
}

impl LiveDecoder {
    /// A decoder for `path` (frames of `source` size) giving frames of `size`, or `None` when the file
    /// is not one this can feed (the caller then uses `FrameStream`).
    pub fn open(path: &Path, source: (u32, u32), size: (u32, u32)) -> Option<LiveDecoder> {
        let (moov, samples) = read_samples(path).ok()?;
        let trak = video_track(&moov).ok()?;
        if samples.is_empty() || !samples.first()?.key {
            return None;
        }
        // Presentation order must be decode order: one frame out per sample in, in order.
        if samples.windows(2).any(|w| w[1].pts <= w[0].pts) {
            return None;
        }
        // One sample description: the parameter sets are fed once, at the start. A spliced file
        // with two (a re-encoded head, then copied frames) goes to `FrameStream`, whose demuxer
        // switches them at the chunk that names the other.
        let [codec] = trak.mdia.minf.stbl.stsd.codecs.as_slice() else {
            return None;
        };
        let (es, colr) = match codec {
            Codec::Avc1(a) => {
                let c = &a.avcc;
                let mut ps = Vec::new();
                for n in c
                    .sequence_parameter_sets
                    .iter()
                    .chain(&c.picture_parameter_sets)
                {
                    ps.extend_from_slice(&[0, 0, 0, 1]);
                    ps.extend_from_slice(n);
                }
                (
                    Es::Nal {
                        format: "h264",
                        length_size: c.length_size as usize,
                        parameter_sets: ps,
                    },
                    a.colr.clone(),
                )
            }
            Codec::Hvc1(h) => (hevc(&h.hvcc)?, h.colr.clone()),
            Codec::Hev1(h) => (hevc(&h.hvcc)?, h.colr.clone()),
            Codec::Av01(a) => (
                Es::Obu {
                    sequence_header: a.av1c.config_obus.clone(),
                },
                a.colr.clone(),
            ),
            _ => return None,
        };
        if let Es::Nal { length_size, .. } = es {
            if !(1..=4).contains(&length_size) {
                return None;
            }
        }
        let file = std::fs::File::open(path).ok()?;
        let (w, h) = (size.0.max(1), size.1.max(1));
        let mut cmd = tool_command(&ffmpeg_bin());
        cmd.args(["-nostdin", "-hide_banner", "-v", "error"])
            // No probing: the format is given, and one packet tells the decoder the rest.
            .args(["-probesize", "32", "-analyzeduration", "0"])
            // One thread: frame threads would hold frames back; low_delay: no reorder buffer.
            .args(["-threads", "1", "-flags", "low_delay"]);
        // The container's colour description is what ffmpeg applies to a file it opens itself.
        if let Some(Colr::Nclx {
            colour_primaries,
            transfer_characteristics,
            matrix_coefficients,
            full_range_flag,
        }) = colr
        {
            cmd.args(["-color_range", if full_range_flag { "pc" } else { "tv" }]);
            for (key, v) in [
                ("-color_primaries", colour_primaries),
                ("-color_trc", transfer_characteristics),
                ("-colorspace", matrix_coefficients),
            ] {
                if v != 2 {
                    cmd.arg(key).arg(v.to_string());
                }
            }
        }
        let format = match &es {
            Es::Nal { format, .. } => *format,
            Es::Obu { .. } => "obu",
        };
        cmd.args(["-f", format, "-i", "pipe:0", "-map", "0:v:0", "-an"]);
        if (w, h) != source {
            cmd.arg("-vf").arg(format!("scale={w}:{h}:flags=area"));
        }
        cmd.args([
            "-fps_mode",
            "passthrough",
            "-flush_packets",
            "1",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "pipe:1",
        ]);
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .ok()?;
        let mut out = child.stdout.take()?;
        let mut stdin = child.stdin.take()?;
        let frame_bytes = w as usize * h as usize * 3;
        let (ftx, frames) = bounded(2);
        std::thread::spawn(move || loop {
            let mut rgb = vec![0u8; frame_bytes];
            let r = out
                .read_exact(&mut rgb)
                .map(|()| rgb)
                .map_err(|e| format!("reading ffmpeg's output: {e}"));
            let end = r.is_err();
            if ftx.send(r).is_err() || end {
                return;
            }
        });
        let stderr = collect_stderr(&mut child);
        // The writer has a thread of its own: ffmpeg blocked on a full output pipe stops reading its
        // input, and the caller must be free to read that output then.
        let (tx, rx) = unbounded::<Vec<u8>>();
        std::thread::spawn(move || {
            for chunk in rx {
                if stdin.write_all(&chunk).is_err() {
                    return;
                }
            }
            // The channel closed: end of input, ffmpeg flushes what it holds and exits.
        });
        Some(LiveDecoder {
            path: path.to_path_buf(),
            file,
            samples,
            es,
            size: (w, h),
            child,
            frames,
            feed: Some(tx),
            stderr,
            in_flight: VecDeque::new(),
            generation: 0,
            next_feed: 0,
            next_want: 0,
            run_start: 0,
            run_end: 0,
            ready: None,
            fed_total: 0,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// Whether the decoder still reads input (it stops after the file's last sample was fed).
    pub fn takes_input(&self) -> bool {
        self.feed.is_some()
    }

    /// The run of `count` frames from the first frame shown at or after `start_s` (half a frame of
    /// rounding allowed, as `FrameStream`); `Err` when it lies past the file's end or the decoder's
    /// input has ended.
    pub fn seek(&mut self, start_s: f64, fps: f64, count: u64) -> Result<(), String> {
        let half = if fps > 0.0 { 0.5 / fps } else { 0.0 };
        let target = self.samples.partition_point(|s| s.pts < start_s - half);
        if target >= self.samples.len() || target + count as usize > self.samples.len() {
            return Err(format!(
                "frames {target}..{} are past the file's {} frames",
                target + count as usize,
                self.samples.len()
            ));
        }
        if self.feed.is_none() {
            return Err("the decoder's input has ended".into());
        }
        // A frame taken off the output for the old run: kept when it is the target, else it counts as
        // read (a target at or before it is refed).
        if let Some(f) = self.ready.take() {
            if target == self.next_want {
                self.ready = Some(f);
            } else {
                self.next_want += 1;
            }
        }
        // Reading on from what is already fed is cheaper than refeeding from the keyframe, when the
        // target is close ahead of the frames in the pipe.
        let reading_on = target >= self.next_want && target <= self.next_feed + REUSE;
        if !reading_on {
            let key = self.samples[..=target]
                .iter()
                .rposition(|s| s.key)
                .unwrap_or(0);
            self.generation += 1;
            self.next_feed = key;
        }
        self.run_start = target;
        self.next_want = target;
        self.run_end = target + count as usize;
        // Decoding starts now, not at the first `next_frame`.
        self.prime().map_err(|e| e.to_string())
    }

    /// Frames handed out of the current run so far.
    pub fn position(&self) -> u64 {
        (self.next_want - self.run_start) as u64
    }

    pub fn has_more(&self) -> bool {
        self.next_want < self.run_end
    }

    /// The run's next frame (`None` past its end), waiting for ffmpeg if it is not decoded yet. `Err`
    /// whenever the frame cannot be vouched for.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, DatasetError> {
        loop {
            if let Some(f) = self.try_next_frame()? {
                return Ok(f);
            }
            let r = self
                .frames
                .recv()
                .unwrap_or_else(|_| Err("ffmpeg ended".into()));
            self.take(r)?;
            if let Some(f) = self.hand_out() {
                return Ok(Some(f));
            }
        }
    }

    /// Like `next_frame`, but `None` (nothing yet) instead of waiting: the caller waits on `signal()`.
    #[allow(clippy::option_option)]
    pub fn try_next_frame(&mut self) -> Result<Option<Option<Frame>>, DatasetError> {
        if !self.has_more() {
            return Ok(Some(None));
        }
        if let Some(f) = self.hand_out() {
            return Ok(Some(Some(f)));
        }
        self.prime()?;
        if self.in_flight.is_empty() {
            return Err(self.error("no frame in flight".into()));
        }
        while let Ok(r) = self.frames.try_recv() {
            self.take(r)?;
            if let Some(f) = self.hand_out() {
                return Ok(Some(Some(f)));
            }
            self.prime()?;
        }
        Ok(None)
    }

    /// Ready to receive when a decoded frame (or an error) is waiting: for `crossbeam_channel::Select`.
    pub fn signal(&self) -> &Receiver<Result<Vec<u8>, String>> {
        &self.frames
    }

    /// Keep the decoder fed: up to `WINDOW` samples in flight; the input ends after the file's last.
    fn prime(&mut self) -> Result<(), DatasetError> {
        while self.in_flight.len() < WINDOW && self.next_feed < self.samples.len() {
            self.feed_one()?;
        }
        if self.next_feed >= self.samples.len() {
            // The file's last sample is fed: end the input so the decoder lets go of its frames.
            self.feed = None;
        }
        Ok(())
    }

    /// One frame off the output: the run's next frame goes to `ready`, a frame fed before the last
    /// seek or before the wanted one is dropped.
    fn take(&mut self, r: Result<Vec<u8>, String>) -> Result<(), DatasetError> {
        let rgb = r.map_err(|e| self.error(e))?;
        let Some(fed) = self.in_flight.pop_front() else {
            return Err(self.error("ffmpeg gave a frame that was not fed".into()));
        };
        let said = self
            .stderr
            .lock()
            .map(|s| s.trim().to_string())
            .unwrap_or_default();
        if !said.is_empty() {
            return Err(self.error(said));
        }
        if fed.generation == self.generation && fed.sample == self.next_want {
            let (width, height) = self.size;
            self.ready = Some(Frame { width, height, rgb });
        }
        Ok(())
    }

    /// The taken frame of `next_want`, which then moves on.
    fn hand_out(&mut self) -> Option<Frame> {
        let f = self.ready.take()?;
        self.next_want += 1;
        Some(f)
    }

    fn feed_one(&mut self) -> Result<(), DatasetError> {
        let i = self.next_feed;
        let s = self.samples[i];
        let mut raw = vec![0u8; s.size as usize];
        self.file
            .read_exact_at(&mut raw, s.offset)
            .map_err(|e| self.error(format!("reading sample {i}: {e}")))?;
        let chunk = match &self.es {
            Es::Nal {
                length_size,
                parameter_sets,
                ..
            } => {
                let mut out = Vec::with_capacity(raw.len() + parameter_sets.len() + 16);
                if s.key {
                    out.extend_from_slice(parameter_sets);
                }
                nal_to_annex_b(&raw, *length_size, &mut out)
                    .map_err(|e| self.error(format!("sample {i}: {e}")))?;
                out
            }
            Es::Obu { sequence_header } => {
                let mut out = Vec::with_capacity(raw.len() + sequence_header.len() + 2);
                out.extend_from_slice(&[0x12, 0x00]);
                let has_header = obu_types(&raw)
                    .map_err(|e| self.error(format!("sample {i}: {e}")))?
                    .contains(&1);
                if s.key && !has_header {
                    out.extend_from_slice(sequence_header);
                }
                out.extend_from_slice(&raw);
                out
            }
        };
        let Some(tx) = &self.feed else {
            return Err(self.error("the decoder's input has ended".into()));
        };
        tx.send(chunk)
            .map_err(|_| self.error("ffmpeg stopped reading".into()))?;
        self.in_flight.push_back(Fed {
            sample: i,
            generation: self.generation,
        });
        self.next_feed += 1;
        self.fed_total += 1;
        Ok(())
    }

    fn error(&self, message: String) -> DatasetError {
        let time = self
            .samples
            .get(self.next_want)
            .map(|s| s.pts)
            .unwrap_or_default();
        DatasetError::Decode {
            path: self.path.clone(),
            time,
            message,
        }
    }
}

impl Drop for LiveDecoder {
    fn drop(&mut self) {
        self.feed = None;
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn hevc(c: &mp4_atom::Hvcc) -> Option<Es> {
    let mut ps = Vec::new();
    for a in &c.arrays {
        for n in &a.nalus {
            ps.extend_from_slice(&[0, 0, 0, 1]);
            ps.extend_from_slice(n);
        }
    }
    Some(Es::Nal {
        format: "hevc",
        length_size: c.length_size_minus_one as usize + 1,
        parameter_sets: ps,
    })
}

/// Append the NAL units of an MP4 sample (each prefixed by its `length_size`-byte length) to `out`,
/// each behind a 4-byte start code.
fn nal_to_annex_b(raw: &[u8], length_size: usize, out: &mut Vec<u8>) -> Result<(), String> {
    let mut i = 0;
    while i < raw.len() {
        if i + length_size > raw.len() {
            return Err(format!("a NAL length runs past the sample at byte {i}"));
        }
        let n = raw[i..i + length_size]
            .iter()
            .fold(0usize, |acc, &b| (acc << 8) | b as usize);
        i += length_size;
        if n == 0 || i + n > raw.len() {
            return Err(format!(
                "a NAL of {n} bytes at byte {i} does not fit the sample"
            ));
        }
        out.extend_from_slice(&[0, 0, 0, 1]);
        out.extend_from_slice(&raw[i..i + n]);
        i += n;
    }
    Ok(())
}

/// The OBU types of a low-overhead AV1 sample (every OBU carries its size).
fn obu_types(raw: &[u8]) -> Result<Vec<u8>, String> {
    let mut types = Vec::new();
    let mut i = 0;
    while i < raw.len() {
        let header = raw[i];
        let kind = (header >> 3) & 0x0f;
        if header & 0x02 == 0 {
            return Err(format!("an OBU without a size field at byte {i}"));
        }
        i += 1 + usize::from(header & 0x04 != 0);
        let (mut size, mut shift) = (0usize, 0);
        loop {
            let Some(&b) = raw.get(i) else {
                return Err("an OBU size runs past the sample".into());
            };
            i += 1;
            size |= ((b & 0x7f) as usize) << shift;
            shift += 7;
            if b & 0x80 == 0 || shift > 56 {
                break;
            }
        }
        if i + size > raw.len() {
            return Err(format!("an OBU of {size} bytes does not fit the sample"));
        }
        types.push(kind);
        i += size;
    }
    Ok(types)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn length_prefixed_nal_units_become_start_codes() {
        let mut out = Vec::new();
        nal_to_annex_b(&[0, 0, 0, 2, 0x65, 0xaa, 0, 0, 0, 1, 0x41], 4, &mut out).unwrap();
        assert_eq!(out, [0, 0, 0, 1, 0x65, 0xaa, 0, 0, 0, 1, 0x41]);
        let mut out = Vec::new();
        nal_to_annex_b(&[0, 3, 1, 2, 3], 2, &mut out).unwrap();
        assert_eq!(out, [0, 0, 0, 1, 1, 2, 3]);
        assert!(nal_to_annex_b(&[0, 0, 0, 9, 1], 4, &mut Vec::new()).is_err());
        assert!(nal_to_annex_b(&[0, 0], 4, &mut Vec::new()).is_err());
    }

    #[test]
    fn obu_types_are_read_from_their_headers() {
        // A sequence header (type 1) of 2 bytes, then a frame (type 6) with an extension byte.
        let raw = [0x0a, 0x02, 0xaa, 0xbb, 0x36, 0x00, 0x01, 0xcc];
        assert_eq!(obu_types(&raw).unwrap(), vec![1, 6]);
        assert!(obu_types(&[0x0a, 0x05, 0x00]).is_err());
        assert!(obu_types(&[0x08]).is_err());
    }

    #[test]
    fn a_file_that_is_not_an_mp4_is_not_taken() {
        let dir = std::env::temp_dir().join(format!("untether-live-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.mp4");
        std::fs::write(&p, b"not a video").unwrap();
        assert!(LiveDecoder::open(&p, (8, 8), (8, 8)).is_none());
        assert!(LiveDecoder::open(Path::new("/nonexistent/x.mp4"), (8, 8), (8, 8)).is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
