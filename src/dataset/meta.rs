//! Typed LeRobot v3.0 metadata: `meta/info.json` (features in their file order), the episode rows of
//! `meta/episodes/…parquet` and the video feature block (SPEC §4). Pure data + JSON; parquet lives in
//! `write`. Unknown info.json keys are kept so a rewrite (delete) does not lose them.

use super::stats::FeatureStats;
use super::DatasetError;
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::Path;

pub const CODEBASE_VERSION: &str = "v3.0";
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
/// lerobot's defaults (DEFAULT_CHUNK_SIZE, DEFAULT_DATA_FILE_SIZE_IN_MB, DEFAULT_VIDEO_FILE_SIZE_IN_MB).
pub const CHUNKS_SIZE: u64 = 1000;
pub const DATA_FILES_SIZE_IN_MB: u64 = 100;
pub const VIDEO_FILES_SIZE_IN_MB: u64 = 200;
/// The five features every lerobot dataset has, in lerobot's order.
pub const DEFAULT_FEATURES: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

/// One entry of `info.features`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    pub dtype: String,
    pub shape: Vec<usize>,
    #[serde(default)]
    pub names: serde_json::Value,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub info: Option<serde_json::Value>,
}

impl Feature {
    pub fn is_visual(&self) -> bool {
        self.dtype == "video" || self.dtype == "image"
    }
    pub fn is_video(&self) -> bool {
        self.dtype == "video"
    }
    /// Has statistics (lerobot skips strings).
    pub fn has_stats(&self) -> bool {
        !matches!(self.dtype.as_str(), "string" | "language")
    }
    /// Number of values per frame for a 1-D numeric feature.
    pub fn width(&self) -> usize {
        self.shape.iter().product::<usize>().max(1)
    }
    /// (height, width, channels) of an image/video feature.
    pub fn hwc(&self) -> Option<(u32, u32, u32)> {
        if self.shape.len() != 3 {
            return None;
        }
        let first = self
            .names
            .as_array()
            .and_then(|a| a.first())
            .and_then(|v| v.as_str());
        let s: Vec<u32> = self.shape.iter().map(|&v| v as u32).collect();
        if first == Some("channels") {
            Some((s[1], s[2], s[0]))
        } else {
            Some((s[0], s[1], s[2]))
        }
    }
}

/// Features in the order of the file (it is the column order of the data files and of the stats).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Features(pub Vec<(String, Feature)>);

impl Features {
    pub fn get(&self, key: &str) -> Option<&Feature> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, f)| f)
    }
    pub fn get_mut(&mut self, key: &str) -> Option<&mut Feature> {
        self.0.iter_mut().find(|(k, _)| k == key).map(|(_, f)| f)
    }
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Feature)> {
        self.0.iter().map(|(k, f)| (k.as_str(), f))
    }
    pub fn keys(&self) -> Vec<String> {
        self.0.iter().map(|(k, _)| k.clone()).collect()
    }
    /// Video features, in order.
    pub fn video_keys(&self) -> Vec<String> {
        self.iter()
            .filter(|(_, f)| f.is_video())
            .map(|(k, _)| k.to_string())
            .collect()
    }
    /// Columns of the data files: every feature but videos, in order.
    pub fn data_keys(&self) -> Vec<String> {
        self.iter()
            .filter(|(_, f)| !f.is_video())
            .map(|(k, _)| k.to_string())
            .collect()
    }
    /// Non-default, non-visual data columns (what a recorder supplies per frame).
    pub fn value_keys(&self) -> Vec<String> {
        self.iter()
            .filter(|(k, f)| !f.is_visual() && !DEFAULT_FEATURES.contains(k))
            .map(|(k, _)| k.to_string())
            .collect()
    }
}

impl Serialize for Features {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for Features {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Features;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a map of feature name to feature")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut a: A) -> Result<Features, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = a.next_entry::<String, Feature>()? {
                    out.push((k, v));
                }
                Ok(Features(out))
            }
        }
        d.deserialize_map(V)
    }
}

/// `meta/info.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Info {
    pub codebase_version: String,
    pub fps: u32,
    pub features: Features,
    pub total_episodes: u64,
    pub total_frames: u64,
    pub total_tasks: u64,
    pub chunks_size: u64,
    pub data_files_size_in_mb: u64,
    pub video_files_size_in_mb: u64,
    pub data_path: String,
    pub video_path: Option<String>,
    pub robot_type: Option<String>,
    #[serde(default)]
    pub splits: serde_json::Map<String, serde_json::Value>,
    /// Keys this version does not know, kept as they were.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

impl Info {
    pub fn new(robot_type: &str, fps: u32, features: Features) -> Self {
        let has_video = features.iter().any(|(_, f)| f.is_video());
        Info {
            codebase_version: CODEBASE_VERSION.into(),
            fps,
            features,
            total_episodes: 0,
            total_frames: 0,
            total_tasks: 0,
            chunks_size: CHUNKS_SIZE,
            data_files_size_in_mb: DATA_FILES_SIZE_IN_MB,
            video_files_size_in_mb: VIDEO_FILES_SIZE_IN_MB,
            data_path: DATA_PATH.into(),
            video_path: has_video.then(|| VIDEO_PATH.to_string()),
            robot_type: Some(robot_type.into()),
            splits: serde_json::Map::new(),
            extra: serde_json::Map::new(),
        }
    }

    pub fn load(dir: &Path) -> Result<Info, DatasetError> {
        let path = dir.join("meta/info.json");
        let text =
            std::fs::read_to_string(&path).map_err(|e| DatasetError::io("read", &path, e))?;
        let info: Info = serde_json::from_str(&text).map_err(|source| DatasetError::Json {
            path: path.clone(),
            source,
        })?;
        if info.codebase_version != CODEBASE_VERSION {
            return Err(DatasetError::invalid(
                &path,
                format!(
                    "codebase_version is {:?}, untether reads and writes only v3.0",
                    info.codebase_version
                ),
                "convert it with lerobot's `convert_dataset_v21_to_v30` first",
            ));
        }
        if info.fps == 0 {
            return Err(DatasetError::invalid(
                &path,
                "fps is 0",
                "set the dataset's real frame rate",
            ));
        }
        for k in DEFAULT_FEATURES {
            if info.features.get(k).is_none() {
                return Err(DatasetError::invalid(
                    &path,
                    format!("feature {k:?} is missing"),
                    "every lerobot dataset declares timestamp, frame_index, episode_index, index and task_index",
                ));
            }
        }
        Ok(info)
    }

    pub fn to_json(&self) -> String {
        // Serialising plain data cannot fail; fall back to an empty object just in case.
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".into())
    }

    pub fn data_file(&self, chunk: u64, file: u64) -> String {
        format_path(&self.data_path, "", chunk, file)
    }

    pub fn video_file(&self, key: &str, chunk: u64, file: u64) -> String {
        format_path(
            self.video_path.as_deref().unwrap_or(VIDEO_PATH),
            key,
            chunk,
            file,
        )
    }

    pub fn set_totals(&mut self, episodes: u64, frames: u64, tasks: u64) {
        self.total_episodes = episodes;
        self.total_frames = frames;
        self.total_tasks = tasks;
        self.splits.insert(
            "train".into(),
            serde_json::Value::String(format!("0:{episodes}")),
        );
    }
}

/// Fill lerobot's `{video_key}`, `{chunk_index:03d}`, `{file_index:03d}` placeholders.
pub fn format_path(template: &str, key: &str, chunk: u64, file: u64) -> String {
    template
        .replace("{video_key}", key)
        .replace("{chunk_index:03d}", &format!("{chunk:03}"))
        .replace("{file_index:03d}", &format!("{file:03}"))
}

/// Where one episode's frames of one camera live.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoLoc {
    pub key: String,
    pub chunk: u64,
    pub file: u64,
    pub from_timestamp: f64,
    pub to_timestamp: f64,
}

/// One row of `meta/episodes/…parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMeta {
    pub episode_index: u64,
    pub tasks: Vec<String>,
    pub length: u64,
    pub data_chunk: u64,
    pub data_file: u64,
    pub dataset_from_index: u64,
    pub dataset_to_index: u64,
    pub videos: Vec<VideoLoc>,
    /// Per-feature statistics of this episode, in feature order.
    pub stats: Vec<(String, FeatureStats)>,
    pub meta_chunk: u64,
    pub meta_file: u64,
}

impl EpisodeMeta {
    pub fn video(&self, key: &str) -> Option<&VideoLoc> {
        self.videos.iter().find(|v| v.key == key)
    }
}

/// A video feature with lerobot's `info` block (canonical codec name).
pub fn video_feature(width: u32, height: u32, fps: u32, video: &super::VideoConfig) -> Feature {
    Feature {
        dtype: "video".into(),
        shape: vec![height as usize, width as usize, 3],
        names: serde_json::json!(["height", "width", "channels"]),
        info: Some(video.info_block(width, height, fps)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn golden_info_round_trips_in_order() {
        let text = r#"{"codebase_version":"v3.0","fps":50,"features":{"b":{"dtype":"float32","shape":[2],"names":["x","y"]},
            "a":{"dtype":"int64","shape":[1],"names":null}},"total_episodes":0,"total_frames":0,"total_tasks":0,
            "chunks_size":1000,"data_files_size_in_mb":100,"video_files_size_in_mb":200,"data_path":"d","video_path":null,
            "robot_type":"aloha","splits":{},"custom":7}"#;
        let info: Info = serde_json::from_str(text).unwrap();
        assert_eq!(info.features.keys(), vec!["b", "a"]);
        assert_eq!(info.extra.get("custom"), Some(&serde_json::json!(7)));
        let back = info.to_json();
        assert!(back.find("\"b\"").unwrap() < back.find("\"a\"").unwrap());
        assert!(back.contains("\"custom\": 7"));
    }

    #[test]
    fn paths_are_formatted_like_lerobot() {
        assert_eq!(
            format_path(DATA_PATH, "", 0, 12),
            "data/chunk-000/file-012.parquet"
        );
        assert_eq!(
            format_path(VIDEO_PATH, "observation.images.cam_high", 1, 2),
            "videos/observation.images.cam_high/chunk-001/file-002.mp4"
        );
    }
}
