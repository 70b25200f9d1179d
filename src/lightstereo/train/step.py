"""One optimiser step: forward, loss, the all-rank decision to skip or stop, backward, clip, update."""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import torch

from .. import losses
from .logs import jsonl_append
from .model import keep_in_eval
from .precision import autocast
from .signals import StopFlag
from .state import Run


class TrainingError(RuntimeError):
    """Training cannot go on (e.g. the loss kept diverging); the message says why."""


@dataclass
class StepOutcome:
    """What one step did and what every rank agreed on after it.

    Attributes:
        loss: the step's loss, None when the step was skipped (non-finite loss on some rank).
        lr: the learning rate the step used.
        samples: samples the step consumed over all ranks.
        stop_requested: a stop signal arrived on some rank.
        out_of_time: ``train.max_minutes`` has passed on some rank.
    """

    loss: float | None
    lr: float
    samples: int
    stop_requested: bool
    out_of_time: bool


def train_step(run: Run, sample: dict, stop: StopFlag, deadline: float | None) -> StepOutcome:
    """Train on one batch and advance ``run.step`` and the schedule, taken or skipped.

    Args:
        run: the run; its model, optimiser, schedule and counters are updated in place.
        sample: a batch of the loader (``left``, ``right``, ``disp``, ``valid``).
        stop: this rank's stop flag, read after the forward pass (a signal during it counts for this step).
        deadline: ``time.monotonic()`` value after which the run stops, or None.

    Raises:
        TrainingError: the loss was non-finite for ``train.max_nonfinite`` steps in a row.
    """
    device, fmt = run.device, run.memory_format
    keep_in_eval(run.frozen_norms)  # train.freeze_bn: validation put them back in train mode
    left = sample["left"].to(device, non_blocking=True).contiguous(memory_format=fmt)
    right = sample["right"].to(device, non_blocking=True).contiguous(memory_format=fmt)
    gt = sample["disp"].to(device, non_blocking=True)
    valid = sample["valid"].to(device, non_blocking=True)
    # A diverging forward pass would also poison the batch-norm running statistics; keep a copy
    # (a few thousand numbers) so that a skipped step leaves the model exactly as it was.
    saved_buffers = [b.clone() for b in run.bn_buffers]
    with autocast(device, run.precision):
        disp, disp_quarter = run.model(left, right)
    loss = losses.lightstereo_loss(disp, disp_quarter, gt, int(run.cfg["model"]["max_disp"]), valid)
    # One collective per step decides for every rank: skip (non-finite on any rank) and stop.
    out_of_time = deadline is not None and time.monotonic() >= deadline
    flags = torch.tensor([0.0 if torch.isfinite(loss).item() else 1.0,
                          1.0 if stop.requested else 0.0, 1.0 if out_of_time else 0.0], device=device)
    if run.dist.enabled:
        torch.distributed.all_reduce(flags, op=torch.distributed.ReduceOp.MAX)
    skip, stop_now, out_of_time = (bool(f) for f in flags.tolist())
    if skip:
        _skip(run, saved_buffers)
        loss_value = None
    else:
        run.consecutive_nonfinite = 0
        loss_value = _update(run, loss)
    run.optimizer.zero_grad(set_to_none=True)
    lr = run.scheduler.get_last_lr()[0]
    with warnings.catch_warnings():
        # The schedule follows the step count, taken or skipped; torch warns when the very
        # first optimiser step was skipped.
        warnings.filterwarnings("ignore", message="Detected call of `lr_scheduler.step")
        run.scheduler.step()
    run.step += 1
    return StepOutcome(loss_value, lr, left.shape[0] * run.dist.world_size, stop_now, out_of_time)


def _update(run: Run, loss: torch.Tensor) -> float:
    grad_clip = run.cfg["train"]["grad_clip"]
    run.scaler.scale(loss).backward()
    if grad_clip:
        run.scaler.unscale_(run.optimizer)
        torch.nn.utils.clip_grad_value_(run.net.parameters(), float(grad_clip))
    run.scaler.step(run.optimizer)
    run.scaler.update()
    return float(loss.item())


def _skip(run: Run, saved_buffers: list[torch.Tensor]) -> None:
    with torch.no_grad():
        for b, saved in zip(run.bn_buffers, saved_buffers):
            b.copy_(saved)
    run.nonfinite_total += 1
    run.consecutive_nonfinite += 1
    if run.dist.is_main:
        jsonl_append(run.log_path, {"step": run.step + 1, "epoch": run.step // run.data.steps_per_epoch,
                                    "nonfinite_loss": True, "nonfinite_total": run.nonfinite_total})
    if run.consecutive_nonfinite >= int(run.cfg["train"]["max_nonfinite"]):
        raise TrainingError(f"the loss was non-finite for {run.consecutive_nonfinite} steps in a row "
                            f"(step {run.step + 1}); lower the learning rate or use fp32 "
                            f"(last good checkpoint: {run.last_checkpoint or 'none'})")
