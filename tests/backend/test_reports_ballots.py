"""Loading and validating ballots tables (backend/reports/ballots.py)."""

from __future__ import annotations

import numpy as np
import pytest

from backend.reports import (
    ballots_from_columns,
    ballots_from_rows,
    ballots_to_csv,
    build_report,
    parse_ballots_csv,
    read_ballots_csv,
)
from worker.errors import VisproError

HEADER = "participant,block,left,right,choice\n"


def test_missing_column_names_it(tmp_path):
    path = tmp_path / "b.csv"
    path.write_text("participant,block,left,choice\n1,S2,X,A\n")
    with pytest.raises(VisproError, match=r"missing column 'right'"):
        read_ballots_csv(path)


def test_bad_choice_names_the_line():
    text = HEADER + "1,S2,X,Y,A\n1,S2,Y,X,b\n\n1,S2,X,X,left\n2,S2,X,Y,C\n"
    with pytest.raises(VisproError, match=r"ballots.csv, line 6: choice 'C' is not 'A'"):
        parse_ballots_csv(text)


def test_empty_file_and_header_only(tmp_path):
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(VisproError, match=r"is empty"):
        read_ballots_csv(tmp_path / "e.csv")
    (tmp_path / "h.csv").write_text(HEADER)
    with pytest.raises(VisproError, match=r"has a header but no ballots"):
        read_ballots_csv(tmp_path / "h.csv")
    with pytest.raises(VisproError, match=r"does not exist"):
        read_ballots_csv(tmp_path / "missing.csv")


def test_ragged_row_and_bad_numbers():
    with pytest.raises(VisproError, match=r"line 3: 4 fields, the header has 5"):
        parse_ballots_csv(HEADER + "1,S2,X,Y,A\n1,S2,X,Y\n")
    with pytest.raises(VisproError, match=r"line 3: response_ms 'fast' is not a number"):
        parse_ballots_csv(
            "participant,block,left,right,choice,response_ms\n1,S2,X,Y,A,812\n1,S2,Y,X,B,fast\n"
        )
    with pytest.raises(VisproError, match=r"line 2: response_ms -5.0 must be finite and >= 0"):
        parse_ballots_csv("participant,block,left,right,choice,response_ms\n1,S2,X,Y,A,-5\n")
    with pytest.raises(VisproError, match=r"line 2: kind 'warmup' is not one of main"):
        parse_ballots_csv("participant,block,left,right,choice,kind\n1,S2,X,Y,A,warmup\n")
    with pytest.raises(VisproError, match=r"line 2: participant is empty"):
        parse_ballots_csv(HEADER + " ,S2,X,Y,A\n")


def test_semicolon_csv_blank_optional_values_and_choice_spellings():
    b = parse_ballots_csv(
        "participant;block;left;right;choice;response_ms;kind;plays\n"
        "p1;S2;X;Y; a ;;;2\n"
        "p1;S2;Y;X;right;900.5;practice;\n"
    )
    assert b.chose_left.tolist() == [True, False]
    assert np.isnan(b.response_ms[0]) and b.response_ms[1] == 900.5
    assert b.kind.tolist() == [0, 1]  # a blank kind is a main trial
    assert b.plays.tolist() == [2, -1]


def test_participant_order_is_natural_and_independent_of_row_order():
    rows = [
        {"participant": p, "block": "S", "left": "X", "right": "Y", "choice": "A"}
        for p in ("p10", "p2", "p1", "q")
    ]
    b = ballots_from_rows(rows)
    assert b.participants == ("p1", "p2", "p10", "q")
    assert [b.participants[k] for k in b.participant] == ["p10", "p2", "p1", "q"]
    ints = ballots_from_columns(
        {
            "participant": [10, 2, 1],
            "block": ["S"] * 3,
            "left": ["X"] * 3,
            "right": ["Y"] * 3,
            "choice": ["A"] * 3,
        }
    )
    assert ints.participants == ("1", "2", "10")


def test_condition_and_block_orders():
    cols = {
        "participant": [1, 1, 1],
        "block": ["S7", "S2", "S7"],
        "left": ["Z", "GROUND_TRUTH", "NO_PROSODY"],
        "right": ["Y", "Z", "Z"],
        "choice": ["A", "B", "A"],
    }
    b = ballots_from_columns(cols)
    # Built-in conditions first in the thesis order, then others by first appearance.
    assert b.conditions == ("NO_PROSODY", "GROUND_TRUTH", "Z", "Y")
    assert b.blocks == ("S7", "S2")
    b = ballots_from_columns(
        cols, conditions=["Y", "Z", "NO_PROSODY", "GROUND_TRUTH", "W"], block_order=["S2", "S7"]
    )
    assert b.conditions == ("Y", "Z", "NO_PROSODY", "GROUND_TRUTH", "W")
    assert b.left.tolist() == [1, 3, 2] and b.block.tolist() == [1, 0, 1]
    with pytest.raises(VisproError, match=r"row 1: condition 'Z' is not one of the study's"):
        ballots_from_columns(cols, conditions=["NO_PROSODY", "GROUND_TRUTH", "Y"])
    with pytest.raises(VisproError, match=r"row 2: block 'S2' is not one of the study's"):
        ballots_from_columns(cols, block_order=["S7"])


def test_rows_columns_and_csv_give_the_same_report():
    rng = np.random.default_rng(3)
    n = 200
    cols = {
        "participant": [f"s{k}" for k in rng.integers(0, 12, n)],
        "block": rng.choice(["S2", "S7"], n).tolist(),
        "left": rng.choice(["NO_PROSODY", "RANDOM", "GROUND_TRUTH"], n).tolist(),
        "right": rng.choice(["NO_PROSODY", "RANDOM", "GROUND_TRUTH"], n).tolist(),
        "choice": rng.choice(["A", "B"], n).tolist(),
        "response_ms": rng.uniform(500, 4000, n).round(1).tolist(),
        "trial_index": np.arange(n).tolist(),
    }
    rows = [dict(zip(cols, values, strict=True)) for values in zip(*cols.values(), strict=True)]
    from_cols = build_report(cols)
    from_rows = build_report(rows)
    round_trip = build_report(parse_ballots_csv(ballots_to_csv(ballots_from_columns(cols))))
    assert from_cols == from_rows == round_trip
    assert from_cols["counts"]["used"] == n


def test_expected_column_gives_passed_check():
    b = ballots_from_columns(
        {
            "participant": [1, 1, 2],
            "block": ["S"] * 3,
            "left": ["X"] * 3,
            "right": ["X"] * 3,
            "choice": ["left", "B", "A"],
            "kind": ["attention", "attention", "main"],
            "expected": ["left", "left", ""],
            "passed_check": [None, None, None],
        }
    )
    assert b.passed_check.tolist() == [1, 0, -1]
