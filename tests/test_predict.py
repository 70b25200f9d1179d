"""StereoPredictor / StereoResult: sizes, padding, input formats, depth, point clouds, lr-check, memory."""
from __future__ import annotations

import math
import struct
import warnings
from dataclasses import replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F

import lightstereo
from lightstereo import predict as predict_mod
from lightstereo.models.lightstereo import IMAGENET_MEAN, IMAGENET_STD
from lightstereo.pipeline import PRESETS, PipelineConfig
from lightstereo.pipeline import denoise as denoise_mod
from lightstereo.pipeline import scale as scale_mod
from lightstereo.pipeline.denoise import NoiseConfig
from lightstereo.pipeline.refine import lr_consistency
from lightstereo.pipeline.scale import ScaleConfig
from lightstereo.predict import StereoPredictor, StereoResult, to_rgb_float

MAX_DISP = 48


@pytest.fixture(scope="module")
def predictor() -> StereoPredictor:
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return StereoPredictor("lightstereo_s", backend="torch", pipeline="network", device="cpu", max_disp=MAX_DISP, scale=1.0)


def _pair(h: int, w: int, shift: int = 4, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    left = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    right = np.roll(left, -shift, axis=1)
    return left, right


def _by_hand(model, left_u8: np.ndarray, right_u8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalise, pad top/right by replication to a multiple of 32, run, crop: written out longhand."""
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    h, w = left_u8.shape[:2]
    ph, pw = (32 - h % 32) % 32, (32 - w % 32) % 32

    def prep(img):
        t = torch.from_numpy(img.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
        return F.pad((t - mean) / std, (0, pw, ph, 0), mode="replicate")

    with torch.no_grad():
        disp, conf = model.infer(prep(left_u8), prep(right_u8))
    return disp[0, 0, ph:ph + h, :w].numpy(), conf[0, 0, ph:ph + h, :w].numpy()


# ------------------------------------------------------------------------------------ sizes/padding

def test_odd_size_741x500_gives_exactly_that_size(predictor):
    left, right = _pair(500, 741)
    r = predictor(left, right)
    assert r.disparity.shape == (500, 741) and r.disparity.dtype == np.float32
    assert r.confidence.shape == (500, 741) and r.valid.shape == (500, 741) and r.valid.all()
    assert r.left.shape == (500, 741, 3) and np.array_equal(r.left, left)
    assert np.isfinite(r.disparity).all()
    assert 0.0 <= r.confidence.min() and r.confidence.max() <= 1.0


@pytest.mark.parametrize("h,w", [(70, 101), (64, 96), (33, 63)])
def test_output_equals_model_on_a_manually_padded_tensor(predictor, h, w):
    left, right = _pair(h, w, seed=h)
    r = predictor(left, right)
    disp, conf = _by_hand(predictor.model, left, right)
    assert r.disparity.shape == (h, w)
    np.testing.assert_array_equal(r.disparity, disp)
    np.testing.assert_array_equal(r.confidence, np.clip(conf, 0, 1))


# ---------------------------------------------------------------------------------- input formats

def test_grey_input_equals_rgb_with_three_equal_channels(predictor):
    rng = np.random.default_rng(1)
    grey_l = rng.integers(0, 256, (64, 96), dtype=np.uint8)
    grey_r = np.roll(grey_l, -3, axis=1)
    a = predictor(grey_l, grey_r)
    b = predictor(np.repeat(grey_l[..., None], 3, 2), np.repeat(grey_r[..., None], 3, 2))
    np.testing.assert_array_equal(a.disparity, b.disparity)
    assert a.left.shape == (64, 96, 3) and np.array_equal(a.left[..., 1], grey_l)
    c = predictor(grey_l[..., None], grey_r[..., None])  # [H, W, 1]
    np.testing.assert_array_equal(a.disparity, c.disparity)


def test_rgba_input_ignores_alpha(predictor):
    left, right = _pair(64, 96, seed=2)
    rng = np.random.default_rng(5)
    alpha_l = rng.integers(0, 256, (64, 96, 1), dtype=np.uint8)
    alpha_r = rng.integers(0, 256, (64, 96, 1), dtype=np.uint8)
    a = predictor(np.concatenate([left, alpha_l], 2), np.concatenate([right, alpha_r], 2))
    b = predictor(left, right)
    np.testing.assert_array_equal(a.disparity, b.disparity)
    assert np.array_equal(a.left, left)


def test_16bit_input_scaled_by_65535(predictor):
    left, right = _pair(64, 96, seed=4)
    l16, r16 = left.astype(np.uint16) * 257, right.astype(np.uint16) * 257  # 255 * 257 = 65535
    np.testing.assert_allclose(to_rgb_float(l16), to_rgb_float(left), rtol=0, atol=1e-7)
    a, b = predictor(l16, r16), predictor(left, right)
    np.testing.assert_allclose(a.disparity, b.disparity, rtol=0, atol=1e-4)
    assert np.array_equal(a.left, left)


def test_file_paths_in_every_format(predictor, tmp_path):
    from lightstereo.data.io import write_image

    left, right = _pair(64, 96, seed=6)
    ref = predictor(left, right)
    write_image(tmp_path / "l.png", left)
    write_image(tmp_path / "r.png", right)
    np.testing.assert_array_equal(predictor(tmp_path / "l.png", str(tmp_path / "r.png")).disparity, ref.disparity)
    write_image(tmp_path / "l16.png", left.astype(np.uint16) * 257)
    write_image(tmp_path / "r16.png", right.astype(np.uint16) * 257)
    np.testing.assert_allclose(predictor(tmp_path / "l16.png", tmp_path / "r16.png").disparity, ref.disparity,
                               atol=1e-4)
    alpha = np.full((64, 96, 1), 7, np.uint8)
    write_image(tmp_path / "la.png", np.concatenate([left, alpha], 2))
    write_image(tmp_path / "ra.png", np.concatenate([right, alpha], 2))
    np.testing.assert_array_equal(predictor(tmp_path / "la.png", tmp_path / "ra.png").disparity, ref.disparity)
    write_image(tmp_path / "lg.png", left[..., 0])
    write_image(tmp_path / "rg.png", right[..., 0])
    grey = predictor(tmp_path / "lg.png", tmp_path / "rg.png")
    np.testing.assert_array_equal(grey.disparity, predictor(left[..., 0], right[..., 0]).disparity)


def test_float_input_in_unit_range_equals_uint8(predictor):
    left, right = _pair(64, 96, seed=7)
    a = predictor(left.astype(np.float32) / 255, right.astype(np.float32) / 255)
    np.testing.assert_array_equal(a.disparity, predictor(left, right).disparity)


@pytest.mark.parametrize("bad,match", [
    (np.zeros((64, 96, 2), np.uint8), "expected"),
    (np.zeros((64, 96, 3), np.int32), "unsupported pixel type"),
    (np.full((64, 96, 3), 255.0, np.float32), r"must lie in \[0, 1\]"),
    (np.full((64, 96, 3), np.nan, np.float32), "finite"),
])
def test_bad_arrays_are_refused(predictor, bad, match):
    with pytest.raises(ValueError, match=match):
        predictor(bad, bad)


def test_size_mismatch_and_too_small(predictor):
    left, right = _pair(64, 96)
    with pytest.raises(ValueError, match="differ in size: 96x64 vs 95x64"):
        predictor(left, right[:, :95])
    with pytest.raises(ValueError, match="too small: 96x31"):
        predictor(left[:31], right[:31])
    small = predictor(left[:32, :32], right[:32, :32])  # the smallest accepted size
    assert small.disparity.shape == (32, 32)


def test_missing_file_and_non_image(predictor, tmp_path):
    with pytest.raises(FileNotFoundError):
        predictor(tmp_path / "nope.png", tmp_path / "nope.png")
    (tmp_path / "text.png").write_text("not an image")
    with pytest.raises(ValueError, match="not an image"):
        predictor(tmp_path / "text.png", tmp_path / "text.png")
    with pytest.raises(ValueError, match="file path or a numpy array"):
        predictor([1, 2, 3], [1, 2, 3])


# ------------------------------------------------------------------------------- depth/point cloud

def _result(disp, valid=None) -> StereoResult:
    disp = np.asarray(disp, np.float32)
    valid = np.ones(disp.shape, bool) if valid is None else valid
    left = np.arange(disp.size * 3, dtype=np.uint8).reshape(*disp.shape, 3)
    return StereoResult(disp, np.ones_like(disp), valid, left)


def test_depth_is_f_b_over_d_with_inf_for_no_depth():
    disp = np.array([[2.0, 4.0, 0.0], [8.0, -1.0, 16.0]])
    valid = np.array([[True, True, True], [True, True, False]])
    z = _result(disp, valid).depth(focal_px=100.0, baseline=0.5)
    assert z.dtype == np.float32
    np.testing.assert_allclose(z[0, :2], [25.0, 12.5])
    assert z[1, 0] == pytest.approx(6.25)
    assert np.isinf(z[0, 2]) and np.isinf(z[1, 1]) and np.isinf(z[1, 2])  # d = 0, d < 0, invalid
    z2 = _result(disp, valid).depth(100.0, 0.5, doffs=2.0)  # Middlebury: Z = f B / (d + doffs)
    np.testing.assert_allclose(z2[0, :3], [12.5, 50 / 6, 25.0], rtol=1e-6)
    assert z2[1, 1] == pytest.approx(50.0)
    with pytest.raises(ValueError, match="positive"):
        _result(disp).depth(0.0, 1.0)


def test_depth_of_a_predicted_pair_equals_f_b_over_d(predictor):
    left, right = _pair(64, 96, shift=6, seed=8)
    r = predictor(left, right)
    f, b = 721.5, 0.54
    z = r.depth(f, b)
    ok = r.disparity > 0
    np.testing.assert_allclose(z[ok], f * b / r.disparity[ok].astype(np.float64), rtol=1e-6)
    assert np.isinf(z[~ok]).all()


def test_point_cloud_back_projects_by_hand():
    disp = np.array([[10.0, 20.0], [5.0, 0.0]])
    r = _result(disp)
    xyz, rgb = r.point_cloud(focal_px=50.0, baseline=2.0, cx=0.5, cy=0.25)
    # pixel (u, v) -> Z = 100 / d, X = (u - cx) Z / f, Y = (v - cy) Z / f; the d = 0 pixel has no point.
    expected = np.array([[(0 - 0.5) * 10 / 50, (0 - 0.25) * 10 / 50, 10.0],
                         [(1 - 0.5) * 5 / 50, (0 - 0.25) * 5 / 50, 5.0],
                         [(0 - 0.5) * 20 / 50, (1 - 0.25) * 20 / 50, 20.0]], np.float32)
    np.testing.assert_allclose(xyz, expected, rtol=1e-6)
    np.testing.assert_array_equal(rgb, r.left.reshape(-1, 3)[:3])
    xyz_near, _ = r.point_cloud(50.0, 2.0, 0.5, 0.25, max_depth=10.0)
    assert len(xyz_near) == 2 and xyz_near[:, 2].max() == pytest.approx(10.0)


# ------------------------------------------------------------------------------------------ lr-check

def test_lr_consistency_by_hand():
    h, w = 2, 8
    dl = np.full((h, w), 2.0)
    dr = np.full((h, w), 2.0)
    dr[0, 3] = 5.0  # the right pixel that left pixel (0, 5) lands on disagrees by 3 px
    dr[1, 4] = 3.0  # left (1, 6) lands on it: 1 px off, accepted (threshold is "more than 1 px")
    ok = lr_consistency(dl, dr)
    expected = np.ones((h, w), bool)
    expected[:, :2] = False  # x - 2 < 0: the match leaves the right image
    expected[0, 5] = False
    assert np.array_equal(ok, expected)
    # Fractional disparity: left x = 4, d = 1.5 -> right x = 2.5, halfway between 1.0 and 3.0 = 2.0 (0.5 off).
    dl2 = np.full((1, 6), 1.5)
    dr2 = np.array([[9.0, 9.0, 1.0, 3.0, 9.0, 9.0]])
    assert lr_consistency(dl2, dr2)[0, 4]
    assert not lr_consistency(dl2, dr2, threshold=0.4)[0, 4]


def test_lr_check_runs_the_mirrored_swapped_pair(predictor):
    left, right = _pair(64, 96, seed=9)
    lr = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", lr_check=True, scale=1.0)
    r = lr(left, right)
    d_mirror, _ = _by_hand(predictor.model, right[:, ::-1].copy(), left[:, ::-1].copy())
    np.testing.assert_allclose(r.disparity_right, d_mirror[:, ::-1], rtol=0, atol=1e-5)
    np.testing.assert_array_equal(r.disparity, predictor(left, right).disparity)
    assert np.array_equal(r.valid, lr_consistency(r.disparity, r.disparity_right))
    depth = r.depth(100.0, 1.0)
    assert np.isinf(depth[~r.valid]).all()


# -------------------------------------------------------------------------------------------- memory

def test_memory_estimate_grows_with_size_and_disparity_range():
    est = predict_mod.estimate_peak_memory
    assert est(100, 100) < est(200, 200) < est(400, 400)
    assert est(512, 1024, 192) < est(512, 1024, 384)
    # Padding counts: 97 rows cost what 128 rows cost.
    assert est(97, 200) == est(128, 200)
    # The tiled correlation has no W^2 buffer: very wide images cost what their pixel count says.
    assert 1.9 * est(128, 8192) < est(128, 16384) < 2.0 * est(128, 8192)


def test_check_memory_says_how_far_to_downscale(predictor, monkeypatch):
    budget = 400 * 2**20
    monkeypatch.setattr(predict_mod, "available_memory", lambda device: budget)
    predictor.check_memory(64, 96)
    with pytest.raises(MemoryError, match=r"downscale both images by at least (\d+\.\d+)x") as info:
        predictor.check_memory(3000, 4000)
    factor = float(info.value.args[0].split("at least ")[1].split("x")[0])
    usable = budget * predict_mod._MEMORY_HEADROOM
    assert predict_mod.estimate_peak_memory(int(3000 / factor), int(4000 / factor), MAX_DISP) <= usable
    smaller = factor * 0.9
    assert predict_mod.estimate_peak_memory(int(3000 / smaller), int(4000 / smaller), MAX_DISP) > usable
    left, right = _pair(64, 96)
    monkeypatch.setattr(predict_mod, "available_memory", lambda device: 2**20)
    with pytest.raises(MemoryError, match="not enough memory"):
        predictor(left, right)


def test_available_memory_reads_the_machine():
    avail = predict_mod.available_memory("cpu")
    assert avail is None or avail > 0


# -------------------------------------------------------------------------- construction and weights

def test_no_weights_warns_untrained():
    with pytest.warns(UserWarning, match="UNTRAINED"):
        p = StereoPredictor("lightstereo_s", backend="torch", pipeline="network", scale="auto", device="cpu", max_disp=MAX_DISP)
    assert p.untrained and p.weights is None and p.max_disp == MAX_DISP
    assert lightstereo.StereoPredictor is StereoPredictor and lightstereo.StereoResult is StereoResult


def test_weights_file_is_loaded(tmp_path, predictor):
    path = lightstereo.save_checkpoint(predictor.model, tmp_path / "s48.safetensors")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # trained weights: no warning
        p = StereoPredictor("lightstereo_s", backend="torch", pipeline="network", weights=path, device="cpu", max_disp=MAX_DISP, scale=1.0)
    assert not p.untrained
    left, right = _pair(64, 96)
    np.testing.assert_array_equal(p(left, right).disparity, predictor(left, right).disparity)


def test_bad_construction_arguments(tmp_path, predictor):
    with pytest.raises(ValueError, match="unknown model 'lightstereo_xl'"):
        StereoPredictor("lightstereo_xl", backend="torch", pipeline="network", scale="auto", device="cpu")
    with pytest.raises(ValueError, match="unknown backend 'tensorrt'"):
        StereoPredictor("lightstereo_s", device="cpu", backend="tensorrt", max_disp=MAX_DISP)
    with pytest.raises(FileNotFoundError, match="unknown weights 'nonsense'"):
        StereoPredictor("lightstereo_s", backend="torch", pipeline="network", scale="auto", weights="nonsense", device="cpu", max_disp=MAX_DISP)
    with pytest.raises(lightstereo.CheckpointError, match="is for lightstereo_s, not lightstereo_m"):
        StereoPredictor("lightstereo_m", backend="torch", pipeline="network", scale="auto", weights="synthetic", device="cpu", max_disp=MAX_DISP)
    path = lightstereo.save_checkpoint(predictor.model, tmp_path / "s48.safetensors")
    with pytest.raises(lightstereo.CheckpointError, match="holds lightstereo_s"):
        StereoPredictor("lightstereo_s", backend="torch", pipeline="network", scale="auto", weights=path, device="cpu", max_disp=192)
    with pytest.raises(ValueError, match="with a model instance"):
        StereoPredictor(predictor.model, backend="torch", pipeline="network", scale="auto", weights=path)


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_without_cuda_is_a_value_error():
    with pytest.raises(ValueError, match="CUDA is not available"):
        StereoPredictor("lightstereo_s", backend="torch", pipeline="network", scale="auto", device="cuda", max_disp=MAX_DISP)


# ------------------------------------------------------------------------------------------- PLY

def _parse_ply(path) -> tuple[str, list[tuple[str, str]], np.ndarray]:
    """A tiny PLY reader: format, vertex properties, and the vertex rows as float64."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    lines = data[:end].decode("ascii").splitlines()
    assert lines[0] == "ply"
    fmt = lines[1].split()[1]
    n = next(int(line.split()[2]) for line in lines if line.startswith("element vertex"))
    props = [tuple(line.split()[1:3]) for line in lines if line.startswith("property")]
    body = data[end:]
    if fmt == "ascii":
        rows = [list(map(float, line.split())) for line in body.decode("ascii").splitlines() if line.strip()]
        return fmt, props, np.array(rows, dtype=np.float64).reshape(len(rows), len(props))
    codes = {"float": "f", "uchar": "B"}
    rec = "<" + "".join(codes[t] for t, _ in props)
    size = struct.calcsize(rec)
    assert len(body) == n * size, "binary body must hold exactly n packed vertices"
    rows = [struct.unpack_from(rec, body, i * size) for i in range(n)]
    return fmt, props, np.array(rows, dtype=np.float64).reshape(n, len(props))


@pytest.mark.parametrize("binary", [True, False])
def test_ply_round_trip(tmp_path, binary):
    from lightstereo.pointcloud import write_ply

    rng = np.random.default_rng(0)
    pts = rng.normal(size=(37, 3)).astype(np.float32) * 1000
    cols = rng.integers(0, 256, (37, 3), dtype=np.uint8)
    write_ply(tmp_path / "c.ply", pts, cols, binary=binary, comment="unit: mm")
    fmt, props, rows = _parse_ply(tmp_path / "c.ply")
    assert fmt == ("binary_little_endian" if binary else "ascii")
    assert [p[1] for p in props] == ["x", "y", "z", "red", "green", "blue"]
    np.testing.assert_array_equal(rows[:, :3].astype(np.float32), pts)  # exact, also through ASCII text
    np.testing.assert_array_equal(rows[:, 3:].astype(np.uint8), cols)
    write_ply(tmp_path / "p.ply", pts[:0], binary=binary)  # an empty cloud is still a valid file
    assert _parse_ply(tmp_path / "p.ply")[2].shape == (0, 3)


def test_ply_refuses_bad_input(tmp_path):
    from lightstereo.pointcloud import write_ply

    with pytest.raises(ValueError, match=r"\[N, 3\]"):
        write_ply(tmp_path / "a.ply", np.zeros((4, 2)))
    with pytest.raises(ValueError, match="finite"):
        write_ply(tmp_path / "a.ply", np.array([[0, 0, math.inf]]))
    with pytest.raises(ValueError, match="uint8"):
        write_ply(tmp_path / "a.ply", np.zeros((1, 3)), np.zeros((1, 3), np.float32))
    with pytest.raises(ValueError, match="like the points"):
        write_ply(tmp_path / "a.ply", np.zeros((2, 3)), np.zeros((1, 3), np.uint8))
    with pytest.raises(ValueError, match="one line"):
        write_ply(tmp_path / "a.ply", np.zeros((2, 3)), comment="a\nb")
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------------------- scale

def _constant_network(value: float, calls: list):
    """A stand-in for the network: disparity ``value`` (in the pixels it is given) everywhere."""
    def infer(left, right):
        calls.append(tuple(left.shape[-2:]))
        b, _, h, w = left.shape
        return torch.full((b, 1, h, w), float(value)), torch.full((b, 1, h, w), 0.5)
    return infer


def test_parse_scale_accepts_factors_and_auto_only():
    assert scale_mod.parse_scale("auto") == "auto" and scale_mod.parse_scale(" AUTO ") == "auto"
    assert scale_mod.parse_scale("1.5") == 1.5 and scale_mod.parse_scale(2) == 2.0
    for bad in ("0", "-1", "5", "nan", "big", 0.01):
        with pytest.raises(ValueError, match="scale"):
            scale_mod.parse_scale(bad)
    assert scale_mod.scaled_size(375, 450, 1.5) == (562, 675)  # round half to even on 562.5


@pytest.mark.parametrize("scale", [0.5, 1.5, 2.0])
def test_a_fixed_scale_runs_the_resized_pair_and_returns_input_pixels(predictor, monkeypatch, scale):
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale=scale)
    calls = []
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(12.0, calls))
    left, right = _pair(75, 130)
    r = p(left, right)
    sh, sw = scale_mod.scaled_size(75, 130, scale)
    assert calls == [(-(-sh // 32) * 32, -(-sw // 32) * 32)]  # the resized pair, padded to 32
    assert r.disparity.shape == (75, 130) and r.confidence.shape == (75, 130) and r.scale == scale
    # 12 px of the resized image are 12 / (sw / 130) px of the input.
    np.testing.assert_allclose(r.disparity, 12.0 * 130 / sw, rtol=1e-5)
    np.testing.assert_allclose(r.confidence, 0.5, atol=1e-6)


def test_scale_1_is_the_unscaled_network_exactly(predictor):
    left, right = _pair(64, 96, seed=3)
    r = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale=1.0)(left, right)
    d, c = _by_hand(predictor.model, left, right)
    np.testing.assert_array_equal(r.disparity, d)
    assert r.scale == 1.0


@pytest.mark.parametrize("first, expected", [(6.0, 2.0), (20.0, 1.625), (30.0, 1.0)])
def test_auto_scale_aims_the_high_disparities_at_the_target(predictor, monkeypatch, first, expected):
    # max_disp 48, target 2/3 x 48 = 32 px: a first pass at 6 px wants 5.3x (capped at 2), at 20 px
    # 1.6x (run at 1.625, the nearest eighth), at 30 px 1.07x, which is below the 1.1 minimum: the first
    # pass is the answer.
    assert (ScaleConfig().target, ScaleConfig().max, ScaleConfig().min) == (2 / 3, 2.0, 1.1)
    assert StereoPredictor(predictor.model, backend="torch", pipeline="network", scale="auto", device="cpu").pipeline.scale == "auto"  # the default
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto")
    calls = []
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(first, calls))
    r = p(*_pair(64, 96))
    assert r.scale == pytest.approx(expected)
    assert len(calls) == (1 if expected == 1.0 else 2)
    if expected != 1.0:
        sh, sw = scale_mod.scaled_size(64, 96, expected)
        assert calls[1] == (-(-sh // 32) * 32, -(-sw // 32) * 32)
        np.testing.assert_allclose(r.disparity, first * 96 / sw, rtol=1e-5)
    else:
        np.testing.assert_allclose(r.disparity, first)


@pytest.mark.parametrize("size, first, expected", [((64, 96), 40.0, 0.75), ((64, 96), 36.5, 0.875),
                                                   ((64, 96), 200.0, 0.5), ((40, 96), 200.0, 0.875),
                                                   ((64, 96), 36.0, 1.0), ((32, 96), 200.0, 1.0)])
def test_auto_scale_shrinks_pairs_that_fill_the_range(predictor, monkeypatch, size, first, expected):
    # max_disp 48: above 0.75 x 48 = 36 px the pair shrinks so that the first pass's 36.5 or 40 px land
    # at 32 px (0.877x and 0.8x, run at the nearest eighths, 0.875 and 0.75); by at most 2x (200 px), and
    # never below the 32 px minimum side (40 rows: 0.8x, rounded up to 0.875; 32 rows: not at all). 36 px
    # itself is not above the threshold.
    assert (ScaleConfig().shrink_above, ScaleConfig().shrink_target, ScaleConfig().shrink_floor) == \
        (0.75, 2 / 3, 0.5)
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto")
    calls = []
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(first, calls))
    h, w = size
    r = p(*_pair(h, w))
    assert r.scale == pytest.approx(expected) and r.disparity.shape == (h, w)
    if expected == 1.0:
        assert len(calls) == 1
        np.testing.assert_allclose(r.disparity, first)
    else:
        sh, sw = scale_mod.scaled_size(h, w, expected)
        assert min(sh, sw) >= scale_mod.MIN_SIDE
        assert calls[1] == (-(-sh // 32) * 32, -(-sw // 32) * 32)
        np.testing.assert_allclose(r.disparity, first * w / sw, rtol=1e-5)  # back in input pixels


def test_auto_scale_picks_from_a_fixed_set_so_one_pair_size_builds_a_backend_a_bounded_number_of_times():
    # A compiled backend is built per network input size: pairs of one size whose first passes all differ
    # must still run at a dozen sizes at most (the factors are whole eighths in [0.5, 2]).
    rng = np.random.default_rng(0)
    factors = {scale_mod.auto_scale(np.full((48, 64), high, np.float32), MAX_DISP)
               for high in rng.uniform(0.5, 1.2 * MAX_DISP, 2000)}
    assert factors <= {k / 8 for k in range(4, 17)} and 1.0 in factors and {2.0, 0.75} <= factors
    assert len({scale_mod.scaled_size(480, 640, f) for f in factors}) <= 13


def test_auto_scale_does_not_upsample_pairs_that_are_already_wide(predictor):
    # From 640 px wide on (a VGA camera's frames) a pair with small disparities stays at scale 1 (one
    # pass); narrower ones are still upsampled, and wide ones still shrink. The accurate preset upsamples
    # up to 1023 px (KITTI-size frames lost when upsampled).
    assert ScaleConfig().no_upsample_width == 640
    small = 0.2 * MAX_DISP  # wants 2/3 / 0.2 = 3.3x, capped at 2
    for preset, width in (("default", 640), ("accurate", 1024)):
        config = PipelineConfig.preset(preset)
        assert config.scaling.no_upsample_width == width
        p = StereoPredictor(predictor.model, backend="torch", device="cpu",
                            pipeline=PipelineConfig.preset("network").replace(scale="auto", scaling=config.scaling))
        p.check_memory_enabled = False
        assert p.auto_scale(np.full((40, width), small, np.float32)) == 1.0
        assert p.auto_scale(np.full((40, width - 1), small, np.float32)) == pytest.approx(2.0)
        assert p.auto_scale(np.full((64, 1242), 0.9 * MAX_DISP, np.float32)) == 0.75  # (2 / 3) / 0.9, to an eighth


def test_the_accurate_preset_is_the_default_with_wider_upsampling_only():
    default, accurate = PipelineConfig(), PipelineConfig.preset("accurate")
    assert accurate == default.replace(scaling=replace(default.scaling, no_upsample_width=1024))
    assert PipelineConfig.preset("default") == default and set(PRESETS) == {"default", "accurate", "network"}
    with pytest.raises(ValueError, match="unknown pipeline preset 'fast'; choose from default, accurate, network"):
        PipelineConfig.preset("fast")


def _scene(h: int, w: int, noise: float, texture: float, seed: int = 0) -> np.ndarray:
    """A grey view: shading from 60 to 190, ``texture`` grey levels of texture a few pixels wide,
    ``noise`` grey levels of white noise (a sensor's)."""
    import cv2

    rng = np.random.default_rng(seed)
    g = np.linspace(60.0, 190.0, w)[None, :].repeat(h, 0)
    grain = cv2.GaussianBlur(rng.standard_normal((h, w)), (0, 0), 2.0)
    g = g + texture * grain / grain.std() + noise * rng.standard_normal((h, w))
    return np.clip(np.rint(g), 0, 255).astype(np.uint8)[..., None].repeat(3, -1)


@pytest.mark.parametrize("noise", [1.0, 2.0, 4.0])
def test_noise_statistics_read_a_sensors_noise_and_plain_surfaces(noise):
    n, plain = denoise_mod.noise_statistics(_scene(240, 320, noise, texture=0.0))
    assert n == pytest.approx(noise, rel=0.15) and plain > 0.9
    n, plain = denoise_mod.noise_statistics(_scene(240, 320, noise, texture=25.0))
    assert n < noise * 1.5 and plain < 0.3  # texture is not noise, and it is not plain
    assert denoise_mod.noise_statistics(_scene(240, 320, 0.0, texture=0.0))[0] < 0.45  # rounding only
    assert denoise_mod.noise_statistics(np.zeros((6, 6), np.uint8)) == (0.0, 0.0)


@pytest.mark.parametrize("noise, texture, kept", [(2.0, 0.0, True), (1.0, 0.0, True), (0.3, 0.0, False),
                                                  (2.0, 25.0, False), (20.0, 0.0, False)])
def test_auto_does_not_upsample_noisy_plain_pairs(predictor, monkeypatch, noise, texture, kept):
    # A first pass at the pair's true 4 px wants 2x (as above); a plain noisy view keeps scale 1, and
    # so one pass. Not so: too little noise, texture of its own under it, or "noise" beyond a
    # sensor's (texture as fine as a pixel, which the estimates cannot tell from noise).
    assert NoiseConfig().left_range == (0.6, 8.0) and NoiseConfig().left_plain_above == 0.7
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto")
    calls = []
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(4.0, calls))
    left = _scene(64, 96, noise, texture)
    r = p(left, np.roll(left, -4, axis=1))
    assert (r.scale, len(calls)) == ((1.0, 1) if kept else (pytest.approx(2.0), 2))
    if kept:
        np.testing.assert_allclose(r.disparity, 4.0)


def _jpeg_pair(noise: float, texture: float, quality: int = 85, shift: int = 4, seed: int = 0):
    """A pair of :func:`_scene` views ``shift`` px apart, the noise drawn for each view, JPEG'd."""
    import cv2

    rng = np.random.default_rng(seed)
    base = _scene(64, 128 + shift, 0.0, texture, seed=seed).astype(np.float64)
    views = []
    for view in (base[:, :-shift], base[:, shift:]):  # right(x - shift) = left(x): disparity shift
        noisy = np.clip(np.rint(view + noise * rng.standard_normal(view.shape[:2])[..., None]), 0, 255)
        ok, buf = cv2.imencode(".jpg", noisy.astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, quality])
        views.append(cv2.imdecode(buf, cv2.IMREAD_COLOR))
    return views


def test_residual_noise_reads_noise_that_jpeg_hides_from_noise_statistics():
    left, right = _jpeg_pair(2.0, texture=0.0)
    truth = np.full(left.shape[:2], 4.0, np.float32)
    noise, plain = denoise_mod.residual_noise(left, right, truth)
    assert 0.8 < noise < 2.2 and plain > 0.8
    assert denoise_mod.noise_statistics(left)[0] < 0.6  # JPEG took the finest detail it reads
    clean = _jpeg_pair(0.0, texture=25.0)
    noise, plain = denoise_mod.residual_noise(*clean, truth)
    assert noise < 1.5 and plain < 0.1  # texture cancels; JPEG's own error stays, over no plain surface
    assert denoise_mod.residual_noise(left, right, np.full_like(truth, np.nan)) == (0.0, 0.0)
    with pytest.raises(ValueError, match="one size"):
        denoise_mod.residual_noise(left, right[:, :-1], truth)


@pytest.mark.parametrize("noise, texture, kept", [(2.0, 0.0, True), (0.0, 0.0, False), (2.0, 25.0, False)])
def test_auto_keeps_jpeg_noisy_plain_pairs_at_scale_1(predictor, monkeypatch, noise, texture, kept):
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto")
    calls = []
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(4.0, calls))  # the first pass: the truth
    r = p(*_jpeg_pair(noise, texture))
    assert (r.scale, len(calls)) == ((1.0, 1) if kept else (pytest.approx(2.0), 2))


def test_denoise_views_smooths_noise_and_keeps_edges():
    rng = np.random.default_rng(2)
    clean = np.full((64, 96), 90.0)
    clean[:, 48:] = 160.0  # a door frame on a wall
    views = [np.clip(clean + 2.0 * rng.standard_normal(clean.shape), 0, 255)[..., None].repeat(3, -1) / 255.0
             for _ in range(2)]
    a, b = denoise_mod.denoise_views(views[0], views[1], noise=2.0)
    assert a.shape == views[0].shape and a.dtype == np.float32 and b.shape == views[1].shape
    flat = (slice(8, -8), slice(8, 40))
    assert (a[flat] * 255).std() < 0.3 * (views[0][flat] * 255).std()  # the noise is mostly gone
    assert (b[flat] * 255).std() < 0.3 * (views[1][flat] * 255).std()
    assert abs((a[:, 52:] - a[:, :44]).mean() * 255 - 70.0) < 1.0  # the edge is whole
    assert abs(a[:, 47].mean() * 255 - 90.0) < 3.0 and abs(a[:, 48].mean() * 255 - 160.0) < 3.0


def _seen_network(value: float, seen: list):
    """:func:`_constant_network` that also keeps the left views it was given."""
    def infer(left, right):
        seen.append(left.clone())
        b, _, h, w = left.shape
        return torch.full((b, 1, h, w), float(value)), torch.full((b, 1, h, w), 0.5)
    return infer


@pytest.mark.parametrize("scale", [1.0, "auto"])
@pytest.mark.parametrize("texture, smoothed", [(0.0, True), (25.0, False)])
def test_denoise_auto_smooths_only_noisy_plain_pairs(predictor, monkeypatch, scale, texture, smoothed):
    left = _scene(64, 96, 2.0, texture, seed=5)
    right = np.roll(left, -3, axis=1)
    seen, outs = {}, {}
    for mode in ("off", "auto"):
        p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale=scale, denoise=mode)
        assert p.pipeline.denoise == mode
        seen[mode] = []
        monkeypatch.setattr(p, "_infer_tensors", _seen_network(3.0, seen[mode]))
        outs[mode] = p(left, right)
    # The left view's own estimate gates before any pass: one pass, on the smoothed views.
    assert len(seen["auto"]) == 1 if smoothed else len(seen["auto"]) == len(seen["off"])
    assert torch.equal(seen["off"][0], seen["auto"][0]) is not smoothed
    assert (outs["auto"].denoised > 1.0) is smoothed and outs["off"].denoised == 0.0
    if smoothed:  # the network saw smoother views; the result's left view is the one given
        assert seen["auto"][0].std(dim=(2, 3)).mean() < seen["off"][0].std(dim=(2, 3)).mean()
        assert outs["auto"].scale == 1.0
    np.testing.assert_array_equal(outs["auto"].left, left)


@pytest.mark.parametrize("noise, texture, smoothed", [(2.0, 0.0, True), (0.0, 0.0, False), (2.0, 25.0, False)])
def test_denoise_auto_reads_the_noise_between_jpeg_views(predictor, monkeypatch, noise, texture, smoothed):
    # JPEG hides the noise from the left view's estimate; the first pass's match shows it, and a gated
    # pair is smoothed and matched again at scale 1, where auto would have upsampled it.
    left, right = _jpeg_pair(noise, texture)
    assert not denoise_mod._gated(*denoise_mod.noise_statistics(left), NoiseConfig())
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto", denoise="auto")
    seen = []
    monkeypatch.setattr(p, "_infer_tensors", _seen_network(4.0, seen))
    r = p(left, right)
    if smoothed:
        assert (r.scale, len(seen)) == (1.0, 2) and 0.6 < r.denoised < 2.5
        assert seen[1].std(dim=(2, 3)).mean() < seen[0].std(dim=(2, 3)).mean()
    else:
        assert (r.scale, len(seen), r.denoised) == (pytest.approx(2.0), 2, 0.0)
        assert seen[1].shape[-1] == 2 * seen[0].shape[-1]  # the second pass is the upsampled one


def test_denoise_smooths_the_views_of_the_mirrored_pass_too(predictor, monkeypatch):
    # The left-right check matches the mirrored pair: it must see the same smoothed views.
    left = _scene(64, 96, 2.0, 0.0, seed=5)
    right = np.roll(left, -3, axis=1)
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto", denoise="auto", lr_check=True)
    seen = []
    monkeypatch.setattr(p, "_infer_tensors", _seen_network(3.0, seen))
    r = p(left, right)
    assert r.denoised > 1.0 and r.scale == 1.0 and len(seen) == 2  # the first pass, then the mirrored one
    smooth_l, smooth_r = (p._passes.normalise(v) for v in denoise_mod.denoise_views(
        to_rgb_float(left), to_rgb_float(right), r.denoised))
    torch.testing.assert_close(seen[0], smooth_l)
    torch.testing.assert_close(seen[1], smooth_r.flip(-1))  # the mirrored pair's "left" is the right view


def test_denoise_modes_and_levels_are_checked(predictor):
    assert denoise_mod.parse_denoise(" AUTO ") == "auto" and denoise_mod.parse_denoise("off") == "off"
    assert denoise_mod.parse_denoise("1.5") == 1.5 and denoise_mod.parse_denoise(3) == 3.0
    for bad in ("on", "0", "-1", "nan", "inf", 65):
        with pytest.raises(ValueError, match="denoise"):
            StereoPredictor(predictor.model, backend="torch", pipeline="network", scale="auto", device="cpu", denoise=bad)


@pytest.mark.parametrize("texture", [0.0, 25.0])
def test_a_denoise_level_smooths_every_pair_in_one_pass_at_scale_1(predictor, monkeypatch, texture):
    left = _scene(64, 96, 2.0, texture, seed=5)
    right = np.roll(left, -4, axis=1)
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto", denoise=2.0)
    seen = []
    monkeypatch.setattr(p, "_infer_tensors", _seen_network(4.0, seen))  # 4 px: auto would want 2x
    r = p(left, right)
    assert (r.scale, len(seen), r.denoised) == (1.0, 1, 2.0)  # given, so smoothed, textured or not
    smooth = denoise_mod.denoise_views(to_rgb_float(left), to_rgb_float(right), 2.0)[0]
    torch.testing.assert_close(seen[0], p._passes.normalise(smooth))


@pytest.mark.parametrize("case, expected", [("noisy", (1.5, 2.5, 0)), ("jpeg", (0.6, 2.5, 1)), ("textured", (0, 0, 1))])
def test_noise_level_is_what_auto_smooths_for(predictor, monkeypatch, case, expected):
    # The left view's estimate needs no pass; the one between the views needs one at the input size.
    if case == "jpeg":
        left, right = _jpeg_pair(2.0, texture=0.0)
    else:
        left = _scene(64, 128, 2.0, 0.0 if case == "noisy" else 25.0, seed=6)
        right = np.roll(left, -4, axis=1)
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto", denoise="auto")
    calls = []
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(4.0, calls))
    level = p.noise_level(left, right)
    low, high, passes = expected
    assert len(calls) == passes and (low < level < high if high else level == 0.0)
    if level:  # measured once and given, it gives what auto gives, in one pass
        auto = p(left, right)
        fixed = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto", denoise=level)
        monkeypatch.setattr(fixed, "_infer_tensors", _constant_network(4.0, fixed_calls := []))
        np.testing.assert_array_equal(fixed(left, right).disparity, auto.disparity)
        assert len(fixed_calls) == 1 and auto.denoised == pytest.approx(level)


def _jpeg_wall(noise: float, seed: int = 0, shift: int = 4):
    """A plain wall (gentle shading, 100 to 120 grey levels) ``shift`` px apart in the views, each view's
    noise drawn on its own, JPEG'd at quality 85: a cheap camera's MJPEG frame of a wall."""
    import cv2

    rng = np.random.default_rng(seed)
    base = np.linspace(100.0, 120.0, 128 + shift)[None, :].repeat(64, 0)[..., None].repeat(3, -1)
    views = []
    for view in (base[:, :-shift], base[:, shift:]):
        noisy = np.clip(np.rint(view + noise * rng.standard_normal(view.shape[:2])[..., None]), 0, 255)
        ok, buf = cv2.imencode(".jpg", noisy.astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 85])
        views.append(cv2.imdecode(buf, cv2.IMREAD_COLOR))
    return views


@pytest.mark.parametrize("noise, gated", [(1.0, True), (0.0, False)])
def test_the_gate_between_the_views_reads_a_little_noise_through_jpeg(predictor, monkeypatch, noise, gated):
    # One grey level of noise through JPEG reads 0.2-0.5 between the views, below the left view's
    # gate (0.6): the between-views gate starts at 0.2 with a plain share of 0.5; a clean JPEG'd wall
    # reads less and is left alone.
    assert NoiseConfig().between_range == (0.2, 8.0) and NoiseConfig().between_plain_above == 0.5
    left, right = _jpeg_wall(noise)
    truth = np.full(left.shape[:2], 4.0, np.float32)
    level, plain = denoise_mod.residual_noise(left, right, truth)
    assert (0.2 <= level <= 0.5 and plain >= 0.5) if gated else level < 0.2
    assert not denoise_mod._gated(*denoise_mod.noise_statistics(left), NoiseConfig())
    assert denoise_mod.noisy_and_plain(left, right, truth) is gated
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto", denoise="auto")
    calls = []
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(4.0, calls))
    r = p(left, right)
    assert (r.scale, r.denoised) == ((1.0, pytest.approx(level)) if gated else (pytest.approx(2.0), 0.0))
    # With the left view's range the gate between the views stays shut.
    assert not denoise_mod.noisy_and_plain(left, right, truth, NoiseConfig(between_range=NoiseConfig().left_range))


def test_auto_scale_with_lr_check_checks_at_the_chosen_scale(predictor, monkeypatch):
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto", lr_check=True)
    calls = []

    def three_px(left, right):  # 3 px at the pair's own size, at any scale
        calls.append(tuple(left.shape[-2:]))
        b, _, h, w = left.shape
        return torch.full((b, 1, h, w), 3.0 * w / 96), torch.full((b, 1, h, w), 0.5)

    monkeypatch.setattr(p, "_infer_tensors", three_px)
    r = p(*_pair(64, 96))
    # The first pass (no right view), then the left at 2x and the mirrored pair at 1 (ScaleConfig.mirror_max).
    assert r.scale == 2.0 and calls == [(64, 96), (128, 192), (64, 96)]
    np.testing.assert_allclose(r.disparity, 3.0, rtol=1e-5)
    np.testing.assert_allclose(r.disparity_right, 3.0, rtol=1e-5)
    assert r.valid[:, 3:].all() and not r.valid[:, :3].any()  # x - 3 < 0 has no match
    # A first pass that keeps scale 1 is the answer: only the mirrored pair runs after it.
    calls.clear()
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(30.0, calls))
    r = p(*_pair(64, 96))
    assert r.scale == 1.0 and calls == [(64, 96), (64, 96)]
    np.testing.assert_allclose(r.disparity_right, 30.0)


@pytest.mark.parametrize("cap, mirrored", [(1.0, (64, 96)), (0.5, (32, 64)), (None, (128, 192))])
def test_the_mirrored_pass_runs_at_most_at_mirror_max(predictor, monkeypatch, cap, mirrored):
    scaling = ScaleConfig(mirror_max=cap)
    config = PipelineConfig.preset("network").replace(scale="auto", lr_check=True, scaling=scaling)
    p = StereoPredictor(predictor.model, backend="torch", pipeline=config, device="cpu")
    calls = []
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(6.0, calls))
    r = p(*_pair(64, 96))
    # The first pass, the left view at 2x, then the mirrored pair at the cap (48x32 padded to 64x32).
    assert r.scale == 2.0 and calls == [(64, 96), (128, 192), mirrored]
    np.testing.assert_allclose(r.disparity, 3.0, rtol=1e-5)
    np.testing.assert_allclose(r.disparity_right, 6.0 / (cap or 2.0), rtol=1e-5)  # input pixels at any cap
    # At scale 1 the first pass is the answer, and the mirrored pass runs at the cap where it is below 1.
    calls.clear()
    monkeypatch.setattr(p, "_infer_tensors", _constant_network(30.0, calls))
    r = p(*_pair(64, 96))
    assert r.scale == 1.0 and calls == [(64, 96), (32, 64) if cap == 0.5 else (64, 96)]
    np.testing.assert_allclose(r.disparity_right, 30.0 / min(cap or 1.0, 1.0), rtol=1e-5)
    # A cap that would take the pair below the network's smallest side (32 px) is not applied.
    calls.clear()
    assert p(*_pair(48, 96)).scale == 1.0 and calls == [(64, 96), (64, 96)]


def test_auto_scale_stays_within_memory_and_a_fixed_one_says_so(predictor, monkeypatch):
    p = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale="auto")
    h, w = 450, 600  # under 640 px wide: upsampled by default
    usable = lambda hh, ww: predict_mod.estimate_peak_memory(hh, ww, MAX_DISP)  # noqa: E731
    budget = usable(*scale_mod.scaled_size(h, w, 1.5)) / predict_mod._MEMORY_HEADROOM
    monkeypatch.setattr(predict_mod, "available_memory", lambda device: budget)
    s = p.auto_scale(np.full((h, w), 6.0, np.float32))
    assert 1.1 <= s <= 1.5 and usable(*scale_mod.scaled_size(h, w, s)) <= budget * predict_mod._MEMORY_HEADROOM
    fixed = StereoPredictor(predictor.model, backend="torch", pipeline="network", device="cpu", scale=2.0)
    fixed.check_memory(*scale_mod.scaled_size(h, w, 0.5))  # 300x225 at 2x is 600x450: fits
    with pytest.raises(MemoryError, match="^at scale 2, .*downscale both images"):
        fixed.check_memory(h, w)
    assert p.auto_scale(np.full((4, 4), np.nan)) == 1.0
