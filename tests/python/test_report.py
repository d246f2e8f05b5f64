"""`momo-data report` against the reference implementations: Spearman vs scipy.stats.spearmanr,
PCA vs sklearn.decomposition.PCA, cell statistics vs numpy/scipy.stats.sem, transfer cells vs
the training coverage, and index.html rendered in headless Chromium."""

import csv
import html
import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import scipy.stats
from sklearn.decomposition import PCA

from conftest import momo

FPS = 50.0
SCALERS = (0.1, 0.5, 0.9)


# ---------------------------------------------------------------- fixtures

@pytest.fixture(scope="module")
def data(tmp_path_factory, bin_path):
    """Synthetic rollouts at s ∈ {0.1, 0.5, 0.9} and a training set with the paper's coverage."""
    root = tmp_path_factory.mktemp("report")
    momo("synth", "--out", root / "rollouts", "--mode-scaler", "0.1,0.5,0.9", "--no-images",
         "--episodes", "4", "--duration", "6", "--seed", "3")
    momo("synth", "--out", root / "train", "--no-images", "--episodes", "2", "--duration", "6",
         "--seed", "4")
    momo("ingest", root / "rollouts", "--annotations", root / "rollouts" / "annotations.csv",
         "--out", root / "eval_ds", "--formats", "robomimic")
    momo("ingest", root / "train", "--annotations", root / "train" / "annotations.csv",
         "--out", root / "train_ds", "--formats", "robomimic")
    return root


def manifest(ds):
    return json.loads((Path(ds) / "momo.json").read_text())


def speed_accel(q):
    arm = q[:, :6].astype(np.float64)
    d1 = np.linalg.norm(np.diff(arm, axis=0), axis=1)
    d2 = np.linalg.norm(np.diff(arm, n=2, axis=0), axis=1)
    return d1.mean() * FPS, d2.mean() * FPS ** 2


def segment_metrics(ds):
    """Per episode: task, s, speed_mean and accel_mean of the commanded actions (numpy)."""
    m = manifest(ds)
    out = []
    with h5py.File(Path(ds) / "robomimic.hdf5", "r") as f:
        for e in m["episodes"]:
            a = f[f"data/{e['demo_key']}/actions"][:]
            lo, hi = e.get("segment") or (0, len(a))
            sp, ac = speed_accel(a[lo:hi])
            out.append({"task": e["task"], "s": e["mode_scaler"], "source": e["source"],
                        "speed_mean": sp, "accel_mean": ac})
    return out


def nan(v):
    return float("nan") if v is None else v


def report(data, out, *extra, check=True):
    args = ["report", data / "eval_ds", "--out", out, *extra]
    return momo(*args, check=check)


# ---------------------------------------------------------------- Spearman

def test_spearman_matches_scipy_with_ties_constant_input_and_small_n(tmp_path, bin_path):
    rng = np.random.default_rng(11)
    cases = []
    for n in [3, 4, 5, 7, 10, 25, 60, 500]:
        for _ in range(4):
            cases.append((rng.integers(0, 4, n).astype(float), rng.normal(size=n)))       # ties in x
            cases.append((rng.integers(0, 3, n).astype(float), rng.integers(0, 5, n).astype(float)))
            x = rng.normal(size=n)
            cases.append((x, -3 * x + 0.01 * rng.normal(size=n)))                         # strong, tiny p
    cases.append((np.arange(6.0), np.arange(6.0) ** 3))                                  # ρ = 1 → p = 0
    cases.append((np.ones(8), rng.normal(size=8)))                                       # constant x
    cases.append((rng.normal(size=8), np.full(8, 2.5)))                                  # constant y
    cases.append((np.array([1.0, 2.0]), np.array([2.0, 1.0])))                           # n = 2
    cases.append((np.array([1.0]), np.array([3.0])))                                     # n = 1
    path = tmp_path / "cases.json"
    path.write_text(json.dumps([{"x": list(x), "y": list(y)} for x, y in cases]))
    got = json.loads(momo("stats", "spearman", path, "--json").stdout)
    assert len(got) == len(cases)
    checked = 0
    for (x, y), g in zip(cases, got):
        rho, p = nan(g["rho"]), nan(g["p"])
        constant = np.all(x == x[0]) or np.all(y == y[0])
        if len(x) < 3 or constant:
            assert math.isnan(rho) and math.isnan(p) and g["note"], (x, y, g)
            continue
        ref = scipy.stats.spearmanr(x, y)
        assert abs(rho - ref.statistic) <= 1e-12, (x, y, rho, ref)
        if abs(abs(ref.statistic) - 1) < 1e-12:
            # a perfect rank correlation: we compute ρ = ±1 exactly (p = 0); scipy's ρ may be
            # off in its last bit, and its p is then the t tail at 1 − ρ² ≈ 1e-16: noise
            assert abs(rho) == 1 and p == 0 and ref.pvalue < 1e-12, (rho, p, ref)
        elif ref.pvalue == 0:
            assert p == 0
        else:
            assert abs(p / ref.pvalue - 1) <= 1e-9, (len(x), rho, p, ref.pvalue)
        assert g["n"] == len(x)
        checked += 1
    assert checked >= 90


# ---------------------------------------------------------------- cells, Spearman, transfer

def test_cells_and_spearman_match_numpy_and_scipy(data, tmp_path):
    out = tmp_path / "rep"
    report(data, out, "--train", data / "train_ds", "--formats", "json")
    r = json.loads((out / "report.json").read_text())
    segs = segment_metrics(data / "eval_ds")
    assert r["segments"] == len(segs) == 6 * 3 * 4
    for c in r["cells"]:
        mine = [s for s in segs if s["task"] == c["task"] and s["s"] == c["mode_scaler"]]
        assert c["n"] == len(mine) == 4
        for m in ("speed_mean", "accel_mean"):
            v = np.array([s[m] for s in mine])
            assert c["metrics"][m]["mean"] == pytest.approx(v.mean(), rel=1e-9)
            assert c["metrics"][m]["sem"] == pytest.approx(scipy.stats.sem(v), rel=1e-9)
    for row in r["spearman"]:
        mine = [s for s in segs if s["task"] == row["task"]]
        ref = scipy.stats.spearmanr([s["s"] for s in mine], [s[row["metric"]] for s in mine])
        assert row["rho"] == pytest.approx(ref.statistic, abs=1e-12)
        assert row["p"] == pytest.approx(ref.pvalue, rel=1e-9)
        assert row["n"] == len(mine)


def test_rho_is_negative_on_every_task_and_transfer_cells_are_the_missing_pairs(data, tmp_path):
    out = tmp_path / "rep"
    report(data, out, "--train", data / "train_ds", "--formats", "json")
    r = json.loads((out / "report.json").read_text())
    tasks = sorted({c["task"] for c in r["cells"]})
    assert len(tasks) == 6
    for row in r["spearman"]:
        assert row["rho"] < 0, row
    assert {(row["task"], row["metric"]) for row in r["spearman"]} == {
        (t, m) for t in tasks for m in ("speed_mean", "accel_mean")}
    cov = manifest(data / "train_ds")["coverage"]["matrix"]
    expected = set()
    for t in tasks:
        for s in SCALERS:
            mode = "A" if s > 0.5 else "B" if s < 0.5 else None
            have = cov.get(t, {})
            missing = (have.get(mode, 0) == 0) if mode else not any(have.values())
            if missing:
                expected.add((t, s))
    got = {(c["task"], c["mode_scaler"]) for c in r["cells"] if c["transfer"]}
    assert got == expected
    assert got, "the paper's coverage leaves single-mode tasks: some cells must be transfer"
    # without --train nothing is marked
    out2 = tmp_path / "rep2"
    report(data, out2, "--formats", "json")
    r2 = json.loads((out2 / "report.json").read_text())
    assert not any(c["transfer"] for c in r2["cells"])


def test_segments_from_annotations_and_from_a_segments_csv(data, tmp_path):
    rows = list(csv.DictReader(open(data / "rollouts" / "annotations.csv")))
    ann = tmp_path / "ann.csv"
    with open(ann, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", "task", "mode_scaler", "segment_start", "segment_end"])
        for i, r in enumerate(rows):
            ep = os.path.relpath(data / "rollouts" / r["episode"], tmp_path)
            seg = ("20", "150") if i % 2 == 0 else ("", "")
            w.writerow([ep, r["task"], r["mode_scaler"], *seg])
    ds = tmp_path / "seg_ds"
    momo("ingest", data / "rollouts", "--annotations", ann, "--out", ds, "--formats", "robomimic")
    m = manifest(ds)
    assert sum(1 for e in m["episodes"] if e.get("segment") == [20, 150]) == len(rows) // 2 + len(rows) % 2
    out = tmp_path / "rep"
    momo("report", ds, "--out", out, "--formats", "json")
    r = json.loads((out / "report.json").read_text())
    segs = segment_metrics(ds)
    for c in r["cells"]:
        v = [s["speed_mean"] for s in segs if s["task"] == c["task"] and s["s"] == c["mode_scaler"]]
        assert c["metrics"]["speed_mean"]["mean"] == pytest.approx(np.mean(v), rel=1e-9)
    # a segments CSV overrides: two segments of the first episode, none past the end
    first = m["episodes"][0]
    sc = tmp_path / "segments.csv"
    sc.write_text(f"episode,segment_start,segment_end\n{first['source']},0,100\n{first['source']},100,200\n")
    out2 = tmp_path / "rep2"
    momo("report", ds, "--out", out2, "--formats", "json", "--segments", sc)
    assert json.loads((out2 / "report.json").read_text())["segments"] == r["segments"] + 1


# ---------------------------------------------------------------- PCA

def planted(n, d, seed, dtype):
    rng = np.random.default_rng(seed)
    basis = np.linalg.qr(rng.normal(size=(d, 4)))[0]
    z = rng.normal(size=(n, 4)) * np.array([9.0, 5.0, 2.0, 1.0])
    return (z @ basis.T + 0.2 * rng.normal(size=(n, d)) + 1.5).astype(dtype)


def write_latents(path, n_train, n_roll, d, dtype, writer, tasks=("pick", "pour"), seed=0):
    n = n_train + n_roll
    zsp = planted(n, d, seed, dtype)
    zte = planted(n, d // 2, seed + 1, dtype)
    rng = np.random.default_rng(seed + 2)
    cols = {
        "id": [f"row{i}" for i in range(n)],
        "source": ["train"] * n_train + ["rollout"] * n_roll,
        "task": [tasks[i % len(tasks)] for i in range(n)],
        "mode_scaler": rng.choice(SCALERS, n).astype(float),
        "z_sp": list(zsp),
        "z_te": list(zte),
    }
    if writer == "polars":
        import polars as pl
        pl.DataFrame({k: (v if k not in ("z_sp", "z_te") else [a.tolist() for a in v])
                      for k, v in cols.items()},
                     schema_overrides={"z_sp": pl.List(pl.Float32 if dtype == np.float32 else pl.Float64),
                                       "z_te": pl.List(pl.Float32 if dtype == np.float32 else pl.Float64)}
                     ).write_parquet(path)
    else:
        t = pa.table({**{k: v for k, v in cols.items() if k not in ("z_sp", "z_te")},
                      "z_sp": pa.array(list(zsp), pa.list_(pa.from_numpy_dtype(dtype))),
                      "z_te": pa.array(list(zte), pa.list_(pa.from_numpy_dtype(dtype)))})
        pq.write_table(t, path)
    return cols, {"z_sp": zsp, "z_te": zte}, n_train


@pytest.mark.parametrize("solver,writer,dtype,shape", [
    ("exact", "pyarrow", np.float64, (400, 60, 48)),
    ("randomized", "pyarrow", np.float64, (400, 60, 48)),
    ("auto", "polars", np.float32, (300, 40, 64)),
    ("auto", "pyarrow", np.float32, (1300, 100, 1100)),   # > 1000 features: randomized
])
def test_pca_equals_sklearn_signs_included(data, tmp_path, solver, writer, dtype, shape):
    n_train, n_roll, d = shape
    lat = tmp_path / "latents.parquet"
    cols, z, nt = write_latents(lat, n_train, n_roll, d, dtype, writer)
    out = tmp_path / "rep"
    report(data, out, "--latents", lat, "--pca-solver", solver, "--formats", "json")
    r = json.loads((out / "report.json").read_text())
    assert [p["stream"] for p in r["pca"]] == ["z_sp", "z_te"]
    for p in r["pca"]:
        x = z[p["stream"]].astype(np.float64)
        ref = PCA(n_components=2, svd_solver="full").fit(x[:nt])
        proj = ref.transform(x)
        want_solver = solver if solver != "auto" else ("randomized" if min(nt, x.shape[1]) > 1000 else "exact")
        assert p["solver"] == want_solver
        assert p["n_train"] == nt and p["n_rollout"] == n_roll and p["dim"] == x.shape[1]
        np.testing.assert_allclose(p["explained_variance_ratio"], ref.explained_variance_ratio_, rtol=1e-8)
        got = np.array([[q["pc1"], q["pc2"]] for q in p["points"]])
        ids = [q["id"] for q in p["points"]]
        assert ids == cols["id"]          # train rows first, then rollouts, each in file order
        assert [q["source"] for q in p["points"]] == cols["source"]
        np.testing.assert_allclose(got, proj, atol=1e-6, rtol=0)


# ---------------------------------------------------------------- ratings

def test_ratings_cells_and_monotonicity(data, tmp_path):
    m = manifest(data / "eval_ds")
    rng = np.random.default_rng(5)
    path = tmp_path / "ratings.csv"
    rows = []
    for rater in ("r1", "r2", "r3"):
        for e in m["episodes"]:
            sa = float(np.clip(round(10 * e["mode_scaler"] + rng.normal(0, 0.5)), 0, 10))
            rows.append((rater, e["source"], sa, float(rng.integers(4, 11)), e["task"], e["mode_scaler"]))
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rater", "rollout", "style_adhesion", "task_completion"])
        for r in rows:
            w.writerow(r[:4])
        w.writerow(["r1", "not/a/rollout.hdf5", 5, 5])
    out = tmp_path / "rep"
    report(data, out, "--ratings", path, "--formats", "json,html")
    r = json.loads((out / "report.json").read_text())
    assert len(r["ratings"]) == 18
    for c in r["ratings"]:
        mine = [x for x in rows if x[4] == c["task"] and x[5] == c["mode_scaler"]]
        assert c["n"] == len(mine) == 12
        for k, i in (("style_adhesion", 2), ("task_completion", 3)):
            v = np.array([x[i] for x in mine])
            assert c[k]["mean"] == pytest.approx(v.mean(), rel=1e-12)
            assert c[k]["sem"] == pytest.approx(scipy.stats.sem(v), rel=1e-9)
    assert {x["task"]: x["direction"] for x in r["style_monotonic"]} == {
        t: "increasing" for t in {e["task"] for e in m["episodes"]}}
    assert any("not/a/rollout.hdf5" in n for n in r["notes"])
    assert "not/a/rollout.hdf5" in html.unescape((out / "index.html").read_text())


# ---------------------------------------------------------------- HTML in Chromium

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--enable-logging=stderr", "--v=0", "--hide-scrollbars"]


def chromium_screenshot(page, png, tmp_path):
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if not exe:
        if os.environ.get("MOMO_REQUIRE_BROWSER") == "1":
            pytest.fail("Debian's chromium is required (.ci/run installs it: apt-get install chromium)")
        pytest.skip("chromium not installed (apt-get install chromium); CI requires it")
    p = subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'chrome-profile'}",
                        f"--screenshot={png}", "--window-size=1400,2400", page.resolve().as_uri()],
                       capture_output=True, text=True, timeout=120)
    console = [l for l in p.stderr.splitlines() if ":CONSOLE" in l]
    return p, console


def test_chromium_harness_sees_console_errors(tmp_path):
    page = tmp_path / "bad.html"
    page.write_text('<!doctype html><html><body><p>x</p><script>console.error("boom")</script></body></html>')
    _, console = chromium_screenshot(page, tmp_path / "bad.png", tmp_path)
    assert any("boom" in l for l in console)


def test_index_html_is_self_contained_and_renders_in_chromium(data, tmp_path):
    import cv2
    lat = tmp_path / "latents.parquet"
    write_latents(lat, 300, 72, 32, np.float32, "pyarrow",
                  tasks=("avoid", "highfive", "look", "pick", "pour", "push"))
    out = tmp_path / "rep"
    report(data, out, "--train", data / "train_ds", "--latents", lat)
    page = (out / "index.html").read_text()
    assert "<svg" in page and "<script" not in page.lower()
    for attr in ("src=", "href=\"http", "url(http", "@import"):
        assert attr not in page, attr
    assert page.count("<figure") == len(list((out / "figures").glob("*.svg")))
    for name in ("report.md", "report.json"):
        assert (out / name).stat().st_size > 0
    png = tmp_path / "shot.png"
    p, console = chromium_screenshot(out / "index.html", png, tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    assert not console, console
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 1000
    non_white = (img < 245).any(axis=2).mean()
    assert non_white > 0.03, non_white
    assert len(np.unique(img.reshape(-1, 3)[::97], axis=0)) > 50   # text, bars and colours drawn
    # every figure also exists as a non-blank PNG
    for f in (out / "figures").glob("*.png"):
        im = cv2.imread(str(f))
        assert im is not None and (im < 245).any(axis=2).mean() > 0.01, f


# ---------------------------------------------------------------- bad input, notes, determinism

def test_bad_latents_ratings_and_segments(data, tmp_path):
    good = tmp_path / "good.parquet"
    write_latents(good, 50, 10, 8, np.float32, "pyarrow")
    # inconsistent widths
    t = pq.read_table(good).to_pydict()
    t["z_sp"][3] = t["z_sp"][3][:5]
    bad = tmp_path / "widths.parquet"
    pq.write_table(pa.table(t), bad)
    out = tmp_path / "rep"
    p = report(data, out, "--latents", bad, check=False)
    assert p.returncode == 1
    assert "widths.parquet" in p.stderr and "row 3" in p.stderr and "z_sp" in p.stderr and "width 5" in p.stderr
    assert not out.exists() and not list(tmp_path.glob(".rep*"))
    # no train rows
    t = pq.read_table(good).to_pydict()
    t["source"] = ["rollout"] * len(t["source"])
    nt = tmp_path / "notrain.parquet"
    pq.write_table(pa.table(t), nt)
    p = report(data, out, "--latents", nt, check=False)
    assert p.returncode == 1 and "train" in p.stderr and not out.exists()
    # a bad source value and a missing column
    t = pq.read_table(good).to_pydict()
    t["source"][7] = "test"
    bs = tmp_path / "source.parquet"
    pq.write_table(pa.table(t), bs)
    p = report(data, out, "--latents", bs, check=False)
    assert p.returncode == 1 and "row 7" in p.stderr and "source" in p.stderr
    mc = tmp_path / "nocol.parquet"
    pq.write_table(pq.read_table(good).drop(["task"]), mc)
    p = report(data, out, "--latents", mc, check=False)
    assert p.returncode == 1 and "column task" in p.stderr
    # ratings out of range
    rt = tmp_path / "ratings.csv"
    ep = manifest(data / "eval_ds")["episodes"][0]["source"]
    rt.write_text(f"rater,rollout,style_adhesion,task_completion\nr1,{ep},11,5\nr2,{ep},4,x\n")
    p = report(data, out, "--ratings", rt, check=False)
    assert p.returncode == 1 and "line 2" in p.stderr and "style_adhesion" in p.stderr
    assert "line 3" in p.stderr and "task_completion" in p.stderr
    # segments past the end / unknown episode
    sc = tmp_path / "seg.csv"
    sc.write_text(f"episode,segment_start,segment_end\n{ep},0,100000\nnope.hdf5,0,10\n")
    p = report(data, out, "--segments", sc, check=False)
    assert p.returncode == 1 and "100000" in p.stderr and "nope.hdf5" in p.stderr
    # existing output needs --force
    report(data, out, "--formats", "json")
    p = report(data, out, "--formats", "json", check=False)
    assert p.returncode == 1 and "--force" in p.stderr
    report(data, out, "--formats", "json", "--force")


def test_unknown_latent_tasks_and_thin_cells_are_noted(data, tmp_path):
    lat = tmp_path / "lat.parquet"
    write_latents(lat, 40, 10, 8, np.float64, "pyarrow", tasks=("pick", "juggle"))
    # an evaluation set with a single-episode cell
    m = manifest(data / "eval_ds")
    first = m["episodes"][0]
    sc = tmp_path / "seg.csv"
    sc.write_text(f"episode,segment_start,segment_end\n{first['source']},0,2\n")
    out = tmp_path / "rep"
    report(data, out, "--latents", lat, "--segments", sc)
    r = json.loads((out / "report.json").read_text())
    notes = " ".join(r["notes"])
    assert "juggle" in notes
    assert "fewer than 4 frames" in notes
    cell = next(c for c in r["cells"] if c["task"] == first["task"] and c["mode_scaler"] == first["mode_scaler"])
    assert cell["n"] == 3
    page = html.unescape((out / "index.html").read_text())
    assert "juggle" in page and "fewer than 4 frames" in page


def test_report_is_byte_identical_for_any_jobs(data, tmp_path):
    lat = tmp_path / "lat.parquet"
    write_latents(lat, 1200, 50, 1024, np.float32, "pyarrow")   # randomized solver
    outs = []
    for j in ("1", "2"):
        out = tmp_path / f"rep{j}"
        report(data, out, "--train", data / "train_ds", "--latents", lat, "--jobs", j)
        outs.append(out)
    files = sorted(p.relative_to(outs[0]) for p in outs[0].rglob("*") if p.is_file())
    assert len(files) > 10
    for f in files:
        assert (outs[0] / f).read_bytes() == (outs[1] / f).read_bytes(), f
