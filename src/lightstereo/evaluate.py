"""Evaluation on a benchmark with that benchmark's protocol, on one process or sharded under torchrun.

A *protocol* fixes which pixels are scored (all pixels with ground truth, or the non-occluded ones),
the ground-truth range, how images are aggregated and which number is the headline, so that results
can be set next to published tables. :data:`PROTOCOLS` holds one per dataset; the chosen protocol is
written into every output.

A *method* is any ``predict_fn(left, right) -> disparity``: ``left``/``right`` H x W x 3 uint8 RGB,
the result float32 H x W in pixels at the input size, NaN where the method has no value (those pixels
are counted as errors and reported as holes, see :mod:`lightstereo.metrics`). :func:`model_predict_fn`
builds one from a LightStereo checkpoint, :func:`sgbm_predict_fn` from OpenCV's SGBM.
"""
from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .metrics import BAD_KEYS, MetricAccumulator

PredictFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

REGIONS = ("all", "noc")


@dataclass(frozen=True)
class Protocol:
    """How one benchmark is scored.

    Attributes:
        name: the protocol's key in :data:`PROTOCOLS`.
        headline: the metric reported first (a key of :func:`lightstereo.metrics.stereo_metrics`).
        regions: the pixel sets scored, the headline's first: ``"all"`` (every pixel with ground truth)
            and/or ``"noc"`` (non-occluded pixels, when the dataset gives a non-occlusion mask).
        max_disp: ground truth at or above this disparity (pixels) is not scored; ``None``: no bound.
        aggregation: ``"pooled"`` (over all pixels) or ``"per_image_mean"``: which one the headline uses.
            Both are always computed and written.
        description: one line, printed with every result.
        default_split: the split evaluated when none is given.
        dataset_options: keyword arguments given to ``build_dataset`` by default (e.g. a resolution).
    """

    name: str
    headline: str
    regions: tuple[str, ...]
    max_disp: float | None
    aggregation: str
    description: str
    default_split: str | None = None
    dataset_options: tuple[tuple[str, Any], ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.aggregation not in ("pooled", "per_image_mean"):
            raise ValueError(f"protocol {self.name}: aggregation must be 'pooled' or 'per_image_mean'")
        if not self.regions or any(r not in REGIONS for r in self.regions):
            raise ValueError(f"protocol {self.name}: regions must be drawn from {REGIONS}, got {self.regions}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["regions"] = list(self.regions)
        d["dataset_options"] = dict(self.dataset_options)
        return d


PROTOCOLS: dict[str, Protocol] = {p.name: p for p in (
    Protocol("sceneflow", "epe", ("all",), 192.0, "per_image_mean",
             "SceneFlow test (LightStereo/OpenStereo protocol): pixels with 0 < gt < 192, "
             "metrics per image then averaged; EPE is the headline", default_split="test"),
    Protocol("kitti2015", "d1", ("all", "noc"), None, "pooled",
             "KITTI 2015: D1-all (error > 3 px and > 5 % of gt) on disp_occ (all pixels with ground truth), "
             "also on disp_noc; pooled over all pixels, as the benchmark's devkit", default_split="train"),
    Protocol("kitti2012", "d1", ("all", "noc"), None, "pooled",
             "KITTI 2012: D1-all (error > 3 px and > 5 % of gt) on disp_occ (all pixels with ground truth), "
             "also on disp_noc; pooled over all pixels (bad3 is KITTI 2012's own Out-3)",
             default_split="train"),
    Protocol("middlebury2014", "bad2", ("noc", "all"), None, "per_image_mean",
             "Middlebury 2014 (the paper's generalisation protocol): bad-2 (error > 2 px) on non-occluded "
             "pixels at half resolution (MiddEval3 trainingH; the full 2014 scenes download is evaluated as "
             "stored), averaged over images", default_split="train", dataset_options=(("resolution", "H"),)),
    Protocol("eth3d", "bad1", ("noc", "all"), None, "per_image_mean",
             "ETH3D two-view: bad-1 (error > 1 px) on non-occluded pixels, averaged over images",
             default_split="train"),
    Protocol("drivingstereo", "d1", ("all",), None, "pooled",
             "DrivingStereo (half-size images): D1-all (error > 3 px and > 5 % of gt) on all pixels with "
             "LiDAR-derived ground truth, pooled over all pixels as KITTI", default_split="test"),
    Protocol("folder", "epe", ("all",), None, "per_image_mean",
             "your own folder: EPE, D1 and bad-N on every pixel with ground truth (disp/ or depth/, within "
             "mask/ when given), averaged over images", default_split="all"),
    Protocol("synthetic", "epe", ("all", "noc"), None, "per_image_mean",
             "lightstereo synthetic scenes (held-out seed): EPE and bad-2 on all pixels with ground truth, "
             "averaged over images", default_split="test"),
)}


def get_protocol(name: str | Protocol) -> Protocol:
    """The protocol for a dataset name (case-insensitive) or a :class:`Protocol` itself.

    Raises:
        ValueError: no protocol of that name.
    """
    if isinstance(name, Protocol):
        return name
    key = str(name).lower().replace("-", "").replace("_", "")
    for p in PROTOCOLS.values():
        if p.name.replace("_", "") == key:
            return p
    raise ValueError(f"no evaluation protocol for {name!r}; known: {', '.join(PROTOCOLS)}")


def region_mask(sample: Mapping[str, Any], region: str) -> np.ndarray | None:
    """The bool H x W mask of ``region`` for one sample, or ``None`` if the sample cannot give it.

    ``all`` is the sample's ``valid``; ``noc`` is ``valid`` and the non-occlusion mask (sample key
    ``nonocc``, True where visible in both views, or ``occluded``, its complement).
    """
    valid = np.asarray(sample["valid"], dtype=bool)
    if region == "all":
        return valid
    if region == "noc":
        if sample.get("nonocc") is not None:
            return valid & np.asarray(sample["nonocc"], dtype=bool)
        if sample.get("occluded") is not None:
            return valid & ~np.asarray(sample["occluded"], dtype=bool)
        return None
    raise ValueError(f"unknown region {region!r}; known: {REGIONS}")


# ------------------------------------------------------------------------------------------ methods


def sgbm_predict_fn(max_disp: int = 192, **overrides) -> PredictFn:
    """OpenCV SGBM as a method (:mod:`lightstereo.pipeline.sgbm`); its rejected pixels come back as NaN holes."""
    from .pipeline.sgbm import SGBM, SGBMConfig

    return SGBM(SGBMConfig(max_disp=int(max_disp)), **overrides)


def model_predict_fn(model: str | None = None, weights: str | None = None, device: str = "auto",
                     max_disp: int | None = None, pipeline: PipelineConfig | str = "network",
                     backend: str = "torch") -> PredictFn:
    """A LightStereo network as a method, through :class:`lightstereo.predict.StereoPredictor`.

    The predictor pads each pair to a multiple of 32 (top and right, as the authors do) and crops the
    prediction back, so metrics are computed on the original pixels only.

    Args:
        model: variant name; None with ``weights`` given reads the variant (and ``max_disp``) from the
            checkpoint, None without weights is ``lightstereo_s``.
        weights: checkpoint path or weights tag; None: the variant's shipped weights (the predictor warns
            when there are none and the network is untrained).
        device: ``auto``, ``cpu``, ``cuda``, ``cuda:1`` ...
        max_disp: disparity range, pixels (default: the checkpoint's, or 192).
        pipeline: the stages around the network (:class:`lightstereo.pipeline.PipelineConfig` or a
            preset's name); ``network``, the default, is the benchmarks' protocol: the network alone, on
            the pair at its own size.
        backend: the predictor's backend; ``torch`` (fp32), the default, is the reference arithmetic.

    Returns:
        ``predict_fn`` with a ``label`` attribute naming the network, the weights and the pipeline.

    Raises:
        ValueError: ``max_disp`` disagrees with the checkpoint's.
    """
    from .pipeline.settings import PipelineConfig
    from .predict import StereoPredictor

    if model is None and weights is not None:
        from .models import load_model

        net = load_model(weights)
        if max_disp is not None and max_disp != net.config.max_disp:
            raise ValueError(f"{weights} was trained with max_disp {net.config.max_disp}, not {max_disp}: "
                             f"leave --max-disp out")
        config = PipelineConfig.preset(pipeline) if isinstance(pipeline, str) else pipeline
        predictor = StereoPredictor(net, device=device, backend=backend, pipeline=config)
        # Told its weights, the predictor resolves fuse="auto" as for the weights by name (planes for the
        # package's synthetic weights, by tag or by file), not as for an anonymous instance.
        predictor.weights = weights
        predictor.pipeline = config
    else:
        predictor = StereoPredictor(model=model or "lightstereo_s", weights=weights, device=device,
                                    max_disp=192 if max_disp is None else max_disp, backend=backend,
                                    pipeline=pipeline)

    def predict(left: np.ndarray, right: np.ndarray) -> np.ndarray:
        return np.asarray(predictor(left, right).disparity, dtype=np.float32)

    predict.label = predictor.config.name + (f" ({weights})" if weights is not None else " (untrained)"
                                              if predictor.untrained else f" ({predictor.weights})")
    predict.label += f"; {predictor.pipeline.describe()}"
    return predict


def load_method(spec: str) -> Callable[..., PredictFn]:
    """A method factory from ``"sgbm"`` or ``"package.module:factory"``.

    The second form lets other code (and the tests) plug a method into ``lightstereo eval`` without
    editing this module: ``factory(max_disp=..., device=...)`` must return a ``predict_fn``.

    Raises:
        ValueError: unknown method, or a factory that cannot be imported.
    """
    if spec == "sgbm":
        return lambda max_disp=192, device=None: sgbm_predict_fn(max_disp)
    if ":" in spec:
        import importlib

        module_name, _, attr = spec.partition(":")
        try:
            factory = getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"cannot load method {spec!r}: {exc}") from exc
        if not callable(factory):
            raise ValueError(f"method {spec!r} is not callable")
        return factory
    raise ValueError(f"unknown method {spec!r}: use 'sgbm' or 'package.module:factory'")


# --------------------------------------------------------------------------------------- distributed


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def init_distributed(use_cuda: bool = False) -> DistInfo:
    """Join the process group when launched by ``torchrun`` (``WORLD_SIZE > 1``).

    Uses NCCL when evaluating on CUDA (after selecting the GPU ``LOCAL_RANK``), Gloo otherwise. A
    process group already set up by the caller is reused.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    import torch
    import torch.distributed as dist

    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        if use_cuda:
            torch.cuda.set_device(local_rank)
        dist.init_process_group(backend="nccl" if use_cuda else "gloo")
    return DistInfo(dist.get_rank(), dist.get_world_size(), local_rank)


def _gather(obj: Any, dist_info: DistInfo) -> list[Any]:
    if dist_info.world_size == 1:
        return [obj]
    import torch.distributed as dist

    out: list[Any] = [None] * dist_info.world_size
    dist.all_gather_object(out, obj)
    return out


# ----------------------------------------------------------------------------------------- evaluation


@dataclass
class EvaluationResult:
    """Metrics of one method on one dataset under one protocol (all images, after merging shards).

    Attributes:
        protocol: the protocol used.
        accumulators: one :class:`~lightstereo.metrics.MetricAccumulator` per region that was scored.
        n_images: images evaluated.
        seconds_per_image: mean wall time of ``predict_fn`` per image (seconds), over all processes.
        dataset, split, method: labels written into the outputs.
        extras: what ``on_sample`` returned per image index (merged from every process).
        processes: how many processes shared the work.
    """

    protocol: Protocol
    accumulators: dict[str, MetricAccumulator]
    n_images: int
    seconds_per_image: float | None = None
    dataset: str | None = None
    split: str | None = None
    method: str | None = None
    extras: dict[int, Any] = field(default_factory=dict)
    processes: int = 1

    @property
    def headline_region(self) -> str:
        """The protocol's first region, or the first one every image could be scored on."""
        for region in self.protocol.regions:
            acc = self.accumulators.get(region)
            if acc is not None and len(acc) == self.n_images:
                return region
        return "all"

    def summary(self, region: str | None = None, aggregation: str | None = None) -> dict[str, Any]:
        acc = self.accumulators[region or self.headline_region]
        agg = aggregation or self.protocol.aggregation
        return acc.pooled() if agg == "pooled" else acc.per_image_mean()

    @property
    def headline_value(self) -> float | None:
        return self.summary()[self.protocol.headline]

    def notes(self) -> list[str]:
        out = []
        for region in self.protocol.regions:
            n = len(self.accumulators.get(region, ()))
            if n < self.n_images:
                out.append(f"region '{region}' scored on {n} of {self.n_images} images: the dataset gives "
                           f"no non-occlusion mask for the others")
        if self.headline_region != self.protocol.regions[0]:
            out.append(f"headline on region '{self.headline_region}' instead of '{self.protocol.regions[0]}'")
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON document: ``dataset``, ``split``, ``protocol``, ``pooled``, ``per_image_mean``,
        ``images`` (headline region), plus ``headline``, ``regions`` (every region) and ``timing``."""
        head = self.headline_region
        regions = {r: {"pooled": acc.pooled(), "per_image_mean": acc.per_image_mean()}
                   for r, acc in self.accumulators.items()}
        per_region_images = {r: {rec["index"]: rec for rec in acc.images()} for r, acc in self.accumulators.items()}
        images = []
        for rec in self.accumulators[head].images():
            entry = dict(rec)
            others = {r: {k: v for k, v in recs[rec["index"]].items() if k not in ("index", "name")}
                      for r, recs in per_region_images.items() if r != head and rec["index"] in recs}
            if others:
                entry["regions"] = others
            images.append(entry)
        return {
            "dataset": self.dataset,
            "split": self.split,
            "method": self.method,
            "protocol": {**self.protocol.to_dict(), "headline_region": head},
            "headline": {"metric": self.protocol.headline, "region": head,
                         "aggregation": self.protocol.aggregation, "value": self.headline_value},
            "n_images": self.n_images,
            "pooled": regions[head]["pooled"],
            "per_image_mean": regions[head]["per_image_mean"],
            "regions": regions,
            "images": images,
            "notes": self.notes(),
            "timing": {"seconds_per_image": self.seconds_per_image, "processes": self.processes},
        }


def evaluate(dataset: Sequence[Mapping[str, Any]], predict_fn: PredictFn, protocol: str | Protocol, *,
             max_samples: int | None = None, indices: Iterable[int] | None = None,
             dist_info: DistInfo | None = None, progress: bool = False,
             on_sample: Callable[[int, Mapping[str, Any], np.ndarray], Any] | None = None,
             dataset_name: str | None = None, split: str | None = None,
             method: str | None = None) -> EvaluationResult:
    """Run ``predict_fn`` over a dataset and score it with ``protocol``.

    Args:
        dataset: indexable samples (dicts with ``left``, ``right``, ``disp``, ``valid``, ``name``, and
            optionally ``nonocc``/``occluded`` for the non-occluded region).
        predict_fn: ``(left, right) -> disparity``: H x W x 3 uint8 RGB in, float32 H x W pixels out,
            same size as the input, NaN where the method has no value.
        protocol: a :class:`Protocol` or its name.
        max_samples: evaluate only the first ``max_samples`` images.
        indices: evaluate these dataset indices (default: all, or the first ``max_samples``).
        dist_info: when ``world_size > 1``, this process scores indices ``rank::world_size`` and the
            results of every process are merged (``all_gather_object``), so each process returns the
            same complete result, equal to a one-process run.
        progress: show a tqdm bar (stderr) on the main process.
        on_sample: called as ``on_sample(index, sample, prediction)`` after each image (e.g. to save the
            prediction); what it returns (picklable) is collected in ``EvaluationResult.extras``.
        dataset_name, split, method: labels for the outputs.

    Returns:
        The :class:`EvaluationResult`.

    Raises:
        ValueError: ``predict_fn`` returned a map of the wrong shape; ``max_samples`` < 1.
    """
    protocol = get_protocol(protocol)
    dist_info = dist_info or DistInfo()
    if max_samples is not None and max_samples < 1:
        raise ValueError(f"max_samples must be at least 1, got {max_samples}")
    all_indices = list(range(len(dataset))) if indices is None else [int(i) for i in indices]
    if max_samples is not None:
        all_indices = all_indices[:max_samples]
    mine = all_indices[dist_info.rank::dist_info.world_size]

    # "all" is always scored: it is the fallback headline when a dataset has no non-occlusion masks.
    regions = protocol.regions if "all" in protocol.regions else (*protocol.regions, "all")
    accs = {r: MetricAccumulator() for r in regions}
    extras: dict[int, Any] = {}
    seconds = 0.0
    bar = None
    if progress and dist_info.is_main:
        from tqdm import tqdm

        # The bar counts this process's shard; the others advance at the same pace.
        bar = tqdm(total=len(mine), desc=f"eval {dataset_name or protocol.name}", unit="img", dynamic_ncols=True)
    for index in mine:
        sample = dataset[index]
        gt = np.asarray(sample["disp"], dtype=np.float32)
        start = time.perf_counter()
        pred = predict_fn(sample["left"], sample["right"])
        seconds += time.perf_counter() - start
        pred = np.asarray(pred, dtype=np.float32)
        if pred.ndim == 3 and pred.shape[0] == 1:
            pred = pred[0]
        if pred.shape != gt.shape:
            raise ValueError(f"{method or 'method'} returned a {pred.shape} disparity for {sample['name']!r} "
                             f"whose ground truth is {gt.shape}: predictions must be at the input size")
        for region, acc in accs.items():
            mask = region_mask(sample, region)
            if mask is not None:
                acc.add(index, str(sample["name"]), pred, gt, mask, protocol.max_disp)
        if on_sample is not None:
            extra = on_sample(index, sample, pred)
            if extra is not None:
                extras[index] = extra
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()

    payload = {"states": {r: a.state() for r, a in accs.items()}, "seconds": seconds, "n": len(mine),
               "extras": extras}
    merged = {r: MetricAccumulator() for r in regions}
    total_seconds, total_n, all_extras = 0.0, 0, {}
    for part in _gather(payload, dist_info):
        for region, state in part["states"].items():
            merged[region].merge(state)
        total_seconds += part["seconds"]
        total_n += part["n"]
        all_extras.update(part["extras"])
    accumulators = {r: a for r, a in merged.items() if len(a) or r == "all"}
    return EvaluationResult(protocol=protocol, accumulators=accumulators, n_images=total_n,
                            seconds_per_image=total_seconds / total_n if total_n else None,
                            dataset=dataset_name, split=split, method=method,
                            extras=dict(sorted(all_extras.items())), processes=dist_info.world_size)


# ---------------------------------------------------------------------------------------- formatting

TABLE_KEYS = ("epe", "d1", *BAD_KEYS, "rmse", "holes")


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.3f}"
    return str(value)


def format_table(result: EvaluationResult) -> str:
    """A plain-text summary: the protocol, the headline, and every metric for each region and aggregation.

    The headline metric is the first column; ``epe``/``rmse`` are pixels, the rest percent.
    """
    p = result.protocol
    keys = (p.headline, *[k for k in TABLE_KEYS if k != p.headline])
    head_val = result.headline_value
    agg_label = {"pooled": "pooled", "per_image_mean": "per-image mean"}
    lines = [
        f"dataset {result.dataset or '?'} ({result.split or 'default split'}), {result.n_images} images, "
        f"method {result.method or '?'}",
        f"protocol {p.name}: {p.description}",
        f"headline: {p.headline} = {_fmt(head_val)}{'' if p.headline in ('epe', 'rmse') else ' %'} "
        f"({result.headline_region}, {agg_label[p.aggregation]})",
    ]
    lines += [f"note: {n}" for n in result.notes()]
    header = f"{'region':<7} {'aggregation':<15} " + " ".join(f"{k:>8}" for k in keys) + f" {'images':>7}"
    lines += ["", header, "-" * len(header)]
    for region, acc in result.accumulators.items():
        for agg in ("pooled", "per_image_mean"):
            s = acc.pooled() if agg == "pooled" else acc.per_image_mean()
            lines.append(f"{region:<7} {agg_label[agg]:<15} " + " ".join(f"{_fmt(s[k]):>8}" for k in keys)
                         + f" {s['n_images']:>7}")
    if result.seconds_per_image is not None:
        procs = f", {result.processes} processes" if result.processes > 1 else ""
        lines += ["", f"time per image: {1000 * result.seconds_per_image:.1f} ms (prediction only{procs})"]
    return "\n".join(lines)
