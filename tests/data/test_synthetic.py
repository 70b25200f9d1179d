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


def _warp_check(out):
    """The right view warped by the ground truth, and the pixels where that warp has a sub-pixel claim.

    Right-view pixels on both sides of the sampling point must show the same layer (channel 2 of the
    coordinate textures) for bilinear interpolation to be meaningful; elsewhere there is nothing to check.
    Returns ``(warped, xr, rows, layer_left, check)``.
    """
    disp, occ = out["disp"], out["occluded"]
    h, w = disp.shape
    warped = _warp_right_to_left(out["right"], disp)
    xr = np.arange(w)[None, :] - disp
    x0 = np.clip(np.floor(xr).astype(int), 0, w - 1)
    x1 = np.clip(x0 + 1, 0, w - 1)
    rows = np.arange(h)[:, None]
    layer_left = out["left"][..., 2]
    same = (out["right"][rows, x0, 2] == layer_left) & (out["right"][rows, x1, 2] == layer_left)
    return warped, xr, rows, layer_left, ~occ & same & (xr >= 0) & (xr <= w - 1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_right_view_warped_by_gt_reproduces_left_at_subpixel_accuracy(seed):
    h, w, max_disp = 96, 160, 48
    layers = _coordinate_textures(random_scene(np.random.default_rng(seed), h, w, max_disp))
    out = render(layers, h, w)
    disp, occ = out["disp"], out["occluded"]
    warped, xr, rows, layer_left, check = _warp_check(out)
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


# ------------------------------------------------------------------------------ scene families

from lightstereo.data.synthetic import (KITTI_WIDTH, LAYOUTS, Camera, Face,  # noqa: E402
                                        driving_scene, faces_to_layers, room_scene)

_FAMILY_SCENES = {"driving": driving_scene, "room": room_scene}


@pytest.mark.parametrize("family,seed", [("driving", 0), ("driving", 1), ("room", 0), ("room", 1)])
def test_family_right_view_warped_by_gt_reproduces_left(family, seed):
    h, w, max_disp = 96, 160, 48
    layers, _ = _FAMILY_SCENES[family](np.random.default_rng(seed), h, w, max_disp)
    out = render(_coordinate_textures(layers), h, w)
    disp, occ = out["disp"], out["occluded"]
    assert np.isfinite(disp).all() and disp.min() >= 0.25 and disp.max() <= max_disp - 1
    warped, xr, rows, layer_left, check = _warp_check(out)
    assert check.mean() > 0.5
    x_err = np.abs(warped[..., 0] - out["left"][..., 0])[check]
    y_err = np.abs(warped[..., 1] - out["left"][..., 1])[check]
    assert x_err.max() < 0.1 and np.median(x_err) < 0.03 and y_err.max() < 1e-3
    # The two views' z-buffers agree: a visible left pixel's match sees the same disparity in the right
    # view; an occluded one's match sees something nearer (boundary pixels aside).
    nearest = np.clip(np.rint(xr).astype(int), 0, w - 1)
    inside = (xr >= 0.5) & (xr <= w - 1.5)
    d_right = out["disp_right"][rows, nearest]
    vis, hid = ~occ & inside, occ & inside
    assert (np.abs(d_right - disp) < 0.5)[vis].mean() > 0.97
    if hid.sum() > 20:
        assert (d_right > disp + 0.01)[hid].mean() > 0.7  # thin occluders' nearest pixel can miss them
    np.testing.assert_array_equal(occ[~inside & (xr < 0)], True)


def test_faces_project_to_the_planes_disparity_and_exact_occlusion():
    # A wall at 5 m and a square at 5/3 m seen by f = 100 px, baseline 0.5 m: disparities 10 and 30 px,
    # the square spanning x in (100.5, 139.5), y in (20.5, 59.5): the hand-made scene of the test above.
    cam = Camera(f=100.0, cx=80.0, cy=40.0, baseline=0.5)

    def quad(x0, x1, y0, y1, z):
        pts = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        return np.array([[(x - cam.cx) * z / cam.f, (y - cam.cy) * z / cam.f, z] for x, y in pts])

    flat = np.zeros((4, 4, 3), np.float32)
    wall = Face(quad(-40, 320, -30, 110, 5.0), flat, 1.0)
    square = Face(quad(100.5, 139.5, 20.5, 59.5, 5.0 / 3.0), flat, 1.0)
    layers = faces_to_layers([wall, square], cam, 80, 200, 64)
    assert [round(layer.d0, 9) for layer in layers] == [10.0, 30.0]
    assert all(abs(layer.gx) < 1e-12 and abs(layer.gy) < 1e-12 for layer in layers)
    out = render(layers, 80, 200)
    expected = np.zeros((80, 200), bool)
    expected[:, :10] = True
    expected[21:60, 81:101] = True
    np.testing.assert_array_equal(out["occluded"], expected)
    np.testing.assert_allclose(out["disp"][21:60, 101:140], 30.0, rtol=1e-6)
    # A plane slanted in depth (x = 2 m, a wall beside the road): d = B / 2 m * (x - cx), linear in x.
    side = Face(np.array([[2.0, -1.0, 3.0], [2.0, -1.0, 30.0], [2.0, 1.0, 30.0], [2.0, 1.0, 3.0]]), flat, 1.0)
    (layer,) = faces_to_layers([side], cam, 80, 200, 64)
    assert layer.gx == pytest.approx(0.25) and layer.gy == pytest.approx(0.0, abs=1e-12)
    assert float(layer.disparity(np.array([120.0]), np.array([40.0]))[0]) == pytest.approx(0.25 * 40)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_driving_road_disparity_is_linear_in_the_row_and_kitti_sized(seed):
    h, w, max_disp = 96, 160, 64
    layers, cam = driving_scene(np.random.default_rng(seed), h, w, max_disp)
    out = render(_coordinate_textures(layers), h, w)
    road = out["left"][..., 2] == 1  # layer 0 is the sky, layer 1 the road
    ys, xs = np.nonzero(road)
    assert ys.size > 0.2 * h * w and (ys > cam.cy).all()
    slope = float(layers[1].gy)
    expected = np.clip(slope * (ys - cam.cy), 0.25, max_disp - 1)
    np.testing.assert_allclose(out["disp"][ys, xs], expected, rtol=1e-5, atol=1e-4)
    assert layers[1].gx == pytest.approx(0.0, abs=1e-12)
    # The bottom row is at 150-200 px scaled from a KITTI-wide frame.
    bottom = slope * (h - cam.cy)
    assert 150 * w / KITTI_WIDTH - 1e-6 <= bottom <= 200 * w / KITTI_WIDTH + 1e-6
    # The sky sits at 0.25 px and a far background below 2 px shows somewhere above the horizon.
    assert layers[0].d0 == 0.25
    assert (out["disp"][: int(cam.cy)] <= 2.0).mean() > 0.02


def test_driving_road_disp_sets_the_rig():
    h, w, max_disp = 96, 160, 64
    # The default is the wide rig of earlier releases, sample for sample.
    a = SyntheticStereo(2, h, w, max_disp, seed=3, layout="driving")
    b = SyntheticStereo(2, h, w, max_disp, seed=3, layout="driving", road_disp=(150, 200))
    np.testing.assert_array_equal(a[1]["disp"], b[1]["disp"])
    np.testing.assert_array_equal(a[1]["left"], b[1]["left"])
    # KITTI's geometry: the bottom row at 55-80 px of a 1242-wide frame, scaled to this width.
    for seed in range(3):
        layers, cam = driving_scene(np.random.default_rng(seed), h, w, max_disp, road_disp=(55, 80))
        bottom = float(layers[1].gy) * (h - cam.cy)
        assert 55 * w / KITTI_WIDTH - 1e-6 <= bottom <= 80 * w / KITTI_WIDTH + 1e-6
    kitti = SyntheticStereo(2, h, w, max_disp, seed=3, layout="driving", road_disp=[55, 80])
    assert kitti[1]["disp"].max() < 0.6 * a[1]["disp"].max()
    for bad in [(80, 55), (0, 10), (50,)]:
        with pytest.raises(ValueError, match="road_disp"):
            SyntheticStereo(2, h, w, max_disp, layout="driving", road_disp=bad)


def test_driving_weak_facades_paints_plain_buildings():
    h, w, max_disp = 96, 320, 64
    # 0, the default, draws nothing more: the driving scenes of earlier releases, sample for sample.
    a = SyntheticStereo(2, h, w, max_disp, seed=3, layout="driving")
    b = SyntheticStereo(2, h, w, max_disp, seed=3, layout="driving", weak_facades=0.0)
    for key in ("left", "disp"):
        np.testing.assert_array_equal(a[1][key], b[1][key])

    def flat_share(ds):  # pixels of the upper half with almost no image gradient
        shares = []
        for i in range(len(ds)):
            g = cv2.cvtColor(ds[i]["left"], cv2.COLOR_RGB2GRAY).astype(np.float32)
            mag = np.hypot(cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1))
            shares.append(float((mag[: h // 2] < 4).mean()))
        return float(np.mean(shares))

    textured = flat_share(SyntheticStereo(8, h, w, max_disp, seed=3, layout="driving"))
    plain = flat_share(SyntheticStereo(8, h, w, max_disp, seed=3, layout="driving", weak_facades=1.0))
    assert plain > textured + 0.1  # measured: 0.36 against 0.14
    with pytest.raises(ValueError, match="weak_facades"):
        SyntheticStereo(2, h, w, max_disp, layout="driving", weak_facades=1.5)


def test_families_are_deterministic_and_mixed_by_ratio():
    for family in ("driving", "room"):
        a = SyntheticStereo(3, 48, 80, 32, seed=4, layout=family)
        b = SyntheticStereo(3, 48, 80, 32, seed=4, layout=family)
        s = a[1]
        for key in ("left", "right", "disp", "occluded"):
            np.testing.assert_array_equal(s[key], b[1][key])
        assert not np.array_equal(s["disp"], a[2]["disp"])
        assert s["name"] == f"synthetic_{family}_4_000001"
        assert s["disp"].min() >= 0.25 and s["disp"].max() <= 31
    ratios = {"default": 0.4, "driving": 0.35, "room": 0.25}
    mixed = SyntheticStereo(2000, 48, 80, 32, seed=9, layout=ratios)
    families = [mixed.family(i) for i in range(2000)]
    assert families == [SyntheticStereo(2000, 48, 80, 32, seed=9, layout=ratios).family(i) for i in range(2000)]
    for name, share in ratios.items():
        assert abs(families.count(name) / 2000 - share) < 0.04, (name, families.count(name))
    # A mixed dataset's default samples are the default family's samples of the same index.
    plain = SyntheticStereo(2000, 48, 80, 32, seed=9)
    i = families.index("default")
    np.testing.assert_array_equal(mixed[i]["left"], plain[i]["left"])
    j = families.index("room")
    np.testing.assert_array_equal(mixed[j]["disp"], SyntheticStereo(2000, 48, 80, 32, seed=9, layout="room")[j]["disp"])
    assert SyntheticStereo(5, 48, 80, 32, layout={"room": 2.0, "driving": 0}).layout_weights == {"room": 1.0}


def test_photometric_effects_leave_the_ground_truth_alone():
    # Driving samples get exposure differences and glare, room samples a grey-level share: the geometry
    # is the scene function's own.
    for family, fn in _FAMILY_SCENES.items():
        ds = SyntheticStereo(12, 48, 80, 32, seed=2, layout=family)
        for i in (0, 1):
            layers, _ = fn(np.random.default_rng([2, i]), 48, 80, 32.0)
            np.testing.assert_array_equal(ds[i]["disp"], render(layers, 48, 80)["disp"])
    rooms = SyntheticStereo(12, 48, 80, 32, seed=2, layout="room")
    grey = [bool((s["left"][..., 0] == s["left"][..., 1]).all() and (s["right"][..., 1] == s["right"][..., 2]).all())
            for s in (rooms[i] for i in range(12))]
    assert 0 < sum(grey) < 12


def test_layout_errors():
    assert LAYOUTS == ("default", "driving", "room")
    with pytest.raises(ValueError, match="unknown synthetic layout 'forest'"):
        SyntheticStereo(2, 48, 80, 32, layout="forest")
    with pytest.raises(ValueError, match="unknown synthetic layout 'sea'"):
        SyntheticStereo(2, 48, 80, 32, layout={"default": 1.0, "sea": 1.0})
    with pytest.raises(ValueError, match="non-negative with a positive sum"):
        SyntheticStereo(2, 48, 80, 32, layout={"default": -1.0, "room": 2.0})
    with pytest.raises(ValueError, match="non-negative with a positive sum"):
        SyntheticStereo(2, 48, 80, 32, layout={"room": 0.0})
    with pytest.raises(ValueError, match="family name or a mapping"):
        SyntheticStereo(2, 48, 80, 32, layout=3)


@pytest.mark.parametrize("dy", [2.0, -1.0, 0.5])
def test_right_dy_moves_only_the_right_view(dy):
    kw = dict(num_samples=2, height=64, width=96, max_disp=32, seed=3)
    a, b = SyntheticStereo(**kw)[1], SyntheticStereo(**kw, right_dy=dy)[1]
    for key in ("left", "disp", "occluded", "valid"):
        assert np.array_equal(a[key], b[key]), key
    if dy == int(dy):  # a whole-pixel shift moves the rendered rows exactly
        k = int(abs(dy))
        top, bottom = (slice(0, -k), slice(k, None)) if dy > 0 else (slice(k, None), slice(0, -k))
        assert np.array_equal(a["right"][top], b["right"][bottom])
        assert np.array_equal(a["disp_right"][top], b["disp_right"][bottom])
    else:  # half a pixel: each row is the mean of two neighbours of the aligned render (to rounding)
        mid = (a["right"][:-1].astype(np.float32) + a["right"][1:]) / 2
        assert np.abs(mid[:-1] - b["right"][1:-1]).max() <= 1.0
    assert not np.array_equal(a["right"], b["right"])


def test_right_dy_must_be_a_small_finite_shift():
    for bad in (float("nan"), 20.0):
        with pytest.raises(ValueError, match="right_dy"):
            SyntheticStereo(num_samples=1, height=64, width=96, max_disp=32, right_dy=bad)
        with pytest.raises(ValueError, match="right_tilt"):
            SyntheticStereo(num_samples=1, height=64, width=96, max_disp=32, right_tilt=bad)


def test_right_tilt_moves_the_right_view_column_by_column():
    kw = dict(num_samples=2, height=64, width=97, max_disp=32, seed=3)
    a, b = SyntheticStereo(**kw)[1], SyntheticStereo(**kw, right_dy=1.0, right_tilt=2.0)[1]
    for key in ("left", "disp", "occluded", "valid"):
        assert np.array_equal(a[key], b[key]), key
    # The left edge stays where it was, the centre column moves 1 px down and the right edge 2 px.
    for x, k in ((0, 0), (48, 1), (96, 2)):
        assert np.array_equal(a["disp_right"][: 64 - k, x], b["disp_right"][k:, x]), x


def test_sensor_noise_is_grey_independent_between_views_and_leaves_the_scene():
    kw = dict(num_samples=2, height=96, width=128, max_disp=32, seed=3, layout="room")
    clean, noisy = SyntheticStereo(**kw)[1], SyntheticStereo(**kw, sensor_noise=3.0)[1]
    again = SyntheticStereo(**kw, sensor_noise=3.0)[1]
    for key in ("disp", "disp_right", "occluded", "valid"):
        assert np.array_equal(clean[key], noisy[key]), key
    residual = {}
    for view in ("left", "right"):
        assert np.array_equal(noisy[view], again[view])  # seeded by (seed, index)
        # Away from clipping, the noise is one draw per pixel in all three channels.
        inside = ((clean[view] > 12) & (clean[view] < 243)).all(axis=-1)
        r = noisy[view].astype(np.float64) - clean[view]
        assert np.abs(r[..., 0] - r[..., 1])[inside].max() <= 1 and np.abs(r[..., 0] - r[..., 2])[inside].max() <= 1
        residual[view] = r[..., 0][inside]
        assert 2.6 < residual[view].std() < 3.4 and abs(residual[view].mean()) < 0.15
    n = min(residual["left"].size, residual["right"].size)
    assert abs(np.corrcoef(residual["left"][:n], residual["right"][:n])[0, 1]) < 0.05


def test_sensor_noise_must_be_a_finite_standard_deviation():
    for bad in (float("nan"), -1.0, 100.0):
        with pytest.raises(ValueError, match="sensor_noise"):
            SyntheticStereo(num_samples=1, height=64, width=96, max_disp=32, sensor_noise=bad)


def test_jpeg_quality_compresses_both_views_after_the_noise_and_leaves_the_scene():
    import cv2

    kw = dict(num_samples=2, height=96, width=128, max_disp=32, seed=3, layout="room", sensor_noise=2.0)
    raw, jpg = SyntheticStereo(**kw)[1], SyntheticStereo(**kw, jpeg_quality=85)[1]
    for key in ("disp", "disp_right", "occluded", "valid"):
        assert np.array_equal(raw[key], jpg[key]), key
    for view in ("left", "right"):
        ok, buf = cv2.imencode(".jpg", raw[view][..., ::-1].copy(), [cv2.IMWRITE_JPEG_QUALITY, 85])
        assert np.array_equal(jpg[view], cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])  # RGB kept in order
        assert jpg[view].dtype == np.uint8 and not np.array_equal(jpg[view], raw[view])
    for bad in (0, 101, 85.0):
        with pytest.raises(ValueError, match="jpeg_quality"):
            SyntheticStereo(num_samples=1, height=64, width=96, max_disp=32, jpeg_quality=bad)


# ------------------------------------------------------------------------------ a folder of photographs

def _photo_folder(tmp_path, n=3):
    """``n`` photographs of one saturated colour each (pure red, green, blue), so their pixels are
    recognisable in a render; plus a file that is not an image, which is skipped."""
    folder = tmp_path / "photos"
    (folder / "sub").mkdir(parents=True)
    for i in range(n):
        img = np.zeros((40, 60, 3), np.uint8)
        img[..., i % 3] = 255  # BGR on disk
        img[::7] = 0  # a little structure, so that a crop is not flat
        cv2.imwrite(str(folder / ("sub" if i else "") / f"p{i}.png"), img)
    (folder / "notes.txt").write_text("not an image")
    return folder


def test_photo_folder_is_read_recursively_as_rgb(tmp_path):
    from lightstereo.data.synthetic import folder_photos

    photos = folder_photos(str(_photo_folder(tmp_path)))
    assert len(photos) == 3
    assert all(p.dtype == np.uint8 and p.shape == (40, 60, 3) for p in photos)
    # p0.png has channel 0 set on disk, which is blue in OpenCV's BGR order: RGB (0, 0, 255) once read.
    assert photos[0][1, 0].tolist() == [0, 0, 255]


def _primary_share(ds):
    """Share of pixels of a pure primary colour (one channel bright, the others near 0): rare in
    scikit-image's photographs, common in the test folder's."""
    shares = []
    for i in range(len(ds)):
        img = ds[i]["left"].astype(int)
        top, middle = img.max(-1), np.sort(img, -1)[..., 1]
        shares.append(float(((top > 150) & (middle < 15)).mean()))
    return float(np.mean(shares))


def test_photo_dir_paints_surfaces_with_its_photographs_and_keeps_the_geometry(tmp_path):
    folder = _photo_folder(tmp_path)
    plain = SyntheticStereo(4, 64, 96, 32, seed=11)
    photo = SyntheticStereo(4, 64, 96, 32, seed=11, photo_dir=str(folder), photo_share=1.0)
    b = photo[0]
    assert _primary_share(photo) > _primary_share(plain) + 0.02
    # The geometry still comes from the same rendering: disparity in range, exact occlusion mask kept.
    assert np.isfinite(b["disp"]).all() and b["disp"].min() >= 0.25 and b["disp"].max() <= 31
    assert b["occluded"].dtype == bool and b["valid"].dtype == bool
    # A dataset without a folder is unchanged after one with a folder has rendered (nothing leaks).
    assert _sample_digest(plain[0]) == _sample_digest(SyntheticStereo(4, 64, 96, 32, seed=11)[0])


def test_photo_dir_renders_are_deterministic_and_share_zero_uses_none_of_them(tmp_path):
    folder = str(_photo_folder(tmp_path))
    one = SyntheticStereo(2, 64, 96, 32, seed=5, layout="room", photo_dir=folder)
    two = SyntheticStereo(2, 64, 96, 32, seed=5, layout="room", photo_dir=folder)
    assert _sample_digest(one[1]) == _sample_digest(two[1])
    full = SyntheticStereo(6, 64, 96, 32, seed=5, photo_dir=folder, photo_share=1.0)
    none = SyntheticStereo(6, 64, 96, 32, seed=5, photo_dir=folder, photo_share=0.0)
    plain = SyntheticStereo(6, 64, 96, 32, seed=5)
    assert _primary_share(none) < _primary_share(plain) + 0.01 < _primary_share(full)


@pytest.mark.parametrize("bad, match", [({"photo_share": 1.5}, "photo_share"),
                                        ({"photo_dir": "/nonexistent/photos"}, "is not a folder")])
def test_photo_dir_bad_options(bad, match):
    with pytest.raises(ValueError, match=match):
        SyntheticStereo(2, 64, 96, 32, **bad)


def test_photo_dir_without_images_is_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "a.txt").write_text("x")
    with pytest.raises(ValueError, match="holds no readable image"):
        SyntheticStereo(2, 64, 96, 32, photo_dir=str(tmp_path / "empty"))
