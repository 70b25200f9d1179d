"""The correlation cost volume of LightStereo (paper, Eq. for C_cor).

``C[b, d, h, w] = mean_c  left[b, c, h, w] * right[b, c, h, w - d]`` for ``w - d >= 0`` and 0 elsewhere.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F


def band_index(width: int, num_disp: int,
               device: torch.device | str | None = None) -> torch.Tensor:
    """Where each ``(x, d)`` of the band sits in the flattened tile-by-window products of
    :func:`correlation_volume`.

    Column ``x`` is in tile ``i = x // D`` at offset ``p = x % D``; its tile meets the window of right-image
    columns ``[(i - 1) D, (i + 1) D)``, in which column ``x - d`` is entry ``D + p - d``. Each tile's block
    holds ``D x 2D`` products.

    Args:
        width: feature width W (pixels at the features' resolution).
        num_disp: number of disparity candidates D (also the tile width).
        device: device of the returned tensor.

    Returns:
        int64 ``[W * D]``: ``index[x * D + d] = i * 2 D^2 + p * 2 D + D + p - d``.
    """
    x = torch.arange(width, device=device).view(width, 1)
    d = torch.arange(num_disp, device=device).view(1, num_disp)
    p = x % num_disp
    return ((x // num_disp) * (2 * num_disp * num_disp) + p * (2 * num_disp + 1) + num_disp - d).reshape(-1)


def correlation_volume(left: torch.Tensor, right: torch.Tensor, num_disp: int) -> torch.Tensor:
    """Vectorised correlation volume, computed in tiles of D columns.

    Each image row of the left features is cut into tiles of D = ``num_disp`` columns (the last one
    zero-padded). Tile ``i`` needs the right-image columns ``iD - D + 1 ... iD + D - 1``: they lie in the
    2D-wide window made of the right row's tiles ``i - 1`` and ``i``, where tile -1 is zeros, so a candidate
    that falls off the left image border correlates with zeros and gives the definition's 0 with no mask.
    One batched matmul multiplies every tile by its window (``[D, C] @ [C, 2D]``) and one index gather
    (:func:`band_index`) reads the band out of the blocks.

    That is ``2 W D`` products per row rather than the ``W^2`` of a full row-by-row matrix (0.4x at
    W = 240, D = 48, the 1/4 resolution of 960 pixels; the saving grows with the width), and no pad or
    slice over such a matrix: those ran on OpenVINO's reference kernels (docs/benchmarks.md has the
    per-layer figures). The graph has a fixed number of nodes whatever D is and exports to ONNX with
    dynamic sizes: the tile count and the gather index follow the width at run time.

    Args:
        left, right: features ``[B, C, H, W]``.
        num_disp: number of disparity candidates D (max_disp // 4 at 1/4 resolution).

    Returns:
        ``[B, D, H, W]``, zero where ``w - d < 0``.
    """
    if left.shape != right.shape or left.dim() != 4:
        raise ValueError(f"left and right features must be equal 4-D shapes, got {tuple(left.shape)} "
                         f"and {tuple(right.shape)}")
    b, c, h, w = left.shape
    t = num_disp
    tiles = (w + t - 1) // t
    # Rows as [B*H, W, C]: the operands' channels-last order, which OpenVINO's CPU plugin already keeps.
    lt = left.permute(0, 2, 3, 1).reshape(b * h, w, c)
    rt = right.permute(0, 2, 3, 1).reshape(b * h, w, c)
    lt = F.pad(lt, (0, 0, 0, tiles * t - w)).reshape(b * h, tiles, t, c)
    rt = F.pad(rt, (0, 0, t, tiles * t - w)).reshape(b * h, tiles + 1, t * c)  # tile 0 = zeros
    pairs = torch.arange(tiles, device=left.device).view(tiles, 1) + torch.arange(2, device=left.device)
    windows = rt.index_select(1, pairs.reshape(-1)).reshape(b * h, tiles, 2 * t, c)  # tiles (i - 1, i)
    blocks = torch.matmul(lt, windows.transpose(2, 3)) / c  # [B*H, tiles, D, 2D]
    index = band_index(w, t, left.device)
    band = blocks.reshape(b, h, tiles * 2 * t * t).index_select(2, index).reshape(b, h, w, t)  # [B, H, W, D]
    return band.permute(0, 3, 1, 2).contiguous()


def correlation_volume_naive(left: torch.Tensor, right: torch.Tensor, num_disp: int) -> torch.Tensor:
    """Loop-over-disparities reference, the literal definition (for tests)."""
    b, c, h, w = left.shape
    volume = left.new_zeros(b, num_disp, h, w)
    for d in range(num_disp):
        if d >= w:
            break
        if d == 0:
            volume[:, 0] = (left * right).mean(1)
        else:
            volume[:, d, :, d:] = (left[..., d:] * right[..., :-d]).mean(1)
    return volume
