"""lightstereo.pipeline.refine: the domain transform against a plain loop, edge stopping, what stays
untouched, and the predictor's refine stage."""
from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
import torch

from lightstereo.pipeline import run as run_mod
from lightstereo.pipeline.refine import (RefineConfig, domain_transform, edge_strip_fill, lr_consistency,
                                         occluded_background, refine_disparity)
from lightstereo.predict import StereoPredictor

PLAIN = RefineConfig(strip=False, background=False)  # the fill alone


def _loop_pass(v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The recursion one pixel at a time: left to right with w[:, x] linking x-1 and x, then back."""
    y = v.astype(np.float64).copy()
    for x in range(1, y.shape[-1]):
        y[..., x] += w[:, x] * (y[..., x - 1] - y[..., x])
    for x in range(y.shape[-1] - 2, -1, -1):
        y[..., x] += w[:, x + 1] * (y[..., x + 1] - y[..., x])
    return y


def _loop_domain_transform(values, guide, sigma_s, sigma_r, iterations=3):
    """Gastal & Oliveira's RF filter as the docstring writes it, in float64."""
    g = guide[..., None] if guide.ndim == 2 else guide
    h, w = g.shape[:2]
    dx = np.concatenate([np.zeros((h, 1)), 1 + sigma_s / sigma_r * np.abs(np.diff(g, axis=1)).sum(-1)], 1)
    dy = np.concatenate([np.zeros((1, w)), 1 + sigma_s / sigma_r * np.abs(np.diff(g, axis=0)).sum(-1)], 0)
    out = values.astype(np.float64)
    for i in range(iterations):
        sigma = sigma_s * math.sqrt(3) * 2 ** (iterations - i - 1) / math.sqrt(4 ** iterations - 1)
        a = math.exp(-math.sqrt(2) / sigma)
        out = _loop_pass(out, a ** dx)
        out = _loop_pass(out.transpose(0, 2, 1), (a ** dy).T).transpose(0, 2, 1)
    return out


@pytest.mark.parametrize("shape, channels, guide_channels, sigma_r", [
    ((7, 5), 2, 3, 0.5), ((20, 33), 5, 3, 0.5), ((16, 48), 1, 1, 0.5),
    ((24, 40), 4, 1, 0.002),  # below OpenCV's sigmaColor floor (0.01) in the guide's units
])
def test_the_filter_matches_the_pixel_loop(shape, channels, guide_channels, sigma_r):
    rng = np.random.default_rng(1)
    values = rng.random((channels, *shape)) * 50
    guide = rng.random((*shape, guide_channels)) * (0.05 if sigma_r < 0.01 else 1.0)
    guide = guide[..., 0] if guide_channels == 1 else guide
    fast = domain_transform(values, guide, sigma_s=8.0, sigma_r=sigma_r)
    slow = _loop_domain_transform(values, guide, sigma_s=8.0, sigma_r=sigma_r)
    assert fast.dtype == np.float32 and fast.shape == values.shape
    np.testing.assert_allclose(fast, slow, rtol=1e-5, atol=1e-4)  # float32 against float64
    assert np.abs(fast - values).mean() > 1.0  # it did filter
    np.testing.assert_allclose(domain_transform(values, guide, 8.0, sigma_r, iterations=1),
                               _loop_domain_transform(values, guide, 8.0, sigma_r, iterations=1), rtol=1e-5, atol=1e-4)


def test_the_filter_refuses_what_opencv_would_floor_or_reject():
    values, guide = np.zeros((2, 8, 9)), np.zeros((8, 9, 3))
    with pytest.raises(ValueError, match="of one size"):
        domain_transform(values, guide[:7], 8.0, 0.1)
    with pytest.raises(ValueError, match="of one size"):
        domain_transform(values, np.zeros((8, 9, 5)), 8.0, 0.1)
    with pytest.raises(ValueError, match="sigma_s >= 1 px"):
        domain_transform(values, guide, 0.5, 0.1)
    with pytest.raises(ValueError, match="iterations >= 1"):
        domain_transform(values, guide, 8.0, 0.1, iterations=0)


def test_a_constant_map_stays_constant_and_confident_pixels_are_kept():
    rng = np.random.default_rng(2)
    image = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    conf = rng.random((40, 60)).astype(np.float32)
    flat = np.full((40, 60), 12.5, np.float32)
    np.testing.assert_allclose(refine_disparity(flat, conf, image, config=PLAIN), 12.5, rtol=0, atol=1e-4)
    disp = rng.random((40, 60)).astype(np.float32) * 30
    conf[::3, ::3] = 1.0
    out = refine_disparity(disp, conf, image, config=PLAIN)
    np.testing.assert_array_equal(out[::3, ::3], disp[::3, ::3])
    assert out.dtype == np.float32 and out.shape == disp.shape


def test_unsure_pixels_take_their_surface_and_not_the_one_across_an_edge():
    # Two plain surfaces split by an image edge at column 40: near (30 px) on the left, far (5 px) on
    # the right. The network is sure along each surface's rim and unsure, and wrong, inside it.
    h, w = 48, 80
    image = np.zeros((h, w), np.uint8)
    image[:, 40:] = 200
    truth = np.where(np.arange(w) < 40, 30.0, 5.0)[None].repeat(h, 0).astype(np.float32)
    rng = np.random.default_rng(3)
    disp = truth + rng.uniform(-12, 12, (h, w)).astype(np.float32)
    conf = np.full((h, w), 0.2, np.float32)
    sure = np.zeros((h, w), bool)
    sure[:4], sure[-4:], sure[:, :3], sure[:, -3:], sure[:, 37:43] = True, True, True, True, True
    disp[sure], conf[sure] = truth[sure], 0.95
    out = refine_disparity(disp, conf, image, config=PLAIN)
    inside = ~sure
    assert np.abs(out - truth)[inside].max() < 1.0
    assert np.abs(disp - truth)[inside].mean() > 5.0
    # Without the edge in the guide the surfaces bleed into each other near it.
    blind = refine_disparity(disp, conf, np.zeros_like(image), config=PLAIN)
    assert np.abs(blind - truth)[inside].max() > 3.0


def test_a_slanted_surface_keeps_its_slope_and_a_step_gets_none():
    # A floor in perspective: disparity rising 0.4 px per row. The network is sure on its top and bottom
    # bands and unsure, and wrong, over the 40 rows between. The plane's fill follows the slope; the
    # weighted mean (order 0) pulls each row toward the nearer band's disparity.
    h, w = 96, 64
    image = np.full((h, w), 100, np.uint8)
    rows = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    truth = 10.0 + 0.4 * rows
    rng = np.random.default_rng(11)
    unsure = (rows >= 28) & (rows < 68)
    disp = np.where(unsure, truth + rng.uniform(-8, 8, (h, w)), truth).astype(np.float32)
    conf = np.where(unsure, 0.1, 0.95).astype(np.float32)
    plane = refine_disparity(disp, conf, image, config=PLAIN)
    mean = refine_disparity(disp, conf, image, config=replace(PLAIN, order=0))
    assert np.abs(plane - truth)[unsure].max() < 0.5
    assert np.abs(mean - truth)[unsure].mean() > 1.0
    # Two fronto-parallel surfaces (20 and 8 px) that the guide does not separate, the unsure block mostly
    # on the far one: a plane fitted across the step explains little of it, so the fill is not pushed
    # past the far surface (the unscaled plane's fill reaches 6.5 px here).
    step = np.where(np.arange(w) < 32, 20.0, 8.0)[None].repeat(h, 0).astype(np.float32)
    unsure = np.zeros((h, w), bool)
    unsure[20:80, 28:64] = True
    disp = np.where(unsure, 14.0, step).astype(np.float32)
    conf = np.where(unsure, 0.1, 0.95).astype(np.float32)
    out = refine_disparity(disp, conf, image, config=PLAIN)
    assert out[unsure].min() >= 8.0 - 0.5 and out[unsure].max() <= 20.0 + 0.5


def test_the_fill_at_half_size_keeps_the_slope_and_the_edge():
    # shrink=2 filters a quarter of the pixels: on the floor's slope and beside an edge it must still
    # give what the full-size fill gives, to a fraction of a pixel away from the edge's own columns.
    h, w = 96, 128
    rows = np.arange(h, dtype=np.float32)[:, None].repeat(w, 1)
    cols = np.arange(w)[None, :].repeat(h, 0)
    image = np.where(cols < 64, 60, 200).astype(np.uint8)
    truth = np.where(cols < 64, 10.0 + 0.4 * rows, 4.0).astype(np.float32)
    rng = np.random.default_rng(12)
    unsure = (rows >= 28) & (rows < 68)
    disp = np.where(unsure, truth + rng.uniform(-8, 8, (h, w)), truth).astype(np.float32)
    conf = np.where(unsure, 0.1, 1.0).astype(np.float32)  # the sure pixels kept as they are
    full = refine_disparity(disp, conf, image, config=PLAIN)
    half = refine_disparity(disp, conf, image, config=replace(PLAIN, shrink=2))
    away = unsure & (np.abs(cols - 63.5) > 3)
    assert np.abs(full - truth)[away].max() < 0.5
    assert np.abs(half - truth)[away].max() < 0.5
    assert not np.array_equal(half, full)  # it did run at the smaller size
    np.testing.assert_array_equal(half[~unsure], disp[~unsure])


def test_a_16_bit_guide_is_read_over_its_range():
    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (24, 40), dtype=np.uint8)
    disp = rng.random((24, 40)).astype(np.float32) * 20
    conf = rng.random((24, 40)).astype(np.float32)
    wide = image.astype(np.uint16) * 257  # the same picture over 0..65535
    np.testing.assert_allclose(refine_disparity(disp, conf, wide, config=PLAIN),
                               refine_disparity(disp, conf, image, config=PLAIN), atol=1e-3)


def test_non_finite_disparities_stay_and_weigh_nothing():
    image = np.full((16, 24), 90, np.uint8)
    disp = np.full((16, 24), 8.0, np.float32)
    disp[5, 7] = np.nan
    disp[2, 2] = np.inf
    conf = np.full((16, 24), 0.3, np.float32)
    out = refine_disparity(disp, conf, image, config=PLAIN)
    assert np.isnan(out[5, 7]) and np.isinf(out[2, 2])
    finite = np.isfinite(disp)
    np.testing.assert_allclose(out[finite], 8.0, atol=1e-4)


def test_bad_arguments_are_refused():
    image = np.zeros((8, 8), np.uint8)
    with pytest.raises(ValueError, match="one size"):
        refine_disparity(np.zeros((8, 8)), np.zeros((8, 9)), image)
    with pytest.raises(ValueError, match="invalid refinement"):
        RefineConfig(keep_low=1.0)
    with pytest.raises(ValueError, match="order=2"):
        RefineConfig(order=2)
    with pytest.raises(ValueError, match="ridge=0"):
        RefineConfig(ridge=0.0)
    with pytest.raises(ValueError, match="strip_above"):
        RefineConfig(strip_above=float("nan"))
    for bad in (dict(iterations=0), dict(shrink=0), dict(shrink=1.5), dict(iterations=2.5)):
        with pytest.raises(ValueError, match="iterations and shrink"):
            RefineConfig(**bad)
    for margin in (float("nan"), -1.0):
        with pytest.raises(ValueError, match="background_margin"):
            RefineConfig(background_margin=margin)
    for mode in ("yes", "on"):  # on, the refinement without the mirrored pass, was removed
        with pytest.raises(ValueError, match="refine mode"):
            StereoPredictor("lightstereo_s", backend="torch", device="cpu", max_disp=48, refine=mode)


def _wall_and_box(h=40, w=200, edge=0.5):
    """A wall slanted in depth (disparity 70 - 0.2 x + 0.05 y) up to column 100, then a far box (20 px)
    whose guide differs by ``edge``; in the strip (truth >= x) the answers stop at the column."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    truth = np.where(x < 100, 70 - 0.2 * x + 0.05 * y, 20.0)
    guide = np.where(x < 100, 0.4, 0.4 + edge)[..., None].repeat(3, -1)
    answer = np.where(truth >= x, x, truth)  # the network stays at the column there
    return truth, answer, guide, answer >= x


def test_the_strip_continues_its_surface_s_line_and_stops_at_the_guide_s_edges():
    truth, answer, guide, strip = _wall_and_box()
    assert strip[:, :50].all() and not strip[:, 60:].any()  # the wall's pixels left of x = d
    weight = np.where(strip, 0.0, 1.0)
    fill, found = edge_strip_fill(answer, weight, guide)
    np.testing.assert_array_equal(found, strip)
    np.testing.assert_allclose(fill[strip], truth[strip], atol=1e-3)  # a plane is a line in each row
    np.testing.assert_array_equal(fill[~strip], answer.astype(np.float32)[~strip])
    # Without the edge the box's pixels join the fit and bend the line.
    blind, _ = edge_strip_fill(answer, weight, np.full_like(guide, 0.4))
    assert np.abs(blind - truth)[strip].mean() > 1.0


def test_the_strip_s_line_is_clamped_to_the_column_and_to_the_limit():
    d = np.full((4, 60), 2.0)  # a far surface, matched
    d[:, :10] = 12.0           # the strip reads past the edge
    fill, strip = edge_strip_fill(d, np.where(d >= np.arange(60), 0.0, 1.0), np.zeros((4, 60)))
    assert strip[:, :10].all()
    np.testing.assert_allclose(fill[:, :10], np.maximum(2.0, np.arange(10))[None, :].repeat(4, 0))  # at least x
    d2 = np.tile(np.linspace(150.0, 100.0, 120), (4, 1))  # a steep wall, extrapolated past 130 at the edge
    fill, strip = edge_strip_fill(np.where(d2 >= np.arange(120), 0.0, d2), np.where(d2 >= np.arange(120), 0.0, 1.0),
                                  np.zeros((4, 120)), limit=130.0)
    assert fill.max() <= 130.0


def test_the_strip_s_line_is_the_weighted_least_squares_line_its_docstring_defines():
    # Brute force, pixel by pixel: the weight of pixel x to the right of a strip pixel is its own weight
    # times the product of the decays a ** (1 + sigma_s / sigma_r * |dI|) of the links between them.
    rng = np.random.default_rng(5)
    h, w, sigma_s, sigma_r = 5, 48, 12.0, 0.1
    d = np.clip(rng.normal(6.0, 4.0, (h, w)), 0.0, None)
    d[:, :6] += 12.0  # a strip a few columns wide, with rows of their own widths
    weight, guide = rng.random((h, w)), rng.random((h, w, 3)) * 0.02
    fill, strip = edge_strip_fill(d, weight, guide, sigma_s=sigma_s, sigma_r=sigma_r)
    a = np.exp(-1.0 / sigma_s)
    links = a ** (1.0 + sigma_s / sigma_r * np.abs(np.diff(guide, axis=1)).sum(-1))  # [h, w - 1]
    expected = d.copy()
    for r, col in zip(*np.nonzero(strip)):
        u = np.arange(w - col, dtype=np.float64)
        wts = np.where(strip[r, col:], 0.0, weight[r, col:]) * np.concatenate([[1.0], np.cumprod(links[r, col:])])
        n, mu = wts.sum(), (wts * u).sum() / wts.sum()
        mean = (wts * d[r, col:]).sum() / n
        var, cov = (wts * u * u).sum() / n - mu * mu, (wts * u * d[r, col:]).sum() / n - mu * mean
        slope = cov / var if var > 4.0 else 0.0
        expected[r, col] = max(mean - slope * mu, col)
    assert strip.any() and (~strip).any()
    np.testing.assert_allclose(fill, expected.astype(np.float32), rtol=1e-5, atol=1e-4)


def test_refinement_takes_the_strip_s_line_where_it_is_above_the_answer():
    truth, answer, guide, strip = _wall_and_box()
    conf = np.where(strip, 0.3, 1.0).astype(np.float32)
    off = refine_disparity(answer, conf, guide, config=PLAIN)
    on = refine_disparity(answer, conf, guide, config=replace(PLAIN, strip=True, strip_above=3.0))
    assert np.abs(off - truth)[strip].mean() > 5.0
    assert np.abs(on - truth)[strip].mean() < 0.5
    np.testing.assert_allclose(on[:, 120:], truth[:, 120:], atol=1e-3)
    # A line no more than 3 px above the answer leaves the answer as it was.
    close = np.where(strip, truth - 2.0, truth)
    strip_3 = replace(PLAIN, strip=True, strip_above=3.0)
    np.testing.assert_allclose(refine_disparity(close, np.ones_like(conf), guide, config=strip_3), close, atol=1e-4)


def test_the_predictor_refines_only_when_asked(monkeypatch):
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = StereoPredictor("lightstereo_s", backend="torch", pipeline="network", device="cpu", max_disp=48)
    calls = []
    real = run_mod.refine_disparity
    monkeypatch.setattr(run_mod, "refine_disparity", lambda *args, **kw: calls.append(kw) or real(*args, **kw))
    rng = np.random.default_rng(4)
    left = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    plain(left, right)
    assert not calls
    refined = StereoPredictor(plain.model, backend="torch", pipeline="network", device="cpu", refine="lr")
    b = refined(left, right)
    assert len(calls) == 1 and calls[0]["config"] == RefineConfig() and "refine" in b.timings


def test_refinement_lowers_the_shipped_weights_error_on_noisy_rooms():
    # Three small rooms with 2 grey levels of sensor noise (a seed of no validation set), denoised as
    # predict denoises them: the network's blotches on plain walls are what the refinement is for.
    # Measured with stage 48's weights: bad-2 14.08 -> 12.57 % (12.51 -> 8.78, 18.38 -> 17.35 (not
    # denoised: the gate reads it clean), 11.34 -> 11.58); stage 41's: 15.35 -> 11.08. Not denoised, the
    # refinement no longer pays here with stage 48's (14.86 -> 14.95; stage 41's 15.57 -> 13.92).
    from lightstereo.data.synthetic import SyntheticStereo

    scenes = SyntheticStereo(num_samples=3, layout="room", height=192, width=256, max_disp=64, seed=4100001,
                             sensor_noise=2.0)
    plain = StereoPredictor("lightstereo_s", backend="torch", pipeline="network", weights="synthetic", device="cpu",
                            scale=1.0, denoise="auto")
    refined = StereoPredictor(plain.model, backend="torch", pipeline="network", device="cpu", scale=1.0,
                              denoise="auto", refine="lr")
    bad = {"off": [], "on": []}
    for i in range(len(scenes)):
        s = scenes[i]
        for mode, predictor in (("off", plain), ("on", refined)):
            err = np.abs(predictor(s["left"], s["right"]).disparity - s["disp"])[s["valid"]]
            bad[mode].append(100.0 * float(np.mean(err > 2.0)))
    assert np.mean(bad["on"]) < np.mean(bad["off"]) - 1.0, bad
    assert sum(on < off for on, off in zip(bad["on"], bad["off"])) >= 2, bad


def test_a_failed_left_right_check_lowers_a_pixel_s_weight():
    # One plain surface at 10 px; a strip the network got wrong (30 px) with high confidence. Marked as
    # failing the left-right check, the strip is filled from its surface; unmarked, it mostly stays.
    image = np.full((32, 48), 120, np.uint8)
    disp = np.full((32, 48), 10.0, np.float32)
    disp[:, 20:24] = 30.0
    conf = np.full((32, 48), 0.99, np.float32)  # above keep_low: mostly kept unless marked
    consistent = np.ones((32, 48), bool)
    consistent[:, 20:24] = False
    marked = refine_disparity(disp, conf, image, consistent=consistent, config=PLAIN)
    unmarked = refine_disparity(disp, conf, image, config=PLAIN)
    assert np.abs(marked[:, 20:24] - 10.0).max() < 3.0
    assert unmarked[:, 20:24].min() > 22.0
    with pytest.raises(ValueError, match="left-right mask"):
        refine_disparity(disp, conf, image, consistent=consistent[:, :40], config=PLAIN)


def _background_and_object():
    """Rows of a background at 10 px with an object at 30 px on columns 60-89: the right camera does
    not see the background's columns 40-59 (they match 30-49, where the object's 60-79 land)."""
    network = np.full((4, 120), 10.0, np.float32)
    network[:, 60:90] = 30.0
    consistent = np.ones((4, 120), bool)
    consistent[:, 40:60] = False
    return network, consistent


def test_occluded_pixels_take_their_background_on_the_left():
    network, consistent = _background_and_object()
    refined = network.copy()
    refined[:, 46:60] = 30.0  # the fill carried the object's disparity into the occluded background
    out = occluded_background(refined, network, consistent, margin=2.0)
    # Columns 42-59 are hidden by more than 2 px (40 and 41 by less): they take column 41's 10 px.
    np.testing.assert_array_equal(out[:, 42:60], 10.0)
    np.testing.assert_array_equal(out[:, :42], refined[:, :42])
    np.testing.assert_array_equal(out[:, 60:], refined[:, 60:])
    # Only lowered: a refined value below its background stays.
    low = refined.copy()
    low[:, 50] = 4.0
    assert (occluded_background(low, network, consistent, 2.0)[:, 50] == 4.0).all()
    # Failing the check without being hidden (a blotch on the plain background), or hidden but
    # consistent, is not occlusion: those keep their values.
    blotch = refined.copy()
    blotch[:, 5:9] = 25.0
    mask = consistent.copy()
    mask[:, 5:9] = False
    mask[:, 50:60] = True
    out = occluded_background(blotch, network, mask, 2.0)
    np.testing.assert_array_equal(out[:, 5:9], 25.0)
    np.testing.assert_array_equal(out[:, 50:60], 30.0)
    np.testing.assert_array_equal(out[:, 46:50], 10.0)
    # A hidden pixel with nothing unflagged to its left keeps its value.
    edge = np.full((1, 40), 5.0, np.float32)
    edge[0, 10:] = 20.0
    hidden = np.zeros((1, 40), bool)
    hidden[0, 10:] = True
    raised = edge.copy()
    raised[0, :10] = 20.0
    np.testing.assert_array_equal(occluded_background(raised, edge, hidden, 2.0)[0, :10], 20.0)


def test_refinement_with_a_background_margin_applies_it_to_the_refined_map():
    network, consistent = _background_and_object()
    image = np.full(network.shape, 100, np.uint8)
    image[:, 60:90] = 110  # a weak edge: the fill carries the object across it
    conf = np.where(consistent, 0.99, 0.5).astype(np.float32)
    plain = refine_disparity(network, conf, image, consistent=consistent, config=PLAIN)
    background = replace(PLAIN, background=True, background_margin=2.0)
    with_background = refine_disparity(network, conf, image, consistent=consistent, config=background)
    np.testing.assert_array_equal(with_background, occluded_background(plain, network, consistent, 2.0))
    assert (with_background[:, 42:60] <= plain[:, 42:60]).all()
    # Without a left-right mask there is nothing to read occlusion from: the margin does nothing.
    np.testing.assert_array_equal(refine_disparity(network, conf, image, config=background),
                                  refine_disparity(network, conf, image, config=PLAIN))


def test_the_lr_mode_runs_the_mirrored_pass_and_masks_only_with_lr_check():
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = StereoPredictor("lightstereo_s", backend="torch", pipeline="network", device="cpu", max_disp=48, scale=1.0, lr_check=True)
    lr = StereoPredictor(plain.model, backend="torch", pipeline="network", device="cpu", scale=1.0, refine="lr")
    lr_checked = StereoPredictor(plain.model, backend="torch", pipeline="network", device="cpu", scale=1.0, refine="lr", lr_check=True)
    rng = np.random.default_rng(8)
    left = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    right = np.roll(left, -4, axis=1)
    raw = plain(left, right)
    consistent = lr_consistency(raw.disparity, raw.disparity_right, RefineConfig().lr_threshold)
    expected = refine_disparity(raw.disparity, raw.confidence, left.astype(np.float32) / 255.0, consistent=consistent,
                                limit=48.0)
    a, b = lr(left, right), lr_checked(left, right)
    np.testing.assert_allclose(a.disparity, expected, rtol=0, atol=1e-4)
    np.testing.assert_array_equal(a.disparity, b.disparity)
    assert a.valid.all()  # no check asked: every pixel stays valid
    np.testing.assert_array_equal(b.valid, lr_consistency(b.disparity, b.disparity_right, lr_checked.pipeline.lr_threshold))
