"""Domain exceptions and the one handler that maps them to HTTP.

Services raise these (never ``HTTPException``) so that they stay usable from the CLI and
from jobs; :func:`install_error_handlers` turns them into ``{"detail": message, "code": code}``
responses with the status of the exception's class. :class:`~worker.errors.VisproError`
(bad input found by the pipeline) becomes a 422 with its message.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from worker.errors import VisproError


class DomainError(Exception):
    """Base of the backend's domain exceptions; ``message`` is shown to the client."""

    status_code = 400
    code = "bad_request"

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class NotFound(DomainError):
    status_code = 404
    code = "not_found"


class NotAuthenticated(DomainError):
    status_code = 401
    code = "not_authenticated"


class Forbidden(DomainError):
    status_code = 403
    code = "forbidden"


class Conflict(DomainError):
    status_code = 409
    code = "conflict"


class InvalidInput(DomainError):
    status_code = 422
    code = "invalid"


class TooManyRequests(DomainError):
    status_code = 429
    code = "too_many_requests"


class AccountLocked(TooManyRequests):
    """Too many failed logins on one account: it is locked for a while."""

    code = "account_locked"


class CsrfFailed(Forbidden):
    code = "csrf_failed"


class StudyNotOpen(Conflict):
    """The study is a draft or closed: no new sessions, no ballots."""

    code = "study_not_open"


class StudyFull(Conflict):
    code = "study_full"


class StudyNotReady(Conflict):
    """Publishing a study whose stimuli are missing or not ready."""

    code = "study_not_ready"


class StudyLocked(Conflict):
    """Editing the design of a study that is no longer a draft."""

    code = "study_locked"


class BallotConflict(Conflict):
    """A different choice for a trial that already has a ballot."""

    code = "ballot_conflict"


class SessionIncomplete(Conflict):
    code = "session_incomplete"


def _response(status: int, code: str, message: str) -> JSONResponse:
    return JSONResponse(status_code=status, content={"detail": message, "code": code})


def install_error_handlers(app: FastAPI) -> None:
    """Register the mapping of domain exceptions to HTTP responses on ``app``."""

    @app.exception_handler(DomainError)
    async def _domain_error(_request: Request, exc: DomainError) -> JSONResponse:
        headers = {"WWW-Authenticate": "Bearer"} if exc.status_code == 401 else None
        resp = _response(exc.status_code, exc.code, exc.message)
        if headers:
            resp.headers.update(headers)
        return resp

    @app.exception_handler(VisproError)
    async def _vispro_error(_request: Request, exc: VisproError) -> JSONResponse:
        return _response(422, "invalid", str(exc))
