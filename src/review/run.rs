//! The edge of `untether review`: terminal, input thread, background workers (check, metrics,
//! episode loading, frame decoding with a cache, the delete rewrite through
//! `dataset::delete_episodes`, verified and under the dataset lock) and the effect executor.
//! All decisions are made in `app::update`; this file only moves data.

use super::app::{update, Effect, Msg, ReviewApp};
use super::view::{self, Images};
use crate::dataset::check::{self, CheckOptions};
use crate::dataset::meta::EpisodeMeta;
use crate::dataset::metrics;
use crate::dataset::read::Dataset;
use crate::dataset::sidecar::Sidecar;
use crate::dataset::video::Frame;
use crate::dataset::{edit, DeleteOptions};
use crate::keymap::action::Key;
use crate::keymap::Keymap;
use crate::ui::run::TerminalGuard;
use crate::ui::Theme;
use crossbeam_channel::{unbounded, Receiver, Sender};
use crossterm::event::{Event, KeyEventKind};
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Decoded frames kept for scrubbing back and forth.
const FRAME_CACHE: usize = 256;

enum Job {
    /// The dataset was rewritten: read the new one from now on.
    Reopen(Arc<Dataset>),
    Episode(EpisodeMeta),
    Frame {
        episode: EpisodeMeta,
        camera: String,
        frame: usize,
    },
}

/// Loads episodes and decodes frames off the UI thread. While the user scrubs, only the newest
/// frame request is decoded; older ones are dropped.
fn spawn_loader(ds: Arc<Dataset>, jobs: Receiver<Job>, tx: Sender<Msg>) {
    std::thread::spawn(move || {
        let mut ds = ds;
        let mut cache: HashMap<(u64, String, usize), Frame> = HashMap::new();
        let mut order: VecDeque<(u64, String, usize)> = VecDeque::new();
        while let Ok(first) = jobs.recv() {
            let mut pending = vec![first];
            pending.extend(jobs.try_iter());
            // Episodes first (all of them, cheap); then only the last frame request.
            let mut last_frame = None;
            for j in pending {
                match j {
                    Job::Reopen(d) => {
                        ds = d;
                        cache.clear();
                        order.clear();
                        last_frame = None;
                    }
                    Job::Episode(ep) => {
                        let result = ds.load_episode(&ep).map_err(|e| e.to_string());
                        let _ = tx.send(Msg::EpisodeLoaded {
                            episode_index: ep.episode_index,
                            result,
                        });
                    }
                    f @ Job::Frame { .. } => last_frame = Some(f),
                }
            }
            if let Some(Job::Frame {
                episode,
                camera,
                frame,
            }) = last_frame
            {
                let key = (episode.episode_index, camera.clone(), frame);
                let result = match cache.get(&key) {
                    Some(f) => Ok(f.clone()),
                    None => {
                        let r = ds.load_frame(&episode, &camera, frame);
                        if let Ok(f) = &r {
                            cache.insert(key.clone(), f.clone());
                            order.push_back(key);
                            while order.len() > FRAME_CACHE {
                                if let Some(old) = order.pop_front() {
                                    cache.remove(&old);
                                }
                            }
                        }
                        r.map_err(|e| e.to_string())
                    }
                };
                let _ = tx.send(Msg::FrameDecoded {
                    episode_index: episode.episode_index,
                    camera,
                    frame,
                    result,
                });
            }
        }
    });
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
    app.warnings.extend(warnings);
    let ds = Arc::new(ds);
    let (tx, rx) = unbounded::<Msg>();
    let (job_tx, job_rx) = unbounded::<Job>();
    spawn_loader(ds.clone(), job_rx, tx.clone());
    spawn_analysis(ds.clone(), tx.clone());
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
    let picker = ratatui_image::picker::Picker::from_query_stdio()
        .unwrap_or_else(|_| ratatui_image::picker::Picker::halfblocks());
    let mut images = Images::new(picker);
    let mut guard = TerminalGuard::enter()?;
    let out_dir = out.map(Path::to_path_buf);
    let mut dir = dir.to_path_buf();
    // Where the dataset lives after a delete that succeeded (`--out`, or in place): set by the delete
    // thread before it sends `DeleteDone(Ok)`, so the loop switches folders only once the new dataset
    // exists. A failed delete leaves the notes (and retries) on the original.
    let moved_to: Arc<std::sync::Mutex<Option<PathBuf>>> = Arc::default();
    let mut last = Instant::now();
    let result: anyhow::Result<()> = (|| {
        while !app.quit {
            guard
                .terminal
                .draw(|f| view::render(f, &app, &mut images))?;
            let mut msgs = Vec::new();
            if let Ok(m) = rx.recv_timeout(Duration::from_millis(33)) {
                msgs.push(m);
                msgs.extend(rx.try_iter());
            }
            let now = Instant::now();
            msgs.push(Msg::Tick {
                dt_s: (now - last).as_secs_f64(),
            });
            last = now;
            for m in msgs {
                if let Msg::DeleteDone(Ok(_)) = &m {
                    if let Some(target) = moved_to.lock().ok().and_then(|mut t| t.take()) {
                        dir = target;
                    }
                }
                for fx in update(&mut app, m) {
                    match fx {
                        Effect::Quit => {}
                        Effect::LoadEpisode(ep) => {
                            let _ = job_tx.send(Job::Episode(ep));
                        }
                        Effect::DecodeFrame {
                            episode,
                            camera,
                            frame,
                        } => {
                            let _ = job_tx.send(Job::Frame {
                                episode,
                                camera,
                                frame,
                            });
                        }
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
