//! Time for the control loop: an injectable clock (the wall clock for live sessions, a simulated clock
//! that jumps straight to each deadline for deterministic headless runs) and the fixed-rate scheduler with
//! absolute deadlines (`next = start + k·dt`, never `sleep(dt)` after the work, which drifts).

use std::time::{Duration, Instant};

/// Seconds since the session started, and a way to wait for a deadline on the same scale.
pub trait Clock: Send {
    fn now(&self) -> f64;
    /// Return at (or just after) `t`. A simulated clock jumps there; a wall clock sleeps.
    fn sleep_until(&mut self, t: f64);
    /// True when `sleep_until` really waits (the loop then measures wall time for its statistics).
    fn is_wall(&self) -> bool;
}

/// The wall clock: `Instant` since construction.
#[derive(Debug, Clone)]
pub struct WallClock {
    origin: Instant,
}

impl WallClock {
    pub fn new() -> Self {
        WallClock {
            origin: Instant::now(),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now(&self) -> f64 {
        self.origin.elapsed().as_secs_f64()
    }
    fn sleep_until(&mut self, t: f64) {
        // Sleep most of the way, then spin the last ~0.3 ms: thread::sleep overshoots by up to a
        // scheduler quantum, and the loop's jitter is what the operator feels.
        const SPIN: f64 = 0.000_3;
        loop {
            let left = t - self.now();
            if left <= 0.0 {
                return;
            }
            if left > SPIN {
                std::thread::sleep(Duration::from_secs_f64(left - SPIN));
            } else {
                std::hint::spin_loop();
            }
        }
    }
    fn is_wall(&self) -> bool {
        true
    }
}

/// A simulated clock: time advances only when the loop waits for its next deadline, so a session runs
/// as fast as the machine allows and every tick sees exactly `start + k·dt`.
#[derive(Debug, Clone, Default)]
pub struct SimClock {
    now: f64,
}

impl SimClock {
    pub fn new() -> Self {
        SimClock { now: 0.0 }
    }
}

impl Clock for SimClock {
    fn now(&self) -> f64 {
        self.now
    }
    fn sleep_until(&mut self, t: f64) {
        if t > self.now {
            self.now = t;
        }
    }
    fn is_wall(&self) -> bool {
        false
    }
}

/// Absolute-deadline scheduler. Tick k is due at `start + k·dt`. When the loop wakes more than one
/// period late, the missed deadlines are skipped (counted as overruns) and the schedule continues on the
/// same grid, so a stall never causes a burst of catch-up ticks.
#[derive(Debug, Clone)]
pub struct Scheduler {
    start: f64,
    dt: f64,
    k: u64,
    overruns: u64,
}

impl Scheduler {
    pub fn new(start: f64, dt: f64) -> Self {
        Scheduler {
            start,
            dt,
            k: 0,
            overruns: 0,
        }
    }

    /// The deadline of the tick about to run.
    pub fn deadline(&self) -> f64 {
        self.start + self.k as f64 * self.dt
    }

    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Wait for the next tick's deadline and return it (the tick's nominal time). Call once per tick,
    /// after the work of the previous one. The first call returns `start` at once.
    pub fn wait(&mut self, clock: &mut dyn Clock) -> f64 {
        let due = self.deadline();
        let now = clock.now();
        if now - due > self.dt {
            // Late by more than a period: skip to the next grid point after `now`.
            let behind = ((now - self.start) / self.dt).floor() as u64 + 1;
            self.overruns += behind - self.k;
            self.k = behind;
        }
        let due = self.deadline();
        clock.sleep_until(due);
        self.k += 1;
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clock whose time moves only by `work` (simulated compute) and by sleeping; records every wait.
    struct FakeClock {
        now: f64,
        sleeps: Vec<f64>,
    }

    impl Clock for FakeClock {
        fn now(&self) -> f64 {
            self.now
        }
        fn sleep_until(&mut self, t: f64) {
            self.sleeps.push(t);
            if t > self.now {
                self.now = t;
            }
        }
        fn is_wall(&self) -> bool {
            true
        }
    }

    #[test]
    fn deadlines_are_absolute_and_do_not_drift_with_compute_time() {
        let mut clock = FakeClock {
            now: 10.0,
            sleeps: vec![],
        };
        let dt = 0.02;
        let mut s = Scheduler::new(10.0, dt);
        for k in 0..1000u64 {
            let t = s.wait(&mut clock);
            assert!((t - (10.0 + k as f64 * dt)).abs() < 1e-9, "tick {k} at {t}");
            // Varying compute that stays inside the period must not shift the grid.
            clock.now += 0.001 + 0.017 * ((k % 7) as f64 / 6.0);
        }
        assert_eq!(s.overruns(), 0);
        // After 1000 ticks the schedule is exactly where it should be: no accumulated drift.
        assert!((s.deadline() - (10.0 + 1000.0 * dt)).abs() < 1e-9);
    }

    #[test]
    fn a_stall_skips_missed_deadlines_and_keeps_the_grid() {
        let mut clock = FakeClock {
            now: 0.0,
            sleeps: vec![],
        };
        let dt = 0.02;
        let mut s = Scheduler::new(0.0, dt);
        assert_eq!(s.wait(&mut clock), 0.0);
        // A 0.105 s stall: deadlines 0.02 .. 0.10 are missed.
        clock.now += 0.105;
        let t = s.wait(&mut clock);
        assert!((t - 0.12).abs() < 1e-9, "resumed at {t}");
        assert_eq!(s.overruns(), 5);
        // Late by less than a period: run at once, no overrun, no skip.
        clock.now += 0.035;
        let t = s.wait(&mut clock);
        assert!((t - 0.14).abs() < 1e-9, "{t}");
        assert_eq!(s.overruns(), 5);
    }

    #[test]
    fn sim_clock_jumps_to_each_deadline() {
        let mut c = SimClock::new();
        let mut s = Scheduler::new(0.0, 0.02);
        let ts: Vec<f64> = (0..4).map(|_| s.wait(&mut c)).collect();
        let want: Vec<f64> = (0..4).map(|k| k as f64 * 0.02).collect();
        assert_eq!(ts, want);
        assert_eq!(c.now(), want[3]);
    }
}

/// How the control thread is scheduled (for the console and the headless summary).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LoopPriority {
    /// Real-time FIFO scheduling at this priority: compile jobs and the UI cannot preempt the loop.
    RealTime(i32),
    /// Raised nice value (less preemption, no guarantee).
    Nice(i32),
    /// Normal scheduling; the reason the raise was refused.
    Normal(String),
}

impl std::fmt::Display for LoopPriority {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LoopPriority::RealTime(p) => write!(f, "real-time priority (SCHED_FIFO {p})"),
            LoopPriority::Nice(n) => write!(f, "raised priority (nice {n})"),
            LoopPriority::Normal(why) => write!(
                f,
                "normal priority ({why}; allow `ulimit -r 20` or CAP_SYS_NICE for steadier timing)"
            ),
        }
    }
}

/// Give the calling thread (the control loop) real-time priority if the system allows it, else a
/// better nice value, else leave it. On a shared 2-core machine this is what keeps the 50 Hz period
/// steady while compilers or the encoder run. Never fails: the result says what was obtained.
pub fn raise_loop_priority() -> LoopPriority {
    #[cfg(target_os = "linux")]
    {
        const FIFO_PRIORITY: i32 = 20;
        const NICE: i32 = -10;
        let param = libc::sched_param {
            sched_priority: FIFO_PRIORITY,
        };
        // SAFETY: plain syscalls on the calling thread with a valid, initialised parameter struct.
        unsafe {
            if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 {
                return LoopPriority::RealTime(FIFO_PRIORITY);
            }
            let fifo_err = std::io::Error::last_os_error();
            // On Linux the nice value is per thread: `who` = this thread's id.
            let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
            if libc::setpriority(libc::PRIO_PROCESS, tid, NICE) == 0 {
                return LoopPriority::Nice(NICE);
            }
            LoopPriority::Normal(format!("SCHED_FIFO refused: {fifo_err}"))
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        LoopPriority::Normal("not supported on this platform".into())
    }
}
