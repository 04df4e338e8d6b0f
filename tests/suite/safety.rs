//! The safety review's scenarios (../shared/reviews/SAFETY-2026-12.md), end to end through the real
//! binary on the simulator that fails like the robot (blocked and limp arms, stale joint states, grasped
//! objects), asserting on the trace; and the soak: random scripts with random faults through the real
//! loop, every tick checked (`support::soak`).

use super::headless::{arm, at, f, q6, run_script, t_of, vec3, Run};
use crate::support::soak::{random_script, random_tracker_script, run_soak, run_soak_in};
use crate::support::Script;
use serde_json::Value;
use untether::kinematics::ArmModel;
use untether::teleop::TeleopConfig;

fn sim(t: f64, fault: &str, side: &str) -> String {
    format!("{{\"t\":{t},\"sim\":\"{fault}\",\"arm\":\"{side}\"}}")
}
fn action(t: f64, name: &str) -> String {
    format!("{{\"t\":{t},\"action\":\"{name}\"}}")
}

fn ok(r: &Run) {
    assert_eq!(r.code, Some(0), "{}", r.stderr);
}

/// Largest per-joint change of `key` ("q" commanded or "q_meas" measured) between consecutive ticks in
/// [from, to).
fn largest_step(r: &Run, side: &str, key: &str, from: usize, to: usize) -> f64 {
    (from.max(1)..to)
        .flat_map(|k| {
            let a = q6(&arm(&r.ticks[k], side)[key]);
            let b = q6(&arm(&r.ticks[k - 1], side)[key]);
            (0..6).map(move |j| (a[j] - b[j]).abs())
        })
        .fold(0.0, f64::max)
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn said(r: &Run, text: &str) -> Option<f64> {
    r.messages
        .iter()
        .find(|(_, m)| m.contains(text))
        .map(|(t, _)| *t)
}

#[test]
fn a_blocked_arm_holds_says_so_and_does_not_snap_when_freed() {
    // A1: the left arm is blocked (a box, a hand) while the stick pushes it forward for 3 s.
    let r = run_script(
        &Script::new()
            .raw(&sim(0.5, "block", "left"))
            .axis(0.6, "left_y", 1.0)
            .axis(3.6, "left_y", 0.0)
            .raw(&sim(4.0, "unblock", "left"))
            .end(6.0),
        &[],
    );
    ok(&r);
    let cfg = TeleopConfig::default();
    let (push, free) = (at(&r, 0.6), at(&r, 4.0));
    // The command never runs ahead of the blocked arm by more than max_lead.
    for v in &r.ticks[push..free] {
        let lead = f(&arm(v, "left")["lead"]);
        assert!(
            lead <= cfg.safety.max_lead_rad + 1e-6,
            "lead {lead} at t = {}",
            t_of(v)
        );
    }
    // It says so within 0.5 s, and the trace shows it blocked.
    let t = said(&r, "LEFT arm blocked: holding").expect("no blocked message");
    assert!(t - 0.6 <= 0.5, "blocked message at {t}");
    assert!(r.ticks[push..free]
        .iter()
        .any(|v| arm(v, "left")["blocked"] == true));
    // The right arm (not blocked, also selected) went forward meanwhile.
    let right0 = vec3(&arm(&r.ticks[push], "right")["ee"]);
    let right1 = vec3(&arm(&r.ticks[free], "right")["ee"]);
    assert!(
        right1[0] - right0[0] > 0.1,
        "right arm did not move: {right0:?} → {right1:?}"
    );
    // Freed: the measured arm barely moves (no snap toward a wound-up target).
    let ee_at_free = vec3(&arm(&r.ticks[free], "left")["ee"]);
    let ee_end = vec3(&arm(r.ticks.last().unwrap(), "left")["ee"]);
    assert!(
        dist(ee_at_free, ee_end) < 0.03,
        "snapped {:.3} m",
        dist(ee_at_free, ee_end)
    );
    let step = largest_step(&r, "left", "q_meas", free, r.ticks.len());
    assert!(
        step < 0.03,
        "left joints jumped {step} rad in one tick after release"
    );
}

#[test]
fn torque_off_then_on_holds_where_the_arm_fell_and_never_drives_it_back() {
    // A1/A2: the left arm goes limp (overload) and falls; torque comes back 2 s later.
    let r = run_script(
        &Script::new()
            .raw(&sim(0.5, "torque_off", "left"))
            .raw(&sim(2.5, "torque_on", "left"))
            .axis(3.5, "left_y", 0.5)
            .axis(3.8, "left_y", 0.0)
            .end(5.0),
        &[],
    );
    ok(&r);
    let (off, on) = (at(&r, 0.5), at(&r, 2.5));
    let home = q6(&arm(&r.ticks[0], "left")["q_meas"]);
    let fallen = q6(&arm(&r.ticks[on], "left")["q_meas"]);
    // It really fell (shoulder/elbow under gravity), within about a second.
    let fell = (0..6)
        .map(|j| (fallen[j] - home[j]).abs())
        .fold(0.0, f64::max);
    assert!(fell > 0.3, "the arm did not fall: {fallen:?}");
    // The command follows the measurement down (re-seeded), never waits at the old pose.
    let cmd_at_on = q6(&arm(&r.ticks[on], "left")["q"]);
    let lead_at_on = (0..6)
        .map(|j| (cmd_at_on[j] - fallen[j]).abs())
        .fold(0.0, f64::max);
    assert!(
        lead_at_on < 0.1,
        "command {cmd_at_on:?} vs fallen {fallen:?}"
    );
    // Torque back: no jump back toward the pre-fall pose.
    let after = q6(&arm(&r.ticks[at(&r, 3.4)], "left")["q_meas"]);
    let moved = (0..6)
        .map(|j| (after[j] - fallen[j]).abs())
        .fold(0.0, f64::max);
    assert!(
        moved < 0.1,
        "torque on moved the arm {moved} rad: {after:?}"
    );
    let step = largest_command_step(&r, "left", off, r.ticks.len());
    assert!(step <= std::f64::consts::PI * 0.02 + 1e-9, "{step}");
    // And the operator was told; the stick drives it again afterwards.
    assert!(
        r.messages
            .iter()
            .any(|(t, m)| *t >= 0.5 && m.contains("LEFT")),
        "{:?}",
        r.messages
    );
    let q_end = q6(&arm(r.ticks.last().unwrap(), "left")["q"]);
    assert!(
        (0..6).any(|j| (q_end[j] - after[j]).abs() > 0.01),
        "stick did not drive the re-seeded arm"
    );
}

/// Drive the given arm toward the other with `axis` = `value` for 8 s (the other arm blocked or not).
fn toward(select: &str, axis: &str, value: f64, extra: &[String]) -> Run {
    let mut s = Script::new();
    if !select.is_empty() {
        s = s.tap(0.1, select, 0.1);
    }
    for l in extra {
        s = s.raw(l);
    }
    s = s.axis(0.4, axis, value).axis(8.4, axis, 0.0).end(9.0);
    // On the real Mobile ALOHA's spacing (0.50 m): there the workspace boxes overlap most.
    run_script(&s, &["--config", ALOHA])
}

/// The shipped config for the real robot (the default config, with its 0.50 m arm spacing).
const ALOHA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/docs/robots/mobile-aloha.teleop.toml"
);

/// Largest per-joint commanded step between ticks in [from, to), each measured from the previous
/// command or from where the arm is, whichever is nearer (a re-seed jumps the command to the measured
/// pose: that moves nothing).
fn largest_command_step(r: &Run, side: &str, from: usize, to: usize) -> f64 {
    (from.max(1)..to)
        .flat_map(|k| {
            let a = q6(&arm(&r.ticks[k], side)["q"]);
            let b = q6(&arm(&r.ticks[k - 1], side)["q"]);
            let m = q6(&arm(&r.ticks[k], side)["q_meas"]);
            (0..6).map(move |j| (a[j] - b[j]).abs().min((a[j] - m[j]).abs()))
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_arms_never_touch_from_any_direction_or_in_both_arms_mode() {
    // A3. Right arm sideways toward the left one; left toward the right; yaw (R2 + left x) swings the
    // gripper across; both arms selected with the left one blocked, both pushed toward it.
    let cases: Vec<(&str, Run)> = vec![
        ("right → left", toward("r1", "left_x", 1.0, &[])),
        ("left → right", toward("l1", "left_x", -1.0, &[])),
        (
            "right diagonally forward-left",
            toward(
                "r1",
                "left_x",
                1.0,
                &["{\"t\":0.4,\"axis\":\"left_y\",\"value\":0.6}".into()],
            ),
        ),
        (
            "both, left blocked",
            toward("", "left_x", 1.0, &[sim(0.2, "block", "left")]),
        ),
        (
            "both, right blocked",
            toward("", "left_x", -1.0, &[sim(0.2, "block", "right")]),
        ),
    ];
    let cfg = TeleopConfig::load(std::path::Path::new(ALOHA)).unwrap();
    for (name, r) in &cases {
        ok(r);
        let mut closest = f64::INFINITY;
        for v in &r.ticks {
            assert_eq!(
                v["contact"],
                serde_json::json!([]),
                "{name}: contact at t = {}",
                t_of(v)
            );
            closest = closest.min(f(&v["arm_distance"]));
        }
        assert!(
            closest >= cfg.collision.min_clearance - 1e-6,
            "{name}: arms came within {closest} m"
        );
        // Straight at each other they do come close (the guard, not the box, stopped them), and the
        // operator was told. (Diagonally the workspace wall stops the arm first.)
        if !name.contains("diagonally") {
            assert!(
                closest < cfg.collision.min_clearance + 0.03,
                "{name}: closest {closest}"
            );
            assert!(said(r, "too close").is_some(), "{name}: {:?}", r.messages);
        }
    }
}

#[test]
fn letting_go_of_the_deadman_with_the_stick_deflected_moves_no_arm() {
    // A6: drive the base backwards (right stick down), release L2 first, the stick still down.
    let r = run_script(
        &Script::new()
            .press(0.5, "l2")
            .axis(0.6, "right_y", -1.0)
            .axis(0.6, "right_x", 0.5)
            .release(1.5, "l2")
            .axis(2.5, "right_y", 0.0)
            .axis(2.5, "right_x", 0.0)
            .axis(2.8, "right_y", 0.5)
            .end(3.5),
        &[],
    );
    ok(&r);
    let rel = at(&r, 1.5);
    assert_eq!(f(&r.ticks[rel]["base"]["v"]), 0.0);
    for side in ["left", "right"] {
        let q0 = q6(&arm(&r.ticks[rel - 1], side)["q"]);
        for v in &r.ticks[rel..at(&r, 2.5)] {
            assert_eq!(
                q6(&arm(v, side)["q"]),
                q0,
                "{side} moved at t = {}",
                t_of(v)
            );
        }
    }
    // Once the stick came back to centre it drives the arms again.
    let z0 = vec3(&arm(&r.ticks[at(&r, 2.8)], "left")["target"])[2];
    let z1 = vec3(&arm(r.ticks.last().unwrap(), "left")["target"])[2];
    assert!(z1 > z0 + 0.01, "{z0} → {z1}");
}

#[test]
fn pitch_and_yaw_through_the_wrist_singularity_keep_joint_speeds_bounded() {
    // A7: from the start pose, R2 + left stick up (pitch nose-down) with a little yaw.
    let r = run_script(
        &Script::new()
            .press(0.2, "r2")
            .axis(0.3, "left_y", 1.0)
            .axis(0.3, "left_x", 0.45)
            .end(4.3),
        &[],
    );
    ok(&r);
    let cfg = TeleopConfig::default();
    let cap = cfg.max_joint_speed * cfg.dt();
    for side in ["left", "right"] {
        let step = largest_step(&r, side, "q", 1, r.ticks.len());
        assert!(
            step <= cap + 1e-9,
            "{side}: a joint moved {step} rad in one tick (cap {cap})"
        );
    }
    // No wrist flip within the first second (the review saw forearm_roll spin 2 rad).
    let q = q6(&arm(&r.ticks[at(&r, 1.3)], "left")["q"]);
    assert!(q[3].abs() < 0.5, "forearm_roll spun to {}", q[3]);
}

#[test]
fn stopping_a_sleep_move_then_nudging_neither_lurches_nor_sticks() {
    // A8/A9: sleep both, stop part-way (latched), resume, nudge the stick.
    let r = run_script(
        &Script::new()
            .raw("{\"t\":0.2,\"action\":\"sleep\",\"arg\":\"both\"}")
            .raw(&action(2.6, "stop"))
            .axis(2.8, "left_x", 0.5)
            .axis(3.0, "left_x", 0.0)
            .raw(&action(3.2, "resume"))
            .axis(3.4, "left_x", 0.2)
            .axis(3.8, "left_x", 0.0)
            .end(4.5),
        &[],
    );
    ok(&r);
    let stop = at(&r, 2.6);
    assert_eq!(r.ticks[stop]["stop"], true);
    // Latched: the stick does nothing while stopped, and the sleep move does not go on.
    for side in ["left", "right"] {
        let q0 = q6(&arm(&r.ticks[stop], side)["q"]);
        for v in &r.ticks[stop..at(&r, 3.2)] {
            assert_eq!(
                q6(&arm(v, side)["q"]),
                q0,
                "{side} moved while stopped at t = {}",
                t_of(v)
            );
        }
    }
    // After resume the nudge moves the arms a little (no lurch: small steps) and IK keeps solving.
    let (from, to) = (at(&r, 3.4), at(&r, 3.8));
    for side in ["left", "right"] {
        let step = largest_step(&r, side, "q", from, r.ticks.len());
        assert!(step < 0.03, "{side} lurched {step} rad in one tick");
        let oks = r.ticks[from..to]
            .iter()
            .filter(|v| arm(v, side)["ik"] == "ok")
            .count();
        assert!(
            oks > (to - from) / 2,
            "{side} stuck: {oks} ok ticks of {}",
            to - from
        );
    }
}

#[test]
fn quitting_while_grasping_keeps_the_grip() {
    // A5: close the left gripper on an object (stops the fingers at 20 % open), then the session ends.
    let r = run_script(
        &Script::new()
            .raw(&sim(0.1, "grasp", "left").replace('}', ",\"width\":0.2}"))
            .press(0.2, "cross")
            .release(1.5, "cross")
            .end(2.0),
        &[],
    );
    ok(&r);
    let model = ArmModel::vx300s();
    let last = r.ticks.last().unwrap();
    let commanded = f(&arm(last, "left")["gripper"]);
    let measured = f(&arm(last, "left")["gripper_meas"]);
    let object = model.gripper.closed + 0.2 * (model.gripper.open - model.gripper.closed);
    assert!(
        (commanded - model.gripper.closed).abs() < 1e-6,
        "{commanded}"
    );
    assert!(
        (measured - object).abs() < 0.02,
        "fingers at {measured}, object at {object}"
    );
    let hold: &Value = r.hold.as_ref().expect("no exit hold line");
    let held = f(&hold["hold"]["left"]["gripper"]);
    assert!(
        (held - commanded).abs() < 1e-9,
        "the exit hold let go: {held} (measured {measured})"
    );
}

#[test]
fn a_stale_robot_holds_and_resumes_from_where_it_is() {
    // A2: joint_states stop for a second while the stick pushes; the arms hold, then carry on.
    let r = run_script(
        &Script::new()
            .axis(0.2, "left_y", 0.5)
            .raw("{\"t\":1.0,\"sim\":\"state_stop\"}")
            .raw("{\"t\":2.0,\"sim\":\"state_resume\"}")
            .axis(3.0, "left_y", 0.0)
            .end(3.5),
        &[],
    );
    ok(&r);
    let frozen: Vec<&Value> = r.ticks[at(&r, 1.25)..at(&r, 2.0)].iter().collect();
    let q0 = q6(&arm(frozen[0], "left")["q"]);
    for v in &frozen {
        assert_eq!(
            q6(&arm(v, "left")["q"]),
            q0,
            "moved while stale at t = {}",
            t_of(v)
        );
        assert_eq!(f(&v["base"]["v"]), 0.0);
    }
    let step = largest_step(&r, "left", "q", at(&r, 2.0), r.ticks.len());
    assert!(
        step <= TeleopConfig::default().max_joint_speed * 0.02 + 1e-9,
        "{step}"
    );
}

#[test]
fn random_scripts_with_random_faults_never_break_a_safety_rule() {
    // 10⁵ ticks: 50 scripts of 40 s at 50 Hz, each with its own seed (a failure names it).
    let mut ticks = 0;
    for seed in 1..=50u64 {
        let r = run_soak(random_script(seed, 40.0));
        assert!(r.violations.is_empty(), "seed {seed}: {:#?}", r.violations);
        ticks += r.ticks;
    }
    assert!(ticks >= 100_000, "{ticks} ticks");
}

/// Issue 11: every safety rule of the soak also holds when trackers drive the arms — random clutches,
/// hands wandering faster than the ramp, and sensors going lost, frozen and flipped at random, in both
/// mappings, with the same simulated faults (blocked and limp arms, stale joint states).
#[test]
fn random_tracker_sessions_with_random_sensor_faults_never_break_a_safety_rule() {
    use untether::teleop::config::TrackerMapping;
    use untether::teleop::InputMode;
    let mut ticks = 0;
    let mut engaged = 0;
    for seed in 1..=32u64 {
        let mapping = if seed % 2 == 0 {
            TrackerMapping::Human
        } else {
            TrackerMapping::Reference
        };
        let r = run_soak_in(
            random_tracker_script(seed, 40.0),
            InputMode::Tracker(mapping),
            seed,
        );
        assert!(
            r.violations.is_empty(),
            "seed {seed} ({mapping:?}): {:#?}",
            r.violations
        );
        ticks += r.ticks;
        engaged += r.clutch_ticks;
    }
    assert!(ticks >= 60_000, "{ticks} ticks");
    assert!(
        engaged >= 3_000,
        "the arms followed the hands for only {engaged} ticks"
    );
}
