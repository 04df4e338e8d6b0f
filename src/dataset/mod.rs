//! LeRobot v3.0 datasets: the typed metadata (`meta`), the parquet writer (`write`), video through an
//! ffmpeg subprocess (`video`), the recorder thread behind `RecorderSink` (`recorder`), crash repair and
//! resume (`repair`), the safe episode delete (`delete`) and `dataset info` (`info`); the tolerant reader
//! (`read`), checks (`check`) and metrics (`metrics`) belong to the review work.
//! Nothing here touches the control loop: the loop only calls `RecorderSink::send`, which never blocks.
//! Formats follow SPEC §4 and the datasets the real lerobot 0.6.1 wrote (`../shared/lerobot/golden*`).

pub mod check;
pub mod delete;
pub mod info;
pub mod load;
pub mod meta;
pub mod metrics;
pub mod read;
pub mod recorder;
pub mod repair;
pub mod stats;
pub mod video;
pub mod write;

pub use delete::{delete_episodes, DeleteReport};
pub use meta::{EpisodeMeta, Feature, Info};
pub use recorder::{Recorder, RecorderConfig};
pub use repair::RepairReport;
pub use video::{VideoCodec, VideoConfig};

use std::path::{Path, PathBuf};

/// Everything that can go wrong with a dataset on disk. Each message names the file and says what to do.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("cannot {action} {}: {source}", path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a readable parquet file ({source}); restore it from a backup or delete the dataset folder", path.display())]
    Parquet {
        path: PathBuf,
        source: parquet::errors::ParquetError,
    },
    #[error("{}: arrow data error ({source})", path.display())]
    Arrow {
        path: PathBuf,
        source: arrow_schema::ArrowError,
    },
    #[error("{}: invalid JSON ({source}); fix the file or restore it from a backup", path.display())]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{}: {problem}; {fix}", path.display())]
    Invalid {
        path: PathBuf,
        problem: String,
        fix: String,
    },
    #[error("cannot append to {}: its {what} is {existing} but this session records {ours}; record into a new --dataset folder (or pick the settings the dataset was recorded with)", dir.display())]
    Incompatible {
        dir: PathBuf,
        what: String,
        existing: String,
        ours: String,
    },
    #[error("{}: no episode {episode} (the dataset has {total} episodes, 0..{total})", dir.display())]
    NoSuchEpisode {
        dir: PathBuf,
        episode: u64,
        total: u64,
    },
    #[error(
        "ffmpeg {what} failed: {detail} (is Debian's ffmpeg installed? `apt-get install ffmpeg`)"
    )]
    Ffmpeg { what: String, detail: String },
    #[error("{} is in use by another untether process (lock {}); close that session first", dir.display(), lock.display())]
    Locked { dir: PathBuf, lock: PathBuf },
    #[error("recorder: {0}")]
    Recorder(String),
}

impl DatasetError {
    pub(crate) fn io(action: &'static str, path: &Path, source: std::io::Error) -> Self {
        DatasetError::Io {
            action,
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn invalid(path: &Path, problem: impl Into<String>, fix: impl Into<String>) -> Self {
        DatasetError::Invalid {
            path: path.to_path_buf(),
            problem: problem.into(),
            fix: fix.into(),
        }
    }

    pub(crate) fn parquet(path: &Path, source: parquet::errors::ParquetError) -> Self {
        DatasetError::Parquet {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn arrow(path: &Path, source: arrow_schema::ArrowError) -> Self {
        DatasetError::Arrow {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Folder (inside a dataset) for untether's own state: the take being recorded, the commit journal, the
/// label sidecar, the lock. The lerobot loader only looks at `meta/`, `data/` and `videos/`.
pub const STATE_DIR: &str = ".untether";

/// The default folder for a session without `--dataset`: `$XDG_DATA_HOME/untether/datasets/<timestamp>`.
pub fn default_dataset_dir(now_unix_s: u64) -> PathBuf {
    let base = std::env::var_os("XDG_DATA_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))
        .unwrap_or_else(|| PathBuf::from("."));
    base.join("untether")
        .join("datasets")
        .join(utc_stamp(now_unix_s))
}

/// Creates a fresh, empty default dataset folder for a session started at `now_unix_s`: the timestamped
/// name, or `-2`, `-3`, … after it when that exists already (two sessions started in the same second
/// must never share a folder). `create_dir` is atomic, so concurrent sessions cannot pick the same one.
pub fn reserve_default_dataset_dir(now_unix_s: u64) -> Result<PathBuf, DatasetError> {
    let first = default_dataset_dir(now_unix_s);
    let parent = first
        .parent()
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("."));
    std::fs::create_dir_all(&parent).map_err(|e| DatasetError::io("create folder", &parent, e))?;
    for n in 1..1000 {
        let dir = if n == 1 {
            first.clone()
        } else {
            PathBuf::from(format!("{}-{n}", first.display()))
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(DatasetError::io("create folder", &dir, e)),
        }
    }
    Err(DatasetError::invalid(
        &parent,
        "a thousand dataset folders already exist for this second",
        "pass --dataset DIR",
    ))
}

/// `YYYYMMDD-HHMMSS` in UTC (civil-from-days, no time crate needed).
pub fn utc_stamp(unix_s: u64) -> String {
    let days = (unix_s / 86_400) as i64;
    let rem = unix_s % 86_400;
    let (h, m, s) = (rem / 3600, (rem % 3600) / 60, rem % 60);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let mo = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if mo <= 2 { 1 } else { 0 };
    format!("{y:04}{mo:02}{d:02}-{h:02}{m:02}{s:02}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamp_known_dates() {
        assert_eq!(utc_stamp(0), "19700101-000000");
        assert_eq!(utc_stamp(951_782_400), "20000229-000000");
        assert_eq!(utc_stamp(1_797_163_200 + 3661), "20261213-130101");
    }
}
