"""ROS 2 MCAP input, with files written by the official Python writer (mcap + mcap-ros2-support):
the same recording as an ALOHA HDF5 episode ingests to the same dataset; bad files fail cleanly."""

import hashlib
import json
import random
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
from mcap_ros2.writer import Writer

from conftest import momo, write_aloha_episode

HDR = "=" * 80 + "\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
JOINT_STATE = "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n" + HDR
IMAGE = ("std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\n"
         "uint32 step\nuint8[] data\n" + HDR)
COMPRESSED = "std_msgs/Header header\nstring format\nuint8[] data\n" + HDR

# ALOHA 2 (Interbotix aloha/constants.py)
LEADER_OPEN, LEADER_CLOSE = 0.8298, -0.0552
FPOS_OPEN, FPOS_CLOSE = 0.0579, 0.0440
FJOINT_OPEN, FJOINT_CLOSE = 1.6214, 0.6197
NAMES = ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper",
         "left_finger", "right_finger"]
BASE = 1_700_000_000 * 10 ** 9


def stamp(ns):
    return {"sec": int(ns // 10 ** 9), "nanosec": int(ns % 10 ** 9)}


def follower_msg(q, v, e, names):
    finger = q[6] * (FPOS_OPEN - FPOS_CLOSE) + FPOS_CLOSE
    vals = {n: (q[i], v[i], e[i]) for i, n in enumerate(NAMES[:6])}
    vals["gripper"] = (q[6] * (FJOINT_OPEN - FJOINT_CLOSE) + FJOINT_CLOSE, 0.0, e[6])
    vals["left_finger"] = (finger, v[6] * (FPOS_OPEN - FPOS_CLOSE), 0.0)
    vals["right_finger"] = (-finger, 0.0, 0.0)
    return names, [vals[n][0] for n in names], [vals[n][1] for n in names], [vals[n][2] for n in names]


def leader_msg(a, names):
    vals = {n: a[i] for i, n in enumerate(NAMES[:6])}
    vals["gripper"] = a[6] * (LEADER_OPEN - LEADER_CLOSE) + LEADER_CLOSE
    vals["left_finger"] = vals["right_finger"] = 0.0
    return names, [vals[n] for n in names], [0.0] * len(names), [0.0] * len(names)


def write_ros2(path, h5, joint_hz=50, jitter_ms=0.0, cams=None, metadata=None, seed=0, drop=None,
               leader=True, rename=None, stamps=None, zero_stamps=False, skip=None, spoil=None):
    """An MCAP in the Interbotix ALOHA ROS 2 layout from the arrays of an ALOHA HDF5 episode.
    Joint states at `joint_hz` (linearly interpolated between the 50 Hz frames), names in a
    shuffled order per topic; cameras: {name: kind} with kind raw_rgb8 | raw_bgr8_padded |
    jpeg | png, at 50 Hz on the frame times. `skip(t_ns)` drops every message at that time;
    `spoil(k, data)` replaces frame k's compressed bytes."""
    rng = random.Random(seed)
    with h5py.File(h5, "r") as f:
        qpos, qvel, eff, act = (f[k][:].astype(np.float64) for k in
                                ("observations/qpos", "observations/qvel", "observations/effort", "action"))
        frames = {c: f[f"observations/images/{c}"][:] for c in (cams or {})}
    T, dof = qpos.shape
    sides = ["left", "right"][: dof // 7]
    with open(path, "wb") as fh:
        w = Writer(fh)
        js = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        img = w.register_msgdef("sensor_msgs/msg/Image", IMAGE)
        cimg = w.register_msgdef("sensor_msgs/msg/CompressedImage", COMPRESSED)
        n_joint = int(round((T - 1) / 50 * joint_hz)) + 1
        names = {}
        for s in sides:
            for who in ("follower", "leader"):
                nm = list(NAMES)
                rng.shuffle(nm)
                names[(who, s)] = nm
        for k in range(n_joint):
            t_ns = round(k * 1e9 / joint_hz)
            if 0 < k < n_joint - 1:
                t_ns += round(rng.uniform(-jitter_ms, jitter_ms) * 1e6)
            if stamps:
                t_ns = stamps(k, t_ns)
            if skip and skip(t_ns):
                continue
            x = min(max(t_ns / 1e9 * 50, 0), T - 1)
            i = min(int(np.floor(x)), T - 2)
            wgt = x - i
            lerp = lambda a: a[i] + (a[i + 1] - a[i]) * wgt
            q, v, e, a = lerp(qpos), lerp(qvel), lerp(eff), lerp(act)
            for si, s in enumerate(sides):
                sl = slice(7 * si, 7 * si + 7)
                hdr = {"stamp": stamp(0 if zero_stamps else BASE + t_ns), "frame_id": ""}
                n, p, vv, ee = follower_msg(q[sl], v[sl], e[sl], names[("follower", s)])
                if rename and s == "left":
                    n = [rename.get(x, x) for x in n]
                topic = f"/follower_{s}/joint_states"
                if drop != topic:
                    w.write_message(topic, js, {"header": hdr, "name": n, "position": p, "velocity": vv,
                                                "effort": ee}, log_time=BASE + t_ns + 100_000,
                                    publish_time=BASE + t_ns, sequence=k)
                if leader:
                    n, p, vv, ee = leader_msg(a[sl], names[("leader", s)])
                    w.write_message(f"/leader_{s}/joint_states", js,
                                    {"header": hdr, "name": n, "position": p, "velocity": vv, "effort": ee},
                                    log_time=BASE + t_ns + 100_000, publish_time=BASE + t_ns, sequence=k)
        for c, kind in (cams or {}).items():
            for k in range(T):
                t_ns = round(k * 1e9 / 50)
                if skip and skip(t_ns):
                    continue
                hdr = {"stamp": stamp(BASE + t_ns), "frame_id": c}
                fr = frames[c][k]
                h, wd = fr.shape[:2]
                if kind == "raw_rgb8":
                    msg = {"header": hdr, "height": h, "width": wd, "encoding": "rgb8", "is_bigendian": 0,
                           "step": wd * 3, "data": fr.tobytes()}
                    topic, schema = f"/{c}/camera/color/image_rect_raw", img
                elif kind == "raw_bgr8_padded":
                    pad = np.zeros((h, wd * 3 + 8), np.uint8)
                    pad[:, : wd * 3] = fr[..., ::-1].reshape(h, wd * 3)
                    msg = {"header": hdr, "height": h, "width": wd, "encoding": "bgr8", "is_bigendian": 0,
                           "step": wd * 3 + 8, "data": pad.tobytes()}
                    topic, schema = f"/{c}/camera/color/image_rect_raw", img
                else:
                    ext = ".jpg" if kind == "jpeg" else ".png"
                    ok, enc = cv2.imencode(ext, np.ascontiguousarray(fr[..., ::-1]))   # cv2 takes BGR
                    assert ok
                    data = enc.tobytes() if spoil is None else spoil(k, enc.tobytes())
                    msg = {"header": hdr, "format": "rgb8; jpeg compressed bgr8" if kind == "jpeg" else "png",
                           "data": data}
                    topic, schema = f"/{c}/camera/color/image_rect_raw/compressed", cimg
                w.write_message(topic, schema, msg, log_time=BASE + t_ns + 200_000, publish_time=BASE + t_ns)
        if metadata:
            w.add_metadata("momo", metadata)
        w.finish()
    return path


def annotations(path, rows):
    path.write_text("episode,task,mode\n" + "".join(f"{e},{t},{m}\n" for e, t, m in rows))
    return path


def rm_arrays(ds):
    with h5py.File(Path(ds) / "robomimic.hdf5", "r") as f:
        d = f["data/demo_0"]
        return {k: d[k][:] for k in ("actions", "obs/qpos", "obs/qvel", "obs/effort")}, \
            {k: d["obs"][k][:] for k in d["obs"] if k.endswith("_image")}


CAMS = {"cam_high": "raw_rgb8", "cam_low": "raw_bgr8_padded", "cam_left_wrist": "jpeg", "cam_right_wrist": "png"}


def test_python_written_mcap_ingests_like_the_aloha_hdf5_episode(tmp_path, bin_path):
    h5 = tmp_path / "h5" / "episode_0.hdf5"
    write_aloha_episode(h5, T=90, dof=14, cams=tuple(CAMS), hw=(48, 64))
    mc = tmp_path / "mc" / "episode_0.mcap"
    mc.parent.mkdir()
    write_ros2(mc, h5, joint_hz=100, cams=CAMS)
    momo("ingest", h5, "--annotations", annotations(tmp_path / "a1.csv", [("h5/episode_0.hdf5", "pick", "A")]),
         "--out", tmp_path / "ds_h5", "--formats", "robomimic")
    momo("ingest", mc, "--annotations", annotations(tmp_path / "a2.csv", [("mc/episode_0.mcap", "pick", "A")]),
         "--out", tmp_path / "ds_mc", "--formats", "robomimic,lerobot")
    a, ia = rm_arrays(tmp_path / "ds_h5")
    b, ib = rm_arrays(tmp_path / "ds_mc")
    for k in a:
        assert a[k].shape == b[k].shape, k
        np.testing.assert_allclose(b[k], a[k], atol=2e-6, rtol=0, err_msg=k)
    assert set(ia) == set(ib) == {f"{c}_image" for c in CAMS}
    for c, kind in CAMS.items():
        x, y = ia[f"{c}_image"].astype(int), ib[f"{c}_image"].astype(int)
        if kind == "jpeg":
            assert np.abs(x - y).mean() < 6, c
        else:
            assert np.array_equal(x, y), c
    # resized on the way in (MCAP frames are resized as their chunk is decoded): the same bytes
    momo("ingest", h5, "--annotations", tmp_path / "a1.csv", "--out", tmp_path / "r_h5",
         "--formats", "robomimic", "--image-size", "24x32")
    momo("ingest", mc, "--annotations", tmp_path / "a2.csv", "--out", tmp_path / "r_mc",
         "--formats", "robomimic", "--image-size", "24x32", "--jobs", "1")
    _, ra = rm_arrays(tmp_path / "r_h5")
    _, rb = rm_arrays(tmp_path / "r_mc")
    for c, kind in CAMS.items():
        x, y = ra[f"{c}_image"].astype(int), rb[f"{c}_image"].astype(int)
        assert x.shape == y.shape == (90, 24, 32, 3)
        if kind == "jpeg":
            assert np.abs(x - y).mean() < 6, c
        else:
            assert np.array_equal(x, y), c
    m = json.loads((tmp_path / "ds_mc" / "momo.json").read_text())
    rec = m["episodes"][0]["recording"]
    assert m["episodes"][0]["source_sha256"] == hashlib.sha256(mc.read_bytes()).hexdigest()
    assert rec["format"] == "mcap" and rec["frames"] == 90
    roles = {t["role"]: t for t in rec["topics"]}
    assert roles["follower_left"]["rate_hz"] == pytest.approx(100, rel=1e-6)
    assert roles["camera.cam_high"]["messages"] == 90
    assert m["joint_names"][:7] == ["left_waist", "left_shoulder", "left_elbow", "left_forearm_roll",
                                     "left_wrist_angle", "left_wrist_rotate", "left_gripper"]


def test_jittered_stamps_interpolate_within_tolerance_and_zero_stamps_use_log_time(tmp_path, bin_path):
    h5 = tmp_path / "episode_0.hdf5"
    write_aloha_episode(h5, T=120, dof=7, cams=("cam_high",), hw=(16, 16))
    with h5py.File(h5, "r+") as f:           # a smooth trajectory, so interpolation error is small
        t = np.arange(120)[:, None] / 50.0
        f["observations/qpos"][...] = np.sin(2 * t + np.arange(7)) * 0.5 + 0.5
        f["action"][...] = np.cos(1.5 * t + np.arange(7)) * 0.5 + 0.5
    ref = {}
    with h5py.File(h5, "r") as f:
        ref["qpos"], ref["action"] = f["observations/qpos"][:], f["action"][:]
    for name, kw in (("jit", {"jitter_ms": 1.5}), ("zero", {"zero_stamps": True})):
        mc = tmp_path / f"{name}.mcap"
        write_ros2(mc, h5, joint_hz=100, cams={"cam_high": "raw_rgb8"}, **kw)
        ann = annotations(tmp_path / f"{name}.csv", [(mc.name, "pour", "B")])
        momo("ingest", mc, "--annotations", ann, "--out", tmp_path / f"ds_{name}", "--formats", "robomimic")
        b, _ = rm_arrays(tmp_path / f"ds_{name}")
        n = len(b["obs/qpos"])
        assert n in (119, 120)
        np.testing.assert_allclose(b["obs/qpos"], ref["qpos"][:n], atol=2e-3)
        np.testing.assert_allclose(b["actions"], ref["action"][:n], atol=2e-3)


def test_synth_mcap_matches_synth_aloha_and_inspect(tmp_path, bin_path):
    for fmt in ("aloha", "mcap"):
        momo("synth", "--out", tmp_path / fmt, "--format", fmt, "--tasks", "pick", "--episodes", "1",
             "--image-size", "24x32", "--cameras", "cam_high", "--duration", "4", "--dof", "14")
    info = json.loads(momo("inspect", tmp_path / "mcap" / "pick" / "mode_a" / "episode_0.mcap", "--json").stdout)
    rec = info["recording"]
    assert rec["profile"] == "ros2" and rec["metadata"]["momo"] == {"task": "pick", "mode": "A", "mode_scaler": "0.9"}
    rates = {t["topic"]: t["rate_hz"] for t in rec["topics"]}
    assert rates["/follower_left/joint_states"] == pytest.approx(100, rel=0.01)
    assert rates["/cam_high/camera/color/image_rect_raw/compressed"] == pytest.approx(30, rel=0.01)
    assert rec["dof"] == 14
    # no CSV: annotations come from the momo metadata record (and agree with the directory)
    momo("ingest", tmp_path / "mcap", "--out", tmp_path / "ds_mcap", "--formats", "robomimic,lerobot")
    momo("ingest", tmp_path / "aloha", "--out", tmp_path / "ds_aloha", "--formats", "robomimic")
    ma = json.loads((tmp_path / "ds_mcap" / "momo.json").read_text())
    assert [(e["task"], e["mode"], e["mode_scaler"]) for e in ma["episodes"]] == [("pick", "A", 0.9), ("pick", "B", 0.1)]
    with h5py.File(tmp_path / "ds_mcap" / "robomimic.hdf5") as f, h5py.File(tmp_path / "ds_aloha" / "robomimic.hdf5") as g:
        for d in ("demo_0", "demo_1"):
            x, y = f[f"data/{d}/obs/qpos"][:], g[f"data/{d}/obs/qpos"][:]
            assert abs(len(x) - len(y)) <= 1
            n = min(len(x), len(y))
            np.testing.assert_allclose(x[:n], y[:n], atol=0.02)    # ±1 ms stamp jitter at ≤ 3 rad/s
        # every LeRobot PNG holds its Robomimic frame, the 30 Hz camera's repeats included
        import pyarrow.parquet as pq
        t = pq.read_table(sorted((tmp_path / "ds_mcap" / "lerobot" / "data").rglob("*.parquet")),
                          columns=["observation.images.cam_high", "episode_index", "frame_index"]).to_pylist()
        repeats = 0
        for row in t:
            rgb = f[f"data/demo_{row['episode_index']}/obs/cam_high_image"][row["frame_index"]]
            png = cv2.imdecode(np.frombuffer(row["observation.images.cam_high"]["bytes"], np.uint8), cv2.IMREAD_UNCHANGED)
            assert np.array_equal(png[..., ::-1], rgb), row["frame_index"]
            if row["frame_index"] > 0:
                repeats += np.array_equal(rgb, f[f"data/demo_{row['episode_index']}/obs/cam_high_image"][row["frame_index"] - 1])
        assert len(t) == sum(len(f[f"data/{d}/obs/qpos"]) for d in ("demo_0", "demo_1"))
        assert 0.3 < repeats / len(t) < 0.5    # 30 Hz on a 50 Hz grid: two frames in five repeat


def test_topic_overrides_and_metadata_conflicts(tmp_path, bin_path):
    h5 = tmp_path / "e.hdf5"
    write_aloha_episode(h5, T=40, dof=7, cams=("cam_high",), hw=(16, 16))
    mc = tmp_path / "m" / "episode_0.mcap"
    mc.parent.mkdir()
    write_ros2(mc, h5, cams={"cam_high": "raw_rgb8"}, metadata={"task": "look", "mode": "B"})
    # metadata alone
    momo("ingest", mc, "--out", tmp_path / "ds1", "--formats", "robomimic")
    m = json.loads((tmp_path / "ds1" / "momo.json").read_text())
    assert (m["episodes"][0]["task"], m["episodes"][0]["mode"]) == ("look", "B")
    # CSV disagrees → error, nothing written
    ann = annotations(tmp_path / "a.csv", [("m/episode_0.mcap", "look", "A")])
    p = momo("ingest", mc, "--annotations", ann, "--out", tmp_path / "ds2", check=False)
    assert p.returncode == 1 and "conflict" in p.stderr and "momo" in p.stderr
    assert not (tmp_path / "ds2").exists()
    # a camera on a non-default topic, mapped by role; the default one then is not taken
    p = momo("ingest", mc, "--out", tmp_path / "ds3", "--formats", "robomimic",
             "--topic", "camera.front=/cam_high/camera/color/image_rect_raw")
    with h5py.File(tmp_path / "ds3" / "robomimic.hdf5") as f:
        assert list(f["data/demo_0/obs"].keys()) == ["effort", "front_image", "qpos", "qvel"]
    p = momo("ingest", mc, "--out", tmp_path / "ds4", "--topic", "gripper_left=/x", check=False)
    assert p.returncode == 2 and "unknown role" in p.stderr


def test_bad_mcap_files_fail_cleanly(tmp_path, bin_path):
    h5 = tmp_path / "e.hdf5"
    write_aloha_episode(h5, T=60, dof=7, cams=("cam_high",), hw=(16, 16))
    cases = {}
    good = write_ros2(tmp_path / "good.mcap", h5, joint_hz=100, cams={"cam_high": "raw_rgb8"})
    data = good.read_bytes()
    (tmp_path / "truncated.mcap").write_bytes(data[: len(data) * 2 // 3])
    cases["truncated"] = ("truncated or corrupt", "truncated.mcap")
    write_ros2(tmp_path / "noleader.mcap", h5, cams={"cam_high": "raw_rgb8"}, leader=False)
    cases["noleader"] = ("leader_left", "missing required topic")
    write_ros2(tmp_path / "noname.mcap", h5, cams={"cam_high": "raw_rgb8"}, rename={"elbow": "elbow_joint"})
    cases["noname"] = ('joint "elbow" absent', "/follower_left/joint_states")
    write_ros2(tmp_path / "order.mcap", h5, cams={"cam_high": "raw_rgb8"},
               stamps=lambda k, t: t - 30_000_000 if k == 10 else t)
    cases["order"] = ("out of order", "/follower_left/joint_states")
    write_ros2(tmp_path / "dup.mcap", h5, cams={"cam_high": "raw_rgb8"},
               stamps=lambda k, t: round((k - 1) * 1e9 / 50) if k == 10 else t)
    cases["dup"] = ("duplicate stamp", "header.stamp")
    write_ros2(tmp_path / "gap.mcap", h5, cams={"cam_high": "raw_rgb8"},
               stamps=lambda k, t: t + 400_000_000 if k >= 20 else t)
    cases["gap"] = ("gap of", "--max-gap")
    # a schema that does not match its data: the schema announces 99 covariance values, the data has 9
    from mcap.writer import CompressionType
    with open(tmp_path / "schema.mcap", "wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE, enable_crcs=False)
        bad = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE.replace("float64[] position", "float64[] position\nfloat64[9] covariance"))
        w.write_message("/follower_left/joint_states", bad,
                        {"header": {"stamp": stamp(BASE), "frame_id": ""}, "name": NAMES, "position": [0.0] * 9,
                         "velocity": [], "effort": [], "covariance": [0.0] * 9}, log_time=BASE)
        w.finish()
    # rewrite the schema text so the file's schema no longer matches what the data holds
    raw = (tmp_path / "schema.mcap").read_bytes().replace(b"float64[9] covariance", b"float64[99] covarianc")
    (tmp_path / "schema.mcap").write_bytes(raw)
    cases["schema"] = ("does not match its schema", "/follower_left/joint_states")
    (tmp_path / "notmcap.mcap").write_bytes(b"hello, this is not an mcap file")
    cases["notmcap"] = ("not an MCAP file", "notmcap.mcap")
    for name, needles in cases.items():
        src = tmp_path / f"{name}.mcap"
        ann = annotations(tmp_path / f"{name}.csv", [(src.name, "pick", "A")])
        out = tmp_path / f"out_{name}"
        p = momo("ingest", src, "--annotations", ann, "--out", out, check=False)
        assert p.returncode == 1, (name, p.stderr)
        for n in needles:
            assert n in p.stderr, (name, n, p.stderr)
        assert "panicked" not in p.stderr
        assert not out.exists() and not list(tmp_path.glob(f".out_{name}*")), name
    # an undecodable frame (a JPEG cut short), whether resized as its chunk is decoded or not
    write_ros2(tmp_path / "badjpeg.mcap", h5, cams={"cam_high": "jpeg"},
               spoil=lambda k, b: b[:len(b) // 3] if k == 7 else b)
    ann = annotations(tmp_path / "badjpeg.csv", [("badjpeg.mcap", "pick", "A")])
    for extra in ([], ["--image-size", "8x8"]):
        out = tmp_path / "out_badjpeg"
        p = momo("ingest", tmp_path / "badjpeg.mcap", "--annotations", ann, "--out", out, *extra, check=False)
        assert p.returncode == 1, p.stderr
        for n in ("badjpeg.mcap", "/cam_high/camera/color/image_rect_raw/compressed",
                  f"stamped {BASE + 7 * 20_000_000} ns", "JPEG"):
            assert n in p.stderr, (extra, n, p.stderr)
        assert "panicked" not in p.stderr
        assert not out.exists() and not list(tmp_path.glob(".out_badjpeg*")), extra
    # inspect reports the gap and the messages it lost
    info = json.loads(momo("inspect", tmp_path / "gap.mcap", "--json").stdout)["recording"]
    fl = next(t for t in info["topics"] if t["topic"] == "/follower_left/joint_states")
    assert fl["max_gap_s"] > 0.4 and fl["dropped_estimate"] >= 15, fl
    # the gap passes with a larger limit
    ann = annotations(tmp_path / "g.csv", [("gap.mcap", "pick", "A")])
    momo("ingest", tmp_path / "gap.mcap", "--annotations", ann, "--out", tmp_path / "gap_ok", "--max-gap", "1.0")


def test_mcap_ingest_is_byte_identical_for_any_jobs(tmp_path, bin_path):
    momo("synth", "--out", tmp_path / "rec", "--format", "mcap", "--tasks", "pour", "--episodes", "2",
         "--image-size", "24x32", "--duration", "3")
    outs = []
    for j in ("1", "2"):
        out = tmp_path / f"ds{j}"
        momo("ingest", tmp_path / "rec", "--out", out, "--jobs", j)
        outs.append(out)
    files = sorted(p.relative_to(outs[0]) for p in outs[0].rglob("*") if p.is_file())
    assert len(files) >= 5
    for f in files:
        assert (outs[0] / f).read_bytes() == (outs[1] / f).read_bytes(), f


def test_split_at_gaps(tmp_path, bin_path):
    """A dropout of every topic: an error by default; with --split-at-gaps two episodes, each
    equal to its stretch of the HDF5 episode; a too-short part is left out and said so."""
    h5 = tmp_path / "e.hdf5"
    ref = write_aloha_episode(h5, T=300, dof=7, cams=("cam_high",), hw=(16, 16))
    # frames 0..99 | 0.6 s silence | frames 130..299; then a second recording with a 0.5 s
    # stretch between two gaps
    write_ros2(tmp_path / "drop.mcap", h5, cams={"cam_high": "raw_rgb8"},
               skip=lambda t: 2.0e9 <= t < 2.6e9)
    write_ros2(tmp_path / "blip.mcap", h5, cams={"cam_high": "raw_rgb8"},
               skip=lambda t: 2.0e9 <= t < 2.6e9 or 3.1e9 <= t < 3.7e9)
    ann = annotations(tmp_path / "a.csv", [("drop.mcap", "pick", "A"), ("blip.mcap", "pour", "B")])
    p = momo("ingest", tmp_path / "drop.mcap", "--annotations", ann, "--out", tmp_path / "no", check=False)
    assert p.returncode == 1 and "gap of" in p.stderr and "--max-gap" in p.stderr
    p = momo("ingest", tmp_path / "drop.mcap", tmp_path / "blip.mcap", "--annotations", ann,
             "--out", tmp_path / "ds", "--split-at-gaps", "--formats", "robomimic", "--json")
    summary = json.loads(p.stdout)
    m = json.loads((tmp_path / "ds" / "momo.json").read_text())
    eps = {e["source"]: e for e in m["episodes"]}
    assert set(eps) == {"drop.mcap#0", "drop.mcap#1", "blip.mcap#0", "blip.mcap#1"}, set(eps)
    # provenance records every setting that shaped the data
    prov = m["provenance"][0]["parameters"]
    assert prov["split_at_gaps"] is True and prov["max_gap"] == 0.25 and prov["topics"] == {}
    assert eps["drop.mcap#0"]["length"] == 100 and eps["drop.mcap#1"]["length"] == 170
    assert eps["blip.mcap#1"]["length"] == 300 - 185
    assert all(e["task"] == "pick" for s, e in eps.items() if s.startswith("drop"))
    w0, w1 = eps["drop.mcap#0"]["recording"]["window_ns"], eps["drop.mcap#1"]["recording"]["window_ns"]
    assert w0[1] < w1[0]
    assert any("blip.mcap" in n and "left out 0.48 s" in n for n in summary["notes"]), summary["notes"]
    with h5py.File(tmp_path / "ds" / "robomimic.hdf5") as f:
        for src, frames in (("drop.mcap#0", slice(0, 100)), ("drop.mcap#1", slice(130, 300))):
            d = f["data"][eps[src]["demo_key"]]
            assert np.abs(d["obs/qpos"][:] - ref["qpos"][frames]).max() < 2e-6
            assert np.abs(d["actions"][:] - ref["action"][frames]).max() < 2e-6
            assert (d["obs/cam_high_image"][:] == ref["images"]["cam_high"][frames]).all()
    momo("validate", tmp_path / "ds")
