"""Statistics of the report: t-tests, Holm, Bradley-Terry, position bias, exclusions."""

from __future__ import annotations

import numpy as np
import pytest
import statsmodels.api as sm
from scipy import stats
from statsmodels.stats.multitest import multipletests

from backend.reports import ExclusionRules, build_report
from backend.reports.bias import left_choice_test
from backend.reports.bradley_terry import fit_bradley_terry
from backend.reports.ttests import holm, paired_ttests
from worker.errors import VisproError

CONDS = ["NO_PROSODY", "RANDOM", "SPEECH_DRIVEN", "GROUND_TRUTH"]


def ballot(p, left, right, choice, block="S2", **extra):
    return {
        "participant": p,
        "block": block,
        "left": left,
        "right": right,
        "choice": choice,
        **extra,
    }


def full_block(p, choose, block="S2", **extra):
    """All 16 ordered pairs for participant p; ``choose(left, right)`` -> "A"/"B"."""
    return [ballot(p, lft, rgt, choose(lft, rgt), block, **extra) for lft in CONDS for rgt in CONDS]


# ----------------------------------------------------------------------------- t-tests


def test_zero_variance_pairs_have_no_t_and_leave_the_holm_family():
    scores = np.array([[3, 2, 5], [4, 3, 1], [2, 1, 2], [5, 4, 4]])  # col0 - col1 == 1
    recs = paired_ttests(scores)
    first = recs[0]
    assert (first["mean"], first["sd"], first["se"]) == (1.0, 0.0, 0.0)
    assert (first["ci_lower"], first["ci_upper"], first["df"]) == (1.0, 1.0, 3)
    assert first["t"] is first["p"] is first["p_holm"] is first["d_z"] is None
    assert "t undefined" in first["note"]
    # The other two pairs form a Holm family of two.
    p = [recs[1]["p"], recs[2]["p"]]
    assert [recs[1]["p_holm"], recs[2]["p_holm"]] == pytest.approx(
        multipletests(p, method="holm")[1].tolist()
    )
    same = paired_ttests(np.array([[2, 2], [1, 1], [3, 3]]))[0]
    assert (same["mean"], same["sd"], same["t"], same["p"]) == (0.0, 0.0, None, None)


def test_ttest_matches_scipy_and_one_participant_gives_only_the_mean():
    rng = np.random.default_rng(7)
    scores = rng.integers(0, 9, size=(11, 4)).astype(float)
    for rec in paired_ttests(scores):
        ref = stats.ttest_rel(scores[:, rec["i"]], scores[:, rec["j"]])
        assert rec["t"] == pytest.approx(ref.statistic, rel=1e-12)
        assert rec["p"] == pytest.approx(ref.pvalue, rel=1e-12)
        ci = ref.confidence_interval(0.95)
        assert (rec["ci_lower"], rec["ci_upper"]) == pytest.approx((ci.low, ci.high))
        assert rec["df"] == 10
    one = paired_ttests(np.array([[3.0, 1.0]]))[0]
    assert one["mean"] == 2.0 and one["sd"] is None and one["t"] is None


def test_holm_matches_statsmodels_and_keeps_none():
    p = [0.01, None, 0.04, 0.03, 0.005, 0.5]
    known = [x for x in p if x is not None]
    want = multipletests(known, method="holm")[1].tolist()
    got = holm(p)
    assert got[1] is None
    assert [x for x in got if x is not None] == pytest.approx(want)
    assert holm([0.2, 0.9]) == pytest.approx([0.4, 0.9])


# ----------------------------------------------------------------------------- Bradley-Terry


def test_bradley_terry_equals_the_logit_mle_of_statsmodels():
    wins = np.array([[0, 3, 1, 2], [7, 0, 4, 3], [9, 6, 0, 5], [8, 7, 5, 0]])
    fit = fit_bradley_terry(wins, conditions=CONDS)
    assert fit["estimable"] and fit["reference"] == "sum-to-zero"
    beta = np.array([r["strength"] for r in fit["conditions"]])
    assert beta.sum() == pytest.approx(0.0, abs=1e-12)
    # Logistic regression: one row per (i, j), response "i won", design e_i - e_j with the
    # last condition as reference; then shift to sum-to-zero.
    x, y, n = [], [], []
    for i in range(4):
        for j in range(i + 1, 4):
            row = np.zeros(4)
            row[i], row[j] = 1.0, -1.0
            x.append(row[:3])
            y.append(wins[i, j])
            n.append(wins[i, j] + wins[j, i])
    glm = sm.GLM(
        np.column_stack([y, np.array(n) - np.array(y)]), np.array(x), family=sm.families.Binomial()
    ).fit()
    ref = np.append(glm.params, 0.0)
    assert beta == pytest.approx(ref - ref.mean(), abs=1e-9)
    assert fit["log_likelihood"] == pytest.approx(
        glm.llf - sum(np.log(float(_comb(ni, yi))) for ni, yi in zip(n, y, strict=True)), rel=1e-9
    )
    # The covariance under sum-to-zero is the GLM's (reference = last condition, padded
    # with zeros) projected onto the sum-zero subspace: P C P with P = I - 11'/k.
    cov_ref = np.zeros((4, 4))
    cov_ref[:3, :3] = glm.cov_params()
    proj = np.eye(4) - np.full((4, 4), 0.25)
    se = np.array([r["se"] for r in fit["conditions"]])
    assert se == pytest.approx(np.sqrt(np.diag(proj @ cov_ref @ proj)), rel=1e-5)
    lo = [r["ci_lower"] for r in fit["conditions"]]
    assert lo == pytest.approx((beta - 1.959963984540054 * se).tolist())


def _comb(n, k):
    from math import comb

    return comb(int(n), int(k))


def test_bradley_terry_recovers_known_strengths():
    rng = np.random.default_rng(11)
    truth = np.array([-1.0, 0.0, 0.3, 0.7])
    wins = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            if i != j:
                wins[i, j] = rng.binomial(4000, 1 / (1 + np.exp(-(truth[i] - truth[j]))))
    fit = fit_bradley_terry(wins, conditions=CONDS)
    for rec, t in zip(fit["conditions"], truth - truth.mean(), strict=True):
        assert rec["ci_lower"] < t < rec["ci_upper"]
        assert rec["strength"] == pytest.approx(t, abs=0.05)


def test_bradley_terry_not_estimable_when_a_condition_never_wins():
    wins = np.array([[0, 0, 0], [3, 0, 2], [4, 1, 0]])
    fit = fit_bradley_terry(wins, conditions=["X", "Y", "Z"])
    assert not fit["estimable"]
    assert "never chosen over another condition: X" in fit["note"]
    assert all(r["strength"] is None for r in fit["conditions"])


def test_report_bradley_terry_skips_identical_pairs():
    rows = []
    for p in range(6):
        # The later condition always wins, except RANDOM over GROUND_TRUTH for p < 3.
        rows += full_block(
            p,
            lambda a, b, p=p: (
                "A"
                if CONDS.index(a) > CONDS.index(b)
                or (a == b and p % 2)
                or (a, b) == ("RANDOM", "GROUND_TRUTH")
                and p < 3
                else "B"
            ),
        )
    report = build_report(rows)
    fit = report["bradley_terry"]["by_block"][0]
    assert fit["n_identical_skipped"] == 24 and fit["n_comparisons"] == 72
    # NO_PROSODY never beats anything: no MLE.
    assert not fit["estimable"] and "NO_PROSODY" in fit["note"]


# ----------------------------------------------------------------------------- position bias


def test_position_bias_overall_and_identical_pairs():
    test = left_choice_test(np.array([True] * 14 + [False] * 6))
    assert (test["n"], test["n_left"], test["proportion_left"]) == (20, 14, 0.7)
    assert test["p"] == pytest.approx(stats.binomtest(14, 20).pvalue)
    assert test["p"] == pytest.approx(0.11531829833984375)
    rows = full_block("a", lambda a, b: "A") + full_block("b", lambda a, b: "B" if a != b else "A")
    bias = build_report(rows)["position_bias"]
    assert (bias["overall"]["n"], bias["overall"]["n_left"]) == (32, 20)
    assert (bias["identical_pairs"]["n"], bias["identical_pairs"]["n_left"]) == (8, 8)
    assert bias["identical_pairs"]["p"] == pytest.approx(2 / 256)


# ----------------------------------------------------------------------------- exclusions


def _study():
    rows = []
    for p in ("p1", "p2", "p3", "p4"):
        rt = 300.0 if p == "p3" else 2500.0
        rows += full_block(p, lambda a, b: "A", response_ms=rt, kind="main")
        rows.append(
            ballot(
                p, "RANDOM", "RANDOM", "A", kind="attention", passed_check=p != "p2", response_ms=rt
            )
        )
        rows.append(ballot(p, "NO_PROSODY", "RANDOM", "A", kind="practice", response_ms=rt))
    rows = [
        r
        for r in rows
        if not (
            r["participant"] == "p4"
            and r["left"] == "GROUND_TRUTH"
            and r["right"] == "RANDOM"
            and r["kind"] == "main"
        )
    ]
    return rows


def test_exclusions_list_reasons_and_leave_participants_out():
    rules = {
        "max_failed_checks": 0,
        "min_median_response_ms": 500,
        "exclude_incomplete": True,
        "participants": [],
    }
    report = build_report(_study(), exclusion_rules=rules)
    reasons = {e["participant"]: [r["text"] for r in e["reasons"]] for e in report["excluded"]}
    assert reasons == {
        "p2": ["failed 1 of 1 attention checks (allowed: 0)"],
        "p3": ["median response time 300 ms is below 500 ms"],
        "p4": ["answered 15 of 16 pairs"],
    }
    assert report["included_participants"] == ["p1"]
    assert report["counts"] == {
        "ballots": 71,
        "main": 63,
        "practice": 4,
        "attention": 4,
        "used": 16,
        "participants": 4,
        "included": 1,
        "excluded": 3,
    }
    # Practice and attention trials are never scored: 16 votes from p1 only.
    assert report["scores"]["by_block"][0]["total"] == 16
    assert report["confusion"][0]["letters"][0][1] == "A"


def test_default_rules_only_drop_failed_checks_and_by_hand():
    report = build_report(_study())
    assert [e["participant"] for e in report["excluded"]] == ["p2"]
    assert report["counts"]["used"] == 47
    report = build_report(
        _study(), exclusion_rules=ExclusionRules(max_failed_checks=None, participants=("p1",))
    )
    assert report["excluded"] == [
        {
            "participant": "p1",
            "reasons": [
                {"rule": "participants", "value": None, "text": "excluded by the experimenter"}
            ],
        }
    ]
    # p4 skipped one pair: its cell letter is "-".
    letters = report["confusion"][0]["letters"]
    assert letters[3][1] == "AA-"


def test_bad_rules_and_unknown_check_results():
    with pytest.raises(VisproError, match=r"unknown exclusion rule 'min_rt'"):
        build_report(_study(), exclusion_rules={"min_rt": 3})
    with pytest.raises(VisproError, match=r"max_failed_checks must be a whole number"):
        build_report(_study(), exclusion_rules={"max_failed_checks": -1})
    report = build_report(_study(), exclusion_rules={"participants": ["zz", "p1"]})
    assert report["warnings"] == ["exclusion rules name participant 'zz', who has no ballots"]
    assert [e["participant"] for e in report["excluded"]] == ["p1", "p2"]
    rows = [dict(r, passed_check=None) for r in _study()]
    with pytest.raises(VisproError, match=r"row 17: attention-check ballot without"):
        build_report(rows)
    assert build_report(rows, exclusion_rules={"max_failed_checks": None})["excluded"] == []


def test_repeated_pairs_mixed_letters_and_block_orders():
    rows = [
        ballot("a", "RANDOM", "GROUND_TRUTH", "A", trial_index=1),
        ballot("a", "RANDOM", "GROUND_TRUTH", "B", trial_index=2),
        ballot("a", "RANDOM", "GROUND_TRUTH", "A", block="S7", trial_index=0),
        ballot("b", "RANDOM", "GROUND_TRUTH", "B", trial_index=0),
        ballot("b", "RANDOM", "GROUND_TRUTH", "B", block="S7", trial_index=5),
    ]
    report = build_report(rows, block_order=["S2", "S7"])
    s2 = report["confusion"][0]
    assert s2["participants"] == ["a", "b"]
    i, j = report["conditions"].index("RANDOM"), report["conditions"].index("GROUND_TRUTH")
    assert s2["letters"][i][j] == "*B"
    assert (s2["left_chosen"][i][j], s2["right_chosen"][i][j]) == (1, 2)
    assert report["block_orders"] == [
        {"order": ["S2", "S7"], "participants": 1},
        {"order": ["S7", "S2"], "participants": 1},
    ]
