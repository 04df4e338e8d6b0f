//! The 50 Hz teleop step: operator input (pad + one-shot actions) and robot feedback in, joint/base
//! commands, effects, throttled operator messages and a status snapshot out. Pure: time is the `now`
//! argument, no I/O. The per-arm work (target, box, IK, fallback, joint moves) lives in `arm.rs`.

use super::arm::{recover_message, ArmState, ArmTick, ArmTwist, JointMove, MoveKind};
use super::config::{ForceSourceKind, TeleopConfig, TrackerFrameConfig, TrackerMapping};
use super::coupling::{coupled_tick, CoupledTick, CouplingState};
use super::drive::{DriveCommand, DriveState, GestureDrive};
use super::force::{approach_axis, effort_force, pull_back, wrench_force};
use super::label::TakeVerdict;
use super::replay::{ReplayEnd, ReplayPhase, ReplayPlan, ReplayRun};
use super::rhythm::Ask;
use super::task::TaskPick;
use super::tracker::{
    body_frame, chase, forward_yaw, hand_from_body, hand_of, human_position, pinch_opening,
    reference_target, rz, Anchor, Clutch, HandPose, Sweep,
};
use super::types::*;
use crate::kinematics::body::{arm_capsules, clearance};
use crate::kinematics::gravity::VX300S_MASSES;
use crate::kinematics::lie::{rot, rp_to_trans};
use crate::kinematics::ArmModel;
use nalgebra::{Matrix3, Vector3, Vector6};

#[derive(Debug, thiserror::Error)]
pub enum TeleopError {
    #[error("teleop configuration: {0}")]
    Config(String),
    #[error("{side} arm: initial {what} is not a finite number ({value:?}); check the robot's joint_states")]
    NotFinite {
        side: &'static str,
        what: String,
        value: Vec<f64>,
    },
    #[error(
        "{side} arm: measured {joint} = {value:.4} rad lies outside its joint limits [{lower:.4}, {upper:.4}]; \
         move the arm into range (e.g. with the Interbotix tools or by hand, torque off) and start again"
    )]
    OutsideLimits {
        side: &'static str,
        joint: String,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("start time {0} is not a finite number")]
    BadTime(f64),
}

/// What may end a replay this tick.
#[derive(Debug, Clone, Copy)]
struct ReplayStop {
    stopped: bool,
    input_stale: bool,
    robot_stale: bool,
    /// A stick deflected or the deadman held.
    moved: bool,
}

/// The replay's part of a tick before the arms run: ends it (arms hold) on a stop, stale input or
/// robot state, a stick or the deadman, a coupling; moves from the ease-in to playing once both arms
/// reached the first frame; from playing to the move to rest after the last frame; finishes once the
/// arms are at rest. Returns the frame the arms follow this tick and whether they play it (false:
/// the ease-in's move runs, only the grippers go to the frame).
fn replay_before_tick(
    state: &mut TeleopState,
    stop: ReplayStop,
    dt: f64,
    effects: &mut Vec<Effect>,
    msgs: &mut Vec<Message>,
) -> Option<([[f64; 7]; 2], bool)> {
    let mut run = state.replay.take()?;
    let why = if stop.stopped {
        Some("the latched stop")
    } else if stop.input_stale {
        Some("input lost or stale")
    } else if stop.robot_stale {
        Some("robot state stale")
    } else if stop.moved {
        Some("a stick or the deadman moved")
    } else if state.coupling.mode != Coupling::None {
        Some("the arms were coupled")
    } else {
        None
    };
    if let Some(why) = why {
        if run.phase != ReplayPhase::Rest {
            for a in &mut state.arms {
                a.hold(&state.cfg, &state.arm);
            }
            msgs.push(Message {
                level: Level::Warn,
                text: format!(
                    "Replay stopped at frame {} of {} ({why}): arms hold where they are",
                    run.frame,
                    run.plan.frames.len()
                ),
            });
        }
        // The move to rest follows its own rules (paused by stale input, cancelled by a stop or
        // the sticks); the replay itself is over.
        return None;
    }
    let idle = |s: &TeleopState| s.arms.iter().all(|a| a.motion.is_none());
    if run.phase == ReplayPhase::EaseIn {
        let first = [run.plan.q(0, 0), run.plan.q(0, 1)];
        let easing = state
            .arms
            .iter()
            .any(|a| matches!(a.motion, Some(m) if m.kind == MoveKind::Replay));
        if idle(state) && state.arms[0].q == first[0] && state.arms[1].q == first[1] {
            run.phase = ReplayPhase::Play;
            msgs.push(Message {
                level: Level::Info,
                text: format!(
                    "Replay of episode {}: at the first frame, playing",
                    run.plan.episode
                ),
            });
        } else if !easing {
            // Something else ended the ease-in (an arm re-seeded at its measured pose).
            for a in &mut state.arms {
                a.hold(&state.cfg, &state.arm);
            }
            msgs.push(Message {
                level: Level::Warn,
                text: "Replay stopped before the first frame: arms hold where they are".into(),
            });
            return None;
        } else {
            let f = run.plan.frames[0];
            state.replay = Some(run);
            return Some((f, false));
        }
    }
    if run.phase == ReplayPhase::Play {
        if let Some(k) = run.advance(dt) {
            let f = run.plan.frames[k];
            state.replay = Some(run);
            return Some((f, true));
        }
        run.phase = ReplayPhase::Rest;
        let end = match run.plan.end {
            ReplayEnd::Hold => None,
            ReplayEnd::Home => Some(MoveKind::Home),
            ReplayEnd::Sleep => Some(MoveKind::Sleep),
        };
        msgs.push(Message {
            level: Level::Info,
            text: format!(
                "Replay of episode {}: all {} frames played{}",
                run.plan.episode,
                run.plan.frames.len(),
                match end {
                    Some(MoveKind::Sleep) => ", going to rest",
                    Some(_) => ", going home",
                    None => ", holding",
                }
            ),
        });
        if let Some(kind) = end {
            state.start_pose_move(ArmSelection::Both, kind, msgs);
        }
    }
    // Rest: done once the arms stand still (at once when holding or when the move was refused).
    if idle(state) {
        if run.plan.quit_when_done && !state.quit_sent {
            state.quit_sent = true;
            effects.push(Effect::Quit);
        }
        return None;
    }
    state.replay = Some(run);
    None
}

/// The replay's part after the arms ran: an arm that was blocked or re-seeded at its measured pose, or
/// the collision guard holding them, ends it with both arms holding (the recorded path is not pushed
/// through an obstacle, and one arm never goes on alone).
fn replay_after_tick(state: &mut TeleopState, guard_held: bool, msgs: &mut Vec<Message>) {
    let Some(run) = &state.replay else {
        return;
    };
    if run.phase == ReplayPhase::Rest {
        return;
    }
    let side_with = |f: &dyn Fn(&ArmState) -> bool| {
        state
            .arms
            .iter()
            .find(|a| f(a))
            .map(|a| a.side.upper().to_string())
    };
    let why = if guard_held {
        Some("the arms came too close".to_string())
    } else if let Some(s) = side_with(&|a| a.reseeded) {
        Some(format!("{s} arm left its command"))
    } else {
        side_with(&|a| a.blocked_ticks > 0).map(|s| format!("{s} arm blocked"))
    };
    if let Some(why) = why {
        let (frame, frames) = (run.frame, run.plan.frames.len());
        state.replay = None;
        for a in &mut state.arms {
            a.hold(&state.cfg, &state.arm);
        }
        msgs.push(Message {
            level: Level::Warn,
            text: format!(
                "Replay stopped at frame {frame} of {frames} ({why}): arms hold where they are"
            ),
        });
    }
}

/// "Episode 3: success (in the dataset's notes; review shows it)".
fn verdict_message(episode: u64, v: TakeVerdict) -> Message {
    Message {
        level: Level::Info,
        text: format!(
            "Episode {episode}: {} (in the dataset's notes: untether review shows it)",
            v.name()
        ),
    }
}

/// The whole teleop core state. Create with [`TeleopState::new`], advance with [`step`].
#[derive(Debug, Clone)]
pub struct TeleopState {
    cfg: TeleopConfig,
    arm: ArmModel,
    arms: [ArmState; 2],
    tick: u64,
    last_now: f64,
    speed: f64,
    selected: ArmSelection,
    recording: bool,
    /// The episode limit and reset phase between takes (`[recording]`).
    rhythm: super::rhythm::Rhythm,
    /// Whether a recorder takes the episodes (the runtime says; true until it does).
    has_recorder: bool,
    base: BaseCommand,
    /// Buttons of the last fresh snapshot; `None` right after stale input (the first fresh snapshot
    /// then only latches, so a button held across an outage never fires).
    prev_buttons: Option<ButtonSet>,
    ps_since: Option<f64>,
    quit_sent: bool,
    was_input_stale: bool,
    was_robot_stale: bool,
    /// A latched stop (Stop until Resume): arms hold, base zero, moves cancelled.
    stopped: bool,
    /// Per stick (left, right): L2 or R2 changed what the stick means while it was deflected, so it
    /// drives nothing until it returns inside the deadzone.
    stick_latched: [bool; 2],
    prev_deadman: bool,
    prev_orient: bool,
    prev_stick_on: [bool; 2],
    /// Ticks in a row the collision guard held an arm (for the throttled message).
    too_close_ticks: u32,
    /// Messages from `new` (the start-up recovery move), sent with the first tick.
    pending: Vec<Message>,
    /// Pose teleoperation (tracker modes).
    pose: PoseState,
    /// Arm / Drive mode, the gesture drive, the stencil, the tap routines.
    drive: DriveState,
    /// Two arms from one pad: none, rigid or mirror (`teleop::coupling`).
    coupling: CouplingState,
    /// A recorded episode being replayed (`teleop::replay`).
    replay: Option<ReplayRun>,
    /// When discard was pressed once after a take was saved (the second press within
    /// `DISCARD_CONFIRM_S` discards the saved episode).
    discard_armed: Option<f64>,
    /// The take just saved, waiting for its verdict (`teleop::label`).
    label: super::label::LabelWindow,
    /// The task of the takes that follow, chosen from `[recording] tasks` (`teleop::task`).
    task: super::task::TaskChoice,
}

/// How long the first press of discard after a take waits for its confirming second press (s).
pub const DISCARD_CONFIRM_S: f64 = 3.0;

/// The tracker modes' part of the core state.
#[derive(Debug, Clone)]
struct PoseState {
    mode: InputMode,
    /// The signed axis permutation tracker → robot, and the yaw after it (the forward reset sets it).
    perm: Matrix3<f64>,
    frame_yaw: f64,
    clutch: [Clutch; 2],
    calibration: [Option<ArmCalibration>; 2],
    sweep: Option<Sweep>,
    /// The shoulder axis point of the arm (its base frame): the human mapping's sphere centre.
    shoulder: Vector3<f64>,
    /// The latest tracker snapshot, for the status.
    sensors: Option<TrackerSnapshot>,
}

/// This tick's drive of one arm in a tracker mode.
#[derive(Debug, Clone, Copy, Default)]
struct PoseTick {
    /// The engagement ended this tick (released, or a fault): the arm stops where it is commanded.
    hold: bool,
    drive: bool,
    twist: ArmTwist,
    gripper_to: Option<f64>,
}

impl TeleopState {
    /// Seeds targets and IK from the measured joints. Joints are wrapped into the URDF limits first
    /// (a driver may report any 2π representative). Joints outside the URDF limits are refused with an
    /// error naming the joint; joints inside the URDF limits but outside the safety buffers start a slow
    /// joint-space move to the nearest buffered pose (status `Homing`) — the only time a command lies
    /// outside the buffered limits, and it only moves toward them.
    pub fn new(
        cfg: TeleopConfig,
        arm: ArmModel,
        initial_q: [[f64; 6]; 2],
        initial_gripper: [f64; 2],
        now: f64,
    ) -> Result<Self, TeleopError> {
        cfg.validate().map_err(TeleopError::Config)?;
        if !now.is_finite() {
            return Err(TeleopError::BadTime(now));
        }
        let mut pending = Vec::new();
        let mut seed = |side: Side| -> Result<ArmState, TeleopError> {
            let raw = initial_q[side.index()];
            if raw.iter().any(|v| !v.is_finite()) {
                return Err(TeleopError::NotFinite {
                    side: side.name(),
                    what: "joints".into(),
                    value: raw.to_vec(),
                });
            }
            let g = initial_gripper[side.index()];
            if !g.is_finite() {
                return Err(TeleopError::NotFinite {
                    side: side.name(),
                    what: "gripper".into(),
                    value: vec![g],
                });
            }
            // Only joints outside the URDF range are wrapped: valid readings are kept bit for bit.
            let q = arm.limits.wrap_measured(&Vector6::from_column_slice(&raw));
            for i in 0..6 {
                if q[i] < arm.limits.lower[i] || q[i] > arm.limits.upper[i] {
                    return Err(TeleopError::OutsideLimits {
                        side: side.name(),
                        joint: arm.joint_names[i].clone(),
                        value: q[i],
                        lower: arm.limits.lower[i],
                        upper: arm.limits.upper[i],
                    });
                }
            }
            let mut a = ArmState::new(side, &arm, q, g);
            if !arm.limits.within_buffered(&q) {
                pending.push(recover_message(side));
                let to = arm.limits.clamp_buffered(&q);
                a.start_move(MoveKind::Recover, to, &arm, cfg.home.duration_s);
            }
            Ok(a)
        };
        let arms = [seed(Side::Left)?, seed(Side::Right)?];
        let perm = TrackerFrameConfig {
            yaw: 0.0,
            ..cfg.tracker.frame.clone()
        }
        .rotation()
        .map_err(TeleopError::Config)?;
        // A point on the shoulder joint's screw axis (ω, v): ω × v / |ω|².
        let s = arm.slist.column(1);
        let (w, v) = (
            Vector3::new(s[0], s[1], s[2]),
            Vector3::new(s[3], s[4], s[5]),
        );
        let shoulder = w.cross(&v) / w.norm_squared().max(1e-12);
        let pose = PoseState {
            mode: InputMode::Pad,
            perm,
            frame_yaw: cfg.tracker.frame.yaw,
            clutch: Default::default(),
            calibration: [None; 2],
            sweep: None,
            shoulder,
            sensors: None,
        };
        Ok(TeleopState {
            pose,
            drive: DriveState::new(&cfg.drive),
            speed: cfg.speed.default,
            cfg,
            arm,
            arms,
            tick: 0,
            last_now: now,
            selected: ArmSelection::Both,
            recording: false,
            rhythm: super::rhythm::Rhythm::default(),
            has_recorder: true,
            base: BaseCommand::default(),
            prev_buttons: Some(ButtonSet::default()),
            ps_since: None,
            quit_sent: false,
            was_input_stale: false,
            was_robot_stale: false,
            stopped: false,
            stick_latched: [false; 2],
            prev_deadman: false,
            prev_orient: false,
            prev_stick_on: [false; 2],
            too_close_ticks: 0,
            pending,
            coupling: CouplingState::default(),
            replay: None,
            discard_armed: None,
            label: super::label::LabelWindow::default(),
            task: super::task::TaskChoice::default(),
        })
    }

    pub fn selected(&self) -> ArmSelection {
        self.selected
    }
    /// Speed gain in [speed.min, speed.max].
    pub fn speed(&self) -> f64 {
        self.speed
    }
    pub fn recording(&self) -> bool {
        self.recording
    }
    /// The take did not start (the runtime refused it: no task): keep the core's flag truthful. A
    /// recorder that fails to start a take is not wired back yet (its state is asynchronous).
    /// The recorder's word on the take that ended last: saved as `episode`, or not saved (`None`:
    /// refused as too slow, lost). Taken up on the next tick (the label window opens then).
    pub fn take_answered(&mut self, episode: Option<u64>) {
        self.label.answer(episode);
    }
    pub fn set_recording(&mut self, on: bool) {
        self.recording = on;
        if !on {
            // No take after all: no reset countdown either.
            self.rhythm.cancel();
        }
    }
    /// Whether a recorder takes the episodes. Without one the record toggle still asks (the runtime
    /// answers that nothing is recorded) but never enters the recording state, so Home and Sleep are
    /// not refused "while recording", not even on the same tick.
    /// Starts replaying a recorded episode (`teleop::replay`): refused (nothing moves) for an episode
    /// outside the buffered limits, while recording, stopped, coupled or in a tracker mode, or when
    /// the ease-in's path would bring the arms closer than `collision.min_clearance`.
    pub fn start_replay(&mut self, plan: ReplayPlan) -> Result<(), String> {
        plan.validate(&self.arm)?;
        if self.recording {
            return Err("a replay cannot run while recording: stop the take first".into());
        }
        if self.stopped {
            return Err("a replay cannot start while stopped: resume first".into());
        }
        if self.coupling.mode != Coupling::None {
            return Err(
                "a replay cannot start while the arms are coupled: set the coupling to none".into(),
            );
        }
        if self.pose.mode != InputMode::Pad {
            return Err("a replay runs from a pad or keyboard session, not a tracker mode".into());
        }
        let to = [plan.q(0, 0), plan.q(0, 1)];
        if let Some(d) = self.paths_clearance(MoveKind::Replay, &to.map(Some)) {
            return Err(format!(
                "the arms would pass {:.0} mm apart on the way to the episode's first frame (less than \
                 collision.min_clearance = {:.0} mm); move them apart first",
                d * 1000.0,
                self.cfg.collision.min_clearance * 1000.0
            ));
        }
        for (i, q) in to.iter().enumerate() {
            self.arms[i].start_move(MoveKind::Replay, *q, &self.arm, self.cfg.home.duration_s);
        }
        self.pending.push(Message {
            level: Level::Info,
            text: format!(
                "Replay of episode {}: easing in to its first frame, then {} frames ({:.1} s); stop (Space, R3) ends it",
                plan.episode,
                plan.frames.len(),
                plan.duration_s()
            ),
        });
        self.replay = Some(ReplayRun::new(plan));
        Ok(())
    }

    /// The task was given or typed (`--task`, the console's editor): choices from the list go on
    /// from it when it is one of the list's.
    pub fn set_task(&mut self, text: &str) {
        self.task.set(&self.cfg.recording.tasks, text);
    }

    /// The task of the takes that follow, as far as the core knows.
    pub fn task(&self) -> &str {
        self.task.text()
    }

    pub fn set_has_recorder(&mut self, yes: bool) {
        self.has_recorder = yes;
        if !yes {
            self.recording = false;
        }
    }
    pub fn config(&self) -> &TeleopConfig {
        &self.cfg
    }
    /// Last commanded joints per arm.
    pub fn commanded_q(&self) -> [[f64; 6]; 2] {
        [self.arms[0].q.into(), self.arms[1].q.into()]
    }
    /// Current (clamped) target poses, row-major 4×4, per arm.
    pub fn target(&self, side: Side) -> [[f64; 4]; 4] {
        let t = &self.arms[side.index()].target;
        std::array::from_fn(|r| std::array::from_fn(|c| t[(r, c)]))
    }
    pub fn base(&self) -> BaseCommand {
        self.base
    }
    /// A latched stop is active.
    pub fn stopped(&self) -> bool {
        self.stopped
    }

    /// Pad (rate control) or a tracker mapping (pose control). Every clutch starts released; a
    /// tracker drives each arm from its own hand, so the two-arm coupling is off.
    pub fn set_input_mode(&mut self, mode: InputMode) {
        self.pose.mode = mode;
        self.pose.clutch = Default::default();
        if mode != InputMode::Pad {
            self.coupling = CouplingState::default();
        }
    }

    /// Two arms from one pad: none, rigid or mirror.
    pub fn coupling(&self) -> Coupling {
        self.coupling.mode
    }

    /// Enters a coupling (or leaves it): refused for tracker input, and while an arm is asleep or in
    /// a joint move. Both arms hold where they are commanded first; rigid keeps the relative pose as
    /// it is, mirror eases the right arm into the mirror of the left.
    fn set_coupling(&mut self, to: Coupling, msgs: &mut Vec<Message>) {
        if to == self.coupling.mode {
            return;
        }
        let warn = |text: String| Message {
            level: Level::Warn,
            text,
        };
        if to != Coupling::None {
            if self.pose.mode != InputMode::Pad {
                msgs.push(warn(format!(
                    "Coupling {} refused: it is for pad input (a tracker drives each arm from its own hand)",
                    to.name()
                )));
                return;
            }
            for a in &self.arms {
                let why = if a.asleep {
                    Some("is asleep: Home it first")
                } else if a.motion.is_some() {
                    Some("is in a joint move: wait for it to end")
                } else {
                    None
                };
                if let Some(why) = why {
                    msgs.push(warn(format!(
                        "Coupling {} refused: the {} arm {why}",
                        to.name(),
                        a.side.name()
                    )));
                    return;
                }
            }
        }
        for a in &mut self.arms {
            a.hold(&self.cfg, &self.arm);
        }
        self.coupling.enter(to, &self.cfg, &self.arms);
        let text = match to {
            Coupling::None => "Coupling off: the sticks drive the selected arm(s)".to_string(),
            Coupling::Rigid => {
                "Coupling rigid: both grippers move as one body about their midpoint, their relative pose held"
                    .to_string()
            }
            Coupling::Mirror if self.coupling.easing => {
                "Coupling mirror: easing the right arm into the mirror of the left; then the pad drives the left arm"
                    .to_string()
            }
            Coupling::Mirror => {
                "Coupling mirror: the pad drives the left arm, the right arm mirrors it".to_string()
            }
        };
        msgs.push(Message {
            level: Level::Info,
            text,
        });
    }
    pub fn input_mode(&self) -> InputMode {
        self.pose.mode
    }
    /// The operator's saved calibration for the human-fixed mapping.
    pub fn set_calibration(&mut self, side: Side, cal: Option<ArmCalibration>) {
        self.pose.calibration[side.index()] = cal;
    }
    pub fn calibration(&self, side: Side) -> Option<ArmCalibration> {
        self.pose.calibration[side.index()]
    }

    /// Arm or Drive.
    pub fn mode(&self) -> OperateMode {
        self.drive.mode
    }

    /// The operator's stencil (from their profile); refused, with the reason, when it is not a board.
    pub fn set_stencil(&mut self, p: Option<StencilPoints>) -> Result<(), String> {
        self.drive.set_stencil(p, &self.cfg.drive)
    }

    pub fn stencil(&self) -> Option<StencilPoints> {
        self.drive.stencil()
    }

    fn set_mode(&mut self, mode: OperateMode, why: &str, msgs: &mut Vec<Message>) {
        if mode == self.drive.mode {
            return;
        }
        self.drive.set_mode(mode);
        // Either way the base stops at once and every arm holds where it is commanded: entering
        // Drive ends the clutches, leaving it must not carry a base command into arm mode.
        self.base = BaseCommand::default();
        for (i, c) in self.pose.clutch.iter_mut().enumerate() {
            if c.anchor.take().is_some() {
                self.arms[i].hold(&self.cfg, &self.arm);
            }
            if mode == OperateMode::Drive {
                c.needs_release = true;
                c.why = Some(ClutchHold::Driving);
            }
        }
        let text = match mode {
            OperateMode::Drive => format!(
                "Drive mode ({why}): arms hold; hold L2 and drive with the {} {}",
                self.cfg.drive.hand_name(),
                match self.drive.mapping {
                    super::config::DriveMapping::Stencil => "hand on the stencil",
                    super::config::DriveMapping::ThumbsUp => "thumbs-up",
                }
            ),
            OperateMode::Arm => format!("Arm mode ({why}): press a clutch to move an arm"),
        };
        msgs.push(Message {
            level: Level::Info,
            text,
        });
    }

    /// The tap detector's report: a new detection toggles the mode, a record/test outcome is told.
    fn take_tap(&mut self, tap: Option<&TapStatus>, msgs: &mut Vec<Message>) {
        let Some(tap) = tap else {
            return;
        };
        let seen = *self.drive.tap_seen.get_or_insert(tap.detections);
        if tap.detections > seen {
            self.drive.tap_seen = Some(tap.detections);
            if !self.stopped {
                let to = match self.drive.mode {
                    OperateMode::Arm => OperateMode::Drive,
                    OperateMode::Drive => OperateMode::Arm,
                };
                self.set_mode(to, &format!("foot tap, score {:.2}", tap.score), msgs);
            }
        }
        if tap.outcome_seq != self.drive.outcome_seen {
            self.drive.outcome_seen = tap.outcome_seq;
            let (level, text) = match tap.outcome {
                Some(TapOutcome::Recorded { samples, seconds }) => (
                    Level::Info,
                    format!(
                        "Tap template recorded ({seconds:.2} s, {samples} samples): test it with D-pad right or P"
                    ),
                ),
                Some(TapOutcome::Refused { why }) => {
                    (Level::Warn, format!("Tap template refused: {why}"))
                }
                Some(TapOutcome::Tested { best, passed: true }) => (
                    Level::Info,
                    format!("Tap test passed (score {best:.2}): the tap now toggles Arm ↔ Drive"),
                ),
                Some(TapOutcome::Tested { best, passed: false }) => (
                    Level::Warn,
                    format!(
                        "Tap test failed (best score {best:.2} < {:.2}): tap as you recorded, or record again",
                        self.cfg.gesture.threshold
                    ),
                ),
                None => return,
            };
            msgs.push(Message { level, text });
        }
    }

    /// The record / test routines: held (D-pad left / right) or latched (keys); an edge is an effect.
    fn tap_routines(&mut self, pad: &PadState, fx: &mut Vec<Effect>) {
        if !matches!(self.pose.mode, InputMode::Tracker(_)) {
            return;
        }
        // R2 + D-pad labels the take just saved: not a tap routine.
        let dpad = !(self.label.accepts() && pad.held(Button::R2));
        let want = [
            (dpad && pad.held(Button::DpadLeft)) || self.drive.tap_latch[0],
            (dpad && pad.held(Button::DpadRight)) || self.drive.tap_latch[1],
        ];
        let cmds = [
            (TapCommand::StartRecord, TapCommand::StopRecord),
            (TapCommand::StartTest, TapCommand::StopTest),
        ];
        for k in 0..2 {
            if want[k] != self.drive.tap_on[k] {
                self.drive.tap_on[k] = want[k];
                fx.push(Effect::Tap(if want[k] { cmds[k].0 } else { cmds[k].1 }));
            }
        }
    }

    fn tracker_rotation(&self) -> Matrix3<f64> {
        rz(self.pose.frame_yaw) * self.pose.perm
    }

    /// The tracker modes' drive of both arms this tick: clutches, sensor health, mapping, the ramp
    /// toward the mapped pose, the pinch gripper, the calibration sweep.
    fn pose_drive(
        &mut self,
        snap: Option<&TrackerSnapshot>,
        pad: &PadState,
        hold_all: Option<ClutchHold>,
        dt: f64,
        msgs: &mut Vec<Message>,
    ) -> [PoseTick; 2] {
        let mut out = [PoseTick::default(); 2];
        let InputMode::Tracker(mapping) = self.pose.mode else {
            return out;
        };
        let cfg = &self.cfg;
        let tr = &cfg.tracker;
        let rs = self.tracker_rotation();
        let k = if pad.held(Button::R2) {
            tr.precision_scale
        } else {
            tr.scale
        };
        // The human mapping works in the chest sensor's frame when one is configured.
        let chest: Result<Option<HandPose>, SensorState> =
            match snap.and_then(|s| s.get(SensorRole::Chest)) {
                None => Ok(None),
                Some(c) if c.state == SensorState::Ok => Ok(Some(hand_from_body(c, &rs))),
                Some(c) => Err(c.state),
            };
        if let Some(sw) = self.pose.sweep.as_mut() {
            if let (Ok(hand), Ok(ch)) = (hand_of(sw.side, cfg, snap, &rs), &chest) {
                sw.add(&body_frame(&hand, ch.as_ref()), cfg);
            }
        }
        for side in Side::BOTH {
            let i = side.index();
            let button = if side == Side::Left {
                Button::L1
            } else {
                Button::R1
            };
            let c = &mut self.pose.clutch[i];
            let held = pad.held(button) || c.latched;
            if !held {
                out[i].hold = c.anchor.is_some();
                *c = Clutch {
                    latched: c.latched,
                    ..Clutch::default()
                };
                continue;
            }
            if c.needs_release {
                continue;
            }
            let arm = &self.arms[i];
            let cal = self.pose.calibration[i];
            let calibrating = self.pose.sweep.as_ref().is_some_and(|s| s.side == side);
            let refuse = if let Some(why) = hold_all {
                Some(why)
            } else if self.drive.mode == OperateMode::Drive {
                Some(ClutchHold::Driving)
            } else if calibrating || self.drive.calibrating() {
                Some(ClutchHold::Calibrating)
            } else if arm.motion.is_some() {
                Some(ClutchHold::Moving)
            } else if arm.blocked_latch || arm.following.is_some() || arm.reseeded {
                Some(ClutchHold::Blocked)
            } else if mapping == TrackerMapping::Human && cal.is_none() {
                Some(ClutchHold::NotCalibrated)
            } else {
                None
            };
            let hand = match (refuse, hand_of(side, cfg, snap, &rs), &chest) {
                (Some(why), ..) => Err(why),
                (None, Err((role, st)), _) => Err(ClutchHold::Sensor(role, st)),
                (None, Ok(_), Err(st)) if mapping == TrackerMapping::Human => {
                    Err(ClutchHold::Sensor(SensorRole::Chest, *st))
                }
                (None, Ok(h), _) => Ok(h),
            };
            let hand = match hand {
                Ok(h) => h,
                Err(why) => {
                    msgs.push(Message {
                        level: Level::Warn,
                        text: format!(
                            "{} arm holding: {why}; release its clutch and press it again",
                            side.upper()
                        ),
                    });
                    out[i].hold = c.anchor.take().is_some();
                    c.needs_release = true;
                    c.why = Some(why);
                    continue;
                }
            };
            // Engage (or re-anchor after a scale or frame change): no jump, the target starts here.
            let anchor = match c.anchor {
                Some(a) if a.scale == k => a,
                _ => {
                    let a = Anchor {
                        hand_p: hand.p,
                        hand_r: hand.r,
                        // The operator's target: the arm's, without the force limit's retreat.
                        ee: pull_back(&arm.target, -arm.force.applied),
                        scale: k,
                    };
                    c.anchor = Some(a);
                    a
                }
            };
            let mount_yaw = cfg.mounts.both()[i].yaw;
            let mut want = reference_target(&anchor, &hand, mount_yaw);
            if let (TrackerMapping::Human, Some(cal)) = (mapping, cal) {
                let ch = chest.as_ref().ok().and_then(|c| c.as_ref());
                let p = human_position(
                    &body_frame(&hand, ch),
                    &cal,
                    &self.pose.shoulder,
                    tr.robot_reach,
                    mount_yaw,
                );
                want = rp_to_trans(&rot(&want), &p);
            }
            // The force limit's retreat is an offset from the operator's target.
            let want = pull_back(&want, arm.force.retreat);
            let (linear, spin) = chase(
                &arm.target,
                &want,
                dt,
                tr.max_linear_speed,
                tr.max_angular_speed,
            );
            let g = &self.arm.gripper;
            out[i] = PoseTick {
                hold: false,
                drive: true,
                twist: ArmTwist {
                    linear,
                    spin,
                    ..ArmTwist::default()
                },
                gripper_to: hand.pinch.map(|d| {
                    g.closed
                        + (g.open - g.closed)
                            * pinch_opening(d, tr.gripper_closed_m, tr.gripper_open_m)
                }),
            };
        }
        out
    }

    /// This tick's push of arm `i` along its approach axis (N) and its source, as `[force] source`
    /// says: the F/T sample while fresh, the effort estimate at rest; `None` without a fresh source.
    fn force_of(&self, i: usize, fb: &Feedback) -> Option<(f64, ForceSource)> {
        let f = &self.cfg.force;
        let wrench = || {
            fb.wrench[i]
                .filter(|w| w.age_s.is_finite() && w.age_s <= f.stale_s)
                .and_then(|w| wrench_force(f, &w.force))
                .map(|x| (x, ForceSource::Wrench))
        };
        let effort = || {
            if fb.robot_stale {
                return None;
            }
            let (q, e) = (fb.q_meas[i]?, fb.effort[i]?);
            if e.dq.iter().any(|v| !(v.abs() <= f.rest_speed)) {
                return None;
            }
            let t = self.arm.fk(&Vector6::from_column_slice(&q));
            let ax = approach_axis(&rot(&t));
            effort_force(
                &self.arm,
                &VX300S_MASSES,
                &q,
                &e.effort,
                &ax,
                f.min_singular,
            )
            .map(|x| (x, ForceSource::Effort))
        };
        match f.source {
            ForceSourceKind::Off => None,
            ForceSourceKind::Wrench => wrench(),
            ForceSourceKind::Effort => effort(),
            ForceSourceKind::Auto => wrench().or_else(effort),
        }
    }

    fn tracker_status(&self) -> Option<TrackerStatus> {
        let InputMode::Tracker(_) = self.pose.mode else {
            return None;
        };
        Some(TrackerStatus {
            sensors: self.pose.sensors.unwrap_or_default(),
            frame_yaw: self.pose.frame_yaw,
            calibrated: [
                self.pose.calibration[0].is_some(),
                self.pose.calibration[1].is_some(),
            ],
            sweep: self.pose.sweep.as_ref().map(|s| s.status()),
            stencil: self.drive.stencil().is_some(),
            stencil_calib: self.drive.calib_status(),
        })
    }

    /// The tracker-mode actions.
    fn apply_pose_action(&mut self, a: CoreAction, fx: &mut Vec<Effect>, msgs: &mut Vec<Message>) {
        let warn = |text: String| Message {
            level: Level::Warn,
            text,
        };
        let info = |text: String| Message {
            level: Level::Info,
            text,
        };
        let InputMode::Tracker(mapping) = self.pose.mode else {
            msgs.push(warn(
                "Clutch, forward reset and calibration are for tracker input (--input tracker)"
                    .into(),
            ));
            return;
        };
        match a {
            CoreAction::ToggleClutch(side) => {
                let c = &mut self.pose.clutch[side.index()];
                c.latched = !c.latched;
                msgs.push(info(format!(
                    "{} clutch {}",
                    side.upper(),
                    if c.latched { "latched on" } else { "released" }
                )));
            }
            CoreAction::ForwardReset => {
                let rs = self.tracker_rotation();
                let snap = self.pose.sensors;
                let hand = [Side::Right, Side::Left]
                    .into_iter()
                    .find_map(|s| hand_of(s, &self.cfg, snap.as_ref(), &rs).ok());
                match hand.and_then(|h| forward_yaw(&h, self.pose.frame_yaw)) {
                    Some(y) => {
                        self.pose.frame_yaw = y;
                        // Engaged arms re-anchor on this tick (the frame turned under them).
                        for c in &mut self.pose.clutch {
                            c.anchor = None;
                        }
                        msgs.push(info(format!(
                            "Forward reset: tracker yaw {:.1}°",
                            y.to_degrees()
                        )));
                    }
                    None => msgs.push(warn(
                        "Forward reset needs a healthy hand pointing forward (not up or down)"
                            .into(),
                    )),
                }
            }
            CoreAction::SetMapping(m) if m != mapping => {
                self.pose.mode = InputMode::Tracker(m);
                for c in &mut self.pose.clutch {
                    c.anchor = None;
                    c.needs_release = true;
                    c.why = Some(ClutchHold::MappingChanged);
                }
                let mut text = format!("Mapping: {}", self.pose.mode.name());
                if m == TrackerMapping::Human {
                    for side in Side::BOTH {
                        if self.pose.calibration[side.index()].is_none() {
                            text += &format!("; {} arm not calibrated yet", side.name());
                        }
                    }
                }
                msgs.push(info(text));
            }
            CoreAction::Calibrate(side) => {
                self.pose.clutch[side.index()].anchor = None;
                self.pose.sweep = Some(Sweep::new(side));
                msgs.push(info(format!(
                    "Calibrating the {} arm: hold it straight and sweep it up and down, then left and right",
                    side.name()
                )));
            }
            CoreAction::CalibrateAccept => match self.pose.sweep.take() {
                None => msgs.push(warn("No calibration sweep to accept".into())),
                Some(sw) => {
                    let fit = sw.finish(&self.cfg);
                    if fit.ok {
                        let cal = ArmCalibration {
                            center: fit.center,
                            radius: fit.radius,
                            rms: fit.rms,
                        };
                        self.pose.calibration[sw.side.index()] = Some(cal);
                        fx.push(Effect::SaveCalibration(sw.side, cal));
                        msgs.push(info(format!(
                            "{} arm calibrated: radius {:.3} m, RMS {:.1} mm",
                            sw.side.upper(),
                            fit.radius,
                            fit.rms * 1000.0
                        )));
                    } else {
                        msgs.push(warn(format!("Calibration refused: {}", fit.reason)));
                        self.pose.sweep = Some(sw);
                    }
                }
            },
            CoreAction::CalibrateCancel if self.pose.sweep.take().is_some() => {
                msgs.push(info("Calibration cancelled".into()));
            }
            _ => {}
        }
    }

    fn adjust_speed(&mut self, up: bool) {
        let s = &self.cfg.speed;
        let v = if up {
            self.speed + s.step
        } else {
            self.speed - s.step
        };
        // Rounded so that ten 0.1 steps land on 1.0 exactly, not 0.9999999999999999.
        self.speed = ((v * 1e9).round() / 1e9).clamp(s.min, s.max);
    }

    fn start_pose_move(&mut self, which: ArmSelection, kind: MoveKind, msgs: &mut Vec<Message>) {
        let label = if kind == MoveKind::Sleep {
            "Sleep"
        } else {
            "Home"
        };
        if self.recording {
            msgs.push(Message {
                level: Level::Warn,
                text: format!(
                    "{label} refused while recording: stop the episode first, then {}",
                    label.to_ascii_lowercase()
                ),
            });
            return;
        }
        if self.stopped {
            msgs.push(Message {
                level: Level::Warn,
                text: format!("{label} refused while stopped: resume first"),
            });
            return;
        }
        if self.coupling.mode != Coupling::None {
            // A joint-space move of each arm on its own would break the coupled grip.
            msgs.push(Message {
                level: Level::Warn,
                text: format!(
                    "{label} refused while coupled ({}): set the coupling to none first (u, or L1+R1 and D-pad right)",
                    self.coupling.mode.name()
                ),
            });
            return;
        }
        let pose = if kind == MoveKind::Sleep {
            self.arm.poses.sleep
        } else {
            self.arm.poses.home
        };
        let to = Vector6::from_column_slice(&pose);
        if let Some(d) = self.path_clearance(which, kind, &to) {
            msgs.push(Message {
                level: Level::Warn,
                text: format!(
                    "{label} refused: the arms would pass {:.0} mm apart on the way (less than \
                     collision.min_clearance = {:.0} mm); move them apart first",
                    d * 1000.0,
                    self.cfg.collision.min_clearance * 1000.0
                ),
            });
            return;
        }
        for side in Side::BOTH {
            if which.includes(side) {
                let a = &mut self.arms[side.index()];
                a.start_move(kind, to, &self.arm, self.cfg.home.duration_s);
                msgs.push(Message {
                    level: Level::Info,
                    text: format!(
                        "{} arm moving to {}",
                        side.upper(),
                        label.to_ascii_lowercase()
                    ),
                });
            }
        }
    }

    /// `paths_clearance` for the selected arms moving to one pose (the others stay where they are).
    fn path_clearance(
        &self,
        which: ArmSelection,
        kind: MoveKind,
        to: &Vector6<f64>,
    ) -> Option<f64> {
        let goals: [Option<Vector6<f64>>; 2] =
            std::array::from_fn(|i| which.includes(Side::BOTH[i]).then_some(*to));
        self.paths_clearance(kind, &goals)
    }

    /// Samples the joint-space paths of both arms as they would run together (an arm with a goal on
    /// its minimum-jerk path to it, the other where it is) and returns the smallest clearance if it
    /// falls below `collision.min_clearance` anywhere.
    fn paths_clearance(&self, kind: MoveKind, to: &[Option<Vector6<f64>>; 2]) -> Option<f64> {
        let moves: [Option<JointMove>; 2] = std::array::from_fn(|i| {
            to[i].map(|goal| {
                JointMove::plan(
                    kind,
                    self.arms[i].q,
                    goal,
                    &self.arm,
                    self.cfg.home.duration_s,
                )
            })
        });
        let longest = moves
            .iter()
            .flatten()
            .map(|m| m.duration())
            .fold(0.0, f64::max);
        // One sample per nominal tick: consecutive samples are at most one tick's motion apart.
        let n = ((longest * self.cfg.rate_hz).ceil() as usize).max(1);
        let mut worst = f64::INFINITY;
        for k in 0..=n {
            let t = longest * k as f64 / n as f64;
            let q: [Vector6<f64>; 2] =
                std::array::from_fn(|i| moves[i].map_or(self.arms[i].q, |m| m.at(t)));
            worst = worst.min(self.clearance_at(&q));
        }
        (worst < self.cfg.collision.min_clearance).then_some(worst)
    }

    /// Surface distance (m) between the two arms as capsules at joints `q` (commanded grippers).
    fn clearance_at(&self, q: &[Vector6<f64>; 2]) -> f64 {
        let mounts = self.cfg.mounts.both();
        let caps: [_; 2] = std::array::from_fn(|i| {
            let qi: [f64; 6] = q[i].into();
            arm_capsules(
                &self.arm,
                &mounts[i],
                &qi,
                self.arms[i].gripper,
                self.cfg.collision.link_radius,
            )
        });
        clearance(&caps[0], &caps[1]).0
    }

    /// The operator's verdict on the take just saved: written now, after the recorder's answer, or
    /// refused with the reason.
    fn give_verdict(&mut self, v: TakeVerdict, fx: &mut Vec<Effect>, msgs: &mut Vec<Message>) {
        if self.recording {
            msgs.push(Message {
                level: Level::Warn,
                text: format!(
                    "Label refused while recording: the verdict ({}) goes to a take once it is saved",
                    v.name()
                ),
            });
            return;
        }
        match self.label.give(v) {
            super::label::Given::Now(episode) => {
                fx.push(Effect::LabelEpisode {
                    episode,
                    verdict: v,
                });
                msgs.push(verdict_message(episode, v));
            }
            super::label::Given::Pending => {}
            super::label::Given::Refused => msgs.push(Message {
                level: Level::Warn,
                text: format!(
                    "Nothing to label: a verdict goes to the take just saved, within {:.0} s of saving it (untether review labels any episode)",
                    self.cfg.recording.label_window_s
                ),
            }),
        }
    }

    /// The next / previous task of the list, between takes.
    fn choose_task(
        &mut self,
        pick: super::task::TaskPick,
        fx: &mut Vec<Effect>,
        msgs: &mut Vec<Message>,
    ) {
        let tasks = &self.cfg.recording.tasks;
        if tasks.is_empty() {
            msgs.push(Message {
                level: Level::Warn,
                text: "No task list to choose from: list the session's tasks in the teleop config ([recording] tasks = [\"pick the cup\", \"wipe the table\"]) or type the task (E, or --task)".into(),
            });
            return;
        }
        if self.recording {
            msgs.push(Message {
                level: Level::Warn,
                text: format!(
                    "Task not changed while recording: this take is \"{}\"; choose the next take's task after stopping it",
                    self.task.text()
                ),
            });
            return;
        }
        if let Some((index, task)) = self.task.pick(tasks, pick) {
            msgs.push(Message {
                level: Level::Info,
                text: format!(
                    "Task {} of {}: {task} (the takes that follow)",
                    index + 1,
                    tasks.len()
                ),
            });
            fx.push(Effect::SetTask { index, task });
        }
    }

    fn apply_action(&mut self, a: CoreAction, fx: &mut Vec<Effect>, msgs: &mut Vec<Message>) {
        match a {
            CoreAction::SelectArm(s) => self.selected = s,
            CoreAction::SpeedUp => self.adjust_speed(true),
            CoreAction::SpeedDown => self.adjust_speed(false),
            CoreAction::ToggleRecording => {
                if self.recording {
                    self.recording = false;
                    fx.push(Effect::StopEpisode);
                    self.rhythm.take_ended(&self.cfg.recording, self.last_now);
                    self.label.take_stopped();
                } else {
                    self.recording = self.has_recorder;
                    fx.push(Effect::StartEpisode);
                    self.rhythm.take_started(self.last_now);
                    self.label.close();
                }
            }
            CoreAction::DiscardTake => {
                // The recorder says what it actually discarded; the core only asks. A discarded take
                // goes through the reset phase like any other: the next take re-records its index.
                if self.recording {
                    self.rhythm.take_ended(&self.cfg.recording, self.last_now);
                    self.recording = false;
                    self.discard_armed = None;
                    fx.push(Effect::DiscardEpisode);
                } else if self
                    .discard_armed
                    .is_some_and(|t| self.last_now - t <= DISCARD_CONFIRM_S)
                {
                    // The second press: the saved episode goes (the recorder says which, or why not).
                    self.discard_armed = None;
                    self.label.close();
                    fx.push(Effect::DiscardEpisode);
                } else if self.has_recorder {
                    // A saved episode is a demonstration someone made: one press never deletes it.
                    self.discard_armed = Some(self.last_now);
                    msgs.push(Message {
                        level: Level::Warn,
                        text: format!(
                            "Discard the episode saved last? Press discard again within {DISCARD_CONFIRM_S:.0} s (Backspace, or Square on the pad)"
                        ),
                    });
                } else {
                    fx.push(Effect::DiscardEpisode);
                }
            }
            CoreAction::Rerecord => {
                // One press: this take (or the last saved episode, while it can still be undone) is
                // discarded and the same episode index records again, now.
                let what = if self.recording {
                    "the take"
                } else {
                    "the last episode"
                };
                fx.push(Effect::DiscardEpisode);
                fx.push(Effect::StartEpisode);
                self.recording = self.has_recorder;
                self.rhythm.take_started(self.last_now);
                self.label.close();
                msgs.push(Message {
                    level: Level::Info,
                    text: format!("Re-record: {what} discarded, recording again"),
                });
            }
            CoreAction::LabelTake(v) => self.give_verdict(v, fx, msgs),
            CoreAction::Task(pick) => self.choose_task(pick, fx, msgs),
            CoreAction::TogglePause => {
                let paused = self.rhythm.toggle_pause(self.last_now);
                msgs.push(Message {
                    level: Level::Info,
                    text: if paused {
                        "Session paused: no take stops or starts on its own until resumed".into()
                    } else {
                        "Session resumed".into()
                    },
                });
            }
            CoreAction::Home(sel) => self.start_pose_move(sel, MoveKind::Home, msgs),
            CoreAction::HomeSelected => self.start_pose_move(self.selected, MoveKind::Home, msgs),
            CoreAction::Sleep(sel) => self.start_pose_move(sel, MoveKind::Sleep, msgs),
            CoreAction::Stop => {
                for a in &mut self.arms {
                    a.hold(&self.cfg, &self.arm);
                }
                self.base = BaseCommand::default();
                if !self.stopped {
                    self.stopped = true;
                    msgs.push(Message {
                        level: Level::Warn,
                        text: "Stopped: arms hold, base zero until resume".into(),
                    });
                }
            }
            CoreAction::ToggleDrive => {
                let to = match self.drive.mode {
                    OperateMode::Arm => OperateMode::Drive,
                    OperateMode::Drive => OperateMode::Arm,
                };
                self.set_mode(to, "button", msgs);
            }
            CoreAction::SetDriveMapping(m) => {
                self.drive.set_mapping(m);
                msgs.push(Message {
                    level: Level::Info,
                    text: format!("Drive mapping: {}", m.name()),
                });
            }
            CoreAction::CalibrateAccept if self.drive.calibrating() => {
                let rs = self.tracker_rotation();
                let (m, done) = self
                    .drive
                    .take_point(&self.cfg, self.pose.sensors.as_ref(), &rs);
                msgs.push(m);
                if let Some(p) = done {
                    fx.push(Effect::SaveStencil(p));
                }
            }
            CoreAction::CalibrateCancel if self.drive.calibrating() => {
                self.drive.cancel_calibration();
                msgs.push(Message {
                    level: Level::Info,
                    text: "Stencil calibration cancelled".into(),
                });
            }
            CoreAction::StencilCalibrate | CoreAction::TapRecord | CoreAction::TapTest
                if !matches!(self.pose.mode, InputMode::Tracker(_)) =>
            {
                msgs.push(Message {
                    level: Level::Warn,
                    text: "The stencil and the foot tap are for tracker input (--input tracker)"
                        .into(),
                });
            }
            CoreAction::StencilCalibrate => {
                self.pose.sweep = None;
                for (i, c) in self.pose.clutch.iter_mut().enumerate() {
                    if c.anchor.take().is_some() {
                        self.arms[i].hold(&self.cfg, &self.arm);
                    }
                }
                self.drive.start_calibration();
                msgs.push(Message {
                    level: Level::Info,
                    text: format!(
                        "Stencil calibration: touch {} with the {} index finger and press v (or Triangle); x cancels",
                        STENCIL_POINTS[0],
                        self.cfg.drive.hand_name()
                    ),
                });
            }
            CoreAction::TapRecord | CoreAction::TapTest => {
                let k = usize::from(a == CoreAction::TapTest);
                self.drive.tap_latch[k] = !self.drive.tap_latch[k];
                // One routine at a time.
                if self.drive.tap_latch[k] {
                    self.drive.tap_latch[1 - k] = false;
                }
            }
            CoreAction::ToggleClutch(_)
            | CoreAction::ForwardReset
            | CoreAction::SetMapping(_)
            | CoreAction::Calibrate(_)
            | CoreAction::CalibrateAccept
            | CoreAction::CalibrateCancel => self.apply_pose_action(a, fx, msgs),
            CoreAction::Coupling(to) => self.set_coupling(to, msgs),
            CoreAction::CouplingNext => self.set_coupling(self.coupling.mode.next(), msgs),
            CoreAction::Resume => {
                if self.stopped {
                    self.stopped = false;
                    // Sticks still deflected at resume drive nothing until they are let go.
                    self.stick_latched = [true; 2];
                    msgs.push(Message {
                        level: Level::Info,
                        text: "Resumed".into(),
                    });
                }
            }
        }
    }
}

/// One rescaled deadzone: |v| < dz → 0, else sign(v)(|v| − dz)/(1 − dz). Non-finite → 0.
pub fn deadzone(v: f64, dz: f64) -> f64 {
    if !v.is_finite() {
        return 0.0;
    }
    let v = v.clamp(-1.0, 1.0);
    if v.abs() < dz {
        0.0
    } else {
        v.signum() * (v.abs() - dz) / (1.0 - dz)
    }
}

/// Selection from press edges only: a chord is decided when its second button goes down, and
/// releasing either button afterwards changes nothing.
fn select_on_edges(current: ArmSelection, pressed: ButtonSet, held: ButtonSet) -> ArmSelection {
    let l1 = pressed.contains(Button::L1);
    let r1 = pressed.contains(Button::R1);
    if !(l1 || r1) {
        return current;
    }
    let l1_down = held.contains(Button::L1);
    let r1_down = held.contains(Button::R1);
    if l1_down && r1_down {
        ArmSelection::Both
    } else if l1 {
        ArmSelection::Left
    } else {
        ArmSelection::Right
    }
}

/// Measured joints the core can use: finite, and a 2π representative outside the URDF range wrapped
/// into it (as at start-up). Anything else counts as unmeasured.
fn measured(arm: &ArmModel, q: Option<[f64; 6]>) -> Option<Vector6<f64>> {
    let raw = Vector6::from_column_slice(&q?);
    if raw.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(arm.limits.wrap_measured(&raw))
}

/// The inter-arm collision guard: when this tick's commands bring the arms' surfaces closer than
/// `collision.min_clearance` (and closer than they were), the arm that moved closer keeps its previous
/// state, command and target (both arms when both did, or when only the pair does). Returns the
/// clearance of what is commanded, and whether an arm was held. Coupled arms hold together: when one
/// must stop, both do, so the coupling is never broken.
fn collision_guard(
    state: &mut TeleopState,
    before: &[ArmState; 2],
    d_before: f64,
    q_meas: &[Option<Vector6<f64>>; 2],
    msgs: &mut Vec<Message>,
) -> (f64, bool) {
    let q_new = [state.arms[0].q, state.arms[1].q];
    let d_new = state.clearance_at(&q_new);
    let min = state.cfg.collision.min_clearance;
    if !(d_new < min && d_new < d_before) {
        state.too_close_ticks = 0;
        return (d_new, false);
    }
    // An arm re-seeded at its measured pose is where it is: holding its old command would not stop it.
    let movable = [!state.arms[0].reseeded, !state.arms[1].reseeded];
    let closer: [bool; 2] = std::array::from_fn(|i| {
        let mut q = [before[0].q, before[1].q];
        q[i] = q_new[i];
        movable[i] && state.clearance_at(&q) < d_before
    });
    let coupled = state.pose.mode == InputMode::Pad && state.coupling.mode != Coupling::None;
    let hold = if (closer[0] || closer[1]) && !coupled {
        closer
    } else {
        movable
    };
    if hold == [false, false] {
        state.too_close_ticks = 0;
        return (d_new, false);
    }
    for i in 0..2 {
        if hold[i] {
            let a = &mut state.arms[i];
            *a = before[i].clone();
            a.ik = IkStatus::Hold;
            a.lead = q_meas[i].map_or(0.0, |qm| (a.q - qm).amax());
        }
    }
    if state
        .too_close_ticks
        .is_multiple_of(state.cfg.workspace.message_every_ticks.max(1))
    {
        let who = match hold {
            [true, true] => "both arms holding".to_string(),
            [true, false] => "LEFT arm holding".to_string(),
            _ => "RIGHT arm holding".to_string(),
        };
        msgs.push(Message {
            level: Level::Warn,
            text: format!("Arms too close: {who}"),
        });
    }
    state.too_close_ticks = state.too_close_ticks.saturating_add(1);
    (
        state.clearance_at(&[state.arms[0].q, state.arms[1].q]),
        true,
    )
}

/// Advances the core by one tick at time `now` (seconds, same clock as `input.stamp`).
pub fn step(
    state: &mut TeleopState,
    input: &InputSnapshot,
    fb: &Feedback,
    now: f64,
) -> (Commands, TeleopStatus) {
    let mut effects = Vec::new();
    let mut msgs = std::mem::take(&mut state.pending);

    // Measured dt, with hiccups clamped and time going backwards treated as no time.
    let raw_dt = now - state.last_now;
    let dt = if raw_dt.is_finite() && raw_dt > 0.0 {
        raw_dt.min(state.cfg.max_dt_s)
    } else {
        0.0
    };
    if now.is_finite() {
        state.last_now = now;
    }
    state.tick += 1;

    let input_stale = match input.stamp {
        Some(s) if s.is_finite() && now.is_finite() => {
            let age = now - s;
            !(age <= state.cfg.input.staleness_s && age >= -state.cfg.input.staleness_s)
        }
        _ => true,
    };
    let robot_stale = fb.robot_stale;

    if input_stale != state.was_input_stale {
        msgs.push(Message {
            level: if input_stale {
                Level::Warn
            } else {
                Level::Info
            },
            text: if input_stale {
                "Input lost or stale: arms hold, base stopped".into()
            } else {
                "Input back".into()
            },
        });
        state.was_input_stale = input_stale;
    }
    if robot_stale != state.was_robot_stale {
        msgs.push(Message {
            level: if robot_stale {
                Level::Warn
            } else {
                Level::Info
            },
            text: if robot_stale {
                "Robot state stale: arms hold, base stopped".into()
            } else {
                "Robot state back".into()
            },
        });
        state.was_robot_stale = robot_stale;
    }

    let frozen = input_stale || robot_stale;
    // Stale data counts as all released and generates no edges.
    let pad = if frozen {
        PadState::default()
    } else {
        input.pad
    };
    let held = pad.buttons;
    let pressed = if frozen {
        state.prev_buttons = None;
        ButtonSet::default()
    } else {
        let p = match state.prev_buttons {
            Some(prev) => held.pressed_since(prev),
            None => ButtonSet::default(),
        };
        state.prev_buttons = Some(held);
        p
    };

    // Pad edges become the same actions the keyboard sends, then the queued actions, in order.
    if state.pose.mode == InputMode::Pad {
        state.selected = select_on_edges(state.selected, pressed, held);
    }
    if input.tracker.is_some() {
        state.pose.sensors = input.tracker;
    }
    // The label window takes up the recorder's answer (a verdict given meanwhile is written now).
    if let Some((episode, verdict)) =
        state
            .label
            .tick(now, state.cfg.recording.label_window_s, state.recording)
    {
        effects.push(Effect::LabelEpisode { episode, verdict });
        msgs.push(verdict_message(episode, verdict));
    }
    let labelling = state.label.accepts() && !state.recording;
    let mut actions: Vec<CoreAction> = Vec::new();
    if pressed.0 != 0 {
        for b in pressed.iter() {
            let a = match b {
                // Right after a take: R2 + Square marks it for deletion (Square alone discards).
                Button::Square if labelling && held.contains(Button::R2) => {
                    Some(CoreAction::LabelTake(TakeVerdict::Delete))
                }
                // Between takes R2 + D-pad up / down walk the task list (`teleop::task`): an operator
                // at the robot chooses the task without the keyboard. While recording they keep
                // changing the speed, as without R2.
                Button::DpadUp | Button::DpadDown
                    if !state.recording
                        && held.contains(Button::R2)
                        && !state.cfg.recording.tasks.is_empty() =>
                {
                    Some(CoreAction::Task(if b == Button::DpadUp {
                        TaskPick::Next
                    } else {
                        TaskPick::Previous
                    }))
                }
                Button::DpadUp => Some(CoreAction::SpeedUp),
                Button::DpadDown => Some(CoreAction::SpeedDown),
                Button::Circle => Some(CoreAction::ToggleRecording),
                // In a session with an episode limit and no reset phase, Square re-records in one
                // press; with a reset phase, the discarded take records again when the reset is over.
                Button::Square
                    if state.recording
                        && state.cfg.recording.episode_s > 0.0
                        && state.cfg.recording.reset_s == 0.0 =>
                {
                    Some(CoreAction::Rerecord)
                }
                Button::Square => Some(CoreAction::DiscardTake),
                Button::R3 => Some(CoreAction::Stop),
                // While stopped, Options resumes instead of homing.
                Button::Options if state.stopped => Some(CoreAction::Resume),
                Button::Options => Some(CoreAction::HomeSelected),
                Button::Share => Some(CoreAction::Home(ArmSelection::Both)),
                Button::L3 => Some(CoreAction::ToggleDrive),
                // L1 + R1 held (the "both" chord) and D-pad right: the next coupling (pad input only;
                // D-pad right alone is the tap test in tracker mode).
                Button::DpadRight
                    if state.pose.mode == InputMode::Pad
                        && held.contains(Button::L1)
                        && held.contains(Button::R1) =>
                {
                    Some(CoreAction::CouplingNext)
                }
                // Right after a take: D-pad right / left label it success / failure (free buttons
                // with pad input; in tracker input they are the tap routines', so R2 goes with them).
                Button::DpadRight | Button::DpadLeft
                    if labelling
                        && (state.pose.mode == InputMode::Pad || held.contains(Button::R2)) =>
                {
                    Some(CoreAction::LabelTake(if b == Button::DpadRight {
                        TakeVerdict::Success
                    } else {
                        TakeVerdict::Failure
                    }))
                }
                Button::Triangle if state.drive.calibrating() => Some(CoreAction::CalibrateAccept),
                _ => None,
            };
            if let Some(a) = a {
                actions.push(a);
            }
        }
    }
    for a in actions.into_iter().chain(input.actions.iter().copied()) {
        state.apply_action(a, &mut effects, &mut msgs);
    }
    state.take_tap(
        input.tracker.as_ref().and_then(|t| t.tap.as_ref()),
        &mut msgs,
    );
    state.tap_routines(&pad, &mut effects);

    // PS held long enough quits, once.
    let mut ps_held_s = 0.0;
    if pad.held(Button::Ps) {
        let since = *state.ps_since.get_or_insert(now);
        ps_held_s = (now - since).max(0.0);
        if ps_held_s >= state.cfg.exit.ps_hold_s && !state.quit_sent {
            state.quit_sent = true;
            effects.push(Effect::Quit);
            msgs.push(Message {
                level: Level::Info,
                text: "PS held: exiting".into(),
            });
        }
    } else {
        state.ps_since = None;
        state.quit_sent = false;
    }

    // Sticks → per-arm twist.
    let cfg = &state.cfg;
    let dz = cfg.input.deadzone;
    let mut lx = deadzone(pad.axis(Axis::LeftX), dz);
    let mut ly = deadzone(pad.axis(Axis::LeftY), dz);
    let mut rx = deadzone(pad.axis(Axis::RightX), dz);
    let mut ry = deadzone(pad.axis(Axis::RightY), dz);
    let deadman = pad.held(Button::L2);
    let orient = pad.held(Button::R2);
    // Mode latches: a stick whose meaning L2 (right stick: arm z/roll vs base) or R2 (left stick:
    // x/y vs pitch/yaw) changed while it was deflected drives nothing until it is let go.
    let left_on = lx != 0.0 || ly != 0.0;
    let right_on = rx != 0.0 || ry != 0.0;
    // (A stick deflected on the same tick as the button was not driving anything the old way.)
    if orient != state.prev_orient && left_on && state.prev_stick_on[0] {
        state.stick_latched[0] = true;
    }
    if deadman != state.prev_deadman && right_on && state.prev_stick_on[1] {
        state.stick_latched[1] = true;
    }
    state.prev_orient = orient;
    state.prev_deadman = deadman;
    state.prev_stick_on = [left_on, right_on];
    if !left_on {
        state.stick_latched[0] = false;
    }
    if !right_on {
        state.stick_latched[1] = false;
    }
    if state.stick_latched[0] {
        (lx, ly) = (0.0, 0.0);
    }
    if state.stick_latched[1] {
        (rx, ry) = (0.0, 0.0);
    }
    // Any deflection (latched or not) or the deadman stops a running home/sleep move.
    let cancel_move = left_on || right_on || deadman;
    let lin = cfg.arm.linear_speed * state.speed;
    let ang = cfg.arm.angular_speed * state.speed;
    let mut twist = ArmTwist::default();
    let mut v = [0.0; 3];
    if orient {
        twist.pitch = ang * ly;
        twist.yaw = ang * lx;
    } else {
        v[0] = ly;
        v[1] = lx;
    }
    if !deadman {
        v[2] = ry;
        // Stick right (negative x) rolls clockwise as seen from behind the tool: +roll about tool x.
        twist.roll = -ang * rx;
    }
    // A circular gate: a diagonal (two keys, or a stick corner) is never faster than full stick.
    let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let gate = if norm > 1.0 { 1.0 / norm } else { 1.0 };
    twist.linear = v.map(|c| lin * c * gate);
    let gripper_dir = match (pad.held(Button::Triangle), pad.held(Button::Cross)) {
        (true, false) => 1.0,
        (false, true) => -1.0,
        _ => 0.0,
    };

    let stopped = state.stopped;
    let hold_all = if input_stale {
        Some(ClutchHold::InputStale)
    } else if robot_stale {
        Some(ClutchHold::RobotStale)
    } else if stopped {
        Some(ClutchHold::Stopped)
    } else {
        None
    };
    // The force limit first: the tracker's chase aims at the retreated target.
    for i in 0..2 {
        let f = state.force_of(i, fb);
        state.arms[i].force.update(&state.cfg.force, f, dt);
    }
    // A replay: this tick's recorded frame for each arm, or the reason it ends here.
    let replay_frame = replay_before_tick(
        state,
        ReplayStop {
            stopped,
            input_stale,
            robot_stale,
            moved: cancel_move,
        },
        dt,
        &mut effects,
        &mut msgs,
    );
    let pose_ticks = state.pose_drive(input.tracker.as_ref(), &pad, hold_all, dt, &mut msgs);
    let tracking = state.pose.mode != InputMode::Pad;
    let cfg = &state.cfg;
    let before = state.arms.clone();
    let d_before = state.clearance_at(&[before[0].q, before[1].q]);
    let mut q_meas_used = [None; 2];
    // Pad input with a coupling: both arms' ticks run together (`teleop::coupling`).
    let coupled = !tracking && state.coupling.mode != Coupling::None;
    let mut coupled_ticks: [Option<ArmTick>; 2] = [None; 2];
    for side in Side::BOTH {
        let i = side.index();
        if robot_stale {
            state.arms[i].reseed_pending = true;
        }
        let q_meas = if robot_stale {
            None
        } else {
            measured(&state.arm, fb.q_meas[i])
        };
        q_meas_used[i] = q_meas;
        let pt = pose_ticks[i];
        if pt.hold {
            state.arms[i].hold(cfg, &state.arm);
        }
        let t = ArmTick {
            dt,
            q_meas,
            cancel_move: if tracking { deadman } else { cancel_move },
            frozen: frozen || stopped,
            selected: if tracking {
                pt.drive
            } else {
                state.selected.includes(side) && state.drive.mode == OperateMode::Arm
            },
            twist: if tracking { pt.twist } else { twist },
            gripper_dir,
            gripper_to: pt.gripper_to,
            pose: tracking,
            retreat_in_twist: tracking && pt.drive,
            stick_fraction: None,
            refine_ik: false,
            follow: None,
        };
        // The replay commands the arm: its frame's joints (during the ease-in the move runs) and
        // gripper; the sticks drive nothing (a deflection ended the replay above).
        let t = match replay_frame {
            Some((frame, play)) => ArmTick {
                selected: true,
                twist: ArmTwist::default(),
                gripper_dir: 0.0,
                gripper_to: Some(frame[i][6]),
                follow: play.then(|| Vector6::from_column_slice(&frame[i][..6])),
                ..t
            },
            None => t,
        };
        if coupled {
            coupled_ticks[i] = Some(t);
        } else {
            state.arms[i].tick(cfg, &state.arm, &t, &mut msgs);
        }
    }
    if let [Some(l), Some(r)] = coupled_ticks {
        let input = CoupledTick {
            ticks: [l, r],
            twist,
            live: !frozen && !stopped && state.drive.mode == OperateMode::Arm,
            ease: (lin, ang),
        };
        coupled_tick(
            &mut state.coupling,
            &mut state.arms,
            &state.cfg,
            &state.arm,
            &input,
            &mut msgs,
        );
    }
    let (arm_distance, guard_held) =
        collision_guard(state, &before, d_before, &q_meas_used, &mut msgs);
    replay_after_tick(state, guard_held, &mut msgs);
    if !tracking {
        state
            .coupling
            .finish(&state.cfg, &state.arms, guard_held, &mut msgs);
    }
    let cfg = &state.cfg;

    // Drive mode's gesture (tracker input): the hand on the stencil or a thumbs-up, gated by the
    // persistence. The sticks (L2 + right stick) still drive and win over the gesture.
    let rs = state.tracker_rotation();
    let gesture = if tracking && !frozen {
        state.drive.tick(cfg, input.tracker.as_ref(), &rs, dt)
    } else {
        state.drive.tick(cfg, None, &rs, dt);
        GestureDrive::Off
    };
    let stick = rx != 0.0 || ry != 0.0;
    let gesture_drives = tracking && state.drive.mode == OperateMode::Drive && !stick;
    let cfg = &state.cfg;

    // Base: deadman, acceleration limits, exactly zero on release or staleness.
    let driving = deadman && !frozen && !stopped;
    if driving && gesture_drives && gesture == GestureDrive::Off {
        // Nothing a gesture can drive with (off the board, a bad sensor): stop at once.
        state.base = BaseCommand::default();
    } else if driving {
        let (fv, fw) = match gesture {
            GestureDrive::Command(DriveCommand { v, w }) if gesture_drives => (v, w),
            _ => (ry, rx),
        };
        let b = &cfg.base;
        let vt = b.max_linear * state.speed * fv;
        let wt = b.max_angular * state.speed * fw;
        let dv = b.accel_linear * dt;
        let dw = b.accel_angular * dt;
        state.base.v += (vt - state.base.v).clamp(-dv, dv);
        state.base.w += (wt - state.base.w).clamp(-dw, dw);
    } else {
        state.base = BaseCommand::default();
    }

    let arms_cmd: [ArmCommand; 2] = std::array::from_fn(|i| ArmCommand {
        q: state.arms[i].q.into(),
        gripper: state.arms[i].gripper,
    });
    let arms_status: [ArmStatus; 2] = std::array::from_fn(|i| {
        state.arms[i].status(
            cfg,
            &state.arm,
            state.selected.includes(Side::BOTH[i]),
            fb.q_meas[i],
        )
    });
    let mut arms_status = arms_status;
    let coupling = state.coupling.status();
    for (i, a) in arms_status.iter_mut().enumerate() {
        if coupling.mode != Coupling::None {
            // Coupled: the pad drives both arms, whatever the selection.
            a.selected = true;
        }
        let c = &state.pose.clutch[i];
        a.clutch = c.anchor.is_some();
        a.clutch_note = c.why;
        if tracking {
            a.selected = c.anchor.is_some();
        }
    }
    // The rhythm: the episode limit stops a take, the end of the reset phase starts the next one
    // (only on live input, never while stopped).
    let rcfg = &state.cfg.recording;
    let live = !frozen && !stopped;
    match state.rhythm.tick(rcfg, now, state.recording, live) {
        Some(Ask::StopTake) => {
            state.recording = false;
            effects.push(Effect::StopEpisode);
            state.rhythm.take_ended(rcfg, now);
            state.label.take_stopped();
            msgs.push(Message {
                level: Level::Info,
                text: if rcfg.reset_s > 0.0 {
                    format!(
                        "Episode limit {} s: take stopped (saving); reset the scene, the next take starts in {} s",
                        rcfg.episode_s, rcfg.reset_s
                    )
                } else {
                    format!("Episode limit {} s: take stopped (saving)", rcfg.episode_s)
                },
            });
        }
        Some(Ask::StartTake) => {
            state.recording = state.has_recorder;
            effects.push(Effect::StartEpisode);
            state.rhythm.take_started(now);
            state.label.close();
            msgs.push(Message {
                level: Level::Info,
                text: "Reset over: recording the next take".into(),
            });
        }
        None => {}
    }
    let rhythm = rcfg.active().then(|| state.rhythm.status(rcfg, now));
    let status = TeleopStatus {
        tick: state.tick,
        t: now,
        selected: state.selected,
        speed: state.speed,
        arms: arms_status,
        base: BaseStatus {
            v: state.base.v,
            w: state.base.w,
            deadman: driving,
        },
        input_stale,
        robot_stale,
        stop: stopped,
        arm_distance,
        recording: state.recording,
        rhythm,
        ps_held_s,
        input_mode: state.pose.mode,
        mode: state.drive.mode,
        drive: state.drive.status(),
        tracker: state.tracker_status(),
        coupling,
        replay: state.replay.as_ref().map(ReplayRun::status),
        label: (state.has_recorder && rcfg.label_window_s > 0.0).then(|| state.label.status(now)),
        task: state.task.status(&rcfg.tasks),
    };
    (
        Commands {
            arms: arms_cmd,
            base: state.base,
            effects,
            messages: msgs,
        },
        status,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(bs: &[Button]) -> ButtonSet {
        bs.iter().fold(ButtonSet::default(), |s, b| s.with(*b))
    }

    #[test]
    fn selection_changes_only_on_press_edges() {
        use ArmSelection::*;
        let none = ButtonSet::default();
        // Releases never change the selection.
        assert_eq!(select_on_edges(Both, none, set(&[Button::R1])), Both);
        assert_eq!(select_on_edges(Both, none, none), Both);
        // A press alone selects that arm; the second press of a chord selects both.
        assert_eq!(
            select_on_edges(Both, set(&[Button::L1]), set(&[Button::L1])),
            Left
        );
        assert_eq!(
            select_on_edges(Left, set(&[Button::R1]), set(&[Button::L1, Button::R1])),
            Both
        );
        assert_eq!(
            select_on_edges(
                Right,
                set(&[Button::L1, Button::R1]),
                set(&[Button::L1, Button::R1])
            ),
            Both
        );
        assert_eq!(
            select_on_edges(Both, set(&[Button::R1]), set(&[Button::R1])),
            Right
        );
    }

    #[test]
    fn deadzone_is_rescaled_once() {
        assert_eq!(deadzone(0.1, 0.15), 0.0);
        assert_eq!(deadzone(-1.0, 0.15), -1.0);
        assert!((deadzone(0.575, 0.15) - 0.5).abs() < 1e-12);
        assert_eq!(deadzone(f64::INFINITY, 0.15), 0.0);
    }

    #[test]
    fn non_finite_start_time_is_refused() {
        let e = TeleopState::new(
            TeleopConfig::default(),
            ArmModel::vx300s(),
            [[0.0, -0.96, 1.16, 0.0, -0.3, 0.0]; 2],
            [1.0; 2],
            f64::NAN,
        );
        assert!(matches!(e, Err(TeleopError::BadTime(_))));
    }
}
