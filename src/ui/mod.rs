//! The console: ratatui screens rendered from `ConsoleSnapshot`s, keymaps, themes and the help generated
//! from the keymap. The UI never touches the robot or the disk directly: it reads snapshots and sends
//! actions (through the keyboard device and the runtime handle).

pub mod action;
pub mod config_file;
pub mod keymap;
pub mod theme;

pub use action::{Action, Key, ReviewAction};
pub use config_file::ConfigFileError;
pub use keymap::{Context, Keymap};
pub use theme::{Role, Theme};
pub mod console;
pub mod run;
pub mod view;
pub mod widgets;

pub use console::{ConfirmAction, Console, Focus, Overlay, UiEffect};
