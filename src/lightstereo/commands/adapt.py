"""``lightstereo adapt``: fine-tune the network on your camera's pairs, labelled by the default pipeline.

Records of a fixed rig (two folders or globs of images matched by name, two videos, or side-by-side
frames with --sbs; raw frames rectified with --calib stereo.yaml) are labelled once by the pipeline
``predict`` runs, keeping only the pixels it is sure of (left-right consistent and confident); the
network is then fine-tuned on those labels (recipes/adapt.yaml), and the network alone runs live with
the weights written (``video --weights OUT --network-only``).

The work folder (--work, default OUT without its suffix + ``.adapt``) keeps the pairs, their labels
and the run, so that running the command again labels nothing twice and continues a stopped run
(Ctrl-C or SIGTERM: the current step is finished and checkpointed). A share of the pairs, spread
evenly by name, is held out: the network alone is scored on it against the labels before and after.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .predict import add_model_arguments

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = __doc__.split("\n\n", 1)[1].replace("``", "")
    parser.add_argument("left", metavar="LEFT", help="left images (folder or glob, quote it) or video; with --sbs the "
                        "side-by-side video, folder or glob")
    parser.add_argument("right", metavar="RIGHT", nargs="?", default=None,
                        help="right images or video, matched to LEFT by name (not with --sbs)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.safetensors", help="the adapted weights")
    parser.add_argument("--sbs", action="store_true", help="LEFT holds side-by-side frames (left view in the left half)")
    parser.add_argument("--calib", default=None, metavar="YAML",
                        help="stereo.yaml from lightstereo calibrate: the frames are raw, rectified first")
    parser.add_argument("--every", type=int, default=1, metavar="N",
                        help="take every N-th pair or frame (neighbouring video frames are nearly the same picture)")
    parser.add_argument("--steps", type=int, default=None, help="fine-tuning steps (default: the recipe's, 3000)")
    parser.add_argument("--held-out", type=float, default=None, metavar="SHARE",
                        help="share of the pairs held out to score on, spread evenly by name (default 0.1)")
    parser.add_argument("--blend", type=float, default=None, metavar="SHARE",
                        help="the weights written: this share of the fine-tuned ones, the rest those it started "
                             "from, which keeps what the network knew elsewhere (1: the fine-tuned weights as they "
                             "are; default 2/3)")
    parser.add_argument("--work", default=None, metavar="DIR", help="work folder (default: OUT's name + .adapt)")
    parser.add_argument("--config", default=None, metavar="RECIPE", help="recipe YAML (default: recipes/adapt.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a recipe entry, as in train (e.g. --set train.lr=2e-5); repeatable")
    add_model_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def _checked(args: argparse.Namespace):
    from ..adapt import DEFAULT_HELD_OUT, RECIPE, WorkFolder
    from ..cli import CLIError
    from ..train import load_recipe, parse_override

    out = Path(args.output)
    if out.suffix != ".safetensors":
        raise CLIError(f"-o {out}: the weights file must end in .safetensors")
    if out.is_dir():
        raise CLIError(f"-o {out} is a folder; give the weights file's name")
    if args.sbs and args.right is not None:
        raise CLIError("give RIGHT or --sbs, not both")
    if not args.sbs and args.right is None:
        raise CLIError("the right view is missing: give RIGHT (images or a video), or --sbs for side-by-side frames")
    if args.every < 1:
        raise CLIError(f"--every must be at least 1, got {args.every}")
    if args.steps is not None and args.steps < 1:
        raise CLIError(f"--steps must be at least 1, got {args.steps}")
    if args.blend is not None and not 0.0 < args.blend <= 1.0:
        raise CLIError(f"--blend must be a share in (0, 1], got {args.blend}")
    held_out = DEFAULT_HELD_OUT if args.held_out is None else args.held_out
    if not 0.0 < held_out < 1.0:
        raise CLIError(f"--held-out must be a share between 0 and 1, got {held_out}")
    if args.left.startswith("camera:"):
        raise CLIError("adapt needs recorded frames (a video, folder or glob), not a live camera: record first")
    recipe = load_recipe(args.config or RECIPE)
    overrides = [parse_override(item) for item in args.overrides]
    work = WorkFolder(args.work if args.work else out.with_suffix(".adapt"))
    return out, held_out, recipe, overrides, work


def _calibration(path: str | None):
    if path is None:
        return None
    from .rectify import load_rectifying_calibration

    return load_rectifying_calibration(path)


def _is_images(spec: str) -> bool:
    import glob

    from ..pairs import IMAGE_SUFFIXES

    path = Path(spec)
    return glob.has_magic(spec) or path.is_dir() or path.suffix.lower() in IMAGE_SUFFIXES


def _frames(args: argparse.Namespace):
    """The raw pairs as ``(name, left, right)``, how many (None: a video's unknown count), and what closes
    the source."""
    from ..adapt import image_frames, stream_frames
    from ..data.io import read_image
    from ..pairs import expand_images, match_pairs
    from ..video import open_stream, split_side_by_side

    if args.sbs and _is_images(args.left):
        files = expand_images(args.left, "side-by-side")[1][::args.every]
        return ((f.stem, *split_side_by_side(read_image(f))) for f in files), len(files), lambda: None
    if not args.sbs and _is_images(args.left) and _is_images(args.right):
        pairs = match_pairs(args.left, args.right)
        return image_frames(pairs, args.every), len(pairs[::args.every]), lambda: None
    stream = open_stream(args.left, args.right, args.sbs)
    count = None if stream.count is None else len(range(0, stream.count, args.every))
    return stream_frames(stream, args.every), count, stream.close


def _rectified(frames, calib):
    """The pairs rectified with ``calib`` (None: as they are), each raw pair first checked for its size."""
    from ..cli import CLIError

    rectify = calib.rectifier() if calib is not None else None
    for name, left, right in frames:
        if rectify is not None:
            for view in (left, right):
                if (view.shape[1], view.shape[0]) != (calib.width, calib.height):
                    raise CLIError(f"the calibration is for {calib.width}x{calib.height} images but pair {name} "
                                   f"is {view.shape[1]}x{view.shape[0]}")
            left, right = rectify(left, right)
        yield name, left, right


def _line(before: dict, after: dict | None = None) -> str:
    def fmt(m: dict) -> str:
        return f"bad-3 {m['bad3']:.2f} %, EPE {m['epe']:.3f} px" if m["pixels"] else "no labelled pixel"

    text = f"the network alone on {before['pairs']} held-out pair(s), {before['pixels']} labelled pixels: {fmt(before)}"
    return text if after is None else f"{text} before, {fmt(after)} after"


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..adapt import (DEFAULT_BLEND, adapt_config, blend_weights, label_pairs, label_predictor, run_folder,
                         score_network)
    from ..cli import CLIError
    from ..models import create_model, load_model, save_checkpoint
    from ..train import TrainingError, train
    from ..train.signals import StopFlag

    out, held_out, recipe, overrides, work = _checked(args)
    calib = _calibration(args.calib)
    # The recipe and --set are checked now, not after the labelling (the crop is fitted to the frames later).
    adapt_config(recipe, overrides, work=work, held_out=held_out, size=(4096, 4096), steps=args.steps)
    frames, count, close_source = _frames(args)
    predictor = label_predictor(args.model, args.weights, args.device, args.backend, args.precision, args.max_disp)
    print(f"labelling with the default pipeline ({predictor.pipeline.describe()}; backend {args.backend}), each pair "
          f"and its mirror, into "
          f"{work.pairs}", flush=True)
    bar = tqdm(total=count, unit="pair", desc="labels", dynamic_ncols=True, disable=True if args.no_progress else None)
    stop = StopFlag()
    stop.install()
    try:
        def progress(labelled: int, reused: int) -> None:
            bar.update(1)
            bar.set_postfix(new=labelled, cached=reused)

        summary = label_pairs(_rectified(frames, calib), work, predictor, progress, lambda: stop.requested)
    finally:
        stop.restore()
        bar.close()
        close_source()
    if summary.stopped:
        print(f"stopped by {stop.signal_name} after {len(summary.names)} pair(s); the labels written are kept: "
              f"run the same command again to continue")
        return 0
    if len(summary.names) < 2:
        raise CLIError(f"adapt needs at least 2 pairs (one to learn from, one held out), got {len(summary.names)}")
    share = sum(summary.shares) / len(summary.shares)
    print(f"{len(summary.names)} pair(s) of at least {summary.size[1]}x{summary.size[0]}: {summary.labelled} "
          f"labelled, {summary.reused} from the cache" + (f", {summary.removed} earlier one(s) removed" if summary.removed
                                                           else "") + f"; {100 * share:.1f} % of the pixels labelled")
    del predictor
    cfg = adapt_config(recipe, overrides, work=work, held_out=held_out, size=summary.size, weights=args.weights,
                       model=args.model if args.model != "lightstereo_s" else None,
                       max_disp=args.max_disp if args.max_disp != 192 else None, steps=args.steps,
                       device=None if args.device == "auto" else args.device)
    start = cfg["model"]["weights"]
    start_model = create_model(cfg["model"]["name"], weights=start, max_disp=int(cfg["model"]["max_disp"]))
    before = score_network(start_model, work, held_out)  # and blended with below
    print(_line(before), flush=True)
    run_dir = run_folder(work, cfg)
    try:
        result = train(cfg, run_dir, resume="auto", progress=not args.no_progress,
                       continue_with="run the same adapt command again to continue")
    except TrainingError as exc:
        raise CLIError(str(exc)) from exc
    if not result.finished:
        return 0
    adapted = load_model(run_dir / "model.safetensors")
    blend = DEFAULT_BLEND if args.blend is None else args.blend
    if blend < 1.0:
        adapted = blend_weights(adapted, start_model, blend)
    # Where the file came from, in its safetensors metadata beside the network's config.
    save_checkpoint(adapted, out, metadata={"adapted_from": str(start), "adapt_pairs": str(len(summary.names)),
                                            "adapt_steps": str(result.step), "adapt_blend": f"{blend:g}"})
    after = score_network(adapted, work, held_out)
    print(_line(before, after))
    blended = "" if blend == 1.0 else f", {blend:.3g} of the fine-tuned weights and {1 - blend:.3g} of the start's"
    print(f"wrote {out} ({result.step} steps from {start}{blended}; run {run_dir})")
    calib_arg = f" --calib {args.calib}" if args.calib else ""
    source = "camera:0 --sbs" if args.sbs else f"'{args.left}' '{args.right}'"
    print(f"run it live, the network alone (a camera:N, video or frames as SOURCE):\n"
          f"  lightstereo video {source}{calib_arg} --weights {out} --network-only -o live/")
    return 0
