#!/usr/bin/env python3
"""The MoMo model's goals on a dataset (after features + pair-swaps), beside the built-in rvq:
held-out linear-probe accuracy of task and mode from each stream (the same probe for both
trainers: multinomial logistic regression on the train split, scored on the valid split), per
level perplexity, the swap effect and s-conditioning (MoMo's metrics.json), and wall time.

  python benches/momo_model.py DATASET WORK [--set KEY=VALUE ...]      # a Python with torch

Runs `momo-data train --trainer momo` (defaults) and `--trainer rvq`, prints one JSON object."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "trainers" / "momo"))
from momo_torch.train import linear_probe  # noqa: E402

BIN = os.environ.get("MOMO_BIN", str(ROOT / "target" / "release" / "momo-data"))


def train(ds, out, trainer, sets):
    t0 = time.time()
    env = dict(os.environ, MOMO_PYTHON=sys.executable)
    subprocess.run([BIN, "train", ds, "--trainer", trainer, "--out", out, "--force", *sets], check=True,
                   env=env, stdout=subprocess.DEVNULL)
    return time.time() - t0


def probes(ds, latents):
    chunks = pq.read_table(Path(ds) / "features" / "chunks.parquet", columns=["chunk_id", "task", "mode", "split"]).to_pandas()
    lat = pq.read_table(latents).to_pandas()
    lat = lat[lat.source == "train"].set_index("chunk_id").loc[chunks.chunk_id]
    valid = (chunks.split == "valid").values
    tasks = sorted(set(chunks.task))
    y_task = np.array([tasks.index(t) for t in chunks.task])
    y_mode = (chunks["mode"] == "B").values.astype(int)
    out = {}
    for col in ("z_sp", "z_te"):
        x = torch.tensor(np.stack(lat[col].values), dtype=torch.float64)
        v = torch.tensor(valid)
        out[col] = dict(task=linear_probe(x[~v], y_task[~valid], x[v], y_task[valid], len(tasks)),
                        mode=linear_probe(x[~v], y_mode[~valid], x[v], y_mode[valid], 2))
    return out


def main():
    ds, work = sys.argv[1], Path(sys.argv[2])
    sets = []
    for kv in sys.argv[3:]:
        sets += ["--set", kv.removeprefix("--set=")] if kv != "--set" else []
    work.mkdir(parents=True, exist_ok=True)
    res = {}
    secs = train(ds, work / "momo", "momo", sets)
    m = json.loads((work / "momo" / "metrics.json").read_text())
    res["momo"] = dict(seconds=round(secs, 1), probe=probes(ds, work / "momo" / "latents.parquet"),
                       perplexity=dict(spatial=[round(l["perplexity"], 1) for l in m["stage1"]["spatial"]["levels"]],
                                       temporal=[round(l["perplexity"], 1) for l in m["stage1"]["temporal"]["levels"]]),
                       used=dict(spatial=[round(l["used_fraction"], 2) for l in m["stage1"]["spatial"]["levels"]],
                                 temporal=[round(l["used_fraction"], 2) for l in m["stage1"]["temporal"]["levels"]]),
                       swap_effect=m["stage1"]["swap_effect"], recon_l1=m["stage1"]["recon_l1"],
                       conditioning=m.get("stage2", {}).get("conditioning"),
                       stage_seconds=dict(stage1=round(m["stage1"]["seconds"], 1),
                                          stage2=round(m.get("stage2", {}).get("seconds", 0), 1)))
    secs = train(ds, work / "rvq", "rvq", [])
    res["rvq"] = dict(seconds=round(secs, 1), probe=probes(ds, work / "rvq" / "latents.parquet"))
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
