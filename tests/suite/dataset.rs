//! Dataset integration tests: schemas against the datasets the real lerobot 0.6.1 wrote, recording round
//! trips (takes, discards, resume, labels, delete) checked by the real-library validator, delete on a
//! copy of lerobot's golden dataset, crash repair.

use crate::support::{
    copy_dir, golden, lerobot_py as py, untether_cmd as untether,
    validate_with_lerobot as validate, Script,
};
use std::path::Path;
use std::sync::Arc;
use untether::dataset::columns::read_batches;
use untether::dataset::load::{read_episodes, tasks_in_order};
use untether::dataset::meta::Info;
use untether::dataset::sidecar::EpisodeLabel;
use untether::dataset::{delete_episodes, DeleteOptions};
use untether::recorder::{Recorder, RecorderConfig};
use untether::robot::CameraFrame;
use untether::runtime::{RecorderCommand, RecorderSink, TickRecord};

const W: u32 = 128;
const H: u32 = 96;

/// A frame whose 8x8 block means differ from its neighbours' (the validator matches frames that way).
fn frame(cam: usize, k: u64) -> Arc<CameraFrame> {
    let mut rgb = vec![0u8; (W * H * 3) as usize];
    let band = (k as u32 * 8) % W;
    for y in 0..H {
        for x in 0..W {
            let i = ((y * W + x) * 3) as usize;
            let on = x >= band && x < band + 8;
            rgb[i] = if on { 250 } else { (x * 3 / 2) as u8 };
            rgb[i + 1] = ((y * 2) as u8).wrapping_add((cam * 60) as u8);
            rgb[i + 2] = ((k * 13) % 200) as u8;
        }
    }
    Arc::new(CameraFrame {
        camera: format!("cam{cam}"),
        width: W,
        height: H,
        rgb: Arc::new(rgb),
        stamp: k as f64 / 50.0,
        seq: k,
    })
}

fn tick(k: u64) -> TickRecord {
    let s = |o: f32| {
        std::array::from_fn::<f32, 14, _>(|j| (k as f32 * 0.01 + j as f32 * 0.1 + o).sin())
    };
    TickRecord {
        t: k as f64 / 50.0,
        tick: k,
        state: s(0.0),
        velocity: s(1.0),
        effort: s(2.0),
        action: s(3.0),
        base_cmd: [0.1 * (k % 7) as f32, -0.05],
        base_odom: [0.09 * (k % 7) as f32, -0.04],
        robot_stale: false,
        teleop: std::array::from_fn(|j| ((k + j as u64) % 5) as f32 * 0.25),
        frames: (0..3).map(|c| frame(c, k)).collect(),
    }
}

fn config(dir: &Path, task: &str) -> RecorderConfig {
    let cams = ["cam_high", "cam_left_wrist", "cam_right_wrist"];
    RecorderConfig::new(
        dir,
        cams.iter().map(|c| (c.to_string(), W, H)).collect(),
        task,
    )
}

/// Record a take of `n` frames starting at tick `k0`.
fn take(rec: &mut Recorder, task: &str, k0: u64, n: u64) {
    rec.send(RecorderCommand::Start { task: task.into() });
    for k in k0..k0 + n {
        // Faster than real time, but never past the bounded queue (the sink drops rather than blocks).
        while rec.snapshot().encode_lag_frames > 10 {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        rec.send(RecorderCommand::Frame(Box::new(tick(k))));
    }
    rec.send(RecorderCommand::Stop);
}

/// Waits until the recorder has saved `episodes` episodes and is idle (a deadline, not a count of
/// polls: encoding three cameras takes much longer on a busy machine).
fn wait_saved(rec: &Recorder, episodes: usize) {
    let t0 = std::time::Instant::now();
    loop {
        let s = rec.snapshot();
        if s.episodes.len() == episodes && !s.active {
            return;
        }
        assert!(
            t0.elapsed().as_secs() < 120,
            "recorder did not reach {episodes} episodes: {s:?}"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

fn schema_of(path: &Path) -> Vec<(String, String)> {
    let code = format!(
        "import pyarrow.parquet as pq\ns=pq.read_schema({:?})\nfor f in s: print(f.name+'\\t'+str(f.type))",
        path.display().to_string()
    );
    py(&code)
        .lines()
        .filter_map(|l| l.split_once('\t'))
        .map(|(a, b)| (a.into(), b.into()))
        .collect()
}

#[test]
fn recording_round_trip_with_discards_resume_labels_and_delete() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("tubes");

    // Session 1: three takes, one discarded mid-take, the last one discarded after stopping.
    let (mut rec, report) =
        Recorder::start(config(&dir, "pick up the tube from the rack")).unwrap();
    assert!(report.is_empty());
    take(&mut rec, "", 0, 40);
    wait_saved(&rec, 1);
    rec.send(RecorderCommand::Start {
        task: String::new(),
    });
    for k in 0..15 {
        rec.send(RecorderCommand::Frame(Box::new(tick(k))));
    }
    rec.send(RecorderCommand::Discard);
    take(&mut rec, "place the tube in the holder", 100, 33);
    wait_saved(&rec, 2);
    take(&mut rec, "", 200, 21);
    wait_saved(&rec, 3);
    rec.send(RecorderCommand::Discard); // the last saved episode, in place
    wait_saved(&rec, 2);
    rec.send(RecorderCommand::Label {
        episode: 1,
        label: EpisodeLabel::Failure,
    });
    let stats = rec.finish();
    assert_eq!(stats.dropped_frames, 0);
    assert_eq!(stats.saved, 3);
    let info = Info::load(&dir).unwrap();
    assert_eq!(
        (info.total_episodes, info.total_frames, info.total_tasks),
        (2, 73, 2)
    );

    // Session 2 resumes the folder: one more take lands in the same files.
    let (mut rec, _) = Recorder::start(config(&dir, "pick up the tube from the rack")).unwrap();
    assert_eq!(rec.snapshot().episodes.len(), 2);
    assert_eq!(rec.snapshot().episodes[1].label, "failure");
    take(&mut rec, "", 300, 27);
    wait_saved(&rec, 3);
    rec.send(RecorderCommand::Discard);
    wait_saved(&rec, 2);
    take(&mut rec, "", 400, 26);
    wait_saved(&rec, 3);
    drop(rec);
    let info = Info::load(&dir).unwrap();
    assert_eq!((info.total_episodes, info.total_frames), (3, 99));
    let eps = read_episodes(&dir, &info).unwrap();
    assert!(eps.iter().all(|e| (e.data_chunk, e.data_file) == (0, 0)));
    assert_eq!(
        eps[2]
            .video("observation.images.cam_high")
            .unwrap()
            .from_timestamp,
        73.0 / 50.0
    );
    assert_eq!(
        tasks_in_order(&dir).unwrap(),
        vec![
            "pick up the tube from the rack",
            "place the tube in the holder"
        ]
    );
    // One row group per episode.
    let rg = py(&format!(
        "import pyarrow.parquet as pq;m=pq.ParquetFile({:?}).metadata;print([m.row_group(i).num_rows for i in range(m.num_row_groups)])",
        dir.join("data/chunk-000/file-000.parquet").display().to_string()
    ));
    assert_eq!(rg.trim(), "[40, 33, 26]");
    validate(&dir);

    // Delete the middle episode in place: the mixed video files are cut, labels follow their episodes.
    let mut seen = Vec::new();
    let r = delete_episodes(&dir, &[1], None, DeleteOptions::default(), &mut |p| {
        seen.push(p)
    })
    .unwrap();
    assert_eq!(
        (r.episodes, r.frames, r.cut_files, r.reencoded_files),
        (2, 66, 3, 0)
    );
    assert_eq!(seen.last(), Some(&1.0));
    let info = Info::load(&dir).unwrap();
    assert_eq!(
        (info.total_episodes, info.total_frames, info.total_tasks),
        (2, 66, 1)
    );
    // Then the after-session transcode to lerobot's AV1 settings.
    let n = untether::dataset::video::transcode_dataset(&dir, &mut |_| {}).unwrap();
    assert_eq!(n, 3);
    let info = Info::load(&dir).unwrap();
    let cam = info
        .features
        .get("observation.images.cam_left_wrist")
        .unwrap();
    assert_eq!(cam.info.as_ref().unwrap()["video.codec"], "av1");
    validate(&dir);
}

#[test]
fn our_schemas_match_the_golden_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("schema");
    let (mut rec, _) = Recorder::start(config(&dir, "pick up the tube from the rack")).unwrap();
    take(&mut rec, "", 0, 5);
    drop(rec);
    let g = golden("golden");
    let ours = schema_of(&dir.join("data/chunk-000/file-000.parquet"));
    let theirs = schema_of(&g.join("data/chunk-000/file-000.parquet"));
    for (name, ty) in &theirs {
        if name == "observation.velocity" {
            // lerobot's golden has a [2] velocity; ours is [14] per SPEC §4 — same type family.
            assert_eq!(ty, "fixed_size_list<element: float>[2]");
            continue;
        }
        let mine = ours
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no column {name}"));
        assert_eq!(&mine.1, ty, "column {name}");
    }
    assert_eq!(
        ours.iter()
            .find(|(n, _)| n == "observation.velocity")
            .unwrap()
            .1,
        "fixed_size_list<element: float>[14]"
    );
    let tasks_ours = schema_of(&dir.join("meta/tasks.parquet"));
    assert_eq!(tasks_ours, schema_of(&g.join("meta/tasks.parquet")));
    // Episodes: every golden column kind exists with the same type (ours has more cameras/features).
    let ep_ours = schema_of(&dir.join("meta/episodes/chunk-000/file-000.parquet"));
    let ep_theirs = schema_of(&g.join("meta/episodes/chunk-000/file-000.parquet"));
    for (name, ty) in &ep_theirs {
        if name.contains("observation.velocity") {
            continue;
        }
        let mine = ep_ours
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no episodes column {name}"));
        assert_eq!(&mine.1, ty, "episodes column {name}");
    }
    // Schema metadata: huggingface on data files, pandas index on tasks.
    let md = py(&format!(
        "import pyarrow.parquet as pq,json\nd=pq.read_schema({:?}).metadata\nt=pq.read_schema({:?}).metadata\n\
         h=json.loads(d[b'huggingface'])\nprint(h['info']['features']['observation.state'])\nprint(json.loads(t[b'pandas'])['index_columns'])",
        dir.join("data/chunk-000/file-000.parquet").display().to_string(),
        dir.join("meta/tasks.parquet").display().to_string()
    ));
    assert!(
        md.contains(
            "{'feature': {'dtype': 'float32', '_type': 'Value'}, 'length': 14, '_type': 'List'}"
        ),
        "{md}"
    );
    assert!(md.contains("['task']"), "{md}");
    // info.json: the same keys as lerobot's, the same keys per video feature info block.
    let ours: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("meta/info.json")).unwrap())
            .unwrap();
    let theirs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(g.join("meta/info.json")).unwrap()).unwrap();
    let keys = |v: &serde_json::Value| {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(keys(&ours), keys(&theirs));
    assert_eq!(
        keys(&ours["features"]["observation.images.cam_high"]["info"]),
        keys(&theirs["features"]["observation.images.cam_high"]["info"])
    );
    assert_eq!(
        ours["features"]["observation.images.cam_high"]["info"]["video.codec"],
        "h264"
    );
    assert_eq!(
        ours["features"]["observation.state"]["names"],
        theirs["features"]["observation.state"]["names"]
    );
    // stats.json: ten statistics per feature, cameras (3,1,1) in [0,1].
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("meta/stats.json")).unwrap())
            .unwrap();
    for (k, v) in st.as_object().unwrap() {
        assert_eq!(keys(v), keys(&theirs_stats()["observation.state"]), "{k}");
    }
    let cam = &st["observation.images.cam_high"]["mean"];
    assert_eq!(cam.as_array().unwrap().len(), 3);
    assert!(cam[0][0][0].as_f64().unwrap() > 0.0 && cam[0][0][0].as_f64().unwrap() < 1.0);
    let rows = read_batches(&dir.join("data/chunk-000/file-000.parquet")).unwrap();
    assert_eq!(rows[0].num_rows(), 5);
}

fn theirs_stats() -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(golden("golden").join("meta/stats.json")).unwrap(),
    )
    .unwrap()
}

#[test]
fn delete_from_a_copy_of_lerobots_golden_dataset() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let out = tmp.path().join("golden-without-1");
    let r = delete_episodes(
        &src,
        &[1],
        Some(&out),
        DeleteOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(
        (r.episodes, r.frames, r.cut_files, r.reencoded_files),
        (2, 50, 1, 0)
    );
    // The original is untouched (apart from untether's lock folder).
    assert_eq!(Info::load(&src).unwrap().total_episodes, 3);
    let info = Info::load(&out).unwrap();
    assert_eq!((info.total_episodes, info.total_frames), (2, 50));
    assert_eq!(
        info.features
            .get("observation.images.cam_high")
            .unwrap()
            .info
            .as_ref()
            .unwrap()["video.codec"],
        "av1"
    );
    validate(&out);
}

/// A realtime headless recording killed with SIGKILL mid-take: the next start repairs the dataset to its
/// last complete episode and says so; one more take; the real loader validates it; the CLI tools work.
#[test]
fn kill_9_mid_take_then_restart_repairs_and_records() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("killed");
    let s1 = tmp.path().join("s1.jsonl");
    Script::new()
        .tap(0.1, "circle", 0.05)
        .axis(0.3, "left_y", 0.6)
        .tap(1.1, "circle", 0.05)
        .tap(1.5, "circle", 0.05)
        .end(60.0)
        .write(&s1);
    let mut child = untether()
        .args([
            "teleop",
            "--headless",
            "--realtime",
            "--task",
            "pick up the tube",
            "--script",
        ])
        .arg(&s1)
        .arg("--dataset")
        .arg(&dir)
        .env("XDG_DATA_HOME", tmp.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the first episode is saved and the second take has been streaming for a while.
    let take = dir.join(".untether/take/cam_high.mp4");
    let t0 = std::time::Instant::now();
    loop {
        let saved = Info::load(&dir)
            .map(|i| i.total_episodes == 1)
            .unwrap_or(false);
        let streaming = std::fs::metadata(&take)
            .map(|m| m.len() > 20_000)
            .unwrap_or(false);
        if saved && streaming {
            break;
        }
        assert!(
            t0.elapsed().as_secs() < 120,
            "the session never reached the second take"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(500));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    assert!(
        dir.join(".untether/take").exists(),
        "the kill should leave the unfinished take behind"
    );
    // The take's and the warm encoders' ffmpegs (their own process group) see their stdin close and
    // end by themselves: none outlives the kill for long.
    crate::support::wait_until(
        "the orphaned encoders to end",
        std::time::Duration::from_secs(60),
        std::time::Duration::from_millis(20),
        || {
            crate::support::open_files_under(&dir)
                .is_empty()
                .then_some(())
        },
    );

    let s2 = tmp.path().join("s2.jsonl");
    Script::new()
        .tap(0.1, "circle", 0.05)
        .tap(0.9, "circle", 0.05)
        .end(1.2)
        .write(&s2);
    let out = untether()
        .args(["teleop", "--headless", "--realtime", "--script"])
        .arg(&s2)
        .arg("--dataset")
        .arg(&dir)
        .env("XDG_DATA_HOME", tmp.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("repaired after an unclean exit"),
        "{stderr}"
    );
    assert!(
        stderr.contains("dropped the take that was being recorded"),
        "{stderr}"
    );
    assert!(!dir.join(".untether/take").exists());
    assert!(!dir.join(".untether/warm").exists());
    let info = Info::load(&dir).unwrap();
    assert_eq!(info.total_episodes, 2);
    validate(&dir);

    // The CLI: info as JSON, delete into a new folder (the original stays).
    let out = untether()
        .args(["dataset", "info", "--json"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success());
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["episodes"], 2);
    assert_eq!(j["episode_list"][0]["tasks"][0], "pick up the tube");
    let out_dir = tmp.path().join("first-only");
    let out = untether()
        .args(["dataset", "delete", "--episodes", "1", "--out"])
        .arg(&out_dir)
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(Info::load(&out_dir).unwrap().total_episodes, 1);
    assert_eq!(Info::load(&dir).unwrap().total_episodes, 2);
    let bad = untether()
        .args(["dataset", "delete", "--episodes", "7"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("no episode 7"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
    // Spaces around the commas are fine (the reliability report's D15); a non-number is named.
    let spaced = tmp.path().join("spaced");
    let out = untether()
        .args(["dataset", "delete", "--episodes", " 1 , x"])
        .arg("--out")
        .arg(&spaced)
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("\"x\" in the episode list"), "{err}");
    let out = untether()
        .args(["dataset", "delete", "--episodes", " 1 "])
        .arg("--out")
        .arg(&spaced)
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(Info::load(&spaced).unwrap().total_episodes, 1);
}

/// The console's recorder and `untether review` keep one notes file (`.untether/episodes.json`, one
/// type): a label set while recording shows in review; a label and decision set in review show in the
/// console's episode list.
#[test]
fn console_and_review_share_one_notes_file() {
    use untether::dataset::read::Dataset;
    use untether::dataset::sidecar::{Decision, EpisodeFlag, Sidecar};
    use untether::keymap::action::Key;
    use untether::keymap::Keymap;
    use untether::review::{update, Effect, Msg};
    use untether::ui::Theme;

    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("notes");
    let (mut rec, _) = Recorder::start(config(&dir, "pick up the tube from the rack")).unwrap();
    take(&mut rec, "", 0, 12);
    wait_saved(&rec, 1);
    take(&mut rec, "", 100, 12);
    wait_saved(&rec, 2);
    rec.send(RecorderCommand::Label {
        episode: 0,
        label: EpisodeLabel::Success,
    });
    rec.finish();

    // Review reads the recorder's label through its own loader.
    let ds = Dataset::open(&dir).unwrap();
    let sc = Sidecar::load(&dir).unwrap();
    let mut app = untether::review::run::new_app(&ds, sc, Keymap::default_keymap(), Theme::dark());
    assert_eq!(app.sidecar.get(0).unwrap().label, "success");

    // Review labels and marks episode 1; its executor saves the same file.
    let mut press = |k: &str| update(&mut app, Msg::Key(Key::parse(k).unwrap()));
    press("j");
    press("f");
    let fx = press("d");
    let Some(Effect::SaveSidecar(s)) = fx.first() else {
        panic!("{fx:?}")
    };
    s.save_if_needed(&dir).unwrap();
    assert!(!Sidecar::legacy_review_path(&dir).exists());

    let (rec, _) = Recorder::start(config(&dir, "pick up the tube from the rack")).unwrap();
    let rows = rec.snapshot().episodes;
    assert_eq!(rows[0].label, "success");
    assert_eq!(rows[1].label, "failure");
    assert!(
        rows[1].flags.contains(&EpisodeFlag::MarkedForDeletion),
        "{:?}",
        rows[1].flags
    );
    drop(rec);
    let notes = Sidecar::load(&dir).unwrap();
    assert_eq!(notes.get(1).unwrap().decision, Some(Decision::Delete));
    assert!(
        notes.get(1).unwrap().rate_hz.is_some(),
        "the recorder's rate is kept"
    );
}

#[test]
fn frames_recorded_while_the_robot_is_stale_are_marked_and_the_episode_flagged() {
    use untether::dataset::sidecar::{EpisodeFlag, Sidecar};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("stale");
    let (mut rec, _) = Recorder::start(config(&dir, "stack the cups")).unwrap();
    // Episode 0: frames 5..9 and 14 recorded while the robot was stale. Episode 1: all fresh.
    rec.send(RecorderCommand::Start { task: "".into() });
    for k in 0..20u64 {
        let mut t = tick(k);
        t.robot_stale = (5..9).contains(&k) || k == 14;
        rec.send(RecorderCommand::Frame(Box::new(t)));
    }
    rec.send(RecorderCommand::Stop);
    wait_saved(&rec, 1);
    take(&mut rec, "", 100, 10);
    wait_saved(&rec, 2);
    rec.finish();
    let notes = Sidecar::load(&dir).unwrap();
    let e0 = notes.get(0).unwrap();
    assert!(e0.flags.contains(&EpisodeFlag::RobotStale), "{e0:?}");
    assert_eq!(e0.stale_frames, vec![[5, 9], [14, 15]]);
    let e1 = notes.get(1).unwrap();
    assert!(!e1.flags.contains(&EpisodeFlag::RobotStale) && e1.stale_frames.is_empty());
    // The flagged dataset still loads with the real lerobot.
    validate(&dir);
}

/// A warm encoder (the next take's, started ahead) that died while it waited — ffmpeg crashed or was
/// killed — is noticed at the take's start and replaced by one started then, with a message; the
/// take is saved whole, the other cameras use theirs, and no warm file outlives the session.
#[test]
fn a_warm_encoder_that_died_is_replaced_at_the_take_start() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("warm");
    let mut cfg = config(&dir, "pick up the tube");
    cfg.warm_encoders = true;
    let (mut rec, _) = Recorder::start(cfg).unwrap();
    let warm = dir.join(".untether/warm");
    // The warm ffmpegs hold their files (their stdout) open from the start.
    let pid = crate::support::wait_until(
        "the three warm encoders",
        std::time::Duration::from_secs(60),
        std::time::Duration::from_millis(10),
        || {
            let open = crate::support::open_files_under(&warm);
            (open.len() >= 3).then(|| {
                open.iter()
                    .find(|(_, f)| f.ends_with("cam_high.mp4"))
                    .map(|(p, _)| *p)
            })?
        },
    );
    // SAFETY: kill(2) on the warm ffmpeg (a child of this process); no memory is involved.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    crate::support::wait_until(
        "the killed encoder to exit",
        std::time::Duration::from_secs(30),
        std::time::Duration::from_millis(5),
        || {
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            let state = stat.rsplit_once(") ").map(|x| x.1).unwrap_or("Z");
            state.starts_with('Z').then_some(())
        },
    );
    take(&mut rec, "", 0, 60);
    wait_saved(&rec, 1);
    let notes: Vec<String> = rec.take_notices().into_iter().map(|n| n.text).collect();
    let replaced: Vec<&String> = notes
        .iter()
        .filter(|t| t.contains("the encoder made ready for this take"))
        .collect();
    assert_eq!(replaced.len(), 1, "{notes:#?}");
    assert!(
        replaced[0].contains("camera cam_high") && replaced[0].contains("ffmpeg had exited"),
        "{notes:#?}"
    );
    assert!(
        notes
            .iter()
            .any(|t| t.contains("episode 0 saved: 60 frames")),
        "{notes:#?}"
    );
    rec.finish();
    assert!(!warm.exists(), "the warm folder outlived the session");
    assert!(crate::support::open_files_under(&dir).is_empty());
    let info = Info::load(&dir).unwrap();
    assert_eq!((info.total_episodes, info.total_frames), (1, 60));
    validate(&dir);
}
