"""StereoFolder: your own rectified stereo pairs, with disparity or depth ground truth (or none)."""
from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .. import io
from .base import _IMAGE_SUFFIXES, PairFiles, PathLike, StereoDataset, Transform, _require_dir

_GT_SUFFIXES = (".pfm", ".npy", ".png")
FOLDER_SPLITS = ("all", "train", "val")


def _by_key(folder: Path, suffixes: tuple[str, ...], label: str, problems: list[Exception]) -> dict[str, Path]:
    """Files under ``folder`` (recursively) keyed by their path relative to it without suffix."""
    found: dict[str, Path] = {}
    for p in sorted(folder.rglob("*")):
        if not p.is_file() or p.suffix.lower() not in suffixes or p.name.startswith("."):
            continue
        key = p.relative_to(folder).with_suffix("").as_posix()
        if key in found:
            problems.append(ValueError(f"{label}: two files share the stem {key!r}: {found[key]} and {p}"))
            continue
        found[key] = p
    return found


def _probe_hw(path: Path) -> tuple[int, int]:
    """Height and width of an image or ground-truth file from its header, without decoding the raster."""
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            shape = np.load(path, mmap_mode="r", allow_pickle=False).shape
        except (ValueError, OSError, EOFError) as exc:
            raise ValueError(f"{path}: not a readable .npy array ({exc})") from None
        if len(shape) < 2:
            raise ValueError(f"{path}: a .npy map must be 2-D, got shape {shape}")
        return int(shape[0]), int(shape[1])
    if suffix == ".pfm":
        with open(path, "rb") as fh:
            head = fh.read(256)
        _magic, tokens, _offset = io._pfm_header(head, path)
        try:
            return int(tokens[1]), int(tokens[0])
        except ValueError:
            raise ValueError(f"{path}: malformed PFM header") from None
    try:
        from PIL import Image
    except ImportError:  # Pillow comes with scikit-image; without it, decode the whole file
        img = io.read_image(path)
        return img.shape[0], img.shape[1]
    try:
        with Image.open(path) as im:
            w, h = im.size
    except Exception:  # Pillow raises many types for a file it cannot parse; OpenCV may still decode it
        img = io.read_image(path)
        return img.shape[0], img.shape[1]
    return int(h), int(w)


def _folder_calibration(root: Path, focal: float | None, baseline: float | None) -> tuple[float, float, float]:
    """(focal px, baseline m, doffs px) from the options, or from ``root/calib.txt`` (Middlebury or KITTI)."""
    if focal is not None or baseline is not None:
        if focal is None or baseline is None:
            raise ValueError("StereoFolder: give both focal (pixels) and baseline (metres) for depth ground truth")
        if not (float(focal) > 0 and float(baseline) > 0):
            raise ValueError(f"StereoFolder: focal ({focal} px) and baseline ({baseline} m) must be > 0")
        return float(focal), float(baseline), 0.0
    calib_path = root / "calib.txt"
    if not calib_path.is_file():
        raise FileNotFoundError(f"StereoFolder: depth ground truth in {root / 'depth'} needs focal and baseline "
                                f"options, or a Middlebury/KITTI calibration file {calib_path}")
    calib = io.read_calib(calib_path)
    # read_calib keeps each format's unit: Middlebury and ETH3D state the baseline in millimetres, KITTI in metres.
    middlebury = "cam0" in calib_path.read_text(encoding="utf-8", errors="replace")
    baseline_m = calib.baseline / 1000.0 if middlebury else calib.baseline
    if not baseline_m > 0:
        raise ValueError(f"{calib_path}: baseline {calib.baseline} must be > 0")
    return calib.focal_px, baseline_m, calib.doffs


class StereoFolder(StereoDataset):
    """Your own rectified stereo pairs, with disparity or depth ground truth (or none).

    Expected tree under ``root`` (files matched by their path under each folder, without the suffix, so
    ``left/seq1/0001.jpg`` pairs with ``right/seq1/0001.jpg`` and ``disp/seq1/0001.png``)::

        left/0001.png        left views, any image format OpenCV reads (.png .jpg .bmp .tif .ppm .webp)
        right/0001.png       right views, same stems, same sizes
        disp/0001.pfm        optional: left-view disparity in pixels, .pfm or .npy, or a 16-bit .png
                             holding disparity x disp_scale (256 by default, as KITTI); 0, inf, NaN = unknown
        depth/0001.npy       optional, instead of disp/: depth in metres (.npy or .pfm), or a 16-bit .png
                             in 1 / depth_scale metres (millimetres by default); 0, inf, NaN = unknown
        mask/0001.png        optional: non-zero = pixel scored (e.g. to drop the car bonnet or the sky)
        calib.txt            optional: Middlebury (cam0=, baseline= in mm) or KITTI (P2:/P3: or
                             P_rect_02:/P_rect_03:) calibration, for depth ground truth

    Depth becomes disparity as ``focal * baseline / depth - doffs`` with ``focal`` (pixels) and
    ``baseline`` (metres) from the options, or else from ``calib.txt`` (``doffs`` from the file; 0 with
    the options). ``file_list`` replaces the scan: lines ``left right [disp]`` relative to ``root``
    (``ground_truth="depth"`` reads the third column as depth); masks are then looked up as
    ``mask/<left stem>.png``. Names are the left file's path under ``left/`` without suffix (with a file
    list, its path under ``root``).

    Splits: ``"all"`` (every pair), ``"train"`` and ``"val"``. With ``val_fraction > 0``, ``val`` holds
    ``round(val_fraction x N)`` pairs (at least 1) evenly spaced through the pairs sorted by name, and
    ``train`` the rest: a pure function of the file names, so every run and every process agrees.
    Consecutive video frames are nearly the same picture: hold out whole sequences with two file lists
    when that matters. With ``val_fraction = 0``, ``train`` is every pair and ``val`` is an error.

    Args:
        root: the folder described above.
        split: ``"all"``, ``"train"`` or ``"val"``.
        file_list: optional ``left right [disp]`` list relative to ``root``; replaces the scan.
        disp_scale: PNG code values per pixel of disparity.
        depth_scale: PNG code values per metre of depth.
        focal: focal length in pixels, for depth ground truth (with ``baseline``).
        baseline: camera distance in metres, for depth ground truth (with ``focal``).
        ground_truth: ``"auto"`` (``disp/`` if present, else ``depth/``, else none), ``"disp"``,
            ``"depth"`` or ``"none"``.
        val_fraction: share of the pairs held out as the ``val`` split, in [0, 1).
        check_sizes: read every file's header while scanning, so that a size mismatch is found before
            any training or evaluation starts (one header read per file).
        transform, strict: see :class:`StereoDataset`.

    Raises:
        FileNotFoundError: ``root``, ``left/`` or ``right/`` missing, or a pair's file missing
            (``strict``).
        ValueError: stems that do not match across the folders, sizes that differ, unreadable files
            (``strict``; the message names the file), or bad options.
    """

    label = "StereoFolder"

    def __init__(self, root: PathLike, split: str = "all", *, file_list: PathLike | None = None,
                 disp_scale: float = io.KITTI_DISP_SCALE, depth_scale: float = io.DEPTH_PNG_SCALE,
                 focal: float | None = None, baseline: float | None = None, ground_truth: str = "auto",
                 val_fraction: float = 0.0, check_sizes: bool = True, transform: Transform | None = None,
                 strict: bool = True) -> None:
        super().__init__(root, transform=transform, strict=strict)
        if split not in FOLDER_SPLITS:
            raise ValueError(f"StereoFolder: unknown split {split!r} (expected {', '.join(FOLDER_SPLITS)})")
        if ground_truth not in ("auto", "disp", "depth", "none"):
            raise ValueError(f"StereoFolder: ground_truth must be auto, disp, depth or none, got {ground_truth!r}")
        if not 0.0 <= float(val_fraction) < 1.0:
            raise ValueError(f"StereoFolder: val_fraction must be in [0, 1), got {val_fraction}")
        if split == "val" and float(val_fraction) == 0.0:
            raise ValueError("StereoFolder: split 'val' needs val_fraction > 0 (e.g. val_fraction=0.1)")
        for key, value in (("disp_scale", disp_scale), ("depth_scale", depth_scale)):
            if not float(value) > 0:
                raise ValueError(f"StereoFolder: {key} must be > 0, got {value}")
        self.split = split
        self.disp_scale, self.depth_scale = float(disp_scale), float(depth_scale)
        self.val_fraction = float(val_fraction)
        self.check_sizes = check_sizes
        self._focal, self._baseline = focal, baseline
        self.ground_truth = ground_truth
        self.depth_calibration: tuple[float, float, float] | None = None
        self._build(file_list)

    # -- scanning ----------------------------------------------------------------------------------

    def _gt_kind(self, from_list: bool) -> str:
        if self.ground_truth != "auto":
            return self.ground_truth
        if from_list or (self.root / "disp").is_dir():
            return "disp"
        return "depth" if (self.root / "depth").is_dir() else "none"

    def _prepare_gt(self, kind: str) -> None:
        self.gt_kind = kind
        if kind == "depth":
            self.depth_calibration = _folder_calibration(self.root, self._focal, self._baseline)
        elif self._focal is not None or self._baseline is not None:
            raise ValueError(f"StereoFolder: focal/baseline apply to depth ground truth, but {self.root} "
                             f"has {'a disp/ folder' if kind == 'disp' else 'no depth/ folder'}")

    def _scan(self) -> list[PairFiles]:
        self._prepare_gt(self._gt_kind(from_list=False))
        left_dir = _require_dir(self.root / "left", self.label)
        right_dir = _require_dir(self.root / "right", self.label)
        lefts = _by_key(left_dir, _IMAGE_SUFFIXES, self.label, self.problems)
        rights = _by_key(right_dir, _IMAGE_SUFFIXES, self.label, self.problems)
        if not lefts and not rights:
            raise FileNotFoundError(f"StereoFolder: no images in {left_dir} and {right_dir}")
        matched = self._match_views(lefts, rights, left_dir, right_dir)
        gt: dict[str, Path] = {}
        gt_dir = self.root / self.gt_kind
        if self.gt_kind != "none":
            gt_dir = _require_dir(gt_dir, self.label)
            gt = _by_key(gt_dir, _GT_SUFFIXES, self.label, self.problems)
            extra = sorted(gt.keys() - lefts.keys())
            if extra:
                self.problems.append(ValueError(
                    f"StereoFolder: {len(extra)} {self.gt_kind} file(s) without a left image (first: {gt[extra[0]]})"))
        masks = _by_key(self.root / "mask", _IMAGE_SUFFIXES, self.label, self.problems) \
            if (self.root / "mask").is_dir() else {}
        pairs = []
        for key, left, right in matched:
            target = gt.get(key, gt_dir / f"{key}{'.pfm' if self.gt_kind == 'disp' else '.npy'}") \
                if self.gt_kind != "none" else None
            pairs.append(PairFiles(name=key, left=left, right=right, disp=target, mask=masks.get(key)))
        return self._select_split(pairs)

    def _from_file_list(self, file_list: Path) -> list[PairFiles]:
        self._prepare_gt(self._gt_kind(from_list=True))
        pairs = super()._from_file_list(file_list)
        if self.gt_kind == "none":
            pairs = [dataclasses.replace(p, disp=None) for p in pairs]
        mask_dir = self.root / "mask"
        if mask_dir.is_dir():
            pairs = [dataclasses.replace(p, mask=mask_dir / f"{p.left.stem}.png") for p in pairs]
        return self._select_split(pairs)

    def _select_split(self, pairs: list[PairFiles]) -> list[PairFiles]:
        pairs = sorted(pairs, key=lambda p: p.name)
        n = len(pairs)
        if self.split == "all" or self.val_fraction == 0.0 or n == 0:
            return pairs
        if n < 2:
            raise ValueError(f"StereoFolder: {n} pair in {self.root} cannot be split into train and val")
        n_val = min(max(int(round(self.val_fraction * n)), 1), n - 1)
        held = {int((k + 0.5) * n / n_val) for k in range(n_val)}
        return [p for i, p in enumerate(pairs) if (i in held) == (self.split == "val")]

    def _check(self, candidates: Iterable[PairFiles]) -> list[PairFiles]:
        kept = super()._check(candidates)
        if not self.check_sizes:
            return kept
        sound = []
        for pair in kept:
            try:
                sizes = {p: _probe_hw(p) for p in (pair.left, pair.right, pair.disp, pair.mask) if p is not None}
            except (ValueError, OSError) as exc:
                self.problems.append(ValueError(f"{self.label} {pair.name}: {exc}"))
                continue
            expected = sizes[pair.left]
            wrong = [(p, hw) for p, hw in sizes.items() if hw != expected]
            if wrong:
                p, hw = wrong[0]
                self.problems.append(ValueError(
                    f"{self.label} {pair.name}: {p} is {hw[0]}x{hw[1]} but the left image {pair.left.name} is "
                    f"{expected[0]}x{expected[1]}"))
                continue
            sound.append(pair)
        return sound

    def _required(self, pair: PairFiles) -> dict[str, Path | None]:
        required = super()._required(pair)
        if self.gt_kind == "depth":
            required["depth"] = required.pop("disparity")
        required["mask"] = pair.mask
        return required

    # -- loading -----------------------------------------------------------------------------------

    def load(self, index: int) -> dict:
        """Read sample ``index`` from disk, without the transform (see :mod:`lightstereo.data.datasets` for the keys)."""
        f, left, right, checked = self._load_views(index)
        shape = left.shape[:2]
        if f.disp is None:
            disp, valid = np.zeros(shape, np.float32), np.zeros(shape, bool)
        elif self.gt_kind == "depth":
            depth, known = io.read_depth_map(f.disp, self.depth_scale)
            checked(depth, f.disp)
            focal, baseline, doffs = self.depth_calibration
            disp, valid = io.disparity_from_depth(depth, known, focal, baseline, doffs)
        else:
            disp, valid = io.read_disparity_map(f.disp, self.disp_scale)
            checked(disp, f.disp)
        if f.mask is not None:
            mask = checked(io.read_image(f.mask), f.mask)
            scored = (mask != 0).any(axis=2) if mask.ndim == 3 else mask != 0
            valid = valid & scored
            disp = np.where(valid, disp, np.float32(0)).astype(np.float32)
        return {"left": left, "right": right, "name": f.name, "has_gt": f.disp is not None,
                "disp": disp, "valid": valid}
