//! Lossless dataset edits (issue 13): a delete copies the kept episodes' packets without decoding (each
//! episode of a v3.0 video file starts on a keyframe), so their decoded frames are bit-identical to the
//! source's; where a kept run starts inside a GOP only its frames up to the next keyframe are
//! re-encoded with the file's own codec (the rest copied), the whole run where that cannot be, with
//! libaom for AV1 frames below libsvtav1's 64 px, and the report says so. Every result passes the real lerobot
//! validator.

use crate::support::{copy_dir, golden, validate_with_lerobot as validate};
use std::path::Path;
use std::process::Command;
use untether::dataset::load::read_episodes;
use untether::dataset::meta::{Info, Parse};
use untether::dataset::mp4::read_samples;
use untether::dataset::video::probe;
use untether::dataset::{delete_episodes, DeleteOptions};

const CAM: &str = "observation.images.cam_high";

/// Every frame of a video file as the decoder gives it (its own pixel format, no conversion): frame k
/// is `out[k]`.
fn decoded_frames(path: &Path) -> Vec<Vec<u8>> {
    let p = probe(path).unwrap();
    let out = crate::support::decode_raw(path, "yuv420p");
    let size = (p.width * p.height * 3 / 2) as usize;
    assert_eq!(out.len() % size, 0);
    let frames: Vec<Vec<u8>> = out.chunks(size).map(<[u8]>::to_vec).collect();
    assert_eq!(frames.len() as u64, p.frames(), "{}", path.display());
    frames
}

fn video(dir: &Path) -> std::path::PathBuf {
    let info = Info::load(dir).unwrap();
    dir.join(info.video_file(CAM, 0, 0))
}

/// The source frames of `keep` (episode indices), in order, by their from/to timestamps.
fn kept_frames(dir: &Path, keep: &[u64]) -> Vec<Vec<u8>> {
    let info = Info::load(dir).unwrap();
    let eps = read_episodes(dir, &info).unwrap();
    let all = decoded_frames(&video(dir));
    let fps = info.fps as f64;
    keep.iter()
        .flat_map(|&k| {
            let l = eps[k as usize].video(CAM).unwrap();
            let a = (l.from_timestamp * fps).round() as usize;
            all[a..a + eps[k as usize].length as usize].to_vec()
        })
        .collect()
}

#[test]
fn a_delete_from_lerobots_av1_dataset_copies_the_kept_frames_bit_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    for (drop, keep) in [
        (vec![1u64], vec![0u64, 2]),
        (vec![0], vec![1, 2]),
        (vec![2], vec![0, 1]),
    ] {
        let out = tmp.path().join(format!("without-{}", drop[0]));
        let want = kept_frames(&src, &keep);
        let r = delete_episodes(
            &src,
            &drop,
            Some(&out),
            DeleteOptions::default(),
            &mut |_| {},
        )
        .unwrap();
        assert_eq!(
            (r.cut_files, r.reencoded_files, r.notes.len()),
            (1, 0, 0),
            "deleting {drop:?}: {r:?}"
        );
        let got = decoded_frames(&video(&out));
        assert_eq!(got.len(), want.len());
        assert!(got == want, "deleting {drop:?}: the kept frames changed");
        // The episodes' new from/to timestamps point at their own frames.
        assert_eq!(kept_frames(&out, &[0, 1]), want);
        validate(&out);
    }
}

/// Re-encode the golden video to `size` with one keyframe only (every episode but the first starts
/// inside a GOP) and fix the info's shape, so a delete cannot copy.
fn one_gop_dataset(dir: &Path, size: (u32, u32)) {
    let path = video(dir);
    let tmp = path.with_extension("tmp.mp4");
    let st = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&path)
        .args(["-vf", &format!("scale={}:{}", size.0, size.1)])
        .args([
            "-c:v",
            "libaom-av1",
            "-cpu-used",
            "8",
            "-g",
            "1000",
            "-keyint_min",
            "1000",
        ])
        .args(["-b:v", "0", "-crf", "30"])
        .args(["-pix_fmt", "yuv420p", "-f", "mp4", "-y"])
        .arg(&tmp)
        .status()
        .unwrap();
    assert!(st.success());
    std::fs::rename(&tmp, &path).unwrap();
    let info_path = dir.join("meta/info.json");
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&info_path).unwrap()).unwrap();
    let f = &mut info["features"][CAM];
    f["shape"] = serde_json::json!([size.1, size.0, 3]);
    f["info"]["video.height"] = size.1.into();
    f["info"]["video.width"] = size.0.into();
    std::fs::write(&info_path, serde_json::to_string_pretty(&info).unwrap()).unwrap();
}

#[test]
fn a_cut_inside_a_gop_is_re_encoded_with_the_files_codec_even_below_64_px() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("small");
    copy_dir(&golden("golden"), &src);
    one_gop_dataset(&src, (64, 48));
    let keys = probe(&video(&src)).unwrap().key;
    assert_eq!(keys.iter().filter(|k| **k).count(), 1, "one GOP");
    let out = tmp.path().join("small-without-0");
    let r = delete_episodes(
        &src,
        &[0],
        Some(&out),
        DeleteOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((r.cut_files, r.reencoded_files), (0, 1), "{r:?}");
    assert_eq!(r.notes.len(), 1);
    assert!(
        r.notes[0].contains("libaom-av1") && r.notes[0].contains("64x48"),
        "{}",
        r.notes[0]
    );
    let p = probe(&video(&out)).unwrap();
    assert_eq!(
        (p.codec.as_str(), p.width, p.height, p.frames()),
        ("av1", 64, 48, 55)
    );
    validate(&out);
}

// ------------------------------------------------------------------ trim, tasks, remove, split

use untether::dataset::edit::{self, EditOptions, TaskEdit, Trim};
use untether::dataset::load::{read_data_file, tasks_in_order};

const CHECKED: EditOptions = EditOptions {
    verify: true,
    cancel: None,
};

/// The data rows of episode `ep` (every value column, flattened, in feature order) and its tasks.
fn rows_of(dir: &Path, ep: u64) -> (Vec<(String, Vec<f64>)>, Vec<String>) {
    let info = Info::load(dir).unwrap();
    let tasks = tasks_in_order(dir).unwrap();
    let eps = read_episodes(dir, &info).unwrap();
    let e = &eps[ep as usize];
    let data = read_data_file(
        &dir.join(info.data_file(e.data_chunk, e.data_file)),
        &info,
        &tasks,
    )
    .unwrap();
    let d = &data.iter().find(|(i, _)| *i == ep).unwrap().1;
    let task_of: Vec<String> = d
        .task_of_frame
        .iter()
        .map(|&t| d.tasks[t as usize].clone())
        .collect();
    (
        d.columns
            .iter()
            .map(|(k, _, v)| (k.clone(), v.as_f64()))
            .collect(),
        task_of,
    )
}

/// Every frame of `ep`'s camera in the dataset at `dir`, decoded from wherever its location says.
fn episode_frames(dir: &Path, ep: u64) -> Vec<Vec<u8>> {
    let info = Info::load(dir).unwrap();
    let e = &read_episodes(dir, &info).unwrap()[ep as usize];
    let l = e.video(CAM).unwrap();
    let all = decoded_frames(&dir.join(info.video_file(CAM, l.chunk, l.file)));
    let a = (l.from_timestamp * info.fps as f64).round() as usize;
    all[a..a + e.length as usize].to_vec()
}

/// Trimming on a keyframe (lerobot's AV1 has one every 2 frames): the kept frames are copied packet for
/// packet, their values and decoded pixels equal the source's, the other episodes are untouched, and
/// the real lerobot validator passes (its per-episode image stats against the decoded frames included).
#[test]
fn a_trim_on_a_keyframe_keeps_the_frames_bit_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let out = tmp.path().join("trimmed");
    let before = episode_frames(&src, 1);
    let (rows, _) = rows_of(&src, 1);
    let (c, r) = edit::trim_episode(
        &src,
        1,
        Trim::Times {
            start_s: Some(0.04),
            end_s: Some(0.40),
        },
        Some(&out),
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((c.start, c.end, c.length), (2, 20, 25));
    assert_eq!((r.cut_files, r.reencoded_files), (1, 0), "{r:?}");
    assert_eq!((r.episodes, r.frames), (3, 75 - 7));
    let after = episode_frames(&out, 1);
    assert!(after == before[2..20], "the kept frames changed");
    let (trimmed, _) = rows_of(&out, 1);
    for ((k, a), (_, b)) in rows.iter().zip(&trimmed) {
        let w = a.len() / 25;
        assert_eq!(&a[2 * w..20 * w], &b[..], "{k}");
    }
    for ep in [0, 2] {
        assert!(
            episode_frames(&out, ep) == episode_frames(&src, ep),
            "episode {ep}"
        );
        assert_eq!(rows_of(&out, ep), rows_of(&src, ep), "episode {ep}");
    }
    validate(&out);
}

/// The samples of a video file in decode order: (its bytes, its sample description index).
fn samples_of(path: &Path) -> Vec<(Vec<u8>, u32)> {
    use std::io::{Read, Seek, SeekFrom};
    let (_, s) = read_samples(path).unwrap();
    let mut f = std::fs::File::open(path).unwrap();
    s.iter()
        .map(|x| {
            f.seek(SeekFrom::Start(x.offset)).unwrap();
            let mut b = vec![0u8; x.size as usize];
            f.read_exact(&mut b).unwrap();
            (b, x.entry)
        })
        .collect()
}

/// Mean absolute difference of two decoded frames (yuv420p bytes).
fn mean_abs_diff(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .sum::<f64>()
        / a.len() as f64
}

/// Episode `ep`'s first frame in its video file (from its from_timestamp).
fn first_frame(dir: &Path, ep: u64, key: &str) -> usize {
    let info = Info::load(dir).unwrap();
    let e = &read_episodes(dir, &info).unwrap()[ep as usize];
    (e.video(key).unwrap().from_timestamp * info.fps as f64).round() as usize
}

/// A head trim inside a GOP of lerobot's AV1 (libsvtav1, a keyframe every 2 frames): only the one
/// frame before the next keyframe is re-encoded, every sample from that keyframe on is the source's
/// bytes, the other episodes stay in the same file bit-identical, and the re-encoded frame's sample
/// entry (Debian's libsvtav1 writes other boxes beside the same av1C) is a second one in stsd; the
/// result loads in lerobot, passes `check`, and trims again.
#[test]
fn a_trim_inside_a_gop_re_encodes_only_the_frames_up_to_the_next_keyframe() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let out = tmp.path().join("trimmed");
    let before = episode_frames(&src, 1);
    let (c, r) = edit::trim_episode(
        &src,
        1,
        Trim::Times {
            start_s: Some(0.02),
            end_s: None,
        },
        Some(&out),
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((c.start, c.end, c.length), (1, 25, 25));
    assert_eq!(
        (r.cut_files, r.reencoded_files, r.reencoded_frames),
        (0, 1, 1),
        "{r:?}"
    );
    assert!(
        r.notes[0].contains("episode(s) 1 ")
            && r.notes[0].contains("the 1 frame(s) up to the next keyframe"),
        "{}",
        r.notes[0]
    );
    for ep in [0, 2] {
        assert!(
            episode_frames(&out, ep) == episode_frames(&src, ep),
            "episode {ep}"
        );
    }
    let info = Info::load(&out).unwrap();
    let eps = read_episodes(&out, &info).unwrap();
    assert_eq!(
        eps[1].video(CAM).unwrap().file,
        eps[0].video(CAM).unwrap().file
    );
    // The samples: the re-encoded head under the second entry, everything else the source's bytes.
    let (a_src, a_out) = (first_frame(&src, 1, CAM), first_frame(&out, 1, CAM));
    let s_src = samples_of(&video(&src));
    let s_out = samples_of(&video(&out));
    assert_eq!(s_out.len(), s_src.len() - 1);
    assert_eq!(s_out[a_out].1, 2, "the head's entry");
    assert_ne!(
        s_out[a_out].0,
        s_src[a_src + 1].0,
        "the head is a new encode"
    );
    for (i, (bytes, entry)) in s_out.iter().enumerate() {
        if i == a_out {
            continue;
        }
        let j = if i < a_out { i } else { i + 1 };
        assert_eq!(*entry, 1, "sample {i}");
        assert!(*bytes == s_src[j].0, "sample {i} is not source sample {j}");
    }
    let after = episode_frames(&out, 1);
    assert_eq!(after.len(), 24);
    assert!(after[1..] == before[2..], "a copied frame changed");
    let d = mean_abs_diff(&after[0], &before[1]);
    assert!(d < 2.0, "the re-encoded frame is {d} off");
    validate(&out);
    // A second trim of the edited file (two entries in, a head that matches the second): the kept
    // frames are spliced again, the result loads.
    let again = tmp.path().join("again");
    let (_, r) = edit::trim_episode(
        &out,
        0,
        Trim::Times {
            start_s: Some(0.02),
            end_s: None,
        },
        Some(&again),
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((r.reencoded_files, r.reencoded_frames), (1, 1), "{r:?}");
    let (moov, s) = read_samples(&video(&again)).unwrap();
    let trak = untether::dataset::mp4::video_track(&moov).unwrap();
    assert_eq!(trak.mdia.minf.stbl.stsd.codecs.len(), 2);
    assert_eq!(s.iter().filter(|x| x.entry == 2).count(), 2);
    assert!(episode_frames(&again, 1)[1..] == before[2..]);
    validate(&again);
}

/// The same on a dataset of ours (H.264, libx264, recorded headless): two takes, the second's head
/// cut inside a GOP; the re-encoded frame's avcC is the recording's, so the file keeps one sample
/// entry; every camera re-encodes one frame; the copied frames decode bit-identical.
#[test]
fn a_trim_inside_a_gop_of_our_h264_re_encodes_one_frame_per_camera() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("take");
    let script = tmp.path().join("s.jsonl");
    std::fs::write(
        &script,
        concat!(
            "{\"t\":0.0,\"action\":\"toggle_recording\"}\n",
            "{\"t\":0.3,\"axis\":\"left_y\",\"value\":1.0}\n",
            "{\"t\":1.0,\"action\":\"toggle_recording\"}\n",
            "{\"t\":1.5,\"action\":\"toggle_recording\"}\n",
            "{\"t\":2.5,\"action\":\"toggle_recording\"}\n",
            "{\"t\":3.0,\"end\":true}\n",
        ),
    )
    .unwrap();
    crate::support::record_headless(&script, &ds, "reach");
    let info = Info::load(&ds).unwrap();
    assert_eq!(info.total_episodes, 2);
    let cams = info.features.video_keys();
    assert!(!cams.is_empty());
    let file = |dir: &Path, key: &str| {
        let info = Info::load(dir).unwrap();
        let l = read_episodes(dir, &info).unwrap()[1]
            .video(key)
            .unwrap()
            .clone();
        dir.join(info.video_file(key, l.chunk, l.file))
    };
    let p = probe(&file(&ds, &cams[0])).unwrap();
    assert_eq!(p.codec, "h264");
    let a = first_frame(&ds, 1, &cams[0]);
    assert!(p.key[a] && !p.key[a + 1], "GOP 2 from the episode's start");
    let out = tmp.path().join("trimmed");
    let (c, r) = edit::trim_episode(
        &ds,
        1,
        Trim::Times {
            start_s: Some(1.0 / info.fps as f64),
            end_s: None,
        },
        Some(&out),
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(c.start, 1);
    let n = cams.len() as u64;
    assert_eq!((r.reencoded_files, r.reencoded_frames), (n, n), "{r:?}");
    for key in &cams {
        let (src_f, out_f) = (file(&ds, key), file(&out, key));
        let (moov, _) = read_samples(&out_f).unwrap();
        let trak = untether::dataset::mp4::video_track(&moov).unwrap();
        assert_eq!(trak.mdia.minf.stbl.stsd.codecs.len(), 1, "{key}");
        let (a_src, a_out) = (first_frame(&ds, 1, key), first_frame(&out, 1, key));
        let s_src = samples_of(&src_f);
        let s_out = samples_of(&out_f);
        assert_eq!(s_out.len(), s_src.len() - 1, "{key}");
        assert!(s_out[..a_out] == s_src[..a_out], "{key}: episode 0 changed");
        assert!(
            s_out[a_out + 1..] == s_src[a_src + 2..],
            "{key}: copied samples"
        );
        let before = decoded_frames(&src_f);
        let after = decoded_frames(&out_f);
        assert!(
            after[a_out + 1..] == before[a_src + 2..],
            "{key}: a copied frame changed"
        );
        let d = mean_abs_diff(&after[a_out], &before[a_src + 1]);
        assert!(d < 3.0, "{key}: the re-encoded frame is {d} off");
    }
    validate(&out);
}

/// H.264 whose parameter sets our re-encode cannot reproduce (x264's slow preset: High profile, CABAC,
/// where ours is ultrafast's Constrained Baseline): a second sample entry would make ffmpeg's h264
/// parser log errors, so the kept run is re-encoded whole, as before, and the note says why.
#[test]
fn a_trim_inside_a_gop_of_other_h264_settings_re_encodes_the_whole_run_and_says_why() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("slow");
    copy_dir(&golden("golden"), &src);
    let path = video(&src);
    let tmp_mp4 = path.with_extension("tmp.mp4");
    let st = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&path)
        .args(["-c:v", "libx264", "-preset", "slow", "-bf", "0", "-g", "2"])
        // Every episode starts on a keyframe (the third at frame 45).
        .args(["-force_key_frames", "expr:eq(n,45)"])
        .args(["-pix_fmt", "yuv420p", "-f", "mp4", "-y"])
        .arg(&tmp_mp4)
        .status()
        .unwrap();
    assert!(st.success());
    std::fs::rename(&tmp_mp4, &path).unwrap();
    let info_path = src.join("meta/info.json");
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&info_path).unwrap()).unwrap();
    info["features"][CAM]["info"]["video.codec"] = "h264".into();
    std::fs::write(&info_path, serde_json::to_string_pretty(&info).unwrap()).unwrap();
    let before = episode_frames(&src, 1);
    let out = tmp.path().join("trimmed");
    let (c, r) = edit::trim_episode(
        &src,
        1,
        Trim::Times {
            start_s: Some(0.02),
            end_s: None,
        },
        Some(&out),
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((c.start, c.end), (1, 25));
    assert_eq!(
        (r.cut_files, r.reencoded_files, r.reencoded_frames),
        (1, 1, 24),
        "{r:?}"
    );
    assert!(
        r.notes[0].contains("parameter sets differ") && r.notes[0].contains("libx264"),
        "{}",
        r.notes[0]
    );
    let after = episode_frames(&out, 1);
    assert_eq!(after.len(), 24);
    for (i, (a, b)) in after.iter().zip(&before[1..]).enumerate() {
        let d = mean_abs_diff(a, b);
        assert!(d < 3.0, "frame {i} is {d} off");
    }
    validate(&out);
}

/// `--auto`: the idle head and tail of a recorded take (the arm still, then moving, then still) are
/// found from the state, widened by the margin; `--dry-run` only prints; the trim itself loads.
#[test]
fn auto_trim_cuts_the_idle_head_and_tail_of_a_take() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("take");
    // 1 s still, 1 s pushing the left stick, 1 s still (headless, simulated robot).
    let script = tmp.path().join("s.jsonl");
    std::fs::write(
        &script,
        concat!(
            "{\"t\":0.0,\"action\":\"toggle_recording\"}\n",
            "{\"t\":1.0,\"axis\":\"left_y\",\"value\":1.0}\n",
            "{\"t\":2.0,\"axis\":\"left_y\",\"value\":0.0}\n",
            "{\"t\":3.0,\"action\":\"toggle_recording\"}\n",
            "{\"t\":3.5,\"end\":true}\n",
        ),
    )
    .unwrap();
    crate::support::record_headless(&script, &ds, "reach");
    let info = Info::load(&ds).unwrap();
    assert_eq!(info.total_episodes, 1);
    let len = read_episodes(&ds, &info).unwrap()[0].length;
    let fps = info.fps as f64;
    let how = Trim::Auto {
        idle_speed: 0.05,
        margin_s: 0.2,
    };
    let c = edit::trim_preview(&ds, 0, how).unwrap();
    // Moving from about 1 s to a little after 2 s (the stop ramps down): the cut keeps 0.2 s before.
    let (start_s, end_s) = (c.start as f64 / fps, c.end as f64 / fps);
    assert!((0.6..=1.0).contains(&start_s), "{c:?} at {fps} fps");
    assert!((2.0..=2.8).contains(&end_s), "{c:?}");
    assert!(c.end < len, "{c:?}");
    // The dry run changes nothing.
    let out = crate::support::untether_cmd()
        .args(["dataset", "trim"])
        .arg(&ds)
        .args(["--episode", "0", "--auto", "--dry-run"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.starts_with("would trim episode 0: cut"),
        "{text}"
    );
    assert_eq!(
        read_episodes(&ds, &Info::load(&ds).unwrap()).unwrap()[0].length,
        len
    );
    let out = crate::support::untether_cmd()
        .args(["dataset", "trim"])
        .arg(&ds)
        .args(["--episode", "0", "--auto"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let e = &read_episodes(&ds, &Info::load(&ds).unwrap()).unwrap()[0];
    assert_eq!(e.length, c.end - c.start);
    validate(&ds);
}

/// Task edits: --set on chosen episodes and --replace; the frames' task_index, the episodes' tasks and
/// tasks.parquet agree, the unused task is gone, the videos are linked as they were, and lerobot
/// resolves the new task strings.
#[test]
fn tasks_can_be_set_per_episode_and_renamed() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let old = tasks_in_order(&src).unwrap();
    assert_eq!(old.len(), 1);
    let r = edit::edit_tasks(
        &src,
        &TaskEdit::Set {
            text: "stack the cups".into(),
            episodes: Some(vec![0, 2]),
        },
        None,
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!((r.copied_files, r.cut_files, r.reencoded_files), (1, 0, 0));
    assert_eq!(
        tasks_in_order(&src).unwrap(),
        vec!["stack the cups".to_string(), old[0].clone()]
    );
    assert!(rows_of(&src, 0).1.iter().all(|t| t == "stack the cups"));
    assert!(rows_of(&src, 1).1.iter().all(|t| *t == old[0]));
    validate(&src);
    edit::edit_tasks(
        &src,
        &TaskEdit::Replace {
            old: old[0].clone(),
            new: "pick up the red tube".into(),
        },
        None,
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert!(rows_of(&src, 1)
        .1
        .iter()
        .all(|t| t == "pick up the red tube"));
    let eps = read_episodes(&src, &Info::load(&src).unwrap()).unwrap();
    assert_eq!(eps[1].tasks, vec!["pick up the red tube".to_string()]);
    assert_eq!(eps[2].tasks, vec!["stack the cups".to_string()]);
    validate(&src);
    // What lerobot's loader returns for a frame of episode 1.
    let py = crate::support::lerobot_py(&format!(
        "from lerobot.datasets.lerobot_dataset import LeRobotDataset\nds = LeRobotDataset('local/x', root={:?})\nprint(ds[25]['task'])",
        src.display().to_string()
    ));
    assert_eq!(py.trim().lines().last(), Some("pick up the red tube"));
    // Bad input names what is there.
    let e = edit::edit_tasks(
        &src,
        &TaskEdit::Replace {
            old: "nope".into(),
            new: "x".into(),
        },
        None,
        CHECKED,
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("\"stack the cups\""), "{e}");
}

/// Removing a signal and the camera: gone from info, data, stats and the episodes' columns; the other
/// values unchanged; a default feature or an unknown key is refused with the features listed.
#[test]
fn a_feature_can_be_removed() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let out = tmp.path().join("no-velocity");
    edit::remove_features(
        &src,
        &["observation.velocity".to_string()],
        Some(&out),
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    let info = Info::load(&out).unwrap();
    assert!(info.features.get("observation.velocity").is_none());
    let stats = std::fs::read_to_string(out.join("meta/stats.json")).unwrap();
    assert!(!stats.contains("observation.velocity"));
    let (before, _) = rows_of(&src, 1);
    let (after, _) = rows_of(&out, 1);
    let kept: Vec<_> = before
        .into_iter()
        .filter(|(k, _)| k != "observation.velocity")
        .collect();
    assert_eq!(after, kept);
    validate(&out);
    let no_cam = tmp.path().join("no-cam");
    edit::remove_features(
        &out,
        &[CAM.to_string()],
        Some(&no_cam),
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert!(Info::load(&no_cam)
        .unwrap()
        .features
        .video_keys()
        .is_empty());
    assert!(
        !no_cam.join("videos").exists()
            || std::fs::read_dir(no_cam.join("videos"))
                .unwrap()
                .next()
                .is_none()
    );
    validate(&no_cam);
    let e = edit::remove_features(&src, &["timestamp".to_string()], None, CHECKED, &mut |_| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("five features"), "{e}");
    let e = edit::remove_features(
        &src,
        &["observation.velo".to_string()],
        None,
        CHECKED,
        &mut |_| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("observation.velocity"), "{e}");
}

/// Split: two datasets of the chosen episodes, each loadable, with the episodes' frames and values as
/// they were; an episode in two parts or out of range is refused before anything is written.
#[test]
fn a_split_writes_each_part_and_leaves_the_source() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let root = tmp.path().join("parts");
    let out = crate::support::untether_cmd()
        .args(["dataset", "split"])
        .arg(&src)
        .args(["--parts", "train=0,2", "val=1", "--out-root"])
        .arg(&root)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let train = root.join("train");
    let val = root.join("val");
    assert_eq!(Info::load(&train).unwrap().total_episodes, 2);
    assert_eq!(Info::load(&val).unwrap().total_episodes, 1);
    assert!(episode_frames(&val, 0) == episode_frames(&src, 1));
    assert!(episode_frames(&train, 1) == episode_frames(&src, 2));
    assert_eq!(rows_of(&val, 0), rows_of(&src, 1));
    validate(&train);
    validate(&val);
    assert_eq!(Info::load(&src).unwrap().total_episodes, 3);
    let again = crate::support::untether_cmd()
        .args(["dataset", "split"])
        .arg(&src)
        .args(["--parts", "a=0,1", "b=1", "--out-root"])
        .arg(tmp.path().join("p2"))
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("episode 1 is in both"));
    assert!(!tmp.path().join("p2").join("a").exists());
}

/// kill -9 in the middle of an edit: the original is untouched (every file byte for byte) and still
/// loads; the next edit clears the half-built copy.
#[test]
fn an_edit_killed_mid_way_leaves_the_original_untouched() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let snapshot = |dir: &Path| -> Vec<(std::path::PathBuf, Vec<u8>)> {
        let mut v = Vec::new();
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    v.push((p.clone(), std::fs::read(&p).unwrap()));
                }
            }
        }
        v.sort();
        v
    };
    let before = snapshot(&src);
    let build = tmp.path().join(".golden.untether-edit-new");
    let mut killed_mid_way = false;
    // Kill as soon as the half-built copy appears; a run that finished first is retried.
    for _ in 0..5 {
        let mut child = crate::support::untether_cmd()
            .args(["dataset", "trim"])
            .arg(&src)
            .args(["--episode", "1", "--start", "0.02"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let t0 = std::time::Instant::now();
        while !build.exists() && t0.elapsed() < std::time::Duration::from_secs(30) {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let _ = child.kill();
        let st = child.wait().unwrap();
        if !st.success() {
            killed_mid_way = true;
            break;
        }
        // It finished before the kill: start again from the original.
        std::fs::remove_dir_all(&src).unwrap();
        copy_dir(&golden("golden"), &src);
    }
    assert!(
        killed_mid_way,
        "every run finished before it could be killed"
    );
    let lock = src.join(untether::dataset::STATE_DIR);
    let after: Vec<_> = snapshot(&src)
        .into_iter()
        .filter(|(p, _)| !p.starts_with(&lock))
        .collect();
    let before: Vec<_> = before
        .into_iter()
        .filter(|(p, _)| !p.starts_with(&lock))
        .collect();
    assert!(after == before, "the original changed");
    validate(&src);
    // The next edit starts from a clean slate.
    edit::trim_episode(
        &src,
        1,
        Trim::Times {
            start_s: Some(0.04),
            end_s: None,
        },
        None,
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert!(!build.exists());
    validate(&src);
}

/// Split lerobot's golden dataset into two (one with its task renamed), merge them back: the merged
/// episodes' values and decoded frames equal the originals, tasks are unified by text, the pooled
/// statistics equal what lerobot computed for the whole dataset, and the real loader reads it.
#[test]
fn a_merge_puts_split_parts_back_together() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let root = tmp.path().join("parts");
    edit::split(
        &src,
        &[("a".into(), vec![0, 2]), ("b".into(), vec![1])],
        &root,
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    let (a, b) = (root.join("a"), root.join("b"));
    let merged = tmp.path().join("merged");
    let out = crate::support::untether_cmd()
        .args(["dataset", "merge"])
        .args([&merged, &a, &b])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("3 episodes"));
    let info = Info::load(&merged).unwrap();
    assert_eq!((info.total_episodes, info.total_tasks), (3, 1));
    for (m, s) in [(0, 0), (1, 2), (2, 1)] {
        assert_eq!(rows_of(&merged, m), rows_of(&src, s), "episode {m}");
        assert!(
            episode_frames(&merged, m) == episode_frames(&src, s),
            "episode {m}"
        );
    }
    // Pooled statistics: the same episodes as the original, so lerobot's numbers for it.
    let stats = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("meta/stats.json")).unwrap()).unwrap()
    };
    let (ours, theirs) = (stats(&merged), stats(&src));
    for key in ["action", "observation.state"] {
        for s in ["mean", "min", "max", "std"] {
            let x: Vec<f64> = serde_json::from_value(ours[key][s].clone()).unwrap();
            let y: Vec<f64> = serde_json::from_value(theirs[key][s].clone()).unwrap();
            assert_eq!(x.len(), y.len());
            for (p, q) in x.iter().zip(&y) {
                assert!(
                    (p - q).abs() <= 1e-4 * q.abs().max(1.0),
                    "{key} {s}: {x:?} vs {y:?}"
                );
            }
        }
    }
    validate(&merged);

    // A renamed task in one part: two tasks, each episode under its own.
    edit::edit_tasks(
        &b,
        &TaskEdit::Set {
            text: "fold the towel".into(),
            episodes: None,
        },
        None,
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    let merged2 = tmp.path().join("merged2");
    edit::merge(&merged2, &[b.clone(), a.clone()], CHECKED, &mut |_| {}).unwrap();
    assert_eq!(Info::load(&merged2).unwrap().total_tasks, 2);
    assert_eq!(rows_of(&merged2, 0).1[0], "fold the towel");
    assert_eq!(rows_of(&merged2, 1).1, rows_of(&src, 0).1);
    validate(&merged2);
}

/// Datasets that differ are refused with every difference named, and nothing is written.
#[test]
fn a_merge_of_different_datasets_names_what_differs() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    copy_dir(&golden("golden"), &a);
    let b = tmp.path().join("b");
    edit::remove_features(
        &a,
        &["observation.state".into()],
        Some(&b),
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    let mut info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(b.join("meta/info.json")).unwrap()).unwrap();
    info["fps"] = serde_json::json!(info["fps"].as_u64().unwrap() * 2);
    std::fs::write(b.join("meta/info.json"), info.to_string()).unwrap();
    let merged = tmp.path().join("merged");
    let out = crate::support::untether_cmd()
        .args(["dataset", "merge"])
        .args([&merged, &a, &b])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("2 difference(s)"), "{err}");
    assert!(err.contains("fps: "), "{err}");
    assert!(err.contains("feature \"observation.state\" is in"), "{err}");
    assert!(!merged.exists());
    // The same dataset twice, and too few sources, are refused too.
    let twice = edit::merge(&merged, &[a.clone(), a.clone()], CHECKED, &mut |_| {}).unwrap_err();
    assert!(twice.to_string().contains("named twice"), "{twice}");
    assert!(edit::merge(&merged, std::slice::from_ref(&a), CHECKED, &mut |_| {}).is_err());
}

/// Statistics broken by hand (a zeroed mean, a camera's removed) are recomputed from the data and the
/// decoded frames: back to what lerobot computed, the change is reported, and the real loader's
/// per-episode image check passes.
#[test]
fn stats_are_recomputed_from_the_data_and_the_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let path = src.join("meta/stats.json");
    let good: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let mut bad = good.clone();
    let n = good["action"]["mean"].as_array().unwrap().len();
    bad["action"]["mean"] = serde_json::json!(vec![0.0; n]);
    bad.as_object_mut().unwrap().remove(CAM);
    std::fs::write(&path, bad.to_string()).unwrap();
    let out = crate::support::untether_cmd()
        .args(["dataset", "stats"])
        .arg(&src)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("action mean was 0 now"), "{text}");
    assert!(text.contains(&format!("{CAM} mean")), "{text}");
    let now: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    for key in ["action", CAM] {
        // A camera's min and max depend on which pixels are sampled (lerobot downsizes sampled frames,
        // we read every 4th pixel of every frame): its mean and std are compared.
        let which: &[&str] = if key == CAM {
            &["mean", "std"]
        } else {
            &["mean", "std", "min", "max"]
        };
        for &s in which {
            let flat = |v: &serde_json::Value| -> Vec<f64> {
                serde_json::to_string(v)
                    .unwrap()
                    .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
                    .filter_map(|t| t.parse().ok())
                    .collect()
            };
            let (x, y) = (flat(&now[key][s]), flat(&good[key][s]));
            assert_eq!(x.len(), y.len(), "{key} {s}");
            // The camera's: lerobot samples and downsizes frames, we read every 4th pixel of all.
            let tol = if key == CAM { 0.02 } else { 1e-4 };
            for (p, q) in x.iter().zip(&y) {
                assert!(
                    (p - q).abs() <= tol * q.abs().max(1.0),
                    "{key} {s}: {x:?} vs {y:?}"
                );
            }
        }
    }
    validate(&src);
}

/// The PNG cells (bytes, file name) of every frame of episode `ep`, straight from the data parquet.
fn pngs(dir: &Path, ep: u64) -> Vec<(Option<Vec<u8>>, Option<String>)> {
    let info = Info::load(dir).unwrap();
    let eps = read_episodes(dir, &info).unwrap();
    let e = &eps[ep as usize];
    let tasks_file = untether::dataset::Layout::new(dir).tasks();
    let tasks: Vec<String> = untether::dataset::read::read_tasks(&tasks_file, Parse::Strict)
        .unwrap()
        .into_values()
        .collect();
    let path = dir.join(info.data_file(e.data_chunk, e.data_file));
    let rows = untether::dataset::load::read_data_file(&path, &info, &tasks).unwrap();
    let (_, d) = rows.into_iter().find(|(i, _)| *i == ep).unwrap();
    let (_, cells) = d.images.into_iter().find(|(k, _)| k == CAM).unwrap();
    cells.into_iter().map(|c| (c.bytes, c.path)).collect()
}

/// An image (PNG-in-parquet) dataset, as lerobot wrote it: every edit keeps the PNG bytes of the kept
/// frames byte for byte, recomputes the image statistics of a trimmed episode from its PNGs, and the
/// result passes the real lerobot validator.
#[test]
fn every_edit_of_an_image_dataset_keeps_its_pngs_byte_for_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("img");
    copy_dir(&golden("golden_image"), &src);
    let n = |d: &Path| Info::load(d).unwrap().total_episodes;
    assert_eq!(n(&src), 3);

    let del = tmp.path().join("del");
    delete_episodes(
        &src,
        &[1],
        Some(&del),
        DeleteOptions::default(),
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(n(&del), 2);
    assert_eq!(pngs(&del, 0), pngs(&src, 0));
    assert_eq!(pngs(&del, 1), pngs(&src, 2));
    assert_eq!(rows_of(&del, 1), rows_of(&src, 2));
    validate(&del);

    let trim = tmp.path().join("trim");
    let how = edit::Trim::Times {
        start_s: Some(0.1),
        end_s: Some(0.4),
    };
    let (cut, _) = edit::trim_episode(&src, 2, how, Some(&trim), CHECKED, &mut |_| {}).unwrap();
    let (a, b) = (cut.start as usize, cut.end as usize);
    assert_eq!((a, b), (5, 20));
    assert_eq!(pngs(&trim, 2), pngs(&src, 2)[a..b].to_vec());
    let eps = |d: &Path| read_episodes(d, &Info::load(d).unwrap()).unwrap();
    let (old, new) = (&eps(&src)[2], &eps(&trim)[2]);
    let stat = |e: &untether::dataset::EpisodeMeta| {
        e.stats
            .iter()
            .find(|(k, _)| k == CAM)
            .map(|(_, s)| s.count)
            .unwrap()
    };
    assert_eq!(
        stat(new),
        15,
        "the trimmed episode's image stats count its kept frames"
    );
    assert_eq!(stat(old), old.length);
    validate(&trim);

    let parts = tmp.path().join("parts");
    edit::split(
        &src,
        &[("a".into(), vec![0, 2]), ("b".into(), vec![1])],
        &parts,
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(pngs(&parts.join("b"), 0), pngs(&src, 1));
    let merged = tmp.path().join("merged");
    edit::merge(
        &merged,
        &[parts.join("b"), parts.join("a")],
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    for (m, s) in [(0, 1), (1, 0), (2, 2)] {
        assert_eq!(pngs(&merged, m), pngs(&src, s), "merged episode {m}");
    }
    validate(&merged);

    let retitled = tmp.path().join("retitled");
    let set = edit::TaskEdit::Set {
        text: "put the tube back".into(),
        episodes: Some(vec![0]),
    };
    edit::edit_tasks(&src, &set, Some(&retitled), CHECKED, &mut |_| {}).unwrap();
    assert_eq!(pngs(&retitled, 0), pngs(&src, 0));
    validate(&retitled);

    let slim = tmp.path().join("slim");
    let drop = vec!["observation.velocity".to_string()];
    edit::remove_features(&src, &drop, Some(&slim), CHECKED, &mut |_| {}).unwrap();
    assert_eq!(pngs(&slim, 1), pngs(&src, 1));
    validate(&slim);

    let restat = tmp.path().join("restat");
    edit::recompute_stats(&src, Some(&restat), CHECKED, &mut |_| {}).unwrap();
    assert_eq!(pngs(&restat, 2), pngs(&src, 2));
    validate(&restat);

    // And the images themselves can go.
    let out = tmp.path().join("no-images");
    edit::remove_features(&src, &[CAM.into()], Some(&out), CHECKED, &mut |_| {}).unwrap();
    assert_eq!(rows_of(&out, 1), rows_of(&src, 1));
    validate(&out);
    assert_eq!(n(&src), 3, "the source is untouched");
}

/// A dataset another writer crashed mid-episode (the data file ends half-way through episode 1): repair
/// keeps the whole episode 0, names why 1 and 2 are dropped, and the result loads; a dry run changes
/// nothing and a whole dataset is left as it is.
#[test]
fn repair_keeps_the_longest_whole_prefix_and_says_what_it_dropped() {
    use parquet::arrow::ArrowWriter;
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("crashed");
    copy_dir(&golden("golden"), &src);
    let whole = untether_out(&["dataset", "repair"], &src);
    assert!(whole.contains("all 3 episodes are whole"), "{whole}");

    let info = Info::load(&src).unwrap();
    let eps = read_episodes(&src, &info).unwrap();
    let data = src.join(info.data_file(0, 0));
    let (schema, batches) = crate::support::read_batches(&data);
    assert_eq!(batches.len(), 1);
    let keep = (eps[0].length + eps[1].length / 2) as usize;
    let f = std::fs::File::create(&data).unwrap();
    let mut w = ArrowWriter::try_new(f, schema, None).unwrap();
    w.write(&batches[0].slice(0, keep)).unwrap();
    w.close().unwrap();
    let before = std::fs::read(&data).unwrap();

    let dry = untether_out(&["dataset", "repair", "--dry-run"], &src);
    assert!(dry.contains("would keep episodes 0..1 of 3"), "{dry}");
    assert!(
        dry.contains(&format!(
            "episode 1: dropped: data/chunk-000/file-000.parquet has {} of its {} rows",
            eps[1].length / 2,
            eps[1].length
        )),
        "{dry}"
    );
    assert!(
        dry.contains("episode 2: dropped: data/chunk-000/file-000.parquet has no rows of it"),
        "{dry}"
    );
    assert_eq!(std::fs::read(&data).unwrap(), before);

    let fixed = untether_out(&["dataset", "repair"], &src);
    assert!(fixed.contains("kept episodes 0..1 of 3"), "{fixed}");
    assert_eq!(Info::load(&src).unwrap().total_episodes, 1);
    let orig = golden("golden");
    assert_eq!(rows_of(&src, 0), rows_of(&orig, 0));
    assert!(episode_frames(&src, 0) == episode_frames(&orig, 0));
    validate(&src);

    // A video file cut short (a writer killed mid-file): the episodes past its end are dropped, the
    // result at --out is cut without re-encoding and loads.
    let short = tmp.path().join("short");
    copy_dir(&orig, &short);
    let mp4 = video(&short);
    let len = std::fs::metadata(&mp4).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&mp4)
        .unwrap()
        .set_len(len * 6 / 10)
        .unwrap();
    let fixed_at = tmp.path().join("short-fixed");
    let out = crate::support::untether_cmd()
        .args(["dataset", "repair"])
        .arg(&short)
        .arg("--out")
        .arg(&fixed_at)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("run past the end of videos/"), "{text}");
    let kept = Info::load(&fixed_at).unwrap().total_episodes;
    assert!((1..3).contains(&kept), "{text}");
    for e in 0..kept {
        assert!(episode_frames(&fixed_at, e) == episode_frames(&orig, e));
    }
    validate(&fixed_at);
}

/// Runs `untether ARGS DIR`, asserts success, returns stdout.
fn untether_out(args: &[&str], dir: &Path) -> String {
    let out = crate::support::untether_cmd()
        .args(args)
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A recording the real lerobot 0.6.1 never finalized (`tests/crosscheck/lerobot_crash.py`: three
/// episodes saved, then the process dies): its data file has no footer and there is no episodes
/// metadata, so neither lerobot nor any parquet reader opens it. `dataset repair` salvages the row
/// groups, rebuilds the episodes from the rows and the video file, and the result loads in the real
/// lerobot with every value as recorded; a row group the crash cut short is left out, and said.
#[test]
fn repair_salvages_a_recording_lerobot_never_finalized() {
    let tmp = tempfile::tempdir().unwrap();
    for image in [false, true] {
        let crashed = tmp
            .path()
            .join(if image { "crashed-png" } else { "crashed" });
        let mut cmd = Command::new(crate::support::lerobot_python());
        cmd.arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/crosscheck/lerobot_crash.py"))
            .arg(&crashed)
            .env("HF_HUB_OFFLINE", "1")
            .env("HF_DATASETS_CACHE", tmp.path().join("hf-cache"));
        if image {
            cmd.arg("--image");
        }
        let out = cmd.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let info = Info::load(&crashed).unwrap();
        let data = crashed.join(info.data_file(0, 0));
        assert!(
            untether::dataset::salvage::is_footerless(&data),
            "lerobot left a footer: the crash did not happen as expected"
        );
        assert!(!crashed.join("meta/episodes").exists());

        let text = untether_out(&["dataset", "repair"], &crashed);
        assert!(text.contains("no footer"), "{text}");
        assert!(text.contains("rebuilt from the data rows"), "{text}");
        assert!(text.contains("3 row group(s), 75 rows salvaged"), "{text}");
        let info = Info::load(&crashed).unwrap();
        assert_eq!(
            (info.total_episodes, info.total_frames, info.total_tasks),
            (3, 75, 2)
        );
        for e in 0..3u64 {
            let (cols, tasks) = rows_of(&crashed, e);
            let state = &cols
                .iter()
                .find(|(k, _)| k == "observation.state")
                .unwrap()
                .1;
            for f in 0..25usize {
                for j in 0..14usize {
                    let want = (j as f32 * 0.1 + f as f32 * 0.01 + e as f32) as f64;
                    assert!(
                        (state[f * 14 + j] - want).abs() < 1e-5,
                        "episode {e} frame {f}"
                    );
                }
            }
            let task = if e % 2 == 0 {
                "pick up the tube"
            } else {
                "put the tube back"
            };
            assert!(tasks.iter().all(|t| t == task), "{tasks:?}");
        }
        validate(&crashed);
        assert!(
            !tmp.path()
                .join(format!(
                    ".{}.untether-salvage",
                    crashed.file_name().unwrap().to_string_lossy()
                ))
                .exists(),
            "the salvage twin is removed"
        );
    }

    // Killed in the middle of writing the third episode's row group: two episodes come back.
    let crashed = tmp.path().join("cut");
    let out = Command::new(crate::support::lerobot_python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/crosscheck/lerobot_crash.py"))
        .arg(&crashed)
        .env("HF_HUB_OFFLINE", "1")
        .output()
        .unwrap();
    assert!(out.status.success());
    let data = crashed.join(Info::load(&crashed).unwrap().data_file(0, 0));
    let bytes = std::fs::read(&data).unwrap();
    std::fs::write(&data, &bytes[..bytes.len() - bytes.len() / 6]).unwrap();
    let text = untether_out(&["dataset", "repair"], &crashed);
    assert!(text.contains("2 row group(s), 50 rows salvaged"), "{text}");
    assert!(text.contains("half-written row group"), "{text}");
    assert_eq!(Info::load(&crashed).unwrap().total_episodes, 2);
    validate(&crashed);
}

// ------------------------------------------------------------------ the data rows' column-chunk copy

/// Every column chunk of row group `rg` of a parquet file: (column path, its encoded bytes).
fn chunks(path: &Path, rg: usize) -> Vec<(String, Vec<u8>)> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let bytes = std::fs::read(path).unwrap();
    let r = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
    let g = r.metadata().row_group(rg);
    g.columns()
        .iter()
        .map(|c| {
            let a = c.dictionary_page_offset().unwrap_or(c.data_page_offset()) as usize;
            let n = c.compressed_size() as usize;
            (c.column_path().string(), bytes[a..a + n].to_vec())
        })
        .collect()
}

/// A delete copies the kept episodes' rows as encoded column chunks (lerobot's data file: one row
/// group per episode): before the first deleted episode every chunk is the source's byte for byte,
/// after it every chunk but the renumbered `episode_index` and `index`; every value of every kept row
/// is the source's, the value statistics are the source's, and the real lerobot validator passes.
/// A trimmed episode in the same file is decoded and written anew beside the copied ones.
#[test]
fn a_delete_copies_the_kept_rows_column_chunk_by_column_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    let info = Info::load(&src).unwrap();
    let data = |d: &Path| d.join(info.data_file(0, 0));
    let out = tmp.path().join("without-1");
    delete_episodes(&src, &[1], Some(&out), CHECKED, &mut |_| {}).unwrap();
    assert_eq!(rows_of(&out, 0), rows_of(&src, 0));
    assert_eq!(rows_of(&out, 1), rows_of(&src, 2));
    assert_eq!(chunks(&data(&out), 0), chunks(&data(&src), 0));
    let renumbered = ["episode_index", "index"];
    let (got, want) = (chunks(&data(&out), 1), chunks(&data(&src), 2));
    assert_eq!(got.len(), want.len());
    for ((k, a), (_, b)) in got.iter().zip(&want) {
        assert_eq!(a == b, !renumbered.contains(&k.as_str()), "{k}");
    }
    let (s, o) = (
        read_episodes(&src, &info).unwrap(),
        read_episodes(&out, &info).unwrap(),
    );
    // The value features' statistics travel with the rows (the five defaults' are recomputed).
    let values = info.features.value_keys();
    assert!(!values.is_empty());
    for (from, to) in [(0usize, 0usize), (2, 1)] {
        for (k, st) in s[from].stats.iter().filter(|(k, _)| values.contains(k)) {
            let new = o[to].stats.iter().find(|(x, _)| x == k).unwrap();
            assert_eq!(&new.1, st, "episode {from}: stats of {k}");
        }
    }
    validate(&out);

    let trimmed = tmp.path().join("trimmed");
    edit::delete_and_trim(
        &src,
        &[1],
        &[(2, [2, 20])],
        Some(&trimmed),
        CHECKED,
        &mut |_| {},
    )
    .unwrap();
    assert_eq!(chunks(&data(&trimmed), 0), chunks(&data(&src), 0));
    assert_eq!(rows_of(&trimmed, 0), rows_of(&src, 0));
    let (cols, tasks) = rows_of(&src, 2);
    let width = |k: &str| info.features.get(k).unwrap().width();
    let sliced: Vec<(String, Vec<f64>)> = cols
        .into_iter()
        .map(|(k, v)| {
            let w = width(&k);
            (k, v[2 * w..20 * w].to_vec())
        })
        .collect();
    assert_eq!(rows_of(&trimmed, 1), (sliced, tasks[2..20].to_vec()));
    validate(&trimmed);
}

/// Every file below `dir` with its bytes (the whole tree, hidden folders included).
fn tree(dir: &Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), Vec::new()));
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

/// An edit that only reads its source (`--out`, a split, a merge's sources, a dry-run repair) creates
/// nothing in it, not even the lock folder: a dataset on a read-only disk, or one a user only reads
/// from, is left as it was. A recorder holding the source's lock still stops it.
#[test]
fn an_edit_that_only_reads_its_source_writes_nothing_into_it() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("golden");
    copy_dir(&golden("golden"), &src);
    assert!(!src.join(".untether").exists());
    let before = tree(&src);
    let o = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();
    let s = src.to_str().unwrap();
    for args in [
        vec![
            "dataset",
            "delete",
            s,
            "--episodes",
            "1",
            "--out",
            &o("del"),
        ],
        vec![
            "dataset",
            "trim",
            s,
            "--episode",
            "0",
            "--start",
            "0.2",
            "--out",
            &o("trim"),
        ],
        vec!["dataset", "tasks", s, "--set", "wipe", "--out", &o("tasks")],
        vec!["dataset", "stats", s, "--out", &o("stats")],
        vec![
            "dataset",
            "split",
            s,
            "--parts",
            "a=0",
            "b=1,2",
            "--out-root",
            &o("split"),
        ],
        vec!["dataset", "merge", &o("merged"), s, &o("del")],
        vec!["dataset", "repair", s, "--dry-run"],
        vec![
            "dataset",
            "trim",
            s,
            "--episode",
            "0",
            "--auto",
            "--dry-run",
        ],
    ] {
        let out = crate::support::untether_cmd().args(&args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(tree(&src), before, "{args:?} wrote into its source");
    }
    validate(&tmp.path().join("merged"));
    // A writer holding the lock (a recorder, an in-place edit) still keeps a reading edit out.
    std::fs::create_dir_all(src.join(".untether")).unwrap();
    let lock = std::fs::File::create(src.join(".untether/lock")).unwrap();
    lock.lock().unwrap();
    let out = crate::support::untether_cmd()
        .args([
            "dataset",
            "delete",
            s,
            "--episodes",
            "1",
            "--out",
            &o("del2"),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("in use by another untether process"), "{err}");
    drop(lock);
}
