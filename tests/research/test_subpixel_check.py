"""research/scripts/subpixel_check.py: the bicubic re-render and the report."""
from __future__ import annotations

import cv2
import numpy as np

from lightstereo.data import synthetic


def test_bicubic_render_changes_the_right_view_only_slightly_and_keeps_the_truth(monkeypatch):
    ds = synthetic.SyntheticStereo(num_samples=1, height=48, width=96, max_disp=24, seed=5)
    a = ds[0]
    monkeypatch.setattr(synthetic.Layer, "interpolation", cv2.INTER_CUBIC)  # what the script sets
    b = ds[0]
    np.testing.assert_array_equal(a["disp"], b["disp"])
    np.testing.assert_array_equal(a["occluded"], b["occluded"])
    diff = np.abs(a["right"].astype(int) - b["right"].astype(int))
    assert diff.max() > 0  # a different sampler really ran ...
    assert diff.mean() < 3  # ... on the same scene


def test_report_and_sampler_restored(capsys, load_script, monkeypatch):
    from lightstereo.pipeline import PipelineConfig

    script = load_script("subpixel_check")
    built = []
    real = script.StereoPredictor.__init__

    def spy(self, *args, **kwargs):
        real(self, *args, **kwargs)
        built.append((self.backend, self.pipeline))

    monkeypatch.setattr(script.StereoPredictor, "__init__", spy)
    original = synthetic.Layer.interpolation
    assert script.main(["--samples", "1"]) == 0
    assert built == [("torch", PipelineConfig.preset("network"))]  # the network alone, at the pairs' own size
    assert synthetic.Layer.interpolation == original == cv2.INTER_LINEAR
    out = capsys.readouterr().out.splitlines()
    rows = {line.split()[0]: [float(v) for v in line.split()[1:]] for line in out if line.startswith(("bilinear", "bicubic"))}
    assert set(rows) == {"bilinear", "bicubic"}
    for epe, b05, b1, b2 in rows.values():
        assert 0 < epe < 20 and 0 <= b2 <= b1 <= b05 <= 100
    assert sum(line.strip().startswith(("0.", "1.")) for line in out) == script.BINS


def test_bad_sample_count(capsys, load_script):
    assert load_script("subpixel_check").main(["--samples", "0"]) == 2
    err = capsys.readouterr().err
    assert "--samples" in err and len(err.strip().splitlines()) == 1
