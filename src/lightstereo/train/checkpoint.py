"""Training checkpoints: what they hold, writing them atomically, and resuming a run from one.

A checkpoint holds the model, optimiser, scheduler, grad scaler, step and RNG states plus the run's
config, so a run resumed from it follows the trajectory of one that never stopped.
"""
from __future__ import annotations

import hashlib
import os
import random
import shutil
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from ..models.errors import CheckpointError
from ..utils import atomic_path
from .state import Run

CHECKPOINT_FORMAT = "lightstereo-train-1"


def _rng_state() -> dict:
    np_state = np.random.get_state(legacy=False)
    state = {
        "python": random.getstate(),
        "numpy": {"bit_generator": np_state["bit_generator"], "key": torch.from_numpy(np_state["state"]["key"].astype(np.int64)),
                  "pos": int(np_state["state"]["pos"]), "has_gauss": int(np_state["has_gauss"]),
                  "gauss": float(np_state["gauss"])},
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: Mapping) -> None:
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    n = state["numpy"]
    np.random.set_state({"bit_generator": n["bit_generator"],
                         "state": {"key": n["key"].numpy().astype(np.uint32), "pos": n["pos"]},
                         "has_gauss": n["has_gauss"], "gauss": n["gauss"]})
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available() and len(state["cuda"]) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(state["cuda"])


def save_training_checkpoint(path: str | os.PathLike, state: dict) -> Path:
    """``torch.save`` ``state`` atomically (a crash never leaves a truncated checkpoint)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        torch.save(state, tmp)
    return path


def load_training_checkpoint(path: str | os.PathLike) -> dict:
    """Read a checkpoint written by :func:`train`; anything else raises ``CheckpointError``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types (RuntimeError, UnpicklingError, EOFError) for bad files
        raise CheckpointError(f"{path}: not a readable training checkpoint (truncated or corrupt?): "
                              f"{type(exc).__name__}: {str(exc).splitlines()[0][:160] if str(exc) else ''}") from exc
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not a lightstereo training checkpoint (no optimiser/step state; to start "
                              f"from model weights use model.weights instead of --resume)")
    return state


def _check_resume_model(state: dict, cfg: dict, path: Path) -> None:
    mine, theirs = cfg["model"], state["config"]["model"]
    for key in ("name", "max_disp"):
        if str(mine[key]) != str(theirs[key]):
            raise CheckpointError(f"{path} was trained with model.{key}={theirs[key]!r}, this run asks for "
                                  f"{mine[key]!r}: resume with the same model or start a new --out")


def _check_resume_compatible(state: dict, cfg: dict, total_steps: int, world_size: int, path: Path) -> None:
    _check_resume_model(state, cfg, path)
    if int(state["total_steps"]) != total_steps:
        raise CheckpointError(f"{path} follows a schedule of {state['total_steps']} steps, this run asks for "
                              f"{total_steps} (keep --steps/--epochs/--batch-size as they were, or start a new --out)")
    if int(state.get("world_size", 1)) != world_size:
        raise CheckpointError(f"{path} was trained with {state.get('world_size', 1)} process(es), this run has "
                              f"{world_size}: the data order would differ; resume with the same world size")


def _prune_checkpoints(ckpt_dir: Path, keep: int) -> None:
    files = sorted(ckpt_dir.glob("step_*.ckpt"))
    for old in files[:max(len(files) - keep, 0)]:
        old.unlink(missing_ok=True)


def state_dict_hash(model: torch.nn.Module) -> str:
    """SHA-256 over every parameter and buffer (names, dtypes, bytes): equal hashes, equal weights."""
    h = hashlib.sha256()
    for k, v in sorted(getattr(model, "module", model).state_dict().items()):
        t = v.detach().cpu().contiguous()
        h.update(k.encode())
        h.update(str(t.dtype).encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()




def resume_point(resume: str | None, out_dir: Path, cfg: dict) -> tuple[Path | None, dict | None]:
    """Where a run starts from, decided before anything is written.

    Args:
        resume: None / ``""`` / ``"none"`` (a fresh run), ``"auto"`` (``out_dir``'s last checkpoint when
            present) or a checkpoint path.
        out_dir: the run folder.
        cfg: the run's config, whose model must match the checkpoint's.

    Returns:
        ``(path, state)``, both None for a fresh start.

    Raises:
        ValueError: a fresh run asked for in a folder that already holds one.
        FileNotFoundError / CheckpointError: an unreadable checkpoint or one of another model.
    """
    last_path = out_dir / "checkpoints" / "last.ckpt"
    resume_path: Path | None = None
    if resume in (None, "", "none"):
        if last_path.exists():
            raise ValueError(f"{out_dir} already holds a run ({last_path}); pass --resume auto to continue it "
                             f"or choose another --out")
    elif resume == "auto":
        resume_path = last_path if last_path.exists() else None
    else:
        resume_path = Path(resume)
    state = load_training_checkpoint(resume_path) if resume_path is not None else None
    if state is not None:
        _check_resume_model(state, cfg, resume_path)
    return resume_path, state


def restore_run(run: Run, state: dict, path: Path) -> None:
    """Put a checkpoint's weights, optimiser, schedule, counters and RNG states into ``run``."""
    from ..models.weights import load_state_strict

    _check_resume_compatible(state, run.cfg, run.data.total_steps, run.dist.world_size, path)
    load_state_strict(run.net, state["model"], str(path))
    run.optimizer.load_state_dict(state["optimizer"])
    run.scheduler.load_state_dict(state["scheduler"])
    if state.get("scaler"):
        run.scaler.load_state_dict(state["scaler"])
    run.step = int(state["step"])
    run.best_epe = state.get("best_epe")
    run.nonfinite_total = int(state.get("nonfinite_total", 0))
    _set_rng_state(state["rng"])


def checkpoint_state(run: Run) -> dict:
    """The checkpoint of ``run`` as it stands (tensors on the CPU)."""
    return {
        "format": CHECKPOINT_FORMAT,
        "model": {k: v.detach().cpu() for k, v in run.net.state_dict().items()},
        "lightstereo_config": run.net.config.to_dict(),
        "optimizer": run.optimizer.state_dict(),
        "scheduler": run.scheduler.state_dict(),
        "scaler": run.scaler.state_dict() if run.scaler.is_enabled() else None,
        "step": run.step, "epoch": run.epoch, "total_steps": run.data.total_steps,
        "world_size": run.dist.world_size, "best_epe": run.best_epe, "nonfinite_total": run.nonfinite_total,
        "rng": _rng_state(), "config": run.cfg,
    }


def write_checkpoint(run: Run, periodic: bool) -> Path | None:
    """Write ``last.ckpt`` (rank 0), plus a kept ``step_XXXXXXX.ckpt`` when ``periodic``.

    Returns:
        The path of ``last.ckpt`` on rank 0, None on the other ranks.
    """
    run.sync_buffers()
    if not run.dist.is_main:
        return None
    save_training_checkpoint(run.last_path, checkpoint_state(run))
    if periodic:
        target = run.ckpt_dir / f"step_{run.step:07d}.ckpt"
        with atomic_path(target) as tmp:
            tmp.unlink()
            try:  # a hard link costs nothing; last.ckpt is later replaced, not rewritten in place
                os.link(run.last_path, tmp)
            except OSError:
                shutil.copyfile(run.last_path, tmp)
        _prune_checkpoints(run.ckpt_dir, int(run.cfg["train"]["keep_checkpoints"]))
    return run.last_path
