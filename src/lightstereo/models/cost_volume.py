"""The correlation cost volume of LightStereo (paper, Eq. for C_cor).

``C[b, d, h, w] = mean_c  left[b, c, h, w] * right[b, c, h, w - d]`` for ``w - d >= 0`` and 0 elsewhere.
"""
from __future__ import annotations

import torch


def band_index(width: int, num_disp: int,
               device: torch.device | str | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Where each ``(x, d)`` of the band sits in a row's flattened ``[W, W]`` correlation matrix.

    Args:
        width: feature width W (pixels at the features' resolution).
        num_disp: number of disparity candidates D.
        device: device of the returned tensors.

    Returns:
        ``(index, valid)``: int64 ``[W * D]`` with ``index[x * D + d] = x * W + max(x - d, 0)``, and bool
        ``[W, D]``, True where ``x - d >= 0`` (elsewhere the index points at a real element, column 0 of
        row x, whose value must be replaced by 0).
    """
    x = torch.arange(width, device=device).view(width, 1)
    source = x - torch.arange(num_disp, device=device).view(1, num_disp)  # [W, D]: right-image column x - d
    return (x * width + source.clamp(min=0)).reshape(-1), source >= 0


def correlation_volume(left: torch.Tensor, right: torch.Tensor, num_disp: int) -> torch.Tensor:
    """Vectorised correlation volume.

    All row-wise correlations come from one batched matmul, ``[W, C] @ [C, W]`` per image row; the band
    ``w - d`` for ``d < num_disp`` is then read out of each flattened row matrix by one index gather
    (:func:`band_index`, built from the width at run time), so the graph has a fixed number of nodes
    whatever ``num_disp`` is and exports to compact ONNX with dynamic sizes.

    Both operands enter the matmul as ``[B*H, W, C]`` and the right one is transposed by the matmul itself:
    OpenVINO then folds that transpose into its MatMul and, since its CPU plugin keeps features
    channels-last, needs no copy for either operand. (Without the reshape, the ONNX exporter merges the two
    permutes into one ``[0, 2, 1, 3]`` Transpose that OpenVINO has to run.) The gather replaced a pad /
    reshape / slice "skew" whose Pad and Slice ran on OpenVINO's reference kernels over the whole
    ``W x (W + D)`` matrix (docs/benchmarks.md has the per-layer figures).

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
    lt = left.permute(0, 2, 3, 1).reshape(b * h, w, c)
    rt = right.permute(0, 2, 3, 1).reshape(b * h, w, c)
    corr = torch.matmul(lt, rt.transpose(1, 2)) / c  # [B*H, W (left x), W (right x')]
    index, valid = band_index(w, num_disp, left.device)
    band = corr.reshape(b, h, w * w).index_select(2, index).reshape(b, h, w, num_disp)  # [B, H, W, D]
    band = torch.where(valid, band, band.new_zeros(()))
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
