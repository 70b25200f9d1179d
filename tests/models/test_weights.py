"""Checkpoints: the authors' layout (every key and shape of their release), the project's format, errors."""
import json
import os
import pickle
from pathlib import Path

import pytest
import torch

import lightstereo
from lightstereo.models.weights import CheckpointError, infer_config

REFERENCE = Path(__file__).parent / "reference"
VARIANTS = ["s", "m", "l", "h"]


def _manifest(v):
    return json.loads((REFERENCE / f"openstereo_lightstereo_{v}_keys.json").read_text())


def _authors_state(v, prefix="", seed=0):
    """A state dict with exactly the release's keys and shapes, random values."""
    g = torch.Generator().manual_seed(seed)
    state = {}
    for key, shape in _manifest(v)["state_dict"].items():
        if key.endswith("num_batches_tracked"):
            state[prefix + key] = torch.tensor(7)
        elif key.endswith("running_var"):
            state[prefix + key] = torch.rand(shape, generator=g) + 0.5
        else:
            state[prefix + key] = torch.randn(shape, generator=g) * 0.1
    return state


@pytest.fixture(scope="module")
def authors_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("authors")
    files = {}
    for v in VARIANTS:
        # As the release saves them: a dict with the weights under model_state, DDP-prefixed for two variants.
        prefix = "module." if v in ("m", "h") else ""
        path = d / f"LightStereo-{v.upper()}.pth"
        torch.save({"model_state": _authors_state(v, prefix), "epoch": 89}, path)
        files[v] = path
    return files


@pytest.mark.parametrize("v", VARIANTS)
def test_manifest_layout_is_exactly_the_models_state_dict(v):
    own = lightstereo.LightStereo(lightstereo.model_config(f"lightstereo_{v}")).state_dict()
    ref = _manifest(v)["state_dict"]
    assert sorted(own) == sorted(ref)
    assert all(list(own[k].shape) == ref[k] for k in ref)


@pytest.mark.parametrize("v", VARIANTS)
def test_authors_checkpoint_loads_strictly_through_both_apis(v, authors_files):
    path = authors_files[v]
    expected = {k.removeprefix("module."): t for k, t in torch.load(path, weights_only=True)["model_state"].items()}
    model = lightstereo.load_model(path)
    assert model.config.name == f"lightstereo_{v}" and not model.training
    got = model.state_dict()
    assert all(torch.equal(got[k], expected[k]) for k in expected)
    if v in ("l", "h"):  # the big variants: one API is enough (construction dominates test time)
        return
    model2 = lightstereo.create_model(f"lightstereo-{v}", weights=path)
    assert all(torch.equal(model2.state_dict()[k], expected[k]) for k in expected)
    if v == "s":  # one forward to show the loaded network runs
        x = torch.randn(1, 3, 64, 96)
        with torch.no_grad():
            torch.testing.assert_close(model(x, x), model2.eval()(x, x))


def _openstereo_training_checkpoint(path, state, **extra):
    """What the authors' framework writes each epoch (model, optimizer, scheduler, AMP scaler states),
    with the ``OneCycleLR`` state as PyTorch < 2.4 wrote it: holding a bound method, which pickles the
    scheduler and optimizer objects themselves."""
    net = torch.nn.Conv2d(3, 4, 3)
    opt = torch.optim.AdamW(net.parameters(), lr=2.4e-3, weight_decay=1e-5)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=2.4e-3, total_steps=100, pct_start=0.05)
    net(torch.randn(1, 3, 8, 8)).sum().backward()
    opt.step()
    sched.step()
    sched_state = sched.state_dict()
    sched_state["anneal_func"] = sched._anneal_func
    torch.save({"epoch": 89, "model_state": state, "optimizer_state": opt.state_dict(),
                "scheduler_state": sched_state, "scaler_state": {"scale": 65536.0, "_growth_tracker": 12},
                **extra}, path)


def test_authors_training_checkpoint_with_an_old_onecyclelr_state_loads(tmp_path):
    path = tmp_path / "checkpoint_epoch_89.pth"
    state = _authors_state("s", prefix="module.", seed=3)
    _openstereo_training_checkpoint(path, state)
    with pytest.raises(pickle.UnpicklingError, match="Unsupported global"):  # why the fallback exists
        torch.load(path, weights_only=True)
    model = lightstereo.load_model(path)
    got = model.state_dict()
    assert all(torch.equal(got[k.removeprefix("module.")], v) for k, v in state.items())


def test_objects_pickled_in_a_checkpoint_are_never_run(tmp_path):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    path = tmp_path / "payload.pth"
    _openstereo_training_checkpoint(path, _authors_state("s"), extra=Payload())
    assert lightstereo.load_model(path).config.name == "lightstereo_s"
    assert not marker.exists()


def test_bare_state_dict_is_accepted(tmp_path):
    path = tmp_path / "bare.pth"
    torch.save(_authors_state("s"), path)
    assert lightstereo.load_model(path).config.name == "lightstereo_s"


def test_variant_is_inferred_from_shapes():
    for v in VARIANTS:
        cfg = infer_config(_authors_state(v))
        assert cfg.name == f"lightstereo_{v}" and cfg.max_disp == 192


@pytest.mark.parametrize("edit,message", [
    ("remove", r"1 missing key\(s\), e.g. cost_agg.att2.conv3.bias"),
    ("rename", r"unexpected key\(s\), e.g. cost_agg.att2.conv3.bias_renamed"),
    ("reshape", r"shape mismatch\(es\), e.g. cost_agg.att2.conv3.bias: file \(95,\) vs model \(96,\)"),
])
def test_edited_checkpoint_is_refused_naming_the_key(tmp_path, edit, message):
    state = _authors_state("s")
    key = "cost_agg.att2.conv3.bias"
    if edit == "remove":
        del state[key]
    elif edit == "rename":
        state[key + "_renamed"] = state.pop(key)
    else:
        state[key] = torch.zeros(95)
    path = tmp_path / f"{edit}.pth"
    torch.save({"model_state": state}, path)
    with pytest.raises(CheckpointError, match=message):
        lightstereo.load_model(path)
    with pytest.raises(CheckpointError, match=message):
        lightstereo.create_model("lightstereo_s", weights=path)


def test_wrong_variant_is_refused(authors_files):
    with pytest.raises(CheckpointError, match=r"holds lightstereo_m .* not lightstereo_s"):
        lightstereo.create_model("lightstereo_s", weights=authors_files["m"])


def test_truncated_and_foreign_files_are_refused(tmp_path, authors_files):
    blob = authors_files["s"].read_bytes()
    truncated = tmp_path / "truncated.pth"
    truncated.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        lightstereo.load_model(truncated)
    text = tmp_path / "notes.pth"
    text.write_text("this is not a checkpoint\n")
    with pytest.raises(CheckpointError, match="not a readable safetensors file"):
        lightstereo.load_model(text)
    other = tmp_path / "other.pth"
    torch.save({"weights": [1, 2, 3]}, other)
    with pytest.raises(CheckpointError, match="not a LightStereo checkpoint"):
        lightstereo.load_model(other)
    empty = tmp_path / "empty.pth"
    empty.write_bytes(b"")
    with pytest.raises(CheckpointError, match="empty file"):
        lightstereo.load_model(empty)
    with pytest.raises(FileNotFoundError, match="weights file not found"):
        lightstereo.load_model(tmp_path / "missing.pth")
    not_lightstereo = tmp_path / "resnet.pth"
    torch.save({"conv1.weight": torch.zeros(3)}, not_lightstereo)
    with pytest.raises(CheckpointError, match="key 'backbone.conv_stem.weight' is missing"):
        lightstereo.load_model(not_lightstereo)


def test_round_trip_through_the_projects_format(tmp_path):
    torch.manual_seed(3)
    model = lightstereo.create_model("lightstereo_s", max_disp=96).eval()
    path = lightstereo.save_checkpoint(model, tmp_path / "s.safetensors")
    loaded = lightstereo.load_model(path)
    assert loaded.config == model.config
    x, y = torch.randn(1, 3, 64, 128), torch.randn(1, 3, 64, 128)
    with torch.no_grad():
        assert torch.equal(model(x, y), loaded(x, y))
    again = lightstereo.create_model("lightstereo_s", weights=path, max_disp=96)
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), again.state_dict().values()))
    with pytest.raises(CheckpointError, match="max_disp 96"):
        lightstereo.create_model("lightstereo_s", weights=path)  # default max_disp 192
    assert not list(tmp_path.glob(".*tmp*")), "temporary file left behind"


def test_half_precision_export_is_close(tmp_path):
    torch.manual_seed(4)
    model = lightstereo.create_model("lightstereo_s", max_disp=48).eval()
    path = lightstereo.save_checkpoint(model, tmp_path / "s16.safetensors", half=True)
    loaded = lightstereo.load_model(path)
    assert loaded.backbone.conv_stem.weight.dtype == torch.float32
    torch.testing.assert_close(loaded.backbone.conv_stem.weight, model.backbone.conv_stem.weight, atol=1e-3, rtol=1e-3)


def test_pretrained_backbone_from_a_local_file(tmp_path):
    import timm
    from safetensors.torch import save_file

    torch.manual_seed(5)
    trunk = timm.create_model("mobilenetv2_100")
    path = tmp_path / "mobilenetv2_100.safetensors"
    save_file({k: v.contiguous() for k, v in trunk.state_dict().items()}, str(path))
    model = lightstereo.create_model("lightstereo_s", pretrained_backbone=path)
    assert torch.equal(model.backbone.conv_stem.weight, trunk.conv_stem.weight)
    assert torch.equal(model.backbone.block4[2].conv_pwl.weight, trunk.blocks[5][2].conv_pwl.weight)
    from lightstereo.models.backbone import BackboneWeightsError

    with pytest.raises(BackboneWeightsError, match="backbone weights file not found"):
        lightstereo.create_model("lightstereo_s", pretrained_backbone=tmp_path / "nope.pth")


def test_pretrained_backbone_offline_gives_a_clear_error(monkeypatch):
    import timm.models._builder as builder

    from lightstereo.models.backbone import BackboneWeightsError

    def offline(*args, **kwargs):
        raise OSError("We couldn't connect to 'https://huggingface.co' (offline)")

    monkeypatch.setattr(builder, "load_pretrained", offline)
    with pytest.raises(BackboneWeightsError, match=r"could not fetch ImageNet weights for mobilenetv2_100 \(offline\?\)"):
        lightstereo.create_model("lightstereo_s", pretrained_backbone=True)
