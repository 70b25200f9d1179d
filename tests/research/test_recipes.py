"""research/recipes/: the stage recipes of the shipped weights still merge into valid configs."""
from pathlib import Path

import pytest

from lightstereo.train import build_config, load_recipe

RECIPES = sorted((Path(__file__).resolve().parents[2] / "research" / "recipes").glob("*.yaml"))


def test_the_stage_recipes_are_there():
    assert len(RECIPES) >= 20
    assert not any(p.name.endswith("_sceneflow.yaml") for p in RECIPES)  # a user's recipes stay in recipes/


@pytest.mark.parametrize("path", RECIPES, ids=lambda p: p.stem)
def test_a_stage_recipe_merges_as_a_warm_started_stage(path):
    t = build_config(load_recipe(path))["train"]
    assert t["weight_decay"] == 1e-5 and t["grad_clip"] == 0.1
    assert 0 < t["pct_start"] <= 0.1
