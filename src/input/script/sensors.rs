//! Tracker lines of a headless script, with exactly the meaning `../shared/ros/pose_pub.py` gives
//! them (its docstring is the format), so one file plays headless here and through the real ROS 2
//! publisher: keyframes (position linearly, orientation by pose_pub's slerp, before the first the
//! first, after the last held), `lost` / `found` / `freeze` / `flip` flags and `wrench` samples
//! (parsed and kept; nothing consumes them yet). Playback samples every sensor at 120 Hz
//! (t_k = k / 120) into a [`TrackerBank`], so the health checks see what a G4 bridge would deliver.

use super::{echo, echo_value};
use crate::input::tracker::{HealthConfig, TrackerBank};
use crate::teleop::{SensorRole, TrackerSnapshot};
use rand_distr::{Distribution, Normal};
use rand_xoshiro::rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde_json::{Map, Value};

/// Playback rate of the sensors (G4 trackers; pose_pub's default `--rate`).
pub const SENSOR_RATE_HZ: f64 = 120.0;
/// Gaussian noise per position axis (m) and orientation axis (rad): pose_pub's default `--noise`.
pub const NOISE_SIGMA: f64 = 0.0005;
/// Fixed seed of the noise: the same script gives the same samples, byte for byte.
pub const NOISE_SEED: u64 = 1;

/// A sample instant at `k / rate` must include an event at that time despite rounding.
const TIME_EPS: f64 = 1e-9;

/// Position (m) and orientation [x, y, z, w].
pub type Pose = ([f64; 3], [f64; 4]);

/// One keyframe of a sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keyframe {
    pub t: f64,
    pub p: [f64; 3],
    /// Normalised.
    pub q: [f64; 4],
}

/// A state change of a sensor. `found: true` is `Lost(false)` (and `found: false` is `Lost(true)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorFlag {
    /// The sensor stops publishing / publishes again.
    Lost(bool),
    /// The next sample is captured and repeated bit-identically / samples follow the script again.
    Freeze(bool),
    /// Published z and the quaternion's x, y change sign / back to normal.
    Flip(bool),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorEvent {
    pub t: f64,
    /// 1-based script line.
    pub line: usize,
    pub role: SensorRole,
    pub flag: SensorFlag,
}

/// `{"t":1,"wrench":"/follower_right/ft/wrench","force":[0,0,-6.5],"torque":[0,0,0]}`: kept for the
/// force limit (a later issue); the headless session does nothing with it yet.
#[derive(Debug, Clone, PartialEq)]
pub struct WrenchSample {
    pub t: f64,
    pub line: usize,
    pub topic: String,
    pub force: [f64; 3],
    pub torque: [f64; 3],
}

/// One parsed tracker line.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackerLine {
    Key(SensorRole, Keyframe),
    Flag(SensorEvent),
    Wrench(WrenchSample),
}

/// True when the line is a tracker line (`"sensor"` or `"wrench"`), parsed by [`parse_line`].
pub fn is_tracker_line(obj: &Map<String, Value>) -> bool {
    obj.contains_key("sensor") || obj.contains_key("wrench")
}

const SENSOR_KEYS: [&str; 8] = ["t", "sensor", "p", "q", "lost", "found", "freeze", "flip"];
const WRENCH_KEYS: [&str; 4] = ["t", "wrench", "force", "torque"];
const FLAGS: [&str; 4] = ["lost", "found", "freeze", "flip"];

fn vec<const N: usize>(v: Option<&Value>, what: &str) -> Result<[f64; N], String> {
    let bad = || {
        format!(
            "\"{what}\" must be a list of {N} finite numbers, got {}",
            v.map_or("nothing".to_string(), echo_value)
        )
    };
    let Some(Value::Array(a)) = v else {
        return Err(bad());
    };
    if a.len() != N {
        return Err(bad());
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_f64().filter(|x| x.is_finite()).ok_or_else(bad)?;
    }
    Ok(out)
}

/// A sensor or wrench line (`is_tracker_line`), as pose_pub reads it, but stricter: the sensor must
/// be a [`SensorRole`], flags take `true` / `false`, no unknown keys, a keyframe carries no flag.
pub fn parse_line(obj: &Map<String, Value>, line: usize) -> Result<TrackerLine, String> {
    if obj.contains_key("sensor") && obj.contains_key("wrench") {
        return Err("one event per line, found \"sensor\" and \"wrench\"".to_string());
    }
    let (kind, keys): (&str, &[&str]) = if obj.contains_key("sensor") {
        ("sensor", &SENSOR_KEYS)
    } else {
        ("wrench", &WRENCH_KEYS)
    };
    for key in obj.keys() {
        if !keys.contains(&key.as_str()) {
            return Err(format!(
                "unknown key \"{}\" in a {kind} line (expected {})",
                echo(key),
                keys.join(", ")
            ));
        }
    }
    let t = match obj.get("t") {
        None => {
            return Err(format!(
                "a {kind} line needs its own \"t\" (s from the script start), as pose_pub.py does"
            ))
        }
        Some(v) => v
            .as_f64()
            .filter(|t| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| {
                format!(
                    "\"t\" must be a number of seconds ≥ 0, got {}",
                    echo_value(v)
                )
            })?,
    };
    if kind == "wrench" {
        let topic = match &obj["wrench"] {
            Value::String(s) if s.starts_with('/') => s.clone(),
            v => {
                return Err(format!(
                    "\"wrench\" must be an absolute topic name like \"/follower_right/ft/wrench\", got {}",
                    echo_value(v)
                ))
            }
        };
        let force = vec::<3>(obj.get("force"), "force")?;
        let torque = match obj.get("torque") {
            None => [0.0; 3],
            v => vec::<3>(v, "torque")?,
        };
        return Ok(TrackerLine::Wrench(WrenchSample {
            t,
            line,
            topic,
            force,
            torque,
        }));
    }
    let role = match &obj["sensor"] {
        Value::String(s) => SensorRole::from_name(s).ok_or_else(|| {
            format!(
                "unknown sensor \"{}\" (sensors: {})",
                echo(s),
                SensorRole::names()
            )
        })?,
        v => {
            return Err(format!(
                "\"sensor\" takes a sensor name ({}), got {}",
                SensorRole::names(),
                echo_value(v)
            ))
        }
    };
    let flags: Vec<&str> = FLAGS
        .iter()
        .copied()
        .filter(|f| obj.contains_key(*f))
        .collect();
    if obj.contains_key("p") {
        if let Some(f) = flags.first() {
            return Err(format!(
                "a keyframe (\"p\") takes no \"{f}\": put the flag on its own line"
            ));
        }
        let p = vec::<3>(obj.get("p"), "p")?;
        let q = match obj.get("q") {
            None => [0.0, 0.0, 0.0, 1.0],
            v => vec::<4>(v, "q")?,
        };
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(n > 0.9 && n < 1.1) {
            return Err(format!(
                "\"q\" = {q:?} must be a unit quaternion [x, y, z, w] (norm {n:.3}, not within 0.9 .. 1.1)"
            ));
        }
        return Ok(TrackerLine::Key(
            role,
            Keyframe {
                t,
                p,
                q: q.map(|x| x / n),
            },
        ));
    }
    if obj.contains_key("q") {
        return Err("\"q\" belongs to a keyframe: add its \"p\"".to_string());
    }
    let name = match flags.as_slice() {
        [f] => *f,
        [] => {
            return Err(
                "a sensor line needs \"p\" (a keyframe) or one of lost, found, freeze, flip"
                    .to_string(),
            )
        }
        many => {
            return Err(format!(
                "one flag per sensor line, found {}",
                many.iter()
                    .map(|k| format!("\"{k}\""))
                    .collect::<Vec<_>>()
                    .join(" and ")
            ))
        }
    };
    let on = obj[name].as_bool().ok_or_else(|| {
        format!(
            "\"{name}\" takes true or false, got {}",
            echo_value(&obj[name])
        )
    })?;
    let flag = match name {
        "lost" => SensorFlag::Lost(on),
        "found" => SensorFlag::Lost(!on),
        "freeze" => SensorFlag::Freeze(on),
        _ => SensorFlag::Flip(on),
    };
    Ok(TrackerLine::Flag(SensorEvent {
        t,
        line,
        role,
        flag,
    }))
}

/// pose_pub's `slerp`: the shorter way round (b negated when the dot is negative), a normalised lerp
/// when the quaternions are within a dot of 0.9995, the result normalised.
pub fn slerp(a: [f64; 4], b: [f64; 4], s: f64) -> [f64; 4] {
    let mut b = b;
    let mut dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    if dot < 0.0 {
        b = b.map(|x| -x);
        dot = -dot;
    }
    let out: [f64; 4] = if dot > 0.9995 {
        std::array::from_fn(|i| a[i] + s * (b[i] - a[i]))
    } else {
        let th = dot.acos();
        let wa = ((1.0 - s) * th).sin() / th.sin();
        let wb = (s * th).sin() / th.sin();
        std::array::from_fn(|i| wa * a[i] + wb * b[i])
    };
    let n = out.iter().map(|x| x * x).sum::<f64>().sqrt();
    out.map(|x| x / n)
}

/// The flags of one sensor at some time (a fold of its events up to then).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SensorFlags {
    pub lost: bool,
    pub frozen: bool,
    pub flipped: bool,
}

/// The tracker part of a script: keyframes per sensor and the flag events, each sorted by (t, line)
/// as pose_pub sorts them (a script may give them per sensor, in blocks).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrackerScript {
    keys: [Vec<(usize, Keyframe)>; 8],
    named: [bool; 8],
    flags: Vec<SensorEvent>,
    wrenches: Vec<WrenchSample>,
    /// The latest time of any tracker line.
    last_t: Option<f64>,
}

impl TrackerScript {
    pub fn add(&mut self, line: usize, l: TrackerLine) {
        let t = match &l {
            TrackerLine::Key(_, k) => k.t,
            TrackerLine::Flag(e) => e.t,
            TrackerLine::Wrench(w) => w.t,
        };
        self.last_t = Some(self.last_t.map_or(t, |x| x.max(t)));
        match l {
            TrackerLine::Key(role, k) => {
                self.named[role.index()] = true;
                self.keys[role.index()].push((line, k));
            }
            TrackerLine::Flag(e) => {
                self.named[e.role.index()] = true;
                self.flags.push(e);
            }
            TrackerLine::Wrench(w) => self.wrenches.push(w),
        }
    }

    /// Sorts everything by (t, line); call once every line is added.
    pub fn finish(&mut self) {
        for k in &mut self.keys {
            k.sort_by(|a, b| a.1.t.total_cmp(&b.1.t).then(a.0.cmp(&b.0)));
        }
        self.flags
            .sort_by(|a, b| a.t.total_cmp(&b.t).then(a.line.cmp(&b.line)));
        self.wrenches
            .sort_by(|a, b| a.t.total_cmp(&b.t).then(a.line.cmp(&b.line)));
    }

    /// The sensors the script names, in `SensorRole::ALL` order.
    pub fn roles(&self) -> Vec<SensorRole> {
        SensorRole::ALL
            .into_iter()
            .filter(|r| self.named[r.index()])
            .collect()
    }

    pub fn is_empty(&self) -> bool {
        self.roles().is_empty() && self.wrenches.is_empty()
    }

    pub fn keyframes(&self, role: SensorRole) -> impl Iterator<Item = &Keyframe> {
        self.keys[role.index()].iter().map(|(_, k)| k)
    }

    pub fn flag_events(&self) -> &[SensorEvent] {
        &self.flags
    }

    pub fn wrenches(&self) -> &[WrenchSample] {
        &self.wrenches
    }

    /// The time of the last tracker line (`None` without any).
    pub fn last_t(&self) -> Option<f64> {
        self.last_t
    }

    /// The scripted pose of `role` at `t`, without noise or flags: pose_pub's `Track.sample` (before
    /// the first keyframe the first; between two, position linearly and orientation by [`slerp`];
    /// after the last, held). `None` for a sensor without keyframes.
    pub fn sample(&self, role: SensorRole, t: f64) -> Option<Pose> {
        let keys = &self.keys[role.index()];
        let first = keys.first()?.1;
        if t <= first.t {
            return Some((first.p, first.q));
        }
        for w in keys.windows(2) {
            let (k0, k1) = (w[0].1, w[1].1);
            if k0.t <= t && t <= k1.t {
                let s = if k1.t > k0.t {
                    (t - k0.t) / (k1.t - k0.t)
                } else {
                    1.0
                };
                let p = std::array::from_fn(|i| k0.p[i] + s * (k1.p[i] - k0.p[i]));
                return Some((p, slerp(k0.q, k1.q, s)));
            }
        }
        keys.last().map(|(_, k)| (k.p, k.q))
    }

    /// The flags of `role` once every event with time ≤ `t` applied.
    pub fn flags_at(&self, role: SensorRole, t: f64) -> SensorFlags {
        let mut f = SensorFlags::default();
        for e in self
            .flags
            .iter()
            .filter(|e| e.role == role && e.t <= t + TIME_EPS)
        {
            match e.flag {
                SensorFlag::Lost(on) => f.lost = on,
                SensorFlag::Freeze(on) => f.frozen = on,
                SensorFlag::Flip(on) => f.flipped = on,
            }
        }
        f
    }
}

/// A hemisphere flip as pose_pub publishes it: z and the quaternion's x, y negated.
pub fn flip(pose: Pose) -> Pose {
    let (p, q) = pose;
    ([p[0], p[1], -p[2]], [-q[0], -q[1], q[2], q[3]])
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
enum Freeze {
    #[default]
    Off,
    /// The next produced sample is captured.
    Pending,
    Held(Pose),
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct PlayState {
    lost: bool,
    flipped: bool,
    freeze: Freeze,
}

/// Plays a [`TrackerScript`] at [`SENSOR_RATE_HZ`] into a [`TrackerBank`], as pose_pub publishes it:
/// at each sample instant the flag events due apply first, then each sensor not lost gives its
/// sample (frozen: the captured one; else the scripted pose plus noise, then flipped).
#[derive(Debug, Clone)]
pub struct TrackerPlayer {
    script: TrackerScript,
    bank: TrackerBank,
    noise: Option<Normal<f64>>,
    rng: Xoshiro256PlusPlus,
    next_k: u64,
    next_flag: usize,
    state: [PlayState; 8],
}

impl TrackerPlayer {
    /// With pose_pub's default noise ([`NOISE_SIGMA`], seed [`NOISE_SEED`]).
    pub fn new(script: TrackerScript, health: HealthConfig) -> TrackerPlayer {
        let bank = TrackerBank::new(&script.roles(), health);
        TrackerPlayer {
            script,
            bank,
            noise: None,
            rng: Xoshiro256PlusPlus::seed_from_u64(NOISE_SEED),
            next_k: 0,
            next_flag: 0,
            state: [PlayState::default(); 8],
        }
        .with_noise(NOISE_SIGMA)
    }

    /// Noise σ (m per position axis, rad per orientation axis); 0 plays exact keyframe values
    /// (pose_pub `--noise 0`).
    pub fn with_noise(mut self, sigma: f64) -> TrackerPlayer {
        self.noise = (sigma > 0.0)
            .then(|| Normal::new(0.0, sigma).ok())
            .flatten();
        self
    }

    pub fn script(&self) -> &TrackerScript {
        &self.script
    }

    /// The time of the next sample instant.
    pub fn next_t(&self) -> f64 {
        self.next_k as f64 / SENSOR_RATE_HZ
    }

    /// Produces the next sample instant t_k (pushing each sample into the bank) and returns t_k and
    /// what each role gave (`None`: lost, no keyframes, or a role the script does not name).
    pub fn next_sample(&mut self) -> (f64, [Option<Pose>; 8]) {
        let t = self.next_t();
        self.next_k += 1;
        while let Some(e) = self.script.flags.get(self.next_flag) {
            if e.t > t + TIME_EPS {
                break;
            }
            let st = &mut self.state[e.role.index()];
            match e.flag {
                SensorFlag::Lost(on) => st.lost = on,
                SensorFlag::Flip(on) => st.flipped = on,
                SensorFlag::Freeze(on) => {
                    st.freeze = if on { Freeze::Pending } else { Freeze::Off }
                }
            }
            self.next_flag += 1;
        }
        let mut out = [None; 8];
        for role in self.script.roles() {
            let st = &mut self.state[role.index()];
            if st.lost {
                continue;
            }
            let pose = if let Freeze::Held(pose) = st.freeze {
                pose
            } else {
                let Some((mut p, mut q)) = self.script.sample(role, t) else {
                    continue;
                };
                if let Some(n) = &self.noise {
                    for x in &mut p {
                        *x += n.sample(&mut self.rng);
                    }
                    let half: [f64; 3] = std::array::from_fn(|_| n.sample(&mut self.rng) / 2.0);
                    q = noise_rotation(half, q);
                }
                let mut pose = (p, q);
                if st.flipped {
                    pose = flip(pose);
                }
                if st.freeze == Freeze::Pending {
                    st.freeze = Freeze::Held(pose);
                }
                pose
            };
            self.bank.push(role, t, pose.0, pose.1);
            out[role.index()] = Some(pose);
        }
        (t, out)
    }

    /// Produces every sample instant t_k ≤ `now` not produced yet.
    pub fn advance(&mut self, now: f64) {
        while self.next_t() <= now + TIME_EPS {
            self.next_sample();
        }
    }

    pub fn bank_mut(&mut self) -> &mut TrackerBank {
        &mut self.bank
    }

    pub fn bank(&self) -> &TrackerBank {
        &self.bank
    }

    pub fn snapshot(&self, now: f64) -> TrackerSnapshot {
        self.bank.snapshot(now)
    }
}

/// pose_pub's orientation noise: dq = normalize([h0, h1, h2, 1]) left-multiplied (Hamilton, [x, y,
/// z, w]) onto `q`.
fn noise_rotation(half: [f64; 3], q: [f64; 4]) -> [f64; 4] {
    let dq = [half[0], half[1], half[2], 1.0];
    let n = dq.iter().map(|x| x * x).sum::<f64>().sqrt();
    let [x1, y1, z1, w1] = dq.map(|x| x / n);
    let [x2, y2, z2, w2] = q;
    [
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::SensorState;

    fn script(text: &str) -> TrackerScript {
        let mut s = TrackerScript::default();
        for (i, l) in text.lines().enumerate() {
            let l = l.trim();
            if l.is_empty() {
                continue;
            }
            let Value::Object(obj) = serde_json::from_str(l).unwrap() else {
                panic!("{l}")
            };
            s.add(i + 1, parse_line(&obj, i + 1).unwrap());
        }
        s.finish();
        s
    }

    fn err(line: &str) -> String {
        let Value::Object(obj) = serde_json::from_str(line).unwrap() else {
            panic!("{line}")
        };
        parse_line(&obj, 1).unwrap_err()
    }

    fn near(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    const RI: SensorRole = SensorRole::RightIndex;

    #[test]
    fn keyframes_interpolate_as_pose_pub_does() {
        // 90° about z from t = 1 to t = 3; the position moves linearly; blocks out of time order.
        let s = script(
            r#"{"t":3,"sensor":"right_index","p":[0.5,0.0,1.0],"q":[0,0,0.7071067811865476,0.7071067811865476]}
               {"t":1,"sensor":"right_index","p":[0.3,-0.2,1.1]}"#,
        );
        let (p, q) = s.sample(RI, 0.0).unwrap();
        assert_eq!(
            (p, q),
            ([0.3, -0.2, 1.1], [0.0, 0.0, 0.0, 1.0]),
            "before the first"
        );
        let (p, q) = s.sample(RI, 1.5).unwrap();
        assert!(near(&p, &[0.35, -0.15, 1.075], 1e-12), "{p:?}");
        // A quarter of the way through 90°: 22.5° about z, q = [0, 0, sin 11.25°, cos 11.25°].
        let h = 11.25f64.to_radians();
        assert!(near(&q, &[0.0, 0.0, h.sin(), h.cos()], 1e-12), "{q:?}");
        let (p, q) = s.sample(RI, 2.0).unwrap();
        let h = 22.5f64.to_radians();
        assert!(near(&p, &[0.4, -0.1, 1.05], 1e-12));
        assert!(near(&q, &[0.0, 0.0, h.sin(), h.cos()], 1e-12), "{q:?}");
        let (p, _) = s.sample(RI, 9.0).unwrap();
        assert_eq!(p, [0.5, 0.0, 1.0], "after the last: held");
        assert_eq!(s.sample(SensorRole::Foot, 1.0), None);
    }

    #[test]
    fn slerp_takes_the_short_way_and_lerps_when_close() {
        let a = [0.0, 0.0, 0.0, 1.0];
        // −q is the same rotation: slerp goes to it by the short way (sign flipped).
        let h = 45f64.to_radians();
        let b = [0.0, 0.0, -h.sin(), -h.cos()];
        let m = slerp(a, b, 0.5);
        let e = 22.5f64.to_radians();
        assert!(near(&m, &[0.0, 0.0, e.sin(), e.cos()], 1e-12), "{m:?}");
        // Within a dot of 0.9995: a normalised lerp, hand-computed.
        let b = [0.02, 0.0, 0.0, (1.0f64 - 0.0004).sqrt()];
        let m = slerp(a, b, 0.5);
        let l = [0.01, 0.0, 0.0, 1.0 + 0.5 * (b[3] - 1.0)];
        let n = (l[0] * l[0] + l[3] * l[3]).sqrt();
        assert!(near(&m, &[l[0] / n, 0.0, 0.0, l[3] / n], 1e-15), "{m:?}");
        assert_eq!(slerp(a, b, 0.0), a);
    }

    #[test]
    fn unit_quaternions_within_pose_pubs_tolerance_are_normalised() {
        let s = script(r#"{"t":0,"sensor":"foot","p":[0,0,0.5],"q":[0,0,0,1.05]}"#);
        assert_eq!(
            s.sample(SensorRole::Foot, 0.0).unwrap().1,
            [0.0, 0.0, 0.0, 1.0]
        );
        assert!(
            err(r#"{"t":0,"sensor":"foot","p":[0,0,0.5],"q":[0,0,0,1.2]}"#)
                .contains("unit quaternion")
        );
    }

    #[test]
    fn bad_tracker_lines_say_what_is_wrong() {
        let cases = [
            (
                r#"{"t":0,"sensor":"nose","p":[0,0,0]}"#,
                "unknown sensor \"nose\" (sensors: left_index, left_thumb, right_index",
            ),
            (
                r#"{"t":0,"sensor":3,"p":[0,0,0]}"#,
                "\"sensor\" takes a sensor name",
            ),
            (r#"{"sensor":"foot","p":[0,0,0]}"#, "needs its own \"t\""),
            (r#"{"t":-1,"sensor":"foot","p":[0,0,0]}"#, "≥ 0"),
            (
                r#"{"t":0,"sensor":"foot","p":[0,0]}"#,
                "\"p\" must be a list of 3 finite numbers",
            ),
            (
                r#"{"t":0,"sensor":"foot","p":[0,"a",0]}"#,
                "\"p\" must be a list of 3",
            ),
            (
                r#"{"t":0,"sensor":"foot","p":[0,0,0],"q":[0,0,1]}"#,
                "\"q\" must be a list of 4",
            ),
            (
                r#"{"t":0,"sensor":"foot","p":[0,0,0],"q":[0,0,0,0]}"#,
                "unit quaternion",
            ),
            (
                r#"{"t":0,"sensor":"foot","p":[0,0,0],"lost":true}"#,
                "takes no \"lost\"",
            ),
            (r#"{"t":0,"sensor":"foot","q":[0,0,0,1]}"#, "add its \"p\""),
            (
                r#"{"t":0,"sensor":"foot"}"#,
                "needs \"p\" (a keyframe) or one of lost",
            ),
            (
                r#"{"t":0,"sensor":"foot","lost":true,"flip":true}"#,
                "one flag per sensor line",
            ),
            (
                r#"{"t":0,"sensor":"foot","freeze":1}"#,
                "\"freeze\" takes true or false, got 1",
            ),
            (
                r#"{"t":0,"sensor":"foot","found":"yes"}"#,
                "\"found\" takes true or false",
            ),
            (
                r#"{"t":0,"sensor":"foot","flip":null}"#,
                "\"flip\" takes true or false",
            ),
            (
                r#"{"t":0,"sensor":"foot","p":[0,0,0],"value":1}"#,
                "unknown key \"value\" in a sensor line",
            ),
            (
                r#"{"t":0,"sensor":"foot","wrench":"/a"}"#,
                "one event per line",
            ),
            (
                r#"{"t":0,"wrench":"ft","force":[0,0,0]}"#,
                "absolute topic name",
            ),
            (
                r#"{"t":0,"wrench":"/ft"}"#,
                "\"force\" must be a list of 3 finite numbers, got nothing",
            ),
            (
                r#"{"t":0,"wrench":"/ft","force":[0,0,0],"torque":[1]}"#,
                "\"torque\" must be a list of 3",
            ),
            (
                r#"{"t":0,"wrench":"/ft","force":[0,0,0],"p":[1,2,3]}"#,
                "unknown key \"p\" in a wrench line",
            ),
        ];
        for (line, want) in cases {
            let e = err(line);
            assert!(e.contains(want), "{line}: {e}");
        }
        // Good ones: found:true is lost:false, torque defaults to zero.
        let Value::Object(o) =
            serde_json::from_str(r#"{"t":2,"sensor":"foot","found":true}"#).unwrap()
        else {
            panic!()
        };
        assert!(matches!(
            parse_line(&o, 4),
            Ok(TrackerLine::Flag(SensorEvent {
                flag: SensorFlag::Lost(false),
                line: 4,
                ..
            }))
        ));
        let Value::Object(o) =
            serde_json::from_str(r#"{"t":2,"wrench":"/ft","force":[0,0,-6.5]}"#).unwrap()
        else {
            panic!()
        };
        let Ok(TrackerLine::Wrench(w)) = parse_line(&o, 1) else {
            panic!()
        };
        assert_eq!((w.force, w.torque), ([0.0, 0.0, -6.5], [0.0; 3]));
    }

    fn still(extra: &str) -> TrackerScript {
        script(&format!(
            "{{\"t\":0,\"sensor\":\"right_index\",\"p\":[0.3,-0.2,1.1]}}\n{extra}"
        ))
    }

    /// Plays until `t` (inclusive) and returns the state at `t`.
    fn state_at(p: &mut TrackerPlayer, t: f64) -> SensorState {
        p.advance(t);
        p.snapshot(t).get(RI).unwrap().state
    }

    #[test]
    fn a_lost_sensor_goes_stale_after_150_ms_and_lost_after_1_s() {
        let mut p = TrackerPlayer::new(
            still(r#"{"t":1,"sensor":"right_index","lost":true}"#),
            HealthConfig::default(),
        );
        assert_eq!(state_at(&mut p, 0.5), SensorState::Ok);
        // The last sample is at t = 119/120 (1.0 applies lost first).
        let last = 119.0 / 120.0;
        assert_eq!(state_at(&mut p, last + 0.149), SensorState::Ok);
        assert_eq!(state_at(&mut p, last + 0.151), SensorState::Stale);
        assert_eq!(state_at(&mut p, last + 0.999), SensorState::Stale);
        assert_eq!(state_at(&mut p, last + 1.001), SensorState::Lost);
        assert_eq!(p.bank().sensor(RI).unwrap().reading(2.0).count, 120);
    }

    #[test]
    fn found_brings_a_lost_sensor_back() {
        let mut p = TrackerPlayer::new(
            still(
                "{\"t\":0.5,\"sensor\":\"right_index\",\"lost\":true}\n{\"t\":0.75,\"sensor\":\"right_index\",\"found\":true}",
            ),
            HealthConfig::default(),
        );
        let mut gap = Vec::new();
        for _ in 0..120 {
            let (t, out) = p.next_sample();
            if out[RI.index()].is_none() {
                gap.push(t);
            }
        }
        assert_eq!(gap.len(), 30, "0.5 ≤ t < 0.75 at 120 Hz");
        assert_eq!((gap[0], gap[29]), (0.5, 89.0 / 120.0));
    }

    #[test]
    fn a_frozen_sensor_repeats_its_sample_and_is_frozen_after_12() {
        let mut p = TrackerPlayer::new(
            still(
                "{\"t\":0.5,\"sensor\":\"right_index\",\"freeze\":true}\n{\"t\":1.0,\"sensor\":\"right_index\",\"freeze\":false}",
            ),
            HealthConfig::default(),
        );
        p.advance(0.5 - 1e-6);
        assert_eq!(p.snapshot(0.5).get(RI).unwrap().state, SensorState::Ok);
        let mut frozen = Vec::new();
        for i in 0..12 {
            let (t, out) = p.next_sample();
            frozen.push(out[RI.index()].unwrap());
            let want = if i < 11 {
                SensorState::Ok
            } else {
                SensorState::Frozen
            };
            assert_eq!(p.snapshot(t).get(RI).unwrap().state, want, "sample {i}");
        }
        assert!(frozen.iter().all(|f| f == &frozen[0]), "bit-identical");
        assert_eq!(state_at(&mut p, 0.99), SensorState::Frozen);
        assert_eq!(
            state_at(&mut p, 1.0),
            SensorState::Ok,
            "freeze:false ends it"
        );
    }

    #[test]
    fn a_flipped_sensor_is_flipped_on_its_first_flipped_sample() {
        let mut p = TrackerPlayer::new(
            still(
                "{\"t\":0.5,\"sensor\":\"right_index\",\"flip\":true}\n{\"t\":0.8,\"sensor\":\"right_index\",\"flip\":false}",
            ),
            HealthConfig::default(),
        );
        assert_eq!(state_at(&mut p, 0.5 - 1e-6), SensorState::Ok);
        let (t, out) = p.next_sample();
        assert_eq!(t, 0.5);
        let (pp, q) = out[RI.index()].unwrap();
        assert!((pp[2] + 1.1).abs() < 0.005, "z negated: {pp:?}");
        assert!(q[3] > 0.99 && q[0].abs() < 0.01);
        assert_eq!(p.snapshot(t).get(RI).unwrap().state, SensorState::Flipped);
        assert_eq!(state_at(&mut p, 0.79), SensorState::Flipped);
        assert_eq!(state_at(&mut p, 0.8), SensorState::Ok, "flipped back");
        // Without noise the flip is exactly pose_pub's: z and q's x, y negated.
        let mut p = TrackerPlayer::new(
            script(
                "{\"t\":0,\"sensor\":\"foot\",\"p\":[0.1,0.2,0.3],\"q\":[0.1,0.2,0.3,0.9273618495495703]}\n{\"t\":0,\"sensor\":\"foot\",\"flip\":true}",
            ),
            HealthConfig::default(),
        )
        .with_noise(0.0);
        let (_, out) = p.next_sample();
        let (pp, q) = out[SensorRole::Foot.index()].unwrap();
        let (p0, q0) = p.script().sample(SensorRole::Foot, 0.0).unwrap();
        assert_eq!(pp, [p0[0], p0[1], -p0[2]]);
        assert_eq!(q, [-q0[0], -q0[1], q0[2], q0[3]]);
    }

    #[test]
    fn noise_keeps_a_still_sensor_ok_and_is_the_same_every_run() {
        let run = || {
            let mut p = TrackerPlayer::new(still(""), HealthConfig::default());
            let mut states = Vec::new();
            let mut samples = Vec::new();
            for _ in 0..600 {
                let (t, out) = p.next_sample();
                states.push(p.snapshot(t).get(RI).unwrap().state);
                samples.push(out[RI.index()].unwrap());
            }
            (states, samples)
        };
        let (states, samples) = run();
        assert!(states.iter().all(|s| *s == SensorState::Ok));
        assert!(samples.windows(2).all(|w| w[0] != w[1]), "no two alike");
        let (p0, _) = still("").sample(RI, 0.0).unwrap();
        let sd = (samples
            .iter()
            .map(|s| (s.0[0] - p0[0]).powi(2))
            .sum::<f64>()
            / samples.len() as f64)
            .sqrt();
        assert!((0.0004..0.0006).contains(&sd), "σ ≈ 0.5 mm: {sd}");
        assert!(samples
            .iter()
            .all(|s| near(&s.1, &[0.0, 0.0, 0.0, 1.0], 0.005)));
        assert_eq!(run().1, samples, "fixed seed");
    }

    #[test]
    fn flags_fold_in_time_order() {
        let s = still(
            "{\"t\":2,\"sensor\":\"right_index\",\"found\":true}\n{\"t\":1,\"sensor\":\"right_index\",\"lost\":true}\n{\"t\":1,\"sensor\":\"right_index\",\"freeze\":true}",
        );
        assert_eq!(s.flags_at(RI, 0.5), SensorFlags::default());
        assert!(s.flags_at(RI, 1.0).lost && s.flags_at(RI, 1.0).frozen);
        assert!(!s.flags_at(RI, 2.0).lost && s.flags_at(RI, 2.0).frozen);
        assert_eq!(s.last_t(), Some(2.0));
        assert_eq!(s.roles(), vec![RI]);
    }
}
