"""Time one LightStereo-S training step (batch 4, 256x448, fp32, CPU) in the default NCHW layout and in
channels-last (NHWC), interleaved, and print the medians and their ratio.

    OMP_NUM_THREADS=2 python research/scripts/bench_train_layout.py [--rounds 7]
"""
from __future__ import annotations

import argparse
import statistics
import time

import torch

from lightstereo.losses import lightstereo_loss
from lightstereo.models import create_model

LAYOUTS = {"contiguous": torch.contiguous_format, "channels_last": torch.channels_last}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()

    torch.manual_seed(0)
    batch, height, width = 4, 256, 448
    left, right = torch.rand(batch, 3, height, width), torch.rand(batch, 3, height, width)
    gt = torch.rand(batch, 1, height, width) * 100

    setups = {}
    for name, fmt in LAYOUTS.items():
        model = create_model("lightstereo_s", max_disp=192).to(memory_format=fmt).train()
        optimizer = torch.optim.AdamW(model.parameters(), lr=1e-5)
        setups[name] = (model, optimizer, left.contiguous(memory_format=fmt), right.contiguous(memory_format=fmt))

    def step(name: str) -> float:
        model, optimizer, a, b = setups[name]
        start = time.perf_counter()
        disp, disp_quarter = model(a, b)
        loss = lightstereo_loss(disp, disp_quarter, gt, 192)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        return time.perf_counter() - start

    for name in setups:  # warm-up: oneDNN primitive creation, allocator
        step(name)
        step(name)
    times: dict[str, list[float]] = {name: [] for name in setups}
    for round_ in range(args.rounds):
        order = list(setups) if round_ % 2 == 0 else list(setups)[::-1]  # drift hits both alike
        for name in order:
            times[name].append(step(name))
    for name, values in times.items():
        print(f"{name:14s} median {statistics.median(values):.3f} s  {[round(v, 2) for v in values]}")
    ratio = statistics.median(times["contiguous"]) / statistics.median(times["channels_last"])
    print(f"channels-last speed-up: {ratio:.2f}x")


if __name__ == "__main__":
    main()
