"""research/scripts/int8_scope.py: the MAC count its rule's 40 % limit rests on, and its link to the shipped scope."""
import pytest
import torch
from torch import nn

ov = pytest.importorskip("openvino")


def test_conv_macs_counts_convolutions_depthwise_and_transposed(tmp_path, load_script):
    h, w = 12, 20
    net = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.Conv2d(8, 8, 3, padding=1, groups=8),
                        nn.ConvTranspose2d(8, 4, 4, stride=2, padding=1)).eval()
    path = tmp_path / "net.onnx"
    torch.onnx.export(net, (torch.zeros(1, 3, h, w),), str(path), dynamo=False)
    script = load_script("int8_scope")
    ops = [op for op in ov.convert_model(str(path)).get_ops() if op.get_type_name() in script.CONV_TYPES]
    macs = sorted(script.conv_macs(op) for op in ops)
    # 3x3 conv: each of 8 x h x w outputs sums 3 x 3 x 3 products; depthwise: 3 x 3; transposed: each of
    # the 8 x h x w inputs meets 4 output channels x 4 x 4 weights.
    assert macs == sorted([8 * h * w * 27, 8 * h * w * 9, 8 * h * w * 4 * 16])


def test_chosen_candidate_is_the_shipped_scope(load_script):
    from lightstereo import export

    module = load_script("int8_scope")
    assert module.CANDIDATES["before + attention"] == export.FLOAT_MODULES
    assert set(module.BEFORE) < set(export.FLOAT_MODULES)
