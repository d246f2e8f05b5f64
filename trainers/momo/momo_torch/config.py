"""The MoMo model's configuration: every field with its default (the paper's sizes), and the
presets (`paper`, and `cpu`, the one the pipelines train). `momo.toml` and `momo-paper.toml` list
the same fields for momo-data's trainer spec (a test keeps them equal).
"""
from __future__ import annotations

from dataclasses import dataclass, field, asdict, fields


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
    decoder_lowpass: int = 0         # ψ's output (and the offset) projected onto the chunk's
                                     # lowest n DCT-II frequencies (0: all T). The convs decode
                                     # chunks with 4× the demonstrations' frame-to-frame jitter;
                                     # n = 16 of T = 100 halves the executed jitter at
                                     # --query-every 10, but querying every frame removes it
                                     # anyway, so the presets leave it off (BENCHMARKS.md,
                                     # issue 35, step W)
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
    image_pos: bool = True           # a learned embedding of each camera token's feature-map cell
                                     # (ACT adds a 2D sine one): without it the transformer sees
                                     # the cells as a bag and cannot tell where the object is
                                     # (runs saved before it load with it off)
    velocity: bool = False           # a proprioception token of the joint velocities, as the
                                     # rollout measures them ((qpos[t] − qpos[t−1]) · fps): where
                                     # a task passes one pose going and coming back (look,
                                     # highfive), the pose alone cannot say which way to go
    proprio_dropout: float = 0.0     # Stage 2 training: the fraction of samples whose qpos (and
                                     # velocity) tokens are replaced by a learned "unknown" token,
                                     # so the image has to carry where the scene's object is
    keypoints: int = 0               # a spatial-softmax keypoint token a camera with this many
                                     # keypoints (robomimic's image head), read from the
                                     # backbone's stem; 0: none
    elapsed: bool = False            # a token of the time since the episode began (frame / fps,
                                     # as the rollout's observation carries it): where a task rests
                                     # at one pose twice with one image (highfive raises the hand
                                     # before and after the high five), nothing else says which
                                     # way the task goes on
    qpos_range: bool = False         # a proprioception token of each joint's minimum and maximum
                                     # over the episode so far: where the arm has been, whatever
                                     # its pace (a pose the task passes twice, at rest, is told
                                     # apart without the time, which also encodes the pace)
    image_aux: float = 0.0           # Stage 2 training: the weight of an auxiliary L1 on the
                                     # chunk's pose at each of its K positions predicted from the
                                     # keypoints, the task and s alone (no proprioception), so the
                                     # keypoints learn where the scene's object is (needs
                                     # keypoints); 0: none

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
        if not 0 <= self.decoder_lowpass <= self.T:
            raise ValueError(f"decoder_lowpass = {self.decoder_lowpass}: expected 0 (off) up to T = {self.T} "
                             f"DCT frequencies of the chunk")
        if self.offset_target not in ("predicted", "true"):
            raise ValueError(f"offset_target {self.offset_target!r}: expected predicted or true")
        if self.image_aux and not (self.keypoints and self.cameras):
            raise ValueError(f"image_aux = {self.image_aux} reads the keypoints: set keypoints > 0 "
                             f"(and train with a camera)")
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
    # success from 75 to 91 of 360; the velocity token took it from 108 to 152, look's first
    # successes, and dropping the proprioception from 30 % of the samples gave 156 with
    # rho(speed) <= -0.85 on every task; keypoints with the image-only auxiliary head and the
    # time token took it to 292, highfive's first, though rho(speed) weakened to -0.47 .. -0.94:
    # BENCHMARKS.md, issue 35, steps Q-T).
    "cpu": dict(D=64, te_hidden=256, sp_levels=[16, 64, 64, 64], te_levels=[64, 64, 64, 64],
                dead_threshold=1.0, steps=1000, d_model=128, layers=2, heads=4, backbone="small",
                s2_steps=5000, s2_lr=1e-3, lr=1e-3, w_offset=10.0, velocity=True,
                proprio_dropout=0.3, keypoints=32, image_aux=1.0, elapsed=True),
}
