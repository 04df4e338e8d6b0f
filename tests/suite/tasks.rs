//! The session's task from the pad alone (issue 14): with `[recording] tasks`, R2 + D-pad up / down
//! between takes choose each take's task; the dataset carries them, the real lerobot loader reads
//! them, and the trace shows the choice. Headless, through the real binary, on the simulated clock.

use crate::support::{self, Script};
use std::path::Path;
use untether::dataset::load::{read_episodes, tasks_in_order};
use untether::dataset::Info;

const TASKS: &str =
    "[recording]\ntasks = [\"pick the cup\", \"wipe the table\", \"open the drawer\"]\n";

fn lines(trace: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(trace)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// R2 held over `presses` taps of the D-pad from `t`.
fn choose(s: Script, t: f64, presses: &[&str]) -> Script {
    let mut s = s.press(t, "r2");
    for (i, b) in presses.iter().enumerate() {
        s = s.tap(t + 0.1 + 0.1 * i as f64, b, 0.04);
    }
    s.release(t + 0.1 + 0.1 * presses.len() as f64, "r2")
}

#[test]
fn three_takes_get_their_tasks_from_the_pad_alone_and_lerobot_loads_them() {
    let work = tempfile::tempdir().unwrap();
    let cfg = work.path().join("tasks.toml");
    std::fs::write(&cfg, TASKS).unwrap();
    // Take 0: task 1. Take 1: task 2, and R2 + D-pad up while recording is the speed, not the task.
    // Take 2: twice back from task 2 (wrapping): task 3.
    let s = choose(Script::new(), 0.1, &["dpad_up"])
        .tap(0.5, "circle", 0.05)
        .axis(0.6, "left_y", 0.5)
        .tap(1.2, "circle", 0.05);
    let s = choose(s, 1.4, &["dpad_up"]).tap(1.8, "circle", 0.05);
    let s = choose(s, 2.0, &["dpad_up"]).tap(2.6, "circle", 0.05);
    let s = choose(s, 2.8, &["dpad_down", "dpad_down"])
        .tap(3.3, "circle", 0.05)
        .axis(3.4, "left_y", -0.5)
        .tap(4.0, "circle", 0.05)
        .end(4.3);
    let script = s.write(&work.path().join("script.jsonl"));
    let ds = work.path().join("ds");
    let trace = work.path().join("trace.jsonl");
    // No --task: the pad gives every take its task.
    support::headless_recording(&script, &ds, &trace, &cfg, &[]);

    let info = Info::load(&ds).unwrap();
    let eps = read_episodes(&ds, &info).unwrap();
    let tasks: Vec<Vec<String>> = eps.iter().map(|e| e.tasks.clone()).collect();
    assert_eq!(
        tasks,
        vec![
            vec!["pick the cup".to_string()],
            vec!["wipe the table".to_string()],
            vec!["open the drawer".to_string()]
        ]
    );
    assert_eq!(
        tasks_in_order(&ds).unwrap(),
        vec!["pick the cup", "wipe the table", "open the drawer"]
    );

    // The trace says the task and its number on every tick from the first choice on.
    let l = lines(&trace);
    let ticks: Vec<&serde_json::Value> = l.iter().filter(|v| v.get("tick").is_some()).collect();
    let at = |t: f64| {
        ticks
            .iter()
            .find(|v| v["t"].as_f64().unwrap() >= t - 1e-9)
            .unwrap()
    };
    assert_eq!(at(0.0)["task"]["text"], "", "{}", at(0.0));
    assert_eq!(at(0.0)["task"]["number"], serde_json::Value::Null);
    assert_eq!(
        at(0.3)["task"],
        serde_json::json!({"text":"pick the cup","number":1,"of":3})
    );
    assert_eq!(at(1.7)["task"]["number"], 2);
    // Recording take 1: R2 + D-pad up raised the speed and kept the task.
    assert_eq!(at(2.5)["task"]["number"], 2);
    assert!(
        (at(2.5)["speed"].as_f64().unwrap() - 0.6).abs() < 1e-9,
        "{}",
        at(2.5)
    );
    assert_eq!(at(3.2)["task"]["text"], "open the drawer");
    let msgs: Vec<&str> = l.iter().filter_map(|v| v["message"].as_str()).collect();
    for m in [
        "Task 1 of 3: pick the cup (the takes that follow)",
        "Task 2 of 3: wipe the table (the takes that follow)",
        "Task 1 of 3: pick the cup (the takes that follow)",
        "Task 3 of 3: open the drawer (the takes that follow)",
    ] {
        assert!(msgs.contains(&m), "{m}: {msgs:?}");
    }

    support::validate_with_lerobot(&ds);
    // The real loader gives each episode's frames its task.
    let got = support::lerobot_py(&format!(
        "from lerobot.datasets.lerobot_dataset import LeRobotDataset\n\
         d = LeRobotDataset('local/tasks', root={:?})\n\
         seen = []\n\
         for e in range(d.meta.total_episodes):\n\
         \x20   ep = d.meta.episodes[e]\n\
         \x20   seen += [d[int(ep['dataset_from_index'])]['task'], d[int(ep['dataset_to_index']) - 1]['task']]\n\
         print('|'.join(seen))\n",
        ds.display().to_string()
    ));
    assert_eq!(
        got.trim(),
        "pick the cup|pick the cup|wipe the table|wipe the table|open the drawer|open the drawer"
    );
}

#[test]
fn a_script_chooses_the_task_with_an_action_and_a_bad_one_names_its_line() {
    let work = tempfile::tempdir().unwrap();
    let cfg = work.path().join("tasks.toml");
    std::fs::write(&cfg, TASKS).unwrap();
    let script = Script::new()
        .raw(r#"{"t":0.1,"action":"task","arg":"previous"}"#)
        .tap(0.3, "circle", 0.05)
        .tap(0.9, "circle", 0.05)
        .raw(r#"{"t":1.0,"action":"task","arg":"next"}"#)
        .end(1.3)
        .write(&work.path().join("script.jsonl"));
    let ds = work.path().join("ds");
    let trace = work.path().join("trace.jsonl");
    support::headless_recording(&script, &ds, &trace, &cfg, &[]);
    let info = Info::load(&ds).unwrap();
    let eps = read_episodes(&ds, &info).unwrap();
    assert_eq!(eps.len(), 1);
    assert_eq!(eps[0].tasks, vec!["open the drawer".to_string()]);
    let l = lines(&trace);
    let last = l.iter().rev().find(|v| v.get("tick").is_some()).unwrap();
    assert_eq!(
        last["task"],
        serde_json::json!({"text":"pick the cup","number":1,"of":3})
    );

    // A bad script action names the line.
    let bad = work.path().join("bad.jsonl");
    std::fs::write(
        &bad,
        "{\"t\":0.1,\"action\":\"task\",\"arg\":\"sideways\"}\n",
    )
    .unwrap();
    let out = support::untether_cmd()
        .args(["teleop", "--headless", "--script"])
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.jsonl:1") && err.contains("bad action"),
        "{err}"
    );
}
