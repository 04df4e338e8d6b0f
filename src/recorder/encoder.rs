//! One camera's encoder while a take is recorded: a writer thread feeds raw rgb24 frames to an ffmpeg
//! subprocess (so a slow pipe never blocks the recorder or the control loop) and keeps the camera's
//! pixel histogram for the statistics. The ffmpeg arguments come from `dataset::video::VideoConfig`.
//! An encoder can be started before its take (warm, `CameraEncoder::start` into `.untether/warm/`):
//! ffmpeg writes to the file it was handed as its stdout (`/proc/self/fd/1`), so the file can be
//! renamed into the take's folder when the take starts (`move_to`) while ffmpeg keeps writing it.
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
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::Instant;

/// What a finished camera stream produced.
#[derive(Debug, Clone)]
pub struct Segment {
    pub path: PathBuf,
    pub frames: u64,
    pub stats: FeatureStats,
}

/// What an encoder was started for: a take whose camera size or video settings differ needs another.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EncoderSpec {
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    /// ffmpeg's encoder arguments (`VideoConfig::encoder_args`).
    pub args: Vec<String>,
}

impl EncoderSpec {
    pub fn new(width: u32, height: u32, fps: u32, cfg: &VideoConfig) -> EncoderSpec {
        EncoderSpec {
            width,
            height,
            fps,
            args: cfg.encoder_args(Some(fps)),
        }
    }
}

/// One camera's encoder: a writer thread feeding an ffmpeg subprocess.
pub struct CameraEncoder {
    tx: Option<Sender<Arc<CameraFrame>>>,
    thread: Option<JoinHandle<Result<Segment, RecorderError>>>,
    queued: Arc<AtomicU64>,
    child: Arc<Mutex<Option<Child>>>,
    /// Set by the writer thread when ffmpeg stopped taking frames (it died: a full disk, a crash).
    failed: Arc<AtomicBool>,
    /// The file ffmpeg writes (it moves from the warm folder into the take's at the take's start).
    out: Arc<Mutex<PathBuf>>,
    spec: EncoderSpec,
    /// When ffmpeg took the first frame whole (the pipe wrote it): the start cost a take sees.
    first_accepted: Arc<OnceLock<Instant>>,
}

/// Frames of this many ticks may wait per camera before the recorder waits (bounded memory).
pub const CAMERA_QUEUE: usize = 16;

impl CameraEncoder {
    /// Start ffmpeg writing `out` (created now) for `spec`'s rgb24 frames. ffmpeg writes the file
    /// through its stdout's inode, not its name: `out` may be renamed before or while it writes.
    pub fn start(
        out: &Path,
        spec: &EncoderSpec,
        total_lag: Arc<AtomicU64>,
    ) -> Result<CameraEncoder, RecorderError> {
        let (width, height, fps) = (spec.width, spec.height, spec.fps);
        let file = std::fs::File::create(out).map_err(|e| DatasetError::io("create", out, e))?;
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
        .args(&spec.args)
        // A seekable file (the MP4 muxer seeks back at the end), opened by ffmpeg only once the
        // first frame came: the magic link reaches the same inode wherever `out` was renamed to.
        .args(["-y", "/proc/self/fd/1"])
        .stdin(Stdio::piped())
        .stdout(Stdio::from(file))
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
        let child = Arc::new(Mutex::new(Some(child)));
        let failed = Arc::new(AtomicBool::new(false));
        let out = Arc::new(Mutex::new(out.to_path_buf()));
        let first_accepted = Arc::new(OnceLock::new());
        let thread = {
            let w = Writer {
                queued: queued.clone(),
                child: child.clone(),
                failed: failed.clone(),
                out: out.clone(),
                first_accepted: first_accepted.clone(),
                width,
                height,
            };
            std::thread::Builder::new()
                .name("untether-video".into())
                .spawn(move || w.run(rx, stdin))
                .map_err(|e| RecorderError::Session(format!("cannot start a video thread: {e}")))?
        };
        Ok(CameraEncoder {
            tx: Some(tx),
            thread: Some(thread),
            queued,
            child,
            failed,
            out,
            spec: spec.clone(),
            first_accepted,
        })
    }

    /// What it was started for.
    pub fn spec(&self) -> &EncoderSpec {
        &self.spec
    }

    /// `Err(why)` when ffmpeg is no longer running (it crashed or was killed while it waited).
    pub fn alive(&self) -> Result<(), String> {
        let mut c = self.child.lock().map_err(|_| "its lock was poisoned")?;
        match c.as_mut().map(|ch| ch.try_wait()) {
            Some(Ok(None)) => Ok(()),
            Some(Ok(Some(status))) => Err(format!("ffmpeg had exited ({status})")),
            Some(Err(e)) => Err(format!("ffmpeg cannot be asked: {e}")),
            None => Err("ffmpeg was stopped".into()),
        }
    }

    /// Rename the file ffmpeg writes to `to` (same filesystem; ffmpeg writes on through its inode).
    pub fn move_to(&self, to: &Path) -> Result<(), DatasetError> {
        let mut out = self
            .out
            .lock()
            .map_err(|_| DatasetError::io("rename", to, std::io::Error::other("lock poisoned")))?;
        std::fs::rename(&*out, to).map_err(|e| DatasetError::io("rename", &out, e))?;
        *out = to.to_path_buf();
        Ok(())
    }

    /// The file ffmpeg writes.
    pub fn path(&self) -> PathBuf {
        self.out.lock().map(|p| p.clone()).unwrap_or_default()
    }

    /// When ffmpeg took the first frame whole, if it did yet.
    pub fn first_accepted(&self) -> Option<Instant> {
        self.first_accepted.get().copied()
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
        std::fs::metadata(self.path()).map(|m| m.len()).unwrap_or(0)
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

    /// Drop the take (or a warm encoder no take used): stop ffmpeg without waiting for it to finish
    /// the file, and reap it.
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
        if let Ok(mut c) = self.child.lock() {
            if let Some(mut ch) = c.take() {
                let _ = ch.wait();
            }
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

/// The writer thread's share of an encoder.
struct Writer {
    queued: Arc<AtomicU64>,
    child: Arc<Mutex<Option<Child>>>,
    failed: Arc<AtomicBool>,
    out: Arc<Mutex<PathBuf>>,
    first_accepted: Arc<OnceLock<Instant>>,
    width: u32,
    height: u32,
}

impl Writer {
    fn run(
        self,
        rx: Receiver<Arc<CameraFrame>>,
        mut stdin: std::process::ChildStdin,
    ) -> Result<Segment, RecorderError> {
        let Writer {
            queued,
            child,
            failed,
            out,
            first_accepted,
            width,
            height,
        } = self;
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
                match stdin.write_all(px) {
                    Ok(()) => {
                        let _ = first_accepted.set(Instant::now());
                    }
                    Err(e) => {
                        pipe_error = Some(e.to_string());
                        failed.store(true, Ordering::Relaxed);
                    }
                }
            }
            frames += 1;
            queued.fetch_sub(1, Ordering::Relaxed);
        }
        drop(stdin);
        let out = out.lock().map(|p| p.clone()).unwrap_or_default();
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
}
