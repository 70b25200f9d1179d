#!/usr/bin/env python
"""Explore the refinement's constants on cached network outputs: how the rules of "The left-right
check's and the blend's constants, after the strip" and "The strip's support" (research/lineage.md)
were explored.

The network's part of ``lightstereo predict`` (scale, denoising, both passes) does not depend on the
refinement's constants, so it runs once per pair (``cache``) and only the refinement runs per setting
(``sweep``): a setting over a few hundred pairs takes seconds instead of the network's minutes. The
families are the validation sets' kinds on exploration seeds (no validation set's; ``--seed-offset``
gives another draw of them), each run as ``predict`` runs it (``--refine lr --denoise auto``, its scale)::

    python research/scripts/refine_sweep.py cache /tmp/cache                       # all families, about 4 min
    python research/scripts/refine_sweep.py cache /tmp/cache_b --seed-offset 100000
    python research/scripts/refine_sweep.py sweep /tmp/cache "" "LR_THRESHOLD=2;LR_FLOOR=0.1" "STRIP_SUPPORT=0.6"

A setting is ``NAME=VALUE`` pairs joined by ``;``, each name a ``lightstereo.refine.REFINE_*`` constant
without its prefix; ``""`` is the shipped refinement, which reproduces ``predict``'s maps exactly. Each
line gives the families' figures (bad-2 per image, D1 pooled, bad-3 per image, as the validation sets
are scored) and their mean.

``fuse`` scores ``predict``'s fusion modes with SGBM (``lightstereo.fuse.FUSERS``) on the same caches, as
``predict --fuse MODE`` runs them after the refinement: the scenes are rendered again for their right
views (denoised where the network saw them denoised) and the library's own fusion runs on each pair. A
setting is a mode, optionally with ``lightstereo.fuse`` constants after a colon; besides the figures,
each line gives the roughness of plain surfaces (``research/scripts/error_breakdown.py``'s) of the clean and the
noisy 640x480 rooms::

    python research/scripts/refine_sweep.py fuse /tmp/cache off sgbm seed hybrid "hybrid:HYBRID_AGREE=3"

The fourth and fifth fusion rules ran on fresh draws this way (``cache DIR --seed-offset 400000`` / ``500000``,
then ``fuse DIR hybrid planes`` / ``fuse DIR planes "planes:PLANE_INLIER_DENOISED=2"`` with the same offset);
later rules too, at offsets 600000, 700000 and 800000 (the last two with ``--families`` adding three noisy ones).

The default families are the ten the fusion model was fitted on (``research/scripts/fit_fusion.py`` reads every
family in a folder); ``--families`` can add later ones (``LATER_FAMILIES``).
"""
from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # error_breakdown (fuse's roughness)

VGA = {"height": 480, "width": 640, "max_disp": 128, "layout": "room"}
KITTI = {"height": 375, "width": 1242, "max_disp": 192, "layout": "driving", "road_disp": (55, 80)}
# name: (seed, pairs, SyntheticStereo options, predict's scale, metric)
FAMILIES = {
    "room_vga": (4200001, 12, VGA, "auto", "bad2"),
    "room_small": (4200002, 20, {"height": 256, "width": 448, "max_disp": 128, "layout": "room"}, 1.0, "bad2"),
    "room_vga_n2": (4200003, 12, {**VGA, "sensor_noise": 2.0}, "auto", "bad2"),
    "room_vga_n1j": (4200004, 12, {**VGA, "sensor_noise": 1.0, "jpeg_quality": 85}, "auto", "bad2"),
    "room_vga_dy1": (4200005, 8, {**VGA, "right_dy": 1.0}, "auto", "bad2"),
    "kitti": (4200006, 10, KITTI, 1.0, "d1"),
    "driving_full": (4200007, 6, {"height": 375, "width": 1242, "max_disp": 192, "layout": "driving"}, 1.0, "d1"),
    "clutter": (4200008, 10, {"height": 352, "width": 640, "max_disp": 192, "num_objects": [40, 90],
                              "far_background": 0.2}, 1.0, "bad3"),
    "room_vga_j": (4200009, 12, {**VGA, "jpeg_quality": 85}, "auto", "bad2"),
    "room_vga_n2j": (4200010, 12, {**VGA, "sensor_noise": 2.0, "jpeg_quality": 85}, "auto", "bad2"),
}
# Families added after the fusion model was fitted, cached only when asked for (--families).
LATER_FAMILIES = {
    "kitti_n2": (4200011, 10, {**KITTI, "sensor_noise": 2.0}, 1.0, "d1"),
    "room_vga_n1": (4200012, 12, {**VGA, "sensor_noise": 1.0}, "auto", "bad2"),
    "room_vga_n3": (4200013, 12, {**VGA, "sensor_noise": 3.0}, "auto", "bad2"),
}
KNOWN_FAMILIES = {**FAMILIES, **LATER_FAMILIES}
ROUGH_CLEAN, ROUGH_NOISY = "room_vga", "room_vga_n2"  # the rooms whose roughness `fuse` reports


def cache_pair(predictor, left, right) -> dict:
    """What ``predict``'s refinement is given for one pair: the unrefined disparity, its confidence,
    the mirrored pass's disparity and the (denoised) left view, as ``StereoPredictor(backend="torch", refine="lr")``
    computes them."""
    from lightstereo.predict import denoise_views, to_rgb_float

    r = predictor(left, right)
    guide = to_rgb_float(left)
    if r.denoised:
        guide = denoise_views(guide, to_rgb_float(right), r.denoised)[0]
    return {"disp": r.disparity, "conf": r.confidence, "disp_right": r.disparity_right, "guide": guide,
            "scale": r.scale, "denoised": r.denoised}


def refined(rec: dict, max_disp: float) -> np.ndarray:
    """The refinement of a cached pair with the constants as they are now (``predict``'s call)."""
    from lightstereo import refine
    from lightstereo.predict import lr_consistency

    consistent = lr_consistency(rec["disp"], rec["disp_right"], refine.REFINE_LR_THRESHOLD)
    return refine.refine_disparity(rec["disp"], rec["conf"], rec["guide"], sigma_s=refine.REFINE_SIGMA_S,
                                   sigma_r=refine.REFINE_SIGMA_R, power=refine.REFINE_POWER,
                                   keep_low=refine.REFINE_KEEP_LOW, consistent=consistent,
                                   order=int(refine.REFINE_ORDER), ridge=refine.REFINE_RIDGE,
                                   strip_above=refine.REFINE_STRIP_ABOVE, limit=max_disp,
                                   background_margin=refine.REFINE_BACKGROUND_MARGIN)


def figure(metric: str, preds: list[np.ndarray], truths: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """The family's figure as ``lightstereo eval`` scores its validation set (``lightstereo.metrics``):
    D1 pooled over pixels, bad-2 / bad-3 the mean over images."""
    from lightstereo.metrics import image_sums, metrics_from_sums

    sums = [image_sums(pred, gt, valid) for pred, (gt, valid) in zip(preds, truths)]
    if metric == "d1":
        return float(metrics_from_sums({k: sum(s[k] for s in sums) for k in sums[0]})["d1"])
    return float(np.mean([metrics_from_sums(s)[metric] for s in sums]))


def parse_setting(text: str) -> dict[str, float]:
    from lightstereo import refine

    setting = {}
    for item in filter(None, (part.strip() for part in text.split(";"))):
        name, sep, value = item.partition("=")
        key = "REFINE_" + name.strip()
        if not sep or not hasattr(refine, key):
            raise ValueError(f"expected NAME=VALUE with NAME a lightstereo.refine.REFINE_* constant, got {item!r}")
        try:
            setting[key] = float(value)
        except ValueError:
            raise ValueError(f"{item!r}: the value must be a number") from None
    return setting


def cmd_cache(args) -> int:
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.predict import StereoPredictor

    out = Path(args.folder)
    out.mkdir(parents=True, exist_ok=True)
    for name in args.families:
        seed, n, options, scale, metric = KNOWN_FAMILIES[name]
        scenes = SyntheticStereo(num_samples=min(n, args.pairs or n), seed=seed + args.seed_offset, **options)
        predictor = StereoPredictor("lightstereo_s", weights=args.weights, backend="torch", scale=scale,
                                    refine="off", denoise="auto", lr_check=True)
        records, truths = [], []
        for i in range(len(scenes)):
            s = scenes[i]
            records.append(cache_pair(predictor, s["left"], s["right"]))
            truths.append((s["disp"].astype(np.float32), s["valid"].astype(bool)))
        path = out / f"{name}.pkl"
        tmp = path.with_suffix(".tmp")
        with open(tmp, "wb") as f:
            pickle.dump({"metric": metric, "max_disp": float(predictor.max_disp), "records": records,
                         "truths": truths, "seed_offset": args.seed_offset}, f)
        tmp.replace(path)
        print(f"{name}: {len(records)} pairs", flush=True)
    return 0


def cmd_sweep(args) -> int:
    from lightstereo import refine

    folder = Path(args.folder)
    caches = {p.stem: pickle.loads(p.read_bytes()) for p in sorted(folder.glob("*.pkl"))}
    if not caches:
        raise ValueError(f"no cached family in {folder} (run the cache command first)")
    settings = [(text, parse_setting(text)) for text in args.settings]
    shipped = {k: getattr(refine, k) for k in dir(refine) if k.startswith("REFINE_")}
    print(f"{'setting':48s} | " + " ".join(f"{name[:12]:>12s}" for name in caches) + " |     mean")
    try:
        for text, setting in settings:
            for key, value in {**shipped, **setting}.items():
                setattr(refine, key, value)
            figures = [figure(c["metric"], [refined(r, c["max_disp"]) for r in c["records"]], c["truths"])
                       for c in caches.values()]
            print(f"{text or '(shipped)':48s} | " + " ".join(f"{v:12.3f}" for v in figures)
                  + f" | {np.mean(figures):8.3f}", flush=True)
    finally:
        for key, value in shipped.items():
            setattr(refine, key, value)
    return 0


def parse_fuse_setting(text: str) -> tuple[str, dict[str, float]]:
    """``MODE`` or ``MODE:NAME=VALUE;...`` -> the mode and its constants: ``lightstereo.fuse`` number
    constants by name, and the refinement's ``lightstereo.refine.REFINE_*`` constants by their full name
    (``planes:REFINE_BACKGROUND_MARGIN=2``), which change the refined maps the fusion is given."""
    from lightstereo import fuse, refine

    mode, _, rest = text.partition(":")
    mode = mode.strip()
    if mode != "off" and mode not in fuse.FUSERS:
        raise ValueError(f"unknown fusion mode {mode!r} (known: off, {', '.join(fuse.FUSERS)})")
    setting = {}
    for item in filter(None, (part.strip() for part in rest.split(";"))):
        name, sep, value = item.partition("=")
        name = name.strip()
        known = (name.startswith("REFINE_") and hasattr(refine, name)) or (
            name.isupper() and isinstance(getattr(fuse, name, None), float))
        if not sep or not known:
            raise ValueError(f"expected NAME=VALUE with NAME a number constant of lightstereo.fuse or a "
                             f"lightstereo.refine.REFINE_* constant, got {item!r}")
        try:
            setting[name] = float(value)
        except ValueError:
            raise ValueError(f"{item!r}: the value must be a number") from None
    return mode, setting


def fusion_inputs(cache: dict, name: str, seed_offset: int) -> list[dict]:
    """Per cached pair, what ``predict``'s fusion is given after the refinement, and the scene's truth
    with its plain-surface mask (``research/scripts/error_breakdown.py``)."""
    from error_breakdown import PLAIN, region_masks
    from lightstereo import refine
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.predict import denoise_views, lr_consistency, to_rgb_float

    seed, _, options, _, _ = KNOWN_FAMILIES[name]
    scenes = SyntheticStereo(num_samples=len(cache["records"]), seed=seed + cache.get("seed_offset", seed_offset),
                             **options)
    pairs = []
    for i, rec in enumerate(cache["records"]):
        scene = scenes[i]
        gt, valid = cache["truths"][i]
        if not np.array_equal(scene["disp"].astype(np.float32), gt):
            raise ValueError(f"{name}: the cache was drawn at another seed offset (give its --seed-offset)")
        right = to_rgb_float(scene["right"])
        if rec["denoised"]:
            right = denoise_views(to_rgb_float(scene["left"]), right, rec["denoised"])[1]
        pairs.append({"refined": refined(rec, cache["max_disp"]), "network": rec["disp"], "conf": rec["conf"],
                      "consistent": lr_consistency(rec["disp"], rec["disp_right"], refine.REFINE_LR_THRESHOLD),
                      "left": rec["guide"], "right": right, "noise": float(rec["denoised"] or 0.0),
                      "plain": region_masks(scene, cache["max_disp"])[PLAIN]})
    return pairs


def cmd_fuse(args) -> int:
    from error_breakdown import roughness_sums
    from lightstereo import fuse, refine

    folder = Path(args.folder)
    caches = {p.stem: pickle.loads(p.read_bytes()) for p in sorted(folder.glob("*.pkl"))}
    if not caches:
        raise ValueError(f"no cached family in {folder} (run the cache command first)")
    settings = [(text, *parse_fuse_setting(text)) for text in args.settings]
    rough = [name for name in (ROUGH_CLEAN, ROUGH_NOISY) if name in caches]
    epe = [name for name in caches if name.startswith("clutter")]
    print(f"{'setting':32s} | " + " ".join(f"{name[:12]:>12s}" for name in caches) + " |     mean | roughness "
          + " ".join(rough) + "".join(f" | {name} EPE" for name in epe))
    shipped = {k: getattr(fuse, k) for k in dir(fuse) if k.isupper() and isinstance(getattr(fuse, k), float)}
    shipped_refine = {k: getattr(refine, k) for k in dir(refine) if k.startswith("REFINE_")}
    inputs, inputs_for = {}, None
    try:
        for text, mode, setting in settings:
            refine_setting = {k: v for k, v in setting.items() if k.startswith("REFINE_")}
            for key, value in {**shipped, **shipped_refine, **setting}.items():
                setattr(fuse if key in shipped else refine, key, value)
            if inputs_for != refine_setting:  # the refined maps change with the refinement's constants
                inputs = {name: fusion_inputs(c, name, args.seed_offset) for name, c in caches.items()}
                inputs_for = refine_setting
            figures, roughness, epes = [], [], []
            for name, c in caches.items():
                maps = [p["refined"] if mode == "off" else
                        fuse.FUSERS[mode](p["refined"], p["network"], p["conf"], p["consistent"], p["left"],
                                          p["right"], p["noise"], int(c["max_disp"]))[0] for p in inputs[name]]
                figures.append(figure(c["metric"], maps, c["truths"]))
                if name in rough:
                    sums = [roughness_sums(m, {"disp": gt}, p["plain"])
                            for m, (gt, _), p in zip(maps, c["truths"], inputs[name])]
                    roughness.append(sum(s[0] for s in sums) / max(sum(s[1] for s in sums), 1))
                if name in epe:
                    epes.append(figure("epe", maps, c["truths"]))
            print(f"{text:32s} | " + " ".join(f"{v:12.3f}" for v in figures) + f" | {np.mean(figures):8.3f} | "
                  + " ".join(f"{v:.3f}" for v in roughness) + "".join(f" | {v:.3f}" for v in epes), flush=True)
    finally:
        for key, value in {**shipped, **shipped_refine}.items():
            setattr(fuse if key in shipped else refine, key, value)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    c = sub.add_parser("cache", help="run the network on the exploration families and keep what the refinement needs")
    c.add_argument("folder")
    c.add_argument("--families", default=",".join(FAMILIES),
                   help="comma-separated, of " + ", ".join(KNOWN_FAMILIES) + " (default: " + ", ".join(FAMILIES) + ")")
    c.add_argument("--seed-offset", type=int, default=0, help="added to every family's seed (another draw)")
    c.add_argument("--pairs", type=int, default=None, help="at most this many pairs per family")
    c.add_argument("--weights", default="synthetic")
    s = sub.add_parser("sweep", help="score refinement settings on the cached families")
    s.add_argument("folder")
    s.add_argument("settings", nargs="+", help='NAME=VALUE;NAME=VALUE ("" for the shipped constants)')
    f = sub.add_parser("fuse", help="score predict's fusion modes with SGBM on the cached families")
    f.add_argument("folder")
    f.add_argument("settings", nargs="+", help='MODE or MODE:NAME=VALUE;... (NAME a lightstereo.fuse constant)')
    f.add_argument("--seed-offset", type=int, default=0,
                   help="the draw of a cache that does not record it (caches written now do)")
    args = ap.parse_args(argv)
    try:
        if args.command == "cache":
            args.families = [f for f in args.families.split(",") if f]
            unknown = [f for f in args.families if f not in KNOWN_FAMILIES]
            if unknown:
                raise ValueError(f"unknown family {unknown[0]!r} (known: {', '.join(KNOWN_FAMILIES)})")
            return cmd_cache(args)
        return cmd_fuse(args) if args.command == "fuse" else cmd_sweep(args)
    except (ValueError, OSError, pickle.UnpicklingError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
