"""`merge --adopt`: the parts' files moved into the dataset instead of rewritten. For ALOHA
(LeRobot PNG and video cameras) and MCAP ingests sharded N ∈ {1, 3, 7} ways, the adopted dataset
holds what the one-machine dataset holds — every frame and value read back by the real LeRobot,
`stats.json` and `momo.json` byte for byte, every Robomimic demo through its external link, read by
h5py and by robomimic's SequenceDataset (also with the dataset moved, from another working
directory) — and `validate` is clean. A SIGKILL at every rename leaves PARTS whole or the dataset
complete once the next run has rolled the journal back or forward."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

from conftest import BIN, momo, write_aloha_episode
from test_lerobot import LeRobot
from test_mcap import annotations, write_ros2

STRACE = shutil.which("strace")


def shard(tmp, inputs, opts, n, name):
    """plan → every shard; returns (plan path, parts dir)."""
    plan = tmp / f"{name}.plan.json"
    momo("plan", *inputs, *opts, "--shards", n, "--out", plan)
    parts = tmp / f"{name}.parts"
    for k in range(n):
        momo("ingest", "--plan", plan, "--shard", f"{k}/{n}", "--out", parts / f"part-{k}")
    return plan, parts


def h5_tree(path):
    """{object path: (attrs, array)} of every group and dataset, links followed."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(g, p):
            out[p] = ({k: np.asarray(v).tolist() for k, v in g.attrs.items()}, None)
            for k in g:
                x = g[k]
                if isinstance(x, h5py.Group):
                    visit(x, f"{p}/{k}")
                else:
                    out[f"{p}/{k}"] = ({k2: np.asarray(v).tolist() for k2, v in x.attrs.items()},
                                       x[()].tobytes() + str(x.dtype).encode() + str(x.shape).encode())
        visit(f, "")
    return out


def assert_same_content(one, adopted, lerobot_too=True):
    """Equal in content: momo.json and the LeRobot metadata byte for byte, every Robomimic object
    through the links, every LeRobot item as the real LeRobot reads it."""
    assert (one / "momo.json").read_bytes() == (adopted / "momo.json").read_bytes()
    if (one / "robomimic.hdf5").exists():
        with h5py.File(adopted / "robomimic.hdf5", "r") as f:
            link = f["data"].get("demo_0", getlink=True)
            assert isinstance(link, h5py.ExternalLink) and not Path(link.filename).is_absolute()
        a, b = h5_tree(one / "robomimic.hdf5"), h5_tree(adopted / "robomimic.hdf5")
        assert sorted(a) == sorted(b)
        assert [k for k in a if a[k] != b[k]] == []
    if (one / "lerobot").exists():
        for rel in ("meta/stats.json", "meta/tasks.parquet"):
            assert (one / "lerobot" / rel).read_bytes() == (adopted / "lerobot" / rel).read_bytes(), rel
        ia, ib = (json.loads((d / "lerobot/meta/info.json").read_text()) for d in (one, adopted))
        assert ia == ib
        if lerobot_too:
            lerobot = LeRobot("0.6.1")  # the current release reads both
            da, db = lerobot("digest", one / "lerobot"), lerobot("digest", adopted / "lerobot")
            assert da == db
    v = momo("validate", adopted, "--json")
    assert json.loads(v.stdout)["violations"] == []


@pytest.fixture(scope="module")
def aloha(tmp_path_factory):
    """Bimanual ALOHA recordings, two cameras: 2 tasks × 2 modes × 2 episodes (8 episodes)."""
    d = tmp_path_factory.mktemp("adopt_aloha")
    momo("synth", "--out", d / "rec", "--tasks", "pick,place", "--episodes", "2", "--dof", "14",
         "--image-size", "24x32", "--duration", "1.6")
    return d / "rec"


@pytest.mark.parametrize("images", ["png", "video"])
@pytest.mark.parametrize("n", [1, 3, 7])
def test_adopted_aloha_equals_one_machine(tmp_path, aloha, images, n):
    opts = ["--annotations", aloha / "annotations.csv", "--valid-fraction", "0.34",
            "--lerobot-images", images]
    momo("ingest", aloha, *opts, "--out", tmp_path / "one")
    plan, parts = shard(tmp_path, [aloha], opts, n, "s")
    r = momo("merge", plan, parts, "--out", tmp_path / "adopted", "--adopt", "--json")
    s = json.loads(r.stdout)
    assert s["adopted"] is True and s["parts"] == n
    assert list(parts.iterdir()) == []  # the parts are consumed
    adopted = tmp_path / "adopted"
    assert sorted(p.name for p in (adopted / "robomimic").iterdir()) == [f"part-{k}.hdf5" for k in range(n)]
    assert_same_content(tmp_path / "one", adopted)


def test_adopted_next_obs_and_format_subsets(tmp_path, aloha):
    for extra in (["--next-obs", "--formats", "robomimic"], ["--formats", "lerobot"]):
        opts = ["--annotations", aloha / "annotations.csv", *extra]
        name = "-".join(x.strip("-") for x in extra)
        one = tmp_path / f"one-{name}"
        momo("ingest", aloha, *opts, "--out", one)
        plan, parts = shard(tmp_path, [aloha], opts, 3, name)
        momo("merge", plan, parts, "--out", tmp_path / name, "--adopt")
        assert_same_content(one, tmp_path / name, lerobot_too=False)
    with h5py.File(tmp_path / "next-obs-formats-robomimic" / "robomimic.hdf5", "r") as f:
        assert "next_obs" in f["data/demo_0"]


@pytest.fixture(scope="module")
def mcaps(tmp_path_factory):
    """Eight ROS 2 MCAP recordings (JPEG and raw cameras) with their annotations."""
    d = tmp_path_factory.mktemp("adopt_mcap")
    rows = []
    for i in range(8):
        h5 = d / f"e{i}.hdf5"
        write_aloha_episode(h5, T=60 + 7 * i, dof=7, cams=("cam_high",), hw=(16, 16), seed=i)
        write_ros2(d / f"r{i}.mcap", h5, cams={"cam_high": "jpeg" if i % 2 else "raw_rgb8"}, seed=i)
        rows.append((f"r{i}.mcap", ["pick", "pour"][i % 2], "AB"[(i // 2) % 2]))
    return sorted(d.glob("*.mcap")), annotations(d / "a.csv", rows)


@pytest.mark.parametrize("n", [1, 3, 7])
def test_adopted_mcap_equals_one_machine(tmp_path, mcaps, n):
    inputs, ann = mcaps
    opts = ["--annotations", ann, "--valid-fraction", "0.25"]
    momo("ingest", *inputs, *opts, "--out", tmp_path / "one")
    plan, parts = shard(tmp_path, inputs, opts, n, "m")
    momo("merge", plan, parts, "--out", tmp_path / "adopted", "--adopt")
    assert_same_content(tmp_path / "one", tmp_path / "adopted")


def test_robomimic_reads_every_demo_through_the_links_after_a_move(tmp_path, aloha):
    import robomimic.utils.obs_utils as ObsUtils
    from robomimic.utils.dataset import SequenceDataset

    opts = ["--annotations", aloha / "annotations.csv", "--valid-fraction", "0.34"]
    momo("ingest", aloha, *opts, "--out", tmp_path / "one")
    plan, parts = shard(tmp_path, [aloha], opts, 3, "s")
    momo("merge", plan, parts, "--out", tmp_path / "adopted", "--adopt")
    moved = tmp_path / "elsewhere" / "deeper" / "dataset"
    moved.parent.mkdir(parents=True)
    shutil.move(tmp_path / "adopted", moved)
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    ObsUtils.initialize_obs_utils_with_obs_specs(
        {"obs": {"low_dim": ["qpos", "qvel", "effort"], "rgb": ["cam_high_image"]}})
    keys = ("qpos", "qvel", "effort", "cam_high_image")

    def every_item(path):
        ds = SequenceDataset(hdf5_path=str(path), obs_keys=keys, dataset_keys=("actions", "rewards", "dones"),
                             seq_length=10, hdf5_cache_mode=None, load_next_obs=False,
                             filter_by_attribute="train")
        items = [ds[i] for i in range(len(ds))]
        return len(ds), [np.concatenate([it["actions"].ravel()] + [it["obs"][k].ravel().astype(np.float32)
                                                                   for k in keys]) for it in items]

    here = os.getcwd()
    try:
        os.chdir(elsewhere)
        n_one, one = every_item(tmp_path / "one" / "robomimic.hdf5")
        n_ad, ad = every_item(os.path.relpath(moved / "robomimic.hdf5"))
    finally:
        os.chdir(here)
    assert n_one == n_ad > 0
    assert all(np.array_equal(a, b) for a, b in zip(one, ad))
    # our own readers follow the links from the moved directory and another working directory
    r = subprocess.run([str(BIN), "validate", str(moved), "--json"], capture_output=True, text=True,
                       cwd=elsewhere)
    assert r.returncode == 0 and json.loads(r.stdout)["violations"] == [], r.stderr
    momo("features", moved)
    momo("inspect", moved)


def test_a_missing_part_file_is_named_by_validate(tmp_path, aloha):
    opts = ["--annotations", aloha / "annotations.csv"]
    plan, parts = shard(tmp_path, [aloha], opts, 3, "s")
    momo("merge", plan, parts, "--out", tmp_path / "adopted", "--adopt")
    (tmp_path / "adopted" / "robomimic" / "part-1.hdf5").unlink()
    r = momo("validate", tmp_path / "adopted", check=False)
    assert r.returncode == 1 and "external link to robomimic/part-1.hdf5" in r.stdout + r.stderr


def test_adopt_refuses_strays_and_leaves_parts_untouched(tmp_path, aloha):
    opts = ["--annotations", aloha / "annotations.csv", "--lerobot-images", "video"]
    plan, parts = shard(tmp_path, [aloha], opts, 3, "s")
    before = sorted(str(p.relative_to(parts)) for p in parts.rglob("*"))
    stray = parts / "part-1" / "lerobot" / "data" / "chunk-000" / "file-009.parquet"
    stray.write_bytes(b"x")
    r = momo("merge", plan, parts, "--out", tmp_path / "adopted", "--adopt", check=False)
    assert r.returncode == 1 and "part-1/lerobot/data/chunk-000/file-009.parquet: holds no episode" in r.stderr
    stray.unlink()
    assert sorted(str(p.relative_to(parts)) for p in parts.rglob("*")) == before
    assert not (tmp_path / "adopted").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".adopted")]
    # --force over an existing dataset: replaced only once the adopted one is complete
    (tmp_path / "adopted").mkdir()
    (tmp_path / "adopted" / "old").write_text("old")
    r = momo("merge", plan, parts, "--out", tmp_path / "adopted", "--adopt", check=False)
    assert r.returncode == 1 and "exists" in r.stderr
    momo("merge", plan, parts, "--out", tmp_path / "adopted", "--adopt", "--force")
    assert not (tmp_path / "adopted" / "old").exists() and (tmp_path / "adopted" / "momo.json").exists()


@pytest.mark.skipif(not Path("/dev/shm").is_dir() or os.stat("/dev/shm").st_dev == os.stat("/tmp").st_dev,
                    reason="no second filesystem to merge across")
def test_adopt_across_filesystems_stops_before_moving(tmp_path, aloha):
    opts = ["--annotations", aloha / "annotations.csv"]
    plan, parts = shard(tmp_path, [aloha], opts, 2, "s")
    before = sorted(str(p.relative_to(parts)) for p in parts.rglob("*"))
    out = Path(f"/dev/shm/momo-adopt-{os.getpid()}") / "ds"
    try:
        r = momo("merge", plan, parts, "--out", out, "--adopt", check=False)
        assert r.returncode == 1 and "different filesystems" in r.stderr and "without --adopt" in r.stderr
        assert not out.exists()
    finally:
        shutil.rmtree(out.parent, ignore_errors=True)
    assert sorted(str(p.relative_to(parts)) for p in parts.rglob("*")) == before


def files_of(d):
    return {str(p.relative_to(d)): p.read_bytes() for p in d.rglob("*") if p.is_file()}


def fault_setup(tmp_path, aloha):
    """For the fault-injection tests: a one-machine ingest at tmp_path/one, a 3-way plan, and
    fresh() to put a pristine copy of its parts at work/parts (returns (plan, work, fresh))."""
    assert STRACE, "strace is required (MOMO_REQUIRE_STRACE=1)"
    opts = ["--annotations", aloha / "annotations.csv", "--valid-fraction", "0.34", "--lerobot-images", "video"]
    momo("ingest", aloha, *opts, "--out", tmp_path / "one")
    plan, pristine = shard(tmp_path, [aloha], opts, 3, "s")
    work = tmp_path / "work"
    work.mkdir()

    def fresh():
        for d in work.iterdir():
            shutil.rmtree(d)
        shutil.copytree(pristine, work / "parts")
    return plan, work, fresh


KILL_AT = "renameat2,unlink,unlinkat,rmdir"


def calls_of(args, cwd):
    """The journal/move/commit renames and the removals after them of a clean `merge --adopt`, in
    order, as (syscall, its ordinal among calls of that name, the call line)."""
    p = subprocess.run([STRACE, "-qq", "-e", f"trace={KILL_AT}", "-o", "/dev/stderr", str(BIN), *map(str, args)],
                       capture_output=True, text=True, cwd=cwd, timeout=300)
    assert p.returncode == 0, p.stderr
    seen, out = {}, []
    for line in p.stderr.splitlines():
        name = line.partition("(")[0]
        if name in KILL_AT.split(","):
            seen[name] = seen.get(name, 0) + 1
            out.append((name, seen[name], line))
    return out


@pytest.mark.skipif(STRACE is None and os.environ.get("MOMO_REQUIRE_STRACE") != "1",
                    reason="strace not installed (.ci/run installs it)")
def test_sigkill_at_every_rename_then_the_next_run_finishes_or_rolls_back(tmp_path, aloha):
    plan, work, fresh = fault_setup(tmp_path, aloha)


    fresh()
    whole = files_of(work / "parts")
    args = ["merge", plan, "parts", "--out", "ds", "--adopt"]
    calls = calls_of(args, work)
    renames = [c for c in calls if c[0] == "renameat2"]
    # the journal, one move per file (3 Robomimic files, 3 data files, 3 × 2 videos), the commit
    assert len(renames) == 1 + 3 + 3 + 6 + 1, renames
    commit = calls.index(renames[-1])
    after = calls[commit + 1:]
    assert after, "the parts' leftovers and the journal are removed after the commit"
    # every rename, then the first and the last removal after the commit
    points = [(calls.index(c), c) for c in renames] + [(commit + 1, after[0]), (len(calls) - 1, after[-1])]
    one = files_of(tmp_path / "one")
    for i, (name, nth, line) in points:
        fresh()
        p = subprocess.run([STRACE, "-qq", "-o", os.devnull, "-e", f"trace={name}", "-e",
                            f"inject={name}:signal=SIGKILL:when={nth}", str(BIN), *map(str, args)],
                           capture_output=True, text=True, cwd=work, timeout=300)
        assert p.returncode != 0, line
        committed = (work / "ds").exists()
        assert committed == (i > commit), line
        if committed:
            # the dataset is complete already; the next run removes the leftovers
            assert_same_content(tmp_path / "one", work / "ds", lerobot_too=False)
        elif nth % 2:
            # the next run is a plain merge: it rolls the moves back, then copies
            momo("merge", plan, work / "parts", "--out", work / "copy")
            assert files_of(work / "parts") == whole, line
            assert files_of(work / "copy") == one, line
            shutil.rmtree(work / "copy")
        r = momo("merge", plan, work / "parts", "--out", work / "ds", "--adopt", "--json")
        assert json.loads(r.stdout)["adopted"] is True
        if committed:
            assert "finished an interrupted merge --adopt" in r.stderr, (line, r.stderr)
        assert list((work / "parts").iterdir()) == [], line
        assert [p.name for p in work.iterdir() if p.name.startswith(".")] == [], line
        assert_same_content(tmp_path / "one", work / "ds", lerobot_too=False)



@pytest.mark.skipif(STRACE is None and os.environ.get("MOMO_REQUIRE_STRACE") != "1",
                    reason="strace not installed (.ci/run installs it)")
def test_merges_racing_on_one_parts_give_one_dataset_and_clear_refusals(tmp_path, aloha):
    """A `merge --adopt` held up mid-move (strace delays its first move by 4 s): a second one
    into the same --out, one into another --out and a copying merge all exit 1 saying the
    parts are being merged, touching nothing; the first ends with the one-machine dataset and
    PARTS consumed once."""
    assert STRACE, "strace is required (MOMO_REQUIRE_STRACE=1)"
    opts = ["--annotations", aloha / "annotations.csv", "--lerobot-images", "video"]
    momo("ingest", aloha, *opts, "--out", tmp_path / "one")
    plan, parts = shard(tmp_path, [aloha], opts, 3, "s")
    # renameat2 #1 is the journal's; #2 the first move
    first = subprocess.Popen([STRACE, "-qq", "-o", os.devnull, "-e", "trace=renameat2", "-e",
                              "inject=renameat2:delay_enter=4000000:when=2", str(BIN), "merge", str(plan),
                              str(parts), "--out", str(tmp_path / "ds"), "--adopt"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        journal = parts / ".adopt.json"
        for _ in range(200):
            if journal.exists():
                break
            subprocess.run(["sleep", "0.02"])
        assert journal.exists(), "the first merge wrote its journal"
        before = files_of(parts)
        for out, extra, want in [(tmp_path / "ds", ["--adopt"], "another merge of these parts is running"),
                                 (tmp_path / "other", ["--adopt"], "another merge of these parts is running"),
                                 (tmp_path / "copy", [], "a merge --adopt of these parts is running")]:
            r = momo("merge", plan, parts, "--out", out, *extra, check=False)
            assert r.returncode == 1 and f"{parts}: {want}" in r.stderr, (out, r.stderr)
            assert r.stderr.count("error:") == 1 and "wait for it to end" in r.stderr
            if out != tmp_path / "ds":
                assert not out.exists()
        assert files_of(parts) == before, "a refused merge moved nothing"
    finally:
        out, err = first.communicate(timeout=120)
    assert first.returncode == 0, err
    assert_same_content(tmp_path / "one", tmp_path / "ds", lerobot_too=False)
    assert list(parts.iterdir()) == []
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    # PARTS is consumed: a later merge finds nothing to adopt, and says so
    r = momo("merge", plan, parts, "--out", tmp_path / "again", "--adopt", check=False)
    assert r.returncode == 1 and not (tmp_path / "again").exists()


@pytest.mark.skipif(STRACE is None and os.environ.get("MOMO_REQUIRE_STRACE") != "1",
                    reason="strace not installed (.ci/run installs it)")
def test_a_full_disk_during_merge_adopt_exits_1_with_parts_whole_then_the_next_merge_succeeds(tmp_path, aloha):
    """ENOSPC injected at the journal's write, at writes of the metadata (first, middle, last)
    and at the commit's rename: exit 1 naming the lack of space, every part file back (by
    content), no journal or temp file in PARTS, nothing at --out; then, with space, the merge
    gives the one-machine dataset."""
    plan, work, fresh = fault_setup(tmp_path, aloha)

    fresh()
    whole = files_of(work / "parts")
    args = ["merge", plan, "parts", "--out", "ds", "--adopt"]
    p = subprocess.run([STRACE, "-qq", "-e", "trace=write,renameat2", "-o", "/dev/stderr", str(BIN), *map(str, args)],
                       capture_output=True, text=True, cwd=work, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = [line for line in p.stderr.splitlines() if line.startswith(("write(", "renameat2("))]
    calls = [line.partition("(")[0] for line in lines]
    # the writes of files (the summary on stdout comes after the commit)
    writes = [i for i, line in enumerate(lines) if line.startswith("write(") and not line.startswith(("write(1,", "write(2,"))]
    renames = [i for i, c in enumerate(calls) if c == "renameat2"]
    assert writes and writes[0] < renames[0], "the journal is written before it is renamed into place"
    nth = lambda i: calls[:i + 1].count(calls[i])
    points = [("write", 1)] + [("write", nth(i)) for i in (writes[len(writes) // 2], writes[-1])
                               if i > renames[0]] + [("renameat2", len(renames))]
    assert len(points) >= 3, points
    for name, k in points:
        fresh()
        shutil.rmtree(work / "ds", ignore_errors=True)
        p = subprocess.run([STRACE, "-qq", "-o", os.devnull, "-e", f"trace={name}", "-e",
                            f"inject={name}:error=ENOSPC:when={k}", str(BIN), *map(str, args)],
                           capture_output=True, text=True, cwd=work, timeout=300)
        assert p.returncode == 1, (name, k, p.stderr[-2000:])
        assert "No space left on device" in p.stderr, (name, k, p.stderr[-2000:])
        assert files_of(work / "parts") == whole, (name, k)
        assert [x.name for x in (work / "parts").iterdir() if x.name.startswith(".")] == [], (name, k)
        assert not (work / "ds").exists() and [x.name for x in work.iterdir() if x.name.startswith(".")] == []
        momo("merge", plan, work / "parts", "--out", work / "ds", "--adopt")
        assert_same_content(tmp_path / "one", work / "ds", lerobot_too=False)
        assert list((work / "parts").iterdir()) == []


@pytest.mark.skipif(shutil.which("chattr") is None, reason="no chattr (e2fsprogs)")
def test_adopt_of_a_part_directory_that_cannot_be_written_stops_before_moving(tmp_path, aloha):
    """An immutable part directory (chattr +i: even root cannot rename out of it) is named
    before anything moves; PARTS stays whole and the merge succeeds once it is writable."""
    opts = ["--annotations", aloha / "annotations.csv"]
    plan, parts = shard(tmp_path, [aloha], opts, 2, "s")
    whole = files_of(parts)
    locked = parts / "part-1" / "lerobot" / "data" / "chunk-000"
    if subprocess.run(["chattr", "+i", locked], capture_output=True).returncode != 0:
        pytest.skip("this filesystem has no immutable attribute")
    try:
        r = momo("merge", plan, parts, "--out", tmp_path / "ds", "--adopt", check=False)
        assert r.returncode == 1, r.stderr
        assert f"{locked}: merge --adopt moves the parts' files out of this directory, but it cannot be written" in r.stderr
        assert "without --adopt" in r.stderr and r.stderr.count("error:") == 1
        assert files_of(parts) == whole and not (tmp_path / "ds").exists()
        assert [p.name for p in parts.iterdir() if p.name.startswith(".")] == []
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    finally:
        subprocess.run(["chattr", "-i", locked], check=True)
    momo("merge", plan, parts, "--out", tmp_path / "ds", "--adopt")
    assert list(parts.iterdir()) == []
