//! The loop's own timing: the period between successive tick starts (median and p99 over a recent
//! window, worst since start), the rate over the last second, and compute time per tick.

use crate::runtime::LoopStats;
use std::collections::VecDeque;

/// Periods kept for the median / p99 (10 s at 50 Hz).
const WINDOW: usize = 500;
/// `keep_all` keeps at most this many periods (2 h at 50 Hz, ~3 MB), so a console left running for
/// days cannot grow without bound; the session statistics then cover the first two hours.
pub const KEEP_ALL_MAX: usize = 360_000;
/// Recompute the order statistics every this many ticks (sorting 500 numbers every tick is waste).
const REFRESH_EVERY: u64 = 25;

#[derive(Debug, Clone)]
pub struct PeriodStats {
    periods: VecDeque<f64>,
    last_start: Option<f64>,
    stats: LoopStats,
    /// Every period since start, kept only when asked (benchmarks want the whole distribution).
    all: Option<Vec<f64>>,
    all_compute: Option<Vec<f64>>,
}

impl PeriodStats {
    pub fn new(keep_all: bool) -> Self {
        PeriodStats {
            periods: VecDeque::with_capacity(WINDOW),
            last_start: None,
            stats: LoopStats::default(),
            all: keep_all.then(Vec::new),
            all_compute: keep_all.then(Vec::new),
        }
    }

    /// Record the start of a tick (measured time, s).
    pub fn tick_started(&mut self, t: f64) {
        self.stats.ticks += 1;
        if let Some(prev) = self.last_start {
            let p = t - prev;
            if self.periods.len() == WINDOW {
                self.periods.pop_front();
            }
            self.periods.push_back(p);
            if let Some(all) = self.all.as_mut().filter(|a| a.len() < KEEP_ALL_MAX) {
                all.push(p);
            }
            if p > self.stats.period_worst {
                self.stats.period_worst = p;
            }
            if self.stats.ticks.is_multiple_of(REFRESH_EVERY) || self.periods.len() < 3 {
                self.refresh();
            }
        }
        self.last_start = Some(t);
    }

    pub fn tick_finished(&mut self, compute_s: f64, overruns: u64) {
        self.stats.compute_last = compute_s;
        if let Some(all) = self.all_compute.as_mut().filter(|a| a.len() < KEEP_ALL_MAX) {
            all.push(compute_s);
        }
        self.stats.overruns = overruns;
    }

    fn refresh(&mut self) {
        let mut v: Vec<f64> = self.periods.iter().copied().collect();
        v.sort_by(f64::total_cmp);
        self.stats.period_median = quantile(&v, 0.5);
        self.stats.period_p99 = quantile(&v, 0.99);
        // Rate over the last second's worth of periods.
        let mut sum = 0.0;
        let mut n = 0usize;
        for p in self.periods.iter().rev() {
            sum += p;
            n += 1;
            if sum >= 1.0 {
                break;
            }
        }
        self.stats.rate_hz = if sum > 0.0 { n as f64 / sum } else { 0.0 };
    }

    pub fn stats(&self) -> LoopStats {
        self.stats
    }

    /// Every tick's compute time since start (when constructed with `keep_all`).
    pub fn all_compute(&self) -> Option<&[f64]> {
        self.all_compute.as_deref()
    }

    /// Every period since start (when constructed with `keep_all`).
    pub fn all_periods(&self) -> Option<&[f64]> {
        self.all.as_deref()
    }
}

/// Nearest-rank quantile of sorted values (0 for none).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_p99_worst_and_rate_of_a_known_sequence() {
        let mut s = PeriodStats::new(true);
        let mut t = 0.0;
        s.tick_started(t);
        // 198 periods of 20 ms, one of 45 ms (the 200th tick refreshes the order statistics).
        for k in 0..199 {
            t += if k == 50 { 0.045 } else { 0.02 };
            s.tick_started(t);
        }
        let st = s.stats();
        assert_eq!(st.ticks, 200);
        assert!((st.period_median - 0.02).abs() < 1e-12);
        assert!((st.period_worst - 0.045).abs() < 1e-12);
        assert!((st.period_p99 - 0.02).abs() < 1e-12, "{}", st.period_p99);
        assert!((st.rate_hz - 50.0).abs() < 1.5, "{}", st.rate_hz);
        assert_eq!(s.all_periods().map(|a| a.len()), Some(199));
    }

    #[test]
    fn quantile_is_nearest_rank() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.5), 2.0);
        assert_eq!(quantile(&v, 0.99), 4.0);
        assert_eq!(quantile(&[], 0.5), 0.0);
    }
}
