//! PLACEHOLDER — a hold-only stand-in for the teleop core (`teleop::TeleopState` / `teleop::step`)
//! with the same signatures, so the runtime, the UI and the recorder can integrate before the core
//! lands. It commands the initial joints forever and the base zero. Replaced by the real core on merge.

use crate::kinematics::ArmModel;
use crate::teleop::{
    ArmCommand, ArmSelection, ArmStatus, BaseCommand, BaseStatus, Commands, Feedback, IkStatus,
    InputSnapshot, TeleopConfig, TeleopStatus,
};
use nalgebra::Vector6;

#[derive(Debug, thiserror::Error)]
pub enum TeleopError {
    #[error("initial joints outside the limits")]
    Limits,
}

pub struct TeleopState {
    cfg: TeleopConfig,
    arm: ArmModel,
    q: [[f64; 6]; 2],
    g: [f64; 2],
    tick: u64,
}

impl TeleopState {
    pub fn new(
        cfg: TeleopConfig,
        arm: ArmModel,
        initial_q: [[f64; 6]; 2],
        initial_gripper: [f64; 2],
        _now: f64,
    ) -> Result<Self, TeleopError> {
        Ok(TeleopState {
            cfg,
            arm,
            q: initial_q,
            g: initial_gripper,
            tick: 0,
        })
    }
}

pub fn step(
    s: &mut TeleopState,
    _input: &InputSnapshot,
    fb: &Feedback,
    now: f64,
) -> (Commands, TeleopStatus) {
    let arm_status = |i: usize| {
        let q = Vector6::from_column_slice(&s.q[i]);
        let t = s.arm.fk(&q);
        let p = [t[(0, 3)], t[(1, 3)], t[(2, 3)]];
        ArmStatus {
            selected: true,
            q: s.q[i],
            gripper: s.g[i],
            target: p,
            target_rpy: [0.0; 3],
            ee_cmd: p,
            ee_meas: None,
            q_meas: fb.q_meas[i],
            workspace_margin: [0.0; 3],
            joint_margin: s.arm.limits.margins(&q),
            ik: IkStatus::Hold,
            consecutive_fails: 0,
            fallback_active: false,
            condition: 1.0,
            manipulability: 0.0,
            ik_iterations: 0,
            at_wall: false,
        }
    };
    let status = TeleopStatus {
        tick: s.tick,
        t: now,
        selected: ArmSelection::Both,
        speed: s.cfg.speed.default,
        arms: [arm_status(0), arm_status(1)],
        base: BaseStatus {
            v: 0.0,
            w: 0.0,
            deadman: false,
        },
        input_stale: true,
        robot_stale: fb.robot_stale,
        recording: false,
        ps_held_s: 0.0,
    };
    s.tick += 1;
    let cmd = |i: usize| ArmCommand {
        q: s.q[i],
        gripper: s.g[i],
    };
    (
        Commands {
            arms: [cmd(0), cmd(1)],
            base: BaseCommand::default(),
            effects: vec![],
            messages: vec![],
        },
        status,
    )
}
