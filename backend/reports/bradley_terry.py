"""Bradley-Terry scale of the conditions (Bradley & Terry 1952).

Each condition i has a strength beta_i; the probability that i is chosen over j is

    P(i > j) = 1 / (1 + exp(-(beta_i - beta_j))).

With W[i, j] the number of times i was chosen over j (either panel), the log-likelihood

    LL(beta) = sum_{i != j} W[i, j] * log P(i > j)

is concave; it is maximised by Newton-Raphson, which gives the same estimate as a logistic
regression without intercept on the design e_i - e_j (statsmodels ``Logit``/``GLM``; the
tests check this). Only differences are identified: the scale is fixed by sum(beta) = 0, so
no condition is privileged, and the covariance is the Moore-Penrose inverse of the Fisher
information (its null space is exactly the direction the constraint removes). Confidence
intervals are Wald intervals beta_i -/+ z * se_i.

Identical pairs (a condition against itself) say nothing about the strengths and are
skipped. The maximum-likelihood estimate exists only if, for every split of the conditions
into two groups, each group was chosen over the other at least once (the "beats" graph is
strongly connected; Ford 1957, Hunter 2004); otherwise the block's scale is reported as not
estimable, with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats
from scipy.sparse.csgraph import connected_components

MAX_ITER = 100
TOL = 1e-10


def win_matrix(left_chosen: np.ndarray, right_chosen: np.ndarray) -> np.ndarray:
    """Times each condition was chosen over each other one, whichever panel it was in.

    Parameters
    ----------
    left_chosen, right_chosen : ndarray [shape=(n_conditions, n_conditions)]
        One block's cell counts (rows left, columns right).

    Returns
    -------
    ndarray [shape=(n_conditions, n_conditions), int64]
        ``W[i, j]``; the diagonal (identical pairs) is zero.
    """
    wins = np.asarray(left_chosen) + np.asarray(right_chosen).T
    wins = wins.copy()
    np.fill_diagonal(wins, 0)
    return wins


def _log_likelihood(beta: np.ndarray, wins: np.ndarray) -> float:
    gap = beta[:, None] - beta[None, :]
    # log P(i > j) = -log(1 + exp(-gap)), computed stably.
    return float(-(wins * np.logaddexp(0.0, -gap)).sum())


def fit_bradley_terry(
    wins: np.ndarray, *, conditions: Sequence[str], confidence: float = 0.95
) -> dict:
    """Maximum-likelihood Bradley-Terry strengths with Wald confidence intervals.

    Parameters
    ----------
    wins : ndarray [shape=(n_conditions, n_conditions)]
        ``W[i, j]`` = times i was chosen over j; the diagonal is ignored.
    conditions : sequence of str [shape=(n_conditions,)]
    confidence : float

    Returns
    -------
    dict
        ``estimable``, ``reference`` ("sum-to-zero"), ``n_comparisons``,
        ``log_likelihood``, ``iterations``, ``conditions`` (one record per condition:
        ``condition, strength, se, ci_lower, ci_upper, worth``; None for a condition with no
        comparison), ``preference`` (matrix of fitted P(row > column)) and ``note``.
    """
    wins = np.asarray(wins, dtype=np.float64).copy()
    np.fill_diagonal(wins, 0.0)
    n_c = wins.shape[0]
    total = wins + wins.T
    active = np.flatnonzero(total.sum(axis=1) > 0)
    result = {
        "estimable": False,
        "reference": "sum-to-zero",
        "confidence": confidence,
        "n_comparisons": int(wins.sum()),
        "log_likelihood": None,
        "iterations": 0,
        "conditions": [_row(c) for c in conditions],
        "preference": None,
        "note": None,
    }
    if active.size < 2:
        result["note"] = "fewer than two conditions were compared with a different one"
        return result
    w = wins[np.ix_(active, active)]
    n_comp, labels = connected_components(w > 0, directed=True, connection="strong")
    if n_comp > 1:
        result["note"] = _separation_note(w, labels, [conditions[k] for k in active])
        return result

    beta = np.zeros(active.size)
    ll = _log_likelihood(beta, w)
    n_w = w + w.T
    won = w.sum(axis=1)
    iterations = 0
    for iterations in range(1, MAX_ITER + 1):  # noqa: B007 - the count is reported
        prob = 1.0 / (1.0 + np.exp(-(beta[:, None] - beta[None, :])))
        grad = won - (n_w * prob).sum(axis=1)
        info = _information(n_w, prob)
        step = np.linalg.pinv(info) @ grad
        step -= step.mean()
        # Newton on a concave function; halve the step if it overshoots.
        for _ in range(50):
            trial = beta + step
            trial_ll = _log_likelihood(trial, w)
            if trial_ll >= ll - 1e-12 * abs(ll):
                break
            step /= 2.0
        beta, ll = trial, trial_ll
        if np.max(np.abs(step)) < TOL:
            break

    prob = 1.0 / (1.0 + np.exp(-(beta[:, None] - beta[None, :])))
    cov = np.linalg.pinv(_information(n_w, prob))
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    z = float(stats.norm.ppf(0.5 + confidence / 2.0))
    worth = np.exp(beta - beta.max())
    worth /= worth.sum()
    rows = [_row(c) for c in conditions]
    for k, idx in enumerate(active.tolist()):
        rows[idx] = _row(
            conditions[idx],
            strength=float(beta[k]),
            se=float(se[k]),
            ci_lower=float(beta[k] - z * se[k]),
            ci_upper=float(beta[k] + z * se[k]),
            worth=float(worth[k]),
        )
    preference = np.full((n_c, n_c), np.nan)
    preference[np.ix_(active, active)] = prob
    np.fill_diagonal(preference, np.nan)
    result.update(
        estimable=True,
        log_likelihood=ll,
        iterations=iterations,
        conditions=rows,
        preference=[[None if np.isnan(v) else float(v) for v in row] for row in preference],
    )
    if active.size < n_c:
        missing = [conditions[k] for k in range(n_c) if k not in set(active.tolist())]
        result["note"] = (
            f"not compared with any other condition: {', '.join(missing)}; "
            f"the scale sums to zero over the others"
        )
    return result


def _information(n_w: np.ndarray, prob: np.ndarray) -> np.ndarray:
    """Fisher information of beta: a graph Laplacian with weights N_ij p_ij p_ji."""
    weight = n_w * prob * prob.T
    np.fill_diagonal(weight, 0.0)
    return np.diag(weight.sum(axis=1)) - weight


def _separation_note(w: np.ndarray, labels: np.ndarray, names: list[str]) -> str:
    never = [names[k] for k in range(len(names)) if w[k].sum() == 0]
    always = [names[k] for k in range(len(names)) if w[:, k].sum() == 0]
    parts = []
    if never:
        parts.append(f"never chosen over another condition: {', '.join(never)}")
    if always:
        parts.append(f"never passed over for another condition: {', '.join(always)}")
    if not parts:
        groups = {}
        for k, lab in enumerate(labels.tolist()):
            groups.setdefault(lab, []).append(names[k])
        parts.append(
            "the conditions split into groups where one always wins: "
            + "; ".join(", ".join(g) for g in groups.values())
        )
    return "no maximum-likelihood scale exists (" + "; ".join(parts) + "); more ballots are needed"


def _row(condition: str, **values) -> dict:
    rec = {
        "condition": condition,
        "strength": None,
        "se": None,
        "ci_lower": None,
        "ci_upper": None,
        "worth": None,
    }
    rec.update(values)
    return rec
