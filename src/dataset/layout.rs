//! Every path of a LeRobot v3.0 dataset folder in one place: the `meta/` files, lerobot's data, video
//! and episodes templates (and the one function that fills them), untether's own `.untether/` state
//! names, and the parquet listing. Imports nothing.

use std::path::{Path, PathBuf};

pub const CODEBASE_VERSION: &str = "v3.0";
pub const INFO: &str = "meta/info.json";
pub const TASKS: &str = "meta/tasks.parquet";
pub const STATS: &str = "meta/stats.json";
pub const EPISODES_DIR: &str = "meta/episodes";
pub const META_DIR: &str = "meta";
pub const DATA_DIR: &str = "data";
pub const VIDEOS_DIR: &str = "videos";
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
pub const EPISODES_PATH: &str =
    "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";

/// The five features every lerobot dataset has, in lerobot's order.
pub const DEFAULT_FEATURES: [&str; 5] = [
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
];

/// Folder (inside a dataset) for untether's own state: the take being recorded, the commit journal, the
/// label sidecar, the lock. The lerobot loader only looks at `meta/`, `data/` and `videos/`.
pub const STATE_DIR: &str = ".untether";
/// The journal of a commit in progress (inside `STATE_DIR`).
pub const JOURNAL: &str = "journal.json";
pub const TAKE_DIR: &str = "take";
/// The next take's encoders' files before it starts (inside `STATE_DIR`; never part of the dataset).
pub const WARM_DIR: &str = "warm";
pub const UNDO_DIR: &str = "undo";
pub const UNDO_JOURNAL: &str = "undo.json";
pub const SIDECAR: &str = "episodes.json";
pub const LOCK: &str = "lock";

/// The paths of one dataset folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    pub root: PathBuf,
}

impl Layout {
    pub fn new(root: &Path) -> Layout {
        Layout {
            root: root.to_path_buf(),
        }
    }
    pub fn info_json(&self) -> PathBuf {
        self.root.join(INFO)
    }
    pub fn tasks(&self) -> PathBuf {
        self.root.join(TASKS)
    }
    pub fn stats(&self) -> PathBuf {
        self.root.join(STATS)
    }
    pub fn episodes_dir(&self) -> PathBuf {
        self.root.join(EPISODES_DIR)
    }
    pub fn data_dir(&self) -> PathBuf {
        self.root.join(DATA_DIR)
    }
    pub fn videos_dir(&self) -> PathBuf {
        self.root.join(VIDEOS_DIR)
    }
    /// A data file, from info.json's `data_path` template.
    pub fn data_file(&self, template: &str, chunk: u64, file: u64) -> PathBuf {
        self.root.join(format_template(template, "", chunk, file))
    }
    /// A video file, from info.json's `video_path` template (lerobot's when there is none).
    pub fn video_file(&self, template: Option<&str>, key: &str, chunk: u64, file: u64) -> PathBuf {
        self.root.join(format_template(
            template.unwrap_or(VIDEO_PATH),
            key,
            chunk,
            file,
        ))
    }
    /// `.untether/`
    pub fn state_dir(&self) -> PathBuf {
        self.root.join(STATE_DIR)
    }
    /// `.untether/<name>`
    pub fn state(&self, name: &str) -> PathBuf {
        self.state_dir().join(name)
    }
}

/// The widest zero-padding a path template may ask for (`{chunk_index:03d}` is 3): an index has at
/// most 20 digits, and a width past what `format!` takes would panic.
pub const MAX_TEMPLATE_WIDTH: usize = 32;

/// A path template that cannot be expanded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "path template {template:?}: {{{key}}} asks for width {width}, more than {MAX_TEMPLATE_WIDTH}"
)]
pub struct TemplateError {
    pub template: String,
    pub key: String,
    /// As written (it may not even fit a usize).
    pub width: String,
}

/// Checks that every placeholder of `template` can be expanded (see [`try_format_template`]).
pub fn check_template(template: &str) -> Result<(), TemplateError> {
    try_format_template(template, "", 0, 0).map(|_| ())
}

/// [`try_format_template`] for a template already checked ([`check_template`]; `Info` checks its
/// templates when parsed): one that fails comes back unexpanded, a path that does not exist.
pub fn format_template(template: &str, video_key: &str, chunk: u64, file: u64) -> String {
    try_format_template(template, video_key, chunk, file).unwrap_or_else(|_| template.to_string())
}

/// Expand lerobot's path templates: `{chunk_index:03d}`, `{file_index:03d}`, `{video_key}` (any
/// zero-padded width up to [`MAX_TEMPLATE_WIDTH`]; unknown placeholders are kept as they are).
pub fn try_format_template(
    template: &str,
    video_key: &str,
    chunk: u64,
    file: u64,
) -> Result<String, TemplateError> {
    let mut out = String::new();
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let Some(close) = rest[open..].find('}') else {
            out.push_str(&rest[open..]);
            return Ok(out);
        };
        let inner = &rest[open + 1..open + close];
        let (name, fmt) = match inner.split_once(':') {
            Some((n, f)) => (n, f),
            None => (inner, ""),
        };
        let value = match name {
            "chunk_index" | "episode_chunk" => Some(chunk),
            "file_index" => Some(file),
            _ => None,
        };
        match (name, value) {
            ("video_key", _) => out.push_str(video_key),
            (_, Some(v)) => {
                // As int64 (what the parquet holds): the lenient reader keeps a negative index bit
                // for bit in the u64 (see `meta::EpisodeMeta`), and its path shows it (`chunk--01`).
                let v = v as i64;
                let digits = fmt.trim_start_matches('0').trim_end_matches('d');
                let width = match digits.parse::<usize>() {
                    Ok(w) if w <= MAX_TEMPLATE_WIDTH => w,
                    // Not a number at all (`{chunk_index:x}`): no padding, as before.
                    Err(_) if !digits.bytes().all(|b| b.is_ascii_digit()) || digits.is_empty() => 0,
                    _ => {
                        return Err(TemplateError {
                            template: template.to_string(),
                            key: name.to_string(),
                            width: digits.to_string(),
                        })
                    }
                };
                out.push_str(&format!("{v:0width$}"));
            }
            _ => out.push_str(&rest[open..=open + close]),
        }
        rest = &rest[open + close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

/// Files matching `dir/*/*.parquet`, sorted by path (lerobot's order).
pub fn parquet_files(dir: &Path) -> Vec<PathBuf> {
    chunk_files(dir, "parquet")
}

/// Files matching `dir/*/*.EXT` (a chunk folder's files), sorted by path.
pub fn chunk_files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(chunks) = std::fs::read_dir(dir) else {
        return out;
    };
    for c in chunks.flatten() {
        let p = c.path();
        if !p.is_dir() {
            continue;
        }
        if let Ok(files) = std::fs::read_dir(&p) {
            for f in files.flatten() {
                let fp = f.path();
                if fp.extension().and_then(|e| e.to_str()) == Some(ext) {
                    out.push(fp);
                }
            }
        }
    }
    out.sort();
    out
}

/// (chunk, file) numbers from `.../chunk-XXX/file-YYY.ext`.
pub fn chunk_file_of(path: &Path) -> (u64, u64) {
    let num = |s: Option<&std::ffi::OsStr>, prefix: &str| {
        s.and_then(|x| x.to_str())
            .and_then(|x| x.split('.').next())
            .and_then(|x| x.strip_prefix(prefix))
            .and_then(|x| x.parse().ok())
            .unwrap_or(0)
    };
    let file = num(path.file_name(), "file-");
    let chunk = num(path.parent().and_then(Path::file_name), "chunk-");
    (chunk, file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn templates_expand_like_python_format() {
        assert_eq!(
            format_template(VIDEO_PATH, "cam", 1, 12),
            "videos/cam/chunk-001/file-012.mp4"
        );
        assert_eq!(
            format_template(DATA_PATH, "", 0, 12),
            "data/chunk-000/file-012.parquet"
        );
        assert_eq!(format_template("a{unknown}b{", "", 0, 0), "a{unknown}b{");
        // A width past the bound is an error naming the template and the key, never a panic.
        let huge = "data/chunk-{chunk_index:0999999999d}/file-{file_index:03d}.parquet";
        let e = try_format_template(huge, "", 0, 0).unwrap_err();
        assert_eq!(
            (e.key.as_str(), e.width.as_str()),
            ("chunk_index", "999999999")
        );
        assert!(
            e.to_string().contains(huge) && e.to_string().contains("{chunk_index}"),
            "{e}"
        );
        let too_long = "{file_index:099999999999999999999999999d}";
        assert_eq!(check_template(too_long).unwrap_err().key, "file_index");
        assert_eq!(format_template(huge, "", 0, 0), huge);
        assert_eq!(
            try_format_template("{file_index:032d}", "", 7, 7)
                .unwrap()
                .len(),
            32
        );
        assert!(check_template("{file_index:033d}").is_err());
    }

    #[test]
    fn chunk_and_file_from_path() {
        assert_eq!(
            chunk_file_of(Path::new("data/chunk-002/file-010.parquet")),
            (2, 10)
        );
    }
}
