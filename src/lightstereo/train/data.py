"""Training data: datasets built from config specs, the augmenting wrapper, the resumable sampler, the loader.

:func:`build_training_data` is where a run's data comes together; a new kind of dataset spec goes in
:func:`build_dataset_from_spec` (one spec) or :func:`build_datasets` (how several specs combine).
"""
from __future__ import annotations

import functools
import signal
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import torch

from ..data.mixing import WeightedMixture
from .distributed import DistInfo
from .signals import current_sigchld_handler, restore_sigchld_handler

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
        from ..data.synthetic import SyntheticStereo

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
        from ..data import build_dataset

        if not spec.get("root"):
            raise ValueError(f"dataset {name!r} needs a root folder (--root DIR or data.train.root)")
        dataset = build_dataset(name, spec["root"], spec.get("split", "train"), **options)
    repeat = int(spec.get("repeat", 1) or 1)
    if repeat > 1:
        dataset = torch.utils.data.ConcatDataset([dataset] * repeat)
    if len(dataset) == 0:
        raise ValueError(f"dataset {name!r} ({spec.get('root')}, split {spec.get('split')}) is empty")
    return dataset


def build_datasets(spec, max_disp: int, epoch_size: int | None = None):
    """One dataset from one spec or a list of specs: concatenated, or a
    :class:`lightstereo.data.mixing.WeightedMixture` when every spec has a ``weight``."""
    specs = _dataset_specs(spec)
    weighted = [s for s in specs if s.get("weight") is not None]
    if weighted and len(weighted) != len(specs):
        raise ValueError("data.train: give every dataset a weight (a weighted mixture) or none (concatenated); "
                         f"{len(weighted)} of {len(specs)} have one")
    if epoch_size is not None and not weighted:
        raise ValueError("data.epoch_size applies to a weighted data.train (every dataset with a weight)")
    parts = [build_dataset_from_spec(s, max_disp) for s in specs]
    if not parts:
        return None
    if weighted:
        names = [str(s.get("label") or s["name"]) for s in specs]
        return WeightedMixture(parts, [s["weight"] for s in specs], names, epoch_size)
    return parts[0] if len(parts) == 1 else torch.utils.data.ConcatDataset(parts)


def _sampler_for(dataset, batch_size: int, seed: int, rank: int = 0, world_size: int = 1) -> ResumableBatchSampler:
    """The sampler of a training dataset: a plain permutation, or a weighted mixture's draw."""
    if isinstance(dataset, WeightedMixture):
        return ResumableBatchSampler(dataset.epoch_size, batch_size, seed, rank, world_size,
                                     order=functools.partial(dataset.epoch_order, seed))
    return ResumableBatchSampler(len(dataset), batch_size, seed, rank, world_size)


_BATCH_KEYS = ("left", "right", "disp", "valid")


class AugmentedDataset(torch.utils.data.Dataset):
    """Wrap a dataset of sample dicts: item ``(index, seed)`` -> transformed sample.

    The augmentation generator is seeded with ``seed``, so the result does not depend on which worker
    process renders it. Only the tensors a training batch needs are kept (plus ``name``).
    """

    def __init__(self, dataset, transform, part_transforms: list | None = None) -> None:
        self.dataset = dataset
        self.transform = transform
        # One transform per dataset of a weighted mixture (a spec's own ``augment``), else None.
        self.part_transforms = part_transforms

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, item: tuple[int, int]) -> dict:
        index, seed = item
        sample = self.dataset[int(index)]
        transform = self.transform
        if self.part_transforms is not None:
            transform = self.part_transforms[self.dataset.locate(int(index))[0]]
        sample = transform(sample, np.random.default_rng(int(seed)))
        out = {k: sample[k] for k in _BATCH_KEYS}
        out["name"] = str(sample.get("name", index))
        return out


class ResumableBatchSampler:
    """Batches of ``(dataset index, augmentation seed)`` for one rank, reproducible from (seed, epoch).

    Each epoch is a permutation of the dataset drawn from ``(seed, epoch)``, padded by wrapping to a
    multiple of ``batch_size x world_size`` only when it is shorter than one global batch, cut to whole
    global batches (drop-last) and dealt to the ranks in interleaved order, like
    :class:`torch.utils.data.DistributedSampler`. ``set_epoch(epoch, start_batch)`` lets a resumed run
    skip the batches it already trained on. ``order(epoch, size)``, when given, replaces the permutation:
    the ``size`` dataset indices of an epoch, a pure function of its arguments (a weighted mixture's draw,
    :meth:`lightstereo.data.mixing.WeightedMixture.epoch_order`).
    """

    def __init__(self, num_samples: int, batch_size: int, seed: int, rank: int = 0, world_size: int = 1,
                 order: Callable[[int, int], np.ndarray] | None = None) -> None:
        self.num_samples, self.batch_size, self.seed = int(num_samples), int(batch_size), int(seed)
        self.rank, self.world_size = int(rank), int(world_size)
        self.epoch, self.start_batch = 0, 0
        self.order = order

    @property
    def batches_per_epoch(self) -> int:
        return max(self.num_samples // (self.batch_size * self.world_size), 1)

    def set_epoch(self, epoch: int, start_batch: int = 0) -> None:
        self.epoch, self.start_batch = int(epoch), int(start_batch)

    def epoch_order(self, epoch: int) -> np.ndarray:
        need = self.batches_per_epoch * self.batch_size * self.world_size
        if self.order is not None:
            return np.asarray(self.order(int(epoch), need), dtype=np.int64)
        rng = np.random.default_rng([self.seed, int(epoch), 0x5A3])
        order = rng.permutation(self.num_samples)
        if order.size < need:
            order = np.resize(order, need)
        return order[:need]

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        from ..data.transforms import sample_seed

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


def build_transform(cfg: dict, override: Mapping | None = None):
    """The training augmentation that ``cfg["data"]["augment"]`` describes (crop first, then the stages),
    with ``override`` (a dataset spec's own ``augment``) replacing its stages by name."""
    from ..data.transforms import build_transforms

    aug = dict(cfg["data"]["augment"])
    if override:
        if not isinstance(override, Mapping):
            raise ValueError(f"a dataset spec's augment must be a mapping of stages, got {override!r}")
        if "crop" in override:
            raise ValueError("a dataset spec's augment cannot change the crop: one batch holds one size")
        aug.update(override)
    crop = aug.pop("crop", None)
    return build_transforms(tuple(crop) if crop is not None else None, **aug)


def part_transforms(cfg: dict, train_ds) -> list | None:
    """One transform per dataset when some spec of a weighted ``data.train`` has its own ``augment``."""
    specs = _dataset_specs(cfg["data"]["train"])
    if not any(s.get("augment") for s in specs):
        return None
    if not isinstance(train_ds, WeightedMixture) or len(train_ds.datasets) != len(specs):
        raise ValueError("a dataset spec's own augment needs a weighted data.train (every dataset with a weight)")
    return [build_transform(cfg, s.get("augment")) for s in specs]


@dataclass
class TrainingData:
    """What a run trains and validates on, and the schedule length the data implies.

    Attributes:
        train_dataset: the dataset of sample dicts that is trained on.
        val_dataset: the validation dataset, or None (no validation).
        val_max_samples: validate on at most this many samples (None: all).
        sampler: the rank's :class:`ResumableBatchSampler` over ``train_dataset``.
        loader: the DataLoader that renders the sampler's batches.
        steps_per_epoch: optimiser steps per pass over the data (global batches).
        total_steps: the length of the schedule (``train.steps``, or epochs x steps per epoch).
        mixture: ``train_dataset`` when it is a weighted mixture (the log counts its draws), else None.
    """

    train_dataset: torch.utils.data.Dataset
    val_dataset: torch.utils.data.Dataset | None
    val_max_samples: int | None
    sampler: ResumableBatchSampler
    loader: torch.utils.data.DataLoader
    steps_per_epoch: int
    total_steps: int
    mixture: WeightedMixture | None = None


def build_training_data(cfg: dict, dist: DistInfo, device: torch.device, train_dataset=None,
                        val_dataset=None) -> TrainingData:
    """Datasets, sampler and loader of a run, from ``cfg["data"]`` unless datasets are passed in.

    Raises:
        ValueError: no training dataset, or a bad dataset spec.
    """
    t_cfg = cfg["train"]
    max_disp = int(cfg["model"]["max_disp"])
    train_ds = train_dataset if train_dataset is not None else build_datasets(cfg["data"]["train"], max_disp,
                                                                              cfg["data"].get("epoch_size"))
    if train_ds is None:
        raise ValueError("no training dataset: set data.train or pass --dataset/--root")
    val_spec = cfg["data"]["val"]
    val_ds = val_dataset
    if val_ds is None and val_spec:
        val_ds = build_datasets({k: v for k, v in val_spec.items() if k != "max_samples"}, max_disp)
    val_max = (val_spec or {}).get("max_samples") if isinstance(val_spec, Mapping) else None

    parts = part_transforms(cfg, train_ds) if train_dataset is None else None
    sampler = _sampler_for(train_ds, int(t_cfg["batch_size"]), int(t_cfg["seed"]), dist.rank, dist.world_size)
    steps_per_epoch = sampler.batches_per_epoch
    total_steps = int(t_cfg["steps"]) if t_cfg["steps"] is not None else int(t_cfg["epochs"]) * steps_per_epoch
    workers = int(cfg["data"]["num_workers"])
    loader = torch.utils.data.DataLoader(
        AugmentedDataset(train_ds, build_transform(cfg), parts), batch_sampler=sampler, num_workers=workers,
        persistent_workers=workers > 0, worker_init_fn=_worker_init if workers > 0 else None,
        pin_memory=device.type == "cuda", prefetch_factor=2 if workers > 0 else None)
    mixture = train_ds if isinstance(train_ds, WeightedMixture) else None
    return TrainingData(train_ds, val_ds, val_max, sampler, loader, steps_per_epoch, total_steps, mixture)


def shutdown_loader(loader: torch.utils.data.DataLoader) -> None:
    """Stop a loader's persistent workers now.

    They would otherwise live until garbage collection and exit at some random later point, into torch's
    SIGCHLD handler (seen to crash a process that had also loaded OpenVINO).
    """
    iterator = getattr(loader, "_iterator", None)
    if iterator is not None and hasattr(iterator, "_shutdown_workers"):
        iterator._shutdown_workers()
    loader._iterator = None


def training_batches(cfg: dict, count: int, seed: int = 0):
    """``count`` augmented ``(left, right)`` batches of a run's training data, as its config gives it."""
    ds = build_datasets(cfg["data"]["train"], int(cfg["model"]["max_disp"]), cfg["data"].get("epoch_size"))
    if ds is None:
        raise ValueError("the config has no training dataset (data.train)")
    sampler = _sampler_for(ds, int(cfg["train"]["batch_size"]), seed)
    workers = int(cfg["data"]["num_workers"])
    loader = torch.utils.data.DataLoader(AugmentedDataset(ds, build_transform(cfg), part_transforms(cfg, ds)),
                                         batch_sampler=sampler,
                                         num_workers=workers, worker_init_fn=_worker_init if workers else None)
    previous_sigchld = current_sigchld_handler()
    iterator = iter(loader)
    try:
        for i, batch in enumerate(iterator):
            if i >= count:
                break
            yield batch["left"], batch["right"]
    finally:
        # As after training: stop the workers now and give SIGCHLD back (see shutdown_loader).
        if hasattr(iterator, "_shutdown_workers"):
            iterator._shutdown_workers()
        restore_sigchld_handler(previous_sigchld)

