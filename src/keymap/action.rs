//! What a key (or pad control) does, as data: the `run = "…"` strings of keymaps/default.toml.
//! Hold-type actions drive the keyboard's virtual pad while the key is held; one-shot actions are
//! either teleop core actions (sent to the loop) or console-only actions. Also the key grammar
//! (`"w"`, `"W"`, `"<Up>"`, `"<C-c>"`, `"<Space>"`). No terminal, no robot.

use crate::teleop::config::{DriveMapping, TrackerMapping};
use crate::teleop::task::TaskPick;
use crate::teleop::{ArmSelection, Axis, Button, CoreAction, Coupling, Side, TakeVerdict};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::fmt;

/// A label for a saved episode (review / triage): the one label type, kept with the episode notes.
pub use crate::dataset::sidecar::EpisodeLabel;

/// Everything a binding can run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// While held: deflect a virtual stick axis by `value` (−1..1; +1 = left / up), holding `with` too
    /// (e.g. R2 for orientation, L2 — the deadman — for the base).
    Axis {
        axis: Axis,
        value: f64,
        with: Option<Button>,
    },
    /// While held: hold a virtual pad button (L2 deadman, R2 orientation, Triangle open, Cross close…).
    Hold(Button),
    /// One shot: a teleop core action (arm selection, speed, recording, discard, home, sleep, stop, resume).
    Core(CoreAction),
    /// Console: toggle the help overlay.
    Help,
    /// Console: the message history (every message kept, scrollable).
    Messages,
    /// Console: quit (asks first while recording).
    Quit,
    ToggleTheme,
    /// Console: the camera preview on / off (shown where there is room).
    TogglePreview,
    /// Edit the language task of the next episodes.
    EditTask,
    /// Move keyboard focus to the episode list (and back).
    FocusEpisodes,
    ConfirmYes,
    ConfirmNo,
    /// Close an overlay / leave a mode.
    Back,
    Up,
    Down,
    PageUp,
    PageDown,
    First,
    Last,
    // Review / triage.
    PlayPause,
    StepForward,
    StepBack,
    NextCamera,
    Label(EpisodeLabel),
    MarkDelete,
    ApplyDeletions,
    /// Review-only commands (`review <cmd>`; see [`ReviewAction`]).
    Review(ReviewAction),
    /// Unbinds the key (a user keymap's way to remove a default binding).
    Noop,
}

/// Triage commands of `untether review` (`run = "review open"`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ReviewAction {
    Open,
    Sort,
    Reverse,
    Filter,
    FlaggedOnly,
    Keep,
    NeedsReview,
    Note,
    NextFeature,
    PrevFeature,
    NextDim,
    PrevDim,
    AllDims,
    JumpForward,
    JumpBack,
    Problems,
    /// Detail view: the trim mark starts at the cursor's frame.
    TrimStart,
    /// Detail view: the trim mark ends at (and keeps) the cursor's frame.
    TrimEnd,
    /// Sort by the previous column (`Sort` is the next one).
    SortPrev,
    /// Start (or end) a range at the cursor: the next decision or label covers it.
    SelectRange,
    /// Select every shown (filtered) episode: the next decision or label covers them.
    SelectAll,
    /// Undo the last decision, label, note or trim (single or bulk), one level a press.
    Undo,
    /// Mark-and-advance on or off.
    Advance,
    /// Detail view: every camera of the episode at once (a grid) or one at a time.
    CameraGrid,
    /// Detail view: the camera panel fills the view (the plots hidden) or shares it.
    CameraFull,
    /// Detail view: play faster (0.5×, 1×, 2×, 4×).
    Faster,
    /// Detail view: play slower.
    Slower,
    /// Detail view: draw the action and the state of the selected joint together, or stop.
    Overlay,
    /// Detail view: the y axis fits the time window's data, or the whole episode's.
    YFit,
    /// Detail view: halve the time window around the cursor.
    ZoomIn,
    /// Detail view: double the time window, up to the whole episode.
    ZoomOut,
}

impl ReviewAction {
    pub const ALL: [ReviewAction; 31] = [
        ReviewAction::Open,
        ReviewAction::Sort,
        ReviewAction::Reverse,
        ReviewAction::Filter,
        ReviewAction::FlaggedOnly,
        ReviewAction::Keep,
        ReviewAction::NeedsReview,
        ReviewAction::Note,
        ReviewAction::NextFeature,
        ReviewAction::PrevFeature,
        ReviewAction::NextDim,
        ReviewAction::PrevDim,
        ReviewAction::AllDims,
        ReviewAction::JumpForward,
        ReviewAction::JumpBack,
        ReviewAction::Problems,
        ReviewAction::TrimStart,
        ReviewAction::TrimEnd,
        ReviewAction::SortPrev,
        ReviewAction::SelectRange,
        ReviewAction::SelectAll,
        ReviewAction::Undo,
        ReviewAction::Advance,
        ReviewAction::CameraGrid,
        ReviewAction::CameraFull,
        ReviewAction::Faster,
        ReviewAction::Slower,
        ReviewAction::Overlay,
        ReviewAction::YFit,
        ReviewAction::ZoomIn,
        ReviewAction::ZoomOut,
    ];
    pub fn name(self) -> &'static str {
        match self {
            ReviewAction::Open => "open",
            ReviewAction::Sort => "sort",
            ReviewAction::Reverse => "reverse",
            ReviewAction::Filter => "filter",
            ReviewAction::FlaggedOnly => "flagged",
            ReviewAction::Keep => "keep",
            ReviewAction::NeedsReview => "needs_review",
            ReviewAction::Note => "note",
            ReviewAction::NextFeature => "next_feature",
            ReviewAction::PrevFeature => "prev_feature",
            ReviewAction::NextDim => "next_dim",
            ReviewAction::PrevDim => "prev_dim",
            ReviewAction::AllDims => "all_dims",
            ReviewAction::JumpForward => "jump_forward",
            ReviewAction::JumpBack => "jump_back",
            ReviewAction::Problems => "problems",
            ReviewAction::TrimStart => "trim_start",
            ReviewAction::TrimEnd => "trim_end",
            ReviewAction::SortPrev => "sort_prev",
            ReviewAction::SelectRange => "select_range",
            ReviewAction::SelectAll => "select_all",
            ReviewAction::Undo => "undo",
            ReviewAction::Advance => "advance",
            ReviewAction::CameraGrid => "camera_grid",
            ReviewAction::CameraFull => "camera_full",
            ReviewAction::Faster => "faster",
            ReviewAction::Slower => "slower",
            ReviewAction::Overlay => "overlay",
            ReviewAction::YFit => "y_fit",
            ReviewAction::ZoomIn => "zoom_in",
            ReviewAction::ZoomOut => "zoom_out",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ActionParseError {
    pub message: String,
}

pub const ACTION_GRAMMAR: &str = "axis <left_x|left_y|right_x|right_y> <+1|-1> [with <button>], hold <button>, \
select <left|right|both>, speed <up|down>, record, discard, rerecord, pause, home <selected|left|right|both>, \
sleep <left|right|both>, stop, resume, coupling <none|rigid|mirror|next>, task <next|previous>, help, quit, toggle_theme, edit_task, focus_episodes, confirm_yes, confirm_no, \
back, up, down, page_up, page_down, first, last, play_pause, step_forward, step_back, next_camera, \
label <success|failure|clear>, mark_delete, apply_deletions, review <open|sort|reverse|filter|flagged|keep|\
needs_review|note|next_feature|prev_feature|next_dim|prev_dim|all_dims|jump_forward|jump_back|problems|\
trim_start|trim_end|sort_prev|select_range|select_all|undo|advance|camera_grid|camera_full|faster|slower|\
overlay|y_fit|zoom_in|zoom_out>, noop";

fn parse_button(s: &str) -> Result<Button, ActionParseError> {
    Button::from_name(s).ok_or_else(|| ActionParseError {
        message: format!(
            "unknown pad button \"{s}\" (buttons are {})",
            Button::names()
        ),
    })
}

fn parse_side(s: &str) -> Result<Side, ActionParseError> {
    match s {
        "left" => Ok(Side::Left),
        "right" => Ok(Side::Right),
        _ => Err(ActionParseError {
            message: format!("unknown arm \"{s}\" (use left or right)"),
        }),
    }
}

fn parse_arms(s: &str, allow_selected: bool) -> Result<Option<ArmSelection>, ActionParseError> {
    Ok(Some(match s {
        "left" => ArmSelection::Left,
        "right" => ArmSelection::Right,
        "both" => ArmSelection::Both,
        "selected" if allow_selected => return Ok(None),
        _ => {
            return Err(ActionParseError {
                message: format!(
                    "unknown arm \"{s}\" (use left, right, both{})",
                    if allow_selected { " or selected" } else { "" }
                ),
            })
        }
    }))
}

impl std::str::FromStr for Action {
    type Err = ActionParseError;

    fn from_str(s: &str) -> Result<Action, ActionParseError> {
        let words: Vec<&str> = s.split_whitespace().collect();
        let bad_arity = || ActionParseError {
            message: format!("wrong arguments in action \"{s}\""),
        };
        let one = |i: usize| words.get(i).copied().ok_or_else(bad_arity);
        let head = words.first().copied().unwrap_or("");
        let simple = |a: Action| {
            if words.len() == 1 {
                Ok(a)
            } else {
                Err(bad_arity())
            }
        };
        match head {
            "axis" => {
                let axis = Axis::from_name(one(1)?).ok_or_else(|| ActionParseError {
                    message: format!(
                        "unknown axis \"{}\" (axes are left_x, left_y, right_x, right_y)",
                        words[1]
                    ),
                })?;
                let raw = one(2)?;
                let value: f64 = raw.parse().ok().filter(|v: &f64| v.is_finite() && v.abs() <= 1.0 && *v != 0.0).ok_or_else(|| {
                    ActionParseError {
                        message: format!("axis value \"{raw}\" must be a number in [-1, 1] other than 0, e.g. +1 or -1"),
                    }
                })?;
                let with = match words.len() {
                    3 => None,
                    5 if words[3] == "with" => Some(parse_button(words[4])?),
                    _ => return Err(bad_arity()),
                };
                Ok(Action::Axis { axis, value, with })
            }
            "hold" if words.len() == 2 => Ok(Action::Hold(parse_button(words[1])?)),
            "select" if words.len() == 2 => {
                let arms = parse_arms(words[1], false)?.ok_or_else(bad_arity)?;
                Ok(Action::Core(CoreAction::SelectArm(arms)))
            }
            "speed" if words.len() == 2 => match words[1] {
                "up" => Ok(Action::Core(CoreAction::SpeedUp)),
                "down" => Ok(Action::Core(CoreAction::SpeedDown)),
                w => Err(ActionParseError {
                    message: format!("speed takes up or down, not \"{w}\""),
                }),
            },
            "record" => simple(Action::Core(CoreAction::ToggleRecording)),
            "discard" => simple(Action::Core(CoreAction::DiscardTake)),
            "rerecord" => simple(Action::Core(CoreAction::Rerecord)),
            "pause" => simple(Action::Core(CoreAction::TogglePause)),
            "home" if words.len() == 2 => Ok(Action::Core(match parse_arms(words[1], true)? {
                None => CoreAction::HomeSelected,
                Some(a) => CoreAction::Home(a),
            })),
            "sleep" if words.len() <= 2 => {
                let arms = match words.get(1) {
                    None => ArmSelection::Both,
                    Some(w) => parse_arms(w, false)?.ok_or_else(bad_arity)?,
                };
                Ok(Action::Core(CoreAction::Sleep(arms)))
            }
            "stop" => simple(Action::Core(CoreAction::Stop)),
            "resume" => simple(Action::Core(CoreAction::Resume)),
            "clutch" if words.len() == 2 => Ok(Action::Core(CoreAction::ToggleClutch(parse_side(
                words[1],
            )?))),
            "forward_reset" => simple(Action::Core(CoreAction::ForwardReset)),
            "mapping" if words.len() == 2 => {
                Ok(Action::Core(CoreAction::SetMapping(match words[1] {
                    "reference" => TrackerMapping::Reference,
                    "human" => TrackerMapping::Human,
                    w => {
                        return Err(ActionParseError {
                            message: format!("mapping takes reference or human, not \"{w}\""),
                        })
                    }
                })))
            }
            "drive" if words.len() == 2 => match words[1] {
                "toggle" => Ok(Action::Core(CoreAction::ToggleDrive)),
                "stencil" => Ok(Action::Core(CoreAction::SetDriveMapping(
                    DriveMapping::Stencil,
                ))),
                "thumbs_up" => Ok(Action::Core(CoreAction::SetDriveMapping(
                    DriveMapping::ThumbsUp,
                ))),
                w => Err(ActionParseError {
                    message: format!("drive takes toggle, stencil or thumbs_up, not \"{w}\""),
                }),
            },
            "coupling" if words.len() == 2 => Ok(Action::Core(match words[1] {
                "none" => CoreAction::Coupling(Coupling::None),
                "rigid" => CoreAction::Coupling(Coupling::Rigid),
                "mirror" => CoreAction::Coupling(Coupling::Mirror),
                "next" => CoreAction::CouplingNext,
                w => {
                    return Err(ActionParseError {
                        message: format!("coupling takes none, rigid, mirror or next, not \"{w}\""),
                    })
                }
            })),
            "stencil_calibrate" => simple(Action::Core(CoreAction::StencilCalibrate)),
            "tap" if words.len() == 2 => match words[1] {
                "record" => Ok(Action::Core(CoreAction::TapRecord)),
                "test" => Ok(Action::Core(CoreAction::TapTest)),
                w => Err(ActionParseError {
                    message: format!("tap takes record or test, not \"{w}\""),
                }),
            },
            "calibrate" if words.len() == 2 => match words[1] {
                "accept" => Ok(Action::Core(CoreAction::CalibrateAccept)),
                "cancel" => Ok(Action::Core(CoreAction::CalibrateCancel)),
                w => Ok(Action::Core(CoreAction::Calibrate(parse_side(w)?))),
            },
            "help" => simple(Action::Help),
            "messages" => simple(Action::Messages),
            "quit" => simple(Action::Quit),
            "toggle_theme" => simple(Action::ToggleTheme),
            "toggle_preview" => simple(Action::TogglePreview),
            "edit_task" => simple(Action::EditTask),
            "focus_episodes" => simple(Action::FocusEpisodes),
            "confirm_yes" => simple(Action::ConfirmYes),
            "confirm_no" => simple(Action::ConfirmNo),
            "back" => simple(Action::Back),
            "up" => simple(Action::Up),
            "down" => simple(Action::Down),
            "page_up" => simple(Action::PageUp),
            "page_down" => simple(Action::PageDown),
            "first" => simple(Action::First),
            "last" => simple(Action::Last),
            "play_pause" => simple(Action::PlayPause),
            "step_forward" => simple(Action::StepForward),
            "step_back" => simple(Action::StepBack),
            "next_camera" => simple(Action::NextCamera),
            "label" if words.len() == 2 => Ok(Action::Label(match words[1] {
                "success" => EpisodeLabel::Success,
                "failure" => EpisodeLabel::Failure,
                "clear" => EpisodeLabel::Clear,
                w => {
                    return Err(ActionParseError {
                        message: format!("label takes success, failure or clear, not \"{w}\""),
                    })
                }
            })),
            "mark_delete" => simple(Action::MarkDelete),
            "task" if words.len() == 2 => Ok(Action::Core(CoreAction::Task(match words[1] {
                "next" => TaskPick::Next,
                "previous" => TaskPick::Previous,
                w => {
                    return Err(ActionParseError {
                        message: format!("task takes next or previous, not \"{w}\""),
                    })
                }
            }))),
            "label_take" if words.len() == 2 => {
                Ok(Action::Core(CoreAction::LabelTake(match words[1] {
                    "success" => TakeVerdict::Success,
                    "failure" => TakeVerdict::Failure,
                    "delete" => TakeVerdict::Delete,
                    w => {
                        return Err(ActionParseError {
                            message: format!(
                                "label_take takes success, failure or delete, not \"{w}\""
                            ),
                        })
                    }
                })))
            }
            "apply_deletions" => simple(Action::ApplyDeletions),
            "review" if words.len() == 2 => ReviewAction::ALL
                .iter()
                .find(|a| a.name() == words[1])
                .map(|a| Action::Review(*a))
                .ok_or_else(|| ActionParseError {
                    message: format!("unknown review command \"{}\"", words[1]),
                }),
            "noop" => simple(Action::Noop),
            "hold" | "select" | "speed" | "home" | "sleep" | "label" | "label_take" | "review"
            | "clutch" | "mapping" | "calibrate" | "drive" | "tap" | "coupling" | "task" => {
                Err(bad_arity())
            }
            _ => Err(ActionParseError {
                message: format!("unknown action \"{s}\""),
            }),
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let arms = |a: &ArmSelection| a.name();
        match self {
            Action::Axis { axis, value, with } => {
                write!(f, "axis {} {:+}", axis.name(), value)?;
                if let Some(b) = with {
                    write!(f, " with {}", b.name())?;
                }
                Ok(())
            }
            Action::Hold(b) => write!(f, "hold {}", b.name()),
            Action::Core(c) => match c {
                CoreAction::SelectArm(a) => write!(f, "select {}", arms(a)),
                CoreAction::SpeedUp => write!(f, "speed up"),
                CoreAction::SpeedDown => write!(f, "speed down"),
                CoreAction::ToggleRecording => write!(f, "record"),
                CoreAction::DiscardTake => write!(f, "discard"),
                CoreAction::Rerecord => write!(f, "rerecord"),
                CoreAction::TogglePause => write!(f, "pause"),
                CoreAction::Home(a) => write!(f, "home {}", arms(a)),
                CoreAction::HomeSelected => write!(f, "home selected"),
                CoreAction::Sleep(a) => write!(f, "sleep {}", arms(a)),
                CoreAction::Stop => write!(f, "stop"),
                CoreAction::Resume => write!(f, "resume"),
                CoreAction::ToggleClutch(s) => write!(f, "clutch {}", s.name()),
                CoreAction::ForwardReset => write!(f, "forward_reset"),
                CoreAction::SetMapping(m) => write!(f, "mapping {}", m.name()),
                CoreAction::Calibrate(s) => write!(f, "calibrate {}", s.name()),
                CoreAction::CalibrateAccept => write!(f, "calibrate accept"),
                CoreAction::CalibrateCancel => write!(f, "calibrate cancel"),
                CoreAction::ToggleDrive => write!(f, "drive toggle"),
                CoreAction::SetDriveMapping(m) => write!(f, "drive {}", m.name()),
                CoreAction::StencilCalibrate => write!(f, "stencil_calibrate"),
                CoreAction::TapRecord => write!(f, "tap record"),
                CoreAction::TapTest => write!(f, "tap test"),
                CoreAction::Coupling(c) => write!(f, "coupling {}", c.name()),
                CoreAction::CouplingNext => write!(f, "coupling next"),
                CoreAction::LabelTake(v) => write!(f, "label_take {}", verdict_word(*v)),
                CoreAction::Task(p) => write!(f, "task {}", p.name()),
            },
            Action::Help => write!(f, "help"),
            Action::Messages => write!(f, "messages"),
            Action::Quit => write!(f, "quit"),
            Action::ToggleTheme => write!(f, "toggle_theme"),
            Action::TogglePreview => write!(f, "toggle_preview"),
            Action::EditTask => write!(f, "edit_task"),
            Action::FocusEpisodes => write!(f, "focus_episodes"),
            Action::ConfirmYes => write!(f, "confirm_yes"),
            Action::ConfirmNo => write!(f, "confirm_no"),
            Action::Back => write!(f, "back"),
            Action::Up => write!(f, "up"),
            Action::Down => write!(f, "down"),
            Action::PageUp => write!(f, "page_up"),
            Action::PageDown => write!(f, "page_down"),
            Action::First => write!(f, "first"),
            Action::Last => write!(f, "last"),
            Action::PlayPause => write!(f, "play_pause"),
            Action::StepForward => write!(f, "step_forward"),
            Action::StepBack => write!(f, "step_back"),
            Action::NextCamera => write!(f, "next_camera"),
            Action::Label(l) => write!(
                f,
                "label {}",
                match l {
                    EpisodeLabel::Success => "success",
                    EpisodeLabel::Failure => "failure",
                    EpisodeLabel::Clear => "clear",
                }
            ),
            Action::MarkDelete => write!(f, "mark_delete"),
            Action::ApplyDeletions => write!(f, "apply_deletions"),
            Action::Review(r) => write!(f, "review {}", r.name()),
            Action::Noop => write!(f, "noop"),
        }
    }
}

/// The keymap word of a verdict (`label_take success`).
fn verdict_word(v: TakeVerdict) -> &'static str {
    match v {
        TakeVerdict::Success => "success",
        TakeVerdict::Failure => "failure",
        TakeVerdict::Delete => "delete",
    }
}

impl Action {
    /// Hold-type actions act while the key is held; all others fire once per press.
    pub fn is_hold(&self) -> bool {
        matches!(self, Action::Axis { .. } | Action::Hold(_))
    }
}

/// A key as keymaps write it. Letters carry their case (shift folded in); `shift` is only used for
/// non-character keys (`<S-Tab>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Key {
    pub code: KeyCode,
    pub ctrl: bool,
    pub alt: bool,
    pub shift: bool,
}

const NAMED_KEYS: [(&str, KeyCode); 15] = [
    ("Space", KeyCode::Char(' ')),
    ("Enter", KeyCode::Enter),
    ("Esc", KeyCode::Esc),
    ("Tab", KeyCode::Tab),
    ("BackTab", KeyCode::BackTab),
    ("Backspace", KeyCode::Backspace),
    ("Up", KeyCode::Up),
    ("Down", KeyCode::Down),
    ("Left", KeyCode::Left),
    ("Right", KeyCode::Right),
    ("Home", KeyCode::Home),
    ("End", KeyCode::End),
    ("PageUp", KeyCode::PageUp),
    ("PageDown", KeyCode::PageDown),
    ("Delete", KeyCode::Delete),
];

pub const KEY_GRAMMAR: &str = "a single character (\"w\", \"W\", \"?\"), or <Name> with Name one of Space, Enter, \
Esc, Tab, BackTab, Backspace, Up, Down, Left, Right, Home, End, PageUp, PageDown, Delete, Insert, F1..F12, \
optionally with modifiers C- (ctrl), A- (alt), S- (shift): \"<C-c>\", \"<S-Up>\"";

impl Key {
    pub fn char(c: char) -> Key {
        Key {
            code: KeyCode::Char(c),
            ctrl: false,
            alt: false,
            shift: false,
        }
    }

    /// Normalise a terminal key event: shift is folded into the character; ctrl letters are lower case.
    pub fn from_event(ev: &KeyEvent) -> Key {
        let ctrl = ev.modifiers.contains(KeyModifiers::CONTROL);
        let alt = ev.modifiers.contains(KeyModifiers::ALT);
        let shift = ev.modifiers.contains(KeyModifiers::SHIFT);
        match ev.code {
            KeyCode::Char(c) => {
                let c = if ctrl {
                    c.to_ascii_lowercase()
                } else if shift && c.is_ascii_lowercase() {
                    c.to_ascii_uppercase()
                } else {
                    c
                };
                Key {
                    code: KeyCode::Char(c),
                    ctrl,
                    alt,
                    shift: false,
                }
            }
            KeyCode::BackTab => Key {
                code: KeyCode::BackTab,
                ctrl,
                alt,
                shift: false,
            },
            code => Key {
                code,
                ctrl,
                alt,
                shift,
            },
        }
    }

    pub fn parse(s: &str) -> Result<Key, ActionParseError> {
        let bad = || ActionParseError {
            message: format!("unknown key \"{s}\""),
        };
        let mut chars = s.chars();
        if let (Some(c), None) = (chars.next(), chars.next()) {
            if c.is_control() {
                return Err(bad());
            }
            return Ok(Key::char(c));
        }
        let inner = s
            .strip_prefix('<')
            .and_then(|r| r.strip_suffix('>'))
            .ok_or_else(bad)?;
        let mut key = Key::char(' ');
        let mut rest = inner;
        loop {
            if let Some(r) = rest.strip_prefix("C-") {
                key.ctrl = true;
                rest = r;
            } else if let Some(r) = rest.strip_prefix("A-") {
                key.alt = true;
                rest = r;
            } else if let Some(r) = rest.strip_prefix("S-") {
                key.shift = true;
                rest = r;
            } else {
                break;
            }
        }
        let mut rc = rest.chars();
        key.code = if let (Some(c), None) = (rc.next(), rc.next()) {
            let c = if key.ctrl {
                c.to_ascii_lowercase()
            } else if key.shift && c.is_ascii_lowercase() {
                c.to_ascii_uppercase()
            } else {
                c
            };
            key.shift = false;
            KeyCode::Char(c)
        } else if let Some((_, code)) = NAMED_KEYS.iter().find(|(n, _)| *n == rest) {
            *code
        } else if rest == "Insert" {
            KeyCode::Insert
        } else if let Some(n) = rest
            .strip_prefix('F')
            .and_then(|n| n.parse::<u8>().ok())
            .filter(|n| (1..=12).contains(n))
        {
            KeyCode::F(n)
        } else {
            return Err(bad());
        };
        if key.code == KeyCode::BackTab {
            key.shift = false;
        }
        Ok(key)
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name: String = match self.code {
            KeyCode::Char(' ') => "Space".into(),
            KeyCode::Char(c) => c.to_string(),
            KeyCode::F(n) => format!("F{n}"),
            KeyCode::Insert => "Insert".into(),
            code => NAMED_KEYS
                .iter()
                .find(|(_, k)| *k == code)
                .map(|(n, _)| n.to_string())
                .unwrap_or_else(|| format!("{code:?}")),
        };
        let plain_char = matches!(self.code, KeyCode::Char(c) if c != ' ');
        if plain_char && !self.ctrl && !self.alt {
            return write!(f, "{name}");
        }
        write!(f, "<")?;
        if self.ctrl {
            write!(f, "C-")?;
        }
        if self.alt {
            write!(f, "A-")?;
        }
        if self.shift {
            write!(f, "S-")?;
        }
        write!(f, "{name}>")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn actions_round_trip_through_their_text() {
        for s in [
            "axis left_y +1",
            "axis right_x -1 with l2",
            "axis left_x +0.5 with r2",
            "hold l2",
            "hold triangle",
            "select both",
            "speed up",
            "record",
            "discard",
            "home selected",
            "home both",
            "sleep left",
            "stop",
            "resume",
            "clutch left",
            "forward_reset",
            "mapping human",
            "calibrate right",
            "calibrate accept",
            "calibrate cancel",
            "drive toggle",
            "drive stencil",
            "drive thumbs_up",
            "stencil_calibrate",
            "tap record",
            "tap test",
            "help",
            "quit",
            "label failure",
            "noop",
        ] {
            let a: Action = s.parse().unwrap();
            assert_eq!(a.to_string(), s);
            assert_eq!(a.to_string().parse::<Action>().unwrap(), a);
        }
        assert!("axis left_y +1".parse::<Action>().unwrap().is_hold());
        assert!(!"record".parse::<Action>().unwrap().is_hold());
    }

    #[test]
    fn bad_actions_say_what_is_wrong() {
        let e = |s: &str| s.parse::<Action>().unwrap_err().message;
        assert!(e("jump").contains("unknown action \"jump\""));
        assert!(e("hold l4").contains("unknown pad button \"l4\""));
        assert!(e("axis left_z +1").contains("unknown axis"));
        assert!(e("axis left_y 2").contains("[-1, 1]"));
        assert!(e("axis left_y 0").contains("other than 0"));
        assert!(e("select middle").contains("unknown arm"));
        assert!(e("help me").contains("wrong arguments"));
    }

    #[test]
    fn keys_parse_and_print() {
        for s in [
            "w",
            "W",
            "?",
            "<Space>",
            "<Up>",
            "<C-c>",
            "<S-Tab>",
            "<F5>",
            "<A-x>",
            "<PageDown>",
        ] {
            let k = Key::parse(s).unwrap();
            assert_eq!(k.to_string(), s);
        }
        assert!(Key::parse("<Hyper-x>").is_err());
        assert!(Key::parse("ww").is_err());
        let ev = KeyEvent::new(KeyCode::Char('w'), KeyModifiers::SHIFT);
        assert_eq!(Key::from_event(&ev), Key::parse("W").unwrap());
        let ev = KeyEvent::new(
            KeyCode::Char('C'),
            KeyModifiers::CONTROL | KeyModifiers::SHIFT,
        );
        assert_eq!(Key::from_event(&ev), Key::parse("<C-c>").unwrap());
    }
}
