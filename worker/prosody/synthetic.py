"""A synthetic subject with a known answer: head motion from a known ARX system driven by
real speech features, eyebrows raised by the rule, for tests and benchmarks.

Like trackpy's ``artificial`` module: the truth is constructed, so identification can be
checked against it (coefficients, simulated output).
"""

from __future__ import annotations

import numpy as np

from worker.acoustics.features import SpeechFeatures
from worker.fap.stream import FapStream
from worker.prosody import rules
from worker.prosody.arx import ArxModel
from worker.prosody.conditions import EYEBROW_FAPS, HEAD_FAPS

LIP_FAPS = (4, 5, 6, 7, 12, 13)


def arctic_speech(seconds: float, *, sr: int = 16000, vary_seed: int | None = None) -> np.ndarray:
    """Real speech for tests: CMU ARCTIC arctic_a0007 (pysptk's example, 4 s, male, 16 kHz)
    tiled to ``seconds``.

    With ``vary_seed`` each repeat gets a random level (-9..+3 dB) and is followed by a
    random pause (0-1 s), so that energy, F0 and their moving averages are not one 4 s
    period repeated (a periodic input excites a model at only a few frequencies).

    Returns
    -------
    ndarray [shape=(round(seconds * sr),), dtype=float32]
    """
    import pysptk
    from scipy.io import wavfile

    file_sr, x = wavfile.read(pysptk.util.example_audio_file())
    if file_sr != sr:
        raise ValueError(f"the example file is at {file_sr} Hz, asked for {sr} Hz")
    x = x.astype(np.float32) / 32768.0
    n = int(round(seconds * sr))
    if vary_seed is None:
        return np.tile(x, n // x.size + 1)[:n]
    rng = np.random.default_rng(vary_seed)
    parts, total = [], 0
    while total < n:
        gain = np.float32(10.0 ** (rng.uniform(-9.0, 3.0) / 20.0))
        pause = np.zeros(int(rng.uniform(0.0, 1.0) * sr), dtype=np.float32)
        parts += [gain * x, pause]
        total += x.size + pause.size
    return np.concatenate(parts)[:n]


def known_head_model(
    features: SpeechFeatures, *, seed: int = 0, nb: int = 1, head_std: float = 2500.0
) -> ArxModel:
    """A stable 3-output ARX system (na=2, nb, nk=1) on the five speech inputs of 4.3.4.2.

    Each axis is a damped resonance (poles 0.93 +- 0.1j, a 1-2 s time scale like real nods)
    with weak coupling between the axes; input gains are drawn at random, scaled by the
    features' spread so each axis moves by roughly ``head_std`` (1e-5 rad) or more.
    """
    rng = np.random.default_rng(seed)
    ny, nu = 3, 5
    a1 = -1.86 * np.eye(ny) + 0.004 * rng.standard_normal((ny, ny))
    a2 = 0.875 * np.eye(ny)
    u = features.arx_inputs()
    sd = u.std(axis=0)
    sd[sd == 0] = 1.0
    gain = (1.0 - 1.86 + 0.875) * head_std  # the AR part's static gain is 1 / (1 + a1 + a2)
    b = rng.standard_normal((nb, ny, nu)) * (gain / sd / np.sqrt(nu) / nb)
    c = -(b.sum(axis=0) @ u.mean(axis=0))  # zero-mean pose on average
    model = ArxModel(np.stack([a1, a2]), b, c, 1)
    if not model.stable:  # the coupling is small enough that this never happens
        raise ValueError(f"constructed head model is unstable (seed {seed})")
    return model


def simulate_with_noise(
    model: ArxModel, u: np.ndarray, *, noise_std: float, seed: int = 0
) -> np.ndarray:
    """y(t) of eq. 36 with white equation error e(t) of ``noise_std`` per output.

    Returns
    -------
    ndarray [shape=(n_frames, n_y)]
    """
    rng = np.random.default_rng(seed)
    n, ny = u.shape[0], model.c.size
    e = rng.standard_normal((n, ny)) * noise_std
    y = np.zeros((n + model.na, ny))  # leading zeros are the pre-roll
    upad = np.concatenate([np.repeat(u[:1], model.nk + model.nb, axis=0), u])
    off = model.nk + model.nb
    for t in range(n):
        acc = model.c + e[t]
        for k in range(model.na):
            acc = acc - model.A[k] @ y[model.na + t - k - 1]
        for j in range(model.nb):
            acc = acc + model.B[j] @ upad[off + t - model.nk - j]
        y[model.na + t] = acc
    return y[model.na :]


def synthetic_subject(
    features: SpeechFeatures,
    *,
    seed: int = 0,
    head_noise_std: float = 150.0,
    brow_threshold_hz: float | None = None,
) -> tuple[FapStream, ArxModel]:
    """Ground-truth FAPs of a synthetic subject speaking ``features``.

    Head: :func:`known_head_model` with equation error. Eyebrows: the rule of 4.3.4.1 at
    ``brow_threshold_hz`` (default: the 80th percentile of the voiced F0, so a male voice
    raises too), height ``0.1 * F0 + 5`` inner and half that middle, plus small noise. Lips:
    smoothed noise following the energy.

    Returns
    -------
    faps : FapStream
        ``features.n_frames`` frames.
    model : ArxModel
        The head system that generated FAP 48-50.
    """
    rng = np.random.default_rng(seed + 1)
    model = known_head_model(features, seed=seed)
    u = features.arx_inputs()
    head = simulate_with_noise(model, u, noise_std=head_noise_std, seed=seed + 2)
    stream = FapStream.empty(features.n_frames, fps=features.fps, name="synthetic")
    for i, number in enumerate(HEAD_FAPS):
        stream.set_fap(number, head[:, i])
    voiced = features.f0_hz[features.voiced]
    threshold = float(np.percentile(voiced, 80)) if brow_threshold_hz is None else brow_threshold_hz
    events = rules.eyebrow_events(
        features.f0_conditioned_hz, features.energy_db, fps=features.fps, threshold_hz=threshold
    )
    inner = rules.eyebrow_displacement(events, 0.1 * features.f0_conditioned_hz + 5.0)
    for number in EYEBROW_FAPS:
        scale = 1.0 if number in (31, 32) else 0.5
        stream.set_fap(number, scale * inner + rng.normal(0.0, 0.3, features.n_frames))
    loud = np.clip((features.energy_db - 40.0) / 30.0, 0.0, 1.0)
    for number in LIP_FAPS:
        wobble = np.convolve(rng.standard_normal(features.n_frames), np.ones(5) / 5, "same")
        stream.set_fap(number, -200.0 * loud * (1.0 + 0.3 * wobble))
    stream.meta["brow_threshold_hz"] = threshold
    return stream, model
