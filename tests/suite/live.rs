//! The warm decoder (`untether::dataset::live`): fed the file's own packets, it hands out the frames an
//! ffmpeg run over the file gives (`FrameStream`, the reference), bit for bit, for every codec it
//! takes, at the source size and scaled, through steps, jumps back and jumps far; a jump feeds only
//! from the keyframe before it; files it cannot vouch for are refused so the caller falls back.

use crate::support;
use std::path::{Path, PathBuf};
use untether::dataset::live::LiveDecoder;
use untether::dataset::mp4::read_samples;
use untether::dataset::stream::FrameStream;
use untether::dataset::video;

const FPS: f64 = 30.0;

/// A 4 s, 30 fps, 64x48 test pattern encoded by ffmpeg with `args`.
fn encode(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let f = dir.join(name);
    let st = std::process::Command::new(video::ffmpeg_bin())
        .args(["-hide_banner", "-loglevel", "error", "-f", "lavfi", "-i"])
        .arg("testsrc2=size=64x48:rate=30:duration=4")
        .args(args)
        .arg(&f)
        .status()
        .unwrap();
    assert!(st.success(), "ffmpeg could not make {}", f.display());
    f
}

/// The reference: every frame of `f` (presentation order) at `size`, from one ffmpeg run over the file.
fn reference(f: &Path, n: usize, source: (u32, u32), size: (u32, u32)) -> Vec<Vec<u8>> {
    let mut s = FrameStream::open(f, 0.0, FPS, n as u64, source, size).unwrap();
    (0..n)
        .map(|_| s.next_frame().unwrap().unwrap().rgb)
        .collect()
}

/// Walk `f` with one warm decoder through steps, jumps back and far jumps, each frame checked
/// against the reference.
fn walk_matches_the_reference(f: &Path, source: (u32, u32), size: (u32, u32)) {
    let (_, samples) = read_samples(f).unwrap();
    let pts: Vec<f64> = samples.iter().map(|s| s.pts).collect();
    let n = pts.len();
    assert_eq!(n, 120, "{}", f.display());
    let want = reference(f, n, source, size);
    let mut d = LiveDecoder::open(f, source, size)
        .unwrap_or_else(|| panic!("the warm decoder refused {}", f.display()));
    // (first frame, frames read in that run)
    let runs = [
        (0, 5),
        (5, 3),
        (40, 4),
        (3, 2),
        (119, 1),
        (60, 10),
        (61, 2),
        (100, 20),
    ];
    for (first, count) in runs {
        // A jump back after the last sample was fed needs a fresh decoder (its input has ended).
        if !d.takes_input() {
            d = LiveDecoder::open(f, source, size).unwrap();
        }
        d.seek(pts[first], FPS, count as u64).unwrap();
        for k in 0..count {
            let got = d
                .next_frame()
                .unwrap_or_else(|e| panic!("{} frame {}: {e}", f.display(), first + k))
                .unwrap();
            assert_eq!((got.width, got.height), size);
            assert!(
                got.rgb == want[first + k],
                "{} at {size:?}: frame {} differs from the reference",
                f.display(),
                first + k
            );
        }
        assert!(!d.has_more());
        assert!(d.next_frame().unwrap().is_none());
    }
    // Past the end is refused, not a hang.
    assert!(d.seek(pts[n - 1] + 1.0, FPS, 1).is_err());
}

#[test]
fn the_warm_decoder_gives_the_reference_frames_for_every_codec_it_takes() {
    let dir = tempfile::tempdir().unwrap();
    let h264 = encode(
        dir.path(),
        "h264.mp4",
        &[
            "-c:v", "libx264", "-g", "2", "-bf", "0", "-pix_fmt", "yuv420p",
        ],
    );
    let h264_gop30 = encode(
        dir.path(),
        "h264_g30.mp4",
        &[
            "-c:v", "libx264", "-g", "30", "-bf", "0", "-pix_fmt", "yuv420p",
        ],
    );
    // Full range, described only by the container's colr box: the warm decoder must apply it as
    // ffmpeg does for the file.
    let full_range = encode(
        dir.path(),
        "h264_full.mp4",
        &[
            "-c:v",
            "libx264",
            "-g",
            "2",
            "-bf",
            "0",
            "-pix_fmt",
            "yuvj420p",
            "-color_range",
            "pc",
        ],
    );
    let hevc = encode(
        dir.path(),
        "hevc.mp4",
        &[
            "-c:v",
            "libx265",
            "-x265-params",
            "log-level=error:bframes=0:keyint=2",
            "-pix_fmt",
            "yuv420p",
        ],
    );
    let av1 = encode(
        dir.path(),
        "av1.mp4",
        // SVT-AV1 refuses frames under 64 px high; lerobot's SVT-AV1 file is the golden one below.
        &[
            "-c:v",
            "libaom-av1",
            "-cpu-used",
            "8",
            "-g",
            "2",
            "-pix_fmt",
            "yuv420p",
        ],
    );
    for f in [&h264, &h264_gop30, &full_range, &hevc, &av1] {
        walk_matches_the_reference(f, (64, 48), (64, 48));
        walk_matches_the_reference(f, (64, 48), (32, 24));
    }
    // lerobot's own AV1 file.
    let golden =
        support::golden("golden").join("videos/observation.images.cam_high/chunk-000/file-000.mp4");
    let (_, s) = read_samples(&golden).unwrap();
    let pts: Vec<f64> = s.iter().map(|x| x.pts).collect();
    let want = reference(&golden, pts.len(), (128, 96), (128, 96));
    let mut d = LiveDecoder::open(&golden, (128, 96), (128, 96)).unwrap();
    for (first, count) in [(0usize, 3usize), (50, 2), (10, 4), (74, 1)] {
        d.seek(pts[first], FPS, count as u64).unwrap();
        for k in 0..count {
            let got = d.next_frame().unwrap().unwrap();
            assert!(got.rgb == want[first + k], "golden frame {}", first + k);
        }
    }
}

/// A jump is fed from the keyframe before it, not from where the decoder was: its cost does not grow
/// with the distance.
#[test]
fn a_jump_feeds_only_from_the_keyframe_before_it() {
    let dir = tempfile::tempdir().unwrap();
    let f = encode(
        dir.path(),
        "g2.mp4",
        &[
            "-c:v", "libx264", "-g", "2", "-bf", "0", "-pix_fmt", "yuv420p",
        ],
    );
    let (_, s) = read_samples(&f).unwrap();
    let mut d = LiveDecoder::open(&f, (64, 48), (64, 48)).unwrap();
    d.seek(s[1].pts, FPS, 1).unwrap();
    d.next_frame().unwrap().unwrap();
    let before = d.fed_total;
    // Frame 91 of 120: its keyframe is 90. Fed: 90, 91 and at most the read-ahead window after them.
    d.seek(s[91].pts, FPS, 1).unwrap();
    d.next_frame().unwrap().unwrap();
    let fed = d.fed_total - before;
    assert!(
        (2..=2 + 8).contains(&fed),
        "a jump of 90 frames fed {fed} samples"
    );
}

/// Files with B-frames (decode order is not presentation order) and files that are not MP4 are not
/// taken: the caller decodes them with `FrameStream`.
#[test]
fn files_it_cannot_vouch_for_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let bframes = encode(
        dir.path(),
        "bf.mp4",
        &[
            "-c:v", "libx264", "-g", "30", "-bf", "2", "-pix_fmt", "yuv420p",
        ],
    );
    assert!(LiveDecoder::open(&bframes, (64, 48), (64, 48)).is_none());
    let mkv = encode(
        dir.path(),
        "x.mkv",
        &[
            "-c:v", "libx264", "-g", "2", "-bf", "0", "-pix_fmt", "yuv420p",
        ],
    );
    assert!(LiveDecoder::open(&mkv, (64, 48), (64, 48)).is_none());
}
