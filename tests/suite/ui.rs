//! The console's integration tests: the config corpus (valid / invalid keymaps, themes and teleop configs) and the
//! screen snapshots.

use crate::support;

use std::path::{Path, PathBuf};
use untether::config::ConfigError;
use untether::keymap::action::Key;
use untether::keymap::{load_keymap, Context, Keymap};
use untether::ui::theme::{load_theme, Theme};

fn fixtures(kind: &str) -> Vec<PathBuf> {
    let dir = support::fixtures_dir(kind);
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn load(path: &Path) -> Result<(), ConfigError> {
    let name = path.file_name().unwrap().to_str().unwrap();
    if name.starts_with("keymap-") {
        load_keymap(Some(path), None).map(|_| ())
    } else if name.starts_with("theme-") {
        load_theme(Some(path.to_str().unwrap()), None).map(|_| ())
    } else if name.starts_with("teleop-") {
        untether::teleop::TeleopConfig::load(path).map(|_| ())
    } else {
        panic!("fixture {name} must start with keymap-, theme- or teleop-")
    }
}

#[test]
fn corpus_valid_files_load() {
    let files = fixtures("valid");
    assert!(files.len() >= 4);
    for f in files {
        load(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
}

#[test]
fn corpus_valid_files_do_what_they_say() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/valid");
    let km = load_keymap(Some(&dir.join("keymap-vim-arms.toml")), None)
        .unwrap()
        .value;
    let k = |s: &str| Key::parse(s).unwrap();
    assert_eq!(
        km.lookup(Context::Teleop, &k("k")).unwrap().run.to_string(),
        "axis left_y +1"
    );
    assert!(km.lookup(Context::Teleop, &k("w")).is_none());
    assert!(
        km.lookup(Context::Teleop, &k("r")).is_some(),
        "other defaults kept"
    );
    let km = load_keymap(Some(&dir.join("keymap-empty.toml")), None)
        .unwrap()
        .value;
    assert_eq!(km, Keymap::default_keymap());
    let t = load_theme(
        Some(dir.join("theme-high-contrast.toml").to_str().unwrap()),
        None,
    )
    .unwrap()
    .value;
    assert_eq!(t.name, "high-contrast");
    assert_ne!(t, Theme::dark());
}

/// (file, line, what the message says, what the fix says)
const INVALID: &[(&str, usize, &str, &str)] = &[
    (
        "keymap-axis-value.toml",
        3,
        "axis value \"2\" must be a number in [-1, 1]",
        "use +1 or -1",
    ),
    (
        "keymap-bad-button.toml",
        3,
        "unknown pad button \"l4\"",
        "use one of the buttons listed",
    ),
    (
        "keymap-duplicate.toml",
        4,
        "\"w\" is bound twice (first on line 3)",
        "keep one binding per key",
    ),
    (
        "keymap-gamepad-control.toml",
        3,
        "[gamepad] unknown pad control \"w\"",
        "use a button",
    ),
    (
        "keymap-gamepad-mismatch.toml",
        3,
        "[gamepad] \"left_y\" cannot run \"hold l2\"",
        "a pad axis runs",
    ),
    (
        "keymap-hold-outside-teleop.toml",
        3,
        "[record] \"hold l2\" is a hold-type action",
        "move this binding to [teleop]",
    ),
    ("keymap-syntax.toml", 3, "", "fix the TOML syntax"),
    (
        "keymap-typo-field.toml",
        3,
        "unknown field `key`",
        "each entry is { on =",
    ),
    (
        "keymap-unknown-action.toml",
        3,
        "unknown action \"fly forward\"",
        "write one of",
    ),
    (
        "keymap-unknown-key.toml",
        3,
        "unknown key \"<Hyper-w>\"",
        "write a single character",
    ),
    (
        "keymap-unknown-section.toml",
        1,
        "unknown field `drive`",
        "sections are [teleop], [record]",
    ),
    (
        "teleop-floor-huge.toml",
        47,
        "workspace.z_floor_retracted = -1e308: must be in [-1, 1]",
        "change that value in the teleop config",
    ),
    (
        "teleop-rate-tiny.toml",
        5,
        "rate_hz = 1e-9: must be in [10, 1000] Hz",
        "change that value in the teleop config",
    ),
    (
        "teleop-task-empty.toml",
        3,
        "recording.tasks[1] = \"\": a task cannot be empty",
        "change that value in the teleop config",
    ),
    (
        "theme-bad-extends.toml",
        0,
        "extends = \"solarized\" is not a built-in theme",
        "use extends = \"dark\" or \"light\"",
    ),
    (
        "theme-bold-type.toml",
        3,
        "invalid type",
        "bold/italic/... are true or false",
    ),
    (
        "theme-style-field.toml",
        2,
        "unknown field `colour`",
        "a role is a table like",
    ),
    (
        "theme-unknown-colour.toml",
        3,
        "unknown colour \"orange\"",
        "ANSI colour names",
    ),
    (
        "theme-unknown-role.toml",
        2,
        "unknown field `okay`",
        "use one of the roles",
    ),
];

#[test]
fn corpus_invalid_files_fail_with_their_message() {
    let files = fixtures("invalid");
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let listed: Vec<&str> = INVALID.iter().map(|r| r.0).collect();
    assert_eq!(
        names, listed,
        "every invalid fixture has exactly one row in INVALID"
    );
    for (f, (name, line, message, fix)) in files.iter().zip(INVALID) {
        let err = load(f).expect_err(name);
        let text = err.to_string();
        assert!(
            text.starts_with(&f.display().to_string()),
            "{name}: names the file: {text}"
        );
        assert!(
            text.contains(message),
            "{name}: message {message:?} in {text}"
        );
        assert!(
            text.contains(&format!("fix: {fix}")) || text.contains(fix),
            "{name}: fix {fix:?} in {text}"
        );
        match &err {
            ConfigError::Parse { line: l, .. } => {
                assert_eq!(*l, *line, "{name}: line in {text}")
            }
            ConfigError::Invalid { .. } => {
                assert_eq!(*line, 0, "{name}: expected a located error: {text}")
            }
            ConfigError::Io { .. } => panic!("{name}: io error {text}"),
        }
    }
}

#[test]
fn broken_default_location_file_warns_and_runs_on_defaults() {
    let dir = tempfile::tempdir().unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/invalid");
    std::fs::copy(
        src.join("keymap-unknown-action.toml"),
        dir.path().join("keymap.toml"),
    )
    .unwrap();
    std::fs::copy(
        src.join("theme-unknown-colour.toml"),
        dir.path().join("theme.toml"),
    )
    .unwrap();
    let km = load_keymap(None, Some(dir.path())).unwrap();
    assert_eq!(km.value, Keymap::default_keymap());
    let w = km.warning.unwrap().to_string();
    assert!(
        w.contains("keymap.toml:3:") && w.contains("unknown action"),
        "{w}"
    );
    let th = load_theme(None, Some(dir.path())).unwrap();
    assert_eq!(th.value, Theme::dark());
    assert!(th.warning.unwrap().to_string().contains("theme.toml:3:"));
}

#[test]
fn shipped_keymap_and_themes_parse() {
    Keymap::parse(
        "keymaps/default.toml",
        untether::keymap::DEFAULT_KEYMAP_TOML,
        None,
    )
    .unwrap();
    Theme::parse("themes/dark.toml", untether::ui::theme::DARK_TOML, None).unwrap();
    Theme::parse("themes/light.toml", untether::ui::theme::LIGHT_TOML, None).unwrap();
}

// ---------------------------------------------------------------------------------------------------
// Screen snapshots: text, then a grid of the theme role of every cell (so a widget that bypasses the
// theme shows up as '?'), then the theme's colours for those roles.

mod screens {
    use crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
    use ratatui::backend::TestBackend;
    use ratatui::buffer::Buffer;
    use ratatui::style::{Color, Modifier};
    use ratatui::Terminal;
    use untether::dataset::sidecar::EpisodeFlag;
    use untether::input::keyboard::KeyMode;
    use untether::input::{DeviceState, DeviceStatus};
    use untether::keymap::Keymap;
    use untether::robot::StreamHealth;
    use untether::runtime::{ConsoleSnapshot, EpisodeRow, LoopStats, RecordingSnapshot};
    use untether::teleop::{
        ArmSelection, ArmStatus, BaseStatus, IkStatus, Level, Message, TeleopConfig, TeleopStatus,
    };
    use untether::ui::console::{Console, Effect, Overlay};
    use untether::ui::theme::{Role, Theme};
    use untether::ui::view;

    fn role_char(r: Role) -> char {
        match r {
            Role::Text => 't',
            Role::Dim => 'd',
            Role::Title => 'T',
            Role::Border => 'b',
            Role::BorderFocus => 'B',
            Role::Accent => 'a',
            Role::Ok => 'o',
            Role::Warn => 'w',
            Role::Halt => 'h',
            Role::Recording => 'R',
            Role::Selection => 's',
            Role::Gauge => 'g',
            Role::GaugeWarn => 'W',
            Role::GaugeHalt => 'H',
            Role::GaugeTrack => '.',
            Role::Key => 'k',
            Role::Header => 'e',
        }
    }

    fn render_text(buf: &Buffer, theme: &Theme) -> String {
        let area = buf.area;
        let mut text = String::new();
        let mut roles = String::new();
        for y in 0..area.height {
            let mut line = String::new();
            let mut rl = String::new();
            for x in 0..area.width {
                let cell = &buf[(x, y)];
                line.push_str(cell.symbol());
                let plain = cell.fg == Color::Reset
                    && cell.bg == Color::Reset
                    && cell.modifier == Modifier::empty();
                let ch = if cell.symbol() == " " && cell.bg == Color::Reset {
                    ' '
                } else if cell.symbol() == "▀" && matches!(cell.fg, Color::Rgb(..)) {
                    // A camera preview pixel pair: the only colours that are no theme role.
                    'p'
                } else if plain {
                    // Unstyled text is allowed only for spaces; anything else must have a role.
                    if cell.symbol().trim().is_empty() {
                        ' '
                    } else {
                        't'
                    }
                } else {
                    Role::ALL
                        .iter()
                        .find(|r| {
                            let s = theme.style(**r);
                            s.fg.unwrap_or(Color::Reset) == cell.fg
                                && s.bg.unwrap_or(Color::Reset) == cell.bg
                                && s.add_modifier == cell.modifier
                        })
                        .map(|r| role_char(*r))
                        .unwrap_or('?')
                };
                rl.push(ch);
            }
            text.push_str(line.trim_end());
            text.push('\n');
            roles.push_str(rl.trim_end());
            roles.push('\n');
        }
        assert!(
            !roles.contains('?'),
            "a cell has a style that is no theme role:\n{roles}"
        );
        let mut legend = format!("theme {}:", theme.name);
        for r in Role::ALL {
            let s = theme.style(*r);
            legend.push_str(&format!(
                "\n  {} {:<12} fg={:?} bg={:?} {:?}",
                role_char(*r),
                r.name(),
                s.fg.unwrap_or(Color::Reset),
                s.bg.unwrap_or(Color::Reset),
                s.add_modifier
            ));
        }
        format!("{text}---- roles\n{roles}---- {legend}\n")
    }

    fn arm(selected: bool, ee: [f64; 3]) -> ArmStatus {
        ArmStatus {
            selected,
            q: [0.0, -0.96, 1.16, 0.0, -0.3, 0.0],
            gripper: 1.12,
            target: ee,
            target_rpy: [0.0, -0.1, 0.0],
            ee_cmd: ee,
            ee_meas: Some([ee[0] - 0.001, ee[1], ee[2] + 0.0005]),
            q_meas: Some([0.0, -0.96, 1.16, 0.0, -0.3, 0.0]),
            workspace_margin: [0.1585, 0.5, 0.144],
            joint_margin: [2.79, 0.803, 0.515, 2.79, 1.48, 2.79],
            ik: IkStatus::Hold,
            consecutive_fails: 0,
            fallback_active: false,
            condition: 14.2,
            manipulability: 0.0123,
            ik_iterations: 0,
            at_wall: false,
            lead: 0.0,
            blocked: false,
            clutch: false,
            clutch_note: None,
            force: None,
            force_source: None,
            force_limited: false,
            retreat: 0.0,
            slowed: false,
            asleep: false,
        }
    }

    /// Right after a take: episode 3 is saved and labelled success, the window closes in 7.4 s.
    fn label_window() -> ConsoleSnapshot {
        let mut s = idle();
        s.status.label = Some(untether::teleop::LabelStatus {
            state: untether::teleop::label::LabelState::Open,
            episode: Some(3),
            left_s: Some(7.4),
            verdict: Some(untether::teleop::TakeVerdict::Success),
        });
        s
    }

    /// A session with a task list of three: `index` is the current task's place in it.
    fn task_listed(index: Option<usize>, text: &str) -> ConsoleSnapshot {
        let mut s = idle();
        s.recording.dataset = Some("/data/untether/20261223-2200".into());
        s.recording.task = text.into();
        s.status.task = Some(untether::teleop::task::TaskStatus {
            text: text.into(),
            index,
            of: 3,
            chosen: index.map_or(0, |_| 2),
        });
        s
    }

    fn three_tasks(c: &mut Console) {
        c.tasks = [
            "pick up the tube from the rack",
            "wipe the table",
            "open the drawer",
        ]
        .map(String::from)
        .to_vec();
    }

    pub fn idle() -> ConsoleSnapshot {
        ConsoleSnapshot {
            robot: "sim".into(),
            status: TeleopStatus {
                tick: 1500,
                t: 30.0,
                selected: ArmSelection::Both,
                speed: 0.5,
                arms: [
                    arm(true, [0.2585, 0.0, 0.306]),
                    arm(true, [0.2585, 0.0, 0.306]),
                ],
                base: BaseStatus {
                    v: 0.0,
                    w: 0.0,
                    deadman: false,
                },
                input_stale: false,
                robot_stale: false,
                stop: false,
                arm_distance: 0.6,
                recording: false,
                rhythm: None,
                ps_held_s: 0.0,
                input_mode: untether::teleop::InputMode::Pad,
                mode: untether::teleop::OperateMode::Arm,
                drive: None,
                tracker: None,
                coupling: Default::default(),
                replay: None,
                label: None,
                task: None,
            },
            loop_stats: LoopStats {
                ticks: 1500,
                rate_hz: 50.0,
                period_median: 0.02,
                period_p99: 0.0204,
                period_worst: 0.0231,
                overruns: 0,
                compute_last: 0.0004,
            },
            devices: vec![
                DeviceStatus {
                    name: "keyboard".into(),
                    state: DeviceState::Idle,
                    detail: "auto-repeat hold".into(),
                },
                DeviceStatus {
                    name: "gamepad".into(),
                    state: DeviceState::Absent,
                    detail: String::new(),
                },
            ],
            health: vec![],
            recording: RecordingSnapshot {
                dataset: Some("~/data/tubes".into()),
                task: "pick up the tube from the rack".into(),
                ..Default::default()
            },
            messages: vec![(
                0.0,
                Message {
                    level: Level::Info,
                    text: "sim robot ready; both arms selected".into(),
                },
            )],
        }
    }

    /// Two arms from one pad: rigid, or mirror while the right arm eases into the mirror pose.
    pub fn coupled(mode: untether::teleop::Coupling, easing: bool) -> ConsoleSnapshot {
        let mut s = idle();
        s.status.coupling = untether::teleop::CouplingStatus {
            mode,
            easing,
            holding: false,
        };
        s
    }

    /// Recording, the left arm pressed against the x wall, the right arm in IK fallback, base moving.
    pub fn busy() -> ConsoleSnapshot {
        let mut s = idle();
        s.status.selected = ArmSelection::Left;
        s.status.speed = 0.8;
        s.status.recording = true;
        let l = &mut s.status.arms[0];
        l.selected = true;
        l.ik = IkStatus::Ok;
        l.ik_iterations = 2;
        l.target = [0.65, 0.12, 0.2];
        l.ee_cmd = [0.6498, 0.12, 0.2];
        l.ee_meas = Some([0.6461, 0.1199, 0.2004]);
        l.workspace_margin = [0.0, 0.38, 0.021];
        l.joint_margin = [2.5, 0.12, 0.02, 2.79, 0.9, 2.79];
        l.at_wall = true;
        l.condition = 212.0;
        let r = &mut s.status.arms[1];
        r.selected = false;
        r.ik = IkStatus::Fallback;
        r.consecutive_fails = 7;
        r.fallback_active = true;
        s.status.base = BaseStatus {
            v: 0.08,
            w: -0.12,
            deadman: true,
        };
        s.recording.active = true;
        s.recording.take_s = 12.34;
        s.recording.take_frames = 617;
        s.recording.encode_lag_frames = 3;
        s.recording.episodes = (0..14)
            .map(|i| EpisodeRow {
                index: i,
                length: 900 + i * 13,
                duration_s: (900 + i * 13) as f64 / 50.0,
                task: "pick up the tube from the rack".into(),
                label: if i % 3 == 0 {
                    "success".into()
                } else {
                    String::new()
                },
                rate_hz: 50.0,
                flags: if i == 4 {
                    vec![EpisodeFlag::Slow]
                } else {
                    vec![]
                },
            })
            .collect();
        s.devices[0].state = DeviceState::Connected;
        s.devices[0].detail = "key release events".into();
        s.health = vec![StreamHealth {
            name: "cam_high".into(),
            age_s: Some(0.02),
            rate_hz: 30.0,
            rejected: 0,
        }];
        s.loop_stats.rate_hz = 49.2;
        s.loop_stats.period_worst = 0.0612;
        s.messages.extend([
            (
                21.5,
                Message {
                    level: Level::Warn,
                    text: "LEFT arm hit workspace limit".into(),
                },
            ),
            (
                22.0,
                Message {
                    level: Level::Warn,
                    text: "IK failed for right arm (target out of reach)".into(),
                },
            ),
            (
                22.1,
                Message {
                    level: Level::Error,
                    text: "IK fallback: right arm moving back toward reachable zone".into(),
                },
            ),
        ]);
        s
    }

    pub fn stale() -> ConsoleSnapshot {
        let mut s = idle();
        s.status.input_stale = true;
        s.devices[0].state = DeviceState::Lost;
        s.messages.push((
            31.0,
            Message {
                level: Level::Warn,
                text: "input stale: arms hold, base stopped".into(),
            },
        ));
        s
    }

    /// The latched stop while the left arm is blocked (the safety states the operator must see).
    pub fn stopped() -> ConsoleSnapshot {
        let mut s = idle();
        s.status.stop = true;
        s.status.arms[0].blocked = true;
        s.status.arms[0].lead = 0.19;
        s.messages.push((
            31.0,
            Message {
                level: Level::Warn,
                text: "LEFT arm blocked: holding".into(),
            },
        ));
        s
    }

    /// Tracker mode (reference mapping): the left clutch engaged, the right arm held by a frozen index
    /// sensor until its clutch is pressed again.
    pub fn tracker() -> ConsoleSnapshot {
        use untether::teleop::config::TrackerMapping;
        use untether::teleop::{
            ClutchHold, InputMode, SensorReading, SensorRole, SensorState, TrackerSnapshot,
            TrackerStatus,
        };
        let mut s = idle();
        s.status.input_mode = InputMode::Tracker(TrackerMapping::Reference);
        let mut sensors = TrackerSnapshot::default();
        for (role, state, rate) in [
            (SensorRole::LeftIndex, SensorState::Ok, 120.0),
            (SensorRole::LeftThumb, SensorState::Ok, 119.0),
            (SensorRole::RightIndex, SensorState::Frozen, 120.0),
            (SensorRole::RightThumb, SensorState::Ok, 120.0),
        ] {
            sensors.sensors[role.index()] = Some(SensorReading {
                p: [0.3, 0.2, 1.1],
                q: [0.0, 0.0, 0.0, 1.0],
                state,
                age: 0.004,
                rate_hz: rate,
                count: 3600,
            });
        }
        s.status.tracker = Some(TrackerStatus {
            sensors,
            frame_yaw: 0.0,
            calibrated: [false, false],
            sweep: None,
            stencil: false,
            stencil_calib: None,
        });
        s.status.arms[0].clutch = true;
        s.status.arms[0].selected = true;
        s.status.arms[0].ik = IkStatus::Ok;
        s.status.arms[1].selected = false;
        s.status.arms[1].clutch_note = Some(ClutchHold::Sensor(
            SensorRole::RightIndex,
            SensorState::Frozen,
        ));
        s.devices.push(DeviceStatus {
            name: "trackers".into(),
            state: DeviceState::Connected,
            detail: "4 sensors, 120 Hz".into(),
        });
        s.messages.push((
            31.0,
            Message {
                level: Level::Warn,
                text:
                    "RIGHT arm holding: right_index frozen; release its clutch and press it again"
                        .into(),
            },
        ));
        s
    }

    /// The human mapping's calibration sweep of the right arm, one plane swept so far.
    pub fn sweep() -> ConsoleSnapshot {
        use untether::teleop::config::TrackerMapping;
        use untether::teleop::{InputMode, SweepStatus};
        let mut s = tracker();
        s.status.input_mode = InputMode::Tracker(TrackerMapping::Human);
        s.status.arms[0].clutch = false;
        s.status.arms[1].clutch_note = None;
        if let Some(t) = s.status.tracker.as_mut() {
            t.calibrated = [true, false];
            t.sweep = Some(SweepStatus {
                side: untether::teleop::Side::Right,
                samples: 64,
                rms: Some(0.0031),
                radius: Some(0.612),
                planarity: Some(0.004),
                ok: false,
                reason: "the samples lie in one plane: sweep a second plane (e.g. left and right after up and down)".into(),
            });
        }
        s
    }

    /// Drive mode on the stencil: the right fingertip on the forward band, past the persistence,
    /// the deadman held; the foot's tap detector operational.
    pub fn drive() -> ConsoleSnapshot {
        use untether::teleop::config::DriveMapping;
        use untether::teleop::{
            DriveStatus, OperateMode, SensorReading, SensorRole, SensorState, StencilZone,
            TapRoutine, TapStatus,
        };
        let mut s = tracker();
        s.status.mode = OperateMode::Drive;
        s.status.base.v = 0.074;
        s.status.base.deadman = true;
        for a in &mut s.status.arms {
            a.clutch = false;
            a.selected = false;
            a.clutch_note = Some(untether::teleop::ClutchHold::Driving);
        }
        s.status.drive = Some(DriveStatus {
            mapping: DriveMapping::Stencil,
            v: 0.74,
            w: 0.0,
            zone: Some(StencilZone::Band),
            persisted_s: 1.2,
            active: true,
            note: None,
        });
        if let Some(t) = s.status.tracker.as_mut() {
            t.stencil = true;
            t.sensors.sensors[SensorRole::RightIndex.index()]
                .as_mut()
                .unwrap()
                .state = SensorState::Ok;
            t.sensors.sensors[SensorRole::Foot.index()] = Some(SensorReading {
                p: [0.0, 0.0, 0.02],
                q: [0.0, 0.0, 0.0, 1.0],
                state: SensorState::Ok,
                age: 0.004,
                rate_hz: 120.0,
                count: 3600,
            });
            t.sensors.tap = Some(TapStatus {
                routine: TapRoutine::Operational,
                score: 0.31,
                detections: 1,
                last_detection: Some(28.2),
                template_samples: 150,
                enabled: true,
                outcome: None,
                outcome_seq: 2,
            });
        }
        s
    }

    /// The stencil's 7-point calibration at its fourth point.
    pub fn stencil_calib() -> ConsoleSnapshot {
        use untether::teleop::StencilCalibStatus;
        let mut s = tracker();
        s.status.arms[1].clutch_note = None;
        if let Some(t) = s.status.tracker.as_mut() {
            t.stencil_calib = Some(StencilCalibStatus {
                step: 3,
                at: Some([0.512, 0.148, 0.803]),
                note: None,
            });
        }
        s
    }

    fn console(theme: &Theme) -> Console {
        Console::new(
            Keymap::default_keymap(),
            theme.clone(),
            KeyMode::AutoRepeat,
            &TeleopConfig::default(),
        )
    }

    fn key(
        c: &mut Console,
        snap: &ConsoleSnapshot,
        code: KeyCode,
        mods: KeyModifiers,
    ) -> Vec<Effect> {
        c.handle_key(
            KeyEvent::new_with_kind(code, mods, KeyEventKind::Press),
            snap,
        )
    }

    fn draw(c: &Console, snap: &ConsoleSnapshot, w: u16, h: u16) -> String {
        let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
        term.draw(|f| view::draw(f, c, snap)).unwrap();
        render_text(term.backend().buffer(), &c.theme)
    }

    /// (name, snapshot, how to get the console into the screen)
    const NOTICE: &str = "/home/op/.config/untether/keymap.toml:3:21: [teleop] unknown action \"fly\"\n  fix: write one of: axis <left_x|left_y|right_x|right_y> <+1|-1> [with <button>], hold <button>, select <left|right|both>\n  (running on the defaults until the file is fixed)";

    type Setup = Box<dyn Fn(&mut Console, &ConsoleSnapshot)>;

    fn screens() -> Vec<(&'static str, ConsoleSnapshot, Setup)> {
        let none: Setup = Box::new(|_, _| {});
        vec![
            ("main_idle", idle(), none),
            ("label_window", label_window(), Box::new(|_, _| {})),
            (
                "task_from_the_list",
                task_listed(Some(0), "pick up the tube from the rack"),
                Box::new(|c, _| three_tasks(c)),
            ),
            (
                "task_list_no_task_yet",
                task_listed(None, ""),
                Box::new(|c, _| three_tasks(c)),
            ),
            (
                "task_list_record_asks",
                task_listed(None, ""),
                Box::new(|c, s| {
                    three_tasks(c);
                    key(c, s, KeyCode::Enter, KeyModifiers::NONE);
                }),
            ),
            ("main_busy", busy(), Box::new(|_, _| {})),
            ("main_stale", stale(), Box::new(|_, _| {})),
            ("main_stopped", stopped(), Box::new(|_, _| {})),
            (
                "coupled_rigid",
                coupled(untether::teleop::Coupling::Rigid, false),
                Box::new(|_, _| {}),
            ),
            (
                "coupled_mirror_easing",
                coupled(untether::teleop::Coupling::Mirror, true),
                Box::new(|_, _| {}),
            ),
            ("tracker_clutch", tracker(), Box::new(|_, _| {})),
            ("tracker_sweep", sweep(), Box::new(|_, _| {})),
            ("tracker_drive", drive(), Box::new(|_, _| {})),
            (
                "tracker_stencil_calib",
                stencil_calib(),
                Box::new(|_, _| {}),
            ),
            (
                "episodes_focused",
                busy(),
                Box::new(|c, s| {
                    key(c, s, KeyCode::Tab, KeyModifiers::NONE);
                    key(c, s, KeyCode::Down, KeyModifiers::NONE);
                    key(c, s, KeyCode::Down, KeyModifiers::NONE);
                }),
            ),
            (
                "help",
                idle(),
                Box::new(|c, s| {
                    key(c, s, KeyCode::Char('?'), KeyModifiers::NONE);
                }),
            ),
            (
                "help_scrolled",
                idle(),
                Box::new(|c, s| {
                    key(c, s, KeyCode::Char('?'), KeyModifiers::NONE);
                    for _ in 0..30 {
                        key(c, s, KeyCode::Down, KeyModifiers::NONE);
                    }
                }),
            ),
            (
                "confirm_quit",
                busy(),
                Box::new(|c, s| {
                    key(c, s, KeyCode::Char('c'), KeyModifiers::CONTROL);
                }),
            ),
            (
                "edit_task",
                idle(),
                Box::new(|c, s| {
                    key(c, s, KeyCode::Char('E'), KeyModifiers::SHIFT);
                    for _ in 0..6 {
                        key(c, s, KeyCode::Backspace, KeyModifiers::NONE);
                    }
                    for ch in "tray".chars() {
                        key(c, s, KeyCode::Char(ch), KeyModifiers::NONE);
                    }
                }),
            ),
            (
                "config_notice",
                idle(),
                Box::new(|c, _| {
                    c.add_notice(NOTICE.into());
                }),
            ),
            (
                "config_notice_dismissed",
                idle(),
                Box::new(|c, s| {
                    c.add_notice(NOTICE.into());
                    key(c, s, KeyCode::Esc, KeyModifiers::NONE);
                }),
            ),
        ]
    }

    #[test]
    fn every_screen_at_both_sizes_in_both_themes() {
        for theme in [Theme::dark(), Theme::light()] {
            for (name, snap, setup) in screens() {
                let mut c = console(&theme);
                setup(&mut c, &snap);
                for (w, h) in [(80, 24), (120, 40)] {
                    let out = draw(&c, &snap, w, h);
                    insta::assert_snapshot!(format!("{name}_{w}x{h}_{}", theme.name), out);
                }
            }
        }
    }

    /// Three cameras with their newest thumbnails (a colour ramp each, so the half blocks differ).
    fn with_cameras(c: &mut Console) {
        use untether::runtime::preview::Thumbnail;
        c.camera_sizes = vec![(640, 480); 3];
        let (w, h) = view::preview_size(c, ratatui::layout::Rect::new(0, 0, 120, 40)).unwrap();
        let thumbs = ["cam_high", "cam_left_wrist", "cam_right_wrist"]
            .iter()
            .enumerate()
            .map(|(i, name)| Thumbnail {
                camera: name.to_string(),
                width: w,
                height: h,
                rgb: (0..w * h)
                    .map(|k| {
                        [
                            (k % w * 255 / w) as u8,
                            (k / w * 255 / h) as u8,
                            80 * i as u8,
                        ]
                    })
                    .collect(),
                seq: 1,
                stamp: 30.0,
            })
            .collect();
        c.previews = Some(std::sync::Arc::new(thumbs));
    }

    #[test]
    fn the_camera_preview_shows_at_120x40_and_says_why_not_at_80x24() {
        use ratatui::layout::Rect;
        let snap = idle();
        let mut c = console(&Theme::dark());
        with_cameras(&mut c);
        // 120x40: a row of three half-block thumbnails (16 rows of the sim's 4:3 at 14 px tall).
        assert_eq!(
            view::preview_size(&c, Rect::new(0, 0, 120, 40)),
            Some((18, 14))
        );
        let mut term = Terminal::new(TestBackend::new(120, 40)).unwrap();
        term.draw(|f| view::draw(f, &c, &snap)).unwrap();
        let buf = term.backend().buffer().clone();
        let pixels = |buf: &Buffer| {
            (0..buf.area.height)
                .flat_map(|y| (0..buf.area.width).map(move |x| (x, y)))
                .filter(|&(x, y)| {
                    let cell = &buf[(x, y)];
                    cell.symbol() == "▀" && matches!(cell.fg, Color::Rgb(..))
                })
                .count()
        };
        assert_eq!(pixels(&buf), 3 * 18 * 7);
        // The upper pixel of the first cell is the ramp's first pixel, the lower one the next row's.
        let text = render_text(&buf, &c.theme);
        let row = text.lines().position(|l| l.contains("cam_high")).unwrap() as u16 + 1;
        let first = &buf[(1, row)];
        assert_eq!(first.fg, Color::Rgb(0, 0, 0));
        assert_eq!(first.bg, Color::Rgb(0, 255 / 14, 0));
        assert!(text.contains("cam_left_wrist") && text.contains("cam_right_wrist"));
        assert!(!text.contains("camera preview: needs"));
        insta::assert_snapshot!("camera_preview_120x40_dark", text);

        // 80x24: no room; the preview is hidden and the Messages panel says so.
        assert_eq!(view::preview_size(&c, Rect::new(0, 0, 80, 24)), None);
        let out = draw(&c, &snap, 80, 24);
        assert!(!out.contains('▀'), "{out}");
        assert!(out.contains("camera preview: needs 36 rows"), "{out}");
        insta::assert_snapshot!("camera_preview_80x24_dark", out);

        // The toggle key hides it where there is room (and there is nothing to say then).
        key(&mut c, &snap, KeyCode::Char('V'), KeyModifiers::SHIFT);
        assert!(!c.show_preview);
        assert_eq!(view::preview_size(&c, Rect::new(0, 0, 120, 40)), None);
        let mut term = Terminal::new(TestBackend::new(120, 40)).unwrap();
        term.draw(|f| view::draw(f, &c, &snap)).unwrap();
        assert_eq!(pixels(term.backend().buffer()), 0);
        assert!(!draw(&c, &snap, 80, 24).contains("camera preview"));
    }

    #[test]
    fn quit_asks_only_while_recording() {
        let mut c = console(&Theme::dark());
        let e = key(&mut c, &idle(), KeyCode::Char('c'), KeyModifiers::CONTROL);
        assert!(e.contains(&Effect::Quit));
        let snap = busy();
        let e = key(&mut c, &snap, KeyCode::Char('c'), KeyModifiers::CONTROL);
        assert!(!e.contains(&Effect::Quit));
        assert!(matches!(c.overlay, untether::ui::Overlay::Confirm(_)));
        assert!(
            key(&mut c, &snap, KeyCode::Char('w'), KeyModifiers::NONE).is_empty(),
            "overlay swallows keys"
        );
        let e = key(&mut c, &snap, KeyCode::Char('n'), KeyModifiers::NONE);
        assert!(e.is_empty() && c.overlay == untether::ui::Overlay::None);
        key(&mut c, &snap, KeyCode::Char('Q'), KeyModifiers::SHIFT);
        let e = key(&mut c, &snap, KeyCode::Char('y'), KeyModifiers::NONE);
        assert!(e.contains(&Effect::Quit));
        // Without a dataset nothing is recorded, even if the core toggled its flag: no REC, no question.
        let mut s = idle();
        s.recording.dataset = None;
        s.status.recording = true;
        let out = draw(&c, &s, 120, 40);
        assert!(!out.contains("REC"), "{out}");
        assert!(key(&mut c, &s, KeyCode::Char('c'), KeyModifiers::CONTROL).contains(&Effect::Quit));
    }

    /// Review C7: raw mode turns Ctrl-C into a key, so every overlay must still quit on it, and the
    /// The task editor edits like a line editor (UX S11) and never closes silently on an empty task.
    #[test]
    fn the_task_editor_edits_like_a_line_editor_and_refuses_an_empty_task() {
        use untether::ui::Overlay;
        let mut c = console(&Theme::dark());
        let s = idle();
        key(&mut c, &s, KeyCode::Char('E'), KeyModifiers::SHIFT);
        let text = |c: &Console| match &c.overlay {
            Overlay::EditTask(t) => t.text().to_string(),
            o => panic!("{o:?}"),
        };
        // Clear whatever the snapshot's task is, then type, move and insert.
        key(&mut c, &s, KeyCode::Char('u'), KeyModifiers::CONTROL);
        assert_eq!(text(&c), "");
        for ch in "the tube".chars() {
            key(&mut c, &s, KeyCode::Char(ch), KeyModifiers::NONE);
        }
        key(&mut c, &s, KeyCode::Home, KeyModifiers::NONE);
        for ch in "pick ".chars() {
            key(&mut c, &s, KeyCode::Char(ch), KeyModifiers::NONE);
        }
        assert_eq!(text(&c), "pick the tube");
        key(&mut c, &s, KeyCode::End, KeyModifiers::NONE);
        key(&mut c, &s, KeyCode::Char('w'), KeyModifiers::CONTROL);
        assert_eq!(text(&c), "pick the ");
        key(&mut c, &s, KeyCode::Left, KeyModifiers::NONE);
        key(&mut c, &s, KeyCode::Backspace, KeyModifiers::NONE);
        assert_eq!(text(&c), "pick th ");
        key(&mut c, &s, KeyCode::Delete, KeyModifiers::NONE);
        assert_eq!(text(&c), "pick th");
        // An empty task is refused with a reason, and the editor stays open.
        key(&mut c, &s, KeyCode::Char('u'), KeyModifiers::CONTROL);
        let e = key(&mut c, &s, KeyCode::Enter, KeyModifiers::NONE);
        assert!(e.is_empty(), "{e:?}");
        match &c.overlay {
            Overlay::EditTask(t) => {
                assert!(t.refused.is_some_and(|w| w.contains("cannot be empty")))
            }
            o => panic!("the editor closed: {o:?}"),
        }
        for ch in "wipe".chars() {
            key(&mut c, &s, KeyCode::Char(ch), KeyModifiers::NONE);
        }
        let e = key(&mut c, &s, KeyCode::Enter, KeyModifiers::NONE);
        assert!(e.contains(&Effect::SetTask("wipe".into())), "{e:?}");
        assert_eq!(c.overlay, Overlay::None);
    }

    /// stop key must still reach the core (the pad may be driving while the operator types).
    #[test]
    fn ctrl_c_and_stop_work_in_the_task_editor_and_the_quit_question() {
        use untether::teleop::CoreAction;
        use untether::ui::Overlay;
        let mut c = console(&Theme::dark());
        let s = idle();
        key(&mut c, &s, KeyCode::Char('E'), KeyModifiers::SHIFT);
        assert!(matches!(c.overlay, Overlay::EditTask(_)));
        let before = match &c.overlay {
            Overlay::EditTask(t) => t.text().to_string(),
            o => panic!("{o:?}"),
        };
        assert_eq!(
            key(&mut c, &s, KeyCode::Char(' '), KeyModifiers::NONE),
            vec![Effect::Core(CoreAction::Stop)],
            "Space stops in the task editor"
        );
        key(&mut c, &s, KeyCode::Char('x'), KeyModifiers::NONE);
        assert!(
            matches!(&c.overlay, Overlay::EditTask(t) if t.text() == format!("{before} x")),
            "and still types a space: {:?}",
            c.overlay
        );
        let e = key(&mut c, &s, KeyCode::Char('c'), KeyModifiers::CONTROL);
        assert!(e.contains(&Effect::Quit), "{e:?}");
        assert_eq!(c.overlay, Overlay::None);

        // While recording, Ctrl-C asks; in the question Space stops and Ctrl-C again quits.
        let mut c = console(&Theme::dark());
        let rec = busy();
        key(&mut c, &rec, KeyCode::Char('E'), KeyModifiers::SHIFT);
        let e = key(&mut c, &rec, KeyCode::Char('c'), KeyModifiers::CONTROL);
        assert!(!e.contains(&Effect::Quit));
        assert!(matches!(c.overlay, Overlay::Confirm(_)));
        assert_eq!(
            key(&mut c, &rec, KeyCode::Char(' '), KeyModifiers::NONE),
            vec![Effect::Core(CoreAction::Stop)],
            "Space stops in the quit question"
        );
        assert!(matches!(c.overlay, Overlay::Confirm(_)), "and keeps asking");
        let e = key(&mut c, &rec, KeyCode::Char('c'), KeyModifiers::CONTROL);
        assert!(e.contains(&Effect::Quit), "{e:?}");
        assert_eq!(c.overlay, Overlay::None);
    }

    #[test]
    fn keys_become_holds_core_actions_and_releases() {
        use untether::input::keyboard::HoldAction;
        use untether::teleop::{Axis, Button, CoreAction};
        let mut c = console(&Theme::dark());
        let s = idle();
        assert_eq!(
            key(&mut c, &s, KeyCode::Char('w'), KeyModifiers::NONE),
            vec![Effect::Press(
                KeyCode::Char('w'),
                HoldAction::Axis {
                    axis: Axis::LeftY,
                    value: 1.0,
                    with: None
                }
            )]
        );
        assert_eq!(
            key(&mut c, &s, KeyCode::Up, KeyModifiers::NONE),
            vec![Effect::Press(
                KeyCode::Up,
                HoldAction::Axis {
                    axis: Axis::RightY,
                    value: 1.0,
                    with: Some(Button::L2)
                }
            )]
        );
        assert_eq!(
            key(&mut c, &s, KeyCode::Char('1'), KeyModifiers::NONE),
            vec![Effect::Core(CoreAction::SelectArm(ArmSelection::Left))]
        );
        assert_eq!(
            key(&mut c, &s, KeyCode::Enter, KeyModifiers::NONE),
            vec![Effect::Core(CoreAction::ToggleRecording)]
        );
        let rel = c.handle_key(
            KeyEvent::new_with_kind(
                KeyCode::Char('w'),
                KeyModifiers::NONE,
                KeyEventKind::Release,
            ),
            &s,
        );
        assert_eq!(rel, vec![Effect::Release(KeyCode::Char('w'))]);
        let rep = c.handle_key(
            KeyEvent::new_with_kind(KeyCode::Char('1'), KeyModifiers::NONE, KeyEventKind::Repeat),
            &s,
        );
        assert!(rep.is_empty(), "one-shot actions ignore repeats");
        // Opening help lets go of every held key.
        assert_eq!(
            key(&mut c, &s, KeyCode::Char('?'), KeyModifiers::NONE),
            vec![Effect::ReleaseAll]
        );
        assert!(key(&mut c, &s, KeyCode::Char('w'), KeyModifiers::NONE).is_empty());
    }

    #[test]
    fn help_is_generated_from_the_keymap() {
        let user = "[teleop]\nkeymap = [{ on = \"<F7>\", run = \"home both\", desc = \"park both arms now\" }]\n";
        let km = Keymap::parse("u.toml", user, Some(&Keymap::default_keymap())).unwrap();
        let mut c = Console::new(
            km,
            Theme::dark(),
            KeyMode::ReleaseEvents,
            &TeleopConfig::default(),
        );
        let s = idle();
        key(&mut c, &s, KeyCode::Char('?'), KeyModifiers::NONE);
        let out = draw(&c, &s, 120, 40);
        assert!(out.contains("key release events"), "{out}");
        let text: String = view::help_lines(&c, 200)
            .iter()
            .map(|l| l.to_string() + "\n")
            .collect();
        assert!(text.contains("<F7>  park both arms now"), "{text}");
    }

    /// The first take of a session without a task asks for one (UX B2): the record key opens the task
    /// editor, Enter sets the task and starts the take; Esc starts nothing; with a task it records at
    /// once.
    #[test]
    fn the_record_key_asks_for_a_task_first() {
        use untether::teleop::CoreAction;
        let mut s = idle();
        s.recording.dataset = Some("/data/untether/20261223-2200".into());
        s.recording.task = String::new();
        let mut c = console(&Theme::dark());
        assert_eq!(
            key(&mut c, &s, KeyCode::Enter, KeyModifiers::NONE),
            vec![Effect::ReleaseAll]
        );
        let screen = draw(&c, &s, 120, 40);
        assert!(screen.contains("The take needs a task"), "{screen}");
        assert!(screen.contains("record"), "{screen}");
        for ch in "wipe".chars() {
            key(&mut c, &s, KeyCode::Char(ch), KeyModifiers::NONE);
        }
        assert_eq!(
            key(&mut c, &s, KeyCode::Enter, KeyModifiers::NONE),
            vec![
                Effect::SetTask("wipe".into()),
                Effect::Core(CoreAction::ToggleRecording)
            ]
        );
        // Cancelled: nothing starts, and the next editor is the plain one.
        key(&mut c, &s, KeyCode::Enter, KeyModifiers::NONE);
        assert!(key(&mut c, &s, KeyCode::Esc, KeyModifiers::NONE).is_empty());
        key(&mut c, &s, KeyCode::Char('E'), KeyModifiers::SHIFT);
        assert!(!c.records_after_task());
        key(&mut c, &s, KeyCode::Esc, KeyModifiers::NONE);
        // With a task the key records at once.
        s.recording.task = "wipe".into();
        assert_eq!(
            key(&mut c, &s, KeyCode::Enter, KeyModifiers::NONE),
            vec![Effect::Core(CoreAction::ToggleRecording)]
        );
    }

    /// A task chosen on the pad while the console asks for one becomes the editor's text (Enter keeps
    /// it); the take the pad then starts closes the question.
    #[test]
    fn a_task_chosen_on_the_pad_fills_the_open_editor_and_a_started_take_closes_it() {
        let mut s = task_listed(None, "");
        let mut c = console(&Theme::dark());
        three_tasks(&mut c);
        c.observe(&s);
        key(&mut c, &s, KeyCode::Enter, KeyModifiers::NONE);
        assert!(c.records_after_task());
        // Nothing new from the pad: the editor keeps what is typed.
        key(&mut c, &s, KeyCode::Char('x'), KeyModifiers::NONE);
        c.observe(&s);
        assert!(matches!(&c.overlay, Overlay::EditTask(e) if e.text() == "x"));
        s = task_listed(Some(1), "wipe the table");
        c.observe(&s);
        assert!(matches!(&c.overlay, Overlay::EditTask(e) if e.text() == "wipe the table"));
        let screen = draw(&c, &s, 80, 24);
        assert!(screen.contains("wipe the table"), "{screen}");
        // The pad's Circle started the take: the question is answered.
        s.status.recording = true;
        s.recording.active = true;
        c.observe(&s);
        assert_eq!(c.overlay, Overlay::None);
        assert!(!c.records_after_task());
    }

    #[test]
    fn repeated_messages_show_once_with_their_count() {
        let c = console(&Theme::dark());
        let mut s = idle();
        let msg = |t: f64, text: &str| {
            (
                t,
                Message {
                    level: Level::Warn,
                    text: text.into(),
                },
            )
        };
        s.messages = vec![
            msg(1.0, "Input lost or stale: arms hold, base stopped"),
            msg(1.5, "Input back"),
            msg(2.0, "left arm at the z floor"),
            msg(2.5, "left arm at the z floor"),
            msg(3.0, "left arm at the z floor"),
        ];
        let screen = draw(&c, &s, 120, 40);
        assert!(screen.contains("left arm at the z floor ×3"), "{screen}");
        assert_eq!(
            screen.matches("left arm at the z floor").count(),
            1,
            "{screen}"
        );
        // The newest repeat's time, and the older messages still below the run.
        assert!(screen.contains("3.0s"), "{screen}");
        assert!(screen.contains("Input back"), "{screen}");
    }

    /// The help scrolls to its end and no further: the first key back moves it.
    #[test]
    fn the_help_scrolls_to_its_end_and_the_first_key_back_moves_it() {
        let mut c = console(&Theme::dark());
        let s = idle();
        key(&mut c, &s, KeyCode::Char('?'), KeyModifiers::NONE);
        let top = draw(&c, &s, 80, 24);
        assert!(top.contains("more below"), "{top}");
        let mut end = String::new();
        for _ in 0..40 {
            key(&mut c, &s, KeyCode::PageDown, KeyModifiers::NONE);
            end = draw(&c, &s, 80, 24);
        }
        assert!(!end.contains("more below"), "{end}");
        key(&mut c, &s, KeyCode::Up, KeyModifiers::NONE);
        let back = draw(&c, &s, 80, 24);
        assert!(back.contains("more below"), "{back}");
        assert_ne!(back, end);
    }

    /// UX item 6: a scrollable message history. The panel shows the newest that fit; `L` shows every
    /// kept message (repeats collapsed), ↑ goes back to the oldest, ↓ forward, Esc closes.
    #[test]
    fn the_message_history_scrolls_back_to_the_oldest_message() {
        let mut c = console(&Theme::dark());
        let mut s = idle();
        s.messages = (0..60)
            .map(|i| {
                (
                    i as f64,
                    Message {
                        level: Level::Info,
                        text: format!("message number {i:02}"),
                    },
                )
            })
            .collect();
        // Two runs of repeats collapse in the history too.
        for t in [60.0, 61.0, 62.0] {
            s.messages.push((
                t,
                Message {
                    level: Level::Warn,
                    text: "left arm at the z floor".into(),
                },
            ));
        }
        let main = draw(&c, &s, 100, 30);
        assert!(!main.contains("message number 00"), "{main}");
        assert_eq!(
            key(&mut c, &s, KeyCode::Char('L'), KeyModifiers::SHIFT),
            vec![Effect::ReleaseAll]
        );
        let newest = draw(&c, &s, 100, 30);
        assert!(newest.contains("Messages: 61"), "{newest}");
        assert!(newest.contains("left arm at the z floor ×3"), "{newest}");
        assert!(!newest.contains("message number 00"), "{newest}");
        for _ in 0..4 {
            key(&mut c, &s, KeyCode::PageUp, KeyModifiers::NONE);
        }
        let oldest = draw(&c, &s, 100, 30);
        assert!(oldest.contains("message number 00"), "{oldest}");
        assert!(!oldest.contains("z floor"), "{oldest}");
        // Scrolling past the oldest stays there, and stores no rows past it: the first key back
        // moves the view.
        for _ in 0..5 {
            key(&mut c, &s, KeyCode::PageUp, KeyModifiers::NONE);
            assert!(draw(&c, &s, 100, 30).contains("message number 00"));
        }
        key(&mut c, &s, KeyCode::Down, KeyModifiers::NONE);
        let back = draw(&c, &s, 100, 30);
        assert!(!back.contains("message number 00"), "{back}");
        assert!(back.contains("message number 01"), "{back}");
        key(&mut c, &s, KeyCode::Esc, KeyModifiers::NONE);
        assert!(!draw(&c, &s, 100, 30).contains("Messages: 61"));
        // At 80x24 it fits too.
        key(&mut c, &s, KeyCode::Char('L'), KeyModifiers::SHIFT);
        let small = draw(&c, &s, 80, 24);
        assert!(small.contains("z floor ×3"), "{small}");
    }
}
