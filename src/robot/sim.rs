//! The simulated Mobile ALOHA, the embedded default robot: two vx300s arms whose joints track the
//! command with a first-order lag capped at the joint velocity limit (as the Dynamixel position loops
//! do), grippers, plausible velocity and effort readings, a base that integrates cmd_vel into odometry
//! and stops by itself 300 ms after the last command (as the real driver), and three cameras rendering a
//! synthetic scene (`scene`). Everything is a function of the times passed to `poll`, so a session on a
//! simulated clock is reproducible. It may not contain teleop logic: it only follows commands.

mod scene;

pub use scene::{SceneRenderer, SceneState, CAMERAS, HEIGHT, WIDTH};

use crate::kinematics::ArmModel;
use crate::robot::{ArmReading, BaseState, CameraFrame, Robot, RobotState, StreamHealth};
use crate::teleop::{ArmCommand, Side};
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
    /// Time constant of the joint position loops (s).
    pub arm_tau: f64,
    pub gripper_tau: f64,
    /// Gripper motor velocity limit (rad/s).
    pub gripper_velocity: f64,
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
        SimParams {
            arm_tau: 0.05,
            gripper_tau: 0.08,
            gripper_velocity: 4.0,
            base_timeout: 0.3,
            base_accel: 0.8,
            base_accel_angular: 2.0,
            max_step: 0.005,
            initial_gripper: 1.0,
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
        };
        let mut robot = SimRobot {
            renderer: None,
            model,
            params,
            arms: [arm; 2],
            base: SimBase::default(),
            now: None,
            cameras,
            on_demand: Vec::new(),
            on_demand_stamp: None,
            seq: 0,
            thread: None,
        };
        match cameras {
            CameraMode::Thread { hz } => robot.thread = Some(spawn_camera_thread(&robot.model, hz)),
            CameraMode::OnDemand => robot.renderer = Some(SceneRenderer::new(&robot.model)),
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

    fn integrate(&mut self, h: f64) {
        let p = self.params;
        let vlim = self.model.limits.velocity;
        for a in &mut self.arms {
            for (i, &vl) in vlim.iter().enumerate() {
                let v = ((a.q_cmd[i] - a.q[i]) / p.arm_tau).clamp(-vl, vl);
                a.q[i] += v * h;
            }
            let v =
                ((a.g_cmd - a.g) / p.gripper_tau).clamp(-p.gripper_velocity, p.gripper_velocity);
            a.g += v * h;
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

    /// A rough joint torque reading: gravity on the shoulder, elbow and wrist from the horizontal reach
    /// of what they carry, plus viscous friction. Only for plausible `effort` columns in recordings.
    fn effort(&self, a: &SimArm) -> [f64; 6] {
        let pts = scene::arm_points(&self.model, &a.q);
        let reach = |from: [f64; 3], to: [f64; 3]| {
            let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
            (dx * dx + dy * dy).sqrt()
        };
        let mut e = [0.0; 6];
        e[1] = -9.0 * reach(pts[1], pts[4]);
        e[2] = -5.0 * reach(pts[2], pts[4]);
        e[4] = -1.5 * reach(pts[3], pts[4]);
        for (ei, dq) in e.iter_mut().zip(a.dq) {
            *ei -= 0.3 * dq;
        }
        e
    }
}

fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

fn spawn_camera_thread(model: &ArmModel, hz: f64) -> CameraThread {
    let scene: Arc<Mutex<Option<SceneState>>> = Arc::new(Mutex::new(None));
    let frames: Arc<Mutex<Vec<Arc<CameraFrame>>>> = Arc::new(Mutex::new(Vec::new()));
    let stop = Arc::new(AtomicBool::new(false));
    let (s, f, st) = (scene.clone(), frames.clone(), stop.clone());
    let renderer = SceneRenderer::new(model);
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
            gripper_effort: 0.4 * (a.g_cmd - a.g),
            stamp: now,
        };
        RobotState {
            arms: [
                Some(arm_state(&self.arms[0])),
                Some(arm_state(&self.arms[1])),
            ],
            base: Some(BaseState {
                v: self.base.v,
                w: self.base.w,
                x: self.base.x,
                y: self.base.y,
                theta: self.base.theta,
                stamp: now,
            }),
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sim() -> SimRobot {
        SimRobot::new(ArmModel::vx300s(), CameraMode::Off)
    }

    #[test]
    fn joints_lag_the_command_and_respect_the_velocity_limit() {
        let mut r = sim();
        r.poll(0.0);
        let mut q = r.model.poses.home;
        q[0] += 1.0;
        r.command_arm(Side::Left, &q);
        let s = r.poll(0.02);
        let a = s.arms[0].unwrap();
        // Big step: velocity-limited to π rad/s, so 0.02 s moves at most 0.0628 rad.
        assert!(
            a.q[0] > 0.05 && a.q[0] <= std::f64::consts::PI * 0.02 + 1e-12,
            "{}",
            a.q[0]
        );
        assert!((a.dq[0] - a.q[0] / 0.02).abs() < 1e-9);
        // The right arm was not commanded.
        assert_eq!(s.arms[1].unwrap().q, r.model.poses.home);
        // Small step: first-order lag, ~63 % after one time constant, nearly there after five.
        let mut r = sim();
        r.poll(0.0);
        let mut q = r.model.poses.home;
        q[1] += 0.01;
        r.command_arm(Side::Right, &q);
        let s = r.poll(0.05);
        let moved = s.arms[1].unwrap().q[1] - r.model.poses.home[1];
        assert!(moved > 0.5 * 0.01 && moved < 0.75 * 0.01, "{moved}");
        let s = r.poll(0.25);
        assert!((s.arms[1].unwrap().q[1] - q[1]).abs() < 1e-4);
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
                out.push(s);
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
