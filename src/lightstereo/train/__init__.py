"""Training: recipes, the loop, checkpoints and resumption, and DDP through torchrun.

A run is fixed by its merged config (``DEFAULT_CONFIG`` < recipe YAML < command-line overrides), saved to
``OUT/config.yaml``. The loop follows the authors' recipe: AdamW, OneCycleLR, smooth-L1 on the full and
the upsampled 1/4 disparity (:func:`lightstereo.losses.lightstereo_loss`), gradient clipping by value.

Reproducibility and exact resumption: the order of samples and each sample's augmentation are pure
functions of ``(seed, epoch, position)`` (:class:`ResumableBatchSampler` hands ``(index, seed)`` pairs to
the dataset wrapper), and a checkpoint holds the model, optimiser, scheduler, grad scaler, step and RNG
states. A run stopped at step k and resumed therefore follows the same trajectory as one that never
stopped (bit for bit on CPU).

Outputs under ``OUT``: ``config.yaml``, ``log.jsonl`` (one JSON object per logged step), ``val.jsonl``,
``checkpoints/last.ckpt``, ``checkpoints/step_XXXXXXX.ckpt`` (the last K), ``checkpoints/best.ckpt``
(lowest validation EPE), ``model.safetensors`` (inference weights at the end), TensorBoard events in
``OUT/tb`` when ``tensorboard`` is installed.

The modules, one job each: :mod:`.config` (defaults, recipes, overrides, checks), :mod:`.data` (datasets
from specs, the resumable sampler, the loader), :mod:`.model` (network, optimiser and schedule),
:mod:`.precision`, :mod:`.step` (one optimiser step), :mod:`.checkpoint` (saving, resuming, RNG state),
:mod:`.distributed` (torchrun process groups, DDP), :mod:`.signals` (Ctrl-C / SIGTERM), :mod:`.logs`
(jsonl, TensorBoard, progress), :mod:`.validation`, and :mod:`.loop`, which runs them in order.
"""
from .checkpoint import (CHECKPOINT_FORMAT, load_training_checkpoint, save_training_checkpoint,
                         state_dict_hash)
from .config import (DEFAULT_CONFIG, PRECISIONS, build_config, check_config, deep_merge, dump_config,
                     load_recipe, parse_override, set_dotted)
from .data import (AugmentedDataset, ResumableBatchSampler, TrainingData, build_dataset_from_spec,
                   build_datasets, build_training_data, training_batches)
from .distributed import DistInfo, init_distributed
from .loop import TrainResult, train
from .precision import resolve_precision
from .step import TrainingError
from .validation import recompute_bn_statistics, validate

__all__ = [
    "CHECKPOINT_FORMAT", "DEFAULT_CONFIG", "PRECISIONS", "AugmentedDataset", "DistInfo", "ResumableBatchSampler",
    "TrainResult", "TrainingData", "TrainingError", "build_config", "build_dataset_from_spec", "build_datasets",
    "build_training_data", "check_config", "deep_merge", "dump_config", "init_distributed", "load_recipe",
    "load_training_checkpoint", "parse_override", "recompute_bn_statistics", "resolve_precision",
    "save_training_checkpoint", "set_dotted", "state_dict_hash", "train", "training_batches", "validate",
]
