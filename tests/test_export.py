"""Export to ONNX / OpenVINO / TorchScript: graphs that run elsewhere and match PyTorch."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import torch
from torch import nn

from lightstereo import hardware
from lightstereo.backends import openvino_core
from lightstereo.cli import main
from lightstereo.export import (ExportableStereo, ExportCheckError, build_model, export_model, export_onnx,
                                real_pair, reference_disparity, run_exported)
from lightstereo.models.cost_volume import correlation_volume, correlation_volume_naive

H, W = 64, 128
HAS_OV = importlib.util.find_spec("openvino") is not None


@pytest.fixture(scope="module")
def model():
    # max_disp 96 rather than 48: OpenVINO 2026.4's CPU plugin in bf16 never returns for 12 or 16
    # cost-volume channels (max_disp 48/64), which auto would pick on this CPU.
    m, _, _ = build_model("lightstereo_s", "random", max_disp=96)
    return m


def _ort(path):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def test_real_pair_fits_canvas_and_scales_ground_truth():
    p = real_pair(128, 256)
    assert p.left.shape == p.right.shape == (1, 3, 128, 256)
    # 450 x 375 fitted into 256 x 128: height limits, scale 128 / 375.
    assert p.scale == pytest.approx(round(450 * 128 / 375) / 450)
    h, w = p.disp.shape
    assert (h, w) == (128, round(450 * 128 / 375)) and p.top == 0
    # Cones' disparities reach 55 px; scaled with the image.
    assert np.nanmax(p.disp) == pytest.approx(55 * p.scale, rel=0.02)
    # Right padding replicates the last image column.
    assert torch.equal(p.left[..., w:], p.left[..., w - 1:w].expand(-1, -1, -1, 256 - w))
    wide = real_pair(256, 128)  # width limits: padding goes on top
    assert wide.top == 256 - wide.disp.shape[0] > 0


def test_onnx_dynamic_axes_runs_at_two_sizes_and_matches_pytorch(model, tmp_path):
    path = export_onnx(model, tmp_path / "m.onnx", H, W, dynamic=True)
    sess = _ort(path)
    assert [i.name for i in sess.get_inputs()] == ["left", "right"]
    assert [o.name for o in sess.get_outputs()] == ["disparity"]
    # 64 wide: 16 columns at 1/4 resolution, fewer than the 24 candidates of max_disp 96.
    for h, w, b in ((H, W, 1), (96, 192, 2), (H, 64, 1)):
        pair = real_pair(h, w)
        left, right = pair.left.repeat(b, 1, 1, 1), pair.right.repeat(b, 1, 1, 1)
        ref = reference_disparity(model, left, right)
        got = sess.run(None, {"left": left.numpy(), "right": right.numpy()})[0]
        assert got.shape == (b, 1, h, w)
        assert np.abs(got - ref).max() < 1e-3 and np.abs(got - ref).mean() < 1e-4


class _Correlation(nn.Module):
    def __init__(self, num_disp, fn=correlation_volume):
        super().__init__()
        self.num_disp = num_disp
        self.fn = fn

    def forward(self, left, right):
        return self.fn(left, right, self.num_disp)


def _node_count(module, left, right, path) -> int:
    import onnx

    torch.onnx.export(module, (left, right), str(path), input_names=["l", "r"], output_names=["c"],
                      opset_version=17, dynamo=False, dynamic_axes={"l": {2: "h", 3: "w"}, "r": {2: "h", 3: "w"}})
    return len(onnx.load(str(path)).graph.node)


def test_cost_volume_onnx_graph_has_constant_node_count(tmp_path):
    g = torch.Generator().manual_seed(0)
    left, right = torch.randn(1, 8, 6, 20, generator=g), torch.randn(1, 8, 6, 20, generator=g)
    counts, naive_counts = {}, {}
    for max_disp in (16, 48):
        num_disp = max_disp // 4
        path = tmp_path / f"cv{max_disp}.onnx"
        counts[max_disp] = _node_count(_Correlation(num_disp), left, right, path)
        got = _ort(path).run(None, {"l": left.numpy(), "r": right.numpy()})[0]
        np.testing.assert_allclose(got, correlation_volume_naive(left, right, num_disp).numpy(), atol=1e-5)
        naive_counts[max_disp] = _node_count(_Correlation(num_disp, correlation_volume_naive), left, right,
                                             tmp_path / f"naive{max_disp}.onnx")
    assert counts[16] == counts[48], counts
    # The count is sensitive: the per-disparity loop's graph grows with the range.
    assert naive_counts[48] > naive_counts[16] + 8 * 4, naive_counts


def test_cost_volume_exported_at_one_size_is_exact_at_others(tmp_path):
    # Exported once (20 wide, 12 candidates) with dynamic batch, height and width; run at a width below
    # the number of candidates, at one column, at an odd size and with batch 3, in ONNX Runtime and OpenVINO.
    import onnx

    num_disp = 12
    path = tmp_path / "cv.onnx"
    g = torch.Generator().manual_seed(0)
    example = torch.randn(1, 8, 6, 20, generator=g), torch.randn(1, 8, 6, 20, generator=g)
    torch.onnx.export(_Correlation(num_disp), example, str(path), input_names=["l", "r"], output_names=["c"],
                      opset_version=17, dynamo=False,
                      dynamic_axes={n: {0: "b", 2: "h", 3: "w"} for n in ("l", "r", "c")})
    runners = [lambda f: _ort(path).run(None, f)[0]]
    if HAS_OV:
        compiled = openvino_core().compile_model(str(path), "CPU", {"INFERENCE_PRECISION_HINT": "f32"})
        runners.append(lambda f: np.asarray(compiled(f)[0]))
    for shape in ((1, 8, 6, 20), (2, 8, 5, 7), (3, 8, 3, 1), (1, 8, 7, 33)):
        left, right = torch.randn(*shape, generator=g), torch.randn(*shape, generator=g)
        ref = correlation_volume_naive(left, right, num_disp).numpy()
        for run in runners:
            got = run({"l": left.numpy(), "r": right.numpy()})
            assert got.shape == ref.shape
            np.testing.assert_allclose(got, ref, atol=1e-5)


def test_cost_volume_graph_never_builds_a_width_by_width_matrix(tmp_path):
    # At W = 240, D = 48 (960 pixels at 1/4 resolution) no tensor of the graph holds more than the
    # 2 W D products per row of the tiles (shapes from ONNX shape inference on a static export).
    import onnx

    num_disp, (b, c, h, w) = 48, (1, 4, 2, 240)
    path = tmp_path / "cv.onnx"
    torch.onnx.export(_Correlation(num_disp), (torch.zeros(b, c, h, w), torch.zeros(b, c, h, w)), str(path),
                      input_names=["l", "r"], output_names=["c"], opset_version=17, dynamo=False)
    graph = onnx.shape_inference.infer_shapes(onnx.load(str(path))).graph
    shapes = {v.name: [d.dim_value if d.HasField("dim_value") else None for d in v.type.tensor_type.shape.dim]
              for v in list(graph.value_info) + list(graph.output)}
    matmul = [shapes[n.output[0]] for n in graph.node if n.op_type == "MatMul"]
    assert matmul == [[b * h, w // num_disp, num_disp, 2 * num_disp]]
    # Only the feature-sized pads' shapes stay unknown to the inference (their widths are computed).
    sizes = [int(np.prod(s)) for s in shapes.values() if None not in s]
    assert len(sizes) > 10 and max(sizes) == 2 * b * h * w * num_disp < b * h * w * w


def test_export_model_checks_and_writes_onnx(model, tmp_path):
    out = tmp_path / "sub" / "m.onnx"
    report = export_model(model, "onnx", out, H, W, dynamic=True)
    assert out.is_file() and report["files"] == [str(out)]
    assert [(c["height"], c["width"]) for c in report["checks"]] == [(H, W), (96, 192)]
    assert all(c["mean_abs_diff_px"] < 1e-4 for c in report["checks"])
    assert sorted(p.name for p in out.parent.iterdir()) == ["m.onnx"]  # no staging left behind


def test_exported_confidence_variant_equals_infer(model, tmp_path):
    pair = real_pair(H, W)
    with torch.no_grad():
        disp, conf = model.infer(pair.left, pair.right)
        d2, c2 = ExportableStereo(model, "fp32", with_confidence=True)(pair.left, pair.right)
    assert torch.equal(disp, d2) and torch.equal(conf, c2)


def test_pt2_dynamic_round_trip_is_exact(model, tmp_path):
    out = tmp_path / "m.pt2"
    report = export_model(model, "pt2", out, H, W, dynamic=True)
    assert report["files"] == [str(out)]
    assert [(c["height"], c["width"]) for c in report["checks"]] == [(H, W), (96, 192)]
    assert all(c["max_abs_diff_px"] == 0.0 for c in report["checks"])
    left = torch.cat([real_pair(H, 160).left] * 3)  # another batch and width
    right = torch.cat([real_pair(H, 160).right] * 3)
    np.testing.assert_array_equal(run_exported(out, "pt2", left, right), reference_disparity(model, left, right))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pt2"]
    # Widths up to max_disp (96) have one tile of candidates: refused before any export.
    with pytest.raises(ValueError, match=r"needs a width above max_disp \(96 px\): export at --width 128"):
        export_model(model, "pt2", tmp_path / "n.pt2", H, 96, dynamic=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.pt2"]


def test_pt2_static_is_specialised_to_its_size(model, tmp_path):
    out = tmp_path / "m.pt2"
    report = export_model(model, "pt2", out, H, W, precision="bf16")
    assert [(c["height"], c["width"]) for c in report["checks"]] == [(H, W)]
    assert 0 < report["checks"][0]["mean_abs_diff_px"] < 0.1  # really bf16, within its tolerance
    pair = real_pair(96, 192)
    with pytest.raises(Exception):
        run_exported(out, "pt2", pair.left, pair.right)


def test_torchscript_refused_in_one_line_where_pytorch_removed_it(model, tmp_path, monkeypatch):
    from lightstereo import export as E

    monkeypatch.delattr(torch.jit, "trace", raising=False)
    with pytest.raises(ValueError, match=r"TorchScript was removed from PyTorch 2\.16 .*--format pt2"):
        export_model(model, "torchscript", tmp_path / "m.pt", H, W)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="TorchScript was removed"):
        E.require_torchscript()


@pytest.mark.skipif(not hasattr(torch.jit, "trace"), reason="this PyTorch has no TorchScript (removed in 2.16)")
def test_torchscript_round_trip_is_exact(model, tmp_path):
    out = tmp_path / "m.pt"
    report = export_model(model, "torchscript", out, H, W)
    assert report["checks"][0]["max_abs_diff_px"] == 0.0
    pair = real_pair(96, 192)
    np.testing.assert_array_equal(run_exported(out, "torchscript", pair.left, pair.right),
                                  reference_disparity(model, pair.left, pair.right))


@pytest.mark.skipif(not HAS_OV, reason="openvino is not installed")
def test_openvino_export_and_inference_match_pytorch(model, tmp_path):
    out = tmp_path / "m.xml"
    report = export_model(model, "openvino", out, H, W, dynamic=True)
    assert sorted(report["files"]) == sorted([str(out), str(out.with_suffix(".bin"))])
    assert all(c["mean_abs_diff_px"] < 1e-4 for c in report["checks"])
    for h, w in ((96, 192), (H, 64)):  # 64 wide: fewer columns at 1/4 resolution than candidates
        pair = real_pair(h, w)
        got = run_exported(out, "openvino", pair.left, pair.right, threads=1)
        ref = reference_disparity(model, pair.left, pair.right)
        assert got.shape == ref.shape and np.abs(got - ref).max() < 1e-3


@pytest.mark.skipif(not HAS_OV, reason="openvino is not installed")
def test_openvino_bf16_export_within_reduced_precision_tolerance(model, tmp_path):
    report = export_model(model, "openvino", tmp_path / "b.xml", H, W, precision="bf16")
    diff = report["checks"][0]["mean_abs_diff_px"]
    assert 0 < diff < 0.1  # really ran in bf16 (not bit-equal), and close


def test_over_tolerance_refused_and_nothing_written(model, tmp_path):
    out = tmp_path / "m.onnx"
    with pytest.raises(ExportCheckError, match="tolerance"):
        export_model(model, "onnx", out, H, W, precision="fp16", tolerance=0.0)
    assert list(tmp_path.iterdir()) == []


def test_cli_export_prints_differences(tmp_path, capsys):
    out = tmp_path / "m.onnx"
    rc = main(["export", "--model", "lightstereo_s", "--weights", "random", "--max-disp", "96", "--format", "onnx",
               "--out", str(out), "--height", str(H), "--width", str(W)])
    text = capsys.readouterr().out
    assert rc == 0 and out.is_file()
    assert "max abs diff" in text and "mean abs diff" in text and f"{H}x{W}" in text


@pytest.mark.parametrize("argv, message", [
    (["--format", "onnx", "--height", "50"], "multiples of 32"),
    (["--format", "onnx", "--precision", "bf16"], "onnx export supports precision"),
    (["--format", "onnx", "--precision", "fp16", "--tolerance", "0"], "tolerance 0 px"),
    (["--format", "onnx", "--tolerance", "-1"], "--tolerance must be >= 0"),
])
def test_cli_export_errors_exit_2_without_output(tmp_path, capsys, argv, message):
    out = tmp_path / "m.onnx"
    base = ["export", "--model", "lightstereo_s", "--weights", "random", "--max-disp", "96", "--out", str(out),
            "--height", str(H), "--width", str(W)]
    rc = main(base + argv)
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.startswith("error: ") and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_openvino_needs_xml_suffix(model, tmp_path):
    with pytest.raises(ValueError, match=r"\.xml"):
        export_model(model, "openvino", tmp_path / "m.onnx", H, W)


# ------------------------------------------------------------------------------------------- int8

HAS_NNCF = importlib.util.find_spec("nncf") is not None


@pytest.fixture(scope="module")
def trained():
    # The shipped weights: int8's error on the Cones pair is only meaningful for a trained network.
    m, _, is_trained = build_model("lightstereo_s", None, max_disp=192)
    if not is_trained:
        pytest.skip("no shipped weights in this installation")
    return m


def _ov_graph(model, tmp_path, h=H, w=W):
    import openvino as ov

    path = export_onnx(model, tmp_path / "g.onnx", h, w)
    return ov.convert_model(str(path))


@pytest.mark.skipif(not HAS_OV, reason="openvino is not installed")
def test_int8_exact_scope_is_the_functional_code_between_modules(model, tmp_path):
    from lightstereo.export import int8_exact_scope

    graph = _ov_graph(model, tmp_path)
    scope = set(int8_exact_scope(graph))
    types = {op.get_friendly_name(): op.get_type_name() for op in graph.get_ops()}
    kinds = {types[n] for n in scope}
    # The correlation (one MatMul in the whole network), the softmax, the soft-argmax and the upsampling.
    assert {"MatMul", "Softmax", "ReduceSum", "Multiply", "Reshape"} <= kinds
    # The upsampling broadcasts each neighbour over its 4x4 block: no full-resolution nearest copy.
    assert "Interpolate" not in kinds
    assert [n for n, t in types.items() if t == "MatMul"] == ["/MatMul"] and "/MatMul" in scope
    # No convolution of the backbone, the aggregation or the upsampling-weight branch is kept out.
    assert not kinds & {"Convolution", "GroupConvolution", "ConvolutionBackpropData"}
    assert all(n.startswith("/") and n.count("/") == 1 for n in scope)


@pytest.mark.skipif(not (HAS_OV and HAS_NNCF), reason="openvino and nncf are needed")
def test_int8_quantises_convolutions_and_never_the_exact_scope(trained, tmp_path):
    from lightstereo.export import calibration_pairs, int8_exact_scope, int8_float_scope, quantize_openvino_int8

    graph = _ov_graph(trained, tmp_path)
    exact, kept = set(int8_exact_scope(graph)), set(int8_float_scope(graph))
    assert exact < kept and any(n.startswith("/backbone/conv_stem/") for n in kept)
    quantised = quantize_openvino_int8(graph, calibration_pairs(H, W, count=3))
    fq = [op for op in quantised.get_ops() if op.get_type_name() == "FakeQuantize"]
    consumers = {t.get_node().get_friendly_name() for op in fq for t in op.output(0).get_target_inputs()}
    assert len(fq) > 50 and not consumers & kept  # most convolutions' inputs (S has 120), none of the float scope
    # The aggregation's and the backbone's later convolutions are quantised; the attention gates stay float.
    assert any(n.startswith("/cost_agg/conv1/") for n in consumers)
    assert any(n.startswith("/backbone/block4/") for n in consumers)
    assert any(n.startswith("/cost_agg/att0/") for n in kept)


@pytest.mark.skipif(not (HAS_OV and HAS_NNCF), reason="openvino and nncf are needed")
def test_openvino_int8_export_stays_within_tolerance_of_fp32(trained, tmp_path):
    out = tmp_path / "q.xml"
    report = export_model(trained, "openvino", out, H, W, precision="int8")
    # Checked against eager fp32 on the Cones pair at 64x128 (disparities up to 19 px): within int8's
    # 1 px guard, and really quantised (not bit-equal).
    diff = report["checks"][0]["mean_abs_diff_px"]
    assert 0 < diff < 1.0 and report["tolerance_px"] == 1.0
    pair = real_pair(H, W)
    got = run_exported(out, "openvino", pair.left, pair.right, threads=1)
    ref = reference_disparity(trained, pair.left, pair.right)
    assert np.abs(pair.crop(got[0, 0]) - pair.crop(ref[0, 0])).mean() == pytest.approx(diff, abs=1e-4)
    from lightstereo.export import openvino_file_precision

    assert openvino_file_precision(openvino_core().read_model(str(out))) == "int8"


def test_int8_is_openvino_only(model, tmp_path):
    for fmt in ("onnx", "pt2", "torchscript"):
        with pytest.raises(ValueError, match="supports precision"):
            export_model(model, fmt, tmp_path / "m.x", H, W, precision="int8")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------ bf16 where oneDNN's kernel would hang

@pytest.fixture()
def native_bf16(monkeypatch):
    """Pretend to be an AMX CPU; any real compile in bf16 after this would be a test bug, so forbid it."""
    from lightstereo import export as E

    monkeypatch.setattr(hardware, "cpu_flags", lambda: {"avx512_bf16", "amx_bf16", "amx_tile"})

    def no_export(*args, **kwargs):
        raise AssertionError("the refusal must come before any export or compile")
    monkeypatch.setattr(E, "export_onnx", no_export)
    monkeypatch.setattr(E, "export_openvino", no_export)


@pytest.mark.parametrize("max_disp, narrow", [(48, "12"), (64, "16"), (32, "8, 16")])
def test_openvino_bf16_export_refused_at_once_where_it_would_hang(native_bf16, tmp_path, max_disp, narrow):
    m, _, _ = build_model("lightstereo_s", "random", max_disp=max_disp)
    out = tmp_path / "b.xml"
    with pytest.raises(ValueError, match=f"at max_disp {max_disp} would hang.*has {narrow}\\).*fp32 or int8"):
        export_model(m, "openvino", out, H, W, precision="bf16")
    assert list(tmp_path.iterdir()) == []


def test_cli_bf16_export_refusal_is_one_line(native_bf16, tmp_path, capsys):
    rc = main(["export", "--model", "lightstereo_s", "--weights", "random", "--max-disp", "64", "--format",
               "openvino", "--precision", "bf16", "--out", str(tmp_path / "b.xml"), "--height", "64", "--width", "128"])
    err = capsys.readouterr().err
    assert rc == 2 and "would hang" in err and "--precision fp32" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not HAS_OV, reason="openvino is not installed")
def test_bf16_ir_with_narrow_depthwise_refused_before_compile(monkeypatch, tmp_path):
    from lightstereo.export import check_openvino_bf16_graph, export_openvino, openvino_narrow_depthwise

    m, _, _ = build_model("lightstereo_s", "random", max_disp=64)
    out = export_openvino(m, tmp_path / "b.xml", H, W, precision="bf16")  # writes; compiles nothing
    graph = openvino_core().read_model(str(out))
    assert openvino_narrow_depthwise(graph) == [16]  # MSCA at 1/4: max_disp / 4 channels
    monkeypatch.setattr(hardware, "cpu_flags", lambda: {"avx2"})
    check_openvino_bf16_graph(graph)  # runs as fp32 there: nothing to refuse
    monkeypatch.setattr(hardware, "cpu_flags", lambda: {"avx512_bf16"})
    pair = real_pair(H, W)
    with pytest.raises(ValueError, match="would hang on this CPU"):
        run_exported(out, "openvino", pair.left, pair.right)
