"""Batch-norm folding: inference-time rewrites of a trained network that leave its checkpoint format untouched.

Everything here works on a deep copy: the original module, its parameter names and its state dict are
never modified, so a folded model is for running, not for saving.

- :func:`fold_batchnorm`: every eval-mode ``BatchNorm2d`` whose input is the output of a ``Conv2d`` or
  ``ConvTranspose2d`` (and of nothing else) is folded into that convolution's weight and bias. Pairs are
  found by running the network once with hooks and following the tensors, not by module names, so the
  timm trunk (whose ``BatchNormAct2d`` also holds the activation) is covered as well as the network's own
  ``Sequential(conv, bn, act)`` blocks. This removes about a quarter of the eager CPU time (the batch norms
  are separate memory-bound passes over large activations in eager PyTorch).
- :func:`optimize_for_inference`: eval mode, no gradients, folded batch norms and, optionally,
  channels-last weights (oneDNN's preferred layout on CPU, about 1.5x faster eager convolutions there).
"""
from __future__ import annotations

import copy

import torch
from torch import nn

_CONVS = (nn.Conv2d, nn.ConvTranspose2d)


class _AfterNorm(nn.Module):
    """What remains of a timm ``BatchNormAct2d`` once its normalisation moved into the conv: drop + act."""

    def __init__(self, drop: nn.Module, act: nn.Module) -> None:
        super().__init__()
        self.drop = drop
        self.act = act

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.drop(x))


def _find_conv_bn_pairs(model: nn.Module, example: tuple[torch.Tensor, ...]) -> list[tuple[str, str]]:
    """``(conv_name, bn_name)`` pairs where a BN reads a conv output that no other module reads."""
    names = {m: n for n, m in model.named_modules()}
    leaves = {m for m in model.modules() if not list(m.children()) or isinstance(m, nn.BatchNorm2d)}
    producer: dict[int, nn.Module] = {}  # id(tensor) -> leaf module that last wrote it
    readers: dict[int, list[nn.Module]] = {}  # id(conv output) -> modules that read it
    conv_output: dict[nn.Module, int] = {}
    calls: dict[nn.Module, int] = {}
    keep_alive: list[torch.Tensor] = []  # ids are only unique while the tensors live
    bn_input: dict[nn.Module, nn.Module] = {}  # bn -> conv that produced its input

    def pre_hook(mod: nn.Module, args: tuple) -> None:
        for a in args:
            if isinstance(a, torch.Tensor) and id(a) in readers:
                readers[id(a)].append(mod)
                src = producer.get(id(a))
                if isinstance(mod, nn.BatchNorm2d) and isinstance(src, _CONVS):
                    bn_input[mod] = src

    def post_hook(mod: nn.Module, args: tuple, out: object) -> None:
        calls[mod] = calls.get(mod, 0) + 1
        if isinstance(out, torch.Tensor):
            producer[id(out)] = mod  # an in-place op returning its input re-labels the tensor
            keep_alive.append(out)
            if isinstance(mod, _CONVS):
                readers[id(out)] = []
                conv_output[mod] = id(out)

    handles = []
    for m in leaves:
        handles.append(m.register_forward_pre_hook(pre_hook))
        handles.append(m.register_forward_hook(post_hook))
    try:
        with torch.no_grad():
            model(*example)
    finally:
        for h in handles:
            h.remove()
    pairs = []
    for bn, conv in bn_input.items():
        # Fold only a conv run once whose output feeds this BN alone: any other reader would see
        # the normalised values after folding. (Readers outside modules are caught by the check
        # in fold_batchnorm.)
        if calls.get(conv) != 1 or calls.get(bn) != 1 or readers.get(conv_output.get(conv)) != [bn]:
            continue
        if isinstance(conv, nn.ConvTranspose2d) and conv.groups != 1:
            continue
        pairs.append((names[conv], names[bn]))
    keep_alive.clear()
    return pairs


@torch.no_grad()
def _fold(conv: nn.Module, bn: nn.BatchNorm2d) -> None:
    if bn.running_mean is None or bn.running_var is None:
        raise ValueError("cannot fold a BatchNorm2d without running statistics")
    scale = bn.running_var.add(bn.eps).rsqrt()
    if bn.weight is not None:
        scale = scale * bn.weight
    shift = -bn.running_mean * scale
    if bn.bias is not None:
        shift = shift + bn.bias
    w = conv.weight
    if isinstance(conv, nn.ConvTranspose2d):  # weight [C_in, C_out, kh, kw]
        w.mul_(scale.view(1, -1, 1, 1))
    else:  # weight [C_out, C_in / groups, kh, kw]
        w.mul_(scale.view(-1, 1, 1, 1))
    bias = conv.bias if conv.bias is not None else torch.zeros_like(scale)
    new_bias = bias * scale + shift
    conv.bias = nn.Parameter(new_bias, requires_grad=False)


def _set_submodule(root: nn.Module, name: str, new: nn.Module) -> None:
    parent_name, _, attr = name.rpartition(".")
    parent = root.get_submodule(parent_name) if parent_name else root
    setattr(parent, attr, new)


def fold_batchnorm(model: nn.Module, example: tuple[torch.Tensor, ...] | None = None) -> nn.Module:
    """A deep copy of ``model`` with every foldable BatchNorm2d merged into its convolution.

    Args:
        model: any module (typically a :class:`~lightstereo.models.LightStereo`); left untouched.
        example: inputs for the one tracing forward pass; default two ``[1, 3, 64, 64]`` zeros tensors
            (left, right), on the model's device.

    Returns:
        The folded copy in eval mode. Its outputs equal the original's in eval mode up to float
        rounding (about 1e-5 relative).
    """
    folded = copy.deepcopy(model).eval()
    if example is None:
        p = next(folded.parameters())
        g = torch.Generator().manual_seed(0)
        example = tuple(torch.randn(1, 3, 64, 64, generator=g).to(p.device, p.dtype) for _ in range(2))
    for conv_name, bn_name in _find_conv_bn_pairs(folded, example):
        conv = folded.get_submodule(conv_name)
        bn = folded.get_submodule(bn_name)
        _fold(conv, bn)
        drop = getattr(bn, "drop", None)
        act = getattr(bn, "act", None)
        if isinstance(drop, nn.Module) and isinstance(act, nn.Module):  # timm BatchNormAct2d
            _set_submodule(folded, bn_name, _AfterNorm(drop, act))
        else:
            _set_submodule(folded, bn_name, nn.Identity())
    # The hooks cannot see functional readers of a conv output (``y = bn(x) + x``); such a fold would
    # change the result, so check it on the example rather than trust the trace.
    was_training = model.training
    try:
        with torch.no_grad():
            want, got = model.eval()(*example), folded(*example)
    finally:
        model.train(was_training)
    want = want if isinstance(want, (tuple, list)) else (want,)
    got = got if isinstance(got, (tuple, list)) else (got,)
    for a, b in zip(want, got):
        tol = 1e-3 * max(1.0, float(a.abs().max()))
        if not torch.allclose(a, b, rtol=1e-3, atol=tol):
            raise RuntimeError(f"batch-norm folding changed the output (max abs diff {float((a - b).abs().max()):.3g})")
    return folded


def count_batchnorms(model: nn.Module) -> int:
    """Number of ``BatchNorm2d`` modules (any subclass) left in ``model``."""
    return sum(isinstance(m, nn.BatchNorm2d) for m in model.modules())


def optimize_for_inference(model: nn.Module, channels_last: bool = True,
                           example: tuple[torch.Tensor, ...] | None = None) -> nn.Module:
    """Eval-mode copy with folded batch norms, frozen parameters and (optionally) channels-last weights.

    Args:
        model: the network; left untouched (its checkpoint format is unchanged).
        channels_last: store conv weights NHWC; feed inputs with
            ``x.contiguous(memory_format=torch.channels_last)`` for the full benefit (oneDNN on CPU,
            tensor cores on CUDA).
        example: inputs for the BN-folding trace (see :func:`fold_batchnorm`).
    """
    fast = fold_batchnorm(model, example)
    for p in fast.parameters():
        p.requires_grad_(False)
    if channels_last:
        fast = fast.to(memory_format=torch.channels_last)
    return fast
