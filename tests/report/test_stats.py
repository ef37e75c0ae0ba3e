from __future__ import annotations

import math

import numpy as np
import pytest

from torchrl_warmstart.report.stats import paired_wilcoxon, relative_improvement, stars


def test_wilcoxon_detects_a_consistent_shift_and_not_noise():
    rng = np.random.default_rng(0)
    base = rng.normal(10, 1, 30)
    shifted = paired_wilcoxon(base - 0.5 - rng.uniform(0, 0.1, 30), base)
    assert shifted["p"] < 1e-3 and shifted["stars"] == "***" and shifted["median_diff"] < 0
    noise = paired_wilcoxon(base + rng.normal(0, 0.01, 30), base)
    assert noise["p"] > 0.01


def test_wilcoxon_undefined_cases():
    r = paired_wilcoxon([1.0, 2.0], [1.0, 2.0])
    assert math.isnan(r["p"]) and r["stars"] == "n/a"
    with pytest.raises(ValueError, match="differ in length"):
        paired_wilcoxon([1.0], [1.0, 2.0])


def test_stars_and_relative_improvement():
    assert [stars(p) for p in (1e-4, 5e-3, 0.03, 0.2)] == ["***", "**", "*", "n.s."]
    assert relative_improvement(70.0, 100.0) == pytest.approx(0.3)
