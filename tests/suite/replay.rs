//! `untether replay` (issue 14 item 5), through the real binary on the simulator: a recorded take is
//! replayed through the safety chain and reproduces its recorded joints; a stop, stale input or a
//! blocked arm ends it with the arms holding where they were commanded; an episode outside the buffered
//! limits is refused before anything moves.

use crate::support::{self, Script};
use std::path::{Path, PathBuf};

/// One take with both sticks moving (waist, reach, height), recorded headless on the simulator.
fn record(dir: &Path) -> PathBuf {
    let s = Script::new()
        .tap(0.1, "circle", 0.05)
        .axis(0.2, "left_x", 0.8)
        .axis(0.6, "left_y", 0.6)
        .axis(1.0, "right_y", -0.7)
        .axis(1.4, "left_x", -0.5)
        .press(1.6, "triangle")
        .release(1.9, "triangle")
        .axis(2.0, "left_y", 0.0)
        .tap(2.6, "circle", 0.05)
        .end(3.0)
        .write(&dir.join("take.jsonl"));
    let ds = dir.join("ds");
    support::record_headless(&s, &ds, "wave");
    ds
}

/// The episode's action rows.
fn actions(ds: &Path, episode: usize) -> Vec<Vec<f32>> {
    let d = untether::dataset::read::Dataset::open(ds).unwrap();
    let ep = d.episodes[episode].clone();
    let s = d.load_episode(&ep).unwrap();
    let a = s.column("action").unwrap();
    (0..a.len()).map(|i| a.row(i).to_vec()).collect()
}

fn replay(ds: &Path, dir: &Path, extra: &[&str]) -> (i32, String, Vec<serde_json::Value>) {
    let trace = dir.join("replay.jsonl");
    let _ = std::fs::remove_file(&trace);
    let out = support::untether_cmd()
        .arg("replay")
        .arg(ds)
        .args(["--episode", "0", "--headless", "--trace"])
        .arg(&trace)
        .args(extra)
        .output()
        .unwrap();
    let lines = std::fs::read_to_string(&trace)
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        lines,
    )
}

fn ticks(trace: &[serde_json::Value]) -> Vec<&serde_json::Value> {
    trace.iter().filter(|l| l.get("tick").is_some()).collect()
}

fn messages(trace: &[serde_json::Value]) -> Vec<String> {
    trace
        .iter()
        .filter_map(|l| l["message"].as_str().map(String::from))
        .collect()
}

/// Both arms' commanded joints and grippers of a tick line, in the action's layout.
fn commanded(l: &serde_json::Value) -> Vec<f64> {
    let mut v = Vec::new();
    for side in ["left", "right"] {
        let a = &l["arms"][side];
        v.extend(
            a["q"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap()),
        );
        // The action stores the gripper normalised (0 closed .. 1 open, the vx300s motor range).
        v.push((a["gripper"].as_f64().unwrap() - 0.6197) / (1.6214 - 0.6197));
    }
    v
}

#[test]
fn a_replay_eases_in_reproduces_the_recorded_joints_and_goes_to_rest() {
    let work = tempfile::tempdir().unwrap();
    let ds = record(work.path());
    let want = actions(&ds, 0);
    assert!(want.len() > 100, "{}", want.len());
    let (code, err, trace) = replay(&ds, work.path(), &[]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("session ended (quit)"), "{err}");
    let ticks = ticks(&trace);
    // The ease-in comes first, then one tick per frame, in order, then the move to rest.
    let phases: Vec<&str> = ticks
        .iter()
        .filter_map(|l| l["replay"]["phase"].as_str())
        .collect();
    let first_play = phases.iter().position(|p| *p == "play").expect("played");
    assert!(first_play > 0 && phases[..first_play].iter().all(|p| *p == "easein"));
    let play: Vec<&&serde_json::Value> = ticks
        .iter()
        .filter(|l| l["replay"]["phase"] == "play")
        .collect();
    assert_eq!(play.len(), want.len());
    let mut worst: f64 = 0.0;
    for (k, l) in play.iter().enumerate() {
        assert_eq!(l["replay"]["frame"].as_u64(), Some(k as u64));
        let got = commanded(l);
        for (g, w) in got.iter().zip(&want[k]) {
            worst = worst.max((g - *w as f64).abs());
        }
        // The command is what the backend sent.
        assert_eq!(l["arms"]["left"]["sent"], l["arms"]["left"]["q"]);
    }
    // The recording holds float32s of the commands: the replay commands them back to that precision.
    assert!(worst < 1e-5, "largest difference {worst} rad");
    // Then to rest: the session ends at the sleep pose.
    let last = ticks.last().unwrap();
    let sleep = [0.0, -1.70, 1.50, 0.0, -1.70, 0.0];
    for side in ["left", "right"] {
        let q: Vec<f64> = last["arms"][side]["q"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        for (a, b) in q.iter().zip(sleep) {
            assert!((a - b).abs() < 1e-9, "{side}: {q:?}");
        }
    }
    let msgs = messages(&trace);
    assert!(
        msgs.iter()
            .any(|m| m.contains("all") && m.contains("frames played")),
        "{msgs:?}"
    );
}

/// The commanded joints of every tick after `t`.
fn commands_after(trace: &[&serde_json::Value], t: f64) -> Vec<Vec<f64>> {
    trace
        .iter()
        .filter(|l| l["t"].as_f64().unwrap() > t)
        .map(|l| commanded(l))
        .collect()
}

#[test]
fn a_stop_ends_the_replay_and_the_arms_hold_where_they_were_commanded() {
    let work = tempfile::tempdir().unwrap();
    let ds = record(work.path());
    let script = Script::new()
        .raw(r#"{"t":4.5,"action":"stop"}"#)
        .end(6.0)
        .write(&work.path().join("stop.jsonl"));
    let (code, err, trace) = replay(
        &ds,
        work.path(),
        &["--script", script.to_str().unwrap(), "--end", "home"],
    );
    assert_eq!(code, 0, "{err}");
    let ticks = ticks(&trace);
    let msgs = messages(&trace);
    assert!(
        msgs.iter()
            .any(|m| m.starts_with("Replay stopped at frame") && m.contains("the latched stop")),
        "{msgs:?}"
    );
    // From the stop on: one command, held, and no replay.
    let held = commands_after(&ticks, 4.52);
    assert!(held.len() > 50);
    assert!(
        held.windows(2).all(|w| w[0] == w[1]),
        "the arms moved after the stop"
    );
    assert!(ticks
        .iter()
        .filter(|l| l["t"].as_f64().unwrap() > 4.52)
        .all(|l| l.get("replay").is_none()));
}

#[test]
fn stale_input_or_a_blocked_arm_ends_the_replay_with_both_arms_holding() {
    let work = tempfile::tempdir().unwrap();
    let ds = record(work.path());
    // The pad (here the script) disconnects mid-replay.
    let lost = Script::new()
        .raw(r#"{"t":4.5,"disconnect":true}"#)
        .end(6.0)
        .write(&work.path().join("lost.jsonl"));
    let (code, err, trace) = replay(&ds, work.path(), &["--script", lost.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let msgs = messages(&trace);
    assert!(
        msgs.iter()
            .any(|m| m.starts_with("Replay stopped") && m.contains("input lost or stale")),
        "{msgs:?}"
    );
    let ticks_lost = ticks(&trace);
    let held = commands_after(&ticks_lost, 4.6);
    assert!(held.windows(2).all(|w| w[0] == w[1]));

    // The left arm meets an obstacle: it is held by the lead clamp, and the replay ends for both.
    let blocked = Script::new()
        .sim(4.2, "block", Some("left"))
        .end(7.0)
        .write(&work.path().join("block.jsonl"));
    let (code, err, trace) = replay(&ds, work.path(), &["--script", blocked.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let msgs = messages(&trace);
    assert!(
        msgs.iter()
            .any(|m| m.starts_with("Replay stopped") && m.contains("LEFT arm blocked")),
        "{msgs:?}"
    );
    let ticks_b = ticks(&trace);
    let stop_t = trace
        .iter()
        .find(|l| {
            l["message"]
                .as_str()
                .is_some_and(|m| m.starts_with("Replay stopped"))
        })
        .and_then(|l| l["t"].as_f64())
        .unwrap();
    let held = commands_after(&ticks_b, stop_t + 0.01);
    assert!(held.len() > 50);
    assert!(
        held.windows(2).all(|w| w[0] == w[1]),
        "an arm moved on after the stop"
    );
}

#[test]
fn an_episode_outside_the_buffered_limits_is_refused_before_anything_moves() {
    let work = tempfile::tempdir().unwrap();
    let ds = record(work.path());
    // The same arm with a waist that may only turn ±0.1 rad (buffer 0.02): the take waved wider.
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("src/config/vx300s.toml"),
    )
    .unwrap();
    let narrow = text
        .replacen("lower = [-3.141582653589793,", "lower = [-0.1,", 1)
        .replacen("upper = [3.141582653589793,", "upper = [0.1,", 1)
        .replacen("buffer = [0.3490658503988659,", "buffer = [0.02,", 1);
    assert_ne!(narrow, text);
    let desc = work.path().join("narrow.toml");
    std::fs::write(&desc, narrow).unwrap();
    let (code, err, trace) = replay(
        &ds,
        work.path(),
        &["--robot-description", desc.to_str().unwrap()],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("replay refused: episode 0 frame")
            && err.contains("_waist = ")
            && err.contains("outside the buffered joint limits")
            && err.contains("nothing was moved"),
        "{err}"
    );
    assert!(ticks(&trace).is_empty(), "the session ran");
    // A dataset without the episode gets a clear error too.
    let out = support::untether_output(&[
        "replay",
        ds.to_str().unwrap(),
        "--episode",
        "7",
        "--headless",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no episode 7"));
}
