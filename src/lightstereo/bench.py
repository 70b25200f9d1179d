"""The benchmark behind ``lightstereo bench``: latency, memory, MACs and accuracy of each backend.

Method (printed with every table):

- latency: every row's backend is built and warmed up (``warmup`` untimed calls) first; then ``repeat``
  rounds each time one call of every row, interleaved (a shared machine's load falls on all rows alike).
  A call is timed from the (CUDA-synchronised) start to the synchronised end, so GPU times are real
  execution times, not launch times. Median and the 10th/90th percentiles, in milliseconds.
- peak memory: CPU: growth of the process's resident set from before the backend is built to the peak
  during its build, first call and warm-up (Linux ``VmHWM`` after resetting it through
  ``/proc/self/clear_refs``; without that, the growth of ``ru_maxrss``, which only shows new peaks).
  CUDA: ``torch.cuda.max_memory_allocated`` above the allocation before the build (PyTorch backends only).
- MACs: own count, by forward hooks: ``Conv2d`` = output elements x (C_in / groups) x kh x kw,
  ``ConvTranspose2d`` = input elements x (C_out / groups) x kh x kw, ``Linear`` = output elements x
  in_features, plus ``matmul``/``bmm`` (the cost volume) = output elements x the inner dimension, caught by a
  ``TorchFunctionMode``. Normalisations, activations, softmax and element-wise ops are not counted.
  ``macs_thop_style`` repeats the rules of thop 0.1.1 (the paper's "FLOPs(G)" are thop MACs at
  1x3x544x960): modules matched by exact type, transposed convolutions counted like convolutions over
  their output (4x their true MACs at stride 2), BatchNorm 4 and InstanceNorm 2 operations per element
  (timm's BatchNormAct2d counted as the plain BatchNorm2d it was in the paper's timm), functional ops
  (the cost-volume matmul) not counted. This reproduces the paper's S/M/L/H numbers to 0.01 G.
- accuracy: mean abs disparity difference from eager fp32 PyTorch on the built-in Cones pair fitted into
  the benchmark size; with trained weights also the change of bad-2 (percentage points) on its
  non-occluded ground truth.
"""
from __future__ import annotations

import contextlib
import ctypes
import gc
import math
import os
import platform
import resource
import subprocess
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .models.layers import DepthwiseConv2d
from .models.lightstereo import IMAGENET_MEAN, IMAGENET_STD

EAGER = "eager"  # the yardstick row: the network's own forward, fp32, no folding or layout change


# --------------------------------------------------------------------------------------- machine

def git_commit() -> str | None:
    """The checkout's commit (``+dirty`` when tracked files changed), or None outside a git tree."""
    root = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10)
        if sha.returncode:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return sha.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def machine_info(device: torch.device, threads: int) -> dict:
    """CPU model, cores, AMX/AVX512_BF16, GPU, library versions and git commit."""
    from . import __version__
    from .backends import _library_versions
    from .hardware import cpu_flags, cpu_model, has_amx

    flags = cpu_flags()
    info = {"cpu": cpu_model(), "cores": os.cpu_count(), "threads": threads, "amx": has_amx(),
            "avx512_bf16": "avx512_bf16" in flags, "avx512_vnni": "avx512_vnni" in flags,
            "device": str(device), "gpu": None, "os": platform.platform(), "python": platform.python_version(),
            "versions": {"lightstereo": __version__, "numpy": np.__version__, **_library_versions()},
            "git_commit": git_commit()}
    try:
        import nncf

        info["versions"]["nncf"] = nncf.__version__
    except ImportError:
        pass
    if device.type == "cuda":
        info["gpu"] = torch.cuda.get_device_name(device)
        info["versions"]["cuda"] = torch.version.cuda
    return info


# ------------------------------------------------------------------------------------------ MACs

class _MatmulCounter(torch.overrides.TorchFunctionMode):
    def __init__(self) -> None:
        super().__init__()
        self.macs = 0

    def __torch_function__(self, func, types, args=(), kwargs=None):
        out = func(*args, **(kwargs or {}))
        if func in (torch.matmul, torch.bmm, torch.Tensor.matmul, torch.Tensor.__matmul__, torch.mm):
            a = args[0]
            if isinstance(out, torch.Tensor) and isinstance(a, torch.Tensor):
                self.macs += out.numel() * a.shape[-1]
        return out


def _conv_macs(m: nn.Module, x: torch.Tensor, y: torch.Tensor) -> int:
    k = math.prod(m.kernel_size)
    if isinstance(m, nn.ConvTranspose2d):
        return x.numel() * (m.out_channels // m.groups) * k
    return y.numel() * (m.in_channels // m.groups) * k


def count_macs(model: nn.Module, height: int, width: int, batch: int = 1) -> dict[str, int]:
    """Multiply-accumulates of one forward pass at ``batch x 3 x height x width`` (method: module docstring).

    Returns:
        ``{"macs": own count, "macs_thop_style": thop 0.1.1's rules}``.
    """
    own = 0
    thop = 0

    def hook(m, inputs, out):
        nonlocal own, thop
        x = inputs[0]
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            own += _conv_macs(m, x, out)
        elif isinstance(m, nn.Linear):
            own += out.numel() * m.in_features
        t = type(m)  # thop looks rules up by exact type
        if t is DepthwiseConv2d:  # a plain nn.Conv2d in the authors' network (only its bf16 CPU path differs)
            t = nn.Conv2d
        if t in (nn.Conv2d, nn.ConvTranspose2d):
            thop += out.numel() * (x.shape[1] // m.groups) * math.prod(m.kernel_size)
        elif t is nn.Linear:
            thop += out.numel() * m.in_features
        elif isinstance(m, nn.BatchNorm2d):
            # thop matches nn.BatchNorm2d exactly, but the paper's timm (< 0.9) built the trunk from plain
            # BatchNorm2d, which today's BatchNormAct2d replaces: counting it too reproduces the paper's
            # 22.71 / 36.36 / 91.85 / 159.26 G for S / M / L / H at 544x960.
            thop += 2 * x.numel() * (2 if m.affine else 1)
        elif t is nn.InstanceNorm2d:
            thop += 2 * x.numel() * (2 if m.affine else 1)

    import copy

    # Shapes are all the count needs: run a copy on the meta device (no memory, no arithmetic).
    try:
        net = copy.deepcopy(model).to("meta").eval()
        left = torch.zeros(batch, 3, height, width, device="meta")
    except (RuntimeError, NotImplementedError):
        net, left = model.eval(), torch.zeros(batch, 3, height, width)
    handles = [m.register_forward_hook(hook) for m in net.modules()]
    counter = _MatmulCounter()
    try:
        with torch.no_grad(), counter:
            net(left, left)
    finally:
        for h in handles:
            h.remove()
    return {"macs": int(own + counter.macs), "macs_thop_style": int(thop)}


# ---------------------------------------------------------------------------------------- memory

def _rss_kib(field: str) -> int | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def _reset_peak_rss() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _release_memory() -> None:
    gc.collect()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)  # hand freed arenas back, so the next row's RSS starts low


class PeakMemory:
    """Context manager measuring peak memory growth in MiB (``.mb``) and how (``.method``)."""

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self.mb: float | None = None
        self.method = ""

    def __enter__(self):
        _release_memory()
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
            torch.cuda.reset_peak_memory_stats(self.device)
            self._base = torch.cuda.memory_allocated(self.device)
            self.method = "torch.cuda.max_memory_allocated growth"
        else:
            self._base = _rss_kib("VmRSS")
            self._hwm = _reset_peak_rss() and self._base is not None
            self._maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
            self.method = "peak RSS growth (VmHWM after clear_refs)" if self._hwm else "ru_maxrss growth"
        return self

    def __exit__(self, *exc):
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
            self.mb = (torch.cuda.max_memory_allocated(self.device) - self._base) / 2**20
        elif self._hwm:
            self.mb = max(0, (_rss_kib("VmHWM") or 0) - self._base) / 1024
        else:
            self.mb = max(0, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - self._maxrss) / 1024
        return False


# ---------------------------------------------------------------------------------------- timing

def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def time_calls(fn, left: torch.Tensor, right: torch.Tensor, repeat: int, warmup: int,
               device: torch.device) -> list[float]:
    """Milliseconds of ``repeat`` calls of ``fn(left, right)`` after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn(left, right)
    _sync(device)
    out = []
    for _ in range(repeat):
        _sync(device)
        t0 = time.perf_counter()
        fn(left, right)
        _sync(device)  # inside the timed region: GPU work is finished when the clock stops
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def summarize(ms: list[float]) -> dict[str, float]:
    a = np.asarray(ms, dtype=np.float64)
    return {"median_ms": float(np.median(a)), "p10_ms": float(np.percentile(a, 10)),
            "p90_ms": float(np.percentile(a, 90))}


def stage_times(model: nn.Module, left: torch.Tensor, right: torch.Tensor, repeat: int, warmup: int,
                device: torch.device) -> dict[str, dict[str, float]]:
    """Per-stage latency of eager fp32 PyTorch (:data:`lightstereo.models.stages.STAGES`), synchronised."""
    from .models.stages import STAGES, staged_forward

    times: dict[str, list[float]] = {s: [] for s in STAGES}
    totals: list[float] = []

    @contextlib.contextmanager
    def timer(name):
        _sync(device)
        t0 = time.perf_counter()
        yield
        _sync(device)
        if recording:
            times[name].append((time.perf_counter() - t0) * 1e3)

    with torch.inference_mode():
        for i in range(warmup + repeat):
            recording = i >= warmup
            t0 = time.perf_counter()
            staged_forward(model, left, right, timer=timer)
            _sync(device)
            if recording:
                totals.append((time.perf_counter() - t0) * 1e3)
    out = {s: summarize(v) for s, v in times.items()}
    out["total"] = summarize(totals)
    return out


# -------------------------------------------------------------------------------------- accuracy

def _bad2(pred: np.ndarray, pair) -> float | None:
    from .metrics import stereo_metrics

    return stereo_metrics(pair.crop(pred), pair.disp, pair.valid)["bad2"]


# ------------------------------------------------------------------------------------------ rows

def _eager_fn(model: nn.Module, device: torch.device):
    @torch.inference_mode()
    def run(left, right):
        return model(left, right)
    return run


def _backend_fn(backend):
    def run(left, right):
        return backend(left, right)
    return run


def plan_rows(backends: list[str], precisions: list[str] | None, device: torch.device,
              model: nn.Module | None = None) -> list[tuple[str, str, bool]]:
    """``(backend, precision, is_auto)`` rows: the eager yardstick first, then each backend x precision.

    ``model`` lets ``auto`` and the default precisions avoid what would hang for it
    (:func:`lightstereo.hardware.openvino_bf16_hazard`).
    """
    from .backends import BACKEND_PRECISIONS, default_precision, resolve_auto

    rows: list[tuple[str, str, bool]] = [(EAGER, "fp32", False)]
    for name in backends:
        if name == "auto":
            picked, prec = resolve_auto(device, model)
            rows.append((picked, prec, True))
            continue
        if name not in BACKEND_PRECISIONS:
            raise ValueError(f"unknown backend {name!r}; choose from auto, {', '.join(BACKEND_PRECISIONS)}")
        for prec in precisions or [default_precision(name, device, model)]:
            if prec in BACKEND_PRECISIONS[name]:
                rows.append((name, prec, False))
    return rows


def _throughput_fn(backend):
    """One call = ``backend.requests`` calls in flight at once from as many threads; returns when all end."""
    from concurrent.futures import ThreadPoolExecutor

    pool = ThreadPoolExecutor(backend.requests, thread_name_prefix="lightstereo-bench")

    def run(left, right):
        futures = [pool.submit(backend, left, right) for _ in range(backend.requests)]
        return [f.result() for f in futures][0]
    run.pool = pool
    return run


def profile_openvino(backend, left: torch.Tensor, right: torch.Tensor, calls: int = 3) -> list[dict]:
    """OpenVINO's per-layer performance counters (``PERF_COUNT``) for a built :class:`OpenVINOBackend`.

    Compiles the backend's cached IR again with the counters on (same precision, threads and mode), runs one
    untimed and ``calls`` counted calls, and sums each executed node's time by layer type and kernel.

    Returns:
        ``[{"layer_type", "exec_type", "ms" (mean per call), "nodes"}]``, slowest first.
    """
    from .ov_runtime import openvino_core
    from .export import openvino_config

    if backend.cache_dir is None:
        raise ValueError("profiling needs the backend's cached IR (built without a custom calibration set)")
    config = openvino_config(backend.precision, backend.compiled.get_property("INFERENCE_NUM_THREADS"), backend.mode)
    config["PERF_COUNT"] = True
    compiled = openvino_core().compile_model(str(backend.cache_dir / "model.xml"), "CPU", config)
    request = compiled.create_infer_request()
    feeds = {"left": left.numpy(), "right": right.numpy()}
    request.infer(feeds)
    totals: dict[tuple[str, str], list[float]] = {}
    for _ in range(calls):
        request.infer(feeds)
        for p in request.profiling_info:
            if p.status == p.Status.EXECUTED:
                entry = totals.setdefault((p.node_type, p.exec_type), [0.0, 0])
                entry[0] += p.real_time.total_seconds() * 1e3 / calls
                entry[1] += 1
    rows = [{"layer_type": t, "exec_type": e, "ms": ms, "nodes": n // calls} for (t, e), (ms, n) in totals.items()]
    return sorted(rows, key=lambda r: -r["ms"])


@dataclass
class _RowContext:
    """What every row of one :func:`run_bench` shares: the network, the size, the inputs and the reference."""

    model: nn.Module
    device: torch.device
    height: int
    width: int
    threads: int
    batch: int
    cache_dir: object
    left: torch.Tensor
    right: torch.Tensor
    pair: object
    ref: np.ndarray
    ref_bad2: float | None
    warmup: int
    trained: bool
    profile: bool
    params: int
    macs: int


def _build_row(row: dict, ctx: _RowContext, method: dict):
    """Phase 1 for one row: build, first call (kept for the accuracy columns), warm-up; the memory column
    covers this phase. Fills ``row`` and returns its timed callable, or None (``row["error"]`` says why)."""
    from .backends import PerformanceWarning, create_backend

    name, prec, mode = row["backend"], row["precision"], row["mode"]
    backend = None
    try:
        with PeakMemory(ctx.device) as mem:
            t0 = time.perf_counter()
            if name == EAGER:
                fn = _eager_fn(ctx.model, ctx.device)
            else:
                with warnings.catch_warnings():  # the report's machine line says whether bf16 is native
                    warnings.simplefilter("ignore", PerformanceWarning)
                    backend = create_backend(name, ctx.model, ctx.device, ctx.height, ctx.width, prec, ctx.cache_dir,
                                             with_confidence=False, threads=ctx.threads, batch=ctx.batch, mode=mode)
                fn = _backend_fn(backend) if mode == "latency" else _throughput_fn(backend)
                row["requests"] = getattr(backend, "requests", 1)
                if name == "openvino":
                    row["streams"] = backend.streams
            row["build_s"] = round(time.perf_counter() - t0, 2)
            out = fn(ctx.left, ctx.right)
            out = out[0] if isinstance(out, tuple) else out
            time_calls(fn, ctx.left, ctx.right, 0, ctx.warmup, ctx.device)
        method["memory"] = mem.method
        pred = out.float().cpu().numpy()
        diff = np.abs(ctx.pair.crop(pred[0, 0]) - ctx.pair.crop(ctx.ref[0, 0]))
        row.update({"peak_mem_mb": round(mem.mb, 1) if mem.mb is not None else None, "params": ctx.params,
                    "macs": ctx.macs, "mean_abs_diff_px": float(diff.mean()),
                    "max_abs_diff_px": float(diff.max()),
                    "cache_hit": name != EAGER and bool(getattr(backend, "cache_hit", False))})
        if ctx.trained:
            bad2 = _bad2(pred[0, 0], ctx.pair)
            row["bad2"] = bad2
            row["bad2_delta_pts"] = None if bad2 is None or ctx.ref_bad2 is None else bad2 - ctx.ref_bad2
        if ctx.profile and name == "openvino":
            row["profile"] = profile_openvino(backend, ctx.left, ctx.right)
        return fn
    except Exception as exc:  # one failing backend must not hide the others' numbers
        row["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"[:300]
        _release_memory()
        return None


def _time_rows(rows: list[dict], runners: list, left, right, repeat: int, batch: int, device, log) -> None:
    """Phase 2, interleaved: each round times one call of every row, starting at a different row each
    round, so that the load of a shared machine falls on all rows alike and their ratios stay fair."""
    live = [i for i, fn in enumerate(runners) if fn is not None]
    times: dict[int, list[float]] = {i: [] for i in live}
    log(f"  timing {len(live)} rows x {repeat} interleaved rounds ...", flush=True)
    for r in range(repeat):
        order = live[r % len(live):] + live[:r % len(live)] if live else []
        for i in order:
            times[i] += time_calls(runners[i], left, right, 1, 0, device)
    for i in live:
        per_pair = [t / rows[i].get("requests", 1) for t in times[i]] if rows[i]["mode"] == "throughput" else times[i]
        rows[i].update(summarize(per_pair))
        rows[i]["pairs_per_s"] = 1e3 * batch / rows[i]["median_ms"]
        pool = getattr(runners[i], "pool", None)
        if pool is not None:
            pool.shutdown()
    runners.clear()
    _release_memory()


def run_bench(model: nn.Module, *, weights: str, trained: bool, height: int = 544, width: int = 960,
              batch: int = 1, backends: list[str] = ("torch",), precisions: list[str] | None = None,
              threads: int | None = None, repeat: int = 10, warmup: int = 2, device: str | torch.device = "cpu",
              stages: bool = False, cache_dir=None, modes: tuple[str, ...] = ("latency",),
              profile: bool = False, refine: bool = False, denoise: bool = False, fuse: bool = False,
              log=print) -> dict:
    """Benchmark the rows of :func:`plan_rows`; returns the JSON-able report (``machine``, ``model``, ``rows``).

    Args:
        model: the network (eval mode; not modified).
        weights: description of the weights (for the report). trained: whether they are trained
            (only then is bad-2 on the Cones pair meaningful and reported).
        height, width: input size in pixels (multiples of 32). batch: pairs per call.
        backends: names of :mod:`lightstereo.backends` and/or ``auto``.
        precisions: for each backend, the ones it supports; None = its default precision.
        threads: CPU threads (torch, ONNX Runtime, OpenVINO); default: torch's current setting.
        repeat, warmup: timed and untimed calls per row.
        device: ``cpu`` or ``cuda``.
        stages: add eager fp32 per-stage timing (``stages`` key).
        cache_dir: backends' cache root.
        modes: ``latency`` and/or ``throughput``: OpenVINO rows run once per mode; a throughput row
            keeps ``requests`` calls in flight from as many threads (OpenVINO's THROUGHPUT hint, its
            optimal number of requests) and reports milliseconds per pair (wall time of a round / pairs)
            and ``pairs_per_s``; latency rows run one call at a time.
        profile: add OpenVINO's per-layer counters of each OpenVINO row (``profile`` key of the row).
        refine: also time :func:`lightstereo.pipeline.refine.refine_disparity` on the eager network's map of the
            first pair (``refine`` key: its median and percentiles, and its ratio to the eager row's median).
        denoise: also time ``predict --denoise auto``'s work on the first pair (``denoise`` key): its two
            noise gates (:func:`lightstereo.pipeline.denoise.noise_statistics` on the left view and
            :func:`lightstereo.pipeline.denoise.residual_noise` with the eager network's map, ``gates``) and the
            filter of both views for 2 grey levels of noise (:func:`lightstereo.pipeline.denoise.denoise_views`,
            ``filter``), each with its ratio to the eager row's median.
        fuse: also time the work of ``predict``'s default fusion with the shipped weights
            (``planes``) on the first pair (``fuse`` key, its ``mode`` too):
            SGBM on both views, the model's features and its choice, the seeded refinement and the
            planes (:func:`lightstereo.pipeline.fuse.fuse_planes`), on the eager network's map standing in
            for the refined one.
        log: progress printer (None for silence).
    """
    from .export import check_size, real_pair

    check_size(height, width)
    if batch < 1 or repeat < 1 or warmup < 0:
        raise ValueError(f"batch and repeat must be >= 1 and warmup >= 0, got {batch}, {repeat}, {warmup}")
    log = log or (lambda *a, **k: None)
    device = torch.device(device)
    if threads:
        torch.set_num_threads(int(threads))
    threads = torch.get_num_threads()
    model = model.eval()
    report = {"machine": machine_info(device, threads),
              "config": {"height": height, "width": width, "batch": batch, "repeat": repeat, "warmup": warmup},
              "method": {"latency": "median and p10/p90 of the timed calls after warm-up, rows interleaved "
                                    "round by round; CUDA synchronised inside the timed region",
                         "memory": "", "macs": "forward hooks on Conv2d/ConvTranspose2d/Linear + matmul/bmm "
                                               "(TorchFunctionMode); macs_thop_style: thop 0.1.1 rules"}}
    macs = count_macs(model, height, width, batch)
    params = sum(p.numel() for p in model.parameters())
    report["model"] = {"name": model.config.name, "max_disp": model.config.max_disp, "weights": weights,
                       "trained": trained, "params": params, **macs}
    pair = real_pair(height, width)
    left = pair.left.repeat(batch, 1, 1, 1)
    right = pair.right.repeat(batch, 1, 1, 1)
    model_dev = model.to(device)
    with torch.inference_mode():
        ref = model_dev(left.to(device), right.to(device)).float().cpu().numpy()
    ref_bad2 = _bad2(ref[0, 0], pair) if trained else None
    rows, runners = [], []
    lt, rt = left.to(device), right.to(device)
    from .export import OPENVINO_MODES

    bad_modes = [m for m in modes if m not in OPENVINO_MODES]
    if bad_modes or not modes:
        raise ValueError(f"unknown mode(s) {', '.join(bad_modes) or '(none)'}; choose from {', '.join(OPENVINO_MODES)}")
    planned = []
    for name, prec, is_auto in plan_rows(list(backends), precisions, device, model):
        for mode in (modes if name == "openvino" else ("latency",)):
            planned.append((name, prec, is_auto, mode))
    for name, prec, is_auto, mode in planned:
        log(f"  building {name} {prec}" + (" (auto)" if is_auto else "") + (f" {mode}" if mode != "latency" else "")
            + " ...", flush=True)
        row = {"backend": name, "precision": prec, "auto": is_auto, "mode": mode}
        rows.append(row)
        ctx = _RowContext(model_dev, device, height, width, threads, batch, cache_dir, lt, rt, pair, ref, ref_bad2,
                          warmup, trained, profile, params, macs["macs"])
        runners.append(_build_row(row, ctx, report["method"]))
    _time_rows(rows, runners, lt, rt, repeat, batch, device, log)
    base = next((r for r in rows if r["backend"] == EAGER and "median_ms" in r), None)
    for r in rows:
        if base and "median_ms" in r:
            r["speedup_vs_eager"] = base["median_ms"] / r["median_ms"]
    report["rows"] = rows
    if refine or denoise or fuse:
        views = _network_map(model_dev, lt[:1], rt[:1], pair)
        if refine:
            report["refine"] = _time_refine(views, repeat, warmup)
        if denoise:
            report["denoise"] = _time_denoise(views, repeat, warmup)
        if fuse:
            report["fuse"] = _time_fuse(views, int(model.config.max_disp), repeat, warmup)
        for timed in [report.get("refine"), report.get("fuse"), *report.get("denoise", {}).values()]:
            if timed is not None and base:
                timed["ratio_to_eager"] = timed["median_ms"] / base["median_ms"]
    if stages:
        report["stages"] = stage_times(model_dev, left.to(device), right.to(device), repeat, warmup, device)
    return report


def _network_map(model: nn.Module, left: torch.Tensor, right: torch.Tensor, pair) -> dict:
    """The network's disparity and confidence for one pair, and its two views as float RGB in [0, 1]."""
    with torch.inference_mode():
        disp, conf = model.infer(left, right)
    views = {}
    for side in ("left", "right"):
        image = getattr(pair, side)[0].permute(1, 2, 0).numpy()
        views[side] = (image * np.asarray(IMAGENET_STD) + np.asarray(IMAGENET_MEAN)).clip(0.0, 1.0).astype(np.float32)
    return {"disp": disp[0, 0].float().cpu().numpy(), "conf": conf[0, 0].clamp(0, 1).float().cpu().numpy(), **views}


def _timed(call, repeat: int, warmup: int) -> dict:
    ms = []
    for i in range(warmup + repeat):
        t0 = time.perf_counter()
        call()
        if i >= warmup:
            ms.append((time.perf_counter() - t0) * 1e3)
    return summarize(ms)


def _time_refine(views: dict, repeat: int, warmup: int) -> dict:
    """Milliseconds of :func:`lightstereo.pipeline.refine.refine_disparity` on the network's map of one pair."""
    from .pipeline.refine import refine_disparity

    return _timed(lambda: refine_disparity(views["disp"], views["conf"], views["left"]), repeat, warmup)


def _time_denoise(views: dict, repeat: int, warmup: int) -> dict:
    """Milliseconds of ``--denoise auto``'s two noise gates and of its filter of both views, on one pair."""
    from .pipeline.denoise import denoise_views, noise_statistics, residual_noise

    def gates():
        noise_statistics(views["left"])
        residual_noise(views["left"], views["right"], views["disp"])

    return {"gates": _timed(gates, repeat, warmup),
            "filter": _timed(lambda: denoise_views(views["left"], views["right"], 2.0), repeat, warmup)}


def _time_fuse(views: dict, max_disp: int, repeat: int, warmup: int) -> dict:
    """Milliseconds of ``predict``'s fusion with the shipped weights (``planes``,
    :func:`lightstereo.pipeline.fuse.fuse_planes`) on one pair: SGBM, the features, the model's choice,
    the seeded refinement and the planes."""
    from .pipeline.fuse import FusionInputs, fuse_planes

    inputs = FusionInputs(disparity=views["disp"], network=views["disp"], confidence=views["conf"],
                          consistent=np.ones(views["disp"].shape, dtype=bool), left=views["left"],
                          right=views["right"], noise=0.0, max_disp=max_disp)
    return {**_timed(lambda: fuse_planes(inputs), repeat, warmup), "mode": "planes"}


# ---------------------------------------------------------------------------------------- tables

def format_report(report: dict) -> str:
    """Human-readable table of a :func:`run_bench` report (Markdown-compatible)."""
    m, cfg, mod = report["machine"], report["config"], report["model"]
    lines = [
        f"machine: {m['cpu']}, {m['cores']} cores, {m['threads']} threads, AMX {'yes' if m['amx'] else 'no'}, "
        f"AVX512_BF16 {'yes' if m['avx512_bf16'] else 'no'}" + (f", GPU {m['gpu']}" if m.get("gpu") else ""),
        "versions: " + ", ".join(f"{k} {v}" for k, v in m["versions"].items()) + f"; git {m['git_commit']}",
        f"model: {mod['name']} (max_disp {mod['max_disp']}), weights: {mod['weights']}; params {mod['params']:,}; "
        f"MACs {mod['macs'] / 1e9:.2f} G (own count), {mod['macs_thop_style'] / 1e9:.2f} G (thop-style, "
        f"comparable with the paper's FLOPs(G))",
        f"input: {cfg['batch']}x3x{cfg['height']}x{cfg['width']}, {cfg['warmup']} warm-up + {cfg['repeat']} timed "
        f"calls per row; memory: {report['method']['memory']}",
        "",
        "| backend | precision | median ms | p10 ms | p90 ms | speed-up vs eager | peak mem MiB | mean abs diff px |"
        + (" bad-2 change (pts) |" if mod["trained"] else ""),
        "|---|---|---:|---:|---:|---:|---:|---:|" + ("---:|" if mod["trained"] else ""),
    ]
    for r in report["rows"]:
        name = r["backend"] + (" (auto)" if r.get("auto") else "")
        if r.get("mode") == "throughput":
            name += f", throughput: {r.get('requests', 1)} requests, {r.get('streams', '?')} streams (ms per pair)"
        if "error" in r:
            lines.append(f"| {name} | {r['precision']} | failed: {r['error']} |")
            continue
        mem = "n/a" if r["peak_mem_mb"] is None else f"{r['peak_mem_mb']:.0f}"
        line = (f"| {name} | {r['precision']} | {r['median_ms']:.1f} | {r['p10_ms']:.1f} | {r['p90_ms']:.1f} | "
                f"{r.get('speedup_vs_eager', float('nan')):.2f}x | {mem} | {r['mean_abs_diff_px']:.4f} |")
        if mod["trained"]:
            d = r.get("bad2_delta_pts")
            line += f" {'n/a' if d is None else f'{d:+.2f}'} |"
        lines.append(line)
    for r in report["rows"]:
        if r.get("profile"):
            total = sum(p["ms"] for p in r["profile"])
            top = ", ".join(f"{p['layer_type']} ({p['exec_type']}, {p['nodes']}) {p['ms']:.1f}" for p in r["profile"][:12])
            lines += ["", f"OpenVINO per-layer counters, {r['backend']} {r['precision']} {r['mode']} (ms per call, "
                          f"sum {total:.1f}): {top}"]
    if "refine" in report:
        r = report["refine"]
        ratio = f", {r['ratio_to_eager']:.3f}x the eager row's median" if "ratio_to_eager" in r else ""
        lines += ["", f"refinement (--refine lr, after the network, one map): median {r['median_ms']:.1f} ms, p10 "
                      f"{r['p10_ms']:.1f}, p90 {r['p90_ms']:.1f}{ratio}"]
    if "fuse" in report:
        r = report["fuse"]
        ratio = f", {r['ratio_to_eager']:.3f}x the eager row's median" if "ratio_to_eager" in r else ""
        lines += ["", f"fusion with SGBM (--fuse {r['mode']}, one pair: SGBM, features, choice"
                      f", seeded refinement, planes): median {r['median_ms']:.1f} "
                      f"ms, p10 {r['p10_ms']:.1f}, p90 {r['p90_ms']:.1f}{ratio}"]
    if "denoise" in report:
        parts = []
        for key, what in (("gates", "the two noise gates"), ("filter", "the filter of both views")):
            r = report["denoise"][key]
            ratio = f", {r['ratio_to_eager']:.3f}x the eager row's median" if "ratio_to_eager" in r else ""
            parts.append(f"{what} median {r['median_ms']:.1f} ms (p10 {r['p10_ms']:.1f}, p90 {r['p90_ms']:.1f}{ratio})")
        lines += ["", "denoising (--denoise auto, one pair): " + "; ".join(parts)]
    if "stages" in report:
        lines += ["", "eager fp32 per stage (median ms): " + ", ".join(
            f"{k} {v['median_ms']:.1f}" for k, v in report["stages"].items())]
    return "\n".join(lines)

