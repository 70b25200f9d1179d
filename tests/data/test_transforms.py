"""Transforms keep images and disparities aligned, and are deterministic under a seed."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from lightstereo.data.transforms import (CameraEffects, Compose, Denoise, PadToMultiple, PhotometricJitter, RandomCrop,
                                         RandomErase, RandomScale, ToTensor, Upsample, VerticalJitter,
                                         build_transforms, sample_seed)
from lightstereo.models.lightstereo import IMAGENET_MEAN, IMAGENET_STD
from lightstereo.padding import Padding


def _texture(u: np.ndarray, v: np.ndarray, seed: int = 0) -> np.ndarray:
    """A smooth RGB texture defined at any real (u, v): sums of sinusoids with periods >= 9 px."""
    rng = np.random.default_rng(seed)
    out = np.zeros(u.shape + (3,), np.float64)
    for c in range(3):
        acc = np.full(u.shape, 127.5)
        for _ in range(5):
            fu, fv = rng.uniform(-0.11, 0.11, size=2)
            acc += rng.uniform(10, 22) * np.sin(2 * np.pi * (fu * u + fv * v) + rng.uniform(0, 2 * np.pi))
        out[..., c] = acc
    return out


def slanted_pair(h: int = 96, w: int = 160, a: float = 12.0, b: float = 0.05, c: float = 0.03) -> dict:
    """A slanted plane d(x, y) = a + b x + c y, built so that right(x - d(x, y), y) = left(x, y) exactly.

    The right view at column xr shows the left-view point x with x - d(x) = xr, i.e.
    x = (xr + a + c y) / (1 - b); its own (right-view) disparity is d(x) at that x.
    """
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    disp = a + b * x + c * y
    x_src = (x + a + c * y) / (1 - b)
    return {
        "left": np.clip(np.rint(_texture(x, y)), 0, 255).astype(np.uint8),
        "right": np.clip(np.rint(_texture(x_src, y)), 0, 255).astype(np.uint8),
        "disp": disp.astype(np.float32),
        "disp_right": (a + b * x_src + c * y).astype(np.float32),
        "valid": np.ones((h, w), bool),
        "name": "slanted",
    }


def _bilinear_row(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Sample ``img`` (H x W x 3) at real x and integer y with linear interpolation along x."""
    x0 = np.floor(x).astype(int)
    t = (x - x0)[..., None]
    return img[y, x0].astype(np.float64) * (1 - t) + img[y, x0 + 1].astype(np.float64) * t


def warp_error(sample: dict, disp_scale: float = 1.0) -> float:
    """Mean |left(x) - right(x - d(x))| in grey levels over valid pixels whose match lies inside the image."""
    left, right, disp, valid = sample["left"], sample["right"], sample["disp"] * disp_scale, sample["valid"]
    h, w = disp.shape
    y, x = np.mgrid[0:h, 0:w]
    xr = x - disp
    ok = valid & (xr >= 0) & (xr <= w - 2)
    assert ok.sum() > 0.3 * h * w, "too few pixels to check"
    warped = _bilinear_row(right, xr[ok], y[ok])
    return float(np.abs(warped - left[ok].astype(np.float64)).mean())


def warp_error_right(sample: dict) -> float:
    """The same identity seen from the right view: right(x) = left(x + d_right(x))."""
    left, right, disp = sample["left"], sample["right"], sample["disp_right"]
    h, w = disp.shape
    y, x = np.mgrid[0:h, 0:w]
    xl = x + disp
    ok = (xl >= 0) & (xl <= w - 2)
    warped = _bilinear_row(left, xl[ok], y[ok])
    return float(np.abs(warped - right[ok].astype(np.float64)).mean())


def test_constructed_pair_satisfies_the_identity_and_a_shifted_disparity_does_not():
    pair = slanted_pair()
    assert warp_error(pair) < 1.5
    assert warp_error_right(pair) < 1.5
    # The check has teeth: a disparity off by 5 % is rejected.
    assert warp_error(pair, disp_scale=1.05) > 4 * warp_error(pair)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_crop_keeps_warping_identity(seed):
    pair = slanted_pair()
    out = RandomCrop((64, 96))(pair, np.random.default_rng(seed))
    assert out["left"].shape == (64, 96, 3) and out["disp"].shape == (64, 96) and out["valid"].all()
    assert warp_error(out) < 1.5
    assert warp_error_right(out) < 1.5
    # The crop is a window of the original at one offset for every key.
    offsets = [(yy, xx) for yy in range(96 - 64 + 1) for xx in range(160 - 96 + 1)
               if np.array_equal(pair["left"][yy:yy + 64, xx:xx + 96], out["left"])]
    assert len(offsets) == 1
    y0, x0 = offsets[0]
    np.testing.assert_array_equal(pair["disp"][y0:y0 + 64, x0:x0 + 96], out["disp"])
    np.testing.assert_array_equal(pair["right"][y0:y0 + 64, x0:x0 + 96], out["right"])


def test_random_crop_pads_small_images_with_invalid_pixels():
    pair = slanted_pair(40, 60)
    del pair["valid"]  # padding must be marked invalid even without a mask
    out = RandomCrop((64, 96))(pair, np.random.default_rng(0))
    assert out["left"].shape == (64, 96, 3)
    np.testing.assert_array_equal(out["left"][:40, :60], pair["left"])
    assert (out["left"][40:] == 0).all() and (out["disp"][:, 60:] == 0).all()
    assert out["valid"][:40, :60].all() and not out["valid"][40:].any() and not out["valid"][:, 60:].any()


@pytest.mark.parametrize("disp_mode", ["nearest", "masked_linear"])
@pytest.mark.parametrize("seed", [0, 3])
def test_random_scale_scales_disparity_with_width(disp_mode, seed):
    pair = slanted_pair()
    t = RandomScale(-0.3, 0.4, stretch=0.2, prob=1.0, disp_mode=disp_mode)
    out = t(pair, np.random.default_rng(seed))
    h, w = out["disp"].shape
    assert (h, w) != (96, 160)
    fx = w / 160
    assert warp_error(out) < 2.0
    assert warp_error_right(out) < 2.0
    # Forgetting to scale the disparity would break the identity.
    if abs(fx - 1) > 0.08:
        assert warp_error(out, disp_scale=1 / fx) > 2 * warp_error(out)
    # Disparity of a plane stays a plane in the new coordinates: d'(x') = fx * d(x'/fx) (pixel centres).
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    fy = h / 96
    expected = fx * (12.0 + 0.05 * ((x + 0.5) / fx - 0.5) + 0.03 * ((y + 0.5) / fy - 0.5))
    tol = 0.05 * fx + 1e-3 if disp_mode == "masked_linear" else fx * (0.05 + 0.03) * 0.5 / min(fx, fy) + 1e-3
    assert np.abs(out["disp"] - expected).max() < tol
    assert out["valid"].all()


def test_masked_linear_never_blends_invalid_pixels():
    pair = slanted_pair(32, 48)
    pair["valid"][:, 20:24] = False
    pair["disp"][:, 20:24] = 0.0
    out = RandomScale(0.5, 0.5, prob=1.0, disp_mode="masked_linear")(pair, np.random.default_rng(0))
    d, v = out["disp"], out["valid"]
    # Every valid output value comes from valid ground truth: no value pulled towards 0 by the hole.
    assert (d[v] > 0.9 * 12.0 * (out["disp"].shape[1] / 48)).all()
    assert not v.all()


def test_vertical_jitter_moves_only_the_right_view():
    pair = slanted_pair()
    out = VerticalJitter(max_shift=2.0, prob=1.0)(pair, np.random.default_rng(0))
    np.testing.assert_array_equal(out["left"], pair["left"])
    np.testing.assert_array_equal(out["disp"], pair["disp"])
    assert not np.array_equal(out["right"], pair["right"])
    # Replay the generator: one draw for the probability, then the shift; new row y shows old row y - dy.
    rng = np.random.default_rng(0)
    rng.random()
    dy = rng.uniform(-2.0, 2.0)
    assert abs(dy) > 0.1
    rows = np.arange(4, 92)
    src = rows - dy
    r0 = np.floor(src).astype(int)
    t = (src - r0)[:, None, None]
    expected = pair["right"][r0].astype(float) * (1 - t) + pair["right"][r0 + 1].astype(float) * t
    assert np.abs(out["right"][rows].astype(float) - expected).max() <= 1.5
    np.testing.assert_allclose(out["disp_right"][rows], pair["disp_right"][np.rint(src).astype(int)], atol=0.08)


def test_vertical_jitter_tilt_moves_each_column_by_its_own_shift():
    h, w = 64, 81
    rows = np.arange(h, dtype=np.float32)[:, None]
    ramp = np.repeat(rows * 3.0, w, axis=1)  # grey level 3 x row: a vertical shift reads off directly
    pair = {"left": np.zeros((h, w, 3), np.uint8), "right": np.repeat(ramp[..., None], 3, axis=2),
            "disp": np.full((h, w), 5.0, np.float32), "disp_right": np.repeat(rows, w, axis=1)}
    out = VerticalJitter(max_shift=1.0, prob=1.0, max_tilt=2.0)(pair, np.random.default_rng(3))
    rng = np.random.default_rng(3)
    rng.random()
    dy, tilt = rng.uniform(-1.0, 1.0), rng.uniform(-2.0, 2.0)
    assert abs(tilt) > 0.5
    np.testing.assert_array_equal(out["disp"], pair["disp"])
    np.testing.assert_array_equal(out["left"], pair["left"])
    inner = slice(8, h - 8)
    for x in (0, w // 2, w - 1):
        shift = dy + tilt * (x / (w - 1) - 0.5)  # new row y shows old row y - shift
        np.testing.assert_allclose(out["right"][inner, x, 0], (rows[inner, 0] - shift) * 3.0, atol=1e-3)
        np.testing.assert_allclose(out["disp_right"][inner, x], np.rint(rows[inner, 0] - shift), atol=1.01)
    # The first and last columns differ by the tilt, the centre column moves by the shift alone.
    edge = out["right"][inner, w - 1, 0] - out["right"][inner, 0, 0]
    np.testing.assert_allclose(edge, -3.0 * tilt, atol=1e-3)
    with pytest.raises(ValueError, match="max_tilt >= 0"):
        VerticalJitter(max_tilt=-1.0)


def test_photometric_identity_settings_and_hand_computed_gamma():
    pair = slanted_pair(16, 24)
    identity = PhotometricJitter(brightness=0, contrast=0, saturation=0, hue=0, gamma=(1, 1))
    out = identity(pair, np.random.default_rng(0))
    np.testing.assert_array_equal(out["left"], pair["left"])
    np.testing.assert_array_equal(out["right"], pair["right"])
    square = PhotometricJitter(brightness=0, contrast=0, saturation=0, hue=0, gamma=(2, 2))
    out = square(pair, np.random.default_rng(0))
    expected = np.rint((pair["left"] / 255.0) ** 2 * 255).astype(np.uint8)
    np.testing.assert_array_equal(out["left"], expected)


def test_photometric_jitter_asymmetry():
    pair = slanted_pair(16, 24)
    pair["right"] = pair["left"].copy()
    sym = PhotometricJitter(asymmetric_prob=0.0)(pair, np.random.default_rng(5))
    np.testing.assert_array_equal(sym["left"], sym["right"])
    asym = PhotometricJitter(asymmetric_prob=1.0)(pair, np.random.default_rng(5))
    assert not np.array_equal(asym["left"], asym["right"])
    assert not np.array_equal(asym["left"], pair["left"])


def test_random_erase_fills_right_patches_with_mean_colour_only():
    pair = slanted_pair(64, 96)
    out = RandomErase(prob=1.0, max_patches=1, size_range=(10, 10))(pair, np.random.default_rng(0))
    np.testing.assert_array_equal(out["left"], pair["left"])
    np.testing.assert_array_equal(out["disp"], pair["disp"])
    changed = np.any(out["right"] != pair["right"], axis=-1)
    ys, xs = np.nonzero(changed)
    assert ys.max() - ys.min() < 10 and xs.max() - xs.min() < 10  # one 10 x 10 patch
    mean = np.rint(pair["right"].reshape(-1, 3).mean(0)).astype(np.uint8)
    np.testing.assert_array_equal(out["right"][ys[0], xs[0]], mean)


_CAMERA_OFF = {"blur_prob": 0.0, "shading_prob": 0.0, "noise_prob": 0.0, "jpeg_prob": 0.0}


def _camera(**on) -> CameraEffects:
    return CameraEffects(**{**_CAMERA_OFF, **on})


def test_camera_effects_change_the_images_only_and_are_seeded():
    pair = slanted_pair(48, 64)
    t = CameraEffects(blur_prob=1.0, shading_prob=1.0, noise_prob=1.0, jpeg_prob=1.0)
    a, b, c = t(pair, np.random.default_rng(3)), t(pair, np.random.default_rng(3)), t(pair, np.random.default_rng(4))
    for key in ("disp", "disp_right", "valid", "name"):
        assert a[key] is pair[key], key
    for view in ("left", "right"):
        assert a[view].dtype == np.uint8 and a[view].shape == pair[view].shape
        np.testing.assert_array_equal(a[view], b[view])
        assert not np.array_equal(a[view], pair[view]) and not np.array_equal(a[view], c[view])
    off = _camera()(pair, np.random.default_rng(0))
    np.testing.assert_array_equal(off["left"], pair["left"])
    np.testing.assert_array_equal(off["right"], pair["right"])


def test_camera_noise_is_independent_between_views_and_grows_with_intensity():
    flat = {"left": np.full((128, 128, 3), 120, np.uint8), "right": np.full((128, 128, 3), 120, np.uint8),
            "disp": np.ones((128, 128), np.float32)}
    out = _camera(noise_prob=1.0, noise=4.0, shot=0.0)(flat, np.random.default_rng(1))
    nl, nr = out["left"].astype(float) - 120, out["right"].astype(float) - 120
    assert 0.5 < nl.std() < 4.5 and 0.5 < nr.std() < 4.5
    assert abs(np.corrcoef(nl.ravel(), nr.ravel())[0, 1]) < 0.03  # a real pair's noise never matches
    assert abs(nl.mean()) < 0.1  # zero-mean
    halves = flat.copy()
    halves["left"] = np.full((128, 128, 3), 20, np.uint8)
    halves["left"][:, 64:] = 220
    out = _camera(noise_prob=1.0, noise=0.0, shot=0.2)(halves, np.random.default_rng(2))
    res = out["left"].astype(float) - halves["left"]
    # Shot noise: the standard deviation goes as the square root of intensity, sqrt(220 / 20) = 3.3.
    assert 2.5 < res[:, 64:].std() / res[:, :64].std() < 4.2


def test_camera_luma_share_correlates_the_channels_and_keeps_grey_views_grey():
    colour = np.dstack([np.full((128, 128), v, np.uint8) for v in (100, 150, 60)])
    grey = np.full((128, 128, 3), 120, np.uint8)
    sample = {"left": colour, "right": grey, "disp": np.ones((128, 128), np.float32)}
    channel_corr = {}
    for share in (0.0, 0.8):
        out = _camera(noise_prob=1.0, noise=4.0, shot=0.0, luma_share=share)(sample, np.random.default_rng(1))
        r = out["left"].astype(float) - colour
        channel_corr[share] = np.corrcoef(r[..., 0].ravel(), r[..., 1].ravel())[0, 1]
        assert 0.5 < r.std() < 4.5
        right_is_grey = (out["right"] == out["right"][..., :1]).all()
        assert right_is_grey == (share > 0)  # the default keeps the old per-channel draws
    assert abs(channel_corr[0.0]) < 0.05
    assert 0.7 < channel_corr[0.8] < 0.9  # the common share of the variance
    with pytest.raises(ValueError, match="luma_share"):
        CameraEffects(luma_share=1.5)


def test_camera_blur_differs_between_views_and_smooths_both():
    pair = slanted_pair(64, 96)
    pair["left"] = pair["right"] = np.random.default_rng(0).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    out = _camera(blur_prob=1.0, blur=1.5)(pair, np.random.default_rng(7))

    def roughness(img):
        return np.abs(np.diff(img.astype(float), axis=1)).mean()

    for view in ("left", "right"):
        assert roughness(out[view]) < 0.8 * roughness(pair[view])
    assert not np.array_equal(out["left"], out["right"])  # each lens has its own focus


def test_camera_shading_gain_is_hand_computable():
    gain = CameraEffects._gain(9, 13, 0.2, (0.0, 0.0))[..., 0]
    assert gain.shape == (9, 13)
    assert gain[4, 6] == pytest.approx(1.0)
    # Corners sit at r = 1 up to the half-pixel of the grid: 1 - v r^2 with r^2 = ((12/13)^2 + (8/9)^2) / 2.
    r2 = ((12 / 13) ** 2 + (8 / 9) ** 2) / 2
    for corner in (gain[0, 0], gain[0, -1], gain[-1, 0], gain[-1, -1]):
        assert corner == pytest.approx(1 - 0.2 * r2, rel=1e-5)
    tilted = CameraEffects._gain(9, 13, 0.0, (0.1, 0.0))[..., 0]
    assert tilted[4, -1] - tilted[4, 0] == pytest.approx(0.2 * 12 / 13, rel=1e-5)
    flat = {"left": np.full((33, 49, 3), 200, np.uint8), "right": np.full((33, 49, 3), 200, np.uint8),
            "disp": np.ones((33, 49), np.float32)}
    out = _camera(shading_prob=1.0, shading=0.3)(flat, np.random.default_rng(0))
    assert not np.array_equal(out["left"], out["right"])  # the two views are shaded independently
    assert out["left"][16, 24, 0] == 200 and out["right"][16, 24, 0] == 200  # no gain at the centre


def test_camera_jpeg_reencodes_both_views_close_to_the_original():
    pair = slanted_pair(64, 96)
    out = _camera(jpeg_prob=1.0, jpeg_quality=(90, 90))(pair, np.random.default_rng(0))
    luma = np.array([0.299, 0.587, 0.114])
    for view in ("left", "right"):
        # Brightness survives quality 90 closely; colour less so (JPEG halves the chroma resolution).
        err = out[view] @ luma - pair[view] @ luma
        assert 0 < np.abs(err).mean() < 2.0


def test_build_transforms_places_camera_effects_on_the_crop_before_normalising():
    t = build_transforms((32, 64), camera=True, vertical_jitter=True)
    names = [type(s).__name__ for s in t.transforms]
    assert names == ["RandomCrop", "VerticalJitter", "CameraEffects", "ToTensor", "PadToMultiple"]
    t = build_transforms((32, 64), camera={"noise": 1.0, "jpeg_prob": 0.0})
    cam = t.transforms[1]
    assert cam.noise == 1.0 and cam.jpeg_prob == 0.0 and cam.blur == 1.0


@pytest.mark.parametrize("seed", [0, 5])
def test_upsample_keeps_the_size_scales_disparity_and_keeps_the_identity(seed):
    from lightstereo.pipeline.scale import resize as _resize

    for pair in (slanted_pair(), slanted_pair(b=0.0, c=0.0)):
        out = Upsample((1.5, 2.0))(pair, np.random.default_rng(seed))
        for key in ("left", "right", "disp", "disp_right", "valid"):
            assert out[key].shape[:2] == (96, 160), key
        assert out["left"].dtype == np.uint8 and out["valid"].all()
        assert warp_error(out) < 2.0 and warp_error_right(out) < 2.0
    # On the fronto-parallel plane (12 px everywhere) the factor can be read off: 12 f everywhere.
    fx = float(out["disp"][0, 0]) / 12.0
    assert 1.5 <= fx <= 2.0 and np.allclose(out["disp"], 12.0 * fx)
    assert warp_error(out, disp_scale=1 / fx) > 2 * warp_error(out)  # unscaled, the identity breaks
    # The images are the predictor's cubic upsampling of the input, cropped back to the input's size.
    ow = int(round(160 * fx))
    assert ow / 160 == pytest.approx(fx, abs=1e-6)
    found = False
    for oh in range(int(96 * fx) - 1, int(96 * fx) + 3):  # the height is rounded from the drawn factor
        big = np.clip(np.rint(_resize(pair["left"].astype(np.float32), oh, ow)), 0, 255)
        found |= any(np.abs(big[y:y + 96, x:x + 160] - out["left"]).max() <= 1
                     for y in range(oh - 96 + 1) for x in range(ow - 160 + 1))
    assert found
    # Seeded, and off with prob 0.
    np.testing.assert_array_equal(Upsample((1.5, 2.0))(pair, np.random.default_rng(seed))["left"], out["left"])
    assert Upsample(prob=0.0)(pair, np.random.default_rng(seed)) is pair


def test_upsample_marks_disparities_beyond_max_disp_invalid():
    pair = slanted_pair()  # 12-21 px, 2x: 24-42 px
    out = Upsample((2.0, 2.0), max_disp=30.0)(pair, np.random.default_rng(0))
    assert out["disp"].min() >= 23.9 and out["disp"].max() > 30.0
    np.testing.assert_array_equal(out["valid"], out["disp"] <= 30.0)
    with pytest.raises(ValueError, match="upsample factor"):
        Upsample((0.5, 2.0))
    with pytest.raises(ValueError, match="upsample prob"):
        Upsample(prob=1.5)


def test_build_transforms_upsamples_after_the_camera_effects():
    t = build_transforms((32, 64), camera=True, upsample={"factor": [1.4, 2.0], "max_disp": 192})
    names = [type(s).__name__ for s in t.transforms]
    assert names == ["RandomCrop", "CameraEffects", "Upsample", "ToTensor", "PadToMultiple"]
    assert t.transforms[2].factor == (1.4, 2.0) and t.transforms[2].max_disp == 192.0


def _plain_pair(noise: float, quality: int | None = None, h: int = 96, w: int = 160) -> dict:
    """A slanted plane (12 px + 0.05 x) painted with a faint texture and a gentle ramp, each view with
    its own Gaussian noise of ``noise`` grey levels (common to the channels), maybe JPEG'd."""
    import cv2

    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    rng = np.random.default_rng(0)
    views = []
    for u in (x, (x + 12.0) / 0.95):
        v = 127.5 + 0.1 * (_texture(u, y) - 127.5) + 0.2 * u[..., None]
        v = np.clip(np.rint(v + noise * rng.standard_normal((h, w, 1))), 0, 255).astype(np.uint8)
        if quality is not None:
            v = cv2.imdecode(cv2.imencode(".jpg", v, [cv2.IMWRITE_JPEG_QUALITY, quality])[1], cv2.IMREAD_COLOR)
        views.append(v)
    return {"left": views[0], "right": views[1], "disp": (12.0 + 0.05 * x).astype(np.float32),
            "valid": np.ones((h, w), bool)}


def test_denoise_smooths_noisy_plain_pairs_as_predict_does():
    from lightstereo.pipeline.denoise import between_noise_gate, denoise_views, left_noise_gate, noise_statistics

    for pair, gate in ((_plain_pair(2.0), "left"), (_plain_pair(2.0, quality=85), "between")):
        left, right = pair["left"] / np.float32(255.0), pair["right"] / np.float32(255.0)
        noise = left_noise_gate(left)
        assert (noise > 0) == (gate == "left")  # JPEG hides the noise from the left view's own estimate
        if gate == "between":
            noise = between_noise_gate(left, right, pair["disp"])
        assert 0.5 < noise < 2.5
        out = Denoise()(pair, np.random.default_rng(0))
        want = denoise_views(left, right, noise)
        for key, view in zip(("left", "right"), want):
            assert out[key].dtype == np.float32 and out[key].shape == pair[key].shape
            np.testing.assert_allclose(out[key], view * 255.0, atol=1e-3)
        assert out["disp"] is pair["disp"] and out["valid"] is pair["valid"]
        if gate == "left":  # the noise the left view's estimate reads falls by more than half
            assert noise_statistics(out["left"] / 255.0)[0] < 0.5 * noise
    # Clean pairs, textured or plain, and pairs the draw skips pass as they are.
    for pair in (slanted_pair(), _plain_pair(0.0), _plain_pair(0.0, quality=85)):
        assert Denoise()(pair, np.random.default_rng(0)) is pair
    noisy = _plain_pair(2.0)
    assert Denoise(prob=0.0)(noisy, np.random.default_rng(0)) is noisy
    # Pixels without ground truth do not reach the estimate between the views: none at all, no gate.
    hidden = dict(_plain_pair(2.0, quality=85), valid=np.zeros((96, 160), bool))
    assert Denoise()(hidden, np.random.default_rng(0)) is hidden
    with pytest.raises(ValueError, match="denoise prob"):
        Denoise(prob=-0.1)


def test_build_transforms_denoises_after_the_camera_effects_and_before_upsampling():
    t = build_transforms((32, 64), camera=True, denoise=True, upsample=True)
    names = [type(s).__name__ for s in t.transforms]
    assert names == ["RandomCrop", "CameraEffects", "Denoise", "Upsample", "ToTensor", "PadToMultiple"]
    assert build_transforms((32, 64), denoise={"prob": 0.25}).transforms[1].prob == 0.25


def test_to_tensor_normalises_with_imagenet_statistics():
    sample = {"left": np.full((2, 3, 3), 255, np.uint8), "right": np.zeros((2, 3, 3), np.uint8),
              "disp": np.array([[1, 0, 2], [np.inf, 3, 4]], np.float32), "name": "x"}
    out = ToTensor()(sample)
    assert out["left"].shape == (3, 2, 3) and out["left"].dtype == torch.float32
    for c in range(3):
        assert torch.allclose(out["left"][c], torch.tensor((1 - IMAGENET_MEAN[c]) / IMAGENET_STD[c]))
        assert torch.allclose(out["right"][c], torch.tensor(-IMAGENET_MEAN[c] / IMAGENET_STD[c]))
    assert out["valid"].tolist() == [[True, False, True], [False, True, True]]
    assert out["name"] == "x"


def test_pad_to_multiple_records_the_pad_and_crops_back():
    pair = slanted_pair(50, 70)
    out = PadToMultiple(32)(ToTensor()(pair))
    assert out["left"].shape == (3, 64, 96) and out["disp"].shape == (64, 96)
    pad = Padding(*out["pad"].tolist())
    assert (pad.top + pad.bottom, pad.left + pad.right) == (14, 26)
    ref = ToTensor()(pair)
    for key in ("left", "right", "disp", "valid", "disp_right"):
        assert torch.equal(pad.crop(out[key]), ref[key])
    assert out["valid"].sum() == 50 * 70  # padded pixels are never ground truth
    assert (out["disp"][~out["valid"]] == 0).all()


def _full_pipeline():
    return build_transforms((64, 96), color_jitter=True, erase={"prob": 1.0, "size_range": (5, 15)},
                            scale={"stretch": 0.2}, vertical_jitter={"prob": 1.0})


def test_pipeline_is_deterministic_under_a_seed():
    pair = slanted_pair()
    t = _full_pipeline()
    a, b = t(pair, 123), t(pair, 123)
    c = t(pair, 124)
    for key in ("left", "right", "disp", "valid", "pad"):
        assert torch.equal(a[key], b[key]), key
    assert not torch.equal(a["left"], c["left"])
    assert a["left"].shape == (3, 64, 96)


def test_geometric_pipeline_keeps_warping_identity():
    pair = slanted_pair()
    t = Compose([RandomScale(-0.2, 0.4, stretch=0.1, min_size=(64, 96)), RandomCrop((64, 96))])
    for seed in range(4):
        out = t(pair, seed)
        assert out["left"].shape == (64, 96, 3)
        assert warp_error(out) < 2.0 and warp_error_right(out) < 2.0


def test_sample_seed_depends_on_every_component():
    seeds = {sample_seed(s, e, i) for s in (0, 1) for e in (0, 1) for i in (0, 1, 2)}
    assert len(seeds) == 12
    assert sample_seed(0, 1, 2) == sample_seed(0, 1, 2)
    assert all(0 <= s < 2**63 for s in seeds)


def test_invalid_settings_are_refused():
    with pytest.raises(ValueError, match="crop size"):
        RandomCrop((0, 10))
    with pytest.raises(ValueError, match="hue"):
        PhotometricJitter(hue=0.7)
    with pytest.raises(ValueError, match="gamma"):
        PhotometricJitter(gamma=(1.2, 0.8))
    with pytest.raises(ValueError, match="disp_mode"):
        RandomScale(disp_mode="cubic")
    with pytest.raises(ValueError, match="scale range"):
        RandomScale(0.5, 0.1)
    with pytest.raises(ValueError, match="erase"):
        RandomErase(max_patches=0)
    with pytest.raises(ValueError, match="share"):
        RandomCrop((8, 8))({"left": np.zeros((10, 10, 3), np.uint8), "right": np.zeros((10, 12, 3), np.uint8),
                            "disp": np.zeros((10, 10), np.float32)}, np.random.default_rng(0))
    with pytest.raises(ValueError, match="ToTensor"):
        PadToMultiple()(slanted_pair(8, 8))
    with pytest.raises(ValueError, match="blur"):
        CameraEffects(blur=-1)
    with pytest.raises(ValueError, match="noise_prob"):
        CameraEffects(noise_prob=1.5)
    with pytest.raises(ValueError, match="shading"):
        CameraEffects(shading=1.0)
    with pytest.raises(ValueError, match="jpeg_quality"):
        CameraEffects(jpeg_quality=(95, 60))
