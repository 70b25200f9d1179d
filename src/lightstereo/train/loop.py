"""The training run from start to end: set-up in order, the loop over steps, and a clean shutdown."""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from ..utils import atomic_path, seed_everything
from .checkpoint import restore_run, resume_point, state_dict_hash, write_checkpoint
from .data import build_training_data, shutdown_loader
from .distributed import close_process_group, init_distributed
from .logs import StepWindow, log_step, prepare_outputs, progress_bar, say
from .model import build_model, build_optimisation
from .precision import check_precision, emulated_bf16_note, resolve_precision
from .signals import StopFlag, current_sigchld_handler, restore_sigchld_handler
from .state import Run
from .step import train_step
from .validation import run_validation


@dataclass
class TrainResult:
    """What :func:`train` did: the last step reached, whether the schedule ended, and why it stopped."""

    step: int
    total_steps: int
    finished: bool
    stop_reason: str
    last_checkpoint: Path | None
    best_epe: float | None


def train(cfg: dict, out_dir: str | os.PathLike, *, resume: str | None = None, train_dataset=None,
          val_dataset=None, progress: bool = True,
          continue_with: str = "continue with --resume auto") -> TrainResult:
    """Run (or resume) training as ``cfg`` describes, writing everything under ``out_dir``.

    Args:
        cfg: a merged config (:func:`build_config`).
        out_dir: the run folder.
        resume: None (a fresh run; refused if ``out_dir`` already holds one), ``"auto"`` (continue from
            ``out_dir/checkpoints/last.ckpt`` when present) or a checkpoint path.
        train_dataset, val_dataset: datasets of sample dicts to use instead of ``cfg["data"]`` specs.
        progress: show a tqdm bar on rank 0 (when stderr is a terminal).
        continue_with: what the line printed after a stop says to do next.

    Returns:
        A :class:`TrainResult`.

    Raises:
        ValueError / FileNotFoundError / CheckpointError: bad config, data or checkpoint.
        TrainingError: the loss stayed non-finite for ``train.max_nonfinite`` steps.
    """
    run, resume_path = _set_up(cfg, Path(out_dir), resume, train_dataset, val_dataset)
    bar = progress_bar(run, progress)
    stop = StopFlag(announce=run.dist.is_main)
    stop.install()
    _announce(run, resume_path)
    previous_sigchld = current_sigchld_handler()
    try:
        stop_reason = _run_steps(run, stop, bar)
        _finish(run)
    finally:
        stop.restore()
        shutdown_loader(run.data.loader)
        restore_sigchld_handler(previous_sigchld)
        if bar is not None:
            bar.close()
        if run.writer is not None:
            run.writer.close()
        close_process_group(run.dist)
    total = run.data.total_steps
    if stop_reason != "finished" and run.dist.is_main:
        say(f"stopped at step {run.step}/{total} ({stop_reason}); checkpoint {run.last_checkpoint}; "
            f"{continue_with}")
    return TrainResult(run.step, total, run.step >= total, stop_reason, run.last_checkpoint, run.best_epe)


def _set_up(cfg: dict, out_dir: Path, resume, train_dataset, val_dataset) -> tuple[Run, Path | None]:
    """Everything before the first step, in an order that keeps runs reproducible: the device and
    precision, the resume point, the seeded data and model, the optimiser, the checkpoint's state, the
    output folder."""
    t_cfg = cfg["train"]
    dist, device = init_distributed(t_cfg["device"])
    precision = resolve_precision(t_cfg["precision"], device)
    check_precision(precision, device)
    if t_cfg["threads"]:
        torch.set_num_threads(int(t_cfg["threads"]))
    resume_path, state = resume_point(resume, out_dir, cfg)
    seed_everything(int(t_cfg["seed"]))
    data = build_training_data(cfg, dist, device, train_dataset, val_dataset)
    setup = build_model(cfg, device, dist)
    optimizer, scheduler, scaler, max_lr = build_optimisation(t_cfg, setup.net, data.total_steps,
                                                              dist.world_size, precision, device)
    run = Run(cfg, out_dir, dist, device, precision, data, setup.model, setup.net, setup.memory_format,
              setup.average_bn_buffers, optimizer, scheduler, scaler, max_lr)
    if state is not None:
        restore_run(run, state, resume_path)
    del state
    prepare_outputs(run, fresh=resume_path is None)
    run.bn_buffers = [b for m in run.net.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)
                      for b in m.buffers()]
    run.frozen_norms = setup.frozen_norms
    return run, resume_path


def _announce(run: Run, resume_path: Path | None) -> None:
    if not run.dist.is_main:
        return
    t_cfg, data = run.cfg["train"], run.data
    if run.step:
        say(f"resumed from {resume_path} at step {run.step}/{data.total_steps}")
    note = emulated_bf16_note(t_cfg["precision"], run.device)
    if note:
        say(note)
    batch, world = int(t_cfg["batch_size"]), run.dist.world_size
    say(f"training {run.cfg['model']['name']} on {len(data.train_dataset)} samples, {world} process(es) on "
        f"{run.device}, batch {batch} x {world}, max lr {run.max_lr:.3g}, {data.total_steps} steps "
        f"({data.steps_per_epoch} per epoch), precision {run.precision}"
        f"{', channels-last' if run.memory_format == torch.channels_last else ''}"
        f"{', norm statistics frozen' if t_cfg['freeze_bn'] else ''}"
        f"{' (and their affine parameters)' if t_cfg['freeze_bn_affine'] else ''}")
    if data.mixture is not None:
        say(f"mixing {data.mixture.describe()}")


def _run_steps(run: Run, stop: StopFlag, bar) -> str:
    """Step until the schedule ends or something stops it; returns why it stopped (``"finished"``)."""
    t_cfg, data = run.cfg["train"], run.data
    max_seconds = float(t_cfg["max_minutes"]) * 60 if t_cfg["max_minutes"] else None
    stop_at = int(t_cfg["stop_at_step"]) if t_cfg["stop_at_step"] is not None else None
    val_every, ckpt_every = int(t_cfg["val_every"]), int(t_cfg["ckpt_every"])
    show_lines = run.dist.is_main and (bar is None or bar.disable)
    started = time.monotonic()
    deadline = started + max_seconds if max_seconds is not None else None
    window = StepWindow()
    stop_reason = "finished"
    while run.step < data.total_steps and stop_reason == "finished":
        epoch = run.step // data.steps_per_epoch
        data.sampler.set_epoch(epoch, run.step % data.steps_per_epoch)
        for sample in data.loader:
            outcome = train_step(run, sample, stop, deadline)
            if outcome.loss is not None:
                window.loss += outcome.loss
                window.n += 1
            window.samples += outcome.samples
            if bar is not None:
                bar.update(1)
            log_step(run, window, epoch, outcome.lr, started, bar, show_lines)
            if run.step % val_every == 0 or run.step == data.total_steps:
                run_validation(run)
            if outcome.stop_requested:
                stop_reason = f"signal {stop.signal_name or 'on another rank'}"
            elif stop_at is not None and run.step >= stop_at:
                stop_reason = f"stop_at_step {stop_at}"
            elif outcome.out_of_time:
                stop_reason = f"max_minutes {t_cfg['max_minutes']}"
            if stop_reason != "finished" or run.step % ckpt_every == 0 or run.step == data.total_steps:
                written = write_checkpoint(run, periodic=run.step % ckpt_every == 0)
                run.last_checkpoint = written or run.last_checkpoint
            if stop_reason != "finished" or run.step >= data.total_steps:
                break
    return stop_reason


def _finish(run: Run) -> None:
    """After the last step: the inference weights when the schedule ended, and the test aid's hashes."""
    run.sync_buffers()
    if run.step >= run.data.total_steps and run.dist.is_main:
        from ..models import save_checkpoint

        save_checkpoint(run.net, run.out_dir / "model.safetensors")
    if run.cfg["train"]["save_rank_hashes"]:
        with atomic_path(run.out_dir / f"rank{run.dist.rank}.sha256") as tmp:
            tmp.write_text(state_dict_hash(run.net) + "\n")
