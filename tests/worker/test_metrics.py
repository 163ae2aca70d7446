"""Per-channel metrics of a condition against the ground truth."""

import numpy as np
import pytest

from worker.fap.stream import FapStream
from worker.metrics import (
    condition_metrics,
    first_canonical_correlation,
    format_table,
    mean_abs_jerk,
    pearson_r,
    spectral_centroid_hz,
)

FPS = 30.0


def test_pearson():
    x = np.arange(10.0)
    assert pearson_r(x, 2 * x + 1) == pytest.approx(1.0)
    assert pearson_r(x, -x) == pytest.approx(-1.0)
    assert pearson_r(x, np.zeros(10)) is None
    assert pearson_r([1, 2, 3, 4], [1, 3, 2, 4]) == pytest.approx(0.8)


def test_jerk_of_a_cubic():
    t = np.arange(100) / FPS
    assert mean_abs_jerk(5.0 * t**3, fps=FPS) == pytest.approx(30.0)  # d3/dt3 5t^3 = 30
    assert mean_abs_jerk(3.0 * t**2 + t, fps=FPS) == pytest.approx(0.0, abs=1e-6)


def test_canonical_correlation():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((500, 3))
    mix = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, -1.0], [3.0, 0.0, 1.0]])
    assert first_canonical_correlation(x, x @ mix) == pytest.approx(1.0)
    # only the first column of y relates to x: canonical correlation = that correlation
    y = np.column_stack([x[:, 0] + rng.standard_normal(500), rng.standard_normal((500, 2))])
    r = np.corrcoef(x[:, 0], y[:, 0])[0, 1]
    assert first_canonical_correlation(x, y) == pytest.approx(r, abs=0.08)
    assert first_canonical_correlation(x, np.zeros((500, 3))) is None
    assert first_canonical_correlation(
        x, np.column_stack([x[:, 1], np.zeros(500)])
    ) == pytest.approx(1.0)


def test_spectral_centroid_of_a_sine():
    t = np.arange(1200) / FPS
    assert spectral_centroid_hz(np.sin(2 * np.pi * 1.875 * t), fps=FPS) == pytest.approx(
        1.875, rel=0.05
    )
    assert spectral_centroid_hz(np.ones(100), fps=FPS) is None


def test_condition_metrics_layout():
    t = np.arange(300) / FPS
    gt = FapStream.empty(300)
    for k, f in zip((31, 32, 33, 34, 48, 49, 50), (0.2, 0.2, 0.3, 0.3, 0.5, 0.7, 0.9), strict=True):
        gt.set_fap(k, 100 * np.sin(2 * np.pi * f * t) + k)
    cond = gt.copy()
    cond.set_fap(48, -gt.fap(48))
    cond.set_fap(31, np.zeros(300))
    m = condition_metrics(cond, gt)
    assert list(m["channels"]) == ["fap31", "fap32", "fap33", "fap34", "fap48", "fap49", "fap50"]
    assert m["channels"]["fap48"]["pearson_r"] == pytest.approx(-1.0)
    assert m["channels"]["fap31"]["pearson_r"] is None
    assert m["channels"]["fap49"]["mean"] == pytest.approx(np.mean(gt.fap(49)))
    assert m["channels"]["fap49"]["std"] == pytest.approx(np.std(gt.fap(49)))
    assert m["head_cca"] == pytest.approx(1.0)  # a sign flip is a linear map
    text = format_table({"GT": condition_metrics(gt, gt), "X": m})
    assert "st dev" in text and "head CCA" in text and "head pitch" in text
