"""The network stage: the network run on a pair resized by a scale, plainly and mirrored.

The mirrored pair ``(flip(right), flip(left))`` is an ordinary left/right pair whose left disparity is
the right view's, mirrored: one network gives both views' disparities, which the left-right check,
the refinement and the fusion compare. Each pass normalises the views as the network was trained
(ImageNet's mean and deviation), pads them to a multiple of 32 and crops the answer back; at a scale
other than 1 the maps come back at the input size, in input pixels.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from ..models.lightstereo import IMAGENET_MEAN, IMAGENET_STD, SIZE_MULTIPLE
from ..padding import pad_to_multiple
from .scale import MIN_SIDE, resize, scaled_size

__all__ = ["Passes", "NetworkPasses", "Infer"]

# The inference core: padded, normalised [B, 3, H, W] views (H, W multiples of 32) ->
# (disparity, confidence) [B, 1, H, W] on the CPU.
Infer = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, torch.Tensor]]


@dataclass
class Passes:
    """What the network said of a pair, at the input size and in input pixels (None: not run)."""

    disparity: np.ndarray | None = None
    confidence: np.ndarray | None = None
    disparity_right: np.ndarray | None = None


class NetworkPasses:
    """Callable ``(left, right, scale, left=True, right=False) -> Passes`` over an :data:`Infer` core.

    Args:
        infer: the network (or a compiled backend) on padded, normalised tensors.
    """

    def __init__(self, infer: Infer) -> None:
        self.infer = infer
        self._mean = torch.tensor(IMAGENET_MEAN, dtype=torch.float32).view(1, 3, 1, 1)
        self._std = torch.tensor(IMAGENET_STD, dtype=torch.float32).view(1, 3, 1, 1)
        self._last: tuple | None = None  # (left, right, size, inputs): the views last resized and normalised

    def inputs(self, left_rgb: np.ndarray, right_rgb: np.ndarray, size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
        """The network's inputs of the views resized to ``size`` (``(height, width)``); the last pair's are
        kept, so that the plain and the mirrored pass of one pair at one size prepare them once (the
        same arrays: the views are never changed in place once given)."""
        last = self._last
        if last is not None and last[0] is left_rgb and last[1] is right_rgb and last[2] == size:
            return last[3]
        sh, sw = size
        made = (self.normalise(np.clip(resize(left_rgb, sh, sw), 0.0, 1.0)),
                self.normalise(np.clip(resize(right_rgb, sh, sw), 0.0, 1.0)))
        self._last = (left_rgb, right_rgb, size, made)
        return made

    def forget(self) -> None:
        """Let go of the last pair's inputs (a pair's passes are done)."""
        self._last = None

    def normalise(self, rgb: np.ndarray) -> torch.Tensor:
        """Float RGB ``[H, W, 3]`` in [0, 1] -> the network's ``[1, 3, H, W]`` input."""
        t = torch.from_numpy(rgb).permute(2, 0, 1).unsqueeze(0)
        return (t - self._mean) / self._std

    def run_padded(self, left: torch.Tensor, right: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """One pass on normalised ``[1, 3, H, W]`` views of any size: ``(disparity, confidence)`` ``[H, W]``."""
        left_p, pad = pad_to_multiple(left, SIZE_MULTIPLE)
        right_p, _ = pad_to_multiple(right, SIZE_MULTIPLE)
        disp, conf = self.infer(left_p, right_p)
        disp, conf = pad.crop(disp), pad.crop(conf)
        return disp[0, 0].numpy().astype(np.float32), conf[0, 0].clamp(0, 1).numpy().astype(np.float32)

    def __call__(self, left_rgb: np.ndarray, right_rgb: np.ndarray, scale: float, left: bool = True,
                 right: bool = False) -> Passes:
        """The left view's disparity and confidence (``left``) and the right view's disparity (``right``,
        the mirrored pass), with the network run on the pair resized by ``scale``.

        Raises:
            ValueError: the resized pair is below the network's minimum side.
        """
        h, w = left_rgb.shape[:2]
        sh, sw = scaled_size(h, w, scale)
        if min(sh, sw) < MIN_SIDE:
            raise ValueError(f"at scale {scale:g} the {w}x{h} pair becomes {sw}x{sh}, below the {MIN_SIDE} px minimum")
        left_t, right_t = self.inputs(left_rgb, right_rgb, (sh, sw))
        out = Passes()
        if left:
            out.disparity, out.confidence = self.run_padded(left_t, right_t)
        if right:
            # Flipped before padding, so that the padding stays at the top and right.
            d_r, _ = self.run_padded(right_t.flip(-1), left_t.flip(-1))
            out.disparity_right = np.ascontiguousarray(d_r[:, ::-1])
        if (sh, sw) != (h, w):
            fx = np.float32(sw / w)  # the factor x coordinates, and so disparities, were stretched by
            if out.disparity is not None:
                out.disparity = resize(out.disparity, h, w, image=False) / fx
                out.confidence = np.clip(resize(out.confidence, h, w, image=False), 0.0, 1.0)
            if out.disparity_right is not None:
                out.disparity_right = resize(out.disparity_right, h, w, image=False) / fx
        if out.disparity is not None:
            out.disparity, out.confidence = out.disparity.astype(np.float32), out.confidence.astype(np.float32)
        return out
