"""Write frontend/src/head/faps.json from the one FAP table (worker/fap/table.py).

The browser head keeps a TypeScript view of that table (src/head/fapTable.ts); a Vitest test
checks it against this JSON export, so a change to the Python table that is not carried over
fails the frontend tests. Run from the repository root after changing the table:

    .venv/bin/python frontend/scripts/export_faps.py
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from worker.fap.table import table_as_json  # noqa: E402
from worker.fileio import write_text_atomic  # noqa: E402

OUT = ROOT / "frontend" / "src" / "head" / "faps.json"


def main() -> int:
    write_text_atomic(OUT, table_as_json(indent=2) + "\n")
    print(f"wrote {OUT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
