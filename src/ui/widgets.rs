//! Small building blocks shared by the console and review screens: themed blocks, text gauges,
//! key-hint lines, text fitting (ellipsize, wrap) and overlay placement. They take a `Theme` and ask it
//! for roles; no colour literals.

use super::theme::{Role, Theme};
use ratatui::layout::Rect;
use ratatui::style::Style;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, BorderType};

/// A bordered panel; `focused` uses the focus border.
pub fn panel<'a>(theme: &Theme, title: Line<'a>, focused: bool) -> Block<'a> {
    Block::bordered()
        .border_type(BorderType::Plain)
        .border_style(theme.style(if focused {
            Role::BorderFocus
        } else {
            Role::Border
        }))
        .title(title)
}

/// A panel title in the title role, padded with spaces.
pub fn title<'a>(theme: &Theme, text: &str) -> Span<'a> {
    Span::styled(format!(" {text} "), theme.style(Role::Title))
}

/// A horizontal bar of `width` cells filled to `frac` (0..1), in `fill`, on the gauge track.
pub fn bar<'a>(theme: &Theme, frac: f64, width: usize, fill: Role) -> Vec<Span<'a>> {
    let frac = if frac.is_finite() {
        frac.clamp(0.0, 1.0)
    } else {
        0.0
    };
    // Eighth blocks give sub-cell resolution, so a small margin still shows as non-empty.
    const PARTS: [&str; 8] = ["", "▏", "▎", "▍", "▌", "▋", "▊", "▉"];
    let eighths = (frac * (width * 8) as f64).round() as usize;
    let full = eighths / 8;
    let part = eighths % 8;
    let mut filled = "█".repeat(full.min(width));
    if full < width && part > 0 {
        filled.push_str(PARTS[part]);
    }
    let used = full + usize::from(full < width && part > 0);
    let track = "·".repeat(width.saturating_sub(used));
    vec![
        Span::styled(filled, theme.style(fill)),
        Span::styled(track, theme.style(Role::GaugeTrack)),
    ]
}

/// `key desc` pairs for a footer, separated by two spaces, fitted to `width` (later hints dropped).
pub fn hints<'a>(theme: &Theme, pairs: &[(String, String)], width: usize) -> Line<'a> {
    let mut spans = Vec::new();
    let mut used = 0;
    for (k, d) in pairs {
        let len = k.chars().count() + 1 + d.chars().count() + 2;
        if used + len > width {
            break;
        }
        spans.push(Span::styled(k.clone(), theme.style(Role::Key)));
        spans.push(Span::styled(format!(" {d}  "), theme.style(Role::Dim)));
        used += len;
    }
    Line::from(spans)
}

/// Style for a value with thresholds: `halt` at or below `halt_at`, `warn` below `warn_at`, else `ok`.
pub fn margin_role(margin: f64, warn_at: f64, halt_at: f64) -> Role {
    if !margin.is_finite() || margin <= halt_at {
        Role::Halt
    } else if margin < warn_at {
        Role::Warn
    } else {
        Role::Ok
    }
}

pub fn gauge_role(r: Role) -> Role {
    match r {
        Role::Halt => Role::GaugeHalt,
        Role::Warn => Role::GaugeWarn,
        _ => Role::Gauge,
    }
}

pub fn styled<'a>(theme: &Theme, role: Role, text: impl Into<String>) -> Span<'a> {
    Span::styled(text.into(), theme.style(role))
}

pub fn plain<'a>(text: impl Into<String>) -> Span<'a> {
    Span::styled(text.into(), Style::default())
}

/// Width of a line in characters.
pub fn line_width(spans: &[Span]) -> usize {
    spans.iter().map(|s| s.content.chars().count()).sum()
}

/// Cut `text` to `w` characters, marking the cut with "…".
pub fn ellipsize(text: &str, w: usize) -> String {
    if text.chars().count() <= w {
        return text.to_string();
    }
    let mut s: String = text.chars().take(w.saturating_sub(1)).collect();
    s.push('…');
    s
}

/// Split `text` into rows of at most `w` characters, continuation rows indented by `indent`.
pub fn wrap_rows(text: &str, w: usize, indent: usize) -> Vec<String> {
    let w = w.max(indent + 8);
    let mut rows = Vec::new();
    let mut cur = String::new();
    for word in text.split(' ') {
        let limit = if rows.is_empty() { w } else { w - indent };
        let needed = cur.chars().count() + usize::from(!cur.is_empty()) + word.chars().count();
        if needed > limit && !cur.is_empty() {
            rows.push(std::mem::take(&mut cur));
        }
        let limit = if rows.is_empty() { w } else { w - indent };
        let mut word = word.to_string();
        while word.chars().count() > limit {
            let head: String = word.chars().take(limit).collect();
            word = word.chars().skip(limit).collect();
            if !cur.is_empty() {
                rows.push(std::mem::take(&mut cur));
            }
            rows.push(head);
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(&word);
    }
    if !cur.is_empty() || rows.is_empty() {
        rows.push(cur);
    }
    rows.into_iter()
        .enumerate()
        .map(|(i, r)| {
            if i == 0 {
                r
            } else {
                format!("{}{r}", " ".repeat(indent))
            }
        })
        .collect()
}

/// A `w`×`h` box centred in `area` (clipped to it), for overlays.
pub fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect {
        x: area.x + (area.width - w) / 2,
        y: area.y + (area.height - h) / 2,
        width: w,
        height: h,
    }
}
