"""Facial animation parameter units (FAPU) measured on the neutral pose (docs/contracts.md).

The neutral reference ("frame 0" of the thesis) is the per-marker median position over the
first ``neutral_s`` seconds, which is robust to a blink of tracking noise or a lone
interpolated frame; the FAPUs are distances on that reference, in pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from worker.errors import VisproError
from worker.fap.table import FAPU_DIVISOR
from worker.markers import MARKER_INDEX, N_MARKERS


@dataclass(frozen=True)
class Fapu:
    """The four neutral-face distances, in pixels (NOT yet divided by 1024).

    Attributes
    ----------
    ens0 : float
        nose_bridge to nose_tip (the bridge stands in for the eye line).
    mns0 : float
        nose_tip to lip_top.
    mw0 : float
        lip_corner_left to lip_corner_right.
    es0 : float
        brow_inner_left to brow_inner_right (stand-in: no eye markers).
    """

    ens0: float
    mns0: float
    mw0: float
    es0: float

    def unit_px(self, unit: str) -> float:
        """Pixels per FAP unit for ``"ENS"``, ``"MNS"``, ``"MW"`` or ``"ES"`` (X0 / 1024)."""
        base = {"ENS": self.ens0, "MNS": self.mns0, "MW": self.mw0, "ES": self.es0}[unit]
        return base / FAPU_DIVISOR


def neutral_frame_count(n_frames: int, *, fps: float, neutral_s: float) -> int:
    """How many leading frames form the neutral pose (at least one)."""
    return max(1, min(n_frames, int(round(neutral_s * fps))))


def neutral_reference(
    positions: np.ndarray, *, fps: float = 30.0, neutral_s: float = 2.0
) -> np.ndarray:
    """The neutral-pose reference positions: per-marker median over the first ``neutral_s``.

    Parameters
    ----------
    positions : ndarray [shape=(n_frames, 17, 2)]
        Marker positions in pixels.
    fps : float
        Frame rate of the grid.
    neutral_s : float
        Length of the neutral pose at the start of the capture, seconds.

    Returns
    -------
    ndarray [shape=(17, 2)]
    """
    n0 = neutral_frame_count(positions.shape[0], fps=fps, neutral_s=neutral_s)
    return np.median(positions[:n0], axis=0)


def _dist(ref: np.ndarray, a: str, b: str) -> float:
    return float(np.hypot(*(ref[MARKER_INDEX[a]] - ref[MARKER_INDEX[b]])))


def measure_fapu(reference: np.ndarray) -> Fapu:
    """Measure the FAPUs on neutral reference positions.

    Parameters
    ----------
    reference : ndarray [shape=(17, 2)]
        Neutral-pose marker positions (:func:`neutral_reference`), pixels.

    Returns
    -------
    Fapu

    Raises
    ------
    VisproError
        If any of the distances is below one pixel (markers merged or mislabelled).
    """
    reference = np.asarray(reference, dtype=np.float64)
    if reference.shape != (N_MARKERS, 2):
        raise VisproError(
            f"neutral reference must have shape ({N_MARKERS}, 2), got {reference.shape}"
        )
    fapu = Fapu(
        ens0=_dist(reference, "nose_bridge", "nose_tip"),
        mns0=_dist(reference, "nose_tip", "lip_top"),
        mw0=_dist(reference, "lip_corner_left", "lip_corner_right"),
        es0=_dist(reference, "brow_inner_left", "brow_inner_right"),
    )
    for name, value in vars(fapu).items():
        if not value >= 1.0:
            raise VisproError(
                f"neutral pose: FAPU {name.upper()} is {value:.2f} px; the "
                "markers that define it overlap or are mislabelled in the first "
                "seconds of the capture"
            )
    return fapu
