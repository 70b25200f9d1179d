"""Calibration and rectification on views the tests render: a checkerboard and a textured plane seen by a
known rig (pinhole projection, without and with lens distortion), then ``calibrate``, ``rectify`` and
``predict --calib`` through the CLI."""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from lightstereo.calib import (Rectifier, StereoCalibration, board_points, calibrate_stereo, find_corners,
                               parse_board)
from lightstereo.cli import main
from lightstereo.data.io import read_calib, read_image, read_pfm, write_image

W, H = 480, 360
BOARD = (9, 6)
SQUARE = 0.02  # metres
K1 = np.array([[400.0, 0, 238.5], [0, 400.5, 181.2], [0, 0, 1]])
K2 = np.array([[396.0, 0, 242.0], [0, 396.5, 178.7], [0, 0, 1]])
# The right camera: x_right = R @ x_left + T, a 12 cm baseline and a small rotation (about 1.4 degrees).
R_TRUE = cv2.Rodrigues(np.array([0.012, -0.02, 0.006]))[0]
T_TRUE = np.array([[-0.12], [0.0015], [0.002]])
DIST = {"pinhole": (np.zeros(5), np.zeros(5)),
        "distorted": (np.array([-0.15, 0.06, 0.0008, -0.0006, 0.0]), np.array([-0.12, 0.04, -0.0005, 0.0007, 0.0]))}


def _poses() -> list[tuple[np.ndarray, np.ndarray]]:
    """Board poses in the left camera's frame, (rotation vector, centre): a 3 x 3 grid over the left image
    and two columns of the right image; near the outer edges only one camera sees the whole board."""
    rng = np.random.default_rng(7)
    poses = []
    targets = [(u, v, "left") for v in (75, 180, 285) for u in (95, 240, 385)] + \
              [(u, v, "right") for v in (75, 180, 285) for u in (70, 390)]
    for u, v, cam in targets:
        z = rng.uniform(0.5, 0.65)
        if cam == "right":  # a point of the right image: aim the centre at it through the right camera
            u = u + K2[0, 0] * 0.12 / z
        centre = np.array([(u - K1[0, 2]) * z / K1[0, 0], (v - K1[1, 2]) * z / K1[1, 1], z])
        rotvec = rng.uniform([-0.4, -0.4, -0.3], [0.4, 0.4, 0.3])
        poses.append((rotvec, centre))
    return poses


POSES = _poses()


def _rays(K, D, w=W, h=H) -> np.ndarray:
    """Normalised ray directions ``[h, w, 3]`` through each pixel centre of a camera with distortion D."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    if np.any(D):
        criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
        xy = cv2.undistortPoints(pts, K, D, criteria=criteria).reshape(h, w, 2)
    else:
        xy = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]], axis=2)
    return np.concatenate([xy, np.ones((h, w, 1))], axis=2)


def _plane_coords(rays, cam_R, cam_t, plane_R, plane_origin):
    """Where each ray meets a plane (given in the left camera's frame): the plane's own (u, v) coordinates."""
    axes = cam_R @ plane_R                      # the plane's axes in this camera's frame
    origin = (cam_R @ plane_origin.reshape(3, 1) + cam_t.reshape(3, 1)).ravel()
    normal = axes[:, 2]
    s = (normal @ origin) / (rays @ normal)     # [h, w] ray lengths to the plane
    local = (rays * s[..., None] - origin) @ axes  # [h, w, 3] in the plane's frame, z = 0
    return local[..., 0], local[..., 1], s


def render_board(rays, cam_R, cam_t, rotvec, centre, seed=0) -> np.ndarray:
    """A checkerboard of BOARD inner corners, anti-aliased, on a grey background (uint8 grey)."""
    plane_R = cv2.Rodrigues(np.asarray(rotvec, dtype=np.float64))[0]
    cols, rows = BOARD
    origin = np.asarray(centre) - plane_R @ np.array([(cols - 1) * SQUARE / 2, (rows - 1) * SQUARE / 2, 0.0])
    u, v, s = _plane_coords(rays, cam_R, cam_t, plane_R, origin)
    footprint = np.maximum(np.hypot(*np.gradient(u)), 1e-6)  # board metres per pixel
    # A smooth checker: the sign of sin * sin flips exactly on the square edges; tanh blurs each edge
    # over about a pixel, symmetric about the corner, as a lens and a sensor would.
    f = np.sin(np.pi * u / SQUARE) * np.sin(np.pi * v / SQUARE)
    checker = np.tanh(f * 1.5 * SQUARE / (np.pi * footprint))
    inside = (u > -SQUARE) & (u < cols * SQUARE) & (v > -SQUARE) & (v < rows * SQUARE)
    margin = (u > -2 * SQUARE) & (u < (cols + 1) * SQUARE) & (v > -2 * SQUARE) & (v < (rows + 1) * SQUARE) & (s > 0)
    img = np.full(u.shape, 110.0)
    img[margin] = 220.0
    img[inside] = 125.0 + 95.0 * checker[inside]
    img += np.random.default_rng(seed).normal(0.0, 1.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def render_plane(rays, cam_R, cam_t, texture) -> np.ndarray:
    """A textured plane 1.5 m ahead, slightly tilted: RGB uint8."""
    plane_R = cv2.Rodrigues(np.array([0.1, -0.15, 0.0]))[0]
    origin = np.array([-1.2, -0.9, 1.5])
    u, v, _ = _plane_coords(rays, cam_R, cam_t, plane_R, origin)
    scale = texture.shape[1] / 2.6  # texture pixels per metre
    return cv2.remap(texture, (u * scale).astype(np.float32), (v * scale).astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REFLECT)


def _texture(seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    tex = sum(cv2.resize(rng.random((n, n, 3)).astype(np.float32), (1024, 1024), interpolation=cv2.INTER_CUBIC) / k
              for n, k in ((16, 1.0), (64, 1.5), (256, 2.5)))
    tex = (tex - tex.min()) / (tex.max() - tex.min())
    return np.rint(tex * 255).astype(np.uint8)


@pytest.fixture(scope="module", params=list(DIST))
def board_views(request, tmp_path_factory):
    """The rig's checkerboard views on disk, plus one view whose right image misses the board."""
    D1, D2 = DIST[request.param]
    rays_l, rays_r = _rays(K1, D1), _rays(K2, D2)
    root = tmp_path_factory.mktemp(f"boards_{request.param}")
    for i, (rotvec, centre) in enumerate(POSES):
        write_image(root / f"left_{i:02d}.png", render_board(rays_l, np.eye(3), np.zeros(3), rotvec, centre, seed=i))
        write_image(root / f"right_{i:02d}.png", render_board(rays_r, R_TRUE, T_TRUE, rotvec, centre, seed=100 + i))
    # View 99: the board slid out of the right camera's field of view.
    write_image(root / "left_99.png", render_board(rays_l, np.eye(3), np.zeros(3), (0, 0, 0), (0.03, 0, 0.55)))
    write_image(root / "right_99.png", render_board(rays_r, R_TRUE, T_TRUE, (0, 0, 0), (1.5, 0, 0.55)))
    return request.param, root


@pytest.fixture(scope="module")
def calibrated(board_views):
    """``lightstereo calibrate`` run once on each rig's views: (kind, stereo.yaml, what it printed)."""
    import contextlib
    import io

    kind, root = board_views
    out = root / "stereo.yaml"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["calibrate", "--left", str(root / "left_*.png"), "--right", str(root / "right_*.png"),
                   "--board", "9x6", "--square", str(SQUARE), "-o", str(out)])
    assert rc == 0
    return kind, out, buf.getvalue()


def test_parse_board_and_points():
    assert parse_board("9x6") == (9, 6) and parse_board(" 7X5 ") == (7, 5)
    for bad in ("9", "9x1", "axb", "9x6x2"):
        with pytest.raises(ValueError, match="board"):
            parse_board(bad)
    pts = board_points((3, 2), 0.5)
    # Row by row, x fastest: the order of cv2.findChessboardCorners.
    np.testing.assert_array_equal(pts, [[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [0, 0.5, 0], [0.5, 0.5, 0], [1, 0.5, 0]])


def test_corners_are_subpixel_accurate():
    """The refined corners of a rendered board lie within 0.1 px of the projected truth."""
    rays = _rays(K1, np.zeros(5))
    rotvec, centre = POSES[5]
    img = render_board(rays, np.eye(3), np.zeros(3), rotvec, centre)
    plane_R = cv2.Rodrigues(np.asarray(rotvec, dtype=np.float64))[0]
    origin = np.asarray(centre) - plane_R @ np.array([4 * SQUARE, 2.5 * SQUARE, 0.0])
    truth, _ = cv2.projectPoints(board_points(BOARD, SQUARE).astype(np.float64), cv2.Rodrigues(plane_R)[0],
                                 origin, K1, np.zeros(5))
    found = find_corners(img, BOARD)
    assert found is not None
    truth = truth.reshape(-1, 2)
    # The grid of inner corners looks the same turned by 180 degrees: OpenCV may list it from either end.
    err = min((np.linalg.norm(c - truth, axis=1) for c in (found, found[::-1])), key=np.max)
    assert err.max() < 0.1, err.max()
    assert find_corners(np.full((H, W), 128, np.uint8), BOARD) is None


def test_calibrate_cli_recovers_the_rig(calibrated):
    kind, out, text = calibrated
    m = re.search(r"(\d+) of (\d+) views used for the stereo geometry \(intrinsics: left camera (\d+) views, "
                  r"right camera (\d+)\)", text)
    used, total, n_left, n_right = (int(g) for g in m.groups())
    assert total == len(POSES) + 1 and used >= 6 and n_left > used and n_right > used
    skipped = re.search(r"board not found in: (.*)", text).group(1).split(", ")
    assert len(skipped) == total - used and "left_99 (right view)" in skipped
    rms = float(re.search(r"RMS reprojection error: ([0-9.]+) px", text).group(1))
    assert rms < 0.2
    # The file: OpenCV reads it, with exactly these keys.
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    keys = set(fs.root().keys())
    assert {"K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q", "image_width", "image_height"} <= keys
    assert (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())) == (W, H)
    K1_est, K2_est, T_est, R_est = (fs.getNode(k).mat() for k in ("K1", "K2", "T", "R"))
    fs.release()
    for est, true in ((K1_est, K1), (K2_est, K2)):
        assert abs(est[0, 0] / true[0, 0] - 1) < 0.01 and abs(est[1, 1] / true[1, 1] - 1) < 0.01
        assert abs(est[0, 2] - true[0, 2]) < 3 and abs(est[1, 2] - true[1, 2]) < 3
    assert abs(np.linalg.norm(T_est) / np.linalg.norm(T_TRUE) - 1) < 0.01
    angle = np.linalg.norm(cv2.Rodrigues(R_est @ R_TRUE.T)[0])
    assert angle < np.deg2rad(0.1)
    calib = StereoCalibration.load(out)
    assert calib.baseline == pytest.approx(np.linalg.norm(T_est))
    assert calib.focal_px == pytest.approx(calib.P1[0, 0]) and calib.doffs == pytest.approx(0.0, abs=1e-9)
    # Q agrees: its reprojection of a disparity gives depth f * B / d.
    point = calib.Q @ np.array([100.0, 50.0, 10.0, 1.0])
    assert point[2] / point[3] == pytest.approx(calib.focal_px * calib.baseline / 10.0)


@pytest.mark.parametrize("board_views", ["pinhole"], indirect=True)  # one rig is enough
def test_calibrate_side_by_side_views(board_views, calibrated, tmp_path, capsys):
    """``--sbs`` on the views pasted side by side gives the same calibration as ``--left``/``--right``."""
    kind, root = board_views
    for left in sorted(root.glob("left_*.png")):
        pair = np.concatenate([read_image(left), read_image(root / left.name.replace("left", "right"))], axis=1)
        write_image(tmp_path / "sbs" / left.name.replace("left", "view"), pair)
    assert main(["calibrate", "--sbs", str(tmp_path / "sbs" / "*.png"), "--board", "9x6", "--square", str(SQUARE),
                 "-o", str(tmp_path / "sbs.yaml")]) == 0
    assert "view_99 (right view)" in capsys.readouterr().out
    a, b = StereoCalibration.load(calibrated[1]), StereoCalibration.load(tmp_path / "sbs.yaml")
    for key in ("K1", "D1", "K2", "D2", "R", "T", "P1", "P2", "Q"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))


def test_rectification_removes_vertical_disparity(calibrated):
    """A plane seen by the rig (right view rotated about 1.4 degrees): vertical disparity of feature
    matches drops from pixels to under 0.5 px after rectifying with the calibration from the boards."""
    kind, out, _ = calibrated
    D1, D2 = DIST[kind]
    tex = _texture()
    left = render_plane(_rays(K1, D1), np.eye(3), np.zeros(3), tex)
    right = render_plane(_rays(K2, D2), R_TRUE, T_TRUE, tex)

    def vertical_disparity(a, b):
        sift = cv2.SIFT_create()
        ka, da = sift.detectAndCompute(cv2.cvtColor(a, cv2.COLOR_RGB2GRAY), None)
        kb, db = sift.detectAndCompute(cv2.cvtColor(b, cv2.COLOR_RGB2GRAY), None)
        matches = [m for m, n in cv2.BFMatcher().knnMatch(da, db, k=2) if m.distance < 0.7 * n.distance]
        assert len(matches) > 50
        dy = np.array([ka[m.queryIdx].pt[1] - kb[m.trainIdx].pt[1] for m in matches])
        return np.abs(dy)

    before = vertical_disparity(left, right)
    assert np.median(before) > 3.0  # the test means something: the raw pair is far from rectified
    calib = StereoCalibration.load(out)
    rect_l, rect_r = Rectifier(calib)(left, right)
    after = vertical_disparity(rect_l, rect_r)
    assert np.median(after) < 0.5 and np.percentile(after, 90) < 1.0, (np.median(after), np.percentile(after, 90))
    # The known geometry agrees: plane points projected into the raw views land on one rectified row.
    plane_R = cv2.Rodrigues(np.array([0.1, -0.15, 0.0]))[0]
    g = np.stack(np.meshgrid(np.linspace(0.3, 2.1, 7), np.linspace(0.3, 1.5, 5)), -1).reshape(-1, 2)
    X = (plane_R @ np.c_[g, np.zeros(len(g))].T).T + np.array([-1.2, -0.9, 1.5])
    pl, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K1, D1)
    pr, _ = cv2.projectPoints(X, cv2.Rodrigues(R_TRUE)[0], T_TRUE, K2, D2)
    yl = cv2.undistortPoints(pl, calib.K1, calib.D1, R=calib.R1, P=calib.P1).reshape(-1, 2)
    yr = cv2.undistortPoints(pr, calib.K2, calib.D2, R=calib.R2, P=calib.P2).reshape(-1, 2)
    assert np.abs(yl[:, 1] - yr[:, 1]).max() < 0.5
    # And disparity -> depth with the file's focal length and baseline gives the plane's true depth back
    # (to 2 %: the plane is three times as far as the boards were, where a 0.01 degree error in R tells).
    Z_rect = (calib.R1 @ X.T)[2]
    depth = calib.focal_px * calib.baseline / (yl[:, 0] - yr[:, 0])
    np.testing.assert_allclose(depth, Z_rect, rtol=0.02)


def test_calibrate_refuses_bad_input(tmp_path, capsys):
    rays_l, rays_r = _rays(K1, np.zeros(5)), _rays(K2, np.zeros(5))
    blank = tmp_path / "blank"
    for i in range(3):
        write_image(blank / f"left_{i}.png", np.full((H, W), 128, np.uint8))
        write_image(blank / f"right_{i}.png", np.full((H, W), 128, np.uint8))
    two = tmp_path / "two"
    for i, (rotvec, centre) in enumerate(POSES[1:3]):
        write_image(two / f"left_{i}.png", render_board(rays_l, np.eye(3), np.zeros(3), rotvec, centre))
        write_image(two / f"right_{i}.png", render_board(rays_r, R_TRUE, T_TRUE, rotvec, centre))
    sizes = tmp_path / "sizes"
    write_image(sizes / "left_0.png", np.zeros((H, W), np.uint8))
    write_image(sizes / "right_0.png", np.zeros((H // 2, W // 2), np.uint8))

    def refused(folder, *extra, board="9x6", square="0.03"):
        rc = main(["calibrate", "--left", str(folder / "left_*.png"), "--right", str(folder / "right_*.png"),
                   "--board", board, "--square", square, "-o", str(tmp_path / "out.yaml"), *extra])
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and err.startswith("error: "), err
        assert not (tmp_path / "out.yaml").exists()
        return err

    assert "no 9x6 checkerboard found" in refused(blank)
    assert "only 2 view(s)" in refused(two)
    assert "at least 3" in refused(two)
    assert "left is 480x360 but right is 240x180" in refused(sizes)
    assert "COLSxROWS" in refused(two, board="9")
    assert "--square must be positive" in refused(two, square="-1")
    assert "--alpha" in refused(two, "--alpha", "2")
    assert "matches no image" in refused(tmp_path / "nowhere")
    assert "--sbs GLOB" in refused(two, "--sbs", str(two / "left_*.png"))
    rc = main(["calibrate", "--left", str(two / "left_*.png"), "--board", "9x6", "--square", "0.03"])
    assert rc == 2 and "--sbs GLOB" in capsys.readouterr().err


def _small_rig(kind="distorted"):
    """The test rig at 160x120 (intrinsics scaled by 1/3), rectified from its known geometry."""
    s = np.diag([1 / 3, 1 / 3, 1.0])
    D1, D2 = DIST[kind]
    return StereoCalibration.from_rig(s @ K1, D1, s @ K2, D2, R_TRUE, T_TRUE, (160, 120))


def test_stereo_yaml_round_trip_and_errors(tmp_path):
    calib = _small_rig()
    path = tmp_path / "stereo.yaml"
    calib.save(path)
    back = StereoCalibration.load(path)
    for key in ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q"):
        np.testing.assert_array_equal(getattr(back, key), getattr(calib, key))
    assert (back.width, back.height) == (160, 120)
    text = path.read_text()
    broken = tmp_path / "broken.yaml"
    broken.write_text(re.sub(r"^P1:.*?(?=^P2:)", "", text, flags=re.MULTILINE | re.DOTALL))
    with pytest.raises(ValueError, match="no P1 matrix"):
        StereoCalibration.load(broken)
    nosize = tmp_path / "nosize.yaml"
    nosize.write_text(re.sub(r"^image_width:.*$", "", text, flags=re.MULTILINE))
    with pytest.raises(ValueError, match="no image_width"):
        StereoCalibration.load(nosize)
    with pytest.raises(ValueError, match=".yaml or .yml"):
        calib.save(tmp_path / "stereo.txt")
    with pytest.raises(ValueError, match="baseline"):
        StereoCalibration.from_rig(K1, np.zeros(5), K2, np.zeros(5), np.eye(3), np.zeros(3), (W, H))
    with pytest.raises(ValueError, match="alpha"):
        StereoCalibration.from_rig(K1, np.zeros(5), K2, np.zeros(5), np.eye(3), T_TRUE, (W, H), alpha=1.5)
    vertical = StereoCalibration.from_rig(K1, np.zeros(5), K2, np.zeros(5), np.eye(3), [0.0, -0.1, 0.0], (W, H))
    vertical.save(tmp_path / "vertical.yaml")
    with pytest.raises(ValueError, match="stacked vertically"):
        StereoCalibration.load(tmp_path / "vertical.yaml")
    with pytest.raises(ValueError, match="calibration is for 160x120"):
        Rectifier(calib)(np.zeros((120, 161, 3), np.uint8), np.zeros((120, 161, 3), np.uint8))
    with pytest.raises(FileNotFoundError):
        StereoCalibration.load(tmp_path / "missing.yaml")


def test_rectify_and_predict_with_calib(tmp_path, capsys):
    """``predict --calib stereo.yaml`` on a raw pair = ``rectify`` then predict on the rectified pair; depth is
    ``P1[0,0] * |T| / d``; the rectified rig written by ``rectify`` gives the same depth."""
    calib = _small_rig()
    yaml_path = tmp_path / "stereo.yaml"
    calib.save(yaml_path)
    tex = _texture(1)
    D1, D2 = DIST["distorted"]
    s = np.diag([1 / 3, 1 / 3, 1.0])
    raw_l = render_plane(_rays(s @ K1, D1, 160, 120), np.eye(3), np.zeros(3), tex)
    raw_r = render_plane(_rays(s @ K2, D2, 160, 120), R_TRUE, T_TRUE, tex)
    write_image(tmp_path / "raw" / "left.png", raw_l)
    write_image(tmp_path / "raw" / "right.png", raw_r)
    assert main(["rectify", str(tmp_path / "raw" / "left.png"), str(tmp_path / "raw" / "right.png"),
                 "--calib", str(yaml_path), "-o", str(tmp_path / "rect")]) == 0
    rect_l, rect_r = Rectifier(calib)(raw_l, raw_r)
    np.testing.assert_array_equal(read_image(tmp_path / "rect" / "left" / "left.png"), rect_l)
    np.testing.assert_array_equal(read_image(tmp_path / "rect" / "right" / "left.png"), rect_r)
    mb = read_calib(tmp_path / "rect" / "calib.txt")
    assert mb.focal_px == pytest.approx(calib.focal_px, rel=1e-6) and mb.baseline == pytest.approx(calib.baseline)
    assert (mb.width, mb.height) == (160, 120) and mb.doffs == pytest.approx(calib.doffs, abs=1e-5)

    common = ["--max-disp", "48", "--device", "cpu", "--backend", "torch", "--scale", "1"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["predict", str(tmp_path / "raw" / "left.png"), str(tmp_path / "raw" / "right.png"),
                     "--calib", str(yaml_path), "-o", str(tmp_path / "p_raw"), *common]) == 0
        assert main(["predict", str(tmp_path / "rect" / "left" / "left.png"),
                     str(tmp_path / "rect" / "right" / "left.png"), "--calib", str(tmp_path / "rect" / "calib.txt"),
                     "-o", str(tmp_path / "p_rect"), *common]) == 0
    capsys.readouterr()
    d_raw = read_pfm(tmp_path / "p_raw" / "left_disp.pfm")
    d_rect = read_pfm(tmp_path / "p_rect" / "left_disp.pfm")
    np.testing.assert_array_equal(d_raw, d_rect)
    z = read_pfm(tmp_path / "p_raw" / "left_depth.pfm")
    ok = np.isfinite(z)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(z[ok], calib.focal_px * calib.baseline / d_raw[ok], rtol=1e-5)
    np.testing.assert_allclose(read_pfm(tmp_path / "p_rect" / "left_depth.pfm")[ok], z[ok], rtol=1e-5)


def test_rectify_and_predict_refuse_bad_calibration(tmp_path, capsys):
    calib = _small_rig()
    calib.save(tmp_path / "stereo.yaml")
    write_image(tmp_path / "l.png", np.zeros((100, 160, 3), np.uint8))
    write_image(tmp_path / "r.png", np.zeros((100, 160, 3), np.uint8))
    (tmp_path / "calib.txt").write_text("cam0=[100 0 80; 0 100 50; 0 0 1]\nbaseline=100\n")
    (tmp_path / "nomatrix.yaml").write_text("%YAML:1.0\n---\nK1: 3\n")
    fs = cv2.FileStorage(str(tmp_path / "bad.yaml"), cv2.FILE_STORAGE_WRITE)
    for key in ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q"):
        fs.write(key, np.eye(2) if key == "K1" else getattr(calib, key))
    fs.release()

    def refused(*argv):
        rc = main(list(argv))
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1 and err.startswith("error: "), err
        return err

    l, r = str(tmp_path / "l.png"), str(tmp_path / "r.png")
    assert "calibration is for 160x120" in refused("rectify", l, r, "--calib", str(tmp_path / "stereo.yaml"),
                                                    "-o", str(tmp_path / "o"))
    assert "nothing to rectify" in refused("rectify", l, r, "--calib", str(tmp_path / "calib.txt"), "-o", str(tmp_path / "o"))
    assert "not found" in refused("rectify", l, r, "--calib", str(tmp_path / "none.yaml"), "-o", str(tmp_path / "o"))
    assert "no K1 matrix" in refused("rectify", l, r, "--calib", str(tmp_path / "nomatrix.yaml"), "-o", str(tmp_path / "o"))
    assert "K1 must be a 3x3 matrix" in refused("rectify", l, r, "--calib", str(tmp_path / "bad.yaml"), "-o", str(tmp_path / "o"))
    assert "calibration is for 160x120" in refused("predict", l, r, "--calib", str(tmp_path / "stereo.yaml"),
                                                    "-o", str(tmp_path / "o"), "--device", "cpu")
    assert not (tmp_path / "o").exists()


def test_library_errors(tmp_path, capsys):
    calib = _small_rig()
    img = np.zeros((120, 160), np.uint8)
    with pytest.raises(ValueError, match="expected uint8 or uint16"):
        find_corners(np.zeros((120, 160), np.float32), BOARD)
    with pytest.raises(ValueError, match="distortion coefficients"):
        StereoCalibration.from_rig(K1, np.zeros(3), K2, np.zeros(5), np.eye(3), T_TRUE, (W, H))
    with pytest.raises(ValueError, match="2 left views but 1 right"):
        calibrate_stereo([img, img], [img], BOARD, SQUARE)
    with pytest.raises(ValueError, match="square size must be positive"):
        calibrate_stereo([img], [img], BOARD, 0.0)
    with pytest.raises(ValueError, match="no calibration views"):
        calibrate_stereo([], [], BOARD, SQUARE)
    with pytest.raises(ValueError, match="view b is 80x60 but the first view is 160x120"):
        calibrate_stereo([img, img[:60, :80]], [img, img[:60, :80]], BOARD, SQUARE, names=["a", "b"])
    (tmp_path / "junk.yaml").write_text("%YAML:1.0\nK1: !!opencv-matrix\n  rows: [")
    with pytest.raises(ValueError, match="not an OpenCV FileStorage"):
        StereoCalibration.load(tmp_path / "junk.yaml")
    for name, change, message in (("zero.yaml", {"image_width": 0}, "is not positive"),
                                  ("flat.yaml", {"P1": np.zeros((3, 4))}, "must be positive")):
        fs = cv2.FileStorage(str(tmp_path / name), cv2.FILE_STORAGE_WRITE)
        for key in ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q"):
            fs.write(key, change.get(key, getattr(calib, key)))
        fs.write("image_width", change.get("image_width", 160))
        fs.write("image_height", 120)
        fs.release()
        with pytest.raises(ValueError, match=message):
            StereoCalibration.load(tmp_path / name)
    # The CLI's own checks on where the outputs go.
    (tmp_path / "dir.yaml").mkdir()
    (tmp_path / "afile").write_text("x")
    write_image(tmp_path / "l.png", np.zeros((120, 160, 3), np.uint8))
    write_image(tmp_path / "r.png", np.zeros((120, 160, 3), np.uint8))
    calib.save(tmp_path / "stereo.yaml")
    for argv, message in (
            (["calibrate", "--sbs", "x.png", "--board", "9x6", "--square", "0.02", "-o", str(tmp_path / "o.txt")],
             ".yaml or .yml"),
            (["calibrate", "--sbs", "x.png", "--board", "9x6", "--square", "0.02", "-o", str(tmp_path / "dir.yaml")],
             "is a folder"),
            (["rectify", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "--calib", str(tmp_path / "stereo.yaml"),
              "-o", str(tmp_path / "afile")], "not a folder")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
