//! Recorded-style foot traces for the tap gesture (SPEC §6, G4 §4.1): a foot sensor at 120 Hz with the
//! G4 sensor noise (σ 0.5 mm per position axis, 0.5 mrad per rotation axis, as pose_pub adds), a toe
//! tap being a smooth lift of the sensor (on the instep) with the ankle pitching the foot about its
//! lateral axis (the sensor's x: the quaternion's x moves with the lift). Activities: double taps in an
//! operator's style (tempo 0.15–0.35 s between the taps, lift 2–5 cm, the second tap 0.75–1.15 of the
//! first, ankle pitch 4–10 rad/m of lift) with per-tap jitter, single taps, walking in place (one lift
//! of 4–12 cm every 0.9–1.4 s, heel first), shifting weight (slow z sway 3–15 mm and orientation drift)
//! and standing. Deterministic per seed. Self-contained: the gesture bench includes this file by path.
#![allow(dead_code)] // the suite and the bench use different subsets

use rand_distr::{Distribution, Normal, StandardUniform};
use rand_xoshiro::rand_core::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use untether::input::gesture::{TapConfig, TapDetector, TapEvent, TapTemplate};

pub const RATE: f64 = 120.0;
/// G4 / pose_pub noise per axis (m, rad).
pub const NOISE: f64 = 0.0005;

/// (t s, position m, quaternion [x, y, z, w]).
pub type Sample = (f64, [f64; 3], [f64; 4]);

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

fn axis_angle(axis: usize, a: f64) -> [f64; 4] {
    let mut q = [0.0, 0.0, 0.0, (a / 2.0).cos()];
    q[axis] = (a / 2.0).sin();
    q
}

/// A smooth bump of height 1 over [0, d].
fn bump(t: f64, d: f64) -> f64 {
    if t <= 0.0 || t >= d {
        0.0
    } else {
        (std::f64::consts::PI * t / d).sin().powi(2)
    }
}

/// How one operator double-taps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Onset of the first tap to onset of the second (s).
    pub interval_s: f64,
    /// Each tap's lift lasts `duty · interval_s`.
    pub duty: f64,
    /// Lift of the first tap (m).
    pub amp_m: f64,
    /// Lift of the second tap / the first.
    pub second_ratio: f64,
    /// Ankle pitch (rad) per metre of lift.
    pub pitch_per_m: f64,
}

/// The generator's random numbers.
pub struct Rng(Xoshiro256PlusPlus);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(Xoshiro256PlusPlus::seed_from_u64(seed))
    }
    /// Uniform in [lo, hi).
    pub fn u(&mut self, lo: f64, hi: f64) -> f64 {
        let x: f64 = StandardUniform.sample(&mut self.0);
        lo + (hi - lo) * x
    }
    /// (1 ± r) uniformly.
    pub fn jit(&mut self, r: f64) -> f64 {
        self.u(1.0 - r, 1.0 + r)
    }
}

impl Style {
    /// An operator's style, anywhere in the ranges.
    pub fn random(rng: &mut Rng) -> Style {
        Style {
            interval_s: rng.u(0.15, 0.35),
            duty: rng.u(0.6, 0.9),
            amp_m: rng.u(0.02, 0.05),
            second_ratio: rng.u(0.75, 1.15),
            pitch_per_m: rng.u(4.0, 10.0),
        }
    }

    /// One tap of this operator: tempo ±12 %, lift ±25 %, the rest a little.
    pub fn jittered(&self, rng: &mut Rng) -> Style {
        self.jittered_by(rng, 1.0)
    }

    /// As `jittered` with every spread times `k`.
    pub fn jittered_by(&self, rng: &mut Rng, k: f64) -> Style {
        Style {
            interval_s: self.interval_s * rng.jit(0.12 * k),
            duty: (self.duty + rng.u(-0.06 * k, 0.06 * k)).clamp(0.5, 0.95),
            amp_m: self.amp_m * rng.jit((0.25 * k).min(0.6)),
            second_ratio: self.second_ratio * rng.jit(0.1 * k),
            pitch_per_m: self.pitch_per_m * rng.jit(0.15 * k),
        }
    }
}

/// A foot trace being generated: samples at `RATE` from t = 0 and the double taps in it.
pub struct FootGen {
    pub rng: Rng,
    k: u64,
    samples: Vec<Sample>,
    /// (start, end) of each double tap.
    taps: Vec<(f64, f64)>,
    rest: [f64; 3],
    pitch0: f64,
    yaw: f64,
    noise: Normal<f64>,
}

impl FootGen {
    pub fn new(seed: u64) -> FootGen {
        let mut rng = Rng::new(seed);
        let rest = [rng.u(0.2, 0.5), rng.u(-0.5, -0.2), rng.u(-0.75, -0.65)];
        let (pitch0, yaw) = (rng.u(-0.3, 0.3), rng.u(-0.6, 0.6));
        FootGen {
            rng,
            k: 0,
            samples: Vec::new(),
            taps: Vec::new(),
            rest,
            pitch0,
            yaw,
            noise: Normal::new(0.0, NOISE).unwrap(),
        }
    }

    /// Time (s) of the next sample.
    pub fn now(&self) -> f64 {
        self.k as f64 / RATE
    }

    fn n(&mut self) -> f64 {
        self.noise.sample(&mut self.rng.0)
    }

    /// One sample: lift (m), forward offset (m), pitch, roll (rad) on top of the rest pose.
    fn emit(&mut self, lift: f64, fwd: f64, pitch: f64, roll: f64) {
        let t = self.now();
        let p = [
            self.rest[0] + fwd + self.n(),
            self.rest[1] + self.n(),
            self.rest[2] + lift + self.n(),
        ];
        let (ny, np, nr) = (self.n(), self.n(), self.n());
        let q = qmul(
            qmul(
                axis_angle(2, self.yaw + ny),
                axis_angle(0, self.pitch0 + pitch + np),
            ),
            axis_angle(1, roll + nr),
        );
        self.samples.push((t, p, q));
        self.k += 1;
    }

    /// Samples for `dur` s of `f(τ) = (lift, fwd, pitch, roll)`, τ from 0.
    fn segment(&mut self, dur: f64, mut f: impl FnMut(f64) -> (f64, f64, f64, f64)) {
        let n = (dur * RATE).round() as u64;
        for i in 0..n {
            let (l, x, p, r) = f(i as f64 / RATE);
            self.emit(l, x, p, r);
        }
    }

    /// Standing still: 0.3 mm of slow sway under the noise.
    pub fn stand(&mut self, dur: f64) {
        let ph = self.rng.u(0.0, 6.0);
        self.segment(dur, |t| (0.0003 * (0.6 * t + ph).sin(), 0.0, 0.0, 0.0));
    }

    /// One double tap in `style`; returns and remembers (start, end).
    pub fn double_tap(&mut self, s: Style) -> (f64, f64) {
        let d = s.duty * s.interval_s;
        let a2 = s.amp_m * s.second_ratio;
        let dur = s.interval_s + d + 0.02;
        let start = self.now();
        self.segment(dur, |t| {
            let l = s.amp_m * bump(t, d) + a2 * bump(t - s.interval_s, d);
            (l, 0.1 * l, s.pitch_per_m * l, 0.0)
        });
        let span = (start, self.now());
        self.taps.push(span);
        span
    }

    /// One tap: lift `amp` m for `d` s.
    pub fn single_tap(&mut self, amp: f64, d: f64, pitch_per_m: f64) {
        self.segment(d + 0.02, |t| {
            let l = amp * bump(t, d);
            (l, 0.1 * l, pitch_per_m * l, 0.0)
        });
    }

    /// Single taps of random size every 1.5–3 s for about `dur` s.
    pub fn single_taps(&mut self, dur: f64) {
        let end = self.now() + dur;
        while self.now() < end {
            let w = self.rng.u(1.5, 3.0);
            self.stand(w);
            let (a, d, k) = (
                self.rng.u(0.02, 0.05),
                self.rng.u(0.1, 0.3),
                self.rng.u(4.0, 10.0),
            );
            self.single_tap(a, d, k);
        }
    }

    /// Walking (marching) in place for about `dur` s: this foot lifts 4–12 cm, heel first, once per
    /// 0.9–1.4 s cycle (±8 % per step), and stands for the rest of the cycle.
    pub fn walk(&mut self, dur: f64) {
        let end = self.now() + dur;
        let (cycle, amp, k) = (
            self.rng.u(0.9, 1.4),
            self.rng.u(0.04, 0.12),
            self.rng.u(-6.0, 2.0),
        );
        let frac = self.rng.u(0.35, 0.5);
        while self.now() < end {
            let c = cycle * self.rng.jit(0.08);
            let (a, d) = (amp * self.rng.jit(0.15), c * frac);
            self.segment(c, |t| {
                let l = a * bump(t, d);
                (l, 0.2 * l, k * l, 0.0)
            });
        }
    }

    /// Shifting weight for `dur` s: a slow z sway of 3–15 mm peak to peak over 2–5 s with the foot
    /// rolling and pitching a few degrees.
    pub fn shift_weight(&mut self, dur: f64) {
        let (a, period) = (self.rng.u(0.003, 0.015), self.rng.u(2.0, 5.0));
        let (roll, pitch) = (self.rng.u(0.02, 0.08), self.rng.u(-0.05, 0.05));
        let w = 2.0 * std::f64::consts::PI / period;
        self.segment(dur, |t| {
            let c = (1.0 - (w * t).cos()) / 2.0;
            (a * c, 0.0, pitch * c, roll * (w * t).sin())
        });
    }

    /// Everything but taps, mixed, for about `dur` s: standing, shifting weight, walking in place,
    /// single taps, in random order and lengths.
    pub fn activity(&mut self, dur: f64) {
        let end = self.now() + dur;
        while self.now() < end {
            let len = self.rng.u(5.0, 20.0);
            match (self.rng.u(0.0, 4.0)) as u32 {
                0 => self.stand(len),
                1 => self.shift_weight(len),
                2 => self.walk(len),
                _ => self.single_taps(len),
            }
            let w = self.rng.u(0.3, 1.0);
            self.stand(w);
        }
    }

    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    pub fn taps(&self) -> &[(f64, f64)] {
        &self.taps
    }

    /// The samples from `t0` on (a button press).
    pub fn since(&self, t0: f64) -> Vec<Sample> {
        self.samples
            .iter()
            .copied()
            .filter(|s| s.0 >= t0 - 1e-9)
            .collect()
    }

    /// G4's record routine: the button goes down, the operator waits 0.3–0.7 s, taps twice in `style`,
    /// waits 0.2–0.5 s, releases. The template from what was recorded.
    pub fn record(&mut self, style: Style, cfg: &TapConfig) -> Result<TapTemplate, String> {
        let t0 = self.now();
        let w = self.rng.u(0.3, 0.7);
        self.stand(w);
        let s = style.jittered(&mut self.rng);
        self.double_tap(s);
        self.taps.pop(); // a recording, not a tap to detect
        let w = self.rng.u(0.2, 0.5);
        self.stand(w);
        TapTemplate::from_samples(&self.since(t0), cfg)
    }

    /// `n` double taps in `style` (each jittered), 1.5–3.5 s of standing before each, 1.5 s after.
    pub fn taps_in_style(&mut self, style: Style, n: usize) {
        self.taps_in_style_by(style, n, 1.0)
    }

    /// As `taps_in_style` with the per-tap spreads times `k`.
    pub fn taps_in_style_by(&mut self, style: Style, n: usize, k: f64) {
        for _ in 0..n {
            let w = self.rng.u(1.5, 3.5);
            self.stand(w);
            let s = style.jittered_by(&mut self.rng, k);
            self.double_tap(s);
        }
        self.stand(1.5);
    }
}

/// Every tap the detector reports over `samples`.
pub fn detect(cfg: TapConfig, template: &TapTemplate, samples: &[Sample]) -> Vec<TapEvent> {
    let mut d = TapDetector::new(cfg, template.clone());
    samples
        .iter()
        .filter_map(|&(t, p, q)| d.push(t, p, q))
        .collect()
}

/// The samples with their times moved by up to ±`j` s (uniform): receipt-time jitter of a bridge.
pub fn with_receipt_jitter(samples: &[Sample], j: f64, seed: u64) -> Vec<Sample> {
    let mut rng = Rng::new(seed);
    samples
        .iter()
        .map(|&(t, p, q)| (t + rng.u(-j, j), p, q))
        .collect()
}

/// (taps detected, false detections): a detection counts for a tap when it comes between the tap's
/// start and 0.6 s after its end (the trailing margin of the template and a slow match); one per tap.
pub fn score_events(events: &[TapEvent], taps: &[(f64, f64)]) -> (usize, usize) {
    let mut hit = vec![false; taps.len()];
    let mut false_hits = 0;
    for e in events {
        match taps.iter().position(|&(a, b)| e.t >= a && e.t <= b + 0.6) {
            Some(i) if !hit[i] => hit[i] = true,
            _ => false_hits += 1,
        }
    }
    (hit.iter().filter(|&&h| h).count(), false_hits)
}

/// The non-tap activities, by name.
pub const ACTIVITIES: [&str; 4] = [
    "standing",
    "shifting weight",
    "walking in place",
    "single taps",
];

/// One simulated operator: a template recorded in their style, a trace of `n_taps` of their double
/// taps, and `activity_s` s of everything else (a quarter for each of `ACTIVITIES`, each its own trace).
pub struct Operator {
    pub style: Style,
    pub template: TapTemplate,
    pub taps: FootGen,
    /// One trace per entry of `ACTIVITIES`.
    pub activity: Vec<FootGen>,
}

impl Operator {
    pub fn new(seed: u64, cfg: &TapConfig, n_taps: usize, activity_s: f64) -> Operator {
        Operator::new_with(seed, cfg, n_taps, activity_s, 1.0)
    }

    /// As `new` with the spread of the operator's taps (not of the recording) times `jitter`.
    pub fn new_with(
        seed: u64,
        cfg: &TapConfig,
        n_taps: usize,
        activity_s: f64,
        jitter: f64,
    ) -> Operator {
        let mut rec = FootGen::new(seed);
        let style = Style::random(&mut rec.rng);
        let template = rec
            .record(style, cfg)
            .unwrap_or_else(|e| panic!("operator {seed}: the recording was refused: {e}"));
        let mut taps = FootGen::new(seed + 1_000_000);
        taps.taps_in_style_by(style, n_taps, jitter);
        let activity = (0..ACTIVITIES.len())
            .map(|i| {
                let mut g = FootGen::new(seed + 2_000_000 + 100_000 * i as u64);
                let d = activity_s / ACTIVITIES.len() as f64;
                match i {
                    0 => g.stand(d),
                    1 => g.shift_weight(d),
                    2 => g.walk(d),
                    _ => g.single_taps(d),
                }
                g
            })
            .collect();
        Operator {
            style,
            template,
            taps,
            activity,
        }
    }

    /// Seconds of non-tap activity.
    pub fn activity_s(&self) -> f64 {
        self.activity.iter().map(|g| g.now()).sum()
    }
}

/// One row of the ROC: at `threshold`, over the operators' own templates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RocRow {
    pub threshold: f64,
    pub taps: usize,
    pub detected: usize,
    /// False detections on the tap traces (between taps) and on the activity traces.
    pub false_hits: usize,
    /// Of those, per entry of `ACTIVITIES`.
    pub false_by_activity: [usize; 4],
    /// Seconds of non-tap time the false detections were counted over.
    pub non_tap_s: f64,
}

impl RocRow {
    pub fn rate(&self) -> f64 {
        self.detected as f64 / self.taps as f64
    }
    pub fn false_per_10min(&self) -> f64 {
        self.false_hits as f64 / self.non_tap_s * 600.0
    }
}

/// The ROC over `ops` at each threshold (each operator's taps against their own template).
pub fn roc(ops: &[Operator], base: TapConfig, thresholds: &[f64]) -> Vec<RocRow> {
    thresholds
        .iter()
        .map(|&threshold| {
            let cfg = TapConfig { threshold, ..base };
            let mut row = RocRow {
                threshold,
                taps: 0,
                detected: 0,
                false_hits: 0,
                false_by_activity: [0; 4],
                non_tap_s: 0.0,
            };
            for op in ops {
                let (hit, fa) = score_events(
                    &detect(cfg, &op.template, op.taps.samples()),
                    op.taps.taps(),
                );
                row.taps += op.taps.taps().len();
                row.detected += hit;
                row.false_hits += fa;
                for (i, g) in op.activity.iter().enumerate() {
                    let n = detect(cfg, &op.template, g.samples()).len();
                    row.false_by_activity[i] += n;
                    row.false_hits += n;
                }
                row.non_tap_s += op.activity_s();
            }
            row
        })
        .collect()
}
