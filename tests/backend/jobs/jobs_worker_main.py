"""A worker process for the tests: the test kinds, then ``run_worker`` (settings from env)."""

import logging
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jobs_test_kinds  # noqa: E402,F401 (registers the test kinds)

from backend.jobs.runner import run_worker  # noqa: E402
from backend.settings import Settings  # noqa: E402

if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    sys.exit(run_worker(Settings(), concurrency=int(sys.argv[1]) if len(sys.argv) > 1 else 1))
