"""The house's rules, checked on the sources: small modules, one name per module, imports that run down
the layers (commands -> library -> models -> utils), and the pipeline's stages in one folder."""
from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

import lightstereo

SRC = Path(lightstereo.__file__).resolve().parent
MODULES = sorted(SRC.rglob("*.py"))
# What each layer may not import (relative to the package): the layers above it.
ABOVE = {
    "models": ("commands", "cli", "predict", "pipeline", "data", "train", "evaluate", "bench", "export", "video"),
    "pipeline": ("commands", "cli", "predict", "evaluate", "bench", "video", "train"),
    "data": ("commands", "cli", "predict", "evaluate", "bench", "video", "train"),
}


def _imports(path: Path) -> list[str]:
    """The package modules ``path`` imports, as dotted names relative to the package."""
    package = path.relative_to(SRC).parent.parts
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(package[:len(package) - node.level + 1])
                name = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.startswith("lightstereo"):
                name = node.module.removeprefix("lightstereo").lstrip(".")
            else:
                continue
            out.append(name)
        elif isinstance(node, ast.Import):
            out += [a.name.removeprefix("lightstereo").lstrip(".") for a in node.names
                    if a.name.startswith("lightstereo")]
    return out


def test_no_module_is_over_800_lines():
    long = {str(p.relative_to(SRC)): n for p in MODULES if (n := len(p.read_text(encoding="utf-8").splitlines())) > 800}
    assert not long, long


def test_no_two_modules_outside_commands_share_a_name():
    names = Counter(p.name for p in MODULES if "commands" not in p.relative_to(SRC).parts and p.name != "__init__.py")
    assert not [n for n, count in names.items() if count > 1]


def test_imports_run_down_the_layers():
    wrong = []
    for path in MODULES:
        layer = path.relative_to(SRC).parts[0].removesuffix(".py")
        for name in _imports(path):
            top = name.split(".")[0]
            if top in ABOVE.get(layer, ()) or (layer not in ("commands", "cli", "__main__") and top in ("commands", "cli")):
                wrong.append(f"{path.relative_to(SRC)} imports {name}")
    assert not wrong, wrong


def test_the_pipeline_s_stages_live_in_one_folder():
    stages = {p.stem for p in (SRC / "pipeline").glob("*.py")}
    assert {"rows", "denoise", "scale", "passes", "refine", "sgbm", "fuse", "run", "settings"} <= stages
    for old in ("rows", "refine", "sgbm", "fuse"):
        assert not (SRC / f"{old}.py").exists()
