#!/usr/bin/env python
"""Score one weights file (or SGBM) on the validation sets of recipes/lightstereo_s_synthetic_mixed.yaml.

Runs ``lightstereo eval`` once per set and prints each set's figure and the rule's score (their mean)::

    python research/scripts/score_synthetic_families.py --weights runs/s_synth_mixed/c2.safetensors
    python research/scripts/score_synthetic_families.py --method sgbm
    python research/scripts/score_synthetic_families.py --weights FILE --synthetic-scale auto   # for reporting

Sets (all pixels with ground truth, 256 x 448 renders with disparities up to 128 px, 8 pairs each):

* ``default``: the default family, seed 1000003 (the usual validation set's first 8 pairs), bad-2 %;
* ``driving``: the driving family, seed 2800001, D1-all % (KITTI's: error > 3 px and > 5 % of the
  ground truth, pooled over pixels);
* ``room``: the room family, seed 2800002, bad-2 %;
* ``motorcycle``: the Middlebury 2014 Motorcycle pair that scikit-image ships (quarter size, written by
  scripts/motorcycle_pair.py into ``--motorcycle-root`` when missing), bad-2 %.

Sets of the second stage (recipes/lightstereo_s_synthetic_fullscale.yaml), disparities up to 191 px:

* ``driving_full``: whole 375 x 1242 driving frames (KITTI's size and disparity scale), seed 2800021,
  6 pairs, D1-all % pooled;
* ``clutter``: the default family at 352 x 640 with 40-90 objects, seed 2800022, 6 pairs, bad-3 % (its
  EPE is printed too).

Set of the fourth stage (research/recipes/lightstereo_s_synthetic_kitti.yaml):

* ``driving_kitti``: whole 375 x 1242 driving frames with KITTI's geometry (bottom row at 55-80 px
  instead of 150-200: the rig of KITTI's calibration), seed 2800025, 6 pairs, D1-all % pooled.
* ``driving_kitti_24``: the same geometry, seed 2800027, 24 pairs. Six frames are too few to rank
  files by one point (two of the six above carry most of their errors; six of another seed score
  half as many), so this larger set is for the rules of later stages. No choice so far used it.

Larger sets for the rules from stage 29 on (research/recipes/lightstereo_s_synthetic_rooms.yaml):

* ``room_32``: the room family as ``room``, seed 2800042, 32 pairs, bad-2 %;
* ``clutter_18``: as ``clutter``, seed 2800043, 18 pairs, bad-3 % (EPE printed);
* ``room_vga``: the room family at 640 x 480 (a cheap grey-level or colour camera's size), max_disp 128,
  seed 2800044, 16 pairs, bad-2 %, always at ``--scale auto`` (how a user runs such frames).

Sets of the rule of stage 30 (research/recipes/lightstereo_s_synthetic_vjitter.yaml), the same frames with the
right view moved down by 1 px (``right_dy=1.0``: a rig whose rectification is off by a pixel):

* ``room_vga_dy1``: ``room_vga`` so misaligned, at ``--scale auto`` (where it becomes 2 px when upsampled 2x);
* ``driving_kitti_24_dy1``: ``driving_kitti_24`` so misaligned.

Sets of the rule on fusing ``auto``'s two passes (research/lineage.md), always at ``--scale auto``
(its candidates' ``--auto-fuse`` was removed after the choice, with the fusion):

* ``room_vga_2``: as ``room_vga``, seed 2800045, 16 pairs, bad-2 %;
* ``default_16``: the default family as ``default``, seed 2800046, 16 pairs, bad-2 %.

Sets of the rule of stage 36 (research/recipes/lightstereo_s_synthetic_noise.yaml), the same frames with a
sensor's noise, 2 grey levels per pixel common to the three channels (``sensor_noise=2.0``):

* ``room_vga_n2``: ``room_vga`` so, at ``--scale auto``;
* ``driving_kitti_24_n2``: ``driving_kitti_24`` so.

Set of the rule on a JPEG-robust noise gate (research/lineage.md), the noisy rooms as a
camera's MJPEG stream delivers them (``jpeg_quality=85`` after the noise):

* ``room_vga_n2_jpeg85``: ``room_vga_n2`` so, at ``--scale auto``.

Sets of the rule on the gate between the views for JPEG'd frames (research/lineage.md, "A
lower gate between the views"), at ``--scale auto``:

* ``room_vga_n1_jpeg85``: ``room_vga`` with 1 grey level of noise, through JPEG at quality 85;
* ``room_vga_jpeg85``: ``room_vga`` through JPEG at quality 85, no noise (what the gate must leave alone).

For reporting (no rule has used them): ``room_vga_torcs`` (seed 2800047, at ``auto``) and
``driving_kitti_24_torcs`` (seed 2800048), ``room_vga`` and ``driving_kitti_24`` painted only with the
788 TORCS textures of ``data/textures_torcs`` (made as the comment at their definition shows).

``--fixed-scale 1`` runs those at scale 1 instead (the model card's scale-1 cells of the 640x480 rooms).

``--seed-offset N`` draws every synthetic set again with its seed plus N: the third fusion rule's
sets (research/lineage.md, "A third fusion model") are the twelve synthetic sets of the
second one at ``--seed-offset 300000``.

The default sets are the first stage's (``default,driving,room,motorcycle``); ``--sets`` picks others.

The network runs alone (``lightstereo eval``'s default, the stages' rules), at each set's scale as above;
``--pipeline`` scores the default pipeline that ``lightstereo predict`` runs (``eval --pipeline``: rows
fix, denoise auto, refine lr, fuse auto, and ``--synthetic-scale`` auto unless given), and ``--rows``,
``--denoise``, ``--refine`` and ``--fuse`` change one stage of either. Every stage is passed to ``eval``
explicitly, so a figure does not move with ``eval``'s defaults; ``eval``'s label of what it ran (the
weights, and the stages with ``fuse auto`` resolved to ``planes`` or ``off``) is printed once per pipeline
and written per set in the JSON's ``methods``. The modes ``--refine on`` and ``--fuse
sgbm|seed|hybrid``, which earlier rules ran, were removed from the library; their figures stay in
research/lineage.md.

The Cones pair is deliberately absent: it is a test, never a criterion.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]  # paths below are the repository's, wherever this runs from
SYNTHETIC_SIZE = ["--data-option", "height=256", "--data-option", "width=448", "--data-option", "max_disp=128"]
SYNTHETIC = [*SYNTHETIC_SIZE, "--max-samples", "8"]
SETS = {
    # name: (dataset arguments, protocol arguments, metric)
    "default": (["--dataset", "synthetic", "--data-option", "seed=1000003", *SYNTHETIC], [], "bad2"),
    "driving": (["--dataset", "synthetic", "--data-option", "seed=2800001", "--data-option", "layout=driving",
                 "--data-option", "num_samples=8", *SYNTHETIC], ["--protocol", "kitti2015"], "d1"),
    "room": (["--dataset", "synthetic", "--data-option", "seed=2800002", "--data-option", "layout=room",
              "--data-option", "num_samples=8", *SYNTHETIC], [], "bad2"),
    "motorcycle": (["--dataset", "middlebury2014", "--data-option", "resolution=Q"], [], "bad2"),
    "driving_full": (["--dataset", "synthetic", "--data-option", "seed=2800021", "--data-option", "layout=driving",
                      "--data-option", "num_samples=6", "--data-option", "height=375", "--data-option", "width=1242",
                      "--data-option", "max_disp=192", "--max-samples", "6"], ["--protocol", "kitti2015"], "d1"),
    "driving_kitti": (["--dataset", "synthetic", "--data-option", "seed=2800025", "--data-option", "layout=driving",
                       "--data-option", "road_disp=[55, 80]", "--data-option", "num_samples=6",
                       "--data-option", "height=375", "--data-option", "width=1242", "--data-option", "max_disp=192",
                       "--max-samples", "6"], ["--protocol", "kitti2015"], "d1"),
    "driving_kitti_24": (["--dataset", "synthetic", "--data-option", "seed=2800027", "--data-option", "layout=driving",
                          "--data-option", "road_disp=[55, 80]", "--data-option", "num_samples=24",
                          "--data-option", "height=375", "--data-option", "width=1242", "--data-option", "max_disp=192",
                          "--max-samples", "24"], ["--protocol", "kitti2015"], "d1"),
    "clutter": (["--dataset", "synthetic", "--data-option", "seed=2800022", "--data-option", "num_samples=6",
                 "--data-option", "height=352", "--data-option", "width=640", "--data-option", "max_disp=192",
                 "--data-option", "num_objects=[40, 90]", "--data-option", "far_background=0.2",
                 "--max-samples", "6"], [], "bad3"),
    "room_32": (["--dataset", "synthetic", "--data-option", "seed=2800042", "--data-option", "layout=room",
                 "--data-option", "num_samples=32", *SYNTHETIC_SIZE, "--max-samples", "32"], [], "bad2"),
    "clutter_18": (["--dataset", "synthetic", "--data-option", "seed=2800043", "--data-option", "num_samples=18",
                    "--data-option", "height=352", "--data-option", "width=640", "--data-option", "max_disp=192",
                    "--data-option", "num_objects=[40, 90]", "--data-option", "far_background=0.2",
                    "--max-samples", "18"], [], "bad3"),
    "room_vga": (["--dataset", "synthetic", "--data-option", "seed=2800044", "--data-option", "layout=room",
                  "--data-option", "num_samples=16", "--data-option", "height=480", "--data-option", "width=640",
                  "--data-option", "max_disp=128", "--max-samples", "16"], [], "bad2"),
    # A set of the rule on fusing auto's two passes (research/lineage.md), always at auto; room_vga_2 below.
    "default_16": (["--dataset", "synthetic", "--data-option", "seed=2800046", "--data-option", "num_samples=16",
                    *SYNTHETIC_SIZE, "--max-samples", "16"], [], "bad2"),
}
SETS["room_vga_2"] = ([a.replace("seed=2800044", "seed=2800045") for a in SETS["room_vga"][0]], [], "bad2")
# The same frames with the right view 1 px lower, as a rig whose rectification is off by a pixel.
SETS["room_vga_dy1"] = ([*SETS["room_vga"][0], "--data-option", "right_dy=1.0"], [], "bad2")
SETS["driving_kitti_24_dy1"] = ([*SETS["driving_kitti_24"][0], "--data-option", "right_dy=1.0"],
                                ["--protocol", "kitti2015"], "d1")
# The same frames as a camera sees them, with 2 grey levels of sensor noise (stage 36's rule).
SETS["room_vga_n2"] = ([*SETS["room_vga"][0], "--data-option", "sensor_noise=2.0"], [], "bad2")
SETS["room_vga_n2_jpeg85"] = ([*SETS["room_vga_n2"][0], "--data-option", "jpeg_quality=85"], [], "bad2")
SETS["room_vga_n1_jpeg85"] = ([*SETS["room_vga"][0], "--data-option", "sensor_noise=1.0", "--data-option",
                               "jpeg_quality=85"], [], "bad2")
SETS["room_vga_jpeg85"] = ([*SETS["room_vga"][0], "--data-option", "jpeg_quality=85"], [], "bad2")
SETS["driving_kitti_24_n2"] = ([*SETS["driving_kitti_24"][0], "--data-option", "sensor_noise=2.0"],
                               ["--protocol", "kitti2015"], "d1")
# The same kinds of frames painted only with photographs that stage 32's file never saw (TORCS's race
# track textures): how real surfaces it has not met come out. The folder, with torcs-data unpacked as
# research/recipes/lightstereo_s_synthetic_textures.yaml's header shows:
#   python scripts/prepare_textures.py /tmp/torcs/usr/share/games/torcs/tracks data/textures_torcs  # 788
TORCS = ["--data-option", f"photo_dir={REPO / 'data' / 'textures_torcs'}", "--data-option", "photo_share=1.0"]
SETS["room_vga_torcs"] = ([a.replace("seed=2800044", "seed=2800047") for a in SETS["room_vga"][0]] + TORCS,
                          [], "bad2")
SETS["driving_kitti_24_torcs"] = ([a.replace("seed=2800027", "seed=2800048") for a in SETS["driving_kitti_24"][0]]
                                  + TORCS, ["--protocol", "kitti2015"], "d1")
# Sets always run at one scale, whatever --synthetic-scale says: a 640 x 480 camera's frames are run the
# way a user runs them, at the default scale (``auto`` upsamples most of them up to 2x).
FIXED_SCALE = {"room_vga": "auto", "room_vga_dy1": "auto", "room_vga_2": "auto", "default_16": "auto",
               "room_vga_torcs": "auto", "room_vga_n2": "auto", "room_vga_n2_jpeg85": "auto",
               "room_vga_n1_jpeg85": "auto", "room_vga_jpeg85": "auto"}
FIRST_STAGE = ("default", "driving", "room", "motorcycle")


def run_eval(args: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "eval.json"
        cmd = [sys.executable, "-m", "lightstereo", "eval", *args, "--json", str(out), "--no-progress"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"eval failed ({' '.join(cmd)}): {proc.stderr.strip().splitlines()[-1:]}")
        return json.loads(out.read_text())


STAGE_OPTIONS = ("rows", "refine", "denoise", "fuse")  # passed to eval as given, or as the base pipeline has them


def stages(args: argparse.Namespace) -> dict[str, str]:
    """The stage options given to ``eval``: each as given, else as the base (``--preset``, or the network
    alone, or with ``--pipeline`` the default pipeline) has it."""
    from lightstereo.pipeline import PipelineConfig

    base = PipelineConfig.preset(args.preset or ("default" if args.pipeline else "network"))
    return {k: getattr(args, k) or str(getattr(base, k)) for k in STAGE_OPTIONS}


def main(argv: list[str] | None = None) -> int:
    from lightstereo.pipeline.settings import FUSE_MODES, PRESETS, REFINE_MODES, ROW_MODES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument("--weights", help="weights file or tag")
    who.add_argument("--method", help="another method, e.g. sgbm")
    parser.add_argument("--sets", default=",".join(FIRST_STAGE), help="comma-separated, of " + ", ".join(SETS))
    parser.add_argument("--synthetic-scale", default=None,
                        help="--scale of the synthetic sets (rule: 1; the default: 1, or auto with --pipeline)")
    parser.add_argument("--motorcycle-scale", default="auto", help="--scale of Motorcycle (rule: auto)")
    parser.add_argument("--fixed-scale", default=None,
                        help="--scale of the sets that always run at one scale whatever --synthetic-scale says "
                             "(the 640x480 rooms and default_16: auto unless given; 1 for the model card's "
                             "scale-1 cells of the rooms)")
    parser.add_argument("--motorcycle-root", default=str(REPO / "data" / "motorcycle"))
    parser.add_argument("--pipeline", action="store_true",
                        help="score the default pipeline that lightstereo predict runs (lightstereo eval --pipeline) "
                             "instead of the network alone (the stages' rules)")
    parser.add_argument("--preset", choices=PRESETS, default=None,
                        help="the base the stage options start from (lightstereo eval --preset): e.g. accurate with "
                             "--rows off --denoise off --refine off --fuse off for the network alone at its auto scale")
    parser.add_argument("--rows", choices=ROW_MODES, default=None,
                        help="the network's rows mode (lightstereo eval --rows; default: the base's, off for the "
                             "network alone, as the stages' rules ran)")
    parser.add_argument("--refine", choices=REFINE_MODES, default=None,
                        help="the network's refinement (lightstereo eval --refine; default: the base's, off for the "
                             "network alone)")
    parser.add_argument("--denoise", choices=("off", "auto"), default=None,
                        help="the network's denoising of noisy plain pairs (lightstereo eval --denoise; default: the "
                             "base's, off for the network alone)")
    parser.add_argument("--fuse", choices=FUSE_MODES, default=None,
                        help="the network's fusion with SGBM (lightstereo eval --fuse; default: the base's, off for "
                             "the network alone)")
    parser.add_argument("--seed-offset", type=int, default=0,
                        help="add this to every synthetic set's seed: fresh draws of the same sets (a later "
                             "rule's; 0: the sets as above)")
    parser.add_argument("--json", help="write the figures to this file")
    args = parser.parse_args(argv)
    if args.method and (args.pipeline or args.preset or any(getattr(args, k) is not None for k in STAGE_OPTIONS)):
        parser.error("--pipeline, --preset, --rows, --refine, --denoise and --fuse apply to the network, not to --method")
    if args.synthetic_scale is None:
        args.synthetic_scale = "auto" if args.pipeline else "1"
    stage = stages(args)
    names = [s for s in args.sets.split(",") if s]
    unknown = [s for s in names if s not in SETS]
    if unknown:
        parser.error(f"unknown set {unknown[0]!r} (known: {', '.join(SETS)})")
    if "motorcycle" in names and not (Path(args.motorcycle_root) / "trainingQ" / "Motorcycle").is_dir():
        proc = subprocess.run([sys.executable, str(REPO / "scripts" / "motorcycle_pair.py"), args.motorcycle_root],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"error: could not write the Motorcycle pair into {args.motorcycle_root}: "
                             f"{(proc.stderr.strip().splitlines() or ['no message'])[-1]}")
    figures: dict[str, float] = {}
    reported: dict[str, float] = {}  # printed and written, not scored
    methods: dict[str, str] = {}  # eval's label of what it ran: the weights and the stages, fuse auto resolved
    for name in names:
        data, protocol, metric = SETS[name]
        if name == "motorcycle":
            data = [*data, "--root", args.motorcycle_root]
        elif args.seed_offset:
            data = [f"seed={int(a[5:]) + args.seed_offset}" if a.startswith("seed=") else a for a in data]
        who_args = ["--weights", args.weights] if args.weights else ["--method", args.method]
        if args.method == "sgbm":
            # SGBM searches the set's own range (its renders' max_disp; Motorcycle's disparities end near 60 px).
            ranges = [a.split("=", 1)[1] for a in data if a.startswith("max_disp=")]
            who_args += ["--max-disp", "64" if name == "motorcycle" else ranges[-1]]
        else:
            scale = args.motorcycle_scale if name == "motorcycle" else (
                (args.fixed_scale or FIXED_SCALE[name]) if name in FIXED_SCALE else args.synthetic_scale)
            who_args += [*(["--pipeline"] if args.pipeline else []), *(["--preset", args.preset] if args.preset else []),
                         "--scale", scale,
                         *(a for k in STAGE_OPTIONS for a in (f"--{k}", stage[k]))]
        result = run_eval([*data, *protocol, *who_args])
        label = str(result.get("method", ""))
        if label and label not in methods.values():  # once per pipeline: e.g. what fuse auto became
            print(f"method: {label}", flush=True)
        methods[name] = label
        region = result["regions"]["all"]["pooled" if metric == "d1" else "per_image_mean"]
        figures[name] = float(region[metric])
        extra = ""
        if "epe" in region:  # reported, never scored (the card's EPE cells)
            reported[f"{name}_epe"] = float(region["epe"])
            extra = f"   (epe {region['epe']:.3f} px)"
        print(f"{name:12s} {metric:5s} {figures[name]:7.3f} %{extra}", flush=True)
    score = sum(figures.values()) / len(figures)
    print(f"score (mean of {len(figures)}) {score:.3f}")
    if args.json:
        record = {"who": args.weights or args.method, "figures": figures, "reported": reported, "score": score,
                  "synthetic_scale": args.synthetic_scale, "motorcycle_scale": args.motorcycle_scale,
                  "fixed_scale": args.fixed_scale or "auto",
                  "pipeline": args.preset or ("default" if args.pipeline else "network"), **stage, "seed_offset": args.seed_offset,
                  "methods": methods}
        Path(args.json).write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
