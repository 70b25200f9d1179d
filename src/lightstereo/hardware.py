"""Facts about this machine that decide how the network runs: CPU features, installed packages, and the
CPU/layer combinations that oneDNN cannot run in bf16.

Decisions elsewhere (:mod:`lightstereo.backends`, :mod:`lightstereo.export`, the trainer's precision) read
these through this module, so that a test can stub a CPU's flags in one place.
"""
from __future__ import annotations

import importlib.util
import platform

from torch import nn


def cpu_flags() -> set[str]:
    """The CPU feature flags of ``/proc/cpuinfo`` (empty where it does not exist)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def has_amx() -> bool:
    return bool({"amx_bf16", "amx_tile"} & cpu_flags())


def has_native_bf16() -> bool:
    """bf16 dot products in hardware (AMX or AVX512_BF16): where bf16 inference is faster than fp32."""
    return has_amx() or "avx512_bf16" in cpu_flags()


def is_installed(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def narrow_depthwise_channels(model: nn.Module | None) -> list[int]:
    """Channel counts of the model's depthwise convolutions narrower than oneDNN's bf16 kernel allows.

    Narrower than :data:`lightstereo.models.layers.BF16_DEPTHWISE_MIN_CHANNELS`: MSCA's strip convolutions
    have max_disp / 4 channels, so max_disp 32-92 meets it. Sorted, without repeats; empty for ``None``.
    """
    from .models.layers import BF16_DEPTHWISE_MIN_CHANNELS

    if model is None:
        return []
    return sorted({m.in_channels for m in model.modules()
                   if isinstance(m, nn.Conv2d) and m.groups == m.in_channels == m.out_channels > 1
                   and m.in_channels < BF16_DEPTHWISE_MIN_CHANNELS})


def openvino_bf16_hazard(model: nn.Module | None) -> str | None:
    """Why OpenVINO bf16 would hang for this model on this CPU (one line), or None where it is safe.

    oneDNN, inside OpenVINO's CPU plugin as inside PyTorch, JIT-generates its bf16 depthwise kernel
    ("brdgmm") forever for fewer than 24 channels on CPUs that run bf16 natively (AVX512_BF16, AMX): seen
    with OpenVINO 2026.4 at max_disp 48 and 64 on an AMD AVX512_BF16 EPYC, and at 32 and 64 on an Intel
    AMX Xeon. PyTorch's layers run those few convolutions in fp32
    (:class:`lightstereo.models.layers.DepthwiseConv2d`); an OpenVINO graph is refused in bf16 there
    instead, since a per-layer fix could not be checked on the AVX2 machine this was built on. Elsewhere
    OpenVINO runs bf16 as fp32 and nothing hangs. Decided from the CPU flags (:func:`cpu_flags`) and the
    model's layers, without running anything.
    """
    narrow = narrow_depthwise_channels(model)
    if not narrow or not has_native_bf16():
        return None
    config = getattr(model, "config", None)
    at = f" at max_disp {config.max_disp}" if config is not None else ""
    return (f"OpenVINO bf16{at} would hang on this CPU: oneDNN's bf16 depthwise kernel never returns for "
            f"depthwise convolutions with fewer than 24 channels (this network has "
            f"{', '.join(map(str, narrow))}); use --precision fp32 or int8, or a max_disp of at least 96")
