"""Benchmark: `momo-data features` + `pair-swaps --strategy phase` against the vectorized
numpy/scipy reference (benches/features_reference.py) on the same dataset, in one run; the
pair-swaps scaling from 1/10 of the chunks to all of them; the cost of one DTW alignment.

    python benches/features_vs_numpy.py --work /tmp/fbench [--episodes-per-cell 1110]

1110 episodes per task–mode cell (11,100 episodes of 16–20 s) gives about 1 M chunks.
"""

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / "target" / "release" / "momo-data"
sys.path.insert(0, str(ROOT / "benches"))
from ingest_vs_python import measure  # noqa: E402

import pyarrow.parquet as pq  # noqa: E402


def dataset(work, per_cell):
    ds = work / f"ds{per_cell}"
    if not (ds / "momo.json").exists():
        rec = work / f"rec{per_cell}"
        if not rec.exists():
            subprocess.run([BIN, "synth", "--out", rec, "--episodes", str(per_cell), "--no-images", "--seed", "9"],
                           check=True, stdout=subprocess.DEVNULL)
        subprocess.run([BIN, "ingest", rec, "--out", ds, "--formats", "robomimic"], check=True, stdout=subprocess.DEVNULL)
    return ds


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", type=Path, default=ROOT / "bench-work")
    ap.add_argument("--episodes-per-cell", type=int, default=1110)
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    big = dataset(args.work, args.episodes_per_cell)
    small = dataset(args.work, max(1, args.episodes_per_cell // 10))
    rows = []
    # Both sides write into an empty place: the reference's output directory is removed
    # before it runs, and so is the previous run's features/ here (`--force` would otherwise
    # time the deletion of 4 GB of old output, which the reference is spared).
    shutil.rmtree(big / "features", ignore_errors=True)
    ft, fm = measure([BIN, "features", big, "--force"])
    pt, pm = measure([BIN, "pair-swaps", big, "--strategy", "phase", "--force"])
    info = json.loads(subprocess.run([BIN, "inspect", big, "--json"], capture_output=True, check=True).stdout)
    n_chunks = pq.ParquetFile(big / "features" / "chunks.parquet").metadata.num_rows
    ref_out = args.work / "numpy_out"
    shutil.rmtree(ref_out, ignore_errors=True)
    rt, rm = measure([sys.executable, ROOT / "benches" / "features_reference.py", big, ref_out])
    rows.append((f"momo-data features ({n_chunks} chunks)", ft, fm))
    rows.append(("momo-data pair-swaps --strategy phase", pt, pm))
    rows.append(("numpy/scipy reference (features + phase pairs)", rt, rm))
    measure([BIN, "features", small, "--force"])
    st, _ = measure([BIN, "pair-swaps", small, "--strategy", "phase", "--force"])
    n_small = pq.ParquetFile(small / "features" / "chunks.parquet").metadata.num_rows
    rows.append((f"momo-data pair-swaps --strategy phase ({n_small} chunks)", st, 0))
    dt, _ = measure([BIN, "pair-swaps", small, "--strategy", "dtw", "--force"])
    s = json.loads(subprocess.run([BIN, "pair-swaps", small, "--strategy", "dtw", "--force", "--json"],
                                  capture_output=True, check=True).stdout)
    rows.append((f"momo-data pair-swaps --strategy dtw ({n_small} chunks, {s['dtw_alignments']} alignments)", dt, 0))
    print("| run | wall s | peak RSS MiB |")
    print("|---|---:|---:|")
    for name, t, m in rows:
        print(f"| {name} | {t:.2f} | {m:.0f} |")
    print(f"\nspeed-up vs numpy/scipy: {rt / (ft + pt):.2f}x")
    print(f"pair-swaps scaling: {n_chunks / n_small:.1f}x the chunks took {pt / st:.2f}x the time")
    print(f"DTW: {(dt - st) / s['dtw_alignments'] * 1000:.2f} ms per episode pair (over the phase run), "
          f"{s['dtw_alignments']} alignments of ~{info['length']['mean']:.0f}-frame episodes")


if __name__ == "__main__":
    main()
