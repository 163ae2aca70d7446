"""A worker SIGKILLed mid-job: how long until another worker has finished the job, and how
many times its results were written.

    .venv/bin/python benchmarks/jobs_sigkill_recovery.py [--trials 3] [--stale-after 3]
        [--heartbeat 0.5] [--redis-url redis://127.0.0.1:6379/7]

Per trial: worker A (a subprocess running ``run_worker``) takes a 20-step job, is SIGKILLed
after its first steps; worker B, already running, must notice the stale heartbeat, re-queue
and finish the job. Prints kill -> re-queued, kill -> done, attempts, and the result rows
(must be 1). Expected: re-queue within stale_after + one sweep interval (stale_after / 3).
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from sqlalchemy import Column, Integer, MetaData, Table, func, insert, select

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

bench_metadata = MetaData()
bench_results = Table(
    "bench_recovery_results",
    bench_metadata,
    Column("id", Integer, primary_key=True),
    Column("job_id", Integer, nullable=False),
    Column("pid", Integer, nullable=False),
)


def _register_kind() -> None:
    from backend.jobs.registry import JobKind, register_kind

    def run(jc) -> None:
        hold = Path(jc.params["hold_file"])
        for i in range(20):
            time.sleep(0.5 if hold.exists() else 0.02)
            jc.progress(i + 1, 20)

        def write(session) -> dict:
            session.execute(insert(bench_results).values(job_id=jc.job_id, pid=os.getpid()))
            return {"pid": os.getpid()}

        jc.commit(write)

    register_kind(JobKind("bench_hold", "bench", run))


def _worker_main() -> int:
    import logging

    from backend.jobs.runner import run_worker
    from backend.settings import Settings

    logging.basicConfig(level=logging.WARNING)
    _register_kind()
    return run_worker(Settings())


def _spawn(env: dict) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, __file__, "--worker"],
        env=env,
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=open(os.environ.get("BENCH_WORKER_LOG", os.devnull), "ab"),  # noqa: SIM115
        start_new_session=True,
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--stale-after", type=float, default=3.0)
    parser.add_argument("--heartbeat", type=float, default=0.5)
    parser.add_argument("--redis-url", default=None)
    args = parser.parse_args()
    if args.worker:
        return _worker_main()

    import backend.models  # noqa: F401
    from backend.db import Base, make_engine, make_sessionmaker
    from backend.jobs import service
    from backend.jobs.models import DONE, QUEUED, RUNNING, Job
    from backend.settings import Settings

    _register_kind()
    requeue_s, done_s = [], []
    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(
            environment="test",
            data_dir=Path(tmp),
            redis_url=args.redis_url,
            job_heartbeat_s=args.heartbeat,
            job_stale_after_s=args.stale_after,
        )
        engine = make_engine(settings.resolved_database_url)
        Base.metadata.create_all(engine)
        bench_metadata.create_all(engine)
        factory = make_sessionmaker(engine)
        env = dict(
            os.environ,
            VISPRO_DATA_DIR=tmp,
            VISPRO_ENVIRONMENT="test",
            VISPRO_JOB_HEARTBEAT_S=str(args.heartbeat),
            VISPRO_JOB_STALE_AFTER_S=str(args.stale_after),
            PYTHONPATH=str(REPO),
        )
        if args.redis_url:
            env["REDIS_URL"] = args.redis_url

        def job(job_id: int) -> Job:
            with factory() as session:
                return session.get(Job, job_id)

        def wait(pred, timeout_s: float = 120.0):
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                if value := pred():
                    return value
                time.sleep(0.02)
            raise SystemExit("timed out waiting for the workers (see BENCH_WORKER_LOG)")

        for trial in range(args.trials):
            hold = Path(tmp) / f"hold{trial}"
            hold.touch()
            worker_a = _spawn(env)
            time.sleep(4.0)  # let A start before the job exists, so A takes it
            with factory() as session:
                job_id = service.submit(
                    session=session,
                    settings=settings,
                    kind="bench_hold",
                    target_type="bench",
                    target_id=trial,
                    params={"hold_file": str(hold)},
                ).id
            wait(lambda job_id=job_id: (j := job(job_id)).status == RUNNING and j.progress >= 1)
            worker_b = _spawn(env)  # a fresh B each trial: A alone held the job
            time.sleep(4.0)
            os.killpg(worker_a.pid, signal.SIGKILL)
            worker_a.wait()
            t_kill = time.monotonic()
            hold.unlink()
            wait(
                lambda job_id=job_id: (
                    job(job_id).status in (QUEUED, DONE) or job(job_id).attempts > 1
                )
            )
            requeue_s.append(time.monotonic() - t_kill)
            final = wait(lambda job_id=job_id: (j := job(job_id)).status == DONE and j)
            done_s.append(time.monotonic() - t_kill)
            with factory() as session:
                rows = session.scalar(
                    select(func.count())
                    .select_from(bench_results)
                    .where(bench_results.c.job_id == job_id)
                )
            print(
                f"trial {trial + 1}: re-queued after {requeue_s[-1]:.2f} s, done after "
                f"{done_s[-1]:.2f} s, attempts {final.attempts}, result rows {rows}"
            )
            os.killpg(worker_b.pid, signal.SIGTERM)
            worker_b.wait(30)
        engine.dispose()
    print(
        f"stale_after={args.stale_after:g} s heartbeat={args.heartbeat:g} s "
        f"queue={'redis' if args.redis_url else 'sqlite-huey'}: kill->re-queued median "
        f"{statistics.median(requeue_s):.2f} s, kill->done median {statistics.median(done_s):.2f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
