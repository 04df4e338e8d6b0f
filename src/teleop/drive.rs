//! Drive mode (SPEC §6 "Driving", G4 §4.2.2): the base from the hands. Two mappings, both pure:
//! the *thumbs-up* gesture (tilt forward/back drives, turning the fist about vertical since Drive was
//! entered turns) and the *stencil*, a printed control board calibrated with 7 points (centre and the
//! four outer bounds with the hand, the two turn spots with the foot): a black centre (nothing), grey
//! bands (one axis), white corners (both). The base is differential: the board's left/right turns it,
//! and a foot on a turn spot turns it in place. Every command then passes [`Persistence`] (0.3 s
//! before the base moves) and the step's base chain (deadman, limits, zero on release). No I/O.

use super::config::{DriveConfig, DriveHand, DriveMapping, TeleopConfig};
use super::tracker::{hand_of, HandPose};
use super::types::*;
use nalgebra::{Matrix3, Vector3};

/// A drive command as fractions of full speed (−1..1): forward and turn-left positive.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriveCommand {
    pub v: f64,
    pub w: f64,
}

/// `sign(a)·clamp((|a| − dead)/(full − dead), 0, 1)`: nothing inside the deadband, full at `full`.
pub fn shape(a: f64, dead: f64, full: f64) -> f64 {
    if !a.is_finite() {
        return 0.0;
    }
    a.signum() * ((a.abs() - dead) / (full - dead)).clamp(0.0, 1.0)
}

/// The fist's heading (rad) for the thumbs-up turn: the hand frame's x axis about robot z.
pub fn heading(hand: &HandPose) -> f64 {
    let x = hand.r.column(0);
    x[1].atan2(x[0])
}

/// Wraps an angle into (−π, π].
fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a.rem_euclid(t);
    if w > std::f64::consts::PI {
        w - t
    } else {
        w
    }
}

/// Thumbs-up (SPEC §6): `up` is the thumb direction (normalize(p_thumb − p_index) for a sensor pair,
/// the body's z axis for one rigid body), robot frame. Forward/back from its x projection (the tilt
/// from vertical towards +x), turning from the fist's heading relative to `heading0` (taken when Drive
/// was entered). `Err` when the hand is not a thumbs-up (tilted more than 75° from vertical).
pub fn thumbs_up(
    up: &Vector3<f64>,
    heading_now: f64,
    heading0: f64,
    cfg: &DriveConfig,
) -> Result<DriveCommand, &'static str> {
    let n = up.norm();
    if !(n > 1e-6) {
        return Err("no thumb direction");
    }
    let d = up / n;
    if d[2] < 75f64.to_radians().cos() {
        return Err("not a thumbs-up: point the thumb up");
    }
    let tilt = d[0].clamp(-1.0, 1.0).asin().to_degrees();
    let yaw = wrap(heading_now - heading0).to_degrees();
    Ok(DriveCommand {
        v: shape(tilt, cfg.tilt_deadband_deg, cfg.tilt_full_deg),
        w: shape(yaw, cfg.yaw_deadband_deg, cfg.yaw_full_deg),
    })
}

/// A calibrated stencil: its plane and the linear functions of its two axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stencil {
    centre: Vector3<f64>,
    /// Unit normal (up, when the board lies flat with forward away from the operator).
    normal: Vector3<f64>,
    /// In-plane unit axes: forward, and left.
    forward: Vector3<f64>,
    left: Vector3<f64>,
    /// Half-axis lengths from the centre to each outer bound (m).
    len_forward: f64,
    len_back: f64,
    len_left: f64,
    len_right: f64,
    turn_left: Vector3<f64>,
    turn_right: Vector3<f64>,
}

/// What the stencil says for one fingertip (and foot) position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StencilReading {
    pub zone: StencilZone,
    pub command: DriveCommand,
    /// The fingertip's height above the board (m).
    pub height: f64,
}

impl Stencil {
    /// Builds the stencil from its 7 calibration points (`STENCIL_POINTS` order), refusing a
    /// calibration that cannot be a board, with what to redo.
    pub fn from_points(p: &StencilPoints, tolerance: f64) -> Result<Stencil, String> {
        let v = |i: usize| Vector3::from(p.points[i]);
        let (c, f, b, l, r) = (v(0), v(1), v(2), v(3), v(4));
        if p.points.iter().flatten().any(|x| !x.is_finite()) {
            return Err("a point is not a finite number; calibrate again".into());
        }
        let fb = f - b;
        let lr = l - r;
        if fb.norm() < 0.05 {
            return Err(format!(
                "the forward and back bounds are {:.0} mm apart: point at the board's far and near edges",
                fb.norm() * 1000.0
            ));
        }
        if lr.norm() < 0.05 {
            return Err(format!(
                "the left and right bounds are {:.0} mm apart: point at the board's left and right edges",
                lr.norm() * 1000.0
            ));
        }
        let cos = fb.dot(&lr) / (fb.norm() * lr.norm());
        if cos.abs() > 0.5 {
            return Err(format!(
                "the forward–back and left–right axes are {:.0}° apart, not about 90°: point at the edges' middles",
                cos.clamp(-1.0, 1.0).acos().to_degrees()
            ));
        }
        let normal = fb.cross(&lr).normalize();
        let forward = fb.normalize();
        let left = normal.cross(&forward);
        for (i, q) in [c, f, b, l, r].iter().enumerate() {
            let h = (q - c).dot(&normal);
            if h.abs() > tolerance {
                return Err(format!(
                    "{} lies {:.0} mm off the board's plane: touch the board at every point",
                    super::types::STENCIL_POINTS[i],
                    h.abs() * 1000.0
                ));
            }
        }
        let len_forward = (f - c).dot(&forward);
        let len_back = (c - b).dot(&forward);
        let len_left = (l - c).dot(&left);
        let len_right = (c - r).dot(&left);
        for (name, len) in [
            ("forward", len_forward),
            ("back", len_back),
            ("left", len_left),
            ("right", len_right),
        ] {
            if len < 0.02 {
                return Err(format!(
                    "the {name} bound is {:.0} mm from the centre on its side: take the centre first, then each edge",
                    len * 1000.0
                ));
            }
        }
        let (tl, tr) = (v(5), v(6));
        let horizontal = |a: Vector3<f64>| Vector3::new(a[0], a[1], 0.0);
        if horizontal(tl - tr).norm() < 0.15 {
            return Err(
                "the two turn spots are less than 15 cm apart: put the foot on each spot".into(),
            );
        }
        Ok(Stencil {
            centre: c,
            normal,
            forward,
            left,
            len_forward,
            len_back,
            len_left,
            len_right,
            turn_left: tl,
            turn_right: tr,
        })
    }

    /// The command for a fingertip at `tip` (and a foot at `foot`, when healthy). Off the board's
    /// plane (farther than `plane_tolerance_m`) the hand commands nothing; a foot on a turn spot
    /// (within `foot_spot_radius_m` horizontally, and on the floor: within 3 cm of the spot's height)
    /// turns at full rate whatever the hand's turn.
    pub fn read(
        &self,
        tip: &Vector3<f64>,
        foot: Option<&Vector3<f64>>,
        cfg: &DriveConfig,
    ) -> StencilReading {
        let rel = tip - self.centre;
        let height = rel.dot(&self.normal);
        let along = |x: f64, pos: f64, neg: f64| {
            if x >= 0.0 {
                (x / pos).min(1.0)
            } else {
                (x / neg).max(-1.0)
            }
        };
        let sx = along(rel.dot(&self.forward), self.len_forward, self.len_back);
        let sy = along(rel.dot(&self.left), self.len_left, self.len_right);
        let cf = cfg.centre_fraction;
        let (zone, mut command) = if height.abs() > cfg.plane_tolerance_m {
            (StencilZone::Off, DriveCommand::default())
        } else {
            let zone = match (sx.abs() > cf, sy.abs() > cf) {
                (false, false) => StencilZone::Centre,
                (true, true) => StencilZone::Corner,
                _ => StencilZone::Band,
            };
            (
                zone,
                DriveCommand {
                    v: shape(sx, cf, 1.0),
                    w: shape(sy, cf, 1.0),
                },
            )
        };
        if let Some(foot) = foot {
            let on = |spot: &Vector3<f64>| {
                let d = foot - spot;
                (d[0] * d[0] + d[1] * d[1]).sqrt() <= cfg.foot_spot_radius_m && d[2].abs() <= 0.03
            };
            if on(&self.turn_left) {
                command.w = 1.0;
            } else if on(&self.turn_right) {
                command.w = -1.0;
            }
        }
        StencilReading {
            zone,
            command,
            height,
        }
    }
}

/// The 0.3 s persistence of SPEC §6: a command passes only after its direction (the signs of v and
/// w) has held that long; any change of direction starts the wait again, and no command (the
/// centre) passes nothing.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Persistence {
    sig: (i8, i8),
    held_s: f64,
}

fn sign(x: f64) -> i8 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

impl Persistence {
    /// Advances by `dt` with this tick's command; returns the command when it has persisted, else zero,
    /// and how long it has held.
    pub fn gate(&mut self, cmd: DriveCommand, dt: f64, need_s: f64) -> (DriveCommand, f64) {
        let sig = (sign(cmd.v), sign(cmd.w));
        if sig != self.sig {
            *self = Persistence { sig, held_s: 0.0 };
        } else {
            self.held_s += dt;
        }
        // A hair of slack so 15 ticks of 0.02 s pass a 0.3 s gate despite rounding.
        if sig != (0, 0) && self.held_s + 1e-9 >= need_s {
            (cmd, self.held_s)
        } else {
            (DriveCommand::default(), self.held_s)
        }
    }

    pub fn reset(&mut self) {
        *self = Persistence::default();
    }
}

/// The driving hand's side.
pub fn drive_side(cfg: &DriveConfig) -> Side {
    match cfg.hand {
        DriveHand::Left => Side::Left,
        DriveHand::Right => Side::Right,
    }
}

/// The fingertip of a hand: the index sensor of a pair (the midpoint plus half the pinch along ŷ),
/// the body itself for one rigid body.
pub fn fingertip(hand: &HandPose) -> Vector3<f64> {
    match hand.pinch {
        Some(d) => hand.p + hand.r.column(1) * (d / 2.0),
        None => hand.p,
    }
}

/// The thumb direction of a thumbs-up: normalize(p_thumb − p_index) = −ŷ for a pair, the body's z
/// axis for one rigid body.
pub fn thumb_direction(hand: &HandPose) -> Vector3<f64> {
    match hand.pinch {
        Some(_) => -hand.r.column(1).into_owned(),
        None => hand.r.column(2).into_owned(),
    }
}

/// The core's Drive mode state: the mode, the mapping, the persistence, the thumbs-up reference
/// heading, the operator's stencil and its calibration, and what the tap detector last reported.
#[derive(Debug, Clone, Default)]
pub struct DriveState {
    pub mode: OperateMode,
    pub mapping: DriveMapping,
    persist: Persistence,
    /// The fist's heading when Drive was entered (thumbs-up turning is relative to it).
    heading0: Option<f64>,
    stencil: Option<(StencilPoints, Stencil)>,
    /// The stencil calibration in progress: the points taken so far.
    calib: Option<Vec<[f64; 3]>>,
    calib_at: Option<[f64; 3]>,
    calib_note: Option<String>,
    /// Tap detections and outcomes already acted on (`None` until the first snapshot).
    pub tap_seen: Option<u64>,
    pub outcome_seen: u64,
    /// Keyboard latches and what the detector was last told, for the record and test routines.
    pub tap_latch: [bool; 2],
    pub tap_on: [bool; 2],
    status: Option<DriveStatus>,
}

/// This tick's gesture drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GestureDrive {
    /// Nothing can drive (no stencil, a bad sensor, the hand off the board, not a thumbs-up): the
    /// base stops at once, as on a deadman release.
    Off,
    /// The gated command (zero while it persists).
    Command(DriveCommand),
}

impl DriveState {
    pub fn new(cfg: &DriveConfig) -> DriveState {
        DriveState {
            mapping: cfg.mapping,
            ..DriveState::default()
        }
    }

    /// Switches the mode; Drive starts with a fresh persistence and thumbs-up reference.
    pub fn set_mode(&mut self, mode: OperateMode) {
        self.mode = mode;
        self.persist.reset();
        self.heading0 = None;
        if mode == OperateMode::Arm {
            self.status = None;
        }
    }

    pub fn set_mapping(&mut self, m: DriveMapping) {
        self.mapping = m;
        self.persist.reset();
        self.heading0 = None;
    }

    /// Installs the operator's stencil (refused, with the reason, when it is not a board).
    pub fn set_stencil(
        &mut self,
        p: Option<StencilPoints>,
        cfg: &DriveConfig,
    ) -> Result<(), String> {
        self.stencil = match p {
            None => None,
            Some(p) => Some((p, Stencil::from_points(&p, cfg.plane_tolerance_m)?)),
        };
        Ok(())
    }

    pub fn stencil(&self) -> Option<StencilPoints> {
        self.stencil.map(|(p, _)| p)
    }

    pub fn calibrating(&self) -> bool {
        self.calib.is_some()
    }

    pub fn start_calibration(&mut self) {
        self.calib = Some(Vec::with_capacity(7));
        self.calib_note = None;
    }

    pub fn cancel_calibration(&mut self) -> bool {
        self.calib_at = None;
        self.calib.take().is_some()
    }

    /// The sensor the next calibration point comes from: the driving hand's fingertip for the board
    /// (points 0–4), the foot for the turn spots (5–6). Robot frame.
    fn calib_sensor(
        &self,
        cfg: &TeleopConfig,
        snap: Option<&TrackerSnapshot>,
        rs: &Matrix3<f64>,
    ) -> Result<Vector3<f64>, String> {
        let step = self.calib.as_ref().map_or(0, |c| c.len());
        if step >= 5 {
            match snap.and_then(|s| s.get(SensorRole::Foot)) {
                Some(f) if f.state == SensorState::Ok => Ok(rs * Vector3::from(f.p)),
                Some(f) => Err(format!("foot {}", f.state.name())),
                None => Err("no foot sensor".into()),
            }
        } else {
            hand_of(drive_side(&cfg.drive), cfg, snap, rs)
                .map(|h| fingertip(&h))
                .map_err(|(r, s)| format!("{} {}", r.name(), s.name()))
        }
    }

    /// Takes the next calibration point; after the seventh, builds the stencil. Returns the message
    /// for the operator and the stencil to save when it is complete.
    pub fn take_point(
        &mut self,
        cfg: &TeleopConfig,
        snap: Option<&TrackerSnapshot>,
        rs: &Matrix3<f64>,
    ) -> (Message, Option<StencilPoints>) {
        let warn = |text: String| Message {
            level: Level::Warn,
            text,
        };
        let step = self.calib.as_ref().map_or(0, |c| c.len());
        let p = match self.calib_sensor(cfg, snap, rs) {
            Ok(p) => p,
            Err(why) => {
                return (
                    warn(format!(
                        "Stencil point {} of 7 ({}) not taken: {why}",
                        step + 1,
                        STENCIL_POINTS[step.min(6)]
                    )),
                    None,
                )
            }
        };
        let Some(points) = self.calib.as_mut() else {
            return (warn("No stencil calibration running".into()), None);
        };
        points.push(p.into());
        if points.len() < 7 {
            let text = format!(
                "Stencil point {} of 7 taken; next: {}",
                points.len(),
                STENCIL_POINTS[points.len()]
            );
            return (
                Message {
                    level: Level::Info,
                    text,
                },
                None,
            );
        }
        let mut all = [[0.0; 3]; 7];
        all.copy_from_slice(points);
        let sp = StencilPoints { points: all };
        match self.set_stencil(Some(sp), &cfg.drive) {
            Ok(()) => {
                self.calib = None;
                (
                    Message {
                        level: Level::Info,
                        text: "Stencil calibrated: tap into Drive mode and point on it".into(),
                    },
                    Some(sp),
                )
            }
            Err(why) => {
                // Start over: a bad point spoils the board.
                self.calib = Some(Vec::with_capacity(7));
                self.calib_note = Some(why.clone());
                (
                    warn(format!(
                        "Stencil refused: {why}; start again with {}",
                        STENCIL_POINTS[0]
                    )),
                    None,
                )
            }
        }
    }

    pub fn calib_status(&self) -> Option<StencilCalibStatus> {
        self.calib.as_ref().map(|c| StencilCalibStatus {
            step: c.len(),
            at: self.calib_at,
            note: self.calib_note.clone(),
        })
    }

    /// Drive mode's gesture this tick (tracker input). Also keeps the calibration's live position.
    pub fn tick(
        &mut self,
        cfg: &TeleopConfig,
        snap: Option<&TrackerSnapshot>,
        rs: &Matrix3<f64>,
        dt: f64,
    ) -> GestureDrive {
        if self.calib.is_some() {
            self.calib_at = self.calib_sensor(cfg, snap, rs).ok().map(Into::into);
        }
        if self.mode != OperateMode::Drive {
            return GestureDrive::Off;
        }
        let d = &cfg.drive;
        let side = drive_side(d);
        let mut zone = None;
        let raw: Result<DriveCommand, String> = match hand_of(side, cfg, snap, rs) {
            Err((r, s)) => Err(format!("{} {}", r.name(), s.name())),
            Ok(hand) => match self.mapping {
                DriveMapping::ThumbsUp => {
                    let h = heading(&hand);
                    let h0 = *self.heading0.get_or_insert(h);
                    thumbs_up(&thumb_direction(&hand), h, h0, d).map_err(str::to_string)
                }
                DriveMapping::Stencil => match &self.stencil {
                    None => Err("not calibrated: press S".into()),
                    Some((_, st)) => {
                        let foot = snap
                            .and_then(|s| s.ok(SensorRole::Foot))
                            .map(|f| rs * Vector3::from(f.p));
                        let r = st.read(&fingertip(&hand), foot.as_ref(), d);
                        zone = Some(r.zone);
                        if r.zone == StencilZone::Off && r.command == DriveCommand::default() {
                            Err(format!(
                                "fingertip {:.0} mm off the board",
                                r.height.abs() * 1000.0
                            ))
                        } else {
                            Ok(r.command)
                        }
                    }
                },
            },
        };
        let (out, status) = match raw {
            Err(note) => {
                self.persist.reset();
                (
                    GestureDrive::Off,
                    DriveStatus {
                        mapping: self.mapping,
                        v: 0.0,
                        w: 0.0,
                        zone,
                        persisted_s: 0.0,
                        active: false,
                        note: Some(note),
                    },
                )
            }
            Ok(cmd) => {
                let (gated, held) = self.persist.gate(cmd, dt, d.persistence_s);
                let active = gated != DriveCommand::default();
                (
                    GestureDrive::Command(gated),
                    DriveStatus {
                        mapping: self.mapping,
                        v: cmd.v,
                        w: cmd.w,
                        zone,
                        persisted_s: held,
                        active,
                        note: None,
                    },
                )
            }
        };
        self.status = Some(status);
        out
    }

    pub fn status(&self) -> Option<DriveStatus> {
        self.status
            .clone()
            .filter(|_| self.mode == OperateMode::Drive)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    /// A flat board 40 × 30 cm at table height, forward along robot x.
    pub fn board() -> StencilPoints {
        StencilPoints {
            points: [
                [0.50, 0.0, 0.80],
                [0.70, 0.0, 0.80],
                [0.30, 0.0, 0.80],
                [0.50, 0.15, 0.80],
                [0.50, -0.15, 0.80],
                [0.20, 0.30, 0.0],
                [0.20, -0.30, 0.0],
            ],
        }
    }

    fn cfg() -> DriveConfig {
        DriveConfig::default()
    }

    #[test]
    fn shape_has_a_deadband_and_saturates() {
        assert_eq!(shape(5.0, 10.0, 40.0), 0.0);
        assert_eq!(shape(-10.0, 10.0, 40.0), 0.0);
        assert!((shape(25.0, 10.0, 40.0) - 0.5).abs() < 1e-12);
        assert!((shape(-25.0, 10.0, 40.0) + 0.5).abs() < 1e-12);
        assert_eq!(shape(90.0, 10.0, 40.0), 1.0);
        assert_eq!(shape(f64::NAN, 10.0, 40.0), 0.0);
    }

    #[test]
    fn every_stencil_zone_gives_its_command() {
        let s = Stencil::from_points(&board(), 0.03).unwrap();
        let c = cfg();
        let at = |x: f64, y: f64| s.read(&Vector3::new(x, y, 0.805), None, &c);
        // Black centre: nothing.
        let r = at(0.52, 0.02);
        assert_eq!(r.zone, StencilZone::Centre);
        assert_eq!(r.command, DriveCommand::default());
        // Grey bands: one axis each, signs as printed.
        for (x, y, v, w) in [
            (0.70, 0.0, 1.0, 0.0),
            (0.30, 0.0, -1.0, 0.0),
            (0.50, 0.15, 0.0, 1.0),
            (0.50, -0.15, 0.0, -1.0),
        ] {
            let r = at(x, y);
            assert_eq!(r.zone, StencilZone::Band, "{x} {y}");
            assert!(
                (r.command.v - v).abs() < 1e-9 && (r.command.w - w).abs() < 1e-9,
                "{r:?}"
            );
        }
        // Halfway out on the forward band: linear between the centre's edge and the bound.
        let r = at(0.50 + 0.2 * 0.625, 0.0);
        assert!((r.command.v - 0.5).abs() < 1e-9, "{r:?}");
        // White corners: both, in all four.
        for (x, y, sv, sw) in [
            (0.68, 0.13, 1.0, 1.0),
            (0.68, -0.13, 1.0, -1.0),
            (0.32, 0.13, -1.0, 1.0),
            (0.32, -0.13, -1.0, -1.0),
        ] {
            let r = at(x, y);
            assert_eq!(r.zone, StencilZone::Corner);
            assert!(r.command.v * sv > 0.5 && r.command.w * sw > 0.5, "{r:?}");
        }
        // Beyond the bounds it saturates.
        assert_eq!(at(0.95, 0.0).command.v, 1.0);
        // Lifted off the board (5 cm): nothing counts.
        let r = s.read(&Vector3::new(0.70, 0.0, 0.85), None, &c);
        assert_eq!(r.zone, StencilZone::Off);
        assert_eq!(r.command, DriveCommand::default());
        assert!((r.height - 0.05).abs() < 1e-9);
    }

    #[test]
    fn the_foot_on_a_turn_spot_turns_in_place() {
        let s = Stencil::from_points(&board(), 0.03).unwrap();
        let c = cfg();
        let centre = Vector3::new(0.5, 0.0, 0.80);
        let left = s.read(&centre, Some(&Vector3::new(0.22, 0.28, 0.01)), &c);
        assert_eq!((left.command.v, left.command.w), (0.0, 1.0));
        let right = s.read(&centre, Some(&Vector3::new(0.18, -0.33, 0.0)), &c);
        assert_eq!(right.command.w, -1.0);
        // Lifted (a tap) or beside the spot: nothing.
        for foot in [Vector3::new(0.2, 0.3, 0.05), Vector3::new(0.2, 0.0, 0.0)] {
            assert_eq!(s.read(&centre, Some(&foot), &c).command.w, 0.0);
        }
    }

    #[test]
    fn a_tilted_board_works_in_its_own_plane() {
        // The same board tilted 30° about the lateral axis (a lectern) and turned 90° about z.
        let rot = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 1.2)
            * nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), -0.5);
        let b = board();
        let c0 = Vector3::from(b.points[0]);
        let mut p = b;
        for i in 0..5 {
            p.points[i] = (c0 + rot * (Vector3::from(b.points[i]) - c0)).into();
        }
        let s = Stencil::from_points(&p, 0.03).unwrap();
        let fwd = c0 + rot * Vector3::new(0.2, 0.0, 0.0);
        let r = s.read(&fwd, None, &cfg());
        assert_eq!(r.zone, StencilZone::Band);
        assert!((r.command.v - 1.0).abs() < 1e-9 && r.command.w.abs() < 1e-9);
    }

    #[test]
    fn a_calibration_that_is_not_a_board_is_refused_with_what_to_redo() {
        let mut p = board();
        p.points[2] = p.points[1];
        assert!(Stencil::from_points(&p, 0.03)
            .unwrap_err()
            .contains("forward and back bounds"));
        let mut p = board();
        p.points[3] = [0.70, 0.02, 0.80];
        p.points[4] = [0.30, -0.02, 0.80];
        assert!(Stencil::from_points(&p, 0.03).unwrap_err().contains("90°"));
        let mut p = board();
        p.points[0][2] = 0.9;
        assert!(Stencil::from_points(&p, 0.03)
            .unwrap_err()
            .contains("off the board's plane"));
        let mut p = board();
        p.points[6] = [0.2, 0.25, 0.0];
        assert!(Stencil::from_points(&p, 0.03)
            .unwrap_err()
            .contains("turn spots"));
        let mut p = board();
        p.points[0] = [0.69, 0.0, 0.80];
        assert!(Stencil::from_points(&p, 0.03)
            .unwrap_err()
            .contains("forward bound"));
        let mut p = board();
        p.points[0][0] = f64::NAN;
        assert!(Stencil::from_points(&p, 0.03).is_err());
    }

    fn hand_with_heading(yaw: f64) -> HandPose {
        HandPose {
            p: Vector3::zeros(),
            r: Matrix3::from_columns(&[
                Vector3::new(yaw.cos(), yaw.sin(), 0.0),
                Vector3::new(0.0, 0.0, -1.0),
                Vector3::new(yaw.sin(), -yaw.cos(), 0.0),
            ]),
            pinch: Some(0.05),
        }
    }

    #[test]
    fn thumbs_up_tilt_drives_and_its_yaw_turns() {
        let c = cfg();
        let tilt = |deg: f64| {
            let a: f64 = deg.to_radians();
            Vector3::new(a.sin(), 0.0, a.cos())
        };
        // Upright and unturned: nothing.
        assert_eq!(
            thumbs_up(&tilt(0.0), 0.3, 0.3, &c).unwrap(),
            DriveCommand::default()
        );
        // Tilt forward/back: forward/back, linear from the deadband to full.
        let f = thumbs_up(&tilt(25.0), 0.0, 0.0, &c).unwrap();
        assert!((f.v - 0.5).abs() < 1e-9 && f.w == 0.0, "{f:?}");
        assert_eq!(thumbs_up(&tilt(-60.0), 0.0, 0.0, &c).unwrap().v, -1.0);
        // Sideways tilt does nothing (a differential base has no lateral motion).
        let side = thumbs_up(&Vector3::new(0.0, 0.5, 0.86), 0.0, 0.0, &c).unwrap();
        assert_eq!(side, DriveCommand::default());
        // Turned about vertical since Drive was entered (across ±π too): turning, left positive.
        let h0 = heading(&hand_with_heading(3.0));
        let h = heading(&hand_with_heading(3.0 + 27.5f64.to_radians()));
        let t = thumbs_up(&tilt(0.0), h, h0, &c).unwrap();
        assert!((t.w - 0.5).abs() < 1e-6, "{t:?}");
        let h = heading(&hand_with_heading(3.0 - 1.0));
        assert_eq!(thumbs_up(&tilt(0.0), h, h0, &c).unwrap().w, -1.0);
        // A flat hand is not a thumbs-up.
        assert!(thumbs_up(&tilt(80.0), 0.0, 0.0, &c).is_err());
    }

    #[test]
    fn a_command_must_persist_before_it_passes() {
        let mut p = Persistence::default();
        let fwd = DriveCommand { v: 0.6, w: 0.0 };
        let need = 0.3;
        let mut passed_at = None;
        for k in 0..30 {
            let (out, _) = p.gate(fwd, 0.02, need);
            if out != DriveCommand::default() && passed_at.is_none() {
                passed_at = Some(k);
            }
        }
        // Tick 0 starts the wait; 15 more ticks of 20 ms make 0.3 s.
        assert_eq!(passed_at, Some(15));
        // The same direction with another magnitude keeps passing.
        assert_eq!(p.gate(DriveCommand { v: 0.2, w: 0.0 }, 0.02, need).0.v, 0.2);
        // A new direction (forward + turn) waits again; the centre passes nothing at once.
        let arc = DriveCommand { v: 0.6, w: 0.4 };
        assert_eq!(p.gate(arc, 0.02, need).0, DriveCommand::default());
        assert_eq!(
            p.gate(DriveCommand::default(), 0.02, need).0,
            DriveCommand::default()
        );
        // A flicker shorter than the persistence never moves the base.
        let mut p = Persistence::default();
        for k in 0..100 {
            let c = if k % 10 < 8 {
                fwd
            } else {
                DriveCommand::default()
            };
            assert_eq!(p.gate(c, 0.02, need).0, DriveCommand::default(), "tick {k}");
        }
    }
}
