"""Benchmark: `momo-data ingest` against the Python converter a user would write instead, on the
same synthetic input, side by side in one run. Reports wall time and peak RSS (the kernel's
`ru_maxrss` of the process, from `wait4`).

    python benches/ingest_vs_python.py [--work bench-work] [--episodes 20] [--flat 10,40] [--repeat 1]

With `--repeat N` the three runs (momo-data, Python, momo-data with the full JPEG decode) go round
N times, interleaved, so that a slow spell of a shared machine falls on both sides; each round is
a row and the speed-ups are given per round and as the median.

Input: JPEG-compressed 7-dof ALOHA episodes, 900 frames, two 480x640 cameras (momo-data synth);
output: Robomimic with 128x128 images + LeRobot.
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / "target" / "release" / "momo-data"


def measure(cmd, env=None):
    """Wall time and peak RSS (MiB) of `cmd`, a single process. The peak is the kernel's own
    (`wait4`'s `ru_maxrss`), not sampled: polling psutil every 20 ms, as this did until issue 24's
    session 14, cost the measured run ~1 s of CPU in 12 s on this 2-core machine (the poller
    scans every process each time), which a tool using both cores pays and a one-core one does
    not, and still missed peaks between samples."""
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err,
                             env=None if env is None else {**os.environ, **env})
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        if p.returncode != 0:
            err.seek(0)
            sys.exit(f"{cmd} failed: {err.read().decode()}")
    return wall, usage.ru_maxrss / 1024


def recordings(work, n):
    d = work / f"rec{n}"
    if not d.exists():
        half = n // 2
        subprocess.run([BIN, "synth", "--out", d, "--tasks", "pick", "--episodes", str(half),
                        "--duration", "18", "--image-size", "480x640", "--seed", "5"], check=True,
                       stdout=subprocess.DEVNULL)
    return d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=ROOT / "bench-work")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--flat", default="10,40", help="episode counts for the memory-flatness check")
    ap.add_argument("--jobs", type=int, default=os.cpu_count())
    ap.add_argument("--repeat", type=int, default=1, help="rounds of the three runs, interleaved")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    rows = []
    n = args.episodes
    rec = recordings(args.work, n)
    ingest = [BIN, "ingest", rec, "--image-size", "128x128", "--jobs", str(args.jobs), "--out"]
    ratios = []
    for r in range(args.repeat):
        round_ = f" (round {r + 1})" if args.repeat > 1 else ""
        out = args.work / "out_momo"
        shutil.rmtree(out, ignore_errors=True)
        mt, mm = measure(ingest + [out])
        pout = args.work / "out_python"
        shutil.rmtree(pout, ignore_errors=True)
        pt, pm = measure([sys.executable, ROOT / "benches" / "python_converter.py", rec, pout, "--image-size", "128x128"])
        # The full JPEG decode the planes path replaced (issue 24), same input, same run.
        dout = args.work / "out_momo_full"
        shutil.rmtree(dout, ignore_errors=True)
        dt, dm = measure(ingest + [dout], env={"MOMO_JPEG_FULL": "1"})
        rows.append((f"{n} episodes: momo-data ingest --jobs {args.jobs}{round_}", mt, mm))
        rows.append((f"{n} episodes: momo-data ingest --jobs {args.jobs}, MOMO_JPEG_FULL=1{round_}", dt, dm))
        rows.append((f"{n} episodes: Python h5py+OpenCV+pyarrow converter{round_}", pt, pm))
        ratios.append((pt / mt, pt / dt))
    for k in [int(x) for x in args.flat.split(",") if x]:
        r = recordings(args.work, k)
        o = args.work / f"out_flat{k}"
        shutil.rmtree(o, ignore_errors=True)
        t, m = measure([BIN, "ingest", r, "--out", o, "--image-size", "128x128", "--jobs", str(args.jobs)])
        rows.append((f"{k} episodes: momo-data ingest --jobs {args.jobs}", t, m))
    print("| run | wall s | peak RSS MiB |")
    print("|---|---:|---:|")
    for name, t, m in rows:
        print(f"| {name} | {t:.1f} | {m:.0f} |")
    print()
    for r, (planes, full) in enumerate(ratios):
        round_ = f" round {r + 1}" if len(ratios) > 1 else ""
        print(f"speed-up vs Python{round_}: {planes:.2f}x (MOMO_JPEG_FULL=1: {full:.2f}x)")
    if len(ratios) > 1:
        med = statistics.median(p for p, _ in ratios), statistics.median(f for _, f in ratios)
        print(f"median speed-up vs Python: {med[0]:.2f}x (MOMO_JPEG_FULL=1: {med[1]:.2f}x)")
    print(f"decoded 480x640x3 episode = {900 * 2 * 480 * 640 * 3 / 2**20:.0f} MiB")


if __name__ == "__main__":
    main()
