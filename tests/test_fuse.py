"""lightstereo.pipeline.fuse: the features, where the shipped model takes SGBM, the planes, and the
predictor's fusion stage."""
from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
import torch

from lightstereo.pipeline import fuse as fuse_mod
from lightstereo.pipeline.fuse import (FUSE_FEATURES, FuseConfig, FusionInputs, _hybrid_maps, _refined_from_seeds,
                                       fuse_planes, fusion_features, grid_lock, plane_segments, refit_planes,
                                       segment_planes, sgbm_taken, sgbm_views)
from lightstereo.pipeline.refine import RefineConfig, lr_consistency, refine_disparity
from lightstereo.predict import StereoPredictor, to_rgb_float


def _textured_pair(shift: int = 6, shape=(96, 160), seed: int = 3):
    """A random-texture pair with a constant disparity, smoothed so that SGBM matches it cleanly."""
    import cv2

    rng = np.random.default_rng(seed)
    h, w = shape
    wide = cv2.GaussianBlur(rng.integers(0, 256, (h, w + shift, 3), dtype=np.uint8), (3, 3), 0)
    left, right = wide[:, :w], wide[:, shift:]  # left(x) = right(x - shift): the left view's disparity is shift
    return np.ascontiguousarray(left), np.ascontiguousarray(right)


def test_the_features_are_what_they_say():
    left, right = _textured_pair()
    l, r = to_rgb_float(left), to_rgb_float(right)
    sgbm = sgbm_views(l, r, 32)
    assert np.isfinite(sgbm).mean() > 0.8 and np.nanmedian(np.abs(sgbm - 6.0)) < 0.5  # SGBM matches it
    disp = np.full(sgbm.shape, 10.0, np.float32)
    network = disp + 1.5
    conf = np.full(sgbm.shape, 0.4, np.float32)
    consistent = np.zeros(sgbm.shape, bool)
    consistent[:, ::2] = True
    f, answered = fusion_features(disp, network, conf, consistent, sgbm, l, 2.0, 32)
    assert f.shape == (*sgbm.shape, len(FUSE_FEATURES)) and f.dtype == np.float32
    np.testing.assert_array_equal(answered, np.isfinite(sgbm))
    col = {name: f[..., i] for i, name in enumerate(FUSE_FEATURES)}
    np.testing.assert_array_equal(col["confidence"], np.float32(0.4))
    np.testing.assert_array_equal(col["consistent"], consistent.astype(np.float32))
    a = answered
    np.testing.assert_allclose(col["difference"][a], (sgbm[a] - 10.0) / 8.0, atol=1e-6)
    np.testing.assert_allclose(col["distance"], np.abs(col["difference"]))
    np.testing.assert_allclose(col["network"], 10.0 / 32)
    np.testing.assert_allclose(col["sgbm"][a], sgbm[a] / 32, atol=1e-6)
    np.testing.assert_allclose(col["refined_by"], 1.5)
    np.testing.assert_array_equal(col["noise"], 2.0)
    # The match of a pixel at column x < 10 leaves the right view.
    np.testing.assert_array_equal(col["leaves"][:, :10], 1.0)
    np.testing.assert_array_equal(col["leaves"][:, 10:], 0.0)
    assert col["texture"].min() > 1.0  # a textured view
    assert 0.0 <= col["answered"].min() and col["answered"].max() <= 1.0
    # SGBM's answers near 6 px, not on the 8 px grid: no lock, and no pixel on the grid.
    assert col["grid_lock"].max() == pytest.approx(grid_lock(sgbm)) and grid_lock(sgbm) < 0.5
    on = np.abs(np.where(a, sgbm, 4.0) % 8 - 4.0) > 4.0 - 0.19
    np.testing.assert_allclose(col["on_grid"], on * grid_lock(sgbm))


def test_grid_lock_counts_answers_on_multiples_of_eight_against_the_other_whole_pixels():
    rng = np.random.default_rng(0)
    spread = np.round(rng.uniform(0.0, 64.0, (60, 80)) * 16) / 16  # SGBM's 1/16 px steps, no preference
    assert grid_lock(spread) < 0.2
    locked = spread.copy()
    locked[:, :40] = 8.0 * rng.integers(1, 8, (60, 40))  # half the answers on the grid
    assert grid_lock(locked) > 2.0
    # Answers SGBM does not give do not count, and the figure is clipped to [0, 3].
    holes = locked.copy()
    holes[:, 40:] = np.nan
    assert grid_lock(holes) == 3.0
    assert grid_lock(np.full((4, 4), np.nan)) == 0.0
    assert grid_lock(spread + 3.0) < 0.2 and grid_lock(np.full((10, 10), 3.0)) == 0.0  # a whole pixel, off the grid


def test_sgbm_locks_onto_the_block_grid_of_jpeg_views_and_the_lock_is_read():
    # Plain rooms through JPEG at quality 85: both views carry 8x8 block edges in the same columns, and
    # SGBM's answers on plain surfaces pile up on multiples of 8 px. The same renders uncompressed do not.
    from lightstereo.data.synthetic import SyntheticStereo

    locks = {}
    for quality in (None, 85):
        scenes = SyntheticStereo(num_samples=3, layout="room", height=480, width=640, max_disp=128,
                                 seed=4300003, jpeg_quality=quality)
        locks[quality] = np.array([grid_lock(sgbm_views(to_rgb_float(s["left"]), to_rgb_float(s["right"]), 128))
                                   for s in (scenes[0], scenes[1], scenes[2])])
    assert locks[None].max() < 0.6 and locks[85].min() > 1.0, locks


def _wrong_in_a_block(shape, disparity: float):
    """A network's map of the textured pair: ``disparity`` everywhere, sure and consistent, except a block
    read 14 px too near, unsure and failing its left-right check. Returns (map, confidence, consistent)."""
    disp = np.full(shape, disparity, np.float32)
    conf = np.full(shape, 0.95, np.float32)
    consistent = np.ones(shape, bool)
    disp[30:60, 60:110], conf[30:60, 60:110], consistent[30:60, 60:110] = 20.0, 0.3, False
    return disp, conf, consistent


def _inputs(disp, network, conf, consistent, left, right, noise=0.0, max_disp=32) -> FusionInputs:
    return FusionInputs(disparity=disp, network=network, confidence=conf, consistent=consistent, left=left,
                        right=right, noise=noise, max_disp=max_disp)


def test_the_shipped_model_takes_sgbm_where_the_network_is_unsure_and_wrong():
    left, right = _textured_pair()
    l, r = to_rgb_float(left), to_rgb_float(right)
    h, w = left.shape[:2]
    disp, conf, consistent = _wrong_in_a_block((h, w), 6.0)
    sgbm, taken = sgbm_taken(_inputs(disp, disp, conf, consistent, l, r))
    block = (slice(30, 60), slice(60, 110))
    assert taken[block].mean() > 0.9 and np.mean(np.abs(sgbm[block] - 6.0) <= 1.0) > 0.9  # SGBM, right there
    assert not taken[~np.isfinite(sgbm)].any()  # a pixel SGBM does not answer is never taken


def test_sgbm_searches_the_network_s_answers_plus_the_margin(monkeypatch):
    left, right = _textured_pair()
    l, r = to_rgb_float(left), to_rgb_float(right)
    disp, conf, consistent = _wrong_in_a_block(left.shape[:2], 6.0)
    network = disp.copy()
    network[0, 0] = np.nan  # a hole in a map does not hide its answers
    inputs = replace(_inputs(disp, network, conf, consistent, l, r), max_disp=192)
    top = float(np.nanmax(disp))  # 20 px: the block
    assert fuse_mod.sgbm_range(inputs, None) == 192
    assert fuse_mod.sgbm_range(inputs, 16.0) == math.ceil(top + 16.0) == 36
    assert fuse_mod.sgbm_range(inputs, 500.0) == 192  # never past the network's range
    assert fuse_mod.sgbm_range(replace(inputs, disparity=disp * 0 + 1, network=disp * 0), 4.0) == 16  # SGBM's least
    searched = []
    real = fuse_mod.sgbm_views
    monkeypatch.setattr(fuse_mod, "sgbm_views", lambda a, b, m: searched.append(m) or real(a, b, m))
    fuse_planes(inputs, FuseConfig(sgbm_margin=16.0))
    fuse_planes(inputs, FuseConfig(sgbm_margin=None))
    assert searched == [36, 192]
    # Where the range holds the pair's disparities, SGBM answers as with the whole range at most pixels.
    near, whole = real(l, r, 36), real(l, r, 192)
    both = np.isfinite(near) & np.isfinite(whole)
    assert both.mean() > 0.8 and np.mean(np.abs(near[both] - whole[both]) < 0.5) > 0.98


def test_an_sgbm_map_started_early_is_used_only_when_it_searched_what_the_fusion_needs(monkeypatch):
    # The pipeline starts SGBM beside the refinement, over the network's answers; the refined map may
    # need more (over a multiple of 16): the fusion then matches again, so the answer is the same.
    left, right = _textured_pair()
    l, r = to_rgb_float(left), to_rgb_float(right)
    disp, conf, consistent = _wrong_in_a_block(left.shape[:2], 6.0)
    inputs = replace(_inputs(disp, disp, conf, consistent, l, r), max_disp=192)
    wanted = fuse_mod.sgbm_range(inputs, 16.0)  # 36: OpenCV searches 48
    plain = fuse_planes(inputs)
    taken = []
    same = fuse_planes(inputs, early=(40, lambda: taken.append(1) or sgbm_views(l, r, 40)))  # 48 too
    np.testing.assert_array_equal(same[0], plain[0])
    assert taken == [1]
    searched = []
    real = fuse_mod.sgbm_views
    monkeypatch.setattr(fuse_mod, "sgbm_views", lambda a, b, m: searched.append(m) or real(a, b, m))

    def never() -> np.ndarray:
        raise AssertionError("a map over another range was used")

    again = fuse_planes(inputs, early=(20, never))  # 32 < 48: matched again, over what it needs
    np.testing.assert_array_equal(again[0], plain[0])
    assert searched == [wanted]


def test_the_pipeline_fuses_with_sgbm_started_beside_the_refinement(monkeypatch):
    from lightstereo.pipeline import run as run_mod

    started = []
    real = run_mod.sgbm_views
    monkeypatch.setattr(run_mod, "sgbm_views", lambda a, b, m: started.append(m) or real(a, b, m))
    again = []
    monkeypatch.setattr(fuse_mod, "sgbm_views", lambda a, b, m: again.append(m) or real(a, b, m))
    left, right = _textured_pair(shape=(64, 96))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = StereoPredictor("lightstereo_s", backend="torch", device="cpu", max_disp=48, fuse="planes")
    p(left, right)
    assert len(started) == 1 and 16 <= started[0] <= 48
    assert again == []  # the fusion took the map started early


def test_hybrid_seeds_denoised_or_locked_pairs_and_elsewhere_pastes_with_the_agreeing_pixels_smoothed():
    left, right = _textured_pair()
    l, r = to_rgb_float(left), to_rgb_float(right)
    network, conf, consistent = _wrong_in_a_block(left.shape[:2], 6.5)
    disp = network - 0.25  # the refined map the model reads
    inputs, refine = _inputs(disp, network, conf, consistent, l, r), RefineConfig()
    sgbm, taken = sgbm_taken(inputs)
    assert grid_lock(sgbm) < 1.0 and taken.mean() > 0.5
    seeded = _refined_from_seeds(sgbm, taken, inputs, FuseConfig(), refine)
    # The seeds: SGBM's answers at the taken pixels, refined again from the network's map without the
    # background step (the seeds stand for the occluded pixels' answers).
    by_hand = refine_disparity(np.where(taken, sgbm, network), np.where(taken, np.float32(0.9), conf), l,
                               consistent=consistent | taken, limit=32.0, config=replace(refine, background=False))
    np.testing.assert_array_equal(seeded, by_hand)
    # A clean pair, not locked on the grid: SGBM's answers pasted where the model takes them, except where
    # the seeded refinement is within hybrid_agree px of them; pixels it does not take keep the refined map.
    # Here the seeds carry the refinement to SGBM's answers everywhere; a tighter agreement pastes some.
    for agree, pasted in ((FuseConfig().hybrid_agree, False), (0.05, True)):
        fused, _, taken_too, was_pasted = _hybrid_maps(inputs, FuseConfig(hybrid_agree=agree), refine)
        apart = taken & (np.abs(seeded - sgbm) > agree)
        np.testing.assert_array_equal(fused, np.where(apart, sgbm, np.where(taken, seeded, disp)))
        assert was_pasted and bool(apart.any()) is pasted and (taken & ~apart).mean() > 0.5
        np.testing.assert_array_equal(taken_too, taken)
        assert np.mean(np.abs(fused[30:60, 60:110] - 6.0) <= 1.0) > 0.9  # the wrong block is corrected
    # A denoised pair is fused by seeds, whatever SGBM's map looks like ...
    denoised = replace(inputs, noise=2.0)
    fused, sgbm2, taken2, was_pasted = _hybrid_maps(denoised, FuseConfig(), refine)
    assert not was_pasted
    np.testing.assert_array_equal(fused, _refined_from_seeds(sgbm2, taken2, denoised, FuseConfig(), refine))
    # ... and so is a pair whose lock reaches hybrid_lock.
    fused, _, _, was_pasted = _hybrid_maps(inputs, FuseConfig(hybrid_lock=0.0), refine)
    assert not was_pasted
    np.testing.assert_array_equal(fused, seeded)


def test_a_model_that_never_takes_sgbm_leaves_the_disparity(monkeypatch):
    left, right = _textured_pair(seed=5)
    l, r = to_rgb_float(left), to_rgb_float(right)
    disp = np.full(left.shape[:2], 3.0, np.float32)
    monkeypatch.setattr(fuse_mod, "FUSE_BIAS", -1e9)
    fused, share = fuse_planes(_inputs(disp, disp, np.zeros_like(disp), np.zeros(disp.shape, bool), l, r))
    np.testing.assert_array_equal(fused, disp)
    assert share == 0.0


def test_the_predictor_fuses_only_when_asked_and_after_the_refinement():
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = StereoPredictor("lightstereo_s", backend="torch", pipeline="network", device="cpu", max_disp=48,
                                refine="lr")
    fused = StereoPredictor(plain.model, backend="torch", pipeline="network", device="cpu", refine="lr",
                            fuse="planes")
    left, right = _textured_pair(shift=4, shape=(64, 96), seed=8)
    a, b = plain(left, right), fused(left, right)
    assert a.fused == 0.0 and "fuse" not in a.timings and "fuse" in b.timings
    l, r = to_rgb_float(left), to_rgb_float(right)
    # The same maps, built by hand: the network's pass, its refinement, then the fusion.
    raw = StereoPredictor(plain.model, backend="torch", pipeline="network", device="cpu", lr_check=True)(left, right)
    consistent = lr_consistency(raw.disparity, raw.disparity_right, RefineConfig().lr_threshold)
    refined = refine_disparity(raw.disparity, raw.confidence, l, consistent=consistent, limit=48.0)
    np.testing.assert_allclose(a.disparity, refined, rtol=0, atol=1e-4)
    expected, share = fuse_planes(_inputs(refined, raw.disparity, raw.confidence, consistent, l, r, max_disp=48))
    np.testing.assert_allclose(b.disparity, expected, rtol=0, atol=1e-3)
    assert b.fused == pytest.approx(share, abs=1e-3)
    assert b.fused > 0.0  # an untrained network: SGBM is the better matcher almost everywhere here
    np.testing.assert_array_equal(b.confidence, a.confidence)
    for removed in ("sgbm", "seed", "hybrid", "median"):
        with pytest.raises(ValueError, match="unknown fuse mode"):
            StereoPredictor(plain.model, backend="torch", pipeline="network", device="cpu", fuse=removed)


def test_fusion_lowers_the_shipped_weights_error_on_clutter_and_noisy_rooms():
    # Renders of no validation set (seeds of neither exploration draw the model was fitted on or checked
    # on), small so that the suite stays fast.
    from lightstereo.data.synthetic import SyntheticStereo

    sets = [SyntheticStereo(num_samples=2, height=160, width=288, max_disp=96, num_objects=[30, 60], seed=4300001),
            SyntheticStereo(num_samples=2, layout="room", height=192, width=256, max_disp=64, seed=4300002,
                            sensor_noise=2.0)]
    refined = StereoPredictor("lightstereo_s", backend="torch", weights="synthetic", device="cpu", scale=1.0,
                              rows="off", fuse="off")
    fused = StereoPredictor(refined.model, backend="torch", device="cpu", scale=1.0, rows="off", fuse="planes")
    for scenes in sets:
        bad = {"off": [], "planes": []}
        for i in range(len(scenes)):
            s = scenes[i]
            for mode, predictor in (("off", refined), ("planes", fused)):
                err = np.abs(predictor(s["left"], s["right"]).disparity - s["disp"])[s["valid"]]
                bad[mode].append(100.0 * float(np.mean(err > 2.0)))
        assert np.mean(bad["planes"]) < np.mean(bad["off"]) - 1.0, bad


def test_auto_fuses_only_the_weights_the_model_was_fitted_to():
    from lightstereo.models.registry import PACKAGE_WEIGHTS, weights_entry

    shipped = StereoPredictor("lightstereo_s", backend="torch", weights="synthetic", device="cpu", fuse="auto")
    assert shipped.pipeline.fuse == "planes"  # the fourth fusion rule's choice
    by_file = PACKAGE_WEIGHTS / weights_entry("synthetic").filename
    assert StereoPredictor("lightstereo_s", backend="torch", weights=str(by_file), device="cpu").pipeline.fuse == "planes"
    # A model instance (whatever it holds) and any other network are left as they answer.
    assert StereoPredictor(shipped.model, backend="torch", device="cpu", fuse="auto").pipeline.fuse == "off"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert StereoPredictor("lightstereo_m", backend="torch", device="cpu").pipeline.fuse == "off"
    # The network alone fuses nothing, whatever the weights.
    assert StereoPredictor("lightstereo_s", backend="torch", pipeline="network", device="cpu").pipeline.fuse == "off"


def _roughness(disparity: np.ndarray, scene: dict) -> float:
    """Mean |e - its 15x15 local mean| of the error e over the non-occluded pixels
    (research/scripts/error_breakdown.py's measure, without its texture and edge masks)."""
    import cv2

    region = (scene["valid"] & ~scene["occluded"]).astype(np.float64)
    error = (disparity - scene["disp"]) * region
    local = cv2.boxFilter(error, -1, (15, 15), normalize=False) / np.maximum(
        cv2.boxFilter(region, -1, (15, 15), normalize=False), 1.0)
    return float(np.abs(error - local)[region > 0].mean())


def _pasted(predictor: StereoPredictor, scene: dict) -> tuple[np.ndarray, np.ndarray]:
    """What pasting SGBM's taken answers into the refined map gives (the superseded ``sgbm`` mode), and the
    fusion's own answer, on one scene through ``predictor`` (with ``fuse="planes"``)."""
    seen = {}
    real = fuse_mod.fuse_planes

    def spy(inputs, config, refine, early=None):
        seen["inputs"] = inputs
        return real(inputs, config, refine, early)

    from lightstereo.pipeline import run as run_mod

    run_mod.fuse_planes, fused = spy, None
    try:
        fused = predictor(scene["left"], scene["right"]).disparity
    finally:
        run_mod.fuse_planes = real
    sgbm, taken = sgbm_taken(seen["inputs"])
    return np.where(taken, sgbm, seen["inputs"].disparity), fused


def test_the_fusion_keeps_noisy_walls_smooth_where_pasting_does_not():
    # Renders of no validation set: denoised pairs, fused by seeds and planes. Roughness (px) measured
    # with stage 48's weights, off / pasted / planes: 0.183 / 0.724 / 0.229 and 0.126 / 0.683 / 0.272
    # (stage 41's: 0.178 / 0.734 / 0.261 and 0.171 / 0.816 / 0.188): the planes stay far smoother than
    # pasting, but with stage 48's smoother network they roughen the second room to 2.2x the unfused map.
    from lightstereo.data.synthetic import SyntheticStereo

    scenes = SyntheticStereo(num_samples=2, layout="room", height=192, width=256, max_disp=64, seed=4300002,
                             sensor_noise=2.0)
    off = StereoPredictor("lightstereo_s", backend="torch", weights="synthetic", device="cpu", scale=1.0,
                          rows="off", fuse="off")
    planes = StereoPredictor(off.model, backend="torch", device="cpu", scale=1.0, rows="off", fuse="planes")
    for i in range(len(scenes)):
        s = scenes[i]
        pasted, fused = _pasted(planes, s)
        rough = {"off": _roughness(off(s["left"], s["right"]).disparity, s), "pasted": _roughness(pasted, s),
                 "planes": _roughness(fused, s)}
        assert rough["planes"] < 0.5 * rough["pasted"] and rough["planes"] < 2.5 * rough["off"], rough


def test_the_fusion_keeps_clean_walls_smoother_than_pasting_at_the_same_error():
    # A clean room of no validation set (neither denoised nor locked on JPEG's grid: the pasting branch).
    from lightstereo.data.synthetic import SyntheticStereo

    s = SyntheticStereo(num_samples=1, layout="room", height=192, width=256, max_disp=64, seed=4300003)[0]
    planes = StereoPredictor("lightstereo_s", backend="torch", weights="synthetic", device="cpu", scale=1.0,
                             rows="off", fuse="planes")
    pasted, fused = _pasted(planes, s)
    assert _roughness(fused, s) < 0.85 * _roughness(pasted, s)
    bad = [100.0 * float(np.mean(np.abs(d - s["disp"])[s["valid"]] > 2.0)) for d in (pasted, fused)]
    assert bad[1] < bad[0] + 0.5, bad


def _plane(coef, shape):
    h, w = shape
    x = np.arange(w, dtype=np.float64)[None, :] / w
    y = np.arange(h, dtype=np.float64)[:, None] / h
    return (coef[0] * x + coef[1] * y + coef[2]) * np.ones(shape)


def test_segment_planes_fit_each_regions_answers_through_outliers_and_skip_thin_support():
    config = FuseConfig()
    rng = np.random.default_rng(0)
    shape = (120, 160)
    labels = np.full(shape, -1, np.int32)
    labels[:, :70] = 0
    labels[:, 74:] = 1
    labels[:5, 150:] = 2  # 50 pixels: under plane_min_taken answers even if all are taken
    true = _plane((3.0, 2.0, 5.0), shape)
    sgbm = true + np.where(rng.random(shape) < 0.15, 10.0, 0.0)  # 15 % of the answers far off
    taken = rng.random(shape) < 0.5
    taken[labels == 1] &= rng.random(int((labels == 1).sum())) < 0.5 * config.plane_min_share  # too few answers
    taken[labels == 2] = True
    coef, ok = segment_planes(sgbm.astype(np.float32), taken, labels, 3, config.plane_inlier)
    assert ok.tolist() == [True, False, False]
    # Far answers weigh (1 px / residual) ** 2: they pull the plane by hundredths of a pixel, where
    # they would pull an ordinary least-squares fit by 1.5 px.
    np.testing.assert_allclose(coef[0], (3.0, 2.0, 5.0), atol=0.05)
    # The same answers, most of them off any one plane: no plane.
    scattered = sgbm + rng.uniform(-20, 20, shape) * (rng.random(shape) < 0.6)
    assert not segment_planes(scattered.astype(np.float32), taken, labels, 3, config.plane_inlier)[1][0]


def test_plane_segments_cut_surfaces_of_one_brightness_apart_only_by_each_channel_s_edges():
    h, w = 60, 80
    left = np.empty((h, w, 3), np.float32)
    left[:, :40] = (0.8, 0.8, 0.8)  # a white face ...
    left[:, 40:] = (0.35, 0.99, 0.99)  # ... beside a cyan strip of its grey level (0.799 against 0.8)
    count, labels = plane_segments(left)
    assert labels[30, 10] == labels[30, 70] >= 0  # the grey view has no edge between them
    count, labels = plane_segments(left, each_channel=True)
    assert labels[30, 10] >= 0 and labels[30, 70] >= 0 and labels[30, 10] != labels[30, 70]
    assert (labels[:, 38:41] == -1).all()  # the red channel's edge, widened to 3 px
    # A grey view's channels are equal: the same segments either way.
    grey = np.repeat(np.where(np.arange(w) < 40, 0.2, 0.7).astype(np.float32)[None, :, None], h, 0).repeat(3, 2)
    np.testing.assert_array_equal(plane_segments(grey)[1], plane_segments(grey, each_channel=True)[1])


def test_refit_planes_flattens_a_region_onto_sgbms_plane_but_not_a_second_surface_inside_it():
    rng = np.random.default_rng(1)
    h, w, split = 320, 200, 256
    left = np.full((h, w, 3), 0.3, np.float32)
    left[:, 120:124] = 0.9  # the one edge: region A left of it, region B right of it
    p1, p2 = _plane((4.0, 1.0, 20.0), (h, w)), _plane((0.0, 0.0, 12.0), (h, w))
    top = np.arange(h)[:, None] < split  # region A holds two surfaces with no edge between them
    truth = np.where(top, p1, p2).astype(np.float32)
    fused = np.where(top, p1 + 3.0, p2).astype(np.float32)  # the top surface read on a wrong plane
    taken = rng.random((h, w)) < 0.5
    taken[:, 124:] &= rng.random((h, w - 124)) < 0.1  # region B: SGBM answers at a tenth of it only
    inlier = FuseConfig().plane_inlier
    out = refit_planes(fused, truth, taken, left, inlier)
    reach = int(FuseConfig().plane_window) // 2 + 1
    # The top surface takes the plane of its answers (the bottom one's, a fifth of the region's, pull it by
    # a few tenths of a pixel at most) ...
    np.testing.assert_allclose(out[:split - reach, :115], truth[:split - reach, :115], atol=0.3)
    # ... and the bottom one, whose answers are off that plane, keeps the fused map.
    np.testing.assert_array_equal(out[split + reach:, :115], fused[split + reach:, :115])
    # Near the fold, where the window holds answers of both but under plane_local of them on the plane, too.
    np.testing.assert_array_equal(out[split + 10:split + 20, :115], fused[split + 10:split + 20, :115])
    np.testing.assert_array_equal(out[:, 128:], fused[:, 128:])  # too few answers: left alone
    # Without SGBM's answers nothing moves.
    np.testing.assert_array_equal(refit_planes(fused, truth, np.zeros((h, w), bool), left, inlier), fused)


def test_planes_refits_the_pasted_pairs_and_the_denoised_ones_when_asked(monkeypatch):
    left, right = _textured_pair()
    l, r = to_rgb_float(left), to_rgb_float(right)
    network, conf, consistent = _wrong_in_a_block(left.shape[:2], 6.5)
    disp = network - 0.25
    calls = []

    def spy(fused, sgbm, taken, view, inlier, each_channel=False, config=None):  # refit_planes, tested above
        calls.append((sgbm, taken, inlier, each_channel))
        return fused + 100.0

    monkeypatch.setattr(fuse_mod, "refit_planes", spy)
    refine = RefineConfig()
    for noise in (0.0, 2.0):
        inputs = _inputs(disp, network, conf, consistent, l, r, noise)
        hybrid, sgbm, taken, _ = _hybrid_maps(inputs, FuseConfig(), refine)
        for on_denoised, channel_edges in ((False, False), (True, False), (True, True)):
            config = FuseConfig(planes_on_denoised=on_denoised, denoised_channel_edges=channel_edges)
            calls.clear()
            planes, share = fuse_planes(inputs, config, refine)
            assert share == float(taken.mean())
            refitted = noise == 0.0 or on_denoised  # a pasted pair, or a denoised one when asked
            np.testing.assert_array_equal(planes, hybrid + 100.0 if refitted else hybrid)
            assert len(calls) == int(refitted)
            if refitted:
                np.testing.assert_array_equal(calls[0][0], sgbm)
                np.testing.assert_array_equal(calls[0][1], taken)
                assert calls[0][2] == (config.plane_inlier if noise == 0.0 else config.plane_inlier_denoised)
                # Each channel's edges cut only the denoised pairs' segments, and only when asked.
                assert calls[0][3] == (noise > 0.0 and channel_edges)
