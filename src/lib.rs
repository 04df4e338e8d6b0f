//! untether: leader-free teleoperation of a bimanual mobile manipulator (Mobile ALOHA).
//! See docs/ARCHITECTURE.md for how the modules fit together.

// Range checks are written `!(a < b)` on purpose: NaN must fail them.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// No unwrap/expect outside tests: bad input gets an error, never a panic.
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used))]

pub mod app;
pub mod cli;
pub mod config;
pub mod dataset;
pub mod input;
pub mod keymap;
pub mod kinematics;
pub mod recorder;
pub mod review;
pub mod robot;
pub mod runtime;
pub mod teleop;
pub mod ui;
