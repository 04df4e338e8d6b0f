//! Crash-safe in-place edits through the real binary: the crash states an in-place edit can leave
//! (made by hand, as the reliability report's D6 reproduction, and by the `UNTETHER_FAULT` hook at
//! the exact moment between the renames), finished by every opener (check, info, review, the
//! recorder, the next edit) without ever losing the original; edits named by `.`, `..`, a symlink or
//! a trailing slash; and an edit stopped by a signal. The real lerobot loads every result.

use crate::support::{copy_dir, golden, untether_cmd, validate_with_lerobot as validate};
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::Duration;
use untether::dataset::edit::{self, EditOptions};
use untether::dataset::load::read_episodes;
use untether::dataset::meta::Info;
use untether::dataset::STATE_DIR;

const CHECKED: EditOptions = EditOptions {
    verify: true,
    cancel: None,
};

/// Every file under `dir` with its bytes, untether's own state (`.untether/`: the lock) left out.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(dir).unwrap().to_path_buf();
            if rel.starts_with(STATE_DIR) {
                continue;
            }
            if p.is_dir() {
                stack.push(p);
            } else {
                v.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    v.sort();
    v
}

fn old_of(ds: &Path) -> PathBuf {
    ds.with_file_name(format!(
        ".{}.untether-edit-old",
        ds.file_name().unwrap().to_string_lossy()
    ))
}
fn new_of(ds: &Path) -> PathBuf {
    ds.with_file_name(format!(
        ".{}.untether-edit-new",
        ds.file_name().unwrap().to_string_lossy()
    ))
}
fn journal_of(ds: &Path) -> PathBuf {
    ds.with_file_name(format!(
        ".{}.untether-swap.json",
        ds.file_name().unwrap().to_string_lossy()
    ))
}

/// Names in `dir` (recursively) that an edit's staging would have: `.X.untether-…`.
fn leftovers(dir: &Path) -> Vec<PathBuf> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().contains(".untether-") {
                v.push(p.clone());
            }
            if p.is_dir() && !p.is_symlink() {
                stack.push(p);
            }
        }
    }
    v
}

fn episodes(dir: &Path) -> u64 {
    Info::load(dir).unwrap().total_episodes
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr)
}

fn run(args: &[&str], cwd: &Path) -> Output {
    untether_cmd()
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .output()
        .expect("run untether")
}

/// A writable golden dataset at `root/ds` and, beside it, the result of deleting its episode 1.
fn golden_and_edited(root: &Path) -> (PathBuf, PathBuf) {
    let ds = root.join("ds");
    copy_dir(&golden("golden"), &ds);
    let edited = root.join("edited");
    edit::delete_episodes(&ds, &[1], Some(&edited), CHECKED, &mut |_| {}).unwrap();
    (ds, edited)
}

/// The journal a swap writes before its first rename (recovery goes by what is on disk; the journal
/// says a swap was under way).
fn write_journal(ds: &Path) {
    let j = serde_json::json!({
        "about": "written by the test",
        "target": ds, "old": old_of(ds), "new": new_of(ds),
        "step": "moving-aside", "verified": true, "pid": 1,
    });
    std::fs::write(journal_of(ds), serde_json::to_vec(&j).unwrap()).unwrap();
}

/// The state a crash between the two renames leaves: the original moved aside, the edited copy not
/// yet in (with or without the swap's journal: an older untether wrote none).
fn between_the_renames(root: &Path, with_journal: bool) -> (PathBuf, Vec<(PathBuf, Vec<u8>)>) {
    let (ds, edited) = golden_and_edited(root);
    let before = snapshot(&ds);
    std::fs::rename(&ds, old_of(&ds)).unwrap();
    std::fs::rename(&edited, new_of(&ds)).unwrap();
    if with_journal {
        write_journal(&ds);
    }
    (ds, before)
}

fn headless_script(root: &Path) -> PathBuf {
    crate::support::Script::new()
        .raw("{\"t\":0.0,\"action\":\"toggle_recording\"}")
        .axis(0.2, "left_y", 1.0)
        .raw("{\"t\":0.6,\"action\":\"toggle_recording\"}")
        .end(0.8)
        .write(&root.join("s.jsonl"))
}

/// D6: every opener finds the original moved aside and the edit not yet in place, puts the original
/// back (the edit is undone, never half-applied), says so, and works on it; with and without a
/// journal. The next delete then runs on the original rather than removing it.
#[test]
fn every_opener_puts_back_an_original_a_crash_left_beside_the_dataset() {
    let openers: [(&str, &[&str]); 5] = [
        ("check", &["dataset", "check", "ds"]),
        ("info", &["dataset", "info", "ds"]),
        // No terminal here: review stops after opening, and it opens (recovers) first.
        ("review", &["review", "ds"]),
        ("delete", &["dataset", "delete", "ds", "--episodes", "0"]),
        (
            "trim",
            &["dataset", "trim", "ds", "--episode", "0", "--start", "0.02"],
        ),
    ];
    for (name, args) in openers {
        for with_journal in [true, false] {
            let tmp = tempfile::tempdir().unwrap();
            let (ds, before) = between_the_renames(tmp.path(), with_journal);
            let out = run(args, tmp.path());
            let t = text(&out);
            assert!(
                t.contains("finished an interrupted edit")
                    && t.contains("restored the original from")
                    && t.contains(".ds.untether-edit-old"),
                "{name} (journal {with_journal}) did not say what it did:\n{t}"
            );
            assert!(
                leftovers(tmp.path()).is_empty(),
                "{name}: left {:?}",
                leftovers(tmp.path())
            );
            match name {
                "delete" => {
                    assert!(out.status.success(), "{t}");
                    assert_eq!(episodes(&ds), 2, "the delete ran on the original");
                }
                "trim" => {
                    assert!(out.status.success(), "{t}");
                    assert_eq!(episodes(&ds), 3);
                }
                "review" => assert_eq!(snapshot(&ds), before, "review: the original changed"),
                _ => {
                    assert!(out.status.success(), "{name}: {t}");
                    assert_eq!(snapshot(&ds), before, "{name}: the original changed");
                }
            }
            if name == "check" && with_journal {
                assert!(t.contains("ok: 3 episodes"), "{t}");
                validate(&ds);
            }
            if name == "delete" && !with_journal {
                validate(&ds);
            }
        }
    }
}

/// D6's recorder: a session started on the crashed dataset appends to the original put back, never to
/// a fresh dataset in its place.
#[test]
fn a_recording_session_puts_the_original_back_and_appends_to_it() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path();
    let ds = root.join("ds");
    let script = headless_script(root);
    crate::support::record_headless(&script, &ds, "reach");
    crate::support::record_headless(&script, &ds, "reach");
    assert_eq!(episodes(&ds), 2);
    let edited = root.join("edited");
    edit::delete_episodes(&ds, &[0], Some(&edited), CHECKED, &mut |_| {}).unwrap();
    let lengths = |d: &Path| -> Vec<u64> {
        read_episodes(d, &Info::load(d).unwrap())
            .unwrap()
            .iter()
            .map(|e| e.length)
            .collect()
    };
    let before = lengths(&ds);
    std::fs::rename(&ds, old_of(&ds)).unwrap();
    std::fs::rename(&edited, new_of(&ds)).unwrap();
    let out = untether_cmd()
        .args(["teleop", "--headless", "--script"])
        .arg(&script)
        .arg("--dataset")
        .arg(&ds)
        .args(["--task", "reach"])
        .output()
        .unwrap();
    let t = text(&out);
    assert!(out.status.success(), "{t}");
    assert!(t.contains("restored the original from"), "{t}");
    assert_eq!(episodes(&ds), 3, "appended to the original's 2 episodes");
    assert!(leftovers(root).is_empty(), "{:?}", leftovers(root));
    assert_eq!(
        lengths(&ds)[..2],
        before[..],
        "the original's two episodes come first"
    );
    validate(&ds);
}

/// The crash right after the second rename: the edited dataset is in place and its journal says so,
/// so the original's old copy is removed. Without a journal untether cannot tell which copy is the
/// edited one: it changes nothing, says so, and an in-place edit refuses instead of deleting either.
#[test]
fn after_the_second_rename_the_old_copy_goes_only_when_the_journal_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let (ds, edited) = golden_and_edited(tmp.path());
    let edited_files = snapshot(&edited);
    std::fs::rename(&ds, old_of(&ds)).unwrap();
    std::fs::rename(&edited, &ds).unwrap();
    write_journal(&ds);
    let out = run(&["dataset", "check", "ds"], tmp.path());
    let t = text(&out);
    assert!(
        out.status.success() && t.contains("already in place"),
        "{t}"
    );
    assert_eq!(snapshot(&ds), edited_files);
    assert!(leftovers(tmp.path()).is_empty());

    let tmp = tempfile::tempdir().unwrap();
    let (ds, edited) = golden_and_edited(tmp.path());
    let original = snapshot(&ds);
    std::fs::rename(&ds, old_of(&ds)).unwrap();
    std::fs::rename(&edited, &ds).unwrap();
    let out = run(&["dataset", "info", "ds"], tmp.path());
    let t = text(&out);
    assert!(
        t.contains("changed nothing") && t.contains("no journal"),
        "{t}"
    );
    let out = run(&["dataset", "delete", "ds", "--episodes", "0"], tmp.path());
    let t = text(&out);
    assert!(
        !out.status.success() && t.contains("left over from an earlier edit"),
        "{t}"
    );
    assert_eq!(snapshot(&old_of(&ds)), original, "the old copy was kept");
    assert_eq!(episodes(&ds), 2);
}

/// A crash before the first rename (during the build, or with the journal just written): the
/// original is intact; the next open removes the unfinished copy and the journal.
#[test]
fn a_build_left_beside_an_intact_dataset_is_removed_by_the_next_open() {
    for with_journal in [false, true] {
        let tmp = tempfile::tempdir().unwrap();
        let (ds, edited) = golden_and_edited(tmp.path());
        let before = snapshot(&ds);
        std::fs::rename(&edited, new_of(&ds)).unwrap();
        std::fs::remove_file(new_of(&ds).join("meta/stats.json")).unwrap();
        if with_journal {
            write_journal(&ds);
        }
        let out = run(&["dataset", "check", "ds"], tmp.path());
        let t = text(&out);
        assert!(out.status.success(), "{t}");
        assert!(
            t.contains("unfinished copy") && t.contains("as it was"),
            "{t}"
        );
        assert_eq!(snapshot(&ds), before);
        assert!(leftovers(tmp.path()).is_empty());
    }
}

/// The real swap, killed (`UNTETHER_FAULT`: SIGKILL at that exact point) before, between and after
/// its renames; the next open leaves the original (before and between) or the edited dataset (after),
/// whole, and nothing beside it.
#[test]
fn a_delete_killed_at_each_step_of_its_swap_is_finished_by_the_next_open() {
    for (point, want_episodes) in [
        ("swap-before-first-rename", 3),
        ("swap-after-first-rename", 3),
        ("swap-after-second-rename", 2),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let ds = tmp.path().join("ds");
        copy_dir(&golden("golden"), &ds);
        let before = snapshot(&ds);
        let out = untether_cmd()
            .args(["dataset", "delete", "ds", "--episodes", "1"])
            .current_dir(tmp.path())
            .env("UNTETHER_FAULT", point)
            .output()
            .unwrap();
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(
            out.status.signal(),
            Some(libc::SIGKILL),
            "{point}: {}",
            text(&out)
        );
        assert!(
            journal_of(&ds).exists(),
            "{point}: the journal is written first"
        );
        if point == "swap-after-first-rename" {
            assert!(!ds.exists() && old_of(&ds).exists() && new_of(&ds).exists());
        }
        let out = run(&["dataset", "check", "ds"], tmp.path());
        let t = text(&out);
        assert!(out.status.success(), "{point}: {t}");
        assert!(
            t.contains(&format!("ok: {want_episodes} episodes")),
            "{point}: {t}"
        );
        if want_episodes == 3 {
            assert_eq!(snapshot(&ds), before, "{point}: the original changed");
        }
        assert!(
            leftovers(tmp.path()).is_empty(),
            "{point}: {:?}",
            leftovers(tmp.path())
        );
        if point == "swap-after-first-rename" {
            assert!(t.contains("restored the original from"), "{t}");
            validate(&ds);
        }
    }
}

/// D7: `.`, `..`, a symlink, a trailing slash, relative from outside: the staging folder goes in the
/// dataset's real parent, the delete works, nothing is left inside the dataset or beside it; `/` is
/// refused.
#[test]
fn delete_in_place_by_dot_dotdot_symlink_and_trailing_slash() {
    let cases: [(&str, &str, &str); 6] = [
        ("dot", "ds", "."),
        ("dotdot", "ds/meta", ".."),
        ("inside-abs", "ds/meta", "ABS"),
        ("trailing-slash", "", "ds/"),
        ("relative-dots", "", "./x/../ds/."),
        ("symlink", "", "link"),
    ];
    for (name, cwd, arg) in cases {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().canonicalize().unwrap();
        let ds = root.join("ds");
        copy_dir(&golden("golden"), &ds);
        std::fs::create_dir(root.join("x")).unwrap();
        std::os::unix::fs::symlink(&ds, root.join("link")).unwrap();
        let arg = if arg == "ABS" {
            ds.display().to_string()
        } else {
            arg.to_string()
        };
        let out = run(
            &["dataset", "delete", &arg, "--episodes", "1"],
            &root.join(cwd),
        );
        let t = text(&out);
        assert!(out.status.success(), "{name}: {t}");
        assert!(
            t.contains(&format!("{} now holds 2 episodes", ds.display())),
            "{name}: {t}"
        );
        assert_eq!(episodes(&ds), 2, "{name}");
        assert!(
            leftovers(&root).is_empty(),
            "{name}: {:?}",
            leftovers(&root)
        );
        assert!(
            root.join("link").is_symlink() && episodes(&root.join("link")) == 2,
            "{name}: the symlink still names the dataset"
        );
        if cwd.starts_with("ds") {
            assert!(t.contains("run `cd"), "{name}: {t}");
        }
        if name == "dot" {
            validate(&ds);
        }
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = run(&["dataset", "delete", "/", "--episodes", "0"], tmp.path());
    let t = text(&out);
    assert!(!out.status.success() && t.contains("root folder"), "{t}");
}

fn spawn_delete(root: &Path, fault: &str) -> std::process::Child {
    untether_cmd()
        .args(["dataset", "delete", "ds", "--episodes", "1"])
        .current_dir(root)
        .env("UNTETHER_FAULT", fault)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_for_staging(ds: &Path, child: &mut std::process::Child) {
    crate::support::wait_until(
        "the edit's staging folder",
        Duration::from_secs(60),
        Duration::from_millis(5),
        || {
            if let Some(st) = child.try_wait().unwrap() {
                panic!("the edit ended ({st}) before its staging folder appeared");
            }
            new_of(ds)
                .join(STATE_DIR)
                .join("edit")
                .exists()
                .then_some(())
        },
    );
}

/// SIGINT or SIGTERM in the middle of an edit (held at a known point by the test hook, the staging
/// folder there): it stops (exit 130, saying so), removes its staging folder and leaves the original
/// byte for byte; a `check` run meanwhile leaves the live edit's folder alone. After kill -9 at the same
/// point the next open removes the staging folder.
#[test]
fn a_signal_mid_edit_stops_it_and_leaves_the_original() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        let tmp = tempfile::tempdir().unwrap();
        let ds = tmp.path().join("ds");
        copy_dir(&golden("golden"), &ds);
        let before = snapshot(&ds);
        let mut child = spawn_delete(tmp.path(), "edit-pause-after-cuts");
        wait_for_staging(&ds, &mut child);
        // Another opener meanwhile: the live edit's folder is not a crash's.
        let out = run(&["dataset", "check", "ds"], tmp.path());
        assert!(out.status.success(), "{}", text(&out));
        assert!(
            new_of(&ds).exists(),
            "check removed a live edit's staging folder"
        );
        // SAFETY: kill(2) on our own child's pid.
        assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
        let out = child.wait_with_output().unwrap();
        let t = text(&out);
        assert_eq!(out.status.code(), Some(130), "signal {sig}: {t}");
        assert!(t.contains("stopped by a signal"), "{t}");
        assert!(
            !new_of(&ds).exists(),
            "signal {sig}: the staging folder is left"
        );
        assert!(leftovers(tmp.path()).is_empty());
        assert_eq!(snapshot(&ds), before, "signal {sig}: the original changed");
    }
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    copy_dir(&golden("golden"), &ds);
    let before = snapshot(&ds);
    let mut child = spawn_delete(tmp.path(), "edit-pause-after-cuts");
    wait_for_staging(&ds, &mut child);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(new_of(&ds).exists());
    let out = run(&["dataset", "info", "ds"], tmp.path());
    let t = text(&out);
    assert!(out.status.success() && t.contains("unfinished copy"), "{t}");
    assert!(leftovers(tmp.path()).is_empty());
    assert_eq!(snapshot(&ds), before);
}

/// In process: an edit asked to stop before it starts returns `Cancelled` without writing anything;
/// from its first write on, a stop is the edit's to carry out (`request` says the process must not
/// just end).
#[test]
fn a_stop_asked_before_the_edit_writes_leaves_nothing() {
    static STOP: edit::EditStop = edit::EditStop::new();
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    copy_dir(&golden("golden"), &ds);
    let before = snapshot(&ds);
    assert!(
        STOP.request(),
        "nothing written yet: the process may end at once"
    );
    let opts = EditOptions {
        cancel: Some(&STOP),
        ..CHECKED
    };
    let e = edit::delete_episodes(&ds, &[1], None, opts, &mut |_| {}).unwrap_err();
    assert!(
        matches!(e, untether::dataset::DatasetError::Cancelled { .. }),
        "{e}"
    );
    assert!(e.to_string().contains("stopped by a signal"), "{e}");
    assert!(!STOP.request(), "the edit had begun: it stops itself");
    assert!(leftovers(tmp.path()).is_empty());
    assert_eq!(snapshot(&ds), before);
}
