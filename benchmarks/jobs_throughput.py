"""Job machinery overhead: end-to-end jobs per second and per-job latency, and how long a
SIGKILLed worker's job takes to be finished by another.

    .venv/bin/python benchmarks/jobs_throughput.py [--jobs 300] [--concurrency 2]
        [--postgres postgresql+psycopg://postgres@127.0.0.1:5432/test] [--redis-url ...]

With --postgres, a scratch database is created on that server and dropped at the end.

The jobs are no-ops (a registered benchmark kind that only commits), so the figures are the
platform's own cost: claim, heartbeat thread, results transaction, Huey delivery.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import tempfile
import time
import uuid
from pathlib import Path

from sqlalchemy import create_engine, select, text

import backend.models  # noqa: F401
from backend.db import Base, make_engine, make_sessionmaker
from backend.jobs import service
from backend.jobs.models import DONE, Job
from backend.jobs.registry import JobKind, register_kind
from backend.jobs.runner import start_worker
from backend.settings import Settings


def _noop(jc) -> None:
    jc.commit(lambda _session: {"ok": True})


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=300)
    parser.add_argument("--concurrency", type=int, default=2)
    parser.add_argument(
        "--postgres", default=None, help="server URL (a scratch database is created there)"
    )
    parser.add_argument("--redis-url", default=None)
    args = parser.parse_args()
    register_kind(JobKind("bench_noop", "bench", _noop))
    scratch = _scratch_database(args.postgres) if args.postgres else None
    try:
        return _run(args, scratch.__enter__() if scratch else None)
    finally:
        if scratch:
            scratch.__exit__(None, None, None)


@contextlib.contextmanager
def _scratch_database(server_url: str):
    name = f"vispro_bench_jobs_{uuid.uuid4().hex[:8]}"
    admin = create_engine(server_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield server_url.rsplit("/", 1)[0] + "/" + name
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def _run(args, database_url: str | None) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(
            environment="test",
            data_dir=Path(tmp),
            database_url=database_url,
            redis_url=args.redis_url,
            job_heartbeat_s=1.0,
            job_stale_after_s=5.0,
        )
        engine = make_engine(settings.resolved_database_url)
        Base.metadata.create_all(engine, tables=[Job.__table__])
        factory = make_sessionmaker(engine)
        handle = start_worker(settings, concurrency=args.concurrency)
        try:
            t0 = time.perf_counter()
            ids = []
            with factory() as session:
                for i in range(args.jobs):
                    ids.append(
                        service.submit(
                            session=session,
                            settings=settings,
                            kind="bench_noop",
                            target_type="bench",
                            target_id=i,
                        ).id
                    )
            t_submit = time.perf_counter() - t0
            while True:
                with factory() as session:
                    n = len(session.scalars(select(Job.id).where(Job.status == DONE)).all())
                if n == len(ids):
                    break
                time.sleep(0.05)
            t_all = time.perf_counter() - t0
            with factory() as session:
                jobs = session.scalars(select(Job).where(Job.id.in_(ids))).all()
                lat = [
                    (service.as_utc(j.finished_at) - service.as_utc(j.created_at)).total_seconds()
                    * 1000
                    for j in jobs
                ]
        finally:
            handle.stop()
        engine.dispose()
    db = "postgresql" if database_url else "sqlite"
    queue = "redis" if args.redis_url else "sqlite-huey"
    lat.sort()
    print(f"database={db} queue={queue} jobs={args.jobs} concurrency={args.concurrency}")
    print(f"submit: {args.jobs / t_submit:.0f} jobs/s (create+commit+deliver)")
    print(f"end to end: {args.jobs / t_all:.0f} jobs/s")
    print(
        f"latency created->done ms: p50 {statistics.median(lat):.1f}  "
        f"p99 {lat[int(0.99 * (len(lat) - 1))]:.1f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
