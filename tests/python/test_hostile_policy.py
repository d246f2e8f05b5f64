"""Hostile policies (issue 37): a policy program nobody here controls answers every query. Each
way of breaking the protocol gives exit 1 within the policy's timeout_s plus a few seconds, a
message naming the spec, the episode and the frame, momo-data's own memory bounded (peak RSS
under 600 MB whatever the policy sends: answer lines are at most 32 MiB and chunks are read
row by row into at most 10 000 rows), nothing at --out (no hidden sibling either), and no
process of the policy's group left. A policy that floods stderr runs to the end, its
policy_stderr.log capped at 64 MiB."""
import os
import signal
import subprocess
import sys
import textwrap
import time
import uuid

import pyarrow.parquet as pq
import pytest

from conftest import BIN

TIMEOUT = 3
START = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 0.1]

HEAD = '''
import json, os, subprocess, sys, time
inp, out = sys.stdin.buffer, sys.stdout
MARK = sys.argv[1]
def answer(d):
    out.write(json.dumps(d) + "\\n"); out.flush()
def good(msg):
    return {"type": "chunk", "actions": [msg["qpos"]] * 10}
n = 0
for line in iter(inp.readline, b""):
    msg = json.loads(line)
    if msg["type"] == "close":
        break
    if msg["type"] == "reset":
        RESET
        continue
    payload = inp.read(msg["payload_bytes"])
    n += 1
'''

READY = 'answer({"type": "ready"})'

# case: (what the policy does at its 2nd query, or at reset; the message momo-data must give)
CASES = {
    "reset answered by a chunk": ({"reset": 'answer({"type": "chunk", "actions": []})'},
                                  'expected a {"type":"ready"} message', 0),
    "an unknown message type": ('answer({"type": "hello"})', 'expected a {"type":"chunk"} message', 5),
    "a line that never ends": ('while True:\n    out.write("[" * (1 << 20)); out.flush()',
                               "sent an answer line longer than 32 MiB", 5),
    "a chunk of a million rows": ('out.write(\'{"type": "chunk", "actions": [\')\n'
                                  'for _ in range(1000):\n'
                                  '    out.write("[0,0,0,0,0,0,0]," * 1000)\n'
                                  'out.write("[0,0,0,0,0,0,0]]}\\n"); out.flush()',
                                  "a chunk of more than 10000 rows", 5),
    "actions as a string": ('answer({"type": "chunk", "actions": "up"})',
                            '"actions" as an array of rows', 5),
    "actions nested wrong": ('answer({"type": "chunk", "actions": [[[0.0] * 7]] * 10})',
                             "actions[0][0] values as a finite number", 5),
    "numbers as strings": ('answer({"type": "chunk", "actions": [["0.1"] * 7] * 10})',
                           "actions[0][0] values as a finite number", 5),
    "eight joints": ('answer({"type": "chunk", "actions": [msg["qpos"] + [0.0]] * 10})',
                     "chunk row 0 has more than 7 values (one per joint)", 5),
    "five joints": ('answer({"type": "chunk", "actions": [msg["qpos"][:5]] * 10})',
                    "chunk row 0 has 5 values, expected 7", 5),
    "a number that overflows": ('out.write(\'{"type": "chunk", "actions": [[1e400, 0, 0, 0, 0, 0, 0]]}\\n\'); out.flush()',
                                "number out of range", 5),
    "fractional codes": ('answer({**good(msg), "codes_sp": [1, 2.5], "codes_te": [0, 1]})',
                         "codes_sp holds 2.5, not an integer", 5),
    "negative codes": ('answer({**good(msg), "codes_sp": [1, 2], "codes_te": [0, -1]})',
                       "codes_te holds -1: codes are non-negative", 5),
    "codes that change length": ('answer({**good(msg), "codes_sp": [1, 2, 3], "codes_te": [0, 1]})',
                                 "codes_sp has 3 values, the episode's first chunk had 2", 5),
    "latents that change length": ('answer({**good(msg), "z_sp": [0.5], "z_te": [0.1, 0.2, 0.3]})',
                                   "z_te has 3 values, the episode's first chunk had 2", 5),
    "stdout closed, the process lingers": ('os.close(1); time.sleep(60)', "closed its stdout (still running)", 5),
    "an exit while a grandchild holds the pipes": (
        'subprocess.Popen(["sleep", "60", MARK]); os._exit(0)', "exited (exit code 0)", 5),
    "answers slower than timeout_s": ('time.sleep(60)', f"within {TIMEOUT} s (timeout_s)", 5),
}

FIRST = '''
if n == 1:
    answer({**good(msg), "codes_sp": [1, 2], "codes_te": [0, 1], "z_sp": [0.5], "z_te": [0.1, 0.2]})
    continue
'''


def make(tmp_path, case):
    body, _, _ = CASES[case]
    reset = READY
    if isinstance(body, dict):
        reset, body = body["reset"], 'answer(good(msg))'
    mark = f"momo-hostile-{uuid.uuid4().hex}"
    script = tmp_path / "hostile.py"
    script.write_text(textwrap.dedent(HEAD).replace("RESET", reset)
                      + textwrap.indent(textwrap.dedent(FIRST), "    ")
                      + textwrap.indent(textwrap.dedent(body), "    ")
                      + textwrap.indent("\nanswer(good(msg))\n", "    "))
    spec = tmp_path / "hostile.toml"
    spec.write_text(f'name = "hostile"\ncommand = ["{sys.executable}", "{script.name}", "{mark}"]\n'
                    f"timeout_s = {TIMEOUT}\n")
    return spec, mark


def run(spec, out, *extra):
    """momo-data rollout under wait4: its exit code, stderr, wall time and peak RSS (MB; the
    largest of momo-data and its waited-for children, so the policies here stream what they
    send instead of building it in memory)."""
    args = [str(BIN), "rollout", "--policy", str(spec), "--tasks", "pick", "--mode-scaler", "0.1",
            "--episodes", "1", "--no-images", "--duration", "2", "--query-every", "5", "--jobs", "1",
            "--out", str(out), *extra]
    t0 = time.monotonic()
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = p.stderr.read().decode()
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return p.returncode, err, time.monotonic() - t0, ru.ru_maxrss / 1024


def strays(mark):
    time.sleep(0.3)
    r = subprocess.run(["pgrep", "-f", mark], capture_output=True, text=True)
    return r.stdout.split()


@pytest.mark.parametrize("case", list(CASES))
def test_a_hostile_policy_is_exit_1_named_bounded_and_leaves_nothing(tmp_path, case):
    spec, mark = make(tmp_path, case)
    code, err, wall, rss = run(spec, tmp_path / "r")
    _, want, frame = CASES[case]
    assert code == 1, err
    assert want in err, err
    assert str(spec) in err and f"episode pick/s_0.10/episode_0.hdf5 (frame {frame})" in err, err
    assert err.count("error:") == 1, err
    assert wall < TIMEOUT + 6, wall
    assert rss < 600, rss
    assert not (tmp_path / "r").exists()
    assert not any(x.name.startswith(".r.") for x in tmp_path.iterdir())
    assert strays(mark) == [], case


def test_a_policy_that_floods_stderr_runs_to_the_end_with_its_log_capped(tmp_path):
    spec, mark = make(tmp_path, "an unknown message type")
    script = tmp_path / "hostile.py"
    text = script.read_text().replace('answer({"type": "hello"})',
                                      'sys.stderr.write(("x" * 1023 + "\\n") * 8192); sys.stderr.flush()')
    script.write_text(text)
    # 8 MiB of stderr at every query after the first: 200 MB over the episode's 20 queries
    code, err, wall, rss = run(spec, tmp_path / "r")
    assert code == 0, err
    assert rss < 600, rss
    log = tmp_path / "r" / "policy_stderr.log"
    size = log.stat().st_size
    assert 64 << 20 <= size < (64 << 20) + 4096, size
    tail = log.read_bytes()[-300:].decode()
    assert "this log stops at its cap of 64 MiB" in tail and "more bytes of stderr were left out" in tail, tail
    assert len(pq.read_table(tmp_path / "r" / "rollouts.parquet")) == 1
    assert strays(mark) == []


SLOW = '''
import json, subprocess, sys, time
inp, out = sys.stdin.buffer, sys.stdout
helper = None
for line in iter(inp.readline, b""):
    msg = json.loads(line)
    if msg["type"] == "close":
        break
    if msg["type"] == "reset":
        if helper is None:       # a grandchild in the policy's process group
            helper = subprocess.Popen(["sleep", "120", sys.argv[1]])
        out.write(json.dumps({"type": "ready"}) + "\\n"); out.flush()
        continue
    inp.read(msg["payload_bytes"])
    time.sleep(0.002)
    out.write(json.dumps({"type": "chunk", "actions": [msg["qpos"]] * 10}) + "\\n"); out.flush()
'''


def slow_policy(tmp_path):
    mark = f"momo-signal-{uuid.uuid4().hex}"
    (tmp_path / "slow.py").write_text(SLOW)
    spec = tmp_path / "slow.toml"
    spec.write_text(f'name = "slow"\ncommand = ["{sys.executable}", "slow.py", "{mark}"]\ntimeout_s = 10\n')
    return spec, mark


def tree(d):
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file() and p.name != "policy_stderr.log"}


def signal_args(spec, out, duration=2):
    return [str(BIN), "rollout", "--policy", str(spec), "--tasks", "pick,push", "--mode-scaler", "0.1,0.9",
            "--episodes", "2", "--image-size", "16x16", "--cameras", "cam_high", "--duration", str(duration),
            "--query-every", "5", "--jobs", "1", "--out", str(out)]


def test_sigterm_exits_130_leaves_nothing_and_stops_the_policys_whole_group(tmp_path):
    spec, mark = slow_policy(tmp_path)
    p = subprocess.Popen(signal_args(spec, tmp_path / "r", duration=60), stderr=subprocess.PIPE, text=True)
    time.sleep(1.5)
    assert strays(mark), "the policy's grandchild should be running"
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert not (tmp_path / "r").exists()
    assert not any(x.name.startswith(".r.") for x in tmp_path.iterdir())
    assert strays(mark) == []          # the grandchild too, within kill_tree's 1.5 s grace


def test_sigkill_at_any_point_leaves_no_output_or_a_complete_one_and_a_rerun_the_same_bytes(tmp_path):
    spec, mark = slow_policy(tmp_path)
    ref = tmp_path / "ref"
    subprocess.run(signal_args(spec, ref), check=True, capture_output=True)
    want = tree(ref)
    t0 = time.monotonic()
    subprocess.run(signal_args(spec, tmp_path / "timing"), check=True, capture_output=True)
    whole = time.monotonic() - t0
    for i, frac in enumerate((0.05, 0.3, 0.6, 0.9, 1.2)):
        out = tmp_path / f"k{i}"
        p = subprocess.Popen(signal_args(spec, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(whole * frac)
        p.kill()
        p.wait()
        if out.exists():
            assert tree(out) == want, frac          # committed: complete
        else:
            r = subprocess.run(signal_args(spec, out), capture_output=True, text=True)
            assert r.returncode == 0, r.stderr
            assert tree(out) == want, frac
        # the rerun removed the dead run's hidden sibling
        assert not any(x.name.startswith(f".k{i}.") for x in tmp_path.iterdir()), sorted(os.listdir(tmp_path))
    subprocess.run(["pkill", "-f", mark])      # a SIGKILLed parent cannot stop grandchildren
