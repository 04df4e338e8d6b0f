//! info.json rules: version, required keys, fps, the default features, feature names, video_path.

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
    if info.videos().next().is_some() && info.video_path.is_none() {
        rep.err(
            "info-video-path",
            f,
            "has video features but video_path is null",
            "set video_path to \"videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4\"",
        );
    }
}
