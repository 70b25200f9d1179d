"""Distributed training through torchrun: the process group, DDP wrapping, and batch-norm buffers on CPU."""
from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from ..utils import resolve_device


def average_bn_buffers(model: torch.nn.Module, world_size: int) -> None:
    """All-reduce-average the running mean/var of every batch-norm layer (CPU DDP, no SyncBatchNorm)."""
    tensors = [b for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)
               for b in (m.running_mean, m.running_var) if b is not None]
    if not tensors:
        return
    flat = torch.cat([t.reshape(-1) for t in tensors])
    torch.distributed.all_reduce(flat)
    flat /= world_size
    offset = 0
    for t in tensors:
        t.copy_(flat[offset:offset + t.numel()].view_as(t))
        offset += t.numel()


@dataclass
class DistInfo:
    """This process's place in the run: its global and node-local rank, and the number of processes."""

    rank: int = 0
    local_rank: int = 0
    world_size: int = 1

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed(device_request: str) -> tuple[DistInfo, torch.device]:
    """Join the process group torchrun describes in the environment (nothing when not under torchrun)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    info = DistInfo(int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0")), world)
    if device_request in (None, "", "auto") and torch.cuda.is_available():
        device = torch.device("cuda", info.local_rank)
    else:
        device = resolve_device(device_request)
        if device.type == "cuda" and device.index is None:
            device = torch.device("cuda", info.local_rank)
    if device.type == "cuda":
        torch.cuda.set_device(device)
        torch.backends.cudnn.benchmark = True  # fixed crop size: the autotuned kernels are reused every step
    if info.enabled and not torch.distributed.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        torch.distributed.init_process_group(backend=backend)
    return info, device



def wrap_for_ddp(model: torch.nn.Module, device: torch.device, sync_bn: bool) -> tuple[torch.nn.Module,
                                                                                        torch.nn.Module, bool]:
    """Wrap ``model`` in DistributedDataParallel for the device.

    Returns:
        ``(model, net, average_bn_buffers)``: the module the step calls, the bare network inside it, and
        whether the batch-norm running statistics must be averaged across ranks before use (CPU).
    """
    net = model
    if device.type == "cuda":
        if sync_bn:
            from timm.layers import convert_sync_batchnorm  # also converts timm's fused BatchNormAct2d

            model = net = convert_sync_batchnorm(model)
        return torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index]), net, False
    # SyncBatchNorm is CUDA-only. On CPU each rank normalises by its own batch and the running
    # statistics are averaged across ranks whenever they are used or saved; the running averages
    # are linear in the batch statistics, so averaging late equals averaging every step.
    return torch.nn.parallel.DistributedDataParallel(model, broadcast_buffers=False), net, True


def close_process_group(dist: DistInfo) -> None:
    """Wait for every rank, then leave the process group (nothing outside torchrun)."""
    if dist.enabled and torch.distributed.is_initialized():
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()
