#!/usr/bin/env python
"""Write one draw of the synthetic scenes as a folder of pairs (``lightstereo.data.StereoFolder``'s tree).

A stand-in for a camera's recordings whose ground truth is known: ``OUT/left/NAME.png``,
``OUT/right/NAME.png`` and ``OUT/disp/NAME.pfm`` (``inf`` where the scene has no ground truth), with
``NAME`` the sample's index (``000000`` ...). ``lightstereo adapt OUT/left OUT/right`` then adapts to
it (the disparity files are never read there), and ``lightstereo eval --dataset folder --root OUT``
scores against the truth. Every ``--option`` is a :class:`lightstereo.data.SyntheticStereo` keyword::

    python research/scripts/synthetic_folder.py data/rooms_a --count 120 --height 240 --width 320 \\
        --option seed=6300001 --option layout=room --option sensor_noise=2 --option max_disp=64
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def write_folder(out: Path, count: int, height: int, width: int, options: dict) -> int:
    """Render ``count`` pairs into ``out``; returns how many were written."""
    from lightstereo.data.io import write_image, write_pfm
    from lightstereo.data.synthetic import SyntheticStereo

    data = SyntheticStereo(count, height, width, **options)
    for i in range(count):
        sample = data[i]
        name = f"{i:06d}"
        write_image(out / "left" / f"{name}.png", sample["left"])
        write_image(out / "right" / f"{name}.png", sample["right"])
        disp = np.where(sample["valid"], sample["disp"], np.inf).astype(np.float32)
        write_pfm(out / "disp" / f"{name}.pfm", disp)
    return count


def _option(text: str) -> tuple[str, object]:
    import yaml

    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return key, yaml.safe_load(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="folder to write (left/, right/, disp/)")
    parser.add_argument("--count", type=int, required=True, help="pairs to render")
    parser.add_argument("--height", type=int, required=True)
    parser.add_argument("--width", type=int, required=True)
    parser.add_argument("--option", type=_option, action="append", default=[], metavar="KEY=VALUE",
                        help="a SyntheticStereo keyword, e.g. seed=6300001, layout=room, sensor_noise=2")
    args = parser.parse_args(argv)
    if (args.out / "left").exists():
        print(f"error: {args.out / 'left'} exists; choose another folder", file=sys.stderr)
        return 2
    try:
        n = write_folder(args.out, args.count, args.height, args.width, dict(args.option))
    except (TypeError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{n} pairs of {args.width}x{args.height} written to {args.out}/left, right, disp")
    return 0


if __name__ == "__main__":
    sys.exit(main())
