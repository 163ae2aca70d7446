"""Job kinds that exist only in the tests: they prove the durable-job guarantees without the
pipeline. Results go to ``job_test_results``, a table of its own metadata (never in the app's
schema) with NO unique constraint, so a second write of the same job would show as a second
row: "written once" is then the claim's doing, not the table's.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from sqlalchemy import Column, Integer, MetaData, String, Table, insert

from backend.jobs.registry import JobKind, register_kind
from worker.errors import VisproError

TEST_TARGET = "test"
test_metadata = MetaData()
job_test_results = Table(
    "job_test_results",
    test_metadata,
    Column("id", Integer, primary_key=True),
    Column("job_id", Integer, nullable=False),
    Column("target_id", Integer, nullable=False),
    Column("attempt", Integer, nullable=False),
    Column("pid", Integer, nullable=False),
    Column("note", String(100)),
)


def _write_result(jc, note: str) -> None:
    def write(session):
        session.execute(
            insert(job_test_results).values(
                job_id=jc.job_id,
                target_id=jc.target_id,
                attempt=jc.attempt,
                pid=os.getpid(),
                note=note,
            )
        )
        return {"note": note, "attempt": jc.attempt}

    jc.commit(write)


def run_sleep(jc) -> None:
    """``steps`` x ``step_s`` seconds of "work", reporting progress after each step.

    While the file ``hold_file`` (if given) exists, each step takes ``hold_step_s`` instead:
    a test keeps the first worker busy until it has killed it, then lets the rest run fast.
    """
    steps = int(jc.params.get("steps", 10))
    step_s = float(jc.params.get("step_s", 0.1))
    hold = Path(jc.params["hold_file"]) if "hold_file" in jc.params else None
    jc.progress(0, steps)
    for i in range(steps):
        time.sleep(float(jc.params.get("hold_step_s", 0.5)) if hold and hold.exists() else step_s)
        jc.progress(i + 1, steps)
    _write_result(jc, "slept")


def run_flaky(jc) -> None:
    """Fails with a transient error until attempt ``succeed_on``."""
    if jc.attempt < int(jc.params.get("succeed_on", 2)):
        raise ConnectionError(f"simulated outage on attempt {jc.attempt}")
    _write_result(jc, "recovered")


def run_bad_input(jc) -> None:
    raise VisproError(
        f"capture {jc.target_id}: marker lip_top not found in frames 12-40; check the lighting"
    )


def register_test_kinds() -> None:
    register_kind(JobKind("test_sleep", TEST_TARGET, run_sleep, backoff_s=0.1))
    register_kind(JobKind("test_flaky", TEST_TARGET, run_flaky, backoff_s=0.3))
    register_kind(JobKind("test_bad_input", TEST_TARGET, run_bad_input, backoff_s=0.1))


register_test_kinds()
