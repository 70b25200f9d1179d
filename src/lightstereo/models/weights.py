"""Checkpoints: the project's format, the authors' (OpenStereo) files, and known weights.

The project's format is a safetensors file whose metadata holds ``lightstereo_config`` (JSON of
:class:`LightStereoConfig`), so it loads without being told what it is. The authors' files are
``torch.save`` dicts with the weights under ``model_state`` (or bare state dicts), keys possibly
prefixed ``module.``; their variant is inferred from the tensor shapes.

Their training checkpoints also hold the optimizer, scheduler and AMP scaler states. Saved by PyTorch
older than 2.4, a ``OneCycleLR`` state holds a bound method, which pickles the whole scheduler and
optimizer objects, and ``torch.load(weights_only=True)`` refuses such files. They are then read by an
unpickler that rebuilds tensors and plain containers only and stands an inert placeholder in for every
other object, so nothing from the file is ever executed.
"""
from __future__ import annotations

import builtins
import collections
import json
import os
import pickle
from collections.abc import Iterable
from pathlib import Path
from types import SimpleNamespace

import torch

from ..utils import atomic_path
from .errors import CheckpointError
from .lightstereo import LightStereo, LightStereoConfig, list_models, model_builder, model_config

FORMAT_VERSION = "1"


# --------------------------------------------------------------------------------------- reading

def _read_safetensors(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: not a readable safetensors file ({exc})") from exc
    return tensors, meta


def read_checkpoint(path: str | os.PathLike) -> tuple[dict[str, torch.Tensor], LightStereoConfig | None]:
    """Read weights and, when the file records it, the config.

    Returns:
        ``(state_dict, config_or_None)`` with any ``module.`` prefix removed.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"weights file not found: {path}")
    if path.stat().st_size == 0:
        raise CheckpointError(f"{path}: empty file")
    with open(path, "rb") as fh:
        head = fh.read(8)
    config = None
    # torch.save writes a zip archive (PK..); very old files are a bare pickle (0x80 protocol byte).
    if head[:4] == b"PK\x03\x04" or head[:1] == b"\x80":
        try:
            obj = torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError as exc:
            if "Unsupported global" not in str(exc):
                raise _unreadable(path, exc) from exc
            obj = _load_inert(path)  # e.g. a training checkpoint with an old OneCycleLR state
        except Exception as exc:  # torch raises RuntimeError, EOFError ... for bad files
            raise _unreadable(path, exc) from exc
        state, config = _unwrap(obj, path)
    else:
        state, meta = _read_safetensors(path)
        if "lightstereo_config" in meta:
            config = LightStereoConfig.from_dict(json.loads(meta["lightstereo_config"]))
    state = {k[len("module."):] if k.startswith("module.") else k: v for k, v in state.items()}
    return state, config


def _unreadable(path: Path, exc: Exception) -> CheckpointError:
    return CheckpointError(f"{path}: not a readable PyTorch checkpoint (truncated or corrupt?): "
                           f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}")


class _Inert:
    """Stands in for any object a checkpoint pickles beyond tensors and containers; does nothing."""

    def __init__(self, *args, **kwargs):
        pass

    def __call__(self, *args, **kwargs):
        return _Inert()

    def __setstate__(self, state):
        pass

    def __setitem__(self, key, value):
        pass

    def append(self, item):
        pass

    def extend(self, items):
        pass


_PLAIN_BUILTINS = {"dict", "list", "tuple", "set", "frozenset", "int", "float", "complex", "bool",
                   "str", "bytes", "bytearray", "slice", "range"}
_TENSOR_REBUILDERS = {("torch._utils", "_rebuild_tensor_v2"), ("torch._utils", "_rebuild_tensor_v3"),
                      ("torch._utils", "_rebuild_parameter"), ("torch._utils", "_rebuild_parameter_with_state"),
                      ("torch", "Size"), ("torch", "device"), ("torch.serialization", "_get_layout")}


class _InertUnpickler(pickle.Unpickler):
    """Resolves tensor rebuilders, dtypes and plain containers; every other global becomes :class:`_Inert`.

    Storage classes are resolved by ``torch.load``'s own wrapper before this ``find_class`` is reached.
    """

    def find_class(self, module, name):
        if module in ("builtins", "__builtin__") and name in _PLAIN_BUILTINS:
            return getattr(builtins, name)
        if module == "collections" and name in ("OrderedDict", "defaultdict"):
            return getattr(collections, name)
        if (module, name) in _TENSOR_REBUILDERS:
            return super().find_class(module, name)
        if module == "torch" and isinstance(getattr(torch, name, None), torch.dtype):
            return getattr(torch, name)
        return _Inert


_INERT_PICKLE = SimpleNamespace(__name__="lightstereo_inert_pickle", Unpickler=_InertUnpickler,
                                load=lambda f, **kw: _InertUnpickler(f, **kw).load())


def _load_inert(path: Path):
    try:
        return torch.load(path, map_location="cpu", weights_only=False, pickle_module=_INERT_PICKLE)
    except Exception as exc:
        raise _unreadable(path, exc) from exc


def _unwrap(obj, path: Path) -> tuple[dict[str, torch.Tensor], LightStereoConfig | None]:
    if not isinstance(obj, dict):
        raise CheckpointError(f"{path}: expected a dict of tensors, found {type(obj).__name__}")
    config = None
    if isinstance(obj.get("lightstereo_config"), dict):  # the project's training checkpoints
        config = LightStereoConfig.from_dict(obj["lightstereo_config"])
    for key in ("model_state", "model", "state_dict"):
        if isinstance(obj.get(key), dict):
            obj = obj[key]
            break
    tensors = {k: v for k, v in obj.items() if isinstance(v, torch.Tensor)}
    if not tensors or len(tensors) != len(obj):
        raise CheckpointError(f"{path}: not a LightStereo checkpoint (no state dict of tensors found; "
                              f"top-level keys: {sorted(obj)[:8]})")
    return tensors, config


# ------------------------------------------------------------------------------ variant inference

def infer_config(state: dict[str, torch.Tensor]) -> LightStereoConfig:
    """Recognise the variant of an authors' state dict from its tensor shapes."""
    try:
        stem = state["backbone.conv_stem.weight"]
        expand = state["cost_agg.conv0.0.pwconv.0.weight"]
    except KeyError as exc:
        raise CheckpointError(f"not a LightStereo state dict: key {exc.args[0]!r} is missing") from exc
    backbone = "efficientnetv2_rw_s" if stem.shape[0] == 24 else "mobilenetv2_100"
    num_disp = expand.shape[1]
    expansion = expand.shape[0] // num_disp
    n0 = len({k.split(".")[2] for k in state if k.startswith("cost_agg.conv0.")})
    n1 = 1 + len({k.split(".")[2] for k in state if k.startswith("cost_agg.conv2.")})
    n2 = 1 + len({k.split(".")[2] for k in state if k.startswith("cost_agg.conv4.")})
    blocks = (n0, n1, n2)
    for name in list_models():
        cfg = model_config(name, max_disp=num_disp * 4)
        if (cfg.backbone, cfg.aggregation_blocks, cfg.expansion) == (backbone, blocks, expansion):
            return cfg
    raise CheckpointError(f"state dict matches no known variant (backbone {backbone}, blocks {blocks}, "
                          f"expansion {expansion})")


def _describe(cfg: LightStereoConfig) -> str:
    return f"{cfg.name} (blocks {cfg.aggregation_blocks}, expansion {cfg.expansion}, {cfg.backbone}, max_disp {cfg.max_disp})"


def load_state_strict(model: LightStereo, state: dict[str, torch.Tensor], source: str = "checkpoint") -> None:
    """Copy ``state`` into ``model``; every key and shape must match, both ways."""
    own = model.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    mismatched = [(k, tuple(state[k].shape), tuple(own[k].shape)) for k in own
                  if k in state and state[k].shape != own[k].shape]
    problems = []
    if missing:
        problems.append(f"{len(missing)} missing key(s), e.g. {', '.join(missing[:3])}")
    if unexpected:
        problems.append(f"{len(unexpected)} unexpected key(s), e.g. {', '.join(unexpected[:3])}")
    if mismatched:
        k, got, want = mismatched[0]
        problems.append(f"{len(mismatched)} shape mismatch(es), e.g. {k}: file {got} vs model {want}")
    if problems:
        raise CheckpointError(f"{source} does not fit {model.config.name}: " + "; ".join(problems))
    with torch.no_grad():
        for k, v in own.items():
            v.copy_(state[k].to(v.dtype))


# ------------------------------------------------------------------------------------- public API

def create_model(name: str, *, weights: str | os.PathLike | None = None, max_disp: int = 192,
                 pretrained_backbone: bool | str | os.PathLike = False) -> LightStereo:
    """Build a registered variant with its builder (:func:`lightstereo.models.lightstereo.model_builder`),
    optionally loading weights.

    Args:
        name: ``lightstereo_s|m|l|h`` (``lightstereo-s`` also accepted).
        weights: None (random init), a checkpoint path (authors' or the project's format), or a
            registered weights tag (see :func:`lightstereo.models.registry.list_weights`).
        max_disp: disparity range in pixels, multiple of 4.
        pretrained_backbone: ImageNet weights for the trunk: False, True (download via timm), or a
            local file path.
    """
    model = model_builder(name)(max_disp=max_disp, pretrained_backbone=pretrained_backbone)
    if weights is not None:
        load_weights(model, weights)
    return model


def load_weights(model: LightStereo, weights: str | os.PathLike) -> None:
    """Load a checkpoint into ``model``, which must be the file's variant and disparity range.

    Args:
        model: the network to fill (e.g. fresh from its builder, as :func:`create_model` does).
        weights: a checkpoint path (authors' or the project's format) or a registered weights tag.

    Raises:
        FileNotFoundError, WeightsNotAvailable: see :func:`lightstereo.models.registry.resolve_weights`.
        CheckpointError: the file holds another variant or range, or a key or shape does not fit.
    """
    from .registry import resolve_weights

    cfg = model.config
    path = resolve_weights(weights, cfg.name)
    state, file_cfg = read_checkpoint(path)
    file_cfg = file_cfg or infer_config(state)
    if (file_cfg.name, file_cfg.max_disp) != (cfg.name, cfg.max_disp):
        raise CheckpointError(f"{path} holds {_describe(file_cfg)}, not {_describe(cfg)}")
    load_state_strict(model, state, str(path))


def load_model(path: str | os.PathLike) -> LightStereo:
    """Load a checkpoint whose variant is read from the file; returns the model in eval mode."""
    from .registry import resolve_weights

    path = resolve_weights(path, None)
    state, cfg = read_checkpoint(path)
    return _build(state, cfg, str(path))


def model_from_checkpoint_dict(obj: dict, source: str) -> LightStereo:
    """The model held by an already-read checkpoint dict (e.g. a training checkpoint), in eval mode."""
    state, cfg = _unwrap(obj, Path(source))
    return _build(state, cfg, source)


def average_models(models: Iterable[LightStereo]) -> LightStereo:
    """The uniform mean of several models' weights (stochastic weight averaging), as a new model.

    Floating-point tensors, BatchNorm running statistics included, are averaged in float64; integer
    buffers (BatchNorm batch counters) are taken from the last model. The averaged running statistics
    do not belong to the averaged weights, so re-estimate them before use
    (:func:`lightstereo.train.recompute_bn_statistics`). ``models`` may be a generator: the mean is a
    running sum, so only one model need be in memory besides it.

    Raises:
        ValueError: no models, or models of different variants.
    """
    first, total, last, count = None, {}, {}, 0
    for m in models:
        if first is None:
            first = m.config
        elif m.config != first:
            raise CheckpointError(f"cannot average {_describe(m.config)} with {_describe(first)}")
        for k, v in m.state_dict().items():
            if v.is_floating_point():
                total[k] = total[k] + v.double() if k in total else v.double()
            last[k] = v
        count += 1
    if first is None:
        raise ValueError("average_models needs at least one model")
    mean = {k: (total[k] / count).to(v.dtype) if v.is_floating_point() else v.clone() for k, v in last.items()}
    return _build(mean, first, "average")


def _build(state: dict[str, torch.Tensor], cfg: LightStereoConfig | None, source: str) -> LightStereo:
    model = LightStereo(cfg or infer_config(state))
    load_state_strict(model, state, source)
    return model.eval()


def save_checkpoint(model: LightStereo, path: str | os.PathLike, *, half: bool = False,
                    metadata: dict[str, str] | None = None) -> Path:
    """Write the project's format (safetensors + config), atomically.

    Args:
        half: store floating-point tensors as fp16 (loaded back as fp32).
    """
    from safetensors.torch import save_file

    model = getattr(model, "module", model)  # DDP / compiled wrappers
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {}
    for k, v in model.state_dict().items():
        v = v.detach().cpu().contiguous()
        state[k] = v.half() if half and v.is_floating_point() else v
    meta = {"lightstereo_config": json.dumps(model.config.to_dict()), "format_version": FORMAT_VERSION}
    meta.update(metadata or {})
    with atomic_path(path) as tmp:
        save_file(state, str(tmp), metadata=meta)
    return path
