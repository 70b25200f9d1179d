"""Adapt the network to one camera: the default pipeline labels the camera's pairs offline, and the
network is fine-tuned on its confident answers (``lightstereo adapt``).

The pipeline is accurate where the network alone is not (semi-global matching has no domain gap on
texture) but slower; after adapting, the network alone runs live with much of the pipeline's accuracy.

    work/                         the work folder (``--work``; default: the output's name + ``.adapt``)
    ├── pairs/left/NAME.png       each pair as the network sees it (rectified with --calib), lossless
    ├── pairs/right/NAME.png
    ├── pairs/disp/NAME.pfm       the label: the pipeline's disparity where it is sure, 0 elsewhere
    ├── labels.json               what labelled each pair (pair hash, labeller), so a rerun reuses labels
    └── run-XXXXXXXXXX/           the fine-tuning run of one config (train's folder: checkpoints, logs)

The label rule (:func:`confident_labels`): the default pipeline runs on the pair and on its mirror
``(flip(right), flip(left))``, which gives the pipeline's own answer for the right view; a pixel keeps
the pipeline's disparity when it agrees within :data:`LABEL_LR_THRESHOLD` px with that right-view
answer at the matching pixel (a left-right check of the pipeline against itself) and the network's
confidence there is at least :data:`LABEL_MIN_CONFIDENCE`; every other pixel is 0, unknown, and
supervises nothing. Checked against the network's mirrored pass instead, the labels would drop just
the pixels where the pipeline corrected the network, which are the ones it has to learn.

``pairs/`` is a :class:`lightstereo.data.StereoFolder`; its ``val_fraction`` split holds out a share of the
pairs by name (the same in every run), on which the network alone is scored against the labels before
and after (bad-3 and EPE). Training is :func:`lightstereo.train.train` with the recipe
``assets/adapt.yaml`` (``recipes/adapt.yaml``): resumable, stopped cleanly by Ctrl-C or SIGTERM.
"""
from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .utils import atomic_path

__all__ = ["LABEL_LR_THRESHOLD", "LABEL_MIN_CONFIDENCE", "RECIPE", "DEFAULT_HELD_OUT", "WorkFolder", "LabelSummary",
           "confident_labels", "label_pair", "label_predictor", "label_pairs", "score_network", "adapt_config",
           "run_folder", "blend_weights", "DEFAULT_BLEND"]

LABEL_LR_THRESHOLD = 1.0  # px: the left-right check of the labels
# The network's peak mass within one candidate. The rule was chosen on 12 noisy 320x240 rooms of an
# exploration draw (seed 6400090, never scored), as the one that labels the most pixels where the
# network alone is off by more than 3 px and the label is not, among the rules whose labels are off by
# more than 3 px at no more than 5 % of their pixels: the pipeline checked against its mirror with this
# confidence labels 64 % of the pixels, 4.7 % of them wrong, and 6.6 % of all pixels are ones it
# teaches (checked against the network's mirrored pass: 37 %, 2.9 % and 2.1 %;
# research/scripts/label_rules.py).
LABEL_MIN_CONFIDENCE = 0.7
DEFAULT_HELD_OUT = 0.1
# The share of the fine-tuned weights in the file adapt writes, the rest the weights it started from
# (interpolating in weight space, as WiSE-FT does; 1 writes the fine-tuned weights as they are). Two
# thirds, with the recipe's 3000 steps at 2e-4, by a rule declared before its figures (research/
# lineage.md, "Adapting to a camera"): on a fresh draw of noisy 320x240 rooms the network alone closed
# 52 % of its gap to the default pipeline, the model card's other sets lost 0.86 points at most, and
# the pipeline with the weights scored 17.39 % against 17.58; the run as trained closed 64 % but lost
# on the pipeline (17.90 %).
DEFAULT_BLEND = 2.0 / 3.0
RECIPE = Path(__file__).resolve().parent / "assets" / "adapt.yaml"
MANIFEST_FORMAT = "lightstereo-adapt-labels-1"
LABEL_RULE = "pipeline vs its mirror"


def confident_labels(result, mirrored) -> np.ndarray:
    """The label of one pair: the pipeline's disparity where it is sure (the module's rule), 0 elsewhere.

    Args:
        result: the :class:`lightstereo.StereoResult` of the pair.
        mirrored: that of its mirror ``(flip(right), flip(left))``, by the same predictor.

    Returns:
        float32 ``[H, W]`` disparity in pixels, 0 where unknown.
    """
    from .pipeline.refine import lr_consistency

    d = result.disparity
    right = np.ascontiguousarray(mirrored.disparity[:, ::-1])  # the right view's disparity, as the pipeline says
    finite = np.isfinite(d) & (d > 0)
    keep = (lr_consistency(np.where(finite, d, 0.0), np.nan_to_num(right), LABEL_LR_THRESHOLD) & finite
            & (result.confidence >= LABEL_MIN_CONFIDENCE))
    return np.where(keep, d, 0.0).astype(np.float32)


def label_pair(predictor, left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """The label of one pair (:func:`confident_labels`): ``predictor`` run on it and on its mirror."""
    mirror = (np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]))
    return confident_labels(predictor(left, right), predictor(*mirror))


def label_predictor(model: str = "lightstereo_s", weights=None, device: str = "auto", backend: str = "auto",
                    precision: str | None = None, max_disp: int = 192):
    """The default pipeline: what ``predict`` runs with these weights."""
    from .predict import StereoPredictor

    return StereoPredictor(model, weights=weights, device=device, backend=backend, precision=precision,
                           max_disp=max_disp)


def labeller_key(predictor) -> str:
    """What makes two labels of one pair the same (the package's version, the weights' hash, the backend,
    the pipeline, the rule), hashed: 16 hex digits."""
    from . import __version__
    from .backends import weights_hash

    signature = {"version": __version__, "model": predictor.config.name, "weights": weights_hash(predictor.model),
                 "backend": predictor.backend, "pipeline": repr(predictor.pipeline),
                 "rule": [LABEL_RULE, LABEL_LR_THRESHOLD, LABEL_MIN_CONFIDENCE]}
    return hashlib.sha1(json.dumps(signature, sort_keys=True).encode()).hexdigest()[:16]


def pair_hash(left: np.ndarray, right: np.ndarray) -> str:
    """SHA-1 of both views' pixels, shape and type: equal hashes, the same pair."""
    h = hashlib.sha1()
    for view in (left, right):
        a = np.ascontiguousarray(view)
        h.update(f"{a.shape}{a.dtype}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


class WorkFolder:
    """The work folder of one adaptation (the module docstring draws it)."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        self.pairs = self.root / "pairs"
        self.manifest_path = self.root / "labels.json"
        if self.root.exists() and not self.root.is_dir():
            raise ValueError(f"work folder {self.root} exists and is not a folder")
        self.manifest = self._read_manifest()

    def _read_manifest(self) -> dict:
        if not self.manifest_path.is_file():
            return {"format": MANIFEST_FORMAT, "pairs": {}}
        try:
            data = json.loads(self.manifest_path.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{self.manifest_path}: not readable ({exc}); delete it to label again") from None
        if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT or not isinstance(data.get("pairs"), dict):
            raise ValueError(f"{self.manifest_path} is not a lightstereo adapt manifest; choose another --work")
        return data

    def save_manifest(self) -> None:
        with atomic_path(self.manifest_path) as tmp:
            tmp.write_text(json.dumps(self.manifest, indent=1, sort_keys=True) + "\n")

    def files(self, name: str) -> tuple[Path, Path, Path]:
        return (self.pairs / "left" / f"{name}.png", self.pairs / "right" / f"{name}.png",
                self.pairs / "disp" / f"{name}.pfm")

    def labelled(self, name: str, digest: str, labeller: str) -> bool:
        """Whether the pair ``name`` with pixels ``digest`` already has its label from ``labeller``
        (:func:`labeller_key`)."""
        entry = self.manifest["pairs"].get(name)
        return (entry is not None and entry.get("hash") == digest and entry.get("labeller") == labeller
                and all(p.is_file() for p in self.files(name)))

    def write_pair(self, name: str, left: np.ndarray, right: np.ndarray, label: np.ndarray, digest: str,
                   labeller: str) -> float:
        """Store a pair and its label (each file atomically, the manifest last); returns the labelled share."""
        from .data.io import write_image, write_pfm

        left_path, right_path, disp_path = self.files(name)
        write_image(left_path, left)
        write_image(right_path, right)
        write_pfm(disp_path, label)
        share = float((label > 0).mean())
        self.manifest["pairs"][name] = {"hash": digest, "labeller": labeller, "labelled": round(share, 4)}
        self.save_manifest()
        return share

    def prune(self, keep: Iterable[str]) -> int:
        """Remove the pairs not in ``keep`` (an earlier run's inputs); returns how many went."""
        keep = set(keep)
        gone = [n for n in self.manifest["pairs"] if n not in keep]
        for name in gone:
            for p in self.files(name):
                p.unlink(missing_ok=True)
            del self.manifest["pairs"][name]
        if gone:
            self.save_manifest()
        return len(gone)


@dataclass
class LabelSummary:
    """What :func:`label_pairs` did.

    Attributes:
        names: every pair's name, in input order.
        labelled: pairs labelled by this run.
        reused: pairs whose label was already there.
        removed: pairs of an earlier run no longer among the inputs.
        shares: per pair, the share of its pixels with a label.
        size: the smallest height and width among the pairs.
        stopped: a stop signal ended the labelling early (what was labelled is kept).
    """

    names: list[str] = field(default_factory=list)
    labelled: int = 0
    reused: int = 0
    removed: int = 0
    shares: list[float] = field(default_factory=list)
    size: tuple[int, int] | None = None
    stopped: bool = False


def label_pairs(frames: Iterable[tuple[str, np.ndarray, np.ndarray]], work: WorkFolder, predictor,
                progress: Callable[[int, int], None] | None = None,
                should_stop: Callable[[], bool] = lambda: False) -> LabelSummary:
    """Store every pair in ``work`` and label those without a label from this labeller.

    Args:
        frames: ``(name, left, right)`` rectified views (uint8 or uint16, grey or RGB), names unique.
        work: the work folder.
        predictor: the labeller (:func:`label_predictor`).
        progress: called as ``progress(labelled, reused)`` after each pair.
        should_stop: checked between pairs; True ends the labelling early (``stopped``).

    Raises:
        ValueError: a name given twice, or a pair whose views differ in size.
    """
    labeller = labeller_key(predictor)
    summary = LabelSummary()
    seen: set[str] = set()
    for name, left, right in frames:
        if name in seen:
            raise ValueError(f"two pairs are named {name!r}")
        seen.add(name)
        if left.shape[:2] != right.shape[:2]:
            raise ValueError(f"pair {name}: the views differ in size ({left.shape[1]}x{left.shape[0]} and "
                             f"{right.shape[1]}x{right.shape[0]})")
        h, w = left.shape[:2]
        summary.size = (h, w) if summary.size is None else (min(summary.size[0], h), min(summary.size[1], w))
        summary.names.append(name)
        digest = pair_hash(left, right)
        if work.labelled(name, digest, labeller):
            summary.reused += 1
            summary.shares.append(float(work.manifest["pairs"][name]["labelled"]))
        else:
            label = label_pair(predictor, left, right)
            summary.shares.append(work.write_pair(name, left, right, label, digest, labeller))
            summary.labelled += 1
        if progress is not None:
            progress(summary.labelled, summary.reused)
        if should_stop():
            summary.stopped = True
            return summary
    summary.removed = work.prune(summary.names)
    work.save_manifest()
    return summary


def blend_weights(trained, start, share: float):
    """``trained`` with each floating-point tensor of its state set to ``share`` of its own plus ``1 -
    share`` of ``start``'s (the same network); counters (BatchNorm's batch counts) stay ``trained``'s.
    On the noisy rooms the mean (0.5) kept about 70 % of a run's gain on the camera's family and none of
    its losses elsewhere (research/lineage.md, "Adapting to a camera")."""
    if not 0.0 < share <= 1.0:
        raise ValueError(f"the fine-tuned weights' share must lie in (0, 1], got {share}")
    theirs = start.state_dict()
    ours = trained.state_dict()
    if ours.keys() != theirs.keys() or any(ours[k].shape != theirs[k].shape for k in ours):
        raise ValueError("the fine-tuned and the starting weights are not the same network")
    trained.load_state_dict({k: (share * v + (1.0 - share) * theirs[k].to(v.dtype)) if v.is_floating_point() else v
                             for k, v in ours.items()})
    return trained


def score_network(model, work: WorkFolder, held_out: float, device: str = "auto") -> dict:
    """The network alone (scale 1, PyTorch fp32) against the labels of the held-out pairs, pooled over
    their labelled pixels.

    Args:
        model: a :class:`~lightstereo.models.lightstereo.LightStereo`.
        work: the work folder (labelled).
        held_out: the share held out (``StereoFolder``'s ``val_fraction``).

    Returns:
        ``{"pairs", "pixels", "bad3" (%), "epe" (px)}``.
    """
    from .data.benchmarks.stereo_folder import StereoFolder
    from .metrics import image_sums, metrics_from_sums
    from .predict import StereoPredictor

    pairs = StereoFolder(work.pairs, split="val", val_fraction=held_out)
    predictor = StereoPredictor(model.eval(), device=device, backend="torch", pipeline="network")
    total: dict[str, float] = {}
    for i in range(len(pairs)):
        sample = pairs[i]
        sums = image_sums(predictor(sample["left"], sample["right"]).disparity, sample["disp"], sample["valid"])
        for k, v in sums.items():
            total[k] = total.get(k, 0) + v
    m = metrics_from_sums(total)
    return {"pairs": len(pairs), "pixels": int(m["n_valid"]), "bad3": m["bad3"], "epe": m["epe"]}


def adapt_config(recipe: dict, overrides: Iterable[tuple[list[str], object]], *, work: WorkFolder,
                 held_out: float, size: tuple[int, int], weights=None, model: str | None = None,
                 max_disp: int | None = None, steps: int | None = None, device: str | None = None) -> dict:
    """The training config of an adaptation: ``recipe`` with the camera entry pointed at ``work``, the
    crop fitted to the frames (``size``: height, width), each synthetic entry rendered at its own size
    and range (those the shipped weights were trained at; 288x512 with 128 px where it gives none),
    made at least as large as the crop (the range grown with the width), then the arguments given,
    then ``overrides`` (``--set``)."""
    import copy

    from .train import build_config, set_dotted

    recipe = copy.deepcopy(recipe)
    data, m_cfg, t_cfg = recipe.setdefault("data", {}), recipe.setdefault("model", {}), recipe.setdefault("train", {})
    specs = data.get("train")
    if not isinstance(specs, list) or not any(s.get("name") == "folder" for s in specs):
        raise ValueError("an adapt recipe's data.train lists the camera's folder (name: folder) among its datasets")
    crop = list(data.setdefault("augment", {}).get("crop") or [320, 640])
    crop = [max(32, min(int(c), s // 32 * 32)) for c, s in zip(crop, size)]
    data["augment"]["crop"] = crop
    for spec in specs:
        if spec.get("name") == "folder":
            spec["root"] = str(work.pairs)
            spec["options"] = {**(spec.get("options") or {}), "val_fraction": float(held_out)}
        elif spec.get("name") == "synthetic":
            options = {"height": 288, "width": 512, "max_disp": 128, **(spec.get("options") or {})}
            height, width = max(int(options["height"]), crop[0]), max(int(options["width"]), crop[1])
            grown = int(min(192, round(int(options["max_disp"]) * width / int(options["width"]))))
            spec["options"] = {**options, "height": height, "width": width, "max_disp": grown}
    for key, value in (("weights", weights), ("name", model), ("max_disp", max_disp)):
        if value is not None:
            m_cfg[key] = value
    if steps is not None:
        t_cfg.update(steps=int(steps), epochs=None)
    if device is not None:
        t_cfg["device"] = device
    for keys, value in overrides:
        set_dotted(recipe, keys, value)
    return build_config(recipe)


# Settings that change how a run is carried out, not where it goes: a run stopped with one of them
# (train.stop_at_step, say) is continued without it.
_NOT_IN_RUN_KEY = {"train": ("stop_at_step", "max_minutes", "log_every", "ckpt_every", "keep_checkpoints",
                             "tensorboard", "threads", "device"),
                   "data": ("num_workers",)}


def run_folder(work: WorkFolder, cfg: dict) -> Path:
    """The run folder of ``cfg`` and the labels in ``work``: one per config and labelling, so that the same
    command resumes its run, another (more steps, another rate) starts its own from the same labels, and
    pairs labelled anew (another labeller, pairs re-recorded, added or dropped) start a new run."""
    import yaml

    key = {section: ({k: v for k, v in values.items() if k not in _NOT_IN_RUN_KEY.get(section, ())}
                     if isinstance(values, dict) else values) for section, values in cfg.items()}
    pairs = work.manifest["pairs"]
    key["labels"] = sorted([name, entry["hash"], entry["labeller"]] for name, entry in pairs.items())
    digest = hashlib.sha1(yaml.safe_dump(key, sort_keys=True).encode()).hexdigest()[:10]
    return work.root / f"run-{digest}"


def image_frames(pairs, every: int = 1) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """``(stem, left, right)`` of matched files (:func:`lightstereo.pairs.match_pairs`), every ``every``-th."""
    from .data.io import read_image

    for pair in pairs[::every]:
        yield pair.stem, read_image(pair.left), read_image(pair.right)


def stream_frames(stream, every: int = 1) -> Iterator[tuple[str, np.ndarray, np.ndarray]]:
    """``(index as 000000, left, right)`` of a :class:`lightstereo.video.StereoStream`, every ``every``-th."""
    for i, (left, right) in enumerate(stream):
        if i % every == 0:
            yield f"{i:06d}", np.ascontiguousarray(left), np.ascontiguousarray(right)
