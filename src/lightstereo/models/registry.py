"""Known weights: the project's shipped weights and the authors' released checkpoints.

A weights argument is a path or a tag. Tags name either a file inside this package (offline) or a
file of the authors' release on the Hugging Face hub, fetched with ``huggingface_hub`` and cached.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from .errors import CheckpointError

PACKAGE_WEIGHTS = Path(__file__).resolve().parent.parent / "weights"
HF_REPO = "XiandaGuo/OpenStereo"


class WeightsNotAvailable(RuntimeError):
    """A known weights tag whose file cannot be had (offline, not shipped)."""


@dataclass(frozen=True)
class WeightsEntry:
    tag: str
    model: str
    description: str
    filename: str  # in the package, or in the HF repo
    hub: bool = False
    max_disp: int = 192  # the disparity range the weights were built for


_WEIGHTS: dict[str, WeightsEntry] = {}


def register_weights(entry: WeightsEntry) -> None:
    _WEIGHTS[entry.tag] = entry


# The authors' checkpoints in the OpenStereo model zoo on the hub, under checkpoint/LightStereo/.
# Confirmed (path and SHA-256 pinned at hub revision cac6f81b by a third-party script that downloads them):
#   checkpoint/LightStereo/LightStereo-S-SceneFlow-General.pth, checkpoint/LightStereo/LightStereo-S-KITTI.ckpt,
#   checkpoint/StereoAnything/StereoAnything-LightStereo_S.pt.
# M/L/LX follow the same naming (LightStereo-M-KITTI.ckpt and LightStereo-M-SceneFlow-General.pth are
# named in OpenStereo issue #189 and configs derived from it; L and LX are not confirmed).
# The S KITTI file is 14,159,749 bytes (pinned by that script): a model state alone, with no optimizer state.
for _v, _file in (("s", "LightStereo-S"), ("m", "LightStereo-M"), ("l", "LightStereo-L"), ("h", "LightStereo-LX")):
    register_weights(WeightsEntry(
        f"sceneflow-{_v}", f"lightstereo_{_v}", f"authors' SceneFlow checkpoint ({_file})",
        f"checkpoint/LightStereo/{_file}-SceneFlow-General.pth", hub=True))
    register_weights(WeightsEntry(
        f"kitti-{_v}", f"lightstereo_{_v}", f"authors' KITTI fine-tuned checkpoint ({_file})",
        f"checkpoint/LightStereo/{_file}-KITTI.ckpt", hub=True))
register_weights(WeightsEntry(
    "anything-s", "lightstereo_s", "authors' StereoAnything checkpoint of LightStereo-S (mixed datasets)",
    "checkpoint/StereoAnything/StereoAnything-LightStereo_S.pt", hub=True))
register_weights(WeightsEntry(
    "synthetic", "lightstereo_s", "the project's own weights, trained on its synthetic dataset",
    "lightstereo_s_synthetic.safetensors"))


def list_weights(model: str | None = None) -> list[WeightsEntry]:
    return [e for e in _WEIGHTS.values() if model is None or e.model == model]


def weights_entry(tag: str) -> WeightsEntry | None:
    return _WEIGHTS.get(tag)


def default_weights(model: str, max_disp: int = 192) -> str | None:
    """The tag used when none is given: shipped weights for the model and range, if any."""
    for e in _WEIGHTS.values():
        if (e.model == model and e.max_disp == max_disp and not e.hub
                and (PACKAGE_WEIGHTS / e.filename).is_file()):
            return e.tag
    return None


def resolve_weights(weights: str | os.PathLike, model: str | None) -> Path:
    """Turn a path or a tag into a local file path.

    Raises:
        FileNotFoundError: neither an existing file nor a known tag.
        WeightsNotAvailable: a known tag whose file cannot be fetched (with what to do instead).
        CheckpointError: a tag registered for another variant.
    """
    p = Path(weights)
    if p.is_file():
        return p
    entry = _WEIGHTS.get(str(weights))
    if entry is None:
        if p.suffix or os.sep in str(weights):
            raise FileNotFoundError(f"weights file not found: {weights}")
        raise FileNotFoundError(f"unknown weights {str(weights)!r}: not a file, and not a known tag "
                                f"({', '.join(sorted(_WEIGHTS))})")
    if model is not None and entry.model != model:
        raise CheckpointError(f"weights tag {entry.tag!r} is for {entry.model}, not {model}")
    if not entry.hub:
        path = PACKAGE_WEIGHTS / entry.filename
        if not path.is_file():
            raise WeightsNotAvailable(f"weights {entry.tag!r} are not shipped in this installation ({path})")
        return path
    return _fetch_from_hub(entry)


def _fetch_from_hub(entry: WeightsEntry) -> Path:
    try:
        from huggingface_hub import hf_hub_download
    except ImportError as exc:  # pragma: no cover - a dependency
        raise WeightsNotAvailable("huggingface_hub is not installed: pip install huggingface_hub") from exc
    try:
        return Path(hf_hub_download(HF_REPO, entry.filename))
    except Exception as exc:  # offline, hub errors, missing file: all told the same way
        raise WeightsNotAvailable(
            f"cannot fetch weights {entry.tag!r} ({type(exc).__name__}): download "
            f"https://huggingface.co/{HF_REPO}/resolve/main/{entry.filename}, save it anywhere (e.g. "
            f"./{Path(entry.filename).name}) and pass that path: --weights ./{Path(entry.filename).name}"
        ) from exc
