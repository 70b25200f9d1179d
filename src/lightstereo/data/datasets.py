"""The stereo benchmarks, one class per benchmark, all returning the same sample dict.

The classes live in :mod:`lightstereo.data.benchmarks` (a module per benchmark or family of them); this
module re-exports them and holds the factory, :func:`build_dataset`, and :func:`stereo_collate`.

Each class scans its benchmark's folder tree itself (the tree is drawn in its docstring) or reads a file
list of ``left right [disp]`` paths relative to the root (the format of the authors' ``*.txt`` lists).
A sample is a dict:

- ``left``, ``right``: uint8 ``[H, W, 3]`` RGB (grey images are expanded to three channels, alpha is dropped,
  16-bit images are scaled to 8 bits);
- ``disp``: float32 ``[H, W]``, left-view disparity in pixels, 0 where the file has no ground truth
  (``inf``, ``nan``, KITTI's 0); ``nonocc=True`` changes ``valid`` only, except that KITTI then reads
  its non-occluded map, which holds 0 at occluded pixels;
- ``valid``: bool ``[H, W]``: finite and > 0 in the file, and non-occluded when the dataset was built with
  ``nonocc=True``;
- ``name``: str, unique within the dataset; ``has_gt``: bool (False on test splits, where ``disp`` is all 0
  and ``valid`` all False);
- optionally ``nonocc`` (bool ``[H, W]``, True where visible in both views, when the benchmark ships that
  information), ``disp_right`` (float32 ``[H, W]``, right-view disparity) and ``calib``
  (:class:`lightstereo.data.io.Calibration`).

``calib`` is a dataclass, which ``torch.utils.data.default_collate`` cannot batch: pass
``collate_fn=lightstereo.data.stereo_collate`` (it keeps such values as a list) or build the dataset with
``with_calib=False``.
"""
from __future__ import annotations

import numpy as np

from .benchmarks.base import (PairFiles, PathLike, StereoDataset, Transform,  # noqa: F401 (re-exported)
                              load_disparity, load_rgb)
from .benchmarks.drivingstereo import DrivingStereo
from .benchmarks.kitti import KITTI2012, KITTI2015
from .benchmarks.scene_folders import ETH3D, Middlebury2014
from .benchmarks.sceneflow import SceneFlow
from .benchmarks.stereo_folder import FOLDER_SPLITS, StereoFolder  # noqa: F401 (re-exported)

__all__ = [
    "DATASET_NAMES",
    "DrivingStereo",
    "ETH3D",
    "KITTI2012",
    "KITTI2015",
    "Middlebury2014",
    "PairFiles",
    "SceneFlow",
    "StereoDataset",
    "StereoFolder",
    "build_dataset",
    "load_disparity",
    "load_rgb",
]

DATASET_NAMES = ("sceneflow", "kitti2012", "kitti2015", "middlebury2014", "eth3d", "drivingstereo", "folder",
                 "synthetic")

# ------------------------------------------------------------------------------------------ factory

_CLASSES = {"sceneflow": SceneFlow, "kitti2012": KITTI2012, "kitti2015": KITTI2015,
            "middlebury2014": Middlebury2014, "eth3d": ETH3D, "drivingstereo": DrivingStereo,
            "folder": StereoFolder}


def stereo_collate(samples: list[dict]) -> dict:
    """A ``collate_fn`` for stereo samples: arrays and numbers are batched as ``default_collate`` does,
    and anything it cannot stack (``calib``, names, arrays of different sizes) is kept as a list.

    Example::

        loader = DataLoader(Middlebury2014(root), batch_size=2, collate_fn=stereo_collate)
    """
    from torch.utils.data import default_collate

    if not samples:
        raise ValueError("stereo_collate: empty batch")
    keys = samples[0].keys()
    if any(s.keys() != keys for s in samples):
        raise ValueError("stereo_collate: samples have different keys")
    batch = {}
    for key in keys:
        values = [s[key] for s in samples]
        stackable = all(isinstance(v, (np.ndarray, np.generic, int, float, bool)) for v in values) or all(
            hasattr(v, "shape") and hasattr(v, "dtype") for v in values)
        if stackable and len({getattr(v, "shape", ()) for v in values}) == 1:
            batch[key] = default_collate(values)
        else:
            batch[key] = values
    return batch


def build_dataset(name: str, root: PathLike | None = None, split: str = "train", **kwargs):
    """Build a dataset by its command-line name.

    Args:
        name: one of :data:`DATASET_NAMES` (case-insensitive).
        root: the benchmark's root folder (ignored for ``"synthetic"``).
        split: ``"train"`` or ``"test"``. For ``"synthetic"`` it picks the default seed (0 for train, 1 for
            any other split) so that a held-out synthetic split differs from the training one.
        **kwargs: the class's keyword arguments (``transform``, ``nonocc``, ``file_list``, ``subsets``, ...;
            for ``"synthetic"``: ``num_samples``, ``height``, ``width``, ``max_disp``, ``seed``, ...).

    Raises:
        ValueError: unknown name, or no root for a benchmark.
    """
    key = name.lower()
    if key == "synthetic":
        from .synthetic import SyntheticStereo

        kwargs.setdefault("seed", 0 if split in ("train", "training") else 1)
        return SyntheticStereo(**kwargs)
    if key not in _CLASSES:
        raise ValueError(f"unknown dataset {name!r} (choose from {', '.join(DATASET_NAMES)})")
    if root is None:
        raise ValueError(f"dataset {name!r} needs a root folder")
    return _CLASSES[key](root, split, **kwargs)
