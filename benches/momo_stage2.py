"""Retrain Stage 2 of a finished MoMo run with overrides, keeping its Stage 1: the step-by-step
measurements of BENCHMARKS.md (issue 35) change one Stage 2 setting at a time on one Stage 1.

    python3 benches/momo_stage2.py RUN NEW_RUN KEY=VALUE...   # e.g. s2_steps=5000 w_offset=10

NEW_RUN is a copy of RUN with the new stage2.safetensors and config; roll it out with
`momo-data rollout --policy momo --model NEW_RUN`. Needs torch (the MoMo venv); T=threads.
"""
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "trainers" / "momo"))
from momo_torch import data as D  # noqa: E402
from momo_torch import train as TR  # noqa: E402
from momo_torch.config import MomoConfig  # noqa: E402
from momo_torch.infer import OLD_RUNS  # noqa: E402
from momo_torch.model import Stage1  # noqa: E402


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    src, dst = sys.argv[1], sys.argv[2]
    over = dict(kv.split("=", 1) for kv in sys.argv[3:])
    man = json.load(open(f"{src}/manifest.json"))
    meta = json.load(open(f"{src}/checkpoint/config.json"))
    # a field the run's config lacks means what it meant when the run was saved (infer.OLD_RUNS),
    # not today's default: only the overrides change the architecture
    cfg = MomoConfig.from_dict({**OLD_RUNS, **meta["config"]})
    for k, v in over.items():
        if not hasattr(cfg, k):
            sys.exit(f"{k}: not a MomoConfig field")
        t = type(getattr(cfg, k))
        setattr(cfg, k, t(v) if t is not bool else v in ("1", "true"))
    print("stage 2 config:", {k: getattr(cfg, k) for k in sorted(set(over) | set(OLD_RUNS))}, flush=True)
    torch.manual_seed(0)
    torch.set_num_threads(int(os.environ.get("T", "2")))
    s1 = Stage1(cfg)
    s1.load_state_dict(load_file(f"{src}/checkpoint/stage1.safetensors"))
    s1.eval()
    chunks = D.read_chunks(man["features"])
    t0 = time.time()

    def progress(step, m):
        if step % 250 == 0:
            print(step, {k: round(v, 3) for k, v in m.items()}, round(time.time() - t0), flush=True)

    pol, _ = TR.train_stage2(cfg, s1, chunks, man["dataset"], np.random.default_rng([0, 0]),
                             torch.device("cpu"), progress, 50, 0)
    if os.path.exists(dst):
        shutil.rmtree(dst)
    shutil.copytree(src, dst)
    save_file({k: v.contiguous() for k, v in pol.state_dict().items()}, f"{dst}/checkpoint/stage2.safetensors")
    meta["config"] = cfg.to_dict()
    json.dump(meta, open(f"{dst}/checkpoint/config.json", "w"), indent=2)
    print("done", round(time.time() - t0), "s")


if __name__ == "__main__":
    main()
