//! ViperX 300s kinematics on nalgebra: SE(3)/so(3) exp and log, adjoint, product-of-exponentials FK, the
//! space Jacobian, Newton–Raphson IKinSpace (Modern Robotics), a damped least-squares solver and G4's
//! task-space solver.
//! Pure math: no I/O of its own (a description file is read by `config`), no clocks. The arm itself is
//! data (`ArmModel`, from a robot description TOML).

pub mod body;
pub mod chain;
pub mod gravity;
pub mod ik;
pub mod lie;
pub mod robot;
pub mod sphere;

pub use chain::{fk_and_jacobian, fkin_space, jacobian_space, manipulability};
pub use ik::{
    ee_pose_error, ikin_dls, ikin_g4, ikin_space, space_error, DlsParams, G4Params, IkSolution,
    IkTolerance,
};
pub use robot::{ArmModel, GripperRange, JointLimits, NamedPoses};
