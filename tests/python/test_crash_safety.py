"""Crash safety of the one commit protocol (src/fsutil.rs) and the flag-only signal handling
(src/interrupt.rs), by fault injection at exact system calls with strace's `-e inject`:
SIGTERM/SIGINT at many `write`s of ingest, SIGKILL at every rename of `ingest --force`,
`features --force`, `pair-swaps` and `run`, two `--force` runs forced to interleave at their
commit, and a SIGKILLed `train`. After each: the output is absent, the old one or the new one,
complete and `validate`-clean; the next run leaves no hidden sibling and writes the same bytes
as a clean run; a signalled run never exits 0."""

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from conftest import BIN, ROOT, momo, wait_for_file

STRACE = shutil.which("strace")
if STRACE is None and os.environ.get("MOMO_REQUIRE_STRACE") == "1":
    raise RuntimeError("strace is required (MOMO_REQUIRE_STRACE=1) but not installed")
pytestmark = pytest.mark.skipif(STRACE is None, reason="strace not installed (.ci/run installs it)")
# Commits go through renameat2 (RENAME_NOREPLACE / RENAME_EXCHANGE); files through rename.
RENAMES = "rename,renameat,renameat2"


def tree(path):
    """{relative path: sha256} of every file below path."""
    out = {}
    for p in sorted(path.rglob("*")):
        if p.is_file():
            out[str(p.relative_to(path))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def hidden(parent):
    return sorted(p.name for p in parent.iterdir() if p.name.startswith(".") and ".tmp-" in p.name
                  or ".old-" in p.name)


def strace(inject, args, trace, cwd=None):
    """Run momo-data under strace (main thread only) with one injection; (exit code, stderr)."""
    cmd = [STRACE, "-qq", "-o", os.devnull, "-e", f"trace={trace}", "-e", inject,
           str(BIN), *map(str, args)]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=300)
    return p.returncode, p.stderr


def main_thread_calls(args, trace, cwd=None):
    """The `trace` system calls a clean run makes on its main thread, in order, as names.
    strace counts `when=` per traced thread (and would signal each thread that gets there), so
    only the main thread is traced — every commit happens there."""
    with subprocess.Popen([STRACE, "-qq", "-e", f"trace={trace}", "-o", "/dev/stderr",
                           str(BIN), *map(str, args)], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, cwd=cwd) as p:
        _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    names, main, calls = trace.split(","), None, []
    for line in err.splitlines():
        head, _, rest = line.partition(" ")
        pid = int(head) if head.isdigit() else 0
        body = rest if head.isdigit() else line
        if main is None:
            main = pid
        if pid != main or "resumed>" in body:
            continue
        for n in names:
            if body.lstrip().startswith(f"{n}("):
                calls.append(n)
    return calls


def count_calls(args, trace, cwd=None):
    """How many `trace` system calls a clean run makes on its main thread."""
    return len(main_thread_calls(args, trace, cwd))


def rename_points(args, cwd=None):
    """Every rename a clean run makes, as (system call, its number among that call's):
    strace's `when=` counts each system call on its own."""
    seen, points = {}, []
    for n in main_thread_calls(args, RENAMES, cwd):
        seen[n] = seen.get(n, 0) + 1
        points.append((n, seen[n]))
    return points


def kill_at(point, args, cwd=None):
    """Run momo-data with SIGKILL delivered at one rename point."""
    name, k = point
    return strace(f"inject={name}:signal=SIGKILL:when={k}", args, name, cwd=cwd)


def spread(total, n):
    """n call numbers spread over 1..total (always the first and the last)."""
    if total <= n:
        return list(range(1, total + 1))
    return sorted({1 + round(i * (total - 1) / (n - 1)) for i in range(n)})


@pytest.fixture(scope="module")
def rec(tmp_path_factory, bin_path):
    d = tmp_path_factory.mktemp("crash")
    momo("synth", "--out", d / "rec", "--episodes", "1", "--duration", "4",
         "--image-size", "48x64", "--tasks", "pick,wipe")
    momo("synth", "--out", d / "rec2", "--episodes", "1", "--duration", "5",
         "--image-size", "48x64", "--tasks", "pick,wipe", "--seed", "3")
    return d


def ingest_args(rec, src, out, *extra):
    return ["ingest", rec / src, "--annotations", rec / src / "annotations.csv", "--out", out,
            *extra]


def validate_ok(ds):
    p = momo("validate", ds, check=False)
    assert p.returncode == 0, p.stdout + p.stderr


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_at_any_write_of_ingest_exits_130_and_leaves_nothing(rec, tmp_path, sig):
    out = tmp_path / "ds"
    args = ingest_args(rec, "rec", out)
    total = count_calls(args, "write")
    clean = tree(out)
    shutil.rmtree(out)
    assert total > 20
    committed = 0
    for k in spread(total, 12):
        code, err = strace(f"inject=write:signal={sig}:when={k}", args, "write")
        assert code == 130, f"write {k}/{total}: exit {code}\n{err}"
        # absent, or (signal after the commit) complete: never anything in between
        if out.exists():
            committed += 1
            assert tree(out) == clean, f"write {k}/{total}: a broken {out} left behind"
            assert "committed complete" in err
            shutil.rmtree(out)
        else:
            assert "nothing was committed" in err, err
        assert hidden(tmp_path) == [], f"write {k}/{total}: {hidden(tmp_path)}"
    assert committed < 3, "the signal should mostly land before the commit"


def test_sigkill_at_every_rename_of_ingest_force_keeps_old_or_new(rec, tmp_path):
    out = tmp_path / "ds"
    momo(*ingest_args(rec, "rec2", out))
    new = tree(out)  # the replacement, written cleanly once to learn its bytes
    shutil.rmtree(out)
    momo(*ingest_args(rec, "rec", out))
    old = tree(out)
    assert old != new
    points = rename_points(ingest_args(rec, "rec2", out, "--force"))
    shutil.rmtree(out)
    momo(*ingest_args(rec, "rec", out))
    assert points
    for k in points:
        shutil.rmtree(out)
        momo(*ingest_args(rec, "rec", out))
        code, err = kill_at(k, ingest_args(rec, "rec2", out, "--force"))
        assert code == -9 or code == 137, f"rename {k}: {code} {err}"
        state = tree(out)
        assert state in (old, new), f"rename {k}: {out} is neither the old nor the new dataset"
        validate_ok(out)
        # the next run cleans up and writes the same bytes as a clean run
        p = momo(*ingest_args(rec, "rec2", out, "--force"))
        assert hidden(tmp_path) == [], (k, hidden(tmp_path), p.stderr)
        assert tree(out) == new


def test_sigkill_mid_ingest_leaves_a_sibling_the_next_run_removes(rec, tmp_path):
    out = tmp_path / "ds"
    args = ingest_args(rec, "rec", out)
    total = count_calls(args, "write")
    clean = tree(out)
    shutil.rmtree(out)
    code, _ = strace(f"inject=write:signal=SIGKILL:when={total // 2}", args, "write")
    assert code in (-9, 137)
    assert not out.exists()
    left = hidden(tmp_path)
    assert len(left) == 1 and left[0].startswith(".ds.tmp-"), left
    p = momo(*args)
    assert "removed" in p.stderr and left[0] in p.stderr, p.stderr
    assert hidden(tmp_path) == [] and tree(out) == clean


def test_features_force_and_pair_swaps_survive_sigkill_at_every_rename(rec, tmp_path):
    ds = tmp_path / "ds"
    momo(*ingest_args(rec, "rec", ds))
    fargs = ["features", ds, "--chunk", "50", "--stride", "10"]
    momo(*fargs)
    old = tree(ds / "features")
    fnew = fargs[:-1] + ["5"]
    momo(*fnew, "--force")
    new = tree(ds / "features")
    assert old != new
    points = rename_points(fnew + ["--force"])
    momo(*fargs, "--force")
    assert len(points) >= 2  # the features directory, momo.json
    for k in points:
        code, _ = kill_at(k, fnew + ["--force"])
        assert code in (-9, 137), k
        assert tree(ds / "features") in (old, new), f"rename {k}"
        validate_ok(ds)
        momo(*fargs, "--force")
        assert tree(ds / "features") == old and hidden(ds) == [] and hidden(ds / "features") == []
    # pair-swaps adds files beside features.hdf5, never into it; a kill leaves them old or new
    before = tree(ds / "features")
    momo("pair-swaps", ds)
    after = tree(ds / "features")
    assert after["features.hdf5"] == before["features.hdf5"]
    assert {"swap_pairs.parquet", "swap_pairs.hdf5"} <= set(after)
    momo("pair-swaps", ds, "--force")
    assert tree(ds / "features") == after, "pair-swaps --force is not byte-stable"
    points = rename_points(["pair-swaps", ds, "--force"])
    assert len(points) >= 3  # the two files, momo.json
    for k in points:
        code, _ = kill_at(k, ["pair-swaps", ds, "--force"])
        assert code in (-9, 137), k
        assert tree(ds / "features")["features.hdf5"] == before["features.hdf5"]
        momo("pair-swaps", ds, "--force")
        assert tree(ds / "features") == after and hidden(ds / "features") == []


def test_sigterm_in_pair_swaps_changes_nothing_or_commits_everything(rec, tmp_path):
    ds = tmp_path / "ds"
    momo(*ingest_args(rec, "rec", ds))
    momo("features", ds, "--chunk", "50", "--stride", "10")
    pristine = tmp_path / "pristine"
    shutil.copytree(ds, pristine)
    before = tree(ds)
    args = ["pair-swaps", ds]
    total = count_calls(args, "write")
    after = tree(ds)
    for k in spread(total, 6):
        shutil.rmtree(ds)
        shutil.copytree(pristine, ds)
        code, err = strace(f"inject=write:signal=SIGTERM:when={k}", args, "write")
        assert code == 130, (k, code, err)
        # untouched, or (a signal after the commit) the whole new result: never a mix
        assert tree(ds) in (before, after), f"write {k}/{total}: pair-swaps left a mix"


def test_two_force_runs_forced_to_interleave_end_with_one_complete_output(rec, tmp_path):
    out = tmp_path / "ds"
    momo(*ingest_args(rec, "rec", out))
    # the first run stops 1.5 s in its commit (the exchange) while the second one commits
    slow = subprocess.Popen([STRACE, "-qq", "-o", os.devnull, "-e", "trace=renameat2", "-e",
                             "inject=renameat2:delay_enter=1500000", str(BIN),
                             *map(str, ingest_args(rec, "rec", out, "--force"))],
                            stderr=subprocess.PIPE, text=True)
    time.sleep(0.2)
    fast = momo(*ingest_args(rec, "rec2", out, "--force"), check=False)
    _, err = slow.communicate(timeout=120)
    assert slow.returncode == 0, err
    assert fast.returncode == 0, fast.stderr
    validate_ok(out)
    assert hidden(tmp_path) == []
    m = json.loads((out / "momo.json").read_text())
    assert m["episodes"], m


def small_pipeline(tmp_path, duration, pairs):
    """synth → ingest → features (→ pair-swaps): a pipeline small enough to kill everywhere."""
    text = textwrap.dedent(f"""
        [pipeline]
        name = "small"
        [stage.recordings]
        run = "synth"
        out = "w/rec"
        episodes = 1
        duration = {duration}
        no_images = true
        tasks = "pick,wipe"
        [stage.dataset]
        run = "ingest"
        inputs = ["@recordings"]
        annotations = "@recordings/annotations.csv"
        out = "w/dataset"
        [stage.features]
        run = "features"
        dataset = "@dataset"
        chunk = 50
        stride = 10
    """)
    if pairs:
        text += '[stage.pairs]\nrun = "pair-swaps"\ndataset = "@features"\n'
    pipe = tmp_path / "p.toml"
    pipe.write_text(text)
    return pipe


def test_run_resumes_after_sigkill_at_every_rename(tmp_path, bin_path):
    pipe = small_pipeline(tmp_path, duration=4.0, pairs=True)
    clean = tmp_path / "clean"
    momo("run", pipe, "--workdir", clean)
    want = tree(clean / "w")
    points = rename_points(["run", pipe, "--workdir", tmp_path / "count"])
    total = len(points)
    assert total > 5
    for i, k in enumerate(points):
        wd = tmp_path / f"k{i}"
        code, err = kill_at(k, ["run", pipe, "--workdir", wd])
        assert code in (-9, 137), (k, code, err)
        p = momo("run", pipe, "--workdir", wd, check=False)
        assert p.returncode == 0, f"rename {k} of {total}: resume failed:\n{p.stderr}"
        got = tree(wd / "w")
        assert got == want, f"rename {k} of {total}: " + str(
            sorted(f for f in set(got) | set(want) if got.get(f) != want.get(f)))
        m = json.loads((wd / "w" / "dataset" / "momo.json").read_text())
        stages = {r["stage"] for r in m["provenance"]}
        assert {"run:dataset", "run:features", "run:pairs"} <= stages, (k, stages)
        shutil.rmtree(wd)


def test_sigkill_of_train_kills_the_trainer_and_inspect_says_it_died(rec, tmp_path):
    ds = tmp_path / "ds"
    momo(*ingest_args(rec, "rec", ds))
    pidfile = tmp_path / "child.pid"
    script = tmp_path / "slow.py"
    script.write_text(f"import os, time\nopen({str(pidfile)!r}, 'w').write(str(os.getpid()))\n"
                      "time.sleep(60)\n")
    spec = tmp_path / "slow.toml"
    spec.write_text(f'name = "slow"\ncommand = [{json.dumps(sys.executable)}, "slow.py"]\n')
    run = tmp_path / "run"
    proc = subprocess.Popen([str(BIN), "train", ds, "--trainer", spec, "--out", run],
                            stderr=subprocess.DEVNULL)
    assert wait_for_file(pidfile)
    time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    child = int(pidfile.read_text())
    deadline = time.time() + 5
    while time.time() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    with pytest.raises(ProcessLookupError):
        os.kill(child, 0)
    info = json.loads(momo("inspect", run, "--json").stdout)
    assert info["state"] == "died" and "pid" in info["cause"], info


@pytest.fixture(scope="module")
def featured(rec, tmp_path_factory):
    ds = tmp_path_factory.mktemp("train") / "ds"
    momo(*ingest_args(rec, "rec", ds))
    momo("features", ds, "--chunk", "50", "--stride", "10")
    return ds


def train_args(ds, out, *extra):
    return ["train", ds, "--trainer", "rvq", "--out", out, "--set", "iterations=3", *extra]


def test_a_signal_during_train_exits_130_with_the_run_marked_failed(featured, tmp_path):
    out = tmp_path / "run"
    total = count_calls(train_args(featured, out), "write")
    shutil.rmtree(out)
    for k in spread(total, 8):
        code, err = strace(f"inject=write:signal=SIGTERM:when={k}", train_args(featured, out),
                           "write")
        assert code == 130, (k, code, err)
        st = json.loads((out / "status.json").read_text())
        assert st["state"] in ("failed", "succeeded"), st
        if st["state"] == "failed":
            assert "interrupted" in st["cause"]
        shutil.rmtree(out)
        assert hidden(tmp_path) == []


def test_train_force_keeps_the_old_run_until_the_new_one_is_complete(featured, tmp_path):
    out = tmp_path / "run"
    momo(*train_args(featured, out, "--seed", "1"))
    new = tree(out)
    shutil.rmtree(out)
    momo(*train_args(featured, out))
    old = tree(out)
    assert old != new
    points = rename_points(train_args(featured, out, "--seed", "1", "--force"))
    assert points
    for k in points:
        code, _ = kill_at(k, train_args(featured, out, "--seed", "1", "--force"))
        assert code in (-9, 137), k
        assert tree(out) in (old, new), f"rename {k}: neither the old run nor the new one"
        momo(*train_args(featured, out, "--force"))
        assert tree(out) == old and hidden(tmp_path) == []
    # interrupted replacement: the old run stays
    total = count_calls(train_args(featured, out, "--seed", "1", "--force"), "write")
    momo(*train_args(featured, out, "--force"))
    code, _ = strace(f"inject=write:signal=SIGINT:when={total // 2}",
                     train_args(featured, out, "--seed", "1", "--force"), "write")
    assert code == 130 and tree(out) == old and hidden(tmp_path) == []


def test_sigterm_at_writes_of_force_replacements_keeps_old_or_new(rec, featured, tmp_path):
    """ingest --force and features --force: SIGTERM anywhere leaves the old output or the new."""
    out = tmp_path / "ds"
    momo(*ingest_args(rec, "rec2", out))
    new = tree(out)
    shutil.rmtree(out)
    momo(*ingest_args(rec, "rec", out))
    old = tree(out)
    args = ingest_args(rec, "rec2", out, "--force")
    total = count_calls(args, "write")
    for k in spread(total, 8):
        shutil.rmtree(out)
        momo(*ingest_args(rec, "rec", out))
        code, err = strace(f"inject=write:signal=SIGTERM:when={k}", args, "write")
        assert code == 130, (k, code, err)
        assert tree(out) in (old, new) and hidden(tmp_path) == [], k
    ds = tmp_path / "f"
    shutil.copytree(featured, ds)
    old = tree(ds / "features")
    fnew = ["features", ds, "--chunk", "50", "--stride", "5", "--force"]
    total = count_calls(fnew, "write")
    new = tree(ds / "features")
    for k in spread(total, 8):
        momo("features", ds, "--chunk", "50", "--stride", "10", "--force")
        code, err = strace(f"inject=write:signal=SIGTERM:when={k}", fnew, "write")
        assert code == 130, (k, code, err)
        assert tree(ds / "features") in (old, new) and hidden(ds) == [], k
        validate_ok(ds)


def test_sigint_at_writes_of_run_then_resume_is_byte_identical(tmp_path, bin_path):
    pipe = small_pipeline(tmp_path, duration=3.0, pairs=False)
    momo("run", pipe, "--workdir", tmp_path / "clean")
    want = tree(tmp_path / "clean" / "w")
    total = count_calls(["run", pipe, "--workdir", tmp_path / "count"], "write")
    for i, k in enumerate(spread(total, 10)):
        wd = tmp_path / f"k{i}"
        code, err = strace(f"inject=write:signal=SIGINT:when={k}", ["run", pipe, "--workdir", wd],
                           "write")
        assert code == 130, (k, code, err)
        momo("run", pipe, "--workdir", wd)
        assert tree(wd / "w") == want, k
        shutil.rmtree(wd)
