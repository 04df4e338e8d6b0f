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
    /// ENOSPC (or a write that failed because the filesystem is full), wherever it happened.
    #[error("no space left on the disk holding {} ({detail}); free space there or record into a --dataset folder on another disk", path.display())]
    DiskFull { path: PathBuf, detail: String },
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
        if is_enospc(&source) {
            return DatasetError::DiskFull {
                path: path.to_path_buf(),
                detail: format!("cannot {action} it: {source}"),
            };
        }
        if source.kind() == std::io::ErrorKind::NotFound && path.ends_with("meta/info.json") {
            return DatasetError::invalid(
                path,
                "does not exist",
                "point at the dataset folder (the one holding meta/info.json)",
            );
        }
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

    /// Whether this failure is a full disk: ENOSPC or EDQUOT itself, or an error text that carries it
    /// (parquet and ffmpeg report the OS error as text).
    pub fn is_disk_full(&self) -> bool {
        match self {
            DatasetError::DiskFull { .. } => true,
            DatasetError::Io { source, .. } => is_enospc(source),
            other => text_says_disk_full(&other.to_string()),
        }
    }

    /// The same failure as [`DatasetError::DiskFull`] naming the disk of `dataset` when it is one (the
    /// file it happened on goes into the detail, relative to the dataset), else itself.
    pub fn or_disk_full(self, dataset: &Path) -> Self {
        if !self.is_disk_full() {
            return self;
        }
        let detail = match self {
            DatasetError::DiskFull { path, detail } if path == dataset => detail,
            DatasetError::DiskFull { path, detail } => format!(
                "{}: {detail}",
                path.strip_prefix(dataset).unwrap_or(&path).display()
            ),
            other => other.to_string(),
        };
        DatasetError::DiskFull {
            path: dataset.to_path_buf(),
            detail,
        }
    }

    pub(crate) fn arrow(path: &Path, source: arrow_schema::ArrowError) -> Self {
        DatasetError::Arrow {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// ENOSPC (28) or EDQUOT (122): nothing more can be written there.
pub fn is_enospc(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::StorageFull
        || e.kind() == std::io::ErrorKind::QuotaExceeded
        || matches!(e.raw_os_error(), Some(28) | Some(122))
}

/// An error text (ffmpeg's stderr, a parquet error) that reports a full disk.
pub fn text_says_disk_full(text: &str) -> bool {
    let t = text.to_ascii_lowercase();
    t.contains("no space left on device")
        || t.contains("os error 28")
        || t.contains("disk quota exceeded")
        || t.contains("os error 122")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_is_recognised_from_the_os_error_and_from_texts() {
        let e = DatasetError::io(
            "write",
            Path::new("/d/x"),
            std::io::Error::from_raw_os_error(28),
        );
        assert!(matches!(e, DatasetError::DiskFull { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("no space left on the disk holding /d/x"),
            "{e}"
        );
        let other = DatasetError::io(
            "write",
            Path::new("/d/x"),
            std::io::Error::from_raw_os_error(5),
        );
        assert!(!other.is_disk_full(), "{other}");
        let ff = DatasetError::Ffmpeg {
            what: "encoding /d/take/cam.mp4".into(),
            detail: "Broken pipe [out#0/mp4] Error writing trailer: No space left on device".into(),
        };
        assert!(ff.is_disk_full());
        let named = ff.or_disk_full(Path::new("/d"));
        assert!(matches!(named, DatasetError::DiskFull { .. }), "{named}");
        let deep = DatasetError::io(
            "write",
            Path::new("/d/videos/f.mp4.tmp"),
            std::io::Error::from_raw_os_error(28),
        )
        .or_disk_full(Path::new("/d"));
        assert_eq!(
            deep.to_string(),
            "no space left on the disk holding /d (videos/f.mp4.tmp: cannot write it: No space left on device (os error 28)); free space there or record into a --dataset folder on another disk"
        );
        let not = DatasetError::Ffmpeg {
            what: "encoding".into(),
            detail: "Broken pipe".into(),
        };
        assert!(!not.is_disk_full());
        assert!(matches!(
            not.or_disk_full(Path::new("/d")),
            DatasetError::Ffmpeg { .. }
        ));
    }
}
