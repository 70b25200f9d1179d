"""The ``lightstereo`` console script: one entry point, thin sub-commands.

Each sub-command lives in ``lightstereo.commands.<module>`` and provides ``add_arguments(parser)`` and
``run(args) -> int``; modules are imported only when their command runs, so ``--help`` stays fast.
Expected failures (bad input, missing files, offline) print one ``error: ...`` line and exit 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "models": ("models", "list the registered variants with their parameter counts"),
    "predict": ("predict", "disparity, depth, confidence and point clouds for your image pairs"),
    "demo": ("demo", "run the model on the built-in Middlebury Cones pair"),
    "calibrate": ("calibrate", "calibrate a stereo camera from checkerboard views (writes stereo.yaml)"),
    "rectify": ("rectify", "undistort and rectify raw pairs with a stereo.yaml from calibrate"),
    "video": ("video", "disparity video from a stereo video, image sequence or camera"),
    "eval": ("evaluate", "evaluate on a benchmark with its exact metrics"),
    "check-data": ("check_data", "check a dataset tree: counts, sizes, disparity range, problems"),
    "train": ("train", "train or fine-tune from a recipe"),
    "adapt": ("adapt", "fine-tune the network on your camera's pairs, labelled by the default pipeline"),
    "export-weights": ("export_weights", "turn training checkpoints into inference weights (one, or the mean of several)"),
    "export": ("export", "export to ONNX, OpenVINO, torch.export (pt2) or TorchScript and verify against PyTorch"),
    "bench": ("bench", "latency, memory, MACs and accuracy of each inference backend"),
}


class CLIError(Exception):
    """An expected failure: printed as one line, exit code 2."""


def _expected_errors() -> tuple[type[BaseException], ...]:
    from .models.backbone import BackboneWeightsError
    from .models.registry import WeightsNotAvailable

    return (CLIError, ValueError, FileNotFoundError, IsADirectoryError, PermissionError, WeightsNotAvailable,
            BackboneWeightsError, MemoryError)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lightstereo", description="lightstereo: fast deep stereo matching with LightStereo "
                                     "(inference, evaluation, training, export, benchmarks)")
    parser.add_argument("--version", action="version", version=f"lightstereo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        # No -h here: a command's help comes from its own parser in the second pass.
        p = sub.add_parser(name, help=help_text, description=help_text, add_help=False)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    # Two passes: the first finds the command, the second parses with that command's own arguments.
    known, _ = parser.parse_known_args(argv)
    if not getattr(known, "command", None):
        parser.print_help()
        return 0
    module = importlib.import_module(f"lightstereo.commands.{known._module}")
    sub = argparse.ArgumentParser(prog=f"lightstereo {known.command}", description=COMMANDS[known.command][1])
    module.add_arguments(sub)
    # A command whose positionals may come on both sides of its options (CKPT... --half OUT) says so.
    parse = sub.parse_intermixed_args if getattr(module, "INTERMIXED_ARGS", False) else sub.parse_args
    args = parse(argv[argv.index(known.command) + 1:])
    args.command = known.command
    try:
        return int(module.run(args) or 0)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except _expected_errors() as exc:
        print(f"error: {error_line(exc)}", file=sys.stderr)
        return 2


def error_line(exc: BaseException) -> str:
    """The one line a user sees for an expected failure.

    A DataLoader worker re-raises its error in the main process as "Caught ValueError in DataLoader worker
    process 0." followed by the worker's traceback; the line worth showing is the original message at its end.
    """
    text = str(exc).strip()
    if not text:
        return type(exc).__name__
    lines = text.splitlines()
    if lines[0].startswith("Caught ") and "Original Traceback" in text:
        original = lines[-1].strip()
        prefix = f"{type(exc).__name__}: "
        return original[len(prefix):] if original.startswith(prefix) else original
    return lines[0]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
