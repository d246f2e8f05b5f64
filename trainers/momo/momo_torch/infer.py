"""The inference API of a finished MoMo run (README, "The MoMo model"):

    import momo_torch
    m = momo_torch.load("RUN")
    out = m.encode(actions)                  # N × T × J float32 → codes_sp, codes_te, zq_sp, zq_te
    a = m.decode(out["codes_sp"], donor["codes_te"])   # → N × T × J
    chunk = m.act(observation, "pick", 0.9)  # observation keyed as robomimic.hdf5's obs/ group
    chunks = m.act_many([o1, o2], ["pick", "push"], [0.1, 0.9])   # one forward for a batch
"""
from __future__ import annotations

import json
import os

import numpy as np
import torch

from .config import MomoConfig
from .model import Stage1, Policy
from . import data as D


@torch.no_grad()
def act_batch(pol, stage1, images, qpos, task, s, device, qvel=None, elapsed=None, qrange=None):
    """Stage 2 inference on a batch: argmax codes → summed code embeddings per stack → fuse →
    decode → + offset (§III-E). Returns (raw actions B × T × J, codes_sp, codes_te)."""
    cfg = pol.cfg
    logits, off, base = pol(None if images is None else images.to(device), qpos.to(device), task.to(device),
                            s.to(device), stage1, None, None if qvel is None else qvel.to(device),
                            elapsed=None if elapsed is None else elapsed.to(device),
                            qrange=None if qrange is None else qrange.to(device))
    csp, cte = Policy.argmax_codes(logits, len(cfg.sp_levels))
    a = stage1.denorm_a(base + off)
    return a.cpu(), csp.cpu(), cte.cpu()


@torch.no_grad()
def encode_all(model, actions, dct, device, batch=256):
    """Codes and quantized latents of N chunks (raw actions, DCT), in batches."""
    out = dict(codes_sp=[], codes_te=[], zq_sp=[], zq_te=[], z_sp=[])
    K = model.cfg.K
    for i in range(0, len(actions), batch):
        a = torch.as_tensor(actions[i:i + batch]).to(device)
        d = torch.as_tensor(dct[i:i + batch]).to(device)
        q = model.quantize(a, d)
        n = a.shape[0]
        out["codes_sp"].append(q["sp"]["codes"].view(n, K, -1).cpu())
        out["codes_te"].append(q["te"]["codes"].view(n, K, -1).cpu())
        out["zq_sp"].append(q["zq_sp"].float().cpu())
        out["zq_te"].append(q["zq_te"].float().cpu())
        out["z_sp"].append(q["z_sp"].float().cpu())
    return {k: torch.cat(v) if v else torch.zeros(0) for k, v in out.items()}


@torch.no_grad()
def decode_all(model, codes_sp, codes_te, device, batch=256):
    outs = [model.decode_codes(codes_sp[i:i + batch].to(device), codes_te[i:i + batch].to(device)).cpu()
            for i in range(0, len(codes_sp), batch)]
    return torch.cat(outs) if outs else torch.zeros(0)


class Momo:
    """A loaded run: the frozen Stage 1 tokenizer and (when trained) the Stage 2 policy."""

    def __init__(self, cfg, stage1, policy, chunk_params, joint_names, device):
        self.cfg, self.stage1, self.policy = cfg, stage1, policy
        self.chunk_params, self.joint_names, self.device = chunk_params, joint_names, device

    def _check(self, actions):
        a = np.asarray(actions, dtype=np.float32)
        if a.ndim != 3 or a.shape[1:] != (self.cfg.T, self.cfg.J):
            raise ValueError(f"actions of shape {a.shape}: expected N × {self.cfg.T} × {self.cfg.J}")
        return a

    @torch.no_grad()
    def encode(self, actions):
        """N × T × J raw chunks (as features.hdf5 stores them) → dict of codes_sp (N × K × L_sp),
        codes_te (N × K × L_te), zq_sp and zq_te (N × K × D). The DCT of joint deltas is
        computed as `features` does, with its recorded coefficients and norm."""
        a = self._check(actions)
        e = encode_all(self.stage1, a, D.dct_of(a, self.cfg.C, self.cfg.dct_norm), self.device)
        return {k: e[k].numpy() for k in ("codes_sp", "codes_te", "zq_sp", "zq_te")}

    @torch.no_grad()
    def decode(self, codes_sp, codes_te):
        """Codes (any mix, e.g. a base's spatial and a donor's temporal codes) → N × T × J."""
        cs, ct = torch.as_tensor(np.asarray(codes_sp), dtype=torch.long), torch.as_tensor(np.asarray(codes_te), dtype=torch.long)
        if cs.shape[0] != ct.shape[0] or cs.shape[1:] != (self.cfg.K, len(self.cfg.sp_levels)) \
                or ct.shape[1:] != (self.cfg.K, len(self.cfg.te_levels)):
            raise ValueError(f"codes of shapes {tuple(cs.shape)} and {tuple(ct.shape)}: expected "
                             f"N × {self.cfg.K} × {len(self.cfg.sp_levels)} and N × {self.cfg.K} × {len(self.cfg.te_levels)}")
        return decode_all(self.stage1, cs, ct, self.device).numpy()

    @torch.no_grad()
    def latents(self, codes_sp, codes_te):
        """The quantized latents z_sp^q, z_te^q (K × D each, or N × K × D) of codes: the sum of
        each stack's code embeddings at every position."""
        cs, ct = np.asarray(codes_sp), np.asarray(codes_te)
        one = cs.ndim == 2
        cs, ct = (cs[None], ct[None]) if one else (cs, ct)
        zs, zt = self.stage1.latents_of(torch.as_tensor(cs, dtype=torch.long, device=self.device),
                                        torch.as_tensor(ct, dtype=torch.long, device=self.device))
        zs, zt = zs.cpu().numpy(), zt.cpu().numpy()
        return (zs[0], zt[0]) if one else (zs, zt)

    def task_index(self, task):
        if isinstance(task, (int, np.integer)):
            return int(task)
        if task not in self.cfg.tasks:
            raise ValueError(f"task {task!r}: the model knows {self.cfg.tasks}")
        return self.cfg.tasks.index(task)

    @torch.no_grad()
    def act(self, observation, task, s, return_codes=False):
        """One observation (arrays keyed as robomimic.hdf5's obs/: "qpos", "<camera>_image"
        H × W × 3 uint8, and with `velocity` "qvel" — as the rollout measures it,
        (qpos[t] − qpos[t−1]) · fps, `data.velocity_of`; a recording's obs/qvel may be
        another estimate; with `elapsed` "frame", the frame index since the episode began; with
        `qpos_range` "qpos_min" and "qpos_max" over the episode so far), a task (name or index)
        and s → the action chunk T × J (float32);
        with return_codes, also the predicted codes (K × L_sp, K × L_te)."""
        out = self.act_many([observation], [task], [s], return_codes=return_codes)
        return tuple(x[0] for x in out) if return_codes else out[0]

    @torch.no_grad()
    def act_many(self, observations, tasks, ss, return_codes=False):
        """B observations with their tasks and s in one forward → B × T × J chunks (float32);
        with return_codes, also the codes (B × K × L_sp, B × K × L_te)."""
        if self.policy is None:
            raise ValueError("this run has no Stage 2 policy (trained with s2_steps = 0)")
        q = torch.as_tensor(np.stack([np.asarray(o["qpos"], dtype=np.float32) for o in observations]))
        imgs = None
        if self.cfg.cameras:
            want = tuple(self.cfg.image_hw) + (3,)
            per = []
            for o in observations:
                try:
                    frames = [np.asarray(o[f"{c}_image"], dtype=np.uint8) for c in self.cfg.cameras]
                except KeyError as e:
                    raise ValueError(f"observation has no {e.args[0]!r} (the model's cameras: {self.cfg.cameras})") from None
                for c, f in zip(self.cfg.cameras, frames):
                    if f.shape != want:
                        raise ValueError(f"{c}_image of shape {f.shape}: the model was trained on {want}")
                per.append(np.stack(frames))
            imgs = torch.from_numpy(np.stack(per)).permute(0, 1, 4, 2, 3)
        qv = None
        if self.cfg.velocity:
            if any("qvel" not in o for o in observations):
                raise ValueError("observation has no 'qvel': the model reads the joint velocities (velocity = true)")
            qv = torch.as_tensor(np.stack([np.asarray(o["qvel"], dtype=np.float32) for o in observations]))
        el = None
        if self.cfg.elapsed:
            if any("frame" not in o for o in observations):
                raise ValueError("observation has no 'frame': the model reads the time since the episode "
                                 "began (elapsed = true), frame / fps")
            el = torch.tensor([float(o["frame"]) / self.cfg.fps for o in observations])
        qr = None
        if self.cfg.qpos_range:
            if any("qpos_min" not in o or "qpos_max" not in o for o in observations):
                raise ValueError("observation has no 'qpos_min' / 'qpos_max': the model reads each joint's "
                                 "range of qpos since the episode began (qpos_range = true)")
            qr = torch.as_tensor(np.stack([np.stack([np.asarray(o["qpos_min"], dtype=np.float32),
                                                     np.asarray(o["qpos_max"], dtype=np.float32)])
                                           for o in observations]))
        a, cs, ct = act_batch(self.policy, self.stage1, imgs, q,
                              torch.tensor([self.task_index(t) for t in tasks]),
                              torch.tensor([float(s) for s in ss]), self.device, qv, el, qr)
        chunks = a.numpy().astype(np.float32)
        return (chunks, cs.numpy(), ct.numpy()) if return_codes else chunks


# What a config saved before a field existed meant by leaving it out: the architecture it was
# trained with (a new default describes new runs, not the weights of old ones).
OLD_RUNS = dict(image_pos=False, keypoints=0, velocity=False, proprio_dropout=0.0, image_aux=0.0,
                elapsed=False, qpos_range=False, decoder_lowpass=0)


def load(run, device="cpu"):
    """Load a finished run directory (its checkpoint/), or a MoMo policy that `lerobot-train
    --policy.type=momo` saved (its `pretrained_model/`, or the output directory whose
    `checkpoints/last/pretrained_model` it is)."""
    from safetensors.torch import load_file
    d = os.path.join(run, "checkpoint")
    cfg_path = os.path.join(d, "config.json")
    # a LeRobot pretrained_model/: the directory itself, a momo-data run's checkpoint/ (`train
    # --trainer lerobot-momo` copies it there), or lerobot-train's output directory
    for lr in (run, d, os.path.join(run, "checkpoints", "last", "pretrained_model")):
        if os.path.isfile(os.path.join(lr, "config.json")) and os.path.isfile(os.path.join(lr, "model.safetensors")):
            return _load_lerobot(lr, device)
    if not os.path.isfile(cfg_path):
        raise FileNotFoundError(f"{cfg_path}: not a finished MoMo run (no checkpoint/config.json, "
                                f"nor a lerobot-train pretrained_model/ with config.json and model.safetensors)")
    with open(cfg_path) as f:
        meta = json.load(f)
    cfg = MomoConfig.from_dict({**OLD_RUNS, **meta["config"]})
    dev = torch.device(device)
    stage1 = Stage1(cfg).to(dev)
    stage1.load_state_dict(load_file(os.path.join(d, "stage1.safetensors"), device=str(dev)))
    stage1.eval()
    pol = None
    if meta.get("stage2"):
        pol = Policy(cfg).to(dev)
        pol.load_state_dict(load_file(os.path.join(d, "stage2.safetensors"), device=str(dev)))
        pol.eval()
    return Momo(cfg, stage1, pol, meta["chunk_params"], meta["joint_names"], dev)


def _load_lerobot(path, device):
    """A `pretrained_model/` of the LeRobot plugin (lerobot_policy_momo): its config.json holds
    every MomoConfig field, its model.safetensors the `stage1.` and `stage2.` weights and the
    optimizer-step count, which says whether Stage 2 trained."""
    from dataclasses import fields
    from safetensors.torch import load_file
    cfg_path = os.path.join(path, "config.json")
    with open(cfg_path) as f:
        meta = json.load(f)
    if meta.get("type") != "momo":
        raise ValueError(f"{cfg_path}: a LeRobot policy of type {meta.get('type')!r}, not momo")
    cfg = MomoConfig.from_dict({**OLD_RUNS, **{f.name: meta[f.name] for f in fields(MomoConfig) if f.name in meta}})
    dev = torch.device(device)
    state = load_file(os.path.join(path, "model.safetensors"), device=str(dev))
    part = {p: {k[len(p) + 1:]: v for k, v in state.items() if k.startswith(p + ".")} for p in ("stage1", "stage2")}
    stage1 = Stage1(cfg).to(dev)
    stage1.load_state_dict(part["stage1"])
    stage1.eval()
    pol = None
    if int(state["step"]) > cfg.steps:
        pol = Policy(cfg).to(dev)
        pol.load_state_dict(part["stage2"])
        pol.eval()
    chunk_params = dict(chunk=cfg.T, stride=int(meta.get("stride", 5)), dct_coeffs=cfg.C, dct_norm=cfg.dct_norm,
                        fps=cfg.fps, pad=bool(meta.get("pad", True)))
    return Momo(cfg, stage1, pol, chunk_params, list(meta.get("joint_names", [])), dev)
