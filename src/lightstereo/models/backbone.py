"""Feature extraction: a timm MobileNetV2 / EfficientNetV2 trunk and an FPN back to 1/4 resolution."""
from __future__ import annotations

import os
from pathlib import Path

import torch
from torch import nn

from .layers import ConvNormAct, FPNLayer

# Output channels of the trunk at 1/4, 1/8, 1/16, 1/32 for the stages the network uses.
BACKBONE_CHANNELS: dict[str, tuple[int, int, int, int]] = {
    "mobilenetv2_100": (24, 32, 96, 160),
    "efficientnetv2_rw_s": (48, 64, 160, 272),
}


class BackboneWeightsError(RuntimeError):
    """ImageNet weights for the backbone could not be obtained."""


def _create_timm_trunk(name: str, pretrained: bool | str | os.PathLike) -> nn.Module:
    import timm

    if isinstance(pretrained, (str, os.PathLike)) and not isinstance(pretrained, bool):
        path = Path(pretrained)
        if not path.is_file():
            raise BackboneWeightsError(f"backbone weights file not found: {path}")
        try:
            return timm.create_model(name, pretrained=True, pretrained_cfg_overlay={"file": str(path)})
        except Exception as exc:  # timm raises several types for a bad file
            raise BackboneWeightsError(f"could not load backbone weights from {path}: {exc}") from exc
    if not pretrained:
        return timm.create_model(name, pretrained=False)
    try:
        return timm.create_model(name, pretrained=True)
    except Exception as exc:  # offline, hub unreachable, cache missing
        raise BackboneWeightsError(
            f"could not fetch ImageNet weights for {name} (offline?): {type(exc).__name__}. "
            f"Download timm/{name}.* from the Hugging Face hub and pass its local path as "
            "pretrained_backbone=PATH, or use pretrained_backbone=False."
        ) from exc


class Backbone(nn.Module):
    """timm trunk + FPN.

    Returns left-image features ``[p4, p8, p16, c32]`` with channels ``BACKBONE_CHANNELS[name]``
    at 1/4, 1/8, 1/16 and 1/32 of the input resolution.
    """

    def __init__(self, name: str = "mobilenetv2_100", pretrained: bool | str | os.PathLike = False) -> None:
        super().__init__()
        if name not in BACKBONE_CHANNELS:
            raise ValueError(f"unknown backbone {name!r}; choose from {sorted(BACKBONE_CHANNELS)}")
        trunk = _create_timm_trunk(name, pretrained)
        c4, c8, c16, c32 = BACKBONE_CHANNELS[name]
        self.channels = (c4, c8, c16, c32)
        self.conv_stem = trunk.conv_stem
        self.bn1 = trunk.bn1  # BatchNormAct2d: holds the stem activation in timm >= 0.9
        self.act1 = getattr(trunk, "act1", nn.Identity())
        # Slicing an nn.Sequential keeps the original indices (block3.3, block3.4), as in the release.
        self.block0 = trunk.blocks[0]
        self.block1 = trunk.blocks[1]
        self.block2 = trunk.blocks[2]
        self.block3 = trunk.blocks[3:5]
        self.block4 = trunk.blocks[5]
        self.fpn_layer4 = FPNLayer(c32, c16)
        self.fpn_layer3 = FPNLayer(c16, c8)
        self.fpn_layer2 = FPNLayer(c8, c4)
        self.out_conv = ConvNormAct(c4, c4, 3, 1, 1, norm_layer=nn.InstanceNorm2d, padding_mode="replicate")

    def forward(self, images: torch.Tensor) -> list[torch.Tensor]:
        x = self.act1(self.bn1(self.conv_stem(images)))  # [B, C, H/2, W/2]
        x = self.block0(x)
        c4 = self.block1(x)  # [B, c4, H/4, W/4]
        c8 = self.block2(c4)  # [B, c8, H/8, W/8]
        c16 = self.block3(c8)  # [B, c16, H/16, W/16]
        c32 = self.block4(c16)  # [B, c32, H/32, W/32]
        p16 = self.fpn_layer4(c32, c16)
        p8 = self.fpn_layer3(p16, c8)
        p4 = self.out_conv(self.fpn_layer2(p8, c4))
        return [p4, p8, p16, c32]
