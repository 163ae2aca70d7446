"""Study reports: pure functions from a ballots table to statistics and their renderings.

- :func:`build_report` (:mod:`.report`): the JSON-serialisable report;
- :func:`report_to_csv` / :func:`report_to_csv_text` (:mod:`.render_csv`): CSV downloads;
- :func:`report_to_html` (:mod:`.render_html`): one self-contained HTML page;
- :func:`read_ballots_csv`, :func:`ballots_from_rows`, :func:`ballots_from_columns`,
  :func:`ballots_to_csv` (:mod:`.ballots`): loading and validating ballots.

docs/reports.md gives every statistic with its formula and source.
"""

from backend.reports.ballots import (
    Ballots,
    ballots_from_columns,
    ballots_from_rows,
    ballots_to_csv,
    parse_ballots_csv,
    read_ballots_csv,
)
from backend.reports.exclusions import ExclusionRules
from backend.reports.render_csv import report_to_csv, report_to_csv_text
from backend.reports.render_html import report_to_html
from backend.reports.report import REPORT_VERSION, build_report

__all__ = [
    "REPORT_VERSION",
    "Ballots",
    "ExclusionRules",
    "ballots_from_columns",
    "ballots_from_rows",
    "ballots_to_csv",
    "build_report",
    "parse_ballots_csv",
    "read_ballots_csv",
    "report_to_csv",
    "report_to_csv_text",
    "report_to_html",
]
