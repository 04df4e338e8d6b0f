#!/usr/bin/env python
"""Time the real lerobot's delete_episodes against `untether dataset delete` on the same dataset.

Usage (lerobot venv: PY=$(../shared/lerobot/setup-venv.sh)):
    HF_HUB_OFFLINE=1 $PY tests/crosscheck/lerobot_delete.py DATASET_DIR --episodes 10,50,150,300 \
        [--untether target/release/untether] [--validate ../shared/lerobot/validate_lerobot.py]

Both write to fresh folders beside DATASET_DIR (removed afterwards unless --keep); DATASET_DIR is never
modified. Prints one line per tool: wall time, episodes/frames of the result.
"""
import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path


def summary(d: Path) -> str:
    info = json.loads((d / "meta" / "info.json").read_text())
    return f"{info['total_episodes']} episodes, {info['total_frames']} frames"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("root", type=Path)
    ap.add_argument("--episodes", default="10,50,150,300")
    ap.add_argument("--untether", type=Path, default=None, help="untether binary to time side by side")
    ap.add_argument("--validate", type=Path, default=None, help="validate_lerobot.py: validate both results")
    ap.add_argument("--keep", action="store_true")
    a = ap.parse_args()
    root = a.root.resolve()
    eps = [int(x) for x in a.episodes.split(",")]
    outs = []

    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.datasets.dataset_tools import delete_episodes

    out_py = root.parent / f"{root.name}.lerobot-deleted"
    shutil.rmtree(out_py, ignore_errors=True)
    t0 = time.time()
    ds = LeRobotDataset(f"local/{root.name}", root=root)
    t1 = time.time()
    delete_episodes(ds, eps, output_dir=out_py, repo_id=f"local/{root.name}_deleted")
    t2 = time.time()
    print(f"lerobot delete_episodes: {t2 - t1:.2f} s (+ {t1 - t0:.2f} s to open) -> {summary(out_py)}")
    outs.append(out_py)

    if a.untether:
        out_rs = root.parent / f"{root.name}.untether-deleted"
        shutil.rmtree(out_rs, ignore_errors=True)
        t0 = time.time()
        r = subprocess.run([str(a.untether), "dataset", "delete", str(root), "--episodes", a.episodes,
                            "--out", str(out_rs)], capture_output=True, text=True)
        t1 = time.time()
        if r.returncode != 0:
            print(f"untether dataset delete failed ({r.returncode}): {r.stderr.strip()}")
        else:
            print(f"untether dataset delete: {t1 - t0:.2f} s (open included) -> {summary(out_rs)}")
            outs.append(out_rs)

    if a.validate:
        for o in outs:
            r = subprocess.run([sys.executable, str(a.validate), str(o), "--max-frames-per-episode", "3"],
                               capture_output=True, text=True)
            print(f"validate {o.name}: {r.stdout.strip().splitlines()[-1] if r.stdout.strip() else r.stderr[-300:]}")
    if not a.keep:
        for o in outs:
            shutil.rmtree(o, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
