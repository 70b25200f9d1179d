"""``lightstereo export``: ONNX, OpenVINO IR, torch.export or TorchScript, checked against PyTorch on the Cones
pair."""
from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", required=True, help="variant, e.g. lightstereo_s")
    parser.add_argument("--weights", default=None,
                        help="weights path or tag (default: the variant's shipped weights if any, else random; "
                             "'random' forces random initialisation)")
    parser.add_argument("--format", required=True, choices=("onnx", "openvino", "pt2", "torchscript"),
                        help="pt2: torch.export (load with torch.export.load); torchscript: PyTorch before 2.16")
    parser.add_argument("--out", required=True, help="output file (.onnx, .xml with a .bin beside it, .pt2 or .pt)")
    parser.add_argument("--height", type=int, default=544, help="export height in pixels (multiple of 32)")
    parser.add_argument("--width", type=int, default=960, help="export width in pixels (multiple of 32)")
    parser.add_argument("--dynamic", action="store_true", help="symbolic batch, height and width (multiples of 32)")
    parser.add_argument("--precision", default="fp32", choices=("fp32", "fp16", "bf16", "int8"),
                        help="fp32 (default), fp16, bf16, or int8 (OpenVINO only: NNCF post-training quantisation "
                             "calibrated on synthetic pairs; needs pip install 'lightstereo[int8]')")
    parser.add_argument("--max-disp", type=int, default=192, help="disparity range in pixels (multiple of 4)")
    parser.add_argument("--tolerance", type=float, default=None,
                        help="max mean abs disparity difference vs PyTorch in pixels (default 0.01 fp32, 0.1 fp16/bf16, "
                             "1 int8)")


def run(args: argparse.Namespace) -> int:
    from ..export import FORMAT_PRECISIONS, build_model, check_size, export_model, require_torchscript

    check_size(args.height, args.width)
    if args.format == "torchscript":
        require_torchscript()  # before the model is built
    if args.precision not in FORMAT_PRECISIONS[args.format]:
        raise ValueError(f"{args.format} export supports precision {', '.join(FORMAT_PRECISIONS[args.format])}, "
                         f"not {args.precision}")
    if args.tolerance is not None and not args.tolerance >= 0:
        raise ValueError(f"--tolerance must be >= 0, got {args.tolerance}")
    model, weights, _ = build_model(args.model, args.weights, args.max_disp)
    print(f"model {model.config.name}, weights: {weights}")
    # Over tolerance, export_model raises ExportCheckError (a ValueError: exit 2) and leaves no file.
    report = export_model(model, args.format, args.out, args.height, args.width, dynamic=args.dynamic,
                          precision=args.precision, tolerance=args.tolerance)
    shape = "dynamic [B,3,H,W]" if args.dynamic else f"[1,3,{args.height},{args.width}]"
    print(f"wrote {', '.join(report['files'])}  ({args.format}, {args.precision}, inputs left/right {shape}, "
          f"output disparity)")
    for c in report["checks"]:
        print(f"check at {c['height']}x{c['width']} on the Cones pair vs eager fp32 PyTorch: "
              f"max abs diff {c['max_abs_diff_px']:.5f} px, mean abs diff {c['mean_abs_diff_px']:.6f} px "
              f"(tolerance {report['tolerance_px']:g} px mean)")
    return 0
