"""Inference backends behind the predictor: eager PyTorch, torch.compile, CUDA graphs, ONNX Runtime, OpenVINO.

Every backend is built for one padded input size and called as ``backend(left, right) -> (disparity,
confidence)`` on ImageNet-normalised float ``[1, 3, H, W]`` tensors; both outputs are float32
``[1, 1, H, W]`` torch tensors (confidence is ``None`` when built with ``with_confidence=False``).

Compiled artefacts (ONNX files, OpenVINO IR and OpenVINO's compiled blobs, inductor's kernels) are cached
under ``~/.cache/lightstereo`` (``$LIGHTSTEREO_CACHE`` overrides) in a folder named by a hash of the
model name, max_disp, the weights, the size, the precision, the backend and the library versions, so a
second run skips export and compilation.

``auto`` picks, for the device: CUDA -> eager PyTorch (fp32, folded, channels-last); CPU -> OpenVINO
(bf16 when the CPU computes bf16 natively, as OpenVINO itself defaults to: AMX or AVX512_BF16, unless
the network has depthwise layers that oneDNN's bf16 kernel hangs on there,
:func:`lightstereo.hardware.openvino_bf16_hazard`; else fp32), else ONNX Runtime, else PyTorch.
"""
from __future__ import annotations

import hashlib
import importlib
import json
import os
import queue
import shutil
import threading
import tempfile
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from . import hardware
from .ov_runtime import openvino_core

BACKENDS = ("torch", "torch-compile", "cuda-graphs", "onnxruntime", "openvino")
BACKEND_PRECISIONS: dict[str, tuple[str, ...]] = {
    "torch": ("fp32", "bf16", "fp16"),
    "torch-compile": ("fp32", "bf16", "fp16"),
    "cuda-graphs": ("fp32", "bf16", "fp16"),
    "onnxruntime": ("fp32",),
    "openvino": ("fp32", "bf16", "int8"),
}
# Part of every cache key: raised whenever the exported graph changes for the same weights and libraries
# (2: the cost volume gathers its band instead of a pad / slice skew; 3: the upsampling broadcasts its
# neighbours instead of an Interpolate, and int8 keeps the attention float), so no stale graph is reused.
CACHE_VERSION = "3"


class PerformanceWarning(UserWarning):
    """A requested setting works but is slow or not what it says on this machine."""


def _warn_emulated_bf16(name: str, precision: str, device: torch.device) -> None:
    if precision != "bf16" or device.type != "cpu" or hardware.has_native_bf16():
        return
    if name == "openvino":
        message = ("OpenVINO runs bf16 as fp32 on this CPU (it has no AMX / AVX512_BF16): same speed and "
                   "output as fp32")
    else:
        message = (f"bf16 on this CPU (no AMX / AVX512_BF16) is emulated: the {name} backend runs several times "
                   f"slower than in fp32 (19x on a 2-core AVX2-only EPYC); use fp32, or the auto backend")
    warnings.warn(message, PerformanceWarning, stacklevel=3)


def available_backends(device: str | torch.device = "cpu") -> list[str]:
    """Backends usable here for ``device`` (installed packages, CUDA for cuda-graphs)."""
    dev = torch.device(device)
    out = ["torch", "torch-compile"]
    if dev.type == "cuda":
        out.append("cuda-graphs")
    if hardware.is_installed("onnxruntime") and hardware.is_installed("onnx"):
        out.append("onnxruntime")
    if hardware.is_installed("openvino") and dev.type == "cpu" and hardware.is_installed("onnx"):
        out.append("openvino")
    return out


def default_precision(name: str, device: str | torch.device = "cpu", model: nn.Module | None = None) -> str:
    """The precision a backend runs at when none is asked for (what the predictor uses).

    OpenVINO: bf16 where the CPU computes it natively, unless
    :func:`lightstereo.hardware.openvino_bf16_hazard` says that it would hang there for ``model``; fp32 otherwise.
    """
    if name == "openvino":
        return "bf16" if hardware.has_native_bf16() and hardware.openvino_bf16_hazard(model) is None else "fp32"
    return "fp32"


def resolve_auto(device: str | torch.device = "cpu", model: nn.Module | None = None) -> tuple[str, str]:
    """``(backend, precision)`` that ``auto`` stands for on this machine (for ``model``, when given)."""
    dev = torch.device(device)
    avail = available_backends(dev)
    if dev.type == "cpu":
        for name in ("openvino", "onnxruntime"):
            if name in avail:
                return name, default_precision(name, dev, model)
    return "torch", "fp32"


# ------------------------------------------------------------------------------------------ cache

def cache_root(cache_dir: str | os.PathLike | None = None) -> Path:
    """``cache_dir``, else ``$LIGHTSTEREO_CACHE``, else ``~/.cache/lightstereo``."""
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get("LIGHTSTEREO_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "lightstereo"


def weights_hash(model: nn.Module) -> str:
    """SHA-256 (first 16 hex digits) of the state dict: names, dtypes, shapes and values."""
    h = hashlib.sha256()
    for k, v in model.state_dict().items():
        t = v.detach().cpu().contiguous()
        h.update(f"{k}:{t.dtype}:{tuple(t.shape)};".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()[:16]


def _library_versions() -> dict[str, str]:
    out = {"torch": torch.__version__}
    for mod in ("onnx", "onnxruntime", "openvino"):
        if hardware.is_installed(mod):
            try:
                out[mod] = importlib.import_module(mod).__version__
            except Exception:  # a broken install should not stop the key from being computed
                out[mod] = "?"
    return out


def cache_key(model: nn.Module, backend: str, height: int, width: int, precision: str,
              extra: dict | None = None) -> str:
    """Folder name for one compiled artefact: ``<model>-<H>x<W>-<backend>-<precision>-<hash>``."""
    cfg = getattr(model, "config", None)
    name = getattr(cfg, "name", type(model).__name__)
    facts = {"v": CACHE_VERSION, "name": name, "max_disp": getattr(cfg, "max_disp", None),
             "weights": weights_hash(model), "size": [height, width], "precision": precision,
             "backend": backend, "libs": _library_versions(), "extra": extra or {}}
    digest = hashlib.sha256(json.dumps(facts, sort_keys=True).encode()).hexdigest()[:16]
    return f"{name}-{height}x{width}-{backend}-{precision}-{digest}"


def _publish_dir(tmp: Path, final: Path) -> None:
    """Move a finished artefact folder into the cache; a concurrent writer's copy wins harmlessly."""
    try:
        os.replace(tmp, final)
    except OSError:  # final exists (another process was faster) and is not empty
        shutil.rmtree(tmp, ignore_errors=True)


# ------------------------------------------------------------------------------------------ backends

class Backend:
    """Base class: ``backend(left, right) -> (disparity, confidence_or_None)``.

    Attributes:
        name, precision: what runs. device: where the inputs are expected.
        height, width: the padded input size it was built for (pixels).
        cache_dir: folder of its cached artefacts (None when nothing is cached).
        cache_hit: whether the artefacts came from the cache.
    """

    name = "base"

    def __init__(self, device: torch.device, height: int, width: int, precision: str, with_confidence: bool) -> None:
        self.device = device
        self.height = height
        self.width = width
        self.precision = precision
        self.with_confidence = with_confidence
        self.cache_dir: Path | None = None
        self.cache_hit = False

    batch: int | None = None  # fixed batch of static graphs; None = any

    def _check(self, left: torch.Tensor, right: torch.Tensor) -> None:
        want = (self.height, self.width)
        b = "B" if self.batch is None else self.batch
        if (left.shape != right.shape or left.dim() != 4 or left.shape[1] != 3 or tuple(left.shape[-2:]) != want
                or (self.batch is not None and left.shape[0] != self.batch)):
            raise ValueError(f"{self.name} backend was built for [{b}, 3, {want[0]}, {want[1]}] inputs, got "
                             f"{tuple(left.shape)} and {tuple(right.shape)}")

    def __call__(self, left: torch.Tensor, right: torch.Tensor):
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name}, {self.precision}, {self.height}x{self.width}, {self.device})"


_TORCH_DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}


class TorchBackend(Backend):
    """Eager PyTorch on a folded (BN merged into convs), channels-last copy of the network.

    Reduced precision runs the convolutions in bf16/fp16 and the softmaxes, soft-argmax and upsampling in
    float32 (:func:`lightstereo.models.stages.staged_forward`).
    """

    name = "torch"

    def __init__(self, model: nn.Module, device: torch.device, height: int, width: int, precision: str = "fp32",
                 with_confidence: bool = True, optimize: bool = True) -> None:
        super().__init__(device, height, width, precision, with_confidence)
        from .export import ExportableStereo
        from .models.folding import optimize_for_inference

        if device.type == "cuda":
            torch.backends.cudnn.benchmark = True  # one fixed size per backend: autotuning pays off
        base = model.eval().to(device)
        if optimize:
            example = tuple(torch.zeros(1, 3, 64, 64, device=device) for _ in range(2))
            # channels-last: oneDNN's (CPU) and the tensor cores' (CUDA) preferred layout.
            base = optimize_for_inference(base, channels_last=True, example=example)
        self.optimized = optimize
        self.module = ExportableStereo(base, precision, with_confidence).eval()

    def _prepare(self, x: torch.Tensor) -> torch.Tensor:
        x = x.to(self.device, torch.float32, non_blocking=True)
        return x.contiguous(memory_format=torch.channels_last) if self.optimized else x

    @torch.inference_mode()
    def __call__(self, left, right):
        self._check(left, right)
        out = self.module(self._prepare(left), self._prepare(right))
        if self.with_confidence:
            return out[0].contiguous(), out[1].contiguous()
        return out.contiguous(), None


class TorchCompileBackend(TorchBackend):
    """``torch.compile`` (inductor) of the folded network, for a fixed size.

    Kernels are cached by inductor under the cache folder (``TORCHINDUCTOR_CACHE_DIR``), so a second process
    compiles much faster. On CPU, inductor needs a C++ compiler.
    """

    name = "torch-compile"

    def __init__(self, model, device, height, width, precision="fp32", with_confidence=True,
                 cache_dir: str | os.PathLike | None = None, mode: str | None = None) -> None:
        super().__init__(model, device, height, width, precision, with_confidence)
        root = cache_root(cache_dir) / "inductor"
        root.mkdir(parents=True, exist_ok=True)
        os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(root))
        self.cache_dir = Path(os.environ["TORCHINDUCTOR_CACHE_DIR"])
        # "default": bounded compile time (max-autotune takes many minutes per variant); CUDA graphs
        # are their own backend.
        mode = mode or "default"
        self.module = torch.compile(self.module, mode=mode, dynamic=False, fullgraph=False)
        self.mode = mode


class CudaGraphsBackend(TorchBackend):
    """The folded network captured once into a CUDA graph and replayed (no per-kernel launch cost)."""

    name = "cuda-graphs"

    def __init__(self, model, device, height, width, precision="fp32", with_confidence=True) -> None:
        if device.type != "cuda" or not torch.cuda.is_available():
            raise ValueError("the cuda-graphs backend needs a CUDA device (use --device cuda on a machine with a GPU)")
        super().__init__(model, device, height, width, precision, with_confidence)
        shape = (1, 3, height, width)
        self._left = torch.zeros(shape, device=device).contiguous(memory_format=torch.channels_last)
        self._right = torch.zeros(shape, device=device).contiguous(memory_format=torch.channels_last)
        stream = torch.cuda.Stream(device)
        stream.wait_stream(torch.cuda.current_stream(device))
        with torch.inference_mode():
            with torch.cuda.stream(stream):  # warm-up on a side stream, as capture requires
                for _ in range(3):
                    self.module(self._left, self._right)
            torch.cuda.current_stream(device).wait_stream(stream)
            self.graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(self.graph):
                self._out = self.module(self._left, self._right)

    @torch.inference_mode()
    def __call__(self, left, right):
        self._check(left, right)
        self._left.copy_(left)
        self._right.copy_(right)
        self.graph.replay()
        disp, conf = self._out if self.with_confidence else (self._out, None)
        # Clones: the next replay overwrites the static output buffers.
        return disp.clone(), (conf.clone() if conf is not None else None)


def _cached_onnx(model: nn.Module, root: Path, key: str, height: int, width: int,
                 with_confidence: bool, batch: int = 1) -> tuple[Path, bool]:
    """Path of the cached fp32 static-size ONNX graph (exported on a miss) and whether it was a hit."""
    from .export import export_onnx
    from .models.folding import fold_batchnorm

    final = root / key
    path = final / "model.onnx"
    if path.is_file():
        return path, True
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{key}."))
    try:
        # Folded first: the exported graph then has no BatchNormalization nodes to fuse at load time.
        export_onnx(fold_batchnorm(model.eval().cpu()), tmp / "model.onnx", height, width,
                    with_confidence=with_confidence, batch=batch)
        _publish_dir(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path, False


class OnnxRuntimeBackend(Backend):
    """ONNX Runtime on the exported fp32 graph (CUDA execution provider when the device is CUDA)."""

    name = "onnxruntime"

    def __init__(self, model, device, height, width, precision="fp32", with_confidence=True,
                 cache_dir=None, threads: int | None = None, batch: int = 1) -> None:
        super().__init__(device, height, width, precision, with_confidence)
        import onnxruntime as ort

        self.batch = batch
        root = cache_root(cache_dir)
        # The same fp32 graph serves OpenVINO: one "onnx" entry for both.
        key = cache_key(model, "onnx", height, width, "fp32", {"confidence": with_confidence, "batch": batch})
        path, self.cache_hit = _cached_onnx(model, root, key, height, width, with_confidence, batch)
        self.cache_dir = path.parent
        opts = ort.SessionOptions()
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.intra_op_num_threads = threads or torch.get_num_threads()
        providers = ["CPUExecutionProvider"]
        if device.type == "cuda" and "CUDAExecutionProvider" in ort.get_available_providers():
            providers.insert(0, "CUDAExecutionProvider")
        self.session = ort.InferenceSession(str(path), opts, providers=providers)
        self.outputs = ["disparity", "confidence"] if with_confidence else ["disparity"]

    def __call__(self, left, right):
        self._check(left, right)
        feeds = {"left": _as_numpy(left), "right": _as_numpy(right)}
        outs = self.session.run(self.outputs, feeds)
        disp = torch.from_numpy(outs[0])
        return disp, (torch.from_numpy(outs[1]) if self.with_confidence else None)


def _as_numpy(x: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(x.detach().to("cpu", torch.float32).numpy())


class OpenVINOBackend(Backend):
    """OpenVINO CPU plugin, compiled for one size.

    ``bf16`` uses the CPU's bf16 units; ``int8`` is the graph quantised by
    :func:`lightstereo.export.quantize_openvino_int8` (calibrated on synthetic pairs at this size). The IR is
    converted from the cached ONNX graph and saved in the cache; OpenVINO's own model cache (``CACHE_DIR``)
    keeps the compiled blob, so the second start skips compilation too.

    ``mode="latency"`` (the default) runs one stream: each call uses every thread. ``mode="throughput"``
    compiles with OpenVINO's THROUGHPUT hint (several streams, each on a share of the threads) and keeps
    :attr:`requests` infer requests: the backend may then be called from that many threads at once (as
    ``lightstereo.video.run_pipeline(..., requests=backend.requests)`` does), each call blocking only its
    own thread, so that frames in flight overlap.

    Attributes:
        mode: ``latency`` or ``throughput``.
        requests: how many calls can usefully run at once (1 in latency mode; OpenVINO's
            ``OPTIMAL_NUMBER_OF_INFER_REQUESTS`` in throughput mode).
        streams: the compiled model's ``NUM_STREAMS``.
    """

    name = "openvino"

    def __init__(self, model, device, height, width, precision="fp32", with_confidence=True,
                 cache_dir=None, threads: int | None = None, calibration=None, batch: int = 1,
                 mode: str = "latency") -> None:
        if device.type != "cpu":
            raise ValueError(f"the openvino backend runs on the CPU, not {device} (use --device cpu)")
        super().__init__(device, height, width, precision, with_confidence)
        self.batch = batch
        from .export import openvino_config

        config = openvino_config(precision, threads or torch.get_num_threads(), mode)  # checks mode first
        root = cache_root(cache_dir)
        extra = {"confidence": with_confidence, "batch": batch}
        if precision == "int8":
            extra["nncf"] = _nncf_version()
        key = cache_key(model, self.name, height, width, precision, extra)
        core = openvino_core()
        if calibration is not None:
            # A caller's own calibration set is not part of the cache key: build, compile, keep nothing.
            with tempfile.TemporaryDirectory() as tmp:
                xml = self._build_ir(model, root, Path(tmp), calibration)
                self.compiled = core.compile_model(str(xml), "CPU", config)
        else:
            final = root / key
            xml = final / "model.xml"
            self.cache_hit = xml.is_file()
            if not self.cache_hit:
                root.mkdir(parents=True, exist_ok=True)
                tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{key}."))
                try:
                    self._build_ir(model, root, tmp, None)
                    _publish_dir(tmp, final)
                finally:
                    shutil.rmtree(tmp, ignore_errors=True)
            self.cache_dir = final
            config["CACHE_DIR"] = str(final / "blobs")
            self.compiled = core.compile_model(str(xml), "CPU", config)
        self.mode = mode
        self.streams = int(self.compiled.get_property("NUM_STREAMS"))
        self.requests = 1 if mode == "latency" else max(1, int(self.compiled.get_property(
            "OPTIMAL_NUMBER_OF_INFER_REQUESTS")))
        # A pool of infer requests: each call takes a free one, so concurrent calls never share buffers.
        self._pool: queue.SimpleQueue = queue.SimpleQueue()
        for _ in range(self.requests):
            self._pool.put(self.compiled.create_infer_request())
        self._out_disp = self.compiled.output("disparity")
        self._out_conf = self.compiled.output("confidence") if with_confidence else None

    def _build_ir(self, model: nn.Module, root: Path, folder: Path, calibration) -> Path:
        """Write ``folder/model.xml`` from the cached fp32 ONNX graph (quantised for int8)."""
        import openvino as ov

        extra = {"confidence": self.with_confidence, "batch": self.batch}
        onnx_key = cache_key(model, "onnx", self.height, self.width, "fp32", extra)
        onnx_path, _ = _cached_onnx(model, root, onnx_key, self.height, self.width, self.with_confidence, self.batch)
        ov_model = ov.convert_model(str(onnx_path))
        if self.precision == "int8":
            from .export import calibration_pairs, quantize_openvino_int8

            if calibration is None:
                cfg = getattr(model, "config", None)
                calibration = calibration_pairs(self.height, self.width, max_disp=getattr(cfg, "max_disp", 192))
            ov_model = quantize_openvino_int8(ov_model, calibration, self.batch)
        xml = folder / "model.xml"
        ov.save_model(ov_model, str(xml), compress_to_fp16=False)
        return xml

    def __call__(self, left, right):
        self._check(left, right)
        feeds = {"left": _as_numpy(left), "right": _as_numpy(right)}
        request = self._pool.get()
        try:
            res = request.infer(feeds)  # releases the GIL: other threads' requests run meanwhile
            # Copies: the request's output buffers are reused by its next call.
            disp = torch.from_numpy(np.array(res[self._out_disp]))
            conf = torch.from_numpy(np.array(res[self._out_conf])) if self._out_conf is not None else None
        finally:
            self._pool.put(request)
        return disp, conf


def _nncf_version() -> str:
    try:
        return importlib.import_module("nncf").__version__
    except ImportError:
        return "missing"


class SizeAdaptiveBackend(Backend):
    """One backend per input shape, built on first use (the predictor sees many image sizes).

    Keeps the ``max_sizes`` most recently used shapes in memory; each shape's compiled artefacts are
    also in the on-disk cache, so coming back to an evicted size is quick. Safe to call from several
    threads (a shape is built once). :attr:`requests` is that of the last shape built; in throughput mode
    it is 2 before the first call (OpenVINO's choice on two cores), 1 in latency mode.
    """

    def __init__(self, name: str, model: nn.Module, device: torch.device, precision: str,
                 cache_dir=None, with_confidence: bool = True, threads: int | None = None, max_sizes: int = 4,
                 mode: str = "latency") -> None:
        super().__init__(device, 0, 0, precision, with_confidence)
        self.name = name
        self.model = model
        self._cache_root = cache_dir
        self.threads = threads
        self.max_sizes = max_sizes
        self.mode = mode
        self.requests = 1 if mode == "latency" else 2  # until the first shape is built and says
        self._by_shape: dict[tuple[int, int, int], Backend] = {}
        self._lock = threading.Lock()

    def backend_for(self, batch: int, height: int, width: int) -> Backend:
        key = (batch, height, width)
        with self._lock:
            if key in self._by_shape:
                self._by_shape[key] = self._by_shape.pop(key)  # most recently used last
                return self._by_shape[key]
            if len(self._by_shape) >= self.max_sizes:
                self._by_shape.pop(next(iter(self._by_shape)))
            with warnings.catch_warnings():  # said once, when this size-adaptive backend was created
                warnings.simplefilter("ignore", PerformanceWarning)
                built = create_backend(self.name, self.model, self.device, height, width, self.precision,
                                       self._cache_root, with_confidence=self.with_confidence,
                                       threads=self.threads, batch=batch, mode=self.mode)
            self._by_shape[key] = built
            self.requests = getattr(built, "requests", 1)
            return built

    def __call__(self, left, right):
        if left.shape != right.shape or left.dim() != 4:
            raise ValueError(f"left and right must be [B, 3, H, W] of one shape, got {tuple(left.shape)} "
                             f"and {tuple(right.shape)}")
        b, _, h, w = left.shape
        return self.backend_for(b, h, w)(left, right)

    def __repr__(self) -> str:
        return f"SizeAdaptiveBackend({self.name}, {self.precision}, {self.device}, sizes={list(self._by_shape)})"


def create_backend(name: str, model: nn.Module, device: str | torch.device = "cpu", height: int | None = None,
                   width: int | None = None, precision: str | None = None, cache_dir: str | os.PathLike | None = None,
                   *, with_confidence: bool = True, threads: int | None = None, batch: int = 1,
                   mode: str = "latency") -> Backend:
    """Build an inference backend.

    Args:
        name: one of :data:`BACKENDS`, or ``auto`` (see :func:`resolve_auto`).
        model: a :class:`~lightstereo.models.LightStereo` (not modified).
        device: ``cpu`` / ``cuda[:i]``.
        height, width: padded input size, multiples of 32 (pixels); None (both) = any size: a
            :class:`SizeAdaptiveBackend` that builds one backend per shape it is called with.
        precision: ``fp32``, ``bf16``, ``fp16`` or ``int8`` (see :data:`BACKEND_PRECISIONS`); None = the
            backend's default (:func:`default_precision`).
        cache_dir: root of the on-disk cache (default ``$LIGHTSTEREO_CACHE`` or ``~/.cache/lightstereo``).
        with_confidence: also compute the confidence map.
        threads: CPU threads for ONNX Runtime / OpenVINO (default: ``torch.get_num_threads()``).
        batch: batch size of the static ONNX Runtime / OpenVINO graphs (the torch backends take any).
        mode: ``latency`` or ``throughput``: OpenVINO's performance hint (see :class:`OpenVINOBackend`);
            every other backend runs one call at a time and takes ``latency`` only.

    Returns:
        A :class:`Backend`; ``backend.name`` and ``backend.precision`` say what was picked, and
        ``getattr(backend, "requests", 1)`` how many calls may run at once from different threads.

    Raises:
        ValueError: unknown name, unsupported precision, mode or device, the package is not installed, or
            OpenVINO bf16 asked for where it would hang (:func:`lightstereo.hardware.openvino_bf16_hazard`).
    """
    from .export import OPENVINO_MODES, check_size

    device = torch.device(device)
    if name == "auto":
        name, auto_precision = resolve_auto(device, model)
        precision = precision or auto_precision
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; choose from auto, {', '.join(BACKENDS)}")
    precision = precision or default_precision(name, device, model)
    if precision not in BACKEND_PRECISIONS[name]:
        raise ValueError(f"backend {name} supports precision {', '.join(BACKEND_PRECISIONS[name])}, not {precision!r}")
    if mode not in OPENVINO_MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {', '.join(OPENVINO_MODES)}")
    if mode != "latency" and name != "openvino":
        raise ValueError(f"the {mode} mode is OpenVINO's (several requests in flight); backend {name} runs "
                         f"one call at a time: use mode latency")
    needs = {"onnxruntime": ("onnxruntime", "onnx"), "openvino": ("openvino", "onnx")}.get(name, ())
    if name == "openvino" and precision == "int8":
        needs = (*needs, "nncf")
    missing = [m for m in needs if not hardware.is_installed(m)]
    if missing:
        raise ValueError(f"backend {name} {precision} needs {', '.join(missing)}: pip install {' '.join(missing)}")
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device} requested but CUDA is not available on this machine")
    if name == "cuda-graphs" and device.type != "cuda":
        raise ValueError("the cuda-graphs backend needs a CUDA device (use --device cuda on a machine with a GPU)")
    if name == "openvino" and device.type != "cpu":
        raise ValueError(f"the openvino backend runs on the CPU, not {device} (use --device cpu)")
    if name == "openvino" and precision == "bf16":
        hazard = hardware.openvino_bf16_hazard(model)
        if hazard:
            raise ValueError(hazard)
    _warn_emulated_bf16(name, precision, device)
    if height is None and width is None:
        return SizeAdaptiveBackend(name, model, device, precision, cache_dir, with_confidence, threads, mode=mode)
    if height is None or width is None:
        raise ValueError("give both height and width, or neither (any size)")
    check_size(height, width)
    if name == "torch":
        return TorchBackend(model, device, height, width, precision, with_confidence)
    if name == "torch-compile":
        return TorchCompileBackend(model, device, height, width, precision, with_confidence, cache_dir)
    if name == "cuda-graphs":
        return CudaGraphsBackend(model, device, height, width, precision, with_confidence)
    if name == "onnxruntime":
        return OnnxRuntimeBackend(model, device, height, width, precision, with_confidence, cache_dir, threads, batch)
    return OpenVINOBackend(model, device, height, width, precision, with_confidence, cache_dir, threads, batch=batch,
                           mode=mode)
