#!/usr/bin/env python
"""Before / after figures for a change of the cost volume, on the OpenVINO CPU graph the backends build.

Builds the network's static-size OpenVINO graph twice in one process, as ``lightstereo.backends`` does
(BatchNorm folded, exported through ONNX): once with ``correlation_volume`` as it was at a git revision
(``--before``) and once as it is in the working tree. Both run on the built-in Cones pair; their disparities
are compared with each other and with eager fp32 PyTorch. Then both are timed in alternating calls (the
order flips every round, so a loaded machine slows both alike) and OpenVINO's per-layer counters are summed
by node type, in alternating calls too::

    python research/scripts/compare_cost_volume.py --before 027b88c            # 544x960, S, shipped weights, 2 threads
    python research/scripts/compare_cost_volume.py --before 027b88c --repeat 15 --json cv.json

Prints a Markdown table: milliseconds per call for each node type and for their sum (medians over the
counted calls: a burst of load in one call moves a median less than a mean), and the median, 10th and
90th percentile latency of the timed calls (counters off).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
import types
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

from lightstereo.backends import openvino_core
from lightstereo.bench import machine_info, summarize
from lightstereo.export import build_model, export_onnx, openvino_config, real_pair, reference_disparity
from lightstereo.models import cost_volume
from lightstereo.models.folding import fold_batchnorm

ROOT = Path(__file__).resolve().parents[2]
SOURCE = "src/lightstereo/models/cost_volume.py"


def correlation_at(revision: str):
    """``correlation_volume`` as the cost-volume module defined it at a git revision."""
    shown = subprocess.run(["git", "show", f"{revision}:{SOURCE}"], cwd=ROOT, capture_output=True, text=True)
    if shown.returncode:
        raise ValueError(f"cannot read {SOURCE} at revision {revision!r}: {shown.stderr.strip().splitlines()[-1]}")
    module = types.ModuleType(f"cost_volume_at_{revision}")
    exec(compile(shown.stdout, f"{revision}:{SOURCE}", "exec"), module.__dict__)
    return module.correlation_volume


def build_graph(model, correlation, folder: Path, height: int, width: int):
    """The converted ``ov.Model`` of ``model`` with ``correlation`` as its cost volume."""
    import openvino as ov

    saved = cost_volume.correlation_volume
    cost_volume.correlation_volume = correlation  # staged_forward imports it at each call
    try:
        path = export_onnx(model, folder / "model.onnx", height, width)
    finally:
        cost_volume.correlation_volume = saved
    return ov.convert_model(str(path))


def counters(request) -> dict[str, float]:
    """Milliseconds of one finished call by node type (executed nodes only)."""
    out: dict[str, float] = defaultdict(float)
    for p in request.profiling_info:
        if p.status == p.Status.EXECUTED:
            out[p.node_type] += p.real_time.total_seconds() * 1e3
    return out


def _median_by_type(calls: list[dict[str, float]]) -> dict[str, float]:
    """Each node type's median over the calls (a type absent from a call counts 0 there)."""
    kinds = set().union(*calls)
    return {k: float(np.median([c.get(k, 0.0) for c in calls])) for k in kinds}


def compare(model, before, after, height: int, width: int, threads: int, repeat: int, warmup: int,
            precision: str) -> dict:
    from lightstereo.export import check_openvino_bf16_graph

    core = openvino_core()
    pair = real_pair(height, width)
    feeds = {"left": pair.left.numpy(), "right": pair.right.numpy()}
    ref = reference_disparity(model, pair.left, pair.right)
    variants = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, fn in (("before", before), ("after", after)):
            folder = Path(tmp) / name
            folder.mkdir()
            graph = build_graph(fold_batchnorm(model), fn, folder, height, width)
            if precision == "bf16":
                check_openvino_bf16_graph(graph)
            config = openvino_config(precision, threads)
            timed = core.compile_model(graph, "CPU", config).create_infer_request()
            counted = core.compile_model(graph, "CPU", {**config, "PERF_COUNT": True}).create_infer_request()
            disp = np.array(timed.infer(feeds)[0])
            diff = np.abs(pair.crop(disp[0, 0]) - pair.crop(ref[0, 0]))
            variants[name] = {"timed": timed, "counted": counted, "disp": disp, "ms": [], "calls": [],
                              "mean_abs_diff_px": float(diff.mean()),
                              "max_abs_diff_px": float(diff.max())}
    names = list(variants)
    for v in variants.values():
        for _ in range(warmup):
            v["timed"].infer(feeds)
            v["counted"].infer(feeds)
    for r in range(repeat):
        for name in names if r % 2 == 0 else names[::-1]:
            t0 = time.perf_counter()
            variants[name]["timed"].infer(feeds)
            variants[name]["ms"].append((time.perf_counter() - t0) * 1e3)
        for name in names if r % 2 else names[::-1]:
            variants[name]["counted"].infer(feeds)
            variants[name]["calls"].append(counters(variants[name]["counted"]))
    between = float(np.abs(variants["before"]["disp"] - variants["after"]["disp"]).max())
    return {"height": height, "width": width, "threads": threads, "repeat": repeat, "precision": precision,
            "max_abs_diff_before_after_px": between,
            "variants": {n: {"latency_ms": summarize(v["ms"]), "per_layer_ms": _median_by_type(v["calls"]),
                             "per_layer_sum_ms": float(np.median([sum(c.values()) for c in v["calls"]])),
                             "mean_abs_diff_px": v["mean_abs_diff_px"], "max_abs_diff_px": v["max_abs_diff_px"]}
                         for n, v in variants.items()}}


def format_table(report: dict, min_ms: float = 0.05) -> str:
    b, a = report["variants"]["before"], report["variants"]["after"]
    types_ = sorted(set(b["per_layer_ms"]) | set(a["per_layer_ms"]),
                    key=lambda t: -(b["per_layer_ms"].get(t, 0) + a["per_layer_ms"].get(t, 0)))
    lines = ["| node type | before ms | after ms | after - before |", "|---|---:|---:|---:|"]
    for t in types_:
        x, y = b["per_layer_ms"].get(t, 0.0), a["per_layer_ms"].get(t, 0.0)
        if max(x, y) >= min_ms:
            lines.append(f"| {t} | {x:.2f} | {y:.2f} | {y - x:+.2f} |")
    lines.append(f"| per-layer sum | {b['per_layer_sum_ms']:.1f} | {a['per_layer_sum_ms']:.1f} | "
                 f"{a['per_layer_sum_ms'] - b['per_layer_sum_ms']:+.1f} |")
    lb, la = b["latency_ms"], a["latency_ms"]
    lines.append(f"| latency median (p10-p90) | {lb['median_ms']:.1f} ({lb['p10_ms']:.1f}-{lb['p90_ms']:.1f}) | "
                 f"{la['median_ms']:.1f} ({la['p10_ms']:.1f}-{la['p90_ms']:.1f}) | "
                 f"x{la['median_ms'] / lb['median_ms']:.3f} |")
    lines.append("")
    lines.append(f"mean abs diff vs eager fp32: before {b['mean_abs_diff_px']:.2e} px, "
                 f"after {a['mean_abs_diff_px']:.2e} px; "
                 f"max abs diff before vs after: {report['max_abs_diff_before_after_px']:.2e} px")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", required=True, help="git revision whose correlation_volume is the baseline")
    ap.add_argument("--model", default="lightstereo_s")
    ap.add_argument("--weights", default=None, help="path or tag (default: the shipped weights)")
    ap.add_argument("--height", type=int, default=544)
    ap.add_argument("--width", type=int, default=960)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=9, help="timed and counted calls of each graph")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--precision", choices=("fp32", "bf16"), default="fp32")
    ap.add_argument("--json", default=None, help="also write the report here")
    args = ap.parse_args(argv)
    try:
        if args.repeat < 1 or args.warmup < 0 or args.threads < 1:
            raise ValueError("--repeat and --threads must be >= 1, --warmup >= 0")
        before = correlation_at(args.before)
        model, weights, _ = build_model(args.model, args.weights)
        torch.set_num_threads(args.threads)
        report = compare(model.eval(), before, cost_volume.correlation_volume, args.height, args.width,
                         args.threads, args.repeat, args.warmup, args.precision)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    report.update({"before": args.before, "model": args.model, "weights": weights,
                   "machine": machine_info(torch.device("cpu"), args.threads)})
    print(f"{args.model} {args.height}x{args.width}, {weights}, OpenVINO {args.precision}, {args.threads} threads, "
          f"{args.repeat} alternating calls; before = {args.before}, after = working tree "
          f"({report['machine']['git_commit']}); {report['machine']['cpu']}")
    print(format_table(report))
    if args.json:
        tmp = Path(args.json).with_name(Path(args.json).name + ".tmp")
        tmp.write_text(json.dumps(report, indent=2))
        tmp.replace(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
