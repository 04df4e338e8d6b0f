//! The durable commit of a dataset change, in one file: new versions of the touched files are staged as
//! `*.tmp` beside their targets ([`Staged`]), a journal listing the renames is written atomically, then
//! the renames run and the journal goes. The versions a commit replaces are kept (hard links) so the
//! last episode can be undone, itself journaled. `repair` rolls an interrupted commit or undo forward
//! with [`read_journal`] and [`run_renames`]. Knows files only: no parquet, no lerobot format.

use super::error::DatasetError;
use super::layout::{Layout, JOURNAL, UNDO_DIR, UNDO_JOURNAL};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Write `bytes` to `path` atomically (temp file + fsync + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    let tmp = tmp_path(path);
    write_synced(&tmp, bytes)?;
    std::fs::rename(&tmp, path).map_err(|e| DatasetError::io("rename into place", path, e))
}

/// `bytes` into `path` (its folder created), not synced: for a build that is synced as a whole.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::io("create folder", dir, e))?;
    }
    std::fs::write(path, bytes).map_err(|e| DatasetError::io("write", path, e))
}

pub fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| DatasetError::io("create folder", dir, e))?;
    }
    let mut f = File::create(path).map_err(|e| DatasetError::io("create", path, e))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .map_err(|e| DatasetError::io("write", path, e))
}

/// `x.parquet` → `x.parquet.tmp`: the loader's `*.parquet` / path lookups never see it.
pub fn tmp_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_os_string();
    s.push(".tmp");
    PathBuf::from(s)
}

pub fn sync_path(path: &Path) -> Result<(), DatasetError> {
    File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| DatasetError::io("sync", path, e))
}

/// Every file and folder under `dir` (and `dir`) on disk: before a rebuilt dataset replaces its
/// original, so that a power cut after the swap cannot leave names without their data.
pub fn sync_tree(dir: &Path) -> Result<(), DatasetError> {
    let rd = std::fs::read_dir(dir).map_err(|e| DatasetError::io("read folder", dir, e))?;
    for e in rd {
        let e = e.map_err(|e| DatasetError::io("read folder", dir, e))?;
        let p = e.path();
        let ft = e.file_type().map_err(|e| DatasetError::io("read", &p, e))?;
        if ft.is_dir() {
            sync_tree(&p)?;
        } else if ft.is_file() {
            sync_path(&p)?;
        }
    }
    sync_path(dir)
}

/// A staged file: written at `tmp`, renamed to `target` on commit.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Staged {
    pub tmp: PathBuf,
    pub target: PathBuf,
}

/// Durable commit of `staged` in `root`: keep the replaced versions for undo, journal the renames,
/// run them, drop the journal.
pub fn commit_staged(root: &Path, staged: &[Staged]) -> Result<(), DatasetError> {
    let journal = Layout::new(root).state(JOURNAL);
    let text = serde_json::to_string(staged).map_err(|source| DatasetError::Json {
        path: journal.clone(),
        source,
    })?;
    prepare_undo(root, staged)?;
    write_atomic(&journal, text.as_bytes())?;
    run_renames(staged)?;
    std::fs::remove_file(&journal).map_err(|e| DatasetError::io("remove", &journal, e))?;
    Ok(())
}

/// Rename every staged file whose temp version still exists (idempotent: safe to redo after a crash).
pub fn run_renames(staged: &[Staged]) -> Result<(), DatasetError> {
    for s in staged {
        if s.tmp.exists() {
            std::fs::rename(&s.tmp, &s.target)
                .map_err(|e| DatasetError::io("rename into place", &s.target, e))?;
        }
    }
    Ok(())
}

pub fn move_or_copy(from: &Path, to: &Path) -> Result<(), DatasetError> {
    if std::fs::rename(from, to).is_ok() {
        return Ok(());
    }
    std::fs::copy(from, to).map_err(|e| DatasetError::io("copy", to, e))?;
    Ok(())
}

/// The staged renames of a journal (a commit's or an undo's).
pub fn read_journal(path: &Path) -> Result<Vec<Staged>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io("read", path, e))?;
    serde_json::from_str(&text).map_err(|source| DatasetError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// Files an undone commit had created (listed in `undo/new.json`).
pub fn remove_new_files(dir: &Path) -> Result<(), DatasetError> {
    let list = Layout::new(dir).state(UNDO_DIR).join("new.json");
    if let Ok(text) = std::fs::read_to_string(&list) {
        let files: Vec<PathBuf> =
            serde_json::from_str(&text).map_err(|source| DatasetError::Json {
                path: list.clone(),
                source,
            })?;
        for f in files {
            if f.exists() {
                std::fs::remove_file(&f).map_err(|e| DatasetError::io("remove", &f, e))?;
            }
        }
    }
    Ok(())
}

/// Keep the versions a commit is about to replace (hard links, free) so the last episode can be
/// discarded in place: `undo/restore.json` lists what to put back, `undo/new.json` what to remove.
fn prepare_undo(root: &Path, staged: &[Staged]) -> Result<(), DatasetError> {
    let undo = Layout::new(root).state(UNDO_DIR);
    if undo.exists() {
        std::fs::remove_dir_all(&undo).map_err(|e| DatasetError::io("remove", &undo, e))?;
    }
    std::fs::create_dir_all(&undo).map_err(|e| DatasetError::io("create folder", &undo, e))?;
    let mut restore = Vec::new();
    let mut new = Vec::new();
    for (i, s) in staged.iter().enumerate() {
        if s.target.exists() {
            let keep = undo.join(format!("{i}"));
            if std::fs::hard_link(&s.target, &keep).is_err() {
                std::fs::copy(&s.target, &keep).map_err(|e| DatasetError::io("copy", &keep, e))?;
            }
            restore.push(Staged {
                tmp: keep,
                target: s.target.clone(),
            });
        } else {
            new.push(s.target.clone());
        }
    }
    let restore_json = serde_json::to_string(&restore).unwrap_or_else(|_| "[]".into());
    let new_json = serde_json::to_string(&new).unwrap_or_else(|_| "[]".into());
    write_atomic(&undo.join("restore.json"), restore_json.as_bytes())?;
    write_atomic(&undo.join("new.json"), new_json.as_bytes())?;
    Ok(())
}

/// Whether the last commit can be undone (its previous versions are still kept).
pub fn can_undo(root: &Path) -> bool {
    Layout::new(root)
        .state(UNDO_DIR)
        .join("restore.json")
        .exists()
}

/// Put back the files the last commit replaced and remove the ones it created (journaled: an
/// interrupted undo is finished by `repair`).
pub fn undo_last_commit(root: &Path) -> Result<(), DatasetError> {
    let undo = Layout::new(root).state(UNDO_DIR);
    let list = undo.join("restore.json");
    let text = std::fs::read_to_string(&list).map_err(|e| DatasetError::io("read", &list, e))?;
    let restore: Vec<Staged> =
        serde_json::from_str(&text).map_err(|source| DatasetError::Json {
            path: list.clone(),
            source,
        })?;
    let journal = Layout::new(root).state(UNDO_JOURNAL);
    write_atomic(&journal, text.as_bytes())?;
    run_renames(&restore)?;
    remove_new_files(root)?;
    std::fs::remove_file(&journal).map_err(|e| DatasetError::io("remove", &journal, e))?;
    std::fs::remove_dir_all(&undo).map_err(|e| DatasetError::io("remove", &undo, e))?;
    Ok(())
}

/// Forget the undo information (a new take started: the last episode is final).
pub fn drop_undo(root: &Path) {
    let _ = std::fs::remove_dir_all(Layout::new(root).state(UNDO_DIR));
}
