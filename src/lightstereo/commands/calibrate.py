"""``lightstereo calibrate``: a stereo camera's intrinsics, extrinsics and rectification from checkerboard views.

Take 10 to 30 pairs of a flat checkerboard held at different distances and angles, covering the whole
image in both views. Views where either camera misses the board are skipped for the stereo geometry
and named (the camera that found it still uses the view for its own intrinsics). The output is an
OpenCV FileStorage YAML file with K1 D1 K2 D2 R T R1 R2 P1 P2 Q, image_width, image_height and rms; give it
to predict, rectify and video with --calib. Lengths (T, the baseline, then depths) come out in the unit of
--square.
"""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = __doc__.split("\n\n", 1)[1]
    parser.add_argument("--left", metavar="GLOB", help="left views: a folder, a glob (quote it) or a file")
    parser.add_argument("--right", metavar="GLOB", help="right views, matched to --left by name")
    parser.add_argument("--sbs", metavar="GLOB",
                        help="side-by-side views instead of --left/--right (left half = left view)")
    parser.add_argument("--board", required=True, metavar="COLSxROWS",
                        help="inner corners per row and column, e.g. 9x6 for a board of 10x7 squares")
    parser.add_argument("--square", required=True, type=float, metavar="SIZE",
                        help="side of one square, in the unit you want lengths in (metres: 0.025)")
    parser.add_argument("--alpha", type=float, default=0.0,
                        help="rectification crop: 0 keeps only pixels seen by both views, 1 keeps every pixel "
                             "(black borders) (default: %(default)s)")
    parser.add_argument("-o", "--output", default="stereo.yaml", metavar="YAML", help="output file (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    from ..calib import calibrate_stereo, parse_board
    from ..cli import CLIError
    from ..data.io import read_image
    from ..pairs import match_pairs

    board = parse_board(args.board)
    if not args.square > 0:
        raise CLIError(f"--square must be positive, got {args.square}")
    if not 0.0 <= args.alpha <= 1.0:
        raise CLIError(f"--alpha must lie in [0, 1], got {args.alpha}")
    out = Path(args.output)
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise CLIError(f"output {out} must end in .yaml or .yml (an OpenCV FileStorage file)")
    if out.is_dir():
        raise CLIError(f"output {out} is a folder")
    with_pair = args.left is not None and args.right is not None
    if (args.sbs is not None) == with_pair or (not with_pair and (args.left or args.right)):
        raise CLIError("give --left GLOB and --right GLOB, or --sbs GLOB for side-by-side views")
    if args.sbs is not None:
        from ..video import split_side_by_side
        from ..pairs import expand_images

        files = expand_images(args.sbs, "side-by-side")[1]
        halves = [split_side_by_side(read_image(f)) for f in files]
        lefts, rights, names = [h[0] for h in halves], [h[1] for h in halves], [f.stem for f in files]
    else:
        pairs = match_pairs(args.left, args.right)
        lefts = [read_image(p.left) for p in pairs]
        rights = [read_image(p.right) for p in pairs]
        names = [p.stem for p in pairs]
    result = calibrate_stereo(lefts, rights, board, args.square, names=names, alpha=args.alpha)
    c = result.calibration
    print(f"checkerboard {board[0]}x{board[1]} inner corners, square {args.square:g}: {len(result.used)} of "
          f"{len(names)} views used for the stereo geometry (intrinsics: left camera {result.views_left} views, "
          f"right camera {result.views_right})")
    if result.skipped:
        print(f"skipped {len(result.skipped)} view(s), board not found in: "
              + ", ".join(f"{name} ({side})" for name, side in result.skipped))
    print(f"RMS reprojection error: {result.rms_stereo:.3f} px stereo (left camera {result.rms_left:.3f} px, "
          f"right camera {result.rms_right:.3f} px)")
    print(f"focal length {c.focal_px:.2f} px rectified (raw: left fx {c.K1[0, 0]:.2f}, right fx {c.K2[0, 0]:.2f}); "
          f"baseline {c.baseline:.5g} (unit of --square); principal point ({c.cx:.2f}, {c.cy:.2f}) px")
    c.save(out)
    print(f"wrote {out} ({c.width}x{c.height} images)")
    return 0
