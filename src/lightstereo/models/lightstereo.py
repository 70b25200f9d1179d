"""The LightStereo network, its config, and the registered variants that build it."""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from .aggregation import CostAggregation
from .backbone import BACKBONE_CHANNELS, Backbone
from .cost_volume import correlation_volume
from .heads import context_upsample, peak_confidence, soft_argmax
from .layers import ConvNormAct, FPNLayer, DeconvNormAct

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
SIZE_MULTIPLE = 32


@dataclass(frozen=True)
class LightStereoConfig:
    """Everything that fixes the architecture (stored in every checkpoint).

    Attributes:
        name: registered variant name, e.g. ``lightstereo_s``.
        backbone: timm model name of the feature trunk.
        aggregation_blocks: inverted-residual blocks at 1/4, 1/8, 1/16.
        expansion: expansion ratio of the aggregation blocks.
        max_disp: disparity search range in full-resolution pixels (multiple of 4).
        left_attention: MSCA gating by left features.
    """

    name: str
    backbone: str
    aggregation_blocks: tuple[int, int, int]
    expansion: int
    max_disp: int = 192
    left_attention: bool = True

    def __post_init__(self) -> None:
        if self.max_disp <= 0 or self.max_disp % 4:
            raise ValueError(f"max_disp must be a positive multiple of 4, got {self.max_disp}")
        if self.backbone not in BACKBONE_CHANNELS:
            raise ValueError(f"unknown backbone {self.backbone!r}")
        object.__setattr__(self, "aggregation_blocks", tuple(int(b) for b in self.aggregation_blocks))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "LightStereoConfig":
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - fields
        if unknown:
            raise ValueError(f"unknown config fields {sorted(unknown)}")
        return cls(**d)


class LightStereo(nn.Module):
    """LightStereo (Guo et al., ICRA 2025).

    ``forward(left, right)`` takes ImageNet-normalised ``[B, 3, H, W]`` float images with H and W
    multiples of 32 and returns the left-view disparity in pixels ``[B, 1, H, W]``; in train mode it
    returns ``(disparity, disparity_quarter_upsampled)`` for the auxiliary loss.
    """

    def __init__(self, config: LightStereoConfig, pretrained_backbone: bool | str | os.PathLike = False) -> None:
        super().__init__()
        self.config = config
        self.num_disp = config.max_disp // 4
        self.backbone = Backbone(config.backbone, pretrained_backbone)
        c4, c8, c16, _ = self.backbone.channels
        self.cost_agg = CostAggregation(self.num_disp, config.aggregation_blocks, config.expansion,
                                        (c4, c8, c16), config.left_attention)
        # Context upsampling weights from left features at 1/4 and a light image stem at 1/2.
        self.refine_1 = nn.Sequential(
            ConvNormAct(c4, 24, 3, 1, 1, norm_layer=nn.InstanceNorm2d, act_layer=nn.LeakyReLU),
            ConvNormAct(24, 24, 3, 1, 1, norm_layer=nn.InstanceNorm2d, act_layer=nn.ReLU))
        self.stem_2 = nn.Sequential(
            ConvNormAct(3, 16, 3, 2, 1, norm_layer=nn.BatchNorm2d, act_layer=nn.LeakyReLU),
            ConvNormAct(16, 16, 3, 1, 1, norm_layer=nn.BatchNorm2d, act_layer=nn.ReLU))
        self.refine_2 = FPNLayer(24, 16)
        self.refine_3 = DeconvNormAct(16, 9, 4, 2, 1)

    @staticmethod
    def check_inputs(left: torch.Tensor, right: torch.Tensor) -> None:
        if torch.jit.is_tracing() or torch.jit.is_scripting() or torch.compiler.is_compiling():
            return
        if left.dim() != 4 or left.shape[1] != 3 or left.shape != right.shape:
            raise ValueError(f"left and right must both be [B, 3, H, W] of one shape, got "
                             f"{tuple(left.shape)} and {tuple(right.shape)}")
        h, w = left.shape[-2:]
        if h % SIZE_MULTIPLE or w % SIZE_MULTIPLE:
            raise ValueError(f"input height and width must be multiples of {SIZE_MULTIPLE}, got {h}x{w} "
                             f"(pad the images, e.g. with lightstereo.StereoPredictor which pads and crops back)")

    def _run(self, left: torch.Tensor,
             right: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(disp [B,1,H,W], disp_quarter [B,1,H/4,W/4], prob [B,D/4,H/4,W/4], spx [B,9,H,W])``."""
        self.check_inputs(left, right)
        b = left.shape[0]
        # One backbone call for both views (batch 2B): half the kernel launches, better CPU utilisation.
        features = self.backbone(torch.cat([left, right], 0))
        feat_left = [f[:b] for f in features]
        cost = correlation_volume(feat_left[0], features[0][b:], self.num_disp)  # [B, D/4, H/4, W/4]
        cost = self.cost_agg(cost, feat_left)  # [B, D/4, H/4, W/4]
        # Softmax and expectation in float32 even under autocast: CPU autocast keeps softmax in bf16, whose
        # 8-bit mantissa quantises a disparity near 40 candidates to 0.25 (1 px at full resolution).
        prob = F.softmax(cost.float(), dim=1)
        disp_quarter = soft_argmax(prob)  # [B, 1, H/4, W/4], in 1/4-resolution pixels
        spx = self.refine_1(feat_left[0])
        spx = self.refine_2(spx, self.stem_2(left))
        spx = F.softmax(self.refine_3(spx).float(), dim=1)  # [B, 9, H, W]
        disp = context_upsample(disp_quarter * 4.0, spx)  # [B, 1, H, W]
        return disp, disp_quarter, prob, spx

    def forward(self, left: torch.Tensor, right: torch.Tensor) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        disp, disp_quarter, _, _ = self._run(left, right)
        if self.training:
            disp_4 = F.interpolate(disp_quarter, size=left.shape[-2:], mode="bilinear", align_corners=False) * 4.0
            return disp, disp_4
        return disp

    @torch.no_grad()
    def infer(self, left: torch.Tensor, right: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Disparity ``[B, 1, H, W]`` (pixels) and confidence ``[B, 1, H, W]`` in [0, 1].

        Confidence is the matching distribution's mass within one candidate of its peak, upsampled
        with the same learned context weights as the disparity.
        """
        disp, _, prob, spx = self._run(left, right)
        conf = context_upsample(peak_confidence(prob), spx).clamp(0, 1)
        return disp, conf


# ----------------------------------------------------------------------------------------- registry
#
# As in timm, a variant is a registered function that builds it, its architecture in the decorator beside
# it: the name alone fixes the network, and the config is had without building one (model_config).
# Weights are loaded by lightstereo.models.create_model, which calls the builder: weights.py builds on
# this module, so a builder here cannot reach it without an import cycle.

ModelBuilder = Callable[..., LightStereo]

_MODELS: dict[str, ModelBuilder] = {}
_ARCHITECTURES: dict[str, LightStereoConfig] = {}


def register_model(**architecture: Any) -> Callable[[ModelBuilder], ModelBuilder]:
    """Register the decorated builder as the variant named after it.

    Args:
        **architecture: the variant's :class:`LightStereoConfig` fields but ``name`` (the builder's) and
            ``max_disp`` (the builder's argument).
    """

    def register(builder: ModelBuilder) -> ModelBuilder:
        _ARCHITECTURES[builder.__name__] = LightStereoConfig(builder.__name__, **architecture)
        _MODELS[builder.__name__] = builder
        return builder

    return register


@register_model(backbone="mobilenetv2_100", aggregation_blocks=(1, 2, 4), expansion=4)
def lightstereo_s(max_disp: int = 192, pretrained_backbone: bool | str | os.PathLike = False) -> LightStereo:
    """LightStereo-S: MobileNetV2 trunk, 3.4 M parameters, random weights (create_model loads some)."""
    return LightStereo(model_config("lightstereo_s", max_disp), pretrained_backbone)


# The paper's text says (4, 8, 14); its tables and the authors' release use (4, 8, 16).
@register_model(backbone="mobilenetv2_100", aggregation_blocks=(4, 8, 16), expansion=4)
def lightstereo_m(max_disp: int = 192, pretrained_backbone: bool | str | os.PathLike = False) -> LightStereo:
    """LightStereo-M: MobileNetV2 trunk, 7.6 M parameters, random weights (create_model loads some)."""
    return LightStereo(model_config("lightstereo_m", max_disp), pretrained_backbone)


@register_model(backbone="mobilenetv2_100", aggregation_blocks=(8, 16, 32), expansion=8)
def lightstereo_l(max_disp: int = 192, pretrained_backbone: bool | str | os.PathLike = False) -> LightStereo:
    """LightStereo-L: MobileNetV2 trunk, 24.3 M parameters, random weights (create_model loads some)."""
    return LightStereo(model_config("lightstereo_l", max_disp), pretrained_backbone)


# Released as "lightstereo_lx": L's aggregation on an EfficientNetV2-S trunk.
@register_model(backbone="efficientnetv2_rw_s", aggregation_blocks=(8, 16, 32), expansion=8)
def lightstereo_h(max_disp: int = 192, pretrained_backbone: bool | str | os.PathLike = False) -> LightStereo:
    """LightStereo-H: EfficientNetV2-S trunk, 45.6 M parameters, random weights (create_model loads some)."""
    return LightStereo(model_config("lightstereo_h", max_disp), pretrained_backbone)


def list_models() -> list[str]:
    """Registered variant names."""
    return sorted(_MODELS)


def canonical_name(name: str) -> str:
    key = name.strip().lower().replace("-", "_")
    if key not in _MODELS:
        raise ValueError(f"unknown model {name!r}; available: {', '.join(list_models())}")
    return key


def model_builder(name: str) -> ModelBuilder:
    """The registered function that builds variant ``name`` (``lightstereo-s`` also accepted)."""
    return _MODELS[canonical_name(name)]


def model_config(name: str, max_disp: int = 192) -> LightStereoConfig:
    return dataclasses.replace(_ARCHITECTURES[canonical_name(name)], max_disp=max_disp)
