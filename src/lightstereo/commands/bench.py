"""``lightstereo bench``: latency, memory, MACs and accuracy of each inference backend, and with
``--pipeline`` the default pipeline's time per pair beside the network alone's."""
from __future__ import annotations

import argparse


def _csv(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default="lightstereo_s", help="variant (default lightstereo_s)")
    parser.add_argument("--weights", default=None,
                        help="weights path or tag (default: shipped weights if any, else random; 'random' forces it)")
    parser.add_argument("--height", type=int, default=544, help="input height in pixels (multiple of 32)")
    parser.add_argument("--width", type=int, default=960, help="input width in pixels (multiple of 32)")
    parser.add_argument("--batch", type=int, default=1, help="pairs per call")
    parser.add_argument("--max-disp", type=int, default=192, help="disparity range in pixels (multiple of 4)")
    parser.add_argument("--backends", default="torch,onnxruntime,openvino,auto",
                        help="comma-separated: torch, torch-compile, cuda-graphs, onnxruntime, openvino, auto "
                             "(an eager fp32 PyTorch row is always added as the yardstick)")
    parser.add_argument("--precision", default=None,
                        help="comma-separated fp32,bf16,fp16,int8 (each backend runs those it supports); "
                             "default: each backend's default precision")
    parser.add_argument("--device", default="cpu", help="cpu or cuda[:i]")
    parser.add_argument("--threads", type=int, default=None, help="CPU threads (default: torch's)")
    parser.add_argument("--repeat", type=int, default=10, help="timed calls per row")
    parser.add_argument("--warmup", type=int, default=2, help="untimed calls per row before timing")
    parser.add_argument("--stages", action="store_true", help="also time each stage of eager fp32 PyTorch")
    parser.add_argument("--mode", default="latency",
                        help="comma-separated latency,throughput: OpenVINO rows per mode (throughput: OpenVINO's "
                             "THROUGHPUT hint with several requests in flight, reported as ms per pair)")
    parser.add_argument("--profile", action="store_true",
                        help="also print OpenVINO's per-layer performance counters (PERF_COUNT) of each OpenVINO row")
    parser.add_argument("--refine", action="store_true",
                        help="also time the refinement's fill (as predict --refine lr runs it, without the "
                             "left-right mask) on the network's map of one pair")
    parser.add_argument("--denoise", action="store_true",
                        help="also time predict --denoise auto's work on one pair: its two noise gates and the "
                             "filter of both views")
    parser.add_argument("--fuse", action="store_true",
                        help="also time predict's fusion (planes, --fuse auto with the shipped weights) on one "
                             "pair: SGBM, the model's features and its choice, the seeded refinement and the planes")
    parser.add_argument("--pipeline", nargs="?", const="", default=None, metavar="WxH[,WxH...]",
                        help="also time the default pipeline beside the network alone per pair, and each of its "
                             "stages, on the Cones pair resized to each size (default: --width x --height), e.g. "
                             "--pipeline 640x480,1242x375")
    parser.add_argument("--pipeline-backend", default="auto",
                        help="the backend both run on for --pipeline (default: %(default)s, as predict)")
    parser.add_argument("--json", default=None, help="write the report as JSON here")
    parser.add_argument("--cache-dir", default=None, help="backends' cache (default $LIGHTSTEREO_CACHE or "
                                                         "~/.cache/lightstereo)")


def run(args: argparse.Namespace) -> int:
    import json

    from ..backends import BACKEND_PRECISIONS
    from ..bench import format_report, run_bench
    from ..export import build_model, check_size
    from ..utils import atomic_path, resolve_device

    check_size(args.height, args.width)
    backends = _csv(args.backends)
    if not backends:
        raise ValueError("--backends is empty")
    known = {"auto", *BACKEND_PRECISIONS}
    unknown = [b for b in backends if b not in known]
    if unknown:
        raise ValueError(f"unknown backend(s) {', '.join(unknown)}; choose from {', '.join(sorted(known))}")
    precisions = _csv(args.precision) if args.precision else None
    bad = [p for p in precisions or [] if p not in ("fp32", "bf16", "fp16", "int8")]
    if bad:
        raise ValueError(f"unknown precision(s) {', '.join(bad)}; choose from fp32, bf16, fp16, int8")
    modes = _csv(args.mode)
    bad_modes = [m for m in modes if m not in ("latency", "throughput")]
    if bad_modes or not modes:
        raise ValueError(f"unknown mode(s) {', '.join(bad_modes) or '(none)'}; choose from latency, throughput")
    if args.threads is not None and args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    sizes = None
    if args.pipeline is not None:
        from ..pipeline_bench import parse_sizes

        sizes = parse_sizes(args.pipeline or f"{args.width}x{args.height}")
    device = resolve_device(args.device)
    model, weights, trained = build_model(args.model, args.weights, args.max_disp)
    print(f"benchmarking {model.config.name} at {args.batch}x3x{args.height}x{args.width} on {device}; "
          f"weights: {weights}", flush=True)
    report = run_bench(model, weights=weights, trained=trained, height=args.height, width=args.width,
                       batch=args.batch, backends=backends, precisions=precisions, threads=args.threads,
                       repeat=args.repeat, warmup=args.warmup, device=device, stages=args.stages,
                       cache_dir=args.cache_dir, modes=tuple(modes), profile=args.profile,
                       refine=args.refine, denoise=args.denoise, fuse=args.fuse)
    print(format_report(report))
    if sizes is not None:
        from ..pipeline_bench import format_pipeline, time_pipeline

        random = args.weights is not None and str(args.weights) == "random"  # the instance: random weights
        report["pipeline"] = time_pipeline(model if random else args.model, None if random else args.weights,
                                           sizes, backend=args.pipeline_backend,
                                           device=str(device), repeat=args.repeat, warmup=args.warmup)
        print()
        print(format_pipeline(report["pipeline"]))
    if args.json:
        with atomic_path(args.json) as tmp:
            tmp.write_text(json.dumps(report, indent=2))
        print(f"wrote {args.json}")
    return 0
