"""``lightstereo predict``: disparity, confidence, depth and point clouds for your rectified pairs.

For each pair, with ``stem`` the left file's stem (its path relative to the LEFT root joined with
``_`` when stems repeat), the output directory receives:

- ``{stem}_disp.pfm``: float32 disparity in pixels, ``inf`` where invalid (Middlebury's convention);
- ``{stem}_disp.png``: uint16 ``round(256 * d)``, 0 = invalid (KITTI's encoding);
- ``{stem}_color.png``: colourised disparity (Turbo, far = blue); the range is printed and stored in
  the PNG's ``disparity_range`` text chunk;
- ``{stem}_conf.png``: 8-bit grey confidence x 255;
- with calibration: ``{stem}_depth.pfm`` (float32, unit of the baseline, ``inf`` = no depth) and,
  with ``--ply``, ``{stem}.ply`` (coloured points in the left camera frame: X right, Y down, Z forward).

With ``--calib stereo.yaml`` (from ``lightstereo calibrate``) the pairs are raw camera frames: each is
undistorted and rectified first, and every output is in the rectified left camera (focal length
``P1[0,0]``, baseline ``|T|``).

Everything that can be checked (files, sizes, calibration, model, weights, device, memory) is checked
before the first file is written; every file is written atomically.
"""
from __future__ import annotations

import argparse
import sys
import time
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that pick the network and where it runs (shared with ``demo``, ``video`` and ``eval``)."""
    parser.add_argument("--model", default="lightstereo_s", help="variant: lightstereo_s|m|l|h (default: %(default)s)")
    parser.add_argument("--weights", default=None, metavar="PATH_OR_TAG",
                        help="checkpoint file or weights tag (default: the weights shipped for the model)")
    parser.add_argument("--device", default="auto", help="auto, cpu, cuda, cuda:N (default: %(default)s)")
    parser.add_argument("--max-disp", type=int, default=192, help="disparity range in pixels, multiple of 4")
    parser.add_argument("--backend", default="auto",
                        help="auto (the fastest installed for the device), torch, torch-compile, onnxruntime, "
                             "openvino (default: %(default)s)")
    parser.add_argument("--precision", default=None, choices=("fp32", "bf16", "fp16", "int8"),
                        help="the backend's arithmetic: fp32, bf16, fp16 or int8 (OpenVINO, quantised on synthetic "
                             "pairs at first use); default: the backend's own (auto: OpenVINO bf16 on CPUs with "
                             "native bf16, else fp32)")


def add_pipeline_arguments(parser: argparse.ArgumentParser, base: str = "default") -> None:
    """The stages around the network (shared with ``demo``, ``video`` and ``eval``), each defaulting to the
    ``base`` preset's (``eval``'s is the network alone): see :class:`lightstereo.pipeline.PipelineConfig`."""
    from ..pipeline import PRESETS, PipelineConfig

    d = PipelineConfig.preset(base)
    g = parser.add_argument_group("pipeline (docs/pipeline.md)")
    g.add_argument("--preset", choices=PRESETS, default=None,
                   help=f"the stages' settings the options below start from: default (what predict runs), "
                        f"accurate (the default, with pairs 640-1023 px wide upsampled by auto too: a second "
                        f"pass at up to 4x the pixels on such a pair), network (the network alone) "
                        f"(default: {base})")
    if base == "default":
        g.add_argument("--network-only", action="store_true",
                       help="the network alone, at the pair's own size: the same as --preset network, or "
                            "--rows off --denoise off --scale 1 --refine off --fuse off")
    g.add_argument("--rows", choices=("fix", "check", "off"), default=None,
                   help=f"fix: measure how far the right view's rows are off the left's (tracked corners) and move "
                        f"it back when that is clear of the estimate's noise and the views match better moved; "
                        f"check: measure and warn from 0.5 px on; off: neither (default: {d.rows})")
    g.add_argument("--denoise", type=_denoise_argument, default=None, metavar="auto|off|LEVEL",
                   help=f"auto: a pair that reads as sensor noise over plain surface has both views smoothed "
                        f"within their edges before the network; LEVEL: the camera's noise in grey levels, every "
                        f"pair smoothed for it; off: the views as given (default: {d.denoise})")
    g.add_argument("--scale", default=None, metavar="FACTOR|auto",
                   help=f"resize each pair by FACTOR for the network (disparities come back at the input size); "
                        f"auto decides from a first pass at the input size: small disparities upsampled on pairs "
                        f"under {d.scaling.no_upsample_width or 'any'} px wide (not noisy plain frames), a full "
                        f"range shrunk; 1: the pair as given (default: {d.scale})")
    g.add_argument("--refine", choices=("lr", "off"), default=None,
                   help=f"lr: pixels the network is unsure of, or that fail a left-right check (a mirrored "
                        f"pass), take the plane of their surface's sure pixels; off: the network's answer "
                        f"(default: {d.refine})")
    g.add_argument("--fuse", choices=("auto", "planes", "off"), default=None,
                   help=f"planes: OpenCV's semi-global matching where a model of both answers trusts it more, "
                        f"and each region between the left image's edges set to the plane of its answers; auto: "
                        f"planes with the shipped weights, whose errors the model was fitted to, and those adapt "
                        f"fine-tuned from them, off with others; "
                        f"off: the network's (default: {d.fuse})")


def pipeline_from_args(args: argparse.Namespace, base: str = "default"):
    """The :class:`~lightstereo.pipeline.PipelineConfig` the options ask for: ``--preset`` (the network
    alone with ``--network-only``; the ``base`` preset when neither is given) with each stage option given."""
    from ..cli import CLIError
    from ..pipeline import PipelineConfig

    preset = getattr(args, "preset", None)
    if getattr(args, "network_only", False):
        if preset not in (None, "network"):
            raise CLIError(f"--network-only is the network preset: give it or --preset {preset}, not both")
        preset = "network"
    config = PipelineConfig.preset(preset or base)
    changes = {k: getattr(args, k) for k in ("rows", "denoise", "scale", "refine", "fuse")
               if getattr(args, k, None) is not None}
    if getattr(args, "lr_check", False):
        changes["lr_check"] = True
    for name, value in changes.items():  # one at a time, so that the error names its option
        try:
            config = config.replace(**{name: value})
        except ValueError as exc:
            raise CLIError(f"--{name.replace('_', '-')}: {exc}") from None
    return config


def _denoise_argument(text: str):
    from ..pipeline.denoise import parse_denoise

    try:
        return parse_denoise(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = __doc__.split("\n\n", 1)[1].replace("``", "")
    parser.add_argument("left", metavar="LEFT", help="left image, a folder of left images, or a glob (quote it)")
    parser.add_argument("right", metavar="RIGHT", help="right image, folder or glob, matched to LEFT by name")
    parser.add_argument("-o", "--output", default="predictions", metavar="OUT_DIR",
                        help="output folder (default: ./predictions)")
    add_model_arguments(parser)
    add_pipeline_arguments(parser)
    parser.add_argument("--profile", action="store_true",
                        help="print each pair's milliseconds per pipeline stage after its line")
    calib = parser.add_argument_group("calibration (for depth and point clouds)")
    calib.add_argument("--focal", type=float, default=None, help="focal length in pixels")
    calib.add_argument("--baseline", type=float, default=None, help="baseline; depth comes out in its unit")
    calib.add_argument("--doffs", type=float, default=0.0, help="cx_right - cx_left in pixels (default 0)")
    calib.add_argument("--cx", type=float, default=None, help="principal point x (default: image centre)")
    calib.add_argument("--cy", type=float, default=None, help="principal point y (default: image centre)")
    calib.add_argument("--calib", default=None, metavar="FILE",
                       help="Middlebury/ETH3D calib.txt or KITTI calibration file (instead of --focal/--baseline), "
                            "or a stereo.yaml from lightstereo calibrate (raw pairs: rectified first)")
    parser.add_argument("--ply", action="store_true", help="also write a coloured point cloud (needs calibration)")
    parser.add_argument("--ply-format", choices=("binary", "ascii"), default="binary", help="PLY encoding")
    parser.add_argument("--max-depth", type=float, default=None, help="leave points farther than this out of the PLY")
    parser.add_argument("--lr-check", action="store_true",
                        help="left-right consistency check: inconsistent pixels become invalid")
    parser.add_argument("--color-range", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                        help="fixed disparity range of the colour scale, pixels (default: each map's own)")


@dataclass(frozen=True)
class Camera:
    focal_px: float
    baseline: float
    doffs: float
    cx: float | None
    cy: float | None
    width: int | None = None
    height: int | None = None
    rectifier: object | None = None  # a lightstereo.calib.Rectifier when the pairs are raw camera frames


def camera_from_args(args: argparse.Namespace) -> Camera | None:
    from ..cli import CLIError

    if args.calib is not None:
        if args.focal is not None or args.baseline is not None:
            raise CLIError("give either --calib or --focal/--baseline, not both")
        from ..calib import StereoCalibration, is_stereo_yaml
        from ..data.io import read_calib

        if not Path(args.calib).is_file():
            raise FileNotFoundError(f"calibration file not found: {args.calib}")
        if is_stereo_yaml(args.calib):
            s = StereoCalibration.load(args.calib)
            return Camera(s.focal_px, s.baseline, s.doffs, s.cx, s.cy, s.width, s.height, rectifier=s.rectifier())
        c = read_calib(args.calib)
        if not c.baseline > 0:
            raise CLIError(f"{args.calib}: baseline {c.baseline} is not positive")
        return Camera(c.focal_px, c.baseline, c.doffs, c.cx, c.cy, c.width, c.height)
    if (args.focal is None) != (args.baseline is None):
        raise CLIError("--focal and --baseline go together (or use --calib FILE)")
    if args.focal is None:
        if args.ply:
            raise CLIError("--ply needs a calibration: --focal F --baseline B, or --calib FILE")
        return None
    if not args.focal > 0 or not args.baseline > 0:
        raise CLIError(f"--focal and --baseline must be positive, got {args.focal} and {args.baseline}")
    return Camera(args.focal, args.baseline, args.doffs, args.cx, args.cy)


# ---------------------------------------------------------------------------------------- writing

def _png_with_text(rgb: np.ndarray, text: dict[str, str]) -> bytes:
    """PNG bytes of an RGB image with ``tEXt`` chunks inserted right after IHDR."""
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV always encodes uint8 RGB
        raise ValueError("cannot encode PNG")
    data = buf.tobytes()
    ihdr_end = 8 + 4 + 4 + 13 + 4  # signature, then IHDR's length, type, 13 data bytes and CRC
    chunks = b""
    for key, value in text.items():
        body = key.encode("latin-1") + b"\0" + value.encode("latin-1")
        chunks += len(body).to_bytes(4, "big") + b"tEXt" + body + zlib.crc32(b"tEXt" + body).to_bytes(4, "big")
    return data[:ihdr_end] + chunks + data[ihdr_end:]


def write_outputs(result, out_dir: Path, stem: str, camera: Camera | None, ply: bool = False,
                  ply_binary: bool = True, color_range: tuple[float, float] | None = None,
                  max_depth: float | None = None) -> dict:
    """Write one pair's files; returns what was written and the colour range used."""
    from ..data.io import write_image, write_kitti_disparity, write_pfm
    from ..pointcloud import write_ply
    from ..utils import atomic_path
    from ..viz import colorize_disparity

    files = []
    disp = np.where(result.valid, result.disparity, np.inf).astype(np.float32)
    p = out_dir / f"{stem}_disp.pfm"
    write_pfm(p, disp)
    files.append(p)
    p = out_dir / f"{stem}_disp.png"
    write_kitti_disparity(p, result.disparity, result.valid)
    files.append(p)
    vmin, vmax = color_range if color_range is not None else (None, None)
    color, (lo, hi) = colorize_disparity(result.disparity, vmin, vmax, valid=result.valid, return_range=True)
    p = out_dir / f"{stem}_color.png"
    png = _png_with_text(color, {"disparity_range": f"{lo:.4f} {hi:.4f} px (colour map turbo: "
                                                    f"{lo:.4f} = blue, {hi:.4f} = red)",
                                 "Software": "lightstereo"})
    with atomic_path(p) as tmp:
        tmp.write_bytes(png)
    files.append(p)
    p = out_dir / f"{stem}_conf.png"
    write_image(p, np.rint(np.clip(result.confidence, 0, 1) * 255.0).astype(np.uint8))
    files.append(p)
    n_points = None
    if camera is not None:
        p = out_dir / f"{stem}_depth.pfm"
        write_pfm(p, result.depth(camera.focal_px, camera.baseline, camera.doffs))
        files.append(p)
        if ply:
            h, w = result.disparity.shape
            cx = camera.cx if camera.cx is not None else (w - 1) / 2.0
            cy = camera.cy if camera.cy is not None else (h - 1) / 2.0
            xyz, rgb = result.point_cloud(camera.focal_px, camera.baseline, cx, cy, camera.doffs, max_depth)
            p = out_dir / f"{stem}.ply"
            write_ply(p, xyz, rgb, binary=ply_binary, comment="lightstereo point cloud, left camera frame "
                                                              "(X right, Y down, Z forward), unit of the baseline")
            files.append(p)
            n_points = len(xyz)
    return {"files": files, "range": (lo, hi), "points": n_points}


# -------------------------------------------------------------------------------------------- run

def build_predictor(args: argparse.Namespace, pipeline=None, mode: str = "latency"):
    """The predictor of the options (``pipeline``: a :class:`~lightstereo.pipeline.PipelineConfig`, by
    default :func:`pipeline_from_args`'s; ``mode``: see :class:`~lightstereo.predict.StereoPredictor`),
    with the untrained-weights warning turned into one stderr line."""
    from ..predict import StereoPredictor
    from ..utils import seed_everything

    if pipeline is None:
        pipeline = pipeline_from_args(args)
    # Without trained weights the output depends on the random initialisation: make it reproducible.
    seed_everything(0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        predictor = StereoPredictor(args.model, weights=args.weights, device=args.device, max_disp=args.max_disp,
                                    backend=args.backend, precision=getattr(args, "precision", None), mode=mode,
                                    pipeline=pipeline)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return predictor


def run(args: argparse.Namespace) -> int:
    from ..cli import CLIError
    from ..data.io import read_image
    from ..pairs import match_pairs, validate_pairs

    if args.max_depth is not None and not args.max_depth > 0:
        raise CLIError(f"--max-depth must be positive, got {args.max_depth}")
    if args.color_range is not None and not args.color_range[1] > args.color_range[0]:
        raise CLIError(f"--color-range MIN MAX needs MAX > MIN, got {args.color_range[0]} {args.color_range[1]}")
    camera = camera_from_args(args)
    pairs = match_pairs(args.left, args.right)
    sizes = validate_pairs(pairs)
    if camera is not None and camera.width is not None and camera.height is not None:
        for pair, (h, w) in zip(pairs, sizes):
            if (w, h) != (camera.width, camera.height):
                raise CLIError(f"the calibration is for {camera.width}x{camera.height} images but {pair.left.name} "
                               f"is {w}x{h}: depth would be wrong (rescale the calibration with the images)")
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise CLIError(f"output {out_dir} exists and is not a folder")
    predictor = build_predictor(args)
    for h, w in sorted(set(sizes)):
        predictor.check_memory(h, w)

    from tqdm import tqdm

    from ..pipeline.rows import WARN_DY, row_correction, tilt_correction

    rows = predictor.pipeline.rows
    # No mkdir here: the writers create the folder with the first file, so a pair that fails to decode
    # (a truncated file passes the header check) leaves nothing behind.
    lines, times, n_files = [], [], 0
    for pair in tqdm(pairs, desc="predict", unit="pair", disable=len(pairs) < 2, file=sys.stderr):
        left, right = read_image(pair.left), read_image(pair.right)
        if camera is not None and camera.rectifier is not None:
            left, right = camera.rectifier(left, right)
        t0 = time.perf_counter()
        result = predictor(left, right)
        times.append(time.perf_counter() - t0)
        info = write_outputs(result, out_dir, pair.stem, camera, ply=args.ply, ply_binary=args.ply_format == "binary",
                             color_range=tuple(args.color_range) if args.color_range else None,
                             max_depth=args.max_depth)
        n_files += len(info["files"])
        h, w = result.disparity.shape
        d = result.disparity[result.valid]
        lo, hi = info["range"]
        line = (f"{pair.stem}: {w}x{h}, disparity {d.min():.2f}..{d.max():.2f} px" if d.size else
                f"{pair.stem}: {w}x{h}, no valid disparity")
        line += f", colour scale {lo:.2f}..{hi:.2f} px"
        if args.lr_check:
            line += f", {100.0 * result.valid.mean():.1f}% pass the left-right check"
        if info["points"] is not None:
            line += f", {info['points']} points"
        if result.scale != 1.0:
            line += f", run at scale {result.scale:.2f}"
        if result.denoised:
            line += f", denoised ({result.denoised:.1f} grey levels of noise)"
        if result.fused:
            line += f", {100.0 * result.fused:.1f}% of pixels from SGBM"
        if result.row_shift or result.row_tilt:
            line += f", right view moved {result.row_shift:+.2f} px vertically"
            if result.row_offset is None:
                line += " (found from the pixels: the corners gave no estimate)"
            if result.row_tilt:
                line += f" (tilted {result.row_tilt:+.2f} px across)"
        elif rows == "fix" and (row_correction(result.row_offset) or tilt_correction(result.row_offset)):
            line += (f", rows measured {result.row_offset.dy:+.2f} px off (tilt {result.row_offset.tilt:+.2f}) "
                     f"but left alone: the views match worse moved")
        elif rows == "check" and result.row_offset is not None and (
                abs(result.row_offset.dy) > WARN_DY or abs(result.row_offset.tilt) / 2 > WARN_DY):
            tqdm.write(f"warning: {pair.stem}: the right view's rows are {result.row_offset.dy:+.2f} px off the "
                       f"left's, tilted {result.row_offset.tilt:+.2f} px across ({result.row_offset.tracks} tracked "
                       f"corners); the network matches along rows: check the rectification, or run with --rows fix",
                       file=sys.stderr)
        line += f", {times[-1]:.2f} s"
        if args.profile:
            line += "\n  stages: " + ", ".join(f"{stage} {ms:.0f} ms" for stage, ms in result.timings.items())
        lines.append(line)
        if len(pairs) >= 2:
            tqdm.write(line, file=sys.stdout)
    if len(pairs) < 2:
        print(lines[0])
    weights = predictor.weights if predictor.weights is not None else "none (UNTRAINED)"
    print(f"{len(pairs)} pair(s) with {predictor.config.name} (weights: {weights}, device {predictor.device}; "
          f"{predictor.pipeline.describe()}) in "
          f"{sum(times):.2f} s ({np.median(times):.2f} s median per pair); outputs in {out_dir} ({n_files} files)")
    return 0
