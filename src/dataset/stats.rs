//! The ten statistics lerobot keeps per feature (min, max, mean, std, count, q01, q10, q50, q90, q99):
//! per episode from the frames, pooled across episodes the way lerobot's `aggregate_stats` does
//! (count-weighted mean, pooled population variance, count-weighted quantiles). Camera statistics are
//! per channel in [0, 1] with shape (3, 1, 1), computed from a 256-bin histogram of sampled pixels.

use serde_json::{json, Value};

pub const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];
pub const STAT_NAMES: [&str; 10] = [
    "min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99",
];

#[derive(Debug, Clone, PartialEq, Default)]
pub struct FeatureStats {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    pub count: u64,
    /// q01, q10, q50, q90, q99.
    pub quantiles: [Vec<f64>; 5],
    /// Image statistics: each value is stored as [[v]] (shape (C,1,1)).
    pub image: bool,
}

impl FeatureStats {
    pub fn get(&self, name: &str) -> Option<&Vec<f64>> {
        match name {
            "min" => Some(&self.min),
            "max" => Some(&self.max),
            "mean" => Some(&self.mean),
            "std" => Some(&self.std),
            _ => QUANTILES
                .iter()
                .position(|(q, _)| *q == name)
                .map(|i| &self.quantiles[i]),
        }
    }

    pub fn get_mut(&mut self, name: &str) -> Option<&mut Vec<f64>> {
        match name {
            "min" => Some(&mut self.min),
            "max" => Some(&mut self.max),
            "mean" => Some(&mut self.mean),
            "std" => Some(&mut self.std),
            _ => QUANTILES
                .iter()
                .position(|(q, _)| *q == name)
                .map(|i| &mut self.quantiles[i]),
        }
    }

    /// Statistics of `rows` frames of `width` values each (row-major), exact quantiles with linear
    /// interpolation (numpy's default).
    pub fn from_columns(values: &[f64], width: usize) -> FeatureStats {
        let n = values.len().checked_div(width).unwrap_or(0);
        let mut s = FeatureStats {
            count: n as u64,
            ..Default::default()
        };
        let mut col = Vec::with_capacity(n);
        for j in 0..width {
            col.clear();
            col.extend((0..n).map(|i| values[i * width + j]));
            let (mn, mx, mean, std) = moments(&col);
            s.min.push(mn);
            s.max.push(mx);
            s.mean.push(mean);
            s.std.push(std);
            col.sort_by(|a, b| a.total_cmp(b));
            for (qi, (_, q)) in QUANTILES.iter().enumerate() {
                s.quantiles[qi].push(quantile_sorted(&col, *q));
            }
        }
        s
    }

    /// Pool per-episode statistics (lerobot `aggregate_stats`).
    pub fn aggregate(parts: &[&FeatureStats]) -> Option<FeatureStats> {
        let first = parts.first()?;
        let width = first.mean.len();
        let total: u64 = parts.iter().map(|p| p.count).sum();
        if parts.iter().any(|p| p.mean.len() != width) {
            return None;
        }
        let mut out = FeatureStats {
            count: total,
            image: first.image,
            ..Default::default()
        };
        let wsum = |f: &dyn Fn(&FeatureStats, usize) -> f64, j: usize| -> f64 {
            if total == 0 {
                return parts.iter().map(|p| f(p, j)).sum::<f64>() / parts.len() as f64;
            }
            parts.iter().map(|p| f(p, j) * p.count as f64).sum::<f64>() / total as f64
        };
        for j in 0..width {
            out.min
                .push(parts.iter().map(|p| p.min[j]).fold(f64::INFINITY, f64::min));
            out.max.push(
                parts
                    .iter()
                    .map(|p| p.max[j])
                    .fold(f64::NEG_INFINITY, f64::max),
            );
            let mean = wsum(&|p, j| p.mean[j], j);
            out.mean.push(mean);
            let var = wsum(&|p, j| p.std[j] * p.std[j] + (p.mean[j] - mean).powi(2), j);
            out.std.push(var.max(0.0).sqrt());
            for qi in 0..5 {
                let q = wsum(
                    &|p, j| p.quantiles[qi].get(j).copied().unwrap_or(p.mean[j]),
                    j,
                );
                out.quantiles[qi].push(q);
            }
        }
        Some(out)
    }

    /// As lerobot writes it into stats.json.
    pub fn to_json(&self) -> Value {
        let wrap = |v: &Vec<f64>| -> Value {
            if self.image {
                Value::Array(v.iter().map(|x| json!([[x]])).collect())
            } else {
                json!(v)
            }
        };
        let mut m = serde_json::Map::new();
        for name in STAT_NAMES {
            if name == "count" {
                m.insert("count".into(), json!([self.count]));
            } else if let Some(v) = self.get(name) {
                m.insert(name.into(), wrap(v));
            }
        }
        Value::Object(m)
    }

    /// Read lerobot's JSON form (vectors or (C,1,1) nests).
    pub fn from_json(v: &Value) -> Option<FeatureStats> {
        let obj = v.as_object()?;
        let mut s = FeatureStats::default();
        for name in STAT_NAMES {
            let Some(val) = obj.get(name) else {
                if name == "count" || name.starts_with('q') {
                    continue;
                }
                return None;
            };
            let (flat, nested) = flatten(val);
            if name == "count" {
                s.count = flat.first().copied().unwrap_or(0.0) as u64;
            } else {
                s.image |= nested;
                *s.get_mut(name)? = flat;
            }
        }
        Some(s)
    }
}

/// Every number of a (nested) JSON value, and whether it was a list of lists.
pub fn flatten(v: &Value) -> (Vec<f64>, bool) {
    match v {
        Value::Array(a) => {
            let mut out = Vec::new();
            let mut nested = false;
            for x in a {
                match x {
                    Value::Array(_) => {
                        nested = true;
                        out.extend(flatten(x).0);
                    }
                    other => out.push(other.as_f64().unwrap_or(f64::NAN)),
                }
            }
            (out, nested)
        }
        other => (vec![other.as_f64().unwrap_or(f64::NAN)], false),
    }
}

/// (min, max, mean, population std), two-pass for accuracy.
pub fn moments(col: &[f64]) -> (f64, f64, f64, f64) {
    moments_of(|| col.iter().copied())
}

/// `moments` of the values `col()` yields (called twice: the mean, then the variance about it).
pub fn moments_of<I: Iterator<Item = f64>>(col: impl Fn() -> I) -> (f64, f64, f64, f64) {
    let mut n = 0usize;
    let mut mn = f64::INFINITY;
    let mut mx = f64::NEG_INFINITY;
    let mut sum = 0.0;
    for x in col() {
        n += 1;
        mn = mn.min(x);
        mx = mx.max(x);
        sum += x;
    }
    if n == 0 {
        return (0.0, 0.0, 0.0, 0.0);
    }
    let n = n as f64;
    let mean = sum / n;
    let var = col().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (mn, mx, mean, var.sqrt())
}

/// numpy's default ("linear") quantile of sorted data.
pub fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => 0.0,
        1 => sorted[0],
        n => {
            let pos = q * (n - 1) as f64;
            let lo = pos.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            let frac = pos - lo as f64;
            sorted[lo] + (sorted[hi] - sorted[lo]) * frac
        }
    }
}

/// Per-channel 256-bin histogram of sampled pixels of an rgb8 stream (one per camera per episode).
#[derive(Debug, Clone)]
pub struct ImageHistogram {
    pub bins: [[u64; 256]; 3],
    pub frames: u64,
}

impl Default for ImageHistogram {
    fn default() -> Self {
        ImageHistogram {
            bins: [[0; 256]; 3],
            frames: 0,
        }
    }
}

impl ImageHistogram {
    /// Add one rgb8 frame, sampling every `stride`-th pixel in x and y (lerobot also subsamples).
    pub fn add_frame(&mut self, rgb: &[u8], width: usize, height: usize, stride: usize) {
        let stride = stride.max(1);
        for y in (0..height).step_by(stride) {
            let row = y * width * 3;
            for x in (0..width).step_by(stride) {
                let i = row + x * 3;
                if let Some(px) = rgb.get(i..i + 3) {
                    self.bins[0][px[0] as usize] += 1;
                    self.bins[1][px[1] as usize] += 1;
                    self.bins[2][px[2] as usize] += 1;
                }
            }
        }
        self.frames += 1;
    }

    /// Statistics in [0, 1], shape (3, 1, 1), count = frames.
    pub fn stats(&self) -> FeatureStats {
        let mut s = FeatureStats {
            count: self.frames,
            image: true,
            ..Default::default()
        };
        for bins in &self.bins {
            let n: u64 = bins.iter().sum();
            let first = bins.iter().position(|&c| c > 0).unwrap_or(0);
            let last = bins.iter().rposition(|&c| c > 0).unwrap_or(0);
            let nf = n.max(1) as f64;
            let mean = bins
                .iter()
                .enumerate()
                .map(|(v, &c)| v as f64 * c as f64)
                .sum::<f64>()
                / nf;
            let var = bins
                .iter()
                .enumerate()
                .map(|(v, &c)| (v as f64 - mean).powi(2) * c as f64)
                .sum::<f64>()
                / nf;
            s.min.push(first as f64 / 255.0);
            s.max.push(last as f64 / 255.0);
            s.mean.push(mean / 255.0);
            s.std.push(var.sqrt() / 255.0);
            for (qi, (_, q)) in QUANTILES.iter().enumerate() {
                s.quantiles[qi].push(hist_quantile(bins, n, *q) / 255.0);
            }
        }
        s
    }
}

/// Linear-interpolated quantile of a histogram of integer values (same as numpy on the expanded data).
fn hist_quantile(bins: &[u64; 256], n: u64, q: f64) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let pos = q * (n - 1) as f64;
    let lo = pos.floor() as u64;
    let frac = pos - lo as f64;
    let value_at = |rank: u64| -> f64 {
        let mut acc = 0u64;
        for (v, &c) in bins.iter().enumerate() {
            acc += c;
            if acc > rank {
                return v as f64;
            }
        }
        255.0
    };
    let a = value_at(lo);
    let b = value_at((lo + 1).min(n - 1));
    a + (b - a) * frac
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn column_stats_match_numpy() {
        // numpy: a = [[0,10],[1,20],[2,30],[3,40]]
        let v = [0.0, 10.0, 1.0, 20.0, 2.0, 30.0, 3.0, 40.0];
        let s = FeatureStats::from_columns(&v, 2);
        assert_eq!(s.count, 4);
        assert_eq!(s.min, vec![0.0, 10.0]);
        assert_eq!(s.max, vec![3.0, 40.0]);
        assert_eq!(s.mean, vec![1.5, 25.0]);
        assert!((s.std[0] - 1.118033988749895).abs() < 1e-12);
        assert!((s.quantiles[0][0] - 0.03).abs() < 1e-12); // np.quantile([0,1,2,3], .01)
        assert!((s.quantiles[2][1] - 25.0).abs() < 1e-12);
    }

    #[test]
    fn pooled_stats_equal_stats_of_the_concatenation() {
        let a = [1.0, 2.0, 3.0];
        let b = [10.0, 20.0];
        let sa = FeatureStats::from_columns(&a, 1);
        let sb = FeatureStats::from_columns(&b, 1);
        let all = FeatureStats::from_columns(&[1.0, 2.0, 3.0, 10.0, 20.0], 1);
        let p = FeatureStats::aggregate(&[&sa, &sb]).unwrap();
        assert_eq!(p.count, 5);
        assert_eq!(p.min, all.min);
        assert_eq!(p.max, all.max);
        assert!((p.mean[0] - all.mean[0]).abs() < 1e-12);
        assert!((p.std[0] - all.std[0]).abs() < 1e-12);
    }

    #[test]
    fn histogram_quantiles_equal_exact_ones() {
        let mut h = ImageHistogram::default();
        let px: Vec<u8> = (0..=255u8).flat_map(|v| [v, 255 - v, 7]).collect();
        h.add_frame(&px, 256, 1, 1);
        let s = h.stats();
        assert!(s.image);
        assert_eq!(s.count, 1);
        let exact =
            FeatureStats::from_columns(&(0..=255).map(|v| v as f64 / 255.0).collect::<Vec<_>>(), 1);
        for qi in 0..5 {
            assert!((s.quantiles[qi][0] - exact.quantiles[qi][0]).abs() < 1e-12);
        }
        assert!((s.mean[0] - exact.mean[0]).abs() < 1e-12);
        assert!((s.std[0] - exact.std[0]).abs() < 1e-12);
        assert_eq!(s.min[2], 7.0 / 255.0);
        assert_eq!(s.std[2], 0.0);
    }

    #[test]
    fn json_round_trip_keeps_image_nesting() {
        let mut h = ImageHistogram::default();
        h.add_frame(&[10, 20, 30], 1, 1, 1);
        let s = h.stats();
        let j = s.to_json();
        assert_eq!(j["mean"][1], json!([[20.0 / 255.0]]));
        assert_eq!(FeatureStats::from_json(&j).unwrap(), s);
    }
}
