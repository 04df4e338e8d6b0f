//! Replaying a recorded episode (`untether replay`) through the core's safety chain. The arms first
//! ease in from where they are to the episode's first frame (a joint move whose swept path the
//! collision check cleared, like Home's); then each frame's recorded joint command becomes the arms'
//! joint command for 1/fps of loop time (rate-limited, kept within the lead of the measured joints,
//! grippers at their step, the collision guard after it, as every command); at the end the arms go to
//! rest (sleep, home, or hold: `ReplayEnd`). A latched stop, stale input or robot state, a stick or the
//! deadman, a blocked arm or the collision guard ends the replay where the arms are commanded; nothing
//! resumes it. An episode whose joints leave the buffered limits is refused before anything moves.

use crate::kinematics::ArmModel;
use nalgebra::Vector6;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Where the arms go when the episode is over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplayEnd {
    /// Stay at the last frame.
    Hold,
    Home,
    /// The arms' rest pose.
    Sleep,
}

/// A recorded episode's commands, per frame: both arms' six joints and gripper (the `action` layout).
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayPlan {
    pub episode: u64,
    pub fps: f64,
    pub frames: Arc<Vec<[[f64; 7]; 2]>>,
    pub end: ReplayEnd,
    /// End the session once the arms are at rest (headless runs).
    pub quit_when_done: bool,
}

impl ReplayPlan {
    /// Every value finite, every arm joint inside the buffered limits and every gripper inside its
    /// range; the error names the first frame that is not.
    pub fn validate(&self, arm: &ArmModel) -> Result<(), String> {
        if self.frames.is_empty() {
            return Err(format!("episode {} has no frames", self.episode));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(format!("fps {} is not a positive number", self.fps));
        }
        let l = &arm.limits;
        let lo: [f64; 6] = std::array::from_fn(|i| l.buffered_lower(i));
        let hi: [f64; 6] = std::array::from_fn(|i| l.buffered_upper(i));
        let g = arm.gripper;
        let (g_lo, g_hi) = (g.open.min(g.closed), g.open.max(g.closed));
        for (k, f) in self.frames.iter().enumerate() {
            let at = format!(
                "episode {} frame {k} ({:.2} s)",
                self.episode,
                k as f64 / self.fps
            );
            for (side, q) in ["left", "right"].iter().zip(f) {
                for j in 0..6 {
                    let v = q[j];
                    if !v.is_finite() || v < lo[j] || v > hi[j] {
                        return Err(format!(
                            "{at}: {side}_{} = {v:.4} rad lies outside the buffered joint limits [{:.4}, {:.4}]; nothing was moved",
                            arm.joint_names[j], lo[j], hi[j]
                        ));
                    }
                }
                let v = q[6];
                // A hair of slack: the recorded value is a float32 of a commanded one.
                if !v.is_finite() || v < g_lo - 1e-6 || v > g_hi + 1e-6 {
                    return Err(format!(
                        "{at}: {side}_gripper = {v:.4} lies outside the gripper's range [{g_lo:.4}, {g_hi:.4}]; nothing was moved"
                    ));
                }
            }
        }
        Ok(())
    }

    /// The arm joints of frame `k`.
    pub fn q(&self, k: usize, arm: usize) -> Vector6<f64> {
        Vector6::from_column_slice(&self.frames[k][arm][..6])
    }

    pub fn duration_s(&self) -> f64 {
        self.frames.len() as f64 / self.fps
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplayPhase {
    /// The joint move to the first frame.
    EaseIn,
    Play,
    /// The move to rest after the last frame.
    Rest,
}

impl ReplayPhase {
    pub fn name(self) -> &'static str {
        match self {
            ReplayPhase::EaseIn => "ease-in",
            ReplayPhase::Play => "play",
            ReplayPhase::Rest => "rest",
        }
    }
}

/// The replay as the console and the trace show it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReplayStatus {
    pub episode: u64,
    pub phase: ReplayPhase,
    /// The frame commanded this tick (0 before the episode plays).
    pub frame: usize,
    pub frames: usize,
    pub fps: f64,
}

/// A replay in progress.
#[derive(Debug, Clone)]
pub struct ReplayRun {
    pub plan: ReplayPlan,
    pub phase: ReplayPhase,
    /// Loop time since the first frame (s).
    pub elapsed: f64,
    pub frame: usize,
}

impl ReplayRun {
    pub fn new(plan: ReplayPlan) -> ReplayRun {
        ReplayRun {
            plan,
            phase: ReplayPhase::EaseIn,
            elapsed: 0.0,
            frame: 0,
        }
    }

    /// The frame to command this tick (the first play tick commands frame 0, where the ease-in
    /// ended), then advances the play clock by `dt`; `None` past the last frame.
    pub fn advance(&mut self, dt: f64) -> Option<usize> {
        // One frame per 1/fps of loop time; the small epsilon keeps a sum of exact periods on its frame.
        let k = (self.elapsed * self.plan.fps + 1e-6).floor() as usize;
        self.elapsed += dt;
        if k >= self.plan.frames.len() {
            return None;
        }
        self.frame = k;
        Some(k)
    }

    pub fn status(&self) -> ReplayStatus {
        ReplayStatus {
            episode: self.plan.episode,
            phase: self.phase,
            frame: self.frame,
            frames: self.plan.frames.len(),
            fps: self.plan.fps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(frames: Vec<[[f64; 7]; 2]>) -> ReplayPlan {
        ReplayPlan {
            episode: 3,
            fps: 50.0,
            frames: Arc::new(frames),
            end: ReplayEnd::Sleep,
            quit_when_done: false,
        }
    }

    fn home_frame(arm: &ArmModel) -> [[f64; 7]; 2] {
        let h = arm.poses.home;
        let g = arm.gripper.open;
        let f = [h[0], h[1], h[2], h[3], h[4], h[5], g];
        [f, f]
    }

    #[test]
    fn a_frame_outside_the_buffered_limits_is_named_and_refused() {
        let arm = ArmModel::vx300s();
        let mut frames = vec![home_frame(&arm); 10];
        assert!(plan(frames.clone()).validate(&arm).is_ok());
        frames[7][1][2] = arm.limits.buffered_upper(2) + 0.01;
        let e = plan(frames.clone()).validate(&arm).unwrap_err();
        assert!(
            e.starts_with("episode 3 frame 7 (0.14 s): right_elbow = "),
            "{e}"
        );
        assert!(e.contains("outside the buffered joint limits"), "{e}");
        frames[7][1][2] = f64::NAN;
        assert!(plan(frames).validate(&arm).is_err());
        assert!(plan(vec![]).validate(&arm).is_err());
    }

    #[test]
    fn the_play_clock_steps_one_frame_per_period_and_ends_after_the_last() {
        let arm = ArmModel::vx300s();
        let mut run = ReplayRun::new(plan(vec![home_frame(&arm); 5]));
        let got: Vec<Option<usize>> = (0..6).map(|_| run.advance(0.02)).collect();
        assert_eq!(got, vec![Some(0), Some(1), Some(2), Some(3), Some(4), None]);
    }
}
