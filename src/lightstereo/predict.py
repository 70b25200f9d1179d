"""The user-facing predictor: a rectified pair in (paths or arrays, any size), disparity, confidence,
depth and point clouds out.

    >>> predictor = StereoPredictor("lightstereo_s", weights="synthetic")
    >>> result = predictor("left.png", "right.png")
    >>> result.disparity.shape == result.left.shape[:2]
    True
    >>> depth = result.depth(focal_px=721.5, baseline=0.54)  # metres, inf where unknown

Conventions:
    * Images are RGB (file paths are decoded to RGB; arrays must already be RGB, not OpenCV's BGR).
    * Disparity is the left view's, in pixels, at the input resolution: ``x_right = x_left - d``.
    * Depth is ``f * B / (d + doffs)`` in the units of the baseline; a pixel with no depth (marked
      invalid by the left-right check, or with ``d + doffs <= 0``) has depth ``inf``. This matches the
      Middlebury PFM convention (``inf`` = unknown) used for the depth files that ``lightstereo predict``
      writes, and :meth:`lightstereo.data.io.Calibration.depth_from_disparity`.
"""
from __future__ import annotations

import importlib
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from .models.lightstereo import SIZE_MULTIPLE, LightStereo
from .pipeline.passes import NetworkPasses
from .pipeline.rows import RowOffset
from .pipeline.run import Pipeline
from .pipeline.scale import MIN_SIDE, scaled_size
from .pipeline.settings import PipelineConfig

__all__ = ["StereoPredictor", "StereoResult", "MIN_SIDE", "to_rgb_float", "estimate_peak_memory", "available_memory"]

BACKENDS = ("torch",)  # built in; the others live in lightstereo.backends
PREDICTOR_MODES = ("latency", "throughput")

# Peak memory of one forward pass, calibrated on lightstereo_s (CPU, float32, batch 1, through
# StereoPredictor at scale 1) by measuring the peak RSS increase of a subprocess at 11 sizes from 256x256
# to 1080x1920, 128x8192 and 512x1024 at max_disp 384: 570-680 B per padded pixel at max_disp 192 (814
# at 375x1242, whose padding and cropping copies add), growing by ~0.7 B/px per disparity step (M, L and
# H measured within 6 % of S at 512x1024 in an earlier calibration). The correlation is computed in tiles
# of D columns (models/cost_volume.py), so no buffer grows with W^2: the estimate is linear in the
# pixel count. The constants carry ~20 % head-room over the worst size seen.
_BYTES_PER_PIXEL = 600.0
_BYTES_PER_PIXEL_PER_DISP = 1.0
_FIXED_OVERHEAD = 64 * 2**20  # interpreter-side buffers, the padded inputs, the outputs
_MEMORY_HEADROOM = 0.85  # use at most this fraction of the available memory

# ------------------------------------------------------------------------------------------ images

def _load(image, name: str) -> np.ndarray:
    if isinstance(image, (str, os.PathLike)):
        from .data.io import read_image

        return read_image(image)
    if isinstance(image, torch.Tensor):
        image = image.detach().cpu().numpy()
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name} image: expected a file path or a numpy array, got {type(image).__name__}")
    return image


def to_rgb_float(image: np.ndarray, name: str = "image") -> np.ndarray:
    """Any supported image array -> float32 RGB ``[H, W, 3]`` in [0, 1].

    Args:
        image: ``[H, W]`` grey, ``[H, W, 1]``, ``[H, W, 3]`` RGB or ``[H, W, 4]`` RGBA (alpha dropped);
            uint8 (/255), uint16 (/65535) or float already in [0, 1].
        name: how the image is called in error messages.

    Raises:
        ValueError: another shape or dtype, or float values outside [0, 1].
    """
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim == 3 and a.shape[2] == 4:
        a = a[..., :3]
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)):
        raise ValueError(f"{name} image: expected [H, W] grey, [H, W, 3] RGB or [H, W, 4] RGBA, "
                         f"got shape {a.shape}")
    if a.dtype == np.uint8:
        f = a.astype(np.float32) / np.float32(255.0)
    elif a.dtype == np.uint16:
        f = a.astype(np.float32) / np.float32(65535.0)
    elif np.issubdtype(a.dtype, np.floating):
        f = a.astype(np.float32)
        if not np.isfinite(f).all():
            raise ValueError(f"{name} image: float pixels must be finite")
        lo, hi = float(f.min()), float(f.max())
        if lo < 0.0 or hi > 1.0:
            raise ValueError(f"{name} image: float pixels must lie in [0, 1], got [{lo:g}, {hi:g}] "
                             f"(divide 8-bit values by 255)")
    else:
        raise ValueError(f"{name} image: unsupported pixel type {a.dtype} (use uint8, uint16 or float in [0, 1])")
    if f.ndim == 2:
        f = np.repeat(f[..., None], 3, axis=2)
    return np.ascontiguousarray(f)


def _check_pair(left: np.ndarray, right: np.ndarray) -> tuple[int, int]:
    if left.shape[:2] != right.shape[:2]:
        raise ValueError(f"left and right images differ in size: {left.shape[1]}x{left.shape[0]} vs "
                         f"{right.shape[1]}x{right.shape[0]} (width x height); the pair must be rectified "
                         f"at one resolution")
    h, w = left.shape[:2]
    if min(h, w) < MIN_SIDE:
        raise ValueError(f"image too small: {w}x{h} (width x height), each side must be at least {MIN_SIDE} px")
    return h, w


# ------------------------------------------------------------------------------------------ memory

def _padded(n: int) -> int:
    return -(-int(n) // SIZE_MULTIPLE) * SIZE_MULTIPLE


def estimate_peak_memory(height: int, width: int, max_disp: int = 192) -> int:
    """Estimated peak memory of one forward pass, in bytes (see the calibration notes in the source).

    Args:
        height, width: the input size in pixels (padding to a multiple of 32 is accounted for).
        max_disp: the model's disparity range in pixels.
    """
    h, w = _padded(height), _padded(width)
    return int(h * w * (_BYTES_PER_PIXEL + _BYTES_PER_PIXEL_PER_DISP * max_disp) + _FIXED_OVERHEAD)


def _cgroup_memory_left() -> int | None:
    # A container's limit can be far below what /proc/meminfo reports for the host.
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
    except (OSError, ValueError):
        return None
    if limit == "max":
        return None
    try:
        return max(0, int(limit) - used)
    except ValueError:
        return None


def available_memory(device: torch.device | str = "cpu") -> int | None:
    """Bytes the next forward pass may use on ``device``, or None when it cannot be told.

    CPU: psutil's ``available`` when psutil is installed, else ``MemAvailable`` from /proc/meminfo,
    lowered to the cgroup's remaining limit inside a container. CUDA: ``torch.cuda.mem_get_info``.
    """
    device = torch.device(device)
    if device.type == "cuda":
        free, _ = torch.cuda.mem_get_info(device)
        return int(free)
    if device.type != "cpu":
        return None
    avail = None
    try:
        import psutil

        avail = int(psutil.virtual_memory().available)
    except ImportError:
        try:
            for line in Path("/proc/meminfo").read_text().splitlines():
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
                    break
        except (OSError, ValueError, IndexError):
            avail = None
    cgroup = _cgroup_memory_left()
    if cgroup is not None:
        avail = cgroup if avail is None else min(avail, cgroup)
    return avail


def _downscale_needed(height: int, width: int, max_disp: int, budget: float) -> float:
    """Smallest factor s such that a (height/s) x (width/s) pair fits in ``budget`` bytes."""
    def fits(s: float) -> bool:
        return estimate_peak_memory(max(1, int(height / s)), max(1, int(width / s)), max_disp) <= budget

    lo, hi = 1.0, 2.0
    while not fits(hi):
        hi *= 2.0
        if hi > 1e4:  # even a one-pixel image does not fit: the fixed overhead alone is too much
            return math.inf
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    return hi


# ---------------------------------------------------------------------------------------- results

@dataclass
class StereoResult:
    """What :class:`StereoPredictor` returns for one pair, at the input resolution.

    Attributes:
        disparity: float32 ``[H, W]``, left-view disparity in pixels.
        confidence: float32 ``[H, W]`` in [0, 1]: the matching distribution's mass within one candidate
            of its peak (1 = sharp and unimodal).
        valid: bool ``[H, W]``: False where the left-right check rejected the pixel; all True when the
            check was not run.
        left: uint8 ``[H, W, 3]`` RGB left image (for colouring points).
        disparity_right: float32 ``[H, W]`` right-view disparity when the mirrored pass ran (``lr_check``,
            ``refine="lr"`` or the fusion), else None.
        scale: the factor the pair was resized by for the network (1.0: its own size); the maps above
            are always at the input resolution, in input pixels.
        row_offset: the pair's measured vertical offset (:class:`lightstereo.pipeline.rows.RowOffset`) when the
            predictor checks rows and enough corners tracked, else None.
        row_shift: the vertical shift applied to the right view before matching (px; 0.0: none).
        row_tilt: the tilt applied with it (px from the left edge to the right, as
            :func:`lightstereo.pipeline.rows.shift_rows` takes it; 0.0: none).
        denoised: the noise (grey levels) for which both views were smoothed before the network
            (``denoise="auto"``, or the level given); 0.0: the views were matched as given.
        fused: the share of pixels where the fusion took SGBM's answer (pasted, or as a seed of the
            second refinement); 0.0: none.
        timings: milliseconds of each stage that ran (:data:`lightstereo.pipeline.run.STAGES`).
    """

    disparity: np.ndarray
    confidence: np.ndarray
    valid: np.ndarray
    left: np.ndarray
    disparity_right: np.ndarray | None = None
    scale: float = 1.0
    row_offset: RowOffset | None = None
    row_shift: float = 0.0
    row_tilt: float = 0.0
    denoised: float = 0.0
    fused: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return self.disparity.shape

    def depth(self, focal_px: float, baseline: float, doffs: float = 0.0) -> np.ndarray:
        """Depth ``focal_px * baseline / (disparity + doffs)``, float32 ``[H, W]``.

        Args:
            focal_px: focal length in pixels (of the images given to the predictor).
            baseline: camera distance; the depth comes out in its unit (metres, millimetres ...).
            doffs: principal-point offset ``cx_right - cx_left`` in pixels (Middlebury's ``doffs``; 0
                for KITTI).

        Returns:
            ``inf`` where there is no depth: invalid pixels and ``disparity + doffs <= 0``.
        """
        if not focal_px > 0 or not baseline > 0:
            raise ValueError(f"focal length and baseline must be positive, got {focal_px} and {baseline}")
        denom = self.disparity.astype(np.float64) + float(doffs)
        ok = self.valid & np.isfinite(denom) & (denom > 0)
        depth = np.full(self.disparity.shape, np.inf, dtype=np.float64)
        depth[ok] = float(focal_px) * float(baseline) / denom[ok]
        return depth.astype(np.float32)

    def point_cloud(self, focal_px: float, baseline: float, cx: float, cy: float, doffs: float = 0.0,
                    max_depth: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Back-project the pixels that have a depth into the left camera's frame.

        Pinhole model with square pixels: ``X = (u - cx) * Z / f``, ``Y = (v - cy) * Z / f``, ``Z`` the
        depth; X to the right, Y down, Z forward (OpenCV's camera frame), in the units of ``baseline``.
        Pixel ``(u, v)`` is the column and row of the pixel centre.

        Args:
            focal_px, baseline, doffs: as for :meth:`depth`.
            cx, cy: principal point of the left view, pixels.
            max_depth: drop points farther than this (units of ``baseline``).

        Returns:
            ``(xyz, rgb)``: float32 ``[N, 3]`` and uint8 ``[N, 3]``, one row per pixel with a finite
            depth (row-major pixel order).
        """
        z = self.depth(focal_px, baseline, doffs)
        keep = np.isfinite(z)
        if max_depth is not None:
            keep &= z <= max_depth
        v, u = np.nonzero(keep)
        zk = z[keep].astype(np.float64)
        x = (u - float(cx)) * zk / float(focal_px)
        y = (v - float(cy)) * zk / float(focal_px)
        xyz = np.stack([x, y, zk], axis=1).astype(np.float32)
        return xyz, np.ascontiguousarray(self.left[keep])


# -------------------------------------------------------------------------------------- predictor

def _adapted_from(path: Path) -> str | None:
    """The weights a ``lightstereo adapt`` file was fine-tuned from (its ``adapted_from`` metadata), or
    None for any other file."""
    if path.suffix != ".safetensors" or not path.is_file():
        return None
    from safetensors import safe_open

    try:
        with safe_open(str(path), framework="pt") as f:
            return (f.metadata() or {}).get("adapted_from")
    except Exception:  # noqa: BLE001 - not ours to judge here: the weights loaded already
        return None


class StereoPredictor:
    """Run LightStereo and the pipeline around it on rectified pairs of any size.

    ``StereoPredictor()`` runs exactly what ``lightstereo predict`` runs: the package's weights, the
    fastest installed backend, and the default pipeline (:class:`~lightstereo.pipeline.PipelineConfig`:
    rows fixed, noisy plain pairs denoised, ``auto`` scale, left-right refinement, SGBM fusion with
    planes). ``StereoPredictor(pipeline="network")`` is the network alone, at the pair's own size.

    Args:
        model: a registered variant name (``lightstereo_s|m|l|h``) or an already built
            :class:`~lightstereo.models.lightstereo.LightStereo` (then ``weights`` and ``max_disp`` are
            taken from it and must be left at their defaults).
        weights: a checkpoint path or a registered weights tag; None takes the weights shipped with
            the package for this variant (:func:`lightstereo.models.registry.default_weights`) and,
            when there are none, warns that the network is untrained.
        device: ``auto`` (CUDA when available), ``cpu``, ``cuda``, ``cuda:1`` ...
        max_disp: disparity search range in pixels (multiple of 4).
        backend: ``auto`` (the fastest installed for the device: OpenVINO or ONNX Runtime on a CPU,
            PyTorch on a GPU; :func:`lightstereo.backends.resolve_auto`), ``torch``, or another backend of
            :mod:`lightstereo.backends`.
        precision: ``fp32``, ``bf16``, ``fp16`` or ``int8``, as the backend supports
            (:data:`lightstereo.backends.BACKEND_PRECISIONS`); None: the backend's default.
        mode: ``latency`` (one call at a time, each on every thread) or ``throughput`` (OpenVINO's
            THROUGHPUT hint and a pool of infer requests: the predictor may then be called from
            :attr:`requests` threads at once, each call blocking only its own thread).
        check_memory: estimate the peak memory before running and refuse pairs that would not fit
            (``scale="auto"`` lowers its upsampling to what fits).
        pipeline: the stages around the network: a :class:`~lightstereo.pipeline.PipelineConfig` or a
            preset's name (``default``, ``network``).
        rows, denoise, scale, refine, fuse, lr_check, lr_threshold: change one field of ``pipeline``
            (None: as it says); see :class:`~lightstereo.pipeline.PipelineConfig`.

    Attributes:
        model: the network (eval mode, on ``device``).
        device: the resolved ``torch.device``.
        weights: the weights given or chosen (None when untrained).
        untrained: True when the network runs on random weights.
        pipeline: the configuration that runs, with ``fuse="auto"`` resolved to ``planes`` or ``off``.
        mode: ``latency`` or ``throughput``.

    Calling one predictor from several threads at once is safe: the size-adaptive backend builds each
    input shape once, under a lock, and OpenVINO hands each call its own infer request; how many calls
    actually run in parallel is :attr:`requests`.
    """

    def __init__(self, model: str | LightStereo = "lightstereo_s", *, weights: str | os.PathLike | None = None,
                 device: str | torch.device = "auto", max_disp: int = 192, backend: str = "auto",
                 precision: Literal["fp32", "bf16", "fp16", "int8"] | None = None,
                 mode: Literal["latency", "throughput"] = "latency", check_memory: bool = True,
                 pipeline: PipelineConfig | str = "default",
                 rows: Literal["off", "check", "fix"] | None = None,
                 denoise: Literal["off", "auto"] | float | None = None,
                 scale: Literal["auto"] | float | None = None,
                 refine: Literal["off", "lr"] | None = None,
                 fuse: Literal["off", "planes", "auto"] | None = None,
                 lr_check: bool | None = None, lr_threshold: float | None = None) -> None:
        from .models import create_model
        from .models.lightstereo import canonical_name
        from .models.registry import default_weights
        from .utils import resolve_device

        config = PipelineConfig.preset(pipeline) if isinstance(pipeline, str) else pipeline
        if not isinstance(config, PipelineConfig):
            raise ValueError(f"pipeline must be a PipelineConfig or a preset's name, got {type(pipeline).__name__}")
        changes = {k: v for k, v in dict(rows=rows, denoise=denoise, scale=scale, refine=refine, fuse=fuse,
                                         lr_check=lr_check, lr_threshold=lr_threshold).items() if v is not None}
        config = config.replace(**changes) if changes else config
        self.device = resolve_device(str(device)) if not isinstance(device, torch.device) else device
        backend = str(backend).lower()
        if mode not in PREDICTOR_MODES:
            raise ValueError(f"unknown mode {mode!r}; choose from {', '.join(PREDICTOR_MODES)}")
        self.mode = mode
        backends_module = None
        if backend not in BACKENDS or precision not in (None, "fp32") or mode != "latency":
            # Other backends (ONNX Runtime, OpenVINO ...) and reduced precision live in lightstereo.backends.
            try:
                backends_module = importlib.import_module(f"{__package__}.backends")
            except ModuleNotFoundError as exc:
                if exc.name != f"{__package__}.backends":
                    raise ValueError(f"backend {backend!r} needs the module {exc.name!r}, which is not "
                                     f"installed") from exc
                raise ValueError(f"unknown backend {backend!r}; available: {', '.join(BACKENDS)}") from None
        self.backend = backend
        if isinstance(model, LightStereo):
            if weights is not None or max_disp != 192:
                raise ValueError("pass weights and max_disp when building the model, not with a model instance")
            net = model
            self.weights = None
            self.untrained = False  # the caller built it and knows what it holds
        else:
            name = canonical_name(str(model))
            if weights is None:
                weights = default_weights(name, max_disp)
            self.weights = weights
            self.untrained = weights is None
            if self.untrained:
                warnings.warn(f"no trained weights for {name} in this installation: the network is UNTRAINED "
                              f"(random weights) and its disparities are meaningless; give weights (a checkpoint "
                              f"path or a tag: --weights PATH_OR_TAG, see `lightstereo models`)",
                              UserWarning, stacklevel=2)
            net = create_model(name, weights=weights, max_disp=max_disp)
        self.model = net.eval().to(self.device)
        self.config = self.model.config
        self.max_disp = self.config.max_disp
        self.check_memory_enabled = bool(check_memory)
        self._backend = None
        if backends_module is not None:
            # Raises for a throughput mode on a backend that runs one call at a time (auto included,
            # where it picks another backend), before anything is built.
            self._backend = backends_module.create_backend(backend, self.model, self.device, precision=precision,
                                                           mode=mode)
        # The passes look the inference core up at each call, so that it can be swapped (tests do).
        self._passes = NetworkPasses(lambda left, right: self._infer_tensors(left, right))
        self.pipeline = config

    @property
    def pipeline(self) -> PipelineConfig:
        """The pipeline that runs (``fuse="auto"`` resolved). Assign a :class:`PipelineConfig` to change it
        (``video`` does, once it has measured the camera's rows and noise)."""
        return self._pipeline.config

    @pipeline.setter
    def pipeline(self, config: PipelineConfig) -> None:
        if config.fuse == "auto":  # the fusion's model was fitted to the errors of the shipped weights
            fitted = (self._runs_weights("lightstereo_s", "synthetic")
                      or self._runs_weights("lightstereo_s", "synthetic", adapted=True))
            config = config.replace(fuse="planes" if fitted else "off")
        self._pipeline = Pipeline(config, self._passes, self.max_disp,
                                  fits=self._fits if self.check_memory_enabled else None)

    @property
    def requests(self) -> int:
        """How many calls may usefully run at once from different threads (1 but in throughput mode)."""
        return int(getattr(self._backend, "requests", 1)) if self.mode == "throughput" else 1

    def prepare(self, height: int, width: int) -> int:
        """Build the backend for pairs of ``height x width`` pixels now rather than at the first call.

        The network's input is the pair resized by a fixed ``scale`` (``auto``: its first pass, at scale 1)
        and padded to a multiple of 32. A compiled backend (OpenVINO, ONNX Runtime) says only once built
        how many requests it runs at once.

        Returns:
            :attr:`requests` for that size.
        """
        build = getattr(self._backend, "backend_for", None)
        if build is not None:
            scale = self.pipeline.scale if isinstance(self.pipeline.scale, float) else 1.0
            sh, sw = scaled_size(height, width, scale)
            build(1, _padded(sh), _padded(sw))
        return self.requests

    # -- memory ------------------------------------------------------------------------------------
    def estimate_memory(self, height: int, width: int) -> int:
        """Estimated peak bytes of one pair of ``height x width`` pixels (see :func:`estimate_peak_memory`)."""
        return estimate_peak_memory(height, width, self.max_disp)

    def check_memory(self, height: int, width: int) -> None:
        """Raise ``MemoryError`` when a ``height x width`` pair would not fit in the available memory.

        A fixed ``scale`` is accounted for (the network sees the resized pair); with ``"auto"`` the
        input size is checked and the automatic factor is lowered to what fits. The message says by
        which factor to downscale both images. Does nothing when the available memory cannot be told
        (e.g. on MPS).
        """
        scale = self.pipeline.scale
        if isinstance(scale, float) and scale != 1.0:
            sh, sw = scaled_size(height, width, scale)
            try:
                self._check_memory_at(sh, sw)
            except MemoryError as exc:
                raise MemoryError(f"at scale {scale:g}, {exc}") from None
            return
        self._check_memory_at(height, width)

    def _fits(self, height: int, width: int) -> bool:
        avail = available_memory(self.device)
        return avail is None or self.estimate_memory(height, width) <= avail * _MEMORY_HEADROOM

    def _check_memory_at(self, height: int, width: int) -> None:
        avail = available_memory(self.device)
        if avail is None:
            return
        need = self.estimate_memory(height, width)
        budget = avail * _MEMORY_HEADROOM
        if need <= budget:
            return
        factor = _downscale_needed(height, width, self.max_disp, budget)
        gib = 2.0**30
        if math.isinf(factor):
            raise MemoryError(f"not enough memory on {self.device}: {avail / gib:.2f} GiB available, and even a "
                              f"tiny image needs more")
        factor = math.ceil(factor * 100) / 100
        raise MemoryError(
            f"a {width}x{height} pair needs about {need / gib:.1f} GiB on {self.device} but only "
            f"{avail / gib:.1f} GiB is available: downscale both images by at least {factor:.2f}x "
            f"(to about {int(width / factor)}x{int(height / factor)} px) and multiply the disparity by {factor:.2f}")

    # -- inference ---------------------------------------------------------------------------------
    def _infer_tensors(self, left: torch.Tensor, right: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The inference core: padded, normalised ``[B, 3, H, W]`` (H, W multiples of 32) ->
        ``(disparity, confidence)`` ``[B, 1, H, W]`` on the CPU. Every backend plugs in here."""
        if self._backend is not None:
            run = getattr(self._backend, "infer", self._backend)
            disp, conf = run(left, right)
            return torch.as_tensor(disp).float().cpu(), torch.as_tensor(conf).float().cpu()
        with torch.inference_mode():
            disp, conf = self.model.infer(left.to(self.device), right.to(self.device))
        return disp.float().cpu(), conf.float().cpu()

    def __call__(self, left, right) -> StereoResult:
        """Predict the left view's disparity of a rectified pair, through every stage of :attr:`pipeline`.

        Args:
            left, right: file paths or arrays (uint8 / uint16 / float in [0, 1]; grey, RGB or RGBA);
                both of one size, at least 32 px on each side.

        Returns:
            :class:`StereoResult` at the input resolution.

        Raises:
            FileNotFoundError: a path does not exist.
            ValueError: not an image, unsupported pixel format, sizes differ, an image smaller than 32 px.
            MemoryError: the pair would not fit in memory (the message says how far to downscale).
        """
        left_rgb = to_rgb_float(_load(left, "left"), "left")
        right_rgb = to_rgb_float(_load(right, "right"), "right")
        h, w = _check_pair(left_rgb, right_rgb)
        if self.check_memory_enabled:
            self.check_memory(h, w)
        out = self._pipeline(left_rgb, right_rgb)
        return StereoResult(disparity=out.disparity, confidence=out.confidence, valid=out.valid,
                            left=np.rint(left_rgb * 255.0).astype(np.uint8), disparity_right=out.disparity_right,
                            scale=out.scale, row_offset=out.row_offset, row_shift=out.row_shift,
                            row_tilt=out.row_tilt, denoised=out.denoised, fused=out.fused, timings=out.timings)

    def _runs_weights(self, model: str, tag: str, *, adapted: bool = False) -> bool:
        """Whether the network is ``model`` with the package's weights ``tag`` (by tag or by its file);
        ``adapted``: with weights ``lightstereo adapt`` fine-tuned from them (the file's ``adapted_from``
        metadata names them)."""
        from .models.registry import PACKAGE_WEIGHTS, weights_entry

        entry = weights_entry(tag)
        if self.weights is None or entry is None or self.config.name != model or self.config.max_disp != entry.max_disp:
            return False
        source = _adapted_from(Path(str(self.weights))) if adapted else str(self.weights)
        if source is None:
            return False
        if source == tag:
            return True
        path = Path(source)
        return path.is_file() and path.resolve() == (PACKAGE_WEIGHTS / entry.filename).resolve()

    def noise_level(self, left, right) -> float:
        """The noise, in grey levels, that ``denoise="auto"`` would smooth this pair for (0.0: none):
        the left view's estimate when it gates, else the estimate between the views after a pass at
        the input size (run only then). For a stream from one camera, measure it once and give it as
        ``denoise``: every later pair is then smoothed for it without a gate to read or a second pass
        (``lightstereo video`` does so). Arguments as for calling the predictor."""
        from .pipeline.denoise import between_noise_gate, left_noise_gate

        left_rgb = to_rgb_float(_load(left, "left"), "left")
        right_rgb = to_rgb_float(_load(right, "right"), "right")
        _check_pair(left_rgb, right_rgb)
        config = self.pipeline.noise
        if not config.gate:
            return 0.0
        noise = left_noise_gate(left_rgb, config)
        if not noise:
            right_rgb = self._pipeline.rows(left_rgb, right_rgb)[0]  # as the pair would be matched
            noise = between_noise_gate(left_rgb, right_rgb, self._passes(left_rgb, right_rgb, 1.0).disparity, config)
        return float(noise)

    def auto_scale(self, disparity: np.ndarray) -> float:
        """The factor ``scale="auto"`` picks for a pair whose unscaled disparity is ``disparity``
        (:func:`lightstereo.pipeline.scale.auto_scale` with this predictor's range and memory)."""
        from .pipeline.scale import auto_scale

        return auto_scale(disparity, self.max_disp, self.pipeline.scaling,
                          self._fits if self.check_memory_enabled else None)
