import pytest
import torch

import lightstereo
from lightstereo.models.heads import context_upsample, soft_argmax

_CACHE: dict[str, torch.nn.Module] = {}


def _model(name: str) -> torch.nn.Module:
    """One small-range instance per variant for the whole module (construction dominates the cost)."""
    if name not in _CACHE:
        torch.manual_seed(0)
        _CACHE[name] = lightstereo.create_model(name, max_disp=32)
    return _CACHE[name]


PARAMS = {"lightstereo_s": 3_441_360, "lightstereo_m": 7_641_264, "lightstereo_l": 24_286_512,
          "lightstereo_h": 45_627_160}


def test_list_models_and_names():
    assert lightstereo.list_models() == sorted(PARAMS)
    assert lightstereo.create_model("lightstereo-s").config.name == "lightstereo_s"
    with pytest.raises(ValueError, match="unknown model 'lightstereo_xl'"):
        lightstereo.create_model("lightstereo_xl")


@pytest.mark.parametrize("name", sorted(PARAMS))
def test_parameter_counts_equal_the_authors(name):
    model = lightstereo.create_model(name)
    assert sum(p.numel() for p in model.parameters()) == PARAMS[name]


@pytest.mark.parametrize("name", ["lightstereo_s", "lightstereo_m", "lightstereo_l", "lightstereo_h"])
def test_forward_two_nonsquare_sizes(name):
    model = _model(name).eval()
    for h, w in ((64, 128), (96, 64)):
        left, right = torch.randn(1, 3, h, w), torch.randn(1, 3, h, w)
        with torch.no_grad():
            disp = model(left, right)
            disp2, conf = model.infer(left, right)
        assert disp.shape == (1, 1, h, w)
        assert torch.isfinite(disp).all()
        torch.testing.assert_close(disp, disp2)
        # Soft-argmax over [0, D) upsampled by convex weights stays inside the search range.
        assert disp.min() >= 0 and disp.max() <= 32 - 4 + 1e-3
        assert conf.shape == (1, 1, h, w) and conf.min() >= 0 and conf.max() <= 1


@pytest.mark.parametrize("name", ["lightstereo_s", "lightstereo_m", "lightstereo_l", "lightstereo_h"])
def test_backward_reaches_every_parameter(name):
    model = _model(name).train()
    model.zero_grad()
    h, w = (64, 64) if name == "lightstereo_h" else (64, 96)
    left, right = torch.randn(2, 3, h, w), torch.randn(2, 3, h, w)
    disp, disp_4 = model(left, right)
    assert disp.shape == disp_4.shape == (2, 1, h, w)
    (disp.mean() + 0.3 * disp_4.mean()).backward()
    no_grad = [n for n, p in model.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not no_grad, f"no gradient for {no_grad[:5]}"
    zero = [n for n, p in model.named_parameters() if p.grad.abs().sum() == 0]
    assert not zero, f"zero gradient for {zero[:5]}"


def test_input_size_rule():
    model = lightstereo.create_model("lightstereo_s").eval()
    with pytest.raises(ValueError, match=r"multiples of 32, got 64x100"):
        model(torch.zeros(1, 3, 64, 100), torch.zeros(1, 3, 64, 100))
    with pytest.raises(ValueError, match=r"\[B, 3, H, W\] of one shape"):
        model(torch.zeros(1, 3, 64, 64), torch.zeros(1, 3, 64, 96))


def test_max_disp_must_be_multiple_of_four():
    with pytest.raises(ValueError, match="multiple of 4"):
        lightstereo.create_model("lightstereo_s", max_disp=190)
    assert lightstereo.create_model("lightstereo_s", max_disp=96).cost_agg.conv0[0].pwconv[0].in_channels == 24


def test_soft_argmax_and_context_upsample_by_hand():
    prob = torch.tensor([0.0, 0.25, 0.75]).view(1, 3, 1, 1)
    assert soft_argmax(prob).item() == pytest.approx(1.75)
    disp = torch.arange(4.0).view(1, 1, 2, 2)  # [[0, 1], [2, 3]]
    weights = torch.zeros(1, 9, 8, 8)
    weights[:, 4] = 1.0  # all weight on the centre: nearest-neighbour upsampling
    up = context_upsample(disp, weights)
    torch.testing.assert_close(up, torch.nn.functional.interpolate(disp, scale_factor=4, mode="nearest"))
    weights = torch.zeros(1, 9, 8, 8)
    weights[:, 5] = 1.0  # the right-hand neighbour (zero padding past the border)
    up = context_upsample(disp, weights)
    assert up[0, 0, 0, 0] == 1.0 and up[0, 0, 0, 7] == 0.0 and up[0, 0, 7, 0] == 3.0


def test_regression_stays_float32_under_cpu_bf16_autocast():
    # CPU autocast leaves softmax in bf16; a bf16 soft-argmax would quantise disparities to 0.25
    # candidates (1 px at full resolution) and blur the training signal of --precision bf16.
    model = _model("lightstereo_s").train()
    torch.manual_seed(1)
    left, right = torch.randn(2, 1, 3, 64, 128)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        disp, disp_4 = model(left, right)
        _, disp_quarter, prob, spx = model._run(left, right)
    assert disp.dtype == disp_4.dtype == disp_quarter.dtype == prob.dtype == spx.dtype == torch.float32
    # The expectation is computed from float32 probabilities: recomputing it in float64 agrees to 1e-4.
    exact = (prob.double() * torch.arange(prob.shape[1], dtype=torch.float64).view(1, -1, 1, 1)).sum(1, keepdim=True)
    assert (disp_quarter.double() - exact).abs().max().item() < 1e-4


def test_variants_are_registered_builders_and_create_model_calls_them(monkeypatch):
    from lightstereo.models import lightstereo as network
    from lightstereo.models.weights import infer_config

    # The builder and create_model build the same network, draw for draw.
    torch.manual_seed(0)
    built = network.lightstereo_s(max_disp=32)
    torch.manual_seed(0)
    created = lightstereo.create_model("lightstereo_s", max_disp=32)
    assert built.config == created.config == lightstereo.model_config("lightstereo_s", max_disp=32)
    assert built.state_dict().keys() == created.state_dict().keys()
    assert all(torch.equal(v, created.state_dict()[k]) for k, v in built.state_dict().items())
    # A new builder, registered with its architecture, is known by its name alone everywhere.
    monkeypatch.setattr(network, "_MODELS", dict(network._MODELS))
    monkeypatch.setattr(network, "_ARCHITECTURES", dict(network._ARCHITECTURES))

    @network.register_model(backbone="mobilenetv2_100", aggregation_blocks=(1, 1, 1), expansion=2)
    def lightstereo_tiny(max_disp=192, pretrained_backbone=False):
        return lightstereo.LightStereo(lightstereo.model_config("lightstereo_tiny", max_disp), pretrained_backbone)

    assert lightstereo.list_models() == sorted([*PARAMS, "lightstereo_tiny"])
    tiny = lightstereo.create_model("lightstereo-tiny", max_disp=32)
    assert tiny.config == lightstereo.LightStereoConfig("lightstereo_tiny", "mobilenetv2_100", (1, 1, 1), 2, 32)
    assert len(tiny.cost_agg.conv0) == 1 and tiny.cost_agg.conv0[0].pwconv[0].out_channels == 8 * 2
    assert infer_config(tiny.state_dict()) == tiny.config
