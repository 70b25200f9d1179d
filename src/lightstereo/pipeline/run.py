"""The pipeline: the stages that turn a rectified pair into a disparity, in the order they run.

    rows     -> the right view moved back into line with the left (``rows="fix"``)
    denoise  -> both views smoothed when the left view reads as noise over plain surface
    network  -> a first pass at the pair's size; the gate between the views; the scale it decides;
                the pass at that scale and the mirrored pass
    refine   -> unsure and left-right-inconsistent pixels take their surface's plane
    fuse     -> SGBM's answers where the model trusts them more, and planes through them (SGBM itself
                started on a thread beside the refinement)
    check    -> the left-right check marks pixels invalid (``lr_check``)

Each stage gets what the one before produced: the moved right view, the denoised views, the scale, the
mirrored pass. :class:`Pipeline` times each one (:attr:`PipelineOutput.timings`).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from .denoise import between_noise_gate, denoise_views, left_noise_gate, noisy_and_plain
from .fuse import FusionInputs, fuse_planes, searched_range, sgbm_views
from .passes import NetworkPasses, Passes
from .refine import lr_consistency, refine_disparity
from .rows import RowOffset, checked_correction, row_offset, shift_rows
from .scale import MIN_SIDE, auto_scale, scaled_size
from .sgbm import matcher_pool
from .settings import PipelineConfig

__all__ = ["Pipeline", "PipelineOutput", "STAGES"]

STAGES = ("rows", "denoise", "network", "refine", "fuse", "check")

# SGBM runs beside the refinement, which leaves a core idle much of its time (its array arithmetic is
# single-threaded): a few workers, for pipelines called from several threads at once (video).
_SGBM_WORKERS = 4


@dataclass
class PipelineOutput:
    """What the pipeline made of one pair, at the input resolution (see :class:`lightstereo.StereoResult`)."""

    disparity: np.ndarray
    confidence: np.ndarray
    valid: np.ndarray
    disparity_right: np.ndarray | None = None
    scale: float = 1.0
    row_offset: RowOffset | None = None
    row_shift: float = 0.0
    row_tilt: float = 0.0
    denoised: float = 0.0
    fused: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)  # ms per stage that ran


class _Timer:
    def __init__(self) -> None:
        self.ms: dict[str, float] = {}

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.ms[stage] = self.ms.get(stage, 0.0) + 1000.0 * (time.perf_counter() - t0)


class Pipeline:
    """The stages of ``config`` over a network.

    Args:
        config: which stages run and their settings; ``fuse`` must be resolved (``off`` or ``planes``).
        passes: the network's passes (:class:`~lightstereo.pipeline.passes.NetworkPasses`).
        max_disp: the network's disparity range, px.
        fits: ``fits(height, width)``: whether the network fits in memory at that size (``auto`` lowers an
            upsampling until it does); None: no limit.
    """

    def __init__(self, config: PipelineConfig, passes: NetworkPasses, max_disp: int,
                 fits: Callable[[int, int], bool] | None = None) -> None:
        if config.fuse == "auto":
            raise ValueError("resolve fuse='auto' (planes or off) before building a Pipeline")
        self.config = config
        self.passes = passes
        self.max_disp = int(max_disp)
        self.fits = fits

    def __call__(self, left: np.ndarray, right: np.ndarray) -> PipelineOutput:
        """Run every stage on a checked pair of float RGB views in [0, 1] (``[H, W, 3]``, one size)."""
        cfg, timer = self.config, _Timer()
        with timer("rows"):
            right, offset, shift, tilt = self.rows(left, right)
        with timer("denoise"):
            left, right, noise = self.denoise(left, right)
        with timer("network"):
            left, right, noise, scale, net = self.network(left, right, noise)
        disparity = net.disparity
        early = None
        if cfg.fuse != "off":
            # SGBM searches to the largest answer plus a margin; the refinement rarely raises it across a
            # multiple of 16 (the fusion then matches again, over what it needs: the same answer).
            searched = searched_range((net.disparity,), self.max_disp, cfg.fusion.sgbm_margin)
            early = (searched, matcher_pool("sgbm", _SGBM_WORKERS).submit(sgbm_views, left, right, searched).result)
        consistent = None
        if cfg.refine != "off" or cfg.fuse != "off":
            consistent = lr_consistency(net.disparity, net.disparity_right, cfg.refinement.lr_threshold)
        if cfg.refine != "off":
            with timer("refine"):
                disparity = refine_disparity(disparity, net.confidence, left, consistent=consistent,
                                             limit=float(self.max_disp), config=cfg.refinement)
        fused = 0.0
        if cfg.fuse != "off":
            with timer("fuse"):
                inputs = FusionInputs(disparity=disparity, network=net.disparity, confidence=net.confidence,
                                      consistent=consistent, left=left, right=right, noise=noise,
                                      max_disp=self.max_disp)
                disparity, fused = fuse_planes(inputs, cfg.fusion, cfg.refinement, early)
        valid = np.ones(disparity.shape, dtype=bool)
        if cfg.lr_check:
            with timer("check"):
                valid = lr_consistency(disparity, net.disparity_right, cfg.lr_threshold)
        return PipelineOutput(disparity=disparity, confidence=net.confidence, valid=valid,
                              disparity_right=net.disparity_right, scale=float(scale), row_offset=offset,
                              row_shift=shift, row_tilt=tilt, denoised=float(noise), fused=fused, timings=timer.ms)

    # -- the stages, in order ----------------------------------------------------------------------
    def rows(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, RowOffset | None, float, float]:
        """The right view as it will be matched (moved back into line with ``rows="fix"``), the measured
        offset (``rows`` not ``off``), and the shift and tilt applied."""
        if self.config.rows == "off":
            return right, None, 0.0, 0.0
        offset = row_offset(left, right)
        if self.config.rows != "fix":
            return right, offset, 0.0, 0.0
        shift, tilt = checked_correction(left, right, offset)
        moved = shift_rows(right, shift, tilt=tilt) if shift or tilt else right
        return moved, offset, shift, tilt

    def denoise(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """The views smoothed for the level given, or for the left view's noise when its gate reads it
        (``denoise="auto"``); the noise smoothed for (0.0: none yet: the gate between the views, which
        needs a first pass, is read by :meth:`network`)."""
        cfg = self.config
        if cfg.denoise == "off" or (cfg.denoise == "auto" and not cfg.noise.gate):
            return left, right, 0.0
        noise = float(cfg.denoise) if isinstance(cfg.denoise, float) else left_noise_gate(left, cfg.noise)
        if noise:
            left, right = denoise_views(left, right, noise, cfg.noise)
        return left, right, noise

    def network(self, left: np.ndarray, right: np.ndarray,
                noise: float) -> tuple[np.ndarray, np.ndarray, float, float, Passes]:
        """The network's passes: with ``scale="auto"`` (or a gate between the views still to read) a first
        pass at the pair's own size comes first, reads the gate (denoising the views and matching them
        again when it fires) and decides the scale; when that is 1, the first pass is the answer and only
        the mirrored pass is still to run. Returns the views as matched, the noise they were smoothed
        for, the scale, and the passes."""
        cfg = self.config
        denoising = isinstance(cfg.denoise, float) or (cfg.denoise == "auto" and cfg.noise.gate)
        between = denoising and not noise  # a level given is never 0
        scale = cfg.scale
        first = scale == "auto" or (between and scale == 1.0)
        if first:
            net = self.passes(left, right, 1.0)
            if between:
                noise = between_noise_gate(left, right, net.disparity, cfg.noise)  # JPEG does not hide this one
                if noise:
                    left, right = denoise_views(left, right, noise, cfg.noise)
                    net = self.passes(left, right, 1.0)
            if scale == "auto":
                scale = auto_scale(net.disparity, self.max_disp, cfg.scaling, self.fits)
                # Noise on plain surfaces: upsampled, it would read as texture. With denoise, the gates were
                # read above, on the views as given (or the level was given).
                if scale > 1.0 and (noise > 0.0 if denoising else noisy_and_plain(left, right, net.disparity,
                                                                                  cfg.noise)):
                    scale = 1.0
        cap = cfg.scaling.mirror_max
        mirror = scale if cap is None else min(scale, cap)  # the mirrored pass's scale ...
        if min(scaled_size(*left.shape[:2], mirror)) < MIN_SIDE:
            mirror = scale  # ... unless that is below the network's smallest side
        if not (first and scale == 1.0):
            net = self.passes(left, right, scale, right=cfg.mirrored and mirror == scale)
        if cfg.mirrored and net.disparity_right is None:
            net.disparity_right = self.passes(left, right, mirror, left=False, right=True).disparity_right
        self.passes.forget()  # the views' inputs, up to 4x the pair's pixels, are not kept past the pair
        return left, right, noise, float(scale), net
