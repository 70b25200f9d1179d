"""How well a rectified pair's rows line up: the vertical offset between the views, from tracked corners.

A stereo network matches along rows. Off by a pixel, the shipped weights lose much of their accuracy
(see the model card: D1 6.4 -> 20.2 % on KITTI-geometry renders), and ``auto`` upsampling doubles
what the network sees. Rigs calibrated by hand, or cheap cameras whose calibration has drifted, are
often off by that much, mostly as a constant offset. :func:`row_offset` measures it without any
network: corners of the left view tracked into the right one (pyramidal Lucas-Kanade, checked back
to where they started), the median of their vertical displacement. :func:`shift_rows` moves the
right view by a sub-pixel amount, the correction ``lightstereo predict --rows fix`` applies.

    off = row_offset(left, right)          # None when too few corners track
    if off is not None and abs(off.dy) > 0.5:
        right = shift_rows(right, -off.dy)
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MIN_TRACKS = 30          # fewer tracked corners than this: no estimate
MAX_DY = 8.0             # a track further off vertically is a wrong one, not a rectification error
MAX_SPREAD = 0.75        # px: tracks that disagree more than this (median absolute deviation) are no estimate
WARN_DY = 0.5            # px: `predict --rows check` warns from here on
FIX_DY = 0.25            # px: `predict --rows fix` leaves smaller offsets alone


@dataclass(frozen=True)
class RowOffset:
    dy: float        # right-view row minus left-view row of the same point, px (median over tracks)
    tracks: int      # corners that tracked both ways
    spread: float    # median absolute deviation of the tracks' offsets, px


def _grey8(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.dtype != np.uint8:
        img = np.clip(np.rint(img.astype(np.float32) * (255.0 if img.max() <= 1.0 else 1.0)), 0, 255).astype(np.uint8)
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(img)


def row_offset(left: np.ndarray, right: np.ndarray, max_corners: int = 800) -> RowOffset | None:
    """The vertical offset of ``right`` against ``left`` (arrays, RGB or grey, uint8 or float in [0, 1]).

    Returns None when fewer than ``MIN_TRACKS`` corners track there and back, or when they disagree
    by more than ``MAX_SPREAD`` px (a pair that is not rectified at all, or too plain to tell).
    """
    gl, gr = _grey8(left), _grey8(right)
    if gl.shape != gr.shape:
        raise ValueError(f"left and right differ in size: {gl.shape[1]}x{gl.shape[0]} and {gr.shape[1]}x{gr.shape[0]}")
    pts = cv2.goodFeaturesToTrack(gl, max_corners, 0.01, 7, blockSize=7)
    if pts is None or len(pts) < MIN_TRACKS:
        return None
    lk = dict(winSize=(21, 21), maxLevel=5, criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
    fwd, st1, _ = cv2.calcOpticalFlowPyrLK(gl, gr, pts, None, **lk)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(gr, gl, fwd, None, **lk)
    moved = (fwd - pts)[:, 0]
    ok = ((st1[:, 0] == 1) & (st2[:, 0] == 1) & (np.linalg.norm((back - pts)[:, 0], axis=1) < 0.5)
          & (np.abs(moved[:, 1]) < MAX_DY) & (moved[:, 0] <= 1.0))  # a match lies left of its point, or on it
    dy = moved[ok, 1]
    if dy.size < MIN_TRACKS:
        return None
    med = float(np.median(dy))
    spread = float(np.median(np.abs(dy - med)))
    if spread > MAX_SPREAD:
        return None
    return RowOffset(med, int(dy.size), spread)


def shift_rows(img: np.ndarray, dy: float, nearest: bool = False) -> np.ndarray:
    """``img`` moved down by ``dy`` pixels (negative: up), bilinear (``nearest``: nearest row, for
    maps such as disparity), edges repeated; same dtype."""
    h, w = img.shape[:2]
    m = np.array([[1, 0, 0], [0, 1, dy]], np.float32)
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.warpAffine(np.ascontiguousarray(img), m, (w, h), flags=flags, borderMode=cv2.BORDER_REPLICATE)
