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
import glob
import os
import re
import sys
import time
import warnings
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".ppm", ".pgm", ".pnm", ".bmp", ".tif", ".tiff", ".webp")

# Side markers a left/right file or folder name may carry; the first matching pair of each kind is
# neutralised to find partners (``im0.png``/``im1.png``, ``a_left.png``/``a_right.png``, ``left/``/``right/``).
_SIDE_PATTERNS = (
    (re.compile(r"im0"), re.compile(r"im1")),
    (re.compile(r"left", re.IGNORECASE), re.compile(r"right", re.IGNORECASE)),
    (re.compile(r"image_2"), re.compile(r"image_3")),  # KITTI's colour cameras
)


CLI_REFINE = "lr"  # chosen by the rules in docs/model_card_lineage.md, "Refinement" and "The left-right check as predict's default"
VIDEO_REFINE = "on"  # video keeps the refinement without the mirrored pass: a stream's frame rate would pay 1.5-1.65x
CLI_FUSE = "auto"  # chosen by the second rule in docs/model_card_lineage.md, "Fusing semi-global matching where it is right"
CLI_DENOISE = "auto"  # chosen by the rule in docs/model_card_lineage.md, "Denoising noisy plain pairs, gated by either estimate"


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that pick the network and where it runs (shared with ``lightstereo demo`` and ``video``)."""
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
    parser.add_argument("--scale", default="auto", metavar="FACTOR|auto",
                        help="resize each pair by FACTOR for the network (disparities come back at the input "
                             "size, in input pixels); auto upsamples pairs whose disparities are small for the "
                             "network's range (not noisy frames of plain surfaces) and shrinks those that fill it, "
                             "after a first pass at the input size; 1 runs the pair as given "
                             "(default: %(default)s)")
    parser.add_argument("--refine", choices=("on", "lr", "off"), default=CLI_REFINE,
                        help="on: pixels the network is unsure of take the disparity of the plane fitted to "
                             "their surface's sure pixels, within the left image's edges (smooth walls and "
                             "floors; about 130 ms per 640x480 map on two cores); lr: also distrust pixels "
                             "that fail a left-right check, occluded background most often (a second network "
                             "pass on the mirrored pair, free with --lr-check); off: the network's answer "
                             "(default: %(default)s)")
    parser.add_argument("--denoise", type=_denoise_argument, default=CLI_DENOISE, metavar="auto|off|LEVEL",
                        help="auto: a pair that reads as sensor noise over plain surface (a cheap camera's "
                             "walls) has both views smoothed within their edges before the network, or the "
                             "network matches the noise; off: the views as given; LEVEL: the camera's noise in "
                             "grey levels, every pair smoothed for it (default: %(default)s)")
    parser.add_argument("--fuse", choices=("auto", "sgbm", "seed", "hybrid", "planes", "off"), default=CLI_FUSE,
                        help="sgbm: after the refinement, pixels where OpenCV's semi-global matching is more "
                             "likely right than the network (a logistic model of both answers, lightstereo.fuse) "
                             "take its disparity (about 0.1-0.2 s per 640x480 pair on two cores); seed: those "
                             "pixels' SGBM answers seed a second refinement instead, which keeps plain walls "
                             "smooth; hybrid: seed on pairs that were denoised or whose SGBM map is locked on "
                             "JPEG's 8x8 grid, sgbm elsewhere but with the refinement's value where it agrees "
                             "with SGBM's within 2 px; planes: hybrid, and on the pairs it pastes or that were "
                             "denoised, each region between the left image's edges takes the plane of SGBM's "
                             "answers in it where they agree with it; off: the network's; auto: planes with the "
                             "package's synthetic weights, whose errors the model was fitted to, off with other "
                             "weights (default: %(default)s)")


def _denoise_argument(text: str):
    from ..predict import parse_denoise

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
    parser.add_argument("--rows", choices=("fix", "check", "off"), default="fix",
                        help="fix: measure how far the right view's rows are off the left's (tracked corners) and "
                             "move it back when the offset is over 0.25 px, clear of the estimate's noise, and the views "
                             "match better moved (an imperfect rectification's offset or tilt); check: measure and warn from 0.5 px "
                             "on, move nothing; off: neither (default: %(default)s)")
    parser.add_argument("--lr-check", action="store_true",
                        help="left-right consistency check: inconsistent pixels become invalid")
    parser.add_argument("--color-range", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                        help="fixed disparity range of the colour scale, pixels (default: each map's own)")


# ---------------------------------------------------------------------------------------- pairing

@dataclass(frozen=True)
class Pair:
    left: Path
    right: Path
    stem: str


def _is_image(p: Path) -> bool:
    return p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES


def _expand(spec: str, role: str) -> tuple[Path, list[Path]]:
    """A file, folder or glob -> (root used for relative names, sorted image files)."""
    path = Path(spec)
    if glob.has_magic(spec):
        files = sorted(Path(f) for f in glob.glob(spec, recursive=True) if _is_image(Path(f)))
        if not files:
            raise FileNotFoundError(f"{role} glob {spec!r} matches no image file")
        prefix = []
        for part in Path(spec).parts:
            if glob.has_magic(part):
                break
            prefix.append(part)
        return (Path(*prefix) if prefix else Path(".")), files
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if _is_image(p))
        if not files:
            raise FileNotFoundError(f"{role} folder {path} holds no image file ({', '.join(IMAGE_SUFFIXES)})")
        return path, files
    if not path.exists():
        raise FileNotFoundError(f"{role} image not found: {path}")
    return path.parent, [path]


def _neutral(rel: str, side: int) -> list[str]:
    """``rel`` with one kind of side marker replaced by a placeholder, for each kind present."""
    keys = []
    for patterns in _SIDE_PATTERNS:
        if patterns[side].search(rel):
            # Only the last occurrence: "left/left_001.png" must not lose the folder's marker too.
            matches = list(patterns[side].finditer(rel))
            m = matches[-1]
            keys.append(rel[:m.start()] + "\0" + rel[m.end():])
            if len(matches) > 1:
                keys.append(patterns[side].sub("\0", rel))
    return keys


def match_pairs(left_spec: str, right_spec: str) -> list[Pair]:
    """Pair LEFT and RIGHT (files, folders or globs) by name.

    A left file pairs with the right file of the same relative name, or failing that, of the same name
    once the side markers ``im0``/``im1``, ``left``/``right`` (any case) or KITTI's
    ``image_2``/``image_3`` are set aside. Every left file must find exactly one partner.

    Raises:
        FileNotFoundError: nothing matches LEFT or RIGHT, or a left image has no partner.
        ValueError: a left image would pair with several right ones, or with itself.
    """
    left_root, lefts = _expand(left_spec, "left")
    right_root, rights = _expand(right_spec, "right")
    if len(lefts) == 1 and len(rights) == 1 and not Path(left_spec).is_dir():
        return _distinct([Pair(lefts[0], rights[0], lefts[0].stem)])
    same_folder = left_root.resolve() == right_root.resolve() and Path(left_spec).is_dir()
    right_rel = {p.relative_to(right_root).as_posix(): p for p in rights}
    right_keys: dict[str, list[Path]] = {}
    for rel, p in right_rel.items():
        for key in _neutral(rel, 1):
            right_keys.setdefault(key, []).append(p)
    pairs, missing = [], []
    for p in lefts:
        rel = p.relative_to(left_root).as_posix()
        keys = _neutral(rel, 0)
        if same_folder and not keys:
            continue  # one folder holding both views: only names with a left marker are left images
        partner = right_rel.get(rel) if not same_folder else None
        if partner is None:
            candidates = {c for k in keys for c in right_keys.get(k, [])}
            if len(candidates) > 1:
                raise ValueError(f"left image {p} matches several right images: "
                                 f"{', '.join(sorted(str(c) for c in candidates)[:3])}")
            partner = next(iter(candidates), None)
        if partner is None:
            missing.append(p)
            continue
        pairs.append((p, partner, rel))
    if missing:
        raise FileNotFoundError(f"no right image for {len(missing)} left image(s), e.g. {missing[0]} "
                                f"(pairs are matched by name: same name, im0/im1, left/right)")
    if not pairs:
        raise FileNotFoundError(f"no left/right pairs found in {left_spec!r} and {right_spec!r}")
    stems = [p.stem for p, _, _ in pairs]
    unique = len(set(stems)) == len(stems)
    out = []
    for p, q, rel in pairs:
        stem = p.stem if unique else str(Path(rel).with_suffix("")).replace(os.sep, "_").replace("/", "_")
        out.append(Pair(p, q, stem))
    return _distinct(out)


def _distinct(pairs: list[Pair]) -> list[Pair]:
    """``pairs``, refused if a left image would pair with the very same file (a left file and the folder
    that holds it, or one file given twice): its disparity would read 0 everywhere."""
    for pair in pairs:
        if pair.left.resolve() == pair.right.resolve():
            raise ValueError(f"left image {pair.left} would pair with itself: give the right view's file or folder")
    return pairs


# ----------------------------------------------------------------------------------- validation

def image_size(path: Path) -> tuple[int, int]:
    """(height, width) of an image file, reading only its header when Pillow knows the format.

    Raises:
        FileNotFoundError, IsADirectoryError, PermissionError: the file cannot be opened.
        ValueError: the file is not an image.
    """
    if not path.exists():
        raise FileNotFoundError(f"image not found: {path}")
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder, not an image")
    with open(path, "rb"):
        pass  # PermissionError here, as itself, rather than as a decoding failure below
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:  # pragma: no cover - Pillow comes with scikit-image
        Image = None
    if Image is not None:
        try:
            with Image.open(path) as im:
                w, h = im.size
            return int(h), int(w)
        except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
            pass  # let OpenCV have a go: it decodes a few formats Pillow does not
    from ..data.io import read_image

    img = read_image(path)
    return int(img.shape[0]), int(img.shape[1])


def validate_pairs(pairs: list[Pair]) -> list[tuple[int, int]]:
    """Sizes of every pair, checking that each file is an image and both views match."""
    from ..predict import MIN_SIDE

    sizes = []
    for pair in pairs:
        hl, wl = image_size(pair.left)
        hr, wr = image_size(pair.right)
        if (hl, wl) != (hr, wr):
            raise ValueError(f"left and right images differ in size: {pair.left.name} is {wl}x{hl}, "
                             f"{pair.right.name} is {wr}x{hr} (width x height)")
        if min(hl, wl) < MIN_SIDE:
            raise ValueError(f"image too small: {pair.left} is {wl}x{hl} (width x height), each side must be "
                             f"at least {MIN_SIDE} px")
        sizes.append((hl, wl))
    return sizes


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

def build_predictor(args: argparse.Namespace, lr_check: bool, mode: str = "latency"):
    """The predictor (``mode``: see :class:`~lightstereo.predict.StereoPredictor`), with the
    untrained-weights warning turned into one stderr line."""
    from ..predict import StereoPredictor
    from ..utils import seed_everything

    # Without trained weights the output depends on the random initialisation: make it reproducible.
    seed_everything(0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        predictor = StereoPredictor(args.model, weights=args.weights, device=args.device, max_disp=args.max_disp,
                                    backend=args.backend, lr_check=lr_check, scale=args.scale,
                                    precision=getattr(args, "precision", None), mode=mode,
                                    rows=getattr(args, "rows", "off"), refine=getattr(args, "refine", "off"),
                                    denoise=getattr(args, "denoise", "off"), fuse=getattr(args, "fuse", "off"))
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return predictor


def run(args: argparse.Namespace) -> int:
    from ..cli import CLIError
    from ..data.io import read_image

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
    predictor = build_predictor(args, args.lr_check)
    for h, w in sorted(set(sizes)):
        predictor.check_memory(h, w)

    from tqdm import tqdm

    from ..rows import WARN_DY, row_correction, tilt_correction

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
        elif args.rows == "fix" and (row_correction(result.row_offset) or tilt_correction(result.row_offset)):
            line += (f", rows measured {result.row_offset.dy:+.2f} px off (tilt {result.row_offset.tilt:+.2f}) "
                     f"but left alone: the views match worse moved")
        elif args.rows == "check" and result.row_offset is not None and (
                abs(result.row_offset.dy) > WARN_DY or abs(result.row_offset.tilt) / 2 > WARN_DY):
            tqdm.write(f"warning: {pair.stem}: the right view's rows are {result.row_offset.dy:+.2f} px off the "
                       f"left's, tilted {result.row_offset.tilt:+.2f} px across ({result.row_offset.tracks} tracked "
                       f"corners); the network matches along rows: check the rectification, or run with --rows fix",
                       file=sys.stderr)
        line += f", {times[-1]:.2f} s"
        lines.append(line)
        if len(pairs) >= 2:
            tqdm.write(line, file=sys.stdout)
    if len(pairs) < 2:
        print(lines[0])
    weights = predictor.weights if predictor.weights is not None else "none (UNTRAINED)"
    print(f"{len(pairs)} pair(s) with {predictor.config.name} (weights: {weights}, device {predictor.device}) in "
          f"{sum(times):.2f} s ({np.median(times):.2f} s median per pair); outputs in {out_dir} ({n_files} files)")
    return 0
