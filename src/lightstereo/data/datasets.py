"""The stereo benchmarks, one class per benchmark, all returning the same sample dict.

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

import dataclasses
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import io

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
    see the module docstring for their keys. Subclasses fill ``self.pairs`` in ``_scan`` (or from a file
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


# --------------------------------------------------------------------------------------- SceneFlow


class SceneFlow(StereoDataset):
    """SceneFlow (FlyingThings3D, Driving, Monkaa), Freiburg's synthetic training set.

    Expected tree under ``root`` (folder names matched case-insensitively; ``cleanpass`` likewise)::

        FlyingThings3D/
          frames_finalpass/TRAIN/A/0000/left/0006.png     right/0006.png   (TRAIN/{A,B,C}, TEST/{A,B,C})
          disparity/TRAIN/A/0000/left/0006.pfm            right/0006.pfm
        Driving/
          frames_finalpass/35mm_focallength/scene_backwards/fast/left/0001.png
          disparity/35mm_focallength/scene_backwards/fast/left/0001.pfm
        Monkaa/
          frames_finalpass/a_rain_of_stones_x2/left/0000.png
          disparity/a_rain_of_stones_x2/left/0000.pfm

    ``split="train"`` takes FlyingThings3D TRAIN plus all of Driving and Monkaa (as chosen by ``subsets``);
    ``split="test"`` is FlyingThings3D TEST (4,370 pairs in the full download). Samples carry ``disp_right``
    when the right-view disparity file exists. Names are the left image's path under ``root``, without suffix.

    Args:
        root: folder holding the subset folders.
        split: ``"train"`` or ``"test"``.
        subsets: any of ``"flyingthings3d"``, ``"driving"``, ``"monkaa"`` (train split only).
        pass_name: ``"finalpass"`` (motion blur, lighting) or ``"cleanpass"``.
        file_list: optional text file of ``left right disp`` paths relative to ``root``; replaces the scan.
        transform: optional ``transform(sample) -> sample``.
        strict: see :class:`StereoDataset`.
    """

    label = "SceneFlow"
    SUBSET_DIRS = {"flyingthings3d": "FlyingThings3D", "driving": "Driving", "monkaa": "Monkaa"}

    def __init__(self, root: PathLike, split: str = "train",
                 subsets: Iterable[str] = ("flyingthings3d", "driving", "monkaa"), pass_name: str = "finalpass",
                 *, file_list: PathLike | None = None, transform: Transform | None = None, strict: bool = True) -> None:
        super().__init__(root, transform=transform, strict=strict)
        self.split = _normalise_split(split, self.label)
        if isinstance(subsets, str):
            subsets = (subsets,)
        self.subsets = tuple(s.lower() for s in subsets)
        unknown = [s for s in self.subsets if s not in self.SUBSET_DIRS]
        if unknown or not self.subsets:
            raise ValueError(f"SceneFlow: unknown subsets {unknown or list(subsets)} "
                             f"(choose from {', '.join(self.SUBSET_DIRS)})")
        if pass_name not in ("finalpass", "cleanpass"):
            raise ValueError(f"SceneFlow: pass_name must be 'finalpass' or 'cleanpass', got {pass_name!r}")
        self.pass_name = pass_name
        self._build(file_list)

    def _frame_roots(self) -> list[tuple[Path, Path]]:
        """(frames folder, disparity folder) pairs to scan, mirrored below each."""
        wanted = ("flyingthings3d",) if self.split == "test" else self.subsets
        roots = []
        for subset in wanted:
            base = _require_dir(_find_dir(self.root, self.SUBSET_DIRS[subset]),
                                f"SceneFlow {subset} (pass subsets=... to use fewer)")
            frames = _require_dir(_find_dir(base, f"frames_{self.pass_name}"), f"SceneFlow {subset}")
            disparity = _find_dir(base, "disparity")
            if subset == "flyingthings3d":
                part = "TEST" if self.split == "test" else "TRAIN"
                frames = _require_dir(_find_dir(frames, part), "SceneFlow flyingthings3d")
                disparity = _find_dir(disparity, part)
            roots.append((frames, disparity))
        return roots

    def _scan(self) -> list[PairFiles]:
        pairs = []
        for frames, disparity in self._frame_roots():
            lefts, rights = {}, {}
            for view, found in (("left", lefts), ("right", rights)):
                for p in _images(frames, f"**/{view}/*"):
                    rel = p.relative_to(frames)
                    found[(rel.parent.parent / rel.stem).as_posix()] = p
            for key, left, right in self._match_views(lefts, rights, frames, frames):
                rel = left.relative_to(frames)
                pairs.append(self._derive(left, right, disparity / rel.with_suffix(".pfm")))
        return pairs

    def _derive(self, left: Path, right: Path, disp: Path | None) -> PairFiles:
        pair = super()._derive(left, right, disp)
        disp_right = None
        if disp is not None and disp.parent.name == "left":
            disp_right = disp.parent.parent / "right" / disp.name
        return dataclasses.replace(pair, disp_right=disp_right)


# ------------------------------------------------------------------------------------------- KITTI


class _KITTI(StereoDataset):
    left_dir = right_dir = occ_dir = noc_dir = calib_dir = ""
    zip_dirs: tuple[str, ...] = ()

    def __init__(self, root: PathLike, split: str = "train", *, use_noc: bool = False, nonocc: bool = False,
                 with_calib: bool = False, file_list: PathLike | None = None, transform: Transform | None = None,
                 strict: bool = True) -> None:
        self.nonocc = bool(use_noc or nonocc)
        super().__init__(root, transform=transform, strict=strict)
        self.split = _normalise_split(split, self.label)
        self.with_calib = with_calib
        self._build(file_list)

    def _split_dir(self) -> Path:
        name = "training" if self.split == "train" else "testing"
        # Also accept the root one level above, as the official zips unpack it.
        for base in (self.root, *(self.root / z for z in self.zip_dirs)):
            if (base / name).is_dir():
                return base / name
        raise FileNotFoundError(f"{self.label}: expected folder not found: {self.root / name}")

    def _scan(self) -> list[PairFiles]:
        base = self._split_dir()
        left_dir = _require_dir(base / self.left_dir, self.label)
        right_dir = _require_dir(base / self.right_dir, self.label)
        # Only frame 10 of each sequence has ground truth; frame 11 is the next time step.
        lefts = {p.name: p for p in _images(left_dir, "*_10.png")}
        rights = {p.name: p for p in _images(right_dir, "*_10.png")}
        disp_dir = base / self.occ_dir if self.split == "train" else None
        return [self._derive(left, right, disp_dir / name if disp_dir is not None else None)
                for name, left, right in self._match_views(lefts, rights, left_dir, right_dir)]

    def _derive(self, left: Path, right: Path, disp: Path | None) -> PairFiles:
        noc = None
        if disp is not None:
            noc = disp.parent.parent / self.noc_dir / disp.name if disp.parent.name == self.occ_dir else None
            if self.nonocc and noc is None:
                raise ValueError(f"{self.label}: cannot find the non-occluded map for {disp} "
                                 f"(expected it in a {self.occ_dir}/ folder)")
        calib = left.parent.parent / self.calib_dir / f"{left.stem.split('_')[0]}.txt"
        return PairFiles(name=left.stem, left=left, right=right, disp=disp, disp_noc=noc, calib=calib)

    def _required(self, pair: PairFiles) -> dict[str, Path | None]:
        required = super()._required(pair)
        if self.nonocc:
            required["non-occluded disparity"] = pair.disp_noc
        return required


class KITTI2012(_KITTI):
    """KITTI stereo 2012: 194 training pairs with sparse LiDAR ground truth, 195 test pairs.

    Expected tree under ``root`` (or under ``root/data_stereo_flow``)::

        training/colored_0/000000_10.png      left view (000000_11.png, the next frame, is ignored)
        training/colored_1/000000_10.png      right view
        training/disp_occ/000000_10.png       uint16 PNG, disparity * 256, 0 = no ground truth
        training/disp_noc/000000_10.png       the same, non-occluded pixels only
        training/calib/000000.txt             P0..P3 (optional; read when with_calib=True)
        testing/colored_0, testing/colored_1  no ground truth

    ``use_noc=True`` (or ``nonocc=True``) reads ``disp_noc``; otherwise ``disp_occ`` is the ground truth and
    ``nonocc`` holds ``disp_noc``'s valid pixels. Names are the file stems (``000000_10``).
    """

    label = "KITTI2012"
    left_dir, right_dir, occ_dir, noc_dir, calib_dir = "colored_0", "colored_1", "disp_occ", "disp_noc", "calib"
    zip_dirs = ("data_stereo_flow",)


class KITTI2015(_KITTI):
    """KITTI stereo 2015: 200 training pairs (cars with fitted CAD models), 200 test pairs.

    Expected tree under ``root`` (or under ``root/data_scene_flow``)::

        training/image_2/000000_10.png        left view (000000_11.png, the next frame, is ignored)
        training/image_3/000000_10.png        right view
        training/disp_occ_0/000000_10.png     uint16 PNG, disparity * 256, 0 = no ground truth
        training/disp_noc_0/000000_10.png     the same, non-occluded pixels only
        training/calib_cam_to_cam/000000.txt  P_rect_02/P_rect_03 (optional; read when with_calib=True)
        testing/image_2, testing/image_3      no ground truth

    ``use_noc=True`` (or ``nonocc=True``) reads ``disp_noc_0``; otherwise ``disp_occ_0`` is the ground truth
    and ``nonocc`` holds ``disp_noc_0``'s valid pixels. Names are the file stems (``000000_10``).
    """

    label = "KITTI2015"
    left_dir, right_dir, occ_dir, noc_dir = "image_2", "image_3", "disp_occ_0", "disp_noc_0"
    calib_dir = "calib_cam_to_cam"
    zip_dirs = ("data_scene_flow",)


# ------------------------------------------------------------------------------ Middlebury, ETH3D


class _SceneFolders(StereoDataset):
    """Benchmarks with one folder per scene holding ``im0.png``, ``im1.png`` and ``calib.txt``."""

    def __init__(self, root: PathLike, split: str = "train", *, nonocc: bool = False, with_calib: bool = True,
                 file_list: PathLike | None = None, transform: Transform | None = None, strict: bool = True) -> None:
        self.nonocc = nonocc
        super().__init__(root, transform=transform, strict=strict)
        self.split = _normalise_split(split, self.label)
        self.with_calib = with_calib

    def _scene_pairs(self, scenes_dir: Path, gt_dir: Path | None, disp_name: str) -> list[PairFiles]:
        pairs = []
        for scene in sorted(p for p in scenes_dir.iterdir() if p.is_dir()):
            disp = (gt_dir / scene.name / disp_name) if gt_dir is not None else None
            pairs.append(self._derive(scene / "im0.png", scene / "im1.png", disp))
        if not pairs:
            raise FileNotFoundError(f"{self.label}: no scene folders in {scenes_dir}")
        return pairs

    def _derive(self, left: Path, right: Path, disp: Path | None) -> PairFiles:
        mask = disp.parent / "mask0nocc.png" if disp is not None else None
        disp_right = disp.parent / "disp1.pfm" if disp is not None and disp.name == "disp0.pfm" else None
        return PairFiles(name=left.parent.name, left=left, right=right, disp=disp, disp_right=disp_right,
                         mask=mask, calib=left.parent / "calib.txt")

    def _required(self, pair: PairFiles) -> dict[str, Path | None]:
        required = super()._required(pair)
        if self.nonocc and pair.disp is not None:
            required["occlusion mask"] = pair.mask
        return required


class Middlebury2014(_SceneFolders):
    """Middlebury 2014, either as the MiddEval3 benchmark or as the full 2014 scenes download.

    MiddEval3 tree (under ``root`` or ``root/MiddEval3``), ``Q|H|F`` = quarter, half, full resolution::

        trainingQ/Adirondack/im0.png          left view
        trainingQ/Adirondack/im1.png          right view
        trainingQ/Adirondack/disp0GT.pfm      left disparity, inf = unknown
        trainingQ/Adirondack/mask0nocc.png    255 = visible in both views, 128 = occluded, 0 = unknown
        trainingQ/Adirondack/calib.txt        cam0, cam1, doffs, baseline (mm), width, height, ndisp
        testQ/Australia/im0.png, im1.png, calib.txt        no ground truth

    Full 2014 scenes tree, or the 2021 scenes (``data/`` of the 2021 download), training split only::

        Adirondack-perfect/im0.png, im1.png, disp0.pfm, disp1.pfm, calib.txt      (2014)
        artroom1/im0.png, im1.png, disp0.pfm, disp1.pfm, calib.txt                (2021)

    The layout is detected; the full 2014 layout takes the ``-perfect`` scenes (rectified exactly), the
    2021 layout every folder with ``im0.png`` and ``disp0.pfm``; both give ``disp_right`` from
    ``disp1.pfm``. Names are the scene folder names.

    Args:
        root: the folder described above.
        split: ``"train"`` or ``"test"``.
        resolution: ``"Q"``, ``"H"`` or ``"F"`` (MiddEval3 only).
        nonocc: also mark occluded pixels invalid (needs ``mask0nocc.png``).
        with_calib: put the parsed ``calib.txt`` in ``sample["calib"]``.
        file_list: optional ``left right [disp]`` list relative to ``root``; replaces the scan.
        transform, strict: see :class:`StereoDataset`.
    """

    label = "Middlebury2014"

    def __init__(self, root: PathLike, split: str = "train", resolution: str = "Q", *, nonocc: bool = False,
                 with_calib: bool = True, file_list: PathLike | None = None, transform: Transform | None = None,
                 strict: bool = True) -> None:
        if resolution not in ("Q", "H", "F"):
            raise ValueError(f"Middlebury2014: resolution must be 'Q', 'H' or 'F', got {resolution!r}")
        self.resolution = resolution
        super().__init__(root, split, nonocc=nonocc, with_calib=with_calib, file_list=file_list,
                         transform=transform, strict=strict)
        self._build(file_list)

    def _scan(self) -> list[PairFiles]:
        folder = f"{'training' if self.split == 'train' else 'test'}{self.resolution}"
        for base in (self.root, self.root / "MiddEval3"):
            if (base / folder).is_dir():
                gt = base / folder if self.split == "train" else None
                return self._scene_pairs(base / folder, gt, "disp0GT.pfm")
        perfect = sorted(p for p in self.root.glob("*-perfect") if p.is_dir())
        # The 2021 scenes share the full 2014 layout, without the -perfect suffix (one rectification each).
        scenes_2021 = sorted(p for p in self.root.iterdir() if p.is_dir() and (p / "disp0.pfm").is_file()
                             and (p / "im0.png").is_file() and not p.name.endswith("-imperfect"))
        scenes = perfect or scenes_2021
        if scenes:
            if self.split != "train":
                raise ValueError(f"Middlebury2014: the full scenes layout in {self.root} has no test split")
            return [self._derive(s / "im0.png", s / "im1.png", s / "disp0.pfm") for s in scenes]
        raise FileNotFoundError(f"Middlebury2014: neither {self.root / folder} (MiddEval3) nor scene folders "
                                f"with im0.png and disp0.pfm (<scene>-perfect of 2014, or the 2021 scenes) "
                                f"found in {self.root}")


class ETH3D(_SceneFolders):
    """ETH3D low-resolution two-view stereo: 27 training scenes, 20 test scenes, grey images.

    Expected tree under ``root``::

        two_view_training/delivery_area_1l/im0.png      left view
        two_view_training/delivery_area_1l/im1.png      right view
        two_view_training/delivery_area_1l/calib.txt    Middlebury-style calib (optional)
        two_view_training_gt/delivery_area_1l/disp0GT.pfm     left disparity, inf = unknown
        two_view_training_gt/delivery_area_1l/mask0nocc.png   255 = visible in both views
        two_view_test/lakeside_1l/im0.png, im1.png, calib.txt  no ground truth

    Names are the scene folder names.

    Args:
        root: the folder described above.
        split: ``"train"`` or ``"test"``.
        nonocc: also mark occluded pixels invalid (needs ``mask0nocc.png``).
        with_calib: put the parsed ``calib.txt`` in ``sample["calib"]``.
        file_list: optional ``left right [disp]`` list relative to ``root``; replaces the scan.
        transform, strict: see :class:`StereoDataset`.
    """

    label = "ETH3D"

    def __init__(self, root: PathLike, split: str = "train", *, nonocc: bool = False, with_calib: bool = True,
                 file_list: PathLike | None = None, transform: Transform | None = None, strict: bool = True) -> None:
        super().__init__(root, split, nonocc=nonocc, with_calib=with_calib, file_list=file_list,
                         transform=transform, strict=strict)
        self._build(file_list)

    def _scan(self) -> list[PairFiles]:
        if self.split == "train":
            scenes = _require_dir(self.root / "two_view_training", self.label)
            gt = _require_dir(self.root / "two_view_training_gt", self.label)
            return self._scene_pairs(scenes, gt, "disp0GT.pfm")
        return self._scene_pairs(_require_dir(self.root / "two_view_test", self.label), None, "disp0GT.pfm")


# ---------------------------------------------------------------------------- the user's own folder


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
        """Read sample ``index`` from disk, without the transform (see the module docstring for the keys)."""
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


# ---------------------------------------------------------------------------------- DrivingStereo


class DrivingStereo(StereoDataset):
    """DrivingStereo (Yang et al., CVPR 2019): 174k training pairs of driving scenes, LiDAR-derived disparity.

    Expected tree under ``root``, as the release's per-sequence zips unpack (images are the released
    half-size ones, about 881 x 400; stems are ``<sequence>_<timestamp>``, unique over the dataset)::

        train-left-image/2018-07-09-16-11-56/2018-07-09-16-11-56_2018-07-09-16-11-56-502.jpg
        train-right-image/2018-07-09-16-11-56/2018-07-09-16-11-56_2018-07-09-16-11-56-502.jpg
        train-disparity-map/2018-07-09-16-11-56/2018-07-09-16-11-56_2018-07-09-16-11-56-502.png
                                              uint16 PNG, disparity * 256, 0 = no ground truth
        train-depth-map/...                   uint16 PNG, depth * 256 in metres (not read)
        test-left-image/, test-right-image/, test-disparity-map/      the same layout (test sequences)
        sunny/left-image-half-size/<stem>.jpg, right-image-half-size/, disparity-map-half-size/
                                              the weather subsets (also cloudy/, foggy/, rainy/)

    Views are matched by file stem anywhere below each folder, so an extra level such as
    ``test-left-image/left-image-half-size/<sequence>/`` is found too. The full-size maps of the test and
    weather downloads are not read (their encoding differs from the half-size maps').

    Args:
        root: the folder described above.
        split: ``"train"``, ``"test"``, or a weather subset: ``"sunny"``, ``"cloudy"``, ``"foggy"``,
            ``"rainy"``.
        sequences: optional sequence names (``"2018-07-09-16-11-56"``) to keep; the rest are skipped.
        file_list: optional ``left right [disp]`` list relative to ``root``; replaces the scan.
        transform, strict: see :class:`StereoDataset`.
    """

    label = "DrivingStereo"
    SPLITS = ("train", "test", "sunny", "cloudy", "foggy", "rainy")

    def __init__(self, root: PathLike, split: str = "train", *, sequences: Iterable[str] | None = None,
                 file_list: PathLike | None = None, transform: Transform | None = None,
                 strict: bool = True) -> None:
        super().__init__(root, transform=transform, strict=strict)
        split = {"training": "train", "testing": "test"}.get(split, split)
        if split not in self.SPLITS:
            raise ValueError(f"DrivingStereo: unknown split {split!r} (expected {', '.join(self.SPLITS)})")
        self.split = split
        self.sequences = None if sequences is None else {str(s) for s in ([sequences] if isinstance(
            sequences, str) else sequences)}
        self._build(file_list)

    def _folders(self) -> tuple[Path, Path, Path]:
        if self.split in ("train", "test"):
            names = [f"{self.split}-left-image", f"{self.split}-right-image", f"{self.split}-disparity-map"]
            base = self.root
        else:
            base = _require_dir(self.root / self.split, self.label)
            names = ["left-image-half-size", "right-image-half-size", "disparity-map-half-size"]
        return tuple(_require_dir(base / n, self.label) for n in names)  # type: ignore[return-value]

    def _scan(self) -> list[PairFiles]:
        left_dir, right_dir, disp_dir = self._folders()

        def by_stem(folder: Path, suffixes: tuple[str, ...]) -> dict[str, Path]:
            found = {}
            for p in sorted(folder.rglob("*")):
                if p.is_file() and p.suffix.lower() in suffixes:
                    if self.sequences is not None and p.stem.split("_", 1)[0] not in self.sequences:
                        continue
                    found[p.stem] = p
            return found

        lefts, rights = by_stem(left_dir, _IMAGE_SUFFIXES), by_stem(right_dir, _IMAGE_SUFFIXES)
        disps = by_stem(disp_dir, (".png",))
        pairs = []
        for key, left, right in self._match_views(lefts, rights, left_dir, right_dir):
            disp = disps.get(key, disp_dir / left.relative_to(left_dir).with_suffix(".png"))
            pairs.append(PairFiles(name=key, left=left, right=right, disp=disp))
        return pairs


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
