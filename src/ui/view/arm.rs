//! The two arm panels and the base panel of the console: joints, margins, IK and gripper gauges.
//! Pure rendering from the snapshot (see `view`).

use super::*;

const JOINT_NAMES: [&str; 6] = ["wst", "shl", "elb", "frl", "wra", "wrr"];

fn ik_role(ik: IkStatus) -> Role {
    match ik {
        IkStatus::Ok => Role::Ok,
        IkStatus::Hold | IkStatus::Homing => Role::Accent,
        IkStatus::Fail => Role::Warn,
        IkStatus::Fallback => Role::Halt,
    }
}

/// "force 4.2 N (ft) · limit 6 N", or "force 7.9 N (ft) LIMITED −12 mm" while it retreats.
fn force_spans(c: &Console, a: &ArmStatus) -> Vec<Span<'static>> {
    let t = &c.theme;
    let mut s = vec![styled(t, Role::Dim, "force ".to_string())];
    match (a.force, a.force_source) {
        (Some(f), Some(src)) => {
            let role = if a.force_limited {
                Role::Halt
            } else if f > 0.8 * c.force_max {
                Role::Warn
            } else {
                Role::Text
            };
            s.push(styled(t, role, format!("{f:.1} N")));
            s.push(styled(t, Role::Dim, format!(" ({})", src.name())));
        }
        _ => s.push(styled(t, Role::Dim, "no source".to_string())),
    }
    if a.force_limited || a.retreat >= 0.0005 {
        let what = if a.force_limited {
            "LIMITED"
        } else {
            "retreat"
        };
        s.push(styled(
            t,
            Role::Halt,
            format!(" {what} −{:.0} mm", a.retreat * 1e3),
        ));
    } else {
        s.push(styled(
            t,
            Role::Dim,
            format!(" · limit {:.0} N", c.force_max),
        ));
    }
    s
}

pub(super) fn draw_arm(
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
    let tracker = snap.status.tracker.as_ref();
    if tracker.is_some() {
        // Tracker mode: the clutch, or why the arm does not follow although the clutch is held.
        match (a.clutch, a.clutch_note) {
            (true, _) => title_spans.push(styled(t, Role::Selection, " CLUTCH ")),
            (false, Some(ClutchHold::Driving)) => {
                title_spans.push(styled(t, Role::Warn, " HOLD: drive mode "))
            }
            (false, Some(why)) => title_spans.push(styled(
                t,
                Role::Halt,
                format!(" HOLD: {why} (release the clutch) "),
            )),
            (false, None) => title_spans.push(styled(t, Role::Dim, " clutch off ")),
        }
    } else if snap.status.replay.is_some() {
        // Replaying a recorded episode: the arm follows the recording, not the sticks.
        title_spans.push(styled(t, Role::Selection, " REPLAY "));
    } else if snap.status.coupling.mode != Coupling::None {
        // Coupled: both arms move together; say how.
        let cp = snap.status.coupling;
        let text = match (cp.mode, side) {
            (Coupling::Mirror, Side::Left) => " MIRROR: pad ",
            (Coupling::Mirror, _) if cp.easing => " MIRROR: easing in ",
            (Coupling::Mirror, _) => " MIRROR: follows ",
            _ => " RIGID ",
        };
        title_spans.push(styled(t, Role::Selection, text));
    } else if a.selected {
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
    if let Some(tr) = tracker {
        lines.push(Line::from(sensor_spans(
            c,
            tr,
            side,
            snap.status.input_mode,
            w,
        )));
    }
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
    let home_key = c
        .keymap
        .key_label(Context::Teleop, &Action::Core(CoreAction::HomeSelected))
        .unwrap_or_else(|| "Options".into());
    let mut ik = if a.asleep {
        // The sticks do nothing here (the sleep pose is outside the box): say what does.
        vec![
            styled(t, Role::Warn, "ASLEEP"),
            dim(" home first: "),
            styled(t, Role::Key, home_key),
            dim(" / Options"),
        ]
    } else {
        // A replay's joint commands come from the recording, not IK.
        let replaying = snap.status.replay.is_some() && a.ik == crate::teleop::IkStatus::Homing;
        vec![
            dim("IK "),
            if replaying {
                styled(t, Role::Selection, "REPLAY")
            } else {
                styled(t, ik_role(a.ik), a.ik.name().to_uppercase())
            },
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
        ]
    };
    if a.fallback_active && a.ik != IkStatus::Fallback {
        ik.push(styled(t, Role::Halt, " FALLBACK"));
    }
    if a.at_wall {
        ik.push(styled(t, Role::Halt, " AT WALL"));
    }
    if a.blocked {
        ik.push(styled(t, Role::Halt, " BLOCKED"));
    }
    lines.push(Line::from(ik));
    // The force limit: only for an arm with a force source (or a retreat still held).
    if a.force.is_some() || a.retreat > 0.0 {
        lines.push(Line::from(force_spans(c, a)));
    }
    if tall {
        lines.push(Line::from(vec![
            dim("     iters "),
            styled(t, Role::Text, a.ik_iterations.to_string()),
            dim(" manip "),
            styled(t, Role::Text, format!("{:.4}", a.manipulability)),
            dim(" lead "),
            styled(
                t,
                if a.blocked { Role::Halt } else { Role::Text },
                format!("{:.2} rad", a.lead),
            ),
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

/// One line: the hand's sensors (state, rate) and, for the human mapping, the calibration.
fn sensor_spans<'a>(
    c: &Console,
    tr: &TrackerStatus,
    side: Side,
    mode: InputMode,
    w: usize,
) -> Vec<Span<'a>> {
    let t = &c.theme;
    let mut spans = Vec::new();
    if let InputMode::Tracker(crate::teleop::config::TrackerMapping::Human) = mode {
        spans.push(if tr.calibrated[side.index()] {
            styled(t, Role::Ok, "calibrated ")
        } else {
            styled(t, Role::Warn, "NOT CALIBRATED ")
        });
    }
    spans.push(styled(t, Role::Dim, "hand "));
    let mine: Vec<SensorRole> = SensorRole::ALL
        .into_iter()
        .filter(|r| r.side() == Some(side) && tr.sensors.get(*r).is_some())
        .collect();
    if mine.is_empty() {
        let none = SensorRole::ALL.iter().all(|r| tr.sensors.get(*r).is_none());
        spans.push(styled(
            t,
            Role::Halt,
            if none {
                "no tracker data (no PoseStamped source)"
            } else {
                "no sensor for this hand"
            },
        ));
    }
    for r in mine {
        let Some(s) = tr.sensors.get(r) else { continue };
        let short = r.name().split('_').nth(1).unwrap_or(r.name());
        spans.push(styled(t, Role::Dim, format!("{short} ")));
        let (role, text) = match s.state {
            SensorState::Ok => (Role::Ok, format!("ok {:.0}Hz", s.rate_hz)),
            SensorState::Stale => (Role::Halt, format!("STALE {:.2}s", s.age)),
            other => (Role::Halt, other.name().to_uppercase()),
        };
        spans.push(styled(t, role, text));
        spans.push(styled(t, Role::Dim, "  "));
    }
    // Keep to the panel's width (drop trailing spans).
    while line_width(&spans) > w && spans.len() > 2 {
        spans.pop();
    }
    spans
}

pub(super) fn draw_base(frame: &mut Frame, r: Rect, c: &Console, snap: &ConsoleSnapshot) {
    let t = &c.theme;
    let st = &snap.status;
    let b = &st.base;
    let drive = st.mode == OperateMode::Drive;
    let focused = b.deadman || drive;
    let inner = ratatui::widgets::Block::bordered().inner(r);
    let narrow = inner.width < 34;
    let mut title_spans = vec![title(t, "Base")];
    if drive {
        let text = if narrow { " DRIVE " } else { " DRIVE MODE " };
        title_spans.push(styled(t, Role::Warn, text));
    }
    let dim = |s: &str| styled(t, Role::Dim, s.to_string());
    let deadman = if b.deadman {
        Line::from(vec![
            dim("deadman "),
            styled(t, Role::Warn, "HELD: base live"),
        ])
    } else {
        Line::from(vec![dim("deadman "), styled(t, Role::Ok, "released")])
    };
    let tracker = st.tracker.as_ref();
    if tracker.is_none() && !drive {
        let lines = vec![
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
            deadman,
            Line::from(dim(&format!(
                "limit {:.2} m/s {:.2} rad/s",
                c.base_max[0] * st.speed,
                c.base_max[1] * st.speed
            ))),
        ];
        frame.render_widget(panel(t, Line::from(title_spans), focused), r);
        frame.render_widget(Paragraph::new(lines), inner);
        return;
    }
    // Tracker input, or Drive mode: v and w share a line, then the deadman, the gesture, the tap.
    let mut lines = vec![
        Line::from(vec![
            dim("v "),
            styled(t, Role::Text, format!("{:+.3}", b.v)),
            dim(if narrow { "  w " } else { " m/s  w " }),
            styled(t, Role::Text, format!("{:+.3}", b.w)),
            dim(if narrow { "" } else { " rad/s" }),
        ]),
        deadman,
    ];
    if let Some(d) = &st.drive {
        let name = match d.mapping {
            DriveMapping::Stencil => "stencil",
            DriveMapping::ThumbsUp => "thumbs-up",
        };
        match &d.note {
            Some(note) => {
                let name = if narrow {
                    String::new()
                } else {
                    format!("{name} ")
                };
                let room = (inner.width as usize).saturating_sub(name.len());
                lines.push(Line::from(vec![
                    dim(&name),
                    styled(t, Role::Warn, ellipsize(note, room)),
                ]))
            }
            None => {
                let mut spans = if narrow {
                    Vec::new()
                } else {
                    vec![dim(&format!("{name} "))]
                };
                if let Some(z) = d.zone {
                    spans.push(styled(
                        t,
                        Role::Accent,
                        match z {
                            StencilZone::Centre => "centre ",
                            StencilZone::Band => "band ",
                            StencilZone::Corner => "corner ",
                            StencilZone::Off => "off ",
                        },
                    ));
                }
                spans.push(dim(if narrow { "v" } else { "fwd " }));
                spans.push(styled(t, Role::Text, format!("{:+.2}", d.v)));
                spans.push(dim(if narrow { " w" } else { " turn " }));
                spans.push(styled(t, Role::Text, format!("{:+.2}", d.w)));
                if d.active {
                    spans.push(styled(t, Role::Warn, " LIVE"));
                } else if d.v != 0.0 || d.w != 0.0 {
                    spans.push(dim(&format!(
                        " {:.1}/{:.1} s",
                        d.persisted_s, c.drive_persistence_s
                    )));
                }
                lines.push(Line::from(spans));
            }
        }
    }
    if let Some(tr) = tracker {
        lines.push(Line::from(tap_spans(c, tr, inner.width as usize)));
    }
    // Too short for every line (80x24): the deadman goes into the title, the gesture and the foot stay.
    if lines.len() > inner.height as usize {
        lines.remove(1);
        title_spans.push(if b.deadman {
            styled(t, Role::Warn, " DEADMAN ")
        } else {
            dim(" deadman off ")
        });
    }
    lines.push(Line::from(dim(&format!(
        "limit {:.2} m/s {:.2} rad/s",
        c.base_max[0] * st.speed,
        c.base_max[1] * st.speed
    ))));
    frame.render_widget(panel(t, Line::from(title_spans), focused), r);
    frame.render_widget(Paragraph::new(lines), inner);
}

/// The foot and its tap detector: health, live score against the threshold, the routine.
fn tap_spans(c: &Console, tr: &TrackerStatus, width: usize) -> Vec<Span<'static>> {
    let t = &c.theme;
    let dim = |s: String| styled(t, Role::Dim, s);
    let key = |a: CoreAction| {
        c.keymap
            .key_label(Context::Teleop, &Action::Core(a))
            .unwrap_or_else(|| "?".into())
    };
    let Some(foot) = tr.sensors.get(SensorRole::Foot) else {
        return vec![dim(format!(
            "no foot: {} or L3 toggles Drive",
            key(CoreAction::ToggleDrive)
        ))];
    };
    let mut spans = vec![dim("foot ".into())];
    if foot.state != SensorState::Ok {
        spans.push(styled(t, Role::Halt, format!("{} ", foot.state.name())));
        spans.push(dim("tap off".into()));
        return spans;
    }
    let Some(tap) = tr.sensors.tap else {
        spans.push(styled(t, Role::Ok, "ok"));
        return spans;
    };
    spans.push(dim("tap ".into()));
    match tap.routine {
        TapRoutine::NoTemplate => spans.push(styled(
            t,
            Role::Warn,
            if width < 34 {
                format!("no template ({})", key(CoreAction::TapRecord))
            } else {
                format!("no template: {} + tap twice", key(CoreAction::TapRecord))
            },
        )),
        TapRoutine::Recording => spans.push(styled(t, Role::Recording, " RECORDING: tap twice ")),
        TapRoutine::Untested => spans.push(styled(
            t,
            Role::Warn,
            if width < 34 {
                format!("untested ({})", key(CoreAction::TapTest))
            } else {
                format!("untested: {} + tap twice", key(CoreAction::TapTest))
            },
        )),
        TapRoutine::Testing => {
            spans.push(styled(t, Role::Warn, "TESTING "));
            spans.push(styled(t, Role::Text, format!("{:.2}", tap.score)));
        }
        TapRoutine::Operational => {
            let hit = tap.score >= c.tap_threshold;
            spans.push(styled(
                t,
                if hit { Role::Ok } else { Role::Text },
                format!("{:.2}", tap.score),
            ));
            spans.push(dim(format!(" / {:.2}", c.tap_threshold)));
            if tap.detections > 0 {
                let s = if tap.detections == 1 { "" } else { "s" };
                spans.push(dim(format!(" · {} tap{s}", tap.detections)));
            }
        }
    }
    let mut out = Vec::new();
    let mut used = 0;
    for s in spans {
        let w = s.content.chars().count();
        if used + w > width {
            let room = width.saturating_sub(used);
            if room > 1 {
                out.push(Span::styled(ellipsize(&s.content, room), s.style));
            }
            break;
        }
        used += w;
        out.push(s);
    }
    out
}
