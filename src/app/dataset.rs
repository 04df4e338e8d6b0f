//! `untether dataset info|check|delete|transcode`: the printing and exit codes of the dataset
//! subcommands, over the `dataset` library (which never prints).

use crate::cli::DatasetCommand;
use crate::dataset::check::{check, CheckOptions, Report};
use crate::dataset::{delete_episodes, info, video, DeleteOptions};
use std::path::Path;

pub fn run_dataset(cmd: DatasetCommand) -> anyhow::Result<i32> {
    match cmd {
        DatasetCommand::Check { dir, json, strict } => run_check(&dir, json, strict),
        DatasetCommand::Info { dir, json } => run_info(&dir, json),
        DatasetCommand::Delete { dir, episodes, out } => {
            run_delete(&dir, &episodes, out.as_deref())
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
        "{}: {} episodes, {} frames, {} error(s), {warnings} warning(s){}\n",
        if passes(rep, strict) { "ok" } else { "FAIL" },
        rep.episodes,
        rep.frames,
        rep.errors(),
        if strict {
            " (--strict: warnings fail)"
        } else {
            ""
        }
    ));
    out
}

fn passes(rep: &Report, strict: bool) -> bool {
    rep.is_clean() && (!strict || rep.problems.is_empty())
}

/// `untether dataset check DIR [--json] [--strict]`: prints the report, returns the exit code (0 clean,
/// 1 not; with `--strict` a warning is not clean either).
fn run_check(dir: &Path, json: bool, strict: bool) -> anyhow::Result<i32> {
    let rep = check(dir, CheckOptions::default());
    if json {
        println!("{}", serde_json::to_string_pretty(&rep)?);
    } else {
        print!("{}", render_text_with(&rep, strict));
    }
    Ok(if passes(&rep, strict) { 0 } else { 1 })
}

/// The `dataset delete` subcommand: progress on stderr, the result on stdout.
fn run_delete(dir: &Path, episodes: &[u64], out: Option<&Path>) -> anyhow::Result<i32> {
    use std::io::Write;
    let mut last = -1i64;
    let mut progress = |p: f64| {
        let pct = (p * 100.0) as i64;
        if pct / 10 != last / 10 {
            last = pct;
            eprint!("\rdeleting… {pct:>3} %");
            let _ = std::io::stderr().flush();
        }
    };
    let r = delete_episodes(dir, episodes, out, DeleteOptions::default(), &mut progress)?;
    eprintln!();
    for n in &r.notes {
        eprintln!("note: {n}");
    }
    println!(
        "deleted episodes {:?}: {} now holds {} episodes, {} frames (video files: {} cut without re-encoding, {} re-encoded, {} kept as they were)",
        r.deleted,
        r.dir.display(),
        r.episodes,
        r.frames,
        r.cut_files,
        r.reencoded_files,
        r.copied_files
    );
    Ok(0)
}
