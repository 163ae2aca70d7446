"""Per-participant trial orders: pure functions of the design, a seed and a group.

The thesis (5.2, Table 3) shows every ordered pair of the four conditions once per block,
identical pairs included, in a random order, with the S2 block before the S7 block;
experiment 2 counterbalanced which block came first. Here:

- the *group* of a participant picks the block order from a balanced Latin square
  (Williams design: every block appears once in every position and, for an even number of
  blocks, follows every other block equally often); groups are assigned by the service so
  that they stay balanced over completed sessions;
- the *seed* (stored with the session) drives one ``random.Random``: the practice trials,
  then each block's shuffle of the pairs and the positions of its attention checks. The same
  (design, seed, group) always gives the same order, so any session's order can be shown
  again (GET /api/studies/{id}/orders/{n});
- left/right are as in the pair: the design already holds both (A, B) and (B, A).

Practice trials come first, use the first presented block's stimuli and pairs, and are never
scored. An attention check shows the attention condition's stimulus on both sides with one
side ``frozen`` (the client shows that head still: no FAP motion); the expected answer is
the moving side. It never sits first in its block.
"""

from __future__ import annotations

import hashlib
import itertools
import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

KIND_MAIN, KIND_PRACTICE, KIND_ATTENTION = "main", "practice", "attention"


@dataclass(frozen=True)
class BlockDesign:
    """A block: its position in the study, label and stimulus id per condition."""

    position: int
    block_id: int
    label: str
    stimuli: Mapping[str, int]


@dataclass(frozen=True)
class Design:
    blocks: tuple[BlockDesign, ...]
    pairs: tuple[tuple[str, str], ...]
    practice_trials: int = 0
    attention_checks: int = 0  # per block
    attention_condition: str | None = None


@dataclass(frozen=True)
class Trial:
    """One trial of a session, as stored with the session and sent to reports."""

    index: int
    kind: str
    block_position: int  # the block's position in the study design (0-based)
    block_id: int
    block_label: str
    left: str
    right: str
    left_stimulus_id: int
    right_stimulus_id: int
    left_frozen: bool = False
    right_frozen: bool = False
    expected: str | None = None  # attention checks: "left" or "right"

    def to_json(self) -> dict:
        # every field is a scalar: a shallow copy is asdict() without its recursion, which
        # cost 1.5 ms of a session start's 8 (36 trials)
        return {name: getattr(self, name) for name in _TRIAL_FIELDS}

    @classmethod
    def from_json(cls, data: Mapping) -> Trial:
        return cls(**data)


_TRIAL_FIELDS = tuple(f.name for f in fields(Trial))


def all_ordered_pairs(conditions: Sequence[str]) -> list[tuple[str, str]]:
    """Every (left, right) including identical pairs: 16 for 4 conditions (thesis 5.2)."""
    return [(a, b) for a, b in itertools.product(conditions, repeat=2)]


def block_orders(n_blocks: int) -> list[tuple[int, ...]]:
    """Rows of a balanced Latin square over ``n_blocks`` blocks (Williams design).

    Even n: n rows, each block once per position and each ordered succession once.
    Odd n: the n rows and their reverses (2n rows), the smallest balanced set.
    """
    if n_blocks < 1:
        raise ValueError("a study needs at least one block")
    first, low, high = [0], 1, n_blocks - 1
    while len(first) < n_blocks:  # 0, 1, n-1, 2, n-2, ...
        first.append(low)
        low += 1
        if len(first) < n_blocks:
            first.append(high)
            high -= 1
    rows = [tuple((b + r) % n_blocks for b in first) for r in range(n_blocks)]
    if n_blocks % 2 and n_blocks > 1:
        rows += [tuple(reversed(row)) for row in rows]
    return rows


def group_count(n_blocks: int) -> int:
    return len(block_orders(n_blocks))


def session_seed(study_seed: int, ordinal: int) -> int:
    """The seed of participant ``ordinal`` (1-based) of a study: stable and independent."""
    digest = hashlib.sha256(f"vispro-order:{study_seed}:{ordinal}".encode()).digest()
    return int.from_bytes(digest[:4], "big") & 0x7FFFFFFF


def build_trials(design: Design, *, seed: int, group: int) -> list[Trial]:
    """The session's trials in presentation order.

    Parameters
    ----------
    design : Design
        Blocks with a stimulus for every condition used by ``design.pairs``.
    seed : int
        The session's stored seed.
    group : int
        Counterbalancing group; selects row ``group % len(block_orders(n))``.

    Returns
    -------
    list of Trial [length = practice + n_blocks * (n_pairs + attention_checks)]
    """
    if not design.blocks or not design.pairs:
        raise ValueError("a design needs at least one block and one pair")
    rng = random.Random(seed)
    orders = block_orders(len(design.blocks))
    block_order = [design.blocks[i] for i in orders[group % len(orders)]]
    specs: list[tuple[str, BlockDesign, str, str, bool, bool, str | None]] = []

    first = block_order[0]
    for left, right in rng.sample(design.pairs, k=min(design.practice_trials, len(design.pairs))):
        specs.append((KIND_PRACTICE, first, left, right, False, False, None))

    for block in block_order:
        chunk = [
            (KIND_MAIN, block, left, right, False, False, None)
            for left, right in rng.sample(design.pairs, k=len(design.pairs))
        ]
        if design.attention_checks and design.attention_condition:
            cond = design.attention_condition
            for _ in range(design.attention_checks):
                frozen_left = rng.random() < 0.5
                check = (
                    KIND_ATTENTION,
                    block,
                    cond,
                    cond,
                    frozen_left,
                    not frozen_left,
                    "right" if frozen_left else "left",
                )
                chunk.insert(rng.randint(1, len(chunk)), check)
        specs.extend(chunk)

    return [
        Trial(
            index=i,
            kind=kind,
            block_position=block.position,
            block_id=block.block_id,
            block_label=block.label,
            left=left,
            right=right,
            left_stimulus_id=block.stimuli[left],
            right_stimulus_id=block.stimuli[right],
            left_frozen=lf,
            right_frozen=rf,
            expected=expected,
        )
        for i, (kind, block, left, right, lf, rf, expected) in enumerate(specs)
    ]
