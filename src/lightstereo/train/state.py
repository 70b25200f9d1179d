"""The state of one training run, shared by the step, checkpointing, validation and logging."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from .data import TrainingData
from .distributed import DistInfo, average_bn_buffers


@dataclass
class Run:
    """Everything a run holds between steps.

    ``model`` is what the step calls (DistributedDataParallel under torchrun); ``net`` is the bare
    network inside it, whose weights are saved. ``step``, ``best_epe`` and ``nonfinite_total`` are
    checkpointed; ``consecutive_nonfinite`` and ``last_checkpoint`` live for the process only.
    """

    cfg: dict
    out_dir: Path
    dist: DistInfo
    device: torch.device
    precision: str
    data: TrainingData
    model: torch.nn.Module
    net: torch.nn.Module
    memory_format: torch.memory_format
    average_bn_buffers: bool
    optimizer: torch.optim.Optimizer
    scheduler: Any
    scaler: torch.amp.GradScaler
    max_lr: float
    step: int = 0
    best_epe: float | None = None
    nonfinite_total: int = 0
    consecutive_nonfinite: int = 0
    last_checkpoint: Path | None = None
    writer: Any = None  # a TensorBoard SummaryWriter on rank 0, when enabled
    bn_buffers: list[torch.Tensor] = field(default_factory=list)
    frozen_norms: list[torch.nn.Module] = field(default_factory=list)  # train.freeze_bn's layers

    @property
    def ckpt_dir(self) -> Path:
        return self.out_dir / "checkpoints"

    @property
    def last_path(self) -> Path:
        return self.ckpt_dir / "last.ckpt"

    @property
    def log_path(self) -> Path:
        return self.out_dir / "log.jsonl"

    @property
    def val_path(self) -> Path:
        return self.out_dir / "val.jsonl"

    @property
    def epoch(self) -> int:
        """The epoch of the last completed step (0 before any)."""
        return max(self.step - 1, 0) // self.data.steps_per_epoch

    def sync_buffers(self) -> None:
        """Make the batch-norm running statistics the same on every rank before they are used or saved."""
        if self.average_bn_buffers:
            average_bn_buffers(self.net, self.dist.world_size)
