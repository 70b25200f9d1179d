"""``lightstereo demo``: the whole inference path on the built-in Middlebury Cones pair.

Runs what ``lightstereo predict`` runs (the default pipeline, or the options given: ``--network-only``
for the network alone) and writes its files (stem ``cones``), a side-by-side picture
``cones_side_by_side.png`` (left | disparity | confidence) and ``cones_error.png`` (KITTI error
colours against the ground truth), then prints EPE and bad-2 on all pixels with ground truth and
on the non-occluded ones (``mask0nocc.png == 255``), and the time taken.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

CONES = Path(__file__).resolve().parent.parent / "assets" / "cones"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", default="demo_out", metavar="OUT_DIR",
                        help="output folder (default: ./demo_out)")
    from .predict import add_model_arguments, add_pipeline_arguments

    add_model_arguments(parser)
    add_pipeline_arguments(parser)
    parser.add_argument("--lr-check", action="store_true", help="left-right consistency check")
    parser.add_argument("--compare-sgbm", action="store_true",
                        help="also score OpenCV SGBM on the pair (its holes count as errors)")
    parser.add_argument("--sgbm-max-disp", type=int, default=64,
                        help="SGBM search range, pixels (default %(default)s: the pair's ground truth spans 0-55)")


def _metrics(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None) -> tuple[float, float, int]:
    """(EPE px, bad-2 %, pixel count) over finite ground truth within ``mask``."""
    from ..metrics import stereo_metrics

    m = stereo_metrics(pred, gt, mask)
    if not m["n_valid"]:
        return float("nan"), float("nan"), 0
    return float(m["epe"]), float(m["bad2"]), int(m["n_valid"])


def run(args: argparse.Namespace) -> int:
    from ..cli import CLIError
    from ..data.io import read_image, read_pfm, write_image
    from ..viz import colorize_confidence, colorize_disparity, colorize_error, side_by_side
    from .predict import build_predictor, write_outputs

    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise CLIError(f"output {out_dir} exists and is not a folder")
    left, right = read_image(CONES / "im0.png"), read_image(CONES / "im1.png")
    gt = read_pfm(CONES / "disp0GT.pfm")
    nonocc = read_image(CONES / "mask0nocc.png") == 255

    predictor = build_predictor(args)
    t0 = time.perf_counter()
    result = predictor(left, right)
    elapsed = time.perf_counter() - t0

    info = write_outputs(result, out_dir, "cones", camera=None)
    disp = np.where(result.valid, result.disparity, np.nan)
    gt_finite = np.isfinite(gt)
    # One colour scale for prediction and ground truth, so the two can be compared by eye.
    lo, hi = 0.0, float(max(np.nanmax(gt[gt_finite]), np.nanmax(disp) if np.isfinite(disp).any() else 1.0))
    panel = side_by_side([result.left, colorize_disparity(result.disparity, lo, hi, valid=result.valid),
                          colorize_confidence(result.confidence)],
                         labels=["left", f"disparity 0-{hi:.0f} px", "confidence 0-1"])
    p = out_dir / "cones_side_by_side.png"
    write_image(p, panel)
    err = colorize_error(disp - gt, gt=gt, valid=gt_finite & np.isfinite(disp))
    q = out_dir / "cones_error.png"
    write_image(q, err)

    epe_all, bad2_all, n_all = _metrics(disp, gt, None)
    epe_noc, bad2_noc, n_noc = _metrics(disp, gt, nonocc)
    weights = predictor.weights if predictor.weights is not None else "none (UNTRAINED: expect large errors)"
    h, w = result.disparity.shape
    at = f"; {predictor.pipeline.describe()}"
    at += f", run at scale {result.scale:.2f}" if result.scale != 1.0 else ""
    at += f", denoised ({result.denoised:.1f} grey levels of noise)" if result.denoised else ""
    at += f", {100.0 * result.fused:.1f}% of pixels from SGBM" if result.fused else ""
    print(f"Middlebury 2003 Cones, {w}x{h}, {predictor.config.name} (weights: {weights}) on {predictor.device}{at}")
    print(f"  all pixels with ground truth ({n_all}):   EPE {epe_all:.3f} px   bad-2 {bad2_all:.2f} %")
    print(f"  non-occluded pixels ({n_noc}):            EPE {epe_noc:.3f} px   bad-2 {bad2_noc:.2f} %")
    print(f"  time: {elapsed:.2f} s for the pair (including padding and the copy back)")
    if args.compare_sgbm:
        from ..pipeline.sgbm import SGBM

        sgbm_disp = SGBM(max_disp=args.sgbm_max_disp)(left, right)
        s_epe, s_bad2, _ = _metrics(sgbm_disp, gt, None)
        s_epe_noc, s_bad2_noc, _ = _metrics(sgbm_disp, gt, nonocc)
        holes = 100.0 * float(np.mean(~np.isfinite(sgbm_disp[gt_finite])))
        print(f"  OpenCV SGBM (max_disp {args.sgbm_max_disp}, holes {holes:.1f} % counted as errors):")
        print(f"    all pixels with ground truth:  EPE {s_epe:.3f} px (where defined)   bad-2 {s_bad2:.2f} %")
        print(f"    non-occluded pixels:           EPE {s_epe_noc:.3f} px (where defined)   bad-2 {s_bad2_noc:.2f} %")
    print(f"  colour scale of cones_color.png: {info['range'][0]:.2f}..{info['range'][1]:.2f} px; "
          f"side-by-side: 0..{hi:.2f} px")
    print(f"  wrote {len(info['files']) + 2} files to {out_dir}: "
          + ", ".join(f.name for f in [*info['files'], p, q]))
    return 0
