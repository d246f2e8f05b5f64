"""Benchmark: `merge --adopt` (move the parts' files, write the metadata) against the copying
`merge` and against the shard phase, on the same parts, side by side in one run; and how adopt's
time grows with the bytes at the same file count (`--image-size` scales the bytes, the episodes
and shards fix the file count). Checks that the adopted dataset's momo.json and LeRobot stats
equal the copying merge's.

    python benches/adopt.py [--work /tmp/bench-adopt] [--episodes 4] [--shards 4] [--image-size 128x128]

Input: `momo-data synth` JPEG ALOHA episodes, 3 tasks x 2 modes x EPISODES, 480x640 cameras,
8 s each; output: Robomimic with IMAGE-SIZE images + LeRobot (PNG frames).
"""

import argparse
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from scale_out import BIN, du, run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench-adopt"))
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--shards", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--image-size", default="128x128")
    ap.add_argument("--no-copy-merge", action="store_true", help="time merge --adopt only")
    a = ap.parse_args()
    w = a.work
    shutil.rmtree(w, ignore_errors=True)
    w.mkdir(parents=True)
    run("synth", "--out", w / "rec", "--tasks", "pick,place,pour", "--episodes", a.episodes,
        "--image-size", "480x640", "--duration", "8")
    opts = ["--annotations", w / "rec" / "annotations.csv", "--image-size", a.image_size]
    t_one = None
    if not a.no_copy_merge:
        t_one = run("ingest", w / "rec", *opts, "--out", w / "one", "--jobs", a.workers)
        shutil.rmtree(w / "one")
    t_plan = run("plan", w / "rec", *opts, "--shards", a.shards, "--out", w / "plan.json")
    t0 = time.perf_counter()
    with ThreadPoolExecutor(a.workers) as pool:
        list(pool.map(lambda k: run("ingest", "--plan", w / "plan.json", "--shard", f"{k}/{a.shards}",
                                    "--out", w / "parts" / f"part-{k}", "--jobs", 1, sync=False),
                      range(a.shards)))
    subprocess.run(["sync"], check=True)
    t_shards = time.perf_counter() - t0
    parts_bytes = du(w / "parts")
    files = sum(1 for p in (w / "parts").rglob("*") if p.is_file())
    t_merge = None
    if not a.no_copy_merge:
        t_merge = run("merge", w / "plan.json", w / "parts", "--out", w / "merged")
    t_adopt = run("merge", w / "plan.json", w / "parts", "--out", w / "adopted", "--adopt")
    print(f"episodes {6 * a.episodes}, image size {a.image_size}, parts {parts_bytes / 1e9:.2f} GB in "
          f"{files} files ({a.shards} shards)")
    if t_one is not None:
        print(f"| one-machine ingest --jobs {a.workers} | {t_one:.2f} |")
    print(f"| plan | {t_plan:.2f} |")
    print(f"| {a.shards} shards on {a.workers} workers | {t_shards:.2f} |")
    if t_merge is not None:
        print(f"| merge (copies) | {t_merge:.2f} |")
    print(f"| merge --adopt | {t_adopt:.3f} |")
    if t_merge is not None:
        print(f"merge --adopt = {t_adopt / t_one:.2%} of one-machine ingest, {t_adopt / t_merge:.2%} of merge, "
              f"{t_adopt / t_shards:.2%} of the shard phase")
        same = all((w / "merged" / f).read_bytes() == (w / "adopted" / f).read_bytes()
                   for f in ("momo.json", "lerobot/meta/stats.json"))
        print(f"momo.json and stats.json equal to the copying merge's: {same}")
        if not same:
            sys.exit("adopted metadata differs")
    check = subprocess.run([str(BIN), "validate", str(w / "adopted")], capture_output=True, text=True)
    print("validate:", check.stdout.splitlines()[0] if check.stdout else check.stderr)


if __name__ == "__main__":
    main()
