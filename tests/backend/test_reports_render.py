"""CSV and HTML renderings, JSON-serialisability and the ``vispro analyze`` command."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from backend.cli import main
from backend.reports import build_report, read_ballots_csv, report_to_csv, report_to_html
from backend.reports.formatting import spss_number
from backend.reports.render_csv import CSV_TABLES

DATA = Path(__file__).resolve().parent / "data"
EXP1 = DATA / "thesis_exp1_ballots.csv"


@pytest.fixture(scope="module")
def report() -> dict:
    return build_report(read_ballots_csv(EXP1))


def test_report_is_strict_json(report):
    text = json.dumps(report, allow_nan=False)
    assert json.loads(text) == report


def test_spss_number_format():
    assert [spss_number(v, 4) for v in (-0.32234, 0.0, -1e-9, 1.150578, -3.6)] == [
        "-.3223",
        ".0000",
        ".0000",
        "1.1506",
        "-3.6000",
    ]
    assert spss_number(0.00038, 3) == ".000" and spss_number(None, 3) == ""


def test_csv_tables(report):
    tables = report_to_csv(report)
    assert tuple(tables) == CSV_TABLES
    scores = list(csv.reader(io.StringIO(tables["scores.csv"])))
    assert scores == [
        ["condition", "S2 score", "S7 score", "all blocks score"],
        ["NO_PROSODY", "7", "9", "16"],
        ["RANDOM", "25", "24", "49"],
        ["SPEECH_DRIVEN", "18", "23", "41"],
        ["GROUND_TRUTH", "30", "24", "54"],
        ["total", "80", "80", "160"],
    ]
    counts = list(csv.DictReader(io.StringIO(tables["confusion_counts.csv"])))
    assert len(counts) == 32
    gt_np = next(
        r
        for r in counts
        if r["block"] == "S2" and r["left"] == "GROUND_TRUTH" and r["right"] == "NO_PROSODY"
    )
    assert (gt_np["left_chosen"], gt_np["right_chosen"], gt_np["letters"]) == ("3", "2", "AAABB")
    ttests = list(csv.DictReader(io.StringIO(tables["ttests.csv"])))
    assert ttests[0]["mean"] == "-3.6" and ttests[0]["df"] == "4" and ttests[0]["note"] == ""
    assert float(ttests[0]["t"]) == pytest.approx(-9.0)
    bt = list(csv.DictReader(io.StringIO(tables["bradley_terry.csv"])))
    assert [r["block"] for r in bt] == ["S2"] * 4 + ["S7"] * 4 + ["all blocks"] * 4
    parts = list(csv.DictReader(io.StringIO(tables["participants.csv"])))
    assert [p["participant"] for p in parts] == ["P1", "P2", "P3", "P4", "P5"]


def test_html_is_self_contained_and_escaped():
    rows = [
        {"participant": "<b>x</b>", "block": "S&2", "left": "<script>", "right": "B'", "choice": c}
        for c in "AB"
    ] + [{"participant": "y", "block": "S&2", "left": "B'", "right": "<script>", "choice": "A"}]
    page = report_to_html(
        build_report(rows, exclusion_rules={"participants": ["y"]}), title="Study <1> & 'two'"
    )
    assert page.startswith("<!DOCTYPE html>")
    assert "<title>Study &lt;1&gt; &amp; &#x27;two&#x27;</title>" in page
    assert "<script>" not in page and "<b>x</b>" not in page
    assert "&lt;script&gt;" in page and "S&amp;2" in page and "&lt;b&gt;x&lt;/b&gt;" in page
    assert "excluded by the experimenter" in page
    assert "http" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "")


def test_html_shows_table_7_numbers(report):
    page = report_to_html(report, title="Experiment 1")
    for text in ("-4.7106", ".89443", "-11.000", "AAABB", "Pair 12", ">.828<"):
        assert text in page


def test_cli_formats_and_atomic_out(tmp_path, capsys):
    assert main(["analyze", "--ballots", str(EXP1)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [c["score"] for c in out["scores"]["by_block"][0]["scores"]] == [7, 25, 18, 30]
    target = tmp_path / "r" / "report.html"
    assert (
        main(
            [
                "analyze",
                "--ballots",
                str(EXP1),
                "--format",
                "html",
                "--out",
                str(target),
                "--title",
                "Exp 1",
            ]
        )
        == 0
    )
    assert "<h1>Exp 1</h1>" in target.read_text()
    assert [p.name for p in target.parent.iterdir()] == ["report.html"]
    assert main(["analyze", "--ballots", str(EXP1), "--format", "csv"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("# confusion_counts.csv\nblock,left,right")
    assert "# ttests.csv\n" in text


def test_cli_options_reach_the_report(tmp_path, capsys):
    assert (
        main(
            [
                "analyze",
                "--ballots",
                str(EXP1),
                "--exclude",
                "P1,P2",
                "--conditions",
                "GROUND_TRUTH,SPEECH_DRIVEN,RANDOM,NO_PROSODY",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["included_participants"] == ["P3", "P4", "P5"]
    assert out["conditions"][0] == "GROUND_TRUTH"
    assert out["ttests"][0]["label"] == "S2: GROUND_TRUTH - SPEECH_DRIVEN"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "is empty"),
        ("participant,block,left,choice\n1,S2,X,A\n", "missing column 'right'"),
        (
            "participant,block,left,right,choice\n1,S2,X,Y,A\n1,S2,Y,X,maybe\n",
            "line 3: choice 'maybe' is not 'A'",
        ),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys, content, message):
    path = tmp_path / "ballots.csv"
    path.write_text(content)
    out = tmp_path / "out.json"
    assert main(["analyze", "--ballots", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("vispro analyze: error: ")
    assert message in err
    assert not out.exists()


def test_html_switches_to_counts_for_many_participants():
    rows = [
        {"participant": k, "block": "S", "left": "X", "right": "Y", "choice": "AB"[k % 3 == 0]}
        for k in range(31)
    ]
    page = report_to_html(build_report(rows, exclusion_rules={"participants": ["nobody"]}))
    assert "20 A / 11 B" in page and "Letter order" not in page
    assert "Warning: exclusion rules name participant &#x27;nobody&#x27;" in page


def test_large_studies_give_counts_without_letters(monkeypatch, report):
    from backend.reports import confusion

    monkeypatch.setattr(confusion, "MAX_LETTER_SLOTS", 100)  # exp 1 has 32 x 5 = 160 slots
    big = build_report(read_ballots_csv(EXP1))
    assert big["confusion"][0]["letters"] is None
    assert big["confusion"][0]["left_chosen"] == report["confusion"][0]["left_chosen"]
    rows = list(csv.DictReader(io.StringIO(report_to_csv(big)["confusion_counts.csv"])))
    assert rows[0]["letters"] == "" and rows[0]["left_chosen"] == "2"
    assert "2 A / 3 B" in report_to_html(big)
