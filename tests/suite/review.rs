//! Dataset review: reader, check, metrics and the review app, on the datasets the real lerobot
//! wrote (`../shared/lerobot/golden*`) and on a corpus of broken copies built here, each breaking
//! one SPEC §4 rule.

use crate::support::{golden, lerobot_validator, read_batches, temp_copy, untether_cmd, Script};
use arrow_array::{
    Array, ArrayRef, Float32Array, Float64Array, Int32Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{Field, Schema};
use parquet::arrow::ArrowWriter;
use std::path::Path;
use std::sync::Arc;
use untether::dataset::check::{check, CheckOptions, Report, Severity};
use untether::dataset::read::Dataset;

fn write_batches(path: &Path, batches: &[RecordBatch], keep_metadata_of: Option<&Schema>) {
    let schema = batches[0].schema();
    let schema = match keep_metadata_of {
        Some(s) => Arc::new(schema.as_ref().clone().with_metadata(s.metadata().clone())),
        None => Arc::new(
            schema
                .as_ref()
                .clone()
                .with_metadata(std::collections::HashMap::<String, String>::new()),
        ),
    };
    let f = std::fs::File::create(path).unwrap();
    let mut w = ArrowWriter::try_new(f, schema.clone(), None).unwrap();
    for b in batches {
        w.write(&b.clone().with_schema(schema.clone()).unwrap())
            .unwrap();
    }
    w.close().unwrap();
}

/// Rewrite one parquet file through `f`, keeping the schema metadata unless `keep` is false.
fn rewrite(path: &Path, keep: bool, f: impl Fn(RecordBatch) -> RecordBatch) {
    let (schema, batches) = read_batches(path);
    let out: Vec<RecordBatch> = batches.into_iter().map(f).collect();
    write_batches(path, &out, keep.then_some(schema.as_ref()));
}

fn replace_col(b: RecordBatch, name: &str, a: ArrayRef) -> RecordBatch {
    let schema = b.schema();
    let i = schema.index_of(name).unwrap();
    let mut fields: Vec<Field> = schema.fields().iter().map(|f| f.as_ref().clone()).collect();
    fields[i] = Field::new(name, a.data_type().clone(), true);
    let mut cols = b.columns().to_vec();
    cols[i] = a;
    RecordBatch::try_new(Arc::new(Schema::new(fields)), cols).unwrap()
}

fn drop_col(b: RecordBatch, name: &str) -> RecordBatch {
    let i = b.schema().index_of(name).unwrap();
    let mut b = b;
    b.remove_column(i);
    b
}

fn ints(b: &RecordBatch, name: &str) -> Vec<i64> {
    b.column_by_name(name)
        .unwrap()
        .as_any()
        .downcast_ref::<Int64Array>()
        .unwrap()
        .values()
        .to_vec()
}

fn edit_json(path: &Path, f: impl FnOnce(&mut serde_json::Value)) {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

fn full_check(dir: &Path) -> Report {
    check(dir, CheckOptions::default())
}

/// Everything review does with a dataset, on whatever state it is in: must not panic.
fn exercise_reader(dir: &Path) {
    let Ok(ds) = Dataset::open(dir) else { return };
    for ep in ds.episodes.clone() {
        let _ = ds.load_episode(&ep);
        let cams: Vec<String> = ds.info.cameras().map(|c| c.key.clone()).collect();
        for c in cams {
            let _ = ds.load_frame(&ep, &c, 0);
            let _ = ds.load_frame(&ep, &c, ep.length as usize + 5);
        }
    }
    let _ = untether::dataset::metrics::compute_all(&ds, &mut |_| {});
}

#[test]
fn golden_datasets_check_clean_and_read() {
    for name in ["golden", "golden_image"] {
        let dir = golden(name);
        let rep = full_check(&dir);
        assert!(rep.problems.is_empty(), "{name}: {:#?}", rep.problems);
        assert_eq!((rep.episodes, rep.frames), (3, 75));

        let ds = Dataset::open(&dir).unwrap();
        assert!(ds.warnings.is_empty(), "{:?}", ds.warnings);
        assert_eq!(ds.episodes.len(), 3);
        assert_eq!(
            ds.episodes.iter().map(|e| e.length).collect::<Vec<_>>(),
            vec![20, 25, 30]
        );
        assert_eq!(ds.episodes[1].tasks, vec!["pick up the tube from the rack"]);
        let state = ds.info.feature("observation.state").unwrap();
        assert_eq!(state.dim(), 14);
        assert_eq!(state.dim_name(13), "right_gripper");
        assert_eq!(ds.info.cameras().count(), 1);

        // Episode 1's data: its own rows only, values as lerobot wrote them.
        let ep = ds.episodes[1].clone();
        let data = ds.load_episode(&ep).unwrap();
        assert_eq!(data.len, 25);
        let fi = data.column("frame_index").unwrap();
        assert_eq!(fi.values, (0..25).map(|i| i as f32).collect::<Vec<_>>());
        let idx = data.column("index").unwrap();
        assert_eq!(idx.values[0], 20.0);
        assert_eq!(data.column("observation.state").unwrap().dim, 14);

        // Frames decode at the camera's size, and differ along the episode.
        let a = ds
            .load_frame(&ep, "observation.images.cam_high", 0)
            .unwrap();
        let b = ds
            .load_frame(&ep, "observation.images.cam_high", 24)
            .unwrap();
        assert_eq!((a.width, a.height), (128, 96));
        assert_eq!(a.rgb.len(), 128 * 96 * 3);
        assert_ne!(a.rgb, b.rgb, "{name}: first and last frame identical");
        assert!(ds
            .load_frame(&ep, "observation.images.cam_high", 500)
            .is_err());
    }
}

/// The video frame the reader decodes is the one the image dataset stores for the same index
/// (both goldens were written from the same synthetic frames; AV1 is lossy, so compare loosely).
#[test]
fn video_frames_match_the_image_dataset() {
    let v = Dataset::open(&golden("golden")).unwrap();
    let i = Dataset::open(&golden("golden_image")).unwrap();
    for (e, f) in [(0usize, 0usize), (1, 7), (2, 29)] {
        let fv = v
            .load_frame(&v.episodes[e], "observation.images.cam_high", f)
            .unwrap();
        let fi = i
            .load_frame(&i.episodes[e], "observation.images.cam_high", f)
            .unwrap();
        // Mean absolute difference of two frames' pixels.
        let mad_to = |other: &[u8]| -> f64 {
            fv.rgb
                .iter()
                .zip(other)
                .map(|(a, b)| (*a as f64 - *b as f64).abs())
                .sum::<f64>()
                / fv.rgb.len() as f64
        };
        let mad = mad_to(&fi.rgb);
        // A neighbouring frame must be clearly further away than the right one.
        let fn_ = i
            .load_frame(
                &i.episodes[e],
                "observation.images.cam_high",
                if f == 0 { 3 } else { f - 3 },
            )
            .unwrap();
        let mad_other = mad_to(&fn_.rgb);
        assert!(
            mad < mad_other,
            "ep {e} frame {f}: {mad} vs neighbour {mad_other}"
        );
    }
}

struct Case {
    name: &'static str,
    rule: &'static str,
    base: &'static str,
    breaker: fn(&Path),
}

fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "tasks.parquet without pandas index metadata",
            rule: "tasks-pandas-index",
            base: "golden",
            breaker: |d| rewrite(&d.join("meta/tasks.parquet"), false, |b| b),
        },
        Case {
            name: "timestamps off fps",
            rule: "data-timestamps",
            base: "golden",
            breaker: |d| {
                rewrite(&d.join("data/chunk-000/file-000.parquet"), true, |b| {
                    let fi = ints(&b, "frame_index");
                    let ts: Float32Array = fi.iter().map(|&f| Some(f as f32 / 30.0)).collect();
                    replace_col(b, "timestamp", Arc::new(ts))
                })
            },
        },
        Case {
            name: "video missing frames",
            rule: "video-frames",
            base: "golden",
            breaker: |d| {
                let v = d.join("videos/observation.images.cam_high/chunk-000/file-000.mp4");
                let tmp = d.join("short.mp4");
                let ok = std::process::Command::new("ffmpeg")
                    .args(["-v", "error", "-y", "-i"])
                    .arg(&v)
                    .args([
                        "-frames:v",
                        "60",
                        "-c:v",
                        "libx264",
                        "-pix_fmt",
                        "yuv420p",
                        "-g",
                        "2",
                    ])
                    .arg(&tmp)
                    .status()
                    .unwrap()
                    .success();
                assert!(ok);
                std::fs::rename(&tmp, &v).unwrap();
            },
        },
        Case {
            name: "from_timestamp not on a frame",
            rule: "video-offsets",
            base: "golden",
            breaker: |d| {
                rewrite(
                    &d.join("meta/episodes/chunk-000/file-000.parquet"),
                    true,
                    |b| {
                        let k = "videos/observation.images.cam_high/from_timestamp";
                        let v: Float64Array = b
                            .column_by_name(k)
                            .unwrap()
                            .as_any()
                            .downcast_ref::<Float64Array>()
                            .unwrap()
                            .iter()
                            .map(|x| x.map(|x| x + 0.01))
                            .collect();
                        replace_col(b, k, Arc::new(v))
                    },
                )
            },
        },
        Case {
            name: "data files out of index order (path order)",
            rule: "data-index",
            base: "golden",
            breaker: |d| {
                // Episode 2 into file-000, episodes 0-1 into file-001; metadata points right.
                let p0 = d.join("data/chunk-000/file-000.parquet");
                let (schema, batches) = read_batches(&p0);
                let all = arrow_select_concat(&batches);
                let ep = ints(&all, "episode_index");
                let split = ep.iter().position(|&e| e == 2).unwrap();
                write_batches(
                    &p0,
                    &[all.slice(split, all.num_rows() - split)],
                    Some(&schema),
                );
                write_batches(
                    &d.join("data/chunk-000/file-001.parquet"),
                    &[all.slice(0, split)],
                    Some(&schema),
                );
                rewrite(
                    &d.join("meta/episodes/chunk-000/file-000.parquet"),
                    true,
                    |b| {
                        let e = ints(&b, "episode_index");
                        let f: Int64Array = e
                            .iter()
                            .map(|&e| Some(if e == 2 { 0 } else { 1 }))
                            .collect();
                        replace_col(b, "data/file_index", Arc::new(f))
                    },
                );
            },
        },
        Case {
            name: "total_frames wrong",
            rule: "totals-frames",
            base: "golden",
            breaker: |d| edit_json(&d.join("meta/info.json"), |v| v["total_frames"] = 80.into()),
        },
        Case {
            name: "total_episodes wrong",
            rule: "totals-episodes",
            base: "golden_image",
            breaker: |d| {
                edit_json(&d.join("meta/info.json"), |v| {
                    v["total_episodes"] = 4.into()
                })
            },
        },
        Case {
            name: "stats.json mean off",
            rule: "stats-values",
            base: "golden",
            breaker: |d| {
                edit_json(&d.join("meta/stats.json"), |v| {
                    v["observation.state"]["mean"][3] = 7.5.into()
                })
            },
        },
        Case {
            // float32 data declared float16: the loader narrows every value (float64 would widen them
            // exactly, a warning: `data-dtype-width`, checked against lerobot in check_corpus.rs).
            name: "column type the loader narrows (float32 data declared float16)",
            rule: "data-types",
            base: "golden",
            breaker: |d| {
                edit_json(&d.join("meta/info.json"), |v| {
                    v["features"]["observation.velocity"]["dtype"] = "float16".into()
                })
            },
        },
        Case {
            name: "feature declared but not in data",
            rule: "data-columns",
            base: "golden_image",
            breaker: |d| {
                edit_json(&d.join("meta/info.json"), |v| {
                    v["features"]["observation.effort"] =
                        serde_json::json!({"dtype": "float32", "shape": [14], "names": null})
                })
            },
        },
        Case {
            name: "episodes metadata without dataset_from_index",
            rule: "episodes-columns",
            base: "golden",
            breaker: |d| {
                rewrite(
                    &d.join("meta/episodes/chunk-000/file-000.parquet"),
                    true,
                    |b| drop_col(b, "dataset_from_index"),
                )
            },
        },
        Case {
            name: "episode ranges do not tile",
            rule: "episodes-contiguity",
            base: "golden",
            breaker: |d| {
                rewrite(
                    &d.join("meta/episodes/chunk-000/file-000.parquet"),
                    true,
                    |b| {
                        let v: Int64Array = ints(&b, "dataset_to_index")
                            .iter()
                            .map(|&x| Some(if x == 20 { 21 } else { x }))
                            .collect();
                        replace_col(b, "dataset_to_index", Arc::new(v))
                    },
                )
            },
        },
        Case {
            name: "garbage info.json",
            rule: "info-json",
            base: "golden",
            breaker: |d| std::fs::write(d.join("meta/info.json"), "{\"fps\": 50, \"feat").unwrap(),
        },
        Case {
            name: "truncated data parquet",
            rule: "data-unreadable",
            base: "golden_image",
            breaker: |d| {
                let p = d.join("data/chunk-000/file-000.parquet");
                let bytes = std::fs::read(&p).unwrap();
                std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
            },
        },
        Case {
            name: "video file missing",
            rule: "video-missing",
            base: "golden",
            breaker: |d| {
                std::fs::remove_file(
                    d.join("videos/observation.images.cam_high/chunk-000/file-000.mp4"),
                )
                .unwrap()
            },
        },
        Case {
            name: "per-episode stats stale",
            rule: "episodes-stats",
            base: "golden_image",
            breaker: |d| {
                // Scale the state of every frame: the episodes' stats/* no longer describe it.
                rewrite(&d.join("data/chunk-000/file-000.parquet"), true, |b| {
                    let col = b.column_by_name("observation.velocity").unwrap().clone();
                    let l = col
                        .as_any()
                        .downcast_ref::<arrow_array::FixedSizeListArray>()
                        .unwrap();
                    let vals: Float32Array = l
                        .values()
                        .as_any()
                        .downcast_ref::<Float32Array>()
                        .unwrap()
                        .iter()
                        .map(|x| x.map(|x| x * 3.0 + 1.0))
                        .collect();
                    let field =
                        Arc::new(Field::new("element", arrow_schema::DataType::Float32, true));
                    let nl =
                        arrow_array::FixedSizeListArray::try_new(field, 2, Arc::new(vals), None)
                            .unwrap();
                    replace_col(b, "observation.velocity", Arc::new(nl))
                })
            },
        },
        Case {
            name: "episode task not in tasks.parquet",
            rule: "tasks-index",
            base: "golden",
            breaker: |d| {
                rewrite(&d.join("meta/tasks.parquet"), true, |b| {
                    let v: Int64Array = vec![Some(3)].into_iter().collect();
                    replace_col(b, "task_index", Arc::new(v))
                })
            },
        },
        Case {
            name: "negative episode_index in the episodes metadata",
            rule: "data-episode-rows",
            base: "golden",
            breaker: negative_first_episode,
        },
    ]
}

/// Episode 0 of the metadata renamed -1 (the data keeps 0).
fn negative_first_episode(d: &Path) {
    rewrite(
        &d.join("meta/episodes/chunk-000/file-000.parquet"),
        true,
        |b| {
            let v: Int64Array = ints(&b, "episode_index")
                .iter()
                .map(|&e| Some(if e == 0 { -1 } else { e }))
                .collect();
            replace_col(b, "episode_index", Arc::new(v))
        },
    )
}

#[test]
fn negative_episode_index_is_reported_and_shown_as_it_is() {
    // The readers keep a negative index (they do not clamp it to 0, which would silently match
    // episode 0's rows): check names episode -1 and review lists -1.
    let (_tmp, dir) = temp_copy("golden");
    negative_first_episode(&dir);
    let rep = full_check(&dir);
    let text: Vec<String> = rep.problems.iter().map(|p| p.to_string()).collect();
    let has = |rule: &str, what: &str| {
        rep.problems
            .iter()
            .any(|p| p.rule == rule && p.what.starts_with(what))
    };
    assert!(
        has(
            "episodes-order",
            "episode_index rows are [-1, 1, 2]…, not 0..3 in order"
        ),
        "{text:#?}"
    );
    assert!(
        has(
            "data-episode-rows",
            "episode -1: metadata says 20 rows in data/chunk-000/file-000.parquet, data has 0 rows in []"
        ),
        "{text:#?}"
    );
    let (ds, app) = app_for(&dir);
    assert_eq!(ds.episodes[0].episode_i64(), -1);
    let s = screen(&app, 120, 40);
    assert!(s.contains("-1"), "{s}");
}

fn arrow_select_concat(batches: &[RecordBatch]) -> RecordBatch {
    // The golden data is one batch per file (75 rows).
    assert_eq!(batches.len(), 1);
    batches[0].clone()
}

#[test]
fn broken_corpus_each_rule_named_and_no_panic() {
    let mut failures = Vec::new();
    for c in cases() {
        let (_tmp, dir) = temp_copy(c.base);
        // The untouched copy is clean: the problem comes from the breaker alone.
        (c.breaker)(&dir);
        let rep = full_check(&dir);
        eprintln!(
            "== {}\n{}",
            c.name,
            untether::app::dataset::render_text(&rep)
        );
        if !rep.has_rule(c.rule) || rep.is_clean() {
            failures.push(format!(
                "{}: expected rule {}, got {:#?}",
                c.name, c.rule, rep.problems
            ));
        }
        for p in &rep.problems {
            let line = p.to_string();
            assert!(!p.file.is_empty() && !p.fix.is_empty(), "{line}");
            assert!(!line.contains('\n'), "one line per problem: {line}");
        }
        exercise_reader(&dir);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// What the real loader reads correctly but lerobot would not write: a warning, never an error, and the
/// real lerobot validator loads the same copy with 0 failed (check agrees with the loader).
fn loads_fine_cases() -> Vec<Case> {
    fn narrow_col(d: &Path, name: &'static str) {
        rewrite(
            &d.join("meta/episodes/chunk-000/file-000.parquet"),
            false,
            |b| {
                let col = b.column_by_name(name).unwrap().clone();
                let narrow: ArrayRef = if let Some(a) = col.as_any().downcast_ref::<Int64Array>() {
                    Arc::new(
                        a.iter()
                            .map(|x| x.map(|x| x as i32))
                            .collect::<Int32Array>(),
                    )
                } else {
                    let a = col.as_any().downcast_ref::<Float64Array>().unwrap();
                    Arc::new(
                        a.iter()
                            .map(|x| x.map(|x| x as f32))
                            .collect::<Float32Array>(),
                    )
                };
                replace_col(b, name, narrow)
            },
        )
    }
    vec![
        Case {
            name: "video codec name not canonical (libsvtav1)",
            rule: "video-codec",
            base: "golden",
            breaker: |d| {
                edit_json(&d.join("meta/info.json"), |v| {
                    v["features"]["observation.images.cam_high"]["info"]["video.codec"] =
                        "libsvtav1".into()
                })
            },
        },
        Case {
            name: "an AV1 file labelled h264",
            rule: "video-codec",
            base: "golden",
            breaker: |d| {
                edit_json(&d.join("meta/info.json"), |v| {
                    v["features"]["observation.images.cam_high"]["info"]["video.codec"] =
                        "h264".into()
                })
            },
        },
        Case {
            name: "int32 episode_index in the episodes metadata",
            rule: "episodes-column-width",
            base: "golden",
            breaker: |d| narrow_col(d, "episode_index"),
        },
        Case {
            name: "float32 video timestamps in the episodes metadata",
            rule: "episodes-column-width",
            base: "golden",
            breaker: |d| narrow_col(d, "videos/observation.images.cam_high/from_timestamp"),
        },
        Case {
            name: "a key lerobot does not write in info.json",
            rule: "info-extra-keys",
            base: "golden",
            breaker: |d| edit_json(&d.join("meta/info.json"), |v| v["operator"] = "ada".into()),
        },
        Case {
            name: "an empty task string",
            rule: "tasks-empty",
            base: "golden",
            breaker: |d| {
                rewrite(&d.join("meta/tasks.parquet"), true, |b| {
                    let i = b.schema().index_of("task").unwrap();
                    let mut cols = b.columns().to_vec();
                    cols[i] = Arc::new(StringArray::from(vec![""; b.num_rows()]));
                    RecordBatch::try_new(b.schema(), cols).unwrap()
                });
                // ... and the episodes' task lists with it.
                let eps = d.join("meta/episodes/chunk-000/file-000.parquet");
                rewrite(&eps, true, |b| {
                    use arrow_array::builder::{ListBuilder, StringBuilder};
                    let i = b.schema().index_of("tasks").unwrap();
                    let arrow_schema::DataType::List(inner) =
                        b.schema().field(i).data_type().clone()
                    else {
                        panic!("tasks is not a list")
                    };
                    let mut l = ListBuilder::new(StringBuilder::new()).with_field(inner);
                    for _ in 0..b.num_rows() {
                        l.values().append_value("");
                        l.append(true);
                    }
                    let mut cols = b.columns().to_vec();
                    cols[i] = Arc::new(l.finish());
                    RecordBatch::try_new(b.schema(), cols).unwrap()
                });
            },
        },
    ]
}

#[test]
fn what_loads_correctly_is_a_warning_and_the_real_loader_agrees() {
    let mut failures = Vec::new();
    for c in loads_fine_cases() {
        let (_tmp, dir) = temp_copy(c.base);
        (c.breaker)(&dir);
        let rep = full_check(&dir);
        let warned = rep
            .problems
            .iter()
            .any(|p| p.rule == c.rule && p.severity == Severity::Warning);
        if !warned || !rep.is_clean() {
            failures.push(format!(
                "{}: expected only a {} warning, got {:#?}",
                c.name, c.rule, rep.problems
            ));
        }
        let v = lerobot_validator(&dir);
        if !(v.success && v.summary.contains(" 0 failed")) {
            failures.push(format!("{}: the real loader fails it:\n{}", c.name, v.text));
        }
        // --strict turns the warning into a failure.
        let strict = untether_cmd()
            .args(["dataset", "check", "--strict"])
            .arg(&dir)
            .output()
            .unwrap();
        let plain = untether_cmd()
            .args(["dataset", "check"])
            .arg(&dir)
            .output()
            .unwrap();
        if (plain.status.code(), strict.status.code()) != (Some(0), Some(1)) {
            failures.push(format!(
                "{}: exit {:?} plain, {:?} --strict",
                c.name,
                plain.status.code(),
                strict.status.code()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn check_cli_exit_codes_and_json() {
    let ok = untether_cmd()
        .args(["dataset", "check"])
        .arg(golden("golden"))
        .output()
        .unwrap();
    assert_eq!(
        ok.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&ok.stdout)
    );

    let (_tmp, dir) = temp_copy("golden");
    rewrite(&dir.join("meta/tasks.parquet"), false, |b| b);
    let bad = untether_cmd()
        .args(["dataset", "check"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    let text = String::from_utf8_lossy(&bad.stdout);
    let line = text
        .lines()
        .find(|l| l.contains("tasks-pandas-index"))
        .unwrap();
    assert!(
        line.contains("meta/tasks.parquet") && line.contains("fix:"),
        "{line}"
    );

    let js = untether_cmd()
        .args(["dataset", "check", "--json"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(js.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&js.stdout).unwrap();
    assert_eq!(v["problems"][0]["rule"], "tasks-pandas-index");
    assert_eq!(v["problems"][0]["severity"], "error");
}

// ---------------------------------------------------------------- the review app

use crossterm::event::KeyCode;
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use untether::dataset::sidecar::{Decision, Sidecar};
use untether::keymap::action::Key;
use untether::keymap::Keymap;
use untether::review::app::{update, Effect, Mode, Msg, Pending, ReviewApp, View};
use untether::review::view::{render, Images};
use untether::ui::Theme;

fn app_for(dir: &Path) -> (Dataset, ReviewApp) {
    let ds = Dataset::open(dir).unwrap();
    let app = untether::review::run::new_app(
        &ds,
        Sidecar::default(),
        Keymap::default_keymap(),
        Theme::dark(),
    );
    (ds, app)
}

fn key(app: &mut ReviewApp, k: &str) -> Vec<Effect> {
    update(app, Msg::Key(Key::parse(k).unwrap()))
}

fn typed(app: &mut ReviewApp, text: &str) {
    for c in text.chars() {
        update(app, Msg::Key(Key::char(c)));
    }
}

/// Run the effects a test cares about synchronously, as the runner would.
fn execute(ds: &Dataset, app: &mut ReviewApp, fx: Vec<Effect>) {
    for e in fx {
        match e {
            Effect::LoadEpisode(ep) => {
                let result = ds.load_episode(&ep).map_err(|e| e.to_string());
                update(
                    app,
                    Msg::EpisodeLoaded {
                        episode_index: ep.episode_index,
                        result,
                    },
                );
            }
            Effect::DecodeFrame {
                episode,
                cameras,
                frame,
                ..
            } => {
                for camera in cameras {
                    let result = ds
                        .load_frame(&episode, &camera, frame)
                        .map(std::sync::Arc::new)
                        .map_err(|e| e.to_string());
                    update(
                        app,
                        Msg::FrameDecoded {
                            episode_index: episode.episode_index,
                            camera,
                            frame,
                            result,
                        },
                    );
                }
            }
            _ => {}
        }
    }
}

fn analysed(dir: &Path) -> (Dataset, ReviewApp) {
    let (ds, mut app) = app_for(dir);
    let m = untether::dataset::metrics::compute_all(&ds, &mut |_| {}).map_err(|e| e.to_string());
    update(&mut app, Msg::MetricsDone(m));
    update(&mut app, Msg::CheckDone(full_check(dir)));
    (ds, app)
}

fn screen(app: &ReviewApp, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    let mut images = Images::halfblocks();
    t.draw(|f| render(f, app, &mut images)).unwrap();
    let buf = t.backend().buffer();
    let mut out = String::new();
    for y in 0..h {
        for x in 0..w {
            out.push_str(buf[(x, y)].symbol());
        }
        out.push('\n');
    }
    out
}

#[test]
fn triage_flow_decisions_notes_filter_sort_confirm() {
    let (_ds, mut app) = analysed(&golden("golden"));
    assert_eq!(app.visible.len(), 3);
    key(&mut app, "j");
    let fx = key(&mut app, "d");
    let Some(Effect::SaveSidecar(s)) = fx.first() else {
        panic!("{fx:?}")
    };
    assert_eq!(s.get(1).unwrap().decision, Some(Decision::Delete));
    // Mark-and-advance: the cursor is on episode 2 now. Back up: d again clears, and stays.
    assert_eq!(app.selected_episode().unwrap().episode_index, 2);
    key(&mut app, "k");
    key(&mut app, "d");
    assert!(app.sidecar.get(1).is_none());
    assert_eq!(app.selected_episode().unwrap().episode_index, 1);
    key(&mut app, "d");

    key(&mut app, "g");
    key(&mut app, "r");
    assert_eq!(
        app.sidecar.get(0).unwrap().decision,
        Some(Decision::NeedsReview)
    );
    key(&mut app, "k");
    key(&mut app, "n");
    typed(&mut app, "gripper slips");
    let fx = key(&mut app, "<Enter>");
    assert!(matches!(fx.as_slice(), [Effect::SaveSidecar(_)]));
    assert_eq!(app.sidecar.get(0).unwrap().note, "gripper slips");
    assert_eq!(app.mode, Mode::Normal);

    // Filter on the note text, then clear it.
    key(&mut app, "/");
    typed(&mut app, "SLIPS");
    assert_eq!(app.visible.len(), 1);
    assert_eq!(app.selected_episode().unwrap().episode_index, 0);
    key(&mut app, "<Esc>");
    assert_eq!(app.visible.len(), 3);

    // Sort by length, descending: 2, 1, 0.
    key(&mut app, "o");
    key(&mut app, "O");
    let order: Vec<u64> = app
        .visible
        .iter()
        .map(|&r| app.episodes[r].episode_index)
        .collect();
    assert_eq!(order, vec![2, 1, 0]);

    // Apply: asks first; "n" cancels; "y" emits the rewrite of exactly the marked episodes.
    key(&mut app, "D");
    assert_eq!(app.mode, Mode::ConfirmDelete(vec![1], vec![]));
    assert!(key(&mut app, "n").is_empty());
    assert_eq!(app.mode, Mode::Normal);
    key(&mut app, "D");
    assert_eq!(
        key(&mut app, "y"),
        vec![Effect::ApplyDeletions(vec![1], vec![])]
    );
    assert!(matches!(app.mode, Mode::Applying(_)));
    // Keys wait while the rewrite runs.
    assert!(key(&mut app, "q").is_empty());
    update(&mut app, Msg::DeleteDone(Err("disk full".into())));
    assert_eq!(app.mode, Mode::Normal);
    assert!(app.status.contains("disk full"));
    assert!(!app.quit);
    key(&mut app, "q");
    assert!(app.quit);
}

#[test]
fn detail_view_loads_scrubs_plays_and_switches_features() {
    let (ds, mut app) = analysed(&golden("golden_image"));
    key(&mut app, "j");
    let fx = key(&mut app, "<Enter>");
    assert_eq!(app.view, View::Detail);
    assert!(
        matches!(fx.as_slice(), [Effect::LoadEpisode(e), Effect::DecodeFrame { frame: 0, .. }] if e.episode_index == 1)
    );
    execute(&ds, &mut app, fx);
    let d = app.detail.as_ref().unwrap();
    assert!(matches!(&d.data, Pending::Ready(x) if x.len == 25));
    assert!(matches!(d.image(0), Some((0, Ok(f))) if f.width == 128));
    assert_eq!(app.signals[0].key, "observation.state");

    let fx = key(&mut app, "l");
    assert!(matches!(
        fx.as_slice(),
        [Effect::DecodeFrame { frame: 1, .. }]
    ));
    key(&mut app, "L");
    assert_eq!(
        app.detail.as_ref().unwrap().frame,
        24,
        "a 1 s jump clamps to the last frame"
    );
    assert!(key(&mut app, "l").is_empty(), "no decode past the end");
    key(&mut app, "H");
    assert_eq!(app.detail.as_ref().unwrap().frame, 0);

    // Play: the clock starts once the frame it starts from is shown (it is: frame 0, decoded on
    // opening); then 0.1 s at 50 fps is 5 frames.
    key(&mut app, "<Space>");
    assert!(update(&mut app, Msg::Tick { dt_s: 0.1 }).is_empty());
    let fx = update(&mut app, Msg::Tick { dt_s: 0.1 });
    assert!(matches!(
        fx.as_slice(),
        [Effect::DecodeFrame { frame: 5, .. }]
    ));
    update(&mut app, Msg::Tick { dt_s: 10.0 });
    let d = app.detail.as_ref().unwrap();
    assert_eq!(d.frame, 24);
    update(&mut app, Msg::Tick { dt_s: 0.1 });
    assert!(!app.detail.as_ref().unwrap().playing, "stops at the end");

    key(&mut app, "]");
    assert_eq!(app.detail.as_ref().unwrap().dim, Some(0));
    key(&mut app, "[");
    assert_eq!(app.detail.as_ref().unwrap().dim, Some(13));
    key(&mut app, "<Tab>");
    let d = app.detail.as_ref().unwrap();
    assert_eq!((d.feature, d.dim), (1, None));
    // Decisions apply to the episode on screen; the list keys move to the next episode.
    key(&mut app, "a");
    assert_eq!(app.sidecar.get(1).unwrap().decision, Some(Decision::Keep));
    let fx = key(&mut app, "j");
    assert!(matches!(fx.first(), Some(Effect::LoadEpisode(e)) if e.episode_index == 2));
    key(&mut app, "<Esc>");
    assert_eq!(app.view, View::Table);
}

#[test]
fn snapshots_table_and_detail() {
    for (w, h) in [(80u16, 24u16), (120, 40)] {
        let (ds, mut app) = analysed(&golden("golden_image"));
        app.sidecar.edit(1, |n| {
            n.decision = Some(Decision::Delete);
            n.note = "dropped the tube".into();
        });
        app.sidecar.edit(2, |n| n.label = "success".into());
        insta::assert_snapshot!(format!("table_{w}x{h}"), screen(&app, w, h));
        key(&mut app, "j");
        let fx = key(&mut app, "<Enter>");
        execute(&ds, &mut app, fx);
        let fx = key(&mut app, "l");
        execute(&ds, &mut app, fx);
        key(&mut app, "]");
        insta::assert_snapshot!(format!("detail_{w}x{h}"), screen(&app, w, h));
        key(&mut app, "?");
        insta::assert_snapshot!(format!("help_{w}x{h}"), screen(&app, w, h));
    }
}

#[test]
fn review_shows_problems_of_broken_datasets_without_panicking() {
    for c in cases() {
        let (_tmp, dir) = temp_copy(c.base);
        (c.breaker)(&dir);
        let Ok(ds) = Dataset::open(&dir) else {
            // Only an unreadable info.json stops the review from opening, with a message.
            let e = Dataset::open(&dir).unwrap_err().to_string();
            assert!(e.contains("info.json"), "{}: {e}", c.name);
            continue;
        };
        let (_, mut app) = (ds, app_for(&dir).1);
        let m = untether::dataset::metrics::compute_all(&app_for(&dir).0, &mut |_| {})
            .map_err(|e| e.to_string());
        update(&mut app, Msg::MetricsDone(m));
        update(&mut app, Msg::CheckDone(full_check(&dir)));
        assert!(app.error_count() > 0, "{}", c.name);
        key(&mut app, "p");
        let s = screen(&app, 120, 40);
        assert!(
            s.contains(c.rule),
            "{}: problems overlay lacks {}:\n{s}",
            c.name,
            c.rule
        );
        key(&mut app, "x");
        let ds = app_for(&dir).0;
        for _ in 0..app.visible.len() {
            let fx = key(&mut app, "<Enter>");
            execute(&ds, &mut app, fx);
            let _ = screen(&app, 80, 24);
            key(&mut app, "<Esc>");
            key(&mut app, "j");
        }
    }
    let _ = KeyCode::Enter;
}
// ---------------------------------------------------------------- delete round trip

fn validator_ok(dir: &Path) -> (bool, String) {
    let v = lerobot_validator(dir);
    (v.success && v.summary.contains(" 0 failed"), v.text)
}

fn mad(a: &[u8], b: &[u8]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .sum::<f64>()
        / a.len() as f64
}

/// What review's executor runs for `Effect::ApplyDeletions`: the one delete path, verified.
fn review_delete(
    dir: &Path,
    episodes: &[u64],
    progress: &mut dyn FnMut(f64),
) -> Result<std::path::PathBuf, String> {
    let verify = untether::dataset::DeleteOptions {
        verify: true,
        cancel: None,
    };
    untether::dataset::delete_episodes(dir, episodes, None, verify, progress)
        .map(|r| r.dir)
        .map_err(|e| e.to_string())
}

/// Mark an episode for deletion through the review core, apply it the way the review does
/// (rewrite beside, our check, then in place), and compare with the original.
#[test]
fn delete_round_trip_through_review_passes_the_real_validator() {
    for name in ["golden", "golden_image"] {
        let (_tmp, dir) = temp_copy(name);
        let orig = Dataset::open(&golden(name)).unwrap();
        let (_, mut app) = app_for(&dir);
        key(&mut app, "j");
        key(&mut app, "d");
        key(&mut app, "D");
        let fx = key(&mut app, "y");
        assert_eq!(fx, vec![Effect::ApplyDeletions(vec![1], vec![])]);
        let mut progress = Vec::new();
        let target = review_delete(&dir, &[1], &mut |p| progress.push(p)).unwrap();
        assert_eq!(target, dir);
        assert!(progress.windows(2).all(|w| w[1] >= w[0]) && progress.last() == Some(&1.0));
        let new = Dataset::open(&dir).unwrap();
        update(
            &mut app,
            Msg::DeleteDone(Ok((vec![1], vec![], new.episodes.clone()))),
        );
        assert_eq!(app.episodes.len(), 2);
        assert!(
            app.sidecar.to_delete().is_empty(),
            "the deleted episode's mark is gone"
        );

        assert!(
            full_check(&dir).is_clean(),
            "{:#?}",
            full_check(&dir).problems
        );
        let (ok, text) = validator_ok(&dir);
        assert!(ok, "{name}: real validator:\n{text}");

        // Kept episodes: old 0 -> new 0, old 2 -> new 1; same values, same frames.
        for (old_i, new_i) in [(0usize, 0usize), (2, 1)] {
            let (a, b) = (&orig.episodes[old_i], &new.episodes[new_i]);
            assert_eq!(a.length, b.length);
            let da = orig.load_episode(a).unwrap();
            let db = new.load_episode(b).unwrap();
            for k in [
                "observation.state",
                "action",
                "observation.velocity",
                "timestamp",
                "frame_index",
            ] {
                assert_eq!(
                    da.column(k),
                    db.column(k),
                    "{name}: {k} of old episode {old_i}"
                );
            }
            for f in [0, a.length as usize / 2, a.length as usize - 1] {
                let cam = "observation.images.cam_high";
                let fa = orig.load_frame(a, cam, f).unwrap();
                let fb = new.load_frame(b, cam, f).unwrap();
                if name == "golden_image" {
                    assert_eq!(fa, fb, "PNG frames are copied exactly");
                } else {
                    // Video may be re-encoded (lossy): the same picture, clearly not a neighbour's.
                    let other = orig
                        .load_frame(a, cam, if f == 0 { 3 } else { f - 3 })
                        .unwrap();
                    assert!(
                        mad(&fa.rgb, &fb.rgb) < mad(&other.rgb, &fb.rgb).max(2.0),
                        "{name} ep {old_i} frame {f}"
                    );
                }
            }
        }
    }
}

// ---------------------------------------------------------------- our own recordings

#[test]
fn our_own_recording_checks_clean_and_reviews() {
    let tmp = tempfile::tempdir().unwrap();
    let script = tmp.path().join("take.jsonl");
    // Two takes on the simulated clock: both arms move, the gripper opens, the base drives.
    Script::new()
        .tap(0.2, "circle", 0.1)
        .axis(0.4, "left_y", 1.0)
        .tap(1.0, "triangle", 0.5)
        .axis(1.6, "left_y", 0.0)
        .tap(2.0, "circle", 0.1)
        .tap(2.5, "circle", 0.1)
        .press(2.7, "l2")
        .axis(2.7, "right_y", 1.0)
        .tap(3.5, "circle", 0.1)
        .end(4.0)
        .write(&script);
    let dir = tmp.path().join("ours");
    crate::support::record_headless(&script, &dir, "pick up the tube");

    let rep = full_check(&dir);
    assert!(rep.problems.is_empty(), "{:#?}", rep.problems);
    assert_eq!(rep.episodes, 2);

    let ds = Dataset::open(&dir).unwrap();
    assert!(ds.warnings.is_empty(), "{:?}", ds.warnings);
    assert_eq!(ds.episodes.len(), 2);
    let cams: Vec<String> = ds.info.cameras().map(|c| c.key.clone()).collect();
    assert_eq!(cams.len(), 3, "three sim cameras: {cams:?}");
    let ep = ds.episodes[0].clone();
    let data = ds.load_episode(&ep).unwrap();
    assert_eq!(data.len as u64, ep.length);
    assert!(data.column("observation.state").is_some() && data.column("action").is_some());
    for c in &cams {
        ds.load_frame(&ep, c, 0)
            .unwrap_or_else(|e| panic!("{c}: {e}"));
    }
    let metrics = untether::dataset::metrics::compute_all(&ds, &mut |_| {}).unwrap();
    assert_eq!(metrics.len(), 2);
}

/// Review deletes through `dataset::delete_episodes`, which holds the dataset lock from the first
/// read to after the swap: another holder makes it refuse, and nobody can take the lock meanwhile.
#[test]
fn review_delete_holds_the_dataset_lock() {
    use untether::dataset::repair;
    let (_tmp, dir) = temp_copy("golden");
    {
        let _held = repair::lock(&dir).unwrap();
        let e = review_delete(&dir, &[1], &mut |_| {}).unwrap_err();
        assert!(e.contains("in use by another untether process"), "{e}");
        assert_eq!(Dataset::open(&dir).unwrap().episodes.len(), 3);
    }
    let mut free_at = Vec::new();
    review_delete(&dir, &[1], &mut |p| {
        if repair::lock(&dir).is_ok() {
            free_at.push(p);
        }
    })
    .unwrap();
    assert!(free_at.is_empty(), "lock was free at progress {free_at:?}");
    assert_eq!(Dataset::open(&dir).unwrap().episodes.len(), 2);
    assert!(
        repair::lock(&dir).is_ok(),
        "released when the delete returns"
    );
}

/// Opening a dataset writes nothing into it; an old `<name>.review.json` beside it is merged into
/// the one notes file on the first save and not read after that.
#[test]
fn review_migrates_an_old_review_json_once_and_only_writes_decisions() {
    let (_tmp, dir) = temp_copy("golden");
    let legacy = Sidecar::legacy_review_path(&dir);
    assert_eq!(legacy, dir.with_file_name("golden.review.json"));
    let sc = Sidecar::load(&dir).unwrap();
    assert!(sc.is_empty());
    sc.save_if_needed(&dir).unwrap();
    assert!(
        !dir.join(".untether").exists(),
        "opening wrote into the dataset"
    );

    std::fs::write(
        &legacy,
        r#"{"version":1,"episodes":{"2":{"decision":"needs_review","note":"blurry"}}}"#,
    )
    .unwrap();
    let ds = Dataset::open(&dir).unwrap();
    let mut app = untether::review::run::new_app(
        &ds,
        Sidecar::load(&dir).unwrap(),
        Keymap::default_keymap(),
        Theme::dark(),
    );
    assert_eq!(
        app.sidecar.get(2).unwrap().decision,
        Some(Decision::NeedsReview)
    );
    let fx = key(&mut app, "a");
    let Some(Effect::SaveSidecar(s)) = fx.first() else {
        panic!("{fx:?}")
    };
    s.save_if_needed(&dir).unwrap();
    std::fs::write(
        &legacy,
        r#"{"version":1,"episodes":{"2":{"note":"changed later"}}}"#,
    )
    .unwrap();
    let again = Sidecar::load(&dir).unwrap();
    assert_eq!(again.get(0).unwrap().decision, Some(Decision::Keep));
    assert_eq!(
        again.get(2).unwrap().note,
        "blurry",
        "the new file is authoritative"
    );
}

#[test]
fn non_integer_fps_is_used_as_written() {
    // info.json says 29.97: review shows and times with 29.97 (as check computes with it), not 30.
    let (_tmp, dir) = temp_copy("golden");
    edit_json(&dir.join("meta/info.json"), |v| v["fps"] = 29.97.into());
    let (ds, app) = app_for(&dir);
    assert_eq!(ds.fps(), 29.97);
    assert_eq!(app.fps, 29.97);
    let s = screen(&app, 120, 40);
    assert!(s.contains("· 29.97 fps ·"), "{s}");
    let e = &ds.episodes[0];
    assert_eq!(e.duration_s(app.fps), e.length as f64 / 29.97);
}

#[test]
fn negative_data_chunk_names_the_path_it_makes() {
    // data/chunk_index -1 in the metadata: check says where it looked (chunk--01), as before, instead
    // of clamping to chunk 0 and finding episode 0's rows there.
    let (_tmp, dir) = temp_copy("golden");
    rewrite(
        &dir.join("meta/episodes/chunk-000/file-000.parquet"),
        true,
        |b| {
            let v: Int64Array = ints(&b, "episode_index")
                .iter()
                .map(|&e| Some(if e == 0 { -1 } else { 0 }))
                .collect();
            replace_col(b, "data/chunk_index", Arc::new(v))
        },
    );
    let rep = full_check(&dir);
    let text: Vec<String> = rep.problems.iter().map(|p| p.to_string()).collect();
    assert!(
        rep.problems.iter().any(|p| p.rule == "data-episode-rows"
            && p.file == "data/chunk--01/file-000.parquet"
            && p.what.starts_with(
                "episode 0: metadata says 20 rows in data/chunk--01/file-000.parquet"
            )),
        "{text:#?}"
    );
    exercise_reader(&dir);
}

/// Every take records `observation.teleop` (named values, loadable by the real lerobot); review reads
/// what happened from it: a blocked arm and a stale robot, each with its length and time, flagged.
#[test]
fn the_teleop_telemetry_is_recorded_and_review_flags_the_take_from_it() {
    let tmp = tempfile::tempdir().unwrap();
    let ds_dir = tmp.path().join("take");
    let script = Script::new()
        .raw("{\"t\":0.0,\"action\":\"toggle_recording\"}")
        .axis(0.3, "left_y", 1.0)
        .sim(1.0, "block", Some("left"))
        .sim(1.6, "unblock", Some("left"))
        .axis(1.8, "left_y", 0.0)
        .sim(2.0, "state_stop", None)
        .sim(2.4, "state_resume", None)
        .raw("{\"t\":3.0,\"action\":\"toggle_recording\"}")
        .end(3.3)
        .write(&tmp.path().join("s.jsonl"));
    crate::support::record_headless(&script, &ds_dir, "reach");
    let ds = Dataset::open(&ds_dir).unwrap();
    let f = ds
        .info
        .feature("observation.teleop")
        .expect("telemetry feature");
    let names = f.dim_names();
    assert_eq!(names.len(), 20);
    assert_eq!(
        (names[0].as_str(), names[7].as_str(), names[19].as_str()),
        ("left_ik", "right_ik", "mode")
    );
    let m = untether::dataset::metrics::compute_all(&ds, &mut |_| {}).unwrap();
    let t = &m[0].teleop;
    let secs = |prefix: &str| -> (f64, f64) {
        let line = t
            .iter()
            .find(|l| l.starts_with(prefix))
            .unwrap_or_else(|| panic!("no {prefix:?} in {t:?}"));
        let nums: Vec<f64> = line.split(' ').filter_map(|w| w.parse().ok()).collect();
        (nums[0], nums[1])
    };
    let (len, at) = secs("left arm blocked ");
    assert!(
        (0.2..=0.7).contains(&len) && (0.9..=1.5).contains(&at),
        "{t:?}"
    );
    let (len, at) = secs("robot stale ");
    assert!(
        (0.1..=0.5).contains(&len) && (1.95..=2.4).contains(&at),
        "{t:?}"
    );
    assert!(!t.iter().any(|l| l.starts_with("right")), "{t:?}");
    assert!(m[0]
        .flags
        .contains(&untether::dataset::metrics::Flag::Teleop));
    let v = lerobot_validator(&ds_dir);
    assert!(v.success && v.summary.contains(" 0 failed"), "{}", v.text);
}

/// A dataset recorded before the telemetry existed (here: with it removed) is appended to as it is: no
/// feature added, the new take loads, review reads it as before.
#[test]
fn a_dataset_without_telemetry_is_appended_to_without_it() {
    let tmp = tempfile::tempdir().unwrap();
    let ds_dir = tmp.path().join("old");
    let script = Script::new()
        .raw("{\"t\":0.0,\"action\":\"toggle_recording\"}")
        .axis(0.2, "left_y", 1.0)
        .raw("{\"t\":0.8,\"action\":\"toggle_recording\"}")
        .end(1.0)
        .write(&tmp.path().join("s.jsonl"));
    let record = || crate::support::record_headless(&script, &ds_dir, "reach");
    record();
    let out = untether_cmd()
        .args(["dataset", "remove-feature"])
        .arg(&ds_dir)
        .args(["--feature", "observation.teleop"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    record();
    let ds = Dataset::open(&ds_dir).unwrap();
    assert_eq!(ds.episodes.len(), 2);
    assert!(ds.info.feature("observation.teleop").is_none());
    let m = untether::dataset::metrics::compute_all(&ds, &mut |_| {}).unwrap();
    assert!(m.iter().all(|m| m.teleop.is_empty()));
    let v = lerobot_validator(&ds_dir);
    assert!(v.success && v.summary.contains(" 0 failed"), "{}", v.text);
}

/// Trim marks from the detail view ({ and } at the cursor) go out with the deletions in one rebuild:
/// the trimmed episode keeps exactly the marked frames (values equal, video frames decoded equal), the
/// deleted one is gone, the marks are cleared, and the real loader reads the result.
#[test]
fn trim_marks_in_the_detail_view_are_applied_with_the_deletions() {
    let (_tmp, dir) = temp_copy("golden");
    let orig = Dataset::open(&golden("golden")).unwrap();
    let (ds, mut app) = app_for(&dir);
    key(&mut app, "d"); // episode 0: delete, and on to episode 1 (mark-and-advance)
    let fx = key(&mut app, "<Enter>");
    execute(&ds, &mut app, fx);
    for _ in 0..4 {
        let fx = key(&mut app, "l");
        execute(&ds, &mut app, fx);
    }
    key(&mut app, "{");
    assert_eq!(app.sidecar.get(1u64).and_then(|n| n.trim), Some([4, 25]));
    for _ in 0..11 {
        let fx = key(&mut app, "l");
        execute(&ds, &mut app, fx);
    }
    key(&mut app, "}");
    assert_eq!(app.sidecar.get(1u64).and_then(|n| n.trim), Some([4, 16]));
    assert!(app.status.contains("keep frames 4..16"), "{}", app.status);
    key(&mut app, "<Esc>");
    key(&mut app, "D");
    assert_eq!(app.mode, Mode::ConfirmDelete(vec![0], vec![(1, [4, 16])]));
    let fx = key(&mut app, "y");
    assert_eq!(
        fx,
        vec![Effect::ApplyDeletions(vec![0], vec![(1, [4, 16])])]
    );

    let verify = untether::dataset::DeleteOptions {
        verify: true,
        cancel: None,
    };
    let r = untether::dataset::edit::delete_and_trim(
        &dir,
        &[0],
        &[(1, [4, 16])],
        None,
        verify,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((r.episodes, r.reencoded_files), (2, 0), "{r:?}");
    let new = Dataset::open(&dir).unwrap();
    assert_eq!(new.episodes[0].length, 12);
    let (a, b) = (
        new.load_episode(&new.episodes[0]).unwrap(),
        orig.load_episode(&orig.episodes[1]).unwrap(),
    );
    let s = |d: &untether::dataset::read::EpisodeSeries| {
        d.column("observation.state").unwrap().values.clone()
    };
    assert_eq!(s(&a), s(&b)[4 * 14..16 * 14].to_vec());
    let cam = "observation.images.cam_high";
    for f in [0usize, 5, 11] {
        let x = new.load_frame(&new.episodes[0], cam, f).unwrap();
        let y = orig.load_frame(&orig.episodes[1], cam, f + 4).unwrap();
        assert!(x == y, "frame {f}");
    }
    update(
        &mut app,
        Msg::DeleteDone(Ok((vec![0], vec![(1, [4, 16])], new.episodes.clone()))),
    );
    assert!(app.sidecar.to_trim().is_empty() && app.sidecar.to_delete().is_empty());
    let (ok, text) = validator_ok(&dir);
    assert!(ok, "real validator:\n{text}");
}

#[test]
fn a_path_template_with_a_huge_width_is_an_error_not_a_panic() {
    // The review's v_info_data_path_huge_width: `format!("{v:0width$}")` panicked past u16::MAX.
    for (key, template) in [
        (
            "data_path",
            "data/chunk-{chunk_index:0999999999d}/file-{file_index:03d}.parquet",
        ),
        (
            "video_path",
            "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:070000d}.mp4",
        ),
    ] {
        let (_tmp, dir) = temp_copy("golden");
        let info_path = dir.join("meta/info.json");
        let mut info: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&info_path).unwrap()).unwrap();
        info[key] = template.into();
        std::fs::write(&info_path, serde_json::to_string_pretty(&info).unwrap()).unwrap();
        let placeholder = if key == "data_path" {
            "chunk_index"
        } else {
            "file_index"
        };
        for sub in ["check", "info"] {
            let out = untether_cmd()
                .args(["dataset", sub])
                .arg(&dir)
                .output()
                .unwrap();
            let text = format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(
                !out.status.success() && out.status.code() != Some(101),
                "dataset {sub} with {key} {template}: {:?}\n{text}",
                out.status
            );
            assert!(
                text.contains(key) && text.contains(template) && text.contains(placeholder),
                "dataset {sub}: {text}"
            );
            assert!(!text.contains("panicked"), "{text}");
        }
        // The reader review opens on says the same.
        let e = Dataset::open(&dir).unwrap_err().to_string();
        assert!(e.contains(key) && e.contains(placeholder), "{e}");
    }
}

/// B1 (UX-2026-12): a decision goes to the episode on screen — the open one in the detail view, the
/// highlighted row in the table — through every view transition (open, back, move, filter, sort).
#[test]
fn every_decision_acts_on_the_highlighted_row_after_every_view_transition() {
    let (ds, mut app) = analysed(&golden("golden"));
    let decision = |app: &ReviewApp, e: i64| app.sidecar.get(e).and_then(|n| n.decision);
    // Row 1 opened, kept from the detail view.
    key(&mut app, "j");
    let fx = key(&mut app, "<Enter>");
    execute(&ds, &mut app, fx);
    key(&mut app, "a");
    assert_eq!(decision(&app, 1), Some(Decision::Keep));
    // Back to the table, down to row 2: delete hits row 2, not the episode that was open.
    key(&mut app, "<Esc>");
    key(&mut app, "j");
    assert_eq!(app.selected_episode().unwrap().episode_index, 2);
    key(&mut app, "d");
    assert_eq!(decision(&app, 2), Some(Decision::Delete));
    assert_eq!(decision(&app, 1), Some(Decision::Keep), "episode 1 changed");
    assert!(app.status.starts_with("episode 2:"), "{}", app.status);
    // Up to row 0 and needs-review; then sorted by length descending (row 0 is episode 2).
    key(&mut app, "k");
    key(&mut app, "k");
    key(&mut app, "r");
    assert_eq!(decision(&app, 0), Some(Decision::NeedsReview));
    key(&mut app, "o");
    key(&mut app, "O");
    key(&mut app, "g");
    let top = app.selected_episode().unwrap().episode_index as i64;
    key(&mut app, "a");
    assert_eq!(
        decision(&app, top),
        Some(Decision::Keep),
        "sorted top row {top}"
    );
    // A note on episode 1 (row 1 again after sorting back by index is not needed: move to it).
    while app.selected_episode().unwrap().episode_index != 1 {
        key(&mut app, "j");
    }
    key(&mut app, "n");
    typed(&mut app, "wobbly grasp");
    key(&mut app, "<Enter>");
    // Open another episode, go back, filter to the one noted row: that row is the one decided.
    key(&mut app, "g");
    let fx = key(&mut app, "<Enter>");
    execute(&ds, &mut app, fx);
    key(&mut app, "<Esc>");
    key(&mut app, "/");
    typed(&mut app, "wobbly");
    key(&mut app, "<Enter>");
    assert_eq!(app.visible.len(), 1);
    let before: Vec<_> = (0..3).map(|i| decision(&app, i)).collect();
    key(&mut app, "d");
    assert_eq!(decision(&app, 1), Some(Decision::Delete));
    for i in [0, 2] {
        assert_eq!(decision(&app, i), before[i as usize], "episode {i} changed");
    }
}

// ---- Leverage: the filter language, sort by any column, bulk marks, undo, export ----

use untether::dataset::meta::EpisodeMeta;
use untether::dataset::metrics::{EpisodeMetrics, Flag};
use untether::review::app::{Mark, Selection, SortKey};

/// A review of `n` synthetic episodes: episode i has 10 + i frames, idle i/n, jerk i, lag 10·i ms
/// (none for every 7th: metrics missing), flag `jerk` on every 5th; no dataset on disk.
fn synthetic(n: u64) -> ReviewApp {
    let episodes: Vec<EpisodeMeta> = (0..n)
        .map(|i| EpisodeMeta {
            episode_index: i,
            length: 10 + i,
            tasks: vec![if i % 2 == 0 { "pick" } else { "place" }.into()],
            ..Default::default()
        })
        .collect();
    let mut app = ReviewApp::new(
        "synthetic".into(),
        50.0,
        episodes,
        &[],
        Sidecar::default(),
        Keymap::default_keymap(),
        Theme::dark(),
    );
    let metrics = (0..n)
        .map(|i| EpisodeMetrics {
            episode_index: i,
            length: 10 + i as usize,
            idle_fraction: Some(i as f64 / n as f64),
            jerk_rms: Some(i as f64),
            lag_s: (i % 7 != 0).then_some(i as f64 * 0.01),
            flags: if i % 5 == 0 { vec![Flag::Jerk] } else { vec![] },
            ..Default::default()
        })
        .collect();
    update(&mut app, Msg::MetricsDone(Ok(metrics)));
    app
}

fn shown(app: &ReviewApp) -> Vec<u64> {
    app.visible
        .iter()
        .map(|&r| app.episodes[r].episode_index)
        .collect()
}

fn decision_of(app: &ReviewApp, e: i64) -> Option<Decision> {
    app.sidecar.get(e).and_then(|n| n.decision)
}

#[test]
fn filter_language_then_bulk_mark_then_undo() {
    let mut app = synthetic(40);
    // Numeric terms ANDed with a flag: len<30 is episodes 0..=19, flag:jerk every 5th.
    key(&mut app, "/");
    typed(&mut app, "len<30 flag:jerk");
    assert_eq!(shown(&app), vec![0, 5, 10, 15]);
    key(&mut app, "<Enter>");
    assert_eq!(app.status, "filter \"len<30 flag:jerk\": 4 of 40 episodes");
    // Ranges, lists, idle as a percentage, a negated term, words.
    for (text, want) in [
        ("10-12", vec![10, 11, 12]),
        ("ep:3,5,30-31", vec![3, 5, 30, 31]),
        ("idle>=95%", vec![38, 39]),
        ("lag>350ms !flag:any", vec![36, 37, 38, 39]),
        ("place 1-4", vec![1, 3]),
    ] {
        app.set_filter_text(text);
        assert_eq!(shown(&app), want, "{text}");
    }
    // A bad term: the status names it and the valid forms; the last good filter stays.
    key(&mut app, "/");
    for _ in 0.."place 1-4".len() {
        key(&mut app, "<Backspace>");
    }
    typed(&mut app, "len<30 jerk>x");
    let err = app
        .filter_error
        .clone()
        .expect("jerk>x does not parse")
        .to_string();
    assert!(err.starts_with("filter term \"jerk>x\""), "{err}");
    // While typing, the last text that parsed shows ("len<30 jerk": the word matches the flag).
    assert_eq!(shown(&app), vec![0, 5, 10, 15]);
    key(&mut app, "<Enter>");
    assert!(
        app.status.contains("jerk>x") && app.status.contains("decision:keep|delete|review|none"),
        "{}",
        app.status
    );
    // Enter on a bad term: the filter in force before the prompt stays.
    assert!(
        app.status.ends_with("still filtering by \"place 1-4\""),
        "{}",
        app.status
    );
    assert_eq!(shown(&app), vec![1, 3]);
    app.set_filter_text("len<30");
    assert_eq!(shown(&app).len(), 20);

    // Mark every filtered row delete: 20 > 5 asks first; n leaves them; y marks exactly them.
    key(&mut app, "V");
    assert_eq!(app.selection, Some(Selection::All));
    assert!(key(&mut app, "d").is_empty());
    let want: Vec<i64> = (0..20).collect();
    assert_eq!(
        app.mode,
        Mode::ConfirmBulk(Mark::Decide(Some(Decision::Delete)), want.clone())
    );
    key(&mut app, "n");
    assert_eq!(app.mode, Mode::Normal);
    assert!(app.sidecar.to_delete().is_empty());
    assert_eq!(
        app.selection,
        Some(Selection::All),
        "a cancel keeps the selection"
    );
    key(&mut app, "d");
    let fx = key(&mut app, "y");
    assert!(
        matches!(fx.as_slice(), [Effect::SaveSidecar(s)] if s.to_delete() == (0..20).collect::<Vec<u64>>())
    );
    assert_eq!(app.selection, None, "a bulk mark ends the selection");
    assert!(
        app.status.starts_with("20 episodes: DELETE"),
        "{}",
        app.status
    );

    // Then a label on the highlighted row, with mark-and-advance on a decision.
    key(&mut app, "<Esc>"); // nothing selected: harmless
    app.set_filter_text("");
    key(&mut app, "g");
    key(&mut app, "G");
    key(&mut app, "f");
    assert_eq!(app.sidecar.get(39).unwrap().label, "failure");
    key(&mut app, "k");
    key(&mut app, "a");
    assert_eq!(decision_of(&app, 38), Some(Decision::Keep));
    assert_eq!(
        app.selected_episode().unwrap().episode_index,
        39,
        "advanced"
    );

    // Undo, one level a press: the keep (cursor back on 38), the label, the bulk delete.
    key(&mut app, "U");
    assert_eq!(decision_of(&app, 38), None);
    assert_eq!(app.selected_episode().unwrap().episode_index, 38);
    key(&mut app, "U");
    assert!(app.sidecar.get(39).is_none());
    let fx = key(&mut app, "U");
    assert!(matches!(fx.as_slice(), [Effect::SaveSidecar(s)] if s.is_empty()));
    assert!(
        app.status.starts_with("undone: 20 episodes: DELETE"),
        "{}",
        app.status
    );
    assert!(key(&mut app, "U").is_empty());
    assert_eq!(app.status, "nothing to undo");
}

#[test]
fn range_marks_and_mark_and_advance() {
    let mut app = synthetic(40);
    // d on one row marks it and moves on; d on the next as well; d again on a marked row clears it
    // and stays.
    key(&mut app, "d");
    key(&mut app, "d");
    assert_eq!(app.selected_episode().unwrap().episode_index, 2);
    assert_eq!(
        (decision_of(&app, 0), decision_of(&app, 1)),
        (Some(Decision::Delete), Some(Decision::Delete))
    );
    key(&mut app, "k");
    key(&mut app, "d");
    assert_eq!(decision_of(&app, 1), None);
    assert_eq!(
        app.selected_episode().unwrap().episode_index,
        1,
        "a clear stays"
    );
    // Off: the cursor stays.
    key(&mut app, "M");
    key(&mut app, "r");
    assert_eq!(app.selected_episode().unwrap().episode_index, 1);
    key(&mut app, "M");

    // A range from episode 3 down to 6 (4 rows, no question), kept; the selection ends.
    while app.selected_episode().unwrap().episode_index != 3 {
        key(&mut app, "j");
    }
    key(&mut app, "v");
    for _ in 0..3 {
        key(&mut app, "j");
    }
    assert!(screen(&app, 80, 24).contains("4 selected"));
    key(&mut app, "a");
    for e in 3..=6 {
        assert_eq!(decision_of(&app, e), Some(Decision::Keep), "episode {e}");
    }
    assert_eq!((decision_of(&app, 2), decision_of(&app, 7)), (None, None));
    assert_eq!(app.selection, None);
    assert_eq!(
        app.selected_episode().unwrap().episode_index,
        6,
        "a bulk mark does not advance"
    );
    // The same range again with the same key clears it (the toggle of one row, for all).
    key(&mut app, "v");
    for _ in 0..3 {
        key(&mut app, "k");
    }
    key(&mut app, "a");
    assert!((3..=6).all(|e| decision_of(&app, e).is_none()));
    // Upwards past a few rows asks; Esc cancels the range itself.
    key(&mut app, "G");
    key(&mut app, "v");
    key(&mut app, "<PageUp>");
    key(&mut app, "r");
    assert_eq!(
        app.mode,
        Mode::ConfirmBulk(
            Mark::Decide(Some(Decision::NeedsReview)),
            (29..=39).collect()
        )
    );
    key(&mut app, "y");
    assert!((29..=39).all(|e| decision_of(&app, e) == Some(Decision::NeedsReview)));
    key(&mut app, "v");
    key(&mut app, "<Esc>");
    assert_eq!(app.selection, None);
    // "Delete every failure label": filter the label, select all, delete.
    app.sidecar.edit(12, |n| n.label = "failure".into());
    app.sidecar.edit(20, |n| n.label = "failure".into());
    app.set_filter_text("label:failure");
    key(&mut app, "V");
    key(&mut app, "d");
    assert_eq!(app.sidecar.to_delete(), vec![0, 12, 20]);
}

#[test]
fn sort_by_any_column_with_the_indicator_in_the_header() {
    let mut app = synthetic(30);
    let header = |app: &ReviewApp, w: u16| screen(app, w, 24).lines().nth(2).unwrap().to_string();
    assert!(header(&app, 80).contains("ep▲"), "{}", header(&app, 80));
    // > moves along the header: len, then dur.
    key(&mut app, ">");
    assert_eq!(app.sort, SortKey::Length);
    assert!(header(&app, 80).contains("len▲") && !header(&app, 80).contains("ep▲"));
    key(&mut app, "O");
    assert!(header(&app, 80).contains("len▼"), "{}", header(&app, 80));
    assert_eq!(shown(&app)[0], 29);
    // < back past ep wraps to the last column (note, shown at 110 columns and more).
    key(&mut app, "<");
    key(&mut app, "<");
    assert_eq!(app.sort, SortKey::Note);
    assert!(header(&app, 120).contains("note▼"), "{}", header(&app, 120));
    // Lag, descending: episodes without a lag (every 7th) last whatever the direction.
    while app.sort != SortKey::Lag {
        key(&mut app, "o");
    }
    let order = shown(&app);
    assert_eq!(&order[..3], &[29, 27, 26]);
    assert_eq!(&order[order.len() - 5..], &[0, 7, 14, 21, 28]);
    key(&mut app, "O");
    let order = shown(&app);
    assert_eq!(&order[..3], &[1, 2, 3]);
    assert_eq!(&order[order.len() - 5..], &[0, 7, 14, 21, 28]);
    assert!(header(&app, 80).contains("lag ms▲"), "{}", header(&app, 80));
    assert!(app.status.contains("sorted by lag ▲"), "{}", app.status);
}

#[test]
fn an_empty_filtered_table_says_why() {
    let mut app = synthetic(10);
    app.set_filter_text("len>1000");
    let s = screen(&app, 80, 24);
    assert!(s.contains("no episode matches filter \"len>1000\""), "{s}");
    assert!(s.contains("episodes 0/10"), "{s}");
}

#[test]
fn snapshot_bulk_selection_and_filter_error_80x24() {
    let mut app = synthetic(12);
    app.sidecar.edit(3, |n| n.label = "failure".into());
    key(&mut app, "j");
    key(&mut app, "v");
    key(&mut app, "j");
    key(&mut app, "j");
    insta::assert_snapshot!("bulk_range_80x24", screen(&app, 80, 24));
    key(&mut app, "<Esc>");
    key(&mut app, "/");
    typed(&mut app, "idle>50");
    insta::assert_snapshot!("filter_error_80x24", screen(&app, 80, 24));
    key(&mut app, "<Esc>");
    key(&mut app, "?");
    insta::assert_snapshot!("help_table_80x24", screen(&app, 80, 24));
}

#[test]
fn delete_from_review_and_keep_list_from_the_cli() {
    let (_tmp, dir) = temp_copy("golden");
    let mut sc = Sidecar::default();
    sc.edit(0u64, |n| n.decision = Some(Decision::Keep));
    sc.edit(1u64, |n| n.decision = Some(Decision::Delete));
    sc.edit(2u64, |n| {
        n.trim = Some([0, 20]);
        n.note = "slow start".into();
    });
    sc.save(&dir).unwrap();
    let run = |args: &[&str]| {
        let out = untether_cmd().args(args).arg(&dir).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    // The keep-list: JSON by default, one a line with --text, only the kept with --only-keep.
    let j: serde_json::Value = serde_json::from_str(&run(&["dataset", "keep-list"])).unwrap();
    assert_eq!(j["episodes"], serde_json::json!([0, 2]));
    assert_eq!(j["delete"], serde_json::json!([1]));
    assert_eq!(j["undecided"], serde_json::json!([2]));
    assert_eq!(j["trims"], serde_json::json!({"2": [0, 20]}));
    assert_eq!(j["total_episodes"], 3);
    assert_eq!(run(&["dataset", "keep-list", "--text"]), "0\n2\n");
    let file = dir.parent().unwrap().join("keep.txt");
    let f = file.to_str().unwrap();
    assert_eq!(
        run(&["dataset", "keep-list", "--only-keep", "--text", "-o", f]),
        ""
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "0\n");

    // --from-review deletes what review marked and applies its trims, and prints the index map.
    let out = run(&["dataset", "delete", "--from-review"]);
    assert!(
        out.contains("deleted episodes [1], trimmed 2 to frames 0..20"),
        "{out}"
    );
    assert!(
        out.contains("index map (old → new): 0 unchanged, 2 → 1"),
        "{out}"
    );
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(
        ds.episodes.iter().map(|e| e.length).collect::<Vec<_>>(),
        vec![20, 20]
    );
    // The notes followed their episodes; the trim is done.
    let sc = Sidecar::load(&dir).unwrap();
    assert_eq!(sc.get(0).unwrap().decision, Some(Decision::Keep));
    assert_eq!(sc.get(1).unwrap().note, "slow start");
    assert_eq!(sc.get(1).unwrap().trim, None);
    assert!(full_check(&dir).is_clean());
    // Nothing marked any more: nothing to do, exit 0.
    let out = untether_cmd()
        .args(["dataset", "delete", "--from-review"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing to do"));
    // --episodes takes ranges now, and prints the map too; a bad list names itself.
    let out = run(&["dataset", "delete", "--episodes", "0-0"]);
    assert!(out.contains("index map (old → new): 1 → 0"), "{out}");
    let bad = untether_cmd()
        .args(["dataset", "delete", "--episodes", "x"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("\"x\" in the episode list"));
}

#[test]
fn review_apply_reports_the_index_map() {
    let mut app = synthetic(6);
    let after: Vec<EpisodeMeta> = app
        .episodes
        .iter()
        .filter(|e| e.episode_index != 2)
        .cloned()
        .collect();
    key(&mut app, "U"); // nothing to undo yet
    app.sidecar
        .edit(2u64, |n| n.decision = Some(Decision::Delete));
    update(&mut app, Msg::DeleteDone(Ok((vec![2], vec![], after))));
    assert!(
        app.status.contains("old → new: 0-1 unchanged, 3-5 → 2-4"),
        "{}",
        app.status
    );
    assert_eq!(
        app.applied,
        vec!["deleted episodes [2]; index map (old → new): 0-1 unchanged, 3-5 → 2-4".to_string()]
    );
    assert!(app.undo.is_empty());
}

#[test]
fn filter_500_rows_is_cheap() {
    let mut app = synthetic(500);
    for e in (0..500).step_by(3) {
        app.sidecar.edit(e as u64, |n| n.note = format!("note {e}"));
    }
    let text = "len>=30 idle<0.9 !flag:any decision:none note 1-400";
    let filter = untether::review::filter::Filter::parse(text).unwrap();
    app.set_filter_text(text);
    let n = app.visible.len();
    assert!(n > 50 && n < 400, "{n}");
    let t = std::time::Instant::now();
    let runs = 200;
    for _ in 0..runs {
        app.set_filter_text(text);
    }
    let per_refresh = t.elapsed() / runs;
    let t = std::time::Instant::now();
    for _ in 0..runs {
        std::hint::black_box(app.matching_rows());
    }
    let per_filter = t.elapsed() / runs;
    eprintln!("500 rows, {n} match: filter {per_filter:?}, parse + filter + sort {per_refresh:?}");
    assert_eq!(app.filter_pred, filter);
    // Far below a frame even in a debug build on a loaded machine.
    assert!(
        per_refresh < std::time::Duration::from_millis(30),
        "{per_refresh:?}"
    );
}

/// A review of three 640x480 cameras over 4 synthetic episodes of 100 frames (no dataset on disk).
fn three_cameras() -> ReviewApp {
    let episodes: Vec<EpisodeMeta> = (0..4)
        .map(|i| EpisodeMeta {
            episode_index: i,
            length: 100,
            ..Default::default()
        })
        .collect();
    let cams: Vec<untether::dataset::meta::Feature> =
        ["cam_high", "cam_left_wrist", "cam_right_wrist"]
            .iter()
            .map(|c| untether::dataset::meta::Feature {
                key: format!("observation.images.{c}"),
                dtype: "video".into(),
                shape: vec![480, 640, 3],
                ..Default::default()
            })
            .collect();
    ReviewApp::new(
        "cams".into(),
        50.0,
        episodes,
        &cams,
        Sidecar::default(),
        Keymap::default_keymap(),
        Theme::dark(),
    )
}

fn decode_fx(fx: &[Effect]) -> Option<(Vec<String>, usize, bool, f64)> {
    fx.iter().find_map(|e| match e {
        Effect::DecodeFrame {
            cameras,
            frame,
            playing,
            speed,
            ..
        } => Some((cameras.clone(), *frame, *playing, *speed)),
        _ => None,
    })
}

fn frame_msg(camera: &str, episode: u64, frame: usize) -> Msg {
    Msg::FrameDecoded {
        episode_index: episode,
        camera: camera.into(),
        frame,
        result: Ok(Arc::new(untether::dataset::video::Frame {
            width: 64,
            height: 48,
            rgb: vec![90; 64 * 48 * 3],
        })),
    }
}

#[test]
fn camera_grid_full_view_and_speeds() {
    let mut app = three_cameras();
    let fx = key(&mut app, "<Enter>");
    let (cams, frame, playing, speed) = decode_fx(&fx).unwrap();
    assert_eq!(cams, vec!["observation.images.cam_high"]);
    assert_eq!((frame, playing, speed), (0, false, 1.0));
    // All cameras on one transport, then back to the one picked with `c`.
    let (cams, ..) = decode_fx(&key(&mut app, "C")).unwrap();
    assert_eq!(cams.len(), 3);
    key(&mut app, "C");
    key(&mut app, "c");
    let (cams, ..) = decode_fx(&key(&mut app, "l")).unwrap();
    assert_eq!(cams, vec!["observation.images.cam_left_wrist"]);
    key(&mut app, "C");
    // Speeds clamp at 0.5× and 4×, and say so.
    for _ in 0..5 {
        key(&mut app, ".");
    }
    assert_eq!(app.speed(), 4.0);
    assert_eq!(app.status, "playback 4×");
    for _ in 0..5 {
        key(&mut app, ",");
    }
    assert_eq!(app.speed(), 0.5);
    key(&mut app, ".");
    assert_eq!(app.speed(), 1.0);
    // Full view hides the plots: the camera tiles take the width.
    key(&mut app, "m");
    assert!(app.camera_full);
    // The column where a camera's title starts.
    let column_of = |s: &str, name: &str| {
        s.lines()
            .find_map(|l| l.find(name).map(|b| l[..b].chars().count()))
            .unwrap_or_else(|| panic!("{name} not on the screen:\n{s}"))
    };
    let s = screen(&app, 120, 40);
    assert_eq!(s.matches("cam_").count(), 3, "{s}");
    assert!(
        column_of(&s, "cam_left_wrist") >= 60,
        "the full view spans the width:\n{s}"
    );
    key(&mut app, "m");
    let s = screen(&app, 120, 40);
    assert_eq!(s.matches("cam_").count(), 3, "{s}");
    assert!(
        column_of(&s, "cam_left_wrist") < 60,
        "beside the plots:\n{s}"
    );
    // A dataset with one camera says why there is no grid.
    let (_ds, mut one) = analysed(&golden("golden"));
    key(&mut one, "<Enter>");
    assert!(key(&mut one, "C").is_empty());
    assert_eq!(one.status, "this dataset has one camera");
}

#[test]
fn playback_counts_frames_drawn_in_time_and_dropped() {
    let mut app = three_cameras();
    key(&mut app, "<Enter>");
    key(&mut app, "C");
    key(&mut app, "<Space>");
    assert!(app.detail.as_ref().unwrap().playing);
    // At 1× and 50 fps the next frame is due in 20 ms: the runner sleeps no longer.
    let due = app.until_next_frame().unwrap();
    assert!((due - 0.02).abs() < 1e-9, "{due}");
    let cams: Vec<String> = app.cameras.iter().map(|c| c.key.clone()).collect();
    // The clock waits (a cold decoder) until every camera shows the starting frame: nothing is
    // dropped meanwhile.
    for c in &cams[..2] {
        update(&mut app, frame_msg(c, 0, 0));
    }
    for _ in 0..5 {
        assert!(update(&mut app, Msg::Tick { dt_s: 0.1 }).is_empty());
    }
    assert_eq!(app.detail.as_ref().unwrap().frame, 0);
    update(&mut app, frame_msg(&cams[2], 0, 0));
    assert!(
        update(&mut app, Msg::Tick { dt_s: 0.1 }).is_empty(),
        "the clock starts now"
    );
    assert_eq!(app.detail.as_ref().unwrap().play_due, 3);
    // Ten frames, each on time on every camera.
    for f in 1..=10 {
        let (_, frame, playing, _) =
            decode_fx(&update(&mut app, Msg::Tick { dt_s: 0.02 })).unwrap();
        assert_eq!((frame, playing), (f, true));
        for c in &cams {
            update(&mut app, frame_msg(c, 0, f));
        }
    }
    let d = app.detail.as_ref().unwrap();
    assert_eq!((d.play_due, d.play_shown), (33, 33));
    assert_eq!(d.dropped(), 0.0);
    // A late tick skips two frames (never decoded: dropped), and one camera is late for the next.
    update(&mut app, Msg::Tick { dt_s: 0.06 });
    for c in &cams {
        update(&mut app, frame_msg(c, 0, 13));
    }
    update(&mut app, Msg::Tick { dt_s: 0.02 });
    update(&mut app, frame_msg(&cams[0], 0, 14));
    update(&mut app, frame_msg(&cams[1], 0, 14));
    update(&mut app, Msg::Tick { dt_s: 0.02 });
    update(&mut app, frame_msg(&cams[2], 0, 14));
    let d = app.detail.as_ref().unwrap();
    assert_eq!(d.frame, 15);
    assert_eq!(d.play_due, 33 + 9 + 3 + 3);
    assert_eq!(d.play_shown, 33 + 3 + 2);
    let s = screen(&app, 120, 40);
    assert!(s.contains("% dropped"), "{s}");
    // 2×: the frames come twice as often; pausing stops the clock.
    key(&mut app, ".");
    let due = app.until_next_frame().unwrap();
    assert!(due <= 0.01 + 1e-9, "{due}");
    key(&mut app, "<Space>");
    assert!(app.until_next_frame().is_none());
}

/// The decoders: one persistent ffmpeg per camera, reading ahead. Every frame they hand out equals the
/// one-shot decode of the same frame (full size), stepping forward, back, jumping and changing episode.
#[test]
fn the_video_service_serves_the_frames_one_shot_decoding_gives() {
    use std::time::Duration;
    use untether::review::video::{await_frames, VideoService, Want};
    let ds = Arc::new(Dataset::open(&golden("golden")).unwrap());
    let cam = "observation.images.cam_high".to_string();
    let (tx, rx) = crossbeam_channel::unbounded();
    let svc = VideoService::start(ds.clone(), std::slice::from_ref(&cam), tx);
    svc.set_size(&cam, (128, 96));
    let get = |ep: u64, frame: usize| {
        let episode = ds.episode(ep).unwrap().clone();
        svc.want(
            std::slice::from_ref(&cam),
            &Want {
                episode: episode.clone(),
                frame,
                playing: false,
                speed: 1.0,
            },
        );
        let (_, got) = await_frames(&rx, ep, frame, 1, Duration::from_secs(60))
            .unwrap()
            .remove(0);
        let got = got.expect("decoded");
        let want = ds.load_frame(&episode, &cam, frame).unwrap();
        assert_eq!((got.width, got.height), (want.width, want.height));
        assert!(
            got.rgb == want.rgb,
            "episode {ep} frame {frame}: the persistent decoder differs from the one-shot decode"
        );
    };
    for (ep, frame) in [
        (1, 0),
        (1, 1),
        (1, 2),
        (1, 10),
        (1, 9),
        (1, 3),
        (1, 24),
        (0, 5),
        (2, 24),
        (2, 0),
        (1, 12),
    ] {
        get(ep, frame);
    }
    // Past the end: an error that says so, not a hang.
    let episode = ds.episode(1).unwrap().clone();
    svc.want(
        std::slice::from_ref(&cam),
        &Want {
            episode,
            frame: 25,
            playing: false,
            speed: 1.0,
        },
    );
    let (_, r) = await_frames(&rx, 1, 25, 1, Duration::from_secs(60))
        .unwrap()
        .remove(0);
    let e = r.err().unwrap();
    assert!(e.contains("past the end of episode 1"), "{e}");
}

// ---------------------------------------------------------------- the plot panel

use untether::dataset::columns::Series;
use untether::dataset::meta::Feature;
use untether::dataset::read::EpisodeSeries;

const ALOHA_JOINTS: [&str; 7] = [
    "waist",
    "shoulder",
    "elbow",
    "forearm_roll",
    "wrist_angle",
    "wrist_rotate",
    "gripper",
];
const PLOT_FRAMES: usize = 200;
const PLOT_CURSOR: usize = 120;

/// Joint `k`'s state at frame `r`: every joint its own curve.
fn plot_state(r: usize, k: usize) -> f32 {
    k as f32 * 0.1 + (r as f32 * 0.03 + k as f32).sin() * 0.5
}

/// The action leads the state by 0.05 on every joint.
fn plot_action(r: usize, k: usize) -> f32 {
    plot_state(r, k) + 0.05
}

/// One episode of 4 s at 50 fps with the ALOHA state and action, the teleop telemetry (the left arm
/// blocked over frames 100..140) and a camera, open in the detail view at frame 120.
fn plot_app() -> ReviewApp {
    let joints: Vec<String> = ["left", "right"]
        .iter()
        .flat_map(|s| ALOHA_JOINTS.iter().map(move |j| format!("{s}_{j}")))
        .collect();
    let tele = untether::runtime::teleop_names();
    let feature = |key: &str, names: &[String]| Feature {
        key: key.into(),
        dtype: "float32".into(),
        shape: vec![names.len()],
        names: serde_json::json!(names),
        info: None,
    };
    let camera = Feature {
        key: "observation.images.cam_high".into(),
        dtype: "video".into(),
        shape: vec![48, 64, 3],
        names: serde_json::json!(["height", "width", "channels"]),
        info: None,
    };
    let features = [
        feature("observation.state", &joints),
        feature("action", &joints),
        feature("observation.teleop", &tele),
        camera,
    ];
    let episodes = vec![EpisodeMeta {
        episode_index: 0,
        length: PLOT_FRAMES as u64,
        tasks: vec!["reach".into()],
        ..Default::default()
    }];
    let mut app = ReviewApp::new(
        "plots".into(),
        50.0,
        episodes,
        &features,
        Sidecar::default(),
        Keymap::default_keymap(),
        Theme::dark(),
    );
    let series = |dim: usize, v: &dyn Fn(usize, usize) -> f32| Series {
        dim,
        values: (0..PLOT_FRAMES)
            .flat_map(|r| (0..dim).map(move |k| (r, k)))
            .map(|(r, k)| v(r, k))
            .collect(),
    };
    let blocked = tele.iter().position(|n| n == "left_blocked").unwrap();
    let lead = tele.iter().position(|n| n == "left_lead").unwrap();
    let telemetry = move |r: usize, k: usize| {
        if k == blocked {
            f32::from(u8::from((100..140).contains(&r)))
        } else if k == lead {
            r as f32 * 0.001
        } else {
            0.0
        }
    };
    let columns = [
        ("observation.state", series(14, &plot_state)),
        ("action", series(14, &plot_action)),
        ("observation.teleop", series(tele.len(), &telemetry)),
    ]
    .into_iter()
    .map(|(k, s)| (k.to_string(), s))
    .collect();
    key(&mut app, "<Enter>");
    update(
        &mut app,
        Msg::EpisodeLoaded {
            episode_index: 0,
            result: Ok(EpisodeSeries {
                episode_index: 0,
                len: PLOT_FRAMES,
                columns,
            }),
        },
    );
    app.detail.as_mut().unwrap().frame = PLOT_CURSOR;
    app
}

/// The legend lines naming `label` (its glyph, then the name), top to bottom.
fn legend_lines_of<'a>(screen: &'a str, glyph: &str, label: &str) -> Vec<&'a str> {
    screen
        .lines()
        .filter(|l| l.contains(&format!("{glyph} {label} ")))
        .collect()
}

#[test]
fn all_dimensions_by_arm_with_legends_that_are_the_values_at_the_cursor() {
    for (w, h) in [(120u16, 40u16), (80, 24)] {
        let app = plot_app();
        let s = screen(&app, w, h);
        insta::assert_snapshot!(format!("plot_all_dims_{w}x{h}"), s);
        assert!(s.contains("observation.state [all 14]") || s.contains("state [all 14]"));
        assert_eq!(s.matches("left arm").count(), 1, "{s}");
        assert_eq!(s.matches("right arm").count(), 1, "{s}");
        let left_row = s.lines().position(|l| l.contains("left arm")).unwrap();
        let right_row = s.lines().position(|l| l.contains("right arm")).unwrap();
        assert!(left_row < right_row, "the left arm's chart is above");
        for (j, name) in ALOHA_JOINTS.iter().enumerate() {
            // Each joint once per arm, whole, with its value at the cursor.
            let lines = legend_lines_of(&s, "━", name);
            assert_eq!(lines.len(), 2, "{name} at {w}x{h}:\n{s}");
            for (arm, line) in lines.iter().enumerate() {
                let v = format!("{:.3}", plot_state(PLOT_CURSOR, arm * 7 + j));
                assert!(line.contains(&v), "{name} {v} at {w}x{h}: {line}");
            }
        }
        // The values line under the plot is gone: the legends hold the values.
        assert!(!s.contains("left_waist="), "{s}");
        // The plot's keys are in the footer, whole, at both sizes.
        let footer = s.lines().last().unwrap();
        for hint in ["? help", "] dim", "t overlay", "+/- zoom", "y y fit"] {
            assert!(footer.contains(hint), "{hint} at {w}x{h}: {footer}");
        }
    }
}

#[test]
fn the_legends_fit_under_the_telemetry_line_and_tiny_screens_do_not_panic() {
    let mut app = plot_app();
    let findings = EpisodeMetrics {
        episode_index: 0,
        length: PLOT_FRAMES,
        teleop: vec!["left arm blocked 0.80 s at 2.00 s".into()],
        ..Default::default()
    };
    update(&mut app, Msg::MetricsDone(Ok(vec![findings])));
    let s = screen(&app, 80, 24);
    assert!(s.contains("teleop: left arm blocked"), "{s}");
    for (j, name) in ALOHA_JOINTS.iter().enumerate() {
        let lines = legend_lines_of(&s, "━", name);
        assert_eq!(lines.len(), 2, "{name}:\n{s}");
        for (arm, line) in lines.iter().enumerate() {
            let v = format!("{:.3}", plot_state(PLOT_CURSOR, arm * 7 + j));
            assert!(line.contains(&v), "{name} {v}: {line}");
        }
    }
    for keys in [&[][..], &["]", "t"], &["<Tab>", "<Tab>"], &["+", "+", "y"]] {
        let mut app = plot_app();
        for k in keys {
            key(&mut app, k);
        }
        for (w, h) in [(40u16, 12u16), (30, 8), (80, 10), (12, 5)] {
            screen(&app, w, h);
        }
    }
}

/// Scaled frames: the decoder fits the panel's pixels and keeps the aspect.
#[test]
fn frames_are_decoded_at_the_panel_size() {
    use std::time::Duration;
    use untether::review::video::{await_frames, VideoService, Want};
    let ds = Arc::new(Dataset::open(&golden("golden")).unwrap());
    let cam = "observation.images.cam_high".to_string();
    let (tx, rx) = crossbeam_channel::unbounded();
    let svc = VideoService::start(ds.clone(), std::slice::from_ref(&cam), tx);
    svc.set_size(&cam, (40, 60));
    svc.want(
        std::slice::from_ref(&cam),
        &Want {
            episode: ds.episode(0).unwrap().clone(),
            frame: 3,
            playing: true,
            speed: 2.0,
        },
    );
    let (_, r) = await_frames(&rx, 0, 3, 1, Duration::from_secs(60))
        .unwrap()
        .remove(0);
    let f = r.unwrap();
    assert_eq!((f.width, f.height), (40, 30));
    assert_eq!(f.rgb.len(), 40 * 30 * 3);
}

/// A whole triage in a real terminal (tmux), as a user does it: open our own 3-camera recording,
/// filter, mark a range in bulk, watch an episode with all cameras playing, apply with `--out`, quit;
/// the result is what was meant and loads in the real lerobot; the original is untouched.
#[test]
fn a_whole_triage_in_tmux_ends_with_the_dataset_meant() {
    use crate::support::{validate_with_lerobot, Tmux};
    use std::time::Duration;
    let tmp = tempfile::tempdir().unwrap();
    let mut script = Script::new();
    for i in 0..6 {
        let t = 0.2 + i as f64 * 1.0;
        script = script
            .tap(t, "circle", 0.05)
            .axis(t + 0.1, "left_y", if i % 2 == 0 { 0.8 } else { -0.8 })
            .tap(t + 0.7, "circle", 0.05);
    }
    let script = script.end(6.5).write(&tmp.path().join("takes.jsonl"));
    let dir = tmp.path().join("takes");
    crate::support::record_headless(&script, &dir, "pick up the tube");
    assert_eq!(Dataset::open(&dir).unwrap().episodes.len(), 6);
    let out = tmp.path().join("kept");
    let bin = env!("CARGO_BIN_EXE_untether");
    let shell = format!(
        "XDG_CONFIG_HOME={0}/cfg {bin} review {1} --out {2}; echo EXIT=$?; sleep 60",
        tmp.path().display(),
        dir.display(),
        out.display()
    );
    let t = Tmux::start(120, 40, &shell);
    let long = Duration::from_secs(60);
    t.wait_for_all(&["6 episodes", "decision"], long);
    // Filter to episodes 1-3, select them all, mark them for deletion in one key.
    t.keys(&["/"]);
    t.literal("1-3");
    t.keys(&["Enter"]);
    t.wait_for("3 of 6 episodes", long);
    t.keys(&["V"]);
    t.keys(&["d"]);
    t.wait_for_all(&["DELETE"], long);
    // Back to every episode; open episode 0 and play all cameras.
    t.keys(&["/"]);
    t.keys(&["Escape"]);
    t.wait_for("ep", long);
    t.keys(&["g", "Enter"]);
    t.wait_for("cam_high", long);
    t.keys(&["C"]);
    t.wait_for_all(&["cam_high", "cam_left_wrist", "cam_right_wrist"], long);
    t.keys(&["Space"]);
    let s = t.wait_for("% dropped", long);
    assert!(s.contains("▶"), "{s}");
    // Frames arrive while it plays: some camera title shows a frame past 0.
    crate::support::wait_until(
        "a camera title past frame 0",
        long,
        Duration::from_millis(100),
        || {
            let s = t.screen();
            s.lines()
                .any(|l| l.contains("cam_") && l.contains("· frame ") && !l.contains("· frame 0 "))
                .then_some(())
        },
    );
    t.keys(&["Escape"]);
    // Apply the marks to a new dataset beside the original.
    t.keys(&["D"]);
    let s = t.wait_for("apply the marks", long);
    assert!(s.contains("Delete 3 episode(s): 1, 2, 3?"), "{s}");
    assert!(s.contains("stays as it is"), "the --out text (S2): {s}");
    t.keys(&["y"]);
    let s = t.wait_for("old → new", Duration::from_secs(180));
    assert!(
        s.contains("written to") && s.contains("takes is unchanged"),
        "{s}"
    );
    t.keys(&["q"]);
    t.wait_for("EXIT=0", long);
    let kept = Dataset::open(&out).unwrap();
    assert_eq!(kept.episodes.len(), 3, "episodes 1-3 deleted");
    assert_eq!(
        Dataset::open(&dir).unwrap().episodes.len(),
        6,
        "original untouched"
    );
    let rep = full_check(&out);
    assert!(rep.problems.is_empty(), "{:#?}", rep.problems);
    validate_with_lerobot(&out);
}

#[test]
fn the_overlay_draws_action_over_state_of_one_joint() {
    for (w, h) in [(120u16, 40u16), (80, 24)] {
        let mut app = plot_app();
        key(&mut app, "t");
        assert!(app.status.contains("one joint at a time"), "{}", app.status);
        let all = screen(&app, w, h);
        assert!(
            !all.contains("· overlay"),
            "not drawn over all dimensions: {all}"
        );
        key(&mut app, "]");
        key(&mut app, "]");
        let s = screen(&app, w, h);
        insta::assert_snapshot!(format!("plot_overlay_{w}x{h}"), s);
        assert!(
            s.contains("[left_shoulder]") && s.contains("overlay"),
            "{s}"
        );
        let state = format!("━ state {:.3}", plot_state(PLOT_CURSOR, 1));
        let action = format!("• action {:.3}", plot_action(PLOT_CURSOR, 1));
        assert!(s.contains(&state) && s.contains(&action), "{s}");
        assert!(s.contains("lead 0.050"), "{s}");
        // The action's dots are drawn in the chart, not only in the legend.
        assert!(s.matches('•').count() > 10, "{s}");
        // Off again: one curve.
        key(&mut app, "t");
        let s = screen(&app, w, h);
        assert!(
            !s.contains("• action") && s.contains("━ left_shoulder"),
            "{s}"
        );
    }
    // From the action's page the pair is the same, the state still drawn as the line.
    let mut app = plot_app();
    key(&mut app, "<Tab>");
    key(&mut app, "]");
    key(&mut app, "t");
    assert_eq!(
        app.status,
        "overlay: observation.state over action of left_waist"
    );
    let s = screen(&app, 120, 40);
    assert!(s.contains(&format!("━ state {:.3}", plot_state(PLOT_CURSOR, 0))));
    assert!(s.contains(&format!("• action {:.3}", plot_action(PLOT_CURSOR, 0))));
}

#[test]
fn the_time_window_zooms_around_the_cursor_and_the_y_axis_fits_it() {
    let y_range = |from: usize, to: usize| {
        let v: Vec<f32> = (from..to).map(|r| plot_state(r, 0)).collect();
        let lo = v.iter().copied().fold(f32::INFINITY, f32::min) as f64;
        let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
        (format!("{lo:.2}"), format!("{hi:.2}"))
    };
    for (w, h) in [(120u16, 40u16), (80, 24)] {
        let mut app = plot_app();
        key(&mut app, "]");
        let whole = screen(&app, w, h);
        assert!(!whole.contains("window"), "{whole}");
        assert!(
            whole.contains("0.00 s") && whole.contains("3.98 s"),
            "{whole}"
        );
        key(&mut app, "+");
        assert_eq!(app.detail.as_ref().unwrap().plot.window, Some(100));
        let s = screen(&app, w, h);
        insta::assert_snapshot!(format!("plot_zoomed_{w}x{h}"), s);
        // 100 frames around frame 120: 70..170, 1.40 s to 3.38 s.
        if w >= 120 {
            assert!(s.contains("window 2.00 s of 4.00 s"), "{s}");
        } else {
            assert!(s.contains("2.00/4.00 s"), "{s}");
        }
        assert!(s.contains("1.40 s") && s.contains("3.38 s"), "{s}");
        // The y axis spans the episode until it fits the window.
        let (lo, hi) = y_range(0, PLOT_FRAMES);
        assert!(s.contains(&lo) && s.contains(&hi), "{lo} {hi}: {s}");
        key(&mut app, "y");
        let s = screen(&app, w, h);
        let (lo, hi) = y_range(70, 170);
        assert!(
            s.contains("y fit") && s.contains(&lo) && s.contains(&hi),
            "{lo} {hi}: {s}"
        );
        // At the end of the episode the window stops at it.
        app.detail.as_mut().unwrap().frame = PLOT_FRAMES - 1;
        let s = screen(&app, w, h);
        assert!(s.contains("2.00 s") && s.contains("3.98 s"), "{s}");
        key(&mut app, "-");
        assert!(!screen(&app, w, h).contains("window"));
    }
}

#[test]
fn the_teleop_telemetry_plots_by_arm_with_its_names() {
    for (w, h) in [(120u16, 40u16), (80, 24)] {
        let mut app = plot_app();
        key(&mut app, "<Tab>");
        key(&mut app, "<Tab>");
        let s = screen(&app, w, h);
        insta::assert_snapshot!(format!("plot_teleop_{w}x{h}"), s);
        assert!(s.contains("teleop [all 20]"), "{s}");
        assert!(s.contains("left arm") && s.contains("right arm") && s.contains("other"));
        // The left arm is blocked at the cursor (a flag: a whole number), the right one is not.
        let blocked: Vec<&str> = s.lines().filter(|l| l.contains(" block")).collect();
        assert_eq!(blocked.len(), 2, "{s}");
        assert!(
            blocked[0].contains(" 1") && !blocked[1].contains(" 1"),
            "{blocked:?}"
        );
        let lead = format!("{:.3}", PLOT_CURSOR as f32 * 0.001);
        assert!(s.contains(&lead), "{lead}: {s}");
        assert!(s.contains("speed") && s.contains("mode"), "{s}");
    }
}

/// A broken user keymap is said on the first screen (status line and header), not only inside the
/// problems overlay (UX S7), at 80x24.
#[test]
fn a_broken_user_keymap_is_shown_on_the_first_screen() {
    let (_ds, mut app) = analysed(&golden("golden"));
    let w =
        "keymap.toml:3: unknown action \"fly\" (running on the defaults until the file is fixed)";
    app.add_startup_warnings(vec![w.into()]);
    let s = screen(&app, 80, 24);
    assert!(s.contains("check ok  ⚠ 1 (p)"), "{s}");
    assert!(s.contains("keymap.toml:3: unknown action"), "{s}");
    key(&mut app, "p");
    let s = screen(&app, 80, 24);
    assert!(s.contains("unknown action"), "{s}");
}
