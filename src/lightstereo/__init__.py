"""lightstereo: fast deep stereo matching with LightStereo (ICRA 2025)."""
__version__ = "0.1.0"

from .models import (CheckpointError, LightStereo, LightStereoConfig, create_model, list_models, load_model, model_config,
                     save_checkpoint)

__all__ = ["__version__", "LightStereo", "LightStereoConfig", "create_model", "list_models", "load_model", "model_config",
           "save_checkpoint", "CheckpointError", "StereoPredictor", "StereoResult", "PipelineConfig"]


def __getattr__(name):  # the predictor pulls in image I/O; load it only when asked for
    if name in ("StereoPredictor", "StereoResult"):
        from . import predict

        return getattr(predict, name)
    if name == "PipelineConfig":
        from .pipeline import PipelineConfig

        return PipelineConfig
    raise AttributeError(name)
