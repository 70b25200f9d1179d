"""Fusing the network's disparity with semi-global matching's, pixel by pixel.

The network and OpenCV's semi-global block matching fail in different places. Where SGBM answers at
all (its uniqueness and left-right checks pass), it is accurate on texture however large the disparity,
and on a denoised plain surface it does not match the leftover noise; the network answers everywhere
but, trained on synthetic scenes only, reads the top of its range low, confuses objects in dense clutter
and follows noise on plain walls. On the exploration renders of the validation sets' kinds, taking SGBM
at the pixels where it is closer to the truth would take their mean error from 19.8 to 11.7 points.

:func:`fuse_sgbm` decides per pixel with a logistic model of what both matchers say there
(:data:`FUSE_FEATURES`): the network's confidence and left-right consistency, how far SGBM's answer is
from the network's, both answers, the image's texture, how rough SGBM's map is around the pixel and how
much of its neighbourhood SGBM answered, how far the refinement moved the pixel, the noise the pair was
smoothed for, and whether the pixel's match leaves the right view. The model was fitted by
``scripts/fit_fusion.py`` on exploration renders (no validation set, no real pair) to tell the pixels
where SGBM is right and the network wrong from those where it is the other way round; its constants
are below. How it was chosen as ``predict``'s default: docs/model_card_lineage.md, "Fusing semi-global
matching where it is right".
"""
from __future__ import annotations

import numpy as np

from .sgbm import SGBM, SGBMConfig

# The per-pixel features, in the order of the model's weights (fusion_features).
FUSE_FEATURES = ("confidence", "consistent", "difference", "distance", "network", "sgbm", "texture",
                 "roughness", "refined_by", "noise", "leaves", "answered")
# The logistic model, fitted by scripts/fit_fusion.py: features are standardised by FUSE_MEAN and
# FUSE_SCALE, and SGBM is taken where FUSE_WEIGHTS . z + FUSE_BIAS > 0.
FUSE_MEAN = np.array([0.711257, 0.507967, -0.0597997, 1.13265, 0.289872, 0.302644, 1.58741, 0.215649, 1.88262,
                      0.346616, 0.202474, 0.900891])
FUSE_SCALE = np.array([0.169212, 0.499938, 1.68116, 1.24377, 0.196062, 0.243286, 1.2071, 1.06688, 2.15286,
                       0.639089, 0.401844, 0.15917])
FUSE_WEIGHTS = np.array([-0.447281, -0.152767, 0.987557, -1.06279, 1.16837, -0.828243, 0.678999, -0.0126312,
                         0.288476, 0.146777, -1.02008, 0.692638])
FUSE_BIAS = -0.110663

_CLIP_DIFF = 32.0  # px: SGBM's answer further from the network's than this counts as this far
_CLIP_PX = 8.0  # px: roughness and the refinement's move are counted up to this


def sgbm_views(left: np.ndarray, right: np.ndarray, max_disp: int) -> np.ndarray:
    """SGBM's disparity of a pair of float RGB views in [0, 1] (``[H, W, 3]``), as the fusion uses it:
    OpenCV's 3-way SGBM on the colour views with the package's settings (:class:`lightstereo.sgbm.SGBM`),
    searched to ``max_disp``, the left edge padded so that its columns get a search range too. NaN where
    SGBM gives no answer."""
    def u8(view: np.ndarray) -> np.ndarray:
        return np.rint(np.clip(view, 0.0, 1.0) * 255.0).astype(np.uint8)

    return SGBM(SGBMConfig(max_disp=int(max_disp), pad_left=True))(u8(left), u8(right))


def fusion_features(disparity: np.ndarray, network: np.ndarray, confidence: np.ndarray, consistent: np.ndarray,
                    sgbm: np.ndarray, left: np.ndarray, noise: float, max_disp: float) -> tuple[np.ndarray, np.ndarray]:
    """The model's features at every pixel.

    Args:
        disparity: ``[H, W]`` the disparity to fuse (the refined one, or the network's).
        network: ``[H, W]`` the network's own disparity, before any refinement.
        confidence: ``[H, W]`` the network's confidence in [0, 1].
        consistent: ``[H, W]`` bool, the network's left-right check (:func:`lightstereo.predict.lr_consistency`).
        sgbm: ``[H, W]`` SGBM's disparity, NaN where it gives none (:func:`sgbm_views`).
        left: ``[H, W, 3]`` the left view matched (float RGB in [0, 1], denoised if the pair was).
        noise: the grey levels the pair was smoothed for (0: not smoothed).
        max_disp: the network's disparity range, px (answers are counted as fractions of it).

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
    ], axis=-1)
    return features, answered


def sgbm_wins(features: np.ndarray) -> np.ndarray:
    """Where the model takes SGBM's answer: ``features`` ``[..., len(FUSE_FEATURES)]`` -> bool ``[...]``."""
    z = (features.astype(np.float64) - FUSE_MEAN) / FUSE_SCALE
    return z @ FUSE_WEIGHTS + FUSE_BIAS > 0.0


def fuse_sgbm(disparity: np.ndarray, network: np.ndarray, confidence: np.ndarray, consistent: np.ndarray,
              left: np.ndarray, right: np.ndarray, noise: float, max_disp: int) -> tuple[np.ndarray, float]:
    """The disparity with SGBM's answer at the pixels where the model trusts it more.

    Args:
        disparity, network, confidence, consistent, noise, max_disp: as :func:`fusion_features` takes them.
        left, right: the views matched (float RGB in [0, 1], denoised and row-corrected as the network saw
            them, at the size of ``disparity``).

    Returns:
        The fused float32 ``[H, W]`` disparity, and the share of its pixels taken from SGBM.
    """
    sgbm = sgbm_views(left, right, max_disp)
    features, answered = fusion_features(disparity, network, confidence, consistent, sgbm, left, noise, max_disp)
    taken = answered & sgbm_wins(features)
    fused = np.where(taken, sgbm, disparity).astype(np.float32)
    return fused, float(taken.mean())
