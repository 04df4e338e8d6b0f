//! One camera's encoder while a take is recorded: a writer thread feeds raw rgb24 frames to an ffmpeg
//! subprocess (so a slow pipe never blocks the recorder or the control loop) and keeps the camera's
//! pixel histogram for the statistics. The ffmpeg arguments come from `dataset::video::VideoConfig`.
//! May not touch: the dataset files (the recorder hands the finished segment to the writer).

use super::RecorderError;
use crate::dataset::stats::{FeatureStats, ImageHistogram};
use crate::dataset::video::{ffmpeg_bin, tool_command, VideoConfig};
use crate::dataset::DatasetError;
use crate::robot::CameraFrame;
use crossbeam_channel::{bounded, Receiver, Sender};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// What a finished camera stream produced.
#[derive(Debug, Clone)]
pub struct Segment {
    pub path: PathBuf,
    pub frames: u64,
    pub stats: FeatureStats,
}

/// One camera's encoder: a writer thread feeding an ffmpeg subprocess.
pub struct CameraEncoder {
    tx: Option<Sender<Arc<CameraFrame>>>,
    thread: Option<JoinHandle<Result<Segment, RecorderError>>>,
    queued: Arc<AtomicU64>,
    child: Arc<std::sync::Mutex<Option<Child>>>,
    /// Set by the writer thread when ffmpeg stopped taking frames (it died: a full disk, a crash).
    failed: Arc<AtomicBool>,
    out: PathBuf,
}

/// Frames of this many ticks may wait per camera before the recorder waits (bounded memory).
pub const CAMERA_QUEUE: usize = 16;

impl CameraEncoder {
    /// Start ffmpeg writing `out` for `width`x`height` rgb24 frames at `fps`.
    pub fn start(
        out: &Path,
        width: u32,
        height: u32,
        fps: u32,
        cfg: &VideoConfig,
        total_lag: Arc<AtomicU64>,
    ) -> Result<CameraEncoder, RecorderError> {
        let mut cmd = tool_command(&ffmpeg_bin());
        cmd.args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
        ])
        .args(["-video_size", &format!("{width}x{height}")])
        .args(["-framerate", &fps.to_string(), "-i", "pipe:0"])
        .args(cfg.encoder_args(Some(fps)))
        .arg("-y")
        .arg(out)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
        let mut child = cmd.spawn().map_err(|e| DatasetError::Ffmpeg {
            what: "start".into(),
            detail: format!("{}: {e}", ffmpeg_bin()),
        })?;
        let stdin = child.stdin.take().ok_or_else(|| DatasetError::Ffmpeg {
            what: "start".into(),
            detail: "no stdin pipe".into(),
        })?;
        let (tx, rx) = bounded::<Arc<CameraFrame>>(CAMERA_QUEUE);
        let queued = total_lag;
        let child = Arc::new(std::sync::Mutex::new(Some(child)));
        let failed = Arc::new(AtomicBool::new(false));
        let thread = {
            let queued = queued.clone();
            let child = child.clone();
            let out = out.to_path_buf();
            let failed = failed.clone();
            std::thread::Builder::new()
                .name("untether-video".into())
                .spawn(move || writer_thread(rx, stdin, child, queued, failed, out, width, height))
                .map_err(|e| RecorderError::Session(format!("cannot start a video thread: {e}")))?
        };
        Ok(CameraEncoder {
            tx: Some(tx),
            thread: Some(thread),
            queued,
            child,
            failed,
            out: out.to_path_buf(),
        })
    }

    /// Queue one frame (waits only when `CAMERA_QUEUE` frames are already waiting).
    pub fn push(&self, frame: Arc<CameraFrame>) -> Result<(), RecorderError> {
        let tx = self
            .tx
            .as_ref()
            .ok_or_else(|| RecorderError::Session("encoder closed".into()))?;
        self.queued.fetch_add(1, Ordering::Relaxed);
        tx.send(frame)
            .map_err(|_| RecorderError::Session("the video writer thread stopped".into()))
    }

    /// ffmpeg stopped taking frames: the take cannot be saved ([`CameraEncoder::finish`] says why).
    pub fn failed(&self) -> bool {
        self.failed.load(Ordering::Relaxed)
    }

    /// Bytes of the segment ffmpeg has written so far.
    pub fn bytes_so_far(&self) -> u64 {
        std::fs::metadata(&self.out).map(|m| m.len()).unwrap_or(0)
    }

    /// Frames waiting to be encoded (the counter shared by the encoders of a recorder).
    pub fn lag(&self) -> u64 {
        self.queued.load(Ordering::Relaxed)
    }

    /// Close the stream and wait for ffmpeg to write the file.
    pub fn finish(mut self) -> Result<Segment, RecorderError> {
        self.tx.take();
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(RecorderError::Session(
                "the video writer thread panicked".into(),
            )),
            None => Err(RecorderError::Session("encoder already finished".into())),
        }
    }

    /// Drop the take: stop ffmpeg without waiting for it to finish the file.
    pub fn abort(mut self) {
        self.tx.take();
        if let Ok(mut c) = self.child.lock() {
            if let Some(ch) = c.as_mut() {
                let _ = ch.kill();
            }
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for CameraEncoder {
    fn drop(&mut self) {
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn writer_thread(
    rx: Receiver<Arc<CameraFrame>>,
    mut stdin: std::process::ChildStdin,
    child: Arc<std::sync::Mutex<Option<Child>>>,
    queued: Arc<AtomicU64>,
    failed: Arc<AtomicBool>,
    out: PathBuf,
    width: u32,
    height: u32,
) -> Result<Segment, RecorderError> {
    let mut hist = ImageHistogram::default();
    let mut frames = 0u64;
    let mut pipe_error: Option<String> = None;
    let size = (width * height * 3) as usize;
    let black = vec![0u8; size];
    for frame in rx.iter() {
        // A frame of the wrong size (camera reconfigured) is replaced by black to keep the frame count.
        let px: &[u8] = if frame.rgb.len() == size && frame.width == width {
            frame.rgb.as_slice()
        } else {
            &black
        };
        hist.add_frame(px, width as usize, height as usize, 4);
        if pipe_error.is_none() {
            if let Err(e) = stdin.write_all(px) {
                pipe_error = Some(e.to_string());
                failed.store(true, Ordering::Relaxed);
            }
        }
        frames += 1;
        queued.fetch_sub(1, Ordering::Relaxed);
    }
    drop(stdin);
    let taken = child.lock().ok().and_then(|mut c| c.take());
    let Some(ch) = taken else {
        return Err(RecorderError::Session("ffmpeg was stopped".into()));
    };
    let res = ch.wait_with_output().map_err(|e| DatasetError::Ffmpeg {
        what: "encode".into(),
        detail: e.to_string(),
    })?;
    if !res.status.success() || pipe_error.is_some() {
        let stderr = String::from_utf8_lossy(&res.stderr);
        let detail = match &pipe_error {
            Some(p) => format!("{p}; {}", stderr.trim()),
            None => stderr.trim().to_string(),
        };
        let e = DatasetError::Ffmpeg {
            what: format!("encoding {}", out.display()),
            detail,
        };
        // ffmpeg's "No space left on device", or a dead pipe on a disk with no room left: say it plainly.
        let full = e.is_disk_full()
            || fs4::available_space(out.parent().unwrap_or(&out)).is_ok_and(|b| b < 1 << 20);
        return Err(RecorderError::Dataset(if full {
            // out is DATASET/.untether/take/CAM.mp4: name the dataset's disk.
            let dataset = out.ancestors().nth(3).unwrap_or(&out).to_path_buf();
            DatasetError::DiskFull {
                path: dataset,
                detail: format!(
                    "ffmpeg could not write {}",
                    out.file_name().unwrap_or_default().to_string_lossy()
                ),
            }
        } else {
            e
        }));
    }
    Ok(Segment {
        path: out,
        frames,
        stats: hist.stats(),
    })
}
