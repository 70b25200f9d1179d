#!/usr/bin/env python
"""The default pipeline beside cheaper variants of it, on fresh draws of the model card's synthetic
families (seeds no card set or earlier rule uses): each set's score (per-image mean bad-2, bad-3 for
clutter, pooled D1-all for the driving sets) and the median milliseconds per pair of each variant::

    python research/scripts/speed_rules.py --variants before,before+range,before+mirror1 --json out.json
    python research/scripts/speed_rules.py --variants before,default --bench 7   # the time, as predict runs
    python research/scripts/speed_rules.py --variants upsample,noup --draw 2      # the second rule's draws

A variant is the default :class:`~lightstereo.pipeline.PipelineConfig` with the settings named
(``+`` joins them, applied in order): ``before``, the default as it was before this rule (the mirrored
pass at the chosen scale, SGBM searched over the network's whole range); ``range``, SGBM searched to
the network's largest answer plus 16 px (``FuseConfig.sgbm_margin``); ``mirror1``, ``mirror075``,
``mirror05``, the mirrored pass at most at that scale (``ScaleConfig.mirror_max``); ``upsample`` (or
``accurate``), ``auto`` upsampling to 1023 px wide as the default did before the third rule (the
``accurate`` preset); ``noup``, no upsampling; ``w640``, none from 640 px wide (the default since);
``scale1``, ``norefine``, ``rowsoff`` for exploration. (``before`` keeps today's scaling otherwise.)
``network`` is the network alone (the ``network`` preset); ``candidate`` runs the variant with the
weights given by ``--candidate`` instead of the shipped file.

The rule (issue 64, declared before any figure): a setting joins the default when, on every set here,
its score is at most 0.3 points above the ``before`` default's and the mean over the sets is not
above it; settings are tried in the order of the time they save, each on top of those adopted. Run
in rounds (figures in the issue's notes): ``range`` and ``mirror1`` passed and are the default; a
mirrored pass at 0.75 or 0.5, a second refinement skipped on pasted pairs, and ``auto``'s first pass
at half size did not.

The second rule (issue 64, declared before any figure of its draws, seeds 6430001-6430008: ``--draw
2``): ``auto``'s upsampling (``ScaleConfig.max`` 2, a second pass at up to 4x the pixels) leaves the
default for the ``accurate`` preset when it pays less than its time: on the second draws, with
upsampling off (``noup``: ``max`` 1, so that ``auto`` only shrinks), the mean over the sets is at most
0.3 points above the ``upsample`` default's and no set rises by more than 1.0 point. (On the first
draws, spent, the exploration read scale 1 against the default: mean 11.729 against 11.879, the
largest rise +0.79 points on the default family, the 640x480 rooms 3.7 times as fast.) It failed: mean
12.867 against 13.025, but the 448x256 rooms rose 6.179 -> 7.232 (+1.05); the 640x480 rooms fell
7.755 -> 6.754 at 2.6 times the speed, and the driving family 6.275 -> 4.851.

The third rule (declared before its draws, seeds 6440001-6440008: ``--draw 3``), from what the second
showed: pairs at least 640 px wide (a VGA camera's frames and larger) are not upsampled (``w640``:
``ScaleConfig.no_upsample_width`` 1024 -> 640), smaller ones still are; adopted when, against the
``upsample`` default, the mean over the eight sets is at most 0.3 points above and no set rises by
more than 1.0 point. Only the sets at least 640 px wide and under 1024 px can differ (room_vga,
clutter, room_vga_n2); the others are the same pairs run the same way, so they are not run and count
as unchanged. It passed: room_vga 8.461 -> 9.391 (+0.93) at 3927 -> 1298 ms a pair, clutter and
room_vga_n2 unchanged (neither upsamples), the mean over the eight sets +0.12; ``w640`` is the default
(``ScaleConfig.no_upsample_width`` 640), and the ``accurate`` preset keeps 1024.

The fourth rule (declared before its draws, seeds 6450001-6450008: ``--draw 4``): the refinements'
filter run at half size (``half``: :attr:`RefineConfig.shrink` 2: the moments and the guide area-averaged,
filtered, brought back bilinearly; about 30 ms a pair off at 640x480, the filter a quarter of the
pixels) joins the default when, against the default, no set's score is more than 0.3 points above and
the mean over the eight sets at most 0.1 above. Exploration on the first draws (spent), default ->
``half``: default family 19.379 -> 19.511 (+0.13, the largest rise), driving 5.200 -> 5.103, the mean
11.915 -> 11.928; two iterations of the filter instead of three (``dt2``) read the same figures
(11.911) but save a third of the filter's time only, not three quarters. It failed on the first set
of its draws: default family 32.879 -> 33.188 (+0.31 > 0.3); the other sets were not run. The
default keeps the full-size filter; ``RefineConfig.shrink`` stays a setting.

The fifth rule (declared before its draws, seeds 6470001-6470008: ``--draw 6``; draw 5's seeds are
adapt's second family's): the refinements' filter with two iterations instead of three (``dt2``:
:attr:`RefineConfig.iterations` 2; a third of the filter's time, about 12 ms a fill at 640x480, two
fills a pair) joins the default when, against the default, no set's score is more than 0.3 points
above and the mean over the eight sets at most 0.1 above. Exploration on the first draws (spent):
the mean 11.915 -> 11.911. It passed: default 22.704 -> 22.712, driving 2.787 -> 2.786, room 4.233 ->
4.229, room_vga 2.391 -> 2.393, driving_kitti 8.018 -> 8.035 (+0.017, the largest rise), clutter
30.601 -> 30.601, room_vga_n2 17.453 -> 17.446, driving_kitti_n2 6.227 -> 6.237; the mean 11.802 ->
11.805. :attr:`RefineConfig.iterations` is 2 in the default (and so in the ``accurate`` preset);
``dt2`` now names the default, ``dt3`` the filter as it was.

Explored after it, on the first draws (spent), not declared: the left-right check replaced by a
left-only occlusion test (a pixel is inconsistent when its match leaves the right view or a pixel to
its right matches at least 0.5, 1 or 2 px further left), so that no mirrored pass runs (a fifth of
the pipeline's processor time): default family 19.378 -> 19.73-19.74, driving 5.202 -> 5.56, room
5.985 -> 6.30-6.32 at every margin, each above the 0.3 a rule allows; the other sets were not run.

The sixth rule (declared before its draws, seeds 6480001-6480008: ``--draw 7``) is about the weights,
not a setting: every cheaper pipeline measured costs more than the card allows because the network
alone is far behind the pipeline, and issue 63's second family showed a way to move it.
The candidate is stage 47: the shipped file fine-tuned by ``lightstereo adapt`` as it ships
(``recipes/adapt.yaml``: 3000 steps at a peak of 2e-4 on 120 pipeline-labelled driving frames of
seed 6460001, 1242x375, a rig 2.3-3.1x KITTI's, with a fifth of each batch from stage 22's synthetic
mix; two thirds of the fine-tuned weights and a third of the shipped ones), stored in fp16
(``export-weights --half``). It replaces the shipped file when, on these draws, (a) the default
pipeline with it (``default+candidate`` against ``default``) scores no set more than 0.3 points
above the shipped file's and the mean over the eight sets not above it, and (b) the network alone
with it (``network+candidate`` against ``network``) scores the mean at least 1.0 point below the
shipped file's and no set more than 1.0 point above. Its figures on the card's sets (network alone)
were seen before this rule (all seven improve: research/lineage.md); those on these draws were not.

    python research/scripts/speed_rules.py --draw 7 --candidate s47.safetensors \\
        --variants default,default+candidate,network,network+candidate --json rule6.json

It failed on (b): the network alone on the noisy 640x480 rooms rose 37.178 -> 41.628 (+4.45). The
rest passed: the pipeline's sets, shipped -> stage 47, default 26.448 -> 26.004, driving 5.198 ->
4.518, room 12.576 -> 12.690, room_vga 5.506 -> 5.708, driving_kitti 8.539 -> 8.506, clutter 29.951
-> 28.735, room_vga_n2 13.020 -> 13.259 (+0.24, the largest rise), driving_kitti_n2 8.758 -> 7.780,
the mean 13.749 -> 13.400; the network alone 38.092 -> 34.418, 7.714 -> 6.467, 22.769 -> 19.560,
11.834 -> 9.292, 10.888 -> 10.261, 39.477 -> 35.503, 37.178 -> 41.628, 11.341 -> 11.735, the mean
22.412 -> 21.108 (-1.30). The shipped file is unchanged.

The seventh rule (declared before its draws, seeds 6490001-6490008: ``--draw 8``), from what the
sixth showed (labels of one clean family taught the network alone to lose noisy frames): stage 48,
the shipped file adapted in the same way (``lightstereo adapt`` as it ships, recipes/adapt.yaml) on
144 frames of six of the card's families at their sizes, fresh seeds, a third of them noisy: 36
rooms at 640x480 (seed 6500001), 24 of them with 2 grey levels of noise (6500002), 30 driving frames
at KITTI's size and geometry (6500003), 18 of them noisy (6500004), 12 with the wider rig (6500005)
and 24 dense-clutter pairs at 640x352 (6500006), written by ``synthetic_folder.py`` with the card's
options for each family and labelled by the default pipeline; stored in fp16. It replaces the
shipped file on the same marks as the sixth rule, (a) and (b), on the eighth draws.

It passed, every set improving in both: the pipeline, shipped -> stage 48, default 22.224 -> 21.056,
driving 5.265 -> 4.897, room 8.477 -> 8.042, room_vga 7.731 -> 7.240, driving_kitti 2.677 -> 2.382,
clutter 27.579 -> 26.247, room_vga_n2 15.880 -> 14.157, driving_kitti_n2 6.283 -> 5.744, the mean
12.015 -> 11.221; the network alone 35.283 -> 32.322, 6.902 -> 6.042, 20.188 -> 17.350, 14.815 ->
14.244, 3.532 -> 2.945, 46.014 -> 41.174, 39.940 -> 37.029, 10.298 -> 7.846, the mean 22.122 ->
19.869 (-2.25). Stage 48 is the shipped file. (Draw 9's seeds, 6500001-6500008, hold stage 48's
training frames: the next rule takes ``--draw 10``.)
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

FRESH = {  # name: (SyntheticStereo options, count, metric)
    "default": (dict(height=256, width=448, max_disp=128, seed=6420001), 8, "bad2"),
    "driving": (dict(height=256, width=448, max_disp=128, layout="driving", seed=6420002), 8, "d1"),
    "room": (dict(height=256, width=448, max_disp=128, layout="room", seed=6420003), 8, "bad2"),
    "room_vga": (dict(height=480, width=640, max_disp=128, layout="room", seed=6420004), 8, "bad2"),
    "driving_kitti": (dict(height=375, width=1242, max_disp=192, layout="driving", road_disp=[55, 80],
                           seed=6420005), 6, "d1"),
    "clutter": (dict(height=352, width=640, max_disp=192, num_objects=[40, 90], far_background=0.2,
                     seed=6420006), 8, "bad3"),
    "room_vga_n2": (dict(height=480, width=640, max_disp=128, layout="room", sensor_noise=2.0, seed=6420007), 8,
                    "bad2"),
    "driving_kitti_n2": (dict(height=375, width=1242, max_disp=192, layout="driving", road_disp=[55, 80],
                              sensor_noise=2.0, seed=6420008), 6, "d1"),
}


def variant(name: str):
    """The default pipeline with the cheap settings named (``+``-joined)."""
    from dataclasses import replace

    from lightstereo.pipeline import PipelineConfig
    from lightstereo.pipeline.scale import ACCURATE_UPSAMPLE_WIDTH

    cfg = PipelineConfig()
    for part in name.split("+"):
        if part in ("default", "candidate"):  # candidate: the same pipeline with --candidate's weights
            continue
        elif part == "network":
            cfg = PipelineConfig.preset("network")
        elif part == "before":
            cfg = cfg.replace(fusion=replace(cfg.fusion, sgbm_margin=None),
                              scaling=replace(cfg.scaling, mirror_max=None))
        elif part == "range":
            cfg = cfg.replace(fusion=replace(cfg.fusion, sgbm_margin=16.0))
        elif part in ("mirror1", "mirror075", "mirror05"):
            factor = {"mirror1": 1.0, "mirror075": 0.75, "mirror05": 0.5}[part]
            cfg = cfg.replace(scaling=replace(cfg.scaling, mirror_max=factor))
        elif part in ("upsample", "accurate"):  # the default before the third rule: the accurate preset
            cfg = cfg.replace(scaling=replace(cfg.scaling, no_upsample_width=ACCURATE_UPSAMPLE_WIDTH))
        elif part == "noup":
            cfg = cfg.replace(scaling=replace(cfg.scaling, max=1.0))
        elif part == "w640":
            cfg = cfg.replace(scaling=replace(cfg.scaling, no_upsample_width=640))
        elif part == "scale1":
            cfg = cfg.replace(scale=1.0)
        elif part == "norefine":
            cfg = cfg.replace(refine="off")
        elif part == "rowsoff":
            cfg = cfg.replace(rows="off")
        elif part in ("dt2", "dt3", "half"):  # the refinements' filter: 2 or 3 iterations, or at half size
            change = dict(iterations=int(part[2])) if part.startswith("dt") else dict(shrink=2)
            cfg = cfg.replace(refinement=replace(cfg.refinement, **change))
        else:
            raise SystemExit(f"unknown setting {part!r}")
    return cfg


def score(metric: str, pred: list[np.ndarray], samples: list[dict]) -> float:
    if metric == "d1":
        bad = total = 0
        for d, s in zip(pred, samples):
            err, gt = np.abs(d - s["disp"])[s["valid"]], s["disp"][s["valid"]]
            bad += int(np.sum((err > 3.0) & (err > 0.05 * gt)))
            total += err.size
        return 100.0 * bad / max(total, 1)
    px = {"bad2": 2.0, "bad3": 3.0}[metric]
    return float(np.mean([100.0 * np.mean(np.abs(d - s["disp"])[s["valid"]] > px) for d, s in zip(pred, samples)]))


def bench(names: list[str], rounds: int) -> dict:
    """Median ms per pair of the network alone and of each variant on the Cones pair resized to 640x480
    and 1242x375, as ``predict`` runs them (its backend: OpenVINO on a CPU), interleaved round by round."""
    from lightstereo import StereoPredictor
    from lightstereo.pipeline_bench import _cones

    predictors = {"network": StereoPredictor(pipeline="network"),
                  **{v: StereoPredictor(pipeline=variant(v)) for v in names}}
    out = {}
    for h, w in ((480, 640), (375, 1242)):
        left, right = _cones(h, w)
        for p in predictors.values():  # each size built and warm
            p(left, right), p(left, right)
        times: dict[str, list] = {k: [] for k in predictors}
        for _ in range(rounds):
            for k, p in predictors.items():
                t0 = time.perf_counter()
                p(left, right)
                times[k].append(1000.0 * (time.perf_counter() - t0))
        ms = {k: float(np.median(v)) for k, v in times.items()}
        out[f"{w}x{h}"] = ms
        print(f"{w}x{h}: " + ", ".join(f"{k} {v:.0f} ms ({v / ms['network']:.1f}x)" for k, v in ms.items()), flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    from lightstereo import StereoPredictor
    from lightstereo.data.synthetic import SyntheticStereo

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variants", default="before,default")
    parser.add_argument("--sets", default=",".join(FRESH))
    parser.add_argument("--draw", type=int, default=1,
                        help="1: seeds 642000k (the first rule's); 2: 643000k; 3: 644000k; 4: 645000k; 6: 647000k; 7: 648000k; 8: 649000k")
    parser.add_argument("--candidate", help="weights for the variants with `candidate` in their name (the shipped file otherwise)")
    parser.add_argument("--backend", default="torch")
    parser.add_argument("--bench", type=int, default=0, metavar="ROUNDS",
                        help="time the variants on Cones at 640x480 and 1242x375 in this many rounds instead")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    names = args.variants.split(",")
    if args.bench:
        report = bench(names, args.bench)
        if args.json:
            Path(args.json).write_text(json.dumps(report, indent=1) + "\n")
        return 0
    weights = {v: args.candidate if "candidate" in v.split("+") else None for v in names}
    if not args.candidate and any("candidate" in v.split("+") for v in names):
        raise SystemExit("a `candidate` variant needs --candidate WEIGHTS")
    predictors = {v: StereoPredictor(backend=args.backend, weights=weights[v], pipeline=variant(v)) for v in names}
    out: dict = {v: {"scores": {}, "ms": {}} for v in names}
    for set_name in args.sets.split(","):
        options, count, metric = FRESH[set_name]
        opts = dict(options)
        opts["seed"] += 10000 * (args.draw - 1)
        h, w = opts.pop("height"), opts.pop("width")
        data = SyntheticStereo(count, h, w, **opts)
        samples = [data[i] for i in range(count)]
        preds: dict[str, list] = {v: [] for v in names}
        times: dict[str, list] = {v: [] for v in names}
        for s in samples:  # the variants interleaved per pair, so that the machine's load is shared
            for v, p in predictors.items():
                t0 = time.perf_counter()
                preds[v].append(p(s["left"], s["right"]).disparity)
                times[v].append(1000.0 * (time.perf_counter() - t0))
        for v in names:
            out[v]["scores"][set_name] = score(metric, preds[v], samples)
            out[v]["ms"][set_name] = float(np.median(times[v]))
        print(f"{set_name:17s} " + "  ".join(f"{v} {out[v]['scores'][set_name]:7.3f} ({out[v]['ms'][set_name]:5.0f} ms)"
                                             for v in names), flush=True)
    for v in names:
        out[v]["mean"] = float(np.mean(list(out[v]["scores"].values())))
    print("mean              " + "  ".join(f"{v} {out[v]['mean']:7.3f}" for v in names))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
