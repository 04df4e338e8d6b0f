//! Drawing `untether review` from a [`ReviewApp`]: the episode table, the detail view (timeline,
//! camera; its plot panel is `plot.rs`), overlays (help from the keymap, problems, prompts, confirm, progress).
//! Styles come from theme roles only; key names come from the keymap only.

use super::app::{Mark, Mode, ReviewApp, Selection, SortKey, View};
use crate::dataset::check::Severity;
use crate::keymap::action::{Action, ReviewAction};
use crate::keymap::Context;
use crate::ui::widgets::{self, centered};
use crate::ui::Role;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::Style;
use ratatui::text::{Line, Span};
use ratatui::widgets::{
    Block, Borders, Cell, Clear, Gauge, Paragraph, Row, Table, TableState, Wrap,
};
use ratatui::Frame;
use ratatui_image::picker::{Picker, ProtocolType};
use ratatui_image::protocol::Protocol;
use ratatui_image::FontSize;
use ratatui_image::{Image, Resize};
use std::collections::HashMap;

/// The terminal-graphics side of the camera panels (kept by the runner between draws).
pub struct Images {
    pub picker: Picker,
    /// Per camera key: the frame (episode, frame number) encoded for the terminal, for this area.
    cached: HashMap<String, ((u64, usize), Rect, Protocol)>,
    /// What the last draw showed: each shown camera's key and the most pixels its panel can show.
    /// The runner hands these to the decoders, so that frames are decoded at the size drawn.
    pub panels: Vec<(String, (u32, u32))>,
}

impl Images {
    pub fn new(picker: Picker) -> Images {
        // Half blocks are 1x2 pixels a cell: frames are decoded at that size and drawn without a
        // resize (the half-block picker's nominal 10x20 font would scale each frame up and down).
        let picker = if picker.protocol_type() == ProtocolType::Halfblocks {
            #[allow(deprecated)]
            let mut p = Picker::from_fontsize(FontSize::new(1, 2));
            p.set_protocol_type(ProtocolType::Halfblocks);
            p
        } else {
            picker
        };
        Images {
            picker,
            cached: HashMap::new(),
            panels: Vec::new(),
        }
    }
    /// Half blocks: works in every terminal (and in tests).
    pub fn halfblocks() -> Images {
        Images::new(Picker::halfblocks())
    }
    /// Pixels per cell of the terminal's graphics.
    fn cell_px(&self) -> (u32, u32) {
        let f = self.picker.font_size();
        (u32::from(f.width.max(1)), u32::from(f.height.max(1)))
    }
    /// The graphics protocol in use, for the panel title.
    pub fn protocol_name(&self) -> &'static str {
        match self.picker.protocol_type() {
            ProtocolType::Halfblocks => "half-blocks",
            ProtocolType::Sixel => "sixel",
            ProtocolType::Kitty => "kitty",
            ProtocolType::Iterm2 => "iTerm2",
        }
    }
}

fn key_of(app: &ReviewApp, a: Action) -> String {
    app.keymap
        .key_label(Context::Review, &a)
        .unwrap_or_else(|| "?".into())
}

/// The footer hints of the bound actions in `list` (unbound ones are left out), fitted to `width`:
/// the later ones are dropped whole.
fn hints_within(app: &ReviewApp, list: &[(Action, &str)], width: usize) -> Line<'static> {
    let joined: Vec<(&[Action], &str)> = list
        .iter()
        .map(|(a, label)| (std::slice::from_ref(a), *label))
        .collect();
    hints_joined(app, &joined, width)
}

/// `hints_within` where one hint may name several actions (`+/- zoom`): their keys joined by `/`.
fn hints_joined(app: &ReviewApp, list: &[(&[Action], &str)], width: usize) -> Line<'static> {
    let pairs: Vec<(String, String)> = list
        .iter()
        .filter_map(|(actions, label)| {
            let keys: Vec<String> = actions
                .iter()
                .filter_map(|a| app.keymap.key_label(Context::Review, a))
                .collect();
            (!keys.is_empty()).then(|| (keys.join("/"), label.to_string()))
        })
        .collect();
    widgets::hints(&app.theme, &pairs, width)
}

/// Whether the help overlay of `view` lists `a`: the keys of the other view only are left out, so
/// that each view's keys fit 80x24.
fn shown_in(view: View, a: &Action) -> bool {
    use ReviewAction as R;
    let detail_only = matches!(
        a,
        Action::PlayPause
            | Action::StepForward
            | Action::StepBack
            | Action::NextCamera
            | Action::Review(
                R::NextFeature
                    | R::PrevFeature
                    | R::NextDim
                    | R::PrevDim
                    | R::AllDims
                    | R::JumpForward
                    | R::JumpBack
                    | R::TrimStart
                    | R::TrimEnd
                    | R::CameraGrid
                    | R::CameraFull
                    | R::Faster
                    | R::Slower
                    | R::Overlay
                    | R::YFit
                    | R::ZoomIn
                    | R::ZoomOut
            )
    );
    let table_only = matches!(
        a,
        Action::Review(
            R::Open
                | R::Sort
                | R::SortPrev
                | R::Reverse
                | R::Filter
                | R::FlaggedOnly
                | R::SelectRange
                | R::SelectAll
                | R::Advance
        )
    );
    match view {
        View::Table => !detail_only,
        View::Detail => !table_only,
    }
}

/// The table's columns: header, the sort key it shows, width at 80 columns.
const COLUMNS: [(&str, SortKey, u16); 9] = [
    ("ep", SortKey::Index, 5),
    ("len", SortKey::Length, 5),
    ("dur s", SortKey::Duration, 6),
    ("decision", SortKey::Decision, 9),
    ("label", SortKey::Label, 7),
    ("flags", SortKey::Flags, 9),
    ("idle", SortKey::Idle, 5),
    ("jerk", SortKey::Jerk, 7),
    ("lag ms", SortKey::Lag, 7),
];
/// The columns added at 110 columns and more (the task is always shown last but one).
const WIDE_COLUMNS: [(&str, SortKey); 2] = [("grip", SortKey::Grip), ("drop", SortKey::Drop)];

pub fn render(f: &mut Frame, app: &ReviewApp, images: &mut Images) {
    let area = f.area();
    f.render_widget(Block::default().style(app.theme.style(Role::Text)), area);
    match app.view {
        View::Table => render_table(f, app, area),
        View::Detail => render_detail(f, app, area, images),
    }
    render_overlay(f, app, area);
}

fn header_line(app: &ReviewApp) -> Line<'static> {
    let th = &app.theme;
    let frames: u64 = app.episodes.iter().map(|e| e.length).sum();
    let mut spans = vec![
        Span::styled(format!(" {} ", app.title), th.style(Role::Title)),
        Span::styled(
            format!(
                " {} episodes · {} frames · {} fps · {} camera(s) ",
                app.episodes.len(),
                frames,
                app.fps,
                app.cameras.len()
            ),
            th.style(Role::Dim),
        ),
    ];
    match app.metrics_progress {
        Some(p) => spans.push(Span::styled(
            format!(" metrics {:>3.0}% ", p * 100.0),
            th.style(Role::Warn),
        )),
        None if app.metrics_error.is_some() => {
            spans.push(Span::styled(" metrics failed ", th.style(Role::Halt)))
        }
        None => {}
    }
    match &app.problems {
        None => spans.push(Span::styled(" checking… ", th.style(Role::Dim))),
        Some(_) if app.error_count() > 0 => spans.push(Span::styled(
            format!(" {} problem(s) ", app.error_count()),
            th.style(Role::Halt),
        )),
        Some(_) => spans.push(Span::styled(" check ok ", th.style(Role::Ok))),
    }
    // Broken user files (keymap, theme) and reader warnings: never only inside an overlay (UX S7).
    if !app.warnings.is_empty() {
        spans.push(Span::styled(
            format!(
                " ⚠ {} ({}) ",
                app.warnings.len(),
                key_of(app, Action::Review(ReviewAction::Problems))
            ),
            th.style(Role::Warn),
        ));
    }
    Line::from(spans)
}

fn fmt_opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map(f).unwrap_or_else(|| "·".into())
}

fn render_table(f: &mut Frame, app: &ReviewApp, area: Rect) {
    let th = &app.theme;
    let wide = area.width >= 110;
    let chunks = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(1),
            Constraint::Min(3),
            Constraint::Length(1),
            Constraint::Length(1),
        ])
        .split(area);
    f.render_widget(Paragraph::new(header_line(app)), chunks[0]);

    let mut cols: Vec<(&str, SortKey)> = COLUMNS.iter().map(|&(n, k, _)| (n, k)).collect();
    if wide {
        cols.extend(WIDE_COLUMNS);
        cols.extend([("task", SortKey::Task), ("note", SortKey::Note)]);
    } else {
        cols.push(("task", SortKey::Task));
    }
    // The sorted column carries the direction.
    let arrow = if app.descending { "▼" } else { "▲" };
    let head: Vec<Cell> = cols
        .iter()
        .map(|&(name, k)| {
            if k == app.sort {
                Cell::from(format!("{name}{arrow}")).style(th.style(Role::Accent))
            } else {
                Cell::from(name)
            }
        })
        .collect();
    let selected_range = match app.selection {
        Some(Selection::All) => Some((0, app.visible.len().saturating_sub(1))),
        Some(Selection::Range { anchor }) => {
            Some((anchor.min(app.selected), anchor.max(app.selected)))
        }
        None => None,
    };
    let rows: Vec<Row> = app
        .visible
        .iter()
        .enumerate()
        .map(|(pos, &r)| {
            let in_selection = selected_range.is_some_and(|(a, b)| (a..=b).contains(&pos));
            let e = &app.episodes[r];
            let m = app.metrics.get(r).and_then(|m| m.as_ref());
            let n = app.sidecar.get(e.episode_i64());
            let decision = n.and_then(|n| n.decision);
            let flags = m
                .map(|m| {
                    m.flags
                        .iter()
                        .map(|f| f.label())
                        .collect::<Vec<_>>()
                        .join(",")
                })
                .unwrap_or_default();
            let mut cells = vec![
                Cell::from(format!(
                    "{}{}",
                    if in_selection { "•" } else { "" },
                    e.episode_i64()
                )),
                Cell::from(e.length.to_string()),
                Cell::from(format!("{:.1}", e.duration_s(app.fps))),
                Cell::from(format!(
                    "{}{}",
                    decision.map(|d| d.label()).unwrap_or(""),
                    if n.is_some_and(|n| n.trim.is_some()) {
                        " ✂"
                    } else {
                        ""
                    }
                ))
                .style(match decision {
                    Some(crate::dataset::sidecar::Decision::Delete) => th.style(Role::Halt),
                    Some(crate::dataset::sidecar::Decision::NeedsReview) => th.style(Role::Warn),
                    Some(crate::dataset::sidecar::Decision::Keep) => th.style(Role::Ok),
                    None => th.style(Role::Dim),
                }),
                Cell::from(n.map(|n| n.label.clone()).unwrap_or_default()),
                Cell::from(flags).style(th.style(Role::Warn)),
                Cell::from(fmt_opt(m.and_then(|m| m.idle_fraction), |v| {
                    format!("{:.0}%", v * 100.0)
                })),
                Cell::from(fmt_opt(m.and_then(|m| m.jerk_rms), |v| format!("{v:.3}"))),
                Cell::from(fmt_opt(m.and_then(|m| m.lag_s), |v| {
                    format!("{:.0}", v * 1000.0)
                })),
            ];
            if wide {
                cells.push(Cell::from(fmt_opt(m.and_then(|m| m.gripper_travel), |v| {
                    format!("{v:.2}")
                })));
                cells.push(Cell::from(
                    m.map(|m| (m.dropped_frames + m.duplicate_frames).to_string())
                        .unwrap_or_else(|| "·".into()),
                ));
            }
            cells.push(Cell::from(e.task_label()));
            if wide {
                cells.push(Cell::from(n.map(|n| n.note.clone()).unwrap_or_default()));
            }
            let row = Row::new(cells);
            if in_selection {
                row.style(th.style(Role::Accent))
            } else {
                row
            }
        })
        .collect();
    let empty = rows.is_empty() && !app.episodes.is_empty();
    let mut widths: Vec<Constraint> = COLUMNS
        .iter()
        .map(|&(_, _, w)| Constraint::Length(w))
        .collect();
    if wide {
        widths.extend([
            Constraint::Length(5),
            Constraint::Length(5),
            Constraint::Min(16),
            Constraint::Min(10),
        ]);
    } else {
        widths.push(Constraint::Min(8));
    }
    let selected = match selected_range {
        Some((a, b)) if !app.visible.is_empty() => format!(" · {} selected", b - a + 1),
        _ => String::new(),
    };
    let title = format!(
        " episodes {}/{} · sort {} {arrow}{}{}{selected}{} ",
        app.visible.len(),
        app.episodes.len(),
        app.sort.name(),
        if app.filter.is_empty() {
            String::new()
        } else {
            format!(" · filter \"{}\"", app.filter)
        },
        if app.flagged_only {
            " · flagged only"
        } else {
            ""
        },
        if app.advance { "" } else { " · stay" }
    );
    let table = Table::new(rows, widths)
        .header(Row::new(head).style(th.style(Role::Header)))
        .block(
            Block::default()
                .borders(Borders::ALL)
                .border_style(th.style(Role::Border))
                .title(Span::styled(title, th.style(Role::Title))),
        )
        .row_highlight_style(th.style(Role::Selection));
    let mut state = TableState::default().with_selected(Some(app.selected));
    f.render_stateful_widget(table, chunks[1], &mut state);
    if empty {
        // An empty table says why, and how to get the rows back.
        let why = match (app.filter.is_empty(), app.flagged_only) {
            (false, true) => format!("filter \"{}\" and flagged only", app.filter),
            (false, false) => format!("filter \"{}\"", app.filter),
            _ => "flagged only".into(),
        };
        let body = Rect {
            x: chunks[1].x + 2,
            y: chunks[1].y + 2,
            width: chunks[1].width.saturating_sub(4),
            height: chunks[1].height.saturating_sub(3).min(2),
        };
        f.render_widget(
            Paragraph::new(vec![
                Line::from(Span::styled(
                    format!("no episode matches {why}"),
                    th.style(Role::Warn),
                )),
                Line::from(Span::styled(
                    format!(
                        "{} edits the filter (Esc there clears it) · {} shows unflagged ones too",
                        key_of(app, Action::Review(ReviewAction::Filter)),
                        key_of(app, Action::Review(ReviewAction::FlaggedOnly))
                    ),
                    th.style(Role::Dim),
                )),
            ])
            .wrap(Wrap { trim: true }),
            body,
        );
    }
    f.render_widget(
        Paragraph::new(Span::styled(app.status.clone(), th.style(Role::Accent))),
        chunks[2],
    );
    f.render_widget(
        Paragraph::new(hints_within(
            app,
            &[
                (Action::Help, "help"),
                (Action::Review(ReviewAction::Keep), "keep"),
                (Action::MarkDelete, "delete"),
                (Action::Review(ReviewAction::NeedsReview), "review?"),
                (Action::Review(ReviewAction::Filter), "filter"),
                (Action::Review(ReviewAction::Sort), "sort"),
                (Action::Review(ReviewAction::SelectRange), "range"),
                (Action::Review(ReviewAction::SelectAll), "all"),
                (Action::Review(ReviewAction::Undo), "undo"),
                (Action::Review(ReviewAction::Open), "open"),
                (Action::Review(ReviewAction::Note), "note"),
                (Action::ApplyDeletions, "apply"),
                (Action::Quit, "quit"),
            ],
            chunks[3].width as usize,
        )),
        chunks[3],
    );
}

fn render_detail(f: &mut Frame, app: &ReviewApp, area: Rect, images: &mut Images) {
    let th = &app.theme;
    let Some(d) = app.detail.as_ref() else {
        return;
    };
    let e = &d.episode;
    // What the recorded teleop telemetry says about this take (datasets without it: nothing).
    let findings: &[String] = app
        .episodes
        .iter()
        .position(|x| x.episode_index == e.episode_index)
        .and_then(|r| app.metrics.get(r))
        .and_then(|m| m.as_ref())
        .map(|m| m.teleop.as_slice())
        .unwrap_or(&[]);
    let all = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(1),
            Constraint::Length(u16::from(!findings.is_empty())),
            Constraint::Min(6),
            Constraint::Length(1),
            Constraint::Length(1),
            Constraint::Length(1),
        ])
        .split(area);
    let tele_area = all[1];
    // The values at the cursor are the plot's legends.
    let chunks = [all[0], all[2], all[3], all[4], all[5]];
    if !findings.is_empty() {
        f.render_widget(
            Paragraph::new(Span::styled(
                format!(" teleop: {}", findings.join(" · ")),
                th.style(Role::Warn),
            )),
            tele_area,
        );
    }
    let notes = app.sidecar.get(e.episode_i64());
    let mut head = vec![
        Span::styled(
            format!(" episode {} ", e.episode_i64()),
            th.style(Role::Title),
        ),
        Span::styled(
            format!(
                " {} frames · {:.2} s · {} ",
                e.length,
                e.duration_s(app.fps),
                e.task_label()
            ),
            th.style(Role::Dim),
        ),
    ];
    // The take's timing health as the recorder measured it (our recordings only).
    if let Some(n) = notes.filter(|n| n.rate_hz.is_some()) {
        let mut t = format!(" {:.1} Hz", n.rate_hz.unwrap_or_default());
        if let Some(l) = n.late_frames.filter(|&l| l > 0) {
            t.push_str(&format!(" · {l} late"));
        }
        if let Some(g) = n.max_gap_ms.filter(|&g| g > 1.5e3 / app.fps.max(1.0)) {
            t.push_str(&format!(" · gap {g:.0} ms"));
        }
        let slow = n
            .flags
            .contains(&crate::dataset::sidecar::EpisodeFlag::Slow);
        head.push(Span::styled(
            format!("{t} "),
            th.style(if slow { Role::Warn } else { Role::Dim }),
        ));
    }
    if let Some(dec) = notes.and_then(|n| n.decision) {
        head.push(Span::styled(
            format!(" {} ", dec.label()),
            th.style(Role::Warn),
        ));
    }
    if let Some([a, b]) = notes.and_then(|n| n.trim) {
        let fps = app.fps.max(1.0);
        head.push(Span::styled(
            format!(" trim: keep {:.2}–{:.2} s ", a as f64 / fps, b as f64 / fps),
            th.style(Role::Warn),
        ));
    }
    if let Some(n) = notes.filter(|n| !n.note.is_empty()) {
        head.push(Span::styled(
            format!(" “{}”", n.note),
            th.style(Role::Accent),
        ));
    }
    f.render_widget(Paragraph::new(Line::from(head)), chunks[0]);

    images.panels.clear();
    let shown = app.shown_cameras();
    if shown.is_empty() {
        super::plot::render(f, app, chunks[1]);
    } else if app.camera_full {
        render_cameras(f, app, &shown, chunks[1], images);
    } else {
        let share = if shown.len() > 1 { 50 } else { 40 };
        let main = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([
                Constraint::Percentage(share),
                Constraint::Percentage(100 - share),
            ])
            .split(chunks[1]);
        render_cameras(f, app, &shown, main[0], images);
        super::plot::render(f, app, main[1]);
    }

    let len = e.length.max(1) as f64;
    let ratio = ((d.frame as f64 + 1.0) / len).clamp(0.0, 1.0);
    let mut label = format!(
        "{} {}× frame {}/{} · {:.2}/{:.2} s",
        if d.playing { "▶" } else { "⏸" },
        app.speed(),
        d.frame,
        e.length.saturating_sub(1),
        d.frame as f64 / app.fps.max(1.0),
        e.duration_s(app.fps)
    );
    if d.play_due > 0 {
        label.push_str(&format!(" · {:.1} % dropped", 100.0 * d.dropped()));
    }
    f.render_widget(
        Gauge::default()
            .ratio(ratio)
            .label(label)
            .gauge_style(th.style(Role::Gauge)),
        chunks[2],
    );
    f.render_widget(
        Paragraph::new(Span::styled(app.status.clone(), th.style(Role::Accent))),
        chunks[3],
    );
    // The most used first: what does not fit the width is left out whole (help lists every key;
    // at 80 columns the plot's keys come before frame stepping, which the arrows do).
    let r = |x: ReviewAction| Action::Review(x);
    f.render_widget(
        Paragraph::new(hints_joined(
            app,
            &[
                (&[Action::Help], "help"),
                (&[Action::PlayPause], "play"),
                (&[r(ReviewAction::NextFeature)], "feature"),
                (&[r(ReviewAction::NextDim)], "dim"),
                (&[r(ReviewAction::Overlay)], "overlay"),
                (&[r(ReviewAction::ZoomIn), r(ReviewAction::ZoomOut)], "zoom"),
                (&[r(ReviewAction::YFit)], "y fit"),
                (&[Action::StepForward], "frame"),
                (&[r(ReviewAction::Keep)], "keep"),
                (&[Action::MarkDelete], "delete"),
                (&[Action::Back], "back"),
                (&[r(ReviewAction::JumpForward)], "1 s"),
                (&[Action::NextCamera], "camera"),
                (&[r(ReviewAction::TrimStart)], "trim from"),
                (&[r(ReviewAction::TrimEnd)], "to"),
                (&[r(ReviewAction::CameraGrid)], "all cams"),
                (&[r(ReviewAction::Faster), r(ReviewAction::Slower)], "speed"),
            ],
            chunks[4].width as usize,
        )),
        chunks[4],
    );
}

/// Columns of the camera grid for `n` cameras of aspect `aspect` (width / height) in `area`: the one
/// that shows the largest images.
fn grid_columns(n: usize, area: Rect, cell: (u32, u32), aspect: f64) -> usize {
    let (w, h) = (
        f64::from(area.width) * cell.0 as f64,
        f64::from(area.height) * cell.1 as f64,
    );
    (1..=n.max(1))
        .max_by(|&a, &b| {
            let size = |cols: usize| {
                let rows = n.div_ceil(cols);
                let (tw, th) = (w / cols as f64, h / rows as f64);
                let iw = tw.min(th * aspect);
                iw * iw / aspect
            };
            size(a).total_cmp(&size(b))
        })
        .unwrap_or(1)
}

/// The shown cameras, one tile each, on one transport (the timeline below).
fn render_cameras(
    f: &mut Frame,
    app: &ReviewApp,
    shown: &[usize],
    area: Rect,
    images: &mut Images,
) {
    let cell = images.cell_px();
    let aspect = app
        .cameras
        .get(shown[0])
        .and_then(|c| match c.shape.as_slice() {
            [h, w, ..] if *h > 0 => Some(*w as f64 / *h as f64),
            _ => None,
        })
        .unwrap_or(4.0 / 3.0);
    let cols = grid_columns(shown.len(), area, cell, aspect);
    let rows = shown.len().div_ceil(cols);
    let row_rects = Layout::default()
        .direction(Direction::Vertical)
        .constraints(vec![Constraint::Ratio(1, rows as u32); rows])
        .split(area);
    for (r, row) in row_rects.iter().enumerate() {
        let tiles = Layout::default()
            .direction(Direction::Horizontal)
            .constraints(vec![Constraint::Ratio(1, cols as u32); cols])
            .split(*row);
        for (c, tile) in tiles.iter().enumerate() {
            if let Some(&cam) = shown.get(r * cols + c) {
                render_camera(f, app, cam, *tile, images);
            }
        }
    }
}

fn render_camera(f: &mut Frame, app: &ReviewApp, cam: usize, area: Rect, images: &mut Images) {
    let th = &app.theme;
    let Some(d) = app.detail.as_ref() else {
        return;
    };
    let Some(feature) = app.cameras.get(cam) else {
        return;
    };
    let short = feature
        .key
        .rsplit('.')
        .next()
        .unwrap_or(&feature.key)
        .to_string();
    let image = d.image(cam);
    let shown = image.map(|(fr, _)| *fr);
    let title = match shown {
        Some(fr) if fr != d.frame && !d.playing => {
            format!(" {short} · frame {fr} (decoding {}…) ", d.frame)
        }
        Some(fr) => format!(" {short} · frame {fr} "),
        None => format!(" {short} "),
    };
    let block = Block::default()
        .borders(Borders::ALL)
        .border_style(th.style(Role::Border))
        .title(Span::styled(title, th.style(Role::Title)));
    let inner = block.inner(area);
    f.render_widget(block, area);
    let cell = images.cell_px();
    images.panels.push((
        feature.key.clone(),
        (
            u32::from(inner.width) * cell.0,
            u32::from(inner.height) * cell.1,
        ),
    ));
    match image {
        None => f.render_widget(
            Paragraph::new(Span::styled("decoding…", th.style(Role::Dim))),
            inner,
        ),
        Some((_, Err(e))) => f.render_widget(
            Paragraph::new(Span::styled(e.clone(), th.style(Role::Halt))).wrap(Wrap { trim: true }),
            inner,
        ),
        Some((fr, Ok(img))) => {
            let key = (d.episode.episode_index, *fr);
            let fresh = matches!(images.cached.get(&feature.key), Some((k, a, _)) if *k == key && *a == inner);
            if !fresh {
                let Some(buf) = image::RgbImage::from_raw(img.width, img.height, img.rgb.clone())
                else {
                    return;
                };
                let dynimg = image::DynamicImage::ImageRgb8(buf);
                match images
                    .picker
                    .new_protocol(dynimg, inner.as_size(), Resize::Fit(None))
                {
                    Ok(p) => {
                        images.cached.insert(feature.key.clone(), (key, inner, p));
                    }
                    Err(e) => {
                        f.render_widget(Paragraph::new(e.to_string()), inner);
                        return;
                    }
                }
            }
            if let Some((_, _, p)) = images.cached.get(&feature.key) {
                // Centred in its tile.
                let size = p.size();
                let (w, h) = (size.width.min(inner.width), size.height.min(inner.height));
                let at = Rect {
                    x: inner.x + (inner.width - w) / 2,
                    y: inner.y + (inner.height - h) / 2,
                    width: w,
                    height: h,
                };
                f.render_widget(Image::new(p), at);
            }
        }
    }
}

/// A yes/no question box: the question, a dim detail line, and the [confirm] keys with what each does.
fn confirm_box(
    f: &mut Frame,
    app: &ReviewApp,
    area: Rect,
    title: &str,
    [question, detail]: [String; 2],
    [yes_does, no_does]: [&'static str; 2],
) {
    let th = &app.theme;
    let key = |a: Action, default: &str| {
        app.keymap
            .key_label(Context::Confirm, &a)
            .unwrap_or_else(|| default.into())
    };
    let text = vec![
        Line::from(question),
        Line::from(Span::styled(detail, th.style(Role::Dim))),
        Line::from(vec![
            Span::styled(key(Action::ConfirmYes, "y"), th.style(Role::Key)),
            Span::raw(yes_does),
            Span::styled(key(Action::ConfirmNo, "n"), th.style(Role::Key)),
            Span::raw(no_does),
        ]),
    ];
    let r = centered(area, 70, 5);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(text)
            .wrap(Wrap { trim: true })
            .block(overlay_block(app, title)),
        r,
    );
}

fn overlay_block<'a>(app: &ReviewApp, title: &'a str) -> Block<'a> {
    Block::default()
        .borders(Borders::ALL)
        .border_style(app.theme.style(Role::BorderFocus))
        .title(Span::styled(title, app.theme.style(Role::Title)))
        .style(app.theme.style(Role::Text))
}

fn render_overlay(f: &mut Frame, app: &ReviewApp, area: Rect) {
    let th = &app.theme;
    match &app.mode {
        Mode::Normal => {}
        Mode::Help => {
            // One entry per action (keys joined), in two columns when they do not fit in one.
            let mut entries: Vec<(String, String)> = Vec::new();
            for b in app.keymap.section(Context::Review) {
                if matches!(b.run, Action::Noop) || !shown_in(app.view, &b.run) {
                    continue;
                }
                match entries.iter_mut().find(|(_, d)| *d == b.desc) {
                    Some(e) => e.0 = format!("{}/{}", e.0, b.on),
                    None => entries.push((b.on.to_string(), b.desc.clone())),
                }
            }
            let rows_avail = area.height.saturating_sub(2).max(1) as usize;
            let cols = if entries.len() > rows_avail { 2 } else { 1 };
            let per_col = entries.len().div_ceil(cols);
            let col_w = 39usize;
            let key_w = 10usize;
            let mut lines: Vec<Line> = Vec::new();
            for r in 0..per_col {
                let mut spans = Vec::new();
                for c in 0..cols {
                    if let Some((k, d)) = entries.get(c * per_col + r) {
                        let k = format!("{k:>key_w$} ");
                        let d = format!("{d:<w$}", w = col_w - key_w - 1);
                        spans.push(Span::styled(k, th.style(Role::Key)));
                        spans.push(Span::styled(d, th.style(Role::Text)));
                    }
                }
                lines.push(Line::from(spans));
            }
            let r = centered(area, (col_w * cols) as u16 + 2, per_col as u16 + 2);
            f.render_widget(Clear, r);
            let title = match app.view {
                View::Table => " keys of the episode list (any key closes) ",
                View::Detail => " keys of the episode view (any key closes) ",
            };
            f.render_widget(Paragraph::new(lines).block(overlay_block(app, title)), r);
        }
        Mode::Problems => {
            let mut lines: Vec<Line> = Vec::new();
            for w in &app.warnings {
                lines.push(Line::from(Span::styled(w.clone(), th.style(Role::Warn))));
            }
            match &app.problems {
                None => lines.push(Line::from("the check is still running…")),
                Some(p) if p.is_empty() && app.warnings.is_empty() => lines.push(Line::from(
                    Span::styled("no problems found", th.style(Role::Ok)),
                )),
                Some(p) => {
                    for p in p {
                        let role = if p.severity == Severity::Error {
                            Role::Halt
                        } else {
                            Role::Warn
                        };
                        lines.push(Line::from(Span::styled(p.to_string(), th.style(role))));
                    }
                }
            }
            let r = centered(
                area,
                area.width.saturating_sub(4),
                area.height.saturating_sub(4),
            );
            f.render_widget(Clear, r);
            f.render_widget(
                Paragraph::new(lines)
                    .wrap(Wrap { trim: false })
                    .block(overlay_block(app, " dataset check (any key closes) ")),
                r,
            );
        }
        Mode::Filter(t) => {
            // The text, then what it does: the match count, or why it does not parse (the filter in
            // force stays), or the syntax while empty.
            let mut lines = vec![Line::from(vec![
                Span::styled(t.clone(), th.style(Role::Text)),
                Span::styled("█", th.style(Role::Accent)),
            ])];
            match &app.filter_error {
                Some(e) => lines.push(Line::from(Span::styled(
                    format!("✗ \"{}\": {}", e.term, e.why),
                    th.style(Role::Halt),
                ))),
                None if !t.trim().is_empty() => lines.push(Line::from(Span::styled(
                    format!("✓ {}", app.match_summary()),
                    th.style(Role::Ok),
                ))),
                None => {}
            }
            if app.filter_error.is_some() || t.trim().is_empty() {
                lines.push(Line::from(Span::styled(
                    super::filter::SYNTAX,
                    th.style(Role::Dim),
                )));
            }
            let h = 8.min(area.height);
            let r = Rect {
                x: area.x,
                y: area.y + area.height.saturating_sub(h),
                width: area.width,
                height: h,
            };
            f.render_widget(Clear, r);
            f.render_widget(
                Paragraph::new(lines)
                    .wrap(Wrap { trim: true })
                    .block(overlay_block(
                        app,
                        " filter: every term must hold (Enter keeps, Esc clears) ",
                    )),
                r,
            );
        }
        Mode::Note { text: t, episode } => {
            let title = format!(" note for episode {episode} (Enter saves, Esc cancels) ");
            let r = Rect {
                x: area.x,
                y: area.y + area.height.saturating_sub(3),
                width: area.width,
                height: 3.min(area.height),
            };
            f.render_widget(Clear, r);
            f.render_widget(
                Paragraph::new(Line::from(vec![
                    Span::styled(t.clone(), th.style(Role::Text)),
                    Span::styled("█", th.style(Role::Accent)),
                ]))
                .block(overlay_block(app, &title)),
                r,
            );
        }
        Mode::ConfirmBulk(m, eps) => {
            let what = match m {
                Mark::Decide(Some(d)) => format!("Mark {} episodes {}?", eps.len(), d.label()),
                Mark::Decide(None) => format!("Clear the decision of {} episodes?", eps.len()),
                Mark::Label(l) if l.as_str().is_empty() => {
                    format!("Clear the label of {} episodes?", eps.len())
                }
                Mark::Label(l) => format!("Label {} episodes {}?", eps.len(), l.as_str()),
            };
            let mut list: Vec<String> = eps.iter().take(12).map(|e| e.to_string()).collect();
            if eps.len() > 12 {
                list.push(format!("… {}", eps[eps.len() - 1]));
            }
            confirm_box(
                f,
                app,
                area,
                " mark many episodes ",
                [what, format!("episodes {}", list.join(", "))],
                [" mark them   ", " cancel   (undo takes it back)"],
            );
        }
        Mode::ConfirmDelete(del, trims) => {
            let list = del
                .iter()
                .map(|e| e.to_string())
                .collect::<Vec<_>>()
                .join(", ");
            let fps = app.fps.max(1.0);
            let trim_list = trims
                .iter()
                .map(|(e, [a, b])| {
                    format!("{e} to {:.2}–{:.2} s", *a as f64 / fps, *b as f64 / fps)
                })
                .collect::<Vec<_>>()
                .join(", ");
            let question = match (del.is_empty(), trims.is_empty()) {
                (false, true) => format!("Delete {} episode(s): {list}?", del.len()),
                (true, false) => format!("Trim {} episode(s): {trim_list}?", trims.len()),
                _ => format!(
                    "Delete {} episode(s): {list}; trim {}: {trim_list}?",
                    del.len(),
                    trims.len()
                ),
            };
            confirm_box(
                f,
                app,
                area,
                " apply the marks ",
                [
                    question,
                    match &app.out {
                        Some(out) => format!(
                            "The kept episodes are written to {}, checked; {} stays as it is.",
                            out.display(),
                            app.title
                        ),
                        None => {
                            "A new dataset is written beside this one, checked, then swapped in."
                                .into()
                        }
                    },
                ],
                [" apply   ", " cancel"],
            );
        }
        Mode::Applying(p) => {
            let r = centered(area, 60, 3);
            f.render_widget(Clear, r);
            f.render_widget(
                Gauge::default()
                    .block(overlay_block(app, " rewriting the dataset "))
                    .gauge_style(th.style(Role::Gauge))
                    .ratio(p.clamp(0.0, 1.0))
                    .label(format!("{:.0}%", p * 100.0)),
                r,
            );
        }
    }
    let _ = key_of;
    let _ = Style::default();
}
