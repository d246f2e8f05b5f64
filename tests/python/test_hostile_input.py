"""Hostile input: regression tests for the allocation bombs, non-finite values, the 1-frame DTW
panic, damage read as "absent", path escapes, unchecked option values and misleading messages;
then a corpus of malformed inputs of every kind (ALOHA HDF5, MCAP, annotations CSV, pipeline
TOML, trainer specs, damaged datasets). Every case: no panic, no abort, no hang; a failure is
exit 1 (2 for a bad command line) with a message naming the file and the cause, and nothing
partial is left behind."""

import json
import random
import shutil
import subprocess
import sys
import textwrap
import zlib

import h5py
import numpy as np
import pytest

from conftest import BIN, momo, write_aloha_episode
from test_mcap import write_ros2


def run(*args, timeout=120, cwd=None):
    p = subprocess.run([str(BIN), *map(str, args)], capture_output=True, text=True,
                       timeout=timeout, cwd=cwd)
    assert p.returncode in (0, 1, 2), f"exit {p.returncode} (panic/abort?):\n{p.stderr[-2000:]}"
    assert "panicked" not in p.stderr and "RUST_BACKTRACE" not in p.stderr, p.stderr
    return p


def no_leftovers(parent):
    left = [x.name for x in parent.iterdir() if x.name.startswith(".") and ".tmp-" in x.name]
    assert not left, f"staging left behind: {left}"


def annotated(tmp_path, files, task="pick", mode="mode_a"):
    csv = tmp_path / "rec" / "annotations.csv"
    csv.parent.mkdir(parents=True, exist_ok=True)
    csv.write_text("episode,task,mode\n" + "".join(
        f"{f.relative_to(csv.parent)},{task},{mode}\n" for f in files))
    return csv


def ingest_fails(tmp_path, src, csv=None, *extra, code=1, names=None):
    out = tmp_path / "out"
    args = ["ingest", src, "--out", out, *extra] + (["--annotations", csv] if csv else [])
    p = run(*args)
    assert p.returncode == code, (p.returncode, p.stderr)
    assert not out.exists()
    no_leftovers(tmp_path)
    if names:
        assert str(names) in p.stderr, p.stderr
    return p.stderr


# -- 6: allocation bombs ------------------------------------------------------------------------

def test_declared_sizes_are_checked_before_allocating(tmp_path):
    rec = tmp_path / "rec"
    rec.mkdir()
    img = rec / "img.hdf5"
    with h5py.File(img, "w") as f:
        o = f.create_group("observations")
        o.create_group("images").create_dataset("cam_high", (100, 2 ** 20, 2 ** 20, 3), dtype="u1",
                                                 chunks=(1, 64, 64, 3))
        o.create_dataset("qpos", data=np.zeros((100, 14), "f4"))
        f.create_dataset("action", data=np.zeros((100, 14), "f4"))
    err = ingest_fails(tmp_path, rec, annotated(tmp_path, [img]), names=img)
    assert "/observations/images/cam_high" in err and "16384" in err
    img.unlink()
    long = rec / "long.hdf5"
    with h5py.File(long, "w") as f:
        o = f.create_group("observations")
        o.create_dataset("qpos", (2 ** 40, 14), dtype="f4", chunks=(1024, 14))
        f.create_dataset("action", (2 ** 40, 14), dtype="f4", chunks=(1024, 14))
    err = ingest_fails(tmp_path, rec, annotated(tmp_path, [long]), names=long)
    assert "/observations/qpos" in err and "frames" in err


def test_option_values_are_bounded(tmp_path):
    momo("synth", "--out", tmp_path / "rec", "--episodes", "1", "--duration", "2", "--no-images",
         "--tasks", "pick", "--format", "mcap")
    rec = tmp_path / "rec"
    csv = rec / "annotations.csv"
    for flag, v in [("--fps", "1e9"), ("--fps", "0"), ("--max-gap", "NaN"), ("--max-gap", "inf"),
                    ("--max-gap", "-1")]:
        err = ingest_fails(tmp_path, rec, csv, f"{flag}={v}", code=2)
        assert flag in err, err
    for v in ["1e9", "-5", "NaN", "0"]:
        p = run("synth", "--out", tmp_path / "s", f"--duration={v}")
        assert p.returncode == 2 and "--duration" in p.stderr, p.stderr
        assert not (tmp_path / "s").exists()
    momo("ingest", rec, "--annotations", csv, "--out", tmp_path / "ds")
    p = run("features", tmp_path / "ds", "--chunk", "4000000000")
    assert p.returncode == 2 and "--chunk" in p.stderr
    assert not (tmp_path / "ds" / "features").exists()


def small_dataset(tmp_path):
    """A 3 s one-task synth dataset at tmp_path/ds."""
    momo("synth", "--out", tmp_path / "rec", "--episodes", "1", "--duration", "3", "--no-images",
         "--tasks", "pick")
    ds = tmp_path / "ds"
    momo("ingest", tmp_path / "rec", "--annotations", tmp_path / "rec" / "annotations.csv", "--out", ds)
    return ds


# -- 7: non-finite values -----------------------------------------------------------------------

def test_non_finite_joint_values_are_rejected_on_every_source(tmp_path):
    h5 = tmp_path / "src.hdf5"
    write_aloha_episode(h5, T=60, dof=14, cams=())
    with h5py.File(h5, "a") as f:
        q = f["observations/qpos"][:]
        q[30, 3] = np.nan
        f["observations/qpos"][...] = q
    rec = tmp_path / "rec"
    rec.mkdir()
    mcap = write_ros2(rec / "nan.mcap", h5)
    err = ingest_fails(tmp_path, rec, annotated(tmp_path, [mcap]), names=mcap)
    assert "non-finite" in err and "/follower_left/joint_states" in err and "forearm_roll" in err
    assert "stamped" in err


def test_validate_and_features_reject_non_finite_arrays(tmp_path):
    ds = small_dataset(tmp_path)
    with h5py.File(ds / "robomimic.hdf5", "a") as f:
        a = f["data/demo_0/actions"][:]
        a[10, 2] = np.inf
        f["data/demo_0/actions"][...] = a
    p = run("validate", ds)
    assert p.returncode == 1 and "/data/demo_0/actions" in p.stdout + p.stderr
    assert "non-finite" in p.stdout + p.stderr
    p = run("features", ds)
    assert p.returncode == 1 and "/data/demo_0/actions" in p.stderr and "frame 10" in p.stderr
    assert not (ds / "features").exists()
    no_leftovers(ds)


# -- 8: 1-frame episodes ------------------------------------------------------------------------

def test_one_frame_episodes_pass_every_stage_without_panic(tmp_path):
    rec = tmp_path / "rec"
    files = []
    for i, (mode, T) in enumerate([("mode_a", 1), ("mode_b", 150), ("mode_a", 150), ("mode_b", 1)]):
        p = rec / "pick" / mode / f"ep{i}.hdf5"
        write_aloha_episode(p, T=T, dof=14, cams=(), seed=i)
        files.append(p)
    ds = tmp_path / "ds"
    momo("ingest", rec, "--out", ds)
    momo("features", ds, "--pad")
    for strategy in ("phase", "dtw"):
        momo("pair-swaps", ds, "--strategy", strategy, "--force")
    momo("validate", ds)


# -- 9: damage is an error, never "absent" ------------------------------------------------------

def test_a_damaged_images_group_is_never_read_as_no_cameras(tmp_path):
    src = tmp_path / "ep.hdf5"
    write_aloha_episode(src, T=20, hw=(16, 16))
    with h5py.File(src) as f:
        addr = h5py.h5o.get_info(f["observations/images"].id).addr
    data = src.read_bytes()
    for k in range(64):
        d = bytearray(data)
        d[addr + k] ^= 0xFF
        bad = tmp_path / "bad.hdf5"
        bad.write_bytes(d)
        p = run("inspect", bad, "--json")
        if p.returncode == 0:
            cams = [c["name"] for c in json.loads(p.stdout)["episode"]["cameras"]]
            assert cams == ["cam_high", "cam_low"], f"byte {k}: cameras {cams}"
        else:
            assert p.returncode == 1 and str(bad) in p.stderr, (k, p.stderr)


def test_validate_names_a_truncated_robomimic_file_as_damaged(tmp_path):
    ds = small_dataset(tmp_path)
    rm = ds / "robomimic.hdf5"
    rm.write_bytes(rm.read_bytes()[: rm.stat().st_size // 3])
    p = run("validate", ds)
    out = p.stdout + p.stderr
    assert p.returncode == 1 and "robomimic.hdf5" in out
    assert "/data: missing group" not in out


# -- 10: paths ----------------------------------------------------------------------------------

@pytest.mark.parametrize("task", ["..", "a/b", "a\\b", "x\ty"])
def test_task_names_are_checked_where_they_enter(tmp_path, task):
    p = run("synth", "--out", tmp_path / "out", "--tasks", task, "--no-images")
    assert p.returncode == 2 and "--tasks" in p.stderr
    assert list(tmp_path.iterdir()) == []
    rec = tmp_path / "rec"
    ep = rec / "ep.hdf5"
    write_aloha_episode(ep, T=20, dof=7, cams=())
    csv = rec / "annotations.csv"
    csv.write_text(f'episode,task,mode\nep.hdf5,"{task}",A\n')
    err = ingest_fails(tmp_path, rec, csv, names=csv)
    assert "line 2" in err and "task" in err


def test_a_trainer_artifact_linking_outside_the_run_is_refused(tmp_path):
    ds = small_dataset(tmp_path)
    script = tmp_path / "link.py"
    script.write_text(textwrap.dedent("""
        import json, os
        m = json.load(open(os.environ["MOMO_MANIFEST"]))
        os.symlink("/etc/hostname", os.path.join(m["output_dir"], "metrics.json"))
        print(json.dumps({"type": "artifact", "kind": "metrics", "path": "metrics.json"}))
    """))
    spec = tmp_path / "link.toml"
    spec.write_text(f'name = "link"\ncommand = [{json.dumps(sys.executable)}, "link.py"]\n')
    p = run("train", ds, "--trainer", spec, "--out", tmp_path / "run")
    assert p.returncode == 1 and "outside the run directory" in p.stderr, p.stderr
    st = json.loads((tmp_path / "run" / "status.json").read_text())
    assert st["state"] == "failed"


def test_report_figure_names_do_not_collide(tmp_path):
    rec = tmp_path / "rec"
    momo("synth", "--out", rec, "--episodes", "1", "--duration", "3", "--no-images",
         "--tasks", "a.b,a_b", "--mode-scaler", "0.1,0.9")
    ds = tmp_path / "ds"
    momo("ingest", rec, "--annotations", rec / "annotations.csv", "--out", ds)
    momo("report", ds, "--out", tmp_path / "report")
    figs = sorted(p.name for p in (tmp_path / "report" / "figures").iterdir()
                  if p.name.startswith("trajectories_a"))
    stems = {f.rsplit(".", 1)[0] for f in figs}
    assert len(stems) == 2, figs


# -- 13: messages -------------------------------------------------------------------------------

def test_messages_name_the_real_source_once(tmp_path):
    p = run("ingest", tmp_path / "nope", "--out", tmp_path / "out")
    assert p.returncode == 1
    assert p.stderr.count("No such file or directory") == 1, p.stderr
    # an empty task cell is not "not in the annotations CSV"
    rec = tmp_path / "rec"
    write_aloha_episode(rec / "ep.hdf5", T=20, dof=7, cams=())
    (rec / "annotations.csv").write_text("episode,task,mode\nep.hdf5,,A\n")
    err = ingest_fails(tmp_path, rec, rec / "annotations.csv")
    assert "empty task" in err and "not in the annotations CSV" not in err
    # a truncated MCAP is unreadable, not unannotated
    shutil.rmtree(rec)
    momo("synth", "--out", rec, "--episodes", "1", "--duration", "2", "--no-images", "--tasks",
         "pick", "--format", "mcap")
    m = next(rec.rglob("*.mcap"))
    m.write_bytes(m.read_bytes()[: m.stat().st_size // 2])
    err = ingest_fails(tmp_path, rec, rec / "annotations.csv", names=m.relative_to(tmp_path.parent)
                       if False else None)
    assert "could not be read" in err and "without a usable annotation" not in err
    assert m.name in err


def test_a_metadata_conflict_does_not_blame_a_csv_that_was_not_given(tmp_path):
    h5 = tmp_path / "src.hdf5"
    write_aloha_episode(h5, T=60, dof=14, cams=())
    d = tmp_path / "rec" / "pick" / "mode_b"
    d.mkdir(parents=True)
    write_ros2(d / "e.mcap", h5, metadata={"task": "pick", "mode": "A"})
    err = ingest_fails(tmp_path, tmp_path / "rec")
    assert "mode conflict" in err and "CSV" not in err, err


# -- the corpus ---------------------------------------------------------------------------------

def flips(data, n, seed):
    rng = random.Random(seed)
    for _ in range(n):
        d = bytearray(data)
        k = rng.randrange(len(d))
        d[k] ^= 1 << rng.randrange(8)
        yield k, bytes(d)


def check_case(tmp_path, what, args, bad_name, allow_ok=True):
    """One corpus case: exit 0 (the damage was in data), or 1/2 naming the file; never more."""
    out = tmp_path / "out"
    if out.exists():
        shutil.rmtree(out)
    p = run(*args, "--out", out) if "--out" not in args and args[0] in ("ingest",) else run(*args)
    if p.returncode == 0:
        assert allow_ok, f"{what}: accepted"
        if args[0] == "ingest":
            v = run("validate", out)
            assert v.returncode == 0, f"{what}: accepted but invalid:\n{v.stdout}"
    else:
        assert bad_name in p.stderr + p.stdout, f"{what}: error does not name {bad_name}:\n{p.stderr}"
        assert "error" in p.stderr or "violation" in p.stdout + p.stderr, (what, p.stderr)
        if args[0] == "ingest":
            assert not out.exists(), what
    no_leftovers(tmp_path)
    return p.returncode


def test_malformed_input_corpus(tmp_path):
    cases = 0
    # ALOHA HDF5: bit flips anywhere and truncations
    rec = tmp_path / "rec"
    ep = rec / "pick" / "mode_a" / "ep.hdf5"
    write_aloha_episode(ep, T=30, dof=14, cams=("cam_high",), hw=(16, 16), compress=True)
    good = ep.read_bytes()
    for k, d in flips(good, 40, 1):
        ep.write_bytes(d)
        check_case(tmp_path, f"aloha flip at {k}", ["ingest", rec], "ep.hdf5")
        cases += 1
    for frac in (0.0, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99):
        ep.write_bytes(good[: int(len(good) * frac)])
        check_case(tmp_path, f"aloha cut at {frac}", ["ingest", rec], "ep.hdf5", allow_ok=False)
        cases += 1
    shutil.rmtree(rec)
    # MCAP: flips and truncations
    momo("synth", "--out", rec, "--episodes", "1", "--duration", "2", "--image-size", "16x16",
         "--tasks", "pick", "--format", "mcap")
    m = next(p for p in rec.rglob("*.mcap") if "mode_a" in str(p))
    for other in rec.rglob("*.mcap"):
        if other != m:
            other.unlink()
    csv = rec / "annotations.csv"
    csv.write_text(f"episode,task,mode\n{m.relative_to(rec)},pick,A\n")
    good = m.read_bytes()
    for k, d in flips(good, 25, 2):
        m.write_bytes(d)
        check_case(tmp_path, f"mcap flip at {k}", ["ingest", rec, "--annotations", csv], m.name)
        cases += 1
    for frac in (0.0, 0.05, 0.2, 0.5, 0.8, 0.97):
        m.write_bytes(good[: int(len(good) * frac)])
        check_case(tmp_path, f"mcap cut at {frac}", ["ingest", rec, "--annotations", csv], m.name)
        cases += 1
    m.write_bytes(good)
    # annotations CSV
    bad_csvs = [
        "", "episode\n", "task,mode\n", "episode,task,mode,colour\n",
        f"episode,task,mode\n{m.relative_to(rec)},pick,C\n",
        f"episode,task,mode,mode_scaler\n{m.relative_to(rec)},pick,A,1.5\n",
        f"episode,task,mode,mode_scaler\n{m.relative_to(rec)},pick,A,0.1\n",
        f"episode,task,mode\n{m.relative_to(rec)},pick,A\n{m.relative_to(rec)},pick,A\n",
        "episode,task,mode\nmissing.mcap,pick,A\n",
        f"episode,task,mode\n{m.relative_to(rec)},../x,A\n",
        f"episode,task,mode\n{m.relative_to(rec)},a\x01b,A\n",
        f'episode,task,mode\n{m.relative_to(rec)},"pi\nck",A\n',
        f"episode,task,mode,split\n{m.relative_to(rec)},pick,A,test\n",
        f"episode,task,mode,segment_start,segment_end\n{m.relative_to(rec)},pick,A,50,10\n",
        f"episode,task,mode,segment_start\n{m.relative_to(rec)},pick,A,x\n",
        f"episode,task,mode\n{m.relative_to(rec)},pick\n",
    ]
    for i, text in enumerate(bad_csvs):
        csv.write_text(text)
        check_case(tmp_path, f"csv {i}: {text!r}", ["ingest", rec, "--annotations", csv],
                   "annotations.csv", allow_ok=False)
        cases += 1
    csv.write_text(f"episode,task,mode\n{m.relative_to(rec)},pick,A\n")
    ds = tmp_path / "ds"
    momo("ingest", rec, "--annotations", csv, "--out", ds)
    # pipeline TOML
    tomls = [
        "[pipeline\n", "[pipeline]\nname = 1\n", "[stage.a]\nrun = \"nope\"\n",
        "[pipeline]\nname='x'\n[stage.a]\nrun='ingest'\nout='o'\ncolour=1\n",
        "[pipeline]\nname='x'\n[stage.a]\nrun='features'\ndataset='@b'\n",
        "[pipeline]\nname='x'\n[stage.a]\nrun='features'\ndataset='@a'\n",
        "[pipeline]\nname='x'\n[stage.a]\nrun='features'\ndataset='d'\nchunk='big'\n",
        "[pipeline]\nname='x'\n[stage.a]\nrun='features'\ndataset='d'\nchunk=-3\n",
        "[pipeline]\nname='x'\n[stage.a]\nrun='synth'\nout='o'\n[stage.b]\nrun='synth'\nout='o'\n",
        "[pipeline]\nname='x'\n[stage.a]\nrun='synth'\nout='o'\nforce=true\n",
        "[pipeline]\nname='x'\n[stage.a]\nrun='synth'\n",
        "[pipeline]\nname='x'\nstage = 3\n",
        "\x00\x01\x02",
        "[pipeline]\nname='x'\n[stage.a]\nrun='synth'\nout='o'\nduration=1e9\n",
    ]
    for i, text in enumerate(tomls):
        f = tmp_path / f"p{i}.toml"
        f.write_text(text)
        wd = tmp_path / f"wd{i}"
        p = run("run", f, "--workdir", wd)
        assert p.returncode in (1, 2) and f.name in p.stderr, (text, p.stderr)
        cases += 1
    # trainer specs
    specs = [
        "", "name = 3\n", "command = []\n", "name = 'x'\ncommand = []\n",
        "name = 'x'\ncommand = ['/nonexistent/trainer']\n",
        "name = 'x'\ncommand = ['true']\ntimeout_s = -1\n",
        "name = 'x'\ncommand = ['true']\nparams = 3\n",
        "name = 'x'\ncommand = ['true']\ncolour = 1\n",
        "name = 'x'\ncommand = ['true']\nenv = { A = 1 }\n",
        "name = 'x'\ncommand = ['true']\n",  # exits 0 without artifacts: still a valid run
    ]
    for i, text in enumerate(specs):
        f = tmp_path / f"s{i}.toml"
        f.write_text(text)
        p = run("train", ds, "--trainer", f, "--out", tmp_path / f"run{i}")
        if p.returncode != 0:
            assert f.name in p.stderr or f"run{i}" in p.stderr, (text, p.stderr)
        cases += 1
    # damaged datasets for validate / features / report
    pristine = tmp_path / "pristine"
    shutil.copytree(ds, pristine)
    targets = ["robomimic.hdf5", "momo.json", "lerobot/meta/info.json"]
    targets += [str(p.relative_to(ds)) for p in sorted((ds / "lerobot").rglob("*.parquet"))][:2]
    for t in targets:
        good = (pristine / t).read_bytes()
        for k, d in flips(good, 3, zlib.crc32(t.encode())):
            (ds / t).write_bytes(d)
            for cmd in (["validate", ds], ["features", ds, "--force"]):
                p = run(*cmd)
                if p.returncode != 0:
                    # the damaged file, or the file whose check the damage broke (a flipped key
                    # in momo.json is reported where the key is looked up)
                    said = p.stdout + p.stderr
                    assert t.rsplit("/", 1)[-1] in said or str(ds) + "/" in said, \
                        (t, k, cmd[0], p.stdout, p.stderr)
                cases += 1
            (ds / t).write_bytes(good)
        (ds / t).write_bytes(good[: len(good) // 2])
        p = run("validate", ds)
        assert p.returncode == 1, (t, "cut in half but valid")
        cases += 1
        (ds / t).write_bytes(good)
    print(f"{cases} malformed cases")
    assert cases >= 100
