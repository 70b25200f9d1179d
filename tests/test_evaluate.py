"""``lightstereo eval`` end to end on a tiny KITTI 2015 tree with a method whose errors are known exactly."""
import base64
import hashlib
import json
import math
import textwrap
from html.parser import HTMLParser

import cv2
import numpy as np
import pytest

from lightstereo.cli import main
from lightstereo.data.io import read_kitti_disparity, read_pfm, write_kitti_disparity
from lightstereo.evaluate import PROTOCOLS, evaluate, get_protocol
from lightstereo.pipeline.sgbm import sgbm_disparity

H, W = 4, 8


def _image_hash(left: np.ndarray) -> str:
    return hashlib.sha1(np.ascontiguousarray(left).tobytes()).hexdigest()


def _kitti_scene():
    """Three images: ground truth (KITTI-encodable), non-occlusion masks and the method's prediction.

    Image 0: gt 20 in rows 1-3 (24 px, row 0 has no ground truth); row 1 holds 6 errors of 4 px and
    2 holes, rows 2-3 errors of 0.5 px; only rows 2-3 are non-occluded.
    Image 1: gt 100 everywhere (32 px): 24 errors of 0.5 px, 4 of 2.75 px, 4 of 4 px (4 < 5 % of 100:
    not D1 outliers); all non-occluded.
    Image 2: no ground truth at all.
    """
    gt0 = np.full((H, W), 20.0, np.float32)
    gt0[0] = 0
    pred0 = gt0 + 0.5
    pred0[1, :6] = gt0[1, :6] + 4.0
    pred0[1, 6:] = np.nan
    noc0 = np.zeros((H, W), bool)
    noc0[2:] = True
    gt1 = np.full((H, W), 100.0, np.float32)
    pred1 = gt1 + 0.5
    pred1[0, :4] = 102.75
    pred1[0, 4:] = 104.0
    noc1 = np.ones((H, W), bool)
    gt2 = np.zeros((H, W), np.float32)
    pred2 = np.full((H, W), 7.0, np.float32)
    return [(gt0, noc0, pred0), (gt1, noc1, pred1), (gt2, np.zeros((H, W), bool), pred2)]


FAKE_METHOD = '''
import hashlib
import numpy as np

TABLE = np.load({table!r})


def factory(max_disp=192, device=None):
    def predict(left, right):
        return TABLE[hashlib.sha1(np.ascontiguousarray(left).tobytes()).hexdigest()]
    return predict


def wrong_size(max_disp=192, device=None):
    return lambda left, right: np.zeros((left.shape[0] + 1, left.shape[1]), np.float32)
'''


def _write_kitti_tree(root, items):
    """KITTI 2015 layout: ``items`` are ``(left, right, gt, noc)``, gt 0 where unknown."""
    for i, (left, right, gt, noc) in enumerate(items):
        name = f"{i:06d}_10.png"
        for sub, img in (("image_2", left), ("image_3", right)):
            (root / "training" / sub).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / "training" / sub / name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        write_kitti_disparity(root / "training" / "disp_occ_0" / name, gt)
        write_kitti_disparity(root / "training" / "disp_noc_0" / name, np.where(noc, gt, 0))


@pytest.fixture
def kitti_tree(tmp_path, monkeypatch):
    """A KITTI 2015 tree with the scene above and an importable method ``fake_eval_method:factory``."""
    root = tmp_path / "kitti"
    rng = np.random.default_rng(0)
    items, table = [], {}
    for gt, noc, pred in _kitti_scene():
        left = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        right = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        items.append((left, right, gt, noc))
        table[_image_hash(left)] = pred
    _write_kitti_tree(root, items)
    np.savez(tmp_path / "table.npz", **table)
    mod_dir = tmp_path / "mods"
    mod_dir.mkdir()
    (mod_dir / "fake_eval_method.py").write_text(textwrap.dedent(FAKE_METHOD.format(table=str(tmp_path / "table.npz"))))
    monkeypatch.syspath_prepend(str(mod_dir))
    return root


def test_eval_end_to_end_numbers(kitti_tree, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["eval", "--dataset", "kitti2015", "--root", str(kitti_tree), "--method", "fake_eval_method:factory",
            "--json", str(out / "r.json"), "--save-preds", str(out / "preds"), "--report", str(out / "r.html"),
            "--kitti-submission", str(out / "sub"), "--no-progress"]
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    assert "protocol kitti2015" in stdout and "headline: d1" in stdout
    r = json.loads((out / "r.json").read_text())
    assert r["dataset"] == "kitti2015" and r["split"] == "train" and r["protocol"]["name"] == "kitti2015"
    assert r["headline"] == {"metric": "d1", "region": "all", "aggregation": "pooled", "value": pytest.approx(800 / 56)}
    p = r["pooled"]
    # all pixels with gt: 56 scored, 2 holes; abs errors sum 32 + 39 = 71 over 54 predictions
    assert p["n_valid"] == 56 and p["n_invalid_pred"] == 2 and p["n_images"] == 3
    assert p["epe"] == pytest.approx(71 / 54)
    assert p["rmse"] == pytest.approx(math.sqrt((100 + 100.25) / 54))
    assert p["d1"] == pytest.approx(100 * 8 / 56)
    assert p["bad0.5"] == pytest.approx(100 * 16 / 56)  # errors of exactly 0.5 are not > 0.5
    assert p["bad1"] == pytest.approx(100 * 16 / 56)
    assert p["bad2"] == pytest.approx(100 * 16 / 56)
    assert p["bad3"] == pytest.approx(100 * 12 / 56)
    assert p["bad4"] == pytest.approx(100 * 2 / 56)
    assert p["holes"] == pytest.approx(100 * 2 / 56)
    m = r["per_image_mean"]
    assert m["n_images"] == 2 and m["n_images_excluded"] == 1
    assert m["epe"] == pytest.approx((32 / 22 + 39 / 32) / 2)
    assert m["d1"] == pytest.approx((100 * 8 / 24 + 0) / 2)
    assert m["bad3"] == pytest.approx((100 * 8 / 24 + 100 * 4 / 32) / 2)
    noc = r["regions"]["noc"]["pooled"]
    assert noc["n_valid"] == 48 and noc["n_invalid_pred"] == 0
    assert noc["epe"] == pytest.approx(47 / 48)
    assert noc["d1"] == 0.0 and noc["bad3"] == pytest.approx(100 * 4 / 48)
    names = [img["name"] for img in r["images"]]
    assert names == ["000000_10", "000001_10", "000002_10"]
    assert r["images"][2]["epe"] is None and r["images"][2]["n_valid"] == 0
    assert r["images"][0]["regions"]["noc"]["epe"] == pytest.approx(0.5)

    scene = _kitti_scene()
    for i, (_, _, pred) in enumerate(scene):
        saved = read_pfm(out / "preds" / f"{i:06d}_10.pfm")
        np.testing.assert_array_equal(saved, pred)  # NaN holes kept as NaN
        disp, valid = read_kitti_disparity(out / "sub" / "disp_0" / f"{i:06d}_10.png")
        np.testing.assert_array_equal(valid, np.isfinite(pred))
        np.testing.assert_array_equal(disp[valid], pred[valid])  # multiples of 1/256 survive exactly


class _Images(HTMLParser):
    def __init__(self):
        super().__init__()
        self.srcs, self.tags = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "img":
            self.srcs.append(dict(attrs)["src"])


def test_report_is_html_with_embedded_images(kitti_tree, tmp_path):
    report = tmp_path / "r.html"
    assert main(["eval", "--dataset", "kitti2015", "--root", str(kitti_tree), "--method", "fake_eval_method:factory",
                 "--report", str(report), "--report-images", "2", "--no-progress"]) == 0
    parser = _Images()
    text = report.read_text(encoding="utf-8")
    parser.feed(text)
    parser.close()
    assert text.startswith("<!DOCTYPE html>") and "html" in parser.tags and "table" in parser.tags
    assert len(parser.srcs) == 4 * 2  # left, prediction, ground truth, error for the first two images
    prefix = "data:image/png;base64,"
    for src in parser.srcs:
        assert src.startswith(prefix)
        img = cv2.imdecode(np.frombuffer(base64.b64decode(src[len(prefix):]), np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[:2] == (H, W)


@pytest.mark.parametrize("extra, message", [
    (["--method", "sgbm", "--weights", "x.safetensors"], "do not combine"),
    (["--method", "nosuchmethod"], "unknown method"),
    (["--method", "no_such_module_xyz:f"], "cannot load method"),
    (["--method", "fake_eval_method:wrong_size"], "predictions must be at the input size"),
    (["--method", "sgbm", "--json", "out.txt"], "must end in .json"),
    (["--method", "sgbm", "--report", "out.json"], "must end in .html"),
    (["--method", "sgbm", "--max-samples", "0"], "at least 1"),
    (["--method", "sgbm", "--protocol", "nope"], "no evaluation protocol"),
    (["--method", "sgbm", "--dataset", "kitti2099"], "unknown dataset"),
    (["--method", "sgbm", "--data-option", "nokey"], "--data-option expects key=value"),
    (["--method", "sgbm", "--data-option", "a.b=1"], "plain key"),
    (["--method", "sgbm", "--data-option", "no_such_option=1"], "bad --data-option"),
    (["--method", "sgbm", "--scale", "2"], "--scale applies to the network"),
    (["--scale", "sometimes"], "--scale: scale must be a number or 'auto'"),
])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(kitti_tree, tmp_path, capsys, extra, message):
    out = tmp_path / "o.json"
    argv = ["eval", "--dataset", "kitti2015", "--root", str(kitti_tree), "--no-progress", *extra]
    if "--json" not in extra:
        argv += ["--json", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert not out.exists()


def test_data_options_reach_the_dataset(tmp_path):
    # The model card's validation scenes: size, range and seed are options of the synthetic dataset.
    out = tmp_path / "o.json"
    assert main(["eval", "--dataset", "synthetic", "--method", "sgbm", "--max-samples", "2", "--no-progress",
                 "--data-option", "height=64", "--data-option", "width=96", "--data-option", "max_disp=24",
                 "--data-option", "seed=1000003", "--data-option", "num_objects=[3, 6]",
                 "--max-disp", "32", "--save-preds", str(tmp_path / "p"), "--json", str(out)]) == 0
    from lightstereo.data.io import read_pfm

    preds = sorted((tmp_path / "p").rglob("*.pfm"))
    assert [p.stem for p in preds] == ["synthetic_1000003_000000", "synthetic_1000003_000001"]
    pred = read_pfm(preds[0])
    pred = pred[0] if isinstance(pred, tuple) else pred
    assert pred.shape == (64, 96)
    import json

    doc = json.loads(out.read_text())
    assert doc["n_images"] == 2 and doc["dataset_options"] == {
        "height": 64, "width": 96, "max_disp": 24, "seed": 1000003, "num_objects": [3, 6]}


def test_missing_root_and_submission_on_wrong_dataset(tmp_path, capsys):
    assert main(["eval", "--dataset", "kitti2015", "--root", str(tmp_path / "nowhere"), "--method", "sgbm",
                 "--json", str(tmp_path / "o.json")]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["eval", "--dataset", "eth3d", "--root", str(tmp_path), "--method", "sgbm",
                 "--kitti-submission", str(tmp_path / "sub")]) == 2
    assert "--kitti-submission is for" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists() and not (tmp_path / "sub").exists()


def test_sceneflow_protocol_excludes_gt_at_or_above_192():
    gt = np.array([[10.0, 191.5, 192.0, 250.0]], np.float32)
    sample = {"left": np.zeros((1, 4, 3), np.uint8), "right": np.zeros((1, 4, 3), np.uint8), "disp": gt,
              "valid": gt > 0, "name": "x"}
    result = evaluate([sample], lambda left, right: gt + 1.0, "sceneflow")
    s = result.summary()
    assert result.protocol is PROTOCOLS["sceneflow"] and result.protocol.aggregation == "per_image_mean"
    assert s["n_valid"] == 2 and s["epe"] == pytest.approx(1.0)
    assert get_protocol("Middlebury-2014").headline == "bad2" and get_protocol("ETH3D").regions[0] == "noc"


def test_headline_falls_back_to_all_pixels_without_occlusion_masks():
    gt = np.full((2, 2), 5.0, np.float32)
    sample = {"left": np.zeros((2, 2, 3), np.uint8), "right": np.zeros((2, 2, 3), np.uint8), "disp": gt,
              "valid": np.ones((2, 2), bool), "name": "x"}
    result = evaluate([sample], lambda left, right: gt + 2.5, "eth3d")  # ETH3D scores non-occluded pixels
    assert result.headline_region == "all" and "noc" not in result.accumulators
    assert result.headline_value == 100.0  # bad1
    assert any("instead of 'noc'" in n for n in result.notes())


def _textured_pair(shift: int, h: int = 48, w: int = 96):
    rng = np.random.default_rng(1)
    base = cv2.resize(rng.integers(0, 256, (h // 2, (w + shift) // 2, 3), dtype=np.uint8), (w + shift, h),
                      interpolation=cv2.INTER_NEAREST)
    # right view shifted so that left(x) = right(x - shift): constant disparity `shift`
    return base[:, :w].copy(), base[:, shift:shift + w].copy()


def test_sgbm_recovers_a_constant_shift_and_marks_the_left_band_as_holes():
    left, right = _textured_pair(8)
    disp = sgbm_disparity(left, right, max_disp=16)
    assert disp.dtype == np.float32 and disp.shape == left.shape[:2]
    assert np.isnan(disp[:, :16]).all()  # OpenCV leaves the first num_disparities columns without a value
    inner = disp[8:-8, 24:-8]
    assert np.isfinite(inner).mean() > 0.9
    assert np.nanmedian(inner) == pytest.approx(8.0, abs=0.1)
    padded = sgbm_disparity(left, right, max_disp=16, pad_left=True)
    band = padded[8:-8, 9:16]  # pixels with x >= shift have a true match inside the padded search range
    assert np.isfinite(band).mean() > 0.8 and np.nanmedian(band) == pytest.approx(8.0, abs=0.1)
    with pytest.raises(ValueError, match="same size"):
        sgbm_disparity(left, right[:, :-1])
    with pytest.raises(ValueError, match="odd"):
        sgbm_disparity(left, right, block_size=4)


def test_sgbm_grey_settings_are_opencvs_own_and_bad_ones_are_refused():
    # The row check's matcher (rows._sgbm): grey penalties, five directions, no speckle filter, the
    # derivatives' cap OpenCV falls back to. It is OpenCV called with those numbers, and finds the shift.
    left, right = (cv2.cvtColor(v, cv2.COLOR_RGB2GRAY) for v in _textured_pair(8))
    disp = sgbm_disparity(left, right, max_disp=20, channels=1, mode="sgbm", speckle_window_size=0,
                          pre_filter_cap=15)
    raw = cv2.StereoSGBM_create(0, 32, 5, P1=8 * 25, P2=32 * 25, disp12MaxDiff=1, uniquenessRatio=10
                                ).compute(left, right)
    assert np.array_equal(np.nan_to_num(disp, nan=-1.0), raw.astype(np.float32) / 16.0)
    assert np.nanmedian(disp[8:-8, 40:-8]) == pytest.approx(8.0, abs=0.1)
    assert not np.array_equal(disp, sgbm_disparity(left, right, max_disp=20), equal_nan=True)
    with pytest.raises(ValueError, match="mode"):
        sgbm_disparity(left, right, mode="fast")
    with pytest.raises(ValueError, match="channels"):
        sgbm_disparity(left, right, channels=0)


def test_model_path_pads_runs_and_crops_back(tmp_path):
    """The network path: a 40 x 72 pair (not multiples of 32) is predicted at its own size, and the JSON
    equals the metrics of the predictor run directly on the same pair."""
    torch = pytest.importorskip("torch")
    from lightstereo import create_model, save_checkpoint
    from lightstereo.metrics import stereo_metrics
    from lightstereo.predict import StereoPredictor

    torch.manual_seed(0)
    net = create_model("lightstereo_s", max_disp=32)
    ckpt = save_checkpoint(net, tmp_path / "s.safetensors")
    rng = np.random.default_rng(5)
    left = rng.integers(0, 256, (40, 72, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    gt = np.full((40, 72), 3.0, np.float32)
    _write_kitti_tree(tmp_path / "k", [(left, right, gt, np.ones_like(gt, bool))])
    out = tmp_path / "o"
    assert main(["eval", "--dataset", "kitti2015", "--root", str(tmp_path / "k"), "--weights", str(ckpt),
                 "--device", "cpu", "--json", str(out / "r.json"), "--save-preds", str(out / "p"),
                 "--no-progress"]) == 0
    saved = read_pfm(out / "p" / "000000_10.pfm")
    assert saved.shape == (40, 72)
    direct = StereoPredictor(net, backend="torch", pipeline="network", device="cpu")(left, right)  # eval's default
    np.testing.assert_allclose(saved, direct.disparity, atol=1e-5)
    r = json.loads((out / "r.json").read_text())
    assert r["method"].startswith("lightstereo_s")
    expected = stereo_metrics(direct.disparity, gt)
    for key in ("epe", "d1", "bad1", "rmse"):
        assert r["pooled"][key] == pytest.approx(expected[key], abs=1e-4)
    assert r["pooled"]["n_valid"] == 40 * 72
    assert main(["eval", "--dataset", "kitti2015", "--root", str(tmp_path / "k"), "--weights", str(ckpt),
                 "--max-disp", "64", "--device", "cpu", "--no-progress"]) == 2
    # --scale reaches the predictor; the method's label says so.
    assert main(["eval", "--dataset", "kitti2015", "--root", str(tmp_path / "k"), "--weights", str(ckpt),
                 "--device", "cpu", "--scale", "1.5", "--save-preds", str(out / "p15"), "--json",
                 str(out / "r15.json"), "--no-progress"]) == 0
    scaled = StereoPredictor(net, backend="torch", pipeline="network", device="cpu", scale=1.5)(left, right)
    assert scaled.scale == 1.5
    np.testing.assert_allclose(read_pfm(out / "p15" / "000000_10.pfm"), scaled.disparity, atol=1e-5)
    assert "scale 1.5" in json.loads((out / "r15.json").read_text())["method"]
    # --denoise reaches it too: a level smooths every pair for that noise.
    assert main(["eval", "--dataset", "kitti2015", "--root", str(tmp_path / "k"), "--weights", str(ckpt),
                 "--device", "cpu", "--denoise", "2", "--save-preds", str(out / "pd"), "--json",
                 str(out / "rd.json"), "--no-progress"]) == 0
    smoothed = StereoPredictor(net, backend="torch", pipeline="network", device="cpu", scale=1.0, denoise=2.0)(left, right)
    assert smoothed.denoised == 2.0
    np.testing.assert_allclose(read_pfm(out / "pd" / "000000_10.pfm"), smoothed.disparity, atol=1e-5)
    assert "denoise 2" in json.loads((out / "rd.json").read_text())["method"]


def test_eval_scores_the_network_alone_by_default_says_so_and_the_pipeline_when_asked(tmp_path, capsys):
    torch = pytest.importorskip("torch")
    from lightstereo import create_model, save_checkpoint
    from lightstereo.predict import StereoPredictor

    torch.manual_seed(1)
    net = create_model("lightstereo_s", max_disp=32)
    ckpt = save_checkpoint(net, tmp_path / "s.safetensors")
    rng = np.random.default_rng(6)
    left = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    right = np.roll(left, -3, axis=1)
    gt = np.full((64, 96), 3.0, np.float32)
    _write_kitti_tree(tmp_path / "k", [(left, right, gt, np.ones_like(gt, bool))])
    base = ["eval", "--dataset", "kitti2015", "--root", str(tmp_path / "k"), "--weights", str(ckpt), "--device",
            "cpu", "--no-progress"]
    assert main([*base, "--save-preds", str(tmp_path / "net")]) == 0
    out = capsys.readouterr().out
    assert "scoring the network alone" in out and "the benchmarks' protocol" in out
    assert main([*base, "--pipeline", "--save-preds", str(tmp_path / "pipe")]) == 0
    assert "scoring the pipeline: rows fix, denoise auto, scale auto, refine lr" in capsys.readouterr().out
    alone = StereoPredictor(net, backend="torch", pipeline="network", device="cpu")(left, right)
    piped = StereoPredictor(net, backend="torch", device="cpu")(left, right)
    np.testing.assert_allclose(read_pfm(tmp_path / "net" / "000000_10.pfm"), alone.disparity, atol=1e-5)
    np.testing.assert_allclose(read_pfm(tmp_path / "pipe" / "000000_10.pfm"), piped.disparity, atol=1e-5)
    assert not np.allclose(alone.disparity, piped.disparity, atol=1e-3)


def test_eval_pipeline_with_the_shipped_weights_by_tag_fuses_as_predict_does(tmp_path):
    out = tmp_path / "r.json"
    assert main(["eval", "--dataset", "synthetic", "--data-option", "num_samples=1", "--data-option", "height=64",
                 "--data-option", "width=96", "--data-option", "max_disp=32", "--weights", "synthetic",
                 "--pipeline", "--scale", "1", "--device", "cpu", "--no-progress", "--json", str(out)]) == 0
    assert "fuse planes" in json.loads(out.read_text())["method"]  # not off, as for an anonymous network
