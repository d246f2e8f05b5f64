"""Eq. (2): residual vector quantization with EMA codebooks and a deferred update, and the k-means
that initialises each level (no public RVQ library fits the paper's quantizer:
shared/reference/model.md).
"""
from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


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
