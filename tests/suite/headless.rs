//! End to end through the real binary: `untether teleop --headless --script S --trace T` on the
//! simulated robot and the simulated clock, asserting on the trace (docs/HEADLESS.md). The scenarios
//! are the teleop core's (wall push, per-arm fallback, deadman release, stale and lost input), here
//! with the real loop, the real input merge and the simulated arms' lag in between.

use crate::support::{untether_cmd, Script};
use serde_json::Value;
use std::path::Path;

pub(crate) struct Run {
    pub code: Option<i32>,
    pub stderr: String,
    pub ticks: Vec<Value>,
    pub messages: Vec<(f64, String)>,
    /// The exit hold line (`{"t":T,"hold":{...}}`), the trace's last.
    pub hold: Option<Value>,
    pub raw: String,
}

pub(crate) fn run_script(script: &Script, extra: &[&str]) -> Run {
    run_script_env(script, extra, &[])
}

/// The same with extra environment variables (e.g. `XDG_DATA_HOME` for the operator files).
pub(crate) fn run_script_env(script: &Script, extra: &[&str], env: &[(&str, &Path)]) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let script = script.write(&dir.path().join("s.jsonl"));
    run_file_env(&script, &dir.path().join("t.jsonl"), extra, env)
}

fn run_file(script: &Path, trace: &Path, extra: &[&str]) -> Run {
    run_file_env(script, trace, extra, &[])
}

fn run_file_env(script: &Path, trace: &Path, extra: &[&str], env: &[(&str, &Path)]) -> Run {
    let mut cmd = untether_cmd();
    for (k, v) in env {
        cmd.env(k, v);
    }
    let out = cmd
        .args(["teleop", "--headless", "--script"])
        .arg(script)
        .arg("--trace")
        .arg(trace)
        .args(extra)
        .output()
        .unwrap();
    let raw = std::fs::read_to_string(trace).unwrap_or_default();
    let mut ticks = Vec::new();
    let mut messages = Vec::new();
    let mut hold = None;
    let lines: Vec<&str> = raw.lines().collect();
    for (n, l) in lines.iter().enumerate() {
        let v: Value =
            serde_json::from_str(l).unwrap_or_else(|e| panic!("bad trace line {l}: {e}"));
        if v.get("hold").is_some() {
            assert_eq!(
                n + 1,
                lines.len(),
                "the exit hold is not the last line: {l}"
            );
            hold = Some(v);
        } else if let Some(m) = v.get("message") {
            messages.push((v["t"].as_f64().unwrap(), m.as_str().unwrap().to_string()));
        } else {
            ticks.push(v);
        }
    }
    Run {
        code: out.status.code(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        ticks,
        messages,
        hold,
        raw,
    }
}

pub(crate) fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}
pub(crate) fn vec3(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [f(&a[0]), f(&a[1]), f(&a[2])]
}
pub(crate) fn q6(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(f).collect()
}
pub(crate) fn t_of(v: &Value) -> f64 {
    f(&v["t"])
}
pub(crate) fn arm<'a>(tick: &'a Value, side: &str) -> &'a Value {
    &tick["arms"][side]
}
/// The first tick at or after time t.
pub(crate) fn at(run: &Run, t: f64) -> usize {
    run.ticks
        .iter()
        .position(|v| t_of(v) >= t - 1e-9)
        .unwrap_or_else(|| panic!("no tick at {t}"))
}

#[test]
fn the_trace_has_one_documented_line_per_tick_and_the_session_ends_on_end() {
    let r = run_script(&Script::new().tap(0.2, "r1", 0.1).end(1.0), &[]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(r.stderr.contains("script ended"), "{}", r.stderr);
    // 0.00 .. 1.00 inclusive at 50 Hz.
    assert_eq!(r.ticks.len(), 51);
    for (n, v) in r.ticks.iter().enumerate() {
        assert_eq!(v["tick"].as_u64(), Some(n as u64));
        assert!((t_of(v) - n as f64 * 0.02).abs() < 1e-9);
        for key in ["selected", "speed", "arms", "base"] {
            assert!(v.get(key).is_some(), "tick {n} lacks {key}: {v}");
        }
        for side in ["left", "right"] {
            let a = arm(v, side);
            assert_eq!(a["q"].as_array().unwrap().len(), 6);
            assert_eq!(a["q_meas"].as_array().unwrap().len(), 6);
            assert_eq!(a["target"].as_array().unwrap().len(), 3);
            assert_eq!(a["ee"].as_array().unwrap().len(), 3);
            assert!(a["gripper"].is_number() && a["fails"].is_u64());
            let ik = a["ik"].as_str().unwrap();
            assert!(
                ["ok", "hold", "fail", "fallback", "homing"].contains(&ik),
                "{ik}"
            );
        }
        let b = &v["base"];
        assert!(b["v"].is_number() && b["w"].is_number() && b["deadman"].is_boolean());
    }
    assert_eq!(r.ticks[0]["selected"], "both");
    assert_eq!(r.ticks[r.ticks.len() - 1]["selected"], "right");
    assert_eq!(f(&r.ticks[0]["speed"]), 0.5);
    // Every exit ends in one line saying what the exit hold commanded: the last commanded goals.
    let hold = r.hold.as_ref().expect("no exit hold line");
    let last = r.ticks.last().unwrap();
    for side in ["left", "right"] {
        assert_eq!(hold["hold"][side]["q"], arm(last, side)["q"], "{hold}");
        assert_eq!(hold["hold"][side]["gripper"], arm(last, side)["gripper"]);
        // The simulator sends every command as it is.
        assert_eq!(arm(last, side)["sent"], arm(last, side)["q"]);
    }
    assert!(t_of(hold) >= t_of(last));
    assert_eq!(last["contact"], serde_json::json!([]));
    // At rest at home, the measured EE is the home EE (SPEC: ≈ (0.2585, 0, 0.3060)), less the sim's
    // servo sag under gravity (P-only position loops: about a centimetre at the EE, downward).
    let ee = vec3(&arm(&r.ticks[0], "left")["ee"]);
    assert!(
        (ee[0] - 0.2585).abs() < 0.015 && ee[1].abs() < 1e-9 && (ee[2] - 0.306).abs() < 0.015,
        "{ee:?}"
    );
}

#[test]
fn wall_push_stops_the_target_at_the_wall_and_throttles_the_message() {
    // Right arm only, stick up (z) for 6 s: 0.05 m/s from z 0.306 reaches z_max 0.45 after ~3 s.
    let r = run_script(
        &Script::new()
            .tap(0.1, "r1", 0.1)
            .axis(0.3, "right_y", 1.0)
            .axis(6.3, "right_y", 0.0)
            .end(7.0),
        &[],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let z: Vec<f64> = r
        .ticks
        .iter()
        .map(|v| vec3(&arm(v, "right")["target"])[2])
        .collect();
    assert!(
        z.iter().all(|&z| z <= 0.45 + 1e-12),
        "target beyond the wall"
    );
    let first_wall = z
        .iter()
        .position(|&z| z >= 0.45 - 1e-12)
        .expect("never reached the wall");
    let t_wall = t_of(&r.ticks[first_wall]);
    assert!((2.9..3.6).contains(&t_wall), "reached the wall at {t_wall}");
    // The target stays at the wall while the stick keeps pushing.
    let end_push = at(&r, 6.3);
    assert!(z[first_wall..end_push]
        .iter()
        .all(|&z| (z - 0.45).abs() < 1e-12));
    // The measured EE follows (with the sim's lag) and stops there too, a little below it (the sim's
    // servos sag under gravity).
    let ee_z = vec3(&arm(&r.ticks[end_push], "right")["ee"])[2];
    assert!((ee_z - 0.45).abs() < 0.015, "measured EE z {ee_z}");
    // The unselected left arm holds exactly.
    let q0 = q6(&arm(&r.ticks[0], "left")["q"]);
    assert!(r.ticks.iter().all(|v| q6(&arm(v, "left")["q"]) == q0));
    // "hit workspace limit": on the first contact, then once per 50 ticks of sustained contact.
    let hits: Vec<f64> = r
        .messages
        .iter()
        .filter(|(_, m)| m == "RIGHT arm hit workspace limit")
        .map(|(t, _)| *t)
        .collect();
    let contact_s = 6.3 - t_wall;
    assert!(hits.len() >= 2, "{:?}", r.messages);
    assert!(
        hits.len() as f64 <= contact_s / 1.0 + 1.5,
        "{hits:?} over {contact_s} s"
    );
    assert!(
        (hits[0] - t_wall).abs() < 0.021,
        "first {hits:?} wall at {t_wall}"
    );
    for w in hits.windows(2) {
        assert!(
            w[1] - w[0] >= 1.0 - 1e-9,
            "messages closer than 50 ticks: {hits:?}"
        );
    }
    assert!(
        !r.messages.iter().any(|(_, m)| m.contains("LEFT")),
        "{:?}",
        r.messages
    );
}

#[test]
fn fallback_on_one_arm_while_the_other_keeps_moving() {
    // Roll the right arm alone until its wrist_rotate joint reaches the buffered limit, then select
    // both and keep rolling while pushing forward: the right arm fails and falls back on its own while
    // the left one (far from any limit) keeps solving and moving.
    let r = run_script(
        &Script::new()
            .tap(0.0, "dpad_up", 0.1)
            .tap(0.2, "dpad_up", 0.1)
            .tap(0.4, "dpad_up", 0.1)
            .tap(0.6, "dpad_up", 0.1)
            .tap(0.8, "dpad_up", 0.1)
            .tap(1.0, "r1", 0.1)
            .axis(1.2, "right_x", 1.0)
            .press(7.5, "l1")
            .press(7.52, "r1")
            .release(7.6, "l1")
            .release(7.6, "r1")
            .axis(7.7, "left_y", 1.0)
            .axis(10.7, "left_y", 0.0)
            .axis(10.7, "right_x", 0.0)
            .end(11.0),
        &[],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let push = at(&r, 7.7);
    assert_eq!(r.ticks[push]["selected"], "both");
    // A tick where the right arm is in fallback, the left one solves and moves forward, and the left
    // arm's failure counter is untouched (one counter per arm).
    let witness = (push + 1..r.ticks.len()).find(|&k| {
        let (now, before) = (&r.ticks[k], &r.ticks[k - 1]);
        arm(now, "right")["ik"] == "fallback"
            && arm(now, "left")["ik"] == "ok"
            && arm(now, "left")["fails"] == 0
            && vec3(&arm(now, "left")["target"])[0] > vec3(&arm(before, "left")["target"])[0] + 1e-4
    });
    let k = witness.unwrap_or_else(|| {
        let summary: Vec<String> = r.ticks[push..]
            .iter()
            .step_by(10)
            .map(|v| {
                format!(
                    "{:.2} L {} {:?} R {} {:?}",
                    t_of(v),
                    arm(v, "left")["ik"],
                    vec3(&arm(v, "left")["target"]),
                    arm(v, "right")["ik"],
                    vec3(&arm(v, "right")["target"])
                )
            })
            .collect();
        panic!(
            "no tick with right in fallback while left moves:\n{}",
            summary.join("\n")
        )
    });
    assert!(arm(&r.ticks[k], "right")["fails"].as_u64().unwrap() >= 5);
    assert!(r
        .messages
        .iter()
        .any(|(_, m)| m == "IK fallback: right arm moving back toward reachable zone"));
    // While the right arm fails it holds its last good joints: commanded joints never leave the limits
    // and the measured EE stays close to the commanded one.
    let model = untether::kinematics::ArmModel::vx300s();
    for v in &r.ticks[push..] {
        for side in ["left", "right"] {
            let q = q6(&arm(v, side)["q"]);
            let qv = nalgebra::Vector6::from_column_slice(&q);
            assert!(
                model.limits.within_buffered(&qv),
                "{side} commanded {q:?} at t = {}",
                t_of(v)
            );
            let t = model.fk(&qv);
            let e = vec3(&arm(v, side)["ee"]);
            let gap = ((e[0] - t[(0, 3)]).powi(2)
                + (e[1] - t[(1, 3)]).powi(2)
                + (e[2] - t[(2, 3)]).powi(2))
            .sqrt();
            assert!(
                gap < 0.02,
                "{side} measured EE {gap} m from the commanded one at t = {}",
                t_of(v)
            );
        }
    }
}

#[test]
fn releasing_the_deadman_zeroes_the_base_on_the_same_tick() {
    let r = run_script(
        &Script::new()
            .press(0.5, "l2")
            .axis(0.5, "right_y", 1.0)
            .axis(0.5, "right_x", 0.6)
            .release(2.5, "l2")
            .end(3.5),
        &[],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let rel = at(&r, 2.5);
    let before = &r.ticks[rel - 1]["base"];
    let after = &r.ticks[rel]["base"];
    assert_eq!(before["deadman"], true);
    assert!(f(&before["v"]) > 0.05, "{before}");
    assert!(f(&before["w"]).abs() > 0.01, "{before}");
    assert_eq!(after["deadman"], false);
    assert_eq!((f(&after["v"]), f(&after["w"])), (0.0, 0.0), "{after}");
    assert!(r.ticks[rel..]
        .iter()
        .all(|v| f(&v["base"]["v"]) == 0.0 && f(&v["base"]["w"]) == 0.0));
    // The acceleration limit held on the way up: 0.15 m/s² → at most 0.003 m/s per tick.
    for w in r.ticks[..rel].windows(2) {
        let dv = f(&w[1]["base"]["v"]) - f(&w[0]["base"]["v"]);
        assert!(dv <= 0.15 * 0.02 + 1e-9, "{dv}");
    }
    // Under the deadman the right stick drives the base, not the arms; released while still
    // deflected, it drives nothing until it is let go (A6: the arms never start on the release).
    let z0 = vec3(&arm(&r.ticks[0], "right")["target"]);
    assert!(r
        .ticks
        .iter()
        .all(|v| vec3(&arm(v, "right")["target"]) == z0));
    // The simulated base really moved and then decelerates by itself.
    let vm = |k: usize| f(&r.ticks[k]["base"]["v_meas"]);
    assert!(vm(rel - 1) > 0.05);
    assert!(vm(r.ticks.len() - 1) < 1e-9);
}

/// Everything moving (both arms forward, base under the deadman), then the input goes away at 2.0 s.
fn moving_then(event: &str) -> Run {
    run_script(
        &Script::new()
            .axis(0.2, "left_y", 1.0)
            .press(0.2, "l2")
            .axis(0.2, "right_y", 1.0)
            .event(2.0, event)
            .end(3.5),
        &[],
    )
}

fn assert_all_hold_from(r: &Run, from: usize) {
    let q = |v: &Value, s| (q6(&arm(v, s)["q"]), vec3(&arm(v, s)["target"]));
    let (l0, r0) = (q(&r.ticks[from], "left"), q(&r.ticks[from], "right"));
    for v in &r.ticks[from..] {
        assert_eq!(q(v, "left"), l0, "left arm moved at {}", t_of(v));
        assert_eq!(q(v, "right"), r0, "right arm moved at {}", t_of(v));
        assert_eq!(f(&v["base"]["v"]), 0.0);
        assert_eq!(f(&v["base"]["w"]), 0.0);
        assert_eq!(v["input_stale"], true);
    }
}

#[test]
fn a_lost_pad_stops_everything_at_once() {
    let r = moving_then("disconnect");
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let lost = at(&r, 2.0);
    let before = &r.ticks[lost - 1];
    assert!(f(&before["base"]["v"]) > 0.0);
    assert_ne!(
        arm(before, "left")["q"],
        arm(&r.ticks[lost - 2], "left")["q"],
        "arms were moving"
    );
    // Well inside the 150 ms window: the lost device reports no stamp, so the hold is immediate.
    assert_all_hold_from(&r, lost);
    assert!(r
        .messages
        .iter()
        .any(|(t, m)| m.starts_with("Input lost or stale") && (*t - 2.0).abs() < 0.03));
}

#[test]
fn a_stalled_link_holds_everything_within_the_staleness_window() {
    let r = moving_then("stall");
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    // Stamps stop at 2.0 s: still moving at 2.1 s (100 ms old), holding by 2.16 s (> 150 ms).
    let k = at(&r, 2.1);
    assert_ne!(
        arm(&r.ticks[k], "left")["q"],
        arm(&r.ticks[k - 1], "left")["q"]
    );
    assert!(f(&r.ticks[k]["base"]["v"]) > 0.0);
    let stop = r
        .ticks
        .iter()
        .position(|v| v["input_stale"] == true)
        .unwrap();
    let t_stop = t_of(&r.ticks[stop]);
    assert!(
        t_stop > 2.14 && t_stop <= 2.15 + 0.02 + 1e-9,
        "stale from {t_stop}"
    );
    assert_all_hold_from(&r, stop);
}

/// The failure the safety review (A1) describes, made visible: the left arm is blocked (as against an
/// obstacle) while the stick keeps pushing both arms forward. The simulated left arm stays where it was
/// stopped, tick after tick, while the right one goes on moving. (What the core does with its command
/// meanwhile is the core's business; this asserts the simulator.)
#[test]
fn a_blocked_arm_stays_put_in_the_trace_while_the_stick_pushes() {
    let r = run_script(
        &Script::new()
            .axis(0.2, "left_y", 1.0)
            .sim(1.0, "block", Some("left"))
            .end(2.5),
        &[],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let meas = |k: usize, side| q6(&arm(&r.ticks[k], side)["q_meas"]);
    let blocked = at(&r, 1.0);
    assert_ne!(
        meas(blocked, "left"),
        meas(blocked - 5, "left"),
        "moving before"
    );
    for k in blocked..r.ticks.len() {
        assert_eq!(
            meas(k, "left"),
            meas(blocked, "left"),
            "blocked left arm moved at {}",
            t_of(&r.ticks[k])
        );
    }
    // The right arm was not blocked: it keeps following the stick.
    let k = at(&r, 2.0);
    assert_ne!(meas(k, "right"), meas(k - 1, "right"));
    let ee = |k: usize, side| vec3(&arm(&r.ticks[k], side)["ee"])[0];
    assert!(ee(k, "right") > ee(blocked, "right") + 0.02);
}

/// Torque off drops the left arm's shoulder and elbow onto their rest while joint_states keep coming;
/// stopping joint_states makes the robot stale (the core holds and says so) until they resume.
#[test]
fn script_faults_drop_an_arm_and_stop_the_joint_states() {
    let r = run_script(
        &Script::new()
            .sim(0.3, "torque_off", Some("left"))
            .sim(2.0, "state_stop", None)
            .sim(2.5, "state_resume", None)
            .end(3.0),
        &[],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let meas = |k: usize, side| q6(&arm(&r.ticks[k], side)["q_meas"]);
    // Sim defaults: limp shoulder and elbow rest at (−1.70, 1.50).
    let off = at(&r, 0.3);
    let fallen = (off..r.ticks.len())
        .find(|&k| {
            let q = meas(k, "left");
            (q[1] + 1.70).abs() < 0.01 && (q[2] - 1.50).abs() < 0.01
        })
        .expect("the limp arm reaches its rest");
    assert!(t_of(&r.ticks[fallen]) - 0.3 <= 1.0 + 1e-9);
    // joint_states keep arriving while it falls: a new reading every tick.
    for k in off + 2..fallen {
        assert_ne!(
            meas(k, "left"),
            meas(k - 1, "left"),
            "at {}",
            t_of(&r.ticks[k])
        );
    }
    let (r0, r1) = (meas(off, "right"), meas(fallen, "right"));
    assert!(
        (0..6).all(|i| (r0[i] - r1[i]).abs() < 1e-3),
        "the right arm holds: {r0:?} {r1:?}"
    );
    // joint_states stop at 2.0: the readings freeze and the core reports a stale robot at once.
    let stop = at(&r, 2.0);
    for k in stop..at(&r, 2.5) {
        assert_eq!(meas(k, "left"), meas(stop, "left"));
    }
    let said = |what: &str, from: f64| {
        r.messages
            .iter()
            .any(|(t, m)| m.starts_with(what) && *t >= from && *t <= from + 0.041)
    };
    assert!(said("Robot state stale", 2.0), "{:?}", r.messages);
    assert!(said("Robot state back", 2.5), "{:?}", r.messages);
}

#[test]
fn the_same_script_gives_the_same_trace() {
    let dir = tempfile::tempdir().unwrap();
    let script = Script::new()
        .axis(0.1, "left_y", 0.8)
        .axis(0.5, "left_x", -0.6)
        .tap(0.7, "triangle", 0.3)
        .press(1.2, "l2")
        .axis(1.2, "right_x", 0.7)
        .release(2.0, "l2")
        .press(2.2, "r2")
        .axis(2.2, "left_y", 1.0)
        .end(3.0)
        .write(&dir.path().join("s.jsonl"));
    let a = run_file(&script, &dir.path().join("a.jsonl"), &[]);
    let b = run_file(&script, &dir.path().join("b.jsonl"), &[]);
    assert_eq!(a.code, Some(0), "{}", a.stderr);
    assert!(a.ticks.len() == 151 && !a.raw.is_empty());
    assert!(a.raw == b.raw, "traces differ");
}

#[test]
fn a_bad_script_line_is_a_clear_error_before_anything_moves() {
    let dir = tempfile::tempdir().unwrap();
    let script = Script::new()
        .press(0.1, "r1")
        .press(0.2, "r9")
        .write(&dir.path().join("bad.jsonl"));
    let trace = dir.path().join("t.jsonl");
    let r = run_file(&script, &trace, &[]);
    assert_eq!(r.code, Some(2));
    assert!(
        r.stderr.contains("bad.jsonl:2: unknown button \"r9\"") && r.stderr.contains("cross"),
        "{}",
        r.stderr
    );
    assert!(!trace.exists(), "the session must not start");
    let missing = run_file(&dir.path().join("nope.jsonl"), &trace, &[]);
    assert_eq!(missing.code, Some(2));
    assert!(missing.stderr.contains("cannot read script") && missing.stderr.contains("nope.jsonl"));
}

#[test]
fn realtime_mode_runs_on_the_wall_clock() {
    let started = std::time::Instant::now();
    let r = run_script(
        &Script::new().axis(0.1, "left_y", 1.0).end(0.6),
        &["--realtime"],
    );
    let took = started.elapsed().as_secs_f64();
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(took >= 0.6, "a 0.6 s script took {took} s");
    assert!(r.stderr.contains("loop period median"), "{}", r.stderr);
    // Wall-clock ticks are not exactly on the grid, but there is one line per tick in order.
    for (n, v) in r.ticks.iter().enumerate() {
        assert_eq!(v["tick"].as_u64(), Some(n as u64));
    }
    assert!(r.ticks.len() >= 10, "{}", r.ticks.len());
}

#[test]
fn sigterm_stops_a_realtime_session_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let script = Script::new()
        .axis(0.1, "left_y", 1.0)
        .end(60.0)
        .write(&dir.path().join("long.jsonl"));
    let trace = dir.path().join("t.jsonl");
    let child = untether_cmd()
        .args(["teleop", "--headless", "--realtime", "--script"])
        .arg(&script)
        .arg("--trace")
        .arg(&trace)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the loop is running (the trace has lines), then ask it to stop.
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&trace).map_or(0, |m| m.len()) == 0 {
        assert!(t0.elapsed().as_secs() < 30, "the session never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let rc = unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    assert_eq!(rc, 0);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("stopped"), "{stderr}");
    // The trace was flushed: every line is complete JSON and the ticks are contiguous.
    let raw = std::fs::read_to_string(&trace).unwrap();
    let ticks: Vec<Value> = raw
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v.get("tick").is_some())
        .collect();
    assert!(!ticks.is_empty());
    for (n, v) in ticks.iter().enumerate() {
        assert_eq!(v["tick"].as_u64(), Some(n as u64));
    }
}

/// The builder writes exactly the lines the tests used to write by hand.
#[test]
fn script_lines_are_the_hand_written_ones() {
    let s = Script::new()
        .tap(0.1, "circle", 0.05)
        .axis(0.3, "left_y", 0.6)
        .tap(1.1, "circle", 0.05)
        .axis(0.5, "left_x", -0.6)
        .event(2.0, "disconnect")
        .end(60.0);
    assert_eq!(
        s.lines(),
        [
            r#"{"t":0.1,"press":"circle"}"#,
            r#"{"t":0.15,"release":"circle"}"#,
            r#"{"t":0.3,"axis":"left_y","value":0.6}"#,
            r#"{"t":1.1,"press":"circle"}"#,
            r#"{"t":1.15,"release":"circle"}"#,
            r#"{"t":0.5,"axis":"left_x","value":-0.6}"#,
            r#"{"t":2.0,"disconnect":true}"#,
            r#"{"t":60.0,"end":true}"#,
        ]
    );
    let s = Script::new()
        .sim(1.0, "block", Some("left"))
        .sim(2.0, "state_stop", None);
    assert_eq!(
        s.lines(),
        [
            r#"{"t":1.0,"sim":"block","arm":"left"}"#,
            r#"{"t":2.0,"sim":"state_stop"}"#,
        ]
    );
}

/// A realtime take into a fresh dataset, signalled by `send` once 100 ticks were recorded; returns
/// the exit code, stderr, the dataset and the trace.
fn signalled_take(
    tag: &str,
    wrap: &[&str],
    send: impl Fn(&std::process::Child),
) -> (Option<i32>, String, tempfile::TempDir) {
    use std::os::unix::process::CommandExt;
    let dir = tempfile::tempdir().unwrap();
    let script = Script::new()
        .tap(0.1, "circle", 0.05)
        .axis(0.2, "left_y", 0.6)
        .end(120.0)
        .write(&dir.path().join("long.jsonl"));
    let trace = dir.path().join("t.jsonl");
    let dataset = dir.path().join("ds");
    let bin = env!("CARGO_BIN_EXE_untether");
    let mut cmd = match wrap.split_first() {
        Some((w, rest)) => {
            let mut c = std::process::Command::new(w);
            c.args(rest).arg(bin);
            c
        }
        None => std::process::Command::new(bin),
    };
    let child = cmd
        .args(["teleop", "--headless", "--realtime", "--task", tag])
        .arg("--script")
        .arg(&script)
        .arg("--trace")
        .arg(&trace)
        .arg("--dataset")
        .arg(&dataset)
        .process_group(0)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Two seconds of the take on the wall clock (100 recorded ticks), then the signals.
    crate::support::wait_until(
        "100 recorded ticks in the trace",
        std::time::Duration::from_secs(60),
        std::time::Duration::from_millis(20),
        || {
            let raw = std::fs::read_to_string(&trace).ok()?;
            let n = raw
                .lines()
                .filter_map(|l| serde_json::from_str::<Value>(l).ok())
                .filter(|v| v["recording"] == Value::Bool(true))
                .count();
            (n >= 100).then_some(())
        },
    );
    send(&child);
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        dir,
    )
}

/// The take is saved whole and loads in lerobot; the trace ends with the exit hold.
fn assert_saved_in_order(stderr: &str, dir: &Path) {
    let dataset = dir.join("ds");
    let info = untether::dataset::meta::Info::load(&dataset).unwrap();
    assert_eq!(info.total_episodes, 1, "{stderr}");
    // 100 ticks were recorded before the signal; a machine running several of these at once drops
    // frames (the recorder never holds up the loop), but a take of a few frames is no saved take.
    assert!(info.total_frames >= 20, "{} frames", info.total_frames);
    let raw = std::fs::read_to_string(dir.join("t.jsonl")).unwrap();
    let last = raw.lines().last().unwrap();
    assert!(
        last.contains("\"hold\""),
        "the trace does not end with the hold: {last}"
    );
    assert_no_warm_encoders_left(&dataset);
    crate::support::validate_with_lerobot(&dataset);
}

/// The next take's encoders, started ahead, were killed and their folder removed: no process holds
/// a file of the dataset once the session ended.
fn assert_no_warm_encoders_left(dataset: &Path) {
    assert!(
        !dataset.join(".untether/warm").exists(),
        "the warm encoders' folder outlived the session"
    );
    crate::support::wait_until(
        "no process to hold a file of the dataset",
        std::time::Duration::from_secs(30),
        std::time::Duration::from_millis(20),
        || {
            crate::support::open_files_under(dataset)
                .is_empty()
                .then_some(())
        },
    );
}

fn kill(pid: i32, sig: i32) {
    // SAFETY: kill(2) on our own child (or its group); no memory is involved.
    assert_eq!(unsafe { libc::kill(pid, sig) }, 0);
}

/// A dropped SSH session: SIGHUP (twice, as shell and terminal both send one) to untether's whole
/// process group while a take records. untether stops in order — exit 130, "stopped" — and the take
/// is saved: the ffmpeg encoders run in their own group, so the hang-up does not kill them, and the
/// dataset passes the real lerobot validator.
#[test]
fn sighup_to_the_process_group_saves_the_take_and_stops_in_order() {
    let (code, stderr, dir) = signalled_take("hang up", &[], |c| {
        for _ in 0..2 {
            kill(-(c.id() as i32), libc::SIGHUP);
        }
    });
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("stopped"), "{stderr}");
    assert_saved_in_order(&stderr, dir.path());
}

/// RELIABILITY D2: the terminal's Ctrl-C is SIGINT to the whole foreground group; it used to kill the
/// encoders with untether and lose the take.
#[test]
fn ctrl_c_to_the_process_group_saves_the_take() {
    let (code, stderr, dir) =
        signalled_take("ctrl c", &[], |c| kill(-(c.id() as i32), libc::SIGINT));
    assert_eq!(code, Some(130), "{stderr}");
    assert_saved_in_order(&stderr, dir.path());
}

/// RELIABILITY D3: a second SIGTERM during the orderly stop used to exit at once (no hold, no
/// summary, the take lost); now it changes nothing.
#[test]
fn a_second_sigterm_does_not_skip_the_hold_or_the_take() {
    let (code, stderr, dir) = signalled_take("term twice", &[], |c| {
        kill(c.id() as i32, libc::SIGTERM);
        kill(c.id() as i32, libc::SIGTERM);
    });
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("headless session ended"), "{stderr}");
    assert_saved_in_order(&stderr, dir.path());
}

/// `timeout` signals the child and then its group (two signals): the take is still saved in order.
#[test]
fn timeout_ends_a_take_in_order() {
    // timeout starts the clock itself: 4 s covers the start and the 100 ticks the helper waits for.
    let (code, stderr, dir) = signalled_take("timeout", &["timeout", "6"], |_| {});
    assert_eq!(
        code,
        Some(124),
        "timeout's own code for a timed-out command: {stderr}"
    );
    assert_saved_in_order(&stderr, dir.path());
}

/// Three signals force the exit (130) once the hold was sent, leaving a dataset that loads.
#[test]
fn a_third_signal_forces_the_exit_and_the_dataset_still_loads() {
    let (code, stderr, dir) = signalled_take("three", &[], |c| {
        for _ in 0..3 {
            kill(c.id() as i32, libc::SIGTERM);
        }
    });
    assert_eq!(code, Some(130), "{stderr}");
    // The take being saved may be cut short by the forced exit; the next session repairs what was
    // left (a kill -9 case) and records on.
    let dataset = dir.path().join("ds");
    let script = Script::new()
        .tap(0.1, "circle", 0.05)
        .tap(0.6, "circle", 0.05)
        .end(1.0)
        .write(&dir.path().join("short.jsonl"));
    crate::support::record_headless(&script, &dataset, "after");
    let info = untether::dataset::meta::Info::load(&dataset).unwrap();
    assert!(info.total_episodes >= 1);
    assert_no_warm_encoders_left(&dataset);
    crate::support::validate_with_lerobot(&dataset);
}

/// UX S1: after Sleep, a forward push left the arm in IK fallback forever (the sleep pose is outside
/// the box). Now the arm is asleep: the sticks do nothing, one message says Home first, and after Home
/// the same push moves the arm with no fallback.
#[test]
fn a_sleeping_arm_ignores_the_sticks_until_home_and_says_so_once() {
    let r = run_script(
        &Script::new()
            .raw(r#"{"t":0.0,"action":"sleep","arg":"both"}"#)
            .axis(6.0, "left_y", 1.0)
            .axis(6.6, "left_y", 0.0)
            .axis(6.8, "left_y", 1.0)
            .axis(7.0, "left_y", 0.0)
            .raw(r#"{"t":7.5,"action":"home","arg":"both"}"#)
            .axis(13.0, "left_y", 0.5)
            .axis(13.5, "left_y", 0.0)
            .end(14.0),
        &[],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let asleep_from = r
        .ticks
        .iter()
        .position(|t| arm(t, "left")["asleep"] == true)
        .expect("the arm never reached the sleep pose");
    assert!(t_of(&r.ticks[asleep_from]) < 6.0);
    let (a, b) = (asleep_from, at(&r, 7.4));
    for t in &r.ticks[a..b] {
        for side in ["left", "right"] {
            assert_eq!(arm(t, side)["asleep"], true, "{side} at {}", t_of(t));
            assert_eq!(arm(t, side)["fallback"], false, "{side} at {}", t_of(t));
        }
        assert_eq!(q6(&arm(t, "left")["q"]), q6(&arm(&r.ticks[a], "left")["q"]));
    }
    let said: Vec<&(f64, String)> = r
        .messages
        .iter()
        .filter(|m| m.1.contains("asleep: Home it first"))
        .collect();
    // Two pushes of the left stick (both arms are selected): once per arm per push.
    assert_eq!(said.len(), 4, "{said:?}");
    // After Home the push moves the arm, no fallback.
    let (c, d) = (at(&r, 12.9), at(&r, 13.6));
    assert!(r.ticks[c..d]
        .iter()
        .all(|t| arm(t, "left").get("asleep").is_none()));
    assert!(r.ticks[c..d]
        .iter()
        .all(|t| arm(t, "left")["fallback"] == false));
    let x0 = vec3(&arm(&r.ticks[c], "left")["target"])[0];
    let x1 = vec3(&arm(&r.ticks[d], "left")["target"])[0];
    assert!(
        x1 > x0 + 0.01,
        "the arm did not move forward after Home: {x0} -> {x1}"
    );
}

#[test]
fn a_trace_that_is_one_of_the_inputs_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let script = Script::new()
        .press(0.1, "r1")
        .end(0.5)
        .write(&dir.path().join("s.jsonl"));
    let original = std::fs::read(&script).unwrap();
    std::os::unix::fs::symlink(&script, dir.path().join("link.jsonl")).unwrap();
    std::fs::hard_link(&script, dir.path().join("hard.jsonl")).unwrap();
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    let config = dir.path().join("teleop.toml");
    std::fs::write(&config, untether::teleop::config::DEFAULT_TELEOP_TOML).unwrap();
    let config_before = std::fs::read(&config).unwrap();
    let run = |trace: &Path, extra: &[&std::ffi::OsStr]| {
        untether_cmd()
            .current_dir(dir.path())
            .args(["teleop", "--headless", "--script"])
            .arg(&script)
            .arg("--trace")
            .arg(trace)
            .args(extra)
            .output()
            .unwrap()
    };
    for trace in [
        script.clone(),
        Path::new("s.jsonl").to_path_buf(),
        dir.path().join("sub/../s.jsonl"),
        dir.path().join("link.jsonl"),
        dir.path().join("hard.jsonl"),
    ] {
        let out = run(&trace, &[]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && out.status.code() != Some(101),
            "--trace {}: {:?} {stderr}",
            trace.display(),
            out.status
        );
        assert!(
            stderr.contains("--trace")
                && stderr.contains("--script")
                && stderr.contains(&*trace.to_string_lossy()),
            "{stderr}"
        );
        assert_eq!(
            std::fs::read(&script).unwrap(),
            original,
            "--trace {}",
            trace.display()
        );
    }
    let out = run(&config, &["--config".as_ref(), config.as_os_str()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("--config"),
        "{stderr}"
    );
    assert_eq!(std::fs::read(&config).unwrap(), config_before);
    // Another path still works.
    let ok = run(&dir.path().join("t.jsonl"), &[]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
}

#[test]
fn a_script_longer_than_the_maximum_session_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("t.jsonl");
    // The review's huge_t.jsonl: it ran without end on the simulated clock.
    let huge = Script::new()
        .raw("{\"t\":1e308,\"press\":\"r1\"}")
        .write(&dir.path().join("huge.jsonl"));
    let r = run_file(&huge, &trace, &[]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains(
            "huge.jsonl:1: \"t\" = 1e308 s is past the maximum session length of 86400 s"
        ),
        "{}",
        r.stderr
    );
    assert!(!trace.exists(), "the session must not start");
    let short = Script::new()
        .press(0.1, "r1")
        .end(2.0)
        .write(&dir.path().join("short.jsonl"));
    let r = run_file(&short, &trace, &["--max-session-s", "1.5"]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains("short.jsonl:2:") && r.stderr.contains("1.5 s"),
        "{}",
        r.stderr
    );
    let r = run_file(&short, &trace, &["--max-session-s", "2"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let r = run_file(&short, &trace, &["--max-session-s", "0"]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("--max-session-s"), "{}", r.stderr);
}

#[test]
fn without_a_dataset_the_record_button_never_blocks_home_or_sleep() {
    // The review's circle_no_dataset.jsonl, plus the record toggle and Home / Sleep on one tick.
    let r = run_script(
        &Script::new()
            .press(1.0, "circle")
            .release(1.2, "circle")
            .raw("{\"t\":1.5,\"action\":\"home\",\"arg\":\"both\"}")
            .press(6.0, "circle")
            .raw("{\"t\":6.0,\"action\":\"home\",\"arg\":\"both\"}")
            .release(6.2, "circle")
            .raw("{\"t\":6.5,\"action\":\"toggle_recording\"}")
            .raw("{\"t\":6.5,\"action\":\"sleep\",\"arg\":\"left\"}")
            .end(7.0),
        &[],
    );
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert!(
        r.ticks.iter().all(|t| t["recording"] == false),
        "a tick says recording:true"
    );
    let texts: Vec<&str> = r.messages.iter().map(|(_, m)| m.as_str()).collect();
    assert!(texts.iter().all(|m| !m.contains("refused")), "{texts:?}");
    assert_eq!(
        texts
            .iter()
            .filter(|m| m.contains("no dataset configured"))
            .count(),
        1,
        "{texts:?}"
    );
    assert!(
        texts
            .iter()
            .filter(|m| m.contains("moving to home"))
            .count()
            >= 4,
        "{texts:?}"
    );
    assert!(
        texts.iter().any(|m| m.contains("moving to sleep")),
        "{texts:?}"
    );
}

#[test]
fn a_pipe_or_device_as_the_script_is_refused_at_once_not_waited_on() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("script.fifo");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    for script in [fifo.as_path(), Path::new("/dev/zero"), dir.path()] {
        // Under `timeout`: a build that waits on the pipe fails the test instead of hanging it.
        let out = std::process::Command::new("timeout")
            .arg("60")
            .arg(env!("CARGO_BIN_EXE_untether"))
            .args(["teleop", "--headless", "--script"])
            .arg(script)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{}", script.display());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("not a regular file"), "{err}");
    }
}
