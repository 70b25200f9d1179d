"""Disparity regression (soft-argmax) and the learned 4x context upsampling."""
from __future__ import annotations

import torch
import torch.nn.functional as F


def soft_argmax(prob: torch.Tensor) -> torch.Tensor:
    """Expected disparity index under a distribution over candidates.

    Args:
        prob: ``[B, D, H, W]``, a softmax over D.
    Returns:
        ``[B, 1, H, W]`` in units of candidates (multiply by the scale for pixels).
    """
    d = prob.shape[1]
    values = torch.arange(d, dtype=prob.dtype, device=prob.device).view(1, d, 1, 1)
    return (prob * values).sum(1, keepdim=True)


def peak_confidence(prob: torch.Tensor) -> torch.Tensor:
    """Probability mass within one candidate of the most likely one, ``[B, 1, H, W]`` in [0, 1].

    The plain peak probability of a well-matched pixel whose disparity falls between two
    candidates is about 0.5; summing the neighbours makes the score read as "sharp and unimodal".
    """
    summed = F.avg_pool1d(prob.permute(0, 2, 3, 1).reshape(-1, 1, prob.shape[1]), 3, 1, 1) * 3
    return summed.reshape(prob.shape[0], prob.shape[2], prob.shape[3], -1).amax(-1).unsqueeze(1).clamp(0, 1)


def context_upsample(disp_low: torch.Tensor, weights: torch.Tensor, scale: int = 4) -> torch.Tensor:
    """Upsample ``scale``x as a convex combination of each low-res pixel's 3x3 neighbourhood.

    Args:
        disp_low: ``[B, 1, h, w]`` (already in full-resolution pixels).
        weights: ``[B, 9, scale*h, scale*w]``, softmax over the 9 neighbours.
    Returns:
        ``[B, 1, scale*h, scale*w]``.
    """
    b, _, h, w = disp_low.shape
    neighbours = F.unfold(disp_low, kernel_size=3, padding=1).reshape(b, 9, h, 1, w, 1)
    # Each low-res neighbour meets its scale x scale block of weights by broadcasting: the same products
    # and sum as a nearest-neighbour upsampling of ``neighbours`` would give, without its 9-channel
    # full-resolution copy (an Interpolate node of the exported graphs).
    blocks = weights.reshape(b, 9, h, scale, w, scale)
    return (neighbours * blocks).sum(1, keepdim=True).reshape(b, 1, h * scale, w * scale)
