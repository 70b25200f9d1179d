"""The benchmarks' shared base: :class:`StereoDataset`, the :class:`PairFiles` of a sample, the image and
ground-truth readers, and the folder helpers the benchmarks scan with."""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import io

PathLike = str | os.PathLike
Transform = Callable[[dict], dict]

_IMAGE_SUFFIXES = (".png", ".webp", ".jpg", ".jpeg", ".ppm", ".tif", ".tiff", ".bmp")


@dataclass(frozen=True)
class PairFiles:
    """The files of one sample. ``None`` means the benchmark has no such file for this pair."""

    name: str
    left: Path
    right: Path
    disp: Path | None = None
    disp_right: Path | None = None
    disp_noc: Path | None = None  # KITTI's non-occluded disparity map
    mask: Path | None = None  # occlusion mask, 255 = visible in both views
    calib: Path | None = None


# ----------------------------------------------------------------------------------------- helpers


def _to_rgb8(img: np.ndarray, path: Path) -> np.ndarray:
    if img.dtype == np.uint16:
        img = np.round(img.astype(np.float32) / 257.0).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise ValueError(f"{path}: unsupported pixel type {img.dtype} (expected 8- or 16-bit)")
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    elif img.shape[2] == 4:
        img = img[:, :, :3]
    elif img.shape[2] != 3:
        raise ValueError(f"{path}: unsupported channel count {img.shape[2]}")
    return np.ascontiguousarray(img)


def load_rgb(path: PathLike) -> np.ndarray:
    """Read an image as uint8 ``[H, W, 3]`` RGB (grey expanded, alpha dropped, 16 bits scaled to 8)."""
    path = Path(path)
    return _to_rgb8(io.read_image(path), path)


def load_disparity(path: PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a ground-truth disparity file (``.pfm`` or KITTI 16-bit ``.png``).

    Returns:
        ``(disp, valid)``: float32 ``[H, W]`` pixels with 0 wherever ``valid`` is False, and bool
        ``[H, W]`` = finite and > 0 in the file.
    """
    path = Path(path)
    if path.suffix.lower() == ".pfm":
        disp = io.read_pfm(path)
        if disp.ndim == 3:  # a colour PFM holding disparity in its first channel
            disp = np.ascontiguousarray(disp[:, :, 0])
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(disp) & (disp > 0)
        disp = np.where(valid, disp, np.float32(0)).astype(np.float32)
        return disp, valid
    if path.suffix.lower() == ".png":
        return io.read_kitti_disparity(path)
    raise ValueError(f"{path}: unknown disparity format {path.suffix!r} (expected .pfm or KITTI .png)")


def _find_dir(parent: Path, name: str) -> Path:
    """``parent/name``, matching the name case-insensitively (``flyingthings3d`` vs ``FlyingThings3D``)."""
    exact = parent / name
    if exact.is_dir() or not parent.is_dir():
        return exact
    for child in parent.iterdir():
        if child.is_dir() and child.name.lower() == name.lower():
            return child
    return exact


def _require_dir(path: Path, what: str) -> Path:
    if not path.is_dir():
        raise FileNotFoundError(f"{what}: expected folder not found: {path}")
    return path


def _images(folder: Path, pattern: str = "*") -> list[Path]:
    return sorted(p for p in folder.glob(pattern) if p.suffix.lower() in _IMAGE_SUFFIXES and p.is_file())


# -------------------------------------------------------------------------------------------- base


class StereoDataset:
    """Base class of the benchmark datasets: a list of :class:`PairFiles` and the code that loads them.

    ``torch.utils.data.Dataset``-compatible (``__len__`` and ``__getitem__``); samples are numpy arrays,
    see :mod:`lightstereo.data.datasets` for their keys. Subclasses fill ``self.pairs`` in ``_scan`` (or from a file
    list) and may override ``_derive`` to find a pair's optional files.

    Args:
        root: the benchmark's root folder.
        transform: optional ``transform(sample) -> sample`` applied by ``__getitem__``.
        strict: when True (the default), the first problem found while scanning (a missing file, a left
            image without a right one) raises; when False, broken pairs are skipped and the problems are kept
            in ``self.problems`` (``lightstereo check-data`` uses this to list them all).
    """

    label = "stereo"
    pairs: list[PairFiles]

    def __init__(self, root: PathLike, *, transform: Transform | None = None, strict: bool = True) -> None:
        self.root = Path(root)
        self.transform = transform
        self.strict = strict
        self.nonocc = getattr(self, "nonocc", False)
        self.problems: list[Exception] = []
        self.pairs = []

    # -- construction -------------------------------------------------------------------------------

    def _build(self, file_list: PathLike | None) -> None:
        if not self.root.is_dir():
            raise FileNotFoundError(f"{self.label} root not found: {self.root}")
        candidates = self._from_file_list(Path(file_list)) if file_list is not None else self._scan()
        self.pairs = self._check(candidates)
        if self.strict and self.problems:
            first = self.problems[0]
            more = len(self.problems) - 1
            if more:
                first = type(first)(f"{first} (and {more} more problem{'s' * (more > 1)}; "
                                    f"`lightstereo check-data` lists them)")
            raise first
        if not self.pairs and not self.problems:
            raise FileNotFoundError(f"{self.label}: no stereo pairs found under {self.root}")

    def _scan(self) -> list[PairFiles]:
        raise NotImplementedError

    def _derive(self, left: Path, right: Path, disp: Path | None) -> PairFiles:
        """The pair's files from its three main paths: name and optional files by the benchmark's conventions."""
        return PairFiles(name=left.with_suffix("").relative_to(self.root).as_posix()
                         if left.is_relative_to(self.root) else left.stem, left=left, right=right, disp=disp)

    def _from_file_list(self, file_list: Path) -> list[PairFiles]:
        """Read ``left right [disp]`` lines, paths relative to the root (blank lines and ``#`` comments skipped)."""
        if not file_list.is_file():
            raise FileNotFoundError(f"{self.label}: file list not found: {file_list}")
        pairs = []
        for lineno, line in enumerate(file_list.read_text().splitlines(), 1):
            fields = line.split("#", 1)[0].split()
            if not fields:
                continue
            if len(fields) < 2:
                raise ValueError(f"{file_list}: line {lineno} needs 'left right [disp]' paths, got {line.strip()!r}")
            left, right = self.root / fields[0], self.root / fields[1]
            disp = self.root / fields[2] if len(fields) > 2 else None
            pairs.append(self._derive(left, right, disp))
        if not pairs:
            raise ValueError(f"{file_list}: the file list has no entries")
        return pairs

    def _required(self, pair: PairFiles) -> dict[str, Path | None]:
        """Roles that must exist for ``pair`` to load; every other path is optional."""
        return {"left image": pair.left, "right image": pair.right, "disparity": pair.disp}

    def _check(self, candidates: Iterable[PairFiles]) -> list[PairFiles]:
        """Keep the pairs whose required files exist; record the rest as problems; drop absent optional files."""
        kept = []
        for pair in candidates:
            required = self._required(pair)
            missing = [(role, p) for role, p in required.items() if p is not None and not p.is_file()]
            if missing:
                for role, p in missing:
                    self.problems.append(FileNotFoundError(f"{self.label} {pair.name}: missing {role} file {p}"))
                continue
            optional = {}
            for field in ("disp_right", "disp_noc", "mask", "calib"):
                p = getattr(pair, field)
                if p is not None and p not in required.values() and not p.is_file():
                    optional[field] = None
            kept.append(dataclasses.replace(pair, **optional) if optional else pair)
        return kept

    def _match_views(self, lefts: dict[str, Path], rights: dict[str, Path], left_where: Path,
                     right_where: Path) -> list[tuple[str, Path, Path]]:
        """Pair left and right images by key; a count mismatch becomes a problem that says which side and where."""
        if len(lefts) != len(rights) or lefts.keys() != rights.keys():
            only_left = sorted(lefts.keys() - rights.keys())
            only_right = sorted(rights.keys() - lefts.keys())
            detail = []
            if only_left:
                detail.append(f"{len(only_left)} left without a right image (first: {lefts[only_left[0]]})")
            if only_right:
                detail.append(f"{len(only_right)} right without a left image (first: {rights[only_right[0]]})")
            self.problems.append(ValueError(
                f"{self.label}: {len(lefts)} left images in {left_where} but {len(rights)} right images in "
                f"{right_where}: " + "; ".join(detail)))
        return [(k, lefts[k], rights[k]) for k in sorted(lefts.keys() & rights.keys())]

    # -- loading ------------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.pairs)

    def __getitem__(self, index: int) -> dict:
        sample = self.load(index)
        return self.transform(sample) if self.transform is not None else sample

    def files(self, index: int) -> PairFiles:
        """The files behind sample ``index``."""
        return self.pairs[index]

    def _load_views(self, index: int):
        """The files, both views, and a check that a ground-truth array has the views' size."""
        if not -len(self) <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} samples")
        f = self.pairs[index]
        left, right = load_rgb(f.left), load_rgb(f.right)
        shape = left.shape[:2]
        if right.shape[:2] != shape:
            raise ValueError(f"{self.label} {f.name}: left image is {_hw(left)} but right image is {_hw(right)} "
                             f"({f.left}, {f.right})")

        def checked(arr: np.ndarray, path: Path) -> np.ndarray:
            if arr.shape[:2] != shape:
                raise ValueError(f"{self.label} {f.name}: {path.name} is {_hw(arr)} but the images are "
                                 f"{shape[0]}x{shape[1]} ({path})")
            return arr

        return f, left, right, checked

    def load(self, index: int) -> dict:
        """Read sample ``index`` from disk, without the transform."""
        f, left, right, checked = self._load_views(index)
        shape = left.shape[:2]
        sample: dict = {"left": left, "right": right, "name": f.name}
        nonocc = None
        if f.disp is None:
            disp, valid = np.zeros(shape, np.float32), np.zeros(shape, bool)
        elif f.disp_noc is not None and self.nonocc:
            # KITTI with use_noc: the non-occluded map is the ground truth itself.
            disp, valid = load_disparity(f.disp_noc)
            checked(disp, f.disp_noc)
            nonocc = valid.copy()
        else:
            disp, valid = load_disparity(f.disp)
            checked(disp, f.disp)
            if f.disp_noc is not None:
                nonocc = checked(load_disparity(f.disp_noc)[1], f.disp_noc)
            elif f.mask is not None:
                mask = io.read_image(f.mask)
                nonocc = checked(mask[:, :, 0] if mask.ndim == 3 else mask, f.mask) == 255
            if nonocc is not None and self.nonocc:
                valid = valid & nonocc
        sample["has_gt"] = f.disp is not None
        if nonocc is not None:
            sample["nonocc"] = nonocc
        sample["disp"], sample["valid"] = disp, valid
        if f.disp_right is not None:
            sample["disp_right"] = checked(load_disparity(f.disp_right)[0], f.disp_right)
        if f.calib is not None and getattr(self, "with_calib", False):
            sample["calib"] = io.read_calib(f.calib)
        return sample

    def __repr__(self) -> str:
        split = getattr(self, "split", None)
        split_text = f", split={split!r}" if split is not None else ""
        return f"{type(self).__name__}(root={str(self.root)!r}{split_text}, {len(self)} pairs)"


def _hw(arr: np.ndarray) -> str:
    return f"{arr.shape[0]}x{arr.shape[1]}"


def _normalise_split(split: str, label: str) -> str:
    aliases = {"train": "train", "training": "train", "test": "test", "testing": "test"}
    if split not in aliases:
        raise ValueError(f"{label}: unknown split {split!r} (expected 'train' or 'test')")
    return aliases[split]
