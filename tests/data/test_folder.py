"""StereoFolder (your own pairs, disparity or depth) and DrivingStereo, on tiny trees the tests write."""
from __future__ import annotations

import hashlib
import json
import textwrap

import numpy as np
import pytest

from lightstereo.cli import main
from lightstereo.data import datasets as ds
from lightstereo.data import io

H, W = 6, 8
FOCAL, BASELINE = 720.0, 0.12  # pixels, metres


def rgb(rng, h=H, w=W):
    return rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)


def grid_disparity(rng, holes=0.25):
    """Disparity on the 1/256 grid (exact in a KITTI PNG), 0 where unknown."""
    d = rng.integers(1, 7 * 256, size=(H, W)).astype(np.float32) / 256
    d[rng.random((H, W)) < holes] = 0
    return d


def write_views(root, n, seed=0, left_suffix=".png", right_suffix=".jpg"):
    rng = np.random.default_rng(seed)
    for i in range(n):
        io.write_image(root / "left" / f"{i:04d}{left_suffix}", rgb(rng))
        # PNG for the right view too where the test compares pixels; JPEG elsewhere shows any format works.
        io.write_image(root / "right" / f"{i:04d}{right_suffix}", rgb(rng))


def write_disparity(path, disp, fmt, scale=256.0):
    """``disp`` (0 = unknown) in one of the formats, unknown encoded as that format's users do."""
    path = path.with_suffix(fmt)
    if fmt == ".pfm":
        io.write_pfm(path, np.where(disp > 0, disp, np.inf))
    elif fmt == ".npy":
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, np.where(disp > 0, disp, np.nan).astype(np.float32))
    else:
        io.write_image(path, np.rint(disp * scale).astype(np.uint16))
    return path


# ----------------------------------------------------------------------------------- ground truth


def test_every_disparity_format_gives_the_same_numbers(tmp_path):
    rng = np.random.default_rng(1)
    truth = [grid_disparity(rng) for _ in range(3)]
    loaded = {}
    for fmt, scale in ((".pfm", 256.0), (".npy", 256.0), (".png", 256.0), (".png", 512.0)):
        root = tmp_path / f"{fmt[1:]}{int(scale)}"
        write_views(root, 3)
        for i, d in enumerate(truth):
            write_disparity(root / "disp" / f"{i:04d}", d, fmt, scale)
        data = ds.StereoFolder(root, disp_scale=scale)
        assert [data.files(i).name for i in range(3)] == ["0000", "0001", "0002"]
        loaded[(fmt, scale)] = [data[i] for i in range(3)]
    for samples in loaded.values():
        for s, d in zip(samples, truth):
            assert s["disp"].dtype == np.float32 and s["valid"].dtype == bool
            np.testing.assert_array_equal(s["valid"], d > 0)
            np.testing.assert_array_equal(s["disp"], d)  # exact: every value is on the 1/256 grid
            assert {"left", "right", "disp", "valid", "name", "has_gt"} <= s.keys() and s["has_gt"]


def test_depth_route_equals_the_disparity_it_encodes(tmp_path):
    rng = np.random.default_rng(2)
    # Integer millimetres, so the 16-bit PNG holds the depth exactly; disparity = f * B / Z.
    depth_mm = rng.integers(900, 20000, size=(H, W))
    unknown = rng.random((H, W)) < 0.2
    disp = np.where(unknown, 0.0, FOCAL * BASELINE / (depth_mm / 1000.0)).astype(np.float32)
    ref_root = tmp_path / "disp_tree"
    write_views(ref_root, 1)
    write_disparity(ref_root / "disp" / "0000", disp, ".pfm")
    reference = ds.StereoFolder(ref_root)[0]

    depth_m = np.where(unknown, 0.0, depth_mm / 1000.0)
    variants = {
        "npy": lambda p: np.save(p.with_suffix(".npy"), np.where(unknown, np.nan, depth_m).astype(np.float32)),
        "pfm": lambda p: io.write_pfm(p.with_suffix(".pfm"), np.where(unknown, np.inf, depth_m)),
        "png": lambda p: io.write_image(p.with_suffix(".png"), np.where(unknown, 0, depth_mm).astype(np.uint16)),
    }
    for fmt, write in variants.items():
        root = tmp_path / f"depth_{fmt}"
        write_views(root, 1)
        (root / "depth").mkdir()
        write(root / "depth" / "0000")
        sample = ds.StereoFolder(root, focal=FOCAL, baseline=BASELINE)[0]
        np.testing.assert_array_equal(sample["valid"], reference["valid"])
        np.testing.assert_allclose(sample["disp"], reference["disp"], rtol=2e-6, atol=0)

    # calib.txt instead of the options: Middlebury (baseline in mm, doffs subtracted) and KITTI (metres).
    doffs = 3.5
    middlebury = (f"cam0=[{FOCAL} 0 4; 0 {FOCAL} 3; 0 0 1]\ncam1=[{FOCAL} 0 7.5; 0 {FOCAL} 3; 0 0 1]\n"
                  f"doffs={doffs}\nbaseline={BASELINE * 1000}\nwidth={W}\nheight={H}\nndisp=64\n")
    kitti = (f"P2: {FOCAL} 0 4 0 0 {FOCAL} 3 0 0 0 1 0\n"
             f"P3: {FOCAL} 0 4 {-FOCAL * BASELINE} 0 {FOCAL} 3 0 0 0 1 0\n")
    for name, text, shift in (("middlebury", middlebury, doffs), ("kitti", kitti, 0.0)):
        root = tmp_path / f"calib_{name}"
        write_views(root, 1)
        (root / "depth").mkdir()
        variants["png"](root / "depth" / "0000")
        (root / "calib.txt").write_text(text)
        sample = ds.StereoFolder(root)[0]
        expected = np.where(reference["valid"], reference["disp"] - shift, 0)
        np.testing.assert_array_equal(sample["valid"], reference["valid"] & (expected > 0))
        np.testing.assert_allclose(sample["disp"], expected, rtol=2e-6, atol=1e-5)


def test_mask_keeps_only_nonzero_pixels_and_file_list_matches_the_scan(tmp_path):
    rng = np.random.default_rng(3)
    write_views(tmp_path, 2, right_suffix=".png")
    truth = [grid_disparity(rng, holes=0.0) for _ in range(2)]
    masks = [((rng.random((H, W)) < 0.6) * rng.integers(1, 256)).astype(np.uint8) for _ in range(2)]
    for i, (d, m) in enumerate(zip(truth, masks)):
        write_disparity(tmp_path / "disp" / f"{i:04d}", d, ".png")
        io.write_image(tmp_path / "mask" / f"{i:04d}.png", m)
    scanned = ds.StereoFolder(tmp_path)
    for i in range(2):
        s = scanned[i]
        np.testing.assert_array_equal(s["valid"], masks[i] != 0)
        np.testing.assert_array_equal(s["disp"], np.where(masks[i] != 0, truth[i], 0))
    (tmp_path / "pairs.txt").write_text("# my pairs\nleft/0001.png right/0001.png disp/0001.png\n"
                                        "left/0000.png right/0000.png disp/0000.png\n")
    listed = ds.StereoFolder(tmp_path, file_list=tmp_path / "pairs.txt")
    assert [listed.files(i).name for i in range(2)] == ["left/0000", "left/0001"]
    for i in range(2):
        a, b = scanned[i], listed[i]
        for key in ("left", "right", "disp", "valid"):
            np.testing.assert_array_equal(a[key], b[key])


def test_no_ground_truth_and_nested_sequences(tmp_path):
    rng = np.random.default_rng(4)
    for seq in ("drive_a", "drive_b"):
        for i in range(2):
            io.write_image(tmp_path / "left" / seq / f"{i}.png", rgb(rng))
            io.write_image(tmp_path / "right" / seq / f"{i}.bmp", rgb(rng))
    data = ds.StereoFolder(tmp_path)
    assert [data.files(i).name for i in range(4)] == ["drive_a/0", "drive_a/1", "drive_b/0", "drive_b/1"]
    s = data[3]
    assert not s["has_gt"] and not s["valid"].any() and not s["disp"].any()


def test_val_split_is_deterministic_disjoint_and_sized(tmp_path):
    write_views(tmp_path, 10)
    train = ds.StereoFolder(tmp_path, "train", val_fraction=0.2, check_sizes=False)
    val = ds.StereoFolder(tmp_path, "val", val_fraction=0.2, check_sizes=False)
    names = lambda d: [d.files(i).name for i in range(len(d))]  # noqa: E731
    # round(0.2 x 10) = 2 held out, at positions int((k + 0.5) x 10 / 2) = 2 and 7.
    assert names(val) == ["0002", "0007"]
    assert sorted(names(train) + names(val)) == names(ds.StereoFolder(tmp_path, "all"))
    assert names(ds.StereoFolder(tmp_path, "train")) == names(ds.StereoFolder(tmp_path, "all"))
    assert names(ds.build_dataset("folder", tmp_path, "val", val_fraction=0.2)) == ["0002", "0007"]
    with pytest.raises(ValueError, match="split 'val' needs val_fraction > 0"):
        ds.StereoFolder(tmp_path, "val")
    with pytest.raises(ValueError, match="unknown split 'test'"):
        ds.StereoFolder(tmp_path, "test")
    with pytest.raises(ValueError, match=r"val_fraction must be in \[0, 1\)"):
        ds.StereoFolder(tmp_path, "train", val_fraction=1.0)


# -------------------------------------------------------------------------------------- bad trees


def sound_tree(root, n=3):
    rng = np.random.default_rng(5)
    write_views(root, n)
    for i in range(n):
        write_disparity(root / "disp" / f"{i:04d}", grid_disparity(rng), ".png")


@pytest.mark.parametrize("damage, message", [
    (lambda r: (r / "right" / "0001.jpg").unlink(), "1 left without a right image (first: {r}/left/0001.png)"),
    (lambda r: (r / "disp" / "0002.png").unlink(), "missing disparity file {r}/disp/0002.pfm"),
    (lambda r: io.write_image(r / "disp" / "0009.png", np.ones((H, W), np.uint16)),
     "1 disp file(s) without a left image (first: {r}/disp/0009.png)"),
    (lambda r: io.write_image(r / "left" / "0001.jpg", np.zeros((H, W, 3), np.uint8)),
     "two files share the stem '0001': {r}/left/0001.jpg and {r}/left/0001.png"),
    (lambda r: io.write_image(r / "disp" / "0001.png", np.ones((H, W + 1), np.uint16)),
     "{r}/disp/0001.png is 6x9 but the left image 0001.png is 6x8"),
    (lambda r: io.write_image(r / "right" / "0000.jpg", np.zeros((H - 1, W, 3), np.uint8)),
     "{r}/right/0000.jpg is 5x8 but the left image 0000.png is 6x8"),
    (lambda r: (r / "left" / "0002.png").write_bytes(b"not a png"), "{r}/left/0002.png: not an image"),
    (lambda r: (r / "disp" / "0002.png").rename(r / "disp" / "0002.npy") or (r / "disp" / "0002.npy").write_bytes(b"x"),
     "{r}/disp/0002.npy: not a readable .npy array"),
])
def test_bad_trees_are_refused_naming_the_file(tmp_path, capsys, damage, message):
    root = tmp_path / "pairs"
    sound_tree(root)
    damage(root)
    expected = message.format(r=root)
    with pytest.raises((ValueError, FileNotFoundError)) as err:
        ds.StereoFolder(root)
    assert expected in str(err.value)
    assert main(["check-data", "--dataset", "folder", "--root", str(root)]) == 2
    out = capsys.readouterr()
    assert expected in out.out and out.err.strip() == "error: 1 problem found in the folder data"


def test_bad_content_found_at_load_and_bad_options(tmp_path, capsys):
    root = tmp_path / "pairs"
    sound_tree(root)
    io.write_image(root / "disp" / "0001.png", np.ones((H, W), np.uint8))  # 8-bit: the scale is unknowable
    assert main(["check-data", "--dataset", "folder", "--root", str(root)]) == 2
    assert f"{root}/disp/0001.png: a disparity PNG must be 16-bit single-channel, got uint8" in capsys.readouterr().out
    depth_root = tmp_path / "depth_only"
    write_views(depth_root, 1)
    (depth_root / "depth").mkdir()
    np.save(depth_root / "depth" / "0000.npy", np.full((H, W), 100.0, np.float32))
    assert main(["check-data", "--dataset", "folder", "--root", str(depth_root)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: StereoFolder: depth ground truth") and f"{depth_root}/calib.txt" in err
    assert len(err.strip().splitlines()) == 1
    with pytest.raises(ValueError, match="give both focal"):
        ds.StereoFolder(depth_root, focal=FOCAL)
    with pytest.raises(ValueError, match="focal/baseline apply to depth ground truth"):
        ds.StereoFolder(root, focal=FOCAL, baseline=BASELINE)
    assert main(["check-data", "--dataset", "folder", "--root", str(depth_root), "--data-option", "focal=720",
                 "--data-option", "baseline=0.12"]) == 0
    out = capsys.readouterr().out
    assert "folder train at" in out and "disparity: 0.86 to 0.86 px" in out  # 720 px x 0.12 m / 100 m
    assert main(["check-data", "--dataset", "folder", "--root", str(root), "--data-option", "nope=1"]) == 2
    assert "bad --data-option" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------- eval


FAKE_METHOD = '''
import hashlib
import numpy as np

TABLE = np.load({table!r})


def factory(max_disp=192, device=None):
    return lambda left, right: TABLE[hashlib.sha1(np.ascontiguousarray(left).tobytes()).hexdigest()]
'''


def test_eval_on_a_folder_equals_metrics_computed_by_hand(tmp_path, monkeypatch, capsys):
    rng = np.random.default_rng(6)
    root = tmp_path / "pairs"
    table, hand = {}, []
    for i in range(3):
        left = rgb(rng)
        io.write_image(root / "left" / f"{i}.png", left)
        io.write_image(root / "right" / f"{i}.png", rgb(rng))
        gt = grid_disparity(rng, holes=0.2)
        write_disparity(root / "disp" / f"{i}", gt, ".pfm")
        mask = rng.random((H, W)) < 0.8
        io.write_image(root / "mask" / f"{i}.png", mask.astype(np.uint8) * 255)
        pred = (gt + rng.choice([-4.0, -0.25, 0.0, 1.5, 2.5, 6.0], size=(H, W))).astype(np.float32)
        table[hashlib.sha1(left.tobytes()).hexdigest()] = pred
        scored = (gt > 0) & mask
        err = np.abs(pred - gt)[scored]
        g = gt[scored]
        hand.append({"epe": err.mean(), "d1": 100 * np.mean((err > 3) & (err > 0.05 * g)),
                     "bad1": 100 * np.mean(err > 1), "bad2": 100 * np.mean(err > 2), "bad3": 100 * np.mean(err > 3),
                     "n": scored.sum(), "abs": err.sum()})
    np.savez(tmp_path / "table.npz", **table)
    (tmp_path / "fake_folder_method.py").write_text(textwrap.dedent(FAKE_METHOD.format(table=str(tmp_path / "table.npz"))))
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "r.json"
    assert main(["eval", "--dataset", "folder", "--root", str(root), "--method", "fake_folder_method:factory",
                 "--json", str(out), "--no-progress"]) == 0
    assert "protocol folder" in capsys.readouterr().out
    r = json.loads(out.read_text())
    assert r["split"] == "all" and r["n_images"] == 3
    assert r["headline"]["metric"] == "epe" and r["headline"]["aggregation"] == "per_image_mean"
    m = r["per_image_mean"]
    for key in ("epe", "d1", "bad1", "bad2", "bad3"):
        assert m[key] == pytest.approx(np.mean([h[key] for h in hand]), rel=1e-6), key
    assert r["pooled"]["n_valid"] == sum(h["n"] for h in hand)
    assert r["pooled"]["epe"] == pytest.approx(sum(h["abs"] for h in hand) / sum(h["n"] for h in hand), rel=1e-6)


# ----------------------------------------------------------------------------------- DrivingStereo


def test_drivingstereo_release_layout(tmp_path, capsys):
    rng = np.random.default_rng(7)
    seqs = {"2018-07-09-16-11-56": ["502", "602"], "2018-07-10-09-54-03": ["101"]}
    written = {}
    for split in ("train", "test"):
        for seq, frames in seqs.items():
            for t in frames:
                stem = f"{seq}_{seq[:10]}-16-12-{t}"
                io.write_image(tmp_path / f"{split}-left-image" / seq / f"{stem}.jpg", rgb(rng))
                io.write_image(tmp_path / f"{split}-right-image" / seq / f"{stem}.jpg", rgb(rng))
                d = grid_disparity(rng)
                io.write_image(tmp_path / f"{split}-disparity-map" / seq / f"{stem}.png",
                               np.rint(d * 256).astype(np.uint16))
                written[(split, stem)] = d
    for weather in ("foggy",):
        stem = "2018-10-25-07-37-26_2018-10-25-07-41-58-446"
        for view in ("left", "right"):
            io.write_image(tmp_path / weather / f"{view}-image-half-size" / f"{stem}.jpg", rgb(rng))
        d = grid_disparity(rng)
        io.write_image(tmp_path / weather / "disparity-map-half-size" / f"{stem}.png", np.rint(d * 256).astype(np.uint16))
        written[(weather, stem)] = d
    for split, n in (("train", 3), ("test", 3), ("foggy", 1)):
        data = ds.build_dataset("drivingstereo", tmp_path, split)
        assert len(data) == n
        for i in range(n):
            s = data[i]
            assert s["left"].shape == (H, W, 3)
            np.testing.assert_array_equal(s["disp"], written[(split, s["name"])])
            np.testing.assert_array_equal(s["valid"], written[(split, s["name"])] > 0)
    one = ds.DrivingStereo(tmp_path, "train", sequences=["2018-07-10-09-54-03"])
    assert [one.files(0).name] == ["2018-07-10-09-54-03_2018-07-10-16-12-101"]
    missing = tmp_path / "test-disparity-map" / "2018-07-09-16-11-56" / "2018-07-09-16-11-56_2018-07-09-16-12-602.png"
    missing.unlink()
    with pytest.raises(FileNotFoundError, match=f"missing disparity file {missing}"):
        ds.DrivingStereo(tmp_path, "test")
    assert main(["check-data", "--dataset", "drivingstereo", "--root", str(tmp_path), "--split", "test"]) == 2
    assert f"missing disparity file {missing}" in capsys.readouterr().out
    with pytest.raises(ValueError, match="unknown split 'snowy'"):
        ds.DrivingStereo(tmp_path, "snowy")
    with pytest.raises(FileNotFoundError, match="expected folder not found"):
        ds.DrivingStereo(tmp_path, "rainy")


def test_middlebury_reader_takes_the_2021_scenes(tmp_path):
    rng = np.random.default_rng(8)
    written = {}
    for scene in ("artroom1", "chess2"):
        d = (rng.random((H, W)) * 30 + 1).astype(np.float32)
        d[0, 0] = np.inf
        io.write_image(tmp_path / scene / "im0.png", rgb(rng))
        io.write_image(tmp_path / scene / "im1.png", rgb(rng))
        io.write_pfm(tmp_path / scene / "disp0.pfm", d)
        io.write_pfm(tmp_path / scene / "disp1.pfm", d + 1)
        written[scene] = d
    (tmp_path / "ambient").mkdir()  # the 2021 download's other folders hold no disp0.pfm: skipped
    data = ds.Middlebury2014(tmp_path, with_calib=False)
    assert [data.files(i).name for i in range(len(data))] == ["artroom1", "chess2"]
    s = data[1]
    np.testing.assert_array_equal(s["disp"], np.where(np.isfinite(written["chess2"]), written["chess2"], 0))
    assert not s["valid"][0, 0] and s["valid"].sum() == H * W - 1
    np.testing.assert_array_equal(s["disp_right"][1:], written["chess2"][1:] + 1)


def test_ground_truth_readers_refuse_what_they_cannot_read(tmp_path):
    np.save(tmp_path / "cube.npy", np.zeros((2, 3, 4), np.float32))
    with pytest.raises(ValueError, match=r"cube.npy: a disparity .npy must be a 2-D real array, got shape \(2, 3, 4\)"):
        io.read_disparity_map(tmp_path / "cube.npy")
    (tmp_path / "d.txt").write_text("1 2 3")
    with pytest.raises(ValueError, match=r"d.txt: unknown depth format '.txt' \(expected .pfm, .npy or 16-bit .png\)"):
        io.read_depth_map(tmp_path / "d.txt")
    with pytest.raises(FileNotFoundError, match="no such file"):
        io.read_disparity_map(tmp_path / "absent.npy")
    with pytest.raises(ValueError, match="png_scale must be > 0"):
        io.read_disparity_map(tmp_path / "cube.npy", png_scale=0)
    with pytest.raises(ValueError, match="png_scale must be > 0"):
        io.read_depth_map(tmp_path / "cube.npy", png_scale=-1)
    with pytest.raises(ValueError, match=r"focal \(0.0 px\) and baseline \(0.1 m\) must be > 0"):
        io.disparity_from_depth(np.ones((2, 2)), np.ones((2, 2), bool), 0.0, 0.1)
    # depth 2 m, f = 100 px, B = 0.1 m: 5 px; doffs 6 px pushes it below 0, so it is unknown
    d, ok = io.disparity_from_depth(np.array([[2.0, 0.0]]), np.array([[True, False]]), 100.0, 0.1)
    assert d.tolist() == [[5.0, 0.0]] and ok.tolist() == [[True, False]]
    d, ok = io.disparity_from_depth(np.array([[2.0]]), np.array([[True]]), 100.0, 0.1, doffs=6.0)
    assert d.tolist() == [[0.0]] and ok.tolist() == [[False]]


def test_option_errors(tmp_path):
    write_views(tmp_path, 1)
    with pytest.raises(ValueError, match="cannot be split into train and val"):
        ds.StereoFolder(tmp_path, "train", val_fraction=0.5)
    with pytest.raises(ValueError, match="ground_truth must be auto, disp, depth or none"):
        ds.StereoFolder(tmp_path, ground_truth="lidar")
    with pytest.raises(ValueError, match="disp_scale must be > 0"):
        ds.StereoFolder(tmp_path, disp_scale=0)
    with pytest.raises(ValueError, match="focal .* and baseline .* must be > 0"):
        ds.StereoFolder(tmp_path, ground_truth="depth", focal=-1, baseline=0.1)
    with pytest.raises(FileNotFoundError, match="expected folder not found: .*depth"):
        ds.StereoFolder(tmp_path, ground_truth="depth", focal=700, baseline=0.1)
    (tmp_path / "right" / "0000.jpg").unlink()
    (tmp_path / "left" / "0000.png").unlink()
    with pytest.raises(FileNotFoundError, match="no images in"):
        ds.StereoFolder(tmp_path)
