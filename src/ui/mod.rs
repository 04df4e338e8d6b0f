//! The console: ratatui screens rendered from `ConsoleSnapshot`s, themes and the help generated from
//! the keymap (`crate::keymap`). The UI never touches the robot or the disk directly: it reads snapshots
//! and sends actions (through the keyboard device and the runtime handle).

pub mod console;
pub mod run;
pub mod theme;
pub mod view;
pub mod widgets;

pub use console::{ConfirmAction, Console, Focus, Overlay};
pub use theme::{Role, Theme};
