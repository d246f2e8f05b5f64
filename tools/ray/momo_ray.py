#!/usr/bin/env python3
"""Run a sharded momo-data ingest on a Ray cluster: plan -> one Ray task per shard -> merge
(-> sharded features -> merge -> sharded pair-swaps -> merge).

    python tools/ray/momo_ray.py RECORDINGS... --work WORK --out DATASET --shards N \
        [--address HOST:PORT] [--momo /shared/bin/momo-data] [--cpus-per-shard 1] \
        [--features] [--pair-swaps] -- [any `momo-data plan` / ingest option, e.g. --annotations a.csv]

Depends on `ray` only. The momo-data binary, the recordings, WORK and DATASET must be on a
filesystem every node sees (NFS, Lustre, a shared volume): tasks pass paths, never bytes, so
no camera frame goes through Ray's object store. Each shard task runs
`momo-data ingest --plan WORK/plan.json --shard K/N --out WORK/parts/part-K`; the part is built
in a hidden sibling and renamed into place with its `partial.json` written last, so a retried
or duplicated attempt is harmless and re-running this driver skips finished parts.

Failures: a worker that dies (SIGKILL, OOM, a lost node) is retried by Ray (`--max-retries`);
its momo-data child gets SIGTERM from the kernel (PR_SET_PDEATHSIG) and removes its staging
directory. Exit 1 (bad data) and 2 (bad usage) are not retried; every failing shard is listed
at the end and the driver exits 1 without merging.

For an object store instead of a shared filesystem: run the same shard command with --out on
local disk, upload the part directory, and upload its partial.json last (it is the marker the
merge checks); download the parts into one PARTS directory before `momo-data merge`.
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import ray


class ShardCrashed(Exception):
    """momo-data died from a signal or was interrupted (exit 130): worth retrying."""


class ShardFailed(Exception):
    """momo-data exited 1 (data) or 2 (usage): retrying gives the same answer."""

    def __init__(self, shard, code, stderr):
        super().__init__(shard, code, stderr)  # plain args: Ray pickles it back to the driver
        self.shard, self.code, self.stderr = shard, code, stderr

    def __str__(self):
        return f"shard {self.shard}: exit {self.code}: {self.stderr.strip()}"


def run_momo(argv):
    """Run momo-data; returns (exit code, stdout, stderr)."""
    p = subprocess.run(argv, capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


@ray.remote
def ingest_shard(momo, plan, k, n, out, jobs):
    started = time.time()
    code, stdout, stderr = run_momo([momo, "ingest", "--plan", plan, "--shard", f"{k}/{n}",
                                     "--out", out, "--jobs", str(jobs), "--json"])
    if code == 0:
        summary = json.loads(stdout)
        summary["seconds"] = time.time() - started
        summary["node"] = os.uname().nodename
        return summary
    if code in (1, 2):
        raise ShardFailed(k, code, stderr)
    raise ShardCrashed(f"shard {k}: momo-data exited {code} (signal or interrupt): {stderr.strip()}")


@ray.remote
def run_stage(momo, argv):
    code, stdout, stderr = run_momo([momo, *argv, "--json"])
    if code != 0:
        raise RuntimeError(f"momo-data {' '.join(argv)}: exit {code}: {stderr.strip()}")
    return json.loads(stdout)


def cause(err):
    """The ShardFailed inside a RayTaskError, if that is what it is."""
    c = getattr(err, "cause", None)
    return c if isinstance(c, ShardFailed) else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("inputs", nargs="+", type=Path)
    ap.add_argument("--work", type=Path, required=True, help="plan.json and parts/ go here")
    ap.add_argument("--out", type=Path, required=True, help="the merged dataset")
    ap.add_argument("--shards", type=int, required=True)
    ap.add_argument("--address", default=os.environ.get("RAY_ADDRESS"),
                    help="Ray cluster address (default: RAY_ADDRESS, else a local Ray)")
    ap.add_argument("--momo", default=os.environ.get("MOMO_BIN", "momo-data"),
                    help="the momo-data binary, on a path every node sees")
    ap.add_argument("--cpus-per-shard", type=int, default=1)
    ap.add_argument("--max-retries", type=int, default=3, help="per shard, for worker death")
    ap.add_argument("--features", action="store_true",
                    help="then `features`, sharded the same way (default parameters)")
    ap.add_argument("--pair-swaps", action="store_true",
                    help="then `pair-swaps`, sharded by task (implies --features)")
    ap.add_argument("--force", action="store_true", help="replace an existing dataset")
    ap.add_argument("--adopt", action="store_true",
                    help="merge by moving the parts' files into the dataset (merge --adopt): time per "
                         "file, not per byte; the parts are consumed")
    args, extra = ap.parse_known_args(argv)
    extra = [a for a in extra if a != "--"]
    momo = str(Path(args.momo).resolve()) if os.sep in args.momo else args.momo
    work = args.work.resolve()
    plan = work / "plan.json"
    parts = work / "parts"
    work.mkdir(parents=True, exist_ok=True)

    # 1. plan (on the driver: it reads every recording's header, not its frames)
    if plan.exists():
        print(f"plan: reusing {plan}", file=sys.stderr)
    else:
        code, _, stderr = run_momo([momo, "plan", *map(str, args.inputs), *extra,
                                    "--shards", str(args.shards), "--out", str(plan)])
        if code != 0:
            sys.stderr.write(stderr)
            return code
    doc = json.loads(plan.read_text())
    n = len(doc["shards"])
    if n != args.shards:
        print(f"error: {plan} has {n} shards, not {args.shards} (remove it to plan again)", file=sys.stderr)
        return 2

    # 2. one ingest task per shard, sized from the plan (an adopting merge consumed the parts:
    # with its dataset in place there is nothing to ingest again)
    if args.adopt and args.out.exists() and not args.force and not args.features and not args.pair_swaps:
        print(f"merge --adopt: {args.out.resolve()} exists; skipping (pass --force to ingest and merge again)",
              file=sys.stderr)
        return 0
    ray.init(address=args.address, log_to_driver=False)
    tasks = {}
    for s in doc["shards"]:
        k = s["shard"]
        mem = s["memory_bytes"] * args.cpus_per_shard  # the plan's estimate is for one thread
        tasks[k] = ingest_shard.options(
            num_cpus=args.cpus_per_shard, memory=mem, max_retries=args.max_retries,
            retry_exceptions=[ShardCrashed], name=f"momo-ingest-{k}",
        ).remote(momo, str(plan), k, n, str(parts / f"part-{k}"), args.cpus_per_shard)
    if not wait_all("ingest", tasks):
        return 1

    # 3. merge on the cluster (skipped when the dataset is already there, unless --force)
    out = str(args.out.resolve())
    if args.out.exists() and not args.force:
        print(f"merge: {out} exists; skipping (pass --force to merge again)", file=sys.stderr)
        summary = {"out": out, "parts": n, "skipped": True}
    else:
        merge = (["merge", str(plan), str(parts), "--out", out] + (["--force"] if args.force else [])
                 + (["--adopt"] if args.adopt else []))
        summary = ray.get(run_stage.remote(momo, merge))
        print(f"merged {summary['parts']} parts: {summary['episodes']} episodes into {out}", file=sys.stderr)

    # 4. features and pair-swaps, sharded the same way (their shards are independent of the plan's)
    stages = (["features"] if args.features or args.pair_swaps else []) + (["pair-swaps"] if args.pair_swaps else [])
    for stage in stages:
        stage_parts = work / f"{stage}-parts"
        tasks = {k: stage_shard.options(num_cpus=args.cpus_per_shard, max_retries=args.max_retries,
                                        retry_exceptions=[ShardCrashed], name=f"momo-{stage}-{k}")
                 .remote(momo, stage, out, k, n, str(stage_parts / f"part-{k}"), args.cpus_per_shard)
                 for k in range(n)}
        if not wait_all(stage, tasks):
            return 1
        ray.get(run_stage.remote(momo, [stage, out, "--merge", str(stage_parts), "--force"]))
        print(f"{stage}: merged {n} parts into {out}", file=sys.stderr)
    print(json.dumps(summary))
    return 0


@ray.remote
def stage_shard(momo, stage, dataset, k, n, out, jobs):
    started = time.time()
    code, stdout, stderr = run_momo([momo, stage, dataset, "--shard", f"{k}/{n}", "--out", out,
                                     "--jobs", str(jobs), "--json"])
    if code == 0:
        summary = json.loads(stdout)
        summary.update(seconds=time.time() - started, node=os.uname().nodename,
                       episodes=summary["to"] - summary["from"])
        return summary
    if code in (1, 2):
        raise ShardFailed(k, code, stderr)
    raise ShardCrashed(f"{stage} shard {k}: momo-data exited {code}: {stderr.strip()}")


def wait_all(stage, tasks):
    """Wait for every shard task, printing each as it ends; False (after listing every failing
    shard) if any failed."""
    pending = {ref: k for k, ref in tasks.items()}
    n, done, failed = len(tasks), 0, {}
    unit = "episodes" if stage == "ingest" else "units"
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            k = pending.pop(ref)
            try:
                s = ray.get(ref)
                done += 1
                what = "already done" if s["already_done"] else f"{s['episodes']} {unit}, {s['seconds']:.1f} s on {s['node']}"
                print(f"{stage} [{done}/{n}] shard {k}: {what}", file=sys.stderr, flush=True)
            except Exception as e:  # noqa: BLE001 - every failure is reported below
                f = cause(e)
                failed[k] = f.stderr.strip() if f else str(e).strip().splitlines()[-1]
                print(f"{stage} [{done}/{n}] shard {k}: FAILED", file=sys.stderr, flush=True)
    if failed:
        print(f"error: {len(failed)} of {n} {stage} shards failed; not merging:", file=sys.stderr)
        for k in sorted(failed):
            print(f"  shard {k}: {failed[k]}", file=sys.stderr)
        return False
    return True


if __name__ == "__main__":
    sys.exit(main())
