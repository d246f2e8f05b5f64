"""Benchmark: what the second core gives `momo-data ingest`, against what it gives two
independent one-thread ingests run at once (the most any tool could get from it on this machine).

    python benches/thread_scaling.py [--work bench-work] [--episodes 20] [--rounds 4] [BIN...]

Each round runs, for every binary given (default: target/release/momo-data), `ingest --jobs 1`
and `--jobs 2` of the same 20 synth episodes (JPEG 480x640 → 128x128 Robomimic + LeRobot), then
two `--jobs 1` ingests of the first binary at once. A shared machine's CPU speed can swing by
half within minutes, so wall-time ratios of runs a minute apart are noise. Each run is therefore
reported with its *efficiency*: the machine's user + system time over the run (`/proc/stat`) over
cores × wall, and its speed-up as 2 × efficiency(--jobs 2) / efficiency(--jobs 1) of the same
round. Steal (time the hypervisor took from the VM's cores) is reported beside it. The CPU time
is the whole machine's, so run it on an otherwise idle machine.
"""

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benches"))
from ingest_vs_python import recordings  # noqa: E402  (the same synth episodes)

TICK = os.sysconf("SC_CLK_TCK")


def cpu_times():
    """(user + nice + system, steal) of the whole machine so far, in seconds."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    return (v[0] + v[1] + v[2]) / TICK, (v[7] if len(v) > 7 else 0) / TICK


def measure(cmds):
    """Run `cmds` at once; wall time, busy CPU time and steal of the machine over them."""
    outs = [c[c.index("--out") + 1] for c in cmds]
    for o in outs:
        shutil.rmtree(o, ignore_errors=True)
    (b0, s0), t0 = cpu_times(), time.perf_counter()
    procs = [subprocess.Popen(c, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for c in cmds]
    for p in procs:
        _, err = p.communicate()
        if p.returncode != 0:
            sys.exit(f"{p.args} failed: {err.decode()}")
    wall = time.perf_counter() - t0
    b1, s1 = cpu_times()
    for o in outs:
        shutil.rmtree(o, ignore_errors=True)
    return wall, b1 - b0, s1 - s0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=ROOT / "bench-work")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("bins", nargs="*", type=Path, default=[ROOT / "target" / "release" / "momo-data"])
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    rec = recordings(args.work, args.episodes)

    def ingest(b, jobs, out):
        return [str(b), "ingest", str(rec), "--image-size", "128x128", "--jobs", str(jobs),
                "--out", str(args.work / out)]

    print("| round | run | wall s | efficiency | steal s | speed-up |")
    print("|---|---|---:|---:|---:|---:|")
    for r in range(1, args.rounds + 1):
        eff1 = {}
        for b in args.bins:
            for jobs in (1, 2):
                wall, busy, steal = measure([ingest(b, jobs, "out_scaling")])
                eff = busy / (jobs * wall)
                up = ""
                if jobs == 1:
                    eff1[b] = eff
                else:
                    up = f"{2 * eff / eff1[b]:.2f}x"
                print(f"| {r} | {b} --jobs {jobs} | {wall:.1f} | {eff:.3f} | {steal:.2f} | {up} |",
                      flush=True)
        b = args.bins[0]
        wall, busy, steal = measure([ingest(b, 1, "out_pair_a"), ingest(b, 1, "out_pair_b")])
        eff = busy / (2 * wall)
        print(f"| {r} | two {b} --jobs 1 at once | {wall:.1f} | {eff:.3f} | {steal:.2f} | "
              f"{2 * eff / eff1[b]:.2f}x |", flush=True)


if __name__ == "__main__":
    main()
