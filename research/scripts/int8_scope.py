#!/usr/bin/env python
"""Compare int8 float scopes on synthetic validation pairs: which modules to keep out of quantisation.

For each candidate (a set of modules kept in float on top of the exact scope of
``lightstereo.export.int8_exact_scope``), the fp32 OpenVINO graph is quantised with NNCF on the usual
calibration pairs (``export.calibration_pairs``, seed 0) and run on held-out synthetic pairs of every
family; each row prints the share of the convolutions' MACs left in float, the mean absolute difference
to eager fp32 PyTorch and the change of bad-2 against the ground truth::

    python research/scripts/int8_scope.py --weights synthetic --height 544 --width 960

No real pair is used: the built-in Cones pair, on which int8's accuracy is reported, chooses nothing.

The rule that picks ``export.FLOAT_MODULES`` from this table (written before its first run at 544x960):
the lowest mean px among the candidates that keep at most 40 % of the convolutions' MACs in float (int8
has to stay well under bf16's time on AMX); a candidate within 0.01 px of a cheaper one loses to it.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from lightstereo import export
from lightstereo.backends import openvino_core
from lightstereo.data.synthetic import SyntheticStereo
from lightstereo.metrics import stereo_metrics
from lightstereo.models import create_model

# The scope before 2026-12-17 (chosen on Cones): the backbone's stem and blocks 0-2, the 1/4 level.
BEFORE = ("backbone/conv_stem", "backbone/bn1", "backbone/block0", "backbone/block1", "backbone/block2",
          "cost_agg/conv0", "cost_agg/redir1", "cost_agg/conv6", "cost_agg/Add_1", "cost_agg/Relu_1")
ATTENTION = ("cost_agg/att0", "cost_agg/att2", "cost_agg/att4")
CANDIDATES = {
    "exact scope only": (),
    "before": BEFORE,
    "before + backbone/block3": BEFORE + ("backbone/block3",),
    "before + fpn": BEFORE + ("backbone/fpn_layer2", "backbone/fpn_layer3", "backbone/fpn_layer4",
                              "backbone/out_conv"),
    "before + attention": BEFORE + ATTENTION,  # chosen: export.FLOAT_MODULES
    "before + upsampling branch": BEFORE + ("stem_2", "refine_1", "refine_2"),
}
# Held-out pairs (seeds no training or calibration set uses): (layout, seed, count, extra options).
PAIRS = [("default", 2800031, 2, {}), ("driving", 2800032, 1, {}), ("driving", 2800035, 1, {"road_disp": (55, 80)}),
         ("room", 2800033, 2, {}), ("default", 2800034, 1, {"num_objects": (40, 90), "far_background": 0.2})]
CONV_TYPES = {"Convolution", "GroupConvolution", "ConvolutionBackpropData", "GroupConvolutionBackpropData"}


def conv_macs(op) -> int:
    """Multiply-accumulates of one (group) convolution or transposed convolution node, static shapes."""
    w = list(op.input(1).get_partial_shape().to_shape())
    if op.get_type_name().endswith("BackpropData"):
        x = list(op.input(0).get_partial_shape().to_shape())
        return int(np.prod(x) * np.prod(w) // x[1])  # every input element meets Cout/g * k * k weights
    out = list(op.output(0).get_partial_shape().to_shape())
    per_output = int(np.prod(w[-3:]))  # Cin/g * kh * kw (the last three dims of both layouts)
    return int(np.prod(out) * per_output)


def pairs(height: int, width: int, max_disp: int) -> list[dict]:
    out = []
    for layout, seed, count, extra in PAIRS:
        ds = SyntheticStereo(num_samples=count, height=height, width=width, max_disp=max_disp, seed=seed,
                             layout=layout, **extra)
        out += [ds[i] for i in range(count)]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", default="synthetic")
    parser.add_argument("--height", type=int, default=544)
    parser.add_argument("--width", type=int, default=960)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--only", help="comma-separated candidate numbers (0-based) to run")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    model = create_model("lightstereo_s", weights=args.weights).eval()
    max_disp = model.config.max_disp
    samples = pairs(args.height, args.width, max_disp)
    with torch.no_grad():  # eval mode: the full-resolution disparity [1, 1, H, W]
        eager = [model(export.normalize_image(s["left"]), export.normalize_image(s["right"]))[0, 0].numpy()
                 for s in samples]
    calibration = export.calibration_pairs(args.height, args.width, max_disp=max_disp)
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = Path(tmp) / "model.onnx"
        export.export_onnx(model, onnx_path, args.height, args.width)
        core = openvino_core()
        fp32 = core.read_model(str(onnx_path))
        convs = [op for op in fp32.get_ops() if op.get_type_name() in CONV_TYPES]
        total = sum(conv_macs(op) for op in convs)
        chosen = range(len(CANDIDATES)) if not args.only else [int(i) for i in args.only.split(",")]
        print(f"{len(samples)} synthetic pairs at {args.height}x{args.width}, weights {args.weights}; "
              f"convolutions {total / 1e9:.1f} GMAC", flush=True)
        print(f"{'#':>2} {'candidate':30s} {'float MACs':>10s} {'mean px':>8s} {'max img px':>10s} {'bad-2 +pts':>10s}"
              f" {'build s':>7s}", flush=True)
        shipped = export.FLOAT_MODULES
        for k, (name, modules) in enumerate(CANDIDATES.items()):
            if k not in chosen:
                continue
            export.FLOAT_MODULES = modules  # read by int8_float_scope, inside quantize_openvino_int8 too
            try:
                t0 = time.perf_counter()
                q = export.quantize_openvino_int8(core.read_model(str(onnx_path)), calibration)
                build = time.perf_counter() - t0
                scope = set(export.int8_float_scope(fp32))
            finally:
                export.FLOAT_MODULES = shipped
            float_share = sum(conv_macs(op) for op in convs if op.get_friendly_name() in scope) / total
            compiled = core.compile_model(q, "CPU", export.openvino_config("int8", args.threads))
            diffs, deltas = [], []
            for s, ref in zip(samples, eager):
                out = compiled({"left": export.normalize_image(s["left"]).numpy(),
                                "right": export.normalize_image(s["right"]).numpy()})
                pred = np.asarray(out[compiled.output("disparity")])[0, 0]
                diffs.append(float(np.abs(pred - ref).mean()))
                deltas.append(stereo_metrics(pred, s["disp"], s["valid"])["bad2"]
                              - stereo_metrics(ref, s["disp"], s["valid"])["bad2"])
            print(f"{k:2d} {name:30s} {100 * float_share:9.1f}% {np.mean(diffs):8.4f} {max(diffs):10.4f}"
                  f" {np.mean(deltas):+10.2f} {build:7.0f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
