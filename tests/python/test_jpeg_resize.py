"""The camera path's accuracy contract: a JPEG frame shrunk by `--image-size` is within ±2 of
OpenCV's `cv2.resize(cv2.imdecode(frame), INTER_AREA)` in every channel of every pixel, whatever
the size (odd sizes too) and chroma subsampling (4:4:4, 4:2:2, 4:2:0, grayscale), on the default
planes path (src/imaging/jpeg_planes.rs: component planes rebuilt by the decoder's IDCT at their
own sampling, area-averaged with the decoder's chroma upsampling folded into the weights, colour
converted at the output size, with the clamp's effect on out-of-gamut pixels added back), which
is why this is a contract, not bit-equality. The full decode (zune-jpeg, then the RGB resampler;
`MOMO_JPEG_FULL=1`, and the path of frames too close to the output size) is held to the ±3 it
measures (±2 on grayscale). Frames are encoded by OpenCV (the recorders' encoder) and stored the
way the ALOHA recorders store them, with h5py."""

import h5py
import numpy as np
import pytest

from conftest import momo

SAMPLING = {
    "444": "IMWRITE_JPEG_SAMPLING_FACTOR_444",
    "422": "IMWRITE_JPEG_SAMPLING_FACTOR_422",
    "420": "IMWRITE_JPEG_SAMPLING_FACTOR_420",
}


def scene(h, w, seed):
    """A camera-like frame: smooth shading, anti-aliased discs and bars in saturated and dull
    colours, a fine texture patch and sensor noise (HWC uint8)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    s = max(h, w)
    img = np.stack([120 + 70 * np.sin(3 * xx / s + seed), 100 + 60 * np.cos(4 * yy / s),
                    140 + 50 * np.sin(2 * (xx + yy) / s)], -1)
    for k in range(7):
        cy, cx, r = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(0.04, 0.18) * s
        col = [255, 0, 0] if k == 0 else [0, 40, 255] if k == 1 else rng.uniform(0, 255, 3)
        a = np.clip(r - np.hypot(yy - cy, xx - cx), 0, 1)[..., None]
        img = img * (1 - a) + np.asarray(col, float) * a
    y0, x0 = h // 3, w // 5
    bar = (slice(y0, y0 + max(2, h // 10)), slice(x0, x0 + w // 2))
    img[bar] = [250, 250, 30]
    t = (slice(h // 2, h // 2 + h // 4), slice(w // 2, w // 2 + w // 4))
    img[t] = 128 + 60 * np.sign(np.sin(yy[t] * 1.3) * np.sin(xx[t] * 1.7))[..., None]
    img += rng.normal(0, 3, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def flat_scene(h, w, seed):
    """A mostly flat frame (HWC uint8): each 16 x 16 tile one muted colour, so that most blocks
    are DC-only and the planes path weighs only the few blocks with detail on top of a grid of
    flat ones, plus two saturated anti-aliased discs (the gamut correction on that path)."""
    rng = np.random.default_rng(seed)
    tiles = rng.uniform(50, 200, ((h + 15) // 16, (w + 15) // 16, 3))
    img = np.repeat(np.repeat(tiles, 16, 0), 16, 1)[:h, :w].copy()
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    for col in ([255, 20, 0], [0, 30, 255]):
        cy, cx, r = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(0.05, 0.12) * max(h, w)
        a = np.clip(r - np.hypot(yy - cy, xx - cx), 0, 1)[..., None]
        img = img * (1 - a) + np.asarray(col, float) * a
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def encode(frame, sampling, quality):
    import cv2
    params = [cv2.IMWRITE_JPEG_QUALITY, quality]
    if sampling == "gray":
        frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    else:
        params += [cv2.IMWRITE_JPEG_SAMPLING_FACTOR, getattr(cv2, SAMPLING[sampling])]
    ok, buf = cv2.imencode(".jpg", frame, params)
    assert ok
    return buf.ravel()


def write_jpeg_episode(path, jpegs):
    """An ALOHA episode with COMPRESS=True (zero-padded cv2 JPEG rows, /compress_len)."""
    T = len(jpegs)
    padded = max(len(j) for j in jpegs)
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as root:
        root.attrs["sim"] = False
        root.attrs["compress"] = True
        img = root.create_group("observations/images")
        arr = np.zeros((T, padded), np.uint8)
        for t, j in enumerate(jpegs):
            arr[t, :len(j)] = j
        img.create_dataset("cam_high", data=arr, chunks=(1, padded))
        root.create_dataset("compress_len", data=np.array([[len(j) for j in jpegs]], np.float32))
        root["observations/qpos"] = np.zeros((T, 7), np.float32)
        root["observations/qvel"] = np.zeros((T, 7), np.float32)
        root["action"] = np.zeros((T, 7), np.float32)


def opencv_reference(jpegs, size):
    import cv2
    h, w = size
    return np.stack([cv2.resize(cv2.imdecode(j, cv2.IMREAD_COLOR), (w, h), interpolation=cv2.INTER_AREA)
                     for j in jpegs]).astype(int)


CASES = [
    ((480, 640), (128, 128)),   # the ALOHA default
    ((480, 640), (96, 96)),
    ((480, 640), (60, 80)),     # one output pixel per 8×8 block
    ((480, 640), (240, 320)),
    ((481, 643), (128, 128)),   # odd frame: partial MCUs, chroma ending mid-sample
    ((97, 131), (31, 45)),      # odd both ways, fractional factors
    ((64, 48), (20, 15)),
    ((120, 160), (119, 150)),   # barely smaller: decoded in full on either path
]


def shrink_against_opencv(tmp_path, frames, sampling, dst):
    """`frames` encoded at qualities 50, 75 and 95, ingested to `dst` by momo-data: the
    per-channel differences from OpenCV's shrink of the same JPEGs."""
    jpegs = [encode(f, sampling, q) for f, q in zip(frames, [50, 75, 95])]
    rec = tmp_path / "rec"
    write_jpeg_episode(rec / "pick" / "mode_a" / "episode_0.hdf5", jpegs)
    out = tmp_path / "ds"
    momo("ingest", rec, "--out", out, "--image-size", f"{dst[0]}x{dst[1]}", "--formats", "robomimic")
    with h5py.File(out / "robomimic.hdf5", "r") as f:
        got = f["data/demo_0/obs/cam_high_image"][:].astype(int)
    ref = opencv_reference(jpegs, dst)
    assert got.shape == ref.shape == (len(frames), *dst, 3)
    return np.abs(got - ref)


def within(diff, bound):
    assert diff.max() <= bound, (diff.max(), diff.mean(), np.unravel_index(diff.argmax(), diff.shape))
    assert diff.mean() < 0.5, diff.mean()


@pytest.mark.parametrize("path", ["full", "planes"])
@pytest.mark.parametrize("sampling", ["420", "422", "444", "gray"])
@pytest.mark.parametrize("src,dst", CASES, ids=lambda v: f"{v[0]}x{v[1]}")
def test_shrunk_jpeg_frames_are_within_2_of_opencv(tmp_path, bin_path, monkeypatch, sampling, src, dst,
                                                   path):
    if path == "full":
        monkeypatch.setenv("MOMO_JPEG_FULL", "1")
    diff = shrink_against_opencv(tmp_path, [scene(*src, seed) for seed in range(3)], sampling, dst)
    # The planes path's contract is ±2. The full decode (zune-jpeg, then the RGB resampler) is
    # held to what it measures on these frames: ±3 (its upsampling rounds unlike libjpeg's).
    bound = 2 if path == "planes" and 2 * src[0] >= 3 * dst[0] and 2 * src[1] >= 3 * dst[1] else 3
    if sampling == "gray":
        bound = 2
    within(diff, bound)


PLANES_CASES = [(src, dst) for src, dst in CASES if 2 * src[0] >= 3 * dst[0] and 2 * src[1] >= 3 * dst[1]]


@pytest.mark.parametrize("sampling", ["420", "422", "444", "gray"])
@pytest.mark.parametrize("src,dst", PLANES_CASES, ids=lambda v: f"{v[0]}x{v[1]}")
def test_mostly_flat_frames_are_within_2_of_opencv(tmp_path, bin_path, sampling, src, dst):
    """The planes path's other way through: frames whose blocks are mostly flat are shrunk as a
    grid of one sample per block plus the detail of the rest. Same contract. (Frames barely
    larger than the output are decoded in full: the test above holds that path.)"""
    within(shrink_against_opencv(tmp_path, [flat_scene(*src, seed) for seed in range(3)], sampling, dst), 2)
