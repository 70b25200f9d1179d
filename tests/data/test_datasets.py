"""Benchmark datasets on tiny trees built in the benchmarks' real layouts."""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from lightstereo.data import datasets as ds
from lightstereo.data import io

H, W = 6, 8
RNG = np.random.default_rng(1234)


def rgb(h=H, w=W):
    return RNG.integers(0, 256, size=(h, w, 3), dtype=np.uint8)


def pfm_disp(h=H, w=W):
    return (RNG.random((h, w)) * 20 + 0.5).astype(np.float32)


def kitti_disp(h=H, w=W, holes=0.3):
    """Disparity on KITTI's 1/256 grid, with holes (0 = no ground truth)."""
    d = RNG.integers(1, 60 * 256, size=(h, w)).astype(np.float32) / 256
    d[RNG.random((h, w)) < holes] = 0
    return d


MIDDLEBURY_CALIB = """cam0=[1733.74 0 792.27; 0 1733.74 541.89; 0 0 1]
cam1=[1733.74 0 792.27; 0 1733.74 541.89; 0 0 1]
doffs=0
baseline=536.62
width=1920
height=1080
ndisp=170
isint=0
vmin=55
vmax=142
dyavg=0
dymax=0
"""


# --------------------------------------------------------------------------------------- SceneFlow


def make_sceneflow(root, pass_name="finalpass"):
    """Two FT3D TRAIN frames, one FT3D TEST frame, one Driving and one Monkaa frame; returns what was written."""
    written = {}
    entries = [
        ("FlyingThings3D", "TRAIN/A/0000", "0006"),
        ("FlyingThings3D", "TRAIN/A/0000", "0007"),
        ("FlyingThings3D", "TEST/B/0150", "0010"),
        ("Driving", "35mm_focallength/scene_backwards/fast", "0001"),
        ("Monkaa", "a_rain_of_stones_x2", "0000"),
    ]
    for subset, seq, frame in entries:
        item = {"left": rgb(), "right": rgb(), "disp": pfm_disp(), "disp_right": pfm_disp()}
        frames = root / subset / f"frames_{pass_name}" / seq
        io.write_image(frames / "left" / f"{frame}.png", item["left"])
        io.write_image(frames / "right" / f"{frame}.png", item["right"])
        io.write_pfm(root / subset / "disparity" / seq / "left" / f"{frame}.pfm", item["disp"])
        io.write_pfm(root / subset / "disparity" / seq / "right" / f"{frame}.pfm", item["disp_right"])
        written[f"{subset}/frames_{pass_name}/{seq}/left/{frame}"] = item
    return written


def test_sceneflow_train_and_test_splits(tmp_path):
    written = make_sceneflow(tmp_path)
    train = ds.SceneFlow(tmp_path, "train")
    assert len(train) == 4
    names = [train[i]["name"] for i in range(len(train))]
    assert set(names) == {k for k in written if "TEST" not in k}
    for i in range(len(train)):
        sample = train[i]
        ref = written[sample["name"]]
        np.testing.assert_array_equal(sample["left"], ref["left"])
        np.testing.assert_array_equal(sample["right"], ref["right"])
        np.testing.assert_array_equal(sample["disp"], ref["disp"])
        np.testing.assert_array_equal(sample["disp_right"], ref["disp_right"])
        assert sample["valid"].all() and sample["valid"].dtype == bool
        assert sample["disp"].dtype == np.float32 and sample["has_gt"] is True

    test = ds.SceneFlow(tmp_path, "test")
    assert [test[0]["name"]] == ["FlyingThings3D/frames_finalpass/TEST/B/0150/left/0010"]
    np.testing.assert_array_equal(test[0]["disp"], written[test[0]["name"]]["disp"])


def test_sceneflow_subsets_and_pass(tmp_path):
    make_sceneflow(tmp_path, pass_name="cleanpass")
    only_monkaa = ds.SceneFlow(tmp_path, subsets=("monkaa",), pass_name="cleanpass")
    assert [p.name for p in only_monkaa.pairs] == ["Monkaa/frames_cleanpass/a_rain_of_stones_x2/left/0000"]
    with pytest.raises(FileNotFoundError, match="frames_finalpass"):
        ds.SceneFlow(tmp_path, subsets=("monkaa",))
    with pytest.raises(ValueError, match="unknown subsets"):
        ds.SceneFlow(tmp_path, subsets=("sintel",))
    with pytest.raises(ValueError, match="pass_name"):
        ds.SceneFlow(tmp_path, pass_name="dirty")
    with pytest.raises(ValueError, match="unknown split 'val'"):
        ds.SceneFlow(tmp_path, split="val")


def test_sceneflow_missing_subset_folder_names_it(tmp_path):
    make_sceneflow(tmp_path)
    (tmp_path / "Driving").rename(tmp_path / "elsewhere")
    with pytest.raises(FileNotFoundError, match="Driving"):
        ds.SceneFlow(tmp_path)


def test_sceneflow_missing_disparity_names_the_file(tmp_path):
    make_sceneflow(tmp_path)
    missing = tmp_path / "Monkaa/disparity/a_rain_of_stones_x2/left/0000.pfm"
    missing.unlink()
    with pytest.raises(FileNotFoundError, match=f"missing disparity file {missing}"):
        ds.SceneFlow(tmp_path)
    lenient = ds.SceneFlow(tmp_path, strict=False)
    assert len(lenient) == 3 and len(lenient.problems) == 1
    assert str(missing) in str(lenient.problems[0])


def test_sceneflow_right_disparity_is_optional(tmp_path):
    make_sceneflow(tmp_path)
    (tmp_path / "Monkaa/disparity/a_rain_of_stones_x2/right/0000.pfm").unlink()
    sample = ds.SceneFlow(tmp_path, subsets=("monkaa",))[0]
    assert "disp_right" not in sample


def test_sceneflow_left_right_count_mismatch_says_which(tmp_path):
    make_sceneflow(tmp_path)
    extra = tmp_path / "FlyingThings3D/frames_finalpass/TRAIN/A/0000/left/0008.png"
    io.write_image(extra, rgb())
    with pytest.raises(ValueError, match=r"3 left images in .*TRAIN but 2 right images .*1 left without a right "
                                         r"image \(first: .*0008\.png\)"):
        ds.SceneFlow(tmp_path, subsets=("flyingthings3d",))


def test_sceneflow_file_list(tmp_path):
    written = make_sceneflow(tmp_path)
    key = "Driving/frames_finalpass/35mm_focallength/scene_backwards/fast/left/0001"
    rel = "Driving/frames_finalpass/35mm_focallength/scene_backwards/fast"
    listing = tmp_path / "list.txt"
    listing.write_text(f"# authors' format\n{rel}/left/0001.png {rel}/right/0001.png "
                       f"Driving/disparity/35mm_focallength/scene_backwards/fast/left/0001.pfm\n\n")
    data = ds.SceneFlow(tmp_path, file_list=listing)
    assert len(data) == 1
    sample = data[0]
    assert sample["name"] == key
    np.testing.assert_array_equal(sample["disp"], written[key]["disp"])
    np.testing.assert_array_equal(sample["disp_right"], written[key]["disp_right"])


def test_file_list_errors(tmp_path):
    make_sceneflow(tmp_path)
    with pytest.raises(FileNotFoundError, match="file list not found"):
        ds.SceneFlow(tmp_path, file_list=tmp_path / "nope.txt")
    bad = tmp_path / "bad.txt"
    bad.write_text("only_one_path.png\n")
    with pytest.raises(ValueError, match="line 1 needs 'left right \\[disp\\]'"):
        ds.SceneFlow(tmp_path, file_list=bad)
    bad.write_text("# nothing\n")
    with pytest.raises(ValueError, match="no entries"):
        ds.SceneFlow(tmp_path, file_list=bad)
    bad.write_text("a.png b.png c.pfm\n")
    with pytest.raises(FileNotFoundError, match="missing left image file"):
        ds.SceneFlow(tmp_path, file_list=bad)


# ------------------------------------------------------------------------------------------- KITTI

KITTI_LAYOUTS = {
    ds.KITTI2012: ("colored_0", "colored_1", "disp_occ", "disp_noc", "calib"),
    ds.KITTI2015: ("image_2", "image_3", "disp_occ_0", "disp_noc_0", "calib_cam_to_cam"),
}

KITTI_CALIB = ("P2: 7.215377e+02 0 6.095593e+02 4.485728e+01 "
               "0 7.215377e+02 1.728540e+02 2.163791e-01 0 0 1 2.745884e-03\n"
               "P3: 7.215377e+02 0 6.095593e+02 -3.395242e+02 "
               "0 7.215377e+02 1.728540e+02 2.199936e+00 0 0 1 2.729905e-03\n")


def make_kitti(root, cls, n=2):
    left_dir, right_dir, occ_dir, noc_dir, calib_dir = KITTI_LAYOUTS[cls]
    written = {}
    for i in range(n):
        name = f"{i:06d}_10"
        occ = kitti_disp()
        noc = occ.copy()
        noc[RNG.random((H, W)) < 0.3] = 0  # noc is a subset of occ
        item = {"left": rgb(), "right": rgb(), "disp": occ, "noc": noc}
        io.write_image(root / "training" / left_dir / f"{name}.png", item["left"])
        io.write_image(root / "training" / right_dir / f"{name}.png", item["right"])
        # Frame 11 (the next time step) has no ground truth and must be ignored.
        io.write_image(root / "training" / left_dir / f"{i:06d}_11.png", rgb())
        io.write_kitti_disparity(root / "training" / occ_dir / f"{name}.png", occ)
        io.write_kitti_disparity(root / "training" / noc_dir / f"{name}.png", noc)
        written[name] = item
    (root / "training" / calib_dir).mkdir()
    (root / "training" / calib_dir / "000000.txt").write_text(KITTI_CALIB)
    test_left = rgb(5, 7)
    io.write_image(root / "testing" / left_dir / "000000_10.png", test_left)
    io.write_image(root / "testing" / right_dir / "000000_10.png", rgb(5, 7))
    written["test"] = test_left
    return written


@pytest.mark.parametrize("cls", [ds.KITTI2012, ds.KITTI2015])
def test_kitti_training_samples(tmp_path, cls):
    written = make_kitti(tmp_path, cls)
    data = cls(tmp_path, "train")
    assert len(data) == 2
    for i in range(2):
        sample = data[i]
        ref = written[sample["name"]]
        np.testing.assert_array_equal(sample["left"], ref["left"])
        np.testing.assert_array_equal(sample["right"], ref["right"])
        np.testing.assert_array_equal(sample["disp"], ref["disp"])
        np.testing.assert_array_equal(sample["valid"], ref["disp"] > 0)
        np.testing.assert_array_equal(sample["nonocc"], ref["noc"] > 0)
        assert sample["has_gt"] is True and "calib" not in sample

    noc = cls(tmp_path, "train", use_noc=True)
    sample = noc[1]
    np.testing.assert_array_equal(sample["disp"], written[sample["name"]]["noc"])
    np.testing.assert_array_equal(sample["valid"], written[sample["name"]]["noc"] > 0)
    assert cls(tmp_path, nonocc=True)[1]["valid"].sum() == sample["valid"].sum()

    with_calib = cls(tmp_path, with_calib=True)
    assert with_calib[0]["calib"].baseline == pytest.approx((44.85728 + 339.5242) / 721.5377)
    assert "calib" not in with_calib[1]  # no calib file for 000001


@pytest.mark.parametrize("cls", [ds.KITTI2012, ds.KITTI2015])
def test_kitti_test_split_has_no_ground_truth(tmp_path, cls):
    written = make_kitti(tmp_path, cls)
    sample = cls(tmp_path, "test")[0]
    np.testing.assert_array_equal(sample["left"], written["test"])
    assert sample["has_gt"] is False
    assert sample["disp"].shape == (5, 7) and sample["disp"].dtype == np.float32 and not sample["disp"].any()
    assert sample["valid"].shape == (5, 7) and not sample["valid"].any()


def test_kitti_missing_disparity_names_the_file(tmp_path):
    make_kitti(tmp_path, ds.KITTI2015)
    missing = tmp_path / "training/disp_occ_0/000001_10.png"
    missing.unlink()
    with pytest.raises(FileNotFoundError, match=f"KITTI2015 000001_10: missing disparity file {missing}"):
        ds.KITTI2015(tmp_path)


def test_kitti_missing_noc_only_matters_with_use_noc(tmp_path):
    make_kitti(tmp_path, ds.KITTI2012)
    missing = tmp_path / "training/disp_noc/000000_10.png"
    missing.unlink()
    assert "nonocc" not in ds.KITTI2012(tmp_path)[0]
    with pytest.raises(FileNotFoundError, match=f"missing non-occluded disparity file {missing}"):
        ds.KITTI2012(tmp_path, use_noc=True)


def test_kitti_left_right_mismatch_says_which(tmp_path):
    make_kitti(tmp_path, ds.KITTI2015)
    io.write_image(tmp_path / "training/image_3/000007_10.png", rgb())
    with pytest.raises(ValueError, match=r"2 left images in .*image_2 but 3 right images in .*image_3: "
                                         r"1 right without a left image \(first: .*000007_10\.png\)"):
        ds.KITTI2015(tmp_path)


def test_kitti_official_zip_folder_and_file_list(tmp_path):
    written = make_kitti(tmp_path / "data_scene_flow", ds.KITTI2015)
    assert len(ds.KITTI2015(tmp_path)) == 2
    listing = tmp_path / "kitti15_val.txt"
    listing.write_text("training/image_2/000001_10.png training/image_3/000001_10.png "
                       "training/disp_occ_0/000001_10.png\n")
    data = ds.KITTI2015(tmp_path / "data_scene_flow", file_list=listing, use_noc=True)
    assert len(data) == 1
    np.testing.assert_array_equal(data[0]["disp"], written["000001_10"]["noc"])


def test_kitti_missing_training_folder(tmp_path):
    (tmp_path / "training").mkdir()
    with pytest.raises(FileNotFoundError, match="expected folder not found: .*training/image_2"):
        ds.KITTI2015(tmp_path)
    with pytest.raises(FileNotFoundError, match="expected folder not found: .*testing"):
        ds.KITTI2015(tmp_path, "test")


def test_default_collate_batches_kitti_samples(tmp_path):
    import torch

    make_kitti(tmp_path, ds.KITTI2015)
    batch = next(iter(torch.utils.data.DataLoader(ds.KITTI2015(tmp_path), batch_size=2)))
    assert batch["left"].shape == (2, H, W, 3) and batch["disp"].dtype == torch.float32
    assert batch["name"] == ["000000_10", "000001_10"]


# -------------------------------------------------------------------------------------- Middlebury


def make_middeval3(root, res="Q"):
    disp = pfm_disp()
    disp[0, :3] = np.inf  # unknown ground truth
    mask = np.full((H, W), 255, np.uint8)
    mask[0, :3] = 0
    mask[3, 2:5] = 128  # occluded in the right view
    item = {"left": rgb(), "right": rgb(), "disp": disp, "mask": mask}
    scene = root / f"training{res}" / "Adirondack"
    io.write_image(scene / "im0.png", item["left"])
    io.write_image(scene / "im1.png", item["right"])
    io.write_pfm(scene / "disp0GT.pfm", disp)
    io.write_image(scene / "mask0nocc.png", mask)
    (scene / "calib.txt").write_text(MIDDLEBURY_CALIB)
    test_scene = root / f"test{res}" / "Australia"
    io.write_image(test_scene / "im0.png", rgb())
    io.write_image(test_scene / "im1.png", rgb())
    (test_scene / "calib.txt").write_text(MIDDLEBURY_CALIB)
    return item


def test_middeval3_sample(tmp_path):
    ref = make_middeval3(tmp_path / "MiddEval3")
    data = ds.Middlebury2014(tmp_path)  # also found one level down, as the zip unpacks
    assert len(data) == 1
    sample = data[0]
    assert sample["name"] == "Adirondack"
    np.testing.assert_array_equal(sample["left"], ref["left"])
    np.testing.assert_array_equal(sample["right"], ref["right"])
    finite = np.isfinite(ref["disp"])
    np.testing.assert_array_equal(sample["disp"], np.where(finite, ref["disp"], 0))
    np.testing.assert_array_equal(sample["valid"], finite)
    np.testing.assert_array_equal(sample["nonocc"], ref["mask"] == 255)
    assert sample["calib"] == io.Calibration(focal_px=1733.74, baseline=536.62, doffs=0.0, cx=792.27, cy=541.89,
                                             width=1920, height=1080, ndisp=170)

    nonocc = ds.Middlebury2014(tmp_path, nonocc=True, with_calib=False)[0]
    np.testing.assert_array_equal(nonocc["valid"], finite & (ref["mask"] == 255))
    assert nonocc["valid"].sum() == H * W - 3 - 3 and "calib" not in nonocc

    test = ds.Middlebury2014(tmp_path, "test")[0]
    assert test["name"] == "Australia" and test["has_gt"] is False and not test["valid"].any()
    assert test["calib"].ndisp == 170


def test_middeval3_other_resolution_missing(tmp_path):
    make_middeval3(tmp_path)
    with pytest.raises(FileNotFoundError, match="trainingH"):
        ds.Middlebury2014(tmp_path, resolution="H")
    with pytest.raises(ValueError, match="resolution must be"):
        ds.Middlebury2014(tmp_path, resolution="X")


def test_middeval3_missing_ground_truth_names_it(tmp_path):
    make_middeval3(tmp_path)
    (tmp_path / "trainingQ/Adirondack/disp0GT.pfm").unlink()
    with pytest.raises(FileNotFoundError, match="missing disparity file .*trainingQ/Adirondack/disp0GT.pfm"):
        ds.Middlebury2014(tmp_path)


def test_middeval3_nonocc_needs_the_mask(tmp_path):
    make_middeval3(tmp_path)
    (tmp_path / "trainingQ/Adirondack/mask0nocc.png").unlink()
    assert "nonocc" not in ds.Middlebury2014(tmp_path)[0]
    with pytest.raises(FileNotFoundError, match="missing occlusion mask file .*mask0nocc.png"):
        ds.Middlebury2014(tmp_path, nonocc=True)


def test_middlebury_full_2014_layout(tmp_path):
    refs = {}
    for scene in ("Jadeplant-perfect", "Motorcycle-perfect"):
        item = {"left": rgb(), "right": rgb(), "disp": pfm_disp(), "disp_right": pfm_disp()}
        item["disp"][2, 2] = np.inf
        io.write_image(tmp_path / scene / "im0.png", item["left"])
        io.write_image(tmp_path / scene / "im1.png", item["right"])
        io.write_pfm(tmp_path / scene / "disp0.pfm", item["disp"])
        io.write_pfm(tmp_path / scene / "disp1.pfm", item["disp_right"])
        (tmp_path / scene / "calib.txt").write_text(MIDDLEBURY_CALIB)
        refs[scene] = item
    (tmp_path / "Jadeplant-imperfect").mkdir()  # other rectification: not taken
    data = ds.Middlebury2014(tmp_path)
    assert [p.name for p in data.pairs] == ["Jadeplant-perfect", "Motorcycle-perfect"]
    sample = data[1]
    ref = refs["Motorcycle-perfect"]
    np.testing.assert_array_equal(sample["left"], ref["left"])
    np.testing.assert_array_equal(sample["disp_right"], ref["disp_right"])
    assert not data[0]["valid"][2, 2] and data[0]["disp"][2, 2] == 0
    with pytest.raises(ValueError, match="no test split"):
        ds.Middlebury2014(tmp_path, "test")


def test_middlebury_nothing_there(tmp_path):
    with pytest.raises(FileNotFoundError, match="neither .*trainingQ .*-perfect"):
        ds.Middlebury2014(tmp_path)
    with pytest.raises(FileNotFoundError, match="Middlebury2014 root not found"):
        ds.Middlebury2014(tmp_path / "absent")


# ------------------------------------------------------------------------------------------- ETH3D


def make_eth3d(root):
    grey_left = RNG.integers(0, 256, size=(H, W), dtype=np.uint8)
    grey_right = RNG.integers(0, 256, size=(H, W), dtype=np.uint8)
    disp = pfm_disp()
    disp[5, 5] = np.inf
    mask = np.full((H, W), 255, np.uint8)
    mask[1, 1] = 128
    scene = root / "two_view_training" / "delivery_area_1l"
    io.write_image(scene / "im0.png", grey_left)
    io.write_image(scene / "im1.png", grey_right)
    (scene / "calib.txt").write_text(MIDDLEBURY_CALIB)
    gt = root / "two_view_training_gt" / "delivery_area_1l"
    io.write_pfm(gt / "disp0GT.pfm", disp)
    io.write_image(gt / "mask0nocc.png", mask)
    io.write_image(root / "two_view_test" / "lakeside_1l" / "im0.png", grey_left)
    io.write_image(root / "two_view_test" / "lakeside_1l" / "im1.png", grey_right)
    return {"left": grey_left, "right": grey_right, "disp": disp, "mask": mask}


def test_eth3d_sample_expands_grey(tmp_path):
    ref = make_eth3d(tmp_path)
    sample = ds.ETH3D(tmp_path)[0]
    assert sample["name"] == "delivery_area_1l"
    assert sample["left"].shape == (H, W, 3)
    for c in range(3):
        np.testing.assert_array_equal(sample["left"][:, :, c], ref["left"])
        np.testing.assert_array_equal(sample["right"][:, :, c], ref["right"])
    finite = np.isfinite(ref["disp"])
    np.testing.assert_array_equal(sample["disp"], np.where(finite, ref["disp"], 0))
    np.testing.assert_array_equal(sample["valid"], finite)
    assert sample["calib"].baseline == 536.62
    nonocc = ds.ETH3D(tmp_path, nonocc=True)[0]
    assert not nonocc["valid"][1, 1] and not nonocc["valid"][5, 5] and nonocc["valid"].sum() == H * W - 2
    test = ds.ETH3D(tmp_path, "test")[0]
    assert test["has_gt"] is False and "calib" not in test  # no calib.txt written for the test scene


def test_eth3d_missing_gt_names_it(tmp_path):
    make_eth3d(tmp_path)
    (tmp_path / "two_view_training_gt/delivery_area_1l/disp0GT.pfm").unlink()
    with pytest.raises(FileNotFoundError, match="ETH3D delivery_area_1l: missing disparity file .*disp0GT.pfm"):
        ds.ETH3D(tmp_path)
    shutil.rmtree(tmp_path / "two_view_training_gt")
    with pytest.raises(FileNotFoundError, match="expected folder not found: .*two_view_training_gt"):
        ds.ETH3D(tmp_path)


# ----------------------------------------------------------------------------------- loading checks


def test_size_mismatch_is_reported_at_load(tmp_path):
    make_eth3d(tmp_path)
    io.write_pfm(tmp_path / "two_view_training_gt/delivery_area_1l/disp0GT.pfm", np.ones((H, W + 1), np.float32))
    data = ds.ETH3D(tmp_path)
    with pytest.raises(ValueError, match=f"disp0GT.pfm is {H}x{W + 1} but the images are {H}x{W}"):
        data[0]
    io.write_image(tmp_path / "two_view_training/delivery_area_1l/im1.png", np.zeros((H + 1, W), np.uint8))
    with pytest.raises(ValueError, match=f"left image is {H}x{W} but right image is {H + 1}x{W}"):
        data[0]


def test_sixteen_bit_and_rgba_images_become_rgb8(tmp_path):
    make_eth3d(tmp_path)
    left16 = RNG.integers(0, 65536, size=(H, W, 3), dtype=np.uint16)
    rgba = RNG.integers(0, 256, size=(H, W, 4), dtype=np.uint8)
    io.write_image(tmp_path / "two_view_training/delivery_area_1l/im0.png", left16)
    io.write_image(tmp_path / "two_view_training/delivery_area_1l/im1.png", rgba)
    sample = ds.ETH3D(tmp_path)[0]
    np.testing.assert_array_equal(sample["left"], np.round(left16 / 257).astype(np.uint8))
    np.testing.assert_array_equal(sample["right"], rgba[:, :, :3])


def test_transform_indexing_and_repr(tmp_path):
    make_kitti(tmp_path, ds.KITTI2012)
    seen = []

    def transform(sample):
        seen.append(sample["name"])
        return {**sample, "left": sample["left"][:2]}

    data = ds.KITTI2012(tmp_path, transform=transform)
    assert data[-1]["left"].shape == (2, W, 3) and seen == ["000001_10"]
    assert data.load(0)["left"].shape == (H, W, 3) and seen == ["000001_10"]  # load skips the transform
    with pytest.raises(IndexError, match="out of range"):
        data[2]
    assert repr(data) == f"KITTI2012(root={str(tmp_path)!r}, split='train', 2 pairs)"


# ------------------------------------------------------------------------------------------ factory


def test_build_dataset(tmp_path):
    make_kitti(tmp_path, ds.KITTI2015)
    data = ds.build_dataset("KITTI2015", tmp_path, "train", use_noc=True)
    assert isinstance(data, ds.KITTI2015) and data.nonocc and len(data) == 2
    assert set(ds.DATASET_NAMES) == {"sceneflow", "kitti2012", "kitti2015", "middlebury2014", "eth3d", "drivingstereo",
                                     "folder", "synthetic"}
    with pytest.raises(ValueError, match="unknown dataset 'sintel'"):
        ds.build_dataset("sintel", tmp_path)
    with pytest.raises(ValueError, match="needs a root folder"):
        ds.build_dataset("eth3d", None)


def test_build_dataset_synthetic_ignores_root_and_seeds_by_split():
    from lightstereo.data.synthetic import SyntheticStereo

    train = ds.build_dataset("synthetic", "/does/not/exist", "train", num_samples=3, height=16, width=24, max_disp=8)
    test = ds.build_dataset("synthetic", None, "test", num_samples=3, height=16, width=24, max_disp=8)
    assert isinstance(train, SyntheticStereo) and len(train) == 3
    assert (train.seed, test.seed) == (0, 1)
    assert ds.build_dataset("synthetic", None, "test", num_samples=1, height=16, width=24, max_disp=8,
                            seed=7).seed == 7


def test_stereo_collate_batches_arrays_and_keeps_calibration_as_a_list(tmp_path):
    import torch
    from torch.utils.data import DataLoader, default_collate

    make_middeval3(tmp_path)
    data = ds.Middlebury2014(tmp_path)
    assert "calib" in data[0]
    with pytest.raises(TypeError):  # why stereo_collate exists
        default_collate([data[0], data[0]])
    batch = next(iter(DataLoader(data, batch_size=2, sampler=[0, 0], collate_fn=ds.stereo_collate)))
    assert isinstance(batch["left"], torch.Tensor) and batch["left"].shape == (2, H, W, 3)
    torch.testing.assert_close(batch["disp"][1], torch.from_numpy(data[0]["disp"]))
    assert batch["valid"].dtype == torch.bool
    assert batch["calib"] == [data[0]["calib"]] * 2
    assert batch["name"] == [data[0]["name"]] * 2
    # Arrays of different sizes (un-cropped benchmark images) stay a list instead of failing.
    odd = ds.stereo_collate([{"disp": np.zeros((2, 3))}, {"disp": np.zeros((4, 3))}])
    assert [d.shape for d in odd["disp"]] == [(2, 3), (4, 3)]
    with pytest.raises(ValueError, match="different keys"):
        ds.stereo_collate([{"a": 1}, {"b": 1}])
