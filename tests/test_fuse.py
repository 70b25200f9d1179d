"""lightstereo.fuse: the features, where the shipped model takes SGBM, and the predictor's fuse mode."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from lightstereo import fuse as fuse_mod
from lightstereo import refine as refine_mod
from lightstereo.fuse import (FUSE_FEATURES, HYBRID_AGREE, SEED_CONFIDENCE, fuse_hybrid, fuse_seeded, fuse_sgbm,
                              fusion_features, grid_lock, sgbm_taken, sgbm_views)
from lightstereo.predict import AUTO_FUSE, StereoPredictor, lr_consistency, to_rgb_float
from lightstereo.refine import refine_disparity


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


def test_the_shipped_model_takes_sgbm_where_the_network_is_unsure_and_wrong():
    left, right = _textured_pair()
    l, r = to_rgb_float(left), to_rgb_float(right)
    h, w = left.shape[:2]
    disp, conf, consistent = _wrong_in_a_block((h, w), 6.0)
    fused, share = fuse_sgbm(disp, disp, conf, consistent, l, r, 0.0, 32)
    block, rest = (slice(30, 60), slice(60, 110)), np.ones((h, w), bool)
    rest[block] = False
    assert np.mean(np.abs(fused[block] - 6.0) <= 1.0) > 0.9  # SGBM's answer where the network was wrong
    assert np.mean(np.abs(disp[block] - 6.0) <= 1.0) == 0.0
    # Elsewhere both agree, so the answer stays within a pixel whichever is taken.
    assert np.mean(np.abs(fused[rest] - 6.0) <= 1.0) > 0.98
    assert np.mean(fused != disp) <= share <= 1.0  # the share counts pixels taken, also where both agree
    # A pixel SGBM does not answer keeps the network's value.
    sgbm = sgbm_views(l, r, 32)
    holes = ~np.isfinite(sgbm)
    np.testing.assert_array_equal(fused[holes], disp[holes])


def test_hybrid_seeds_denoised_or_locked_pairs_and_elsewhere_pastes_with_the_agreeing_pixels_smoothed(monkeypatch):
    left, right = _textured_pair()
    l, r = to_rgb_float(left), to_rgb_float(right)
    network, conf, consistent = _wrong_in_a_block(left.shape[:2], 6.5)
    disp = network - 0.25  # the refined map the model reads
    sgbm, taken = sgbm_taken(disp, network, conf, consistent, l, r, 0.0, 32)
    assert grid_lock(sgbm) < 1.0 and taken.mean() > 0.5
    seeded, share = fuse_seeded(disp, network, conf, consistent, l, r, 0.0, 32)
    # A clean pair, not locked on the grid: SGBM's answers pasted where the model takes them, except where
    # the seeded refinement is within HYBRID_AGREE px of them; pixels it does not take keep the refined map.
    # Here the seeds carry the refinement to SGBM's answers everywhere; a tighter agreement pastes some.
    for agree, pasted in ((HYBRID_AGREE, False), (0.05, True)):
        monkeypatch.setattr(fuse_mod, "HYBRID_AGREE", agree)
        fused, hybrid_share = fuse_hybrid(disp, network, conf, consistent, l, r, 0.0, 32)
        apart = taken & (np.abs(seeded - sgbm) > agree)
        np.testing.assert_array_equal(fused, np.where(apart, sgbm, np.where(taken, seeded, disp)))
        assert hybrid_share == share and bool(apart.any()) is pasted and (taken & ~apart).mean() > 0.5
        np.testing.assert_array_equal(fused[~taken], disp[~taken])
        assert np.mean(np.abs(fused[30:60, 60:110] - 6.0) <= 1.0) > 0.9  # the wrong block is corrected
    # A denoised pair is fused by seeds, whatever SGBM's map looks like ...
    np.testing.assert_array_equal(fuse_hybrid(disp, network, conf, consistent, l, r, 2.0, 32)[0],
                                  fuse_seeded(disp, network, conf, consistent, l, r, 2.0, 32)[0])
    # ... and so is a pair whose lock reaches HYBRID_LOCK.
    monkeypatch.setattr(fuse_mod, "HYBRID_LOCK", 0.0)
    np.testing.assert_array_equal(fuse_hybrid(disp, network, conf, consistent, l, r, 0.0, 32)[0], seeded)


def test_a_model_that_never_takes_sgbm_leaves_the_disparity(monkeypatch):
    left, right = _textured_pair(seed=5)
    l, r = to_rgb_float(left), to_rgb_float(right)
    disp = np.full(left.shape[:2], 3.0, np.float32)
    monkeypatch.setattr(fuse_mod, "FUSE_BIAS", -1e9)
    fused, share = fuse_sgbm(disp, disp, np.zeros_like(disp), np.zeros(disp.shape, bool), l, r, 0.0, 32)
    np.testing.assert_array_equal(fused, disp)
    assert share == 0.0


def test_the_predictor_fuses_only_when_asked_and_after_the_refinement():
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = StereoPredictor("lightstereo_s", device="cpu", max_disp=48, scale=1.0, refine="lr")
    fused = StereoPredictor(plain.model, device="cpu", scale=1.0, refine="lr", fuse="sgbm")
    left, right = _textured_pair(shift=4, shape=(64, 96), seed=8)
    a, b = plain(left, right), fused(left, right)
    assert a.fused == 0.0
    l, r = to_rgb_float(left), to_rgb_float(right)
    # The same maps, built by hand: the network's pass, its refinement, then the fusion.
    raw = StereoPredictor(plain.model, device="cpu", scale=1.0, lr_check=True)(left, right)
    consistent = lr_consistency(raw.disparity, raw.disparity_right, refine_mod.REFINE_LR_THRESHOLD)
    refined = refine_disparity(raw.disparity, raw.confidence, l, consistent=consistent,
                               strip_above=refine_mod.REFINE_STRIP_ABOVE, limit=48.0,
                               background_margin=refine_mod.REFINE_BACKGROUND_MARGIN)
    np.testing.assert_allclose(a.disparity, refined, rtol=0, atol=1e-4)
    expected, share = fuse_sgbm(refined, raw.disparity, raw.confidence, consistent, l, r, 0.0, 48)
    np.testing.assert_allclose(b.disparity, expected, rtol=0, atol=1e-3)
    assert b.fused == pytest.approx(share, abs=1e-3)
    assert b.fused > 0.0  # an untrained network: SGBM is the better matcher almost everywhere here
    np.testing.assert_array_equal(b.confidence, a.confidence)
    # seed: the same pixels' SGBM answers, refined again from the network's map with them as seeds.
    seeded = StereoPredictor(plain.model, device="cpu", scale=1.0, refine="lr", fuse="seed")(left, right)
    expected, share = fuse_seeded(refined, raw.disparity, raw.confidence, consistent, l, r, 0.0, 48)
    np.testing.assert_allclose(seeded.disparity, expected, rtol=0, atol=1e-3)
    assert seeded.fused == pytest.approx(b.fused, abs=1e-3)
    sgbm, taken = sgbm_taken(refined, raw.disparity, raw.confidence, consistent, l, r, 0.0, 48)
    by_hand = refine_disparity(np.where(taken, sgbm, raw.disparity), np.where(taken, SEED_CONFIDENCE, raw.confidence),
                               l, consistent=consistent | taken, strip_above=refine_mod.REFINE_STRIP_ABOVE, limit=48.0)
    np.testing.assert_allclose(expected, by_hand, rtol=0, atol=1e-5)
    hybrid = StereoPredictor(plain.model, device="cpu", scale=1.0, refine="lr", fuse="hybrid")(left, right)
    expected, share = fuse_hybrid(refined, raw.disparity, raw.confidence, consistent, l, r, 0.0, 48)
    np.testing.assert_allclose(hybrid.disparity, expected, rtol=0, atol=1e-3)
    with pytest.raises(ValueError, match="unknown fuse mode"):
        StereoPredictor(plain.model, device="cpu", fuse="median")


def test_fusion_lowers_the_shipped_weights_error_on_clutter_and_noisy_rooms():
    # Renders of no validation set (seeds of neither exploration draw the model was fitted on or checked
    # on), small so that the suite stays fast. Measured at this size, bad-2 refined -> fused: clutter
    # 52.4 -> 38.3 % (56.9 -> 48.8, 47.9 -> 27.8), noisy rooms 49.8 -> 45.3 % (43.4 -> 40.9, 56.3 -> 49.7).
    from lightstereo.data.synthetic import SyntheticStereo

    sets = [SyntheticStereo(num_samples=2, height=160, width=288, max_disp=96, num_objects=[30, 60], seed=4300001),
            SyntheticStereo(num_samples=2, layout="room", height=192, width=256, max_disp=64, seed=4300002,
                            sensor_noise=2.0)]
    refined = StereoPredictor("lightstereo_s", weights="synthetic", device="cpu", scale=1.0, refine="lr",
                              denoise="auto")
    fused = StereoPredictor(refined.model, device="cpu", scale=1.0, refine="lr", denoise="auto", fuse="sgbm")
    for scenes in sets:
        bad = {"lr": [], "sgbm": []}
        for i in range(len(scenes)):
            s = scenes[i]
            for mode, predictor in (("lr", refined), ("sgbm", fused)):
                err = np.abs(predictor(s["left"], s["right"]).disparity - s["disp"])[s["valid"]]
                bad[mode].append(100.0 * float(np.mean(err > 2.0)))
        assert np.mean(bad["sgbm"]) < np.mean(bad["lr"]) - 1.0, bad


def test_auto_fuses_only_the_weights_the_model_was_fitted_to():
    from lightstereo.models.registry import PACKAGE_WEIGHTS, weights_entry

    shipped = StereoPredictor("lightstereo_s", weights="synthetic", device="cpu", fuse="auto")
    assert shipped.fuse == AUTO_FUSE == "planes"  # the fourth fusion rule's choice
    by_file = PACKAGE_WEIGHTS / weights_entry("synthetic").filename
    assert StereoPredictor("lightstereo_s", weights=str(by_file), device="cpu", fuse="auto").fuse == AUTO_FUSE
    # A model instance (whatever it holds) and any other network are left as they answer.
    assert StereoPredictor(shipped.model, device="cpu", fuse="auto").fuse == "off"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert StereoPredictor("lightstereo_m", device="cpu", fuse="auto").fuse == "off"
    assert StereoPredictor("lightstereo_s", weights="synthetic", device="cpu").fuse == "off"  # the class's default


def _roughness(disparity: np.ndarray, scene: dict) -> float:
    """Mean |e - its 15x15 local mean| of the error e over the non-occluded pixels (scripts/error_breakdown.py's
    measure, without its texture and edge masks)."""
    import cv2

    region = (scene["valid"] & ~scene["occluded"]).astype(np.float64)
    error = (disparity - scene["disp"]) * region
    local = cv2.boxFilter(error, -1, (15, 15), normalize=False) / np.maximum(
        cv2.boxFilter(region, -1, (15, 15), normalize=False), 1.0)
    return float(np.abs(error - local)[region > 0].mean())


def test_seeded_fusion_keeps_noisy_walls_as_smooth_as_the_refinement_and_pasting_does_not():
    # Renders of no validation set. Measured at this size, roughness off / sgbm / seed: 0.178 / 0.732 /
    # 0.224 px and 0.171 / 0.818 / 0.162 px.
    from lightstereo.data.synthetic import SyntheticStereo

    scenes = SyntheticStereo(num_samples=2, layout="room", height=192, width=256, max_disp=64, seed=4300002,
                             sensor_noise=2.0)
    off = StereoPredictor("lightstereo_s", weights="synthetic", device="cpu", scale=1.0, refine="lr",
                          denoise="auto")
    modes = {m: StereoPredictor(off.model, device="cpu", scale=1.0, refine="lr", denoise="auto", fuse=m)
             for m in ("sgbm", "seed")}
    for i in range(len(scenes)):
        s = scenes[i]
        rough = {"off": _roughness(off(s["left"], s["right"]).disparity, s)}
        rough.update({m: _roughness(p(s["left"], s["right"]).disparity, s) for m, p in modes.items()})
        assert rough["seed"] < 0.5 * rough["sgbm"] and rough["seed"] < 1.5 * rough["off"], rough


def test_hybrid_keeps_clean_walls_smoother_than_pasting_at_the_same_error():
    # Clean rooms of no validation set (neither denoised nor locked on JPEG's grid: the pasting branch).
    # Measured at this size, roughness off / sgbm / hybrid: 0.202 / 0.257 / 0.199 px, bad-2 21.3 / 8.1 /
    # 8.0 % (the next pair: 0.146 / 0.243 / 0.173 px, 10.1 / 4.0 / 4.1 %; one pair keeps the suite fast).
    from lightstereo.data.synthetic import SyntheticStereo

    scenes = SyntheticStereo(num_samples=1, layout="room", height=192, width=256, max_disp=64, seed=4300003)
    pasted = StereoPredictor("lightstereo_s", weights="synthetic", device="cpu", scale=1.0, refine="lr",
                             denoise="auto", fuse="sgbm")
    hybrid = StereoPredictor(pasted.model, device="cpu", scale=1.0, refine="lr", denoise="auto", fuse="hybrid")
    for i in range(len(scenes)):
        s = scenes[i]
        a, b = pasted(s["left"], s["right"]), hybrid(s["left"], s["right"])
        assert a.denoised == b.denoised == 0.0
        assert _roughness(b.disparity, s) < 0.85 * _roughness(a.disparity, s)
        bad = [100.0 * float(np.mean(np.abs(r.disparity - s["disp"])[s["valid"]] > 2.0)) for r in (a, b)]
        assert bad[1] < bad[0] + 0.5, bad


def _plane(coef, shape):
    h, w = shape
    x = np.arange(w, dtype=np.float64)[None, :] / w
    y = np.arange(h, dtype=np.float64)[:, None] / h
    return (coef[0] * x + coef[1] * y + coef[2]) * np.ones(shape)


def test_segment_planes_fit_each_regions_answers_through_outliers_and_skip_thin_support():
    from lightstereo.fuse import PLANE_MIN_SHARE, segment_planes

    rng = np.random.default_rng(0)
    shape = (120, 160)
    labels = np.full(shape, -1, np.int32)
    labels[:, :70] = 0
    labels[:, 74:] = 1
    labels[:5, 150:] = 2  # 50 pixels: under PLANE_MIN_TAKEN answers even if all are taken
    true = _plane((3.0, 2.0, 5.0), shape)
    sgbm = true + np.where(rng.random(shape) < 0.15, 10.0, 0.0)  # 15 % of the answers far off
    taken = rng.random(shape) < 0.5
    taken[labels == 1] &= rng.random(int((labels == 1).sum())) < 0.5 * PLANE_MIN_SHARE  # too few answers
    taken[labels == 2] = True
    coef, ok = segment_planes(sgbm.astype(np.float32), taken, labels, 3)
    assert ok.tolist() == [True, False, False]
    # Far answers weigh (1 px / residual) ** 2: they pull the plane by hundredths of a pixel, where
    # they would pull an ordinary least-squares fit by 1.5 px.
    np.testing.assert_allclose(coef[0], (3.0, 2.0, 5.0), atol=0.05)
    # The same answers, most of them off any one plane: no plane.
    scattered = sgbm + rng.uniform(-20, 20, shape) * (rng.random(shape) < 0.6)
    assert not segment_planes(scattered.astype(np.float32), taken, labels, 3)[1][0]


def test_plane_segments_cut_surfaces_of_one_brightness_apart_only_by_each_channel_s_edges():
    from lightstereo.fuse import plane_segments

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
    from lightstereo.fuse import PLANE_WINDOW, refit_planes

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
    out = refit_planes(fused, truth, taken, left)
    reach = int(PLANE_WINDOW) // 2 + 1
    # The top surface takes the plane of its answers (the bottom one's, a fifth of the region's, pull it by
    # a few tenths of a pixel at most) ...
    np.testing.assert_allclose(out[:split - reach, :115], truth[:split - reach, :115], atol=0.3)
    # ... and the bottom one, whose answers are off that plane, keeps the fused map.
    np.testing.assert_array_equal(out[split + reach:, :115], fused[split + reach:, :115])
    # Near the fold, where the window holds answers of both but under PLANE_LOCAL of them on the plane, too.
    np.testing.assert_array_equal(out[split + 10:split + 20, :115], fused[split + 10:split + 20, :115])
    np.testing.assert_array_equal(out[:, 128:], fused[:, 128:])  # too few answers: left alone
    # Without SGBM's answers nothing moves.
    np.testing.assert_array_equal(refit_planes(fused, truth, np.zeros((h, w), bool), left), fused)


def test_planes_fuses_as_hybrid_then_refits_the_pasted_pairs_and_denoised_ones_when_asked(monkeypatch):
    from lightstereo.fuse import fuse_planes

    left, right = _textured_pair()
    l, r = to_rgb_float(left), to_rgb_float(right)
    network, conf, consistent = _wrong_in_a_block(left.shape[:2], 6.5)
    disp = network - 0.25
    calls = []

    def spy(fused, sgbm, taken, view, inlier=None, each_channel=False):  # stands in for refit_planes, tested above
        calls.append((sgbm, taken, inlier, each_channel))
        return fused + 100.0

    monkeypatch.setattr(fuse_mod, "refit_planes", spy)
    for noise in (0.0, 2.0):
        hybrid, share = fuse_hybrid(disp, network, conf, consistent, l, r, noise, 32)
        sgbm, taken = sgbm_taken(disp, network, conf, consistent, l, r, noise, 32)
        for denoised_inlier, channel_edges in ((0.0, 0.0), (2.0, 0.0), (2.0, 1.0)):
            monkeypatch.setattr(fuse_mod, "PLANE_INLIER_DENOISED", denoised_inlier)
            monkeypatch.setattr(fuse_mod, "PLANE_DENOISED_CHANNEL_EDGES", channel_edges)
            calls.clear()
            planes, planes_share = fuse_planes(disp, network, conf, consistent, l, r, noise, 32)
            assert planes_share == share
            refitted = noise == 0.0 or denoised_inlier > 0.0  # a pasted pair, or a denoised one when asked
            np.testing.assert_array_equal(planes, hybrid + 100.0 if refitted else hybrid)
            assert len(calls) == int(refitted)
            if refitted:
                np.testing.assert_array_equal(calls[0][0], sgbm)
                np.testing.assert_array_equal(calls[0][1], taken)
                assert calls[0][2] == (None if noise == 0.0 else denoised_inlier)
                # Each channel's edges cut only the denoised pairs' segments, and only when asked.
                assert calls[0][3] == (noise > 0.0 and channel_edges > 0.0)
