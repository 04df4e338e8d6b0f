//! Helpers shared by every integration test (and, by path include, the benches): where `shared/` is,
//! the golden datasets, the real lerobot validator and the ROS kit's venv, the built binary, one tmux
//! driver, a builder for headless scripts, parquet reading and waiting on a condition with a deadline.
//! Test support only: it asserts and panics with a message naming what it tried; it never touches
//! `src/` internals beyond the public API.
#![allow(dead_code)] // each test file uses its own subset

pub mod foot;
pub mod soak;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use arrow_array::RecordBatch;
use arrow_schema::Schema;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

// ---------------------------------------------------------------- shared/ and the golden datasets

/// The shared folder: `$UNTETHER_SHARED`, else `../shared` beside the clone (CI), else `../../shared`
/// (a git worktree one level deeper). Found once; panics naming every place it looked.
pub fn shared() -> &'static Path {
    static SHARED: OnceLock<PathBuf> = OnceLock::new();
    SHARED.get_or_init(|| {
        let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
        let env = std::env::var_os("UNTETHER_SHARED").map(PathBuf::from);
        if let Some(p) = &env {
            assert!(
                p.is_dir(),
                "UNTETHER_SHARED={} is not a directory: point it at the shared/ folder \
                 (the one holding lerobot/, ros/ and kinematics/)",
                p.display()
            );
            return p.clone();
        }
        let tried = [manifest.join("../shared"), manifest.join("../../shared")];
        let looks_shared = |p: &Path| {
            ["lerobot", "ros", "kinematics"]
                .iter()
                .any(|d| p.join(d).is_dir())
        };
        tried
            .iter()
            .find(|p| looks_shared(p))
            .cloned()
            .unwrap_or_else(|| {
                panic!(
                    "no shared/ folder: $UNTETHER_SHARED is unset and neither {} nor {} holds \
                     lerobot/, ros/ or kinematics/; set UNTETHER_SHARED to the shared/ folder",
                    tried[0].display(),
                    tried[1].display()
                )
            })
    })
}

/// `shared/lerobot/<name>` (the datasets the real lerobot 0.6.1 wrote: `golden`, `golden_image`).
pub fn golden(name: &str) -> PathBuf {
    let p = shared().join("lerobot").join(name);
    p.canonicalize()
        .unwrap_or_else(|e| panic!("golden dataset {} is missing: {e}", p.display()))
}

/// Copies a folder tree; the copies are writable (the golden files are read-only).
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        let t = to.join(e.file_name());
        if p.is_dir() {
            copy_dir(&p, &t);
        } else {
            std::fs::copy(&p, &t).unwrap();
            let mut perm = std::fs::metadata(&t).unwrap().permissions();
            #[allow(clippy::permissions_set_readonly_false)]
            perm.set_readonly(false);
            std::fs::set_permissions(&t, perm).unwrap();
        }
    }
}

/// A writable copy of golden dataset `name` in a fresh temp dir (keep the `TempDir` alive).
pub fn temp_copy(name: &str) -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join(name);
    copy_dir(&golden(name), &dir);
    (tmp, dir)
}

/// All record batches of one parquet file, with its arrow schema (metadata included).
pub fn read_batches(path: &Path) -> (Arc<Schema>, Vec<RecordBatch>) {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("open {}: {e}", path.display()));
    let b = ParquetRecordBatchReaderBuilder::try_new(f).unwrap();
    let schema = b.schema().clone();
    let batches = b.build().unwrap().map(|b| b.unwrap()).collect();
    (schema, batches)
}

/// `tests/fixtures/<kind>` (the config corpus: `valid`, `invalid`).
pub fn fixtures_dir(kind: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(kind)
}

// ---------------------------------------------------------------- Python venvs

/// Runs a `setup-venv.sh` of the shared kit and returns the venv python it prints.
fn venv_python(script: &Path) -> PathBuf {
    let out = Command::new("bash")
        .arg(script)
        .stderr(Stdio::inherit())
        .output()
        .unwrap_or_else(|e| panic!("run {}: {e}", script.display()));
    assert!(out.status.success(), "{} failed", script.display());
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

/// The venv python with the real lerobot (created once by `shared/lerobot/setup-venv.sh`, cached).
pub fn lerobot_python() -> &'static Path {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| venv_python(&shared().join("lerobot/setup-venv.sh")))
}

/// The ROS kit's venv python: `$UNTETHER_ROS_PY` (set for re-runs inside the network namespace),
/// else `shared/ros/setup-venv.sh` once.
pub fn ros_python() -> &'static Path {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| match std::env::var_os("UNTETHER_ROS_PY") {
        Some(p) => PathBuf::from(p),
        None => venv_python(&shared().join("ros/setup-venv.sh")),
    })
}

/// The real-library validator's verdict on a dataset.
pub struct Validation {
    /// The validator exited 0.
    pub success: bool,
    /// Its closing "N passed, N failed, N warnings" line ("" if none).
    pub summary: String,
    /// stdout then stderr.
    pub text: String,
}

/// Runs `shared/lerobot/validate_lerobot.py` (offline) on `dir`.
pub fn lerobot_validator(dir: &Path) -> Validation {
    let cache = dir.with_extension("hf-cache");
    let out = Command::new(lerobot_python())
        .arg(shared().join("lerobot/validate_lerobot.py"))
        .arg(dir)
        .env("HF_HUB_OFFLINE", "1")
        .env("HF_DATASETS_CACHE", &cache)
        .output()
        .expect("run the lerobot validator");
    let _ = std::fs::remove_dir_all(&cache);
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    let summary = text
        .lines()
        .rev()
        .find(|l| l.contains(" passed, "))
        .unwrap_or("")
        .to_string();
    Validation {
        success: out.status.success(),
        summary,
        text,
    }
}

/// The real-library validator passes `dir` with 0 failed and 0 warnings.
pub fn validate_with_lerobot(dir: &Path) {
    let v = lerobot_validator(dir);
    assert!(
        v.success && v.summary.contains(" 0 failed, 0 warnings"),
        "validator on {}:\n{}",
        dir.display(),
        v.text
    );
}

/// Runs python code in the lerobot venv; returns its stdout.
pub fn lerobot_py(code: &str) -> String {
    let out = Command::new(lerobot_python())
        .arg("-c")
        .arg(code)
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Every frame of the video file `path` decoded by ffmpeg to raw `pix_fmt` bytes, frames one after the
/// other in presentation order (no frame dropped or doubled: `-fps_mode passthrough`).
pub fn decode_raw(path: &Path, pix_fmt: &str) -> Vec<u8> {
    let out = Command::new(untether::dataset::video::ffmpeg_bin())
        .args(["-v", "error", "-i"])
        .arg(path)
        .args([
            "-map",
            "0:v:0",
            "-fps_mode",
            "passthrough",
            "-f",
            "rawvideo",
            "-pix_fmt",
        ])
        .arg(pix_fmt)
        .arg("-")
        .output()
        .expect("run ffmpeg");
    assert!(
        out.status.success(),
        "ffmpeg cannot decode {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

// ---------------------------------------------------------------- the binary

/// The built `untether` binary.
pub fn untether_cmd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_untether"))
}

/// Runs `untether_cmd()` with `args`; returns the whole output.
pub fn untether_output(args: &[&str]) -> Output {
    untether_cmd().args(args).output().expect("run untether")
}

/// `cmd` (an `untether_cmd()`, with any environment set) running a headless session of `script` on
/// the simulated robot, recording into `ds`, with the `extra` arguments; panics with untether's stderr
/// unless it exits 0.
pub fn headless_session(mut cmd: Command, script: &Path, ds: &Path, extra: &[&str]) -> Output {
    let out = cmd
        .args(["teleop", "--headless", "--script"])
        .arg(script)
        .arg("--dataset")
        .arg(ds)
        .args(extra)
        .output()
        .expect("run untether");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A headless session of `script` on the simulated robot recording into `ds`, with `--trace trace
/// --config config` and the `extra` arguments; panics with untether's stderr unless it exits 0.
pub fn headless_recording(script: &Path, ds: &Path, trace: &Path, config: &Path, extra: &[&str]) {
    let (trace, config) = (trace.to_str().unwrap(), config.to_str().unwrap());
    let mut args = vec!["--trace", trace, "--config", config];
    args.extend_from_slice(extra);
    headless_session(untether_cmd(), script, ds, &args);
}

/// Records into the dataset `dir` what the headless `script` plays on the simulated robot, under
/// `task`; panics with untether's stderr unless it succeeds.
pub fn record_headless(script: &Path, dir: &Path, task: &str) {
    headless_session(untether_cmd(), script, dir, &["--task", task]);
}

// ---------------------------------------------------------------- processes

/// Every process (pid, file) that holds a file under `dir` open (its `/proc/PID/fd` links): the
/// encoders untether starts write the dataset's `.untether/` files through such descriptors.
pub fn open_files_under(dir: &Path) -> Vec<(i32, PathBuf)> {
    let dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    let mut found = Vec::new();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return found;
    };
    for p in procs.flatten() {
        let Some(pid) = p.file_name().to_str().and_then(|n| n.parse::<i32>().ok()) else {
            continue;
        };
        let Ok(fds) = std::fs::read_dir(p.path().join("fd")) else {
            continue;
        };
        for fd in fds.flatten() {
            if let Ok(target) = std::fs::read_link(fd.path()) {
                if target.starts_with(&dir) {
                    found.push((pid, target));
                }
            }
        }
    }
    found
}

// ---------------------------------------------------------------- waiting

/// Polls `f` every `every` until it returns `Some`, or panics after `timeout` naming `what`.
pub fn wait_until<T>(
    what: &str,
    timeout: Duration,
    every: Duration,
    mut f: impl FnMut() -> Option<T>,
) -> T {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(t0.elapsed() < timeout, "waited {timeout:?} for {what}");
        std::thread::sleep(every);
    }
}

// ---------------------------------------------------------------- tmux

/// One tmux server (its own socket) with one session `main`; the server is killed on drop.
pub struct Tmux {
    socket: String,
}

impl Tmux {
    /// Starts a detached `w`x`h` session running `shell_cmd`.
    pub fn start(w: u16, h: u16, shell_cmd: &str) -> Tmux {
        static N: AtomicU32 = AtomicU32::new(0);
        let t = Tmux {
            socket: format!(
                "untether-test-{}-{}",
                std::process::id(),
                N.fetch_add(1, Ordering::Relaxed)
            ),
        };
        let (w, h) = (w.to_string(), h.to_string());
        t.cmd(&[
            "new-session",
            "-d",
            "-s",
            "main",
            "-x",
            &w,
            "-y",
            &h,
            shell_cmd,
        ]);
        t
    }

    /// Runs a tmux command on this server; returns its stdout.
    pub fn cmd(&self, args: &[&str]) -> String {
        let out = Command::new("tmux")
            .arg("-L")
            .arg(&self.socket)
            .args(args)
            .output()
            .expect("tmux must be installed (bash .ci/install)");
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// The visible screen.
    pub fn screen(&self) -> String {
        self.cmd(&["capture-pane", "-p", "-t", "main"])
    }

    /// `tmux display -p FORMAT` for the pane, trimmed (e.g. `#{alternate_on}`).
    pub fn display(&self, format: &str) -> String {
        self.cmd(&["display", "-p", "-t", "main", format])
            .trim()
            .to_string()
    }

    /// Sends key names (`"w"`, `"C-c"`, `"?"`).
    pub fn keys(&self, keys: &[&str]) {
        let mut a = vec!["send-keys", "-t", "main"];
        a.extend_from_slice(keys);
        self.cmd(&a);
    }

    /// Sends bytes literally (escape sequences).
    pub fn literal(&self, s: &str) {
        self.cmd(&["send-keys", "-t", "main", "-l", s]);
    }

    /// Waits until the screen contains `what`; returns that screen, or panics showing the last one.
    pub fn wait_for(&self, what: &str, timeout: Duration) -> String {
        self.wait_for_all(&[what], timeout)
    }

    /// Waits until the screen contains every one of `what` (a frame reaches the terminal in pieces on
    /// a busy machine, so one string seen says nothing of the rest of the frame).
    pub fn wait_for_all(&self, what: &[&str], timeout: Duration) -> String {
        let t0 = Instant::now();
        loop {
            let s = self.screen();
            if what.iter().all(|w| s.contains(w)) {
                return s;
            }
            assert!(
                t0.elapsed() < timeout,
                "waited {timeout:?} for {what:?}; screen:\n{s}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["-L", &self.socket, "kill-server"])
            .output();
    }
}

// ---------------------------------------------------------------- headless scripts

/// A headless session script (docs/HEADLESS.md), one JSON line per event, in the order given:
/// `Script::new().tap(0.1, "circle", 0.05).axis(0.3, "left_y", 0.6).end(60.0)`.
#[derive(Clone, Debug, Default)]
pub struct Script {
    lines: Vec<String>,
}

/// A time as the hand-written scripts spell it: shortest decimal, at least one fractional digit
/// (`0.15`, `60.0`), with float noise from additions rounded away.
fn num(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0');
    if s.ends_with('.') {
        format!("{s}0")
    } else {
        s.to_string()
    }
}

impl Script {
    pub fn new() -> Script {
        Script::default()
    }
    fn push(mut self, t: f64, rest: &str) -> Script {
        self.lines.push(format!("{{\"t\":{},{rest}}}", num(t)));
        self
    }
    pub fn press(self, t: f64, button: &str) -> Script {
        self.push(t, &format!("\"press\":\"{button}\""))
    }
    pub fn release(self, t: f64, button: &str) -> Script {
        self.push(t, &format!("\"release\":\"{button}\""))
    }
    /// Press at `t`, release `held` seconds later.
    pub fn tap(self, t: f64, button: &str, held: f64) -> Script {
        self.press(t, button).release(t + held, button)
    }
    pub fn axis(self, t: f64, axis: &str, value: f64) -> Script {
        self.push(t, &format!("\"axis\":\"{axis}\",\"value\":{}", num(value)))
    }
    /// A flag event: `end`, `disconnect`, `stall`, `connect`.
    pub fn event(self, t: f64, flag: &str) -> Script {
        self.push(t, &format!("\"{flag}\":true"))
    }
    pub fn end(self, t: f64) -> Script {
        self.event(t, "end")
    }
    /// A fault for the simulated robot: `.sim(1.0, "block", Some("left"))`, `.sim(2.0, "state_stop", None)`.
    pub fn sim(self, t: f64, fault: &str, arm: Option<&str>) -> Script {
        let arm = arm.map_or(String::new(), |a| format!(",\"arm\":\"{a}\""));
        self.push(t, &format!("\"sim\":\"{fault}\"{arm}"))
    }
    /// A raw line, for what the builder does not spell (e.g. a deliberately bad one).
    pub fn raw(mut self, line: &str) -> Script {
        self.lines.push(line.to_string());
        self
    }
    pub fn lines(&self) -> &[String] {
        &self.lines
    }
    /// The script text: one line per event, each ending in a newline.
    pub fn text(&self) -> String {
        self.lines.iter().map(|l| format!("{l}\n")).collect()
    }
    /// Writes the script to `path` and returns the path.
    pub fn write(&self, path: &Path) -> PathBuf {
        std::fs::write(path, self.text())
            .unwrap_or_else(|e| panic!("write {}: {e}", path.display()));
        path.to_path_buf()
    }
}
