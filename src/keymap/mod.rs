//! Keymaps: layered TOML (keymaps/default.toml embedded, then a user file that overrides or extends
//! sections). Sections are contexts (`[teleop] [record] [review] [confirm] [gamepad]`), entries are
//! `{ on = KEY, run = ACTION, desc = TEXT }`. The help overlay and the footer are generated from the
//! resolved keymap. Config, not UI: input devices, the console and review all read it. May import only
//! `config`, `teleop` (pad types) and below; no terminal I/O here.

pub mod action;
pub mod pad;

use crate::config::{self, ConfigError, Loaded};
use crate::teleop::{Axis, Button};
use action::{Action, Key};
use serde::Deserialize;
use std::fmt;
use std::path::Path;
use toml::Spanned;

pub const DEFAULT_KEYMAP_TOML: &str = include_str!("../../keymaps/default.toml");

/// A keymap section: where a binding applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Context {
    /// The console's main screen: driving the robot.
    Teleop,
    /// The main screen's recording and episode-list keys.
    Record,
    /// Dataset triage.
    Review,
    /// A yes/no question.
    Confirm,
    /// The pad's controls (help text, gamepad remapping).
    Gamepad,
}

impl Context {
    pub const ALL: [Context; 5] = [
        Context::Teleop,
        Context::Record,
        Context::Review,
        Context::Confirm,
        Context::Gamepad,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Context::Teleop => "teleop",
            Context::Record => "record",
            Context::Review => "review",
            Context::Confirm => "confirm",
            Context::Gamepad => "gamepad",
        }
    }
}

/// A physical pad control (the `on` of a [gamepad] entry).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PadControl {
    Button(Button),
    Axis(Axis),
}

impl fmt::Display for PadControl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PadControl::Button(b) => write!(f, "{}", b.name()),
            PadControl::Axis(a) => write!(f, "{}", a.name()),
        }
    }
}

/// What triggers a binding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Trigger {
    Key(Key),
    Pad(PadControl),
}

impl fmt::Display for Trigger {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Trigger::Key(k) => write!(f, "{k}"),
            Trigger::Pad(p) => write!(f, "{p}"),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Binding {
    pub on: Trigger,
    pub run: Action,
    pub desc: String,
}

/// The resolved keymap: bindings per context, in file order (the help lists them in this order), and
/// the keyboard's hold windows.
#[derive(Debug, Clone, PartialEq)]
pub struct Keymap {
    sections: Vec<(Context, Vec<Binding>)>,
    pub hold: HoldWindows,
}

/// How the keyboard turns key events into holds (s): the keymap's `[hold]` table (SPEC §7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldWindows {
    /// Auto-repeat mode: a first press counts as held this long (longer than the autorepeat delay).
    pub first_hold_s: f64,
    /// Auto-repeat mode: once repeating, held while gaps between repeats stay below this.
    pub repeat_gap_s: f64,
    /// Release mode: a key with no event for this long counts as released (lost release event).
    pub release_silence_s: f64,
    /// Release mode, once the terminal has sent repeats for a key: it counts as released after this
    /// long without a repeat or release (a stalled SSH link stops the repeats; SPEC §2's 150 ms).
    pub repeated_silence_s: f64,
    /// The feeder (UI thread) must have shown life within this window for the device to vouch.
    pub feeder_timeout_s: f64,
}

impl HoldWindows {
    /// Nothing holds and the keyboard never vouches: only for a broken embedded keymap, which a unit
    /// test forbids.
    const INERT: HoldWindows = HoldWindows {
        first_hold_s: 0.0,
        repeat_gap_s: 0.0,
        release_silence_s: 0.0,
        repeated_silence_s: 0.0,
        feeder_timeout_s: 0.0,
    };
}

impl Default for HoldWindows {
    /// The shipped `[hold]` table (keymaps/default.toml).
    fn default() -> Self {
        Keymap::default_keymap().hold
    }
}

/// The longest any hold window may be (s): a longer one would keep a key "held" after a lost
/// release or a dead link for longer than any terminal's autorepeat delay needs.
const HOLD_WINDOW_MAX_S: f64 = 1.0;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHold {
    first_hold_s: Option<Spanned<f64>>,
    repeat_gap_s: Option<Spanned<f64>>,
    release_silence_s: Option<Spanned<f64>>,
    repeated_silence_s: Option<Spanned<f64>>,
    feeder_timeout_s: Option<Spanned<f64>>,
}

impl RawHold {
    /// Layer over `base` (None: every key must be given) and check each value.
    fn resolve(
        &self,
        path: &str,
        text: &str,
        base: Option<HoldWindows>,
    ) -> Result<HoldWindows, ConfigError> {
        let pick = |name: &str,
                    raw: &Option<Spanned<f64>>,
                    base: Option<f64>|
         -> Result<f64, ConfigError> {
            match (raw, base) {
                (Some(v), _) => {
                    let x = *v.get_ref();
                    if x.is_finite() && x > 0.0 && x <= HOLD_WINDOW_MAX_S {
                        Ok(x)
                    } else {
                        Err(at(
                            path,
                            text,
                            v.span(),
                            format!("[hold] {name} = {x}: must be in (0, {HOLD_WINDOW_MAX_S}] s"),
                            "use a small positive number of seconds; keymaps/default.toml has the defaults"
                                .into(),
                        ))
                    }
                }
                (None, Some(b)) => Ok(b),
                (None, None) => Err(ConfigError::at(
                    path,
                    text,
                    0,
                    format!("[hold] {name} is missing"),
                    format!("add {name} = <seconds> to the [hold] table"),
                )),
            }
        };
        let w = HoldWindows {
            first_hold_s: pick(
                "first_hold_s",
                &self.first_hold_s,
                base.map(|b| b.first_hold_s),
            )?,
            repeat_gap_s: pick(
                "repeat_gap_s",
                &self.repeat_gap_s,
                base.map(|b| b.repeat_gap_s),
            )?,
            release_silence_s: pick(
                "release_silence_s",
                &self.release_silence_s,
                base.map(|b| b.release_silence_s),
            )?,
            repeated_silence_s: pick(
                "repeated_silence_s",
                &self.repeated_silence_s,
                base.map(|b| b.repeated_silence_s),
            )?,
            feeder_timeout_s: pick(
                "feeder_timeout_s",
                &self.feeder_timeout_s,
                base.map(|b| b.feeder_timeout_s),
            )?,
        };
        if w.repeated_silence_s > w.release_silence_s {
            let span = self
                .repeated_silence_s
                .as_ref()
                .map_or(0, |v| v.span().start);
            return Err(ConfigError::at(
                path,
                text,
                span,
                format!(
                    "[hold] repeated_silence_s = {} is longer than release_silence_s = {}",
                    w.repeated_silence_s, w.release_silence_s
                ),
                "a key that is repeating must time out sooner, not later: lower repeated_silence_s"
                    .into(),
            ));
        }
        Ok(w)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEntry {
    on: Spanned<String>,
    run: Spanned<String>,
    #[serde(default)]
    desc: String,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSection {
    #[serde(default)]
    replace: bool,
    #[serde(default)]
    keymap: Vec<RawEntry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKeymap {
    teleop: Option<RawSection>,
    record: Option<RawSection>,
    review: Option<RawSection>,
    confirm: Option<RawSection>,
    gamepad: Option<RawSection>,
    hold: Option<RawHold>,
}

impl RawKeymap {
    fn section(&self, c: Context) -> Option<&RawSection> {
        match c {
            Context::Teleop => self.teleop.as_ref(),
            Context::Record => self.record.as_ref(),
            Context::Review => self.review.as_ref(),
            Context::Confirm => self.confirm.as_ref(),
            Context::Gamepad => self.gamepad.as_ref(),
        }
    }
}

fn keymap_fix(message: &str) -> String {
    if message.contains("unknown field") && message.contains("`teleop`") {
        "sections are [teleop], [record], [review], [confirm], [gamepad] and [hold]".into()
    } else if message.contains("unknown field") && message.contains("`first_hold_s`") {
        "[hold] holds first_hold_s, repeat_gap_s, release_silence_s, repeated_silence_s and feeder_timeout_s".into()
    } else if message.contains("unknown field") && message.contains("`replace`") {
        "a section holds only keymap = [ … ] and optionally replace = true".into()
    } else if message.contains("unknown field") || message.contains("missing field") {
        "each entry is { on = \"KEY\", run = \"ACTION\", desc = \"what it does\" }".into()
    } else if message.contains("invalid type") {
        "check the value's type: on/run/desc are quoted strings, keymap is a list [ {…}, {…} ], replace is true/false".into()
    } else {
        "fix the TOML syntax at that spot (see https://toml.io); keymaps/default.toml shows the format".into()
    }
}

fn action_fix(message: &str) -> String {
    if message.starts_with("unknown action") || message.starts_with("wrong arguments") {
        format!("write one of: {}", action::ACTION_GRAMMAR)
    } else if message.contains("pad button") {
        "use one of the buttons listed, e.g. run = \"hold l2\"".into()
    } else if message.contains("axis value") {
        "use +1 or -1 (or a fraction such as +0.5), e.g. run = \"axis left_y +1\"".into()
    } else {
        "use one of the values listed; keymaps/default.toml has an example of every action".into()
    }
}

fn at(
    path: &str,
    text: &str,
    span: std::ops::Range<usize>,
    message: String,
    fix: String,
) -> ConfigError {
    ConfigError::at(path, text, span.start, message, fix)
}

fn parse_entry(path: &str, text: &str, ctx: Context, e: &RawEntry) -> Result<Binding, ConfigError> {
    let run: Action = e
        .run
        .get_ref()
        .parse()
        .map_err(|err: action::ActionParseError| {
            at(
                path,
                text,
                e.run.span(),
                format!("[{}] {}", ctx.name(), err.message),
                action_fix(&err.message),
            )
        })?;
    let raw_on = e.on.get_ref().as_str();
    let on = if ctx == Context::Gamepad {
        let pad = if let Some(b) = Button::from_name(raw_on) {
            PadControl::Button(b)
        } else if let Some(a) = Axis::from_name(raw_on) {
            PadControl::Axis(a)
        } else {
            return Err(at(
                path,
                text,
                e.on.span(),
                format!("[gamepad] unknown pad control \"{raw_on}\""),
                format!(
                    "use a button ({}) or an axis (left_x, left_y, right_x, right_y)",
                    Button::ALL
                        .iter()
                        .map(|b| b.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        };
        let fits = matches!(
            (pad, run),
            (PadControl::Button(_), Action::Hold(_))
                | (PadControl::Axis(_), Action::Axis { with: None, .. })
                | (_, Action::Noop)
        );
        if !fits {
            return Err(at(
                path,
                text,
                e.run.span(),
                format!("[gamepad] \"{raw_on}\" cannot run \"{run}\""),
                "a pad button runs \"hold <button>\", a pad axis runs \"axis <axis> <+1|-1>\""
                    .into(),
            ));
        }
        Trigger::Pad(pad)
    } else {
        let key = Key::parse(raw_on).map_err(|err| {
            at(
                path,
                text,
                e.on.span(),
                format!("[{}] {}", ctx.name(), err.message),
                format!("write {}", action::KEY_GRAMMAR),
            )
        })?;
        if run.is_hold() && ctx != Context::Teleop {
            return Err(at(
                path,
                text,
                e.run.span(),
                format!(
                    "[{}] \"{run}\" is a hold-type action, only [teleop] drives the robot",
                    ctx.name()
                ),
                "move this binding to [teleop], or bind a one-shot action here".into(),
            ));
        }
        Trigger::Key(key)
    };
    Ok(Binding {
        on,
        run,
        desc: e.desc.trim().to_string(),
    })
}

impl Keymap {
    /// The embedded default keymap.
    pub fn default_keymap() -> Keymap {
        match Self::parse("keymaps/default.toml", DEFAULT_KEYMAP_TOML, None) {
            Ok(k) => k,
            // Only reachable if the shipped file were broken; a unit test forbids that.
            Err(_) => Keymap {
                sections: Vec::new(),
                hold: HoldWindows::INERT,
            },
        }
    }

    /// Parse a keymap file, layered over `base` (None: the file stands alone, as the default does).
    pub fn parse(path: &str, text: &str, base: Option<&Keymap>) -> Result<Keymap, ConfigError> {
        let raw: RawKeymap = toml::from_str(text)
            .map_err(|e| ConfigError::from_toml(path, text, &e, &keymap_fix))?;
        let mut sections = Vec::new();
        for ctx in Context::ALL {
            let mut bindings: Vec<Binding> =
                base.map(|b| b.section(ctx).to_vec()).unwrap_or_default();
            if let Some(sec) = raw.section(ctx) {
                if sec.replace {
                    bindings.clear();
                }
                let mut seen: Vec<(Trigger, &Spanned<String>)> = Vec::new();
                for e in &sec.keymap {
                    let b = parse_entry(path, text, ctx, e)?;
                    if let Some((_, first)) = seen.iter().find(|(t, _)| *t == b.on) {
                        let (line, _) = config::line_col(text, first.span().start);
                        return Err(at(
                            path,
                            text,
                            e.on.span(),
                            format!(
                                "[{}] \"{}\" is bound twice (first on line {line})",
                                ctx.name(),
                                e.on.get_ref()
                            ),
                            "keep one binding per key in a section".into(),
                        ));
                    }
                    seen.push((b.on, &e.on));
                    // A user entry replaces every default binding of its key, in place.
                    match bindings.iter().position(|x| x.on == b.on) {
                        Some(i) => {
                            bindings.retain(|x| x.on != b.on);
                            bindings.insert(i.min(bindings.len()), b);
                        }
                        None => bindings.push(b),
                    }
                }
            }
            bindings.retain(|b| b.run != Action::Noop);
            sections.push((ctx, bindings));
        }
        let hold = raw
            .hold
            .unwrap_or_default()
            .resolve(path, text, base.map(|b| b.hold))?;
        Ok(Keymap { sections, hold })
    }

    pub fn section(&self, ctx: Context) -> &[Binding] {
        self.sections
            .iter()
            .find(|(c, _)| *c == ctx)
            .map(|(_, b)| b.as_slice())
            .unwrap_or(&[])
    }

    /// The binding of `key` in `ctx`.
    pub fn lookup(&self, ctx: Context, key: &Key) -> Option<&Binding> {
        self.section(ctx)
            .iter()
            .find(|b| b.on == Trigger::Key(*key))
    }

    /// Keys bound to exactly this action in `ctx`, in file order (for footer hints).
    pub fn keys_for(&self, ctx: Context, action: &Action) -> Vec<Key> {
        self.section(ctx)
            .iter()
            .filter(|b| b.run == *action)
            .filter_map(|b| match b.on {
                Trigger::Key(k) => Some(k),
                Trigger::Pad(_) => None,
            })
            .collect()
    }

    /// The first key bound to `action` in `ctx`, as text ("?" when unbound, so hints never lie by
    /// naming a key that does nothing — callers drop hints whose key is unbound).
    pub fn key_label(&self, ctx: Context, action: &Action) -> Option<String> {
        self.keys_for(ctx, action).first().map(|k| k.to_string())
    }
}

/// How the operator picks a task from the list on the pad (R2 + D-pad up / down as the core reads the
/// virtual pad), named by the physical controls the `[gamepad]` section puts there.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PadChordHint {
    /// "R2 + D-pad ↑/↓".
    pub long: String,
    /// "R2+↑/↓".
    pub short: String,
}

impl Keymap {
    /// The physical button that drives the virtual pad's `button` ("R2", "D-pad ↑"):
    /// the first `[gamepad]` entry that holds it, the button itself when the section is empty (the
    /// identity remap), None when no control drives it (a hint naming it would lie).
    pub fn pad_label(&self, button: Button) -> Option<String> {
        let pad = self.section(Context::Gamepad);
        if pad.is_empty() {
            return Some(button.label().to_string());
        }
        pad.iter().find_map(|b| match (b.on, &b.run) {
            // Only a button may hold one (the parser refuses an axis there).
            (Trigger::Pad(PadControl::Button(p)), Action::Hold(v)) if *v == button => {
                Some(p.label().to_string())
            }
            _ => None,
        })
    }

    /// The pad's task-list chord (R2 held, D-pad up / down), or None when a control of it is unbound.
    pub fn task_pick_hint(&self) -> Option<PadChordHint> {
        let with = self.pad_label(Button::R2)?;
        let up = self.pad_label(Button::DpadUp)?;
        let down = self.pad_label(Button::DpadDown)?;
        let (long, short) = match (up.strip_prefix("D-pad "), down.strip_prefix("D-pad ")) {
            (Some(u), Some(d)) => (format!("D-pad {u}/{d}"), format!("{u}/{d}")),
            _ => (format!("{up}/{down}"), format!("{up}/{down}")),
        };
        Some(PadChordHint {
            long: format!("{with} + {long}"),
            short: format!("{with}+{short}"),
        })
    }
}

/// Resolve `--keymap FILE` and the user file `keymap.toml` in `user_dir`. The explicit file must work;
/// a broken default-location file is returned as a warning with the default keymap.
pub fn load_keymap(
    arg: Option<&Path>,
    user_dir: Option<&Path>,
) -> Result<Loaded<Keymap>, ConfigError> {
    config::load_layered(
        arg,
        user_dir,
        "keymap.toml",
        "keymap",
        Keymap::default_keymap(),
        &|file, text, default| Keymap::parse(file, text, Some(default)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::{ArmSelection, CoreAction};

    fn k(s: &str) -> Key {
        Key::parse(s).unwrap()
    }

    #[test]
    fn default_keymap_parses_standalone() {
        let km = Keymap::parse("default", DEFAULT_KEYMAP_TOML, None).unwrap();
        for ctx in Context::ALL {
            assert!(!km.section(ctx).is_empty(), "{ctx:?}");
        }
        assert_eq!(km, Keymap::default_keymap());
    }

    /// SPEC §2: every operator action has a keyboard binding.
    #[test]
    fn default_keyboard_covers_every_spec_action() {
        let km = Keymap::default_keymap();
        let all: Vec<Action> = [Context::Teleop, Context::Record]
            .iter()
            .flat_map(|c| km.section(*c).iter().map(|b| b.run))
            .collect();
        let has = |a: Action| all.contains(&a);
        for axis in Axis::ALL {
            for sign in [1.0, -1.0] {
                assert!(
                    has(Action::Axis {
                        axis,
                        value: sign,
                        with: None
                    }),
                    "{axis:?} {sign}"
                );
            }
        }
        for axis in [Axis::LeftX, Axis::LeftY] {
            for sign in [1.0, -1.0] {
                assert!(
                    has(Action::Axis {
                        axis,
                        value: sign,
                        with: Some(Button::R2)
                    }),
                    "pitch/yaw"
                );
            }
        }
        for axis in [Axis::RightX, Axis::RightY] {
            for sign in [1.0, -1.0] {
                assert!(
                    has(Action::Axis {
                        axis,
                        value: sign,
                        with: Some(Button::L2)
                    }),
                    "base"
                );
            }
        }
        for a in [
            Action::Hold(Button::Triangle),
            Action::Hold(Button::Cross),
            Action::Core(CoreAction::SelectArm(ArmSelection::Left)),
            Action::Core(CoreAction::SelectArm(ArmSelection::Right)),
            Action::Core(CoreAction::SelectArm(ArmSelection::Both)),
            Action::Core(CoreAction::SpeedUp),
            Action::Core(CoreAction::SpeedDown),
            Action::Core(CoreAction::HomeSelected),
            Action::Core(CoreAction::Home(ArmSelection::Both)),
            Action::Core(CoreAction::ToggleRecording),
            Action::Core(CoreAction::DiscardTake),
            Action::Quit,
            Action::Help,
        ] {
            assert!(has(a), "{a}");
        }
    }

    /// The pad hints name the physical controls the `[gamepad]` section puts on the core's chord, and
    /// none when a control of it is unbound.
    #[test]
    fn the_task_list_hint_names_the_remapped_pad_controls() {
        let km = Keymap::default_keymap();
        let h = km.task_pick_hint().unwrap();
        assert_eq!(h.long, "R2 + D-pad ↑/↓");
        assert_eq!(h.short, "R2+↑/↓");
        // R2 moved to L1, the D-pad's up / down to Triangle / Cross.
        let text = r#"
[gamepad]
keymap = [
  { on = "r2", run = "noop", desc = "" },
  { on = "l1", run = "hold r2", desc = "" },
  { on = "dpad_up", run = "noop", desc = "" },
  { on = "triangle", run = "hold dpad_up", desc = "" },
  { on = "dpad_down", run = "noop", desc = "" },
  { on = "cross", run = "hold dpad_down", desc = "" },
]
"#;
        let re = Keymap::parse("mine.toml", text, Some(&km)).unwrap();
        assert_eq!(re.pad_label(Button::R2).as_deref(), Some("L1"));
        let h = re.task_pick_hint().unwrap();
        assert_eq!(h.long, "L1 + Triangle/Cross");
        assert_eq!(h.short, "L1+Triangle/Cross");
        // Nothing holding R2 means no hint at all.
        let text = r#"
[gamepad]
keymap = [
  { on = "r2", run = "noop", desc = "" },
  { on = "l1", run = "noop", desc = "" },
]
"#;
        let none = Keymap::parse("mine.toml", text, Some(&re)).unwrap();
        assert_eq!(none.pad_label(Button::R2), None);
        assert_eq!(none.task_pick_hint(), None);
    }

    #[test]
    fn no_key_is_bound_twice_across_the_main_screen_without_intent() {
        // [record] keys that share a key with [teleop] only act while the episode list is focused.
        let km = Keymap::default_keymap();
        for b in km.section(Context::Record) {
            if let Some(t) = km.section(Context::Teleop).iter().find(|t| t.on == b.on) {
                assert!(
                    matches!(b.run, Action::Up | Action::Down),
                    "{} shared by {} and {}",
                    b.on,
                    t.run,
                    b.run
                );
            }
        }
    }

    #[test]
    fn user_file_overrides_extends_and_unbinds() {
        let base = Keymap::default_keymap();
        let user = r#"
[teleop]
keymap = [
  { on = "w", run = "axis left_y -1", desc = "inverted" },
  { on = "<F2>", run = "record", desc = "record" },
  { on = "Z", run = "noop" },
]
"#;
        let km = Keymap::parse("u.toml", user, Some(&base)).unwrap();
        let w = km.lookup(Context::Teleop, &k("w")).unwrap();
        assert_eq!(w.desc, "inverted");
        let pos_w = km
            .section(Context::Teleop)
            .iter()
            .position(|b| b.on == Trigger::Key(k("w")));
        assert_eq!(pos_w, Some(0), "override stays in place");
        assert!(km.lookup(Context::Teleop, &k("<F2>")).is_some());
        assert!(km.lookup(Context::Teleop, &k("Z")).is_none());
        assert!(
            km.lookup(Context::Teleop, &k("s")).is_some(),
            "untouched defaults stay"
        );
        let km = Keymap::parse(
            "u.toml",
            "[confirm]\nreplace = true\nkeymap = [{ on = \"j\", run = \"confirm_yes\" }]\n",
            Some(&base),
        )
        .unwrap();
        assert_eq!(km.section(Context::Confirm).len(), 1);
    }

    #[test]
    fn errors_name_line_and_fix() {
        let e = Keymap::parse(
            "u.toml",
            "[teleop]\nkeymap = [\n  { on = \"w\", run = \"fly\" },\n]\n",
            None,
        )
        .unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("u.toml:3:"), "{s}");
        assert!(s.contains("unknown action \"fly\""), "{s}");
        assert!(s.contains("fix: write one of"), "{s}");
    }

    #[test]
    fn hold_windows_layer_and_are_checked() {
        let base = Keymap::default_keymap();
        assert_eq!(base.hold, HoldWindows::default());
        assert!(base.hold.repeated_silence_s < base.hold.release_silence_s);
        let km = Keymap::parse("u.toml", "[hold]\nfirst_hold_s = 0.7\n", Some(&base)).unwrap();
        assert_eq!(km.hold.first_hold_s, 0.7);
        assert_eq!(km.hold.release_silence_s, base.hold.release_silence_s);
        for (bad, says) in [
            (
                "[hold]\nrepeated_silence_s = 0.0\n",
                "repeated_silence_s = 0",
            ),
            (
                "[hold]\nrelease_silence_s = 30.0\n",
                "release_silence_s = 30",
            ),
            (
                "[hold]\nrepeated_silence_s = 0.9\nrelease_silence_s = 0.5\n",
                "longer than",
            ),
            ("[hold]\nrelease_silence = 0.5\n", "unknown field"),
        ] {
            let e = Keymap::parse("u.toml", bad, Some(&base))
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("u.toml:") && e.contains(says), "{bad}: {e}");
        }
        let e = Keymap::parse("alone.toml", "[hold]\nfirst_hold_s = 0.6\n", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("repeat_gap_s is missing"), "{e}");
    }

    #[test]
    fn loader_explicit_fails_default_location_warns() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("keymap.toml");
        std::fs::write(
            &f,
            "[teleop]\nkeymap = [{ on = \"<Hyper-x>\", run = \"quit\" }]\n",
        )
        .unwrap();
        let l = load_keymap(None, Some(dir.path())).unwrap();
        assert_eq!(l.value, Keymap::default_keymap());
        assert!(l.warning.unwrap().to_string().contains("unknown key"));
        assert!(load_keymap(Some(&f), None).is_err());
        assert!(load_keymap(Some(&dir.path().join("missing.toml")), None).is_err());
    }
}
