"""`plan --emit slurm` on a real single-node Slurm (Debian's slurmctld, slurmd and munge) on
127.0.0.1, started here with its own munge key, ports and state directories: the emitted
script submits the shard job array and the dependent merge, and the dataset is byte-identical
to one-machine ingest. Skipped where Slurm is not installed (CI installs it)."""

import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest

from conftest import momo
from test_scale_out import assert_same_tree

DAEMONS = ("slurmctld", "slurmd", "munged", "sbatch")


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait(pred, timeout, what):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if pred():
            return
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def slurm():
    missing = [d for d in DAEMONS if not shutil.which(d) and not Path(f"/usr/sbin/{d}").exists()]
    if missing:
        if os.environ.get("MOMO_REQUIRE_SLURM") == "1":
            pytest.fail(f"Slurm required but missing: {missing}")
        pytest.skip(f"Slurm not installed ({', '.join(missing)}); apt-get install slurmctld slurmd munge")
    if os.geteuid() != 0:
        pytest.skip("the single-node Slurm here runs its daemons as root")
    d = Path(tempfile.mkdtemp(prefix="momo-slurm-", dir="/tmp"))
    for sub in ("state", "spool"):
        (d / sub).mkdir()
    key = d / "munge.key"
    key.write_bytes(os.urandom(128))
    key.chmod(0o600)
    sock = d / "munge.sock"
    host = socket.gethostname().split(".")[0]
    ctld, slurmd_port = free_port(), free_port()
    conf = d / "slurm.conf"
    conf.write_text(f"""ClusterName=momo
SlurmctldHost={host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort={ctld}
SlurmdPort={slurmd_port}
AuthType=auth/munge
AuthInfo=socket={sock}
CredType=cred/munge
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SlurmctldLogFile={d}/slurmctld.log
SlurmdLogFile={d}/slurmd.log
NodeName={host} NodeAddr=127.0.0.1 CPUs=2 RealMemory=4000 State=UNKNOWN
PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP
""")
    env = dict(os.environ, SLURM_CONF=str(conf))
    started = []
    try:
        subprocess.run(["munged", "--force", f"--key-file={key}", f"--socket={sock}",
                        f"--pid-file={d}/munged.pid", f"--log-file={d}/munged.log",
                        f"--seed-file={d}/munge.seed"], check=True, capture_output=True)
        started.append(d / "munged.pid")
        subprocess.run(["slurmctld", "-i"], env=env, check=True, capture_output=True)
        started.append(d / "slurmctld.pid")
        subprocess.run(["slurmd"], env=env, check=True, capture_output=True)
        started.append(d / "slurmd.pid")
        wait(lambda: b"idle" in subprocess.run(["sinfo", "-h", "-o", "%T"], env=env,
                                                capture_output=True).stdout, 30, "the Slurm node")
        yield {"env": env, "dir": d, "ports": (ctld, slurmd_port)}
    finally:
        pids = []
        for pid_file in started:
            try:
                pids.append(int(pid_file.read_text().split()[0]))
            except (OSError, ValueError):
                pass
        subprocess.run(["scontrol", "shutdown"], env=env, capture_output=True)
        for pid in pids:
            try:
                os.kill(pid, signal.SIGTERM)
            except OSError:
                pass
        # the daemons write their last state on the way out: remove their directory after
        def gone():
            return not any(Path(f"/proc/{pid}").exists() for pid in pids)
        try:
            wait(gone, 20, "the Slurm daemons to exit")
        finally:
            shutil.rmtree(d, ignore_errors=True)


def test_emitted_array_and_dependent_merge_on_slurm(slurm, tmp_path):
    momo("synth", "--out", tmp_path / "rec", "--tasks", "pick,pour", "--episodes", "2",
         "--image-size", "24x32", "--duration", "2")
    opts = ["--annotations", tmp_path / "rec" / "annotations.csv", "--valid-fraction", "0.34"]
    momo("ingest", tmp_path / "rec", *opts, "--out", tmp_path / "one")
    momo("plan", tmp_path / "rec", *opts, "--shards", "3", "--out", tmp_path / "plan.json",
         "--emit", "slurm", "--parts", tmp_path / "parts", "--dataset", tmp_path / "ds")
    p = subprocess.run(["bash", str(tmp_path / "plan.slurm.sh")], env=slurm["env"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "job array" in p.stdout and "merge: job" in p.stdout, p.stdout
    wait(lambda: (tmp_path / "ds" / "momo.json").exists()
         and not subprocess.run(["squeue", "-h"], env=slurm["env"], capture_output=True, text=True).stdout.strip(),
         120, "the array and the merge")
    assert_same_tree(tmp_path / "one", tmp_path / "ds")
    logs = sorted(p.name for p in (tmp_path / "parts.logs").glob("slurm-*.out"))
    assert len(logs) == 4, logs  # 3 array tasks and the merge, beside PARTS (which holds only parts)
    assert sorted(p.name for p in (tmp_path / "parts").iterdir()) == ["part-0", "part-1", "part-2"]
    # the same script with MERGE_ARGS=--adopt: the finished parts are skipped, then moved into
    # the dataset by the merge job
    from test_adopt import assert_same_content
    env = dict(slurm["env"], MERGE_ARGS="--adopt", DATASET=str(tmp_path / "adopted"))
    p = subprocess.run(["bash", str(tmp_path / "plan.slurm.sh")], env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    wait(lambda: (tmp_path / "adopted" / "momo.json").exists()
         and not subprocess.run(["squeue", "-h"], env=slurm["env"], capture_output=True, text=True).stdout.strip(),
         120, "the array and the adopting merge")
    assert_same_content(tmp_path / "one", tmp_path / "adopted", lerobot_too=False)
    assert list((tmp_path / "parts").iterdir()) == []
    # the daemons listen on 127.0.0.1 only
    ports = {f"{port:04X}" for port in slurm["ports"]}
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        f = line.split()
        if f[3] == "0A" and f[1].split(":")[1] in ports:
            assert f[1].split(":")[0] == "0100007F", line
