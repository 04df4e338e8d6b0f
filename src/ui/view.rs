//! Drawing the console from a `ConsoleSnapshot` and the `Console` state. Pure rendering: the same
//! inputs give the same buffer (the snapshot tests rely on it). Everything the operator reads comes from
//! the snapshot; every key name comes from the keymap.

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
use crate::teleop::{ArmSelection, ArmStatus, Axis, Button, CoreAction, IkStatus, Level, Side};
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

const JOINT_NAMES: [&str; 6] = ["wst", "shl", "elb", "frl", "wra", "wrr"];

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
    draw_episodes(frame, eps, c, snap);
    draw_messages(frame, log, c, snap);
    draw_footer(frame, footer, c, snap);
    match &c.overlay {
        Overlay::None => {}
        Overlay::Help { scroll } => draw_help(frame, area, c, *scroll),
        Overlay::Confirm(what) => draw_confirm(frame, area, c, what.question()),
        Overlay::EditTask(text) => draw_edit_task(frame, area, c, text),
        Overlay::Notice => draw_notice(frame, area, c),
    }
}

fn fmt_dur(s: f64) -> String {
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
        if st.ps_held_s > 0.0 {
            spans.push(sep());
            spans.push(styled(
                t,
                Role::Halt,
                format!("exit in {:.1} s", (2.0 - st.ps_held_s).max(0.0)),
            ));
        }
        spans.push(sep());
        spans.push(styled(
            t,
            Role::Text,
            if compact < 2 { "arms " } else { "" },
        ));
        spans.push(styled(t, Role::Accent, st.selected.name().to_uppercase()));
        spans.push(sep());
        spans.push(styled(
            t,
            Role::Text,
            if compact < 2 { "speed " } else { "" },
        ));
        spans.push(styled(t, Role::Accent, format!("{:.0}%", st.speed * 100.0)));
        if recording {
            spans.push(sep());
            spans.push(styled(
                t,
                Role::Recording,
                format!(" ● REC {} ", fmt_dur(snap.recording.take_s)),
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

fn ik_role(ik: IkStatus) -> Role {
    match ik {
        IkStatus::Ok => Role::Ok,
        IkStatus::Hold | IkStatus::Homing => Role::Accent,
        IkStatus::Fail => Role::Warn,
        IkStatus::Fallback => Role::Halt,
    }
}

fn draw_arm(
    frame: &mut Frame,
    r: Rect,
    c: &Console,
    snap: &ConsoleSnapshot,
    side: Side,
    tall: bool,
) {
    let t = &c.theme;
    let a: &ArmStatus = &snap.status.arms[side.index()];
    let name = format!("{} arm", side.upper());
    let mut title_spans = vec![title(t, &name)];
    if a.selected {
        title_spans.push(styled(t, Role::Selection, " SELECTED "));
    } else {
        title_spans.push(styled(t, Role::Dim, " not selected "));
    }
    let block = panel(t, Line::from(title_spans), a.selected);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let w = inner.width as usize;
    let dim = |s: &str| styled(t, Role::Dim, s.to_string());
    let num = |v: f64| styled(t, Role::Text, format!("{v:+.3}"));
    let mut lines: Vec<Line> = Vec::new();
    let ee = a.ee_meas.unwrap_or(a.ee_cmd);
    lines.push(Line::from(vec![
        dim(if a.ee_meas.is_some() {
            "EE   "
        } else {
            "cmd  "
        }),
        dim("x "),
        num(ee[0]),
        dim(" y "),
        num(ee[1]),
        dim(" z "),
        num(ee[2]),
        dim(" m"),
    ]));
    if tall {
        lines.push(Line::from(vec![
            dim("tgt  x "),
            num(a.target[0]),
            dim(" y "),
            num(a.target[1]),
            dim(" z "),
            num(a.target[2]),
            dim(" m"),
        ]));
    }
    let rpy = a.target_rpy;
    lines.push(Line::from(vec![
        dim("rpy  r "),
        styled(t, Role::Text, format!("{:+.2}", rpy[0])),
        dim(" p "),
        styled(t, Role::Text, format!("{:+.2}", rpy[1])),
        dim(" y "),
        styled(t, Role::Text, format!("{:+.2}", rpy[2])),
        dim(" rad"),
    ]));
    let mut ik = vec![
        dim("IK "),
        styled(t, ik_role(a.ik), a.ik.name().to_uppercase()),
        dim(" fails "),
        styled(
            t,
            if a.consecutive_fails > 0 {
                Role::Warn
            } else {
                Role::Text
            },
            a.consecutive_fails.to_string(),
        ),
        dim(" cond "),
        styled(
            t,
            if a.condition > CONDITION_WARN || !a.condition.is_finite() {
                Role::Warn
            } else {
                Role::Text
            },
            if a.condition.is_finite() {
                format!("{:.0}", a.condition)
            } else {
                "inf".into()
            },
        ),
    ];
    if a.fallback_active && a.ik != IkStatus::Fallback {
        ik.push(styled(t, Role::Halt, " FALLBACK"));
    }
    if a.at_wall {
        ik.push(styled(t, Role::Halt, " AT WALL"));
    }
    lines.push(Line::from(ik));
    if tall {
        lines.push(Line::from(vec![
            dim("     iters "),
            styled(t, Role::Text, a.ik_iterations.to_string()),
            dim(" manip "),
            styled(t, Role::Text, format!("{:.4}", a.manipulability)),
            dim(" track err "),
            match a.ee_meas {
                Some(m) => {
                    let e = ((m[0] - a.ee_cmd[0]).powi(2)
                        + (m[1] - a.ee_cmd[1]).powi(2)
                        + (m[2] - a.ee_cmd[2]).powi(2))
                    .sqrt();
                    styled(t, Role::Text, format!("{:.1} mm", e * 1e3))
                }
                None => dim("n/a"),
            },
        ]));
    }
    // Workspace margins: distance to the nearer wall per axis, scaled to half the box along that axis.
    let ws = &c.workspace;
    let half = [
        (ws.x_max - ws.x_min) / 2.0,
        (ws.y_max - ws.y_min) / 2.0,
        ((ws.z_max - ws.z_floor(a.target[0])) / 2.0).max(1e-3),
    ];
    let bar_w = w.saturating_sub(7 + 8).clamp(4, 40);
    if tall {
        lines.push(Line::from(dim(
            "workspace margin (distance to the nearer wall)",
        )));
    }
    for (i, ax) in ["x", "y", "z"].iter().enumerate() {
        let m = a.workspace_margin[i];
        let role = margin_role(m, MARGIN_WARN_M, MARGIN_HALT_M);
        let mut s = vec![dim(&format!("wall {ax} "))];
        s.extend(bar(t, m / half[i], bar_w, gauge_role(role)));
        s.push(styled(t, role, format!(" {:>5.3}m", m.max(0.0))));
        lines.push(Line::from(s));
    }
    // Joint margins in degrees to the buffered limit, three per line.
    if tall {
        lines.push(Line::from(dim("joint margin (to the buffered limit)")));
    }
    for chunk in [0..3, 3..6] {
        let mut s = Vec::new();
        for j in chunk {
            let m = a.joint_margin[j];
            let role = margin_role(m, JOINT_WARN_RAD, JOINT_HALT_RAD);
            if !s.is_empty() {
                s.push(plain(" "));
            }
            s.push(dim(&format!("{} ", JOINT_NAMES[j])));
            if tall {
                s.extend(bar(t, m / c.joint_half_range[j], 3, gauge_role(role)));
                s.push(plain(" "));
            }
            s.push(styled(
                t,
                role,
                format!("{:>4.0}°", m.max(0.0).to_degrees()),
            ));
        }
        lines.push(Line::from(s));
    }
    let (closed, open) = (c.gripper.closed, c.gripper.open);
    let g = ((a.gripper - closed) / (open - closed)).clamp(0.0, 1.0);
    let mut s = vec![dim("grip   ")];
    s.extend(bar(
        t,
        g,
        w.saturating_sub(7 + 10).clamp(4, 40),
        Role::Gauge,
    ));
    s.push(styled(t, Role::Text, format!(" {:>3.0}% open", g * 100.0)));
    lines.push(Line::from(s));
    frame.render_widget(Paragraph::new(lines), inner);
}

fn draw_base(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
    let t = &c.theme;
    let b = &snap.status.base;
    let block = panel(t, Line::from(title(t, "Base")), b.deadman);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let dim = |s: &str| styled(t, Role::Dim, s.to_string());
    let mut lines = vec![
        Line::from(vec![
            dim("v "),
            styled(t, Role::Text, format!("{:+.3}", b.v)),
            dim(" m/s"),
        ]),
        Line::from(vec![
            dim("w "),
            styled(t, Role::Text, format!("{:+.3}", b.w)),
            dim(" rad/s"),
        ]),
    ];
    lines.push(if b.deadman {
        Line::from(vec![
            dim("deadman "),
            styled(t, Role::Warn, "HELD: base live"),
        ])
    } else {
        Line::from(vec![dim("deadman "), styled(t, Role::Ok, "released")])
    });
    lines.push(Line::from(dim(&format!(
        "limit {:.2} m/s {:.2} rad/s",
        c.base_max[0] * snap.status.speed,
        c.base_max[1] * snap.status.speed
    ))));
    frame.render_widget(Paragraph::new(lines), inner);
}

fn draw_recording(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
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
    } else if rec.dataset.is_some() {
        let key = c
            .keymap
            .key_label(Context::Record, &Action::Core(CoreAction::ToggleRecording));
        lines.push(Line::from(match key {
            Some(k) => vec![dim("idle · "), styled(t, Role::Key, k), dim(" records")],
            None => vec![dim("idle")],
        }));
    } else {
        lines.push(Line::from(vec![dim("off: no --dataset given")]));
    }
    let w = inner.width as usize;
    let task = if rec.task.is_empty() {
        "(no task)".to_string()
    } else {
        rec.task.clone()
    };
    lines.push(Line::from(vec![
        dim("task "),
        styled(t, Role::Text, ellipsize(&task, w.saturating_sub(5))),
    ]));
    if let Some(e) = &rec.error {
        lines.push(Line::from(styled(t, Role::Halt, ellipsize(e, w))));
    } else {
        let n = rec.episodes.len();
        let mut s = vec![dim(&format!(
            "{n} episode{}",
            if n == 1 { "" } else { "s" }
        ))];
        if rec.encode_lag_frames > 0 {
            s.push(styled(
                t,
                Role::Warn,
                format!(" · lag {} fr", rec.encode_lag_frames),
            ));
        }
        lines.push(Line::from(s));
    }
    if let Some(d) = &rec.dataset {
        lines.push(Line::from(dim(&ellipsize(&format!("into {d}"), w))));
    }
    frame.render_widget(Paragraph::new(lines), inner);
}

fn draw_devices(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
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
        lines.push(Line::from(vec![
            styled(t, Role::Text, format!("{} ", h.name)),
            styled(t, role, age),
        ]));
    }
    frame.render_widget(Paragraph::new(lines), inner);
}

fn draw_episodes(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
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

fn draw_messages(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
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
    for (at, m) in snap.messages.iter().rev() {
        let (role, mark) = match m.level {
            Level::Info => (Role::Text, " "),
            Level::Warn => (Role::Warn, "!"),
            Level::Error => (Role::Halt, "✖"),
        };
        let stamp = format!("{at:>6.1}s {mark} ");
        let body = wrap_rows(&m.text, w.saturating_sub(stamp.chars().count()), 0);
        if rows.len() + body.len() > room {
            break;
        }
        let mut msg_rows: Vec<Line> = body
            .into_iter()
            .enumerate()
            .map(|(i, b)| {
                let head = if i == 0 {
                    stamp.clone()
                } else {
                    " ".repeat(stamp.chars().count())
                };
                Line::from(vec![styled(t, Role::Dim, head), styled(t, role, b)])
            })
            .collect();
        msg_rows.append(&mut rows);
        rows = msg_rows;
    }
    lines.extend(rows);
    if lines.is_empty() {
        lines.push(Line::from(styled(t, Role::Dim, "no messages")));
    }
    frame.render_widget(Paragraph::new(lines), inner);
}

/// Keys (first of each action) for a group of actions, e.g. "w/s/a/d".
fn keys_of(c: &Console, ctx: Context, actions: &[Action]) -> Option<String> {
    let ks: Vec<String> = actions
        .iter()
        .filter_map(|a| c.keymap.key_label(ctx, a))
        .collect();
    (!ks.is_empty()).then(|| ks.join("/"))
}

fn axis(axis: Axis, value: f64, with: Option<Button>) -> Action {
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

/// One help entry: the keys bound to the same action and description, e.g. "+ =  speed +10%".
fn help_entries(bindings: &[Binding]) -> Vec<(String, String)> {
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

fn draw_help(frame: &mut Frame, area: Rect, c: &Console, scroll: u16) {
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

fn draw_confirm(frame: &mut Frame, area: Rect, c: &Console, question: &str) {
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

fn draw_edit_task(frame: &mut Frame, area: Rect, c: &Console, text: &str) {
    let t = &c.theme;
    let r = centered(area, area.width.saturating_sub(6).min(90), 6);
    frame.render_widget(Clear, r);
    let block = panel(t, Line::from(title(t, "Task of the next episodes")), true);
    let inner = block.inner(r);
    frame.render_widget(block, r);
    let label = |a: Action| edit_keys(c, a);
    let w = inner.width as usize;
    let shown: String = {
        let n = text.chars().count();
        text.chars()
            .skip(n.saturating_sub(w.saturating_sub(2)))
            .collect()
    };
    let lines = vec![
        Line::from(vec![
            styled(t, Role::Text, shown),
            styled(t, Role::Accent, "▏"),
        ]),
        Line::from(""),
        Line::from(vec![
            styled(t, Role::Key, label(Action::ConfirmYes)),
            styled(t, Role::Dim, " save   "),
            styled(t, Role::Key, label(Action::ConfirmNo)),
            styled(t, Role::Dim, " cancel"),
        ]),
    ];
    frame.render_widget(Paragraph::new(lines), inner);
}

/// Keys of a [confirm] action that work while typing (characters are typed, not bound).
fn edit_keys(c: &Console, a: Action) -> String {
    c.keymap
        .keys_for(Context::Confirm, &a)
        .iter()
        .filter(|k| !matches!(k.code, crossterm::event::KeyCode::Char(_)) || k.ctrl || k.alt)
        .map(|k| k.to_string())
        .collect::<Vec<_>>()
        .join("/")
}

fn draw_notice(frame: &mut Frame, area: Rect, c: &Console) {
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
