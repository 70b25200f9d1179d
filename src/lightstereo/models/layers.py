"""Small building blocks shared by the backbone, the aggregation and the heads.

The module names (``block``, ``deconv``, ``conv``) follow the authors' release so that their
state dicts load key for key.
"""
from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn

ActFactory = Callable[[], nn.Module] | None
NormFactory = Callable[[int], nn.Module] | None


# oneDNN's bf16 depthwise kernel for narrow layers ("brdgmm", picked on AVX-512 / AMX CPUs) never
# returns from its JIT code generation for fewer than 24 channels in channels-last: seen on an Intel
# Sapphire Rapids with torch 2.15 for a 1x21 depthwise conv with 8, 12 or 16 channels, which is MSCA's
# widest strip at max_disp 32-92 (max_disp / 4 cost channels). 24 channels and more, fp32, and the
# contiguous layout all return at once.
BF16_DEPTHWISE_MIN_CHANNELS = 24


def _cpu_bf16_active(x: torch.Tensor) -> bool:
    """Whether a convolution of ``x`` would run in bf16 on the CPU (a bf16 tensor, or bf16 autocast)."""
    if x.device.type != "cpu":
        return False
    if x.dtype == torch.bfloat16:
        return True
    return torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16


class DepthwiseConv2d(nn.Conv2d):
    """A depthwise ``Conv2d`` (``groups == in_channels``) that never meets oneDNN's narrow bf16 kernel.

    On the CPU under bf16 (autocast or bf16 weights) a layer with fewer than
    :data:`BF16_DEPTHWISE_MIN_CHANNELS` channels runs in float32 in the contiguous layout, and its output
    is cast back to bf16, as the bf16 kernel would have returned it; every other case is a plain
    ``Conv2d``. Its parameters and state-dict keys are those of ``nn.Conv2d``.
    """

    def __init__(self, channels: int, kernel_size: int | tuple[int, int], stride: int | tuple[int, int] = 1,
                 padding: int | tuple[int, int] = 0, bias: bool = True) -> None:
        super().__init__(channels, channels, kernel_size, stride, padding, groups=channels, bias=bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.in_channels >= BF16_DEPTHWISE_MIN_CHANNELS or not _cpu_bf16_active(x):
            return super().forward(x)
        bias = None if self.bias is None else self.bias.float()
        with torch.autocast("cpu", enabled=False):
            out = self._conv_forward(x.float().contiguous(), self.weight.float(), bias)
        layout = torch.channels_last if x.is_contiguous(memory_format=torch.channels_last) else torch.contiguous_format
        return out.to(torch.bfloat16).contiguous(memory_format=layout)


def leaky_relu_02() -> nn.Module:
    return nn.LeakyReLU(negative_slope=0.2, inplace=True)


class ConvNormAct(nn.Module):
    """Conv2d or ConvTranspose2d (no bias) -> optional norm -> optional activation, in ``self.block``.

    ``norm_layer`` is called with the output channels and ``act_layer`` with no argument (timm's names).
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        kernel_size: int = 3,
        stride: int = 1,
        padding: int = 0,
        norm_layer: NormFactory = None,
        act_layer: ActFactory = None,
        padding_mode: str = "zeros",
        transpose: bool = False,
    ) -> None:
        super().__init__()
        conv = nn.ConvTranspose2d if transpose else nn.Conv2d
        layers: list[nn.Module] = [
            conv(in_channels, out_channels, kernel_size, stride, padding, bias=False, padding_mode=padding_mode)
        ]
        if norm_layer is not None:
            layers.append(norm_layer(out_channels))
        if act_layer is not None:
            layers.append(act_layer())
        self.block = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.block(x)


def DeconvNormAct(in_channels: int, out_channels: int, kernel_size: int = 4, stride: int = 2, padding: int = 1,
                  norm_layer: NormFactory = None, act_layer: ActFactory = None) -> ConvNormAct:
    """The 2x learned upsampling step: a transposed conv (k4, s2, p1 by default) + norm + act."""
    return ConvNormAct(in_channels, out_channels, kernel_size, stride, padding, norm_layer=norm_layer,
                       act_layer=act_layer, transpose=True)


class FPNLayer(nn.Module):
    """Top-down FPN step: upsample the coarse map 2x and fuse it with the finer skip map.

    ``cat([skip, upsampled])`` in that order, then a 3x3 conv back to ``skip_channels``.
    """

    def __init__(self, coarse_channels: int, skip_channels: int) -> None:
        super().__init__()
        self.deconv = DeconvNormAct(coarse_channels, skip_channels, 4, 2, 1,
                                    norm_layer=nn.BatchNorm2d, act_layer=leaky_relu_02)
        self.conv = ConvNormAct(skip_channels * 2, skip_channels, 3, 1, 1,
                                norm_layer=nn.BatchNorm2d, act_layer=leaky_relu_02)

    def forward(self, coarse: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        up = self.deconv(coarse)
        return self.conv(torch.cat([skip, up], dim=1))
