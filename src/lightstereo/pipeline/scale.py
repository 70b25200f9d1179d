"""The scale stage: the factor a pair is resized by for the network.

The network resolves disparity on a 1/4-resolution cost volume, so a small image with a small disparity
range gets finer matching when upsampled first, and a pair that fills the network's range is read
better shrunk. ``scale="auto"`` (the default) runs a first pass at the input size, then
:func:`auto_scale` picks the factor from that pass's disparity: upsampling so that its 99th percentile
lands at ``target x max_disp`` (at most ``max``, not at all below ``min``, never for frames already
``no_upsample_width`` wide: 640 px, a VGA camera's, by default, 1024 in the ``accurate`` preset), or
shrinking a pair whose percentile is above ``shrink_above x max_disp``. The factor is rounded to a
whole number of eighths (``ScaleConfig.step``), so that pairs of one size run the network at a few
sizes only: a compiled backend (OpenVINO, ONNX Runtime) is built once per size,
and a folder or a stream of one camera builds it at most a dozen times, not once per pair.
The constants were chosen by rules declared before their figures, on the tuning sets, never on a real
pair that is reported (research/lineage.md: "Inference scale", "Not upsampling frames that are
already wide", "Shrinking pairs"; research/scripts/speed_rules.py for the 640 px width).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["ScaleConfig", "SCALE_RANGE", "SCALE_STEP", "MIN_SIDE", "ACCURATE_UPSAMPLE_WIDTH", "parse_scale",
           "scaled_size", "resize", "auto_scale"]

SCALE_RANGE = (0.125, 4.0)  # the factors a user may give
MIN_SIDE = 32  # pixels; below one network stride the 1/32 features would be a single padded cell
SCALE_STEP = 0.125  # auto's factors are whole numbers of this: 0.5, 0.625, ..., 1.875, 2 with the defaults
ACCURATE_UPSAMPLE_WIDTH = 1024  # px: the ``accurate`` preset's ScaleConfig.no_upsample_width


@dataclass(frozen=True, kw_only=True)
class ScaleConfig:
    """The settings of ``scale="auto"``.

    Attributes:
        quantile: the percentile of the first pass's disparity that is aimed.
        target: upsample so that the percentile lands at this share of ``max_disp`` ...
        max: ... by at most this factor ...
        min: ... and not at all when the factor comes out below this.
        no_upsample_width: pairs at least this wide are not upsampled (None: no limit). At 640, a VGA
            camera's frames and larger run once, at their size: on fresh draws of the model card's
            families (research/scripts/speed_rules.py, third rule) the 640x480 rooms upsampled scored
            8.46 % against 9.39 % not, at three times the time (3.9 s a pair against 1.3 s, fp32 PyTorch),
            and on the draw before 7.76 % against 6.75 %; smaller pairs gain from it and keep it. The
            ``accurate`` preset sets ``ACCURATE_UPSAMPLE_WIDTH`` (1024): KITTI-size frames lost when
            upsampled (24 held-out KITTI-geometry renders: D1 9.12 % upsampled, 7.25 % not).
        shrink_above: a pair whose percentile is above this share of ``max_disp`` is shrunk ...
        shrink_target: ... so that it lands at this share ...
        shrink_floor: ... by at most ``1 / shrink_floor`` (the synthetic weights read the top of their
            range low).
        step: the factor is rounded to a whole number of this, so that pairs of one size run the
            network at a bounded number of sizes (None: any factor, a compiled backend rebuilt for each).
        mirror_max: the mirrored pass (the right view's disparity, for the left-right check) runs at
            the scale, but at most this factor (None: at the scale). At 1 an upsampled pair's mirrored
            pass costs what it costs at the pair's own size (a fresh-draw rule: research/scripts/speed_rules.py).
    """

    quantile: float = 99.0
    target: float = 2.0 / 3.0
    max: float = 2.0
    min: float = 1.1
    no_upsample_width: int | None = 640
    shrink_above: float = 0.75
    shrink_target: float = 2.0 / 3.0
    shrink_floor: float = 0.5
    step: float | None = SCALE_STEP
    mirror_max: float | None = 1.0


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


def scaled_size(height: int, width: int, scale: float) -> tuple[int, int]:
    """The ``(height, width)`` the network sees at ``scale``."""
    return max(1, int(round(height * scale))), max(1, int(round(width * scale)))


def resize(a: np.ndarray, height: int, width: int, image: bool = True) -> np.ndarray:
    """``a`` resized to ``height x width``: area averaging down (no aliasing); up, cubic for images
    (sharper than linear) and linear for disparity and confidence maps (``image=False``: cubic would
    overshoot at depth edges)."""
    import cv2

    if a.shape[:2] == (height, width):
        return a
    if height * width < a.shape[0] * a.shape[1]:
        interp = cv2.INTER_AREA
    else:
        interp = cv2.INTER_CUBIC if image else cv2.INTER_LINEAR
    return np.ascontiguousarray(cv2.resize(a, (width, height), interpolation=interp))


def auto_scale(disparity: np.ndarray, max_disp: int, config: ScaleConfig = ScaleConfig(),
               fits: Callable[[int, int], bool] | None = None) -> float:
    """The factor ``scale="auto"`` picks for a pair whose unscaled disparity is ``disparity``.

    ``config.target * max_disp`` over the ``config.quantile`` percentile of the disparity, capped at
    ``config.max``; 1.0 when that is below ``config.min``, when the pair is at least
    ``config.no_upsample_width`` wide, or when the map is empty or non-finite; else rounded to the
    nearest multiple of ``config.step`` and lowered by that step until ``fits(height, width)`` of the
    resized pair holds (1.0 when that takes it below ``config.min``). When the percentile is above
    ``config.shrink_above * max_disp``, a factor below 1 instead: ``config.shrink_target * max_disp``
    over it, rounded to the nearest step, not below ``config.shrink_floor`` nor below the network's
    minimum side (rounded up to a step).
    """
    d = np.asarray(disparity, dtype=np.float64)
    h, w = d.shape[:2]
    d = d[np.isfinite(d)]
    if d.size == 0:
        return 1.0
    high = float(np.percentile(d, config.quantile))
    if high > config.shrink_above * max_disp:
        floor = _step(max(config.shrink_floor, MIN_SIDE / min(h, w)), config.step, math.ceil)
        if floor >= 1.0:
            return 1.0
        return float(min(1.0, max(floor, _step(config.shrink_target * max_disp / high, config.step))))
    if config.no_upsample_width is not None and w >= config.no_upsample_width:
        return 1.0
    wanted = config.max if high <= 0 else min(config.max, config.target * max_disp / high)
    if wanted < config.min:
        return 1.0
    scale = min(_step(wanted, config.step), _step(config.max, config.step, math.floor))
    while scale >= config.min and fits is not None and not fits(*scaled_size(h, w, scale)):
        scale = scale - config.step if config.step else scale * 0.9
    return float(scale) if scale >= config.min else 1.0


def _step(factor: float, step: float | None, rounding=round) -> float:
    """``factor`` as a whole number of ``step`` (nearest by default; ``math.ceil``: up); None: as it is."""
    return factor if not step else rounding(factor / step) * step
