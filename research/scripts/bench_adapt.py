#!/usr/bin/env python
"""What ``lightstereo adapt`` costs on this machine: labelling per pair and fine-tuning per step, timed
separately, and the whole adaptation of PAIRS pairs for the recipe's steps extrapolated from them.

Renders ``--pairs`` noisy grey rooms of ``--size`` (a stand-in camera), labels each with the default
pipeline as ``adapt`` does (median of the pairs after the first, which builds the backend), then runs
``--steps`` steps of the adapt recipe on them (median of the steps after the first two, from the run's
``log.jsonl``, data loading included)::

    python research/scripts/bench_adapt.py --size 640x480 --pairs 6 --steps 12 --json adapt_cpu.json
    python research/scripts/bench_adapt.py --size 640x480 --device cuda --backend torch --json adapt_gpu.json

Prints the machine (CPU model and flags, GPU), versions, the git commit and the load average, as
docs/benchmarks.md asks, and writes them with every time to ``--json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def machine() -> dict:
    import torch

    info = {"python": platform.python_version(), "torch": torch.__version__, "threads": torch.get_num_threads(),
            "load_average": os.getloadavg()}
    try:
        text = Path("/proc/cpuinfo").read_text()
        info["cpu"] = next(line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("model name"))
        flags = next(line for line in text.splitlines() if line.startswith("flags")).split()
        info["cpu_flags"] = [f for f in ("avx2", "avx512f", "avx512_bf16", "amx_bf16") if f in flags]
    except (OSError, StopIteration):
        info["cpu"] = platform.processor()
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name()
    try:
        import openvino

        info["openvino"] = openvino.__version__
    except ImportError:
        pass
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    info["commit"] = commit.stdout.strip() or None
    return info


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="640x480", help="WxH of the camera's frames (default %(default)s)")
    parser.add_argument("--pairs", type=int, default=6, help="pairs labelled (default %(default)s)")
    parser.add_argument("--steps", type=int, default=12, help="fine-tuning steps timed (default %(default)s)")
    parser.add_argument("--extrapolate", type=int, default=300, help="pairs of the whole adaptation (default 300)")
    parser.add_argument("--device", default="auto")
    parser.add_argument("--backend", default="auto", help="the labeller's backend (default %(default)s)")
    parser.add_argument("--precision", default=None, help="the labeller's precision (default: the backend's)")
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args(argv)
    if args.pairs < 2 or args.steps < 3:
        parser.error("--pairs must be at least 2 and --steps at least 3")
    width, height = (int(v) for v in args.size.lower().split("x"))

    from lightstereo.adapt import RECIPE, WorkFolder, adapt_config, label_pairs, label_predictor
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.train import load_recipe, train

    rooms = SyntheticStereo(args.pairs, height, width, max_disp=max(16, width // 5), seed=6300080, layout="room",
                            sensor_noise=2.0)
    frames = [(f"{i:06d}", rooms[i]["left"], rooms[i]["right"]) for i in range(args.pairs)]
    with tempfile.TemporaryDirectory() as tmp:
        work = WorkFolder(Path(tmp) / "work")
        predictor = label_predictor(device=args.device, backend=args.backend, precision=args.precision)
        label_s: list[float] = []
        started = time.perf_counter()

        def lap(_labelled: int, _reused: int) -> None:
            nonlocal started
            now = time.perf_counter()
            label_s.append(now - started)
            started = now

        label_pairs(frames, work, predictor, progress=lap)
        del predictor
        recipe = load_recipe(RECIPE)
        cfg = adapt_config(recipe, [(["train", "log_every"], 1), (["train", "ckpt_every"], 10**6)], work=work,
                           held_out=0.5, size=(height, width), steps=args.steps,
                           device=None if args.device == "auto" else args.device)
        train(cfg, Path(tmp) / "run", progress=False)
        elapsed = [json.loads(line)["elapsed_s"] for line in (Path(tmp) / "run" / "log.jsonl").read_text().splitlines()]
    step_s = [b - a for a, b in zip(elapsed, elapsed[1:])][1:]  # the first two steps build kernels and fill the loader
    label_median, step_median = statistics.median(label_s[1:]), statistics.median(step_s)
    steps = int(recipe["train"]["steps"])
    result = {"machine": machine(), "size": [width, height], "crop": cfg["data"]["augment"]["crop"],
              "batch": int(cfg["train"]["batch_size"]), "precision": cfg["train"]["precision"],
              "label_s": label_s, "label_median_s": label_median, "step_s": step_s, "step_median_s": step_median,
              "recipe_steps": steps, "extrapolated_pairs": args.extrapolate,
              "extrapolated_total_min": (args.extrapolate * label_median + steps * step_median) / 60}
    print(json.dumps(result["machine"]))
    print(f"{width}x{height}: labelling {label_median:.2f} s per pair (median of {len(label_s) - 1}; spread "
          f"{min(label_s[1:]):.2f}-{max(label_s[1:]):.2f}), a step of batch {result['batch']} at "
          f"{result['crop'][1]}x{result['crop'][0]} {step_median:.2f} s (median of {len(step_s)}; spread "
          f"{min(step_s):.2f}-{max(step_s):.2f}); {args.extrapolate} pairs and {steps} steps: about "
          f"{result['extrapolated_total_min']:.0f} min")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
