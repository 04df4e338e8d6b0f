//! `untether dataset info|check|delete|trim|split|tasks|remove-feature|transcode`: the printing and exit codes of the dataset
//! subcommands, over the `dataset` library (which never prints). Every subcommand first finishes an
//! interrupted edit beside the datasets it names (`swap::recover_swap`) and says so; an edit stops
//! cleanly on SIGINT, SIGTERM or SIGHUP (exit 130, the original untouched, the unfinished copy gone).

use crate::cli::DatasetCommand;
use crate::dataset::check::{check, CheckOptions, Report};
use crate::dataset::edit::{self, EditOptions, EditReport, EditStop, TaskEdit, Trim};
use crate::dataset::sidecar::{KeepList, Sidecar};
use crate::dataset::swap::{canonical_dir, recover_swap};
use crate::dataset::{delete_episodes, info, video, DatasetError};
use std::path::{Path, PathBuf};

pub fn run_dataset(cmd: DatasetCommand) -> anyhow::Result<i32> {
    let (sources, edits, in_place) = named(&cmd);
    for dir in &sources {
        if let Some(m) = recover_swap(dir)? {
            eprintln!("untether: {m}");
        }
    }
    // A shell whose working folder is inside a dataset that gets replaced is left in the old copy.
    let cwd_inside = in_place.and_then(|d| {
        let d = canonical_dir(&d).ok()?;
        let cwd = std::env::current_dir().ok()?.canonicalize().ok()?;
        cwd.starts_with(&d).then_some(d)
    });
    if edits {
        stop_edits_on_signals()?;
    }
    match run_command(cmd) {
        Err(e) if matches!(e.downcast_ref(), Some(DatasetError::Cancelled { .. })) => {
            eprintln!("\nuntether: {e}");
            Ok(130)
        }
        Ok(0) => {
            if let Some(d) = cwd_inside {
                eprintln!(
                    "note: this shell's working folder was inside {0}, which the edit replaced: run `cd {0}` to see the new dataset",
                    d.display()
                );
            }
            Ok(0)
        }
        r => r,
    }
}

/// The datasets `cmd` reads (recovered before it runs), whether it is an edit (stopped by signals),
/// and the folder it replaces in place, if any.
fn named(cmd: &DatasetCommand) -> (Vec<PathBuf>, bool, Option<PathBuf>) {
    use DatasetCommand as C;
    let in_place = |dir: &PathBuf, out: &Option<PathBuf>| out.is_none().then(|| dir.clone());
    match cmd {
        C::Check { dir, .. } | C::Info { dir, .. } | C::KeepList { dir, .. } => {
            (vec![dir.clone()], false, None)
        }
        C::Split { dir, .. } => (vec![dir.clone()], true, None),
        C::Merge { sources, .. } => (sources.clone(), true, None),
        C::Transcode { dir } => (vec![dir.clone()], false, None),
        C::Delete { dir, out, .. }
        | C::Trim { dir, out, .. }
        | C::Stats { dir, out }
        | C::Tasks { dir, out, .. }
        | C::RemoveFeature { dir, out, .. } => (vec![dir.clone()], true, in_place(dir, out)),
        C::Repair {
            dir, dry_run, out, ..
        } => (
            vec![dir.clone()],
            true,
            (!dry_run).then(|| in_place(dir, out)).flatten(),
        ),
    }
}

/// Asked by the first SIGINT, SIGTERM or SIGHUP during an edit; the edit looks at it between files.
static STOP_EDIT: EditStop = EditStop::new();

/// From here on a signal stops the edit at its next file instead of killing the process (which would
/// leave the unfinished copy for the next open to remove). Once the swap has started it finishes.
/// Before the edit writes anything (reading, checking the sources, a dry run) the process just ends.
fn stop_edits_on_signals() -> anyhow::Result<()> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])
        .map_err(|e| anyhow::anyhow!("cannot install the signal handler for the edit: {e}"))?;
    std::thread::Builder::new()
        .name("untether-edit-signals".into())
        .spawn(move || {
            use std::io::Write;
            for _ in signals.forever() {
                let again = STOP_EDIT.requested();
                if STOP_EDIT.request() {
                    let _ = writeln!(
                        std::io::stderr(),
                        "\nuntether: stopped by a signal before the edit wrote anything; nothing was changed"
                    );
                    std::process::exit(130);
                }
                if !again {
                    let _ = writeln!(
                        std::io::stderr(),
                        "\nuntether: stopping the edit at the next file (the dataset stays as it was, unless it is already being replaced: then that finishes)"
                    );
                }
            }
        })
        .map_err(|e| anyhow::anyhow!("cannot start the signal thread: {e}"))?;
    Ok(())
}

fn run_command(cmd: DatasetCommand) -> anyhow::Result<i32> {
    match cmd {
        DatasetCommand::Check {
            dir,
            json,
            strict,
            quick,
        } => run_check(&dir, json, strict, quick),
        DatasetCommand::Info { dir, json } => run_info(&dir, json),
        DatasetCommand::Delete {
            dir,
            episodes,
            from_review,
            out,
        } => match (episodes, from_review) {
            (Some(list), _) => run_delete(&dir, &parse_episode_list(&list)?, &[], out.as_deref()),
            (None, _) => run_delete_from_review(&dir, out.as_deref()),
        },
        DatasetCommand::KeepList {
            dir,
            out,
            text,
            only_keep,
        } => run_keep_list(&dir, out.as_deref(), text, only_keep),
        DatasetCommand::Trim {
            dir,
            episode,
            start,
            end,
            auto,
            idle_speed,
            margin,
            dry_run,
            out,
        } => run_trim(
            &dir,
            episode,
            start,
            end,
            auto,
            idle_speed,
            margin,
            dry_run,
            out.as_deref(),
        ),
        DatasetCommand::Split {
            dir,
            parts,
            out_root,
        } => run_split(&dir, &parts, &out_root),
        DatasetCommand::Merge { out, sources } => run_merge(&out, &sources),
        DatasetCommand::Stats { dir, out } => run_stats(&dir, out.as_deref()),
        DatasetCommand::Repair { dir, dry_run, out } => run_repair(&dir, dry_run, out.as_deref()),
        DatasetCommand::Tasks {
            dir,
            set,
            episodes,
            replace,
            out,
        } => run_tasks(&dir, set, episodes, replace, out.as_deref()),
        DatasetCommand::RemoveFeature { dir, features, out } => {
            run_remove_feature(&dir, &features, out.as_deref())
        }
        DatasetCommand::Transcode { dir } => {
            let n = video::transcode_dataset(&dir, &mut |_| {})?;
            println!("{}: {n} video files re-encoded to AV1", dir.display());
            Ok(0)
        }
    }
}

/// The `dataset info` subcommand.
fn run_info(dir: &Path, json: bool) -> anyhow::Result<i32> {
    let s = info::summarize(dir)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        print!("{}", info::render(&s));
    }
    Ok(0)
}

/// Render a report as lines of text (one per problem) plus a summary.
pub fn render_text(rep: &Report) -> String {
    render_text_with(rep, false)
}

/// `render_text`; with `strict`, warnings make it FAIL too.
fn render_text_with(rep: &Report, strict: bool) -> String {
    let mut out = String::new();
    for p in &rep.problems {
        out.push_str(&p.to_string());
        out.push('\n');
    }
    let warnings = rep.problems.len() - rep.errors();
    out.push_str(&format!(
        "{}: {} episodes, {} frames, {} error(s), {warnings} warning(s){}{}\n",
        if passes(rep, strict) { "ok" } else { "FAIL" },
        rep.episodes,
        rep.frames,
        rep.errors(),
        if strict {
            " (--strict: warnings fail)"
        } else {
            ""
        },
        if rep.decoded {
            ""
        } else {
            " (--quick: video and PNG frames were not decoded; run without --quick to decode them)"
        }
    ));
    out
}

fn passes(rep: &Report, strict: bool) -> bool {
    rep.is_clean() && (!strict || rep.problems.is_empty())
}

/// `untether dataset check DIR [--json] [--strict] [--quick]`: prints the report, returns the exit code
/// (0 clean, 1 not; with `--strict` a warning is not clean either).
fn run_check(dir: &Path, json: bool, strict: bool, quick: bool) -> anyhow::Result<i32> {
    let opts = if quick {
        CheckOptions::default()
    } else {
        CheckOptions::full()
    };
    let rep = check(dir, opts);
    if json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        print!("{}", render_text_with(&rep, strict));
    }
    Ok(if passes(&rep, strict) { 0 } else { 1 })
}

/// The `dataset delete` subcommand: progress on stderr, the result on stdout.
/// Delete `episodes` and trim `trims` (episode, frames `[from, to)`) in one rebuild, then say where
/// every kept episode went.
fn run_delete(
    dir: &Path,
    episodes: &[u64],
    trims: &[(u64, [u64; 2])],
    out: Option<&Path>,
) -> anyhow::Result<i32> {
    let mut progress = progress_line("deleting");
    let r = if trims.is_empty() {
        delete_episodes(dir, episodes, out, CLI_EDIT, &mut progress)?
    } else {
        edit::delete_and_trim(dir, episodes, trims, out, CLI_EDIT, &mut progress)?
    };
    eprintln!();
    for n in &r.notes {
        eprintln!("note: {n}");
    }
    let trimmed = if trims.is_empty() {
        String::new()
    } else {
        format!(
            ", trimmed {}",
            trims
                .iter()
                .map(|(e, [a, b])| format!("{e} to frames {a}..{b}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    println!(
        "deleted episodes {:?}{trimmed}: {} now holds {} episodes, {} frames (video files: {} cut without re-encoding, {} re-encoded ({} frames), {} kept as they were; checked: no errors)",
        r.deleted,
        r.dir.display(),
        r.episodes,
        r.frames,
        r.cut_files,
        r.reencoded_files,
        r.reencoded_frames,
        r.copied_files
    );
    let total = r.episodes + r.deleted.len() as u64;
    println!(
        "index map (old → new): {}",
        edit::index_map_text(&edit::index_map(total, &r.deleted))
    );
    Ok(0)
}

/// `dataset delete --from-review`: the episodes review marked delete, and its trim marks.
fn run_delete_from_review(dir: &Path, out: Option<&Path>) -> anyhow::Result<i32> {
    let sc = Sidecar::load(dir)?;
    let (del, trims) = (sc.to_delete(), sc.to_trim());
    if del.is_empty() && trims.is_empty() {
        eprintln!(
            "untether: no episode of {} is marked delete or trimmed in {}; nothing to do",
            dir.display(),
            Sidecar::path(dir).display()
        );
        return Ok(0);
    }
    run_delete(dir, &del, &trims, out)
}

/// `dataset keep-list`: the episodes to train on, as JSON or one a line.
fn run_keep_list(
    dir: &Path,
    out: Option<&Path>,
    text: bool,
    only_keep: bool,
) -> anyhow::Result<i32> {
    let total = crate::dataset::read::Dataset::open(dir)?.episodes.len() as u64;
    let list = KeepList::new(&Sidecar::load(dir)?, total, only_keep);
    let body = if text {
        list.to_text()
    } else {
        format!("{}\n", serde_json::to_string_pretty(&list)?)
    };
    match out {
        Some(path) => {
            std::fs::write(path, body)
                .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
            eprintln!(
                "{}: {} of {total} episodes to train on ({} marked keep, {} undecided {}); {} marked delete",
                path.display(),
                list.episodes.len(),
                list.keep.len(),
                list.undecided.len(),
                if only_keep { "left out" } else { "included" },
                list.delete.len()
            );
        }
        None => print!("{body}"),
    }
    if !list.needs_review.is_empty() {
        eprintln!(
            "note: {} episode(s) still need review and are left out: {:?}",
            list.needs_review.len(),
            list.needs_review
        );
    }
    Ok(0)
}

/// A progress bar on stderr ("trimming… [████████░░░░░░░░░░░░]  40 %"), redrawn every 5 %.
fn progress_line(verb: &'static str) -> impl FnMut(f64) {
    use std::io::Write;
    let mut last = -1i64;
    move |p: f64| {
        let pct = (p.clamp(0.0, 1.0) * 100.0) as i64;
        if pct / 5 != last / 5 {
            last = pct;
            let full = (pct / 5) as usize;
            eprint!(
                "\r{verb}… [{}{}] {pct:>3} %",
                "█".repeat(full),
                "░".repeat(20 - full)
            );
            let _ = std::io::stderr().flush();
        }
    }
}

/// "0,2,5-7" -> [0, 2, 5, 6, 7]: episode lists with ranges, for every edit command.
pub fn parse_episode_list(text: &str) -> anyhow::Result<Vec<u64>> {
    let mut out = Vec::new();
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let num = |s: &str| -> anyhow::Result<u64> {
            s.trim().parse::<u64>().map_err(|_| {
                anyhow::anyhow!(
                    "{s:?} in the episode list {text:?} is not an episode index; write e.g. 0,2,5-7"
                )
            })
        };
        match item.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a > b {
                    anyhow::bail!(
                        "the range {item:?} in {text:?} runs backwards; write the smaller index first"
                    );
                }
                out.extend(a..=b);
            }
            None => out.push(num(item)?),
        }
    }
    if out.is_empty() {
        anyhow::bail!("the episode list {text:?} names no episode; write e.g. 0,2,5-7");
    }
    Ok(out)
}

/// The line every edit prints: where the result is and what happened to the video files.
fn print_edit(what: &str, r: &EditReport) {
    eprintln!();
    for n in &r.notes {
        eprintln!("note: {n}");
    }
    println!(
        "{what}: {} now holds {} episodes, {} frames (video files: {} cut without re-encoding, {} re-encoded ({} frames), {} kept as they were; checked: no errors)",
        r.dir.display(),
        r.episodes,
        r.frames,
        r.cut_files,
        r.reencoded_files,
        r.reencoded_frames,
        r.copied_files
    );
}

/// Every edit from the command line checks its result before it replaces anything, and stops on a
/// signal (`stop_edits_on_signals`).
const CLI_EDIT: EditOptions = EditOptions {
    verify: true,
    cancel: Some(&STOP_EDIT),
};

#[allow(clippy::too_many_arguments)]
fn run_trim(
    dir: &Path,
    episode: u64,
    start: Option<f64>,
    end: Option<f64>,
    auto: bool,
    idle_speed: f64,
    margin: f64,
    dry_run: bool,
    out: Option<&Path>,
) -> anyhow::Result<i32> {
    let how = if auto {
        Trim::Auto {
            idle_speed,
            margin_s: margin,
        }
    } else {
        if start.is_none() && end.is_none() {
            anyhow::bail!(
                "say what to keep: --start S and/or --end S (seconds from the episode's start), or --auto"
            );
        }
        Trim::Times {
            start_s: start,
            end_s: end,
        }
    };
    let fps = crate::dataset::Info::load(dir)?.fps as f64;
    let c = edit::trim_preview(dir, episode, how)?;
    if (c.start, c.end) == (0, c.length) {
        let why = if auto {
            "it moves from its first frame to its last"
        } else {
            "the times cover the whole episode"
        };
        println!("episode {episode}: nothing to cut ({why}); the dataset is unchanged");
        return Ok(0);
    }
    if dry_run {
        println!("would trim {}", c.describe(fps));
        return Ok(0);
    }
    let (c, r) = edit::trim_episode(
        dir,
        episode,
        how,
        out,
        CLI_EDIT,
        &mut progress_line("trimming"),
    )?;
    print_edit(&format!("trimmed {}", c.describe(fps)), &r);
    Ok(0)
}

fn run_split(dir: &Path, parts: &[String], out_root: &Path) -> anyhow::Result<i32> {
    let mut named = Vec::new();
    for p in parts {
        let Some((name, list)) = p.split_once('=') else {
            anyhow::bail!("--parts {p:?}: write NAME=EPISODES, e.g. train=0-39 val=40-44");
        };
        named.push((name.trim().to_string(), parse_episode_list(list)?));
    }
    let reps = edit::split(
        dir,
        &named,
        out_root,
        CLI_EDIT,
        &mut progress_line("splitting"),
    )?;
    for ((name, _), r) in named.iter().zip(&reps) {
        print_edit(&format!("part {name}"), r);
    }
    Ok(0)
}

fn run_merge(out: &Path, sources: &[std::path::PathBuf]) -> anyhow::Result<i32> {
    let r = edit::merge(out, sources, CLI_EDIT, &mut progress_line("merging"))?;
    print_edit(&format!("merged {} datasets", sources.len()), &r);
    Ok(0)
}

fn run_stats(dir: &Path, out: Option<&Path>) -> anyhow::Result<i32> {
    let (r, changes) =
        edit::recompute_stats(dir, out, CLI_EDIT, &mut progress_line("recomputing"))?;
    print_edit("statistics recomputed", &r);
    if changes.is_empty() {
        println!("meta/stats.json: no pooled statistic moved by more than 1e-4 (relative)");
    }
    for c in &changes {
        println!(
            "meta/stats.json: {} {} was {} now {}",
            c.feature, c.stat, c.before, c.after
        );
    }
    Ok(0)
}

fn run_repair(dir: &Path, dry_run: bool, out: Option<&Path>) -> anyhow::Result<i32> {
    let (f, r) =
        edit::repair_dataset(dir, out, dry_run, CLI_EDIT, &mut progress_line("repairing"))?;
    for a in f.rolled.iter().chain(&f.salvaged) {
        println!("{a}");
    }
    for (e, why) in &f.dropped {
        println!("episode {e}: dropped: {why}");
    }
    match r {
        Some(r) => print_edit(
            &format!("repaired (kept episodes 0..{} of {})", f.keep, f.episodes),
            &r,
        ),
        None if f.dropped.is_empty() => println!(
            "{}: all {} episodes are whole and check finds nothing to repair; unchanged",
            dir.display(),
            f.episodes
        ),
        None => println!(
            "dry run: would keep episodes 0..{} of {} and drop {}; nothing changed",
            f.keep,
            f.episodes,
            f.dropped.len()
        ),
    }
    Ok(0)
}

fn run_tasks(
    dir: &Path,
    set: Option<String>,
    episodes: Option<String>,
    replace: Option<String>,
    out: Option<&Path>,
) -> anyhow::Result<i32> {
    let e = match (set, replace) {
        (Some(text), None) => TaskEdit::Set {
            text,
            episodes: episodes.as_deref().map(parse_episode_list).transpose()?,
        },
        (None, Some(r)) => {
            let Some((old, new)) = r.split_once('=') else {
                anyhow::bail!(
                    "--replace {r:?}: write OLD=NEW, e.g. --replace 'pick tube=pick up the tube'"
                );
            };
            TaskEdit::Replace {
                old: old.to_string(),
                new: new.to_string(),
            }
        }
        _ => anyhow::bail!("give either --set TEXT or --replace OLD=NEW"),
    };
    let r = edit::edit_tasks(dir, &e, out, CLI_EDIT, &mut progress_line("retitling"))?;
    let what = match &e {
        TaskEdit::Set {
            text,
            episodes: None,
        } => format!("task of every episode set to {text:?}"),
        TaskEdit::Set {
            text,
            episodes: Some(l),
        } => format!("task of episodes {l:?} set to {text:?}"),
        TaskEdit::Replace { old, new } => format!("task {old:?} renamed {new:?}"),
    };
    print_edit(&what, &r);
    Ok(0)
}

fn run_remove_feature(dir: &Path, keys: &[String], out: Option<&Path>) -> anyhow::Result<i32> {
    let r = edit::remove_features(dir, keys, out, CLI_EDIT, &mut progress_line("removing"))?;
    print_edit(&format!("removed {keys:?}"), &r);
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::parse_episode_list;

    #[test]
    fn episode_lists_take_ranges_and_name_what_is_wrong() {
        assert_eq!(parse_episode_list("0,2,5-7").unwrap(), vec![0, 2, 5, 6, 7]);
        assert_eq!(parse_episode_list(" 3 ").unwrap(), vec![3]);
        let e = parse_episode_list("1,x").unwrap_err().to_string();
        assert!(e.contains("\"x\"") && e.contains("0,2,5-7"), "{e}");
        assert!(parse_episode_list("7-5")
            .unwrap_err()
            .to_string()
            .contains("backwards"));
        assert!(parse_episode_list(",").is_err());
    }
}
