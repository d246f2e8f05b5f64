"""The MoMo model's pieces against their definitions: the residual VQ against a numpy
reference (indices, residual chain, the deferred EMA formula, dead-code replacement), where
gradients go (contrastive → temporal codebooks, straight-through → encoders), every term of
eq. (4) finite and non-zero, the swap decode's inputs, the DCT of eq. (1) against `features`,
Stage 2's loss (eq. (5)), and the two bundled specs against the presets."""
import tomllib
from dataclasses import fields
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from momo_torch import model as M
from momo_torch.config import MomoConfig, PRESETS
from momo_torch.model import Stage1, Policy
from momo_torch.quantize import ResidualVQ
from momo_torch.train import RUN_PARAMS

torch.set_num_threads(1)


def fixed_rvq(sizes=(4, 3), dim=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    q = ResidualVQ(dim, sizes, decay=0.9, eps=1e-5, dead_threshold=0.5)
    for e in q.codebooks:
        e.data.copy_(torch.randn(e.shape, generator=g))
    for l, n in enumerate(sizes):
        q.counts(l).fill_(3.0)
    q.initted.fill_(True)
    return q


def numpy_rvq(x, books):
    r, codes, resid = x.copy(), [], []
    for e in books:
        resid.append(r.copy())
        i = ((r[:, None, :] - e[None]) ** 2).sum(-1).argmin(1)
        codes.append(i)
        r = r - e[i]
    return np.stack(codes, 1), resid


def test_rvq_indices_and_residual_chain_equal_a_numpy_reference():
    q = fixed_rvq()
    x = torch.randn(50, 2, generator=torch.Generator().manual_seed(1))
    out = q.eval()(x)
    books = [e.detach().numpy().astype(np.float64) for e in q.codebooks]
    codes, resid = numpy_rvq(x.numpy().astype(np.float64), books)
    assert (out["codes"].numpy() == codes).all()
    for a, b in zip(out["residuals"], resid):
        assert np.allclose(a.detach().numpy(), b, atol=1e-6)
    assert np.allclose(out["q"].detach().numpy(), sum(books[l][codes[:, l]] for l in range(2)), atol=1e-6)
    # lookup() of the codes is the same sum
    assert torch.allclose(q.lookup(out["codes"]), out["q"], atol=1e-6)


def test_forward_never_changes_a_codebook_and_update_applies_the_ema_formula():
    q = fixed_rvq().train()
    x = torch.randn(60, 2, generator=torch.Generator().manual_seed(2))
    before = [e.detach().clone() for e in q.codebooks]
    counts = [q.counts(l).clone() for l in range(2)]
    out = q(x)
    out = q(x)                       # twice: still nothing applied
    for e, b in zip(q.codebooks, before):
        assert torch.equal(e.detach(), b)
    # expected, from the cached statistics of the last forward (numpy)
    codes = out["codes"].numpy()
    exp_e, exp_n = [], []
    for l in range(2):
        e = before[l].numpy().astype(np.float64)
        r = out["residuals"][l].detach().numpy().astype(np.float64)
        n_i = np.bincount(codes[:, l], minlength=e.shape[0]).astype(np.float64)
        s_i = np.zeros_like(e)
        np.add.at(s_i, codes[:, l], r)
        N = counts[l].numpy().astype(np.float64)
        lap = lambda c: (c + 1e-5) / (c.sum() + len(c) * 1e-5) * c.sum()
        old = lap(N)
        N = 0.9 * N + 0.1 * n_i
        new = lap(N)
        exp_e.append((0.9 * old[:, None] * e + 0.1 * s_i) / new[:, None])
        exp_n.append(N)
    q.update()
    for l in range(2):
        got = q.codebooks[l].detach().numpy()
        alive = exp_n[l] >= 0.5
        assert np.allclose(got[alive], exp_e[l][alive], atol=1e-5)
        assert np.allclose(q.counts(l).numpy()[alive], exp_n[l][alive], atol=1e-5)
        assert not np.allclose(got, before[l].numpy())
    q.update()                       # the cache is used once
    assert np.allclose(q.codebooks[0].detach().numpy()[exp_n[0] >= 0.5], exp_e[0][exp_n[0] >= 0.5], atol=1e-5)


def test_a_dead_code_is_replaced_and_its_statistics_reset():
    q = fixed_rvq(sizes=(4,))
    with torch.no_grad():
        q.codebooks[0].data[3] = torch.tensor([100.0, 100.0])     # never the nearest
        q.counts(0)[3] = 0.52                                      # 0.9 × 0.52 < 0.5: dead after one step
    x = torch.randn(40, 2, generator=torch.Generator().manual_seed(3))
    q.train()(x)
    q.update()
    e = q.codebooks[0].detach()
    assert (e[3] - torch.tensor([100.0, 100.0])).abs().min() > 50       # replaced
    assert any(torch.allclose(e[3], v) for v in x)                       # by a batch vector
    assert float(q.counts(0)[3]) == pytest.approx(0.5)                   # statistics reset


def small_cfg(**kw):
    c = dict(T=20, J=3, C=5, K=4, D=8, te_hidden=16, sp_levels=[4, 6], te_levels=[5, 5], enc_blocks=1,
             batch=8, tasks=["a", "b"], kmeans_iters=2, dead_threshold=0.0)
    c.update(kw)
    return MomoConfig(**c).check()


def batch(cfg, n=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    t = torch.linspace(0, 1, cfg.T)[None, :, None]
    speed = torch.where(torch.arange(n) % 2 == 0, 1.0, 3.0)[:, None, None]
    a = torch.sin(speed * 6 * t + torch.randn(n, 1, cfg.J, generator=g)) + 0.05 * torch.randn(n, cfg.T, cfg.J, generator=g)
    d = M.delta_dct(a.double(), M.dct_matrix(cfg.T, cfg.C, dtype=torch.float64)).float()
    modes = (torch.arange(n) % 2).long()
    return a, d, modes


def model_and_batch(**kw):
    torch.manual_seed(0)
    cfg = small_cfg(**kw)
    m = Stage1(cfg)
    a, d, modes = batch(cfg)
    m.set_stats(a, d)
    m.train()
    m(a, d, modes, None, 0.0)          # k-means init on the first batch
    return m, a, d, modes


def test_every_loss_term_is_finite_and_non_zero():
    m, a, d, modes = model_and_batch()
    pairs = torch.tensor([[0, 1], [2, 3], [5, 4]])
    total, t = m(a, d, modes, pairs, 0.5)
    assert set(t) == {"recon", "dct", "swap_task", "swap_mode", "con", "mi", "mi_confusion", "commit"}
    for k, v in t.items():
        assert torch.isfinite(v) and float(v.detach()) != 0.0, (k, v)
    assert torch.isfinite(total)


def grads_of(m, loss):
    m.zero_grad()
    loss.backward(retain_graph=True)
    return {n: (p.grad.abs().sum().item() if p.grad is not None else 0.0) for n, p in m.named_parameters()}


def test_contrastive_gradient_reaches_temporal_codebooks_and_straight_through_reaches_encoders():
    m, a, d, modes = model_and_batch()
    _, t = m(a, d, modes, None, 0.0)
    g = grads_of(m, t["con"])
    # the residual chain carries the contrastive gradient to the earlier temporal levels' entries
    assert g["rvq_te.codebooks.0"] > 0
    assert g["enc_te.mlp.0.weight"] > 0
    assert g["rvq_sp.codebooks.0"] == 0          # nothing of the spatial stack
    _, t = m(a, d, modes, None, 0.0)
    g = grads_of(m, t["recon"])
    assert g["enc_sp.inp.weight"] > 0 and g["enc_te.mlp.0.weight"] > 0     # straight-through
    assert g["rvq_sp.codebooks.0"] == 0 and g["rvq_te.codebooks.0"] == 0   # not the codebooks
    # the adversary: its classifier learns from a detached z_sp; the encoder only through
    # the confusion term
    _, t = m(a, d, modes, None, 1.0)
    g = grads_of(m, t["mi"])
    assert g["mode_clf.0.weight"] > 0 and g["enc_sp.inp.weight"] == 0
    _, t = m(a, d, modes, None, 1.0)
    g = grads_of(m, t["mi_confusion"])
    assert g["enc_sp.inp.weight"] > 0 and g["mode_clf.0.weight"] == 0


def test_the_swap_decode_takes_the_bases_spatial_and_the_donors_temporal_codes(monkeypatch):
    m, a, d, modes = model_and_batch()
    m.eval()
    seen = []
    real = m.decode_latents
    monkeypatch.setattr(m, "decode_latents", lambda zs, zt: (seen.append((zs.detach(), zt.detach())), real(zs, zt))[1])
    q = m.quantize(a, d)
    assert not torch.equal(q["zq_sp"][0], q["zq_sp"][1]) and not torch.equal(q["zq_te"][0], q["zq_te"][1])
    m(a, d, modes, torch.tensor([[0, 1]]), 0.0)
    zs, zt = seen[1]                                   # [0] is the reconstruction
    assert torch.equal(zs[0], q["zq_sp"][0]) and torch.equal(zt[0], q["zq_te"][1])
    # and decoding the codes that way gives the same chunk
    K = m.cfg.K
    cs, ct = q["sp"]["codes"].view(8, K, -1), q["te"]["codes"].view(8, K, -1)
    mixed = m.decode_codes(cs[[0]], ct[[1]])
    assert torch.allclose(m.norm_a(mixed), real(q["zq_sp"][[0]], q["zq_te"][[1]]), atol=1e-5)


def test_removing_a_term_changes_what_the_encoders_learn():
    """Each weighted term reaches the parameters it is meant to train (so a zero weight is a
    different model): the swap terms the decoder and both encoders, the DCT head."""
    m, a, d, modes = model_and_batch()
    pairs = torch.tensor([[0, 1], [2, 3]])
    for term, params in (("swap_task", ["dec.out.weight", "enc_sp.inp.weight", "enc_te.mlp.0.weight"]),
                         ("swap_mode", ["dec.out.weight", "enc_te.mlp.0.weight"]),
                         ("dct", ["dct_head.1.weight", "enc_te.mlp.0.weight"])):
        _, t = m(a, d, modes, pairs, 0.0)
        g = grads_of(m, t[term])
        for p in params:
            assert g[p] > 0, (term, p)


def test_stage2_loss_is_mean_ce_over_every_head_plus_l1_offset():
    cfg = small_cfg(cameras=["cam"], image_hw=[16, 16], backbone="small", d_model=16, heads=2, layers=1)
    torch.manual_seed(0)
    pol, s1 = Policy(cfg), Stage1(cfg).eval()
    B = 3
    imgs = torch.randint(0, 255, (B, 1, 3, 16, 16), dtype=torch.uint8)
    qpos = torch.randn(B, 3)
    logits, off, base = pol(imgs, qpos, torch.tensor([0, 1, 0]), torch.tensor([0.1, 0.5, 0.9]), s1)
    assert len(logits) == 4 and [lg.shape[-1] for lg in logits] == [4, 6, 5, 5]
    assert all(lg.shape[:2] == (B, cfg.K) for lg in logits) and off.shape == base.shape == (B, cfg.T, cfg.J)

    def anchored(d):
        return d - d[:, :1] + s1.norm_a(qpos)[:, None]
    # the base is what the predicted codes decode to, moved to start at the observed qpos
    assert torch.allclose(base, anchored(s1.decode_codes_normalised(*Policy.argmax_codes(logits, 2))), atol=1e-5)
    assert torch.allclose(base[:, 0], s1.norm_a(qpos), atol=1e-5)
    csp = torch.stack([torch.randint(0, n, (B, cfg.K)) for n in cfg.sp_levels], -1)
    cte = torch.stack([torch.randint(0, n, (B, cfg.K)) for n in cfg.te_levels], -1)
    target = torch.randn(B, cfg.T, cfg.J)
    loss, t = pol.loss(logits, off, csp, cte, target)
    tg = [csp[..., 0], csp[..., 1], cte[..., 0], cte[..., 1]]
    ce = np.mean([torch.nn.functional.cross_entropy(lg.reshape(-1, lg.shape[-1]), y.reshape(-1)).item()
                  for lg, y in zip(logits, tg)])
    assert float(t["ce"].detach()) == pytest.approx(ce, rel=1e-5)
    assert float(loss.detach()) == pytest.approx(ce + (off - target).abs().mean().item(), rel=1e-5)
    # given codes, the base is theirs
    _, _, given = pol(imgs, qpos, torch.tensor([0, 1, 0]), torch.tensor([0.1, 0.5, 0.9]), s1, (csp, cte))
    assert torch.allclose(given, anchored(s1.decode_codes_normalised(csp, cte)), atol=1e-5)
    # s changes the prediction
    l2, _, _ = pol.eval()(imgs, torch.zeros(B, 3), torch.tensor([0, 0, 0]), torch.tensor([0.9, 0.9, 0.9]), s1)
    l1, _, _ = pol(imgs, torch.zeros(B, 3), torch.tensor([0, 0, 0]), torch.tensor([0.1, 0.1, 0.1]), s1)
    assert not torch.allclose(l1[0], l2[0])


def test_the_offset_is_as_smooth_as_the_decoder_upsamples():
    """One J-vector per position, linearly interpolated: within a position's frames the
    correction changes at a constant rate (second differences zero), so it adds no
    frame-to-frame noise — a head of T/K independent frames per position did."""
    cfg = small_cfg(d_model=16, heads=2, layers=1, T=40, K=8)
    torch.manual_seed(1)
    pol, s1 = Policy(cfg), Stage1(cfg).eval()
    _, off, _ = pol(None, torch.randn(4, 3), torch.tensor([0, 1, 0, 1]), torch.rand(4), s1)
    acc = (off[:, 2:] - 2 * off[:, 1:-1] + off[:, :-2]).abs()
    # away from the knots (every 5 frames, offset by half a position) the second difference is 0
    kinks = acc.amax((0, 2)) > 1e-5
    assert kinks.sum() <= cfg.K + 1, kinks


def test_stage2_overfits_one_batch():
    """Eq. (5) is driven down on one batch: the heads learn its codes (CE near 0) and the offset
    learns the correction its decoded codes need (the chunk base + offset much nearer the target
    than the base alone)."""
    # 5 frames a position, as the CPU preset (T = 100, K = 20): the offset's resolution
    kw = dict(cameras=["cam"], image_hw=[16, 16], backbone="small", d_model=32, heads=2, layers=1, dropout=0.0,
              T=40, K=8)
    m, a, d, modes = model_and_batch(**kw)
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    for _ in range(150):                      # a Stage 1 that reconstructs the batch roughly
        loss, _ = m(a, d, modes, None, 0.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        m.update()
    m.eval()
    with torch.no_grad():
        q = m.quantize(a, d)
    B, cfg = a.shape[0], m.cfg
    csp, cte = q["sp"]["codes"].view(B, cfg.K, -1), q["te"]["codes"].view(B, cfg.K, -1)
    torch.manual_seed(0)
    pol = Policy(cfg)
    imgs = torch.randint(0, 255, (B, 1, 3, 16, 16), dtype=torch.uint8, generator=torch.Generator().manual_seed(3))
    qpos, task, s = a[:, 0], torch.arange(B) % 2, torch.where(torch.arange(B) % 2 == 0, 0.1, 0.9)
    opt = torch.optim.Adam(pol.parameters(), lr=3e-3)
    for _ in range(300):
        logits, off, base = pol(imgs, qpos, task, s, m)
        loss, t = pol.loss(logits, off, csp, cte, m.norm_a(a) - base)
        opt.zero_grad()
        loss.backward()
        opt.step()
    pol.eval()
    with torch.no_grad():
        logits, off, base = pol(imgs, qpos, task, s, m)
        _, t = pol.loss(logits, off, csp, cte, m.norm_a(a) - base)
        assert float(t["ce"]) < 0.05, t
        base_err = (m.norm_a(a) - base).abs().mean()
        assert float(t["offset"]) < 0.5 * float(base_err), (t, base_err)


def test_dct_equals_the_features_stage(small):
    with h5py.File(small / "features" / "features.hdf5", "r") as f:
        a, d = f["actions"][:200], f["dct"][:200]
        norm = f.attrs["dct_norm"]
    from momo_torch.data import dct_of
    got = dct_of(a, d.shape[1], norm.decode() if isinstance(norm, bytes) else str(norm))
    assert np.allclose(got, d, atol=1e-5, rtol=1e-5)
    # ortho scaling = the paper's × sqrt(1/N) for c = 0 and sqrt(2/N) otherwise (N = T − 1)
    o = dct_of(a[:3], d.shape[1], "ortho")
    n = a.shape[1] - 1
    assert np.allclose(o[:, 0], got[:3, 0] * np.sqrt(1 / n), atol=1e-6)
    assert np.allclose(o[:, 1:], got[:3, 1:] * np.sqrt(2 / n), atol=1e-6)


def test_kmeans_init_needs_a_vector_per_code():
    with pytest.raises(ValueError, match="k-means initialisation"):
        MomoConfig(batch=2, K=20).check()


@pytest.mark.parametrize("spec,preset", [("momo.toml", "cpu"), ("momo-paper.toml", "paper")])
def test_bundled_specs_are_the_presets(spec, preset):
    doc = tomllib.loads((Path(__file__).parents[1] / spec).read_text())
    want = MomoConfig(**PRESETS[preset])
    data = {"T", "J", "C", "dct_norm", "fps", "tasks", "cameras", "image_hw"}
    expect = {**RUN_PARAMS, **{f.name: getattr(want, f.name) for f in fields(MomoConfig) if f.name not in data}}
    assert doc["params"] == expect


def test_the_reconstruction_sees_frame_to_frame_jitter():
    """L_recon includes the L1 of the joint deltas (weight w_vel): the same decode costs more
    with it than with the position L1 alone, which let a jittery decoder go unpunished."""
    m, a, d, modes = model_and_batch()
    m.eval()
    _, t1 = m(a, d, modes, None, 0.0)
    m.cfg.w_vel = 0.0
    _, t0 = m(a, d, modes, None, 0.0)
    assert float(t1["recon"].detach()) > float(t0["recon"].detach()) > 0
    m.cfg.w_vel = 1.0


def test_the_smooth_decoder_is_a_fixed_filter_of_an_interpolation():
    """With smooth_decoder, every nonlinearity of ψ runs at K resolution: between
    two knots of the linear upsampling the output is linear in time (second differences zero
    away from the knots); with the residual blocks after the upsampling (the default layout)
    nearly every frame bends."""
    torch.manual_seed(0)
    z = torch.randn(3, 8, 8)
    bends = {}
    for smooth in (True, False):
        cfg = small_cfg(T=40, K=8, smooth_decoder=smooth)
        dec = M.Decoder(cfg).eval()
        with torch.no_grad():
            x = dec(z)
        acc = (x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]).abs().amax((0, 2))
        bends[smooth] = float((acc > 1e-5).float().mean())
    assert bends[True] <= 0.65 and bends[False] > 0.9, bends


def test_the_lowpass_decoder_decodes_only_slow_cosines():
    """With decoder_lowpass = n, every chunk ψ decodes has no energy above the chunk's n-th
    DCT-II frequency (the orthonormal DCT-II written out in numpy as the reference), its low band
    is the full decode's, and its frame-to-frame jitter falls; off, the decode has energy at
    every frequency. The projection is not saved: a state dict loads either way."""
    def dct(x, axis):
        n = x.shape[axis]
        k, t = np.arange(n)[:, None], np.arange(n)[None, :]
        basis = np.sqrt(2.0 / n) * np.cos(np.pi * k * (2 * t + 1) / (2 * n))
        basis[0] /= np.sqrt(2.0)
        return np.moveaxis(np.tensordot(basis, np.moveaxis(x, axis, 0), 1), 0, axis)
    torch.manual_seed(0)
    z = torch.randn(3, 8, 8)
    cfg = small_cfg(T=40, K=8)
    full = M.Decoder(cfg).eval()
    low = M.Decoder(small_cfg(T=40, K=8, decoder_lowpass=6)).eval()
    low.load_state_dict(full.state_dict())
    full.load_state_dict(low.state_dict())
    with torch.no_grad():
        xf, xl = full(z).double().numpy(), low(z).double().numpy()
    ef = np.abs(dct(xf, 1))
    el = np.abs(dct(xl, 1))
    assert el[:, 6:].max() < 1e-5 * el.max(), el[:, 6:].max()
    assert ef[:, 6:].max() > 1e-2 * ef.max()
    # the low band is the full decode's low band: a projection, not a re-weighting
    np.testing.assert_allclose(el[:, :6], ef[:, :6], rtol=1e-4, atol=1e-6)
    jitter = lambda x: np.abs(np.diff(x, 2, axis=1)).mean() / np.abs(np.diff(x, axis=1)).mean()
    assert jitter(xl) < 0.5 * jitter(xf)
    with pytest.raises(ValueError, match="decoder_lowpass = 41"):
        small_cfg(T=40, K=8, decoder_lowpass=41).check()


@pytest.mark.parametrize("image_pos", [True, False])
def test_where_a_feature_is_in_the_image_reaches_the_prediction(image_pos):
    """The camera tokens carry their feature-map cell: the same features at other cells give
    another prediction. Without the cell embedding the transformer (and so the prediction) is
    blind to a permutation of the cells: it sees a bag and cannot tell where the object is."""
    cfg = small_cfg(cameras=["cam"], image_hw=[16, 16], backbone="small", d_model=16, heads=2, layers=1,
                    dropout=0.0, image_pos=image_pos)
    torch.manual_seed(0)
    pol, s1 = Policy(cfg).eval(), Stage1(cfg).eval()
    feats = torch.randn(2, pol.backbone.channels, 4, 4)
    perm = torch.randperm(16, generator=torch.Generator().manual_seed(1))

    class Fixed(torch.nn.Module):
        def __init__(self, f):
            super().__init__()
            self.f = f

        def stem(self, x):
            return x

        def rest(self, x):
            return self.f

    imgs = torch.zeros(2, 1, 3, 16, 16, dtype=torch.uint8)
    args = (imgs, torch.zeros(2, 3), torch.tensor([0, 1]), torch.tensor([0.1, 0.9]), s1)
    with torch.no_grad():
        pol.backbone = Fixed(feats)
        lg, off, _ = pol(*args)
        pol.backbone = Fixed(feats.flatten(2)[:, :, perm].view_as(feats))
        lg2, off2, _ = pol(*args)
    same = torch.allclose(lg[0], lg2[0], atol=1e-5) and torch.allclose(off, off2, atol=1e-5)
    assert same != image_pos


def test_the_keypoints_are_where_the_maps_peak():
    """Spatial softmax: a map with one hot cell puts its keypoint at that cell's (x, y) in
    [−1, 1] once the temperature is low; the keypoint token moves the prediction."""
    ss = M.SpatialSoftmax(1, 1)
    with torch.no_grad():
        ss.proj.weight.fill_(1.0)
        ss.proj.bias.zero_()
        ss.log_temp.fill_(-5.0)
    f = torch.zeros(1, 1, 5, 9)
    f[0, 0, 1, 6] = 1.0
    x, y = ss(f)[0, 0].tolist()
    assert x == pytest.approx(-1 + 2 * 6 / 8, abs=1e-3) and y == pytest.approx(-1 + 2 * 1 / 4, abs=1e-3)
    cfg = small_cfg(cameras=["cam"], image_hw=[16, 16], backbone="small", d_model=16, heads=2, layers=1,
                    dropout=0.0, keypoints=4)
    torch.manual_seed(0)
    pol, s1 = Policy(cfg).eval(), Stage1(cfg).eval()
    imgs = torch.randint(0, 255, (2, 1, 3, 16, 16), dtype=torch.uint8, generator=torch.Generator().manual_seed(2))
    args = (imgs, torch.zeros(2, 3), torch.tensor([0, 1]), torch.tensor([0.1, 0.9]), s1)
    with torch.no_grad():
        lg, _, _ = pol(*args)
        pol.kp_proj.weight.add_(torch.randn(pol.kp_proj.weight.shape, generator=torch.Generator().manual_seed(3)))
        lg2, _, _ = pol(*args)
    assert not torch.allclose(lg[0], lg2[0])


def test_the_image_auxiliary_head_reads_only_the_keypoints_task_and_s():
    """`image_aux`: a fourth output, the chunk's K position poses from the keypoints, task and s.
    Its loss reaches the backbone's stem and the keypoints, never the transformer or the
    proprioception (so the image alone must say where the chunk goes), and its target is the
    mean pose of each position's frames."""
    with pytest.raises(ValueError, match="keypoints"):
        small_cfg(cameras=["cam"], image_hw=[16, 16], image_aux=1.0)
    cfg = small_cfg(cameras=["cam"], image_hw=[16, 16], backbone="small", d_model=16, heads=2, layers=1,
                    dropout=0.0, keypoints=4, image_aux=1.0)
    torch.manual_seed(0)
    pol, s1 = Policy(cfg), Stage1(cfg).eval()
    imgs = torch.randint(0, 255, (2, 1, 3, 16, 16), dtype=torch.uint8, generator=torch.Generator().manual_seed(2))
    args = (imgs, torch.zeros(2, 3), torch.tensor([0, 1]), torch.tensor([0.1, 0.9]), s1)
    assert len(pol(*args)) == 3
    *_, aux = pol(*args, aux=True)
    assert aux.shape == (2, cfg.K, cfg.J)
    aux.abs().mean().backward()
    grad = {n: p.grad is not None and p.grad.abs().sum() > 0 for n, p in pol.named_parameters()}
    assert grad["backbone.net.0.weight"] and grad["keypoints.proj.weight"] and grad["aux_head.0.weight"]
    assert not any(v for n, v in grad.items() if n.startswith(("encoder", "queries", "proprio", "backbone.net.6")))
    a = torch.arange(cfg.T, dtype=torch.float32)[None, :, None].expand(1, -1, cfg.J)
    frames = cfg.T // cfg.K
    assert torch.allclose(pol.position_poses(a)[0, :, 0], torch.arange(cfg.K) * frames + (frames - 1) / 2)
    # the loss adds image_aux × the L1 of the head against the position poses, and only with aux
    logits, off, _, aux = pol(*args, aux=True)
    acts = torch.randn(2, cfg.T, cfg.J, generator=torch.Generator().manual_seed(4))
    codes = (torch.zeros(2, cfg.K, len(cfg.sp_levels), dtype=torch.long),
             torch.zeros(2, cfg.K, len(cfg.te_levels), dtype=torch.long))
    plain, _ = pol.loss(logits, off, *codes, torch.zeros_like(off))
    total, terms = pol.loss(logits, off, *codes, torch.zeros_like(off), aux, acts)
    want = (aux - pol.position_poses(acts)).abs().mean()
    assert torch.allclose(terms["image_aux"], want) and torch.allclose(total - plain, cfg.image_aux * want)


def test_the_time_token_tells_apart_one_pose_at_two_times():
    """`elapsed`: the same observation at two times since the episode began gives two
    predictions (highfive rests at one raised pose before and after the high five); without
    the time the policy refuses, naming it."""
    cfg = small_cfg(d_model=16, heads=2, layers=1, dropout=0.0, elapsed=True)
    torch.manual_seed(0)
    pol, s1 = Policy(cfg).eval(), Stage1(cfg).eval()
    args = (None, torch.zeros(2, 3), torch.tensor([0, 0]), torch.tensor([0.9, 0.9]), s1)
    with torch.no_grad():
        lg, off, _ = pol(*args, elapsed=torch.tensor([6.0, 13.0]))
    assert not torch.allclose(lg[0][0], lg[0][1]) and not torch.allclose(off[0], off[1])
    with pytest.raises(ValueError, match="elapsed"):
        pol(*args)


def test_the_policy_childs_numbers_read_back_as_the_float32s_it_computed():
    """The answer's text (Arrow's shortest decimals): every action, latent and code reads back
    as JSON to exactly the float32 (or integer) the model gave, at the extremes too; and the
    latents kept by their codes (`LatentText`) are the same text as formatted afresh, across
    its starting afresh at its limit."""
    import json
    from momo_torch.policy import LatentText, json_arrays
    rng = np.random.default_rng(0)
    a = (rng.normal(size=(3, 100, 7)) * np.array([1e-8, 1, 1e6, 3, 0, -0.0, 1e30])).astype(np.float32)
    back = np.array([json.loads(t) for t in json_arrays(a, row=7)], dtype=np.float64)
    assert back.shape == a.shape and np.array_equal(back.astype(np.float32), a)
    codes = rng.integers(0, 512, size=(3, 20, 4))
    assert [json.loads(t) for t in json_arrays(codes)] == codes.reshape(3, -1).tolist()
    assert json_arrays(np.zeros((2, 0))) == ["[]", "[]"]
    book = rng.normal(size=(4, 8, 5)).astype(np.float32)
    for limit in (1000, 7):
        kept = LatentText(limit=limit)
        for _ in range(5):
            c = rng.integers(0, 8, size=(3, 6, 4))
            z = sum(book[l][c[..., l]] for l in range(4))
            assert kept.arrays(c, z) == json_arrays(z)
        assert len(kept.seen) <= max(limit, 18)


def test_the_policy_child_tracks_each_episodes_qpos_range_from_its_reset():
    """`qpos_range`: the policy child sends each observation with its episode's per-joint
    minimum and maximum over the observations since that episode's reset (two episodes in one
    batch keep theirs apart; a new reset starts afresh)."""
    from momo_torch.policy import track_range
    a, b = {"episode_index": 0}, {"episode_index": 1}
    seen = []
    for qa, qb in ([0.0, 1.0], [5.0, 5.0]), ([2.0, -1.0], [4.0, 6.0]), ([1.0, 0.0], [5.0, 5.0]):
        obs = [{"qpos": np.array(qa)}, {"qpos": np.array(qb)}]
        track_range(obs, [a, b])
        seen.append(obs)
    last = seen[-1]
    assert last[0]["qpos_min"].tolist() == [0.0, -1.0] and last[0]["qpos_max"].tolist() == [2.0, 1.0]
    assert last[1]["qpos_min"].tolist() == [4.0, 5.0] and last[1]["qpos_max"].tolist() == [5.0, 6.0]
    fresh = [{"qpos": np.array([3.0, 3.0])}]
    track_range(fresh, [{"episode_index": 0}])
    assert fresh[0]["qpos_min"].tolist() == [3.0, 3.0] == fresh[0]["qpos_max"].tolist()
