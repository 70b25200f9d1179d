"""research/scripts/error_breakdown.py: region masks and pooled figures on a synthetic pair with a known error."""
import numpy as np
import pytest

from lightstereo.data.synthetic import SyntheticStereo


@pytest.fixture(scope="module")
def eb(load_script):
    return load_script("error_breakdown")


@pytest.fixture(scope="module")
def sample():
    return SyntheticStereo(num_samples=1, height=64, width=96, max_disp=32, seed=0)[0]


def test_masks_partition_the_valid_pixels(eb, sample):
    m = eb.region_masks(sample, 32)
    assert m["occluded"].any() and m["non-occluded"].any()
    assert not (m["occluded"] & m["non-occluded"]).any()
    assert ((m["occluded"] | m["non-occluded"]) == m["all"]).all()
    assert ((m["noc, near a depth edge"] | m["noc, away from edges"]) == m["non-occluded"]).all()
    bins = [k for k in m if k.startswith("noc, true disparity")]
    assert sum(int(m[k].sum()) for k in bins) == int(m["non-occluded"].sum())
    slopes = [k for k in m if k.startswith("noc, away, x-slope")]
    assert len(slopes) == len(eb.SLOPE_BINS)
    assert sum(int(m[k].sum()) for k in slopes) == int(m["noc, away from edges"].sum())


def test_slope_bins_find_a_facade_along_the_road(eb):
    # A driving frame: the road is flat across x (its disparity grows with the row only), the facades
    # along it are slanted in x; both must show up, in different bins.
    frame = SyntheticStereo(num_samples=1, height=96, width=320, max_disp=64, seed=1, layout="driving",
                            road_disp=(55, 80))[0]
    m = eb.region_masks(frame, 64)
    flat, slanted = m["noc, away, x-slope 0-0.01 px/px"], m["noc, away, x-slope 0.01-0.05 px/px"]
    rows = np.arange(96)[:, None]
    assert flat[rows[:, 0] > 80].mean() > 0.5  # the bottom rows: road
    assert slanted.sum() > 0.02 * frame["valid"].sum()


def test_edges_are_depth_steps_not_slanted_planes(eb):
    # The wide rig's road rises 0.75 px per row: a surface, not an edge. A 3 px step is an edge.
    h, w = 48, 64
    ramp = np.repeat((np.arange(h, dtype=np.float32) * 0.75)[:, None], w, 1)
    step = np.where(np.arange(w)[None, :] < w // 2, 10.0, 13.0).astype(np.float32).repeat(h, 0)
    for gt, has_edge in ((ramp, False), (step, True)):
        pair = {"disp": gt, "valid": np.ones((h, w), bool), "occluded": np.zeros((h, w), bool),
                "left": np.random.default_rng(0).integers(0, 255, (h, w, 3), dtype=np.uint8)}
        near = eb.region_masks(pair, 64)["noc, near a depth edge"]
        if has_edge:
            assert near[:, w // 2 - 4:w // 2 + 4].all() and not near[:, :w // 2 - 5].any()
        else:
            assert not near.any()


def test_known_errors_come_out_per_region(eb, sample):
    occ = sample["occluded"].astype(bool)
    pred = sample["disp"] + np.where(occ, 3.0, 0.5).astype(np.float32)
    totals = eb.accumulate({}, pred, sample, 32)
    occluded, noc = totals["occluded"], totals["non-occluded"]
    assert occluded["sum_abs"] / occluded["n_valid"] == pytest.approx(3.0)
    assert occluded["n_bad2"] == occluded["n_valid"]
    assert noc["sum_abs"] / noc["n_valid"] == pytest.approx(0.5) and noc["n_bad2"] == 0
    assert totals["all"]["n_valid"] == int(sample["valid"].astype(bool).sum())
    text = eb.table(totals)
    assert "occluded" in text and "100.0" in text


def test_main_runs_and_bad_weights_exit_2(eb, capsys):
    assert eb.main(["--samples", "1", "--height", "64", "--width", "96", "--max-disp", "32"]) == 0
    assert "noc, away from edges" in capsys.readouterr().out
    assert eb.main(["--samples", "1", "--height", "64", "--width", "160", "--max-disp", "32", "--layout", "driving",
                    "--road-disp", "55,80"]) == 0
    out = capsys.readouterr().out
    assert "synthetic driving pairs" in out and "x-slope" in out
    assert eb.main(["--samples", "1", "--layout", "driving", "--road-disp", "55,60,80"]) == 2
    assert "two numbers" in capsys.readouterr().err
    assert eb.main(["--weights", "no-such-weights.safetensors", "--samples", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and err.count("\n") == 1


def test_data_options_reach_the_scenes(eb, capsys):
    assert eb.main(["--samples", "1", "--height", "64", "--width", "96", "--max-disp", "32",
                    "--data-option", "num_objects=[2, 3]", "--data-option", "far_background=1.0"]) == 0
    assert "noc, away from edges" in capsys.readouterr().out
    for bad in ("no_such_option=1", "num_objects"):
        assert eb.main(["--samples", "1", "--height", "64", "--width", "96", "--data-option", bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error:") and err.count("\n") == 1


def test_fine_bins_report_the_signed_bias(eb, sample):
    gt = sample["disp"]
    pred = gt + np.where(gt < 25, 2.5, -0.5).astype(np.float32)  # pulled up below 25 px, down above
    fine = eb.signed_errors({}, pred, sample, eb.region_masks(sample, 32)["noc, away from edges"], [0, 25, 32])
    low, high = (np.concatenate(fine[k]) for k in [(0, 25), (25, 32)])
    assert low.size and high.size
    assert np.allclose(low, 2.5, atol=1e-4) and np.allclose(high, -0.5, atol=1e-4)
    rows = eb.signed_table(fine).splitlines()
    assert rows[1].split()[0] == "0-25" and "+2.50" in rows[1] and "100.0" in rows[1]
    assert rows[2].split()[0] == "25-32" and "-0.50" in rows[2]


def test_fine_bins_must_increase(eb, capsys):
    with pytest.raises(SystemExit) as e:
        eb.main(["--fine-bins", "0,8,4", "--samples", "1"])
    assert e.value.code == 2 and "increasing" in capsys.readouterr().err


def test_roughness_is_zero_for_a_smooth_bias_and_the_blotch_size_for_blotches(eb):
    sample = SyntheticStereo(num_samples=1, height=96, width=160, max_disp=48, seed=2, layout="room")[0]
    region = eb.region_masks(sample, 48)[eb.PLAIN]
    assert region.mean() > 0.05, "no plain pixels: the room generator changed?"
    gt = sample["disp"]
    h, w = gt.shape
    # A constant offset leaves nothing after the local mean is taken off, wherever the window sits.
    total, n = eb.roughness_sums(gt + 1.5, sample, region)
    assert n == int(region.sum()) and total / n == pytest.approx(0.0, abs=1e-5)
    # Checkerboard blotches of +-1 px, 2 px squares (well inside the window): about 1 px of roughness.
    yy, xx = np.mgrid[0:h, 0:w]
    blotches = np.where((yy // 2 + xx // 2) % 2 == 0, 1.0, -1.0).astype(np.float32)
    total, n = eb.roughness_sums(gt + blotches, sample, region)
    assert 0.8 < total / n <= 1.0
    assert eb.roughness_sums(gt, sample, np.zeros_like(region)) == (0.0, 0)


def test_main_prints_the_roughness_line(eb, capsys):
    assert eb.main(["--samples", "1", "--height", "64", "--width", "96", "--max-disp", "32", "--layout", "room"]) == 0
    out = capsys.readouterr().out
    assert "roughness of plain surfaces" in out and out.strip().splitlines()[-1].endswith(" px")


def test_the_stage_options_reach_the_predictor(eb, capsys, monkeypatch):
    import lightstereo.predict as predict_mod
    from lightstereo.pipeline import PipelineConfig

    seen = []
    real = predict_mod.StereoPredictor.__init__

    def spy(self, *args, **kwargs):
        seen.append((kwargs.get("backend"), kwargs.get("pipeline")))
        real(self, *args, **kwargs)

    monkeypatch.setattr(predict_mod.StereoPredictor, "__init__", spy)
    small = ["--samples", "1", "--height", "64", "--width", "96", "--max-disp", "32", "--layout", "room"]
    for options in (["--refine", "lr", "--denoise", "auto"], [], ["--pipeline", "--rows", "off", "--fuse", "off"]):
        assert eb.main([*small, *options]) == 0
    network = PipelineConfig.preset("network")
    assert seen == [("torch", network.replace(refine="lr", denoise="auto")),  # the network alone, two stages on
                    ("torch", network),  # no option: the network alone at the pair's own size, as before
                    ("torch", PipelineConfig().replace(rows="off", fuse="off"))]  # predict's, two stages off
    out = capsys.readouterr().out
    assert out.count("roughness of plain surfaces") == 3 and "the network alone" in out
    assert "rows off, denoise auto, scale auto, refine lr, fuse off" in out  # the pipeline said in the header
    for bad, message in ((["--refine", "on"], "invalid choice"), (["--fuse", "hybrid"], "invalid choice")):
        with pytest.raises(SystemExit) as e:  # removed from the library
            eb.main([*small, *bad])
        assert e.value.code == 2 and message in capsys.readouterr().err
    assert eb.main([*small, "--scale", "9"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --scale:") and err.count("\n") == 1
