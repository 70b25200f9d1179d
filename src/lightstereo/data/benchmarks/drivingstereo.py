"""DrivingStereo: driving scenes with LiDAR-derived disparity, by sequence and weather."""
from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from .base import _IMAGE_SUFFIXES, PairFiles, PathLike, StereoDataset, Transform, _require_dir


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
