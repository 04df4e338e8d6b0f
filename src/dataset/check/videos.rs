//! video rules: files exist, frame counts and offsets, constant pts, codec, pixel format, size.

use super::episodes::Episodes;
use super::InfoDoc;
use super::Report;
use crate::dataset::error::DatasetError;
use crate::dataset::layout::{format_template, INFO, VIDEO_PATH};
use crate::dataset::meta::EpisodeMeta;
use crate::dataset::{mp4, video};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// Every video file the episodes reference (that exists), probed two at a time: check runs this
/// beside the data rules, so ffprobe's packet listing of long files overlaps the parquet decoding.
pub(super) fn video_files(root: &Path, info: &InfoDoc, eps: &Episodes) -> Vec<std::path::PathBuf> {
    let template = info.video_path.clone().unwrap_or_else(|| VIDEO_PATH.into());
    let mut files = std::collections::BTreeSet::new();
    for feat in info.videos() {
        for m in &eps.meta {
            if let Some(v) = m.video(&feat.key) {
                let p = root.join(format_template(&template, &feat.key, v.chunk, v.file));
                if p.exists() {
                    files.insert(p);
                }
            }
        }
    }
    files.into_iter().collect()
}

/// What check learnt of one video file: ffprobe's verdict (the error as its last message line), the
/// sample table's complaint when it points past the end of the file (a truncated file), and with
/// `decode` the full decode's frame count or ffmpeg's complaint.
#[derive(Debug, Clone)]
pub(super) struct Scan {
    probe: Result<video::Probe, String>,
    truncated: Option<String>,
    decoded: Option<Result<u64, String>>,
}

pub(super) type Scans = std::collections::HashMap<std::path::PathBuf, Scan>;

fn scan(path: &Path, decode: bool) -> Scan {
    let tables = mp4::read_samples(path);
    // `probe` falls back to ffprobe's packet list when the sample table does not add up; a table
    // whose last frames lie past the end of the file is a truncated file whatever ffprobe says.
    let truncated = match &tables {
        Err(e) if e.contains("past the end of the file") => Some(e.clone()),
        _ => None,
    };
    let probe = video::probe_from(path, tables).map_err(|e| match e {
        DatasetError::Ffmpeg { detail, .. } => detail,
        other => other.to_string(),
    });
    let decoded = match (&probe, decode) {
        (Ok(p), true) => Some(video::decode_all(path, &p.codec)),
        _ => None,
    };
    Scan {
        probe,
        truncated,
        decoded,
    }
}

/// Scan every file, two at a time: check runs this beside the data rules, so ffprobe's packet listing
/// and the decodes overlap the parquet decoding.
pub(super) fn scan_all(files: &[std::path::PathBuf], decode: bool) -> Scans {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let next = AtomicUsize::new(0);
    let out = std::sync::Mutex::new(Scans::new());
    std::thread::scope(|sc| {
        for _ in 0..2.min(files.len()) {
            sc.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(f) = files.get(i) else { break };
                let r = scan(f, decode);
                out.lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .insert(f.clone(), r);
            });
        }
    });
    out.into_inner().unwrap_or_else(|p| p.into_inner())
}

pub(super) fn check_videos(
    rep: &mut Report,
    root: &Path,
    info: &InfoDoc,
    eps: &Episodes,
    scans: &Scans,
    decode: bool,
) {
    let fps = info.fps().max(1.0);
    let template = info.video_path.clone().unwrap_or_else(|| VIDEO_PATH.into());
    for feat in info.videos() {
        let mut by_file: BTreeMap<(u64, u64), Vec<&EpisodeMeta>> = BTreeMap::new();
        for m in &eps.meta {
            if let Some(v) = m.video(&feat.key) {
                by_file.entry((v.chunk, v.file)).or_default().push(m);
            }
        }
        for ((c, fi), mut list) in by_file {
            let file = format_template(&template, &feat.key, c, fi);
            let path = root.join(&file);
            if !path.exists() {
                rep.err(
                    "video-missing",
                    file,
                    format!("does not exist but {} episode(s) reference it", list.len()),
                    "restore the video or delete the episodes that use it",
                );
                continue;
            }
            list.sort_by(|a, b| {
                let fa = a.video(&feat.key).map(|v| v.from_timestamp).unwrap_or(0.0);
                let fb = b.video(&feat.key).map(|v| v.from_timestamp).unwrap_or(0.0);
                fa.total_cmp(&fb)
            });
            let mut end = 0i64;
            for m in &list {
                let Some(v) = m.video(&feat.key) else {
                    continue;
                };
                let start = (v.from_timestamp * fps).round() as i64;
                if !((v.from_timestamp * fps - start as f64).abs() <= 0.01) {
                    rep.err(
                        "video-offsets",
                        file.clone(),
                        format!(
                            "episode {}: from_timestamp {} is not a multiple of 1/fps",
                            m.episode_i64(),
                            v.from_timestamp
                        ),
                        "from_timestamp must be (frames before the episode in this file) / fps",
                    );
                }
                let span = v.to_timestamp - v.from_timestamp;
                if !((span - m.length as f64 / fps).abs() <= 0.5 / fps) {
                    rep.err(
                        "video-offsets",
                        file.clone(),
                        format!(
                            "episode {}: to_timestamp - from_timestamp = {span:.4} s but length/fps = {:.4} s",
                            m.episode_i64(),
                            m.length as f64 / fps
                        ),
                        "set to_timestamp = from_timestamp + length / fps",
                    );
                }
                if start < end {
                    rep.err(
                        "video-offsets",
                        file.clone(),
                        format!(
                            "episode {} overlaps the previous episode's frames",
                            m.episode_i64()
                        ),
                        "episodes in a video file must not share frames",
                    );
                }
                end = end.max(start + m.length as i64);
            }
            let scanned = match scans.get(&path) {
                Some(r) => r.clone(),
                None => scan(&path, decode),
            };
            if let Some(t) = &scanned.truncated {
                rep.err(
                    "video-truncated",
                    file.clone(),
                    format!("is truncated: {t}"),
                    "restore the video file from a backup (its last frames are missing)",
                );
            }
            match &scanned.decoded {
                Some(Err(e)) => rep.err(
                    "video-decode",
                    file.clone(),
                    format!("does not decode cleanly: {e}"),
                    "restore the video file from a backup or re-encode it from the source frames",
                ),
                Some(Ok(n)) if (*n as i64) < end => rep.err(
                    "video-decode",
                    file.clone(),
                    format!("decodes to {n} frames but the episodes reference {end}"),
                    "restore the video file from a backup or re-encode it from the source frames",
                ),
                _ => {}
            }
            let probe = match scanned.probe {
                Ok(p) => p,
                Err(e) => {
                    rep.err(
                        "video-unreadable",
                        file,
                        format!("ffprobe cannot read it ({e})"),
                        "restore the video file (truncated or corrupt)",
                    );
                    continue;
                }
            };
            if (probe.pts.len() as i64) < end {
                rep.err(
                    "video-frames",
                    file.clone(),
                    format!(
                        "has {} frames but the episodes reference {end}",
                        probe.pts.len()
                    ),
                    "re-encode the video with every frame, or fix from/to_timestamp",
                );
            } else if probe.pts.len() as i64 > end {
                rep.warn(
                    "video-frames",
                    file.clone(),
                    format!(
                        "has {} frames, {} more than referenced",
                        probe.pts.len(),
                        probe.pts.len() as i64 - end
                    ),
                    "harmless, but lerobot writes exactly the referenced frames",
                );
            }
            let step = 1.0 / fps;
            if let Some(w) = probe
                .pts
                .windows(2)
                .find(|w| !((w[1] - w[0] - step).abs() <= 1e-4))
            {
                rep.err(
                    "video-pts",
                    file.clone(),
                    format!(
                        "frame times jump from {:.4} to {:.4} s (want steps of 1/fps = {step:.4})",
                        w[0], w[1]
                    ),
                    "encode at constant frame rate with pts k/fps",
                );
            }
            if let Some(first) = probe.pts.first() {
                if first.abs() > 1e-4 {
                    rep.err(
                        "video-pts",
                        file.clone(),
                        format!("first frame at {first:.4} s, not 0"),
                        "encode with pts starting at 0",
                    );
                }
            }
            let declared = feat
                .info
                .as_ref()
                .and_then(|v| v.get("video.codec"))
                .and_then(Value::as_str);
            if let Some(d) = declared {
                if d != probe.codec {
                    // The loader decodes the file's own codec whatever the label says.
                    rep.warn(
                        "video-codec",
                        INFO,
                        format!(
                            "'{}' declares video.codec {d:?} but {file} is {:?} (it loads correctly)",
                            feat.key, probe.codec
                        ),
                        format!("set video.codec to the canonical name {:?}", probe.codec),
                    );
                }
            }
            if probe.pix_fmt != "yuv420p" {
                rep.warn(
                    "video-pix-fmt",
                    file.clone(),
                    format!("pixel format {}, lerobot writes yuv420p", probe.pix_fmt),
                    "re-encode with -pix_fmt yuv420p",
                );
            }
            if let Some((h, w)) = feat.frame_size() {
                if probe.width as usize != w || probe.height as usize != h {
                    rep.err(
                        "video-size",
                        file.clone(),
                        format!(
                            "is {}x{} but info.json says {w}x{h}",
                            probe.width, probe.height
                        ),
                        "fix the feature's shape in info.json",
                    );
                }
            }
        }
    }
}
