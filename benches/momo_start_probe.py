"""Does a MoMo policy's first chunk depend on the scene? Open loop, at frame 0 of every episode of a
dataset (where the arm rests in the same pose in every scene, so only the camera can say where the
object is): the policy's waist at the chunk's last frame against the demonstration's at that
frame, per task — the least-squares slope (1: the chunk points where the scene's demonstration
goes; 0: the same place in every scene) and the correlation (issue 35, BENCHMARKS.md).

    python3 benches/momo_start_probe.py RUN DATASET/robomimic.hdf5     # a Python with torch

Use the training dataset and one synthesized with another seed (held-out scenes). The velocity
at frame 0 is zero, the time 0 and the qpos range the pose itself, as the rollout sends them.
"""
import sys
from pathlib import Path

import h5py
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "trainers" / "momo"))
from momo_torch import load  # noqa: E402


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    torch.set_num_threads(2)
    m = load(sys.argv[1])
    cams = m.cfg.cameras
    pts = {}
    with h5py.File(sys.argv[2], "r") as f:
        for k in f["data"]:
            g = f["data"][k]
            a = g["actions"]
            if len(a) < m.cfg.T:
                continue
            q0 = g["obs/qpos"][0]
            # frame 0 as the rollout sends it: no velocity yet, the range so far the pose itself
            obs = {"qpos": q0, "qvel": np.zeros(len(q0), np.float32), "frame": 0, "qpos_min": q0, "qpos_max": q0,
                   **{f"{c}_image": g[f"obs/{c}_image"][0] for c in cams}}
            chunk = m.act(obs, g.attrs["task"], float(g.attrs["mode_scaler"]))
            pts.setdefault(g.attrs["task"], []).append((a[m.cfg.T - 1, 0], chunk[-1, 0]))
    print("| task | episodes | demos' waist sd (rad) | slope | correlation |")
    print("|---|---|---|---|---|")
    for t, v in sorted(pts.items()):
        v = np.array(v)
        print(f"| {t} | {len(v)} | {v[:, 0].std():.3f} | {np.polyfit(v[:, 0], v[:, 1], 1)[0]:.2f} | "
              f"{np.corrcoef(v.T)[0, 1]:.2f} |")


if __name__ == "__main__":
    main()
