//! The G4 foot-tap gesture (SPEC §6 "Tap gesture", G4 §4.1, alg. 4.1): a matched filter on the foot
//! sensor's z position and first orientation value, at the sensor rate. A template recorded once
//! (`TapTemplate`) is compared sample by sample with the most recent live samples (`TapDetector`, a
//! ring buffer: O(template length) per sample, no allocation per sample); `TapRoutine` is G4's
//! record / test / operational state machine for the lead's buttons. Pure: no I/O, no clock (time is
//! an argument, seconds, the receipt time the tracker bank uses). It may not touch the robot, the UI or
//! the tracker bank (the caller feeds it foot samples and calls `reset` on bad health).
//!
//! **The score** of a window (template length, the newest live samples): per channel the samples are
//! shifted so the first is 0, then so the minimum is 0 (the two shifts together subtract the window's
//! minimum, which is how it is computed), the orientation channel is weighted by
//! `TapConfig::orientation_weight_m` (metres per unit of quaternion x), the stacked vector [z; w·o] is
//! normalised to unit length, and the score is its scalar product with the template's vector treated the
//! same way: ∈ [0, 1] because both are non-negative, 1 = identical shape. A tap fires when the score ≥
//! `threshold`, the window's z peak-to-peak ≥ `min_peak_to_peak_m` and ≥ `refractory_s` passed since the
//! last one.
//!
//! **Rates.** Template and live stream are compared index by index, so both must be at the same rate.
//! The template is kept with its own timestamps; the detector measures the live period (the mean of the
//! first `RATE_INTERVALS` sample intervals it sees, without a gap) and resamples the template onto that period by linear
//! interpolation (once; it allocates only then). A template recorded at 120 Hz therefore works on a 60 Hz
//! or a 240 Hz stream, as far as the interpolation and the coarser sampling allow.
//!
//! **Gaps.** The detector never scores a window that spans a gap: an interval longer than
//! `max_gap_periods` live periods (3 by default: 25 ms at 120 Hz) drops the window, and so does
//! `reset()`, which the caller must call whenever the foot sensor is stale, lost, frozen or flipped. The
//! window then has to refill with fresh samples (one template length) before anything can fire. A
//! sample whose time does not increase is ignored.

use crate::teleop::TapRefusal;

/// Intervals measured before the live period is known: their mean (receipt-time jitter averages out:
/// ±2 ms over 32 periods of 8.3 ms is ±1.5 %), unless one is over `max_gap_periods` times their median
/// (a gap: the measurement starts again).
pub const RATE_INTERVALS: usize = 32;
/// Samples a recording may collect before `finish_record` refuses it (68 s at 120 Hz).
pub const MAX_RECORD_SAMPLES: usize = 8192;
/// Relative difference between the template's and the live period above which the template is
/// resampled onto the live period (below it, only onto a uniform grid at its own period).
const RATE_TOLERANCE: f64 = 0.02;

/// The gesture's tunables (the lead's `[gesture]` section maps onto these names).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TapConfig {
    /// Minimum score (0..1] for a tap (SPEC: 0.85).
    pub threshold: f64,
    /// Minimum z peak-to-peak (m) within the window (SPEC: 1 cm): a still foot never taps.
    pub min_peak_to_peak_m: f64,
    /// Minimum time (s) between two taps (SPEC: 1 s).
    pub refractory_s: f64,
    /// Longest template (s) after trimming the quiet ends of the recording.
    pub max_template_s: f64,
    /// Fewest samples in a template after trimming.
    pub min_template_samples: usize,
    /// Weight (m per unit of quaternion x) of the orientation channel against z: 0.1 makes a 10° ankle
    /// rotation (Δqx ≈ 0.087) count like 8.7 mm of lift, so the lift dominates as it does in a tap.
    pub orientation_weight_m: f64,
    /// An interval longer than this many live periods is a gap: the window is dropped.
    pub max_gap_periods: f64,
    /// Quiet time (s) kept before the first and after the last motion when a recording is trimmed.
    pub template_margin_s: f64,
}

impl Default for TapConfig {
    fn default() -> Self {
        TapConfig {
            threshold: 0.85,
            min_peak_to_peak_m: 0.01,
            refractory_s: 1.0,
            max_template_s: 3.0,
            min_template_samples: 12,
            orientation_weight_m: 0.1,
            max_gap_periods: 3.0,
            template_margin_s: 0.1,
        }
    }
}

impl TapConfig {
    /// Checks every value; the error names the key (`gesture.<field>`), the value and the valid range.
    pub fn validate(&self) -> Result<(), String> {
        let bad = |key: &str, v: f64, want: &str| {
            Err(format!(
                "gesture.{key} = {v} is out of range: it must be {want}"
            ))
        };
        if !(self.threshold > 0.0 && self.threshold <= 1.0) {
            return bad(
                "threshold",
                self.threshold,
                "within 0 < x ≤ 1 (0.85 is G4's)",
            );
        }
        if !(self.min_peak_to_peak_m.is_finite() && self.min_peak_to_peak_m >= 0.0) {
            return bad(
                "min_peak_to_peak_m",
                self.min_peak_to_peak_m,
                "≥ 0 m (0.01 is 1 cm)",
            );
        }
        if !(self.refractory_s.is_finite() && self.refractory_s >= 0.0) {
            return bad("refractory_s", self.refractory_s, "≥ 0 s (1.0 by default)");
        }
        if !(self.max_template_s.is_finite() && self.max_template_s > 0.0) {
            return bad(
                "max_template_s",
                self.max_template_s,
                "> 0 s (3.0 by default)",
            );
        }
        if self.min_template_samples < 4 {
            return bad(
                "min_template_samples",
                self.min_template_samples as f64,
                "≥ 4 samples (12 by default: 0.1 s at 120 Hz)",
            );
        }
        if !(self.orientation_weight_m.is_finite() && self.orientation_weight_m >= 0.0) {
            return bad(
                "orientation_weight_m",
                self.orientation_weight_m,
                "≥ 0 m (0 ignores the orientation; 0.1 by default)",
            );
        }
        if !(self.max_gap_periods.is_finite() && self.max_gap_periods >= 1.5) {
            return bad(
                "max_gap_periods",
                self.max_gap_periods,
                "≥ 1.5 sample periods (3 by default)",
            );
        }
        if !(self.template_margin_s.is_finite() && self.template_margin_s >= 0.0) {
            return bad(
                "template_margin_s",
                self.template_margin_s,
                "≥ 0 s (0.1 by default)",
            );
        }
        Ok(())
    }
}

/// What the filter uses of one foot sample: time (s), position z (m), orientation's first value (the
/// quaternion's x as published [x, y, z, w], after the sign continuity below).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootSample {
    pub t: f64,
    pub z: f64,
    pub o: f64,
}

/// q and −q are the same rotation; a bridge may publish either. Keep the sign continuous with the
/// previous sample (the first one with w ≥ 0) so that o does not jump. `q` must be finite.
fn continuous_x(q: [f64; 4], prev: Option<[f64; 4]>) -> ([f64; 4], bool) {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(0.5..=1.5).contains(&n) {
        return (q, false);
    }
    let mut q = q.map(|v| v / n);
    let flip = match prev {
        Some(p) => q.iter().zip(p).map(|(a, b)| a * b).sum::<f64>() < 0.0,
        None => q[3] < 0.0,
    };
    if flip {
        q = q.map(|v| -v);
    }
    (q, true)
}

/// Why a recording was refused: its kind (for the core's message) and the full text (what to redo).
#[derive(Debug, Clone, PartialEq)]
pub struct Refusal {
    pub kind: TapRefusal,
    pub text: String,
}

impl Refusal {
    fn new(kind: TapRefusal, text: String) -> Refusal {
        Refusal { kind, text }
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

/// A recorded gesture: the samples the filter compares against, trimmed to the motion plus
/// `template_margin_s` of quiet each side, times starting at 0.
#[derive(Debug, Clone, PartialEq)]
pub struct TapTemplate {
    pub samples: Vec<FootSample>,
}

const REDO: &str = "record again: tap twice, firmly, while holding the record button";

impl TapTemplate {
    /// Builds a template from raw foot samples (t s, position m, quaternion [x, y, z, w]) as recorded
    /// while the button was held. Refuses (saying what to redo) a recording with bad samples, times
    /// that do not increase, no motion of at least `min_peak_to_peak_m` in z, or whose motion is
    /// shorter than `min_template_samples` or longer than `max_template_s`.
    pub fn from_samples(
        raw: &[(f64, [f64; 3], [f64; 4])],
        cfg: &TapConfig,
    ) -> Result<TapTemplate, String> {
        Self::classified(raw, cfg).map_err(|r| r.text)
    }

    /// `from_samples` with the kind of refusal, for the console's message.
    pub fn classified(
        raw: &[(f64, [f64; 3], [f64; 4])],
        cfg: &TapConfig,
    ) -> Result<TapTemplate, Refusal> {
        cfg.validate()
            .map_err(|e| Refusal::new(TapRefusal::FootBad, e))?;
        if raw.len() < cfg.min_template_samples {
            return Err(Refusal::new(TapRefusal::TooShort, format!(
                "the recording has {} foot samples, at least {} are needed: {REDO} (is the foot sensor publishing?)",
                raw.len(),
                cfg.min_template_samples
            )));
        }
        let mut samples = Vec::with_capacity(raw.len());
        let mut prev: Option<[f64; 4]> = None;
        for (i, &(t, p, q)) in raw.iter().enumerate() {
            if !t.is_finite() || p.iter().chain(&q).any(|v| !v.is_finite()) {
                return Err(Refusal::new(
                    TapRefusal::FootBad,
                    format!("sample {} of the recording is not finite: {REDO}", i + 1),
                ));
            }
            let (q, ok) = continuous_x(q, prev);
            if !ok {
                return Err(Refusal::new(TapRefusal::FootBad, format!(
                    "sample {} of the recording has a quaternion {q:?} far from unit length: {REDO}",
                    i + 1
                )));
            }
            if let Some(last) = samples.last().map(|s: &FootSample| s.t) {
                if t <= last {
                    return Err(Refusal::new(TapRefusal::FootBad, format!(
                        "sample {} of the recording is at t = {t} s, not after the one before ({last} s): times must increase",
                        i + 1
                    )));
                }
            }
            prev = Some(q);
            samples.push(FootSample {
                t,
                z: p[2],
                o: q[0],
            });
        }
        Self::trimmed(samples, cfg)
    }

    /// The validation and trimming of `from_samples` on samples already reduced to (t, z, o).
    fn trimmed(samples: Vec<FootSample>, cfg: &TapConfig) -> Result<TapTemplate, Refusal> {
        let (lo, hi) = samples
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                (lo.min(s.z), hi.max(s.z))
            });
        let pp = hi - lo;
        if pp < cfg.min_peak_to_peak_m.max(1e-9) {
            return Err(Refusal::new(TapRefusal::Flat, format!(
                "the foot hardly moved while recording (z peak-to-peak {:.1} mm, at least {:.1} mm needed): {REDO}",
                pp * 1e3,
                cfg.min_peak_to_peak_m * 1e3
            )));
        }
        // The motion: where z leaves the resting floor (the lowest fifth of its range).
        let moving = |s: &FootSample| s.z - lo > 0.2 * pp;
        let first = samples.iter().position(moving).unwrap_or(0);
        let last = samples
            .iter()
            .rposition(moving)
            .unwrap_or(samples.len() - 1);
        let (t_a, t_b) = (
            samples[first].t - cfg.template_margin_s,
            samples[last].t + cfg.template_margin_s,
        );
        let kept: Vec<FootSample> = samples
            .into_iter()
            .filter(|s| s.t >= t_a && s.t <= t_b)
            .collect();
        let t0 = kept.first().map_or(0.0, |s| s.t);
        let kept: Vec<FootSample> = kept
            .into_iter()
            .map(|s| FootSample { t: s.t - t0, ..s })
            .collect();
        let dur = kept.last().map_or(0.0, |s| s.t);
        if dur > cfg.max_template_s {
            return Err(Refusal::new(TapRefusal::TooLong, format!(
                "the motion in the recording lasts {dur:.2} s, at most {} s is allowed: tap twice, quickly and firmly, and keep the foot still before and after",
                cfg.max_template_s
            )));
        }
        if kept.len() < cfg.min_template_samples {
            return Err(Refusal::new(TapRefusal::TooShort, format!(
                "the motion in the recording is only {} samples long, at least {} are needed: {REDO}",
                kept.len(),
                cfg.min_template_samples
            )));
        }
        Ok(TapTemplate { samples: kept })
    }

    /// Duration (s) of the template.
    pub fn duration(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.t)
    }

    /// The median sample interval (s) of the template.
    pub fn period(&self) -> f64 {
        let mut d: Vec<f64> = self.samples.windows(2).map(|w| w[1].t - w[0].t).collect();
        median(&mut d).unwrap_or(1.0 / 120.0)
    }

    /// The template on a uniform grid of `period` (s) from its first sample, by linear interpolation.
    pub fn resampled(&self, period: f64) -> Vec<FootSample> {
        let s = &self.samples;
        let Some(end) = s.last().map(|l| l.t) else {
            return Vec::new();
        };
        let n = (end / period + 1e-9).floor() as usize + 1;
        let mut out = Vec::with_capacity(n);
        let mut j = 0;
        for k in 0..n {
            let t = k as f64 * period;
            while j + 2 < s.len() && s[j + 1].t < t {
                j += 1;
            }
            let (a, b) = (s[j], s[(j + 1).min(s.len() - 1)]);
            let f = if b.t > a.t {
                ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            out.push(FootSample {
                t,
                z: a.z + f * (b.z - a.z),
                o: a.o + f * (b.o - a.o),
            });
        }
        out
    }

    /// Reads a template file: JSON lines `{"t":s,"p":[x,y,z],"q":[x,y,z,w]}` (blank lines and `#`
    /// comments skipped), validated and trimmed as `from_samples`. Errors name `path:line` and what is
    /// wrong.
    pub fn from_json_lines(
        text: &str,
        path_for_errors: &str,
        cfg: &TapConfig,
    ) -> Result<TapTemplate, String> {
        let mut raw = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let l = line.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            let s =
                parse_sample_line(l).map_err(|e| format!("{path_for_errors}:{}: {e}", i + 1))?;
            raw.push(s);
        }
        Self::from_samples(&raw, cfg).map_err(|e| format!("{path_for_errors}: {e}"))
    }

    /// The template as JSON lines in the same format. Only z and the quaternion's x are kept, so a line
    /// reads `{"t":…,"p":[0,0,z],"q":[o,0,0,√(1−o²)]}`: what the filter needs, read back identically.
    pub fn to_json_lines(&self) -> String {
        let mut s = String::new();
        for f in &self.samples {
            let w = (1.0 - f.o * f.o).max(0.0).sqrt();
            s.push_str(&format!(
                "{{\"t\":{},\"p\":[0,0,{}],\"q\":[{},0,0,{}]}}\n",
                f.t, f.z, f.o, w
            ));
        }
        s
    }
}

/// One foot sample line `{"t":s,"p":[x,y,z],"q":[x,y,z,w]}` (the template file and the CLI's stdin).
pub fn parse_sample_line(line: &str) -> Result<(f64, [f64; 3], [f64; 4]), String> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Line {
        t: f64,
        p: [f64; 3],
        q: [f64; 4],
    }
    let l: Line = serde_json::from_str(line)
        .map_err(|e| format!("expected {{\"t\":s,\"p\":[x,y,z],\"q\":[x,y,z,w]}}: {e}"))?;
    if !l.t.is_finite() || l.p.iter().chain(&l.q).any(|v| !v.is_finite()) {
        return Err("t, p and q must be finite numbers".to_string());
    }
    let n = l.q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(0.5..=1.5).contains(&n) {
        return Err(format!(
            "\"q\" = {:?} is not a unit quaternion [x, y, z, w] (norm {n:.3})",
            l.q
        ));
    }
    Ok((l.t, l.p, l.q))
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// A detected tap: the time of the sample that completed it and its score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TapEvent {
    pub t: f64,
    pub score: f64,
}

/// The template, prepared for one live period: unit vector [z; w·o] after the min shift.
#[derive(Debug, Clone, PartialEq)]
struct Prepared {
    period: f64,
    uz: Vec<f64>,
    uo: Vec<f64>,
}

impl Prepared {
    fn new(template: &TapTemplate, period: f64, w: f64) -> Prepared {
        let s = template.resampled(period);
        let zmin = s.iter().map(|f| f.z).fold(f64::INFINITY, f64::min);
        let omin = s.iter().map(|f| f.o).fold(f64::INFINITY, f64::min);
        let mut uz: Vec<f64> = s.iter().map(|f| f.z - zmin).collect();
        let mut uo: Vec<f64> = s.iter().map(|f| w * (f.o - omin)).collect();
        let n = uz.iter().chain(&uo).map(|v| v * v).sum::<f64>().sqrt();
        if n > 0.0 {
            uz.iter_mut().chain(uo.iter_mut()).for_each(|v| *v /= n);
        }
        Prepared { period, uz, uo }
    }
}

/// The live matched filter (operational routine).
#[derive(Debug, Clone, PartialEq)]
pub struct TapDetector {
    cfg: TapConfig,
    template: TapTemplate,
    prep: Prepared,
    /// The live period once measured.
    live_period: Option<f64>,
    intervals: [f64; RATE_INTERVALS],
    n_intervals: usize,
    /// Ring buffer of the window (z, o), `next` = the slot the next sample goes to.
    z: Vec<f64>,
    o: Vec<f64>,
    next: usize,
    len: usize,
    last_t: Option<f64>,
    last_q: Option<[f64; 4]>,
    last_tap: Option<f64>,
    score: f64,
    gaps: u64,
}

impl TapDetector {
    /// A detector for `template`; `cfg` must be valid (`TapConfig::validate`).
    pub fn new(cfg: TapConfig, template: TapTemplate) -> TapDetector {
        let prep = Prepared::new(&template, template.period(), cfg.orientation_weight_m);
        let n = prep.uz.len();
        TapDetector {
            cfg,
            template,
            prep,
            live_period: None,
            intervals: [0.0; RATE_INTERVALS],
            n_intervals: 0,
            z: vec![0.0; n],
            o: vec![0.0; n],
            next: 0,
            len: 0,
            last_t: None,
            last_q: None,
            last_tap: None,
            score: 0.0,
            gaps: 0,
        }
    }

    /// One foot sample (receipt time `t` s, position m, quaternion [x, y, z, w]); a tap when this sample
    /// completes one. A non-finite or non-unit sample drops the window (it is a bad sensor).
    pub fn push(&mut self, t: f64, p: [f64; 3], q: [f64; 4]) -> Option<TapEvent> {
        if !t.is_finite() || p.iter().chain(&q).any(|v| !v.is_finite()) {
            self.reset();
            return None;
        }
        let (q, ok) = continuous_x(q, self.last_q);
        if !ok {
            self.reset();
            return None;
        }
        if let Some(last) = self.last_t {
            let dt = t - last;
            if dt <= 0.0 {
                return None;
            }
            match self.live_period {
                Some(period) if dt > self.cfg.max_gap_periods * period => {
                    self.gaps += 1;
                    self.drop_window();
                }
                Some(_) => {}
                None => self.measure(dt),
            }
        }
        self.last_t = Some(t);
        self.last_q = Some(q);
        let n = self.z.len();
        self.z[self.next] = p[2];
        self.o[self.next] = q[0];
        self.next = (self.next + 1) % n;
        self.len = (self.len + 1).min(n);
        if self.len < n || self.live_period.is_none() {
            self.score = 0.0;
            return None;
        }
        let (score, pp) = self.window_score();
        self.score = score;
        let rested = self.last_tap.is_none_or(|l| t - l >= self.cfg.refractory_s);
        if score >= self.cfg.threshold && pp >= self.cfg.min_peak_to_peak_m && rested {
            self.last_tap = Some(t);
            return Some(TapEvent { t, score });
        }
        None
    }

    /// Collects the first intervals; at `RATE_INTERVALS` the live period is their mean (or, when one
    /// of them is a gap against their median, the measurement starts again) and the template is
    /// resampled onto it if it differs.
    fn measure(&mut self, dt: f64) {
        self.intervals[self.n_intervals] = dt;
        self.n_intervals += 1;
        if self.n_intervals < RATE_INTERVALS {
            return;
        }
        self.n_intervals = 0;
        let mut d = self.intervals;
        let med = median(&mut d).unwrap_or(dt);
        if d.iter().any(|&x| x > self.cfg.max_gap_periods * med) {
            self.gaps += 1;
            self.drop_window();
            return;
        }
        let period = d.iter().sum::<f64>() / RATE_INTERVALS as f64;
        self.live_period = Some(period);
        if ((period / self.prep.period) - 1.0).abs() > RATE_TOLERANCE {
            self.prep = Prepared::new(&self.template, period, self.cfg.orientation_weight_m);
            let n = self.prep.uz.len();
            self.z = vec![0.0; n];
            self.o = vec![0.0; n];
            self.drop_window();
        }
    }

    /// (score, z peak-to-peak) of the full window.
    fn window_score(&self) -> (f64, f64) {
        let (mut zmin, mut zmax, mut omin) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY);
        for (&z, &o) in self.z.iter().zip(&self.o) {
            zmin = zmin.min(z);
            zmax = zmax.max(z);
            omin = omin.min(o);
        }
        let w = self.cfg.orientation_weight_m;
        let (mut dot, mut nn) = (0.0, 0.0);
        // Oldest first: the slots from `next` to the end, then from 0.
        let (zb, za) = self.z.split_at(self.next);
        let (ob, oa) = self.o.split_at(self.next);
        let live = za.iter().chain(zb).zip(oa.iter().chain(ob));
        for ((&z, &o), (&uz, &uo)) in live.zip(self.prep.uz.iter().zip(&self.prep.uo)) {
            let (dz, d_o) = (z - zmin, w * (o - omin));
            dot += dz * uz + d_o * uo;
            nn += dz * dz + d_o * d_o;
        }
        let score = if nn > 0.0 {
            (dot / nn.sqrt()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (score, zmax - zmin)
    }

    fn drop_window(&mut self) {
        self.len = 0;
        self.next = 0;
        self.score = 0.0;
    }

    /// Drops the window: call it whenever the foot sensor is stale, lost, frozen or flipped. Nothing
    /// fires until a whole template length of fresh samples has arrived. The refractory time and the
    /// measured rate are kept.
    pub fn reset(&mut self) {
        self.drop_window();
        self.last_t = None;
        self.last_q = None;
    }

    /// The latest window's score (0 while the window fills), for a live display.
    pub fn score(&self) -> f64 {
        self.score
    }

    /// The window's length in samples (the template at the live rate).
    pub fn window_len(&self) -> usize {
        self.z.len()
    }

    /// The live period (s) once measured.
    pub fn live_period(&self) -> Option<f64> {
        self.live_period
    }

    /// Gaps in the timestamps that dropped the window so far.
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    pub fn template(&self) -> &TapTemplate {
        &self.template
    }

    pub fn config(&self) -> &TapConfig {
        &self.cfg
    }

    /// Whether the latest window's z peak-to-peak passes the gate (for the test routine).
    fn window_moves(&self) -> bool {
        self.len == self.z.len()
            && self.live_period.is_some()
            && self.window_score().1 >= self.cfg.min_peak_to_peak_m
    }
}

/// Where the routine is (for the console).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TapPhase {
    /// No template yet: record one.
    NoTemplate,
    /// The record button is held: samples are collected.
    Recording { since: f64 },
    /// A template exists but has not passed a test: nothing fires.
    Untested,
    /// The test button is held: the best score so far.
    Testing { since: f64, best: f64 },
    /// Detecting continuously.
    Operational,
}

/// The outcome of a test: the best score while the test button was held (windows whose z moved at
/// least `min_peak_to_peak_m`), and whether it reached the threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestResult {
    pub best_score: f64,
    pub passed: bool,
}

/// G4's three routines (alg. 4.1): *record* (button held: the template is captured), *test* (button
/// held, the operator taps again: the best score must pass the threshold), *operational* (detect
/// continuously). The caller feeds every foot sample to `push` and calls `reset` on bad foot health.
#[derive(Debug, Clone, PartialEq)]
pub struct TapRoutine {
    cfg: TapConfig,
    phase: TapPhase,
    recording: Vec<(f64, [f64; 3], [f64; 4])>,
    /// The phase to go back to when a recording is refused.
    before_record: TapPhase,
    /// The foot sensor went bad during the recording.
    spoilt: bool,
    detector: Option<TapDetector>,
}

impl TapRoutine {
    /// A routine without a template; `cfg` must be valid.
    pub fn new(cfg: TapConfig) -> TapRoutine {
        TapRoutine {
            cfg,
            phase: TapPhase::NoTemplate,
            recording: Vec::new(),
            before_record: TapPhase::NoTemplate,
            spoilt: false,
            detector: None,
        }
    }

    /// A routine with a saved template: operational at once if `tested`, else it waits for a test.
    pub fn with_template(cfg: TapConfig, template: TapTemplate, tested: bool) -> TapRoutine {
        let mut r = TapRoutine::new(cfg);
        r.detector = Some(TapDetector::new(cfg, template));
        r.phase = if tested {
            TapPhase::Operational
        } else {
            TapPhase::Untested
        };
        r
    }

    pub fn phase(&self) -> TapPhase {
        self.phase
    }

    pub fn template(&self) -> Option<&TapTemplate> {
        self.detector.as_ref().map(|d| d.template())
    }

    /// The latest score (0 without a template), for a live display.
    pub fn score(&self) -> f64 {
        self.detector.as_ref().map_or(0.0, |d| d.score())
    }

    /// The record button went down: collect samples (detection is off until a test passes).
    pub fn start_record(&mut self, t: f64) {
        if !matches!(self.phase, TapPhase::Recording { .. }) {
            self.before_record = match self.phase {
                TapPhase::Testing { .. } => TapPhase::Untested,
                p => p,
            };
        }
        self.recording.clear();
        self.spoilt = false;
        self.phase = TapPhase::Recording { since: t };
    }

    /// The record button went up: the new template (the routine then waits for a test), or why it was
    /// refused (the previous template and phase stay).
    pub fn finish_record(&mut self, _t: f64) -> Result<TapTemplate, Refusal> {
        if !matches!(self.phase, TapPhase::Recording { .. }) {
            return Err(Refusal::new(
                TapRefusal::TooShort,
                "not recording: hold the record button while tapping".to_string(),
            ));
        }
        let raw = std::mem::take(&mut self.recording);
        let result = if self.spoilt {
            Err(Refusal::new(TapRefusal::FootBad, "the foot sensor dropped out (stale, lost, frozen or flipped) while recording: check it, then record again".to_string()))
        } else if raw.len() >= MAX_RECORD_SAMPLES {
            Err(Refusal::new(TapRefusal::TooLong, format!(
                "the record button was held for more than {MAX_RECORD_SAMPLES} samples: hold it only while you tap twice"
            )))
        } else {
            TapTemplate::classified(&raw, &self.cfg)
        };
        match &result {
            Ok(tpl) => {
                self.detector = Some(TapDetector::new(self.cfg, tpl.clone()));
                self.phase = TapPhase::Untested;
            }
            Err(_) => self.phase = self.before_record,
        }
        result
    }

    /// The test button went down: the operator taps again; the best score is kept.
    pub fn start_test(&mut self, t: f64) -> Result<(), String> {
        if self.detector.is_none() || matches!(self.phase, TapPhase::Recording { .. }) {
            return Err(
                "no template to test: record one first (hold the record button and tap twice)"
                    .to_string(),
            );
        }
        self.phase = TapPhase::Testing {
            since: t,
            best: 0.0,
        };
        Ok(())
    }

    /// The test button went up: passed → operational (the window is dropped so the test's own tap
    /// cannot fire); failed → untested.
    pub fn finish_test(&mut self, _t: f64) -> Result<TestResult, String> {
        let TapPhase::Testing { best, .. } = self.phase else {
            return Err("not testing: hold the test button while tapping".to_string());
        };
        let passed = best >= self.cfg.threshold;
        if passed {
            if let Some(d) = self.detector.as_mut() {
                d.reset();
            }
            self.phase = TapPhase::Operational;
        } else {
            self.phase = TapPhase::Untested;
        }
        Ok(TestResult {
            best_score: best,
            passed,
        })
    }

    /// One foot sample. The detector sees every sample (so its window is warm when a test starts);
    /// only the operational phase returns taps.
    pub fn push(&mut self, t: f64, p: [f64; 3], q: [f64; 4]) -> Option<TapEvent> {
        if let TapPhase::Recording { .. } = self.phase {
            if self.recording.len() < MAX_RECORD_SAMPLES {
                self.recording.push((t, p, q));
            }
        }
        let d = self.detector.as_mut()?;
        let ev = d.push(t, p, q);
        match &mut self.phase {
            TapPhase::Testing { best, .. } => {
                if d.window_moves() {
                    *best = best.max(d.score());
                }
                None
            }
            TapPhase::Operational => ev,
            _ => None,
        }
    }

    /// The foot sensor is stale, lost, frozen or flipped: drop the window; a recording in progress is
    /// spoilt (`finish_record` refuses it).
    pub fn reset(&mut self) {
        if let Some(d) = self.detector.as_mut() {
            d.reset();
        }
        if let TapPhase::Recording { .. } = self.phase {
            self.spoilt = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: f64 = 120.0;

    /// A smooth bump of height `a` (m) from `t0` lasting `d` s.
    fn bump(t: f64, t0: f64, d: f64, a: f64) -> f64 {
        if t < t0 || t > t0 + d {
            0.0
        } else {
            a * (std::f64::consts::PI * (t - t0) / d).sin().powi(2)
        }
    }

    /// Lift and pitch of a double tap starting at `t0`: taps `gap` s apart, each `d` s.
    fn double(t: f64, t0: f64, gap: f64, d: f64, a: f64) -> f64 {
        bump(t, t0, d, a) + bump(t, t0 + gap, d, a)
    }

    /// Samples at `rate` from `t0` for `dur` s, z = 0.1 + lift(t), pitch = 6 rad/m · lift.
    fn trace(
        t0: f64,
        dur: f64,
        rate: f64,
        lift: impl Fn(f64) -> f64,
    ) -> Vec<(f64, [f64; 3], [f64; 4])> {
        let n = (dur * rate).round() as usize;
        (0..n)
            .map(|k| {
                let t = t0 + k as f64 / rate;
                let l = lift(t);
                let th = 0.2 + 6.0 * l;
                (
                    t,
                    [0.3, 0.2, 0.1 + l],
                    [(th / 2.0).sin(), 0.0, 0.0, (th / 2.0).cos()],
                )
            })
            .collect()
    }

    fn template() -> TapTemplate {
        let raw = trace(0.0, 1.5, RATE, |t| double(t, 0.4, 0.25, 0.2, 0.03));
        TapTemplate::from_samples(&raw, &TapConfig::default()).unwrap()
    }

    fn run(d: &mut TapDetector, s: &[(f64, [f64; 3], [f64; 4])]) -> Vec<TapEvent> {
        s.iter().filter_map(|&(t, p, q)| d.push(t, p, q)).collect()
    }

    #[test]
    fn the_default_config_is_valid_and_bad_values_name_their_key() {
        TapConfig::default().validate().unwrap();
        let e = TapConfig {
            threshold: 1.2,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("gesture.threshold = 1.2"), "{e}");
        let e = TapConfig {
            max_gap_periods: 1.0,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("gesture.max_gap_periods"), "{e}");
        let e = TapConfig {
            min_template_samples: 2,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("gesture.min_template_samples"), "{e}");
    }

    #[test]
    fn a_template_is_trimmed_to_the_motion_and_refused_when_flat_short_or_long() {
        let t = template();
        // Motion from 0.4 to 0.85 s, plus 0.1 s each side (the 20 % level cuts a little off each end).
        assert!((0.45..=0.66).contains(&t.duration()), "{}", t.duration());
        assert_eq!(t.samples[0].t, 0.0);
        assert!((t.period() - 1.0 / RATE).abs() < 1e-9);
        let cfg = TapConfig::default();
        let flat = trace(0.0, 1.0, RATE, |_| 0.004);
        let e = TapTemplate::from_samples(&flat, &cfg).unwrap_err();
        assert!(
            e.contains("hardly moved")
                && e.contains("tap twice, firmly, while holding the record button"),
            "{e}"
        );
        let e = TapTemplate::from_samples(&trace(0.0, 0.05, RATE, |_| 0.0), &cfg).unwrap_err();
        assert!(e.contains("6 foot samples, at least 12"), "{e}");
        let slow = trace(0.0, 6.0, RATE, |t| double(t, 0.5, 2.5, 2.0, 0.03));
        let e = TapTemplate::from_samples(&slow, &cfg).unwrap_err();
        assert!(e.contains("at most 3 s"), "{e}");
        let mut back = trace(0.0, 1.0, RATE, |t| bump(t, 0.2, 0.3, 0.03));
        back[5].0 = back[4].0;
        let e = TapTemplate::from_samples(&back, &cfg).unwrap_err();
        assert!(
            e.contains("sample 6") && e.contains("times must increase"),
            "{e}"
        );
    }

    #[test]
    fn the_json_lines_file_round_trips_and_errors_name_file_and_line() {
        let cfg = TapConfig::default();
        let t = template();
        let text = t.to_json_lines();
        let back =
            TapTemplate::from_json_lines(&format!("# saved\n\n{text}"), "tap.jsonl", &cfg).unwrap();
        assert_eq!(back.samples.len(), t.samples.len());
        for (a, b) in back.samples.iter().zip(&t.samples) {
            assert!(
                (a.t - b.t).abs() < 1e-12 && (a.z - b.z).abs() < 1e-12 && (a.o - b.o).abs() < 1e-12
            );
        }
        let e = TapTemplate::from_json_lines(
            "{\"t\":0,\"p\":[0,0,0],\"q\":[0,0,0,1]}\n{\"t\":1,\"p\":[0,0]}\n",
            "tap.jsonl",
            &cfg,
        )
        .unwrap_err();
        assert!(
            e.starts_with("tap.jsonl:2: expected {\"t\":s,\"p\":[x,y,z],\"q\":[x,y,z,w]}"),
            "{e}"
        );
        let e = TapTemplate::from_json_lines(
            "{\"t\":0,\"p\":[0,0,0],\"q\":[0,0,0,3]}\n",
            "tap.jsonl",
            &cfg,
        )
        .unwrap_err();
        assert!(
            e.starts_with("tap.jsonl:1:") && e.contains("unit quaternion"),
            "{e}"
        );
        let e = TapTemplate::from_json_lines(
            "{\"t\":0,\"p\":[0,0,0],\"q\":[0,0,0,1]}\n",
            "tap.jsonl",
            &cfg,
        )
        .unwrap_err();
        assert!(
            e.starts_with("tap.jsonl: the recording has 1 foot samples"),
            "{e}"
        );
    }

    #[test]
    fn identical_windows_score_one_and_offsets_do_not_matter() {
        let tpl = template();
        let mut d = TapDetector::new(TapConfig::default(), tpl);
        // The same double tap 5 cm higher and later: a tap with a score of ~1, once.
        let s = trace(10.0, 2.0, RATE, |t| 0.05 + double(t, 10.5, 0.25, 0.2, 0.03));
        let ev = run(&mut d, &s);
        assert_eq!(ev.len(), 1, "{ev:?}");
        assert!(ev[0].t > 10.5 && ev[0].t < 11.2, "{ev:?}");
        let best = s
            .iter()
            .map(|&(t, p, q)| {
                d.push(t + 5.0, p, q);
                d.score()
            })
            .fold(0.0, f64::max);
        assert!(best > 0.999, "{best}");
        assert!(d.window_len() > 50);
    }

    #[test]
    fn the_gates_threshold_peak_to_peak_and_refractory_hold() {
        let tpl = template();
        let cfg = TapConfig::default();
        // A single tap: about 1/√2 of a double one.
        let mut d = TapDetector::new(cfg, tpl.clone());
        assert!(run(&mut d, &trace(0.0, 3.0, RATE, |t| bump(t, 1.0, 0.2, 0.03))).is_empty());
        // The same double tap 5 mm high: the right shape, too small.
        let mut d = TapDetector::new(cfg, tpl.clone());
        assert!(run(
            &mut d,
            &trace(0.0, 3.0, RATE, |t| double(t, 1.0, 0.25, 0.2, 0.005))
        )
        .is_empty());
        let mut d = TapDetector::new(
            TapConfig {
                min_peak_to_peak_m: 0.004,
                ..cfg
            },
            tpl.clone(),
        );
        assert_eq!(
            run(
                &mut d,
                &trace(0.0, 3.0, RATE, |t| double(t, 1.0, 0.25, 0.2, 0.005))
            )
            .len(),
            1
        );
        // Two double taps 0.7 s apart: the second is within the refractory second; 1.3 s apart: both.
        for (gap, n) in [(0.7, 1), (1.3, 2)] {
            let mut d = TapDetector::new(cfg, tpl.clone());
            let s = trace(0.0, 4.0, RATE, |t| {
                double(t, 1.0, 0.25, 0.2, 0.03) + double(t, 1.0 + gap, 0.25, 0.2, 0.03)
            });
            assert_eq!(run(&mut d, &s).len(), n, "gap {gap}");
        }
    }

    #[test]
    fn nothing_fires_across_a_gap_or_a_reset() {
        let tpl = template();
        let cfg = TapConfig::default();
        let s = trace(0.0, 3.0, RATE, |t| double(t, 1.0, 0.25, 0.2, 0.03));
        let mut d = TapDetector::new(cfg, tpl.clone());
        assert_eq!(run(&mut d, &s).len(), 1, "the trace taps");
        // 4 samples missing (5 periods) in the middle of the tap: never fires.
        let gappy: Vec<_> = s
            .iter()
            .copied()
            .filter(|&(t, ..)| !(1.2..1.235).contains(&t))
            .collect();
        let mut d = TapDetector::new(cfg, tpl.clone());
        assert!(run(&mut d, &gappy).is_empty());
        assert_eq!(d.gaps(), 1);
        // 2 missing (3 periods) is not a gap.
        let short: Vec<_> = s
            .iter()
            .copied()
            .filter(|&(t, ..)| !(1.2..1.215).contains(&t))
            .collect();
        let mut d = TapDetector::new(cfg, tpl.clone());
        assert_eq!((run(&mut d, &short).len(), d.gaps()), (1, 0));
        // A reset (bad health) in the middle of the tap: nothing; the next tap fires again.
        let mut d = TapDetector::new(cfg, tpl.clone());
        let mut ev = Vec::new();
        for &(t, p, q) in &s {
            if (t - 1.2).abs() < 0.5 / RATE {
                d.reset();
            }
            ev.extend(d.push(t, p, q));
        }
        assert!(ev.is_empty());
        assert_eq!(
            d.score(),
            0.0,
            "the refilled window is quiet… until it is full"
        );
        let later = trace(3.0, 3.0, RATE, |t| double(t, 4.0, 0.25, 0.2, 0.03));
        assert_eq!(run(&mut d, &later).len(), 1);
        // A non-finite sample is a bad sensor: the window is dropped too.
        let mut d = TapDetector::new(cfg, tpl);
        let mut ev = Vec::new();
        for &(t, p, q) in &s {
            let p = if (t - 1.2).abs() < 0.5 / RATE {
                [f64::NAN; 3]
            } else {
                p
            };
            ev.extend(d.push(t, p, q));
        }
        assert!(ev.is_empty());
    }

    #[test]
    fn a_template_at_another_rate_is_resampled_to_the_live_one() {
        let tpl = template();
        for rate in [60.0, 240.0] {
            let mut d = TapDetector::new(TapConfig::default(), tpl.clone());
            let (mut ev, mut best) = (Vec::new(), 0.0f64);
            for (t, p, q) in trace(0.0, 3.0, rate, |t| double(t, 1.0, 0.25, 0.2, 0.03)) {
                ev.extend(d.push(t, p, q));
                best = best.max(d.score());
            }
            assert!((d.live_period().unwrap() - 1.0 / rate).abs() < 1e-9);
            // It fires on the first window past the threshold; the aligned one scores ~1.
            assert_eq!(ev.len(), 1, "{rate} Hz: {ev:?}");
            assert!(
                ev[0].score >= 0.85 && best > 0.98,
                "{rate} Hz: {ev:?} {best}"
            );
            assert_eq!(
                d.window_len(),
                (tpl.duration() * rate + 1e-9).floor() as usize + 1
            );
        }
    }

    #[test]
    fn the_live_period_survives_receipt_jitter_and_a_gap_while_measuring() {
        let tpl = template();
        // ±2 ms of receipt jitter (a deterministic pattern): the mean period is within ±1.5 %, inside
        // the tolerance below which the template is not resampled.
        let s: Vec<_> = trace(0.0, 3.0, RATE, |t| double(t, 1.0, 0.25, 0.2, 0.03))
            .into_iter()
            .enumerate()
            .map(|(k, (t, p, q))| (t + 0.002 * ((k * 7919 % 13) as f64 / 6.0 - 1.0), p, q))
            .collect();
        let mut d = TapDetector::new(TapConfig::default(), tpl.clone());
        assert_eq!(run(&mut d, &s).len(), 1);
        let period = d.live_period().unwrap();
        assert!((period * RATE - 1.0).abs() <= 0.0151, "{period}");
        // A 0.1 s hole among the first intervals: measured again after it, not averaged in.
        let s: Vec<_> = trace(0.0, 3.0, RATE, |t| double(t, 1.0, 0.25, 0.2, 0.03))
            .into_iter()
            .filter(|&(t, ..)| !(0.1..0.2).contains(&t))
            .collect();
        let mut d = TapDetector::new(TapConfig::default(), tpl);
        assert_eq!(run(&mut d, &s).len(), 1);
        assert_eq!(d.gaps(), 1);
        assert!((d.live_period().unwrap() * RATE - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_quaternion_sign_flip_does_not_move_o() {
        let tpl = template();
        let s = trace(0.0, 3.0, RATE, |t| double(t, 1.0, 0.25, 0.2, 0.03));
        let scores = |flip: bool| -> Vec<f64> {
            let mut d = TapDetector::new(TapConfig::default(), tpl.clone());
            s.iter()
                .enumerate()
                .map(|(k, &(t, p, q))| {
                    d.push(t, p, if flip && k % 2 == 1 { q.map(|v| -v) } else { q });
                    d.score()
                })
                .collect()
        };
        let (a, b) = (scores(false), scores(true));
        assert!(a.iter().fold(0.0f64, |m, &v| m.max(v)) > 0.99);
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12));
    }

    #[test]
    fn record_test_and_operate() {
        let cfg = TapConfig::default();
        let mut r = TapRoutine::new(cfg);
        assert_eq!(r.phase(), TapPhase::NoTemplate);
        assert!(r.start_test(0.0).unwrap_err().contains("record one first"));
        let feed = |r: &mut TapRoutine, s: &[(f64, [f64; 3], [f64; 4])]| -> Vec<TapEvent> {
            s.iter().filter_map(|&(t, p, q)| r.push(t, p, q)).collect()
        };
        // A recording without a tap is refused and changes nothing.
        r.start_record(0.0);
        feed(&mut r, &trace(0.0, 1.0, RATE, |_| 0.0));
        assert!(r
            .finish_record(1.0)
            .unwrap_err()
            .text
            .contains("hardly moved"));
        assert_eq!(r.phase(), TapPhase::NoTemplate);
        // Record a double tap.
        r.start_record(1.0);
        assert!(matches!(r.phase(), TapPhase::Recording { .. }));
        assert!(feed(
            &mut r,
            &trace(1.0, 1.5, RATE, |t| double(t, 1.4, 0.25, 0.2, 0.03))
        )
        .is_empty());
        r.finish_record(2.5).unwrap();
        assert_eq!(r.phase(), TapPhase::Untested);
        // Untested: a tap does nothing.
        assert!(feed(
            &mut r,
            &trace(2.5, 2.0, RATE, |t| double(t, 3.0, 0.25, 0.2, 0.03))
        )
        .is_empty());
        // A test with a single tap fails…
        r.start_test(4.5).unwrap();
        feed(&mut r, &trace(4.5, 2.0, RATE, |t| bump(t, 5.0, 0.2, 0.03)));
        let res = r.finish_test(6.5).unwrap();
        assert!(
            !res.passed && res.best_score > 0.5 && res.best_score < 0.85,
            "{res:?}"
        );
        assert_eq!(r.phase(), TapPhase::Untested);
        // …one with a somewhat different double tap passes, and the test's tap does not fire after.
        r.start_test(6.5).unwrap();
        feed(
            &mut r,
            &trace(6.5, 1.2, RATE, |t| double(t, 6.8, 0.27, 0.21, 0.04)),
        );
        let res = r.finish_test(7.7).unwrap();
        assert!(res.passed && res.best_score > 0.9, "{res:?}");
        assert_eq!(r.phase(), TapPhase::Operational);
        assert!(feed(&mut r, &trace(7.7, 0.5, RATE, |_| 0.0)).is_empty());
        let ev = feed(
            &mut r,
            &trace(8.2, 2.0, RATE, |t| double(t, 8.5, 0.25, 0.2, 0.03)),
        );
        assert_eq!(ev.len(), 1, "{ev:?}");
        // A failed re-recording keeps the working template and the phase.
        r.start_record(10.2);
        assert!(r.finish_record(10.3).is_err());
        assert_eq!(r.phase(), TapPhase::Operational);
        // A foot dropout during a recording spoils it.
        r.start_record(10.3);
        feed(
            &mut r,
            &trace(10.3, 0.6, RATE, |t| double(t, 10.4, 0.25, 0.2, 0.03)),
        );
        r.reset();
        feed(&mut r, &trace(10.9, 0.6, RATE, |_| 0.0));
        assert!(r
            .finish_record(11.5)
            .unwrap_err()
            .text
            .contains("dropped out"));
        assert_eq!(r.phase(), TapPhase::Operational);
        // A saved, tested template is operational at once.
        let mut r = TapRoutine::with_template(cfg, template(), true);
        assert_eq!(
            feed(
                &mut r,
                &trace(0.0, 2.0, RATE, |t| double(t, 0.8, 0.25, 0.2, 0.03))
            )
            .len(),
            1
        );
    }
}
