"""Camera effects applied to rendered synthetic views: exposure differences and glare, grey levels,
JPEG compression. They change the images only, never the ground truth."""
from __future__ import annotations

import cv2
import numpy as np


def _grey(img: np.ndarray) -> np.ndarray:
    luma = img @ np.array([0.299, 0.587, 0.114], np.float32)
    return np.repeat(luma[..., None], 3, axis=2).astype(np.float32)


def _exposure_and_glare(rng: np.random.Generator, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Auto-exposure that differs between the views (bright ones saturate at 255), and sun glare.

    The glare is a source at infinity, so it sits at the same place in both views, with a strength that
    differs between the lenses. Ground truth is unchanged: these are photometric only.
    """
    h, w = left.shape[:2]
    gain = rng.uniform(0.7, 1.6)
    left = left * np.float32(gain)
    right = right * np.float32(gain * rng.uniform(0.85, 1.18))
    if rng.random() < 0.4:
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        gx, gy = rng.uniform(0, w), rng.uniform(-0.2 * h, 0.4 * h)
        radius = rng.uniform(0.05, 0.4) * w
        glow = np.exp(-((xx - gx) ** 2 + (yy - gy) ** 2) / (2 * radius * radius))[..., None]
        strength = rng.uniform(60, 220)
        left = left + np.float32(strength) * glow
        right = right + np.float32(strength * rng.uniform(0.7, 1.3)) * glow
    return np.clip(left, 0, 255), np.clip(right, 0, 255)


def _jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """``image`` (uint8 RGB) through OpenCV's JPEG encoder and decoder at ``quality``."""
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(image[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("OpenCV could not encode a JPEG")
    return np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1])
