#!/usr/bin/env python3
"""A second synthetic teleop set, made differently from `momo-data synth`, so the MoMo model is
not judged on the one generator it was tuned on: h5py writes ALOHA episode files (raw, 7 dof,
one 32 × 32 camera) of four other tasks with other joint paths and timing —

  Mode A: cubic-smoothstep moves between the task's via-points, long even dwells, 18–22 s;
  Mode B: each move at 0.45–0.6 of A's time with an overshoot of 8–15 % that settles as a damped
          spring, short uneven pauses, wrist pitch swinging with the waist, 13–16 s;

coverage as the paper's (wipe, stack, wave, place in both modes; lift only in A; slide only
in B), plus annotations.csv. Usage: second_set.py OUT [--episodes N] [--seed S]."""
import argparse
import csv
import math
from pathlib import Path

import h5py
import numpy as np

TASKS = {
    # via-points (waist, shoulder, elbow, roll, wrist, rotate, gripper)
    "wipe": [(0.3, -0.2, 0.5, 0.0, 0.2, 0.0, 0.2), (-0.3, -0.2, 0.5, 0.0, 0.2, 0.0, 0.2),
             (0.3, -0.25, 0.55, 0.0, 0.2, 0.0, 0.2), (-0.3, -0.25, 0.55, 0.0, 0.2, 0.0, 0.2)],
    "stack": [(0.5, 0.1, 0.4, 0.0, 0.4, 0.0, 1.0), (0.5, 0.1, 0.4, 0.0, 0.4, 0.0, 0.1),
              (-0.2, -0.3, 0.6, 0.0, 0.3, 0.0, 0.1), (-0.2, -0.1, 0.5, 0.0, 0.4, 0.0, 1.0)],
    "wave": [(0.0, -0.9, 0.1, 0.5, -0.4, 0.0, 1.0), (0.0, -0.9, 0.1, -0.5, -0.4, 0.0, 1.0),
             (0.0, -0.9, 0.1, 0.5, -0.4, 0.0, 1.0)],
    "place": [(-0.6, 0.0, 0.5, 0.0, 0.5, 0.0, 1.0), (-0.6, 0.05, 0.45, 0.0, 0.5, 0.0, 0.2),
              (0.6, -0.1, 0.55, 0.0, 0.4, 0.8, 0.2), (0.6, -0.05, 0.5, 0.0, 0.4, 0.8, 1.0)],
    "lift": [(0.2, 0.0, 0.5, 0.0, 0.4, 0.0, 1.0), (0.2, 0.0, 0.5, 0.0, 0.4, 0.0, 0.1),
             (0.2, -0.6, 0.9, 0.0, 0.0, 0.0, 0.1)],
    "slide": [(-0.4, 0.1, 0.4, 0.0, 0.6, 0.0, 0.0), (0.4, 0.15, 0.35, 0.0, 0.6, 0.0, 0.0)],
}
COVERAGE = {"wipe": "AB", "stack": "AB", "wave": "AB", "place": "AB", "lift": "A", "slide": "B"}
HOME = (0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 0.5)
FPS = 50


def smooth(t):
    t = np.clip(t, 0, 1)
    return t * t * (3 - 2 * t)


def episode(task, mode, rng):
    jitter = rng.uniform(-0.08, 0.08, 3)
    pts = [np.array(HOME)] + [np.array(p) + np.r_[jitter, 0, 0, 0, 0] for p in TASKS[task]] + [np.array(HOME)]
    total = rng.uniform(18, 22) if mode == "A" else rng.uniform(13, 16)
    n = int(total * FPS)
    moves = len(pts) - 1
    if mode == "A":
        dwell = np.full(moves + 1, 0.8)
        move_t = np.full(moves, 1.0)
    else:
        dwell = rng.uniform(0.05, 0.5, moves + 1)
        move_t = rng.uniform(0.45, 0.6, moves)
    scale = (total - dwell.sum()) / move_t.sum()
    q = np.zeros((n, 7))
    t = np.arange(n) / FPS
    start = dwell[0]
    q[:] = pts[0]
    for i in range(moves):
        d = move_t[i] * scale
        tau = (t - start) / d
        a, b = pts[i], pts[i + 1]
        if mode == "A":
            p = smooth(tau)
        else:
            over = rng.uniform(0.08, 0.15)
            p = smooth(tau / 0.8)
            late = np.clip(tau - 0.8 / 1.0, 0, None)
            p = p + over * np.sin(2 * math.pi * 1.8 * late * d) * np.exp(-4 * late * d) * (tau > 0.8)
        sel = t >= start
        q[sel] = a + (b - a) * p[sel, None]
        start += d + dwell[i + 1]
    if mode == "B":
        q[:, 4] += 0.25 * np.sin(q[:, 0] * 3.0)       # pitch swings with the waist
    q += np.cumsum(rng.normal(0, 2e-4, q.shape), axis=0) * 0.2
    q[:, 6] = np.clip(q[:, 6], 0, 1)
    follower = np.zeros_like(q)
    cur = q[0].copy()
    for f in range(n):
        cur += (q[f] - cur) * 0.5
        follower[f] = cur
    return q.astype(np.float32), (follower + rng.normal(0, 5e-4, q.shape)).astype(np.float32)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path)
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    rows = []
    for task, modes in COVERAGE.items():
        for mode in modes:
            for i in range(a.episodes):
                action, qpos = episode(task, mode, rng)
                rel = f"{task}/mode_{mode.lower()}/episode_{i}.hdf5"
                p = a.out / rel
                p.parent.mkdir(parents=True, exist_ok=True)
                n = len(action)
                with h5py.File(p, "w") as f:
                    f.attrs["sim"] = False
                    f.attrs["compress"] = False
                    obs = f.create_group("observations")
                    obs["qpos"] = qpos
                    obs["qvel"] = np.gradient(qpos, axis=0) * FPS
                    obs["effort"] = np.zeros_like(qpos)
                    img = np.zeros((n, 32, 32, 3), np.uint8)
                    x = ((qpos[:, 0] + 1) * 14).clip(0, 31).astype(int)
                    y = ((qpos[:, 1] + 1.5) * 12).clip(0, 31).astype(int)
                    img[np.arange(n), y, x] = 255
                    img[..., 1] = 60 + 30 * list(COVERAGE).index(task)
                    obs.create_group("images").create_dataset("cam_high", data=img, chunks=(1, 32, 32, 3))
                    f["action"] = action
                rows.append((rel, task, mode, 0.9 if mode == "A" else 0.1))
    with open(a.out / "annotations.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", "task", "mode", "mode_scaler"])
        w.writerows(rows)
    print(f"wrote {len(rows)} episodes to {a.out}")


if __name__ == "__main__":
    main()
