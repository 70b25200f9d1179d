"""The default pipeline as a whole, with the shipped weights: its accuracy held on Cones and on a small
held-out synthetic set, each stage paying where the model card says it does, and each stage receiving
what the one before it produced."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import lightstereo
from lightstereo.data.io import read_image, read_pfm
from lightstereo.data.synthetic import SyntheticStereo
from lightstereo.metrics import stereo_metrics
from lightstereo.pipeline import PipelineConfig
from lightstereo.pipeline import run as run_mod
from lightstereo.pipeline.denoise import denoise_views
from lightstereo.pipeline.refine import lr_consistency
from lightstereo.pipeline.rows import shift_rows
from lightstereo.predict import StereoPredictor, to_rgb_float

CONES = Path(lightstereo.__file__).parent / "assets" / "cones"


@pytest.fixture(scope="module")
def shipped():
    """The default pipeline with the shipped weights, in fp32 PyTorch (the model card's arithmetic)."""
    return StereoPredictor(device="cpu", backend="torch")


def _variant(shipped: StereoPredictor, **changes) -> StereoPredictor:
    return StereoPredictor(shipped.model, device="cpu", backend="torch",
                           pipeline=shipped.pipeline.replace(**changes))


# Held out: seeds of no validation set, no exploration draw and no other test. Each family is one where
# a stage acts: sensor noise (denoise, fuse), a right view 1 px low (rows), dense clutter (scale, refine,
# fuse). bad-2 % of the default pipeline with stage 48's weights (torch fp32; mean of two pairs): noisy
# rooms 19.55, misaligned rooms 1.13, clutter 26.04 (stage 41's: 19.38, 1.31, 28.94). Clutter's first
# pair moves 2 points with a 0.5 % change of scale: two pairs are this set's noise.
HELD_OUT = {
    "noisy rooms": dict(layout="room", height=192, width=256, max_disp=64, seed=6100001, sensor_noise=2.0),
    "misaligned rooms": dict(layout="room", height=192, width=256, max_disp=64, seed=6100002, right_dy=1.0),
    "clutter": dict(height=160, width=288, max_disp=96, num_objects=[30, 60], seed=6100003),
}
HELD_OUT_BAD2 = {"noisy rooms": 19.55, "misaligned rooms": 1.13, "clutter": 26.04}
TOLERANCE = 0.5  # points: other CPU families' kernels round a few pixels differently


def _bad2(predictor: StereoPredictor, family: str) -> float:
    scenes = SyntheticStereo(num_samples=2, **HELD_OUT[family])
    bad = []
    for i in range(len(scenes)):
        s = scenes[i]
        err = np.abs(predictor(s["left"], s["right"]).disparity - s["disp"])[s["valid"]]
        bad.append(100.0 * float(np.mean(err > 2.0)))
    return float(np.mean(bad))


def test_the_default_pipeline_holds_the_model_card_s_cones_figures(shipped):
    # The card: Cones as predict runs it, bad-2 9.01 % / EPE 0.85 px on all pixels with ground truth,
    # 3.44 % / 0.44 px on the non-occluded ones; the network alone at scale 1: 18.90 %.
    left, right = read_image(CONES / "im0.png"), read_image(CONES / "im1.png")
    gt = read_pfm(CONES / "disp0GT.pfm")
    nonocc = read_image(CONES / "mask0nocc.png") == 255
    result = shipped(left, right)
    every, visible = stereo_metrics(result.disparity, gt), stereo_metrics(result.disparity, gt, nonocc)
    assert every["bad2"] <= 9.01 + 0.3 and every["epe"] <= 0.85 + 0.05, every
    assert visible["bad2"] <= 3.44 + 0.3 and visible["epe"] <= 0.44 + 0.05, visible
    assert result.scale == pytest.approx(2.0) and result.fused > 0.0
    # The scale stage pays on this small pair (the card: 18.90 % at scale 1, 11.25 % at auto, network alone;
    # the pipeline at scale 1: 10.25 %, docs/pipeline.md).
    at_1 = stereo_metrics(_variant(shipped, scale=1.0)(left, right).disparity, gt)
    assert at_1["bad2"] > every["bad2"] + 0.8, (at_1["bad2"], every["bad2"])


@pytest.mark.parametrize("family", sorted(HELD_OUT))
def test_the_default_pipeline_holds_its_figure_on_the_held_out_set(shipped, family):
    assert _bad2(shipped, family) <= HELD_OUT_BAD2[family] + TOLERANCE


@pytest.mark.parametrize("family, stage, without", [
    ("noisy rooms", "denoise", "off"),   # card: noisy 640x480 rooms, 36.55 % alone, 19.80 % as predict runs it
    ("noisy rooms", "fuse", "off"),
    ("misaligned rooms", "rows", "off"),  # card: rooms 1 px low, auto 28.61 %, with --rows fix 12.75 %
    ("clutter", "refine", "off"),         # card: clutter bad-3 45.80 % at auto, 32.85 % as predict runs it
    ("clutter", "fuse", "off"),
    ("clutter", "scale", 1.0),            # card: clutter bad-3 46.04 % at scale 1, 45.80 % at auto
])
def test_each_stage_pays_where_the_model_card_says_it_does(shipped, family, stage, without):
    # Measured with stage 48's weights, bad-2 % without the stage: noisy rooms denoise 22.28, fuse 25.98;
    # misaligned rooms rows 2.83; clutter refine 27.43, fuse 32.10, scale 30.31.
    assert _bad2(_variant(shipped, **{stage: without}), family) > HELD_OUT_BAD2[family] + 0.5


class _Spy:
    """Records what a stage function was called with, and calls it."""

    def __init__(self, monkeypatch, name: str) -> None:
        self.calls, self.real = [], getattr(run_mod, name)
        monkeypatch.setattr(run_mod, name, self)

    def __call__(self, *args, **kwargs):
        self.calls.append((args, kwargs))
        return self.real(*args, **kwargs)


def test_with_rows_fixed_and_auto_scale_the_fusion_gets_the_moved_view_and_the_scaled_passes(shipped, monkeypatch):
    s = SyntheticStereo(num_samples=1, **HELD_OUT["misaligned rooms"])[0]
    fuse, refine = _Spy(monkeypatch, "fuse_planes"), _Spy(monkeypatch, "refine_disparity")
    result = _variant(shipped, lr_check=True)(s["left"], s["right"])
    assert result.row_shift == pytest.approx(-1.0, abs=0.15) and result.scale > 1.0 and result.denoised == 0.0
    (inputs, *_), _ = fuse.calls[0]
    left, right = to_rgb_float(s["left"]), to_rgb_float(s["right"])
    moved = shift_rows(right, result.row_shift, tilt=result.row_tilt)
    np.testing.assert_array_equal(inputs.left, left)
    np.testing.assert_array_equal(inputs.right, moved)  # the right view as the network matched it
    # The network's own passes on the moved pair, the plain one at the chosen scale and the mirrored one at
    # most at 1 (ScaleConfig.mirror_max): what the fusion and refinement read.
    assert shipped.pipeline.scaling.mirror_max == 1.0
    passes = shipped._passes(left, moved, result.scale)
    passes.disparity_right = shipped._passes(left, moved, 1.0, left=False, right=True).disparity_right
    np.testing.assert_array_equal(inputs.network, passes.disparity)
    np.testing.assert_array_equal(inputs.confidence, passes.confidence)
    np.testing.assert_array_equal(result.disparity_right, passes.disparity_right)
    consistent = lr_consistency(passes.disparity, passes.disparity_right, shipped.pipeline.refinement.lr_threshold)
    np.testing.assert_array_equal(inputs.consistent, consistent)
    (refined_from, _, guide), kwargs = refine.calls[0]
    np.testing.assert_array_equal(refined_from, passes.disparity)
    np.testing.assert_array_equal(kwargs["consistent"], consistent)
    np.testing.assert_array_equal(guide, left)
    np.testing.assert_array_equal(inputs.disparity, refine.real(passes.disparity, passes.confidence, left,
                                                                consistent=consistent, limit=192.0,
                                                                config=shipped.pipeline.refinement))
    # lr_check marks the fused map's inconsistent pixels, and leaves the disparity alone.
    np.testing.assert_array_equal(result.valid, lr_consistency(result.disparity, passes.disparity_right, 1.0))
    assert not result.valid.all()
    plain = _variant(shipped)(s["left"], s["right"])
    np.testing.assert_array_equal(plain.disparity, result.disparity)
    assert plain.valid.all()


def test_a_denoised_pair_reaches_the_network_the_refinement_and_the_fusion_smoothed(shipped, monkeypatch):
    s = SyntheticStereo(num_samples=1, **HELD_OUT["noisy rooms"])[0]
    fuse, refine = _Spy(monkeypatch, "fuse_planes"), _Spy(monkeypatch, "refine_disparity")
    seen = []
    real = shipped._infer_tensors
    monkeypatch.setattr(shipped, "_infer_tensors", lambda l, r: seen.append(l) or real(l, r))
    result = shipped(s["left"], s["right"])
    assert result.denoised > 1.0 and result.scale == 1.0  # the gate fired; noisy plain pairs stay at scale 1
    left, right = denoise_views(to_rgb_float(s["left"]), to_rgb_float(s["right"]), result.denoised)
    (inputs, *_), _ = fuse.calls[0]
    np.testing.assert_array_equal(inputs.left, left)
    np.testing.assert_array_equal(inputs.right, right)
    assert inputs.noise == result.denoised
    np.testing.assert_array_equal(refine.calls[0][0][2], left)  # the refinement's guide: the denoised view
    assert len(seen) == 2  # the plain pass and the mirrored one, both on the smoothed views
    np.testing.assert_array_equal(seen[0].numpy(), shipped._passes.normalise(left).numpy())  # 192x256: no padding
    # The result's left view stays the view as given.
    np.testing.assert_array_equal(result.left, s["left"])


def test_the_network_preset_runs_one_pass_and_no_stage(shipped, monkeypatch):
    stages = [_Spy(monkeypatch, name) for name in ("fuse_planes", "refine_disparity", "row_offset",
                                                      "left_noise_gate", "auto_scale")]
    network = StereoPredictor(shipped.model, device="cpu", backend="torch", pipeline="network")
    assert network.pipeline.network_only and network.pipeline == PipelineConfig.preset("network")
    s = SyntheticStereo(num_samples=1, **HELD_OUT["clutter"])[0]
    result = network(s["left"], s["right"])
    assert not any(spy.calls for spy in stages)
    assert result.disparity_right is None and result.scale == 1.0 and set(result.timings) <= {"rows", "denoise",
                                                                                              "network"}
