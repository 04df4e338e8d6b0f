//! The edge of `untether review`: terminal, input thread, background workers (check, metrics,
//! episode loading, frame decoding with a cache, the delete rewrite through
//! `dataset::delete_episodes`, verified and under the dataset lock) and the effect executor.
//! All decisions are made in `app::update`; this file only moves data.

use super::app::{update, Effect, Msg, ReviewApp};
use super::video::{self, VideoService};
use super::view::{self, Images};
use crate::dataset::check::{self, CheckOptions};
use crate::dataset::meta::EpisodeMeta;
use crate::dataset::metrics;
use crate::dataset::read::Dataset;
use crate::dataset::sidecar::Sidecar;
use crate::dataset::{edit, DeleteOptions};
use crate::keymap::action::Key;
use crate::keymap::Keymap;
use crate::ui::run::TerminalGuard;
use crate::ui::Theme;
use crossbeam_channel::{unbounded, Receiver, Sender};
use crossterm::event::{Event, KeyEventKind};
use ratatui_image::picker::cap_parser::QueryStdioOptions;
use ratatui_image::picker::{Picker, ProtocolType};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

enum Job {
    /// The dataset was rewritten: read the new one from now on.
    Reopen(Arc<Dataset>),
    Episode(EpisodeMeta),
}

/// Loads episodes' data off the UI thread (camera frames are `video::VideoService`'s).
fn spawn_loader(ds: Arc<Dataset>, jobs: Receiver<Job>, tx: Sender<Msg>) {
    std::thread::spawn(move || {
        let mut ds = ds;
        while let Ok(job) = jobs.recv() {
            match job {
                Job::Reopen(d) => ds = d,
                Job::Episode(ep) => {
                    let result = ds.load_episode(&ep).map_err(|e| e.to_string());
                    let _ = tx.send(Msg::EpisodeLoaded {
                        episode_index: ep.episode_index,
                        result,
                    });
                }
            }
        }
    });
}

/// How long the terminal may take to answer the graphics query (sixel, kitty, cell size). A terminal
/// answers in milliseconds; this bounds a slow link.
const GRAPHICS_QUERY_MS: i32 = 500;

/// What `$UNTETHER_GRAPHICS` and the terminal make of the graphics: ask the terminal, or half blocks at
/// once, or a forced protocol (after asking for the cell size).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraphicsChoice {
    Query,
    Halfblocks,
    Force(ProtocolType),
    /// Not a value `$UNTETHER_GRAPHICS` takes: half blocks, and say so.
    Unknown,
}

/// `want` is `$UNTETHER_GRAPHICS`: `halfblocks` (no query), `sixel`, `kitty`, `query` (ask the
/// terminal, also inside tmux) or `auto` (the default: ask the terminal; inside tmux only when the pane
/// lets escape sequences through to the terminal outside — `allow-passthrough on` — since tmux itself
/// answers no graphics query, and ratatui-image then wraps its query and its images for passthrough).
pub fn graphics_choice(
    want: &str,
    in_tmux: bool,
    tmux_passthrough: impl FnOnce() -> bool,
) -> GraphicsChoice {
    if matches!(want, "" | "auto") && in_tmux && !tmux_passthrough() {
        return GraphicsChoice::Halfblocks;
    }
    match want {
        "" | "auto" | "query" => GraphicsChoice::Query,
        "halfblocks" => GraphicsChoice::Halfblocks,
        "sixel" => GraphicsChoice::Force(ProtocolType::Sixel),
        "kitty" => GraphicsChoice::Force(ProtocolType::Kitty),
        _ => GraphicsChoice::Unknown,
    }
}

/// Whether the tmux pane we run in passes escape sequences through (`allow-passthrough` on or all,
/// tmux ≥ 3.3; an older tmux has no such option: no).
fn tmux_passthrough() -> bool {
    let mut cmd = std::process::Command::new("tmux");
    cmd.arg("show-options");
    if let Some(pane) = std::env::var_os("TMUX_PANE") {
        cmd.arg("-t").arg(pane);
    }
    cmd.args(["-Apv", "allow-passthrough"])
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .is_some_and(|o| matches!(String::from_utf8_lossy(&o.stdout).trim(), "on" | "all"))
}

/// The terminal's graphics (`graphics_choice`). The query runs before the first screen and before the
/// key reader: keys typed meanwhile would be read as the terminal's answer and lost, and a terminal
/// that never answers would hold the first screen (UX S6).
fn pick_graphics() -> (Picker, Option<String>) {
    let want = std::env::var("UNTETHER_GRAPHICS").unwrap_or_default();
    let in_tmux = std::env::var_os("TMUX").is_some_and(|t| !t.is_empty());
    let query = || {
        Picker::from_query_stdio_with_options(QueryStdioOptions {
            timeout_ms: GRAPHICS_QUERY_MS,
            ..QueryStdioOptions::default()
        })
        .unwrap_or_else(|_| Picker::halfblocks())
    };
    match graphics_choice(&want, in_tmux, tmux_passthrough) {
        GraphicsChoice::Query => (query(), None),
        GraphicsChoice::Halfblocks => (Picker::halfblocks(), None),
        GraphicsChoice::Force(p) => {
            let mut picker = query();
            picker.set_protocol_type(p);
            (picker, None)
        }
        GraphicsChoice::Unknown => (
            Picker::halfblocks(),
            Some(format!(
                "UNTETHER_GRAPHICS=\"{want}\" is not one of auto, query, halfblocks, sixel, kitty: using half blocks"
            )),
        ),
    }
}

/// The loop's wait: the messages that arrive until the next frame is due while playing (else the
/// spinner's pace), then a `Tick` with the time since `last`.
pub fn next_messages(rx: &Receiver<Msg>, app: &ReviewApp, last: &mut Instant) -> Vec<Msg> {
    let mut msgs = Vec::new();
    if let Ok(m) = rx.recv_timeout(video::wait_for(app)) {
        msgs.push(m);
        msgs.extend(rx.try_iter());
    }
    let now = Instant::now();
    msgs.push(Msg::Tick {
        dt_s: (now - *last).as_secs_f64(),
    });
    *last = now;
    msgs
}

fn spawn_analysis(ds: Arc<Dataset>, tx: Sender<Msg>) {
    let t2 = tx.clone();
    let d2 = ds.clone();
    std::thread::spawn(move || {
        let rep = check::check(&d2.root, CheckOptions::default());
        let _ = t2.send(Msg::CheckDone(rep));
    });
    std::thread::spawn(move || {
        let mut last = Instant::now();
        let r = metrics::compute_all(&ds, &mut |p| {
            if last.elapsed() > Duration::from_millis(100) {
                last = Instant::now();
                let _ = tx.send(Msg::MetricsProgress(p));
            }
        });
        let _ = tx.send(Msg::MetricsDone(r.map_err(|e| e.to_string())));
    });
}

/// Review the opened dataset `ds` (read from `dir`) until the operator quits. `out`: write the dataset
/// without the deleted episodes there and leave `dir` untouched. `warnings` (e.g. a broken user keymap)
/// are shown in the review screen.
pub fn run(
    ds: Dataset,
    dir: &Path,
    out: Option<&Path>,
    keymap: Keymap,
    theme: Theme,
    warnings: Vec<String>,
) -> anyhow::Result<i32> {
    let sc = Sidecar::load(dir).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut app = new_app(&ds, sc, keymap, theme);
    app.out = out.map(Path::to_path_buf);
    app.add_startup_warnings(warnings);
    let ds = Arc::new(ds);
    let (tx, rx) = unbounded::<Msg>();
    let (job_tx, job_rx) = unbounded::<Job>();
    spawn_loader(ds.clone(), job_rx, tx.clone());
    let camera_keys: Vec<String> = app.cameras.iter().map(|c| c.key.clone()).collect();
    let mut video = VideoService::start(ds.clone(), &camera_keys, tx.clone());
    spawn_analysis(ds.clone(), tx.clone());
    let mut guard = TerminalGuard::enter()?;
    let (picker, graphics_warning) = pick_graphics();
    app.add_startup_warnings(graphics_warning.into_iter().collect());
    let mut images = Images::new(picker);
    {
        let tx = tx.clone();
        std::thread::spawn(move || loop {
            match crossterm::event::read() {
                Ok(Event::Key(k)) if k.kind != KeyEventKind::Release => {
                    if tx.send(Msg::Key(Key::from_event(&k))).is_err() {
                        break;
                    }
                }
                Ok(_) => {}
                Err(_) => break,
            }
        });
    }
    let mut out_dir = out.map(Path::to_path_buf);
    let mut dir = dir.to_path_buf();
    // Where the dataset lives after a delete that succeeded (`--out`, or in place): set by the delete
    // thread before it sends `DeleteDone(Ok)`, so the loop switches folders only once the new dataset
    // exists. A failed delete leaves the notes (and retries) on the original.
    let moved_to: Arc<std::sync::Mutex<Option<PathBuf>>> = Arc::default();
    let mut last = Instant::now();
    // The delete thread hands the rewritten dataset to the decoders through the loop.
    let (reopen_tx, reopen_rx) = unbounded::<Arc<Dataset>>();
    let result: anyhow::Result<()> = (|| {
        while !app.quit {
            guard
                .terminal
                .draw(|f| view::render(f, &app, &mut images))?;
            // Decode at the size each camera panel shows (changes with the layout and the terminal).
            video.panels_drawn(&app, &images.panels);
            let msgs = next_messages(&rx, &app, &mut last);
            for d in reopen_rx.try_iter() {
                video.reopen(d);
            }
            for m in msgs {
                if let Msg::DeleteDone(Ok(_)) = &m {
                    if let Some(target) = moved_to.lock().ok().and_then(|mut t| t.take()) {
                        dir = target;
                        // The review goes on in the new dataset: later applies are in place there.
                        out_dir = None;
                    }
                }
                for fx in update(&mut app, m) {
                    match fx {
                        Effect::Quit => {}
                        Effect::LoadEpisode(ep) => {
                            let _ = job_tx.send(Job::Episode(ep));
                        }
                        fx @ Effect::DecodeFrame { .. } => video.run_effect(&fx),
                        Effect::SaveSidecar(s) => {
                            if let Err(e) = s.save_if_needed(&dir) {
                                app.status = e.to_string();
                            }
                        }
                        Effect::ApplyDeletions(eps, trims) => {
                            let tx = tx.clone();
                            let jobs = job_tx.clone();
                            let src = dir.clone();
                            let out = out_dir.clone();
                            let moved_to = moved_to.clone();
                            let reopen_video = reopen_tx.clone();
                            std::thread::spawn(move || {
                                let mut last = Instant::now();
                                let verify = DeleteOptions {
                                    verify: true,
                                    cancel: None,
                                };
                                let r = edit::delete_and_trim(
                                    &src,
                                    &eps,
                                    &trims,
                                    out.as_deref(),
                                    verify,
                                    &mut |p| {
                                        if last.elapsed() > Duration::from_millis(100) {
                                            last = Instant::now();
                                            let _ = tx.send(Msg::DeleteProgress(p));
                                        }
                                    },
                                )
                                .map(|report| report.dir)
                                .map_err(|e| e.to_string());
                                match r.and_then(|target| {
                                    Dataset::open(&target)
                                        .map(|d| (target, d))
                                        .map_err(|e| e.to_string())
                                }) {
                                    Ok((target, d)) => {
                                        let _ = tx.send(Msg::DeleteProgress(1.0));
                                        let _ = tx.send(Msg::CheckDone(check::check(
                                            &target,
                                            CheckOptions::default(),
                                        )));
                                        let d = Arc::new(d);
                                        let _ = jobs.send(Job::Reopen(d.clone()));
                                        let _ = reopen_video.send(d.clone());
                                        let m = metrics::compute_all(&d, &mut |_| {});
                                        let episodes = d.episodes.clone();
                                        if let Ok(mut t) = moved_to.lock() {
                                            *t = Some(target);
                                        }
                                        let _ =
                                            tx.send(Msg::DeleteDone(Ok((eps, trims, episodes))));
                                        let _ =
                                            tx.send(Msg::MetricsDone(m.map_err(|e| e.to_string())));
                                    }
                                    Err(e) => {
                                        let _ = tx.send(Msg::DeleteDone(Err(e)));
                                    }
                                }
                            });
                        }
                    }
                }
            }
        }
        Ok(())
    })();
    drop(guard);
    // The index maps stay on the terminal after the screen closes (notes kept elsewhere need them).
    for line in &app.applied {
        eprintln!("untether: {line}");
    }
    result?;
    Ok(0)
}

/// The review core for an opened dataset.
pub fn new_app(ds: &Dataset, sc: Sidecar, keymap: Keymap, theme: Theme) -> ReviewApp {
    let title = ds
        .root
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| ds.root.display().to_string());
    let mut app = ReviewApp::new(
        title,
        ds.fps(),
        ds.episodes.clone(),
        ds.info.features.as_slice(),
        sc,
        keymap,
        theme,
    );
    app.warnings = ds.warnings.clone();
    app
}

#[cfg(test)]
mod graphics_tests {
    use super::*;

    #[test]
    fn tmux_is_asked_only_with_passthrough_on() {
        assert_eq!(
            graphics_choice("", true, || false),
            GraphicsChoice::Halfblocks
        );
        assert_eq!(
            graphics_choice("auto", true, || true),
            GraphicsChoice::Query
        );
        assert_eq!(
            graphics_choice("", false, || panic!("not in tmux")),
            GraphicsChoice::Query
        );
        assert_eq!(
            graphics_choice("query", true, || panic!("forced")),
            GraphicsChoice::Query
        );
        assert_eq!(
            graphics_choice("halfblocks", false, || false),
            GraphicsChoice::Halfblocks
        );
        assert_eq!(
            graphics_choice("sixel", true, || false),
            GraphicsChoice::Force(ProtocolType::Sixel)
        );
        assert_eq!(
            graphics_choice("kitty", false, || false),
            GraphicsChoice::Force(ProtocolType::Kitty)
        );
        assert_eq!(
            graphics_choice("sixels", false, || false),
            GraphicsChoice::Unknown
        );
    }
}
