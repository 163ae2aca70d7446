"""Position bias: do participants prefer the left panel?

Without a position bias a participant chooses left half the time. Two exact two-sided
binomial tests against 0.5 (Clopper-Pearson 95% interval for the proportion):

- over all counted ballots: a left preference here can also come from an unbalanced design,
  so the study should show every ordered pair (each condition on both sides);
- on identical pairs only (the same condition on both sides): here any departure from 0.5
  is a pure position preference, since the two stimuli are the same.

The tests treat ballots as independent; ballots of one participant are not, so read the p
value as descriptive when a few participants give most ballots.
"""

from __future__ import annotations

import numpy as np
from scipy import stats


def left_choice_test(chose_left: np.ndarray, *, confidence: float = 0.95) -> dict:
    """Proportion of left choices and the exact binomial test against 0.5.

    Parameters
    ----------
    chose_left : ndarray [shape=(n_ballots,), bool]

    Returns
    -------
    dict
        ``n``, ``n_left``, ``proportion_left``, ``ci_lower``, ``ci_upper``, ``p`` (None when
        there is no ballot).
    """
    chose_left = np.asarray(chose_left, dtype=bool)
    n = int(chose_left.size)
    n_left = int(np.count_nonzero(chose_left))
    if n == 0:
        return {
            "n": 0,
            "n_left": 0,
            "proportion_left": None,
            "ci_lower": None,
            "ci_upper": None,
            "p": None,
        }
    test = stats.binomtest(n_left, n, 0.5, alternative="two-sided")
    ci = test.proportion_ci(confidence_level=confidence, method="exact")
    return {
        "n": n,
        "n_left": n_left,
        "proportion_left": n_left / n,
        "ci_lower": float(ci.low),
        "ci_upper": float(ci.high),
        "p": float(test.pvalue),
    }
