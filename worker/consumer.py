"""The worker's entry point without the CLI: ``python -m worker.consumer [--concurrency N]``.

The same as ``vispro worker``: a Huey consumer plus the sweep (backend/jobs/runner.py), with
settings from the environment (``VISPRO_DATA_DIR``, ``DATABASE_URL``, ``REDIS_URL``).
"""

from __future__ import annotations

import argparse
import logging


def main(argv: list[str] | None = None) -> int:
    from backend.jobs.runner import run_worker
    from backend.settings import Settings

    parser = argparse.ArgumentParser(prog="python -m worker.consumer", description=__doc__)
    parser.add_argument("--concurrency", type=int, default=1, help="job threads (default 1)")
    args = parser.parse_args(argv)
    if args.concurrency < 1:
        parser.error("--concurrency must be at least 1")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    return run_worker(Settings(), concurrency=args.concurrency)


if __name__ == "__main__":
    raise SystemExit(main())
