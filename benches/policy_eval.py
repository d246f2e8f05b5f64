"""A policy's closed-loop evaluation against the expert's, as issue 35's goals table: success per
(task, s) cell, Spearman rho of s against speed and acceleration per task, pace (speed_mean per
cell over the expert's) and smoothness (accel_mean / speed_mean per cell over the expert's), and
the start pose across s of each episode index, and how the policy follows the scene: per task,
the slope of its waist and shoulder at its nearest approach to the expert's first held pose, on
the expert's there (1: it goes where the object is; 0: the same place in every scene).

    python3 benches/policy_eval.py --policy WORK/momo --expert WORK/expert [--json]

Each directory is a pipeline's output root holding rollouts/ and report/ (pipelines/momo.toml
and pipelines/expert.toml write momo/ and expert/). Needs pyarrow, h5py and numpy.
"""
import argparse
import json
from collections import defaultdict
from pathlib import Path

import h5py
import numpy as np
import pyarrow.parquet as pq

TRANSFER = {("push", 0.9), ("highfive", 0.1)}


def load(root):
    root = Path(root)
    rows = pq.read_table(root / "rollouts" / "rollouts.parquet").to_pylist()
    rep = json.loads((root / "report" / "report.json").read_text())
    return root, rows, rep


def start_spread(root, rows):
    """Largest difference of qpos[0] between the s of one (task, episode index)."""
    firsts = defaultdict(list)
    for r in rows:
        task, _, ep = r["episode"].split("/")
        with h5py.File(root / "rollouts" / r["episode"], "r") as f:
            firsts[(task, ep)].append(f["observations/qpos"][0])
    return max(float(np.ptp(np.stack(v), axis=0).max()) for v in firsts.values())


def qpos_of(root, episode):
    with h5py.File(root / "rollouts" / episode, "r") as f:
        return f["observations/qpos"][:, :3]


def first_hold(q):
    """The expert's first held pose: the first frame, after it has moved 0.2 rad, at which the
    waist, shoulder and elbow all move less than 2 mrad a frame."""
    moved = np.flatnonzero(np.abs(q - q[0]).max(1) > 0.2)[0]
    v = np.abs(np.diff(q, axis=0)).max(1)
    return q[moved + np.flatnonzero(v[moved:] < 0.002)[0]]


def scene_tracking(proot, prows, eroot):
    """Per task: the least-squares slope of the policy's waist (and shoulder) at its nearest
    approach to the expert's first held pose, on the expert's, over every episode and s."""
    pts = defaultdict(list)
    for r in prows:
        key = first_hold(qpos_of(eroot, r["episode"]))
        q = qpos_of(proot, r["episode"])
        near = q[np.abs(q - key).max(1).argmin()]
        pts[r["task"]].append((key[0], near[0], key[1], near[1]))
    out = {}
    for t, v in sorted(pts.items()):
        v = np.array(v)
        # a joint whose held pose does not depend on the scene (the expert's spread is its
        # sensor noise) has no slope to measure
        out[t] = {j: (float(np.polyfit(v[:, c], v[:, c + 1], 1)[0]) if np.std(v[:, c]) > 0.02 else None)
                  for j, c in (("waist", 0), ("shoulder", 2))}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", required=True)
    ap.add_argument("--expert", required=True)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    proot, prows, prep = load(a.policy)
    eroot, _, erep = load(a.expert)
    succ = defaultdict(list)
    for r in prows:
        succ[(r["task"], r["mode_scaler"])].append(r["success"])
    ecells = {(c["task"], c["mode_scaler"]): c["metrics"] for c in erep["cells"]}
    cells = []
    for c in prep["cells"]:
        key = (c["task"], c["mode_scaler"])
        m, e = c["metrics"], ecells[key]
        smooth = (m["accel_mean"]["mean"] / max(m["speed_mean"]["mean"], 1e-9)) / \
            (e["accel_mean"]["mean"] / e["speed_mean"]["mean"])
        cells.append(dict(task=key[0], s=key[1], transfer=key in TRANSFER,
                          success=float(np.mean(succ[key])), n=len(succ[key]),
                          pace=m["speed_mean"]["mean"] / e["speed_mean"]["mean"], smoothness=smooth))
    rho = [dict(task=s["task"], metric=s["metric"], rho=s["rho"], p=s["p"]) for s in prep["spearman"]]
    out = dict(cells=cells, spearman=rho, start_spread_rad=start_spread(proot, prows),
               scene_tracking=scene_tracking(proot, prows, eroot))
    if a.json:
        print(json.dumps(out, indent=1))
        return
    print("| task | s | success | pace (× expert) | smoothness (× expert) |")
    print("|---|---|---|---|---|")
    for c in sorted(cells, key=lambda c: (c["task"], c["s"])):
        tag = " (transfer)" if c["transfer"] else ""
        print(f"| {c['task']}{tag} | {c['s']} | {c['success']:.2f} ({c['n']}) | {c['pace']:.2f} | {c['smoothness']:.2f} |")
    print()
    print("| task | rho(speed) | p | rho(accel) | p |")
    print("|---|---|---|---|---|")
    by = defaultdict(dict)
    for r in rho:
        by[r["task"]][r["metric"]] = r
    for t, d in sorted(by.items()):
        sp, ac = d.get("speed_mean"), d.get("accel_mean")
        print(f"| {t} | {sp['rho']:.2f} | {sp['p']:.1e} | {ac['rho']:.2f} | {ac['p']:.1e} |")
    print()
    print(f"start pose across s, largest spread: {out['start_spread_rad']:.4f} rad")
    print()
    print("| task | waist slope on the scene's | shoulder slope |")
    print("|---|---|---|")
    for t, d in out["scene_tracking"].items():
        print("| " + " | ".join([t] + ["—" if d[j] is None else f"{d[j]:.2f}" for j in ("waist", "shoulder")]) + " |")


if __name__ == "__main__":
    main()
