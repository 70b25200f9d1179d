"""KITTI stereo 2012 and 2015: sparse LiDAR ground truth of driving scenes."""
from __future__ import annotations

from pathlib import Path

from .base import PairFiles, PathLike, StereoDataset, Transform, _images, _normalise_split, _require_dir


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
