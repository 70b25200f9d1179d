"""Calibration and rectification of your own stereo camera (OpenCV underneath).

The network wants a rectified pair: both views undistorted and rotated so that a scene point lies on the
same row in both. Raw frames from a stereo camera get there in four steps:

1. checkerboard corners in each view, refined to sub-pixel accuracy (:func:`find_corners`);
2. each camera's intrinsics ``K`` and distortion ``D`` (``cv2.calibrateCamera``);
3. the right camera's pose in the left camera's frame, ``x_right = R @ x_left + T``
   (``cv2.stereoCalibrate`` with the intrinsics of step 2 held fixed);
4. the rectifying rotations ``R1, R2`` and projections ``P1, P2`` and the reprojection matrix ``Q``
   (``cv2.stereoRectify`` with zero disparity at infinity, so both rectified views share ``cx``).

:func:`calibrate_stereo` runs all four; :class:`StereoCalibration` holds the result, reads and writes it
as an OpenCV FileStorage YAML file (keys ``K1 D1 K2 D2 R T R1 R2 P1 P2 Q``, ``image_width``,
``image_height``), and :class:`Rectifier` turns raw pairs into rectified ones. Lengths (``T``, the
baseline, depths) come out in the unit of the checkerboard's square size: metres when the square is
given in metres.

The rectified left camera is the frame of every output computed from a rectified pair: disparity,
depth (``focal_px * baseline / (d + doffs)`` with ``focal_px = P1[0, 0]``, ``baseline = |T|``) and
point clouds (principal point ``P1[0, 2], P1[1, 2]``).
"""
from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["StereoCalibration", "Rectifier", "StereoCalibrationResult", "calibrate_stereo", "find_corners",
           "board_points", "parse_board", "is_stereo_yaml", "MATRIX_KEYS"]

MATRIX_KEYS = ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q")
_SHAPES = {"K1": (3, 3), "K2": (3, 3), "R": (3, 3), "T": (3, 1), "R1": (3, 3), "R2": (3, 3), "P1": (3, 4),
           "P2": (3, 4), "Q": (4, 4)}
MIN_VIEWS = 3


def parse_board(text: str) -> tuple[int, int]:
    """``"9x6"`` -> ``(9, 6)``: the checkerboard's inner corners per row and per column (OpenCV's convention).

    Raises:
        ValueError: not ``COLSxROWS`` with both at least 2.
    """
    m = re.fullmatch(r"\s*(\d+)\s*[xX*]\s*(\d+)\s*", str(text))
    if not m:
        raise ValueError(f"board must be COLSxROWS inner corners, e.g. 9x6, got {text!r}")
    cols, rows = int(m.group(1)), int(m.group(2))
    if cols < 2 or rows < 2:
        raise ValueError(f"board needs at least 2x2 inner corners, got {cols}x{rows}")
    return cols, rows


def board_points(board: tuple[int, int], square: float) -> np.ndarray:
    """The inner corners on the board's plane, float32 ``[cols * rows, 3]`` with ``z = 0``.

    Corner ``(i, j)`` (column ``i``, row ``j``) sits at ``(i * square, j * square, 0)``, row by row,
    the order ``cv2.findChessboardCorners`` returns them in.
    """
    cols, rows = board
    j, i = np.mgrid[0:rows, 0:cols]
    pts = np.stack([i.ravel(), j.ravel(), np.zeros(cols * rows)], axis=1) * float(square)
    return pts.astype(np.float32)


def _gray_u8(image: np.ndarray) -> np.ndarray:
    import cv2

    a = np.asarray(image)
    if a.dtype == np.uint16:
        a = (a >> 8).astype(np.uint8)
    elif a.dtype != np.uint8:
        raise ValueError(f"checkerboard image: expected uint8 or uint16 pixels, got {a.dtype}")
    if a.ndim == 3:
        a = cv2.cvtColor(a[..., :3], cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(a)


def find_corners(image: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    """The board's inner corners in one image, refined to sub-pixel accuracy.

    Args:
        image: ``[H, W]`` grey or ``[H, W, 3|4]`` RGB(A), uint8 or uint16.
        board: ``(cols, rows)`` inner corners.

    Returns:
        float32 ``[cols * rows, 2]`` pixel coordinates (x, y), row by row; None when the board is not found.
    """
    import cv2

    gray = _gray_u8(image)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, tuple(board), flags=flags)
    if not found:
        return None
    corners = corners.reshape(-1, 2).astype(np.float32)
    cols, rows = board
    grid = corners.reshape(rows, cols, 2)
    spacing = min(np.linalg.norm(np.diff(grid, axis=1), axis=2).min(),
                  np.linalg.norm(np.diff(grid, axis=0), axis=2).min())
    # The search window must hold one corner only: its half-size stays below half the corner spacing.
    half = int(max(2, min(11, np.floor(0.4 * spacing))))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    refined = cv2.cornerSubPix(gray, corners.reshape(-1, 1, 2), (half, half), (-1, -1), criteria)
    return refined.reshape(-1, 2).astype(np.float32)


def _as_matrix(value, key: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if key.startswith("D"):
        a = a.reshape(1, -1)
        if a.shape[1] not in (4, 5, 8, 12, 14):
            raise ValueError(f"{key} must hold 4, 5, 8, 12 or 14 distortion coefficients, got {a.shape[1]}")
        return a
    want = _SHAPES[key]
    if a.size != want[0] * want[1]:
        raise ValueError(f"{key} must be a {want[0]}x{want[1]} matrix, got shape {a.shape}")
    return a.reshape(want)


def is_stereo_yaml(path: str | os.PathLike) -> bool:
    """True when ``path`` looks like an OpenCV FileStorage YAML file (``%YAML`` header or a ``K1:`` key)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return head.lstrip().startswith(b"%YAML") or re.search(rb"^K1\s*:", head, flags=re.MULTILINE) is not None


@dataclass(frozen=True)
class StereoCalibration:
    """A calibrated, rectified stereo rig, in OpenCV's conventions.

    Attributes:
        K1, K2: ``[3, 3]`` camera matrices of the raw left and right views (pixels).
        D1, D2: ``[1, N]`` distortion coefficients (``k1 k2 p1 p2 k3 ...``).
        R, T: ``[3, 3]`` and ``[3, 1]``: the right camera's pose, ``x_right = R @ x_left + T``; ``T`` in
            the unit of the board's square size.
        R1, R2: ``[3, 3]`` rotations from each raw camera to its rectified camera.
        P1, P2: ``[3, 4]`` projections of the rectified cameras (in the rectified left camera's frame).
        Q: ``[4, 4]`` disparity-to-depth reprojection matrix.
        width, height: size of the raw images (and of the rectified ones), pixels.
        rms: RMS reprojection error of the stereo calibration in pixels, when known.
    """

    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    width: int
    height: int
    rms: float | None = None

    @property
    def focal_px(self) -> float:
        """Focal length of the rectified views, pixels (``P1[0, 0]``)."""
        return float(self.P1[0, 0])

    @property
    def baseline(self) -> float:
        """Distance between the two camera centres, ``|T|``, in the unit of the square size."""
        return float(np.linalg.norm(self.T))

    @property
    def cx(self) -> float:
        """Principal point x of the rectified left view, pixels."""
        return float(self.P1[0, 2])

    @property
    def cy(self) -> float:
        """Principal point y of the rectified left view, pixels."""
        return float(self.P1[1, 2])

    @property
    def doffs(self) -> float:
        """``cx_right - cx_left`` of the rectified views, pixels (0 with zero disparity at infinity)."""
        return float(self.P2[0, 2] - self.P1[0, 2])

    @property
    def vertical(self) -> bool:
        """True when stereoRectify stacked the views vertically (a rig whose baseline is mostly along y)."""
        return abs(float(self.P2[1, 3])) > abs(float(self.P2[0, 3]))

    @classmethod
    def from_rig(cls, K1, D1, K2, D2, R, T, image_size: tuple[int, int], alpha: float = 0.0,
                 rms: float | None = None) -> StereoCalibration:
        """Rectify a rig given by its intrinsics and extrinsics (``cv2.stereoRectify``).

        Args:
            K1, D1, K2, D2: camera matrices and distortion coefficients of the raw views.
            R, T: ``x_right = R @ x_left + T`` (any length unit).
            image_size: ``(width, height)`` of the raw images, pixels.
            alpha: 0 keeps only pixels valid in both views (zoomed in, no black borders); 1 keeps every
                source pixel (black borders); in between, a compromise.
            rms: the calibration's RMS reprojection error (pixels), stored with the result.

        Raises:
            ValueError: a matrix of the wrong shape, ``alpha`` outside [0, 1], or a zero baseline.
        """
        import cv2

        if not 0.0 <= float(alpha) <= 1.0:
            raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
        m = {k: _as_matrix(v, k) for k, v in zip(("K1", "D1", "K2", "D2", "R", "T"), (K1, D1, K2, D2, R, T))}
        if not np.linalg.norm(m["T"]) > 0:
            raise ValueError("the baseline |T| is zero: the two views are taken from one point")
        w, h = int(image_size[0]), int(image_size[1])
        R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(m["K1"], m["D1"], m["K2"], m["D2"], (w, h), m["R"], m["T"],
                                                    flags=cv2.CALIB_ZERO_DISPARITY, alpha=float(alpha))
        return cls(R1=R1, R2=R2, P1=P1, P2=P2, Q=Q, width=w, height=h, rms=rms, **m)

    # -- files -------------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write an OpenCV FileStorage YAML file (``cv2.FileStorage(path, READ)`` reads it back), atomically."""
        import cv2

        from .utils import atomic_path

        path = Path(path)
        if path.suffix.lower() not in (".yaml", ".yml"):
            raise ValueError(f"calibration file {path} must end in .yaml or .yml")
        with atomic_path(path) as tmp:
            fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
            try:
                fs.write("image_width", int(self.width))
                fs.write("image_height", int(self.height))
                for key in MATRIX_KEYS:
                    fs.write(key, np.asarray(getattr(self, key), dtype=np.float64))
                if self.rms is not None:
                    fs.write("rms", float(self.rms))
            finally:
                fs.release()

    @classmethod
    def load(cls, path: str | os.PathLike) -> StereoCalibration:
        """Read a file written by :meth:`save` (or any FileStorage YAML file with the same keys).

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a FileStorage file, a key missing, or a matrix of the wrong shape.
        """
        import cv2

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"calibration file not found: {path}")
        try:
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError):  # a parse error surfaces as SystemError from the constructor
            raise ValueError(f"{path}: not an OpenCV FileStorage YAML file (it does not parse)") from None
        try:
            if not fs.isOpened():
                raise ValueError(f"{path}: not an OpenCV FileStorage YAML file")
            values = {}
            for key in MATRIX_KEYS:
                node = fs.getNode(key)
                try:
                    mat = node.mat() if node.isMap() else None  # an opencv-matrix node is a map
                except cv2.error:
                    mat = None
                if mat is None:
                    raise ValueError(f"{path}: no {key} matrix (a stereo calibration needs "
                                     f"{' '.join(MATRIX_KEYS)}; make one with `lightstereo calibrate`)")
                values[key] = _as_matrix(mat, key)
            size = []
            for key in ("image_width", "image_height"):
                node = fs.getNode(key)
                if node.empty() or not node.isInt() and not node.isReal():
                    raise ValueError(f"{path}: no {key} (the size of the calibrated images)")
                size.append(int(node.real()))
            rms_node = fs.getNode("rms")
            rms = None if rms_node.empty() else float(rms_node.real())
        finally:
            fs.release()
        if min(size) < 1:
            raise ValueError(f"{path}: image size {size[0]}x{size[1]} is not positive")
        calib = cls(width=size[0], height=size[1], rms=rms, **values)
        if not calib.focal_px > 0 or not calib.baseline > 0:
            raise ValueError(f"{path}: focal length P1[0,0] = {calib.focal_px:g} and baseline |T| = "
                             f"{calib.baseline:g} must be positive")
        if calib.vertical:
            raise ValueError(f"{path}: the rectified views are stacked vertically (the baseline runs along y); "
                             f"the network matches along rows: turn the camera so the views sit side by side")
        return calib

    def rectifier(self) -> Rectifier:
        """A :class:`Rectifier` for this rig's raw images."""
        return Rectifier(self)


class Rectifier:
    """Undistort and rectify raw pairs (``cv2.initUndistortRectifyMap`` + ``cv2.remap``, bilinear).

    Args:
        calibration: the rig.

    Call as ``rectifier(left, right) -> (left_rectified, right_rectified)``: arrays of the calibrated
    size, any channel count and dtype OpenCV remaps (uint8, uint16, float32); the outputs keep them.
    Pixels that fall outside a raw view come out black.
    """

    def __init__(self, calibration: StereoCalibration) -> None:
        import cv2

        c = calibration
        self.calibration = c
        size = (c.width, c.height)
        # Fixed-point maps (1/32 px): remap is several times faster than with float maps.
        self._maps = [cv2.initUndistortRectifyMap(k, d, r, p, size, cv2.CV_16SC2)
                      for k, d, r, p in ((c.K1, c.D1, c.R1, c.P1), (c.K2, c.D2, c.R2, c.P2))]

    def _remap(self, image: np.ndarray, side: int, name: str) -> np.ndarray:
        import cv2

        a = np.asarray(image)
        c = self.calibration
        if a.shape[:2] != (c.height, c.width):
            raise ValueError(f"{name} image is {a.shape[1]}x{a.shape[0]} but the calibration is for "
                             f"{c.width}x{c.height} images (width x height)")
        map1, map2 = self._maps[side]
        return cv2.remap(a, map1, map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def __call__(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rectify one raw pair.

        Raises:
            ValueError: an image is not of the calibrated size.
        """
        return self._remap(left, 0, "left"), self._remap(right, 1, "right")


@dataclass
class StereoCalibrationResult:
    """What :func:`calibrate_stereo` found.

    Attributes:
        calibration: the rectified rig.
        rms_left, rms_right: RMS reprojection errors of each camera's own calibration, pixels.
        rms_stereo: RMS reprojection error of the stereo calibration (both views), pixels.
        used: names of the views used for the pair's geometry (both sides found the board).
        skipped: names of the views left out of it, with the side(s) that missed the board (a view one
            side found still serves that camera's intrinsics).
        views_left, views_right: how many views each camera's intrinsics came from.
    """

    calibration: StereoCalibration
    rms_left: float
    rms_right: float
    rms_stereo: float
    used: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    views_left: int = 0
    views_right: int = 0


def calibrate_stereo(lefts: Sequence[np.ndarray], rights: Sequence[np.ndarray], board: tuple[int, int],
                     square: float, names: Sequence[str] | None = None, alpha: float = 0.0) -> StereoCalibrationResult:
    """Calibrate a stereo rig from checkerboard views.

    Args:
        lefts, rights: the raw views, pair by pair (same size throughout; grey or RGB, uint8/uint16).
        board: ``(cols, rows)`` inner corners.
        square: side of one square, in the unit lengths should come out in (metres, say).
        names: one name per pair, for the messages (default: the index).
        alpha: passed to :meth:`StereoCalibration.from_rig`.

    Raises:
        ValueError: sizes differ, a non-positive square, no board found anywhere, or fewer than 3
            views where both sides found the board.
    """
    import cv2

    if len(lefts) != len(rights):
        raise ValueError(f"{len(lefts)} left views but {len(rights)} right views")
    if not square > 0:
        raise ValueError(f"square size must be positive, got {square}")
    names = [str(i) for i in range(len(lefts))] if names is None else [str(n) for n in names]
    size = None
    for name, left, right in zip(names, lefts, rights):
        hl, wl = np.asarray(left).shape[:2]
        hr, wr = np.asarray(right).shape[:2]
        if (hl, wl) != (hr, wr):
            raise ValueError(f"view {name}: left is {wl}x{hl} but right is {wr}x{hr} (width x height)")
        if size is None:
            size = (wl, hl)
        elif size != (wl, hl):
            raise ValueError(f"view {name} is {wl}x{hl} but the first view is {size[0]}x{size[1]}: "
                             f"calibrate with images of one size")
    if size is None:
        raise ValueError("no calibration views given")
    obj = board_points(board, square).reshape(-1, 1, 3)
    used, skipped, pts_l, pts_r, only_l, only_r = [], [], [], [], [], []
    for name, left, right in zip(names, lefts, rights):
        cl, cr = find_corners(left, board), find_corners(right, board)
        # A view one camera saw still constrains that camera's own intrinsics (near the image borders,
        # where the other camera cannot follow), though not the pair's geometry.
        if cl is not None:
            only_l.append(cl.reshape(-1, 1, 2))
        if cr is not None:
            only_r.append(cr.reshape(-1, 1, 2))
        if cl is None or cr is None:
            side = "both views" if cl is None and cr is None else ("left view" if cl is None else "right view")
            skipped.append((name, side))
            continue
        # A board that looks alike turned by 180 degrees can be found in opposite corner orders in the two
        # views; the views of one rig see it the same way round, so align the right's order with the left's.
        if np.dot(cl[-1] - cl[0], cr[-1] - cr[0]) < 0:
            cr = cr[::-1].copy()
        used.append(name)
        pts_l.append(cl.reshape(-1, 1, 2))
        pts_r.append(cr.reshape(-1, 1, 2))
    cols, rows = board
    if not only_l and not only_r:
        raise ValueError(f"no {cols}x{rows} checkerboard found in any of the {len(names)} views (--board counts "
                         f"inner corners: a board of 10x7 squares has 9x6)")
    if len(used) < MIN_VIEWS:
        raise ValueError(f"only {len(used)} view(s) with the board in both images"
                         + (f" ({', '.join(used)})" if used else "") + f"; at least {MIN_VIEWS} are needed")
    rms_l, K1, D1, _, _ = cv2.calibrateCamera([obj] * len(only_l), only_l, size, None, None)
    rms_r, K2, D2, _, _ = cv2.calibrateCamera([obj] * len(only_r), only_r, size, None, None)
    objs = [obj] * len(used)
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 200, 1e-9)
    rms, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(objs, pts_l, pts_r, K1, D1, K2, D2, size,
                                                          criteria=criteria, flags=cv2.CALIB_FIX_INTRINSIC)
    calibration = StereoCalibration.from_rig(K1, D1, K2, D2, R, T, size, alpha=alpha, rms=float(rms))
    return StereoCalibrationResult(calibration, float(rms_l), float(rms_r), float(rms), used, skipped,
                                   len(only_l), len(only_r))
