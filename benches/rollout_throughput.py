"""Evaluation throughput (issue 39): the 360 rollouts of pipelines/momo.toml's `rollouts` stage
(six tasks x s in {0.1, 0.5, 0.9} x 20 episodes, cam_high at 64 x 64, seed 1) with a trained
MoMo run, timed as whole `momo-data rollout` processes in one run:

  - v1, one child, one observation a query (`--batch 1 --jobs 1`: what rollout did before
    protocol v2);
  - v2, one child, a (task, s) cell of 20 episodes a query (`--jobs 1`);
  - v2, two children (`--jobs 2`);
  - and the same at `--query-every 1` (the paper's rate), v2 with two children only unless
    --all (v1 there takes about 90 min).

    python3 benches/rollout_throughput.py --model WORK/momo/run [--bin target/release/momo-data]
        [--episodes 20] [--query-every 10,1] [--all] [--json]

Each configuration's success count is printed too: batching changes only the rounding of the
forward, so the counts should agree within an episode or two.
"""
import argparse
import json
import os
import subprocess
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parent.parent


def rollout(bin_path, model, out, every, episodes, extra):
    cmd = [str(bin_path), "rollout", "--policy", "momo", "--model", str(model), "--episodes", str(episodes),
           "--cameras", "cam_high", "--image-size", "64x64", "--query-every", str(every), "--seed", "1",
           "--out", str(out), "--force", "--json", *extra]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{p.stderr}")
    summary = json.loads(p.stdout)
    rows = pq.read_table(Path(out) / "rollouts.parquet").to_pylist()
    return {"wall_s": round(wall, 1), "queries": sum(r["queries"] for r in rows),
            "success": sum(r["success"] for r in rows), "episodes": len(rows),
            "latency_ms": round(summary["policy_latency_ms"], 2)}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True)
    ap.add_argument("--bin", default=ROOT / "target" / "release" / "momo-data")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--query-every", default="10,1")
    ap.add_argument("--all", action="store_true", help="also v1 at --query-every 1 (about 45 min)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    configs = [("v1, 1 child, batch 1", ["--batch", "1", "--jobs", "1"]),
               ("v2, 1 child, batch 20", ["--jobs", "1"]),
               ("v2, 2 children, batch 20", ["--jobs", "2"])]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for every in [int(x) for x in a.query_every.split(",")]:
            for name, extra in configs:
                if every == 1 and extra != ["--jobs", "2"] and not a.all:
                    continue
                r = rollout(a.bin, a.model, Path(tmp) / "r", every, a.episodes, extra)
                r.update(config=name, query_every=every)
                results.append(r)
                if not a.json:
                    print(f"query every {every:>2}  {name:<26} {r['wall_s']:>7.1f} s  {r['queries']:>7} queries  "
                          f"{r['latency_ms']:>6.2f} ms/query  success {r['success']}/{r['episodes']}", flush=True)
    if a.json:
        print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
