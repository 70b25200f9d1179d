#!/usr/bin/env python
"""Fit the logistic model of ``lightstereo.pipeline.fuse`` (where SGBM's answer replaces the network's) on the
exploration families of ``research/scripts/refine_sweep.py``, and score it on another draw of them.

The network's part is cached by ``refine_sweep.py cache`` (both draws, about 5 minutes each); this script
renders the same scenes again for their right views, runs SGBM on the views the network saw (denoised
where ``predict`` denoised them), refines as ``predict`` does (the shipped
:class:`~lightstereo.pipeline.refine.RefineConfig`) and builds the model's features
(``lightstereo.pipeline.fuse.fusion_features``)::

    python research/scripts/refine_sweep.py cache /tmp/cache_a
    python research/scripts/refine_sweep.py cache /tmp/cache_b --seed-offset 100000
    python research/scripts/fit_fusion.py /tmp/cache_a --check /tmp/cache_b --check-offset 100000

It fits on the pixels where exactly one of the two answers is right (within 2 px on the bad-2 families,
3 px on the D1 and bad-3 ones), each pixel weighted so that every image counts by its share of such
pixels, as the per-image figures count it; then prints the constants to paste into
``src/lightstereo/pipeline/fuse.py`` (its module constants ``FUSE_*``) and each family's figure without and
with the fusion: the refined map, and SGBM's answers pasted where the model takes them (the model alone,
without the planes that ``fuse_planes`` fits through them).
"""
from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import refine_sweep  # noqa: E402  (the families, and what the fusion is given on its caches)


def family_pixels(folder: Path, offset: int):
    """Per family and pair: (features, where SGBM answered, SGBM's, the refined disparity, truth, valid)."""
    from lightstereo.pipeline.fuse import fusion_features, sgbm_views

    for path in sorted(folder.glob("*.pkl")):
        cache = pickle.loads(path.read_bytes())
        max_disp = cache["max_disp"]
        pairs = []
        for p, (gt, valid) in zip(refine_sweep.fusion_inputs(cache, path.stem, offset), cache["truths"]):
            sgbm = sgbm_views(p["left"], p["right"], int(max_disp))
            features, answered = fusion_features(p["refined"], p["network"], p["conf"], p["consistent"], sgbm,
                                                 p["left"], p["noise"], max_disp)
            pairs.append((features, answered, sgbm, p["refined"], gt, valid))
        yield path.stem, cache["metric"], pairs


def training_pixels(families, per_image: int = 4000, seed: int = 0):
    rng = np.random.default_rng(seed)
    xs, ys, ws = [], [], []
    for _, metric, pairs in families:
        bar = 2.0 if metric == "bad2" else 3.0
        for features, answered, sgbm, refined, gt, valid in pairs:
            with np.errstate(invalid="ignore"):
                sgbm_right = np.abs(sgbm - gt) <= bar
            network_right = np.abs(refined - gt) <= bar
            gain, loss = sgbm_right & ~network_right, network_right & ~sgbm_right
            chosen = np.flatnonzero((answered & valid & (gain | loss)).ravel())
            if chosen.size == 0:
                continue
            picked = rng.choice(chosen, min(per_image, chosen.size), replace=False)
            xs.append(features.reshape(-1, features.shape[-1])[picked])
            ys.append(gain.ravel()[picked])
            ws.append(np.full(picked.size, chosen.size / picked.size / valid.sum()))
    return np.concatenate(xs).astype(np.float64), np.concatenate(ys).astype(np.float64), np.concatenate(ws)


def fit_logistic(x, y, w, l2: float = 1e-3, iterations: int = 50):
    """Weighted L2-regularised logistic regression by Newton's method on standardised features."""
    mean, scale = x.mean(0), x.std(0) + 1e-6
    z = np.c_[(x - mean) / scale, np.ones(len(x))]
    w = w / w.mean()
    beta = np.zeros(z.shape[1])
    ridge = l2 * np.r_[np.ones(z.shape[1] - 1), 0.0]
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-z @ beta))
        gradient = z.T @ (w * (p - y)) / len(y) + ridge * beta
        hessian = (z * (w * p * (1 - p))[:, None]).T @ z / len(y) + np.diag(ridge + 1e-9)
        step = np.linalg.solve(hessian, gradient)
        beta -= step
        if np.abs(step).max() < 1e-9:
            break
    return mean, scale, beta[:-1], float(beta[-1])


def scores(families, model) -> list[tuple[str, float, float]]:
    """Each family's figure refined, and with SGBM's answers where ``model`` (mean, scale, weights, bias)
    takes them. The model is swapped into the library's module constants for the call, so that the
    library's own :func:`~lightstereo.pipeline.fuse.sgbm_wins` decides (it takes no model argument)."""
    from lightstereo.pipeline import fuse

    saved = fuse.FUSE_MEAN, fuse.FUSE_SCALE, fuse.FUSE_WEIGHTS, fuse.FUSE_BIAS
    fuse.FUSE_MEAN, fuse.FUSE_SCALE, fuse.FUSE_WEIGHTS, fuse.FUSE_BIAS = model
    try:
        out = []
        for name, metric, pairs in families:
            plain, fused = [], []
            for features, answered, sgbm, refined, _, _ in pairs:
                plain.append(refined)
                fused.append(np.where(answered & fuse.sgbm_wins(features), sgbm, refined))
            truths = [(p[4], p[5]) for p in pairs]
            out.append((name, refine_sweep.figure(metric, plain, truths), refine_sweep.figure(metric, fused, truths)))
        return out
    finally:
        fuse.FUSE_MEAN, fuse.FUSE_SCALE, fuse.FUSE_WEIGHTS, fuse.FUSE_BIAS = saved


def report(title: str, rows) -> None:
    print(f"{title}: family, refined, fused")
    for name, plain, fused in rows:
        print(f"  {name:14s} {plain:8.3f} {fused:8.3f}")
    print(f"  {'mean':14s} {np.mean([r[1] for r in rows]):8.3f} {np.mean([r[2] for r in rows]):8.3f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", help="refine_sweep caches to fit on (seed offset 0 unless --offsets)")
    ap.add_argument("--offsets", default=None, help="comma-separated seed offsets of the folders")
    ap.add_argument("--check", default=None, help="a cache to score the fitted model on")
    ap.add_argument("--check-offset", type=int, default=0)
    args = ap.parse_args(argv)
    offsets = [int(o) for o in args.offsets.split(",")] if args.offsets else [0] * len(args.folders)
    if len(offsets) != len(args.folders):
        print("error: give one offset per folder", file=sys.stderr)
        return 1
    families = [f for folder, off in zip(args.folders, offsets) for f in family_pixels(Path(folder), off)]
    if not families:
        print(f"error: no cached family in {', '.join(args.folders)}", file=sys.stderr)
        return 1
    x, y, w = training_pixels(families)
    mean, scale, weights, bias = fit_logistic(x, y, w)
    np.set_printoptions(precision=6, suppress=True, linewidth=110)
    print(f"{len(y)} pixels, {y.mean():.3f} of them SGBM's")
    for name, value in (("FUSE_MEAN", mean), ("FUSE_SCALE", scale), ("FUSE_WEIGHTS", weights)):
        print(f"{name} = np.array([{', '.join(f'{v:.6g}' for v in value)}])")
    print(f"FUSE_BIAS = {bias:.6g}")
    model = (mean, scale, weights, bias)
    report("fitted on", scores(families, model))
    if args.check:
        report("checked on", scores(list(family_pixels(Path(args.check), args.check_offset)), model))
    return 0


if __name__ == "__main__":
    sys.exit(main())
