"""Stereo data: file formats, benchmark datasets, the synthetic dataset, and transforms.

Every dataset returns the same sample dict: ``left``, ``right`` (H x W x 3 uint8), ``disp`` (float32,
left view, pixels), ``valid`` (bool), ``name`` (str), plus optional extra keys.
"""
from __future__ import annotations

import importlib

_LAZY = {
    # io
    "read_pfm": "io", "write_pfm": "io", "read_kitti_disparity": "io", "write_kitti_disparity": "io",
    "read_image": "io", "read_middlebury_calib": "io", "read_kitti_calib": "io", "Calibration": "io",
    "read_disparity_map": "io", "read_depth_map": "io", "disparity_from_depth": "io",
    # datasets
    "SceneFlow": "datasets", "KITTI2012": "datasets", "KITTI2015": "datasets", "Middlebury2014": "datasets",
    "ETH3D": "datasets", "StereoDataset": "datasets", "build_dataset": "datasets", "DATASET_NAMES": "datasets",
    "stereo_collate": "datasets", "StereoFolder": "datasets", "DrivingStereo": "datasets",
    # mixing
    "WeightedMixture": "mixing", "mixture_order": "mixing",
    # synthetic
    "SyntheticStereo": "synthetic",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = sorted(_LAZY)
