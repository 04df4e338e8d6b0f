//! The one error type of the dataset library. Every message names the file and says what to do.
//! Imports nothing from the crate.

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
    #[error("{}: no episode {episode} (the dataset has {total} episodes: 0 to {})", dir.display(), total.saturating_sub(1))]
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
    #[error("{}: the edit was stopped by a signal before it replaced anything; the dataset is as it was and the unfinished copy was removed", dir.display())]
    Cancelled { dir: PathBuf },
    #[error("recorder: {0}")]
    Recorder(String),
    // The lenient reader's failures (review and check): same texts as before the fold.
    #[error("{path}: cannot read it ({message}); check that the file exists and is readable")]
    Unreadable { path: PathBuf, message: String },
    #[error("{path}: not valid JSON ({message}); restore the file from a backup or rewrite it")]
    NotJson { path: PathBuf, message: String },
    #[error("{path}: not a readable parquet file ({message}); it is truncated or corrupt: restore it from a backup")]
    NotParquet { path: PathBuf, message: String },
    #[error("{path}: ffmpeg could not decode a frame at {time:.4} s ({message}); check the video with `ffprobe {path}` and that ffmpeg is installed")]
    Decode {
        path: PathBuf,
        time: f64,
        message: String,
    },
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

    /// The lenient reader's parquet failure (message kept as text).
    pub(crate) fn not_parquet(path: &Path, e: impl std::fmt::Display) -> Self {
        DatasetError::NotParquet {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }

    /// The lenient reader's I/O failure (message kept as text).
    pub(crate) fn unreadable(path: &Path, e: impl std::fmt::Display) -> Self {
        DatasetError::Unreadable {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }

    pub(crate) fn arrow(path: &Path, source: arrow_schema::ArrowError) -> Self {
        DatasetError::Arrow {
            path: path.to_path_buf(),
            source,
        }
    }
}
