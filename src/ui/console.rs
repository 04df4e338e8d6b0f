//! The console's state machine: `Console::handle_key(event, &snapshot) -> Vec<Effect>`. Pure: no
//! terminal, no clock, no robot. Effects are data executed by the terminal loop (`ui::run`): key holds go
//! to the keyboard device, core actions to the control loop, the rest stay in the console.

use super::theme::Theme;
use crate::input::keyboard::{HoldAction, KeyMode};
use crate::keymap::action::{Action, Key};
use crate::keymap::{Context, Keymap};
use crate::kinematics::{ArmModel, GripperRange};
use crate::runtime::ConsoleSnapshot;
use crate::teleop::config::WorkspaceConfig;
use crate::teleop::{CoreAction, TeleopConfig};
use crossterm::event::{Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

/// The task text's length limit in the edit overlay (characters): the task list's.
const TASK_MAX_CHARS: usize = crate::teleop::rhythm::MAX_TASK_CHARS;

/// A destructive action waiting for a yes (gitui's `ConfirmAction`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfirmAction {
    /// Quit while a take is being recorded (the take is saved on the way out).
    QuitWhileRecording,
}

impl ConfirmAction {
    pub fn question(self) -> &'static str {
        match self {
            ConfirmAction::QuitWhileRecording => {
                "A take is being recorded. Quit anyway? The take is saved as an episode and the robot holds."
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Overlay {
    None,
    Help {
        scroll: u16,
    },
    Confirm(ConfirmAction),
    /// Editing the language task: the line so far, its cursor.
    EditTask(TaskEdit),
    /// Config problems found at startup, shown in full until dismissed (they stay pinned in the log).
    Notice,
    /// The message history: every message the loop keeps, repeats collapsed; `scroll` rows up from
    /// the newest.
    Messages {
        scroll: u16,
    },
}

/// The task being typed: a line editor (`tui-input`: Left/Right, Home/End, Ctrl-A/E, Ctrl-Left/Right
/// by word, Backspace/Delete, Ctrl-U/W/K/Y), at most `TASK_MAX_CHARS` characters.
#[derive(Debug, Clone, Default)]
pub struct TaskEdit {
    pub input: tui_input::Input,
    /// Why the last Enter did not close the editor (an empty task).
    pub refused: Option<&'static str>,
}

impl TaskEdit {
    pub fn new(text: impl Into<String>) -> TaskEdit {
        TaskEdit {
            input: tui_input::Input::new(text.into()),
            refused: None,
        }
    }
    pub fn text(&self) -> &str {
        self.input.value()
    }
    /// One editing request; one that would make the task longer than the limit is dropped.
    fn apply(&mut self, req: tui_input::InputRequest) {
        let before = self.input.clone();
        self.input.handle(req);
        if self.input.value().chars().count() > TASK_MAX_CHARS {
            self.input = before;
        }
        self.refused = None;
    }
}

impl PartialEq for TaskEdit {
    fn eq(&self, o: &TaskEdit) -> bool {
        self.text() == o.text()
            && self.input.cursor() == o.input.cursor()
            && self.refused == o.refused
    }
}
impl Eq for TaskEdit {}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Focus {
    Teleop,
    Episodes,
}

/// What the terminal loop must do after a key.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// A hold-type key went down (or auto-repeated).
    Press(KeyCode, HoldAction),
    /// A release-event terminal reported a repeat of a held key.
    Repeat(KeyCode),
    Release(KeyCode),
    /// Let go of every held key (an overlay opened).
    ReleaseAll,
    Core(CoreAction),
    SetTask(String),
    Quit,
}

/// Everything the console shows besides the snapshot.
#[derive(Debug, Clone)]
pub struct Console {
    pub keymap: Keymap,
    pub theme: Theme,
    pub overlay: Overlay,
    pub focus: Focus,
    /// Selected row of the episode list.
    pub episode_cursor: usize,
    pub key_mode: KeyMode,
    /// Config problems found at startup (broken user files): shown pinned above the message log.
    pub notices: Vec<String>,
    /// Bells the cue player asked for (`app::cues`); the run loop rings one BEL between frames
    /// whenever it grows.
    pub bell: Option<std::sync::Arc<std::sync::atomic::AtomicU64>>,
    /// How far the scrolling overlay on screen (help, message history) can scroll, as last drawn: a
    /// scroll key never stores rows past its end, so the way back moves at the first press.
    pub scroll_max: std::cell::Cell<u16>,
    /// The task editor was opened by the record key (no task yet): Enter sets the task and records.
    record_after_task: bool,
    /// `[recording] tasks`: the editor says the pad can choose from them.
    pub tasks: Vec<String>,
    /// The core's count of tasks chosen from the list, as last seen (`observe`).
    task_chosen_seen: u64,
    /// For gauge scaling and the loop-rate colour.
    pub workspace: WorkspaceConfig,
    pub rate_hz: f64,
    pub joint_half_range: [f64; 6],
    /// Base speed limits at 100 % gain (m/s, rad/s).
    pub base_max: [f64; 2],
    /// The arm's gripper range, for the gripper gauge (`with_arm`; the vx300s by default).
    pub gripper: GripperRange,
    /// The calibration's quality gates, shown beside the live fit.
    pub sphere_gates: crate::kinematics::sphere::SphereGates,
    /// Drive mode's persistence (s) and the tap detector's threshold, shown beside the live values.
    pub drive_persistence_s: f64,
    pub tap_threshold: f64,
    /// The force limit's threshold (N), shown beside the measured force.
    pub force_max: f64,
    /// `[recording] episode_s` (0 = none), shown beside the take's time.
    pub episode_limit_s: f64,
    /// The camera preview is wanted (the toggle key); it shows where the terminal has room.
    pub show_preview: bool,
    /// Each camera's frame size (pixels), in the robot's order; empty: no cameras, no preview.
    pub camera_sizes: Vec<(u32, u32)>,
    /// The newest thumbnails from the preview thread (`runtime::preview`), set before each frame.
    pub previews: Option<crate::runtime::preview::Previews>,
}

impl Console {
    pub fn new(keymap: Keymap, theme: Theme, key_mode: KeyMode, cfg: &TeleopConfig) -> Console {
        Console {
            keymap,
            theme,
            overlay: Overlay::None,
            focus: Focus::Teleop,
            episode_cursor: 0,
            key_mode,
            notices: Vec::new(),
            bell: None,
            scroll_max: std::cell::Cell::new(u16::MAX),
            record_after_task: false,
            tasks: cfg.recording.tasks.clone(),
            task_chosen_seen: 0,
            workspace: cfg.workspace,
            force_max: cfg.force.f_max,
            rate_hz: cfg.rate_hz,
            joint_half_range: default_joint_half_range(),
            base_max: [cfg.base.max_linear, cfg.base.max_angular],
            gripper: ArmModel::vx300s().gripper,
            sphere_gates: cfg.calibration,
            drive_persistence_s: cfg.drive.persistence_s,
            tap_threshold: cfg.gesture.threshold,
            episode_limit_s: cfg.recording.episode_s,
            show_preview: true,
            camera_sizes: Vec::new(),
            previews: None,
        }
    }

    /// Follows the session between keys (before each frame): a task chosen from the list on the pad
    /// becomes the text of an open task editor (Enter keeps it, typing changes it), and a take that
    /// started closes the editor the record key opened (the pad answered its question).
    pub fn observe(&mut self, snap: &ConsoleSnapshot) {
        let task = snap.status.task.as_ref();
        let chosen = task.map_or(0, |t| t.chosen);
        let new_choice = chosen != self.task_chosen_seen;
        self.task_chosen_seen = chosen;
        if !matches!(self.overlay, Overlay::EditTask(_)) {
            return;
        }
        if self.record_after_task && is_recording(snap) {
            self.overlay = Overlay::None;
            self.record_after_task = false;
            return;
        }
        if let (true, Some(t)) = (new_choice, task) {
            self.overlay = Overlay::EditTask(TaskEdit::new(t.text.clone()));
        }
    }

    /// The task editor is open because the record key needs a task first.
    pub fn records_after_task(&self) -> bool {
        self.record_after_task && matches!(self.overlay, Overlay::EditTask(_))
    }

    /// Gauges scaled for this arm (the one the session drives, e.g. from `--robot-description`).
    pub fn with_arm(mut self, arm: &ArmModel) -> Console {
        self.gripper = arm.gripper;
        self
    }

    /// Add a startup problem (a broken user file): shown in an overlay first, then pinned in the log.
    pub fn add_notice(&mut self, text: String) {
        self.notices.push(text);
        if self.overlay == Overlay::None {
            self.overlay = Overlay::Notice;
        }
    }

    fn lookup(&self, contexts: &[Context], key: &Key) -> Option<Action> {
        contexts
            .iter()
            .find_map(|c| self.keymap.lookup(*c, key))
            .map(|b| b.run)
    }

    pub fn handle_key(&mut self, ev: KeyEvent, snap: &ConsoleSnapshot) -> Vec<Effect> {
        if ev.kind == KeyEventKind::Release {
            // Releases always reach the keyboard device: a hold must end even if an overlay opened.
            return vec![Effect::Release(ev.code)];
        }
        let repeat = ev.kind == KeyEventKind::Repeat;
        let key = Key::from_event(&ev);
        if self.overlay != Overlay::None && !repeat {
            if let Some(effects) = self.always_on(&key, snap) {
                // The stop key may be a character (Space): it still types into the task text.
                let plain = !ev
                    .modifiers
                    .intersects(KeyModifiers::CONTROL | KeyModifiers::ALT);
                if let (Overlay::EditTask(edit), KeyCode::Char(c), true) =
                    (&mut self.overlay, ev.code, plain)
                {
                    edit.apply(tui_input::InputRequest::InsertChar(c));
                }
                return effects;
            }
        }
        match self.overlay.clone() {
            Overlay::Help { scroll } => {
                let max = self.scroll_max.get();
                let to = |scroll: u16| Overlay::Help {
                    scroll: scroll.min(max),
                };
                match self.lookup(&[Context::Record, Context::Teleop, Context::Confirm], &key) {
                    Some(Action::Down) => self.overlay = to(scroll.saturating_add(1)),
                    Some(Action::Up) => self.overlay = to(scroll.saturating_sub(1)),
                    Some(Action::PageDown) => self.overlay = to(scroll.saturating_add(10)),
                    Some(Action::PageUp) => self.overlay = to(scroll.saturating_sub(10)),
                    Some(Action::Quit) if !repeat => return self.quit(snap),
                    Some(Action::Help | Action::Back | Action::ConfirmNo | Action::ConfirmYes)
                        if !repeat =>
                    {
                        self.overlay = Overlay::None
                    }
                    _ => {}
                }
                Vec::new()
            }
            Overlay::Messages { scroll } => {
                let max = self.scroll_max.get();
                let to = |scroll: u16| Overlay::Messages {
                    scroll: scroll.min(max),
                };
                match self.lookup(&[Context::Record, Context::Teleop, Context::Confirm], &key) {
                    // Up goes back in time (the newest message is at the bottom).
                    Some(Action::Up) => self.overlay = to(scroll.saturating_add(1)),
                    Some(Action::Down) => self.overlay = to(scroll.saturating_sub(1)),
                    Some(Action::PageUp) => self.overlay = to(scroll.saturating_add(10)),
                    Some(Action::PageDown) => self.overlay = to(scroll.saturating_sub(10)),
                    Some(Action::Quit) if !repeat => return self.quit(snap),
                    Some(
                        Action::Messages
                        | Action::Help
                        | Action::Back
                        | Action::ConfirmNo
                        | Action::ConfirmYes,
                    ) if !repeat => self.overlay = Overlay::None,
                    _ => {}
                }
                Vec::new()
            }
            Overlay::Notice => {
                if !repeat
                    && matches!(
                        self.lookup(&[Context::Confirm, Context::Record, Context::Teleop], &key),
                        Some(Action::ConfirmYes | Action::ConfirmNo | Action::Back | Action::Help)
                    )
                {
                    self.overlay = Overlay::None;
                }
                Vec::new()
            }
            Overlay::Confirm(what) => {
                if repeat {
                    return Vec::new();
                }
                match self.lookup(&[Context::Confirm], &key) {
                    Some(Action::ConfirmYes) => {
                        self.overlay = Overlay::None;
                        match what {
                            ConfirmAction::QuitWhileRecording => {
                                vec![Effect::ReleaseAll, Effect::Quit]
                            }
                        }
                    }
                    Some(Action::ConfirmNo) => {
                        self.overlay = Overlay::None;
                        Vec::new()
                    }
                    _ => Vec::new(),
                }
            }
            Overlay::EditTask(mut edit) => {
                // Typing and line editing first (Enter, Esc and Tab are not editing keys).
                let editing = !matches!(ev.code, KeyCode::Enter | KeyCode::Esc | KeyCode::Tab);
                if let Some(req) = editing
                    .then(|| tui_input::backend::crossterm::to_input_request(&Event::Key(ev)))
                    .flatten()
                {
                    edit.apply(req);
                    self.overlay = Overlay::EditTask(edit);
                    return Vec::new();
                }
                match self.lookup(&[Context::Confirm], &key) {
                    Some(Action::ConfirmYes) => {
                        let t = edit.text().trim().to_string();
                        if t.is_empty() {
                            // Never silently: an empty task trains language-conditioned policies on
                            // empty prompts (UX B2).
                            edit.refused =
                                Some("a task cannot be empty: type what the robot is doing");
                            self.overlay = Overlay::EditTask(edit);
                            return Vec::new();
                        }
                        self.overlay = Overlay::None;
                        let record = std::mem::take(&mut self.record_after_task);
                        if record {
                            vec![
                                Effect::SetTask(t),
                                Effect::Core(CoreAction::ToggleRecording),
                            ]
                        } else {
                            vec![Effect::SetTask(t)]
                        }
                    }
                    Some(Action::ConfirmNo) => {
                        self.overlay = Overlay::None;
                        self.record_after_task = false;
                        Vec::new()
                    }
                    _ => Vec::new(),
                }
            }
            Overlay::None => {
                let order: &[Context] = match self.focus {
                    Focus::Teleop => &[Context::Teleop, Context::Record],
                    Focus::Episodes => &[Context::Record, Context::Teleop],
                };
                let Some(action) = self.lookup(order, &key) else {
                    return Vec::new();
                };
                self.run(action, ev.code, repeat, snap)
            }
        }
    }

    /// Keys that work over every overlay, as on the main screen: the `[teleop]` stop key reaches the
    /// core, and a Ctrl quit key (`<C-c>`: raw mode turns it into a key, not SIGINT) quits; in the
    /// quit-while-recording question it answers yes. None for any other key.
    fn always_on(&mut self, key: &Key, snap: &ConsoleSnapshot) -> Option<Vec<Effect>> {
        match self.keymap.lookup(Context::Teleop, key).map(|b| b.run)? {
            Action::Core(CoreAction::Stop) => Some(vec![Effect::Core(CoreAction::Stop)]),
            Action::Quit if key.ctrl => {
                let asked = matches!(
                    self.overlay,
                    Overlay::Confirm(ConfirmAction::QuitWhileRecording)
                );
                self.overlay = Overlay::None;
                Some(if asked {
                    vec![Effect::ReleaseAll, Effect::Quit]
                } else {
                    self.quit(snap)
                })
            }
            _ => None,
        }
    }

    fn quit(&mut self, snap: &ConsoleSnapshot) -> Vec<Effect> {
        if is_recording(snap) {
            self.overlay = Overlay::Confirm(ConfirmAction::QuitWhileRecording);
            vec![Effect::ReleaseAll]
        } else {
            vec![Effect::ReleaseAll, Effect::Quit]
        }
    }

    fn run(
        &mut self,
        action: Action,
        code: KeyCode,
        repeat: bool,
        snap: &ConsoleSnapshot,
    ) -> Vec<Effect> {
        let n = snap.recording.episodes.len();
        match action {
            Action::Axis { axis, value, with } => {
                let hold = HoldAction::Axis { axis, value, with };
                if repeat {
                    vec![Effect::Repeat(code)]
                } else {
                    vec![Effect::Press(code, hold)]
                }
            }
            Action::Hold(b) => {
                if repeat {
                    vec![Effect::Repeat(code)]
                } else {
                    vec![Effect::Press(code, HoldAction::Button(b))]
                }
            }
            // One-shot actions fire on presses only (a release-event terminal also reports repeats).
            _ if repeat
                && !matches!(
                    action,
                    Action::Up | Action::Down | Action::PageUp | Action::PageDown
                ) =>
            {
                Vec::new()
            }
            // The first take of a session without a task asks for one (the runtime refuses a take
            // without a task, as an empty task trains language-conditioned policies on empty prompts).
            Action::Core(CoreAction::ToggleRecording)
                if !is_recording(snap)
                    && snap.recording.dataset.is_some()
                    && snap.recording.task.trim().is_empty() =>
            {
                self.overlay = Overlay::EditTask(TaskEdit::new(""));
                self.record_after_task = true;
                vec![Effect::ReleaseAll]
            }
            Action::Core(c) => vec![Effect::Core(c)],
            Action::Help => {
                self.overlay = Overlay::Help { scroll: 0 };
                self.scroll_max.set(u16::MAX);
                vec![Effect::ReleaseAll]
            }
            Action::Messages => {
                self.overlay = Overlay::Messages { scroll: 0 };
                self.scroll_max.set(u16::MAX);
                vec![Effect::ReleaseAll]
            }
            Action::Quit => self.quit(snap),
            Action::ToggleTheme => {
                self.theme = self.theme.toggled();
                Vec::new()
            }
            Action::TogglePreview => {
                self.show_preview = !self.show_preview;
                Vec::new()
            }
            Action::EditTask => {
                self.overlay = Overlay::EditTask(TaskEdit::new(snap.recording.task.clone()));
                vec![Effect::ReleaseAll]
            }
            Action::FocusEpisodes => {
                self.focus = match self.focus {
                    Focus::Teleop => Focus::Episodes,
                    Focus::Episodes => Focus::Teleop,
                };
                Vec::new()
            }
            Action::Back => {
                self.focus = Focus::Teleop;
                Vec::new()
            }
            Action::Up => {
                self.episode_cursor = self
                    .episode_cursor
                    .min(n.saturating_sub(1))
                    .saturating_sub(1);
                Vec::new()
            }
            Action::Down => {
                self.episode_cursor = (self.episode_cursor + 1).min(n.saturating_sub(1));
                Vec::new()
            }
            Action::PageUp => {
                self.episode_cursor = self.episode_cursor.saturating_sub(10);
                Vec::new()
            }
            Action::PageDown => {
                self.episode_cursor = (self.episode_cursor + 10).min(n.saturating_sub(1));
                Vec::new()
            }
            Action::First => {
                self.episode_cursor = 0;
                Vec::new()
            }
            Action::Last => {
                self.episode_cursor = n.saturating_sub(1);
                Vec::new()
            }
            _ => Vec::new(),
        }
    }
}

/// A take is really being recorded: the recorder says so, or the core started one and a recorder
/// exists (it catches up within a tick). Without a dataset nothing is recorded, whatever the core thinks.
pub fn is_recording(snap: &ConsoleSnapshot) -> bool {
    snap.recording.active || (snap.status.recording && snap.recording.dataset.is_some())
}

/// Half of each joint's buffered range (rad), for scaling joint-margin gauges (SPEC §1.2).
pub fn default_joint_half_range() -> [f64; 6] {
    let pi = std::f64::consts::PI;
    let b20 = 20f64.to_radians();
    let b5 = 5f64.to_radians();
    let half = |lo: f64, hi: f64, b: f64| ((hi - b) - (lo + b)) / 2.0;
    [
        half(-pi, pi, b20),
        half(-1.85005, 1.25664, b5),
        half(-1.76278, 1.60570, b5),
        half(-pi, pi, b20),
        half(-1.86750, 2.23402, b5),
        half(-pi, pi, b20),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gripper_gauge_follows_the_arm_description() {
        let cfg = TeleopConfig::default();
        let c = Console::new(
            Keymap::default_keymap(),
            Theme::dark(),
            KeyMode::AutoRepeat,
            &cfg,
        );
        assert_eq!(c.gripper, ArmModel::vx300s().gripper);
        let mut arm = ArmModel::vx300s();
        arm.gripper.open = 2.0;
        assert_eq!(c.with_arm(&arm).gripper.open, 2.0);
    }
}
