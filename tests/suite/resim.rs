//! The raw input log and `untether resim` (issue 14 item 3), through the real binary: a take recorded on
//! the simulator (simulated or wall clock) is re-run from its session's log bit for bit; a new config
//! makes it differ and resim says where; an exported script replays the take; an episode without a log
//! gets a clear error.

use crate::support::{self, Script};
use std::path::{Path, PathBuf};
use untether::dataset::load::read_episodes;
use untether::dataset::sidecar::Sidecar;
use untether::dataset::Info;

/// Two takes with both sticks moving, a speed change and an arm switch between them.
fn session_script() -> Script {
    Script::new()
        .axis(0.1, "left_y", 0.7)
        .tap(0.3, "circle", 0.05)
        .axis(0.6, "right_x", -0.5)
        .tap(1.0, "circle", 0.05)
        .raw(r#"{"t":1.1,"action":"speed_up"}"#)
        .axis(1.2, "left_y", -0.4)
        .axis(1.3, "left_x", 0.6)
        .tap(1.5, "circle", 0.05)
        .axis(2.0, "right_y", 0.8)
        .tap(2.3, "r1", 0.3)
        .axis(2.8, "left_x", 0.0)
        .tap(3.4, "circle", 0.05)
        .end(3.6)
}

fn record(dir: &Path, script: &Script, realtime: bool) -> PathBuf {
    let s = script.write(&dir.join("session.jsonl"));
    let ds = dir.join("ds");
    let mut cmd = support::untether_cmd();
    cmd.args(["teleop", "--headless", "--task", "pick"])
        .arg("--script")
        .arg(&s)
        .arg("--dataset")
        .arg(&ds);
    if realtime {
        cmd.arg("--realtime");
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    ds
}

fn resim(ds: &Path, extra: &[&str]) -> (i32, String, String) {
    let out = support::untether_cmd()
        .arg("resim")
        .arg(ds)
        .args(extra)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn lengths(ds: &Path) -> Vec<u64> {
    let info = Info::load(ds).unwrap();
    read_episodes(ds, &info)
        .unwrap()
        .iter()
        .map(|e| e.length)
        .collect()
}

/// The episode's action rows.
fn actions(ds: &Path, episode: u64) -> Vec<Vec<f32>> {
    let d = untether::dataset::read::Dataset::open(ds).unwrap();
    let ep = d.episodes[episode as usize].clone();
    let s = d.load_episode(&ep).unwrap();
    let a = s.column("action").unwrap();
    (0..a.len()).map(|i| a.row(i).to_vec()).collect()
}

#[test]
fn a_simulator_take_is_re_run_bit_for_bit_and_its_trace_has_one_line_per_frame() {
    let work = tempfile::tempdir().unwrap();
    let ds = record(work.path(), &session_script(), false);
    let lens = lengths(&ds);
    assert_eq!(lens.len(), 2, "{lens:?}");
    // Each episode notes its place in the session's log.
    let notes = Sidecar::load(&ds).unwrap();
    let input = notes.episodes[&1]
        .input
        .clone()
        .expect("episode 1 has an input ref");
    assert_eq!(input.frame_ticks().len() as u64, lens[1]);
    assert!(ds.join(".untether/inputs").join(&input.log).is_file());
    for ep in [0u64, 1] {
        let trace = work.path().join(format!("t{ep}.jsonl"));
        let (code, out, err) = resim(
            &ds,
            &[
                "--episode",
                &ep.to_string(),
                "--expect-exact",
                "--trace",
                trace.to_str().unwrap(),
            ],
        );
        assert_eq!(code, 0, "episode {ep}: {out}{err}");
        assert!(out.contains("reproduced exactly"), "{out}");
        let lines: Vec<serde_json::Value> = std::fs::read_to_string(&trace)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len() as u64, lens[ep as usize], "episode {ep}");
        let ticks: Vec<u64> = lines.iter().map(|l| l["tick"].as_u64().unwrap()).collect();
        let want = notes.episodes[&ep].input.as_ref().unwrap().frame_ticks();
        assert_eq!(ticks, want, "episode {ep}");
        assert!(lines.iter().all(|l| l["recording"] == true));
    }
}

#[test]
fn a_wall_clock_take_is_re_run_from_its_logged_times_bit_for_bit() {
    let work = tempfile::tempdir().unwrap();
    let ds = record(work.path(), &session_script(), true);
    assert_eq!(lengths(&ds).len(), 2);
    let (code, out, err) = resim(&ds, &["--episode", "1", "--expect-exact", "--json"]);
    assert_eq!(code, 0, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["identical"], v["frames"], "{v}");
    assert_eq!(v["missing"], 0, "{v}");
}

#[test]
fn new_limits_change_the_commands_and_resim_says_where() {
    let work = tempfile::tempdir().unwrap();
    let ds = record(work.path(), &session_script(), false);
    let cfg = work.path().join("slow.toml");
    std::fs::write(&cfg, "[arm]\nlinear_speed = 0.04\n").unwrap();
    let (code, out, err) = resim(
        &ds,
        &[
            "--episode",
            "1",
            "--teleop-config",
            cfg.to_str().unwrap(),
            "--json",
        ],
    );
    assert_eq!(code, 0, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let frames = v["frames"].as_u64().unwrap();
    let identical = v["identical"].as_u64().unwrap();
    assert!(identical < frames, "{v}");
    let worst = v["worst"].as_array().expect("a largest difference");
    assert!(worst[1].as_f64().unwrap() > 1e-3, "{v}");
    // The text report names the first differing frame; --expect-exact fails.
    let (code, out, _) = resim(
        &ds,
        &[
            "--episode",
            "1",
            "--teleop-config",
            cfg.to_str().unwrap(),
            "--expect-exact",
        ],
    );
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("frames differ") && out.contains("from frame"),
        "{out}"
    );
    assert!(out.contains("largest difference"), "{out}");
}

#[test]
fn an_exported_script_replays_the_take_on_the_simulated_clock() {
    let work = tempfile::tempdir().unwrap();
    let ds = record(work.path(), &session_script(), false);
    let script = work.path().join("exported.jsonl");
    let (code, out, err) = resim(
        &ds,
        &["--episode", "1", "--script-out", script.to_str().unwrap()],
    );
    assert_eq!(code, 0, "{out}{err}");
    // Played headless into a new dataset: the same two takes, the same commands.
    let again = work.path().join("again");
    std::fs::create_dir(&again).unwrap();
    support::record_headless(&script, &again.join("ds"), "pick");
    let ds2 = again.join("ds");
    assert_eq!(lengths(&ds2), lengths(&ds));
    assert_eq!(actions(&ds2, 1), actions(&ds, 1));
}

#[test]
fn an_episode_without_an_input_log_gets_a_clear_error() {
    let (_t, ds) = support::temp_copy("golden");
    let (code, out, err) = resim(&ds, &["--episode", "0"]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(err.contains("has no input log"), "{err}");
    let (code, _, err) = resim(&ds, &["--episode", "9"]);
    assert_eq!(code, 2);
    assert!(err.contains("no episode 9"), "{err}");
}

#[test]
fn a_take_still_re_runs_exactly_after_an_edit_removed_the_take_before_it() {
    let work = tempfile::tempdir().unwrap();
    let ds = record(work.path(), &session_script(), false);
    let before = actions(&ds, 1);
    let out = support::untether_cmd()
        .args(["dataset", "delete"])
        .arg(&ds)
        .args(["--episodes", "0"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(actions(&ds, 0), before);
    // The log travelled with the take into the rebuilt dataset.
    let input = Sidecar::load(&ds).unwrap().episodes[&0]
        .input
        .clone()
        .expect("the kept take keeps its input ref");
    assert!(input.path(&ds).is_file());
    let (code, out, err) = resim(&ds, &["--episode", "0", "--expect-exact"]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("reproduced exactly"), "{out}");
}
