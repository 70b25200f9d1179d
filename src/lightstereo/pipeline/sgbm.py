"""OpenCV's semi-global block matching, as the classical baseline next to the network.

Parameters follow the settings commonly recommended in OpenCV's own stereo sample for colour images:
``P1 = 8 * 3 * blockSize**2`` and ``P2 = 32 * 3 * blockSize**2`` (the smoothness penalties scale with
the number of pixels and channels in a block), a uniqueness ratio of 10 %, a left-right consistency check
(``disp12MaxDiff = 1``) and speckle filtering. Pixels SGBM rejects are returned as NaN so that they are
counted as holes (errors) by :mod:`lightstereo.metrics`, never silently as zero disparity.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

# OpenCV's matcher leaves the GIL and most of a second core free: matchings run on threads. A pool per
# name and process (a forked child has none of its parent's threads: its copy of a pool would wait forever).
_POOLS: dict[tuple[int, str], ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()  # pipelines on several threads (video) ask at once


@dataclass(frozen=True)
class SGBMConfig:
    """StereoSGBM settings.

    Attributes:
        max_disp: largest disparity searched, pixels; rounded up to a multiple of 16 for OpenCV.
        block_size: matched block side, pixels (odd).
        uniqueness_ratio: percent by which the best cost must beat the second best.
        speckle_window_size: largest connected blob (pixels) treated as a speckle and removed.
        speckle_range: disparity variation (pixels) allowed inside one connected component.
        disp12_max_diff: left-right consistency tolerance, pixels.
        pre_filter_cap: clipping of the pre-filtered image derivatives.
        channels: the image channels the smoothness penalties are scaled for (3 for colour, 1 for grey).
        mode: OpenCV's optimisation: ``"3way"`` (three passes, fast), ``"sgbm"`` (five directions) or
            ``"hh"`` (eight directions, full-size buffers).
        pad_left: pad both views on the left by ``num_disparities`` columns (edge pixels repeated) and
            crop the result back. OpenCV leaves the leftmost ``num_disparities`` columns without a value,
            a band that grows with ``max_disp``; padding gives those pixels a search range. Off by
            default, so the numbers are those of plain OpenCV SGBM that users know.
    """

    max_disp: int = 192
    block_size: int = 5
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 2
    disp12_max_diff: int = 1
    pre_filter_cap: int = 63
    channels: int = 3
    mode: str = "3way"
    pad_left: bool = False

    @property
    def num_disparities(self) -> int:
        return max(16, -(-int(self.max_disp) // 16) * 16)


class SGBM:
    """Callable ``(left, right) -> disparity`` with OpenCV's StereoSGBM (3-way mode by default).

    Args:
        config: the matcher's settings (:class:`SGBMConfig`); keyword arguments override its fields.
    """

    def __init__(self, config: SGBMConfig | None = None, **overrides) -> None:
        import cv2

        cfg = config or SGBMConfig()
        if overrides:
            cfg = SGBMConfig(**{**cfg.__dict__, **overrides})
        if cfg.block_size < 1 or cfg.block_size % 2 == 0:
            raise ValueError(f"SGBM block size must be odd and positive, got {cfg.block_size}")
        if cfg.max_disp < 1:
            raise ValueError(f"SGBM max_disp must be positive, got {cfg.max_disp}")
        modes = {"3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY, "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
                 "hh": cv2.STEREO_SGBM_MODE_HH}
        if cfg.mode not in modes:
            raise ValueError(f"SGBM mode must be one of {', '.join(modes)}, got {cfg.mode!r}")
        if cfg.channels < 1:
            raise ValueError(f"SGBM channels must be positive, got {cfg.channels}")
        self.config = cfg
        bs2 = cfg.block_size * cfg.block_size
        self._matcher = cv2.StereoSGBM_create(
            minDisparity=0,
            numDisparities=cfg.num_disparities,
            blockSize=cfg.block_size,
            P1=8 * cfg.channels * bs2,
            P2=32 * cfg.channels * bs2,
            disp12MaxDiff=cfg.disp12_max_diff,
            preFilterCap=cfg.pre_filter_cap,
            uniquenessRatio=cfg.uniqueness_ratio,
            speckleWindowSize=cfg.speckle_window_size,
            speckleRange=cfg.speckle_range,
            mode=modes[cfg.mode],
        )

    def __call__(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Match one rectified pair.

        Args:
            left: H x W x 3 uint8 RGB (or H x W grey) left view.
            right: the right view, same shape.

        Returns:
            float32 H x W left-view disparity in pixels; NaN where SGBM gives no value.

        Raises:
            ValueError: the two views differ in shape, or are not uint8 images.
        """
        left = np.asarray(left)
        right = np.asarray(right)
        if left.shape != right.shape or left.ndim not in (2, 3):
            raise ValueError(f"left {left.shape} and right {right.shape} must be images of the same size")
        if left.dtype != np.uint8 or right.dtype != np.uint8:
            raise ValueError(f"SGBM expects uint8 images, got {left.dtype} and {right.dtype}")
        import cv2

        pad = self.config.num_disparities if self.config.pad_left else 0
        if pad:
            left = cv2.copyMakeBorder(left, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
            right = cv2.copyMakeBorder(right, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        # OpenCV returns fixed point with 4 fractional bits; rejected pixels get (minDisparity - 1) * 16.
        raw = self._matcher.compute(np.ascontiguousarray(left), np.ascontiguousarray(right))[:, pad:]
        disp = raw.astype(np.float32) / 16.0
        disp[raw < 0] = np.nan
        return disp


def sgbm_disparity(left: np.ndarray, right: np.ndarray, max_disp: int = 192, **overrides) -> np.ndarray:
    """One-shot :class:`SGBM`: float32 H x W disparity (pixels), NaN where SGBM has no value."""
    return SGBM(SGBMConfig(max_disp=max_disp), **overrides)(left, right)


def matcher_pool(name: str, workers: int) -> ThreadPoolExecutor:
    """This process's pool of ``workers`` threads called ``name``, made on first use."""
    key = (os.getpid(), name)
    with _POOLS_LOCK:
        if key not in _POOLS:
            for stale in [k for k in _POOLS if k[0] != key[0]]:
                del _POOLS[stale]
            _POOLS[key] = ThreadPoolExecutor(max_workers=workers, thread_name_prefix=f"lightstereo-{name}")
        return _POOLS[key]
