#!/usr/bin/env python
"""Write the Middlebury 2014 "Motorcycle" pair that scikit-image ships as a Middlebury scene folder.

scikit-image (a dependency of lightstereo) bundles one real stereo pair with ground truth:
Motorcycle from the Middlebury 2014 scenes, default exposure, downscaled 4x (741 x 500, disparities
7-60 px). This script writes it in the MiddEval3 layout, so the usual commands read it::

    python scripts/motorcycle_pair.py data/motorcycle
    lightstereo eval --dataset middlebury2014 --root data/motorcycle --data-option resolution=Q
    lightstereo eval --dataset middlebury2014 --root data/motorcycle --data-option resolution=Q \
        --method sgbm --max-disp 64

Files written under ``OUT/trainingQ/Motorcycle/``: ``im0.png``, ``im1.png``, ``disp0GT.pfm`` (``inf``
where unknown, 7.3 % of the pixels) and ``calib.txt`` (the calibration of the downscaled images, from
scikit-image's documentation). There is no ``mask0nocc.png``: the source has no occlusion mask, so
only the all-pixels figures exist for this pair.

It is a second real pair that training never sees, used to choose checkpoints (see the model card),
so that the built-in Cones pair stays an untouched test. Never train on it.

Source: N. Nesic, P. Westling, X. Wang, Y. Kitajima, G. Krathwohl and D. Scharstein, Middlebury 2014;
D. Scharstein et al., "High-resolution stereo datasets with subpixel-accurate ground truth", GCPR 2014.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from lightstereo.data.io import write_image, write_pfm
from lightstereo.utils import atomic_path

SCENE = "Motorcycle"
# Calibration of scikit-image's 4x-downscaled copy (skimage.data.stereo_motorcycle's docstring).
FOCAL, CX, CY, DOFFS, BASELINE_MM, NDISP = 994.978, 311.193, 254.877, 31.086, 193.001, 70


def calib_text(width: int, height: int) -> str:
    cam = "cam{i}=[{f} 0 {cx:.3f}; 0 {f} {cy}; 0 0 1]"
    return "\n".join([
        cam.format(i=0, f=FOCAL, cx=CX, cy=CY),
        cam.format(i=1, f=FOCAL, cx=CX + DOFFS, cy=CY),
        f"doffs={DOFFS}", f"baseline={BASELINE_MM}", f"width={width}", f"height={height}", f"ndisp={NDISP}",
    ]) + "\n"


def write_scene(out: Path) -> Path:
    """Write the pair under ``out/trainingQ/Motorcycle`` and return that folder."""
    try:
        import skimage.data
    except ImportError as exc:  # a dependency of lightstereo, so only a broken install lands here
        raise RuntimeError(f"scikit-image is needed for the Motorcycle pair: {exc}") from exc
    left, right, disp = skimage.data.stereo_motorcycle()
    disp = np.asarray(disp, dtype=np.float32)
    disp[~np.isfinite(disp)] = np.inf  # Middlebury's "unknown"
    scene = out / "trainingQ" / SCENE
    scene.mkdir(parents=True, exist_ok=True)
    # each writer is atomic: an interrupted run leaves no half-written file
    write_image(scene / "im0.png", left)
    write_image(scene / "im1.png", right)
    write_pfm(scene / "disp0GT.pfm", disp)
    with atomic_path(scene / "calib.txt") as tmp:
        tmp.write_text(calib_text(disp.shape[1], disp.shape[0]))
    return scene


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="dataset root to write (the scene goes in OUT/trainingQ/Motorcycle)")
    args = parser.parse_args(argv)
    try:
        scene = write_scene(args.out)
    except (OSError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {scene}: im0.png, im1.png, disp0GT.pfm, calib.txt")
    return 0


if __name__ == "__main__":
    sys.exit(main())
