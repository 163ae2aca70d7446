"""Creating jobs, handing them to the queue, and reading them back.

The transitions a worker makes (claim, heartbeat, done, retry, fail) are in
:mod:`backend.jobs.runner`; the sweep's in :mod:`backend.jobs.sweep`.
"""

from __future__ import annotations

from collections.abc import Iterable
from datetime import UTC, datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db import utcnow
from backend.errors import InvalidInput, NotFound
from backend.jobs.models import QUEUED, RUNNING, Job
from backend.jobs.queue import get_queue
from backend.jobs.registry import get_kind
from backend.settings import Settings


def as_utc(value: datetime | None) -> datetime | None:
    """SQLite hands back naive datetimes (stored in UTC); PostgreSQL aware ones."""
    if value is None or value.tzinfo is not None:
        return value
    return value.replace(tzinfo=UTC)


def create_job(
    *,
    session: Session,
    kind: str,
    target_type: str,
    target_id: int,
    params: dict | None = None,
    max_attempts: int = 3,
) -> Job:
    """Add a queued job (flushed, not committed); deliver it with :func:`deliver` after commit.

    ``enqueued_at`` is set now, so if the process dies between the commit and the delivery
    the sweep sees a queued job that was never delivered and delivers it.
    """
    spec = get_kind(kind)
    if spec is None:
        raise InvalidInput(f"unknown job kind {kind!r}")
    if spec.target_type != target_type:
        raise InvalidInput(f"job kind {kind!r} runs on a {spec.target_type}, not a {target_type}")
    if max_attempts < 1:
        raise InvalidInput("max_attempts must be at least 1")
    now = utcnow()
    job = Job(
        kind=kind,
        target_type=target_type,
        target_id=int(target_id),
        params=dict(params or {}),
        status=QUEUED,
        attempts=0,
        max_attempts=max_attempts,
        progress=0,
        run_after=now,
        enqueued_at=now,
        created_at=now,
        updated_at=now,
    )
    session.add(job)
    session.flush()
    return job


def deliver(*, settings: Settings, job_ids: Iterable[int]) -> None:
    """Hand job ids to the queue (call after the jobs' transaction committed)."""
    queue = get_queue(settings)
    for job_id in job_ids:
        queue.deliver(job_id)


def submit(
    *,
    session: Session,
    settings: Settings,
    kind: str,
    target_type: str,
    target_id: int,
    params: dict | None = None,
) -> Job:
    """Create, commit and deliver one job; an identical active job is reused instead."""
    params = dict(params or {})
    existing = active_job(
        session=session, kind=kind, target_type=target_type, target_id=target_id, params=params
    )
    if existing is not None:
        return existing
    job = create_job(
        session=session,
        kind=kind,
        target_type=target_type,
        target_id=target_id,
        params=params,
        max_attempts=settings.job_max_attempts,
    )
    session.commit()
    deliver(settings=settings, job_ids=[job.id])
    return job


def active_job(
    *, session: Session, kind: str, target_type: str, target_id: int, params: dict
) -> Job | None:
    """A queued or running job of this kind, target and parameters (a double click)."""
    for job in session.scalars(
        select(Job).where(
            Job.kind == kind,
            Job.target_type == target_type,
            Job.target_id == target_id,
            Job.status.in_((QUEUED, RUNNING)),
        )
    ).all():
        if (job.params or {}) == params:
            return job
    return None


def get_job(*, session: Session, job_id: int) -> Job:
    job = session.get(Job, job_id)
    if job is None:
        raise NotFound(f"job {job_id} does not exist")
    return job


def jobs_for(*, session: Session, target_type: str, target_id: int) -> list[Job]:
    return list(
        session.scalars(
            select(Job)
            .where(Job.target_type == target_type, Job.target_id == target_id)
            .order_by(Job.id)
        ).all()
    )


def list_jobs(
    *, session: Session, status: str | None = None, kind: str | None = None, limit: int = 100
) -> list[Job]:
    stmt = select(Job).order_by(Job.id.desc()).limit(limit)
    if status:
        stmt = stmt.where(Job.status == status)
    if kind:
        stmt = stmt.where(Job.kind == kind)
    return list(session.scalars(stmt).all())


def delete_jobs_for(*, session: Session, target_type: str, target_ids: Iterable[int]) -> None:
    """Remove the jobs of deleted targets (a running one then loses its claim and stops)."""
    ids = list(target_ids)
    if not ids:
        return
    for job in session.scalars(
        select(Job).where(Job.target_type == target_type, Job.target_id.in_(ids))
    ).all():
        session.delete(job)


def retry_failed(*, session: Session, settings: Settings, job_id: int) -> Job:
    """Put a failed job back in the queue with a fresh set of attempts (an admin's retry)."""
    job = get_job(session=session, job_id=job_id)
    if job.status != "failed":
        raise InvalidInput(f"job {job_id} is {job.status}; only a failed job can be retried")
    now = utcnow()
    job.status, job.attempts, job.error, job.finished_at = QUEUED, 0, None, None
    job.run_after = job.enqueued_at = now
    job.progress = 0
    session.commit()
    deliver(settings=settings, job_ids=[job.id])
    return job
