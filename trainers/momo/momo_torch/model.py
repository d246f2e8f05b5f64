"""MoMo (Hu et al., "Dial Motion Mode in Robot Manipulation with Spatiotemporal Action
Tokenization"): the Stage 1 spatiotemporal action tokenizer and the Stage 2 behaviour
transformer, in one file. Equation numbers are the paper's (shared/reference/momo-paper.tex).

Stage 1 (§III-C): a chunk a ∈ R^{T×J} enters a spatial encoder (1D convs on the joint waveform,
T → K positions) and a temporal encoder (the DCT of joint deltas, eq. (1), through a 2-layer MLP
to K × D). Each latent goes through its own residual VQ stack (eq. (2)'s nearest neighbour, EMA
codebooks, deferred update); the two quantized streams are fused (eq. (3)) and decoded back to
T × J, and a DCT head reads the temporal stream. Loss: eq. (4), seven terms (Stage1.losses).

Stage 2 (§III-D): a transformer over camera, proprioception, task and s tokens predicts every
level's code at every position plus a continuous offset; loss eq. (5) (Policy.loss).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, asdict, fields

import torch
import torch.nn as nn
import torch.nn.functional as F


# ---------------------------------------------------------------------------------------------
# Configuration


@dataclass
class MomoConfig:
    # data (filled from the dataset: chunk length, joints, DCT coefficients, tasks, cameras)
    T: int = 100
    J: int = 7
    C: int = 16
    dct_norm: str = "paper"          # as `momo-data features --dct-norm`
    fps: float = 50.0
    tasks: list = field(default_factory=list)
    cameras: list = field(default_factory=list)
    image_hw: list = field(default_factory=lambda: [0, 0])
    # Stage 1 sizes (§III-C)
    K: int = 20                      # latent positions
    D: int = 256                     # latent width
    enc_blocks: int = 2              # residual conv blocks before and after the K-downsampling
    te_hidden: int = 512             # temporal MLP hidden width
    smooth_decoder: bool = False     # ψ's residual blocks all at K resolution, then the linear
                                     # upsampling and the output conv (better reconstruction, but
                                     # fewer rollout successes in one run: BENCHMARKS.md, issue 35)
    sp_levels: list = field(default_factory=lambda: [64, 512, 512, 512])
    te_levels: list = field(default_factory=lambda: [256, 256, 256, 256])
    ema_decay: float = 0.99
    ema_eps: float = 1e-5
    dead_threshold: float = 2.0      # EMA count below which a code is replaced
    kmeans_iters: int = 10
    commit_beta: float = 0.25
    a_std_floor: float = 0.05        # rad: the smallest per-joint scale of the normalisation (a
                                     # joint that never moves is not scaled up into noise)
    # eq. (4) weights
    w_vel: float = 1.0               # the joint-delta part of L_recon (see Stage1.losses)
    w_dct: float = 1.0
    w_swap_task: float = 0.25
    w_swap_mode: float = 2.0
    w_con: float = 0.5
    w_mi: float = 1.0
    con_tau: float = 0.1
    # Stage 1 optimisation
    batch: int = 32                  # random chunks per step
    pair_batch: int = 16             # swap pairs per step (each adds its base and donor)
    steps: int = 2000
    lr: float = 3e-4
    weight_decay: float = 1e-4
    # Stage 2 (§III-D)
    d_model: int = 256
    layers: int = 4
    heads: int = 8
    backbone: str = "resnet34"       # or "small" (a 4-layer CNN)
    backbone_weights: str = ""       # a local torchvision state-dict file; none: random init
    s2_batch: int = 32
    s2_steps: int = 2000
    s2_lr: float = 1e-4
    dropout: float = 0.1
    w_ce: float = 1.0                # eq. (5) weights (the paper: equal)
    w_offset: float = 1.0
    offset_target: str = "predicted"  # what the offset corrects: the decode of the predicted
                                     # codes (as VQ-BeT trains its offset) or of the true codes
    idle_tail: float = 0.02          # rad: Stage 2 leaves out an episode's idle tail (its last
                                     # chunks, in which no joint moves by more than this)
    anchor: bool = True              # the decoded chunk starts at the observed qpos (its motion
                                     # relative to its first frame, placed where the arm is)

    def check(self):
        need = max(self.sp_levels + self.te_levels)
        have = self.batch * self.K
        if have < need:
            raise ValueError(
                f"batch × K = {self.batch} × {self.K} = {have} vectors, fewer than the largest "
                f"codebook ({need}): k-means initialisation needs at least one vector per code; "
                f"raise batch or shrink the codebooks")
        if self.dct_norm not in ("paper", "ortho"):
            raise ValueError(f"dct_norm {self.dct_norm!r}: expected paper or ortho")
        if self.C > self.T - 1:
            raise ValueError(f"C = {self.C} DCT coefficients from T − 1 = {self.T - 1} deltas")
        if self.offset_target not in ("predicted", "true"):
            raise ValueError(f"offset_target {self.offset_target!r}: expected predicted or true")
        return self

    @classmethod
    def from_dict(cls, d):
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"unknown config keys {unknown}")
        return cls(**d)

    def to_dict(self):
        return asdict(self)


PRESETS = {
    # The paper's sizes (§III-C, §III-D).
    "paper": dict(),
    # A CPU default the pipelines use: same structure, narrower, smaller codebooks (B·K = 640
    # vectors a step keeps ~10 per code at 64 codes, above the dead-code threshold).
    # Stage 2 gets 5 000 steps at lr 1e-3 with the offset weighted 10× (500 steps at 3e-4 with
    # equal weights left the decoded chunks nearly still; 5 000 against 3 000 took closed-loop
    # success from 75 to 91 of 360: BENCHMARKS.md, issue 35).
    "cpu": dict(D=64, te_hidden=256, sp_levels=[16, 64, 64, 64], te_levels=[64, 64, 64, 64],
                dead_threshold=1.0, steps=1000, d_model=128, layers=2, heads=4, backbone="small",
                s2_steps=5000, s2_lr=1e-3, lr=1e-3, w_offset=10.0),
}


# ---------------------------------------------------------------------------------------------
# Eq. (1): the DCT-II of joint deltas, as `momo-data features` computes it


def dct_matrix(T, C, norm="paper", device=None, dtype=torch.float32):
    """C × (T − 1) matrix M with (M Δq)_c = Σ_t Δq_t cos[π c (t − ½)/(T − 1)] (eq. (1), `paper`,
    = scipy.fft.dct(type=2) / 2) or its orthonormal scaling (`ortho`)."""
    n = T - 1
    t = torch.arange(n, dtype=torch.float64)
    c = torch.arange(C, dtype=torch.float64)[:, None]
    m = torch.cos(math.pi * c * (2 * t + 1) / (2 * n))
    if norm == "ortho":
        scale = torch.full((C, 1), math.sqrt(2.0 / n), dtype=torch.float64)
        scale[0] = math.sqrt(1.0 / n)
        m = m * scale
    return m.to(device=device, dtype=dtype)


def delta_dct(actions, M):
    """DCT of joint deltas of N × T × J actions → N × C × J (coefficient-major, as features.hdf5)."""
    d = actions[:, 1:, :] - actions[:, :-1, :]
    return torch.einsum("ct,ntj->ncj", M, d)


# ---------------------------------------------------------------------------------------------
# Residual VQ with EMA codebooks and a deferred update (eq. (2))


def kmeans(x, n, iters, generator=None):
    """Lloyd's k-means on x (M × D) from n distinct random vectors; (centroids, counts)."""
    idx = torch.randperm(x.shape[0], generator=generator)[:n]
    c = x[idx].clone()
    for _ in range(iters):
        a = torch.cdist(x, c).argmin(1)
        counts = torch.bincount(a, minlength=n).to(x.dtype)
        sums = torch.zeros_like(c).index_add_(0, a, x)
        keep = counts > 0
        c[keep] = sums[keep] / counts[keep, None]
    a = torch.cdist(x, c).argmin(1)
    return c, torch.bincount(a, minlength=n).to(x.dtype)


def laplace(counts, eps):
    """Laplace-smoothed cluster sizes: (N_i + ε) / (ΣN + nε) · ΣN, so no size is zero."""
    total = counts.sum()
    return (counts + eps) / (total + counts.numel() * eps) * total


def _distributed():
    return torch.distributed.is_available() and torch.distributed.is_initialized()


class ResidualVQ(nn.Module):
    """A stack of nearest-neighbour VQ levels on D-dimensional vectors.

    The codebooks are parameters and the residual chain r^{l+1} = r^l − e_{i^l} keeps the raw
    code vectors, so a loss on the residuals (the contrastive term) reaches codebook entries.
    The EMA is not applied in forward(): the forward pass caches each level's assignment counts
    n_i and residual sums s_i, and `update()` — called after optimizer.step() — applies

        N_i ← γ N_i + (1 − γ) n_i,        e_i ← (γ Ñ_i^old e_i + (1 − γ) s_i) / Ñ_i^new

    (Ñ = Laplace-smoothed N; e_i already holds the optimizer's step, so the EMA of the cluster
    sum is anchored at the current entry), then replaces codes whose N_i fell below the dead-code
    threshold with random vectors of the last batch and resets their N_i to the threshold.
    Under DDP, n and s are all-reduced and k-means init and replacements come from rank 0, so
    every rank holds the same codebooks.
    """

    def __init__(self, dim, sizes, decay=0.99, eps=1e-5, dead_threshold=2.0, kmeans_iters=10,
                 commit_beta=0.25):
        super().__init__()
        self.sizes = list(sizes)
        self.decay, self.eps = decay, eps
        self.dead_threshold, self.kmeans_iters, self.commit_beta = dead_threshold, kmeans_iters, commit_beta
        self.codebooks = nn.ParameterList([nn.Parameter(torch.randn(n, dim) * 0.01) for n in sizes])
        for l, n in enumerate(sizes):
            self.register_buffer(f"count_{l}", torch.zeros(n))
        self.register_buffer("initted", torch.tensor(False))
        self._cache = None

    def counts(self, l):
        return getattr(self, f"count_{l}")

    @torch.no_grad()
    def _init(self, x):
        """k-means on the first batch, level by level on that level's residuals (rank 0's)."""
        r = x.detach().float()
        for l, n in enumerate(self.sizes):
            c, k = kmeans(r, n, self.kmeans_iters)
            if _distributed():
                torch.distributed.broadcast(c, 0)
                torch.distributed.broadcast(k, 0)
            self.codebooks[l].data.copy_(c)
            self.counts(l).copy_(k)
            r = r - c[torch.cdist(r, c).argmin(1)]
        self.initted.fill_(True)

    def forward(self, x):
        """x: M × D. Returns codes (M × L), q (M × D, straight-through: the value of Σ e_{i^l},
        the gradient of x), levels (the raw e_{i^l} per level, with gradient to the codebooks),
        residuals (r^l per level, the chain kept), and the commitment loss Σ_l β‖r̄^l − sg(e_{i^l})‖²
        where r̄^l is the residual with the earlier levels' codes detached (gradient to x only)."""
        with torch.autocast(device_type=x.device.type, enabled=False):
            x = x.float()
            if self.training and not bool(self.initted):
                self._init(x)
            r, r_enc = x, x
            codes, levels, residuals, commit = [], [], [], x.new_zeros(())
            stats = []
            for l, e in enumerate(self.codebooks):
                with torch.no_grad():
                    i = torch.cdist(r.detach(), e.detach()).argmin(1)
                q = e[i]
                residuals.append(r)
                commit = commit + self.commit_beta * F.mse_loss(r_enc, q.detach())
                if self.training:
                    n = e.shape[0]
                    stats.append((torch.bincount(i, minlength=n).float(),
                                  torch.zeros_like(e).index_add_(0, i, r.detach())))
                codes.append(i)
                levels.append(q)
                r = r - q
                r_enc = r_enc - q.detach()
            if self.training:
                self._cache = (stats, x.detach())
            qsum = torch.stack(levels).sum(0)
            q_st = x + (qsum - x).detach()
        return dict(codes=torch.stack(codes, 1), q=q_st, levels=levels, residuals=residuals,
                    commit=commit)

    def lookup(self, codes):
        """Σ_l e^l_{codes[:, l]} for M × L codes (inference: predicted codes → embedding)."""
        return sum(self.codebooks[l][codes[:, l]] for l in range(len(self.sizes)))

    @torch.no_grad()
    def update(self):
        """The deferred EMA step and dead-code replacement (after optimizer.step())."""
        if self._cache is None:
            return
        stats, batch = self._cache
        self._cache = None
        for l, (n_i, s_i) in enumerate(stats):
            if _distributed():
                torch.distributed.all_reduce(n_i)
                torch.distributed.all_reduce(s_i)
            e, N = self.codebooks[l].data, self.counts(l)
            old = laplace(N, self.eps)
            N.mul_(self.decay).add_(n_i, alpha=1 - self.decay)
            new = laplace(N, self.eps)
            e.copy_((self.decay * old[:, None] * e + (1 - self.decay) * s_i) / new[:, None])
            dead = N < self.dead_threshold
            if dead.any():
                # replacements: random vectors of rank 0's batch residuals at this level
                r = batch
                for m in range(l):
                    r = r - self.codebooks[m].data[torch.cdist(r, self.codebooks[m].data).argmin(1)]
                pick = torch.randint(0, r.shape[0], (int(dead.sum()),))
                new_vecs = r[pick]
                if _distributed():
                    torch.distributed.broadcast(new_vecs, 0)
                e[dead] = new_vecs
                N[dead] = self.dead_threshold

    @torch.no_grad()
    def usage(self, codes):
        """Per level: perplexity exp(−Σ p log p) of the code histogram, and the fraction used."""
        out = []
        for l, n in enumerate(self.sizes):
            p = torch.bincount(codes[:, l], minlength=n).float()
            p = p / p.sum().clamp_min(1)
            nz = p[p > 0]
            out.append(dict(size=n, perplexity=float(torch.exp(-(nz * nz.log()).sum())),
                            used_fraction=float((p > 0).float().mean())))
        return out


# ---------------------------------------------------------------------------------------------
# Stage 1 modules


class ResBlock(nn.Module):
    def __init__(self, d):
        super().__init__()
        self.c1, self.c2 = nn.Conv1d(d, d, 3, padding=1), nn.Conv1d(d, d, 3, padding=1)
        self.n = nn.GroupNorm(1, d)

    def forward(self, x):
        return x + self.c2(F.gelu(self.c1(F.gelu(self.n(x)))))


def _stride(cfg):
    return math.ceil(cfg.T / cfg.K)


class SpatialEncoder(nn.Module):
    """E_sp: 1D convs over the joint waveform, T × J → K × D (a stride-T/K conv downsamples:
    T = 100 → K = 20 is 5×, each position a 0.4 s window). T is padded with its last frame up
    to a multiple of K."""

    def __init__(self, cfg):
        super().__init__()
        d, s = cfg.D, _stride(cfg)
        self.pad = s * cfg.K - cfg.T
        self.inp = nn.Conv1d(cfg.J, d, 3, padding=1)
        self.pre = nn.Sequential(*[ResBlock(d) for _ in range(cfg.enc_blocks)])
        self.down = nn.Conv1d(d, d, s, stride=s)
        self.post = nn.Sequential(*[ResBlock(d) for _ in range(cfg.enc_blocks)])

    def forward(self, a):                       # B × T × J → B × K × D
        x = a.transpose(1, 2)
        if self.pad:
            x = torch.cat([x, x[:, :, -1:].expand(-1, -1, self.pad)], 2)
        x = self.post(self.down(self.pre(self.inp(x))))
        return x.transpose(1, 2)


class TemporalEncoder(nn.Module):
    """E_te: the chunk's DCT of joint deltas (C × J, eq. (1)) → 2-layer MLP → K × D."""

    def __init__(self, cfg):
        super().__init__()
        self.K, self.D = cfg.K, cfg.D
        self.mlp = nn.Sequential(nn.Linear(cfg.C * cfg.J, cfg.te_hidden), nn.GELU(),
                                 nn.Linear(cfg.te_hidden, cfg.K * cfg.D))

    def forward(self, dct):                     # B × C × J → B × K × D
        return self.mlp(dct.flatten(1)).view(-1, self.K, self.D)


class Decoder(nn.Module):
    """ψ: fused K × D latent → 1D upsampling (linear interpolation ×T/K, then convs; a strided
    transposed conv made every position an independent 5-frame block, jittery frame to frame)
    → T × J."""

    def __init__(self, cfg):
        super().__init__()
        d, s = cfg.D, _stride(cfg)
        self.T, self.smooth = cfg.T, cfg.smooth_decoder
        self.pre = nn.Sequential(*[ResBlock(d) for _ in range(cfg.enc_blocks)])
        self.up = nn.Upsample(scale_factor=s, mode="linear", align_corners=False)
        self.post = nn.Sequential(*[ResBlock(d) for _ in range(cfg.enc_blocks)])
        self.out = nn.Conv1d(d, cfg.J, 3, padding=1)

    def forward(self, z):                       # B × K × D → B × T × J
        x = self.pre(z.transpose(1, 2))
        # smooth: every nonlinearity at K resolution, so between two positions the output is a
        # fixed linear filter of an interpolation (residual blocks after the upsampling decoded
        # their own codes with 5× the demonstrations' frame-to-frame jitter)
        x = self.out(self.up(self.post(x)) if self.smooth else self.post(self.up(x)))
        return x[:, :, :self.T].transpose(1, 2)


def grl_lambda(progress):
    """DANN's schedule λ = 2/(1 + e^{−10p}) − 1 over training progress p ∈ [0, 1]: the
    adversary's pressure on the encoder ramps up as the classifier becomes informative."""
    return 2.0 / (1.0 + math.exp(-10.0 * progress)) - 1.0


def supcon(u, labels, tau):
    """Multi-positive contrastive loss (SupCon, Khosla et al. 2020) on L2-normalised rows of u:
    for each anchor with at least one positive, −mean_{p ∈ P(i)} log softmax_{a ≠ i}(u_i·u_a/τ)_p."""
    u = F.normalize(u, dim=1)
    sim = u @ u.t() / tau
    n = u.shape[0]
    eye = torch.eye(n, dtype=torch.bool, device=u.device)
    sim = sim.masked_fill(eye, -1e9)
    logp = sim - torch.logsumexp(sim, dim=1, keepdim=True)
    pos = (labels[:, None] == labels[None, :]) & ~eye
    has = pos.any(1)
    if not has.any():
        return u.new_zeros(())
    per = (logp * pos).sum(1)[has] / pos.sum(1)[has]
    return -per.mean()


def chamfer_l1(x, y):
    """Symmetric Chamfer distance between the frames of x and y (B × T × J), L1 per frame: how
    far each frame of one path is from the nearest frame of the other — the path, not its timing."""
    d = torch.cdist(x, y, p=1) / x.shape[-1]     # B × T × T
    return 0.5 * (d.min(2).values.mean() + d.min(1).values.mean())


class Stage1(nn.Module):
    """The spatiotemporal tokenizer (§III-C, Fig. 3a). Works on normalised actions and DCT
    features (per-joint / per-coefficient mean and std of the training chunks, kept as buffers)."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        self.enc_sp, self.enc_te = SpatialEncoder(cfg), TemporalEncoder(cfg)
        kw = dict(decay=cfg.ema_decay, eps=cfg.ema_eps, dead_threshold=cfg.dead_threshold,
                  kmeans_iters=cfg.kmeans_iters, commit_beta=cfg.commit_beta)
        self.rvq_sp = ResidualVQ(cfg.D, cfg.sp_levels, **kw)
        self.rvq_te = ResidualVQ(cfg.D, cfg.te_levels, **kw)
        self.fuse = nn.Sequential(nn.Linear(2 * cfg.D, cfg.D), nn.GELU(), nn.LayerNorm(cfg.D))
        self.dec = Decoder(cfg)
        self.dct_head = nn.Sequential(nn.Flatten(1), nn.Linear(cfg.K * cfg.D, cfg.te_hidden), nn.GELU(),
                                      nn.Linear(cfg.te_hidden, cfg.C * cfg.J))
        self.mode_clf = nn.Sequential(nn.Linear(cfg.K * cfg.D, 128), nn.GELU(), nn.Linear(128, 2))
        for name, shape in (("a_mean", (cfg.J,)), ("a_std", (cfg.J,)),
                            ("d_mean", (cfg.C, cfg.J)), ("d_std", (cfg.C, cfg.J))):
            self.register_buffer(name, torch.zeros(shape) if "mean" in name else torch.ones(shape))
        self.register_buffer("M", dct_matrix(cfg.T, cfg.C, cfg.dct_norm))

    # normalisation ------------------------------------------------------------------------
    def set_stats(self, actions, dct):
        a = actions.reshape(-1, actions.shape[-1]).double()
        self.a_mean.copy_(a.mean(0))
        self.a_std.copy_(a.std(0).clamp_min(self.cfg.a_std_floor))
        # DCT: centred per coefficient, scaled per joint (one scale for all of a joint's
        # coefficients), so the large low-frequency terms that carry the speed outweigh the
        # high-frequency noise in the DCT and swap-mode losses; a joint whose deltas are a
        # twentieth of the busiest joint's or less is not scaled up further (its DCT is noise)
        d = dct.double()
        self.d_mean.copy_(d.mean(0))
        rms = (d - d.mean(0)).pow(2).mean((0, 1)).sqrt()
        self.d_std.copy_(rms.clamp_min(max(float(rms.max()) / 20, 1e-4)).expand(self.cfg.C, -1))

    def norm_a(self, a):
        return (a - self.a_mean) / self.a_std

    def denorm_a(self, a):
        return a * self.a_std + self.a_mean

    def norm_d(self, d):
        return (d - self.d_mean) / self.d_std

    # the model ------------------------------------------------------------------------------
    def quantize(self, actions, dct):
        """Raw actions B × T × J and DCT B × C × J → both streams quantized."""
        B, K, D = actions.shape[0], self.cfg.K, self.cfg.D
        z_sp = self.enc_sp(self.norm_a(actions))
        z_te = self.enc_te(self.norm_d(dct))
        sp = self.rvq_sp(z_sp.reshape(B * K, D))
        te = self.rvq_te(z_te.reshape(B * K, D))
        return dict(z_sp=z_sp, z_te=z_te, sp=sp, te=te,
                    zq_sp=sp["q"].view(B, K, D), zq_te=te["q"].view(B, K, D))

    def decode_latents(self, zq_sp, zq_te):
        """Eq. (3) then ψ: z_q = LayerNorm(GELU(W_f [z_sp^q ; z_te^q])), â = ψ(z_q) (normalised)."""
        return self.dec(self.fuse(torch.cat([zq_sp, zq_te], -1)))

    def latents_of(self, codes_sp, codes_te):
        """Codes N × K × L_sp and N × K × L_te → the quantized latents z_sp^q, z_te^q (N × K × D
        each): the sum of each stack's code embeddings at every position."""
        N, K, D = codes_sp.shape[0], self.cfg.K, self.cfg.D
        zs = self.rvq_sp.lookup(codes_sp.reshape(N * K, -1)).view(N, K, D)
        zt = self.rvq_te.lookup(codes_te.reshape(N * K, -1)).view(N, K, D)
        return zs, zt

    def decode_codes_normalised(self, codes_sp, codes_te):
        """Codes → the decoded chunk N × T × J in normalised action units."""
        return self.decode_latents(*self.latents_of(codes_sp, codes_te))

    def decode_codes(self, codes_sp, codes_te):
        """Codes N × K × L_sp and N × K × L_te → raw actions N × T × J."""
        return self.denorm_a(self.decode_codes_normalised(codes_sp, codes_te))

    def losses(self, actions, dct, modes, pairs=None, progress=0.0):
        """Eq. (4): L = L_recon + λ_DCT L_DCT + λ_swap-task L_swap-task + λ_swap-mode L_swap-mode
        + λ_con L_con + λ_MI L_MI + L_commit, on a batch of raw chunks (B × T × J actions, their
        B × C × J DCT, B mode labels 0 = A / 1 = B) and `pairs` (P × 2 rows of the batch: base,
        donor). Returns (total, {term: value})."""
        cfg = self.cfg
        out = self.quantize(actions, dct)
        B, K = actions.shape[0], cfg.K
        a_n = self.norm_a(actions)
        recon = self.decode_latents(out["zq_sp"], out["zq_te"])
        t = {}
        # L1 of the chunk and, weighted w_vel, of its joint deltas: the position L1 alone
        # barely sees frame-to-frame jitter, which the speed metric measures
        t["recon"] = (recon - a_n).abs().mean() + cfg.w_vel * (
            (recon[:, 1:] - recon[:, :-1]) - (a_n[:, 1:] - a_n[:, :-1])).abs().mean()
        t["dct"] = (self.dct_head(out["zq_te"]).view(B, cfg.C, cfg.J) - self.norm_d(dct)).abs().mean()
        if pairs is not None and len(pairs):
            b, d = pairs[:, 0], pairs[:, 1]
            # the base's spatial codes with its donor's temporal codes
            swap = self.decode_latents(out["zq_sp"][b], out["zq_te"][d])
            t["swap_task"] = chamfer_l1(swap, a_n[b])
            swap_dct = delta_dct(self.denorm_a(swap), self.M)
            t["swap_mode"] = (self.norm_d(swap_dct) - self.norm_d(dct[d])).abs().mean()
        else:
            t["swap_task"] = t["swap_mode"] = actions.new_zeros(())
        # residual contrastive term on the temporal stack: each level's residual, pooled over
        # positions, pulled together within a mode (its gradient reaches the codebooks of the
        # earlier levels through r^{l+1} = r^l − e_{i^l})
        t["con"] = torch.stack([supcon(r.view(B, K, -1).mean(1), modes, cfg.con_tau)
                                for r in out["te"]["residuals"]]).mean()
        # adversarial MI penalty on z_sp: a mode classifier learns to read the mode from the
        # (detached) spatial latent; the encoder, against that classifier's frozen weights,
        # is pushed toward its uniform output — the bounded form of the adversary (with a
        # plain gradient reversal the encoder maximised the classifier's CE without limit,
        # flipping the labels instead of removing the mode). λ follows DANN's schedule.
        z = out["z_sp"].flatten(1)
        t["mi"] = F.cross_entropy(self.mode_clf(z.detach()), modes)
        frozen = {k: v.detach() for k, v in self.mode_clf.named_parameters()}
        confused = torch.func.functional_call(self.mode_clf, frozen, (z,))
        t["mi_confusion"] = -F.log_softmax(confused, 1).mean()
        lam = grl_lambda(progress)
        t["commit"] = out["sp"]["commit"] + out["te"]["commit"]
        total = (t["recon"] + cfg.w_dct * t["dct"] + cfg.w_swap_task * t["swap_task"]
                 + cfg.w_swap_mode * t["swap_mode"] + cfg.w_con * t["con"]
                 + cfg.w_mi * (t["mi"] + lam * t["mi_confusion"]) + t["commit"])
        return total, t

    forward = losses     # so DDP's hooks see the training step

    def update(self):
        """The deferred codebook step of both stacks (call after optimizer.step())."""
        self.rvq_sp.update()
        self.rvq_te.update()


# ---------------------------------------------------------------------------------------------
# Stage 2: the behaviour transformer


class SmallCNN(nn.Module):
    """The CPU preset's image backbone: four stride-2 convs → a 4 × 4 feature map."""

    def __init__(self, out=128):
        super().__init__()
        chans = [3, 32, 64, 96, out]
        layers = []
        for i in range(4):
            layers += [nn.Conv2d(chans[i], chans[i + 1], 3, stride=2, padding=1), nn.GroupNorm(1, chans[i + 1]), nn.GELU()]
        self.net = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(4))
        self.channels = out

    def forward(self, x):
        return self.net(x)


def resnet34_backbone(weights_file=""):
    """torchvision's ResNet-34 without its pooling and head (512-channel map); random init
    unless a local state-dict file is given (pretrained weights cannot be downloaded here)."""
    import torchvision
    m = torchvision.models.resnet34(weights=None)
    if weights_file:
        m.load_state_dict(torch.load(weights_file, map_location="cpu"))
    body = nn.Sequential(*list(m.children())[:-2], nn.AdaptiveAvgPool2d((3, 4)))
    body.channels = 512
    return body


class Policy(nn.Module):
    """Stage 2 (§III-D, Fig. 3b): a transformer encoder over one token per camera feature-map
    cell, the proprioception at the chunk's start, a task embedding, an embedding of s, and K
    query tokens; at each query position one classification head per level of both stacks and
    an offset head: one J-vector of the continuous correction per position, upsampled to T
    frames as ψ upsamples the latent (linear interpolation), so the correction is as smooth
    as the decoder's output (a head of T/K independent frames per position added white
    noise frame to frame)."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        if cfg.cameras:
            self.backbone = (SmallCNN() if cfg.backbone == "small"
                             else resnet34_backbone(cfg.backbone_weights))
            self.img_proj = nn.Linear(self.backbone.channels, d)
            self.cam_emb = nn.Embedding(len(cfg.cameras), d)
        self.proprio = nn.Linear(cfg.J, d)
        self.task_emb = nn.Embedding(max(len(cfg.tasks), 1), d)
        self.s_emb = nn.Sequential(nn.Linear(5, d), nn.GELU(), nn.Linear(d, d))
        self.queries = nn.Parameter(torch.randn(cfg.K, d) * 0.02)
        self.type_emb = nn.Embedding(5, d)   # camera, proprio, task, s, query
        layer = nn.TransformerEncoderLayer(d, cfg.heads, 4 * d, cfg.dropout, batch_first=True,
                                           norm_first=True, activation="gelu")
        self.encoder = nn.TransformerEncoder(layer, cfg.layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.heads_sp = nn.ModuleList([nn.Linear(d, n) for n in cfg.sp_levels])
        self.heads_te = nn.ModuleList([nn.Linear(d, n) for n in cfg.te_levels])
        self.frames = _stride(cfg)
        # the offset at position k reads the position's hidden state and what the predicted
        # codes decode to there (their latents and the decoded chunk's mean over the
        # position's frames): it corrects a known base, as VQ-BeT's offset head is indexed by
        # the predicted code, instead of guessing which base the argmax will pick
        self.offset = nn.Sequential(nn.Linear(d + 2 * cfg.D + cfg.J, d), nn.GELU(), nn.Linear(d, cfg.J))
        self.register_buffer("q_mean", torch.zeros(cfg.J))
        self.register_buffer("q_std", torch.ones(cfg.J))

    @staticmethod
    def s_features(s):
        """Low-frequency features of the continuous scaler s ∈ [0, 1] (B → B × 5): s itself and
        sin, cos of π s / 2 and π s — each monotonic or one bump over [0, 1], so values of s
        between the two that training sees (0.1, 0.9) land between their embeddings (features
        up to 32π made every s its own, unrelated point)."""
        x = s.float()[:, None]
        h = math.pi * torch.cat([x / 2, x], 1)
        return torch.cat([x, torch.sin(h), torch.cos(h)], 1)

    def forward(self, images, qpos, task, s, stage1, codes=None):
        """images: B × cams × 3 × H × W uint8 (or None), qpos B × J, task B (int), s B; stage1 the
        frozen tokenizer (not a submodule) that decodes the codes the offset corrects: `codes`
        (codes_sp, codes_te) when given, else the predicted ones (argmax of every head); with
        `anchor`, the decoded chunk is moved to start at qpos.
        Returns logits per level ([B × K × n] for sp, then te), the offset B × T × J and the
        decoded base B × T × J (both normalised; the chunk is base + offset)."""
        cfg = self.cfg
        B = qpos.shape[0]
        toks = []
        if cfg.cameras:
            x = images.flatten(0, 1).float() / 255.0
            f = self.backbone(x)                                 # (B·cams) × ch × h × w
            f = f.flatten(2).transpose(1, 2)                     # (B·cams) × cells × ch
            f = self.img_proj(f).view(B, len(cfg.cameras), -1, cfg.d_model)
            f = f + self.cam_emb.weight[None, :, None, :] + self.type_emb.weight[0]
            toks.append(f.flatten(1, 2))
        toks.append((self.proprio((qpos - self.q_mean) / self.q_std) + self.type_emb.weight[1])[:, None])
        toks.append((self.task_emb(task) + self.type_emb.weight[2])[:, None])
        toks.append((self.s_emb(self.s_features(s)) + self.type_emb.weight[3])[:, None])
        toks.append((self.queries + self.type_emb.weight[4])[None].expand(B, -1, -1))
        h = self.norm(self.encoder(torch.cat(toks, 1)))[:, -cfg.K:]   # B × K × d
        logits = [hd(h).float() for hd in self.heads_sp] + [hd(h).float() for hd in self.heads_te]
        with torch.no_grad():
            if codes is None:
                codes = self.argmax_codes(logits, len(cfg.sp_levels))
            zs, zt = stage1.latents_of(*codes)
            base = stage1.decode_latents(zs, zt).float()
            if cfg.anchor:
                # the codes' motion, from where the arm is: a chunk whose first frame is off the
                # observed pose is a jump the arm cannot make (and, predicted from slightly wrong
                # codes, a jump toward the chunk's average pose)
                base = base - base[:, :1] + stage1.norm_a(qpos.float())[:, None]
        return logits, self.offset_of(h.float(), zs.float(), zt.float(), base), base

    def offset_of(self, h, zq_sp, zq_te, base):
        """The continuous correction B × T × J (normalised units) of the chunk `base` (B × T × J,
        normalised) that codes with latents zq_sp, zq_te (B × K × D) decode to: one J-vector per
        position, upsampled to T frames as ψ upsamples the latent (linear interpolation)."""
        cfg, B = self.cfg, h.shape[0]
        pad = self.frames * cfg.K - cfg.T
        b = torch.cat([base, base[:, -1:].expand(-1, pad, -1)], 1) if pad else base
        b = b.reshape(B, cfg.K, self.frames, cfg.J).mean(2)
        o = self.offset(torch.cat([h, zq_sp, zq_te, b], -1))
        return F.interpolate(o.transpose(1, 2), scale_factor=self.frames, mode="linear",
                             align_corners=False)[:, :, :cfg.T].transpose(1, 2)

    def loss(self, logits, offset, codes_sp, codes_te, offset_target):
        """Eq. (5): mean CE over the K·(L_sp + L_te) heads + L1 offset, weighted w_ce and
        w_offset (the paper: equal)."""
        targets = [codes_sp[:, :, l] for l in range(codes_sp.shape[2])] + \
                  [codes_te[:, :, l] for l in range(codes_te.shape[2])]
        ce = torch.stack([F.cross_entropy(lg.flatten(0, 1), tg.flatten()) for lg, tg in zip(logits, targets)]).mean()
        l1 = (offset - offset_target).abs().mean()
        return self.cfg.w_ce * ce + self.cfg.w_offset * l1, dict(ce=ce, offset=l1)

    @staticmethod
    def argmax_codes(logits, n_sp):
        """Predicted codes: the argmax of every head → (B × K × L_sp, B × K × L_te)."""
        codes = [lg.argmax(-1) for lg in logits]
        return torch.stack(codes[:n_sp], -1), torch.stack(codes[n_sp:], -1)


@torch.no_grad()
def codebook_checksum(stage1):
    """One number that differs when any codebook entry or EMA count differs (for DDP checks)."""
    total = torch.zeros((), dtype=torch.float64)
    for rvq in (stage1.rvq_sp, stage1.rvq_te):
        for l, e in enumerate(rvq.codebooks):
            w = torch.arange(1, e.numel() + 1, dtype=torch.float64).view_as(e)
            total += (e.double() * w).sum() + (rvq.counts(l).double() * (l + 1)).sum()
    return float(total)
