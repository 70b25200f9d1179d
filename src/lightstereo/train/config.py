"""The run's configuration: defaults, recipe files, ``--set`` overrides, and the checks made before a run."""
from __future__ import annotations

import copy
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..utils import atomic_path
from .data import _dataset_specs, build_transform

PRECISIONS = ("auto", "fp32", "bf16", "fp16")

DEFAULT_CONFIG: dict[str, Any] = {
    "model": {
        "name": "lightstereo_s",
        "max_disp": 192,
        "weights": None,  # initial weights (path or registered tag), e.g. a SceneFlow model for fine-tuning
        "pretrained_backbone": False,  # ImageNet trunk: False, True (timm download) or a local file
    },
    "data": {
        # One dataset spec or a list of them (concatenated; or, when every spec has a weight, drawn by
        # weight: lightstereo.data.mixing). A spec: name (a DATASET_NAMES entry, or "package.module:Class"
        # for your own dataset), root, split, options (keyword arguments), repeat, weight.
        "train": {"name": "synthetic", "root": None, "split": "train", "options": {}, "repeat": 1},
        "val": None,  # a spec, plus max_samples; None disables validation
        "epoch_size": None,  # draws per epoch of a weighted data.train; None: the datasets' total size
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
        # Fine-tuning: keep every norm layer in eval mode, so that its running statistics stay those of
        # the weights loaded. Re-estimated from small augmented batches (batch 2 on a few hundred pairs)
        # they drift from what the network was trained with and cost more than the learning gains.
        "freeze_bn": False,
        "freeze_bn_affine": False,  # with freeze_bn: also keep the norm layers' scale and shift fixed
        "tensorboard": True,  # when the tensorboard package is installed
        "save_rank_hashes": False,  # test aid: each rank writes a hash of its weights at the end
    },
}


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
    for key in ("freeze_bn", "freeze_bn_affine"):
        if not isinstance(t[key], bool):
            raise ValueError(f"train.{key} must be true or false, got {t[key]!r}")
    if t["freeze_bn_affine"] and not t["freeze_bn"]:
        raise ValueError("train.freeze_bn_affine needs train.freeze_bn: true (affine parameters fixed under "
                         "statistics that still move would not be frozen layers)")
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
    if not 0.0 < float(t["pct_start"]) < 1.0:
        raise ValueError(f"train.pct_start (the warm-up's share of the schedule) must lie in (0, 1), got {t['pct_start']}")
    for key in ("log_every", "val_every", "ckpt_every"):
        if int(t[key]) < 1:
            raise ValueError(f"train.{key} must be >= 1, got {t[key]}")
    try:  # an unknown stage or setting would otherwise surface as a TypeError inside a data-loader worker
        build_transform(cfg)
    except TypeError as exc:
        raise ValueError(f"data.augment: {exc}") from None
    specs = _dataset_specs(cfg["data"]["train"])
    if any(s.get("augment") for s in specs) and not all(s.get("weight") is not None for s in specs):
        raise ValueError("a data.train entry's own augment needs a weighted data.train (every dataset with a weight)")
    for i, spec in enumerate(specs):
        if spec.get("augment"):
            try:
                build_transform(cfg, spec["augment"])
            except TypeError as exc:
                raise ValueError(f"data.train[{i}].augment: {exc}") from None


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

