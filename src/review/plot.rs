//! The plot panel of `untether review`'s detail view, drawn from a [`ReviewApp`]: one signal feature
//! over the time window around the cursor (all its dimensions, grouped by arm, or one), each chart
//! with a legend that is also the values at the cursor, and the action drawn over the state of one
//! joint (the overlay). It only draws: the window, the y range and the overlay are `app::PlotView`.
//! Styles come from theme roles only; it does not touch the camera panel or the rest of the screen.

use super::app::{fmt_secs, Detail, Pending, ReviewApp};
use crate::dataset::columns::Series;
use crate::ui::Role;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{
    Axis, Block, Borders, Chart, Dataset as ChartData, GraphType, Paragraph, Wrap,
};
use ratatui::Frame;

/// The colours of the curves of one chart, in order (the same joint of each arm gets the same one).
const PALETTE: [Role; 8] = [
    Role::Accent,
    Role::Ok,
    Role::Warn,
    Role::Halt,
    Role::Key,
    Role::Header,
    Role::Title,
    Role::Recording,
];

/// A chart shorter than this (rows, x axis included) is not worth drawing: the groups merge.
const MIN_GROUP_ROWS: u16 = 5;

/// One line of a legend: a curve's glyph in its style (none for a derived value), its name, and its
/// value at the cursor.
struct Entry {
    glyph: &'static str,
    style: Style,
    label: String,
    value: String,
}

/// One curve: the column and dimension it plots, and how.
struct Curve<'a> {
    series: &'a Series,
    dim: usize,
    style: Style,
    marker: Marker,
}

/// One chart of the panel: its curves and its legend (a header line, when the panel is grouped).
struct Group<'a> {
    header: Option<&'static str>,
    curves: Vec<Curve<'a>>,
    legend: Vec<Entry>,
}

/// Which arm a dimension name belongs to: `left_…` / `right_…` (also `.`, `/` or `-` after the
/// side) as (side, the name without it).
fn side_of(name: &str) -> Option<(&'static str, &str)> {
    for side in ["left", "right"] {
        if let Some(rest) = name.strip_prefix(side) {
            let mut cs = rest.chars();
            if matches!(cs.next(), Some('_' | '.' | '/' | '-')) && !cs.as_str().is_empty() {
                return Some((side, cs.as_str()));
            }
        }
    }
    None
}

/// A group of dimensions: its arm (`None`: not grouped) and its (dimension, name) pairs.
pub(crate) type DimGroup = (Option<&'static str>, Vec<(usize, String)>);

/// The dimensions of a feature grouped by arm: `left`, `right`, then the rest, each as (dimension,
/// name without the side). A feature that does not name both arms is one group with its full names.
pub(crate) fn arm_groups(names: &[String]) -> Vec<DimGroup> {
    let mut groups: Vec<DimGroup> = vec![
        (Some("left arm"), vec![]),
        (Some("right arm"), vec![]),
        (Some("other"), vec![]),
    ];
    for (i, n) in names.iter().enumerate() {
        match side_of(n) {
            Some(("left", rest)) => groups[0].1.push((i, rest.to_string())),
            Some((_, rest)) => groups[1].1.push((i, rest.to_string())),
            None => groups[2].1.push((i, n.clone())),
        }
    }
    if groups[0].1.is_empty() || groups[1].1.is_empty() {
        return vec![(None, names.iter().cloned().enumerate().collect())];
    }
    groups.retain(|g| !g.1.is_empty());
    groups
}

/// `name` in at most `w` characters: the leading words are shortened first (`wrist_rotate` →
/// `wr_rotate`), since the last word tells joints apart; then it is cut with `…`.
pub(crate) fn shorten(name: &str, w: usize) -> String {
    let len =
        |ws: &[Vec<char>]| ws.iter().map(Vec::len).sum::<usize>() + ws.len().saturating_sub(1);
    let mut words: Vec<Vec<char>> = name.split('_').map(|s| s.chars().collect()).collect();
    while len(&words) > w {
        let last = words.len() - 1;
        let Some(longest) = (0..last)
            .filter(|&i| words[i].len() > 1)
            .max_by_key(|&i| (words[i].len(), std::cmp::Reverse(i)))
        else {
            break;
        };
        words[longest].pop();
    }
    let s = words
        .iter()
        .map(|w| w.iter().collect::<String>())
        .collect::<Vec<_>>()
        .join("_");
    if s.chars().count() <= w {
        s
    } else if w == 0 {
        String::new()
    } else {
        let mut cut: String = name.chars().take(w - 1).collect();
        cut.push('…');
        cut
    }
}

/// A value at the cursor: whole numbers for a curve that only holds whole numbers (flags, modes),
/// else three decimals (one above 1000).
fn fmt_value(v: Option<f32>, whole: bool) -> String {
    match v {
        Some(v) if v.is_finite() => {
            if whole {
                format!("{v:.0}")
            } else if v.abs() < 1000.0 {
                format!("{v:.3}")
            } else {
                format!("{v:.1}")
            }
        }
        _ => "·".into(),
    }
}

fn all_whole(s: &Series, k: usize) -> bool {
    (0..s.len()).all(|r| {
        s.get(r, k)
            .is_none_or(|v| !v.is_finite() || v.fract() == 0.0)
    })
}

/// The shape of a legend of entries with these name and value widths in `rows` lines and at most
/// `max_w` cells. Each entry is glyph, space, name, space, value; columns are one cell apart, each
/// as wide as its longest value.
#[derive(Debug, PartialEq, Eq)]
pub(crate) struct LegendShape {
    /// Entries per column.
    pub per_col: usize,
    /// The width of a name (longer ones are shortened).
    pub name_w: usize,
    /// The width of the values, per column.
    pub value_w: Vec<usize>,
}

impl LegendShape {
    pub(crate) fn new(names_w: usize, values_w: &[usize], rows: usize, max_w: usize) -> Self {
        let n = values_w.len();
        let per_col = n.div_ceil(n.div_ceil(rows.max(1)).max(1)).max(1);
        let value_w: Vec<usize> = values_w
            .chunks(per_col)
            .map(|c| c.iter().copied().max().unwrap_or(0))
            .collect();
        let cols = value_w.len().max(1);
        let fixed = value_w.iter().map(|v| v + 3).sum::<usize>() + (cols - 1);
        let name_w = names_w.min(max_w.saturating_sub(fixed) / cols);
        LegendShape {
            per_col,
            name_w,
            value_w,
        }
    }

    pub(crate) fn width(&self) -> usize {
        let cols = self.value_w.len().max(1);
        self.value_w
            .iter()
            .map(|v| v + 3 + self.name_w)
            .sum::<usize>()
            + (cols - 1)
    }
}

/// The legend's lines for `entries` in columns; its width.
fn legend_lines(
    app: &ReviewApp,
    header: Option<&str>,
    entries: &[Entry],
    rows: usize,
    max_w: usize,
) -> (Vec<Line<'static>>, u16) {
    let th = &app.theme;
    let names_w = entries
        .iter()
        .map(|e| e.label.chars().count())
        .max()
        .unwrap_or(0);
    let values_w: Vec<usize> = entries.iter().map(|e| e.value.chars().count()).collect();
    let shape = LegendShape::new(names_w, &values_w, rows, max_w);
    let (per_col, name_w) = (shape.per_col, shape.name_w);
    let mut lines: Vec<Line> = Vec::new();
    if let Some(h) = header {
        lines.push(Line::from(Span::styled(
            h.to_string(),
            th.style(Role::Title),
        )));
    }
    for r in 0..per_col {
        let mut spans = Vec::new();
        for (c, &value_w) in shape.value_w.iter().enumerate() {
            let Some(e) = entries.get(c * per_col + r) else {
                continue;
            };
            if c > 0 {
                spans.push(Span::raw(" "));
            }
            spans.push(Span::styled(format!("{} ", e.glyph), e.style));
            spans.push(Span::styled(
                format!("{:<name_w$} ", shorten(&e.label, name_w)),
                th.style(Role::Text),
            ));
            spans.push(Span::styled(
                format!("{:>value_w$}", e.value),
                th.style(Role::Accent),
            ));
        }
        lines.push(Line::from(spans));
    }
    let width = shape.width();
    let header_w = header.map(|h| h.chars().count()).unwrap_or(0);
    (lines, width.max(header_w).min(max_w) as u16)
}

/// The legend on one line (`left arm  ━ waist 0.120  ━ …`); its width.
fn legend_inline(
    app: &ReviewApp,
    header: Option<&str>,
    entries: &[Entry],
) -> (Line<'static>, usize) {
    let th = &app.theme;
    let mut spans = Vec::new();
    if let Some(h) = header {
        spans.push(Span::styled(format!("{h}  "), th.style(Role::Title)));
    }
    for (i, e) in entries.iter().enumerate() {
        if i > 0 {
            spans.push(Span::raw("  "));
        }
        spans.push(Span::styled(format!("{} ", e.glyph), e.style));
        spans.push(Span::styled(format!("{} ", e.label), th.style(Role::Text)));
        spans.push(Span::styled(e.value.clone(), th.style(Role::Accent)));
    }
    let line = Line::from(spans);
    let w = line.width();
    (line, w)
}

/// The groups to draw: the overlay's pair of one joint, the one dimension, or every dimension by arm.
fn groups<'a>(
    app: &'a ReviewApp,
    d: &Detail,
    data: &'a crate::dataset::read::EpisodeSeries,
    s: &'a Series,
) -> Vec<Group<'a>> {
    let th = &app.theme;
    let Some(feat) = app.signals.get(d.feature) else {
        return vec![];
    };
    let names: Vec<String> = {
        let n = feat.dim_names();
        (0..s.dim)
            .map(|k| n.get(k).cloned().unwrap_or_else(|| format!("[{k}]")))
            .collect()
    };
    let value = |s: &Series, k: usize| fmt_value(s.get(d.frame, k), all_whole(s, k));
    let line = |role: Role| (th.style(role), Marker::Braille, "━");
    match d.dim {
        Some(k) if k < s.dim => {
            let partner = d
                .plot
                .overlay
                .then(|| app.overlay_partner(d.feature, k))
                .flatten()
                .and_then(|(p, pk)| {
                    let ps = data.column(&app.signals[p].key)?;
                    (pk < ps.dim).then_some((p, ps, pk))
                });
            let Some((p, ps, pk)) = partner else {
                let (style, marker, glyph) = line(PALETTE[0]);
                return vec![Group {
                    header: None,
                    curves: vec![Curve {
                        series: s,
                        dim: k,
                        style,
                        marker,
                    }],
                    legend: vec![Entry {
                        glyph,
                        style,
                        label: names[k].clone(),
                        value: value(s, k),
                    }],
                }];
            };
            // The state as a line, the action as dots over it, and the action's lead at the cursor.
            let short = |key: &str| key.strip_prefix("observation.").unwrap_or(key).to_string();
            let (this, other) = ((&feat.key, s, k), (&app.signals[p].key, ps, pk));
            let (state, action) = if feat.key == "action" {
                (other, this)
            } else {
                (this, other)
            };
            let pair = [
                (
                    state.0,
                    state.1,
                    state.2,
                    Role::Accent,
                    Marker::Braille,
                    "━",
                ),
                (action.0, action.1, action.2, Role::Warn, Marker::Dot, "•"),
            ];
            let mut legend: Vec<Entry> = pair
                .iter()
                .map(|&(key, s, k, role, _, glyph)| Entry {
                    glyph,
                    style: th.style(role),
                    label: short(key),
                    value: value(s, k),
                })
                .collect();
            let (st, act) = (pair[0], pair[1]);
            let lead = match (act.1.get(d.frame, act.2), st.1.get(d.frame, st.2)) {
                (Some(a), Some(b)) => fmt_value(Some(a - b), false),
                _ => "·".into(),
            };
            legend.push(Entry {
                glyph: " ",
                style: th.style(Role::Dim),
                label: "lead".into(),
                value: lead,
            });
            vec![Group {
                header: None,
                curves: pair
                    .iter()
                    .map(|&(_, s, k, role, marker, _)| Curve {
                        series: s,
                        dim: k,
                        style: th.style(role),
                        marker,
                    })
                    .collect(),
                legend,
            }]
        }
        _ => arm_groups(&names)
            .into_iter()
            .map(|(header, dims)| {
                let mut g = Group {
                    header,
                    curves: vec![],
                    legend: vec![],
                };
                for (i, (k, label)) in dims.into_iter().enumerate() {
                    let (style, marker, glyph) = line(PALETTE[i % PALETTE.len()]);
                    g.curves.push(Curve {
                        series: s,
                        dim: k,
                        style,
                        marker,
                    });
                    g.legend.push(Entry {
                        glyph,
                        style,
                        label,
                        value: value(s, k),
                    });
                }
                g
            })
            .collect(),
    }
}

/// The panel's title, as long as it fits in `width`: the feature, which dimensions, the time window
/// ("window 0.16 s of 0.50 s") and the y axis when it fits the window.
fn title(app: &ReviewApp, d: &Detail, len: usize, overlay: bool, width: usize) -> String {
    let Some(feat) = app.signals.get(d.feature) else {
        return String::new();
    };
    let fps = app.fps.max(1.0);
    let which = match d.dim {
        Some(k) => feat.dim_name(k),
        None => format!("all {}", feat.dim()),
    };
    let n = (d.feature + 1, app.signals.len());
    let window = d
        .plot
        .window
        .filter(|&w| w < len)
        .map(|w| (fmt_secs(w as f64 / fps), fmt_secs(len as f64 / fps)));
    let mut flags = String::new();
    if d.plot.y_fit {
        flags.push_str(" · y fit");
    }
    if overlay {
        flags.push_str(" · overlay");
    }
    let short = feat.key.strip_prefix("observation.").unwrap_or(&feat.key);
    let candidates = [
        format!(
            " {} [{which}] ({}/{}){}{flags} ",
            feat.key,
            n.0,
            n.1,
            window
                .as_ref()
                .map(|(w, l)| format!(" · window {w} s of {l} s"))
                .unwrap_or_default()
        ),
        format!(
            " {short} [{which}] {}/{}{}{flags} ",
            n.0,
            n.1,
            window
                .as_ref()
                .map(|(w, l)| format!(" · window {w}/{l} s"))
                .unwrap_or_default()
        ),
        format!(
            " {short} [{which}]{}{flags} ",
            window
                .as_ref()
                .map(|(w, l)| format!(" · {w}/{l} s"))
                .unwrap_or_default()
        ),
    ];
    let fits = |s: &String| s.chars().count() <= width;
    candidates
        .iter()
        .find(|s| fits(s))
        .unwrap_or(&candidates[2])
        .clone()
}

/// The rows of each chart in `height`, for legends of `needs` lines: each gets its legend's lines
/// when they all fit (the last chart's legend runs beside its x axis too), the spare rows go to
/// the x axis (2 rows, last chart) and then evenly; else rows by the number of lines.
pub(crate) fn group_rows(needs: &[usize], height: u16) -> Vec<u16> {
    let h = height as usize;
    let total: usize = needs.iter().sum();
    let mut rows: Vec<usize> = if total <= h {
        let mut rows = needs.to_vec();
        let mut spare = h - total;
        if let Some(last) = rows.last_mut() {
            let axis = spare.min(2);
            *last += axis;
            spare -= axis;
        }
        let each = spare / needs.len().max(1);
        rows.iter_mut().for_each(|r| *r += each);
        rows
    } else {
        needs.iter().map(|&n| h * n / total.max(1)).collect()
    };
    let used: usize = rows.iter().sum();
    if let Some(last) = rows.last_mut() {
        *last += h.saturating_sub(used);
    }
    rows.into_iter().map(|r| r as u16).collect()
}

/// The plot panel in `area`.
pub fn render(f: &mut Frame, app: &ReviewApp, area: Rect) {
    let th = &app.theme;
    let Some(d) = app.detail.as_ref() else {
        return;
    };
    let block = |title: String| {
        Block::default()
            .borders(Borders::ALL)
            .border_style(th.style(Role::Border))
            .title(Span::styled(title, th.style(Role::Title)))
    };
    let width = area.width.saturating_sub(2) as usize;
    let Some(feat) = app.signals.get(d.feature) else {
        f.render_widget(
            Paragraph::new("no vector features to plot")
                .block(Block::default().borders(Borders::ALL)),
            area,
        );
        return;
    };
    let len = d.episode.length as usize;
    let data = match &d.data {
        Pending::Loading => {
            let t = title(app, d, len, false, width);
            f.render_widget(Paragraph::new("loading…").block(block(t)), area);
            return;
        }
        Pending::Failed(e) => {
            let t = title(app, d, len, false, width);
            f.render_widget(
                Paragraph::new(Span::styled(e.clone(), th.style(Role::Halt)))
                    .wrap(Wrap { trim: true })
                    .block(block(t)),
                area,
            );
            return;
        }
        Pending::Ready(x) => x,
    };
    let Some(s) = data.column(&feat.key) else {
        let t = title(app, d, len, false, width);
        f.render_widget(
            Paragraph::new(format!("no column '{}' in the data file", feat.key)).block(block(t)),
            area,
        );
        return;
    };
    let len = s.len();
    let mut groups = groups(app, d, data, s);
    let overlay = groups
        .first()
        .is_some_and(|g| g.curves.len() == 2 && d.dim.is_some());
    let outer = block(title(app, d, len, overlay, width));
    let inner = outer.inner(area);
    f.render_widget(outer, area);
    // Too short for a chart per arm: one chart with every curve.
    if groups.len() > 1 && inner.height < MIN_GROUP_ROWS * groups.len() as u16 {
        let mut one = Group {
            header: None,
            curves: vec![],
            legend: vec![],
        };
        for g in groups.drain(..) {
            // The side back on the name (shortened first when the legend is narrow: `l_waist`).
            let side = g.header.and_then(|h| h.strip_suffix(" arm"));
            one.curves.extend(g.curves);
            one.legend.extend(g.legend.into_iter().map(|mut e| {
                if let Some(side) = side {
                    e.label = format!("{side}_{}", e.label);
                }
                e
            }));
        }
        for (i, c) in one.curves.iter_mut().enumerate() {
            c.style = th.style(PALETTE[i % PALETTE.len()]);
            one.legend[i].style = c.style;
        }
        groups.push(one);
    }
    let needs: Vec<usize> = groups
        .iter()
        .map(|g| g.legend.len() + usize::from(g.header.is_some()))
        .collect();
    let rows = group_rows(&needs, inner.height);
    let areas = Layout::default()
        .direction(Direction::Vertical)
        .constraints(rows.iter().map(|&r| Constraint::Length(r)))
        .split(inner);
    let frames = d.plot.frames(d.frame.min(len.saturating_sub(1)), len);
    for (i, (g, &a)) in groups.iter().zip(areas.iter()).enumerate() {
        render_group(f, app, d, g, a, frames.clone(), i + 1 == groups.len());
    }
}

/// One chart (the curves over `frames`, the cursor) with its legend on the right.
fn render_group(
    f: &mut Frame,
    app: &ReviewApp,
    d: &Detail,
    g: &Group,
    area: Rect,
    frames: std::ops::Range<usize>,
    last: bool,
) {
    let th = &app.theme;
    // A legend that fits one line goes above the chart, a longer one in columns beside it.
    let (inline, inline_w) = legend_inline(app, g.header, &g.legend);
    let chart_area = if inline_w <= area.width as usize && area.height >= MIN_GROUP_ROWS {
        f.render_widget(Paragraph::new(inline), Rect { height: 1, ..area });
        Rect {
            y: area.y + 1,
            height: area.height - 1,
            ..area
        }
    } else {
        let rows = (area.height as usize).saturating_sub(usize::from(g.header.is_some()));
        // Half the width for one column; two thirds when the entries need more.
        let max_w = if g.legend.len() > rows {
            area.width as usize * 2 / 3
        } else {
            area.width as usize / 2
        };
        let (legend, legend_w) = legend_lines(app, g.header, &g.legend, rows, max_w);
        let parts = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([Constraint::Min(1), Constraint::Length(legend_w + 1)])
            .split(area);
        let legend_area = Rect {
            x: parts[1].x + 1,
            width: parts[1].width.saturating_sub(1),
            ..parts[1]
        };
        f.render_widget(Paragraph::new(legend), legend_area);
        parts[0]
    };

    let dt = 1.0 / app.fps.max(1.0);
    let (lo_f, hi_f) = if d.plot.y_fit {
        (frames.start, frames.end)
    } else {
        (0, g.curves.first().map(|c| c.series.len()).unwrap_or(0))
    };
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in &g.curves {
        for r in lo_f..hi_f {
            if let Some(v) = c.series.get(r, c.dim).filter(|v| v.is_finite()) {
                lo = lo.min(v as f64);
                hi = hi.max(v as f64);
            }
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        (lo, hi) = (lo - 0.5, hi + 0.5);
    }
    let series: Vec<Vec<(f64, f64)>> = g
        .curves
        .iter()
        .map(|c| {
            frames
                .clone()
                .filter_map(|r| {
                    let v = c.series.get(r, c.dim)? as f64;
                    v.is_finite().then_some((r as f64 * dt, v))
                })
                .collect()
        })
        .collect();
    let t0 = frames.start as f64 * dt;
    let t1 = (frames.end.max(frames.start + 2) - 1) as f64 * dt;
    let t_cur = d.frame as f64 * dt;
    let cursor = vec![(t_cur, lo), (t_cur, hi)];
    let mut sets: Vec<ChartData> = g
        .curves
        .iter()
        .zip(&series)
        .map(|(c, pts)| {
            ChartData::default()
                .marker(c.marker)
                .graph_type(GraphType::Line)
                .style(c.style)
                .data(pts)
        })
        .collect();
    sets.push(
        ChartData::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(th.style(Role::Dim).add_modifier(Modifier::BOLD))
            .data(&cursor),
    );
    let mut x = Axis::default().style(th.style(Role::Dim)).bounds([t0, t1]);
    if last {
        // Start and end (in a narrow chart without the unit), the middle where it fits.
        let unit = if chart_area.width >= 20 { " s" } else { "" };
        let mut labels = vec![Line::from(format!("{}{unit}", fmt_secs(t0)))];
        if chart_area.width >= 36 {
            labels.push(Line::from(format!("{}{unit}", fmt_secs((t0 + t1) / 2.0))));
        }
        labels.push(Line::from(format!("{}{unit}", fmt_secs(t1))));
        x = x.labels(labels);
    }
    let chart = Chart::new(sets)
        .x_axis(x)
        .y_axis(
            Axis::default()
                .style(th.style(Role::Dim))
                .bounds([lo, hi])
                .labels([
                    Line::from(format!("{lo:.2}")),
                    Line::from(format!("{hi:.2}")),
                ]),
        )
        .legend_position(None);
    f.render_widget(chart, chart_area);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn bimanual_names_group_by_arm_without_the_side() {
        let g = arm_groups(&names(&["left_waist", "right_waist", "left.ik", "speed"]));
        assert_eq!(g.len(), 3);
        assert_eq!(
            g[0],
            (
                Some("left arm"),
                vec![(0, "waist".into()), (2, "ik".into())]
            )
        );
        assert_eq!(g[1], (Some("right arm"), vec![(1, "waist".into())]));
        assert_eq!(g[2], (Some("other"), vec![(3, "speed".into())]));
        // One arm only, or no side at all: one group with the names as they are.
        let g = arm_groups(&names(&["left_waist", "leftover", "x"]));
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].0, None);
        assert_eq!(g[0].1[1], (1, "leftover".into()));
    }

    #[test]
    fn each_chart_gets_the_rows_of_its_legend_when_they_fit() {
        // Two arms of 7 joints (a header each) in 18 or 17 rows: every legend whole.
        assert_eq!(group_rows(&[8, 8], 18), vec![8, 10]);
        assert_eq!(group_rows(&[8, 8], 17), vec![8, 9]);
        assert_eq!(group_rows(&[8, 8], 34), vec![16, 18]);
        // Too many lines: rows by the number of lines, every row used.
        let r = group_rows(&[8, 8, 7], 18);
        assert_eq!(r.iter().sum::<u16>(), 18);
        assert!(r[0] >= 5 && r[2] >= 5, "{r:?}");
        assert_eq!(group_rows(&[3], 10), vec![10]);
    }

    #[test]
    fn names_shorten_their_leading_words_first() {
        assert_eq!(shorten("gripper", 9), "gripper");
        assert_eq!(shorten("wrist_rotate", 9), "wr_rotate");
        assert_eq!(shorten("forearm_roll", 9), "fore_roll");
        assert_eq!(shorten("wrist_angle", 9), "wri_angle");
        assert_eq!(shorten("inv_condition", 8), "inv_con…");
        assert_eq!(shorten("shoulder", 4), "sho…");
        for w in 0..14 {
            assert!(shorten("inv_condition", w).chars().count() <= w);
        }
    }

    #[test]
    fn the_legend_wraps_into_columns_within_its_width() {
        // 7 names in 8 rows: one column, names whole.
        let one = LegendShape::new(12, &[6; 7], 8, 23);
        assert_eq!(
            (one.per_col, one.name_w, one.value_w.clone()),
            (7, 12, vec![6])
        );
        assert_eq!(one.width(), 21);
        // 14 names in 8 rows: two columns, names cut to fit 40 cells.
        let two = LegendShape::new(12, &[6; 14], 8, 40);
        assert_eq!((two.per_col, two.name_w), (7, 10));
        assert!(two.width() <= 40);
        // Each column as wide as its own values: flags take one cell.
        let flags = LegendShape::new(13, &[1, 1, 1, 1, 5, 1, 1], 4, 30);
        assert_eq!(flags.value_w, vec![1, 5]);
        assert_eq!(flags.name_w, 8);
        assert!(flags.width() <= 30);
    }
}
