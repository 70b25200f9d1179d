#!/usr/bin/env python
"""Write the noisy-room picture (research/img/refine_room.jpg, the README's until issue 62) and print each panel's bad-2.

The first pair of an exploration seed (3900001, no validation set's): a 640x480 room with 2 grey
levels of sensor noise, run with the shipped weights at ``auto`` (torch) and ``--rows off`` (the pair is
rectified exactly; the picture was made before ``rows fix`` was ``predict``'s default): the left view, the
truth, the network's answer (``--refine off --denoise off --fuse off``), refined without the left-right
check (the refinement that ``--refine on`` ran, since removed from ``predict``: the library's
:func:`~lightstereo.pipeline.refine.refine_disparity` without its left-right mask, on the network's answer),
denoised and refined as ``lightstereo predict`` does by default but not fused (``--denoise auto --refine
lr --fuse off``), and with ``predict``'s default stages (``--denoise auto --refine lr --fuse auto``)::

    python research/scripts/readme_room_picture.py research/img/refine_room.jpg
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


def pipelines():
    """The panels' pipelines, by label: the default pipeline's stages, with ``rows`` off and each panel's
    stages off or on (None: the network alone, then refined without the left-right check)."""
    from lightstereo.pipeline import PipelineConfig

    default = PipelineConfig().replace(rows="off")
    network = default.replace(denoise="off", refine="off", fuse="off")
    return {"network": network, "refined": None, f"denoised, refine {default.refine}": default.replace(fuse="off"),
            "and fused (default)": default}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="the picture to write (.jpg)")
    args = ap.parse_args(argv)
    if not Path(args.out).resolve().parent.is_dir():
        print(f"error: could not write {args.out}: its folder does not exist", file=sys.stderr)
        return 1

    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.pipeline.refine import refine_disparity
    from lightstereo.predict import StereoPredictor, to_rgb_float
    from lightstereo.viz import colorize_disparity, side_by_side

    pair = SyntheticStereo(num_samples=1, seed=SEED, layout="room", height=480, width=640, max_disp=128,
                           sensor_noise=2.0)[0]
    truth, valid = pair["disp"], pair["valid"].astype(bool)
    runs = pipelines()
    lo, hi = float(truth[valid].min()), float(truth[valid].max())
    panels, labels = [pair["left"], colorize_disparity(truth, lo, hi, valid=valid)], ["left view (2 grey levels of noise)", "truth"]
    network = None
    for label, pipeline in runs.items():
        if pipeline is None:  # the network's answer refined within the left view's edges, no left-right mask
            disp = refine_disparity(network.disparity, network.confidence, to_rgb_float(pair["left"]),
                                    limit=float(predictor.max_disp))
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                predictor = StereoPredictor("lightstereo_s", weights="synthetic", backend="torch", pipeline=pipeline)
            result = predictor(pair["left"], pair["right"])
            network = result if network is None else network
            disp = result.disparity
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
