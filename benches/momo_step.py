#!/usr/bin/env python3
"""Step time and peak RSS of the MoMo model at the `paper` preset on this machine's cores:
one Stage 1 optimizer step (batch 32 chunks + 16 swap pairs, T = 100, J = 7, K = 20, D = 256,
codebooks [64, 512, 512, 512] and 4 × 256, the deferred EMA update included) and one Stage 2
step (ResNet-34 on two cameras, d_model 256, 4 layers, frozen Stage 1 for the targets) at a
given image size and batch. Random inputs: only the arithmetic is measured.

  python benches/momo_step.py [--image 240x320] [--s2-batch 8] [--steps 5]     # a Python with torch
"""
import argparse
import json
import resource
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "trainers" / "momo"))
from momo_torch.config import MomoConfig, PRESETS  # noqa: E402
from momo_torch.model import Stage1, Policy, delta_dct, dct_matrix  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--image", default="240x320")
    ap.add_argument("--s2-batch", type=int, default=8)
    ap.add_argument("--steps", type=int, default=5)
    a = ap.parse_args()
    h, w = map(int, a.image.split("x"))
    torch.manual_seed(0)
    cfg = MomoConfig(**PRESETS["paper"], tasks=["t0", "t1", "t2", "t3", "t4", "t5"],
                     cameras=["cam_high", "cam_left_wrist"], image_hw=[h, w]).check()
    m = Stage1(cfg)
    B, P = cfg.batch, cfg.pair_batch
    n = B + 2 * P
    acts = torch.cumsum(torch.randn(n, cfg.T, cfg.J) * 0.02, 1)
    dct = delta_dct(acts.double(), dct_matrix(cfg.T, cfg.C, dtype=torch.float64)).float()
    modes = torch.randint(0, 2, (n,))
    pairs = torch.stack([torch.arange(B, B + P), torch.arange(B + P, n)], 1)
    m.set_stats(acts, dct)
    opt = torch.optim.AdamW(m.parameters(), lr=1e-4)

    def s1_step():
        loss, _ = m(acts, dct, modes, pairs, 0.5)
        opt.zero_grad()
        loss.backward()
        opt.step()
        m.update()

    s1_step()                                   # k-means init + warm-up
    t0 = time.perf_counter()
    for _ in range(a.steps):
        s1_step()
    s1 = (time.perf_counter() - t0) / a.steps
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    m.eval()
    pol = Policy(cfg)
    popt = torch.optim.AdamW(pol.parameters(), lr=1e-4)
    b = a.s2_batch
    imgs = torch.randint(0, 255, (b, 2, 3, h, w), dtype=torch.uint8)
    q, task, s = torch.randn(b, cfg.J), torch.randint(0, 6, (b,)), torch.rand(b)

    def s2_step():
        with torch.no_grad():
            out = m.quantize(acts[:b], dct[:b])
            csp = out["sp"]["codes"].view(b, cfg.K, -1)
            cte = out["te"]["codes"].view(b, cfg.K, -1)
            target = m.norm_a(acts[:b]) - m.decode_latents(out["zq_sp"], out["zq_te"])
        logits, off = pol(imgs, q, task, s)
        loss, _ = pol.loss(logits, off, csp, cte, target)
        popt.zero_grad()
        loss.backward()
        popt.step()

    s2_step()
    t0 = time.perf_counter()
    for _ in range(a.steps):
        s2_step()
    s2 = (time.perf_counter() - t0) / a.steps
    rss2 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(dict(threads=torch.get_num_threads(), stage1_step_s=round(s1, 3), stage1_chunks=n,
                          peak_rss_mb_after_stage1=round(rss1), stage2_step_s=round(s2, 3), stage2_batch=b,
                          image=[h, w], peak_rss_mb=round(rss2),
                          stage1_params=sum(p.numel() for p in m.parameters()),
                          stage2_params=sum(p.numel() for p in pol.parameters()))))


if __name__ == "__main__":
    main()
