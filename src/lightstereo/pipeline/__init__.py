"""The stages that turn a rectified pair into a disparity, each in a module of its own, in the order
:class:`~lightstereo.pipeline.run.Pipeline` runs them:

============  =====================================================================================
``rows``      the right view's vertical offset and tilt measured, and moved back (:mod:`.rows`)
``denoise``   noisy plain pairs smoothed within their edges before the network (:mod:`.denoise`)
``scale``     the factor a pair is resized by for the network, ``auto`` after a first pass (:mod:`.scale`)
``network``   the network's plain and mirrored passes at that scale (:mod:`.passes`)
``refine``    unsure and left-right-inconsistent pixels take their surface's plane (:mod:`.refine`)
``fuse``      OpenCV's semi-global matching (:mod:`.sgbm`) where a model trusts it more, and planes
              through its answers (:mod:`.fuse`)
============  =====================================================================================

One configuration, :class:`PipelineConfig`, says which run and with what settings; its defaults are
what ``lightstereo predict`` runs, and ``StereoPredictor``, ``predict``, ``demo``, ``video`` and
``eval --pipeline`` all take it. ``PipelineConfig.preset("network")`` is the network alone;
``PipelineConfig.preset("accurate")`` the default with pairs up to 1023 px wide upsampled, not only
those under 640 (``--preset accurate``).
"""
from .denoise import NoiseConfig
from .fuse import FuseConfig, FusionInputs
from .refine import RefineConfig, lr_consistency
from .run import STAGES, Pipeline, PipelineOutput
from .scale import ScaleConfig
from .settings import PRESETS, PipelineConfig

__all__ = ["PipelineConfig", "PRESETS", "STAGES", "Pipeline", "PipelineOutput", "ScaleConfig", "NoiseConfig",
           "RefineConfig", "FuseConfig", "FusionInputs", "lr_consistency"]
