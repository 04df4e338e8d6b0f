//! Typed LeRobot v3.0 metadata: `meta/info.json` (features in their file order), the episode rows of
//! `meta/episodes/…parquet`, the frames an episode writes (`EpisodeFrames`) and the video feature
//! block (SPEC §4). One model for every reader: info.json is parsed strictly (writer side) or leniently
//! (review, check) into the same `Info`. Pure data + JSON; parquet lives in `columns`/`encode`.
//! Unknown info.json keys are kept so a rewrite (delete) does not lose them. What a Mobile ALOHA
//! session records is the recorder's business (`recorder::features`).

use super::error::DatasetError;
use super::layout::{
    check_template, format_template, Layout, CODEBASE_VERSION, DATA_PATH, DEFAULT_FEATURES,
    VIDEO_PATH,
};
use super::stats::FeatureStats;
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::Path;

/// The info.json keys lerobot 0.6.1 needs (check reports a missing one) and the ones it may have;
/// anything else is kept as it is (`Info::extra`).
pub const REQUIRED_INFO_KEYS: [&str; 11] = [
    "codebase_version",
    "fps",
    "features",
    "total_episodes",
    "total_frames",
    "total_tasks",
    "chunks_size",
    "data_files_size_in_mb",
    "video_files_size_in_mb",
    "data_path",
    "video_path",
];
pub const OPTIONAL_INFO_KEYS: [&str; 2] = ["robot_type", "splits"];

/// lerobot's defaults (DEFAULT_CHUNK_SIZE, DEFAULT_DATA_FILE_SIZE_IN_MB, DEFAULT_VIDEO_FILE_SIZE_IN_MB).
pub const CHUNKS_SIZE: u64 = 1000;
pub const DATA_FILES_SIZE_IN_MB: u64 = 100;
pub const VIDEO_FILES_SIZE_IN_MB: u64 = 200;
/// What a feature is, as far as review and check care.
#[derive(Debug, Clone, PartialEq)]
pub enum FeatureKind {
    /// A camera stored as MP4 under `videos/`.
    Video,
    /// A camera stored as PNG bytes inside the data parquet.
    Image,
    /// Numbers: `dim` values per frame (1 for scalars).
    Numeric { dim: usize },
    /// Strings or anything we do not plot.
    Other,
}

/// One entry of `info.features`. `key` is its name in the `features` map (not serialised inside it).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Feature {
    #[serde(skip)]
    pub key: String,
    pub dtype: String,
    pub shape: Vec<usize>,
    #[serde(default)]
    pub names: serde_json::Value,
    /// The `info` object of video features (codec, pix_fmt, ...), if any.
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
    pub fn kind(&self) -> FeatureKind {
        match self.dtype.as_str() {
            "video" => FeatureKind::Video,
            "image" => FeatureKind::Image,
            "string" | "language" | "unknown" => FeatureKind::Other,
            _ => FeatureKind::Numeric { dim: self.width() },
        }
    }
    pub fn is_camera(&self) -> bool {
        matches!(self.kind(), FeatureKind::Video | FeatureKind::Image)
    }
    /// A vector worth plotting: numeric and not one of the five bookkeeping columns.
    pub fn is_signal(&self) -> bool {
        matches!(self.kind(), FeatureKind::Numeric { .. })
            && !DEFAULT_FEATURES.contains(&self.key.as_str())
    }
    /// Values per frame of a numeric feature (0 for the others).
    pub fn dim(&self) -> usize {
        match self.kind() {
            FeatureKind::Numeric { dim } => dim,
            _ => 0,
        }
    }
    /// One name per dimension when info.json gives them (flattened, also from older
    /// `{"motors": [...]}` objects), else empty. A scalar's names count only when there is one.
    pub fn dim_names(&self) -> Vec<String> {
        fn flatten(v: &serde_json::Value, out: &mut Vec<String>) {
            match v {
                serde_json::Value::String(s) => out.push(s.clone()),
                serde_json::Value::Array(a) => a.iter().for_each(|x| flatten(x, out)),
                serde_json::Value::Object(m) => m.values().for_each(|x| flatten(x, out)),
                _ => {}
            }
        }
        let mut names = Vec::new();
        flatten(&self.names, &mut names);
        // Names of cameras describe axes, not values.
        if self.kind() == (FeatureKind::Numeric { dim: 1 }) && names.len() != 1 {
            names.clear();
        }
        names
    }
    /// Name of dimension `i`: from `names` or `key[i]`.
    pub fn dim_name(&self, i: usize) -> String {
        self.dim_names()
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("{}[{i}]", self.key))
    }
    /// (height, width) of a camera from its shape and names.
    pub fn frame_size(&self) -> Option<(usize, usize)> {
        if self.shape.len() != 3 {
            return None;
        }
        if self.dim_names().first().map(String::as_str) == Some("channels") {
            Some((self.shape[1], self.shape[2]))
        } else {
            Some((self.shape[0], self.shape[1]))
        }
    }
}

/// Features in the order of the file (it is the column order of the data files and of the stats).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Features(Vec<Feature>);

impl FromIterator<(String, Feature)> for Features {
    fn from_iter<I: IntoIterator<Item = (String, Feature)>>(it: I) -> Self {
        Features(
            it.into_iter()
                .map(|(key, f)| Feature { key, ..f })
                .collect(),
        )
    }
}

impl<'a> IntoIterator for &'a Features {
    type Item = &'a Feature;
    type IntoIter = std::slice::Iter<'a, Feature>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl Features {
    pub fn get(&self, key: &str) -> Option<&Feature> {
        self.0.iter().find(|f| f.key == key)
    }
    pub fn get_mut(&mut self, key: &str) -> Option<&mut Feature> {
        self.0.iter_mut().find(|f| f.key == key)
    }
    pub fn as_slice(&self) -> &[Feature] {
        &self.0
    }
    /// (name, feature) pairs, in order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Feature)> {
        self.0.iter().map(|f| (f.key.as_str(), f))
    }
    pub fn keys(&self) -> Vec<String> {
        self.0.iter().map(|f| f.key.clone()).collect()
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
        for f in &self.0 {
            m.serialize_entry(&f.key, f)?;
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
                Ok(out.into_iter().collect())
            }
        }
        d.deserialize_map(V)
    }
}

/// How to read a `meta/info.json`: *strict* (resume, delete, `dataset info`: every key lerobot writes,
/// v3.0, fps > 0, the default features) or *lenient* (review, check: only `features` is
/// indispensable, everything else falls back to lerobot's defaults).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Parse {
    Strict,
    Lenient,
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

    /// Read `dir/meta/info.json` strictly.
    pub fn load(dir: &Path) -> Result<Info, DatasetError> {
        let path = Layout::new(dir).info_json();
        let text =
            std::fs::read_to_string(&path).map_err(|e| DatasetError::io("read", &path, e))?;
        let info: Info = serde_json::from_str(&text).map_err(|source| DatasetError::Json {
            path: path.clone(),
            source,
        })?;
        info.validate(&path)?;
        Ok(info)
    }

    /// Parse an info.json document (`path` is only for messages).
    pub fn parse(path: &Path, raw: &serde_json::Value, mode: Parse) -> Result<Info, DatasetError> {
        match mode {
            Parse::Strict => {
                let info = Info::deserialize(raw).map_err(|source| DatasetError::Json {
                    path: path.to_path_buf(),
                    source,
                })?;
                info.validate(path)?;
                Ok(info)
            }
            Parse::Lenient => Info::lenient(path, raw),
        }
    }

    /// The strict rules beyond the JSON shape.
    fn validate(&self, path: &Path) -> Result<(), DatasetError> {
        let info = self;
        if info.codebase_version != CODEBASE_VERSION {
            return Err(DatasetError::invalid(
                path,
                format!(
                    "codebase_version is {:?}, untether reads and writes only v3.0",
                    info.codebase_version
                ),
                "convert it with lerobot's `convert_dataset_v21_to_v30` first",
            ));
        }
        if info.fps == 0 {
            return Err(DatasetError::invalid(
                path,
                "fps is 0",
                "set the dataset's real frame rate",
            ));
        }
        info.check_templates(path)?;
        for k in DEFAULT_FEATURES {
            if info.features.get(k).is_none() {
                return Err(DatasetError::invalid(
                    path,
                    format!("feature {k:?} is missing"),
                    "every lerobot dataset declares timestamp, frame_index, episode_index, index and task_index",
                ));
            }
        }
        Ok(())
    }

    /// `data_path` and `video_path` can be expanded (a width like `{chunk_index:0999999999d}` cannot).
    fn check_templates(&self, path: &Path) -> Result<(), DatasetError> {
        for (key, template, default) in [
            ("data_path", Some(&self.data_path), DATA_PATH),
            ("video_path", self.video_path.as_ref(), VIDEO_PATH),
        ] {
            if let Some(Err(e)) = template.map(|t| check_template(t)) {
                return Err(DatasetError::invalid(
                    path,
                    format!("{key}: {e}"),
                    format!("set {key} to lerobot's \"{default}\""),
                ));
            }
        }
        Ok(())
    }

    /// Only `features` is indispensable: everything else falls back to lerobot's defaults (fps 0,
    /// totals 0, lerobot's templates). Unknown keys go to `extra`.
    fn lenient(path: &Path, raw: &serde_json::Value) -> Result<Info, DatasetError> {
        use serde_json::Value;
        let Some(obj) = raw.as_object() else {
            return Err(DatasetError::invalid(
                path,
                "the top level is not a JSON object",
                "restore meta/info.json (it must be an object with fps, features, totals)",
            ));
        };
        let Some(feats) = obj.get("features").and_then(Value::as_object) else {
            return Err(DatasetError::invalid(
                path,
                "has no \"features\" object",
                "restore meta/info.json: every LeRobot dataset declares its features there",
            ));
        };
        let features = feats
            .iter()
            .map(|(key, f)| {
                let feature = Feature {
                    key: key.clone(),
                    dtype: f
                        .get("dtype")
                        .and_then(Value::as_str)
                        .unwrap_or("unknown")
                        .to_string(),
                    shape: f
                        .get("shape")
                        .and_then(Value::as_array)
                        .map(|a| {
                            a.iter()
                                .filter_map(|x| x.as_u64().map(|v| v as usize))
                                .collect()
                        })
                        .unwrap_or_default(),
                    names: f.get("names").cloned().unwrap_or(Value::Null),
                    info: f.get("info").cloned(),
                };
                (key.clone(), feature)
            })
            .collect();
        let num = |k: &str| {
            obj.get(k)
                .and_then(|x| x.as_u64().or_else(|| x.as_f64().map(|f| f as u64)))
        };
        let text = |k: &str| obj.get(k).and_then(Value::as_str).map(str::to_string);
        let info = Info {
            codebase_version: text("codebase_version").unwrap_or_default(),
            fps: obj
                .get("fps")
                .and_then(Value::as_f64)
                .map(|f| f.round().max(0.0) as u32)
                .unwrap_or(0),
            features,
            total_episodes: num("total_episodes").unwrap_or(0),
            total_frames: num("total_frames").unwrap_or(0),
            total_tasks: num("total_tasks").unwrap_or(0),
            chunks_size: num("chunks_size").unwrap_or(CHUNKS_SIZE),
            data_files_size_in_mb: num("data_files_size_in_mb").unwrap_or(DATA_FILES_SIZE_IN_MB),
            video_files_size_in_mb: num("video_files_size_in_mb").unwrap_or(VIDEO_FILES_SIZE_IN_MB),
            data_path: text("data_path").unwrap_or_else(|| DATA_PATH.to_string()),
            video_path: text("video_path"),
            robot_type: text("robot_type"),
            splits: obj
                .get("splits")
                .and_then(Value::as_object)
                .cloned()
                .unwrap_or_default(),
            extra: obj
                .iter()
                .filter(|(k, _)| {
                    !REQUIRED_INFO_KEYS.contains(&k.as_str())
                        && !OPTIONAL_INFO_KEYS.contains(&k.as_str())
                })
                .map(|(k, v)| (k.clone(), v.clone()))
                .collect(),
        };
        info.check_templates(path)?;
        Ok(info)
    }

    pub fn feature(&self, key: &str) -> Option<&Feature> {
        self.features.get(key)
    }
    pub fn cameras(&self) -> impl Iterator<Item = &Feature> {
        self.features.as_slice().iter().filter(|f| f.is_camera())
    }
    pub fn signals(&self) -> impl Iterator<Item = &Feature> {
        self.features.as_slice().iter().filter(|f| f.is_signal())
    }
    /// Cameras stored as video files (not images in parquet).
    pub fn videos(&self) -> impl Iterator<Item = &Feature> {
        self.features
            .as_slice()
            .iter()
            .filter(|f| f.kind() == FeatureKind::Video)
    }

    pub fn to_json(&self) -> String {
        // Serialising plain data cannot fail; fall back to an empty object just in case.
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".into())
    }

    pub fn data_file(&self, chunk: u64, file: u64) -> String {
        format_template(&self.data_path, "", chunk, file)
    }

    pub fn video_file(&self, key: &str, chunk: u64, file: u64) -> String {
        format_template(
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

/// Where one episode's frames of one camera live.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoLoc {
    pub key: String,
    pub chunk: u64,
    pub file: u64,
    pub from_timestamp: f64,
    pub to_timestamp: f64,
}

/// One row of `meta/episodes/…parquet`. The lenient reader (review, check) fills only the bookkeeping
/// columns: its `stats` stay empty and `meta_chunk`/`meta_file` are 0. It keeps the int64 indices the
/// file holds bit for bit, negative ones too (`-1 as u64`), so check and review show and look them up
/// as they are through `episode_i64`/`from_i64`/`to_i64`; the writer only ever stores 0..N.
#[derive(Debug, Clone, PartialEq, Default)]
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
    pub fn duration_s(&self, fps: f64) -> f64 {
        if fps > 0.0 {
            self.length as f64 / fps
        } else {
            0.0
        }
    }
    pub fn task_label(&self) -> String {
        self.tasks.join(" | ")
    }
    /// `episode_index` as the file's int64 (negative ones too: the lenient reader keeps them).
    pub fn episode_i64(&self) -> i64 {
        self.episode_index as i64
    }
    /// `dataset_from_index` as the data's int64 `index`.
    pub fn from_i64(&self) -> i64 {
        self.dataset_from_index as i64
    }
    /// `dataset_to_index` as the data's int64 `index`.
    pub fn to_i64(&self) -> i64 {
        self.dataset_to_index as i64
    }
}

/// Values of one data column for the frames of an episode (row-major, `width` per frame).
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    F32(Vec<f32>),
    F64(Vec<f64>),
    I64(Vec<i64>),
}

impl Values {
    pub fn len(&self) -> usize {
        match self {
            Values::F32(v) => v.len(),
            Values::F64(v) => v.len(),
            Values::I64(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn as_f64(&self) -> Vec<f64> {
        match self {
            Values::F32(v) => v.iter().map(|&x| x as f64).collect(),
            Values::F64(v) => v.clone(),
            Values::I64(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }
    pub(crate) fn for_dtype(dtype: &str) -> Option<Values> {
        match dtype {
            "float32" => Some(Values::F32(Vec::new())),
            "float64" => Some(Values::F64(Vec::new())),
            "int64" => Some(Values::I64(Vec::new())),
            _ => None,
        }
    }
}

/// The frames of one episode: the non-default, non-visual columns in feature order, and the task of
/// each frame (an index into `tasks`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EpisodeFrames {
    pub columns: Vec<(String, usize, Values)>,
    pub tasks: Vec<String>,
    pub task_of_frame: Vec<u32>,
    /// Image features (PNG in the data parquet), one cell per frame: edits carry them as they are.
    pub images: Vec<(String, Vec<ImageCell>)>,
}

/// One frame of an image feature as lerobot stores it: the PNG bytes and the file name they came from.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImageCell {
    pub bytes: Option<Vec<u8>>,
    pub path: Option<String>,
}

impl EpisodeFrames {
    /// Empty columns for the value features of `info`.
    pub fn for_info(info: &Info, path: &Path) -> Result<EpisodeFrames, DatasetError> {
        let mut columns = Vec::new();
        for key in info.features.value_keys() {
            let f = info.features.get(&key).ok_or_else(|| {
                DatasetError::invalid(path, format!("feature {key:?} vanished"), "report this bug")
            })?;
            let v = Values::for_dtype(&f.dtype).ok_or_else(|| {
                DatasetError::invalid(
                    path,
                    format!("feature {key:?} has dtype {:?}", f.dtype),
                    "untether handles float32, float64 and int64 features (plus videos)",
                )
            })?;
            if f.shape.len() != 1 {
                return Err(DatasetError::invalid(
                    path,
                    format!("feature {key:?} has shape {:?}", f.shape),
                    "untether handles 1-D numeric features",
                ));
            }
            columns.push((key, f.width(), v));
        }
        Ok(EpisodeFrames {
            columns,
            ..Default::default()
        })
    }

    pub fn len(&self) -> usize {
        self.task_of_frame.len()
    }
    pub fn is_empty(&self) -> bool {
        self.task_of_frame.is_empty()
    }
    /// Bytes this episode takes uncompressed (for the file size caps).
    pub fn approx_bytes(&self) -> u64 {
        let per_frame: usize = self.columns.iter().map(|(_, w, _)| w * 4).sum::<usize>() + 5 * 8;
        let images: usize = self
            .images
            .iter()
            .flat_map(|(_, cells)| cells.iter())
            .map(|c| c.bytes.as_ref().map_or(0, Vec::len) + c.path.as_ref().map_or(0, String::len))
            .sum();
        (per_frame * self.len() + images) as u64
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
}
