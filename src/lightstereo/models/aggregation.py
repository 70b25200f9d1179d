"""2D cost aggregation: an inverted-residual hourglass over 1/4, 1/8, 1/16, gated by MSCA.

The disparity candidates are the channels of a 2D feature map ``[B, D, H/4, W/4]``; the inverted
residual blocks expand those channels ("channel boost", paper Sec. III-A) before a depthwise 3x3.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .layers import DepthwiseConv2d


class InvertedResidual(nn.Module):
    """MobileNetV2 block: 1x1 expand -> ReLU6 -> 3x3 depthwise -> ReLU6 -> 1x1 linear project."""

    def __init__(self, in_channels: int, out_channels: int, stride: int, expansion: int) -> None:
        super().__init__()
        if stride not in (1, 2):
            raise ValueError(f"stride must be 1 or 2, got {stride}")
        hidden = in_channels * expansion
        self.use_residual = stride == 1 and in_channels == out_channels
        self.pwconv = nn.Sequential(
            nn.Conv2d(in_channels, hidden, 1, 1, 0, bias=False), nn.BatchNorm2d(hidden), nn.ReLU6(inplace=True))
        self.dwconv = nn.Sequential(
            DepthwiseConv2d(hidden, 3, stride, 1, bias=False), nn.BatchNorm2d(hidden),
            nn.ReLU6(inplace=True))
        # "pwliner" (sic) is the authors' name for the linear projection; kept for checkpoint parity.
        self.pwliner = nn.Sequential(nn.Conv2d(hidden, out_channels, 1, 1, 0, bias=False), nn.BatchNorm2d(out_channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.pwliner(self.dwconv(self.pwconv(x)))
        return x + out if self.use_residual else out


class MSCA(nn.Module):
    """Multi-scale convolutional attention (paper Sec. III-B, after SegNeXt).

    Left features are projected to the cost channels, passed through depthwise strip convolutions
    (1x7/7x1, 1x11/11x1, 1x21/21x1) summed with the projection, mixed by a 1x1 conv, and multiply the cost.
    """

    def __init__(self, cost_channels: int, feature_channels: int) -> None:
        super().__init__()
        dim = cost_channels
        self.conv0 = nn.Conv2d(feature_channels, dim, 1)
        self.conv0_1 = DepthwiseConv2d(dim, (1, 7), padding=(0, 3))
        self.conv0_2 = DepthwiseConv2d(dim, (7, 1), padding=(3, 0))
        self.conv1_1 = DepthwiseConv2d(dim, (1, 11), padding=(0, 5))
        self.conv1_2 = DepthwiseConv2d(dim, (11, 1), padding=(5, 0))
        self.conv2_1 = DepthwiseConv2d(dim, (1, 21), padding=(0, 10))
        self.conv2_2 = DepthwiseConv2d(dim, (21, 1), padding=(10, 0))
        self.conv3 = nn.Conv2d(dim, dim, 1)

    def forward(self, cost: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        attn = self.conv0(features)
        attn = (attn + self.conv0_2(self.conv0_1(attn)) + self.conv1_2(self.conv1_1(attn))
                + self.conv2_2(self.conv2_1(attn)))
        return self.conv3(attn) * cost


class CostAggregation(nn.Module):
    """Encoder-decoder over the cost volume.

    Args:
        num_disp: channels of the cost volume (max_disp // 4).
        blocks: inverted-residual blocks at 1/4, 1/8, 1/16.
        expansion: expansion ratio of every block.
        feature_channels: left-feature channels at 1/4, 1/8, 1/16 (for MSCA).
        left_attention: gate each scale with MSCA of the left features.
    """

    def __init__(self, num_disp: int, blocks: tuple[int, int, int], expansion: int,
                 feature_channels: tuple[int, int, int], left_attention: bool = True) -> None:
        super().__init__()
        c = num_disp
        self.left_attention = left_attention
        self.conv0 = nn.Sequential(*[InvertedResidual(c, c, 1, expansion) for _ in range(blocks[0])])
        self.conv1 = InvertedResidual(c, 2 * c, 2, expansion)
        self.conv2 = nn.Sequential(*[InvertedResidual(2 * c, 2 * c, 1, expansion) for _ in range(blocks[1] - 1)])
        self.conv3 = InvertedResidual(2 * c, 4 * c, 2, expansion)
        self.conv4 = nn.Sequential(*[InvertedResidual(4 * c, 4 * c, 1, expansion) for _ in range(blocks[2] - 1)])
        self.conv5 = nn.Sequential(
            nn.ConvTranspose2d(4 * c, 2 * c, 3, stride=2, padding=1, output_padding=1, bias=False),
            nn.BatchNorm2d(2 * c))
        self.conv6 = nn.Sequential(
            nn.ConvTranspose2d(2 * c, c, 3, stride=2, padding=1, output_padding=1, bias=False),
            nn.BatchNorm2d(c))
        self.redir1 = InvertedResidual(c, c, 1, expansion)
        self.redir2 = InvertedResidual(2 * c, 2 * c, 1, expansion)
        if left_attention:
            self.att0 = MSCA(c, feature_channels[0])
            self.att2 = MSCA(2 * c, feature_channels[1])
            self.att4 = MSCA(4 * c, feature_channels[2])

    def forward(self, cost: torch.Tensor, features: list[torch.Tensor]) -> torch.Tensor:
        x = self.conv0(cost)  # [B, D, H/4, W/4]
        if self.left_attention:
            x = self.att0(x, features[0])
        x8 = self.conv2(self.conv1(x))  # [B, 2D, H/8, W/8]
        if self.left_attention:
            x8 = self.att2(x8, features[1])
        x16 = self.conv4(self.conv3(x8))  # [B, 4D, H/16, W/16]
        if self.left_attention:
            x16 = self.att4(x16, features[2])
        y8 = F.relu(self.conv5(x16) + self.redir2(x8), inplace=True)
        return F.relu(self.conv6(y8) + self.redir1(x), inplace=True)  # [B, D, H/4, W/4]
