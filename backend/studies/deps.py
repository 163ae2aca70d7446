"""Typed dependency: the study in the path, if the caller may see it."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path

from backend.auth.deps import ExperimenterUser
from backend.db import SessionDep
from backend.studies import service
from backend.studies.models import Study


def get_study_or_404(
    user: ExperimenterUser, session: SessionDep, study_id: Annotated[int, Path(ge=1, le=2**31 - 1)]
) -> Study:
    return service.get_study(session=session, study_id=study_id, user=user)


CurrentStudy = Annotated[Study, Depends(get_study_or_404)]
