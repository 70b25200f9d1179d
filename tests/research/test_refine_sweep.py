"""research/scripts/refine_sweep.py: cached network outputs refined again reproduce predict's maps; bad
settings are one line."""
import importlib.util
import os
import pickle
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

SCRIPT = Path(__file__).resolve().parents[2] / "research" / "scripts" / "refine_sweep.py"


def _module():
    spec = importlib.util.spec_from_file_location("refine_sweep", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            expected = StereoPredictor("lightstereo_s", backend="torch", scale=scale, refine="lr",
                                       denoise="auto")(pair["left"], pair["right"]).disparity
            fused = StereoPredictor("lightstereo_s", backend="torch", scale=scale, refine="lr", denoise="auto",
                                    fuse="hybrid")(pair["left"], pair["right"]).disparity
    finally:
        torch.set_num_threads(threads)
    np.testing.assert_array_equal(sweep.refined(cache["records"][0], cache["max_disp"]), expected)
    shipped = sweep.figure("bad2", [expected], [(pair["disp"], pair["valid"].astype(bool))])

    done = subprocess.run([sys.executable, str(SCRIPT), "sweep", str(tmp_path), "", "LR_THRESHOLD=1e9;KEEP_LOW=0.5"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = [line.split("|") for line in done.stdout.splitlines()[1:]]
    assert [r[0].strip() for r in rows] == ["(shipped)", "LR_THRESHOLD=1e9;KEEP_LOW=0.5"]
    assert abs(float(rows[0][1]) - shipped) < 5e-4  # printed to 3 decimals
    assert float(rows[1][1]) != float(rows[0][1])  # the constants were applied

    # The fusion modes on the same cache: "off" is the refinement, "hybrid" predict --fuse hybrid's map.
    done = subprocess.run([sys.executable, str(SCRIPT), "fuse", str(tmp_path), "off", "hybrid",
                           "sgbm:SEED_CONFIDENCE=0.5"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = [line.split("|") for line in done.stdout.splitlines()[1:]]
    assert [r[0].strip() for r in rows] == ["off", "hybrid", "sgbm:SEED_CONFIDENCE=0.5"]
    assert abs(float(rows[0][1]) - shipped) < 5e-4
    hybrid = sweep.figure("bad2", [fused], [(pair["disp"], pair["valid"].astype(bool))])
    assert abs(float(rows[1][1]) - hybrid) < 5e-4 and not np.array_equal(fused, expected)
    if family == "room_small":  # no 640x480 room in the folder: no roughness
        assert all(r[3].strip() == "" for r in rows)
    else:  # the noisy rooms' roughness, a figure per setting
        assert all(float(r[3]) > 0 for r in rows)


def test_bad_settings_and_folders_are_one_line(tmp_path):
    for args, message in ((["sweep", str(tmp_path), ""], "no cached family"),
                          (["cache", str(tmp_path), "--families", "moon"], "unknown family 'moon'"),
                          (["fuse", str(tmp_path), "hybrid"], "no cached family")):
        done = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)
        assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
        assert done.stderr.startswith("error: ") and message in done.stderr
    sweep = _module()
    for text, message in (("NOPE=1", "NAME=VALUE"), ("KEEP_LOW", "NAME=VALUE"), ("KEEP_LOW=high", "a number")):
        with pytest.raises(ValueError, match=message):
            sweep.parse_setting(text)
    assert sweep.parse_setting(" KEEP_LOW=0.9 ; LR_FLOOR=0.2 ") == {"REFINE_KEEP_LOW": 0.9, "REFINE_LR_FLOOR": 0.2}
    for text, message in (("moon", "unknown fusion mode 'moon'"), ("hybrid:NOPE=1", "NAME=VALUE"),
                          ("hybrid:GRID_PERIOD=4", "NAME=VALUE"), ("hybrid:HYBRID_AGREE=far", "a number")):
        with pytest.raises(ValueError, match=message):
            sweep.parse_fuse_setting(text)
    assert sweep.parse_fuse_setting("hybrid: HYBRID_AGREE=3 ;HYBRID_LOCK=2") == (
        "hybrid", {"HYBRID_AGREE": 3.0, "HYBRID_LOCK": 2.0})
    assert sweep.parse_fuse_setting("off") == ("off", {})
    assert sweep.parse_fuse_setting("planes:PLANE_INLIER_DENOISED=2;PLANE_WINDOW=61") == (
        "planes", {"PLANE_INLIER_DENOISED": 2.0, "PLANE_WINDOW": 61.0})
    assert sweep.parse_fuse_setting("planes:REFINE_BACKGROUND_MARGIN=2") == ("planes", {"REFINE_BACKGROUND_MARGIN": 2.0})
    with pytest.raises(ValueError, match="REFINE_"):
        sweep.parse_fuse_setting("planes:REFINE_MOON=2")


def test_fuse_refines_again_under_a_setting_s_refinement_constants(tmp_path, monkeypatch, capsys):
    # The refined maps the fusion is given depend on the refinement's constants: a setting that names
    # one is scored on maps refined with it, and the shipped value is back afterwards.
    from lightstereo import refine

    sweep = _module()
    gt = np.full((8, 8), 5.0, np.float32)
    with open(tmp_path / "clutter.pkl", "wb") as f:
        pickle.dump({"metric": "bad2", "max_disp": 32.0, "records": [{}], "truths": [(gt, gt > 0)]}, f)
    seen = []

    def fake_inputs(cache, name, seed_offset):  # the refined map: the margin the refinement runs with
        seen.append(refine.REFINE_BACKGROUND_MARGIN)
        return [{"refined": np.full((8, 8), 5.0 + (refine.REFINE_BACKGROUND_MARGIN or 0.0), np.float32)}]

    monkeypatch.setattr(sweep, "fusion_inputs", fake_inputs)
    shipped = refine.REFINE_BACKGROUND_MARGIN
    argv = ["fuse", str(tmp_path), "off", "off:REFINE_BACKGROUND_MARGIN=3", "off:REFINE_BACKGROUND_MARGIN=3"]
    assert sweep.main(argv) == 0
    rows = [line.split("|") for line in capsys.readouterr().out.splitlines()[1:]]
    assert [float(r[1]) for r in rows] == [100.0 * ((shipped or 0.0) > 2.0), 100.0, 100.0]
    assert [float(r[-1]) for r in rows] == [shipped or 0.0, 3.0, 3.0]  # clutter's EPE
    assert seen == [shipped, 3.0]  # refined again only when the refinement's constants change
    assert refine.REFINE_BACKGROUND_MARGIN == shipped
