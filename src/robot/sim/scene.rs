//! The simulator's synthetic camera images (640x480 rgb8): an overhead view (`cam_high`) of the table
//! and both arms, where each end effector is a disc that grows with its height and two finger marks
//! whose spacing is the gripper opening; and a wrist view per arm (`cam_{left,right}_wrist`) looking
//! along the tool's approach axis at the textured table, with the two fingers in the foreground.
//! The floor and objects are fixed in the world, so driving the base moves them in every view.
//! Rendering is plain arithmetic on a byte buffer: the textured backgrounds are computed at half
//! resolution and doubled, which keeps a frame around a millisecond (docs/BENCHMARKS.md).

use crate::kinematics::body::{self, Mount};
use crate::kinematics::ArmModel;
use crate::robot::CameraFrame;
use nalgebra::{Vector3, Vector6};
use std::sync::Arc;

pub const WIDTH: u32 = 640;
pub const HEIGHT: u32 = 480;
pub const CAMERAS: [&str; 3] = ["cam_high", "cam_left_wrist", "cam_right_wrist"];

/// Height of the table surface (m, robot frame; the default mounts put the arm bases at z = 0): just
/// below the lowest workspace floor.
pub const TABLE_Z: f64 = -0.07;

/// What the cameras see: a copy of the simulation at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneState {
    pub t: f64,
    pub q: [[f64; 6]; 2],
    pub gripper: [f64; 2],
    /// Base odometry pose (x, y, theta) in the world.
    pub base: [f64; 3],
}

/// Base, shoulder, elbow, wrist centre and EE positions (arm frame): `kinematics::body`'s points as a
/// polyline for drawing.
pub fn arm_points(model: &ArmModel, q: &[f64; 6]) -> [[f64; 3]; 5] {
    let p = body::arm_points(model, q, model.gripper.closed);
    [p.base, p.shoulder, p.elbow, p.wrist, p.ee]
}

/// Colour of the world plane at (x, y): a grey tiled floor, a wooden table in front of the robot's
/// start pose, and a few objects on it.
fn world_color(x: f64, y: f64) -> [u8; 3] {
    // Objects first (they sit on the table).
    let dx = x - 0.42;
    let dy = y - 0.12;
    if dx.abs() < 0.03 && dy.abs() < 0.03 {
        return [200, 40, 40]; // red cube
    }
    let (cx, cy) = (x - 0.38, y + 0.16);
    if cx * cx + cy * cy < 0.035 * 0.035 {
        return [40, 80, 210]; // blue cup
    }
    if (x - 0.52).abs() < 0.02 && (y + 0.40).abs() < 0.09 {
        return [40, 160, 70]; // green tube rack
    }
    if (0.15..1.35).contains(&x) && (-0.9..0.9).contains(&y) {
        // Planks 5 cm wide, alternating shade (cheap: no trigonometry per pixel).
        let plank = ((y * 20.0).floor() as i64 & 1) as u8;
        return [176 - 10 * plank, 138 - 8 * plank, 96 - 6 * plank];
    }
    let tile = ((x * 5.0).floor() as i64 + (y * 5.0).floor() as i64) & 1 == 0;
    if tile {
        [120, 120, 124]
    } else {
        [96, 96, 100]
    }
}

/// Robot frame -> world frame through the base pose.
fn to_world(base: &[f64; 3], x: f64, y: f64) -> (f64, f64) {
    let (s, c) = base[2].sin_cos();
    (base[0] + c * x - s * y, base[1] + s * x + c * y)
}

const ARM_COLOR: [[u8; 3]; 2] = [[70, 130, 230], [235, 150, 50]];
/// Top view: pixels per metre and the robot-frame x at the bottom row.
const TOP_SCALE: f64 = 480.0;
const TOP_X0: f64 = -0.30;

pub struct SceneRenderer {
    model: ArmModel,
    /// Where each arm's base sits on the robot (left, right).
    mounts: [Mount; 2],
}

impl SceneRenderer {
    /// The arms on the default mounts (the teleop config's `[mounts]` defaults).
    pub fn new(model: &ArmModel) -> Self {
        Self::with_mounts(model, crate::teleop::config::MountsConfig::default().both())
    }

    pub fn with_mounts(model: &ArmModel, mounts: [Mount; 2]) -> Self {
        SceneRenderer {
            model: model.clone(),
            mounts,
        }
    }

    /// Top-view pixel of a point given in arm `side`'s base frame.
    fn top_pixel(&self, p: [f64; 3], side: usize) -> (f64, f64) {
        let r = self.mounts[side].to_robot(p);
        (
            WIDTH as f64 / 2.0 - r[1] * TOP_SCALE,
            HEIGHT as f64 - (r[0] - TOP_X0) * TOP_SCALE,
        )
    }

    /// All three cameras, in `CAMERAS` order.
    pub fn render_all(&self, s: &SceneState, seq: u64) -> Vec<Arc<CameraFrame>> {
        let frame = |camera: &str, rgb: Vec<u8>| {
            Arc::new(CameraFrame {
                camera: camera.to_string(),
                width: WIDTH,
                height: HEIGHT,
                rgb: Arc::new(rgb),
                stamp: s.t,
                seq,
            })
        };
        vec![
            frame(CAMERAS[0], self.render_top(s)),
            frame(CAMERAS[1], self.render_wrist(s, 0)),
            frame(CAMERAS[2], self.render_wrist(s, 1)),
        ]
    }

    pub fn render_top(&self, s: &SceneState) -> Vec<u8> {
        let mut img = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
        // Background at half resolution: pixel centre -> robot frame -> world, an affine map worked
        // out once per frame.
        let (sn, cs) = s.base[2].sin_cos();
        for by in 0..HEIGHT / 2 {
            let x = TOP_X0 + (HEIGHT as f64 - (2 * by) as f64 - 1.0) / TOP_SCALE;
            let (rx, ry) = to_world(&s.base, x, 0.0);
            for bx in 0..WIDTH / 2 {
                let y = (WIDTH as f64 / 2.0 - (2 * bx) as f64 - 1.0) / TOP_SCALE;
                fill2x2(&mut img, bx, by, world_color(rx - sn * y, ry + cs * y));
            }
            double_row(&mut img, by);
        }
        for (side, &color) in ARM_COLOR.iter().enumerate() {
            let pts = arm_points(&self.model, &s.q[side]);
            let px: Vec<(f64, f64)> = pts.iter().map(|p| self.top_pixel(*p, side)).collect();
            // The mount, then links shaded by height (brighter is higher).
            disc(&mut img, px[0], 12.0, [40, 40, 45]);
            for k in 0..4 {
                let z = 0.5 * (pts[k][2] + pts[k + 1][2]);
                let shade = (0.55 + 1.2 * z).clamp(0.35, 1.2);
                let c = color.map(|v| (v as f64 * shade).min(255.0) as u8);
                line(&mut img, px[k], px[k + 1], 4.0, c);
            }
            // End effector: a disc whose size is its height, fingers as far apart as the gripper is open.
            let ee = pts[4];
            let r = (8.0 + 30.0 * (ee[2] - TABLE_Z)).clamp(4.0, 30.0);
            disc(&mut img, px[4], r, [235, 235, 235]);
            disc(&mut img, px[4], r * 0.55, color);
            let open = self
                .model
                .gripper
                .normalise(s.gripper[side])
                .clamp(0.0, 1.0);
            let t = self.model.fk(&Vector6::from_column_slice(&s.q[side]));
            let (ty_x, ty_y) = (t[(0, 1)], t[(1, 1)]); // arm frame; top_pixel mounts it
            let half = 0.012 + 0.045 * open;
            let finger = [
                (60.0 + 170.0 * (1.0 - open)) as u8,
                (60.0 + 170.0 * open) as u8,
                60,
            ];
            for sign in [-1.0, 1.0] {
                let p = [
                    ee[0] + sign * half * ty_x,
                    ee[1] + sign * half * ty_y,
                    ee[2],
                ];
                let q = self.top_pixel(p, side);
                disc(&mut img, q, 5.0, finger);
            }
        }
        img
    }

    pub fn render_wrist(&self, s: &SceneState, side: usize) -> Vec<u8> {
        let mut img = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
        let t = self.model.fk(&Vector6::from_column_slice(&s.q[side]));
        // The tool frame in the robot frame: the mount turns it about z and shifts it.
        let mount = &self.mounts[side];
        let (ms, mc) = mount.yaw.sin_cos();
        let col = |c: usize| {
            let (x, y) = (t[(0, c)], t[(1, c)]);
            Vector3::new(mc * x - ms * y, ms * x + mc * y, t[(2, c)])
        };
        let (tx, ty, tz) = (col(0), col(1), col(2));
        let at = mount.to_robot([t[(0, 3)], t[(1, 3)], t[(2, 3)]]);
        let mut centre = Vector3::new(at[0], at[1], at[2]);
        // Mounted on top of the gripper, looking forward and down at the fingers and the table.
        centre += -0.03 * tx + 0.06 * tz;
        let fwd = (tx - 0.9 * tz).normalize();
        let right = -ty;
        let down = fwd.cross(&right).normalize();
        // Half resolution: 320x240 with a 90° horizontal field of view.
        let (w2, h2) = (WIDTH / 2, HEIGHT / 2);
        let f = w2 as f64 / 2.0;
        let depth = centre.z - TABLE_Z;
        // Everything into the world frame once (the base pose is a rotation about z plus a shift),
        // so the per-pixel work is a few multiply-adds and one division.
        let (sn, cs) = s.base[2].sin_cos();
        let rot = |v: Vector3<f64>| [cs * v.x - sn * v.y, sn * v.x + cs * v.y, v.z];
        let (wcx, wcy) = to_world(&s.base, centre.x, centre.y);
        let (fw, dn, rt) = (rot(fwd), rot(down), rot(right));
        for by in 0..h2 {
            let vy = (by as f64 + 0.5 - h2 as f64 / 2.0) / f;
            let row = [fw[0] + vy * dn[0], fw[1] + vy * dn[1], fw[2] + vy * dn[2]];
            for bx in 0..w2 {
                let ux = (bx as f64 + 0.5 - w2 as f64 / 2.0) / f;
                let dz = row[2] + ux * rt[2];
                let c = if dz < -1e-6 {
                    let k = depth / -dz;
                    let wx = wcx + k * (row[0] + ux * rt[0]);
                    let wy = wcy + k * (row[1] + ux * rt[1]);
                    let c = world_color(wx, wy);
                    // Fog with distance along the ray (|d| ≥ 1, so k is a cheap stand-in for the
                    // range), so height reads from brightness too.
                    let fog = (k * 0.4).min(0.7);
                    let haze = 200.0 * fog;
                    c.map(|v| (v as f64 * (1.0 - fog) + haze) as u8)
                } else {
                    let g = (190.0 - 60.0 * dz.min(1.0)) as u8;
                    [g, g, g.saturating_add(20)]
                };
                fill2x2(&mut img, bx, by, c);
            }
            double_row(&mut img, by);
        }
        // The fingers in the foreground, as far apart as the gripper is open.
        let open = self
            .model
            .gripper
            .normalise(s.gripper[side])
            .clamp(0.0, 1.0);
        let gap = 30.0 + 260.0 * open;
        let cx = WIDTH as f64 / 2.0;
        for x0 in [cx - gap / 2.0 - 70.0, cx + gap / 2.0] {
            rect(&mut img, x0 as i64, 330, 70, 150, [45, 45, 50]);
            rect(&mut img, x0 as i64 + 8, 338, 54, 6, ARM_COLOR[side]);
        }
        img
    }
}

/// Write one half-resolution pixel as two full-resolution pixels of row `2·by` (the row is doubled
/// downward by `double_row` once it is complete).
#[inline]
fn fill2x2(img: &mut [u8], bx: u32, by: u32, c: [u8; 3]) {
    let i = ((2 * by as usize) * WIDTH as usize + 2 * bx as usize) * 3;
    if let Some(px) = img.get_mut(i..i + 6) {
        px.copy_from_slice(&[c[0], c[1], c[2], c[0], c[1], c[2]]);
    }
}

/// Copy full-resolution row `2·by` onto row `2·by + 1`.
fn double_row(img: &mut [u8], by: u32) {
    let row = WIDTH as usize * 3;
    let start = 2 * by as usize * row;
    if start + 2 * row <= img.len() {
        img.copy_within(start..start + row, start + row);
    }
}

fn rect(img: &mut [u8], x0: i64, y0: i64, w: i64, h: i64, c: [u8; 3]) {
    let (iw, ih) = (WIDTH as i64, HEIGHT as i64);
    for y in y0.max(0)..(y0 + h).min(ih) {
        for x in x0.max(0)..(x0 + w).min(iw) {
            let i = ((y * iw + x) * 3) as usize;
            img[i..i + 3].copy_from_slice(&c);
        }
    }
}

fn disc(img: &mut [u8], (cx, cy): (f64, f64), r: f64, c: [u8; 3]) {
    let (iw, ih) = (WIDTH as i64, HEIGHT as i64);
    let (x0, x1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
    let (y0, y1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
    for y in y0.max(0)..=y1.min(ih - 1) {
        for x in x0.max(0)..=x1.min(iw - 1) {
            let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
            if dx * dx + dy * dy <= r * r {
                let i = ((y * iw + x) * 3) as usize;
                img[i..i + 3].copy_from_slice(&c);
            }
        }
    }
}

fn line(img: &mut [u8], a: (f64, f64), b: (f64, f64), half_width: f64, c: [u8; 3]) {
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    let n = (len / 2.0).ceil().max(1.0) as usize;
    for k in 0..=n {
        let s = k as f64 / n as f64;
        let p = (a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1));
        let hw = half_width as i64;
        rect(
            img,
            p.0 as i64 - hw,
            p.1 as i64 - hw,
            2 * hw + 1,
            2 * hw + 1,
            c,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(model: &ArmModel) -> SceneState {
        SceneState {
            t: 0.0,
            q: [model.poses.home; 2],
            gripper: [model.gripper.open, model.gripper.closed],
            base: [0.0; 3],
        }
    }

    #[test]
    fn arm_points_end_at_the_fk_position() {
        let m = ArmModel::vx300s();
        let q = [0.3, -0.5, 0.7, 0.2, -0.4, 0.1];
        let p = arm_points(&m, &q);
        let t = m.fk(&Vector6::from_column_slice(&q));
        for i in 0..3 {
            assert!((p[4][i] - t[(i, 3)]).abs() < 1e-12);
        }
        // At zero the points are the joint axes of the description.
        let p0 = arm_points(&m, &[0.0; 6]);
        assert!((p0[1][2] - 0.12705).abs() < 1e-12);
        assert!((p0[3][0] - 0.35955).abs() < 1e-12 && (p0[3][2] - 0.42705).abs() < 1e-12);
    }

    /// Count pixels of the arm's EE marker colour around where the EE should appear.
    fn marker_pixels(img: &[u8], at: (f64, f64), c: [u8; 3]) -> usize {
        let mut n = 0;
        for y in (at.1 as i64 - 6)..=(at.1 as i64 + 6) {
            for x in (at.0 as i64 - 6)..=(at.0 as i64 + 6) {
                if x < 0 || y < 0 || x >= WIDTH as i64 || y >= HEIGHT as i64 {
                    continue;
                }
                let i = ((y * WIDTH as i64 + x) * 3) as usize;
                if img[i..i + 3] == c {
                    n += 1;
                }
            }
        }
        n
    }

    #[test]
    fn the_top_view_shows_each_ee_where_it_is() {
        let m = ArmModel::vx300s();
        let r = SceneRenderer::new(&m);
        let mut s = state(&m);
        s.q[1][0] = 0.5; // right arm swung left by its waist
        let img = r.render_top(&s);
        assert_eq!(img.len(), (WIDTH * HEIGHT * 3) as usize);
        for (side, q) in s.q.iter().enumerate() {
            let ee = arm_points(&m, q)[4];
            let px = r.top_pixel(ee, side);
            assert!(
                marker_pixels(&img, px, ARM_COLOR[side]) > 50,
                "arm {side} EE marker missing at {px:?}"
            );
        }
        // Moving the arm moves the marker: the old place no longer shows it.
        let old = r.top_pixel(arm_points(&m, &s.q[1])[4], 1);
        s.q[1][0] = -0.5;
        let img = r.render_top(&s);
        assert!(marker_pixels(&img, old, ARM_COLOR[1]) < 10);
    }

    #[test]
    fn the_top_view_draws_each_arm_on_its_mount_including_yaw() {
        let m = ArmModel::vx300s();
        let s = state(&m);
        // The left arm turned to face +y, its base at x = 0.2 on the centre line.
        let mut mounts = crate::teleop::config::MountsConfig::default().both();
        mounts[0] = Mount {
            xyz: [0.2, 0.0, 0.0],
            yaw: std::f64::consts::FRAC_PI_2,
        };
        let img = SceneRenderer::with_mounts(&m, mounts).render_top(&s);
        // Home EE (0.2585, 0, 0.306) in the arm frame is (0.2, 0.2585) in the robot frame: pixel
        // column 320 − 0.2585·480, row 480 − (0.2 + 0.30)·480.
        let want = (320.0 - 0.2585 * TOP_SCALE, 480.0 - 0.5 * TOP_SCALE);
        assert!(
            marker_pixels(&img, want, ARM_COLOR[0]) > 50,
            "not at {want:?}"
        );
        let default = SceneRenderer::new(&m);
        let old = default.top_pixel(arm_points(&m, &s.q[0])[4], 0);
        assert!(marker_pixels(&img, old, ARM_COLOR[0]) < 10);
        assert!(marker_pixels(&default.render_top(&s), old, ARM_COLOR[0]) > 50);
    }

    #[test]
    fn the_wrist_view_shows_the_gripper_opening() {
        let m = ArmModel::vx300s();
        let r = SceneRenderer::new(&m);
        let s = state(&m);
        // Left open, right closed: the space between the two dark fingers on row 400.
        let gap = |img: &[u8]| {
            let y = 400usize;
            let dark = |x: usize| {
                let i = (y * WIDTH as usize + x) * 3;
                img[i..i + 3] == [45, 45, 50]
            };
            let c = WIDTH as usize / 2;
            let left = (0..c).rev().find(|&x| dark(x)).unwrap_or(0);
            let right = (c..WIDTH as usize)
                .find(|&x| dark(x))
                .unwrap_or(WIDTH as usize);
            right - left
        };
        let open = gap(&r.render_wrist(&s, 0));
        let closed = gap(&r.render_wrist(&s, 1));
        assert!(open > closed + 100, "open {open} closed {closed}");
    }

    #[test]
    fn driving_the_base_moves_the_world_in_the_views() {
        let m = ArmModel::vx300s();
        let r = SceneRenderer::new(&m);
        let s = state(&m);
        let mut moved = s;
        moved.base = [0.2, 0.0, 0.3];
        assert_ne!(r.render_top(&s), r.render_top(&moved));
        assert_ne!(r.render_wrist(&s, 0), r.render_wrist(&moved, 0));
    }
}
