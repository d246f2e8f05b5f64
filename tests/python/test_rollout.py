"""`momo-data rollout`: the kinematic simulation driven by the built-in expert (the paper's
Table I pattern through ingest and report: ρ(s, speed) and ρ(s, accel) ≤ −0.85 with p < 1e-6
on every task, completion 1.0), deterministic for a seed and any --jobs; ACT's temporal
ensembling against a numpy reference on a scripted policy; scripted policies that return
garbage, exit or hang → exit 1 naming the episode and frame, nothing written; the predicted
codes a policy returns kept per query; a signal leaves nothing behind."""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import BIN, ROOT, momo

START = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 0.1]


def tree(d):
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def expert(tmp_path_factory, bin_path):
    d = tmp_path_factory.mktemp("rollout")
    momo("rollout", "--policy", "expert", "--episodes", "20", "--no-images", "--seed", "3", "--out", d / "r")
    momo("ingest", d / "r", "--annotations", d / "r" / "annotations.csv", "--out", d / "ds",
         "--formats", "robomimic")
    return d


def test_the_expert_gives_table_one_and_completes_every_task(expert, tmp_path):
    d = expert
    rows = pq.read_table(d / "r" / "rollouts.parquet").to_pandas()
    assert len(rows) == 6 * 3 * 20
    assert (rows.completion == 1.0).all() and rows.success.all(), rows[rows.completion < 1]
    assert (rows.clamps == 0).all()
    assert rows.policy_latency_ms.isna().all()        # wall time only with --record-latency
    momo("report", d / "ds", "--out", tmp_path / "rep", "--formats", "json",
         "--rollouts", d / "r" / "rollouts.parquet")
    rep = json.loads((tmp_path / "rep" / "report.json").read_text())
    sp = {(s["task"], s["metric"]): s for s in rep["spearman"]}
    for task in ("pick", "pour", "look", "avoid", "highfive", "push"):
        for metric in ("speed_mean", "accel_mean"):
            s = sp[(task, metric)]
            assert s["n"] == 60 and s["rho"] <= -0.85 and s["p"] < 1e-6, s
    comp = {(c["task"], c["mode_scaler"]): c for c in rep["completion"]}
    assert len(comp) == 18 and all(c["completion"]["mean"] == 1.0 and c["n"] == 20 for c in comp.values())


def test_rollouts_are_recordings_in_synths_layout(expert):
    r = expert / "r"
    ann = (r / "annotations.csv").read_text().splitlines()
    assert ann[0] == "episode,task,mode,mode_scaler" and len(ann) == 361
    assert ann[1] == "pick/s_0.10/episode_0.hdf5,pick,B,0.1"
    with h5py.File(r / "pick/s_0.90/episode_3.hdf5", "r") as f:
        assert set(f) == {"action", "observations"} and f["action"].shape[1] == 7
        assert f["observations/qpos"].shape == f["action"].shape
    m = json.loads((expert / "ds" / "momo.json").read_text())
    assert len(m["episodes"]) == 360


def test_deterministic_for_a_seed_and_any_jobs(tmp_path):
    args = ["rollout", "--tasks", "pick,push", "--mode-scaler", "0.1,0.9", "--episodes", "2",
            "--image-size", "24x32", "--cameras", "cam_high,cam_left_wrist", "--duration", "4", "--seed", "5"]
    momo(*args, "--out", tmp_path / "a", "--jobs", "1")
    momo(*args, "--out", tmp_path / "b", "--jobs", "2")
    assert tree(tmp_path / "a") == tree(tmp_path / "b")
    momo(*args[:-1], "6", "--out", tmp_path / "c")
    assert tree(tmp_path / "a") != tree(tmp_path / "c")


def policy(tmp_path, body, name="p", timeout=10, params=""):
    """A scripted policy: `body(msg)` returns the answer dict for an observe message."""
    script = tmp_path / f"{name}.py"
    script.write_text(textwrap.dedent('''
        import json, sys, time, math
        inp, out = sys.stdin.buffer, sys.stdout
        def answer(d):
            out.write(json.dumps(d) + "\\n"); out.flush()
        n = 0
        for line in iter(inp.readline, b""):
            msg = json.loads(line)
            if msg["type"] == "close":
                break
            if msg["type"] == "reset":
                reset = msg
                answer({"type": "ready"}); continue
            payload = inp.read(msg["payload_bytes"])
            n += 1
        ''') + textwrap.indent(textwrap.dedent(body), "    "))
    spec = tmp_path / f"{name}.toml"
    spec.write_text(f'name = "{name}"\ncommand = ["{sys.executable}", "{script.name}"]\n'
                    f'timeout_s = {timeout}\n[params]\n{params}')
    return spec


ENSEMBLE_POLICY = '''
f = msg["frame"]
rows = [[b + 0.002 * r + 0.0004 * f * (j + 1) + 0.001 * math.sin(f + j) for j, b in enumerate(START)]
        for r in range(7)]
answer({"type": "chunk", "actions": rows, "codes_sp": [f % 5, 1], "codes_te": [2, f % 3]})
'''.replace("START", repr(START))


def expected_ensemble(n, every, limit, m=0.01):
    def chunk(f):
        return np.array([[b + 0.002 * r + 0.0004 * f * (j + 1) + 0.001 * np.sin(f + j) for j, b in enumerate(START)]
                         for r in range(7)])
    out = []
    for t in range(n):
        cover = [q for q in range(0, t + 1, every) if q + 7 > t]
        if limit:
            cover = cover[-limit:]
        w = np.exp(-m * np.arange(len(cover)))
        out.append(sum(wi * chunk(q)[t - q] for wi, q in zip(w, cover)) / w.sum())
    return np.array(out)


@pytest.mark.parametrize("every,limit", [(1, 0), (3, 0), (2, 2)])
def test_temporal_ensembling_equals_a_numpy_reference(tmp_path, every, limit):
    spec = policy(tmp_path, ENSEMBLE_POLICY)
    momo("rollout", "--policy", spec, "--tasks", "look", "--mode-scaler", "0.5", "--episodes", "1",
         "--no-images", "--duration", "1", "--query-every", every, "--ensemble", limit, "--out", tmp_path / "r")
    with h5py.File(tmp_path / "r" / "look/s_0.50/episode_0.hdf5", "r") as f:
        got = f["action"][:]
    want = expected_ensemble(len(got), every, limit)
    assert np.abs(got - want).max() < 1e-6, np.abs(got - want).max()
    rows = pq.read_table(tmp_path / "r" / "rollouts.parquet").to_pylist()
    frames = list(range(0, 50, every))
    assert rows[0]["query_frames"] == frames and rows[0]["queries"] == len(frames)
    assert rows[0]["codes_sp"] == [[f % 5, 1] for f in frames]
    assert rows[0]["codes_te"] == [[2, f % 3] for f in frames]


GARBAGE = {
    "wrong-shape": ('answer({"type": "chunk", "actions": [[0.0] * 6] * 10})', "chunk row 0 has 6 values, expected 7"),
    "nan": ('out.write(\'{"type": "chunk", "actions": [[NaN, 0, 0, 0, 0, 0, 0]]}\\n\'); out.flush()',
            "not a JSON line"),
    "null": ('answer({"type": "chunk", "actions": [[None] * 7] * 10})', "actions[0][0] is null, not a finite number"),
    "short": ('answer({"type": "chunk", "actions": [START] * 2})'.replace("START", repr(START)),
              "a chunk of 2 rows, fewer than --query-every 5"),
    "exits": ('if n == 4: print("boom", file=sys.stderr); sys.exit(3)\n'
              'answer({"type": "chunk", "actions": [START] * 10})'.replace("START", repr(START)),
              "exited (exit code 3)"),
    "hangs": ('if n == 2: time.sleep(60)\nanswer({"type": "chunk", "actions": [START] * 10})'.replace("START", repr(START)),
              "within 2 s (timeout_s)"),
    "chatty": ('print("hello from the policy"); answer({"type": "chunk", "actions": [START] * 10})'.replace("START", repr(START)),
               "not a JSON line"),
}


@pytest.mark.parametrize("case", list(GARBAGE))
def test_a_policy_that_misbehaves_is_an_error_naming_episode_and_frame(tmp_path, case):
    body, want = GARBAGE[case]
    spec = policy(tmp_path, body, timeout=2)
    p = momo("rollout", "--policy", spec, "--tasks", "pick", "--mode-scaler", "0.1", "--episodes", "1",
             "--no-images", "--duration", "2", "--query-every", "5", "--out", tmp_path / "r", check=False)
    assert p.returncode == 1, p.stderr
    assert want in p.stderr, p.stderr
    assert "episode pick/s_0.10/episode_0.hdf5 (frame " in p.stderr and str(spec) in p.stderr, p.stderr
    if case == "exits":
        assert "(frame 15)" in p.stderr and "boom" in p.stderr, p.stderr   # the 4th query
    assert not (tmp_path / "r").exists()
    assert not any(x.name.startswith(".r.") for x in tmp_path.iterdir())


FIRST_OBSERVATION_POLICY = '''
if msg["frame"] == 0:
    name = reset["episode"].replace("/", "_")
    open(name + ".bin", "wb").write(payload)
    open(name + ".json", "w").write(json.dumps({"reset": reset, "observe": msg}))
answer({"type": "chunk", "actions": [msg["qpos"]] * 10})
'''


def test_the_first_observation_is_the_demonstrations_first_frame_at_every_s(tmp_path):
    """Observation parity: for the same scene and s, the rollout's frame-0 observation is what
    training sees at frame 0 of synth's demonstration — qpos within the sensor noise (taken
    before the first command, as the recording's qpos is), every camera image equal after the
    same JPEG round trip and ingest; and episode i of a task starts from one pose and one scene
    at every s, so the start tells nothing of the mode."""
    spec = policy(tmp_path, FIRST_OBSERVATION_POLICY)
    cams, size, seed = "cam_high,cam_left_wrist", "24x32", "5"
    momo("rollout", "--policy", spec, "--tasks", "pick,look", "--mode-scaler", "0.1,0.9", "--episodes", "2",
         "--image-size", size, "--cameras", cams, "--duration", "1", "--seed", seed, "--out", tmp_path / "r")
    momo("synth", "--out", tmp_path / "rec", "--tasks", "pick,look", "--mode-scaler", "0.1,0.9", "--episodes", "2",
         "--image-size", size, "--cameras", cams, "--seed", seed)
    momo("ingest", tmp_path / "rec", "--annotations", tmp_path / "rec" / "annotations.csv", "--out", tmp_path / "ds",
         "--formats", "robomimic")
    m = json.loads((tmp_path / "ds" / "momo.json").read_text())
    demo_of = {e["source"]: e["demo_key"] for e in m["episodes"]}
    firsts = {}
    with h5py.File(tmp_path / "ds" / "robomimic.hdf5", "r") as f:
        for task in ("pick", "look"):
            for s in ("0.10", "0.90"):
                for i in range(2):
                    ep = f"{task}/s_{s}/episode_{i}.hdf5"
                    name = ep.replace("/", "_")
                    seen = json.loads((tmp_path / f"{name}.json").read_text())
                    payload = (tmp_path / f"{name}.bin").read_bytes()
                    obs = f["data"][demo_of[ep]]["obs"]
                    assert seen["observe"]["frame"] == 0
                    qpos = np.array(seen["observe"]["qpos"])
                    assert np.abs(qpos - obs["qpos"][0]).max() < 0.005, (ep, qpos, obs["qpos"][0])
                    images = {}
                    for im in seen["observe"]["images"]:
                        got = np.frombuffer(payload, np.uint8, im["bytes"], im["offset"]).reshape(im["shape"])
                        want = obs[im["camera"] + "_image"][0]
                        # the same render, encoder and decoder: only the arm's outline may move by
                        # the sensor noise synth's frame was drawn with (a pixel's antialiasing,
                        # spread over its JPEG block)
                        diff = np.abs(got.astype(int) - want.astype(int))
                        assert diff.mean() < 0.5 and (diff > 8).mean() < 0.02, \
                            (ep, im["camera"], diff.mean(), (diff > 8).mean())
                        images[im["camera"]] = got
                    firsts[(task, s, i)] = (qpos, images)
    for task in ("pick", "look"):
        for i in range(2):
            (qa, ia), (qb, ib) = firsts[(task, "0.10", i)], firsts[(task, "0.90", i)]
            assert np.abs(qa - qb).max() <= 0.01
            assert all(np.abs(ia[c].astype(int) - ib[c].astype(int)).mean() < 0.5 for c in ia)
        # another episode index is another scene
        assert any(np.abs(firsts[(task, "0.10", 0)][1][c].astype(int) - firsts[(task, "0.10", 1)][1][c].astype(int)).max() > 0
                   for c in ("cam_high", "cam_left_wrist"))
    with h5py.File(tmp_path / "r" / "pick/s_0.90/episode_0.hdf5", "r") as f:
        # the recording's qpos[0] is the observation the first command answered
        assert np.abs(f["observations/qpos"][0] - firsts[("pick", "0.90", 0)][0]).max() < 1e-6


def test_qvel_is_the_backward_difference_of_the_observed_qpos(tmp_path):
    """The observation's qvel is (qpos[f] − qpos[f−1]) · fps of the qpos the policy was sent
    (zero at frame 0): the definition momo_torch's training reads from a recording's qpos
    (`data.velocity_of`), so a policy that reads velocities sees in the rollout what it was
    trained on."""
    spec = policy(tmp_path, '''
sys.stderr.write(json.dumps([msg["frame"], msg["qpos"], msg["qvel"]]) + "\\n")
answer({"type": "chunk", "actions": [[q + 0.02 * (j < 3) for j, q in enumerate(msg["qpos"])]] * 2})
''')
    momo("rollout", "--policy", spec, "--tasks", "look", "--mode-scaler", "0.5", "--episodes", "1",
         "--no-images", "--duration", "1", "--query-every", "1", "--out", tmp_path / "r")
    seen = [json.loads(l) for l in (tmp_path / "r" / "policy_stderr.log").read_text().splitlines()]
    frames = [f for f, _, _ in seen]
    assert frames == list(range(50)), frames
    q = np.array([q for _, q, _ in seen])
    v = np.array([v for _, _, v in seen])
    assert np.all(v[0] == 0.0)
    assert np.abs(v[1:] - np.diff(q, axis=0) * 50).max() < 1e-9
    # the arm moves (the commands step 0.02 rad a frame): the velocity is not only noise
    assert np.abs(v[10:, :3]).mean() > 0.3, np.abs(v[10:, :3]).mean()


def test_a_policy_sees_the_cameras_and_the_reset(tmp_path):
    spec = policy(tmp_path, '''
if n == 1:
    sys.stderr.write(json.dumps({"reset": reset, "observe": msg, "bytes": len(payload)}) + "\\n")
answer({"type": "chunk", "actions": [msg["qpos"]] * 10})
''', params="gain = 2")
    momo("rollout", "--policy", spec, "--tasks", "pour", "--mode-scaler", "0.9", "--episodes", "1",
         "--image-size", "12x16", "--cameras", "cam_high,cam_left_wrist", "--duration", "1",
         "--set", "gain=3", "--out", tmp_path / "r")
    seen = json.loads((tmp_path / "r" / "policy_stderr.log").read_text().splitlines()[0])
    r, o = seen["reset"], seen["observe"]
    assert r["task"] == "pour" and r["mode_scaler"] == 0.9 and r["cameras"] == ["cam_high", "cam_left_wrist"]
    assert r["image_shape"] == [12, 16, 3] and r["fps"] == 50 and len(r["joint_names"]) == 7
    assert r["params"] == {"gain": 3} and r["frames"] == 50 and r["query_every"] == 1
    assert o["frame"] == 0 and len(o["qpos"]) == 7 and o["payload_bytes"] == 2 * 12 * 16 * 3 == seen["bytes"]
    assert [i["camera"] for i in o["images"]] == ["cam_high", "cam_left_wrist"] and o["images"][1]["offset"] == 576
    rows = pq.read_table(tmp_path / "r" / "rollouts.parquet").to_pylist()
    assert rows[0]["codes_sp"] is None and rows[0]["completion"] < 1.0


def test_sigterm_leaves_nothing_behind(tmp_path):
    spec = policy(tmp_path, 'time.sleep(0.05); answer({"type": "chunk", "actions": [msg["qpos"]] * 10})')
    p = subprocess.Popen([str(BIN), "rollout", "--policy", str(spec), "--episodes", "3", "--no-images",
                          "--out", str(tmp_path / "r")], stderr=subprocess.PIPE, text=True)
    time.sleep(1.5)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert not (tmp_path / "r").exists()
    assert not any(x.name.startswith(".r.") for x in tmp_path.iterdir())


def test_bad_options(tmp_path):
    for args, want in ((["--mode-scaler", "1.5"], "--mode-scaler"), (["--query-every", "0"], "--query-every"),
                       (["--policy", "nope"], "expected the built-in `expert`"),
                       (["--set", "a=1"], "the expert has no parameters"),
                       (["--model", tmp_path / "missing"], "--model names a finished training run")):
        p = momo("rollout", "--out", tmp_path / "r", *args, check=False)
        assert p.returncode in (1, 2) and want in p.stderr, (args, p.stderr)
    momo("rollout", "--tasks", "pick", "--episodes", "1", "--no-images", "--duration", "1", "--out", tmp_path / "r")
    p = momo("rollout", "--tasks", "pick", "--episodes", "1", "--no-images", "--duration", "1", "--out", tmp_path / "r",
             check=False)
    assert p.returncode == 1 and "already exists" in p.stderr


def test_the_expert_pipeline_runs_and_then_skips(tmp_path):
    """pipelines/expert.toml end to end (synth → ingest → rollout → ingest → report), then a
    second run with every stage up to date; pipelines/momo.toml and pipelines/act.toml at least check."""
    p = momo("run", ROOT / "pipelines" / "expert.toml", "--workdir", tmp_path, "--json")
    fates = {s["name"]: s["status"] for s in json.loads(p.stdout)["stages"]}
    assert fates == dict.fromkeys(["recordings", "dataset", "rollouts", "rollout_dataset", "report"], "ran"), fates
    rep = json.loads((tmp_path / "expert" / "report" / "report.json").read_text())
    assert len(rep["completion"]) == 18 and all(s["rho"] < -0.85 for s in rep["spearman"])
    p = momo("run", ROOT / "pipelines" / "expert.toml", "--workdir", tmp_path, "--json")
    assert {s["status"] for s in json.loads(p.stdout)["stages"]} == {"skipped"}, p.stdout
    momo("run", ROOT / "pipelines" / "momo.toml", "--check")
    momo("run", ROOT / "pipelines" / "act.toml", "--check")
