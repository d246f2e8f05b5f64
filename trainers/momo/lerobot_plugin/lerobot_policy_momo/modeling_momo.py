"""`MomoPolicy`: momo_torch's Stage 1 tokenizer and Stage 2 policy behind LeRobot's policy
interface, so `lerobot-train --policy.type=momo --dataset.root=DATASET/lerobot` trains both
stages on a momo-data dataset and `predict_action_chunk` / `select_action` act like any LeRobot
policy. The model, its losses and its inference are momo_torch's; this module only maps LeRobot's
batches onto them:

- Stage 1 (the first `--policy.steps` steps) encodes each sampled frame's action chunk (the T
  actions from it, LeRobot's `action` window) with the DCT of its deltas computed as `momo-data
  features` does, and adds `pair_batch` same-task, opposite-mode swap pairs from the dataset's
  `features/swap_pairs.parquet` to every batch (eq. 4).
- Stage 2 (the rest of `--steps`) trains the behaviour transformer on each frame's cameras,
  `observation.state`, task and s against the frozen tokenizer's codes of its chunk (eq. 5).
- Both stages leave out the episodes features/ holds out (its `valid` split), as `momo-data train
  --trainer momo` does, and Stage 2 leaves out each episode's idle tail (`idle_tail`).

The saved `pretrained_model/` (config.json, model.safetensors) loads with `momo_torch.load` and in
`momo-data rollout --policy lerobot`.
"""
from __future__ import annotations

import os

import numpy as np
import torch

from lerobot.policies.pretrained import PreTrainedPolicy

from momo_torch import data as D
from momo_torch.infer import act_batch
from momo_torch.model import Policy, Stage1, dct_matrix, delta_dct

from .configuration_momo import MomoConfig


class TrainingData:
    """What training reads from the dataset's features/ besides LeRobot's batches: the chunks
    and swap pairs (Stage 1's pairs and normalisation), each episode's mode, split and idle
    tail. Fills the config's data fields (J, C, tasks, cameras, ...) from them."""

    def __init__(self, config, dataset_meta):
        root = os.path.normpath(str(dataset_meta.root))
        fdir = config.features_dir or os.path.join(os.path.dirname(root), "features")
        arrays, table = os.path.join(fdir, "features.hdf5"), os.path.join(fdir, "chunks.parquet")
        pairs = os.path.join(fdir, "swap_pairs.parquet")
        for path, how in ((arrays, "momo-data features"), (table, "momo-data features"),
                          (pairs, "momo-data pair-swaps")):
            if not os.path.isfile(path):
                raise FileNotFoundError(
                    f"momo: {path}: missing — MoMo trains on the dataset's chunks and swap pairs; run "
                    f"`{how} {os.path.dirname(root)}` first (or pass --policy.features_dir=DIR)")
        c = D.read_chunks({"arrays": arrays, "chunks": table})
        self.pairs_all = D.read_pairs(pairs, c)
        if len(self.pairs_all) == 0:
            raise ValueError(f"momo: {pairs}: no swap pairs (the swap terms need same-task, opposite-mode "
                             f"chunks; see `momo-data pair-swaps --help`)")
        if c.params["chunk"] != config.T:
            raise ValueError(f"momo: {arrays}: chunks of {c.params['chunk']} frames, the policy's T = {config.T} "
                             f"(pass --policy.T={c.params['chunk']})")
        if c.dct.shape[1] != config.C:
            config.C = int(c.dct.shape[1])
        config.J, config.dct_norm, config.fps = int(c.actions.shape[2]), c.params["dct_norm"], c.params["fps"]
        config.tasks, config.joint_names = list(c.tasks), list(c.joint_names)
        config.stride, config.pad = int(c.params["stride"]), bool(c.params["pad"])
        keys = config.image_keys
        config.cameras = [k[len("observation.images."):] for k in keys]
        shapes = {tuple(config.input_features[k].shape) for k in keys}
        if len(shapes) > 1:
            raise ValueError(f"momo: cameras of different shapes {sorted(shapes)}: the backbone takes one size")
        config.image_hw = list(next(iter(shapes))[1:]) if shapes else [0, 0]
        self.chunks = c
        n_ep = int(c.episode.max()) + 1 if len(c) else 0
        # per episode (by episode_index): its mode, whether it is held out, where its idle tail starts
        self.known = np.zeros(n_ep, dtype=bool)
        self.mode = np.zeros(n_ep, dtype=np.int64)
        self.valid = np.zeros(n_ep, dtype=bool)
        self.idle_from = np.full(n_ep, np.iinfo(np.int64).max, dtype=np.int64)
        self.known[c.episode] = True
        self.mode[c.episode] = c.mode
        self.valid[c.episode] = c.valid
        idle = D.idle_tail(c, config.idle_tail)
        for r in np.flatnonzero(idle):
            e = c.episode[r]
            self.idle_from[e] = min(self.idle_from[e], c.start[r])
        self.train_rows = np.flatnonzero(~c.valid)
        train = set(self.train_rows.tolist())
        self.pairs = np.array([p for p in self.pairs_all.tolist() if p[0] in train and p[1] in train],
                              dtype=np.int64).reshape(-1, 2)
        self.rng = np.random.default_rng([config.seed])
        self.where = fdir

    def episodes(self, batch):
        """The batch's episode indices (numpy), checked against features/'s."""
        ep = batch["episode_index"].detach().long().cpu().numpy().reshape(-1)
        ok = (ep >= 0) & (ep < len(self.known))
        ok[ok] = self.known[ep[ok]]
        if not ok.all():
            missing = sorted(set(ep[~ok].tolist()))
            raise ValueError(f"momo: episodes {missing[:5]} of the LeRobot dataset have no chunks in {self.where} "
                             f"(features/ was made from another dataset; rerun `momo-data features`)")
        return ep


class MomoPolicy(PreTrainedPolicy):
    """momo_torch's MoMo model as a LeRobot policy: `stage1` (the tokenizer) and `stage2` (the
    behaviour transformer), trained in sequence by one optimizer (see `MomoStagesSchedulerConfig`)."""

    config_class = MomoConfig
    name = "momo"

    def __init__(self, config, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config)
        # training from scratch reads features/ (a checkpoint's config already holds its fields)
        self.data = TrainingData(config, dataset_meta) if dataset_meta is not None else None
        cfg = config.model_config().check()
        if cfg.velocity:
            raise ValueError("momo: velocity = true reads the joint velocities as the rollout measures "
                             "them, which this LeRobot path does not feed yet; train with "
                             "--policy.velocity=false, or through `momo-data train --trainer momo`")
        if cfg.elapsed:
            raise ValueError("momo: elapsed = true reads the time since the episode began, which "
                             "`rollout --policy lerobot` does not send yet; train with "
                             "--policy.elapsed=false, or through `momo-data train --trainer momo`")
        if cfg.qpos_range:
            raise ValueError("momo: qpos_range = true reads each joint's range of qpos since the episode "
                             "began, which a LeRobot batch does not carry; train with "
                             "--policy.qpos_range=false, or through `momo-data train --trainer momo`")
        self.cfg = cfg
        self.stage1 = Stage1(cfg)
        self.stage2 = Policy(cfg)
        # optimizer steps taken: which stage forward() trains
        self.register_buffer("step", torch.zeros((), dtype=torch.int64))
        self.register_buffer("M64", dct_matrix(cfg.T, cfg.C, cfg.dct_norm, dtype=torch.float64), persistent=False)
        if self.data is not None:
            c, rows = self.data.chunks, self.data.train_rows
            self.stage1.set_stats(torch.from_numpy(c.actions[rows]), torch.from_numpy(c.dct[rows]))
            st = (dataset_stats or {}).get("observation.state")
            if st is None:
                raise ValueError("momo: the dataset's stats have no observation.state (meta/stats.json)")
            self.stage2.q_mean.copy_(torch.as_tensor(np.asarray(st["mean"]), dtype=torch.float32).reshape(-1))
            self.stage2.q_std.copy_(torch.as_tensor(np.asarray(st["std"]), dtype=torch.float32).reshape(-1)
                                    .clamp_min(cfg.a_std_floor))
        self.reset()

    # -- LeRobot's interface ---------------------------------------------------------------

    def get_optim_params(self):
        """Three groups: Stage 1 (weight decay), its codebooks (none: they follow their EMA, as
        momo_torch trains them) and Stage 2, each tagged with its stage for the schedule."""
        cfg = self.cfg
        s1 = list(self.stage1.named_parameters())
        return [
            dict(params=[p for n, p in s1 if "codebooks" not in n], lr=cfg.lr, weight_decay=cfg.weight_decay, momo_stage=1),
            dict(params=[p for n, p in s1 if "codebooks" in n], lr=cfg.lr, weight_decay=0.0, momo_stage=1),
            dict(params=list(self.stage2.parameters()), lr=cfg.s2_lr, weight_decay=cfg.weight_decay, momo_stage=2),
        ]

    def reset(self):
        self._queue = []

    def forward(self, batch, reduction="mean"):
        if self.data is None:
            raise RuntimeError("momo: this policy was loaded without its dataset (pass dataset_meta to train it)")
        if int(self.step) < self.config.steps:
            return self._stage1_loss(batch)
        return self._stage2_loss(batch)

    def update(self):
        """After each optimizer step (lerobot-train calls it): Stage 1's deferred codebook EMA,
        and the step count that switches the stages."""
        if int(self.step) < self.config.steps:
            self.stage1.update()
        self.step += 1

    @torch.no_grad()
    def predict_action_chunk(self, batch, **kwargs):
        """B observations → B × T × J actions (raw joint positions): momo_torch's act_batch."""
        self.eval()
        a, _, _ = act_batch(self.stage2, self.stage1, self._images(batch), batch["observation.state"].float(),
                            self._tasks(batch), self._scalers(batch), self._device())
        return a.to(batch["observation.state"].device)

    @torch.no_grad()
    def select_action(self, batch, **kwargs):
        """The next action of the current chunk (a new chunk every `n_action_steps` calls)."""
        if not self._queue:
            chunk = self.predict_action_chunk(batch)
            n = self.config.n_action_steps or self.cfg.T
            self._queue = list(chunk[:, :n].transpose(0, 1))
        return self._queue.pop(0)

    # -- the two stages ----------------------------------------------------------------------

    def _stage1_loss(self, batch):
        cfg, d = self.cfg, self.data
        ep = d.episodes(batch)
        keep = torch.from_numpy(~d.valid[ep]).to(batch["action"].device)
        a = batch["action"][keep].float()
        dev = a.device
        m = torch.from_numpy(d.mode[ep]).to(dev)[keep]
        P = min(cfg.pair_batch, len(d.pairs))
        pr = d.pairs[D.sample(d.rng, len(d.pairs), P)]
        c = d.chunks
        rows = np.concatenate([pr[:, 0], pr[:, 1]])
        A = torch.cat([a, torch.from_numpy(c.actions[rows]).to(dev)])
        Dc = torch.cat([delta_dct(a.double(), self.M64).float(), torch.from_numpy(c.dct[rows]).to(dev)])
        modes = torch.cat([m, torch.from_numpy(c.mode[rows]).to(dev)])
        B = a.shape[0]
        pairs = torch.stack([torch.arange(B, B + P), torch.arange(B + P, B + 2 * P)], 1).to(dev)
        self.stage1.train()
        progress = int(self.step) / max(1, self.config.steps - 1)
        loss, terms = self.stage1.losses(A, Dc, modes, pairs, progress)
        return loss, {f"stage1/{k}": float(v.detach()) for k, v in terms.items()}

    def _stage2_loss(self, batch):
        cfg, d = self.cfg, self.data
        ep = d.episodes(batch)
        frame = np.rint(batch["timestamp"].detach().double().cpu().numpy().reshape(-1) * cfg.fps).astype(np.int64)
        keep_np = ~d.valid[ep] & (frame < d.idle_from[ep])
        self.stage1.eval()          # frozen: no EMA statistics, no k-means
        if not keep_np.any():       # every frame of the batch held out or idle
            zero = sum((p * 0.0).sum() for p in self.stage2.parameters())
            return zero, {"stage2/frames": 0.0}
        keep = torch.from_numpy(keep_np).to(batch["action"].device)
        a = batch["action"][keep].float()
        sub = {k: (v[keep] if torch.is_tensor(v) and v.shape[:1] == keep.shape else v) for k, v in batch.items()}
        sub["task"] = [t for t, k in zip(self._task_list(batch), keep_np) if k]
        dev = a.device
        with torch.no_grad():
            q = self.stage1.quantize(a, delta_dct(a.double(), self.M64).float())
            n = a.shape[0]
            csp, cte = q["sp"]["codes"].view(n, cfg.K, -1), q["te"]["codes"].view(n, cfg.K, -1)
        self.stage2.train()
        out = self.stage2(self._images(sub), sub["observation.state"].float(), self._tasks(sub).to(dev),
                          self._scalers(sub).to(dev), self.stage1,
                          None if cfg.offset_target == "predicted" else (csp, cte), aux=bool(cfg.image_aux))
        logits, off, base = out[:3]
        na = self.stage1.norm_a(a)
        loss, terms = self.stage2.loss(logits, off, csp, cte, na - base, out[3] if len(out) > 3 else None, na)
        return loss, {**{f"stage2/{k}": float(v.detach()) for k, v in terms.items()}, "stage2/frames": float(n)}

    # -- batch → momo_torch's inputs -----------------------------------------------------------

    def _device(self):
        return self.step.device

    def _images(self, batch):
        """cams × 3 × H × W uint8 per observation (LeRobot's float images in [0, 1] back to the
        bytes they were decoded from), or None without cameras."""
        keys = self.config.image_keys
        if not self.cfg.cameras:
            return None
        missing = [k for k in keys if k not in batch]
        if missing or not keys:
            raise ValueError(f"momo: the batch has no {missing or ['observation.images.*']} "
                             f"(the model's cameras: {self.cfg.cameras})")
        return torch.stack([(batch[k].float() * 255.0).round().clamp(0, 255).to(torch.uint8) for k in keys], 1)

    def _task_list(self, batch):
        t = batch.get("task")
        n = batch["observation.state"].shape[0]
        if t is None:
            raise ValueError("momo: the batch has no task (MoMo is conditioned on the task string)")
        return [t] * n if isinstance(t, str) else list(t)

    def _tasks(self, batch):
        out = []
        for t in self._task_list(batch):
            if t not in self.cfg.tasks:
                raise ValueError(f"momo: task {t!r}: the model knows {self.cfg.tasks}")
            out.append(self.cfg.tasks.index(t))
        return torch.tensor(out, dtype=torch.long)

    def _scalers(self, batch):
        """s per observation: the batch's `observation.mode_scaler`, else --policy.mode_scaler."""
        n = batch["observation.state"].shape[0]
        s = batch.get("observation.mode_scaler")
        if s is not None:
            return s.detach().float().reshape(n, -1)[:, 0].cpu()
        if self.config.mode_scaler is None:
            raise ValueError("momo: no s — the batch has no observation.mode_scaler and "
                             "--policy.mode_scaler is not set")
        return torch.full((n,), float(self.config.mode_scaler))
