//! Video through Debian's ffmpeg as a subprocess: the encoder settings (MP4, constant frame rate with
//! pts of frame k = k/fps, yuv420p, GOP 2 like lerobot), stream-copy concatenation of finished
//! segments into a dataset file, frame-exact re-encoding of kept episodes (delete), the smart cut of a
//! run that starts inside a GOP (`cut_inside_gops`: the frames up to the next keyframe re-encoded,
//! spliced before the copied rest), the one ffprobe call
//! (`probe`), decoding one frame for review (`decode_video_frame`, `decode_png`), AV1 transcode.
//! Every ffmpeg/ffprobe run of the crate goes through `ffmpeg_bin()`/`ffprobe_bin()` and
//! `tool_command()` (its own process group). The live
//! per-camera encoder of a take is `crate::recorder::encoder`.

use super::error::DatasetError;
use super::layout::Layout;
use super::meta::Feature;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The `ffmpeg` to run: `$UNTETHER_FFMPEG` or `ffmpeg` on PATH.
pub fn ffmpeg_bin() -> String {
    std::env::var("UNTETHER_FFMPEG").unwrap_or_else(|_| "ffmpeg".into())
}

/// The `ffprobe` to run: `$UNTETHER_FFPROBE` or `ffprobe` on PATH.
pub fn ffprobe_bin() -> String {
    std::env::var("UNTETHER_FFPROBE").unwrap_or_else(|_| "ffprobe".into())
}

/// A command for ffmpeg or ffprobe, in a process group of its own: a terminal's Ctrl-C, `timeout` or a
/// dropped SSH session signals untether's process group, and untether — not the signal — decides when
/// an encoder stops (after the take is saved).
pub fn tool_command(program: &str) -> Command {
    let mut cmd = Command::new(program);
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    cmd
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VideoCodec {
    /// libx264: keeps up live with three 640x480 cameras at 50 fps on two cores (SPEC §7).
    H264,
    /// libsvtav1 at lerobot's settings: lerobot's default, too slow for live recording here.
    Av1,
}

impl VideoCodec {
    /// The canonical name lerobot puts in `info.video.codec`.
    pub fn canonical(self) -> &'static str {
        match self {
            VideoCodec::H264 => "h264",
            VideoCodec::Av1 => "av1",
        }
    }
    pub fn from_canonical(name: &str) -> Option<VideoCodec> {
        match name {
            "h264" | "libx264" | "avc1" => Some(VideoCodec::H264),
            "av1" | "libsvtav1" | "libaom-av1" | "librav1e" | "libdav1d" => Some(VideoCodec::Av1),
            _ => None,
        }
    }
}

/// Encoder settings. Defaults: H.264 ultrafast, crf 23, GOP 2, one thread per camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VideoConfig {
    pub codec: VideoCodec,
    pub crf: u32,
    /// x264 preset name or SVT-AV1 preset number.
    pub preset: String,
    pub g: u32,
    pub threads: u32,
    /// The frame size (width, height) when known: AV1 below 64 px on a side is encoded with libaom
    /// (libsvtav1 refuses such frames).
    #[serde(skip)]
    pub frame: Option<(u64, u64)>,
}

/// libsvtav1's smallest frame side (px).
pub const SVT_MIN_SIDE: u64 = 64;

impl Default for VideoConfig {
    fn default() -> Self {
        VideoConfig::h264()
    }
}

impl VideoConfig {
    pub fn h264() -> Self {
        VideoConfig {
            codec: VideoCodec::H264,
            crf: 23,
            preset: "ultrafast".into(),
            g: 2,
            threads: 1,
            frame: None,
        }
    }
    /// lerobot 0.6.1's settings (libsvtav1, crf 30, preset 12, g 2).
    pub fn av1() -> Self {
        VideoConfig {
            codec: VideoCodec::Av1,
            crf: 30,
            preset: "12".into(),
            g: 2,
            threads: 0,
            frame: None,
        }
    }

    /// The `info` block of a video feature, with lerobot's keys.
    pub fn info_block(&self, width: u32, height: u32, fps: u32) -> serde_json::Value {
        let preset: serde_json::Value = self
            .preset
            .parse::<u64>()
            .map(serde_json::Value::from)
            .unwrap_or_else(|_| serde_json::Value::from(self.preset.clone()));
        serde_json::json!({
            "video.height": height,
            "video.width": width,
            "video.codec": self.codec.canonical(),
            "video.pix_fmt": "yuv420p",
            "video.fps": fps,
            "video.channels": 3,
            "has_audio": false,
            "video.g": self.g,
            "video.crf": self.crf,
            "video.preset": preset,
            "video.fast_decode": 0,
            "video.video_backend": "pyav",
            "video.extra_options": {},
            "is_depth_map": false
        })
    }

    /// Settings matching a feature's info block (for re-encoding kept episodes the way they were).
    pub fn from_info_block(info: Option<&serde_json::Value>) -> VideoConfig {
        let codec = info
            .and_then(|i| i.get("video.codec"))
            .and_then(|c| c.as_str())
            .and_then(VideoCodec::from_canonical)
            .unwrap_or(VideoCodec::H264);
        let mut c = match codec {
            VideoCodec::H264 => VideoConfig::h264(),
            VideoCodec::Av1 => VideoConfig::av1(),
        };
        if let Some(i) = info {
            if let Some(crf) = i.get("video.crf").and_then(|v| v.as_u64()) {
                c.crf = crf as u32;
            }
            if let Some(g) = i.get("video.g").and_then(|v| v.as_u64()) {
                c.g = g as u32;
            }
            match i.get("video.preset") {
                Some(serde_json::Value::Number(n)) if codec == VideoCodec::Av1 => {
                    c.preset = n.to_string()
                }
                Some(serde_json::Value::String(s)) if codec == VideoCodec::H264 => {
                    c.preset = s.clone()
                }
                _ => {}
            }
        }
        c
    }

    /// These settings for re-encoding `src`: its own codec (what ffprobe reads, whatever the info
    /// label says; the label's codec if ffprobe names one we do not encode) and its frame size.
    pub fn for_source(&self, src: &Probe) -> VideoConfig {
        let mut c = match VideoCodec::from_canonical(&src.codec) {
            Some(codec) if codec != self.codec => match codec {
                VideoCodec::H264 => VideoConfig::h264(),
                VideoCodec::Av1 => VideoConfig::av1(),
            },
            _ => self.clone(),
        };
        c.frame = Some((src.width, src.height));
        c
    }

    /// The ffmpeg encoder these settings use.
    pub fn encoder(&self) -> &'static str {
        match self.codec {
            VideoCodec::H264 => "libx264",
            VideoCodec::Av1 if self.frame.is_some_and(|(w, h)| w.min(h) < SVT_MIN_SIDE) => {
                "libaom-av1"
            }
            VideoCodec::Av1 => "libsvtav1",
        }
    }

    /// Encoder arguments (after the input).
    pub fn encoder_args(&self, fps: Option<u32>) -> Vec<String> {
        let mut a: Vec<String> = Vec::new();
        let mut push = |s: &str| a.push(s.to_string());
        match self.codec {
            VideoCodec::H264 => {
                push("-c:v");
                push("libx264");
                push("-preset");
                push(&self.preset);
                push("-bf");
                push("0");
            }
            VideoCodec::Av1 if self.encoder() == "libaom-av1" => {
                // libaom's fastest speed, constant quality (-b:v 0 makes -crf a pure quality target).
                for x in [
                    "-c:v",
                    "libaom-av1",
                    "-cpu-used",
                    "8",
                    "-row-mt",
                    "1",
                    "-b:v",
                    "0",
                ] {
                    push(x);
                }
            }
            VideoCodec::Av1 => {
                push("-c:v");
                push("libsvtav1");
                push("-preset");
                push(&self.preset);
            }
        }
        push("-crf");
        push(&self.crf.to_string());
        push("-g");
        push(&self.g.to_string());
        if self.threads > 0 {
            push("-threads");
            push(&self.threads.to_string());
        }
        push("-pix_fmt");
        push("yuv420p");
        if let Some(fps) = fps {
            push("-r");
            push(&fps.to_string());
        }
        push("-an");
        push("-f");
        push("mp4");
        a
    }
}

/// A video feature with lerobot's `info` block (canonical codec name).
pub fn video_feature(width: u32, height: u32, fps: u32, video: &VideoConfig) -> Feature {
    Feature {
        dtype: "video".into(),
        shape: vec![height as usize, width as usize, 3],
        names: serde_json::json!(["height", "width", "channels"]),
        info: Some(video.info_block(width, height, fps)),
        ..Default::default()
    }
}

fn run(cmd: &mut Command, what: &str) -> Result<String, DatasetError> {
    let out = cmd
        .stdin(Stdio::null())
        .output()
        .map_err(|e| DatasetError::Ffmpeg {
            what: what.into(),
            detail: e.to_string(),
        })?;
    if !out.status.success() {
        return Err(DatasetError::Ffmpeg {
            what: what.into(),
            detail: String::from_utf8_lossy(&out.stderr).trim().to_string(),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Concatenate complete MP4s with the same encoding into `out` by stream copy (no re-encode).
pub fn concat(ffmpeg: &str, inputs: &[&Path], out: &Path) -> Result<(), DatasetError> {
    let list = tmp_sibling(out, "concat.txt");
    let mut text = String::new();
    for p in inputs {
        let abs = std::fs::canonicalize(p).map_err(|e| DatasetError::io("find", p, e))?;
        text.push_str(&format!(
            "file '{}'\n",
            abs.display().to_string().replace('\'', r"'\''")
        ));
    }
    std::fs::write(&list, text).map_err(|e| DatasetError::io("write", &list, e))?;
    let r = run(
        tool_command(ffmpeg)
            .args([
                "-hide_banner",
                "-loglevel",
                "error",
                "-f",
                "concat",
                "-safe",
                "0",
                "-i",
            ])
            .arg(&list)
            .args(["-map", "0:v", "-c", "copy", "-f", "mp4", "-y"])
            .arg(out),
        &format!("concatenating into {}", out.display()),
    );
    let _ = std::fs::remove_file(&list);
    r.map(|_| ())
}

fn tmp_sibling(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(format!(".{suffix}"));
    PathBuf::from(s)
}

/// Joins touching or overlapping half-open ranges (kept episodes are mostly adjacent): ffmpeg's
/// expression parser runs out of memory on hundreds of `between` terms, one per kept run is enough.
fn merge_ranges(ranges: &[(u64, u64)]) -> Vec<(u64, u64)> {
    let mut v: Vec<(u64, u64)> = ranges.iter().copied().filter(|(a, b)| b > a).collect();
    v.sort_unstable();
    let mut out: Vec<(u64, u64)> = Vec::with_capacity(v.len());
    for (a, b) in v {
        match out.last_mut() {
            Some(last) if a <= last.1 => last.1 = last.1.max(b),
            _ => out.push((a, b)),
        }
    }
    out
}

/// Re-encode the frames `ranges` (half-open frame ranges, in order) of `src` into `out`, frame-exact,
/// with pts renumbered from 0 at `fps`.
pub fn reencode_frames(
    src: &Path,
    ranges: &[(u64, u64)],
    out: &Path,
    fps: u32,
    cfg: &VideoConfig,
) -> Result<(), DatasetError> {
    let terms: Vec<String> = merge_ranges(ranges)
        .iter()
        .map(|(a, b)| format!("between(n\\,{a}\\,{})", b - 1))
        .collect();
    if terms.is_empty() {
        return Err(DatasetError::invalid(
            src,
            "no frames to keep",
            "keep at least one frame of the file",
        ));
    }
    let filter = format!("select='{}',setpts=N/({fps}*TB)", terms.join("+"));
    let mut cmd = tool_command(&ffmpeg_bin());
    cmd.args(["-hide_banner", "-loglevel", "error", "-i"])
        .arg(src)
        .args(["-map", "0:v:0", "-vf", &filter, "-fps_mode", "passthrough"])
        .args(cfg.encoder_args(None))
        .arg("-y")
        .arg(out);
    run(&mut cmd, &format!("re-encoding {}", src.display())).map(|_| ())
}

/// Copy the frames `ranges` (half-open frame ranges, in order) of `src` into `out` packet for packet,
/// without decoding: possible when every run of kept frames starts on a keyframe (an episode start
/// in a LeRobot v3.0 file always does: each episode is its own encode) and nothing is reordered across
/// a cut. `Ok(Some(frames))` when copied; `Ok(None)` when the cut needs a re-encode (a run starts
/// inside a GOP, or the copy did not give exactly the kept frames); then `out` is removed and the
/// caller re-encodes. The copied packets
/// are the source's bytes: decoded, the kept frames are bit-identical. Timestamps restart at 0 and run
/// on without gaps (ffmpeg's concat demuxer, one `inpoint`/`outpoint` pair per run).
pub fn copy_ranges(
    src: &Path,
    src_probe: &Probe,
    ranges: &[(u64, u64)],
    out: &Path,
) -> Result<Option<u64>, DatasetError> {
    let runs = merge_ranges(ranges);
    let n = src_probe.pts.len() as u64;
    if runs.is_empty()
        || runs
            .iter()
            .any(|&(a, b)| b > n || !src_probe.key[a as usize])
    {
        return Ok(None);
    }
    // Our own cut first: the sample bytes copied by the kernel, the tables rebuilt (`mp4`); ffmpeg's
    // concat demuxer for the files it does not take.
    let want: u64 = runs.iter().map(|(a, b)| b - a).sum();
    if super::mp4::copy_runs(src, &runs, out).is_ok_and(|n| n == want) {
        return Ok(Some(want));
    }
    let abs = std::fs::canonicalize(src).map_err(|e| DatasetError::io("find", src, e))?;
    let quoted = abs.display().to_string().replace('\'', r"'\''");
    let mut text = String::new();
    for &(a, b) in &runs {
        text.push_str(&format!(
            "file '{quoted}'\ninpoint {:.6}\n",
            src_probe.pts[a as usize]
        ));
        if b < n {
            text.push_str(&format!("outpoint {:.6}\n", src_probe.pts[b as usize]));
        }
    }
    let list = tmp_sibling(out, "runs.txt");
    std::fs::write(&list, text).map_err(|e| DatasetError::io("write", &list, e))?;
    let r = run(
        tool_command(&ffmpeg_bin())
            .args([
                "-hide_banner",
                "-loglevel",
                "error",
                "-f",
                "concat",
                "-safe",
                "0",
                "-i",
            ])
            .arg(&list)
            .args([
                "-map",
                "0:v:0",
                "-c",
                "copy",
                "-avoid_negative_ts",
                "make_zero",
            ])
            .args(["-f", "mp4", "-y"])
            .arg(out),
        &format!("copying the kept frames of {}", src.display()),
    );
    let _ = std::fs::remove_file(&list);
    r?;
    let got = probe(out)?;
    let starts_at_zero = got.pts.first().is_some_and(|t| t.abs() < 1e-6);
    if got.frames() != want || !starts_at_zero {
        let _ = std::fs::remove_file(out);
        return Ok(None);
    }
    Ok(Some(want))
}

/// What `cut_inside_gops` made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SmartCut {
    /// Frames written (the kept frames).
    pub frames: u64,
    /// Of those, re-encoded: the heads of the runs that start inside a GOP.
    pub reencoded: u64,
    /// Sample descriptions of the result (2 when a re-encoded head's codec configuration differs
    /// from the source's).
    pub entries: usize,
}

/// Write the frames `ranges` (half-open frame ranges, in order) of `src` into `out`, re-encoding only
/// what must be: a run (a, b) that starts inside a GOP has frames a..k re-encoded with `cfg` (k the
/// next keyframe, or b), and frames k..b are the source's packets, copied; a run that starts on a
/// keyframe is copied whole. The pieces are spliced into one MP4 (`mp4::splice`). A run may end
/// inside a GOP only when presentation order is decode order (no B-frames), which the splice checks.
/// A re-encoded head whose codec configuration differs from the file's takes a second sample entry
/// for AV1 only (H.264/HEVC: see below).
/// `Ok(Err(why))` when this cannot (then nothing is left at `out` and the caller re-encodes the
/// runs whole).
pub fn cut_inside_gops(
    src: &Path,
    src_probe: &Probe,
    ranges: &[(u64, u64)],
    out: &Path,
    fps: u32,
    cfg: &VideoConfig,
) -> Result<Result<SmartCut, String>, DatasetError> {
    let runs = merge_ranges(ranges);
    let n = src_probe.frames();
    if runs.is_empty() || runs.iter().any(|&(_, b)| b > n) {
        return Ok(Err("the kept frames are not all in the file".into()));
    }
    let mut heads: Vec<(PathBuf, u64)> = Vec::new();
    let r = (|| {
        let mut plan: Vec<(Option<usize>, u64, u64)> = Vec::new();
        let mut reencoded = 0u64;
        for &(a, b) in &runs {
            if src_probe.key[a as usize] {
                plan.push((None, a, b));
                continue;
            }
            let k = (a + 1..b).find(|&i| src_probe.key[i as usize]).unwrap_or(b);
            let head = tmp_sibling(out, &format!("head{}.mp4", heads.len()));
            encode_head(src, src_probe, a, k, &head, fps, cfg)?;
            let got = super::mp4::read_samples(&head).map(|(_, s)| s.len() as u64);
            if got != Ok(k - a) {
                return Err(format!(
                    "the re-encoded head of frames {a}..{k} reads back as {got:?} frames"
                ));
            }
            heads.push((head, k - a));
            plan.push((Some(heads.len() - 1), 0, k - a));
            if k < b {
                plan.push((None, k, b));
            }
            reencoded += k - a;
        }
        let parts: Vec<super::mp4::Part> = plan
            .iter()
            .map(|&(h, from, to)| super::mp4::Part {
                file: h.map(|i| heads[i].0.as_path()).unwrap_or(src),
                from,
                to,
            })
            .collect();
        let s = super::mp4::splice(src, &parts, out)?;
        if s.entries > 1 && src_probe.codec != "av1" {
            // H.264/HEVC keep their parameter sets in the sample entry: the decoders follow the
            // switch to a second entry (ffmpeg's, PyAV's, torchcodec's frames are right), but
            // ffmpeg's parser keeps the first entry's and reports the re-encoded slices as errors,
            // which `check` would fail. AV1 repeats its sequence header in every keyframe.
            let _ = std::fs::remove_file(out);
            return Err(format!(
                "the re-encoded frames' {} parameter sets differ from the file's",
                src_probe.codec
            ));
        }
        let want: u64 = runs.iter().map(|(a, b)| b - a).sum();
        if s.frames != want {
            let _ = std::fs::remove_file(out);
            return Err(format!("the splice holds {} of {want} frames", s.frames));
        }
        Ok(SmartCut {
            frames: s.frames,
            reencoded,
            entries: s.entries,
        })
    })();
    for (h, _) in &heads {
        let _ = std::fs::remove_file(h);
    }
    Ok(r)
}

/// ffmpeg reading exactly frames `from..from + n` of `src` (presentation times `pts`): an accurate
/// input seek half a frame before frame `from` (decoding starts at the keyframe before it and drops
/// what comes before the seek point), then `-frames:v n`; `last_half` is the half frame when `from`
/// is the last frame. The caller adds the output.
fn seek_frames(src: &Path, pts: &[f64], from: u64, n: u64, last_half: f64) -> Command {
    let t0 = pts.get(from as usize).copied().unwrap_or(0.0);
    let half = pts
        .get(from as usize + 1)
        .map(|t1| (t1 - t0) / 2.0)
        .unwrap_or(last_half);
    let ss = (t0 - half).max(0.0);
    let mut cmd = tool_command(&ffmpeg_bin());
    cmd.args([
        "-hide_banner",
        "-loglevel",
        "error",
        "-ss",
        &format!("{ss:.6}"),
        "-i",
    ])
    .arg(src)
    .args(["-map", "0:v:0", "-frames:v", &n.to_string()]);
    cmd
}

/// Re-encode frames `a..k` of `src` into `out` with `cfg`, decoding from the keyframe before `a`
/// (an accurate input seek half a frame before it), not from the file's start.
fn encode_head(
    src: &Path,
    p: &Probe,
    a: u64,
    k: u64,
    out: &Path,
    fps: u32,
    cfg: &VideoConfig,
) -> Result<(), String> {
    let mut cmd = seek_frames(src, &p.pts, a, k - a, 0.5 / fps.max(1) as f64);
    cmd.args([
        "-vf",
        &format!("setpts=N/({fps}*TB)"),
        "-fps_mode",
        "passthrough",
    ])
    .args(cfg.encoder_args(None))
    .arg("-y")
    .arg(out);
    run(
        &mut cmd,
        &format!("re-encoding frames {a}..{k} of {}", src.display()),
    )
    .map(|_| ())
    .map_err(|e| e.to_string())
}

/// What ffprobe says about a video file.
#[derive(Debug, Clone, Default)]
pub struct Probe {
    pub codec: String,
    pub pix_fmt: String,
    pub width: u64,
    pub height: u64,
    /// Presentation times of every packet, sorted, in seconds.
    pub pts: Vec<f64>,
    /// Per entry of `pts`: the packet is a keyframe (a GOP starts there).
    pub key: Vec<bool>,
}

impl Probe {
    /// Number of video frames (packets).
    pub fn frames(&self) -> u64 {
        self.pts.len() as u64
    }
}

/// A video file's first stream as (codec, pix_fmt, width, height), without reading its packets: from
/// the MP4's sample entry where it says all of it (`mp4::stream_format`: AV1, H.264 in avc1), else
/// ffprobe's header read.
pub fn stream_format(path: &Path) -> Result<(String, String, u64, u64), DatasetError> {
    let ours = super::mp4::read_moov(path).ok().and_then(|(moov, _)| {
        super::mp4::video_track(&moov)
            .ok()
            .and_then(super::mp4::stream_format)
    });
    match ours {
        Some(f) => Ok(f),
        None => stream_format_ffprobe(path),
    }
}

/// `stream_format` as ffprobe reads it (0.1-0.2 s: most of it ffprobe's start).
pub fn stream_format_ffprobe(path: &Path) -> Result<(String, String, u64, u64), DatasetError> {
    let (_, st) =
        ffprobe_json(path, "stream=codec_name,pix_fmt,width,height").map_err(|detail| {
            DatasetError::Ffmpeg {
                what: format!("probing {}", path.display()),
                detail,
            }
        })?;
    let s = |k: &str| st.get(k).and_then(Value::as_str).unwrap_or("?").to_string();
    let n = |k: &str| st.get(k).and_then(Value::as_u64).unwrap_or(0);
    Ok((s("codec_name"), s("pix_fmt"), n("width"), n("height")))
}

/// ffprobe's JSON for `entries` of the first video stream: (the whole document, that stream), or
/// ffprobe's last message line.
fn ffprobe_json(path: &Path, entries: &str) -> Result<(Value, Value), String> {
    let out = tool_command(&ffprobe_bin())
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
        .arg(entries)
        .args(["-of", "json"])
        .arg(path)
        .output()
        .map_err(|e| format!("cannot run ffprobe: {e}"))?;
    if !out.status.success() {
        let msg = String::from_utf8_lossy(&out.stderr);
        return Err(msg.lines().last().unwrap_or("ffprobe failed").to_string());
    }
    let v: Value =
        serde_json::from_slice(&out.stdout).map_err(|e| format!("ffprobe output: {e}"))?;
    let st = v
        .get("streams")
        .and_then(|s| s.get(0))
        .cloned()
        .ok_or_else(|| "no video stream".to_string())?;
    Ok((v, st))
}

/// Run ffprobe on `path` (packets only, no decoding: fast): codec, pixel format, size and the pts of
/// every packet (their number is the frame count). A failure is `DatasetError::Ffmpeg` whose `detail`
/// is ffprobe's last message line.
///
/// The packets come from the file's own sample tables (`mp4`: milliseconds), the stream format from
/// the sample entry (AV1) or ffprobe's header read (0.1 s); a file those tables do not describe whole goes to ffprobe's packet
/// listing, whose message names what is wrong.
pub fn probe(path: &Path) -> Result<Probe, DatasetError> {
    probe_from(path, super::mp4::read_samples(path))
}

/// `probe` from the sample tables `mp4::read_samples(path)` gave (a caller that needs them too reads
/// them once).
pub fn probe_from(
    path: &Path,
    tables: Result<(mp4_atom::Moov, Vec<super::mp4::Sample>), String>,
) -> Result<Probe, DatasetError> {
    let from_tables = tables.ok().and_then(|(moov, samples)| {
        let (codec, pix_fmt, width, height) = super::mp4::video_track(&moov)
            .ok()
            .and_then(super::mp4::stream_format)
            .or_else(|| stream_format_ffprobe(path).ok())?;
        let mut packets: Vec<(f64, bool)> = samples.iter().map(|s| (s.pts, s.key)).collect();
        packets.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (pts, key) = packets.into_iter().unzip();
        Some(Probe {
            codec,
            pix_fmt,
            width,
            height,
            pts,
            key,
        })
    });
    match from_tables {
        Some(p) => Ok(p),
        None => probe_ffprobe(path),
    }
}

/// `probe` by ffprobe's packet listing alone (1.4 s for a 55-minute file).
pub fn probe_ffprobe(path: &Path) -> Result<Probe, DatasetError> {
    probe_detail(path).map_err(|detail| DatasetError::Ffmpeg {
        what: format!("probing {}", path.display()),
        detail,
    })
}

fn probe_detail(path: &Path) -> Result<Probe, String> {
    let (v, st) = ffprobe_json(
        path,
        "stream=codec_name,pix_fmt,width,height,time_base:packet=pts,flags",
    )?;
    let st = &st;
    let tb = st
        .get("time_base")
        .and_then(Value::as_str)
        .and_then(|s| s.split_once('/'))
        .and_then(|(a, b)| Some(a.parse::<f64>().ok()? / b.parse::<f64>().ok()?))
        .unwrap_or(0.0);
    let mut packets: Vec<(f64, bool)> = v
        .get("packets")
        .and_then(Value::as_array)
        .map(|a| {
            a.iter()
                .filter_map(|p| {
                    let pts = p.get("pts").and_then(Value::as_i64)?;
                    let key = p
                        .get("flags")
                        .and_then(Value::as_str)
                        .is_some_and(|f| f.starts_with('K'));
                    Some((pts as f64 * tb, key))
                })
                .collect()
        })
        .unwrap_or_default();
    packets.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (pts, key) = packets.into_iter().unzip();
    Ok(Probe {
        codec: st
            .get("codec_name")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string(),
        pix_fmt: st
            .get("pix_fmt")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string(),
        width: st.get("width").and_then(Value::as_u64).unwrap_or(0),
        height: st.get("height").and_then(Value::as_u64).unwrap_or(0),
        pts,
        key,
    })
}

/// Whether the ffmpeg on PATH has libaom's AV1 decoder: unknown until the first AV1 decode tries it.
/// libaom reports a damaged AV1 frame ("Corrupt frame detected") where Debian 12's dav1d decodes the
/// damage into wrong pixels without a word (and lerobot's PyAV, a newer dav1d, fails): `check`
/// decodes AV1 with it when it is there. Asking `ffmpeg -decoders` up front would cost one more
/// ffmpeg start (about a second here).
static LIBAOM: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);
const LIBAOM_UNKNOWN: u8 = 0;
const LIBAOM_YES: u8 = 1;
const LIBAOM_NO: u8 = 2;

/// Decode every frame of the first video stream of `path` (ffmpeg to the null muxer) and return how
/// many frames came out. `Err` holds ffmpeg's first complaints when anything did not decode cleanly:
/// any message at the `error` level fails the file, as the loader's decoder would fail on it (or
/// hand out wrong pixels). `codec` is the stream's codec as probed ("av1", "h264", ...).
pub fn decode_all(path: &Path, codec: &str) -> Result<u64, String> {
    use std::sync::atomic::Ordering;
    let try_libaom = codec == "av1" && LIBAOM.load(Ordering::Relaxed) != LIBAOM_NO;
    let out = run_decode(path, try_libaom)?;
    if try_libaom {
        let missing = out.1.iter().any(|l| l.contains("libaom-av1"))
            && out
                .1
                .iter()
                .any(|l| l.contains("Unknown decoder") || l.contains("not found"));
        if missing {
            LIBAOM.store(LIBAOM_NO, Ordering::Relaxed);
            return finish_decode(run_decode(path, false)?);
        }
        if LIBAOM.load(Ordering::Relaxed) == LIBAOM_UNKNOWN {
            LIBAOM.store(LIBAOM_YES, Ordering::Relaxed);
        }
    }
    finish_decode(out)
}

/// (frames decoded, error lines without ffmpeg's component addresses, exited 0).
fn run_decode(path: &Path, libaom: bool) -> Result<(u64, Vec<String>, bool), String> {
    let mut cmd = tool_command(&ffmpeg_bin());
    cmd.args(["-nostdin", "-hide_banner", "-v", "error", "-nostats"]);
    if libaom {
        cmd.args(["-c:v", "libaom-av1"]);
    }
    cmd.arg("-i")
        .arg(path)
        .args(["-map", "0:v:0", "-f", "null", "-progress", "pipe:1", "-"]);
    let out = cmd
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run ffmpeg: {e}"))?;
    let frames = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.strip_prefix("frame="))
        .filter_map(|n| n.trim().parse::<u64>().ok())
        .next_back()
        .unwrap_or(0);
    let complaints: Vec<String> = String::from_utf8_lossy(&out.stderr)
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("Last message repeated"))
        // ffmpeg prefixes its component's address ("[libaom-av1 @ 0x55…] "): not worth showing.
        .map(|l| match (l.starts_with('['), l.find("] ")) {
            (true, Some(i)) => l[i + 2..].to_string(),
            _ => l.to_string(),
        })
        .collect();
    Ok((frames, complaints, out.status.success()))
}

fn finish_decode((frames, complaints, ok): (u64, Vec<String>, bool)) -> Result<u64, String> {
    if ok && complaints.is_empty() {
        return Ok(frames);
    }
    let mut shown: Vec<String> = Vec::new();
    for c in complaints {
        if !shown.contains(&c) && shown.len() < 2 {
            shown.push(c);
        }
    }
    if shown.is_empty() {
        shown.push("ffmpeg exited with an error".into());
    }
    Err(format!("{} (after {frames} frames)", shown.join("; ")))
}

/// A decoded RGB frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
}

/// Decode PNG (or any format the `image` crate was built with) bytes to RGB8.
pub fn decode_png(source: &Path, bytes: &[u8]) -> Result<Frame, DatasetError> {
    let img = image::load_from_memory(bytes).map_err(|e| {
        DatasetError::invalid(
            source,
            format!("holds image bytes that do not decode ({e})"),
            "re-save the frame as PNG",
        )
    })?;
    let rgb = img.to_rgb8();
    Ok(Frame {
        width: rgb.width(),
        height: rgb.height(),
        rgb: rgb.into_raw(),
    })
}

/// Decode the frame shown at `t` seconds of `path` with ffmpeg (exact seek; lerobot's GOP of 2
/// keeps it cheap). The seek point sits half a frame early so rounding never skips a frame.
pub fn decode_video_frame(path: &Path, t: f64, fps: f64) -> Result<Frame, DatasetError> {
    if !path.exists() {
        return Err(DatasetError::invalid(
            path,
            "does not exist",
            "restore the video file or delete the episodes that reference it",
        ));
    }
    let half = if fps > 0.0 { 0.5 / fps } else { 0.0 };
    let seek = (t - half).max(0.0);
    let out = tool_command(&ffmpeg_bin())
        .args(["-nostdin", "-v", "error", "-ss"])
        .arg(format!("{seek:.6}"))
        .arg("-i")
        .arg(path)
        .args(["-frames:v", "1", "-f", "image2pipe", "-c:v", "png", "-"])
        .output()
        .map_err(|e| DatasetError::Decode {
            path: path.to_path_buf(),
            time: t,
            message: format!("cannot run ffmpeg: {e}"),
        })?;
    if !out.status.success() || out.stdout.is_empty() {
        let msg = String::from_utf8_lossy(&out.stderr).trim().to_string();
        return Err(DatasetError::Decode {
            path: path.to_path_buf(),
            time: t,
            message: if msg.is_empty() {
                "no frame at that time (past the end of the file?)".to_string()
            } else {
                msg.lines().last().unwrap_or_default().to_string()
            },
        });
    }
    decode_png(path, &out.stdout)
}

/// Transcode a finished file to lerobot's AV1 settings (same frames, same timestamps) into `out`.
pub fn transcode(src: &Path, out: &Path, cfg: &VideoConfig) -> Result<(), DatasetError> {
    let mut cmd = tool_command(&ffmpeg_bin());
    cmd.args(["-hide_banner", "-loglevel", "error", "-i"])
        .arg(src)
        .args(["-map", "0:v:0", "-fps_mode", "passthrough"])
        .args(cfg.encoder_args(None))
        .arg("-y")
        .arg(out);
    run(&mut cmd, &format!("transcoding {}", src.display())).map(|_| ())
}

/// Re-encode every video file of a dataset to lerobot's AV1 settings, one file at a time (each swapped in
/// atomically after its frame count is checked), then record the codec in info.json. Meant to run after
/// a session (`nice untether dataset transcode DIR`): live AV1 cannot keep up on two cores.
pub fn transcode_dataset(dir: &Path, progress: &mut dyn FnMut(f64)) -> Result<u64, DatasetError> {
    use super::meta::Info;
    let _lock = super::repair::lock(dir)?;
    let mut info = Info::load(dir)?;
    let cfg = VideoConfig::av1();
    let mut files = Vec::new();
    for key in info.features.video_keys() {
        let base = Layout::new(dir).videos_dir().join(&key);
        let Ok(chunks) = std::fs::read_dir(&base) else {
            continue;
        };
        for c in chunks.flatten() {
            if let Ok(rd) = std::fs::read_dir(c.path()) {
                files.extend(
                    rd.flatten()
                        .map(|f| f.path())
                        .filter(|p| p.extension().is_some_and(|e| e == "mp4")),
                );
            }
        }
    }
    files.sort();
    let mut done = 0u64;
    for (i, f) in files.iter().enumerate() {
        progress(i as f64 / files.len().max(1) as f64);
        let p = probe(f)?;
        let frames = p.frames();
        if VideoCodec::from_canonical(&p.codec) == Some(VideoCodec::Av1) {
            continue;
        }
        let tmp = super::commit::tmp_path(f);
        transcode(f, &tmp, &cfg)?;
        let got = probe(&tmp)?.frames();
        if got != frames {
            let _ = std::fs::remove_file(&tmp);
            return Err(DatasetError::Ffmpeg {
                what: format!("transcoding {}", f.display()),
                detail: format!("{got} frames out of {frames}"),
            });
        }
        std::fs::rename(&tmp, f).map_err(|e| DatasetError::io("rename into place", f, e))?;
        done += 1;
    }
    for key in info.features.video_keys() {
        if let Some(feat) = info.features.get_mut(&key) {
            if let Some((h, w, _)) = feat.hwc() {
                feat.info = Some(cfg.info_block(w, h, info.fps));
            }
        }
    }
    super::commit::write_atomic(&Layout::new(dir).info_json(), info.to_json().as_bytes())?;
    progress(1.0);
    Ok(done)
}

#[cfg(test)]
mod merge_tests {
    use super::merge_ranges;

    #[test]
    fn adjacent_kept_episodes_become_one_run() {
        assert_eq!(
            merge_ranges(&[(0, 10), (10, 25), (30, 40), (40, 41), (50, 50)]),
            vec![(0, 25), (30, 41)]
        );
        assert_eq!(merge_ranges(&[(5, 9), (0, 6)]), vec![(0, 9)]);
        assert!(merge_ranges(&[(3, 3)]).is_empty());
    }
}

#[cfg(test)]
mod probe_tests {
    use super::probe;

    #[test]
    fn a_probe_error_names_the_file_and_says_what_to_do() {
        // Delete's probe failures show ffprobe's last line (no multi-line dump) inside one message
        // that still names the file and the fix.
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("seg.mp4");
        std::fs::write(&p, b"not a video").unwrap();
        let e = probe(&p).unwrap_err().to_string();
        assert!(e.contains(&format!("probing {}", p.display())), "{e}");
        assert!(e.contains("apt-get install ffmpeg"), "{e}");
        assert!(!e.contains('\n'), "{e}");
    }
}

/// The pixel histogram of frames `from..to` of `src` (`width` x `height`), decoded once, streamed
/// (never all in memory), sampled like the recorder's (every 4th pixel): the statistics of a trimmed
/// episode's camera.
pub fn range_histogram(
    src: &Path,
    from: u64,
    to: u64,
    width: u64,
    height: u64,
) -> Result<super::stats::ImageHistogram, DatasetError> {
    use std::io::Read;
    let what = format!("decoding frames {from}..{to} of {}", src.display());
    let p = probe(src)?;
    if p.pts.get(from as usize).is_none() {
        return Err(DatasetError::Ffmpeg {
            what,
            detail: format!("the file has {} frames", p.frames()),
        });
    }
    let n = to.saturating_sub(from);
    let mut child = seek_frames(src, &p.pts, from, n, 0.0)
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| DatasetError::Ffmpeg {
            what: what.clone(),
            detail: e.to_string(),
        })?;
    let mut hist = super::stats::ImageHistogram::default();
    let size = (width * height * 3) as usize;
    let mut buf = vec![0u8; size];
    let mut read_err = None;
    if let Some(mut out) = child.stdout.take() {
        for _ in 0..n {
            match out.read_exact(&mut buf) {
                Ok(()) => hist.add_frame(&buf, width as usize, height as usize, 4),
                Err(e) => {
                    read_err = Some(e.to_string());
                    break;
                }
            }
        }
    }
    let done = child.wait_with_output().map_err(|e| DatasetError::Ffmpeg {
        what: what.clone(),
        detail: e.to_string(),
    })?;
    if !done.status.success() || hist.frames != n {
        let msg = String::from_utf8_lossy(&done.stderr).trim().to_string();
        return Err(DatasetError::Ffmpeg {
            what,
            detail: format!(
                "decoded {} of {n} frames{}{}",
                hist.frames,
                read_err.map(|e| format!(" ({e})")).unwrap_or_default(),
                if msg.is_empty() {
                    String::new()
                } else {
                    format!(": {msg}")
                }
            ),
        });
    }
    Ok(hist)
}
