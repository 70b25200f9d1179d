"""The one configuration of the pipeline: which stages run, and each stage's settings.

    >>> PipelineConfig()                          # what `lightstereo predict` runs
    >>> PipelineConfig.preset("accurate")         # the default, with pairs of 640-1023 px upsampled too
    >>> PipelineConfig.preset("network")          # the network alone: the benchmarks' protocol
    >>> PipelineConfig().replace(refine="off")    # the default without the refinement

Every field has the value ``predict`` runs by default; ``StereoPredictor``, ``predict``, ``demo``,
``video`` and ``eval --pipeline`` all take this object.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from .denoise import NoiseConfig, parse_denoise
from .fuse import FuseConfig
from .refine import RefineConfig
from .scale import ACCURATE_UPSAMPLE_WIDTH, ScaleConfig, parse_scale

__all__ = ["PipelineConfig", "PRESETS", "ROW_MODES", "REFINE_MODES", "FUSE_MODES", "RowMode", "RefineMode",
           "FuseMode"]

RowMode = Literal["off", "check", "fix"]
RefineMode = Literal["off", "lr"]
FuseMode = Literal["off", "planes", "auto"]
ROW_MODES: tuple[str, ...] = ("off", "check", "fix")
REFINE_MODES: tuple[str, ...] = ("off", "lr")
FUSE_MODES: tuple[str, ...] = ("off", "planes", "auto")
PRESETS = ("default", "accurate", "network")


@dataclass(frozen=True, kw_only=True)
class PipelineConfig:
    """Which stages turn a pair into a disparity, in the order they run, and their settings.

    Attributes:
        rows: ``fix`` measures the right view's vertical offset and tilt (tracked corners) and moves it
            back when that is clear of the estimate's noise and the views match better moved; ``check``
            only measures (:attr:`StereoResult.row_offset`); ``off`` neither.
        denoise: ``auto`` smooths the views of a pair that reads as sensor noise over plain surface
            before the network; a number: a camera's noise in grey levels, every pair smoothed for it;
            ``off``: the views as given.
        scale: ``auto`` resizes each pair for the network after a first pass at its own size
            (:func:`lightstereo.pipeline.scale.auto_scale`); a factor resizes every pair by it; 1 runs
            the pair as given.
        refine: ``lr``: the pixels the network is unsure of, or that fail a left-right check (a
            mirrored pass), take the plane of their surface's sure pixels; ``off``: the network's answer.
        fuse: ``planes``: SGBM's answers where a model trusts them more, and planes through them
            (:func:`lightstereo.pipeline.fuse.fuse_planes`); ``auto``: ``planes`` with the package's
            ``synthetic`` weights, whose errors the model was fitted to, and with weights ``lightstereo
            adapt`` fine-tuned from them (their file says so); ``off`` with any other network.
        lr_check: mark the pixels whose left and right disparities disagree by more than
            ``lr_threshold`` px invalid (:attr:`StereoResult.valid`).
        lr_threshold: pixels.
        scaling, noise, refinement, fusion: the settings of the scale, denoise, refine and fuse stages.
    """

    rows: RowMode = "fix"
    denoise: Literal["off", "auto"] | float = "auto"
    scale: Literal["auto"] | float = "auto"
    refine: RefineMode = "lr"
    fuse: FuseMode = "auto"
    lr_check: bool = False
    lr_threshold: float = 1.0
    scaling: ScaleConfig = field(default_factory=ScaleConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    refinement: RefineConfig = field(default_factory=RefineConfig)
    fusion: FuseConfig = field(default_factory=FuseConfig)

    def __post_init__(self) -> None:
        # Validated and normalised here, so that every caller (API, CLI, video) refuses the same things.
        object.__setattr__(self, "scale", parse_scale(self.scale))
        object.__setattr__(self, "denoise", parse_denoise(self.denoise))
        for name, modes in (("rows", ROW_MODES), ("refine", REFINE_MODES), ("fuse", FUSE_MODES)):
            value = getattr(self, name)
            if value not in modes:
                hint = {("refine", "on"): " ('on' was removed: lr is the refinement)",
                        ("fuse", "sgbm"): " (sgbm, seed and hybrid were removed: planes is the fusion)",
                        ("fuse", "seed"): " (sgbm, seed and hybrid were removed: planes is the fusion)",
                        ("fuse", "hybrid"): " (sgbm, seed and hybrid were removed: planes is the fusion)"}
                raise ValueError(f"unknown {name} mode {value!r}; choose from {', '.join(modes)}"
                                 + hint.get((name, value), ""))
        object.__setattr__(self, "lr_check", bool(self.lr_check))
        if not self.lr_threshold >= 0.0:
            raise ValueError(f"lr_threshold must be a number of pixels >= 0, got {self.lr_threshold}")
        object.__setattr__(self, "lr_threshold", float(self.lr_threshold))

    @classmethod
    def preset(cls, name: str) -> PipelineConfig:
        """``default`` (what ``predict`` runs), ``accurate`` (the default with ``auto``'s upsampling up to
        1023 px wide, not only below 640: 640x480 frames with small disparities run again at up to twice
        the size, a pass at up to 4x the pixels; see :class:`~lightstereo.pipeline.scale.ScaleConfig`)
        or ``network`` (the network alone, at the pair's own size: ``rows``, ``denoise``, ``refine`` and
        ``fuse`` off, ``scale`` 1)."""
        if name == "default":
            return cls()
        if name == "accurate":
            return cls(scaling=ScaleConfig(no_upsample_width=ACCURATE_UPSAMPLE_WIDTH))
        if name == "network":
            return cls(rows="off", denoise="off", scale=1.0, refine="off", fuse="off")
        raise ValueError(f"unknown pipeline preset {name!r}; choose from {', '.join(PRESETS)}")

    def replace(self, **changes) -> PipelineConfig:
        """A copy with ``changes`` (validated as the constructor validates them)."""
        return replace(self, **changes)

    @property
    def network_only(self) -> bool:
        """Whether no stage runs besides the network's one pass at the pair's own size."""
        return (self.rows == "off" and self.denoise == "off" and self.scale == 1.0 and self.refine == "off"
                and self.fuse == "off" and not self.lr_check)

    @property
    def mirrored(self) -> bool:
        """Whether the right view's disparity is needed (a second, mirrored network pass)."""
        return self.lr_check or self.refine == "lr" or self.fuse != "off"

    def describe(self) -> str:
        """The stages in one line, as the commands print them."""
        if self.network_only:
            return "the network alone"
        parts = [f"rows {self.rows}", f"denoise {self.denoise:g}" if isinstance(self.denoise, float)
                 else f"denoise {self.denoise}", f"scale {self.scale:g}" if isinstance(self.scale, float)
                 else f"scale {self.scale}", f"refine {self.refine}", f"fuse {self.fuse}"]
        return ", ".join(parts) + (", left-right check" if self.lr_check else "")
