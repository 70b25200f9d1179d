"""``lightstereo bench``: JSON fields, MAC counting by hand and against the paper, timing helpers."""
from __future__ import annotations

import importlib.util
import json
import re

import pytest
import torch
from torch import nn

from lightstereo.bench import count_macs, plan_rows, summarize, time_calls
from lightstereo.cli import main
from lightstereo.models import create_model


ROW_FIELDS = {"backend", "precision", "median_ms", "p10_ms", "p90_ms", "peak_mem_mb", "params", "macs",
              "mean_abs_diff_px"}


def test_bench_json_has_every_field(tmp_path, capsys):
    out = tmp_path / "b.json"
    rc = main(["bench", "--model", "lightstereo_s", "--weights", "random", "--max-disp", "96", "--height", "64",
               "--width", "128", "--repeat", "1", "--warmup", "0", "--threads", "1", "--backends", "torch,auto",
               "--stages", "--json", str(out), "--cache-dir", str(tmp_path / "cache")])
    text = capsys.readouterr().out
    assert rc == 0
    report = json.loads(out.read_text())
    m = report["machine"]
    for key in ("cpu", "cores", "amx", "avx512_bf16", "versions", "git_commit", "threads"):
        assert key in m
    assert m["threads"] == 1 and "torch" in m["versions"]
    rows = report["rows"]
    assert [r["backend"] for r in rows[:2]] == ["eager", "torch"]
    auto = rows[2]
    assert auto["auto"] is True and auto["backend"] in ("openvino", "onnxruntime", "torch")
    n_params = sum(p.numel() for p in create_model("lightstereo_s", max_disp=96).parameters())
    for r in rows:
        assert ROW_FIELDS <= r.keys(), r
        assert r["p10_ms"] <= r["median_ms"] <= r["p90_ms"] and r["median_ms"] > 0
        assert r["params"] == n_params and r["macs"] == report["model"]["macs"] > 0
        assert r["peak_mem_mb"] is None or r["peak_mem_mb"] >= 0
    assert rows[0]["mean_abs_diff_px"] == 0.0  # the yardstick against itself
    assert rows[1]["mean_abs_diff_px"] < 0.01
    assert set(report["stages"]) == {"backbone", "cost_volume", "aggregation", "regression", "upsampling", "total"}
    assert "| eager | fp32 |" in text and "AMX" in text and "thop-style" in text


class _Tiny(nn.Module):
    def __init__(self):
        super().__init__()
        self.conv = nn.Conv2d(3, 8, 3, stride=2, padding=1, groups=1)
        self.dw = nn.Conv2d(8, 8, 3, padding=1, groups=8)
        self.up = nn.ConvTranspose2d(8, 4, 4, stride=2, padding=1)
        self.bn = nn.BatchNorm2d(4)
        self.fc = nn.Linear(16, 5)

    def forward(self, left, right):
        x = self.bn(self.up(self.dw(self.conv(left))))  # [B, 4, 16, 16]
        y = torch.matmul(x, x.transpose(-1, -2))  # [B, 4, 16, 16] = 16 x 16 @ 16 x 16
        return self.fc(y)


def test_bench_times_the_refinement_beside_the_network(capsys):
    rc = main(["bench", "--weights", "random", "--max-disp", "96", "--height", "64", "--width", "96",
               "--backends", "torch", "--repeat", "2", "--warmup", "0", "--refine"])
    out = capsys.readouterr().out
    assert rc == 0
    line = next(x for x in out.splitlines() if x.startswith("refinement"))
    median, ratio = re.search(r"median ([0-9.]+) ms.*, ([0-9.]+)x the eager", line).groups()
    assert float(median) > 0 and float(ratio) > 0


def test_bench_times_the_denoising_beside_the_network(capsys):
    rc = main(["bench", "--weights", "random", "--max-disp", "96", "--height", "64", "--width", "96",
               "--backends", "torch", "--repeat", "2", "--warmup", "0", "--denoise"])
    out = capsys.readouterr().out
    assert rc == 0 and not any(x.startswith("refinement") for x in out.splitlines())
    line = next(x for x in out.splitlines() if x.startswith("denoising"))
    figures = re.findall(r"median ([0-9.]+) ms \(p10 [0-9.]+, p90 [0-9.]+, ([0-9.]+)x the eager", line)
    assert len(figures) == 2 and all(float(m) > 0 and float(r) > 0 for m, r in figures)
    assert "the two noise gates" in line and "the filter of both views" in line


def test_bench_times_the_fusion_beside_the_network(capsys):
    rc = main(["bench", "--weights", "random", "--max-disp", "96", "--height", "64", "--width", "96",
               "--backends", "torch", "--repeat", "2", "--warmup", "0", "--fuse"])
    out = capsys.readouterr().out
    assert rc == 0 and not any(x.startswith(("refinement", "denoising")) for x in out.splitlines())
    line = next(x for x in out.splitlines() if x.startswith("fusion with SGBM"))
    assert "(--fuse planes, " in line  # the mode predict runs by default with the shipped weights
    median, ratio = re.search(r"median ([0-9.]+) ms.*, ([0-9.]+)x the eager", line).groups()
    assert float(median) > 0 and float(ratio) > 0


def test_count_macs_by_hand():
    got = count_macs(_Tiny(), 16, 16)
    conv = (8 * 8 * 8) * 3 * 9  # out 8x8x8, C_in 3, 3x3
    dw = (8 * 8 * 8) * 1 * 9
    up_true = (8 * 8 * 8) * 4 * 16  # input elements x C_out x 4x4
    matmul = (4 * 16 * 16) * 16
    fc = (4 * 16 * 5) * 16
    assert got["macs"] == conv + dw + up_true + matmul + fc
    up_thop = (4 * 16 * 16) * 8 * 16  # thop: output elements x C_in x 4x4 (4x at stride 2)
    bn = 4 * (4 * 16 * 16)
    assert got["macs_thop_style"] == conv + dw + up_thop + bn + fc


def test_own_macs_equal_torch_flop_counter():
    from torch.utils.flop_counter import FlopCounterMode

    model = create_model("lightstereo_s", max_disp=48).eval()
    x = torch.zeros(1, 3, 64, 96)
    with FlopCounterMode(display=False) as fc, torch.no_grad():
        model(x, x)
    assert count_macs(model, 64, 96)["macs"] == fc.get_total_flops() // 2


def test_thop_style_count_reproduces_the_paper():
    # Paper, Table I: LightStereo-S 22.71 G "FLOPs" (thop MACs) at 1x3x544x960.
    got = count_macs(create_model("lightstereo_s"), 544, 960)["macs_thop_style"]
    assert got / 1e9 == pytest.approx(22.71, abs=0.01)


def test_summarize_and_time_calls():
    s = summarize([5.0, 1.0, 3.0, 2.0, 4.0])
    assert s["median_ms"] == 3.0 and s["p10_ms"] == pytest.approx(1.4) and s["p90_ms"] == pytest.approx(4.6)
    calls = []
    ms = time_calls(lambda a, b: calls.append(1), None, None, repeat=3, warmup=2, device=torch.device("cpu"))
    assert len(ms) == 3 and len(calls) == 5 and all(t >= 0 for t in ms)


def test_plan_rows_filters_precisions():
    rows = plan_rows(["onnxruntime", "openvino"], ["fp32", "bf16"], torch.device("cpu"))
    assert rows == [("eager", "fp32", False), ("onnxruntime", "fp32", False), ("openvino", "fp32", False),
                    ("openvino", "bf16", False)]
    with pytest.raises(ValueError, match="unknown backend"):
        plan_rows(["tensorrt"], None, torch.device("cpu"))


@pytest.mark.parametrize("argv, message", [
    (["--backends", "tensorrt"], "unknown backend"),
    (["--precision", "fp8"], "unknown precision"),
    (["--height", "100"], "multiples of 32"),
    (["--threads", "0"], "--threads must be >= 1"),
    (["--repeat", "0"], "repeat must be >= 1"),
    (["--mode", "fast"], "unknown mode(s) fast"),
])
def test_bench_bad_arguments_exit_2(tmp_path, capsys, argv, message):
    out = tmp_path / "b.json"
    rc = main(["bench", "--weights", "random", "--max-disp", "96", "--height", "64", "--width", "64",
               "--json", str(out)] + argv)
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.skipif(importlib.util.find_spec("openvino") is None, reason="openvino is not installed")
def test_bench_throughput_rows_and_openvino_profile(tmp_path, capsys):
    out = tmp_path / "b.json"
    rc = main(["bench", "--weights", "random", "--max-disp", "96", "--height", "64", "--width", "128", "--repeat", "2",
               "--warmup", "0", "--threads", "2", "--backends", "openvino", "--precision", "fp32",
               "--mode", "latency,throughput", "--profile", "--json", str(out), "--cache-dir", str(tmp_path / "c")])
    text = capsys.readouterr().out
    assert rc == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["backend"], r["mode"]) for r in rows] == [("eager", "latency"), ("openvino", "latency"),
                                                         ("openvino", "throughput")]
    lat, thr = rows[1], rows[2]
    assert lat["requests"] == 1 and thr["requests"] >= 1 and thr["streams"] >= 1
    for r in (lat, thr):
        assert r["pairs_per_s"] == pytest.approx(1e3 / r["median_ms"])
        assert r["mean_abs_diff_px"] < 1e-3  # fp32 either way
        kinds = {p["layer_type"] for p in r["profile"]}
        assert {"Convolution", "GroupConvolution", "Softmax"} <= kinds and all(p["ms"] >= 0 for p in r["profile"])
    assert "throughput" in text and "per-layer counters" in text


def test_bench_pipeline_times_the_default_pipeline_beside_the_network_and_each_stage(capsys):
    assert main(["bench", "--weights", "random", "--max-disp", "48", "--height", "64", "--width", "96",
                 "--backends", "torch", "--repeat", "2", "--warmup", "0", "--pipeline", "96x64,80x48",
                 "--pipeline-backend", "torch"]) == 0
    out = capsys.readouterr().out
    table = out[out.index("default pipeline ("):].splitlines()
    assert "beside the network alone, torch fp32" in table[0]
    header = [c.strip() for c in table[1].strip("|").split("|")]
    assert header[:5] == ["size", "network alone", "pipeline", "ratio", "scale"]
    assert {"rows", "denoise", "network", "refine"} <= set(header[5:])
    assert header[-2:] == ["cpu: network", "cpu: pipeline"]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table[3:5]]
    assert [r[0] for r in rows] == ["96x64", "80x48"] and all(len(r) == len(header) for r in rows)
    for r in rows:
        network, pipeline, ratio = float(r[1]), float(r[2]), float(r[3].rstrip("x"))
        # Figures, not a race: on a shared machine one call of either can take longer (CI once read the
        # network at 292 ms and the pipeline at 207 with no warm-up), so only their consistency is checked.
        assert pipeline > 0 and network > 0 and ratio == pytest.approx(pipeline / network, rel=0.1, abs=0.1)
        assert float(r[-1]) > float(r[-2]) >= 0  # processor time: the pipeline does the network's work and more
    assert table[5].startswith("cpu: processor time per pair over all threads")
    assert main(["bench", "--pipeline", "640by480"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --pipeline expects sizes WIDTHxHEIGHT")
