//! info.json rules: version, required keys, fps, the types of the totals and chunks_size, every
//! feature's dtype and shape, the default features, feature names, the data/video path templates and
//! splits. The checks read the document as written (`InfoDoc::raw`): the lenient model fills in
//! defaults for what is missing or of the wrong type, which lerobot does not.

use super::InfoDoc;
use super::Report;
use crate::dataset::layout::{CODEBASE_VERSION, DEFAULT_FEATURES, INFO};
use crate::dataset::meta::{OPTIONAL_INFO_KEYS, REQUIRED_INFO_KEYS};
use serde_json::Value;

pub(super) fn check_info(rep: &mut Report, info: &InfoDoc) {
    let f = INFO;
    let obj = info.raw.as_object();
    if info.codebase_version != CODEBASE_VERSION {
        rep.err(
            "info-version",
            f,
            format!(
                "codebase_version is {:?}, not \"v3.0\"",
                info.codebase_version
            ),
            "convert the dataset with lerobot's v2.1→v3.0 converter",
        );
    }
    let missing: Vec<&str> = REQUIRED_INFO_KEYS
        .iter()
        .copied()
        .filter(|k| obj.map(|o| !o.contains_key(*k)).unwrap_or(true))
        .collect();
    if !missing.is_empty() {
        rep.warn(
            "info-keys",
            f,
            format!("missing keys {missing:?}"),
            "add them as lerobot writes them",
        );
    }
    let extra: Vec<&str> = obj
        .map(|o| {
            o.keys()
                .map(String::as_str)
                .filter(|k| !REQUIRED_INFO_KEYS.contains(k) && !OPTIONAL_INFO_KEYS.contains(k))
                .collect()
        })
        .unwrap_or_default();
    if !extra.is_empty() {
        rep.warn(
            "info-extra-keys",
            f,
            format!("keys lerobot does not write: {extra:?} (the loader ignores them)"),
            "nothing to do unless a tool of yours relies on them; untether keeps them as they are",
        );
    }
    let fps_ok = obj
        .and_then(|o| o.get("fps"))
        .and_then(Value::as_u64)
        .is_some_and(|v| v > 0);
    if !fps_ok {
        rep.err(
            "info-fps",
            f,
            format!(
                "fps is {}, not a positive integer",
                obj.and_then(|o| o.get("fps"))
                    .map(|v| v.to_string())
                    .unwrap_or("missing".into())
            ),
            "set \"fps\" to the recording rate, e.g. 50",
        );
    }
    check_types(rep, info);
    check_features(rep, info);
    check_paths(rep, info);
    for k in DEFAULT_FEATURES {
        if info.feature(k).is_none() {
            rep.err(
                "info-default-features",
                f,
                format!("feature '{k}' is not declared"),
                "declare the five default features (timestamp float32, frame_index/episode_index/index/task_index int64)",
            );
        }
    }
    for feat in &info.features {
        if feat.key.contains('/') {
            rep.err(
                "info-feature-name",
                f,
                format!("feature name '{}' contains '/'", feat.key),
                "rename the feature ('/' separates the episodes stats columns)",
            );
        }
    }
}

/// The totals and chunks_size are integers lerobot computes with (a string makes it raise, a
/// chunks_size of 0 or less is rejected); splits is an object of "start:end" strings.
fn check_types(rep: &mut Report, info: &InfoDoc) {
    let f = INFO;
    let Some(obj) = info.raw.as_object() else {
        return;
    };
    for k in ["total_episodes", "total_frames", "total_tasks"] {
        match obj.get(k) {
            None => {} // info-keys names it
            Some(v) if v.is_u64() => {}
            Some(v) => rep.err(
                "info-types",
                f,
                format!("{k} is {v}, not a non-negative integer"),
                format!("write {k} as a number without quotes (lerobot computes with it)"),
            ),
        }
    }
    match obj.get("chunks_size") {
        None => {}
        Some(v) if v.as_u64().is_some_and(|n| n > 0) => {}
        Some(v) => rep.err(
            "info-chunks-size",
            f,
            format!("chunks_size is {v}, not a positive integer (lerobot refuses to load)"),
            "set \"chunks_size\": 1000 (lerobot's default)",
        ),
    }
    for k in ["data_files_size_in_mb", "video_files_size_in_mb"] {
        if let Some(v) = obj.get(k).filter(|v| !v.as_f64().is_some_and(|x| x > 0.0)) {
            rep.warn(
                "info-types",
                f,
                format!(
                    "{k} is {v}, not a positive number (the loader does not use it; writers do)"
                ),
                format!(
                    "set {k} to lerobot's default ({})",
                    if k.starts_with("data") { 100 } else { 200 }
                ),
            );
        }
    }
    if let Some(v) = obj.get("splits") {
        let ok = v.as_object().is_some_and(|m| {
            m.values()
                .all(|x| x.as_str().is_some_and(|s| s.contains(':')))
        });
        if !ok {
            rep.err(
                "info-splits",
                f,
                format!("splits is {v}, not an object of \"start:end\" ranges"),
                format!(
                    "write \"splits\": {{\"train\": \"0:{}\"}} (lerobot and its tools index it by split name)",
                    info.total("total_episodes").unwrap_or(0)
                ),
            );
        }
    }
}

/// The dtypes lerobot (through Hugging Face `datasets`) can build a column from.
const KNOWN_DTYPES: [&str; 16] = [
    "float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "uint16",
    "uint32", "uint64", "bool", "string", "video", "image", "language",
];

/// Every feature is an object with a known string dtype and a shape of positive integers; a camera's
/// shape is (height, width, 3) in the order its names give.
fn check_features(rep: &mut Report, info: &InfoDoc) {
    let f = INFO;
    let Some(feats) = info.raw.get("features").and_then(Value::as_object) else {
        return;
    };
    for (key, v) in feats {
        let Some(obj) = v.as_object() else {
            rep.err(
                "info-features",
                f,
                format!("feature '{key}' is {v}, not an object with dtype and shape"),
                "restore the feature's declaration (dtype, shape, names) or remove the feature and its column",
            );
            continue;
        };
        match obj.get("dtype") {
            Some(Value::String(d)) if KNOWN_DTYPES.contains(&d.as_str()) => {}
            Some(Value::String(d)) => rep.err(
                "info-features",
                f,
                format!("feature '{key}' has dtype {d:?}, which lerobot cannot load"),
                format!("use one of {KNOWN_DTYPES:?} (the one its data column is written with)"),
            ),
            Some(d) => rep.err(
                "info-features",
                f,
                format!("feature '{key}' has dtype {d}, not a string"),
                "write the dtype as a string such as \"float32\"",
            ),
            None => rep.err(
                "info-features",
                f,
                format!("feature '{key}' has no dtype"),
                "add the dtype its data column is written with, e.g. \"float32\"",
            ),
        }
        let shape_ok = obj
            .get("shape")
            .and_then(Value::as_array)
            .is_some_and(|a| a.iter().all(|x| x.as_u64().is_some_and(|n| n > 0)));
        if !shape_ok {
            rep.err(
                "info-features",
                f,
                format!(
                    "feature '{key}' has shape {}, not a list of positive integers",
                    obj.get("shape")
                        .map(Value::to_string)
                        .unwrap_or("missing".into())
                ),
                "write the shape as a list, e.g. [14] for 14 values per frame or [1] for a scalar",
            );
            continue;
        }
        let Some(feat) = info.feature(key) else {
            continue;
        };
        if feat.is_camera() {
            let names = feat.dim_names();
            let channels = match (feat.shape.as_slice(), names.first().map(String::as_str)) {
                ([c, _, _], Some("channels")) => Some(*c),
                ([_, _, c], _) => Some(*c),
                _ => None,
            };
            if channels != Some(3) {
                rep.err(
                    "info-camera-shape",
                    f,
                    format!(
                        "camera '{key}' has shape {:?}: lerobot decodes frames as 3-channel RGB (height, width, 3)",
                        feat.shape
                    ),
                    "set the shape to [height, width, 3] with names [\"height\", \"width\", \"channels\"]",
                );
            }
        }
    }
}

/// data_path and video_path are format strings lerobot fills with `str.format`: they must be there
/// (video_path when there are video features) and use only the placeholders it passes.
fn check_paths(rep: &mut Report, info: &InfoDoc) {
    let f = INFO;
    let obj = info.raw.as_object();
    let has_video = info.videos().next().is_some();
    for (key, needed, allowed, example) in [
        (
            "data_path",
            true,
            &["chunk_index", "file_index"][..],
            crate::dataset::layout::DATA_PATH,
        ),
        (
            "video_path",
            has_video,
            &["video_key", "chunk_index", "file_index"][..],
            crate::dataset::layout::VIDEO_PATH,
        ),
    ] {
        match obj.and_then(|o| o.get(key)) {
            Some(Value::String(t)) => {
                let unknown: Vec<&str> = placeholders(t)
                    .into_iter()
                    .filter(|p| !allowed.contains(p))
                    .collect();
                if !unknown.is_empty() {
                    rep.err(
                        "info-paths",
                        f,
                        format!("{key} {t:?} uses {unknown:?}; lerobot fills in only {allowed:?}"),
                        format!("set {key} to {example:?}"),
                    );
                }
            }
            Some(Value::Null) | None if !needed => {}
            Some(v) => rep.err(
                if key == "video_path" {
                    "info-video-path"
                } else {
                    "info-paths"
                },
                f,
                format!("{key} is {v}, not a path template"),
                format!("set {key} to {example:?}"),
            ),
            None => rep.err(
                if key == "video_path" {
                    "info-video-path"
                } else {
                    "info-paths"
                },
                f,
                format!(
                    "has no {key}{}",
                    if has_video && key == "video_path" {
                        " but has video features"
                    } else {
                        ""
                    }
                ),
                format!("set {key} to {example:?}"),
            ),
        }
    }
}

/// The names of the `{...}` placeholders of a format string (`{{` escapes a brace).
fn placeholders(t: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = t;
    while let Some(i) = rest.find('{') {
        if rest[i + 1..].starts_with('{') {
            rest = &rest[i + 2..];
            continue;
        }
        let Some(j) = rest[i..].find('}') else { break };
        let inner = &rest[i + 1..i + j];
        out.push(inner.split([':', '!']).next().unwrap_or(inner));
        rest = &rest[i + j + 1..];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::placeholders;

    #[test]
    fn placeholders_are_the_names_before_the_format_spec() {
        assert_eq!(
            placeholders("videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"),
            ["video_key", "chunk_index", "file_index"]
        );
        assert_eq!(
            placeholders("a{{b}}/{episode_index:06d}"),
            ["episode_index"]
        );
        assert!(placeholders("plain/path.parquet").is_empty());
    }
}
