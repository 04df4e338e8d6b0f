//! The recording rhythm (`[recording]`): an episode limit, a reset phase with a countdown, pause and
//! re-record, through the real binary (headless on the simulated clock, and the console in tmux).

use crate::support::{self, Script, Tmux};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A full teleop config (the embedded one) with the rhythm set.
fn config_with(dir: &Path, episode_s: f64, reset_s: f64) -> PathBuf {
    let text = untether::teleop::config::DEFAULT_TELEOP_TOML;
    let from = "episode_s = 0.0\nreset_s = 0.0";
    assert!(
        text.contains(from),
        "the embedded [recording] section changed"
    );
    let p = dir.join("teleop.toml");
    std::fs::write(
        &p,
        text.replace(
            from,
            &format!("episode_s = {episode_s:?}\nreset_s = {reset_s:?}"),
        ),
    )
    .unwrap();
    p
}

/// A headless session with a dataset; returns the trace lines.
fn run(dir: &Path, cfg: Option<&Path>, script: &Script) -> Vec<serde_json::Value> {
    let s = script.write(&dir.join("script.jsonl"));
    let trace = dir.join("trace.jsonl");
    let mut cmd = support::untether_cmd();
    cmd.args(["teleop", "--headless", "--task", "pick"])
        .arg("--script")
        .arg(&s)
        .arg("--dataset")
        .arg(dir.join("ds"))
        .arg("--trace")
        .arg(&trace);
    if let Some(c) = cfg {
        cmd.arg("--config").arg(c);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The times the trace's `recording` flag switched, as (t, on).
fn switches(trace: &[serde_json::Value]) -> Vec<(f64, bool)> {
    let mut out = Vec::new();
    let mut was = false;
    for l in trace.iter().filter(|l| l.get("tick").is_some()) {
        let on = l["recording"].as_bool().unwrap();
        if on != was {
            out.push((l["t"].as_f64().unwrap(), on));
            was = on;
        }
    }
    out
}

fn assert_switches(got: &[(f64, bool)], want: &[(f64, bool)]) {
    assert_eq!(
        got.len(),
        want.len(),
        "recording switched at {got:?}, want {want:?}"
    );
    for (g, w) in got.iter().zip(want) {
        assert!(
            g.1 == w.1 && (g.0 - w.0).abs() < 0.021,
            "recording switched at {got:?}, want {want:?}"
        );
    }
}

fn episode_lengths(ds: &Path) -> Vec<u64> {
    let d = untether::dataset::read::Dataset::open(ds).unwrap();
    d.episodes.iter().map(|e| e.length).collect()
}

fn messages(trace: &[serde_json::Value]) -> Vec<String> {
    trace
        .iter()
        .filter_map(|l| l["message"].as_str().map(str::to_string))
        .collect()
}

#[test]
fn takes_stop_at_the_limit_and_start_again_after_the_reset() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config_with(tmp.path(), 2.0, 1.5);
    let trace = run(
        tmp.path(),
        Some(&cfg),
        &Script::new().tap(0.5, "circle", 0.1).end(9.0),
    );
    // By hand at 0.5; the limit at 2.5; the reset's end at 4.0; the limit at 6.0; 7.5; the end.
    assert_switches(
        &switches(&trace),
        &[
            (0.5, true),
            (2.5, false),
            (4.0, true),
            (6.0, false),
            (7.5, true),
        ],
    );
    // During the reset nothing is recorded and the countdown runs down to 0.
    let reset: Vec<&serde_json::Value> = trace
        .iter()
        .filter(|l| l["rhythm"]["phase"] == "reset")
        .collect();
    assert!(reset.len() > 100, "{} reset ticks", reset.len());
    assert!(reset.iter().all(|l| l["recording"] == false));
    let left: Vec<f64> = reset
        .iter()
        .map(|l| l["rhythm"]["left_s"].as_f64().unwrap())
        .collect();
    assert!(left[0] > 1.4 && left[0] <= 1.5, "{}", left[0]);
    assert!(left.iter().all(|&s| (0.0..=1.5).contains(&s)));
    // Two full takes of 2 s at 50 fps, and the last one cut by the session's end (1.5 s).
    let lens = episode_lengths(&tmp.path().join("ds"));
    assert_eq!(lens.len(), 3, "{lens:?}");
    for (got, want) in lens.iter().zip([100, 100, 75]) {
        assert!(got.abs_diff(want) <= 1, "episode lengths {lens:?}");
    }
    let m = messages(&trace);
    assert!(
        m.iter()
            .any(|t| t.starts_with("Episode limit 2 s: take stopped (saving)")),
        "{m:?}"
    );
    assert!(m.iter().any(|t| t == "Reset over: recording the next take"));
    support::validate_with_lerobot(&tmp.path().join("ds"));
}

#[test]
fn rerecord_discards_and_records_the_same_index_again_in_one_press() {
    let tmp = tempfile::tempdir().unwrap();
    let trace = run(
        tmp.path(),
        None,
        &Script::new()
            .tap(0.5, "circle", 0.1)
            .raw(r#"{"t":1.5,"action":"rerecord"}"#)
            .tap(3.0, "circle", 0.1)
            // The saved episode 0, still undoable: re-recorded too.
            .raw(r#"{"t":3.2,"action":"rerecord"}"#)
            .tap(4.0, "circle", 0.1)
            .end(4.5),
    );
    // Recording never drops across a re-record: one stretch from 0.5 to 3.0, one from 3.2 to 4.0.
    assert_switches(
        &switches(&trace),
        &[(0.5, true), (3.0, false), (3.2, true), (4.0, false)],
    );
    let lens = episode_lengths(&tmp.path().join("ds"));
    assert_eq!(lens.len(), 1, "only the last take is kept: {lens:?}");
    assert!(lens[0].abs_diff(40) <= 1, "{lens:?}");
    let m = messages(&trace);
    assert!(
        m.iter()
            .any(|t| t == "Re-record: the take discarded, recording again"),
        "{m:?}"
    );
    assert!(m
        .iter()
        .any(|t| t == "Re-record: the last episode discarded, recording again"));
}

#[test]
fn a_pause_holds_the_countdown_and_a_stop_never_starts_a_take() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config_with(tmp.path(), 1.0, 1.0);
    let trace = run(
        tmp.path(),
        Some(&cfg),
        &Script::new()
            .tap(0.5, "circle", 0.1)
            // Reset from 1.5; paused at 2.0 with 0.5 s left; resumed at 4.0: the take starts at 4.5.
            .raw(r#"{"t":2.0,"action":"pause"}"#)
            .raw(r#"{"t":4.0,"action":"pause"}"#)
            // The latched stop at 5.0: the take still ends at its limit (5.5), but the next one
            // waits for the resume (7.5), long after the reset ended (6.5).
            .raw(r#"{"t":5.0,"action":"stop"}"#)
            .raw(r#"{"t":7.5,"action":"resume"}"#)
            .end(8.0),
    );
    assert_switches(
        &switches(&trace),
        &[
            (0.5, true),
            (1.5, false),
            (4.5, true),
            (5.5, false),
            (7.5, true),
        ],
    );
    let at = |t: f64| {
        trace
            .iter()
            .find(|l| l.get("tick").is_some() && (l["t"].as_f64().unwrap() - t).abs() < 0.011)
            .unwrap()
    };
    assert_eq!(at(3.0)["rhythm"]["paused"], true);
    assert!((at(3.0)["rhythm"]["left_s"].as_f64().unwrap() - 0.5).abs() < 0.021);
    assert_eq!(at(6.0)["rhythm"]["phase"], "reset");
    let m = messages(&trace);
    assert!(m.iter().any(|t| t.starts_with("Session paused")), "{m:?}");
    assert!(m.iter().any(|t| t == "Session resumed"));
}

#[test]
fn the_console_counts_the_reset_down_large_and_pauses_and_rerecords() {
    let bin = env!("CARGO_BIN_EXE_untether");
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config_with(tmp.path(), 1.0, 60.0);
    let ds = tmp.path().join("ds");
    let script = format!(
        "XDG_CONFIG_HOME={0} XDG_DATA_HOME={0}/data {bin} teleop --config {1} --dataset {2} --task 'reach'; echo EXIT=$?; sleep 30",
        tmp.path().display(),
        cfg.display(),
        ds.display()
    );
    let t = Tmux::start(80, 24, &script);
    t.wait_for("LEFT arm", Duration::from_secs(20));
    t.keys(&["Enter"]);
    // The take stops at its 1 s limit: the reset box counts down from 60 s, at 80x24 too.
    let s = t.wait_for_all(
        &["Reset the scene", "RESET", "starts on its own"],
        Duration::from_secs(20),
    );
    assert!(s.contains("start now"), "{s}");
    // Big digits are block characters, not the plain number.
    let blocky = s
        .lines()
        .filter(|l| {
            l.contains([
                '▀', '▄', '█', '▌', '▐', '▖', '▗', '▘', '▝', '▙', '▛', '▜', '▟',
            ])
        })
        .count();
    assert!(blocky >= 3, "{s}");
    t.keys(&["C-p"]);
    let s = t.wait_for_all(&["Reset: paused", "(paused)"], Duration::from_secs(20));
    assert!(s.contains("resume"), "{s}");
    t.keys(&["C-p"]);
    t.wait_for("Reset the scene", Duration::from_secs(20));
    // Re-record from the reset: the saved take is discarded and the same index records again; it
    // stops at the limit and the reset comes back.
    t.keys(&["C-r"]);
    // (The core's "Re-record: the last episode discarded …" and the recorder's "episode 0 discarded:
    // …" wrap in the 80-column panel, the later one may push the first out: either says it.)
    t.wait_for_all(&["● REC", "discarded"], Duration::from_secs(20));
    t.wait_for("Reset the scene", Duration::from_secs(20));
    // The recorder catches up (the undo and the new encoders took a moment) before quitting.
    t.wait_for("idle ·", Duration::from_secs(20));
    t.keys(&["Q"]);
    t.wait_for("EXIT=0", Duration::from_secs(20));
    let lens = episode_lengths(&ds);
    assert_eq!(lens.len(), 1, "the first take was re-recorded: {lens:?}");
    // 1 s at 50 fps; on a busy machine the first ticks after the undo may be dropped (the recorder's
    // bounded queue), never more than that.
    assert!((30..=51).contains(&lens[0]), "{lens:?}");
}

/// Two short takes on the simulated clock.
fn two_short_takes() -> Script {
    Script::new()
        .tap(0.2, "circle", 0.05)
        .axis(0.3, "left_y", 0.6)
        .tap(1.2, "circle", 0.05)
        .tap(1.6, "circle", 0.05)
        .tap(2.6, "circle", 0.05)
        .end(3.0)
}

/// A layered config with only the take rate floor.
fn rate_floor(dir: &Path, min_rate_hz: f64, refuse: bool) -> PathBuf {
    let p = dir.join("rate.toml");
    std::fs::write(
        &p,
        format!("[recording]\nmin_rate_hz = {min_rate_hz:?}\nrefuse_slow = {refuse}\n"),
    )
    .unwrap();
    p
}

#[test]
fn every_take_notes_its_timing_health_and_a_fast_take_is_not_flagged() {
    let work = tempfile::tempdir().unwrap();
    let trace = run(work.path(), None, &two_short_takes());
    let ds = work.path().join("ds");
    assert_eq!(episode_lengths(&ds).len(), 2);
    let notes = untether::dataset::sidecar::Sidecar::load(&ds).unwrap();
    for ep in [0u64, 1] {
        let n = &notes.episodes[&ep];
        // The simulated clock keeps perfect time: 50 Hz, nothing late, one period between frames.
        assert!((n.rate_hz.unwrap() - 50.0).abs() < 1e-6, "{n:?}");
        assert_eq!(n.late_frames, Some(0), "{n:?}");
        assert_eq!(n.max_gap_ms, Some(20.0), "{n:?}");
        assert!(n.flags.is_empty(), "{n:?}");
    }
    assert!(
        !messages(&trace).iter().any(|m| m.contains("slow")),
        "{:?}",
        messages(&trace)
    );
}

#[test]
fn a_take_below_the_rate_floor_is_flagged_and_told() {
    let work = tempfile::tempdir().unwrap();
    // A floor above the loop's own rate: every take is slow.
    let cfg = rate_floor(work.path(), 60.0, false);
    let trace = run(work.path(), Some(&cfg), &two_short_takes());
    let ds = work.path().join("ds");
    assert_eq!(episode_lengths(&ds).len(), 2);
    let notes = untether::dataset::sidecar::Sidecar::load(&ds).unwrap();
    for ep in [0u64, 1] {
        assert!(
            notes.episodes[&ep]
                .flags
                .contains(&untether::dataset::sidecar::EpisodeFlag::Slow),
            "{:?}",
            notes.episodes[&ep]
        );
    }
    let msgs = messages(&trace);
    assert!(
        msgs.iter()
            .any(|m| m.contains("episode 0 is slow: 50.0 Hz") && m.contains("below 60.0 Hz")),
        "{msgs:?}"
    );
}

#[test]
fn a_slow_take_is_refused_with_a_message_when_configured_and_nothing_is_written() {
    let work = tempfile::tempdir().unwrap();
    let cfg = rate_floor(work.path(), 60.0, true);
    let s = two_short_takes().write(&work.path().join("script.jsonl"));
    let trace = work.path().join("trace.jsonl");
    let ds = work.path().join("ds");
    let out = support::untether_cmd()
        .args(["teleop", "--headless", "--task", "pick", "--script"])
        .arg(&s)
        .arg("--dataset")
        .arg(&ds)
        .arg("--trace")
        .arg(&trace)
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    // The session did not record what it was asked: every refused take is listed, exit 1.
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let listed = err
        .lines()
        .filter(|l| {
            l.starts_with("untether: error: take not saved: it ran at 50.0 Hz")
                && l.contains("record episode 0 again")
        })
        .count();
    assert_eq!(listed, 2, "{err}");
    // The first is told in the session itself (the trace's messages).
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let msgs = messages(&lines);
    assert!(
        msgs.iter().any(|m| m.contains("take not saved")),
        "{msgs:?}"
    );
    // No episode, no take folder left behind.
    let n = if ds.join("meta/info.json").is_file() {
        episode_lengths(&ds).len()
    } else {
        0
    };
    assert_eq!(n, 0);
    assert!(!ds.join(".untether/take").exists());
    // A bad floor is a clear config error naming the key.
    let bad = rate_floor(work.path(), -1.0, true);
    let out = support::untether_cmd()
        .args(["teleop", "--headless", "--config"])
        .arg(&bad)
        .arg("--script")
        .arg(&s)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("recording.min_rate_hz = -1"), "{err}");
}
