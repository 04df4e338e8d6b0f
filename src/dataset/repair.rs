//! Leftovers of a crash or kill -9, found and repaired when a dataset is opened: an interrupted save is
//! rolled forward from its journal (or an interrupted undo from its own), the unfinished take, the
//! warm encoders' files and stray temp files are removed. The dataset ends at its last complete episode; the report says what was done.
//! Also the per-dataset lock (one untether process per dataset), which first finishes an edit's
//! interrupted swap (`swap::recover_swap`): every process that locks a dataset goes through it. The
//! commit transaction itself lives in `commit`, the notes file in `sidecar`, the swap in `swap`.

use super::commit::{read_journal, remove_new_files, run_renames};
use super::error::DatasetError;
use super::layout::{
    Layout, DATA_DIR, JOURNAL, LOCK, META_DIR, TAKE_DIR, UNDO_JOURNAL, VIDEOS_DIR, WARM_DIR,
};
use std::fs::File;
use std::path::Path;

/// What a repair did, for the operator.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RepairReport {
    pub actions: Vec<String>,
}

impl RepairReport {
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

impl std::fmt::Display for RepairReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "repaired after an unclean exit: {}",
            self.actions.join("; ")
        )
    }
}

/// An exclusive advisory lock on the dataset, held for as long as the value lives (the kernel drops it
/// when the process dies, so kill -9 never leaves a stale lock).
#[derive(Debug)]
pub struct DatasetLock {
    /// None: a dataset read without a lock file to share (`lock_to_read`).
    _file: Option<File>,
    /// What finishing an interrupted edit's swap did before the lock was taken (`swap::recover_swap`).
    pub recovered: Option<String>,
}

/// Finish whatever an interrupted edit left beside `dir` (`swap::recover_swap`), then lock it.
pub fn lock(dir: &Path) -> Result<DatasetLock, DatasetError> {
    let recovered = super::swap::recover_swap(dir)?;
    let mut l = lock_only(dir)?;
    l.recovered = recovered;
    Ok(l)
}

/// For an edit that only reads `dir` (its result goes to `--out`, a split's or merge's sources): finish
/// an interrupted swap beside it (writes only if one is pending), then share the lock when the dataset
/// has a lock file, so no recorder or in-place edit changes it meanwhile (they take it exclusively; one
/// that holds it now is `Locked`). Creates nothing in `dir`: a dataset on a read-only disk, or one the
/// user only reads from, is left as it was. Without a lock file no untether process is writing it.
pub fn lock_to_read(dir: &Path) -> Result<DatasetLock, DatasetError> {
    let recovered = super::swap::recover_swap(dir)?;
    let path = Layout::new(dir).state_dir().join(LOCK);
    let file = match File::open(&path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Ok(DatasetLock {
                _file: None,
                recovered,
            })
        }
        Err(e) => return Err(DatasetError::io("open", &path, e)),
    };
    match file.try_lock_shared() {
        Ok(()) => Ok(DatasetLock {
            _file: Some(file),
            recovered,
        }),
        Err(std::fs::TryLockError::WouldBlock) => Err(DatasetError::Locked {
            dir: dir.to_path_buf(),
            lock: path,
        }),
        Err(std::fs::TryLockError::Error(e)) => Err(DatasetError::io("lock", &path, e)),
    }
}

/// The lock alone, for a folder no crash can have left anything beside (an edit's own staging folder).
pub fn lock_only(dir: &Path) -> Result<DatasetLock, DatasetError> {
    let state = Layout::new(dir).state_dir();
    std::fs::create_dir_all(&state).map_err(|e| DatasetError::io("create folder", &state, e))?;
    let path = state.join(LOCK);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| DatasetError::io("open", &path, e))?;
    // flock(2) underneath: the kernel releases it when the process dies.
    match file.try_lock() {
        Ok(()) => Ok(DatasetLock {
            _file: Some(file),
            recovered: None,
        }),
        Err(std::fs::TryLockError::WouldBlock) => Err(DatasetError::Locked {
            dir: dir.to_path_buf(),
            lock: path,
        }),
        Err(std::fs::TryLockError::Error(e)) => Err(DatasetError::io("lock", &path, e)),
    }
}

/// Bring `dir` back to its last complete episode. Call with the lock held.
pub fn repair(dir: &Path) -> Result<RepairReport, DatasetError> {
    let mut report = RepairReport::default();
    let state = Layout::new(dir).state_dir();
    let journal = state.join(JOURNAL);
    if journal.exists() {
        let staged = read_journal(&journal)?;
        run_renames(&staged)?;
        remove(&journal)?;
        report.actions.push(format!(
            "finished saving the last episode ({} files)",
            staged.len()
        ));
    }
    let undo_journal = state.join(UNDO_JOURNAL);
    if undo_journal.exists() {
        let staged = read_journal(&undo_journal)?;
        run_renames(&staged)?;
        remove_new_files(dir)?;
        remove(&undo_journal)?;
        report
            .actions
            .push("finished discarding the last episode".into());
    }
    let take = state.join(TAKE_DIR);
    if take.exists() {
        let what = std::fs::read_to_string(take.join("take.json")).unwrap_or_default();
        let task = serde_json::from_str::<serde_json::Value>(&what)
            .ok()
            .and_then(|v| v.get("task").and_then(|t| t.as_str()).map(String::from));
        // The encoders' files exist from the take's start; ffmpeg writes them once frames come.
        let had_frames = std::fs::read_dir(&take)
            .map(|d| {
                d.flatten().any(|f| {
                    f.path().extension().is_some_and(|e| e == "mp4")
                        && f.metadata().is_ok_and(|m| m.len() > 0)
                })
            })
            .unwrap_or(false);
        std::fs::remove_dir_all(&take).map_err(|e| DatasetError::io("remove", &take, e))?;
        if had_frames {
            report.actions.push(match task {
                Some(t) => format!("dropped the take that was being recorded (task {t:?})"),
                None => "dropped the take that was being recorded".into(),
            });
        }
    }
    // The next take's encoders, started ahead by a session that did not end in order: never a take.
    let warm = state.join(WARM_DIR);
    if warm.exists() {
        std::fs::remove_dir_all(&warm).map_err(|e| DatasetError::io("remove", &warm, e))?;
    }
    let mut stray = 0;
    for sub in [DATA_DIR, VIDEOS_DIR, META_DIR] {
        stray += remove_tmp_files(&dir.join(sub))?;
    }
    if stray > 0 {
        report
            .actions
            .push(format!("removed {stray} unfinished temporary files"));
    }
    Ok(report)
}

fn remove(path: &Path) -> Result<(), DatasetError> {
    std::fs::remove_file(path).map_err(|e| DatasetError::io("remove", path, e))
}

fn remove_tmp_files(dir: &Path) -> Result<usize, DatasetError> {
    let mut n = 0;
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Ok(0);
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            n += remove_tmp_files(&p)?;
        } else if p.to_string_lossy().ends_with(".tmp")
            || p.to_string_lossy().ends_with(".concat.txt")
        {
            remove(&p)?;
            n += 1;
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The warm encoders' folder is never a take: removed without a word. A take whose encoder
    /// files are still empty (no frame came) is removed without a word too; one with frames is said.
    #[test]
    fn warm_files_and_a_take_without_frames_go_quietly() {
        let tmp = tempfile::tempdir().unwrap();
        let state = tmp.path().join(super::super::layout::STATE_DIR);
        std::fs::create_dir_all(state.join(WARM_DIR)).unwrap();
        std::fs::write(state.join(WARM_DIR).join("cam_high.mp4"), b"").unwrap();
        std::fs::create_dir_all(state.join(TAKE_DIR)).unwrap();
        std::fs::write(state.join(TAKE_DIR).join("take.json"), r#"{"task":"t"}"#).unwrap();
        std::fs::write(state.join(TAKE_DIR).join("cam_high.mp4"), b"").unwrap();
        let report = repair(tmp.path()).unwrap();
        assert!(report.is_empty(), "{report}");
        assert!(!state.join(WARM_DIR).exists() && !state.join(TAKE_DIR).exists());

        std::fs::create_dir_all(state.join(TAKE_DIR)).unwrap();
        std::fs::write(state.join(TAKE_DIR).join("cam_high.mp4"), b"mdat").unwrap();
        let report = repair(tmp.path()).unwrap();
        assert_eq!(
            report.actions,
            ["dropped the take that was being recorded".to_string()]
        );
    }
}
