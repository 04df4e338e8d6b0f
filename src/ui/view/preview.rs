//! The camera preview row: each camera's newest thumbnail (`runtime::preview`, made off the loop) as
//! half blocks, one terminal cell showing two pixels (the upper half block in the upper pixel's colour
//! on the lower pixel's colour). Pure rendering; the pixels are the only colours not from the theme.

use super::*;
use crate::runtime::preview::Thumbnail;
use ratatui::buffer::Buffer;
use ratatui::style::Color;

/// Terminal rows of the preview row (its border and the images).
pub const PREVIEW_ROWS: u16 = 9;
/// The preview needs at least this many terminal rows (below, the episode list and messages would
/// have no room): at 80x24 it is hidden and the Messages panel says so.
pub const PREVIEW_MIN_H: u16 = 36;

/// The thumbnail size (pixels) the console has room for, `None` when the preview is off, there are no
/// cameras, or the terminal is too small. The run loop asks the preview thread for this size.
pub fn preview_size(c: &Console, area: Rect) -> Option<(u32, u32)> {
    let n = c.camera_sizes.len() as u32;
    if !c.show_preview || n == 0 || area.height < PREVIEW_MIN_H {
        return None;
    }
    let h_px = 2 * (PREVIEW_ROWS as u32 - 2);
    let (sw, sh) = c.camera_sizes[0];
    let natural = (h_px * sw / sh.max(1)).max(1);
    // Each thumbnail in a box of its own (2 border columns), side by side above the episode list
    // (the left half: the messages keep their whole height).
    let fit = (area.width as u32 / 2 / n).saturating_sub(2);
    let w_px = natural.min(fit);
    (w_px >= 4).then_some((w_px, h_px))
}

/// The preview is wanted but the terminal has no room for it.
pub fn preview_no_room(c: &Console, area: Rect) -> bool {
    c.show_preview && !c.camera_sizes.is_empty() && preview_size(c, area).is_none()
}

pub(super) fn draw_preview(frame: &mut Frame, r: Rect, c: &Console, size: (u32, u32)) {
    let t = &c.theme;
    let w_cells = size.0 as u16 + 2;
    let thumbs: &[Thumbnail] = c.previews.as_deref().map_or(&[], |p| p.as_slice());
    let mut x = r.x;
    for (i, _) in c.camera_sizes.iter().enumerate() {
        if x + w_cells > r.x + r.width {
            break;
        }
        let cell = Rect::new(x, r.y, w_cells, r.height);
        let thumb = thumbs.get(i);
        let name = thumb.map_or_else(|| format!("camera {i}"), |t| t.camera.clone());
        let block = panel(
            t,
            Line::from(title(t, &ellipsize(&name, size.0 as usize))),
            false,
        );
        let inner = block.inner(cell);
        frame.render_widget(block, cell);
        match thumb {
            Some(th) => half_blocks(frame.buffer_mut(), inner, th),
            None => frame.render_widget(Paragraph::new(styled(t, Role::Dim, "waiting…")), inner),
        }
        x += w_cells;
    }
    // Beside the images: what this is and how to hide it.
    let rest = Rect::new(x, r.y, (r.x + r.width).saturating_sub(x), r.height);
    if rest.width >= 12 {
        let mut lines = vec![Line::from(styled(t, Role::Dim, "cameras, ≤ 5 Hz"))];
        if let Some(k) = c.keymap.key_label(Context::Teleop, &Action::TogglePreview) {
            lines.push(Line::from(vec![
                styled(t, Role::Key, k),
                styled(t, Role::Dim, " hides"),
            ]));
        }
        frame.render_widget(
            Paragraph::new(lines),
            rest.inner(ratatui::layout::Margin::new(1, 1)),
        );
    }
}

/// `th` into `r`, nearest pixel per half cell (the thumbnail may be of the size asked a moment ago).
fn half_blocks(buf: &mut Buffer, r: Rect, th: &Thumbnail) {
    let (tw, thh) = (th.width as usize, th.height as usize);
    if tw == 0 || thh == 0 || th.rgb.len() != tw * thh || r.width == 0 || r.height == 0 {
        return;
    }
    let (cols, px_rows) = (r.width as usize, 2 * r.height as usize);
    let px = |x: usize, y: usize| {
        let p = th.rgb[(y * thh / px_rows) * tw + x * tw / cols];
        Color::Rgb(p[0], p[1], p[2])
    };
    for cy in 0..r.height as usize {
        for cx in 0..cols {
            if let Some(cell) = buf.cell_mut((r.x + cx as u16, r.y + cy as u16)) {
                cell.set_symbol("▀")
                    .set_fg(px(cx, 2 * cy))
                    .set_bg(px(cx, 2 * cy + 1));
            }
        }
    }
}
