#!/usr/bin/env python
"""Where a network's small errors come from: sub-pixel precision on held-out synthetic scenes.

Renders ``--samples`` held-out synthetic pairs (the model card's validation seed and size) twice:
as the dataset does (bilinear texture sampling in both views) and with bicubic sampling. A network
that had learnt to read sub-pixel disparity from the blur that bilinear resampling leaves in the
right view (a cue real photographs lack) would lose precision on the bicubic renders. On
non-occluded pixels it prints EPE and bad-0.5/1/2 for both renders, then the mean and mean absolute
error of the pixels within 2 px, binned by the fractional part of the true disparity (an error
that depends on it would show a network locked to whole pixels). The network runs alone, at the pairs'
own size (``pipeline="network"``: no refinement or fusion to blur its own precision)::

    python research/scripts/subpixel_check.py                       # the shipped weights
    python research/scripts/subpixel_check.py --weights FILE --samples 16
"""
from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

from lightstereo.data import synthetic
from lightstereo.metrics import stereo_metrics
from lightstereo.predict import StereoPredictor

BINS = 5


def measure(predictor: StereoPredictor, dataset: synthetic.SyntheticStereo) -> tuple[dict, np.ndarray]:
    """Mean per-image metrics (non-occluded) and a [N, 2] array of (true fraction, error) pairs."""
    rows, pairs = [], []
    for i in range(len(dataset)):
        sample = dataset[i]
        pred = predictor(sample["left"], sample["right"]).disparity
        mask = sample["valid"] & ~sample["occluded"]
        rows.append(stereo_metrics(pred, sample["disp"], mask))
        gt = sample["disp"][mask]
        pairs.append(np.stack([gt % 1.0, pred[mask] - gt], axis=1))
    means = {k: float(np.mean([r[k] for r in rows])) for k in ("epe", "bad0.5", "bad1", "bad2")}
    return means, np.concatenate(pairs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--weights", default=None, help="weights file or tag (default: the shipped ones)")
    parser.add_argument("--samples", type=int, default=12, help="number of held-out pairs (default 12)")
    parser.add_argument("--seed", type=int, default=1000003, help="scene seed (default: the validation seed)")
    args = parser.parse_args(argv)
    if args.samples < 1:
        print(f"error: --samples must be >= 1, got {args.samples}", file=sys.stderr)
        return 2
    try:
        predictor = StereoPredictor("lightstereo_s", backend="torch", weights=args.weights, device="cpu",
                                    pipeline="network")  # the network alone, at the pairs' own size
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    dataset = synthetic.SyntheticStereo(num_samples=args.samples, height=256, width=448, max_disp=128, seed=args.seed)
    results = {}
    default = synthetic.Layer.interpolation
    for name, interpolation in (("bilinear", cv2.INTER_LINEAR), ("bicubic", cv2.INTER_CUBIC)):
        synthetic.Layer.interpolation = interpolation
        try:
            results[name] = measure(predictor, dataset)
        finally:
            synthetic.Layer.interpolation = default
    print(f"{args.samples} synthetic pairs (seed {args.seed}, 256x448), non-occluded pixels, per-image means")
    print(f"{'render':10s} {'EPE':>7s} {'bad-0.5':>8s} {'bad-1':>7s} {'bad-2':>7s}")
    for name, (m, _) in results.items():
        print(f"{name:10s} {m['epe']:7.3f} {m['bad0.5']:8.2f} {m['bad1']:7.2f} {m['bad2']:7.2f}")
    print(f"errors within 2 px by the fractional part of the true disparity ({'/'.join(results)}):")
    for b in range(BINS):
        lo, hi = b / BINS, (b + 1) / BINS
        cells = []
        for _, pairs in results.values():
            sel = (np.abs(pairs[:, 1]) < 2) & (pairs[:, 0] >= lo) & (pairs[:, 0] < hi)
            cells.append(f"mean {pairs[sel, 1].mean():+.3f} |mean| {np.abs(pairs[sel, 1]).mean():.3f}")
        print(f"  {lo:.1f}-{hi:.1f}: " + "   ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
