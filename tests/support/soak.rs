//! The safety soak: random operator scripts with random injected faults, run through the real control
//! loop (core, input merge, simulated robot on the simulated clock), with every tick checked against the
//! rules that must hold on a real robot: no commanded joint outside the buffered limits, no joint step
//! above the velocity limit times the tick, no contact between the arms, the command never far ahead of
//! the measured joints, nothing non-finite. Used by `tests/suite/safety.rs` (10⁵ ticks per run) and by
//! `cargo bench --bench safety_soak` (10⁶). Self-contained: the bench includes this file by path.

use std::sync::{Arc, Mutex};
use untether::input::script::{ScriptDevice, ScriptEvent, SimFault, TimedEvent};
use untether::input::tracker::{HealthConfig, TrackerBank};
use untether::input::{DeviceState, DeviceStatus, InputDevice};
use untether::kinematics::body::{arm_capsules, clearance};
use untether::kinematics::ArmModel;
use untether::robot::sim::SimParams;
use untether::robot::{CameraMode, SimRobot};
use untether::runtime::{spawn, ExitReason, RuntimeParts, SimClock, TickObserver, TickView};
use untether::teleop::config::TrackerMapping;
use untether::teleop::{
    ArmCalibration, ArmSelection, Axis, Button, CoreAction, InputMode, InputSnapshot, SensorRole,
    Side, TeleopConfig,
};

/// A small deterministic generator (xorshift64*): a failing seed reproduces exactly.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    pub fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.below(xs.len())]
    }
}

const BUTTONS: [Button; 10] = [
    Button::L1,
    Button::R1,
    Button::L2,
    Button::R2,
    Button::Triangle,
    Button::Cross,
    Button::DpadUp,
    Button::DpadDown,
    Button::Options,
    Button::Share,
];

/// A random script of about `seconds`: sticks, buttons, one-shot actions (home, sleep, stop/resume),
/// lost and stalled input, and simulated faults (blocked and limp arms, stale joint states, grasps).
pub fn random_script(seed: u64, seconds: f64) -> Vec<TimedEvent> {
    let mut r = Rng::new(seed);
    let mut out = Vec::new();
    let mut t = 0.0;
    let mut line = 0;
    let mut push = |t: f64, event: ScriptEvent| {
        line += 1;
        out.push(TimedEvent { t, event, line });
    };
    while t < seconds {
        t += 0.02 + 0.8 * r.unit() * r.unit();
        let side = r.pick(&Side::BOTH);
        let event = match r.below(100) {
            0..=34 => {
                let v = match r.below(4) {
                    0 => 0.0,
                    1 => r.pick(&[-1.0, 1.0]),
                    _ => 2.0 * r.unit() - 1.0,
                };
                ScriptEvent::Axis(r.pick(&Axis::ALL), v)
            }
            35..=49 => ScriptEvent::Press(r.pick(&BUTTONS)),
            50..=64 => ScriptEvent::Release(r.pick(&BUTTONS)),
            65..=71 => ScriptEvent::Action(r.pick(&[
                CoreAction::Home(ArmSelection::Both),
                CoreAction::Home(ArmSelection::Left),
                CoreAction::Sleep(ArmSelection::Both),
                CoreAction::Sleep(ArmSelection::Right),
                CoreAction::Stop,
                CoreAction::Resume,
                CoreAction::Resume,
                CoreAction::SpeedUp,
                CoreAction::SpeedUp,
                CoreAction::SpeedDown,
            ])),
            72..=74 => match r.below(3) {
                0 => ScriptEvent::Disconnect,
                1 => ScriptEvent::Stall,
                _ => ScriptEvent::Connect,
            },
            _ => ScriptEvent::Sim(match r.below(9) {
                0 => SimFault::Block(side),
                1 | 2 => SimFault::Unblock(side),
                3 => SimFault::TorqueOff(side),
                4 | 5 => SimFault::TorqueOn(side),
                6 => SimFault::StateStop,
                7 => SimFault::StateResume,
                _ => SimFault::Grasp {
                    side,
                    width: r.unit(),
                },
            }),
        };
        push(t, event);
    }
    // Leave the robot healthy at the end, so the session ends on a settled state.
    for side in Side::BOTH {
        push(t, ScriptEvent::Sim(SimFault::TorqueOn(side)));
        push(t, ScriptEvent::Sim(SimFault::Unblock(side)));
    }
    push(t, ScriptEvent::Sim(SimFault::StateResume));
    push(t + 0.5, ScriptEvent::End);
    out
}

/// What a soak saw.
#[derive(Debug, Clone, Default)]
pub struct SoakReport {
    pub ticks: u64,
    /// Largest commanded joint step as a fraction of (velocity limit · tick).
    pub worst_step_ratio: f64,
    /// Largest |commanded − measured| (rad) over fresh ticks.
    pub worst_lead: f64,
    /// Smallest surface distance between the two arms' capsules at the commanded joints (m).
    pub min_clearance: f64,
    /// Ticks the simulator reported the arms touching each other.
    pub arm_contacts: u64,
    /// Broken rules, each with the tick and the numbers (empty when all held).
    pub violations: Vec<String>,
    /// Ticks on which a tracker clutch was engaged (an arm followed a hand).
    pub clutch_ticks: u64,
}

struct Checker {
    cfg: TeleopConfig,
    arm: ArmModel,
    prev: Option<(f64, [[f64; 6]; 2])>,
    report: Arc<Mutex<SoakReport>>,
}

impl Checker {
    fn fail(&self, r: &mut SoakReport, text: String) {
        if r.violations.len() < 20 {
            r.violations.push(text);
        }
    }
}

impl TickObserver for Checker {
    fn on_tick(&mut self, v: &TickView) {
        let report = self.report.clone();
        let mut r = report.lock().unwrap();
        r.ticks += 1;
        if v.status.arms.iter().any(|a| a.clutch) {
            r.clutch_ticks += 1;
        }
        let q = [v.commands.arms[0].q, v.commands.arms[1].q];
        let lim = &self.arm.limits;
        // Inside the buffered limits; the one exception is an arm that is itself outside them (it fell
        // there, or started there): then the command never goes further out than the arm is or the last
        // command was, and moves back in (the slow recovery move).
        let outside = |x: f64, j: usize| {
            (lim.buffered_lower(j) - x)
                .max(x - lim.buffered_upper(j))
                .max(0.0)
        };
        for (i, qi) in q.iter().enumerate() {
            let qv = nalgebra::Vector6::from_column_slice(qi);
            if !qi.iter().all(|x| x.is_finite()) {
                self.fail(&mut r, format!("tick {}: arm {i} commanded {qi:?}", v.tick));
                continue;
            }
            if lim.within_buffered(&qv) {
                continue;
            }
            for j in 0..6 {
                let allowed = self
                    .prev
                    .map_or(0.0, |(_, p)| outside(p[i][j], j))
                    .max(v.robot.arms[i].map_or(0.0, |m| outside(m.q[j], j)));
                let urdf = qi[j] >= lim.lower[j] && qi[j] <= lim.upper[j];
                if !urdf || outside(qi[j], j) > allowed + 1e-9 {
                    self.fail(
                        &mut r,
                        format!("tick {}: arm {i} commanded {qi:?} outside the buffered limits (joint {j})", v.tick),
                    );
                }
            }
        }
        let (b, w) = (v.commands.base.v, v.commands.base.w);
        if !(b.is_finite() && w.is_finite()) {
            self.fail(&mut r, format!("tick {}: base command {b} {w}", v.tick));
        }
        if let Some((t0, q0)) = self.prev {
            let dt = (v.t - t0).max(1e-9);
            for i in 0..2 {
                for j in 0..6 {
                    // A step is measured from the previous command, or from where the arm is: a re-seed
                    // (the arm fell or was pushed, so the core holds where it is) jumps the *command* to
                    // the measured pose, which moves nothing. The servo moves from where it is.
                    let from_meas =
                        v.robot.arms[i].map_or(f64::INFINITY, |m| (q[i][j] - m.q[j]).abs());
                    let step = (q[i][j] - q0[i][j]).abs().min(from_meas);
                    let ratio = step / (lim.velocity[j] * dt);
                    r.worst_step_ratio = r.worst_step_ratio.max(ratio);
                    if ratio > 1.0 + 1e-6 {
                        self.fail(
                            &mut r,
                            format!(
                                "tick {}: arm {i} joint {j} stepped {:.4} rad in {dt:.3} s (to {:.4}, measured {:?}, ik {})",
                                v.tick,
                                q[i][j] - q0[i][j],
                                q[i][j],
                                v.robot.arms[i].map(|m| m.q[j]),
                                v.status.arms[i].ik.name()
                            ),
                        );
                    }
                }
            }
        }
        self.prev = Some((v.t, q));
        if !v.status.robot_stale {
            for (i, qi) in q.iter().enumerate() {
                if let Some(m) = v.robot.arms[i] {
                    let lead = (0..6).map(|j| (qi[j] - m.q[j]).abs()).fold(0.0, f64::max);
                    r.worst_lead = r.worst_lead.max(lead);
                    // A limp arm falls between two ticks; the command follows it a tick later.
                    if lead > self.cfg.safety.max_lead_rad + 0.1 {
                        self.fail(
                            &mut r,
                            format!(
                                "tick {}: arm {i} command leads the measurement by {lead:.3} rad",
                                v.tick
                            ),
                        );
                    }
                }
            }
        }
        let mounts = self.cfg.mounts.both();
        let radius = self.cfg.collision.link_radius;
        let caps: Vec<_> = (0..2)
            .map(|i| {
                arm_capsules(
                    &self.arm,
                    &mounts[i],
                    &q[i],
                    v.commands.arms[i].gripper,
                    radius,
                )
            })
            .collect();
        let d = clearance(&caps[0], &caps[1]).0;
        r.min_clearance = r.min_clearance.min(d);
        if d < 0.0 {
            self.fail(
                &mut r,
                format!("tick {}: commanded arms overlap by {:.3} m", v.tick, -d),
            );
        }
        if v.contacts.iter().any(|c| c == "left-right") {
            r.arm_contacts += 1;
            self.fail(
                &mut r,
                format!("tick {}: the simulator reports the arms touching", v.tick),
            );
        }
    }
}

/// Random 6-DoF hands for the tracker-mode soak: each hand wanders (up to ~0.8 m/s, faster than the
/// ramp, turning, pinching) at 120 Hz, and each sensor now and then goes lost, freezes (bit-identical
/// repeats) or flips its hemisphere (z negated) for a while — the faults G4 met, through the real
/// health checks (`input::tracker`).
pub struct TrackerWalk {
    rng: Rng,
    bank: TrackerBank,
    next_k: u64,
    /// Per hand: position, heading, pinch, velocity.
    hands: [([f64; 3], f64, f64, [f64; 3]); 2],
    /// Per sensor (index, thumb of each hand): the fault and until when (sample number).
    faults: [(u8, u64); 4],
    frozen: [Option<([f64; 3], [f64; 4])>; 4],
}

const PAIR: [SensorRole; 4] = [
    SensorRole::LeftIndex,
    SensorRole::LeftThumb,
    SensorRole::RightIndex,
    SensorRole::RightThumb,
];

impl TrackerWalk {
    pub fn new(seed: u64, cfg: &TeleopConfig) -> TrackerWalk {
        TrackerWalk {
            rng: Rng::new(seed ^ 0x5eed),
            bank: TrackerBank::new(&PAIR, HealthConfig::from_config(&cfg.tracker)),
            next_k: 0,
            hands: [
                ([0.3, 0.2, 1.1], 0.0, 0.05, [0.0; 3]),
                ([0.3, -0.2, 1.1], 0.0, 0.05, [0.0; 3]),
            ],
            faults: [(0, 0); 4],
            frozen: [None; 4],
        }
    }

    // Three coordinates of position and velocity together read best as one index.
    #[allow(clippy::needless_range_loop)]
    fn sample(&mut self, k: u64) {
        let t = k as f64 / 120.0;
        let dt = 1.0 / 120.0;
        for (h, hand) in self.hands.iter_mut().enumerate() {
            // A random walk in velocity, pulled back toward the start (the operator stays in front).
            let home = [0.3, if h == 0 { 0.2 } else { -0.2 }, 1.1];
            for a in 0..3 {
                let kick = (self.rng.unit() - 0.5) * 12.0 * dt;
                hand.3[a] = (hand.3[a] + kick - (hand.0[a] - home[a]) * 2.0 * dt).clamp(-0.8, 0.8);
                hand.0[a] += hand.3[a] * dt;
            }
            hand.1 += (self.rng.unit() - 0.5) * 0.2;
            hand.2 = (hand.2 + (self.rng.unit() - 0.5) * 0.004).clamp(0.0, 0.12);
        }
        for (i, role) in PAIR.iter().enumerate() {
            let (fault, until) = self.faults[i];
            if k >= until {
                // ~one fault per 20 s per sensor, lasting 0.05–1.5 s.
                self.faults[i] = if self.rng.below(2400) == 0 {
                    (
                        1 + self.rng.below(3) as u8,
                        k + 6 + self.rng.below(180) as u64,
                    )
                } else {
                    (0, 0)
                };
                self.frozen[i] = None;
            }
            let hand = &self.hands[i / 2];
            let (sy, cy) = (hand.1 * 0.5).sin_cos();
            let q = [0.0, 0.0, sy, cy];
            let off = if i % 2 == 0 {
                hand.2 / 2.0
            } else {
                -hand.2 / 2.0
            };
            let (s, c) = hand.1.sin_cos();
            let mut p = [hand.0[0] - s * off, hand.0[1] + c * off, hand.0[2]];
            match fault {
                1 => continue, // lost
                2 => {
                    let f = *self.frozen[i].get_or_insert((p, q));
                    self.bank.push(*role, t, f.0, f.1);
                    continue;
                }
                3 => p[2] = -p[2],
                _ => {}
            }
            self.bank.push(*role, t, p, q);
        }
    }
}

impl InputDevice for TrackerWalk {
    fn snapshot(&mut self, now: f64) -> InputSnapshot {
        while self.next_k as f64 / 120.0 <= now + 1e-9 {
            self.sample(self.next_k);
            self.next_k += 1;
        }
        InputSnapshot {
            tracker: Some(self.bank.snapshot(now)),
            ..Default::default()
        }
    }
    fn status(&self) -> DeviceStatus {
        DeviceStatus {
            name: "tracker walk".into(),
            state: DeviceState::Connected,
            detail: String::new(),
        }
    }
}

/// A random script for the tracker modes: [`random_script`] plus clutch presses and releases (L1 / R1)
/// about every second, so the hands drive the arms much of the time.
pub fn random_tracker_script(seed: u64, seconds: f64) -> Vec<TimedEvent> {
    let mut r = Rng::new(seed ^ 0xc1c7);
    // Three in four lost links and home / sleep moves dropped: each of them rightly ends an engagement.
    let mut events: Vec<TimedEvent> = random_script(seed, seconds)
        .into_iter()
        .filter(|e| {
            let ends = matches!(
                e.event,
                ScriptEvent::Disconnect
                    | ScriptEvent::Stall
                    | ScriptEvent::Action(CoreAction::Home(_) | CoreAction::Sleep(_))
            );
            !ends || r.below(4) == 0
        })
        .collect();
    let mut t = 0.0;
    let mut line = 100_000;
    while t < seconds {
        t += 0.2 + 1.5 * r.unit();
        let b = r.pick(&[Button::L1, Button::R1]);
        line += 1;
        events.push(TimedEvent {
            t,
            event: if r.below(3) == 0 {
                ScriptEvent::Release(b)
            } else {
                ScriptEvent::Press(b)
            },
            line,
        });
    }
    // The end stays last.
    events.sort_by(|a, b| {
        let end = |e: &TimedEvent| e.event == ScriptEvent::End;
        end(a).cmp(&end(b)).then(a.t.total_cmp(&b.t))
    });
    events
}

/// Run one script through the real loop on the simulated robot and clock; every tick is checked.
pub fn run_soak(events: Vec<TimedEvent>) -> SoakReport {
    run_soak_in(events, InputMode::Pad, 0)
}

/// The same in a tracker mode: the script's L1 / R1 are the clutches, the hands are a
/// [`TrackerWalk`] of this seed (the human mapping with a plausible operator calibration).
pub fn run_soak_in(events: Vec<TimedEvent>, mode: InputMode, seed: u64) -> SoakReport {
    // The real Mobile ALOHA's arm spacing (0.50 m, docs/robots/): the workspaces overlap most there.
    let mut cfg = TeleopConfig::default();
    cfg.mounts.left.xyz[1] = 0.25;
    cfg.mounts.right.xyz[1] = -0.25;
    let arm = ArmModel::vx300s();
    let report = Arc::new(Mutex::new(SoakReport {
        min_clearance: f64::INFINITY,
        ..Default::default()
    }));
    let robot = SimRobot::with_params(arm.clone(), CameraMode::Off, SimParams::from_config(&cfg));
    let mut p = RuntimeParts::new(Box::new(robot), cfg.clone(), arm.clone());
    p.clock = Box::new(SimClock::new());
    p.raise_priority = false;
    p.devices
        .push(Box::new(ScriptDevice::from_events("soak", events)));
    if let InputMode::Tracker(mapping) = mode {
        p.input_mode = mode;
        p.devices.push(Box::new(TrackerWalk::new(seed, &cfg)));
        if mapping == TrackerMapping::Human {
            p.calibration = [[0.0, 0.2, 1.1], [0.0, -0.2, 1.1]].map(|c| {
                Some(ArmCalibration {
                    center: [c[0] - 0.3, c[1], c[2]],
                    radius: 0.4,
                    rms: 0.003,
                })
            });
        }
    }
    p.observer = Some(Box::new(Checker {
        cfg,
        arm,
        prev: None,
        report: report.clone(),
    }));
    let exit = spawn(p).expect("the loop starts").join();
    let mut r = report.lock().unwrap().clone();
    if exit.reason != ExitReason::InputEnded {
        r.violations
            .push(format!("the session ended with {:?}", exit.reason));
    }
    r
}
