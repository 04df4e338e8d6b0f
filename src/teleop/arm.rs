//! One arm inside the teleop step: its SE(3) target, the workspace box, IK with limit checks, the
//! per-arm failure counter and fallback, joint-space moves to named poses, and the joint velocity
//! guard every command passes through. Pure: no I/O, no clock; the caller passes dt and the flags.

use super::config::{IkSolverKind, TeleopConfig, WorkspaceConfig};
use super::force::{approach_axis, ForceLimiter};
use super::types::{ArmStatus, IkStatus, Level, Message, Side};
use crate::kinematics::body::arm_points;
use crate::kinematics::lie::{axis_angle, interpolate, rot, trans};
use crate::kinematics::{
    ikin_dls, ikin_g4, ikin_space, manipulability, ArmModel, DlsParams, IkTolerance,
};
use nalgebra::{Matrix3, Matrix4, Vector3, Vector6};

/// What the sticks ask of one arm this tick (already deadzoned and scaled to m/s and rad/s).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ArmTwist {
    /// Linear velocity in the arm's base frame (m/s).
    pub linear: [f64; 3],
    /// Roll about tool x, pitch about tool y, yaw about base z (rad/s).
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    /// Angular velocity in the arm's base frame (rad/s), applied after roll, pitch and yaw: the
    /// tracker modes' rotation toward the hand's.
    pub spin: [f64; 3],
}

impl ArmTwist {
    pub fn is_zero(&self) -> bool {
        self.linear == [0.0; 3]
            && self.roll == 0.0
            && self.pitch == 0.0
            && self.yaw == 0.0
            && self.spin == [0.0; 3]
    }

    /// Every part times `k`.
    pub fn scaled(&self, k: f64) -> ArmTwist {
        ArmTwist {
            linear: self.linear.map(|v| v * k),
            roll: self.roll * k,
            pitch: self.pitch * k,
            yaw: self.yaw * k,
            spin: self.spin.map(|v| v * k),
        }
    }

    /// The angular speed (rad/s) of the whole twist.
    fn angular_norm(&self) -> f64 {
        Vector3::new(self.roll, self.pitch, self.yaw).norm() + Vector3::from(self.spin).norm()
    }
}

/// Why a joint-space move runs (decides its name in messages and its pace).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MoveKind {
    Home,
    Sleep,
    /// Bringing joints that started outside the buffered limits back inside them.
    Recover,
    /// Easing in to the first frame of a replayed episode (`teleop::replay`).
    Replay,
}

impl MoveKind {
    fn name(self) -> &'static str {
        match self {
            MoveKind::Home => "home",
            MoveKind::Sleep => "sleep",
            MoveKind::Recover => "the buffered joint limits",
            MoveKind::Replay => "the replay's first frame",
        }
    }
}

/// A minimum-jerk joint-space move, advanced by the loop's dt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMove {
    pub kind: MoveKind,
    from: Vector6<f64>,
    to: Vector6<f64>,
    duration: f64,
    elapsed: f64,
}

impl JointMove {
    /// A move from `from` to `to`. Duration: `duration_s` for named poses (stretched so that the
    /// minimum-jerk peak never exceeds the velocity limit); a recovery move runs at half the limit.
    pub fn plan(
        kind: MoveKind,
        from: Vector6<f64>,
        to: Vector6<f64>,
        arm: &ArmModel,
        duration_s: f64,
    ) -> JointMove {
        let mut needed: f64 = 0.0;
        for i in 0..6 {
            needed = needed.max(MIN_JERK_PEAK * (to[i] - from[i]).abs() / arm.limits.velocity[i]);
        }
        let duration = match kind {
            MoveKind::Home | MoveKind::Sleep | MoveKind::Replay => duration_s.max(needed),
            MoveKind::Recover => (2.0 * needed).max(0.5),
        };
        JointMove {
            kind,
            from,
            to,
            duration,
            elapsed: 0.0,
        }
    }

    /// Planned duration (s).
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Where the planned path is `t` seconds after the start (the end pose after the end).
    pub fn at(&self, t: f64) -> Vector6<f64> {
        if t >= self.duration {
            self.to
        } else {
            self.from + (self.to - self.from) * min_jerk((t / self.duration).max(0.0))
        }
    }
}

/// Minimum-jerk profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵; peak ds/dτ is 1.875.
fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// The peak-speed factor of the minimum-jerk profile.
const MIN_JERK_PEAK: f64 = 1.875;

/// Announces the slow move back inside the buffered limits (start-up or a re-seed).
pub fn recover_message(side: Side) -> Message {
    Message {
        level: Level::Warn,
        text: format!(
            "{} arm outside the buffered limits: moving back inside",
            side.upper()
        ),
    }
}

/// Why IK did not give a usable solution.
#[derive(Debug, Clone, Copy, PartialEq)]
enum IkReject {
    NoConvergence,
    JointLimit(usize),
    Jump(usize, f64),
    /// The wrist centre or a finger tip would go below `workspace.table_z`.
    Table,
}

/// Moves every joint from `from` toward `to`, scaled uniformly so that no joint exceeds its velocity
/// limit over `dt` (the direction of the step is kept).
pub fn rate_limit(
    from: &Vector6<f64>,
    to: &Vector6<f64>,
    velocity: &[f64; 6],
    dt: f64,
) -> Vector6<f64> {
    let d = to - from;
    let mut scale: f64 = 1.0;
    for i in 0..6 {
        let max = velocity[i] * dt;
        let a = d[i].abs();
        if a > max {
            scale = scale.min(if a > 0.0 { max / a } else { 0.0 });
        }
    }
    if scale >= 1.0 {
        *to
    } else {
        from + d * scale.max(0.0)
    }
}

/// Re-orthonormalises the target's rotation (Gram–Schmidt): integrating thousands of small rotations
/// must not let it drift off SO(3).
fn orthonormalise(r: &Matrix3<f64>) -> Matrix3<f64> {
    let x = r.column(0).normalize();
    let y0 = r.column(1);
    let y = (y0 - x * x.dot(&y0)).normalize();
    let z = x.cross(&y);
    Matrix3::from_columns(&[x, y, z])
}

/// The pose `t` moved by the twist `tw` over `dt`, before the workspace box: roll and pitch about
/// the pose's own x and y, yaw about the frame's z, then `spin` and `linear` in the frame. The arm
/// integrates its target with it, and the two-arm coupling its midpoint frame (`teleop::coupling`).
pub fn advance(t: &Matrix4<f64>, tw: &ArmTwist, dt: f64) -> Matrix4<f64> {
    let (r, p) = advance_parts(t, tw, dt);
    let mut out = Matrix4::identity();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    out[(0, 3)] = p[0];
    out[(1, 3)] = p[1];
    out[(2, 3)] = p[2];
    out
}

fn advance_parts(t: &Matrix4<f64>, tw: &ArmTwist, dt: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let mut r_new = rot(t);
    if tw.roll != 0.0 {
        r_new *= axis_angle(&Vector3::x(), tw.roll * dt);
    }
    if tw.pitch != 0.0 {
        r_new *= axis_angle(&Vector3::y(), tw.pitch * dt);
    }
    if tw.yaw != 0.0 {
        r_new = axis_angle(&Vector3::z(), tw.yaw * dt) * r_new;
    }
    let spin = Vector3::from(tw.spin) * dt;
    if spin.norm() > 0.0 {
        r_new = axis_angle(&spin.normalize(), spin.norm()) * r_new;
    }
    (
        orthonormalise(&r_new),
        trans(t) + Vector3::from(tw.linear) * dt,
    )
}

/// Roll/pitch/yaw (ZYX) of a rotation, for display only.
pub fn rpy(r: &Matrix3<f64>) -> [f64; 3] {
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let pitch = (-r[(2, 0)]).atan2((r[(0, 0)] * r[(0, 0)] + r[(1, 0)] * r[(1, 0)]).sqrt());
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    [roll, pitch, yaw]
}

/// Distance to the nearer wall along x, y, z (z against the floor at this x); negative outside.
pub fn workspace_margin(w: &WorkspaceConfig, p: &Vector3<f64>) -> [f64; 3] {
    [
        (p[0] - w.x_min).min(w.x_max - p[0]),
        (p[1] - w.y_min).min(w.y_max - p[1]),
        (p[2] - w.z_floor(p[0])).min(w.z_max - p[2]),
    ]
}

/// Clamps a new target position to the box. A coordinate that was already outside (an arm started or
/// parked outside the box, e.g. asleep) may only move toward the box, never further out; inside, the
/// clamp is strict. Returns the clamped position and whether any wall stopped the motion.
pub fn clamp_to_box(
    w: &WorkspaceConfig,
    old: &Vector3<f64>,
    new: &Vector3<f64>,
) -> (Vector3<f64>, bool) {
    let axis = |n: f64, o: f64, lo: f64, hi: f64| n.clamp(lo.min(o), hi.max(o));
    let x = axis(new[0], old[0], w.x_min, w.x_max);
    let y = axis(new[1], old[1], w.y_min, w.y_max);
    let floor_new = w.z_floor(x);
    let z_lo = if old[2] >= w.z_floor(old[0]) {
        floor_new
    } else {
        floor_new.min(old[2])
    };
    let z = new[2].clamp(z_lo, w.z_max.max(old[2]).max(z_lo));
    let out = Vector3::new(x, y, z);
    (out, out != *new)
}

/// Everything the core keeps per arm.
#[derive(Debug, Clone)]
pub struct ArmState {
    pub side: Side,
    /// Joints commanded on the last tick (always what the robot was told).
    pub q: Vector6<f64>,
    /// Where the arm is heading: the last accepted IK solution (q catches up under the velocity guard).
    pub q_goal: Vector6<f64>,
    pub gripper: f64,
    /// Target pose (clamped to the box) and the target at the last IK success.
    pub target: Matrix4<f64>,
    pub good_target: Matrix4<f64>,
    /// The target changed since the last success, or the last attempt failed: IK must run.
    pub ik_pending: bool,
    pub consecutive_fails: u32,
    pub fallback: bool,
    /// Ticks of sustained wall contact (0 = not touching).
    pub wall_ticks: u32,
    pub motion: Option<JointMove>,
    /// The robot's state went stale: re-seed from the measured joints before the next command.
    pub reseed_pending: bool,
    /// Ticks the arm has been blocked in a row (0 = not blocked), for the throttled message.
    pub blocked_ticks: u32,
    /// max_j |q − q_meas| after this tick's command (0 when unmeasured).
    pub lead: f64,
    /// This tick re-seeded the arm at its measured pose (a hold where it is, not a motion).
    pub reseeded: bool,
    /// Blocked and backed off to where the arm is: the sticks drive this arm again only after they
    /// return to neutral (pushing on would only press against the obstacle again).
    pub blocked_latch: bool,
    /// After the measured joints left the command (limp, falling, pushed): the command follows the
    /// measured pose while it keeps moving, so torque back finds the goal where the arm came to rest.
    /// Counts steady ticks; `None` when not following.
    pub following: Option<u32>,
    /// The measured joints of the previous tick.
    last_meas: Option<Vector6<f64>>,
    /// The force limit: its integral and the retreat along the approach axis (`teleop::force`).
    pub force: ForceLimiter,
    // Per-tick results for the status.
    pub ik: IkStatus,
    pub ik_iterations: usize,
    pub at_wall: bool,
    /// This tick's twist was slowed down near a singularity.
    pub slowed: bool,
    /// The factor the singularity scaling applied to this tick's twist (1: none).
    pub slowed_by: f64,
    /// This tick's IK takes one update past the tolerance (`ArmTick::refine_ik`).
    refine_ik: bool,
    /// A sleep move reached the sleep pose: Cartesian input is refused (the pose is outside the box,
    /// where IK toward the sticks' target cannot succeed) until a Home move starts.
    pub asleep: bool,
    /// The sticks pushed while asleep: said once per push.
    asleep_said: bool,
    // Cached kinematics of `q` (recomputed only when q changes).
    cached_q: Vector6<f64>,
    ee_cmd: [f64; 3],
    condition: f64,
    manip: f64,
}

/// The per-arm inputs of one tick.
#[derive(Debug, Clone, Copy)]
pub struct ArmTick {
    pub dt: f64,
    /// Measured joints (finite, wrapped into the URDF range); `None` when unmeasured or stale.
    pub q_meas: Option<Vector6<f64>>,
    /// A stick or the deadman is active: a running home/sleep move stops where it is.
    pub cancel_move: bool,
    /// Input or robot stale: everything holds (joint moves pause).
    pub frozen: bool,
    pub selected: bool,
    pub twist: ArmTwist,
    /// +1 open, −1 close, 0 nothing.
    pub gripper_dir: f64,
    /// Tracker mode: the gripper joint goal from the pinch (approached by `gripper.step` per tick).
    pub gripper_to: Option<f64>,
    /// The twist chases a tracker pose (it may exceed full stick), not a stick.
    pub pose: bool,
    /// The fraction of full stick the twist stands for when the caller already slowed it down near a
    /// singularity by the factor this arm's own scaling asked for (the coupling slows both arms
    /// alike); `None`: measured from the twist.
    pub stick_fraction: Option<f64>,
    /// Coupled arms: IK takes one update past its tolerance, so two arms' errors stay small together.
    pub refine_ik: bool,
    /// The tracker's chase already aims at the retreated target (`force.retreat` is in the twist):
    /// the retreat counts as applied; otherwise the arm adds the change of the retreat to the twist.
    pub retreat_in_twist: bool,
    /// A replayed frame's joints (`teleop::replay`): the command goes there, rate-limited and kept
    /// within the lead of the measured joints like every command; the twist is ignored.
    pub follow: Option<Vector6<f64>>,
}

impl ArmState {
    pub fn new(side: Side, arm: &ArmModel, q: Vector6<f64>, gripper: f64) -> ArmState {
        let target = arm.fk(&q);
        let mut s = ArmState {
            side,
            q,
            q_goal: q,
            gripper: arm.gripper.clamp(gripper),
            target,
            good_target: target,
            ik_pending: false,
            consecutive_fails: 0,
            fallback: false,
            wall_ticks: 0,
            motion: None,
            reseed_pending: false,
            blocked_ticks: 0,
            lead: 0.0,
            reseeded: false,
            blocked_latch: false,
            following: None,
            last_meas: None,
            force: ForceLimiter::default(),
            ik: IkStatus::Hold,
            ik_iterations: 0,
            at_wall: false,
            slowed: false,
            slowed_by: 1.0,
            refine_ik: false,
            asleep: false,
            asleep_said: false,
            cached_q: q,
            ee_cmd: [0.0; 3],
            condition: 0.0,
            manip: 0.0,
        };
        s.refresh_cache(arm, true);
        s
    }

    fn refresh_cache(&mut self, arm: &ArmModel, force: bool) {
        if !force && self.cached_q == self.q {
            return;
        }
        self.cached_q = self.q;
        let t = arm.fk(&self.q);
        self.ee_cmd = [t[(0, 3)], t[(1, 3)], t[(2, 3)]];
        let (m, c) = manipulability(&arm.jacobian(&self.q));
        self.manip = m;
        self.condition = c;
    }

    /// Starts a joint-space move to `to` (see [`JointMove::plan`]).
    pub fn start_move(
        &mut self,
        kind: MoveKind,
        to: Vector6<f64>,
        arm: &ArmModel,
        duration_s: f64,
    ) {
        self.motion = Some(JointMove::plan(kind, self.q, to, arm, duration_s));
        self.asleep = false;
        self.force.reset();
        self.fallback = false;
        self.consecutive_fails = 0;
        self.ik_pending = false;
    }

    /// Stops where the arm is: cancels a joint move and drops any pending target change. The new target
    /// is FK of the held joints, kept inside the box (FK may sit up to the IK tolerance outside it).
    pub fn hold(&mut self, cfg: &TeleopConfig, arm: &ArmModel) {
        let moved = self.moved();
        self.motion = None;
        self.settle(cfg, arm, moved);
        self.force.reset();
    }

    /// A joint move has taken the arm away from where it started (so the target is stale).
    fn moved(&self) -> bool {
        matches!(self.motion, Some(mv) if mv.from != self.q)
    }

    /// Makes q_goal, target and good_target agree with the commanded joints: q_goal = q, target =
    /// good_target = FK(q). The box clamp uses the old target as its reference, except during or after
    /// a joint move (`from_fk`), where the old target is the pre-move pose: then FK(q) itself is the
    /// reference, so a pose outside the box (asleep) is kept and may only move back toward it. Keeps a
    /// running move.
    fn settle(&mut self, cfg: &TeleopConfig, arm: &ArmModel, from_fk: bool) {
        self.q_goal = self.q;
        let fk = arm.fk(&self.q);
        let old = if from_fk {
            trans(&fk)
        } else {
            trans(&self.target)
        };
        self.target = fk;
        let (p, _) = clamp_to_box(&cfg.workspace, &old, &trans(&self.target));
        self.target[(0, 3)] = p[0];
        self.target[(1, 3)] = p[1];
        self.target[(2, 3)] = p[2];
        self.good_target = self.target;
        self.ik_pending = false;
        self.fallback = false;
        self.consecutive_fails = 0;
        self.wall_ticks = 0;
    }

    /// Holds at the measured pose: the command, the goal and the target start again from `q_meas`
    /// (a limp or pushed arm, or the first tick after a robot-state outage). A measured pose outside
    /// the buffered limits starts the slow move back inside them.
    fn reseed(
        &mut self,
        cfg: &TeleopConfig,
        arm: &ArmModel,
        q_meas: &Vector6<f64>,
        why: &str,
        out: &mut Vec<Message>,
    ) {
        self.slowed = false;
        self.slowed_by = 1.0;
        self.motion = None;
        self.reseeded = true;
        self.force.reset();
        self.q = Vector6::from_fn(|i, _| q_meas[i].clamp(arm.limits.lower[i], arm.limits.upper[i]));
        self.settle(cfg, arm, true);
        self.ik = IkStatus::Hold;
        out.push(Message {
            level: Level::Warn,
            text: format!(
                "{} arm {why}: holding at the measured pose",
                self.side.upper()
            ),
        });
        if !arm.limits.within_buffered(&self.q) {
            let to = arm.limits.clamp_buffered(&self.q);
            self.start_move(MoveKind::Recover, to, arm, cfg.home.duration_s);
            out.push(recover_message(self.side));
        }
    }

    /// A re-seed without the message (the arm is still falling after the first one).
    fn reseed_quietly(&mut self, cfg: &TeleopConfig, arm: &ArmModel, q_meas: &Vector6<f64>) {
        self.reseed(cfg, arm, q_meas, "", &mut Vec::new());
    }

    /// The command for this tick, kept within `safety.max_lead_rad` of the measured joints. Returns the
    /// command, whether the clamp held it, and whether the arm counts as blocked; updates `lead`.
    fn track(
        &mut self,
        cfg: &TeleopConfig,
        want: Vector6<f64>,
        q_meas: Option<&Vector6<f64>>,
    ) -> (Vector6<f64>, bool, bool) {
        let Some(qm) = q_meas else {
            self.lead = 0.0;
            return (want, false, false);
        };
        let max_lead = cfg.safety.max_lead_rad;
        let lead_of = |q: &Vector6<f64>| (q - qm).amax();
        let lead_before = lead_of(&self.q);
        // A lead the measured joint opened by moving away (within the divergence slack) may be kept or
        // closed, never grown. A command that would lead further keeps the previous one (every joint:
        // the step's direction is never bent, and the held command is inside the limits).
        let clamped =
            (0..6).any(|i| (want[i] - qm[i]).abs() > max_lead.max((self.q[i] - qm[i]).abs()));
        let q = if clamped { self.q } else { want };
        let lead_after = lead_of(&q);
        // Measured stays put while the command keeps pulling away: blocked before the clamp is reached.
        let blocked = clamped || (lead_after >= 0.5 * max_lead && lead_after > lead_before + 1e-12);
        self.lead = lead_after;
        (q, clamped, blocked)
    }

    fn note_blocked(&mut self, cfg: &TeleopConfig, blocked: bool, out: &mut Vec<Message>) {
        if !blocked {
            self.blocked_ticks = 0;
            return;
        }
        if self
            .blocked_ticks
            .is_multiple_of(cfg.workspace.message_every_ticks.max(1))
        {
            out.push(Message {
                level: Level::Warn,
                text: format!("{} arm blocked: holding", self.side.upper()),
            });
        }
        self.blocked_ticks = self.blocked_ticks.saturating_add(1);
    }

    /// One tick of this arm. Pushes operator messages into `out`.
    pub fn tick(
        &mut self,
        cfg: &TeleopConfig,
        arm: &ArmModel,
        t: &ArmTick,
        out: &mut Vec<Message>,
    ) {
        self.ik_iterations = 0;
        self.at_wall = false;
        self.reseeded = false;
        self.refine_ik = t.refine_ik;
        let vel = &arm.limits.velocity;
        // One command never steps further than the velocity limit over one nominal tick, however long
        // the measured tick was (a loop stall must not become a jump).
        let step_dt = t.dt.min(cfg.dt());
        let q_meas = t.q_meas.as_ref();

        let last_meas = std::mem::replace(&mut self.last_meas, q_meas.copied());
        if let Some(qm) = q_meas {
            // How far the measured arm moved since the last tick (while it falls, fast).
            let moving_by = last_meas.map_or(0.0, |l| (qm - l).amax());
            if self.reseed_pending {
                self.reseed(cfg, arm, qm, "re-seeded after the robot-state outage", out);
            } else if (0..6)
                .any(|i| (self.q[i] - qm[i]).abs() > cfg.safety.max_lead_rad + vel[i] * cfg.dt())
            {
                // The command did not move away (it is clamped): the arm did. Torque off, a fall, a push.
                self.reseed(cfg, arm, qm, "measured joints left the command", out);
                self.following = Some(0);
            } else if let Some(steady) = self.following {
                // Still falling: hold where it is now (quietly); steady for a while: done.
                if moving_by > cfg.safety.follow_motion_rad {
                    self.reseed_quietly(cfg, arm, qm);
                    self.following = Some(0);
                } else if steady + 1 >= cfg.safety.follow_steady_ticks {
                    self.following = None;
                } else {
                    self.following = Some(steady + 1);
                }
            }
            self.reseed_pending = false;
        } else {
            self.following = None;
        }

        if t.frozen {
            // Hold exactly where the last command left the arm, with a target that agrees with it.
            if self.q_goal != self.q || self.target != self.good_target {
                let moved = self.moved();
                self.settle(cfg, arm, moved);
            }
            self.wall_ticks = 0;
            self.blocked_ticks = 0;
            self.ik = if self.motion.is_some() {
                IkStatus::Homing
            } else {
                IkStatus::Hold
            };
            self.lead = q_meas.map_or(0.0, |qm| (self.q - qm).amax());
            self.refresh_cache(arm, false);
            return;
        }

        if t.cancel_move
            && matches!(self.motion, Some(mv) if matches!(mv.kind, MoveKind::Home | MoveKind::Sleep | MoveKind::Replay))
        {
            self.hold(cfg, arm);
            out.push(Message {
                level: Level::Info,
                text: format!(
                    "{} arm: move cancelled by the sticks, holding here",
                    self.side.upper()
                ),
            });
        }

        if let Some(mut mv) = self.motion {
            mv.elapsed += t.dt;
            let want = mv.at(mv.elapsed);
            let (q, _, blocked) = self.track(cfg, rate_limit(&self.q, &want, vel, step_dt), q_meas);
            self.q = q;
            self.q_goal = self.q;
            self.note_blocked(cfg, blocked, out);
            if mv.elapsed >= mv.duration && self.q == mv.to {
                self.motion = None;
                self.q_goal = mv.to;
                self.target = arm.fk(&mv.to);
                self.good_target = self.target;
                self.ik_pending = false;
                self.consecutive_fails = 0;
                self.fallback = false;
                self.asleep = mv.kind == MoveKind::Sleep;
                out.push(Message {
                    level: Level::Info,
                    text: format!("{} arm reached {}", self.side.upper(), mv.kind.name()),
                });
                self.ik = IkStatus::Hold;
            } else {
                self.motion = Some(mv);
                self.ik = IkStatus::Homing;
            }
            self.step_gripper(cfg, arm, t);
            self.refresh_cache(arm, false);
            return;
        }

        if let Some(want) = t.follow {
            // A replayed frame: a joint command like a move's, then the pose agrees with it.
            let (q, _, blocked) = self.track(cfg, rate_limit(&self.q, &want, vel, step_dt), q_meas);
            self.q = q;
            self.q_goal = q;
            self.target = arm.fk(&q);
            self.good_target = self.target;
            self.ik_pending = false;
            self.asleep = false;
            self.wall_ticks = 0;
            self.note_blocked(cfg, blocked, out);
            self.ik = IkStatus::Homing;
            self.step_gripper(cfg, arm, t);
            self.refresh_cache(arm, false);
            return;
        }

        let pushing = t.selected && !t.twist.is_zero();
        if self.asleep {
            // At the sleep pose the sticks' target would leave IK failing against the box forever:
            // the arm holds and says how out, once per push; the gripper still works.
            if pushing && !self.asleep_said {
                out.push(Message {
                    level: Level::Warn,
                    text: format!(
                        "{} arm asleep: Home it first (h, or Options on the pad)",
                        self.side.upper()
                    ),
                });
            }
            self.asleep_said = pushing;
            self.ik = IkStatus::Hold;
            self.wall_ticks = 0;
            self.step_gripper(cfg, arm, t);
            self.lead = q_meas.map_or(0.0, |qm| (self.q - qm).amax());
            self.refresh_cache(arm, false);
            return;
        }
        let saved = (self.target, self.good_target, self.q_goal, self.ik_pending);
        let wall_ticks = self.wall_ticks;
        if self.blocked_latch && !pushing {
            self.blocked_latch = false;
        }
        if self.following.is_some() && pushing {
            // The arm is still coming to rest after a fall: it holds where it is.
            self.blocked_latch = true;
        }
        let driven = pushing && !self.blocked_latch && t.dt > 0.0;
        // The force limit: the change of the retreat moves the target along −(approach axis), through
        // the box, IK and every guard below, whether or not the operator drives this arm.
        let retreat_step = self.force.retreat - self.force.applied;
        let retreating =
            !t.retreat_in_twist && retreat_step != 0.0 && t.dt > 0.0 && self.following.is_none();
        if t.retreat_in_twist && pushing {
            self.force.applied = self.force.retreat;
        }
        let mut twist = if driven { t.twist } else { ArmTwist::default() };
        if retreating {
            let ax = approach_axis(&rot(&self.target));
            for (k, a) in ax.iter().enumerate() {
                twist.linear[k] -= retreat_step * a / t.dt;
            }
        }
        let moving = driven || retreating;
        if moving {
            self.integrate(cfg, &twist, t.dt, out);
        } else {
            self.wall_ticks = 0;
        }

        self.ik = IkStatus::Hold;
        if (t.selected || retreating) && self.ik_pending {
            self.solve(cfg, arm, out);
        }
        // Near a singularity a small twist needs fast joints (A7). The measure is unit-consistent: the
        // joint speed needed per unit of stick (the twist as a fraction f of full stick at full gain).
        // Up to max_joint_speed per unit stick is normal; beyond it the twist is scaled down
        // quadratically (need ≫ allowed gives a crawl, not a spin), and never above max_joint_speed.
        // Moving away from the singularity needs less, so it is never held back.
        // (Speeds over the measured dt: the per-command step cap below is applied separately.)
        let cap = cfg.max_joint_speed * t.dt;
        // A tracker's twist can exceed full stick (f > 1). Then `normal` exceeds `cap`, and away from
        // singularities the twist is scaled linearly to what the joints can do (the IK step stays ≤ cap,
        // so the goal never runs ahead of the command); near one, the crawl still applies.
        let lin = Vector3::from(twist.linear).norm() / cfg.arm.linear_speed;
        let ang = twist.angular_norm() / cfg.arm.angular_speed;
        let f = match t.stick_fraction {
            Some(f) => f,
            None if t.pose => lin.max(ang),
            None => lin.max(ang).min(1.0),
        };
        let normal = f * cap;
        let mut tries = 0;
        let mut scaled_by = 1.0;
        while moving && self.ik == IkStatus::Ok && tries < 3 {
            let need = (self.q_goal - self.q).amax();
            if need <= normal.min(cap) * 1.0001 {
                break;
            }
            let allowed = cap.min(normal * normal / need);
            let scale = 0.95 * allowed / need;
            (self.target, self.good_target, self.q_goal, self.ik_pending) = saved;
            self.wall_ticks = wall_ticks;
            let slower = twist.scaled(scale);
            scaled_by *= scale;
            let mut scratch = Vec::new();
            self.integrate(cfg, &slower, t.dt, &mut scratch);
            self.solve(cfg, arm, &mut scratch);
            tries += 1;
            if self.ik != IkStatus::Ok {
                // Even slower would not solve: hold this tick.
                (self.target, self.good_target, self.q_goal, self.ik_pending) = saved;
                self.ik = IkStatus::Hold;
            }
        }
        self.slowed = scaled_by < 0.999;
        self.slowed_by = scaled_by;
        let cart_vel: [f64; 6] = std::array::from_fn(|i| vel[i].min(cfg.max_joint_speed));
        let want = rate_limit(&self.q, &self.q_goal, &cart_vel, step_dt);
        let (q, clamped, blocked) = self.track(cfg, want, q_meas);
        self.q = q;
        if clamped {
            // No wind-up: while the arm cannot follow, the target does not move on either. And no
            // pressing on: the command backs off to where the arm is (so freeing it moves nothing) and
            // this arm ignores the sticks until they are let go.
            (self.target, self.good_target, self.q_goal, self.ik_pending) = saved;
            if let Some(qm) = q_meas {
                if arm.limits.within_buffered(qm) {
                    self.q = *qm;
                    self.settle(cfg, arm, true);
                    self.lead = 0.0;
                    self.reseeded = true;
                }
            }
            self.blocked_latch = true;
            self.ik = IkStatus::Hold;
        }
        // The retreat counts as applied once the target carrying it was accepted (clear of the walls).
        if retreating && !self.reseeded && self.ik == IkStatus::Ok && !self.at_wall {
            self.force.applied += retreat_step * scaled_by;
        }
        self.note_blocked(cfg, blocked || self.blocked_latch, out);
        self.step_gripper(cfg, arm, t);
        self.refresh_cache(arm, false);
    }

    fn step_gripper(&mut self, cfg: &TeleopConfig, arm: &ArmModel, t: &ArmTick) {
        if let (true, Some(goal)) = (t.selected, t.gripper_to) {
            let step = cfg.gripper.step;
            let goal = arm.gripper.clamp(goal);
            self.gripper = arm
                .gripper
                .clamp(self.gripper + (goal - self.gripper).clamp(-step, step));
        } else if t.selected && t.gripper_dir != 0.0 {
            let g = arm.gripper;
            // "Open" means toward g.open, whichever way the motor counts.
            let dir = if g.open >= g.closed { 1.0 } else { -1.0 };
            self.gripper = g.clamp(self.gripper + dir * t.gripper_dir * cfg.gripper.step);
        }
    }

    fn integrate(&mut self, cfg: &TeleopConfig, tw: &ArmTwist, dt: f64, out: &mut Vec<Message>) {
        let p = trans(&self.target);
        let (r_new, p_want) = advance_parts(&self.target, tw, dt);
        let (p_new, hit) = clamp_to_box(&cfg.workspace, &p, &p_want);
        if hit {
            if self
                .wall_ticks
                .is_multiple_of(cfg.workspace.message_every_ticks.max(1))
            {
                out.push(Message {
                    level: Level::Warn,
                    text: format!("{} arm hit workspace limit", self.side.upper()),
                });
            }
            self.wall_ticks = self.wall_ticks.saturating_add(1);
            self.at_wall = true;
        } else {
            self.wall_ticks = 0;
        }
        let mut t_new = Matrix4::identity();
        t_new.fixed_view_mut::<3, 3>(0, 0).copy_from(&r_new);
        t_new[(0, 3)] = p_new[0];
        t_new[(1, 3)] = p_new[1];
        t_new[(2, 3)] = p_new[2];
        if t_new != self.target {
            self.target = t_new;
            self.ik_pending = true;
        }
    }

    fn run_ik(
        &self,
        cfg: &TeleopConfig,
        arm: &ArmModel,
    ) -> (Result<Vector6<f64>, IkReject>, usize) {
        let tol = IkTolerance {
            eomg: cfg.ik.eomg,
            ev: cfg.ik.ev,
            max_iterations: cfg.ik.max_iterations,
        };
        let solve_from = |seed: &Vector6<f64>, tol: &IkTolerance| match cfg.ik.solver {
            IkSolverKind::Newton => ikin_space(&arm.slist, &arm.m, &self.target, seed, tol),
            IkSolverKind::Dls => {
                let p = DlsParams {
                    home: arm.poses.home,
                    ..DlsParams::default()
                };
                ikin_dls(&arm.slist, &arm.m, &self.target, seed, tol, &p)
            }
            IkSolverKind::G4 => {
                let p = cfg.ik.g4.params(arm.poses.home);
                ikin_g4(&arm.slist, &arm.m, &self.target, seed, tol, &p)
            }
        };
        let one_update = IkTolerance {
            eomg: 0.0,
            ev: 0.0,
            max_iterations: 1,
        };
        let mut sol = solve_from(&self.q_goal, &tol);
        if sol.ok && sol.iterations == 0 {
            // The new target is already within tolerance of the seed. Still take one update, so slow
            // sticks move the arm every tick instead of in 1 mm / 0.01 rad stair-steps.
            let one = solve_from(&self.q_goal, &one_update);
            if one.err_omg <= tol.eomg && one.err_v <= tol.ev && one.q.iter().all(|v| v.is_finite())
            {
                sol = one;
                sol.ok = true;
            }
        }
        if sol.ok && self.refine_ik {
            // Coupled arms: updates past the tolerance, so the pair's relative pose is held well
            // inside it (the tolerance is on the spatial twist: a 0.01 rad error at 0.5 m lets the
            // EE point sit mm off; Newton's error shrinks quadratically).
            let one = solve_from(
                &sol.q,
                &IkTolerance {
                    eomg: 1e-6,
                    ev: 1e-7,
                    max_iterations: 3,
                },
            );
            if one.err_omg <= sol.err_omg
                && one.err_v <= sol.err_v
                && one.q.iter().all(|v| v.is_finite())
            {
                let iterations = sol.iterations + one.iterations;
                sol = one;
                sol.ok = true;
                sol.iterations = iterations;
            }
        }
        if !sol.ok {
            return (Err(IkReject::NoConvergence), sol.iterations);
        }
        let q = arm.limits.wrap(&sol.q);
        if let Some(i) = arm.limits.first_violation(&q) {
            return (Err(IkReject::JointLimit(i)), sol.iterations);
        }
        // Wrist centre and finger tips (commanded gripper) stay above the table, not only the EE point.
        let qa: [f64; 6] = q.into();
        let pts = arm_points(arm, &qa, self.gripper);
        if pts
            .low_points()
            .iter()
            .any(|p| p[2] < cfg.workspace.table_z)
        {
            return (Err(IkReject::Table), sol.iterations);
        }
        // The jump is measured from what the robot was told (q), not from the seed.
        let mut worst = (0, 0.0);
        for i in 0..6 {
            let d = (q[i] - self.q[i]).abs();
            if d > worst.1 {
                worst = (i, d);
            }
        }
        if worst.1 > cfg.ik.max_joint_jump {
            return (Err(IkReject::Jump(worst.0, worst.1)), sol.iterations);
        }
        (Ok(q), sol.iterations)
    }

    fn solve(&mut self, cfg: &TeleopConfig, arm: &ArmModel, out: &mut Vec<Message>) {
        let fb = &cfg.fallback;
        if self.fallback {
            let pulled = interpolate(&self.target, &self.good_target, fb.factor);
            // The screw path between two poses inside the box can bulge out of it: clamp again.
            let (p, _) = clamp_to_box(&cfg.workspace, &trans(&self.target), &trans(&pulled));
            self.target = pulled;
            self.target[(0, 3)] = p[0];
            self.target[(1, 3)] = p[1];
            self.target[(2, 3)] = p[2];
        }
        let (res, iters) = self.run_ik(cfg, arm);
        self.ik_iterations = iters;
        match res {
            Ok(q) => {
                if self.fallback {
                    out.push(Message {
                        level: Level::Info,
                        text: format!("{} arm back in reachable zone", self.side.upper()),
                    });
                }
                self.q_goal = q;
                self.good_target = self.target;
                self.ik_pending = false;
                self.consecutive_fails = 0;
                self.fallback = false;
                self.ik = IkStatus::Ok;
            }
            Err(why) => {
                self.consecutive_fails = self.consecutive_fails.saturating_add(1);
                let n = self.consecutive_fails;
                let name = self.side.name();
                if n == 1 {
                    let text = match why {
                        IkReject::NoConvergence => {
                            format!("IK failed for {name} arm (target out of reach)")
                        }
                        IkReject::JointLimit(i) => format!(
                            "IK solution exceeds {} joint limit ({name} arm)",
                            arm.joint_names[i]
                        ),
                        IkReject::Table => format!(
                            "IK solution puts the {name} arm's wrist or fingers below the table: holding"
                        ),
                        IkReject::Jump(i, d) => format!(
                            "IK solution jumps {d:.2} rad at {} ({name} arm): holding",
                            arm.joint_names[i]
                        ),
                    };
                    out.push(Message {
                        level: Level::Warn,
                        text,
                    });
                }
                if !self.fallback && n >= fb.max_consecutive_fails {
                    self.fallback = true;
                    out.push(Message {
                        level: Level::Warn,
                        text: format!("IK fallback: {name} arm moving back toward reachable zone"),
                    });
                } else if n > 1 && n.is_multiple_of(fb.status_every_ticks.max(1)) {
                    out.push(Message {
                        level: Level::Warn,
                        text: format!(
                            "{} arm: IK failing for {n} ticks, holding last good joints{}",
                            self.side.upper(),
                            if self.fallback {
                                ", fallback active"
                            } else {
                                ""
                            }
                        ),
                    });
                }
                self.ik = if self.fallback {
                    IkStatus::Fallback
                } else {
                    IkStatus::Fail
                };
            }
        }
    }

    pub fn status(
        &self,
        cfg: &TeleopConfig,
        arm: &ArmModel,
        selected: bool,
        q_meas: Option<[f64; 6]>,
    ) -> ArmStatus {
        let p = trans(&self.target);
        let ee_meas = q_meas.and_then(|q| {
            let v = Vector6::from_column_slice(&q);
            if v.iter().all(|x| x.is_finite()) {
                let t = arm.fk(&v);
                Some([t[(0, 3)], t[(1, 3)], t[(2, 3)]])
            } else {
                None
            }
        });
        ArmStatus {
            selected,
            q: self.q.into(),
            gripper: self.gripper,
            target: p.into(),
            target_rpy: rpy(&rot(&self.target)),
            ee_cmd: self.ee_cmd,
            ee_meas,
            q_meas,
            workspace_margin: workspace_margin(&cfg.workspace, &p),
            joint_margin: arm.limits.margins(&self.q),
            ik: self.ik,
            consecutive_fails: self.consecutive_fails,
            fallback_active: self.fallback,
            condition: self.condition,
            manipulability: self.manip,
            ik_iterations: self.ik_iterations,
            at_wall: self.at_wall,
            slowed: self.slowed,
            asleep: self.asleep,
            lead: self.lead,
            blocked: self.blocked_ticks > 0 || self.blocked_latch,
            clutch: false,
            clutch_note: None,
            force: self.force.force.map(|(f, _)| f),
            force_source: self.force.force.map(|(_, s)| s),
            force_limited: self.force.limited,
            retreat: self.force.applied,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limit_scales_uniformly() {
        let from = Vector6::zeros();
        let to = Vector6::new(1.0, 0.5, 0.0, 0.0, 0.0, -0.25);
        let q = rate_limit(&from, &to, &[0.1; 6], 1.0);
        assert!((q[0] - 0.1).abs() < 1e-12);
        assert!((q[1] - 0.05).abs() < 1e-12);
        assert!((q[5] + 0.025).abs() < 1e-12);
        let small = Vector6::repeat(0.01);
        assert_eq!(rate_limit(&from, &small, &[0.1; 6], 1.0), small);
    }

    #[test]
    fn min_jerk_ends_and_peak() {
        assert_eq!(min_jerk(0.0), 0.0);
        assert_eq!(min_jerk(1.0), 1.0);
        let h = 1e-6;
        let peak = (min_jerk(0.5 + h) - min_jerk(0.5 - h)) / (2.0 * h);
        assert!((peak - MIN_JERK_PEAK).abs() < 1e-6);
    }

    #[test]
    fn box_clamp_is_strict_inside_and_monotone_outside() {
        let w = TeleopConfig::default().workspace;
        let (p, hit) = clamp_to_box(
            &w,
            &Vector3::new(0.3, 0.0, 0.3),
            &Vector3::new(0.7, 0.6, 0.5),
        );
        assert!(hit);
        assert_eq!(p, Vector3::new(0.65, 0.5, 0.45));
        // Retracting at the floor raises the floor: the target is pushed up, never below it.
        let old = Vector3::new(0.5, 0.0, w.z_floor(0.5));
        let (p, hit) = clamp_to_box(&w, &old, &Vector3::new(0.45, 0.0, old[2]));
        assert!(hit && (p[2] - w.z_floor(0.45)).abs() < 1e-15);
        // Outside (asleep, below the floor): may rise, may not sink further.
        let old = Vector3::new(0.12, 0.0, 0.1);
        let (p, hit) = clamp_to_box(&w, &old, &Vector3::new(0.12, 0.0, 0.09));
        assert!(hit && p[2] == 0.1);
        let (p, hit) = clamp_to_box(&w, &old, &Vector3::new(0.12, 0.0, 0.11));
        assert!(!hit && p[2] == 0.11);
    }

    #[test]
    fn rpy_of_axis_rotations() {
        let r = axis_angle(&Vector3::x(), 0.3);
        let a = rpy(&r);
        assert!((a[0] - 0.3).abs() < 1e-12 && a[1].abs() < 1e-12 && a[2].abs() < 1e-12);
    }
}
