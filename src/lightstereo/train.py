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
"""
from __future__ import annotations

import copy
import hashlib
import json
import os
import random
import signal
import sys
import time
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .utils import atomic_path, resolve_device, seed_everything

CHECKPOINT_FORMAT = "lightstereo-train-1"
PRECISIONS = ("auto", "fp32", "bf16", "fp16")

DEFAULT_CONFIG: dict[str, Any] = {
    "model": {
        "name": "lightstereo_s",
        "max_disp": 192,
        "weights": None,  # initial weights (path or registered tag), e.g. a SceneFlow model for fine-tuning
        "pretrained_backbone": False,  # ImageNet trunk: False, True (timm download) or a local file
    },
    "data": {
        # One dataset spec or a list of them (concatenated). A spec: name (a DATASET_NAMES entry, or
        # "package.module:Class" for your own dataset), root, split, options (keyword arguments), repeat.
        "train": {"name": "synthetic", "root": None, "split": "train", "options": {}, "repeat": 1},
        "val": None,  # a spec, plus max_samples; None disables validation
        "num_workers": 1,
        "augment": {
            "crop": [320, 736],
            "color_jitter": False,
            "erase": False,
            "scale": False,
            "vertical_jitter": False,
        },
    },
    "train": {
        "batch_size": 8,  # per process; the effective batch is batch_size x world size
        "steps": None,  # total optimiser steps; None: epochs x steps per epoch
        "epochs": None,
        "lr": None,  # explicit OneCycle max lr; None: lr_per_sample x effective batch
        "lr_per_sample": 1.0e-4,  # the paper: max lr = 1e-4 x batch size
        "weight_decay": 1.0e-5,
        "pct_start": 0.01,
        "cycle_momentum": False,
        "grad_clip": 0.1,  # clip gradients by value, as the authors
        "precision": "fp32",
        # channels-last (NHWC) tensors: oneDNN's faster layout on the CPU (1.24x per step for
        # LightStereo-S, see the README); None: on for the CPU, off on CUDA
        "channels_last": None,
        "seed": 0,
        "device": "auto",
        "threads": None,  # torch intra-op threads of the main process; None: torch's default
        "log_every": 10,
        "val_every": 500,
        "ckpt_every": 250,
        "keep_checkpoints": 3,
        "max_nonfinite": 20,  # abort after this many consecutive non-finite losses
        "max_minutes": None,  # checkpoint and stop after this wall time (e.g. a time-limited GPU slot)
        "stop_at_step": None,  # checkpoint and stop at this step without ending the schedule
        "sync_bn": True,  # SyncBatchNorm under DDP, as the authors
        "tensorboard": True,  # when the tensorboard package is installed
        "save_rank_hashes": False,  # test aid: each rank writes a hash of its weights at the end
    },
}


class TrainingError(RuntimeError):
    """Training cannot go on (e.g. the loss kept diverging); the message says why."""


# ------------------------------------------------------------------------------------------- config

def deep_merge(base: Mapping, override: Mapping, path: str = "", strict: bool = True) -> dict:
    """``base`` updated recursively by ``override``; unknown keys are an error when ``strict``.

    Open-ended sections (dataset specs and their ``options``, augmentation settings) accept any key.
    """
    out = copy.deepcopy(dict(base))
    for key, value in override.items():
        where = f"{path}{key}"
        if strict and key not in out:
            raise ValueError(f"unknown config key {where!r} (known under {path or 'top level'}: "
                             f"{', '.join(sorted(out))})")
        if isinstance(out.get(key), dict) and isinstance(value, Mapping) and where not in _OPEN_SECTIONS:
            out[key] = deep_merge(out[key], value, f"{where}.", strict)
        elif isinstance(out.get(key), dict) and isinstance(value, Mapping):
            out[key] = deep_merge(out[key], value, f"{where}.", strict=False)
        else:
            out[key] = copy.deepcopy(value)
    return out


_OPEN_SECTIONS = {"data.train", "data.val", "data.augment"}


def parse_override(item: str, option: str = "--set") -> tuple[list[str], Any]:
    """``"train.lr=1e-3"`` -> ``(["train", "lr"], 0.001)``; the value is parsed as YAML.

    ``option`` names the command-line flag in the error messages.
    """
    import yaml

    if "=" not in item:
        raise ValueError(f"{option} expects key=value, got {item!r}")
    key, raw = item.split("=", 1)
    keys = [k for k in key.strip().split(".") if k]
    if not keys:
        raise ValueError(f"{option} expects key=value, got {item!r}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ValueError(f"{option} {key}: cannot parse value {raw!r} ({exc})") from exc
    # YAML 1.1 reads 1e-3 as a string; numbers written that way are what users mean.
    if isinstance(value, str):
        try:
            value = float(value) if any(c in value for c in ".eE") else value
        except ValueError:
            pass
    return keys, value


def set_dotted(cfg: dict, keys: list[str], value: Any) -> None:
    """Set ``cfg[k0][k1]... = value`` in place; integer keys index lists (``data.train.0.root``)."""
    node: Any = cfg
    for i, key in enumerate(keys):
        last = i == len(keys) - 1
        if isinstance(node, list):
            if not key.isdigit() or int(key) >= len(node):
                raise ValueError(f"--set {'.'.join(keys)}: {'.'.join(keys[:i]) or 'config'} is a list of "
                                 f"{len(node)}; use an index 0..{len(node) - 1}")
            key = int(key)
        elif not isinstance(node, dict):
            raise ValueError(f"--set {'.'.join(keys)}: {'.'.join(keys[:i])} is a value, not a section")
        if last:
            node[key] = value
        else:
            if isinstance(node, dict) and not isinstance(node.get(key), (dict, list)):
                node[key] = {}
            node = node[key]


def load_recipe(path: str | os.PathLike) -> dict:
    """Read a recipe YAML file (a mapping of sections)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"recipe not found: {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: a recipe must be a mapping of sections, found {type(data).__name__}")
    return data


def build_config(recipe: Mapping | None = None, overrides: Mapping | None = None) -> dict:
    """Merge ``DEFAULT_CONFIG`` < ``recipe`` < ``overrides`` and check the result."""
    cfg = deep_merge(DEFAULT_CONFIG, recipe or {})
    cfg = deep_merge(cfg, overrides or {})
    _normalise_yaml_numbers(cfg)
    check_config(cfg)
    return cfg


def _normalise_yaml_numbers(cfg: dict) -> None:
    # PyYAML (YAML 1.1) reads "1e-4" as a string; accept it as the number it is meant to be.
    for section in cfg.values():
        if isinstance(section, dict):
            for k, v in section.items():
                if isinstance(v, str):
                    try:
                        section[k] = float(v) if any(c in v for c in "eE.") and v[0] in "0123456789.-+" else v
                    except ValueError:
                        pass


def check_config(cfg: dict) -> None:
    t = cfg["train"]
    if t["precision"] not in PRECISIONS:
        raise ValueError(f"train.precision must be one of {', '.join(PRECISIONS)}, got {t['precision']!r}")
    if t["channels_last"] not in (None, True, False):
        raise ValueError(f"train.channels_last must be true, false or null (auto), got {t['channels_last']!r}")
    if int(t["batch_size"]) < 1:
        raise ValueError(f"train.batch_size must be >= 1, got {t['batch_size']}")
    if t["steps"] is None and t["epochs"] is None:
        raise ValueError("set train.steps or train.epochs (--steps / --epochs)")
    for key in ("steps", "epochs"):
        if t[key] is not None and int(t[key]) < 1:
            raise ValueError(f"train.{key} must be >= 1, got {t[key]}")
    crop = cfg["data"]["augment"].get("crop")
    if crop is not None and (len(crop) != 2 or min(int(c) for c in crop) < 32):
        raise ValueError(f"data.augment.crop must be [height, width] of at least 32 each, got {crop}")
    if crop is not None and any(int(c) % 32 for c in crop):
        raise ValueError(f"data.augment.crop sides must be multiples of 32 (the network's stride), got {crop}")
    for key in ("log_every", "val_every", "ckpt_every"):
        if int(t[key]) < 1:
            raise ValueError(f"train.{key} must be >= 1, got {t[key]}")
    try:  # an unknown stage or setting would otherwise surface as a TypeError inside a data-loader worker
        _build_transform(cfg)
    except TypeError as exc:
        raise ValueError(f"data.augment: {exc}") from None


def dump_config(cfg: dict, path: str | os.PathLike) -> None:
    import yaml

    with atomic_path(path) as tmp:
        tmp.write_text(yaml.safe_dump(cfg, sort_keys=False))
        _readable(tmp)


def _readable(path: Path) -> None:
    # mkstemp creates 0600 files; a run's config and logs are meant to be shared like any other output.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


# --------------------------------------------------------------------------------------------- data

def _dataset_specs(spec) -> list[dict]:
    if spec is None:
        return []
    specs = spec if isinstance(spec, list) else [spec]
    out = []
    for s in specs:
        if not isinstance(s, Mapping) or "name" not in s:
            raise ValueError(f"a dataset spec needs at least a name, got {s!r}")
        out.append(dict(s))
    return out


def build_dataset_from_spec(spec: Mapping, max_disp: int):
    """Instantiate one dataset spec (see ``DEFAULT_CONFIG['data']``)."""
    name = str(spec["name"])
    options = dict(spec.get("options") or {})
    if name == "synthetic":
        from .data.synthetic import SyntheticStereo

        options.setdefault("max_disp", max_disp)
        dataset = SyntheticStereo(**options)
    elif ":" in name:  # "package.module:Class": the user's own dataset returning the sample dict
        import importlib

        module, _, attr = name.partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"cannot import dataset {name!r}: {exc}") from exc
        dataset = cls(**options)
    else:
        from .data import build_dataset

        if not spec.get("root"):
            raise ValueError(f"dataset {name!r} needs a root folder (--root DIR or data.train.root)")
        dataset = build_dataset(name, spec["root"], spec.get("split", "train"), **options)
    repeat = int(spec.get("repeat", 1) or 1)
    if repeat > 1:
        dataset = torch.utils.data.ConcatDataset([dataset] * repeat)
    if len(dataset) == 0:
        raise ValueError(f"dataset {name!r} ({spec.get('root')}, split {spec.get('split')}) is empty")
    return dataset


def build_datasets(spec, max_disp: int):
    parts = [build_dataset_from_spec(s, max_disp) for s in _dataset_specs(spec)]
    if not parts:
        return None
    return parts[0] if len(parts) == 1 else torch.utils.data.ConcatDataset(parts)


_BATCH_KEYS = ("left", "right", "disp", "valid")


class AugmentedDataset(torch.utils.data.Dataset):
    """Wrap a dataset of sample dicts: item ``(index, seed)`` -> transformed sample.

    The augmentation generator is seeded with ``seed``, so the result does not depend on which worker
    process renders it. Only the tensors a training batch needs are kept (plus ``name``).
    """

    def __init__(self, dataset, transform) -> None:
        self.dataset = dataset
        self.transform = transform

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, item: tuple[int, int]) -> dict:
        index, seed = item
        sample = self.dataset[int(index)]
        sample = self.transform(sample, np.random.default_rng(int(seed)))
        out = {k: sample[k] for k in _BATCH_KEYS}
        out["name"] = str(sample.get("name", index))
        return out


class ResumableBatchSampler:
    """Batches of ``(dataset index, augmentation seed)`` for one rank, reproducible from (seed, epoch).

    Each epoch is a permutation of the dataset drawn from ``(seed, epoch)``, padded by wrapping to a
    multiple of ``batch_size x world_size`` only when it is shorter than one global batch, cut to whole
    global batches (drop-last) and dealt to the ranks in interleaved order, like
    :class:`torch.utils.data.DistributedSampler`. ``set_epoch(epoch, start_batch)`` lets a resumed run
    skip the batches it already trained on.
    """

    def __init__(self, num_samples: int, batch_size: int, seed: int, rank: int = 0, world_size: int = 1) -> None:
        self.num_samples, self.batch_size, self.seed = int(num_samples), int(batch_size), int(seed)
        self.rank, self.world_size = int(rank), int(world_size)
        self.epoch, self.start_batch = 0, 0

    @property
    def batches_per_epoch(self) -> int:
        return max(self.num_samples // (self.batch_size * self.world_size), 1)

    def set_epoch(self, epoch: int, start_batch: int = 0) -> None:
        self.epoch, self.start_batch = int(epoch), int(start_batch)

    def epoch_order(self, epoch: int) -> np.ndarray:
        rng = np.random.default_rng([self.seed, int(epoch), 0x5A3])
        order = rng.permutation(self.num_samples)
        need = self.batches_per_epoch * self.batch_size * self.world_size
        if order.size < need:
            order = np.resize(order, need)
        return order[:need]

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        from .data.transforms import sample_seed

        order = self.epoch_order(self.epoch)
        global_batch = self.batch_size * self.world_size
        for b in range(self.start_batch, self.batches_per_epoch):
            chunk = order[b * global_batch:(b + 1) * global_batch]
            mine = chunk[self.rank::self.world_size]
            # The seed depends on the position in the epoch, so a sample drawn twice differs.
            yield [(int(i), sample_seed(self.seed, self.epoch, b * global_batch + self.rank + k * self.world_size))
                   for k, i in enumerate(mine)]

    def __len__(self) -> int:
        return self.batches_per_epoch - self.start_batch


def _worker_init(_worker_id: int) -> None:
    # Ctrl-C and SIGTERM are the main process's to handle: it finishes the step and checkpoints; a worker
    # dying on the signal first would turn a clean stop into a DataLoader error.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    torch.set_num_threads(1)


def _build_transform(cfg: dict):
    from .data.transforms import build_transforms

    aug = dict(cfg["data"]["augment"])
    crop = aug.pop("crop", None)
    return build_transforms(tuple(crop) if crop is not None else None, **aug)


# ---------------------------------------------------------------------------------------- checkpoints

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
    from .models.weights import CheckpointError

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
    from .models.weights import CheckpointError

    mine, theirs = cfg["model"], state["config"]["model"]
    for key in ("name", "max_disp"):
        if str(mine[key]) != str(theirs[key]):
            raise CheckpointError(f"{path} was trained with model.{key}={theirs[key]!r}, this run asks for "
                                  f"{mine[key]!r}: resume with the same model or start a new --out")


def _check_resume_compatible(state: dict, cfg: dict, total_steps: int, world_size: int, path: Path) -> None:
    from .models.weights import CheckpointError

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


# ---------------------------------------------------------------------------------------- distributed

def _average_bn_buffers(model: torch.nn.Module, world_size: int) -> None:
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


# --------------------------------------------------------------------------------------------- loop

class _StopFlag:
    """Set by SIGINT/SIGTERM; the loop finishes its step, checkpoints and returns."""

    def __init__(self) -> None:
        self.requested = False
        self.signal_name = ""
        self._previous: dict[int, Any] = {}

    def _handler(self, signum, _frame) -> None:
        self.requested = True
        self.signal_name = signal.Signals(signum).name

    def install(self) -> None:
        import threading

        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handler)

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()


@dataclass
class TrainResult:
    """What :func:`train` did: the last step reached, whether the schedule ended, and why it stopped."""

    step: int
    total_steps: int
    finished: bool
    stop_reason: str
    last_checkpoint: Path | None
    best_epe: float | None


def _jsonl_append(path: Path, record: dict) -> None:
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


def training_batches(cfg: dict, count: int, seed: int = 0):
    """``count`` augmented ``(left, right)`` batches of a run's training data, as its config gives it."""
    ds = build_datasets(cfg["data"]["train"], int(cfg["model"]["max_disp"]))
    if ds is None:
        raise ValueError("the config has no training dataset (data.train)")
    sampler = ResumableBatchSampler(len(ds), int(cfg["train"]["batch_size"]), seed)
    workers = int(cfg["data"]["num_workers"])
    loader = torch.utils.data.DataLoader(AugmentedDataset(ds, _build_transform(cfg)), batch_sampler=sampler,
                                         num_workers=workers, worker_init_fn=_worker_init if workers else None)
    for i, batch in enumerate(loader):
        if i >= count:
            break
        yield batch["left"], batch["right"]


def resolve_precision(precision: str, device: torch.device) -> str:
    """``auto`` -> bf16 where the device computes bf16 natively (AMX / AVX512_BF16 CPUs, bf16-capable
    GPUs), else fp32. Elsewhere bf16 autocast is emulated: on a 2-core AVX2-only EPYC one step of the CPU
    recipe took 22 s in bf16 against 6.2 s in fp32."""
    if precision != "auto":
        return precision
    if device.type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    if device.type == "cpu":
        from .backends import has_native_bf16

        return "bf16" if has_native_bf16() else "fp32"
    return "fp32"


def _autocast(device: torch.device, precision: str):
    if precision == "fp32":
        return torch.autocast(device.type, enabled=False)
    dtype = torch.bfloat16 if precision == "bf16" else torch.float16
    return torch.autocast(device.type, dtype=dtype)


@torch.no_grad()
def validate(model: torch.nn.Module, dataset, device: torch.device, max_disp: int, precision: str = "fp32",
             max_samples: int | None = None) -> dict:
    """EPE, D1 and bad-N over a dataset of sample dicts (batch 1, padded to 32 and cropped back).

    Metrics are those of :mod:`lightstereo.metrics` over ``valid & 0 < gt < max_disp``, averaged per image
    (the convention of the authors' SceneFlow numbers).
    """
    from .data.transforms import PadToMultiple, ToTensor
    from .metrics import MetricAccumulator
    from .padding import Padding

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
            with _autocast(device, precision):
                pred = net(sample["left"][None].to(device), sample["right"][None].to(device))
            pred = Padding(*sample["pad"].tolist()).crop(pred.float())[0, 0].cpu().numpy()
            acc.add(i, str(raw.get("name", i)), pred, np.asarray(raw["disp"]), raw.get("valid"), max_disp)
    finally:
        net.train(was_training)
    m = acc.per_image_mean()
    return {"epe": m["epe"], "d1": m["d1"], "bad1": m["bad1"], "bad2": m["bad2"], "bad3": m["bad3"],
            "n_images": n}


def train(cfg: dict, out_dir: str | os.PathLike, *, resume: str | None = None, train_dataset=None,
          val_dataset=None, progress: bool = True) -> TrainResult:
    """Run (or resume) training as ``cfg`` describes, writing everything under ``out_dir``.

    Args:
        cfg: a merged config (:func:`build_config`).
        out_dir: the run folder.
        resume: None (a fresh run; refused if ``out_dir`` already holds one), ``"auto"`` (continue from
            ``out_dir/checkpoints/last.ckpt`` when present) or a checkpoint path.
        train_dataset, val_dataset: datasets of sample dicts to use instead of ``cfg["data"]`` specs.
        progress: show a tqdm bar on rank 0 (when stderr is a terminal).

    Returns:
        A :class:`TrainResult`.

    Raises:
        ValueError / FileNotFoundError / CheckpointError: bad config, data or checkpoint.
        TrainingError: the loss stayed non-finite for ``train.max_nonfinite`` steps.
    """
    from .losses import lightstereo_loss
    from .models import create_model

    t_cfg, m_cfg = cfg["train"], cfg["model"]
    out_dir = Path(out_dir)
    ckpt_dir = out_dir / "checkpoints"
    last_path = ckpt_dir / "last.ckpt"

    dist, device = init_distributed(t_cfg["device"])
    precision = resolve_precision(t_cfg["precision"], device)
    if precision == "fp16" and device.type != "cuda":
        raise ValueError("precision fp16 needs a CUDA device (use bf16 or fp32 on the CPU)")
    if t_cfg["threads"]:
        torch.set_num_threads(int(t_cfg["threads"]))

    # ----- resume point (decided before anything is written)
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

    # ----- data
    seed = int(t_cfg["seed"])
    seed_everything(seed)
    max_disp = int(m_cfg["max_disp"])
    train_ds = train_dataset if train_dataset is not None else build_datasets(cfg["data"]["train"], max_disp)
    if train_ds is None:
        raise ValueError("no training dataset: set data.train or pass --dataset/--root")
    val_spec = cfg["data"]["val"]
    val_ds = val_dataset
    if val_ds is None and val_spec:
        val_ds = build_datasets({k: v for k, v in val_spec.items() if k != "max_samples"}, max_disp)
    val_max = (val_spec or {}).get("max_samples") if isinstance(val_spec, Mapping) else None

    batch = int(t_cfg["batch_size"])
    sampler = ResumableBatchSampler(len(train_ds), batch, seed, dist.rank, dist.world_size)
    steps_per_epoch = sampler.batches_per_epoch
    total_steps = int(t_cfg["steps"]) if t_cfg["steps"] is not None else int(t_cfg["epochs"]) * steps_per_epoch
    workers = int(cfg["data"]["num_workers"])
    loader = torch.utils.data.DataLoader(
        AugmentedDataset(train_ds, _build_transform(cfg)), batch_sampler=sampler, num_workers=workers,
        persistent_workers=workers > 0, worker_init_fn=_worker_init if workers > 0 else None,
        pin_memory=device.type == "cuda", prefetch_factor=2 if workers > 0 else None)

    # ----- model, optimiser, schedule
    model = create_model(m_cfg["name"], weights=m_cfg["weights"], max_disp=max_disp,
                         pretrained_backbone=m_cfg["pretrained_backbone"]).to(device)
    channels_last = (device.type == "cpu") if t_cfg["channels_last"] is None else bool(t_cfg["channels_last"])
    memory_format = torch.channels_last if channels_last else torch.contiguous_format
    model = model.to(memory_format=memory_format)  # before the optimiser sees the parameters
    model.train()
    net = model
    average_bn_buffers = False
    if dist.enabled:
        if device.type == "cuda":
            if t_cfg["sync_bn"]:
                from timm.layers import convert_sync_batchnorm  # also converts timm's fused BatchNormAct2d

                model = net = convert_sync_batchnorm(model)
            model = torch.nn.parallel.DistributedDataParallel(model, device_ids=[device.index])
        else:
            # SyncBatchNorm is CUDA-only. On CPU each rank normalises by its own batch and the running
            # statistics are averaged across ranks whenever they are used or saved; the running averages
            # are linear in the batch statistics, so averaging late equals averaging every step.
            model = torch.nn.parallel.DistributedDataParallel(model, broadcast_buffers=False)
            average_bn_buffers = True
    effective_batch = batch * dist.world_size
    max_lr = float(t_cfg["lr"]) if t_cfg["lr"] is not None else float(t_cfg["lr_per_sample"]) * effective_batch
    optimizer = torch.optim.AdamW(net.parameters(), lr=max_lr, weight_decay=float(t_cfg["weight_decay"]))
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, max_lr=max_lr, total_steps=total_steps,
                                                    pct_start=float(t_cfg["pct_start"]),
                                                    cycle_momentum=bool(t_cfg["cycle_momentum"]))
    scaler = torch.amp.GradScaler(device.type, enabled=precision == "fp16")

    step, best_epe, nonfinite_total = 0, None, 0
    if state is not None:
        from .models.weights import load_state_strict

        _check_resume_compatible(state, cfg, total_steps, dist.world_size, resume_path)
        load_state_strict(net, state["model"], str(resume_path))
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        if state.get("scaler"):
            scaler.load_state_dict(state["scaler"])
        step = int(state["step"])
        best_epe = state.get("best_epe")
        nonfinite_total = int(state.get("nonfinite_total", 0))
        _set_rng_state(state["rng"])
    del state

    log_path, val_path = out_dir / "log.jsonl", out_dir / "val.jsonl"
    writer = None
    if dist.is_main:
        ckpt_dir.mkdir(parents=True, exist_ok=True)
        dump_config(cfg, out_dir / "config.yaml")
        if step > 0:
            _truncate_jsonl(log_path, step)
            _truncate_jsonl(val_path, step)
        elif resume_path is None:
            for p in (log_path, val_path):
                p.unlink(missing_ok=True)
        if t_cfg["tensorboard"]:
            try:
                from torch.utils.tensorboard import SummaryWriter

                # On a resume, TensorBoard drops the earlier files' events from purge_step on: those of
                # steps after the checkpoint, which this run writes again. The checkpoint's own step
                # (logged, maybe validated) was done and stays.
                writer = SummaryWriter(str(out_dir / "tb"), purge_step=step + 1 if step else None)
            except ImportError:
                writer = None

    def checkpoint_state(epoch: int) -> dict:
        return {
            "format": CHECKPOINT_FORMAT,
            "model": {k: v.detach().cpu() for k, v in net.state_dict().items()},
            "lightstereo_config": net.config.to_dict(),
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict(),
            "scaler": scaler.state_dict() if scaler.is_enabled() else None,
            "step": step, "epoch": epoch, "total_steps": total_steps, "world_size": dist.world_size,
            "best_epe": best_epe, "nonfinite_total": nonfinite_total,
            "rng": _rng_state(), "config": cfg,
        }

    def sync_buffers() -> None:
        if average_bn_buffers:
            _average_bn_buffers(net, dist.world_size)

    def write_checkpoint(periodic: bool) -> Path | None:
        sync_buffers()
        if not dist.is_main:
            return None
        save_training_checkpoint(last_path, checkpoint_state(_epoch_of(step, steps_per_epoch)))
        if periodic:
            target = ckpt_dir / f"step_{step:07d}.ckpt"
            with atomic_path(target) as tmp:
                tmp.unlink()
                try:  # a hard link costs nothing; last.ckpt is later replaced, not rewritten in place
                    os.link(last_path, tmp)
                except OSError:
                    import shutil

                    shutil.copyfile(last_path, tmp)
            _prune_checkpoints(ckpt_dir, int(t_cfg["keep_checkpoints"]))
        return last_path

    def run_validation() -> None:
        nonlocal best_epe
        if val_ds is None:
            return
        sync_buffers()
        if dist.is_main:
            metrics = validate(net, val_ds, device, max_disp, precision, val_max)
            record = {"step": step, "epoch": _epoch_of(step, steps_per_epoch), **metrics}
            _jsonl_append(val_path, record)
            if writer is not None:
                for k in ("epe", "d1", "bad2"):
                    if metrics[k] is not None:
                        writer.add_scalar(f"val/{k}", metrics[k], step)
            if metrics["epe"] is not None and (best_epe is None or metrics["epe"] < best_epe):
                best_epe = float(metrics["epe"])
                save_training_checkpoint(ckpt_dir / "best.ckpt", checkpoint_state(_epoch_of(step, steps_per_epoch)))
            _print(f"[val] step {step}: EPE {_fmt(metrics['epe'])} px, D1 {_fmt(metrics['d1'])} %, "
                   f"bad2 {_fmt(metrics['bad2'])} % on {metrics['n_images']} images")
        if dist.enabled:
            torch.distributed.barrier()

    bar = None
    if progress and dist.is_main:
        from tqdm import tqdm

        bar = tqdm(total=total_steps, initial=step, unit="step", dynamic_ncols=True, disable=None)
    show_lines = dist.is_main and (bar is None or bar.disable)

    stop = _StopFlag()
    stop.install()
    max_seconds = float(t_cfg["max_minutes"]) * 60 if t_cfg["max_minutes"] else None
    stop_at = int(t_cfg["stop_at_step"]) if t_cfg["stop_at_step"] is not None else None
    max_nonfinite = int(t_cfg["max_nonfinite"])
    grad_clip = t_cfg["grad_clip"]
    log_every, val_every, ckpt_every = int(t_cfg["log_every"]), int(t_cfg["val_every"]), int(t_cfg["ckpt_every"])
    bn_buffers = [b for m in net.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)
                  for b in m.buffers()]
    started = time.monotonic()
    window_loss, window_n, window_samples, window_t = 0.0, 0, 0, time.monotonic()
    consecutive_nonfinite = 0
    stop_reason = "finished"
    last_ckpt: Path | None = None
    _print0 = _print if dist.is_main else (lambda *_a, **_k: None)
    if step:
        _print0(f"resumed from {resume_path} at step {step}/{total_steps}")
    if t_cfg["precision"] == "bf16" and device.type == "cpu":  # asked for explicitly, not picked by auto
        from .backends import has_native_bf16

        if not has_native_bf16():
            _print0("note: this CPU has no native bf16 (AMX / AVX512_BF16), so bf16 autocast is emulated and "
                    "likely several times slower than fp32; --precision auto picks fp32 here")
    _print0(f"training {m_cfg['name']} on {len(train_ds)} samples, {dist.world_size} process(es) on {device}, "
            f"batch {batch} x {dist.world_size}, max lr {max_lr:.3g}, {total_steps} steps "
            f"({steps_per_epoch} per epoch), precision {precision}{', channels-last' if channels_last else ''}")

    import threading

    previous_sigchld = (signal.getsignal(signal.SIGCHLD)
                        if threading.current_thread() is threading.main_thread() else None)
    try:
        while step < total_steps and stop_reason == "finished":
            epoch = step // steps_per_epoch
            sampler.set_epoch(epoch, step % steps_per_epoch)
            for sample in loader:
                left = sample["left"].to(device, non_blocking=True).contiguous(memory_format=memory_format)
                right = sample["right"].to(device, non_blocking=True).contiguous(memory_format=memory_format)
                gt = sample["disp"].to(device, non_blocking=True)
                valid = sample["valid"].to(device, non_blocking=True)
                # A diverging forward pass would also poison the batch-norm running statistics; keep a copy
                # (a few thousand numbers) so that a skipped step leaves the model exactly as it was.
                saved_buffers = [b.clone() for b in bn_buffers]
                with _autocast(device, precision):
                    disp, disp_quarter = model(left, right)
                loss = lightstereo_loss(disp, disp_quarter, gt, max_disp, valid)
                # One collective per step decides for every rank: skip (non-finite on any rank) and stop.
                out_of_time = max_seconds is not None and time.monotonic() - started >= max_seconds
                flags = torch.tensor([0.0 if torch.isfinite(loss).item() else 1.0,
                                      1.0 if stop.requested else 0.0, 1.0 if out_of_time else 0.0], device=device)
                if dist.enabled:
                    torch.distributed.all_reduce(flags, op=torch.distributed.ReduceOp.MAX)
                skip, stop_now, out_of_time = (bool(f) for f in flags.tolist())
                if skip:
                    with torch.no_grad():
                        for b, saved in zip(bn_buffers, saved_buffers):
                            b.copy_(saved)
                    nonfinite_total += 1
                    consecutive_nonfinite += 1
                    if dist.is_main:
                        _jsonl_append(log_path, {"step": step + 1, "epoch": epoch, "nonfinite_loss": True,
                                                 "nonfinite_total": nonfinite_total})
                    if consecutive_nonfinite >= max_nonfinite:
                        raise TrainingError(f"the loss was non-finite for {consecutive_nonfinite} steps in a row "
                                            f"(step {step + 1}); lower the learning rate or use fp32 "
                                            f"(last good checkpoint: {last_ckpt or 'none'})")
                else:
                    consecutive_nonfinite = 0
                    scaler.scale(loss).backward()
                    if grad_clip:
                        scaler.unscale_(optimizer)
                        torch.nn.utils.clip_grad_value_(net.parameters(), float(grad_clip))
                    scaler.step(optimizer)
                    scaler.update()
                    window_loss += float(loss.item())
                    window_n += 1
                optimizer.zero_grad(set_to_none=True)
                lr = scheduler.get_last_lr()[0]
                with warnings.catch_warnings():
                    # The schedule follows the step count, taken or skipped; torch warns when the very
                    # first optimiser step was skipped.
                    warnings.filterwarnings("ignore", message="Detected call of `lr_scheduler.step")
                    scheduler.step()
                step += 1
                window_samples += left.shape[0] * dist.world_size
                if bar is not None:
                    bar.update(1)

                if step % log_every == 0 or step == total_steps:
                    now = time.monotonic()
                    record = {"step": step, "epoch": epoch,
                              "loss": window_loss / window_n if window_n else None, "lr": lr,
                              "samples_per_s": window_samples / max(now - window_t, 1e-9),
                              "nonfinite_total": nonfinite_total, "elapsed_s": now - started}
                    if dist.is_main:
                        _jsonl_append(log_path, record)
                        if writer is not None and record["loss"] is not None:
                            writer.add_scalar("train/loss", record["loss"], step)
                            writer.add_scalar("train/lr", lr, step)
                            writer.add_scalar("train/samples_per_s", record["samples_per_s"], step)
                        if bar is not None and not bar.disable:
                            bar.set_postfix(loss=_fmt(record["loss"]), lr=f"{lr:.2e}",
                                            sps=f"{record['samples_per_s']:.2f}")
                        if show_lines:
                            _print(f"step {step}/{total_steps} epoch {epoch} loss {_fmt(record['loss'])} "
                                   f"lr {lr:.3e} {record['samples_per_s']:.2f} samples/s")
                    window_loss, window_n, window_samples, window_t = 0.0, 0, 0, now

                if step % val_every == 0 or step == total_steps:
                    run_validation()
                if stop_now:
                    stop_reason = f"signal {stop.signal_name or 'on another rank'}"
                elif stop_at is not None and step >= stop_at:
                    stop_reason = f"stop_at_step {stop_at}"
                elif out_of_time:
                    stop_reason = f"max_minutes {t_cfg['max_minutes']}"
                if stop_reason != "finished" or step % ckpt_every == 0 or step == total_steps:
                    last_ckpt = write_checkpoint(periodic=step % ckpt_every == 0) or last_ckpt
                if stop_reason != "finished" or step >= total_steps:
                    break
        sync_buffers()
        if step >= total_steps and dist.is_main:
            from .models import save_checkpoint

            save_checkpoint(net, out_dir / "model.safetensors")
        if t_cfg["save_rank_hashes"]:
            with atomic_path(out_dir / f"rank{dist.rank}.sha256") as tmp:
                tmp.write_text(state_dict_hash(net) + "\n")
    finally:
        stop.restore()
        # Persistent workers would otherwise live until garbage collection and exit at some random later
        # point, into torch's SIGCHLD handler (seen to crash a process that had also loaded OpenVINO).
        iterator = getattr(loader, "_iterator", None)
        if iterator is not None and hasattr(iterator, "_shutdown_workers"):
            iterator._shutdown_workers()
        loader._iterator = None
        # torch's DataLoader installs a SIGCHLD handler for its workers and never removes it; with
        # OpenVINO loaded in the same process, the next child process to exit (any subprocess) then
        # crashed the process with SIGSEGV. Put back the handler that was there before training.
        if previous_sigchld is not None and signal.getsignal(signal.SIGCHLD) is not previous_sigchld:
            signal.signal(signal.SIGCHLD, previous_sigchld)
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.close()
        if dist.enabled and torch.distributed.is_initialized():
            torch.distributed.barrier()
            torch.distributed.destroy_process_group()
    if stop_reason != "finished":
        _print0(f"stopped at step {step}/{total_steps} ({stop_reason}); checkpoint {last_ckpt}; "
                f"continue with --resume auto")
    return TrainResult(step, total_steps, step >= total_steps, stop_reason, last_ckpt, best_epe)


def _epoch_of(step: int, steps_per_epoch: int) -> int:
    """The epoch of the last completed step (0 before any)."""
    return max(step - 1, 0) // steps_per_epoch


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.4f}"


def _print(*args, **kwargs) -> None:
    print(*args, **kwargs, flush=True)
    sys.stdout.flush()
