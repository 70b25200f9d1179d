"""``lightstereo export-weights``: training checkpoints -> the inference format (safetensors + config).

Given several checkpoints it writes the mean of their weights (stochastic weight averaging, e.g. the
step checkpoints of the second half of a run); ``--precise-bn`` then re-estimates the BatchNorm
statistics for the averaged weights. The mean of a ``lightstereo adapt`` file and the shipped weights
it was adapted from is marked adapted from them too, so that ``fuse auto`` fuses with it.
"""
from __future__ import annotations

import argparse
from pathlib import Path


INTERMIXED_ARGS = True  # export-weights A.ckpt B.ckpt --half OUT.safetensors


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoint", nargs="+",
                        help="training checkpoint (e.g. runs/x/checkpoints/best.ckpt); several: write the mean of "
                             "their weights")
    parser.add_argument("output", help="output .safetensors file")
    parser.add_argument("--half", action="store_true", help="store fp16 tensors (half the size; loaded as fp32)")
    parser.add_argument("--precise-bn", type=int, default=0, metavar="N",
                        help="first recompute the BatchNorm statistics over N batches of the run's own training "
                             "data (the saved config of the last training checkpoint among the inputs; inference "
                             "files may be averaged in), weights untouched; 0 (default) keeps them as trained "
                             "(averaged, for several checkpoints)")
    parser.add_argument("--bn-seed", type=int, default=0, help="order of those batches (default 0)")


def _package_tag(path_or_tag: str) -> str:
    """The tag of the package weights file ``path_or_tag`` is, or ``path_or_tag`` as given."""
    from ..models.registry import PACKAGE_WEIGHTS, list_weights

    resolved = Path(path_or_tag).resolve()
    return next((e.tag for e in list_weights() if not e.hub and resolved == (PACKAGE_WEIGHTS / e.filename).resolve()),
                path_or_tag)


def _adapt_origin(path: str) -> tuple[str | None, bool]:
    """What ``path``'s weights come from, for ``fuse auto``: ``(source, True)`` for a file ``lightstereo
    adapt`` fine-tuned from ``source``, ``(tag, False)`` for a package weights file, ``(None, False)``
    for any other; sources that are package files are given as their tags, so that both spellings agree."""
    from ..predict import _adapted_from

    source = _adapted_from(Path(path))
    if source is not None:
        return _package_tag(source), True
    tag = _package_tag(path)
    return (tag, False) if tag != path else (None, False)


def _adapted_metadata(paths: list[str]) -> dict[str, str]:
    """``adapted_from`` for the mean of an adapted file and the weights it was adapted from (or of
    several adapted from the same), so that ``fuse auto`` treats the mean as it treats the adapted file;
    nothing for any other inputs."""
    origins = [_adapt_origin(p) for p in paths]
    sources = {source for source, _ in origins}
    if any(adapted for _, adapted in origins) and len(sources) == 1 and None not in sources:
        return {"adapted_from": sources.pop()}
    return {}


def _source(paths: list[str]) -> str:
    names = [Path(p).name for p in paths]
    return names[0] if len(names) == 1 else f"mean of {len(names)}: " + ", ".join(names)


def run(args: argparse.Namespace) -> int:
    from ..models import load_model, save_checkpoint
    from ..models.weights import average_models

    out = Path(args.output)
    paths = list(args.checkpoint)
    if out.suffix != ".safetensors":
        raise ValueError(f"output must end in .safetensors, got {out}")
    if any(Path(p).resolve() == out.resolve() for p in paths):
        raise ValueError("output would overwrite a checkpoint; choose another path")
    if len({Path(p).resolve() for p in paths}) != len(paths):
        raise ValueError("a checkpoint is given twice; each is averaged once")
    if args.precise_bn < 0:
        raise ValueError(f"--precise-bn must be >= 0, got {args.precise_bn}")
    metadata = {"source": _source(paths), **_adapted_metadata(paths)}
    if args.precise_bn:
        from ..models.weights import CheckpointError, model_from_checkpoint_dict
        from ..train import load_training_checkpoint, recompute_bn_statistics, training_batches
    cfg = None

    def models():  # one at a time: the mean is a running sum
        nonlocal cfg
        for path in paths:
            if args.precise_bn:
                try:  # one read gives both the weights and the run's data config
                    ckpt = load_training_checkpoint(path)
                except CheckpointError:  # an inference file: averaged in, but it has no data config
                    yield load_model(path)
                    continue
                cfg = ckpt["config"]
                yield model_from_checkpoint_dict(ckpt, path)
                del ckpt  # the optimiser state is not needed
            else:
                yield load_model(path)  # a training checkpoint's lightstereo_config and weights, or a file

    model = next(models()) if len(paths) == 1 else average_models(models())
    if args.precise_bn and cfg is None:
        raise ValueError("--precise-bn needs a training checkpoint with its config among the inputs, to draw "
                         "its batches from")
    if len(paths) > 1:
        print(f"averaged the weights of {len(paths)} checkpoints")
    if args.precise_bn:
        n = recompute_bn_statistics(model, training_batches(cfg, args.precise_bn, args.bn_seed))
        print(f"recomputed BatchNorm statistics over {n} training batches of {cfg['train']['batch_size']}")
        metadata["precise_bn"] = f"{n} batches, seed {args.bn_seed}"
    save_checkpoint(model.eval(), out, half=args.half, metadata=metadata)
    n = sum(p.numel() for p in model.parameters())
    print(f"wrote {out} ({model.config.name}, max_disp {model.config.max_disp}, {n:,} parameters"
          f"{', fp16' if args.half else ''})")
    return 0
