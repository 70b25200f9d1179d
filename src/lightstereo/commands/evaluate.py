"""``lightstereo eval``: score a model (or OpenCV SGBM) on a benchmark with the benchmark's protocol.

By default the network alone is scored, at each pair's own size (the benchmarks' protocol);
``--pipeline`` scores the default pipeline that ``lightstereo predict`` runs. Prints the protocol and
a table, and optionally writes the JSON of every number, the predictions as PFM, a self-contained HTML
report and a KITTI submission. Under ``torchrun`` each process takes a shard of
the images and rank 0 writes the merged result.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path, PurePosixPath

KITTI_DATASETS = ("kitti2012", "kitti2015")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .predict import add_pipeline_arguments

    parser.add_argument("--dataset", required=True,
                        help="sceneflow, kitti2012, kitti2015, middlebury2014, eth3d, drivingstereo, folder (your own "
                             "pairs, see docs/own_data.md) or synthetic")
    parser.add_argument("--root", default=None, help="the dataset's root folder (not needed for synthetic)")
    parser.add_argument("--split", default=None,
                        help="train or test (default: the dataset protocol's, e.g. test for SceneFlow); folder: "
                             "all (default), train or val (with --data-option val_fraction=...)")
    parser.add_argument("--protocol", default=None,
                        help="scoring protocol: sceneflow, kitti2015, kitti2012, middlebury2014, eth3d, drivingstereo, "
                             "folder, synthetic "
                             "(default: the dataset's own)")
    parser.add_argument("--data-option", action="append", default=[], metavar="KEY=VALUE",
                        help="a keyword argument of the dataset class, value parsed as YAML (repeatable), e.g. "
                             "for synthetic: --data-option height=256 --data-option max_disp=128 "
                             "--data-option seed=1000003")
    parser.add_argument("--model", default=None, help="network variant (default lightstereo_s)")
    parser.add_argument("--weights", default=None,
                        help="weights file or tag (default: the variant's shipped weights)")
    parser.add_argument("--method", default=None,
                        help="evaluate another method instead of the network: 'sgbm' (OpenCV) or 'package.module:factory'")
    parser.add_argument("--device", default="auto", help="auto, cpu, cuda, cuda:1, ...")
    parser.add_argument("--max-disp", type=int, default=None,
                        help="disparity range of the method, pixels (default: the checkpoint's, or 192)")
    parser.add_argument("--pipeline", action="store_true",
                        help="score the default pipeline that lightstereo predict runs (rows, denoise, auto scale, "
                             "refinement, fusion) instead of the network alone, the benchmarks' protocol")
    add_pipeline_arguments(parser, base="network")
    parser.add_argument("--max-samples", type=int, default=None, help="evaluate only the first N images")
    parser.add_argument("--json", default=None, metavar="OUT.json", help="write every number to this JSON file")
    parser.add_argument("--save-preds", default=None, metavar="DIR", help="save each prediction as DIR/<name>.pfm")
    parser.add_argument("--report", default=None, metavar="OUT.html", help="write a self-contained HTML report")
    parser.add_argument("--report-images", type=int, default=20, metavar="N",
                        help="pictures of the first N images in the report (default 20)")
    parser.add_argument("--kitti-submission", default=None, metavar="DIR",
                        help="write DIR/disp_0/<name>.png as the KITTI server expects (16-bit, disparity * 256)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _safe_relpath(name: str) -> PurePosixPath:
    """A sample name as a relative path that cannot leave the output folder."""
    parts = [p for p in str(name).replace("\\", "/").split("/") if p not in ("", ".", "..")]
    if not parts:
        raise ValueError(f"sample name {name!r} cannot be used as a file name")
    return PurePosixPath(*parts)


def parse_data_options(items: list[str]) -> dict:
    """``["height=256", "num_objects=[10, 45]"]`` -> ``{"height": 256, "num_objects": [10, 45]}``."""
    from ..cli import CLIError
    from ..train import parse_override

    options = {}
    for item in items:
        keys, value = parse_override(item, "--data-option")  # ValueError: a one-line CLI error
        if len(keys) != 1 or not keys[0].isidentifier():
            raise CLIError(f"--data-option expects KEY=VALUE with a plain key, got {item!r}")
        options[keys[0]] = value
    return options


def _check_args(args: argparse.Namespace) -> None:
    from ..cli import CLIError
    from ..data import DATASET_NAMES

    if args.dataset.lower() not in DATASET_NAMES:
        raise CLIError(f"unknown dataset {args.dataset!r} (choose from {', '.join(DATASET_NAMES)})")
    if args.method is not None and (args.model is not None or args.weights is not None):
        raise CLIError("--method evaluates another method: do not combine it with --model/--weights")
    if args.max_samples is not None and args.max_samples < 1:
        raise CLIError(f"--max-samples must be at least 1, got {args.max_samples}")
    stages = [f"--{k}" for k in ("rows", "denoise", "scale", "refine", "fuse") if getattr(args, k) is not None]
    if args.method is not None and (args.pipeline or stages):
        given = "--pipeline" if args.pipeline else stages[0]
        raise CLIError(f"{given} applies to the network; --method runs another method on the pair as given")
    if args.max_disp is not None and args.max_disp < 1:
        raise CLIError(f"--max-disp must be positive, got {args.max_disp}")
    if args.report_images < 0:
        raise CLIError(f"--report-images must be >= 0, got {args.report_images}")
    if args.json is not None and Path(args.json).suffix.lower() != ".json":
        raise CLIError(f"--json {args.json}: the file name must end in .json")
    if args.report is not None and Path(args.report).suffix.lower() not in (".html", ".htm"):
        raise CLIError(f"--report {args.report}: the file name must end in .html")
    if args.kitti_submission is not None and args.dataset.lower().replace("_", "") not in KITTI_DATASETS:
        raise CLIError(f"--kitti-submission is for {' and '.join(KITTI_DATASETS)}, not {args.dataset}")
    for opt in ("json", "report"):
        value = getattr(args, opt)
        if value is not None and Path(value).is_dir():
            raise CLIError(f"--{opt} {value} is a folder; give a file name")
    for opt in ("save_preds", "kitti_submission"):
        value = getattr(args, opt)
        if value is not None and Path(value).exists() and not Path(value).is_dir():
            raise CLIError(f"--{opt.replace('_', '-')} {value} exists and is not a folder")


def run(args: argparse.Namespace) -> int:
    from ..evaluate import evaluate, format_table, get_protocol, init_distributed, load_method, model_predict_fn
    from .predict import pipeline_from_args

    _check_args(args)
    pipeline = pipeline_from_args(args, base="default" if args.pipeline else "network")
    protocol = get_protocol(args.protocol or args.dataset)
    # The split follows the dataset, even when another protocol scores it.
    split = args.split or get_protocol(args.dataset).default_split or "train"

    use_cuda = False
    if args.method is None:
        from ..utils import resolve_device

        use_cuda = resolve_device(args.device).type == "cuda"
    dist_info = init_distributed(use_cuda)
    try:
        from ..data import build_dataset

        options = dict(protocol.dataset_options) if args.protocol is None else {}
        data_options = parse_data_options(args.data_option)
        options.update(data_options)
        try:
            dataset = build_dataset(args.dataset, args.root, split, **options)
        except TypeError as exc:  # an option the dataset class does not take
            raise ValueError(f"{args.dataset}: bad --data-option ({exc})") from None
        if len(dataset) == 0:
            raise ValueError(f"{args.dataset} at {args.root} ({split}) has no images")

        if args.method is not None:
            predict_fn = load_method(args.method)(max_disp=args.max_disp or 192, device=args.device)
            method = args.method
        else:
            device = args.device
            if use_cuda and dist_info.world_size > 1:
                device = f"cuda:{dist_info.local_rank}"
            predict_fn = model_predict_fn(args.model, args.weights, device, args.max_disp, pipeline=pipeline)
            method = predict_fn.label
            if dist_info.is_main:
                print("scoring " + ("the network alone, at each pair's own size: the benchmarks' protocol "
                                    "(--pipeline scores what lightstereo predict runs)" if pipeline.network_only
                                    else f"the pipeline: {pipeline.describe()}"))

        on_sample = _make_on_sample(args)
        result = evaluate(dataset, predict_fn, protocol, max_samples=args.max_samples, dist_info=dist_info,
                          progress=not args.no_progress, on_sample=on_sample, dataset_name=args.dataset,
                          split=split, method=method)
        if dist_info.is_main:
            print(format_table(result))
            if args.json:
                from ..utils import atomic_path

                # allow_nan=False: the metrics never produce NaN; if they did, failing beats writing bad JSON.
                doc = result.to_dict()
                if data_options:  # what --data-option changed, so the JSON says which scenes were scored
                    doc["dataset_options"] = data_options
                text = json.dumps(doc, indent=2, allow_nan=False)
                with atomic_path(args.json) as tmp:
                    tmp.write_text(text + "\n", encoding="utf-8")
                print(f"wrote {args.json}")
            if args.report:
                from ..report import write_report

                write_report(args.report, result, result.extras)
                print(f"wrote {args.report}")
            if args.save_preds:
                print(f"wrote {result.n_images} predictions to {args.save_preds}/")
            if args.kitti_submission:
                print(f"wrote {result.n_images} KITTI submission files to {Path(args.kitti_submission) / 'disp_0'}/")
    finally:
        if dist_info.world_size > 1:
            import torch.distributed as dist

            if dist.is_initialized():
                dist.destroy_process_group()
    return 0


def _make_on_sample(args: argparse.Namespace):
    """Per-image side outputs: PFM predictions, KITTI PNGs and the report's pictures."""
    if not (args.save_preds or args.kitti_submission or (args.report and args.report_images)):
        return None

    def on_sample(index, sample, pred):
        name = str(sample["name"])
        if args.save_preds:
            from ..data.io import write_pfm

            rel = _safe_relpath(name)
            write_pfm(Path(args.save_preds) / rel.parent / f"{rel.name}.pfm", pred)
        if args.kitti_submission:
            from ..data.io import write_kitti_disparity

            # The server wants disp_0/<image>_10.png; the name's last component is the image's stem.
            base = _safe_relpath(name).name
            stem = base[:-4] if base.lower().endswith(".png") else base
            write_kitti_disparity(Path(args.kitti_submission) / "disp_0" / f"{stem}.png", pred)
        if args.report and index < args.report_images:
            from ..report import image_panels

            return {"name": name, "pictures": image_panels(sample, pred)}
        return None

    return on_sample
