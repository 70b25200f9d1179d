"""The synthetic dataset: exact geometry, exact occlusions, determinism, disparity coverage."""
import cv2
import numpy as np
import pytest

from lightstereo.data.synthetic import PHOTO_NAMES, Layer, Shape, SyntheticStereo, random_scene, render


def _coordinate_textures(layers):
    """Replace textures by (x_left, y, layer id) so the right image reports which point it sees."""
    for i, layer in enumerate(layers):
        h, w = layer.texture.shape[:2]
        tex = np.zeros((h, w, 3), np.float32)
        tex[..., 0] = layer.x0 + np.arange(w, dtype=np.float32)[None, :]
        tex[..., 1] = layer.y0 + np.arange(h, dtype=np.float32)[:, None]
        tex[..., 2] = i
        layer.texture = tex
    return layers


def _warp_right_to_left(right, disp):
    h, w = disp.shape
    mx = (np.arange(w)[None, :] - disp).astype(np.float32)
    my = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, 1)
    return cv2.remap(right, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=-1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_right_view_warped_by_gt_reproduces_left_at_subpixel_accuracy(seed):
    h, w, max_disp = 96, 160, 48
    layers = _coordinate_textures(random_scene(np.random.default_rng(seed), h, w, max_disp))
    out = render(layers, h, w)
    disp, occ = out["disp"], out["occluded"]
    warped = _warp_right_to_left(out["right"], disp)
    # Right-view pixels on both sides of the sampling point must show the same layer for bilinear
    # interpolation to be meaningful; elsewhere the test has no sub-pixel claim to check.
    xr = np.arange(w)[None, :] - disp
    x0 = np.clip(np.floor(xr).astype(int), 0, w - 1)
    x1 = np.clip(x0 + 1, 0, w - 1)
    rows = np.arange(h)[:, None]
    layer_left = out["left"][..., 2]
    same = (out["right"][rows, x0, 2] == layer_left) & (out["right"][rows, x1, 2] == layer_left)
    check = ~occ & same & (xr >= 0) & (xr <= w - 1)
    assert check.mean() > 0.5, "too few checkable pixels: the scene generator changed?"
    x_err = np.abs(warped[..., 0] - out["left"][..., 0])[check]
    y_err = np.abs(warped[..., 1] - out["left"][..., 1])[check]
    assert x_err.max() < 0.1, f"warped x differs by up to {x_err.max():.3f} px"
    assert np.median(x_err) < 0.03
    assert y_err.max() < 1e-3
    # Visible pixels see their own layer at the nearest right pixel (all but boundary pixels, where
    # the nearest integer position can fall just across an occluding edge).
    nearest = np.clip(np.rint(xr).astype(int), 0, w - 1)
    vis = ~occ & (xr >= 0.5) & (xr <= w - 1.5)
    sees = out["right"][rows, nearest, 2] == layer_left
    assert sees[vis].mean() > 0.95


def _square_scene(bg_disp=10.0, obj_disp=30.0, h=80, w=200):
    ones = lambda hh, ww: np.zeros((hh, ww, 3), np.float32)
    bg = Layer(Shape("all", w / 2, h / 2, 0.0, {}), bg_disp, 0, 0, 0, 0, 0, 0, 0.25, 63, ones(h, w + 70), -2, 0, w + 68, h)
    square = Shape("polygon", 120.0, 40.0, 0.0, {"r": 29, "halfplanes": [(1, 0, 20), (-1, 0, 20), (0, 1, 20), (0, -1, 20)]})
    obj = Layer(square, obj_disp, 0, 0, 0, 0, 120, 40, 0.25, 63, ones(44, 44), 98, 18, 142, 62)
    return [bg, obj]


def test_occlusion_mask_is_the_band_hidden_by_a_foreground_edge():
    out = render(_square_scene(), 80, 200)
    occ = out["occluded"]
    # The square covers x in (100, 140), y in (20, 60) at disparity 30 over a background at 10:
    # background pixels x = 81..100 on those rows map into the square's right-view image (70, 110).
    expected = np.zeros_like(occ)
    expected[:, :10] = True  # matches that leave the right image (x - 10 < 0)
    expected[21:60, 81:101] = True
    np.testing.assert_array_equal(out["disp"][21:60, 101:140], 30.0)
    assert out["disp"][40, 100] == pytest.approx(10.0)
    np.testing.assert_array_equal(occ, expected)
    # The right view's disparity sees the square shifted left by 30.
    np.testing.assert_array_equal(out["disp_right"][21:60, 71:110], 30.0)


def test_deterministic_by_seed_and_index():
    a = SyntheticStereo(4, 64, 96, 32, seed=5)
    b = SyntheticStereo(4, 64, 96, 32, seed=5)
    c = SyntheticStereo(4, 64, 96, 32, seed=6)
    for key in ("left", "right", "disp", "valid"):
        np.testing.assert_array_equal(a[2][key], b[2][key])
    assert not np.array_equal(a[2]["left"], c[2]["left"])
    assert not np.array_equal(a[1]["disp"], a[2]["disp"])


def test_sample_contract_and_nonocc():
    ds = SyntheticStereo(2, 48, 80, 32, seed=3, nonocc=True)
    s = ds[0]
    assert s["left"].shape == s["right"].shape == (48, 80, 3) and s["left"].dtype == np.uint8
    assert s["disp"].shape == (48, 80) and s["disp"].dtype == np.float32
    assert s["valid"].dtype == bool
    np.testing.assert_array_equal(s["valid"], ~s["occluded"] & (s["disp"] > 0))
    assert s["name"] == "synthetic_3_000000"
    with pytest.raises(IndexError):
        ds[2]


def test_disparities_spread_over_the_requested_range():
    max_disp = 64
    ds = SyntheticStereo(6, 96, 160, max_disp, seed=11)
    d = np.concatenate([ds[i]["disp"].ravel() for i in range(len(ds))])
    assert d.min() >= 0.25 and d.max() <= max_disp - 1
    counts, _ = np.histogram(d, bins=4, range=(0, max_disp))
    assert (counts / d.size > 0.03).all(), f"some quarter of the range is nearly empty: {counts / d.size}"


def test_textures_exclude_stereo_pairs():
    assert not any("motorcycle" in name for name in PHOTO_NAMES)


def test_far_background_option():
    # 0 (the default) draws nothing extra: the scenes are exactly the default ones.
    a, b = SyntheticStereo(2, 64, 96, 32, seed=5), SyntheticStereo(2, 64, 96, 32, seed=5, far_background=0.0)
    for key in ("left", "right", "disp"):
        np.testing.assert_array_equal(a[1][key], b[1][key])
    bg = [random_scene(np.random.default_rng([3, i]), 64, 96, 128.0, far_background=1.0)[0].d0 for i in range(40)]
    assert all(0.25 <= d <= 8.0 for d in bg)
    default_bg = [random_scene(np.random.default_rng([3, i]), 64, 96, 128.0)[0].d0 for i in range(40)]
    assert sum(d <= 8.0 for d in default_bg) < 20
    with pytest.raises(ValueError, match="far_background"):
        SyntheticStereo(2, 64, 96, 32, far_background=1.5)


def _sample_digest(sample) -> str:
    import hashlib

    h = hashlib.sha256()
    for key in ("left", "right", "disp", "disp_right", "occluded", "valid"):
        h.update(np.ascontiguousarray(sample[key]).tobytes())
    return h.hexdigest()


# Digests of the default family as rendered at commit 524fce3, before scene families existed (numpy and
# OpenCV of the project's environment). A change here means the default scenes, which the shipped
# weights were trained on, are no longer those of earlier releases.
_DEFAULT_DIGESTS = {
    (7, 0.0, (25, 70)): ["15721984f01f898d1129e2ff10bc3b1b94071fcf7de4c7a7ac1dfc223903f163",
                         "679aa24302c62358caa19a302ac07821bd8a36a118f605a8e632ca1b580934f2",
                         "01d3cedea561072b10f61dd75df32df982392132e3f7b120714dc40c487f2727"],
    (7, 0.5, (5, 20)): ["c931f167cb85787e948ef60774c07b74178879f405fbece384712ef1bb12455a",
                        "6ba9fa918a6fb821f8d01378935b574023d4a7ea8101e9b9a2963686756eb9ed",
                        "151fb55053432a946e745d6b94c9de63522eec95d8d446738c21500e582a8f36"],
}


@pytest.mark.parametrize("key", list(_DEFAULT_DIGESTS))
def test_default_scenes_are_byte_identical_to_earlier_releases(key):
    seed, far_background, num_objects = key
    ds = SyntheticStereo(3, 64, 96, 32, seed=seed, far_background=far_background, num_objects=num_objects)
    assert [_sample_digest(ds[i]) for i in range(3)] == _DEFAULT_DIGESTS[key]
