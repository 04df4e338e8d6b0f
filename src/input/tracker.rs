//! 6-DoF tracker sensors (SPEC §6): the latest sample of each sensor with its receipt time, and its
//! health — the faults G4 met (§5.1.2): stale (no sample for `tracker.stale_s`), lost (silent for
//! `tracker.lost_s`, or never heard), frozen (`tracker.frozen_samples` bit-identical samples in a row:
//! a lost radio link keeps repeating the last pose) and flipped (z jumps to ≈ −z with x and y
//! continuous: the magnetic hemisphere). Sources (headless scripts, ROS `PoseStamped`) push samples
//! into a [`TrackerBank`]; the control loop reads a [`TrackerSnapshot`] once per tick. The bank also
//! keeps what reached it since the last snapshot ([`BankLog`]: every sample and tap command, in order):
//! the input log stores it, so `untether resim` judges the sensors again under a changed config.

use crate::input::gesture::{TapConfig, TapPhase, TapRoutine, TapTemplate};
use crate::teleop::config::{GestureConfig, TrackerConfig};
use crate::teleop::{
    SensorReading, SensorRole, SensorState, TapCommand, TapOutcome, TapRefusal, TapStatus,
    TrackerSnapshot,
};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// The thresholds of the health checks (from `[tracker]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthConfig {
    pub stale_s: f64,
    pub lost_s: f64,
    pub frozen_samples: u32,
    pub flip_min_z: f64,
    pub flip_tolerance: f64,
}

impl HealthConfig {
    pub fn from_config(t: &TrackerConfig) -> HealthConfig {
        HealthConfig {
            stale_s: t.stale_s,
            lost_s: t.lost_s,
            frozen_samples: t.frozen_samples,
            flip_min_z: t.flip_min_z,
            flip_tolerance: t.flip_tolerance,
        }
    }
}

impl Default for HealthConfig {
    fn default() -> Self {
        HealthConfig::from_config(&TrackerConfig::default())
    }
}

/// One sensor: its latest sample and the running fault checks.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorHealth {
    cfg: HealthConfig,
    /// Receipt time, position, orientation [x, y, z, w] of the latest accepted sample.
    last: Option<(f64, [f64; 3], [f64; 4])>,
    count: u64,
    /// Samples refused (not finite, or not a rotation).
    rejected: u64,
    /// Length of the current run of bit-identical samples (1 = the latest differs from the one before).
    identical: u32,
    flipped: bool,
    /// Receipt times within the last second, for the rate.
    recent: VecDeque<f64>,
}

impl SensorHealth {
    pub fn new(cfg: HealthConfig) -> SensorHealth {
        SensorHealth {
            cfg,
            last: None,
            count: 0,
            rejected: 0,
            identical: 0,
            flipped: false,
            recent: VecDeque::new(),
        }
    }

    /// A sample that arrived at `t` (the loop's clock). A non-finite position or a quaternion far from
    /// unit length is refused (counted, not used); a good quaternion is normalised.
    pub fn push(&mut self, t: f64, p: [f64; 3], q: [f64; 4]) {
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !t.is_finite() || p.iter().any(|v| !v.is_finite()) || !(0.5..=1.5).contains(&n) {
            self.rejected += 1;
            return;
        }
        let q = q.map(|v| v / n);
        if let Some((_, p0, q0)) = self.last {
            let same = p.iter().zip(p0).all(|(a, b)| a.to_bits() == b.to_bits())
                && q.iter().zip(q0).all(|(a, b)| a.to_bits() == b.to_bits());
            self.identical = if same {
                self.identical.saturating_add(1)
            } else {
                1
            };
            // A hemisphere flip (or the flip back): z changes sign in one sample while x and y stay.
            let tol = self.cfg.flip_tolerance;
            let sign_jump = p0[2].abs() >= self.cfg.flip_min_z
                && (p[2] + p0[2]).abs() <= tol
                && (p[0] - p0[0]).abs() <= tol
                && (p[1] - p0[1]).abs() <= tol;
            if sign_jump {
                self.flipped = !self.flipped;
            }
        } else {
            self.identical = 1;
        }
        self.last = Some((t, p, q));
        self.count += 1;
        self.recent.push_back(t);
        while self.recent.front().is_some_and(|&f| f <= t - 1.0) {
            self.recent.pop_front();
        }
    }

    /// The state at `now`: lost, stale, flipped, frozen, else ok (in that order).
    pub fn state(&self, now: f64) -> SensorState {
        let Some((t, ..)) = self.last else {
            return SensorState::Lost;
        };
        let age = now - t;
        if !(age <= self.cfg.lost_s) {
            SensorState::Lost
        } else if age > self.cfg.stale_s {
            SensorState::Stale
        } else if self.flipped {
            SensorState::Flipped
        } else if self.identical >= self.cfg.frozen_samples {
            SensorState::Frozen
        } else {
            SensorState::Ok
        }
    }

    pub fn reading(&self, now: f64) -> SensorReading {
        let (p, q, age) = match self.last {
            Some((t, p, q)) => (p, q, (now - t).max(0.0)),
            None => ([0.0; 3], [0.0, 0.0, 0.0, 1.0], f64::INFINITY),
        };
        let rate_hz = self.recent.iter().filter(|&&t| t > now - 1.0).count() as f64;
        SensorReading {
            p,
            q,
            state: self.state(now),
            age,
            rate_hz,
            count: self.count,
        }
    }

    /// Samples refused as malformed so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

/// The foot-tap detector (`input::gesture`) run on the foot's samples as they arrive (at the sensor
/// rate, off the control loop's budget: on the DDS thread for ROS, in the script player for scripts).
/// While the foot sensor is not healthy (a gap longer than `stale_s`, frozen, flipped) every sample
/// resets the detector: nothing fires, a recording in progress is spoilt.
#[derive(Debug, Clone, PartialEq)]
pub struct FootTap {
    routine: TapRoutine,
    status: TapStatus,
    /// A template that just passed its test, for the operator file (taken by `take_template`).
    passed: Option<TapTemplate>,
    healthy: bool,
}

impl FootTap {
    /// The gesture's tunables from `[gesture]` (the rest are `TapConfig`'s defaults).
    pub fn config(g: &GestureConfig) -> TapConfig {
        TapConfig {
            threshold: g.threshold,
            min_peak_to_peak_m: g.min_peak_to_peak_m,
            refractory_s: g.refractory_s,
            ..TapConfig::default()
        }
    }

    /// A detector; with a saved (tested) template it is operational at once.
    pub fn new(cfg: TapConfig, template: Option<TapTemplate>) -> FootTap {
        let routine = match template {
            Some(t) => TapRoutine::with_template(cfg, t, true),
            None => TapRoutine::new(cfg),
        };
        let mut f = FootTap {
            routine,
            status: TapStatus::default(),
            passed: None,
            healthy: false,
        };
        f.refresh();
        f
    }

    fn refresh(&mut self) {
        self.status.routine = match self.routine.phase() {
            TapPhase::NoTemplate => crate::teleop::TapRoutine::NoTemplate,
            TapPhase::Recording { .. } => crate::teleop::TapRoutine::Recording,
            TapPhase::Untested => crate::teleop::TapRoutine::Untested,
            TapPhase::Testing { .. } => crate::teleop::TapRoutine::Testing,
            TapPhase::Operational => crate::teleop::TapRoutine::Operational,
        };
        self.status.score = match self.routine.phase() {
            // The test shows the best score so far: what decides it.
            TapPhase::Testing { best, .. } => best,
            _ => self.routine.score(),
        };
        self.status.template_samples = self.routine.template().map_or(0, |t| t.samples.len());
    }

    fn outcome(&mut self, o: TapOutcome) {
        self.status.outcome = Some(o);
        self.status.outcome_seq += 1;
    }

    /// One foot sample; `healthy` = the foot sensor is fresh and ok after it.
    fn push(&mut self, t: f64, p: [f64; 3], q: [f64; 4], healthy: bool) {
        self.healthy = healthy;
        if !healthy {
            self.routine.reset();
        } else if let Some(ev) = self.routine.push(t, p, q) {
            self.status.detections += 1;
            self.status.last_detection = Some(ev.t);
            self.status.score = ev.score;
        }
        self.refresh();
    }

    /// A record / test command at `now`.
    pub fn command(&mut self, cmd: TapCommand, now: f64) {
        match cmd {
            TapCommand::StartRecord => self.routine.start_record(now),
            TapCommand::StopRecord => match self.routine.finish_record(now) {
                Ok(t) => self.outcome(TapOutcome::Recorded {
                    samples: t.samples.len(),
                    seconds: t.duration(),
                }),
                Err(r) => self.outcome(TapOutcome::Refused { why: r.kind }),
            },
            TapCommand::StartTest => {
                if self.routine.start_test(now).is_err() {
                    self.outcome(TapOutcome::Refused {
                        why: TapRefusal::NoTemplate,
                    });
                }
            }
            TapCommand::StopTest => {
                if let Ok(r) = self.routine.finish_test(now) {
                    if r.passed {
                        self.passed = self.routine.template().cloned();
                    }
                    self.outcome(TapOutcome::Tested {
                        best: r.best_score,
                        passed: r.passed,
                    });
                }
            }
        }
        self.refresh();
    }

    /// The status, `enabled` as of `foot_ok` (the foot's state now).
    pub fn status(&self, foot_ok: bool) -> TapStatus {
        TapStatus {
            enabled: foot_ok && self.healthy && self.status.template_samples > 0,
            ..self.status
        }
    }

    /// The template that last passed its test, once (to save it in the operator file).
    pub fn take_template(&mut self) -> Option<TapTemplate> {
        self.passed.take()
    }
}

/// One thing that reached a bank, as the input log keeps it (JSON: `{"sample":["foot",t,[x,y,z],
/// [qx,qy,qz,qw]]}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BankEvent {
    /// A sample of a tracked role: receipt time, position, quaternion [x, y, z, w].
    Sample(SensorRole, f64, [f64; 3], [f64; 4]),
    /// A sample with a non-finite value (the health check refuses it; JSON has no NaN).
    Bad(SensorRole, f64),
    /// A tap-detector routine command and its time.
    Tap(TapCommand, f64),
    /// The foot-tap detector was set up here (a re-run sets up its own, from its `[gesture]`).
    TapSetup,
}

/// What reached a bank since the last snapshot, and the time that snapshot was judged at: replayed
/// into a fresh bank (`TrackerBank::replay`), it gives the same snapshot under the same thresholds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BankLog {
    pub now: f64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<BankEvent>,
}

/// A bank not read for this many events forgets the oldest (no loop is reading it: ~100 s of five
/// sensors at 120 Hz).
const MAX_EVENTS: usize = 1 << 16;

/// The sensors of one source, by role (a role not configured reads as `None` in the snapshot), and
/// the foot-tap detector when the foot is one of them and a `[gesture]` was given (`with_tap`).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerBank {
    sensors: [Option<SensorHealth>; 8],
    tap: Option<FootTap>,
    /// Since the last `snapshot_logged`.
    events: VecDeque<BankEvent>,
}

impl TrackerBank {
    pub fn new(roles: &[SensorRole], cfg: HealthConfig) -> TrackerBank {
        let mut sensors: [Option<SensorHealth>; 8] = Default::default();
        for r in roles {
            sensors[r.index()] = Some(SensorHealth::new(cfg));
        }
        TrackerBank {
            sensors,
            tap: None,
            events: VecDeque::new(),
        }
    }

    /// Runs the foot-tap detector on the foot's samples (no foot role: nothing to run).
    pub fn set_tap(&mut self, cfg: TapConfig, template: Option<TapTemplate>) {
        if self.sensors[SensorRole::Foot.index()].is_some() {
            self.tap = Some(FootTap::new(cfg, template));
            self.note(BankEvent::TapSetup);
        }
    }

    /// A record / test command for the tap detector (ignored without one).
    pub fn tap_command(&mut self, cmd: TapCommand, now: f64) {
        if let Some(t) = self.tap.as_mut() {
            t.command(cmd, now);
            self.note(BankEvent::Tap(cmd, now));
        }
    }

    fn note(&mut self, e: BankEvent) {
        if self.events.len() >= MAX_EVENTS {
            self.events.pop_front();
        }
        self.events.push_back(e);
    }

    /// The template that last passed its test, once.
    pub fn take_tap_template(&mut self) -> Option<TapTemplate> {
        self.tap.as_mut().and_then(FootTap::take_template)
    }

    /// The roles this bank tracks, in `SensorRole::ALL` order.
    pub fn roles(&self) -> Vec<SensorRole> {
        SensorRole::ALL
            .into_iter()
            .filter(|r| self.sensors[r.index()].is_some())
            .collect()
    }

    /// A sample for `role` (ignored when the role is not tracked).
    pub fn push(&mut self, role: SensorRole, t: f64, p: [f64; 3], q: [f64; 4]) {
        if self.sensors[role.index()].is_some() {
            let finite = t.is_finite() && p.iter().chain(&q).all(|v| v.is_finite());
            self.note(if finite {
                BankEvent::Sample(role, t, p, q)
            } else {
                BankEvent::Bad(role, t)
            });
        }
        if let Some(h) = self.sensors[role.index()].as_mut() {
            // A gap longer than stale_s before this sample: the window would span it.
            let gap = h.last.is_none_or(|(t0, ..)| !(t - t0 <= h.cfg.stale_s));
            let rejected = h.rejected;
            h.push(t, p, q);
            if role == SensorRole::Foot {
                if let Some(tap) = self.tap.as_mut() {
                    let healthy = !gap && h.rejected == rejected && h.state(t) == SensorState::Ok;
                    tap.push(t, p, q, healthy);
                }
            }
        }
    }

    pub fn sensor(&self, role: SensorRole) -> Option<&SensorHealth> {
        self.sensors[role.index()].as_ref()
    }

    /// The snapshot at `now`, and what reached the bank since the last one (for the input log).
    pub fn snapshot_logged(&mut self, now: f64) -> (TrackerSnapshot, BankLog) {
        let log = BankLog {
            now,
            events: self.events.drain(..).collect(),
        };
        (self.snapshot(now), log)
    }

    /// Plays `log` into this bank (a fresh one with the roles of the logged session, and the re-run's
    /// thresholds) and returns its snapshot at the logged time. `tap`: the detector a `TapSetup`
    /// event sets up (the re-run's `[gesture]` and the session's starting template); None leaves it
    /// out.
    pub fn replay(
        &mut self,
        log: &BankLog,
        tap: Option<&(TapConfig, Option<TapTemplate>)>,
    ) -> TrackerSnapshot {
        for e in &log.events {
            match e {
                BankEvent::Sample(r, t, p, q) => self.push(*r, *t, *p, *q),
                BankEvent::Bad(r, t) => self.push(*r, *t, [f64::NAN; 3], [0.0, 0.0, 0.0, 1.0]),
                BankEvent::Tap(c, t) => self.tap_command(*c, *t),
                BankEvent::TapSetup => {
                    if let Some((cfg, template)) = tap {
                        self.set_tap(*cfg, template.clone());
                    }
                }
            }
        }
        self.events.clear();
        self.snapshot(log.now)
    }

    pub fn snapshot(&self, now: f64) -> TrackerSnapshot {
        TrackerSnapshot {
            sensors: std::array::from_fn(|i| self.sensors[i].as_ref().map(|h| h.reading(now))),
            tap: self.tap.as_ref().map(|t| {
                let foot = self.sensors[SensorRole::Foot.index()].as_ref();
                t.status(foot.is_some_and(|h| h.state(now) == SensorState::Ok))
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const Q: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

    fn feed(h: &mut SensorHealth, from: usize, n: usize, f: impl Fn(usize) -> [f64; 3]) -> f64 {
        let mut t = 0.0;
        for k in from..from + n {
            t = k as f64 / 120.0;
            h.push(t, f(k), Q);
        }
        t
    }

    #[test]
    fn a_moving_sensor_is_ok_then_stale_then_lost() {
        let mut h = SensorHealth::new(HealthConfig::default());
        assert_eq!(h.state(0.0), SensorState::Lost, "never heard");
        let t = feed(&mut h, 0, 240, |k| [0.3, 0.0, 1.0 + k as f64 * 1e-4]);
        let r = h.reading(t);
        assert_eq!(r.state, SensorState::Ok);
        assert!((r.rate_hz - 120.0).abs() <= 1.0, "{}", r.rate_hz);
        assert_eq!(h.state(t + 0.149), SensorState::Ok);
        assert_eq!(h.state(t + 0.151), SensorState::Stale);
        assert_eq!(h.state(t + 1.01), SensorState::Lost);
    }

    #[test]
    fn twelve_identical_samples_are_frozen_eleven_are_not() {
        let mut h = SensorHealth::new(HealthConfig::default());
        let t = feed(&mut h, 0, 10, |k| [0.3, 0.0, 1.0 + k as f64 * 1e-4]);
        // The last distinct sample starts the run: 10 more identical ones make 11.
        let t = feed(&mut h, 10, 10, |_| [0.3, 0.0, 1.0 + 9e-4]).max(t);
        assert_eq!(h.state(t), SensorState::Ok);
        h.push(t + 1.0 / 120.0, [0.3, 0.0, 1.0 + 9e-4], Q);
        assert_eq!(h.state(t + 1.0 / 120.0), SensorState::Frozen);
        // Moving again ends it.
        h.push(t + 2.0 / 120.0, [0.3, 0.0, 1.001], Q);
        assert_eq!(h.state(t + 2.0 / 120.0), SensorState::Ok);
    }

    #[test]
    fn a_hemisphere_flip_is_detected_and_so_is_the_flip_back() {
        let mut h = SensorHealth::new(HealthConfig::default());
        let t = feed(&mut h, 0, 60, |k| [0.3, 0.1, 0.5 + k as f64 * 1e-4]);
        let z = 0.5 + 59.0 * 1e-4;
        h.push(t + 0.008, [0.3, 0.1, -z], Q);
        assert_eq!(h.state(t + 0.008), SensorState::Flipped);
        h.push(t + 0.016, [0.3005, 0.1, -z - 1e-4], Q);
        assert_eq!(h.state(t + 0.016), SensorState::Flipped, "still flipped");
        h.push(t + 0.024, [0.301, 0.1, z + 2e-4], Q);
        assert_eq!(h.state(t + 0.024), SensorState::Ok, "flipped back");
        // Near z = 0 a sign change is ordinary motion, not a flip.
        let mut h = SensorHealth::new(HealthConfig::default());
        h.push(0.0, [0.3, 0.1, 0.01], Q);
        h.push(0.008, [0.3, 0.1, -0.01], Q);
        assert_eq!(h.state(0.008), SensorState::Ok);
        // A z jump with x moving far is not a flip either (it would be a jump: not a hemisphere).
        let mut h = SensorHealth::new(HealthConfig::default());
        h.push(0.0, [0.3, 0.1, 0.5], Q);
        h.push(0.008, [0.5, 0.1, -0.5], Q);
        assert_eq!(h.state(0.008), SensorState::Ok);
    }

    #[test]
    fn malformed_samples_are_refused_and_the_quaternion_normalised() {
        let mut h = SensorHealth::new(HealthConfig::default());
        h.push(0.0, [f64::NAN, 0.0, 0.0], Q);
        h.push(0.0, [0.0; 3], [0.0; 4]);
        assert_eq!((h.rejected(), h.reading(0.0).count), (2, 0));
        h.push(0.0, [0.0; 3], [0.0, 0.0, 0.0, 1.2]);
        let r = h.reading(0.0);
        assert_eq!((r.count, r.q), (1, Q));
    }

    #[test]
    fn a_bank_reports_only_its_roles() {
        let mut b = TrackerBank::new(
            &[SensorRole::RightIndex, SensorRole::RightThumb],
            HealthConfig::default(),
        );
        b.push(SensorRole::RightIndex, 0.0, [0.3, 0.0, 1.0], Q);
        b.push(SensorRole::Foot, 0.0, [0.3, 0.0, 1.0], Q);
        let s = b.snapshot(0.01);
        assert_eq!(s.ok(SensorRole::RightIndex).map(|r| r.count), Some(1));
        assert_eq!(
            s.get(SensorRole::RightThumb).map(|r| r.state),
            Some(SensorState::Lost)
        );
        assert!(s.get(SensorRole::Foot).is_none());
        assert_eq!(
            b.roles(),
            vec![SensorRole::RightIndex, SensorRole::RightThumb]
        );
    }

    /// What a bank logs, played into a fresh one through JSON, gives every snapshot bit for bit:
    /// samples, a malformed one, a gap, a freeze, the tap detector's setup and commands. Played with a
    /// tighter threshold it judges differently.
    #[test]
    fn a_bank_log_replays_into_the_same_snapshots_and_a_new_threshold_judges_again() {
        let roles = [SensorRole::RightIndex, SensorRole::Foot];
        let mut live = TrackerBank::new(&roles, HealthConfig::default());
        let mut logs = Vec::new();
        let mut snaps = Vec::new();
        let mut t = 0.0;
        for tick in 0..150u32 {
            let now = tick as f64 * 0.02;
            if tick == 5 {
                live.set_tap(TapConfig::default(), None);
            }
            if tick == 20 {
                live.tap_command(TapCommand::StartRecord, now);
            }
            if tick == 90 {
                live.tap_command(TapCommand::StopRecord, now);
            }
            while t <= now {
                let k = (t * 120.0).round();
                // Silent 1.0–1.1 s (a gap under stale_s), frozen 2.0–2.3 s, one NaN at 0.5 s.
                if !(1.0..1.1).contains(&t) {
                    let z = if (2.0..2.3).contains(&t) {
                        1.0
                    } else {
                        1.0 + 0.02 * (k * 0.3).sin()
                    };
                    let x = if (0.5..0.505).contains(&t) {
                        f64::NAN
                    } else {
                        0.3
                    };
                    live.push(SensorRole::RightIndex, t, [x, 0.0, z], Q);
                    live.push(
                        SensorRole::Foot,
                        t,
                        [0.1, 0.2, 0.05 + 0.03 * (k * 0.2).sin()],
                        Q,
                    );
                }
                t += 1.0 / 120.0;
            }
            let (snap, log) = live.snapshot_logged(now);
            snaps.push(snap);
            logs.push(serde_json::to_string(&log).unwrap());
        }
        assert!(
            logs.iter().any(|l| l.contains("\"bad\"")),
            "the NaN sample is logged as bad"
        );
        assert!(logs.iter().any(|l| l.contains("tap_setup")));
        let tap = (TapConfig::default(), None);
        let mut again = TrackerBank::new(&roles, HealthConfig::default());
        for (i, l) in logs.iter().enumerate() {
            let log: BankLog = serde_json::from_str(l).unwrap();
            assert_eq!(again.replay(&log, Some(&tap)), snaps[i], "tick {i}");
        }
        assert_eq!(again, live, "the banks end in the same state");
        // The gap at 1.0–1.1 s is stale under stale_s = 0.05 (and not under the default 0.15).
        let tight = HealthConfig {
            stale_s: 0.05,
            ..HealthConfig::default()
        };
        let mut judged = TrackerBank::new(&roles, tight);
        let states: Vec<SensorState> = logs
            .iter()
            .map(|l| {
                let log: BankLog = serde_json::from_str(l).unwrap();
                judged
                    .replay(&log, Some(&tap))
                    .get(SensorRole::RightIndex)
                    .unwrap()
                    .state
            })
            .collect();
        assert!(snaps[52..55]
            .iter()
            .all(|s| s.get(SensorRole::RightIndex).unwrap().state != SensorState::Stale));
        assert!(states[52..55].contains(&SensorState::Stale), "{states:?}");
    }
}
