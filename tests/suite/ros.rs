//! Real-peer tests of the ROS 2 backend: a real rclpy node (`../shared/ros/fake_aloha.py`) plays the
//! robot, `joy_pub.py` plays the pad. Everything DDS runs inside a private network namespace: each
//! test re-executes this test binary through `netns-run.sh` (build outside, run inside), so a plain
//! `cargo test` runs them and DDS never touches the real network. Each test uses its own domain id.

use crate::support;

use crate::support::Script;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};
use untether::robot::ros2::{Ros2Robot, RosConfig};
use untether::robot::Robot;
use untether::teleop::Side;

const INSIDE: &str = "UNTETHER_ROS_NETNS_INSIDE";

fn kit() -> PathBuf {
    support::shared().join("ros")
}

fn python() -> &'static std::path::Path {
    support::ros_python()
}

/// The libtest name of test function `f` of this module: the module path without the crate
/// (`ros::f` when this file is a module of a bigger test binary, plain `f` when it is its own).
fn test_name(f: &str) -> String {
    match module_path!().split_once("::") {
        Some((_, module)) => format!("{module}::{f}"),
        None => f.to_string(),
    }
}

/// Outside the namespace: re-run test `name` inside a fresh one and assert it passed (returns
/// false: the caller stops). Inside: returns true and the caller runs the body.
fn inside_netns(name: &str) -> bool {
    inside_netns_with(name, &[])
}

fn inside_netns_with(name: &str, envs: &[(&str, &str)]) -> bool {
    if std::env::var_os(INSIDE).is_some() {
        return true;
    }
    let py = python();
    let status = Command::new(kit().join("netns-run.sh"))
        .arg(std::env::current_exe().unwrap())
        .args([
            "--exact",
            &test_name(name),
            "--nocapture",
            "--test-threads=1",
        ])
        .envs(envs.iter().copied())
        .env(INSIDE, "1")
        .env("UNTETHER_ROS_PY", py)
        .env_remove("UNTETHER_ROS_DOMAIN_ID")
        .status()
        .expect("run ../shared/ros/netns-run.sh");
    assert!(
        status.success(),
        "{name} failed inside the network namespace"
    );
    false
}

fn log_path(tag: &str, domain: u16) -> PathBuf {
    std::env::temp_dir().join(format!(
        "untether_{tag}_{}_{domain}.jsonl",
        std::process::id()
    ))
}

/// A Python ROS 2 peer this test runs (the kit's `fake_aloha.py`, or `tests/support/fault_driver.py`):
/// started once it printed its ready line, stopped with SIGTERM (its log then complete), killed if a
/// failed assertion leaves it running (it would hold the namespace open).
struct Peer {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    log: PathBuf,
}

/// The kit's fake Mobile ALOHA driver.
type Fake = Peer;
/// `tests/support/fault_driver.py`: an rclpy arm driver whose joint_states the test breaks on
/// command (NaN, silent, a moved pose, other names, best effort); it logs the commands it receives.
type Driver = Peer;

impl Peer {
    fn start(program: &std::path::Path, tag: &str, domain: u16, extra: &[&str]) -> Peer {
        let log = log_path(tag, domain);
        let _ = std::fs::remove_file(&log);
        let mut child = Command::new(python())
            .arg(program)
            .args(["--domain-id", &domain.to_string()])
            .arg("--log")
            .arg(&log)
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let stdin = child.stdin.take().unwrap();
        let mut stdout = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        let name = program.file_stem().unwrap().to_string_lossy();
        assert_eq!(line.trim(), format!("{name} ready"));
        Peer {
            child,
            stdin,
            stdout,
            log,
        }
    }
    fn fake(domain: u16, extra: &[&str]) -> Fake {
        Peer::start(&kit().join("fake_aloha.py"), "fake", domain, extra)
    }
    fn driver(domain: u16, extra: &[&str]) -> Driver {
        let script =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/fault_driver.py");
        Peer::start(&script, "driver", domain, extra)
    }
    /// Sends `sig` (`"STOP"`, `"CONT"`, `"TERM"`) to the fake at once (no `kill` process to spawn,
    /// so the moment is known to within a syscall on a busy machine).
    fn signal(&self, sig: &str) {
        let n = match sig {
            "STOP" => libc::SIGSTOP,
            "CONT" => libc::SIGCONT,
            "TERM" => libc::SIGTERM,
            other => panic!("no signal {other}"),
        };
        // SAFETY: kill(2) on our own child's pid; no memory is involved.
        let rc = unsafe { libc::kill(self.child.id() as i32, n) };
        assert_eq!(rc, 0, "kill -{sig}");
    }
    /// What the fake has logged so far (complete lines only: it is still writing).
    fn log_so_far(&self) -> Vec<serde_json::Value> {
        log_so_far(&self.log)
    }
    /// Waits (up to 20 s, however busy the machine) until the fake's log satisfies `done`.
    fn wait_log(&self, what: &str, done: impl Fn(&[serde_json::Value]) -> bool) {
        wait_log(&self.log, what, done)
    }
    /// Sends one control line and returns once the driver has applied it.
    fn control(&mut self, line: &str) {
        writeln!(self.stdin, "{line}").unwrap();
        self.stdin.flush().unwrap();
        let want = format!("ack {line}");
        loop {
            let mut got = String::new();
            let n = self.stdout.read_line(&mut got).unwrap();
            assert!(n > 0, "fault_driver ended before acknowledging {line:?}");
            if got.trim() == want {
                return;
            }
        }
    }
    fn stop(mut self) -> Vec<serde_json::Value> {
        self.signal("TERM");
        assert!(self.child.wait().unwrap().success());
        read_log(&self.log)
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A log still being written: its complete lines.
fn log_so_far(p: &PathBuf) -> Vec<serde_json::Value> {
    std::fs::read_to_string(p)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// Waits (up to 20 s, however busy the machine) until the log at `p` satisfies `done`.
fn wait_log(p: &PathBuf, what: &str, done: impl Fn(&[serde_json::Value]) -> bool) {
    support::wait_until(
        what,
        Duration::from_secs(20),
        Duration::from_millis(5),
        || done(&log_so_far(p)).then_some(()),
    )
}

fn read_log(p: &PathBuf) -> Vec<serde_json::Value> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn wall() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

fn config(domain: u16) -> RosConfig {
    let mut cfg = RosConfig {
        domain_id: domain,
        ..RosConfig::default()
    };
    cfg.startup.timeout_s = 20.0;
    cfg
}

/// For a fake started with `--cameras none`.
fn config_no_cameras(domain: u16) -> RosConfig {
    let mut cfg = config(domain);
    cfg.cameras.names.clear();
    cfg.cameras.topics.clear();
    cfg
}

/// The joint limits of the arm model the console uses (the backend wraps measurements into them).
fn limits() -> untether::kinematics::JointLimits {
    untether::kinematics::ArmModel::vx300s().limits
}

fn connect(cfg: RosConfig) -> Ros2Robot {
    Ros2Robot::connect(cfg, limits(), &mut |p| eprintln!("{}", p.line()))
        .expect("connect to fake_aloha")
}

fn records<'a>(
    log: &'a [serde_json::Value],
    topic: &'a str,
) -> impl Iterator<Item = &'a serde_json::Value> {
    log.iter()
        .filter(move |r| r["topic"] == topic && r.get("rejected").is_none())
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

const START: [f64; 6] = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0];

/// (d) JointGroupCommand / JointSingleCommand / Twist we publish arrive in rclpy with the right names
/// and values; the measured pose seeds everything; a first command far from it is never sent.
#[test]
fn commands_arrive_in_rclpy_with_names_and_values() {
    if !inside_netns("commands_arrive_in_rclpy_with_names_and_values") {
        return;
    }
    let fake = Peer::fake(21, &["--cameras", "none"]);
    let mut robot = connect(config_no_cameras(21));
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let st = robot.poll(now());
    let left = st.arms[0].expect("left arm measured");
    for (q, start) in left.q.iter().zip(START) {
        assert!((q - start).abs() < 1e-3, "measured {:?}", left.q);
    }
    assert_eq!(robot.measured_pose()[1].map(|p| p.0.len()), Some(6));

    // Far from the measured pose: refused, with a message saying why.
    let mut far = left.q;
    far[0] += 1.0;
    robot.command_arm(Side::Left, &far);
    let msgs = robot.take_messages();
    assert!(
        msgs.iter()
            .any(|m| m.text.contains("first command") && m.text.contains("waist")),
        "{msgs:?}"
    );

    // Discovery first: hold at the measured pose until the fake has one of each command kind, so
    // that nothing below is lost to a subscription that has not matched yet. Counting starts after.
    let (g_topic, s_topic, b_topic) = (
        "/follower_left/commands/joint_group",
        "/follower_left/commands/joint_single",
        "/mobile_base/cmd_vel",
    );
    let count = |log: &[serde_json::Value], topic: &str| records(log, topic).count();
    support::wait_until(
        "the fake to match our command publishers",
        Duration::from_secs(20),
        Duration::from_millis(20),
        || {
            robot.poll(now());
            robot.command_arm(Side::Left, &left.q);
            robot.command_gripper(Side::Left, left.gripper);
            robot.command_base(0.0, 0.0);
            let log = fake.log_so_far();
            [g_topic, s_topic, b_topic]
                .iter()
                .all(|t| count(&log, t) > 0)
                .then_some(())
        },
    );
    // Ramp commands are told from the probes by content (a probe still in flight may land late).
    let w0 = left.q[0];
    let ramp_g = |r: &serde_json::Value| floats(&r["msg"]["cmd"])[0] > w0 + 0.003;
    let ramp_s = |r: &serde_json::Value| r["msg"]["cmd"].as_f64().unwrap() > left.gripper + 0.001;
    let ramp_b = |r: &serde_json::Value| r["msg"]["linear"]["x"].as_f64() == Some(0.05);
    let ramps = |log: &[serde_json::Value]| {
        (
            records(log, g_topic).filter(|r| ramp_g(r)).count(),
            records(log, s_topic).filter(|r| ramp_s(r)).count(),
            records(log, b_topic).filter(|r| ramp_b(r)).count(),
        )
    };

    // A ramp on the left waist, 50 ticks at 50 Hz, gripper opening, base forward. Each tick waits
    // until rclpy has the tick's three commands: cmd_vel is keep-last 1, so on a busy machine a
    // starved subscriber would otherwise keep only the newest of two; here every one must arrive.
    let mut sent = Vec::new();
    for k in 1..=50 {
        let mut q = left.q;
        q[0] += 0.006 * k as f64;
        robot.poll(now());
        robot.command_arm(Side::Left, &q);
        robot.command_gripper(Side::Left, left.gripper + 0.002 * k as f64);
        robot.command_base(0.05, 0.1);
        sent.push(q);
        std::thread::sleep(Duration::from_millis(20));
        fake.wait_log(&format!("ramp command {k} in the fake's log"), |log| {
            let (g, s, b) = ramps(log);
            g >= k && s >= k && b >= k
        });
    }
    // The fake's joints follow at their velocity limit: wait for the waist to arrive (deadline).
    let st = support::wait_until(
        "the fake's waist to follow the ramp",
        Duration::from_secs(20),
        Duration::from_millis(20),
        || {
            let st = robot.poll(now());
            let waist = st.arms[0].unwrap().q[0];
            let moved = st.base.is_some_and(|b| b.x > 0.0);
            ((waist - 0.3).abs() < 0.01 && moved).then_some(st)
        },
    );
    let waist = st.arms[0].unwrap().q[0];
    assert!(
        (waist - 0.3).abs() < 0.01,
        "the fake's waist followed to {waist}"
    );
    assert!(
        (st.arms[1].unwrap().q[0]).abs() < 1e-6,
        "the right arm held"
    );
    let base = st.base.expect("odometry");
    assert!(base.x > 0.0, "odometry integrated the twist: {base:?}");
    drop(robot);
    // The hold sent on drop reaches both arms and the base before we stop the fake.
    fake.wait_log("the hold sent on drop", |log| {
        ramps(log).0 >= 51
            && records(log, "/follower_right/commands/joint_group").count() >= 1
            && records(log, b_topic)
                .last()
                .is_some_and(|r| r["msg"]["linear"]["x"].as_f64() == Some(0.0))
    });
    let log = fake.stop();
    // Where the ramp starts in each stream (everything before it is a discovery probe).
    let g0 = records(&log, g_topic).position(ramp_g).unwrap();
    let s0 = records(&log, s_topic).position(ramp_s).unwrap();
    let b0 = records(&log, b_topic).position(ramp_b).unwrap();
    assert!(records(&log, s_topic)
        .take(s0)
        .all(|r| (r["msg"]["cmd"].as_f64().unwrap() - left.gripper).abs() < 1e-6));
    assert!(records(&log, b_topic)
        .take(b0)
        .all(|r| r["msg"]["linear"]["x"].as_f64() == Some(0.0)));

    let group: Vec<&serde_json::Value> = records(&log, g_topic).collect();
    assert!(group.iter().all(|r| r["msg"]["name"] == "arm"));
    let cmds: Vec<Vec<f64>> = group.iter().map(|r| floats(&r["msg"]["cmd"])).collect();
    assert!(cmds.iter().all(|c| c.len() == 6));
    assert!(
        cmds.iter().all(|c| (c[0] - far[0]).abs() > 0.5),
        "the far command was sent"
    );
    // The discovery probes were holds at the measured pose.
    for c in &cmds[..g0] {
        assert!(
            c.iter().zip(&left.q).all(|(a, b)| (a - b).abs() < 1e-6),
            "probe {c:?}"
        );
    }
    // Every ramp command arrived, in order, with float32 values; then the hold on drop.
    let cmds = &cmds[g0..];
    assert!(cmds.len() >= 51, "{} joint_group commands", cmds.len());
    for (k, q) in sent.iter().enumerate() {
        for j in 0..6 {
            assert!(
                (cmds[k][j] - q[j]).abs() < 1e-6,
                "command {k} joint {j}: {} vs {}",
                cmds[k][j],
                q[j]
            );
        }
    }
    let hold = cmds.last().unwrap();
    assert!(
        (hold[0] - waist).abs() < 0.01,
        "hold at the measured pose: {hold:?}"
    );
    let single: Vec<&serde_json::Value> = records(&log, s_topic).skip(s0).collect();
    assert!(single.len() >= 50);
    assert!(single.iter().all(|r| r["msg"]["name"] == "gripper"));
    assert!((single[49]["msg"]["cmd"].as_f64().unwrap() - (0.6197 + 0.1)).abs() < 1e-5);
    let twists: Vec<&serde_json::Value> = records(&log, b_topic).skip(b0).collect();
    assert!(twists.len() >= 50);
    assert_eq!(twists[0]["msg"]["linear"]["x"].as_f64(), Some(0.05f64));
    assert!((twists[0]["msg"]["angular"]["z"].as_f64().unwrap() - 0.1).abs() < 1e-12);
    let last = twists.last().unwrap();
    assert_eq!(
        last["msg"]["linear"]["x"].as_f64(),
        Some(0.0),
        "hold stops the base"
    );
    assert!(
        records(&log, "/follower_right/commands/joint_group").count() >= 1,
        "hold reached the right arm too"
    );
}

/// Joint states, odometry and three cameras arrive (best effort, rgb8, any size) with rising
/// per-frame seq and the health rates a console shows.
#[test]
fn state_frames_and_health_from_the_fake() {
    if !inside_netns("state_frames_and_health_from_the_fake") {
        return;
    }
    let fake = Peer::fake(22, &["--image-size", "320x240"]);
    let mut robot = connect(config(22));
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(1500));
    robot.poll(now());
    let f1 = robot.latest_frames();
    assert_eq!(f1.len(), 3, "one frame per camera");
    let names: Vec<&str> = f1.iter().map(|f| f.camera.as_str()).collect();
    assert_eq!(names, ["cam_high", "cam_left_wrist", "cam_right_wrist"]);
    for f in &f1 {
        assert_eq!((f.width, f.height), (320, 240));
        assert_eq!(f.rgb.len(), 320 * 240 * 3);
        assert!(
            f.stamp <= now() && f.stamp > now() - 0.2,
            "stamp {} now {}",
            f.stamp,
            now()
        );
    }
    std::thread::sleep(Duration::from_millis(500));
    robot.poll(now());
    let f2 = robot.latest_frames();
    for (a, b) in f1.iter().zip(&f2) {
        assert!(
            b.seq >= a.seq + 10,
            "{} seq {} -> {}",
            a.camera,
            a.seq,
            b.seq
        );
    }
    let h = robot.health(now());
    let rate = |t: &str| h.iter().find(|s| s.name == t).unwrap().rate_hz;
    let age = |t: &str| h.iter().find(|s| s.name == t).unwrap().age_s.unwrap();
    assert!(
        (rate("/follower_left/joint_states") - 100.0).abs() < 15.0,
        "{h:?}"
    );
    assert!(
        (rate("/follower_right/joint_states") - 100.0).abs() < 15.0,
        "{h:?}"
    );
    assert!((rate("/mobile_base/odom") - 50.0).abs() < 8.0, "{h:?}");
    for cam in ["cam_high", "cam_left_wrist", "cam_right_wrist"] {
        let t = format!("/{cam}/camera/color/image_rect_raw");
        assert!((rate(&t) - 30.0).abs() < 6.0, "{t}: {h:?}");
        assert!(age(&t) < 0.2);
    }
    // The frame counter the fake writes in data[0:4] matches our seq one for one (no loss here).
    let counter = |f: &untether::robot::CameraFrame| {
        u32::from_le_bytes([f.rgb[0], f.rgb[1], f.rgb[2], f.rgb[3]])
    };
    for (a, b) in f1.iter().zip(&f2) {
        let (da, ds) = (counter(b) - counter(a), b.seq - a.seq);
        assert!(
            da as u64 >= ds && da as u64 <= ds + 2,
            "{}: counter +{da}, seq +{ds}",
            a.camera
        );
    }
    assert!(robot.stale(now()).is_none());
    // Calls without a new frame in between return the same seq and stamp (the recorder's stall
    // check): freeze the fake, wait until a 100 ms interval brought no frame (in-flight ones are in),
    // then every call over the next 300 ms returns those same frames.
    fake.signal("STOP");
    let mut prev: Option<Vec<u64>> = None;
    let frozen = support::wait_until(
        "camera frames to stop arriving",
        Duration::from_secs(20),
        Duration::from_millis(100),
        || {
            robot.poll(now());
            let seqs: Vec<u64> = robot.latest_frames().iter().map(|f| f.seq).collect();
            let settled = prev.as_ref() == Some(&seqs);
            prev = Some(seqs);
            settled.then(|| robot.latest_frames())
        },
    );
    let until = Instant::now() + Duration::from_millis(300);
    while Instant::now() < until {
        robot.poll(now());
        let again = robot.latest_frames();
        assert_eq!(again.len(), frozen.len());
        for (a, b) in frozen.iter().zip(&again) {
            assert_eq!((a.seq, a.stamp), (b.seq, b.stamp), "{}", a.camera);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    fake.signal("CONT");
    drop(robot);
    fake.stop();
}

/// Nothing answering: the startup wait counts down and fails naming both silent topics.
#[test]
fn startup_times_out_naming_the_silent_topics() {
    if !inside_netns("startup_times_out_naming_the_silent_topics") {
        return;
    }
    let mut cfg = config(23);
    cfg.startup.timeout_s = 1.5;
    let mut lines = Vec::new();
    let t = Instant::now();
    let err = match Ros2Robot::connect(cfg, limits(), &mut |p| lines.push(p.line())) {
        Ok(_) => panic!("connected to nothing"),
        Err(e) => e.to_string(),
    };
    assert!(t.elapsed() < Duration::from_secs(5));
    assert!(
        err.contains("/follower_left/joint_states") && err.contains("/follower_right/joint_states"),
        "{err}"
    );
    assert!(
        err.contains("domain 23") && err.contains("timed out after 1.5"),
        "{err}"
    );
    assert!(lines.len() >= 3, "countdown lines: {lines:?}");
    assert!(lines[0].contains("(2 s left)"), "{lines:?}");
}

/// Paused joint_states (the fake frozen with SIGSTOP): within the stale window the backend reports
/// stale, says so, and sends only zero twists whatever is asked; recovery is reported.
#[test]
fn paused_joint_states_make_the_robot_stale_and_stop_the_base() {
    if !inside_netns("paused_joint_states_make_the_robot_stale_and_stop_the_base") {
        return;
    }
    let fake = Peer::fake(24, &["--cameras", "none"]);
    let mut robot = connect(config_no_cameras(24));
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    // Drive until the fake has at least 5 of the 0.1 m/s twists (cmd_vel is keep-last 1: a starved
    // subscriber keeps only the newest), and for at least 10 ticks.
    let mut ticks = 0;
    support::wait_until(
        "5 twists in the fake's log before the pause",
        Duration::from_secs(20),
        Duration::from_millis(20),
        || {
            robot.poll(now());
            robot.command_base(0.1, 0.0);
            ticks += 1;
            let got = records(&fake.log_so_far(), "/mobile_base/cmd_vel").count();
            (ticks >= 10 && got >= 5).then_some(())
        },
    );
    assert!(robot.stale(now()).is_none());
    // The fake stops publishing somewhere between these two wall times.
    let pausing = wall();
    fake.signal("STOP");
    let paused = wall();
    // (wall time of the poll, stale?) for every poll while paused.
    let mut polls: Vec<(f64, bool)> = Vec::new();
    while wall() - paused < 0.6 || (!polls.iter().any(|p| p.1) && wall() - paused < 5.0) {
        robot.poll(now());
        polls.push((wall(), robot.stale(now()).is_some()));
        robot.command_base(0.1, 0.0);
        std::thread::sleep(Duration::from_millis(20));
    }
    let resumed = wall();
    fake.signal("CONT");
    let first = polls
        .iter()
        .position(|p| p.1)
        .expect("stale while joint_states were paused");
    // Stale set in between the last fresh poll and the first stale one: that interval, measured
    // from the pause, must meet the 150..300 ms window (on a busy machine polls can be far apart).
    let stale_at = polls[first].0;
    let stale_after = stale_at - pausing;
    let fresh_until = if first == 0 {
        pausing
    } else {
        polls[first - 1].0
    };
    assert!(
        stale_after >= 0.15 && fresh_until - paused < 0.3,
        "stale between {:.3} and {stale_after:.3} s after the pause",
        fresh_until - paused
    );
    let msgs = robot.take_messages();
    assert!(
        msgs.iter()
            .any(|m| m.text.contains("ROBOT STALE") && m.text.contains("base stopped")),
        "{msgs:?}"
    );
    // The fake runs again: fresh as soon as its joint_states arrive (however long that takes).
    let mut msgs = Vec::new();
    support::wait_until(
        "the robot to be fresh again after the resume",
        Duration::from_secs(20),
        Duration::from_millis(20),
        || {
            robot.poll(now());
            msgs.extend(robot.take_messages());
            robot.stale(now()).is_none().then_some(())
        },
    );
    assert!(robot.stale(now()).is_none());
    msgs.extend(robot.take_messages());
    assert!(
        msgs.iter().any(|m| m.text.contains("fresh again")),
        "{msgs:?}"
    );
    // cmd_vel is keep-last 1: let the resumed fake take the stale window's last twist before the
    // hold sent on drop can replace it.
    fake.wait_log(
        "a twist from the stale window in the resumed fake's log",
        |log| {
            records(log, "/mobile_base/cmd_vel").any(|r| {
                let src = r["src"].as_f64().unwrap();
                src > stale_at && src < resumed
            })
        },
    );
    drop(robot);
    let log = fake.stop();
    // Twists sent (source time) from the moment we called it stale until the resume are all zero.
    // cmd_vel is keep-last 1, so the frozen fake receives only the newest of them on resume.
    let during: Vec<(f64, f64)> = records(&log, "/mobile_base/cmd_vel")
        .map(|r| {
            (
                r["src"].as_f64().unwrap(),
                r["msg"]["linear"]["x"].as_f64().unwrap(),
            )
        })
        .filter(|(src, _)| *src > stale_at && *src < resumed)
        .collect();
    assert!(!during.is_empty(), "no twist from the stale window arrived");
    assert!(during.iter().all(|(_, v)| *v == 0.0), "{during:?}");
    let before: Vec<f64> = records(&log, "/mobile_base/cmd_vel")
        .filter(|r| r["src"].as_f64().unwrap() < paused)
        .map(|r| r["msg"]["linear"]["x"].as_f64().unwrap())
        .collect();
    assert!(
        before.len() >= 5 && before.iter().all(|v| *v == 0.1),
        "{before:?}"
    );
}

const GROUP_LEFT: &str = "/follower_left/commands/joint_group";
const CMD_VEL: &str = "/mobile_base/cmd_vel";
/// A pose the arm was moved to while nobody watched (waist, shoulder and elbow moved).
const MOVED: [f64; 6] = [0.3, -0.6, 0.9, 0.0, -0.3, 0.0];

fn near(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

/// Commands the measured start pose and a slow twist every 20 ms until `log` shows both arrived
/// (discovery), so that what follows is not lost to a subscription that has not matched yet.
fn until_matched(
    robot: &mut Ros2Robot,
    now: &dyn Fn() -> f64,
    log: &dyn Fn() -> Vec<serde_json::Value>,
) {
    support::wait_until(
        "the driver to match our publishers",
        Duration::from_secs(20),
        Duration::from_millis(20),
        || {
            robot.poll(now());
            assert_eq!(
                robot.command_arm(Side::Left, &START),
                Some(START),
                "the measured start pose was refused"
            );
            robot.command_base(0.1, 0.0);
            let log = log();
            (records(&log, GROUP_LEFT).count() > 0 && records(&log, CMD_VEL).count() > 0)
                .then_some(())
        },
    );
}

/// One 50 Hz tick as a core would run it while it keeps its pre-outage command: poll, command the
/// start pose and a 0.1 m/s twist. Returns (wall time, stale?, what command_arm sent).
fn tick(
    robot: &mut Ros2Robot,
    now: f64,
    msgs: &mut Vec<untether::teleop::Message>,
) -> (f64, bool, Option<[f64; 6]>) {
    robot.poll(now);
    let stale = robot.stale(now).is_some();
    let sent = robot.command_arm(Side::Left, &START);
    robot.command_base(0.1, 0.0);
    msgs.extend(robot.take_messages());
    std::thread::sleep(Duration::from_millis(20));
    (wall(), stale, sent)
}

/// Ticks until the robot went stale and then `after` s more (at most 10 s), asserting that no arm
/// command is sent while stale; returns the wall times of the last fresh poll and the first stale one.
fn tick_until_stale(
    robot: &mut Ros2Robot,
    now: &dyn Fn() -> f64,
    after: f64,
    msgs: &mut Vec<untether::teleop::Message>,
) -> (f64, f64) {
    let start = wall();
    let mut fresh_until = start;
    let mut stale_at = None;
    loop {
        let (t, stale, sent) = tick(robot, now(), msgs);
        if stale {
            stale_at.get_or_insert(t);
            assert_eq!(sent, None, "an arm command was sent while stale");
        } else {
            assert!(stale_at.is_none(), "fresh again without new joint_states");
            fresh_until = t;
        }
        if stale_at.is_some_and(|s| t - s >= after) {
            return (fresh_until, stale_at.unwrap());
        }
        assert!(t - start < 10.0, "never stale after joint_states stopped");
    }
}

/// Breaks the driver's joint_states with `control` and ticks until the robot has been stale for
/// `after` s: stale no sooner than 150 ms and fresh no later than 300 ms after the break (the 200 ms
/// threshold plus a poll). Returns when it went stale (wall clock, s).
fn break_until_stale(
    drv: &mut Driver,
    robot: &mut Ros2Robot,
    now: &dyn Fn() -> f64,
    control: &str,
    what: &str,
    after: f64,
    msgs: &mut Vec<untether::teleop::Message>,
) -> f64 {
    drv.control(control);
    let broke = wall();
    let (fresh_until, stale_at) = tick_until_stale(robot, now, after, msgs);
    let stale_after = stale_at - broke;
    eprintln!("{what} -> stale after {:.0} ms", stale_after * 1e3);
    assert!(
        stale_after >= 0.15 && fresh_until - broke < 0.3,
        "stale between {:.3} and {stale_after:.3} s after {what}",
        fresh_until - broke
    );
    stale_at
}

/// Ticks with the pre-outage command until the robot is fresh again and for `ticks` fresh ticks;
/// every command_arm of the pre-outage pose after that must be refused (returns the count).
fn tick_after_resume(
    robot: &mut Ros2Robot,
    now: &dyn Fn() -> f64,
    ticks: usize,
    msgs: &mut Vec<untether::teleop::Message>,
) -> usize {
    let start = wall();
    let mut fresh = 0;
    while fresh < ticks {
        let (t, stale, sent) = tick(robot, now(), msgs);
        if !stale {
            assert_eq!(
                sent, None,
                "the pre-outage command was sent to an arm measured elsewhere"
            );
            fresh += 1;
        }
        assert!(t - start < 20.0, "not fresh again after the resume");
    }
    fresh
}

fn count_msgs(msgs: &[untether::teleop::Message], needle: &str) -> usize {
    msgs.iter().filter(|m| m.text.contains(needle)).count()
}

/// (a) The driver stops publishing joint_states (process alive): stale within the window, no arm
/// command goes out (hold: the driver keeps its goal), every twist it gets is zero. (b) It resumes
/// at a moved pose: the pre-outage command is refused by the re-armed first-command check, and what
/// rclpy receives afterwards is near the new measured pose.
#[test]
fn silent_joint_states_hold_and_a_moved_resume_is_checked_again() {
    if !inside_netns("silent_joint_states_hold_and_a_moved_resume_is_checked_again") {
        return;
    }
    let mut drv = Peer::driver(25, &[]);
    let mut robot = connect(config_no_cameras(25));
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let log = drv.log.clone();
    until_matched(&mut robot, &now, &|| log_so_far(&log));

    let mut msgs = Vec::new();
    let stale_at = break_until_stale(
        &mut drv,
        &mut robot,
        &now,
        "silent",
        "silent joint_states",
        0.6,
        &mut msgs,
    );
    assert_eq!(count_msgs(&msgs, "ROBOT STALE"), 1, "{msgs:?}");
    // On the wire: from 50 ms after we called it stale (commands in flight), no arm command and
    // only zero twists; and twists did keep coming (the base is told zero, not left alone).
    wait_log(&log, "zero twists while stale", |l| {
        records(l, CMD_VEL).any(|r| r["wall"].as_f64().unwrap() > stale_at + 0.3)
    });
    let wire = log_so_far(&log);
    let late = |r: &&serde_json::Value| r["wall"].as_f64().unwrap() > stale_at + 0.05;
    let twists: Vec<f64> = records(&wire, CMD_VEL)
        .filter(late)
        .map(|r| r["msg"]["linear"]["x"].as_f64().unwrap())
        .collect();
    assert!(twists.len() >= 5, "{twists:?}");
    assert!(twists.iter().all(|v| *v == 0.0), "{twists:?}");
    assert_eq!(
        records(&wire, GROUP_LEFT).filter(late).count(),
        0,
        "arm commands reached the driver while its joint_states were silent"
    );

    // (b) The arm was moved while nobody watched; the stream resumes there.
    let mut pose7 = MOVED.to_vec();
    pose7.push(0.6197);
    drv.control(&format!("pose {}", serde_json::to_string(&pose7).unwrap()));
    let resumed = wall();
    drv.control("publish");
    tick_after_resume(&mut robot, &now, 25, &mut msgs);
    assert_eq!(
        count_msgs(&msgs, "LEFT arm: joint_states resumed after"),
        1,
        "{msgs:?}"
    );
    assert!(count_msgs(&msgs, "re-armed") >= 1, "{msgs:?}");
    assert!(
        count_msgs(&msgs, "LEFT arm: first command is") >= 1,
        "no refusal message: {msgs:?}"
    );
    // A command that starts from the new measured pose goes through.
    let m = robot.measured_pose()[0].unwrap().0;
    assert!(near(&m, &MOVED, 1e-9), "{m:?}");
    robot.poll(now());
    assert_eq!(robot.command_arm(Side::Left, &m), Some(m));
    wait_log(&log, "the command at the new pose", |l| {
        records(l, GROUP_LEFT).any(|r| {
            r["wall"].as_f64().unwrap() > resumed && near(&floats(&r["msg"]["cmd"]), &MOVED, 1e-6)
        })
    });
    drop(robot);
    let wire = drv.stop();
    let after: Vec<Vec<f64>> = records(&wire, GROUP_LEFT)
        .filter(|r| r["wall"].as_f64().unwrap() > resumed)
        .map(|r| floats(&r["msg"]["cmd"]))
        .collect();
    assert!(!after.is_empty());
    for c in &after {
        assert!(
            near(c, &MOVED, 0.1),
            "rclpy got {c:?} after the resume, far from the measured {MOVED:?}"
        );
    }
}

/// (b) The real fake driver is stopped and restarted with the arm elsewhere (a new DDS participant):
/// the next command goes through the first-command check again; rclpy receives no snap back to the
/// pre-outage command, only commands near the new measured pose.
#[test]
fn a_restarted_driver_with_moved_joints_gets_no_pre_outage_command() {
    if !inside_netns("a_restarted_driver_with_moved_joints_gets_no_pre_outage_command") {
        return;
    }
    let fake = Peer::fake(26, &["--cameras", "none"]);
    let mut robot = connect(config_no_cameras(26));
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    until_matched(&mut robot, &now, &|| fake.log_so_far());
    fake.stop();
    let mut msgs = Vec::new();
    tick_until_stale(&mut robot, &now, 0.3, &mut msgs);
    let moved = serde_json::to_string(&MOVED.to_vec()).unwrap();
    let fake = Peer::fake(26, &["--cameras", "none", "--initial", &moved]);
    tick_after_resume(&mut robot, &now, 25, &mut msgs);
    assert!(
        count_msgs(&msgs, "LEFT arm: joint_states resumed after") == 1
            && count_msgs(&msgs, "LEFT arm: first command is") >= 1,
        "{msgs:?}"
    );
    let m = robot.measured_pose()[0].unwrap().0;
    robot.poll(now());
    assert_eq!(robot.command_arm(Side::Left, &m), Some(m));
    fake.wait_log("the command at the new pose", |l| {
        records(l, GROUP_LEFT).count() > 0
    });
    drop(robot);
    let log = fake.stop();
    let cmds: Vec<Vec<f64>> = records(&log, GROUP_LEFT)
        .map(|r| floats(&r["msg"]["cmd"]))
        .collect();
    assert!(!cmds.is_empty());
    for c in &cmds {
        assert!(
            near(c, &MOVED, 0.1),
            "the restarted driver got {c:?}, far from its measured {MOVED:?}"
        );
    }
}

/// (c) NaN joint_states at 100 Hz from a BEST_EFFORT publisher (which our best-effort reader
/// matches): the robot is stale within the window, and the rejection is ONE message, not 50/s;
/// health counts the rejects. Valid messages again: fresh, and the first-command check re-armed.
#[test]
fn nan_joint_states_make_the_robot_stale_with_one_message() {
    if !inside_netns("nan_joint_states_make_the_robot_stale_with_one_message") {
        return;
    }
    let mut drv = Peer::driver(27, &["--reliability", "best_effort"]);
    let mut robot = connect(config_no_cameras(27));
    let t0 = Instant::now();
    let now = || t0.elapsed().as_secs_f64();
    let log = drv.log.clone();
    until_matched(&mut robot, &now, &|| log_so_far(&log));
    let mut msgs = Vec::new();
    break_until_stale(
        &mut drv,
        &mut robot,
        &now,
        "nan",
        "NaN joint_states",
        2.0,
        &mut msgs,
    );
    let h = robot.health(now());
    let left = h
        .iter()
        .find(|s| s.name == "/follower_left/joint_states")
        .unwrap();
    eprintln!("health while NaN: {left:?}");
    assert!(left.rejected >= 100, "{left:?}");
    assert!(left.age_s.unwrap() > 1.5 && left.rate_hz == 0.0, "{left:?}");
    let nan_msgs: Vec<_> = msgs
        .iter()
        .filter(|m| m.text.contains("no finite position"))
        .collect();
    assert_eq!(nan_msgs.len(), 1, "{msgs:?}");
    assert!(nan_msgs[0].text.contains("/follower_left/joint_states"));
    assert_eq!(count_msgs(&msgs, "ROBOT STALE"), 1, "{msgs:?}");
    drv.control("ok");
    // START again: the resume re-arms the check, and START is the measured pose, so it passes.
    support::wait_until(
        "fresh again after the NaN",
        Duration::from_secs(20),
        Duration::from_millis(20),
        || {
            robot.poll(now());
            msgs.extend(robot.take_messages());
            robot.stale(now()).is_none().then_some(())
        },
    );
    assert_eq!(robot.command_arm(Side::Left, &START), Some(START));
    msgs.extend(robot.take_messages());
    assert_eq!(
        count_msgs(&msgs, "joint_states resumed after"),
        1,
        "{msgs:?}"
    );
    drop(robot);
    drv.stop();
}

/// joint_states that all arrive and are all rejected (another driver's joint names): the startup
/// error gives the reason, not the DDS-domain hint.
#[test]
fn startup_names_why_joint_states_are_rejected() {
    if !inside_netns("startup_names_why_joint_states_are_rejected") {
        return;
    }
    let drv = Peer::driver(
        28,
        &[
            "--names",
            "base_yaw,shoulder,elbow,forearm_roll,wrist_angle,wrist_rotate,gripper",
        ],
    );
    let mut cfg = config_no_cameras(28);
    cfg.startup.timeout_s = 5.0;
    let err = match Ros2Robot::connect(cfg, limits(), &mut |_| {}) {
        Ok(_) => panic!("connected to joint_states without a waist"),
        Err(e) => e.to_string(),
    };
    eprintln!("{err}");
    assert!(
        err.contains("/follower_left/joint_states: messages arrive but are rejected")
            && err.contains("joint \"waist\" missing"),
        "{err}"
    );
    assert!(!err.contains("ROS_DOMAIN_ID"), "{err}");
    drv.stop();
}

// ---- The whole program: headless teleop on --robot ros2 against the fake ----

const VEL_LIMIT: f64 = std::f64::consts::PI;

fn write(path: &PathBuf, text: &str) {
    std::fs::write(path, text).unwrap();
}

/// A ROS config for domain `domain` (joy on or off, cameras or none), written next to the logs.
fn ros_config_file(domain: u16, joy: bool, cameras: bool) -> PathBuf {
    let mut text = untether::robot::ros2::config::DEFAULT_ROS_TOML.to_string();
    if !cameras {
        let (a, b) = (text.find("[cameras]").unwrap(), text.find("[joy]").unwrap());
        text.replace_range(a..b, "[cameras]\nnames = []\ntopics = []\n\n");
    }
    let text = text
        .replace("domain_id = 0", &format!("domain_id = {domain}"))
        .replace(
            "[joy]\n# Read the pad from sensor_msgs/Joy (the way AG did: the joy node runs on the robot).\nenabled = false",
            &format!("[joy]\nenabled = {joy}"),
        );
    assert!(text.contains(&format!("domain_id = {domain}")));
    assert!(text.contains(&format!("enabled = {joy}")));
    let p = log_path("ros_config", domain).with_extension("toml");
    write(&p, &text);
    p
}

struct Session {
    status: std::process::ExitStatus,
    stderr: String,
    trace: Vec<serde_json::Value>,
    /// Wall time the process ended.
    ended: f64,
}

fn headless(domain: u16, joy: bool, cameras: bool, script: &str) -> Session {
    headless_with(domain, joy, cameras, script, &[])
}

fn headless_with(
    domain: u16,
    joy: bool,
    cameras: bool,
    script: &str,
    extra: &[&std::ffi::OsStr],
) -> Session {
    headless_on(
        domain,
        &ros_config_file(domain, joy, cameras),
        script,
        extra,
    )
}

/// A headless `--robot ros2` session with the ROS config file `ros_config`.
fn headless_on(
    domain: u16,
    ros_config: &std::path::Path,
    script: &str,
    extra: &[&std::ffi::OsStr],
) -> Session {
    let script_path = log_path("script", domain);
    write(&script_path, script);
    let trace = log_path("trace", domain);
    let out = support::untether_cmd()
        .args(["teleop", "--robot", "ros2", "--headless", "--realtime"])
        .arg("--ros-config")
        .arg(ros_config)
        .arg("--script")
        .arg(&script_path)
        .arg("--trace")
        .arg(&trace)
        .args(extra)
        .output()
        .unwrap();
    let ended = wall();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    eprintln!("{stderr}");
    Session {
        status: out.status,
        stderr,
        trace: read_log(&trace),
        ended,
    }
}

/// (source stamp: the wall time we sent it, command) of every joint_group command of `arm`.
fn group_cmds(log: &[serde_json::Value], arm: &str) -> Vec<(f64, Vec<f64>)> {
    records(log, &format!("/follower_{arm}/commands/joint_group"))
        .map(|r| (r["src"].as_f64().unwrap(), floats(&r["msg"]["cmd"])))
        .collect()
}

/// (source stamp: the wall time we sent it, linear.x, angular.z) of every cmd_vel twist.
fn twists(log: &[serde_json::Value]) -> Vec<(f64, f64, f64)> {
    records(log, "/mobile_base/cmd_vel")
        .map(|r| {
            (
                r["src"].as_f64().unwrap(),
                r["msg"]["linear"]["x"].as_f64().unwrap(),
                r["msg"]["angular"]["z"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn largest_step(cmds: &[(f64, Vec<f64>)]) -> f64 {
    cmds.windows(2)
        .map(|w| {
            w[0].1
                .iter()
                .zip(&w[1].1)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// The tick that sent `cmds[0]` (the first command of `arm` rclpy received). The first command that
/// differs from the start pose is found in the trace by value, which gives the offset between the
/// trace's loop time and the senders' wall-clock source stamps; the tick whose time is nearest
/// `cmds[0]`'s stamp is the answer.
fn first_received_tick(ticks: &[&serde_json::Value], cmds: &[(f64, Vec<f64>)], arm: &str) -> usize {
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5);
    let m = cmds
        .iter()
        .position(|c| !close(&c.1, &cmds[0].1))
        .unwrap_or_else(|| panic!("{arm}: rclpy never saw the arm move"));
    let q = |k: usize| floats(&ticks[k]["arms"][arm]["q"]);
    let t = |k: usize| ticks[k]["t"].as_f64().unwrap();
    let km = (0..ticks.len())
        .find(|&k| close(&q(k), &cmds[m].1))
        .unwrap_or_else(|| panic!("{arm}: command {:?} is in no tick of the trace", cmds[m].1));
    let offset = cmds[m].0 - t(km);
    let from = (0..=km)
        .min_by(|&a, &b| {
            let d = |k: usize| (t(k) + offset - cmds[0].0).abs();
            d(a).total_cmp(&d(b))
        })
        .unwrap();
    assert!(
        (t(from) + offset - cmds[0].0).abs() < 0.015,
        "{arm}: no tick near the first command's stamp"
    );
    from
}

/// (a) Headless teleop on --robot ros2 drives both arms forward and then the base under the deadman;
/// the fake's log shows every command, and no joint step beyond the velocity limit per tick.
#[test]
fn headless_teleop_drives_the_arms_and_the_base() {
    if !inside_netns("headless_teleop_drives_the_arms_and_the_base") {
        return;
    }
    let fake = Peer::fake(31, &["--image-size", "64x48"]);
    let s = headless(
        31,
        false,
        true,
        &Script::new()
            .axis(0.5, "left_y", 1.0)
            .axis(2.5, "left_y", 0.0)
            .press(3.0, "l2")
            .axis(3.0, "right_y", 1.0)
            .release(5.0, "l2")
            .axis(5.0, "right_y", 0.0)
            .end(6.0)
            .text(),
    );
    let log = fake.stop();
    assert!(s.status.success(), "exit {:?}: {}", s.status, s.stderr);
    assert!(s.stderr.contains("DDS domain 31"), "{}", s.stderr);
    let tick_lines: Vec<&serde_json::Value> =
        s.trace.iter().filter(|r| r.get("tick").is_some()).collect();
    let ticks = tick_lines.len();
    assert!(ticks >= 290, "{ticks} ticks");
    for arm in ["left", "right"] {
        let cmds = group_cmds(&log, arm);
        // One command per tick, all of them reaching rclpy, counted from the tick of the first
        // command rclpy received (the ones before it went out while discovery was still matching).
        let from = first_received_tick(&tick_lines, &cmds, arm);
        eprintln!("{arm}: first command received from tick {from} of {ticks}");
        assert!(
            cmds.len() + 5 >= ticks - from,
            "{arm}: {} commands for {} ticks (from tick {from}, the first one rclpy received)",
            cmds.len(),
            ticks - from
        );
        let first = &cmds[0].1;
        for (q, s0) in first.iter().zip(START) {
            assert!(
                (q - s0).abs() < 0.01,
                "{arm}: first command {first:?} far from the start pose"
            );
        }
        // The core's own velocity guard, on the core's commands (the trace): no joint moves more
        // than v·dt in a tick of length dt. (On what rclpy received this could never fail: the
        // backend clamps every step to 0.0628 < π·0.02 anyway.)
        let core: Vec<(f64, Vec<f64>)> = tick_lines
            .iter()
            .map(|r| (r["t"].as_f64().unwrap(), floats(&r["arms"][arm]["q"])))
            .collect();
        for w in core.windows(2) {
            let dt = w[1].0 - w[0].0;
            let step = largest_step(w);
            assert!(
                step <= VEL_LIMIT * dt + 1e-9,
                "{arm}: the core's command jumped {step} rad in a {dt} s tick"
            );
        }
        // And rclpy received the core's commands unchanged (float32) and in order, so the
        // backend's clamp never had to act.
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5);
        let mut k = from;
        for (_, c) in &cmds {
            k = (k..core.len())
                .find(|&i| close(&core[i].1, c))
                .unwrap_or_else(|| {
                    panic!("{arm}: rclpy got {c:?}, no command of the core from tick {k} on")
                });
        }
        assert!(
            !s.trace.iter().any(|r| r["message"]
                .as_str()
                .is_some_and(|m| m.contains("command step above"))),
            "the backend had to clamp a command step"
        );
        let moved = cmds
            .iter()
            .map(|(_, q)| (q[1] - START[1]).abs())
            .fold(0.0, f64::max);
        assert!(moved > 0.05, "{arm}: the shoulder moved only {moved} rad");
    }
    let tw = twists(&log);
    let vmax = tw.iter().map(|t| t.1).fold(0.0, f64::max);
    assert!(vmax > 0.05, "the base was driven (max {vmax} m/s)");
    assert_eq!(tw.last().unwrap().1, 0.0, "the base ends stopped");
    let odom_moved = s
        .trace
        .iter()
        .filter_map(|r| r["base"]["v_meas"].as_f64())
        .fold(0.0, f64::max);
    assert!(
        odom_moved > 0.05,
        "odometry reported the motion back: {odom_moved}"
    );
}

/// (b) With `/joy` as the pad (joy_pub.py): releasing the deadman sends zero cmd_vel within one tick;
/// stopping the publisher (disconnect) holds the arms and zeroes the base within 150 ms + one tick.
#[test]
fn joy_deadman_release_and_lost_publisher_stop_everything() {
    if !inside_netns("joy_deadman_release_and_lost_publisher_stop_everything") {
        return;
    }
    let fake = Peer::fake(32, &["--cameras", "none"]);
    let joy_script = log_path("joy_script", 32);
    write(
        &joy_script,
        // joy_pub's clock starts when our subscription matches, a little before the loop runs.
        &Script::new()
            .press(2.0, "l2")
            .axis(2.0, "right_y", 1.0)
            .release(3.5, "l2")
            // The stick goes back to centre before the deadman is taken again: a stick deflected
            // while L2 changes drives nothing until it returns (mode latch, review A6).
            .axis(3.7, "right_y", 0.0)
            .press(4.0, "l2")
            .axis(4.0, "left_y", 1.0)
            .axis(4.1, "right_y", 1.0)
            .event(5.5, "disconnect")
            .text(),
    );
    let joy_log = log_path("joy", 32);
    let mut joy = Command::new(python())
        .arg(kit().join("joy_pub.py"))
        .arg(&joy_script)
        .args(["--domain-id", "32", "--linger", "3", "--wait-timeout", "30"])
        .arg("--log")
        .arg(&joy_log)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // The console's own script only ends the session; the pad is /joy.
    let s = headless(
        32,
        true,
        false,
        &Script::new().event(0.0, "disconnect").end(10.0).text(),
    );
    assert!(joy.wait().unwrap().success());
    let log = fake.stop();
    assert!(s.status.success(), "exit {:?}: {}", s.status, s.stderr);
    let jl = read_log(&joy_log);
    let event_wall = |kind: &str| {
        jl.iter()
            .find(|r| r["event"] == "script" && r["action"]["kind"] == kind)
            .and_then(|r| r["wall"].as_f64())
            .unwrap_or_else(|| panic!("no {kind} in the joy log"))
    };
    let release = jl
        .iter()
        .find(|r| {
            r["event"] == "script" && r["action"]["kind"] == "release" && r["action"]["button"] == 6
        })
        .and_then(|r| r["wall"].as_f64())
        .expect("the deadman release in the joy log");
    let disconnect = event_wall("disconnect");
    let last_joy = jl
        .iter()
        .filter(|r| r.get("pub").is_some())
        .filter_map(|r| r["wall"].as_f64())
        .fold(0.0, f64::max);
    let tw = twists(&log);
    let moving_before = tw.iter().any(|t| t.0 < release && t.1 > 0.01);
    assert!(moving_before, "the base never moved before the release");
    let zero_after = |t0: f64| {
        tw.iter()
            .find(|t| t.0 > t0 && t.1 == 0.0 && t.2 == 0.0)
            .map(|t| t.0)
    };
    let dz = zero_after(release).unwrap() - release;
    eprintln!("deadman release -> zero cmd_vel: {:.1} ms", dz * 1e3);
    assert!(
        dz <= 0.020 + 0.005,
        "zero cmd_vel {:.1} ms after the release",
        dz * 1e3
    );
    // Driving again, then the publisher goes silent.
    assert!(tw
        .iter()
        .any(|t| t.0 > release + 0.6 && t.0 < disconnect && t.1 > 0.01));
    let dz = zero_after(disconnect).unwrap() - last_joy;
    eprintln!("last /joy message -> zero cmd_vel: {:.1} ms", dz * 1e3);
    assert!(
        dz <= 0.150 + 0.020 + 0.005,
        "zero {:.1} ms after the last /joy",
        dz * 1e3
    );
    let stop = last_joy + 0.150 + 0.025;
    assert!(
        tw.iter().filter(|t| t.0 > stop).all(|t| t.1 == 0.0),
        "the base moved after the stop"
    );
    for arm in ["left", "right"] {
        let cmds: Vec<Vec<f64>> = group_cmds(&log, arm)
            .into_iter()
            .filter(|c| c.0 > stop)
            .map(|c| c.1)
            .collect();
        assert!(
            cmds.len() > 50,
            "{arm}: commands kept coming ({})",
            cmds.len()
        );
        assert!(
            cmds.windows(2).all(|w| w[0] == w[1]),
            "{arm}: the arm moved after the pad was lost"
        );
        let moving: Vec<(f64, Vec<f64>)> = group_cmds(&log, arm)
            .into_iter()
            .filter(|c| c.0 > disconnect - 1.0 && c.0 < last_joy)
            .collect();
        assert!(
            largest_step(&moving) > 1e-4,
            "{arm}: the arm was not moving before the loss"
        );
    }
    assert!(
        !log.iter()
            .any(|r| r["event"] == "base_watchdog_stop" && r["wall"].as_f64().unwrap() < s.ended),
        "the base stopped by its own watchdog: we never sent zero"
    );
}

/// Cues reach the pad on the robot: a real rclpy subscriber on the joy node's feedback topic (as the
/// ROS 2 joy node takes it: sensor_msgs/JoyFeedback, and as ROS 1's joy_linux does: JoyFeedbackArray
/// on another topic) gets the input-lost pattern, pulse by pulse and each pulse ended by a 0, once
/// the /joy publisher goes silent.
#[test]
fn cues_rumble_the_pad_through_the_joy_nodes_feedback_topic() {
    if !inside_netns("cues_rumble_the_pad_through_the_joy_nodes_feedback_topic") {
        return;
    }
    let domain = 47;
    let sub_script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/joy_feedback_sub.py");
    let want =
        untether::teleop::cues::one_motor_steps(untether::teleop::cues::Cue::InputStale.pattern());
    for (ty, topic) in [
        ("JoyFeedback", "/mobile_base/joy/set_feedback"),
        ("JoyFeedbackArray", "/pad/set_feedback"),
    ] {
        let fake = Peer::fake(domain, &["--cameras", "none"]);
        let sub = Peer::start(
            &sub_script,
            "feedback",
            domain,
            &["--type", ty, "--topic", topic],
        );
        let cfg = ros_config_file(domain, true, false);
        let text = std::fs::read_to_string(&cfg).unwrap();
        let text = text
            .replace(
                "feedback_topic = \"/mobile_base/joy/set_feedback\"",
                &format!("feedback_topic = \"{topic}\""),
            )
            .replace(
                "feedback_type = \"JoyFeedback\"",
                &format!("feedback_type = \"{ty}\""),
            );
        assert!(text.contains(&format!("feedback_type = \"{ty}\"")));
        write(&cfg, &text);
        let joy_script = log_path("joy_script", domain);
        write(
            &joy_script,
            &Script::new()
                .axis(0.5, "left_x", 0.0)
                .event(2.0, "disconnect")
                .text(),
        );
        let joy_log = log_path("joy", domain);
        let mut joy = Command::new(python())
            .arg(kit().join("joy_pub.py"))
            .arg(&joy_script)
            .args(["--domain-id", &domain.to_string()])
            .args(["--linger", "3", "--wait-timeout", "30"])
            .arg("--log")
            .arg(&joy_log)
            .stdout(Stdio::null())
            .spawn()
            .unwrap();
        let s = headless_on(
            domain,
            &cfg,
            &Script::new().event(0.0, "disconnect").end(7.0).text(),
            &[],
        );
        assert!(joy.wait().unwrap().success());
        assert!(s.status.success(), "exit {:?}: {}", s.status, s.stderr);
        fake.stop();
        let got = sub.stop();
        let last_joy = read_log(&joy_log)
            .iter()
            .filter(|r| r.get("pub").is_some())
            .filter_map(|r| r["wall"].as_f64())
            .fold(0.0, f64::max);
        assert!(last_joy > 0.0, "joy_pub published nothing");
        // (wall, intensity) of every rumble message after the pad was lost.
        let after: Vec<(f64, f64)> = got
            .iter()
            .filter(|r| r["wall"].as_f64().unwrap() > last_joy)
            .map(|r| {
                let f = r["feedback"].as_array().unwrap();
                assert_eq!(f.len(), 1, "{ty}: one rumble entry per message: {r}");
                assert_eq!(f[0]["type"], 1, "{ty}: TYPE_RUMBLE: {r}");
                assert_eq!(f[0]["id"], 0, "{ty}: the joy node's one rumble id: {r}");
                (
                    r["wall"].as_f64().unwrap(),
                    f[0]["intensity"].as_f64().unwrap(),
                )
            })
            .collect();
        eprintln!("{ty} on {topic}: {after:?}");
        assert!(
            after.len() >= want.len(),
            "{ty}: {} feedback messages after the pad was lost, want the {}-step input-lost pattern",
            after.len(),
            want.len()
        );
        let first = &after[..want.len()];
        for (i, ((_, got), (want_i, _))) in first.iter().zip(&want).enumerate() {
            assert!(
                (got - f64::from(*want_i)).abs() < 1e-6,
                "{ty}: step {i}: intensity {got}, want {want_i}"
            );
        }
        // Each pulse lasts about its on-time, and the whole pattern is short. Measured at the
        // subscriber: a late delivery of one step (a busy machine) shortens the next by as much, so
        // the bound allows 20 ms of delivery jitter.
        for (i, w) in first.windows(2).enumerate() {
            let held_ms = (w[1].0 - w[0].0) * 1e3;
            assert!(
                held_ms >= f64::from(want[i].1) - 20.0,
                "{ty}: step {i} held {held_ms:.1} ms, want {} ms",
                want[i].1
            );
        }
        let cue_delay = first[0].0 - last_joy;
        let span = first[want.len() - 1].0 - first[0].0;
        eprintln!(
            "{ty}: last /joy -> first rumble {:.0} ms, pattern {:.0} ms",
            cue_delay * 1e3,
            span * 1e3
        );
        assert!(cue_delay < 1.0, "{ty}: the cue came {cue_delay:.2} s late");
        assert!(span < 1.0, "{ty}: the pattern took {span:.2} s");
    }
}

/// (b) Paused joint_states during a drive (the fake frozen): the console says the robot is stale,
/// the commands hold and the base command is zero from 200 ms on.
#[test]
fn paused_joint_states_hold_the_console() {
    if !inside_netns("paused_joint_states_hold_the_console") {
        return;
    }
    let fake = Peer::fake(33, &["--cameras", "none"]);
    let pid = fake.child.id();
    let fake_log = fake.log.clone();
    let pauser = std::thread::spawn(move || {
        // Freeze the fake for 0.8 s once the base has been driven for 1.5 s.
        let driving = Instant::now();
        while driving.elapsed() < Duration::from_secs(20) {
            let text = std::fs::read_to_string(&fake_log).unwrap_or_default();
            let moving = text
                .lines()
                .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
                .any(|r| {
                    r["topic"] == "/mobile_base/cmd_vel"
                        && r["msg"]["linear"]["x"].as_f64().is_some_and(|v| v > 0.01)
                });
            if moving {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(1500));
        let t = wall();
        // SAFETY: kill(2) on the fake's pid (our child); no memory is involved.
        assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGSTOP) }, 0);
        std::thread::sleep(Duration::from_millis(800));
        let resumed = wall();
        assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGCONT) }, 0);
        (t, resumed)
    });
    let s = headless(
        33,
        false,
        false,
        &Script::new()
            .press(0.5, "l2")
            .axis(0.5, "right_y", 1.0)
            .axis(0.5, "left_y", 1.0)
            .end(7.0)
            .text(),
    );
    let (paused, resumed) = pauser.join().unwrap();
    let log = fake.stop();
    assert!(s.status.success(), "exit {:?}: {}", s.status, s.stderr);
    let stale_msg = s.trace.iter().find(|r| {
        r["message"]
            .as_str()
            .is_some_and(|m| m.contains("ROBOT STALE"))
    });
    assert!(stale_msg.is_some(), "no stale message in the trace");
    assert!(
        s.trace.iter().any(|r| r["message"]
            .as_str()
            .is_some_and(|m| m.contains("fresh again"))),
        "no recovery message"
    );
    // Ticks while stale: base command zero and the commanded joints frozen.
    let lines: Vec<&serde_json::Value> =
        s.trace.iter().filter(|r| r.get("tick").is_some()).collect();
    let stale_t = stale_msg.unwrap()["t"].as_f64().unwrap();
    let held: Vec<&&serde_json::Value> = lines
        .iter()
        .filter(|r| {
            let t = r["t"].as_f64().unwrap();
            t >= stale_t && t < stale_t + 0.5
        })
        .collect();
    assert!(held.len() >= 20);
    assert!(
        held.iter().all(|r| r["base"]["v"].as_f64() == Some(0.0)),
        "base not zero while stale"
    );
    let q0 = &held[0]["arms"]["left"]["q"];
    assert!(
        held.iter().all(|r| &r["arms"]["left"]["q"] == q0),
        "left arm moved while stale"
    );
    // Moving before the pause.
    let before: Vec<f64> = lines
        .iter()
        .filter(|r| {
            r["t"].as_f64().unwrap() < stale_t - 0.5 && r["t"].as_f64().unwrap() > stale_t - 1.5
        })
        .map(|r| r["base"]["v"].as_f64().unwrap())
        .collect();
    assert!(
        before.iter().all(|v| *v > 0.01),
        "base not driving before the pause: {before:?}"
    );
    // By then the silence has been seen (see below).
    const SEEN_S: f64 = 0.4;
    // What the base gets when the fake runs again: the first twist it receives after the resume
    // that was sent once the silence had been seen (the 200 ms threshold plus a poll, 222-245 ms on a
    // quiet machine; 400 ms leaves room for a loaded one, inside the 800 ms pause) is a stale-window
    // zero still queued, or — keep-last 1 keeps only the newest sample, and our node may see the
    // fake's fresh joint_states first — the ramp starting again from zero: never the pre-pause speed.
    // It always exists (the session goes on).
    let first_after = records(&log, "/mobile_base/cmd_vel")
        .find(|r| {
            r["wall"].as_f64().unwrap() > resumed && r["src"].as_f64().unwrap() > paused + SEEN_S
        })
        .expect("no twist reached the fake after the resume");
    let v_first = first_after["msg"]["linear"]["x"].as_f64().unwrap();
    // accel_linear 0.15 m/s² · 20 ms = 0.003 m/s per tick: five ticks of ramp at most.
    let pre_pause = before.iter().cloned().fold(0.0, f64::max);
    assert!(
        (0.0..=0.015).contains(&v_first) && v_first < pre_pause / 5.0,
        "the base got {first_after} when it ran again (before the pause: {pre_pause} m/s)"
    );
    // And none of the twists sent while stale that did arrive moves the base.
    assert!(records(&log, "/mobile_base/cmd_vel")
        .filter(|r| {
            let src = r["src"].as_f64().unwrap();
            src > paused + SEEN_S && src < resumed
        })
        .all(|r| r["msg"]["linear"]["x"].as_f64() == Some(0.0)));
}

/// (c) A take recorded on --robot ros2 from the fake robot's three cameras (and its joints) passes
/// the real lerobot validator. Recorded inside the namespace, validated outside (offline).
#[test]
fn a_take_from_the_fake_cameras_passes_the_lerobot_validator() {
    let name = "a_take_from_the_fake_cameras_passes_the_lerobot_validator";
    let dir = std::env::var("UNTETHER_ROS_TAKE_DIR").unwrap_or_else(|_| {
        std::env::temp_dir()
            .join(format!("untether_ros_take_{}", std::process::id()))
            .display()
            .to_string()
    });
    if !inside_netns_with(name, &[("UNTETHER_ROS_TAKE_DIR", &dir)]) {
        support::validate_with_lerobot(std::path::Path::new(&dir));
        let _ = std::fs::remove_dir_all(&dir);
        return;
    }
    let _ = std::fs::remove_dir_all(&dir);
    let fake = Peer::fake(34, &["--image-size", "160x120"]);
    let s = headless_with(
        34,
        false,
        true,
        &Script::new()
            .tap(0.5, "circle", 0.1)
            .axis(0.7, "left_y", 1.0)
            .tap(3.5, "circle", 0.1)
            .end(4.5)
            .text(),
        &[
            std::ffi::OsStr::new("--dataset"),
            std::ffi::OsStr::new(&dir),
            std::ffi::OsStr::new("--task"),
            std::ffi::OsStr::new("reach forward"),
        ],
    );
    fake.stop();
    assert!(s.status.success(), "exit {:?}: {}", s.status, s.stderr);
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{dir}/meta/info.json")).unwrap())
            .unwrap();
    assert_eq!(info["total_episodes"], 1, "{info}");
    let frames = info["total_frames"].as_u64().unwrap();
    // 150 ticks; on a busy machine the recorder drops whole ticks rather than wait (by design: the
    // loop never waits on it), so fewer frames are allowed, each one complete.
    assert!(
        (100..=160).contains(&frames),
        "{frames} frames for a 3 s take"
    );
    for cam in ["cam_high", "cam_left_wrist", "cam_right_wrist"] {
        let key = format!("observation.images.{cam}");
        let f = &info["features"][&key];
        assert_eq!(f["shape"][0], 120, "{key}: {f}");
        assert_eq!(f["shape"][1], 160, "{key}: {f}");
    }
}

// ---------------------------------------------------------------- tracker scripts vs pose_pub.py

impl Peer {
    /// Waits (up to 30 s) for a peer that ends by itself (pose_pub at its script's end); its log.
    fn wait_exit(mut self) -> Vec<serde_json::Value> {
        let status = support::wait_until(
            "the peer to exit",
            Duration::from_secs(30),
            Duration::from_millis(10),
            || self.child.try_wait().unwrap(),
        );
        assert!(status.success(), "exit {status:?}");
        read_log(&self.log)
    }
}

/// One script, played by the real `pose_pub.py --noise 0` and by our headless playback, gives the same
/// poses: keyframes (position and a slerp the short way round), a lost gap, a bit-identical freeze
/// and a hemisphere flip. pose_pub samples at its loop time `now`, which its log does not hold: its
/// loop iteration k (one line per sensor not lost, in sorted name order) ran at some `now` after the
/// last record of iteration k − 1 and before the first record of iteration k, so each iteration
/// must match our model (flags folded up to t, then the scripted pose, flipped or frozen) at one t
/// of that window, within 1e-4.
#[test]
fn tracker_script_plays_like_pose_pub() {
    use untether::input::script::sensors::{flip, TrackerPlayer, TrackerScript};
    use untether::input::tracker::HealthConfig;
    use untether::teleop::SensorRole;
    if !inside_netns("tracker_script_plays_like_pose_pub") {
        return;
    }
    let text = r#"
# right_index moves and turns (45° about z, then on to 90° given as −q: slerp the short way), is lost
# from 1.2 to 1.5 s; foot stands still, freezes at 0.3 s, moves from 0.6 s, thaws at 1.0 s, flips 1.2–1.5 s
{"t":0.0,"sensor":"right_index","p":[0.30,-0.20,1.10],"q":[0,0,0,1]}
{"t":1.0,"sensor":"right_index","p":[0.40,-0.10,1.00],"q":[0,0,0.3826834323650898,0.9238795325112867]}
{"t":1.9,"sensor":"right_index","p":[0.35,-0.10,0.90],"q":[0,0,-0.7071067811865476,-0.7071067811865476]}
{"t":1.2,"sensor":"right_index","lost":true}
{"t":1.5,"sensor":"right_index","found":true}
{"t":0.0,"sensor":"foot","p":[0.10,0.20,0.30],"q":[0.1,0.2,0.3,0.9273618495495703]}
{"t":0.6,"sensor":"foot","p":[0.10,0.20,0.30],"q":[0.1,0.2,0.3,0.9273618495495703]}
{"t":1.8,"sensor":"foot","p":[0.20,0.25,0.40],"q":[0,0,0,1]}
{"t":0.3,"sensor":"foot","freeze":true}
{"t":1.0,"sensor":"foot","freeze":false}
{"t":1.2,"sensor":"foot","flip":true}
{"t":1.5,"sensor":"foot","flip":false}
{"t":2.0,"end":true}
"#;
    let path = log_path("tracker_script", 41).with_extension("script.jsonl");
    write(&path, text);
    let parsed = untether::input::script::parse_script_file(text, "s").unwrap();
    let script: TrackerScript = parsed.tracker;
    let (ri, foot) = (SensorRole::RightIndex, SensorRole::Foot);

    // Our playback at 120 Hz, without noise.
    let mut ours = TrackerPlayer::new(script.clone(), HealthConfig::default()).with_noise(0.0);
    let mut our_samples = Vec::new();
    while ours.next_t() < 2.0 {
        our_samples.push(ours.next_sample());
    }
    let our_frozen: Vec<_> = our_samples
        .iter()
        .filter(|(t, _)| (0.3..1.0).contains(t))
        .map(|(_, o)| o[foot.index()].unwrap())
        .collect();
    assert_eq!(our_frozen.len(), 84);
    assert!(
        our_frozen.iter().all(|f| *f == our_frozen[0]),
        "bit-identical"
    );
    let our_gap: Vec<f64> = our_samples
        .iter()
        .filter(|(_, o)| o[ri.index()].is_none())
        .map(|(t, _)| *t)
        .collect();
    assert_eq!(our_gap.len(), 36, "1.2 ≤ t < 1.5");
    assert!(our_gap.iter().all(|t| (1.2..1.5).contains(t)));

    // What a sensor publishes at t in our reading of the script (the frozen pose: ours).
    let model = |role: SensorRole, t: f64| -> Option<([f64; 3], [f64; 4])> {
        let f = script.flags_at(role, t);
        if f.lost {
            return None;
        }
        if f.frozen && role == foot {
            return Some(our_frozen[0]);
        }
        let pose = script.sample(role, t)?;
        Some(if f.flipped { flip(pose) } else { pose })
    };

    let peer = Peer::start(
        &kit().join("pose_pub.py"),
        "pose_pub",
        41,
        &[path.to_str().unwrap(), "--no-wait", "--noise", "0"],
    );
    let log = peer.wait_exit();
    let start = log
        .iter()
        .find(|r| r["event"] == "start")
        .and_then(|r| r["mono"].as_f64())
        .expect("a start record");
    // Iterations: each starts at a script event or a foot line (foot always publishes, first by name).
    struct Iter {
        lo: f64,
        hi: f64,
        lines: Vec<(SensorRole, [f64; 3], [f64; 4])>,
    }
    let mut iters: Vec<Iter> = Vec::new();
    // The record before this one (its mono), and whether it was a script event.
    let (mut last_mono, mut after_script) = (start, false);
    for r in &log {
        let Some(mono) = r["mono"].as_f64() else {
            continue;
        };
        let t = mono - start;
        let script_event = r["event"] == "script";
        if (script_event || r["topic"] == "/tracker/foot/pose") && !after_script {
            iters.push(Iter {
                lo: last_mono - start,
                hi: t,
                lines: Vec::new(),
            });
        }
        if let Some(topic) = r["topic"].as_str() {
            let name = topic
                .trim_start_matches("/tracker/")
                .trim_end_matches("/pose");
            let role = SensorRole::from_name(name).unwrap();
            let it = iters.last_mut().expect("foot publishes first");
            it.lines.push((
                role,
                floats(&r["p"]).try_into().unwrap(),
                floats(&r["q"]).try_into().unwrap(),
            ));
        }
        after_script = script_event;
        last_mono = mono;
    }
    assert!(
        iters.len() > 180,
        "about 240 iterations in 2 s, got {}",
        iters.len()
    );

    let matches = |it: &Iter, t: f64| -> bool {
        [foot, ri].iter().all(|&role| {
            let got = it.lines.iter().find(|l| l.0 == role);
            match (model(role, t), got) {
                (None, None) => true,
                (Some((p, q)), Some((_, gp, gq))) => near(&p, gp, 1e-4) && near(&q, gq, 1e-4),
                _ => false,
            }
        })
    };
    let (mut frozen_lines, mut flipped_lines, mut lost_iters) = (Vec::new(), 0, 0);
    let mut widest = 0.0f64;
    for it in &iters {
        let n = 200;
        let ok = (0..=n).any(|i| matches(it, it.lo + (it.hi - it.lo) * i as f64 / n as f64));
        assert!(
            ok,
            "pose_pub at t in [{:.4}, {:.4}] published {:?}; ours: foot {:?}, right_index {:?}",
            it.lo,
            it.hi,
            it.lines,
            model(foot, it.hi),
            model(ri, it.hi)
        );
        if !it.lines.iter().any(|l| l.0 == ri) {
            lost_iters += 1;
        }
        for (role, p, q) in &it.lines {
            let plain = script.sample(*role, it.hi).unwrap();
            if *role == foot && it.lo > 0.31 && it.hi < 0.99 {
                frozen_lines.push((*p, *q));
                if it.lo > 0.7 {
                    assert!(
                        !near(&plain.0, p, 1e-3),
                        "the foot moves on, the freeze holds"
                    );
                }
            }
            if *role == foot && it.lo > 1.21 && it.hi < 1.49 {
                assert!(p[2] < -0.3, "z negated while flipped: {p:?}");
                assert!((p[2] + plain.0[2]).abs() < 2e-3 && (q[0] + plain.1[0]).abs() < 2e-3);
                flipped_lines += 1;
            }
            widest = widest.max(it.hi - it.lo);
        }
    }
    // The freeze is bit-identical in pose_pub too (and equal to ours, checked above within 1e-4).
    assert!(
        frozen_lines.len() > 60,
        "{} frozen lines",
        frozen_lines.len()
    );
    assert!(frozen_lines.iter().all(|f| *f == frozen_lines[0]));
    assert!(flipped_lines > 25, "{flipped_lines} flipped lines");
    // The same lost gap: 0.3 s, 36 samples at 120 Hz (pose_pub's loop may lose a tick or two).
    assert!(
        (30..=37).contains(&lost_iters),
        "{lost_iters} iterations without right_index"
    );
    eprintln!(
        "pose_pub: {} iterations (widest window {:.2} ms), {} frozen, {flipped_lines} flipped, {lost_iters} without right_index",
        iters.len(),
        widest * 1e3,
        frozen_lines.len()
    );
    let _ = std::fs::remove_file(&path);
}

// ---------------------------------------------------------------------------------------------
// The tracker source: geometry_msgs/PoseStamped per sensor role from the kit's pose_pub.py.

use untether::input::tracker::HealthConfig;
use untether::input::InputDevice;
use untether::robot::ros2::tracker::TrackerDevice;
use untether::teleop::{SensorRole, SensorState, TrackerSnapshot};

const HANDS: [SensorRole; 4] = [
    SensorRole::LeftIndex,
    SensorRole::LeftThumb,
    SensorRole::RightIndex,
    SensorRole::RightThumb,
];

impl Peer {
    /// `pose_pub.py SCRIPT` with `extra` options (it starts once our subscription matched).
    fn pose_pub(domain: u16, script: &std::path::Path, extra: &[&str]) -> Peer {
        let mut args = vec![script.to_str().unwrap()];
        args.extend_from_slice(extra);
        Peer::start(&kit().join("pose_pub.py"), "pose", domain, &args)
    }
    /// Waits (up to 30 s) for a peer that ends by itself; asserts exit 0 and returns its log.
    fn finish(mut self) -> Vec<serde_json::Value> {
        let status = support::wait_until(
            "the peer to exit",
            Duration::from_secs(30),
            Duration::from_millis(20),
            || self.child.try_wait().unwrap(),
        );
        assert!(status.success(), "{status}");
        read_log(&self.log)
    }
}

/// One snapshot poll: our wall clock, then per role (state, count, p, receipt wall time).
struct Poll {
    wall: f64,
    sensors: Vec<(SensorRole, SensorState, u64, [f64; 3], f64, f64)>,
}

fn poll(dev: &mut TrackerDevice) -> Poll {
    let snap: TrackerSnapshot = dev.snapshot(0.0).tracker.expect("a tracker snapshot");
    let wall = wall();
    let sensors = HANDS
        .iter()
        .map(|&r| {
            let x = snap.get(r).expect("configured role");
            (r, x.state, x.count, x.p, wall - x.age, x.rate_hz)
        })
        .collect();
    Poll { wall, sensors }
}

fn topic_of(role: SensorRole) -> String {
    format!("/tracker/{}/pose", role.name())
}

/// pose_pub's published positions per topic: exact p (bits) -> (publish wall time, how many times
/// it was published: a frozen sensor repeats one pose, whose publish time is then ambiguous).
type Published = std::collections::HashMap<(String, [u64; 3]), (f64, u32)>;

fn published(log: &[serde_json::Value]) -> Published {
    let mut out = Published::new();
    for r in log.iter().filter(|r| r.get("p").is_some()) {
        let p = floats(&r["p"]);
        let key = [p[0].to_bits(), p[1].to_bits(), p[2].to_bits()];
        let e = out
            .entry((r["topic"].as_str().unwrap().to_string(), key))
            .or_insert((r["wall"].as_f64().unwrap(), 0));
        e.1 += 1;
    }
    out
}

/// The wall time of pose_pub's script event for `role` of `kind` (lost, found, freeze, flip) and `on`.
fn event_wall(log: &[serde_json::Value], role: SensorRole, kind: &str, on: bool) -> f64 {
    log.iter()
        .find(|r| {
            r["event"] == "script"
                && r["action"]["kind"] == kind
                && r["action"]["sensor"] == role.name()
                && r["action"]["on"] == on
        })
        .unwrap_or_else(|| panic!("no {kind} {on} event for {}", role.name()))["wall"]
        .as_f64()
        .unwrap()
}

fn quantile_of(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// pose_pub plays four hand sensors at 120 Hz (best effort, the default): every role arrives at
/// ≈ 120 Hz with exactly the published positions; a lost sensor is stale within 150 ms (+ one poll)
/// of its last message and lost after 1 s, then ok again when found; a frozen one is frozen, a
/// flipped one flipped. Also measures publish → receipt latency.
#[test]
fn tracker_poses_arrive_with_rate_values_and_health() {
    if !inside_netns("tracker_poses_arrive_with_rate_values_and_health") {
        return;
    }
    let domain = 41;
    let script = log_path("pose_script", domain);
    write(
        &script,
        r#"{"t":0.0,"sensor":"left_index","p":[0.30,0.20,1.00],"q":[0,0,0,1]}
{"t":0.0,"sensor":"left_thumb","p":[0.32,0.22,0.98],"q":[0,0,0,1]}
{"t":0.0,"sensor":"right_index","p":[0.3,-0.2,1.1],"q":[0,0,0,1]}
{"t":0.0,"sensor":"right_thumb","p":[0.32,-0.22,1.08],"q":[0,0,0,1]}
{"t":7.5,"sensor":"right_index","p":[0.4,-0.1,1.0],"q":[0,0,0.3826834,0.9238795]}
{"t":2.0,"sensor":"right_index","lost":true}
{"t":3.5,"sensor":"right_index","found":true}
{"t":4.0,"sensor":"left_index","freeze":true}
{"t":5.0,"sensor":"left_index","freeze":false}
{"t":5.5,"sensor":"left_thumb","flip":true}
{"t":6.5,"sensor":"left_thumb","flip":false}
{"t":7.5,"end":true}
"#,
    );
    let mut dev = TrackerDevice::start(&config(domain), HealthConfig::default())
        .expect("start the tracker node");
    let mut pubr = Peer::pose_pub(domain, &script, &[]);
    let mut polls = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(40);
    // Poll about every millisecond until pose_pub has played its script and exited.
    while Instant::now() < deadline && pubr.child.try_wait().unwrap().is_none() {
        polls.push(poll(&mut dev));
        std::thread::sleep(Duration::from_millis(1));
    }
    let log = pubr.finish();
    let start = log.iter().find(|r| r["event"] == "start").unwrap()["wall"]
        .as_f64()
        .unwrap();
    let pubs = published(&log);
    let last = polls.last().unwrap();
    eprintln!("{}", dev.status().detail);

    // Every role seen, and (nearly) every message: loopback best effort drops next to nothing.
    for (i, &r) in HANDS.iter().enumerate() {
        let sent = records(&log, &topic_of(r)).count() as u64;
        let got = last.sensors[i].2;
        eprintln!("{}: received {got} of {sent}", r.name());
        assert!(
            got > 0 && got * 100 >= sent * 95,
            "{}: {got} of {sent}",
            r.name()
        );
    }

    // Rate ≈ 120 Hz (±15 %) in steady state (1.2 .. 1.9 s into the script, every role publishing).
    for (i, &r) in HANDS.iter().enumerate() {
        let mut rates: Vec<f64> = polls
            .iter()
            .filter(|p| p.wall > start + 1.2 && p.wall < start + 1.9)
            .map(|p| p.sensors[i].5)
            .collect();
        assert!(!rates.is_empty());
        let median = quantile_of(&mut rates, 0.5);
        assert!((median - 120.0).abs() <= 18.0, "{}: {median} Hz", r.name());
    }

    // Every position we saw is one pose_pub published on that role's topic, bit for bit; and the
    // delivery latency (publish wall → receipt wall) of each distinct sample seen.
    let mut latencies = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for p in &polls {
        for &(r, _, count, pos, receipt, _) in &p.sensors {
            if count == 0 || !seen.insert((r, count)) {
                continue;
            }
            let key = (topic_of(r), pos.map(f64::to_bits));
            let &(sent, times) = pubs
                .get(&key)
                .unwrap_or_else(|| panic!("{}: {pos:?} was never published", r.name()));
            if times == 1 {
                latencies.push(receipt - sent);
            }
        }
    }
    let n = latencies.len();
    let median = quantile_of(&mut latencies, 0.5);
    let p99 = quantile_of(&mut latencies, 0.99);
    let worst = latencies.last().copied().unwrap();
    eprintln!(
        "tracker latency publish -> receipt over {n} samples: min {:.3} ms, median {:.3} ms, p99 {:.3} ms, worst {:.3} ms",
        latencies[0] * 1e3,
        median * 1e3,
        p99 * 1e3,
        worst * 1e3
    );
    assert!(n > 1000, "{n} samples matched");
    assert!(median < 0.01, "median latency {median} s");

    // States of one role over time: (poll wall, state).
    let states = |r: SensorRole| -> Vec<(f64, SensorState)> {
        let i = HANDS.iter().position(|&h| h == r).unwrap();
        polls.iter().map(|p| (p.wall, p.sensors[i].1)).collect()
    };
    // The first poll after `from` in state `s`, and the poll before it.
    let first = |v: &[(f64, SensorState)], from: f64, s: SensorState| -> (f64, f64) {
        let k = v
            .iter()
            .position(|&(w, st)| w > from && st == s)
            .unwrap_or_else(|| panic!("never {s:?} after {from}"));
        (v[k].0, v[k.saturating_sub(1)].0)
    };

    // Lost: stale within 150 ms of the last message (+ one poll), lost after 1 s, ok when found.
    let ri = states(SensorRole::RightIndex);
    let lost_at = event_wall(&log, SensorRole::RightIndex, "lost", true);
    let last_msg = records(&log, &topic_of(SensorRole::RightIndex))
        .map(|r| r["wall"].as_f64().unwrap())
        .filter(|&w| w < lost_at)
        .fold(f64::MIN, f64::max);
    let (stale, before) = first(&ri, lost_at, SensorState::Stale);
    let poll_gap = stale - before;
    eprintln!(
        "right_index: stale {:.1} ms after its last message (poll gap {:.1} ms)",
        (stale - last_msg) * 1e3,
        poll_gap * 1e3
    );
    assert!(stale - last_msg >= 0.150, "stale too early");
    assert!(
        stale - last_msg <= 0.150 + poll_gap + 0.005,
        "stale {} s after the last message",
        stale - last_msg
    );
    let (lost, before) = first(&ri, lost_at, SensorState::Lost);
    assert!(lost - last_msg >= 1.0, "lost too early");
    assert!(lost - last_msg <= 1.0 + (lost - before) + 0.005);
    assert!(
        ri.iter()
            .filter(|&&(w, _)| w > stale && w < lost)
            .all(|&(_, s)| s == SensorState::Stale),
        "stale until lost"
    );
    let found = event_wall(&log, SensorRole::RightIndex, "found", true);
    first(&ri, found, SensorState::Ok);

    // Freeze: bit-identical samples → frozen within 12 samples (+ slack), ok after.
    let li = states(SensorRole::LeftIndex);
    let freeze = event_wall(&log, SensorRole::LeftIndex, "freeze", true);
    let (frozen, _) = first(&li, freeze, SensorState::Frozen);
    assert!(frozen - freeze < 0.3, "frozen after {} s", frozen - freeze);
    assert!(li
        .iter()
        .filter(|&&(w, _)| w < freeze)
        .all(|&(_, s)| s != SensorState::Frozen));
    first(
        &li,
        event_wall(&log, SensorRole::LeftIndex, "freeze", false),
        SensorState::Ok,
    );

    // Flip: the hemisphere flip is flipped at once, and ok after the flip back.
    let lt = states(SensorRole::LeftThumb);
    let flip = event_wall(&log, SensorRole::LeftThumb, "flip", true);
    let (flipped, _) = first(&lt, flip, SensorState::Flipped);
    assert!(flipped - flip < 0.1, "flipped after {} s", flipped - flip);
    assert!(lt
        .iter()
        .filter(|&&(w, _)| w < flip)
        .all(|&(_, s)| s != SensorState::Flipped));
    first(
        &lt,
        event_wall(&log, SensorRole::LeftThumb, "flip", false),
        SensorState::Ok,
    );

    // The other right-hand sensor stays ok meanwhile (the faults are per sensor).
    let rt = states(SensorRole::RightThumb);
    let window: Vec<_> = rt
        .iter()
        .filter(|&&(w, _)| w > start + 1.0 && w < lost_at + 3.0)
        .collect();
    let ok = window
        .iter()
        .filter(|&&&(_, s)| s == SensorState::Ok)
        .count();
    assert!(
        ok * 100 >= window.len() * 98,
        "right_thumb ok in {ok} of {} polls",
        window.len()
    );
}

/// With `--robot ros2` the tracker rides on the robot's node: a reliable-QoS publisher
/// (`pose_pub --qos reliable`) is matched by our best-effort reader and every role arrives with the
/// published values.
#[test]
fn tracker_on_the_robot_node_receives_a_reliable_publisher() {
    if !inside_netns("tracker_on_the_robot_node_receives_a_reliable_publisher") {
        return;
    }
    let domain = 42;
    let fake = Peer::fake(domain, &["--cameras", "none"]);
    let robot = Ros2Robot::connect_with_tracker(
        config_no_cameras(domain),
        limits(),
        Some(HealthConfig::default()),
        &mut |p| eprintln!("{}", p.line()),
    )
    .expect("connect to fake_aloha");
    let mut dev = robot.tracker_device().expect("a tracker device");
    let script = log_path("pose_script", domain);
    write(
        &script,
        r#"{"t":0.0,"sensor":"left_index","p":[0.30,0.20,1.00]}
{"t":0.0,"sensor":"left_thumb","p":[0.32,0.22,0.98]}
{"t":0.0,"sensor":"right_index","p":[0.3,-0.2,1.1]}
{"t":0.0,"sensor":"right_thumb","p":[0.32,-0.22,1.08]}
{"t":1.5,"end":true}
"#,
    );
    let mut pubr = Peer::pose_pub(domain, &script, &["--qos", "reliable"]);
    let mut polls = Vec::new();
    support::wait_until(
        "pose_pub to play its script",
        Duration::from_secs(30),
        Duration::from_millis(2),
        || {
            polls.push(poll(&mut dev));
            pubr.child.try_wait().unwrap().map(|_| ())
        },
    );
    let log = pubr.finish();
    let pubs = published(&log);
    assert!(log
        .iter()
        .any(|r| r["event"] == "start" && r["subscribers"].as_u64().unwrap_or(0) > 0));
    for (i, &r) in HANDS.iter().enumerate() {
        let sent = records(&log, &topic_of(r)).count() as u64;
        let got = polls.last().unwrap().sensors[i].2;
        eprintln!(
            "{}: received {got} of {sent} (reliable publisher)",
            r.name()
        );
        assert!(got * 100 >= sent * 90, "{}: {got} of {sent}", r.name());
        assert!(polls.iter().any(|p| p.sensors[i].1 == SensorState::Ok));
        for p in &polls {
            let (_, _, count, pos, ..) = p.sensors[i];
            if count > 0 {
                assert!(pubs.contains_key(&(topic_of(r), pos.map(f64::to_bits))));
            }
        }
    }
    let st = dev.status();
    assert!(st.detail.starts_with("trackers "), "{st:?}");
    drop(robot);
    fake.stop();
}

/// Issue 11, the real peer end to end: `pose_pub.py` (rclpy) publishes a scripted right hand as
/// PoseStamped, untether on `--robot ros2 --input tracker` (R1, the clutch, held from the headless
/// script) drives the fake robot with it: no jump on engage, the EE follows the hand's steps (±4 cm
/// in x) in the commands rclpy receives, and the latency from a tracker message to the first joint
/// command that follows it is measured (pose_pub's publish wall time → the fake's receipt wall time).
#[test]
fn a_pose_pub_hand_trace_drives_the_fake_robot_through_the_clutch() {
    if !inside_netns("a_pose_pub_hand_trace_drives_the_fake_robot_through_the_clutch") {
        return;
    }
    let model = untether::kinematics::ArmModel::vx300s();
    let fk_x = |q: &[f64]| model.fk(&nalgebra::Vector6::from_column_slice(&q[..6]))[(0, 3)];
    let fake = Peer::fake(45, &["--cameras", "none"]);
    // The hand: still, then steps of +4 cm / −4 cm in x every 1.5 s from 5 s (pose_pub's clock
    // starts when our subscription matched, before untether's loop runs).
    let mut lines = Vec::new();
    let mut key = |t: f64, x: f64| {
        for (role, dy) in [("index", 0.03), ("thumb", -0.03)] {
            lines.push(format!(
                "{{\"t\":{t:.3},\"sensor\":\"right_{role}\",\"p\":[{x},{},1.1],\"q\":[0,0,0,1]}}",
                -0.2 + dy
            ));
        }
    };
    key(0.0, 0.30);
    let steps = [0.34, 0.30, 0.34, 0.30, 0.34];
    let mut x = 0.30;
    for (i, &to) in steps.iter().enumerate() {
        let t = 5.0 + 1.5 * i as f64;
        key(t, x);
        key(t + 0.005, to);
        x = to;
    }
    lines.push("{\"t\":13.5,\"end\":true}".into());
    let hand = log_path("hand", 45).with_extension("jsonl");
    write(&hand, &(lines.join("\n") + "\n"));
    let pose = Peer::pose_pub(45, &hand, &[]);
    let s = headless_with(
        45,
        false,
        false,
        &Script::new().press(0.5, "r1").end(15.0).text(),
        &["--input".as_ref(), "tracker".as_ref()],
    );
    let plog = pose.finish();
    let log = fake.stop();
    assert!(s.status.success(), "exit {:?}: {}", s.status, s.stderr);
    let ticks: Vec<&serde_json::Value> =
        s.trace.iter().filter(|r| r.get("tick").is_some()).collect();
    assert!(
        ticks.iter().any(|t| t["arms"]["right"]["clutch"] == true),
        "never engaged"
    );
    assert!(ticks.iter().all(|t| t["input"] == "tracker"));
    // The commands rclpy received for the right arm, with its receipt wall time.
    let cmds: Vec<(f64, Vec<f64>)> = records(&log, "/follower_right/commands/joint_group")
        .map(|r| (r["wall"].as_f64().unwrap(), floats(&r["msg"]["cmd"])))
        .collect();
    assert!(cmds.len() > 300, "{} commands", cmds.len());
    let x0 = fk_x(&cmds[0].1);
    // The steps as published: the first message of right_index past each step's midpoint.
    let index_msgs: Vec<(f64, f64)> = plog
        .iter()
        .filter(|r| r["topic"] == "/tracker/right_index/pose")
        .map(|r| (r["wall"].as_f64().unwrap(), r["p"][0].as_f64().unwrap()))
        .collect();
    let mut latencies = Vec::new();
    let mut level = 0.30;
    let mut from = 0;
    for &to in &steps {
        let k = (from..index_msgs.len())
            .find(|&k| (index_msgs[k].1 - level).abs() > 0.02)
            .unwrap_or_else(|| panic!("pose_pub never stepped to {to}"));
        let published = index_msgs[k].0;
        from = k;
        // The EE (FK of what rclpy received) 2 mm toward the step, and where it settles.
        let dir = (to - level).signum();
        let before = cmds
            .iter()
            .rev()
            .find(|c| c.0 < published)
            .map(|c| fk_x(&c.1))
            .expect("a command before the step");
        let reply = cmds
            .iter()
            .find(|c| c.0 > published && (fk_x(&c.1) - before) * dir > 0.002)
            .unwrap_or_else(|| panic!("the arm did not follow the step to {to}"));
        latencies.push(reply.0 - published);
        let settled = cmds
            .iter()
            .rev()
            .find(|c| c.0 > published + 1.0 && c.0 < published + 1.4)
            .map(|c| fk_x(&c.1))
            .expect("commands after the step");
        assert!(
            ((settled - before) - (to - level)).abs() < 0.006,
            "step to {to}: the EE moved {:.4} m for a {:.3} m hand step",
            settled - before,
            to - level
        );
        level = to;
    }
    // Engaged at 0.5 s with the hand still: the EE stays where it was (the sensors' 0.5 mm noise
    // moves it by about that; a 6 cm index-thumb pair turns it by up to ~1°, which is not a jump).
    let engaged = ticks
        .iter()
        .position(|t| t["arms"]["right"]["clutch"] == true)
        .unwrap();
    let ee = |t: &serde_json::Value| {
        let q = floats(&t["arms"]["right"]["q"]);
        let m = model.fk(&nalgebra::Vector6::from_column_slice(&q));
        [m[(0, 3)], m[(1, 3)], m[(2, 3)]]
    };
    let at_engage = ee(ticks[engaged - 1]);
    for t in &ticks[engaged..(engaged + 50).min(ticks.len())] {
        let p = ee(t);
        assert!(
            (0..3).all(|i| (p[i] - at_engage[i]).abs() < 0.003),
            "jump on engage: EE {p:?} vs {at_engage:?}"
        );
    }
    latencies.sort_by(f64::total_cmp);
    eprintln!(
        "tracker message → joint command at the robot: median {:.1} ms, worst {:.1} ms over {} steps (EE from x = {x0:.3})",
        latencies[latencies.len() / 2] * 1e3,
        latencies[latencies.len() - 1] * 1e3,
        latencies.len()
    );
    assert!(
        latencies.iter().all(|l| *l > 0.0 && *l < 0.2),
        "latencies {latencies:?}"
    );
}

/// Issue 12, the real peer: `pose_pub.py` (rclpy) plays a wrist F/T sensor on
/// `/follower_left/ft/wrench` (a 12 N push along the approach axis for 2.5 s) and then a foot double
/// tap on `/tracker/foot/pose`; untether on `--robot ros2 --input tracker` with the operator's saved
/// tap template. The trace shows the force, `force_limited` and the retreat while the push lasts, the
/// commands rclpy receives pull the left EE back along its approach axis, and the tap toggles `mode`
/// to `drive` once.
#[test]
fn pose_pub_plays_a_wrench_and_a_foot_tap_against_the_ros2_robot() {
    if !inside_netns("pose_pub_plays_a_wrench_and_a_foot_tap_against_the_ros2_robot") {
        return;
    }
    use crate::support::foot::{FootGen, Style};
    use untether::input::gesture::TapConfig;
    let style = Style {
        interval_s: 0.25,
        duty: 0.75,
        amp_m: 0.035,
        second_ratio: 0.95,
        pitch_per_m: 7.0,
    };
    let data = log_path("xdg", 46);
    let _ = std::fs::remove_dir_all(&data);
    let ops = data.join("untether/operators");
    std::fs::create_dir_all(&ops).unwrap();
    let tpl = FootGen::new(21)
        .record(style, &TapConfig::default())
        .unwrap();
    write(&ops.join("peer.tap.jsonl"), &tpl.to_json_lines());
    // pose_pub's script: the foot still, the push from 3 to 5.5 s, the tap at 8.5 s.
    let mut g = FootGen::new(22);
    g.stand(8.5);
    let (tap_start, _) = g.double_tap(style);
    g.stand(3.0);
    let mut lines: Vec<String> = g
        .samples()
        .iter()
        .map(|(t, p, q)| {
            format!(
                "{{\"t\":{t:.6},\"sensor\":\"foot\",\"p\":[{:.6},{:.6},{:.6}],\"q\":[{:.7},{:.7},{:.7},{:.7}]}}",
                p[0], p[1], p[2], q[0], q[1], q[2], q[3]
            )
        })
        .collect();
    for (t, fz) in [
        (0.0, 0.0),
        (3.0, 0.0),
        (3.2, -12.0),
        (5.5, -12.0),
        (5.6, 0.0),
    ] {
        lines.push(format!(
            "{{\"t\":{t},\"wrench\":\"/follower_left/ft/wrench\",\"force\":[0,0,{fz}],\"torque\":[0,0,0]}}"
        ));
    }
    lines.push(format!("{{\"t\":{:.3},\"end\":true}}", g.now()));
    let script = log_path("foot_wrench", 46).with_extension("jsonl");
    write(&script, &(lines.join("\n") + "\n"));
    // The ROS config with the foot among the tracker roles.
    let cfg = ros_config_file(46, false, false);
    let text = std::fs::read_to_string(&cfg).unwrap().replace(
        "roles = [\"left_index\", \"left_thumb\", \"right_index\", \"right_thumb\"]",
        "roles = [\"left_index\", \"left_thumb\", \"right_index\", \"right_thumb\", \"foot\"]",
    );
    assert!(text.contains("\"foot\"]"));
    write(&cfg, &text);
    let fake = Peer::fake(46, &["--cameras", "none"]);
    let pose = Peer::pose_pub(46, &script, &[]);
    let trace = log_path("trace", 46);
    let untether_script = log_path("script", 46);
    write(&untether_script, &Script::new().end(g.now() + 2.0).text());
    let out = support::untether_cmd()
        .env("XDG_DATA_HOME", &data)
        .args(["teleop", "--robot", "ros2", "--headless", "--realtime"])
        .args(["--input", "tracker", "--operator", "peer"])
        .arg("--ros-config")
        .arg(&cfg)
        .arg("--script")
        .arg(&untether_script)
        .arg("--trace")
        .arg(&trace)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let plog = pose.finish();
    let log = fake.stop();
    assert!(out.status.success(), "exit {:?}: {stderr}", out.status);
    let trace = read_log(&trace);
    let ticks: Vec<&serde_json::Value> = trace.iter().filter(|r| r.get("tick").is_some()).collect();
    let left = |t: &serde_json::Value| t["arms"]["left"].clone();
    // The force as published reached the core: 12 N at its peak, limited, with a retreat.
    let peak = ticks
        .iter()
        .filter_map(|t| left(t)["force"].as_f64())
        .fold(0.0, f64::max);
    assert!((peak - 12.0).abs() < 0.1, "peak force {peak}");
    assert!(ticks.iter().any(|t| left(t)["force_limited"] == true));
    let retreat = ticks
        .iter()
        .filter_map(|t| left(t)["retreat"].as_f64())
        .fold(0.0, f64::max);
    assert!(retreat > 0.003, "retreat {retreat}");
    // The right arm has a sensor topic but no publisher: no force, never limited.
    assert!(ticks.iter().all(|t| t["arms"]["right"]["force"].is_null()));
    // The commands rclpy received: the left EE moved back along its approach axis.
    let model = untether::kinematics::ArmModel::vx300s();
    let cmds: Vec<Vec<f64>> = records(&log, "/follower_left/commands/joint_group")
        .map(|r| floats(&r["msg"]["cmd"]))
        .collect();
    assert!(cmds.len() > 100, "{} commands", cmds.len());
    let fk = |q: &[f64]| model.fk(&nalgebra::Vector6::from_column_slice(&q[..6]));
    let t0 = fk(&cmds[0]);
    let approach = nalgebra::Vector3::new(t0[(0, 0)], t0[(1, 0)], t0[(2, 0)]);
    let back = cmds
        .iter()
        .map(|q| {
            let t = fk(q);
            -(nalgebra::Vector3::new(
                t[(0, 3)] - t0[(0, 3)],
                t[(1, 3)] - t0[(1, 3)],
                t[(2, 3)] - t0[(2, 3)],
            ))
            .dot(&approach)
        })
        .fold(0.0, f64::max);
    assert!(
        back > 0.0025 && back <= retreat + 0.001,
        "EE back {back} m, retreat {retreat}"
    );
    // The tap: one detection, Arm → Drive once.
    let modes: Vec<&str> = ticks.iter().map(|t| t["mode"].as_str().unwrap()).collect();
    let first_drive = modes.iter().position(|m| *m == "drive");
    assert!(
        first_drive.is_some(),
        "the tap never toggled Drive: {stderr}"
    );
    assert!(modes[first_drive.unwrap()..].iter().all(|m| *m == "drive"));
    let last = ticks.last().unwrap();
    assert_eq!(last["tap"]["detections"], 1, "{last}");
    let published_foot = plog
        .iter()
        .filter(|r| r["topic"] == "/tracker/foot/pose")
        .count();
    eprintln!(
        "pose_pub: {published_foot} foot poses; force peak {peak:.2} N, retreat {:.1} mm, EE back {:.1} mm; tap at {tap_start:.2} s of pose_pub's clock",
        retreat * 1e3,
        back * 1e3
    );
}
