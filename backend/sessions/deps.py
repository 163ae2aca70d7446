"""Typed dependencies of the participant routes: the token in the path opens one session."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Path

from backend.db import SessionDep
from backend.sessions import service
from backend.sessions.models import ParticipantSession
from backend.sessions.schemas import TOKEN_PATTERN
from backend.studies.models import Study


@dataclass
class SessionContext:
    ps: ParticipantSession
    study: Study


def get_participant_session(
    session: SessionDep, token: Annotated[str, Path(pattern=TOKEN_PATTERN)]
) -> SessionContext:
    ps = service.get_session_by_token(session=session, token=token)
    ctx = SessionContext(ps=ps, study=session.get(Study, ps.study_id))
    # End the read transaction: the connection goes back to the pool before this request
    # waits for a thread to run its route (expire_on_commit=False keeps the rows loaded).
    session.commit()
    return ctx


ParticipantDep = Annotated[SessionContext, Depends(get_participant_session)]
