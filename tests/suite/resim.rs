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
    let extra: &[&str] = if realtime {
        &["--task", "pick", "--realtime"]
    } else {
        &["--task", "pick"]
    };
    support::headless_session(support::untether_cmd(), &s, &ds, extra);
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

/// Records `script` headless with `extra` flags (a config, `--input tracker`) into `dir/ds`, with the
/// operator's files in `dir` (nothing of the user's is read or written); returns the dataset and the
/// session's trace.
fn record_with(dir: &Path, script: &Script, extra: &[&str]) -> (PathBuf, PathBuf) {
    let s = script.write(&dir.join("session.jsonl"));
    let ds = dir.join("ds");
    let trace = dir.join("live.jsonl");
    let mut cmd = support::untether_cmd();
    cmd.env("XDG_DATA_HOME", dir.join("data"))
        .env("XDG_CONFIG_HOME", dir.join("config"));
    let mut args = vec!["--task", "pick", "--trace", trace.to_str().unwrap()];
    args.extend_from_slice(extra);
    support::headless_session(cmd, &s, &ds, &args);
    (ds, trace)
}

/// Keyframes of the right hand pair at `p` (index and thumb 6 cm apart along y).
fn right_hand(s: Script, t: f64, p: [f64; 3]) -> Script {
    let line = |role: &str, dy: f64| {
        format!(
            "{{\"t\":{t},\"sensor\":\"right_{role}\",\"p\":[{},{},{}],\"q\":[0,0,0,1]}}",
            p[0],
            p[1] + dy,
            p[2]
        )
    };
    s.raw(&line("index", 0.03)).raw(&line("thumb", -0.03))
}

/// A script of the right hand pair moving through `keys` (time, position).
fn right_hand_path(keys: &[(f64, [f64; 3])]) -> Script {
    keys.iter()
        .fold(Script::new(), |s, &(t, p)| right_hand(s, t, p))
}

/// The lines of a JSON-lines file (a trace).
fn json_lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// `resim` of episode 0 with `cfg` over the session's config and `extra` flags; it must succeed.
fn resim_over(ds: &Path, cfg: &Path, extra: &[&str]) -> String {
    let mut args = vec!["--episode", "0", "--teleop-config", cfg.to_str().unwrap()];
    args.extend_from_slice(extra);
    let (code, out, err) = resim(ds, &args);
    assert_eq!(code, 0, "{out}{err}");
    out
}

#[test]
fn a_tracker_take_is_re_run_bit_for_bit_and_a_new_scale_shows_frame_by_frame() {
    let work = tempfile::tempdir().unwrap();
    // The clutch (R1) held, a take across the hand's motion, the sensor dropping out inside it.
    let s = right_hand_path(&[
        (0.0, [0.30, -0.20, 1.10]),
        (1.0, [0.30, -0.20, 1.10]),
        (2.2, [0.36, -0.20, 1.07]),
        (2.6, [0.36, -0.16, 1.07]),
        (3.6, [0.36, -0.16, 1.07]),
    ])
    .press(0.5, "r1")
    .tap(0.8, "circle", 0.05)
    .raw(r#"{"t":2.3,"sensor":"right_index","lost":true}"#)
    .raw(r#"{"t":2.6,"sensor":"right_index","found":true}"#)
    // A sensor that was bad holds the arm until the clutch is pressed again.
    .release(2.7, "r1")
    .press(2.8, "r1")
    .tap(3.2, "circle", 0.05)
    .end(3.5);
    let (ds, _) = record_with(work.path(), &s, &["--input", "tracker"]);
    assert_eq!(lengths(&ds).len(), 1);
    let trace = work.path().join("re.jsonl");
    let (code, out, err) = resim(
        &ds,
        &[
            "--episode",
            "0",
            "--expect-exact",
            "--trace",
            trace.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("reproduced exactly"), "{out}");
    assert!(out.contains("tracker input (reference mapping)"), "{out}");
    // The re-run drove the arm from the hand: the clutch is engaged and the right arm moved.
    let lines = json_lines(&trace);
    assert!(lines.iter().all(|l| l["input"] == "tracker"));
    assert!(lines.iter().any(|l| l["arms"]["right"]["clutch"] == true));
    let q = |l: &serde_json::Value| l["arms"]["right"]["q"][0].as_f64().unwrap();
    assert!((q(lines.last().unwrap()) - q(&lines[0])).abs() > 0.01);
    assert!(lines
        .iter()
        .any(|l| l["sensors"]["right_index"]["state"] != "ok"));

    // Half the motion scale: the commands differ, frame by frame, from where the hand moved.
    let cfg = work.path().join("half.toml");
    std::fs::write(&cfg, "[tracker]\nscale = 0.5\n").unwrap();
    let v: serde_json::Value = serde_json::from_str(&resim_over(&ds, &cfg, &["--json"])).unwrap();
    assert!(
        v["identical"].as_u64().unwrap() < v["frames"].as_u64().unwrap(),
        "{v}"
    );
    assert_eq!(v["missing"], 0, "{v}");
    // (The sensor noise moves the target from the first frame on, half as much now: tiny
    // differences from frame 0; the large ones come with the hand's motion, from 1.0 s = frame 10.)
    assert!(v["worst"][1].as_f64().unwrap() > 1e-2, "{v}");
    assert!(v["worst"][2].as_u64().unwrap() > 10, "{v}");
    assert_eq!(v["max_abs"][0][1], 0.0, "the left arm was not driven: {v}");
    // A pad-only script export does not pretend to carry the sensors.
    let (code, _, err) = resim(&ds, &["--episode", "0", "--script-out", "/dev/null"]);
    assert_eq!(code, 2);
    assert!(err.contains("tracker input"), "{err}");
}

#[test]
fn label_and_task_choices_in_the_log_re_run_exactly_with_the_label_window_where_it_was() {
    let work = tempfile::tempdir().unwrap();
    let cfg = work.path().join("day.toml");
    std::fs::write(
        &cfg,
        "[recording]\nlabel_window_s = 2.0\ntasks = [\"pick the cup\", \"wipe the table\"]\n",
    )
    .unwrap();
    // Take 0, labelled from the pad (D-pad right), re-labelled for deletion (R2 + Square: a discard
    // without the window), the task changed (R2 + D-pad up), then take 1 and a failure for it.
    let s = Script::new()
        .axis(0.1, "left_y", 0.6)
        .tap(0.2, "circle", 0.05)
        .tap(0.9, "circle", 0.05)
        .tap(1.1, "dpad_right", 0.05)
        .press(1.3, "r2")
        .tap(1.35, "square", 0.05)
        .tap(1.5, "dpad_up", 0.05)
        .release(1.6, "r2")
        .tap(1.8, "square", 0.05)
        .axis(1.9, "left_x", 0.5)
        .tap(2.0, "circle", 0.05)
        .tap(2.8, "circle", 0.05)
        .tap(3.0, "dpad_left", 0.05)
        .tap(3.2, "circle", 0.05)
        .axis(3.3, "left_y", -0.6)
        .tap(3.9, "circle", 0.05)
        .end(4.2);
    let (ds, live) = record_with(work.path(), &s, &["--config", cfg.to_str().unwrap()]);
    assert_eq!(lengths(&ds).len(), 3);
    let live: Vec<serde_json::Value> = std::fs::read_to_string(&live)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v.get("tick").is_some())
        .collect();
    for ep in [1u64, 2] {
        let trace = work.path().join(format!("re{ep}.jsonl"));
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
        // The re-run's label window and task are the session's, tick for tick.
        for l in std::fs::read_to_string(&trace).unwrap().lines() {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let k = v["tick"].as_u64().unwrap() as usize;
            assert_eq!(v["label"], live[k]["label"], "episode {ep} tick {k}");
            assert_eq!(v["task"]["number"], live[k]["task"]["number"], "tick {k}");
            assert_eq!(v["arms"], live[k]["arms"], "tick {k}");
        }
    }
    // Take 1 was recorded after the window of take 0 closed with its verdict.
    let notes = Sidecar::load(&ds).unwrap();
    assert_eq!(notes.get(0).map(|n| n.label.as_str()), Some(""));
    assert_eq!(notes.get(1).map(|n| n.label.as_str()), Some("failure"));
}

/// A task typed in the console's editor is in the input log at its tick, and the re-run takes it up
/// there: the pad's task choices go on from it, so the re-run's task is the session's (the trace says
/// `task 2 of 2`, not the resim placeholder).
#[test]
fn a_task_typed_in_the_console_is_logged_and_re_run_at_its_tick() {
    let bin = env!("CARGO_BIN_EXE_untether");
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("day.toml");
    std::fs::write(
        &cfg,
        "[recording]\ntasks = [\"pick the cup\", \"wipe the table\"]\n",
    )
    .unwrap();
    let ds = tmp.path().join("ds");
    let script = format!(
        "XDG_CONFIG_HOME={0} XDG_DATA_HOME={0}/data {bin} teleop --config {1} --dataset {2}; echo EXIT=$?; sleep 30",
        tmp.path().display(),
        cfg.display(),
        ds.display()
    );
    let t = support::Tmux::start(120, 40, &script);
    t.wait_for("LEFT arm", std::time::Duration::from_secs(20));
    // Enter with no task asks for one; the typed one is the list's second.
    t.keys(&["Enter"]);
    t.wait_for("listed task", std::time::Duration::from_secs(20));
    t.literal("wipe the table");
    t.wait_for("wipe the table", std::time::Duration::from_secs(20));
    t.keys(&["Enter"]);
    t.wait_for("● REC", std::time::Duration::from_secs(20));
    t.keys(&["w"]);
    t.wait_for("task 2/2", std::time::Duration::from_secs(20));
    t.keys(&["Enter"]);
    t.wait_for("idle ·", std::time::Duration::from_secs(20));
    t.keys(&["Q"]);
    t.wait_for("EXIT=0", std::time::Duration::from_secs(20));
    assert_eq!(lengths(&ds).len(), 1);
    let input = Sidecar::load(&ds).unwrap().episodes[&0]
        .input
        .clone()
        .expect("episode 0 has an input ref");
    let text = std::fs::read_to_string(ds.join(".untether/inputs").join(&input.log)).unwrap();
    let typed: Vec<serde_json::Value> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v.get("k").is_some() && v.get("task").is_some())
        .collect();
    assert_eq!(typed.len(), 1, "one typed task in the log's ticks");
    assert_eq!(typed[0]["task"], "wipe the table");
    let trace = tmp.path().join("re.jsonl");
    let (code, out, err) = resim(
        &ds,
        &[
            "--episode",
            "0",
            "--expect-exact",
            "--trace",
            trace.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{out}{err}");
    let lines = std::fs::read_to_string(&trace).unwrap();
    assert!(!lines.is_empty());
    for l in lines.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(v["task"]["text"], "wipe the table", "{l}");
        assert_eq!(v["task"]["number"], 2, "{l}");
    }
}

/// The log keeps every raw tracker sample: a re-run with a tighter `[tracker] stale_s` judges a short
/// dropout stale, which holds the arm (until its clutch is pressed again) where the session's arm
/// followed the hand; the same config re-judges every tick as the session did.
#[test]
fn a_tighter_health_threshold_is_judged_again_from_the_raw_samples() {
    let work = tempfile::tempdir().unwrap();
    // The clutch held through the take; the index sensor silent for 0.1 s (under the default
    // stale_s = 0.15) while the hand moves.
    let s = right_hand_path(&[
        (0.0, [0.30, -0.20, 1.10]),
        (1.0, [0.30, -0.20, 1.10]),
        (2.6, [0.37, -0.20, 1.06]),
        (3.6, [0.37, -0.20, 1.06]),
    ])
    .press(0.5, "r1")
    .tap(0.8, "circle", 0.05)
    .raw(r#"{"t":1.5,"sensor":"right_index","lost":true}"#)
    .raw(r#"{"t":1.6,"sensor":"right_index","found":true}"#)
    .tap(3.2, "circle", 0.05)
    .end(3.5);
    let (ds, live) = record_with(work.path(), &s, &["--input", "tracker"]);
    assert_eq!(lengths(&ds).len(), 1);
    assert!(
        json_lines(&live)
            .iter()
            .all(|l| l["sensors"]["right_index"]["state"] != "stale"),
        "the session never judged the dropout stale"
    );
    let (code, out, err) = resim(&ds, &["--episode", "0", "--expect-exact"]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("judged again"), "{out}");
    assert!(
        out.contains("every tick's readings are the session's"),
        "{out}"
    );

    let cfg = work.path().join("tight.toml");
    std::fs::write(&cfg, "[tracker]\nstale_s = 0.05\n").unwrap();
    let trace = work.path().join("re.jsonl");
    let out = resim_over(&ds, &cfg, &["--trace", trace.to_str().unwrap()]);
    assert!(out.contains("ticks differ from the session's"), "{out}");
    assert!(
        json_lines(&trace)
            .iter()
            .any(|l| l["sensors"]["right_index"]["state"] == "stale"),
        "the dropout is stale now"
    );
    // The right arm held from the dropout on: its last frame is where it was at 1.5 s, not where the
    // hand took the session's arm.
    let v: serde_json::Value = serde_json::from_str(&resim_over(&ds, &cfg, &["--json"])).unwrap();
    assert!(
        v["identical"].as_u64().unwrap() < v["frames"].as_u64().unwrap(),
        "{v}"
    );
    assert!(v["worst"][1].as_f64().unwrap() > 1e-2, "{v}");
    // The frames before the dropout (1.5 s = frame 35 of a take from 0.8 s at 50 fps) are the same.
    assert!(v["first_diff"][0].as_u64().unwrap() >= 30, "{v}");
    assert_eq!(v["max_abs"][0][1], 0.0, "the left arm was not driven: {v}");
}
