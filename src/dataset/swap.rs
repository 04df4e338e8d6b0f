//! The in-place replacement of an edited dataset, journaled, and its recovery on the next open.
//! An edit builds its new dataset beside the original (`.DIR.untether-edit-new`); the swap renames the
//! original aside (`.DIR.untether-edit-old`), renames the new one to `DIR` and removes the old copy. A
//! journal beside them (`.DIR.untether-swap.json`), written and synced with its folder before the
//! first rename, says a swap was under way, so whoever opens `DIR` next — check, info, review, the
//! recorder, any edit, through [`recover_swap`] — can tell which state a crash left and finish it.
//! Recovery never deletes the only complete copy: a state it cannot tell apart is left as it is and
//! named. Also: every dataset path made canonical before an edit ([`canonical_dir`], so staging
//! folders always sit in the real parent, never inside the dataset) and the test-only fault hook
//! (`UNTETHER_FAULT`, see [`fault`]). Knows folders, the lock file and "a dataset has
//! meta/info.json"; nothing of the file format.

use super::commit::{sync_path, tmp_path, write_atomic};
use super::error::DatasetError;
use super::layout::{INFO, LOCK, STATE_DIR};
use std::fs::File;
use std::path::{Component, Path, PathBuf};
use std::time::{Duration, Instant};

/// The staging folder an edit builds its new dataset in.
pub const NEW_TAG: &str = "untether-edit-new";
/// Where the original waits while the new dataset is renamed in.
pub const OLD_TAG: &str = "untether-edit-old";
/// The swap's journal.
pub const JOURNAL_TAG: &str = "untether-swap.json";
/// `dataset repair`'s readable twin of a dataset another writer never finalized.
pub const SALVAGE_TAG: &str = "untether-salvage";

/// How long an opener waits for another untether process that is in the middle of a swap in the
/// same folder (a swap is two renames; seconds mean that process is stuck).
const PARENT_WAIT: Duration = Duration::from_secs(30);

/// `.NAME.TAG` beside `dir` (in its parent). `dir` should be canonical ([`canonical_dir`]).
pub fn sibling(dir: &Path, tag: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dataset".into());
    dir.with_file_name(format!(".{name}.{tag}"))
}

/// `path` as an absolute path with `.`, `..`, symlinks and a trailing slash resolved: the existing
/// part through the file system, the rest (an `--out` that does not exist yet, maybe with parents that
/// do not either) appended. Refuses `/`, which has no parent to build beside.
pub fn canonical_dir(path: &Path) -> Result<PathBuf, DatasetError> {
    let out = resolve(path)?;
    if out.parent().is_none() {
        return Err(DatasetError::invalid(
            path,
            "is the root folder /, which cannot be a dataset folder (an edit builds its new copy beside the dataset, in its parent)",
            "keep the dataset in a folder of its own, e.g. /data/my_dataset",
        ));
    }
    Ok(out)
}

/// `canonical_dir` without the refusal of `/`.
fn resolve(path: &Path) -> Result<PathBuf, DatasetError> {
    if path.as_os_str().is_empty() {
        return Err(DatasetError::invalid(
            path,
            "an empty path is not a dataset folder",
            "pass the dataset folder",
        ));
    }
    let abs = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .map_err(|e| DatasetError::io("find the working folder for", path, e))?
            .join(path)
    };
    let mut out = PathBuf::from("/");
    // Once a component does not exist, nothing below it can be a symlink: the rest is lexical.
    let mut exists = true;
    for c in abs.components() {
        match c {
            Component::RootDir | Component::Prefix(_) | Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            Component::Normal(name) => {
                out.push(name);
                if exists {
                    if out.symlink_metadata().is_ok() {
                        out = std::fs::canonicalize(&out)
                            .map_err(|e| DatasetError::io("resolve", &out, e))?;
                    } else {
                        exists = false;
                    }
                }
            }
        }
    }
    Ok(out)
}

/// The swap's journal, as written beside the dataset. Only its presence decides what recovery does;
/// the fields say what was happening to whoever finds the file.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct SwapJournal {
    about: String,
    target: PathBuf,
    old: PathBuf,
    new: PathBuf,
    /// `moving-aside`: `target` is being renamed to `old` and `new` to `target`; `removing-old`: the
    /// new dataset is at `target` and `old` is being removed.
    step: String,
    /// The new dataset passed `untether dataset check` before the swap started.
    verified: bool,
    pid: u32,
}

fn write_journal(
    journal: &Path,
    target: &Path,
    build: &Path,
    old: &Path,
    step: &str,
    verified: bool,
) -> Result<(), DatasetError> {
    let j = SwapJournal {
        about: "untether is replacing `target` by an edited copy; if you find this file, the next \
                untether command that opens `target` finishes or undoes the replacement"
            .into(),
        target: target.to_path_buf(),
        old: old.to_path_buf(),
        new: build.to_path_buf(),
        step: step.into(),
        verified,
        pid: std::process::id(),
    };
    let text = serde_json::to_vec_pretty(&j).map_err(|source| DatasetError::Json {
        path: journal.to_path_buf(),
        source,
    })?;
    write_atomic(journal, &text)?;
    sync_parent(journal)
}

fn sync_parent(path: &Path) -> Result<(), DatasetError> {
    match path.parent() {
        Some(p) => sync_path(p),
        None => Ok(()),
    }
}

/// An exclusive lock on a folder that holds datasets: one swap or recovery at a time there.
struct ParentLock {
    _file: File,
}

fn lock_parent(parent: &Path) -> Result<ParentLock, DatasetError> {
    let file = File::open(parent).map_err(|e| DatasetError::io("open folder", parent, e))?;
    let t0 = Instant::now();
    loop {
        match file.try_lock() {
            Ok(()) => return Ok(ParentLock { _file: file }),
            Err(std::fs::TryLockError::WouldBlock) if t0.elapsed() < PARENT_WAIT => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(DatasetError::invalid(
                    parent,
                    format!(
                    "another untether process has been replacing a dataset in this folder for {} s",
                    PARENT_WAIT.as_secs()
                ),
                    "wait for it to finish (or end it), then run again",
                ))
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(DatasetError::io("lock folder", parent, e))
            }
        }
    }
}

/// A live untether process holds this dataset folder's lock (an edit building, a recorder, a swap).
fn in_use(dir: &Path) -> bool {
    let Ok(f) = File::open(dir.join(STATE_DIR).join(LOCK)) else {
        return false;
    };
    matches!(f.try_lock(), Err(std::fs::TryLockError::WouldBlock))
}

fn present(p: &Path) -> bool {
    p.symlink_metadata().is_ok()
}

fn is_dataset(p: &Path) -> bool {
    p.join(INFO).is_file()
}

/// An empty folder, or one holding only untether's own state (a lock an opener created).
fn holds_nothing(p: &Path) -> bool {
    std::fs::read_dir(p)
        .map(|d| d.flatten().all(|e| e.file_name() == STATE_DIR))
        .unwrap_or(false)
}

/// Test hook: with `UNTETHER_FAULT=<point>` in the environment the process kills itself (SIGKILL, as
/// `kill -9` or a power cut: no cleanup runs) at that point of an in-place swap. The points are
/// `swap-before-first-rename` (journal written), `swap-after-first-rename` (the original moved aside,
/// the new one not yet in) and `swap-after-second-rename` (the new one in, the old copy not yet
/// removed). Only the crash-recovery tests set it (`tests/suite/swap.rs`).
pub(crate) fn fault(point: &str) {
    if std::env::var_os("UNTETHER_FAULT").is_some_and(|v| v == point) {
        // SAFETY: raise(2) with a valid signal number has no memory-safety preconditions.
        unsafe {
            libc::raise(libc::SIGKILL);
        }
    }
}

/// Test hook: with `UNTETHER_FAULT=<point>` the edit waits at that point (up to 60 s) until
/// `stopped()` (a signal asked it to stop), so that a test can signal it at a known moment. The one
/// point is `edit-pause-after-cuts` (the staging folder holds the cut videos, no frame written yet).
/// Unset in normal use.
pub(crate) fn pause_for_signal(point: &str, stopped: &dyn Fn() -> bool) {
    if std::env::var_os("UNTETHER_FAULT").is_none_or(|v| v != point) {
        return;
    }
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(60) && !stopped() {
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Replace `target` by the complete, synced dataset in `build` (both in the same folder): the journal,
/// then `target` → `.target.untether-edit-old`, `build` → `target`, the old copy removed, the journal
/// removed. Call with both datasets' locks held. `verified`: the build passed check (recorded in the
/// journal). A failure before the second rename puts the original back.
pub fn swap_into_place(build: &Path, target: &Path, verified: bool) -> Result<(), DatasetError> {
    let parent = target.parent().ok_or_else(|| {
        DatasetError::invalid(target, "has no parent folder", "pass the dataset folder")
    })?;
    let old = sibling(target, OLD_TAG);
    let journal = sibling(target, JOURNAL_TAG);
    let _guard = lock_parent(parent)?;
    if present(&old) || present(&journal) {
        // An earlier swap's leftovers that recovery could not settle: never removed blindly.
        return Err(DatasetError::invalid(
            &old,
            format!(
                "is left over from an earlier edit of {} (with or without its journal {}) and untether cannot tell whether it holds the only copy of something",
                target.display(),
                journal.display()
            ),
            "check it (`untether dataset check`), keep what you need and remove it, then run the edit again; nothing was changed",
        ));
    }
    write_journal(&journal, target, build, &old, "moving-aside", verified)?;
    fault("swap-before-first-rename");
    if let Err(e) = std::fs::rename(target, &old) {
        let _ = std::fs::remove_file(&journal);
        return Err(DatasetError::io("move aside", target, e));
    }
    // Syncs after a rename make the order durable; a failure there changes no name, so it is not fatal.
    let _ = sync_path(parent);
    fault("swap-after-first-rename");
    if let Err(e) = std::fs::rename(build, target) {
        // Put the original back: nothing is lost.
        if let Err(back) = std::fs::rename(&old, target) {
            return Err(DatasetError::invalid(
                &old,
                format!(
                    "holds the original of {}: the edited copy could not be moved in ({e}) nor the original back ({back})",
                    target.display()
                ),
                format!(
                    "the next untether command that opens {} puts it back, or run `mv {} {}`",
                    target.display(),
                    old.display(),
                    target.display()
                ),
            ));
        }
        let _ = sync_path(parent);
        let _ = std::fs::remove_file(&journal);
        return Err(DatasetError::io("move into place", target, e));
    }
    let _ = sync_path(parent);
    // Informational (presence decides recovery): the step after the second rename.
    let _ = write_journal(&journal, target, build, &old, "removing-old", verified);
    fault("swap-after-second-rename");
    std::fs::remove_dir_all(&old).map_err(|e| {
        DatasetError::invalid(
            &old,
            format!(
                "cannot remove the original's old copy ({e}); the edited dataset is in place at {}",
                target.display()
            ),
            "remove the old copy yourself (or the next untether command that opens the dataset does)",
        )
    })?;
    std::fs::remove_file(&journal).map_err(|e| DatasetError::io("remove", &journal, e))?;
    let _ = sync_path(parent);
    Ok(())
}

fn remove_tree(p: &Path, target: &Path) -> Result<(), DatasetError> {
    let r = if p.is_dir() && !p.symlink_metadata().is_ok_and(|m| m.is_symlink()) {
        std::fs::remove_dir_all(p)
    } else {
        std::fs::remove_file(p)
    };
    r.map_err(|e| {
        DatasetError::invalid(
            p,
            format!(
                "cannot remove it ({e}) while finishing an interrupted edit of {}",
                target.display()
            ),
            "give untether write permission in that folder (or remove it yourself) and run again",
        )
    })
}

fn rename_into(from: &Path, target: &Path) -> Result<(), DatasetError> {
    std::fs::rename(from, target).map_err(|e| {
        DatasetError::invalid(
            from,
            format!(
                "cannot be moved back to {} ({e}) while finishing an interrupted edit",
                target.display()
            ),
            format!(
                "give untether write permission in {} and run again, or run `mv {} {}` yourself",
                target
                    .parent()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default(),
                from.display(),
                target.display()
            ),
        )
    })?;
    let _ = sync_parent(target);
    Ok(())
}

/// Finish (or undo) whatever an interrupted edit left beside `dir`, before anything reads or writes
/// it. Returns what it did or found, in one sentence for the operator; `None` when there was nothing
/// (the common case, which reads three names and writes nothing). Leaves everything alone while a live
/// untether process holds one of the folders. The states, by what is on disk (DIR the dataset, OLD
/// `.DIR.untether-edit-old`, NEW `.DIR.untether-edit-new`, J the journal):
/// - DIR whole, no OLD: the swap never started (or finished): NEW (a partial or unused build) and J go.
/// - DIR whole, OLD, no NEW, J: the new dataset is in place; OLD (the original) is removed.
/// - no DIR, OLD whole: the original was moved aside and the edit not yet moved in: OLD goes back to
///   DIR and NEW goes. The edit is undone rather than finished (it never reported success, and the
///   original is the copy known to be whole); the operator runs it again.
/// - no DIR, no OLD, NEW whole, J: J says NEW was complete and synced: it becomes DIR.
/// - anything else (OLD beside DIR without J, all three, NEW alone without J): nothing is changed and
///   the message says what to look at; an in-place edit of DIR refuses until it is settled.
pub fn recover_swap(dir: &Path) -> Result<Option<String>, DatasetError> {
    let target = resolve(dir)?;
    if target.parent().is_none() {
        // Nothing can be beside `/` (the edits refuse it themselves).
        return Ok(None);
    }
    let new = sibling(&target, NEW_TAG);
    let old = sibling(&target, OLD_TAG);
    let journal = sibling(&target, JOURNAL_TAG);
    let journal_tmp = tmp_path(&journal);
    let salvage = sibling(&target, SALVAGE_TAG);
    if ![&new, &old, &journal, &journal_tmp, &salvage]
        .iter()
        .any(|p| present(p))
    {
        return Ok(None);
    }
    let Some(parent) = target.parent() else {
        return Ok(None);
    };
    let _guard = lock_parent(parent)?;
    if [&target, &old, &new].iter().any(|p| in_use(p)) {
        // A live edit or recorder: these are its folders, not a crash's.
        return Ok(None);
    }
    let d = |p: &Path| p.display().to_string();
    let mut did: Vec<String> = Vec::new();
    if present(&journal_tmp) {
        // A journal that was never renamed into place: its swap never started.
        remove_tree(&journal_tmp, &target)?;
    }
    if present(&salvage) {
        remove_tree(&salvage, &target)?;
        did.push(format!(
            "removed {}, the readable twin an interrupted `dataset repair` left",
            d(&salvage)
        ));
    }
    let journaled = present(&journal);
    let (t, o, n) = (is_dataset(&target), present(&old), present(&new));
    let edit_of = format!("finished an interrupted edit of {}", d(&target));
    match (t, o, n) {
        (true, false, _) => {
            if n {
                remove_tree(&new, &target)?;
                did.push(format!(
                    "removed {}, the unfinished copy of an edit that was interrupted before it replaced {} (the dataset is as it was)",
                    d(&new),
                    d(&target)
                ));
            }
            if journaled {
                remove_tree(&journal, &target)?;
                if !n {
                    did.push(format!(
                        "removed {}, the journal of an edit that had finished",
                        d(&journal)
                    ));
                }
            }
        }
        (true, true, false) if journaled => {
            remove_tree(&old, &target)?;
            remove_tree(&journal, &target)?;
            did.push(format!(
                "{edit_of}: the edited dataset was already in place; removed the original's old copy {}",
                d(&old)
            ));
        }
        (false, true, _) if is_dataset(&old) => {
            clear_target(&target, &old)?;
            rename_into(&old, &target)?;
            let mut m = format!(
                "{edit_of}: restored the original from {} (the edit was not applied: run it again)",
                d(&old)
            );
            if n {
                remove_tree(&new, &target)?;
                m.push_str(&format!("; removed its unfinished copy {}", d(&new)));
            }
            if journaled {
                remove_tree(&journal, &target)?;
            }
            did.push(m);
        }
        (false, false, true) if journaled && is_dataset(&new) => {
            clear_target(&target, &new)?;
            rename_into(&new, &target)?;
            remove_tree(&journal, &target)?;
            did.push(format!(
                "{edit_of}: moved the edited copy {} into place (the journal says it was complete; the original's old copy was already gone)",
                d(&new)
            ));
        }
        (false, false, false) => {
            if journaled {
                remove_tree(&journal, &target)?;
                did.push(format!(
                    "removed {}, the journal of an edit of {} whose folders are all gone",
                    d(&journal),
                    d(&target)
                ));
            }
        }
        _ => {
            let mut held = Vec::new();
            for p in [&target, &old, &new] {
                if present(p) {
                    held.push(format!(
                        "{}{}",
                        d(p),
                        if is_dataset(p) {
                            ""
                        } else {
                            " (no meta/info.json)"
                        }
                    ));
                }
            }
            did.push(format!(
                "an interrupted edit of {} left {} {}; untether cannot tell which copy is the one to keep, so it changed nothing: check each with `untether dataset check`, keep the one you want at {} and remove the others (an in-place edit of it refuses until then)",
                d(&target),
                held.join(" and "),
                if journaled {
                    format!("with its journal {}", d(&journal))
                } else {
                    "and no journal".into()
                },
                d(&target)
            ));
        }
    }
    Ok((!did.is_empty()).then(|| did.join("; ")))
}

/// Make room at `target` for `from` to be renamed there: nothing there, or an empty folder (an opener
/// created it, with at most a lock) that goes; anything else is refused, naming both.
fn clear_target(target: &Path, from: &Path) -> Result<(), DatasetError> {
    if !present(target) {
        return Ok(());
    }
    if target.is_dir() && holds_nothing(target) {
        return remove_tree(target, target);
    }
    Err(DatasetError::invalid(
        target,
        format!(
            "holds files but no meta/info.json, and the dataset that belongs here is in {}",
            from.display()
        ),
        format!(
            "move {}'s files elsewhere, then run again to put {} back",
            target.display(),
            from.display()
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_dir_resolves_dots_symlinks_and_missing_tails() {
        let tmp = tempfile::tempdir().unwrap();
        let root = std::fs::canonicalize(tmp.path()).unwrap();
        let ds = root.join("ds");
        std::fs::create_dir_all(ds.join("meta")).unwrap();
        std::os::unix::fs::symlink(&ds, root.join("link")).unwrap();
        assert_eq!(canonical_dir(&ds.join(".")).unwrap(), ds);
        assert_eq!(canonical_dir(&ds.join("meta/..")).unwrap(), ds);
        assert_eq!(canonical_dir(&root.join("link/")).unwrap(), ds);
        assert_eq!(
            canonical_dir(&root.join("new/sub/../out")).unwrap(),
            root.join("new/out")
        );
        assert_eq!(
            canonical_dir(&root.join("link/../x")).unwrap(),
            root.join("x")
        );
        let e = canonical_dir(Path::new("/")).unwrap_err().to_string();
        assert!(e.contains("root folder"), "{e}");
        assert!(canonical_dir(Path::new("/..")).is_err());
    }

    /// A stand-in dataset: `meta/info.json` holding `tag`.
    fn ds(p: &Path, tag: &str) {
        std::fs::create_dir_all(p.join("meta")).unwrap();
        std::fs::write(p.join(INFO), tag).unwrap();
    }

    fn tag(p: &Path) -> String {
        std::fs::read_to_string(p.join(INFO)).unwrap()
    }

    struct Scene {
        _tmp: tempfile::TempDir,
        t: PathBuf,
        o: PathBuf,
        n: PathBuf,
        j: PathBuf,
    }

    fn scene() -> Scene {
        let tmp = tempfile::tempdir().unwrap();
        let t = std::fs::canonicalize(tmp.path()).unwrap().join("ds");
        Scene {
            o: sibling(&t, OLD_TAG),
            n: sibling(&t, NEW_TAG),
            j: sibling(&t, JOURNAL_TAG),
            t,
            _tmp: tmp,
        }
    }

    fn journal(s: &Scene) {
        write_journal(&s.j, &s.t, &s.n, &s.o, "moving-aside", true).unwrap();
    }

    fn left(s: &Scene) -> Vec<bool> {
        [&s.o, &s.n, &s.j].iter().map(|p| present(p)).collect()
    }

    #[test]
    fn nothing_beside_the_dataset_reads_three_names_and_changes_nothing() {
        let s = scene();
        ds(&s.t, "orig");
        assert_eq!(recover_swap(&s.t).unwrap(), None);
        assert_eq!(recover_swap(&s.t.join("missing")).unwrap(), None);
    }

    #[test]
    fn a_build_beside_an_intact_dataset_is_removed_with_or_without_journal() {
        for with_journal in [false, true] {
            let s = scene();
            ds(&s.t, "orig");
            ds(&s.n, "half");
            if with_journal {
                journal(&s);
            }
            let m = recover_swap(&s.t).unwrap().unwrap();
            assert!(
                m.contains("unfinished copy") && m.contains("as it was"),
                "{m}"
            );
            assert_eq!(tag(&s.t), "orig");
            assert_eq!(left(&s), [false, false, false]);
        }
    }

    #[test]
    fn between_the_renames_the_original_is_put_back_with_or_without_journal() {
        for (with_journal, with_new, empty_target) in [
            (true, true, false),
            (false, true, false),
            (true, false, false),
            (true, true, true),
        ] {
            let s = scene();
            ds(&s.o, "orig");
            if with_new {
                ds(&s.n, "edited");
            }
            if with_journal {
                journal(&s);
            }
            if empty_target {
                // An opener of an older untether created the folder and its lock.
                std::fs::create_dir_all(s.t.join(STATE_DIR)).unwrap();
                std::fs::write(s.t.join(STATE_DIR).join(LOCK), "").unwrap();
            }
            let m = recover_swap(&s.t).unwrap().unwrap();
            assert!(
                m.contains("finished an interrupted edit") && m.contains("restored the original"),
                "{m}"
            );
            assert_eq!(tag(&s.t), "orig");
            assert_eq!(left(&s), [false, false, false]);
        }
    }

    #[test]
    fn after_the_second_rename_the_old_copy_goes_only_with_a_journal() {
        let s = scene();
        ds(&s.t, "edited");
        ds(&s.o, "orig");
        journal(&s);
        let m = recover_swap(&s.t).unwrap().unwrap();
        assert!(m.contains("already in place"), "{m}");
        assert_eq!(tag(&s.t), "edited");
        assert_eq!(left(&s), [false, false, false]);

        // No journal: which copy is current is unknown; both are kept and the swap refuses.
        let s = scene();
        ds(&s.t, "a");
        ds(&s.o, "b");
        let m = recover_swap(&s.t).unwrap().unwrap();
        assert!(
            m.contains("changed nothing") && m.contains("no journal"),
            "{m}"
        );
        assert_eq!((tag(&s.t), tag(&s.o)), ("a".into(), "b".into()));
        ds(&s.n, "c");
        let e = swap_into_place(&s.n, &s.t, true).unwrap_err().to_string();
        assert!(e.contains("left over from an earlier edit"), "{e}");
        assert_eq!(
            (tag(&s.t), tag(&s.o), tag(&s.n)),
            ("a".into(), "b".into(), "c".into())
        );
    }

    #[test]
    fn a_journaled_complete_build_alone_is_moved_in_and_an_unjournaled_one_is_left() {
        let s = scene();
        ds(&s.n, "edited");
        journal(&s);
        let m = recover_swap(&s.t).unwrap().unwrap();
        assert!(m.contains("moved the edited copy"), "{m}");
        assert_eq!(tag(&s.t), "edited");
        assert_eq!(left(&s), [false, false, false]);

        let s = scene();
        ds(&s.n, "half");
        let m = recover_swap(&s.t).unwrap().unwrap();
        assert!(m.contains("changed nothing"), "{m}");
        assert_eq!(tag(&s.n), "half");
        assert!(!present(&s.t));
    }

    #[test]
    fn a_target_holding_other_files_is_never_overwritten() {
        let s = scene();
        ds(&s.o, "orig");
        journal(&s);
        std::fs::create_dir_all(&s.t).unwrap();
        std::fs::write(s.t.join("notes.txt"), "mine").unwrap();
        let e = recover_swap(&s.t).unwrap_err().to_string();
        assert!(e.contains("notes") || e.contains("holds files"), "{e}");
        assert_eq!(tag(&s.o), "orig");
        assert!(s.t.join("notes.txt").exists());
    }

    #[test]
    fn a_live_edit_is_left_alone() {
        let s = scene();
        ds(&s.t, "orig");
        ds(&s.n, "building");
        // Another edit's lock (`repair::lock_only` takes this flock; named here directly so the
        // tests add no import back up to `repair`).
        let lock = s.t.join(STATE_DIR).join(LOCK);
        std::fs::create_dir_all(lock.parent().unwrap()).unwrap();
        let live = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock)
            .unwrap();
        live.try_lock().unwrap();
        assert_eq!(recover_swap(&s.t).unwrap(), None);
        assert_eq!(tag(&s.n), "building");
    }

    #[test]
    fn the_swap_leaves_the_new_dataset_and_nothing_beside_it() {
        let s = scene();
        ds(&s.t, "orig");
        ds(&s.n, "edited");
        swap_into_place(&s.n, &s.t, true).unwrap();
        assert_eq!(tag(&s.t), "edited");
        assert_eq!(left(&s), [false, false, false]);
    }

    #[test]
    fn recovery_it_cannot_do_names_the_folder_and_what_to_do() {
        use std::os::unix::fs::PermissionsExt;
        let s = scene();
        ds(&s.o, "orig");
        journal(&s);
        let parent = s.t.parent().unwrap().to_path_buf();
        std::fs::set_permissions(&parent, std::fs::Permissions::from_mode(0o555)).unwrap();
        // Root ignores the permission (then there is nothing to see here).
        let root = std::fs::File::create(parent.join("probe")).is_ok();
        let r = recover_swap(&s.t);
        std::fs::set_permissions(&parent, std::fs::Permissions::from_mode(0o755)).unwrap();
        if root {
            return;
        }
        let e = r.unwrap_err().to_string();
        assert!(
            e.contains(&s.o.display().to_string()) && e.contains("permission"),
            "{e}"
        );
        assert_eq!(tag(&s.o), "orig");
    }

    #[test]
    fn siblings_sit_in_the_parent() {
        assert_eq!(
            sibling(Path::new("/a/ds"), NEW_TAG),
            PathBuf::from("/a/.ds.untether-edit-new")
        );
    }
}
