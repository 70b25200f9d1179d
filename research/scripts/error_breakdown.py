#!/usr/bin/env python
"""Where a model's errors are, on held-out synthetic scenes: EPE and bad-2 by region.

Regions: occluded / non-occluded; near a depth edge or away from one; low-texture or textured; bins
of true disparity; and, away from edges, bins of the surface's horizontal slope (|d disparity / dx|:
fronto-parallel or turned away from the camera, as a facade along a road). Each is pooled over all
pairs (every pixel weighs the same). Meant to point the synthetic generator and the training recipe
at what the network gets wrong, so it runs on the validation scenes, never on the real pair.

    python research/scripts/error_breakdown.py --weights synthetic
    python research/scripts/error_breakdown.py --weights runs/x/model.safetensors --samples 16
    python research/scripts/error_breakdown.py --fine-bins 0,4,8,16,32,64,96,128   # plus signed errors by bin
    python research/scripts/error_breakdown.py --layout room --seed 2800044 --height 480 --width 640 --scale auto \
        --refine lr                                   # the 640x480 rooms at auto, refined
    python research/scripts/error_breakdown.py --layout room --seed 2800044 --samples 16 --height 480 --width 640 \
        --pipeline --data-option sensor_noise=2.0     # noisy, as predict runs them (the default pipeline)
    python research/scripts/error_breakdown.py --layout driving --road-disp 55,80 --seed 2800025 --samples 6 \
        --height 375 --width 1242 --max-disp 192 --fine-bins 0,10,20,40,80   # the driving_kitti set
    python research/scripts/error_breakdown.py --seed 2800022 --samples 6 --height 352 --width 640 --max-disp 192 \
        --data-option "num_objects=[40, 90]" --data-option far_background=0.2   # the clutter set

The last line is the roughness of plain surfaces: over the non-occluded, low-texture pixels away from
depth edges (walls, floors, road), the mean of |e - local mean of e| for the error e = prediction -
truth, the local mean over a ``ROUGHNESS_WINDOW`` square of those pixels. A smooth surface read a little
too near or too far scores 0; blotches that follow the image texture score their size. It stands in
for "smooth walls and floors" on a camera's frames, which no bad-2 figure measures.

The predictor is the network alone at each pair's own size (``PipelineConfig.preset("network")``, torch,
fp32) unless ``--pipeline`` starts from the default pipeline that ``lightstereo predict`` runs; ``--rows``,
``--denoise``, ``--scale``, ``--refine`` and ``--fuse`` then change one stage each, as in ``lightstereo eval``
(the refinement without the left-right check, ``--refine on``, and the fusion modes ``sgbm``, ``seed`` and
``hybrid`` were removed from the library; their figures stay in research/lineage.md).

``--fine-bins`` adds a second table over the non-occluded pixels away from depth edges, in the given
bins of true disparity, with the signed error (prediction minus truth): its mean and median show a
one-sided bias, such as answers pulled up near 0 px, that EPE alone does not.
"""
from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

from lightstereo.metrics import image_sums, metrics_from_sums

EDGE_GRADIENT_PX = 1.0   # |grad gt disparity| (px per px) above this marks a depth edge: a step of 2 px
EDGE_RADIUS = 3          # pixels within this many of an edge count as "near" (7x7 dilation)
TEXTURE_WINDOW = 9       # box filter over the image gradient magnitude
LOW_TEXTURE_PERCENTILE = 20
DISPARITY_BINS = 4       # equal bins of true disparity over 0..max_disp
SLOPE_BINS = (0.0, 0.01, 0.05, 0.2)  # |d gt / dx| in px per px, away from edges; the last bin is open
ROUGHNESS_WINDOW = 15    # pixels: the square over which an error's local mean is taken
PLAIN = "noc, away from edges, low texture"


def _gradient(x: np.ndarray) -> np.ndarray:
    """Gradient magnitude per pixel: a ramp of slope g gives g (the 3x3 Sobel's gain of 8 divided out)."""
    x = x.astype(np.float32)
    return np.hypot(cv2.Sobel(x, cv2.CV_32F, 1, 0), cv2.Sobel(x, cv2.CV_32F, 0, 1)) / 8.0


def region_masks(sample: dict, max_disp: float) -> dict[str, np.ndarray]:
    """Boolean masks, all inside the pixels with ground truth, keyed by region name.

    ``max_disp`` is the scenes' largest disparity: the disparity bins split 0..max_disp evenly.
    """
    gt = sample["disp"].astype(np.float32)
    valid = sample["valid"].astype(bool)
    occluded = sample["occluded"].astype(bool)
    noc = valid & ~occluded
    size = 2 * EDGE_RADIUS + 1
    edge = cv2.dilate((_gradient(gt) > EDGE_GRADIENT_PX).astype(np.uint8), np.ones((size, size), np.uint8))
    edge = edge.astype(bool)
    texture = cv2.boxFilter(_gradient(cv2.cvtColor(sample["left"], cv2.COLOR_RGB2GRAY)), -1,
                            (TEXTURE_WINDOW, TEXTURE_WINDOW))
    low = texture <= np.percentile(texture[noc], LOW_TEXTURE_PERCENTILE) if noc.any() else np.zeros_like(noc)
    masks = {
        "all": valid,
        "occluded": valid & occluded,
        "non-occluded": noc,
        "noc, near a depth edge": noc & edge,
        "noc, away from edges": noc & ~edge,
        f"noc, low texture (bottom {LOW_TEXTURE_PERCENTILE} %)": noc & low,
        "noc, textured": noc & ~low,
        PLAIN: noc & ~edge & low,
    }
    edges = np.linspace(0.0, max_disp, DISPARITY_BINS + 1)
    edges[-1] = np.inf  # the last bin takes everything above, so the bins always cover ``noc``
    for i, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
        label = f"{lo:g}-{max_disp:g}" if i == DISPARITY_BINS - 1 else f"{lo:g}-{hi:g}"
        masks[f"noc, true disparity {label} px"] = noc & (gt >= lo) & (gt < hi)
    slope = np.abs(np.gradient(gt, axis=1))
    for lo, hi in zip(SLOPE_BINS, (*SLOPE_BINS[1:], np.inf)):
        label = f"{lo:g}-{hi:g}" if np.isfinite(hi) else f">= {lo:g}"
        masks[f"noc, away, x-slope {label} px/px"] = noc & ~edge & (slope >= lo) & (slope < hi)
    return masks


def accumulate(totals: dict, pred: np.ndarray, sample: dict, max_disp: float, masks: dict | None = None) -> dict:
    """Add one pair's :func:`lightstereo.metrics.image_sums` per region to ``totals`` (pooling).

    ``masks``: the pair's :func:`region_masks`, when the caller already has them.
    """
    if masks is None:
        masks = region_masks(sample, max_disp)
    for name, mask in masks.items():
        sums = image_sums(pred, sample["disp"], mask)
        row = totals.setdefault(name, dict.fromkeys(sums, 0))
        for key, value in sums.items():
            row[key] += value
    return totals


def roughness_sums(pred: np.ndarray, sample: dict, region: np.ndarray) -> tuple[float, int]:
    """Sum over ``region`` of |e - local mean of e| (e = pred - gt; the mean over the region's pixels in a
    ``ROUGHNESS_WINDOW`` square around each), and the number of pixels: pooled, their ratio is the
    roughness in pixels."""
    region = region.astype(bool)
    if not region.any():
        return 0.0, 0
    error = np.where(region, pred.astype(np.float64) - sample["disp"].astype(np.float64), 0.0)
    weight = region.astype(np.float64)
    size = (ROUGHNESS_WINDOW, ROUGHNESS_WINDOW)
    local = cv2.boxFilter(error, -1, size, normalize=False) / np.maximum(cv2.boxFilter(weight, -1, size,
                                                                                          normalize=False), 1.0)
    return float(np.abs(error - local)[region].sum()), int(region.sum())


def table(totals: dict) -> str:
    n_all = max(totals["all"]["n_valid"], 1)
    lines = [f"{'region':40s} {'share %':>8s} {'EPE px':>8s} {'bad-2 %':>8s}"]
    for name, sums in totals.items():
        m = metrics_from_sums(sums)
        epe, bad2 = (float("nan") if v is None else v for v in (m["epe"], m["bad2"]))
        lines.append(f"{name:40s} {100 * m['n_valid'] / n_all:8.1f} {epe:8.2f} {bad2:8.1f}")
    return "\n".join(lines)


def signed_errors(fine: dict, pred: np.ndarray, sample: dict, region: np.ndarray, edges: list[float]) -> dict:
    """Collect one pair's signed errors inside ``region`` (a boolean mask), per bin of true disparity."""
    gt = sample["disp"].astype(np.float32)
    error = pred.astype(np.float32) - gt
    for lo, hi in zip(edges[:-1], edges[1:]):
        fine.setdefault((lo, hi), []).append(error[region & (gt >= lo) & (gt < hi)])
    return fine


def signed_table(fine: dict) -> str:
    lines = [f"{'noc away from edges, true disparity':36s} {'pixels':>9s} {'EPE px':>8s} {'bad-2 %':>8s} "
             f"{'mean signed':>12s} {'median signed':>14s}"]
    for (lo, hi), parts in fine.items():
        e = np.concatenate(parts)
        label = f"{lo:g}-{hi:g} px"
        if e.size == 0:
            lines.append(f"{label:36s} {0:9d} {'-':>8s} {'-':>8s} {'-':>12s} {'-':>14s}")
            continue
        lines.append(f"{label:36s} {e.size:9d} {np.abs(e).mean():8.2f} {100 * (np.abs(e) > 2).mean():8.1f} "
                     f"{e.mean():+12.2f} {np.median(e):+14.2f}")
    return "\n".join(lines)


def _parse_bins(text: str) -> list[float]:
    try:
        edges = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])):
        raise argparse.ArgumentTypeError(f"need at least two increasing bin edges, got {text!r}")
    return edges


def pipeline_from_args(args: argparse.Namespace):
    """The :class:`~lightstereo.pipeline.PipelineConfig` the options ask for: the network alone, or with
    ``--pipeline`` the default pipeline, with each stage option given."""
    from lightstereo.pipeline import PipelineConfig

    config = PipelineConfig.preset("default" if args.pipeline else "network")
    for name in ("rows", "denoise", "scale", "refine", "fuse"):  # one at a time, so that the error names its option
        value = getattr(args, name)
        if value is not None:
            try:
                config = config.replace(**{name: value})
            except ValueError as exc:
                raise ValueError(f"--{name}: {exc}") from None
    return config


def main(argv=None) -> int:
    from lightstereo.pipeline.settings import FUSE_MODES, REFINE_MODES, ROW_MODES

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="lightstereo_s")
    ap.add_argument("--weights", default=None, help="weights file or tag (default: the shipped ones)")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--seed", type=int, default=1000003, help="scene seed (default: the validation seed)")
    ap.add_argument("--height", type=int, default=256)
    ap.add_argument("--width", type=int, default=448)
    ap.add_argument("--max-disp", type=int, default=128, help="largest disparity in the scenes")
    ap.add_argument("--layout", default="default", choices=("default", "driving", "room"),
                    help="the scene family (default: the layered objects)")
    ap.add_argument("--road-disp", type=_parse_bins, default=None, metavar="LO,HI",
                    help="driving family: bottom-row disparity range on a 1242-wide frame (55,80: KITTI's rig)")
    ap.add_argument("--pipeline", action="store_true",
                    help="start from the default pipeline that lightstereo predict runs (rows fix, denoise auto, "
                         "scale auto, refine lr, fuse auto) instead of the network alone at the pair's own size")
    ap.add_argument("--rows", choices=ROW_MODES, default=None,
                    help="the predictor's row check (default: the base's, off for the network alone)")
    ap.add_argument("--scale", default=None,
                    help="the predictor's inference scale, a factor or auto (default: the base's, 1 for the network "
                         "alone)")
    ap.add_argument("--refine", choices=REFINE_MODES, default=None,
                    help="the predictor's refinement (default: the base's, off for the network alone)")
    ap.add_argument("--denoise", default=None, metavar="off|auto|LEVEL",
                    help="the predictor's denoising of noisy plain pairs (default: the base's, off for the network "
                         "alone)")
    ap.add_argument("--fuse", choices=FUSE_MODES, default=None,
                    help="the predictor's fusion with SGBM (default: the base's, off for the network alone; auto "
                         "is planes with the shipped weights)")
    ap.add_argument("--fine-bins", type=_parse_bins, default=None, metavar="EDGES",
                    help="comma-separated bin edges of true disparity (e.g. 0,4,8,16,32,64,96,128) for a "
                         "second table with signed errors")
    ap.add_argument("--data-option", action="append", default=[], metavar="KEY=VALUE",
                    help="any other SyntheticStereo option, as in `lightstereo eval` (repeatable)")
    args = ap.parse_args(argv)

    from lightstereo.cli import CLIError
    from lightstereo.commands.evaluate import parse_data_options
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.predict import StereoPredictor

    if args.road_disp and len(args.road_disp) != 2:
        print(f"error: --road-disp takes two numbers LO,HI, got {len(args.road_disp)}", file=sys.stderr)
        return 2
    extra = {"road_disp": tuple(args.road_disp)} if args.road_disp else {}
    try:
        extra.update(parse_data_options(args.data_option))
        scenes = SyntheticStereo(num_samples=args.samples, height=args.height, width=args.width,
                                 max_disp=args.max_disp, seed=args.seed, layout=args.layout, **extra)
        pipeline = pipeline_from_args(args)
        predictor = StereoPredictor(args.model, weights=args.weights, backend="torch", pipeline=pipeline)
    except (CLIError, FileNotFoundError, ValueError, KeyError, RuntimeError, TypeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    totals: dict = {}
    fine: dict = {}
    rough = [0.0, 0]
    for i in range(len(scenes)):
        sample = scenes[i]
        pred = predictor(sample["left"], sample["right"]).disparity
        masks = region_masks(sample, args.max_disp)
        accumulate(totals, pred, sample, args.max_disp, masks)
        total, n = roughness_sums(pred, sample, masks[PLAIN])
        rough[0] += total
        rough[1] += n
        if args.fine_bins:
            signed_errors(fine, pred, sample, masks["noc, away from edges"], args.fine_bins)
    print(f"{args.model} ({args.weights or 'shipped weights'}) on {len(scenes)} synthetic {args.layout} pairs, "
          f"seed {args.seed}, {args.height}x{args.width}, d <= {args.max_disp}; {predictor.pipeline.describe()}; "
          f"pooled over pixels")
    print(table(totals))
    roughness = f"{rough[0] / rough[1]:.3f} px" if rough[1] else "- (no such pixels)"
    print(f"roughness of plain surfaces ({PLAIN}, {ROUGHNESS_WINDOW} px window): {roughness}")
    if args.fine_bins:
        print()
        print(signed_table(fine))
    return 0


if __name__ == "__main__":
    sys.exit(main())
