//! The recorder: its own thread behind `RecorderSink`. The control loop's `send` never blocks: control
//! commands always queue, frames queue while fewer than `max_queued_frames` wait (else the tick is
//! dropped whole, so data and video stay aligned, and the take's measured rate shows it); in a take's
//! first seconds `start_queued_frames` more may wait, while the thread may still be saving the take
//! before or the encoders take their first frames. A take
//! streams: numbers into columns (small), camera frames to one ffmpeg per camera as they arrive, so
//! memory stays bounded and stopping only waits for the last few frames. The next take's encoders are
//! started ahead (warm, see `WarmSet`), so a take's start hands its first frames to running ffmpegs
//! instead of waiting for three process starts while the queues overflow. Each stop commits the episode
//! durably (see `dataset::write`); the last episode can be discarded in place until the next take
//! starts. Also the default dataset folder of a session without `--dataset`.
//! The session adapter above the `runtime` port it implements and the `dataset` format library it uses.
//! May not touch: the control loop, the robot, the terminal.

pub mod encoder;
pub mod features;

use crate::dataset::commit::{can_undo, drop_undo, undo_last_commit};
use crate::dataset::layout::{TAKE_DIR, WARM_DIR};
use crate::dataset::meta::{EpisodeFrames, Info, Values, VideoLoc};
use crate::dataset::repair::{self, DatasetLock, RepairReport};
use crate::dataset::sidecar::{EpisodeFlag, EpisodeNotes, InputRef, Sidecar};
use crate::dataset::video::VideoConfig;
use crate::dataset::write::DatasetWriter;
use crate::dataset::{DatasetError, DeleteOptions, STATE_DIR};
use crate::kinematics::ArmModel;
use crate::robot::CameraFrame;
use crate::runtime::{
    EpisodeRow, Level, RecorderCommand, RecorderNotice, RecorderSink, RecordingSnapshot,
    TakeOutcome, TickRecord,
};
use crossbeam_channel::{unbounded, Receiver, Sender};
use encoder::{CameraEncoder, EncoderSpec, Segment};
use features::{camera_key, robot_features};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

/// What can go wrong while recording: a dataset error (it names the file), or the session itself.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("recorder: {0}")]
    Session(String),
}

/// What the recorder needs to know about the session.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    pub dir: PathBuf,
    /// `info.robot_type` (e.g. "aloha").
    pub robot_type: String,
    pub fps: u32,
    /// Camera name, width, height, in `Robot::cameras()` order.
    pub cameras: Vec<(String, u32, u32)>,
    /// The arm on both sides (its joint names name the joint features).
    pub arm: ArmModel,
    pub video: VideoConfig,
    pub task: String,
    /// Frames that may wait for the recorder thread before ticks are dropped (bounded memory).
    pub max_queued_frames: usize,
    /// More frames that may wait during a take's first `START_ROOM_S` (the save of the take before
    /// it, which holds up the thread, and the encoders' first frames): bounded, for a few seconds.
    pub start_queued_frames: usize,
    /// Wait instead of dropping when the queue is full. Only for a simulated clock (headless scripts),
    /// where waiting cannot make the loop miss a deadline; a wall-clock loop must never wait.
    pub lossless: bool,
    /// Remove the folder at the end if no episode was ever saved into it (the console's default folder).
    pub remove_if_unused: bool,
    /// The disk margin: a take stops (saved) when the free space less what saving it needs falls
    /// below this, and none starts below it (`[recording] min_free_mb`).
    pub min_free_bytes: u64,
    /// Below this much free space the recorder warns once per take (`[recording] warn_free_mb`).
    pub warn_free_bytes: u64,
    /// The session's input log (file name in `.untether/inputs/`): each episode notes its ticks there.
    pub input_log: Option<String>,
    /// A take below this rate is flagged `slow` (0 = 90 % of `fps`; `[recording] min_rate_hz`).
    pub min_rate_hz: f64,
    /// A slow take is not saved (`[recording] refuse_slow`).
    pub refuse_slow: bool,
    /// Start the next take's encoders ahead (`$UNTETHER_VIDEO_ENCODER` = `warm`, the default, or
    /// `cold`: each take starts its own, as before, for comparing the two).
    pub warm_encoders: bool,
}

impl RecorderConfig {
    pub fn new(dir: &Path, cameras: Vec<(String, u32, u32)>, task: &str) -> Self {
        RecorderConfig {
            dir: dir.to_path_buf(),
            robot_type: "aloha".into(),
            fps: 50,
            cameras,
            arm: ArmModel::vx300s(),
            video: VideoConfig::default(),
            task: task.to_string(),
            max_queued_frames: 25,
            // One second at 50 Hz: 50 ticks of three 640x480 frames are 138 MB more, for two seconds.
            // `$UNTETHER_START_QUEUE` sets it, for comparing (0: none, as before).
            start_queued_frames: std::env::var("UNTETHER_START_QUEUE")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(50),
            lossless: false,
            remove_if_unused: false,
            min_free_bytes: 256 << 20,
            warn_free_bytes: 2 << 30,
            input_log: None,
            min_rate_hz: 0.0,
            refuse_slow: false,
            warm_encoders: std::env::var("UNTETHER_VIDEO_ENCODER").map_or(true, |v| v != "cold"),
        }
    }

    /// What camera `i`'s encoder is started for.
    fn encoder_spec(&self, i: usize) -> Option<EncoderSpec> {
        let (_, w, h) = self.cameras.get(i)?;
        Some(EncoderSpec::new(*w, *h, self.fps, &self.video))
    }

    /// The rate below which a take is slow.
    pub fn slow_below_hz(&self) -> f64 {
        if self.min_rate_hz > 0.0 {
            self.min_rate_hz
        } else {
            0.9 * self.fps as f64
        }
    }

    /// The features this session records.
    pub fn info(&self) -> Info {
        Info::new(
            &self.robot_type,
            self.fps,
            robot_features(&self.arm, &self.cameras, self.fps, &self.video),
        )
    }
}

/// Measurements for benchmarks and the console.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecorderStats {
    /// Ticks dropped because the recorder fell behind.
    pub dropped_frames: u64,
    /// Of those, the ticks dropped in a take's first `START_ROOM_S` (the start of a take lost).
    pub dropped_at_start: u64,
    /// Seconds from each Stop to the episode being on disk and loadable.
    pub save_s: Vec<f64>,
    /// Largest number of frames that waited for an encoder.
    pub max_encode_lag: u64,
    /// Episodes saved in this session.
    pub saved: u64,
}

struct Shared {
    snapshot: RecordingSnapshot,
    stats: RecorderStats,
    /// For the loop (`take_notices`).
    notices: Vec<RecorderNotice>,
    /// What this session lost or could not do, for the exit (`finish`).
    problems: Vec<String>,
}

pub struct Recorder {
    tx: Sender<RecorderCommand>,
    /// `Start`s and `Stop`s sent, and answered by the thread (started or refused; saved or not): a
    /// lossless session waits for the answer, so a refusal or a save reaches the core on the tick
    /// that asked.
    starts_sent: u64,
    starts_answered: Arc<AtomicU64>,
    encode_lag: Arc<AtomicU64>,
    queued: Arc<AtomicUsize>,
    dropped: Arc<AtomicU64>,
    max_queued: usize,
    /// The extra room of a take's first frames, and the frames of the take that still get it.
    start_room: usize,
    start_room_left: u64,
    start_ticks: u64,
    /// `Start`s sent, and per take (by that count) the ticks dropped in its first `START_ROOM_S`:
    /// counted here, where they are dropped, since the thread may reach the `Start` late.
    takes_sent: u64,
    start_drops: Arc<Mutex<Vec<u64>>>,
    lossless: bool,
    shared: Arc<Mutex<Shared>>,
    thread: Option<JoinHandle<()>>,
}

/// A take's first this many seconds of frames get `start_queued_frames` more room in the queue.
pub const START_ROOM_S: f64 = 2.0;

impl Recorder {
    /// Open (repairing leftovers of a crash) or create the dataset and start the recorder thread.
    pub fn start(cfg: RecorderConfig) -> Result<(Recorder, RepairReport), RecorderError> {
        let dir = cfg.dir.clone();
        // An edit interrupted between its renames leaves the dataset beside `dir`: put it back before
        // anything creates a fresh one there.
        let recovered = crate::dataset::swap::recover_swap(&dir)?;
        std::fs::create_dir_all(&dir).map_err(|e| DatasetError::io("create folder", &dir, e))?;
        let is_dataset = dir.join("meta/info.json").exists();
        if !is_dataset {
            let foreign = std::fs::read_dir(&dir)
                .map_err(|e| DatasetError::io("read", &dir, e))?
                .flatten()
                .any(|e| e.file_name() != STATE_DIR);
            if foreign {
                return Err(DatasetError::invalid(
                    &dir,
                    "the folder exists and is not a LeRobot dataset (no meta/info.json)",
                    "pass a new or empty folder to --dataset, or an existing dataset to append to it",
                )
                .into());
            }
        }
        let lock = repair::lock(&dir)?;
        let mut report = repair::repair(&dir)?;
        report.actions.splice(0..0, recovered);
        drop_undo(&dir);
        let mut ours = cfg.info();
        let writer = if dir.join("meta/info.json").exists() {
            let mut w = DatasetWriter::open(&dir)?;
            if w.info.features.get(features::TELEOP_KEY).is_none() {
                // Recorded before the telemetry existed: appended to as it is.
                ours.features = ours
                    .features
                    .iter()
                    .filter(|(k, _)| *k != features::TELEOP_KEY)
                    .map(|(k, f)| (k.to_string(), f.clone()))
                    .collect();
            }
            check_compatible(&dir, &w.info, &ours)?;
            adopt_video_settings(&mut w, &ours);
            w
        } else {
            DatasetWriter::create(&dir, ours, true)?
        };
        let sidecar = Sidecar::load(&dir)?;
        let shared = Arc::new(Mutex::new(Shared {
            snapshot: RecordingSnapshot {
                dataset: Some(dir.display().to_string()),
                task: cfg.task.clone(),
                ..Default::default()
            },
            stats: RecorderStats::default(),
            notices: Vec::new(),
            problems: Vec::new(),
        }));
        let (tx, rx) = unbounded();
        let queued = Arc::new(AtomicUsize::new(0));
        let dropped = Arc::new(AtomicU64::new(0));
        let max_queued = cfg.max_queued_frames.max(1);
        let start_room = cfg.start_queued_frames;
        let start_ticks = (START_ROOM_S * cfg.fps as f64).round() as u64;
        let lossless = cfg.lossless;
        let encode_lag = Arc::new(AtomicU64::new(0));
        let starts_answered = Arc::new(AtomicU64::new(0));
        let start_drops = Arc::new(Mutex::new(Vec::new()));
        let mut worker = Worker {
            start_drops: start_drops.clone(),
            starts_answered: starts_answered.clone(),
            cfg,
            writer,
            sidecar,
            take: None,
            undoable: false,
            shared: shared.clone(),
            queued: queued.clone(),
            dropped: dropped.clone(),
            encode_lag: encode_lag.clone(),
            free_bytes: None,
            free_read: None,
            takes: 0,
            warned_low: false,
            disk_read: None,
            warm: None,
            warm_failed: false,
            _lock: lock,
        };
        worker.publish(None, true);
        let thread = std::thread::Builder::new()
            .name("untether-recorder".into())
            .spawn(move || worker.run(rx))
            .map_err(|e| {
                RecorderError::Session(format!("cannot start the recorder thread: {e}"))
            })?;
        Ok((
            Recorder {
                tx,
                starts_sent: 0,
                starts_answered,
                encode_lag,
                queued,
                dropped,
                max_queued,
                start_room,
                start_room_left: 0,
                start_ticks,
                takes_sent: 0,
                start_drops,
                lossless,
                shared,
                thread: Some(thread),
            },
            report,
        ))
    }

    pub fn stats(&self) -> RecorderStats {
        let mut s = self
            .shared
            .lock()
            .map(|s| s.stats.clone())
            .unwrap_or_default();
        s.dropped_frames = self.dropped.load(Ordering::Relaxed);
        s.dropped_at_start = self.start_drops.lock().map(|d| d.iter().sum()).unwrap_or(0);
        s
    }

    /// Save any take, close every file and wait for the thread (every exit path calls this or drops).
    pub fn finish(mut self) -> RecorderStats {
        self.shutdown();
        self.stats()
    }

    fn shutdown(&mut self) {
        let _ = self.tx.send(RecorderCommand::Finalize);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.shutdown();
    }
}

impl RecorderSink for Recorder {
    fn send(&mut self, cmd: RecorderCommand) {
        if let RecorderCommand::Start { .. } = cmd {
            self.start_room_left = self.start_ticks;
            self.takes_sent += 1;
        }
        if let RecorderCommand::Frame(_) = cmd {
            while self.lossless
                && self.queued.load(Ordering::Relaxed) >= self.max_queued
                && self.thread.as_ref().is_some_and(|t| !t.is_finished())
            {
                std::thread::sleep(std::time::Duration::from_micros(200));
            }
            let at_start = self.start_room_left > 0;
            let limit = if at_start {
                self.start_room_left -= 1;
                self.max_queued + self.start_room
            } else {
                self.max_queued
            };
            if self.queued.load(Ordering::Relaxed) >= limit {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                if at_start {
                    if let Ok(mut d) = self.start_drops.lock() {
                        let i = self.takes_sent as usize;
                        if d.len() <= i {
                            d.resize(i + 1, 0);
                        }
                        d[i] += 1;
                    }
                }
                return;
            }
            self.queued.fetch_add(1, Ordering::Relaxed);
        }
        let ask = matches!(cmd, RecorderCommand::Start { .. } | RecorderCommand::Stop);
        let _ = self.tx.send(cmd);
        if ask {
            self.starts_sent += 1;
            while self.lossless
                && self.starts_answered.load(Ordering::Acquire) < self.starts_sent
                && self.thread.as_ref().is_some_and(|t| !t.is_finished())
            {
                std::thread::sleep(std::time::Duration::from_micros(200));
            }
        }
    }

    fn take_notices(&mut self) -> Vec<RecorderNotice> {
        self.shared
            .lock()
            .map(|mut s| std::mem::take(&mut s.notices))
            .unwrap_or_default()
    }

    fn finish(&mut self) -> Vec<String> {
        self.shutdown();
        self.shared
            .lock()
            .map(|s| s.problems.clone())
            .unwrap_or_default()
    }

    fn snapshot(&self) -> RecordingSnapshot {
        let mut s = self
            .shared
            .lock()
            .map(|s| s.snapshot.clone())
            .unwrap_or_default();
        // Frames still waiting for the recorder thread count as backlog too (live, not as published).
        s.encode_lag_frames =
            self.encode_lag.load(Ordering::Relaxed) + self.queued.load(Ordering::Relaxed) as u64;
        s
    }
}

/// Same features (names, dtypes, shapes, joint names), fps and robot: else a clear error.
pub fn check_compatible(dir: &Path, existing: &Info, ours: &Info) -> Result<(), DatasetError> {
    let incompatible = |what: &str, a: String, b: String| DatasetError::Incompatible {
        dir: dir.to_path_buf(),
        what: what.into(),
        existing: a,
        ours: b,
    };
    if existing.fps != ours.fps {
        return Err(incompatible(
            "fps",
            existing.fps.to_string(),
            ours.fps.to_string(),
        ));
    }
    if existing.robot_type != ours.robot_type {
        return Err(incompatible(
            "robot_type",
            format!("{:?}", existing.robot_type),
            format!("{:?}", ours.robot_type),
        ));
    }
    if existing.features.keys() != ours.features.keys() {
        return Err(incompatible(
            "feature list",
            existing.features.keys().join(", "),
            ours.features.keys().join(", "),
        ));
    }
    for (k, f) in ours.features.iter() {
        let Some(e) = existing.features.get(k) else {
            continue;
        };
        if e.dtype != f.dtype || e.shape != f.shape || (!f.is_visual() && e.names != f.names) {
            return Err(incompatible(
                &format!("feature {k}"),
                format!("{} {:?} {}", e.dtype, e.shape, e.names),
                format!("{} {:?} {}", f.dtype, f.shape, f.names),
            ));
        }
    }
    Ok(())
}

/// Videos recorded now use this session's encoder; a different codec starts new files.
fn adopt_video_settings(w: &mut DatasetWriter, ours: &Info) {
    for key in ours.features.video_keys() {
        let new_info = ours.features.get(&key).and_then(|f| f.info.clone());
        let codec = |i: &Option<serde_json::Value>| {
            i.as_ref()
                .and_then(|v| v.get("video.codec"))
                .and_then(|c| c.as_str())
                .map(String::from)
        };
        let old = w.info.features.get(&key).and_then(|f| f.info.clone());
        if codec(&old) != codec(&new_info) {
            w.force_new_video_file(&key);
        }
        if let Some(f) = w.info.features.get_mut(&key) {
            f.info = new_info;
        }
    }
}

struct Take {
    /// The n-th `Start` received (the loop's count too).
    id: u64,
    task: String,
    dir: PathBuf,
    encoders: Vec<CameraEncoder>,
    data: EpisodeFrames,
    last_frames: Vec<Option<Arc<CameraFrame>>>,
    first_t: Option<f64>,
    last_t: f64,
    /// Per camera: current run of ticks with an unchanged frame, and the longest run.
    stall_run: Vec<(u64, u64, u64)>,
    /// Frame ranges [from, to) recorded while the robot's state was stale.
    stale: Vec<[u64; 2]>,
    /// The control ticks of the frames, as runs [from, to).
    ticks: Vec<[u64; 2]>,
    /// Frames that came more than 1.5 periods after the one before (a late tick or a dropped one).
    late: u64,
    /// The longest time between two frames (s).
    max_gap_s: f64,
    /// When the `Start` was handled, how many encoders were warm, and whether the start's timing was
    /// told (`UNTETHER_TIMING`).
    started: Instant,
    /// Frames already waiting in the queue when the `Start` was handled (the thread was behind).
    waiting: usize,
    warm_used: usize,
    timing_told: bool,
}

/// How well a take kept time: its rate over its own span, the frames that came late (over 1.5
/// periods after the one before), the longest gap, the longest run of a repeated camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TakeHealth {
    rate_hz: f64,
    late: u64,
    max_gap_s: f64,
    camera_repeat_s: f64,
}

impl TakeHealth {
    fn of(take: &Take, fps: f64) -> TakeHealth {
        let frames = take.data.len() as u64;
        let span = take.last_t - take.first_t.unwrap_or(take.last_t);
        TakeHealth {
            rate_hz: if frames >= 2 && span > 0.0 {
                (frames - 1) as f64 / span
            } else {
                fps
            },
            late: take.late,
            max_gap_s: take.max_gap_s,
            camera_repeat_s: take.stall_run.iter().map(|r| r.2).max().unwrap_or(0) as f64
                / fps.max(1.0),
        }
    }

    fn summary(&self) -> String {
        format!(
            "{:.1} Hz, {} late frame{}, longest gap {:.0} ms, longest camera repeat {:.2} s",
            self.rate_hz,
            self.late,
            if self.late == 1 { "" } else { "s" },
            self.max_gap_s * 1e3,
            self.camera_repeat_s
        )
    }
}

struct Worker {
    cfg: RecorderConfig,
    writer: DatasetWriter,
    sidecar: Sidecar,
    take: Option<Take>,
    /// The last episode was saved in this session and no take started since.
    undoable: bool,
    shared: Arc<Mutex<Shared>>,
    queued: Arc<AtomicUsize>,
    dropped: Arc<AtomicU64>,
    /// Frames pushed to the encoders and not yet written to ffmpeg (all cameras).
    encode_lag: Arc<AtomicU64>,
    /// The dataset filesystem's free space and when it was read.
    free_bytes: Option<u64>,
    free_read: Option<std::time::Instant>,
    /// `Start` commands received.
    takes: u64,
    /// The low-disk warning was given for this take.
    warned_low: bool,
    /// When the disk was last measured during a take.
    disk_read: Option<Instant>,
    /// `Start`s and `Stop`s answered (see `Recorder::starts_answered`).
    starts_answered: Arc<AtomicU64>,
    /// The next take's encoders, running and waiting for its first frame; starting them failed
    /// (tried again once a take has started).
    warm: Option<WarmSet>,
    warm_failed: bool,
    /// Per take, the ticks the loop dropped in its first `START_ROOM_S` (see `Recorder`).
    start_drops: Arc<Mutex<Vec<u64>>>,
    _lock: DatasetLock,
}

/// The next take's encoders, one per camera in `cfg.cameras` order, started ahead into
/// `.untether/warm/` (ffmpeg's process start and library loading, ~0.14 s each on two cores, more under
/// load, happen before the take). A take takes each file over by renaming it into its own folder.
/// Dropped unused (exit, a panic's unwinding, an edit): the ffmpegs are killed and the folder removed.
/// After a crash, `repair` removes the folder and ffmpeg, its stdin closed, ends by itself.
struct WarmSet {
    dir: PathBuf,
    encoders: Vec<Option<CameraEncoder>>,
}

impl WarmSet {
    fn start(cfg: &RecorderConfig, lag: &Arc<AtomicU64>) -> Result<WarmSet, RecorderError> {
        let dir = cfg.dir.join(STATE_DIR).join(WARM_DIR);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|e| DatasetError::io("remove", &dir, e))?;
        }
        std::fs::create_dir_all(&dir).map_err(|e| DatasetError::io("create folder", &dir, e))?;
        let mut set = WarmSet {
            dir,
            encoders: Vec::new(),
        };
        for (i, (name, _, _)) in cfg.cameras.iter().enumerate() {
            let spec = cfg
                .encoder_spec(i)
                .ok_or_else(|| RecorderError::Session(format!("no camera {i}")))?;
            let out = set.dir.join(format!("{name}.mp4"));
            // On error `set` drops: the ones started are killed and the folder goes.
            set.encoders
                .push(Some(CameraEncoder::start(&out, &spec, lag.clone())?));
        }
        Ok(set)
    }
}

impl Drop for WarmSet {
    fn drop(&mut self) {
        for enc in self.encoders.drain(..).flatten() {
            enc.abort();
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The next take's encoders start this long into a take, not at its start: their process starts would
/// compete with the take's own first frames for the cores. A take that ends sooner starts them then.
const WARM_AFTER_S: f64 = 1.0;

/// How often a take measures the disk's free space (a statvfs: microseconds).
const DISK_EVERY_S: f64 = 0.2;

/// "812 MB", "3.4 GB", "96 KB".
fn size(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.0} MB", b / 1e6)
    } else {
        format!("{:.0} KB", b / 1e3)
    }
}

impl Worker {
    fn run(&mut self, rx: Receiver<RecorderCommand>) {
        self.warm_up();
        loop {
            let cmd = rx.recv().unwrap_or(RecorderCommand::Finalize);
            let finalize = matches!(cmd, RecorderCommand::Finalize);
            let is_frame = matches!(cmd, RecorderCommand::Frame(_));
            if is_frame {
                self.queued.fetch_sub(1, Ordering::Relaxed);
            }
            let starting = matches!(cmd, RecorderCommand::Start { .. });
            let stopping = matches!(cmd, RecorderCommand::Stop);
            if starting {
                self.takes += 1;
            }
            // A take that a stop fails to save is lost: say how much.
            let saving = matches!(cmd, RecorderCommand::Stop | RecorderCommand::Finalize)
                .then(|| self.take.as_ref().map(|t| (t.id, take_secs(t))))
                .flatten();
            let take_before = self.take.as_ref().map(|t| t.id);
            let result = self.handle(cmd).map_err(|e| match e {
                RecorderError::Dataset(d) => RecorderError::Dataset(d.or_disk_full(&self.cfg.dir)),
                other => other,
            });
            if let Err(e) = &result {
                if starting {
                    let text = format!("the take did not start: {e}");
                    self.tell(Level::Error, text.clone(), Some(self.takes));
                    self.lost(text);
                } else if let Some((id, secs)) = saving {
                    let text = format!("the take of {secs:.1} s was lost: {e}");
                    self.tell_end(
                        Level::Error,
                        text.clone(),
                        Some(id),
                        Some(TakeOutcome::NotSaved),
                    );
                    self.lost(text);
                } else if !is_frame {
                    self.tell(Level::Error, e.to_string(), None);
                }
            }
            if starting || stopping {
                // Any refusal, and a save, is in the notices already.
                self.starts_answered.fetch_add(1, Ordering::Release);
            }
            if is_frame {
                self.watch_take();
            }
            if let Some(id) = take_before {
                if self.take.as_ref().map(|t| t.id) != Some(id) {
                    self.tell_end_timing(id);
                }
            }
            // The last error stays until the next command that succeeds (frames do not count).
            let error = match result {
                Err(e) => Some(Some(e.to_string())),
                Ok(()) if is_frame => None,
                Ok(()) => Some(None),
            };
            self.publish(error, !is_frame);
            if finalize {
                break;
            }
            if self.take.is_none() {
                // A take ended (saved, discarded, lost) or never started: have the next one's ready.
                self.warm_up();
            }
        }
        self.warm = None;
        if self.cfg.remove_if_unused && self.writer.episodes.is_empty() {
            let only_state = std::fs::read_dir(&self.cfg.dir)
                .map(|d| d.flatten().all(|e| e.file_name() == STATE_DIR))
                .unwrap_or(false);
            if only_state {
                let _ = std::fs::remove_dir_all(&self.cfg.dir);
            }
        }
    }

    fn handle(&mut self, cmd: RecorderCommand) -> Result<(), RecorderError> {
        match cmd {
            RecorderCommand::Start { task } => self.start_take(task),
            RecorderCommand::Frame(rec) => self.frame(&rec),
            RecorderCommand::Stop => self.stop_take(),
            RecorderCommand::Discard => self.discard(),
            RecorderCommand::SetTask(t) => {
                self.cfg.task = t;
                Ok(())
            }
            RecorderCommand::Label { episode, label } => {
                self.note(episode)?.set_label(label);
                Ok(self.sidecar.save(&self.cfg.dir)?)
            }
            RecorderCommand::MarkDelete { episode, marked } => {
                self.note(episode)?.set_marked_delete(marked);
                Ok(self.sidecar.save(&self.cfg.dir)?)
            }
            RecorderCommand::ApplyDeletions => self.apply_deletions(),
            RecorderCommand::Finalize => {
                if self.take.is_some() {
                    self.stop_take()?;
                }
                Ok(())
            }
        }
    }

    fn note(&mut self, episode: u64) -> Result<&mut EpisodeNotes, DatasetError> {
        let total = self.writer.episodes.len() as u64;
        if episode >= total {
            return Err(DatasetError::NoSuchEpisode {
                dir: self.cfg.dir.clone(),
                episode,
                total,
            });
        }
        Ok(self.sidecar.episodes.entry(episode).or_default())
    }

    fn start_take(&mut self, task: String) -> Result<(), RecorderError> {
        if let Some(t) = self.take.as_mut() {
            // The loop counts this start as the take in progress.
            t.id = self.takes;
            return Ok(());
        }
        // Room for the margin and for saving at least an empty take (appends rewrite files).
        if let Ok(free) = fs4::available_space(&self.cfg.dir) {
            let segs: Vec<(String, u64)> = self
                .cfg
                .cameras
                .iter()
                .map(|(n, _, _)| (camera_key(n), 0))
                .collect();
            let need = self.writer.commit_need(&segs, 0) + self.cfg.min_free_bytes;
            if free < need {
                return Err(DatasetError::DiskFull {
                    path: self.cfg.dir.clone(),
                    detail: format!(
                        "{} free, and a take needs {}: the margin recording.min_free_mb plus what saving it takes",
                        size(free),
                        size(need)
                    ),
                }
                .into());
            }
        }
        self.warned_low = false;
        self.disk_read = None;
        let task = if task.trim().is_empty() {
            self.cfg.task.clone()
        } else {
            task
        };
        self.undoable = false;
        drop_undo(&self.cfg.dir);
        let dir = self.cfg.dir.join(STATE_DIR).join(TAKE_DIR);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|e| DatasetError::io("remove", &dir, e))?;
        }
        std::fs::create_dir_all(&dir).map_err(|e| DatasetError::io("create folder", &dir, e))?;
        let marker = serde_json::json!({ "task": task }).to_string();
        std::fs::write(dir.join("take.json"), marker)
            .map_err(|e| DatasetError::io("write", &dir, e))?;
        let started = Instant::now();
        let waiting = self.queued.load(Ordering::Relaxed);
        let mut warm = self.warm.take();
        self.warm_failed = false;
        let mut encoders = Vec::new();
        let mut warm_used = 0;
        let mut replaced = Vec::new();
        for (i, (name, _, _)) in self.cfg.cameras.iter().enumerate() {
            let out = dir.join(format!("{name}.mp4"));
            let spec = self
                .cfg
                .encoder_spec(i)
                .ok_or_else(|| RecorderError::Session(format!("no camera {i}")))?;
            let ready = warm
                .as_mut()
                .and_then(|w| w.encoders.get_mut(i))
                .and_then(Option::take);
            if let Some(enc) = ready {
                let usable = if enc.spec() != &spec {
                    Err("was started for other camera or video settings".to_string())
                } else {
                    enc.alive()
                        .and_then(|()| enc.move_to(&out).map_err(|e| e.to_string()))
                };
                match usable {
                    Ok(()) => {
                        encoders.push(enc);
                        warm_used += 1;
                        continue;
                    }
                    Err(why) => {
                        enc.abort();
                        replaced.push(format!(
                            "camera {name}: the encoder made ready for this take {why}; a new one was started (the take's first frames may be dropped)"
                        ));
                    }
                }
            }
            encoders.push(CameraEncoder::start(&out, &spec, self.encode_lag.clone())?);
        }
        // Any left over (none, unless the cameras changed) are killed and the warm folder removed.
        drop(warm);
        for text in replaced {
            self.tell(Level::Warn, text, None);
        }
        let mut data = EpisodeFrames::for_info(&self.writer.info, &self.cfg.dir)?;
        data.tasks = vec![task.clone()];
        let n = self.cfg.cameras.len();
        self.take = Some(Take {
            id: self.takes,
            task,
            dir,
            encoders,
            data,
            last_frames: vec![None; n],
            first_t: None,
            last_t: 0.0,
            stall_run: vec![(u64::MAX, 0, 0); n],
            stale: Vec::new(),
            ticks: Vec::new(),
            late: 0,
            max_gap_s: 0.0,
            started,
            waiting,
            warm_used,
            timing_told: false,
        });
        Ok(())
    }

    /// Start the next take's encoders unless they run already (or warm encoders are off). A failure
    /// is not an error here: the take then starts its own and reports why if that fails too.
    fn warm_up(&mut self) {
        if !self.cfg.warm_encoders
            || self.warm.is_some()
            || self.warm_failed
            || self.cfg.cameras.is_empty()
        {
            return;
        }
        match WarmSet::start(&self.cfg, &self.encode_lag) {
            Ok(w) => self.warm = Some(w),
            Err(e) => {
                // Not again before the next take's start (not on every frame of this one).
                self.warm_failed = true;
                crate::dataset::timing::note(&format!("no warm encoders: {e}"));
            }
        }
    }

    /// `UNTETHER_TIMING`: once a take is `WARM_AFTER_S` old, how far behind the thread was at its
    /// start, how many encoders were warm and when each took its first frame.
    fn tell_start_timing(&mut self) {
        let Some(take) = self.take.as_mut() else {
            return;
        };
        if take.timing_told || take.started.elapsed().as_secs_f64() < WARM_AFTER_S {
            return;
        }
        take.timing_told = true;
        if !crate::dataset::timing::on() {
            return;
        }
        let firsts: Vec<String> = self
            .cfg
            .cameras
            .iter()
            .zip(&take.encoders)
            .map(|((name, _, _), e)| match e.first_accepted() {
                Some(t) => format!(
                    "{name} +{:.3} s",
                    t.duration_since(take.started).as_secs_f64()
                ),
                None => format!("{name} none yet"),
            })
            .collect();
        crate::dataset::timing::note(&format!(
            "take {}: {} frames waited when it started; {} of {} encoders warm; first frame accepted: {}",
            take.id,
            take.waiting,
            take.warm_used,
            take.encoders.len(),
            firsts.join(", "),
        ));
    }

    /// `UNTETHER_TIMING`: the ticks the loop dropped in the first `START_ROOM_S` of take `id`, which
    /// just ended.
    fn tell_end_timing(&self, id: u64) {
        if !crate::dataset::timing::on() {
            return;
        }
        let n = self
            .start_drops
            .lock()
            .map(|d| d.get(id as usize).copied().unwrap_or(0))
            .unwrap_or(0);
        crate::dataset::timing::note(&format!(
            "take {id}: ended; {n} ticks dropped in its first {START_ROOM_S:.1} s"
        ));
    }

    fn frame(&mut self, rec: &TickRecord) -> Result<(), RecorderError> {
        let Some(take) = self.take.as_mut() else {
            return Ok(());
        };
        for (key, _, values) in &mut take.data.columns {
            let src: &[f32] = match key.as_str() {
                "observation.state" => &rec.state,
                "observation.velocity" => &rec.velocity,
                "observation.effort" => &rec.effort,
                "action" => &rec.action,
                "observation.base_cmd" => &rec.base_cmd,
                "observation.base_odom" => &rec.base_odom,
                features::TELEOP_KEY => &rec.teleop,
                _ => &[],
            };
            if let Values::F32(v) = values {
                v.extend_from_slice(src);
            }
        }
        if rec.robot_stale {
            let k = take.data.task_of_frame.len() as u64;
            match take.stale.last_mut() {
                Some(r) if r[1] == k => r[1] = k + 1,
                _ => take.stale.push([k, k + 1]),
            }
        }
        take.data.task_of_frame.push(0);
        match take.ticks.last_mut() {
            Some(r) if r[1] == rec.tick => r[1] = rec.tick + 1,
            _ => take.ticks.push([rec.tick, rec.tick + 1]),
        }
        if take.first_t.is_some() {
            let gap = rec.t - take.last_t;
            if gap > 1.5 / self.cfg.fps.max(1) as f64 {
                take.late += 1;
            }
            take.max_gap_s = take.max_gap_s.max(gap);
        }
        take.first_t.get_or_insert(rec.t);
        take.last_t = rec.t;
        for (i, enc) in take.encoders.iter().enumerate() {
            let frame = rec
                .frames
                .get(i)
                .cloned()
                .or_else(|| take.last_frames[i].clone());
            let frame = match frame {
                Some(f) => f,
                None => {
                    let (name, w, h) = &self.cfg.cameras[i];
                    Arc::new(CameraFrame {
                        camera: name.clone(),
                        width: *w,
                        height: *h,
                        rgb: Arc::new(vec![0; (*w * *h * 3) as usize]),
                        stamp: rec.t,
                        seq: 0,
                    })
                }
            };
            let run = &mut take.stall_run[i];
            if frame.seq == run.0 {
                run.1 += 1;
                run.2 = run.2.max(run.1);
            } else {
                *run = (frame.seq, 0, run.2);
            }
            take.last_frames[i] = Some(frame.clone());
            enc.push(frame)?;
        }
        Ok(())
    }

    fn stop_take(&mut self) -> Result<(), RecorderError> {
        let Some(take) = self.take.take() else {
            return Ok(());
        };
        let dir = take.dir.clone();
        let result = self.save_take(take);
        if result.is_err() {
            self.recover_from_failed_save(&dir);
        }
        result
    }

    /// A save failed half way (a full disk): no `.tmp` file or take folder stays behind, any journaled
    /// commit is finished, and the writer starts again from what is on disk (the last saved episode).
    fn recover_from_failed_save(&mut self, take_dir: &Path) {
        let _ = std::fs::remove_dir_all(take_dir);
        // The repair below removes the warm folder: its encoders go first (the loop starts new ones).
        self.warm = None;
        self.writer.discard_staged();
        let dir = self.cfg.dir.clone();
        if let Err(e) = repair::repair(&dir) {
            self.tell(
                Level::Error,
                format!("cleaning up after the failed save: {e}"),
                None,
            );
        }
        match DatasetWriter::open_or_new(&dir, self.cfg.info()) {
            Ok(mut w) => {
                adopt_video_settings(&mut w, &self.cfg.info());
                self.writer = w;
            }
            Err(e) => self.tell(
                Level::Error,
                format!("reopening the dataset after the failed save: {e}"),
                None,
            ),
        }
        self.undoable = false;
    }

    /// During a take: a dead encoder loses it (said at once, not at the stop); a disk about to be too
    /// full to save it stops and saves it; a low disk is said once.
    fn watch_take(&mut self) {
        self.tell_start_timing();
        if self
            .take
            .as_ref()
            .is_some_and(|t| t.started.elapsed().as_secs_f64() >= WARM_AFTER_S)
        {
            self.warm_up();
        }
        let Some(take) = self.take.as_ref() else {
            return;
        };
        if take.encoders.iter().any(|e| e.failed()) {
            let Some(take) = self.take.take() else {
                return;
            };
            let (id, secs) = (take.id, take_secs(&take));
            let mut why: Option<RecorderError> = None;
            for enc in take.encoders {
                if let Err(e) = enc.finish() {
                    why = why.or(Some(e));
                }
            }
            let _ = std::fs::remove_dir_all(&take.dir);
            let why = why.map_or_else(|| "the video encoder stopped".into(), |e| e.to_string());
            let text = format!("the take of {secs:.1} s was lost: {why}");
            self.tell_end(
                Level::Error,
                text.clone(),
                Some(id),
                Some(TakeOutcome::NotSaved),
            );
            self.lost(text);
            return;
        }
        if self
            .disk_read
            .is_some_and(|t| t.elapsed().as_secs_f64() < DISK_EVERY_S)
        {
            return;
        }
        self.disk_read = Some(Instant::now());
        let Ok(free) = fs4::available_space(&self.cfg.dir) else {
            return;
        };
        let segs: Vec<(String, u64)> = self
            .cfg
            .cameras
            .iter()
            .zip(&take.encoders)
            .map(|((n, _, _), e)| (camera_key(n), e.bytes_so_far()))
            .collect();
        let written: u64 = segs.iter().map(|(_, b)| b).sum::<u64>() + take.data.approx_bytes() / 3;
        let need = self.writer.commit_need(&segs, take.data.approx_bytes() / 3);
        let secs = take_secs(take);
        let id = take.id;
        if free < self.cfg.min_free_bytes.saturating_add(need) {
            let dir = self.cfg.dir.display().to_string();
            match self.stop_take() {
                Ok(()) => {
                    let ep = self.writer.episodes.len().saturating_sub(1);
                    let text = format!(
                        "the disk is nearly full ({} free on {dir}): the take was stopped at {secs:.1} s and saved as episode {ep}; free space (or lower recording.min_free_mb) before the next take",
                        size(free)
                    );
                    self.tell(Level::Warn, text.clone(), Some(id));
                    // Saved, but shorter than asked: the session's exit says so too.
                    self.lost(text);
                }
                Err(e) => {
                    let text = format!("the take of {secs:.1} s was lost: {e}");
                    self.tell_end(
                        Level::Error,
                        text.clone(),
                        Some(id),
                        Some(TakeOutcome::NotSaved),
                    );
                    self.lost(text);
                }
            }
        } else if free < self.cfg.warn_free_bytes && !self.warned_low {
            self.warned_low = true;
            let rate = if secs > 0.5 {
                written as f64 / secs
            } else {
                0.0
            };
            let left = free.saturating_sub(self.cfg.min_free_bytes.saturating_add(need));
            let minutes = if rate > 0.0 {
                format!(
                    ": about {:.0} min of recording left",
                    left as f64 / rate / 60.0
                )
            } else {
                String::new()
            };
            self.tell(
                Level::Warn,
                format!(
                    "only {} free on {}{minutes}; the take stops and is saved at the margin (recording.min_free_mb)",
                    size(free),
                    self.cfg.dir.display()
                ),
                None,
            );
        }
    }

    /// A notice for the loop (shown in the console's messages and the trace).
    fn tell(&mut self, level: Level, text: String, ended_take: Option<u64>) {
        self.tell_end(level, text, ended_take, None);
    }

    /// A notice that also says what became of a take that ended (the loop's cue and label window).
    fn tell_end(
        &mut self,
        level: Level,
        text: String,
        ended_take: Option<u64>,
        outcome: Option<TakeOutcome>,
    ) {
        if let Ok(mut s) = self.shared.lock() {
            s.notices.push(RecorderNotice {
                level,
                text,
                ended_take,
                outcome,
            });
        }
    }

    /// Something the session lost, for its exit.
    fn lost(&mut self, text: String) {
        if let Ok(mut s) = self.shared.lock() {
            s.problems.push(text);
        }
    }

    fn save_take(&mut self, take: Take) -> Result<(), RecorderError> {
        let t0 = Instant::now();
        let frames = take.data.len() as u64;
        let health = TakeHealth::of(&take, self.cfg.fps as f64);
        let mut segments: Vec<Segment> = Vec::new();
        let mut first_err = None;
        for enc in take.encoders {
            match enc.finish() {
                Ok(s) => segments.push(s),
                Err(e) => first_err = first_err.or(Some(e)),
            }
        }
        if let Some(e) = first_err {
            return Err(e);
        }
        if frames == 0 {
            let _ = std::fs::remove_dir_all(&take.dir);
            self.tell_end(
                Level::Info,
                "the take had no frames: nothing was saved".into(),
                Some(take.id),
                Some(TakeOutcome::NotSaved),
            );
            return Ok(());
        }
        let fps = self.cfg.fps as f64;
        let floor = self.cfg.slow_below_hz();
        if self.cfg.refuse_slow && health.rate_hz < floor {
            let _ = std::fs::remove_dir_all(&take.dir);
            let n = self.writer.episodes.len();
            let text = format!(
                "take not saved: it ran at {} (below {floor:.1} Hz, recording.min_rate_hz); nothing was written, record episode {n} again",
                health.summary()
            );
            // Told now, and listed at the exit: the session did not record what it was asked.
            self.tell_end(
                Level::Warn,
                text.clone(),
                Some(take.id),
                Some(TakeOutcome::NotSaved),
            );
            self.lost(text);
            return Ok(());
        }
        let mut locs = Vec::new();
        let mut visual = Vec::new();
        for ((name, _, _), seg) in self.cfg.cameras.iter().zip(segments) {
            let key = camera_key(name);
            if seg.frames != frames {
                return Err(RecorderError::Session(format!(
                    "camera {name} encoded {} frames for {frames} ticks",
                    seg.frames
                )));
            }
            let (chunk, file, first) = self
                .writer
                .add_video_segment(&key, &seg.path, frames, false)?;
            locs.push(VideoLoc {
                key: key.clone(),
                chunk,
                file,
                from_timestamp: first as f64 / fps,
                to_timestamp: (first + frames) as f64 / fps,
            });
            visual.push((key, seg.stats));
        }
        let ep = self
            .writer
            .add_episode(&take.data, locs, visual)?
            .episode_index;
        let _ = std::fs::remove_dir_all(&take.dir);
        let rate = health.rate_hz;
        let mut flags = Vec::new();
        if rate < floor {
            flags.push(EpisodeFlag::Slow);
            self.tell(
                Level::Warn,
                format!(
                    "episode {ep} is slow: {} (below {floor:.1} Hz); it is flagged for review",
                    health.summary()
                ),
                None,
            );
        }
        if take.stall_run.iter().any(|r| r.2 as f64 > fps / 2.0) {
            flags.push(EpisodeFlag::CameraStall);
        }
        if !take.stale.is_empty() {
            flags.push(EpisodeFlag::RobotStale);
        }
        self.sidecar.episodes.insert(
            ep,
            EpisodeNotes {
                rate_hz: Some(rate),
                late_frames: Some(health.late),
                max_gap_ms: Some((health.max_gap_s * 1e3).round()),
                flags,
                stale_frames: take.stale,
                input: self.cfg.input_log.clone().map(|log| InputRef {
                    log,
                    ticks: take.ticks,
                }),
                ..Default::default()
            },
        );
        self.sidecar.save(&self.cfg.dir)?;
        self.undoable = can_undo(&self.cfg.dir);
        if let Ok(mut s) = self.shared.lock() {
            s.stats.save_s.push(t0.elapsed().as_secs_f64());
            s.stats.saved += 1;
        }
        crate::dataset::timing::note(&format!(
            "take {}: saved in {:.3} s",
            take.id,
            t0.elapsed().as_secs_f64()
        ));
        self.tell_end(
            Level::Info,
            format!(
                "episode {ep} saved: {frames} frames, {:.1} s",
                frames as f64 / fps.max(1.0)
            ),
            Some(take.id),
            Some(TakeOutcome::Saved { episode: ep }),
        );
        let _ = take.task;
        Ok(())
    }

    fn discard(&mut self) -> Result<(), RecorderError> {
        if let Some(take) = self.take.take() {
            for enc in take.encoders {
                enc.abort();
            }
            let _ = std::fs::remove_dir_all(&take.dir);
            return Ok(());
        }
        if !self.undoable {
            return Err(RecorderError::Session(
                "nothing to discard: the last episode is kept once a new take starts (mark it for deletion instead)"
                    .into(),
            ));
        }
        let last = self.writer.episodes.len().saturating_sub(1) as u64;
        undo_last_commit(&self.cfg.dir)?;
        self.writer = DatasetWriter::open_or_new(&self.cfg.dir, self.cfg.info())?;
        adopt_video_settings(&mut self.writer, &self.cfg.info());
        self.sidecar.episodes.remove(&last);
        self.sidecar.save(&self.cfg.dir)?;
        self.undoable = false;
        let n = self.writer.episodes.len();
        self.tell(
            Level::Warn,
            format!(
                "episode {last} discarded: {} holds {n} episode{} again",
                self.cfg.dir.display(),
                if n == 1 { "" } else { "s" }
            ),
            None,
        );
        Ok(())
    }

    fn apply_deletions(&mut self) -> Result<(), RecorderError> {
        if self.take.is_some() {
            return Err(RecorderError::Session(
                "stop the take before applying deletions".into(),
            ));
        }
        let marked: Vec<u64> = self
            .sidecar
            .episodes
            .iter()
            .filter(|(_, n)| n.marked_delete())
            .map(|(&i, _)| i)
            .collect();
        if marked.is_empty() {
            return Ok(());
        }
        // The edit replaces the dataset folder: the warm encoders' files would go with the old one.
        self.warm = None;
        let shared = self.shared.clone();
        let mut progress = |p: f64| {
            if let Ok(mut s) = shared.lock() {
                s.snapshot.error = None;
                s.snapshot.take_s = 0.0;
                s.snapshot.task = format!("deleting episodes… {:.0} %", p * 100.0);
            }
        };
        crate::dataset::edit::delete_locked(
            &self.cfg.dir,
            &marked,
            None,
            DeleteOptions::default(),
            &mut progress,
        )?;
        self._lock = repair::lock(&self.cfg.dir)?;
        self.writer = DatasetWriter::open_or_new(&self.cfg.dir, self.cfg.info())?;
        adopt_video_settings(&mut self.writer, &self.cfg.info());
        self.sidecar = Sidecar::load(&self.cfg.dir)?;
        self.undoable = false;
        Ok(())
    }

    /// `error`: `Some(e)` sets (or with `None` clears) the error shown; `rows`: rebuild the episode list.
    fn publish(&mut self, error: Option<Option<String>>, rows: bool) {
        let fps = self.cfg.fps as f64;
        let rows: Option<Vec<EpisodeRow>> = rows.then(|| {
            self.writer
                .episodes
                .iter()
                .map(|e| {
                    let note = self
                        .sidecar
                        .episodes
                        .get(&e.episode_index)
                        .cloned()
                        .unwrap_or_default();
                    EpisodeRow {
                        index: e.episode_index,
                        length: e.length,
                        duration_s: e.length as f64 / fps,
                        task: e.tasks.join(" | "),
                        label: note.label.clone(),
                        rate_hz: note.rate_hz.unwrap_or(fps),
                        flags: note.shown_flags(),
                    }
                })
                .collect()
        });
        let (active, frames, take_s, lag) = match &self.take {
            Some(t) => (
                true,
                t.data.len() as u64,
                t.last_t - t.first_t.unwrap_or(t.last_t),
                self.encode_lag.load(Ordering::Relaxed),
            ),
            None => (false, 0, 0.0, 0),
        };
        let queued = self.queued.load(Ordering::Relaxed) as u64;
        // One statvfs a second, on this thread (never the loop's).
        if self
            .free_read
            .is_none_or(|t| t.elapsed().as_secs_f64() >= 1.0)
        {
            self.free_read = Some(std::time::Instant::now());
            self.free_bytes = fs4::available_space(&self.cfg.dir).ok();
        }
        let free_bytes = self.free_bytes;
        if let Ok(mut s) = self.shared.lock() {
            let snap = &mut s.snapshot;
            snap.free_bytes = free_bytes;
            snap.task = self.cfg.task.clone();
            snap.active = active;
            snap.take_frames = frames;
            snap.take_s = take_s;
            snap.encode_lag_frames = lag;
            if let Some(rows) = rows {
                snap.episodes = rows;
            }
            if let Some(e) = error {
                snap.error = e;
            }
            s.stats.max_encode_lag = s.stats.max_encode_lag.max(lag + queued);
            s.stats.dropped_frames = self.dropped.load(Ordering::Relaxed);
        }
    }
}

/// Seconds recorded so far.
fn take_secs(t: &Take) -> f64 {
    t.last_t - t.first_t.unwrap_or(t.last_t)
}

/// The default folder for a session without `--dataset`: `$XDG_DATA_HOME/untether/datasets/<timestamp>`.
pub fn default_dataset_dir(now_unix_s: u64) -> PathBuf {
    let base = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))
        .unwrap_or_else(|| PathBuf::from("."));
    base.join("untether")
        .join("datasets")
        .join(utc_stamp(now_unix_s))
}

/// Creates a fresh, empty default dataset folder for a session started at `now_unix_s`: the timestamped
/// name, or `-2`, `-3`, … after it when that exists already (two sessions started in the same second
/// must never share a folder). `create_dir` is atomic, so concurrent sessions cannot pick the same one.
pub fn reserve_default_dataset_dir(now_unix_s: u64) -> Result<PathBuf, DatasetError> {
    let first = default_dataset_dir(now_unix_s);
    let parent = first
        .parent()
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."));
    std::fs::create_dir_all(&parent).map_err(|e| DatasetError::io("create folder", &parent, e))?;
    for n in 1..1000 {
        let dir = if n == 1 {
            first.clone()
        } else {
            PathBuf::from(format!("{}-{n}", first.display()))
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(DatasetError::io("create folder", &dir, e)),
        }
    }
    Err(DatasetError::invalid(
        &parent,
        "a thousand dataset folders already exist for this second",
        "pass --dataset DIR",
    ))
}

/// `YYYYMMDD-HHMMSS` in UTC.
pub fn utc_stamp(unix_s: u64) -> String {
    let t = i64::try_from(unix_s)
        .ok()
        .and_then(|s| chrono::DateTime::from_timestamp(s, 0))
        .unwrap_or_default();
    t.format("%Y%m%d-%H%M%S").to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamp_known_dates() {
        assert_eq!(utc_stamp(0), "19700101-000000");
        assert_eq!(utc_stamp(951_782_400), "20000229-000000");
        assert_eq!(utc_stamp(1_797_163_200 + 3661), "20261213-130101");
    }
}
