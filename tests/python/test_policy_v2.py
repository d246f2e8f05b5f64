"""Policy protocol v2 (README, "rollout"): a policy whose first `ready` chooses version 2 gets
the episodes of a batch stepped in lockstep, one `observe_batch` (every running episode's
observation, all their images in one payload) answered by one `chunk_batch`. A deterministic
policy gives byte-identical rollouts whether it speaks v1 or v2, for any --batch and any
--jobs (each job its own policy child); a v2 answer with the wrong number of chunks, chunks out
of order, a v1 answer after choosing v2, or a version momo-data does not speak is exit 1 naming
the episodes, with nothing written."""
import json
import sys
import textwrap

import pyarrow.parquet as pq
import pytest

from conftest import momo

# A deterministic policy that speaks v1 or v2 (params.version): each chunk is a function of the
# episode's reset (task, s), the frame, qpos and the mean of every camera image, so an image or
# a reset routed to the wrong episode changes the output. It logs its batch sizes.
POLICY = '''
import json, os, sys, math
inp, out = sys.stdin.buffer, sys.stdout
def answer(d):
    out.write(json.dumps(d) + "\\n"); out.flush()
resets, batch_open, last, sizes = {}, False, None, []
def chunk(o, payload, r):
    m = [sum(payload[i["offset"]:i["offset"] + i["bytes"]]) / max(i["bytes"], 1) for i in o["images"]]
    k = 0.001 * (1 + r["task_index"]) * (1 + 3 * r["mode_scaler"]) + 1e-5 * sum(m)
    return [[round(q + k * (row + 1) * math.sin(0.1 * o["frame"] + j), 7) for j, q in enumerate(o["qpos"])]
            for row in range(12)]
for line in iter(inp.readline, b""):
    msg = json.loads(line)
    kind = msg["type"]
    if kind == "close":
        break
    if kind == "reset":
        want = int(msg["params"].get("version", 2))
        version = want if want in msg["protocol_versions"] else 1
        if batch_open or version == 1:
            resets, batch_open = {}, False
        resets[msg["episode_index"]] = last = msg
        answer(BAD_READY if BAD_READY else {"type": "ready", "protocol_version": version})
        continue
    payload = inp.read(msg["payload_bytes"])
    if kind == "observe":
        answer({"type": "chunk", "actions": chunk(msg, payload, last)})
        continue
    batch_open = True
    sizes.append(len(msg["observations"]))
    chunks = [dict(episode_index=o["episode_index"], actions=chunk(o, payload, resets[o["episode_index"]]))
              for o in msg["observations"]]
    MANGLE
    answer({"type": "chunk_batch", "chunks": chunks})
with open(f"sizes.{os.getpid()}.json", "w") as f:
    json.dump(sizes, f)
'''


def spec_of(tmp_path, mangle="pass", bad_ready=None, version=2):
    script = tmp_path / "v2.py"
    script.write_text(textwrap.dedent(POLICY).replace("MANGLE", mangle).replace("BAD_READY", repr(bad_ready)))
    spec = tmp_path / "v2.toml"
    spec.write_text(f'name = "v2"\ncommand = ["{sys.executable}", "{script.name}"]\ntimeout_s = 10\n'
                    f'[params]\nversion = {version}\n')
    return spec


ARGS = ["rollout", "--tasks", "pick,push", "--mode-scaler", "0.1,0.9", "--episodes", "3",
        "--image-size", "16x16", "--cameras", "cam_high,cam_left_wrist", "--duration", "3",
        "--query-every", "5", "--seed", "2"]


def tree(d):
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file() and p.name != "policy_stderr.log"}


def sizes(tmp_path):
    out = []
    for f in sorted(tmp_path.glob("sizes.*.json")):
        out.append(json.loads(f.read_text()))
        f.unlink()
    return out


def test_v2_batches_give_the_bytes_of_v1_for_any_batch_and_any_jobs(tmp_path):
    spec = spec_of(tmp_path)
    momo(*ARGS, "--policy", spec, "--set", "version=1", "--jobs", "1", "--out", tmp_path / "v1")
    assert sizes(tmp_path) == [[]]                       # v1: no batch was ever sent
    want = tree(tmp_path / "v1")
    assert len([k for k in want if k.endswith(".hdf5")]) == 12
    runs = {"cell": [], "b1": ["--batch", "1"], "b5": ["--batch", "5"], "all": ["--batch", "12"]}
    for name, extra in runs.items():
        for jobs in ("1", "2"):
            out = tmp_path / f"{name}_{jobs}"
            momo(*ARGS, "--policy", spec, *extra, "--jobs", jobs, "--out", out)
            assert tree(out) == want, (name, jobs)
            seen = sizes(tmp_path)
            batch = {"cell": 3, "b1": 1, "b5": 5, "all": 12}[name]
            # one policy child per job, but never more children than batches
            assert len(seen) == min(int(jobs), -(-12 // batch)), (name, jobs, seen)
            # 3 s at 50 fps, a query every 5 frames: 30 queries an episode, all in lockstep
            assert sum(sum(s) for s in seen) == 12 * 30
            assert max((max(s) for s in seen if s), default=0) == batch, (name, jobs, seen)
    rows = pq.read_table(tmp_path / "all_2" / "rollouts.parquet").to_pylist()
    assert [r["queries"] for r in rows] == [30] * 12


def test_a_ready_without_a_protocol_version_is_v1(tmp_path):
    # every policy written before v2 answers so: it is queried one observation at a time
    spec = spec_of(tmp_path, bad_ready={"type": "ready"})
    momo(*ARGS, "--policy", spec, "--jobs", "1", "--out", tmp_path / "r")
    assert sizes(tmp_path) == [[]]


BAD = {
    "one chunk too few": ('chunks = chunks[:-1]', None, "2 chunks for 3 observations (episodes 0, 1, 2)"),
    "chunks out of order": ('chunks = chunks[::-1]', None,
                            "chunks[0] answers episode_index 2, but observation 0 is episode 0"),
    "no episode_index": ('del chunks[1]["episode_index"]', None, 'chunks[1] has no integer "episode_index"'),
    "a bad chunk": ('chunks[2]["actions"] = [[0.0] * 6] * 12', None, "chunk row 0 has 6 values, expected 7"),
    "v1 answer after choosing v2": ('answer({"type": "chunk", "actions": chunks[0]["actions"]}); continue', None,
                                    'expected a {"type":"chunk_batch"} message (its ready chose protocol version 2)'),
    "an unknown version": ("pass", {"type": "ready", "protocol_version": 3},
                           "chose protocol_version 3 in its ready; momo-data speaks 1 and 2"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_v2_answer_is_exit_1_naming_the_episodes_and_nothing_is_written(tmp_path, case):
    mangle, ready, want = BAD[case]
    spec = spec_of(tmp_path, mangle=mangle, bad_ready=ready)
    p = momo(*ARGS, "--policy", spec, "--jobs", "1", "--out", tmp_path / "r", check=False)
    assert p.returncode == 1, p.stderr
    assert want in p.stderr, p.stderr
    assert str(spec) in p.stderr, p.stderr
    if case == "a bad chunk":
        assert "episode pick/s_0.10/episode_2.hdf5 (frame 0)" in p.stderr, p.stderr
    elif case != "an unknown version":
        assert ("episodes pick/s_0.10/episode_0.hdf5, pick/s_0.10/episode_1.hdf5, "
                "pick/s_0.10/episode_2.hdf5 (frame 0)") in p.stderr, p.stderr
    else:
        assert "episode pick/s_0.10/episode_0.hdf5 (frame 0)" in p.stderr, p.stderr
    assert p.stderr.count("error") <= 1, p.stderr
    assert not (tmp_path / "r").exists()
    assert not any(x.name.startswith(".r.") for x in tmp_path.iterdir())
