#!/usr/bin/env python
"""Time the real lerobot's split_dataset and merge_datasets against `untether dataset split` / `merge`.

Usage (lerobot venv: PY=$(../shared/lerobot/setup-venv.sh)):
    HF_HUB_OFFLINE=1 $PY tests/crosscheck/lerobot_split_merge.py DATASET_DIR --val 0,100,200,300 \
        [--untether target/release/untether]

Splits DATASET_DIR into train (every other episode) and val (--val), then merges val and train back,
with each tool, into fresh folders beside DATASET_DIR (removed afterwards unless --keep); DATASET_DIR
is never modified. Prints one line per step and tool: wall time, episodes/frames of the result.
"""
import argparse
import json
import shutil
import subprocess
import time
from pathlib import Path


def summary(d: Path) -> str:
    info = json.loads((d / "meta" / "info.json").read_text())
    return f"{info['total_episodes']} episodes, {info['total_frames']} frames"


def run(cmd):
    t0 = time.time()
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    t1 = time.time()
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, cmd))} failed ({r.returncode}): {r.stderr.strip()}")
    return t1 - t0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("root", type=Path)
    ap.add_argument("--val", default="0,100,200,300")
    ap.add_argument("--untether", type=Path, default=None)
    ap.add_argument("--skip-lerobot", action="store_true")
    ap.add_argument("--keep", action="store_true")
    a = ap.parse_args()
    root = a.root.resolve()
    n = json.loads((root / "meta" / "info.json").read_text())["total_episodes"]
    val = [int(x) for x in a.val.split(",")]
    train = [e for e in range(n) if e not in val]
    outs = []

    if not a.skip_lerobot:
        from lerobot.datasets.dataset_tools import merge_datasets, split_dataset
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        base = root.parent / f"{root.name}.lerobot-split"
        shutil.rmtree(base, ignore_errors=True)
        ds = LeRobotDataset(f"local/{root.name}", root=root)
        t0 = time.time()
        parts = split_dataset(ds, {"train": train, "val": val}, output_dir=base)
        t1 = time.time()
        print(f"lerobot split_dataset: {t1 - t0:.2f} s -> train {summary(base / 'train') if (base / 'train').exists() else parts['train'].root}")
        merged = root.parent / f"{root.name}.lerobot-merged"
        shutil.rmtree(merged, ignore_errors=True)
        t0 = time.time()
        merge_datasets([parts["val"], parts["train"]], output_repo_id=f"local/{root.name}_merged", output_dir=merged)
        t1 = time.time()
        print(f"lerobot merge_datasets: {t1 - t0:.2f} s -> {summary(merged)}")
        outs += [base, merged]

    if a.untether:
        base = root.parent / f"{root.name}.untether-split"
        shutil.rmtree(base, ignore_errors=True)
        parts = [f"train={','.join(map(str, train))}", f"val={a.val}"]
        dt = run([a.untether, "dataset", "split", root, "--parts", *parts, "--out-root", base])
        print(f"untether dataset split: {dt:.2f} s -> train {summary(base / 'train')}, val {summary(base / 'val')}")
        merged = root.parent / f"{root.name}.untether-merged"
        shutil.rmtree(merged, ignore_errors=True)
        dt = run([a.untether, "dataset", "merge", merged, base / "val", base / "train"])
        print(f"untether dataset merge: {dt:.2f} s -> {summary(merged)}")
        outs += [base, merged]

    if not a.keep:
        for o in outs:
            shutil.rmtree(o, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
