#!/usr/bin/env python
"""Candidate label rules of ``lightstereo adapt`` on an exploration draw of noisy rooms whose truth is known.

For each pair the default pipeline runs on the pair and on its mirror (flipped, swapped), the network
alone on the pair; each rule keeps some pixels of the pipeline's answer. Prints, over the pixels with
ground truth: the share kept, the share of the kept ones off by more than 3 px, and the share of all
pixels that a rule teaches (the network alone off by more than 3 px there, the label not)::

    python research/scripts/label_rules.py 6400090 12

The rule adapt uses was chosen on seed 6400090 (never scored): the most teachable pixels among the
rules whose kept pixels are off by more than 3 px at no more than 5 % of them.
"""
from __future__ import annotations

import sys

import numpy as np


def main(argv: list[str]) -> int:
    from lightstereo import StereoPredictor
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.pipeline.refine import lr_consistency

    seed, count = int(argv[0]), int(argv[1])
    data = SyntheticStereo(count, 240, 320, seed=seed, layout="room", sensor_noise=2.0, max_disp=64)
    pipeline = StereoPredictor(lr_check=True, lr_threshold=1.0)  # valid: against the network's mirrored pass
    network = StereoPredictor(pipeline="network")
    sums: dict[str, list[int]] = {}  # rule -> [kept, kept and wrong, pixels, teachable]
    for i in range(count):
        s = data[i]
        left, right, truth, has = s["left"], s["right"], s["disp"], s["valid"]
        r = pipeline(left, right)
        mirrored = pipeline(np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]))
        right_view = np.ascontiguousarray(mirrored.disparity[:, ::-1])
        wrong = np.abs(r.disparity - truth) > 3
        network_wrong = np.abs(network(left, right).disparity - truth) > 3
        own1, own2 = (lr_consistency(r.disparity, right_view, t) for t in (1.0, 2.0))
        sure = r.confidence >= 0.7
        rules = {"network's mirrored pass & confidence >= 0.7": r.valid & sure,
                 "network's mirrored pass": r.valid,
                 "pipeline's mirror, 1 px": own1,
                 "pipeline's mirror, 2 px": own2,
                 "pipeline's mirror, 1 px & confidence >= 0.7": own1 & sure,
                 "every pixel": np.ones_like(has)}
        for name, keep in rules.items():
            k = keep & has
            acc = sums.setdefault(name, [0, 0, 0, 0])
            acc[0] += int(k.sum())
            acc[1] += int((k & wrong).sum())
            acc[2] += int(has.sum())
            acc[3] += int((k & ~wrong & network_wrong).sum())
    print("| rule | kept % | kept off > 3 px % | teachable % |\n|---|---:|---:|---:|")
    for name, (kept, bad, pixels, teach) in sums.items():
        print(f"| {name} | {100 * kept / pixels:.1f} | {100 * bad / max(kept, 1):.2f} | {100 * teach / pixels:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
