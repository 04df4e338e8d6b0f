//! `UNTETHER_TIMING=1`: the phases of an edit and of its check on stderr (`untether timing: <phase>
//! +0.123 s (1.234 s)`: the time since the previous mark and since the first), to measure where an
//! edit's time goes; the recorder's take starts print through [`note`]. Off (one environment look,
//! then nothing) unless set; never changes what runs.

use std::sync::Mutex;
use std::time::Instant;

static MARKS: Mutex<Option<(Instant, Instant)>> = Mutex::new(None);

/// `UNTETHER_TIMING` is set (and not `0`).
pub fn on() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var_os("UNTETHER_TIMING").is_some_and(|v| v != "0"))
}

/// Note that `phase` just ended.
pub fn mark(phase: &str) {
    if !on() {
        return;
    }
    let now = Instant::now();
    let mut m = MARKS.lock().unwrap_or_else(|p| p.into_inner());
    let (first, last) = m.get_or_insert((now, now));
    eprintln!(
        "untether timing: {phase} +{:.3} s ({:.3} s)",
        now.duration_since(*last).as_secs_f64(),
        now.duration_since(*first).as_secs_f64()
    );
    *last = now;
}

/// One free-form timing line (`untether timing: <text>`), when on.
pub fn note(text: &str) {
    if on() {
        eprintln!("untether timing: {text}");
    }
}
