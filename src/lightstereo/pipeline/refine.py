"""Edge-aware refinement: confident disparities spread into the unsure pixels of the same surface.

On a plain wall, or under a camera's noise, the network's matches are unsure, and its answer there
follows the image's grain in blotches. Its confidence (the matching distribution's mass around the
answer) says where: bad-2 is 14 % on pixels above 0.8 and 79 % on those below 0.4 (640x480 rooms with
2 grey levels of noise, exploration seeds). :func:`refine_disparity` replaces each unsure pixel by the
disparity that the confident pixels around it give, with weights that stop at the left image's edges,
and leaves confident pixels as they are:

    weight = confidence ** power
    mean   = F(weight * disparity) / F(weight)           # normalised convolution (Knutsson & Westin)
    smooth = mean + share * slope . (p - centroid)       # order 1 (the default); order 0: smooth = mean
    out    = a * disparity + (1 - a) * smooth,   a = clip((confidence - keep_low) / (1 - keep_low), 0, 1)

The mean alone is the disparity at the centroid of the confident support, which on a slanted surface
(a floor, a road) is not the pixel's. Order 1 fits a plane by weighted least squares within the same
kernel (ten filtered moments instead of two; the slope's normal equations with a ridge) and moves the
mean along its slope from the centroid to the pixel, scaled by ``share``, the part of the support's
disparity variance that the plane explains: a step between two surfaces that the guide did not
separate is fitted badly by a plane, so it gets little of the slope and is not extrapolated past them.

``F`` is the domain transform's recursive filter (Gastal & Oliveira, SIGGRAPH 2011): a first-order
recursion along rows and then columns, both ways, whose feedback ``exp(-sqrt(2) / sigma) ** (1 +
sigma_s / sigma_r * |dI|)`` falls at the guide's edges, repeated three times with shrinking sigmas.
OpenCV contrib's ``cv2.ximgproc`` DTFilter runs it (``DTF_RF`` mode: the same distance, feedback
and pass order), four channels a call.

With a left-right mask (``StereoPredictor(refine="lr")``, which runs the mirrored pass), the pixels
that fail the check (occluded background beside an object, most often) keep only a share of their
confidence, so that their surface's consistent pixels fill them. Across a weak image edge that
surface can be the nearer object, so the failing pixels that the network's own map hides from the
right camera then take the background on their left where it is lower (:func:`occluded_background`,
``RefineConfig.background_margin``).

The pixels whose match lies at or past the right view's left edge (disparity >= column) have
nothing to match, and on plain walls the network reads them far too far: a strip as wide as the
disparity. Before the fill, :func:`edge_strip_fill` continues their surface into it, a line per row
(a plane is one) fitted to the matched pixels on their right; they then weigh as confidence
``strip_confidence``, just below ``keep_low``, so that the fill smooths their rows together.

The defaults were chosen on exploration seeds and kept by rules on the validation sets
(research/lineage.md, "Refinement", "Following the surface's slope", "Continuing the
surface into the strip the right view does not see", "The left-right check's and the blend's
constants, after the strip" and "The background of the pixels the network's map occludes");
``lightstereo predict --refine off`` turns it off.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

__all__ = ["RefineConfig", "refine_disparity", "domain_transform", "edge_strip_fill", "occluded_background",
           "lr_consistency"]


@dataclass(frozen=True, kw_only=True)
class RefineConfig:
    """The refinement's settings, as ``predict`` runs it.

    Attributes:
        sigma_s: the fill's spatial extent, pixels of the map.
        sigma_r: the guide step (grey levels / 255, summed over channels) that counts as an edge.
        power: weight = confidence ** power.
        keep_low: the confidence from which the network's own answer is blended back in, fully at 1.
        order: 0: the weighted mean of the surface; 1: with its slope (a plane).
        ridge: ridge on the plane's slope, in units of sigma_s squared.
        lr_threshold: pixels whose left-right check fails by more than this, px, ...
        lr_floor: ... keep this share of their confidence.
        strip: the pixels whose match leaves the image take their row's line (:func:`edge_strip_fill`)
            where it is more than ``strip_above`` px above their disparity (-inf: all of them) ...
        strip_above: see ``strip``.
        strip_sigma_s: ... the line's reach, pixels to the right ...
        strip_support: ... fitted to the pixels inside the image with at least this confidence ...
        strip_confidence: ... and they then weigh as this confidence: below ``keep_low``, so that the
            plane over them smooths their rows.
        background: with a left-right mask, the occluded pixels take their background
            (:func:`occluded_background`) ...
        background_margin: ... hidden by this many pixels.
        iterations: the domain transform's iterations (``F``): 2 since the fifth speed rule
            (research/scripts/speed_rules.py; 3 before: the same scores to 0.02 points, 1.7x the filter's time).
        shrink: the fill's moments are filtered at ``1 / shrink`` of the map's size (area-averaged, the
            guide too, ``sigma_s`` scaled with it) and brought back bilinearly: a filter of a quarter of
            the pixels at 2.
    """

    sigma_s: float = 30.0
    sigma_r: float = 0.1
    power: float = 4.0
    keep_low: float = 0.95
    order: Literal[0, 1] = 1
    ridge: float = 0.05
    lr_threshold: float = 2.0
    lr_floor: float = 0.1
    strip: bool = True
    strip_above: float = -math.inf
    strip_sigma_s: float = 150.0
    strip_support: float = 0.6
    strip_confidence: float = 0.94
    background: bool = True
    background_margin: float = 2.0
    iterations: int = 2
    shrink: int = 1

    def __post_init__(self) -> None:
        if not (self.sigma_s > 0 and self.sigma_r > 0 and self.power > 0 and 0.0 <= self.keep_low < 1.0
                and self.order in (0, 1) and self.ridge > 0):
            raise ValueError(f"invalid refinement settings: sigma_s={self.sigma_s}, sigma_r={self.sigma_r}, "
                             f"power={self.power}, keep_low={self.keep_low}, order={self.order}, ridge={self.ridge}")
        if not (int(self.iterations) == self.iterations >= 1 and int(self.shrink) == self.shrink >= 1):
            raise ValueError(f"iterations and shrink must be whole numbers >= 1, got {self.iterations} and "
                             f"{self.shrink}")
        if not self.background_margin >= 0.0:
            raise ValueError(f"background_margin must be a number of pixels >= 0, got {self.background_margin}")
        if math.isnan(self.strip_above):
            raise ValueError("strip_above must be a number of pixels (or -inf: every strip pixel), got nan")


_GUIDE_BLUR = 1.0       # Gaussian sigma on the guide, so that sensor noise does not read as edges
_ITERATIONS = 3         # domain_transform's default, the denoising's; the refinement's is RefineConfig.iterations
_GROUP = 4              # channels per DTFilter call: OpenCV's most, and the fastest (2 a call take 1.6x the time)


def domain_transform(values: np.ndarray, guide: np.ndarray, sigma_s: float, sigma_r: float,
                     iterations: int = _ITERATIONS) -> np.ndarray:
    """The domain transform's recursive edge-aware filter of ``values`` ``[K, H, W]`` guided by
    ``guide`` ``[H, W]`` or ``[H, W, C]`` (floats, C <= 4, edges of size ~``sigma_r``), in float32.

    Each iteration ``i`` (of ``iterations``) runs ``y[x] = (1 - a) v[x] + a y[x - 1]`` along the rows,
    left to right from ``y[0] = v[0]`` and back, then along the columns, with ``a = exp(-sqrt(2) /
    sigma_i) ** (1 + sigma_s / sigma_r * sum_c |dI_c|)`` between neighbours and ``sigma_i = sigma_s
    sqrt(3) 2 ** (iterations - i - 1) / sqrt(4 ** iterations - 1)`` (Gastal & Oliveira's RF filter),
    as ``cv2.ximgproc``'s DTFilter in ``DTF_RF`` mode does it, with OpenCV's threads.

    Args:
        sigma_s: spatial sigma, px (at least 1: OpenCV's floor).
        sigma_r: the guide step that counts as an edge, in the guide's units.
        iterations: at least 1.

    Raises:
        ValueError: on shapes that do not match, more than 4 guide channels, or sigmas or iterations
            out of range.
    """
    v = np.ascontiguousarray(values, dtype=np.float32)
    g = np.asarray(guide, dtype=np.float32)
    g = g[..., None] if g.ndim == 2 else g
    if v.ndim != 3 or g.ndim != 3 or v.shape[1:] != g.shape[:2] or not 1 <= g.shape[2] <= 4:
        raise ValueError(f"domain_transform needs values [K, H, W] and a guide [H, W] or [H, W, C <= 4] of one "
                         f"size, got {np.shape(values)} and {np.shape(guide)}")
    if not (sigma_s >= 1.0 and sigma_r > 0.0 and iterations >= 1):
        raise ValueError(f"domain_transform needs sigma_s >= 1 px, sigma_r > 0 and iterations >= 1, got "
                         f"sigma_s={sigma_s}, sigma_r={sigma_r}, iterations={iterations}")
    # OpenCV floors sigmaColor at 0.01: the guide in units of sigma_r (sigmaColor 1) keeps every sigma_r
    # exact, since the distance reads only |dI| / sigma_r.
    dtf = cv2.ximgproc.createDTFilter(np.ascontiguousarray(g / np.float32(sigma_r)), float(sigma_s), 1.0,
                                      cv2.ximgproc.DTF_RF, int(iterations))
    out = np.empty_like(v)
    for first in range(0, v.shape[0], _GROUP):
        planes = list(v[first:first + _GROUP])
        filtered = dtf.filter(cv2.merge(planes) if len(planes) > 1 else planes[0])  # [H, W, <= 4] or [H, W]
        out[first:first + len(planes)] = np.moveaxis(filtered.reshape(*v.shape[1:], -1), -1, 0)
    return out


def _filtered(values: np.ndarray, guide: np.ndarray, sigma_s: float, sigma_r: float, iterations: int,
              shrink: int) -> np.ndarray:
    """:func:`domain_transform` of ``values`` ``[K, H, W]``, at ``1 / shrink`` of the size when ``shrink`` > 1."""
    if shrink == 1:
        return domain_transform(values, guide, sigma_s, sigma_r, iterations)
    k, h, w = values.shape
    size = (max(1, round(w / shrink)), max(1, round(h / shrink)))
    small = np.stack([cv2.resize(v, size, interpolation=cv2.INTER_AREA) for v in values])
    out = domain_transform(small, cv2.resize(guide, size, interpolation=cv2.INTER_AREA),
                           max(1.0, sigma_s / shrink), sigma_r, iterations)
    return np.stack([cv2.resize(v, (w, h), interpolation=cv2.INTER_LINEAR) for v in out])


def _fill(d0: np.ndarray, weight: np.ndarray, guide: np.ndarray, sigma_s: float, sigma_r: float, order: int,
          ridge: float, iterations: int = _ITERATIONS, shrink: int = 1) -> np.ndarray:
    """The weighted local fit of ``d0`` at every pixel: its kernel is the domain transform's (``F``),
    its weights ``weight``. ``order`` 0: the weighted mean ``F(w d) / F(w)``. ``order`` 1: that mean
    moved along the surface's slope from the support's centroid to the pixel, with the slope of the
    weighted least-squares plane (ridge ``ridge``, coordinates in units of ``sigma_s``) and scaled by
    the share of the support's variance the plane explains, so that a step between two surfaces,
    which a plane fits badly, gets little of it. Float32 ``[H, W]``."""
    # Centred values keep float32's precision through the moments.
    ref = np.float32(np.sum(weight * d0) / max(float(np.sum(weight)), 1e-12))
    dc = d0 - ref
    if order == 0:
        num, den = _filtered(np.stack([weight * dc, weight]), guide, sigma_s, sigma_r, iterations, shrink)
        return np.where(den > 1e-12, num / np.maximum(den, 1e-12), dc) + ref
    h, w = d0.shape
    x = ((np.arange(w, dtype=np.float32) - w / 2) / np.float32(sigma_s))[None, :]
    y = ((np.arange(h, dtype=np.float32) - h / 2) / np.float32(sigma_s))[:, None]
    wd = weight * dc
    m = _filtered(np.stack([weight, weight * x, weight * y, weight * x * x, weight * x * y, weight * y * y,
                            wd, wd * x, wd * y, wd * dc]), guide, sigma_s, sigma_r, iterations, shrink)
    m0 = m[0]
    empty = m0 <= 1e-12
    m = m[1:] / np.maximum(m0, 1e-12)
    mx, my, mean = m[0], m[1], m[5]
    cxx, cxy, cyy = m[2] - mx * mx + ridge, m[3] - mx * my, m[4] - my * my + ridge
    cdx, cdy = m[6] - mean * mx, m[7] - mean * my
    det = cxx * cyy - cxy * cxy  # at least ridge ** 2: the covariances are positive semi-definite
    bx = (cyy * cdx - cxy * cdy) / det
    by = (cxx * cdy - cxy * cdx) / det
    explained = np.clip((bx * cdx + by * cdy) / np.maximum(m[8] - mean * mean, 1e-6), 0.0, 1.0)
    fit = mean + explained * (bx * (x - mx) + by * (y - my))
    return np.where(empty, dc, fit) + ref


def edge_strip_fill(disparity: np.ndarray, weight: np.ndarray, guide: np.ndarray, sigma_s: float = 150.0,
                    sigma_r: float = 0.1, limit: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For the pixels whose match lies at or past the right view's left edge (disparity >= column),
    the line their row's surface follows, fitted on the pixels to their right and extrapolated.

    Nothing can be matched there, and the network reads such a strip too far on plain walls. A plane
    is a line in each row of a disparity map, so the surface the strip belongs to can be continued
    from where it is matched: a weighted least-squares line over the pixels to the right, their
    weights ``weight`` (the strip's own count for nothing) times a decay of ``exp(-1 / sigma_s)`` per pixel
    that falls at the guide's edges as the domain transform's does (``1 + sigma_s / sigma_r * |dI|``),
    computed in one right-to-left sweep of running sums. The line is clamped to at least the column
    (the match must leave the image) and to at most ``limit``; its slope is taken only over a support
    wider than 2 px (else its mean).

    Args:
        disparity: ``[H, W]`` float disparities (finite).
        weight: ``[H, W]`` weights of the pixels the lines are fitted to.
        guide: ``[H, W]`` or ``[H, W, C]`` floats in [0, 1] (the refinement's blurred guide).

    Returns:
        ``(fill, strip)``: float32 ``[H, W]`` (the disparity where no line was found or outside the
        strip) and the bool mask of the strip.
    """
    d = np.asarray(disparity, dtype=np.float64)
    h, w = d.shape
    x = np.arange(w, dtype=np.float64)[None, :]
    strip = d >= x
    fill = d.copy()
    has_strip = strip.any(axis=0)
    cols = np.nonzero(has_strip)[0]
    if cols.size == 0:
        return fill.astype(np.float32), strip
    g = guide if guide.ndim == 3 else guide[..., None]
    # Support beyond 6 sigma_s from the strip weighs under 0.25 %: the sweep starts there.
    start = min(w - 1, int(cols[-1]) + int(math.ceil(6 * sigma_s)))
    a = math.exp(-1.0 / sigma_s)
    wt = np.where(strip, 0.0, np.asarray(weight, dtype=np.float64))
    # The decay from each column to the next, all columns at once: column c's links c to c + 1.
    g = g[:, :start + 1].astype(np.float64)
    step = np.abs(g[:, 1:, 0] - g[:, :-1, 0])  # the channels summed one by one: a sum over a last axis
    for k in range(1, g.shape[2]):            # of 3 is numpy's slowest reduction (8x the time)
        step += np.abs(g[:, 1:, k] - g[:, :-1, k])
    decay = (a ** (1.0 + sigma_s / sigma_r * step)).T.copy()
    # The columns as rows (contiguous), and the five running sums as the rows of one array, updated in
    # place: a few array operations a column (the same arithmetic, in the same order, as written out).
    # Its rows are s0, s2, s1, s4, s3 (sums of w, w d, w u, w u d, w u^2; u: pixels to the right), so that
    # s1 += s0 and s4 += s2 are one operation, and so are the two sums that take the column's pixels.
    added = np.empty((start + 1, 2, h))
    added[:, 0], added[:, 1] = wt[:, :start + 1].T, (wt * d)[:, :start + 1].T
    sums = np.zeros((5, h))
    s0, s1, s3 = sums[0], sums[2], sums[4]
    twice = np.empty(h)
    kept = np.empty((cols.size, 5, h))  # the sums at each strip column, the lines fitted after the sweep
    at = cols.size
    for col in range(start, -1, -1):
        if col < start:  # one pixel further right: u + 1, and the decay to this column
            np.multiply(s1, 2, out=twice)
            s3 += twice
            s3 += s0
            sums[2:4] += sums[0:2]
            sums *= decay[col]
        sums[0:2] += added[col]
        if has_strip[col]:
            at -= 1
            kept[at] = sums
    # Each strip column's line, every row at once (the rows outside the strip or without support dropped).
    n, sd, su, sud, suu = (kept[:, j] for j in range(5))  # [strip columns, H]
    rows = strip[:, cols].T & (n > 1e-6)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean, mu = sd / n, su / n
        var, cov = suu / n - mu * mu, sud / n - mu * mean
        slope = np.where(var > 4.0, cov / np.maximum(var, 1e-12), 0.0)
        line = mean - slope * mu
    fill[:, cols] = np.where(rows, line, fill[:, cols].T).T
    fill = np.where(strip, np.maximum(fill, x), d)
    if limit is not None:
        fill = np.where(strip, np.minimum(fill, limit), fill)
    return fill.astype(np.float32), strip


def occluded_background(refined: np.ndarray, disparity: np.ndarray, consistent: np.ndarray,
                        margin: float) -> np.ndarray:
    """``refined`` with the pixels that the network's own map occludes lowered to their background.

    A left pixel at column ``x`` with disparity ``d`` matches the right view's column ``x - d``; if a
    pixel to its right matches at ``x - d - margin`` or further left, it is nearer and hides this
    one from the right camera. Such a pixel that also fails the left-right check (``consistent``
    False) is background beside an object, and the surface it belongs to continues on its left:
    it takes the refined value of the nearest pixel to its left in the row that is not flagged, where
    that is lower than its own (the fill, which spreads a surface's consistent pixels into it, can
    carry the nearer object's disparity across a weak image edge). A flagged pixel with no unflagged
    pixel to its left keeps its value.

    Args:
        refined: ``[H, W]`` the refined disparity.
        disparity: ``[H, W]`` the network's disparity that the left-right check was run on (finite).
        consistent: bool ``[H, W]``, True where the left-right check passes.
        margin: pixels by which the nearer pixel's match must lie left of this one's.

    Returns:
        float32 ``[H, W]``.
    """
    d = np.asarray(disparity, dtype=np.float64)
    r = np.asarray(refined, dtype=np.float32)
    h, w = d.shape
    cols = np.arange(w)[None, :]
    match = cols - d
    # The leftmost match of the pixels strictly to the right of each pixel (inf at the last column).
    right_min = np.minimum.accumulate(match[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate([right_min[:, 1:], np.full((h, 1), np.inf)], axis=1)
    flagged = ~np.asarray(consistent, dtype=bool) & (right_min <= match - margin)
    last = np.maximum.accumulate(np.where(flagged, -1, cols), axis=1)  # nearest unflagged column at or left
    background = np.take_along_axis(r, np.maximum(last, 0), axis=1)
    return np.where(flagged & (last >= 0), np.minimum(r, background), r).astype(np.float32)


def refine_disparity(disparity: np.ndarray, confidence: np.ndarray, image: np.ndarray,
                     consistent: np.ndarray | None = None, *, limit: float | None = None,
                     config: RefineConfig = RefineConfig()) -> np.ndarray:
    """Refine ``disparity`` ``[H, W]`` with its ``confidence`` ``[H, W]`` (in [0, 1]) within the edges of
    ``image`` (the left view, ``[H, W]`` or ``[H, W, C]``, integers over their type's range or floats in
    [0, 1]), as the module says, with the settings of ``config``.

    Args:
        consistent: bool ``[H, W]``, the pixels that pass a left-right check; the others keep
            ``config.lr_floor`` of their confidence, and with ``config.background`` the occluded ones
            take their background (:func:`occluded_background`). None: no check.
        limit: the most a strip pixel's line may say (the network's range), px; None: no limit.

    Returns:
        float32 ``[H, W]``; pixels whose disparity is not finite stay as they are and weigh nothing.
    """
    d = np.asarray(disparity, dtype=np.float32)
    c = np.asarray(confidence, dtype=np.float32)
    img = np.asarray(image)
    mask = None if consistent is None else np.asarray(consistent, dtype=bool)
    if d.ndim != 2 or c.shape != d.shape or img.shape[:2] != d.shape or (mask is not None and mask.shape != d.shape):
        raise ValueError(f"refine_disparity needs a disparity, a confidence, an image (and a left-right mask) of one "
                         f"size, got {d.shape}, {c.shape}, {img.shape[:2]}"
                         + ("" if mask is None else f" and {mask.shape}"))
    power = config.power
    if mask is not None:
        c = np.where(mask, c, c * np.float32(config.lr_floor))
    full = float(np.iinfo(img.dtype).max) if np.issubdtype(img.dtype, np.integer) else 1.0
    guide = img.astype(np.float32) / np.float32(full)
    if _GUIDE_BLUR:
        guide = cv2.GaussianBlur(guide, (0, 0), _GUIDE_BLUR)
    finite = np.isfinite(d)
    d0 = np.where(finite, d, np.float32(0.0))
    if config.strip:
        support = np.where(finite & (c >= config.strip_support), np.clip(c, 1e-3, 1.0) ** np.float32(power), 0.0)
        fill, strip = edge_strip_fill(d0, support, guide, sigma_s=config.strip_sigma_s, sigma_r=config.sigma_r,
                                      limit=limit)
        take = strip & finite & (fill > d0 + np.float32(config.strip_above))
        d0 = np.where(take, fill, d0)
        c = np.where(take, np.float32(config.strip_confidence), c)
    weight = np.where(finite, np.clip(np.nan_to_num(c), 1e-3, 1.0), np.float32(0.0)) ** np.float32(power)
    smooth = _fill(d0, weight, guide, config.sigma_s, config.sigma_r, config.order, config.ridge,
                   int(config.iterations), int(config.shrink))
    a = np.clip((c.astype(np.float64) - config.keep_low) / (1.0 - config.keep_low), 0.0, 1.0)  # exactly 1 at confidence 1
    out = (a * d0 + (1.0 - a) * smooth).astype(np.float32)
    if config.background and mask is not None:
        out = occluded_background(out, np.where(finite, d, np.float32(0.0)), mask & finite, config.background_margin)
    return np.where(finite, out, d).astype(np.float32)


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
