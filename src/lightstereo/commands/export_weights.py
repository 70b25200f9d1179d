"""``lightstereo export-weights``: a training checkpoint -> the inference format (safetensors + config)."""
from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoint", help="training checkpoint (e.g. runs/x/checkpoints/best.ckpt)")
    parser.add_argument("output", help="output .safetensors file")
    parser.add_argument("--half", action="store_true", help="store fp16 tensors (half the size; loaded as fp32)")
    parser.add_argument("--precise-bn", type=int, default=0, metavar="N",
                        help="first recompute the BatchNorm statistics over N batches of the run's own training "
                             "data (its saved config), weights untouched; 0 (default) keeps them as trained")
    parser.add_argument("--bn-seed", type=int, default=0, help="order of those batches (default 0)")


def run(args: argparse.Namespace) -> int:
    from ..models import load_model, save_checkpoint

    out = Path(args.output)
    if out.suffix != ".safetensors":
        raise ValueError(f"output must end in .safetensors, got {out}")
    if Path(args.checkpoint).resolve() == out.resolve():
        raise ValueError("output would overwrite the checkpoint; choose another path")
    if args.precise_bn < 0:
        raise ValueError(f"--precise-bn must be >= 0, got {args.precise_bn}")
    metadata = {"source": Path(args.checkpoint).name}
    if args.precise_bn:
        from ..models.weights import CheckpointError, model_from_checkpoint_dict
        from ..train import load_training_checkpoint, recompute_bn_statistics, training_batches

        try:  # one read gives both the weights and the run's data config
            ckpt = load_training_checkpoint(args.checkpoint)
            cfg = ckpt["config"]
        except (CheckpointError, KeyError) as exc:  # an inference file: no data config to draw batches from
            raise ValueError(f"--precise-bn needs a training checkpoint with its config ({exc})") from None
        model = model_from_checkpoint_dict(ckpt, args.checkpoint)
        del ckpt  # the optimiser state is not needed while the batches run
        n = recompute_bn_statistics(model, training_batches(cfg, args.precise_bn, args.bn_seed))
        print(f"recomputed BatchNorm statistics over {n} training batches of {cfg['train']['batch_size']}")
        metadata["precise_bn"] = f"{n} batches, seed {args.bn_seed}"
    else:
        model = load_model(args.checkpoint)  # reads the training checkpoint's lightstereo_config and weights
    save_checkpoint(model.eval(), out, half=args.half, metadata=metadata)
    n = sum(p.numel() for p in model.parameters())
    print(f"wrote {out} ({model.config.name}, max_disp {model.config.max_disp}, {n:,} parameters"
          f"{', fp16' if args.half else ''})")
    return 0
