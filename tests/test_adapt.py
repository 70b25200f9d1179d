"""lightstereo adapt: the label rule, the label cache, the held-out split, the command end to end, resuming."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

import lightstereo
from lightstereo.adapt import (LABEL_MIN_CONFIDENCE, WorkFolder, confident_labels, label_pair, label_pairs,
                               label_predictor, run_folder)
from lightstereo.cli import main as cli_main
from lightstereo.data.io import read_pfm, write_image
from lightstereo.data.synthetic import SyntheticStereo
from lightstereo.predict import StereoResult


def write_pairs(root: Path, count: int, height: int = 64, width: int = 128, seed: int = 6300095) -> Path:
    """``count`` synthetic pairs as root/left/NNN.png and root/right/NNN.png."""
    data = SyntheticStereo(count, height, width, max_disp=24, seed=seed)
    for i in range(count):
        s = data[i]
        write_image(root / "left" / f"{i:03d}.png", s["left"])
        write_image(root / "right" / f"{i:03d}.png", s["right"])
    return root


class CountingLabeller:
    """The real labeller, counting the pairs it labels (two calls each: the pair and its mirror)."""

    def __init__(self, **kwargs) -> None:
        self.predictor = label_predictor(backend="torch", **kwargs)
        self.calls = 0

    def __getattr__(self, name):
        return getattr(self.predictor, name)

    def __call__(self, left, right):
        self.calls += 0.5
        return self.predictor(left, right)


def frames(root: Path, names=None):
    from lightstereo.data.io import read_image

    for f in sorted((root / "left").glob("*.png")):
        if names is None or f.stem in names:
            yield f.stem, read_image(f), read_image(root / "right" / f.name)


# --------------------------------------------------------------------------------------------- the rule

def test_a_label_keeps_the_pixels_where_the_pipeline_agrees_with_its_mirror_and_is_confident():
    # Left disparities 2 everywhere; the mirror's answer (flipped back: the right view's) is 2 but at the
    # right-view column 3 - 2 = 1, where it says 5: pixel 3 fails the check. Pixels 0 and 1 match outside
    # the right view (x - d < 0) and fail it too. Pixel 4 is sure, pixel 2 too unsure.
    disparity = np.full((1, 6), 2.0, np.float32)
    confidence = np.array([[0.9, 0.9, 0.69, 0.95, LABEL_MIN_CONFIDENCE, 0.9]], np.float32)
    right_view = np.array([[2.0, 5.0, 2.0, 2.0, 2.0, 2.0]], np.float32)
    everywhere = np.ones((1, 6), bool)
    result = StereoResult(disparity=disparity, confidence=confidence, valid=everywhere,
                          left=np.zeros((1, 6, 3), np.uint8))
    mirrored = StereoResult(disparity=right_view[:, ::-1].copy(), confidence=np.ones_like(disparity),
                            valid=everywhere, left=np.zeros((1, 6, 3), np.uint8))
    label = confident_labels(result, mirrored)
    assert label.tolist() == [[0.0, 0.0, 0.0, 0.0, 2.0, 2.0]] and label.dtype == np.float32


def test_labelled_pixels_are_more_often_right_than_the_pipeline_s_whole_answer():
    sample = SyntheticStereo(1, 64, 128, max_disp=24, seed=6300096)[0]
    predictor = label_predictor(backend="torch")
    result = predictor(sample["left"], sample["right"])
    label = label_pair(predictor, sample["left"], sample["right"])
    kept = label > 0
    assert np.array_equal(label[kept], result.disparity[kept])
    assert not kept[result.confidence < LABEL_MIN_CONFIDENCE].any()
    gt, has = sample["disp"], sample["valid"]
    wrong = np.abs(result.disparity - gt) > 3
    assert 0.2 < kept.mean() < 1.0
    assert wrong[kept & has].mean() <= wrong[has].mean()


# -------------------------------------------------------------------------------------------- the cache

def test_labels_are_cached_and_redone_only_for_changed_pairs_or_another_labeller(tmp_path, monkeypatch):
    root = write_pairs(tmp_path / "rec", 3)
    work = WorkFolder(tmp_path / "work")
    labeller = CountingLabeller()
    first = label_pairs(frames(root), work, labeller)
    assert (first.labelled, first.reused, labeller.calls) == (3, 0, 3)
    label = read_pfm(work.files("001")[2])
    assert label.shape == (64, 128) and 0.2 < (label > 0).mean() <= 1.0
    again = label_pairs(frames(root), WorkFolder(tmp_path / "work"), labeller)  # a new process reads the manifest
    assert (again.labelled, again.reused, labeller.calls) == (0, 3, 3)
    assert again.shares == pytest.approx(first.shares, abs=1e-4)
    # One pair re-recorded, one dropped: only the new one is labelled, the dropped one leaves the folder.
    write_image(root / "left" / "001.png", SyntheticStereo(1, 64, 128, max_disp=24, seed=6300097)[0]["left"])
    (root / "left" / "002.png").unlink()
    (root / "right" / "002.png").unlink()
    changed = label_pairs(frames(root), work, labeller)
    assert (changed.labelled, changed.reused, changed.removed, labeller.calls) == (1, 1, 1, 4)
    assert not any(p.exists() for p in work.files("002"))
    assert sorted(json.loads(work.manifest_path.read_text())["pairs"]) == ["000", "001"]
    # Another rule (as other weights, another backend or another version of the package) labels
    # differently: everything again.
    monkeypatch.setattr(lightstereo.adapt, "LABEL_MIN_CONFIDENCE", 0.8)
    assert label_pairs(frames(root), work, labeller).labelled == 2 and labeller.calls == 6


def test_a_stop_between_pairs_keeps_the_labels_written(tmp_path):
    root = write_pairs(tmp_path / "rec", 3)
    work = WorkFolder(tmp_path / "work")
    labeller = CountingLabeller()
    summary = label_pairs(frames(root), work, labeller, should_stop=lambda: labeller.calls >= 1)
    assert summary.stopped and summary.labelled == 1 and summary.removed == 0
    rest = label_pairs(frames(root), work, labeller)
    assert (rest.labelled, rest.reused) == (2, 1)


def test_the_held_out_pairs_are_spread_by_name_whatever_the_order(tmp_path):
    from lightstereo.data.benchmarks.stereo_folder import StereoFolder

    root = write_pairs(tmp_path / "rec", 10, 32, 64)
    work = WorkFolder(tmp_path / "work")
    fake = StereoResult(disparity=np.full((32, 64), 4.0, np.float32), confidence=np.ones((32, 64), np.float32),
                        valid=np.ones((32, 64), bool), left=np.zeros((32, 64, 3), np.uint8))

    class Fake(CountingLabeller):  # the real labeller's identity, a constant answer (the split is the point)
        def __call__(self, left, right):
            return fake

    label_pairs(list(frames(root))[::-1], work, Fake())  # labelled in reverse order
    held = [s["name"] for s in StereoFolder(work.pairs, split="val", val_fraction=0.2)]
    assert held == ["002", "007"]  # int((k + 0.5) * 10 / 2) for k = 0, 1 of the sorted names
    train = {s["name"] for s in StereoFolder(work.pairs, split="train", val_fraction=0.2)}
    assert train == {f"{i:03d}" for i in range(10)} - set(held)


# ------------------------------------------------------------------------------------------ the command

def adapt(tmp_path: Path, *extra: str) -> list[str]:
    return ["adapt", str(tmp_path / "rec" / "left"), str(tmp_path / "rec" / "right"), "-o",
            str(tmp_path / "adapted.safetensors"), "--backend", "torch", "--steps", "2", "--held-out", "0.25",
            "--no-progress", "--set", "data.num_workers=0", "--set", "train.ckpt_every=1", "--set", "train.log_every=1",
            *extra]


def test_adapt_labels_stops_continues_reports_and_writes_weights_that_predict_takes(tmp_path, capsys):
    write_pairs(tmp_path / "rec", 4)
    weights = tmp_path / "adapted.safetensors"
    assert cli_main(adapt(tmp_path, "--set", "train.stop_at_step=1")) == 0  # as Ctrl-C or SIGTERM after step 1
    out = capsys.readouterr().out
    assert "4 pair(s) of at least 128x64: 4 labelled, 0 from the cache" in out
    assert "stopped at step 1/2" in out and "run the same adapt command again to continue" in out
    assert not weights.exists()  # no weights until the schedule ends
    # The same command again: nothing labelled, the run continued from its checkpoint.
    assert cli_main(adapt(tmp_path)) == 0
    out = capsys.readouterr().out
    assert "0 labelled, 4 from the cache" in out and "at step 1/2" in out
    runs = list((tmp_path / "adapted.adapt").glob("run-*"))
    assert len(runs) == 1
    assert [json.loads(line)["step"] for line in (runs[0] / "log.jsonl").read_text().splitlines()] == [1, 2]
    report = [line for line in out.splitlines() if line.startswith("the network alone on 1 held-out pair(s)")]
    assert len(report) == 2 and "bad-3" in report[0] and " before, bad-3 " in report[1] and "px after" in report[1]
    assert f"--weights {weights} --network-only" in out
    from safetensors import safe_open

    with safe_open(str(weights), "pt") as f:
        meta = f.metadata()
    assert (meta["adapted_from"], meta["adapt_pairs"], meta["adapt_steps"], meta["adapt_blend"]) == \
        ("synthetic", "4", "2", "0.666667")
    net = lightstereo.load_model(weights)
    shipped = lightstereo.create_model("lightstereo_s", weights="synthetic")
    assert any(not np.array_equal(a.numpy(), b.numpy()) for a, b in zip(net.state_dict().values(),
                                                                          shipped.state_dict().values()))
    # What it wrote is two thirds of the run's weights and a third of the shipped ones (--blend's default).
    trained = lightstereo.load_model(runs[0] / "model.safetensors").state_dict()
    for key, value in net.state_dict().items():
        if value.is_floating_point():
            np.testing.assert_allclose(value.numpy(), (2 * trained[key] + shipped.state_dict()[key]).numpy() / 3,
                                       rtol=1e-5, atol=1e-6)
    rec = tmp_path / "rec"
    assert cli_main(["predict", str(rec / "left" / "000.png"), str(rec / "right" / "000.png"), "-o",
                     str(tmp_path / "pred"), "--weights", str(weights), "--network-only", "--backend", "torch"]) == 0
    assert read_pfm(tmp_path / "pred" / "000_disp.pfm").shape == (64, 128)
    # The fusion's model was fitted to the shipped weights' errors: fuse auto keeps it for weights adapted
    # from them, and not for the same network saved without saying where it came from.
    assert lightstereo.StereoPredictor(weights=str(weights), backend="torch").pipeline.fuse == "planes"
    from lightstereo.models import save_checkpoint

    save_checkpoint(net, tmp_path / "plain.safetensors")
    plain = lightstereo.StereoPredictor(weights=str(tmp_path / "plain.safetensors"), backend="torch")
    assert plain.pipeline.fuse == "off"
    # The mean of the adapted file and the shipped one (export-weights) is adapted from them too; the
    # mean of the unmarked copy and the shipped file is not.
    from lightstereo.models.registry import PACKAGE_WEIGHTS

    shipped_file = str(PACKAGE_WEIGHTS / "lightstereo_s_synthetic.safetensors")
    for name, other, fuse in (("mean", weights, "planes"), ("mean_plain", tmp_path / "plain.safetensors", "off")):
        assert cli_main(["export-weights", shipped_file, str(other), str(tmp_path / f"{name}.safetensors")]) == 0
        mean = lightstereo.StereoPredictor(weights=str(tmp_path / f"{name}.safetensors"), backend="torch")
        assert mean.pipeline.fuse == fuse
    averaged = lightstereo.load_model(tmp_path / "mean.safetensors").state_dict()
    for key, value in net.state_dict().items():
        if value.is_floating_point():
            np.testing.assert_allclose(averaged[key].numpy(), (value + shipped.state_dict()[key]).numpy() / 2,
                                       rtol=1e-5, atol=1e-6)
    # --blend writes that mix itself: the same run (nothing labelled or trained again), a quarter of it.
    argv = adapt(tmp_path, "--work", str(tmp_path / "adapted.adapt"), "--blend", "0.25")
    argv[argv.index("-o") + 1] = str(tmp_path / "blended.safetensors")
    assert cli_main(argv) == 0
    out = capsys.readouterr().out
    assert "0 labelled, 4 from the cache" in out and "0.25 of the fine-tuned weights and 0.75 of the start's" in out
    blended = lightstereo.load_model(tmp_path / "blended.safetensors").state_dict()
    for key, value in trained.items():
        if value.is_floating_point():
            np.testing.assert_allclose(blended[key].numpy(), 0.25 * value.numpy() + 0.75 * shipped.state_dict()[key].numpy(),
                                       rtol=1e-5, atol=1e-6)
    with safe_open(str(tmp_path / "blended.safetensors"), "pt") as f:
        assert (f.metadata()["adapted_from"], f.metadata()["adapt_blend"]) == ("synthetic", "0.25")


@pytest.mark.parametrize("args, message", [
    (["-o", "x.pt"], "must end in .safetensors"),
    (["--held-out", "1.5"], "--held-out must be a share between 0 and 1"),
    (["--every", "0"], "--every must be at least 1"),
    (["--steps", "0"], "--steps must be at least 1"),
    (["--sbs"], "give RIGHT or --sbs, not both"),
    (["--blend", "0"], "--blend must be a share in (0, 1], got 0.0"),
    (["--blend", "1.5"], "--blend must be a share in (0, 1], got 1.5"),
])
def test_bad_arguments_are_one_line_errors(tmp_path, capsys, args, message):
    write_pairs(tmp_path / "rec", 2, 32, 64)
    argv = adapt(tmp_path)
    if args[0] == "-o":
        argv[argv.index("-o") + 1] = str(tmp_path / args[1])
        args = []
    assert cli_main(argv + args) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "adapted.adapt").exists()


def test_too_few_or_mismatched_pairs_are_refused(tmp_path, capsys):
    write_pairs(tmp_path / "rec", 1, 32, 64)
    assert cli_main(adapt(tmp_path)) == 2
    err = capsys.readouterr().err
    assert "needs at least 2 pairs" in err and len(err.strip().splitlines()) == 1
    assert cli_main(["adapt", str(tmp_path / "rec" / "left"), "-o", str(tmp_path / "a.safetensors")]) == 2
    assert "the right view is missing" in capsys.readouterr().err
    write_image(tmp_path / "rec" / "right" / "000.png", np.zeros((40, 64, 3), np.uint8))
    assert cli_main(adapt(tmp_path)) == 2
    err = capsys.readouterr().err
    assert "differ in size" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "adapted.safetensors").exists()


def test_the_run_folder_ignores_how_a_run_is_carried_out(tmp_path):
    from lightstereo.train import build_config

    work = WorkFolder(tmp_path / "w")
    base = {"train": {"steps": 10}}
    a = run_folder(work, build_config(base))
    b = run_folder(work, build_config({"train": {"steps": 10, "stop_at_step": 3, "device": "cpu"},
                                       "data": {"num_workers": 0}}))
    c = run_folder(work, build_config({"train": {"steps": 20}}))
    assert a == b != c
    # Labels made anew (another labeller, or a pair re-recorded) are another run's data.
    work.manifest["pairs"]["000"] = {"hash": "h0", "labeller": "L1", "labelled": 0.5}
    d = run_folder(work, build_config(base))
    work.manifest["pairs"]["000"]["labeller"] = "L2"
    e = run_folder(work, build_config(base))
    assert len({a, d, e}) == 3 and run_folder(work, build_config(base)) == e


def test_side_by_side_frames_and_a_calibration_of_another_size(tmp_path, capsys):
    from argparse import Namespace

    from lightstereo.calib import StereoCalibration
    from lightstereo.commands.adapt import _frames

    views = SyntheticStereo(3, 64, 80, max_disp=16, seed=6300098)
    for i in range(3):
        write_image(tmp_path / "sbs" / f"f{i}.png", np.concatenate([views[i]["left"], views[i]["right"]], axis=1))
    frames, count, close = _frames(Namespace(sbs=True, left=str(tmp_path / "sbs"), right=None, every=2))
    got = list(frames)
    close()
    assert count == 2 and [name for name, _, _ in got] == ["f0", "f2"]
    assert np.array_equal(got[1][1], views[2]["left"]) and np.array_equal(got[1][2], views[2]["right"])
    K = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])
    calib = StereoCalibration.from_rig(K, np.zeros(5), K, np.zeros(5), np.eye(3), np.array([[-0.1], [0.0], [0.0]]),
                                       (160, 120))
    calib.save(tmp_path / "stereo.yaml")
    from lightstereo.commands.adapt import _rectified

    raw = SyntheticStereo(1, 120, 160, max_disp=16, seed=6300098)[0]
    (name, left, right), = _rectified([("p", raw["left"], raw["right"])], calib)
    want = calib.rectifier()(raw["left"], raw["right"])
    assert name == "p" and np.array_equal(left, want[0]) and np.array_equal(right, want[1])
    rc = cli_main(["adapt", str(tmp_path / "sbs"), "--sbs", "--calib", str(tmp_path / "stereo.yaml"), "-o",
                   str(tmp_path / "a.safetensors"), "--backend", "torch"])
    err = capsys.readouterr().err
    assert rc == 2 and "calibration is for 160x120 images but pair f0 is 80x64" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "a.safetensors").exists()


def test_blending_mixes_every_float_tensor_and_keeps_the_counters():
    from lightstereo.adapt import blend_weights

    trained = lightstereo.create_model("lightstereo_s", weights="synthetic")
    start = lightstereo.create_model("lightstereo_s", weights="synthetic")
    with torch.no_grad():
        for p in trained.parameters():
            p.add_(1.0)
    for module in trained.modules():
        if getattr(module, "num_batches_tracked", None) is not None:
            module.num_batches_tracked.fill_(7)
    before = {k: v.clone() for k, v in trained.state_dict().items()}
    assert any(not v.is_floating_point() and int(v) == 7 for v in before.values())
    mixed = blend_weights(trained, start, 0.5).state_dict()
    for key, value in start.state_dict().items():
        if value.is_floating_point():
            torch.testing.assert_close(mixed[key], (before[key] + value) / 2)
        else:
            assert torch.equal(mixed[key], before[key])
    with pytest.raises(ValueError, match="share must lie in"):
        blend_weights(trained, start, 0.0)
    with pytest.raises(ValueError, match="not the same network"):
        blend_weights(trained, lightstereo.create_model("lightstereo_m"), 0.5)


def test_the_synthetic_share_is_rendered_at_its_own_size_and_at_least_the_crop(tmp_path):
    import yaml

    from lightstereo.adapt import adapt_config

    recipe = yaml.safe_load((Path(lightstereo.__file__).parent / "assets" / "adapt.yaml").read_text())
    work = WorkFolder(tmp_path / "w")

    def synthetic(size):
        cfg = adapt_config(recipe, [], work=work, held_out=0.1, size=size)
        return cfg["data"]["augment"]["crop"], next(s["options"] for s in cfg["data"]["train"]
                                                     if s["name"] == "synthetic")

    # 320x240 frames: a 224x320 crop of scenes rendered as the shipped weights' stage 22 rendered them.
    crop, options = synthetic((240, 320))
    assert crop == [224, 320] and (options["height"], options["width"], options["max_disp"]) == (288, 512, 128)
    # 1280x720 frames: the recipe's 320x640 crop; the scenes grown to it, the range with the width.
    crop, options = synthetic((720, 1280))
    assert crop == [320, 640] and (options["height"], options["width"], options["max_disp"]) == (320, 640, 160)
