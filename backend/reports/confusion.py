"""Confusion matrices per block (thesis Tables 4, 5, 9, 10).

Rows are the condition in the left panel, columns the condition in the right panel. A cell
holds, as the thesis prints it, one letter per participant in the report's participant
order: ``A`` when that participant chose the left stimulus, ``B`` the right one. The same
cell as counts gives the number of left and right choices.
"""

from __future__ import annotations

import numpy as np

from backend.reports.ballots import Ballots

#: Above this many (cell, participant) slots the letter strings are not built (they would
#: not be read, and would take memory): the report gives counts only.
MAX_LETTER_SLOTS = 4_000_000

#: Letters of a cell: a participant with no ballot in the cell, or with several that
#: disagree (a pair shown more than once), gets ``MISSING`` or ``MIXED``.
LEFT, RIGHT, MISSING, MIXED = "A", "B", "-", "*"


def cell_index(ballots: Ballots) -> np.ndarray:
    """Flat index of every ballot's (block, left, right) cell.

    Returns
    -------
    ndarray [shape=(n_ballots,), int64]
        ``(block * n_conditions + left) * n_conditions + right``.
    """
    n_c = len(ballots.conditions)
    return (ballots.block * n_c + ballots.left) * n_c + ballots.right


def cell_counts(ballots: Ballots, used: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left-chosen and right-chosen counts of every cell.

    Parameters
    ----------
    ballots : Ballots
    used : ndarray [shape=(n_ballots,), bool]
        The ballots that count (main trials of included participants).

    Returns
    -------
    left_chosen, right_chosen : ndarray [shape=(n_blocks, n_conditions, n_conditions), int64]
        ``left_chosen[b, i, j]``: times the left stimulus (condition i) was chosen over the
        right one (condition j) in block b.
    """
    n_b, n_c = len(ballots.blocks), len(ballots.conditions)
    size = n_b * n_c * n_c
    idx = cell_index(ballots)[used]
    chose_left = ballots.chose_left[used]
    left = np.bincount(idx[chose_left], minlength=size).reshape(n_b, n_c, n_c)
    right = np.bincount(idx[~chose_left], minlength=size).reshape(n_b, n_c, n_c)
    return left, right


def cell_letters(
    ballots: Ballots, used: np.ndarray, rank: np.ndarray, n_participants: int
) -> np.ndarray:
    """The letter strings of every cell.

    Parameters
    ----------
    ballots : Ballots
    used : ndarray [shape=(n_ballots,), bool]
    rank : ndarray [shape=(n_all_participants,), int64]
        Position of each participant among the included ones (-1 if excluded).
    n_participants : int
        Number of included participants: the length of every string.

    Returns
    -------
    ndarray [shape=(n_blocks, n_conditions, n_conditions), str] or None
        Letter k of a cell belongs to the k-th included participant; None when there are
        more than :data:`MAX_LETTER_SLOTS` (cell, participant) slots.
    """
    n_b, n_c = len(ballots.blocks), len(ballots.conditions)
    n_cells = n_b * n_c * n_c
    if n_cells * n_participants > MAX_LETTER_SLOTS:
        return None
    if n_participants == 0:
        return np.full((n_b, n_c, n_c), "", dtype="<U1")
    slot = cell_index(ballots)[used] * n_participants + rank[ballots.participant[used]]
    chose_left = ballots.chose_left[used]
    size = n_cells * n_participants
    n_a = np.bincount(slot[chose_left], minlength=size)
    n_b_ = np.bincount(slot[~chose_left], minlength=size)
    letters = np.select(
        [(n_a > 0) & (n_b_ > 0), n_a > 0, n_b_ > 0], [MIXED, LEFT, RIGHT], MISSING
    ).astype("<U1")
    # Each row of (cells, participants) one-char strings read as one string of that length.
    joined = np.ascontiguousarray(letters.reshape(n_cells, n_participants))
    return joined.view(f"<U{n_participants}").reshape(n_b, n_c, n_c)
