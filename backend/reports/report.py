"""The study report: every statistic of a ballots table in one JSON-serialisable dict.

``build_report`` is a pure function: ballots in, dict out (no database, no files). The CSV
and HTML renderings (:mod:`backend.reports.render_csv`, :mod:`backend.reports.render_html`)
read only this dict.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from backend.reports import bias, bradley_terry, confusion, scores, ttests
from backend.reports.ballots import KIND_ATTENTION, KIND_MAIN, KIND_PRACTICE, as_ballots
from backend.reports.exclusions import (
    ExclusionRules,
    apply_exclusions,
    excluded_list,
    participants_table,
)
from worker.errors import VisproError

#: Bumped when the report's shape changes, so stored reports can be told apart.
REPORT_VERSION = 1


def build_report(
    ballots,
    *,
    conditions: Sequence[str] | None = None,
    block_order: Sequence[str] | None = None,
    exclusion_rules: ExclusionRules | Mapping | None = None,
    confidence: float = 0.95,
) -> dict:
    """Build the full report of a pairwise study.

    Parameters
    ----------
    ballots : Ballots, mapping of columns, or iterable of row mappings
        Columns participant, block, left, right, choice ("A" = left chosen, "B" = right
        chosen); optional trial_index, response_ms, kind, plays, block_position,
        passed_check (see :mod:`backend.reports.ballots`).
    conditions : sequence of str, optional
        The study's condition order (matrix rows/columns, t-test pairs i < j). Default:
        the built-in conditions in the thesis's order, then others by first appearance.
    block_order : sequence of str, optional
        The study's block order. Default: order of first appearance.
    exclusion_rules : ExclusionRules or mapping, optional
        Default :class:`ExclusionRules()`: exclude anyone who failed an attention check.
    confidence : float
        Level of every confidence interval.

    Returns
    -------
    dict
        JSON-serialisable (only dict, list, str, int, float, bool, None; no NaN):
        ``version, conditions, blocks, confidence, exclusion_rules, counts, participants,
        excluded, warnings, block_orders, confusion, scores, ttests, bradley_terry,
        position_bias``.
        See docs/reports.md for every field.

    Raises
    ------
    VisproError
        Invalid ballots or rules (the message names the row and the column).
    """
    if not 0.0 < confidence < 1.0:
        raise VisproError(f"confidence must be between 0 and 1, not {confidence!r}")
    table = as_ballots(ballots, conditions=conditions, block_order=block_order)
    rules = ExclusionRules.coerce(exclusion_rules)
    summary = apply_exclusions(table, rules)

    included = ~summary.excluded
    n_incl = int(included.sum())
    rank = np.full(len(table.participants), -1, dtype=np.int64)
    rank[included] = np.arange(n_incl)
    used = (table.kind == KIND_MAIN) & included[table.participant]
    conds = list(table.conditions)
    blocks = list(table.blocks)

    left_chosen, right_chosen = confusion.cell_counts(table, used)
    letters = confusion.cell_letters(table, used, rank, n_incl)
    per_participant = scores.participant_scores(table, used, rank, n_incl)
    presence = scores.participant_presence(table, used, rank, n_incl)
    collapsed = scores.collapsed_scores(left_chosen, right_chosen)
    shown = scores.times_shown(left_chosen, right_chosen)

    included_ids = [table.participants[k] for k in np.flatnonzero(included).tolist()]
    report = {
        "version": REPORT_VERSION,
        "conditions": conds,
        "blocks": blocks,
        "confidence": confidence,
        "exclusion_rules": rules.to_dict(),
        "counts": {
            "ballots": len(table),
            "main": int(np.count_nonzero(table.kind == KIND_MAIN)),
            "practice": int(np.count_nonzero(table.kind == KIND_PRACTICE)),
            "attention": int(np.count_nonzero(table.kind == KIND_ATTENTION)),
            "used": int(np.count_nonzero(used)),
            "participants": len(table.participants),
            "included": n_incl,
            "excluded": len(table.participants) - n_incl,
        },
        "participants": participants_table(table, summary),
        "included_participants": included_ids,
        "excluded": excluded_list(table, summary),
        "warnings": summary.warnings,
        "block_orders": _block_orders(table, included),
        "confusion": [
            {
                "block": blocks[b],
                "participants": included_ids,
                "letters": None if letters is None else letters[b].tolist(),
                "left_chosen": left_chosen[b].tolist(),
                "right_chosen": right_chosen[b].tolist(),
            }
            for b in range(len(blocks))
        ],
        "scores": {
            "by_block": [
                {
                    "block": blocks[b],
                    "total": int(collapsed[b].sum()),
                    "scores": _by_condition(conds, collapsed[b], shown[b]),
                }
                for b in range(len(blocks))
            ],
            "all_blocks": {
                "total": int(collapsed.sum()),
                "scores": _by_condition(conds, collapsed.sum(axis=0), shown.sum(axis=0)),
            },
        },
        "ttests": _ttests(blocks, conds, per_participant, presence, confidence),
        "bradley_terry": {
            "by_block": [
                dict(
                    block=blocks[b],
                    n_identical_skipped=int(np.trace(left_chosen[b] + right_chosen[b])),
                    **bradley_terry.fit_bradley_terry(
                        bradley_terry.win_matrix(left_chosen[b], right_chosen[b]),
                        conditions=conds,
                        confidence=confidence,
                    ),
                )
                for b in range(len(blocks))
            ],
            "all_blocks": dict(
                n_identical_skipped=int(np.trace((left_chosen + right_chosen).sum(axis=0))),
                **bradley_terry.fit_bradley_terry(
                    bradley_terry.win_matrix(left_chosen.sum(axis=0), right_chosen.sum(axis=0)),
                    conditions=conds,
                    confidence=confidence,
                ),
            ),
        },
        "position_bias": {
            "overall": bias.left_choice_test(table.chose_left[used], confidence=confidence),
            "identical_pairs": bias.left_choice_test(
                table.chose_left[used & (table.left == table.right)], confidence=confidence
            ),
        },
    }
    return report


def _by_condition(conds: list[str], score: np.ndarray, shown: np.ndarray) -> list[dict]:
    return [
        {"condition": c, "score": int(score[k]), "shown": int(shown[k])}
        for k, c in enumerate(conds)
    ]


def _ttests(
    blocks: list[str],
    conds: list[str],
    per_participant: np.ndarray,
    presence: np.ndarray,
    confidence: float,
) -> list[dict]:
    """Table 7: pairs numbered across blocks (Pair 1..6 in the first block, 7..12 next)."""
    out = []
    number = 0
    for b, block in enumerate(blocks):
        # Only participants who answered in this block count in its tests.
        block_scores = per_participant[b][presence[b]]
        for rec in ttests.paired_ttests(block_scores, confidence=confidence):
            number += 1
            i, j = rec.pop("i"), rec.pop("j")
            out.append(
                {
                    "pair": number,
                    "block": block,
                    "condition_1": conds[i],
                    "condition_2": conds[j],
                    "label": f"{block}: {conds[i]} - {conds[j]}",
                    **rec,
                }
            )
    return out


def _block_orders(table, included: np.ndarray) -> list[dict]:
    """How many included participants saw the blocks in each order (counterbalancing).

    The order is read from trial_index (the true presentation order), or else from
    block_position (the block's position in that participant's session); an empty list when
    neither is known for every counted ballot.
    """
    main = (table.kind == KIND_MAIN) & included[table.participant]
    position = table.trial_index.astype(np.float64)
    if np.any(position[main] < 0):
        position = table.block_position.astype(np.float64)
        if np.any(position[main] < 0):
            return []
    n_p, n_b = len(table.participants), len(table.blocks)
    first = np.full(n_p * n_b, np.inf)
    np.minimum.at(first, table.participant[main] * n_b + table.block[main], position[main])
    first = first.reshape(n_p, n_b)[included]
    if first.shape[0] == 0:
        return []
    order = np.argsort(first, axis=1, kind="stable")
    seen = np.take_along_axis(np.isfinite(first), order, axis=1)
    codes = np.where(seen, order, -1)
    rows, counts = np.unique(codes, axis=0, return_counts=True)
    out = [
        {"order": [table.blocks[k] for k in row.tolist() if k >= 0], "participants": int(c)}
        for row, c in zip(rows, counts, strict=True)
    ]
    out.sort(key=lambda r: (-r["participants"], r["order"]))
    return out
