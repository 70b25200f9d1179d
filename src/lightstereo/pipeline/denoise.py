"""The denoise stage: noisy plain pairs are smoothed within their edges before the network.

On a cheap camera's plain walls the network matches sensor noise as texture. Two gates read whether a
pair is such noise over plain surface:

* the left view's (:func:`noise_statistics`): Immerkaer's noise estimate on the quietest pixels and
  the share of the view that noise covers;
* the views' (:func:`residual_noise`): the left view less the right view warped by a first pass's
  disparity, which JPEG does not hide, though it lowers the left view's estimate.

A pair that either gate reads as noisy plain surface has both views smoothed for that noise
(:func:`denoise_views`) and is kept at scale 1 (upsampled, the noise would read as texture). The gates'
ranges and the filter's constants were chosen by rules declared before their figures (research/lineage.md:
"Not upsampling noisy plain pairs", "A noise gate that JPEG does not fool", "A lower gate between the
views", "Denoising noisy plain pairs, gated by either estimate").
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["NoiseConfig", "DENOISE_MODES", "DENOISE_MAX", "parse_denoise", "noise_statistics", "residual_noise",
           "left_noise_gate", "between_noise_gate", "noisy_and_plain", "denoise_views"]

DENOISE_MODES = ("off", "auto")
DENOISE_MAX = 64.0  # grey levels: the most a level given as denoise=... may say


@dataclass(frozen=True, kw_only=True)
class NoiseConfig:
    """The noise gates and the filter of the denoise stage.

    Attributes:
        gate: read the gates at all; False: no pair counts as noisy (``denoise="auto"`` smooths none and
            ``scale="auto"`` keeps no pair at scale 1 for its noise).
        left_range, left_plain_above: the left view's gate: a noise within this range of grey levels
            and a plain share of at least this.
        between_range, between_plain_above: the same for the noise between the views.
        quiet_share: the percentage of pixels, least gradient energy first, the estimates read.
        plain_factor: plain: gradient energy below this many times the noise's own.
        sigma_s: the filter's spatial sigma, px.
        range_factor: the filter's range sigma, times the noise.
    """

    gate: bool = True
    left_range: tuple[float, float] = (0.6, 8.0)
    left_plain_above: float = 0.7
    between_range: tuple[float, float] = (0.2, 8.0)
    between_plain_above: float = 0.5
    quiet_share: float = 30.0
    plain_factor: float = 3.0
    sigma_s: float = 4.0
    range_factor: float = 4.0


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


def _grey_levels(image: np.ndarray) -> np.ndarray:
    """The channels' mean in grey levels (float32, 0..255)."""
    img = np.asarray(image)
    full = float(np.iinfo(img.dtype).max) if np.issubdtype(img.dtype, np.integer) else 1.0
    g = img.astype(np.float32) * np.float32(255.0 / full)
    return channel_mean(g) if g.ndim == 3 else g


def channel_mean(image: np.ndarray) -> np.ndarray:
    """``image.mean(-1)`` of an ``[H, W, C]`` float32 image, the same numbers at a tenth of the time: the
    channels added one by one (numpy's reduction over a last axis of 3 is its slowest)."""
    total = image[..., 0].copy()
    for k in range(1, image.shape[-1]):
        total += image[..., k]
    return total / np.float32(image.shape[-1])


def _energy(grey: np.ndarray) -> np.ndarray:
    """Gradient energy: the Sobel magnitude's 7x7 mean."""
    import cv2

    gx, gy = cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1)
    return cv2.blur(np.hypot(gx, gy), (7, 7))


def _plain_share(energy: np.ndarray, noise: float, config: NoiseConfig) -> float:
    """The share of pixels whose gradient energy is below ``plain_factor`` times that of ``noise`` alone."""
    return float((energy < config.plain_factor * 4.34 * noise).mean()) if noise > 0 else 0.0


def noise_statistics(image: np.ndarray, config: NoiseConfig = NoiseConfig()) -> tuple[float, float]:
    """The sensor noise of an image and the share of it that is plain under that noise.

    ``noise``: Immerkaer's estimate (1996) in grey levels (a standard deviation over 0..255): the
    mean absolute response to the 3x3 mask ``[1 -2 1; -2 4 -2; 1 -2 1]``, which cancels planes and
    smooth shading, times ``sqrt(pi / 2) / 6``, read over the ``quiet_share`` % of pixels with the
    least gradient energy (Sobel magnitude, 7x7 mean), so that texture and edges do not pass for
    noise. ``plain``: the share of pixels whose gradient energy is below ``plain_factor`` times the
    energy of that noise alone (``4.34 * noise``: Sobel's gradient of white noise has a standard
    deviation of ``sqrt(12) * noise`` per axis), i.e. whose own texture the noise covers.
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
    quiet = energy <= np.percentile(energy, config.quiet_share)
    noise = float(math.sqrt(math.pi / 2.0) / 6.0 * response[quiet].mean())
    return noise, _plain_share(energy, noise, config)


def residual_noise(left: np.ndarray, right: np.ndarray, disparity: np.ndarray,
                   config: NoiseConfig = NoiseConfig()) -> tuple[float, float]:
    """The sensor noise seen between the views, and the share of the left view plain under it.

    The left view minus the right view warped by ``disparity`` (grey levels; linear along the row),
    less its 9x9 mean (an exposure difference, slow warping errors), over the ``quiet_share`` % of
    pixels with the least gradient energy whose match stays in the view: texture cancels there and
    the two views' independent noise stays, however the frames were compressed (JPEG removes the
    finest detail that :func:`noise_statistics` reads). Its robust deviation (1.4826 times the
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
    quiet = inside & (energy <= np.percentile(energy[inside], config.quiet_share))
    r = residual[quiet]
    noise = float(1.4826 * np.median(np.abs(r - np.median(r))) / math.sqrt(2.0))
    return noise, _plain_share(energy[2:-2, 2:-2], noise, config)


def _gated(noise: float, plain: float, config: NoiseConfig, between: bool = False) -> bool:
    """Whether a noise estimate and its plain share gate: the left view's or, ``between``, the views'."""
    if not config.gate:
        return False
    (low, high), share = ((config.between_range, config.between_plain_above) if between
                          else (config.left_range, config.left_plain_above))
    return low <= noise <= high and plain >= share


def left_noise_gate(image: np.ndarray, config: NoiseConfig = NoiseConfig()) -> float:
    """The noise of :func:`noise_statistics` when it gates, else 0.0."""
    return _gate_value(noise_statistics(image, config), config)


def between_noise_gate(left: np.ndarray, right: np.ndarray, disparity: np.ndarray,
                       config: NoiseConfig = NoiseConfig()) -> float:
    """The noise of :func:`residual_noise` when it gates, else 0.0."""
    return _gate_value(residual_noise(left, right, disparity, config), config, between=True)


def _gate_value(statistics: tuple[float, float], config: NoiseConfig, between: bool = False) -> float:
    return statistics[0] if _gated(*statistics, config, between=between) else 0.0


def noisy_and_plain(image: np.ndarray, right: np.ndarray | None = None, disparity: np.ndarray | None = None,
                    config: NoiseConfig = NoiseConfig()) -> bool:
    """Whether ``auto`` keeps ``image``'s pair at scale 1 for its noise: the left view's gate reads it,
    or (with the ``right`` view and the first pass's ``disparity``) the gate between the views does."""
    if not config.gate:
        return False
    if left_noise_gate(image, config):
        return True
    return right is not None and disparity is not None and bool(between_noise_gate(image, right, disparity, config))


def denoise_views(left: np.ndarray, right: np.ndarray, noise: float,
                  config: NoiseConfig = NoiseConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Both views (float RGB in [0, 1], ``[H, W, 3]``) smoothed within their edges, for sensor noise
    of ``noise`` grey levels: each channel by the domain transform's recursive filter
    (:func:`lightstereo.pipeline.refine.domain_transform`, sigma_s ``config.sigma_s`` px, sigma_r
    ``config.range_factor * noise`` grey levels), guided by the view's own grey levels blurred by 1 px,
    so that the noise is smoothed away on plain surfaces and their edges stay. Float32, clipped to
    [0, 1]."""
    import cv2

    from .refine import domain_transform

    sigma_r = max(config.range_factor * float(noise), 0.1) / 255.0
    out = []
    for view in (left, right):
        v = np.asarray(view, dtype=np.float32)
        guide = cv2.GaussianBlur(channel_mean(v), (0, 0), 1.0)
        smooth = domain_transform(np.ascontiguousarray(v.transpose(2, 0, 1)), guide, config.sigma_s, sigma_r)
        out.append(np.clip(smooth.transpose(1, 2, 0), 0.0, 1.0))
    return out[0], out[1]
