"""Fusing the network's disparity with semi-global matching's, pixel by pixel.

The network and OpenCV's semi-global block matching fail in different places. Where SGBM answers at
all (its uniqueness and left-right checks pass), it is accurate on texture however large the disparity,
and on a denoised plain surface it does not match the leftover noise; the network answers everywhere
but, trained on synthetic scenes only, reads the top of its range low, confuses objects in dense clutter
and follows noise on plain walls. On the exploration renders of the validation sets' kinds, taking SGBM
at the pixels where it is closer to the truth would take their mean error from 19.8 to 11.7 points.

:func:`sgbm_taken` decides per pixel with a logistic model of what both matchers say there
(:data:`FUSE_FEATURES`): the network's confidence and left-right consistency, how far SGBM's answer is
from the network's, both answers, the image's texture, how rough SGBM's map is around the pixel and how
much of its neighbourhood SGBM answered, how far the refinement moved the pixel, the noise the pair was
smoothed for, whether the pixel's match leaves the right view, and how strongly SGBM's answers in the
pair cluster on multiples of 8 px (:func:`grid_lock`). That last one is the mark of JPEG: both views
carry the codec's 8x8 block edges in the same image columns, so at a disparity that is a multiple of 8
the block edges of the two views coincide, and on plain surfaces SGBM matches them instead of the
scene. The model was fitted by ``research/scripts/fit_fusion.py`` on exploration renders (no
validation set, no real pair) to tell the pixels where SGBM is right and the network wrong from those
where it is the other way round; its constants are below.

:func:`fuse_planes` is what ``predict`` runs with the package's ``synthetic`` weights, whose errors the
model was fitted to (``fuse="auto"``): SGBM's chosen answers pasted, or used as seeds of a second
refinement on denoised and JPEG-locked pairs, then each region between the left view's edges refitted
as the plane of SGBM's answers in it. Its settings are :class:`FuseConfig`'s; what it reads of the pair,
:class:`FusionInputs`. How it was chosen over pasting alone and seeds alone (modes since removed):
research/lineage.md, "Fusing semi-global matching where it is right" and its sequels.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from .refine import RefineConfig, refine_disparity
from .sgbm import SGBM, SGBMConfig

# The per-pixel features, in the order of the model's weights (fusion_features).
FUSE_FEATURES = ("confidence", "consistent", "difference", "distance", "network", "sgbm", "texture",
                 "roughness", "refined_by", "noise", "leaves", "answered", "grid_lock", "on_grid")
# The logistic model, fitted by scripts/fit_fusion.py: features are standardised by FUSE_MEAN and
# FUSE_SCALE, and SGBM is taken where FUSE_WEIGHTS . z + FUSE_BIAS > 0.
FUSE_MEAN = np.array([
    0.711257, 0.507967, -0.0597997, 1.13265, 0.289872, 0.302644, 1.58741, 0.215649, 1.88262, 0.346616,
    0.202474, 0.900891, 0.440081, 0.136372])
FUSE_SCALE = np.array([
    0.169212, 0.499938, 1.68116, 1.24377, 0.196062, 0.243286, 1.2071, 1.06688, 2.15286, 0.639089, 0.401844,
    0.15917, 0.629598, 0.463671])
FUSE_WEIGHTS = np.array([
    -0.565038, -0.120936, 1.00519, -1.13918, 1.15687, -0.832566, 0.605709, -0.0200379, 0.317291, -0.0547993,
    -1.09005, 0.673861, -0.400609, -0.182542])
FUSE_BIAS = -0.0591154

_CLIP_DIFF = 32.0  # px: SGBM's answer further from the network's than this counts as this far
_CLIP_PX = 8.0  # px: roughness and the refinement's move are counted up to this
GRID_PERIOD = 8  # px: JPEG's block size
_ON_GRID = 0.19  # px: an answer this close to a whole number of pixels counts as on it (SGBM's step is 1/16)
_MAX_LOCK = 3.0  # grid_lock is counted up to this (e^3: twenty times as many answers on the grid)


def sgbm_views(left: np.ndarray, right: np.ndarray, max_disp: int) -> np.ndarray:
    """SGBM's disparity of a pair of float RGB views in [0, 1] (``[H, W, 3]``), as the fusion uses it:
    OpenCV's 3-way SGBM on the colour views with the package's settings (:class:`lightstereo.sgbm.SGBM`),
    searched to ``max_disp`` (rounded up to a multiple of 16), the left edge padded so that its columns
    get a search range too. NaN where SGBM gives no answer."""
    def u8(view: np.ndarray) -> np.ndarray:
        return np.rint(np.clip(view, 0.0, 1.0) * 255.0).astype(np.uint8)

    return SGBM(SGBMConfig(max_disp=int(max_disp), pad_left=True))(u8(left), u8(right))


def grid_lock(sgbm: np.ndarray, period: int = GRID_PERIOD) -> float:
    """How strongly SGBM's answers in a map cluster on multiples of ``period`` px: the log of the ratio of
    its answers within 0.19 px of a multiple of ``period`` to the mean count within 0.19 px of each other
    whole pixel in the period, clipped to [0, 3]. About 0 on a pair whose disparities fall where the scene
    puts them; on clean rooms through JPEG at quality 85 (exploration renders) the ratio is 2-24, its
    median 7-8.

    Args:
        sgbm: ``[H, W]`` SGBM's disparity, NaN where it gives none.
        period: the grid, px.
    """
    answers = sgbm[np.isfinite(sgbm)]
    phase = np.mod(answers, period)
    whole = np.rint(phase)
    near = np.abs(phase - whole) < _ON_GRID
    counts = np.bincount(np.mod(whole[near].astype(np.int64), period), minlength=period)
    ratio = (counts[0] + 1.0) / (counts[1:].mean() + 1.0)
    return float(np.clip(np.log(ratio), 0.0, _MAX_LOCK))


def fusion_features(disparity: np.ndarray, network: np.ndarray, confidence: np.ndarray, consistent: np.ndarray,
                    sgbm: np.ndarray, left: np.ndarray, noise: float, max_disp: float,
                    lock: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The model's features at every pixel.

    Args:
        disparity: ``[H, W]`` the disparity to fuse (the refined one, or the network's).
        network: ``[H, W]`` the network's own disparity, before any refinement.
        confidence: ``[H, W]`` the network's confidence in [0, 1].
        consistent: ``[H, W]`` bool, the network's left-right check (:func:`lightstereo.pipeline.refine.lr_consistency`).
        sgbm: ``[H, W]`` SGBM's disparity, NaN where it gives none (:func:`sgbm_views`).
        left: ``[H, W, 3]`` the left view matched (float RGB in [0, 1], denoised if the pair was).
        noise: the grey levels the pair was smoothed for (0: not smoothed).
        max_disp: the network's disparity range, px (answers are counted as fractions of it).
        lock: ``grid_lock(sgbm)``, when the caller has it already.

    Returns:
        ``[H, W, len(FUSE_FEATURES)]`` float32 features, and ``[H, W]`` bool: where SGBM answered.
    """
    import cv2

    answered = np.isfinite(sgbm)
    sg = np.where(answered, sgbm, 0.0).astype(np.float32)
    disparity = disparity.astype(np.float32)
    grey = cv2.cvtColor(np.ascontiguousarray(left, dtype=np.float32) * 255.0, cv2.COLOR_RGB2GRAY)
    gradient = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3))
    texture = np.log1p(cv2.blur(gradient, (7, 7)))
    roughness = np.minimum(np.abs(sg - cv2.medianBlur(sg, 5)), _CLIP_PX)
    difference = np.clip(sg - disparity, -_CLIP_DIFF, _CLIP_DIFF) / 8.0
    columns = np.arange(disparity.shape[1], dtype=np.float32)[None, :]
    lock = grid_lock(sgbm) if lock is None else lock
    on_grid = answered & (np.abs(sg - GRID_PERIOD * np.rint(sg / GRID_PERIOD)) < _ON_GRID)
    features = np.stack([
        confidence.astype(np.float32),
        consistent.astype(np.float32),
        difference,
        np.abs(difference),
        disparity / float(max_disp),
        sg / float(max_disp),
        texture,
        roughness,
        np.minimum(np.abs(network.astype(np.float32) - disparity), _CLIP_PX),
        np.full(disparity.shape, float(noise), dtype=np.float32),
        (columns - disparity < 0).astype(np.float32),
        cv2.blur(answered.astype(np.float32), (9, 9)),
        np.full(disparity.shape, lock, dtype=np.float32),
        on_grid.astype(np.float32) * lock,
    ], axis=-1)
    return features, answered


def sgbm_wins(features: np.ndarray) -> np.ndarray:
    """Where the model takes SGBM's answer: ``features`` ``[..., len(FUSE_FEATURES)]`` -> bool ``[...]``."""
    # (f - mean) / scale . weights + bias, with the standardisation folded into the weights (in float64)
    # and the features' product taken in their float32.
    weights = FUSE_WEIGHTS / FUSE_SCALE
    bias = FUSE_BIAS - float(FUSE_MEAN @ weights)
    return features @ weights.astype(features.dtype) + features.dtype.type(bias) > 0.0


@dataclass(frozen=True)
class FusionInputs:
    """What the fusion reads of a pair, as the stages before it left it.

    Attributes:
        disparity: ``[H, W]`` the disparity to fuse (the refined one, or the network's).
        network: ``[H, W]`` the network's own disparity, before any refinement.
        confidence: ``[H, W]`` the network's confidence in [0, 1].
        consistent: ``[H, W]`` bool, the network's left-right check
            (:func:`lightstereo.pipeline.refine.lr_consistency` at the refinement's threshold).
        left, right: the views matched (float RGB in [0, 1], denoised and row-corrected as the network
            saw them, at the size of ``disparity``).
        noise: the grey levels the pair was smoothed for (0: not smoothed).
        max_disp: the network's disparity range, px.
    """

    disparity: np.ndarray
    network: np.ndarray
    confidence: np.ndarray
    consistent: np.ndarray
    left: np.ndarray
    right: np.ndarray
    noise: float
    max_disp: int


@dataclass(frozen=True, kw_only=True)
class FuseConfig:
    """The settings of the fusion (``planes``), as ``predict`` runs it.

    Attributes:
        seed_confidence: the confidence SGBM's chosen answers enter the seeded refinement with.
        hybrid_lock: a pair whose :func:`grid_lock` reaches this is fused by seeds, not pasted (e: 2.7
            times as many answers on JPEG's grid).
        hybrid_agree: px: a pasted pixel whose seeded refinement is this close to SGBM's answer takes
            the refinement's.
        plane_edges: Canny's thresholds (grey levels) for the edges that bound the segments.
        plane_min_taken, plane_min_share: a segment's plane is fitted when SGBM's answers are taken at
            this many of its pixels and at this share of them.
        plane_inlier: px: an answer this close to its segment's plane counts as on it.
        planes_on_denoised: denoised pairs (fused by seeds) get the planes too ...
        plane_inlier_denoised: ... with this inlier distance ...
        denoised_channel_edges: ... in segments cut by each colour channel's edges (not the grey view's).
        plane_min_inliers: a plane on which fewer of the segment's answers lie is not used.
        plane_window: px: a pixel takes its segment's plane where, in the window around it, ...
        plane_local: ... at least this share of the taken answers lie on the plane ...
        plane_local_min: ... and at least this many.
        sgbm_margin: px: SGBM searches up to the network's largest answer on the pair plus this (rounded
            up to a multiple of 16, at most the network's range), not the network's whole range: its time
            grows with the range searched (a fresh-draw rule: research/scripts/speed_rules.py). None: the
            whole range.
    """

    seed_confidence: float = 0.9
    hybrid_lock: float = 1.0
    hybrid_agree: float = 2.0
    plane_edges: tuple[float, float] = (10.0, 30.0)
    plane_min_taken: float = 100.0
    plane_min_share: float = 0.3
    plane_inlier: float = 1.0
    planes_on_denoised: bool = True
    plane_inlier_denoised: float = 2.0
    denoised_channel_edges: bool = True
    plane_min_inliers: float = 0.5
    plane_window: int = 91
    plane_local: float = 0.7
    plane_local_min: float = 20.0
    sgbm_margin: float | None = 16.0


_PLANE_IRLS = 8          # reweighted least-squares rounds of the plane fit
_PLANE_RIDGE = 1e-4      # ridge on a plane's slopes, per answer (coordinates in frame widths / heights)


def sgbm_range(inputs: FusionInputs, margin: float | None) -> int:
    """The disparities SGBM searches, px: the network's range, or (``margin`` px) its largest answer on
    the pair plus ``margin``, at most the range."""
    return searched_range((inputs.network, inputs.disparity), inputs.max_disp, margin)


def searched_range(maps: tuple[np.ndarray, ...], max_disp: int, margin: float | None) -> int:
    """:func:`sgbm_range` of the answers in ``maps``."""
    if margin is None:
        return int(max_disp)
    answers = [np.nanmax(m) for m in maps if np.isfinite(m).any()]
    top = max(answers) if answers else float(max_disp)
    return int(min(max_disp, max(16.0, math.ceil(top + margin))))


# SGBM's map of the views for a range searched, when a caller started it early (:class:`Pipeline` runs it
# on a thread beside the refinement): ``(range, result)``, ``result()`` waiting for it.
EarlySGBM = tuple[int, Callable[[], np.ndarray]]


def _searched(inputs: FusionInputs, margin: float | None, early: EarlySGBM | None) -> np.ndarray:
    """SGBM's map over :func:`sgbm_range`: the one started early when it searched the same disparities
    (OpenCV's, a multiple of 16: the same map), else matched now."""
    wanted = sgbm_range(inputs, margin)
    if early is not None and SGBMConfig(max_disp=early[0]).num_disparities == SGBMConfig(max_disp=wanted).num_disparities:
        return early[1]()
    return sgbm_views(inputs.left, inputs.right, wanted)


def sgbm_taken(inputs: FusionInputs,
               margin: float | None = FuseConfig.sgbm_margin) -> tuple[np.ndarray, np.ndarray]:
    """SGBM's disparity of the views and where the model takes it: ``([H, W]`` float32 with NaN where SGBM
    gives no answer, ``[H, W]`` bool); ``margin``: :attr:`FuseConfig.sgbm_margin` (its default, as the
    fusion searches)."""
    sgbm, taken, _ = _sgbm_choice(inputs, margin)
    return sgbm, taken


def _sgbm_choice(inputs: FusionInputs, margin: float | None,
                 early: EarlySGBM | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`sgbm_taken`'s two maps and the map's :func:`grid_lock`."""
    sgbm = _searched(inputs, margin, early)
    lock = grid_lock(sgbm)
    features, answered = fusion_features(inputs.disparity, inputs.network, inputs.confidence, inputs.consistent,
                                         sgbm, inputs.left, inputs.noise, inputs.max_disp, lock=lock)
    return sgbm, answered & sgbm_wins(features), lock


def _refined_from_seeds(sgbm: np.ndarray, taken: np.ndarray, inputs: FusionInputs, config: FuseConfig,
                        refine: RefineConfig) -> np.ndarray:
    """The network's map refined again with SGBM's answers at ``taken`` as confident, consistent seeds (the
    refinement without its background step: the seeds stand for the occluded pixels' answers)."""
    seeded = np.where(taken, sgbm, inputs.network).astype(np.float32)
    weights = np.where(taken, np.float32(config.seed_confidence), inputs.confidence).astype(np.float32)
    return refine_disparity(seeded, weights, inputs.left, consistent=inputs.consistent | taken,
                            limit=float(inputs.max_disp), config=replace(refine, background=False))


def _hybrid_maps(inputs: FusionInputs, config: FuseConfig, refine: RefineConfig,
                 early: EarlySGBM | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Seeds or pasting, chosen per pair, with the pasted pixels smoothed where the two agree: the fused
    map, SGBM's disparity, where it is taken, and whether the pair was pasted.

    A pair that was denoised (``noise > 0``) or whose SGBM answers are locked on JPEG's block grid
    (:func:`grid_lock` at least ``hybrid_lock``) is fused by seeds: there SGBM's pasted answers follow the
    leftover noise or the block edges. Any other pair takes SGBM's answers where the model chooses them,
    except where the seeded refinement is within ``hybrid_agree`` px of SGBM's answer: there the
    refinement's value stands, so a plain wall or road is not a patchwork of SGBM's and the network's
    slightly different planes, while the pixels SGBM corrects by more keep its answer.
    """
    sgbm, taken, lock = _sgbm_choice(inputs, config.sgbm_margin, early)
    seeded = _refined_from_seeds(sgbm, taken, inputs, config, refine)
    if inputs.noise > 0.0 or lock >= config.hybrid_lock:
        return seeded, sgbm, taken, False
    apart = taken & (np.abs(seeded - sgbm) > config.hybrid_agree)  # NaN (no answer) is never apart, nor taken
    return np.where(apart, sgbm, np.where(taken, seeded, inputs.disparity)).astype(np.float32), sgbm, taken, True


def plane_segments(left: np.ndarray, each_channel: bool = False,
                   edges: tuple[float, float] = FuseConfig.plane_edges) -> tuple[int, np.ndarray]:
    """The regions between the left view's edges: ``(count, labels)``, ``labels`` ``[H, W]`` int32 in
    ``[0, count)``, -1 on the edges. Edges are Canny's (thresholds ``edges``) on the grey view smoothed by
    a Gaussian of sigma 1, widened to 3 px; regions are 4-connected. ``each_channel``: the edges of each
    colour channel, joined, instead of the grey view's, so that two surfaces of one brightness and
    different colours (a cyan strip beside a white face) are cut apart too; a grey view's channels are
    equal, and its edges the same either way."""
    import cv2

    view = np.ascontiguousarray(left, dtype=np.float32)
    channels = [view[..., k] for k in range(view.shape[2])] if each_channel else [
        cv2.cvtColor(view, cv2.COLOR_RGB2GRAY)]
    found = np.zeros(view.shape[:2], bool)
    for channel in channels:
        g8 = cv2.GaussianBlur(np.clip(channel * 255.0 + 0.5, 0, 255).astype(np.uint8), (0, 0), 1.0)
        found |= cv2.Canny(g8, *edges) > 0
    found = cv2.dilate(found.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    count, labels = cv2.connectedComponents((~found).astype(np.uint8), connectivity=4, ltype=cv2.CV_32S)
    labels[found] = -1
    return int(count), labels


def segment_planes(sgbm: np.ndarray, taken: np.ndarray, labels: np.ndarray, count: int, inlier: float,
                   config: FuseConfig = FuseConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Each segment's plane through SGBM's taken answers: ``(coef, ok)``, ``coef`` ``[count, 3]`` (disparity
    = a x / W + b y / H + c), ``ok`` ``[count]`` bool where the segment has the answers
    (``plane_min_taken``, ``plane_min_share``) and the plane holds ``plane_min_inliers`` of them. Fitted
    by reweighted least squares (an answer beyond ``inlier`` px of the last round's plane weighs
    ``(inlier / residual) ** 2``, so that far ones count for almost nothing)."""
    h, w = sgbm.shape
    seg = labels >= 0
    size = np.bincount(labels[seg], minlength=count).astype(np.float64)
    n = np.bincount(labels[taken & seg], minlength=count).astype(np.float64)
    ok = (n >= config.plane_min_taken) & (n >= config.plane_min_share * np.maximum(size, 1.0)) & (n > 0)
    coef = np.zeros((count, 3))
    if not ok.any():
        return coef, ok
    use = taken & seg & ok[np.maximum(labels, 0)]  # only the answers of the segments that get a plane
    ys, xs = np.nonzero(use)
    fitted = np.nonzero(ok)[0]
    k = np.searchsorted(fitted, labels[ys, xs])  # each answer's segment among the fitted ones
    order = np.argsort(k, kind="stable")  # the answers grouped by segment (each has at least one)
    ys, xs, k = ys[order], xs[order], k[order]
    first = np.searchsorted(k, np.arange(fitted.size))  # where each segment's answers begin
    d = sgbm[ys, xs].astype(np.float64)
    u, v = xs / w, ys / h  # the basis (u, v, 1) of every answer
    # The weighted normal equations of every fitted segment at once: the products of the basis and d,
    # summed over each segment's run of answers in one np.add.reduceat per round (5-6x a bincount's
    # speed), then one batched 3x3 solve.
    terms = np.stack([u * u, u * v, u, v * v, v, np.ones_like(u), u * d, v * d, d], axis=1)  # [answers, 9]
    ridge = np.diag([_PLANE_RIDGE, _PLANE_RIDGE, 0.0]) + 1e-12 * np.eye(3)
    weight = np.ones_like(d)
    for _ in range(_PLANE_IRLS):
        s = np.add.reduceat(terms * weight[:, None], first, axis=0)  # [fitted, 9]
        normal = s[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3) + ridge * s[:, 5, None, None]
        c = np.linalg.solve(normal, s[:, 6:, None])[..., 0]  # [fitted, 3]
        residual = np.abs(c[k, 0] * u + c[k, 1] * v + c[k, 2] - d)
        weight = np.where(residual < inlier, 1.0, inlier / np.maximum(residual, 1e-6)) ** 2
    coef[fitted] = c
    inliers = np.bincount(k, weights=(residual < inlier).astype(np.float64), minlength=fitted.size)
    ok[fitted] = inliers >= config.plane_min_inliers * n[fitted]
    return coef, ok


def refit_planes(fused: np.ndarray, sgbm: np.ndarray, taken: np.ndarray, left: np.ndarray, inlier: float,
                 each_channel: bool = False, config: FuseConfig = FuseConfig()) -> np.ndarray:
    """``fused`` with each segment of the left view (:func:`plane_segments`) set to the plane of SGBM's
    taken answers in it (:func:`segment_planes`), at the pixels where the answers around them agree with
    that plane (``plane_window``, ``plane_local``, ``plane_local_min``): a segment that spans two
    surfaces, its edge missed, keeps its pixels on the surface whose answers leave the plane.
    ``inlier``: px within which an answer lies on a plane; ``each_channel``: as :func:`plane_segments`
    takes it."""
    import cv2

    h, w = fused.shape
    count, labels = plane_segments(left, each_channel, config.plane_edges)
    coef, ok = segment_planes(sgbm, taken, labels, count, inlier, config)
    if not ok.any():
        return fused
    has = (labels >= 0) & ok[np.maximum(labels, 0)]
    lab = np.where(has, labels, 0)
    xs = np.arange(w, dtype=np.float64)[None, :] / w
    ys = np.arange(h, dtype=np.float64)[:, None] / h
    plane = (coef[lab, 0] * xs + coef[lab, 1] * ys + coef[lab, 2]).astype(np.float32)
    answers = taken & has
    on = (answers & (np.abs(np.where(answers, sgbm, 0.0) - plane) < inlier)).astype(np.float32)
    window = (int(config.plane_window), int(config.plane_window))
    near_on = cv2.boxFilter(on, -1, window, normalize=False, borderType=cv2.BORDER_CONSTANT)
    near_all = cv2.boxFilter(answers.astype(np.float32), -1, window, normalize=False, borderType=cv2.BORDER_CONSTANT)
    apply = has & (near_on >= config.plane_local_min) & (near_on >= config.plane_local * near_all)
    return np.where(apply, plane, fused).astype(np.float32)


def fuse_planes(inputs: FusionInputs, config: FuseConfig = FuseConfig(), refine: RefineConfig = RefineConfig(),
                early: EarlySGBM | None = None) -> tuple[np.ndarray, float]:
    """The fusion ``predict`` runs: SGBM's answers where the model trusts them more, then each region
    between the left view's edges refitted as the plane of SGBM's answers in it.

    The model (:func:`sgbm_taken`) chooses the pixels. A pair that was denoised or whose SGBM map is
    locked on JPEG's grid takes them as seeds of a second refinement (``refine``, plain surfaces stay
    smooth); any other pair takes SGBM's answers there, except where the seeded refinement agrees with
    them (:func:`_hybrid_maps`). Where the network reads a plain wall on a wrong plane, SGBM corrects it
    only at the pixels it answers, in patches; so then the left view is cut into the regions between its
    edges, and in each region where SGBM's answers are taken at enough pixels and lie on one plane, that
    plane replaces the fused map wherever the answers around the pixel agree with it
    (:func:`refit_planes`). Pairs fused by seeds keep the seeded map, except the denoised ones (with
    ``planes_on_denoised``), which get the planes too, at ``plane_inlier_denoised``, in segments cut by
    each colour channel's edges (with ``denoised_channel_edges``): on smoothed views the grey view's
    edges miss the border of two surfaces of one brightness, and a plane runs across it. Chosen by
    rules on the exploration draws: research/lineage.md, "Fusing semi-global matching where it is
    right" and its sequels.

    ``early``: SGBM's map started before (``(range searched, result)``), used when it searched what
    :func:`sgbm_range` asks for, so that the answer is the same either way.

    Returns:
        The fused float32 ``[H, W]`` disparity, and the share of its pixels where SGBM's answer was taken.
    """
    fused, sgbm, taken, pasted = _hybrid_maps(inputs, config, refine, early)
    if pasted:
        fused = refit_planes(fused, sgbm, taken, inputs.left, config.plane_inlier, config=config)
    elif inputs.noise > 0.0 and config.planes_on_denoised:
        fused = refit_planes(fused, sgbm, taken, inputs.left, config.plane_inlier_denoised,
                             each_channel=config.denoised_channel_edges, config=config)
    return fused, float(taken.mean())
