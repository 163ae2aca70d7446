"""Speech energy in dB (Praat's intensity), on the frame grid."""

from __future__ import annotations

import numpy as np
import parselmouth

from worker.errors import VisproError


def analyze_intensity(
    audio: np.ndarray,
    sr: int,
    *,
    pitch_floor_hz: float = 75.0,
    time_step_s: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Praat's intensity contour: dB re 2e-5 Pa, samples read as pascals.

    A full-scale sine (amplitude 1) reads about 91 dB, so the thesis's 45 dB release
    threshold sits about 46 dB below full scale. ``pitch_floor_hz`` sets Praat's analysis
    window (3.2 / floor) so that pitch periods do not ripple the contour.

    Returns
    -------
    times_s : ndarray [shape=(n_analysis_frames,)]
    intensity_db : ndarray [shape=(n_analysis_frames,)]
    """
    sound = parselmouth.Sound(np.asarray(audio, dtype=np.float64), sampling_frequency=float(sr))
    try:
        intensity = sound.to_intensity(minimum_pitch=float(pitch_floor_hz), time_step=time_step_s)
    except parselmouth.PraatError as exc:
        raise VisproError(
            f"Praat could not measure the intensity of this audio "
            f"({len(audio) / sr:.3f} s): {str(exc).splitlines()[0]}"
        ) from exc
    return (
        np.asarray(intensity.xs(), dtype=np.float64),
        np.asarray(intensity.values[0], dtype=np.float64),
    )


def intensity_on_frame_grid(
    times_s: np.ndarray,
    intensity_db: np.ndarray,
    *,
    n_frames: int,
    fps: float,
    floor_db: float = 0.0,
) -> np.ndarray:
    """Linear interpolation of the intensity onto frame times ``i / fps``.

    Frames before the first or after the last analysis frame hold the edge value. Values are
    floored at ``floor_db`` because Praat reports digital silence as -300 dB, which would
    dominate averages and the energy x F0 product.

    Returns
    -------
    energy_db : ndarray [shape=(n_frames,)]
    """
    grid = np.arange(n_frames) / fps
    if times_s.size == 0:
        return np.full(n_frames, floor_db)
    return np.maximum(np.interp(grid, times_s, intensity_db), floor_db)
