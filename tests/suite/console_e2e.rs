//! End to end: the real binary in tmux (120x40) on the simulated robot. Drives an arm with keys (the
//! auto-repeat path tmux gives, and the release-event path through injected CSI-u sequences), reads the
//! pose change on screen, quits, and checks the terminal was restored. Also: a broken --keymap is a
//! startup error naming file and line; a broken default-location keymap is shown in the console.

use crate::support;

use crate::support::Tmux;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// The left arm's EE position as printed on its panel ("EE   x +0.258 y +0.000 z +0.306 m").
fn left_ee(screen: &str) -> [f64; 3] {
    let line = screen
        .lines()
        .find(|l| l.contains("EE   x"))
        .unwrap_or_else(|| panic!("no EE line on screen:\n{screen}"));
    let left = &line[line.find("EE   x").unwrap()..];
    let nums: Vec<f64> = left
        .split_whitespace()
        .filter_map(|w| w.parse::<f64>().ok())
        .take(3)
        .collect();
    assert_eq!(nums.len(), 3, "{line}");
    [nums[0], nums[1], nums[2]]
}

fn settle(t: &Tmux) -> [f64; 3] {
    // Motion must stop within the hold window; wait until two reads 300 ms apart agree.
    let t0 = Instant::now();
    let mut last = left_ee(&t.screen());
    loop {
        std::thread::sleep(Duration::from_millis(300));
        let now = left_ee(&t.screen());
        if now == last {
            return now;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(3),
            "arm kept moving: {last:?} -> {now:?}"
        );
        last = now;
    }
}

#[test]
fn console_drives_an_arm_and_restores_the_terminal() {
    let bin = env!("CARGO_BIN_EXE_untether");
    let cfg = tempfile::tempdir().unwrap();
    let udir = cfg.path().join("untether");
    std::fs::create_dir_all(&udir).unwrap();
    std::fs::write(
        udir.join("keymap.toml"),
        "[teleop]\nkeymap = [\n  { on = \"w\", run = \"fly\" },\n]\n",
    )
    .unwrap();
    let script = format!(
        "XDG_CONFIG_HOME={0} XDG_DATA_HOME={0}/data {bin}; echo EXIT=$?; stty -a | tr ' ' '\\n' | grep -x -- '-\\?icanon'; sleep 30",
        cfg.path().display()
    );
    let t = Tmux::start(120, 40, &script);
    let s = t.wait_for_all(
        &["LEFT arm", "unknown action", "auto-repeat hold"],
        Duration::from_secs(20),
    );
    // The broken default-location keymap is reported with path and line, and the defaults run.
    assert!(
        s.contains("keymap.toml:3:") && s.contains("unknown action \"fly\""),
        "{s}"
    );
    assert!(
        s.contains("auto-repeat hold"),
        "tmux reports no key releases: {s}"
    );
    assert_eq!(t.display("#{alternate_on}"), "1");

    // Auto-repeat path: a burst of 'w' presses (as a held key repeats) moves the arm forward (+x).
    let p0 = settle(&t);
    for _ in 0..30 {
        t.keys(&["w"]);
        std::thread::sleep(Duration::from_millis(30));
    }
    let p1 = settle(&t);
    assert!(p1[0] > p0[0] + 0.02, "x {} -> {}", p0[0], p1[0]);
    assert!((p1[1] - p0[1]).abs() < 1e-3);

    // Release-event path: CSI-u press of 'a' (+y), held 0.5 s, then its release event.
    t.literal("\x1b[97u");
    std::thread::sleep(Duration::from_millis(500));
    t.literal("\x1b[97;1:3u");
    let p2 = settle(&t);
    assert!(p2[1] > p1[1] + 0.01, "y {} -> {}", p1[1], p2[1]);
    let s = t.screen();
    assert!(
        s.contains("key release events"),
        "mode switched on the first release: {s}"
    );

    // Help overlay comes from the keymap.
    t.keys(&["?"]);
    let s = t.wait_for_all(&["Help", "arm forward (+x)"], Duration::from_secs(10));
    assert!(s.contains("arm forward (+x)"), "{s}");
    t.keys(&["?"]);

    // Quit: the terminal is back (main screen, cooked mode) and the exit status is 0.
    t.keys(&["C-c"]);
    // `stty` prints after EXIT: wait for its line too.
    let s = t.wait_for_all(&["EXIT=", "icanon"], Duration::from_secs(10));
    assert!(s.contains("EXIT=0"), "{s}");
    // The exit says what the session saved: here nothing (the unused default folder is removed).
    assert!(s.contains("untether: nothing recorded"), "{s}");
    assert!(s.contains("loop period median"), "{s}");
    assert!(
        s.lines().any(|l| l.trim() == "icanon"),
        "terminal left in raw mode: {s}"
    );
    assert_eq!(t.display("#{alternate_on}"), "0");
    assert_eq!(t.display("#{cursor_flag}"), "1");
}

#[test]
fn explicit_broken_files_are_startup_errors() {
    let bin = env!("CARGO_BIN_EXE_untether");
    let fixtures = support::fixtures_dir("invalid");
    let km = fixtures.join("keymap-unknown-action.toml");
    let out = Command::new(bin).arg("--keymap").arg(&km).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("{}:3:", km.display())), "{err}");
    assert!(
        err.contains("unknown action") && err.contains("fix:"),
        "{err}"
    );
    let out = Command::new(bin)
        .args(["teleop", "--theme", "solarized"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("solarized") && err.contains("--theme dark|light"),
        "{err}"
    );
}

#[test]
fn sigterm_stops_the_loop_and_restores_the_terminal() {
    let bin = env!("CARGO_BIN_EXE_untether");
    let cfg = tempfile::tempdir().unwrap();
    let script = format!(
        "XDG_CONFIG_HOME={0} XDG_DATA_HOME={0}/data {bin} teleop; echo EXIT=$?; stty -a | tr ' ' '\\n' | grep -x -- '-\\?icanon'; sleep 30",
        cfg.path().display()
    );
    let t = Tmux::start(80, 24, &script);
    t.wait_for("LEFT arm", Duration::from_secs(20));
    let shell = t.display("#{pane_pid}");
    let out = Command::new("pgrep")
        .args(["-P", shell.trim(), "untether"])
        .output()
        .unwrap();
    let pid = String::from_utf8_lossy(&out.stdout).trim().to_string();
    assert!(
        !pid.is_empty(),
        "untether is running under the pane's shell"
    );
    assert!(Command::new("kill")
        .args(["-TERM", &pid])
        .status()
        .unwrap()
        .success());
    let s = t.wait_for_all(&["EXIT=", "icanon"], Duration::from_secs(10));
    assert!(s.contains("EXIT=0"), "{s}");
    // The exit says what the session saved: here nothing (the unused default folder is removed).
    assert!(s.contains("untether: nothing recorded"), "{s}");
    assert!(
        s.lines().any(|l| l.trim() == "icanon"),
        "terminal left in raw mode: {s}"
    );
    assert_eq!(t.display("#{alternate_on}"), "0");
}

/// The terminal goes away under a recording console (a closed SSH session or window: tmux's server is
/// killed, the pty hangs up): the console exits by itself (not spinning on the dead terminal), the
/// robot was held, and the take it was recording is saved and loadable.
#[test]
fn a_hung_up_terminal_ends_the_console_and_saves_the_take() {
    let bin = env!("CARGO_BIN_EXE_untether");
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let script = format!(
        "XDG_CONFIG_HOME={0} XDG_DATA_HOME={0}/data {bin} teleop --dataset {1} --task 'reach'",
        tmp.path().display(),
        ds.display()
    );
    let t = Tmux::start(100, 30, &script);
    t.wait_for("LEFT arm", Duration::from_secs(20));
    let shell = t.display("#{pane_pid}");
    let pid = {
        // The pane runs `sh -c …`, or untether itself when the shell execs it.
        let out = Command::new("pgrep")
            .args(["-P", shell.trim(), "untether"])
            .output()
            .unwrap();
        let child = String::from_utf8_lossy(&out.stdout).trim().to_string();
        if child.is_empty() {
            shell.trim().to_string()
        } else {
            child
        }
    };
    t.keys(&["Enter"]);
    t.wait_for("REC", Duration::from_secs(20));
    t.keys(&["w"]);
    // A take with some frames in it: the header's take clock has passed half a second.
    let take_s = |screen: &str| -> f64 {
        screen
            .split("● REC 00:")
            .nth(1)
            .and_then(|r| r.get(..4))
            .and_then(|x| x.parse().ok())
            .unwrap_or(0.0)
    };
    let t0 = Instant::now();
    while take_s(&t.screen()) < 0.5 {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the take clock did not reach 0.5 s:\n{}",
            t.screen()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    drop(t); // kill-server: the pty hangs up
    let alive = |pid: &str| Path::new(&format!("/proc/{pid}")).exists();
    let t0 = Instant::now();
    while alive(&pid) {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "untether ({pid}) is still running 20 s after its terminal hung up"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let info = untether::dataset::meta::Info::load(&ds).unwrap();
    assert_eq!(info.total_episodes, 1, "the take was saved");
    crate::support::validate_with_lerobot(&ds);
}
