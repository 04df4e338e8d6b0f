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
/// the machine runs. Every saved episode begins at the tick its take started and its first second has
/// every tick (the sidecar's control-tick runs against the trace); every take used the encoders
/// started ahead of it and lost none of its first two seconds (the recorder's own count, the
/// discarded take's too); the dataset passes the real lerobot validator; nothing of the warm encoders
/// is left once the session ended.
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
    // The second take was discarded by the re-record: the saved episodes are takes 1, 3 and 4.
    let saved_starts = [starts[0], starts[2], starts[3]];
    let notes: Value =
        serde_json::from_str(&std::fs::read_to_string(ds.join(".untether/episodes.json")).unwrap())
            .unwrap();
    for (ep, start) in saved_starts.iter().enumerate() {
        let runs: Vec<[u64; 2]> =
            serde_json::from_value(notes["episodes"][ep.to_string()]["input"]["ticks"].clone())
                .unwrap_or_else(|e| panic!("episode {ep}'s ticks: {e}\n{notes:#}"));
        assert_eq!(
            runs[0][0],
            *start,
            "episode {ep} lost the first {} ticks of its take: {runs:?}\n{stderr}",
            runs[0][0] - start
        );
        assert!(
            runs[0][1] - runs[0][0] >= 50,
            "episode {ep} dropped ticks in its first second: {runs:?}\n{stderr}"
        );
    }
    // Every take was handed the encoders started ahead of it, and the loop dropped none of the
    // first two seconds of any take (the discarded one included).
    let lines_with = |what: &str| -> Vec<&str> {
        stderr
            .lines()
            .filter(|l| l.starts_with("untether timing: take ") && l.contains(what))
            .collect()
    };
    let started = lines_with(" encoders warm");
    assert_eq!(started.len(), 4, "{stderr}");
    for l in &started {
        assert!(l.contains("3 of 3 encoders warm"), "{l}\n{stderr}");
    }
    let ended = lines_with(": ended; ");
    assert_eq!(ended.len(), 4, "{stderr}");
    for l in &ended {
        assert!(
            l.ends_with(" 0 ticks dropped in its first 2.0 s"),
            "{l}\n{stderr}"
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
