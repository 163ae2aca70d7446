"""The participant protocol: sessions, trials, ballots, completion.

Ballots are inserted with ``INSERT ... ON CONFLICT (session_id, trial_index) DO NOTHING``
(both SQLite and PostgreSQL), so two racing copies of the same ballot can never both be
stored and neither raises: the one that finds the row already there compares choices and
answers "already stored" (same choice) or :class:`BallotConflict` (different choice).
"""

from __future__ import annotations

import secrets
from collections import Counter
from dataclasses import dataclass
from datetime import timedelta

from sqlalchemy import func, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.auth.service import as_utc
from backend.db import utcnow
from backend.errors import (
    BallotConflict,
    InvalidInput,
    NotFound,
    SessionIncomplete,
    StudyFull,
    StudyNotOpen,
)
from backend.sessions.models import Ballot, ParticipantSession
from backend.sessions.schemas import BallotIn
from backend.studies import ordering
from backend.studies.models import Study
from backend.studies.service import design_of, get_study_by_slug


@dataclass
class BallotResult:
    ballot: Ballot
    stored: bool


def _live_filter(study_id: int, slot_timeout_s: float):
    """Sessions that hold a slot: completed, or active and seen within the timeout."""
    stale_before = utcnow() - timedelta(seconds=slot_timeout_s)
    return (
        ParticipantSession.study_id == study_id,
        (ParticipantSession.status == "completed")
        | (ParticipantSession.last_seen_at >= stale_before),
    )


def choose_group(*, session: Session, study: Study, ordinal: int, slot_timeout_s: float) -> int:
    """The counterbalancing group with the fewest slot-holding sessions.

    Ties go to the participant's round-robin group when it is among the least filled, so
    that participants arriving together spread over the groups.
    """
    n_groups = ordering.group_count(len(study.blocks))
    counts = Counter(
        dict(
            session.execute(
                select(ParticipantSession.group, func.count())
                .where(*_live_filter(study.id, slot_timeout_s))
                .group_by(ParticipantSession.group)
            ).all()
        )
    )
    fill = [counts.get(g, 0) for g in range(n_groups)]
    least = min(fill)
    preferred = (ordinal - 1) % n_groups
    return preferred if fill[preferred] == least else fill.index(least)


def _slots_taken(*, session: Session, study: Study, slot_timeout_s: float) -> int:
    return session.scalar(
        select(func.count())
        .select_from(ParticipantSession)
        .where(*_live_filter(study.id, slot_timeout_s))
    )


def _by_external_id(session: Session, study: Study, external_id: str):
    return session.scalar(
        select(ParticipantSession).where(
            ParticipantSession.study_id == study.id, ParticipantSession.external_id == external_id
        )
    )


def start_session(
    *, session: Session, slug: str, external_id: str | None, slot_timeout_s: float
) -> tuple[ParticipantSession, Study, bool]:
    """A new session, or the existing one of ``external_id``; returns (ps, study, resumed)."""
    study = get_study_by_slug(session=session, slug=slug)
    if external_id is not None:
        existing = _by_external_id(session, study, external_id)
        if existing is not None:
            if existing.status != "completed" and study.status != "open":
                raise StudyNotOpen(f"study {slug!r} is closed; this session cannot continue")
            existing.last_seen_at = utcnow()
            session.commit()
            return existing, study, True
    if study.status != "open":
        raise StudyNotOpen(f"study {slug!r} is closed and takes no new participants")
    if (
        study.participant_target is not None
        and _slots_taken(session=session, study=study, slot_timeout_s=slot_timeout_s)
        >= study.participant_target
    ):
        raise StudyFull(
            f"study {slug!r} has all {study.participant_target} participants it "
            "needs; thank you for your interest"
        )
    design = design_of(study)
    # An atomic increment numbers the participants without a race (row lock on PostgreSQL,
    # the database lock on SQLite).
    ordinal = session.execute(
        update(Study)
        .where(Study.id == study.id)
        .values(session_counter=Study.session_counter + 1)
        .returning(Study.session_counter)
    ).scalar_one()
    group = choose_group(
        session=session, study=study, ordinal=ordinal, slot_timeout_s=slot_timeout_s
    )
    seed = ordering.session_seed(study.seed, ordinal)
    trials = ordering.build_trials(design, seed=seed, group=group)
    now = utcnow()
    ps = ParticipantSession(
        study_id=study.id,
        ordinal=ordinal,
        token=secrets.token_urlsafe(32),
        external_id=external_id,
        group=group,
        seed=seed,
        trials=[t.to_json() for t in trials],
        trial_count=len(trials),
        answered=0,
        status="active",
        started_at=now,
        last_seen_at=now,
    )
    session.add(ps)
    try:
        session.commit()
    except IntegrityError:
        # The same external id arrived twice at once: the other request created it.
        session.rollback()
        existing = _by_external_id(session, study, external_id) if external_id else None
        if existing is None:
            raise
        return existing, study, True
    return ps, study, False


def get_session_by_token(*, session: Session, token: str) -> ParticipantSession:
    ps = session.scalar(select(ParticipantSession).where(ParticipantSession.token == token))
    if ps is None:
        raise NotFound("no participant session with this token")
    return ps


def answered_indices(*, session: Session, ps: ParticipantSession) -> set[int]:
    return set(session.scalars(select(Ballot.trial_index).where(Ballot.session_id == ps.id)))


def next_trial_index(ps: ParticipantSession, answered: set[int]) -> int | None:
    for i in range(ps.trial_count):
        if i not in answered:
            return i
    return None


def get_trial(*, ps: ParticipantSession, index: int) -> ordering.Trial:
    if not 0 <= index < ps.trial_count:
        raise NotFound(
            f"trial {index} does not exist; this session has trials 0 to {ps.trial_count - 1}"
        )
    return ordering.Trial.from_json(ps.trials[index])


def _insert(session: Session):
    dialect = session.get_bind().dialect.name
    if dialect == "postgresql":
        return postgresql.insert(Ballot)
    if dialect == "sqlite":
        return sqlite.insert(Ballot)
    raise RuntimeError(f"ballot insert not implemented for {dialect}")  # pragma: no cover


def submit_ballot(
    *, session: Session, ps: ParticipantSession, study: Study, ballot_in: BallotIn
) -> BallotResult:
    """Store a ballot once. Same ballot again: not stored again; other choice: 409."""
    if study.status != "open":
        raise StudyNotOpen(f"study {study.slug!r} is closed; ballots are no longer accepted")
    trial = get_trial(ps=ps, index=ballot_in.trial_index)
    if ballot_in.plays < 1:
        raise InvalidInput("the pair must be played at least once before answering (plays >= 1)")
    if ballot_in.plays > 1 + study.max_replays:
        raise InvalidInput(
            f"plays {ballot_in.plays} is more than this study allows "
            f"(1 + {study.max_replays} replays)"
        )
    drift = ballot_in.drift
    values = dict(
        session_id=ps.id,
        trial_index=trial.index,
        kind=trial.kind,
        block_position=trial.block_position,
        left_condition=trial.left,
        right_condition=trial.right,
        choice=ballot_in.choice,
        expected=trial.expected,
        response_ms=ballot_in.response_ms,
        plays=ballot_in.plays,
        drift_mean_ms=drift.mean_ms if drift else None,
        drift_max_ms=drift.max_ms if drift else None,
        diagnostics=drift.model_dump() if drift else None,
        created_at=utcnow(),
    )
    stmt = (
        _insert(session)
        .values(**values)
        .on_conflict_do_nothing(index_elements=["session_id", "trial_index"])
        .returning(Ballot.id)
    )
    new_id = session.execute(stmt).scalar()
    if new_id is None:
        existing = session.scalar(
            select(Ballot).where(Ballot.session_id == ps.id, Ballot.trial_index == trial.index)
        )
        if existing.choice != ballot_in.choice:
            raise BallotConflict(
                f"trial {trial.index} already has the answer {existing.choice!r}; an answer "
                "cannot be changed"
            )
        return BallotResult(existing, stored=False)
    session.execute(
        update(ParticipantSession)
        .where(ParticipantSession.id == ps.id)
        .values(answered=ParticipantSession.answered + 1, last_seen_at=utcnow())
    )
    session.commit()
    # No reload: the row is exactly what was inserted.
    return BallotResult(Ballot(id=new_id, **values), stored=True)


def complete_session(
    *, session: Session, ps: ParticipantSession, study: Study
) -> ParticipantSession:
    """Mark the session complete (idempotent) once every trial has a ballot."""
    if ps.status == "completed":
        return ps
    answered = answered_indices(session=session, ps=ps)
    missing = ps.trial_count - len(answered)
    if missing > 0:
        first = next_trial_index(ps, answered)
        raise SessionIncomplete(
            f"{missing} of {ps.trial_count} trials have no ballot yet (the first is trial {first})"
        )
    code = study.completion_code or f"VP-{secrets.token_hex(4).upper()}"
    session.execute(
        update(ParticipantSession)
        .where(ParticipantSession.id == ps.id, ParticipantSession.status == "active")
        .values(
            status="completed", completed_at=utcnow(), completion_code=code, last_seen_at=utcnow()
        )
    )
    session.commit()
    session.refresh(ps)
    return ps


def last_seen_stale(ps: ParticipantSession, *, slot_timeout_s: float) -> bool:
    return as_utc(ps.last_seen_at) < utcnow() - timedelta(seconds=slot_timeout_s)
