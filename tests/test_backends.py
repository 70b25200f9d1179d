"""Inference backends and the inference-time rewrites behind them (BN folding, staged forward)."""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import torch
from torch import nn

from lightstereo import backends as B
from lightstereo import hardware
from lightstereo.backends import cache_key, create_backend, weights_hash
from lightstereo.export import build_model, real_pair
from lightstereo.models.folding import count_batchnorms, fold_batchnorm, optimize_for_inference
from lightstereo.models.stages import staged_forward

H, W = 64, 128
HAS_OV = importlib.util.find_spec("openvino") is not None
HAS_ORT = importlib.util.find_spec("onnxruntime") is not None


@pytest.fixture(scope="module")
def model():
    m, _, _ = build_model("lightstereo_s", "random", max_disp=96)
    g = torch.Generator().manual_seed(1)
    # Non-trivial statistics, so that folding has something to get wrong.
    for mod in m.modules():
        if isinstance(mod, nn.BatchNorm2d):
            mod.running_mean.copy_(torch.rand(mod.num_features, generator=g) - 0.5)
            mod.running_var.copy_(torch.rand(mod.num_features, generator=g) + 0.5)
            mod.weight.data.copy_(torch.rand(mod.num_features, generator=g) + 0.5)
            mod.bias.data.copy_(torch.rand(mod.num_features, generator=g) - 0.5)
    return m.eval()


@pytest.fixture(scope="module")
def pair():
    return real_pair(H, W)


@pytest.fixture(scope="module")
def reference(model, pair):
    with torch.no_grad():
        return model.infer(pair.left, pair.right)


def test_fold_batchnorm_removes_every_bn_keeps_outputs_and_original(model, pair):
    before = {k: v.clone() for k, v in model.state_dict().items()}
    folded = fold_batchnorm(model)
    assert count_batchnorms(model) > 80 and count_batchnorms(folded) == 0  # S has 87: every one folds
    with torch.no_grad():
        want, got = model(pair.left, pair.right), folded(pair.left, pair.right)
    assert (want - got).abs().max() < 1e-3
    after = model.state_dict()
    assert before.keys() == after.keys() and all(torch.equal(before[k], after[k]) for k in before)


def test_fold_batchnorm_hand_example():
    conv = nn.Conv2d(1, 1, 1, bias=False)
    conv.weight.data.fill_(2.0)
    bn = nn.BatchNorm2d(1).eval()
    bn.running_mean.fill_(1.0)
    bn.running_var.fill_(4.0 - bn.eps)  # std exactly 2
    bn.weight.data.fill_(3.0)
    bn.bias.data.fill_(0.5)
    folded = fold_batchnorm(nn.Sequential(conv, bn), (torch.ones(1, 1, 2, 2),))
    # y = 3 * (2x - 1) / 2 + 0.5 = 3x - 1
    assert isinstance(folded[1], nn.Identity)
    assert folded[0].weight.item() == pytest.approx(3.0) and folded[0].bias.item() == pytest.approx(-1.0)


class _SharedOutput(nn.Module):
    """A conv output read both by a BN and by a functional op: folding it would be wrong."""

    def __init__(self):
        super().__init__()
        self.conv = nn.Conv2d(3, 4, 3, padding=1)
        self.bn = nn.BatchNorm2d(4)
        self.bn.running_mean.fill_(0.7)

    def forward(self, x, y):
        z = self.conv(x + y)
        return self.bn(z) + z


def test_fold_refuses_when_output_changes():
    with pytest.raises(RuntimeError, match="changed the output"):
        fold_batchnorm(_SharedOutput().eval())


def test_staged_forward_equals_run_in_fp32(model, pair):
    with torch.no_grad():
        want = model._run(pair.left, pair.right)
        got = staged_forward(model, pair.left, pair.right)
    for a, b in zip(want, got):
        assert torch.equal(a, b)


def test_torch_backend_matches_infer(model, pair, reference):
    be = create_backend("torch", model, "cpu", H, W, "fp32")
    disp, conf = be(pair.left, pair.right)
    assert disp.shape == conf.shape == (1, 1, H, W)
    assert (disp - reference[0]).abs().mean() < 1e-3 and (conf - reference[1]).abs().max() < 1e-3
    with pytest.raises(ValueError, match=f"built for \\[B, 3, {H}, {W}\\]"):
        be(pair.left[..., :64], pair.right[..., :64])


def test_torch_backend_bf16_within_reduced_precision_tolerance(model, pair, reference):
    disp, _ = create_backend("torch", model, "cpu", H, W, "bf16")(pair.left, pair.right)
    assert disp.dtype == torch.float32
    assert 0 < (disp - reference[0]).abs().mean() < 0.1


@pytest.mark.skipif(not HAS_ORT, reason="onnxruntime is not installed")
def test_onnxruntime_backend_matches_and_caches(model, pair, reference, tmp_path):
    first = create_backend("onnxruntime", model, "cpu", H, W, cache_dir=tmp_path, threads=1)
    disp, conf = first(pair.left, pair.right)
    assert (disp - reference[0]).abs().max() < 1e-3 and (conf - reference[1]).abs().max() < 1e-3
    assert not first.cache_hit and (first.cache_dir / "model.onnx").is_file()
    second = create_backend("onnxruntime", model, "cpu", H, W, cache_dir=tmp_path, threads=1)
    assert second.cache_hit and second.cache_dir == first.cache_dir


@pytest.mark.skipif(not HAS_OV, reason="openvino is not installed")
def test_openvino_backend_fp32_and_bf16(model, pair, reference, tmp_path):
    fp32 = create_backend("openvino", model, "cpu", H, W, "fp32", tmp_path, threads=1)
    disp, conf = fp32(pair.left, pair.right)
    assert (disp - reference[0]).abs().max() < 1e-3 and (conf - reference[1]).abs().max() < 1e-3
    again = create_backend("openvino", model, "cpu", H, W, "fp32", tmp_path, threads=1)
    assert again.cache_hit and (again.cache_dir / "model.xml").is_file()
    bf16 = create_backend("openvino", model, "cpu", H, W, "bf16", tmp_path, threads=1, with_confidence=False)
    d16, c16 = bf16(pair.left, pair.right)
    assert c16 is None and (d16 - reference[0]).abs().mean() < 0.1


def test_size_adaptive_backend_builds_per_shape(model, pair, reference):
    be = create_backend("torch", model, "cpu")
    disp, _ = be(pair.left, pair.right)
    assert (disp - reference[0]).abs().mean() < 1e-3
    big = real_pair(96, 160)
    assert be(big.left, big.right)[0].shape == (1, 1, 96, 160)
    assert set(be._by_shape) == {(1, H, W), (1, 96, 160)}
    be.max_sizes = 2
    be(big.left[..., :64, :64], big.right[..., :64, :64])
    assert set(be._by_shape) == {(1, 96, 160), (1, 64, 64)}  # least recently used went


def test_cache_key_tracks_weights_size_precision(model):
    k = cache_key(model, "openvino", H, W, "fp32")
    assert k.startswith(f"lightstereo_s-{H}x{W}-openvino-fp32-")
    assert cache_key(model, "openvino", H, W, "fp32") == k
    assert cache_key(model, "openvino", H, W, "bf16") != k
    assert cache_key(model, "openvino", H, 2 * W, "fp32") != k
    other, _, _ = build_model("lightstereo_s", "random", max_disp=96)
    h0 = weights_hash(other)
    with torch.no_grad():
        other.cost_agg.conv0[0].pwconv[0].weight[0, 0, 0, 0] += 1e-3
    assert weights_hash(other) != h0


def test_cache_root_env(monkeypatch, tmp_path):
    monkeypatch.setenv("LIGHTSTEREO_CACHE", str(tmp_path / "c"))
    assert B.cache_root() == tmp_path / "c"
    assert B.cache_root(tmp_path / "x") == tmp_path / "x"
    monkeypatch.delenv("LIGHTSTEREO_CACHE")
    assert B.cache_root().parts[-2:] == (".cache", "lightstereo")


@pytest.mark.parametrize("flags, want", [({"avx2"}, "fp32"), ({"avx512_bf16"}, "bf16"), ({"amx_bf16", "amx_tile"}, "bf16")])
def test_auto_picks_openvino_precision_by_cpu(monkeypatch, flags, want):
    monkeypatch.setattr(hardware, "cpu_flags", lambda: flags)
    monkeypatch.setattr(hardware, "is_installed", lambda mod: True)
    assert B.resolve_auto("cpu") == ("openvino", want)
    monkeypatch.setattr(hardware, "is_installed", lambda mod: mod != "openvino")
    assert B.resolve_auto("cpu") == ("onnxruntime", "fp32")
    monkeypatch.setattr(hardware, "is_installed", lambda mod: False)
    assert B.resolve_auto("cpu") == ("torch", "fp32")


@pytest.mark.parametrize("flags, warned", [({"avx2", "fma"}, True), ({"avx512_bf16"}, False), ({"amx_bf16"}, False)])
def test_bf16_where_the_cpu_emulates_it_warns_once(monkeypatch, model, pair, flags, warned):
    monkeypatch.setattr(hardware, "cpu_flags", lambda: flags)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        be = create_backend("torch", model, "cpu", precision="bf16")  # any size: one backend per shape
        be(pair.left, pair.right)
        be(pair.left[..., :64], pair.right[..., :64])
        create_backend("torch", model, "cpu", H, W, "fp32")
    perf = [str(w.message) for w in caught if issubclass(w.category, B.PerformanceWarning)]
    assert len(perf) == int(warned), perf
    assert not warned or "emulated" in perf[0]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        B._warn_emulated_bf16("openvino", "bf16", torch.device("cpu"))
    assert [("as fp32" in str(w.message)) for w in caught] == ([True] if warned else [])


@pytest.mark.parametrize("kwargs, message", [
    (dict(name="tensorrt"), "unknown backend"),
    (dict(name="onnxruntime", precision="bf16"), "supports precision fp32"),
    (dict(name="cuda-graphs", device="cpu"), "needs a CUDA device"),
    (dict(name="torch", height=50, width=64), "multiples of 32"),
    (dict(name="torch", height=64), "both height and width"),
])
def test_create_backend_errors(model, kwargs, message):
    kwargs = {"device": "cpu", **kwargs}
    name = kwargs.pop("name")
    with pytest.raises(ValueError, match=message):
        create_backend(name, model, **kwargs)


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal on a machine without CUDA")
def test_cuda_requested_without_cuda(model):
    with pytest.raises(ValueError, match="CUDA is not available"):
        create_backend("torch", model, "cuda", H, W)


def test_optimize_for_inference_channels_last(model):
    fast = optimize_for_inference(model)
    conv = fast.backbone.conv_stem
    assert conv.weight.is_contiguous(memory_format=torch.channels_last)
    assert not any(p.requires_grad for p in fast.parameters())
    assert any(p.requires_grad for p in model.parameters())


# ------------------------------------------------- bf16 where oneDNN's depthwise kernel would hang

AMX = {"avx512_bf16", "amx_bf16", "amx_tile"}


@pytest.mark.parametrize("max_disp, narrow", [(32, [8, 16]), (48, [12]), (64, [16]), (92, [23]), (96, []), (192, [])])
def test_narrow_depthwise_channels_by_max_disp(max_disp, narrow):
    # MSCA's strip convolutions have D, 2D and 4D channels (D = max_disp / 4) at 1/4, 1/8 and 1/16; every
    # other depthwise layer (backbone, inverted residuals at expansion 4) has 32 or more.
    m, _, _ = build_model("lightstereo_s", "random", max_disp=max_disp)
    assert hardware.narrow_depthwise_channels(m) == narrow


@pytest.mark.parametrize("flags, refused", [({"avx2", "fma"}, False), ({"avx512_bf16"}, True), (AMX, True)])
def test_openvino_bf16_refused_only_where_it_would_hang(monkeypatch, flags, refused):
    monkeypatch.setattr(hardware, "cpu_flags", lambda: flags)
    monkeypatch.setattr(hardware, "is_installed", lambda mod: True)
    narrow, _, _ = build_model("lightstereo_s", "random", max_disp=64)
    wide, _, _ = build_model("lightstereo_s", "random", max_disp=96)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", B.PerformanceWarning)
        # No size: a SizeAdaptiveBackend, which builds (and computes) nothing until called.
        assert create_backend("openvino", wide, "cpu", precision="bf16").precision == "bf16"
        if refused:
            with pytest.raises(ValueError, match="at max_disp 64 would hang on this CPU.*has 16\\).*fp32 or int8"):
                create_backend("openvino", narrow, "cpu", precision="bf16")
        else:
            assert create_backend("openvino", narrow, "cpu", precision="bf16").precision == "bf16"


@pytest.mark.parametrize("flags", [AMX, {"avx512_bf16"}])
def test_auto_and_default_fall_back_to_fp32_where_bf16_would_hang(monkeypatch, flags):
    monkeypatch.setattr(hardware, "cpu_flags", lambda: flags)
    monkeypatch.setattr(hardware, "is_installed", lambda mod: True)
    narrow, _, _ = build_model("lightstereo_s", "random", max_disp=48)
    wide, _, _ = build_model("lightstereo_s", "random", max_disp=96)
    assert B.resolve_auto("cpu", narrow) == ("openvino", "fp32")
    assert B.resolve_auto("cpu", wide) == ("openvino", "bf16")
    assert B.default_precision("openvino", "cpu", narrow) == "fp32"
    assert create_backend("auto", narrow, "cpu").precision == "fp32"  # not built: no size given
    assert create_backend("openvino", narrow, "cpu").precision == "fp32"
    assert create_backend("auto", wide, "cpu").precision == "bf16"


# ------------------------------------------------------------------- throughput mode and int8

@pytest.mark.skipif(not HAS_OV, reason="openvino is not installed")
def test_openvino_throughput_mode_takes_concurrent_calls(model, pair, reference, tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    be = create_backend("openvino", model, "cpu", H, W, "fp32", tmp_path, threads=2, mode="throughput")
    assert be.mode == "throughput" and be.requests >= 1 and be.streams >= 1
    pairs = [real_pair(H, W), real_pair(H + 32, W)]  # two different inputs, so a mixed-up buffer shows
    second = (pairs[1].left[..., :H, :], pairs[1].right[..., :H, :])
    want = [reference, [model.infer(*second)[0]]]
    with ThreadPoolExecutor(4) as pool:
        futures = [pool.submit(be, *((pair.left, pair.right) if i % 2 == 0 else second)) for i in range(8)]
        outs = [f.result() for f in futures]
    for i, (disp, conf) in enumerate(outs):
        assert (disp - want[i % 2][0]).abs().max() < 1e-3
    assert create_backend("openvino", model, "cpu", H, W, "fp32", tmp_path, threads=1).requests == 1


def test_throughput_mode_is_openvino_only(model):
    with pytest.raises(ValueError, match="runs one call at a time"):
        create_backend("torch", model, "cpu", H, W, mode="throughput")
    with pytest.raises(ValueError, match="unknown mode"):
        create_backend("torch", model, "cpu", H, W, mode="fast")


@pytest.mark.skipif(not (HAS_OV and importlib.util.find_spec("nncf")), reason="openvino and nncf are needed")
def test_openvino_int8_backend_within_tolerance_and_cached(tmp_path):
    from lightstereo.export import calibration_pairs

    trained, _, is_trained = build_model("lightstereo_s", None, max_disp=192)
    if not is_trained:
        pytest.skip("no shipped weights in this installation")
    # 128 x 256, not the module's 64 x 128: at 64 x 128 (16 x 32 features) the shipped network's own fp32
    # output is degenerate (disparities up to 120 px on a pair whose true ones are under 20), and int8's
    # distance from it there says nothing (measured: 4.2 px at 64 x 128, 0.40 at 128 x 256, 0.27 at 544 x 960).
    H, W = 128, 256
    pair = real_pair(H, W)
    with torch.no_grad():
        want = trained(pair.left, pair.right)
    own = create_backend("openvino", trained, "cpu", H, W, "int8", tmp_path, threads=1, with_confidence=False)
    disp, _ = own(pair.left, pair.right)
    assert 0 < (disp - want).abs().mean() < 1.0  # int8's guard (export.TOLERANCE_PX) at this small size
    again = create_backend("openvino", trained, "cpu", H, W, "int8", tmp_path, threads=1, with_confidence=False)
    assert again.cache_hit and torch.equal(again(pair.left, pair.right)[0], disp)
    # A caller's calibration set: used (other ranges, other output) once, never cached.
    entries = sorted(p.name for p in tmp_path.iterdir())
    custom = B.OpenVINOBackend(trained, torch.device("cpu"), H, W, "int8", False, tmp_path, 1,
                               calibration=calibration_pairs(H, W, count=2, seed=5))
    assert custom.cache_dir is None and not custom.cache_hit
    assert not torch.equal(custom(pair.left, pair.right)[0], disp)
    assert sorted(p.name for p in tmp_path.iterdir()) == entries


def test_predictor_takes_a_precision(model):
    from lightstereo.predict import StereoPredictor

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", B.PerformanceWarning)
        p = StereoPredictor(model, device="cpu", backend="torch", pipeline="network", precision="bf16", scale=1)
    assert p._backend is not None and p._backend.precision == "bf16"
    assert StereoPredictor(model, device="cpu", backend="torch", pipeline="network", scale=1)._backend is None


# Two OpenVINO backends built, run and freed, then a signal with a Python handler (as Ctrl-C, SIGTERM or
# a child's SIGCHLD has). Each backend once made its own ov.Core, and the CPU plugin left the main thread's
# alternate signal stack pointing into freed memory: this exited with SIGSEGV (-11) instead of printing.
BACKENDS_THEN_A_SIGNAL = """
import gc, os, signal, sys, warnings
import torch
from lightstereo.backends import create_backend
from lightstereo.models import create_model

warnings.simplefilter("ignore")
model = create_model("lightstereo_s", max_disp=32).eval()
x = torch.rand(1, 3, 64, 128) * 255
first = create_backend("openvino", model, "cpu", 64, 128, "fp32", sys.argv[1], threads=1)
second = create_backend("openvino", model, "cpu", 64, 128, "fp32", sys.argv[1], threads=1, with_confidence=False)
first(x, x), second(x, x)
del first, second
gc.collect()
got = []
signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
os.kill(os.getpid(), signal.SIGTERM)
print("handled", got)
"""


@pytest.mark.skipif(not HAS_OV, reason="openvino is not installed")
def test_signals_after_openvino_backends_are_freed_do_not_crash(tmp_path):
    # A fresh interpreter: in the test process, whatever OpenVINO objects other tests left would decide it.
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(src)}
    res = subprocess.run([sys.executable, "-c", BACKENDS_THEN_A_SIGNAL, str(tmp_path)], env=env, capture_output=True,
                         text=True, timeout=240)
    assert res.returncode == 0, f"exit {res.returncode}: {res.stderr[-1500:]}"
    assert res.stdout.strip() == "handled [15]"
