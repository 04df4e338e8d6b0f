//! The ROS 2 backend (`--robot ros2`): Mobile ALOHA over the Interbotix / Trossen topics of SPEC §3,
//! through ros2-client. DDS runs on its own thread (`node`); this side only queues commands and reads
//! latest-value slots, so the control loop never waits on the network.
//!
//! Safety at this edge (the core has its own): nothing is commanded before both arms reported
//! joint states; the first command to an arm must lie near its measured pose (wrapped into the URDF
//! range), and that check runs again after every joint_states gap and whenever the arm stops
//! following its commands; consecutive arm commands are step-limited; while joint_states are stale no
//! arm command is sent and the base is sent zero whatever the caller asks. `command_arm` returns
//! exactly what was queued for the wire. It may not touch the teleop logic.

pub mod config;
pub mod joy;
pub mod msgs;
mod node;
pub mod tracker;

pub use config::RosConfig;
pub use node::NodeError;

use crate::input::tracker::HealthConfig;
use crate::kinematics::JointLimits;
use crate::robot::{ArmReading, CameraFrame, Robot, RobotError, RobotState, StreamHealth};
use crate::teleop::cues::Pulse;
use crate::teleop::{ArmCommand, Level, Message, Side};
use node::{Outgoing, Shared, STREAM_CAMERAS, STREAM_LEFT};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Repeat a throttled warning at most this often (commands).
const WARN_EVERY: u64 = 100;
/// How long `connect` waits for the DDS thread to create its node and topics (s). Not a safety
/// value: nothing is commanded before the arms report, and that wait is `startup.timeout_s`.
const NODE_START_S: u64 = 20;

/// Where the startup wait stands, for a countdown.
#[derive(Debug, Clone, PartialEq)]
pub struct StartupProgress {
    pub waited_s: f64,
    pub remaining_s: f64,
    /// Topics not heard from yet.
    pub waiting_for: Vec<String>,
}

impl StartupProgress {
    pub fn line(&self) -> String {
        if self.waiting_for.is_empty() {
            return format!("untether: robot ready after {:.1} s", self.waited_s);
        }
        format!(
            "untether: waiting for {} ({:.0} s left)",
            self.waiting_for.join(", "),
            self.remaining_s.max(0.0).ceil()
        )
    }
}

/// A countdown on stderr that rewrites one line (for the console before the TUI starts and for
/// headless runs).
pub fn stderr_countdown(p: &StartupProgress) {
    use std::io::Write;
    let mut e = std::io::stderr();
    let _ = write!(e, "\r{}\x1b[K", p.line());
    if p.waiting_for.is_empty() {
        let _ = writeln!(e);
    }
    let _ = e.flush();
}

pub struct Ros2Robot {
    cfg: RosConfig,
    /// The arm model's joint limits: measured joints are wrapped into them (as the core does)
    /// before they are compared with a command.
    limits: JointLimits,
    shared: Arc<Shared>,
    wake: Option<smol::channel::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// The last arm / gripper command handed to the DDS thread (rad).
    last_arm: [Option<[f64; 6]>; 2],
    last_gripper: [Option<f64>; 2],
    refused: [u64; 2],
    clamped: [u64; 2],
    unmeasured: u64,
    /// `Inbox::gaps` as last seen, per arm.
    seen_gaps: [u64; 2],
    /// Since when (s since epoch) the arm's measured joints are beyond
    /// `safety.rearm_tracking_error_rad` from the last command.
    diverged_since: [Option<f64>; 2],
    stale_since: Option<f64>,
    messages: Vec<Message>,
    /// Frames re-stamped onto the caller's clock, cached by camera seq.
    frame_cache: Vec<Option<Arc<CameraFrame>>>,
    last_dropped: u64,
    last_publish_errors: u64,
    /// When (s since epoch) dropped / unpublished commands were last reported.
    dropped_reported_at: Option<f64>,
    /// The DDS thread's end was reported (once).
    stopped_reported: bool,
    /// Offset from our epoch to the caller's clock as of the last `poll` (0 before any poll).
    poll_offset: f64,
}

impl Ros2Robot {
    /// Starts the DDS node and waits (calling `progress` about twice a second) until both arms
    /// have reported joint states, then briefly for one frame from every camera. Nothing is
    /// commanded during the wait. Fails with a message naming the silent topics on timeout.
    pub fn connect(
        cfg: RosConfig,
        limits: JointLimits,
        progress: &mut dyn FnMut(&StartupProgress),
    ) -> Result<Ros2Robot, RobotError> {
        Self::connect_with_tracker(cfg, limits, None, progress)
    }

    /// `connect`, and with `tracker` (`--input tracker`) the `[tracker]` pose topics subscribed on
    /// the same node, for `tracker_device()`.
    pub fn connect_with_tracker(
        cfg: RosConfig,
        limits: JointLimits,
        tracker: Option<HealthConfig>,
        progress: &mut dyn FnMut(&StartupProgress),
    ) -> Result<Ros2Robot, RobotError> {
        let mut shared = Shared::new(&cfg);
        shared.tracker = tracker.map(|h| Arc::new(node::Feed::new(&cfg, h)));
        let shared = Arc::new(shared);
        let (wake_tx, wake_rx) = smol::channel::bounded(1);
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = {
            let (cfg, shared) = (cfg.clone(), shared.clone());
            std::thread::Builder::new()
                .name("ros2-dds".into())
                .spawn(move || node::run(cfg, shared, wake_rx, ready_tx))
                .map_err(|e| RobotError::Backend(format!("cannot start the ROS 2 thread: {e}")))?
        };
        let mut robot = Self::with_shared(cfg, limits, shared, Some(wake_tx), Some(thread));
        match ready_rx.recv_timeout(Duration::from_secs(NODE_START_S)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(RobotError::Backend(e.to_string())),
            Err(_) => {
                return Err(RobotError::Backend(format!(
                    "the ROS 2 node did not start within {NODE_START_S} s"
                )))
            }
        }
        robot.wait_for_arms(progress)?;
        robot.wait_for_cameras(progress);
        Ok(robot)
    }

    fn with_shared(
        cfg: RosConfig,
        limits: JointLimits,
        shared: Arc<Shared>,
        wake: Option<smol::channel::Sender<()>>,
        thread: Option<std::thread::JoinHandle<()>>,
    ) -> Ros2Robot {
        Ros2Robot {
            frame_cache: vec![None; cfg.cameras.names.len()],
            cfg,
            limits,
            shared,
            wake,
            thread,
            last_arm: [None; 2],
            last_gripper: [None; 2],
            refused: [0; 2],
            clamped: [0; 2],
            unmeasured: 0,
            seen_gaps: [0; 2],
            diverged_since: [None; 2],
            stale_since: None,
            messages: Vec::new(),
            last_dropped: 0,
            last_publish_errors: 0,
            dropped_reported_at: None,
            stopped_reported: false,
            poll_offset: 0.0,
        }
    }

    fn wait_for_arms(
        &mut self,
        progress: &mut dyn FnMut(&StartupProgress),
    ) -> Result<(), RobotError> {
        let start = Instant::now();
        let timeout = self.cfg.startup.timeout_s;
        let mut next_report = 0.0;
        loop {
            let waited = start.elapsed().as_secs_f64();
            let (missing, rejected): (Vec<String>, Vec<String>) = {
                let inbox = self.shared.inbox();
                if let Some(err) = inbox.stopped.as_ref().filter(|e| !e.is_empty()) {
                    return Err(RobotError::Backend(err.clone()));
                }
                let silent: Vec<usize> = (0..2).filter(|&a| inbox.arms[a].is_none()).collect();
                let topic = |a: usize| inbox.streams[STREAM_LEFT + a].topic.clone();
                // Messages that arrive and are all refused: the reason, not a DDS hint.
                let rejected = silent
                    .iter()
                    .filter_map(|&a| {
                        let s = &inbox.streams[STREAM_LEFT + a];
                        s.last_problem.as_ref().map(|p| {
                            format!(
                                "{}: messages arrive but are rejected ({} so far): {p}",
                                s.topic, s.rejected
                            )
                        })
                    })
                    .collect();
                (silent.into_iter().map(topic).collect(), rejected)
            };
            let p = StartupProgress {
                waited_s: waited,
                remaining_s: timeout - waited,
                waiting_for: missing.clone(),
            };
            if missing.is_empty() {
                if waited > 0.2 {
                    progress(&p);
                }
                return Ok(());
            }
            if waited >= timeout {
                progress(&p);
                let what = if rejected.is_empty() {
                    format!(
                        "joint states on {} (DDS domain {}; is the arm driver running on the same \
                         ROS_DOMAIN_ID? set domain_id in the ROS config or UNTETHER_ROS_DOMAIN_ID)",
                        missing.join(" and "),
                        self.cfg.domain_id
                    )
                } else {
                    format!(
                        "usable joint states on {}: {}",
                        missing.join(" and "),
                        rejected.join("; ")
                    )
                };
                return Err(RobotError::Timeout {
                    what,
                    waited_s: waited,
                });
            }
            if waited >= next_report {
                progress(&p);
                next_report = waited + 0.5;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Cameras are not required to drive, but a recording needs them: wait up to 3 s, then warn.
    fn wait_for_cameras(&mut self, progress: &mut dyn FnMut(&StartupProgress)) {
        let start = Instant::now();
        let patience = self.cfg.startup.camera_wait_s;
        let mut next_report = 0.0;
        loop {
            let missing: Vec<String> = {
                let inbox = self.shared.inbox();
                (0..inbox.frames.len())
                    .filter(|&c| inbox.frames[c].is_none())
                    .map(|c| inbox.streams[STREAM_CAMERAS + c].topic.clone())
                    .collect()
            };
            let waited = start.elapsed().as_secs_f64();
            if missing.is_empty() {
                return;
            }
            if waited >= patience {
                self.messages.push(Message {
                    level: Level::Warn,
                    text: format!("no camera frames yet on {}", missing.join(", ")),
                });
                return;
            }
            if waited >= next_report {
                progress(&StartupProgress {
                    waited_s: waited,
                    remaining_s: patience - waited,
                    waiting_for: missing,
                });
                next_report = waited + 0.5;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn config(&self) -> &RosConfig {
        &self.cfg
    }

    /// The measured joints of both arms (left first) and grippers: seed the IK from these.
    pub fn measured_pose(&self) -> [Option<([f64; 6], f64)>; 2] {
        let inbox = self.shared.inbox();
        [0, 1].map(|a| inbox.arms[a].map(|s| (s.q, s.gripper)))
    }

    /// The tracker input device fed by this robot's node (when connected with a tracker).
    pub fn tracker_device(&self) -> Option<tracker::TrackerDevice> {
        self.shared.tracker.clone().map(tracker::TrackerDevice::new)
    }

    /// Where the cue player sends rumble patterns for the pad on the robot (when the joy node has a
    /// feedback topic): the DDS thread plays them; a full queue drops the pattern, never blocks.
    pub fn pad_rumble(&self) -> Option<Box<dyn FnMut(&'static [Pulse]) + Send>> {
        let tx = self.shared.feedback.as_ref()?.0.clone();
        Some(Box::new(move |p| {
            let _ = tx.try_send(p);
        }))
    }

    /// The `/joy` input device fed by this robot's node (when `joy.enabled`).
    pub fn joy_device(&self) -> Option<joy::JoyDevice> {
        self.shared
            .joy_stream
            .map(|_| joy::JoyDevice::new(self.shared.clone(), self.cfg.joy.clone()))
    }

    /// Caller's clock minus ours: `now` maps to `epoch + elapsed`.
    fn offset(&self, now: f64) -> f64 {
        now - self.shared.elapsed()
    }

    fn measured(&self, arm: usize) -> Option<ArmReading> {
        self.shared.inbox().arms[arm]
    }

    fn wake(&self) {
        if let Some(w) = &self.wake {
            // Full means a wake-up is already pending: the DDS thread will drain everything queued.
            let _ = w.try_send(());
        }
    }

    /// The DDS thread has ended: nothing queued would ever be published.
    fn node_stopped(&self) -> bool {
        self.shared.inbox().stopped.is_some()
    }

    /// Queues `cmd` for the DDS thread; false (nothing queued) once that thread has stopped.
    fn send(&self, cmd: Outgoing) -> bool {
        if self.node_stopped() {
            return false;
        }
        self.shared.push(cmd);
        self.wake();
        true
    }

    /// The measured joints in the URDF range (a waist reported as 6.28 is 0.0), as the core sees them.
    /// Joints already inside the URDF range are kept bit for bit.
    fn wrapped(&self, q: &[f64; 6]) -> [f64; 6] {
        let w = self
            .limits
            .wrap_measured(&nalgebra::Vector6::from_column_slice(q));
        let l = &self.limits;
        std::array::from_fn(|j| {
            if q[j] >= l.lower[j] && q[j] <= l.upper[j] {
                q[j]
            } else {
                w[j]
            }
        })
    }

    /// A fresh measurement of `arm` (not older than `safety.stale_after_s`), stamped in our epoch.
    fn fresh_measurement(&self, arm: usize) -> Option<ArmReading> {
        let t = self.shared.elapsed();
        self.measured(arm)
            .filter(|m| t - m.stamp <= self.cfg.safety.stale_after_s)
    }

    /// Forgets the last command of `arm`, so its next command passes the first-command check again,
    /// and re-anchors the gripper's step limit at the measured gripper.
    fn rearm(&mut self, arm: usize, level: Level, why: String) {
        self.diverged_since[arm] = None;
        self.last_gripper[arm] = None;
        if self.last_arm[arm].take().is_some() {
            let side = Side::BOTH[arm];
            self.messages.push(Message {
                level,
                text: format!(
                    "{} arm: {why}; the next command must start within {} rad of the measured pose \
                     (first-command check re-armed)",
                    side.upper(),
                    self.cfg.startup.first_command_tolerance_rad
                ),
            });
        }
    }

    /// Re-arms the first-command check of `arm` when its joint_states resumed after a gap (the arm
    /// may have been moved, or fallen, while nobody watched), or when its measured joints have been
    /// farther than `safety.rearm_tracking_error_rad` from the last command for
    /// `safety.rearm_after_s` (torque lost, arm fell or blocked). Runs in `poll`, `command_arm` and
    /// `hold`: a command can come before the next poll.
    fn check_rearm(&mut self, arm: usize) {
        let (gaps, gap_s) = {
            let inbox = self.shared.inbox();
            (inbox.gaps[arm], inbox.last_gap_s[arm])
        };
        if gaps != self.seen_gaps[arm] {
            self.seen_gaps[arm] = gaps;
            self.rearm(
                arm,
                Level::Warn,
                format!("joint_states resumed after {gap_s:.2} s"),
            );
            return;
        }
        let (Some(last), Some(m)) = (self.last_arm[arm], self.fresh_measurement(arm)) else {
            self.diverged_since[arm] = None;
            return;
        };
        let (err, j) = worst_joint(&last, &self.wrapped(&m.q));
        if !(err > self.cfg.safety.rearm_tracking_error_rad) {
            self.diverged_since[arm] = None;
            return;
        }
        let t = self.shared.elapsed();
        let since = *self.diverged_since[arm].get_or_insert(t);
        if t - since >= self.cfg.safety.rearm_after_s {
            let why = format!(
                "measured joints {err:.2} rad from the last command (joint {}) for {:.2} s: torque \
                 lost, fallen or blocked? arm commands are not sent",
                self.cfg.arms.joint_names[j],
                t - since
            );
            self.rearm(arm, Level::Error, why);
        }
    }

    fn warn(&mut self, text: String) {
        self.messages.push(Message {
            level: Level::Warn,
            text,
        });
    }

    /// Age (s) of the older arm's joint_states, None before the first message.
    fn joint_states_age(&self) -> Option<(f64, String)> {
        let t = self.shared.elapsed();
        let inbox = self.shared.inbox();
        (0..2)
            .map(|a| {
                let s = &inbox.streams[STREAM_LEFT + a];
                (s.last.map_or(f64::INFINITY, |l| t - l), s.topic.clone())
            })
            .max_by(|a, b| a.0.total_cmp(&b.0))
    }

    fn is_stale(&self) -> Option<String> {
        let (age, topic) = self.joint_states_age()?;
        (age > self.cfg.safety.stale_after_s).then(|| {
            if age.is_finite() {
                format!("{topic} silent for {age:.2} s")
            } else {
                format!("no message on {topic} yet")
            }
        })
    }
}

/// The largest |a − b| over the joints and its joint (NaN counts as the worst).
fn worst_joint(a: &[f64; 6], b: &[f64; 6]) -> (f64, usize) {
    (0..6)
        .map(|j| ((a[j] - b[j]).abs(), j))
        .fold(
            (0.0, 0),
            |w, d| if d.0 > w.0 || d.0.is_nan() { d } else { w },
        )
}

/// Clamps every joint of `q` to within `max_step` of `prev`; returns whether anything was clamped.
fn step_limit(prev: &[f64; 6], q: &[f64; 6], max_step: f64) -> ([f64; 6], bool) {
    let mut out = *q;
    let mut clamped = false;
    for j in 0..6 {
        let lo = prev[j] - max_step;
        let hi = prev[j] + max_step;
        if !(q[j] >= lo && q[j] <= hi) {
            out[j] = if q[j].is_nan() {
                prev[j]
            } else {
                q[j].clamp(lo, hi)
            };
            clamped = true;
        }
    }
    (out, clamped)
}

impl Robot for Ros2Robot {
    fn name(&self) -> &str {
        "ros2"
    }

    fn cameras(&self) -> Vec<String> {
        self.cfg.cameras.names.clone()
    }

    fn poll(&mut self, now: f64) -> RobotState {
        let off = self.offset(now);
        self.poll_offset = off;
        let (arms, base, wrench, dropped, publish_errors, problems, stopped) = {
            let mut inbox = self.shared.inbox();
            let wrench = inbox.wrench.map(|w| {
                w.map(|mut w| {
                    w.stamp += off;
                    w
                })
            });
            let arms = inbox.arms.map(|a| {
                a.map(|mut s| {
                    s.stamp += off;
                    s
                })
            });
            let base = inbox.base.map(|mut b| {
                b.stamp += off;
                b
            });
            let t = self.shared.elapsed();
            let problems = inbox.problems.take(t);
            (
                arms,
                base,
                wrench,
                inbox.dropped_commands,
                inbox.publish_errors,
                problems,
                inbox.stopped.clone(),
            )
        };
        for p in problems {
            self.warn(p);
        }
        if let Some(s) = stopped {
            // One error; nothing is queued any more, so no "dropped" warnings follow it.
            if !self.stopped_reported {
                self.stopped_reported = true;
                let why = if s.is_empty() {
                    "the DDS thread ended"
                } else {
                    &s
                };
                self.messages.push(Message {
                    level: Level::Error,
                    text: format!(
                        "ROS 2 node stopped: {why}; no command reaches the robot any more"
                    ),
                });
            }
        } else {
            // Counters, reported at most once per `reporting.repeat_after_s`.
            let t = self.shared.elapsed();
            let due = self
                .dropped_reported_at
                .is_none_or(|r| t - r >= self.cfg.reporting.repeat_after_s);
            if due && (dropped > self.last_dropped || publish_errors > self.last_publish_errors) {
                self.dropped_reported_at = Some(t);
                if dropped > self.last_dropped {
                    self.warn(format!(
                        "ROS 2: {} commands dropped (the DDS thread fell behind)",
                        dropped - self.last_dropped
                    ));
                    self.last_dropped = dropped;
                }
                if publish_errors > self.last_publish_errors {
                    self.warn(format!(
                        "ROS 2: {} commands could not be published",
                        publish_errors - self.last_publish_errors
                    ));
                    self.last_publish_errors = publish_errors;
                }
            }
        }
        for arm in 0..2 {
            self.check_rearm(arm);
        }
        match (self.is_stale(), self.stale_since) {
            (Some(why), None) => {
                self.stale_since = Some(now);
                self.messages.push(Message {
                    level: Level::Error,
                    text: format!("ROBOT STALE: {why}: arms hold, base stopped"),
                });
                // Stop the base now rather than on the next command.
                self.send(Outgoing::Base { v: 0.0, w: 0.0 });
            }
            (None, Some(since)) => {
                self.stale_since = None;
                self.messages.push(Message {
                    level: Level::Info,
                    text: format!("robot state fresh again after {:.2} s", now - since),
                });
            }
            _ => {}
        }
        RobotState { arms, base, wrench }
    }

    fn command_arm(&mut self, side: Side, q: &[f64; 6]) -> Option<[f64; 6]> {
        let arm = side.index();
        if self.node_stopped() {
            return None;
        }
        self.check_rearm(arm);
        if self.measured(arm).is_none() {
            self.unmeasured += 1;
            if self.unmeasured % WARN_EVERY == 1 {
                self.warn(format!(
                    "{} arm: no joint states yet, command not sent",
                    side.upper()
                ));
            }
            return None;
        }
        // Stale: nothing is known about the arm, so nothing is sent (the driver keeps its goal);
        // `poll` says ROBOT STALE.
        let meas = self.fresh_measurement(arm)?;
        let cmd = match self.last_arm[arm] {
            None => {
                let (worst, j) = worst_joint(q, &self.wrapped(&meas.q));
                if !(worst <= self.cfg.startup.first_command_tolerance_rad) {
                    self.refused[arm] += 1;
                    if self.refused[arm] % WARN_EVERY == 1 {
                        self.warn(format!(
                            "{} arm: first command is {worst:.2} rad from the measured pose (joint {}); \
                             not sent — the IK must start from the measured joints",
                            side.upper(),
                            self.cfg.arms.joint_names[j]
                        ));
                    }
                    return None;
                }
                *q
            }
            Some(prev) => {
                let (c, clamped) = step_limit(&prev, q, self.cfg.safety.max_step_rad);
                if clamped {
                    self.clamped[arm] += 1;
                    if self.clamped[arm] % WARN_EVERY == 1 {
                        self.warn(format!(
                            "{} arm: command step above {:.3} rad limited",
                            side.upper(),
                            self.cfg.safety.max_step_rad
                        ));
                    }
                }
                c
            }
        };
        if !self.send(Outgoing::Arm { arm, q: cmd }) {
            return None;
        }
        self.last_arm[arm] = Some(cmd);
        Some(cmd)
    }

    fn command_gripper(&mut self, side: Side, g: f64) {
        let arm = side.index();
        self.check_rearm(arm);
        let Some(meas) = self.fresh_measurement(arm) else {
            return;
        };
        if !g.is_finite() {
            return;
        }
        let step = self.cfg.safety.gripper_max_step_rad;
        let prev = self.last_gripper[arm].unwrap_or(meas.gripper);
        let g = g.clamp(prev - step, prev + step);
        if self.send(Outgoing::Gripper { arm, g }) {
            self.last_gripper[arm] = Some(g);
        }
    }

    fn command_base(&mut self, v: f64, w: f64) {
        let (v, w) = if self.is_stale().is_some() || !v.is_finite() || !w.is_finite() {
            (0.0, 0.0)
        } else {
            (v, w)
        };
        self.send(Outgoing::Base { v, w });
    }

    fn latest_frames(&mut self) -> Vec<Arc<CameraFrame>> {
        let frames: Vec<Option<Arc<CameraFrame>>> = self.shared.inbox().frames.clone();
        // Frames carry receipt times since our epoch; the caller's clock is only known in `poll`,
        // so re-stamp with the offset of the last poll. A frame keeps its seq: the recorder sees a
        // repeated seq when a camera stalls, never a silent duplicate.
        let mut out = Vec::with_capacity(frames.len());
        for (c, f) in frames.into_iter().enumerate() {
            let Some(f) = f else { continue };
            let cached = self.frame_cache[c]
                .as_ref()
                .filter(|k| k.seq == f.seq)
                .cloned();
            let frame = match cached {
                Some(k) => k,
                None => {
                    let k = Arc::new(CameraFrame {
                        stamp: f.stamp + self.poll_offset,
                        ..(*f).clone()
                    });
                    self.frame_cache[c] = Some(k.clone());
                    k
                }
            };
            out.push(frame);
        }
        out
    }

    fn health(&self, now: f64) -> Vec<StreamHealth> {
        // Ages are measured on our own monotonic clock: they hold whatever clock the caller runs.
        let _ = now;
        let t = self.shared.elapsed();
        let inbox = self.shared.inbox();
        inbox
            .streams
            .iter()
            .filter(|s| !s.topic.is_empty())
            .map(|s| StreamHealth {
                name: s.topic.clone(),
                age_s: s.last.map(|l| t - l),
                rate_hz: s.rate(t),
                rejected: s.rejected,
            })
            .collect()
    }

    fn hold(&mut self) -> [Option<ArmCommand>; 2] {
        let mut held = [None, None];
        if self.node_stopped() {
            return held;
        }
        for side in Side::BOTH {
            let arm = side.index();
            // After a gap or while the arm does not follow, the last command is forgotten first.
            self.check_rearm(arm);
            let m = self.fresh_measurement(arm);
            // The last commanded goals (a grasp stays a grasp, a P-loop arm does not sag again); the
            // (fresh) measured pose only where there is no valid last command.
            let q = self.last_arm[arm].or(m.map(|m| self.wrapped(&m.q)));
            let g = self.last_gripper[arm].or(m.map(|m| m.gripper));
            if let (Some(q), Some(g)) = (q, g) {
                if self.send(Outgoing::Arm { arm, q }) && self.send(Outgoing::Gripper { arm, g }) {
                    self.last_arm[arm] = Some(q);
                    self.last_gripper[arm] = Some(g);
                    held[arm] = Some(ArmCommand { q, gripper: g });
                }
            }
        }
        self.send(Outgoing::Base { v: 0.0, w: 0.0 });
        held
    }

    fn stale(&self, _now: f64) -> Option<String> {
        self.is_stale()
    }

    fn take_messages(&mut self) -> Vec<Message> {
        std::mem::take(&mut self.messages)
    }
}

impl Drop for Ros2Robot {
    fn drop(&mut self) {
        self.hold();
        // Closing the wake channel lets the DDS thread publish the hold and stop.
        self.wake = None;
        if let Some(t) = self.thread.take() {
            let deadline = Instant::now() + Duration::from_secs(2);
            while !t.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::ArmModel;
    use std::f64::consts::PI;

    const START: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];

    /// The real backend without a DDS thread: the inbox is written by the test, the outbox read back.
    fn detached(tune: impl FnOnce(&mut RosConfig)) -> (Ros2Robot, Arc<Shared>) {
        let mut cfg = RosConfig::default();
        cfg.cameras.names.clear();
        cfg.cameras.topics.clear();
        tune(&mut cfg);
        let shared = Arc::new(Shared::new(&cfg));
        let limits = ArmModel::vx300s().limits;
        let robot = Ros2Robot::with_shared(cfg, limits, shared.clone(), None, None);
        (robot, shared)
    }

    /// A fresh joint_states reading of `arm`, as the DDS thread stores it.
    fn measure(shared: &Shared, arm: usize, q: [f64; 6], gripper: f64) {
        let t = shared.elapsed();
        let mut inbox = shared.inbox();
        inbox.arms[arm] = Some(ArmReading {
            q,
            gripper,
            stamp: t,
            ..Default::default()
        });
        inbox.streams[STREAM_LEFT + arm].last = Some(t);
    }

    fn arm_commands(shared: &Shared, arm: usize) -> Vec<[f64; 6]> {
        shared
            .take_outgoing()
            .into_iter()
            .filter_map(|c| match c {
                Outgoing::Arm { arm: a, q } if a == arm => Some(q),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_first_command_check_compares_the_wrapped_measurement() {
        let (mut robot, shared) = detached(|_| {});
        // The driver reports the waist as its 2π representative; the core wraps it to 0.0.
        let mut raw = START;
        raw[0] = 2.0 * PI;
        measure(&shared, 0, raw, 0.62);
        measure(&shared, 1, START, 0.62);
        assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
        assert_eq!(arm_commands(&shared, 0), vec![START]);
        // A command really far from it is still refused.
        let mut far = START;
        far[0] = 1.0;
        assert_eq!(robot.command_arm(Side::Right, &far), None);
        assert!(arm_commands(&shared, 1).is_empty());
    }

    #[test]
    fn a_joint_states_gap_rearms_the_first_command_check() {
        let (mut robot, shared) = detached(|_| {});
        measure(&shared, 0, START, 0.62);
        measure(&shared, 1, START, 0.62);
        assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
        // The driver was away and the arm moved (or fell) meanwhile: an accepted message after a gap.
        let mut moved = START;
        moved[1] += 0.4;
        measure(&shared, 0, moved, 0.62);
        {
            let mut inbox = shared.inbox();
            inbox.gaps[0] += 1;
            inbox.last_gap_s[0] = 1.25;
        }
        robot.poll(0.0);
        let msgs = robot.take_messages();
        assert!(
            msgs.iter().any(|m| m
                .text
                .contains("LEFT arm: joint_states resumed after 1.25 s")
                && m.text.contains("re-armed")),
            "{msgs:?}"
        );
        shared.take_outgoing();
        // The pre-outage command is not sent (it would snap the arm back) ...
        assert_eq!(robot.command_arm(Side::Left, &START), None);
        assert!(arm_commands(&shared, 0).is_empty());
        // ... one at the new measured pose is.
        assert_eq!(robot.command_arm(Side::Left, &moved), Some(moved));
        assert_eq!(arm_commands(&shared, 0), vec![moved]);
    }

    #[test]
    fn a_gap_seen_first_by_command_arm_rearms_before_anything_is_sent() {
        let (mut robot, shared) = detached(|_| {});
        measure(&shared, 0, START, 0.62);
        assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
        let mut moved = START;
        moved[2] -= 0.5;
        measure(&shared, 0, moved, 0.62);
        shared.inbox().gaps[0] += 1;
        shared.take_outgoing();
        // No poll in between: command_arm itself notices the gap.
        assert_eq!(robot.command_arm(Side::Left, &START), None);
        assert!(arm_commands(&shared, 0).is_empty());
    }

    #[test]
    fn an_arm_that_stops_following_is_rearmed_after_rearm_after_s() {
        let (mut robot, shared) = detached(|c| c.safety.rearm_after_s = 0.0);
        measure(&shared, 0, START, 0.62);
        assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
        // Torque lost: the shoulder fell 0.5 rad below the command while joint_states stay fresh.
        let mut fallen = START;
        fallen[1] += 0.5;
        measure(&shared, 0, fallen, 0.62);
        shared.take_outgoing();
        assert_eq!(robot.command_arm(Side::Left, &START), None);
        assert!(arm_commands(&shared, 0).is_empty());
        let msgs = robot.take_messages();
        assert!(
            msgs.iter().any(|m| m.level == Level::Error
                && m.text
                    .contains("0.50 rad from the last command (joint shoulder)")
                && m.text.contains("re-armed")),
            "{msgs:?}"
        );
        assert_eq!(robot.command_arm(Side::Left, &fallen), Some(fallen));

        // Within the tracking tolerance, or for less than rearm_after_s, nothing happens.
        let (mut robot, shared) = detached(|c| c.safety.rearm_after_s = 2.0);
        measure(&shared, 0, START, 0.62);
        assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
        measure(&shared, 0, fallen, 0.62);
        assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
        let mut lag = START;
        lag[1] += 0.2;
        let (mut robot, shared) = detached(|c| c.safety.rearm_after_s = 0.0);
        measure(&shared, 0, START, 0.62);
        assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
        measure(&shared, 0, lag, 0.62);
        assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
    }

    #[test]
    fn while_stale_no_arm_command_is_sent_and_none_is_returned() {
        let (mut robot, shared) = detached(|_| {});
        measure(&shared, 0, START, 0.62);
        assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
        // Back-date the measurement beyond stale_after_s.
        shared.inbox().arms[0].as_mut().unwrap().stamp -= 0.5;
        shared.take_outgoing();
        assert_eq!(robot.command_arm(Side::Left, &START), None);
        robot.command_gripper(Side::Left, 0.62);
        assert!(shared.take_outgoing().is_empty());
    }

    #[test]
    fn hold_keeps_the_last_commanded_goals_not_the_measured_pose() {
        let (mut robot, shared) = detached(|_| {});
        measure(&shared, 0, START, 1.0);
        measure(&shared, 1, START, 1.0);
        let mut q = START;
        q[0] = 0.05;
        assert_eq!(robot.command_arm(Side::Left, &q), Some(q));
        // Closing on an object: the command goes to 0.6197 in 0.1 rad steps, the measurement stays at 1.0.
        for _ in 0..5 {
            robot.command_gripper(Side::Left, 0.6197);
        }
        shared.take_outgoing();
        let held = robot.hold();
        let left = held[0].expect("left held");
        assert_eq!(left.q, q);
        assert!((left.gripper - 0.6197).abs() < 1e-12, "{left:?}");
        // The right arm was never commanded: its measured pose.
        assert_eq!(held[1].map(|h| (h.q, h.gripper)), Some((START, 1.0)));
        let out = shared.take_outgoing();
        assert!(out.contains(&Outgoing::Arm { arm: 0, q }));
        assert!(out.contains(&Outgoing::Gripper {
            arm: 0,
            g: left.gripper
        }));
        assert!(out.contains(&Outgoing::Base { v: 0.0, w: 0.0 }));
    }

    #[test]
    fn a_dead_dds_thread_gives_one_error_and_no_dropped_warnings() {
        let (mut robot, shared) = detached(|_| {});
        measure(&shared, 0, START, 0.62);
        measure(&shared, 1, START, 0.62);
        shared.inbox().stopped = Some("DDS participant lost".into());
        let mut msgs = Vec::new();
        for k in 0..300 {
            robot.poll(k as f64 * 0.02);
            assert_eq!(robot.command_arm(Side::Left, &START), None);
            robot.command_gripper(Side::Left, 0.62);
            robot.command_base(0.1, 0.0);
            msgs.extend(robot.take_messages());
        }
        assert!(
            shared.take_outgoing().is_empty(),
            "queued for a dead thread"
        );
        assert_eq!(robot.hold(), [None, None]);
        assert_eq!(msgs.len(), 1, "{msgs:?}");
        assert_eq!(msgs[0].level, Level::Error);
        assert!(msgs[0]
            .text
            .contains("ROS 2 node stopped: DDS participant lost"));
    }

    #[test]
    fn a_repeated_problem_is_one_message_over_many_polls() {
        let (mut robot, shared) = detached(|_| {});
        let mut msgs = Vec::new();
        for k in 0..100 {
            let t = shared.elapsed();
            shared.inbox().problems.note(
                "/follower_left/joint_states: joint \"waist\" has no finite position".into(),
                t,
            );
            robot.poll(k as f64 * 0.02);
            msgs.extend(robot.take_messages());
        }
        let rejected: Vec<_> = msgs.iter().filter(|m| m.text.contains("waist")).collect();
        assert_eq!(rejected.len(), 1, "{msgs:?}");
    }

    #[test]
    fn step_limit_clamps_each_joint_and_nan() {
        let prev = [0.0; 6];
        let (q, c) = step_limit(&prev, &[0.01, -0.5, 0.5, 0.0, f64::NAN, 0.06], 0.0628);
        assert!(c);
        assert_eq!(q, [0.01, -0.0628, 0.0628, 0.0, 0.0, 0.06]);
        let (q, c) = step_limit(&prev, &[0.02; 6], 0.0628);
        assert!(!c);
        assert_eq!(q, [0.02; 6]);
    }

    #[test]
    fn countdown_line_names_topics_and_seconds() {
        let p = StartupProgress {
            waited_s: 1.2,
            remaining_s: 13.8,
            waiting_for: vec!["/follower_left/joint_states".into()],
        };
        assert_eq!(
            p.line(),
            "untether: waiting for /follower_left/joint_states (14 s left)"
        );
    }
}
