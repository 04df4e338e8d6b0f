//! The simulated Mobile ALOHA, the embedded default robot, built to fail the way the hardware does.
//!
//! - **Servos.** Each joint is a P-only position loop with a current (torque) limit, as a Dynamixel in
//!   position mode: servo torque `clamp(K·(goal − q), ±τmax)`, joint speed `(servo + gravity) / (K·τ)`
//!   capped at the model's velocity limit. Under gravity (lumped link masses on `kinematics::body`'s
//!   points, `physics`) the loop settles a little below its goal, more with an object in the gripper.
//!   `effort` is the servo torque: the gravity hold at rest, more while moving, saturating at τmax when
//!   the joint is stalled.
//! - **Contact.** Each arm as the teleop core's capsules (`kinematics::body::arm_capsules`, mounted where
//!   `SimParams::mounts` say) and its wrist centre / EE / finger tips against the table plane: an arm in
//!   contact does not move deeper into it (a joint whose step would go deeper stops; it may move out),
//!   and `contacts()` names what touches (`"left-right"`, `"left-table"`, …).
//! - **Faults** (`inject`, from headless scripts, docs/HEADLESS.md): block an arm (it stalls where it
//!   is, effort rises), torque off (shoulder and elbow slump to a rest pose while joint_states keep
//!   coming) and on (the servos drive back to their last goal), stop / resume joint_states (the
//!   readings keep their old stamp and `stale()` says why), grasp an object of a given width (the
//!   fingers stop there, the gripper effort rises, the arm carries a payload) and release it.
//! - Grippers, plausible velocities, a base that integrates cmd_vel into odometry and stops by itself
//!   300 ms after the last command (as the real driver), and three cameras rendering a synthetic scene
//!   (`scene`).
//!
//! Everything is a function of the times passed to `poll` and the calls in between, so a session on a
//! simulated clock is reproducible. It may not contain teleop logic: it only follows commands.

mod physics;
mod scene;

pub use physics::ArmMasses;
pub use scene::{SceneRenderer, SceneState, CAMERAS, HEIGHT, TABLE_Z, WIDTH};

use crate::kinematics::body::Mount;
use crate::kinematics::ArmModel;
use crate::robot::{ArmReading, BaseState, CameraFrame, Robot, RobotState, SimFault, StreamHealth};
use crate::teleop::{ArmCommand, Side, TeleopConfig};
use physics::{ArmBody, Penetration};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How the cameras render.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraMode {
    /// A camera thread renders from a snapshot of the simulation at `hz`, off the control thread
    /// (live sessions).
    Thread { hz: f64 },
    /// Render in `latest_frames`, only when asked and only if the scene moved since the last render
    /// (simulated-clock sessions: deterministic, and free when nobody records).
    OnDemand,
    /// No cameras at all.
    Off,
}

/// The simulator's physical constants (defaults follow the real hardware's feel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimParams {
    /// Time constant of the joint position loops (s): joint speed = (servo + gravity torque) / (K·τ),
    /// so an unloaded joint closes its error like a first-order lag with this τ.
    pub arm_tau: f64,
    /// Position-loop stiffness K per joint (N·m/rad): the sag under a gravity torque τg is τg / K.
    pub stiffness: [f64; 6],
    /// Servo torque (current) limit per joint (N·m): the effort of a stalled joint saturates here.
    pub torque_limit: [f64; 6],
    /// Lumped link masses for the gravity torque (kg).
    pub masses: ArmMasses,
    /// Mass a grasped object adds at the EE (kg).
    pub payload_kg: f64,
    /// Torque off: shoulder and elbow slump toward this pose (rad) with this time constant (s).
    pub limp_rest: [f64; 2],
    pub limp_tau: f64,
    pub gripper_tau: f64,
    /// Gripper motor velocity limit (rad/s).
    pub gripper_velocity: f64,
    /// Gripper effort per rad of error between command and position, and its current limit.
    pub gripper_stiffness: f64,
    pub gripper_effort_limit: f64,
    /// Where each arm's base sits on the robot (left, right), as the teleop config's `[mounts]`.
    pub mounts: [Mount; 2],
    /// Link capsule radius (m), as the teleop config's `collision.link_radius`.
    pub link_radius: f64,
    /// The table plane (m, robot frame): the physical table, a little below the plane the teleop
    /// core guards (`workspace.table_z`), so the guard acts before anything touches.
    pub table_z: f64,
    /// How far links may press into a contact before they stop (m): what "touching" reaches.
    pub contact_give: f64,
    /// The base driver zeroes cmd_vel this long after the last command (s).
    pub base_timeout: f64,
    /// Base acceleration limits of the physical base (m/s², rad/s²).
    pub base_accel: f64,
    pub base_accel_angular: f64,
    /// Integration step (s); a poll interval is split into steps no longer than this.
    pub max_step: f64,
    /// Initial gripper motor joint (rad).
    pub initial_gripper: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        let mounts = crate::teleop::config::MountsConfig::default().both();
        SimParams {
            arm_tau: 0.025,
            stiffness: [150.0, 250.0, 200.0, 60.0, 60.0, 40.0],
            torque_limit: [12.0, 24.0, 20.0, 6.0, 6.0, 4.0],
            masses: crate::kinematics::gravity::VX300S_MASSES,
            payload_kg: 0.3,
            limp_rest: [-1.70, 1.50],
            limp_tau: 0.15,
            gripper_tau: 0.08,
            gripper_velocity: 4.0,
            gripper_stiffness: 0.4,
            gripper_effort_limit: 1.0,
            mounts,
            link_radius: crate::teleop::config::CollisionConfig::default().link_radius,
            table_z: TABLE_Z,
            contact_give: 0.002,
            base_timeout: 0.3,
            base_accel: 0.8,
            base_accel_angular: 2.0,
            max_step: 0.005,
            initial_gripper: 1.0,
        }
    }
}

impl SimParams {
    /// The defaults with the robot geometry the teleop config describes (mounts, link radius).
    pub fn from_config(cfg: &TeleopConfig) -> Self {
        SimParams {
            mounts: cfg.mounts.both(),
            link_radius: cfg.collision.link_radius,
            ..SimParams::default()
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct SimArm {
    q: [f64; 6],
    dq: [f64; 6],
    q_cmd: [f64; 6],
    g: f64,
    dg: f64,
    g_cmd: f64,
    /// Faults: stalled against an obstacle; servos limp; an object of this normalised width held.
    blocked: bool,
    limp: bool,
    grasp: Option<f64>,
    /// An external force on the EE point (N, arm base frame): a `push` fault.
    push: [f64; 3],
}

#[derive(Debug, Clone, Copy, Default)]
struct SimBase {
    v: f64,
    w: f64,
    x: f64,
    y: f64,
    theta: f64,
    cmd: (f64, f64),
    /// Loop time of the last cmd_vel (the poll before it).
    cmd_t: Option<f64>,
}

struct CameraThread {
    scene: Arc<Mutex<Option<SceneState>>>,
    frames: Arc<Mutex<Vec<Arc<CameraFrame>>>>,
    stop: Arc<AtomicBool>,
    join: Option<JoinHandle<()>>,
}

pub struct SimRobot {
    model: ArmModel,
    params: SimParams,
    arms: [SimArm; 2],
    base: SimBase,
    now: Option<f64>,
    /// joint_states stopped (a fault): `poll` repeats these readings, stamps and all.
    frozen: Option<[Option<ArmReading>; 2]>,
    state_stopped: bool,
    last_readings: [Option<ArmReading>; 2],
    contacts: Vec<String>,
    cameras: CameraMode,
    renderer: Option<SceneRenderer>,
    on_demand: Vec<Arc<CameraFrame>>,
    on_demand_stamp: Option<f64>,
    seq: u64,
    thread: Option<CameraThread>,
}

impl SimRobot {
    /// Both arms at the model's home pose, base at the origin.
    pub fn new(model: ArmModel, cameras: CameraMode) -> Self {
        Self::with_params(model, cameras, SimParams::default())
    }

    pub fn with_params(model: ArmModel, cameras: CameraMode, params: SimParams) -> Self {
        let home = model.poses.home;
        let g = model.gripper.clamp(params.initial_gripper);
        let arm = SimArm {
            q: home,
            dq: [0.0; 6],
            q_cmd: home,
            g,
            dg: 0.0,
            g_cmd: g,
            blocked: false,
            limp: false,
            grasp: None,
            push: [0.0; 3],
        };
        let mut robot = SimRobot {
            renderer: None,
            model,
            params,
            arms: [arm; 2],
            base: SimBase::default(),
            now: None,
            frozen: None,
            state_stopped: false,
            last_readings: [None; 2],
            contacts: Vec::new(),
            cameras,
            on_demand: Vec::new(),
            on_demand_stamp: None,
            seq: 0,
            thread: None,
        };
        // Start settled: the servos already hold the home goal against gravity.
        for k in 0..2 {
            let sag = robot.sag(&robot.arms[k]);
            robot.arms[k].q = std::array::from_fn(|i| home[i] + sag[i]);
        }
        match cameras {
            CameraMode::Thread { hz } => {
                robot.thread = Some(spawn_camera_thread(&robot.model, params.mounts, hz))
            }
            CameraMode::OnDemand => {
                robot.renderer = Some(SceneRenderer::with_mounts(&robot.model, params.mounts))
            }
            CameraMode::Off => {}
        }
        robot
    }

    fn scene(&self, t: f64) -> SceneState {
        SceneState {
            t,
            q: [self.arms[0].q, self.arms[1].q],
            gripper: [self.arms[0].g, self.arms[1].g],
            base: [self.base.x, self.base.y, self.base.theta],
        }
    }

    fn payload(&self, a: &SimArm) -> f64 {
        if a.grasp.is_some() {
            self.params.payload_kg
        } else {
            0.0
        }
    }

    fn gravity(&self, a: &SimArm) -> [f64; 6] {
        physics::gravity_torque(&self.model, &self.params.masses, &a.q, self.payload(a))
    }

    /// Where an unblocked P loop settles relative to its goal (rad): gravity torque / stiffness, a few
    /// iterations of the fixed point (gravity depends on the pose).
    fn sag(&self, a: &SimArm) -> [f64; 6] {
        let mut probe = *a;
        let mut sag = [0.0; 6];
        for _ in 0..8 {
            let g = self.gravity(&probe);
            sag = std::array::from_fn(|i| g[i] / self.params.stiffness[i]);
            probe.q = std::array::from_fn(|i| a.q_cmd[i] + sag[i]);
        }
        sag
    }

    /// The torque each servo applies (N·m): P loop, current-limited; zero when limp.
    fn servo_torque(&self, a: &SimArm) -> [f64; 6] {
        let p = &self.params;
        std::array::from_fn(|i| {
            if a.limp {
                0.0
            } else {
                (p.stiffness[i] * (a.q_cmd[i] - a.q[i]))
                    .clamp(-p.torque_limit[i], p.torque_limit[i])
            }
        })
    }

    /// Joint speeds the servos and gravity would produce now (rad/s), before any contact.
    fn free_velocity(&self, a: &SimArm) -> [f64; 6] {
        let p = &self.params;
        let vlim = self.model.limits.velocity;
        if a.blocked {
            return [0.0; 6];
        }
        if a.limp {
            // Gear friction holds the wrist; shoulder and elbow slump onto their rest.
            let mut v = [0.0; 6];
            for (k, i) in [1usize, 2].into_iter().enumerate() {
                v[i] = ((p.limp_rest[k] - a.q[i]) / p.limp_tau).clamp(-vlim[i], vlim[i]);
            }
            return v;
        }
        let servo = self.servo_torque(a);
        let grav = self.gravity(a);
        let ext = self.push_torque(a);
        std::array::from_fn(|i| {
            ((servo[i] + grav[i] + ext[i]) / (p.stiffness[i] * p.arm_tau)).clamp(-vlim[i], vlim[i])
        })
    }

    /// The joint torques of the external force on the EE point: Jᵀ of the point (a point p moves at
    /// v + ω × p per unit joint rate), so at rest the servos hold it and their effort shows it.
    fn push_torque(&self, a: &SimArm) -> [f64; 6] {
        if a.push == [0.0; 3] {
            return [0.0; 6];
        }
        let q = nalgebra::Vector6::from_column_slice(&a.q);
        let t = self.model.fk(&q);
        let p = nalgebra::Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
        let f = nalgebra::Vector3::from(a.push);
        let js = self.model.jacobian(&q);
        std::array::from_fn(|j| {
            let w = nalgebra::Vector3::new(js[(0, j)], js[(1, j)], js[(2, j)]);
            let v = nalgebra::Vector3::new(js[(3, j)], js[(4, j)], js[(5, j)]);
            f.dot(&(v + w.cross(&p)))
        })
    }

    fn body(&self, k: usize, q: &[f64; 6]) -> ArmBody {
        physics::arm_body(
            &self.model,
            &self.params.mounts[k],
            q,
            self.arms[k].g,
            self.params.link_radius,
        )
    }

    /// Move arm `k` by `step`, except where that goes deeper into a contact: the whole step if it may,
    /// else joint by joint, each as far as it may (bisection), in joint order.
    fn step_arm(&mut self, k: usize, step: [f64; 6]) {
        let other = self.body(1 - k, &self.arms[1 - k].q);
        let (table_z, give) = (self.params.table_z, self.params.contact_give);
        let pen = |q: &[f64; 6]| Penetration::of(&self.body(k, q), &other, table_z);
        let mut q = self.arms[k].q;
        let mut now = pen(&q);
        let full: [f64; 6] = std::array::from_fn(|i| q[i] + step[i]);
        let next = pen(&full);
        if now.allows(&next, give) {
            self.arms[k].q = full;
            return;
        }
        for i in 0..6 {
            if step[i] == 0.0 {
                continue;
            }
            let mut trial = q;
            trial[i] += step[i];
            let p = pen(&trial);
            if now.allows(&p, give) {
                q = trial;
                now = p;
                continue;
            }
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..8 {
                let mid = 0.5 * (lo + hi);
                trial[i] = q[i] + mid * step[i];
                if now.allows(&pen(&trial), give) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            if lo > 0.0 {
                q[i] += lo * step[i];
                now = pen(&q);
            }
        }
        self.arms[k].q = q;
    }

    fn integrate(&mut self, h: f64) {
        let p = self.params;
        for k in 0..2 {
            let v = self.free_velocity(&self.arms[k]);
            if v.iter().any(|x| *x != 0.0) {
                self.step_arm(k, v.map(|x| x * h));
            }
            let gr = self.model.gripper;
            let a = &mut self.arms[k];
            let v =
                ((a.g_cmd - a.g) / p.gripper_tau).clamp(-p.gripper_velocity, p.gripper_velocity);
            let mut g = a.g + v * h;
            if let Some(w) = a.grasp {
                // The object: the fingers close no further than its width (they may open).
                let (now, next) = (gr.normalise(a.g), gr.normalise(g));
                if next < now && next < w {
                    g = gr.closed + now.min(w) * (gr.open - gr.closed);
                }
            }
            a.g = g;
        }
        let b = &mut self.base;
        let (vt, wt) = b.cmd;
        b.v += (vt - b.v).clamp(-p.base_accel * h, p.base_accel * h);
        b.w += (wt - b.w).clamp(-p.base_accel_angular * h, p.base_accel_angular * h);
        let mid = b.theta + 0.5 * b.w * h;
        b.x += b.v * mid.cos() * h;
        b.y += b.v * mid.sin() * h;
        b.theta = wrap_angle(b.theta + b.w * h);
    }

    /// What touches what now: `"left-right"`, `"left-table"`, `"right-table"`.
    fn find_contacts(&self) -> Vec<String> {
        let bodies = [0, 1].map(|k| self.body(k, &self.arms[k].q));
        let mut out = Vec::new();
        if Penetration::of(&bodies[0], &bodies[1], self.params.table_z).arm > 0.0 {
            out.push("left-right".to_string());
        }
        for (k, name) in ["left", "right"].iter().enumerate() {
            if bodies[k].low_z < self.params.table_z {
                out.push(format!("{name}-table"));
            }
        }
        out
    }

    /// The joint torque reading (N·m): what each servo applies (the gravity hold at rest, saturating
    /// at its current limit when stalled), zero when limp.
    fn effort(&self, a: &SimArm) -> [f64; 6] {
        self.servo_torque(a)
    }

    fn gripper_effort(&self, a: &SimArm) -> f64 {
        let p = &self.params;
        (p.gripper_stiffness * (a.g_cmd - a.g))
            .clamp(-p.gripper_effort_limit, p.gripper_effort_limit)
    }
}

fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

fn spawn_camera_thread(model: &ArmModel, mounts: [Mount; 2], hz: f64) -> CameraThread {
    let scene: Arc<Mutex<Option<SceneState>>> = Arc::new(Mutex::new(None));
    let frames: Arc<Mutex<Vec<Arc<CameraFrame>>>> = Arc::new(Mutex::new(Vec::new()));
    let stop = Arc::new(AtomicBool::new(false));
    let (s, f, st) = (scene.clone(), frames.clone(), stop.clone());
    let renderer = SceneRenderer::with_mounts(model, mounts);
    let period = Duration::from_secs_f64(1.0 / hz.clamp(1.0, 200.0));
    let join = std::thread::Builder::new()
        .name("sim-cameras".into())
        .spawn(move || {
            let mut seq = 0u64;
            let mut last: Option<f64> = None;
            let start = Instant::now();
            let mut k = 0u32;
            while !st.load(Ordering::Relaxed) {
                k += 1;
                let state = s.lock().ok().and_then(|g| *g);
                if let Some(state) = state {
                    // A frame per period, like a free-running camera; skip if the sim has not moved.
                    if last != Some(state.t) {
                        last = Some(state.t);
                        let out = renderer.render_all(&state, seq);
                        seq += 1;
                        if let Ok(mut slot) = f.lock() {
                            *slot = out;
                        }
                    }
                }
                let due = start + period * k;
                let now = Instant::now();
                if due > now {
                    std::thread::sleep(due - now);
                } else {
                    k = (now.duration_since(start).as_secs_f64() / period.as_secs_f64()) as u32;
                }
            }
        })
        .ok();
    CameraThread {
        scene,
        frames,
        stop,
        join,
    }
}

impl Drop for SimRobot {
    fn drop(&mut self) {
        if let Some(t) = &mut self.thread {
            t.stop.store(true, Ordering::Relaxed);
            if let Some(j) = t.join.take() {
                let _ = j.join();
            }
        }
    }
}

impl Robot for SimRobot {
    fn name(&self) -> &str {
        "sim"
    }

    fn cameras(&self) -> Vec<String> {
        match self.cameras {
            CameraMode::Off => Vec::new(),
            _ => CAMERAS.iter().map(|c| c.to_string()).collect(),
        }
    }

    fn poll(&mut self, now: f64) -> RobotState {
        let before = self.arms;
        let dt = self.now.map_or(0.0, |t| now - t);
        if dt > 0.0 {
            // The driver's own timeout: no cmd_vel for 300 ms and the base stops by itself.
            if let Some(ct) = self.base.cmd_t {
                if now - ct > self.params.base_timeout {
                    self.base.cmd = (0.0, 0.0);
                    self.base.cmd_t = None;
                }
            }
            let n = (dt / self.params.max_step).ceil().max(1.0);
            let h = dt / n;
            for _ in 0..n as u64 {
                self.integrate(h);
            }
            for (a, b) in self.arms.iter_mut().zip(before) {
                a.dq = std::array::from_fn(|i| (a.q[i] - b.q[i]) / dt);
                a.dg = (a.g - b.g) / dt;
            }
            self.contacts = self.find_contacts();
        } else if self.now.is_none() {
            self.contacts = self.find_contacts();
        }
        if self.now.is_none_or(|t| now > t) {
            self.now = Some(now);
        }
        if let Some(t) = &self.thread {
            if let Ok(mut s) = t.scene.lock() {
                *s = Some(self.scene(now));
            }
        }
        let arm_state = |a: &SimArm| ArmReading {
            q: a.q,
            dq: a.dq,
            effort: self.effort(a),
            gripper: a.g,
            gripper_dq: a.dg,
            gripper_effort: self.gripper_effort(a),
            stamp: now,
        };
        let fresh = [
            Some(arm_state(&self.arms[0])),
            Some(arm_state(&self.arms[1])),
        ];
        // joint_states stopped: the last readings before the stop, stamps and all, until resumed.
        let arms = if self.state_stopped {
            *self.frozen.get_or_insert(self.last_readings)
        } else {
            self.frozen = None;
            self.last_readings = fresh;
            fresh
        };
        RobotState {
            arms,
            base: Some(BaseState {
                v: self.base.v,
                w: self.base.w,
                x: self.base.x,
                y: self.base.y,
                theta: self.base.theta,
                stamp: now,
            }),
            wrench: [None, None],
        }
    }

    fn command_arm(&mut self, side: Side, q: &[f64; 6]) -> Option<[f64; 6]> {
        if q.iter().all(|x| x.is_finite()) {
            self.arms[side.index()].q_cmd = *q;
            Some(*q)
        } else {
            None
        }
    }

    fn command_gripper(&mut self, side: Side, g: f64) {
        if g.is_finite() {
            self.arms[side.index()].g_cmd = self.model.gripper.clamp(g);
        }
    }

    fn command_base(&mut self, v: f64, w: f64) {
        if v.is_finite() && w.is_finite() {
            self.base.cmd = (v, w);
            self.base.cmd_t = self.now;
        }
    }

    fn latest_frames(&mut self) -> Vec<Arc<CameraFrame>> {
        match self.cameras {
            CameraMode::Off => Vec::new(),
            CameraMode::Thread { .. } => self
                .thread
                .as_ref()
                .and_then(|t| t.frames.lock().ok().map(|f| f.clone()))
                .unwrap_or_default(),
            CameraMode::OnDemand => {
                let Some(now) = self.now else {
                    return Vec::new();
                };
                if self.on_demand_stamp != Some(now) {
                    if let Some(r) = &self.renderer {
                        self.on_demand = r.render_all(&self.scene(now), self.seq);
                        self.seq += 1;
                        self.on_demand_stamp = Some(now);
                    }
                }
                self.on_demand.clone()
            }
        }
    }

    fn health(&self, _now: f64) -> Vec<StreamHealth> {
        Vec::new()
    }

    fn hold(&mut self) -> [Option<ArmCommand>; 2] {
        // The servos keep their last goals (as a Dynamixel does when nobody sends a new one).
        self.base.cmd = (0.0, 0.0);
        self.base.cmd_t = None;
        self.arms.map(|a| {
            Some(ArmCommand {
                q: a.q_cmd,
                gripper: a.g_cmd,
            })
        })
    }

    fn stale(&self, _now: f64) -> Option<String> {
        self.state_stopped
            .then(|| "joint_states stopped (simulated)".to_string())
    }

    fn contacts(&self) -> Vec<String> {
        self.contacts.clone()
    }

    fn inject(&mut self, fault: &SimFault) -> Result<(), String> {
        match *fault {
            SimFault::Block(side) => self.arms[side.index()].blocked = true,
            SimFault::Unblock(side) => self.arms[side.index()].blocked = false,
            SimFault::TorqueOff(side) => self.arms[side.index()].limp = true,
            // The servos come back with the last goal they received (a Dynamixel's goal register).
            SimFault::TorqueOn(side) => self.arms[side.index()].limp = false,
            SimFault::StateStop => self.state_stopped = true,
            SimFault::StateResume => self.state_stopped = false,
            SimFault::Grasp { side, width } => {
                if !(0.0..=1.0).contains(&width) {
                    return Err(format!(
                        "sim grasp width {width}: must be a normalised opening in [0, 1]"
                    ));
                }
                self.arms[side.index()].grasp = Some(width);
            }
            SimFault::Release(side) => self.arms[side.index()].grasp = None,
            SimFault::Push { side, force } => {
                if force.iter().any(|f| !f.is_finite()) {
                    return Err(format!("sim push force {force:?}: must be finite (N)"));
                }
                self.arms[side.index()].push = force;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sim() -> SimRobot {
        SimRobot::new(ArmModel::vx300s(), CameraMode::Off)
    }

    fn left(s: &RobotState) -> ArmReading {
        s.arms[0].unwrap()
    }

    /// Poll every 20 ms up to `until` (s), commanding the left arm `q` each tick; returns the time.
    fn run_left(r: &mut SimRobot, mut t: f64, until: f64, q: &[f64; 6]) -> f64 {
        while t < until - 1e-9 {
            r.command_arm(Side::Left, q);
            t += 0.02;
            r.poll(t);
        }
        t
    }

    #[test]
    fn joints_lag_the_command_and_respect_the_velocity_limit() {
        let mut r = sim();
        let start = r.poll(0.0);
        let mut q = r.model.poses.home;
        q[0] += 1.0;
        r.command_arm(Side::Left, &q);
        let s = r.poll(0.02);
        let a = left(&s);
        // Big step: velocity-limited to π rad/s, so 0.02 s moves at most 0.0628 rad.
        assert!(
            a.q[0] > 0.05 && a.q[0] <= std::f64::consts::PI * 0.02 + 1e-12,
            "{}",
            a.q[0]
        );
        assert!((a.dq[0] - a.q[0] / 0.02).abs() < 1e-9);
        // The right arm was not commanded: it holds where it settled.
        let (r0, r1) = (start.arms[1].unwrap().q, s.arms[1].unwrap().q);
        assert!(
            (0..6).all(|i| (r0[i] - r1[i]).abs() < 1e-9),
            "{r0:?} {r1:?}"
        );
        // Small step on the waist (no gravity): first-order lag, ~63 % after one time constant.
        let mut r = sim();
        let q0 = r.poll(0.0).arms[1].unwrap().q;
        let mut q = r.model.poses.home;
        q[0] += 0.01;
        r.command_arm(Side::Right, &q);
        let tau = r.params.arm_tau;
        let moved = r.poll(tau).arms[1].unwrap().q[0] - q0[0];
        assert!(moved > 0.55 * 0.01 && moved < 0.7 * 0.01, "{moved}");
        let s = r.poll(10.0 * tau);
        assert!((s.arms[1].unwrap().q[0] - q[0]).abs() < 1e-4);
    }

    #[test]
    fn servos_sag_a_little_under_gravity_and_more_with_a_payload() {
        let mut r = sim();
        let home = r.model.poses.home;
        let t = run_left(&mut r, 0.0, 2.0, &home);
        let a = left(&r.poll(t));
        let sag: [f64; 6] = std::array::from_fn(|i| (home[i] - a.q[i]).abs());
        eprintln!("sag at home (rad): {sag:.4?}");
        // Small (the core's tracking watchdog trips at 0.2 rad), but there: the elbow and wrist
        // carry the forearm and hand in front of them.
        assert!(sag.iter().all(|s| *s < 0.03), "{sag:?}");
        assert!(sag[2] > 0.005 && sag[4] > 0.002, "{sag:?}");
        // The effort is the gravity hold: the servo pushes against the torque gravity exerts.
        let grav = r.gravity(&r.arms[0]);
        for i in 0..6 {
            assert!((a.effort[i] + grav[i]).abs() < 0.05, "{i}: {a:?} {grav:?}");
        }
        r.inject(&SimFault::Grasp {
            side: Side::Left,
            width: 0.3,
        })
        .unwrap();
        let t = run_left(&mut r, t, t + 2.0, &home);
        let loaded = left(&r.poll(t));
        let sag_loaded = (home[2] - loaded.q[2]).abs();
        eprintln!("elbow sag with the payload: {sag_loaded:.4} rad");
        assert!(
            sag_loaded > sag[2] + 0.005 && sag_loaded < 0.05,
            "{sag_loaded} vs {sag:?}"
        );
        assert!(loaded.effort[2].abs() > a.effort[2].abs() + 0.5);
    }

    /// The lead the core sees (command just sent − joints just measured) while every joint ramps at the
    /// full teleop speed (1.5 rad/s, `max_joint_speed`), up and down.
    /// Also returns the lag behind the command of the tick before (what the servos had to reach).
    fn worst_lead_at(speed: f64) -> (f64, f64) {
        let (mut lead, mut lag): (f64, f64) = (0.0, 0.0);
        for dir in [1.0, -1.0] {
            let mut r = sim();
            let mut q = r.model.poses.home;
            let mut t = 0.0;
            for _ in 0..20 {
                let s = r.poll(t);
                let m = left(&s).q;
                lag = (0..6).map(|i| (q[i] - m[i]).abs()).fold(lag, f64::max);
                for qi in &mut q {
                    *qi += dir * speed * 0.02;
                }
                r.command_arm(Side::Left, &q);
                lead = (0..6).map(|i| (q[i] - m[i]).abs()).fold(lead, f64::max);
                t += 0.02;
            }
        }
        (lead, lag)
    }

    #[test]
    fn the_lag_at_full_teleop_speed_is_far_below_the_tracking_watchdog() {
        let cfg = TeleopConfig::default();
        let (lead, lag) = worst_lead_at(cfg.max_joint_speed);
        eprintln!(
            "at {} rad/s: worst lead {lead:.4} rad, lag behind the previous command {lag:.4} rad",
            cfg.max_joint_speed
        );
        assert!(lead < 0.4 * cfg.safety.max_lead_rad, "{lead}");
        assert!(lag < 0.25 * cfg.safety.max_lead_rad, "{lag}");
        // At rest the lead is just the sag.
        assert!(worst_lead_at(0.0).0 < 0.03);
    }

    #[test]
    fn a_blocked_arm_stalls_where_it_is_and_its_effort_rises() {
        let mut r = sim();
        let home = r.model.poses.home;
        let t = run_left(&mut r, 0.0, 1.0, &home);
        let free = left(&r.poll(t));
        r.inject(&SimFault::Block(Side::Left)).unwrap();
        let mut goal = home;
        goal[0] += 0.5;
        goal[1] += 0.3;
        goal[2] -= 0.3;
        let t = run_left(&mut r, t, t + 1.0, &goal);
        let s = r.poll(t);
        let stuck = left(&s);
        assert_eq!(stuck.q, free.q, "a blocked arm does not move");
        assert_eq!(stuck.dq, [0.0; 6]);
        let lim = r.params.torque_limit;
        for (i, lim) in lim.iter().enumerate().take(3) {
            assert_eq!(stuck.effort[i].abs(), *lim, "joint {i} pushes at its limit");
            assert!(stuck.effort[i].abs() > 3.0 * free.effort[i].abs());
        }
        // The other arm is unaffected; unblocked, the arm goes on to its goal.
        assert_ne!(s.arms[1].unwrap().q, [0.0; 6]);
        r.inject(&SimFault::Unblock(Side::Left)).unwrap();
        let t = run_left(&mut r, t, t + 1.5, &goal);
        let a = left(&r.poll(t));
        assert!((a.q[0] - goal[0]).abs() < 1e-3, "{:?}", a.q);
    }

    #[test]
    fn torque_off_slumps_shoulder_and_elbow_and_torque_on_drives_back_to_the_last_goal() {
        let mut r = sim();
        let home = r.model.poses.home;
        let mut t = run_left(&mut r, 0.0, 0.5, &home);
        let before = left(&r.poll(t));
        r.inject(&SimFault::TorqueOff(Side::Left)).unwrap();
        let rest = r.params.limp_rest;
        let t_off = t;
        let mut fell_at = None;
        while t < t_off + 1.5 {
            t += 0.02;
            let a = left(&r.poll(t));
            // joint_states keep coming while limp.
            assert_eq!(a.stamp, t);
            assert!(r.stale(t).is_none());
            assert_eq!(a.effort, [0.0; 6], "a limp servo applies no torque");
            if fell_at.is_none()
                && (a.q[1] - rest[0]).abs() < 0.01
                && (a.q[2] - rest[1]).abs() < 0.01
            {
                fell_at = Some(t - t_off);
            }
        }
        let fell = fell_at.expect("shoulder and elbow reach the rest pose");
        assert!(fell <= 1.0, "fell in {fell} s");
        let limp = left(&r.poll(t));
        assert_eq!(limp.q[0], before.q[0], "the waist stays");
        // The core keeps sending its goal; torque back: the servos drive to it, velocity-limited.
        r.command_arm(Side::Left, &home);
        r.inject(&SimFault::TorqueOn(Side::Left)).unwrap();
        let t_on = t;
        let mut back_at = None;
        while t < t_on + 2.0 {
            t += 0.02;
            let a = left(&r.poll(t));
            for v in a.dq {
                assert!(v.abs() <= std::f64::consts::PI + 1e-9, "{:?}", a.dq);
            }
            if back_at.is_none() && (0..6).all(|i| (a.q[i] - before.q[i]).abs() < 0.005) {
                back_at = Some(t - t_on);
            }
        }
        // 0.74 rad of shoulder at ≤ π rad/s: no sooner than 0.23 s.
        let back = back_at.expect("back at the goal");
        assert!(back > 0.2 && back < 1.0, "{back}");
    }

    #[test]
    fn stopped_joint_states_keep_their_stamp_and_the_robot_says_it_is_stale() {
        let mut r = sim();
        r.poll(0.0);
        let last = r.poll(0.02);
        r.inject(&SimFault::StateStop).unwrap();
        let mut q = r.model.poses.home;
        q[0] = 0.5;
        r.command_arm(Side::Left, &q);
        for k in 2..30 {
            let s = r.poll(k as f64 * 0.02);
            assert_eq!(s.arms, last.arms, "readings frozen at {k}");
            assert!(
                s.base.unwrap().stamp > 0.02,
                "the base odometry is another stream"
            );
        }
        assert_eq!(
            r.stale(0.6).as_deref(),
            Some("joint_states stopped (simulated)")
        );
        r.inject(&SimFault::StateResume).unwrap();
        let s = r.poll(0.62);
        assert!(r.stale(0.62).is_none());
        let a = left(&s);
        assert_eq!(a.stamp, 0.62);
        // The arm kept moving while nobody heard about it.
        assert!((a.q[0] - 0.5).abs() < 1e-3, "{}", a.q[0]);
    }

    #[test]
    fn a_grasped_object_stops_the_fingers_at_its_width() {
        let mut r = sim();
        let gr = r.model.gripper;
        r.poll(0.0);
        r.command_gripper(Side::Left, gr.open);
        r.poll(1.0);
        let free = left(&r.poll(1.0));
        r.inject(&SimFault::Grasp {
            side: Side::Left,
            width: 0.4,
        })
        .unwrap();
        r.command_gripper(Side::Left, gr.closed);
        let held = left(&r.poll(2.0));
        let stop = gr.closed + 0.4 * (gr.open - gr.closed);
        assert!(
            (held.gripper - stop).abs() < 1e-9,
            "{} vs {stop}",
            held.gripper
        );
        assert!(held.gripper_effort.abs() > 10.0 * free.gripper_effort.abs().max(0.01));
        // The right gripper is free.
        r.command_gripper(Side::Right, gr.closed);
        assert!((r.poll(3.0).arms[1].unwrap().gripper - gr.closed).abs() < 1e-6);
        // Opening is free; released, the fingers close all the way.
        r.inject(&SimFault::Release(Side::Left)).unwrap();
        assert!((left(&r.poll(4.0)).gripper - gr.closed).abs() < 1e-4);
        assert!(r
            .inject(&SimFault::Grasp {
                side: Side::Left,
                width: 1.5
            })
            .unwrap_err()
            .contains("[0, 1]"));
    }

    #[test]
    fn two_arms_driven_into_each_other_stop_at_contact_and_report_it() {
        let mut r = sim();
        let home = r.model.poses.home;
        let (mut ql, mut qr) = (home, home);
        ql[0] = -1.5;
        qr[0] = 1.5;
        let mut t = 0.0;
        r.poll(t);
        assert!(r.contacts().is_empty());
        while t < 3.0 {
            r.command_arm(Side::Left, &ql);
            r.command_arm(Side::Right, &qr);
            t += 0.02;
            r.poll(t);
        }
        let s = r.poll(t);
        assert_eq!(r.contacts(), vec!["left-right".to_string()]);
        let (a, b) = (left(&s), s.arms[1].unwrap());
        // Stopped short of the commanded waists, touching but no deeper than the links' give.
        assert!(a.q[0] > -1.3 && b.q[0] < 1.3, "{} {}", a.q[0], b.q[0]);
        let pen = Penetration::of(&r.body(0, &a.q), &r.body(1, &b.q), r.params.table_z);
        assert!(
            pen.arm > 0.0 && pen.arm <= r.params.contact_give + 1e-9,
            "{pen:?}"
        );
        assert_eq!(a.dq[0], 0.0);
        // They may move out of it.
        while t < 5.0 {
            r.command_arm(Side::Left, &home);
            r.command_arm(Side::Right, &home);
            t += 0.02;
            r.poll(t);
        }
        assert!(r.contacts().is_empty());
        assert!((left(&r.poll(t)).q[0] - home[0]).abs() < 1e-3);
    }

    #[test]
    fn the_table_stops_a_wrist_driven_into_it() {
        let mut r = sim();
        let goal = [0.0, 0.8, 0.4, 0.0, 0.8, 0.0];
        let table = r.params.table_z;
        assert!(
            r.body(0, &goal).low_z < table - 0.05,
            "the goal lies under the table"
        );
        let t = run_left(&mut r, 0.0, 3.0, &goal);
        let a = left(&r.poll(t));
        assert_eq!(r.contacts(), vec!["left-table".to_string()]);
        let low = r.body(0, &a.q).low_z;
        assert!(
            low < table && low >= table - r.params.contact_give - 1e-9,
            "{low}"
        );
        assert!(a.dq.iter().all(|v| v.abs() < 1e-9), "{:?}", a.dq);
        // Stalled against the table, the servos push.
        assert!(a.effort[1].abs() > 5.0, "{:?}", a.effort);
    }

    #[test]
    fn mounts_place_the_arms() {
        // Mounted 0.2 m closer together, the same waist turns meet sooner.
        let close = |gap: f64| {
            let mut p = SimParams::default();
            p.mounts[0].xyz[1] = gap / 2.0;
            p.mounts[1].xyz[1] = -gap / 2.0;
            let mut r = SimRobot::with_params(ArmModel::vx300s(), CameraMode::Off, p);
            let (mut ql, mut qr) = (r.model.poses.home, r.model.poses.home);
            ql[0] = -1.5;
            qr[0] = 1.5;
            let mut t = 0.0;
            while t < 2.0 {
                r.command_arm(Side::Left, &ql);
                r.command_arm(Side::Right, &qr);
                t += 0.02;
                r.poll(t);
            }
            (left(&r.poll(t)).q[0], r.contacts())
        };
        let (wide, c_wide) = close(0.6);
        let (narrow, c_narrow) = close(0.4);
        assert_eq!((c_wide.len(), c_narrow.len()), (1, 1));
        assert!(narrow > wide + 0.1, "{narrow} vs {wide}");
        let cfg = TeleopConfig::default();
        assert_eq!(SimParams::from_config(&cfg).mounts, cfg.mounts.both());
    }

    #[test]
    fn base_integrates_odometry_and_stops_300ms_after_the_last_cmd_vel() {
        let mut r = sim();
        let mut t = 0.0;
        r.poll(t);
        for _ in 0..100 {
            r.command_base(0.2, 0.0);
            t += 0.02;
            r.poll(t);
        }
        let s = r.poll(t).base.unwrap();
        assert!((s.v - 0.2).abs() < 1e-9, "{}", s.v);
        assert!(s.x > 0.3 && s.x < 0.4 && s.y.abs() < 1e-12, "{}", s.x);
        // No more commands (the last one was sent at t0 - 0.02): still moving 0.28 s after it,
        // stopped (and decelerated) well after 0.3 s.
        let t0 = t;
        while t < t0 + 0.26 - 1e-9 {
            t += 0.02;
            r.poll(t);
        }
        assert!((r.poll(t).base.unwrap().v - 0.2).abs() < 1e-9);
        for _ in 0..30 {
            t += 0.02;
            r.poll(t);
        }
        assert_eq!(r.poll(t).base.unwrap().v, 0.0);
    }

    #[test]
    fn same_times_same_state() {
        let run = || {
            let mut r = sim();
            let mut out = Vec::new();
            for k in 0..200 {
                let t = k as f64 * 0.02;
                let s = r.poll(t);
                let mut q = r.model.poses.home;
                q[0] = (t * 2.0).sin();
                q[2] += 0.2 * (t * 3.0).cos();
                r.command_arm(Side::Left, &q);
                r.command_gripper(Side::Right, 0.6197 + (t * 0.5).fract());
                r.command_base(0.1, 0.3);
                let fault = match k {
                    40 => Some(SimFault::Block(Side::Left)),
                    60 => Some(SimFault::Unblock(Side::Left)),
                    80 => Some(SimFault::TorqueOff(Side::Right)),
                    120 => Some(SimFault::TorqueOn(Side::Right)),
                    130 => Some(SimFault::Grasp {
                        side: Side::Right,
                        width: 0.5,
                    }),
                    _ => None,
                };
                if let Some(f) = fault {
                    r.inject(&f).unwrap();
                }
                out.push((s, r.contacts()));
            }
            out
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn hold_keeps_the_commanded_goals_and_stops_the_base() {
        let mut r = sim();
        r.poll(0.0);
        let mut q = r.model.poses.home;
        q[0] = 1.0;
        r.command_arm(Side::Left, &q);
        r.command_gripper(Side::Left, 0.7);
        r.command_base(0.2, 0.2);
        r.poll(0.1);
        let held = r.hold();
        let left = held[0].unwrap();
        assert_eq!((left.q, left.gripper), (q, 0.7));
        assert_eq!(held[1].unwrap().q, r.model.poses.home);
        // The arm goes on to its goal (it does not stop short where it happened to be).
        let later = r.poll(1.0);
        assert!((later.arms[0].unwrap().q[0] - 1.0).abs() < 1e-6);
        let b = later.base.unwrap();
        assert_eq!((b.v, b.w), (0.0, 0.0));
    }

    #[test]
    fn on_demand_cameras_render_once_per_state() {
        let mut r = SimRobot::new(ArmModel::vx300s(), CameraMode::OnDemand);
        assert!(r.latest_frames().is_empty());
        r.poll(0.0);
        let f = r.latest_frames();
        assert_eq!(f.len(), 3);
        assert_eq!(f[0].camera, "cam_high");
        assert_eq!(f[1].rgb.len(), (WIDTH * HEIGHT * 3) as usize);
        let again = r.latest_frames();
        assert!(Arc::ptr_eq(&f[0], &again[0]));
        r.poll(0.02);
        assert_eq!(r.latest_frames()[0].seq, 1);
    }

    #[test]
    fn camera_thread_delivers_frames() {
        let mut r = SimRobot::new(ArmModel::vx300s(), CameraMode::Thread { hz: 50.0 });
        r.poll(0.0);
        let t0 = Instant::now();
        while r.latest_frames().is_empty() && t0.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(5));
        }
        let f = r.latest_frames();
        assert_eq!(f.len(), 3);
        assert_eq!(f[2].camera, "cam_right_wrist");
    }
}
