"""The in-memory FAP stream every stage passes around."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

N_FAPS = 68  # MPEG-4 defines FAPs 1..68; column k-1 holds FAP k


@dataclass
class FapStream:
    """A stream of MPEG-4 FAP values on a constant frame grid.

    Attributes
    ----------
    values : ndarray [shape=(n_frames, 68), dtype=float64]
        FAP k is column ``k - 1``, in its MPEG-4 unit (FAPU/1024 or 1e-5 rad). Columns not
        in ``mask`` are ignored (and written as absent).
    mask : ndarray [shape=(68,), dtype=bool]
        Which FAPs the stream carries.
    fps : float
        Frame rate of the grid; frame i is at time ``i / fps``.
    name : str
        A short name (no spaces) written into the .fap header.
    """

    values: np.ndarray
    mask: np.ndarray
    fps: float = 30.0
    name: str = "vispro"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float64)
        self.mask = np.asarray(self.mask, dtype=bool)
        if self.values.ndim != 2 or self.values.shape[1] != N_FAPS:
            raise ValueError(
                f"FAP values must have shape (n_frames, {N_FAPS}), got {self.values.shape}"
            )
        if self.mask.shape != (N_FAPS,):
            raise ValueError(f"FAP mask must have shape ({N_FAPS},), got {self.mask.shape}")

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    def fap(self, number: int) -> np.ndarray:
        """The series of FAP ``number`` (1-based, as MPEG-4 numbers them)."""
        return self.values[:, number - 1]

    def set_fap(self, number: int, series: np.ndarray) -> None:
        self.values[:, number - 1] = series
        self.mask[number - 1] = True

    @classmethod
    def empty(cls, n_frames: int, *, fps: float = 30.0, name: str = "vispro") -> FapStream:
        return cls(np.zeros((n_frames, N_FAPS)), np.zeros(N_FAPS, dtype=bool), fps, name)

    def copy(self, *, name: str | None = None) -> FapStream:
        return FapStream(
            self.values.copy(), self.mask.copy(), self.fps, name or self.name, dict(self.meta)
        )
