//! The MP4 sample-table reader and the kernel-copy cut (`untether::dataset::mp4`) against ffprobe
//! and ffmpeg: the same packets, times and keyframes, and decoded frames bit for bit.

use crate::support;
use std::path::Path;
use untether::dataset::mp4::{
    copy_runs, read_samples, splice, stream_format, video_track, Part, Spliced,
};
use untether::dataset::video;

/// libx264 with B-frames (decode order is not presentation order), GOPs of 12.
const B_FRAMES: &[&str] = &[
    "-c:v",
    "libx264",
    "-bf",
    "3",
    "-g",
    "12",
    "-sc_threshold",
    "0",
];

#[test]
fn the_golden_videos_read_as_ffprobe_lists_their_packets() {
    let golden = support::golden("golden");
    let mut files = Vec::new();
    for e in walk(&golden.join("videos")) {
        if e.extension().is_some_and(|x| x == "mp4") {
            files.push(e);
        }
    }
    assert!(
        !files.is_empty(),
        "no golden videos under {}",
        golden.display()
    );
    for f in files {
        let (moov, _) = read_samples(&f).unwrap();
        let format = stream_format(video_track(&moov).unwrap()).unwrap();
        assert_eq!(
            format,
            video::stream_format_ffprobe(&f).unwrap(),
            "{}",
            f.display()
        );
        assert_packets_as_ffprobe_lists_them(&f);
    }
}

/// Our reading of `f`'s packets (presentation times, keyframes) is ffprobe's, frame for frame;
/// returns the frame count.
fn assert_packets_as_ffprobe_lists_them(f: &Path) -> usize {
    let (_, s) = read_samples(f).unwrap();
    let p = video::probe_ffprobe(f).unwrap();
    let mut ours: Vec<(f64, bool)> = s.iter().map(|x| (x.pts, x.key)).collect();
    ours.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!(ours.len(), p.pts.len(), "{}", f.display());
    for (i, ((t, k), (pt, pk))) in ours.iter().zip(p.pts.iter().zip(&p.key)).enumerate() {
        assert!(
            (t - pt).abs() < 1e-6,
            "{} frame {i}: {t} vs {pt}",
            f.display()
        );
        assert_eq!(k, pk, "{} frame {i}", f.display());
    }
    ours.len()
}

/// A 3 s, 30 fps, 64x48 test pattern encoded by ffmpeg with `args` into `f`.
fn testsrc(f: &Path, args: &[&str]) {
    let st = std::process::Command::new(video::ffmpeg_bin())
        .args(["-hide_banner", "-loglevel", "error", "-f", "lavfi", "-i"])
        .arg("testsrc=size=64x48:rate=30:duration=3")
        .args(args)
        .arg(f)
        .status()
        .unwrap();
    assert!(st.success(), "ffmpeg could not make {}", f.display());
}

#[test]
fn the_h264_stream_format_is_ffprobes_or_left_to_it() {
    // Read from the avcC's sequence parameter set where it says all (4:2:0 8-bit progressive, no
    // colr box), else None and ffprobe answers: either way the answer is ffprobe's.
    let tmp = tempfile::tempdir().unwrap();
    let cases: [(&str, &str, &[&str], bool); 9] = [
        ("ultrafast", "64x48", &["-preset", "ultrafast"], true),
        ("high", "64x48", &["-preset", "medium"], true),
        ("cropped", "66x46", &["-preset", "ultrafast"], true),
        ("full-range", "64x48", &["-pix_fmt", "yuvj420p"], true),
        ("color-range-pc", "64x48", &["-color_range", "pc"], true),
        ("scaling-lists", "64x48", &["-x264-params", "cqm=jvt"], true),
        (
            "vui",
            "64x48",
            &[
                "-x264-params",
                "sar=4/3:colorprim=bt709:transfer=bt709:colormatrix=bt709",
            ],
            true,
        ),
        ("yuv444", "64x48", &["-pix_fmt", "yuv444p"], false),
        (
            "colr",
            "64x48",
            &[
                "-color_primaries",
                "bt709",
                "-color_trc",
                "bt709",
                "-colorspace",
                "bt709",
                "-movflags",
                "+write_colr",
            ],
            false,
        ),
    ];
    for (name, size, args, ours) in cases {
        let f = tmp.path().join(format!("{name}.mp4"));
        let st = std::process::Command::new(video::ffmpeg_bin())
            .args(["-hide_banner", "-loglevel", "error", "-f", "lavfi", "-i"])
            .arg(format!("testsrc=size={size}:rate=30:duration=1"))
            .args(["-c:v", "libx264"])
            .args(if args.contains(&"-pix_fmt") {
                &[][..]
            } else {
                &["-pix_fmt", "yuv420p"][..]
            })
            .args(args)
            .arg(&f)
            .status()
            .unwrap();
        assert!(st.success(), "ffmpeg could not make {name}");
        let (moov, _) = read_samples(&f).unwrap();
        let got = stream_format(video_track(&moov).unwrap());
        let want = video::stream_format_ffprobe(&f).unwrap();
        assert_eq!(got.is_some(), ours, "{name}: {got:?} (ffprobe {want:?})");
        if let Some(got) = got {
            assert_eq!(got, want, "{name}");
        }
        assert_eq!(video::stream_format(&f).unwrap(), want, "{name}");
    }
}

#[test]
fn h264_with_b_frames_and_an_edit_list_reads_as_ffprobe_lists_it() {
    // B-frames reorder decode and presentation (ctts) and ffmpeg writes an edit list for their
    // delay: the presentation times must still match ffprobe's, frame for frame.
    let dir = tempfile::tempdir().unwrap();
    for (name, args) in [
        ("b.mp4", &["-c:v", "libx264", "-bf", "3", "-g", "12"][..]),
        (
            "hevc.mp4",
            &["-c:v", "libx265", "-x265-params", "log-level=error"][..],
        ),
    ] {
        let f = dir.path().join(name);
        testsrc(&f, args);
        assert_eq!(assert_packets_as_ffprobe_lists_them(&f), 90, "{name}");
    }
}

/// Every frame of `f` decoded to RGB, one `Vec` per frame (ffmpeg, presentation order).
fn decoded(f: &Path) -> Vec<Vec<u8>> {
    let p = video::probe_ffprobe(f).unwrap();
    let frame = (p.width * p.height * 3) as usize;
    support::decode_raw(f, "rgb24")
        .chunks(frame)
        .map(|c| c.to_vec())
        .collect()
}

/// Runs of `f` that start on keyframes: every other GOP, so the copy leaves gaps.
fn gop_runs(f: &Path) -> Vec<(u64, u64)> {
    let p = video::probe_ffprobe(f).unwrap();
    let keys: Vec<u64> = (0..p.key.len() as u64)
        .filter(|&i| p.key[i as usize])
        .collect();
    let mut ends = keys[1..].to_vec();
    ends.push(p.key.len() as u64);
    let gops: Vec<(u64, u64)> = keys.into_iter().zip(ends).collect();
    let mut runs: Vec<(u64, u64)> = gops.iter().copied().step_by(2).collect();
    if runs.len() < 2 && gops.len() > 1 {
        runs = gops[1..].to_vec();
    }
    runs
}

#[test]
fn copied_runs_decode_to_the_source_frames_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let golden = support::golden("golden");
    let mut files: Vec<std::path::PathBuf> = walk(&golden.join("videos"))
        .into_iter()
        .filter(|e| e.extension().is_some_and(|x| x == "mp4"))
        .take(1)
        .collect();
    for (name, args) in [
        ("b.mp4", B_FRAMES),
        (
            "hevc.mp4",
            &[
                "-c:v",
                "libx265",
                "-x265-params",
                "log-level=error:keyint=15:open-gop=0",
            ][..],
        ),
    ] {
        let f = dir.path().join(name);
        testsrc(&f, args);
        files.push(f);
    }
    for f in files {
        let runs = gop_runs(&f);
        assert!(!runs.is_empty(), "{}", f.display());
        let out = dir.path().join("out.mp4");
        let n = copy_runs(&f, &runs, &out).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let want: u64 = runs.iter().map(|(a, b)| b - a).sum();
        assert_eq!(n, want, "{}", f.display());
        let src = decoded(&f);
        let got = decoded(&out);
        let expect: Vec<&Vec<u8>> = runs
            .iter()
            .flat_map(|&(a, b)| src[a as usize..b as usize].iter())
            .collect();
        assert_eq!(got.len(), expect.len(), "{}", f.display());
        for (i, (g, e)) in got.iter().zip(expect).enumerate() {
            assert!(g == e, "{} frame {i} differs", f.display());
        }
        // ffprobe reads the copy as a clean stream: from 0, one frame period apart.
        let p = video::probe_ffprobe(&out).unwrap();
        assert_eq!(p.frames(), want);
        let step = p.pts[1] - p.pts[0];
        assert!(
            p.pts[0].abs() < 1e-9,
            "{}: starts at {}",
            f.display(),
            p.pts[0]
        );
        for w in p.pts.windows(2) {
            assert!(
                (w[1] - w[0] - step).abs() < 1e-6,
                "{}: a gap in {:?}",
                f.display(),
                w
            );
        }
    }
}

#[test]
fn a_run_that_starts_inside_a_gop_is_refused_and_leaves_nothing() {
    let golden = support::golden("golden");
    let f = walk(&golden.join("videos"))
        .into_iter()
        .find(|e| e.extension().is_some_and(|x| x == "mp4"))
        .unwrap();
    let p = video::probe_ffprobe(&f).unwrap();
    let inside = (1..p.key.len()).find(|&i| !p.key[i]).unwrap() as u64;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.mp4");
    let e = copy_runs(&f, &[(inside, inside + 1)], &out).unwrap_err();
    assert!(e.contains("GOP"), "{e}");
    assert!(!out.exists());
}

/// A splice of two files whose H.264 configurations differ (Constrained Baseline from ultrafast, High
/// from slow): two sample entries, the head's chunk pointing at the second. `mp4::samples` gives
/// each sample its entry, the stream format is still known, the packets are ffprobe's, ffmpeg's
/// decoder follows the switch (the head decodes as the head, the copied frames as the source's, bit
/// for bit), and the warm decoder (which feeds one entry's parameter sets) refuses the file. (ffmpeg's
/// h264 parser does not follow it and logs an error, so an edit keeps H.264 to one entry and falls
/// back to a whole re-encode: `video::cut_inside_gops`; the two-entry AV1 case is in dataset_edit.)
#[test]
fn a_spliced_file_with_two_sample_entries_reads_back_and_decodes() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("src.mp4");
    let head = dir.path().join("head.mp4");
    let h264 = [
        "-c:v", "libx264", "-bf", "0", "-g", "10", "-pix_fmt", "yuv420p",
    ];
    testsrc(&src, &[&h264[..], &["-preset", "ultrafast"]].concat());
    testsrc(
        &head,
        &[&h264[..], &["-preset", "slow", "-crf", "40"]].concat(),
    );
    let out = dir.path().join("out.mp4");
    let parts = [
        Part {
            file: &head,
            from: 0,
            to: 7,
        },
        Part {
            file: &src,
            from: 10,
            to: 90,
        },
    ];
    let s = splice(&src, &parts, &out).unwrap();
    assert_eq!(
        s,
        Spliced {
            frames: 87,
            entries: 2
        }
    );
    let (moov, samples) = read_samples(&out).unwrap();
    let entries: Vec<u32> = samples.iter().map(|x| x.entry).collect();
    assert_eq!(entries, [vec![2u32; 7], vec![1; 80]].concat());
    let trak = video_track(&moov).unwrap();
    assert_eq!(trak.mdia.minf.stbl.stsd.codecs.len(), 2);
    assert_eq!(
        stream_format(trak),
        Some(video::stream_format_ffprobe(&out).unwrap())
    );
    assert_eq!(assert_packets_as_ffprobe_lists_them(&out), 87);
    let got = decoded(&out);
    assert_eq!(got.len(), 87);
    assert!(got[..7] == decoded(&head)[..7], "the head");
    assert!(got[7..] == decoded(&src)[10..], "the copied frames");

    assert!(untether::dataset::live::LiveDecoder::open(&out, (64, 48), (64, 48)).is_none());
    // A run that ends inside a GOP is fine without B-frames; copying the result again keeps both
    // entries where both are used.
    let again = dir.path().join("again.mp4");
    let s = splice(
        &out,
        &[Part {
            file: &out,
            from: 0,
            to: 13,
        }],
        &again,
    )
    .unwrap();
    assert_eq!(
        s,
        Spliced {
            frames: 13,
            entries: 2
        }
    );
    assert!(decoded(&again)[..] == got[..13]);
}

/// A splice refuses what it cannot time: a part with reordered frames (B-frames) from another file.
#[test]
fn a_splice_with_b_frames_from_two_files_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("b.mp4");
    let head = dir.path().join("head.mp4");
    testsrc(&src, B_FRAMES);
    testsrc(&head, &["-c:v", "libx264", "-bf", "0", "-g", "2"]);
    let out = dir.path().join("out.mp4");
    let e = splice(
        &src,
        &[
            Part {
                file: &head,
                from: 0,
                to: 1,
            },
            Part {
                file: &src,
                from: 12,
                to: 24,
            },
        ],
        &out,
    )
    .unwrap_err();
    assert!(e.contains("reordered"), "{e}");
    assert!(!out.exists());
}

#[test]
fn a_truncated_file_is_refused_with_the_byte_that_is_missing() {
    let golden = support::golden("golden");
    let f = walk(&golden.join("videos"))
        .into_iter()
        .find(|e| e.extension().is_some_and(|x| x == "mp4"))
        .unwrap();
    let bytes = std::fs::read(&f).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut.mp4");
    // The moov is whole in either layout when only the last bytes go: cut a tenth off the end and,
    // when the moov was at the end, the moov itself is gone.
    std::fs::write(&cut, &bytes[..bytes.len() * 9 / 10]).unwrap();
    let e = read_samples(&cut).unwrap_err();
    assert!(
        e.contains("past the end") || e.contains("no moov"),
        "unexpected message: {e}"
    );
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}
