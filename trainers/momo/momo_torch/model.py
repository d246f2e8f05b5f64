"""MoMo (Hu et al., "Dial Motion Mode in Robot Manipulation with Spatiotemporal Action
Tokenization"): the Stage 1 spatiotemporal action tokenizer and the Stage 2 behaviour
transformer (the configuration is config.py, the residual VQ quantize.py). Equation numbers are the paper's (shared/reference/momo-paper.tex).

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

import torch
import torch.nn as nn
import torch.nn.functional as F

from .quantize import ResidualVQ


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


def lowpass_matrix(cfg):
    """The orthogonal projection (T × T, symmetric) onto the lowest `cfg.decoder_lowpass` DCT-II
    basis vectors of a T-frame chunk, or None when the option is off: what ψ's output and the
    offset pass through, so every chunk the model gives is a sum of that many slow cosines."""
    if not cfg.decoder_lowpass:
        return None
    basis = dct_matrix(cfg.T + 1, cfg.decoder_lowpass, "ortho")     # n × T, orthonormal rows
    return basis.t() @ basis


def delta_dct(actions, M):
    """DCT of joint deltas of N × T × J actions → N × C × J (coefficient-major, as features.hdf5)."""
    d = actions[:, 1:, :] - actions[:, :-1, :]
    return torch.einsum("ct,ntj->ncj", M, d)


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
        # not saved, so runs from before the option load unchanged
        self.register_buffer("lowpass", lowpass_matrix(cfg), persistent=False)

    def forward(self, z):                       # B × K × D → B × T × J
        x = self.pre(z.transpose(1, 2))
        # smooth: every nonlinearity at K resolution, so between two positions the output is a
        # fixed linear filter of an interpolation (residual blocks after the upsampling decoded
        # their own codes with 5× the demonstrations' frame-to-frame jitter)
        x = self.out(self.up(self.post(x)) if self.smooth else self.post(self.up(x)))
        x = x[:, :, :self.T]
        if self.lowpass is not None:
            # every chunk ψ can decode is a sum of n slow cosines: the frame-to-frame jitter
            # the convs add cannot reach the arm (BENCHMARKS.md, issue 35, step W)
            x = x @ self.lowpass.to(x.dtype)
        return x.transpose(1, 2)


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
    """The CPU preset's image backbone: four stride-2 convs → a 4 × 4 feature map; `stem` runs
    the first two (the 1/4-resolution map the keypoints read), `rest` the others."""

    def __init__(self, out=128):
        super().__init__()
        chans = [3, 32, 64, 96, out]
        layers = []
        for i in range(4):
            layers += [nn.Conv2d(chans[i], chans[i + 1], 3, stride=2, padding=1), nn.GroupNorm(1, chans[i + 1]), nn.GELU()]
        self.net = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(4))
        self.channels, self.stem_channels, self.cells = out, chans[2], 16

    def stem(self, x):
        return self.net[:6](x)

    def rest(self, x):
        return self.net[6:](x)

    def forward(self, x):
        return self.net(x)


class ResNetBody(nn.Sequential):
    """A ResNet's layers up to its pooling, then a pool to 3 × 4 cells; `stem` runs to layer2
    (1/8 resolution, the map the keypoints read), `rest` the others."""

    def stem(self, x):
        return self[:6](x)

    def rest(self, x):
        return self[6:](x)


def resnet34_backbone(weights_file=""):
    """torchvision's ResNet-34 without its pooling and head (512-channel map); random init
    unless a local state-dict file is given (pretrained weights cannot be downloaded here)."""
    import torchvision
    m = torchvision.models.resnet34(weights=None)
    if weights_file:
        m.load_state_dict(torch.load(weights_file, map_location="cpu"))
    body = ResNetBody(*list(m.children())[:-2], nn.AdaptiveAvgPool2d((3, 4)))
    body.channels, body.stem_channels, body.cells = 512, 128, 12
    return body


class SpatialSoftmax(nn.Module):
    """Keypoints (robomimic's and Diffusion Policy's image head, after Levine et al. 2016): a
    1 × 1 conv to n maps, a softmax over each map's cells with a learned temperature, and each
    map's expected (x, y) in [−1, 1] → B × n × 2. Where the object is comes out as a number
    that moves with it (a cell token only says which of 16 cells it fell in)."""

    def __init__(self, channels, n):
        super().__init__()
        self.proj = nn.Conv2d(channels, n, 1)
        self.log_temp = nn.Parameter(torch.zeros(()))

    def forward(self, f):
        B, _, h, w = f.shape
        a = torch.softmax(self.proj(f).flatten(2) / self.log_temp.exp(), -1)   # B × n × h·w
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, h, device=f.device),
                                torch.linspace(-1, 1, w, device=f.device), indexing="ij")
        return torch.stack([(a * xs.reshape(-1)).sum(-1), (a * ys.reshape(-1)).sum(-1)], -1)


# seconds: the span the time token's features cover (longer than every episode's horizon;
# later times read as its end)
ELAPSED_SPAN = 30.0


class Policy(nn.Module):
    """Stage 2 (§III-D, Fig. 3b): a transformer encoder over one token per camera feature-map
    cell (with its camera's and, `image_pos`, its cell's embedding; with `keypoints`, one more
    token a camera), the proprioception at the chunk's start (with `velocity`, a token of the
    joint velocities; with `qpos_range`, one of each joint's range so far; with `elapsed`, one
    of the time since the episode began), a task embedding, an embedding of s, and K query
    tokens; at each
    query position one classification head per level of both stacks and an offset head: one
    J-vector of the continuous correction per position, upsampled to T frames as ψ upsamples
    the latent (linear interpolation), so the correction is as smooth as the decoder's output
    (a head of T/K independent frames per position added white noise frame to frame). With
    `image_aux`, an auxiliary head reads the keypoints, task and s alone (training only). The
    time, range and auxiliary head are this project's, not the paper's (BENCHMARKS.md, issue
    35, steps Q–U)."""

    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        if cfg.cameras:
            self.backbone = (SmallCNN() if cfg.backbone == "small"
                             else resnet34_backbone(cfg.backbone_weights))
            self.img_proj = nn.Linear(self.backbone.channels, d)
            self.cam_emb = nn.Embedding(len(cfg.cameras), d)
            if cfg.image_pos:
                # where in the image a feature is: the object's place sets the waist and the
                # reach of every task, and without it the transformer reads the cells as a bag
                # (BENCHMARKS.md, issue 35, step L)
                self.cell_emb = nn.Parameter(torch.randn(self.backbone.cells, d) * 0.02)
            if cfg.keypoints:
                # one more token a camera: its keypoints' coordinates
                self.keypoints = SpatialSoftmax(self.backbone.stem_channels, cfg.keypoints)
                self.kp_proj = nn.Linear(2 * cfg.keypoints, d)
                if cfg.image_aux:
                    # the auxiliary head: the chunk's K poses from the keypoints, task and s
                    n_in = 2 * cfg.keypoints * len(cfg.cameras) + max(len(cfg.tasks), 1) + 5
                    self.aux_head = nn.Sequential(nn.Linear(n_in, d), nn.GELU(), nn.Linear(d, cfg.K * cfg.J))
        self.proprio = nn.Linear(cfg.J, d)
        if cfg.velocity:
            self.vel_proj = nn.Linear(cfg.J, d)
            self.register_buffer("v_std", torch.ones(cfg.J))
        if cfg.qpos_range:
            self.range_proj = nn.Linear(2 * cfg.J, d)
        if cfg.proprio_dropout:
            # qpos, velocity (and with qpos_range, the range)
            self.unknown = nn.Parameter(torch.randn(2 + int(cfg.qpos_range), d) * 0.02)
        if cfg.elapsed:
            self.time_emb = nn.Sequential(nn.Linear(5, d), nn.GELU(), nn.Linear(d, d))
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
        # the offset's upsampling bends at every knot; with decoder_lowpass it passes through
        # ψ's projection too, so base + offset stays in the slow band
        self.register_buffer("lowpass", lowpass_matrix(cfg), persistent=False)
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

    def forward(self, images, qpos, task, s, stage1, codes=None, qvel=None, aux=False, elapsed=None,
                qrange=None):
        """images: B × cams × 3 × H × W uint8 (or None), qpos B × J, task B (int), s B, qvel B × J
        (with `velocity`: the joint velocities, see `data.velocity_of`), elapsed B (with
        `elapsed`: seconds since the episode began at the chunk's first frame), qrange B × 2 × J
        (with `qpos_range`: each joint's minimum and maximum qpos so far); stage1 the
        frozen tokenizer (not a submodule) that decodes the codes the offset corrects: `codes`
        (codes_sp, codes_te) when given, else the predicted ones (argmax of every head); with
        `anchor`, the decoded chunk is moved to start at qpos.
        Returns logits per level ([B × K × n] for sp, then te), the offset B × T × J and the
        decoded base B × T × J (both normalised; the chunk is base + offset); with `aux` (and
        `image_aux`), a fourth: the auxiliary head's K poses B × K × J (normalised)."""
        cfg = self.cfg
        B = qpos.shape[0]
        toks = []
        if cfg.cameras:
            x = images.flatten(0, 1).float() / 255.0
            stem = self.backbone.stem(x)
            f = self.backbone.rest(stem)                         # (B·cams) × ch × h × w
            f = f.flatten(2).transpose(1, 2)                     # (B·cams) × cells × ch
            f = self.img_proj(f).view(B, len(cfg.cameras), -1, cfg.d_model)
            if cfg.image_pos:
                f = f + self.cell_emb
            if cfg.keypoints:
                xy = self.keypoints(stem).view(B, -1)              # B × (cams · n · 2)
                kp = self.kp_proj(xy.view(B * len(cfg.cameras), -1)).view(B, len(cfg.cameras), 1, cfg.d_model)
                f = torch.cat([f, kp], 2)
            f = f + self.cam_emb.weight[None, :, None, :] + self.type_emb.weight[0]
            toks.append(f.flatten(1, 2))
        prop = [self.proprio((qpos - self.q_mean) / self.q_std)]
        if cfg.velocity:
            if qvel is None:
                raise ValueError("this policy reads the joint velocities (velocity = true): pass qvel")
            prop.append(self.vel_proj(qvel / self.v_std))
        if cfg.qpos_range:
            if qrange is None:
                raise ValueError("this policy reads the qpos range so far (qpos_range = true): pass qrange")
            prop.append(self.range_proj(((qrange - self.q_mean) / self.q_std).flatten(1)))
        if self.training and cfg.proprio_dropout:
            # where the arm is and how it moves predict most of the next chunk; dropping them
            # from some samples leaves the image to tell where the object is, which only it can
            # at the start, when the arm rests in the same pose in every scene
            drop = torch.rand(B, 1, device=qpos.device) < cfg.proprio_dropout
            prop = [torch.where(drop, self.unknown[i], p) for i, p in enumerate(prop)]
        if cfg.elapsed:
            if elapsed is None:
                raise ValueError("this policy reads the time since the episode began (elapsed = true): pass elapsed")
            prop.append(self.time_emb(self.s_features((elapsed.float() / ELAPSED_SPAN).clamp(0, 1))))
        toks += [(p + self.type_emb.weight[1])[:, None] for p in prop]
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
        out = logits, self.offset_of(h.float(), zs.float(), zt.float(), base), base
        if aux and cfg.image_aux:
            onehot = F.one_hot(task, max(len(cfg.tasks), 1)).to(xy.dtype)
            pred = self.aux_head(torch.cat([xy, onehot, self.s_features(s).to(xy.dtype)], 1))
            out = out + (pred.float().view(B, cfg.K, cfg.J),)
        return out

    def position_poses(self, a):
        """The mean pose over each of the K positions' frames of chunks a (B × T × J, the end
        padded with its last frame as `offset_of` pads): the auxiliary head's target."""
        cfg, B = self.cfg, a.shape[0]
        pad = self.frames * cfg.K - cfg.T
        a = torch.cat([a, a[:, -1:].expand(-1, pad, -1)], 1) if pad else a
        return a.reshape(B, cfg.K, self.frames, cfg.J).mean(2)

    def offset_of(self, h, zq_sp, zq_te, base):
        """The continuous correction B × T × J (normalised units) of the chunk `base` (B × T × J,
        normalised) that codes with latents zq_sp, zq_te (B × K × D) decode to: one J-vector per
        position, upsampled to T frames as ψ upsamples the latent (linear interpolation), then
        with decoder_lowpass projected as ψ's output is."""
        cfg, B = self.cfg, h.shape[0]
        pad = self.frames * cfg.K - cfg.T
        b = torch.cat([base, base[:, -1:].expand(-1, pad, -1)], 1) if pad else base
        b = b.reshape(B, cfg.K, self.frames, cfg.J).mean(2)
        o = self.offset(torch.cat([h, zq_sp, zq_te, b], -1))
        o = F.interpolate(o.transpose(1, 2), scale_factor=self.frames, mode="linear",
                          align_corners=False)[:, :, :cfg.T]
        return (o if self.lowpass is None else o @ self.lowpass.to(o.dtype)).transpose(1, 2)

    def loss(self, logits, offset, codes_sp, codes_te, offset_target, aux=None, actions=None):
        """Eq. (5): mean CE over the K·(L_sp + L_te) heads + L1 offset, weighted w_ce and
        w_offset (the paper: equal); with `aux` (forward's fourth output), + image_aux × the L1
        of the auxiliary head against the position poses of `actions` (B × T × J, normalised)."""
        targets = [codes_sp[:, :, l] for l in range(codes_sp.shape[2])] + \
                  [codes_te[:, :, l] for l in range(codes_te.shape[2])]
        ce = torch.stack([F.cross_entropy(lg.flatten(0, 1), tg.flatten()) for lg, tg in zip(logits, targets)]).mean()
        l1 = (offset - offset_target).abs().mean()
        total, terms = self.cfg.w_ce * ce + self.cfg.w_offset * l1, dict(ce=ce, offset=l1)
        if aux is not None:
            # the scene's object sets where every chunk goes; this term's gradient reaches the
            # backbone through the keypoints alone (BENCHMARKS.md, issue 35, step Q)
            terms["image_aux"] = (aux - self.position_poses(actions)).abs().mean()
            total = total + self.cfg.image_aux * terms["image_aux"]
        return total, terms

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
