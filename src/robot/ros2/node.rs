//! The DDS side of the ROS 2 backend: one thread owns the ros2-client context and node, publishes
//! what the control loop queued and writes what arrives into latest-value slots (`Inbox`). The control
//! loop only ever takes a short mutex; it never waits on the network.
//!
//! Times in here are seconds since `Shared::epoch` (a monotonic `Instant`); the robot maps them onto
//! the caller's clock.

use super::config::{FeedbackType, Reliability, RosConfig, StreamQos};
use super::msgs::{
    self, Image, JointGroupCommand, JointSingleCommand, JointState, Joy, JoyFeedback,
    JoyFeedbackArray, Odometry, PoseStamped, Twist, WrenchStamped,
};
use crate::input::tracker::{HealthConfig, TrackerBank};
use crate::robot::{ArmReading, BaseState, CameraFrame, WrenchState};
use crate::teleop::cues::Pulse;
use crate::teleop::{SensorRole, TrackerSnapshot};
use futures::StreamExt;
use ros2_client::qos::{History, Reliability as DdsReliability, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile,
    Subscription,
};
use std::collections::VecDeque;
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// Most commands queued and not yet published; beyond this the oldest are dropped (and counted).
const OUTBOX_CAP: usize = 256;
/// Receipt times kept per stream for the rate estimate (s).
const RATE_WINDOW_S: f64 = 1.0;
/// Distinct problem texts remembered for de-duplication (the oldest is forgotten beyond this).
const PROBLEM_KINDS: usize = 64;

/// A command waiting for the DDS thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Outgoing {
    Arm { arm: usize, q: [f64; 6] },
    Gripper { arm: usize, g: f64 },
    Base { v: f64, w: f64 },
}

/// Per-topic statistics for `health()`.
#[derive(Debug, Clone, Default)]
pub(crate) struct StreamStats {
    pub topic: String,
    /// Messages accepted (only these count for staleness, rate and camera seq).
    pub count: u64,
    /// Receipt time of the last accepted message (s since epoch).
    pub last: Option<f64>,
    recent: VecDeque<f64>,
    /// Messages that arrived but could not be used (bad encoding, missing joints, NaN, ...), and
    /// why the last one was refused.
    pub rejected: u64,
    pub last_problem: Option<String>,
}

impl StreamStats {
    fn new(topic: &str) -> Self {
        StreamStats {
            topic: topic.to_string(),
            ..Default::default()
        }
    }
    /// An accepted message at `t`.
    fn hit(&mut self, t: f64) {
        self.count += 1;
        self.last = Some(t);
        self.recent.push_back(t);
        while self.recent.front().is_some_and(|&f| f < t - RATE_WINDOW_S) {
            self.recent.pop_front();
        }
    }
    /// A message that arrived and was refused (it does not make the stream fresh).
    fn reject(&mut self, why: &str) {
        self.rejected += 1;
        self.last_problem = Some(why.to_string());
    }
    /// Messages per second over the last second, as of `t`.
    pub fn rate(&self, t: f64) -> f64 {
        let n = self
            .recent
            .iter()
            .filter(|&&r| r >= t - RATE_WINDOW_S)
            .count();
        n as f64 / RATE_WINDOW_S
    }
}

/// The latest joy message and when it arrived.
#[derive(Debug, Clone)]
pub(crate) struct JoySample {
    pub axes: Vec<f32>,
    pub buttons: Vec<i32>,
    pub received: f64,
}

/// Problems for the operator, de-duplicated over time: the same text is handed out at most once per
/// `repeat_after_s`; repeats in between are counted and reported when the window ends.
#[derive(Debug, Default)]
pub(crate) struct Problems {
    repeat_after_s: f64,
    seen: Vec<Seen>,
    ready: Vec<String>,
}

#[derive(Debug)]
struct Seen {
    text: String,
    shown_at: f64,
    suppressed: u64,
}

impl Problems {
    pub fn new(repeat_after_s: f64) -> Problems {
        Problems {
            repeat_after_s,
            ..Problems::default()
        }
    }

    pub fn note(&mut self, text: String, t: f64) {
        let window = self.repeat_after_s;
        if let Some(s) = self.seen.iter_mut().find(|s| s.text == text) {
            if t - s.shown_at < window {
                s.suppressed += 1;
            } else {
                // A repeat after a quiet window: shown again (its suppressed count went out in `take`).
                s.shown_at = t;
                self.ready.push(text);
            }
            return;
        }
        if self.seen.len() >= PROBLEM_KINDS {
            if let Some(i) = (0..self.seen.len())
                .min_by(|&a, &b| self.seen[a].shown_at.total_cmp(&self.seen[b].shown_at))
            {
                self.seen.remove(i);
            }
        }
        self.seen.push(Seen {
            text: text.clone(),
            shown_at: t,
            suppressed: 0,
        });
        self.ready.push(text);
    }

    /// What to show as of `t`: new problems, and one line per problem whose window ended with
    /// repeats ("... (repeated 250 times in 5.0 s)").
    pub fn take(&mut self, t: f64) -> Vec<String> {
        for s in &mut self.seen {
            if s.suppressed > 0 && t - s.shown_at >= self.repeat_after_s {
                self.ready.push(format!(
                    "{} (repeated {} times in {:.1} s)",
                    s.text,
                    s.suppressed,
                    t - s.shown_at
                ));
                s.shown_at = t;
                s.suppressed = 0;
            }
        }
        std::mem::take(&mut self.ready)
    }
}

/// Latest values, written by the DDS thread. Arm/base/frame stamps are s since epoch.
#[derive(Debug, Default)]
pub(crate) struct Inbox {
    pub arms: [Option<ArmReading>; 2],
    pub base: Option<BaseState>,
    /// Per arm: the wrist F/T sensor's latest finite sample (stamp: s since the epoch).
    pub wrench: [Option<WrenchState>; 2],
    pub frames: Vec<Option<Arc<CameraFrame>>>,
    pub joy: Option<JoySample>,
    /// Index: STREAM_LEFT, STREAM_RIGHT, STREAM_ODOM, then cameras, then joy (when enabled).
    pub streams: Vec<StreamStats>,
    /// Problems for the operator, de-duplicated over time.
    pub problems: Problems,
    /// Per arm: how many times an accepted joint_states message followed a gap longer than
    /// `safety.stale_after_s` since the previous accepted one, and the last gap (s). The robot
    /// re-arms its first-command check when this changes (the arm may have moved meanwhile).
    pub gaps: [u64; 2],
    pub last_gap_s: [f64; 2],
    /// Commands dropped because the DDS thread fell behind, and publish errors.
    pub dropped_commands: u64,
    pub publish_errors: u64,
    /// Set by the DDS thread when it stops (error text, or "" for a normal stop).
    pub stopped: Option<String>,
}

pub(crate) const STREAM_LEFT: usize = 0;
pub(crate) const STREAM_ODOM: usize = 2;
pub(crate) const STREAM_CAMERAS: usize = 3;

pub(crate) struct Shared {
    pub epoch: Instant,
    /// A gap between accepted joint_states longer than this counts in `Inbox::gaps` (s).
    pub stale_after_s: f64,
    pub inbox: Mutex<Inbox>,
    pub outbox: Mutex<VecDeque<Outgoing>>,
    pub joy_stream: Option<usize>,
    /// The tracker's poses, when `--input tracker` subscribes them on this node.
    pub tracker: Option<Arc<Feed>>,
    /// Rumble patterns for the pad on the robot (`joy.feedback()`): the cue player sends, the DDS
    /// thread plays them on the joy node's feedback topic.
    pub feedback: Option<FeedbackQueue>,
}

/// The rumble patterns waiting for the DDS thread (both ends: the robot hands out senders).
pub(crate) type FeedbackQueue = (
    smol::channel::Sender<&'static [Pulse]>,
    smol::channel::Receiver<&'static [Pulse]>,
);

impl Shared {
    pub fn new(cfg: &RosConfig) -> Shared {
        let mut streams = vec![
            StreamStats::new(&cfg.arm_topic(0, &cfg.arms.joint_states_topic)),
            StreamStats::new(&cfg.arm_topic(1, &cfg.arms.joint_states_topic)),
            StreamStats::new(if cfg.base.enabled {
                &cfg.base.odom_topic
            } else {
                ""
            }),
        ];
        streams.extend(cfg.cameras.topics.iter().map(|t| StreamStats::new(t)));
        let joy_stream = cfg.joy.enabled.then(|| {
            streams.push(StreamStats::new(&cfg.joy.topic));
            streams.len() - 1
        });
        Shared {
            epoch: Instant::now(),
            stale_after_s: cfg.safety.stale_after_s,
            inbox: Mutex::new(Inbox {
                frames: vec![None; cfg.cameras.names.len()],
                streams,
                problems: Problems::new(cfg.reporting.repeat_after_s),
                ..Inbox::default()
            }),
            outbox: Mutex::new(VecDeque::new()),
            joy_stream,
            tracker: None,
            // A few patterns queue at most: a cue that cannot be played soon is worth nothing.
            feedback: cfg.joy.feedback().map(|_| smol::channel::bounded(4)),
        }
    }

    pub fn elapsed(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// A poisoned lock only means a panic elsewhere while holding it; the plain data is still usable.
    pub fn inbox(&self) -> MutexGuard<'_, Inbox> {
        self.inbox.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub fn push(&self, cmd: Outgoing) {
        let mut out = self.outbox.lock().unwrap_or_else(|e| e.into_inner());
        out.push_back(cmd);
        if out.len() > OUTBOX_CAP {
            out.pop_front();
            drop(out);
            self.inbox().dropped_commands += 1;
        }
    }

    pub(crate) fn take_outgoing(&self) -> Vec<Outgoing> {
        let mut out = self.outbox.lock().unwrap_or_else(|e| e.into_inner());
        out.drain(..).collect()
    }
}

pub(crate) fn qos(q: StreamQos) -> QosProfile {
    let base = QosProfile::publisher_default().history(History::KeepLast { depth: q.depth });
    match q.reliability {
        Reliability::Reliable => base.reliability(DdsReliability::Reliable {
            when_full: WhenFull::DEFAULT,
        }),
        Reliability::BestEffort => base.reliability(DdsReliability::BestEffort),
    }
}

#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error("cannot start ROS 2 (DDS domain {domain}): {message}")]
    Start { domain: u16, message: String },
    #[error("ROS 2 topic {topic}: {message}")]
    Topic { topic: String, message: String },
}

fn topic_err(topic: &str) -> impl Fn(String) -> NodeError + '_ {
    move |message| NodeError::Topic {
        topic: topic.to_string(),
        message,
    }
}

type Task<'a> = Pin<Box<dyn Future<Output = ()> + 'a>>;

/// Runs the node until the robot drops `wake`'s sender. `ready` gets Ok once every publisher and
/// subscription exists, or the error that prevented it.
pub(crate) fn run(
    cfg: RosConfig,
    shared: Arc<Shared>,
    wake: smol::channel::Receiver<()>,
    ready: std::sync::mpsc::Sender<Result<(), NodeError>>,
) {
    let result = run_inner(&cfg, &shared, wake, &ready);
    let text = match result {
        Ok(()) => String::new(),
        Err(e) => {
            let t = e.to_string();
            // If startup failed the robot learns it through `ready`; afterwards through `stopped`.
            let _ = ready.send(Err(e));
            t
        }
    };
    shared.inbox().stopped = Some(text);
}

/// A context on the configured domain and a node `name` in the configured namespace (no rosout, no
/// parameter services). The context must live as long as the node.
fn start_node(cfg: &RosConfig, name: &str) -> Result<(Context, Node), NodeError> {
    let domain = cfg.domain_id;
    let start_err = |message: String| NodeError::Start { domain, message };
    let context = Context::with_options(ContextOptions::new().domain_id(domain))
        .map_err(|e| start_err(format!("{e:?}")))?;
    let node_name = NodeName::new(&cfg.node_namespace, name)
        .map_err(|e| start_err(format!("node name {name:?}: {e:?}")))?;
    let node = context
        .new_node(
            node_name,
            NodeOptions::new()
                .enable_rosout(false)
                .start_parameter_services(false),
        )
        .map_err(|e| start_err(format!("{e:?}")))?;
    Ok((context, node))
}

fn run_inner(
    cfg: &RosConfig,
    shared: &Arc<Shared>,
    wake: smol::channel::Receiver<()>,
    ready: &std::sync::mpsc::Sender<Result<(), NodeError>>,
) -> Result<(), NodeError> {
    let domain = cfg.domain_id;
    let start_err = |e: String| NodeError::Start { domain, message: e };
    let (_context, mut node) = start_node(cfg, &cfg.node_name)?;

    // One macro-free helper per direction keeps the create calls readable.
    macro_rules! topic {
        ($name:expr, $pkg:expr, $ty:expr, $qos:expr) => {{
            let name: &str = $name;
            let ros_name = Name::parse(name).map_err(|e| topic_err(name)(format!("{e:?}")))?;
            node.create_topic(&ros_name, MessageTypeName::new($pkg, $ty), &qos($qos))
                .map_err(|e| topic_err(name)(format!("{e:?}")))?
        }};
    }

    let q = cfg.qos;
    let mut group_pubs = Vec::new();
    let mut single_pubs = Vec::new();
    let mut state_subs = Vec::new();
    for arm in 0..2 {
        let t = cfg.arm_topic(arm, &cfg.arms.joint_group_topic);
        let topic = topic!(&t, "interbotix_xs_msgs", "JointGroupCommand", q.commands);
        group_pubs.push(
            node.create_publisher::<JointGroupCommand>(&topic, None)
                .map_err(|e| topic_err(&t)(format!("{e:?}")))?,
        );
        let t = cfg.arm_topic(arm, &cfg.arms.joint_single_topic);
        let topic = topic!(&t, "interbotix_xs_msgs", "JointSingleCommand", q.commands);
        single_pubs.push(
            node.create_publisher::<JointSingleCommand>(&topic, None)
                .map_err(|e| topic_err(&t)(format!("{e:?}")))?,
        );
        let t = cfg.arm_topic(arm, &cfg.arms.joint_states_topic);
        let topic = topic!(&t, "sensor_msgs", "JointState", q.joint_states);
        state_subs.push(
            node.create_subscription::<JointState>(&topic, None)
                .map_err(|e| topic_err(&t)(format!("{e:?}")))?,
        );
    }
    let mut wrench_subs = Vec::new();
    for arm in 0..2 {
        if cfg.arms.wrench_topic.is_empty() {
            continue;
        }
        let t = cfg.arm_topic(arm, &cfg.arms.wrench_topic);
        let topic = topic!(&t, "geometry_msgs", "WrenchStamped", q.wrench);
        wrench_subs.push((
            arm,
            node.create_subscription::<WrenchStamped>(&topic, None)
                .map_err(|e| topic_err(&t)(format!("{e:?}")))?,
            t,
        ));
    }
    let (cmd_vel_pub, odom_sub) = if cfg.base.enabled {
        let t = &cfg.base.cmd_vel_topic;
        let topic = topic!(t, "geometry_msgs", "Twist", q.cmd_vel);
        let p = node
            .create_publisher::<Twist>(&topic, None)
            .map_err(|e| topic_err(t)(format!("{e:?}")))?;
        let t = &cfg.base.odom_topic;
        let topic = topic!(t, "nav_msgs", "Odometry", q.odom);
        let s = node
            .create_subscription::<Odometry>(&topic, None)
            .map_err(|e| topic_err(t)(format!("{e:?}")))?;
        (Some(p), Some(s))
    } else {
        (None, None)
    };
    let mut camera_subs = Vec::new();
    for t in &cfg.cameras.topics {
        let topic = topic!(t, "sensor_msgs", "Image", q.cameras);
        camera_subs.push(
            node.create_subscription::<Image>(&topic, None)
                .map_err(|e| topic_err(t)(format!("{e:?}")))?,
        );
    }
    let joy_sub = if cfg.joy.enabled {
        let t = &cfg.joy.topic;
        let topic = topic!(t, "sensor_msgs", "Joy", q.joy);
        Some(
            node.create_subscription::<Joy>(&topic, None)
                .map_err(|e| topic_err(t)(format!("{e:?}")))?,
        )
    } else {
        None
    };
    let feedback_pub = match (cfg.joy.feedback(), &shared.feedback) {
        (Some(t), Some((_, rx))) => {
            let (pkg, ty) = ("sensor_msgs", feedback_type_name(cfg.joy.feedback_type));
            let topic = topic!(&t, pkg, ty, q.joy);
            let p = match cfg.joy.feedback_type {
                FeedbackType::JoyFeedback => FeedbackPub::One(
                    node.create_publisher::<JoyFeedback>(&topic, None)
                        .map_err(|e| topic_err(&t)(format!("{e:?}")))?,
                ),
                FeedbackType::JoyFeedbackArray => FeedbackPub::Array(
                    node.create_publisher::<JoyFeedbackArray>(&topic, None)
                        .map_err(|e| topic_err(&t)(format!("{e:?}")))?,
                ),
            };
            Some((p, rx.clone()))
        }
        _ => None,
    };
    let tracker_subs = match &shared.tracker {
        Some(feed) => subscribe_poses(&mut node, feed, q.tracker)?,
        None => Vec::new(),
    };
    let spinner = node.spinner().map_err(|e| start_err(format!("{e:?}")))?;
    let _ = ready.send(Ok(()));

    let mut tasks: Vec<Task> = Vec::new();
    tasks.push(Box::pin(async move {
        // Discovery bookkeeping for ROS graph tools; its end (node dropped) is not an error.
        let _ = spinner.spin().await;
    }));
    for (arm, sub) in state_subs.iter().enumerate() {
        let shared = shared.clone();
        let names = cfg.arms.joint_names.clone();
        let gripper = cfg.arms.gripper_joint.clone();
        tasks.push(Box::pin(sub.async_stream().for_each(move |r| {
            if let Ok((msg, _)) = r {
                on_joint_state(&shared, arm, &names, &gripper, &msg);
            }
            async {}
        })));
    }
    for (arm, sub, topic) in &wrench_subs {
        let (shared, arm) = (shared.clone(), *arm);
        tasks.push(Box::pin(sub.async_stream().for_each(move |r| {
            if let Ok((msg, _)) = r {
                on_wrench(&shared, arm, topic, &msg);
            }
            async {}
        })));
    }
    if let Some(sub) = &odom_sub {
        let shared = shared.clone();
        tasks.push(Box::pin(sub.async_stream().for_each(move |r| {
            if let Ok((msg, _)) = r {
                on_odom(&shared, &msg);
            }
            async {}
        })));
    }
    for (cam, sub) in camera_subs.iter().enumerate() {
        let shared = shared.clone();
        let name = cfg.cameras.names[cam].clone();
        tasks.push(Box::pin(sub.async_stream().for_each(move |r| {
            if let Ok((msg, _)) = r {
                on_image(&shared, cam, &name, &msg);
            }
            async {}
        })));
    }
    if let (Some(sub), Some(stream)) = (&joy_sub, shared.joy_stream) {
        let shared = shared.clone();
        tasks.push(Box::pin(sub.async_stream().for_each(move |r| {
            if let Ok((msg, _)) = r {
                let t = shared.elapsed();
                let mut inbox = shared.inbox();
                inbox.streams[stream].hit(t);
                inbox.joy = Some(JoySample {
                    axes: msg.axes,
                    buttons: msg.buttons,
                    received: t,
                });
            }
            async {}
        })));
    }

    if let Some(feed) = &shared.tracker {
        tasks.extend(pose_tasks(&tracker_subs, feed));
    }
    if let Some((p, rx)) = &feedback_pub {
        let shared = shared.clone();
        tasks.push(Box::pin(async move {
            while let Ok(pattern) = rx.recv().await {
                if !play_feedback(p, pattern).await {
                    shared.inbox().publish_errors += 1;
                }
            }
        }));
    }

    let publisher = async {
        // Ends when the robot drops its sender; what was queued before that is still published.
        loop {
            let open = wake.recv().await.is_ok();
            for cmd in shared.take_outgoing() {
                let ok = match cmd {
                    Outgoing::Arm { arm, q } => group_pubs[arm]
                        .async_publish(JointGroupCommand {
                            name: cfg.arms.group_name.clone(),
                            cmd: q.iter().map(|&v| v as f32).collect(),
                        })
                        .await
                        .is_ok(),
                    Outgoing::Gripper { arm, g } => single_pubs[arm]
                        .async_publish(JointSingleCommand {
                            name: cfg.arms.gripper_name.clone(),
                            cmd: g as f32,
                        })
                        .await
                        .is_ok(),
                    Outgoing::Base { v, w } => match &cmd_vel_pub {
                        Some(p) => {
                            let mut t = Twist::default();
                            t.linear.x = v;
                            t.angular.z = w;
                            p.async_publish(t).await.is_ok()
                        }
                        None => true,
                    },
                };
                if !ok {
                    shared.inbox().publish_errors += 1;
                }
            }
            if !open {
                break;
            }
        }
        // Give reliable writers a moment to hand the last (hold) commands to the wire.
        smol::Timer::after(Duration::from_millis(100)).await;
    };
    let subscriptions = futures::future::join_all(tasks);
    smol::block_on(futures::future::select(Box::pin(publisher), subscriptions));
    Ok(())
}

/// What the DDS side writes and the device reads. Times are s since `epoch` (monotonic).
pub(crate) struct Feed {
    epoch: Instant,
    bank: Mutex<TrackerBank>,
    /// Each role with its topic, in `[tracker] roles` order.
    pub topics: Vec<(SensorRole, String)>,
    /// Set when a node of our own stops (error text, or "" for a normal stop).
    stopped: Mutex<Option<String>>,
}

impl Feed {
    pub(crate) fn new(cfg: &RosConfig, health: HealthConfig) -> Feed {
        let topics = cfg.tracker.role_topics();
        let roles: Vec<SensorRole> = topics.iter().map(|(r, _)| *r).collect();
        Feed {
            epoch: Instant::now(),
            bank: Mutex::new(TrackerBank::new(&roles, health)),
            topics,
            stopped: Mutex::new(None),
        }
    }

    pub(crate) fn elapsed(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// A poisoned lock only means a panic elsewhere while holding it; the plain data is still usable.
    pub fn bank(&self) -> MutexGuard<'_, TrackerBank> {
        self.bank.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// One message for `role`, dated on receipt. Malformed poses are counted by the bank, not used.
    pub(crate) fn on_pose(&self, role: SensorRole, msg: &PoseStamped) {
        let (p, o) = (msg.pose.position, msg.pose.orientation);
        let t = self.elapsed();
        self.bank()
            .push(role, t, [p.x, p.y, p.z], [o.x, o.y, o.z, o.w]);
    }

    /// What stopped a node of the tracker's own (None: running, or on the robot's node).
    pub fn stopped(&self) -> Option<String> {
        self.stopped
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The bank as of now (on the feed's clock: only ages and rates leave it, so no mapping).
    /// And what reached the bank since the last snapshot (for the input log), in one lock.
    pub fn snapshot_logged(&self) -> (TrackerSnapshot, crate::input::tracker::BankLog) {
        let t = self.elapsed();
        self.bank().snapshot_logged(t)
    }
}

pub(crate) type PoseSubs = Vec<(SensorRole, Subscription<PoseStamped>)>;

/// Creates one subscription per configured role on `node`.
pub(crate) fn subscribe_poses(
    node: &mut Node,
    feed: &Feed,
    q: StreamQos,
) -> Result<PoseSubs, NodeError> {
    let mut subs = Vec::new();
    for (role, t) in &feed.topics {
        let err = |e: String| NodeError::Topic {
            topic: t.clone(),
            message: e,
        };
        let name = Name::parse(t).map_err(|e| err(format!("{e:?}")))?;
        let topic = node
            .create_topic(
                &name,
                MessageTypeName::new("geometry_msgs", "PoseStamped"),
                &qos(q),
            )
            .map_err(|e| err(format!("{e:?}")))?;
        let sub = node
            .create_subscription::<PoseStamped>(&topic, None)
            .map_err(|e| err(format!("{e:?}")))?;
        subs.push((*role, sub));
    }
    Ok(subs)
}

/// One F/T sample of `arm`, dated on receipt; a non-finite one is counted, not used (the force limit
/// then sees the previous sample age and, past `force.stale_s`, no force source).
fn on_wrench(shared: &Shared, arm: usize, topic: &str, msg: &WrenchStamped) {
    let (f, m) = (msg.wrench.force, msg.wrench.torque);
    let force = [f.x, f.y, f.z];
    let torque = [m.x, m.y, m.z];
    let t = shared.elapsed();
    let mut inbox = shared.inbox();
    if force.iter().chain(&torque).all(|v| v.is_finite()) {
        inbox.wrench[arm] = Some(WrenchState {
            force,
            torque,
            stamp: t,
        });
    } else {
        // Refused: the last good sample ages out (older than force.stale_s is no force source).
        let text = format!(
            "{topic}: WrenchStamped with a non-finite value refused: the force limit gets no \
             sample from it; check the F/T driver"
        );
        inbox.problems.note(text, t);
    }
}

/// One task per subscription: every sample into the bank.
pub(crate) fn pose_tasks<'a>(subs: &'a PoseSubs, feed: &Arc<Feed>) -> Vec<Task<'a>> {
    subs.iter()
        .map(|(role, sub)| {
            let (role, feed) = (*role, feed.clone());
            Box::pin(sub.async_stream().for_each(move |r| {
                if let Ok((msg, _)) = r {
                    feed.on_pose(role, &msg);
                }
                async {}
            })) as Task<'a>
        })
        .collect()
}

/// The tracker's own node (no robot: `--robot sim`) until `stop`'s sender is dropped; `ready` gets
/// Ok once the subscriptions exist, or the error that prevented them.
pub(crate) fn run_tracker(
    cfg: &RosConfig,
    feed: &Arc<Feed>,
    stop: smol::channel::Receiver<()>,
    ready: std::sync::mpsc::Sender<Result<(), NodeError>>,
) {
    let text = match run_own_tracker(cfg, feed, stop, &ready) {
        Ok(()) => String::new(),
        Err(e) => {
            let t = e.to_string();
            let _ = ready.send(Err(e));
            t
        }
    };
    *feed.stopped.lock().unwrap_or_else(|e| e.into_inner()) = Some(text);
}

fn run_own_tracker(
    cfg: &RosConfig,
    feed: &Arc<Feed>,
    stop: smol::channel::Receiver<()>,
    ready: &std::sync::mpsc::Sender<Result<(), NodeError>>,
) -> Result<(), NodeError> {
    let domain = cfg.domain_id;
    let start_err = |message: String| NodeError::Start { domain, message };
    let (_context, mut node) = start_node(cfg, &format!("{}_tracker", cfg.node_name))?;
    let subs = subscribe_poses(&mut node, feed, cfg.qos.tracker)?;
    let spinner = node.spinner().map_err(|e| start_err(format!("{e:?}")))?;
    let _ = ready.send(Ok(()));
    let mut all = pose_tasks(&subs, feed);
    all.push(Box::pin(async move {
        let _ = spinner.spin().await;
    }));
    let stopped = Box::pin(async move {
        // Ends when the device drops its sender.
        let _ = stop.recv().await;
    });
    smol::block_on(futures::future::select(
        stopped,
        futures::future::join_all(all),
    ));
    Ok(())
}

fn on_joint_state(
    shared: &Shared,
    arm: usize,
    names: &[String; 6],
    gripper: &str,
    msg: &JointState,
) {
    let t = shared.elapsed();
    let mut inbox = shared.inbox();
    let stream = STREAM_LEFT + arm;
    match joint_state_to_arm(names, gripper, msg) {
        Ok(mut s) => {
            if let Some(prev) = inbox.streams[stream].last {
                if t - prev > shared.stale_after_s {
                    inbox.gaps[arm] += 1;
                    inbox.last_gap_s[arm] = t - prev;
                }
            }
            inbox.streams[stream].hit(t);
            s.stamp = t;
            inbox.arms[arm] = Some(s);
        }
        Err(e) => {
            // Refused: the stream does not become fresh, the last good state stays.
            inbox.streams[stream].reject(&e);
            let text = format!("{}: {e}", inbox.streams[stream].topic);
            inbox.problems.note(text, t);
        }
    }
}

/// Maps a JointState by name onto the arm (stamp left 0). Missing velocity/effort count as 0.
pub(crate) fn joint_state_to_arm(
    names: &[String; 6],
    gripper: &str,
    msg: &JointState,
) -> Result<ArmReading, String> {
    let find = |n: &str| -> Result<usize, String> {
        let i = msg.name.iter().position(|m| m == n).ok_or_else(|| {
            format!(
                "joint {n:?} missing (the message names {:?}); check arms.joint_names",
                msg.name
            )
        })?;
        if i >= msg.position.len() || !msg.position[i].is_finite() {
            return Err(format!("joint {n:?} has no finite position"));
        }
        Ok(i)
    };
    let val = |v: &Vec<f64>, i: usize| v.get(i).copied().filter(|x| x.is_finite()).unwrap_or(0.0);
    let mut s = ArmReading::default();
    for (j, n) in names.iter().enumerate() {
        let i = find(n)?;
        s.q[j] = msg.position[i];
        s.dq[j] = val(&msg.velocity, i);
        s.effort[j] = val(&msg.effort, i);
    }
    let i = find(gripper)?;
    s.gripper = msg.position[i];
    s.gripper_dq = val(&msg.velocity, i);
    s.gripper_effort = val(&msg.effort, i);
    Ok(s)
}

fn on_odom(shared: &Shared, msg: &Odometry) {
    let t = shared.elapsed();
    let base = BaseState {
        v: msg.twist.twist.linear.x,
        w: msg.twist.twist.angular.z,
        x: msg.pose.pose.position.x,
        y: msg.pose.pose.position.y,
        theta: msg.yaw(),
        stamp: t,
    };
    let mut inbox = shared.inbox();
    inbox.streams[STREAM_ODOM].hit(t);
    inbox.base = Some(base);
}

fn on_image(shared: &Shared, cam: usize, name: &str, msg: &Image) {
    // Convert outside the lock: a 640x480 copy must not hold up the control loop.
    let converted = msgs::to_rgb8(msg);
    let t = shared.elapsed();
    let mut inbox = shared.inbox();
    let stream = STREAM_CAMERAS + cam;
    match converted {
        Ok(rgb) => {
            inbox.streams[stream].hit(t);
            let seq = inbox.streams[stream].count;
            inbox.frames[cam] = Some(Arc::new(CameraFrame {
                camera: name.to_string(),
                width: msg.width,
                height: msg.height,
                rgb: Arc::new(rgb),
                stamp: t,
                seq,
            }));
        }
        Err(e) => {
            inbox.streams[stream].reject(&e.to_string());
            let text = format!("{}: {e}", inbox.streams[stream].topic);
            inbox.problems.note(text, t);
        }
    }
}

/// The feedback topic's publisher, of the type the joy node takes.
enum FeedbackPub {
    One(ros2_client::Publisher<JoyFeedback>),
    Array(ros2_client::Publisher<JoyFeedbackArray>),
}

fn feedback_type_name(t: FeedbackType) -> &'static str {
    match t {
        FeedbackType::JoyFeedback => "JoyFeedback",
        FeedbackType::JoyFeedbackArray => "JoyFeedbackArray",
    }
}

/// One rumble pattern as the joy node plays it (`cues::one_motor_steps`). False if a publish failed.
async fn play_feedback(p: &FeedbackPub, pattern: &[Pulse]) -> bool {
    let mut ok = true;
    for (intensity, hold_ms) in crate::teleop::cues::one_motor_steps(pattern) {
        ok &= publish_rumble(p, intensity).await;
        if hold_ms > 0 {
            smol::Timer::after(Duration::from_millis(u64::from(hold_ms))).await;
        }
    }
    ok
}

async fn publish_rumble(p: &FeedbackPub, intensity: f32) -> bool {
    let f = JoyFeedback::rumble(intensity);
    match p {
        FeedbackPub::One(p) => p.async_publish(f).await.is_ok(),
        FeedbackPub::Array(p) => p
            .async_publish(JoyFeedbackArray { array: vec![f] })
            .await
            .is_ok(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The arm's joint names as the driver publishes them (from the arm model, not spelled again).
    fn names() -> [String; 6] {
        crate::kinematics::ArmModel::vx300s().joint_names
    }

    #[test]
    fn joint_states_map_by_name_in_any_order() {
        let msg = JointState {
            name: [
                "gripper",
                "elbow",
                "waist",
                "shoulder",
                "wrist_rotate",
                "wrist_angle",
                "forearm_roll",
            ]
            .map(String::from)
            .to_vec(),
            position: vec![0.7, 3.0, 1.0, 2.0, 6.0, 5.0, 4.0],
            velocity: vec![0.1, 0.3],
            effort: vec![],
            ..Default::default()
        };
        let s = joint_state_to_arm(&names(), "gripper", &msg).unwrap();
        assert_eq!(s.q, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(s.gripper, 0.7);
        assert_eq!(s.gripper_dq, 0.1);
        assert_eq!(s.dq[2], 0.3);
        assert_eq!(s.dq[0], 0.0);
    }

    #[test]
    fn joint_states_missing_a_joint_are_rejected_with_its_name() {
        let msg = JointState {
            name: vec!["waist".into()],
            position: vec![0.0],
            ..Default::default()
        };
        let e = joint_state_to_arm(&names(), "gripper", &msg).unwrap_err();
        assert!(e.contains("\"shoulder\" missing"), "{e}");
    }

    #[test]
    fn the_same_problem_is_shown_once_per_window_with_the_count_of_repeats() {
        let mut p = Problems::new(5.0);
        // 100 Hz for 2 s: one line, and nothing more while the window lasts.
        for i in 0..200 {
            p.note(
                "/x: joint \"waist\" has no finite position".into(),
                i as f64 * 0.01,
            );
        }
        p.note("/y: other".into(), 1.0);
        let first = p.take(2.0);
        assert_eq!(first.len(), 2, "{first:?}");
        assert!(p.take(4.9).is_empty());
        // The window ends: the repeats are reported once, with their count.
        let later = p.take(5.0);
        assert_eq!(later.len(), 1, "{later:?}");
        assert!(
            later[0].contains("repeated 199 times in 5.0 s"),
            "{later:?}"
        );
        assert!(p.take(20.0).is_empty());
        // A repeat after a quiet window is shown again at once.
        p.note("/y: other".into(), 21.0);
        assert_eq!(p.take(21.0), vec!["/y: other".to_string()]);
    }

    fn shared() -> Shared {
        let mut cfg = RosConfig::default();
        cfg.cameras.names.clear();
        cfg.cameras.topics.clear();
        Shared::new(&cfg)
    }

    fn good_state() -> JointState {
        let mut names: Vec<String> = names().to_vec();
        names.push("gripper".into());
        JointState {
            name: names,
            position: vec![0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 0.62],
            ..Default::default()
        }
    }

    #[test]
    fn rejected_joint_states_do_not_make_the_stream_fresh() {
        let s = shared();
        let mut bad = good_state();
        bad.position[0] = f64::NAN;
        for _ in 0..50 {
            on_joint_state(&s, 0, &names(), "gripper", &bad);
        }
        let inbox = s.inbox();
        let st = &inbox.streams[STREAM_LEFT];
        assert_eq!((st.count, st.last, st.rejected), (0, None, 50));
        assert!(st.last_problem.as_ref().unwrap().contains("waist"));
        assert!(inbox.arms[0].is_none());
    }

    #[test]
    fn a_non_finite_wrench_is_refused_and_told_once() {
        use super::super::msgs::WrenchStamped;
        let s = shared();
        let mut w = WrenchStamped::default();
        w.wrench.force.z = -6.5;
        on_wrench(&s, 1, "/follower_right/ft/wrench", &w);
        let good = s.inbox().wrench[1].unwrap();
        assert_eq!(good.force, [0.0, 0.0, -6.5]);
        w.wrench.torque.x = f64::NAN;
        for _ in 0..20 {
            on_wrench(&s, 1, "/follower_right/ft/wrench", &w);
        }
        let mut inbox = s.inbox();
        assert_eq!(
            inbox.wrench[1].unwrap().stamp,
            good.stamp,
            "the good sample stays (and ages)"
        );
        let told = inbox.problems.take(s.elapsed());
        assert_eq!(told.len(), 1, "{told:?}");
        assert!(told[0].starts_with(
            "/follower_right/ft/wrench: WrenchStamped with a non-finite value refused"
        ));
    }

    #[test]
    fn an_accepted_message_after_a_silence_counts_as_a_gap() {
        let s = shared();
        on_joint_state(&s, 0, &names(), "gripper", &good_state());
        on_joint_state(&s, 0, &names(), "gripper", &good_state());
        assert_eq!(s.inbox().gaps, [0, 0]);
        // Back-date the last accepted message: the next one follows a 0.5 s gap.
        let back = s.elapsed() - 0.5;
        s.inbox().streams[STREAM_LEFT].last = Some(back);
        on_joint_state(&s, 0, &names(), "gripper", &good_state());
        let inbox = s.inbox();
        assert_eq!(inbox.gaps, [1, 0]);
        assert!(inbox.last_gap_s[0] >= 0.5);
    }

    #[test]
    fn rates_count_the_last_second() {
        let mut s = StreamStats::new("/x");
        for i in 0..300 {
            s.hit(i as f64 * 0.01);
        }
        assert!((s.rate(2.99) - 100.0).abs() <= 1.0, "{}", s.rate(2.99));
        assert_eq!(s.rate(10.0), 0.0);
        assert_eq!(s.count, 300);
    }
}
