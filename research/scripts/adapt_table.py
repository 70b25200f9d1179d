#!/usr/bin/env python
"""Score ``lightstereo adapt`` where the truth is known: a synthetic family stands in for a camera.

One draw of the family (``--adapt-root``, written by ``synthetic_folder.py``) is what the user records
and adapts on; another draw (``--score-root``) is frames the adapted network never saw, scored against
their ground truth. Runs ``lightstereo eval --dataset folder`` on the score draw for the shipped and
the adapted weights, the network alone (as ``video --network-only`` runs it) and the default pipeline,
and prints one markdown table (bad-2, bad-3, EPE, all pixels with ground truth, per-image mean)::

    python research/scripts/synthetic_folder.py rooms_a --count 120 --height 240 --width 320 \\
        --option seed=6400001 --option layout=room --option sensor_noise=2 --option max_disp=64
    python research/scripts/synthetic_folder.py rooms_b --count 40 --height 240 --width 320 \\
        --option seed=6400002 --option layout=room --option sensor_noise=2 --option max_disp=64
    lightstereo adapt rooms_a/left rooms_a/right -o rooms_adapted.safetensors
    python research/scripts/adapt_table.py --score-root rooms_b --adapted rooms_adapted.safetensors

The pipeline's ``fuse auto`` is ``planes`` for the shipped weights and for files adapted from them (their
metadata says so: adapt's and export-weights' means of the two), ``off`` for others, so the adapted
weights' pipeline is scored with ``--fuse planes`` too.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path


def run_eval(root: str, weights: str, extra: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "eval.json"
        cmd = [sys.executable, "-m", "lightstereo", "eval", "--dataset", "folder", "--root", root, "--weights", weights,
               *extra, "--json", str(out), "--no-progress"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"eval failed ({' '.join(cmd)}): {proc.stderr.strip().splitlines()[-1:]}")
        return json.loads(out.read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--score-root", required=True, help="the draw scored against its ground truth")
    parser.add_argument("--adapted", required=True, help="the weights lightstereo adapt wrote")
    parser.add_argument("--shipped", default="synthetic", help="the weights adapted from (default %(default)s)")
    parser.add_argument("--metric", choices=("bad2", "d1"), default="bad2",
                        help="the gap's metric: bad2 (per-image mean) or d1 (D1-all pooled over the frames, as "
                             "KITTI and the model card's driving sets count it)")
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args(argv)
    rows = [("shipped, network alone", args.shipped, ["--scale", "1"]),
            ("shipped, default pipeline", args.shipped, ["--pipeline"]),
            ("adapted, network alone", args.adapted, ["--scale", "1"]),
            ("adapted, default pipeline (fuse auto)", args.adapted, ["--pipeline"]),
            ("adapted, default pipeline with --fuse planes", args.adapted, ["--pipeline", "--fuse", "planes"])]
    figures = {}
    print("| weights, what runs | bad-2 % | bad-3 % | EPE px | D1-all % (pooled) |\n|---|---:|---:|---:|---:|")
    for label, weights, extra in rows:
        report = run_eval(args.score_root, weights, extra)
        m, pooled = report["per_image_mean"], report["pooled"]
        figures[label] = {"bad2": m["bad2"], "bad3": m["bad3"], "epe": m["epe"], "d1": pooled["d1"]}
        print(f"| {label} | {m['bad2']:.2f} | {m['bad3']:.2f} | {m['epe']:.3f} | {pooled['d1']:.2f} |", flush=True)
    alone, pipe, adapted = (figures[k][args.metric] for k in ("shipped, network alone", "shipped, default pipeline",
                                                               "adapted, network alone"))
    if alone > pipe:
        print(f"\nthe adapted network alone closes {100 * (alone - adapted) / (alone - pipe):.0f} % of the "
              f"{args.metric} gap between the shipped network alone and the default pipeline")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
