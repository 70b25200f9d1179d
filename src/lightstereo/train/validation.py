"""Validation during training (EPE, D1, bad-N; the best checkpoint) and precise batch-norm statistics."""
from __future__ import annotations

import numpy as np
import torch

from .checkpoint import checkpoint_state, save_training_checkpoint
from .logs import fmt, jsonl_append, say
from .precision import autocast
from .state import Run


@torch.no_grad()
def recompute_bn_statistics(model: torch.nn.Module, batches, device: torch.device | str = "cpu") -> int:
    """Precise BN: set every BatchNorm's running mean and variance to their average over ``batches``.

    Training leaves running statistics that are an exponential average of the last few dozen small
    batches, so two checkpoints a few steps apart, or one at a vanishing learning rate, can score quite
    differently in eval mode. Averaging the batch statistics over many training batches, with the
    weights untouched, removes that noise. ``batches`` yields ``(left, right)`` float tensors
    (normalised as in training). Returns the number of batches used; the model's mode is restored.
    """
    bns = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    momenta = [m.momentum for m in bns]
    for m in bns:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the batches seen, each weighing the same
    was_training = model.training
    model.train()
    n = 0
    try:
        for left, right in batches:
            model(left.to(device), right.to(device))
            n += 1
    finally:
        for m, momentum in zip(bns, momenta):
            m.momentum = momentum
        model.train(was_training)
    if n == 0:
        raise ValueError("no batches to recompute BatchNorm statistics from")
    return n


@torch.no_grad()
def validate(model: torch.nn.Module, dataset, device: torch.device, max_disp: int, precision: str = "fp32",
             max_samples: int | None = None) -> dict:
    """EPE, D1 and bad-N over a dataset of sample dicts (batch 1, padded to 32 and cropped back).

    Metrics are those of :mod:`lightstereo.metrics` over ``valid & 0 < gt < max_disp``, averaged per image
    (the convention of the authors' SceneFlow numbers).
    """
    from ..data.transforms import PadToMultiple, ToTensor
    from ..metrics import MetricAccumulator
    from ..padding import Padding

    net = getattr(model, "module", model)
    was_training = net.training
    net.eval()
    to_tensor, pad = ToTensor(), PadToMultiple(32)
    acc = MetricAccumulator()
    n = len(dataset) if max_samples is None else min(len(dataset), int(max_samples))
    try:
        for i in range(n):
            raw = dataset[i]
            sample = pad(to_tensor({k: raw[k] for k in ("left", "right", "disp", "valid") if k in raw}))
            with autocast(device, precision):
                pred = net(sample["left"][None].to(device), sample["right"][None].to(device))
            pred = Padding(*sample["pad"].tolist()).crop(pred.float())[0, 0].cpu().numpy()
            acc.add(i, str(raw.get("name", i)), pred, np.asarray(raw["disp"]), raw.get("valid"), max_disp)
    finally:
        net.train(was_training)
    m = acc.per_image_mean()
    return {"epe": m["epe"], "d1": m["d1"], "bad1": m["bad1"], "bad2": m["bad2"], "bad3": m["bad3"],
            "n_images": n}



def run_validation(run: Run) -> None:
    """Validate on rank 0 (append to ``val.jsonl``, TensorBoard, keep ``best.ckpt`` by EPE); the other
    ranks wait. Nothing without a validation set."""
    if run.data.val_dataset is None:
        return
    run.sync_buffers()
    if run.dist.is_main:
        metrics = validate(run.net, run.data.val_dataset, run.device, int(run.cfg["model"]["max_disp"]),
                           run.precision, run.data.val_max_samples)
        jsonl_append(run.val_path, {"step": run.step, "epoch": run.epoch, **metrics})
        if run.writer is not None:
            for k in ("epe", "d1", "bad2"):
                if metrics[k] is not None:
                    run.writer.add_scalar(f"val/{k}", metrics[k], run.step)
        if metrics["epe"] is not None and (run.best_epe is None or metrics["epe"] < run.best_epe):
            run.best_epe = float(metrics["epe"])
            save_training_checkpoint(run.ckpt_dir / "best.ckpt", checkpoint_state(run))
        say(f"[val] step {run.step}: EPE {fmt(metrics['epe'])} px, D1 {fmt(metrics['d1'])} %, "
            f"bad2 {fmt(metrics['bad2'])} % on {metrics['n_images']} images")
    if run.dist.enabled:
        torch.distributed.barrier()
