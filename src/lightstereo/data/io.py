"""Stereo file formats: PFM, KITTI 16-bit disparity PNGs, images, and calibration files.

Every writer goes through :func:`lightstereo.utils.atomic_path`, so a failed write never leaves a
half-written file. Every reader raises ``FileNotFoundError`` for a missing file and ``ValueError``
naming the path and the defect for a malformed one.
"""
from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..utils import atomic_path

__all__ = [
    "Calibration",
    "disparity_from_depth",
    "read_calib",
    "read_depth_map",
    "read_disparity_map",
    "read_image",
    "read_kitti_calib",
    "read_kitti_disparity",
    "read_middlebury_calib",
    "read_pfm",
    "write_image",
    "write_kitti_disparity",
    "write_pfm",
]

PathLike = str | os.PathLike

# KITTI stores disparity as uint16 = round(d * 256), 0 meaning "no ground truth".
KITTI_DISP_SCALE = 256.0
# 16-bit depth PNGs (Kinect, RealSense, most depth sensors' tools) hold millimetres.
DEPTH_PNG_SCALE = 1000.0

_WHITESPACE = b" \t\r\n"


def _read_bytes(path: PathLike) -> bytes:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory, not a file")
    return path.read_bytes()


# --------------------------------------------------------------------------------------------- PFM


def _pfm_header(data: bytes, path: Path) -> tuple[bytes, list[bytes], int]:
    """Split the PFM header (magic, width, height, scale) from the raster; return the raster offset.

    Writers differ in how they separate the fields (newlines, spaces, ``\\r\\n``), so the header is read
    as whitespace-separated tokens; exactly one whitespace byte follows the scale, then the raster.
    """
    magic = data[:2]
    if magic not in (b"PF", b"Pf") or (len(data) > 2 and data[2] not in _WHITESPACE):
        shown = data[:8].split()[0].decode("latin-1") if data.strip() else ""
        raise ValueError(f"{path}: not a PFM file (magic {shown!r}, expected 'PF' or 'Pf')")
    tokens: list[bytes] = []
    pos = 2
    # A real header is a few dozen bytes; the bound keeps a binary file from being scanned whole.
    limit = min(len(data), 256)
    while len(tokens) < 3:
        while pos < limit and data[pos] in _WHITESPACE:
            pos += 1
        start = pos
        while pos < limit and data[pos] not in _WHITESPACE:
            pos += 1
        if pos >= limit or start == pos:
            raise ValueError(f"{path}: truncated PFM header (found {len(tokens)} of 3 fields after the magic)")
        tokens.append(data[start:pos])
    return magic, tokens, pos + 1


def read_pfm(path: PathLike) -> np.ndarray:
    """Read a Portable Float Map.

    Args:
        path: ``.pfm`` file, grey (``Pf``) or colour (``PF``), either byte order (the sign of the scale
            field: negative = little-endian).

    Returns:
        float32 array ``[H, W]`` (grey) or ``[H, W, 3]`` (colour), first row = top of the image (PFM
        stores rows bottom to top). Non-finite values (Middlebury's ``inf`` for unknown) are kept.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: wrong magic, malformed header, or a raster shorter or longer than the header says.
    """
    path = Path(path)
    data = _read_bytes(path)
    magic, tokens, offset = _pfm_header(data, path)
    channels = 3 if magic == b"PF" else 1
    try:
        width, height = int(tokens[0]), int(tokens[1])
        scale = float(tokens[2])
    except ValueError:
        raise ValueError(f"{path}: malformed PFM header {b' '.join(tokens).decode('latin-1')!r}") from None
    if width <= 0 or height <= 0:
        raise ValueError(f"{path}: PFM size {width} x {height} is not positive")
    if scale == 0.0 or not np.isfinite(scale):
        raise ValueError(f"{path}: PFM scale field {scale} must be a finite non-zero number")
    expected = width * height * channels * 4
    got = len(data) - offset
    if got < expected:
        raise ValueError(f"{path}: truncated PFM: {got} data bytes, expected {expected} "
                         f"for {width} x {height} x {channels} float32")
    if got > expected:
        raise ValueError(f"{path}: mis-sized PFM: {got} data bytes, expected {expected} "
                         f"for {width} x {height} x {channels} float32")
    dtype = "<f4" if scale < 0 else ">f4"
    raster = np.frombuffer(data, dtype=dtype, count=width * height * channels, offset=offset)
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.ascontiguousarray(raster.reshape(shape)[::-1]).astype(np.float32, copy=False)


def write_pfm(path: PathLike, array: np.ndarray) -> None:
    """Write a little-endian PFM (scale ``-1``), atomically.

    Args:
        path: destination file.
        array: ``[H, W]`` or ``[H, W, 3]`` (``[H, W, 1]`` is treated as ``[H, W]``), any real dtype; stored
            as float32, first row = top of the image. ``inf`` and ``nan`` are stored as they are.

    Raises:
        ValueError: the array is not 2-D or 3-channel, or is empty.
    """
    arr = np.asarray(array)
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] == 3)):
        raise ValueError(f"write_pfm: expected an [H, W] or [H, W, 3] array, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"write_pfm: empty array of shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise ValueError(f"write_pfm: expected a real numeric array, got dtype {arr.dtype}")
    height, width = arr.shape[:2]
    magic = "PF" if arr.ndim == 3 else "Pf"
    header = f"{magic}\n{width} {height}\n-1\n".encode("ascii")
    raster = np.ascontiguousarray(arr[::-1], dtype="<f4")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(header)
            f.write(raster.tobytes())


# ------------------------------------------------------------------------------------------- images


def read_image(path: PathLike) -> np.ndarray:
    """Read an image as stored, in RGB channel order.

    Args:
        path: any format OpenCV decodes (PNG, JPEG, TIFF, PPM, ...).

    Returns:
        uint8 or uint16 array: ``[H, W]`` grey, ``[H, W, 3]`` RGB or ``[H, W, 4]`` RGBA.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is not a decodable image.
    """
    import cv2

    path = Path(path)
    data = _read_bytes(path)
    # imdecode on the bytes rather than imread on the name: imread cannot open non-ASCII paths on Windows
    # and says nothing about why it failed.
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED) if data else None
    if img is None:
        raise ValueError(f"{path}: not an image (OpenCV cannot decode it)")
    if img.ndim == 3:
        if img.shape[2] == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        elif img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGBA)
        elif img.shape[2] == 1:
            img = img[:, :, 0]
    return np.ascontiguousarray(img)


def write_image(path: PathLike, array: np.ndarray) -> None:
    """Write an image atomically; the format follows the suffix (``.png``, ``.jpg``/``.jpeg``, ...).

    Args:
        path: destination file.
        array: uint8 (any format) or uint16 (PNG/TIFF only), ``[H, W]`` grey, ``[H, W, 3]`` RGB or
            ``[H, W, 4]`` RGBA.

    Raises:
        ValueError: unsupported dtype, shape or suffix.
    """
    import cv2

    path = Path(path)
    arr = np.asarray(array)
    if arr.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"write_image: expected uint8 or uint16 pixels, got {arr.dtype} (convert first)")
    if not (arr.ndim == 2 or (arr.ndim == 3 and arr.shape[2] in (1, 3, 4))):
        raise ValueError(f"write_image: expected [H, W], [H, W, 3] or [H, W, 4], got shape {arr.shape}")
    suffix = path.suffix.lower()
    if not suffix:
        raise ValueError(f"write_image: {path} has no suffix to choose the format from")
    if arr.dtype == np.uint16 and suffix not in (".png", ".tif", ".tiff"):
        raise ValueError(f"write_image: {suffix} cannot store 16-bit pixels; use .png")
    if arr.ndim == 3 and arr.shape[2] == 3:
        arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    elif arr.ndim == 3 and arr.shape[2] == 4:
        arr = cv2.cvtColor(arr, cv2.COLOR_RGBA2BGRA)
    try:
        ok, buf = cv2.imencode(suffix, np.ascontiguousarray(arr))
    except cv2.error:
        ok = False
    if not ok:
        raise ValueError(f"write_image: OpenCV cannot write {suffix} files ({path})")
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())


# -------------------------------------------------------------------------------- KITTI disparity


def read_kitti_disparity(path: PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI disparity map (16-bit grey PNG holding ``round(256 * d)``, 0 = no ground truth).

    Args:
        path: ``disp_occ_0/000000_10.png`` and the like.

    Returns:
        ``(disp, valid)``: float32 ``[H, W]`` in pixels (0 where invalid) and bool ``[H, W]``.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: not an image, or not a single-channel 16-bit image.
    """
    img = read_image(path)
    if img.ndim != 2 or img.dtype != np.uint16:
        kind = f"{img.dtype} with {1 if img.ndim == 2 else img.shape[2]} channel(s)"
        raise ValueError(f"{path}: a KITTI disparity map must be a 16-bit single-channel PNG, got {kind}")
    valid = img > 0
    disp = img.astype(np.float32) / np.float32(KITTI_DISP_SCALE)
    return disp, valid


def write_kitti_disparity(path: PathLike, disp: np.ndarray, valid: np.ndarray | None = None) -> None:
    """Write a disparity map in KITTI's 16-bit PNG encoding, atomically.

    Args:
        path: destination ``.png``.
        disp: ``[H, W]`` disparity in pixels; rounded to the nearest 1/256 and clipped to
            [1/256, 65535/256]. Non-finite or non-positive values are written as 0 (invalid).
        valid: optional bool ``[H, W]``; pixels where it is False are written as 0.

    Raises:
        ValueError: ``disp`` is not 2-D, or ``valid`` has another shape.
    """
    d = np.asarray(disp, dtype=np.float64)
    if d.ndim != 2:
        raise ValueError(f"write_kitti_disparity: expected an [H, W] disparity, got shape {d.shape}")
    keep = np.isfinite(d) & (d > 0)
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != d.shape:
            raise ValueError(f"write_kitti_disparity: valid has shape {valid.shape}, disparity {d.shape}")
        keep &= valid
    coded = np.zeros(d.shape, dtype=np.uint16)
    # The lower clip of 1 keeps a tiny positive disparity valid instead of turning it into the 0 = invalid code.
    coded[keep] = np.clip(np.rint(d[keep] * KITTI_DISP_SCALE), 1, np.iinfo(np.uint16).max).astype(np.uint16)
    if Path(path).suffix.lower() != ".png":
        raise ValueError(f"write_kitti_disparity: {path} must be a .png file")
    write_image(path, coded)


# ------------------------------------------------------------------------------------- calibration


@dataclass(frozen=True)
class Calibration:
    """Rectified stereo calibration of the left camera, enough to turn disparity into depth.

    Attributes:
        focal_px: focal length in pixels (rectified, same for both views).
        baseline: distance between the camera centres, in the units of the file: millimetres for
            Middlebury and ETH3D ``calib.txt``, metres for KITTI.
        doffs: x-difference of the principal points, ``cx1 - cx0`` in pixels (0 for KITTI).
        cx: principal point x of the left view, pixels.
        cy: principal point y of the left view, pixels.
        width: image width in pixels, when the file says.
        height: image height in pixels, when the file says.
        ndisp: the benchmark's disparity search bound in pixels, when the file says.
    """

    focal_px: float
    baseline: float
    doffs: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    width: int | None = None
    height: int | None = None
    ndisp: int | None = None

    def depth_from_disparity(self, disp):
        """Depth ``Z = focal_px * baseline / (disp + doffs)``, in the units of ``baseline``.

        Args:
            disp: disparity in pixels, numpy array (any shape), torch tensor or float.

        Returns:
            Same kind and shape as ``disp``. Where ``disp + doffs <= 0`` the point is at or beyond
            infinity and the depth is ``inf``; NaN disparities stay NaN.
        """
        fb = self.focal_px * self.baseline
        # Only look for torch if it is already loaded: a numpy caller should not pay for importing it.
        torch = sys.modules.get("torch")
        if torch is not None and isinstance(disp, torch.Tensor):
            denom = (disp if disp.is_floating_point() else disp.float()) + self.doffs
            return torch.where(denom <= 0, torch.full_like(denom, float("inf")), fb / denom)
        d = np.asarray(disp)
        dtype = np.float64 if d.dtype == np.float64 else np.float32
        denom = d.astype(dtype) + dtype(self.doffs)
        with np.errstate(divide="ignore", invalid="ignore"):
            # NaN fails "<= 0", so NaN disparities stay NaN.
            depth = np.where(denom <= 0, dtype(np.inf), dtype(fb) / denom).astype(dtype)
        return float(depth) if d.ndim == 0 else depth


def _read_text(path: PathLike) -> tuple[Path, str]:
    path = Path(path)
    data = _read_bytes(path)
    try:
        return path, data.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text calibration file (not UTF-8 text)") from None


_MATRIX = re.compile(r"^\s*\[(.*)\]\s*$")


def _parse_matrix(text: str, key: str, path: Path) -> np.ndarray:
    m = _MATRIX.match(text)
    if not m:
        raise ValueError(f"{path}: {key} must look like [f 0 cx; 0 f cy; 0 0 1], got {text.strip()!r}")
    try:
        rows = [[float(v) for v in row.split()] for row in m.group(1).split(";")]
    except ValueError:
        raise ValueError(f"{path}: {key} has a non-numeric entry: {text.strip()!r}") from None
    if len(rows) != 3 or any(len(r) != 3 for r in rows):
        raise ValueError(f"{path}: {key} must be a 3 x 3 matrix, got {text.strip()!r}")
    return np.array(rows, dtype=np.float64)


def read_middlebury_calib(path: PathLike) -> Calibration:
    """Read a Middlebury (2014, MiddEval3) or ETH3D two-view ``calib.txt``.

    The file holds ``key=value`` lines::

        cam0=[3997.684 0 1176.728; 0 3997.684 1011.728; 0 0 1]
        cam1=[3997.684 0 1307.839; 0 3997.684 1011.728; 0 0 1]
        doffs=131.111
        baseline=193.001
        width=2964
        height=1988
        ndisp=280

    ``baseline`` is in millimetres, so depths come out in millimetres. ``doffs`` defaults to
    ``cam1.cx - cam0.cx`` when absent.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: ``cam0`` or ``baseline`` missing, or a malformed value.
    """
    path, text = _read_text(path)
    fields: dict[str, str] = {}
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if "=" not in line:
            raise ValueError(f"{path}: line {lineno} is not key=value: {line!r}")
        key, value = line.split("=", 1)
        fields[key.strip()] = value.strip()
    for key in ("cam0", "baseline"):
        if key not in fields:
            raise ValueError(f"{path}: Middlebury calib.txt has no {key}= line")
    cam0 = _parse_matrix(fields["cam0"], "cam0", path)
    cam1 = _parse_matrix(fields["cam1"], "cam1", path) if "cam1" in fields else None

    def number(key: str, kind=float):
        try:
            value = float(fields[key])
        except ValueError:
            raise ValueError(f"{path}: {key}={fields[key]!r} is not a number") from None
        if kind is int:
            if value != int(value):
                raise ValueError(f"{path}: {key}={fields[key]!r} is not an integer")
            return int(value)
        return value

    if "doffs" in fields:
        doffs = number("doffs")
    else:
        doffs = float(cam1[0, 2] - cam0[0, 2]) if cam1 is not None else 0.0
    focal = float(cam0[0, 0])
    if focal <= 0:
        raise ValueError(f"{path}: cam0 focal length {focal} is not positive")
    return Calibration(
        focal_px=focal,
        baseline=number("baseline"),
        doffs=doffs,
        cx=float(cam0[0, 2]),
        cy=float(cam0[1, 2]),
        width=number("width", int) if "width" in fields else None,
        height=number("height", int) if "height" in fields else None,
        ndisp=number("ndisp", int) if "ndisp" in fields else None,
    )


def read_kitti_calib(path: PathLike) -> Calibration:
    """Read a KITTI calibration file for the colour pair (camera 2 = left, camera 3 = right).

    Two styles are understood: the raw-data/stereo ``calib_cam_to_cam.txt`` with ``P_rect_02:`` /
    ``P_rect_03:`` (and ``S_rect_02:`` for the size), and the object/odometry style with ``P2:`` / ``P3:``.
    Each projection matrix is 12 numbers, row-major 3 x 4. Since ``P[0, 3] = -f * t_x`` for each rectified
    camera, the baseline is ``(P2[0, 3] - P3[0, 3]) / f`` in metres.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: no P2/P3 (or P_rect_02/P_rect_03) pair, a matrix without 12 numbers, or a
            non-positive focal length or baseline.
    """
    path, text = _read_text(path)
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if ":" in line:
            key, value = line.split(":", 1)
            fields[key.strip()] = value.strip()

    def matrix(key: str) -> np.ndarray:
        try:
            values = [float(v) for v in fields[key].split()]
        except ValueError:
            raise ValueError(f"{path}: {key} has a non-numeric entry") from None
        if len(values) != 12:
            raise ValueError(f"{path}: {key} has {len(values)} numbers, expected 12 (a 3 x 4 matrix)")
        return np.array(values, dtype=np.float64).reshape(3, 4)

    if "P_rect_02" in fields and "P_rect_03" in fields:
        left_key, right_key = "P_rect_02", "P_rect_03"
    elif "P2" in fields and "P3" in fields:
        left_key, right_key = "P2", "P3"
    else:
        raise ValueError(f"{path}: KITTI calibration needs P_rect_02/P_rect_03 or P2/P3 lines")
    p2, p3 = matrix(left_key), matrix(right_key)
    focal = float(p2[0, 0])
    if focal <= 0:
        raise ValueError(f"{path}: {left_key} focal length {focal} is not positive")
    baseline = float(p2[0, 3] - p3[0, 3]) / focal
    if baseline <= 0:
        raise ValueError(f"{path}: baseline from {left_key}/{right_key} is {baseline:g} m, expected > 0")
    width = height = None
    size_key = "S_rect_02" if left_key == "P_rect_02" else None
    if size_key and size_key in fields:
        try:
            w, h = (float(v) for v in fields[size_key].split())
        except ValueError:
            raise ValueError(f"{path}: {size_key} must be two numbers (width height)") from None
        width, height = int(round(w)), int(round(h))
    return Calibration(
        focal_px=focal,
        baseline=baseline,
        doffs=float(p3[0, 2] - p2[0, 2]),
        cx=float(p2[0, 2]),
        cy=float(p2[1, 2]),
        width=width,
        height=height,
    )


def read_calib(path: PathLike) -> Calibration:
    """Read a Middlebury/ETH3D ``calib.txt`` or a KITTI calibration file, detecting which it is.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file is in neither format, or is malformed (see the two readers).
    """
    path, text = _read_text(path)
    if re.search(r"^\s*cam0\s*=", text, flags=re.MULTILINE):
        return read_middlebury_calib(path)
    if re.search(r"^\s*(P_rect_02|P2)\s*:", text, flags=re.MULTILINE):
        return read_kitti_calib(path)
    raise ValueError(f"{path}: unrecognised calibration file (no Middlebury cam0= line, no KITTI P2:/P_rect_02: line)")


# ------------------------------------------------------------------------- generic ground-truth maps


def _read_map(path: Path, png_scale: float, what: str) -> np.ndarray:
    """A single-channel float32 map from ``.pfm``, ``.npy`` or a 16-bit ``.png`` divided by ``png_scale``."""
    suffix = path.suffix.lower()
    if suffix == ".pfm":
        arr = read_pfm(path)
        if arr.ndim == 3:  # a colour PFM holding the map in its first channel
            arr = arr[:, :, 0]
    elif suffix == ".npy":
        if not path.is_file():
            raise FileNotFoundError(f"no such file: {path}")
        try:
            arr = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as exc:
            raise ValueError(f"{path}: not a readable .npy array ({exc})") from None
        if arr.ndim == 3 and arr.shape[2] == 1:
            arr = arr[:, :, 0]
        if arr.ndim != 2 or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
            raise ValueError(f"{path}: a {what} .npy must be a 2-D real array, got shape {arr.shape} "
                             f"dtype {arr.dtype}")
    elif suffix == ".png":
        img = read_image(path)
        if img.ndim != 2 or img.dtype != np.uint16:
            kind = f"{img.dtype} with {1 if img.ndim == 2 else img.shape[2]} channel(s)"
            raise ValueError(f"{path}: a {what} PNG must be 16-bit single-channel, got {kind}")
        arr = img.astype(np.float32) / np.float32(png_scale)
    else:
        raise ValueError(f"{path}: unknown {what} format {path.suffix!r} (expected .pfm, .npy or 16-bit .png)")
    return np.ascontiguousarray(arr, dtype=np.float32)


def _read_positive_map(path: PathLike, png_scale: float, kind: str, caller: str) -> tuple[np.ndarray, np.ndarray]:
    """``(values, valid)`` of a disparity or depth file: valid where finite and > 0, values 0 elsewhere."""
    if not png_scale > 0:
        raise ValueError(f"{caller}: png_scale must be > 0, got {png_scale}")
    values = _read_map(Path(path), png_scale, kind)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(values) & (values > 0)
    return np.where(valid, values, np.float32(0)).astype(np.float32), valid


def read_disparity_map(path: PathLike, png_scale: float = KITTI_DISP_SCALE) -> tuple[np.ndarray, np.ndarray]:
    """Read a disparity map in any of the formats users keep them in.

    Args:
        path: ``.pfm`` (pixels), ``.npy`` (a 2-D array in pixels) or 16-bit ``.png`` holding
            ``disparity * png_scale``.
        png_scale: PNG code values per pixel of disparity (256, KITTI's, by default).

    Returns:
        ``(disp, valid)``: float32 ``[H, W]`` pixels, 0 wherever ``valid`` is False, and bool ``[H, W]``,
        True where the file holds a finite value > 0 (0, ``inf`` and NaN mean unknown).

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: unknown suffix, unreadable file, or a PNG that is not 16-bit single-channel.
    """
    return _read_positive_map(path, png_scale, "disparity", "read_disparity_map")


def read_depth_map(path: PathLike, png_scale: float = DEPTH_PNG_SCALE) -> tuple[np.ndarray, np.ndarray]:
    """Read a depth map: ``.npy`` or ``.pfm`` in metres, or a 16-bit ``.png`` in ``1 / png_scale`` metres.

    Args:
        path: the depth file.
        png_scale: PNG code values per metre (1000, millimetres, by default).

    Returns:
        ``(depth, valid)``: float32 ``[H, W]`` metres, 0 wherever ``valid`` is False, and bool ``[H, W]``,
        True where the depth is finite and > 0.

    Raises:
        FileNotFoundError, ValueError: as :func:`read_disparity_map`.
    """
    return _read_positive_map(path, png_scale, "depth", "read_depth_map")


def disparity_from_depth(depth: np.ndarray, valid: np.ndarray, focal_px: float, baseline_m: float,
                         doffs: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Disparity ``d = focal_px * baseline_m / depth - doffs``, the inverse of
    :meth:`Calibration.depth_from_disparity`.

    Args:
        depth: ``[H, W]`` depth in metres.
        valid: bool ``[H, W]``, where ``depth`` is known.
        focal_px: rectified focal length, pixels.
        baseline_m: distance between the camera centres, metres.
        doffs: x-difference of the principal points (Middlebury's ``doffs``), pixels.

    Returns:
        ``(disp, valid)``: float32 pixels (0 where invalid) and bool, valid where the depth was and the
        disparity is finite and > 0.
    """
    if not (focal_px > 0 and baseline_m > 0):
        raise ValueError(f"disparity_from_depth: focal ({focal_px} px) and baseline ({baseline_m} m) must be > 0")
    z = np.asarray(depth, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        disp = np.where(valid, float(focal_px) * float(baseline_m) / z - float(doffs), 0.0)
        ok = np.asarray(valid, bool) & np.isfinite(disp) & (disp > 0)
    return np.where(ok, disp, 0.0).astype(np.float32), ok
