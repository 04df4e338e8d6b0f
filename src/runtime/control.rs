//! The control loop thread: every tick polls the robot, polls and merges the input devices, runs the
//! pure teleop step, sends the commands, executes the effects (recorder, quit), and publishes a console
//! snapshot into a latest-only slot. It never blocks on the UI (try_lock; a busy slot skips one publish),
//! the recorder (its sink never blocks) or the trace (a channel to a writer thread).
//! Every exit path — quit, stop, Ctrl-C / SIGTERM, the input script ending, a panic inside the tick —
//! ends in `robot.hold()` and `RecorderCommand::Finalize`.

use crate::dataset::sidecar::EpisodeLabel;
use crate::input::gesture::{TapConfig, TapTemplate};
use crate::input::{InputDevice, InputMerge};
use crate::kinematics::ArmModel;
use crate::robot::{CameraFrame, Robot, RobotState};
use crate::runtime::clock::{raise_loop_priority, Clock, LoopPriority, Scheduler};
use crate::runtime::preview::LatestSlot;
use crate::runtime::stats::PeriodStats;
use crate::runtime::{
    ConsoleSnapshot, RecorderCommand, RecorderSink, RecordingSnapshot, TakeOutcome, TickRecord,
};
use crate::teleop as core;
use crate::teleop::cues::{Cue, CueEvent, CueWatch};
use crate::teleop::{
    ArmCalibration, ArmCommand, Commands, CoreAction, Effect, Feedback, InputMode, InputSnapshot,
    JointEffort, Level, Message, Side, StencilPoints, TakeVerdict, TeleopConfig, TeleopStatus,
    WrenchReading,
};
use crossbeam_channel::{Receiver, Sender};
use nalgebra::Vector6;
use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Operator messages kept for the console.
pub const MESSAGE_LOG_LEN: usize = 300;

#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error("the {robot} robot reported no state for both arms within {waited_s:.1} s (is the robot driver running?)")]
    NoArmState { robot: String, waited_s: f64 },
    #[error("teleop core: {0}")]
    Core(String),
    #[error("cannot start the control loop thread: {0}")]
    Thread(std::io::Error),
    #[error("the control loop thread ended before it started")]
    DiedAtStart,
    #[error("cannot install the Ctrl-C / SIGTERM / SIGHUP handler: {0}")]
    Signal(std::io::Error),
}

/// Commands into the loop, from the console or the app. Applied at the start of the next tick.
#[derive(Debug, Clone, PartialEq)]
pub enum LoopCommand {
    /// A one-shot action, added to this tick's input (as if a device had sent it).
    Action(CoreAction),
    /// Forwarded to the recorder (`SetTask` also changes the task of episodes started by the core).
    Recorder(RecorderCommand),
    /// End the session: hold the robot, finalize the recorder.
    Quit,
}

/// Why the loop ended.
#[derive(Debug, Clone, PartialEq)]
pub enum ExitReason {
    /// The operator quit (PS held, or `LoopCommand::Quit`).
    Quit,
    /// `RuntimeHandle::stop`, or Ctrl-C / SIGTERM.
    Stopped,
    /// An input device ended the session (a script's end).
    InputEnded,
    /// The tick panicked; the robot was held and the recorder finalized anyway.
    Panicked(String),
}

#[derive(Debug, Clone)]
pub struct LoopExit {
    pub reason: ExitReason,
    pub stats: crate::runtime::LoopStats,
    /// Every measured period (s), when `RuntimeParts::keep_periods` was set (benchmarks).
    pub periods: Option<Vec<f64>>,
    /// Every tick's compute time (s: robot poll to snapshot publish), with `keep_periods`.
    pub compute: Option<Vec<f64>>,
    /// The observer's failure (e.g. the trace file could not be written), if any.
    pub observer_error: Option<String>,
    /// How the loop thread was scheduled (`None` on a simulated clock, or when not asked to raise it).
    pub priority: Option<LoopPriority>,
    /// What the recorder lost or failed to save in this session (a full disk, a failed commit), one
    /// line each; empty when every take was saved or there was no recorder.
    pub recorder_problems: Vec<String>,
}

/// What one tick did, for observers such as the headless trace writer.
pub struct TickView<'a> {
    /// 0-based tick number and the loop time the tick ran at (s).
    pub tick: u64,
    pub t: f64,
    pub input: &'a InputSnapshot,
    pub status: &'a TeleopStatus,
    pub commands: &'a Commands,
    pub robot: &'a RobotState,
    /// FK of the measured joints, per arm, when the robot reports them.
    pub ee_meas: [Option<[f64; 3]>; 2],
    /// The joints the backend actually commanded this tick, per arm (`None`: refused or not sent).
    pub sent: [Option<[f64; 6]>; 2],
    /// Contacts the robot reports (the simulator: `"left-right"`, `"left-table"`, …).
    pub contacts: &'a [String],
}

/// Sees every tick. Runs on the loop thread: must be quick and must not block (send to a thread).
pub trait TickObserver: Send {
    fn on_tick(&mut self, tick: &TickView);
    /// The exit hold: what `Robot::hold` commanded at loop time `t`, per arm. Called once on every exit
    /// path, after the last tick and before `finish`.
    fn on_hold(&mut self, _t: f64, _held: &[Option<ArmCommand>; 2]) {}
    /// Called after the loop ended and the robot was held; returns an error text if output was lost.
    fn finish(&mut self) -> Option<String> {
        None
    }
}

/// Everything the loop needs. Build with `RuntimeParts::new` and set the optional parts.
pub struct RuntimeParts {
    pub robot: Box<dyn Robot>,
    pub devices: Vec<Box<dyn InputDevice>>,
    pub recorder: Option<Box<dyn RecorderSink>>,
    pub cfg: TeleopConfig,
    pub arm: ArmModel,
    pub clock: Box<dyn Clock>,
    /// Language task for episodes the core starts.
    pub task: String,
    /// The raw input log (`runtime::inputlog`): one line per tick, sent (never blocking) to its writer.
    pub input_log: Option<Sender<super::inputlog::LogTick>>,
    pub observer: Option<Box<dyn TickObserver>>,
    /// Copy the robot's latest camera frames into the handle every tick (`RuntimeHandle::frames`).
    pub publish_frames: bool,
    /// Keep every period for `LoopExit::periods`.
    pub keep_periods: bool,
    /// On the wall clock, try to run the loop thread at real-time priority (default true).
    pub raise_priority: bool,
    /// Pad (default) or a tracker mapping (`--input tracker`).
    pub input_mode: InputMode,
    /// The operator's saved human-mapping calibration per arm.
    pub calibration: [Option<ArmCalibration>; 2],
    /// The operator's saved stencil (Drive mode).
    pub stencil: Option<StencilPoints>,
    /// Where accepted calibrations (`Effect::SaveCalibration`, `Effect::SaveStencil`) go to be saved
    /// (a channel to a thread off the loop).
    pub calibration_sink: Option<Sender<Effect>>,
    /// Tracker mode: the foot-tap detector's tunables and the operator's saved (tested) template, for
    /// every device that carries the foot sensor (`InputDevice::tap_setup`).
    pub tap: Option<(TapConfig, Option<TapTemplate>)>,
    /// Where the cues of each tick go (`teleop::cues`: found on the loop, microseconds; played off it
    /// by a thread). try_send: a full channel drops a cue, never a tick.
    pub cues: Option<Sender<CueEvent>>,
    /// Refuse to start a take without a task (the console: an empty task trains language-conditioned
    /// policies on empty prompts). Headless scripts may record without one.
    pub require_task: bool,
    /// How the refusal tells the operator to give a task: the pad's task-list chord and the key of the
    /// task editor, as the keymap binds them (None: not bound; the message then does not name it).
    pub task_hints: TaskHints,
    /// `untether resim`: the tasks the recorded session's console set, by tick, taken up at that tick
    /// as if typed again.
    pub tasks_at: std::collections::BTreeMap<u64, String>,
    /// `untether replay`: the episode the core replays from the first tick (`teleop::replay`).
    pub replay: Option<crate::teleop::replay::ReplayPlan>,
}

/// The controls a refused take names (see `RuntimeParts::task_hints`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TaskHints {
    /// "R2 + D-pad ↑/↓".
    pub pad: Option<String>,
    /// "E".
    pub key: Option<String>,
}

impl TaskHints {
    /// Why a take did not start for want of a task, and how to give one; `pad_list`: a task list is
    /// configured, so the pad can choose.
    pub fn no_task_message(&self, pad_list: bool) -> String {
        let why = "an empty task trains language-conditioned policies on empty prompts";
        let how = match (
            self.pad.as_deref().filter(|_| pad_list),
            self.key.as_deref(),
        ) {
            (Some(p), Some(k)) => {
                format!("choose one with {p} (the task list) or press {k} to type it")
            }
            (Some(p), None) => format!("choose one with {p} (the task list)"),
            (None, Some(k)) => format!("press {k} to give it one"),
            (None, None) => "give it one with --task".to_string(),
        };
        format!("Not recording: the take has no task; {how} ({why})")
    }
}

impl RuntimeParts {
    /// Wall clock, no devices, no recorder, no observer.
    pub fn new(robot: Box<dyn Robot>, cfg: TeleopConfig, arm: ArmModel) -> Self {
        RuntimeParts {
            robot,
            devices: Vec::new(),
            recorder: None,
            cfg,
            arm,
            clock: Box::new(crate::runtime::clock::WallClock::new()),
            task: String::new(),
            input_log: None,
            observer: None,
            publish_frames: false,
            keep_periods: false,
            raise_priority: true,
            input_mode: InputMode::Pad,
            calibration: [None; 2],
            stencil: None,
            calibration_sink: None,
            tap: None,
            cues: None,
            require_task: false,
            task_hints: TaskHints::default(),
            tasks_at: Default::default(),
            replay: None,
        }
    }
}

type Slot<T> = Arc<Mutex<T>>;

/// Hands an accepted calibration, stencil or tap template to the operator file's saver. try_send: a
/// full or closed channel never holds up the loop (the operator is told it is used but not saved).
fn to_saver(sink: &Option<Sender<Effect>>, e: Effect, msgs: &mut Vec<Message>) {
    if let Some(tx) = sink {
        if tx.try_send(e).is_err() {
            msgs.push(Message {
                level: Level::Warn,
                text: "the calibration could not be handed to the saver: it is used, but not saved"
                    .into(),
            });
        }
    }
}

/// The running loop. Dropping the handle stops the loop and waits for it (the robot is held).
pub struct RuntimeHandle {
    snapshot: Slot<Arc<ConsoleSnapshot>>,
    frames: Arc<LatestSlot<Vec<Arc<CameraFrame>>>>,
    tx: Sender<LoopCommand>,
    stop: Arc<AtomicBool>,
    /// Set once the loop's exit hold was sent to the robot (a forced exit waits for it).
    held: Arc<AtomicBool>,
    /// Set once the loop thread has held the robot and finished the recorder and the observer.
    done: Arc<AtomicBool>,
    thread: Option<JoinHandle<LoopExit>>,
}

impl RuntimeHandle {
    /// The latest published snapshot (cheap: shared). Never blocks the loop.
    pub fn snapshot(&self) -> Arc<ConsoleSnapshot> {
        match self.snapshot.lock() {
            Ok(g) => g.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }

    /// The latest camera frames (when `publish_frames` was set), in `Robot::cameras()` order.
    pub fn frames(&self) -> Vec<Arc<CameraFrame>> {
        self.frames.peek().unwrap_or_default()
    }

    /// The slot the loop offers the latest camera frames to (when `publish_frames` was set): the
    /// console's preview thread reads it (`runtime::preview`).
    pub fn frame_slot(&self) -> Arc<LatestSlot<Vec<Arc<CameraFrame>>>> {
        self.frames.clone()
    }

    /// Queue a command for the next tick. Never blocks.
    pub fn send(&self, cmd: LoopCommand) {
        // The loop drains the channel every tick; a send after it ended has nowhere to go and no effect.
        let _ = self.tx.send(cmd);
    }

    /// A sender for other threads (input threads, the UI's event thread).
    pub fn sender(&self) -> Sender<LoopCommand> {
        self.tx.clone()
    }

    /// Ask the loop to stop after the current tick.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    /// The flag `stop` sets (for signal handlers).
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    /// Ctrl-C, SIGTERM and SIGHUP (a dropped SSH session, the likeliest end of a console session)
    /// stop the loop in order (hold, finalize). A second Ctrl-C or SIGTERM while stopping exits at
    /// once with status 130, for a loop that cannot stop; SIGHUP never does, because a hang-up
    /// usually arrives twice (from the shell and from the terminal) and must not skip the hold.
    pub fn stop_on_signals(&self) -> Result<(), RuntimeError> {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        // The first signal stops the loop in order (hold, finalize). A second one (`timeout` and a
        // terminal both send two) changes nothing: it may not skip the hold. A third forces the exit,
        // once the hold was sent (or after 2 s without it: the loop is stuck).
        let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])
            .map_err(RuntimeError::Signal)?;
        let (stop, held, done) = (self.stop.clone(), self.held.clone(), self.done.clone());
        std::thread::Builder::new()
            .name("untether-signals".into())
            .spawn(move || {
                let mut n = 0u32;
                for _ in signals.forever() {
                    n += 1;
                    stop.store(true, Ordering::SeqCst);
                    if n == 1 {
                        // The loop stops in order by itself; should the thread that waits for it
                        // never return (the console's terminal reader can spin on a tty that hung up
                        // mid-read), the process still ends once the loop is done.
                        let done = done.clone();
                        let _ = std::thread::Builder::new()
                            .name("untether-exit-watch".into())
                            .spawn(move || {
                                exit_when_stuck(&done, EXIT_GRACE, || {
                                    force_exit();
                                })
                            });
                    }
                    if n >= 3 {
                        let t0 = Instant::now();
                        while !held.load(Ordering::SeqCst) && t0.elapsed() < Duration::from_secs(2)
                        {
                            std::thread::sleep(Duration::from_millis(5));
                        }
                        force_exit();
                    }
                }
            })
            .map_err(RuntimeError::Thread)?;
        Ok(())
    }

    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Wait for the loop to end (it ends by itself on quit, a script's end, or `stop`).
    pub fn join(mut self) -> LoopExit {
        self.join_inner()
    }

    fn join_inner(&mut self) -> LoopExit {
        let stats = self.snapshot().loop_stats;
        let Some(t) = self.thread.take() else {
            return LoopExit {
                reason: ExitReason::Stopped,
                stats,
                periods: None,
                compute: None,
                observer_error: None,
                priority: None,
                recorder_problems: Vec::new(),
            };
        };
        t.join().unwrap_or_else(|e| LoopExit {
            reason: ExitReason::Panicked(panic_text(&*e)),
            stats,
            periods: None,
            compute: None,
            observer_error: None,
            priority: None,
            recorder_problems: Vec::new(),
        })
    }
}

impl Drop for RuntimeHandle {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.stop();
            self.join_inner();
        }
    }
}

fn panic_text(e: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = e.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = e.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".into()
    }
}

/// The third signal: out now (130, as a signal exit), the hold already sent.
#[expect(
    clippy::exit,
    reason = "the operator asked three times; the hold was sent first"
)]
fn force_exit() -> ! {
    std::process::exit(130)
}

/// How long the process may go on after a signal once the loop is done (the robot held, the recorder
/// and observer finished): the console restores the terminal and prints its summary well within it.
const EXIT_GRACE: Duration = Duration::from_secs(20);

/// After a signal: waits until the loop is `done`, then `grace` more, then calls `exit` (the process
/// exits first whenever its main thread returns in time).
fn exit_when_stuck(done: &AtomicBool, grace: Duration, exit: impl FnOnce()) {
    while !done.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(grace);
    exit();
}

/// Start the control loop on its own thread. Returns once the first tick has run and published its
/// snapshot, or with the error that kept the loop from starting (no robot state, core refused).
pub fn spawn(parts: RuntimeParts) -> Result<RuntimeHandle, RuntimeError> {
    let (tx, rx) = crossbeam_channel::unbounded();
    let (init_tx, init_rx) = crossbeam_channel::bounded(1);
    let stop = Arc::new(AtomicBool::new(false));
    let held = Arc::new(AtomicBool::new(false));
    let done = Arc::new(AtomicBool::new(false));
    let frames: Arc<LatestSlot<Vec<Arc<CameraFrame>>>> = Arc::new(LatestSlot::new());
    let shared = Shared {
        frames: frames.clone(),
        stop: stop.clone(),
        held: held.clone(),
        done: done.clone(),
    };
    let thread = std::thread::Builder::new()
        .name("control-loop".into())
        .spawn(move || run_thread(parts, rx, shared, init_tx))
        .map_err(RuntimeError::Thread)?;
    match init_rx.recv() {
        Ok(Ok(slot)) => Ok(RuntimeHandle {
            snapshot: slot,
            frames,
            tx,
            stop,
            held,
            done,
            thread: Some(thread),
        }),
        Ok(Err(e)) => {
            let _ = thread.join();
            Err(e)
        }
        Err(_) => {
            let _ = thread.join();
            Err(RuntimeError::DiedAtStart)
        }
    }
}

struct Shared {
    frames: Arc<LatestSlot<Vec<Arc<CameraFrame>>>>,
    stop: Arc<AtomicBool>,
    held: Arc<AtomicBool>,
    done: Arc<AtomicBool>,
}

type InitResult = Result<Slot<Arc<ConsoleSnapshot>>, RuntimeError>;

fn run_thread(
    mut parts: RuntimeParts,
    rx: Receiver<LoopCommand>,
    shared: Shared,
    init_tx: Sender<InitResult>,
) -> LoopExit {
    let mut stats = PeriodStats::new(parts.keep_periods);
    let priority = (parts.raise_priority && parts.clock.is_wall()).then(raise_loop_priority);
    let result = catch_unwind(AssertUnwindSafe(|| {
        run_loop(
            &mut parts,
            &rx,
            &shared,
            &init_tx,
            &mut stats,
            priority.as_ref(),
        )
    }));
    // Every exit path: hold the robot, finalize the recorder, flush the observer.
    let held = catch_unwind(AssertUnwindSafe(|| parts.robot.hold()));
    if let (Ok(h), Some(o)) = (&held, parts.observer.as_mut()) {
        let t = parts.clock.now();
        let _ = catch_unwind(AssertUnwindSafe(|| o.on_hold(t, h)));
    }
    // A third signal may end the process from here on: the robot has its hold.
    shared.held.store(true, Ordering::SeqCst);
    let recorder_problems = match &mut parts.recorder {
        Some(r) => catch_unwind(AssertUnwindSafe(|| r.finish()))
            .unwrap_or_else(|p| vec![format!("the recorder panicked: {}", panic_text(&*p))]),
        None => Vec::new(),
    };
    let observer_error = parts
        .observer
        .as_mut()
        .and_then(|o| catch_unwind(AssertUnwindSafe(|| o.finish())).unwrap_or(None));
    let reason = match result {
        Ok(Ok(reason)) => reason,
        Ok(Err(e)) => {
            let _ = init_tx.send(Err(e));
            ExitReason::Stopped
        }
        Err(p) => ExitReason::Panicked(panic_text(&*p)),
    };
    let reason = match (reason, held) {
        (ExitReason::Panicked(s), _) => ExitReason::Panicked(s),
        (r, Ok(_)) => r,
        (_, Err(p)) => ExitReason::Panicked(format!("robot.hold(): {}", panic_text(&*p))),
    };
    shared.done.store(true, Ordering::SeqCst);
    LoopExit {
        reason,
        stats: stats.stats(),
        periods: stats.all_periods().map(|p| p.to_vec()),
        compute: stats.all_compute().map(|p| p.to_vec()),
        observer_error,
        priority,
        recorder_problems,
    }
}

fn ee_of(arm: &ArmModel, q: &[f64; 6]) -> [f64; 3] {
    let t = arm.fk(&Vector6::from_column_slice(q));
    [t[(0, 3)], t[(1, 3)], t[(2, 3)]]
}

/// Wait (polling) until the robot reports both arms; the simulator does at once, a ROS robot once its
/// joint_states arrive.
fn first_state(parts: &mut RuntimeParts) -> Result<RobotState, RuntimeError> {
    let started = Instant::now();
    loop {
        let s = parts.robot.poll(parts.clock.now());
        if s.arms.iter().all(|a| a.is_some()) {
            return Ok(s);
        }
        let waited_s = started.elapsed().as_secs_f64();
        if waited_s > parts.cfg.safety.first_state_timeout_s {
            return Err(RuntimeError::NoArmState {
                robot: parts.robot.name().to_string(),
                waited_s,
            });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn run_loop(
    parts: &mut RuntimeParts,
    rx: &Receiver<LoopCommand>,
    shared: &Shared,
    init_tx: &Sender<InitResult>,
    stats: &mut PeriodStats,
    priority: Option<&LoopPriority>,
) -> Result<ExitReason, RuntimeError> {
    let s0 = first_state(parts)?;
    let initial_q = [0, 1].map(|i| s0.arms[i].map_or([0.0; 6], |a| a.q));
    let initial_g = [0, 1].map(|i| s0.arms[i].map_or(0.0, |a| a.gripper));
    let start = parts.clock.now();
    let mut state = core::TeleopState::new(
        parts.cfg.clone(),
        parts.arm.clone(),
        initial_q,
        initial_g,
        start,
    )
    .map_err(|e| RuntimeError::Core(e.to_string()))?;
    state.set_has_recorder(parts.recorder.is_some());
    state.set_input_mode(parts.input_mode);
    state.set_task(&parts.task);
    for side in Side::BOTH {
        state.set_calibration(side, parts.calibration[side.index()]);
    }
    if let Err(why) = state.set_stencil(parts.stencil) {
        return Err(RuntimeError::Core(format!(
            "the operator's saved stencil: {why}; calibrate it again in the console (S)"
        )));
    }
    if let Some(plan) = parts.replay.take() {
        state
            .start_replay(plan)
            .map_err(|e| RuntimeError::Core(format!("replay refused: {e}")))?;
    }
    if let Some((cfg, template)) = &parts.tap {
        for d in parts.devices.iter_mut() {
            d.tap_setup(*cfg, template.clone());
        }
    }
    let dt = parts.cfg.dt();
    let mut merger = InputMerge::new(&parts.cfg.input);
    let mut sched = Scheduler::new(start, dt);
    let mut log: VecDeque<(f64, Message)> = VecDeque::with_capacity(MESSAGE_LOG_LEN);
    if let Some(p) = priority {
        let level = match p {
            LoopPriority::Normal(_) => Level::Warn,
            _ => Level::Info,
        };
        log.push_back((
            start,
            Message {
                level,
                text: format!("control loop at {p}"),
            },
        ));
    }
    let mut slot: Option<Slot<Arc<ConsoleSnapshot>>> = None;
    let mut tick: u64 = 0;
    let mut warned_no_recorder = false;
    let mut cue_watch = CueWatch::default();
    // The episode index of the take in progress (for "recording episode 12", "episode 12 saved").
    let mut take_episode: Option<u64> = None;
    // Takes started (`Start` sent), to match the recorder's notices to the take they end.
    let mut takes_sent: u64 = 0;
    let mut input_log = super::inputlog::LogState::default();
    // The last joints each arm was actually sent (the robot's goal until the next one arrives).
    let mut last_sent: [Option<[f64; 6]>; 2] = [None; 2];
    let wall = parts.clock.is_wall();
    loop {
        sched.wait(parts.clock.as_mut());
        let now = parts.clock.now();
        let work = Instant::now();
        stats.tick_started(if wall { now } else { sched.deadline() - dt });

        let robot_state = parts.robot.poll(now);
        // The wrist F/T per arm: the robot's sensor, else a headless script's wrench lines.
        let script_wrench = parts
            .devices
            .iter()
            .map(|d| d.wrench(now))
            .fold([None, None], |acc, w| [acc[0].or(w[0]), acc[1].or(w[1])]);
        let feedback = Feedback {
            q_meas: [0, 1].map(|i| robot_state.arms[i].map(|a| a.q)),
            gripper_meas: [0, 1].map(|i| robot_state.arms[i].map(|a| a.gripper)),
            robot_stale: robot_state
                .arms
                .iter()
                .any(|a| a.is_none_or(|a| now - a.stamp > parts.cfg.safety.robot_stale_s))
                || parts.robot.stale(now).is_some(),
            wrench: [0, 1].map(|i| {
                robot_state.wrench[i]
                    .map(|w| WrenchReading {
                        force: w.force,
                        torque: w.torque,
                        age_s: now - w.stamp,
                    })
                    .or(script_wrench[i])
            }),
            effort: [0, 1].map(|i| {
                robot_state.arms[i].map(|a| JointEffort {
                    effort: a.effort,
                    dq: a.dq,
                })
            }),
        };
        let snaps: Vec<InputSnapshot> = parts.devices.iter_mut().map(|d| d.snapshot(now)).collect();
        // What reached the tracker source since its last snapshot (the first device with one, as the
        // merge takes its sensors): the input log keeps it for re-runs. Taken every tick (bounded).
        let mut sensor_log = None;
        for d in parts.devices.iter_mut() {
            let l = d.take_tracker_log();
            if sensor_log.is_none() {
                sensor_log = l;
            }
        }
        let mut input = merger.merge(&snaps, now);

        let mut quit = false;
        // A task typed in the console this tick (the input log keeps it: the pad's task choices go on
        // from it, so a re-run needs it at its tick).
        let mut typed_task: Option<String> = None;
        let replayed = parts
            .tasks_at
            .remove(&tick)
            .map(|t| LoopCommand::Recorder(RecorderCommand::SetTask(t)));
        for cmd in replayed.into_iter().chain(rx.try_iter()) {
            match cmd {
                LoopCommand::Action(a) => input.actions.push(a),
                LoopCommand::Recorder(rc) => {
                    if let RecorderCommand::SetTask(t) = &rc {
                        parts.task = t.clone();
                        state.set_task(t);
                        typed_task = Some(t.clone());
                    }
                    if let Some(r) = &mut parts.recorder {
                        r.send(rc);
                    }
                }
                LoopCommand::Quit => quit = true,
            }
        }

        let (commands, mut status) = core::step(&mut state, &input, &feedback, now);

        // What the backend actually sent (it may clamp or refuse): that is the recorded action.
        let mut sent = [None; 2];
        for side in Side::BOTH {
            let i = side.index();
            let c = &commands.arms[i];
            sent[i] = parts.robot.command_arm(side, &c.q);
            if let Some(q) = sent[i] {
                last_sent[i] = Some(q);
            }
            parts.robot.command_gripper(side, c.gripper);
        }
        parts.robot.command_base(commands.base.v, commands.base.w);

        // The backend's own notices (ROS: stale / recovered streams, refused commands).
        let mut runtime_msgs = parts.robot.take_messages();
        // The runtime took the core out of recording this tick (for the input log's replay).
        let mut rec_off = false;
        let mut faults = Vec::new();
        // Faults a headless script injects (docs/HEADLESS.md); a robot that cannot simulate them says so.
        for d in parts.devices.iter_mut() {
            for fault in d.take_faults() {
                faults.push(fault);
                if let Err(text) = parts.robot.inject(&fault) {
                    runtime_msgs.push(Message {
                        level: Level::Warn,
                        text,
                    });
                }
            }
        }
        let mut tap_saves = Vec::new();
        // A take refused for want of a task (cued: the operator at the robot hears why nothing started).
        let mut no_task = false;
        for e in &commands.effects {
            let rc = match e {
                Effect::StartEpisode
                    if parts.require_task
                        && parts.recorder.is_some()
                        && parts.task.trim().is_empty() =>
                {
                    // No take without a task: the core's recording flag goes back down below.
                    state.set_recording(false);
                    status.recording = false;
                    rec_off = true;
                    let pad_list = !parts.cfg.recording.tasks.is_empty();
                    runtime_msgs.push(Message {
                        level: Level::Warn,
                        text: parts.task_hints.no_task_message(pad_list),
                    });
                    no_task = true;
                    None
                }
                Effect::StartEpisode => Some(RecorderCommand::Start {
                    task: parts.task.clone(),
                }),
                Effect::StopEpisode => Some(RecorderCommand::Stop),
                Effect::DiscardEpisode => Some(RecorderCommand::Discard),
                Effect::Quit => {
                    quit = true;
                    None
                }
                Effect::Tap(cmd) => {
                    for d in parts.devices.iter_mut() {
                        d.tap(*cmd, now);
                    }
                    // A test that passed leaves its template to save.
                    for d in parts.devices.iter_mut() {
                        if let Some(t) = d.take_tap_template() {
                            tap_saves.push(Effect::SaveTapTemplate(
                                t.samples.iter().map(|s| [s.t, s.z, s.o]).collect(),
                            ));
                        }
                    }
                    None
                }
                Effect::SaveCalibration(..)
                | Effect::SaveStencil(_)
                | Effect::SaveTapTemplate(_) => {
                    to_saver(&parts.calibration_sink, e.clone(), &mut runtime_msgs);
                    None
                }
                Effect::SetTask { task, .. } => {
                    // The takes that follow; the recorder shows it (nothing to warn about without one).
                    parts.task = task.clone();
                    if let Some(r) = &mut parts.recorder {
                        r.send(RecorderCommand::SetTask(task.clone()));
                    }
                    None
                }
                Effect::LabelEpisode { episode, verdict } => {
                    // The one store review reads: the label, and the deletion mark (the last verdict
                    // wins, so each verdict sets both).
                    if let Some(r) = &mut parts.recorder {
                        r.send(RecorderCommand::Label {
                            episode: *episode,
                            label: match verdict {
                                TakeVerdict::Success => EpisodeLabel::Success,
                                TakeVerdict::Failure => EpisodeLabel::Failure,
                                TakeVerdict::Delete => EpisodeLabel::Clear,
                            },
                        });
                    }
                    Some(RecorderCommand::MarkDelete {
                        episode: *episode,
                        marked: *verdict == TakeVerdict::Delete,
                    })
                }
            };
            match (rc, &mut parts.recorder) {
                (Some(rc), Some(r)) => {
                    if matches!(rc, RecorderCommand::Start { .. }) {
                        takes_sent += 1;
                    }
                    r.send(rc)
                }
                (Some(_), None) if !warned_no_recorder => {
                    warned_no_recorder = true;
                    runtime_msgs.push(Message {
                        level: Level::Warn,
                        text:
                            "no dataset configured: nothing is recorded (start with --dataset DIR)"
                                .into(),
                    });
                }
                _ => {}
            }
        }
        for e in tap_saves {
            to_saver(&parts.calibration_sink, e, &mut runtime_msgs);
        }
        // The recorder's own news: a take it had to end (a full disk, a dead encoder) takes the core out
        // of recording at once, so nothing shows ● REC while nothing is written.
        // What became of each take that ended (saved or not) is cued below, and a saved one opens
        // the core's label window on the next tick.
        let mut outcomes = Vec::new();
        if let Some(r) = &mut parts.recorder {
            for n in r.take_notices() {
                if n.ended_take == Some(takes_sent) && status.recording {
                    state.set_recording(false);
                    status.recording = false;
                    rec_off = true;
                }
                if let Some(o) = n.outcome {
                    state.take_answered(match o {
                        TakeOutcome::Saved { episode } => Some(episode),
                        TakeOutcome::NotSaved => None,
                    });
                    outcomes.push(o);
                }
                if !n.text.is_empty() {
                    runtime_msgs.push(Message {
                        level: n.level,
                        text: n.text,
                    });
                }
            }
        }
        if let Some(tx) = &parts.input_log {
            let answers = outcomes
                .iter()
                .map(|o| match o {
                    TakeOutcome::Saved { episode } => Some(*episode),
                    TakeOutcome::NotSaved => None,
                })
                .collect();
            let events = super::inputlog::LogTick {
                faults,
                wrench: script_wrench,
                rec_off,
                answers,
                task: typed_task,
                sensors: sensor_log,
                ..Default::default()
            };
            let _ = tx.send(input_log.line(tick, now, &input, events));
        }
        if status.recording {
            if let Some(r) = &mut parts.recorder {
                let frames = parts.robot.latest_frames();
                r.send(RecorderCommand::Frame(Box::new(tick_record(
                    &parts.arm,
                    TickInputs {
                        tick,
                        t: now,
                        state: &robot_state,
                        commands: &commands,
                        sent: last_sent,
                        robot_stale: feedback.robot_stale,
                        status: &status,
                    },
                    frames,
                ))));
            }
        }

        for m in commands.messages.iter().chain(&runtime_msgs) {
            if log.len() == MESSAGE_LOG_LEN {
                log.pop_front();
            }
            log.push_back((now, m.clone()));
        }
        let ee_meas = [0, 1].map(|i| feedback.q_meas[i].map(|q| ee_of(&parts.arm, &q)));
        if let Some(o) = &mut parts.observer {
            let contacts = parts.robot.contacts();
            let mut all = commands.clone();
            all.messages.extend(runtime_msgs.iter().cloned());
            o.on_tick(&TickView {
                tick,
                t: now,
                input: &input,
                status: &status,
                commands: &all,
                robot: &robot_state,
                ee_meas,
                sent,
                contacts: &contacts,
            });
        }

        if let Some(tx) = &parts.cues {
            let cfg = &parts.cfg.cues;
            let mut events = cue_watch.status(cfg, &status);
            // A stop is cued when the recorder says what became of the take (a take refused as too
            // slow, or lost, is not "saved"); a discard at once.
            for e in &commands.effects {
                match e {
                    Effect::DiscardEpisode => {
                        events.extend(cue_watch.take(cfg, false, take_episode, now))
                    }
                    Effect::LabelEpisode { episode, verdict } => {
                        events.extend(cue_watch.verdict(cfg, *verdict, *episode, now))
                    }
                    Effect::SetTask { index, task } => {
                        events.extend(cue_watch.task(cfg, *index, task, now))
                    }
                    _ => {}
                }
            }
            if no_task {
                let pad_list = !parts.cfg.recording.tasks.is_empty();
                events.extend(cue_watch.no_task(cfg, pad_list, now));
            }
            for o in &outcomes {
                events.extend(match o {
                    TakeOutcome::Saved { episode } => {
                        cue_watch.take(cfg, true, Some(*episode), now)
                    }
                    TakeOutcome::NotSaved => cue_watch.take(cfg, false, take_episode, now),
                });
            }
            for mut ev in events {
                if ev.cue == Cue::RecordingStarted {
                    take_episode = parts
                        .recorder
                        .as_ref()
                        .map(|r| r.snapshot().episodes.len() as u64);
                    ev.episode = take_episode;
                }
                let _ = tx.try_send(ev);
            }
        }

        let ended = parts.devices.iter().any(|d| d.ended());
        stats.tick_finished(work.elapsed().as_secs_f64(), sched.overruns());
        let snap = Arc::new(ConsoleSnapshot {
            robot: parts.robot.name().to_string(),
            status,
            loop_stats: stats.stats(),
            devices: parts.devices.iter().map(|d| d.status()).collect(),
            health: parts.robot.health(now),
            recording: parts
                .recorder
                .as_ref()
                .map_or_else(RecordingSnapshot::default, |r| r.snapshot()),
            messages: log.iter().cloned().collect(),
        });
        match &slot {
            Some(s) => {
                if let Ok(mut g) = s.try_lock() {
                    *g = snap;
                }
            }
            None => {
                let s = Arc::new(Mutex::new(snap));
                slot = Some(s.clone());
                let _ = init_tx.send(Ok(s));
            }
        }
        if parts.publish_frames {
            // Never waits: a reader holding the slot makes this tick skip its offer.
            shared.frames.offer(parts.robot.latest_frames());
        }
        tick += 1;

        if quit {
            return Ok(ExitReason::Quit);
        }
        if ended {
            return Ok(ExitReason::InputEnded);
        }
        if shared.stop.load(Ordering::SeqCst) {
            return Ok(ExitReason::Stopped);
        }
    }
}

/// What one dataset frame is made of, besides the camera frames.
struct TickInputs<'a> {
    tick: u64,
    t: f64,
    state: &'a RobotState,
    commands: &'a Commands,
    /// The joints each arm was last actually sent (`None`: nothing sent yet: the robot holds where it is).
    sent: [Option<[f64; 6]>; 2],
    robot_stale: bool,
    status: &'a TeleopStatus,
}

/// One dataset frame: measured state (6 joints, wrapped into the joint ranges like the command, and the
/// normalised gripper per arm), velocities, efforts, the action the robot was actually sent in the same
/// layout, base command and odometry, whether the robot's state was stale, and the latest camera frames.
fn tick_record(arm: &ArmModel, k: TickInputs, frames: Vec<Arc<CameraFrame>>) -> TickRecord {
    let g = &arm.gripper;
    let span = g.open - g.closed;
    let (s, c) = (k.state, k.commands);
    let mut rec = TickRecord {
        t: k.t,
        tick: k.tick,
        state: [0.0; 14],
        velocity: [0.0; 14],
        effort: [0.0; 14],
        action: [0.0; 14],
        base_cmd: [c.base.v as f32, c.base.w as f32],
        base_odom: s.base.map_or([0.0; 2], |b| [b.v as f32, b.w as f32]),
        robot_stale: k.robot_stale,
        teleop: super::record::teleop_vector(k.status),
        frames,
    };
    for i in 0..2 {
        let o = 7 * i;
        let measured = s.arms[i].map(|a| {
            let w = arm.limits.wrap_measured(&Vector6::from_column_slice(&a.q));
            std::array::from_fn::<f64, 6, _>(|j| w[j])
        });
        if let (Some(a), Some(q)) = (s.arms[i], measured) {
            for (j, qj) in q.iter().enumerate() {
                rec.state[o + j] = *qj as f32;
                rec.velocity[o + j] = a.dq[j] as f32;
                rec.effort[o + j] = a.effort[j] as f32;
            }
            rec.state[o + 6] = g.normalise(a.gripper) as f32;
            rec.velocity[o + 6] = (a.gripper_dq / span) as f32;
            rec.effort[o + 6] = a.gripper_effort as f32;
        }
        let action = k.sent[i].or(measured).unwrap_or(c.arms[i].q);
        for (slot, x) in rec.action[o..o + 6].iter_mut().zip(action) {
            *slot = x as f32;
        }
        rec.action[o + 6] = g.normalise(c.arms[i].gripper) as f32;
    }
    rec
}

#[cfg(test)]
mod tests {
    /// After a signal a stuck main thread cannot keep the process alive: the exit comes only once the
    /// loop is done (the robot held, the recorder finished) and the grace has passed.
    #[test]
    fn a_stuck_exit_is_forced_only_after_the_loop_is_done_and_its_grace() {
        use std::sync::Mutex as M;
        let done = Arc::new(AtomicBool::new(false));
        let fired: Arc<M<Option<Instant>>> = Arc::new(M::new(None));
        let (d, f) = (done.clone(), fired.clone());
        let grace = Duration::from_millis(150);
        let t = std::thread::spawn(move || {
            exit_when_stuck(&d, grace, || *f.lock().unwrap() = Some(Instant::now()))
        });
        assert!(fired.lock().unwrap().is_none(), "fired while the loop ran");
        let done_at = Instant::now();
        done.store(true, Ordering::SeqCst);
        t.join().unwrap();
        let at = fired.lock().unwrap().expect("the exit came");
        assert!(at
            .checked_duration_since(done_at)
            .is_some_and(|d| d >= grace));
    }

    use super::*;
    use crate::input::script::{parse_script, ScriptDevice};
    use crate::robot::{CameraMode, SimRobot, StreamHealth};
    use crate::runtime::SimClock;

    /// Records what the loop sent to the recorder.
    #[derive(Clone, Default)]
    struct Recorded(Arc<Mutex<Vec<RecorderCommand>>>);
    impl RecorderSink for Recorded {
        fn send(&mut self, cmd: RecorderCommand) {
            self.0.lock().unwrap().push(cmd);
        }
        fn snapshot(&self) -> RecordingSnapshot {
            RecordingSnapshot::default()
        }
    }

    /// A sim robot that panics in `poll` after some ticks and counts `hold` calls.
    struct Flaky {
        inner: SimRobot,
        polls: u32,
        panic_after: u32,
        holds: Arc<Mutex<u32>>,
    }
    impl Robot for Flaky {
        fn name(&self) -> &str {
            "flaky"
        }
        fn cameras(&self) -> Vec<String> {
            self.inner.cameras()
        }
        fn poll(&mut self, now: f64) -> RobotState {
            self.polls += 1;
            if self.polls > self.panic_after {
                panic!("driver exploded");
            }
            self.inner.poll(now)
        }
        fn command_arm(&mut self, side: Side, q: &[f64; 6]) -> Option<[f64; 6]> {
            self.inner.command_arm(side, q)
        }
        fn command_gripper(&mut self, side: Side, g: f64) {
            self.inner.command_gripper(side, g)
        }
        fn command_base(&mut self, v: f64, w: f64) {
            self.inner.command_base(v, w)
        }
        fn latest_frames(&mut self) -> Vec<Arc<CameraFrame>> {
            self.inner.latest_frames()
        }
        fn health(&self, now: f64) -> Vec<StreamHealth> {
            self.inner.health(now)
        }
        fn hold(&mut self) -> [Option<ArmCommand>; 2] {
            *self.holds.lock().unwrap() += 1;
            self.inner.hold()
        }
    }

    fn parts(robot: Box<dyn Robot>, script: &str) -> RuntimeParts {
        let mut p = RuntimeParts::new(robot, TeleopConfig::default(), ArmModel::vx300s());
        p.clock = Box::new(SimClock::new());
        let ev = parse_script(script, "test").unwrap();
        p.devices
            .push(Box::new(ScriptDevice::from_events("test", ev)));
        p
    }

    #[test]
    fn a_panic_in_the_tick_still_holds_the_robot_and_finalizes_the_recorder() {
        let holds = Arc::new(Mutex::new(0));
        let robot = Flaky {
            inner: SimRobot::new(ArmModel::vx300s(), CameraMode::Off),
            polls: 0,
            panic_after: 10,
            holds: holds.clone(),
        };
        let rec = Recorded::default();
        let mut p = parts(Box::new(robot), "{\"t\":100,\"end\":true}");
        p.recorder = Some(Box::new(rec.clone()));
        let h = spawn(p).unwrap();
        let exit = h.join();
        assert_eq!(exit.reason, ExitReason::Panicked("driver exploded".into()));
        assert_eq!(*holds.lock().unwrap(), 1);
        assert_eq!(
            rec.0.lock().unwrap().last(),
            Some(&RecorderCommand::Finalize)
        );
    }

    #[test]
    fn a_preview_reader_that_never_lets_go_of_the_frame_slot_never_holds_up_the_loop() {
        let robot = SimRobot::new(ArmModel::vx300s(), CameraMode::OnDemand);
        let mut p = parts(Box::new(robot), "{\"t\":20.0,\"end\":true}");
        p.publish_frames = true;
        let h = spawn(p).unwrap();
        // A reader holds the slot and never reads: every offer from now on is skipped.
        let slot = h.frame_slot();
        let guard = slot.hold();
        let held_at = h.snapshot().loop_stats.ticks;
        let deadline = Instant::now() + Duration::from_secs(60);
        while !h.is_finished() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(h.is_finished(), "the loop stalled behind the frame slot");
        drop(guard);
        let exit = h.join();
        assert_eq!(exit.reason, ExitReason::InputEnded);
        // The loop ran on to the script's end (20 s of the simulated clock) while the slot was held.
        assert!(
            exit.stats.ticks >= held_at + 100 && exit.stats.ticks >= 1000,
            "{held_at} → {}",
            exit.stats.ticks
        );
    }

    #[test]
    fn recording_sends_start_then_one_frame_per_tick_with_camera_frames() {
        let rec = Recorded::default();
        let robot = SimRobot::new(ArmModel::vx300s(), CameraMode::OnDemand);
        let mut p = parts(
            Box::new(robot),
            "{\"t\":0.1,\"press\":\"circle\"}\n{\"t\":0.2,\"release\":\"circle\"}\n{\"t\":0.5,\"press\":\"circle\"}\n{\"t\":0.6,\"end\":true}",
        );
        p.task = "pick up the tube".into();
        p.recorder = Some(Box::new(rec.clone()));
        let exit = spawn(p).unwrap().join();
        assert_eq!(exit.reason, ExitReason::InputEnded);
        let cmds = rec.0.lock().unwrap().clone();
        assert_eq!(
            cmds[0],
            RecorderCommand::Start {
                task: "pick up the tube".into()
            }
        );
        let frames: Vec<&TickRecord> = cmds
            .iter()
            .filter_map(|c| match c {
                RecorderCommand::Frame(f) => Some(&**f),
                _ => None,
            })
            .collect();
        // Recording from the press at 0.1 s to the press at 0.5 s: about 20 frames at 50 Hz.
        assert!((19..=21).contains(&frames.len()), "{} frames", frames.len());
        for w in frames.windows(2) {
            assert_eq!(w[1].tick, w[0].tick + 1);
        }
        let f = frames[0];
        assert_eq!(f.frames.len(), 3);
        assert_eq!(f.frames[0].camera, "cam_high");
        // Home pose joints (measured: the sim's servos sag a little under gravity, well under 0.03 rad)
        // and the normalised gripper (1.0 rad → (1.0-0.6197)/(1.6214-0.6197)).
        assert!((f.state[1] - -0.96).abs() < 0.03 && (f.state[8] - -0.96).abs() < 0.03);
        assert!((f.state[6] - (1.0 - 0.6197) / (1.6214 - 0.6197)).abs() < 1e-6);
        assert!((0..6).all(|i| (f.action[i] - f.state[i]).abs() < 0.03));
        assert!(cmds.contains(&RecorderCommand::Stop));
        assert_eq!(cmds.last(), Some(&RecorderCommand::Finalize));
    }

    #[test]
    fn a_console_take_without_a_task_is_refused_and_says_why() {
        let rec = Recorded::default();
        let robot = SimRobot::new(ArmModel::vx300s(), CameraMode::Off);
        let mut p = parts(
            Box::new(robot),
            "{\"t\":0.1,\"press\":\"circle\"}\n{\"t\":0.2,\"release\":\"circle\"}\n{\"t\":0.5,\"end\":true}",
        );
        p.require_task = true;
        p.recorder = Some(Box::new(rec.clone()));
        let flags = Arc::new(Mutex::new(Vec::new()));
        p.observer = Some(Box::new(RecordingFlag(flags.clone())));
        let h = spawn(p).unwrap();
        let exit = h.join();
        assert_eq!(exit.reason, ExitReason::InputEnded);
        let cmds = rec.0.lock().unwrap().clone();
        assert!(
            !cmds
                .iter()
                .any(|c| matches!(c, RecorderCommand::Start { .. } | RecorderCommand::Frame(_))),
            "{cmds:?}"
        );
        assert!(
            flags.lock().unwrap().iter().all(|r| !r),
            "the core never reports recording"
        );
    }

    /// The core's recording flag, tick by tick.
    struct RecordingFlag(Arc<Mutex<Vec<bool>>>);
    impl TickObserver for RecordingFlag {
        fn on_tick(&mut self, tick: &TickView) {
            self.0.lock().unwrap().push(tick.status.recording);
        }
    }

    #[test]
    fn without_a_recorder_the_core_never_believes_it_records() {
        let robot = SimRobot::new(ArmModel::vx300s(), CameraMode::Off);
        let mut p = parts(
            Box::new(robot),
            "{\"t\":0.1,\"press\":\"circle\"}\n{\"t\":0.2,\"release\":\"circle\"}\n{\"t\":0.5,\"end\":true}",
        );
        let flags = Arc::new(Mutex::new(Vec::new()));
        p.observer = Some(Box::new(RecordingFlag(flags.clone())));
        let exit = spawn(p).unwrap().join();
        assert_eq!(exit.reason, ExitReason::InputEnded);
        let flags = flags.lock().unwrap();
        assert!(flags.len() > 20, "{} ticks", flags.len());
        assert!(flags.iter().all(|r| !r), "{flags:?}");
    }

    #[test]
    fn commands_from_the_console_reach_the_core_and_quit_ends_the_loop() {
        let robot = SimRobot::new(ArmModel::vx300s(), CameraMode::Off);
        let mut p = parts(Box::new(robot), "{\"t\":1000,\"end\":true}");
        p.clock = Box::new(crate::runtime::WallClock::new());
        let h = spawn(p).unwrap();
        assert_eq!(h.snapshot().status.speed, 0.5);
        h.send(LoopCommand::Action(CoreAction::SpeedUp));
        let t0 = Instant::now();
        while h.snapshot().status.speed < 0.55 && t0.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!((h.snapshot().status.speed - 0.6).abs() < 1e-9);
        h.send(LoopCommand::Quit);
        let exit = h.join();
        assert_eq!(exit.reason, ExitReason::Quit);
        assert!(exit.stats.ticks >= 2);
    }

    /// A robot that reports its waist as a 2π representative, clamps or refuses commands, and whose
    /// state goes stale for a while: what the dataset needs to be told the truth about.
    struct Liar {
        inner: SimRobot,
        /// Per command_arm call (two per tick, left then right): what was "sent".
        sent: Arc<Mutex<Vec<Option<[f64; 6]>>>>,
        stale_from: f64,
        stale_to: f64,
    }
    impl Robot for Liar {
        fn name(&self) -> &str {
            "liar"
        }
        fn cameras(&self) -> Vec<String> {
            Vec::new()
        }
        fn poll(&mut self, now: f64) -> RobotState {
            let mut s = self.inner.poll(now);
            for a in s.arms.iter_mut().flatten() {
                a.q[0] += 2.0 * std::f64::consts::PI;
            }
            s
        }
        fn command_arm(&mut self, side: Side, q: &[f64; 6]) -> Option<[f64; 6]> {
            let mut sent = self.sent.lock().unwrap();
            // Every third call refused, the others clamped (waist offset) as a backend might.
            let out = (sent.len() % 3 != 2).then(|| {
                let mut c = *q;
                c[0] += 0.01;
                c
            });
            sent.push(out);
            if let Some(c) = out {
                self.inner.command_arm(side, &c);
            }
            out
        }
        fn command_gripper(&mut self, side: Side, g: f64) {
            self.inner.command_gripper(side, g)
        }
        fn command_base(&mut self, v: f64, w: f64) {
            self.inner.command_base(v, w)
        }
        fn latest_frames(&mut self) -> Vec<Arc<CameraFrame>> {
            Vec::new()
        }
        fn health(&self, _now: f64) -> Vec<StreamHealth> {
            Vec::new()
        }
        fn hold(&mut self) -> [Option<ArmCommand>; 2] {
            self.inner.hold()
        }
        fn stale(&self, now: f64) -> Option<String> {
            (now >= self.stale_from && now < self.stale_to).then(|| "silent".to_string())
        }
    }

    #[test]
    fn the_recorded_action_is_what_was_sent_state_is_wrapped_and_stale_ticks_are_marked() {
        let rec = Recorded::default();
        let sent = Arc::new(Mutex::new(Vec::new()));
        let robot = Liar {
            inner: SimRobot::new(ArmModel::vx300s(), CameraMode::Off),
            sent: sent.clone(),
            stale_from: 0.4,
            stale_to: 0.6,
        };
        let mut p = parts(
            Box::new(robot),
            "{\"t\":0.1,\"press\":\"circle\"}\n{\"t\":0.2,\"release\":\"circle\"}\n\
             {\"t\":0.2,\"axis\":\"left_y\",\"value\":1.0}\n{\"t\":0.9,\"press\":\"circle\"}\n\
             {\"t\":1.0,\"end\":true}",
        );
        p.recorder = Some(Box::new(rec.clone()));
        let exit = spawn(p).unwrap().join();
        assert_eq!(exit.reason, ExitReason::InputEnded);
        let sent = sent.lock().unwrap().clone();
        let cmds = rec.0.lock().unwrap().clone();
        let frames: Vec<&TickRecord> = cmds
            .iter()
            .filter_map(|c| match c {
                RecorderCommand::Frame(f) => Some(&**f),
                _ => None,
            })
            .collect();
        assert!(frames.len() > 30, "{} frames", frames.len());
        let mut refused_seen = false;
        for f in &frames {
            for side in 0..2 {
                // The last joints actually sent up to this tick, as the robot's goal.
                let last = (0..=2 * f.tick as usize + side)
                    .rev()
                    .step_by(2)
                    .find_map(|k| sent[k])
                    .unwrap();
                refused_seen |= sent[2 * f.tick as usize + side].is_none();
                for (j, x) in last.iter().enumerate() {
                    assert_eq!(f.action[7 * side + j], *x as f32, "tick {}", f.tick);
                }
                // The measured waist was reported as a 2π representative: recorded wrapped.
                assert!(f.state[7 * side].abs() < 0.2, "{}", f.state[7 * side]);
            }
            let stale = f.t >= 0.4 && f.t < 0.6;
            assert_eq!(f.robot_stale, stale, "t = {}", f.t);
        }
        assert!(refused_seen);
        assert!(frames.iter().filter(|f| f.robot_stale).count() >= 9);
    }

    #[test]
    fn stop_and_drop_hold_the_robot() {
        let holds = Arc::new(Mutex::new(0));
        let robot = Flaky {
            inner: SimRobot::new(ArmModel::vx300s(), CameraMode::Off),
            polls: 0,
            panic_after: u32::MAX,
            holds: holds.clone(),
        };
        let mut p = parts(Box::new(robot), "{\"t\":1000,\"end\":true}");
        p.clock = Box::new(crate::runtime::WallClock::new());
        let h = spawn(p).unwrap();
        drop(h);
        assert_eq!(*holds.lock().unwrap(), 1);
    }
}
