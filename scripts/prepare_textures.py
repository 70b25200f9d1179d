#!/usr/bin/env python
"""Turn a tree of photographic textures into a folder that ``SyntheticStereo(photo_dir=...)`` reads.

The synthetic scenes paint their surfaces with crops of photographs; by default only the 17 that
scikit-image ships. ``photo_dir`` adds a folder of your own. This script fills one from any tree of
images (PNG, JPEG, TGA, BMP, TIFF, WebP, SGI, and DDS game textures through Pillow): it drops the
files that are not colour photographs of a surface (normal, specular, ambient-occlusion and mask maps,
by name, with ``--exclude``), the nearly uniform ones and exact repeats, and writes the rest as JPEG with the longest
side at most ``--max-side`` pixels, named by a hash of their path below the source folder given, so
that a re-run, from wherever the set was unpacked, gives the same names (and so the same order, in
which the generator indexes them).

The textures of stage 32 (see the model card) were made from 0 A.D.'s terrain and building textures
(Debian package ``0ad-data``, CC-BY-SA 3.0, by Wildfire Games), without installing the game::

    apt-get download 0ad-data && dpkg-deb -x 0ad-data_*.deb /tmp/0ad
    unzip -q /tmp/0ad/usr/share/games/0ad/mods/public/public.zip \
        'art/textures/terrain/types/*' 'art/textures/skins/structural/*' -d /tmp/0ad/public
    python scripts/prepare_textures.py /tmp/0ad/public data/textures_0ad

Never put stereo pairs (or any view of an evaluation scene) into the folder.
"""
from __future__ import annotations

import argparse
import hashlib
import re
import sys
from pathlib import Path

import cv2
import numpy as np

SUFFIXES = {".png", ".jpg", ".jpeg", ".tga", ".bmp", ".tif", ".tiff", ".webp", ".dds", ".rgb", ".sgi"}
# Maps that are not a surface's colour, as game and PBR texture sets name them.
EXCLUDE = r"(norm|spec|gloss|rough|metal|height|bump|disp|emis|mask|alpha|decal|player|icon|cursor|" \
          r"(^|[/_])ao([/_.]|$)|_[nsea]\.[a-z]+$)"
MIN_STD = 4.0       # grey-level standard deviation below this: a flat colour, which the generator has already
MIN_SIDE = 64       # smaller images are icons or tiles of a sprite sheet


def read_rgb(path: Path) -> np.ndarray | None:
    """uint8 RGB, or None when the file cannot be read as an image."""
    try:
        from PIL import Image

        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except Exception:  # noqa: BLE001 - any unreadable file is skipped, and counted
        return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sources", nargs="+", type=Path, help="folders searched recursively, or image files")
    ap.add_argument("out", type=Path, help="output folder (created; existing files of the same name are replaced)")
    ap.add_argument("--max-side", type=int, default=512)
    ap.add_argument("--exclude", default=EXCLUDE, help="regular expression on the lower-case path below the source "
                                                       "(default: maps that are not colour)")
    ap.add_argument("--quality", type=int, default=92, help="JPEG quality")
    ap.add_argument("--keep-duplicates", action="store_true",
                    help="also write images whose pixels equal an earlier one's (game trees repeat a texture "
                         "under several names; by default only the first, in path order, is kept)")
    args = ap.parse_args(argv)
    files = []  # (path, its name below the source given)
    for src in args.sources:
        if not src.exists():
            print(f"error: {src} does not exist", file=sys.stderr)
            return 2
        found = [src] if src.is_file() else sorted(p for p in src.rglob("*") if p.suffix.lower() in SUFFIXES)
        files += [(p, p.name if p == src else p.relative_to(src).as_posix()) for p in found]
    exclude = re.compile(args.exclude)
    args.out.mkdir(parents=True, exist_ok=True)
    counts = {"written": 0, "excluded by name": 0, "unreadable": 0, "too small": 0, "nearly uniform": 0,
              "duplicate": 0}
    seen = set()  # digests of the pixels written
    for path, rel in files:
        if exclude.search(rel.lower()):
            counts["excluded by name"] += 1
            continue
        rgb = read_rgb(path)
        if rgb is None:
            counts["unreadable"] += 1
            continue
        if min(rgb.shape[:2]) < MIN_SIDE:
            counts["too small"] += 1
            continue
        if float(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).std()) < MIN_STD:
            counts["nearly uniform"] += 1
            continue
        digest = hashlib.sha1(np.ascontiguousarray(rgb).tobytes() + str(rgb.shape).encode()).digest()
        if digest in seen and not args.keep_duplicates:
            counts["duplicate"] += 1
            continue
        seen.add(digest)
        scale = args.max_side / max(rgb.shape[:2])
        if scale < 1:
            rgb = cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        name = hashlib.sha1(rel.encode()).hexdigest()[:16] + ".jpg"
        tmp = args.out / (name + ".part")
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, args.quality])
        if not ok:
            counts["unreadable"] += 1
            continue
        tmp.write_bytes(buf.tobytes())
        tmp.replace(args.out / name)
        counts["written"] += 1
    print(f"{len(files)} images: " + ", ".join(f"{v} {k}" for k, v in counts.items()) + f"; in {args.out}")
    return 0 if counts["written"] else 1


if __name__ == "__main__":
    sys.exit(main())
