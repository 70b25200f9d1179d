"""Training on several datasets at once, each drawn with its own probability.

A recipe's ``data.train`` may list datasets with weights::

    train:
      - {name: sceneflow, root: /data/SceneFlow, weight: 0.5}
      - {name: folder, root: /data/my_pairs, weight: 0.3}
      - {name: synthetic, options: {num_samples: 100000}, weight: 0.2}

:class:`WeightedMixture` puts them behind one index space (dataset 0's samples first, then dataset 1's,
...); :func:`mixture_order` draws an epoch: for every position, which dataset (with probability
``weight / sum(weights)``, whatever the datasets' sizes) and which of its samples (each dataset is walked
through a fresh permutation, so a small dataset repeats only after all of it was seen). The draw is a pure
function of ``(seed, epoch)``; a position's sample is therefore a pure function of ``(seed, epoch,
position)``. Training hands :meth:`WeightedMixture.epoch_order` to
:class:`lightstereo.train.ResumableBatchSampler` as its ``order``, so the mixture keeps that sampler's
sharding over DDP ranks, its per-position augmentation seeds and its exact resumption.
"""
from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np

__all__ = ["WeightedMixture", "mixture_order"]

_MIX_STREAM = 0x313D  # separates these draws from the plain sampler's permutation stream


def _check_weights(weights: Sequence[float], count: int) -> np.ndarray:
    w = np.asarray([float(x) for x in weights], dtype=np.float64)
    if w.shape != (count,):
        raise ValueError(f"mixture: {count} datasets but {w.size} weights")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"mixture: weights must be finite, >= 0 and not all 0, got {list(weights)}")
    return w / w.sum()


def mixture_order(seed: int, epoch: int, lengths: Sequence[int], weights: Sequence[float],
                  size: int) -> tuple[np.ndarray, np.ndarray]:
    """One epoch of a weighted mixture: ``size`` draws, as (global index, dataset) per position.

    Args:
        seed: the run's seed.
        epoch: the epoch number.
        lengths: the datasets' sizes (each >= 1).
        weights: their sampling weights (>= 0, normalised here).
        size: draws in the epoch.

    Returns:
        ``(indices, sources)``, int64 ``[size]`` each: ``sources[p]`` is the dataset drawn at position
        ``p`` and ``indices[p]`` the sample's index in the concatenation of the datasets.
    """
    lengths = [int(n) for n in lengths]
    if any(n < 1 for n in lengths):
        raise ValueError(f"mixture: every dataset needs at least one sample, got sizes {lengths}")
    p = _check_weights(weights, len(lengths))
    rng = np.random.default_rng([int(seed), int(epoch), _MIX_STREAM])
    sources = rng.choice(len(lengths), size=int(size), p=p).astype(np.int64)
    indices = np.empty(int(size), dtype=np.int64)
    offset = 0
    for k, n in enumerate(lengths):
        where = np.flatnonzero(sources == k)
        if where.size:
            stream_rng = np.random.default_rng([int(seed), int(epoch), _MIX_STREAM, k + 1])
            cycles = -(-where.size // n)
            stream = np.concatenate([stream_rng.permutation(n) for _ in range(cycles)])
            indices[where] = offset + stream[:where.size]
        offset += n
    return indices, sources


class WeightedMixture:
    """Several datasets of sample dicts behind one index space, with a sampling weight each.

    ``torch.utils.data.Dataset``-compatible: index ``i`` is sample ``i - offset[k]`` of dataset ``k``,
    in the order given. Draw from it with :meth:`epoch_order` (or :func:`mixture_order`): a plain
    shuffle would weigh the datasets by their sizes, not by ``weights``.

    Args:
        datasets: the datasets (each non-empty).
        weights: one sampling weight per dataset (>= 0, any scale: they are normalised).
        names: labels for the log (default ``dataset0``, ``dataset1``, ...); repeated names get ``#2``,
            ``#3``, ... appended.
        epoch_size: draws per epoch (default: the datasets' total size).
    """

    def __init__(self, datasets: Sequence, weights: Sequence[float], names: Sequence[str] | None = None,
                 epoch_size: int | None = None) -> None:
        self.datasets = list(datasets)
        if not self.datasets:
            raise ValueError("mixture: no datasets")
        self.weights = _check_weights(weights, len(self.datasets))
        self.lengths = [len(d) for d in self.datasets]
        for i, n in enumerate(self.lengths):
            if n < 1:
                raise ValueError(f"mixture: dataset {i} ({names[i] if names else i}) is empty")
        raw = list(names) if names is not None else [f"dataset{i}" for i in range(len(self.datasets))]
        if len(raw) != len(self.datasets):
            raise ValueError(f"mixture: {len(self.datasets)} datasets but {len(raw)} names")
        seen: dict[str, int] = {}
        self.names = []
        for name in raw:
            seen[name] = seen.get(name, 0) + 1
            self.names.append(name if seen[name] == 1 else f"{name}#{seen[name]}")
        self.offsets = np.cumsum([0, *self.lengths])[:-1].tolist()
        self.epoch_size = sum(self.lengths) if epoch_size is None else int(epoch_size)
        if self.epoch_size < 1:
            raise ValueError(f"mixture: epoch_size must be >= 1, got {epoch_size}")
        self._epoch_counts: dict[tuple[int, int, int], np.ndarray] = {}  # per-epoch draws, for the log

    def __len__(self) -> int:
        return sum(self.lengths)

    def locate(self, index: int) -> tuple[int, int]:
        """``(dataset, index within it)`` of global ``index``."""
        if not 0 <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} samples")
        k = bisect.bisect_right(self.offsets, index) - 1
        return k, index - self.offsets[k]

    def __getitem__(self, index: int) -> dict:
        k, local = self.locate(int(index))
        return self.datasets[k][local]

    def describe(self) -> str:
        """One line: each dataset's name, size and share of the draws."""
        return ", ".join(f"{n} ({size} samples, {100 * w:.1f} % of draws)"
                         for n, size, w in zip(self.names, self.lengths, self.weights))

    def epoch_order(self, seed: int, epoch: int, size: int) -> np.ndarray:
        """The global indices drawn for the first ``size`` positions of ``epoch`` (see :func:`mixture_order`)."""
        return mixture_order(seed, epoch, self.lengths, self.weights, size)[0]

    def source_counts(self, seed: int, steps: int, batches_per_epoch: int, global_batch: int) -> dict[str, int]:
        """Samples drawn from each dataset by the first ``steps`` global batches of a run (all ranks together).

        Args:
            seed: the run's seed.
            steps: global batches taken so far.
            batches_per_epoch: the sampler's whole global batches per epoch.
            global_batch: samples per global batch (batch size x world size).
        """
        k = len(self.lengths)
        size = int(batches_per_epoch) * int(global_batch)
        full, rest = divmod(int(steps), int(batches_per_epoch))
        cache = self._epoch_counts
        total = np.zeros(k, dtype=np.int64)
        for epoch in range(full):
            key = (int(seed), epoch, size)
            if key not in cache:
                cache[key] = np.bincount(mixture_order(seed, epoch, self.lengths, self.weights, size)[1], minlength=k)
            total += cache[key]
        if rest:
            sources = mixture_order(seed, full, self.lengths, self.weights, size)[1][:rest * int(global_batch)]
            total += np.bincount(sources, minlength=k)
        return {name: int(n) for name, n in zip(self.names, total)}
