"""``lightstereo train``: train or fine-tune from a recipe (also under ``torchrun`` for DDP)."""
from __future__ import annotations

import argparse
import os
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", required=True, metavar="RECIPE", help="recipe YAML (see recipes/)")
    parser.add_argument("--dataset", help="training dataset name, replacing the recipe's (a weighted mixture and its "
                        "data.epoch_size included), e.g. sceneflow, synthetic")
    parser.add_argument("--root", help="dataset root folder (with --dataset, or for the recipe's dataset)")
    parser.add_argument("--out", help="run folder (default: runs/<recipe name>)")
    length = parser.add_mutually_exclusive_group()
    length.add_argument("--steps", type=int, help="total optimiser steps")
    length.add_argument("--epochs", type=int, help="total epochs")
    parser.add_argument("--batch-size", type=int, help="batch size per process")
    parser.add_argument("--crop", metavar="HxW", help="training crop, e.g. 320x736 (multiples of 32)")
    parser.add_argument("--lr", type=float, help="OneCycle max learning rate (overrides lr_per_sample x batch)")
    parser.add_argument("--resume", metavar="auto|PATH",
                        help="auto: continue from OUT/checkpoints/last.ckpt when present; or a checkpoint path")
    parser.add_argument("--device", help="auto (default), cpu, cuda, cuda:1 ...")
    parser.add_argument("--precision", choices=("auto", "fp32", "bf16", "fp16"),
                        help="fp32, bf16 autocast, fp16 (CUDA), or auto: bf16 where the hardware has it natively")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a recipe entry by its dotted key, e.g. --set train.val_every=100 (repeatable)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (log lines instead)")


def _parse_crop(text: str) -> list[int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--crop expects HxW, e.g. 320x736, got {text!r}") from None
    return [h, w]


def merged_config(args: argparse.Namespace) -> dict:
    """The recipe merged with every command-line override (what ``OUT/config.yaml`` records).

    ``--dataset``/``--root`` change the recipe's data first, so that ``--set`` entries apply on top of them
    (``--set data.train.options...`` reaches the dataset ``--dataset`` names, ``--set data.val...`` survives
    the validation set it drops).
    """
    from ..train import build_config, load_recipe, parse_override, set_dotted

    recipe = load_recipe(args.config)
    settings = [parse_override(item) for item in args.overrides]
    if recipe.get("data") is None:
        recipe["data"] = {}
    data = recipe["data"]
    train_spec = data.get("train")
    if args.dataset:
        old_name = train_spec.get("name") if isinstance(train_spec, dict) else None
        data["train"] = {"name": args.dataset, "root": args.root, "split": "train"}
        # A weighted mixture's epoch_size (its draws per epoch) goes with it: one dataset's epoch is one
        # pass over it.
        data.pop("epoch_size", None)
        if old_name != args.dataset and data.get("val"):
            if not any(keys[:2] == ["data", "val"] for keys, _ in settings):
                print(f"note: validation set of the recipe ({data['val'].get('name')}) dropped for "
                      f"--dataset {args.dataset}; set one with --set data.val.name=... --set data.val.split=...")
            data["val"] = None
    elif args.root:
        if isinstance(train_spec, list):
            raise ValueError("--root without --dataset is ambiguous for a recipe with several datasets; "
                             "edit the recipe's data.train roots")
        data.setdefault("train", {})["root"] = args.root
        val = data.get("val")
        # The recipe's held-out split usually lives in the same tree (e.g. SceneFlow TEST).
        if isinstance(val, dict) and val.get("name") == (train_spec or {}).get("name"):
            val["root"] = args.root
    for keys, value in settings:
        set_dotted(recipe, keys, value)
    t: dict = {}
    if args.steps is not None:
        t.update(steps=args.steps, epochs=None)
    if args.epochs is not None:
        t.update(epochs=args.epochs, steps=None)
    for name in ("batch_size", "lr", "device", "precision"):
        if getattr(args, name) is not None:
            t[name] = getattr(args, name)
    overrides: dict = {"train": t}
    if args.crop:
        overrides["data"] = {"augment": {"crop": _parse_crop(args.crop)}}
    return build_config(recipe, overrides)


def run(args: argparse.Namespace) -> int:
    from ..cli import CLIError
    from ..train import TrainingError, train

    cfg = merged_config(args)
    out = Path(args.out) if args.out else Path("runs") / Path(args.config).stem
    try:
        result = train(cfg, out, resume=args.resume, progress=not args.no_progress)
    except TrainingError as exc:
        raise CLIError(str(exc)) from exc
    if result.finished and int(os.environ.get("RANK", "0")) == 0:
        print(f"done: {result.step} steps; weights {out / 'model.safetensors'}"
              + (f"; best val EPE {result.best_epe:.4f} px" if result.best_epe is not None else ""))
    return 0
