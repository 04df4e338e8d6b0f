//! LeRobot v3.0 datasets: the typed metadata (`meta`), the parquet writer (`write`), video through an
//! ffmpeg subprocess (`video`), crash repair and resume (`repair`), the safe episode delete (`delete`)
//! and `dataset info` (`info`); the tolerant reader (`read`), checks (`check`) and metrics (`metrics`)
//! belong to the review work.
//! A format library: nothing here imports `runtime`, `robot` or the recorder (`crate::recorder` sits above).
//! Formats follow SPEC §4 and the datasets the real lerobot 0.6.1 wrote (`../shared/lerobot/golden*`).

pub mod check;
pub mod delete;
pub mod info;
pub mod load;
pub mod meta;
pub mod metrics;
pub mod read;
pub mod repair;
pub mod sidecar;
pub mod stats;
pub mod video;
pub mod write;

pub use delete::{delete_episodes, DeleteOptions, DeleteReport};
pub use meta::{EpisodeMeta, Feature, Info};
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
