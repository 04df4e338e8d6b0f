//! A scripted virtual gamepad for headless sessions: JSON lines of timed events (docs/HEADLESS.md).
//! The whole file is parsed and checked up front, so a bad line is a startup error naming `file:line`,
//! never a surprise halfway through a session. Events apply on the first tick at or after their time.
//! Tracker lines (`"sensor"`, `"wrench"`: pose_pub.py's format) are parsed and played by `sensors`.

pub mod sensors;

use crate::input::tracker::HealthConfig;
use crate::input::{DeviceState, DeviceStatus, InputDevice};
use crate::teleop::{Axis, Button, CoreAction, InputSnapshot, PadState, Side, WrenchReading};
use sensors::{TrackerPlayer, TrackerScript, WrenchSample, SENSOR_RATE_HZ};
use serde_json::{Map, Value};
use std::path::Path;

/// After the last event of a script without `{"end":true}`, the session lingers this long (s) so the
/// robot settles and the trace shows it.
pub const LINGER_S: f64 = 1.0;

/// The longest session a script may ask for unless `--max-session-s` says otherwise: 24 h. A script time
/// past it (`{"t":1e308,...}`) would run on the simulated clock without end.
pub const DEFAULT_MAX_SESSION_S: f64 = 86_400.0;

/// Ticks land on `k·dt` in floating point; an event at t = 0.5 must apply on the tick at 0.5.
const TIME_EPS: f64 = 1e-9;

#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    #[error("cannot read script {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("script {path}: {message}")]
    File { path: String, message: String },
    #[error("{path}:{line}: {message}")]
    Line {
        path: String,
        line: usize,
        message: String,
    },
}

/// A fault a headless script injects into the simulated robot (`{"t":1,"sim":"block","arm":"left"}`,
/// docs/HEADLESS.md). The simulator acts on it; a real robot refuses. (Serde: the input log's form.)
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum SimFault {
    /// The arm stalls where it is, as against an obstacle.
    Block(Side),
    Unblock(Side),
    /// Servos limp: shoulder and elbow fall under gravity while joint_states keep arriving.
    TorqueOff(Side),
    /// Torque back: the servos drive to their last received goal.
    TorqueOn(Side),
    /// joint_states stop (the robot goes stale) / resume.
    StateStop,
    StateResume,
    /// An object stops the fingers at this normalised opening (0 closed … 1 open).
    Grasp {
        side: Side,
        width: f64,
    },
    /// The object is gone: the fingers move freely again.
    Release(Side),
    /// An external force (N, the arm's base frame) on the gripper's EE point from now on, as a surface
    /// or a hand pushing back; `[0, 0, 0]` removes it. The servos' effort reflects it through Jᵀ.
    Push {
        side: Side,
        force: [f64; 3],
    },
}

#[derive(Debug, Clone, PartialEq)]
pub enum ScriptEvent {
    Press(Button),
    Release(Button),
    Axis(Axis, f64),
    /// A one-shot action, as the keyboard would send it (e.g. `{"action":"speed_up"}`).
    Action(CoreAction),
    /// The device is lost (unplugged pad): it stops vouching for anything; the merged input has no stamp.
    Disconnect,
    /// The link stalls (frozen SSH session, dead /joy publisher): the last state stays, its stamp ages.
    Stall,
    /// The device is back (after a disconnect or a stall), every button released, sticks centred.
    Connect,
    /// End the session.
    End,
    /// A fault for the simulated robot (`{"t":1,"sim":"block","arm":"left"}`), handed to the robot by
    /// the control loop (`InputDevice::take_faults`).
    Sim(SimFault),
}

#[derive(Debug, Clone, PartialEq)]
pub struct TimedEvent {
    pub t: f64,
    pub event: ScriptEvent,
    /// 1-based line in the script, for messages.
    pub line: usize,
}

const KINDS: [&str; 9] = [
    "press",
    "release",
    "axis",
    "action",
    "disconnect",
    "stall",
    "connect",
    "end",
    "sim",
];

/// The faults a `"sim"` line names, and whether each takes an `"arm"`.
const SIM_FAULTS: [(&str, bool); 9] = [
    ("block", true),
    ("unblock", true),
    ("torque_off", true),
    ("torque_on", true),
    ("state_stop", false),
    ("state_resume", false),
    ("grasp", true),
    ("release", true),
    ("push", true),
];

/// Keys that belong to one kind of event only.
const ARGS: [(&str, &str); 5] = [
    ("value", "axis"),
    ("arg", "action"),
    ("arm", "sim"),
    ("width", "sim"),
    ("force", "sim"),
];

/// A number as a message shows it: plain for everyday sizes, in exponent form for huge or tiny ones
/// (`1e308`, not 309 digits).
fn compact(x: f64) -> String {
    if x != 0.0 && !(1e-4..1e6).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// At most this many characters of what the user wrote are echoed back in a message.
const ECHO_CHARS: usize = 40;

/// Text from the script as a message quotes it: cut after [`ECHO_CHARS`] characters (a 20 MB button
/// name must not become 20 MB of stderr).
pub(crate) fn echo(text: &str) -> String {
    match text.char_indices().nth(ECHO_CHARS) {
        Some((end, _)) => format!("{}…", &text[..end]),
        None => text.to_string(),
    }
}

/// A JSON value as a message quotes it: [`echo`] of its JSON text.
pub(crate) fn echo_value(v: &Value) -> String {
    echo(&v.to_string())
}

fn axis_names() -> String {
    Axis::ALL
        .iter()
        .map(|a| a.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// A whole script: the pad's events in time order and the tracker lines.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParsedScript {
    pub events: Vec<TimedEvent>,
    pub tracker: TrackerScript,
}

/// Parse a whole script's pad events (its tracker lines are checked, then left out: see
/// [`parse_script_file`]). `path` is only used in messages.
pub fn parse_script(text: &str, path: &str) -> Result<Vec<TimedEvent>, ScriptError> {
    parse_script_file(text, path).map(|s| s.events)
}

/// Parse a whole script, pad events and tracker lines, for a session of at most
/// [`DEFAULT_MAX_SESSION_S`]. Tracker lines need their own `"t"` and are sorted by (t, line) as
/// pose_pub.py sorts them; they do not take part in the pad events' time order.
pub fn parse_script_file(text: &str, path: &str) -> Result<ParsedScript, ScriptError> {
    parse_script_within(text, path, DEFAULT_MAX_SESSION_S)
}

/// [`parse_script_file`] for a session of at most `max_session_s` seconds: a line whose `"t"` is later
/// is an error naming it.
pub fn parse_script_within(
    text: &str,
    path: &str,
    max_session_s: f64,
) -> Result<ParsedScript, ScriptError> {
    let mut out = Vec::new();
    let mut tracker = TrackerScript::default();
    let mut last_t = 0.0f64;
    // Editors on Windows start a UTF-8 file with a byte-order mark; it is no part of the first line.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') || trimmed.starts_with("//") {
            continue;
        }
        let err = |message: String| ScriptError::Line {
            path: path.to_string(),
            line,
            message,
        };
        let value: Value =
            serde_json::from_str(trimmed).map_err(|e| err(format!("not a JSON object: {e}")))?;
        let Value::Object(obj) = value else {
            return Err(err(format!(
                "expected a JSON object like {{\"t\":0.5,\"press\":\"r1\"}}, got {}",
                echo(trimmed)
            )));
        };
        if let Some(t) = obj.get("t").and_then(Value::as_f64) {
            if t > max_session_s {
                return Err(err(format!(
                    "\"t\" = {} s is past the maximum session length of {} s (--max-session-s)",
                    compact(t),
                    compact(max_session_s)
                )));
            }
        }
        if sensors::is_tracker_line(&obj) {
            tracker.add(line, sensors::parse_line(&obj, line).map_err(err)?);
            continue;
        }
        let (t, event) = parse_event(&obj, last_t).map_err(err)?;
        last_t = t;
        out.push(TimedEvent { t, event, line });
    }
    tracker.finish();
    Ok(ParsedScript {
        events: out,
        tracker,
    })
}

fn parse_event(obj: &Map<String, Value>, last_t: f64) -> Result<(f64, ScriptEvent), String> {
    for key in obj.keys() {
        if key != "t" && !ARGS.iter().any(|(k, _)| k == key) && !KINDS.contains(&key.as_str()) {
            return Err(format!(
                "unknown key \"{}\" (expected \"t\" and one of {})",
                echo(key),
                KINDS.join(", ")
            ));
        }
    }
    let t = match obj.get("t") {
        None => last_t,
        Some(v) => {
            let t = v.as_f64().ok_or_else(|| {
                format!("\"t\" must be a number of seconds, got {}", echo_value(v))
            })?;
            if !(t.is_finite() && t >= 0.0) {
                return Err(format!("\"t\" = {}: must be a time ≥ 0 s", compact(t)));
            }
            if t < last_t {
                return Err(format!(
                    "\"t\" = {} is earlier than the previous event's t = {}: keep events in time order",
                    compact(t),
                    compact(last_t)
                ));
            }
            t
        }
    };
    let kinds: Vec<&str> = KINDS
        .iter()
        .copied()
        .filter(|k| obj.contains_key(*k))
        .collect();
    let kind = match kinds.as_slice() {
        [k] => *k,
        [] => {
            return Err(format!(
                "no event: add one of {} (e.g. {{\"t\":0.5,\"press\":\"r1\"}})",
                KINDS.join(", ")
            ))
        }
        many => {
            return Err(format!(
                "one event per line, found {}",
                many.iter()
                    .map(|k| format!("\"{k}\""))
                    .collect::<Vec<_>>()
                    .join(" and ")
            ))
        }
    };
    for (key, owner) in ARGS {
        if kind != owner && obj.contains_key(key) {
            let a = if owner.starts_with('a') { "an" } else { "a" };
            return Err(format!("\"{key}\" belongs to {a} \"{owner}\" event"));
        }
    }
    let v = &obj[kind];
    let flag = |name: &str| -> Result<(), String> {
        if v == &Value::Bool(true) {
            Ok(())
        } else {
            Err(format!("\"{name}\" takes true, got {}", echo_value(v)))
        }
    };
    let button = |v: &Value| -> Result<Button, String> {
        let name = v
            .as_str()
            .ok_or_else(|| format!("\"{kind}\" takes a button name, got {}", echo_value(v)))?;
        Button::from_name(name).ok_or_else(|| {
            format!(
                "unknown button \"{}\" (buttons: {})",
                echo(name),
                Button::names()
            )
        })
    };
    let event = match kind {
        "press" => ScriptEvent::Press(button(v)?),
        "release" => ScriptEvent::Release(button(v)?),
        "axis" => {
            let name = v
                .as_str()
                .ok_or_else(|| format!("\"axis\" takes an axis name, got {}", echo_value(v)))?;
            let axis = Axis::from_name(name).ok_or_else(|| {
                format!("unknown axis \"{}\" (axes: {})", echo(name), axis_names())
            })?;
            let value = obj
                .get("value")
                .ok_or_else(|| {
                    format!("axis \"{name}\" needs a \"value\" in [-1, 1] (+1 = left / up)")
                })?
                .as_f64()
                .ok_or_else(|| {
                    format!(
                        "\"value\" must be a number, got {}",
                        echo_value(&obj["value"])
                    )
                })?;
            if !(-1.0..=1.0).contains(&value) {
                return Err(format!(
                    "\"value\" = {} for axis \"{name}\": must be in [-1, 1]",
                    compact(value)
                ));
            }
            ScriptEvent::Axis(axis, value)
        }
        "action" => {
            let action: CoreAction = serde_json::from_value(Value::Object(obj_action(obj)))
                .map_err(|e| {
                    format!(
                        "bad action {}: {e} (e.g. \"speed_up\", or {{\"action\":\"select_arm\",\"arg\":\"left\"}})",
                        echo_value(v)
                    )
                })?;
            ScriptEvent::Action(action)
        }
        "disconnect" => {
            flag("disconnect")?;
            ScriptEvent::Disconnect
        }
        "stall" => {
            flag("stall")?;
            ScriptEvent::Stall
        }
        "connect" => {
            flag("connect")?;
            ScriptEvent::Connect
        }
        "sim" => ScriptEvent::Sim(parse_sim(obj, v)?),
        _ => {
            flag("end")?;
            ScriptEvent::End
        }
    };
    Ok((t, event))
}

fn sim_fault_names() -> String {
    SIM_FAULTS
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

/// `{"sim":"block","arm":"left"}`, `{"sim":"state_stop"}`, `{"sim":"grasp","arm":"left","width":0.4}`.
fn parse_sim(obj: &Map<String, Value>, v: &Value) -> Result<SimFault, String> {
    let name = v.as_str().ok_or_else(|| {
        format!(
            "\"sim\" takes a fault name ({}), got {}",
            sim_fault_names(),
            echo_value(v)
        )
    })?;
    let Some(&(_, takes_arm)) = SIM_FAULTS.iter().find(|(n, _)| *n == name) else {
        return Err(format!(
            "unknown sim fault \"{}\" (faults: {})",
            echo(name),
            sim_fault_names()
        ));
    };
    let side = match (obj.get("arm"), takes_arm) {
        (None, true) => {
            return Err(format!(
                "sim \"{name}\" needs an \"arm\": \"left\" or \"right\""
            ))
        }
        (Some(_), false) => {
            return Err(format!(
                "sim \"{name}\" takes no \"arm\" (joint_states stop for the whole robot)"
            ))
        }
        (None, false) => None,
        (Some(a), true) => Some(match a.as_str() {
            Some("left") => Side::Left,
            Some("right") => Side::Right,
            _ => {
                return Err(format!(
                    "unknown arm {} for sim \"{name}\": \"left\" or \"right\"",
                    echo_value(a)
                ))
            }
        }),
    };
    if name != "grasp" && obj.contains_key("width") {
        return Err(format!(
            "\"width\" belongs to a sim \"grasp\" event, not \"{name}\""
        ));
    }
    if name != "push" && obj.contains_key("force") {
        return Err(format!(
            "\"force\" belongs to a sim \"push\" event, not \"{name}\""
        ));
    }
    let arm = || side.unwrap_or(Side::Left);
    Ok(match name {
        "push" => {
            let bad = || {
                "sim \"push\" needs a \"force\": [fx, fy, fz] in N (the arm's base frame), finite"
                    .to_string()
            };
            let f = obj
                .get("force")
                .and_then(|f| f.as_array())
                .ok_or_else(bad)?;
            let v: Vec<f64> = f.iter().filter_map(|x| x.as_f64()).collect();
            if v.len() != 3 || f.len() != 3 || v.iter().any(|x| !x.is_finite()) {
                return Err(bad());
            }
            SimFault::Push {
                side: arm(),
                force: [v[0], v[1], v[2]],
            }
        }
        "block" => SimFault::Block(arm()),
        "unblock" => SimFault::Unblock(arm()),
        "torque_off" => SimFault::TorqueOff(arm()),
        "torque_on" => SimFault::TorqueOn(arm()),
        "state_stop" => SimFault::StateStop,
        "state_resume" => SimFault::StateResume,
        "grasp" => {
            let w = obj.get("width").ok_or_else(|| {
                "sim \"grasp\" needs a \"width\": the object's normalised opening in [0, 1] (0 closed, 1 open)"
                    .to_string()
            })?;
            let width = w.as_f64().ok_or_else(|| {
                format!(
                    "\"width\" must be a number in [0, 1], got {}",
                    echo_value(w)
                )
            })?;
            if !(0.0..=1.0).contains(&width) {
                return Err(format!(
                    "\"width\" = {} for sim \"grasp\": must be in [0, 1] (0 closed, 1 open)",
                    compact(width)
                ));
            }
            SimFault::Grasp { side: arm(), width }
        }
        _ => SimFault::Release(arm()),
    })
}

/// `{"action":"speed_up"}` or `{"action":{"action":"select_arm","arg":"left"}}` or
/// `{"action":"select_arm","arg":"left"}`: rebuild the serde form of `CoreAction`.
fn obj_action(obj: &Map<String, Value>) -> Map<String, Value> {
    let mut m = Map::new();
    match &obj["action"] {
        Value::Object(inner) => return inner.clone(),
        other => {
            m.insert("action".into(), other.clone());
        }
    }
    if let Some(arg) = obj.get("arg") {
        m.insert("arg".into(), arg.clone());
    }
    m
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Link {
    Connected,
    Stalled,
    Lost,
}

/// The scripted device. Time is the loop's clock, starting at 0 with the session.
#[derive(Debug, Clone)]
pub struct ScriptDevice {
    name: String,
    events: Vec<TimedEvent>,
    next: usize,
    pad: PadState,
    link: Link,
    /// Stamp frozen at the stall.
    stalled_stamp: Option<f64>,
    end_at: f64,
    ended: bool,
    /// Sim faults that came due, until the control loop takes them.
    faults: Vec<SimFault>,
    /// The tracker sensors, when the script names any.
    tracker: Option<TrackerPlayer>,
    /// What reached the sensors' bank before the last snapshot (`InputDevice::take_tracker_log`).
    tracker_log: Option<crate::input::tracker::BankLog>,
    /// Wrench lines per arm (left, right), sorted by time, played as pose_pub plays them.
    wrenches: [Vec<WrenchSample>; 2],
    /// Wrench lines on a topic that is no arm's (1-based line, topic): `load_with` refuses them.
    unknown_wrench: Vec<(usize, String)>,
}

/// The wrist F/T topics per arm (left, right): ros.toml's default `/follower_<side>/ft/wrench`.
pub const DEFAULT_WRENCH_TOPICS: [&str; 2] =
    ["/follower_left/ft/wrench", "/follower_right/ft/wrench"];

/// pose_pub's playback of one topic's wrench lines at `t`: nothing before the first, linear between two,
/// the last held after it (pose_pub keeps publishing it, so the sample is always fresh).
pub fn wrench_at(samples: &[WrenchSample], t: f64) -> Option<WrenchReading> {
    let first = samples.first()?;
    if t + TIME_EPS < first.t {
        return None;
    }
    let reading = |f: [f64; 3], tq: [f64; 3]| WrenchReading {
        force: f,
        torque: tq,
        age_s: 0.0,
    };
    for w in samples.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a.t <= t && t <= b.t {
            let s = if b.t > a.t {
                (t - a.t) / (b.t - a.t)
            } else {
                1.0
            };
            let lerp = |x: [f64; 3], y: [f64; 3]| std::array::from_fn(|i| x[i] + s * (y[i] - x[i]));
            return Some(reading(lerp(a.force, b.force), lerp(a.torque, b.torque)));
        }
    }
    let last = samples.last()?;
    Some(reading(last.force, last.torque))
}

/// The largest script read (bytes): a day of tracker lines at 100 Hz is about 1 GB, so a script
/// beyond this is a mistake (`/dev/zero`, the wrong file), refused before it fills the memory.
pub const MAX_SCRIPT_BYTES: u64 = 1 << 30;

/// A script's bytes: only from a regular file (a FIFO, `/dev/urandom` or a terminal would block or
/// never end), at most `MAX_SCRIPT_BYTES`.
fn read_script_bytes(path: &Path) -> Result<Vec<u8>, ScriptError> {
    let io = |source| ScriptError::Io {
        path: path.display().to_string(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(ScriptError::File {
            path: path.display().to_string(),
            message: "not a regular file (a pipe, device or folder would block or never end); save the script to a file"
                .into(),
        });
    }
    if meta.len() > MAX_SCRIPT_BYTES {
        return Err(ScriptError::File {
            path: path.display().to_string(),
            message: format!(
                "{} bytes is more than a script may hold ({MAX_SCRIPT_BYTES}); is it the right file?",
                meta.len()
            ),
        });
    }
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_SCRIPT_BYTES + 1).read_to_end(&mut bytes))
        .map_err(io)?;
    Ok(bytes)
}

impl ScriptDevice {
    /// [`ScriptDevice::load_with`] the default `[tracker]` health thresholds.
    pub fn load(path: &Path) -> Result<Self, ScriptError> {
        Self::load_with(path, HealthConfig::default(), DEFAULT_MAX_SESSION_S)
    }

    /// Loads a script for a session of at most `max_session_s` seconds; its tracker sensors (if any)
    /// report their health with `health` (`HealthConfig::from_config(&cfg.tracker)`).
    pub fn load_with(
        path: &Path,
        health: HealthConfig,
        max_session_s: f64,
    ) -> Result<Self, ScriptError> {
        let bytes = read_script_bytes(path)?;
        let text = String::from_utf8(bytes).map_err(|e| {
            let valid = &e.as_bytes()[..e.utf8_error().valid_up_to()];
            let line_start = valid.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
            ScriptError::Line {
                path: path.display().to_string(),
                line: valid.iter().filter(|b| **b == b'\n').count() + 1,
                message: format!(
                    "not valid UTF-8 (byte {} of the line); save the script as UTF-8",
                    valid.len() - line_start + 1
                ),
            }
        })?;
        let script = parse_script_within(&text, &path.display().to_string(), max_session_s)?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| path.display().to_string());
        let d = Self::from_script(&format!("script {name}"), script, health);
        if let Some((line, topic)) = d.unknown_wrench.first() {
            return Err(ScriptError::Line {
                path: path.display().to_string(),
                line: *line,
                message: format!(
                    "wrench topic \"{}\" is no arm's F/T topic; use {} (left) or {} (right)",
                    echo(topic),
                    DEFAULT_WRENCH_TOPICS[0],
                    DEFAULT_WRENCH_TOPICS[1]
                ),
            });
        }
        Ok(d)
    }

    /// The script plays tracker sensors (it has sensor lines).
    pub fn has_tracker(&self) -> bool {
        self.tracker.is_some()
    }

    /// A pad-only script.
    pub fn from_events(name: &str, events: Vec<TimedEvent>) -> Self {
        let script = ParsedScript {
            events,
            tracker: TrackerScript::default(),
        };
        Self::from_script(name, script, HealthConfig::default())
    }

    pub fn from_script(name: &str, script: ParsedScript, health: HealthConfig) -> Self {
        let ParsedScript { events, tracker } = script;
        // pose_pub.py: the end line, else 1 s after the last event of any kind.
        let end_at = match events.iter().find(|e| e.event == ScriptEvent::End) {
            Some(e) => e.t,
            None => {
                let last = events.last().map_or(0.0, |e| e.t);
                last.max(tracker.last_t().unwrap_or(0.0)) + LINGER_S
            }
        };
        let mut wrenches: [Vec<WrenchSample>; 2] = Default::default();
        let mut unknown_wrench = Vec::new();
        for w in tracker.wrenches() {
            match DEFAULT_WRENCH_TOPICS.iter().position(|t| *t == w.topic) {
                Some(i) => wrenches[i].push(w.clone()),
                None => unknown_wrench.push((w.line, w.topic.clone())),
            }
        }
        let tracker = (!tracker.roles().is_empty()).then(|| TrackerPlayer::new(tracker, health));
        ScriptDevice {
            name: name.to_string(),
            events,
            next: 0,
            pad: PadState::default(),
            link: Link::Connected,
            stalled_stamp: None,
            end_at,
            ended: false,
            faults: Vec::new(),
            tracker,
            tracker_log: None,
            wrenches,
            unknown_wrench,
        }
    }
}

impl InputDevice for ScriptDevice {
    fn tap(&mut self, cmd: crate::teleop::TapCommand, now: f64) {
        if let Some(p) = self.tracker.as_mut() {
            p.bank_mut().tap_command(cmd, now);
        }
    }

    fn tap_setup(
        &mut self,
        cfg: crate::input::gesture::TapConfig,
        template: Option<crate::input::gesture::TapTemplate>,
    ) {
        if let Some(p) = self.tracker.as_mut() {
            p.bank_mut().set_tap(cfg, template);
        }
    }

    fn take_tap_template(&mut self) -> Option<crate::input::gesture::TapTemplate> {
        self.tracker.as_mut()?.bank_mut().take_tap_template()
    }

    fn take_tracker_log(&mut self) -> Option<crate::input::tracker::BankLog> {
        self.tracker_log.take()
    }

    fn snapshot(&mut self, now: f64) -> InputSnapshot {
        let mut actions = Vec::new();
        while let Some(e) = self.events.get(self.next) {
            if e.t > now + TIME_EPS {
                break;
            }
            match &e.event {
                ScriptEvent::Press(b) => self.pad.buttons.set(*b, true),
                ScriptEvent::Release(b) => self.pad.buttons.set(*b, false),
                ScriptEvent::Axis(a, v) => self.pad.axes[a.index()] = *v,
                ScriptEvent::Action(a) => actions.push(*a),
                ScriptEvent::Disconnect => self.link = Link::Lost,
                ScriptEvent::Stall => {
                    if self.link == Link::Connected {
                        // The last report before the stall was the previous tick's; its stamp ages.
                        self.stalled_stamp = Some(e.t);
                    }
                    self.link = Link::Stalled;
                }
                ScriptEvent::Connect => {
                    self.link = Link::Connected;
                    self.pad = PadState::default();
                }
                ScriptEvent::End => self.ended = true,
                ScriptEvent::Sim(f) => self.faults.push(*f),
            }
            self.next += 1;
        }
        if now + TIME_EPS >= self.end_at {
            self.ended = true;
        }
        let stamp = match self.link {
            Link::Connected => Some(now),
            Link::Stalled => self.stalled_stamp,
            Link::Lost => None,
        };
        let tracker = self.tracker.as_mut().map(|p| {
            p.advance(now);
            let (snap, log) = p.bank_mut().snapshot_logged(now);
            self.tracker_log = Some(log);
            snap
        });
        InputSnapshot {
            pad: self.pad,
            stamp,
            actions,
            tracker,
        }
    }

    fn status(&self) -> DeviceStatus {
        let (state, what) = match self.link {
            Link::Connected => (DeviceState::Connected, "connected"),
            Link::Stalled => (DeviceState::Idle, "stalled"),
            Link::Lost => (DeviceState::Lost, "disconnected"),
        };
        let mut detail = format!("{what}, event {} of {}", self.next, self.events.len());
        if let Some(p) = &self.tracker {
            let n = p.script().roles().len();
            let s = if n == 1 { "" } else { "s" };
            detail += &format!(", {n} sensor{s} at {SENSOR_RATE_HZ} Hz");
        }
        let n = self.wrenches[0].len() + self.wrenches[1].len();
        if n > 0 {
            let s = if n == 1 { "" } else { "s" };
            detail += &format!(", {n} wrench line{s}");
        }
        DeviceStatus {
            name: self.name.clone(),
            state,
            detail,
        }
    }

    fn ended(&self) -> bool {
        self.ended
    }

    fn wrench(&self, now: f64) -> [Option<WrenchReading>; 2] {
        [0, 1].map(|i| wrench_at(&self.wrenches[i], now))
    }

    fn take_faults(&mut self) -> Vec<SimFault> {
        std::mem::take(&mut self.faults)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::ArmSelection;

    fn err_of(text: &str) -> String {
        parse_script(text, "s.jsonl").unwrap_err().to_string()
    }

    #[test]
    fn a_time_past_the_maximum_session_length_is_refused_with_its_line() {
        let e = err_of("{\"t\":0.5,\"press\":\"r1\"}\n{\"t\":1e308,\"press\":\"r1\"}");
        assert_eq!(
            e,
            "s.jsonl:2: \"t\" = 1e308 s is past the maximum session length of 86400 s (--max-session-s)"
        );
        // Tracker lines too, and a shorter limit.
        let text = "{\"t\":20,\"sensor\":\"foot\",\"p\":[0,0,0.5]}";
        let e = parse_script_within(text, "s.jsonl", 10.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("s.jsonl:1: \"t\" = 20 s is past") && e.contains("of 10 s"),
            "{e}"
        );
        assert!(parse_script_within("{\"t\":10,\"end\":true}", "s", 10.0).is_ok());
        // Negative and out-of-range times were refused before: still, and compactly.
        assert_eq!(
            err_of("{\"t\":-1e300,\"press\":\"r1\"}"),
            "s.jsonl:1: \"t\" = -1e300: must be a time ≥ 0 s"
        );
        assert!(
            err_of("{\"t\":1e309,\"press\":\"r1\"}").starts_with("s.jsonl:1: not a JSON object")
        );
    }

    #[test]
    fn messages_quote_the_script_briefly() {
        // A byte-order mark is no part of the first line.
        let ev = parse_script("\u{feff}{\"t\":0.5,\"press\":\"r1\"}\n", "s.jsonl").unwrap();
        assert_eq!(ev[0].event, ScriptEvent::Press(Button::R1));
        // A huge name is cut after 40 characters.
        let long = "r".repeat(100_000);
        let e = err_of(&format!("{{\"t\":0,\"press\":\"{long}\"}}"));
        assert!(
            e.starts_with(&format!(
                "s.jsonl:1: unknown button \"{}…\"",
                "r".repeat(40)
            )),
            "{}",
            &e[..80]
        );
        assert!(e.len() < 400, "{} bytes", e.len());
        for text in [
            format!("{{\"t\":0,\"axis\":\"{long}\",\"value\":0}}"),
            format!("{{\"t\":0,\"{long}\":true}}"),
            format!("{{\"t\":0,\"sim\":\"{long}\"}}"),
            format!("{{\"t\":0,\"sensor\":\"{long}\",\"p\":[0,0,0]}}"),
            format!("[\"{long}\"]"),
            format!("{{\"t\":\"{long}\",\"press\":\"r1\"}}"),
        ] {
            let e = err_of(&text);
            assert!(
                e.len() < 400 && e.contains('…'),
                "{}",
                &e[..e.len().min(200)]
            );
        }
        // A huge value is shown in exponent form.
        assert_eq!(
            err_of("{\"t\":0,\"axis\":\"left_y\",\"value\":1e308}"),
            "s.jsonl:1: \"value\" = 1e308 for axis \"left_y\": must be in [-1, 1]"
        );
    }

    #[test]
    fn a_script_that_is_not_utf8_names_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.jsonl");
        std::fs::write(
            &path,
            b"{\"t\":0,\"press\":\"r1\"}\n{\"t\":1,\"press\":\"\xff\"}\n",
        )
        .unwrap();
        let e = ScriptDevice::load(&path).unwrap_err().to_string();
        assert!(
            e.ends_with(
                "s.jsonl:2: not valid UTF-8 (byte 17 of the line); save the script as UTF-8"
            ),
            "{e}"
        );
    }

    #[test]
    fn parses_every_event_kind() {
        let text = r#"
# a comment
{"t":0.5,"press":"r1"}
{"t":0.6,"release":"R1"}
{"t":1.0,"axis":"left_y","value":1.0}
{"press":"x"}
{"t":2,"action":"speed_up"}
{"t":2,"action":"select_arm","arg":"left"}
{"t":3,"stall":true}
{"t":4,"connect":true}
{"t":5.0,"disconnect":true}
{"t":9.0,"end":true}
"#;
        let ev = parse_script(text, "s.jsonl").unwrap();
        let kinds: Vec<ScriptEvent> = ev.iter().map(|e| e.event.clone()).collect();
        assert_eq!(
            kinds,
            vec![
                ScriptEvent::Press(Button::R1),
                ScriptEvent::Release(Button::R1),
                ScriptEvent::Axis(Axis::LeftY, 1.0),
                ScriptEvent::Press(Button::Cross),
                ScriptEvent::Action(CoreAction::SpeedUp),
                ScriptEvent::Action(CoreAction::SelectArm(ArmSelection::Left)),
                ScriptEvent::Stall,
                ScriptEvent::Connect,
                ScriptEvent::Disconnect,
                ScriptEvent::End,
            ]
        );
        // A line without "t" happens with the previous event; line numbers count comments and blanks.
        assert_eq!((ev[3].t, ev[3].line), (1.0, 6));
    }

    #[test]
    fn bad_lines_name_file_line_and_the_problem() {
        let e = err_of("{\"t\":0.5,\"press\":\"r1\"}\n{\"t\":0.6,\"press\":\"r5\"}\n");
        assert!(
            e.starts_with("s.jsonl:2: unknown button \"r5\"") && e.contains("cross"),
            "{e}"
        );
        let e = err_of("{\"t\":1,\"axis\":\"left_z\",\"value\":1}");
        assert!(e.contains("s.jsonl:1: unknown axis \"left_z\""), "{e}");
        let e = err_of("{\"t\":1,\"axis\":\"left_y\",\"value\":1.5}");
        assert!(e.contains("must be in [-1, 1]"), "{e}");
        let e = err_of("{\"t\":1,\"axis\":\"left_y\"}");
        assert!(e.contains("needs a \"value\""), "{e}");
        let e = err_of("{\"t\":1,\"press\":\"r1\"}\n{\"t\":0.5,\"press\":\"l1\"}");
        assert!(e.contains("s.jsonl:2:") && e.contains("time order"), "{e}");
        let e = err_of("{\"t\":1,\"press\":\"r1\",\"release\":\"r1\"}");
        assert!(e.contains("one event per line"), "{e}");
        let e = err_of("{\"t\":1,\"pres\":\"r1\"}");
        assert!(e.contains("unknown key \"pres\""), "{e}");
        let e = err_of("{\"t\":1,\"press\":\"r1\"");
        assert!(e.contains("s.jsonl:1: not a JSON object"), "{e}");
        let e = err_of("[1,2]");
        assert!(e.contains("expected a JSON object"), "{e}");
        let e = err_of("{\"t\":-1,\"end\":true}");
        assert!(e.contains("≥ 0"), "{e}");
        let e = err_of("{\"t\":1,\"end\":false}");
        assert!(e.contains("\"end\" takes true"), "{e}");
        let e = err_of("{\"t\":1,\"action\":\"fly\"}");
        assert!(e.contains("bad action"), "{e}");
    }

    #[test]
    fn sim_fault_lines_parse_and_reach_take_faults_when_due() {
        let text = r#"
{"t":0.5,"sim":"block","arm":"left"}
{"t":0.6,"sim":"unblock","arm":"left"}
{"t":1,"sim":"torque_off","arm":"right"}
{"t":1.5,"sim":"torque_on","arm":"right"}
{"t":2,"sim":"state_stop"}
{"t":2.5,"sim":"state_resume"}
{"t":3,"sim":"grasp","arm":"left","width":0.4}
{"t":3,"sim":"release","arm":"left"}
"#;
        let ev = parse_script(text, "s.jsonl").unwrap();
        let faults: Vec<ScriptEvent> = ev.iter().map(|e| e.event.clone()).collect();
        use SimFault::*;
        assert_eq!(
            faults,
            [
                Block(Side::Left),
                Unblock(Side::Left),
                TorqueOff(Side::Right),
                TorqueOn(Side::Right),
                StateStop,
                StateResume,
                Grasp {
                    side: Side::Left,
                    width: 0.4
                },
                Release(Side::Left),
            ]
            .map(ScriptEvent::Sim)
        );
        let mut d = ScriptDevice::from_events("s", ev);
        d.snapshot(0.48);
        assert!(d.take_faults().is_empty(), "not due yet");
        d.snapshot(0.5);
        assert_eq!(d.take_faults(), vec![Block(Side::Left)]);
        assert!(d.take_faults().is_empty(), "taken once");
        d.snapshot(1.0);
        assert_eq!(
            d.take_faults(),
            vec![Unblock(Side::Left), TorqueOff(Side::Right)]
        );
    }

    #[test]
    fn bad_sim_lines_name_file_line_and_the_problem() {
        let e =
            err_of("{\"t\":0.5,\"press\":\"r1\"}\n{\"t\":1,\"sim\":\"explode\",\"arm\":\"left\"}");
        assert!(
            e.starts_with("s.jsonl:2: unknown sim fault \"explode\"") && e.contains("torque_off"),
            "{e}"
        );
        let e = err_of("{\"t\":1,\"sim\":\"block\"}");
        assert!(
            e.starts_with("s.jsonl:1: sim \"block\" needs an \"arm\""),
            "{e}"
        );
        let e = err_of("{\"t\":1,\"sim\":\"torque_off\",\"arm\":\"middle\"}");
        assert!(e.contains("s.jsonl:1: unknown arm \"middle\""), "{e}");
        let e = err_of("{\"t\":1,\"sim\":\"grasp\",\"arm\":\"left\",\"width\":1.4}");
        assert!(
            e.contains("s.jsonl:1: \"width\" = 1.4") && e.contains("[0, 1]"),
            "{e}"
        );
        let e = err_of("{\"t\":1,\"sim\":\"grasp\",\"arm\":\"left\",\"width\":-0.1}");
        assert!(e.contains("must be in [0, 1]"), "{e}");
        let e = err_of("{\"t\":1,\"sim\":\"grasp\",\"arm\":\"left\"}");
        assert!(e.contains("needs a \"width\""), "{e}");
        let e = err_of("{\"t\":1,\"sim\":\"state_stop\",\"arm\":\"left\"}");
        assert!(e.contains("takes no \"arm\""), "{e}");
        let e = err_of("{\"t\":1,\"sim\":\"block\",\"arm\":\"left\",\"width\":0.5}");
        assert!(e.contains("\"width\" belongs to a sim \"grasp\""), "{e}");
        let e = err_of("{\"t\":1,\"press\":\"r1\",\"arm\":\"left\"}");
        assert!(e.contains("\"arm\" belongs to a \"sim\" event"), "{e}");
        let e = err_of("{\"t\":1,\"sim\":true}");
        assert!(e.contains("\"sim\" takes a fault name"), "{e}");
    }

    #[test]
    fn device_applies_events_on_time_and_goes_stale_or_lost() {
        let ev = parse_script(
            "{\"t\":0.02,\"press\":\"l2\"}\n{\"t\":0.04,\"stall\":true}\n{\"t\":0.1,\"connect\":true}\n{\"t\":0.12,\"disconnect\":true}",
            "s",
        )
        .unwrap();
        let mut d = ScriptDevice::from_events("s", ev);
        let dt = 0.02;
        let at = |k: u32| k as f64 * dt;
        let s0 = d.snapshot(at(0));
        assert!(!s0.pad.held(Button::L2) && s0.stamp == Some(0.0));
        let s1 = d.snapshot(at(1));
        assert!(s1.pad.held(Button::L2));
        let s2 = d.snapshot(at(2));
        assert_eq!(s2.stamp, Some(0.04));
        let s4 = d.snapshot(at(4));
        assert_eq!(s4.stamp, Some(0.04), "a stalled link's stamp ages");
        assert!(s4.pad.held(Button::L2));
        let s5 = d.snapshot(at(5));
        assert!(!s5.pad.held(Button::L2), "connect starts released");
        assert_eq!(s5.stamp, Some(at(5)));
        let s6 = d.snapshot(at(6));
        assert_eq!(s6.stamp, None);
        assert_eq!(d.status().state, DeviceState::Lost);
        assert!(!d.ended());
        d.snapshot(0.12 + LINGER_S);
        assert!(d.ended());
    }

    #[test]
    fn tracker_lines_play_at_120_hz_beside_the_pad_and_count_for_the_end() {
        use crate::teleop::{SensorRole, SensorState};
        // Per-sensor blocks out of time order (pose_pub accepts them); the pad keeps its order.
        let text = r#"
{"t":0.5,"press":"l1"}
{"t":2.0,"sensor":"foot","p":[0.1,0.2,0.3]}
{"t":0.0,"sensor":"right_index","p":[0.3,-0.2,1.1]}
{"t":1.0,"sensor":"right_index","p":[0.4,-0.2,1.1]}
{"t":0.6,"release":"l1"}
{"t":1.5,"sensor":"right_index","lost":true}
{"t":0.2,"wrench":"/follower_right/ft/wrench","force":[0,0,-6.5]}
"#;
        let s = parse_script_file(text, "s.jsonl").unwrap();
        assert_eq!(s.events.len(), 2);
        assert_eq!(
            s.tracker.roles(),
            vec![SensorRole::RightIndex, SensorRole::Foot]
        );
        let mut d = ScriptDevice::from_script("s", s, HealthConfig::default());
        let snap = d.snapshot(0.5);
        let tr = snap.tracker.unwrap();
        let ri = tr.get(SensorRole::RightIndex).unwrap();
        assert_eq!((ri.count, ri.state), (61, SensorState::Ok), "k = 0 ..= 60");
        assert!((ri.p[0] - 0.35).abs() < 0.003, "{:?}", ri.p);
        assert_eq!(
            tr.get(SensorRole::Foot).unwrap().count,
            61,
            "held before its first keyframe"
        );
        assert!(tr.get(SensorRole::LeftIndex).is_none());
        assert!(snap.pad.held(Button::L1));
        assert_eq!(
            d.status().detail,
            "connected, event 1 of 2, 2 sensors at 120 Hz, 1 wrench line"
        );
        d.snapshot(2.0 + LINGER_S - 0.02);
        assert!(!d.ended(), "the last sensor line is at 2.0");
        let snap = d.snapshot(2.0 + LINGER_S);
        assert!(d.ended());
        let tr = snap.tracker.unwrap();
        assert_eq!(
            tr.get(SensorRole::RightIndex).unwrap().state,
            SensorState::Lost
        );
        assert_eq!(tr.get(SensorRole::Foot).unwrap().state, SensorState::Ok);
        // A pad-only script has no tracker.
        let mut d = ScriptDevice::from_events(
            "s",
            parse_script("{\"t\":0,\"press\":\"r1\"}", "s").unwrap(),
        );
        assert!(d.snapshot(0.0).tracker.is_none());
        // A bad tracker line names file:line like any other.
        let e =
            err_of("{\"t\":0,\"press\":\"r1\"}\n\n{\"t\":0,\"sensor\":\"elbow\",\"p\":[0,0,0]}");
        assert!(
            e.starts_with("s.jsonl:3: unknown sensor \"elbow\" (sensors: left_index"),
            "{e}"
        );
    }
}
