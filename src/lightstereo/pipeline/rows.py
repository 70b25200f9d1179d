"""How well a rectified pair's rows line up: the vertical offset between the views, from tracked corners.

A stereo network matches along rows. Off by a pixel, the shipped weights lose much of their accuracy
(see the model card: D1 5.8 -> 15.0 % on KITTI-geometry renders), and ``auto`` upsampling doubles
what the network sees. Rigs calibrated by hand, or cheap cameras whose calibration has drifted, are
often off by that much, mostly as a constant offset, sometimes with a residual rotation that tilts
the rows across the image. :func:`row_offset` measures both without any network: corners of the left
view tracked into the right one (pyramidal Lucas-Kanade, checked back to where they started), the
median of their vertical displacement, and the line that displacement follows across the columns
(its change from the left edge to the right edge: the tilt). Weak corners are kept (a plain room has
few strong ones); the check back and the median reject the tracks that slip. Some slip together:
corners on a long, shallow edge (a ceiling's, a shelf's, the contours of a dark frame's few grey
levels) slide along it, and if they are most of the tracks the median is a whole pixel off on a
pair whose rows line up. :func:`checked_correction` is what ``lightstereo predict --rows fix``
applies: :func:`row_correction` and :func:`tilt_correction`, kept only when the views moved by them
match better along rows than the views as they came (:func:`match_ratios`: a semi-global
matcher's residual, which a slide along an edge does not fool); with no estimate from the corners,
the shift is searched for in the pixels (:func:`searched_shift`). :func:`shift_rows` applies them.

    off = row_offset(left, right)          # None when too few corners track
    shift, tilt = checked_correction(left, right, off)
    right = shift_rows(right, shift, tilt=tilt)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .sgbm import matcher_pool

MIN_TRACKS = 30          # fewer tracked corners than this: no estimate
MAX_DY = 8.0             # a track further off vertically is a wrong one, not a rectification error
MAX_SPREAD = 1.0         # px: tracks that disagree more than this (median absolute deviation) are no estimate
WARN_DY = 0.5            # px: `predict --rows check` warns from here on
FIX_DY = 0.25            # px: `predict --rows fix` leaves smaller offsets alone ...
FIX_SIGMAS = 3.0         # ... and those within this many standard errors of 0
TILT_ROUNDS = 3          # fits of the tilt's line, each on the tracks near the one before
TILT_SIGMAS = 6.0        # `--rows fix` takes out tilts this many standard errors clear of 0: the tracks'
#                          errors are correlated along surfaces, so the line's standard error is optimistic
CORNER_QUALITY = 0.001   # of the strongest corner's response: plain rooms have few strong corners
CHECK_WIDTH = 1280       # px: wider pairs are checked at a whole fraction of their size
CHECK_THREADS = 2        # matchings at once (each holds a cost volume of the pair)
SLIDE_GAIN = 0.9         # a shift a pixel off the tracks' replaces theirs when it matches this much better
CHECK_BLUR = 1.0         # px: the Gaussian both views are smoothed by before their residual is taken
SEARCH_SHIFTS = (-2.0, -1.5, -1.0, -0.5, 0.5, 1.0, 1.5, 2.0)  # px: tried when the tracks give no estimate ...
SEARCH_GAIN = 0.85       # ... and the best kept only when it matches this much better than the pair as it came


@dataclass(frozen=True)
class RowOffset:
    dy: float        # right-view row minus left-view row of the same point, px: the median over tracks, or
    #                  the tilt's line at the centre column when the tilt is one to take out
    tracks: int      # corners that tracked both ways
    spread: float    # median absolute deviation of the tracks' offsets, px
    stderr: float = 0.0  # standard error of ``dy``, px (from ``spread`` and ``tracks``)
    tilt: float = 0.0    # the offset's change from the left edge to the right edge, px (the line fitted
    #                      to the tracks' offsets against their right-view columns)
    tilt_stderr: float = 0.0  # standard error of ``tilt``, px
    disparity: float = 0.0    # the tracks' horizontal disparity, px: their 98th percentile (how far a
    #                           matcher must look along the rows)


def _grey8(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.dtype == np.uint16:  # straight to 8 bits: a dark 16-bit frame is not a float in [0, 1]
        img = np.rint(img / 257.0).astype(np.uint8)
    if img.dtype != np.uint8:
        img = np.clip(np.rint(img.astype(np.float32) * (255.0 if img.max() <= 1.0 else 1.0)), 0, 255).astype(np.uint8)
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(img)


def _exposure_matched(grey: np.ndarray, to: np.ndarray) -> np.ndarray:
    """``grey`` (uint8) brought to the median and 5th-95th percentile range of ``to``."""
    p5, p50, p95 = np.percentile(grey, (5, 50, 95))
    q5, q50, q95 = np.percentile(to, (5, 50, 95))
    gain = (q95 - q5) / max(p95 - p5, 1.0)
    return np.clip(np.rint((grey.astype(np.float32) - p50) * gain + q50), 0, 255).astype(np.uint8)


def _corners(grey: np.ndarray, max_corners: int = 800) -> np.ndarray | None:
    """Corners of ``grey`` (uint8) to track, weak ones included."""
    return cv2.goodFeaturesToTrack(grey, max_corners, CORNER_QUALITY, 5, blockSize=5)


def _tracked_dy(gl: np.ndarray, gr: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The right-view columns, the vertical displacements and the disparities of the corners ``pts``
    of ``gl`` that track into ``gr`` and back (the right view's columns: a tilt moves the right view's
    rows by its own)."""
    lk = dict(winSize=(21, 21), maxLevel=5, criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
    fwd, st1, _ = cv2.calcOpticalFlowPyrLK(gl, gr, pts, None, **lk)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(gr, gl, fwd, None, **lk)
    moved = (fwd - pts)[:, 0]
    ok = ((st1[:, 0] == 1) & (st2[:, 0] == 1) & (np.linalg.norm((back - pts)[:, 0], axis=1) < 0.5)
          & (np.abs(moved[:, 1]) < MAX_DY) & (moved[:, 0] <= 1.0))  # a match lies left of its point, or on it
    return fwd[ok, 0, 0], moved[ok, 1], -moved[ok, 0]


def row_offset(left: np.ndarray, right: np.ndarray, max_corners: int = 800) -> RowOffset | None:
    """The vertical offset of ``right`` against ``left`` (arrays, RGB or grey; uint8, uint16, or float in
    [0, 1] or [0, 255]).

    The views of a real rig often differ in exposure, and Lucas-Kanade assumes the same brightness in
    both: the corners are tracked into the right view as it is and into the right view brought to
    the left's brightness and contrast, and the run where more of them track both ways is used
    (views that differ only in content keep theirs: requantising costs plain walls their faint texture).

    The tilt is the slope of a least-squares line through the tracks' offsets against their right-view
    columns, times the width (fitted to those within ``3 * 1.4826 * spread`` of the median, at least
    0.1 px, then ``TILT_ROUNDS - 1`` times more to those within 2.5 sigma of the line before). When
    :func:`tilt_correction` would take it out, ``dy`` is where that line crosses the centre column;
    otherwise the median. With the tracks on one side of the image only, or too few to fit, the tilt
    is 0 with an infinite standard error.

    Returns None when fewer than ``MIN_TRACKS`` corners track there and back, or when they disagree
    by more than ``MAX_SPREAD`` px (a pair that is not rectified at all, or too plain to tell).
    """
    gl, gr = _grey8(left), _grey8(right)
    if gl.shape != gr.shape:
        raise ValueError(f"left and right differ in size: {gl.shape[1]}x{gl.shape[0]} and {gr.shape[1]}x{gr.shape[0]}")
    pts = _corners(gl, max_corners)
    if pts is None or len(pts) < MIN_TRACKS:
        return None
    x, dy, disp = max((_tracked_dy(gl, g, pts) for g in (gr, _exposure_matched(gr, gl))), key=lambda t: len(t[1]))
    if dy.size < MIN_TRACKS:
        return None
    med = float(np.median(dy))
    spread = float(np.median(np.abs(dy - med)))
    if spread > MAX_SPREAD:
        return None
    # The median's standard error: 1.4826 MAD estimates sigma; the median is 1.25x noisier than a mean.
    stderr = 1.25 * 1.4826 * spread / np.sqrt(dy.size)
    tilt, tilt_stderr, centre = _tilt(x / max(gl.shape[1] - 1, 1) - 0.5, dy, med, spread)
    return RowOffset(centre if _real_tilt(tilt, tilt_stderr) else med, int(dy.size), spread, float(stderr), tilt,
                     tilt_stderr, float(np.percentile(disp, 98)))


def _tilt(u: np.ndarray, dy: np.ndarray, med: float, spread: float) -> tuple[float, float, float]:
    """The line ``dy = centre + tilt * u`` through the tracks near the median (``u``: the column as a
    share of the width, -0.5 to 0.5): ``(tilt, its standard error, centre)``; ``(0, inf, med)``
    when it cannot be fitted."""
    u, dy = u.astype(np.float64), dy.astype(np.float64)
    keep = np.abs(dy - med) <= max(3.0 * 1.4826 * spread, 0.1)
    fit = (0.0, math.inf, med)
    for _ in range(TILT_ROUNDS):  # least squares, then refitted on the tracks near the line
        uk, dk = u[keep], dy[keep]
        su = float(np.sum((uk - uk.mean()) ** 2)) if uk.size else 0.0
        if uk.size < MIN_TRACKS or su < uk.size * 0.01:  # columns' variance under 0.01 (a third of the width): no slope
            break
        tilt = float(np.sum((uk - uk.mean()) * (dk - dk.mean())) / su)
        centre = float(dk.mean() - tilt * uk.mean())
        residual = dy - centre - tilt * u
        sigma = 1.4826 * float(np.median(np.abs(residual[keep])))
        fit = (tilt, sigma / math.sqrt(su), centre)
        keep = np.abs(residual) <= max(2.5 * sigma, 0.05)
    return fit


def row_correction(offset: RowOffset | None) -> float:
    """The vertical shift that undoes ``offset`` (for :func:`shift_rows`), or 0.0 when there is no
    estimate, or it is under ``FIX_DY``, or it is within ``FIX_SIGMAS`` standard errors of zero."""
    if offset is None or abs(offset.dy) <= FIX_DY or abs(offset.dy) <= FIX_SIGMAS * offset.stderr:
        return 0.0
    return -offset.dy


def tilt_correction(offset: RowOffset | None) -> float:
    """The tilt that undoes ``offset``'s (for :func:`shift_rows`), or 0.0 when there is no estimate, or
    the edges are off the centre by no more than ``FIX_DY``, or it is within ``TILT_SIGMAS`` standard
    errors of zero."""
    return -offset.tilt if offset is not None and _real_tilt(offset.tilt, offset.tilt_stderr) else 0.0


def checked_correction(left: np.ndarray, right: np.ndarray, offset: RowOffset | None) -> tuple[float, float]:
    """``(shift, tilt)`` for :func:`shift_rows`: :func:`row_correction` and :func:`tilt_correction` of
    ``offset``, checked against the pixels (:func:`match_ratios`), or ``(0.0, 0.0)``.

    The correction is applied only when the views moved by it match better along rows than the views
    as they came: corners that slide together along a shallow edge give an offset the pixels refuse.
    With a tilt, the shift alone is tried too and the better of the two kept (tracks that scatter can
    fit a tilt that is not there). The shift is also tried a pixel either side: when the tracks'
    slide rides on a real offset, one of those matches clearly better (a ratio under
    ``SLIDE_GAIN`` times the tracks' own), and the shift is then refined between its neighbours half
    a pixel away (the vertex of the parabola through the three). Costs a semi-global matching per
    candidate (four, six with a tilt) and one of the pair as it came, run only when there is a
    correction to check. With no estimate (``offset`` None: too few corners track, or they disagree),
    the shift is searched for in the pixels alone (:func:`searched_shift`)."""
    if offset is None:
        return searched_shift(left, right), 0.0
    shift, tilt = row_correction(offset), tilt_correction(offset)
    if not (shift or tilt):
        return 0.0, 0.0
    tried = [(shift, tilt), (shift, 0.0)] if shift and tilt else [(shift, tilt)]
    tried += [(s + step, t) for s, t in tried for step in (-1.0, 1.0)]
    ratios = match_ratios(left, right, tried, offset.disparity)
    if np.isnan(ratios).all():
        return shift, tilt  # nothing matched: the tracks' word
    ratios = [math.inf if math.isnan(r) else r for r in ratios]
    own = int(np.argmin(ratios[:len(tried) // 3]))      # the tracks' shift, with or without the tilt
    best = int(np.argmin(ratios))
    if ratios[best] >= SLIDE_GAIN * ratios[own]:
        best = own
    elif best >= len(tried) // 3:                       # a pixel off the tracks' shift: refine it
        s, t = tried[best]
        below, above = match_ratios(left, right, [(s - 0.5, t), (s + 0.5, t)], offset.disparity)
        s += _vertex(below, ratios[best], above, 0.5)
        tried[best] = (s if abs(s) > FIX_DY else 0.0, t)  # back near 0: the tracks' offset was all slide
    return tried[best] if ratios[best] < 1.0 else (0.0, 0.0)


def searched_shift(left: np.ndarray, right: np.ndarray) -> float:
    """The vertical shift for :func:`shift_rows` found from the pixels alone, for a pair whose corners
    give no estimate (:func:`row_offset` None), or 0.0.

    Each of ``SEARCH_SHIFTS`` is tried (:func:`match_ratios`, the matcher searching a fifth of the
    width and more); the best is kept only when it matches under ``SEARCH_GAIN`` times as badly as the
    pair as it came (a stricter bar than a tracked offset's 1: nothing else vouches for it; on noisy
    plain rooms the ratios of every shift stay within a few percent of 1), then refined to the vertex
    of the parabola through it and its neighbours half a pixel away (the pair as it came at 0). Nine
    semi-global matchings, two at a time: about 0.45 s at 640x480 on two CPU cores, run only for
    pairs with no estimate."""
    ratios = match_ratios(left, right, [(s, 0.0) for s in SEARCH_SHIFTS], _grey8(left).shape[1] / 10)
    curve = dict(zip(SEARCH_SHIFTS, (math.inf if math.isnan(r) else r for r in ratios)))
    best = min(curve, key=curve.get)
    if not curve[best] < SEARCH_GAIN:
        return 0.0
    curve[0.0] = 1.0
    shift = best + _vertex(curve.get(best - 0.5, math.inf), curve[best], curve.get(best + 0.5, math.inf), 0.25)
    return shift if abs(shift) > FIX_DY else 0.0


def _vertex(below: float, mid: float, above: float, limit: float) -> float:
    """Where the parabola through three ratios half a pixel apart bottoms out, px from the middle one,
    clipped to ``limit``; 0.0 when it does not bend up."""
    bend = below - 2.0 * mid + above
    return float(np.clip(0.25 * (below - above) / bend, -limit, limit)) if math.isfinite(bend) and bend > 0 else 0.0


def match_ratio(left: np.ndarray, right: np.ndarray, shift: float, tilt: float = 0.0,
                max_disparity: float = 64.0) -> float:
    """How well the views match along rows with ``right`` moved by ``shift`` and ``tilt``
    (:func:`shift_rows`), against as they came: under 1, the moved views match better. See
    :func:`match_ratios`."""
    return match_ratios(left, right, [(shift, tilt)], max_disparity)[0]


def match_ratios(left: np.ndarray, right: np.ndarray, corrections: list[tuple[float, float]],
                 max_disparity: float = 64.0) -> list[float]:
    """:func:`match_ratio` for each ``(shift, tilt)`` of ``corrections``, the pair as it came matched once.

    Each pair, moved and not, is matched by OpenCV's semi-global matcher, and each is warped by its
    own disparities onto the left view; the measure is the mean absolute difference from the left
    view of the moved pair's warp over the unmoved one's, taken where the matcher finds a disparity
    in both. Both views are first smoothed by a Gaussian of ``CHECK_BLUR`` px (moving a view
    resamples it, and smoothing both keeps that from reading as a better match on noisy frames), and
    both warps are brought to the left view's exposure by one gain (the views of a rig often differ
    in exposure). A slide along an edge that the tracks mistook for an offset moves the pixels off
    their matches everywhere else. The matcher searches twice ``max_disparity`` and at least a fifth
    of the width (corners track best on far texture: the nearest surfaces are often plain), up to
    256 px. Pairs wider than ``CHECK_WIDTH`` are checked shrunk by a whole factor, the shifts and the
    tilts with them. NaN where the matcher finds too few disparities to compare. The matchings run
    ``CHECK_THREADS`` at a time."""
    gl, gr = _grey8(left), _grey8(right)
    k = -(-gl.shape[1] // CHECK_WIDTH)
    if k > 1:
        size = (gl.shape[1] // k, gl.shape[0] // k)
        gl, gr = (cv2.resize(g, size, interpolation=cv2.INTER_AREA) for g in (gl, gr))
    moved = [shift_rows(gr, shift / k, tilt=tilt / k) for shift, tilt in corrections]
    d0, *matched = matcher_pool("rows", CHECK_THREADS).map(lambda g: _sgbm(gl, g, max_disparity / k), [gr, *moved])
    fl, fr = (cv2.GaussianBlur(g.astype(np.float32), (0, 0), CHECK_BLUR) for g in (gl, gr))
    w0 = _warped(fr, d0)
    ratios = []
    for (shift, tilt), d1 in zip(corrections, matched):
        both = (d0 >= 0) & (d1 >= 0)
        if both.sum() < max(100, both.size // 100):
            ratios.append(math.nan)
            continue
        a, b = w0[both], _warped(shift_rows(fr, shift / k, tilt=tilt / k), d1)[both]
        ref = fl[both]
        p5, p50, p95 = np.percentile(np.concatenate([a, b]), (5, 50, 95))
        q5, q50, q95 = np.percentile(ref, (5, 50, 95))
        gain = (q95 - q5) / max(p95 - p5, 1e-3)
        r0 = float(np.mean(np.abs(ref - ((a - p50) * gain + q50))))
        r1 = float(np.mean(np.abs(ref - ((b - p50) * gain + q50))))
        ratios.append(r1 / r0 if r0 > 0 else math.nan)
    return ratios


def _sgbm(gl: np.ndarray, gr: np.ndarray, max_disparity: float) -> np.ndarray:
    """Semi-global disparity (:class:`lightstereo.sgbm.SGBM`) of the grey uint8 views, px; negative
    where it finds none. Grey penalties, five directions, derivatives capped at 15 and no speckle
    filter: with the baseline's colour settings (3-way, cap 63, speckles removed) the check refuses
    more true corrections (room_vga_dy1 with ``--rows fix`` 16.32 against 15.98 %, driving_kitti_24_dy1
    D1 6.75 against 5.83 %)."""
    from .sgbm import SGBM

    nd = int(min(256, max(2.0 * max_disparity + 16, gl.shape[1] / 5, 32)))
    disp = SGBM(max_disp=nd, channels=1, mode="sgbm", speckle_window_size=0, pre_filter_cap=15)(gl, gr)
    return np.nan_to_num(disp, nan=-1.0)


def _warped(fr: np.ndarray, disp: np.ndarray) -> np.ndarray:
    """``fr`` sampled at each left-view pixel's match: ``disp`` px to its left, same row."""
    h, w = fr.shape
    xs = np.arange(w, dtype=np.float32)[None] - disp
    ys = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    return cv2.remap(fr, np.ascontiguousarray(xs), np.ascontiguousarray(ys), cv2.INTER_LINEAR)


def _real_tilt(tilt: float, stderr: float) -> bool:
    return abs(tilt) / 2 > FIX_DY and abs(tilt) > TILT_SIGMAS * stderr


def shift_rows(img: np.ndarray, dy: float, nearest: bool = False, tilt: float = 0.0,
               fill: float | None = None) -> np.ndarray:
    """``img`` moved down by ``dy`` pixels (negative: up), bilinear (``nearest``: nearest row, for
    maps such as disparity), edges repeated (``fill``: the rows moved in take that value instead);
    same dtype. With ``tilt``, column ``x`` of a ``w``-wide image moves by
    ``dy + tilt * (x / (w - 1) - 1/2)``: the rows tilt by ``tilt`` from the left edge to the right,
    the centre column moves by ``dy``."""
    h, w = img.shape[:2]
    m = np.array([[1, 0, 0], [tilt / max(w - 1, 1), 1, dy - tilt / 2]], np.float32)
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    border = dict(borderMode=cv2.BORDER_REPLICATE) if fill is None else dict(borderMode=cv2.BORDER_CONSTANT,
                                                                             borderValue=fill)
    return cv2.warpAffine(np.ascontiguousarray(img), m, (w, h), flags=flags, **border)
