//! The console's overlays: help (generated from the keymap), confirm, edit task and startup notices.
//! Pure rendering (see `view`).

use super::*;

/// One help entry: the keys bound to the same action and description, e.g. "+ =  speed +10%".
pub(super) fn help_entries(bindings: &[Binding]) -> Vec<(String, String)> {
    let mut out: Vec<(String, String, String)> = Vec::new();
    for b in bindings {
        let desc = if b.desc.is_empty() {
            b.run.to_string()
        } else {
            b.desc.clone()
        };
        let run = b.run.to_string();
        let on = match b.on {
            Trigger::Key(k) => k.to_string(),
            Trigger::Pad(p) => p.to_string(),
        };
        match out.iter_mut().find(|(_, d, r)| *d == desc && *r == run) {
            Some(e) => {
                e.0.push(' ');
                e.0.push_str(&on);
            }
            None => out.push((on, desc, run)),
        }
    }
    out.into_iter().map(|(k, d, _)| (k, d)).collect()
}

pub(super) fn draw_help(frame: &mut Frame, area: Rect, c: &Console, scroll: u16) {
    let t = &c.theme;
    let r = centered(
        area,
        area.width.saturating_sub(4).min(110),
        area.height.saturating_sub(2),
    );
    frame.render_widget(Clear, r);
    let block = panel(t, Line::from(title(t, "Help")), true);
    let inner = block.inner(r);
    let lines = help_lines(c, inner.width as usize);
    let max_scroll = (lines.len() as u16).saturating_sub(inner.height);
    c.scroll_max.set(max_scroll);
    let scroll = scroll.min(max_scroll);
    let more = if scroll < max_scroll {
        let k = keys_of(c, Context::Record, &[Action::Down]).unwrap_or_default();
        format!(" more below: {k} ")
    } else {
        String::new()
    };
    let block = block.title_bottom(Line::from(styled(t, Role::Dim, more)));
    frame.render_widget(block, r);
    frame.render_widget(Paragraph::new(lines).scroll((scroll, 0)), inner);
}

pub(super) fn draw_confirm(frame: &mut Frame, area: Rect, c: &Console, question: &str) {
    let t = &c.theme;
    let r = centered(area, 60, 7);
    frame.render_widget(Clear, r);
    let block = panel(t, Line::from(title(t, "Confirm")), true);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let yes: String = c
        .keymap
        .keys_for(Context::Confirm, &Action::ConfirmYes)
        .iter()
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join("/");
    let no_all: String = c
        .keymap
        .keys_for(Context::Confirm, &Action::ConfirmNo)
        .iter()
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join("/");
    let lines = vec![
        Line::from(styled(t, Role::Warn, question.to_string())),
        Line::from(""),
        Line::from(vec![
            styled(t, Role::Key, yes),
            styled(t, Role::Text, " yes   "),
            styled(t, Role::Key, no_all),
            styled(t, Role::Text, " no"),
        ]),
    ];
    frame.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), inner);
}

pub(super) fn draw_edit_task(
    frame: &mut Frame,
    area: Rect,
    c: &Console,
    edit: &crate::ui::console::TaskEdit,
) {
    let t = &c.theme;
    let r = centered(area, area.width.saturating_sub(6).min(90), 6);
    frame.render_widget(Clear, r);
    let record = c.records_after_task();
    let heading = if record {
        "The take needs a task: what is the robot doing?"
    } else {
        "Task of the next episodes"
    };
    let block = panel(t, Line::from(title(t, heading)), true);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let label = |a: Action| edit_keys(c, a);
    let w = inner.width as usize;
    // The line scrolled so that the cursor stays in view; the cursor is the character under it in
    // reverse (a thin bar at the end of the line).
    let chars: Vec<char> = edit.text().chars().collect();
    let cursor = edit.input.cursor().min(chars.len());
    let room = w.saturating_sub(2).max(1);
    let from = cursor.saturating_sub(room.saturating_sub(1));
    let to = (from + room).min(chars.len());
    let before: String = chars[from..cursor].iter().collect();
    let mut line = vec![styled(t, Role::Text, before)];
    if cursor < chars.len() {
        line.push(styled(t, Role::Selection, chars[cursor].to_string()));
        line.push(styled(
            t,
            Role::Text,
            chars[cursor + 1..to.max(cursor + 1)]
                .iter()
                .collect::<String>(),
        ));
    } else {
        line.push(styled(t, Role::Accent, "▏"));
    }
    let mut keys = vec![
        styled(t, Role::Key, label(Action::ConfirmYes)),
        styled(t, Role::Dim, if record { " record   " } else { " save   " }),
        styled(t, Role::Key, label(Action::ConfirmNo)),
        styled(t, Role::Dim, " cancel"),
    ];
    if w >= 70 {
        keys.push(styled(t, Role::Dim, "   ←/→ Home/End ^U ^W edit"));
    }
    // With a task list the operator at the robot can answer from the pad.
    let pad_hint = |n: usize| {
        let s = if n == 1 { "" } else { "s" };
        let Some(h) = c.keymap.task_pick_hint() else {
            return String::new();
        };
        [
            format!(
                "or on the pad: {} picks one of the {n} listed task{s}",
                h.long
            ),
            format!("pad: {}, {n} listed task{s}", h.long),
            format!("pad: {} ({n})", h.short),
        ]
        .into_iter()
        .find(|h| h.chars().count() <= w)
        .unwrap_or_default()
    };
    let lines = vec![
        Line::from(line),
        match edit.refused {
            Some(why) => Line::from(styled(t, Role::Warn, why)),
            None if !c.tasks.is_empty() => {
                Line::from(styled(t, Role::Dim, pad_hint(c.tasks.len())))
            }
            None => Line::from(""),
        },
        Line::from(keys),
    ];
    frame.render_widget(Paragraph::new(lines), inner);
}

/// Keys of a [confirm] action that work while typing (characters are typed, not bound).
pub(super) fn edit_keys(c: &Console, a: Action) -> String {
    c.keymap
        .keys_for(Context::Confirm, &a)
        .iter()
        .filter(|k| !matches!(k.code, crossterm::event::KeyCode::Char(_)) || k.ctrl || k.alt)
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join("/")
}

/// The message history (`L`): every message the loop keeps (the last `MESSAGE_LOG_LEN`), repeats
/// collapsed, oldest at the top; `scroll` rows up from the newest.
pub(super) fn draw_message_history(
    frame: &mut Frame,
    area: Rect,
    c: &Console,
    snap: &ConsoleSnapshot,
    scroll: u16,
) {
    let t = &c.theme;
    let width = area.width.saturating_sub(4).min(120);
    let w = width.saturating_sub(2) as usize;
    let entries = collapse_repeats(&snap.messages);
    let mut lines: Vec<Line> = Vec::new();
    for (at, m, repeats) in entries.iter().rev() {
        lines.extend(message_rows(t, *at, m, *repeats, w));
    }
    if lines.is_empty() {
        lines.push(Line::from(styled(t, Role::Dim, "no messages yet")));
    }
    // As tall as the history, at most the screen.
    let height = (lines.len() as u16 + 2).clamp(5, area.height.saturating_sub(2).max(3));
    let r = centered(area, width, height);
    frame.render_widget(Clear, r);
    let count = entries.len();
    let block = panel(
        t,
        Line::from(title(
            t,
            &format!("Messages: {count} (newest last, repeats collapsed)"),
        )),
        true,
    );
    let inner = block.inner(r);
    let h = inner.height;
    let max_up = (lines.len() as u16).saturating_sub(h);
    c.scroll_max.set(max_up);
    let up = scroll.min(max_up);
    let top = max_up - up;
    let keys = |a: Action| keys_of(c, Context::Record, &[a]).unwrap_or_default();
    let hint = match (top > 0, up > 0) {
        (true, true) => format!(
            " {} older · {} newer ",
            keys(Action::Up),
            keys(Action::Down)
        ),
        (true, false) => format!(" {} older ", keys(Action::Up)),
        (false, true) => format!(" {} newer ", keys(Action::Down)),
        (false, false) => String::new(),
    };
    let block = block.title_bottom(Line::from(styled(t, Role::Dim, hint)));
    frame.render_widget(block, r);
    frame.render_widget(Paragraph::new(lines).scroll((top, 0)), inner);
}

pub(super) fn draw_notice(frame: &mut Frame, area: Rect, c: &Console) {
    let t = &c.theme;
    let w = area.width.saturating_sub(4).min(100);
    let inner_w = w.saturating_sub(2) as usize;
    let mut lines: Vec<Line> = Vec::new();
    for n in &c.notices {
        for l in n.lines() {
            for row in wrap_rows(l, inner_w, 4) {
                lines.push(Line::from(styled(t, Role::Halt, row)));
            }
        }
        lines.push(Line::from(""));
    }
    let close = keys_of(c, Context::Confirm, &[Action::ConfirmYes]).unwrap_or_default();
    lines.push(Line::from(vec![
        styled(t, Role::Key, close),
        styled(
            t,
            Role::Dim,
            " close (the problem stays listed under Messages)",
        ),
    ]));
    let h = (lines.len() as u16 + 2).min(area.height);
    let r = centered(area, w, h);
    frame.render_widget(Clear, r);
    let block = panel(
        t,
        Line::from(title(t, "Config problem: running on the defaults")),
        true,
    );
    let inner = block.inner(r);
    frame.render_widget(block, r);
    frame.render_widget(Paragraph::new(lines), inner);
}

/// The calibration sweep (human-fixed mapping): what to do, the live fit against its gates, the keys.
pub(super) fn draw_sweep(frame: &mut Frame, area: Rect, c: &Console, sw: &SweepStatus) {
    let t = &c.theme;
    let r = centered(area, 64, 9);
    frame.render_widget(Clear, r);
    let name = format!("Calibrating the {} arm", sw.side.name());
    let block = panel(t, Line::from(title(t, &name)), true);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let g = &c.sphere_gates;
    let dim = |s: String| styled(t, Role::Dim, s);
    let gate = |ok: bool, text: String| styled(t, if ok { Role::Ok } else { Role::Warn }, text);
    let mut lines = vec![
        Line::from(plain(
            "Straight arm: sweep up and down, then left and right.",
        )),
        Line::from(vec![
            dim("samples ".into()),
            gate(sw.samples >= g.min_samples, format!("{}", sw.samples)),
            dim(format!(" (at least {})", g.min_samples)),
        ]),
    ];
    if let (Some(rms), Some(radius), Some(pl)) = (sw.rms, sw.radius, sw.planarity) {
        {
            lines.push(Line::from(vec![
                dim("residual ".into()),
                gate(rms <= g.max_rms_m, format!("{:.1} mm", rms * 1e3)),
                dim(format!(" (≤ {:.0})", g.max_rms_m * 1e3)),
                dim("  radius ".into()),
                gate(
                    (g.radius_min_m..=g.radius_max_m).contains(&radius),
                    format!("{radius:.3} m"),
                ),
                dim(format!(" ({:.2}–{:.2})", g.radius_min_m, g.radius_max_m)),
            ]));
            lines.push(Line::from(vec![
                dim("second plane ".into()),
                gate(pl >= g.min_planarity, format!("{pl:.3}")),
                dim(format!(" (≥ {:.2})", g.min_planarity)),
            ]));
        }
    }
    if sw.rms.is_some() {
        lines.push(Line::from(styled(
            t,
            if sw.ok { Role::Ok } else { Role::Warn },
            if sw.ok {
                "every gate passes: accept to save it".to_string()
            } else {
                sw.reason.clone()
            },
        )));
    }
    let keys = |a: CoreAction| {
        c.keymap
            .key_label(Context::Teleop, &Action::Core(a))
            .unwrap_or_else(|| "(unbound)".into())
    };
    lines.push(Line::from(vec![
        styled(t, Role::Accent, keys(CoreAction::CalibrateAccept)),
        dim(" accept   ".into()),
        styled(t, Role::Accent, keys(CoreAction::CalibrateCancel)),
        dim(" cancel".into()),
    ]));
    frame.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), inner);
}

pub(super) fn draw_stencil_calib(
    frame: &mut Frame,
    area: Rect,
    c: &Console,
    sc: &StencilCalibStatus,
) {
    let t = &c.theme;
    let r = centered(area, 64, 8);
    frame.render_widget(Clear, r);
    let step = sc.step.min(STENCIL_POINTS.len() - 1);
    let name = format!("Stencil calibration: point {} of 7", step + 1);
    let block = panel(t, Line::from(title(t, &name)), true);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let dim = |s: String| styled(t, Role::Dim, s);
    let what = if step >= 5 {
        "Put the foot on".to_string()
    } else {
        "Touch the board at".to_string()
    };
    let mut lines = vec![Line::from(vec![
        plain(format!("{what} ")),
        styled(t, Role::Accent, STENCIL_POINTS[step]),
    ])];
    lines.push(match sc.at {
        Some(p) => Line::from(vec![
            dim("sensor at ".into()),
            styled(
                t,
                Role::Text,
                format!("x {:+.3} y {:+.3} z {:+.3} m", p[0], p[1], p[2]),
            ),
        ]),
        None => Line::from(styled(
            t,
            Role::Halt,
            "the sensor for this point is not healthy",
        )),
    });
    if let Some(note) = &sc.note {
        lines.push(Line::from(styled(
            t,
            Role::Warn,
            format!("refused: {note}"),
        )));
    }
    let keys = |a: CoreAction| {
        c.keymap
            .key_label(Context::Teleop, &Action::Core(a))
            .unwrap_or_else(|| "(unbound)".into())
    };
    lines.push(Line::from(vec![
        styled(t, Role::Accent, keys(CoreAction::CalibrateAccept)),
        dim(" or Triangle take the point   ".into()),
        styled(t, Role::Accent, keys(CoreAction::CalibrateCancel)),
        dim(" cancel".into()),
    ]));
    frame.render_widget(Paragraph::new(lines).wrap(Wrap { trim: true }), inner);
}

/// The reset phase between takes (`[recording]`): the seconds left, large enough to read from the
/// robot, over the arm panels; teleop stays live underneath (nothing is recorded).
pub(super) fn draw_countdown(
    frame: &mut Frame,
    area: Rect,
    c: &Console,
    rs: &crate::teleop::rhythm::RhythmStatus,
) {
    use tui_big_text::{BigText, PixelSize};
    let t = &c.theme;
    let r = centered(area, 46.min(area.width), 9.min(area.height));
    frame.render_widget(Clear, r);
    let name = if rs.paused {
        "Reset: paused"
    } else {
        "Reset the scene"
    };
    let block = panel(t, Line::from(title(t, name)), true);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let [big, info] = Layout::vertical([Constraint::Length(4), Constraint::Min(1)]).areas(inner);
    let secs = rs.left_s.unwrap_or(0.0).ceil() as u64;
    let text = BigText::builder()
        .pixel_size(PixelSize::Quadrant)
        .style(t.style(if rs.paused { Role::Dim } else { Role::Warn }))
        .lines(vec![Line::from(format!("{secs} s"))])
        .centered()
        .build();
    frame.render_widget(text, big);
    let key = |a: CoreAction| {
        c.keymap
            .key_label(Context::Record, &Action::Core(a))
            .unwrap_or_else(|| "(unbound)".into())
    };
    let dim = |s: String| styled(t, Role::Dim, s);
    let lines = vec![
        Line::from(dim(if rs.paused {
            "no take starts until the session is resumed".into()
        } else {
            "the next take starts on its own".into()
        })),
        Line::from(vec![
            styled(t, Role::Accent, key(CoreAction::ToggleRecording)),
            dim(" start now  ".into()),
            styled(t, Role::Accent, key(CoreAction::TogglePause)),
            dim(if rs.paused { " resume" } else { " pause" }.into()),
        ]),
    ];
    frame.render_widget(
        Paragraph::new(lines)
            .alignment(ratatui::layout::Alignment::Center)
            .wrap(Wrap { trim: true }),
        info,
    );
}
