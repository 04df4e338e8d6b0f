//! Drawing the console from a `ConsoleSnapshot` and the `Console` state. Pure rendering: the same
//! inputs give the same buffer (the snapshot tests rely on it). Everything the operator reads comes from
//! the snapshot; every key name comes from the keymap. Layout, header and footer here; the panels and
//! overlays in `arm`, `panels` and `overlays`.

mod arm;
mod overlays;
mod panels;
mod preview;

use arm::*;
use overlays::*;
use panels::*;
pub use preview::{preview_no_room, preview_size, PREVIEW_MIN_H};

use super::console::{is_recording, Console, Focus, Overlay};
use super::theme::Role;
use super::widgets::{
    bar, centered, ellipsize, gauge_role, hints, line_width, margin_role, panel, plain, styled,
    title, wrap_rows,
};
use crate::input::keyboard::KeyMode;
use crate::input::DeviceState;
use crate::keymap::action::Action;
use crate::keymap::{Binding, Context, Trigger};
use crate::runtime::ConsoleSnapshot;
use crate::teleop::config::DriveMapping;
use crate::teleop::rhythm::PhaseKind;
use crate::teleop::{
    ArmSelection, ArmStatus, Axis, Button, ClutchHold, CoreAction, Coupling, IkStatus, InputMode,
    Level, OperateMode, SensorRole, SensorState, Side, StencilCalibStatus, StencilZone,
    SweepStatus, TakeVerdict, TapRoutine, TrackerStatus, STENCIL_POINTS,
};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Clear, Paragraph, Wrap};
use ratatui::Frame;

/// Workspace margin (m) below which a gauge warns, and at or below which it shows halt (at the wall).
pub const MARGIN_WARN_M: f64 = 0.03;

pub const MARGIN_HALT_M: f64 = 0.002;

/// Joint margin (rad) thresholds: 10° and 2° from the buffered limit.
pub const JOINT_WARN_RAD: f64 = 0.1745;

pub const JOINT_HALT_RAD: f64 = 0.035;

/// Jacobian condition number above which the arm counts as near a singularity (the sim home pose
/// reads ~110, an extended arm ~30; it grows without bound at a singularity).
pub const CONDITION_WARN: f64 = 300.0;

pub fn draw(frame: &mut Frame, c: &Console, snap: &ConsoleSnapshot) {
    let area = frame.area();
    let tall = area.height >= 34;
    let arm_h = if tall { 16 } else { 11 };
    let mid_h = if tall { 6 } else { 5 };
    let [header, arms, mid, bottom, footer] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(arm_h),
        Constraint::Length(mid_h),
        Constraint::Min(3),
        Constraint::Length(1),
    ])
    .areas(area);
    draw_header(frame, header, c, snap);
    let [left, right] =
        Layout::horizontal([Constraint::Ratio(1, 2), Constraint::Ratio(1, 2)]).areas(arms);
    for (side, r) in [(Side::Left, left), (Side::Right, right)] {
        draw_arm(frame, r, c, snap, side, tall);
    }
    let [base, rec, dev] = Layout::horizontal([
        Constraint::Ratio(1, 3),
        Constraint::Ratio(1, 3),
        Constraint::Ratio(1, 3),
    ])
    .areas(mid);
    draw_base(frame, base, c, snap);
    draw_recording(frame, rec, c, snap);
    draw_devices(frame, dev, c, snap);
    let [eps, log] =
        Layout::horizontal([Constraint::Ratio(1, 2), Constraint::Ratio(1, 2)]).areas(bottom);
    // The camera preview takes the top of the episode list's half where there is room for it.
    let eps = match preview_size(c, area) {
        Some(size) => {
            let [cams, rest] = Layout::vertical([
                Constraint::Length(preview::PREVIEW_ROWS),
                Constraint::Min(3),
            ])
            .areas(eps);
            preview::draw_preview(frame, cams, c, size);
            rest
        }
        None => eps,
    };
    draw_episodes(frame, eps, c, snap);
    draw_messages(frame, log, c, snap);
    if preview_no_room(c, area) {
        // Said on the Messages panel's lower border: the preview is on, the terminal too small.
        let note = format!(" camera preview: needs {PREVIEW_MIN_H} rows ");
        let w = (note.chars().count() as u16).min(log.width.saturating_sub(2));
        if w > 0 && log.height >= 2 {
            let r = Rect::new(log.x + log.width - 1 - w, log.y + log.height - 1, w, 1);
            frame.render_widget(Paragraph::new(styled(&c.theme, Role::Dim, note)), r);
        }
    }
    draw_footer(frame, footer, c, snap);
    match &c.overlay {
        Overlay::None => {}
        Overlay::Help { scroll } => draw_help(frame, area, c, *scroll),
        Overlay::Confirm(what) => draw_confirm(frame, area, c, what.question()),
        Overlay::EditTask(edit) => draw_edit_task(frame, area, c, edit),
        Overlay::Notice => draw_notice(frame, area, c),
        Overlay::Messages { scroll } => draw_message_history(frame, area, c, snap, *scroll),
    }
    if let (Overlay::None, Some(rs)) = (&c.overlay, snap.status.rhythm.as_ref()) {
        if rs.phase == crate::teleop::rhythm::PhaseKind::Reset {
            draw_countdown(frame, arms, c, rs);
        }
    }
    if let (Overlay::None, Some(sw)) = (
        &c.overlay,
        snap.status.tracker.as_ref().and_then(|t| t.sweep.as_ref()),
    ) {
        draw_sweep(frame, area, c, sw);
    }
    if let (Overlay::None, Some(sc)) = (
        &c.overlay,
        snap.status
            .tracker
            .as_ref()
            .and_then(|t| t.stencil_calib.as_ref()),
    ) {
        draw_stencil_calib(frame, area, c, sc);
    }
}

pub(super) fn fmt_dur(s: f64) -> String {
    let s = s.max(0.0);
    let m = (s / 60.0).floor();
    format!("{:02}:{:04.1}", m as u64, s - m * 60.0)
}

fn draw_header(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
    let t = &c.theme;
    let st = &snap.status;
    let ls = &snap.loop_stats;
    let recording = is_recording(snap);
    let rate_ok = (ls.rate_hz - c.rate_hz).abs() <= 0.02 * c.rate_hz;
    let worst_ms = ls.period_worst * 1e3;
    let period_ms = 1e3 / c.rate_hz.max(1.0);
    let sep = || styled(t, Role::Dim, " │ ");
    // Full first; narrower variants drop words, never values.
    for compact in [0u8, 1, 2] {
        let mut spans = vec![styled(t, Role::Title, "untether")];
        if compact == 0 {
            spans.push(styled(t, Role::Dim, format!(" {}", snap.robot)));
        }
        if st.input_stale || st.robot_stale {
            let what = if st.robot_stale {
                "ROBOT STALE"
            } else {
                "INPUT STALE"
            };
            spans.push(sep());
            spans.push(styled(t, Role::Halt, format!("{what}: holding")));
        }
        if st.stop {
            // The latched stop: say how to leave it (the keyboard key and the pad's Options).
            let key = c
                .keymap
                .key_label(Context::Teleop, &Action::Core(CoreAction::Resume))
                .map(|k| {
                    // "R" reads like "r" (which moves the arm up): say the shift.
                    let upper = k.len() == 1 && k.chars().all(|ch| ch.is_ascii_uppercase());
                    if upper {
                        format!("Shift-{k}")
                    } else {
                        k
                    }
                })
                .unwrap_or_else(|| "?".into());
            spans.push(sep());
            spans.push(styled(
                t,
                Role::Halt,
                if compact < 2 {
                    format!("STOPPED: {key} or Options resumes")
                } else {
                    format!("STOPPED ({key})")
                },
            ));
        }
        if st.ps_held_s > 0.0 {
            spans.push(sep());
            spans.push(styled(
                t,
                Role::Halt,
                format!("exit in {:.1} s", (2.0 - st.ps_held_s).max(0.0)),
            ));
        }
        spans.push(sep());
        if st.input_mode == InputMode::Pad {
            spans.push(styled(
                t,
                Role::Text,
                if compact < 2 { "arms " } else { "" },
            ));
            spans.push(styled(t, Role::Accent, st.selected.name().to_uppercase()));
            let cp = st.coupling;
            if cp.mode != Coupling::None {
                let word = cp.mode.name().to_uppercase();
                spans.push(styled(
                    t,
                    if cp.holding || cp.easing {
                        Role::Warn
                    } else {
                        Role::Selection
                    },
                    if cp.easing {
                        format!(" {word} easing ")
                    } else if cp.holding {
                        format!(" {word} hold ")
                    } else {
                        format!(" {word} ")
                    },
                ));
            }
        } else {
            spans.push(styled(t, Role::Accent, st.input_mode.name().to_uppercase()));
        }
        if let Some(r) = st.replay {
            use crate::teleop::replay::ReplayPhase;
            let fps = r.fps.max(1.0);
            let what = match r.phase {
                ReplayPhase::EaseIn => "easing in".to_string(),
                ReplayPhase::Play => {
                    format!("{:.1}/{:.1} s", r.frame as f64 / fps, r.frames as f64 / fps)
                }
                ReplayPhase::Rest => "to rest".to_string(),
            };
            spans.push(sep());
            spans.push(styled(
                t,
                Role::Selection,
                format!(" ▶ REPLAY ep {} {what} ", r.episode),
            ));
        }
        if st.mode == OperateMode::Drive {
            spans.push(sep());
            spans.push(styled(t, Role::Warn, " DRIVE: arms hold "));
        } else if st.input_mode != InputMode::Pad {
            spans.push(styled(t, Role::Dim, " · arm mode"));
        }
        spans.push(sep());
        spans.push(styled(
            t,
            Role::Text,
            if compact < 2 { "speed " } else { "" },
        ));
        spans.push(styled(t, Role::Accent, format!("{:.0}%", st.speed * 100.0)));
        let rhythm = st.rhythm.as_ref();
        let limit = rhythm
            .and_then(|_| (c.episode_limit_s > 0.0).then_some(c.episode_limit_s))
            .filter(|_| compact < 2);
        if recording {
            spans.push(sep());
            spans.push(styled(
                t,
                Role::Recording,
                match limit {
                    Some(l) => format!(
                        " ● REC {} / {} ",
                        fmt_dur(snap.recording.take_s),
                        fmt_dur(l)
                    ),
                    None => format!(" ● REC {} ", fmt_dur(snap.recording.take_s)),
                },
            ));
        } else if let Some(rs) = rhythm.filter(|r| r.phase == PhaseKind::Reset) {
            spans.push(sep());
            spans.push(styled(
                t,
                Role::Warn,
                format!(
                    "RESET {:.0} s{}",
                    rs.left_s.unwrap_or(0.0).ceil(),
                    if rs.paused { " (paused)" } else { "" }
                ),
            ));
        } else if compact == 0 {
            spans.push(sep());
            spans.push(styled(t, Role::Dim, "not recording"));
        }
        spans.push(sep());
        spans.push(styled(
            t,
            Role::Text,
            if compact < 2 { "loop " } else { "" },
        ));
        spans.push(styled(
            t,
            if rate_ok { Role::Ok } else { Role::Warn },
            format!("{:.1} Hz", ls.rate_hz),
        ));
        spans.push(styled(t, Role::Dim, " worst "));
        spans.push(styled(
            t,
            if worst_ms > 2.0 * period_ms {
                Role::Warn
            } else {
                Role::Text
            },
            format!("{worst_ms:.1} ms"),
        ));
        if compact == 0 {
            spans.push(styled(
                t,
                Role::Dim,
                format!(" p99 {:.1} ms", ls.period_p99 * 1e3),
            ));
        }
        if line_width(&spans) <= r.width as usize || compact == 2 {
            frame.render_widget(Paragraph::new(Line::from(spans)), r);
            return;
        }
    }
}

/// Keys (first of each action) for a group of actions, e.g. "w/s/a/d".
pub(super) fn keys_of(c: &Console, ctx: Context, actions: &[Action]) -> Option<String> {
    let ks: Vec<String> = actions
        .iter()
        .filter_map(|a| c.keymap.key_label(ctx, a))
        .collect();
    (!ks.is_empty()).then(|| ks.join("/"))
}

pub(super) fn axis(axis: Axis, value: f64, with: Option<Button>) -> Action {
    Action::Axis { axis, value, with }
}

fn draw_footer(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
    let t = &c.theme;
    let rec_label = if is_recording(snap) {
        "stop rec"
    } else {
        "rec"
    };
    let groups: Vec<(Context, Vec<Action>, &str)> = match (&c.overlay, c.focus) {
        (Overlay::Help { .. }, _) => vec![
            (Context::Teleop, vec![Action::Help], "close"),
            (Context::Record, vec![Action::Up, Action::Down], "scroll"),
        ],
        (Overlay::Confirm(_), _) => vec![
            (Context::Confirm, vec![Action::ConfirmYes], "yes"),
            (Context::Confirm, vec![Action::ConfirmNo], "no"),
        ],
        (Overlay::EditTask(_), _) => {
            // Characters are typed into the task: only other keys can save or cancel.
            let pairs = [(Action::ConfirmYes, "save"), (Action::ConfirmNo, "cancel")]
                .into_iter()
                .filter_map(|(a, label)| {
                    let k = edit_keys(c, a);
                    (!k.is_empty()).then(|| (k, label.to_string()))
                })
                .collect::<Vec<_>>();
            frame.render_widget(Paragraph::new(hints(t, &pairs, r.width as usize)), r);
            return;
        }
        (Overlay::Notice, _) => vec![(Context::Confirm, vec![Action::ConfirmYes], "close")],
        (Overlay::Messages { .. }, _) => vec![
            (Context::Teleop, vec![Action::Messages], "close"),
            (
                Context::Record,
                vec![Action::Up, Action::Down],
                "older/newer",
            ),
            (
                Context::Record,
                vec![Action::PageUp, Action::PageDown],
                "page",
            ),
        ],
        (Overlay::None, Focus::Episodes) => vec![
            (Context::Record, vec![Action::Up, Action::Down], "select"),
            (
                Context::Record,
                vec![Action::FocusEpisodes],
                "back to teleop",
            ),
            (Context::Teleop, vec![Action::Help], "help"),
            (Context::Teleop, vec![Action::Quit], "quit"),
        ],
        (Overlay::None, Focus::Teleop) if snap.status.mode == OperateMode::Drive => vec![
            (Context::Teleop, vec![Action::Help], "help"),
            (
                Context::Teleop,
                vec![Action::Core(CoreAction::ToggleDrive)],
                "arm mode (or tap, L3)",
            ),
            (
                Context::Teleop,
                vec![Action::Hold(Button::L2)],
                "deadman (or L2)",
            ),
            (
                Context::Teleop,
                vec![Action::Core(CoreAction::StencilCalibrate)],
                "stencil",
            ),
            (
                Context::Teleop,
                vec![Action::Core(CoreAction::Stop)],
                "stop",
            ),
            (Context::Teleop, vec![Action::Quit], "quit"),
        ],
        (Overlay::None, Focus::Teleop) if snap.status.input_mode != InputMode::Pad => vec![
            (Context::Teleop, vec![Action::Help], "help"),
            (
                Context::Teleop,
                vec![
                    Action::Core(CoreAction::ToggleClutch(Side::Left)),
                    Action::Core(CoreAction::ToggleClutch(Side::Right)),
                ],
                "clutch (or L1/R1)",
            ),
            (
                Context::Teleop,
                vec![Action::Core(CoreAction::ToggleDrive)],
                "drive",
            ),
            (
                Context::Teleop,
                vec![Action::Core(CoreAction::ForwardReset)],
                "forward",
            ),
            (
                Context::Teleop,
                vec![
                    Action::Core(CoreAction::Calibrate(Side::Left)),
                    Action::Core(CoreAction::Calibrate(Side::Right)),
                ],
                "calibrate",
            ),
            (
                Context::Teleop,
                vec![
                    Action::Core(CoreAction::SetMapping(
                        crate::teleop::config::TrackerMapping::Reference,
                    )),
                    Action::Core(CoreAction::SetMapping(
                        crate::teleop::config::TrackerMapping::Human,
                    )),
                ],
                "mapping",
            ),
            (
                Context::Record,
                vec![Action::Core(CoreAction::ToggleRecording)],
                rec_label,
            ),
            (Context::Teleop, vec![Action::Quit], "quit"),
            (
                Context::Teleop,
                vec![Action::Core(CoreAction::Stop)],
                "stop",
            ),
        ],
        (Overlay::None, Focus::Teleop) => vec![
            (Context::Teleop, vec![Action::Help], "help"),
            (
                Context::Teleop,
                vec![
                    axis(Axis::LeftY, 1.0, None),
                    axis(Axis::LeftX, 1.0, None),
                    axis(Axis::LeftY, -1.0, None),
                    axis(Axis::LeftX, -1.0, None),
                ],
                "move",
            ),
            (
                Context::Teleop,
                vec![
                    axis(Axis::RightY, 1.0, None),
                    axis(Axis::RightY, -1.0, None),
                ],
                "up/down",
            ),
            (
                Context::Teleop,
                vec![
                    Action::Core(CoreAction::SelectArm(ArmSelection::Left)),
                    Action::Core(CoreAction::SelectArm(ArmSelection::Right)),
                    Action::Core(CoreAction::SelectArm(ArmSelection::Both)),
                ],
                "arm",
            ),
            (
                Context::Teleop,
                vec![Action::Hold(Button::Triangle), Action::Hold(Button::Cross)],
                "grip",
            ),
            (
                Context::Record,
                vec![Action::Core(CoreAction::ToggleRecording)],
                rec_label,
            ),
            (Context::Teleop, vec![Action::Quit], "quit"),
            (
                Context::Teleop,
                vec![
                    Action::Core(CoreAction::SpeedUp),
                    Action::Core(CoreAction::SpeedDown),
                ],
                "speed",
            ),
            (
                Context::Teleop,
                vec![Action::Core(CoreAction::HomeSelected)],
                "home",
            ),
        ],
    };
    let mut pairs: Vec<(String, String)> = groups
        .into_iter()
        .filter_map(|(ctx, acts, label)| keys_of(c, ctx, &acts).map(|k| (k, label.to_string())))
        .collect();
    // Too wide: drop hints from the end of the list, but help (first) and quit stay.
    let width = |p: &[(String, String)]| {
        p.iter()
            .map(|(k, d)| k.chars().count() + d.chars().count() + 3)
            .sum::<usize>()
    };
    while width(&pairs) > r.width as usize && pairs.len() > 2 {
        let drop = pairs
            .iter()
            .rposition(|(_, d)| d != "quit" && d != "help")
            .unwrap_or(pairs.len() - 1);
        pairs.remove(drop);
    }
    frame.render_widget(Paragraph::new(hints(t, &pairs, r.width as usize)), r);
}

/// The help text lines, generated from the active keymap (the overlay and docs use the same).
pub fn help_lines<'a>(c: &Console, width: usize) -> Vec<Line<'a>> {
    let t = &c.theme;
    let mut lines = Vec::new();
    let (mode, how) = match c.key_mode {
        KeyMode::ReleaseEvents => ("key release events", "a key moves exactly while it is held"),
        KeyMode::AutoRepeat => (
            "auto-repeat hold",
            "no release events here: a tap moves ~0.6 s, a held key while it repeats",
        ),
    };
    lines.push(Line::from(vec![
        styled(t, Role::Text, "keyboard mode: "),
        styled(t, Role::Accent, mode),
    ]));
    lines.push(Line::from(styled(t, Role::Dim, ellipsize(how, width))));
    lines.push(Line::from(styled(
        t,
        Role::Dim,
        ellipsize(
            "movement keys drive the selected arm(s); base keys move it only while held",
            width,
        ),
    )));
    for (ctx, heading) in [
        (Context::Teleop, "Teleop"),
        (Context::Record, "Recording and episodes"),
        (Context::Gamepad, "Gamepad (PS4)"),
    ] {
        let entries = help_entries(c.keymap.section(ctx));
        if entries.is_empty() {
            continue;
        }
        lines.push(Line::from(""));
        lines.push(Line::from(styled(t, Role::Title, heading.to_string())));
        let key_w = entries
            .iter()
            .map(|(k, _)| k.chars().count())
            .max()
            .unwrap_or(1)
            .min(14);
        let two_col_desc = (width.saturating_sub(2) / 2).saturating_sub(key_w + 2);
        let cols = if two_col_desc >= 26 { 2 } else { 1 };
        let rows = entries.len().div_ceil(cols);
        for row in 0..rows {
            let mut spans: Vec<Span> = Vec::new();
            for col in 0..cols {
                if let Some((k, d)) = entries.get(col * rows + row) {
                    let desc_w = if cols == 2 {
                        two_col_desc
                    } else {
                        width.saturating_sub(key_w + 2)
                    };
                    let d = ellipsize(d, desc_w);
                    spans.push(styled(t, Role::Key, format!("{k:>key_w$}  ")));
                    spans.push(styled(t, Role::Text, format!("{d:<desc_w$}")));
                    if col + 1 < cols {
                        spans.push(plain("  "));
                    }
                }
            }
            lines.push(Line::from(spans));
        }
    }
    lines
}
