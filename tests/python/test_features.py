"""`features` and `pair-swaps` against reference implementations: scipy's DCT, a numpy
product-of-exponentials FK, numpy motion metrics; plus the motion-mode signature of synthetic
data, swap-pair invariants, determinism and bad input."""

import json
import shutil

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest
import scipy.fft

from conftest import momo, write_aloha_episode

FPS = 50.0
SLIST = np.array([
    [0, 0, 1, 0, 0, 0],
    [0, 1, 0, -0.12705, 0, 0],
    [0, 1, 0, -0.42705, 0, 0.05955],
    [1, 0, 0, 0, 0.42705, 0],
    [0, 1, 0, -0.42705, 0, 0.35955],
    [1, 0, 0, 0, 0.42705, 0],
], dtype=float)
M = np.array([[1, 0, 0, 0.536494], [0, 1, 0, 0], [0, 0, 1, 0.42705], [0, 0, 0, 1]], dtype=float)


def matrix_exp6(s, theta):
    """exp([S]θ) via scipy's matrix exponential of the 4×4 twist: independent of our closed form."""
    import scipy.linalg
    w, v = s[:3], s[3:]
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    T = np.zeros((4, 4))
    T[:3, :3] = W
    T[:3, 3] = v
    return scipy.linalg.expm(T * theta)


def fk(q):
    T = np.eye(4)
    for s, th in zip(SLIST, q):
        T = T @ matrix_exp6(s, th)
    return T @ M


def pitch_deg(T):
    R = T[:3, :3]
    return np.degrees(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))


def ref_metrics(q, pause=0.05):
    arm = q[:, :6]
    d1 = np.linalg.norm(np.diff(arm, axis=0), axis=1)
    d2 = np.linalg.norm(np.diff(arm, n=2, axis=0), axis=1)
    d3 = np.linalg.norm(np.diff(arm, n=3, axis=0), axis=1)
    poses = [fk(r) for r in arm]
    pos = np.array([p[:3, 3] for p in poses])
    pitch = np.array([pitch_deg(p) for p in poses])
    return {
        "speed_mean": d1.mean() * FPS, "accel_mean": d2.mean() * FPS ** 2, "jerk_mean": d3.mean() * FPS ** 3,
        "pause_fraction": (d1 * FPS < pause).mean(), "path_length": d1.sum(),
        "pitch_mean": pitch.mean(), "pitch_end": pitch[-1],
        "ee_speed_mean": np.linalg.norm(np.diff(pos, axis=0), axis=1).mean() * FPS,
    }


def test_fk_known_poses():
    home = fk(np.zeros(6))
    assert np.allclose(home[:3, 3], [0.536494, 0, 0.42705], atol=1e-12)
    start = fk([0, -0.96, 1.16, 0, -0.3, 0])
    assert np.allclose(start[:3, 3], [0.2585, 0, 0.306], atol=5e-4)
    assert pitch_deg(start) == pytest.approx(np.degrees(-0.10), abs=1e-9)
    assert pitch_deg(fk([0, 0.3, 0.2, 0.7, 0.4, 0])) == pytest.approx(np.degrees(0.7796), abs=0.01)


@pytest.fixture(scope="module")
def random_dataset(tmp_path_factory, bin_path):
    tmp = tmp_path_factory.mktemp("feat")
    src = tmp / "rec"
    for i, (task, mode, T) in enumerate([("pick", "mode_a", 187), ("pick", "mode_b", 150), ("pour", "mode_a", 240)]):
        path = src / task / mode / f"episode_{i}.hdf5"
        write_aloha_episode(path, T=T, dof=7, cams=(), seed=10 + i)
        with h5py.File(path, "r+") as f:  # smooth random walks, like joint trajectories
            rng = np.random.default_rng(i)
            f["action"][...] = np.cumsum(rng.normal(0, 0.02, (T, 7)), axis=0).astype(np.float32)
    out = tmp / "ds"
    momo("ingest", src, "--out", out, "--formats", "robomimic")
    return out


def load_chunks(ds):
    return pq.read_table(ds / "features" / "chunks.parquet").to_pylist()


@pytest.mark.parametrize("norm", ["paper", "ortho"])
def test_dct_and_metrics_match_scipy_and_numpy(random_dataset, norm):
    momo("features", random_dataset, "--dct-norm", norm, "--force")
    rows = load_chunks(random_dataset)
    with h5py.File(random_dataset / "robomimic.hdf5", "r") as f:
        actions = {int(k[5:]): f["data"][k]["actions"][:].astype(np.float64) for k in f["data"]}
    with h5py.File(random_dataset / "features" / "features.hdf5", "r") as h:
        h_actions, h_dct = h["actions"][:], h["dct"][:]
        assert h_actions.shape == (len(rows), 100, 7) and h_dct.shape == (len(rows), 16, 7)
        assert list(h["chunk_id"][:]) == [r["chunk_id"] for r in rows]
    for k, r in enumerate(rows):
        a = actions[r["episode_index"]]
        n = len(a)
        idx = np.minimum(np.arange(r["start_frame"], r["start_frame"] + 100), n - 1)
        q = a[idx]
        assert r["padded_frames"] == int((np.arange(r["start_frame"], r["start_frame"] + 100) >= n).sum())
        assert r["phase"] == pytest.approx(r["start_frame"] / (n - 1))
        ref = scipy.fft.dct(np.diff(q, axis=0), type=2, axis=0, norm="ortho" if norm == "ortho" else None)[:16]
        if norm == "paper":
            ref = ref / 2
        got = np.array(r["dct"]).reshape(16, 7)
        assert np.allclose(got, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max()), k
        assert np.array_equal(h_actions[k], q.astype(np.float32))
        assert np.allclose(h_dct[k], ref, rtol=1e-5, atol=1e-6)
        m = ref_metrics(q)
        for name, v in m.items():
            assert r[name] == pytest.approx(v, rel=1e-9, abs=1e-9), (k, name)
    # Chunks start every stride frames and, padded, cover every episode to its last stride.
    for e, a in actions.items():
        starts = [r["start_frame"] for r in rows if r["episode_index"] == e]
        assert starts == list(range(0, len(a), 10))


def test_no_pad_keeps_only_full_chunks(random_dataset):
    momo("features", random_dataset, "--no-pad", "--force")
    rows = load_chunks(random_dataset)
    assert rows and all(r["padded_frames"] == 0 for r in rows)
    assert max(r["start_frame"] for r in rows if r["episode_index"] == 1) == 50  # 150 frames


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory, bin_path):
    tmp = tmp_path_factory.mktemp("syn")
    momo("synth", "--out", tmp / "rec", "--episodes", "3", "--no-images", "--seed", "3")
    momo("ingest", tmp / "rec", "--out", tmp / "ds", "--formats", "robomimic")
    momo("features", tmp / "ds")
    return tmp / "ds"


def test_mode_a_is_slower_and_smoother_than_mode_b_in_every_task(synthetic):
    rows = load_chunks(synthetic)
    both = json.loads((synthetic / "momo.json").read_text())["coverage"]["both_modes"]
    assert both == ["avoid", "look", "pick", "pour"]
    for task in both:
        for metric in ["speed_mean", "accel_mean"]:
            a = np.mean([r[metric] for r in rows if r["task"] == task and r["mode"] == "A"])
            b = np.mean([r[metric] for r in rows if r["task"] == task and r["mode"] == "B"])
            assert a < b, (task, metric, a, b)


def test_swap_pairs_invariants_and_dtw_beats_phase(synthetic):
    costs = {}
    chunks = {r["chunk_id"]: r for r in load_chunks(synthetic)}
    for strategy in ["phase", "dtw"]:
        s = json.loads(momo("pair-swaps", synthetic, "--strategy", strategy, "--donors", "2", "--force", "--json").stdout)
        assert s["transfer_targets"] == {"highfive": "B", "push": "A"}
        pairs = pq.read_table(synthetic / "features" / "swap_pairs.parquet").to_pylist()
        assert len(pairs) == s["pairs"]
        for p in pairs:
            b, d = chunks[p["base_chunk"]], chunks[p["donor_chunk"]]
            assert b["task"] == d["task"] == p["task"]
            assert {b["mode"], d["mode"]} == {"A", "B"}
            assert (p["base_mode"], p["donor_mode"]) == (b["mode"], d["mode"])
            assert p["strategy"] == strategy
        # Every moded chunk of a two-mode task is a base, with two donors from two episodes.
        bases = {r["chunk_id"] for r in chunks.values() if r["task"] in s["per_task"]}
        assert {p["base_chunk"] for p in pairs} == bases
        costs[strategy] = np.mean([p["cost"] for p in pairs])
        # the arrays are pair-swaps' own file; features.hdf5 (features' file) is never touched
        with h5py.File(synthetic / "features" / "swap_pairs.hdf5", "r") as h:
            assert list(h["swap_pairs/base_chunk"][:]) == [p["base_chunk"] for p in pairs]
            assert list(h["swap_pairs/donor_chunk"][:]) == [p["donor_chunk"] for p in pairs]
            assert np.allclose(h["swap_pairs/cost"][:], [p["cost"] for p in pairs])
        with h5py.File(synthetic / "features" / "features.hdf5", "r") as h:
            assert "swap_pairs" not in h
    assert costs["dtw"] < costs["phase"], costs
    momo("validate", synthetic)


def test_features_and_pairs_are_deterministic_for_any_jobs(synthetic, tmp_path):
    outs = []
    for jobs in ["1", "2"]:
        ds = tmp_path / f"ds{jobs}"
        shutil.copytree(synthetic, ds)
        momo("features", ds, "--force", "--jobs", jobs)
        momo("pair-swaps", ds, "--seed", "4", "--jobs", jobs)
        outs.append(ds / "features")
    for name in ["chunks.parquet", "swap_pairs.parquet", "features.hdf5"]:
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name


def test_bad_input(random_dataset, tmp_path):
    # bad values are usage errors (2); a dataset too short for the chunk is the data's (1)
    for args, needle, code in [
        (["--stride", "0"], "--stride", 2),
        (["--dct-coeffs", "100"], "--dct-coeffs", 2),
        (["--no-pad", "--chunk", "500"], "shorter than --chunk 500", 1),
    ]:
        p = momo("features", random_dataset, "--force", *args, check=False)
        assert p.returncode == code and needle in p.stderr, (args, p.stderr)
        assert "momo.json" in p.stderr or code == 2
    broken = tmp_path / "broken"
    shutil.copytree(random_dataset, broken)
    shutil.rmtree(broken / "features", ignore_errors=True)
    with h5py.File(broken / "robomimic.hdf5", "r+") as f:
        del f["data/demo_1/actions"]
    p = momo("features", broken, check=False)
    assert p.returncode == 1 and "/data/demo_1/actions" in p.stderr and "robomimic.hdf5" in p.stderr
    assert not (broken / "features").exists()
    p = momo("pair-swaps", broken, check=False)
    assert p.returncode == 1 and "features" in p.stderr
