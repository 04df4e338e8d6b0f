//! The console's side panels: recording, devices, the episode list and the message log.
//! Pure rendering from the snapshot (see `view`).

use super::*;

/// Free space below this shows as a warning (about 10 min of three 640x480 cameras).
const LOW_DISK_BYTES: u64 = 2_000_000_000;

/// "41.2 GB", "812 MB".
fn fmt_bytes(b: u64) -> String {
    let b = b as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else {
        format!("{:.0} MB", b / 1e6)
    }
}

pub(super) fn draw_recording(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
    let t = &c.theme;
    let rec = &snap.recording;
    let active = is_recording(snap);
    let block = panel(t, Line::from(title(t, "Recording")), active);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let dim = |s: &str| styled(t, Role::Dim, s.to_string());
    let mut lines = Vec::new();
    if active {
        lines.push(Line::from(vec![
            styled(t, Role::Recording, " ● REC "),
            styled(
                t,
                Role::Text,
                format!(" {}  {} fr", fmt_dur(rec.take_s), rec.take_frames),
            ),
        ]));
    } else if let Some(l) = snap
        .status
        .label
        .and_then(|l| l.open())
        .filter(|_| rec.dataset.is_some())
    {
        lines.push(label_line(c, l, inner.width as usize));
    } else if rec.dataset.is_some() {
        let key = c
            .keymap
            .key_label(Context::Record, &Action::Core(CoreAction::ToggleRecording));
        lines.push(Line::from(match key {
            Some(k) => vec![dim("idle · "), styled(t, Role::Key, k), dim(" records")],
            None => vec![dim("idle")],
        }));
    } else {
        lines.push(Line::from(vec![dim(if snap.status.replay.is_some() {
            "off: a replay records nothing"
        } else {
            "off: no --dataset given"
        })]));
    }
    let w = inner.width as usize;
    let task = if rec.task.is_empty() {
        "(no task)".to_string()
    } else {
        rec.task.clone()
    };
    // With a task list: the task's number in it ("task 2/3"), or how to choose one from the pad.
    let head = match snap.status.task.as_ref().filter(|s| s.of > 0) {
        Some(s) => match s.index.filter(|_| s.text == rec.task) {
            Some(i) => format!("task {}/{} ", i + 1, s.of),
            None => "task ".to_string(),
        },
        None => "task ".to_string(),
    };
    let listed = snap.status.task.as_ref().is_some_and(|s| s.of > 0);
    let mut spans = vec![
        dim(&head),
        styled(
            t,
            Role::Text,
            ellipsize(&task, w.saturating_sub(head.chars().count())),
        ),
    ];
    if listed && rec.task.is_empty() && !active {
        spans = vec![dim("task "), styled(t, Role::Warn, "none")];
        let hint = c.keymap.task_pick_hint().and_then(|h| {
            [format!(" · {} list", h.long), format!(" · {}", h.short)]
                .into_iter()
                .find(|h| line_width(&spans) + h.chars().count() <= w)
        });
        if let Some(h) = hint {
            spans.push(dim(&h));
        }
    }
    lines.push(Line::from(spans));
    if let Some(e) = &rec.error {
        lines.push(Line::from(styled(t, Role::Halt, ellipsize(e, w))));
    } else {
        let n = rec.episodes.len();
        // The folder's own name (the unique part of a long path) fits the narrow panel.
        let folder = rec.dataset.as_deref().map(|d| {
            std::path::Path::new(d.trim_end_matches('/'))
                .file_name()
                .map_or(d.to_string(), |f| f.to_string_lossy().into_owned())
        });
        let mut s = vec![dim(&format!(
            "{n} episode{}{}",
            if n == 1 { "" } else { "s" },
            folder.map_or(String::new(), |f| format!(" in {f}"))
        ))];
        if let Some(free) = rec.free_bytes {
            s.push(styled(
                t,
                if free < LOW_DISK_BYTES {
                    Role::Warn
                } else {
                    Role::Dim
                },
                format!(" · {} free", fmt_bytes(free)),
            ));
        }
        if rec.encode_lag_frames > 0 {
            s.push(styled(
                t,
                Role::Warn,
                format!(" · lag {} fr", rec.encode_lag_frames),
            ));
        }
        if line_width(&s) > w {
            // Narrow: the count, the free space and the backlog matter more than the folder's name.
            s[0] = dim(&format!("{n} episode{}", if n == 1 { "" } else { "s" }));
        }
        lines.push(Line::from(s));
    }
    if let Some(d) = &rec.dataset {
        lines.push(Line::from(dim(&ellipsize(&format!("into {d}"), w))));
    }
    frame.render_widget(Paragraph::new(lines), inner);
}

/// The take just saved waits for its verdict: the episode, the keys (from the keymap), the time left,
/// the verdict so far. Narrower variants drop words, never the keys.
fn label_line(
    c: &Console,
    (episode, left_s, verdict): (u64, f64, Option<TakeVerdict>),
    w: usize,
) -> Line<'static> {
    let t = &c.theme;
    let key = |v: TakeVerdict| {
        c.keymap
            .key_label(Context::Record, &Action::Core(CoreAction::LabelTake(v)))
    };
    let left = format!(" {:.0} s", left_s.ceil());
    let head = match verdict {
        Some(v) => styled(
            t,
            if v == TakeVerdict::Success {
                Role::Ok
            } else {
                Role::Warn
            },
            format!("ep {episode}: {}", v.name()),
        ),
        None => styled(t, Role::Accent, format!("label ep {episode}")),
    };
    let words = [
        (TakeVerdict::Success, "success", "ok"),
        (TakeVerdict::Failure, "failure", "fail"),
        (TakeVerdict::Delete, "delete", "del"),
    ];
    for variant in 0..3 {
        let mut spans = vec![head.clone()];
        if variant == 2 {
            // Only the keys: "G/F/D".
            let ks: Vec<String> = words.iter().filter_map(|(v, _, _)| key(*v)).collect();
            spans.push(styled(t, Role::Dim, " "));
            spans.push(styled(t, Role::Key, ks.join("/")));
        } else {
            for (v, long, short) in words {
                if let Some(k) = key(v) {
                    spans.push(styled(t, Role::Dim, " "));
                    spans.push(styled(t, Role::Key, k));
                    spans.push(styled(
                        t,
                        Role::Dim,
                        format!(" {}", if variant == 0 { long } else { short }),
                    ));
                }
            }
        }
        spans.push(styled(t, Role::Dim, left.clone()));
        if line_width(&spans) <= w || variant == 2 {
            return Line::from(spans);
        }
    }
    Line::from(head)
}

pub(super) fn draw_devices(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
    let t = &c.theme;
    let block = panel(t, Line::from(title(t, "Devices")), false);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let mut lines = Vec::new();
    for d in &snap.devices {
        let (role, state) = match d.state {
            DeviceState::Connected => (Role::Ok, "active"),
            DeviceState::Idle => (Role::Text, "idle"),
            DeviceState::Lost => (Role::Halt, "LOST"),
            DeviceState::Absent => (Role::Dim, "absent"),
        };
        let mut spans = vec![
            styled(t, Role::Text, format!("{} ", d.name)),
            styled(t, role, state),
        ];
        let room = (inner.width as usize).saturating_sub(line_width(&spans) + 1);
        if !d.detail.is_empty() && room >= 6 {
            spans.push(styled(
                t,
                Role::Dim,
                format!(" {}", ellipsize(&d.detail, room)),
            ));
        }
        lines.push(Line::from(spans));
    }
    if snap.devices.is_empty() {
        lines.push(Line::from(styled(t, Role::Halt, "no input device")));
    }
    for h in &snap.health {
        let (role, age) = match h.age_s {
            None => (Role::Halt, "never".to_string()),
            Some(a) if a > 0.5 => (Role::Halt, format!("{a:.1} s old")),
            Some(_) => (Role::Ok, format!("{:.0} Hz", h.rate_hz)),
        };
        let mut spans = vec![
            styled(t, Role::Text, format!("{} ", h.name)),
            styled(t, role, age),
        ];
        if h.rejected > 0 {
            spans.push(styled(t, Role::Halt, format!(" {} rejected", h.rejected)));
        }
        lines.push(Line::from(spans));
    }
    frame.render_widget(Paragraph::new(lines), inner);
}

pub(super) fn draw_episodes(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
    let t = &c.theme;
    let focused = c.focus == Focus::Episodes;
    let eps = &snap.recording.episodes;
    let block = panel(
        t,
        Line::from(vec![
            title(t, "Episodes"),
            styled(t, Role::Dim, format!("{} ", eps.len())),
        ]),
        focused,
    );
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let mut lines = Vec::new();
    if eps.is_empty() {
        let key = c
            .keymap
            .key_label(Context::Record, &Action::Core(CoreAction::ToggleRecording));
        let text = if snap.recording.dataset.is_none() {
            "none: recording is off (start with --dataset DIR)".to_string()
        } else {
            match key {
                Some(k) => format!("none yet: {k} starts a take"),
                None => "none yet".to_string(),
            }
        };
        for row in wrap_rows(&text, inner.width as usize, 0) {
            lines.push(Line::from(styled(t, Role::Dim, row)));
        }
    } else {
        lines.push(Line::from(styled(
            t,
            Role::Header,
            format!(
                "{:>4} {:>6} {:>7} {:<8} task",
                "#", "frames", "dur", "label"
            ),
        )));
        let rows = (inner.height as usize).saturating_sub(1).max(1);
        let cursor = c.episode_cursor.min(eps.len() - 1);
        // Keep the cursor visible; otherwise show the newest episodes.
        let start = if focused {
            cursor.saturating_sub(rows - 1)
        } else {
            eps.len().saturating_sub(rows)
        };
        for (i, e) in eps.iter().enumerate().skip(start).take(rows) {
            let mut text = format!(
                "{:>4} {:>6} {:>6.1}s {:<8} {}",
                e.index, e.length, e.duration_s, e.label, e.task
            );
            if !e.flags.is_empty() {
                let flags: Vec<String> = e.flags.iter().map(ToString::to_string).collect();
                text.push_str(&format!(" [{}]", flags.join(", ")));
            }
            let text = ellipsize(&text, inner.width as usize);
            let role = if focused && i == cursor {
                Role::Selection
            } else if !e.flags.is_empty() {
                Role::Warn
            } else {
                Role::Text
            };
            lines.push(Line::from(styled(t, role, text)));
        }
    }
    frame.render_widget(Paragraph::new(lines), inner);
}

pub(super) fn draw_messages(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
    let t = &c.theme;
    let block = panel(t, Line::from(title(t, "Messages")), false);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let w = inner.width as usize;
    let h = inner.height as usize;
    // Config notices stay pinned on top (at most half the panel); then the newest messages that fit.
    let mut lines: Vec<Line> = Vec::new();
    for n in &c.notices {
        for l in n.lines() {
            for row in wrap_rows(l, w, 4) {
                lines.push(Line::from(styled(t, Role::Halt, row)));
            }
        }
    }
    let notice_room = if c.notices.is_empty() {
        0
    } else {
        (h / 2).max(2)
    };
    lines.truncate(notice_room.min(h));
    let room = h - lines.len();
    let mut rows: Vec<Line> = Vec::new();
    for (at, m, repeats) in collapse_repeats(&snap.messages) {
        let mut msg_rows = message_rows(t, at, m, repeats, w);
        if rows.len() + msg_rows.len() > room {
            break;
        }
        msg_rows.append(&mut rows);
        rows = msg_rows;
    }
    lines.extend(rows);
    if lines.is_empty() {
        lines.push(Line::from(styled(t, Role::Dim, "no messages")));
    }
    frame.render_widget(Paragraph::new(lines), inner);
}

/// One message as rows of width `w`: its time and level mark, its text wrapped under it, `×N` for a run
/// of repeats.
pub(super) fn message_rows(
    t: &crate::ui::Theme,
    at: f64,
    m: &crate::teleop::Message,
    repeats: usize,
    w: usize,
) -> Vec<Line<'static>> {
    let (role, mark) = match m.level {
        Level::Info => (Role::Text, " "),
        Level::Warn => (Role::Warn, "!"),
        Level::Error => (Role::Halt, "✖"),
    };
    let stamp = format!("{at:>6.1}s {mark} ");
    let text = if repeats > 1 {
        format!("{} ×{repeats}", m.text)
    } else {
        m.text.clone()
    };
    let pad = stamp.chars().count();
    wrap_rows(&text, w.saturating_sub(pad), 0)
        .into_iter()
        .enumerate()
        .map(|(i, b)| {
            let head = if i == 0 {
                stamp.clone()
            } else {
                " ".repeat(pad)
            };
            Line::from(vec![styled(t, Role::Dim, head), styled(t, role, b)])
        })
        .collect()
}

/// The messages newest first, a run of the same message (text and level) as one entry: the time of
/// its newest repeat and how many there were ("Input lost ×12").
pub(super) fn collapse_repeats(
    messages: &[(f64, crate::teleop::Message)],
) -> Vec<(f64, &crate::teleop::Message, usize)> {
    let mut out: Vec<(f64, &crate::teleop::Message, usize)> = Vec::new();
    for (at, m) in messages.iter().rev() {
        match out.last_mut() {
            Some((_, last, n)) if last.text == m.text && last.level == m.level => *n += 1,
            _ => out.push((*at, m, 1)),
        }
    }
    out
}
