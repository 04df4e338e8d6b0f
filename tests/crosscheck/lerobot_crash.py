#!/usr/bin/env python
"""Record a dataset with the real lerobot and die without finalize(), as a crash or a kill does.

Usage (lerobot venv): HF_HUB_OFFLINE=1 $PY tests/crosscheck/lerobot_crash.py OUT_DIR [--episodes 3]
    [--frames 25] [--image]

lerobot 0.6.1 keeps the data file's ParquetWriter open across episodes and buffers the episodes
metadata (10 episodes) before it writes them through another open writer: a process that dies before
finalize() leaves a data parquet without its footer and no (or a footerless) episodes parquet, beside
complete videos and info.json. OUT_DIR is what `untether dataset repair` is given.
"""
import argparse
import os
import shutil
from pathlib import Path

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--frames", type=int, default=25)
    ap.add_argument("--image", action="store_true", help="store the camera as PNG images, not video")
    a = ap.parse_args()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    shutil.rmtree(a.out, ignore_errors=True)
    names = [f"j{i}" for i in range(14)]
    features = {
        "observation.state": {"dtype": "float32", "shape": (14,), "names": names},
        "action": {"dtype": "float32", "shape": (14,), "names": names},
        "observation.images.cam_high": {
            "dtype": "image" if a.image else "video",
            "shape": (96, 128, 3),
            "names": ["height", "width", "channels"],
        },
    }
    ds = LeRobotDataset.create(
        "local/crashed", fps=50, features=features, root=a.out, robot_type="aloha",
        use_videos=not a.image,
    )
    rng = np.random.default_rng(7)
    for e in range(a.episodes):
        for f in range(a.frames):
            img = np.zeros((96, 128, 3), dtype=np.uint8)
            img[:, :, 0] = (f * 9) % 256
            img[:, :, 1] = np.arange(128, dtype=np.uint8)[None, :] * 2
            img[:, :, 2] = (e * 80) % 256
            ds.add_frame({
                "observation.state": (np.arange(14) * 0.1 + f * 0.01 + e).astype(np.float32),
                "action": rng.standard_normal(14).astype(np.float32),
                "observation.images.cam_high": img,
                "task": "pick up the tube" if e % 2 == 0 else "put the tube back",
            })
        ds.save_episode()
    os._exit(0)  # no finalize(): the writers' footers are never written


if __name__ == "__main__":
    raise SystemExit(main())
