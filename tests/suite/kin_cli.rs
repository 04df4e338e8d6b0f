//! `untether kin` as a stream: answers line by line while stdin stays open, one output line per input
//! line whatever the bytes, and errors (never `ok:true` or `null`s) for inputs that are not a rigid
//! transform or overflow.

use crate::support;

use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::process::Stdio;
use std::sync::mpsc;
use std::time::Duration;

/// Runs `untether kin <sub>` on `input` (bytes, not necessarily UTF-8) and returns its output lines.
fn run_kin_bytes(sub: &str, input: &[u8]) -> Vec<Value> {
    let mut child = support::untether_cmd()
        .args(["kin", sub])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn untether");
    let mut stdin = child.stdin.take().unwrap();
    let input = input.to_vec();
    let writer = std::thread::spawn(move || stdin.write_all(&input));
    let out = child.wait_with_output().expect("wait");
    writer.join().unwrap().unwrap();
    assert!(
        out.status.success(),
        "kin {sub} exited {:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("bad output line {l}: {e}")))
        .collect()
}

#[test]
fn kin_answers_each_line_before_stdin_closes() {
    let mut child = support::untether_cmd()
        .args(["kin", "fk"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn untether");
    let mut stdin = child.stdin.take().unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            if tx.send(line.expect("read stdout")).is_err() {
                break;
            }
        }
    });
    for q in ["[0,0,0,0,0,0]", "[0.1,-0.5,0.6,0.1,0.3,-0.2]"] {
        writeln!(stdin, "{{\"q\":{q}}}").unwrap();
        stdin.flush().unwrap();
        // stdin stays open: the answer must come without EOF.
        let answer = rx
            .recv_timeout(Duration::from_secs(20))
            .unwrap_or_else(|_| panic!("no answer to q = {q} within 20 s while stdin is open"));
        let v: Value = serde_json::from_str(&answer).unwrap();
        assert!(v["T"].is_array(), "{answer}");
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
    reader.join().unwrap();
}

#[test]
fn kin_answers_a_line_that_is_not_utf8_and_goes_on() {
    // The review's kin_utf8.txt, with the bytes that are really not UTF-8 (its middle line had become
    // U+FFFD, which is valid), and CRLF endings and a missing final newline as `lines()` accepted them.
    let input = b"{\"q\":[0,0,0,0,0,0]}\n\xff\xfe\x80\n{\"q\":[0,0,0,0,0,0]}\r\n\xc3\n{\"q\":[0,0,0,0,0,0]}";
    let out = run_kin_bytes("fk", input);
    assert_eq!(out.len(), 5, "one output line per input line: {out:?}");
    for i in [0, 2, 4] {
        assert!(out[i]["T"].is_array(), "line {}: {}", i + 1, out[i]);
    }
    for i in [1, 3] {
        let e = out[i]["error"].as_str().unwrap_or_default();
        assert!(e.contains("not valid UTF-8"), "line {}: {}", i + 1, out[i]);
    }
    let ik = run_kin_bytes("ik", b"\xff\n");
    assert!(
        ik[0]["error"].as_str().unwrap().contains("UTF-8"),
        "{}",
        ik[0]
    );
}

#[test]
fn kin_rejects_what_is_not_a_rigid_transform_and_never_says_ok_on_nan() {
    // The review's kin_bad.txt (lines 1 and 2 for ik, line 3 for fk), plus the other non-rotations it
    // found answered with ok:true.
    let q0 = "\"q0\":[0,-0.9,1.1,0,-0.3,0]";
    let lines = [
        (
            format!("{{\"T\":[[0,0,0,0],[0,0,0,0],[0,0,0,0],[0,0,0,1]],{q0}}}"),
            "not orthonormal",
        ),
        (
            format!("{{\"T\":[[2,0,0,0.3],[0,2,0,0],[0,0,2,0.3],[0,0,0,1]],{q0}}}"),
            "not orthonormal",
        ),
        (
            format!("{{\"T\":[[1,0,0,0.3],[0,1,0,0],[0,0,-1,0.3],[0,0,0,1]],{q0}}}"),
            "det = -1",
        ),
        (
            format!("{{\"T\":[[1e300,0,0,0.3],[0,1e300,0,0],[0,0,1e300,0.3],[0,0,0,1]],{q0}}}"),
            "not orthonormal",
        ),
        (
            format!("{{\"T\":[[1,0,0,0.3],[0,1,0,0],[0,0,1,0.3],[0,0,1,1]],{q0}}}"),
            "last row",
        ),
    ];
    let input: String = lines.iter().map(|(l, _)| format!("{l}\n")).collect();
    let out = run_kin_bytes("ik", input.as_bytes());
    assert_eq!(out.len(), lines.len());
    for ((line, want), o) in lines.iter().zip(&out) {
        let e = o["error"].as_str().unwrap_or_default();
        assert!(e.contains(want), "{line} -> {o} (want {want:?})");
    }

    let nan = [
        "{\"T\":[[1,0,0,0.3],[0,1,0,0],[0,0,1,0.3],[0,0,0,1]],\"q0\":[1e308,0,0,0,0,0]}",
        "{\"T\":[[1,0,0,1e308],[0,1,0,0],[0,0,1,0.3],[0,0,0,1]],\"q0\":[0,-0.9,1.1,0,-0.3,0]}",
        "{\"T\":[[1,0,0,1e308],[0,1,0,0],[0,0,1,0.3],[0,0,0,1]],\"q0\":[0,-0.9,1.1,0,-0.3,0],\"solver\":\"dls\"}",
        "{\"T\":[[1,0,0,1e308],[0,1,0,0],[0,0,1,0.3],[0,0,0,1]],\"q0\":[0,-0.9,1.1,0,-0.3,0],\"solver\":\"g4\"}",
    ];
    let out = run_kin_bytes("ik", format!("{}\n", nan.join("\n")).as_bytes());
    assert_eq!(out.len(), nan.len());
    for (line, o) in nan.iter().zip(&out) {
        assert_eq!(o["ok"], false, "{line} -> {o}");
        assert!(o["reason"].is_string(), "{line} -> {o}");
        assert!(!o.to_string().contains("null"), "{line} -> {o}");
    }

    let fk = run_kin_bytes("fk", b"{\"q\":[1e308,0,0,0,0,0]}\n");
    assert!(
        fk[0]["error"].as_str().unwrap().contains("not finite"),
        "{}",
        fk[0]
    );
}
