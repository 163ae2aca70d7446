"""Participant sessions (one anonymous token each) and their ballots."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    JSON,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    String,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column, relationship

from backend.db import Base, utcnow

SESSION_STATUSES = ("active", "completed")  # "abandoned" = active with a stale last_seen_at


class ParticipantSession(Base):
    __tablename__ = "participant_sessions"
    __table_args__ = (
        UniqueConstraint("study_id", "ordinal", name="uq_participant_sessions_ordinal"),
        UniqueConstraint("study_id", "external_id", name="uq_participant_sessions_external_id"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    #: participant number within the study (1-based); the seed derives from it
    ordinal: Mapped[int] = mapped_column(Integer)
    #: the capability in the participant's link; random, 256 bits
    token: Mapped[str] = mapped_column(String(64), unique=True)
    external_id: Mapped[str | None] = mapped_column(String(200), nullable=True)
    group: Mapped[int] = mapped_column("counterbalance_group", Integer)
    seed: Mapped[int] = mapped_column(Integer)
    #: the trials in presentation order (ordering.Trial.to_json), fixed at creation
    trials: Mapped[list] = mapped_column(JSON)
    trial_count: Mapped[int] = mapped_column(Integer)
    answered: Mapped[int] = mapped_column(Integer, default=0)
    status: Mapped[str] = mapped_column(String(12), default="active")
    started_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    last_seen_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    completed_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    completion_code: Mapped[str | None] = mapped_column(String(64), nullable=True)

    ballots: Mapped[list[Ballot]] = relationship(
        back_populates="session", cascade="all, delete-orphan", order_by="Ballot.trial_index"
    )


class Ballot(Base):
    """One answer. Unique per (session, trial): the database refuses a second row."""

    __tablename__ = "ballots"
    __table_args__ = (UniqueConstraint("session_id", "trial_index"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(
        ForeignKey("participant_sessions.id", ondelete="CASCADE"), index=True
    )
    trial_index: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(12))
    block_position: Mapped[int] = mapped_column(Integer)
    left_condition: Mapped[str] = mapped_column(String(64))
    right_condition: Mapped[str] = mapped_column(String(64))
    choice: Mapped[str] = mapped_column(String(5))  # "left" | "right"
    expected: Mapped[str | None] = mapped_column(String(5), nullable=True)  # attention checks
    response_ms: Mapped[int] = mapped_column(Integer)
    plays: Mapped[int] = mapped_column(Integer)
    drift_mean_ms: Mapped[float | None] = mapped_column(Float, nullable=True)
    drift_max_ms: Mapped[float | None] = mapped_column(Float, nullable=True)
    diagnostics: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    session: Mapped[ParticipantSession] = relationship(back_populates="ballots")
