//! `untether review DIR`: triage any LeRobot v3.0 dataset from the keyboard, over SSH.
//! `app` is the pure core (update/Msg/Effect), `view` draws it, `run` is the terminal edge with
//! the background workers. Decisions, labels and notes live in the dataset's one notes file
//! (`dataset::sidecar`, shared with the recorder). Deletions go through `dataset::delete`, under the
//! dataset lock and checked before the new dataset replaces the old one.

pub mod app;
pub mod filter;
pub mod plot;
pub mod run;
pub mod video;
pub mod view;

pub use app::{update, Effect, Msg, ReviewApp};
