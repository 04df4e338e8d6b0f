//! The foot tap through the real binary (issue 12, SPEC §6 "Tap gesture"): a recorded-style foot trace
//! (tests/support/foot.rs) as a headless script's foot sensor lines; the record and test routines from
//! the script's actions (the keys `p` / `P`); the detector runs in the tracker source at the sensor
//! rate and a detection toggles the trace's `mode`. The tested template is saved for the operator and
//! a second session detects with it at once; a foot dropout keeps a tap from toggling anything.

use super::super::headless::{run_script_env, t_of, Run};
use crate::support::foot::{FootGen, Sample, Style};
use crate::support::Script;
use untether::input::gesture::{TapConfig, TapTemplate};

const STYLE: Style = Style {
    interval_s: 0.25,
    duty: 0.75,
    amp_m: 0.035,
    second_ratio: 0.95,
    pitch_per_m: 7.0,
};

/// Every generated foot sample as a script keyframe (the player samples at the same 120 Hz instants).
fn foot_lines(mut s: Script, samples: &[Sample]) -> Script {
    for (t, p, q) in samples {
        s = s.raw(&format!(
            "{{\"t\":{t:.6},\"sensor\":\"foot\",\"p\":[{:.6},{:.6},{:.6}],\"q\":[{:.7},{:.7},{:.7},{:.7}]}}",
            p[0], p[1], p[2], q[0], q[1], q[2], q[3]
        ));
    }
    s
}

fn action(s: Script, t: f64, a: &str) -> Script {
    s.raw(&format!("{{\"t\":{t:.4},\"action\":\"{a}\"}}"))
}

/// (time, new mode) of every change of the trace's `mode`.
fn mode_changes(r: &Run) -> Vec<(f64, String)> {
    let mut out = Vec::new();
    let mut last = "arm".to_string();
    for v in &r.ticks {
        let m = v["mode"].as_str().unwrap().to_string();
        if m != last {
            out.push((t_of(v), m.clone()));
            last = m;
        }
    }
    out
}

fn has_message(r: &Run, start: &str) -> bool {
    r.messages.iter().any(|(_, m)| m.starts_with(start))
}

#[test]
fn record_test_then_each_foot_tap_toggles_the_mode_and_the_template_is_saved_and_reused() {
    let data = tempfile::tempdir().unwrap();
    let env = [("XDG_DATA_HOME", data.path())];
    let mut g = FootGen::new(7);
    let mut s = Script::new();
    g.stand(1.0);
    // Record: the latch on, wait, tap twice, wait, the latch off.
    s = action(s, g.now(), "tap_record");
    g.stand(0.4);
    g.double_tap(STYLE);
    g.stand(0.3);
    s = action(s, g.now(), "tap_record");
    g.stand(0.5);
    // Test: the same, with the test latch.
    s = action(s, g.now(), "tap_test");
    g.stand(0.3);
    g.double_tap(STYLE);
    g.stand(0.4);
    s = action(s, g.now(), "tap_test");
    // Two seconds of standing, then a tap → Drive; walking in place; a tap → Arm.
    g.stand(2.0);
    let (_, to_drive) = g.double_tap(STYLE);
    g.stand(1.5);
    let walk_from = g.now();
    g.walk(6.0);
    let walk_to = g.now();
    g.stand(1.5);
    let (_, to_arm) = g.double_tap(STYLE);
    g.stand(1.5);
    let s = foot_lines(s, g.samples()).end(g.now());
    let r = run_script_env(&s, &["--input", "tracker", "--operator", "ada"], &env);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(has_message(&r, "Tap template recorded"), "{:?}", r.messages);
    assert!(has_message(&r, "Tap test passed"), "{:?}", r.messages);
    let changes = mode_changes(&r);
    assert_eq!(changes.len(), 2, "mode changes {changes:?}");
    assert_eq!(changes[0].1, "drive");
    assert_eq!(changes[1].1, "arm");
    // Detected within a template length of the tap's end, never during the walk.
    assert!(
        changes[0].0 > to_drive - 0.4 && changes[0].0 < to_drive + 0.3,
        "{changes:?} vs the tap ending at {to_drive:.2}"
    );
    assert!(changes[1].0 > walk_to && changes[1].0 < to_arm + 0.3);
    assert!(!changes.iter().any(|(t, _)| *t > walk_from && *t < walk_to));
    let last = r.ticks.last().unwrap();
    assert_eq!(last["tap"]["routine"], "operational");
    assert_eq!(last["tap"]["detections"], 2);
    assert_eq!(last["tap"]["enabled"], true);
    // Before the test passed, the record/test taps toggled nothing; the live score is in the trace.
    let best = r
        .ticks
        .iter()
        .filter(|v| t_of(v) < to_drive - 1.0)
        .map(|v| v["tap"]["score"].as_f64().unwrap())
        .fold(0.0, f64::max);
    assert!(best >= 0.85, "best score before operational {best}");

    // The tested template was saved for ada, in the `gesture tap --template` format.
    let file = data.path().join("untether/operators/ada.tap.jsonl");
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let tpl = TapTemplate::from_json_lines(&text, "saved", &TapConfig::default()).unwrap();
    assert!(
        tpl.samples.len() > 40 && tpl.duration() < 1.5,
        "{}",
        tpl.samples.len()
    );

    // The next session loads it: operational at once, the first tap toggles.
    let mut g = FootGen::new(8);
    g.stand(1.5);
    let (_, end) = g.double_tap(STYLE);
    g.stand(1.0);
    let s = foot_lines(Script::new(), g.samples()).end(g.now());
    let r = run_script_env(&s, &["--input", "tracker", "--operator", "ada"], &env);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let changes = mode_changes(&r);
    assert_eq!(changes.len(), 1, "{changes:?}");
    assert!(
        changes[0].1 == "drive" && changes[0].0 < end + 0.3,
        "{changes:?}"
    );
    assert_eq!(r.ticks[0]["tap"]["routine"], "operational");
}

#[test]
fn a_foot_dropout_disables_the_detector_and_a_broken_template_file_is_named() {
    let data = tempfile::tempdir().unwrap();
    let env = [("XDG_DATA_HOME", data.path())];
    // A saved template (from a recording as the record routine would make it).
    let mut g = FootGen::new(11);
    let tpl = g.record(STYLE, &TapConfig::default()).unwrap();
    let dir = data.path().join("untether/operators");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("bo.tap.jsonl"), tpl.to_json_lines()).unwrap();
    // A tap while the foot is lost for 0.3 s in its middle, then a clean one.
    let mut g = FootGen::new(12);
    g.stand(1.5);
    let (start, _) = g.double_tap(STYLE);
    g.stand(2.0);
    let (_, clean_end) = g.double_tap(STYLE);
    g.stand(1.0);
    let lost_at = start + 0.1;
    let samples: Vec<Sample> = g
        .samples()
        .iter()
        .copied()
        .filter(|s| !(s.0 > lost_at && s.0 < lost_at + 0.3))
        .collect();
    let s = foot_lines(Script::new(), &samples)
        .raw(&format!(
            "{{\"t\":{lost_at:.4},\"sensor\":\"foot\",\"lost\":true}}"
        ))
        .raw(&format!(
            "{{\"t\":{:.4},\"sensor\":\"foot\",\"found\":true}}",
            lost_at + 0.3
        ))
        .end(g.now());
    let r = run_script_env(&s, &["--input", "tracker", "--operator", "bo"], &env);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let changes = mode_changes(&r);
    assert_eq!(changes.len(), 1, "{changes:?}");
    assert!(changes[0].0 > clean_end - 0.4, "{changes:?}");
    // While the foot was lost the detector said so.
    let during = r.ticks.iter().find(|v| t_of(v) > lost_at + 0.2).unwrap();
    assert_eq!(during["tap"]["enabled"], false, "{during}");

    // A broken template file: the session refuses to start, naming the file and its line.
    std::fs::write(dir.join("bo.tap.jsonl"), "{\"t\":0,\"p\":[0,0]}\n").unwrap();
    let r = run_script_env(
        &Script::new().end(0.5),
        &["--input", "tracker", "--operator", "bo"],
        &env,
    );
    assert_ne!(r.code, Some(0));
    assert!(
        r.stderr.contains("bo.tap.jsonl:1") && r.stderr.contains("record the tap again"),
        "{}",
        r.stderr
    );
}
