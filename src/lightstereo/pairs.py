"""Rectified pairs on disk: LEFT and RIGHT (files, folders or globs) matched by name, and checked.

``lightstereo predict``, ``rectify``, ``calibrate`` and the image sequences of ``video`` pair their
files here, one way.
"""
from __future__ import annotations

import glob
import os
import re
from dataclasses import dataclass
from pathlib import Path

__all__ = ["IMAGE_SUFFIXES", "Pair", "expand_images", "match_pairs", "image_size", "validate_pairs"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".pnm", ".bmp", ".tif", ".tiff", ".webp")

# Side markers a left/right file or folder name may carry; the first matching pair of each kind is
# neutralised to find partners (``im0.png``/``im1.png``, ``a_left.png``/``a_right.png``, ``left/``/``right/``).
_SIDE_PATTERNS = (
    (re.compile(r"im0"), re.compile(r"im1")),
    (re.compile(r"left", re.IGNORECASE), re.compile(r"right", re.IGNORECASE)),
    (re.compile(r"image_2"), re.compile(r"image_3")),  # KITTI's colour cameras
)


@dataclass(frozen=True)
class Pair:
    left: Path
    right: Path
    stem: str


def _is_image(p: Path) -> bool:
    return p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES


def expand_images(spec: str, role: str) -> tuple[Path, list[Path]]:
    """A file, folder or glob -> (root used for relative names, sorted image files)."""
    path = Path(spec)
    if glob.has_magic(spec):
        files = sorted(Path(f) for f in glob.glob(spec, recursive=True) if _is_image(Path(f)))
        if not files:
            raise FileNotFoundError(f"{role} glob {spec!r} matches no image file")
        prefix = []
        for part in Path(spec).parts:
            if glob.has_magic(part):
                break
            prefix.append(part)
        return (Path(*prefix) if prefix else Path(".")), files
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if _is_image(p))
        if not files:
            raise FileNotFoundError(f"{role} folder {path} holds no image file ({', '.join(IMAGE_SUFFIXES)})")
        return path, files
    if not path.exists():
        raise FileNotFoundError(f"{role} image not found: {path}")
    return path.parent, [path]


def _neutral(rel: str, side: int) -> list[str]:
    """``rel`` with one kind of side marker replaced by a placeholder, for each kind present."""
    keys = []
    for patterns in _SIDE_PATTERNS:
        if patterns[side].search(rel):
            # Only the last occurrence: "left/left_001.png" must not lose the folder's marker too.
            matches = list(patterns[side].finditer(rel))
            m = matches[-1]
            keys.append(rel[:m.start()] + "\0" + rel[m.end():])
            if len(matches) > 1:
                keys.append(patterns[side].sub("\0", rel))
    return keys


def match_pairs(left_spec: str, right_spec: str) -> list[Pair]:
    """Pair LEFT and RIGHT (files, folders or globs) by name.

    A left file pairs with the right file of the same relative name, or failing that, of the same name
    once the side markers ``im0``/``im1``, ``left``/``right`` (any case) or KITTI's
    ``image_2``/``image_3`` are set aside. Every left file must find exactly one partner.

    Raises:
        FileNotFoundError: nothing matches LEFT or RIGHT, or a left image has no partner.
        ValueError: a left image would pair with several right ones, or with itself.
    """
    left_root, lefts = expand_images(left_spec, "left")
    right_root, rights = expand_images(right_spec, "right")
    if len(lefts) == 1 and len(rights) == 1 and not Path(left_spec).is_dir():
        return _distinct([Pair(lefts[0], rights[0], lefts[0].stem)])
    same_folder = left_root.resolve() == right_root.resolve() and Path(left_spec).is_dir()
    right_rel = {p.relative_to(right_root).as_posix(): p for p in rights}
    right_keys: dict[str, list[Path]] = {}
    for rel, p in right_rel.items():
        for key in _neutral(rel, 1):
            right_keys.setdefault(key, []).append(p)
    pairs, missing = [], []
    for p in lefts:
        rel = p.relative_to(left_root).as_posix()
        keys = _neutral(rel, 0)
        if same_folder and not keys:
            continue  # one folder holding both views: only names with a left marker are left images
        partner = right_rel.get(rel) if not same_folder else None
        if partner is None:
            candidates = {c for k in keys for c in right_keys.get(k, [])}
            if len(candidates) > 1:
                raise ValueError(f"left image {p} matches several right images: "
                                 f"{', '.join(sorted(str(c) for c in candidates)[:3])}")
            partner = next(iter(candidates), None)
        if partner is None:
            missing.append(p)
            continue
        pairs.append((p, partner, rel))
    if missing:
        raise FileNotFoundError(f"no right image for {len(missing)} left image(s), e.g. {missing[0]} "
                                f"(pairs are matched by name: same name, im0/im1, left/right)")
    if not pairs:
        raise FileNotFoundError(f"no left/right pairs found in {left_spec!r} and {right_spec!r}")
    stems = [p.stem for p, _, _ in pairs]
    unique = len(set(stems)) == len(stems)
    out = []
    for p, q, rel in pairs:
        stem = p.stem if unique else str(Path(rel).with_suffix("")).replace(os.sep, "_").replace("/", "_")
        out.append(Pair(p, q, stem))
    return _distinct(out)


def _distinct(pairs: list[Pair]) -> list[Pair]:
    """``pairs``, refused if a left image would pair with the very same file (a left file and the folder
    that holds it, or one file given twice): its disparity would read 0 everywhere."""
    for pair in pairs:
        if pair.left.resolve() == pair.right.resolve():
            raise ValueError(f"left image {pair.left} would pair with itself: give the right view's file or folder")
    return pairs


def image_size(path: Path) -> tuple[int, int]:
    """(height, width) of an image file, reading only its header when Pillow knows the format.

    Raises:
        FileNotFoundError, IsADirectoryError, PermissionError: the file cannot be opened.
        ValueError: the file is not an image.
    """
    if not path.exists():
        raise FileNotFoundError(f"image not found: {path}")
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder, not an image")
    with open(path, "rb"):
        pass  # PermissionError here, as itself, rather than as a decoding failure below
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:  # pragma: no cover - Pillow comes with scikit-image
        Image = None
    if Image is not None:
        try:
            with Image.open(path) as im:
                w, h = im.size
            return int(h), int(w)
        except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
            pass  # let OpenCV have a go: it decodes a few formats Pillow does not
    from .data.io import read_image

    img = read_image(path)
    return int(img.shape[0]), int(img.shape[1])


def validate_pairs(pairs: list[Pair]) -> list[tuple[int, int]]:
    """Sizes of every pair, checking that each file is an image and both views match."""
    from .pipeline.scale import MIN_SIDE

    sizes = []
    for pair in pairs:
        hl, wl = image_size(pair.left)
        hr, wr = image_size(pair.right)
        if (hl, wl) != (hr, wr):
            raise ValueError(f"left and right images differ in size: {pair.left.name} is {wl}x{hl}, "
                             f"{pair.right.name} is {wr}x{hr} (width x height)")
        if min(hl, wl) < MIN_SIDE:
            raise ValueError(f"image too small: {pair.left} is {wl}x{hl} (width x height), each side must be "
                             f"at least {MIN_SIDE} px")
        sizes.append((hl, wl))
    return sizes
