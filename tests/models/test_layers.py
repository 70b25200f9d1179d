"""The depthwise convolution that sidesteps oneDNN's narrow bf16 kernel (a hang on AVX-512 / AMX CPUs)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch
from torch import nn

import lightstereo
from lightstereo.models import layers
from lightstereo.models.layers import BF16_DEPTHWISE_MIN_CHANNELS, DepthwiseConv2d


def _depthwise_convs(model: nn.Module):
    for name, m in model.named_modules():
        if isinstance(m, nn.Conv2d) and m.groups > 1 and m.groups == m.in_channels:
            yield name, m


@pytest.mark.parametrize("name", ["lightstereo_s", "lightstereo_m", "lightstereo_l", "lightstereo_h"])
def test_every_narrow_depthwise_conv_takes_the_safe_path(name):
    # max_disp 32-92 gives 8-23 cost channels: MSCA's strips at 1/4 (and at 1/8 below max_disp 96) are narrow.
    narrow_seen = 0
    for max_disp in (32, 48, 64, 92):
        model = lightstereo.create_model(name, max_disp=max_disp)
        for conv_name, conv in _depthwise_convs(model):
            if conv.in_channels < BF16_DEPTHWISE_MIN_CHANNELS:
                assert isinstance(conv, DepthwiseConv2d), (max_disp, conv_name, conv)
                narrow_seen += 1
    assert narrow_seen >= 4 * 6  # six strip convs of att0 at each max_disp, at least


def _record_conv2d(monkeypatch) -> list[tuple[torch.dtype, bool]]:
    seen: list[tuple[torch.dtype, bool]] = []
    real = torch.nn.functional.conv2d

    def spy(x, weight, *args, **kwargs):
        seen.append((x.dtype if not torch.is_autocast_enabled("cpu") else torch.bfloat16, x.is_contiguous()))
        return real(x, weight, *args, **kwargs)

    monkeypatch.setattr(torch.nn.modules.conv.F, "conv2d", spy)
    return seen


@pytest.mark.parametrize("channels, safe", [(8, True), (23, True), (24, False), (48, False)])
def test_bf16_autocast_runs_narrow_layers_in_fp32_contiguous(monkeypatch, channels, safe):
    torch.manual_seed(0)
    conv = DepthwiseConv2d(channels, (1, 21), padding=(0, 10)).to(memory_format=torch.channels_last)
    plain = nn.Conv2d(channels, channels, (1, 21), padding=(0, 10), groups=channels)
    plain.load_state_dict(conv.state_dict())  # the same keys and shapes as nn.Conv2d
    x = torch.randn(1, channels, 8, 32).to(memory_format=torch.channels_last)
    seen = _record_conv2d(monkeypatch)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = conv(x)
    # The safe path disables autocast and hands oneDNN a float32 contiguous tensor; the other runs as usual.
    assert seen == ([(torch.float32, True)] if safe else [(torch.bfloat16, False)])
    assert out.dtype == torch.bfloat16 and out.is_contiguous(memory_format=torch.channels_last)
    ref = plain(x)
    assert (out.float() - ref).abs().max().item() <= 0.01 * ref.abs().max().item()  # bf16 rounding of the output


def test_bf16_weights_and_fp32_are_unchanged_paths(monkeypatch):
    conv = DepthwiseConv2d(8, (21, 1), padding=(10, 0))
    x = torch.randn(1, 8, 32, 8)
    seen = _record_conv2d(monkeypatch)
    fp32 = conv(x)
    assert seen == [(torch.float32, True)]
    assert torch.equal(fp32, nn.functional.conv2d(x, conv.weight, conv.bias, padding=(10, 0), groups=8))
    seen.clear()
    out = conv.bfloat16()(x.bfloat16())  # bf16 weights, no autocast: also routed through float32
    assert seen == [(torch.float32, True)] and out.dtype == torch.bfloat16
    assert not layers._cpu_bf16_active(torch.zeros(1, device="meta"))


def test_conv_norm_act_takes_timms_norm_layer_and_act_layer():
    block = layers.ConvNormAct(3, 8, 3, 1, 1, norm_layer=nn.BatchNorm2d, act_layer=nn.ReLU)
    assert [type(m) for m in block.block] == [nn.Conv2d, nn.BatchNorm2d, nn.ReLU]
    # The authors' key layout: conv weight without bias, then the norm, under ``block``.
    assert list(block.state_dict()) == ["block.0.weight", "block.1.weight", "block.1.bias", "block.1.running_mean",
                                        "block.1.running_var", "block.1.num_batches_tracked"]
    up = layers.DeconvNormAct(8, 4, norm_layer=nn.InstanceNorm2d, act_layer=layers.leaky_relu_02)
    assert [type(m) for m in up.block] == [nn.ConvTranspose2d, nn.InstanceNorm2d, nn.LeakyReLU]
    assert up(torch.zeros(1, 8, 5, 7)).shape == (1, 4, 10, 14)
    assert [type(m) for m in layers.ConvNormAct(3, 8).block] == [nn.Conv2d]


def test_network_under_bf16_autocast_stays_within_bf16_tolerance():
    torch.manual_seed(0)
    model = lightstereo.create_model("lightstereo_s", max_disp=32).eval().to(memory_format=torch.channels_last)
    left, right = (torch.rand(1, 3, 64, 128).to(memory_format=torch.channels_last) for _ in range(2))
    with torch.no_grad():
        ref = model(left, right)  # [1, 1, 64, 128] pixels
        with torch.autocast("cpu", dtype=torch.bfloat16):
            low = model(left, right)
    assert low.shape == ref.shape
    assert (low.float() - ref.float()).abs().mean().item() < 0.1  # px, random weights, max_disp 32


GUARD_STEP = r"""
import sys, torch
import lightstereo
from lightstereo.losses import lightstereo_loss
torch.manual_seed(0)
torch.set_num_threads(1)
for max_disp in (32, 48, 64):
    model = lightstereo.create_model("lightstereo_s", max_disp=max_disp).train().to(memory_format=torch.channels_last)
    left, right = (torch.rand(1, 3, 64, 128).to(memory_format=torch.channels_last) for _ in range(2))
    gt = torch.rand(1, 64, 128) * (max_disp - 1)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        disp, disp_4 = model(left, right)
    loss = lightstereo_loss(disp.float(), disp_4.float(), gt, max_disp=max_disp)
    loss.backward()
    assert torch.isfinite(loss) and all(p.grad is None or torch.isfinite(p.grad).all() for p in model.parameters())
    print("ok", max_disp, flush=True)
"""


def test_guard_bf16_channels_last_training_step_completes():
    # The hang this guards against sits in native code and ignores signals, so the step runs in a
    # subprocess that a timeout can kill; on an affected CPU without DepthwiseConv2d it never returns.
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    try:
        done = subprocess.run([sys.executable, "-c", GUARD_STEP], capture_output=True, text=True, timeout=240,
                              env=env)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"a bf16 channels-last training step did not finish in {exc.timeout} s: {exc.stdout!r}")
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["ok", "32", "ok", "48", "ok", "64"]
