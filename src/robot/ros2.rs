//! The ROS 2 backend (`--robot ros2`): Mobile ALOHA over the Interbotix / Trossen topics of SPEC §3,
//! through ros2-client. DDS runs on its own thread (`node`); this side only queues commands and reads
//! latest-value slots, so the control loop never waits on the network.
//!
//! Safety at this edge (the core has its own): nothing is commanded before both arms reported
//! joint states; the first command to an arm must lie near its measured pose; consecutive arm
//! commands are step-limited; while joint_states are stale the base is sent zero whatever the caller
//! asks. It may not touch the teleop logic.

pub mod config;
pub mod joy;
pub mod msgs;
mod node;

pub use config::RosConfig;
pub use node::NodeError;

use crate::robot::{ArmReading, CameraFrame, Robot, RobotError, RobotState, StreamHealth};
use crate::teleop::{ArmCommand, Level, Message, Side};
use node::{Outgoing, Shared, STREAM_CAMERAS, STREAM_LEFT};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Gripper commands move at most this far (rad) from the previous one; anchored at the measured
/// gripper, so a console that starts with a different gripper value does not snap it.
const GRIPPER_MAX_STEP: f64 = 0.1;
/// Repeat a throttled warning at most this often (commands).
const WARN_EVERY: u64 = 100;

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
    shared: Arc<Shared>,
    wake: Option<smol::channel::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// The last arm / gripper command handed to the DDS thread (rad).
    last_arm: [Option<[f64; 6]>; 2],
    last_gripper: [Option<f64>; 2],
    refused: [u64; 2],
    clamped: [u64; 2],
    unmeasured: u64,
    stale_since: Option<f64>,
    messages: Vec<Message>,
    /// Frames re-stamped onto the caller's clock, cached by camera seq.
    frame_cache: Vec<Option<Arc<CameraFrame>>>,
    last_dropped: u64,
    last_publish_errors: u64,
    /// Offset from our epoch to the caller's clock as of the last `poll` (0 before any poll).
    poll_offset: f64,
}

impl Ros2Robot {
    /// Starts the DDS node and waits (calling `progress` about twice a second) until both arms
    /// have reported joint states, then briefly for one frame from every camera. Nothing is
    /// commanded during the wait. Fails with a message naming the silent topics on timeout.
    pub fn connect(
        cfg: RosConfig,
        progress: &mut dyn FnMut(&StartupProgress),
    ) -> Result<Ros2Robot, RobotError> {
        let shared = Arc::new(Shared::new(&cfg));
        let (wake_tx, wake_rx) = smol::channel::bounded(1);
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = {
            let (cfg, shared) = (cfg.clone(), shared.clone());
            std::thread::Builder::new()
                .name("ros2-dds".into())
                .spawn(move || node::run(cfg, shared, wake_rx, ready_tx))
                .map_err(|e| RobotError::Backend(format!("cannot start the ROS 2 thread: {e}")))?
        };
        let mut robot = Ros2Robot {
            frame_cache: vec![None; cfg.cameras.names.len()],
            cfg,
            shared,
            wake: Some(wake_tx),
            thread: Some(thread),
            last_arm: [None; 2],
            last_gripper: [None; 2],
            refused: [0; 2],
            clamped: [0; 2],
            unmeasured: 0,
            stale_since: None,
            messages: Vec::new(),
            last_dropped: 0,
            last_publish_errors: 0,
            poll_offset: 0.0,
        };
        match ready_rx.recv_timeout(Duration::from_secs(20)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(RobotError::Backend(e.to_string())),
            Err(_) => {
                return Err(RobotError::Backend(
                    "the ROS 2 node did not start within 20 s".into(),
                ))
            }
        }
        robot.wait_for_arms(progress)?;
        robot.wait_for_cameras(progress);
        Ok(robot)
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
            let missing: Vec<String> = {
                let inbox = self.shared.inbox();
                if let Some(err) = inbox.stopped.as_ref().filter(|e| !e.is_empty()) {
                    return Err(RobotError::Backend(err.clone()));
                }
                (0..2)
                    .filter(|&a| inbox.arms[a].is_none())
                    .map(|a| inbox.streams[STREAM_LEFT + a].topic.clone())
                    .collect()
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
                return Err(RobotError::Timeout {
                    what: format!(
                        "joint states on {} (DDS domain {}; is the arm driver running on the same \
                         ROS_DOMAIN_ID? set domain_id in the ROS config or UNTETHER_ROS_DOMAIN_ID)",
                        missing.join(" and "),
                        self.cfg.domain_id
                    ),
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
        let patience = 3.0;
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

    fn send(&self, cmd: Outgoing) {
        self.shared.push(cmd);
        self.wake();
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
        let (arms, base, dropped, publish_errors, problems, stopped) = {
            let mut inbox = self.shared.inbox();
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
            let problems = std::mem::take(&mut inbox.problems);
            (
                arms,
                base,
                inbox.dropped_commands,
                inbox.publish_errors,
                problems,
                inbox.stopped.clone(),
            )
        };
        for p in problems {
            self.warn(p);
        }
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
        if let Some(s) = stopped {
            if self.thread.is_some() {
                self.messages.push(Message {
                    level: Level::Error,
                    text: format!("ROS 2 node stopped: {s}"),
                });
                self.thread = None;
            }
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
        RobotState { arms, base }
    }

    fn command_arm(&mut self, side: Side, q: &[f64; 6]) -> Option<[f64; 6]> {
        let arm = side.index();
        let Some(meas) = self.measured(arm) else {
            self.unmeasured += 1;
            if self.unmeasured % WARN_EVERY == 1 {
                self.warn(format!(
                    "{} arm: no joint states yet, command not sent",
                    side.upper()
                ));
            }
            return None;
        };
        let cmd = match self.last_arm[arm] {
            None => {
                let (worst, j) =
                    (0..6)
                        .map(|j| ((q[j] - meas.q[j]).abs(), j))
                        .fold(
                            (0.0, 0),
                            |a, b| if b.0 > a.0 || b.0.is_nan() { b } else { a },
                        );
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
        self.last_arm[arm] = Some(cmd);
        self.send(Outgoing::Arm { arm, q: cmd });
        Some(cmd)
    }

    fn command_gripper(&mut self, side: Side, g: f64) {
        let arm = side.index();
        let Some(meas) = self.measured(arm) else {
            return;
        };
        if !g.is_finite() {
            return;
        }
        let prev = self.last_gripper[arm].unwrap_or(meas.gripper);
        let g = g.clamp(prev - GRIPPER_MAX_STEP, prev + GRIPPER_MAX_STEP);
        self.last_gripper[arm] = Some(g);
        self.send(Outgoing::Gripper { arm, g });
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
            })
            .collect()
    }

    fn hold(&mut self) -> [Option<ArmCommand>; 2] {
        let mut held = [None, None];
        for side in Side::BOTH {
            let arm = side.index();
            let m = self.measured(arm);
            // The last commanded goals (a grasp stays a grasp); the measured pose only where nothing
            // was commanded yet.
            let q = self.last_arm[arm].or(m.map(|m| m.q));
            let g = self.last_gripper[arm].or(m.map(|m| m.gripper));
            if let (Some(q), Some(g)) = (q, g) {
                self.last_arm[arm] = Some(q);
                self.last_gripper[arm] = Some(g);
                self.send(Outgoing::Arm { arm, q });
                self.send(Outgoing::Gripper { arm, g });
                held[arm] = Some(ArmCommand { q, gripper: g });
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
