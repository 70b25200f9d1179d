"""``lightstereo rectify``: undistort and rectify raw pairs with a calibration from ``lightstereo calibrate``.

For each pair, with ``stem`` the left file's stem (as in predict), the output folder receives
``left/{stem}.png`` and ``right/{stem}.png`` (lossless, the input's bit depth), and once ``calib.txt``:
the rectified rig in Middlebury's format (cam0, cam1, doffs, baseline in the unit of the calibration,
width, height), so that ``lightstereo predict OUT/left OUT/right --calib OUT/calib.txt`` gives depth.
"""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = __doc__.split("\n\n", 1)[1].replace("``", "")
    parser.add_argument("left", metavar="LEFT", help="raw left image, folder or glob (quote it)")
    parser.add_argument("right", metavar="RIGHT", help="raw right image, folder or glob, matched to LEFT by name")
    parser.add_argument("--calib", required=True, metavar="YAML", help="stereo calibration from lightstereo calibrate")
    parser.add_argument("-o", "--output", default="rectified", metavar="OUT_DIR", help="output folder (default: %(default)s)")


def load_rectifying_calibration(path: str):
    """The :class:`~lightstereo.calib.StereoCalibration` in ``path``; a one-line error for anything else."""
    from ..calib import StereoCalibration, is_stereo_yaml
    from ..cli import CLIError

    if not Path(path).is_file():
        raise FileNotFoundError(f"calibration file not found: {path}")
    if not is_stereo_yaml(path):
        raise CLIError(f"{path} is not a stereo calibration YAML from lightstereo calibrate (a Middlebury or "
                       f"KITTI file describes pairs that are already rectified: nothing to rectify)")
    return StereoCalibration.load(path)


def middlebury_calib_text(calib) -> str:
    """The rectified rig as a Middlebury ``calib.txt`` (read back by :func:`lightstereo.data.io.read_calib`)."""
    def cam(p) -> str:
        return f"[{p[0, 0]:.6f} 0 {p[0, 2]:.6f}; 0 {p[1, 1]:.6f} {p[1, 2]:.6f}; 0 0 1]"

    return (f"cam0={cam(calib.P1)}\ncam1={cam(calib.P2)}\ndoffs={calib.doffs:.6f}\nbaseline={calib.baseline:.9g}\n"
            f"width={calib.width}\nheight={calib.height}\n")


def run(args: argparse.Namespace) -> int:
    from ..cli import CLIError
    from ..data.io import read_image, write_image
    from ..utils import atomic_path
    from ..pairs import match_pairs, validate_pairs

    calib = load_rectifying_calibration(args.calib)
    pairs = match_pairs(args.left, args.right)
    for pair, (h, w) in zip(pairs, validate_pairs(pairs)):
        if (w, h) != (calib.width, calib.height):
            raise CLIError(f"the calibration is for {calib.width}x{calib.height} images but {pair.left.name} is {w}x{h}")
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise CLIError(f"output {out} exists and is not a folder")
    rectifier = calib.rectifier()
    for pair in pairs:
        left, right = rectifier(read_image(pair.left), read_image(pair.right))
        write_image(out / "left" / f"{pair.stem}.png", left)
        write_image(out / "right" / f"{pair.stem}.png", right)
    with atomic_path(out / "calib.txt") as tmp:
        tmp.write_text(middlebury_calib_text(calib))
    print(f"{len(pairs)} pair(s) rectified to {calib.width}x{calib.height}: {out}/left, {out}/right; "
          f"focal {calib.focal_px:.2f} px, baseline {calib.baseline:.5g}, rectified rig in {out}/calib.txt")
    return 0
