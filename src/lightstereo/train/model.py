"""The network, optimiser and learning-rate schedule of a run, as its config gives them."""
from __future__ import annotations

from dataclasses import dataclass, field

import torch

from .distributed import DistInfo, wrap_for_ddp


@dataclass
class ModelSetup:
    """The network placed for training.

    Attributes:
        model: what the step calls (DistributedDataParallel under torchrun, else ``net`` itself).
        net: the bare network.
        memory_format: ``torch.channels_last`` or ``torch.contiguous_format`` (parameters and batches).
        average_bn_buffers: average the batch-norm statistics across ranks before use (CPU DDP).
        frozen_norms: the norm layers kept in eval mode (``train.freeze_bn``), else empty.
    """

    model: torch.nn.Module
    net: torch.nn.Module
    memory_format: torch.memory_format
    average_bn_buffers: bool
    frozen_norms: list[torch.nn.Module] = field(default_factory=list)

    @property
    def channels_last(self) -> bool:
        return self.memory_format == torch.channels_last


def build_model(cfg: dict, device: torch.device, dist: DistInfo) -> ModelSetup:
    """Create the network of ``cfg["model"]`` on ``device``, in the memory layout of ``train.channels_last``.

    channels-last (NHWC) is oneDNN's faster layout on the CPU, so ``None`` means on for the CPU and off
    on CUDA. Under torchrun the network is wrapped for DDP. With ``train.freeze_bn`` every norm layer
    (:func:`norm_layers`) is put in eval mode, and with ``train.freeze_bn_affine`` its scale and shift
    stop taking gradients.
    """
    from ..models import create_model

    m_cfg, t_cfg = cfg["model"], cfg["train"]
    model = create_model(m_cfg["name"], weights=m_cfg["weights"], max_disp=int(m_cfg["max_disp"]),
                         pretrained_backbone=m_cfg["pretrained_backbone"]).to(device)
    channels_last = (device.type == "cpu") if t_cfg["channels_last"] is None else bool(t_cfg["channels_last"])
    memory_format = torch.channels_last if channels_last else torch.contiguous_format
    model = model.to(memory_format=memory_format)  # before the optimiser sees the parameters
    model.train()
    if t_cfg["freeze_bn_affine"]:  # before DDP, which registers the parameters that take gradients
        for norm in norm_layers(model):
            norm.requires_grad_(False)
    net, average = model, False
    if dist.enabled:
        model, net, average = wrap_for_ddp(model, device, bool(t_cfg["sync_bn"]))
    frozen = norm_layers(net) if t_cfg["freeze_bn"] else []  # after DDP, whose SyncBatchNorm replaces them
    keep_in_eval(frozen)
    return ModelSetup(model, net, memory_format, average, frozen)


def norm_layers(net: torch.nn.Module) -> list[torch.nn.Module]:
    """Every batch-norm and instance-norm layer of ``net`` (timm's BatchNormAct2d and SyncBatchNorm included)."""
    return [m for m in net.modules() if isinstance(m, torch.nn.modules.batchnorm._NormBase)]


def keep_in_eval(norms: list[torch.nn.Module]) -> None:
    """Put ``norms`` in eval mode: they normalise by their running statistics and leave them unchanged.

    The rest of the network stays in train mode (its forward returns the training outputs). Called
    before every step, as validation puts the whole network back in train mode after it.
    """
    for norm in norms:
        norm.eval()


def build_optimisation(t_cfg: dict, net: torch.nn.Module, total_steps: int, world_size: int, precision: str,
                       device: torch.device):
    """AdamW, OneCycleLR and the grad scaler of the authors' recipe.

    The OneCycle peak is ``train.lr`` when set, else ``train.lr_per_sample`` x the effective batch
    (``batch_size`` x ``world_size``), the paper's rule.

    Returns:
        ``(optimizer, scheduler, scaler, max_lr)``; the scaler is enabled for fp16 only.
    """
    effective_batch = int(t_cfg["batch_size"]) * world_size
    max_lr = float(t_cfg["lr"]) if t_cfg["lr"] is not None else float(t_cfg["lr_per_sample"]) * effective_batch
    optimizer = torch.optim.AdamW(net.parameters(), lr=max_lr, weight_decay=float(t_cfg["weight_decay"]))
    pct_start = float(t_cfg["pct_start"])
    if abs(pct_start * total_steps - 1.0) < 1e-9:
        # OneCycleLR divides by the warm-up's length in steps minus one: a warm-up of exactly one step
        # (1 % of 100 steps, 5 % of 20) would divide by zero. A hair longer, step 0 warms up and step 1
        # starts the descent, as one step of warm-up means.
        pct_start = (1.0 + 1e-6) / total_steps
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=max_lr, total_steps=total_steps,
                                                    pct_start=pct_start,
                                                    cycle_momentum=bool(t_cfg["cycle_momentum"]))
    scaler = torch.amp.GradScaler(device.type, enabled=precision == "fp16")
    return optimizer, scheduler, scaler, max_lr
