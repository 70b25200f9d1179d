"""``lightstereo bench --pipeline``: the default pipeline's time per pair beside the network alone's.

Both run through :class:`~lightstereo.predict.StereoPredictor` on one backend, on the built-in Cones
pair resized to each size asked for, in interleaved rounds (network, pipeline, network, ...), after
warm-up calls that build every input shape the pipeline needs (``auto`` may upsample). Each stage's
milliseconds come from :attr:`~lightstereo.predict.StereoResult.timings`; beside the wall-clock times,
each call's processor time over all its threads (what bounds a stream's frames per second once every
core is busy, as in ``video --mode throughput``). All figures are medians.
"""
from __future__ import annotations

import re
import time
import warnings
from pathlib import Path

import numpy as np

CONES = Path(__file__).resolve().parent / "assets" / "cones"

__all__ = ["parse_sizes", "time_pipeline", "format_pipeline"]


def parse_sizes(text: str) -> list[tuple[int, int]]:
    """``"640x480,1242x375"`` -> ``[(480, 640), (375, 1242)]`` (``(height, width)``; the text is WxH)."""
    sizes = []
    for item in text.split(","):
        m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", item)
        if not m or min(int(m.group(1)), int(m.group(2))) < 32:
            raise ValueError(f"--pipeline expects sizes WIDTHxHEIGHT of at least 32 px, e.g. 640x480,1242x375, "
                             f"got {item!r}")
        sizes.append((int(m.group(2)), int(m.group(1))))
    return sizes


def _cones(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    import cv2

    from .data.io import read_image

    views = []
    for name in ("im0.png", "im1.png"):
        image = read_image(CONES / name)[..., :3]
        shrink = height * width < image.shape[0] * image.shape[1]
        views.append(cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_CUBIC))
    return views[0], views[1]


def time_pipeline(model, weights: str | None, sizes: list[tuple[int, int]], *, backend: str = "auto",
                  precision: str | None = None, device: str = "cpu", repeat: int = 5, warmup: int = 2,
                  log=print) -> dict:
    """Median milliseconds per pair of the network alone and of the default pipeline, and of each stage.

    Args:
        model: a variant's name (with ``weights``: a path, a tag, or None for the shipped ones) or a
            built network (``weights`` None; ``fuse="auto"`` then fuses nothing, as for any instance).

    Returns:
        ``{"backend": ..., "sizes": [{"size": "WxH", "network_ms", "pipeline_ms", "ratio", "scale",
        "stages": {stage: ms}, "network_cpu_ms", "pipeline_cpu_ms"}, ...]}`` (``*_cpu_ms``: the process's CPU
        time per pair, every thread's).
    """
    from .predict import StereoPredictor

    log = log or (lambda *a, **k: None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # an untrained network's warning: bench says what the weights are
        given = {} if not isinstance(model, str) else {"weights": weights}
        predictors = {name: StereoPredictor(model, device=device, backend=backend, precision=precision,
                                            pipeline=name, **given) for name in ("network", "default")}
    resolved = getattr(predictors["default"]._backend, "name", None) or predictors["default"].backend
    out = {"backend": resolved, "precision": getattr(predictors["default"]._backend, "precision", None) or "fp32",
           "pipeline": predictors["default"].pipeline.describe(), "sizes": []}
    for height, width in sizes:
        left, right = _cones(height, width)
        log(f"  pipeline at {width}x{height}: warming up ...", flush=True)
        for _ in range(max(1, warmup)):
            for p in predictors.values():
                p(left, right)
        times: dict[str, list[float]] = {"network": [], "default": []}
        cpu: dict[str, list[float]] = {"network": [], "default": []}
        stages: dict[str, list[float]] = {}
        scale = 1.0
        for _ in range(repeat):
            for name, p in predictors.items():
                t0, c0 = time.perf_counter(), time.process_time()
                result = p(left, right)
                times[name].append(1000.0 * (time.perf_counter() - t0))
                cpu[name].append(1000.0 * (time.process_time() - c0))
                if name == "default":
                    scale = result.scale
                    for stage, ms in result.timings.items():
                        stages.setdefault(stage, []).append(ms)
        network, pipeline = float(np.median(times["network"])), float(np.median(times["default"]))
        out["sizes"].append({"size": f"{width}x{height}", "network_ms": network, "pipeline_ms": pipeline,
                             "ratio": pipeline / network, "scale": scale,
                             "network_cpu_ms": float(np.median(cpu["network"])),
                             "pipeline_cpu_ms": float(np.median(cpu["default"])),
                             "stages": {k: float(np.median(v)) for k, v in stages.items()}})
    return out


def format_pipeline(report: dict) -> str:
    """The table of :func:`time_pipeline`'s report (Markdown-compatible)."""
    stages = list(dict.fromkeys(k for row in report["sizes"] for k in row["stages"]))
    lines = [f"default pipeline ({report['pipeline']}) beside the network alone, {report['backend']} "
             f"{report['precision']}, Cones resized, median ms per pair:",
             "| size | network alone | pipeline | ratio | scale | " + " | ".join(stages)
             + " | cpu: network | cpu: pipeline |",
             "|---|---:|---:|---:|---:|" + "---:|" * (len(stages) + 2)]
    for row in report["sizes"]:
        lines.append(f"| {row['size']} | {row['network_ms']:.0f} | {row['pipeline_ms']:.0f} | {row['ratio']:.1f}x | "
                     f"{row['scale']:.2f} | " + " | ".join(f"{row['stages'].get(s, 0.0):.0f}" for s in stages)
                     + f" | {row['network_cpu_ms']:.0f} | {row['pipeline_cpu_ms']:.0f} |")
    lines.append("cpu: processor time per pair over all threads, ms: a stream with every core busy runs at most "
                 "cores x 1000 / cpu frames per second.")
    return "\n".join(lines)
