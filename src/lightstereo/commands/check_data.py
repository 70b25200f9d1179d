"""``lightstereo check-data``: is a dataset tree sound? Counts, sizes, disparity range, and the problems found.

Exit status 0 when every checked pair loads and agrees with itself, 2 when problems were found (they are
listed) or when the tree cannot be scanned at all.
"""
from __future__ import annotations

import argparse
import sys
from collections import Counter

import numpy as np

from ..data.datasets import DATASET_NAMES, build_dataset

# Options that only some datasets take: option name -> (keyword, datasets that accept it).
_SPECIFIC = {
    "subsets": ("subsets", ("sceneflow",)),
    "pass_name": ("pass_name", ("sceneflow",)),
    "resolution": ("resolution", ("middlebury2014",)),
    "nonocc": ("nonocc", ("kitti2012", "kitti2015", "middlebury2014", "eth3d", "synthetic")),
    "file_list": ("file_list", ("sceneflow", "kitti2012", "kitti2015", "middlebury2014", "eth3d", "drivingstereo",
                                "folder")),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", required=True, choices=DATASET_NAMES, help="which benchmark layout")
    parser.add_argument("--root", help="the dataset's root folder (not needed for synthetic)")
    parser.add_argument("--split", default="train",
                        help="train or test (default: train); folder: all, train or val; drivingstereo: also "
                             "sunny, cloudy, foggy or rainy")
    parser.add_argument("--file-list", dest="file_list", help="a 'left right disp' list relative to --root, "
                        "instead of scanning the tree")
    parser.add_argument("--subsets", help="sceneflow: comma-separated subsets (flyingthings3d,driving,monkaa)")
    parser.add_argument("--pass", dest="pass_name", choices=("finalpass", "cleanpass"), help="sceneflow: render pass")
    parser.add_argument("--resolution", choices=("Q", "H", "F"), help="middlebury2014: MiddEval3 resolution")
    parser.add_argument("--nonocc", action="store_true", default=None,
                        help="count only non-occluded pixels as valid (where the benchmark has masks)")
    parser.add_argument("--data-option", action="append", default=[], metavar="KEY=VALUE",
                        help="a keyword argument of the dataset class, value parsed as YAML (repeatable), as in "
                             "lightstereo eval; e.g. for folder: --data-option focal=721.5 --data-option baseline=0.54")
    parser.add_argument("--limit", type=int, default=0, help="load only the first N pairs (default: all)")
    parser.add_argument("--max-problems", type=int, default=10, help="list at most this many problems (default 10)")


def _dataset_kwargs(args: argparse.Namespace) -> dict:
    kwargs = {}
    for option, (keyword, accepted) in _SPECIFIC.items():
        value = getattr(args, option)
        if value is None:
            continue
        if args.dataset not in accepted:
            flag = "--" + {"pass_name": "pass", "file_list": "file-list"}.get(option, option)
            raise ValueError(f"{flag} does not apply to --dataset {args.dataset}")
        if option == "subsets":
            value = tuple(s.strip() for s in value.split(",") if s.strip())
        kwargs[keyword] = value
    from .evaluate import parse_data_options

    for key, value in parse_data_options(getattr(args, "data_option", [])).items():
        if key in kwargs or key == "strict":
            raise ValueError(f"--data-option {key} repeats an option set otherwise")
        kwargs[key] = value
    if args.dataset != "synthetic":
        kwargs["strict"] = False  # collect every scanning problem instead of stopping at the first
    return kwargs


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _pair_name(dataset, index: int) -> str:
    files = getattr(dataset, "files", None)
    return files(index).name if files is not None else f"sample {index}"


def run(args: argparse.Namespace) -> int:
    if args.limit < 0 or args.max_problems < 1:
        raise ValueError("--limit must be >= 0 and --max-problems >= 1")
    if args.dataset != "synthetic" and not args.root:
        raise ValueError(f"--dataset {args.dataset} needs --root DIR")
    try:
        dataset = build_dataset(args.dataset, args.root, args.split, **_dataset_kwargs(args))
    except TypeError as exc:  # an option the dataset class does not take
        raise ValueError(f"{args.dataset}: bad --data-option ({exc})") from None
    problems = [str(p) for p in getattr(dataset, "problems", [])]
    total = len(dataset)
    count = min(total, args.limit) if args.limit else total
    load = getattr(dataset, "load", dataset.__getitem__)  # skip any transform: check the files themselves

    sizes: Counter[str] = Counter()
    with_gt = 0
    valid_px = gt_px = 0
    d_min, d_max = np.inf, -np.inf
    for i in range(count):
        try:
            sample = load(i)
        except (ValueError, OSError) as exc:  # OSError covers missing and unreadable files
            problems.append(f"{_pair_name(dataset, i)}: {exc}")
            continue
        h, w = sample["left"].shape[:2]
        sizes[f"{h}x{w}"] += 1
        if not sample.get("has_gt", True):
            continue
        with_gt += 1
        valid = sample["valid"]
        disp = sample["disp"][valid]
        gt_px += valid.size
        valid_px += int(valid.sum())
        if disp.size:
            lo, hi = float(disp.min()), float(disp.max())
            d_min, d_max = min(d_min, lo), max(d_max, hi)
            # A disparity as wide as the image means a wrong encoding (e.g. a KITTI PNG read without the /256).
            if hi >= w:
                problems.append(f"{sample['name']}: disparity up to {hi:g} px but the image is only {w} px wide")
        else:
            problems.append(f"{sample['name']}: ground truth has no valid pixel")

    where = f" at {args.root}" if args.root and args.dataset != "synthetic" else ""
    checked = f"checked {count}" if count < total else "all checked"
    print(f"{args.dataset} {args.split}{where}: {_plural(total, 'pair')} ({checked})")
    if sizes:
        print("  image sizes: " + ", ".join(f"{s} ({n})" for s, n in sizes.most_common()))
    if with_gt:
        share = 100.0 * valid_px / max(gt_px, 1)
        print(f"  ground truth: {_plural(with_gt, 'pair')}, {share:.1f}% of their pixels valid")
        if np.isfinite(d_min):
            print(f"  disparity: {d_min:.2f} to {d_max:.2f} px over valid pixels")
    elif count:
        print("  ground truth: none (test split)")
    if total == 0:
        problems.append("no stereo pairs found")
    if not problems:
        print("  problems: none")
        return 0
    shown = problems[:args.max_problems]
    extra = f", first {len(shown)} listed" if len(shown) < len(problems) else ""
    print(f"  problems: {len(problems)}{extra}")
    for p in shown:
        print(f"    - {p}")
    print(f"error: {_plural(len(problems), 'problem')} found in the {args.dataset} data",
          file=sys.stderr)
    return 2
