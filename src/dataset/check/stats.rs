//! stats rules: per-episode stats and meta/stats.json against the data (moments from `dataset::stats`).

use super::data::Data;
use super::episodes::Episodes;
use super::InfoDoc;
use super::Report;
use crate::dataset::columns::Series;
use crate::dataset::layout::STATS;
use crate::dataset::meta::FeatureKind;
use crate::dataset::stats;
use serde_json::Value;
use std::path::Path;

#[derive(Debug, Clone)]
struct Moments {
    min: Vec<f64>,
    max: Vec<f64>,
    mean: Vec<f64>,
    std: Vec<f64>,
    count: usize,
}

/// Per-dimension moments of the rows `rows` of `s` (`dataset::stats::moments`: the maths is not what
/// is being checked).
fn moments(s: &Series, rows: &[usize]) -> Option<Moments> {
    if rows.is_empty() || s.dim == 0 {
        return None;
    }
    let mut m = Moments {
        min: Vec::new(),
        max: Vec::new(),
        mean: Vec::new(),
        std: Vec::new(),
        count: rows.len(),
    };
    for d in 0..s.dim {
        // `stats::moments` over the dimension's values, without collecting them (the same sums in
        // the same order).
        let col = || rows.iter().filter_map(|&r| s.get(r, d)).map(f64::from);
        let (min, max, mean, std) = stats::moments_of(col);
        m.min.push(min);
        m.max.push(max);
        m.mean.push(mean);
        m.std.push(std);
    }
    Some(m)
}

/// Every number of a (nested) JSON stats value.
fn flat_numbers(v: &Value, out: &mut Vec<f64>) {
    out.extend(stats::flatten(v).0);
}

/// Compare stored stats (name -> value) with the data; returns what is off, if anything.
fn compare(stored: &dyn Fn(&str) -> Option<Value>, m: &Moments) -> Vec<String> {
    let mut bad = Vec::new();
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-4 + 1e-4 * b.abs();
    for (name, want) in [
        ("min", &m.min),
        ("max", &m.max),
        ("mean", &m.mean),
        ("std", &m.std),
    ] {
        let Some(v) = stored(name) else {
            bad.push(format!("missing '{name}'"));
            continue;
        };
        let mut got = Vec::new();
        flat_numbers(&v, &mut got);
        if got.len() != want.len() {
            bad.push(format!(
                "{name} has {} values, data has {}",
                got.len(),
                want.len()
            ));
            continue;
        }
        if let Some(i) = (0..got.len()).find(|&i| !close(got[i], want[i])) {
            bad.push(format!(
                "{name}[{i}] stored {:.6} data {:.6}",
                got[i], want[i]
            ));
        }
    }
    match stored("count") {
        None => bad.push("missing 'count'".into()),
        Some(v) => {
            let mut c = Vec::new();
            flat_numbers(&v, &mut c);
            if c.first().map(|&x| x as usize) != Some(m.count) {
                bad.push(format!("count stored {:?} data {}", c.first(), m.count));
            }
        }
    }
    for q in ["q01", "q10", "q50", "q90", "q99"] {
        let Some(v) = stored(q) else {
            bad.push(format!("missing '{q}'"));
            continue;
        };
        let mut got = Vec::new();
        flat_numbers(&v, &mut got);
        let ok = got.len() == m.min.len()
            && got.iter().enumerate().all(|(i, &x)| {
                let span = (m.max[i] - m.min[i]).max(1e-6);
                x >= m.min[i] - 0.05 * span - 1e-6 && x <= m.max[i] + 0.05 * span + 1e-6
            });
        if !ok {
            bad.push(format!("{q} outside [min, max]"));
        }
    }
    bad
}

pub(super) fn check_stats(
    rep: &mut Report,
    root: &Path,
    info: &InfoDoc,
    eps: &Episodes,
    data: &Data,
) {
    let f = STATS;
    let path = root.join(f);
    let recompute = "recompute the stats from the data (population std, pooled over episodes)";
    let bookkeeping = ["index", "episode_index", "task_index"];
    // Read as bytes: a file that is not UTF-8 exists (lerobot fails on it with UnicodeDecodeError).
    let text = match std::fs::read(&path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(None),
        Err(e) => Err(Some(format!("cannot be read ({e})"))),
        Ok(bytes) => String::from_utf8(bytes).map_err(|e| {
            Some(format!(
                "is not valid UTF-8 (byte {} is not; lerobot fails to load the dataset)",
                e.utf8_error().valid_up_to()
            ))
        }),
    };
    match text {
        Err(None) => rep.warn(
            "stats-missing",
            f,
            "does not exist (lerobot loads, but policies need it to normalise)",
            recompute,
        ),
        Err(Some(what)) => rep.err("stats-json", f, what, recompute),
        Ok(text) => match serde_json::from_str::<Value>(&text) {
            Err(e) => rep.err(
                "stats-json",
                f,
                format!("is not valid JSON ({e})"),
                recompute,
            ),
            Ok(stats) => {
                for feat in &info.features {
                    if feat.kind() == FeatureKind::Other {
                        continue;
                    }
                    let Some(entry) = stats.get(&feat.key) else {
                        rep.warn(
                            "stats-feature-missing",
                            f,
                            format!("has no entry for '{}'", feat.key),
                            recompute,
                        );
                        continue;
                    };
                    if feat.is_camera() {
                        let mut bad = Vec::new();
                        for s in ["min", "max", "mean", "std"] {
                            let mut v = Vec::new();
                            if let Some(x) = entry.get(s) {
                                flat_numbers(x, &mut v);
                            }
                            let shaped = entry.get(s).and_then(Value::as_array).is_some_and(|a| {
                                a.iter().all(|c| {
                                    c.as_array().is_some_and(|r| {
                                        r.len() == 1
                                            && r[0].as_array().is_some_and(|x| x.len() == 1)
                                    })
                                })
                            });
                            if !shaped || v.iter().any(|x| !(*x >= -1e-6 && *x <= 1.0 + 1e-6)) {
                                bad.push(s);
                            }
                        }
                        if !bad.is_empty() {
                            rep.err(
                                "stats-camera",
                                f,
                                format!("'{}' stats {bad:?} are not per-channel (C,1,1) values in [0,1]", feat.key),
                                recompute,
                            );
                        }
                        continue;
                    }
                    let Some(s) = data.columns.get(&feat.key) else {
                        continue;
                    };
                    let all: Vec<usize> = (0..data.rows).collect();
                    let Some(m) = moments(s, &all) else { continue };
                    let bad = compare(&|n| entry.get(n).cloned(), &m);
                    if !bad.is_empty() {
                        let what =
                            format!("'{}' does not match the data: {}", feat.key, bad.join("; "));
                        if bookkeeping.contains(&feat.key.as_str()) {
                            rep.warn("stats-values", f, what, recompute);
                        } else {
                            rep.err("stats-values", f, what, recompute);
                        }
                    }
                }
            }
        },
    }
    // Per-episode stats/* columns.
    for (row, (m, file)) in eps.rows.iter().zip(eps.meta.iter().zip(&eps.files)) {
        let Some(rows) = data.ep_rows.get(&m.episode_i64()) else {
            continue;
        };
        for feat in info
            .features
            .as_slice()
            .iter()
            .filter(|f| matches!(f.kind(), FeatureKind::Numeric { .. }))
        {
            let Some(s) = data.columns.get(&feat.key) else {
                continue;
            };
            if !row.contains_key(&format!("stats/{}/mean", feat.key)) {
                rep.warn(
                    "episodes-stats-missing",
                    file.clone(),
                    format!("no stats/{}/* columns", feat.key),
                    recompute,
                );
                continue;
            }
            let Some(mo) = moments(s, rows) else { continue };
            let bad = compare(
                &|n| row.get(&format!("stats/{}/{n}", feat.key)).cloned(),
                &mo,
            );
            if !bad.is_empty() {
                let what = format!(
                    "episode {} stats/{} does not match its data: {}",
                    m.episode_i64(),
                    feat.key,
                    bad.join("; ")
                );
                if bookkeeping.contains(&feat.key.as_str()) {
                    rep.warn("episodes-stats", file.clone(), what, recompute);
                } else {
                    rep.err("episodes-stats", file.clone(), what, recompute);
                }
            }
        }
    }
}
