#!/usr/bin/env python
"""Write the noisy-room picture (docs/img/refine_room.jpg, the README's until issue 62) and print each panel's bad-2.

The first pair of an exploration seed (3900001, no validation set's): a 640x480 room with 2 grey
levels of sensor noise, run with the shipped weights at ``auto`` (torch): the left view, the truth,
the network's answer (``--refine off --denoise off --fuse off``), refined (``--refine on --denoise off
--fuse off``), denoised and refined as ``lightstereo predict`` does by default but not fused (``--fuse
off``), and as ``predict`` runs it by default (``CLI_REFINE``, ``CLI_DENOISE``, ``CLI_FUSE``)::

    python research/scripts/readme_room_picture.py docs/img/refine_room.jpg
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import cv2
import numpy as np

SEED = 3900001
PANEL_HEIGHT = 240


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="the picture to write (.jpg)")
    args = ap.parse_args(argv)
    if not Path(args.out).resolve().parent.is_dir():
        print(f"error: could not write {args.out}: its folder does not exist", file=sys.stderr)
        return 1

    from lightstereo.commands.predict import CLI_DENOISE, CLI_FUSE, CLI_REFINE
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.predict import StereoPredictor
    from lightstereo.viz import colorize_disparity, side_by_side

    pair = SyntheticStereo(num_samples=1, seed=SEED, layout="room", height=480, width=640, max_disp=128,
                           sensor_noise=2.0)[0]
    truth, valid = pair["disp"], pair["valid"].astype(bool)
    runs = {"network": ("off", "off", "off"), "refined": ("on", "off", "off"),
            f"denoised, refine {CLI_REFINE}": (CLI_REFINE, CLI_DENOISE, "off"),
            "and fused (default)": (CLI_REFINE, CLI_DENOISE, CLI_FUSE)}
    lo, hi = float(truth[valid].min()), float(truth[valid].max())
    panels, labels = [pair["left"], colorize_disparity(truth, lo, hi, valid=valid)], ["left view (2 grey levels of noise)", "truth"]
    for label, (refine, denoise, fuse) in runs.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            predictor = StereoPredictor("lightstereo_s", weights="synthetic", backend="torch", scale="auto",
                                        refine=refine, denoise=denoise, fuse=fuse)
        disp = predictor(pair["left"], pair["right"]).disparity
        bad2 = 100.0 * float(np.mean(np.abs(disp - truth)[valid] > 2.0))
        print(f"{label}: bad-2 {bad2:.1f} %")
        panels.append(colorize_disparity(disp, lo, hi))
        labels.append(f"{label}: bad-2 {bad2:.1f} %")
    picture = side_by_side(panels, labels, height=PANEL_HEIGHT)
    if not cv2.imwrite(args.out, picture[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90]):
        print(f"error: could not write {args.out}", file=sys.stderr)
        return 1
    print(f"wrote {args.out} ({picture.shape[1]}x{picture.shape[0]})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
