//! A 6-DoF tracker over ROS 2 (`--input tracker`, SPEC §6): one `geometry_msgs/PoseStamped` topic per
//! sensor role (`[tracker]` in ros.toml), as vrpn_mocap or a Polhemus / VR bridge publishes them. Read
//! best effort, keep last (a best-effort reader matches reliable and best-effort publishers alike).
//!
//! Every sample is pushed, on the DDS thread (`node::Feed`), into one shared `TrackerBank`
//! (`crate::input::tracker`) with its receipt time: the health checks need every sample (a frozen
//! run is counted sample by sample). The lock is held for one push; the control loop's
//! `snapshot` takes it once per tick and never waits on the network. Like `/joy`, the header stamp
//! is not trusted: ages are receipt ages, so a dead publisher goes stale and then lost by itself.
//!
//! The subscriptions live either on the ROS 2 robot's node (`Ros2Robot::tracker_device`, for
//! `--robot ros2`) or on a node of their own ([`TrackerDevice::start`], e.g. a VR source against
//! the simulated robot). An input device: it never commands anything.

use super::config::RosConfig;
use super::node::{run_tracker, Feed, NodeError};
use crate::input::tracker::HealthConfig;
use crate::input::{DeviceState, DeviceStatus, InputDevice};
use crate::teleop::{InputSnapshot, SensorRole, SensorState, TrackerSnapshot};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long `start` waits for its own node to create the subscriptions (s).
const NODE_START_S: u64 = 10;
/// How long dropping the device waits for its own node's thread to end (s).
const STOP_WAIT_S: f64 = 2.0;

/// A node of the device's own: its thread, stopped by closing `stop`.
struct OwnNode {
    stop: Option<smol::channel::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for OwnNode {
    fn drop(&mut self) {
        self.stop = None;
        if let Some(t) = self.thread.take() {
            let deadline = Instant::now() + Duration::from_secs_f64(STOP_WAIT_S);
            while !t.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
    }
}

/// The tracker as an input device: `tracker: Some(..)` every tick, no pad state (`stamp: None`: it
/// vouches for no buttons; the merge takes `tracker` from the first device that has one).
pub struct TrackerDevice {
    feed: Arc<Feed>,
    last: Option<TrackerSnapshot>,
    /// What reached the bank before the last snapshot (`InputDevice::take_tracker_log`).
    log: Option<crate::input::tracker::BankLog>,
    _node: Option<OwnNode>,
}

impl TrackerDevice {
    pub(crate) fn new(feed: Arc<Feed>) -> TrackerDevice {
        TrackerDevice {
            feed,
            last: None,
            log: None,
            _node: None,
        }
    }

    /// The tracker on a ROS 2 node of its own (domain, node name + `_tracker`, `[tracker]` and
    /// `qos.tracker` from `cfg`). Returns once every subscription exists; publishers are matched
    /// as DDS discovers them.
    pub fn start(cfg: &RosConfig, health: HealthConfig) -> Result<TrackerDevice, NodeError> {
        let feed = Arc::new(Feed::new(cfg, health));
        let (stop_tx, stop_rx) = smol::channel::bounded::<()>(1);
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let domain = cfg.domain_id;
        let start_err = move |message: String| NodeError::Start { domain, message };
        let thread = {
            let (cfg, feed) = (cfg.clone(), feed.clone());
            std::thread::Builder::new()
                .name("ros2-tracker".into())
                .spawn(move || run_tracker(&cfg, &feed, stop_rx, ready_tx))
                .map_err(|e| start_err(format!("cannot start the tracker's DDS thread: {e}")))?
        };
        let node = OwnNode {
            stop: Some(stop_tx),
            thread: Some(thread),
        };
        match ready_rx.recv_timeout(Duration::from_secs(NODE_START_S)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => {
                return Err(start_err(format!(
                    "the tracker's ROS 2 node did not start within {NODE_START_S} s"
                )))
            }
        }
        Ok(TrackerDevice {
            feed,
            last: None,
            log: None,
            _node: Some(node),
        })
    }

    /// The roles and their topics, in `[tracker] roles` order.
    pub fn topics(&self) -> &[(SensorRole, String)] {
        &self.feed.topics
    }

    /// Samples refused as malformed (non-finite, not a rotation), per role.
    pub fn rejected(&self, role: SensorRole) -> u64 {
        self.feed.bank().sensor(role).map_or(0, |h| h.rejected())
    }
}

impl InputDevice for TrackerDevice {
    fn tap(&mut self, cmd: crate::teleop::TapCommand, _now: f64) {
        // The bank's times are the feed's receipt clock.
        let t = self.feed.elapsed();
        self.feed.bank().tap_command(cmd, t);
    }

    fn tap_setup(
        &mut self,
        cfg: crate::input::gesture::TapConfig,
        template: Option<crate::input::gesture::TapTemplate>,
    ) {
        self.feed.bank().set_tap(cfg, template);
    }

    fn take_tap_template(&mut self) -> Option<crate::input::gesture::TapTemplate> {
        self.feed.bank().take_tap_template()
    }

    fn take_tracker_log(&mut self) -> Option<crate::input::tracker::BankLog> {
        self.log.take()
    }

    fn snapshot(&mut self, _now: f64) -> InputSnapshot {
        let (s, log) = self.feed.snapshot_logged();
        self.last = Some(s);
        self.log = Some(log);
        InputSnapshot {
            tracker: Some(s),
            stamp: None,
            ..Default::default()
        }
    }

    fn status(&self) -> DeviceStatus {
        let stopped = self.feed.stopped();
        let (state, detail) = match (&stopped, &self.last) {
            (Some(e), _) => (
                DeviceState::Lost,
                if e.is_empty() {
                    "tracker node stopped".to_string()
                } else {
                    format!("tracker node stopped: {e}")
                },
            ),
            (None, None) => (DeviceState::Absent, "no snapshot yet".to_string()),
            (None, Some(s)) => status_of(s, &self.feed.topics),
        };
        DeviceStatus {
            name: "ros tracker".into(),
            state,
            detail,
        }
    }
}

/// "trackers 4/4 ok, 120 Hz", "trackers 3/4 ok, 120 Hz; right_index stale", "no pose on
/// /tracker/left_index/pose, ... yet".
fn status_of(s: &TrackerSnapshot, topics: &[(SensorRole, String)]) -> (DeviceState, String) {
    let readings: Vec<_> = topics
        .iter()
        .filter_map(|(r, t)| s.get(*r).map(|x| (*r, t, x)))
        .collect();
    let n = readings.len();
    if readings.iter().all(|(_, _, x)| x.count == 0) {
        let names: Vec<&str> = readings.iter().map(|(_, t, _)| t.as_str()).collect();
        return (
            DeviceState::Absent,
            format!("no pose on {} yet", names.join(", ")),
        );
    }
    let ok: Vec<_> = readings
        .iter()
        .filter(|(_, _, x)| x.state == SensorState::Ok)
        .collect();
    let rate = if ok.is_empty() {
        0.0
    } else {
        ok.iter().map(|(_, _, x)| x.rate_hz).sum::<f64>() / ok.len() as f64
    };
    let mut detail = format!("trackers {}/{n} ok, {rate:.0} Hz", ok.len());
    let bad: Vec<String> = readings
        .iter()
        .filter(|(_, _, x)| x.state != SensorState::Ok)
        .map(|(r, _, x)| format!("{} {}", r.name(), x.state.name()))
        .collect();
    if !bad.is_empty() {
        detail += &format!("; {}", bad.join(", "));
    }
    let state = if ok.len() == n {
        DeviceState::Connected
    } else if readings
        .iter()
        .all(|(_, _, x)| x.state == SensorState::Lost)
    {
        DeviceState::Lost
    } else {
        DeviceState::Idle
    };
    (state, detail)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::tracker::TrackerBank;
    use crate::robot::ros2::msgs::{Pose, PoseStamped, Quaternion, Vector3};

    fn pose(x: f64, y: f64, z: f64) -> PoseStamped {
        PoseStamped {
            pose: Pose {
                position: Vector3 { x, y, z },
                orientation: Quaternion {
                    w: 1.0,
                    ..Default::default()
                },
            },
            ..Default::default()
        }
    }

    #[test]
    fn samples_reach_the_snapshot_and_the_status_names_what_is_wrong() {
        let feed = Arc::new(Feed::new(&RosConfig::default(), HealthConfig::default()));
        let mut dev = TrackerDevice::new(feed.clone());
        let s = dev.snapshot(0.0);
        assert_eq!(s.stamp, None, "a tracker vouches for no pad state");
        let t = s.tracker.unwrap();
        assert_eq!(
            t.get(SensorRole::RightIndex).map(|r| r.state),
            Some(SensorState::Lost)
        );
        assert!(t.get(SensorRole::Foot).is_none(), "not configured");
        let st = dev.status();
        assert_eq!(st.state, DeviceState::Absent);
        assert!(st.detail.contains("/tracker/left_index/pose"), "{st:?}");

        for (i, role) in [
            SensorRole::LeftIndex,
            SensorRole::LeftThumb,
            SensorRole::RightIndex,
            SensorRole::RightThumb,
        ]
        .into_iter()
        .enumerate()
        {
            feed.on_pose(role, &pose(0.1 * i as f64, -0.2, 1.1));
        }
        let t = dev.snapshot(0.0).tracker.unwrap();
        let r = t.ok(SensorRole::RightIndex).unwrap();
        assert_eq!((r.p, r.count), ([0.2, -0.2, 1.1], 1));
        let st = dev.status();
        assert_eq!(st.state, DeviceState::Connected, "{st:?}");
        assert!(st.detail.starts_with("trackers 4/4 ok"), "{st:?}");

        // A malformed pose is refused and counted.
        feed.on_pose(SensorRole::LeftIndex, &PoseStamped::default());
        assert_eq!(dev.rejected(SensorRole::LeftIndex), 1);
    }

    #[test]
    fn the_status_lists_the_roles_that_are_not_ok() {
        let topics = RosConfig::default().tracker.role_topics();
        let mut bank = TrackerBank::new(
            &topics.iter().map(|(r, _)| *r).collect::<Vec<_>>(),
            HealthConfig::default(),
        );
        for k in 0..120 {
            let t = k as f64 / 120.0;
            for (r, _) in &topics {
                if *r != SensorRole::RightIndex || t < 0.5 {
                    bank.push(
                        *r,
                        t,
                        [0.3, 0.0, 1.0 + k as f64 * 1e-4],
                        [0.0, 0.0, 0.0, 1.0],
                    );
                }
            }
        }
        let (state, detail) = status_of(&bank.snapshot(119.0 / 120.0 + 0.005), &topics);
        assert_eq!(state, DeviceState::Idle);
        assert_eq!(detail, "trackers 3/4 ok, 120 Hz; right_index stale");
        let (state, _) = status_of(&bank.snapshot(10.0), &topics);
        assert_eq!(state, DeviceState::Lost);
    }
}
