//! Per-episode quality metrics for triage, cheap enough for thousands of episodes (one pass over
//! the state/action/timestamp columns, O(frames)). How each is computed is written in
//! docs/REVIEW.md; keep the two in step. Pure functions of the data: no I/O except
//! [`compute_all`], which reads through [`Dataset::scan_episodes`].

use super::columns::Series;
use super::error::DatasetError;
use super::meta::EpisodeMeta;
use super::read::{Dataset, EpisodeSeries};
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricsConfig {
    /// A frame is idle when every joint moves slower than this (rad/s or unit/s).
    pub idle_speed: f64,
    /// Largest action→state lag searched, in seconds.
    pub max_lag_s: f64,
    /// |robust z| above this flags an outlier.
    pub outlier_z: f64,
    /// An episode with more idle frames than this fraction is flagged.
    pub idle_flag_fraction: f64,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        MetricsConfig {
            idle_speed: 0.05,
            max_lag_s: 0.5,
            outlier_z: 3.5,
            idle_flag_fraction: 0.5,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub enum Flag {
    /// Duration far from the other episodes'.
    Duration,
    /// Mostly standing still.
    Idle,
    /// Jerk far above the other episodes'.
    Jerk,
    /// Timestamp gaps larger than one frame.
    Dropped,
    /// Repeated timestamps.
    Duplicated,
    /// Runs of identical state rows (a stalled sensor or recorder).
    Frozen,
    /// Action→state lag far from the other episodes'.
    Lag,
    /// The recorded teleop telemetry says something went wrong (see `EpisodeMetrics::teleop`).
    Teleop,
}

impl Flag {
    pub fn label(self) -> &'static str {
        match self {
            Flag::Duration => "dur",
            Flag::Idle => "idle",
            Flag::Jerk => "jerk",
            Flag::Dropped => "drop",
            Flag::Duplicated => "dup",
            Flag::Frozen => "frz",
            Flag::Lag => "lag",
            Flag::Teleop => "tele",
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EpisodeMetrics {
    pub episode_index: u64,
    pub length: usize,
    pub duration_s: f64,
    /// Fraction of frames where every state dimension moves slower than `idle_speed`.
    pub idle_fraction: Option<f64>,
    /// RMS over frames and dimensions of the third derivative of the state (unit/s³).
    pub jerk_rms: Option<f64>,
    /// Total travel of the gripper dimensions (sum of |Δ|), in the state's units.
    pub gripper_travel: Option<f64>,
    /// Frames missing according to the timestamps (gaps > 1.5 frame periods).
    pub dropped_frames: u64,
    /// Frames whose timestamp repeats or goes backwards.
    pub duplicate_frames: u64,
    /// Frames whose whole state row equals the previous one while the action moves.
    pub frozen_frames: u64,
    /// Lag (s) at which the action velocity best correlates with the state velocity.
    pub lag_s: Option<f64>,
    /// What the teleop telemetry (`observation.teleop`, when recorded) says about the take: "left IK
    /// fallback 14 times", "robot stale 0.40 s at 12.30 s", ...; empty without it.
    pub teleop: Vec<String>,
    pub flags: Vec<Flag>,
}

/// The telemetry feature untether records with every take.
pub const TELEOP_KEY: &str = "observation.teleop";

/// Findings of one episode's teleop telemetry (`names` are the feature's value names): fallbacks,
/// stale robot or input, blocked arms, time at a workspace wall, the latched stop. Runs shorter than
/// these are not reported: stale or blocked 0.1 s, at a wall 0.5 s in total.
pub fn teleop_findings(s: &Series, names: &[String], fps: f64) -> Vec<String> {
    let dt = if fps > 0.0 { 1.0 / fps } else { 0.02 };
    let n = s.len();
    let col = |name: &str| -> Option<Vec<bool>> {
        let d = names.iter().position(|x| x == name)?;
        Some(
            (0..n)
                .map(|r| s.get(r, d).is_some_and(|v| v > 0.5))
                .collect(),
        )
    };
    // Longest run of `true`: (frames, first frame).
    let longest = |v: &[bool]| -> (usize, usize) {
        let (mut best, mut at, mut run) = (0, 0, 0);
        for (i, &x) in v.iter().enumerate() {
            run = if x { run + 1 } else { 0 };
            if run > best {
                best = run;
                at = i + 1 - run;
            }
        }
        (best, at)
    };
    let mut out = Vec::new();
    for side in ["left", "right"] {
        if let Some(v) = col(&format!("{side}_fallback")) {
            let starts = (0..n).filter(|&i| v[i] && (i == 0 || !v[i - 1])).count();
            if starts > 0 {
                let first = v.iter().position(|&x| x).unwrap_or(0);
                out.push(format!(
                    "{side} IK fallback {starts} time{} (first at {:.2} s)",
                    if starts == 1 { "" } else { "s" },
                    first as f64 * dt
                ));
            }
        }
        if let Some(v) = col(&format!("{side}_blocked")) {
            let (len, at) = longest(&v);
            if len as f64 * dt >= 0.1 {
                out.push(format!(
                    "{side} arm blocked {:.2} s at {:.2} s",
                    len as f64 * dt,
                    at as f64 * dt
                ));
            }
        }
        if let Some(v) = col(&format!("{side}_at_wall")) {
            let total = v.iter().filter(|&&x| x).count() as f64 * dt;
            if total >= 0.5 {
                out.push(format!("{side} arm at a workspace wall {total:.2} s"));
            }
        }
    }
    for (name, what) in [
        ("robot_stale", "robot stale"),
        ("input_stale", "input stale"),
    ] {
        if let Some(v) = col(name) {
            let (len, at) = longest(&v);
            if len as f64 * dt >= 0.1 {
                out.push(format!(
                    "{what} {:.2} s at {:.2} s",
                    len as f64 * dt,
                    at as f64 * dt
                ));
            }
        }
    }
    if let Some(v) = col("stop") {
        if let Some(first) = v.iter().position(|&x| x) {
            out.push(format!("stop latched at {:.2} s", first as f64 * dt));
        }
    }
    out
}

/// Key of the state vector: `observation.state`, else the first vector feature.
pub fn state_key(ds: &Dataset) -> Option<String> {
    if ds.info.feature("observation.state").is_some() {
        return Some("observation.state".into());
    }
    ds.info
        .signals()
        .find(|f| f.dim() > 1 && f.key != "action")
        .map(|f| f.key.clone())
}

/// Dimensions of the state that are grippers (by name).
pub fn gripper_dims(ds: &Dataset, key: &str) -> Vec<usize> {
    ds.info
        .feature(key)
        .map(|f| {
            f.dim_names()
                .iter()
                .enumerate()
                .filter(|(_, n)| n.to_lowercase().contains("gripper"))
                .map(|(i, _)| i)
                .collect()
        })
        .unwrap_or_default()
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// The metrics of one episode from its columns.
pub fn compute_episode(
    data: &EpisodeSeries,
    state: Option<&Series>,
    action: Option<&Series>,
    grippers: &[usize],
    fps: f64,
    cfg: &MetricsConfig,
) -> EpisodeMetrics {
    let n = data.len;
    let dt = if fps > 0.0 { 1.0 / fps } else { 0.02 };
    let mut m = EpisodeMetrics {
        episode_index: data.episode_index,
        length: n,
        duration_s: n as f64 * dt,
        ..Default::default()
    };
    if let Some(ts) = data.column("timestamp").filter(|s| s.dim == 1) {
        for w in ts.values.windows(2) {
            let d = (w[1] - w[0]) as f64;
            if d > 1.5 * dt {
                m.dropped_frames += ((d / dt).round() as u64).saturating_sub(1);
            } else if d < 0.5 * dt {
                m.duplicate_frames += 1;
            }
        }
    }
    let Some(s) = state.filter(|s| s.len() == n && n > 0) else {
        return m;
    };
    let d = s.dim;
    // Idle: every dimension slower than the threshold.
    if n >= 2 {
        let idle = (1..n)
            .filter(|&r| {
                let (a, b) = (s.row(r - 1), s.row(r));
                a.iter()
                    .zip(b)
                    .all(|(x, y)| ((y - x) as f64 / dt).abs() < cfg.idle_speed)
            })
            .count();
        m.idle_fraction = Some(idle as f64 / (n - 1) as f64);
    }
    // Jerk: third finite difference.
    if n >= 4 {
        let mut sum = 0.0;
        let mut cnt = 0usize;
        for r in 3..n {
            let (a, b, c, e) = (s.row(r - 3), s.row(r - 2), s.row(r - 1), s.row(r));
            for k in 0..d {
                let j = (e[k] as f64 - 3.0 * c[k] as f64 + 3.0 * b[k] as f64 - a[k] as f64)
                    / dt.powi(3);
                if j.is_finite() {
                    sum += j * j;
                    cnt += 1;
                }
            }
        }
        if cnt > 0 {
            m.jerk_rms = finite((sum / cnt as f64).sqrt());
        }
    }
    if !grippers.is_empty() {
        let mut travel = 0.0;
        for r in 1..n {
            for &g in grippers {
                if let (Some(a), Some(b)) = (s.get(r - 1, g), s.get(r, g)) {
                    let x = (b - a).abs() as f64;
                    if x.is_finite() {
                        travel += x;
                    }
                }
            }
        }
        m.gripper_travel = Some(travel);
    }
    let moving_action = |r: usize| {
        action
            .filter(|a| a.len() == n)
            .map(|a| a.row(r) != a.row(r - 1))
            .unwrap_or(true)
    };
    m.frozen_frames = (1..n)
        .filter(|&r| s.row(r) == s.row(r - 1) && moving_action(r))
        .count() as u64;
    if let Some(a) = action.filter(|a| a.len() == n && a.dim == d) {
        m.lag_s =
            action_state_lag(a, s, (cfg.max_lag_s * fps).round() as usize).map(|l| l as f64 * dt);
    }
    m
}

/// Lag (frames, ≥ 0) maximising the summed normalised cross-correlation between the action's
/// and the state's per-frame velocities. None when nothing moves.
pub fn action_state_lag(action: &Series, state: &Series, max_lag: usize) -> Option<usize> {
    let n = state.len().min(action.len());
    if n < 4 {
        return None;
    }
    let d = state.dim.min(action.dim);
    let vel = |s: &Series, k: usize| -> Vec<f64> {
        (1..n)
            .map(|r| (s.get(r, k).unwrap_or(0.0) - s.get(r - 1, k).unwrap_or(0.0)) as f64)
            .map(|v| if v.is_finite() { v } else { 0.0 })
            .collect()
    };
    let max_lag = max_lag.min(n / 2);
    let mut score = vec![0.0f64; max_lag + 1];
    let mut any = false;
    for k in 0..d {
        let va = vel(action, k);
        let vs = vel(state, k);
        let na: f64 = va.iter().map(|x| x * x).sum::<f64>().sqrt();
        let ns: f64 = vs.iter().map(|x| x * x).sum::<f64>().sqrt();
        if na < 1e-12 || ns < 1e-12 {
            continue;
        }
        any = true;
        for (lag, sc) in score.iter_mut().enumerate() {
            // State follows action: compare action[t] with state[t + lag].
            let c: f64 = (0..va.len().saturating_sub(lag))
                .map(|t| va[t] * vs[t + lag])
                .sum();
            *sc += c / (na * ns);
        }
    }
    if !any {
        return None;
    }
    score
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| i)
}

/// Median and MAD-based robust z-scores (0.6745 (x - median) / MAD). None where MAD is 0.
pub fn robust_z(values: &[f64]) -> Vec<Option<f64>> {
    fn median(v: &mut [f64]) -> f64 {
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n == 0 {
            return f64::NAN;
        }
        if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        }
    }
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    let med = median(&mut v);
    let mut dev: Vec<f64> = v.iter().map(|x| (x - med).abs()).collect();
    let mad = median(&mut dev);
    values
        .iter()
        .map(|x| (mad > 1e-12 && x.is_finite()).then(|| 0.6745 * (x - med) / mad))
        .collect()
}

/// Set each episode's flags from its own numbers and from the others' (robust z).
pub fn flag_outliers(all: &mut [EpisodeMetrics], cfg: &MetricsConfig) {
    let col = |f: &dyn Fn(&EpisodeMetrics) -> Option<f64>| -> Vec<f64> {
        all.iter().map(|m| f(m).unwrap_or(f64::NAN)).collect()
    };
    let dur = robust_z(&col(&|m| Some(m.duration_s)));
    let jerk = robust_z(&col(&|m| m.jerk_rms));
    let lag = robust_z(&col(&|m| m.lag_s));
    for (i, m) in all.iter_mut().enumerate() {
        let mut flags = Vec::new();
        let out = |z: &Option<f64>| z.is_some_and(|z| z.abs() > cfg.outlier_z);
        if out(&dur[i]) {
            flags.push(Flag::Duration);
        }
        if m.idle_fraction.is_some_and(|f| f > cfg.idle_flag_fraction) {
            flags.push(Flag::Idle);
        }
        if jerk[i].is_some_and(|z| z > cfg.outlier_z) {
            flags.push(Flag::Jerk);
        }
        if m.dropped_frames > 0 {
            flags.push(Flag::Dropped);
        }
        if m.duplicate_frames > 0 {
            flags.push(Flag::Duplicated);
        }
        if m.frozen_frames as f64 > 0.05 * m.length as f64 {
            flags.push(Flag::Frozen);
        }
        if out(&lag[i]) {
            flags.push(Flag::Lag);
        }
        if !m.teleop.is_empty() {
            flags.push(Flag::Teleop);
        }
        m.flags = flags;
    }
}

/// Metrics for every episode of `ds`, reading each data file once. `progress` gets 0..1.
pub fn compute_all(
    ds: &Dataset,
    progress: &mut dyn FnMut(f64),
) -> Result<Vec<EpisodeMetrics>, DatasetError> {
    compute_all_with(ds, &MetricsConfig::default(), progress)
}

pub fn compute_all_with(
    ds: &Dataset,
    cfg: &MetricsConfig,
    progress: &mut dyn FnMut(f64),
) -> Result<Vec<EpisodeMetrics>, DatasetError> {
    let skey = state_key(ds);
    let grippers = skey
        .as_deref()
        .map(|k| gripper_dims(ds, k))
        .unwrap_or_default();
    let mut cols: Vec<&str> = vec!["timestamp"];
    if let Some(k) = skey.as_deref() {
        cols.push(k);
    }
    if ds.info.feature("action").is_some() {
        cols.push("action");
    }
    let teleop_names = ds.info.feature(TELEOP_KEY).map(|f| f.dim_names());
    if teleop_names.is_some() {
        cols.push(TELEOP_KEY);
    }
    let fps = ds.fps();
    let mut out = Vec::with_capacity(ds.episodes.len());
    ds.scan_episodes(
        &cols,
        progress,
        &mut |_ep: &EpisodeMeta, data: EpisodeSeries| {
            let state = skey.as_deref().and_then(|k| data.column(k));
            let mut m = compute_episode(&data, state, data.column("action"), &grippers, fps, cfg);
            if let (Some(names), Some(t)) = (&teleop_names, data.column(TELEOP_KEY)) {
                m.teleop = teleop_findings(t, names, fps);
            }
            out.push(m);
        },
    )?;
    flag_outliers(&mut out, cfg);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn episode(state: Vec<[f32; 2]>, action: Option<Vec<[f32; 2]>>, fps: f64) -> EpisodeSeries {
        let n = state.len();
        let mut columns = BTreeMap::new();
        columns.insert(
            "observation.state".to_string(),
            Series {
                dim: 2,
                values: state.iter().flatten().copied().collect(),
            },
        );
        if let Some(a) = action {
            columns.insert(
                "action".to_string(),
                Series {
                    dim: 2,
                    values: a.iter().flatten().copied().collect(),
                },
            );
        }
        columns.insert(
            "timestamp".to_string(),
            Series {
                dim: 1,
                values: (0..n).map(|i| (i as f64 / fps) as f32).collect(),
            },
        );
        EpisodeSeries {
            episode_index: 0,
            len: n,
            columns,
        }
    }

    fn run(e: &EpisodeSeries, grippers: &[usize]) -> EpisodeMetrics {
        compute_episode(
            e,
            e.column("observation.state"),
            e.column("action"),
            grippers,
            50.0,
            &MetricsConfig::default(),
        )
    }

    #[test]
    fn still_episode_is_idle_and_smooth() {
        let e = episode(vec![[0.3, 0.1]; 100], None, 50.0);
        let m = run(&e, &[]);
        assert_eq!(m.idle_fraction, Some(1.0));
        assert_eq!(m.jerk_rms, Some(0.0));
        assert_eq!(m.dropped_frames, 0);
        assert_eq!(m.duration_s, 2.0);
    }

    #[test]
    fn constant_velocity_is_not_idle_and_has_no_jerk() {
        let e = episode(
            (0..100).map(|i| [i as f32 * 0.01, 0.0]).collect(),
            None,
            50.0,
        );
        let m = run(&e, &[]);
        assert_eq!(m.idle_fraction, Some(0.0));
        assert!(m.jerk_rms.unwrap() < 1e-2, "{:?}", m.jerk_rms);
    }

    #[test]
    fn timestamp_gaps_and_repeats_are_counted() {
        let mut e = episode(vec![[0.0, 0.0]; 10], None, 50.0);
        let ts = e.columns.get_mut("timestamp").unwrap();
        ts.values = vec![0.0, 0.02, 0.04, 0.10, 0.12, 0.12, 0.14, 0.16, 0.18, 0.20];
        let m = run(&e, &[]);
        assert_eq!(m.dropped_frames, 2);
        assert_eq!(m.duplicate_frames, 1);
    }

    #[test]
    fn lag_is_found_where_the_state_follows_the_action() {
        // Action is a smooth random-ish walk; state is the action delayed by 6 frames.
        let a: Vec<[f32; 2]> = (0..300)
            .map(|i| {
                let t = i as f32 * 0.02;
                [(t * 1.3).sin() + (t * 3.1).sin() * 0.3, (t * 0.7).cos()]
            })
            .collect();
        let s: Vec<[f32; 2]> = (0..300).map(|i| a[i.max(6) - 6]).collect();
        let e = episode(s, Some(a), 50.0);
        let m = run(&e, &[]);
        assert!((m.lag_s.unwrap() - 0.12).abs() < 1e-9, "{:?}", m.lag_s);
    }

    #[test]
    fn gripper_travel_sums_motion_of_gripper_dims_only() {
        let s: Vec<[f32; 2]> = (0..11)
            .map(|i| [i as f32, if i < 5 { 0.0 } else { 1.0 }])
            .collect();
        let e = episode(s, None, 50.0);
        assert_eq!(run(&e, &[1]).gripper_travel, Some(1.0));
    }

    #[test]
    fn frozen_rows_while_the_action_moves_are_counted() {
        let s = vec![[0.5f32, 0.5]; 20];
        let a: Vec<[f32; 2]> = (0..20).map(|i| [i as f32, 0.0]).collect();
        let e = episode(s, Some(a), 50.0);
        assert_eq!(run(&e, &[]).frozen_frames, 19);
    }

    #[test]
    fn robust_z_flags_the_odd_one_out() {
        let mut all: Vec<EpisodeMetrics> = [10.0, 10.5, 9.8, 10.2, 10.1, 30.0]
            .iter()
            .enumerate()
            .map(|(i, &d)| EpisodeMetrics {
                episode_index: i as u64,
                duration_s: d,
                length: 500,
                ..Default::default()
            })
            .collect();
        flag_outliers(&mut all, &MetricsConfig::default());
        assert_eq!(all[5].flags, vec![Flag::Duration]);
        assert!(all[..5].iter().all(|m| m.flags.is_empty()));
    }

    #[test]
    fn teleop_findings_name_what_happened_and_when() {
        let names: Vec<String> = [
            "left_fallback",
            "left_blocked",
            "left_at_wall",
            "robot_stale",
            "stop",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let n = 1000;
        let mut values = vec![0.0f32; n * 5];
        let mut set = |r: std::ops::Range<usize>, d: usize| {
            for i in r {
                values[i * 5 + d] = 1.0;
            }
        };
        set(100..103, 0);
        set(200..201, 0);
        set(615..635, 3);
        set(700..805, 2);
        set(300..302, 1); // 0.04 s blocked: below the 0.1 s floor
        let s = Series { dim: 5, values };
        assert_eq!(
            teleop_findings(&s, &names, 50.0),
            vec![
                "left IK fallback 2 times (first at 2.00 s)".to_string(),
                "left arm at a workspace wall 2.10 s".to_string(),
                "robot stale 0.40 s at 12.30 s".to_string(),
            ]
        );
        assert!(teleop_findings(
            &Series {
                dim: 5,
                values: vec![0.0; 50]
            },
            &names,
            50.0
        )
        .is_empty());
    }
}
