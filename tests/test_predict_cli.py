"""``lightstereo predict`` through ``lightstereo.cli.main``: outputs, pairing, and every bad input."""
from __future__ import annotations

import os
import re
import struct
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
import torch

import lightstereo
from lightstereo.cli import main
from lightstereo.pairs import match_pairs
from lightstereo.pipeline import PipelineConfig
from lightstereo.data.io import read_image, read_pfm, write_image
from lightstereo.utils import seed_everything

MAX_DISP = 48
# The torch backend, so that files can be compared bit for bit with StereoPredictor's own output
# (the CLI's default, auto, is tested for closeness separately).
BASE = ["--max-disp", str(MAX_DISP), "--device", "cpu", "--backend", "torch"]


def _write_pair(left_path: Path, right_path: Path, h: int = 64, w: int = 96, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    left = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    write_image(left_path, left)
    write_image(right_path, np.roll(left, -4, axis=1))
    return left


def _reference(left_path: Path, right_path: Path, weights=None, lr_check=False, **kwargs):
    """What the CLI must have computed: the predictor with its defaults, as the library gives it (seed 0)."""
    seed_everything(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = lightstereo.StereoPredictor("lightstereo_s", weights=weights, device="cpu", max_disp=MAX_DISP,
                                        backend="torch", lr_check=lr_check, **kwargs)
    return p(left_path, right_path)


def _png_text(path: Path) -> dict[str, str]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, out = 8, {}
    while pos < len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        crc = int.from_bytes(data[pos + 8 + n:pos + 12 + n], "big")
        assert crc == zlib.crc32(kind + body), f"bad CRC in chunk {kind!r}"
        if kind == b"tEXt":
            key, value = body.split(b"\0", 1)
            out[key.decode("latin-1")] = value.decode("latin-1")
        pos += 12 + n
    return out


def _ply_vertex_count(path: Path) -> tuple[int, np.ndarray]:
    """Parse a binary PLY with float xyz + uchar rgb: (count in header, the xyz rows)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    assert header[0] == "ply" and header[1] == "format binary_little_endian 1.0"
    n = int(next(line for line in header if line.startswith("element vertex")).split()[2])
    props = [line.split()[1:] for line in header if line.startswith("property")]
    assert props == [["float", "x"], ["float", "y"], ["float", "z"],
                     ["uchar", "red"], ["uchar", "green"], ["uchar", "blue"]]
    body = data[end:]
    assert len(body) == 15 * n
    xyz = np.array([struct.unpack_from("<fff", body, 15 * i) for i in range(n)], dtype=np.float32).reshape(n, 3)
    return n, xyz


# ------------------------------------------------------------------------------------------- outputs

def test_single_pair_writes_every_output(tmp_path, capsys):
    _write_pair(tmp_path / "scene.png", tmp_path / "scene_r.png")
    out = tmp_path / "out"
    rc = main(["predict", str(tmp_path / "scene.png"), str(tmp_path / "scene_r.png"), "-o", str(out), *BASE])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert sorted(p.name for p in out.iterdir()) == ["scene_color.png", "scene_conf.png", "scene_disp.pfm",
                                                     "scene_disp.png"]
    assert "UNTRAINED" in cap.err and cap.err.count("\n") >= 1
    ref = _reference(tmp_path / "scene.png", tmp_path / "scene_r.png")
    pfm = read_pfm(out / "scene_disp.pfm")
    np.testing.assert_array_equal(pfm, ref.disparity)
    # KITTI encoding: round(256 d), so the two files agree to 1/512 px (half of a 1/256 step).
    png = read_image(out / "scene_disp.png")
    assert png.dtype == np.uint16 and png.shape == (64, 96)
    np.testing.assert_array_equal(png, np.rint(pfm.astype(np.float64) * 256).astype(np.uint16))
    assert np.abs(png / 256.0 - pfm).max() <= 1 / 512 + 1e-6
    conf = read_image(out / "scene_conf.png")
    np.testing.assert_array_equal(conf, np.rint(ref.confidence * 255).astype(np.uint8))
    color = read_image(out / "scene_color.png")
    assert color.shape == (64, 96, 3) and color.dtype == np.uint8
    lo, hi = (float(v) for v in _png_text(out / "scene_color.png")["disparity_range"].split()[:2])
    assert lo == pytest.approx(pfm.min(), abs=1e-4) and hi == pytest.approx(pfm.max(), abs=1e-4)
    assert f"colour scale {pfm.min():.2f}..{pfm.max():.2f} px" in cap.out
    assert "1 pair(s)" in cap.out


def test_fixed_colour_range(tmp_path, capsys):
    _write_pair(tmp_path / "a.png", tmp_path / "b.png")
    out = tmp_path / "out"
    assert main(["predict", str(tmp_path / "a.png"), str(tmp_path / "b.png"), "-o", str(out), *BASE,
                 "--color-range", "0", "48"]) == 0
    assert _png_text(out / "a_color.png")["disparity_range"].startswith("0.0000 48.0000 px")
    assert "colour scale 0.00..48.00 px" in capsys.readouterr().out


def test_depth_and_point_cloud_from_focal_and_baseline(tmp_path, capsys):
    _write_pair(tmp_path / "l.png", tmp_path / "r.png")
    out = tmp_path / "out"
    f, b = 120.0, 0.25
    assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(out), *BASE,
                 "--focal", str(f), "--baseline", str(b), "--ply"]) == 0
    disp = read_pfm(out / "l_disp.pfm")
    depth = read_pfm(out / "l_depth.pfm")
    ok = disp > 0
    np.testing.assert_allclose(depth[ok], f * b / disp[ok].astype(np.float64), rtol=1e-6)
    assert np.isinf(depth[~ok]).all()
    n, xyz = _ply_vertex_count(out / "l.ply")
    assert n == int(np.isfinite(depth).sum())
    # Row-major order of the finite pixels: Z of each point is the depth of its pixel.
    np.testing.assert_allclose(xyz[:, 2], depth[np.isfinite(depth)], rtol=1e-6)
    assert f"{n} points" in capsys.readouterr().out


def test_middlebury_calib_file_gives_depth_with_doffs(tmp_path):
    _write_pair(tmp_path / "im0.png", tmp_path / "im1.png")
    calib = tmp_path / "calib.txt"
    calib.write_text("cam0=[100 0 40; 0 100 30; 0 0 1]\ncam1=[100 0 45; 0 100 30; 0 0 1]\ndoffs=5\n"
                     "baseline=200\nwidth=96\nheight=64\nndisp=48\n")
    out = tmp_path / "out"
    assert main(["predict", str(tmp_path / "im0.png"), str(tmp_path / "im1.png"), "-o", str(out), *BASE,
                 "--calib", str(calib), "--ply"]) == 0
    disp = read_pfm(out / "im0_disp.pfm")
    depth = read_pfm(out / "im0_depth.pfm")
    np.testing.assert_allclose(depth, 100 * 200 / (disp.astype(np.float64) + 5), rtol=1e-6)
    n, xyz = _ply_vertex_count(out / "im0.ply")
    assert n == 64 * 96
    # Pixel (u=0, v=0): X = (0 - cx) Z / f with the file's cx = 40, cy = 30.
    z0 = depth[0, 0]
    np.testing.assert_allclose(xyz[0], [-40 * z0 / 100, -30 * z0 / 100, z0], rtol=1e-5)


def test_lr_check_marks_invalid_pixels_in_both_files(tmp_path):
    _write_pair(tmp_path / "l.png", tmp_path / "r.png", seed=3)
    out = tmp_path / "out"
    assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(out), *BASE,
                 "--lr-check"]) == 0
    ref = _reference(tmp_path / "l.png", tmp_path / "r.png", lr_check=True)
    assert not ref.valid.all()
    pfm = read_pfm(out / "l_disp.pfm")
    png = read_image(out / "l_disp.png")
    assert np.array_equal(np.isinf(pfm), ~ref.valid)
    assert np.array_equal(png == 0, ~ref.valid)
    np.testing.assert_array_equal(pfm[ref.valid], ref.disparity[ref.valid])


def test_scale_runs_the_resized_pair_and_says_so(tmp_path, capsys):
    _write_pair(tmp_path / "l.png", tmp_path / "r.png", seed=4)
    out = tmp_path / "out"
    assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(out), *BASE,
                 "--scale", "1.5"]) == 0
    assert "run at scale 1.50" in capsys.readouterr().out
    ref = _reference(tmp_path / "l.png", tmp_path / "r.png", scale=1.5)
    assert ref.scale == 1.5 and ref.disparity.shape == (64, 96)
    np.testing.assert_array_equal(read_pfm(out / "l_disp.pfm"), ref.disparity)


def test_refine_off_gives_the_network_answer_and_lr_the_refined_one(tmp_path):
    _write_pair(tmp_path / "l.png", tmp_path / "r.png", seed=6)
    for mode in ("off", "lr"):
        out = tmp_path / mode
        assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(out), *BASE,
                     "--refine", mode]) == 0
        ref = _reference(tmp_path / "l.png", tmp_path / "r.png", refine=mode)
        np.testing.assert_array_equal(read_pfm(out / "l_disp.pfm"), ref.disparity)
    assert not np.array_equal(read_pfm(tmp_path / "off" / "l_disp.pfm"), read_pfm(tmp_path / "lr" / "l_disp.pfm"))


def test_the_library_predict_demo_and_video_run_one_default_pipeline(tmp_path):
    import argparse

    import cv2

    from lightstereo.commands import demo, evaluate, predict, video

    # The options' defaults: one configuration, the library's; eval's is the network alone.
    configs = {}
    for module, argv in ((predict, ["l.png", "r.png"]), (demo, []), (video, ["in.mp4", "--sbs"]),
                         (evaluate, ["--dataset", "synthetic"])):
        parser = argparse.ArgumentParser()
        module.add_arguments(parser)
        args = parser.parse_args(argv)
        configs[module] = predict.pipeline_from_args(args, "network" if module is evaluate else "default")
    assert configs[predict] == configs[demo] == configs[video] == PipelineConfig()
    assert configs[evaluate] == PipelineConfig.preset("network") and configs[evaluate].network_only
    # --preset names the base the stage options change, on every command; --network-only is one of them.
    for module, argv in ((predict, ["l.png", "r.png"]), (demo, []), (video, ["in.mp4", "--sbs"]),
                         (evaluate, ["--dataset", "synthetic"])):
        parser = argparse.ArgumentParser()
        module.add_arguments(parser)
        base = "network" if module is evaluate else "default"
        accurate = predict.pipeline_from_args(parser.parse_args([*argv, "--preset", "accurate", "--fuse", "off"]), base)
        assert accurate == PipelineConfig.preset("accurate").replace(fuse="off")
        network = predict.pipeline_from_args(parser.parse_args([*argv, "--preset", "network"]), base)
        assert network == PipelineConfig.preset("network")
    # StereoPredictor() is what predict builds from its defaults: weights, backend, precision and pipeline.
    parser = argparse.ArgumentParser()
    predict.add_arguments(parser)
    built = predict.build_predictor(parser.parse_args(["l.png", "r.png", "--device", "cpu"]))
    library = lightstereo.StereoPredictor(device="cpu")
    assert library.pipeline == built.pipeline and library.pipeline.fuse == "planes"
    assert (library.weights, library.backend, library.config) == (built.weights, built.backend, built.config) and \
        library.backend == "auto"
    assert getattr(library._backend, "name", None) == getattr(built._backend, "name", None)
    # And the disparity it writes is the library's, to the bit: the shipped weights on Cones at half its
    # size, where each stage acts.
    assets = Path(lightstereo.__file__).parent / "assets" / "cones"
    for name in ("im0", "im1"):
        im = cv2.imread(str(assets / f"{name}.png"))
        cv2.imwrite(str(tmp_path / f"{name}.png"), cv2.resize(im, (im.shape[1] // 2, im.shape[0] // 2),
                                                               interpolation=cv2.INTER_AREA))
    left, right = tmp_path / "im0.png", tmp_path / "im1.png"
    assert main(["predict", str(left), str(right), "-o", str(tmp_path / "out"), "--device", "cpu",
                 "--backend", "torch"]) == 0
    got = read_pfm(tmp_path / "out" / "im0_disp.pfm")
    ref = lightstereo.StereoPredictor(device="cpu", backend="torch")(left, right)
    np.testing.assert_array_equal(got, ref.disparity)
    assert ref.fused > 0.0 and ref.scale != 1.0 and {"refine", "fuse"} <= set(ref.timings)


def test_fuse_takes_the_predictor_s_fused_map_and_says_how_much(tmp_path, capsys):
    _write_pair(tmp_path / "l.png", tmp_path / "r.png", seed=9)
    maps = {}
    for mode in ("off", "planes"):
        out = tmp_path / mode
        assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(out), *BASE,
                     "--fuse", mode]) == 0
        ref = _reference(tmp_path / "l.png", tmp_path / "r.png", fuse=mode)
        maps[mode] = read_pfm(out / "l_disp.pfm")
        np.testing.assert_array_equal(maps[mode], ref.disparity)
        assert (ref.fused > 0.0) is (mode != "off")  # the untrained network: SGBM wins somewhere
    assert not np.array_equal(maps["off"], maps["planes"])
    assert capsys.readouterr().out.count("% of pixels from SGBM") == 1
    # auto (the default) fuses the package's weights only (test_fuse has the predictor's side): not these.
    assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(tmp_path / "auto"),
                 *BASE]) == 0
    np.testing.assert_array_equal(read_pfm(tmp_path / "auto" / "l_disp.pfm"), maps["off"])
    for removed in ("sgbm", "seed", "hybrid", "median"):
        with pytest.raises(SystemExit) as exc:
            main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(tmp_path / "bad"),
                  "--fuse", removed])
        assert exc.value.code != 0 and not (tmp_path / "bad").exists()


def test_network_only_is_the_network_alone(tmp_path, capsys):
    _write_pair(tmp_path / "l.png", tmp_path / "r.png", seed=5)
    spelled = ["--scale", "1", "--refine", "off", "--fuse", "off", "--denoise", "off", "--rows", "off"]
    for name, flags in (("short", ["--network-only"]), ("long", spelled)):
        assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(tmp_path / name),
                     *BASE, *flags]) == 0
        assert "the network alone" in capsys.readouterr().out
    ref = _reference(tmp_path / "l.png", tmp_path / "r.png", pipeline="network")
    for name in ("short", "long"):
        np.testing.assert_array_equal(read_pfm(tmp_path / name / "l_disp.pfm"), ref.disparity)
    # --network-only is --preset network: with another preset it is one line, exit 2, nothing written.
    assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(tmp_path / "both"), *BASE,
                 "--network-only", "--preset", "accurate"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --network-only is the network preset: give it or --preset accurate, not both"]
    assert not (tmp_path / "both").exists()


def test_profile_prints_each_stage_s_milliseconds(tmp_path, capsys):
    _write_pair(tmp_path / "l.png", tmp_path / "r.png", seed=6)
    assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(tmp_path / "o"), *BASE,
                 "--profile"]) == 0
    stages = re.search(r"stages: (.*)", capsys.readouterr().out).group(1)
    names = [part.split()[0] for part in stages.split(", ")]
    assert names[:3] == ["rows", "denoise", "network"] and "refine" in names
    assert all(float(part.split()[1]) >= 0.0 for part in stages.split(", "))


def test_denoise_auto_is_the_default_and_smooths_a_noisy_plain_pair(tmp_path, capsys):
    # A plain grey wall with 2 grey levels of a sensor's noise: the left view's estimate gates it, so
    # `auto` (the default) smooths both views before the network and `off` does not.
    assert PipelineConfig().denoise == "auto"
    rng = np.random.default_rng(3)
    wall = np.linspace(70.0, 180.0, 100)[None, :].repeat(64, 0)
    views = [np.clip(np.rint(wall + 2.0 * rng.standard_normal(wall.shape)), 0, 255).astype(np.uint8)
             for _ in range(2)]
    write_image(tmp_path / "l.png", views[0][:, 4:])
    write_image(tmp_path / "r.png", views[1][:, :-4])
    l_, r_ = tmp_path / "l.png", tmp_path / "r.png"
    for mode, flags in (("auto", []), ("off", ["--denoise", "off"])):
        assert main(["predict", str(l_), str(r_), "-o", str(tmp_path / mode), *BASE, *flags]) == 0
        ref = _reference(l_, r_, denoise=mode)
        assert (ref.denoised > 1.0) is (mode == "auto")
        np.testing.assert_array_equal(read_pfm(tmp_path / mode / "l_disp.pfm"), ref.disparity)
    assert not np.array_equal(read_pfm(tmp_path / "off" / "l_disp.pfm"), read_pfm(tmp_path / "auto" / "l_disp.pfm"))
    out = capsys.readouterr().out
    assert out.count("grey levels of noise)") == 1 and re.search(r", denoised \((1\.[5-9]|2\.[0-5]) grey", out)
    # A level given: every pair is smoothed for it, as StereoPredictor(backend="torch", denoise=level) does.
    assert main(["predict", str(l_), str(r_), "-o", str(tmp_path / "level"), *BASE, "--denoise", "3"]) == 0
    level = _reference(l_, r_, denoise=3.0)
    np.testing.assert_array_equal(read_pfm(tmp_path / "level" / "l_disp.pfm"), level.disparity)
    assert ", denoised (3.0 grey levels of noise)" in capsys.readouterr().out
    for bad in ("on", "-1", "0", "100"):
        with pytest.raises(SystemExit) as exc:
            main(["predict", str(l_), str(r_), "-o", str(tmp_path / "bad"), f"--denoise={bad}"])
        assert exc.value.code == 2 and not (tmp_path / "bad").exists()
        err = capsys.readouterr().err
        last = err.strip().splitlines()[-1]
        assert "Traceback" not in err and last.startswith("lightstereo predict: error: argument --denoise")


def test_bad_refine_mode_is_one_line(pair, capsys):
    left, right, out = pair
    with pytest.raises(SystemExit) as exc:
        main(["predict", str(left), str(right), "-o", str(out), "--refine", "maybe"])
    assert exc.value.code == 2 and not out.exists()
    err = capsys.readouterr().err
    assert "--refine" in err and "Traceback" not in err


def test_weights_path_is_used_and_no_warning(tmp_path, capsys):
    torch.manual_seed(5)
    path = lightstereo.save_checkpoint(lightstereo.create_model("lightstereo_s", max_disp=MAX_DISP),
                                       tmp_path / "w.safetensors")
    _write_pair(tmp_path / "l.png", tmp_path / "r.png")
    out = tmp_path / "out"
    assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "-o", str(out), *BASE,
                 "--weights", str(path)]) == 0
    cap = capsys.readouterr()
    assert "warning" not in cap.err and "w.safetensors" in cap.out
    np.testing.assert_array_equal(read_pfm(out / "l_disp.pfm"),
                                  _reference(tmp_path / "l.png", tmp_path / "r.png", weights=path).disparity)


# ------------------------------------------------------------------------------------------- pairing

def test_directory_mode_left_right_folders(tmp_path, capsys):
    for i, name in enumerate(["000.png", "001.png", "002.jpg"]):
        (tmp_path / "left").mkdir(exist_ok=True)
        (tmp_path / "right").mkdir(exist_ok=True)
        _write_pair(tmp_path / "left" / name, tmp_path / "right" / name, seed=i)
    (tmp_path / "left" / "notes.txt").write_text("not an image, ignored")
    out = tmp_path / "out"
    assert main(["predict", str(tmp_path / "left"), str(tmp_path / "right"), "-o", str(out), *BASE]) == 0
    stdout = capsys.readouterr().out
    assert "3 pair(s)" in stdout
    assert sorted(p.name for p in out.glob("*_disp.pfm")) == ["000_disp.pfm", "001_disp.pfm", "002_disp.pfm"]
    # Each output comes from its own pair: the model loaded once gives the same as one pair at a time.
    ref = _reference(tmp_path / "left" / "001.png", tmp_path / "right" / "001.png")
    np.testing.assert_array_equal(read_pfm(out / "001_disp.pfm"), ref.disparity)


def test_directory_mode_glob_of_middlebury_scenes(tmp_path, capsys):
    for i, scene in enumerate(["Adirondack", "Motorcycle"]):
        (tmp_path / scene).mkdir()
        _write_pair(tmp_path / scene / "im0.png", tmp_path / scene / "im1.png", seed=i)
    out = tmp_path / "out"
    assert main(["predict", str(tmp_path / "*" / "im0.png"), str(tmp_path / "*" / "im1.png"), "-o", str(out),
                 *BASE]) == 0
    # Every left file is called im0: the stems would collide, so the scene folder names them.
    assert sorted(p.name for p in out.glob("*_disp.pfm")) == ["Adirondack_im0_disp.pfm", "Motorcycle_im0_disp.pfm"]
    ref = _reference(tmp_path / "Motorcycle" / "im0.png", tmp_path / "Motorcycle" / "im1.png")
    np.testing.assert_array_equal(read_pfm(out / "Motorcycle_im0_disp.pfm"), ref.disparity)


def test_match_pairs_by_name(tmp_path):
    d = tmp_path / "mixed"
    d.mkdir()
    for stem in ("a", "b"):
        _write_pair(d / f"{stem}_left.png", d / f"{stem}_right.png", h=32, w=32)
    pairs = match_pairs(str(d), str(d))  # one folder holding both views
    assert [(p.left.name, p.right.name) for p in pairs] == [("a_left.png", "a_right.png"),
                                                            ("b_left.png", "b_right.png")]
    pairs = match_pairs(str(d / "*_left.png"), str(d / "*_right.png"))
    assert [(p.left.name, p.right.name, p.stem) for p in pairs] == [("a_left.png", "a_right.png", "a_left"),
                                                                    ("b_left.png", "b_right.png", "b_left")]
    k = tmp_path / "kitti"
    (k / "image_2").mkdir(parents=True)
    (k / "image_3").mkdir()
    for stem in ("000000_10", "000001_10"):
        _write_pair(k / "image_2" / f"{stem}.png", k / "image_3" / f"{stem}.png", h=32, w=32)
    pairs = match_pairs(str(k / "image_2"), str(k / "image_3"))
    assert [(p.left.parent.name, p.right.parent.name, p.stem) for p in pairs] == [
        ("image_2", "image_3", "000000_10"), ("image_2", "image_3", "000001_10")]
    single = match_pairs(str(d / "a_left.png"), str(d / "b_right.png"))  # two files: paired as given
    assert [(p.left.name, p.right.name) for p in single] == [("a_left.png", "b_right.png")]


def test_match_pairs_refuses_an_unmatched_left(tmp_path):
    (tmp_path / "L").mkdir()
    (tmp_path / "R").mkdir()
    _write_pair(tmp_path / "L" / "x.png", tmp_path / "R" / "x.png", h=32, w=32)
    _write_pair(tmp_path / "L" / "y.png", tmp_path / "R" / "z.png", h=32, w=32)
    with pytest.raises(FileNotFoundError, match=r"no right image for 1 left image\(s\), e.g. .*y.png"):
        match_pairs(str(tmp_path / "L"), str(tmp_path / "R"))


def test_match_pairs_refuses_a_left_image_paired_with_itself(tmp_path):
    _write_pair(tmp_path / "a.png", tmp_path / "b.png", h=32, w=32)
    with pytest.raises(ValueError, match=r"a.png would pair with itself"):
        match_pairs(str(tmp_path / "a.png"), str(tmp_path))  # the folder holds the left file itself
    with pytest.raises(ValueError, match=r"a.png would pair with itself"):
        match_pairs(str(tmp_path / "a.png"), str(tmp_path / "." / "a.png"))
    assert [p.right.name for p in match_pairs(str(tmp_path / "a.png"), str(tmp_path / "b.png"))] == ["b.png"]


# ------------------------------------------------------------------------------------------ bad input

def _fails(capsys, argv: list[str], out: Path, pattern: str) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, err
    assert re.search(pattern, errors[0]), errors[0]
    assert "Traceback" not in err
    assert not out.exists() or not any(out.iterdir()), f"files left behind: {list(out.iterdir())}"
    return errors[0]


@pytest.fixture()
def pair(tmp_path) -> tuple[Path, Path, Path]:
    _write_pair(tmp_path / "l.png", tmp_path / "r.png")
    return tmp_path / "l.png", tmp_path / "r.png", tmp_path / "out"


def test_bad_missing_file(pair, capsys):
    left, right, out = pair
    _fails(capsys, ["predict", str(left.with_name("nope.png")), str(right), "-o", str(out), *BASE],
           out, r"left image not found: .*nope.png")
    _fails(capsys, ["predict", str(left), str(right.with_name("gone.png")), "-o", str(out), *BASE],
           out, r"right image not found: .*gone.png")
    _fails(capsys, ["predict", str(left.parent / "*.jpg"), str(right), "-o", str(out), *BASE],
           out, r"left glob .* matches no image file")


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root reads any file")
def test_bad_unreadable_file(pair, capsys):
    left, right, out = pair
    left.chmod(0)
    try:
        _fails(capsys, ["predict", str(left), str(right), "-o", str(out), *BASE], out, "Permission denied")
    finally:
        left.chmod(0o644)


def test_bad_not_an_image(pair, capsys):
    left, right, out = pair
    fake = left.with_name("fake.png")
    fake.write_bytes(b"this is text, not a PNG")
    _fails(capsys, ["predict", str(fake), str(right), "-o", str(out), *BASE], out, r"fake.png: not an image")
    truncated = left.with_name("truncated.png")
    truncated.write_bytes(left.read_bytes()[:3000])  # the header is intact, the pixels are not
    _fails(capsys, ["predict", str(truncated), str(right), "-o", str(out), *BASE], out,
           r"truncated.png: not an image")
    assert not out.exists()
    empty = left.parent / "empty"
    empty.mkdir()
    _fails(capsys, ["predict", str(empty), str(empty), "-o", str(out), *BASE], out, r"holds no image file")


def test_bad_sizes(pair, tmp_path, capsys):
    left, _, out = pair
    rng = np.random.default_rng(0)
    write_image(tmp_path / "wide.png", rng.integers(0, 256, (64, 100, 3), dtype=np.uint8))
    _fails(capsys, ["predict", str(left), str(tmp_path / "wide.png"), "-o", str(out), *BASE], out,
           r"differ in size: l.png is 96x64, wide.png is 100x64")
    write_image(tmp_path / "s0.png", rng.integers(0, 256, (31, 96, 3), dtype=np.uint8))
    write_image(tmp_path / "s1.png", rng.integers(0, 256, (31, 96, 3), dtype=np.uint8))
    _fails(capsys, ["predict", str(tmp_path / "s0.png"), str(tmp_path / "s1.png"), "-o", str(out), *BASE], out,
           r"image too small: .*s0.png is 96x31 .* at least 32 px")


def test_bad_model_and_weights(pair, tmp_path, capsys):
    left, right, out = pair
    args = ["predict", str(left), str(right), "-o", str(out), *BASE]
    _fails(capsys, [*args, "--model", "lightstereo_xxl"], out, r"unknown model 'lightstereo_xxl'; available: "
                                                               r"lightstereo_h, lightstereo_l")
    _fails(capsys, [*args, "--weights", "no-such-tag"], out, r"unknown weights 'no-such-tag': not a file, "
                                                             r"and not a known tag")
    _fails(capsys, [*args, "--weights", str(tmp_path / "missing.pth")], out, r"weights file not found")
    torch.manual_seed(0)
    m_file = lightstereo.save_checkpoint(lightstereo.create_model("lightstereo_m", max_disp=MAX_DISP),
                                         tmp_path / "m.safetensors")
    _fails(capsys, [*args, "--weights", str(m_file)], out, r"holds lightstereo_m .* not lightstereo_s")
    _fails(capsys, [*args, "--weights", "kitti-m"], out, r"weights tag 'kitti-m' is for lightstereo_m, "
                                                         r"not lightstereo_s")
    _fails(capsys, [*args, "--backend", "tensorrt"], out, r"unknown backend 'tensorrt'")
    _fails(capsys, [*args, "--scale", "0"], out, r"scale must lie in \[0.125, 4\] \(or be 'auto'\), got 0")
    _fails(capsys, [*args, "--scale", "twice"], out, r"scale must be a number or 'auto', got 'twice'")
    _fails(capsys, [*args, "--scale", "0.25"], out, r"at scale 0.25 the 96x64 pair becomes 24x16, below the 32 px")
    _fails(capsys, [*args[:-4], "--max-disp", "50", "--device", "cpu"], out, r"max_disp must be a positive multiple of 4")


def test_bad_hub_tag_offline_says_what_to_download(pair, capsys, monkeypatch):
    import huggingface_hub

    def offline(*a, **k):
        raise OSError("no network")

    monkeypatch.setattr(huggingface_hub, "hf_hub_download", offline)
    left, right, out = pair
    msg = _fails(capsys, ["predict", str(left), str(right), "-o", str(out), "--device", "cpu", "--weights",
                          "kitti-s"], out, r"cannot fetch weights 'kitti-s'")
    assert ("https://huggingface.co/XiandaGuo/OpenStereo/resolve/main/checkpoint/LightStereo/LightStereo-S-KITTI.ckpt"
            in msg)
    assert "--weights ./LightStereo-S-KITTI.ckpt" in msg


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_bad_cuda_without_cuda(pair, capsys):
    left, right, out = pair
    _fails(capsys, ["predict", str(left), str(right), "-o", str(out), "--max-disp", "48", "--device", "cuda"],
           out, r"CUDA is not available")


def test_bad_too_large_for_memory(pair, capsys, monkeypatch):
    import lightstereo.predict as predict_mod

    monkeypatch.setattr(predict_mod, "available_memory", lambda device: 200 * 2**20)
    left, right, out = pair
    rng = np.random.default_rng(0)
    big = left.parent / "big0.png"
    write_image(big, rng.integers(0, 256, (480, 2000, 3), dtype=np.uint8))
    write_image(left.parent / "big1.png", rng.integers(0, 256, (480, 2000, 3), dtype=np.uint8))
    msg = _fails(capsys, ["predict", str(big), str(left.parent / "big1.png"), "-o", str(out), *BASE], out,
                 r"a 2000x480 pair needs about .* GiB .* downscale both images by at least \d+\.\d+x")
    factor = float(re.search(r"at least (\d+\.\d+)x", msg).group(1))
    assert factor > 1
    assert predict_mod.estimate_peak_memory(int(480 / factor), int(2000 / factor), MAX_DISP) <= \
        200 * 2**20 * predict_mod._MEMORY_HEADROOM


def test_bad_calibration_arguments(pair, tmp_path, capsys):
    left, right, out = pair
    args = ["predict", str(left), str(right), "-o", str(out), *BASE]
    _fails(capsys, [*args, "--ply"], out, r"--ply needs a calibration")
    _fails(capsys, [*args, "--focal", "100"], out, r"--focal and --baseline go together")
    _fails(capsys, [*args, "--focal", "-1", "--baseline", "1"], out, r"must be positive")
    _fails(capsys, [*args, "--calib", str(tmp_path / "calib.txt")], out, r"calibration file not found")
    calib = tmp_path / "calib.txt"
    calib.write_text("cam0=[100 0 40; 0 100 30; 0 0 1]\ndoffs=0\nbaseline=200\nwidth=192\nheight=128\n")
    _fails(capsys, [*args, "--calib", str(calib), "--focal", "3", "--baseline", "1"], out, r"not both")
    _fails(capsys, [*args, "--calib", str(calib)], out, r"calibration is for 192x128 images but l.png is 96x64")
    calib.write_text("nonsense\n")
    _fails(capsys, [*args, "--calib", str(calib)], out, r"unrecognised calibration file")
    _fails(capsys, [*args, "--color-range", "5", "1"], out, r"needs MAX > MIN")


def test_bad_output_is_a_file(pair, capsys):
    left, right, out = pair
    out.write_text("occupied")
    rc = main(["predict", str(left), str(right), "-o", str(out), *BASE])
    err = capsys.readouterr().err
    assert rc == 2 and "error: output" in err and "is not a folder" in err
    assert out.read_text() == "occupied"


def test_default_auto_backend_matches_torch(tmp_path, capsys):
    _write_pair(tmp_path / "scene.png", tmp_path / "scene_r.png")
    out = tmp_path / "auto"
    rc = main(["predict", str(tmp_path / "scene.png"), str(tmp_path / "scene_r.png"), "-o", str(out),
               "--max-disp", str(MAX_DISP), "--device", "cpu"])
    assert rc == 0, capsys.readouterr().err
    ref = _reference(tmp_path / "scene.png", tmp_path / "scene_r.png")
    # auto is OpenVINO on a CPU (fp32 at this small range): equal to PyTorch within fp32 rounding.
    np.testing.assert_allclose(read_pfm(out / "scene_disp.pfm"), ref.disparity, atol=0.01)
