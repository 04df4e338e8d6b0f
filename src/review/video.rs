//! The camera frames of `untether review`: one worker thread per camera, each with one long-lived
//! decoder (`dataset::stream::FrameStream`) positioned at the cursor, reading ahead of it into a cache
//! bounded in bytes, so that stepping and playing are cache hits and a decoder is restarted only on a
//! jump. The UI thread only sends the cursor (`Want`) and receives `Msg::FrameDecoded`; nothing here
//! ever blocks it. Frames are decoded at the size the camera panel shows (`set_size`), never larger
//! than the source.
//!
//! The decoder of an MP4 file is a warm `dataset::live::LiveDecoder` that stays with the worker from
//! episode to episode and jump to jump (fed the file's packets: a jump costs a few frames of decoding,
//! not an ffmpeg start); a file it cannot take, or one where it failed once, is decoded by
//! `FrameStream` runs (an ffmpeg per run) instead.

use super::app::{Effect, Msg, ReviewApp};
use crate::dataset::live::LiveDecoder;
use crate::dataset::meta::EpisodeMeta;
use crate::dataset::read::Dataset;
use crate::dataset::stream::{fit_within, FrameStream};
use crate::dataset::video::Frame;
use crossbeam_channel::{unbounded, Receiver, Select, Sender, TryRecvError};
use std::collections::{HashMap, HashSet, VecDeque};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

/// Decoded frames kept per camera (bytes): ≈ 2 min of 107x80 frames at 50 fps, 5 s of 640x480.
pub const CACHE_BYTES: usize = 96 << 20;
/// Frames read ahead of the cursor: this many seconds of playback at the current speed…
const AHEAD_S: f64 = 2.0;
/// …but at least this many frames (stepping forward frame by frame).
const AHEAD_MIN: usize = 24;
/// A wanted frame at most this many frames past the decoder's position is reached by reading on;
/// farther away the decoder restarts at the frame (a restart costs about as much as this many frames).
const REUSE: usize = 48;
/// Stepping back into frames not cached restarts the decoder this many frames before the wanted one,
/// so that the next steps back are cache hits.
const BACK: usize = 12;

/// How long the first frame waits for its panel's size.
const FIRST_SIZE_WAIT: Duration = Duration::from_millis(150);

/// What the cursor shows: the frame of the episode, and how fast it moves.
#[derive(Debug, Clone, PartialEq)]
pub struct Want {
    pub episode: EpisodeMeta,
    pub frame: usize,
    pub playing: bool,
    /// Playback speed (1.0 = the dataset's fps).
    pub speed: f64,
}

enum Job {
    Reopen(Arc<Dataset>),
    Want(Want),
    /// The largest size (pixels) the panel shows this camera at.
    Size((u32, u32)),
}

/// The running workers, one per camera key.
pub struct VideoService {
    workers: HashMap<String, Sender<Job>>,
    /// The size each camera is decoded at (the panel's, as last drawn).
    sizes: HashMap<String, (u32, u32)>,
}

/// How long the UI loop may sleep: until the next frame is due while playing, else the spinner's
/// pace (33 ms).
pub fn wait_for(app: &ReviewApp) -> Duration {
    app.until_next_frame()
        .map(|s| Duration::from_secs_f64(s.clamp(0.001, 0.033)))
        .unwrap_or(Duration::from_millis(33))
}

/// One camera's answer for a frame: its key and the frame or why not.
pub type Answer = (String, Result<Arc<Frame>, String>);

/// Wait until `n` cameras have answered for `frame` of `episode`, at most `timeout`; other messages are
/// dropped. For callers that drive the service without the review loop (the bench, the tests).
pub fn await_frames(
    rx: &Receiver<Msg>,
    episode: u64,
    frame: usize,
    n: usize,
    timeout: Duration,
) -> Result<Vec<Answer>, String> {
    let deadline = std::time::Instant::now() + timeout;
    let mut got = Vec::new();
    while got.len() < n {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        match rx.recv_timeout(left) {
            Ok(Msg::FrameDecoded {
                episode_index,
                camera,
                frame: f,
                result,
            }) if episode_index == episode && f == frame => got.push((camera, result)),
            Ok(_) => {}
            Err(_) => {
                return Err(format!(
                    "{} of {n} cameras answered for frame {frame} of episode {episode} within {timeout:?}",
                    got.len()
                ))
            }
        }
    }
    Ok(got)
}

impl VideoService {
    /// Start one worker per camera of `ds`; frames go to `tx` as `Msg::FrameDecoded`.
    pub fn start(ds: Arc<Dataset>, cameras: &[String], tx: Sender<Msg>) -> VideoService {
        let mut workers = HashMap::new();
        for cam in cameras {
            let (jtx, jrx) = unbounded();
            let mut w = Worker::new(ds.clone(), cam.clone(), tx.clone());
            std::thread::Builder::new()
                .name(format!("video {cam}"))
                .spawn(move || w.run(jrx))
                .ok();
            workers.insert(cam.clone(), jtx);
        }
        VideoService {
            workers,
            sizes: HashMap::new(),
        }
    }

    /// Carry out the app's `Effect::DecodeFrame` (other effects are ignored).
    pub fn run_effect(&self, fx: &Effect) {
        if let Effect::DecodeFrame {
            episode,
            cameras,
            frame,
            playing,
            speed,
        } = fx
        {
            let want = Want {
                episode: episode.clone(),
                frame: *frame,
                playing: *playing,
                speed: *speed,
            };
            self.want(cameras, &want);
        }
    }

    /// After each draw: decode each camera at the size its panel was drawn at; when one changed (the
    /// layout or the terminal did), ask again for the frame the app shows.
    pub fn panels_drawn(&mut self, app: &ReviewApp, panels: &[(String, (u32, u32))]) {
        let mut changed = false;
        for (cam, px) in panels {
            if self.sizes.get(cam) != Some(px) {
                self.sizes.insert(cam.clone(), *px);
                self.set_size(cam, *px);
                changed = true;
            }
        }
        if changed {
            if let Some(fx) = app.frame_effect() {
                self.run_effect(&fx);
            }
        }
    }

    /// Show `want` on these cameras (the others stop reading ahead).
    pub fn want(&self, cameras: &[String], want: &Want) {
        for c in cameras {
            if let Some(w) = self.workers.get(c) {
                let _ = w.send(Job::Want(want.clone()));
            }
        }
    }

    pub fn reopen(&self, ds: Arc<Dataset>) {
        for w in self.workers.values() {
            let _ = w.send(Job::Reopen(ds.clone()));
        }
    }

    /// Decode `camera` at most at `px` (width, height) from now on.
    pub fn set_size(&self, camera: &str, px: (u32, u32)) {
        if let Some(w) = self.workers.get(camera) {
            let _ = w.send(Job::Size(px));
        }
    }
}

/// Frames by (episode, frame), oldest evicted first once over `CACHE_BYTES`.
struct Cache {
    map: HashMap<(u64, usize), Arc<Frame>>,
    order: VecDeque<(u64, usize)>,
    bytes: usize,
}

impl Cache {
    fn new() -> Cache {
        Cache {
            map: HashMap::new(),
            order: VecDeque::new(),
            bytes: 0,
        }
    }
    fn get(&self, k: (u64, usize)) -> Option<Arc<Frame>> {
        self.map.get(&k).cloned()
    }
    fn contains(&self, k: (u64, usize)) -> bool {
        self.map.contains_key(&k)
    }
    fn put(&mut self, k: (u64, usize), f: Arc<Frame>) {
        let n = f.rgb.len();
        if let Some(old) = self.map.insert(k, f) {
            self.bytes -= old.rgb.len();
        } else {
            self.order.push_back(k);
        }
        self.bytes += n;
        while self.bytes > CACHE_BYTES {
            let Some(old) = self.order.pop_front() else {
                break;
            };
            if let Some(f) = self.map.remove(&old) {
                self.bytes -= f.rgb.len();
            }
        }
    }
    fn clear(&mut self) {
        self.map.clear();
        self.order.clear();
        self.bytes = 0;
    }
    /// How many frames fit in the cache at `frame_bytes` each.
    fn capacity(frame_bytes: usize) -> usize {
        CACHE_BYTES / frame_bytes.max(1)
    }
}

/// Whether MP4 files get a warm decoder: `$UNTETHER_VIDEO_DECODER` = `warm` (the default) or `run` (an
/// ffmpeg per run of frames, as before the warm decoder; for comparing and as a way out).
fn warm_decoders() -> bool {
    std::env::var("UNTETHER_VIDEO_DECODER").map_or(true, |v| v != "run")
}

/// A decoder positioned on a run of an episode's frames.
enum Source {
    Run(FrameStream),
    Live(Box<LiveDecoder>),
}

impl Source {
    fn position(&self) -> u64 {
        match self {
            Source::Run(s) => s.position(),
            Source::Live(s) => s.position(),
        }
    }
    fn has_more(&self) -> bool {
        match self {
            Source::Run(s) => s.has_more(),
            Source::Live(s) => s.has_more(),
        }
    }
}

/// What a unit of work came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Progress {
    Done,
    /// The warm decoder has not decoded the frame yet.
    Waiting,
}

/// One unit of work, chosen by `Worker::next_work` between messages.
enum Work {
    /// The wanted frame is cached: send it.
    Send,
    /// Read the decoder's next frame.
    Decode,
    /// (Re)start the decoder at this frame of the wanted episode.
    Open(usize),
    /// An image (PNG) feature: load this frame.
    Image(usize),
    /// The wanted frame is past the episode's end.
    Beyond,
}

struct Worker {
    ds: Arc<Dataset>,
    camera: String,
    tx: Sender<Msg>,
    max_px: (u32, u32),
    /// A panel size arrived (before it, a decoder would start at a guessed size and again at the
    /// real one).
    sized: bool,
    cache: Cache,
    /// The decoder: (episode, its first frame, the stream).
    stream: Option<(u64, usize, Source)>,
    /// The warm decoder while no run uses it (kept for the next run in its file).
    spare: Option<Box<LiveDecoder>>,
    /// Files the warm decoder failed on: decoded by `FrameStream` runs from then on.
    no_live: HashSet<PathBuf>,
    want: Option<Want>,
    /// The wanted frame was sent (or its error).
    served: bool,
    /// Reading ahead failed at this frame: not retried until the cursor moves.
    stuck: Option<(u64, usize)>,
}

impl Worker {
    fn new(ds: Arc<Dataset>, camera: String, tx: Sender<Msg>) -> Worker {
        Worker {
            ds,
            camera,
            tx,
            max_px: (160, 120),
            sized: false,
            cache: Cache::new(),
            stream: None,
            spare: None,
            no_live: HashSet::new(),
            want: None,
            served: true,
            stuck: None,
        }
    }

    /// The run ends; a warm decoder waits for the next one.
    fn end_stream(&mut self) {
        if let Some((_, _, Source::Live(d))) = self.stream.take() {
            self.spare = Some(d);
        }
    }

    fn run(&mut self, jobs: Receiver<Job>) {
        loop {
            if self.next_work().is_none() {
                match jobs.recv() {
                    Ok(j) => self.apply(j),
                    Err(_) => return,
                }
            }
            loop {
                match jobs.try_recv() {
                    Ok(j) => self.apply(j),
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => return,
                }
            }
            if let Some(w) = self.next_work() {
                if matches!(w, Work::Open(_)) && !self.sized {
                    // The first frame is asked for before its panel is drawn; the panel's size
                    // follows within a frame. Starting the decoder at a guess would start it twice.
                    self.sized = true;
                    if let Ok(j) = jobs.recv_timeout(FIRST_SIZE_WAIT) {
                        self.apply(j);
                    }
                    continue;
                }
                if self.work(w) == Progress::Waiting {
                    // The warm decoder has no frame yet: wait for one or for a new job, whichever
                    // comes first (a step never waits behind a frame being decoded ahead).
                    if let Some((_, _, Source::Live(d))) = &self.stream {
                        let mut sel = Select::new();
                        sel.recv(&jobs);
                        sel.recv(d.signal());
                        sel.ready();
                    }
                }
            }
        }
    }

    fn apply(&mut self, job: Job) {
        match job {
            Job::Reopen(ds) => {
                self.ds = ds;
                self.cache.clear();
                self.stream = None;
                self.spare = None;
                self.no_live.clear();
                self.want = None;
                self.served = true;
            }
            Job::Size(px) => {
                self.sized = true;
                if px != self.max_px && px.0 > 0 && px.1 > 0 {
                    self.max_px = px;
                    self.cache.clear();
                    self.stream = None;
                    self.spare = None;
                    self.served = false;
                    self.stuck = None;
                }
            }
            Job::Want(w) => {
                let same = self.want.as_ref().is_some_and(|o| {
                    o.episode.episode_index == w.episode.episode_index && o.frame == w.frame
                });
                if !same {
                    self.served = false;
                    self.stuck = None;
                }
                if self
                    .want
                    .as_ref()
                    .is_some_and(|o| o.episode.episode_index != w.episode.episode_index)
                {
                    self.end_stream();
                }
                self.want = Some(w);
            }
        }
    }

    /// The frame the decoder reads next, if it decodes the wanted episode.
    fn stream_next(&self, ep: u64) -> Option<usize> {
        match &self.stream {
            Some((e, first, s)) if *e == ep && s.has_more() => Some(first + s.position() as usize),
            _ => None,
        }
    }

    fn is_image(&self) -> bool {
        self.ds
            .info
            .feature(&self.camera)
            .is_some_and(|f| matches!(f.kind(), crate::dataset::meta::FeatureKind::Image))
    }

    fn next_work(&self) -> Option<Work> {
        let w = self.want.as_ref()?;
        let ep = w.episode.episode_index;
        let len = w.episode.length as usize;
        if w.frame >= len {
            return (!self.served).then_some(Work::Beyond);
        }
        if !self.served {
            if self.cache.contains((ep, w.frame)) {
                return Some(Work::Send);
            }
            if self.is_image() {
                return Some(Work::Image(w.frame));
            }
            return Some(match self.stream_next(ep) {
                Some(n) if n <= w.frame && w.frame - n <= REUSE => Work::Decode,
                _ => Work::Open(w.frame),
            });
        }
        // Read ahead of the cursor, as far as playback at this speed needs and the cache holds.
        let frame_bytes = (self.max_px.0 * self.max_px.1 * 3) as usize;
        let ahead = ((AHEAD_S * self.ds.fps() * w.speed.max(0.25)) as usize)
            .max(AHEAD_MIN)
            .min(Cache::capacity(frame_bytes) / 2);
        let end = (w.frame + 1 + ahead).min(len);
        if self.stuck.is_some() {
            return None;
        }
        let missing = (w.frame + 1..end).find(|&f| !self.cache.contains((ep, f)))?;
        if self.is_image() {
            return Some(Work::Image(missing));
        }
        match self.stream_next(ep) {
            Some(n) if n <= missing && missing - n <= REUSE => Some(Work::Decode),
            _ => Some(Work::Open(missing)),
        }
    }

    fn work(&mut self, work: Work) -> Progress {
        let Some(want) = self.want.clone() else {
            return Progress::Done;
        };
        let ep = want.episode.episode_index;
        match work {
            Work::Beyond => self.send(
                &want,
                Err(format!(
                    "frame {} is past the end of episode {ep} ({} frames)",
                    want.frame, want.episode.length
                )),
            ),
            Work::Send => {
                if let Some(f) = self.cache.get((ep, want.frame)) {
                    self.send(&want, Ok(f));
                }
            }
            Work::Image(frame) => match self.ds.load_frame(&want.episode, &self.camera, frame) {
                Ok(f) => {
                    let f = Arc::new(scale_to(&f, self.max_px));
                    self.cache.put((ep, frame), f.clone());
                    if frame == want.frame {
                        self.send(&want, Ok(f));
                    }
                }
                Err(e) => self.fail(&want, frame, e.to_string()),
            },
            Work::Open(frame) => {
                let start = match (&self.stream, self.served) {
                    // Stepping back into frames not cached: start a little earlier.
                    (Some((e, first, s)), false)
                        if *e == ep && frame < first + s.position() as usize =>
                    {
                        frame.saturating_sub(BACK)
                    }
                    _ => frame,
                };
                self.end_stream();
                match self.open(&want.episode, start) {
                    Ok(s) => self.stream = Some((ep, start, s)),
                    Err(e) => self.fail(&want, frame, e),
                }
            }
            Work::Decode => {
                let Some((_, first, s)) = self.stream.as_mut() else {
                    return Progress::Done;
                };
                let at = *first + s.position() as usize;
                let next = match s {
                    Source::Run(s) => s.next_frame(),
                    Source::Live(d) => match d.try_next_frame() {
                        Ok(Some(f)) => Ok(f),
                        Ok(None) => return Progress::Waiting,
                        Err(e) => Err(e),
                    },
                };
                match next {
                    Ok(Some(f)) => {
                        let f = Arc::new(f);
                        self.cache.put((ep, at), f.clone());
                        if at == want.frame && !self.served {
                            self.send(&want, Ok(f));
                        }
                    }
                    Ok(None) => self.end_stream(),
                    Err(e) => {
                        // A warm decoder that fails is not trusted with this file again; the run is
                        // reopened as a `FrameStream`, whose error (if the file is bad) is the one
                        // shown.
                        if let Some((_, _, Source::Live(d))) = self.stream.take() {
                            self.no_live.insert(d.path().to_path_buf());
                        } else {
                            self.fail(&want, at, e.to_string());
                        }
                    }
                }
            }
        }
        Progress::Done
    }

    fn open(&mut self, ep: &EpisodeMeta, start: usize) -> Result<Source, String> {
        let fps = self.ds.fps();
        let Some((path, from_s, w, h)) = self
            .ds
            .video_run(ep, &self.camera)
            .map_err(|e| e.to_string())?
        else {
            return Err(format!("'{}' is not a video feature", self.camera));
        };
        let size = fit_within(w, h, self.max_px);
        let count = (ep.length as usize).saturating_sub(start) as u64;
        let start_s = from_s + start as f64 / fps.max(1.0);
        if !self.no_live.contains(&path) && warm_decoders() {
            let warm = self
                .spare
                .take()
                .filter(|d| d.path() == path && d.size() == size && d.takes_input());
            match warm.or_else(|| LiveDecoder::open(&path, (w, h), size).map(Box::new)) {
                Some(mut d) => match d.seek(start_s, fps, count) {
                    Ok(()) => return Ok(Source::Live(d)),
                    // A run past the file's end: `FrameStream` says what is wrong with it.
                    Err(_) => self.spare = Some(d),
                },
                None => {
                    self.no_live.insert(path.clone());
                }
            }
        }
        FrameStream::open(&path, start_s, fps, count, (w, h), size)
            .map(Source::Run)
            .map_err(|e| e.to_string())
    }

    /// A frame that cannot be had: the cursor's frame reports the error, reading ahead stops.
    fn fail(&mut self, want: &Want, frame: usize, e: String) {
        if frame == want.frame && !self.served {
            self.send(want, Err(e));
        } else {
            self.stuck = Some((want.episode.episode_index, frame));
        }
    }

    fn send(&mut self, want: &Want, result: Result<Arc<Frame>, String>) {
        self.served = true;
        let _ = self.tx.send(Msg::FrameDecoded {
            episode_index: want.episode.episode_index,
            camera: self.camera.clone(),
            frame: want.frame,
            result,
        });
    }
}

/// `f` scaled down to fit `max` (image features are stored at full size).
fn scale_to(f: &Frame, max: (u32, u32)) -> Frame {
    let (w, h) = fit_within(f.width, f.height, max);
    if (w, h) == (f.width, f.height) {
        return f.clone();
    }
    let Some(img) = image::RgbImage::from_raw(f.width, f.height, f.rgb.clone()) else {
        return f.clone();
    };
    let small = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
    Frame {
        width: w,
        height: h,
        rgb: small.into_raw(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(n: usize) -> Arc<Frame> {
        Arc::new(Frame {
            width: 1,
            height: 1,
            rgb: vec![0; n],
        })
    }

    #[test]
    fn the_cache_stays_within_its_bytes_and_evicts_the_oldest() {
        let mut c = Cache::new();
        let big = CACHE_BYTES / 4 + 1;
        for i in 0..5 {
            c.put((0, i), frame(big));
        }
        assert!(c.bytes <= CACHE_BYTES);
        assert!(!c.contains((0, 0)) && !c.contains((0, 1)));
        assert!(c.contains((0, 4)) && c.contains((0, 2)));
        c.put((0, 4), frame(10));
        assert_eq!(c.bytes, 2 * big + 10);
    }

    #[test]
    fn image_frames_are_scaled_to_the_panel() {
        let f = Frame {
            width: 64,
            height: 48,
            rgb: vec![200; 64 * 48 * 3],
        };
        let s = scale_to(&f, (32, 100));
        assert_eq!((s.width, s.height), (32, 24));
        assert!(s.rgb.iter().all(|&v| v == 200));
    }
}
