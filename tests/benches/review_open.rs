//! Review speed on a 55-minute dataset (330 episodes × 500 frames = 165,000 frames at 50 Hz,
//! 3 cameras): time to the episode list (open + first table draw), metrics for the whole
//! dataset, and the full check. The dataset is generated once (LeRobot v3.0 layout, as lerobot
//! writes it: one row group per episode, snappy, per-episode stats, pandas task index; small
//! 64x48 H.264 videos with every frame) and kept in `$UNTETHER_BENCH_DIR` (default
//! `/tmp/untether-bench/aloha_55min`). `tests/crosscheck/lerobot_delete.py` times the real
//! lerobot's delete_episodes on the same folder.
//!
//! Run: `cargo bench --bench review_open` (add `-- --gen-only` to just build the dataset).

use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::{
    ArrayRef, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use serde_json::json;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
use untether::dataset::read::Dataset;
use untether::keymap::action::Key;
use untether::review::app::{update, Effect, Msg, ReviewApp};
use untether::review::video::{self, VideoService, Want};

const FPS: usize = 50;
/// What the generator builds.
struct Shape {
    name: &'static str,
    episodes: usize,
    frames: usize,
    width: usize,
    height: usize,
}
/// The 55-minute dataset (small frames: the data, not the pixels, is what it measures).
const ALOHA_55MIN: Shape = Shape {
    name: "aloha_55min",
    episodes: 330,
    frames: 500,
    width: 64,
    height: 48,
};
/// The triage dataset of issue 15: 500 episodes of 2 s, 3 cameras at ALOHA's 640x480.
const TRIAGE_500: Shape = Shape {
    name: "triage_500",
    episodes: 500,
    frames: 100,
    width: 640,
    height: 480,
};
static SHAPE: std::sync::OnceLock<&'static Shape> = std::sync::OnceLock::new();
/// The dataset this run uses (`--triage` picks `TRIAGE_500`).
fn sh() -> &'static Shape {
    SHAPE.get_or_init(|| {
        if std::env::args().any(|a| a == "--triage") {
            &TRIAGE_500
        } else {
            &ALOHA_55MIN
        }
    })
}
const CAMERAS: [&str; 3] = [
    "observation.images.cam_high",
    "observation.images.cam_left_wrist",
    "observation.images.cam_right_wrist",
];
/// The joint names every recorded dataset carries (the recorder's, from the arm model).
fn names() -> Vec<String> {
    untether::recorder::features::joint_names(&untether::kinematics::ArmModel::vx300s())
}

fn fsl(values: Vec<f32>, n: i32) -> ArrayRef {
    let field = Arc::new(Field::new("element", DataType::Float32, true));
    Arc::new(
        FixedSizeListArray::try_new(field, n, Arc::new(Float32Array::from(values)), None)
            .expect("valid list"),
    )
}

/// min, max, mean, std (population), count, q01..q99 of `dim` columns of `rows` rows.
fn stats(values: &[f64], dim: usize) -> [Vec<f64>; 10] {
    let n = values.len() / dim;
    let mut out: [Vec<f64>; 10] = Default::default();
    for d in 0..dim {
        let mut col: Vec<f64> = (0..n).map(|r| values[r * dim + d]).collect();
        let mean = col.iter().sum::<f64>() / n as f64;
        let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        col.sort_by(f64::total_cmp);
        let q = |p: f64| col[((n - 1) as f64 * p).round() as usize];
        out[0].push(col[0]);
        out[1].push(col[n - 1]);
        out[2].push(mean);
        out[3].push(var.sqrt());
        out[4].push(n as f64);
        for (i, p) in [0.01, 0.10, 0.50, 0.90, 0.99].iter().enumerate() {
            out[5 + i].push(q(*p));
        }
    }
    out
}

const STAT_NAMES: [&str; 10] = [
    "min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99",
];

fn stats_json(s: &[Vec<f64>; 10]) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for (i, name) in STAT_NAMES.iter().enumerate() {
        let v = if *name == "count" {
            json!([s[4][0] as i64])
        } else {
            json!(s[i])
        };
        m.insert(name.to_string(), v);
    }
    serde_json::Value::Object(m)
}

fn camera_stats() -> serde_json::Value {
    let c = |v: f64| json!([[[v]], [[v]], [[v]]]);
    json!({"min": c(0.0), "max": c(1.0), "mean": c(0.5), "std": c(0.25), "count": [sh().frames as i64],
           "q01": c(0.01), "q10": c(0.1), "q50": c(0.5), "q90": c(0.9), "q99": c(0.99)})
}

/// The state of episode `e` at frame `f`: smooth joint motion with an idle start, a few
/// episodes much longer/idler/jerkier so the metrics have something to flag.
fn state(e: usize, f: usize) -> [f32; 14] {
    let t = f as f64 / FPS as f64;
    let idle = if e % 37 == 5 { 8.0 } else { 0.6 };
    let tm = (t - idle).max(0.0);
    let mut s = [0f32; 14];
    for (k, v) in s.iter_mut().enumerate() {
        let w = 0.3 + 0.07 * k as f64 + 0.01 * (e % 11) as f64;
        let mut x = 0.4 * (w * tm).sin() + 0.05 * k as f64;
        if e % 53 == 7 {
            x += 0.02 * ((f * 7919 + k * 104729) % 97) as f64 / 97.0; // jitter
        }
        *v = x as f32;
    }
    s
}

fn write_parquet(path: &Path, batches: &[RecordBatch], metadata: HashMap<String, String>) {
    let schema = Arc::new(batches[0].schema().as_ref().clone().with_metadata(metadata));
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_max_row_group_row_count(Some(1 << 20))
        .build();
    std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
    let f = std::fs::File::create(path).expect("create");
    let mut w = ArrowWriter::try_new(f, schema.clone(), Some(props)).expect("writer");
    for b in batches {
        w.write(&b.clone().with_schema(schema.clone()).expect("schema"))
            .expect("write");
        w.flush().expect("row group per batch");
    }
    w.close().expect("close");
}

fn generate(dir: &Path) {
    let t0 = Instant::now();
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir.join("meta")).expect("mkdir");
    let task = "pick up the tube from the rack";
    // Data: one row group per episode.
    let mut batches = Vec::new();
    let mut ep_stats: Vec<HashMap<&str, [Vec<f64>; 10]>> = Vec::new();
    let mut all: HashMap<&str, Vec<f64>> = HashMap::new();
    for e in 0..sh().episodes {
        let mut st = Vec::with_capacity(sh().frames * 14);
        let mut ac = Vec::with_capacity(sh().frames * 14);
        let mut ve = Vec::with_capacity(sh().frames * 2);
        for f in 0..sh().frames {
            st.extend(state(e, f));
            ac.extend(state(e, (f + 4).min(sh().frames - 1)));
            ve.extend([0.05 * (f as f32 * 0.01).sin(), 0.0]);
        }
        let ts: Vec<f32> = (0..sh().frames)
            .map(|f| (f as f64 / FPS as f64) as f32)
            .collect();
        let fi: Vec<i64> = (0..sh().frames as i64).collect();
        let ei = vec![e as i64; sh().frames];
        let gi: Vec<i64> = (0..sh().frames)
            .map(|f| (e * sh().frames + f) as i64)
            .collect();
        let ti = vec![0i64; sh().frames];
        let mut s = HashMap::new();
        let cols: [(&str, Vec<f64>, usize); 8] = [
            (
                "observation.state",
                st.iter().map(|&x| x as f64).collect(),
                14,
            ),
            ("action", ac.iter().map(|&x| x as f64).collect(), 14),
            (
                "observation.velocity",
                ve.iter().map(|&x| x as f64).collect(),
                2,
            ),
            ("timestamp", ts.iter().map(|&x| x as f64).collect(), 1),
            ("frame_index", fi.iter().map(|&x| x as f64).collect(), 1),
            ("episode_index", ei.iter().map(|&x| x as f64).collect(), 1),
            ("index", gi.iter().map(|&x| x as f64).collect(), 1),
            ("task_index", ti.iter().map(|&x| x as f64).collect(), 1),
        ];
        for (k, v, d) in cols {
            s.insert(k, stats(&v, d));
            all.entry(k).or_default().extend(v);
        }
        ep_stats.push(s);
        let schema = Arc::new(Schema::new(vec![
            Field::new(
                "observation.state",
                fsl(vec![], 14).data_type().clone(),
                true,
            ),
            Field::new("action", fsl(vec![], 14).data_type().clone(), true),
            Field::new(
                "observation.velocity",
                fsl(vec![], 2).data_type().clone(),
                true,
            ),
            Field::new("timestamp", DataType::Float32, true),
            Field::new("frame_index", DataType::Int64, true),
            Field::new("episode_index", DataType::Int64, true),
            Field::new("index", DataType::Int64, true),
            Field::new("task_index", DataType::Int64, true),
        ]));
        batches.push(
            RecordBatch::try_new(
                schema,
                vec![
                    fsl(st, 14),
                    fsl(ac, 14),
                    fsl(ve, 2),
                    Arc::new(Float32Array::from(ts)),
                    Arc::new(Int64Array::from(fi)),
                    Arc::new(Int64Array::from(ei)),
                    Arc::new(Int64Array::from(gi)),
                    Arc::new(Int64Array::from(ti)),
                ],
            )
            .expect("batch"),
        );
    }
    let hf = json!({"info": {"features": {
        "observation.state": {"feature": {"dtype": "float32", "_type": "Value"}, "length": 14, "_type": "List"},
        "action": {"feature": {"dtype": "float32", "_type": "Value"}, "length": 14, "_type": "List"},
        "observation.velocity": {"feature": {"dtype": "float32", "_type": "Value"}, "length": 2, "_type": "List"},
        "timestamp": {"dtype": "float32", "_type": "Value"}, "frame_index": {"dtype": "int64", "_type": "Value"},
        "episode_index": {"dtype": "int64", "_type": "Value"}, "index": {"dtype": "int64", "_type": "Value"},
        "task_index": {"dtype": "int64", "_type": "Value"}}}});
    write_parquet(
        &dir.join("data/chunk-000/file-000.parquet"),
        &batches,
        HashMap::from([("huggingface".to_string(), hf.to_string())]),
    );

    // Tasks, with pandas' index metadata.
    let pandas = r#"{"index_columns": ["task"], "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}], "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null}, {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}], "attributes": {}, "creator": {"library": "pyarrow", "version": "26.0.1"}, "pandas_version": "2.3.3"}"#;
    let tasks = RecordBatch::try_from_iter(vec![
        (
            "task_index",
            Arc::new(Int64Array::from(vec![0i64])) as ArrayRef,
        ),
        ("task", Arc::new(StringArray::from(vec![task])) as ArrayRef),
    ])
    .expect("tasks");
    write_parquet(
        &dir.join("meta/tasks.parquet"),
        &[tasks],
        HashMap::from([("pandas".to_string(), pandas.to_string())]),
    );

    // Episodes metadata with per-episode stats.
    let mut cols: Vec<(String, ArrayRef)> = Vec::new();
    let ints = |f: &dyn Fn(usize) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from(
            (0..sh().episodes).map(f).collect::<Vec<_>>(),
        ))
    };
    let floats = |f: &dyn Fn(usize) -> f64| -> ArrayRef {
        Arc::new(Float64Array::from(
            (0..sh().episodes).map(f).collect::<Vec<_>>(),
        ))
    };
    cols.push(("episode_index".into(), ints(&|e| e as i64)));
    let mut tb = ListBuilder::new(StringBuilder::new());
    for _ in 0..sh().episodes {
        tb.values().append_value(task);
        tb.append(true);
    }
    cols.push(("tasks".into(), Arc::new(tb.finish())));
    cols.push(("length".into(), ints(&|_| sh().frames as i64)));
    cols.push(("data/chunk_index".into(), ints(&|_| 0)));
    cols.push(("data/file_index".into(), ints(&|_| 0)));
    cols.push((
        "dataset_from_index".into(),
        ints(&|e| (e * sh().frames) as i64),
    ));
    cols.push((
        "dataset_to_index".into(),
        ints(&|e| ((e + 1) * sh().frames) as i64),
    ));
    for cam in CAMERAS {
        cols.push((format!("videos/{cam}/chunk_index"), ints(&|_| 0)));
        cols.push((format!("videos/{cam}/file_index"), ints(&|_| 0)));
        cols.push((
            format!("videos/{cam}/from_timestamp"),
            floats(&|e| (e * sh().frames) as f64 / FPS as f64),
        ));
        cols.push((
            format!("videos/{cam}/to_timestamp"),
            floats(&|e| ((e + 1) * sh().frames) as f64 / FPS as f64),
        ));
    }
    let numeric = [
        "observation.state",
        "action",
        "observation.velocity",
        "timestamp",
        "frame_index",
        "episode_index",
        "index",
        "task_index",
    ];
    for key in numeric {
        for (i, name) in STAT_NAMES.iter().enumerate() {
            if *name == "count" {
                let mut b = ListBuilder::new(Int64Builder::new());
                for s in &ep_stats {
                    b.values().append_value(s[key][4][0] as i64);
                    b.append(true);
                }
                cols.push((format!("stats/{key}/count"), Arc::new(b.finish())));
            } else {
                let mut b = ListBuilder::new(Float64Builder::new());
                for s in &ep_stats {
                    b.values().append_slice(&s[key][i]);
                    b.append(true);
                }
                cols.push((format!("stats/{key}/{name}"), Arc::new(b.finish())));
            }
        }
    }
    for cam in CAMERAS {
        for (i, name) in STAT_NAMES.iter().enumerate() {
            if *name == "count" {
                let mut b = ListBuilder::new(Int64Builder::new());
                for _ in 0..sh().episodes {
                    b.values().append_value(sh().frames as i64);
                    b.append(true);
                }
                cols.push((format!("stats/{cam}/count"), Arc::new(b.finish())));
                continue;
            }
            let v = [0.0, 1.0, 0.5, 0.25, 0.0, 0.01, 0.1, 0.5, 0.9, 0.99][i];
            let mut b = ListBuilder::new(ListBuilder::new(ListBuilder::new(Float64Builder::new())));
            for _ in 0..sh().episodes {
                for _ in 0..3 {
                    b.values().values().values().append_value(v);
                    b.values().values().append(true);
                    b.values().append(true);
                }
                b.append(true);
            }
            cols.push((format!("stats/{cam}/{name}"), Arc::new(b.finish())));
        }
    }
    cols.push(("meta/episodes/chunk_index".into(), ints(&|_| 0)));
    cols.push(("meta/episodes/file_index".into(), ints(&|_| 0)));
    let eps = RecordBatch::try_from_iter(cols).expect("episodes");
    write_parquet(
        &dir.join("meta/episodes/chunk-000/file-000.parquet"),
        &[eps],
        HashMap::new(),
    );

    // stats.json pooled over everything.
    let mut stats_all = serde_json::Map::new();
    for key in numeric {
        let dim = match key {
            "observation.state" | "action" => 14,
            "observation.velocity" => 2,
            _ => 1,
        };
        stats_all.insert(key.into(), stats_json(&stats(&all[key], dim)));
    }
    for cam in CAMERAS {
        let mut c = camera_stats();
        c["count"] = json!([(sh().episodes * sh().frames) as i64]);
        stats_all.insert(cam.into(), c);
    }
    std::fs::write(
        dir.join("meta/stats.json"),
        serde_json::to_string_pretty(&stats_all).expect("json"),
    )
    .expect("stats");

    // info.json
    let vec_feat = |n: usize, names: serde_json::Value| json!({"dtype": "float32", "shape": [n], "names": names});
    let mut features = serde_json::Map::new();
    features.insert("observation.state".into(), vec_feat(14, json!(names())));
    features.insert("action".into(), vec_feat(14, json!(names())));
    features.insert(
        "observation.velocity".into(),
        vec_feat(2, json!(["vx", "wz"])),
    );
    for cam in CAMERAS {
        features.insert(cam.into(), json!({"dtype": "video", "shape": [sh().height, sh().width, 3], "names": ["height", "width", "channels"],
            "info": {"video.height": sh().height, "video.width": sh().width, "video.codec": "h264", "video.pix_fmt": "yuv420p",
                     "video.is_depth_map": false, "video.fps": FPS, "video.channels": 3, "has_audio": false}}));
    }
    features.insert(
        "timestamp".into(),
        json!({"dtype": "float32", "shape": [1], "names": null}),
    );
    for k in ["frame_index", "episode_index", "index", "task_index"] {
        features.insert(
            k.into(),
            json!({"dtype": "int64", "shape": [1], "names": null}),
        );
    }
    let info = json!({
        "codebase_version": "v3.0", "robot_type": "aloha", "total_episodes": sh().episodes,
        "total_frames": sh().episodes * sh().frames, "total_tasks": 1, "chunks_size": 1000,
        "data_files_size_in_mb": 100, "video_files_size_in_mb": 200, "fps": FPS,
        "splits": {"train": format!("0:{}", sh().episodes)},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": features,
    });
    std::fs::write(
        dir.join("meta/info.json"),
        serde_json::to_string_pretty(&info).expect("json"),
    )
    .expect("info");

    // Videos: one real encode (every frame), copied for the three cameras.
    let secs = (sh().episodes * sh().frames) as f64 / FPS as f64;
    let first = dir.join(format!("videos/{}/chunk-000/file-000.mp4", CAMERAS[0]));
    std::fs::create_dir_all(first.parent().expect("parent")).expect("mkdir");
    let ok = std::process::Command::new("ffmpeg")
        .args(["-nostdin", "-v", "error", "-y", "-f", "lavfi", "-i"])
        .arg(format!(
            "testsrc=size={}x{}:rate={FPS}",
            sh().width,
            sh().height
        ))
        .args([
            "-t",
            &format!("{secs}"),
            "-c:v",
            "libx264",
            "-preset",
            "ultrafast",
        ])
        .args(["-g", "2", "-pix_fmt", "yuv420p"])
        .arg(&first)
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(ok, "ffmpeg failed to encode the placeholder video");
    for cam in &CAMERAS[1..] {
        let p = dir.join(format!("videos/{cam}/chunk-000/file-000.mp4"));
        std::fs::create_dir_all(p.parent().expect("parent")).expect("mkdir");
        std::fs::copy(&first, &p).expect("copy");
    }
    std::fs::write(dir.join(format!("../{}.ready", sh().name)), "ok").expect("marker");
    eprintln!(
        "generated {} ({} frames) in {:.1} s",
        dir.display(),
        sh().episodes * sh().frames,
        t0.elapsed().as_secs_f64()
    );
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let dir = std::env::var_os("UNTETHER_BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(format!("/tmp/untether-bench/{}", sh().name)));
    if !dir.join(format!("../{}.ready", sh().name)).exists() || !dir.join("meta/info.json").exists()
    {
        generate(&dir);
    }
    if std::env::args().any(|a| a == "--gen-only") {
        return;
    }
    // Time to the episode list: open (info, tasks, episodes metadata) + the first table draw.
    let mut open_ms = Vec::new();
    let mut list_ms = Vec::new();
    for _ in 0..15 {
        let t = Instant::now();
        let ds = Dataset::open(&dir).expect("open");
        let t_open = t.elapsed().as_secs_f64() * 1e3;
        let app = untether::review::run::new_app(
            &ds,
            Default::default(),
            untether::keymap::Keymap::default_keymap(),
            untether::ui::Theme::dark(),
        );
        let mut term = Terminal::new(TestBackend::new(120, 40)).expect("terminal");
        let mut images = untether::review::view::Images::halfblocks();
        term.draw(|f| untether::review::view::render(f, &app, &mut images))
            .expect("draw");
        list_ms.push(t.elapsed().as_secs_f64() * 1e3);
        open_ms.push(t_open);
        assert_eq!(ds.episodes.len(), sh().episodes);
    }
    println!(
        "review_open/episode_list: open {:.1} ms, open + first table draw {:.1} ms (median of 15; {} episodes, {} frames)",
        median(open_ms),
        median(list_ms),
        sh().episodes,
        sh().episodes * sh().frames
    );
    let ds = Dataset::open(&dir).expect("open");
    let mut m_ms = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        let m = untether::dataset::metrics::compute_all(&ds, &mut |_| {}).expect("metrics");
        m_ms.push(t.elapsed().as_secs_f64() * 1e3);
        assert_eq!(m.len(), sh().episodes);
    }
    println!(
        "review_open/metrics_all: {:.0} ms (median of 3; {} episodes)",
        median(m_ms),
        sh().episodes
    );
    let ep = ds.episodes[100].clone();
    let t = Instant::now();
    let data = ds.load_episode(&ep).expect("episode");
    println!(
        "review_open/load_episode: {:.1} ms ({} rows of one episode)",
        t.elapsed().as_secs_f64() * 1e3,
        data.len
    );
    let t = Instant::now();
    let f = ds.load_frame(&ep, CAMERAS[0], 250).expect("frame");
    println!(
        "review_open/decode_frame: {:.1} ms ({}x{}, ffmpeg seek into a 55-min file)",
        t.elapsed().as_secs_f64() * 1e3,
        f.width,
        f.height
    );
    keypress_redraw(&ds);
    // The warm decoder (the default) and, for comparison at the same load, an ffmpeg per run.
    for decoder in ["warm", "run"] {
        std::env::set_var("UNTETHER_VIDEO_DECODER", decoder);
        println!("review_open: video with UNTETHER_VIDEO_DECODER={decoder}");
        video_step(&ds);
        playback(&ds);
    }
    std::env::remove_var("UNTETHER_VIDEO_DECODER");
    let t = Instant::now();
    let rep = untether::dataset::check::check(&dir, Default::default());
    println!(
        "review_open/check_full: {:.0} ms ({} problems; reads all data + ffprobe of 3 videos)",
        t.elapsed().as_secs_f64() * 1e3,
        rep.problems.len()
    );
    for p in rep.problems.iter().take(5) {
        println!("  {p}");
    }
}

fn key(app: &mut ReviewApp, k: &str) -> Vec<Effect> {
    update(app, Msg::Key(Key::parse(k).expect("key")))
}

fn pct(v: &[f64], p: f64) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Keypress → redraw in the table (the app's update plus a full draw at 120x40).
fn keypress_redraw(ds: &Dataset) {
    let mut app = untether::review::run::new_app(
        ds,
        Default::default(),
        untether::keymap::Keymap::default_keymap(),
        untether::ui::Theme::dark(),
    );
    let m = untether::dataset::metrics::compute_all(ds, &mut |_| {}).map_err(|e| e.to_string());
    update(&mut app, Msg::MetricsDone(m));
    let mut term = Terminal::new(TestBackend::new(120, 40)).expect("terminal");
    let mut images = untether::review::view::Images::halfblocks();
    let mut ms = Vec::new();
    for i in 0..400 {
        let t = Instant::now();
        key(&mut app, if (i / 100) % 2 == 0 { "j" } else { "k" });
        term.draw(|f| untether::review::view::render(f, &app, &mut images))
            .expect("draw");
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    println!(
        "review_open/keypress_redraw: median {:.2} ms, p99 {:.2} ms (400 j/k presses in the table, 120x40, {} episodes)",
        median(ms.clone()),
        pct(&ms, 0.99),
        sh().episodes
    );
}

/// Wait for every camera's frame `frame` of `ep` (or panic after 30 s).
fn await_frames(rx: &crossbeam_channel::Receiver<Msg>, ep: u64, frame: usize, n: usize) {
    for (cam, r) in
        video::await_frames(rx, ep, frame, n, Duration::from_secs(30)).expect("frames in time")
    {
        r.unwrap_or_else(|e| panic!("{cam}: {e}"));
    }
}

/// Camera frame step anywhere in the file: a jump (new decoder) and steps one frame forward at key
/// repeat pace (30/s), on the three cameras at once, at the half-block grid size and at full size.
fn video_step(ds: &Dataset) {
    let ds = Arc::new(Dataset::open(&ds.root).expect("open"));
    let cams: Vec<String> = CAMERAS.iter().map(|c| c.to_string()).collect();
    for (label, px) in [
        ("half-block grid tile", (58u32, 32u32)),
        ("full size", (640, 480)),
    ] {
        let (tx, rx) = crossbeam_channel::unbounded();
        let svc = VideoService::start(ds.clone(), &cams, tx);
        for c in &cams {
            svc.set_size(c, px);
        }
        let (mut jump, mut step) = (Vec::new(), Vec::new());
        let n = ds.episodes.len();
        for k in 0..12 {
            let ep = ds.episodes[(k * 37 + 5) % n].clone();
            let f0 = (ep.length as usize / 3 + k) % ep.length as usize;
            let want = |frame: usize| Want {
                episode: ep.clone(),
                frame,
                playing: false,
                speed: 1.0,
            };
            let t = Instant::now();
            svc.want(&cams, &want(f0));
            await_frames(&rx, ep.episode_index, f0, cams.len());
            jump.push(t.elapsed().as_secs_f64() * 1e3);
            for f in f0 + 1..(f0 + 8).min(ep.length as usize) {
                std::thread::sleep(Duration::from_millis(33));
                let t = Instant::now();
                svc.want(&cams, &want(f));
                await_frames(&rx, ep.episode_index, f, cams.len());
                step.push(t.elapsed().as_secs_f64() * 1e3);
            }
        }
        println!(
            "review_open/frame_step ({label}, decoded at most {}x{}): jump median {:.1} ms (max {:.1}), step median {:.2} ms (p95 {:.2}, max {:.1}); 3 cameras, 12 places in the file",
            px.0, px.1,
            median(jump.clone()),
            pct(&jump, 1.0),
            median(step.clone()),
            pct(&step, 0.95),
            pct(&step, 1.0)
        );
    }
}

/// 1× playback of the three cameras in the grid, drawn at 120x40 (half blocks) through the review's
/// own loop pieces: the share of frames dropped.
fn playback(ds: &Dataset) {
    let ds = Arc::new(Dataset::open(&ds.root).expect("open"));
    let mut app = untether::review::run::new_app(
        &ds,
        Default::default(),
        untether::keymap::Keymap::default_keymap(),
        untether::ui::Theme::dark(),
    );
    let cams: Vec<String> = app.cameras.iter().map(|c| c.key.clone()).collect();
    let (tx, rx) = crossbeam_channel::unbounded();
    let mut svc = VideoService::start(ds.clone(), &cams, tx);
    let mut term = Terminal::new(TestBackend::new(120, 40)).expect("terminal");
    let mut images = untether::review::view::Images::halfblocks();
    for k in ["<Down>", "<Down>", "<Enter>", "C"] {
        for fx in key(&mut app, k) {
            svc.run_effect(&fx);
        }
    }
    let seconds = 12.0;
    let (mut due, mut shown, mut episodes) = (0u64, 0u64, 0);
    let start = Instant::now();
    let mut last = Instant::now();
    let mut draws = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        let playing = app.detail.as_ref().is_some_and(|d| d.playing);
        if !playing {
            if let Some(d) = app.detail.as_ref() {
                due += d.play_due;
                shown += d.play_shown;
            }
            episodes += 1;
            // Next episode, play from its start.
            for k in ["<Down>", "<Space>"] {
                for fx in key(&mut app, k) {
                    svc.run_effect(&fx);
                }
            }
        }
        term.draw(|f| untether::review::view::render(f, &app, &mut images))
            .expect("draw");
        draws += 1;
        svc.panels_drawn(&app, &images.panels);
        let msgs = untether::review::run::next_messages(&rx, &app, &mut last);
        for m in msgs {
            for fx in update(&mut app, m) {
                svc.run_effect(&fx);
            }
        }
    }
    if let Some(d) = app.detail.as_ref() {
        due += d.play_due;
        shown += d.play_shown;
    }
    println!(
        "review_open/playback_1x: {:.2} % of frames dropped ({} of {} camera-frames shown, 3 cameras at {FPS} fps, {episodes} episodes in {seconds} s, {draws} draws at 120x40)",
        100.0 * (1.0 - shown as f64 / due.max(1) as f64),
        shown,
        due
    );
}
