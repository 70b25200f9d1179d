"""The numeric precision of a run: what ``auto`` means on this device, and the autocast context for it."""
from __future__ import annotations

import torch


def resolve_precision(precision: str, device: torch.device) -> str:
    """``auto`` -> bf16 where the device computes bf16 natively (AMX / AVX512_BF16 CPUs, bf16-capable
    GPUs), else fp32. Elsewhere bf16 autocast is emulated: on a 2-core AVX2-only EPYC one step of the CPU
    recipe took 22 s in bf16 against 6.2 s in fp32."""
    if precision != "auto":
        return precision
    if device.type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    if device.type == "cpu":
        from ..hardware import has_native_bf16

        return "bf16" if has_native_bf16() else "fp32"
    return "fp32"


def autocast(device: torch.device, precision: str):
    """The autocast context for ``precision`` (``fp32``: autocast off; ``bf16`` / ``fp16``: on)."""
    if precision == "fp32":
        return torch.autocast(device.type, enabled=False)
    dtype = torch.bfloat16 if precision == "bf16" else torch.float16
    return torch.autocast(device.type, dtype=dtype)


def check_precision(precision: str, device: torch.device) -> None:
    """Refuse fp16 off CUDA.

    Raises:
        ValueError: ``precision`` is fp16 and the device is not CUDA.
    """
    if precision == "fp16" and device.type != "cuda":
        raise ValueError("precision fp16 needs a CUDA device (use bf16 or fp32 on the CPU)")


def emulated_bf16_note(requested: str, device: torch.device) -> str | None:
    """A warning line when bf16 was asked for explicitly on a CPU that only emulates it, else None."""
    if requested != "bf16" or device.type != "cpu":  # auto never picks emulated bf16
        return None
    from ..hardware import has_native_bf16

    if has_native_bf16():
        return None
    return ("note: this CPU has no native bf16 (AMX / AVX512_BF16), so bf16 autocast is emulated and likely "
            "several times slower than fp32; --precision auto picks fp32 here")
