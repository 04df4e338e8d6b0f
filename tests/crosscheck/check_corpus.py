#!/usr/bin/env python
"""A corpus of damaged copies of the golden datasets, and the real lerobot validator's verdict on each.

Usage (the lerobot venv's python, offline):
    HF_HUB_OFFLINE=1 python check_corpus.py --golden SHARED/lerobot --validator SHARED/lerobot/validate_lerobot.py OUT

Makes OUT/<case>/ (one dataset per case: a copy of `golden` or `golden_image` with one defect, or
none for the known-good variants), then validates every case in this one process (importing lerobot
costs seconds; a case then costs well under one), two worker processes at a time. Writes
OUT/verdicts.json: {case: {"base": ..., "what": ..., "pass": bool, "fails": [first FAIL lines]}}.

The classes are those of the December 2026 reliability review (D4: the 38 datasets `untether dataset
check` called ok though lerobot cannot load them), plus datasets lerobot loads fine. Damage is
deterministic (seeded), so a failure names a case that can be remade with this script.
`tests/suite/check_corpus.rs` runs it and compares `untether dataset check` with the verdicts.
"""

from __future__ import annotations

import argparse
import hashlib
import contextlib
import importlib.util
import io
import json
import os
import random
import shutil
import struct
import sys
import time
import traceback
import zlib
from pathlib import Path

INFO = "meta/info.json"
STATS = "meta/stats.json"
DATA = "data/chunk-000/file-000.parquet"
EPISODES = "meta/episodes/chunk-000/file-000.parquet"
VIDEO = "videos/observation.images.cam_high/chunk-000/file-000.mp4"
CAM = "observation.images.cam_high"

# (name, base, what, make, every_frame)
CASES: list[tuple[str, str, str, object, bool]] = []
# The image row the PNG cases damage: episode 1 frame 12, one of the frames the sampled loader pass
# visits (first, last and 5 evenly spaced frames of each episode).
ROW = 32


def case(name: str, base: str, what: str, every_frame: bool = False):
    def reg(f):
        CASES.append((name, base, what, f, every_frame))
        return f
    return reg


# ---------------------------------------------------------------- helpers

def edit_json(d: Path, rel: str, f):
    p = d / rel
    v = json.loads(p.read_text())
    f(v)  # edits v in place (a lambda's value, e.g. dict.pop's, is ignored)
    p.write_text(json.dumps(v, indent=4))


def flip_bits(path: Path, n: int, seed: int, lo: int = 0, hi: int | None = None):
    b = bytearray(path.read_bytes())
    rng = random.Random(seed)
    hi = len(b) if hi is None else hi
    for _ in range(n):
        i = rng.randrange(lo, hi)
        b[i] ^= 1 << rng.randrange(8)
    path.write_bytes(bytes(b))


def truncate_by(path: Path, k: int):
    b = path.read_bytes()
    path.write_bytes(b[: len(b) - k])


def rewrite_parquet(path: Path, f):
    import pyarrow.parquet as pq
    t = pq.read_table(path)
    t = f(t)
    pq.write_table(t, path)


def set_column(t, name, values, typ=None):
    import pyarrow as pa
    i = t.schema.get_field_index(name)
    field = t.schema.field(i)
    arr = pa.array(values, type=typ or field.type)
    return t.set_column(i, field.with_type(arr.type), arr)


def png_chunks(b: bytes):
    """(offset, type, data) of every chunk of a PNG."""
    out, i = [], 8
    while i + 8 <= len(b):
        (n,) = struct.unpack(">I", b[i:i + 4])
        out.append((i, b[i + 4:i + 8], b[i + 8:i + 8 + n]))
        i += 12 + n
    return out


def edit_png(d: Path, row: int, f):
    """Replace the PNG bytes of `row` of the camera column with f(bytes) (None: a null struct/bytes)."""
    def g(t):
        col = t.column(CAM).to_pylist()
        new = f(col[row]["bytes"])
        col[row] = new if isinstance(new, dict) or new is None else {"bytes": new, "path": col[row]["path"]}
        return set_column(t, CAM, col)
    rewrite_parquet(d / DATA, g)


# ---------------------------------------------------------------- known good (lerobot loads them)

@case("good_golden", "golden", "untouched golden dataset")
def _(d): pass


@case("good_golden_image", "golden_image", "untouched golden image dataset")
def _(d): pass


@case("good_codec_label_h264", "golden", "an AV1 file labelled video.codec h264 (the loader decodes what the file is)")
def _(d):
    edit_json(d, INFO, lambda v: v["features"][CAM]["info"].__setitem__("video.codec", "h264"))


@case("good_extra_info_key", "golden", "a key lerobot does not write in info.json")
def _(d):
    edit_json(d, INFO, lambda v: v.__setitem__("operator", "ada"))


@case("good_stats_missing", "golden", "no meta/stats.json (loads; policies need it)")
def _(d):
    (d / STATS).unlink()


@case("good_splits_missing", "golden", "no splits in info.json")
def _(d):
    edit_json(d, INFO, lambda v: v.pop("splits"))


@case("good_stats_missing_image", "golden_image", "no meta/stats.json in the image dataset")
def _(d):
    (d / STATS).unlink()


@case("good_episode_index_int32", "golden", "episode_index int32 in the episodes metadata")
def _(d):
    import pyarrow as pa
    rewrite_parquet(d / EPISODES, lambda t: set_column(
        t, "episode_index", t.column("episode_index").to_pylist(), pa.int32()))


@case("good_png_recompressed", "golden_image", "one frame's PNG re-encoded at another zlib level (same pixels)")
def _(d):
    def f(b):
        from PIL import Image
        im = Image.open(io.BytesIO(b))
        out = io.BytesIO()
        im.save(out, format="PNG", compress_level=1)
        return out.getvalue()
    edit_png(d, ROW, f)


# ---------------------------------------------------------------- meta/stats.json not UTF-8 (D4: 10 cases)

for seed in range(4):
    @case(f"stats_not_utf8_s{seed}", "golden", f"a byte of meta/stats.json gets its high bit set (seed {seed})")
    def _(d, seed=seed):
        p = d / STATS
        b = bytearray(p.read_bytes())
        rng = random.Random(seed)
        i = rng.randrange(len(b))
        b[i] |= 0x80
        p.write_bytes(bytes(b))

@case("stats_latin1", "golden", "meta/stats.json with a latin-1 byte inside a key")
def _(d):
    p = d / STATS
    p.write_bytes(p.read_bytes().replace(b'"action"', b'"acti\xf3n"', 1))


@case("stats_not_utf8_image", "golden_image", "a 0xff byte at the start of meta/stats.json")
def _(d):
    p = d / STATS
    p.write_bytes(b"\xff" + p.read_bytes())


# ---------------------------------------------------------------- data parquet bit flips (D4: 3 cases)

for seed in range(8):
    @case(f"data_flip1_s{seed}", "golden", f"one bit flipped in the data parquet (seed {seed})")
    def _(d, seed=seed):
        flip_bits(d / DATA, 1, 100 + seed)

for seed in range(2):
    @case(f"data_flip32_s{seed}", "golden", f"32 bits flipped in the data parquet (seed {seed})")
    def _(d, seed=seed):
        flip_bits(d / DATA, 32, 200 + seed)

for seed in range(3):
    @case(f"image_data_flip1_s{seed}", "golden_image", f"one bit flipped in the image dataset's data parquet (seed {seed})", every_frame=True)
    def _(d, seed=seed):
        flip_bits(d / DATA, 1, 300 + seed)

for k in (1, 8):
    @case(f"data_truncated_{k}", "golden", f"the data parquet cut by {k} byte(s)")
    def _(d, k=k):
        truncate_by(d / DATA, k)


# ---------------------------------------------------------------- MP4 damage (D4: 5 cases)

for k in (1, 8, 100):
    @case(f"video_truncated_{k}", "golden", f"the MP4 cut by {k} byte(s)")
    def _(d, k=k):
        truncate_by(d / VIDEO, k)

for seed in range(4):
    @case(f"video_flip1_s{seed}", "golden", f"one bit flipped in the MP4 (seed {seed})")
    def _(d, seed=seed):
        flip_bits(d / VIDEO, 1, 400 + seed)

for seed in range(2):
    @case(f"video_flip32_s{seed}", "golden", f"32 bits flipped in the MP4 (seed {seed})")
    def _(d, seed=seed):
        flip_bits(d / VIDEO, 32, 500 + seed)


# ---------------------------------------------------------------- info.json semantics (D4: 13 cases)

def feat(v, k):
    return v["features"][k]


@case("info_total_episodes_string", "golden", "total_episodes is the string \"3\"")
def _(d): edit_json(d, INFO, lambda v: v.__setitem__("total_episodes", "3"))


@case("info_total_frames_string", "golden", "total_frames is the string \"75\"")
def _(d): edit_json(d, INFO, lambda v: v.__setitem__("total_frames", "75"))


@case("info_chunks_size_zero", "golden", "chunks_size 0")
def _(d): edit_json(d, INFO, lambda v: v.__setitem__("chunks_size", 0))


@case("info_chunks_size_negative", "golden", "chunks_size -1")
def _(d): edit_json(d, INFO, lambda v: v.__setitem__("chunks_size", -1))


@case("info_dtype_missing", "golden", "observation.state has no dtype")
def _(d): edit_json(d, INFO, lambda v: feat(v, "observation.state").pop("dtype"))


@case("info_dtype_complex128", "golden", "observation.state dtype complex128")
def _(d): edit_json(d, INFO, lambda v: feat(v, "observation.state").__setitem__("dtype", "complex128"))


@case("info_dtype_numeric", "golden", "observation.state dtype is the number 32")
def _(d): edit_json(d, INFO, lambda v: feat(v, "observation.state").__setitem__("dtype", 32))


@case("info_dtype_float64", "golden", "observation.state declared float64 over a float32 column")
def _(d): edit_json(d, INFO, lambda v: feat(v, "observation.state").__setitem__("dtype", "float64"))


@case("info_shape_7x2", "golden", "observation.state shape [7, 2] for a 14-wide column")
def _(d): edit_json(d, INFO, lambda v: feat(v, "observation.state").__setitem__("shape", [7, 2]))


@case("info_shape_13", "golden", "observation.state shape [13] for a 14-wide column")
def _(d): edit_json(d, INFO, lambda v: feat(v, "observation.state").__setitem__("shape", [13]))


@case("info_feature_null", "golden", "observation.velocity is null")
def _(d): edit_json(d, INFO, lambda v: v["features"].__setitem__("observation.velocity", None))


@case("info_data_path_missing", "golden", "no data_path")
def _(d): edit_json(d, INFO, lambda v: v.pop("data_path"))


@case("info_data_path_null", "golden", "data_path null")
def _(d): edit_json(d, INFO, lambda v: v.__setitem__("data_path", None))


@case("info_data_path_huge_width", "golden", "data_path with a width of 300 digits (past every file name limit)")
def _(d): edit_json(d, INFO, lambda v: v.__setitem__(
    "data_path", "data/chunk-{chunk_index:0300d}/file-{file_index:03d}.parquet"))


@case("info_video_path_huge_width", "golden", "video_path with a width of 300 digits")
def _(d): edit_json(d, INFO, lambda v: v.__setitem__(
    "video_path", "videos/{video_key}/chunk-{chunk_index:0300d}/file-{file_index:03d}.mp4"))


@case("info_data_path_unknown_placeholder", "golden", "data_path with an {episode_index} placeholder")
def _(d): edit_json(d, INFO, lambda v: v.__setitem__(
    "data_path", "data/chunk-{chunk_index:03d}/episode-{episode_index:06d}.parquet"))


@case("info_splits_string", "golden", "splits is the string \"0:3\"")
def _(d): edit_json(d, INFO, lambda v: v.__setitem__("splits", "0:3"))


@case("info_video_shape_4_channels", "golden", "the video feature's shape has 4 channels")
def _(d): edit_json(d, INFO, lambda v: feat(v, CAM).__setitem__("shape", [96, 128, 4]))


@case("info_image_shape_4_channels", "golden_image", "the image feature's shape has 4 channels")
def _(d): edit_json(d, INFO, lambda v: feat(v, CAM).__setitem__("shape", [96, 128, 4]))


@case("info_image_dtype_complex128", "golden_image", "observation.velocity dtype complex128 in the image dataset")
def _(d): edit_json(d, INFO, lambda v: feat(v, "observation.velocity").__setitem__("dtype", "complex128"))


# ---------------------------------------------------------------- episodes' task lists (D4: 2 cases)

@case("episodes_tasks_empty", "golden", "episode 1's tasks is []")
def _(d):
    rewrite_parquet(d / EPISODES, lambda t: set_column(
        t, "tasks", [x if i != 1 else [] for i, x in enumerate(t.column("tasks").to_pylist())]))


@case("episodes_tasks_null", "golden", "episode 1's tasks is null")
def _(d):
    rewrite_parquet(d / EPISODES, lambda t: set_column(
        t, "tasks", [x if i != 1 else None for i, x in enumerate(t.column("tasks").to_pylist())]))


@case("episodes_tasks_empty_image", "golden_image", "episode 0's tasks is [] in the image dataset")
def _(d):
    rewrite_parquet(d / EPISODES, lambda t: set_column(
        t, "tasks", [x if i != 0 else [] for i, x in enumerate(t.column("tasks").to_pylist())]))


# ---------------------------------------------------------------- PNG bytes of image datasets (D4: 5 cases)

@case("png_truncated", "golden_image", "frame 32's PNG cut in half")
def _(d): edit_png(d, ROW, lambda b: b[: len(b) // 2])


@case("png_empty", "golden_image", "frame 32's PNG bytes are empty")
def _(d): edit_png(d, ROW, lambda b: b"")


@case("png_null_bytes", "golden_image", "frame 32's PNG bytes are null")
def _(d): edit_png(d, ROW, lambda b: {"bytes": None, "path": None})


@case("png_null_struct", "golden_image", "frame 32's image struct is null")
def _(d): edit_png(d, ROW, lambda b: None)


for seed in range(2):
    @case(f"png_flip_s{seed}", "golden_image", f"one bit flipped inside frame 32's PNG data (seed {seed})")
    def _(d, seed=seed):
        def f(b):
            b = bytearray(b)
            idat = [(o, x) for o, t, x in png_chunks(bytes(b)) if t == b"IDAT"][0]
            i = random.Random(600 + seed).randrange(idat[0] + 8, idat[0] + 8 + len(idat[1]))
            b[i] ^= 1 << random.Random(700 + seed).randrange(8)
            return bytes(b)
        edit_png(d, ROW, f)


@case("png_absurd_ihdr", "golden_image", "frame 32's IHDR says 2^31-1 x 2^31-1 (CRC fixed up)")
def _(d):
    def f(b):
        o = 8
        ihdr = bytearray(b[o + 8:o + 8 + 13])
        ihdr[0:8] = struct.pack(">II", 0x7FFFFFFF, 0x7FFFFFFF)
        crc = struct.pack(">I", zlib.crc32(b"IHDR" + bytes(ihdr)) & 0xFFFFFFFF)
        return b[: o + 8] + bytes(ihdr) + crc + b[o + 8 + 13 + 4:]
    edit_png(d, ROW, f)


@case("png_wrong_size", "golden_image", "frame 32 is a valid PNG of 64x48 instead of 128x96")
def _(d):
    def f(b):
        from PIL import Image
        im = Image.open(io.BytesIO(b)).convert("RGB").resize((64, 48))
        out = io.BytesIO()
        im.save(out, format="PNG")
        return out.getvalue()
    edit_png(d, ROW, f)


@case("png_not_png", "golden_image", "frame 32 holds text instead of PNG bytes")
def _(d): edit_png(d, ROW, lambda b: b"this is not an image")


# ---------------------------------------------------------------- more info.json cases

@case("info_video_path_missing", "golden", "no video_path key though there is a video feature")
def _(d): edit_json(d, INFO, lambda v: v.pop("video_path"))


@case("info_dtype_float16", "golden", "observation.state declared float16 over a float32 column")
def _(d): edit_json(d, INFO, lambda v: feat(v, "observation.state").__setitem__("dtype", "float16"))


@case("info_shape_string", "golden", "observation.state shape is the string \"14\"")
def _(d): edit_json(d, INFO, lambda v: feat(v, "observation.state").__setitem__("shape", "14"))


# ---------------------------------------------------------------- make and validate

def make(golden: Path, out: Path, only: set[str] | None):
    made = []
    for name, base, what, f, every in CASES:
        if only and name not in only:
            continue
        d = out / name
        if d.exists():
            shutil.rmtree(d)
        shutil.copytree(golden / base, d)
        for p in d.rglob("*"):
            p.chmod(0o755 if p.is_dir() else 0o644)
        d.chmod(0o755)
        f(d)
        made.append((name, base, what, every))
    return made


def digest(d: Path, validator: Path, every: bool) -> str:
    """What a verdict depends on: the validator, this script (how it is run and compared), every byte
    of the case."""
    h = hashlib.sha256(validator.read_bytes())
    h.update(Path(__file__).read_bytes())
    h.update(b"every" if every else b"sampled")
    for p in sorted(x for x in d.rglob("*") if x.is_file()):
        h.update(str(p.relative_to(d)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def loader_view(d: Path):
    """What lerobot hands a training loop: every item of LeRobotDataset, as float64 arrays (a
    float64 column over float32 values is the same data; a float16 one is not). For comparing a case
    the validator passes with its base: if they differ, the loader returns silently wrong data."""
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    ds = LeRobotDataset(f"local/{d.name}", root=d)
    view = []
    for i in range(len(ds)):
        item = {}
        for k, v in ds[i].items():
            if hasattr(v, "numpy"):
                v = v.numpy()
            item[k] = v if isinstance(v, str) else np.asarray(v, dtype=np.float64)
        view.append(item)
    return view


def same_view(a, b) -> bool:
    import numpy as np
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if x.keys() != y.keys():
            return False
        for k in x:
            if isinstance(x[k], str) or isinstance(y[k], str):
                if x[k] != y[k]:
                    return False
            elif x[k].shape != y[k].shape or not np.array_equal(x[k], y[k], equal_nan=True):
                return False
    return True


def validate_one(validator, d: Path, every: bool):
    t0 = time.time()
    buf = io.StringIO()
    # By default the loader's per-frame pass is sampled (first, last and 5 evenly spaced frames per
    # episode); the validator's PyAV pass still decodes every frame of every video file. Cases whose
    # damage may sit in any frame (random flips in an image dataset's PNG bytes) visit every frame.
    sample = [] if every else ["--max-frames-per-episode", "5"]
    sys.argv = ["validate_lerobot.py", str(d), *sample]
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        try:
            rc = validator.main()
        except BaseException as e:  # noqa: BLE001 — the validator crashing is a FAIL verdict
            traceback.print_exc()
            print(f"FAIL: validator crashed: {type(e).__name__}: {e}")
            rc = 2
    text = buf.getvalue()
    fails = [line for line in text.splitlines() if line.startswith("[FAIL]") or line.startswith("FAIL: validator")]
    return {"pass": rc == 0, "fails": [f[:300] for f in fails[:4]], "seconds": round(time.time() - t0, 2)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--golden", type=Path, required=True, help="the folder holding golden/ and golden_image/")
    ap.add_argument("--validator", type=Path, required=True, help="validate_lerobot.py")
    ap.add_argument("--only", default="", help="comma-separated case names (default: all)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", type=Path, default=None,
                    help="a JSON file of earlier verdicts by case digest: a byte-identical case run the same "
                         "way with the same validator is not validated again")
    args = ap.parse_args()
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    os.environ["HF_DATASETS_CACHE"] = str(out / ".hf-cache")
    only = set(filter(None, args.only.split(",")))
    made = make(args.golden, out, only)
    digests = {n: digest(out / n, args.validator, every) for n, _, _, every in made}
    cache = {}
    if args.cache and args.cache.exists():
        try:
            cache = json.loads(args.cache.read_text())
        except ValueError:
            cache = {}
    todo = [(n, every) for n, _, _, every in made if digests[n] not in cache]

    results = {n: cache[digests[n]] for n, _, _, _ in made if digests[n] in cache}
    if todo:
        spec = importlib.util.spec_from_file_location("validate_lerobot", args.validator)
        validator = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(validator)
        # The import that costs seconds, once, before the workers fork.
        import lerobot.datasets.lerobot_dataset  # noqa: F401
        import av  # noqa: F401
        base_view = {}

        def verdict(n, every):
            v = validate_one(validator, out / n, every)
            if v["pass"]:
                base = next(b for m, b, _, _ in made if m == n)
                if base not in base_view:
                    base_view[base] = loader_view(args.golden / base)
                with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                    v["same_as_base"] = same_view(loader_view(out / n), base_view[base])
            return v

        jobs = max(1, min(args.jobs, len(todo)))
        if jobs == 1:
            for n, every in todo:
                results[n] = verdict(n, every)
        else:
            # Fork after the import: each worker validates every jobs-th case and writes its own file.
            pids = []
            for w in range(jobs):
                pid = os.fork()
                if pid == 0:
                    part = {n: verdict(n, every) for n, every in todo[w::jobs]}
                    (out / f".verdicts-{w}.json").write_text(json.dumps(part))
                    os._exit(0)
                pids.append(pid)
            for w, pid in enumerate(pids):
                _, status = os.waitpid(pid, 0)
                p = out / f".verdicts-{w}.json"
                if status != 0 or not p.exists():
                    print(f"worker {w} died (status {status})", file=sys.stderr)
                    return 1
                results.update(json.loads(p.read_text()))
                p.unlink()
        if args.cache:
            cache.update({digests[n]: results[n] for n, _ in todo})
            args.cache.parent.mkdir(parents=True, exist_ok=True)
            tmp = args.cache.with_suffix(".tmp")
            tmp.write_text(json.dumps(cache))
            tmp.replace(args.cache)
    verdicts = {n: {"base": b, "what": w, **results[n]} for n, b, w, _ in made}
    (out / "verdicts.json").write_text(json.dumps(verdicts, indent=1))
    shutil.rmtree(out / ".hf-cache", ignore_errors=True)
    print(f"{len(verdicts)} cases ({len(todo)} validated now, {len(made) - len(todo)} from the cache), "
          f"{sum(v['pass'] for v in verdicts.values())} pass the real lerobot validator")
    return 0


if __name__ == "__main__":
    sys.exit(main())
