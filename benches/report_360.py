"""Benchmark: the whole `momo-data report` on 360 rollouts (6 tasks × s ∈ {0.1, 0.5, 0.9} × 20,
16–20 s each at 50 Hz), with the training coverage, latents (20 000 training chunks + the 360
rollouts; z_sp 512-D, z_te 256-D, float32) and 3 raters' scores — wall time of the command,
median of 3 runs, all renderings (HTML, Markdown, JSON, SVG + PNG figures).

    python benches/report_360.py [--work /tmp/reportbench]
"""

import argparse
import csv
import json
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / "target" / "release" / "momo-data"


def run(*args):
    subprocess.run([str(BIN), *map(str, args)], check=True, stdout=subprocess.DEVNULL)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=Path("/tmp/reportbench"))
    ap.add_argument("--train-latents", type=int, default=20_000)
    a = ap.parse_args()
    w = a.work
    w.mkdir(parents=True, exist_ok=True)
    if not (w / "eval_ds" / "momo.json").exists():
        run("synth", "--out", w / "rollouts", "--mode-scaler", "0.1,0.5,0.9", "--episodes", "20",
            "--no-images", "--seed", "5", "--force")
        run("ingest", w / "rollouts", "--annotations", w / "rollouts" / "annotations.csv",
            "--out", w / "eval_ds", "--formats", "robomimic", "--force")
        run("synth", "--out", w / "train", "--episodes", "5", "--no-images", "--seed", "6", "--force")
        run("ingest", w / "train", "--annotations", w / "train" / "annotations.csv",
            "--out", w / "train_ds", "--formats", "robomimic", "--force")
    m = json.loads((w / "eval_ds" / "momo.json").read_text())
    eps = m["episodes"]
    assert len(eps) == 360
    rng = np.random.default_rng(0)
    nt = a.train_latents
    tasks = sorted({e["task"] for e in eps})
    n = nt + len(eps)
    cols = {
        "id": [f"chunk{i}" for i in range(nt)] + [e["source"] for e in eps],
        "source": ["train"] * nt + ["rollout"] * len(eps),
        "task": [tasks[i % len(tasks)] for i in range(nt)] + [e["task"] for e in eps],
        "mode_scaler": np.concatenate([rng.choice([0.1, 0.9], nt), [e["mode_scaler"] for e in eps]]),
    }
    for name, d in (("z_sp", 512), ("z_te", 256)):
        z = (rng.standard_normal((n, 8)) * np.geomspace(6, 1, 8)) @ rng.standard_normal((8, d))
        z += 0.3 * rng.standard_normal((n, d))
        z = z.astype(np.float32)
        cols[name] = pa.FixedSizeListArray.from_arrays(pa.array(z.reshape(-1)), d)
    pq.write_table(pa.table(cols), w / "latents.parquet")
    with open(w / "ratings.csv", "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["rater", "rollout", "style_adhesion", "task_completion"])
        for r in ("r1", "r2", "r3"):
            for e in eps:
                wr.writerow([r, e["source"], int(np.clip(round(10 * e["mode_scaler"] + rng.normal()), 0, 10)),
                             int(rng.integers(3, 11))])
    times = []
    for _ in range(3):
        t = time.perf_counter()
        run("report", w / "eval_ds", "--train", w / "train_ds", "--latents", w / "latents.parquet",
            "--ratings", w / "ratings.csv", "--out", w / "report", "--force")
        times.append(time.perf_counter() - t)
    frames = sum(e["length"] for e in eps)
    size = sum(p.stat().st_size for p in (w / "report").rglob("*") if p.is_file())
    print(json.dumps({"rollouts": len(eps), "frames": frames, "latent_rows": n,
                      "seconds_median": statistics.median(times), "seconds": times,
                      "output_bytes": size}, indent=2))


if __name__ == "__main__":
    main()
