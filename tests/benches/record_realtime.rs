//! Realtime recording benchmark (a bench binary, not a timed test): the real 50 Hz control loop on the
//! wall clock, the simulated robot rendering three 640x480 cameras at 50 fps on its camera thread, and
//! the recorder streaming them to ffmpeg, over one long take. Reports dropped control ticks (loop
//! overruns) and dropped recorder ticks (both must be 0), the loop period (median, p99, worst), the
//! encode backlog, time from stop to saved, peak RSS of untether and of its ffmpeg children, CPU use.
//!
//!   cargo bench --bench record_realtime                      # 60 s take, H.264 ultrafast
//!   RECORD_SECONDS=300 cargo bench --bench record_realtime   # a longer take (memory stays flat)
//!   RECORD_CODEC=av1 cargo bench --bench record_realtime     # lerobot's AV1 settings, live

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use untether::dataset::VideoConfig;
use untether::input::script::ScriptDevice;
use untether::kinematics::ArmModel;
use untether::recorder::{Recorder, RecorderConfig};
use untether::robot::sim::{CAMERAS, HEIGHT, WIDTH};
use untether::robot::{CameraMode, SimRobot};
use untether::runtime::stats::quantile;
use untether::runtime::{
    self, RecorderCommand, RecorderSink, RecordingSnapshot, RuntimeParts, WallClock,
};
use untether::teleop::TeleopConfig;

/// Lets the bench read the recorder's measurements after the loop has finished with it.
struct Shared(Arc<Mutex<Recorder>>);

impl RecorderSink for Shared {
    fn send(&mut self, cmd: RecorderCommand) {
        if let Ok(mut r) = self.0.lock() {
            r.send(cmd);
        }
    }
    fn snapshot(&self) -> RecordingSnapshot {
        self.0.lock().map(|r| r.snapshot()).unwrap_or_default()
    }
}

fn kib(status: &str, key: &str) -> u64 {
    status
        .lines()
        .find(|l| l.starts_with(key))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// RSS (KiB) of this process and the sum over its ffmpeg children.
fn rss_now() -> (u64, u64) {
    let me = std::process::id();
    let own = kib(
        &std::fs::read_to_string("/proc/self/status").unwrap_or_default(),
        "VmRSS:",
    );
    let mut kids = 0;
    if let Ok(rd) = std::fs::read_dir("/proc") {
        for e in rd.flatten() {
            let p = e.path();
            let Ok(stat) = std::fs::read_to_string(p.join("stat")) else {
                continue;
            };
            let after = stat.rsplit_once(") ").map(|x| x.1).unwrap_or("");
            let ppid: u32 = after
                .split_whitespace()
                .nth(1)
                .and_then(|v| v.parse().ok())
                .unwrap_or(0);
            if ppid == me && stat.contains("(ffmpeg)") {
                kids += kib(
                    &std::fs::read_to_string(p.join("status")).unwrap_or_default(),
                    "VmRSS:",
                );
            }
        }
    }
    (own, kids)
}

fn cpu_s(who: i32) -> f64 {
    // SAFETY: getrusage fills the struct we pass; no other memory is touched.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(who, &mut u) };
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

fn script(path: &Path, seconds: f64) {
    let mut lines = vec![
        r#"{"t":0.2,"press":"circle"}"#.to_string(),
        r#"{"t":0.25,"release":"circle"}"#.to_string(),
    ];
    // Both arms trace slow circles (IK every tick) while recording.
    let mut t = 0.5;
    while t < seconds {
        let a = t * 0.8;
        lines.push(format!(
            r#"{{"t":{t:.2},"axis":"left_x","value":{:.3}}}"#,
            0.5 * a.cos()
        ));
        lines.push(format!(
            r#"{{"axis":"left_y","value":{:.3}}}"#,
            0.5 * a.sin()
        ));
        t += 0.5;
    }
    lines.push(format!(r#"{{"t":{:.2},"press":"circle"}}"#, seconds + 0.2));
    lines.push(format!(
        r#"{{"t":{:.2},"release":"circle"}}"#,
        seconds + 0.25
    ));
    lines.push(format!(r#"{{"t":{:.2},"end":true}}"#, seconds + 0.5));
    std::fs::write(path, lines.join("\n")).expect("write the script");
}

fn main() {
    let seconds: f64 = std::env::var("RECORD_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60.0);
    let codec = std::env::var("RECORD_CODEC").unwrap_or_else(|_| "h264".into());
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path().join("bench");
    let script_path = tmp.path().join("take.jsonl");
    script(&script_path, seconds);

    let cfg = TeleopConfig::default();
    let arm = ArmModel::vx300s();
    let cams = CAMERAS
        .iter()
        .map(|c| (c.to_string(), WIDTH, HEIGHT))
        .collect();
    let mut rc = RecorderConfig::new(&dir, cams, "pick up the tube from the rack");
    rc.video = if codec == "av1" {
        VideoConfig::av1()
    } else {
        VideoConfig::h264()
    };
    let (recorder, _) = Recorder::start(rc).expect("start the recorder");
    let recorder = Arc::new(Mutex::new(recorder));

    let robot = SimRobot::new(arm.clone(), CameraMode::Thread { hz: cfg.rate_hz });
    let mut parts = RuntimeParts::new(Box::new(robot), cfg, arm);
    parts
        .devices
        .push(Box::new(ScriptDevice::load(&script_path).expect("script")));
    parts.recorder = Some(Box::new(Shared(recorder.clone())));
    parts.keep_periods = true;
    parts.clock = Box::new(WallClock::new());

    let done = Arc::new(AtomicBool::new(false));
    let (peak_own, peak_kids, peak_lag) = (
        Arc::new(AtomicU64::new(0)),
        Arc::new(AtomicU64::new(0)),
        Arc::new(AtomicU64::new(0)),
    );
    let sampler = {
        let (done, own, kids, lag, rec) = (
            done.clone(),
            peak_own.clone(),
            peak_kids.clone(),
            peak_lag.clone(),
            recorder.clone(),
        );
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                let (o, k) = rss_now();
                own.fetch_max(o, Ordering::Relaxed);
                kids.fetch_max(k, Ordering::Relaxed);
                if let Ok(r) = rec.try_lock() {
                    lag.fetch_max(r.snapshot().encode_lag_frames, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        })
    };
    let wall = Instant::now();
    let cpu0 = cpu_s(libc::RUSAGE_SELF);
    let handle = runtime::spawn(parts).expect("spawn the loop");
    let exit = handle.join();
    let elapsed = wall.elapsed().as_secs_f64();
    done.store(true, Ordering::Relaxed);
    let _ = sampler.join();
    let cpu_self = cpu_s(libc::RUSAGE_SELF) - cpu0;
    let cpu_kids = cpu_s(libc::RUSAGE_CHILDREN);
    let stats = match Arc::try_unwrap(recorder) {
        Ok(m) => m.into_inner().map(|r| r.finish()).unwrap_or_default(),
        Err(a) => a.lock().map(|r| r.stats()).unwrap_or_default(),
    };
    let info = untether::dataset::Info::load(&dir).expect("dataset written");
    let mut p = exit.periods.clone().unwrap_or_default();
    p.sort_by(f64::total_cmp);
    println!("record_realtime: {seconds:.0} s take, 3 x {WIDTH}x{HEIGHT} @ 50 fps, codec {codec}");
    println!("  control ticks            {}", exit.stats.ticks);
    println!(
        "  dropped control ticks    {} (loop overruns)",
        exit.stats.overruns
    );
    println!("  dropped recorder ticks   {}", stats.dropped_frames);
    println!(
        "  loop period              median {:.3} ms, p99 {:.3} ms, worst {:.3} ms",
        quantile(&p, 0.5) * 1e3,
        quantile(&p, 0.99) * 1e3,
        p.last().copied().unwrap_or(0.0) * 1e3
    );
    println!(
        "  encode backlog           max {} frames (sampled), {} frames (recorder)",
        peak_lag.load(Ordering::Relaxed),
        stats.max_encode_lag
    );
    println!(
        "  stop -> saved            {:?} s",
        stats
            .save_s
            .iter()
            .map(|s| (s * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>()
    );
    println!(
        "  peak RSS                 untether {:.0} MiB, ffmpeg children {:.0} MiB (sum)",
        peak_own.load(Ordering::Relaxed) as f64 / 1024.0,
        peak_kids.load(Ordering::Relaxed) as f64 / 1024.0
    );
    println!(
        "  CPU                      untether {:.2} cores, ffmpeg {:.2} cores (of 2)",
        cpu_self / elapsed,
        cpu_kids / elapsed
    );
    println!(
        "  saved                    {} episodes, {} frames",
        info.total_episodes, info.total_frames
    );
}
