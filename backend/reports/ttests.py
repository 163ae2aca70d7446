"""Pairwise paired t-tests over participants within a block (thesis Tables 7, 12).

For one block, every participant has a score per condition (how often they chose it in
that block). For each pair of conditions i < j in the study's order, the difference
d_p = score_p(i) - score_p(j) over the n participants gives

    mean  = sum(d) / n
    sd    = sqrt(sum((d - mean)^2) / (n - 1))
    se    = sd / sqrt(n)
    CI    = mean -/+ t_{0.975, n-1} * se
    t     = mean / se,  df = n - 1,  p = 2 * P(T_{df} > |t|)   (two-tailed)
    d_z   = mean / sd                                            (Cohen's d for paired data)

as SPSS's "Paired Samples Test" prints them (Table 7). The p values of one block's pairs are
also Holm-corrected (Holm 1979) as one family.

When every difference is equal (sd = 0) the t statistic is undefined; SPSS prints no t for
such a pair. Here t, p, Holm p and d_z are then None with a note, and the pair is left out of
the Holm family; mean, sd = 0, se = 0 and the degenerate CI [mean, mean] are still given.
With fewer than two participants only the mean is given.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats

#: Relative size under which a standard deviation counts as zero; the scores are integer
#: counts, so a true zero is exact and anything this small is rounding.
ZERO_SD = 1e-12


def holm(p_values: Sequence[float | None]) -> list[float | None]:
    """Holm's step-down adjusted p values (Holm 1979); None entries stay None.

    With the m defined p values sorted ascending, p_(1) <= ... <= p_(m),
    adjusted p_(k) = max_{j <= k} min(1, (m - j + 1) * p_(j)).

    Parameters
    ----------
    p_values : sequence of float or None [shape=(n,)]

    Returns
    -------
    list of float or None [shape=(n,)]
    """
    known = [k for k, p in enumerate(p_values) if p is not None]
    out: list[float | None] = [None] * len(p_values)
    if not known:
        return out
    p = np.asarray([p_values[k] for k in known], dtype=np.float64)
    m = p.size
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    adjusted = np.maximum.accumulate(scaled)
    for rank, idx in enumerate(order.tolist()):
        out[known[idx]] = float(adjusted[rank])
    return out


def condition_pairs(n_conditions: int) -> list[tuple[int, int]]:
    """The pairs (i, j), i < j, in the order of Table 7: (0,1), (0,2), ..., (n-2, n-1)."""
    return [(i, j) for i in range(n_conditions) for j in range(i + 1, n_conditions)]


def paired_ttests(scores: np.ndarray, *, confidence: float = 0.95) -> list[dict]:
    """Paired t-tests of every condition pair for one block.

    Parameters
    ----------
    scores : ndarray [shape=(n_participants, n_conditions)]
        Each participant's score of each condition in the block.
    confidence : float
        Level of the confidence interval of the mean difference.

    Returns
    -------
    list of dict, one per pair in :func:`condition_pairs` order
        Keys ``i, j, n, mean, sd, se, ci_lower, ci_upper, t, df, p, p_holm, d_z, note``
        (floats, or None where undefined).
    """
    scores = np.asarray(scores, dtype=np.float64)
    n, n_c = scores.shape
    pairs = condition_pairs(n_c)
    if not pairs:
        return []
    first = np.array([i for i, _ in pairs])
    second = np.array([j for _, j in pairs])
    diff = scores[:, first] - scores[:, second]  # (n, n_pairs)
    records: list[dict] = []
    if n == 0:
        for i, j in pairs:
            records.append(_record(i, j, 0, note="no participants"))
        return records
    mean = diff.mean(axis=0)
    if n < 2:
        for k, (i, j) in enumerate(pairs):
            records.append(
                _record(i, j, n, mean=float(mean[k]), note="one participant: no standard deviation")
            )
        return records
    df = n - 1
    sd = diff.std(axis=0, ddof=1)
    se = sd / np.sqrt(n)
    t_crit = float(stats.t.ppf(0.5 + confidence / 2.0, df))
    degenerate = sd <= ZERO_SD * np.maximum(1.0, np.abs(mean))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(degenerate, np.nan, mean / se)
    p = np.where(degenerate, np.nan, 2.0 * stats.t.sf(np.abs(t), df))
    for k, (i, j) in enumerate(pairs):
        if degenerate[k]:
            records.append(
                _record(
                    i,
                    j,
                    n,
                    mean=float(mean[k]),
                    sd=0.0,
                    se=0.0,
                    ci_lower=float(mean[k]),
                    ci_upper=float(mean[k]),
                    df=df,
                    note=f"every participant's difference is {mean[k]:g}: standard error 0, "
                    f"t undefined",
                )
            )
        else:
            records.append(
                _record(
                    i,
                    j,
                    n,
                    mean=float(mean[k]),
                    sd=float(sd[k]),
                    se=float(se[k]),
                    ci_lower=float(mean[k] - t_crit * se[k]),
                    ci_upper=float(mean[k] + t_crit * se[k]),
                    t=float(t[k]),
                    df=df,
                    p=float(p[k]),
                    d_z=float(mean[k] / sd[k]),
                )
            )
    for rec, adjusted in zip(records, holm([r["p"] for r in records]), strict=True):
        rec["p_holm"] = adjusted
    return records


def _record(i: int, j: int, n: int, **values) -> dict:
    rec = {
        "i": i,
        "j": j,
        "n": n,
        "mean": None,
        "sd": None,
        "se": None,
        "ci_lower": None,
        "ci_upper": None,
        "t": None,
        "df": None,
        "p": None,
        "p_holm": None,
        "d_z": None,
        "note": None,
    }
    rec.update(values)
    return rec
