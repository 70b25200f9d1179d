"""The network's forward pass split into the paper's stages: for timing each (``lightstereo bench``), and
for the exported graphs and the torch backend, whose convolutions may run in bf16/fp16
(:class:`lightstereo.export.ExportableStereo`)."""
from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext

import torch
from torch import nn

from .heads import context_upsample, soft_argmax

STAGES = ("backbone", "cost_volume", "aggregation", "regression", "upsampling")


def staged_forward(model: nn.Module, left: torch.Tensor, right: torch.Tensor, dtype: torch.dtype | None = None,
                   timer: Callable[[str], AbstractContextManager] | None = None,
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``LightStereo._run`` split into the paper's stages, optionally in mixed precision.

    The convolutions run in ``dtype`` (default: the model's); the softmaxes, the soft-argmax and the context
    upsampling stay float32, since a bf16/fp16 expectation over 48 candidates loses about 0.1 px.
    In float32 the result equals ``model._run`` exactly (tested).

    Args:
        model: a :class:`~lightstereo.models.LightStereo` (possibly folded), already cast to ``dtype``.
        left, right: ImageNet-normalised ``[B, 3, H, W]``.
        dtype: compute dtype of the convolutions.
        timer: optional context-manager factory ``timer(stage_name)`` wrapped around each stage
            (:data:`STAGES`), e.g. to time them.

    Returns:
        ``(disp [B,1,H,W], disp_quarter [B,1,H/4,W/4], prob [B,D/4,H/4,W/4], spx [B,9,H,W])``, float32.
    """
    # Looked up at each call: research/scripts/compare_cost_volume.py swaps another cost volume in.
    from .cost_volume import correlation_volume

    stage = timer or (lambda name: nullcontext())
    dtype = dtype or next(model.parameters()).dtype
    b = left.shape[0]
    with stage("backbone"):
        features = model.backbone(torch.cat([left, right], 0).to(dtype))
        feat_left = [f[:b] for f in features]
    with stage("cost_volume"):
        cost = correlation_volume(feat_left[0], features[0][b:], model.num_disp)  # [B, D/4, H/4, W/4]
    with stage("aggregation"):
        cost = model.cost_agg(cost, feat_left)
    with stage("regression"):
        prob = torch.softmax(cost.float(), dim=1)
        disp_quarter = soft_argmax(prob)  # [B, 1, H/4, W/4], 1/4-resolution pixels
    with stage("upsampling"):
        spx = model.refine_1(feat_left[0])
        spx = model.refine_2(spx, model.stem_2(left.to(dtype)))
        spx = torch.softmax(model.refine_3(spx).float(), dim=1)  # [B, 9, H, W]
        disp = context_upsample(disp_quarter * 4.0, spx)
    return disp, disp_quarter, prob, spx
