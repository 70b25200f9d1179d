"""Export to ONNX, OpenVINO IR, torch.export (``.pt2``) and TorchScript, checked against PyTorch on a
real stereo pair.

Every exported graph takes two inputs, ``left`` and ``right`` (float32 ``[B, 3, H, W]``, ImageNet-normalised,
H and W multiples of 32) and gives one output, ``disparity`` (float32 ``[B, 1, H, W]``, pixels). Reduced
precision lives inside the graph: the inputs and the output stay float32.

After writing, :func:`export_model` runs the exported file on the built-in Middlebury Cones pair (resized and
padded to the export size, and at a second size when the axes are dynamic) and compares it with eager
fp32 PyTorch; over the tolerance, the file is removed and :class:`ExportCheckError` is raised.

``pt2`` is PyTorch's own deployable format (an ``ExportedProgram``, ``torch.export.save``; load it with
``torch.export.load(path).module()``). TorchScript was removed from PyTorch 2.16: ``torchscript`` works
with earlier releases and is refused, with that said, by later ones.
"""
from __future__ import annotations

import contextlib
import logging
import os
import re
import shutil
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .models.stages import staged_forward
from .models.heads import context_upsample, peak_confidence
from .models.lightstereo import IMAGENET_MEAN, IMAGENET_STD, SIZE_MULTIPLE

FORMATS = ("onnx", "openvino", "pt2", "torchscript")
PRECISIONS = ("fp32", "fp16", "bf16", "int8")
# Which precisions each format can hold (ONNX bf16 has no CPU runtime to verify it with; int8 is
# OpenVINO's post-training quantisation, see :func:`quantize_openvino_int8`).
FORMAT_PRECISIONS = {"onnx": ("fp32", "fp16"), "openvino": ("fp32", "fp16", "bf16", "int8"),
                     "pt2": ("fp32", "fp16", "bf16"), "torchscript": ("fp32", "fp16", "bf16")}
# Largest height and width (pixels) a dynamic pt2 export accepts; its symbolic axes need a bound.
PT2_MAX_SIDE = 8192
# Mean absolute disparity difference allowed against eager fp32 PyTorch (pixels). int8's is a guard against
# a broken quantisation (the first int8 path was 2.3 px off at 544x960), not its accuracy: that is measured
# by `lightstereo bench` (docs/benchmarks.md); on small inputs (64x128) int8 is about 0.5 px off.
TOLERANCE_PX = {"fp32": 0.01, "fp16": 0.1, "bf16": 0.1, "int8": 1.0}
OPSET = 17
ASSETS = Path(__file__).resolve().parent / "assets" / "cones"
_DTYPES = {"fp32": torch.float32, "fp16": torch.float16, "bf16": torch.bfloat16}
# OpenVINO's names for the runtime precision hint.
OV_PRECISION = {"fp32": "f32", "fp16": "f16", "bf16": "bf16"}


class ExportCheckError(ValueError):
    """The exported model disagrees with PyTorch beyond the tolerance (the file was removed)."""


# ------------------------------------------------------------------------------------------ the pair

@dataclass
class RealPair:
    """The built-in Cones pair fitted into an ``H x W`` canvas.

    The images are scaled by ``scale`` (aspect kept) to fit, then padded on the top and the right by
    edge replication, as :func:`lightstereo.padding.pad_to_multiple` pads.

    Attributes:
        left, right: ImageNet-normalised float32 ``[1, 3, H, W]``.
        disp: ground-truth disparity of the scaled image, float32 ``[h, w]`` pixels, NaN where unknown.
        valid: bool ``[h, w]``: ground truth known and visible in both views.
        top: rows of padding above the image; the image is ``[top:top + h, :w]``.
        scale: resize factor applied to the original 450 x 375 pair (disparities scaled by it).
    """

    left: torch.Tensor
    right: torch.Tensor
    disp: np.ndarray
    valid: np.ndarray
    top: int
    scale: float
    size: tuple[int, int] = field(default=(0, 0))

    def crop(self, x: np.ndarray) -> np.ndarray:
        """The image region of a ``[..., H, W]`` array."""
        h, w = self.disp.shape
        return x[..., self.top:self.top + h, :w]


def normalize_image(img: np.ndarray) -> torch.Tensor:
    """uint8 RGB ``[H, W, 3]`` -> ImageNet-normalised float32 ``[1, 3, H, W]``."""
    x = torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1).float().div_(255.0)
    mean = torch.tensor(IMAGENET_MEAN).view(3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(3, 1, 1)
    return ((x - mean) / std).unsqueeze(0)


def real_pair(height: int, width: int) -> RealPair:
    """The built-in Cones pair resized (aspect kept) and padded to exactly ``height x width``."""
    import cv2

    from .data.io import read_image, read_pfm

    check_size(height, width)
    left = read_image(ASSETS / "im0.png")[..., :3]
    right = read_image(ASSETS / "im1.png")[..., :3]
    gt = read_pfm(ASSETS / "disp0GT.pfm").astype(np.float32)
    mask = read_image(ASSETS / "mask0nocc.png")
    h0, w0 = left.shape[:2]
    scale = min(height / h0, width / w0)
    h, w = min(height, max(1, round(h0 * scale))), min(width, max(1, round(w0 * scale)))
    left = cv2.resize(left, (w, h), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    right = cv2.resize(right, (w, h), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    # Nearest for the ground truth: averaging across a depth edge would invent disparities.
    gt = cv2.resize(np.where(np.isfinite(gt), gt, np.nan), (w, h), interpolation=cv2.INTER_NEAREST) * (w / w0)
    mask = cv2.resize(mask.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    valid = np.isfinite(gt) & (gt > 0) & (mask == 255)
    top = height - h
    pad = (0, width - w, top, 0)
    lt = F.pad(normalize_image(left), pad, mode="replicate")
    rt = F.pad(normalize_image(right), pad, mode="replicate")
    return RealPair(lt, rt, gt.astype(np.float32), valid, top, w / w0, (height, width))


def check_size(height: int, width: int) -> None:
    if height <= 0 or width <= 0 or height % SIZE_MULTIPLE or width % SIZE_MULTIPLE:
        raise ValueError(f"height and width must be positive multiples of {SIZE_MULTIPLE}, got {height}x{width}")


# ------------------------------------------------------------------------------------ the graph

class ExportableStereo(nn.Module):
    """The network as it is exported: float32 in, float32 disparity (and optionally confidence) out.

    Args:
        model: a :class:`~lightstereo.models.LightStereo` (already folded/optimised if wanted).
        precision: ``fp32``, ``fp16`` or ``bf16``: the dtype the network runs in inside the graph.
        with_confidence: also return the confidence ``[B, 1, H, W]`` (the backends' internal variant;
            ``lightstereo export`` writes the one-output graph).
    """

    def __init__(self, model: nn.Module, precision: str = "fp32", with_confidence: bool = False) -> None:
        super().__init__()
        if precision not in _DTYPES:
            raise ValueError(f"unknown precision {precision!r}; choose from {', '.join(_DTYPES)}")
        self.dtype = _DTYPES[precision]
        self.model = model.to(self.dtype) if self.dtype != torch.float32 else model
        self.with_confidence = with_confidence

    def forward(self, left: torch.Tensor, right: torch.Tensor):
        disp, _, prob, spx = staged_forward(self.model, left, right, self.dtype)
        if not self.with_confidence:
            return disp
        return disp, context_upsample(peak_confidence(prob), spx).clamp(0, 1)


def _output_names(with_confidence: bool) -> list[str]:
    return ["disparity", "confidence"] if with_confidence else ["disparity"]


def export_onnx(model: nn.Module, path: str | os.PathLike, height: int, width: int, *, dynamic: bool = False,
                precision: str = "fp32", with_confidence: bool = False, opset: int = OPSET, batch: int = 1) -> Path:
    """Write an ONNX graph (legacy TorchScript-based exporter: robust with dynamic H/W).

    Args:
        model: the network in eval mode.
        path: output ``.onnx`` file (written in place: wrap with ``atomic_path`` for atomicity).
        height, width: the example size (pixels, multiples of 32); the fixed size unless ``dynamic``.
        dynamic: batch, height and width become symbolic axes.
        precision: ``fp32`` or ``fp16`` (inside the graph; inputs/outputs stay float32).
        with_confidence: add the ``confidence`` output.
        batch: example (and, unless ``dynamic``, fixed) batch size.
    """
    check_size(height, width)
    wrapper = ExportableStereo(model, precision, with_confidence).eval()
    example = (torch.zeros(batch, 3, height, width), torch.zeros(batch, 3, height, width))
    names = _output_names(with_confidence)
    axes = None
    if dynamic:
        dims = {0: "batch", 2: "height", 3: "width"}
        axes = {n: dims for n in ("left", "right", *names)}
    with warnings.catch_warnings(), torch.no_grad():
        # The tracer warns about every Python bool/int taken from a shape (all are shape-generic here).
        warnings.simplefilter("ignore")
        torch.onnx.export(wrapper, example, str(path), input_names=["left", "right"], output_names=names,
                          dynamic_axes=axes, opset_version=opset, do_constant_folding=True, dynamo=False)
    return Path(path)


def export_openvino(model: nn.Module, path: str | os.PathLike, height: int, width: int, *, dynamic: bool = False,
                    precision: str = "fp32", with_confidence: bool = False,
                    calibration: list[tuple[np.ndarray, np.ndarray]] | None = None) -> Path:
    """Write OpenVINO IR (``path`` = ``.xml``, weights beside it in ``.bin``), converted from ONNX.

    ``fp16`` stores the weights in fp16; ``int8`` is the fp32 graph quantised by
    :func:`quantize_openvino_int8` (calibrated on ``calibration``, default :func:`calibration_pairs` at
    ``height x width``). The runtime precision is not a property of the IR: OpenVINO's CPU plugin picks
    bf16 by itself on CPUs with native bf16 (AMX or AVX512_BF16) unless told
    ``INFERENCE_PRECISION_HINT=f32``. The precision the file was exported and checked with is recorded in
    its rt_info (``lightstereo/precision``); :func:`run_exported` and the backends compile with it.
    """
    import openvino as ov

    path = Path(path)
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = Path(tmp) / "model.onnx"
        # The ONNX graph stays fp32: OpenVINO applies the reduced precision at compile time.
        export_onnx(model, onnx_path, height, width, dynamic=dynamic, with_confidence=with_confidence)
        ov_model = ov.convert_model(str(onnx_path))
    if precision == "int8":
        if calibration is None:
            config = getattr(model, "config", None)
            calibration = calibration_pairs(height, width, max_disp=getattr(config, "max_disp", 192))
        ov_model = quantize_openvino_int8(ov_model, calibration)
    ov_model.set_rt_info(precision, ["lightstereo", "precision"])
    ov.save_model(ov_model, str(path), compress_to_fp16=precision == "fp16")
    return path


OPENVINO_MODES = ("latency", "throughput")


def openvino_config(precision: str, threads: int | None = None, mode: str = "latency") -> dict:
    """CPU ``compile_model`` properties for a precision (f32 must be asked for: see :func:`export_openvino`).

    Args:
        precision: ``fp32``, ``fp16``, ``bf16`` or ``int8``.
        threads: ``INFERENCE_NUM_THREADS`` (None: OpenVINO's default, every core).
        mode: ``latency`` (one stream: each call uses every thread) or ``throughput`` (OpenVINO's
            THROUGHPUT hint: several streams, each call on a share of the threads, for requests in flight
            at once).
    """
    if mode not in OPENVINO_MODES:
        raise ValueError(f"unknown OpenVINO mode {mode!r}; choose from {', '.join(OPENVINO_MODES)}")
    # fp16 IR holds fp16 weights; CPUs without AMX-FP16 run it in f32, so ask for that rather than
    # let the plugin fall to bf16. int8: the quantised convolutions run in int8 whatever the hint;
    # the rest (the exact scope of quantize_openvino_int8) must stay f32, not fall to bf16.
    config: dict = {"PERFORMANCE_HINT": mode.upper(),
                    "INFERENCE_PRECISION_HINT": "bf16" if precision == "bf16" else "f32"}
    if threads:
        config["INFERENCE_NUM_THREADS"] = int(threads)
    return config


# ------------------------------------------------------------------------------------------- int8

# The legacy ONNX exporter names every node after the module scope it ran in ("/cost_agg/att0/Mul",
# "/backbone/conv_stem/Conv"); nodes of the functional code between the modules (staged_forward, the
# cost volume, the heads) get a one-level name ("/MatMul", "/Softmax", "/Mul_4"). Those are exactly the
# parts that must stay exact under int8: the correlation (its pads, MatMul and gathers), both softmaxes,
# the soft-argmax and the context upsampling. Quantising them is what made the first int8 path 2.3 px off
# eager fp32 (+46 points of bad-2 on the Cones pair at 544x960): the 9-neighbour upsampling then mixes
# disparities rounded to 1/255 of their range (0.75 px steps at max_disp 192), the soft-argmax weights
# rounded probabilities, and the correlation rounded features.
EXACT_SCOPE_NAME = re.compile(r"/[A-Za-z]+(_\d+)?")
# Modules also kept in float: the aggregation's last level at 1/4 resolution, whose sum is the softmax's
# logits, the backbone's first stages, whose features feed the correlation, and the MSCA attention of
# every aggregation level, whose gates multiply the cost volume. Chosen by research/scripts/int8_scope.py's rule on
# held-out synthetic pairs of every family (544x960, 7 pairs; no real pair): 0.551 px mean off eager fp32
# with 28 % of the convolutions' MACs in float, against 0.598 px without the attention (24 %), 1.030 px
# with only the exact scope float; the backbone's block 3 (37 %), the upsampling-weight branch (34 %)
# and the FPN (41 %, over the rule's 40 % limit) gave 0.595, 0.591 and 0.570 px. See docs/benchmarks.md.
FLOAT_MODULES = ("backbone/conv_stem", "backbone/bn1", "backbone/block0", "backbone/block1", "backbone/block2",
                 "cost_agg/conv0", "cost_agg/redir1", "cost_agg/conv6", "cost_agg/Add_1", "cost_agg/Relu_1",
                 "cost_agg/att0", "cost_agg/att2", "cost_agg/att4")
_STRUCTURAL_OPS = {"Constant", "Parameter", "Result"}
# Scene families of the calibration pairs (lightstereo.data.synthetic.LAYOUTS), taken in turn.
CALIBRATION_LAYOUTS = ("default", "driving", "room")


def int8_exact_scope(ov_model) -> list[str]:
    """Friendly names of the functional nodes that must stay exact under int8 (see ``EXACT_SCOPE_NAME``)."""
    return sorted(op.get_friendly_name() for op in ov_model.get_ops()
                  if op.get_type_name() not in _STRUCTURAL_OPS and EXACT_SCOPE_NAME.fullmatch(op.get_friendly_name()))


def int8_float_scope(ov_model) -> list[str]:
    """Every node :func:`quantize_openvino_int8` keeps in float: the exact scope and :data:`FLOAT_MODULES`."""
    prefixes = tuple(f"/{m}/" for m in FLOAT_MODULES)
    whole = {f"/{m}" for m in FLOAT_MODULES}
    modules = [op.get_friendly_name() for op in ov_model.get_ops() if op.get_type_name() not in _STRUCTURAL_OPS
               and (op.get_friendly_name().startswith(prefixes) or op.get_friendly_name() in whole)]
    return sorted(set(int8_exact_scope(ov_model)) | set(modules))


def calibration_pairs(height: int, width: int, count: int = 9, max_disp: int = 192,
                      seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """ImageNet-normalised float32 ``[1, 3, H, W]`` pairs for int8 calibration: synthetic scenes.

    The families of :data:`CALIBRATION_LAYOUTS` (layered objects, driving, rooms) in turn, disparities over
    the network's whole range (``max_disp`` pixels). No real image is used, so the built-in Cones pair that
    checks an export stays unseen.
    """
    from .data.synthetic import SyntheticStereo

    pairs = []
    for i in range(count):
        ds = SyntheticStereo(num_samples=count, height=height, width=width, max_disp=min(max_disp, width // 2),
                             seed=seed, layout=CALIBRATION_LAYOUTS[i % len(CALIBRATION_LAYOUTS)])
        s = ds[i]
        pairs.append((normalize_image(s["left"]).numpy(), normalize_image(s["right"]).numpy()))
    return pairs


def quantize_openvino_int8(ov_model, calibration: list[tuple[np.ndarray, np.ndarray]], batch: int = 1):
    """Post-training int8 quantisation (NNCF) of an fp32 ``ov.Model`` of the network.

    The convolutions of the backbone, the aggregation and the upsampling-weight branch are quantised
    (weights symmetric per output channel, activations asymmetric per tensor: NNCF's ``MIXED`` preset, with
    activation ranges from the mean of the per-pair quantiles rather than of the extremes); the nodes of
    :func:`int8_float_scope` stay float: the correlation, softmaxes, soft-argmax and context upsampling,
    and the few modules of :data:`FLOAT_MODULES`.

    Args:
        ov_model: the converted fp32 graph (inputs ``left`` and ``right``).
        calibration: ``(left, right)`` float32 ``[1, 3, H, W]`` arrays at the graph's size.
        batch: the graph's batch size (each calibration pair is repeated to it).

    Raises:
        ValueError: NNCF is not installed, or no calibration pair is given.
    """
    try:
        import nncf
    except ImportError as exc:
        raise ValueError("int8 needs NNCF: pip install 'lightstereo[int8]' (or pip install nncf)") from exc
    if not calibration:
        raise ValueError("int8 quantisation needs at least one calibration pair")
    dataset = nncf.Dataset([{"left": np.repeat(left, batch, 0), "right": np.repeat(right, batch, 0)}
                            for left, right in calibration])
    from nncf.quantization.advanced_parameters import AdvancedQuantizationParameters
    from nncf.quantization.range_estimator import RangeEstimatorParametersSet

    # Quantiles: one bright specular patch in one pair must not set a whole layer's step.
    advanced = AdvancedQuantizationParameters(
        activations_range_estimator_params=RangeEstimatorParametersSet.MEAN_QUANTILE)
    logger = nncf.nncf_logger
    levels = (logger.level, [h.level for h in logger.handlers])
    # NNCF logs a line per node it leaves unquantised (hundreds here); its progress bars stay.
    nncf.set_log_level(logging.WARNING)
    try:
        return nncf.quantize(ov_model, dataset, subset_size=len(calibration), preset=nncf.QuantizationPreset.MIXED,
                             ignored_scope=nncf.IgnoredScope(names=int8_float_scope(ov_model)),
                             advanced_parameters=advanced)
    finally:
        logger.setLevel(levels[0])
        for handler, level in zip(logger.handlers, levels[1]):
            handler.setLevel(level)


def openvino_narrow_depthwise(ov_model) -> list[int]:
    """Channel counts of an OpenVINO graph's depthwise convolutions narrower than oneDNN's bf16 kernel allows.

    A depthwise ``GroupConvolution`` has weights ``[G, 1, 1, kh, kw]``, G = channels; see
    :func:`lightstereo.hardware.openvino_bf16_hazard` for the kernel it must not meet.
    """
    from .models.layers import BF16_DEPTHWISE_MIN_CHANNELS

    out = set()
    for op in ov_model.get_ops():
        if op.get_type_name() != "GroupConvolution":
            continue
        shape = op.input(1).get_partial_shape()
        if shape.rank.is_static and shape.rank.get_length() == 5 and shape.is_static:
            g, cout, cin = (int(d) for d in shape.to_shape()[:3])
            if cout == cin == 1 and g < BF16_DEPTHWISE_MIN_CHANNELS:
                out.add(g)
    return sorted(out)


def check_openvino_bf16_graph(ov_model) -> None:
    """Refuse to compile an OpenVINO graph in bf16 where oneDNN's narrow depthwise kernel would hang.

    Raises:
        ValueError: the CPU runs bf16 natively and the graph has depthwise convolutions of fewer than 24
            channels (one line: why, and what to use instead).
    """
    from .hardware import has_native_bf16

    narrow = openvino_narrow_depthwise(ov_model)
    if narrow and has_native_bf16():
        raise ValueError(f"OpenVINO bf16 would hang on this CPU: oneDNN's bf16 depthwise kernel never returns "
                         f"for depthwise convolutions with fewer than 24 channels (this graph has "
                         f"{', '.join(map(str, narrow))}); export it in fp32 or int8, or with a max_disp of at least 96")


def openvino_file_precision(model) -> str:
    """The precision recorded by :func:`export_openvino` in an ``ov.Model``; ``fp32`` when absent."""
    if model.has_rt_info(["lightstereo", "precision"]):
        return str(model.get_rt_info(["lightstereo", "precision"]).astype(str))
    return "fp32"


def require_torchscript() -> None:
    """Raise ValueError, in one line, when the installed PyTorch cannot write or read TorchScript."""
    if not all(hasattr(torch.jit, name) for name in ("trace", "load")):
        raise ValueError(f"TorchScript was removed from PyTorch 2.16 (this is {torch.__version__}): use --format "
                         f"pt2 (torch.export) or onnx, or install torch<2.16 for .pt files")


def export_torchscript(model: nn.Module, path: str | os.PathLike, height: int, width: int, *,
                       precision: str = "fp32", with_confidence: bool = False) -> Path:
    """Write a traced TorchScript module (shape arithmetic is traced, so other sizes run too)."""
    check_size(height, width)
    require_torchscript()
    wrapper = ExportableStereo(model, precision, with_confidence).eval()
    example = (torch.zeros(1, 3, height, width), torch.zeros(1, 3, height, width))
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        traced = torch.jit.trace(wrapper, example, check_trace=False)
    traced.save(str(path))
    return Path(path)


def export_pt2(model: nn.Module, path: str | os.PathLike, height: int, width: int, *, dynamic: bool = False,
               precision: str = "fp32", with_confidence: bool = False) -> Path:
    """Write a ``torch.export`` program (``.pt2``). With ``dynamic``, batch, height and width are
    symbolic (height and width multiples of 32, up to :data:`PT2_MAX_SIDE`; widths above
    ``max_disp``, where the cost volume has at least two tiles of candidates); otherwise the program
    is specialised to ``[1, 3, height, width]``."""
    check_size(height, width)
    max_disp = int(getattr(getattr(model, "config", None), "max_disp", 0))
    min_w32 = max_disp // SIZE_MULTIPLE + 1
    if dynamic and width < min_w32 * SIZE_MULTIPLE:
        raise ValueError(f"a dynamic pt2 export needs a width above max_disp ({max_disp} px): export at "
                         f"--width {min_w32 * SIZE_MULTIPLE} or more, or without --dynamic")
    wrapper = ExportableStereo(model, precision, with_confidence).eval()
    batch = 2 if dynamic else 1  # a batch of 1 would be specialised
    example = (torch.zeros(batch, 3, height, width), torch.zeros(batch, 3, height, width))
    shapes = None
    if dynamic:
        b = torch.export.Dim("batch", min=1, max=1024)
        hb = torch.export.Dim("h32", min=1, max=PT2_MAX_SIDE // SIZE_MULTIPLE)
        wb = torch.export.Dim("w32", min=min_w32, max=PT2_MAX_SIDE // SIZE_MULTIPLE)
        axes = {0: b, 2: SIZE_MULTIPLE * hb, 3: SIZE_MULTIPLE * wb}
        shapes = {"left": axes, "right": axes}
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        program = torch.export.export(wrapper, example, dynamic_shapes=shapes)
    torch.export.save(program, str(path))
    return Path(path)


# ------------------------------------------------------------------------------------ running files

def run_exported(path: str | os.PathLike, fmt: str, left: torch.Tensor, right: torch.Tensor,
                 precision: str = "fp32", threads: int | None = None) -> np.ndarray:
    """Run an exported file once; returns the disparity ``[B, 1, H, W]`` as float32 numpy."""
    lt, rt = left.numpy().astype(np.float32), right.numpy().astype(np.float32)
    if fmt == "onnx":
        import onnxruntime as ort

        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = threads
        sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
        return sess.run(["disparity"], {"left": lt, "right": rt})[0]
    if fmt == "openvino":
        from .ov_runtime import openvino_core

        core = openvino_core()
        ov_model = core.read_model(str(path))
        file_precision = openvino_file_precision(ov_model)
        if file_precision == "bf16":
            check_openvino_bf16_graph(ov_model)
        compiled = core.compile_model(ov_model, "CPU", openvino_config(file_precision, threads))
        return np.asarray(compiled({"left": lt, "right": rt})[compiled.output("disparity")])
    if fmt == "pt2":
        module = torch.export.load(str(path)).module()
        with torch.no_grad():
            out = module(left.float(), right.float())
        return (out[0] if isinstance(out, tuple) else out).numpy()
    if fmt == "torchscript":
        require_torchscript()
        module = torch.jit.load(str(path), map_location="cpu")
        with torch.no_grad():
            out = module(left, right)
        return (out[0] if isinstance(out, tuple) else out).numpy()
    raise ValueError(f"unknown format {fmt!r}; choose from {', '.join(FORMATS)}")


@torch.no_grad()
def reference_disparity(model: nn.Module, left: torch.Tensor, right: torch.Tensor) -> np.ndarray:
    """Eager fp32 PyTorch disparity ``[B, 1, H, W]`` (the yardstick of every comparison)."""
    return model.eval().float()(left.float(), right.float()).numpy()


def second_size(height: int, width: int) -> tuple[int, int]:
    """Another size for checking dynamic axes: one step of 32 up in height, two in width."""
    return height + SIZE_MULTIPLE, width + 2 * SIZE_MULTIPLE


def compare_on_pair(path: str | os.PathLike, fmt: str, model: nn.Module, height: int, width: int,
                    precision: str = "fp32") -> dict[str, float]:
    """Max and mean abs disparity difference (pixels) of an exported file against eager fp32 PyTorch."""
    pair = real_pair(height, width)
    ref = reference_disparity(model, pair.left, pair.right)
    got = run_exported(path, fmt, pair.left, pair.right, precision)
    if got.shape != ref.shape:
        raise ExportCheckError(f"exported model output shape {got.shape} != PyTorch's {ref.shape}")
    diff = np.abs(pair.crop(got[0, 0]) - pair.crop(ref[0, 0]))
    return {"height": height, "width": width, "max_abs_diff_px": float(diff.max()),
            "mean_abs_diff_px": float(diff.mean())}


# ------------------------------------------------------------------------------------------ driver

@contextlib.contextmanager
def _staging(out: Path):
    """A private folder beside ``out``; removed on exit (the caller moves what it keeps)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}."))
    try:
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def export_model(model: nn.Module, fmt: str, out: str | os.PathLike, height: int = 544, width: int = 960, *,
                 dynamic: bool = False, precision: str = "fp32", tolerance: float | None = None) -> dict:
    """Export, verify on the real pair, and move the file(s) into place only if the check passes.

    Args:
        model: the network (eval mode; it is not modified).
        fmt: ``onnx``, ``openvino`` (``out`` is the ``.xml``; the ``.bin`` goes beside it), ``pt2``
            (``torch.export``) or ``torchscript`` (PyTorch before 2.16).
        out: output path.
        height, width: export size in pixels (multiples of 32).
        dynamic: symbolic batch/height/width (ONNX, OpenVINO, pt2); TorchScript traces shapes anyway.
        precision: see :data:`FORMAT_PRECISIONS`.
        tolerance: max mean abs disparity difference in pixels; default :data:`TOLERANCE_PX`.

    Returns:
        ``{"path", "files", "checks": [{height, width, max_abs_diff_px, mean_abs_diff_px}], "tolerance_px"}``.

    Raises:
        ValueError: bad format, precision or size. ExportCheckError: over tolerance (nothing written).
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; choose from {', '.join(FORMATS)}")
    if precision not in FORMAT_PRECISIONS[fmt]:
        raise ValueError(f"{fmt} export supports precision {', '.join(FORMAT_PRECISIONS[fmt])}, not {precision!r}")
    check_size(height, width)
    if fmt == "torchscript":
        require_torchscript()  # before any copy or export
    out = Path(out)
    if out.is_dir():
        raise IsADirectoryError(f"output path is a directory: {out}")
    if fmt == "openvino" and out.suffix != ".xml":
        raise ValueError(f"OpenVINO output must end in .xml (weights go in the .bin beside it), got {out}")
    if fmt == "openvino" and precision == "bf16":
        from .hardware import openvino_bf16_hazard

        hazard = openvino_bf16_hazard(model)
        if hazard:  # refused before any work, not after a compile that never returns
            raise ValueError(hazard)
    if fmt == "openvino" and precision == "int8":
        from .hardware import is_installed

        if not is_installed("nncf"):
            raise ValueError("int8 needs NNCF: pip install 'lightstereo[int8]' (or pip install nncf)")
    tol = TOLERANCE_PX[precision] if tolerance is None else float(tolerance)
    model = model.eval()
    import copy

    with _staging(out) as tmp:
        staged = tmp / out.name
        export_copy = copy.deepcopy(model)  # reduced precision casts the copy, never the caller's model
        if fmt == "onnx":
            export_onnx(export_copy, staged, height, width, dynamic=dynamic, precision=precision)
        elif fmt == "openvino":
            export_openvino(export_copy, staged, height, width, dynamic=dynamic, precision=precision)
        elif fmt == "pt2":
            export_pt2(export_copy, staged, height, width, dynamic=dynamic, precision=precision)
        else:
            export_torchscript(export_copy, staged, height, width, precision=precision)
        sizes = [(height, width)]
        if dynamic or fmt == "torchscript":
            sizes.append(second_size(height, width))
        checks = [compare_on_pair(staged, fmt, model, h, w, precision) for h, w in sizes]
        worst = max(c["mean_abs_diff_px"] for c in checks)
        if not np.isfinite(worst) or worst > tol:
            raise ExportCheckError(f"exported {fmt} {precision} model differs from PyTorch by {worst:.4g} px "
                                   f"mean abs disparity (tolerance {tol:g} px); nothing written")
        files = [staged] + ([staged.with_suffix(".bin")] if fmt == "openvino" else [])
        final = []
        for f in files:
            dest = out.with_suffix(f.suffix) if f is not staged else out
            os.replace(f, dest)
            final.append(str(dest))
    return {"path": str(out), "files": final, "checks": checks, "tolerance_px": tol, "format": fmt,
            "precision": precision, "dynamic": dynamic}


def build_model(name: str, weights: str | os.PathLike | None = None, max_disp: int = 192) -> tuple[nn.Module, str, bool]:
    """The network to export or benchmark.

    Args:
        name: registered variant.
        weights: a path or tag; ``None`` = the variant's default (shipped) weights if present, else random
            initialisation; ``"random"`` = random initialisation (seed 0) even when weights ship.

    Returns:
        ``(model in eval mode, description of the weights, trained)``; ``trained`` is False for random weights.
    """
    from .models import create_model
    from .models.lightstereo import canonical_name
    from .models.registry import default_weights

    key = canonical_name(name)
    if weights is None:
        weights = default_weights(key, max_disp)
    if weights is None or str(weights) == "random":
        torch.manual_seed(0)
        return create_model(key, max_disp=max_disp).eval(), "random initialisation (seed 0; no trained weights)", False
    return create_model(key, weights=weights, max_disp=max_disp).eval(), str(weights), True
