"""Head ARX (eq. 36): identification on a known system driven by real speech features."""

import numpy as np
import pytest

from worker.acoustics import compute_features
from worker.errors import VisproError
from worker.prosody.arx import (
    ArxModel,
    fit_arx,
    max_lag,
    regression_rows,
    select_orders,
    simulate_arx,
)
from worker.prosody.synthetic import arctic_speech, known_head_model, simulate_with_noise

# Equation error e(t) of eq. 36 in 1e-5 rad; the head moves by ~5000-10000. The five inputs
# are strongly collinear (energy, F0, their product, their 1 s averages), so the error of B
# grows about linearly with this noise: 2 % at 5, 4 % at 10 (benchmarks/bench_prosody.py).
NOISE_STD = 5.0


@pytest.fixture(scope="module")
def system():
    """4 minutes of ARCTIC speech (varied levels and pauses) and a known head system."""
    feats = compute_features(arctic_speech(240.0, vary_seed=5), 16000, fps=30.0)
    u = feats.arx_inputs()
    true = known_head_model(feats, seed=0, nb=1)
    y = simulate_with_noise(true, u, noise_std=NOISE_STD, seed=1)
    return u, y, true


def rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_identification_recovers_the_coefficients(system):
    u, y, true = system
    model = fit_arx(y, u, na=2, nb=1, nk=1)
    assert rel(model.A, true.A) < 0.05  # measured 0.005
    assert rel(model.B, true.B) < 0.05  # measured 0.02
    assert model.stable and abs(model.spectral_radius() - true.spectral_radius()) < 0.01


def test_simulated_output_follows_the_truth_on_held_out_speech(system):
    u, y, _ = system
    n = y.shape[0]
    train = np.arange(n) < 2 * n // 3
    model = fit_arx(y, u, na=2, nb=1, nk=1, train_mask=train)
    test = slice(2 * n // 3, n)
    warm = 2 * n // 3 - 60
    sim = simulate_arx(model, u[warm:], y_init=y[train].mean(axis=0))[60:]
    for axis in range(3):
        assert np.corrcoef(sim[:, axis], y[test, axis])[0, 1] > 0.9  # measured >= 0.99


def test_simulation_matches_the_generator(system):
    u, _, true = system
    clean = simulate_with_noise(true, u[:500], noise_std=0.0)
    np.testing.assert_allclose(
        simulate_arx(true, u[:500], y_init=np.zeros(3)), clean, rtol=1e-9, atol=1e-6
    )
    batch = simulate_arx(true, np.stack([u[:500], u[:500]]), y_init=np.zeros((2, 3)))
    np.testing.assert_allclose(batch[1], clean, rtol=1e-9, atol=1e-6)


def test_noise_free_fit_is_exact_with_the_thesis_orders(system):
    u, _, true = system
    y = simulate_with_noise(true, u, noise_std=0.0)
    model = fit_arx(y, u, na=4, nb=4, nk=1)  # over-parameterised: the extra terms vanish
    sim = simulate_arx(model, u, y_init=y[:4].mean(axis=0))
    assert np.abs(sim[100:] - y[100:]).max() < 1e-3 * y.std()


def test_regression_rows_skip_the_hole():
    mask = np.ones(300, bool)
    mask[100:200] = False
    rows = regression_rows(mask, lag=4)
    assert rows[0] == 4
    assert not np.any((rows >= 100) & (rows < 204))
    assert 204 in rows and 99 in rows
    assert max_lag(4, 4, 1) == 4 and max_lag(1, 3, 2) == 4


def test_fit_never_touches_masked_frames(system):
    u, y, _ = system
    mask = np.ones(y.shape[0], bool)
    mask[1000:2200] = False
    spoiled = y.copy()
    spoiled[1000:2200] = 1e9
    a = fit_arx(y, u, train_mask=mask)
    b = fit_arx(spoiled, u, train_mask=mask)
    np.testing.assert_allclose(a.A, b.A)
    np.testing.assert_allclose(a.B, b.B)


def test_unstable_model_is_detected():
    a = np.zeros((1, 3, 3))
    a[0] = -np.diag([1.05, 0.5, 0.2])  # y(t) = 1.05 y(t-1): grows
    model = ArxModel(a, np.zeros((1, 3, 5)), np.zeros(3), 1)
    assert model.spectral_radius() == pytest.approx(1.05)
    assert not model.stable
    a2 = np.zeros((2, 1, 1))
    a2[:, 0, 0] = [-1.86, 0.875]
    assert ArxModel(a2, np.zeros((1, 1, 1)), np.zeros(1), 1).spectral_radius() == pytest.approx(
        np.sqrt(0.875)
    )


def test_too_little_material():
    with pytest.raises(VisproError, match="too little training material"):
        fit_arx(np.zeros((50, 3)), np.zeros((50, 5)), na=4, nb=4, nk=1)


def test_cross_validation_finds_the_true_orders(system):
    u, y, _ = system
    sel = select_orders(
        y,
        u,
        train_mask=np.ones(y.shape[0], bool),
        grid={"na": (1, 2, 3), "nb": (1, 2), "nk": (1, 2)},
        n_folds=3,
    )
    assert sel.orders == (2, 1, 1)
    assert len(sel.table) == 12
    unstable = [row["orders"] for row in sel.table if row["validation_nrmse"] is None]
    assert len(unstable) == sel.n_unstable and all(o[0] == 1 for o in unstable)
    assert sel.validation_nrmse < 0.15
    na1 = [row for row in sel.table if row["orders"][0] == 1 and row["validation_nrmse"]]
    assert all(row["validation_nrmse"] > 2 * sel.validation_nrmse for row in na1)
