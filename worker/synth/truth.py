"""Ground truth of a synthetic capture: the true FAPs and the truth.csv file.

truth.csv (docs/contracts.md) has one row per grid frame and the columns
``frame, time_s, pitch_rad, yaw_rad, roll_rad``, then ``<marker>_x, <marker>_y,
<marker>_visible`` for each marker in MARKER_IDS order, then ``fap4 ... fap50``
(:data:`TRUTH_FAPS`). Positions are the projected marker centres in pixels (origin at the
centre of the top-left pixel, x right, y down), also for frames where the marker is hidden.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from worker.errors import VisproError
from worker.fileio import atomic_path
from worker.markers import MARKER_IDS, N_MARKERS

TRUTH_FAPS: tuple[int, ...] = (4, 5, 6, 7, 12, 13, 31, 32, 33, 34, 48, 49, 50)
FAP_UNITS_PER_FAPU = 1024.0  # a FAPU is its neutral distance / 1024 (MPEG-4)
FAP_UNITS_PER_RAD = 1e5  # head rotations in 1e-5 rad (MPEG-4)


def truth_columns() -> list[str]:
    """The header of truth.csv, in order."""
    cols = ["frame", "time_s", "pitch_rad", "yaw_rad", "roll_rad"]
    for m in MARKER_IDS:
        cols += [f"{m}_x", f"{m}_y", f"{m}_visible"]
    cols += [f"fap{k}" for k in TRUTH_FAPS]
    return cols


def true_faps(
    *,
    opening_mm: np.ndarray,
    stretch_mm: np.ndarray,
    brow_mm: np.ndarray,
    angles_rad: np.ndarray,
    fapu_mm: dict[str, float],
) -> dict[int, np.ndarray]:
    """The true FAPs of docs/contracts.md from the true motion.

    fap4 = -0.1 o 1024/MNS0 (lip_top up), fap5 = -0.9 o 1024/MNS0 (lip_bottom down),
    fap12 = fap13 = -0.4 o 1024/MNS0 (corners down), fap6 = fap7 = (s/2) 1024/MW0
    (corners outward), fap31..34 = r 1024/ENS0 (brows up), fap48..50 = angle 1e5.

    Parameters
    ----------
    opening_mm, stretch_mm, brow_mm : ndarray [shape=(n,)]
    angles_rad : ndarray [shape=(n, 3)]
        pitch, yaw, roll.
    fapu_mm : dict
        ENS0, MNS0, MW0 in mm (geometry.Subject.fapu_mm).

    Returns
    -------
    dict of FAP number -> ndarray [shape=(n,)]
    """
    mns = fapu_mm["MNS0"] / FAP_UNITS_PER_FAPU
    mw = fapu_mm["MW0"] / FAP_UNITS_PER_FAPU
    ens = fapu_mm["ENS0"] / FAP_UNITS_PER_FAPU
    o = np.asarray(opening_mm, float)
    corner_down = -0.4 * o / mns
    stretch = 0.5 * np.asarray(stretch_mm, float) / mw
    brow = np.asarray(brow_mm, float) / ens
    a = np.asarray(angles_rad, float) * FAP_UNITS_PER_RAD
    return {
        4: -0.1 * o / mns,
        5: -0.9 * o / mns,
        6: stretch,
        7: stretch.copy(),
        12: corner_down,
        13: corner_down.copy(),
        31: brow,
        32: brow.copy(),
        33: brow.copy(),
        34: brow.copy(),
        48: a[:, 0],
        49: a[:, 1],
        50: a[:, 2],
    }


@dataclass
class Truth:
    """truth.csv as arrays.

    Attributes
    ----------
    time_s : ndarray [shape=(n,)]
    positions : ndarray [shape=(n, 17, 2)]
    visible : ndarray [shape=(n, 17), dtype=bool]
    angles : ndarray [shape=(n, 3)]
        pitch, yaw, roll in radians.
    faps : dict of int -> ndarray [shape=(n,)]
    """

    time_s: np.ndarray
    positions: np.ndarray
    visible: np.ndarray
    angles: np.ndarray
    faps: dict[int, np.ndarray]

    @property
    def n_frames(self) -> int:
        return int(self.time_s.shape[0])


def _rows(truth: Truth, lo: int, hi: int) -> list[str]:
    cols = [np.arange(lo, hi).astype(str), np.char.mod("%.6f", truth.time_s[lo:hi])]
    cols += [np.char.mod("%.9f", truth.angles[lo:hi, k]) for k in range(3)]
    for m in range(N_MARKERS):
        cols += [
            np.char.mod("%.4f", truth.positions[lo:hi, m, 0]),
            np.char.mod("%.4f", truth.positions[lo:hi, m, 1]),
            truth.visible[lo:hi, m].astype(np.int64).astype(str),
        ]
    cols += [np.char.mod("%.4f", truth.faps[k][lo:hi]) for k in TRUTH_FAPS]
    return [",".join(row) + "\n" for row in zip(*cols, strict=True)]


def write_truth_csv(path: str | os.PathLike[str], truth: Truth) -> None:
    """Write ``truth`` as truth.csv (atomically; positions to 1e-4 px).

    Written in blocks of rows so that a long capture's table never sits in memory as text.
    """
    with atomic_path(path) as tmp, tmp.open("w", encoding="utf-8", newline="\n") as f:
        f.write(",".join(truth_columns()) + "\n")
        for lo in range(0, truth.n_frames, 2000):
            f.writelines(_rows(truth, lo, min(truth.n_frames, lo + 2000)))


def load_truth(path: str | os.PathLike[str]) -> Truth:
    """Read a truth.csv written by :func:`write_truth_csv`.

    Raises
    ------
    VisproError
        Missing file, or a header that is not the truth.csv layout.
    """
    p = Path(path)
    if not p.is_file():
        raise VisproError(f"{p} does not exist; synth-capture writes truth.csv beside the video")
    with p.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header != truth_columns():
            raise VisproError(
                f"{p.name} is not a truth.csv (unexpected header); "
                f"regenerate it with vispro synth-capture"
            )
        rows = [r for r in reader if r]
    data = np.array(rows, dtype=np.float64).reshape(len(rows), len(header))
    marker_block = data[:, 5 : 5 + 3 * N_MARKERS].reshape(len(rows), N_MARKERS, 3)
    faps = {k: data[:, 5 + 3 * N_MARKERS + j].copy() for j, k in enumerate(TRUTH_FAPS)}
    return Truth(
        time_s=data[:, 1].copy(),
        positions=marker_block[:, :, :2].copy(),
        visible=marker_block[:, :, 2] > 0.5,
        angles=data[:, 2:5].copy(),
        faps=faps,
    )
