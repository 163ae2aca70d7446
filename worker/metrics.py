"""How a condition's prosody compares with the ground truth, per FAP channel.

For each condition, per prosody FAP (31-34, 48-50): mean and standard deviation (the layout
of the thesis's Table 8), Pearson correlation with the ground truth, mean absolute jerk and
the spectral centroid; over the three head channels together, the first canonical
correlation with the ground truth's head motion. Standard deviations are population
(ddof = 0). Undefined values (a correlation with a flat channel) are None.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import welch

from worker.fap.stream import FapStream
from worker.prosody.conditions import HEAD_FAPS, PROSODY_FAPS

FLAT_STD = 1e-9  # a channel this flat has no defined correlation
TABLE8_LABELS = {
    31: "inner brow L",
    32: "inner brow R",
    33: "mid brow L",
    34: "mid brow R",
    48: "head pitch",
    49: "head yaw",
    50: "head roll",
}


def pearson_r(x: np.ndarray, y: np.ndarray) -> float | None:
    """Pearson correlation of two equal-length series; None if either is flat."""
    x = np.asarray(x, dtype=np.float64) - np.mean(x)
    y = np.asarray(y, dtype=np.float64) - np.mean(y)
    sx, sy = np.sqrt(np.mean(x * x)), np.sqrt(np.mean(y * y))
    if sx < FLAT_STD or sy < FLAT_STD:
        return None
    return float(np.clip(np.mean(x * y) / (sx * sy), -1.0, 1.0))


def first_canonical_correlation(x: np.ndarray, y: np.ndarray) -> float | None:
    """Largest canonical correlation between the columns of ``x`` and ``y``.

    Parameters
    ----------
    x, y : ndarray [shape=(n_frames, p)], [shape=(n_frames, q)]
        Flat columns are dropped; None when either side has no moving column.
    """

    def basis(a: np.ndarray) -> np.ndarray | None:
        a = np.asarray(a, dtype=np.float64)
        a = a - a.mean(axis=0)
        a = a[:, a.std(axis=0) > FLAT_STD]
        if a.shape[1] == 0:
            return None
        q, r = np.linalg.qr(a)
        keep = np.abs(np.diag(r)) > 1e-10 * np.abs(np.diag(r)).max()
        return q[:, keep]

    qx, qy = basis(x), basis(y)
    if qx is None or qy is None:
        return None
    return float(np.clip(np.linalg.svd(qx.T @ qy, compute_uv=False)[0], 0.0, 1.0))


def mean_abs_jerk(x: np.ndarray, *, fps: float) -> float:
    """Mean |d^3x/dt^3| by third differences, in the series' unit per s^3."""
    x = np.asarray(x, dtype=np.float64)
    if x.size < 4:
        return 0.0
    return float(np.mean(np.abs(np.diff(x, n=3))) * fps**3)


def spectral_centroid_hz(x: np.ndarray, *, fps: float) -> float | None:
    """Power-weighted mean frequency of ``x`` (mean removed; Welch, 256-frame windows).

    None for a flat series.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.size < 8 or x.std() < FLAT_STD:
        return None
    freqs, power = welch(x - x.mean(), fs=fps, nperseg=min(256, x.size), detrend="constant")
    total = power[1:].sum()
    if total <= 0:
        return None
    return float((freqs[1:] * power[1:]).sum() / total)


def condition_metrics(
    stream: FapStream, ground_truth: FapStream, *, faps: tuple[int, ...] = PROSODY_FAPS
) -> dict:
    """Metrics of one condition's stream against the ground truth of the same segment.

    Returns
    -------
    dict
        ``{"channels": {"fap31": {"mean", "std", "pearson_r", "mean_abs_jerk",
        "spectral_centroid_hz"}, ...}, "head_cca": float | None}``.
    """
    if stream.n_frames != ground_truth.n_frames:
        raise ValueError("condition and ground truth must have the same number of frames")
    channels = {}
    for number in faps:
        x, ref = stream.fap(number), ground_truth.fap(number)
        channels[f"fap{number}"] = {
            "mean": float(x.mean()),
            "std": float(x.std()),
            "pearson_r": pearson_r(x, ref),
            "mean_abs_jerk": mean_abs_jerk(x, fps=stream.fps),
            "spectral_centroid_hz": spectral_centroid_hz(x, fps=stream.fps),
        }
    head = np.column_stack([stream.fap(n) for n in HEAD_FAPS])
    head_ref = np.column_stack([ground_truth.fap(n) for n in HEAD_FAPS])
    return {"channels": channels, "head_cca": first_canonical_correlation(head, head_ref)}


def _fmt(value: float | None, width: int) -> str:
    if value is None:
        return "-".rjust(width)
    return f"{value:{width}.2f}"


def format_table(metrics: dict[str, dict], *, faps: tuple[int, ...] = PROSODY_FAPS) -> str:
    """Plain-text table: one block per condition with Table 8's st dev and mean rows, then
    Pearson r and mean |jerk|, and the head CCA."""
    width = 13
    head = (
        "condition".ljust(16)
        + "statistic".ljust(11)
        + "".join(TABLE8_LABELS.get(n, f"fap{n}").rjust(width) for n in faps)
    )
    lines = [head, "-" * len(head)]
    for name, m in metrics.items():
        ch = m["channels"]
        for label, key in (
            ("st dev", "std"),
            ("mean", "mean"),
            ("pearson r", "pearson_r"),
            ("|jerk|/s^3", "mean_abs_jerk"),
        ):
            lines.append(
                name[:15].ljust(16)
                + label.ljust(11)
                + "".join(_fmt(ch[f"fap{n}"][key], width) for n in faps)
            )
            name = ""
        lines.append("".ljust(16) + "head CCA".ljust(11) + _fmt(m["head_cca"], width))
    return "\n".join(lines)
