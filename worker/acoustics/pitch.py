"""Fundamental frequency (F0) with Praat, and its conditioned form (thesis eq. 35).

The thesis measured F0 and energy with Praat [64]; praat-parselmouth runs the same Praat code.
Praat analyses on its own time grid (``time_step_s``, 10 ms by default at a 75 Hz floor); the
values are moved onto the capture's frame grid by :func:`pitch_on_frame_grid`.
"""

from __future__ import annotations

import numpy as np
import parselmouth
from scipy.interpolate import CubicSpline, PchipInterpolator

from worker.errors import VisproError

PITCH_METHODS = ("ac", "cc")  # Praat's autocorrelation and cross-correlation pitch trackers


def analyze_pitch(
    audio: np.ndarray,
    sr: int,
    *,
    pitch_floor_hz: float = 75.0,
    pitch_ceiling_hz: float = 600.0,
    method: str = "ac",
    time_step_s: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run Praat's pitch tracker on ``audio``.

    Parameters
    ----------
    audio : ndarray [shape=(n_samples,)]
        Mono samples, full scale +-1 (Praat reads them as pascals).
    sr : int
        Sampling rate in Hz.
    pitch_floor_hz, pitch_ceiling_hz : float
        Praat's "pitch floor" and "pitch ceiling" (defaults are Praat's own: 75 and 600 Hz;
        a ceiling suited to the speaker avoids octave jumps).
    method : {"ac", "cc"}
        Autocorrelation (Praat's default, recommended for intonation) or cross-correlation.
    time_step_s : float or None
        Analysis hop; None lets Praat choose 0.75 / pitch floor.

    Returns
    -------
    times_s : ndarray [shape=(n_analysis_frames,)]
        Centre time of each analysis frame, seconds from the first sample.
    f0_hz : ndarray [shape=(n_analysis_frames,)]
        F0 in Hz, NaN where Praat found the frame unvoiced.
    """
    if method not in PITCH_METHODS:
        raise VisproError(f"unknown pitch method {method!r}: use one of {', '.join(PITCH_METHODS)}")
    if not 0 < pitch_floor_hz < pitch_ceiling_hz:
        raise VisproError(
            f"pitch floor ({pitch_floor_hz} Hz) must be positive and below the "
            f"pitch ceiling ({pitch_ceiling_hz} Hz)"
        )
    if time_step_s is not None and time_step_s <= 0:
        raise VisproError(f"pitch time step must be positive, got {time_step_s} s")
    sound = parselmouth.Sound(np.asarray(audio, dtype=np.float64), sampling_frequency=float(sr))
    tracker = sound.to_pitch_ac if method == "ac" else sound.to_pitch_cc
    try:
        pitch = tracker(
            time_step=time_step_s,
            pitch_floor=float(pitch_floor_hz),
            pitch_ceiling=float(pitch_ceiling_hz),
        )
    except parselmouth.PraatError as exc:
        raise VisproError(
            f"Praat could not analyse the pitch of this audio "
            f"({len(audio) / sr:.3f} s at {sr} Hz): "
            f"{str(exc).splitlines()[0]}"
        ) from exc
    f0 = np.array(pitch.selected_array["frequency"], dtype=np.float64)
    f0[f0 <= 0] = np.nan  # Praat writes 0 for unvoiced frames
    return np.asarray(pitch.xs(), dtype=np.float64), f0


def pitch_on_frame_grid(
    times_s: np.ndarray, f0_hz: np.ndarray, *, n_frames: int, fps: float
) -> np.ndarray:
    """Move Praat's F0 track onto the frame grid (frame i at ``i / fps`` seconds).

    A frame is voiced when the nearest analysis frame is voiced; its F0 is the linear
    interpolation of the two analysis frames around it when both are voiced, otherwise the
    nearest one's value. Interpolation never bridges an unvoiced stretch.

    Returns
    -------
    f0_hz : ndarray [shape=(n_frames,)]
        NaN on unvoiced frames.
    """
    grid = np.arange(n_frames) / fps
    if times_s.size == 0:
        return np.full(n_frames, np.nan)
    right = np.clip(np.searchsorted(times_s, grid), 0, times_s.size - 1)
    left = np.clip(right - 1, 0, times_s.size - 1)
    nearest = np.where(np.abs(times_s[left] - grid) <= np.abs(times_s[right] - grid), left, right)
    span = times_s[right] - times_s[left]
    weight = np.where(span > 0, (grid - times_s[left]) / np.where(span > 0, span, 1.0), 0.0)
    weight = np.clip(weight, 0.0, 1.0)
    linear = f0_hz[left] * (1.0 - weight) + f0_hz[right] * weight
    both = np.isfinite(f0_hz[left]) & np.isfinite(f0_hz[right])
    out = np.where(both, linear, f0_hz[nearest])
    out[~np.isfinite(f0_hz[nearest])] = np.nan
    return out


def condition_f0(f0_hz: np.ndarray, *, interpolation: str = "cubic") -> np.ndarray:
    """Fill unvoiced gaps and bound the result to ``[0, max F0]`` (eq. 35).

    Parameters
    ----------
    f0_hz : ndarray [shape=(n_frames,)]
        F0 on the frame grid, NaN where unvoiced.
    interpolation : {"cubic", "pchip"}
        "cubic" is the thesis's cubic spline (not-a-knot) through the voiced frames; "pchip"
        is a shape-preserving alternative that cannot overshoot across long pauses.

    Returns
    -------
    f0_conditioned_hz : ndarray [shape=(n_frames,)]
        Equal to ``f0_hz`` on voiced frames. Before the first and after the last voiced frame
        the nearest voiced value is held (the thesis does not say; a spline extrapolated past
        its knots diverges). Values are clipped to ``[0, max(f0_hz)]`` as eq. 35 prescribes.

    Raises
    ------
    VisproError
        When no frame is voiced.
    """
    voiced = np.isfinite(f0_hz)
    if not voiced.any():
        raise VisproError(
            "the audio has no voiced frames: no F0 could be measured "
            "(silence, noise, or a pitch floor/ceiling that misses the voice)"
        )
    frames = np.arange(f0_hz.size, dtype=np.float64)
    knots, values = frames[voiced], f0_hz[voiced]
    if knots.size == 1:
        filled = np.full(f0_hz.size, values[0])
    else:
        if interpolation == "cubic":
            spline = CubicSpline(knots, values)
        elif interpolation == "pchip":
            spline = PchipInterpolator(knots, values)
        else:
            raise VisproError(
                f"unknown F0 gap interpolation {interpolation!r}: use 'cubic' or 'pchip'"
            )
        inside = (frames >= knots[0]) & (frames <= knots[-1])
        filled = np.empty(f0_hz.size)
        filled[inside] = spline(frames[inside])
        filled[frames < knots[0]] = values[0]
        filled[frames > knots[-1]] = values[-1]
    filled[voiced] = values  # the spline passes through its knots; keep them bit-exact
    return np.clip(filled, 0.0, float(values.max()))  # eq. 35
