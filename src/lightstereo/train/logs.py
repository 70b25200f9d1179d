"""What a run reports: ``log.jsonl`` / ``val.jsonl``, TensorBoard events, the progress bar and printed lines."""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..utils import atomic_path
from .config import dump_config
from .state import Run


def jsonl_append(path: Path, record: dict) -> None:
    with open(path, "a") as fh:
        fh.write(json.dumps(record) + "\n")


def _truncate_jsonl(path: Path, max_step: int) -> None:
    """Drop log lines past the resumed step: an interrupted run may have logged beyond its checkpoint."""
    if not path.exists():
        return
    keep = []
    for line in path.read_text().splitlines():
        try:
            if int(json.loads(line).get("step", 0)) <= max_step:
                keep.append(line)
        except (ValueError, AttributeError):
            continue
    with atomic_path(path) as tmp:
        tmp.write_text("".join(l + "\n" for l in keep))


def prepare_outputs(run: Run, fresh: bool) -> None:
    """On rank 0: create the run folder, write its config, drop log lines a resumed run will write again
    (or the old logs of a fresh run) and open the TensorBoard writer.

    Args:
        run: the run, at the step it starts from.
        fresh: no checkpoint was resumed from.
    """
    if not run.dist.is_main:
        return
    run.ckpt_dir.mkdir(parents=True, exist_ok=True)
    dump_config(run.cfg, run.out_dir / "config.yaml")
    if run.step > 0:
        _truncate_jsonl(run.log_path, run.step)
        _truncate_jsonl(run.val_path, run.step)
    elif fresh:
        for p in (run.log_path, run.val_path):
            p.unlink(missing_ok=True)
    if run.cfg["train"]["tensorboard"]:
        try:
            from torch.utils.tensorboard import SummaryWriter

            # On a resume, TensorBoard drops the earlier files' events from purge_step on: those of
            # steps after the checkpoint, which this run writes again. The checkpoint's own step
            # (logged, maybe validated) was done and stays.
            run.writer = SummaryWriter(str(run.out_dir / "tb"), purge_step=run.step + 1 if run.step else None)
        except ImportError:
            run.writer = None


def progress_bar(run: Run, progress: bool):
    """A tqdm bar on rank 0 when ``progress`` (tqdm disables itself when stderr is not a terminal)."""
    if not (progress and run.dist.is_main):
        return None
    from tqdm import tqdm

    return tqdm(total=run.data.total_steps, initial=run.step, unit="step", dynamic_ncols=True, disable=None)


@dataclass
class StepWindow:
    """Loss and throughput accumulated since the last logged step."""

    loss: float = 0.0
    n: int = 0
    samples: int = 0
    started: float = field(default_factory=time.monotonic)


def log_step(run: Run, window: StepWindow, epoch: int, lr: float, run_started: float, bar, show_lines: bool) -> None:
    """Every ``train.log_every`` steps and at the last: one ``log.jsonl`` record, TensorBoard scalars, the
    bar's postfix or a printed line; then a new window."""
    total = run.data.total_steps
    if not (run.step % int(run.cfg["train"]["log_every"]) == 0 or run.step == total):
        return
    now = time.monotonic()
    record = {"step": run.step, "epoch": epoch,
              "loss": window.loss / window.n if window.n else None, "lr": lr,
              "samples_per_s": window.samples / max(now - window.started, 1e-9),
              "nonfinite_total": run.nonfinite_total, "elapsed_s": now - run_started}
    mixture = run.data.mixture
    if mixture is not None:  # from the sampler's own draw: exact across resumes, the same on every rank
        record["samples_per_dataset"] = mixture.source_counts(
            int(run.cfg["train"]["seed"]), run.step, run.data.steps_per_epoch,
            int(run.cfg["train"]["batch_size"]) * run.dist.world_size)
    if run.dist.is_main:
        jsonl_append(run.log_path, record)
        if run.writer is not None and record["loss"] is not None:
            run.writer.add_scalar("train/loss", record["loss"], run.step)
            run.writer.add_scalar("train/lr", lr, run.step)
            run.writer.add_scalar("train/samples_per_s", record["samples_per_s"], run.step)
        if bar is not None and not bar.disable:
            bar.set_postfix(loss=fmt(record["loss"]), lr=f"{lr:.2e}", sps=f"{record['samples_per_s']:.2f}")
        if show_lines:
            say(f"step {run.step}/{total} epoch {epoch} loss {fmt(record['loss'])} "
                f"lr {lr:.3e} {record['samples_per_s']:.2f} samples/s")
    window.loss, window.n, window.samples, window.started = 0.0, 0, 0, now


def fmt(x) -> str:
    """A metric for a printed line: four decimals, or ``n/a``."""
    return "n/a" if x is None else f"{x:.4f}"


def say(*args, **kwargs) -> None:
    """Print and flush at once (lines interleave sensibly with tqdm and with other ranks)."""
    print(*args, **kwargs, flush=True)
    sys.stdout.flush()
