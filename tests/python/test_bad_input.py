"""Every kind of bad input: a clear error that names the file and the field, exit code 1, and no
dataset (or staging directory) left behind. Fixtures are written with h5py."""

import os
import shutil
import subprocess

import h5py
import pytest

from conftest import BIN, momo, write_aloha_episode


def run_bad(tmp_path, src, *extra):
    out = tmp_path / "out"
    p = momo("ingest", src, "--out", out, *extra, check=False)
    assert p.returncode == 1, (p.returncode, p.stderr)
    assert not out.exists(), "a dataset was left behind"
    assert not [x for x in tmp_path.iterdir() if x.name.startswith(".out")], "staging left behind"
    assert "panicked" not in p.stderr
    return p.stderr


def one(tmp_path, **kw):
    path = tmp_path / "rec" / "pick" / "mode_a" / "episode_0.hdf5"
    write_aloha_episode(path, T=20, dof=7, cams=("cam_high",), hw=(8, 8), **kw)
    return path


def test_missing_dataset(tmp_path):
    p = one(tmp_path, omit="action")
    err = run_bad(tmp_path, tmp_path / "rec")
    assert str(p) in err and "/action" in err and "missing" in err


def test_wrong_width(tmp_path):
    p = one(tmp_path, qpos_width=6)
    err = run_bad(tmp_path, tmp_path / "rec")
    assert str(p) in err and "/observations/qpos" in err and "6" in err


def test_qpos_and_action_of_different_lengths(tmp_path):
    p = one(tmp_path, action_len=19)
    err = run_bad(tmp_path, tmp_path / "rec")
    assert str(p) in err and "/action" in err and "19 frames" in err


def test_nan_values(tmp_path):
    p = one(tmp_path, nan_at=7)
    err = run_bad(tmp_path, tmp_path / "rec")
    assert str(p) in err and "/observations/qpos" in err and "frame 7" in err


def test_truncated_file(tmp_path):
    p = one(tmp_path)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 3])
    err = run_bad(tmp_path, tmp_path / "rec")
    assert str(p) in err and "truncated" in err


def test_not_hdf5(tmp_path):
    p = one(tmp_path)
    p.write_text("this is not HDF5")
    err = run_bad(tmp_path, tmp_path / "rec")
    assert str(p) in err and "not an HDF5 file" in err


def test_unknown_mode_in_csv(tmp_path):
    one(tmp_path)
    csv = tmp_path / "rec" / "labels.csv"
    csv.write_text("episode,task,mode\npick/mode_a/episode_0.hdf5,pick,C\n")
    err = run_bad(tmp_path, tmp_path / "rec", "--annotations", csv)
    assert str(csv) in err and "line 2" in err and 'unknown mode "C"' in err


def test_episode_without_annotation(tmp_path):
    one(tmp_path)
    stray = tmp_path / "rec" / "unsorted" / "episode_9.hdf5"
    write_aloha_episode(stray, T=20, dof=7, cams=("cam_high",), hw=(8, 8))
    other = tmp_path / "rec" / "unsorted" / "episode_10.hdf5"
    shutil.copy(stray, other)
    err = run_bad(tmp_path, tmp_path / "rec")
    # Every offending episode is listed, not just the first.
    assert str(stray) in err and str(other) in err and "no annotation" in err


def test_conflicting_annotation_sources(tmp_path):
    one(tmp_path)
    csv = tmp_path / "rec" / "labels.csv"
    csv.write_text("episode,task,mode\npick/mode_a/episode_0.hdf5,pick,B\n")
    err = run_bad(tmp_path, tmp_path / "rec", "--annotations", csv)
    assert "mode conflict" in err


def test_output_exists_without_force(tmp_path):
    one(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "precious").write_text("x")
    p = momo("ingest", tmp_path / "rec", "--out", out, check=False)
    assert p.returncode == 1 and str(out) in p.stderr and "--force" in p.stderr
    assert (out / "precious").read_text() == "x"


def test_cameras_differ_between_episodes(tmp_path):
    one(tmp_path)
    write_aloha_episode(tmp_path / "rec" / "pick" / "mode_b" / "episode_1.hdf5", T=20, dof=7,
                        cams=("cam_low",), hw=(8, 8))
    err = run_bad(tmp_path, tmp_path / "rec")
    assert "episode_1.hdf5" in err and "/observations/images" in err


def test_validate_lists_every_violation(tmp_path):
    one(tmp_path)
    out = tmp_path / "ds"
    momo("ingest", tmp_path / "rec", "--out", out)
    with h5py.File(out / "robomimic.hdf5", "r+") as f:
        f["data"].attrs["total"] = 3
        f["data/demo_0"].attrs["num_samples"] = 5
        del f["mask/train"]
    p = momo("validate", out, check=False)
    assert p.returncode == 1
    for needle in ["attrs[total]", "attrs[num_samples]", "/mask/train"]:
        assert needle in p.stdout, (needle, p.stdout)


@pytest.mark.parametrize("json_flag", [[], ["--json"]])
def test_a_stdout_that_cannot_take_the_summary_is_exit_1_not_a_panic_and_a_closed_pipe_is_quiet(tmp_path, json_flag):
    momo("synth", "--out", tmp_path / "rec", "--tasks", "pick", "--episodes", "1", "--no-images", "--duration", "0.5")
    with open("/dev/full", "w") as full:  # a full disk under `> file`
        p = subprocess.run([str(BIN), "synth", "--out", tmp_path / "rec2", "--tasks", "pick", "--episodes", "1",
                            "--no-images", "--duration", "0.5", *json_flag], stdout=full, stderr=subprocess.PIPE,
                           text=True)
    assert p.returncode == 1 and "panicked" not in p.stderr, p.stderr
    assert "synth: stdout: writing the summary failed: No space left on device" in p.stderr, p.stderr
    assert (tmp_path / "rec2" / "annotations.csv").exists(), "the output was committed before the summary"
    # `| head -c0`: the reader is gone before the summary is written
    r, w = os.pipe()
    os.close(r)
    p = subprocess.run([str(BIN), "inspect", tmp_path / "rec" / "pick" / "mode_a" / "episode_0.hdf5", *json_flag], stdout=w, stderr=subprocess.PIPE, text=True)
    os.close(w)
    assert p.returncode == 0 and p.stderr == "", p.stderr
