"""The user-facing predictor: a rectified pair in (paths or arrays, any size), disparity, confidence,
depth and point clouds out.

    >>> predictor = StereoPredictor("lightstereo_s", weights="synthetic")
    >>> result = predictor("left.png", "right.png")
    >>> result.disparity.shape == result.left.shape[:2]
    True
    >>> depth = result.depth(focal_px=721.5, baseline=0.54)  # metres, inf where unknown

Conventions:
    * Images are RGB (file paths are decoded to RGB; arrays must already be RGB, not OpenCV's BGR).
    * Disparity is the left view's, in pixels, at the input resolution: ``x_right = x_left - d``.
    * Depth is ``f * B / (d + doffs)`` in the units of the baseline; a pixel with no depth (marked
      invalid by the left-right check, or with ``d + doffs <= 0``) has depth ``inf``. This matches the
      Middlebury PFM convention (``inf`` = unknown) used for the depth files that ``lightstereo predict``
      writes, and :meth:`lightstereo.data.io.Calibration.depth_from_disparity`.
"""
from __future__ import annotations

import importlib
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from .fuse import FUSERS
from .models.lightstereo import IMAGENET_MEAN, IMAGENET_STD, SIZE_MULTIPLE, LightStereo
from .padding import pad_to_multiple

if TYPE_CHECKING:
    from .rows import RowOffset

__all__ = ["StereoPredictor", "StereoResult", "MIN_SIDE", "to_rgb_float", "estimate_peak_memory",
           "available_memory", "lr_consistency", "parse_scale", "scaled_size", "noise_statistics", "residual_noise",
           "noisy_and_plain", "left_noise_gate", "between_noise_gate", "denoise_views", "parse_denoise"]

MIN_SIDE = 32  # pixels; below one network stride the 1/32 features would be a single padded cell
BACKENDS = ("torch",)
PREDICTOR_MODES = ("latency", "throughput")

# Peak memory of one forward pass, calibrated on lightstereo_s (CPU, float32, batch 1, through
# StereoPredictor at scale 1) by measuring the peak RSS increase of a subprocess at 11 sizes from 256x256
# to 1080x1920, 128x8192 and 512x1024 at max_disp 384: 570-680 B per padded pixel at max_disp 192 (814
# at 375x1242, whose padding and cropping copies add), growing by ~0.7 B/px per disparity step (M, L and
# H measured within 6 % of S at 512x1024 in an earlier calibration). The correlation is computed in tiles
# of D columns (models/cost_volume.py), so no buffer grows with W^2: the estimate is linear in the
# pixel count. The constants carry ~20 % head-room over the worst size seen.
_BYTES_PER_PIXEL = 600.0
_BYTES_PER_PIXEL_PER_DISP = 1.0
_FIXED_OVERHEAD = 64 * 2**20  # interpreter-side buffers, the padded inputs, the outputs
_MEMORY_HEADROOM = 0.85  # use at most this fraction of the available memory

# Inference scale. The network resolves disparity on a 1/4-resolution cost volume, so a small image
# with a small disparity range gets finer matching when upsampled first. "auto" (the default) runs a
# first pass at the input size, then upsamples so that the 99th percentile of that pass's disparity
# lands at AUTO_SCALE_TARGET x max_disp, by at most AUTO_SCALE_MAX, and not at all below
# AUTO_SCALE_MIN. The target and the cap were chosen among four settings by a rule declared before
# their figures (docs/model_card_lineage.md, "Inference scale"), on the tuning sets, not on Cones.
SCALE_RANGE = (0.125, 4.0)
ROW_MODES = ("off", "check", "fix")  # StereoPredictor(rows=...): see lightstereo.rows
REFINE_MODES = ("off", "on", "lr")  # StereoPredictor(refine=...): see lightstereo.refine
FUSE_MODES = ("off", *FUSERS, "auto")  # StereoPredictor(fuse=...): see lightstereo.fuse
FUSED_WEIGHTS = ("lightstereo_s", "synthetic")  # the weights whose errors the fusion's model was fitted to
AUTO_FUSE = "planes"  # what fuse="auto" runs with them: chosen by the fourth fusion rule (docs/model_card_lineage.md)
DENOISE_MODES = ("off", "auto")  # StereoPredictor(denoise=...): see denoise_views
AUTO_SCALE_QUANTILE = 99.0
AUTO_SCALE_TARGET = 2.0 / 3.0
AUTO_SCALE_MAX = 2.0
AUTO_SCALE_MIN = 1.1
# Pairs at least this wide are not upsampled (None: no limit). KITTI-size frames (1242 px) lost when
# upsampled (a 1.6-2x upsampling of 24 held-out KITTI-geometry renders: D1 9.12 %, 7.25 % without);
# chosen over no limit and a 1600 px cap on the upsampled width by a rule declared before their
# figures (model_card_lineage.md, "Not upsampling frames that are already wide").
AUTO_SCALE_NO_UPSAMPLE_WIDTH: int | None = 1024
# The other way: a pair whose first pass puts the 99th percentile above AUTO_SHRINK_ABOVE x max_disp
# is shrunk so that it lands at AUTO_SHRINK_TARGET x max_disp, by at most 1 / AUTO_SHRINK_FLOOR. The
# synthetic weights read the top of their range low (stage 23's file on full-scale driving renders: D1
# 66 % at 160-192 px, 2.3 % at 96-128 px). Chosen among three settings by a rule declared before their figures (model_card_lineage.md,
# "Shrinking pairs"), on the shipped weights: full-scale driving D1 18.5 -> 13.4 %, clutter bad-3
# 46.2 -> 45.4 % (its EPE 11.6 -> 12.9 px). Tuned for those weights, like the upsampling.
AUTO_SHRINK_ABOVE = 0.75
AUTO_SHRINK_TARGET = 2.0 / 3.0
AUTO_SHRINK_FLOOR = 0.5
# Noisy plain pairs are not upsampled: upsampled sensor noise becomes blobs a few pixels wide that the
# network matches as texture where the surface has none of its own (16 noisy exploration rooms: 10
# points of bad-2 better at scale 1). A pair whose noise_statistics() reads a noise within
# AUTO_NOISE_RANGE grey levels and a plain share of at least AUTO_PLAIN_ABOVE keeps scale 1, and so does
# one whose residual_noise() (between the views: JPEG does not hide it, though it lowers it) reads
# AUTO_BETWEEN_RANGE and AUTO_BETWEEN_PLAIN_ABOVE. None: no gate. Chosen by rules declared before their
# figures (model_card_lineage.md, "Not upsampling noisy plain pairs", "A noise gate that JPEG does not
# fool", "A lower gate between the views").
AUTO_NOISE_RANGE: tuple[float, float] | None = (0.6, 8.0)
AUTO_PLAIN_ABOVE = 0.7
AUTO_BETWEEN_RANGE = (0.2, 8.0)
AUTO_BETWEEN_PLAIN_ABOVE = 0.5
NOISE_QUIET_SHARE = 30.0  # noise_statistics(): the percentage of pixels, least gradient energy first, it reads
PLAIN_FACTOR = 3.0        # ... and plain: gradient energy below this many times the noise's own
# denoise="auto": the views of a pair that either noise gate above reads as noisy plain surface are
# smoothed within their edges before the network (denoise_views): spatial sigma DENOISE_SIGMA_S px,
# range sigma DENOISE_RANGE times the gate's noise estimate (84 noisy exploration rooms, 1-4 grey
# levels, 36 of them JPEG'd: bad-2 39.0 -> 33.7 %, refined; model_card_lineage.md, "Denoising noisy
# plain pairs, gated by either estimate").
DENOISE_SIGMA_S = 4.0
DENOISE_RANGE = 4.0
DENOISE_MAX = 64.0  # grey levels: the most a level given as denoise=... may say


# ------------------------------------------------------------------------------------------ images

def _load(image, name: str) -> np.ndarray:
    if isinstance(image, (str, os.PathLike)):
        from .data.io import read_image

        return read_image(image)
    if isinstance(image, torch.Tensor):
        image = image.detach().cpu().numpy()
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name} image: expected a file path or a numpy array, got {type(image).__name__}")
    return image


def to_rgb_float(image: np.ndarray, name: str = "image") -> np.ndarray:
    """Any supported image array -> float32 RGB ``[H, W, 3]`` in [0, 1].

    Args:
        image: ``[H, W]`` grey, ``[H, W, 1]``, ``[H, W, 3]`` RGB or ``[H, W, 4]`` RGBA (alpha dropped);
            uint8 (/255), uint16 (/65535) or float already in [0, 1].
        name: how the image is called in error messages.

    Raises:
        ValueError: another shape or dtype, or float values outside [0, 1].
    """
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim == 3 and a.shape[2] == 4:
        a = a[..., :3]
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)):
        raise ValueError(f"{name} image: expected [H, W] grey, [H, W, 3] RGB or [H, W, 4] RGBA, "
                         f"got shape {a.shape}")
    if a.dtype == np.uint8:
        f = a.astype(np.float32) / np.float32(255.0)
    elif a.dtype == np.uint16:
        f = a.astype(np.float32) / np.float32(65535.0)
    elif np.issubdtype(a.dtype, np.floating):
        f = a.astype(np.float32)
        if not np.isfinite(f).all():
            raise ValueError(f"{name} image: float pixels must be finite")
        lo, hi = float(f.min()), float(f.max())
        if lo < 0.0 or hi > 1.0:
            raise ValueError(f"{name} image: float pixels must lie in [0, 1], got [{lo:g}, {hi:g}] "
                             f"(divide 8-bit values by 255)")
    else:
        raise ValueError(f"{name} image: unsupported pixel type {a.dtype} (use uint8, uint16 or float in [0, 1])")
    if f.ndim == 2:
        f = np.repeat(f[..., None], 3, axis=2)
    return np.ascontiguousarray(f)


def parse_scale(scale: float | str) -> float | str:
    """A validated inference scale: a factor in ``SCALE_RANGE`` or ``"auto"``."""
    if isinstance(scale, str):
        text = scale.strip().lower()
        if text == "auto":
            return "auto"
        try:
            scale = float(text)
        except ValueError:
            raise ValueError(f"scale must be a number or 'auto', got {scale!r}") from None
    scale = float(scale)
    if not (math.isfinite(scale) and SCALE_RANGE[0] <= scale <= SCALE_RANGE[1]):
        raise ValueError(f"scale must lie in [{SCALE_RANGE[0]:g}, {SCALE_RANGE[1]:g}] (or be 'auto'), got {scale:g}")
    return scale


def parse_denoise(denoise: float | str) -> float | str:
    """A validated denoising mode: ``"off"``, ``"auto"``, or a camera's noise in grey levels (a number
    in (0, ``DENOISE_MAX``]: every pair is smoothed for it)."""
    if isinstance(denoise, str):
        text = denoise.strip().lower()
        if text in DENOISE_MODES:
            return text
        try:
            denoise = float(text)
        except ValueError:
            raise ValueError(f"denoise must be off, auto or a noise level in grey levels, got {denoise!r}") from None
    level = float(denoise)
    if not (math.isfinite(level) and 0.0 < level <= DENOISE_MAX):
        raise ValueError(f"a denoise level must lie in (0, {DENOISE_MAX:g}] grey levels (or be off or auto), "
                         f"got {level:g}")
    return level


def scaled_size(height: int, width: int, scale: float) -> tuple[int, int]:
    """The ``(height, width)`` the network sees at ``scale``."""
    return max(1, int(round(height * scale))), max(1, int(round(width * scale)))


def _resize(a: np.ndarray, height: int, width: int, image: bool = True) -> np.ndarray:
    import cv2

    if a.shape[:2] == (height, width):
        return a
    # Down: area averaging (no aliasing). Up: cubic for images (sharper than linear), linear for
    # disparity and confidence maps (cubic would overshoot at depth edges).
    if height * width < a.shape[0] * a.shape[1]:
        interp = cv2.INTER_AREA
    else:
        interp = cv2.INTER_CUBIC if image else cv2.INTER_LINEAR
    return np.ascontiguousarray(cv2.resize(a, (width, height), interpolation=interp))


def noise_statistics(image: np.ndarray) -> tuple[float, float]:
    """The sensor noise of an image and the share of it that is plain under that noise.

    ``noise``: Immerkaer's estimate (1996) in grey levels (a standard deviation over 0..255): the
    mean absolute response to the 3x3 mask ``[1 -2 1; -2 4 -2; 1 -2 1]``, which cancels planes and
    smooth shading, times ``sqrt(pi / 2) / 6``, read over the ``NOISE_QUIET_SHARE`` % of pixels with
    the least gradient energy (Sobel magnitude, 7x7 mean), so that texture and edges do not pass
    for noise. ``plain``: the share of pixels whose gradient energy is below ``PLAIN_FACTOR`` times
    the energy of that noise alone (``4.34 * noise``: Sobel's gradient of white noise has a
    standard deviation of ``sqrt(12) * noise`` per axis), i.e. whose own texture the noise covers.
    ``image``: RGB or grey, floats in [0, 1] or integers over their type's range; read on the
    channels' mean (a grey camera's one draw stays whole).
    """
    import cv2

    g = _grey_levels(image)
    if min(g.shape) < 8:
        return 0.0, 0.0
    mask = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    response = np.abs(cv2.filter2D(g, -1, mask, borderType=cv2.BORDER_REFLECT))[2:-2, 2:-2]
    energy = _energy(g)[2:-2, 2:-2]
    quiet = energy <= np.percentile(energy, NOISE_QUIET_SHARE)
    noise = float(math.sqrt(math.pi / 2.0) / 6.0 * response[quiet].mean())
    return noise, _plain_share(energy, noise)


def _grey_levels(image: np.ndarray) -> np.ndarray:
    """The channels' mean in grey levels (float32, 0..255)."""
    img = np.asarray(image)
    full = float(np.iinfo(img.dtype).max) if np.issubdtype(img.dtype, np.integer) else 1.0
    g = img.astype(np.float32) * np.float32(255.0 / full)
    return g.mean(-1) if g.ndim == 3 else g


def _energy(grey: np.ndarray) -> np.ndarray:
    """Gradient energy: the Sobel magnitude's 7x7 mean."""
    import cv2

    gx, gy = cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1)
    return cv2.blur(np.hypot(gx, gy), (7, 7))


def _plain_share(energy: np.ndarray, noise: float) -> float:
    """The share of pixels whose gradient energy is below ``PLAIN_FACTOR`` times that of ``noise`` alone."""
    return float((energy < PLAIN_FACTOR * 4.34 * noise).mean()) if noise > 0 else 0.0


def residual_noise(left: np.ndarray, right: np.ndarray, disparity: np.ndarray) -> tuple[float, float]:
    """The sensor noise seen between the views, and the share of the left view plain under it.

    The left view minus the right view warped by ``disparity`` (grey levels; linear along the row),
    less its 9x9 mean (an exposure difference, slow warping errors), over the ``NOISE_QUIET_SHARE`` %
    of pixels with the least gradient energy whose match stays in the view: texture cancels there
    and the two views' independent noise stays, however the frames were compressed (JPEG removes
    the finest detail that :func:`noise_statistics` reads). Its robust deviation (1.4826 times the
    median absolute deviation) over sqrt(2) is the noise; the plain share is
    :func:`noise_statistics`'s with it. Returns ``(0, 0)`` when no pixel qualifies.
    """
    import cv2

    gl, gr = _grey_levels(left), _grey_levels(right)
    d = np.asarray(disparity, dtype=np.float32)
    if gl.shape != gr.shape or gl.shape != d.shape:
        raise ValueError(f"residual_noise needs two views and a disparity of one size, got {gl.shape}, {gr.shape} "
                         f"and {d.shape}")
    energy = _energy(gl)
    h, w = d.shape
    finite = np.isfinite(d)
    xs = np.arange(w, dtype=np.float32)[None, :] - np.where(finite, d, np.float32(0.0))
    ys = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    warped = cv2.remap(gr, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    inside = (xs >= 0) & (xs <= w - 1) & finite
    if min(h, w) < 8 or not inside.any():
        return 0.0, 0.0
    residual = gl - warped
    residual = residual - cv2.blur(residual, (9, 9))
    quiet = inside & (energy <= np.percentile(energy[inside], NOISE_QUIET_SHARE))
    r = residual[quiet]
    noise = float(1.4826 * np.median(np.abs(r - np.median(r))) / math.sqrt(2.0))
    return noise, _plain_share(energy[2:-2, 2:-2], noise)


def _gated(noise: float, plain: float, between: bool = False) -> bool:
    """Whether a noise estimate and its plain share gate: the left view's (``AUTO_NOISE_RANGE``,
    ``AUTO_PLAIN_ABOVE``) or, ``between``, the views' (``AUTO_BETWEEN_RANGE``, ``AUTO_BETWEEN_PLAIN_ABOVE``)."""
    if AUTO_NOISE_RANGE is None:
        return False
    (low, high), share = (AUTO_BETWEEN_RANGE, AUTO_BETWEEN_PLAIN_ABOVE) if between else (AUTO_NOISE_RANGE,
                                                                                         AUTO_PLAIN_ABOVE)
    return low <= noise <= high and plain >= share


def noisy_and_plain(image: np.ndarray, right: np.ndarray | None = None, disparity: np.ndarray | None = None) -> bool:
    """Whether ``auto`` keeps ``image``'s pair at scale 1 for its noise: :func:`noise_statistics` reads a
    noise within ``AUTO_NOISE_RANGE`` and a plain share of at least ``AUTO_PLAIN_ABOVE``, or (with the
    ``right`` view and the first pass's ``disparity``) :func:`residual_noise` reads one within
    ``AUTO_BETWEEN_RANGE`` and a plain share of at least ``AUTO_BETWEEN_PLAIN_ABOVE``."""
    if AUTO_NOISE_RANGE is None:
        return False
    if left_noise_gate(image):
        return True
    return right is not None and disparity is not None and bool(between_noise_gate(image, right, disparity))


def left_noise_gate(image: np.ndarray) -> float:
    """The noise of :func:`noise_statistics` when it gates (see ``AUTO_NOISE_RANGE``), else 0.0."""
    statistics = noise_statistics(image)
    return statistics[0] if _gated(*statistics) else 0.0


def between_noise_gate(left: np.ndarray, right: np.ndarray, disparity: np.ndarray) -> float:
    """The noise of :func:`residual_noise` when it gates (see ``AUTO_BETWEEN_RANGE``), else 0.0."""
    statistics = residual_noise(left, right, disparity)
    return statistics[0] if _gated(*statistics, between=True) else 0.0


def denoise_views(left: np.ndarray, right: np.ndarray, noise: float) -> tuple[np.ndarray, np.ndarray]:
    """Both views (float RGB in [0, 1], ``[H, W, 3]``) smoothed within their edges, for sensor noise
    of ``noise`` grey levels: each channel by the domain transform's recursive filter
    (:func:`lightstereo.refine.domain_transform`, sigma_s ``DENOISE_SIGMA_S`` px, sigma_r
    ``DENOISE_RANGE * noise`` grey levels), guided by the view's own grey levels blurred by 1 px, so
    that the noise is smoothed away on plain surfaces and their edges stay. Float32, clipped to [0, 1]."""
    import cv2

    from .refine import domain_transform

    sigma_r = max(DENOISE_RANGE * float(noise), 0.1) / 255.0
    out = []
    for view in (left, right):
        v = np.asarray(view, dtype=np.float32)
        guide = cv2.GaussianBlur(v.mean(-1), (0, 0), 1.0)
        smooth = domain_transform(np.ascontiguousarray(v.transpose(2, 0, 1)), guide, DENOISE_SIGMA_S, sigma_r)
        out.append(np.clip(smooth.transpose(1, 2, 0), 0.0, 1.0))
    return out[0], out[1]


def _check_pair(left: np.ndarray, right: np.ndarray) -> tuple[int, int]:
    if left.shape[:2] != right.shape[:2]:
        raise ValueError(f"left and right images differ in size: {left.shape[1]}x{left.shape[0]} vs "
                         f"{right.shape[1]}x{right.shape[0]} (width x height); the pair must be rectified "
                         f"at one resolution")
    h, w = left.shape[:2]
    if min(h, w) < MIN_SIDE:
        raise ValueError(f"image too small: {w}x{h} (width x height), each side must be at least {MIN_SIDE} px")
    return h, w


# ------------------------------------------------------------------------------------------ memory

def _padded(n: int) -> int:
    return -(-int(n) // SIZE_MULTIPLE) * SIZE_MULTIPLE


def estimate_peak_memory(height: int, width: int, max_disp: int = 192) -> int:
    """Estimated peak memory of one forward pass, in bytes (see the calibration notes in the source).

    Args:
        height, width: the input size in pixels (padding to a multiple of 32 is accounted for).
        max_disp: the model's disparity range in pixels.
    """
    h, w = _padded(height), _padded(width)
    return int(h * w * (_BYTES_PER_PIXEL + _BYTES_PER_PIXEL_PER_DISP * max_disp) + _FIXED_OVERHEAD)


def _cgroup_memory_left() -> int | None:
    # A container's limit can be far below what /proc/meminfo reports for the host.
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
    except (OSError, ValueError):
        return None
    if limit == "max":
        return None
    try:
        return max(0, int(limit) - used)
    except ValueError:
        return None


def available_memory(device: torch.device | str = "cpu") -> int | None:
    """Bytes the next forward pass may use on ``device``, or None when it cannot be told.

    CPU: psutil's ``available`` when psutil is installed, else ``MemAvailable`` from /proc/meminfo,
    lowered to the cgroup's remaining limit inside a container. CUDA: ``torch.cuda.mem_get_info``.
    """
    device = torch.device(device)
    if device.type == "cuda":
        free, _ = torch.cuda.mem_get_info(device)
        return int(free)
    if device.type != "cpu":
        return None
    avail = None
    try:
        import psutil

        avail = int(psutil.virtual_memory().available)
    except ImportError:
        try:
            for line in Path("/proc/meminfo").read_text().splitlines():
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
        except (OSError, ValueError, IndexError):
            avail = None
    cgroup = _cgroup_memory_left()
    if cgroup is not None:
        avail = cgroup if avail is None else min(avail, cgroup)
    return avail


def _downscale_needed(height: int, width: int, max_disp: int, budget: float) -> float:
    """Smallest factor s such that a (height/s) x (width/s) pair fits in ``budget`` bytes."""
    def fits(s: float) -> bool:
        return estimate_peak_memory(max(1, int(height / s)), max(1, int(width / s)), max_disp) <= budget

    lo, hi = 1.0, 2.0
    while not fits(hi):
        hi *= 2.0
        if hi > 1e4:  # even a one-pixel image does not fit: the fixed overhead alone is too much
            return math.inf
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    return hi


# ---------------------------------------------------------------------------------------- results

def lr_consistency(disp_left: np.ndarray, disp_right: np.ndarray, threshold: float = 1.0) -> np.ndarray:
    """Left-right consistency check.

    Each left pixel ``(y, x)`` with disparity ``d`` is compared with the right view's disparity at
    ``x - d`` (linear interpolation along the row); it is consistent when the two differ by at most
    ``threshold`` pixels. A pixel whose match ``x - d`` falls outside the right image has nothing to be
    checked against and is marked inconsistent.

    Args:
        disp_left: ``[H, W]`` left-view disparity, pixels.
        disp_right: ``[H, W]`` right-view disparity, pixels (``x_left = x_right + d``).
        threshold: largest accepted difference, pixels.

    Returns:
        bool ``[H, W]``, True where consistent.
    """
    dl = np.asarray(disp_left, dtype=np.float64)
    dr = np.asarray(disp_right, dtype=np.float64)
    if dl.shape != dr.shape or dl.ndim != 2:
        raise ValueError(f"lr_consistency: expected two [H, W] maps of one shape, got {dl.shape} and {dr.shape}")
    h, w = dl.shape
    xr = np.arange(w, dtype=np.float64)[None, :] - dl  # [H, W] matching column in the right view
    inside = np.isfinite(xr) & (xr >= 0) & (xr <= w - 1)
    xc = np.where(inside, xr, 0.0)
    x0 = np.floor(xc).astype(np.int64)
    x1 = np.minimum(x0 + 1, w - 1)
    frac = xc - x0
    rows = np.arange(h)[:, None]
    warped = (1.0 - frac) * dr[rows, x0] + frac * dr[rows, x1]
    return inside & (np.abs(dl - warped) <= threshold)


@dataclass
class StereoResult:
    """What :class:`StereoPredictor` returns for one pair, at the input resolution.

    Attributes:
        disparity: float32 ``[H, W]``, left-view disparity in pixels.
        confidence: float32 ``[H, W]`` in [0, 1]: the matching distribution's mass within one candidate
            of its peak (1 = sharp and unimodal).
        valid: bool ``[H, W]``: False where the left-right check rejected the pixel; all True when the
            check was not run.
        left: uint8 ``[H, W, 3]`` RGB left image (for colouring points).
        disparity_right: float32 ``[H, W]`` right-view disparity when the mirrored pass ran (``lr_check``
            or ``refine="lr"``), else None.
        scale: the factor the pair was resized by for the network (1.0: its own size); the maps above
            are always at the input resolution, in input pixels.
        row_offset: the pair's measured vertical offset (:class:`lightstereo.rows.RowOffset`) when the
            predictor checks rows and enough corners tracked, else None.
        row_shift: the vertical shift applied to the right view before matching (px; 0.0: none).
        row_tilt: the tilt applied with it (px from the left edge to the right, as
            :func:`lightstereo.rows.shift_rows` takes it; 0.0: none).
        denoised: the noise (grey levels) for which both views were smoothed before the network
            (``denoise="auto"``, or the level given); 0.0: the views were matched as given.
        fused: the share of pixels where the fusion took SGBM's answer (any ``fuse`` but ``off``; in
            ``seed`` and ``hybrid`` modes as a seed too); 0.0: none.
    """

    disparity: np.ndarray
    confidence: np.ndarray
    valid: np.ndarray
    left: np.ndarray
    disparity_right: np.ndarray | None = None
    scale: float = 1.0
    row_offset: RowOffset | None = None
    row_shift: float = 0.0
    row_tilt: float = 0.0
    denoised: float = 0.0
    fused: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.disparity.shape

    def depth(self, focal_px: float, baseline: float, doffs: float = 0.0) -> np.ndarray:
        """Depth ``focal_px * baseline / (disparity + doffs)``, float32 ``[H, W]``.

        Args:
            focal_px: focal length in pixels (of the images given to the predictor).
            baseline: camera distance; the depth comes out in its unit (metres, millimetres ...).
            doffs: principal-point offset ``cx_right - cx_left`` in pixels (Middlebury's ``doffs``; 0
                for KITTI).

        Returns:
            ``inf`` where there is no depth: invalid pixels and ``disparity + doffs <= 0``.
        """
        if not focal_px > 0 or not baseline > 0:
            raise ValueError(f"focal length and baseline must be positive, got {focal_px} and {baseline}")
        denom = self.disparity.astype(np.float64) + float(doffs)
        ok = self.valid & np.isfinite(denom) & (denom > 0)
        depth = np.full(self.disparity.shape, np.inf, dtype=np.float64)
        depth[ok] = float(focal_px) * float(baseline) / denom[ok]
        return depth.astype(np.float32)

    def point_cloud(self, focal_px: float, baseline: float, cx: float, cy: float, doffs: float = 0.0,
                    max_depth: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Back-project the pixels that have a depth into the left camera's frame.

        Pinhole model with square pixels: ``X = (u - cx) * Z / f``, ``Y = (v - cy) * Z / f``, ``Z`` the
        depth; X to the right, Y down, Z forward (OpenCV's camera frame), in the units of ``baseline``.
        Pixel ``(u, v)`` is the column and row of the pixel centre.

        Args:
            focal_px, baseline, doffs: as for :meth:`depth`.
            cx, cy: principal point of the left view, pixels.
            max_depth: drop points farther than this (units of ``baseline``).

        Returns:
            ``(xyz, rgb)``: float32 ``[N, 3]`` and uint8 ``[N, 3]``, one row per pixel with a finite
            depth (row-major pixel order).
        """
        z = self.depth(focal_px, baseline, doffs)
        keep = np.isfinite(z)
        if max_depth is not None:
            keep &= z <= max_depth
        v, u = np.nonzero(keep)
        zk = z[keep].astype(np.float64)
        x = (u - float(cx)) * zk / float(focal_px)
        y = (v - float(cy)) * zk / float(focal_px)
        xyz = np.stack([x, y, zk], axis=1).astype(np.float32)
        return xyz, np.ascontiguousarray(self.left[keep])


# -------------------------------------------------------------------------------------- predictor

class StereoPredictor:
    """Run LightStereo on rectified pairs of any size.

    Args:
        model: a registered variant name (``lightstereo_s|m|l|h``) or an already built
            :class:`~lightstereo.models.lightstereo.LightStereo` (then ``weights`` and ``max_disp`` are
            taken from it and must be left at their defaults).
        weights: a checkpoint path or a registered weights tag; None takes the weights shipped with
            the package for this variant (:func:`lightstereo.models.registry.default_weights`) and,
            when there are none, warns that the network is untrained.
        device: ``auto`` (CUDA when available), ``cpu``, ``cuda``, ``cuda:1`` ...
        max_disp: disparity search range in pixels (multiple of 4).
        backend: ``torch``, or a backend provided by :mod:`lightstereo.backends` when installed.
        lr_check: also predict the right view's disparity (by running the mirrored, swapped pair) and
            mark pixels whose two disparities disagree by more than ``lr_threshold`` px invalid.
        lr_threshold: pixels.
        check_memory: estimate the peak memory before running and refuse pairs that would not fit.
        scale: resize both images by this factor for the network and bring the disparity back to the
            input size (in input pixels); ``"auto"``, the default, upsamples pairs whose disparities
            are small for the network's range (a first pass at the input size decides, see
            ``AUTO_SCALE_*``), and shrinks pairs that fill the range (``AUTO_SHRINK_*``; pairs between
            run once, unscaled); 1.0 runs the network
            on the pair as given, as the benchmarks' protocols do. Upsampling costs about
            ``scale ** 2`` times the time and memory, plus the first pass.
        precision: ``fp32``, ``bf16``, ``fp16`` or ``int8``, as the backend supports
            (:data:`lightstereo.backends.BACKEND_PRECISIONS`); None: the backend's default.
        mode: ``latency`` (one call at a time, each on every thread) or ``throughput`` (OpenVINO's
            THROUGHPUT hint and a pool of infer requests: the predictor may then be called from
            :attr:`requests` threads at once, each call blocking only its own thread). ``throughput``
            needs the ``openvino`` backend, or ``auto`` where that picks OpenVINO.
        rows: ``off`` (default), ``check`` (measure each pair's vertical offset,
            :func:`lightstereo.rows.row_offset`, and report it in the result) or ``fix`` (also move the
            right view back by :func:`lightstereo.rows.checked_correction`: offsets over
            ``lightstereo.rows.FIX_DY`` that are clear of the estimate's noise, and that make the
            views match better): the network matches along rows, and a pixel of misalignment costs it
            much of its accuracy.
        refine: ``off`` (default: the network's answer) or ``on``: unsure pixels take the
            disparity of the plane fitted to their surface's confident pixels
            (:func:`lightstereo.refine.refine_disparity`, about 130 ms per 640x480 map on two CPU
            cores); confident pixels stay as they are. ``lr`` (``lightstereo predict``'s default):
            also distrust the pixels that fail a left-right check, at the cost of the mirrored pass
            (free with ``lr_check``).
        denoise: ``off`` (default: the views as given) or ``auto``: a pair that either noise gate
            reads as noisy plain surface (:func:`noisy_and_plain`; the left-right one needs a pass at
            the input size, so with a fixed ``scale`` other than 1 only the left view's is read) has
            both views smoothed within their edges (:func:`denoise_views`, about 50 ms per 640x480
            view) and is matched again, at scale 1 where ``auto`` would upsample it: otherwise the
            network matches the noise as texture. A number: a camera's noise in grey levels, known
            or measured once (:meth:`noise_level`): every pair is smoothed for it, in one pass, and
            not upsampled. :attr:`StereoResult.left` stays the view as given.
        fuse: ``off`` (default) or ``sgbm``: after any refinement, the pixels where a logistic model
            of both matchers' answers trusts OpenCV's semi-global matching more take its disparity
            (:func:`lightstereo.fuse.fuse_sgbm`, on the views as the network saw them; it needs the
            mirrored pass of the left-right check, as ``refine="lr"`` does). ``seed``: the same pixels'
            SGBM answers enter a second refinement as confident seeds instead of being pasted
            (:func:`lightstereo.fuse.fuse_seeded`: smooth plain surfaces). ``hybrid``: ``seed`` on a
            pair that was denoised or whose SGBM map is locked on JPEG's block grid, elsewhere
            ``sgbm`` with the seeded refinement's value where it agrees with SGBM's answer
            (:func:`lightstereo.fuse.fuse_hybrid`). ``planes``: ``hybrid``, and on the pairs it pastes,
            each region between the left view's edges takes the plane of SGBM's answers in it where
            they agree with it (:func:`lightstereo.fuse.fuse_planes`). ``auto``: :data:`AUTO_FUSE` with the package's
            ``synthetic`` weights, whose errors the model was fitted to, ``off`` with any other
            network (the authors' checkpoints, your own, a model instance).

    Attributes:
        model: the network (eval mode, on ``device``).
        device: the resolved ``torch.device``.
        weights: the weights given or chosen (None when untrained).
        untrained: True when the network runs on random weights.
        mode: ``latency`` or ``throughput``.

    Calling one predictor from several threads at once is safe: the size-adaptive backend builds each
    input shape once, under a lock, and OpenVINO hands each call its own infer request; how many calls
    actually run in parallel is :attr:`requests`.
    """

    def __init__(self, model: str | LightStereo = "lightstereo_s", weights: str | os.PathLike | None = None,
                 device: str | torch.device = "auto", max_disp: int = 192, backend: str = "torch",
                 lr_check: bool = False, lr_threshold: float = 1.0, check_memory: bool = True,
                 scale: float | str = "auto", precision: str | None = None, mode: str = "latency",
                 rows: str = "off", refine: str = "off", denoise: str | float = "off", fuse: str = "off") -> None:
        from .models import create_model
        from .models.lightstereo import canonical_name
        from .models.registry import default_weights
        from .utils import resolve_device

        self.device = resolve_device(str(device)) if not isinstance(device, torch.device) else device
        self.scale = parse_scale(scale)
        backend = str(backend).lower()
        if mode not in PREDICTOR_MODES:
            raise ValueError(f"unknown mode {mode!r}; choose from {', '.join(PREDICTOR_MODES)}")
        self.mode = mode
        if rows not in ROW_MODES:
            raise ValueError(f"unknown rows mode {rows!r}; choose from {', '.join(ROW_MODES)}")
        self.rows = rows
        if refine not in REFINE_MODES:
            raise ValueError(f"unknown refine mode {refine!r}; choose from {', '.join(REFINE_MODES)}")
        self.refine = refine
        if fuse not in FUSE_MODES:
            raise ValueError(f"unknown fuse mode {fuse!r}; choose from {', '.join(FUSE_MODES)}")
        self.denoise = parse_denoise(denoise)
        backends_module = None
        if backend not in BACKENDS or precision not in (None, "fp32") or mode != "latency":
            # Other backends (ONNX Runtime, OpenVINO ...) and reduced precision live in lightstereo.backends.
            try:
                backends_module = importlib.import_module(f"{__package__}.backends")
            except ModuleNotFoundError as exc:
                if exc.name != f"{__package__}.backends":
                    raise ValueError(f"backend {backend!r} needs the module {exc.name!r}, which is not "
                                     f"installed") from exc
                raise ValueError(f"unknown backend {backend!r}; available: {', '.join(BACKENDS)}") from None
        self.backend = backend
        if isinstance(model, LightStereo):
            if weights is not None or max_disp != 192:
                raise ValueError("pass weights and max_disp when building the model, not with a model instance")
            net = model
            self.weights = None
            self.untrained = False  # the caller built it and knows what it holds
        else:
            name = canonical_name(str(model))
            if weights is None:
                weights = default_weights(name, max_disp)
            self.weights = weights
            self.untrained = weights is None
            if self.untrained:
                warnings.warn(f"no trained weights for {name} in this installation: the network is UNTRAINED "
                              f"(random weights) and its disparities are meaningless; give weights (a checkpoint "
                              f"path or a tag: --weights PATH_OR_TAG, see `lightstereo models`)",
                              UserWarning, stacklevel=2)
            net = create_model(name, weights=weights, max_disp=max_disp)
        self.model = net.eval().to(self.device)
        self.config = self.model.config
        if fuse == "auto":
            fuse = AUTO_FUSE if self._runs_weights(*FUSED_WEIGHTS) else "off"
        self.fuse = fuse
        self.max_disp = self.config.max_disp
        self.lr_check = bool(lr_check)
        self.lr_threshold = float(lr_threshold)
        self.check_memory_enabled = bool(check_memory)
        self._backend = None
        if backends_module is not None:
            # Raises for a throughput mode on a backend that runs one call at a time (auto included,
            # where it picks another backend), before anything is built.
            self._backend = backends_module.create_backend(backend, self.model, self.device, precision=precision,
                                                           mode=mode)
        mean = torch.tensor(IMAGENET_MEAN, dtype=torch.float32).view(1, 3, 1, 1)
        std = torch.tensor(IMAGENET_STD, dtype=torch.float32).view(1, 3, 1, 1)
        self._mean, self._std = mean, std

    @property
    def requests(self) -> int:
        """How many calls may usefully run at once from different threads (1 but in throughput mode)."""
        return int(getattr(self._backend, "requests", 1)) if self.mode == "throughput" else 1

    def prepare(self, height: int, width: int) -> int:
        """Build the backend for pairs of ``height x width`` pixels now rather than at the first call.

        The network's input is the pair resized by a fixed ``scale`` (``auto``: its first pass, at scale 1)
        and padded to a multiple of 32. A compiled backend (OpenVINO, ONNX Runtime) says only once built
        how many requests it runs at once.

        Returns:
            :attr:`requests` for that size.
        """
        build = getattr(self._backend, "backend_for", None)
        if build is not None:
            scale = self.scale if isinstance(self.scale, float) else 1.0
            sh, sw = scaled_size(height, width, scale)
            build(1, _padded(sh), _padded(sw))
        return self.requests

    # -- memory ------------------------------------------------------------------------------------
    def estimate_memory(self, height: int, width: int) -> int:
        """Estimated peak bytes of one pair of ``height x width`` pixels (see :func:`estimate_peak_memory`)."""
        return estimate_peak_memory(height, width, self.max_disp)

    def check_memory(self, height: int, width: int) -> None:
        """Raise ``MemoryError`` when a ``height x width`` pair would not fit in the available memory.

        A fixed ``scale`` is accounted for (the network sees the resized pair); with ``"auto"`` the
        input size is checked and the automatic factor is lowered to what fits. The message says by
        which factor to downscale both images. Does nothing when the available memory cannot be told
        (e.g. on MPS).
        """
        if isinstance(self.scale, float) and self.scale != 1.0:
            sh, sw = scaled_size(height, width, self.scale)
            try:
                self._check_memory_at(sh, sw)
            except MemoryError as exc:
                raise MemoryError(f"at scale {self.scale:g}, {exc}") from None
            return
        self._check_memory_at(height, width)

    def _fits(self, height: int, width: int) -> bool:
        avail = available_memory(self.device)
        return avail is None or self.estimate_memory(height, width) <= avail * _MEMORY_HEADROOM

    def _check_memory_at(self, height: int, width: int) -> None:
        avail = available_memory(self.device)
        if avail is None:
            return
        need = self.estimate_memory(height, width)
        budget = avail * _MEMORY_HEADROOM
        if need <= budget:
            return
        factor = _downscale_needed(height, width, self.max_disp, budget)
        gib = 2.0**30
        if math.isinf(factor):
            raise MemoryError(f"not enough memory on {self.device}: {avail / gib:.2f} GiB available, and even a "
                              f"tiny image needs more")
        factor = math.ceil(factor * 100) / 100
        raise MemoryError(
            f"a {width}x{height} pair needs about {need / gib:.1f} GiB on {self.device} but only "
            f"{avail / gib:.1f} GiB is available: downscale both images by at least {factor:.2f}x "
            f"(to about {int(width / factor)}x{int(height / factor)} px) and multiply the disparity by {factor:.2f}")

    # -- inference ---------------------------------------------------------------------------------
    def _normalise(self, rgb: np.ndarray) -> torch.Tensor:
        t = torch.from_numpy(rgb).permute(2, 0, 1).unsqueeze(0)  # [1, 3, H, W]
        return (t - self._mean) / self._std

    def _infer_tensors(self, left: torch.Tensor, right: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The inference core: padded, normalised ``[B, 3, H, W]`` (H, W multiples of 32) ->
        ``(disparity, confidence)`` ``[B, 1, H, W]`` on the CPU. Every backend plugs in here."""
        if self._backend is not None:
            run = getattr(self._backend, "infer", self._backend)
            disp, conf = run(left, right)
            return torch.as_tensor(disp).float().cpu(), torch.as_tensor(conf).float().cpu()
        with torch.inference_mode():
            disp, conf = self.model.infer(left.to(self.device), right.to(self.device))
        return disp.float().cpu(), conf.float().cpu()

    def _run_padded(self, left: torch.Tensor, right: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        left_p, pad = pad_to_multiple(left, SIZE_MULTIPLE)
        right_p, _ = pad_to_multiple(right, SIZE_MULTIPLE)
        disp, conf = self._infer_tensors(left_p, right_p)
        disp, conf = pad.crop(disp), pad.crop(conf)
        return disp[0, 0].numpy().astype(np.float32), conf[0, 0].clamp(0, 1).numpy().astype(np.float32)

    def __call__(self, left, right) -> StereoResult:
        """Predict the left view's disparity of a rectified pair.

        Args:
            left, right: file paths or arrays (uint8 / uint16 / float in [0, 1]; grey, RGB or RGBA);
                both of one size, at least 32 px on each side.

        Returns:
            :class:`StereoResult` at the input resolution.

        Raises:
            FileNotFoundError: a path does not exist.
            ValueError: not an image, unsupported pixel format, sizes differ, an image smaller than 32 px.
            MemoryError: the pair would not fit in memory (the message says how far to downscale).
        """
        left_rgb = to_rgb_float(_load(left, "left"), "left")
        right_rgb = to_rgb_float(_load(right, "right"), "right")
        h, w = _check_pair(left_rgb, right_rgb)
        if self.check_memory_enabled:
            self.check_memory(h, w)
        right_rgb, offset, row_shift, row_tilt = self._rows_checked(left_rgb, right_rgb)
        mirrored = self.lr_check or self.refine == "lr" or self.fuse != "off"  # the right view's disparity is needed
        left_in, noise = left_rgb, 0.0  # the left view as given; the noise its pair was denoised for
        fixed = not isinstance(self.denoise, str)  # a level given: no gate to read
        denoise = fixed or (self.denoise == "auto" and AUTO_NOISE_RANGE is not None)
        if denoise:
            noise = float(self.denoise) if fixed else left_noise_gate(left_rgb)
            if noise:
                left_rgb, right_rgb = denoise_views(left_rgb, right_rgb, noise)
        scale = self.scale
        first = scale == "auto" or (denoise and not noise and scale == 1.0)  # a pass at scale 1 comes first
        if first:
            # The first pass decides; when it keeps scale 1 it is the answer, and only the mirrored pass
            # of the left-right check is still to run.
            disp, conf, _ = self._predict_at(left_rgb, right_rgb, 1.0)
            if denoise and not noise:
                noise = between_noise_gate(left_rgb, right_rgb, disp)  # JPEG does not hide this one
                if noise:
                    left_rgb, right_rgb = denoise_views(left_rgb, right_rgb, noise)
                    disp, conf, _ = self._predict_at(left_rgb, right_rgb, 1.0)
            if scale == "auto":
                scale = self.auto_scale(disp)
                # Noise on plain surfaces: upsampled, it would read as texture. With denoise, the gates
                # were read above, on the views as given (or the level was given).
                if scale > 1.0 and (noise > 0.0 if denoise else noisy_and_plain(left_rgb, right_rgb, disp)):
                    scale = 1.0
        if first and scale == 1.0:
            disp_right = self._predict_at(left_rgb, right_rgb, 1.0, left=False, right=True)[2] if mirrored else None
        else:
            disp, conf, disp_right = self._predict_at(left_rgb, right_rgb, scale, right=mirrored)
        network, fused = disp, 0.0
        if self.refine != "off" or self.fuse != "off":
            from .refine import REFINE_BACKGROUND_MARGIN, REFINE_LR_THRESHOLD, REFINE_STRIP_ABOVE, refine_disparity

            consistent = lr_consistency(disp, disp_right, REFINE_LR_THRESHOLD) if mirrored else None
            if self.refine != "off":
                disp = refine_disparity(disp, conf, left_rgb, consistent=consistent if self.refine == "lr" else None,
                                        strip_above=REFINE_STRIP_ABOVE, limit=float(self.max_disp),
                                        background_margin=REFINE_BACKGROUND_MARGIN)
            if self.fuse != "off":
                disp, fused = FUSERS[self.fuse](disp, network, conf, consistent, left_rgb, right_rgb, noise, self.max_disp)
        valid = np.ones((h, w), dtype=bool)
        if self.lr_check:
            valid = lr_consistency(disp, disp_right, self.lr_threshold)
        left_u8 = np.rint(left_in * 255.0).astype(np.uint8)
        return StereoResult(disparity=disp, confidence=conf, valid=valid, left=left_u8, disparity_right=disp_right,
                            scale=float(scale), row_offset=offset, row_shift=row_shift, row_tilt=row_tilt,
                            denoised=float(noise), fused=fused)

    def _runs_weights(self, model: str, tag: str) -> bool:
        """Whether the network is ``model`` with the package's weights ``tag`` (by tag or by its file)."""
        from .models.registry import PACKAGE_WEIGHTS, weights_entry

        entry = weights_entry(tag)
        if self.weights is None or entry is None or self.config.name != model or self.config.max_disp != entry.max_disp:
            return False
        if str(self.weights) == tag:
            return True
        path = Path(self.weights)
        return path.is_file() and path.resolve() == (PACKAGE_WEIGHTS / entry.filename).resolve()

    def _rows_checked(self, left_rgb: np.ndarray,
                      right_rgb: np.ndarray) -> tuple[np.ndarray, RowOffset | None, float, float]:
        """The right view as matched (moved back into line with ``rows="fix"``), the measured offset
        (``rows`` not ``off``), and the shift and tilt applied."""
        if self.rows == "off":
            return right_rgb, None, 0.0, 0.0
        from .rows import checked_correction, row_offset, shift_rows

        offset = row_offset(left_rgb, right_rgb)
        if self.rows != "fix":
            return right_rgb, offset, 0.0, 0.0
        row_shift, row_tilt = checked_correction(left_rgb, right_rgb, offset)
        moved = shift_rows(right_rgb, row_shift, tilt=row_tilt) if row_shift or row_tilt else right_rgb
        return moved, offset, row_shift, row_tilt

    def noise_level(self, left, right) -> float:
        """The noise, in grey levels, that ``denoise="auto"`` would smooth this pair for (0.0: none):
        the left view's estimate when it gates, else the estimate between the views after a pass at
        the input size (run only then). For a stream from one camera, measure it once and give it as
        ``denoise``: every later pair is then smoothed for it without a gate to read or a second pass
        (``lightstereo video`` does so). Arguments as for calling the predictor."""
        left_rgb = to_rgb_float(_load(left, "left"), "left")
        right_rgb = to_rgb_float(_load(right, "right"), "right")
        _check_pair(left_rgb, right_rgb)
        if AUTO_NOISE_RANGE is None:
            return 0.0
        noise = left_noise_gate(left_rgb)
        if not noise:
            right_rgb = self._rows_checked(left_rgb, right_rgb)[0]  # as the pair would be matched
            noise = between_noise_gate(left_rgb, right_rgb, self._predict_at(left_rgb, right_rgb, 1.0)[0])
        return float(noise)

    def auto_scale(self, disparity: np.ndarray) -> float:
        """The factor ``scale="auto"`` picks for a pair whose unscaled disparity is ``disparity``.

        ``AUTO_SCALE_TARGET * max_disp`` over the 99th percentile of the disparity, capped at
        ``AUTO_SCALE_MAX`` and lowered until the resized pair fits in memory; 1.0 when that comes out
        below ``AUTO_SCALE_MIN``, when the pair is at least ``AUTO_SCALE_NO_UPSAMPLE_WIDTH`` wide, or
        when the map is empty or non-finite. When the percentile is above
        ``AUTO_SHRINK_ABOVE * max_disp``, a factor below 1 instead: ``AUTO_SHRINK_TARGET * max_disp``
        over it, not below ``AUTO_SHRINK_FLOOR``.
        """
        d = np.asarray(disparity, dtype=np.float64)
        h, w = d.shape[:2]
        d = d[np.isfinite(d)]
        if d.size == 0:
            return 1.0
        high = float(np.percentile(d, AUTO_SCALE_QUANTILE))
        if high > AUTO_SHRINK_ABOVE * self.max_disp:
            floor = max(AUTO_SHRINK_FLOOR, MIN_SIDE / min(h, w))  # never below the network's minimum side
            return float(max(floor, AUTO_SHRINK_TARGET * self.max_disp / high)) if floor < 1.0 else 1.0
        if AUTO_SCALE_NO_UPSAMPLE_WIDTH is not None and w >= AUTO_SCALE_NO_UPSAMPLE_WIDTH:
            return 1.0
        scale = AUTO_SCALE_MAX if high <= 0 else min(AUTO_SCALE_MAX, AUTO_SCALE_TARGET * self.max_disp / high)
        while scale >= AUTO_SCALE_MIN and self.check_memory_enabled and not self._fits(*scaled_size(h, w, scale)):
            scale *= 0.9
        return float(scale) if scale >= AUTO_SCALE_MIN else 1.0

    def _predict_at(self, left_rgb: np.ndarray, right_rgb: np.ndarray, scale: float, left: bool = True,
                    right: bool = False) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Disparity and confidence (``left``) and the right view's disparity (``right``), with the
        network run on the pair resized by ``scale``; at the input size, in input pixels (None when
        not asked for)."""
        h, w = left_rgb.shape[:2]
        sh, sw = scaled_size(h, w, scale)
        if min(sh, sw) < MIN_SIDE:
            raise ValueError(f"at scale {scale:g} the {w}x{h} pair becomes {sw}x{sh}, below the {MIN_SIDE} px minimum")
        left_s = np.clip(_resize(left_rgb, sh, sw), 0.0, 1.0)
        right_s = np.clip(_resize(right_rgb, sh, sw), 0.0, 1.0)
        left_t, right_t = self._normalise(left_s), self._normalise(right_s)
        disp = conf = disp_right = None
        if left:
            disp, conf = self._run_padded(left_t, right_t)
        if right:
            # The mirrored pair (flip(right), flip(left)) is an ordinary left/right pair whose "left"
            # disparity is the right view's, mirrored. Flip before padding so padding stays top/right.
            d_r, _ = self._run_padded(right_t.flip(-1), left_t.flip(-1))
            disp_right = np.ascontiguousarray(d_r[:, ::-1])
        if (sh, sw) != (h, w):
            fx = np.float32(sw / w)  # the factor x coordinates, and so disparities, were stretched by
            if disp is not None:
                disp = _resize(disp, h, w, image=False) / fx
                conf = np.clip(_resize(conf, h, w, image=False), 0.0, 1.0)
            if disp_right is not None:
                disp_right = _resize(disp_right, h, w, image=False) / fx
        if disp is not None:
            disp, conf = disp.astype(np.float32), conf.astype(np.float32)
        return disp, conf, disp_right
