//! Decoding a run of video frames with one long-lived ffmpeg: `FrameStream` seeks once (exact, from the
//! keyframe before the first frame: lerobot's GOP of 2 keeps that cheap), then hands out raw RGB frames
//! scaled to the size the terminal can show, one per `next_frame`, until the run ends. Review keeps one
//! per camera and reads ahead of the cursor, so stepping and playing never start a process per frame.

use super::error::DatasetError;
use super::video::{ffmpeg_bin, tool_command, Frame};
use std::io::{ErrorKind, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Stdio};
use std::sync::{Arc, Mutex};

/// `(w, h)` scaled down (never up) to fit inside `max`, aspect kept, at least 1x1.
pub fn fit_within(w: u32, h: u32, max: (u32, u32)) -> (u32, u32) {
    let (mw, mh) = (max.0.max(1), max.1.max(1));
    if w == 0 || h == 0 {
        return (mw.min(w.max(1)), mh.min(h.max(1)));
    }
    if w <= mw && h <= mh {
        return (w, h);
    }
    let s = (mw as f64 / w as f64).min(mh as f64 / h as f64);
    (
        ((w as f64 * s).round() as u32).clamp(1, mw),
        ((h as f64 * s).round() as u32).clamp(1, mh),
    )
}

/// ffmpeg's complaints, collected on a thread of their own (the first 16 kB), so that a chatty decoder
/// never fills its stderr pipe and stalls the frames.
pub(crate) fn collect_stderr(child: &mut Child) -> Arc<Mutex<String>> {
    let stderr = Arc::new(Mutex::new(String::new()));
    if let Some(mut err) = child.stderr.take() {
        let sink = stderr.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = err.read(&mut buf) {
                if n == 0 {
                    break;
                }
                if let Ok(mut s) = sink.lock() {
                    if s.len() < 16 * 1024 {
                        s.push_str(&String::from_utf8_lossy(&buf[..n]));
                    }
                }
            }
        });
    }
    stderr
}

/// One ffmpeg decoding `count` frames of a file from time `start_s`, as RGB8 frames of `size`.
pub struct FrameStream {
    child: Child,
    out: ChildStdout,
    path: PathBuf,
    start_s: f64,
    fps: f64,
    size: (u32, u32),
    /// Frames handed out so far.
    read: u64,
    count: u64,
    stderr: Arc<Mutex<String>>,
}

impl FrameStream {
    /// Start decoding `path` (frames of `source` size) at `start_s` (the first frame shown at or after
    /// it) for `count` frames at `fps`, scaled to `size` (the caller fits the source into what it can
    /// show: `fit_within`). At the source size nothing is scaled: the frames are the ones a one-shot
    /// decode gives, bit for bit.
    pub fn open(
        path: &Path,
        start_s: f64,
        fps: f64,
        count: u64,
        source: (u32, u32),
        size: (u32, u32),
    ) -> Result<FrameStream, DatasetError> {
        let fail = |message: String| DatasetError::Decode {
            path: path.to_path_buf(),
            time: start_s,
            message,
        };
        if !path.is_file() {
            return Err(DatasetError::invalid(
                path,
                "does not exist",
                "restore the video file or delete the episodes that reference it",
            ));
        }
        // Half a frame early, so that rounding of the stored timestamps never skips the first frame.
        let half = if fps > 0.0 { 0.5 / fps } else { 0.0 };
        let seek = (start_s - half).max(0.0);
        let (w, h) = (size.0.max(1), size.1.max(1));
        let mut cmd = tool_command(&ffmpeg_bin());
        cmd.args(["-nostdin", "-hide_banner", "-v", "error", "-ss"])
            .arg(format!("{seek:.6}"))
            .arg("-i")
            .arg(path)
            .args(["-map", "0:v:0", "-an", "-frames:v"])
            .arg(count.max(1).to_string());
        if (w, h) != source {
            cmd.arg("-vf").arg(format!("scale={w}:{h}:flags=area"));
        }
        let mut child = cmd
            .args([
                "-fps_mode",
                "passthrough",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
                "-",
            ])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| fail(format!("cannot run ffmpeg ({e}): install ffmpeg")))?;
        let out = child
            .stdout
            .take()
            .ok_or_else(|| fail("ffmpeg has no output pipe".into()))?;
        let stderr = collect_stderr(&mut child);
        Ok(FrameStream {
            child,
            out,
            path: path.to_path_buf(),
            start_s,
            fps,
            size: (w, h),
            read: 0,
            count,
            stderr,
        })
    }

    /// Frames handed out so far (the next frame is the run's frame `position()`).
    pub fn position(&self) -> u64 {
        self.read
    }

    /// Whether the run has frames left.
    pub fn has_more(&self) -> bool {
        self.read < self.count
    }

    pub fn size(&self) -> (u32, u32) {
        self.size
    }

    /// The next frame, or `None` after the run's `count` frames. A file that ends early is an error
    /// that names it, the time and what ffmpeg said.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, DatasetError> {
        if !self.has_more() {
            return Ok(None);
        }
        let (w, h) = self.size;
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        match self.out.read_exact(&mut rgb) {
            Ok(()) => {
                self.read += 1;
                Ok(Some(Frame {
                    width: w,
                    height: h,
                    rgb,
                }))
            }
            Err(e) => {
                let at = self.start_s + self.read as f64 / self.fps.max(1.0);
                let _ = self.child.wait();
                let said = self
                    .stderr
                    .lock()
                    .map(|s| s.trim().lines().last().unwrap_or_default().to_string())
                    .unwrap_or_default();
                self.count = self.read;
                Err(DatasetError::Decode {
                    path: self.path.clone(),
                    time: at,
                    message: if !said.is_empty() {
                        said
                    } else if e.kind() == ErrorKind::UnexpectedEof {
                        "the file ends before this frame (truncated, or the episodes metadata points \
                         past its end): run `untether dataset check`"
                            .into()
                    } else {
                        format!("reading ffmpeg's output: {e}")
                    },
                })
            }
        }
    }
}

impl Drop for FrameStream {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fitting_keeps_the_aspect_and_never_upscales() {
        assert_eq!(fit_within(640, 480, (120, 80)), (107, 80));
        assert_eq!(fit_within(640, 480, (1000, 1000)), (640, 480));
        assert_eq!(fit_within(64, 48, (32, 100)), (32, 24));
        assert_eq!(fit_within(0, 0, (10, 10)), (1, 1));
    }

    #[test]
    fn a_missing_file_is_named() {
        let e = FrameStream::open(
            Path::new("/nonexistent/x.mp4"),
            0.0,
            30.0,
            5,
            (8, 8),
            (8, 8),
        )
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
        assert!(e.contains("/nonexistent/x.mp4"), "{e}");
    }
}
