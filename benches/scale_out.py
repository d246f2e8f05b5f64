"""Benchmark: sharded ingest (plan + N shard processes on W parallel workers + merge) against
one-machine `ingest` of the same episodes, side by side in one run; and merge's throughput
against `cp -r` of the same part bytes. Checks the two datasets are byte-identical.

    python benches/scale_out.py [--work /tmp/bench-scale] [--episodes 4] [--shards 4] [--workers 2]

Input: `momo-data synth` JPEG ALOHA episodes, 3 tasks x 2 modes x EPISODES, 480x640 cameras,
8 s each; output: Robomimic with 128x128 images + LeRobot (PNG frames).
"""

import argparse
import filecmp
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / "target" / "release" / "momo-data"


def run(*args, sync=True):
    """Wall time of one momo-data command, including the writeback of what it wrote (`sync`),
    so no step pays for an earlier one's dirty pages."""
    t0 = time.perf_counter()
    p = subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"momo-data {args} failed: {p.stderr}")
    if sync:
        subprocess.run(["sync"], check=True)
    return time.perf_counter() - t0


def du(path):
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file())


def same(a, b):
    c = filecmp.dircmp(a, b)
    stack = [c]
    while stack:
        d = stack.pop()
        if d.left_only or d.right_only or d.diff_files or d.funny_files:
            return False
        _, mismatch, errors = filecmp.cmpfiles(d.left, d.right, d.common_files, shallow=False)
        if mismatch or errors:
            return False
        stack.extend(d.subdirs.values())
    return True


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench-scale"))
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--shards", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    w = a.work
    shutil.rmtree(w, ignore_errors=True)
    w.mkdir(parents=True)
    run("synth", "--out", w / "rec", "--tasks", "pick,place,pour", "--episodes", a.episodes,
        "--image-size", "480x640", "--duration", "8")
    subprocess.run(["sync"], check=True)
    opts = ["--annotations", w / "rec" / "annotations.csv", "--image-size", "128x128"]
    n_eps = 6 * a.episodes
    t_one = run("ingest", w / "rec", *opts, "--out", w / "one", "--jobs", a.workers)

    t_plan = run("plan", w / "rec", *opts, "--shards", a.shards, "--out", w / "plan.json")
    t0 = time.perf_counter()
    with ThreadPoolExecutor(a.workers) as pool:
        times = list(pool.map(
            lambda k: run("ingest", "--plan", w / "plan.json", "--shard", f"{k}/{a.shards}",
                          "--out", w / "parts" / f"part-{k}", "--jobs", 1, sync=False),
            range(a.shards)))
    subprocess.run(["sync"], check=True)
    t_shards = time.perf_counter() - t0
    t_merge = run("merge", w / "plan.json", w / "parts", "--out", w / "merged")
    t0 = time.perf_counter()
    subprocess.run(["cp", "-r", str(w / "parts"), str(w / "parts-copy")], check=True)
    subprocess.run(["sync"], check=True)
    t_cp = time.perf_counter() - t0
    parts_mb = du(w / "parts") / 1e6
    identical = same(w / "one", w / "merged")
    total = t_plan + t_shards + t_merge
    print(f"episodes: {n_eps}, input {du(w / 'rec') / 1e6:.0f} MB, parts {parts_mb:.0f} MB, "
          f"dataset {du(w / 'one') / 1e6:.0f} MB, byte-identical: {identical}")
    print(f"| one-machine ingest --jobs {a.workers} | {t_one:.2f} |")
    print(f"| plan | {t_plan:.2f} |")
    print(f"| {a.shards} shards on {a.workers} workers (--jobs 1 each) | {t_shards:.2f} "
          f"(per shard {min(times):.2f}–{max(times):.2f}) |")
    print(f"| merge | {t_merge:.2f} |")
    print(f"| sharded total | {total:.2f} |")
    print(f"| cp -r of the parts + sync | {t_cp:.2f} |")
    print(f"plan + merge = {(t_plan + t_merge) / t_one:.1%} of one-machine ingest; "
          f"merge {parts_mb / t_merge:.0f} MB/s vs cp {parts_mb / t_cp:.0f} MB/s "
          f"({t_merge / t_cp:.1f}x cp's time); per episode {t_shards * a.workers / n_eps:.2f} worker-s")
    if not identical:
        sys.exit("merged dataset differs from the one-machine one")


if __name__ == "__main__":
    main()
