"""research/scripts/refine_sweep.py: cached network outputs refined again reproduce predict's maps; the old
constants' names map onto the pipeline's config fields; bad settings are one line."""
import os
import pickle
import subprocess
import sys
import warnings
from dataclasses import fields, replace

import numpy as np
import pytest
import torch

from . import SCRIPTS, load_script

SCRIPT = SCRIPTS / "refine_sweep.py"


def _module():
    return load_script("refine_sweep")


@pytest.mark.parametrize("family", ["room_small", "room_vga_n2"])  # the second one is denoised first
def test_the_cache_refined_with_the_shipped_constants_is_predict_s_map(tmp_path, family):
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.predict import StereoPredictor

    # One thread on both sides: a convolution's sums come out in another order (to 1e-5) on another
    # thread count, and earlier tests in this process (training, benchmarks) may have set theirs.
    done = subprocess.run([sys.executable, str(SCRIPT), "cache", str(tmp_path), "--families", family,
                           "--pairs", "1"], capture_output=True, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr
    cache = pickle.loads((tmp_path / f"{family}.pkl").read_bytes())
    assert (cache["records"][0]["denoised"] > 0) == (family == "room_vga_n2")
    sweep = _module()
    seed, _, options, scale, _ = sweep.FAMILIES[family]
    pair = SyntheticStereo(num_samples=1, seed=seed, **options)[0]
    # A setting that moves the refinement's fields and turns a step off: the script's config must be the
    # one predict runs with it.
    changed = sweep.setting_pipeline(sweep.parse_setting("KEEP_LOW=0.5;BACKGROUND_MARGIN=off"), scale)
    assert changed.refinement.keep_low == 0.5 and not changed.refinement.background
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")

            def predict(config):
                return StereoPredictor("lightstereo_s", backend="torch", pipeline=config)(pair["left"],
                                                                                       pair["right"]).disparity

            shipped_config = sweep.setting_pipeline({}, scale)
            assert (shipped_config.rows, shipped_config.denoise, shipped_config.refine, shipped_config.fuse) == (
                "off", "auto", "lr", "off")
            expected = predict(shipped_config)
            fused = predict(sweep.setting_pipeline({}, scale, fuse="planes"))
            expected_changed = predict(changed)
    finally:
        torch.set_num_threads(threads)
    np.testing.assert_array_equal(sweep.refined(cache["records"][0], cache["max_disp"]), expected)
    np.testing.assert_array_equal(sweep.refined(cache["records"][0], cache["max_disp"], changed.refinement),
                                  expected_changed)
    assert not np.array_equal(expected_changed, expected)
    shipped = sweep.figure("bad2", [expected], [(pair["disp"], pair["valid"].astype(bool))])

    done = subprocess.run([sys.executable, str(SCRIPT), "sweep", str(tmp_path), "", "LR_THRESHOLD=1e9;KEEP_LOW=0.5"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = [line.split("|") for line in done.stdout.splitlines()[1:]]
    assert [r[0].strip() for r in rows] == ["(shipped)", "LR_THRESHOLD=1e9;KEEP_LOW=0.5"]
    assert abs(float(rows[0][1]) - shipped) < 5e-4  # printed to 3 decimals
    assert float(rows[1][1]) != float(rows[0][1])  # the constants were applied

    # The fusion on the same cache: "off" is the refinement, "planes" predict --fuse planes's map.
    done = subprocess.run([sys.executable, str(SCRIPT), "fuse", str(tmp_path), "off", "planes",
                           "planes:SEED_CONFIDENCE=0.5"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = [line.split("|") for line in done.stdout.splitlines()[1:]]
    assert [r[0].strip() for r in rows] == ["off", "planes", "planes:SEED_CONFIDENCE=0.5"]
    assert abs(float(rows[0][1]) - shipped) < 5e-4
    planes = sweep.figure("bad2", [fused], [(pair["disp"], pair["valid"].astype(bool))])
    assert abs(float(rows[1][1]) - planes) < 5e-4 and not np.array_equal(fused, expected)
    if family == "room_small":  # no 640x480 room in the folder: no roughness
        assert all(r[3].strip() == "" for r in rows)
    else:  # the noisy rooms' roughness, a figure per setting
        assert all(float(r[3]) > 0 for r in rows)


def test_the_old_constants_map_onto_the_config_fields():
    from lightstereo.pipeline import FuseConfig, PipelineConfig, RefineConfig

    sweep = _module()
    stages = {"refinement": RefineConfig, "fusion": FuseConfig}
    for name, (stage, field) in sweep.CONSTANTS.items():
        assert field in {f.name for f in fields(stages[stage])}, name
    for name, switch in sweep.SWITCHES.items():
        assert switch in {f.name for f in fields(stages[sweep.CONSTANTS[name][0]])}, name
    reached = {field for _, field in sweep.CONSTANTS.values()} | set(sweep.SWITCHES.values())
    every = {f.name for cls in stages.values() for f in fields(cls)}
    assert every - reached == {"plane_edges"}  # a pair of thresholds, never a NAME=VALUE number

    shipped = sweep.setting_pipeline({})
    assert shipped == PipelineConfig.preset("network").replace(scale="auto", denoise="auto", refine="lr")
    assert shipped.refinement == RefineConfig() and shipped.fusion == FuseConfig()
    for name, (stage, field) in sweep.CONSTANTS.items():  # each constant at its shipped value: the shipped configs
        value = float(getattr(getattr(shipped, stage), field))
        assert sweep.setting_pipeline({name: value}) == shipped, name

    moved = sweep.setting_pipeline({"REFINE_SIGMA_S": 20.0, "REFINE_ORDER": 0.0, "PLANE_WINDOW": 61.0,
                                    "HYBRID_AGREE": 3.0}, scale=1.0, fuse="planes")
    assert moved.refinement == replace(RefineConfig(), sigma_s=20.0, order=0)
    assert moved.fusion == replace(FuseConfig(), plane_window=61, hybrid_agree=3.0)
    assert isinstance(moved.refinement.order, int) and isinstance(moved.fusion.plane_window, int)
    assert (moved.scale, moved.fuse) == (1.0, "planes")
    # The constants whose None or 0 turned a step off.
    off = sweep.setting_pipeline({"REFINE_STRIP_ABOVE": None, "REFINE_BACKGROUND_MARGIN": None,
                                  "PLANE_INLIER_DENOISED": 0.0, "PLANE_DENOISED_CHANNEL_EDGES": 0.0})
    assert not (off.refinement.strip or off.refinement.background)
    assert not (off.fusion.planes_on_denoised or off.fusion.denoised_channel_edges)
    on = sweep.setting_pipeline({"REFINE_STRIP_ABOVE": 1.5, "REFINE_BACKGROUND_MARGIN": 3.0,
                                 "PLANE_INLIER_DENOISED": 1.5})
    assert on.refinement.strip and on.refinement.strip_above == 1.5
    assert on.refinement.background and on.refinement.background_margin == 3.0
    assert on.fusion.planes_on_denoised and on.fusion.plane_inlier_denoised == 1.5
    # SGBM's range: a margin over the network's answers, or off (the whole range).
    assert sweep._value("SGBM_MARGIN", "SGBM_MARGIN=off", "off") is None
    assert sweep.setting_pipeline({"SGBM_MARGIN": None}).fusion.sgbm_margin is None
    assert sweep.setting_pipeline({"SGBM_MARGIN": 32.0}).fusion.sgbm_margin == 32.0


def test_bad_settings_and_folders_are_one_line(tmp_path):
    for args, message in ((["sweep", str(tmp_path), ""], "no cached family"),
                          (["cache", str(tmp_path), "--families", "moon"], "unknown family 'moon'"),
                          (["fuse", str(tmp_path), "planes"], "no cached family"),
                          (["sweep", str(tmp_path), "KEEP_LOW=1.5"], "invalid refinement settings"),
                          (["fuse", str(tmp_path), "hybrid"], "removed from the library")):
        done = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)
        assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
        assert done.stderr.startswith("error: ") and message in done.stderr
    sweep = _module()
    for text, message in (("NOPE=1", "NAME=VALUE"), ("KEEP_LOW", "NAME=VALUE"), ("KEEP_LOW=high", "a number"),
                          ("KEEP_LOW=off", "a number"), ("ORDER=0.5", "whole number"), ("ORDER=inf", "whole number"),
                          ("SHRINK=1.5", "whole number"), ("SIGMA_S=-1", "invalid refinement settings")):
        with pytest.raises(ValueError, match=message):
            sweep.parse_setting(text)
    assert sweep.setting_pipeline(sweep.parse_setting("SHRINK=2;ITERATIONS=2")).refinement.shrink == 2
    assert sweep.parse_setting(" KEEP_LOW=0.9 ; LR_FLOOR=0.2 ") == {"REFINE_KEEP_LOW": 0.9, "REFINE_LR_FLOOR": 0.2}
    assert sweep.parse_setting("STRIP_ABOVE=off;BACKGROUND_MARGIN=None") == {"REFINE_STRIP_ABOVE": None,
                                                                              "REFINE_BACKGROUND_MARGIN": None}
    for text, message in (("moon", "unknown fusion mode 'moon'"), ("planes:NOPE=1", "NAME=VALUE"),
                          ("planes:GRID_PERIOD=4", "NAME=VALUE"), ("planes:FUSE_BIAS=1", "NAME=VALUE"),
                          ("planes:HYBRID_AGREE=far", "a number")):
        with pytest.raises(ValueError, match=message):
            sweep.parse_fuse_setting(text)
    for mode in ("sgbm", "seed", "hybrid"):  # superseded by planes, removed from the library
        with pytest.raises(ValueError, match=f"unknown fusion mode '{mode}'.*removed from the library.*lineage"):
            sweep.parse_fuse_setting(mode)
    assert sweep.parse_fuse_setting("planes: HYBRID_AGREE=3 ;HYBRID_LOCK=2") == (
        "planes", {"HYBRID_AGREE": 3.0, "HYBRID_LOCK": 2.0})
    assert sweep.parse_fuse_setting("off") == ("off", {})
    assert sweep.parse_fuse_setting("planes:PLANE_INLIER_DENOISED=2;PLANE_WINDOW=61") == (
        "planes", {"PLANE_INLIER_DENOISED": 2.0, "PLANE_WINDOW": 61.0})
    assert sweep.parse_fuse_setting("planes:REFINE_BACKGROUND_MARGIN=2") == ("planes", {"REFINE_BACKGROUND_MARGIN": 2.0})
    assert sweep.parse_fuse_setting("off:REFINE_BACKGROUND_MARGIN=off") == ("off", {"REFINE_BACKGROUND_MARGIN": None})
    with pytest.raises(ValueError, match="REFINE_"):
        sweep.parse_fuse_setting("planes:REFINE_MOON=2")


def test_fuse_refines_again_under_a_setting_s_refinement_constants(tmp_path, monkeypatch, capsys):
    # The refined maps the fusion is given depend on the refinement's constants: a setting that names
    # one is scored on maps refined with it, and a later setting that does not is back on the shipped ones.
    from lightstereo.pipeline.refine import RefineConfig

    sweep = _module()
    gt = np.full((8, 8), 5.0, np.float32)
    with open(tmp_path / "clutter.pkl", "wb") as f:
        pickle.dump({"metric": "bad2", "max_disp": 32.0, "records": [{}], "truths": [(gt, gt > 0)]}, f)
    seen = []

    def fake_inputs(cache, name, seed_offset, refinement):  # the refined map: the margin the refinement runs with
        margin = refinement.background_margin if refinement.background else 0.0
        seen.append(margin)
        return [{"refined": np.full((8, 8), 5.0 + margin, np.float32)}]

    monkeypatch.setattr(sweep, "fusion_inputs", fake_inputs)
    shipped = RefineConfig().background_margin
    assert RefineConfig().background and shipped == 2.0
    argv = ["fuse", str(tmp_path), "off", "off:REFINE_BACKGROUND_MARGIN=3", "off:REFINE_BACKGROUND_MARGIN=3",
            "off:REFINE_BACKGROUND_MARGIN=off", "off"]
    assert sweep.main(argv) == 0
    rows = [line.split("|") for line in capsys.readouterr().out.splitlines()[1:]]
    assert [float(r[1]) for r in rows] == [0.0, 100.0, 100.0, 0.0, 0.0]  # bad-2: more than 2 px off
    assert [float(r[-1]) for r in rows] == [shipped, 3.0, 3.0, 0.0, shipped]  # clutter's EPE
    assert seen == [shipped, 3.0, 0.0, shipped]  # refined again only when the refinement's constants change
