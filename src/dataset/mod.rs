//! LeRobot v3.0 datasets: reading, checking, recording, deleting.

pub mod check;
pub mod metrics;
pub mod read;
