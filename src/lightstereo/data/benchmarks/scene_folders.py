"""Middlebury 2014 (and the 2021 scenes) and ETH3D: benchmarks with one folder per scene."""
from __future__ import annotations

from pathlib import Path

from .base import PairFiles, PathLike, StereoDataset, Transform, _normalise_split, _require_dir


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
