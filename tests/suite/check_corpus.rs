//! `untether dataset check` against the real lerobot on a corpus of damaged datasets (issue 16 items 4
//! and 6; reliability review D4). `tests/crosscheck/check_corpus.py` makes ~75 copies of the golden
//! datasets, each with one defect (the review's 38 "false ok" classes: stats.json not UTF-8, bit flips
//! in data parquets and MP4s, truncated MP4s, info.json semantics, empty task lists, broken PNG bytes;
//! plus bit flips and truncations more generally) or none (known-good variants), and runs the real
//! validator on each. The rule, case by case:
//!
//! - lerobot FAILs it ⇒ check reports an error;
//! - lerobot PASSes it and hands out the same items as for the untouched dataset ⇒ no error
//!   (warnings allowed: what loads but is not what lerobot writes);
//! - lerobot PASSes it but its items differ from the untouched dataset's (a float16 declaration over
//!   float32 data) ⇒ an error: the loader returns silently wrong data.
//!
//! Decisions per class, where the validator is stricter than the loader: its stats.json comparison
//! (tight tolerance) FAILs a data bit flip that changes one value; lerobot loads such a dataset, but
//! the changed value is wrong data and the stats no longer describe it, so check's `stats-values`
//! error is the right verdict and the rule above holds unchanged. `splits` as a string: the validator
//! crashes on it (lerobot's own tools index it by split name), so it is an error. No class needed an
//! exception.
//!
//! The validator costs 2-10 s per case on a busy machine; its verdicts are cached in
//! `$UNTETHER_CACHE/check-corpus-verdicts.json` by a digest of the validator, the generator and every
//! byte of the case, so a re-run validates only what changed (delete the file to validate all again).

use crate::support::{lerobot_python, shared, untether_cmd};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use untether::dataset::check::{check, CheckOptions, Report, Severity};

fn verdict_cache() -> PathBuf {
    let cache = std::env::var_os("UNTETHER_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var_os("HOME").expect("HOME is set")).join(".cache/untether")
        });
    cache.join("check-corpus-verdicts.json")
}

/// Makes the corpus in `out` and returns the validator's verdicts (case -> verdict).
fn make_corpus(out: &Path) -> serde_json::Map<String, Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/crosscheck/check_corpus.py");
    let run = Command::new(lerobot_python())
        .arg(&script)
        .arg("--golden")
        .arg(shared().join("lerobot"))
        .arg("--validator")
        .arg(shared().join("lerobot/validate_lerobot.py"))
        .arg("--cache")
        .arg(verdict_cache())
        .arg(out)
        .env("HF_HUB_OFFLINE", "1")
        .output()
        .expect("run check_corpus.py");
    assert!(
        run.status.success(),
        "{} failed:\n{}{}",
        script.display(),
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(out.join("verdicts.json")).expect("verdicts.json");
    match serde_json::from_str(&text).expect("verdicts.json is JSON") {
        Value::Object(m) => m,
        other => panic!("verdicts.json is not an object: {other}"),
    }
}

fn first_error(rep: &Report) -> String {
    rep.problems
        .iter()
        .find(|p| p.severity == Severity::Error)
        .map(|p| format!("[{}] {}", p.rule, p.what))
        .unwrap_or_else(|| {
            let w: Vec<&str> = rep.problems.iter().map(|p| p.rule).collect();
            format!("no error; warnings {w:?}")
        })
}

fn cut(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        s.chars().take(n).collect::<String>() + "…"
    }
}

#[test]
fn check_errors_exactly_where_the_real_lerobot_fails_on_the_corrupted_corpus() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("corpus");
    let verdicts = make_corpus(&out);
    assert!(verdicts.len() >= 60, "only {} cases", verdicts.len());
    let mut rows = Vec::new();
    let mut agree = 0;
    let mut quick_wrong = Vec::new();
    for (name, v) in &verdicts {
        let dir = out.join(name);
        let pass = v["pass"].as_bool().unwrap_or(false);
        let same = v["same_as_base"].as_bool().unwrap_or(true);
        let want_error = !pass || !same;
        let rep = check(&dir, CheckOptions::full());
        assert!(rep.decoded, "{name}: the default check decodes");
        let got_error = !rep.is_clean();
        // The known-good variants must be what they claim: loaded, and the same items as golden.
        let good_claim_broken = name.starts_with("good_") && want_error;
        if got_error == want_error && !good_claim_broken {
            agree += 1;
        } else {
            let lerobot = match (pass, same) {
                (false, _) => format!(
                    "FAIL {}",
                    v["fails"][0].as_str().unwrap_or("(no FAIL line)")
                ),
                (true, true) => "PASS".into(),
                (true, false) => "PASS, but its items differ from the untouched dataset's".into(),
            };
            rows.push(format!(
                "{name:<34} | {:<60} | {}",
                cut(&lerobot, 60),
                cut(&first_error(&rep), 110)
            ));
        }
        // --quick may miss what only a decode finds, but never errors where the full check does not.
        let quick = check(&dir, CheckOptions::default());
        if quick.decoded || (!quick.is_clean() && !got_error) {
            quick_wrong.push(format!("{name}: quick {}", first_error(&quick)));
        }
    }
    let n = verdicts.len();
    eprintln!("check corpus: {n} cases, {agree} agree with the real lerobot");
    assert!(
        rows.is_empty(),
        "{} of {n} cases disagree with the real lerobot ({agree} agree):\n{:<34} | {:<60} | {}\n{}",
        rows.len(),
        "case",
        "lerobot validator",
        "untether dataset check",
        rows.join("\n")
    );
    assert!(quick_wrong.is_empty(), "{}", quick_wrong.join("\n"));
}

#[test]
fn quick_says_it_did_not_decode_and_the_full_check_finds_the_damaged_frame() {
    let (_tmp, dir) = crate::support::temp_copy("golden");
    // Cut the MP4 by one byte: its last frame's data runs past the end of the file.
    let mp4 = dir.join("videos/observation.images.cam_high/chunk-000/file-000.mp4");
    let bytes = std::fs::read(&mp4).unwrap();
    std::fs::write(&mp4, &bytes[..bytes.len() - 1]).unwrap();
    let full = untether_cmd()
        .args(["dataset", "check"])
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&full.stdout);
    assert_eq!(full.status.code(), Some(1), "{text}");
    assert!(text.contains("error[video-decode]"), "{text}");
    assert!(!text.contains("--quick"), "{text}");
    let quick = untether_cmd()
        .args(["dataset", "check", "--quick"])
        .arg(&dir)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&quick.stdout);
    // The sample table still shows the cut without decoding.
    assert!(text.contains("error[video-truncated]"), "{text}");
    assert!(!text.contains("video-decode"), "{text}");
    assert!(
        text.contains("(--quick: video and PNG frames were not decoded"),
        "{text}"
    );
    let ok = untether_cmd()
        .args(["dataset", "check", "--quick", "--json"])
        .arg(crate::support::golden("golden"))
        .output()
        .unwrap();
    let json: Value = serde_json::from_slice(&ok.stdout).unwrap();
    assert_eq!(ok.status.code(), Some(0));
    assert_eq!(json["decoded"], Value::Bool(false));
}
