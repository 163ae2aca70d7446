"""RANDOM: the fractal noise of eq. 32-34, seeded, scaled to the subject."""

import numpy as np
import pytest

from worker.metrics import spectral_centroid_hz
from worker.prosody.perlin import (
    FractalNoise,
    gradient_noise,
    match_period,
    random_prosody,
)

TARGET = {31: 8.0, 32: 8.0, 33: 4.0, 34: 4.0, 48: 3000.0, 49: 4000.0, 50: 2000.0}


def test_gradient_noise_is_zero_on_the_lattice_and_smooth():
    g = np.array([1.0, -1.0, 0.5, 0.25])
    assert np.all(gradient_noise(np.arange(8.0), g) == 0.0)
    x = np.array([0.25, 1.5])
    # t = 0.25: g0 t + fade(t) (g1 (t-1) - g0 t) with fade(.25) = 0.103515625
    expected0 = 0.25 + 0.103515625 * (-1.0 * -0.75 - 0.25)
    expected1 = -0.5 + 0.5 * (0.5 * -0.5 + 0.5)  # fade(0.5) = 0.5
    np.testing.assert_allclose(gradient_noise(x, g), [expected0, expected1])


def test_eq33_sums_seven_terms_with_persistence_and_doubling():
    noise = FractalNoise(seed=3)
    frames = np.arange(500)
    x = frames / 100.0 + noise.offsets["pitch"]
    manual = sum(0.8**i * gradient_noise(2.0**i * x, noise.gradients) for i in range(7))
    np.testing.assert_allclose(noise(frames, channel="pitch"), manual)


def test_same_seed_same_output_other_seed_different():
    a = random_prosody(1200, target_std=TARGET, seed=7)
    b = random_prosody(1200, target_std=TARGET, seed=7)
    c = random_prosody(1200, target_std=TARGET, seed=8)
    for k in TARGET:
        np.testing.assert_array_equal(a[k], b[k])
        assert not np.array_equal(a[k], c[k])
    for k in (48, 49, 50):
        assert abs(np.corrcoef(a[k], c[k])[0, 1]) < 0.5


def test_eyebrows_positive_head_both_signs_channels_distinct():
    out = random_prosody(3000, target_std=TARGET, seed=1)
    for k in (31, 32, 33, 34):
        assert out[k].min() == 0.0 and out[k].max() > 0
    np.testing.assert_allclose(out[33], out[31] * 0.5)  # one eyebrow noise, own scales
    for k in (48, 49, 50):
        assert out[k].min() < 0 < out[k].max()
    r = np.corrcoef([out[48], out[49], out[50]])
    assert np.all(np.abs(r[np.triu_indices(3, 1)]) < 0.5)  # own offsets: uncorrelated axes


def test_scale_matches_the_subject_spread_on_average():
    out = random_prosody(30000, target_std=TARGET, seed=2)
    for k, sd in TARGET.items():
        assert out[k].std() == pytest.approx(sd, rel=0.3)  # one 17-minute realisation


def test_zero_spread_subject_gives_no_motion():
    out = random_prosody(100, target_std={}, seed=0)
    assert all(not v.any() for v in out.values())


def test_spectral_centroid_eq33_and_matched():
    """Report: the centroids of RANDOM against a slow and a fast ground truth."""
    fps = 30.0
    noise = FractalNoise(seed=0)
    literal = spectral_centroid_hz(noise(np.arange(1200), channel="pitch"), fps=fps)
    assert 0.8 < literal < 1.6  # eq. 33 with frame/100 puts it at about 1.1 Hz
    rng = np.random.default_rng(0)
    t = np.arange(1200) / fps
    for f_gt in (0.3, 0.6, 1.5):
        gt = np.sin(2 * np.pi * f_gt * t + 1.0) + 0.3 * np.sin(2 * np.pi * 2 * f_gt * t)
        gt += 0.05 * rng.standard_normal(t.size)
        target = spectral_centroid_hz(gt, fps=fps)
        period = match_period(
            noise, channel="pitch", target_centroid_hz=target, fps=fps, positive_only=False
        )
        got = spectral_centroid_hz(
            noise(np.arange(1200), channel="pitch", period_frames=period), fps=fps
        )
        assert target / 2 < got < target * 2, (f_gt, target, got)
