"""The MoMo trainer behind `momo-data train DATASET --trainer momo`: the trainer protocol's
entry point (README, "train") and the two training loops. Reads $MOMO_MANIFEST, trains Stage 1
then Stage 2, and has `protocol` write the artifacts into the run directory. With
params.nproc > 1 it re-launches itself under torchrun (DDP; gloo on CPU, NCCL on GPU); only
rank 0 prints events and writes files.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

from . import data as D
from .infer import act_batch, decode_all, encode_all
from .config import MomoConfig
from .model import Stage1, Policy
from . import protocol as P
from .protocol import RANK, WORLD, emit, log

# The trainer parameters that are not MomoConfig fields.
RUN_PARAMS = {"nproc": 1, "threads": 0, "device": "auto", "log_every": 50}


def config_from(params, chunks, robomimic):
    p = {k: v for k, v in params.items() if k not in RUN_PARAMS}
    cfg = MomoConfig.from_dict(p)
    cfg.T, cfg.J, cfg.C = chunks.actions.shape[1], chunks.actions.shape[2], chunks.dct.shape[1]
    cfg.dct_norm, cfg.fps, cfg.tasks = chunks.params["dct_norm"], chunks.params["fps"], chunks.tasks
    if robomimic:
        cfg.cameras, cfg.image_hw = D.cameras_of(robomimic)
    return cfg.check()


def lr_at(step, total, base, warmup=50):
    if step < warmup:
        return base * (step + 1) / warmup
    p = (step - warmup) / max(1, total - warmup)
    return base * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * p)))


def wrap(model, device):
    """DDP across the torchrun processes (gradients all-reduced). Some codebooks get no
    gradient by design (the spatial stack's, the last temporal level's: only the contrastive
    term reaches codebook entries), hence find_unused_parameters."""
    if WORLD > 1:
        return torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None, find_unused_parameters=True)
    return model


# ---------------------------------------------------------------------------------------------
# Stage 1


def train_stage1(cfg, chunks, pairs, rng, device, progress, log_every):
    train_rows = np.flatnonzero(~chunks.valid)
    train_set = set(train_rows.tolist())
    tp = np.array([p for p in pairs.tolist() if p[0] in train_set and p[1] in train_set], dtype=np.int64).reshape(-1, 2)
    model = Stage1(cfg).to(device)
    model.set_stats(torch.from_numpy(chunks.actions[train_rows]).to(device),
                    torch.from_numpy(chunks.dct[train_rows]).to(device))
    net = wrap(model, device)
    cb = [p for n, p in model.named_parameters() if "codebooks" in n]
    rest = [p for n, p in model.named_parameters() if "codebooks" not in n]
    opt = torch.optim.AdamW([dict(params=rest, weight_decay=cfg.weight_decay),
                             dict(params=cb, weight_decay=0.0)], lr=cfg.lr)
    A = torch.from_numpy(chunks.actions)
    Dc = torch.from_numpy(chunks.dct)
    modes = torch.from_numpy(chunks.mode)
    amp = device.type == "cuda"
    for step in range(cfg.steps):
        rows = D.sample(rng, len(train_rows), cfg.batch)
        rows = train_rows[rows]
        P = min(cfg.pair_batch, len(tp))
        pr = tp[D.sample(rng, len(tp), P)] if P else np.zeros((0, 2), dtype=np.int64)
        batch = np.concatenate([rows, pr[:, 0], pr[:, 1]])
        B = len(rows)
        pairs_idx = torch.stack([torch.arange(B, B + P), torch.arange(B + P, B + 2 * P)], 1) if P else None
        for g in opt.param_groups:
            g["lr"] = lr_at(step, cfg.steps, cfg.lr)
        model.train()
        with torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=amp):
            loss, terms = net(A[batch].to(device), Dc[batch].to(device), modes[batch].to(device),
                              None if pairs_idx is None else pairs_idx.to(device), step / max(1, cfg.steps - 1))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        model.update()              # the deferred EMA step, after the optimizer's
        if (step + 1) % log_every == 0 or step + 1 == cfg.steps:
            progress(step + 1, {"stage1/loss": float(loss.detach()), **{f"stage1/{k}": float(v.detach()) for k, v in terms.items()}})
    model.eval()
    return model


def linear_probe(x_train, y_train, x_test, y_test, classes, l2=1e-3, iters=200):
    """Held-out accuracy of a multinomial logistic regression (standardised features, LBFGS)."""
    if len(x_test) == 0 or len(set(y_train.tolist())) < 2:
        return None
    torch.manual_seed(0)
    mu, sd = x_train.mean(0), x_train.std(0).clamp_min(1e-6)
    xtr, xte = ((x_train - mu) / sd).double(), ((x_test - mu) / sd).double()
    W = torch.zeros(xtr.shape[1], classes, dtype=torch.float64, requires_grad=True)
    b = torch.zeros(classes, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([W, b], max_iter=iters, line_search_fn="strong_wolfe")
    ytr = torch.as_tensor(y_train)

    def closure():
        opt.zero_grad()
        loss = F.cross_entropy(xtr @ W + b, ytr) + l2 * (W ** 2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    with torch.no_grad():
        return float(((xte @ W + b).argmax(1) == torch.as_tensor(y_test)).double().mean())


def stage1_metrics(model, chunks, pairs, enc, device):
    fps = chunks.params["fps"]
    v = torch.from_numpy(chunks.valid)
    recon = decode_all(model, enc["codes_sp"], enc["codes_te"], device).numpy()
    err = np.abs(recon - chunks.actions).mean(axis=(1, 2))
    m = dict(
        spatial=dict(levels=model.rvq_sp.usage(enc["codes_sp"].flatten(0, 1))),
        temporal=dict(levels=model.rvq_te.usage(enc["codes_te"].flatten(0, 1))),
        recon_l1=dict(train=float(err[~chunks.valid].mean()), valid=float(err[chunks.valid].mean()) if v.any() else None),
        # how fast the decoded chunks move against the chunks themselves (1 = as fast)
        recon_speed_ratio=float(D.speed_mean(recon, fps).mean() / max(D.speed_mean(chunks.actions, fps).mean(), 1e-9)),
        chunks=dict(train=int((~v).sum()), valid=int(v.sum())),
    )
    n_tasks = len(chunks.tasks)
    probes = {}
    for stream in ("zq_sp", "zq_te"):
        x = enc[stream].flatten(1)
        probes[stream] = dict(
            task=linear_probe(x[~v], chunks.task[~chunks.valid], x[v], chunks.task[chunks.valid], n_tasks),
            mode=linear_probe(x[~v], chunks.mode[~chunks.valid], x[v], chunks.mode[chunks.valid], 2))
    m["probe"] = probes
    m["probe"]["mode_from_te_better"] = _better(probes["zq_te"]["mode"], probes["zq_sp"]["mode"])
    m["probe"]["task_from_sp_better"] = _better(probes["zq_sp"]["task"], probes["zq_te"]["task"])
    # the swap effect: decode(base spatial, donor temporal codes) is nearer the donor's speed
    if len(pairs):
        b, d = torch.as_tensor(pairs[:, 0]), torch.as_tensor(pairs[:, 1])
        sw = decode_all(model, enc["codes_sp"][b], enc["codes_te"][d], device).numpy()
        vs, vb, vd = D.speed_mean(sw, fps), D.speed_mean(recon[pairs[:, 0]], fps), D.speed_mean(recon[pairs[:, 1]], fps)
        nearer = np.abs(vs - vd) < np.abs(vs - vb)
        held = chunks.valid[pairs[:, 0]]
        m["swap_effect"] = dict(pairs=int(len(pairs)), donor_nearer=float(nearer.mean()),
                                held_out_pairs=int(held.sum()),
                                held_out_donor_nearer=float(nearer[held].mean()) if held.any() else None)
    else:
        m["swap_effect"] = None
    return m


def _better(a, b):
    return None if a is None or b is None else bool(a > b)


# ---------------------------------------------------------------------------------------------
# Stage 2


def train_stage2(cfg, stage1, chunks, dataset, rng, device, progress, log_every, offset_step):
    torch.manual_seed(int(rng.integers(2 ** 31)))
    pol = Policy(cfg).to(device)
    idle = D.idle_tail(chunks, cfg.idle_tail)
    train_rows = np.flatnonzero(~chunks.valid & ~idle)
    log(f"stage 2: {len(train_rows)} start frames ({int((idle & ~chunks.valid).sum())} in idle tails left out)")
    items = D.StartFrames(dataset["robomimic"], D.demo_keys(dataset["momo_json"]), chunks, train_rows, cfg.cameras, cfg.fps,
                          cfg.qpos_range)
    # proprioception statistics over the chunks' start frames (their first action frame
    # is the commanded pose at that frame; qpos is read per item)
    qs = torch.stack([items[i][1] for i in range(0, len(items), max(1, len(items) // 512))])
    pol.q_mean.copy_(qs.mean(0))
    pol.q_std.copy_(qs.std(0).clamp_min(cfg.a_std_floor))
    if cfg.velocity:
        # floored at 0.1 rad/s, about twice the measurement's own noise (0.0008 rad · √2 · fps)
        vs = torch.stack([items[i][2] for i in range(0, len(items), max(1, len(items) // 512))])
        pol.v_std.copy_(vs.std(0).clamp_min(0.1))
    net = wrap(pol, device)
    opt = torch.optim.AdamW(pol.parameters(), lr=cfg.s2_lr, weight_decay=cfg.weight_decay)
    g = torch.Generator().manual_seed(int(rng.integers(2 ** 31)) + RANK)
    sampler = torch.utils.data.RandomSampler(items, replacement=True, num_samples=cfg.s2_steps * cfg.s2_batch, generator=g)
    loader = torch.utils.data.DataLoader(items, batch_size=cfg.s2_batch, sampler=sampler, num_workers=0)
    A, Dc = torch.from_numpy(chunks.actions), torch.from_numpy(chunks.dct)
    amp = device.type == "cuda"
    for step, (imgs, qpos, qvel, task, s, rows, qrange) in enumerate(loader):
        a, d = A[rows].to(device), Dc[rows].to(device)
        with torch.no_grad():
            q = stage1.quantize(a, d)
            B = a.shape[0]
            csp, cte = q["sp"]["codes"].view(B, cfg.K, -1), q["te"]["codes"].view(B, cfg.K, -1)
        for grp in opt.param_groups:
            grp["lr"] = lr_at(step, cfg.s2_steps, cfg.s2_lr)
        pol.train()
        with torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=amp):
            # o* of eq. (5): what the offset must add to the decoded codes to give the chunk.
            # Against the predicted codes (VQ-BeT's offset), it corrects what the heads get
            # wrong as well as the quantisation error; at 30-50 % code accuracy a correction of
            # the true codes' decode left the decoded chunk nearly still.
            out = net(imgs.to(device) if cfg.cameras else None, qpos.to(device), task.to(device),
                      s.to(device), stage1, None if cfg.offset_target == "predicted" else (csp, cte),
                      qvel.to(device), aux=bool(cfg.image_aux),
                      elapsed=torch.from_numpy(chunks.start[rows.numpy()] / cfg.fps).to(device),
                      qrange=qrange.to(device))
            logits, off, base = out[:3]
            na = stage1.norm_a(a)
            loss, terms = pol.loss(logits, off, csp, cte, na - base, out[3] if len(out) > 3 else None, na)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(pol.parameters(), 1.0)
        opt.step()
        if (step + 1) % log_every == 0 or step + 1 == cfg.s2_steps:
            progress(offset_step + step + 1, {"stage2/loss": float(loss.detach()),
                                              **{f"stage2/{k}": float(v.detach()) for k, v in terms.items()}})
    pol.eval()
    return pol, items


@torch.no_grad()
def conditioning(pol, stage1, chunks, dataset, cfg, device, limit=400):
    """`act` at s = 0.1 vs s = 0.9 on held-out start frames of tasks demonstrated in both
    modes: the fraction where s = 0.1 gives the faster chunk."""
    both = {t for t in range(len(chunks.tasks)) if len(set(chunks.mode[chunks.task == t].tolist())) == 2}
    rows = np.array([r for r in np.flatnonzero(chunks.valid) if chunks.task[r] in both][:limit], dtype=np.int64)
    if len(rows) == 0:
        return None
    items = D.StartFrames(dataset["robomimic"], D.demo_keys(dataset["momo_json"]), chunks, rows, cfg.cameras, cfg.fps,
                          cfg.qpos_range)
    loader = torch.utils.data.DataLoader(items, batch_size=64, shuffle=False)
    faster = []
    for imgs, qpos, qvel, task, s, r, qrange in loader:
        v = []
        for sv in (0.1, 0.9):
            a = act_batch(pol, stage1, imgs if cfg.cameras else None, qpos, task, torch.full_like(s, sv), device,
                          qvel, torch.from_numpy(chunks.start[r.numpy()] / cfg.fps), qrange)[0]
            v.append(D.speed_mean(a.numpy(), cfg.fps))
        faster += (v[0] > v[1]).tolist()
    return dict(observations=len(faster), faster_at_low_s=float(np.mean(faster)))


# ---------------------------------------------------------------------------------------------


def relaunch_under_torchrun(nproc):
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={nproc}",
           "-m", "momo_torch.train"]
    env = dict(os.environ, MOMO_TORCHRUN="1")
    sys.exit(subprocess.call(cmd, env=env))


def setup(params, seed):
    threads = int(params.get("threads", 0)) or max(1, (os.cpu_count() or 1) // max(1, WORLD))
    torch.set_num_threads(threads)
    want = params.get("device", "auto")
    cuda = torch.cuda.is_available() and want in ("auto", "cuda")
    if WORLD > 1:
        torch.distributed.init_process_group("nccl" if cuda else "gloo")
    device = torch.device(f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}" if cuda else "cpu")
    torch.manual_seed(seed)
    np.random.seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=True)
    return device


def main():
    m = P.read_manifest()
    params = dict(m["params"])
    nproc = int(params.get("nproc", 1))
    if nproc > 1 and not os.environ.get("MOMO_TORCHRUN"):
        relaunch_under_torchrun(nproc)
    P.check_inputs(m)
    seed = int(m["seed"])
    device = setup(params, seed)
    run = m["output_dir"]
    t0 = time.time()
    chunks = D.read_chunks(m["features"])
    pairs = D.read_pairs(m["features"].get("swap_pairs"), chunks)
    cfg = config_from(params, chunks, m["dataset"]["robomimic"])
    log(f"{len(chunks)} chunks of {cfg.T} × {cfg.J} ({int(chunks.valid.sum())} held out), {len(pairs)} swap pairs, "
        f"cameras {cfg.cameras or 'none'}, device {device}, {WORLD} process(es)")
    if len(pairs) == 0:
        log("no swap pairs (run `momo-data pair-swaps`): the swap terms are zero")
    total = cfg.steps + cfg.s2_steps
    log_every = int(params.get("log_every", 50))

    def progress(step, metrics):
        emit(type="progress", step=step, total=total, metrics=metrics)

    rng = np.random.default_rng([seed, RANK])
    stage1 = train_stage1(cfg, chunks, pairs, rng, device, progress, log_every)
    t1 = time.time()
    enc = encode_all(stage1, chunks.actions, chunks.dct, device)
    metrics = dict(stage1=stage1_metrics(stage1, chunks, pairs, enc, device))
    metrics["stage1"]["seconds"] = t1 - t0
    pol = None
    if cfg.s2_steps > 0:
        pol, _ = train_stage2(cfg, stage1, chunks, m["dataset"], rng, device, progress, log_every, cfg.steps)
        metrics["stage2"] = dict(seconds=time.time() - t1,
                                 conditioning=conditioning(pol, stage1, chunks, m["dataset"], cfg, device))
    if WORLD > 1:
        from .model import codebook_checksum
        mine = torch.tensor([codebook_checksum(stage1)], dtype=torch.float64)
        every = [torch.zeros_like(mine) for _ in range(WORLD)]
        torch.distributed.all_gather(every, mine)
        metrics["ddp"] = dict(world_size=WORLD, codebook_checksums=[float(x) for x in every],
                              codebooks_equal=len({float(x) for x in every}) == 1)
    if RANK == 0:
        P.write_artifacts(run, m.get("encode"), cfg, chunks, enc, stage1, pol, metrics, device)
        p = metrics["stage1"]["probe"]
        log(f"done in {time.time() - t0:.1f} s; probe mode from z_te {p['zq_te']['mode']}, z_sp {p['zq_sp']['mode']}; "
            f"task from z_sp {p['zq_sp']['task']}, z_te {p['zq_te']['task']}")
    if WORLD > 1:
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()


if __name__ == "__main__":
    main()
