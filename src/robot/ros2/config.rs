//! The ROS 2 backend's configuration: topic names, namespaces, QoS and the DDS domain, as data
//! (defaults embedded from `src/config/ros.toml`). Loading and validation only; no DDS here.

use crate::config::{self, ConfigError, TomlFile};
use crate::teleop::SensorRole;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const DEFAULT_ROS_TOML: &str = include_str!("../../config/ros.toml");

/// Environment variable that overrides `domain_id` (ros2-client itself ignores ROS_DOMAIN_ID).
pub const DOMAIN_ENV: &str = "UNTETHER_ROS_DOMAIN_ID";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RosConfig {
    pub domain_id: u16,
    pub node_name: String,
    pub node_namespace: String,
    pub startup: StartupConfig,
    pub safety: SafetyConfig,
    pub reporting: ReportingConfig,
    pub arms: ArmsConfig,
    pub base: BaseTopics,
    pub cameras: CamerasConfig,
    pub joy: JoyConfig,
    /// Absent in ros.toml files written before the tracker source: the shipped defaults.
    #[serde(default)]
    pub tracker: TrackerTopics,
    pub qos: QosConfig,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartupConfig {
    pub timeout_s: f64,
    pub first_command_tolerance_rad: f64,
    pub camera_wait_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    pub stale_after_s: f64,
    pub max_step_rad: f64,
    pub gripper_max_step_rad: f64,
    pub rearm_tracking_error_rad: f64,
    pub rearm_after_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportingConfig {
    pub repeat_after_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmsConfig {
    /// Left arm first.
    pub namespaces: [String; 2],
    pub joint_group_topic: String,
    pub joint_single_topic: String,
    pub joint_states_topic: String,
    /// The wrist F/T sensor's geometry_msgs/WrenchStamped (relative to the namespace, or absolute;
    /// "" = no sensor). Absent in ros.toml files written before the force limit: "ft/wrench".
    #[serde(default = "wrench_topic")]
    pub wrench_topic: String,
    pub group_name: String,
    pub gripper_name: String,
    pub joint_names: [String; 6],
    pub gripper_joint: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseTopics {
    pub enabled: bool,
    pub cmd_vel_topic: String,
    pub odom_topic: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CamerasConfig {
    pub names: Vec<String>,
    pub topics: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JoyConfig {
    pub enabled: bool,
    pub topic: String,
    pub trigger_threshold: f64,
    /// Where the cues' rumble goes when the pad is on the robot (`[cues] rumble`): the joy node's
    /// feedback topic; "" sends none. Absent in older files: the joy topic + `/set_feedback`.
    #[serde(default)]
    pub feedback_topic: Option<String>,
    /// The feedback topic's message type. Absent in older files: `JoyFeedback`.
    #[serde(default)]
    pub feedback_type: FeedbackType,
}

/// The message the joy node's feedback topic takes: the ROS 2 joy node subscribes
/// `sensor_msgs/JoyFeedback`, ROS 1's joy_linux (and bridges made for it) `sensor_msgs/JoyFeedbackArray`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum FeedbackType {
    #[default]
    JoyFeedback,
    JoyFeedbackArray,
}

impl JoyConfig {
    /// The feedback topic rumble cues are published on, when there is one (joy on, topic not "").
    pub fn feedback(&self) -> Option<String> {
        if !self.enabled {
            return None;
        }
        match &self.feedback_topic {
            Some(t) if t.is_empty() => None,
            Some(t) => Some(t.clone()),
            None => Some(format!("{}/set_feedback", self.topic.trim_end_matches('/'))),
        }
    }
}

/// `[tracker]`: one `geometry_msgs/PoseStamped` topic per sensor role (`--input tracker`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerTopics {
    /// A role's topic is `<prefix>/<role>/pose` unless `topics` names another.
    pub prefix: String,
    /// `SensorRole` names (`left_index`, `foot`, ...).
    pub roles: Vec<String>,
    /// Per-role topic overrides, e.g. `{ foot = "/vrpn/Foot/pose" }`.
    #[serde(default)]
    pub topics: BTreeMap<String, String>,
}

impl Default for TrackerTopics {
    fn default() -> Self {
        RosConfig::default().tracker
    }
}

impl TrackerTopics {
    /// Each configured role with its topic, in the order of `roles` (names not valid as roles are
    /// skipped: `RosConfig::validate` refuses them first).
    pub fn role_topics(&self) -> Vec<(SensorRole, String)> {
        self.roles
            .iter()
            .filter_map(|name| {
                let role = SensorRole::from_name(name)?;
                let topic = match self.topics.get(name) {
                    Some(t) => t.clone(),
                    None => format!("{}/{name}/pose", self.prefix.trim_end_matches('/')),
                };
                Some((role, topic))
            })
            .collect()
    }

    fn validate(&self) -> Result<(), String> {
        // A trailing '/' is allowed ("/g4/" reads "/g4/<role>/pose").
        topic_name("tracker.prefix", self.prefix.trim_end_matches('/')).map_err(|e| {
            e.replace(
                &format!("{:?}", self.prefix.trim_end_matches('/')),
                &format!("{:?}", self.prefix),
            )
        })?;
        if self.roles.is_empty() {
            return Err(format!(
                "tracker.roles is empty: name at least one sensor role ({})",
                SensorRole::names()
            ));
        }
        for (i, name) in self.roles.iter().enumerate() {
            if SensorRole::from_name(name).is_none() {
                return Err(format!(
                    "tracker.roles[{i}] = {name:?}: not a sensor role; use one of {}",
                    SensorRole::names()
                ));
            }
            if self.roles[..i].contains(name) {
                return Err(format!(
                    "tracker.roles[{i}] = {name:?}: listed twice; each role has one sensor"
                ));
            }
        }
        for (name, topic) in &self.topics {
            if !self.roles.contains(name) {
                return Err(format!(
                    "tracker.topics.{name} = {topic:?}: {name:?} is not in tracker.roles ({}); add \
                     it there or remove the override",
                    self.roles.join(", ")
                ));
            }
            topic_name(&format!("tracker.topics.{name}"), topic)?;
        }
        let all = self.role_topics();
        for (i, (role, topic)) in all.iter().enumerate() {
            if let Some((other, _)) = all[..i].iter().find(|(_, t)| t == topic) {
                return Err(format!(
                    "tracker: roles {} and {} both read {topic:?}; give each role its own topic",
                    other.name(),
                    role.name()
                ));
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    Reliable,
    BestEffort,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamQos {
    pub reliability: Reliability,
    pub depth: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QosConfig {
    pub commands: StreamQos,
    pub cmd_vel: StreamQos,
    pub joint_states: StreamQos,
    pub odom: StreamQos,
    pub cameras: StreamQos,
    pub joy: StreamQos,
    /// Absent in ros.toml files written before the tracker source: best effort, keep last 5.
    #[serde(default = "tracker_qos")]
    pub tracker: StreamQos,
    /// Absent in ros.toml files written before the force limit: best effort, keep last 5.
    #[serde(default = "wrench_qos")]
    pub wrench: StreamQos,
}

fn tracker_qos() -> StreamQos {
    RosConfig::default().qos.tracker
}

fn wrench_qos() -> StreamQos {
    RosConfig::default().qos.wrench
}

fn wrench_topic() -> String {
    "ft/wrench".to_string()
}

impl Default for RosConfig {
    fn default() -> Self {
        // The embedded defaults are checked by a unit test; a failure here is a build defect.
        Self::from_toml(DEFAULT_ROS_TOML, "<embedded ros.toml>").unwrap_or_else(|e| panic!("{e}"))
    }
}

impl RosConfig {
    /// The embedded defaults, or `path` when given; then `UNTETHER_ROS_DOMAIN_ID` if set.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ConfigError> {
        let mut cfg = match path {
            Some(p) => Self::load(p)?,
            None => Self::from_toml(DEFAULT_ROS_TOML, "<embedded ros.toml>")?,
        };
        if let Ok(v) = std::env::var(DOMAIN_ENV) {
            let env_error = |message: String| ConfigError::Invalid {
                file: DOMAIN_ENV.to_string(),
                message,
                fix: format!("set {DOMAIN_ENV} to a number 0..=232, or unset it"),
            };
            cfg.domain_id = v.trim().parse().map_err(|_| {
                env_error(format!("{DOMAIN_ENV} = {v:?}: must be a domain id 0..=232"))
            })?;
            cfg.validate().map_err(env_error)?;
        }
        Ok(cfg)
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        config::load_toml(path)
    }

    pub fn from_toml(text: &str, path: &str) -> Result<Self, ConfigError> {
        config::parse_toml(text, path)
    }

    /// Full topic name of an arm's topic (`/follower_left` + `joint_states`).
    pub fn arm_topic(&self, arm: usize, topic: &str) -> String {
        if topic.starts_with('/') {
            return topic.to_string();
        }
        format!(
            "{}/{}",
            self.arms.namespaces[arm].trim_end_matches('/'),
            topic
        )
    }

    /// Checks ranges and names; the message names the key, quotes the value and says what is allowed.
    pub fn validate(&self) -> Result<(), String> {
        // DDS port arithmetic allows domain ids up to 232 (7400 + 250 * id must stay below 65536).
        if self.domain_id > 232 {
            return Err(format!(
                "domain_id = {}: must be 0..=232 (the DDS port range)",
                self.domain_id
            ));
        }
        ros_name("node_name", &self.node_name, false)?;
        if !self.node_namespace.starts_with('/') {
            return Err(format!(
                "node_namespace = {:?}: must start with '/' (e.g. \"/\")",
                self.node_namespace
            ));
        }
        // (key, value, lowest, highest, lowest excluded): every time and safety value has sane
        // bounds, so a typo cannot switch a check off (staleness 15 s, a 2 rad step, ...).
        let st = &self.startup;
        let sf = &self.safety;
        for (key, v, lo, hi, open_lo) in [
            ("startup.timeout_s", st.timeout_s, 0.0, 600.0, true),
            (
                "startup.first_command_tolerance_rad",
                st.first_command_tolerance_rad,
                0.0,
                0.5,
                true,
            ),
            ("startup.camera_wait_s", st.camera_wait_s, 0.0, 60.0, false),
            ("safety.stale_after_s", sf.stale_after_s, 0.02, 1.0, false),
            ("safety.max_step_rad", sf.max_step_rad, 0.0, 0.2, true),
            (
                "safety.gripper_max_step_rad",
                sf.gripper_max_step_rad,
                0.0,
                0.5,
                true,
            ),
            (
                "safety.rearm_tracking_error_rad",
                sf.rearm_tracking_error_rad,
                0.0,
                1.0,
                true,
            ),
            ("safety.rearm_after_s", sf.rearm_after_s, 0.0, 2.0, false),
            (
                "reporting.repeat_after_s",
                self.reporting.repeat_after_s,
                0.1,
                600.0,
                false,
            ),
        ] {
            in_range(key, v, lo, hi, open_lo)?;
        }
        // A tracking error below the first-command tolerance or one step would re-arm an arm that
        // is merely moving.
        let floor = st.first_command_tolerance_rad.max(sf.max_step_rad);
        if sf.rearm_tracking_error_rad <= floor {
            return Err(format!(
                "safety.rearm_tracking_error_rad = {}: must be above startup.first_command_tolerance_rad \
                 and safety.max_step_rad (here {floor}), or a moving arm would count as not following",
                sf.rearm_tracking_error_rad
            ));
        }
        for (i, ns) in self.arms.namespaces.iter().enumerate() {
            if !ns.starts_with('/') {
                return Err(format!(
                    "arms.namespaces[{i}] = {ns:?}: must be an absolute namespace such as \"/follower_left\""
                ));
            }
        }
        for (key, t) in [
            ("arms.joint_group_topic", &self.arms.joint_group_topic),
            ("arms.joint_single_topic", &self.arms.joint_single_topic),
            ("arms.joint_states_topic", &self.arms.joint_states_topic),
            ("arms.wrench_topic", &self.arms.wrench_topic),
        ] {
            if t.is_empty() && key == "arms.wrench_topic" {
                continue;
            }
            for arm in 0..2 {
                topic_name(key, &self.arm_topic(arm, t))?;
            }
        }
        if self.arms.group_name.is_empty() || self.arms.gripper_name.is_empty() {
            return Err("arms.group_name and arms.gripper_name must not be empty".into());
        }
        let mut names: Vec<&String> = self.arms.joint_names.iter().collect();
        names.push(&self.arms.gripper_joint);
        for (i, n) in names.iter().enumerate() {
            if names[..i].contains(n) {
                return Err(format!(
                    "arms.joint_names / arms.gripper_joint: {n:?} appears twice; every joint needs its own name"
                ));
            }
        }
        if self.base.enabled {
            topic_name("base.cmd_vel_topic", &self.base.cmd_vel_topic)?;
            topic_name("base.odom_topic", &self.base.odom_topic)?;
        }
        if self.cameras.names.len() != self.cameras.topics.len() {
            return Err(format!(
                "cameras: {} names but {} topics; give one topic per camera name",
                self.cameras.names.len(),
                self.cameras.topics.len()
            ));
        }
        for (i, n) in self.cameras.names.iter().enumerate() {
            if n.is_empty() || self.cameras.names[..i].contains(n) {
                return Err(format!(
                    "cameras.names[{i}] = {n:?}: camera names must be unique and not empty"
                ));
            }
        }
        for t in &self.cameras.topics {
            topic_name("cameras.topics", t)?;
        }
        if self.joy.enabled {
            topic_name("joy.topic", &self.joy.topic)?;
        }
        if let Some(t) = self.joy.feedback() {
            topic_name("joy.feedback_topic", &t)?;
        }
        if !(-1.0..=0.0).contains(&self.joy.trigger_threshold) {
            return Err(format!(
                "joy.trigger_threshold = {}: must be in [-1, 0] (triggers rest at +1 and read -1 fully \
                 pressed, but the joy node reports an untouched trigger as 0.0 until it is first moved: \
                 a threshold above 0 would read an untouched L2 as a held deadman)",
                self.joy.trigger_threshold
            ));
        }
        self.tracker.validate()?;
        for (key, q) in [
            ("qos.commands", self.qos.commands),
            ("qos.cmd_vel", self.qos.cmd_vel),
            ("qos.joint_states", self.qos.joint_states),
            ("qos.odom", self.qos.odom),
            ("qos.cameras", self.qos.cameras),
            ("qos.joy", self.qos.joy),
            ("qos.tracker", self.qos.tracker),
            ("qos.wrench", self.qos.wrench),
        ] {
            if q.depth == 0 || q.depth > 10_000 {
                return Err(format!("{key}.depth = {}: must be 1..=10000", q.depth));
            }
        }
        Ok(())
    }
}

/// `lo <= v <= hi` (or `lo < v` when `open_lo`), finite; the error names the key, value and range.
fn in_range(key: &str, v: f64, lo: f64, hi: f64, open_lo: bool) -> Result<(), String> {
    let above = if open_lo { v > lo } else { v >= lo };
    if above && v <= hi && v.is_finite() {
        return Ok(());
    }
    let open = if open_lo { '(' } else { '[' };
    Err(format!("{key} = {v}: must be in {open}{lo}, {hi}]"))
}

/// A ROS name token: letters, digits and '_', not starting with a digit.
fn ros_name(key: &str, s: &str, allow_empty: bool) -> Result<(), String> {
    let ok = (allow_empty && s.is_empty())
        || (!s.is_empty()
            && !s.starts_with(|c: char| c.is_ascii_digit())
            && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{key} = {s:?}: use letters, digits and '_' only, not starting with a digit"
        ))
    }
}

/// An absolute topic name: "/a/b_c", no empty or malformed tokens.
fn topic_name(key: &str, t: &str) -> Result<(), String> {
    let Some(rest) = t.strip_prefix('/') else {
        return Err(format!(
            "{key} = {t:?}: topic names must be absolute (start with '/'), e.g. \"/mobile_base/odom\""
        ));
    };
    for tok in rest.split('/') {
        if tok.is_empty() {
            return Err(format!(
                "{key} = {t:?}: empty name part ('//' or trailing '/')"
            ));
        }
        ros_name(key, tok, false).map_err(|_| {
            format!("{key} = {t:?}: name part {tok:?} may use letters, digits and '_' only, not starting with a digit")
        })?;
    }
    Ok(())
}

impl TomlFile for RosConfig {
    const WHAT: &'static str = "ROS config";
    const SHIPPED: &'static str = "src/config/ros.toml";
    type Raw = RosConfig;
    fn check(raw: RosConfig) -> Result<RosConfig, String> {
        raw.validate()?;
        Ok(raw)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_defaults_follow_spec() {
        let c = RosConfig::default();
        assert_eq!(c.domain_id, 0);
        assert_eq!(
            c.arm_topic(0, &c.arms.joint_states_topic),
            "/follower_left/joint_states"
        );
        assert_eq!(
            c.arm_topic(1, &c.arms.joint_group_topic),
            "/follower_right/commands/joint_group"
        );
        assert_eq!(c.qos.cameras.reliability, Reliability::BestEffort);
        assert_eq!(c.qos.cmd_vel.depth, 1);
        // Keep-last 1 (A12): a link stall must not deliver a burst of stale setpoints.
        assert_eq!(
            c.qos.commands,
            StreamQos {
                reliability: Reliability::Reliable,
                depth: 1
            }
        );
        // A best-effort reader matches reliable and best-effort driver publishers.
        assert_eq!(c.qos.joint_states.reliability, Reliability::BestEffort);
        assert_eq!(c.cameras.names.len(), 3);
        assert!(!c.joy.enabled);
    }

    #[test]
    fn errors_name_the_file_key_and_value() {
        let e = RosConfig::from_toml(
            &DEFAULT_ROS_TOML.replace("domain_id = 0", "domain_id = 300"),
            "my.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("my.toml") && e.contains("domain_id = 300"),
            "{e}"
        );

        let e = RosConfig::from_toml(&format!("{DEFAULT_ROS_TOML}\ncolour = 1\n"), "my.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("colour"), "{e}");

        let e = RosConfig::from_toml(
            &DEFAULT_ROS_TOML.replace("\"/mobile_base/odom\"", "\"mobile base/odom\""),
            "my.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("base.odom_topic") && e.contains("mobile base/odom"),
            "{e}"
        );

        let e = RosConfig::from_toml(
            &DEFAULT_ROS_TOML.replace("reliability = \"best_effort\"", "reliability = \"maybe\""),
            "my.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("maybe"), "{e}");

        let e = RosConfig::from_toml(
            &DEFAULT_ROS_TOML.replace("\"cam_right_wrist\"]", "\"cam_high\"]"),
            "my.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("cam_high") && e.contains("unique"), "{e}");

        let e = RosConfig::load(Path::new("/nonexistent/ros.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/ros.toml"), "{e}");
    }

    /// Replaces `key = old` by `key = new` in the shipped file and returns the check's error.
    fn error_with(old: &str, new: &str) -> String {
        assert!(DEFAULT_ROS_TOML.contains(old), "{old}");
        RosConfig::from_toml(&DEFAULT_ROS_TOML.replace(old, new), "my.toml")
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn safety_values_out_of_their_bounds_are_refused_naming_key_value_and_range() {
        for (old, new, want) in [
            (
                "stale_after_s = 0.2",
                "stale_after_s = 15.0",
                "safety.stale_after_s = 15: must be in [0.02, 1]",
            ),
            (
                "max_step_rad = 0.0628",
                "max_step_rad = 2.0",
                "safety.max_step_rad = 2: must be in (0, 0.2]",
            ),
            (
                "gripper_max_step_rad = 0.1",
                "gripper_max_step_rad = 0.0",
                "safety.gripper_max_step_rad = 0: must be in (0, 0.5]",
            ),
            (
                "first_command_tolerance_rad = 0.1",
                "first_command_tolerance_rad = 3.0",
                "startup.first_command_tolerance_rad = 3: must be in (0, 0.5]",
            ),
            (
                "rearm_tracking_error_rad = 0.3",
                "rearm_tracking_error_rad = 5.0",
                "safety.rearm_tracking_error_rad = 5: must be in (0, 1]",
            ),
            (
                "rearm_tracking_error_rad = 0.3",
                "rearm_tracking_error_rad = 0.05",
                "safety.rearm_tracking_error_rad = 0.05: must be above",
            ),
            (
                "rearm_after_s = 0.2",
                "rearm_after_s = nan",
                "safety.rearm_after_s = NaN",
            ),
            (
                "timeout_s = 15.0",
                "timeout_s = -1.0",
                "startup.timeout_s = -1: must be in (0, 600]",
            ),
            (
                "repeat_after_s = 5.0",
                "repeat_after_s = 0.0",
                "reporting.repeat_after_s = 0: must be in [0.1, 600]",
            ),
        ] {
            let e = error_with(old, new);
            assert!(e.contains("my.toml") && e.contains(want), "{new}: {e}");
        }
    }

    #[test]
    fn a_trigger_threshold_above_zero_is_refused_because_an_untouched_trigger_reads_zero() {
        let e = error_with("trigger_threshold = 0.0", "trigger_threshold = 0.5");
        assert!(
            e.contains("joy.trigger_threshold = 0.5")
                && e.contains("[-1, 0]")
                && e.contains("untouched"),
            "{e}"
        );
        let c = RosConfig::from_toml(
            &DEFAULT_ROS_TOML.replace("trigger_threshold = 0.0", "trigger_threshold = -0.5"),
            "my.toml",
        )
        .unwrap();
        assert_eq!(c.joy.trigger_threshold, -0.5);
    }

    #[test]
    fn joy_feedback_goes_to_the_joy_nodes_topic_and_older_files_get_the_default() {
        let on = DEFAULT_ROS_TOML.replace(
            "[joy]\n# Read the pad from sensor_msgs/Joy (the way AG did: the joy node runs on the robot).\nenabled = false",
            "[joy]\nenabled = true",
        );
        let c = RosConfig::from_toml(&on, "my.toml").unwrap();
        assert_eq!(
            c.joy.feedback().as_deref(),
            Some("/mobile_base/joy/set_feedback")
        );
        assert_eq!(c.joy.feedback_type, FeedbackType::JoyFeedback);
        // A file written before the feedback keys: the joy topic + /set_feedback.
        let old = on
            .replace("feedback_topic = \"/mobile_base/joy/set_feedback\"\n", "")
            .replace("feedback_type = \"JoyFeedback\"\n", "")
            .replace("topic = \"/mobile_base/joy\"", "topic = \"/pad/joy\"");
        let c = RosConfig::from_toml(&old, "old.toml").unwrap();
        assert_eq!(c.joy.feedback().as_deref(), Some("/pad/joy/set_feedback"));
        let none = on.replace(
            "feedback_topic = \"/mobile_base/joy/set_feedback\"",
            "feedback_topic = \"\"",
        );
        assert_eq!(
            RosConfig::from_toml(&none, "my.toml")
                .unwrap()
                .joy
                .feedback(),
            None
        );
        // Joy off: no feedback whatever the topic says.
        assert_eq!(RosConfig::default().joy.feedback(), None);
        let bad = on.replace(
            "feedback_topic = \"/mobile_base/joy/set_feedback\"",
            "feedback_topic = \"set feedback\"",
        );
        let e = RosConfig::from_toml(&bad, "my.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("joy.feedback_topic"), "{e}");
        let bad = on.replace(
            "feedback_type = \"JoyFeedback\"",
            "feedback_type = \"Rumble\"",
        );
        let e = RosConfig::from_toml(&bad, "my.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("my.toml") && e.contains("Rumble"), "{e}");
    }

    #[test]
    fn tracker_topics_default_to_prefix_role_pose_with_overrides() {
        let c = RosConfig::default();
        let t: Vec<(SensorRole, String)> = c.tracker.role_topics();
        assert_eq!(
            t,
            vec![
                (
                    SensorRole::LeftIndex,
                    "/tracker/left_index/pose".to_string()
                ),
                (
                    SensorRole::LeftThumb,
                    "/tracker/left_thumb/pose".to_string()
                ),
                (
                    SensorRole::RightIndex,
                    "/tracker/right_index/pose".to_string()
                ),
                (
                    SensorRole::RightThumb,
                    "/tracker/right_thumb/pose".to_string()
                ),
            ]
        );
        assert_eq!(c.qos.tracker.reliability, Reliability::BestEffort);
        let c = RosConfig::from_toml(
            &DEFAULT_ROS_TOML
                .replace(
                    "roles = [\"left_index\", \"left_thumb\", \"right_index\", \"right_thumb\"]",
                    "roles = [\"right_index\", \"foot\"]",
                )
                .replace("topics = {}", "topics = { foot = \"/vrpn/Foot/pose\" }")
                .replace("prefix = \"/tracker\"", "prefix = \"/g4/\""),
            "my.toml",
        )
        .unwrap();
        assert_eq!(
            c.tracker.role_topics(),
            vec![
                (SensorRole::RightIndex, "/g4/right_index/pose".to_string()),
                (SensorRole::Foot, "/vrpn/Foot/pose".to_string()),
            ]
        );
    }

    #[test]
    fn a_ros_toml_without_the_tracker_sections_still_loads() {
        let start = DEFAULT_ROS_TOML.find("[tracker]").unwrap();
        let end = DEFAULT_ROS_TOML.find("# QoS per stream.").unwrap();
        let old = DEFAULT_ROS_TOML[..start].to_string() + &DEFAULT_ROS_TOML[end..];
        let old = &old[..old.find("\n# Best effort, keep last 5").unwrap()];
        assert!(!old.contains("tracker"), "{old}");
        let c = RosConfig::from_toml(old, "old.toml").unwrap();
        assert_eq!(c.tracker, RosConfig::default().tracker);
        assert_eq!(c.qos.tracker, RosConfig::default().qos.tracker);
    }

    #[test]
    fn bad_tracker_roles_and_topics_are_refused_naming_file_and_value() {
        let roles = "roles = [\"left_index\", \"left_thumb\", \"right_index\", \"right_thumb\"]";
        for (old, new, want) in [
            (
                roles,
                "roles = [\"left_index\", \"right_pinky\"]",
                "tracker.roles[1] = \"right_pinky\": not a sensor role; use one of left_index",
            ),
            (
                roles,
                "roles = [\"foot\", \"foot\"]",
                "tracker.roles[1] = \"foot\": listed twice",
            ),
            (roles, "roles = []", "tracker.roles is empty"),
            (
                "topics = {}",
                "topics = { chest = \"/vrpn/Chest/pose\" }",
                "tracker.topics.chest = \"/vrpn/Chest/pose\": \"chest\" is not in tracker.roles",
            ),
            (
                "topics = {}",
                "topics = { left_index = \"vrpn/Foot\" }",
                "tracker.topics.left_index = \"vrpn/Foot\": topic names must be absolute",
            ),
            (
                "topics = {}",
                "topics = { left_thumb = \"/tracker/left_index/pose\" }",
                "roles left_index and left_thumb both read \"/tracker/left_index/pose\"",
            ),
            (
                "prefix = \"/tracker\"",
                "prefix = \"tracker\"",
                "tracker.prefix = \"tracker\": topic names must be absolute",
            ),
        ] {
            let e = error_with(old, new);
            assert!(e.contains("my.toml") && e.contains(want), "{new}: {e}");
        }
        let e = error_with(roles, "roles = [\"foot\"]\ncolour = 1");
        assert!(e.contains("colour"), "{e}");
    }
}
