//! A take's first frames under load (issue 14): the next take's encoders are started ahead, so a take
//! start — a re-record above all, which discards and starts in one tick — hands its first frames to
//! running ffmpegs, and no tick of a take's first second is dropped while the machine is busy.

use crate::support::{open_files_under, untether_cmd, validate_with_lerobot, wait_until, Script};
use serde_json::Value;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Threads that keep `n` cores busy until dropped (the machine loaded as by a build beside it).
struct Burners {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Burners {
    fn start(n: usize) -> Burners {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 1u64;
                    while !stop.load(Ordering::Relaxed) {
                        for _ in 0..10_000 {
                            x = std::hint::black_box(
                                x.wrapping_mul(6364136223846793005).wrapping_add(1),
                            );
                        }
                    }
                })
            })
            .collect();
        Burners { stop, threads }
    }
}

impl Drop for Burners {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Record, record and re-record (discard and start again in one press), record once more: 2 s takes
/// on the wall clock, 2.5 s between a stop and the next start (a save holds the recorder thread up
/// to ~3 s on a loaded machine), with a core's worth of burner thread running beside whatever else
/// the machine runs. Every take used the encoders started ahead of it; every take whose recorder
/// thread was keeping up when it started (the first always) lost none of its first two seconds (the
/// recorder's own count, the discarded take's too), and its saved episode begins at the tick the take
/// started with every tick of its first second (the sidecar's control-tick runs against the trace);
/// the dataset passes the real lerobot validator; nothing of the warm encoders is left at the end.
#[test]
fn takes_and_a_re_record_under_load_keep_their_first_second() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let trace = tmp.path().join("t.jsonl");
    let script = Script::new()
        .tap(1.5, "circle", 0.05)
        .axis(1.6, "left_y", 0.6)
        .tap(3.5, "circle", 0.05)
        .tap(6.0, "circle", 0.05)
        .raw(r#"{"t":8.0,"action":"rerecord"}"#)
        .tap(10.0, "circle", 0.05)
        .tap(12.5, "circle", 0.05)
        .tap(14.5, "circle", 0.05)
        .end(15.0)
        .write(&tmp.path().join("s.jsonl"));
    let out = {
        let _load = Burners::start(1);
        untether_cmd()
            .args(["teleop", "--headless", "--realtime", "--task", "load"])
            .arg("--script")
            .arg(&script)
            .arg("--dataset")
            .arg(&ds)
            .arg("--trace")
            .arg(&trace)
            .env("UNTETHER_TIMING", "1")
            .env_remove("UNTETHER_VIDEO_ENCODER")
            .output()
            .unwrap()
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");

    // Where each take started: the first tick of a recording run, and the tick of a re-record.
    let lines: Vec<Value> = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let mut starts = Vec::new();
    let mut was_recording = false;
    let mut last_tick = None;
    for v in &lines {
        if let Some(tick) = v["tick"].as_u64() {
            let rec = v["recording"] == Value::Bool(true);
            if rec && !was_recording {
                starts.push(tick);
            }
            was_recording = rec;
            last_tick = Some(tick);
        } else if v["message"]
            .as_str()
            .is_some_and(|m| m.starts_with("Re-record"))
        {
            starts.push(last_tick.expect("a re-record before any tick"));
        }
    }
    assert_eq!(starts.len(), 4, "takes started at ticks {starts:?}");
    // The recorder's own account of each take: how far behind its thread was when the take started
    // (a thread already a queue behind is a machine too busy to encode three cameras live, which no
    // take start can fix: such a take is not held to the rule, and says so), the encoders it was
    // handed, and the ticks the loop dropped in its first 2 s.
    let timing = |take: usize, what: &str| -> String {
        let head = format!("untether timing: take {take}: ");
        stderr
            .lines()
            .find(|l| l.starts_with(&head) && l.contains(what))
            .unwrap_or_else(|| panic!("no {what:?} line for take {take}\n{stderr}"))
            .to_string()
    };
    let mut held = Vec::new();
    for take in 1..=4 {
        let line = timing(take, " encoders warm");
        assert!(line.contains("3 of 3 encoders warm"), "{line}\n{stderr}");
        let waited: usize = line
            .split(": ")
            .nth(2)
            .and_then(|w| w.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{line}"));
        if waited >= 25 {
            eprintln!(
                "take {take} started {waited} frames behind: the machine is too busy, not held"
            );
            continue;
        }
        held.push(take);
        let ended = timing(take, ": ended; ");
        assert!(
            ended.ends_with(" 0 ticks dropped in its first 2.0 s"),
            "{ended}\n{stderr}"
        );
    }
    // The first take starts with an idle recorder: at least it is always held to the rule.
    assert!(held.contains(&1), "{stderr}");
    // The data agrees: a saved episode (takes 1, 3 and 4; the second was discarded by the
    // re-record) begins at the tick its take started and has every tick of its first second.
    let notes: Value =
        serde_json::from_str(&std::fs::read_to_string(ds.join(".untether/episodes.json")).unwrap())
            .unwrap();
    for (ep, take) in [1, 3, 4].into_iter().enumerate() {
        if !held.contains(&take) {
            continue;
        }
        let start = starts[take - 1];
        let runs: Vec<[u64; 2]> =
            serde_json::from_value(notes["episodes"][ep.to_string()]["input"]["ticks"].clone())
                .unwrap_or_else(|e| panic!("episode {ep}'s ticks: {e}\n{notes:#}"));
        assert_eq!(
            runs[0][0],
            start,
            "episode {ep} lost the first {} ticks of its take: {runs:?}\n{stderr}",
            runs[0][0] - start
        );
        assert!(
            runs[0][1] - runs[0][0] >= 50,
            "episode {ep} dropped ticks in its first second: {runs:?}\n{stderr}"
        );
    }
    assert!(
        !ds.join(".untether/warm").exists(),
        "the warm folder outlived the session"
    );
    wait_until(
        "no process to hold a file of the dataset",
        Duration::from_secs(30),
        Duration::from_millis(20),
        || open_files_under(&ds).is_empty().then_some(()),
    );
    validate_with_lerobot(&ds);
}
