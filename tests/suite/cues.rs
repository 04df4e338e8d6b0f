//! Cues off the screen (issue 14): a scripted session on the simulator (a take started, both arms
//! pushed into the front wall, the left arm blocked, the take saved, another discarded, the pad
//! lost) gives each event its own cue, once per edge, through the player to a fake force-feedback
//! device, the bell and the spoken prompt.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use untether::app::cues::{spawn_player, CueSinks};
use untether::input::script::{parse_script, ScriptDevice};
use untether::kinematics::ArmModel;
use untether::robot::{CameraMode, SimRobot};
use untether::runtime::{spawn, RuntimeParts, SimClock};
use untether::teleop::cues::{Cue, CueEvent, Pulse};
use untether::teleop::{Side, TeleopConfig};

/// A recorder that takes every command, says it has `n` saved episodes and that each stop saved one.
#[derive(Clone, Default)]
struct Counting(Arc<Mutex<u64>>, Vec<untether::runtime::RecorderNotice>);

impl untether::runtime::RecorderSink for Counting {
    fn send(&mut self, cmd: untether::runtime::RecorderCommand) {
        if cmd == untether::runtime::RecorderCommand::Stop {
            let mut n = self.0.lock().unwrap();
            self.1.push(untether::runtime::RecorderNotice {
                level: untether::teleop::Level::Info,
                text: format!("episode {} saved", *n),
                ended_take: None,
                outcome: Some(untether::runtime::TakeOutcome::Saved { episode: *n }),
            });
            *n += 1;
        }
    }
    fn take_notices(&mut self) -> Vec<untether::runtime::RecorderNotice> {
        std::mem::take(&mut self.1)
    }
    fn snapshot(&self) -> untether::runtime::RecordingSnapshot {
        let n = *self.0.lock().unwrap();
        untether::runtime::RecordingSnapshot {
            episodes: (0..n)
                .map(|i| untether::runtime::EpisodeRow {
                    index: i,
                    length: 1,
                    duration_s: 0.02,
                    task: String::new(),
                    label: String::new(),
                    rate_hz: 50.0,
                    flags: Vec::new(),
                })
                .collect(),
            ..Default::default()
        }
    }
}

const SCRIPT: &str = r#"{"t":0.2,"press":"circle"}
{"t":0.3,"release":"circle"}
{"t":0.4,"axis":"left_y","value":1.0}
{"t":4.5,"axis":"left_y","value":0.0}
{"t":4.8,"sim":"block","arm":"left"}
{"t":5.0,"axis":"left_y","value":-1.0}
{"t":6.5,"axis":"left_y","value":0.0}
{"t":6.6,"sim":"unblock","arm":"left"}
{"t":8.0,"press":"circle"}
{"t":8.1,"release":"circle"}
{"t":8.5,"press":"circle"}
{"t":8.6,"release":"circle"}
{"t":9.0,"press":"square"}
{"t":9.1,"release":"square"}
{"t":9.5,"disconnect":true}
{"t":10.0,"end":true}"#;

#[test]
fn each_event_gives_its_own_cue_once_through_rumble_bell_and_speech() {
    let felt: Arc<Mutex<Vec<&'static [Pulse]>>> = Arc::default();
    let bell = Arc::new(AtomicU64::new(0));
    let tmp = tempfile::tempdir().unwrap();
    let said = tmp.path().join("said.txt");
    // A speech command that writes what it is told (espeak-ng's place), one line per prompt.
    let speak = tmp.path().join("speak");
    std::fs::write(
        &speak,
        format!("#!/bin/sh\necho \"$1\" >> {}\n", said.display()),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&speak, std::fs::Permissions::from_mode(0o755)).unwrap();

    let mut cfg = TeleopConfig::default();
    // Faster arms: the front wall (x_max) within the first seconds.
    cfg.arm.linear_speed = 0.3;
    cfg.cues.speech = true;
    cfg.cues.speech_command = speak.display().to_string();
    // Every event, one after the other: no refractory to wait for in this short session.
    cfg.cues.refractory_s = 0.0;
    let f = felt.clone();
    let (tx, player) = spawn_player(
        cfg.cues.clone(),
        CueSinks {
            rumble: Some(Box::new(move |p| f.lock().unwrap().push(p))),
            bell: Some(bell.clone()),
        },
    )
    .unwrap();
    // The loop's events, seen on the way to the player.
    let (spy_tx, spy_rx) = crossbeam_channel::unbounded::<CueEvent>();
    let forward = std::thread::spawn(move || {
        let mut seen = Vec::new();
        for e in spy_rx {
            seen.push(e.clone());
            tx.send(e).unwrap();
        }
        seen
    });
    let mut p = RuntimeParts::new(
        Box::new(SimRobot::new(ArmModel::vx300s(), CameraMode::Off)),
        cfg,
        ArmModel::vx300s(),
    );
    p.clock = Box::new(SimClock::new());
    p.devices.push(Box::new(ScriptDevice::from_events(
        "cues",
        parse_script(SCRIPT, "cues").unwrap(),
    )));
    p.recorder = Some(Box::new(Counting::default()));
    p.cues = Some(spy_tx);
    spawn(p).unwrap().join();
    let seen = forward.join().unwrap();
    player.join().unwrap();

    let cues: Vec<(Cue, Option<Side>)> = seen.iter().map(|e| (e.cue, e.side)).collect();
    let count = |c: Cue, s: Option<Side>| cues.iter().filter(|x| **x == (c, s)).count();
    // Two takes started; the first saved as episode 0, the second discarded.
    assert_eq!(count(Cue::RecordingStarted, None), 2, "{cues:?}");
    assert_eq!(count(Cue::TakeSaved, None), 1, "{cues:?}");
    assert_eq!(count(Cue::TakeDiscarded, None), 1, "{cues:?}");
    let started: Vec<Option<u64>> = seen
        .iter()
        .filter(|e| e.cue == Cue::RecordingStarted)
        .map(|e| e.episode)
        .collect();
    assert_eq!(started, vec![Some(0), Some(1)]);
    // Both arms reach the front wall once each (held there: one edge, not one cue per tick).
    for s in Side::BOTH {
        assert_eq!(count(Cue::LimitContact, Some(s)), 1, "{cues:?}");
    }
    assert!(count(Cue::Blocked, Some(Side::Left)) >= 1, "{cues:?}");
    assert_eq!(count(Cue::Blocked, Some(Side::Right)), 0, "{cues:?}");
    assert_eq!(count(Cue::InputStale, None), 1, "{cues:?}");
    let pos = |c: Cue| cues.iter().position(|x| x.0 == c).unwrap();
    assert!(pos(Cue::RecordingStarted) < pos(Cue::LimitContact));
    assert!(pos(Cue::LimitContact) < pos(Cue::Blocked));
    assert!(pos(Cue::TakeSaved) < pos(Cue::TakeDiscarded));
    assert!(pos(Cue::TakeDiscarded) < pos(Cue::InputStale));

    // The fake pad felt each event's own pattern, in order.
    let want: Vec<&'static [Pulse]> = seen.iter().map(|e| e.cue.pattern()).collect();
    assert_eq!(*felt.lock().unwrap(), want);
    // The bell rang for the events of `bell_on` (not for the wall touches).
    let bell_on = TeleopConfig::default().cues.bell_on;
    let bells = seen.iter().filter(|e| bell_on.contains(&e.cue)).count() as u64;
    assert!(bells >= 5);
    assert_eq!(bell.load(Ordering::Relaxed), bells);
    // The prompts were spoken (one at a time: a prompt still running skips the next).
    let text = std::fs::read_to_string(&said).unwrap_or_default();
    assert!(text.contains("recording episode 0"), "{text}");
}

/// The cues of a session of two takes recorded by the real recorder at a rate floor above the loop's
/// own rate (every take is slow), with the slow takes refused or kept.
fn take_cues(refuse_slow: bool) -> (Vec<CueEvent>, Vec<String>) {
    use untether::recorder::{Recorder, RecorderConfig};
    let tmp = tempfile::tempdir().unwrap();
    let mut rc = RecorderConfig::new(&tmp.path().join("ds"), Vec::new(), "pick");
    // The simulated clock: the recorder answers each start and stop on the tick that asked.
    rc.lossless = true;
    rc.min_rate_hz = 60.0;
    rc.refuse_slow = refuse_slow;
    let (rec, _) = Recorder::start(rc).unwrap();
    let (tx, rx) = crossbeam_channel::unbounded::<CueEvent>();
    let mut p = RuntimeParts::new(
        Box::new(SimRobot::new(ArmModel::vx300s(), CameraMode::Off)),
        TeleopConfig::default(),
        ArmModel::vx300s(),
    );
    p.clock = Box::new(SimClock::new());
    let script = r#"{"t":0.2,"press":"circle"}
{"t":0.3,"release":"circle"}
{"t":1.2,"press":"circle"}
{"t":1.3,"release":"circle"}
{"t":1.6,"press":"circle"}
{"t":1.7,"release":"circle"}
{"t":2.6,"press":"circle"}
{"t":2.7,"release":"circle"}
{"t":3.0,"end":true}"#;
    p.devices.push(Box::new(ScriptDevice::from_events(
        "takes",
        parse_script(script, "takes").unwrap(),
    )));
    p.recorder = Some(Box::new(rec));
    p.cues = Some(tx);
    let h = spawn(p).unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !h.is_finished() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // The messages as the console would show them (the last snapshot the loop published).
    let messages = h
        .snapshot()
        .messages
        .iter()
        .map(|(_, m)| m.text.clone())
        .collect();
    let exit = h.join();
    assert!(
        matches!(exit.reason, untether::runtime::ExitReason::InputEnded),
        "{:?}",
        exit.reason
    );
    (rx.try_iter().collect(), messages)
}

#[test]
fn a_take_refused_as_too_slow_cues_not_saved_and_a_kept_one_cues_saved() {
    let (cues, msgs) = take_cues(true);
    let takes: Vec<(Cue, Option<u64>)> = cues.iter().map(|e| (e.cue, e.episode)).collect();
    assert_eq!(
        takes,
        vec![
            (Cue::RecordingStarted, Some(0)),
            (Cue::TakeDiscarded, Some(0)),
            (Cue::RecordingStarted, Some(0)),
            (Cue::TakeDiscarded, Some(0)),
        ],
        "a refused take must not feel saved"
    );
    assert_eq!(cues[1].spoken(), "take not saved");
    assert!(
        msgs.iter()
            .any(|m| m.starts_with("take not saved: it ran at 50.0 Hz")),
        "{msgs:?}"
    );
    assert!(!msgs.iter().any(|m| m.starts_with("episode ")), "{msgs:?}");

    // The same takes kept (flagged slow): each is cued saved with its episode, once it is on disk.
    let (cues, msgs) = take_cues(false);
    let takes: Vec<(Cue, Option<u64>)> = cues.iter().map(|e| (e.cue, e.episode)).collect();
    assert_eq!(
        takes,
        vec![
            (Cue::RecordingStarted, Some(0)),
            (Cue::TakeSaved, Some(0)),
            (Cue::RecordingStarted, Some(1)),
            (Cue::TakeSaved, Some(1)),
        ]
    );
    assert!(
        msgs.iter().any(|m| m.starts_with("episode 1 saved: ")),
        "{msgs:?}"
    );
}

/// Walking the task list quickly: each choice cuts the previous task prompt short, so the operator
/// hears where they stopped, not the first of their presses.
#[test]
fn a_newer_task_choice_is_said_instead_of_the_older_one() {
    let tmp = tempfile::tempdir().unwrap();
    let said = tmp.path().join("said.txt");
    // A slow speaker: it says its text only after 0.4 s.
    let speak = tmp.path().join("speak");
    std::fs::write(
        &speak,
        format!("#!/bin/sh\nsleep 0.4\necho \"$1\" >> {}\n", said.display()),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&speak, std::fs::Permissions::from_mode(0o755)).unwrap();
    let mut cfg = TeleopConfig::default().cues;
    cfg.speech = true;
    cfg.speech_command = speak.display().to_string();
    let (tx, player) = spawn_player(
        cfg,
        CueSinks {
            rumble: None,
            bell: None,
        },
    )
    .unwrap();
    let mut watch = untether::teleop::cues::CueWatch::default();
    let cues_cfg = TeleopConfig::default().cues;
    for (i, task) in ["pick the cup", "wipe the table", "open the drawer"]
        .iter()
        .enumerate()
    {
        tx.send(watch.task(&cues_cfg, i, task, i as f64 * 0.1).unwrap())
            .unwrap();
    }
    drop(tx);
    player.join().unwrap();
    assert_eq!(
        std::fs::read_to_string(&said).unwrap(),
        "task 3: open the drawer\n"
    );
}
