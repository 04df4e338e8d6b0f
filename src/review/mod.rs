//! `untether review DIR`: triage any LeRobot v3.0 dataset from the keyboard, over SSH.
//! `app` is the pure core (update/Msg/Effect), `view` draws it, `sidecar` keeps the decisions
//! beside the dataset, `run` is the terminal edge with the background workers. Deletions go
//! through `dataset::delete` and our own check before the new dataset replaces the old one.

pub mod app;
pub mod run;
pub mod sidecar;
pub mod view;

pub use app::{update, Effect, Msg, ReviewApp};
