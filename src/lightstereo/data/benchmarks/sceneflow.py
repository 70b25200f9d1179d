"""SceneFlow (FlyingThings3D, Driving, Monkaa), Freiburg's synthetic training set."""
from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from pathlib import Path

from .base import (PairFiles, PathLike, StereoDataset, Transform, _find_dir, _images, _normalise_split,
                   _require_dir)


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
