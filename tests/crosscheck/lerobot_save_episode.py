#!/usr/bin/env python
"""Anchor for benches/record_realtime.rs: the same episode (three 640x480 cameras, 50 fps, the features
untether records) written by the real lerobot 0.6.1, timed.

    VENV=$(../shared/lerobot/setup-venv.sh)
    HF_HUB_OFFLINE=1 $VENV tests/crosscheck/lerobot_save_episode.py --frames 500 [--streaming]
        [--vcodec libx264 --preset ultrafast]

Reports the time spent in add_frame (lerobot's recording loop pays it every tick), the time from the
end of the take to save_episode returning (what the operator waits for), and the peak RSS. Frames are
synthetic (a moving band, like the simulator's motion), generated before timing starts.
"""

import argparse
import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from lerobot.datasets.lerobot_dataset import LeRobotDataset

JOINTS = [f"{s}_{j}" for s in ("left", "right") for j in
          ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper")]
CAMS = ["cam_high", "cam_left_wrist", "cam_right_wrist"]


def features(h, w):
    f = {k: {"dtype": "float32", "shape": (14,), "names": JOINTS}
         for k in ("observation.state", "observation.velocity", "observation.effort", "action")}
    for k in ("observation.base_cmd", "observation.base_odom"):
        f[k] = {"dtype": "float32", "shape": (2,), "names": ["linear_x", "angular_z"]}
    for c in CAMS:
        f[f"observation.images.{c}"] = {"dtype": "video", "shape": (h, w, 3), "names": ["height", "width", "channels"]}
    return f


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--streaming", action="store_true", help="lerobot's streaming_encoding=True")
    ap.add_argument("--vcodec", default=None, help="e.g. libx264 (default: lerobot's libsvtav1)")
    ap.add_argument("--preset", default=None, help="encoder preset, e.g. ultrafast for libx264")
    ap.add_argument("--keep", type=Path, default=None, help="keep the dataset here")
    a = ap.parse_args()

    root = Path(tempfile.mkdtemp()) / "anchor"
    kw = {}
    if a.streaming:
        kw["streaming_encoding"] = True
    if a.vcodec:
        import dataclasses
        from lerobot.configs.video import rgb_encoder_defaults
        kw["rgb_encoder"] = dataclasses.replace(rgb_encoder_defaults(), vcodec=a.vcodec, preset=a.preset)
    ds = LeRobotDataset.create("local/anchor", fps=50, features=features(a.height, a.width), root=root,
                               robot_type="aloha", use_videos=True, image_writer_threads=4 * len(CAMS), **kw)
    base = np.zeros((a.height, a.width, 3), np.uint8)
    base[..., 0] = np.arange(a.width, dtype=np.uint8)[None, :] // 3
    frames = []
    for k in range(min(a.frames, 50)):
        img = base.copy()
        x = (k * 8) % a.width
        img[:, x:x + 8, :] = 250
        frames.append(img)
    t_add = 0.0
    worst = 0.0
    t_take = time.perf_counter()
    for k in range(a.frames):
        q = np.sin(np.arange(14, dtype=np.float32) * 0.1 + k * 0.01).astype(np.float32)
        fr = {"observation.state": q, "observation.velocity": q, "observation.effort": q, "action": q,
              "observation.base_cmd": np.zeros(2, np.float32), "observation.base_odom": np.zeros(2, np.float32),
              "task": "pick up the tube from the rack"}
        for c in CAMS:
            fr[f"observation.images.{c}"] = frames[k % len(frames)]
        t0 = time.perf_counter()
        ds.add_frame(fr)
        dt = time.perf_counter() - t0
        t_add += dt
        worst = max(worst, dt)
        # Real time: the recording loop ticks at 50 Hz.
        sleep = (k + 1) / 50 - (time.perf_counter() - t_take)
        if sleep > 0:
            time.sleep(sleep)
    t0 = time.perf_counter()
    ds.save_episode()
    t_save = time.perf_counter() - t0
    ds.finalize()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    mode = "streaming" if a.streaming else "default"
    print(f"lerobot 0.6.1 save_episode ({mode}, {a.vcodec or 'av1'}): {a.frames} frames x {len(CAMS)} cameras "
          f"{a.width}x{a.height}")
    print(f"  add_frame           mean {t_add / a.frames * 1e3:.2f} ms, worst {worst * 1e3:.1f} ms per tick")
    print(f"  stop -> saved       {t_save:.2f} s (save_episode)")
    print(f"  peak RSS            {rss:.0f} MiB")
    if a.keep:
        shutil.copytree(root, a.keep, dirs_exist_ok=True)
    shutil.rmtree(root.parent, ignore_errors=True)


if __name__ == "__main__":
    main()
