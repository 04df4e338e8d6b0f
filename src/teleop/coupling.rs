//! Two arms from one pad (issue 14.4). `rigid`: both end effectors move as one body about their
//! midpoint frame, so the grippers' relative pose is held (a shared grip on a tray survives a
//! rotation). `mirror`: the pad drives the left arm and the right arm is its mirror image across the
//! robot's sagittal plane. Pure: poses in, each arm's wanted target out. [`coupled_tick`] runs both
//! arms' own ticks (every guard of `arm.rs`: box, IK with buffered limits, jump check, singularity
//! scaling, step cap, lead clamp) on trial copies and keeps them only when *both* follow their wanted
//! targets exactly; otherwise both hold, so the coupling is never broken. No I/O, no clock.

use super::arm::{advance, clamp_to_box, ArmState, ArmTick, ArmTwist};
use super::config::TeleopConfig;
use super::force::pull_back;
use super::tracker::chase;
use super::types::{Coupling, CouplingStatus, IkStatus, Level, Message, Side};
use crate::kinematics::body::Mount;
use crate::kinematics::lie::{
    axis_angle, matrix_log3, rot, rp_to_trans, so3_to_vec, trans, trans_inv,
};
use crate::kinematics::ArmModel;
use nalgebra::{Matrix3, Matrix4, Vector3};

/// A trial counts as followed when its target is this close to the wanted one (m, rad): far below
/// the IK tolerances, above the rounding of one integration step.
const FOLLOW_TOL: f64 = 1e-7;

/// The mirror ease is done this close to the mirror pose (m, rad); the first coupled move then
/// takes up the rest. (The singularity crawl slows the last micrometres geometrically.)
const EASED_TOL: f64 = 1e-5;

/// The robot-frame pose of an arm's base (the mount: position, yaw about z).
pub fn mount_pose(m: &Mount) -> Matrix4<f64> {
    rp_to_trans(&axis_angle(&Vector3::z(), m.yaw), &Vector3::from(m.xyz))
}

/// A pose in the arm's base frame, in the robot frame.
pub fn to_robot(m: &Mount, t: &Matrix4<f64>) -> Matrix4<f64> {
    mount_pose(m) * t
}

/// A robot-frame pose in the arm's base frame.
pub fn to_base(m: &Mount, t: &Matrix4<f64>) -> Matrix4<f64> {
    trans_inv(&mount_pose(m)) * t
}

/// The reflection across the sagittal plane: the x–z plane of the robot frame through the point
/// midway between the two mounts. Position p → c + S(p − c), rotation R → S R S with
/// S = diag(1, −1, 1): a proper rotation again (the mirrored tool frame has its y axis, across the
/// fingers, flipped, which the symmetric gripper does not tell apart).
pub fn mirror(mounts: &[Mount; 2], t: &Matrix4<f64>) -> Matrix4<f64> {
    let yc = 0.5 * (mounts[0].xyz[1] + mounts[1].xyz[1]);
    let s = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
    let p = trans(t);
    rp_to_trans(
        &(s * rot(t) * s),
        &Vector3::new(p[0], 2.0 * yc - p[1], p[2]),
    )
}

/// The right arm's target (its base frame) that mirrors the left arm's target (the left's base frame).
pub fn mirror_target(mounts: &[Mount; 2], left: &Matrix4<f64>) -> Matrix4<f64> {
    to_base(&mounts[1], &mirror(mounts, &to_robot(&mounts[0], left)))
}

/// Position (m) and rotation (rad) distance between two poses.
pub fn pose_distance(a: &Matrix4<f64>, b: &Matrix4<f64>) -> (f64, f64) {
    let dp = (trans(a) - trans(b)).norm();
    let dr = so3_to_vec(&matrix_log3(&(rot(a).transpose() * rot(b)))).norm();
    (dp, dr)
}

/// The coupling's part of the core state.
#[derive(Debug, Clone)]
pub struct CouplingState {
    pub mode: Coupling,
    /// Rigid: the midpoint frame in the robot frame. It starts at the midpoint of the two targets
    /// with the robot frame's orientation (neither gripper's orientation is the tray's, and the mean
    /// of two opposed rotations is not defined) and turns with the sticks.
    frame: Matrix4<f64>,
    /// Rigid: each arm's target (robot frame) in the midpoint frame, fixed while coupled.
    offsets: [Matrix4<f64>; 2],
    /// Mirror: the right arm is still easing into the mirror of the left (the left holds meanwhile).
    pub easing: bool,
    /// Ticks in a row the pair held (for the throttled message, and the mirror ease's give-up).
    held_ticks: u32,
    holding: bool,
    /// The midpoint frame this tick's commands follow, committed when the collision guard lets them.
    proposed: Option<Matrix4<f64>>,
}

impl Default for CouplingState {
    fn default() -> Self {
        CouplingState {
            mode: Coupling::None,
            frame: Matrix4::identity(),
            offsets: [Matrix4::identity(); 2],
            easing: false,
            held_ticks: 0,
            holding: false,
            proposed: None,
        }
    }
}

/// Why an arm's trial did not follow its wanted target.
fn why_not(a: &ArmState) -> &'static str {
    if a.asleep {
        "asleep, Home it first"
    } else if a.motion.is_some() {
        "in a joint move"
    } else if a.reseeded || a.blocked_latch || a.blocked_ticks > 0 || a.following.is_some() {
        "blocked"
    } else if a.at_wall {
        "at the workspace wall"
    } else if matches!(a.ik, IkStatus::Fail | IkStatus::Fallback) {
        "IK failed or hit a joint limit buffer"
    } else if a.slowed {
        "slowed near a singularity"
    } else {
        "cannot follow"
    }
}

/// The trial followed exactly and without any guard stepping in.
fn followed(a: &ArmState, want: &Matrix4<f64>) -> bool {
    let (dp, dr) = pose_distance(&a.target, want);
    dp <= FOLLOW_TOL
        && dr <= FOLLOW_TOL
        // The command reached the solution this tick: a held tick then moves nothing.
        && a.q == a.q_goal
        && !a.ik_pending
        && matches!(a.ik, IkStatus::Ok | IkStatus::Hold)
        && !a.at_wall
        && !a.slowed
        && !a.reseeded
        && !a.blocked_latch
        && a.blocked_ticks == 0
        && a.following.is_none()
        && a.motion.is_none()
        && !a.asleep
}

impl CouplingState {
    pub fn status(&self) -> CouplingStatus {
        CouplingStatus {
            mode: self.mode,
            easing: self.mode == Coupling::Mirror && self.easing,
            holding: self.holding,
        }
    }

    /// Enters `mode` from the arms' current targets: rigid records the midpoint frame and each
    /// target in it (the relative pose as it is), mirror eases the right arm into the mirror pose
    /// when it is not there yet.
    pub fn enter(&mut self, mode: Coupling, cfg: &TeleopConfig, arms: &[ArmState; 2]) {
        self.mode = mode;
        self.held_ticks = 0;
        self.holding = false;
        self.proposed = None;
        self.anchor(cfg, arms);
    }

    fn anchor(&mut self, cfg: &TeleopConfig, arms: &[ArmState; 2]) {
        let mounts = cfg.mounts.both();
        match self.mode {
            Coupling::None => {}
            Coupling::Rigid => {
                let w = [
                    to_robot(&mounts[0], &arms[0].target),
                    to_robot(&mounts[1], &arms[1].target),
                ];
                let mid = (trans(&w[0]) + trans(&w[1])) * 0.5;
                self.frame = rp_to_trans(&Matrix3::identity(), &mid);
                let inv = trans_inv(&self.frame);
                self.offsets = [inv * w[0], inv * w[1]];
            }
            Coupling::Mirror => {
                let goal = mirror_target(&mounts, &arms[0].target);
                let (dp, dr) = pose_distance(&arms[1].target, &goal);
                self.easing = dp > EASED_TOL || dr > EASED_TOL;
            }
        }
    }

    /// Rigid: each arm's target (its base frame) for the midpoint frame `f`.
    fn rigid_targets(&self, cfg: &TeleopConfig, f: &Matrix4<f64>) -> [Matrix4<f64>; 2] {
        let mounts = cfg.mounts.both();
        [
            to_base(&mounts[0], &(f * self.offsets[0])),
            to_base(&mounts[1], &(f * self.offsets[1])),
        ]
    }

    /// The wanted targets at a fraction `k` of this tick's twist, and the midpoint frame (rigid).
    fn wants(
        &self,
        cfg: &TeleopConfig,
        arms: &[ArmState; 2],
        twist: &ArmTwist,
        ease: (f64, f64),
        dt: f64,
        k: f64,
    ) -> ([Matrix4<f64>; 2], Option<Matrix4<f64>>) {
        let mounts = cfg.mounts.both();
        match self.mode {
            Coupling::Rigid => {
                let f = advance(&self.frame, &twist.scaled(k), dt);
                (self.rigid_targets(cfg, &f), Some(f))
            }
            Coupling::Mirror if self.easing => {
                // The left holds; the right chases the mirror pose at the pad's full-stick speeds.
                let left = arms[0].target;
                let goal = mirror_target(&mounts, &left);
                let (linear, spin) = chase(&arms[1].target, &goal, dt, ease.0, ease.1);
                let tw = ArmTwist {
                    linear,
                    spin,
                    ..ArmTwist::default()
                };
                ([left, advance(&arms[1].target, &tw.scaled(k), dt)], None)
            }
            Coupling::Mirror | Coupling::None => {
                // The left moves like a single arm (sliding along a wall: the box is symmetric, so
                // the mirror of a pose inside it is inside it too); the right is its mirror image.
                let old = arms[0].target;
                let mut left = advance(&old, &twist.scaled(k), dt);
                let (p, _) = clamp_to_box(&cfg.workspace, &trans(&old), &trans(&left));
                for r in 0..3 {
                    left[(r, 3)] = p[r];
                }
                ([left, mirror_target(&mounts, &left)], None)
            }
        }
    }

    /// What the step should do after the collision guard: commit this tick's frame unless the guard
    /// held the pair; re-anchor when an arm's own safety moved it off the coupled path (a re-seed, a
    /// back-off, a recovery move); finish or give up the mirror ease.
    pub fn finish(
        &mut self,
        cfg: &TeleopConfig,
        arms: &[ArmState; 2],
        guard_held: bool,
        out: &mut Vec<Message>,
    ) {
        if self.mode == Coupling::None {
            self.proposed = None;
            self.holding = false;
            return;
        }
        let proposed = self.proposed.take();
        if guard_held {
            self.holding = true;
        } else if let Some(f) = proposed {
            self.frame = f;
        }
        if self.holding {
            self.held_ticks = self.held_ticks.saturating_add(1);
        } else {
            self.held_ticks = 0;
        }
        let off_path = arms.iter().any(|a| a.reseeded || a.motion.is_some());
        if off_path {
            self.anchor(cfg, arms);
        }
        if self.mode == Coupling::Mirror && self.easing {
            let mounts = cfg.mounts.both();
            let (dp, dr) = pose_distance(&arms[1].target, &mirror_target(&mounts, &arms[0].target));
            if dp <= EASED_TOL && dr <= EASED_TOL {
                self.easing = false;
                out.push(Message {
                    level: Level::Info,
                    text: "Mirror: the right arm mirrors the left; the pad drives the left arm"
                        .into(),
                });
            } else if self.held_ticks >= cfg.workspace.message_every_ticks.max(1) {
                self.mode = Coupling::None;
                self.easing = false;
                self.holding = false;
                out.push(Message {
                    level: Level::Warn,
                    text: "Mirror refused: the right arm cannot reach the mirror of the left; \
                           coupling off (move the left arm and try again)"
                        .into(),
                });
            }
        }
    }
}

/// This tick's inputs for the coupled pair.
pub struct CoupledTick {
    /// Each arm's tick as the step built it (dt, measured joints, flags); twist, selection and
    /// gripper are set here.
    pub ticks: [ArmTick; 2],
    /// The pad's twist (m/s, rad/s): the midpoint frame's (rigid) or the left arm's (mirror).
    pub twist: ArmTwist,
    /// The pad may move the pair: live input, no stop, arm mode, time passed.
    pub live: bool,
    /// The mirror ease's speeds (m/s, rad/s): the pad's full stick at the current gain.
    pub ease: (f64, f64),
}

/// One tick of both arms under the coupling. Tries the wanted targets at the full twist, then
/// slowed by the slower arm's singularity factor or halved toward a wall (at most six trials); keeps
/// the first trial that both arms follow exactly. If none does, both arms hold (an arm whose lead clamp backed
/// it off to its measured pose keeps that back-off: no pressing on), with a throttled message.
pub fn coupled_tick(
    st: &mut CouplingState,
    arms: &mut [ArmState; 2],
    cfg: &TeleopConfig,
    model: &ArmModel,
    input: &CoupledTick,
    out: &mut Vec<Message>,
) {
    let dt = input.ticks[0].dt;
    let pad_gripper = input.ticks[0].gripper_dir;
    let mirror = st.mode == Coupling::Mirror;
    // Rigid: both grippers with the pad; mirror: the left with the pad, the right follows it.
    let tick_of = |i: usize, twist: ArmTwist, left_gripper: f64| -> ArmTick {
        let mut t = input.ticks[i];
        // Live, the pad drives both arms whatever the selection; otherwise (Drive mode, a stop,
        // stale input) the step's own flags hold them, grippers included.
        t.selected |= input.live;
        t.pose = true;
        t.retreat_in_twist = true;
        t.refine_ik = true;
        t.twist = twist;
        t.gripper_to = None;
        t.gripper_dir = pad_gripper;
        if mirror && i == 1 {
            t.gripper_dir = 0.0;
            t.gripper_to = Some(left_gripper);
        }
        t
    };
    // A hold ticks the arm without a twist. While the sticks still push, a blocked arm's latch is
    // kept (as a single arm's is until the sticks are let go): it must not press on every other tick.
    let pushing = input.live && !input.twist.is_zero();
    let hold = |arms: &mut [ArmState; 2], skip: [bool; 2], out: &mut Vec<Message>| {
        for i in 0..2 {
            if !skip[i] {
                let latched = arms[i].blocked_latch;
                let t = tick_of(i, ArmTwist::default(), arms[0].gripper);
                arms[i].tick(cfg, model, &t, out);
                arms[i].blocked_latch |= latched && pushing;
            }
        }
    };
    st.proposed = None;
    st.holding = false;
    let retreat_moves = arms.iter().any(|a| a.force.retreat != a.force.applied);
    let asks = !input.twist.is_zero() || (mirror && st.easing) || retreat_moves;
    if !input.live || !asks || dt <= 0.0 {
        hold(arms, [false; 2], out);
        return;
    }
    let mut first: Option<([ArmState; 2], [Vec<Message>; 2])> = None;
    // Near a singularity an arm's own scaling would slow its twist alone (and break the coupling):
    // both twists are slowed by the factor the slower arm asks for (`slow`), each arm told the stick
    // fraction of its full twist, so it allows no more joint speed than it would alone. A wall halves
    // the step (`short`): it is approached, not jumped to.
    let (mut slow, mut short) = (1.0f64, 1.0f64);
    let mut full_fraction = [0.0; 2];
    let mut slowed = [false; 2];
    for attempt in 0..6 {
        let k = slow * short;
        let (wants, frame) = st.wants(cfg, arms, &input.twist, input.ease, dt, k);
        let mut trial = arms.clone();
        let mut said: [Vec<Message>; 2] = Default::default();
        let mut ok = true;
        for i in 0..2 {
            // The force limit's retreat is an offset of the coupled target (as in tracker mode).
            let want = pull_back(&wants[i], trial[i].force.retreat);
            let (linear, spin) = chase(&trial[i].target, &want, dt, f64::INFINITY, f64::INFINITY);
            if attempt == 0 {
                full_fraction[i] = (Vector3::from(linear).norm() / cfg.arm.linear_speed)
                    .max(Vector3::from(spin).norm() / cfg.arm.angular_speed);
            }
            let tw = ArmTwist {
                linear,
                spin,
                ..ArmTwist::default()
            };
            let mut t = tick_of(i, tw, trial[0].gripper);
            if slow < 1.0 {
                t.stick_fraction = Some(full_fraction[i] * short);
            }
            trial[i].tick(cfg, model, &t, &mut said[i]);
            ok &= followed(&trial[i], &want);
        }
        if ok {
            *arms = trial;
            for (i, m) in said.into_iter().enumerate() {
                out.extend(m);
                arms[i].slowed |= slowed[i];
            }
            st.proposed = frame;
            return;
        }
        // Only a wall or a singularity can be helped by a shorter step.
        let shorter = trial.iter().all(followed_or_short);
        let by = trial.iter().map(|a| a.slowed_by).fold(1.0, f64::min);
        for i in 0..2 {
            slowed[i] |= trial[i].slowed;
        }
        if first.is_none() {
            first = Some((trial, said));
        }
        if !shorter {
            break;
        }
        if by < 0.999 {
            slow *= by;
        } else {
            short *= 0.5;
        }
    }
    // Both hold. An arm the lead clamp backed off keeps its back-off (safety before the coupling).
    let Some((trial, said)) = first else {
        hold(arms, [false; 2], out);
        return;
    };
    let mut skip = [false; 2];
    for i in 0..2 {
        if trial[i].reseeded && trial[i].blocked_latch && !arms[i].blocked_latch {
            arms[i] = trial[i].clone();
            out.extend(said[i].iter().cloned());
            skip[i] = true;
        }
    }
    hold(arms, skip, out);
    for i in 0..2 {
        // The arm that cannot follow shows (and counts) its block as it would alone.
        if !skip[i] && trial[i].blocked_ticks > 0 {
            arms[i].blocked_ticks = trial[i].blocked_ticks;
        }
    }
    st.holding = true;
    let blame = (0..2)
        .find(|&i| !followed_ignoring_target(&trial[i]))
        .unwrap_or(0);
    if st
        .held_ticks
        .is_multiple_of(cfg.workspace.message_every_ticks.max(1))
    {
        out.push(Message {
            level: Level::Warn,
            text: format!(
                "{}: {} arm {}: both arms hold",
                if mirror { "Mirror" } else { "Rigid" },
                Side::BOTH[blame].upper(),
                why_not(&trial[blame])
            ),
        });
    }
}

/// Nothing but a wall or a singularity stopped this trial (a shorter step may pass).
fn followed_or_short(a: &ArmState) -> bool {
    !a.asleep
        && a.motion.is_none()
        && !a.reseeded
        && !a.blocked_latch
        && a.blocked_ticks == 0
        && a.following.is_none()
        && !matches!(a.ik, IkStatus::Fail | IkStatus::Fallback)
}

/// No guard stepped in (the target itself may still differ: the other arm's fault).
fn followed_ignoring_target(a: &ArmState) -> bool {
    followed_or_short(a) && !a.at_wall && !a.slowed && !a.ik_pending
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirror_is_an_involution_and_reflects_y() {
        let mounts = TeleopConfig::default().mounts.both();
        let t = rp_to_trans(
            &(axis_angle(&Vector3::z(), 0.4) * axis_angle(&Vector3::x(), 0.3)),
            &Vector3::new(0.3, 0.1, 0.2),
        );
        let r = mirror_target(&mounts, &t);
        // Left base y = 0.1 → robot y = 0.4 → mirror −0.4 → right base −0.1.
        assert!((trans(&r) - Vector3::new(0.3, -0.1, 0.2)).norm() < 1e-12);
        assert!((rot(&r).determinant() - 1.0).abs() < 1e-12);
        let back = to_base(&mounts[0], &mirror(&mounts, &to_robot(&mounts[1], &r)));
        let (dp, dr) = pose_distance(&back, &t);
        assert!(dp < 1e-12 && dr < 1e-9);
        // A yaw to the left mirrors to a yaw to the right.
        let yaw = |m: &Matrix4<f64>| m[(1, 0)].atan2(m[(0, 0)]);
        assert!((yaw(&r) + yaw(&t)).abs() < 1e-12);
    }
}
