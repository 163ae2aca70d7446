"""Speech for synthetic captures, and the two speech tracks that drive the face.

The default speech is pysptk's CMU ARCTIC sentence (arctic_a0007, 16 kHz, 4 s) tiled to
the capture's length after a quiet neutral window, each copy with its own gain and pause.
The face follows the speech through its loudness envelope (lips, nods) and its F0 peaks
(eyebrow flashes), both sampled every 10 ms.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy import signal

from worker.capture.audio import load_audio
from worker.errors import VisproError

HOP_S = 0.010  # speech tracks every 10 ms, finer than the 33 ms frames
# The room's noise floor between sentences: -66 dBFS RMS, quiet but not digital silence.
ROOM_NOISE_RMS = 5e-4


def example_speech(sr: int) -> np.ndarray:
    """pysptk's example sentence at ``sr`` Hz, float32 mono [shape=(n,)]."""
    import pysptk

    return load_audio(pysptk.util.example_audio_file(), sr=sr)


def tiled_speech(
    rng: np.random.Generator, *, n_samples: int, sr: int, neutral_s: float
) -> np.ndarray:
    """Speech of exactly ``n_samples``: quiet for ``neutral_s`` + 0.3 s, then sentences.

    Each copy of the example sentence gets a gain ``U(0.6, 1.0)``, loses ``U(0, 0.25)`` s of
    its leading silence and is followed by a pause ``U(0.15, 0.9)`` s; low room noise runs
    under everything so no stretch is digitally silent.

    Returns
    -------
    ndarray [shape=(n_samples,), dtype=float32]
    """
    sentence = example_speech(sr)
    out = rng.standard_normal(n_samples, dtype=np.float32) * np.float32(ROOM_NOISE_RMS)
    pos = int(round((neutral_s + 0.3) * sr))
    while pos < n_samples:
        trim = int(rng.uniform(0.0, 0.25) * sr)
        piece = sentence[trim:] * rng.uniform(0.6, 1.0)
        end = min(n_samples, pos + len(piece))
        out[pos:end] += piece[: end - pos]
        pos = end + int(rng.uniform(0.15, 0.9) * sr)
    return np.clip(out, -1.0, 1.0, out=out)


def fitted_speech(path: str | os.PathLike[str], *, n_samples: int, sr: int) -> np.ndarray:
    """A user's recording resampled to ``sr``, cut or zero-padded to ``n_samples``."""
    p = Path(path)
    if not p.is_file():
        raise VisproError(f"--audio {p} does not exist; pass a WAV/FLAC file of speech")
    x = load_audio(p, sr=sr)
    if len(x) >= n_samples:
        return x[:n_samples].copy()
    return np.concatenate([x, np.zeros(n_samples - len(x), np.float32)])


def loudness_envelope(audio: np.ndarray, sr: int) -> np.ndarray:
    """Speech loudness every :data:`HOP_S`, normalised so that loud speech is about 1.

    RMS over 30 ms windows (three 10 ms hops), divided by its 95th percentile over the
    active frames (RMS above 10 % of the maximum); 0 = silence.

    Returns
    -------
    env : ndarray [shape=(n_hops,)]
        Hop k covers ``k * HOP_S``; values in [0, ~1.3].
    """
    hop = int(round(HOP_S * sr))
    x = np.asarray(audio, dtype=np.float32)
    n_hops = max(1, int(np.ceil(len(x) / hop)))
    power = np.zeros(n_hops)
    for lo in range(0, n_hops, 6000):  # blocks of 60 s keep the squares small
        hi = min(n_hops, lo + 6000)
        block = np.zeros((hi - lo) * hop, dtype=np.float32)
        seg = x[lo * hop : hi * hop]
        block[: len(seg)] = seg
        power[lo:hi] = np.mean(block.reshape(-1, hop).astype(np.float64) ** 2, axis=1)
    # 30 ms window: this hop and its two neighbours
    power = np.convolve(power, np.ones(3) / 3.0, mode="same")
    rms = np.sqrt(np.maximum(power, 0.0))
    active = rms > 0.1 * rms.max()
    ref = np.percentile(rms[active], 95) if active.any() else 1.0
    env = rms / max(ref, 1e-9)
    # Below 3 x the room floor it is not speech: lips rest there.
    env[rms < 3 * ROOM_NOISE_RMS] = 0.0
    return env


def f0_contour(audio: np.ndarray, sr: int) -> np.ndarray:
    """F0 every :data:`HOP_S` (Hz, 0 where unvoiced), by pysptk's RAPT (60-300 Hz).

    Long recordings are analysed in 30 s blocks (RAPT copies its input several times).
    """
    import pysptk

    hop = int(round(HOP_S * sr))
    n_hops = max(1, int(np.ceil(len(audio) / hop)))
    out = np.zeros(n_hops)
    block = 3000  # hops: 30 s
    for lo in range(0, n_hops, block):
        seg = np.asarray(audio[lo * hop : (lo + block) * hop], dtype=np.float32) * 32768.0
        if len(seg) < 4 * hop:
            break  # too short for an F0 estimate: left unvoiced
        f0 = pysptk.rapt(seg, fs=sr, hopsize=hop, min=60, max=300, otype="f0")
        k = min(len(f0), n_hops - lo, block)
        out[lo : lo + k] = f0[:k]
    return out


def lowpass(x: np.ndarray, *, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass (for tracks sampled at ``rate_hz``)."""
    if len(x) < 16:
        return np.asarray(x, dtype=np.float64)
    b, a = signal.butter(2, cutoff_hz / (rate_hz / 2.0))
    return signal.filtfilt(b, a, x, padlen=min(len(x) - 1, 3 * max(len(a), len(b))))


def f0_peaks(f0: np.ndarray, *, min_gap_s: float = 1.0) -> np.ndarray:
    """Times (s) of prominent F0 peaks: maxima above the 75th voiced percentile.

    Returns
    -------
    ndarray [shape=(n_peaks,)]
    """
    voiced = f0 > 0
    if voiced.sum() < 10:
        return np.zeros(0)
    threshold = np.percentile(f0[voiced], 75)
    idx, _ = signal.find_peaks(
        np.where(voiced, f0, 0.0), height=threshold, distance=max(1, int(min_gap_s / HOP_S))
    )
    return idx * HOP_S
