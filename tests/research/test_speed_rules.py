"""research/scripts/speed_rules.py: its variants are the settings they name, on top of the default, and
its scores are the card's metrics."""
import numpy as np
import pytest

from lightstereo.pipeline import PipelineConfig

from . import load_script


def _module():
    return load_script("speed_rules")


def test_the_variants_are_the_settings_they_name():
    m = _module()
    assert m.variant("default") == PipelineConfig()
    before = m.variant("before")
    assert before.scaling.mirror_max is None and before.fusion.sgbm_margin is None
    assert before.replace(scaling=PipelineConfig().scaling, fusion=PipelineConfig().fusion) == PipelineConfig()
    # The rule's adopted settings are the default's.
    assert m.variant("before+range+mirror1") == PipelineConfig()
    assert m.variant("before+mirror05").scaling.mirror_max == 0.5
    assert m.variant("half").refinement.shrink == 2 and m.variant("dt2").refinement.iterations == 2
    assert m.variant("half").replace(refinement=PipelineConfig().refinement) == PipelineConfig()
    # The weights rules: `network` is the network alone, `candidate` changes the weights, not the pipeline.
    assert m.variant("network") == PipelineConfig.preset("network") == m.variant("network+candidate")
    assert m.variant("default+candidate") == PipelineConfig()
    with pytest.raises(SystemExit, match="needs --candidate"):
        m.main(["--variants", "default,default+candidate"])
    with pytest.raises(SystemExit, match="unknown setting"):
        m.variant("before+faster")


def test_the_scores_are_per_image_bad_n_and_pooled_d1():
    m = _module()
    gt = np.full((2, 10), 50.0)
    samples = [{"disp": gt, "valid": np.ones_like(gt, bool)}, {"disp": gt * 2, "valid": np.ones_like(gt, bool)}]
    first, second = gt.copy(), gt * 2
    first[0, :5] += 2.5   # 5 of 20 off by 2.5 px: bad-2, not bad-3, not D1
    second[0, :2] += 6.0  # 2 of 20 off by 6 px on 100 px: bad-2, bad-3; 6 > 5 % of 100: D1
    assert m.score("bad2", [first, second], samples) == pytest.approx((25.0 + 10.0) / 2)
    assert m.score("bad3", [first, second], samples) == pytest.approx((0.0 + 10.0) / 2)
    assert m.score("d1", [first, second], samples) == pytest.approx(100.0 * 2 / 40)
