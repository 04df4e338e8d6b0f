//! A full disk never loses a take silently (issue 16, D1): recording into a small tmpfs, through the
//! real binary. The recorder watches the free space during a take and stops and saves it at the margin
//! (`[recording] min_free_mb`), refuses to start a take without room, and turns ENOSPC (a disk another
//! process filled) into a clear message and a non-zero exit; no temporary file stays, and what was
//! saved loads with the real lerobot. Mounting needs root: without it each test says so and skips.

use crate::support::{self, Script, Tmux};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// A tmpfs of `mb` MiB mounted on a fresh temp folder; unmounted on drop.
struct Tmpfs {
    _dir: tempfile::TempDir,
    mnt: PathBuf,
}

impl Tmpfs {
    fn mount(mb: u64) -> Option<Tmpfs> {
        let dir = tempfile::tempdir().unwrap();
        let mnt = dir.path().join("small");
        std::fs::create_dir(&mnt).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mb}m"), "tmpfs"])
            .arg(&mnt)
            .output();
        match out {
            Ok(o) if o.status.success() => Some(Tmpfs { _dir: dir, mnt }),
            Ok(o) => {
                eprintln!(
                    "SKIPPED: cannot mount a tmpfs (needs root): {}",
                    String::from_utf8_lossy(&o.stderr).trim()
                );
                None
            }
            Err(e) => {
                eprintln!("SKIPPED: cannot run mount: {e}");
                None
            }
        }
    }

    fn free(&self) -> u64 {
        fs4::available_space(&self.mnt).unwrap()
    }

    /// Writes a filler file so that about `leave` bytes stay free (0: until the disk is full, while
    /// another process may be writing too).
    fn fill_leaving(&self, name: &str, leave: u64) -> PathBuf {
        use std::io::Write;
        let p = self.mnt.join(name);
        let mut f = std::fs::File::create(&p).unwrap();
        let chunk = vec![0x5au8; 64 << 10];
        loop {
            let want = self.free().saturating_sub(leave).min(chunk.len() as u64) as usize;
            if want == 0 {
                break;
            }
            match f.write_all(&chunk[..want]) {
                Ok(()) => {}
                Err(e) if e.raw_os_error() == Some(28) => break,
                Err(e) => panic!("fill {}: {e}", p.display()),
            }
        }
        let _ = f.flush();
        p
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let ok = Command::new("umount")
            .arg(&self.mnt)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            let _ = Command::new("umount").arg("-l").arg(&self.mnt).status();
        }
    }
}

/// A layered teleop config: only the disk margin and warning level.
fn margin_config(dir: &Path, min_mb: f64, warn_mb: f64) -> PathBuf {
    let p = dir.join("teleop.toml");
    std::fs::write(
        &p,
        format!("[recording]\nmin_free_mb = {min_mb:?}\nwarn_free_mb = {warn_mb:?}\n"),
    )
    .unwrap();
    p
}

/// A headless session recording into `ds`; the output and the trace's lines.
fn session(
    work: &Path,
    ds: &Path,
    cfg: &Path,
    script: &Script,
    realtime: bool,
) -> (Output, Vec<serde_json::Value>) {
    let s = script.write(&work.join("script.jsonl"));
    let trace = work.join("trace.jsonl");
    let mut cmd = support::untether_cmd();
    cmd.args(["teleop", "--headless", "--task", "fill the disk"])
        .arg("--script")
        .arg(&s)
        .arg("--dataset")
        .arg(ds)
        .arg("--config")
        .arg(cfg)
        .arg("--trace")
        .arg(&trace);
    if realtime {
        cmd.arg("--realtime");
    }
    let out = cmd.output().unwrap();
    (out, trace_lines(&trace))
}

fn trace_lines(trace: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(trace)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// Every message text the trace carries (its `{"t","message","level"}` lines).
fn messages(trace: &[serde_json::Value]) -> Vec<String> {
    trace
        .iter()
        .filter_map(|l| l.get("message").and_then(|m| m.as_str()))
        .map(String::from)
        .collect()
}

/// (first t, last t) of the ticks the trace shows recording.
fn recording_span(trace: &[serde_json::Value]) -> Option<(f64, f64)> {
    let on: Vec<f64> = trace
        .iter()
        .filter(|l| l.get("tick").is_some() && l["recording"].as_bool() == Some(true))
        .map(|l| l["t"].as_f64().unwrap())
        .collect();
    Some((*on.first()?, *on.last()?))
}

/// No `.tmp` file anywhere under `dir`, and no take folder.
fn assert_no_leftovers(dir: &Path) {
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.to_string_lossy().ends_with(".tmp") {
                out.push(p);
            }
        }
    }
    let mut tmp = Vec::new();
    walk(dir, &mut tmp);
    assert!(tmp.is_empty(), "temporary files left: {tmp:?}");
    let take = dir.join(".untether/take");
    assert!(!take.exists(), "{} left behind", take.display());
}

/// The saved episodes' lengths.
fn episodes(ds: &Path) -> Vec<u64> {
    let info = untether::dataset::Info::load(ds).unwrap();
    untether::dataset::load::read_episodes(ds, &info)
        .unwrap()
        .iter()
        .map(|e| e.length)
        .collect()
}

fn check_ok(ds: &Path) {
    let out = support::untether_output(&["dataset", "check", ds.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "check {}:\n{}{}",
        ds.display(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A short first take, then one started and never stopped by the script: only the recorder can end
/// it (a stop press after the recorder ended it would start a new take).
fn two_takes(long_s: f64) -> Script {
    Script::new()
        .tap(0.2, "circle", 0.05)
        .axis(0.3, "left_y", 0.6)
        .tap(1.2, "circle", 0.05)
        .tap(1.6, "circle", 0.05)
        .axis(1.7, "right_y", -0.5)
        .end(1.6 + long_s)
}

#[test]
fn a_disk_filling_during_a_take_stops_it_at_the_margin_and_keeps_what_fits() {
    let Some(fs) = Tmpfs::mount(24) else { return };
    let work = tempfile::tempdir().unwrap();
    let cfg = margin_config(work.path(), 6.0, 16.0);
    let ds = fs.mnt.join("ds");
    let (out, trace) = session(work.path(), &ds, &cfg, &two_takes(120.0), false);
    let err = String::from_utf8_lossy(&out.stderr);
    // The session did not record what it was asked: it says so and exits 1.
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the disk is nearly full") && err.contains("saved as episode 1"),
        "{err}"
    );
    let msgs = messages(&trace);
    assert!(
        msgs.iter()
            .any(|m| m.contains("only") && m.contains("free on")),
        "no low-disk warning in the trace: {msgs:?}"
    );
    assert!(
        msgs.iter().any(|m| m.contains("the disk is nearly full")),
        "the stop is not in the trace: {msgs:?}"
    );
    // The core stopped recording when the recorder did, long before the session's end at 121.6 s
    // (at most the recorder's frame queue later on the simulated clock).
    let (_, last_on) = recording_span(&trace).expect("recorded");
    assert!(
        last_on < 100.0,
        "the trace recorded until {last_on} s: {err}\n{msgs:?}"
    );
    let lens = episodes(&ds);
    assert_eq!(lens.len(), 2, "{lens:?}");
    assert_eq!(lens[0], 50, "{lens:?}");
    assert!(lens[1] > 100 && lens[1] < 5_000, "{lens:?}");
    // The take stopped with room to spare: the margin is still free.
    assert!(
        fs.free() > 4 << 20,
        "only {} bytes left free after the stop",
        fs.free()
    );
    assert_no_leftovers(&ds);
    check_ok(&ds);
    support::validate_with_lerobot(&ds);
}

#[test]
fn no_take_starts_without_room_and_says_so() {
    let Some(fs) = Tmpfs::mount(16) else { return };
    let work = tempfile::tempdir().unwrap();
    let cfg = margin_config(work.path(), 8.0, 12.0);
    fs.fill_leaving("filler", 3 << 20);
    let ds = fs.mnt.join("ds");
    let script = Script::new()
        .tap(0.2, "circle", 0.05)
        .axis(0.3, "left_y", 0.6)
        .end(3.5);
    let (out, trace) = session(work.path(), &ds, &cfg, &script, false);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the take did not start: no space left on the disk holding")
            && err.contains("free, and a take needs"),
        "{err}"
    );
    assert_eq!(err.matches("did not start").count(), 1, "{err}");
    assert!(
        messages(&trace)
            .iter()
            .any(|m| m.contains("the take did not start")),
        "not in the trace"
    );
    // On the simulated clock the loop waits for the recorder's answer to a start: the refusal takes
    // the core out of recording on the tick that asked, so no tick of the trace is recording.
    assert_eq!(
        recording_span(&trace),
        None,
        "recording with nothing written: {err}"
    );
    assert!(!ds.join("meta/info.json").exists(), "a dataset appeared");
    assert_no_leftovers(&ds);
}

#[test]
fn a_disk_filled_by_another_process_loses_only_the_take_in_progress_and_says_so() {
    let Some(fs) = Tmpfs::mount(48) else { return };
    let work = tempfile::tempdir().unwrap();
    // No margin to hide behind: the filler leaves nothing.
    let cfg = margin_config(work.path(), 0.0, 0.0);
    let ds = fs.mnt.join("ds");
    let script = two_takes(12.0);
    let s = script.write(&work.path().join("script.jsonl"));
    // The session ends at 13.6 s; the take must end long before.
    let trace = work.path().join("trace.jsonl");
    let child = support::untether_cmd()
        .args(["teleop", "--headless", "--realtime", "--task", "t"])
        .arg("--script")
        .arg(&s)
        .arg("--dataset")
        .arg(&ds)
        .arg("--config")
        .arg(&cfg)
        .arg("--trace")
        .arg(&trace)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The second take is being written (the first is saved): fill the disk under it.
    support::wait_until(
        "the second take's video",
        Duration::from_secs(60),
        Duration::from_millis(20),
        || {
            let saved = ds.join("meta/info.json").exists();
            let growing = std::fs::metadata(ds.join(".untether/take/cam_high.mp4"))
                .is_ok_and(|m| m.len() > 0);
            (saved && growing).then_some(())
        },
    );
    let filler = fs.fill_leaving("filler", 0);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("was lost") && err.contains("no space left on the disk holding"),
        "{err}"
    );
    assert!(!err.contains("did not start"), "{err}");
    let trace = trace_lines(&trace);
    assert!(
        messages(&trace).iter().any(|m| m.contains("was lost")),
        "not in the trace"
    );
    let (_, last_on) = recording_span(&trace).expect("recorded");
    assert!(
        last_on < 12.0,
        "the trace kept recording until {last_on} s: {err}"
    );
    assert_no_leftovers(&ds);
    std::fs::remove_file(filler).unwrap();
    // The saved take is whole (a wall-clock take on a busy machine may have dropped ticks), and the
    // next session appends without "repairing" anything.
    let first = episodes(&ds);
    assert_eq!(first.len(), 1, "{first:?}");
    assert!(first[0] > 25 && first[0] <= 50, "{first:?}");
    let next = work.path().join("next");
    std::fs::create_dir(&next).unwrap();
    let script = Script::new()
        .tap(0.2, "circle", 0.05)
        .tap(1.2, "circle", 0.05)
        .end(1.5);
    let (out, _) = session(&next, &ds, &cfg, &script, false);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(!err.contains("repaired"), "{err}");
    assert_eq!(episodes(&ds), vec![first[0], 50]);
    check_ok(&ds);
    support::validate_with_lerobot(&ds);
}

#[test]
fn the_console_never_shows_rec_when_the_take_could_not_start() {
    let Some(fs) = Tmpfs::mount(16) else { return };
    let work = tempfile::tempdir().unwrap();
    let cfg = margin_config(work.path(), 8.0, 12.0);
    fs.fill_leaving("filler", 3 << 20);
    let ds = fs.mnt.join("ds");
    let cmd = format!(
        "{} teleop --dataset {} --task fill --config {}",
        env!("CARGO_BIN_EXE_untether"),
        ds.display(),
        cfg.display()
    );
    let t = Tmux::start(120, 40, &cmd);
    t.wait_for("Messages", Duration::from_secs(20));
    t.keys(&["Enter"]);
    let screen = t.wait_for("the take did not start", Duration::from_secs(20));
    assert!(screen.contains("no space left"), "{screen}");
    // The refusal and the idle state arrive in the same snapshot: no ● REC anywhere on that screen.
    assert!(!screen.contains("● REC"), "{screen}");
    t.keys(&["q"]);
}
