//! Lossless dataset edits (issue 13): a delete copies the kept episodes' packets without decoding (each
//! episode of a v3.0 video file starts on a keyframe), so their decoded frames are bit-identical to the
//! source's; where a kept run starts inside a GOP the file is re-encoded with its own codec, with libaom
//! for AV1 frames below libsvtav1's 64 px, and the report says so. Every result passes the real lerobot
//! validator.

use crate::support::{copy_dir, golden, validate_with_lerobot as validate};
use std::path::Path;
use std::process::Command;
use untether::dataset::load::read_episodes;
use untether::dataset::meta::Info;
use untether::dataset::video::probe;
use untether::dataset::{delete_episodes, DeleteOptions};

const CAM: &str = "observation.images.cam_high";

/// Every frame of a video file as the decoder gives it (its own pixel format, no conversion): frame k
/// is `out[k]`.
fn decoded_frames(path: &Path) -> Vec<Vec<u8>> {
    let p = probe(path).unwrap();
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(path)
        .args([
            "-map",
            "0:v:0",
            "-fps_mode",
            "passthrough",
            "-f",
            "rawvideo",
            "-pix_fmt",
        ])
        .arg("yuv420p")
        .arg("-")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let size = (p.width * p.height * 3 / 2) as usize;
    assert_eq!(out.stdout.len() % size, 0);
    let frames: Vec<Vec<u8>> = out.stdout.chunks(size).map(<[u8]>::to_vec).collect();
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
