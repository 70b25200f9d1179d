#!/usr/bin/env python
"""The default pipeline with ``auto``'s factor rounded to steps of several sizes, on fresh draws of the
model card's clutter and 640x480 room sets (seeds no card set uses): per-image mean bad-3 (clutter) and
bad-2 (rooms) on the pixels with ground truth, and the factors that ran::

    python research/scripts/scale_step.py --steps none,0.125,0.0625
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

FRESH = {  # name: (SyntheticStereo options, count, threshold px)
    "clutter": (dict(height=352, width=640, max_disp=192, num_objects=[40, 90], far_background=0.2, seed=6400100), 18, 3),
    "room_vga": (dict(height=480, width=640, max_disp=128, layout="room", seed=6400101), 16, 2),
}


def main(argv: list[str] | None = None) -> int:
    from lightstereo import StereoPredictor
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.pipeline import PipelineConfig
    from lightstereo.pipeline.scale import ScaleConfig

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", default="none,0.125,0.0625")
    parser.add_argument("--backend", default="torch")
    args = parser.parse_args(argv)
    steps = [None if s == "none" else float(s) for s in args.steps.split(",")]
    for name, (options, count, threshold) in FRESH.items():
        opts = dict(options)
        h, w = opts.pop("height"), opts.pop("width")
        data = SyntheticStereo(count, h, w, **opts)
        samples = [data[i] for i in range(count)]
        for step in steps:
            predictor = StereoPredictor(backend=args.backend,
                                        pipeline=PipelineConfig().replace(scaling=ScaleConfig(step=step)))
            errors, scales = [], []
            for s in samples:
                r = predictor(s["left"], s["right"])
                errors.append(100.0 * float(np.mean(np.abs(r.disparity - s["disp"])[s["valid"]] > threshold)))
                scales.append(r.scale)
            print(f"{name:9s} step {step!s:7s} bad-{threshold} {np.mean(errors):7.3f} %  scales "
                  + " ".join(f"{x:.3f}" for x in scales), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
