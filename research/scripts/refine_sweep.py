#!/usr/bin/env python
"""Explore the refinement's constants on cached network outputs: how the rules of "The left-right
check's and the blend's constants, after the strip" and "The strip's support" (research/lineage.md)
were explored.

The network's part of ``lightstereo predict`` (scale, denoising, both passes) does not depend on the
refinement's constants, so it runs once per pair (``cache``) and only the refinement runs per setting
(``sweep``): a setting over a few hundred pairs takes seconds instead of the network's minutes. The
families are the validation sets' kinds on exploration seeds (no validation set's; ``--seed-offset``
gives another draw of them), each run as the lineage's rules ran ``predict`` (``--refine lr --denoise
auto``, the family's scale, and ``--rows off``, unlike ``predict``'s default ``fix``: the caches behind
research/lineage.md's figures were made so; :func:`cache_pipeline`)::

    python research/scripts/refine_sweep.py cache /tmp/cache                       # all families, about 4 min
    python research/scripts/refine_sweep.py cache /tmp/cache_b --seed-offset 100000
    python research/scripts/refine_sweep.py sweep /tmp/cache "" "LR_THRESHOLD=2;LR_FLOOR=0.1" "STRIP_SUPPORT=0.6"

A setting is ``NAME=VALUE`` pairs joined by ``;``, each name one of the refinement's constants as the
library named them before its settings became :class:`lightstereo.pipeline.refine.RefineConfig`'s fields,
without their ``REFINE_`` prefix (:data:`CONSTANTS` maps each onto its field: ``SIGMA_S`` is
``RefineConfig.sigma_s``); ``STRIP_ABOVE=off`` and ``BACKGROUND_MARGIN=off`` turn their step off (the
constants' old None). ``""`` is the shipped refinement, which reproduces ``predict``'s maps exactly. Each
line gives the families' figures (bad-2 per image, D1 pooled, bad-3 per image, as the validation sets
are scored) and their mean.

``fuse`` scores the fusion with SGBM (:func:`lightstereo.pipeline.fuse.fuse_planes`, ``predict --fuse
planes``) on the same caches, as ``predict`` runs it after the refinement: the scenes are rendered again
for their right views (denoised where the network saw them denoised) and the library's own fusion runs
on each pair. A setting is a mode, ``planes`` or ``off`` (the refinement alone), optionally with
constants after a colon: the fusion's by their old names (``SEED_CONFIDENCE``, ``HYBRID_*``,
``PLANE_*``: :class:`lightstereo.pipeline.fuse.FuseConfig`'s fields; ``PLANE_INLIER_DENOISED=0`` and
``PLANE_DENOISED_CHANNEL_EDGES=0`` turn theirs off, as the constants' 0 did) and the refinement's by
their full names (``planes:REFINE_BACKGROUND_MARGIN=2``), which change the refined maps the fusion is
given and the fusion's own seeded refinement, as the same :class:`~lightstereo.pipeline.PipelineConfig`
does in ``predict``. Besides the figures, each line gives the roughness of plain surfaces
(``research/scripts/error_breakdown.py``'s) of the clean and the noisy 640x480 rooms::

    python research/scripts/refine_sweep.py fuse /tmp/cache off planes "planes:HYBRID_AGREE=3"

The fusion modes that ``planes`` superseded (``sgbm``, ``seed``, ``hybrid``) were removed from the library,
and with them from this command; their figures stay in research/lineage.md, where the rules that compared
them (``fuse DIR hybrid planes`` and earlier) are written as they ran. The fifth fusion rule ran on fresh
draws this way (``cache DIR --seed-offset 500000``, then ``fuse DIR planes "planes:PLANE_INLIER_DENOISED=2"``
with the same offset); later rules too, at offsets 600000, 700000 and 800000 (the last two with
``--families`` adding three noisy ones). A rule's candidate that has since become the default
(``PLANE_INLIER_DENOISED=2``, ``REFINE_BACKGROUND_MARGIN=2``) now scores the shipped configs, and the
constant's value before it is ``PLANE_INLIER_DENOISED=0`` or ``REFINE_BACKGROUND_MARGIN=off``.

The default families are the ten the fusion model was fitted on (``research/scripts/fit_fusion.py`` reads every
family in a folder); ``--families`` can add later ones (``LATER_FAMILIES``).
"""
from __future__ import annotations

import argparse
import pickle
import sys
from dataclasses import replace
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
FUSE_MODES = ("off", "planes")  # off: the refinement alone
REMOVED_FUSE_MODES = ("sgbm", "seed", "hybrid")  # superseded by planes; their figures: research/lineage.md

# The constants a setting names, as the library named them when they were module globals, and the
# PipelineConfig stage and field each became: "refinement" (RefineConfig), "fusion" (FuseConfig).
CONSTANTS = {
    "REFINE_SIGMA_S": ("refinement", "sigma_s"),
    "REFINE_SIGMA_R": ("refinement", "sigma_r"),
    "REFINE_POWER": ("refinement", "power"),
    "REFINE_KEEP_LOW": ("refinement", "keep_low"),
    "REFINE_ORDER": ("refinement", "order"),
    "REFINE_RIDGE": ("refinement", "ridge"),
    "REFINE_LR_THRESHOLD": ("refinement", "lr_threshold"),
    "REFINE_LR_FLOOR": ("refinement", "lr_floor"),
    "REFINE_STRIP_ABOVE": ("refinement", "strip_above"),
    "REFINE_STRIP_SIGMA_S": ("refinement", "strip_sigma_s"),
    "REFINE_STRIP_SUPPORT": ("refinement", "strip_support"),
    "REFINE_STRIP_CONFIDENCE": ("refinement", "strip_confidence"),
    "REFINE_BACKGROUND_MARGIN": ("refinement", "background_margin"),
    "REFINE_ITERATIONS": ("refinement", "iterations"),
    "REFINE_SHRINK": ("refinement", "shrink"),
    "SEED_CONFIDENCE": ("fusion", "seed_confidence"),
    "HYBRID_LOCK": ("fusion", "hybrid_lock"),
    "HYBRID_AGREE": ("fusion", "hybrid_agree"),
    "PLANE_MIN_TAKEN": ("fusion", "plane_min_taken"),
    "PLANE_MIN_SHARE": ("fusion", "plane_min_share"),
    "PLANE_INLIER": ("fusion", "plane_inlier"),
    "PLANE_INLIER_DENOISED": ("fusion", "plane_inlier_denoised"),
    "PLANE_DENOISED_CHANNEL_EDGES": ("fusion", "denoised_channel_edges"),
    "PLANE_MIN_INLIERS": ("fusion", "plane_min_inliers"),
    "PLANE_WINDOW": ("fusion", "plane_window"),
    "PLANE_LOCAL": ("fusion", "plane_local"),
    "PLANE_LOCAL_MIN": ("fusion", "plane_local_min"),
    "SGBM_MARGIN": ("fusion", "sgbm_margin"),  # off: SGBM searches the network's whole range
}
# Constants whose None (REFINE_*) or 0 (PLANE_INLIER_DENOISED) turned their step off: now a switch field
# beside the value. A setting's None (VALUE "off") or, for PLANE_INLIER_DENOISED, a value <= 0 turns it off;
# any other value turns it on with that value.
SWITCHES = {"REFINE_STRIP_ABOVE": "strip", "REFINE_BACKGROUND_MARGIN": "background",
            "PLANE_INLIER_DENOISED": "planes_on_denoised"}
OFF_VALUES = ("off", "none")
NONE_MEANS = ("SGBM_MARGIN",)  # constants whose field takes None itself (off)


def cache_pipeline(scale):
    """The pipeline whose network part a cache holds: the network's passes as ``predict --refine lr
    --denoise auto --rows off --scale SCALE`` runs them, with the mirrored pass (``lr_check``) but the
    refinement and the fusion left to :func:`refined` and ``fuse``."""
    from lightstereo.pipeline import PipelineConfig

    return PipelineConfig.preset("network").replace(scale=scale, denoise="auto", lr_check=True)


def setting_pipeline(setting: dict[str, float | None], scale="auto", fuse: str = "off"):
    """The :class:`~lightstereo.pipeline.PipelineConfig` that a cache refined (and fused, ``fuse``) under
    ``setting`` stands for: ``predict --rows off --denoise auto --refine lr --fuse FUSE --scale SCALE``
    with the setting's constants in its stage configs (:data:`CONSTANTS`, :data:`SWITCHES`)."""
    from lightstereo.pipeline import PipelineConfig

    config = PipelineConfig.preset("network").replace(scale=scale, denoise="auto", refine="lr", fuse=fuse)
    changes: dict[str, dict] = {"refinement": {}, "fusion": {}}
    for name, value in setting.items():
        stage, field = CONSTANTS[name]
        if name in SWITCHES:
            on = value is not None and not (name == "PLANE_INLIER_DENOISED" and value <= 0)
            changes[stage][SWITCHES[name]] = on
            if on:
                changes[stage][field] = float(value)
        elif value is None and name in NONE_MEANS:
            changes[stage][field] = None
        elif value is None:
            raise ValueError(f"{name} cannot be off (only {', '.join((*SWITCHES, *NONE_MEANS))} can)")
        elif field == "denoised_channel_edges":
            changes[stage][field] = value > 0  # the constant's 1: each colour channel's edges, 0: grey's
        elif field in ("order", "plane_window", "iterations", "shrink"):
            if not float(value).is_integer():
                raise ValueError(f"{name} must be a whole number, got {value:g}")
            changes[stage][field] = int(value)
        else:
            changes[stage][field] = float(value)
    for stage, fields_ in changes.items():
        if fields_:
            config = config.replace(**{stage: replace(getattr(config, stage), **fields_)})
    return config


def _value(name: str, item: str, value: str) -> float | None:
    text = value.strip()
    if (name in SWITCHES or name in NONE_MEANS) and text.lower() in OFF_VALUES:
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{item!r}: the value must be a number"
                         + (" (or off)" if name in SWITCHES or name in NONE_MEANS else "")) from None


def cache_pair(predictor, left, right) -> dict:
    """What ``predict``'s refinement is given for one pair: the unrefined disparity, its confidence,
    the mirrored pass's disparity and the (denoised) left view, as ``StereoPredictor(backend="torch",
    pipeline=cache_pipeline(scale))`` computes them."""
    from lightstereo.pipeline.denoise import denoise_views
    from lightstereo.predict import to_rgb_float

    r = predictor(left, right)
    guide = to_rgb_float(left)
    if r.denoised:
        guide = denoise_views(guide, to_rgb_float(right), r.denoised, predictor.pipeline.noise)[0]
    return {"disp": r.disparity, "conf": r.confidence, "disp_right": r.disparity_right, "guide": guide,
            "scale": r.scale, "denoised": r.denoised}


def refined(rec: dict, max_disp: float, config=None) -> np.ndarray:
    """The refinement of a cached pair with ``config`` (a
    :class:`~lightstereo.pipeline.refine.RefineConfig`; None: the shipped one), as ``predict`` calls it."""
    from lightstereo.pipeline.refine import RefineConfig, lr_consistency, refine_disparity

    config = RefineConfig() if config is None else config
    consistent = lr_consistency(rec["disp"], rec["disp_right"], config.lr_threshold)
    return refine_disparity(rec["disp"], rec["conf"], rec["guide"], consistent=consistent, limit=max_disp,
                            config=config)


def figure(metric: str, preds: list[np.ndarray], truths: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """The family's figure as ``lightstereo eval`` scores its validation set (``lightstereo.metrics``):
    D1 pooled over pixels, bad-2 / bad-3 the mean over images."""
    from lightstereo.metrics import image_sums, metrics_from_sums

    sums = [image_sums(pred, gt, valid) for pred, (gt, valid) in zip(preds, truths)]
    if metric == "d1":
        return float(metrics_from_sums({k: sum(s[k] for s in sums) for k in sums[0]})["d1"])
    return float(np.mean([metrics_from_sums(s)[metric] for s in sums]))


def parse_setting(text: str) -> dict[str, float | None]:
    """``NAME=VALUE;...`` with refinement constants without their ``REFINE_`` prefix -> ``{constant: value}``
    (None: off)."""
    setting = {}
    for item in filter(None, (part.strip() for part in text.split(";"))):
        name, sep, value = item.partition("=")
        key = "REFINE_" + name.strip()
        if not sep or key not in CONSTANTS:
            raise ValueError(f"expected NAME=VALUE with NAME one of the refinement's constants without REFINE_ "
                             f"({', '.join(k[7:] for k in CONSTANTS if k.startswith('REFINE_'))}), got {item!r}")
        setting[key] = _value(key, item, value)
    setting_pipeline(setting)  # refused here, with the text, when the config refuses it
    return setting


def cmd_cache(args) -> int:
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.predict import StereoPredictor

    out = Path(args.folder)
    out.mkdir(parents=True, exist_ok=True)
    for name in args.families:
        seed, n, options, scale, metric = KNOWN_FAMILIES[name]
        scenes = SyntheticStereo(num_samples=min(n, args.pairs or n), seed=seed + args.seed_offset, **options)
        predictor = StereoPredictor("lightstereo_s", weights=args.weights, backend="torch",
                                    pipeline=cache_pipeline(scale))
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


def _caches(folder: Path) -> dict[str, dict]:
    caches = {p.stem: pickle.loads(p.read_bytes()) for p in sorted(folder.glob("*.pkl"))}
    if not caches:
        raise ValueError(f"no cached family in {folder} (run the cache command first)")
    return caches


def cmd_sweep(args) -> int:
    settings = [(text, setting_pipeline(parse_setting(text)).refinement) for text in args.settings]
    caches = _caches(Path(args.folder))
    print(f"{'setting':48s} | " + " ".join(f"{name[:12]:>12s}" for name in caches) + " |     mean")
    for text, config in settings:
        figures = [figure(c["metric"], [refined(r, c["max_disp"], config) for r in c["records"]], c["truths"])
                   for c in caches.values()]
        print(f"{text or '(shipped)':48s} | " + " ".join(f"{v:12.3f}" for v in figures)
              + f" | {np.mean(figures):8.3f}", flush=True)
    return 0


def parse_fuse_setting(text: str) -> tuple[str, dict[str, float | None]]:
    """``MODE`` or ``MODE:NAME=VALUE;...`` -> the mode and its constants: the fusion's by their old names
    and the refinement's by their full ``REFINE_*`` names (``planes:REFINE_BACKGROUND_MARGIN=2``), which
    change the refined maps the fusion is given (:data:`CONSTANTS`)."""
    mode, _, rest = text.partition(":")
    mode = mode.strip()
    if mode not in FUSE_MODES:
        removed = (f"; {', '.join(REMOVED_FUSE_MODES)} were removed from the library (planes superseded them; "
                   f"their figures stay in research/lineage.md)") if mode in REMOVED_FUSE_MODES else ""
        raise ValueError(f"unknown fusion mode {mode!r} (known: {', '.join(FUSE_MODES)}){removed}")
    setting = {}
    for item in filter(None, (part.strip() for part in rest.split(";"))):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in CONSTANTS:
            raise ValueError(f"expected NAME=VALUE with NAME a constant of the fusion ("
                             f"{', '.join(k for k in CONSTANTS if not k.startswith('REFINE_'))}) or of the "
                             f"refinement (REFINE_*), got {item!r}")
        setting[name] = _value(name, item, value)
    setting_pipeline(setting)
    return mode, setting


def fusion_inputs(cache: dict, name: str, seed_offset: int, refinement=None) -> list[dict]:
    """Per cached pair, what ``predict``'s fusion is given after the refinement (with ``refinement``, a
    :class:`~lightstereo.pipeline.refine.RefineConfig`; None: the shipped one), and the scene's truth
    with its plain-surface mask (``research/scripts/error_breakdown.py``)."""
    from error_breakdown import PLAIN, region_masks
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.pipeline.denoise import denoise_views
    from lightstereo.pipeline.refine import RefineConfig, lr_consistency
    from lightstereo.predict import to_rgb_float

    refinement = RefineConfig() if refinement is None else refinement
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
        pairs.append({"refined": refined(rec, cache["max_disp"], refinement), "network": rec["disp"],
                      "conf": rec["conf"],
                      "consistent": lr_consistency(rec["disp"], rec["disp_right"], refinement.lr_threshold),
                      "left": rec["guide"], "right": right, "noise": float(rec["denoised"] or 0.0),
                      "plain": region_masks(scene, cache["max_disp"])[PLAIN]})
    return pairs


def fused(pair: dict, max_disp: float, config) -> np.ndarray:
    """``predict``'s fusion of one of :func:`fusion_inputs`'s pairs under ``config`` (a
    :class:`~lightstereo.pipeline.PipelineConfig` with ``fuse`` planes or off)."""
    from lightstereo.pipeline.fuse import FusionInputs, fuse_planes

    if config.fuse == "off":
        return pair["refined"]
    inputs = FusionInputs(disparity=pair["refined"], network=pair["network"], confidence=pair["conf"],
                          consistent=pair["consistent"], left=pair["left"], right=pair["right"], noise=pair["noise"],
                          max_disp=int(max_disp))
    return fuse_planes(inputs, config.fusion, config.refinement)[0]


def cmd_fuse(args) -> int:
    from error_breakdown import roughness_sums

    settings = [(text, setting_pipeline(setting, fuse=mode))
                for text, (mode, setting) in ((text, parse_fuse_setting(text)) for text in args.settings)]
    caches = _caches(Path(args.folder))
    rough = [name for name in (ROUGH_CLEAN, ROUGH_NOISY) if name in caches]
    epe = [name for name in caches if name.startswith("clutter")]
    print(f"{'setting':32s} | " + " ".join(f"{name[:12]:>12s}" for name in caches) + " |     mean | roughness "
          + " ".join(rough) + "".join(f" | {name} EPE" for name in epe))
    inputs, inputs_for = {}, None
    for text, config in settings:
        if inputs_for != config.refinement:  # the refined maps change with the refinement's constants
            inputs = {name: fusion_inputs(c, name, args.seed_offset, config.refinement) for name, c in caches.items()}
            inputs_for = config.refinement
        figures, roughness, epes = [], [], []
        for name, c in caches.items():
            maps = [fused(p, c["max_disp"], config) for p in inputs[name]]
            figures.append(figure(c["metric"], maps, c["truths"]))
            if name in rough:
                sums = [roughness_sums(m, {"disp": gt}, p["plain"])
                        for m, (gt, _), p in zip(maps, c["truths"], inputs[name])]
                roughness.append(sum(s[0] for s in sums) / max(sum(s[1] for s in sums), 1))
            if name in epe:
                epes.append(figure("epe", maps, c["truths"]))
        print(f"{text:32s} | " + " ".join(f"{v:12.3f}" for v in figures) + f" | {np.mean(figures):8.3f} | "
              + " ".join(f"{v:.3f}" for v in roughness) + "".join(f" | {v:.3f}" for v in epes), flush=True)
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
    s.add_argument("settings", nargs="+", help='NAME=VALUE;NAME=VALUE ("" for the shipped constants; NAME a '
                                              'refinement constant without REFINE_, see CONSTANTS)')
    f = sub.add_parser("fuse", help="score predict's fusion with SGBM (planes; off: the refinement alone) on the "
                                    "cached families")
    f.add_argument("folder")
    f.add_argument("settings", nargs="+",
                   help="MODE or MODE:NAME=VALUE;... (MODE planes or off; NAME a fusion constant or a REFINE_* one, "
                        "see CONSTANTS)")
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
