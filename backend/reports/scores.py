"""Collapsed scores (thesis Tables 6, 11) and per-participant scores (input of Tables 7, 12).

The score of a condition is the number of times it was chosen, wherever it was shown
(left or right panel). An identical pair (a condition against itself) always gives its one
vote to that condition, as in the thesis: Table 6 counts 16 pairs x 5 participants = 80
votes per segment.
"""

from __future__ import annotations

import numpy as np

from backend.reports.ballots import Ballots


def chosen_condition(ballots: Ballots) -> np.ndarray:
    """The condition each ballot voted for: left if "A", right if "B".

    Returns
    -------
    ndarray [shape=(n_ballots,), int64]
    """
    return np.where(ballots.chose_left, ballots.left, ballots.right)


def participant_scores(
    ballots: Ballots, used: np.ndarray, rank: np.ndarray, n_participants: int
) -> np.ndarray:
    """How often each included participant chose each condition, per block.

    Parameters
    ----------
    ballots : Ballots
    used : ndarray [shape=(n_ballots,), bool]
        The ballots that count.
    rank : ndarray [shape=(n_all_participants,), int64]
        Position of each participant among the included ones (-1 if excluded).
    n_participants : int

    Returns
    -------
    ndarray [shape=(n_blocks, n_participants, n_conditions), int64]
    """
    n_b, n_c = len(ballots.blocks), len(ballots.conditions)
    flat = (
        ballots.block[used] * n_participants + rank[ballots.participant[used]]
    ) * n_c + chosen_condition(ballots)[used]
    counts = np.bincount(flat, minlength=n_b * n_participants * n_c)
    return counts.reshape(n_b, n_participants, n_c)


def participant_presence(
    ballots: Ballots, used: np.ndarray, rank: np.ndarray, n_participants: int
) -> np.ndarray:
    """Whether each included participant has at least one counted ballot in each block.

    Returns
    -------
    ndarray [shape=(n_blocks, n_participants), bool]
    """
    n_b = len(ballots.blocks)
    flat = ballots.block[used] * n_participants + rank[ballots.participant[used]]
    return np.bincount(flat, minlength=n_b * n_participants).reshape(n_b, n_participants) > 0


def collapsed_scores(left_chosen: np.ndarray, right_chosen: np.ndarray) -> np.ndarray:
    """Votes per condition and block from the cell counts.

    Parameters
    ----------
    left_chosen, right_chosen : ndarray [shape=(n_blocks, n_conditions, n_conditions)]

    Returns
    -------
    ndarray [shape=(n_blocks, n_conditions), int64]
        Row i's left choices plus column i's right choices (Table 6).
    """
    return left_chosen.sum(axis=2) + right_chosen.sum(axis=1)


def times_shown(left_chosen: np.ndarray, right_chosen: np.ndarray) -> np.ndarray:
    """How many times each condition appeared on screen, per block.

    An identical pair shows the condition twice (and gives it one vote), so
    ``score / shown`` is 0.5 for a condition only ever paired with itself.

    Returns
    -------
    ndarray [shape=(n_blocks, n_conditions), int64]
    """
    n = left_chosen + right_chosen
    return n.sum(axis=2) + n.sum(axis=1)
