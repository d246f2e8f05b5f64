"""The Ray driver (tools/ray/momo_ray.py) on a real Ray cluster on 127.0.0.1, started here: one
head with 2 CPUs, token authentication, no dashboard. Three shards on two workers give the
dataset one-machine ingest gives, byte for byte; a worker SIGKILLed mid-shard is retried, its
momo-data child does not outlive it, and no staging directory is left. No listener of the
cluster binds an address other than 127.0.0.1."""

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from conftest import BIN, momo
from test_scale_out import assert_same_tree

ROOT = Path(__file__).resolve().parents[2]
DRIVER = ROOT / "tools" / "ray" / "momo_ray.py"
RAY = Path(sys.executable).parent / "ray"


def listeners():
    """Local addresses of every listening TCP socket on the host (IPv4 and IPv6)."""
    out = set()
    for name, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[3] != "0A":  # LISTEN
                continue
            addr, port = f[1].split(":")
            if width == 8:
                ip = socket.inet_ntop(socket.AF_INET, bytes.fromhex(addr)[::-1])
            else:
                raw = bytes.fromhex(addr)
                ip = socket.inet_ntop(socket.AF_INET6, b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))
            out.add((ip, int(port, 16)))
    return out


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    if not RAY.exists():
        pytest.fail(f"{RAY} missing: ray is in tests/python/requirements.txt")
    # Ray's unix sockets live under the temp dir: keep its path short.
    tmp = Path(tempfile.mkdtemp(prefix="momo-ray-", dir="/tmp"))
    token = tmp / "token"
    token.write_text(secrets.token_hex(32))
    env = dict(os.environ, RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token),
               RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER="0", RAY_USAGE_STATS_ENABLED="0")
    before = listeners()
    port = free_port()
    try:
        subprocess.run([str(RAY), "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port),
                        "--num-cpus", "2", "--include-dashboard=false", "--disable-usage-stats",
                        "--temp-dir", str(tmp / "t")], env=env, check=True, capture_output=True, text=True)
        yield {"address": f"127.0.0.1:{port}", "env": env, "before": before, "tmp": tmp}
    finally:
        subprocess.run([str(RAY), "stop", "--force"], env=env, capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("rayrec")
    momo("synth", "--out", d / "rec", "--tasks", "pick,place,pour", "--episodes", "2",
         "--image-size", "96x128", "--duration", "3")
    momo("ingest", d / "rec", "--annotations", d / "rec" / "annotations.csv", "--valid-fraction", "0.34",
         "--out", d / "one")
    shutil.copytree(d / "one", d / "one_pairs")
    momo("features", d / "one_pairs")
    momo("pair-swaps", d / "one_pairs")
    return d


def driver(cluster, rec, work, out, *extra):
    return subprocess.Popen(
        [sys.executable, str(DRIVER), str(rec / "rec"), "--work", str(work), "--out", str(out), "--shards", "3",
         "--address", cluster["address"], "--momo", str(BIN), *extra, "--",
         "--annotations", str(rec / "rec" / "annotations.csv"), "--valid-fraction", "0.34"],
        env=cluster["env"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_three_shards_on_two_workers_are_byte_identical(cluster, recordings, tmp_path):
    p = driver(cluster, recordings, tmp_path / "work", tmp_path / "ds", "--pair-swaps")
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    # ingest, features and pair-swaps, each in 3 shards: the one-machine bytes
    assert_same_tree(recordings / "one_pairs", tmp_path / "ds")
    for stage in ("ingest", "features", "pair-swaps"):
        assert f"{stage} [3/3]" in err, err
    # re-running skips every finished part
    p = driver(cluster, recordings, tmp_path / "work", tmp_path / "ds2")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0 and err.count("already done") == 3, err
    assert_same_tree(recordings / "one", tmp_path / "ds2")
    # --adopt: the finished parts are moved into the dataset (equal in content, parts consumed)
    from test_adopt import assert_same_content
    p = driver(cluster, recordings, tmp_path / "work", tmp_path / "ds3", "--adopt")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0 and err.count("already done") == 3, err
    assert_same_content(recordings / "one", tmp_path / "ds3", lerobot_too=False)
    assert list((tmp_path / "work" / "parts").iterdir()) == []
    p = driver(cluster, recordings, tmp_path / "work", tmp_path / "ds3", "--adopt")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0 and "skipping" in err, err
    new = listeners() - cluster["before"]
    assert new, "the cluster opened no listener?"
    assert all(ip in ("127.0.0.1", "::ffff:127.0.0.1") for ip, _ in new), sorted(new)


def shard_processes():
    """(pid, ppid, argv) of running momo-data shard ingests."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            argv = (d / "cmdline").read_bytes().split(b"\0")
            stat = (d / "stat").read_text()
        except OSError:
            continue
        if argv and argv[0].endswith(b"momo-data") and b"--shard" in argv:
            state, ppid = stat.rsplit(")", 1)[1].split()[:2]
            if state != "Z":
                found.append((int(d.name), int(ppid), [a.decode() for a in argv if a]))
    return found


def alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_a_worker_killed_mid_shard_is_retried(cluster, recordings, tmp_path):
    work = tmp_path / "work"
    p = driver(cluster, recordings, work, tmp_path / "ds")
    victim = None
    deadline = time.time() + 120
    while victim is None and time.time() < deadline and p.poll() is None:
        for pid, ppid, argv in shard_processes():
            staging = list((work / "parts").glob(".part-*.tmp-*")) if (work / "parts").exists() else []
            if staging:
                victim = (pid, ppid, argv)
                break
        time.sleep(0.01)
    assert victim, "no shard was caught running"
    child, worker, argv = victim
    os.kill(worker, signal.SIGKILL)
    # the kernel's PR_SET_PDEATHSIG stops the orphaned child
    deadline = time.time() + 20
    while alive(child) and time.time() < deadline:
        time.sleep(0.05)
    assert not alive(child), f"momo-data {argv} outlived its killed worker"
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert_same_tree(recordings / "one", tmp_path / "ds")
    assert not [x for x in (work / "parts").iterdir() if x.name.startswith(".")]
    assert json.loads(out.strip().splitlines()[-1])["parts"] == 3


def test_data_errors_are_not_retried_and_every_failing_shard_is_named(cluster, recordings, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    shutil.copytree(recordings / "rec", tmp_path / "rec" / "rec")
    rec = tmp_path / "rec"
    momo("plan", rec / "rec", "--annotations", rec / "rec" / "annotations.csv", "--valid-fraction", "0.34",
         "--shards", "3", "--out", work / "plan.json")
    # two recordings change after planning: their shards fail with exit 1, once each
    plan = json.loads((work / "plan.json").read_text())
    for s in (0, 2):
        ep = Path(plan["episodes"][plan["shards"][s]["from"]]["path"])
        with open(ep, "ab") as f:
            f.write(b"\0" * 16)
    p = driver(cluster, rec, work, tmp_path / "ds")
    _, err = p.communicate(timeout=300)
    assert p.returncode == 1, err
    assert "2 of 3 ingest shards failed" in err and "shard 0:" in err and "shard 2:" in err, err
    assert "changed since it was planned" in err
    assert not (tmp_path / "ds").exists()
