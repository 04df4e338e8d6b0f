//! The label window after a take (issue 14): a verdict from the pad or a script right after a take is
//! saved lands in the dataset's notes, the one store `untether review` reads; a verdict outside the
//! window, or while recording, is refused with a message. Headless, through the real binary, on the
//! simulated clock.

use crate::support::{self, Script};
use std::path::Path;
use untether::dataset::read::Dataset;
use untether::dataset::sidecar::{Decision, Sidecar};
use untether::keymap::Keymap;
use untether::ui::Theme;

fn messages(trace: &Path) -> Vec<String> {
    std::fs::read_to_string(trace)
        .unwrap()
        .lines()
        .filter_map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["message"].as_str().map(str::to_string)
        })
        .collect()
}

#[test]
fn a_take_labelled_right_after_it_is_saved_is_in_the_notes_review_reads() {
    let work = tempfile::tempdir().unwrap();
    let cfg = work.path().join("label.toml");
    std::fs::write(&cfg, "[recording]\nlabel_window_s = 2.0\n").unwrap();
    let script = Script::new()
        // Episode 0: D-pad right on the pad right after the stop: success.
        .tap(0.2, "circle", 0.05)
        .axis(0.3, "left_y", 0.5)
        .tap(1.2, "circle", 0.05)
        .tap(1.5, "dpad_right", 0.05)
        // Episode 1: a script's failure, then R2 + Square: marked for deletion (the last verdict wins).
        .tap(2.0, "circle", 0.05)
        .tap(2.8, "circle", 0.05)
        .raw(r#"{"t":3.0,"action":"label_take","arg":"failure"}"#)
        .press(3.2, "r2")
        .tap(3.25, "square", 0.05)
        .release(3.4, "r2")
        // Episode 2: a verdict while recording, and one after the window closed: both refused.
        .tap(3.6, "circle", 0.05)
        .raw(r#"{"t":3.8,"action":"label_take","arg":"success"}"#)
        .tap(4.4, "circle", 0.05)
        .raw(r#"{"t":7.0,"action":"label_take","arg":"success"}"#)
        .tap(7.2, "dpad_left", 0.05)
        .end(7.5)
        .write(&work.path().join("script.jsonl"));
    let ds = work.path().join("ds");
    let trace = work.path().join("trace.jsonl");
    support::headless_recording(&script, &ds, &trace, &cfg, &["--task", "pick"]);

    let notes = Sidecar::load(&ds).unwrap();
    let label = |e: u64| notes.get(e).map_or("", |n| n.label.as_str()).to_string();
    let decision = |e: u64| notes.get(e).and_then(|n| n.decision);
    assert_eq!(label(0), "success", "{notes:?}");
    assert_eq!(decision(0), None);
    assert_eq!(label(1), "", "{notes:?}");
    assert_eq!(decision(1), Some(Decision::Delete));
    assert_eq!(label(2), "", "{notes:?}");
    assert_eq!(decision(2), None);

    let msgs = messages(&trace);
    let has = |s: &str| msgs.iter().any(|m| m.contains(s));
    assert!(has("episode 0 saved: "), "{msgs:?}");
    assert!(has("Episode 0: success"), "{msgs:?}");
    assert!(has("Episode 1: failure"), "{msgs:?}");
    assert!(has("Episode 1: marked for deletion"), "{msgs:?}");
    assert!(has("Label refused while recording"), "{msgs:?}");
    assert!(has("Nothing to label"), "{msgs:?}");
    // R2 + Square marked: it did not ask to discard the saved episode, and nothing was discarded.
    assert!(!has("Discard the episode saved last?"), "{msgs:?}");
    assert!(
        !msgs.iter().any(|m| m.starts_with("Episode 2:")),
        "{msgs:?}"
    );

    // The review core reads the same notes: its filters find the verdicts.
    let dataset = Dataset::open(&ds).unwrap();
    assert_eq!(dataset.episodes.len(), 3);
    let mut app = untether::review::run::new_app(
        &dataset,
        Sidecar::load(&ds).unwrap(),
        Keymap::default_keymap(),
        Theme::dark(),
    );
    app.set_filter_text("label:success");
    assert_eq!(app.matching_rows(), vec![0]);
    app.set_filter_text("decision:delete");
    assert_eq!(app.matching_rows(), vec![1]);
    assert_eq!(app.sidecar.to_delete(), vec![1]);
}

/// The label window in the headless trace: closed before the first take, awaiting the save right after
/// the stop, open with the episode, the seconds left and the verdict so far, then closed with the last
/// window's episode and verdict, through the next take.
#[test]
fn the_trace_follows_the_label_window_from_the_stop_to_its_close() {
    let work = tempfile::tempdir().unwrap();
    let cfg = work.path().join("label.toml");
    std::fs::write(&cfg, "[recording]\nlabel_window_s = 1.0\n").unwrap();
    let script = Script::new()
        .tap(0.2, "circle", 0.05)
        .tap(0.8, "circle", 0.05)
        .tap(1.2, "dpad_right", 0.05)
        .tap(2.5, "circle", 0.05)
        .tap(3.0, "circle", 0.05)
        .end(4.5)
        .write(&work.path().join("script.jsonl"));
    let ds = work.path().join("ds");
    let trace = work.path().join("trace.jsonl");
    support::headless_recording(&script, &ds, &trace, &cfg, &["--task", "pick"]);
    let ticks: Vec<serde_json::Value> = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v.get("tick").is_some())
        .collect();
    let at = |t: f64| {
        ticks
            .iter()
            .find(|v| v["t"].as_f64().unwrap() >= t - 1e-9)
            .unwrap()
    };
    let state = |v: &serde_json::Value| v["label"]["state"].as_str().unwrap().to_string();
    use serde_json::json;
    assert_eq!(
        at(0.1)["label"],
        json!({"state":"closed","episode":null,"left_s":null,"label":null})
    );
    // The stop's tick waits for the recorder; the next opens the window for 1 s.
    let stop = ticks
        .iter()
        .position(|v| v["recording"] == false && v["t"].as_f64().unwrap() > 0.5)
        .unwrap();
    assert_eq!(
        ticks[stop]["label"],
        json!({"state":"awaiting","episode":null,"left_s":null,"label":null})
    );
    let open = &ticks[stop + 1]["label"];
    assert_eq!(state(&ticks[stop + 1]), "open", "{open}");
    assert_eq!(
        (open["episode"].as_u64(), open["label"].as_str()),
        (Some(0), None)
    );
    assert!(
        (open["left_s"].as_f64().unwrap() - 1.0).abs() < 1e-9,
        "{open}"
    );
    let later = &at(1.1)["label"];
    assert!(later["left_s"].as_f64().unwrap() < 1.0 - 0.25, "{later}");
    assert_eq!(at(1.3)["label"]["label"], "success");
    assert_eq!(state(at(1.3)), "open");
    // Its time is up: closed, and it still says what the last window got.
    let t_open = ticks[stop + 1]["t"].as_f64().unwrap();
    assert_eq!(
        at(t_open + 1.0)["label"],
        json!({"state":"closed","episode":0,"left_s":null,"label":"success"})
    );
    assert_eq!(state(at(t_open + 0.98)), "open");
    // Recording the next take: still the last window; after it, a window for episode 1 that closes
    // without a verdict.
    assert_eq!(at(2.8)["recording"], true);
    assert_eq!(at(2.8)["label"]["episode"], 0);
    assert_eq!(at(3.3)["label"]["episode"], 1);
    assert_eq!(state(at(3.3)), "open");
    assert_eq!(
        at(4.4)["label"],
        json!({"state":"closed","episode":1,"left_s":null,"label":null})
    );

    // Without a dataset there is nothing to label: no field.
    let bare = work.path().join("bare.jsonl");
    let out = support::untether_cmd()
        .args(["teleop", "--headless", "--script"])
        .arg(&script)
        .arg("--trace")
        .arg(&bare)
        .output()
        .unwrap();
    assert!(out.status.success());
    let first: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(&bare)
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    assert!(first.get("label").is_none(), "{first}");
}
