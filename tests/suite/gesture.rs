//! The foot-tap gesture (SPEC §6 "Tap gesture", G4 §4.1) on recorded-style traces (tests/support/foot.rs):
//! the ROC over operators of random style (detection falls and false triggers fall as the threshold
//! rises; 0.85 meets ≥ 95 % and ≤ 1 false trigger per 10 minutes), G4's record and test routines, no
//! tap across a bad foot sensor, and `untether gesture tap` through the real binary.

use crate::support::foot::{self, FootGen, Operator, Sample, Style};
use crate::support::untether_cmd;
use std::io::Write;
use std::process::Stdio;
use untether::input::gesture::{TapConfig, TapDetector, TapPhase, TapRoutine};

#[test]
fn the_roc_falls_with_the_threshold_and_the_default_meets_the_targets() {
    let base = TapConfig::default();
    let ops: Vec<Operator> = (101..=108)
        .map(|s| Operator::new(s, &base, 10, 75.0))
        .collect();
    let rows = foot::roc(&ops, base, &[0.75, 0.8, 0.85, 0.9, 0.95]);
    for w in rows.windows(2) {
        assert!(
            w[1].detected <= w[0].detected && w[1].false_hits <= w[0].false_hits,
            "not monotone: {rows:#?}"
        );
    }
    let (low, def, high) = (rows[0], rows[2], rows[4]);
    assert!(def.non_tap_s >= 600.0, "{def:?}");
    assert!(
        def.rate() >= 0.95 && def.false_per_10min() <= 1.0,
        "{def:?}"
    );
    // The ends of the curve really trade: too low fires on walking and single taps, too high misses.
    assert!(low.false_hits > def.false_hits, "{rows:#?}");
    assert!(high.detected < def.detected, "{rows:#?}");
}

fn feed(r: &mut TapRoutine, s: &[Sample]) -> usize {
    s.iter().filter_map(|&(t, p, q)| r.push(t, p, q)).count()
}

#[test]
fn record_then_test_passes_on_another_tap_and_fails_on_walking() {
    let cfg = TapConfig::default();
    let mut g = FootGen::new(7);
    let style = Style::random(&mut g.rng);
    let mut r = TapRoutine::new(cfg);
    g.stand(1.0);
    // Record: the button is held around a double tap.
    let t0 = g.now();
    r.start_record(t0);
    g.stand(0.5);
    let s = style.jittered(&mut g.rng);
    g.double_tap(s);
    g.stand(0.4);
    let t1 = g.now();
    assert_eq!(feed(&mut r, &g.since(0.0)), 0);
    let tpl = r.finish_record(t1).unwrap();
    assert!(
        tpl.duration() > 0.3 && tpl.duration() < 1.2,
        "{}",
        tpl.duration()
    );
    assert_eq!(r.phase(), TapPhase::Untested);
    // Test while walking in place: refused.
    g.stand(1.0);
    let t2 = g.now();
    feed(&mut r, &g.since(t1));
    r.start_test(t2).unwrap();
    g.walk(4.0);
    let t3 = g.now();
    feed(&mut r, &g.since(t2));
    let res = r.finish_test(t3).unwrap();
    assert!(!res.passed && res.best_score < cfg.threshold, "{res:?}");
    // Test with another double tap of the same operator: passes, and then it is operational.
    g.stand(1.0);
    let t4 = g.now();
    feed(&mut r, &g.since(t3));
    r.start_test(t4).unwrap();
    g.stand(0.3);
    let s = style.jittered(&mut g.rng);
    g.double_tap(s);
    g.stand(0.3);
    let t5 = g.now();
    assert_eq!(feed(&mut r, &g.since(t4)), 0, "no tap fires during a test");
    let res = r.finish_test(t5).unwrap();
    assert!(res.passed, "{res:?}");
    assert_eq!(r.phase(), TapPhase::Operational);
    // Operational: three more taps, three toggles; a walk in between, none.
    g.taps_in_style(style, 2);
    g.walk(6.0);
    g.taps_in_style(style, 1);
    assert_eq!(feed(&mut r, &g.since(t5)), 3);
}

#[test]
fn no_tap_fires_across_a_gap_or_a_bad_foot() {
    let cfg = TapConfig::default();
    let op = Operator::new(31, &cfg, 4, 1.0);
    let s = op.taps.samples();
    let taps = op.taps.taps();
    assert_eq!(
        foot::score_events(&foot::detect(cfg, &op.template, s), taps),
        (4, 0)
    );
    // The second tap loses 5 samples (50 ms) in its middle; the third sees the foot go bad.
    let (a2, b2) = taps[1];
    let (a3, b3) = taps[2];
    let gap = (a2 + b2) / 2.0;
    let bad = (a3 + b3) / 2.0;
    let mut d = TapDetector::new(cfg, op.template.clone());
    let mut events = Vec::new();
    for &(t, p, q) in s {
        if (gap..gap + 5.0 / foot::RATE).contains(&t) {
            continue;
        }
        if (bad..bad + 1.0 / foot::RATE).contains(&t) {
            d.reset(); // the tracker bank said stale / frozen / flipped
        }
        events.extend(d.push(t, p, q));
    }
    assert_eq!(d.gaps(), 1);
    let hit: Vec<bool> = taps
        .iter()
        .map(|&(a, b)| events.iter().any(|e| e.t >= a && e.t <= b + 0.6))
        .collect();
    assert_eq!(hit, [true, false, false, true], "{events:?}");
}

fn lines(s: &[Sample]) -> String {
    s.iter()
        .map(|(t, p, q)| {
            format!(
                "{{\"t\":{t},\"p\":[{},{},{}],\"q\":[{},{},{},{}]}}\n",
                p[0], p[1], p[2], q[0], q[1], q[2], q[3]
            )
        })
        .collect()
}

fn gesture_tap(args: &[&str], input: String) -> (Option<i32>, String, String) {
    let mut child = untether_cmd()
        .args(["gesture", "tap"])
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let out = child.wait_with_output().unwrap();
    // A refused template exits before reading: the pipe may close under the writer.
    let _ = writer.join().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_gesture_tap_command_prints_each_tap_and_names_bad_lines() {
    let cfg = TapConfig::default();
    let op = Operator::new(42, &cfg, 5, 4.0);
    let dir = tempfile::tempdir().unwrap();
    let tpl = dir.path().join("tap.jsonl");
    std::fs::write(&tpl, op.template.to_json_lines()).unwrap();
    let tpl = tpl.to_str().unwrap();
    // Five taps, then mixed activity shifted after them, with one broken line among the taps.
    let mut input = lines(op.taps.samples());
    let end = op.taps.now();
    let mut act = FootGen::new(43);
    act.activity(30.0);
    let shifted: Vec<Sample> = act
        .samples()
        .iter()
        .map(|&(t, p, q)| (t + end, p, q))
        .collect();
    input += &lines(&shifted);
    let mut ls: Vec<&str> = input.lines().collect();
    ls.insert(200, "{\"t\":1.0,\"p\":[0.1,0.2]}");
    let input = ls.join("\n") + "\n";
    let (code, out, err) = gesture_tap(&["--template", tpl], input.clone());
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("stdin line 201:") && err.contains("[x,y,z]"),
        "{err}"
    );
    let events: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let taps = op.taps.taps();
    assert_eq!(events.len(), taps.len(), "{out}");
    for (e, &(a, b)) in events.iter().zip(taps) {
        let t = e["t"].as_f64().unwrap();
        assert!(
            t >= a && t <= b + 0.6 && e["score"].as_f64().unwrap() >= 0.85,
            "{e} for {a}..{b}"
        );
    }
    // A threshold of 1 needs an identical foot: nothing; a bad threshold and a flat template: exit 2.
    let (code, out, _) = gesture_tap(&["--template", tpl, "--threshold", "1"], input);
    assert_eq!((code, out.as_str()), (Some(0), ""));
    let (code, _, err) = gesture_tap(&["--template", tpl, "--threshold", "1.5"], String::new());
    assert!(
        code == Some(2) && err.contains("gesture.threshold = 1.5"),
        "{err}"
    );
    let flat = dir.path().join("flat.jsonl");
    let mut g = FootGen::new(1);
    g.stand(1.0);
    std::fs::write(&flat, lines(g.samples())).unwrap();
    let (code, _, err) = gesture_tap(&["--template", flat.to_str().unwrap()], String::new());
    assert!(
        code == Some(2)
            && err.contains("flat.jsonl: the foot hardly moved")
            && err.contains("tap twice"),
        "{err}"
    );
    let broken = dir.path().join("broken.jsonl");
    std::fs::write(&broken, "# tap\n{\"t\":0,\"p\":[0,0,0]}\n").unwrap();
    let (code, _, err) = gesture_tap(&["--template", broken.to_str().unwrap()], String::new());
    assert!(
        code == Some(2) && err.contains("broken.jsonl:2: expected"),
        "{err}"
    );
}
