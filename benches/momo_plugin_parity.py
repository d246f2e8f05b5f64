"""MoMo trained two ways on one dataset, its Stage 1 probes side by side (issue 36's goal: within
0.05): `momo-data train --trainer momo` (momo_torch's own loop) and `momo-data train --trainer
lerobot-momo` (LeRobot's `lerobot-train --policy.type=momo`, the lerobot_policy_momo plugin).
Both checkpoints are loaded with `momo_torch.load` and measured by the same code
(momo_torch.train.stage1_metrics on the dataset's features/): the held-out linear probes
(mode from z_te and z_sp, task from z_sp and z_te), the reconstruction L1, and the swap effect.

    MOMO_LEROBOT_PYTHON=~/.cache/momo-data/lerobot-0.6.1/bin/python \\
      python3 benches/momo_plugin_parity.py DATASET WORKDIR [--stage1-steps 1000] [--json]

DATASET needs lerobot/, features/ and swap pairs (ingest --formats robomimic,lerobot; features;
pair-swaps). Stage 2 is left out of both (one step in the plugin's, which needs one): the probes
are Stage 1's. The Python in MOMO_LEROBOT_PYTHON needs lerobot 0.6, momo_torch and the plugin.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = os.environ.get("MOMO_BIN", str(ROOT / "target" / "release" / "momo-data"))

MEASURE = r"""
import json, sys
import numpy as np, torch
import momo_torch
from momo_torch import data as D
from momo_torch.infer import encode_all
from momo_torch.train import stage1_metrics
run, fdir = sys.argv[1], sys.argv[2]
m = momo_torch.load(run)
chunks = D.read_chunks({"arrays": f"{fdir}/features.hdf5", "chunks": f"{fdir}/chunks.parquet"})
pairs = D.read_pairs(f"{fdir}/swap_pairs.parquet", chunks)
enc = encode_all(m.stage1, chunks.actions, chunks.dct, m.device)
print(json.dumps(stage1_metrics(m.stage1, chunks, pairs, enc, m.device)))
"""


def train(dataset, out, trainer, sets, env):
    cmd = [BIN, "train", str(dataset), "--trainer", trainer, "--out", str(out), "--force", "--json"]
    for k, v in sets:
        cmd += ["--set", f"{k}={v}"]
    t = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} exited {p.returncode}:\n{p.stderr[-3000:]}")
    return time.time() - t


def measure(py, run, dataset, env):
    p = subprocess.run([py, "-c", MEASURE, str(run), str(Path(dataset) / "features")],
                       capture_output=True, text=True, env=env)
    if p.returncode != 0:
        sys.exit(f"measuring {run}:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("work")
    ap.add_argument("--stage1-steps", type=int, default=1000)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    py = os.environ.get("MOMO_LEROBOT_PYTHON")
    if not py:
        sys.exit("set MOMO_LEROBOT_PYTHON to a Python with lerobot 0.6, momo_torch and lerobot_policy_momo")
    env = dict(os.environ, MOMO_PYTHON=py, HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1")
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    n = a.stage1_steps
    secs = {
        "momo": train(a.dataset, work / "momo", "momo", [("steps", n), ("s2_steps", 0)], env),
        "lerobot-momo": train(a.dataset, work / "lerobot-momo", "lerobot-momo",
                              [("steps", n + 1), ("policy.steps", n), ("batch_size", 32)], env),
    }
    res = {k: measure(py, work / k, a.dataset, env) for k in secs}
    rows = []
    for name, get in (
        ("mode from z_te", lambda m: m["probe"]["zq_te"]["mode"]),
        ("mode from z_sp", lambda m: m["probe"]["zq_sp"]["mode"]),
        ("task from z_sp", lambda m: m["probe"]["zq_sp"]["task"]),
        ("task from z_te", lambda m: m["probe"]["zq_te"]["task"]),
        ("swap: donor nearer (held out)", lambda m: m["swap_effect"]["held_out_donor_nearer"]),
        ("reconstruction L1 (held out)", lambda m: m["recon_l1"]["valid"]),
    ):
        x, y = get(res["momo"]), get(res["lerobot-momo"])
        rows.append(dict(metric=name, momo=x, lerobot_momo=y, difference=None if x is None or y is None else y - x))
    out = dict(stage1_steps=n, seconds=secs, rows=rows)
    if a.json:
        print(json.dumps(out, indent=2))
        return
    print(f"Stage 1, {n} steps: train --trainer momo {secs['momo']:.0f} s, --trainer lerobot-momo "
          f"{secs['lerobot-momo']:.0f} s")
    print(f"| metric | --trainer momo | lerobot-train --policy.type=momo | difference |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['metric']} | {r['momo']:.3f} | {r['lerobot_momo']:.3f} | {r['difference']:+.3f} |")


if __name__ == "__main__":
    main()
