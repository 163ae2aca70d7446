"""The participant protocol (no login: the session token in the path is the capability)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Body, Path, Request, Response
from fastapi.responses import FileResponse

from backend.captures.models import Stimulus
from backend.db import SessionDep
from backend.errors import NotFound
from backend.media import MediaStore
from backend.ratelimit import BALLOTS, SESSIONS, limit
from backend.sessions import service
from backend.sessions.deps import ParticipantDep, SessionContext
from backend.sessions.schemas import (
    BallotIn,
    BallotOut,
    CompletionOut,
    PlaybackRules,
    SessionOut,
    SessionStart,
    StimulusRef,
    StudyBrief,
    TrialOut,
)

router = APIRouter(prefix="/api", tags=["participants"])

MEDIA_TYPES = {
    "fap": "text/plain; charset=utf-8",
    "csv": "text/csv; charset=utf-8",
    "wav": "audio/wav",
}


def _session_out(session, ctx: SessionContext, *, resumed: bool = False) -> SessionOut:
    ps, study = ctx.ps, ctx.study
    answered = service.answered_indices(session=session, ps=ps)
    return SessionOut(
        token=ps.token,
        study=StudyBrief(
            slug=study.slug, title=study.title, question=study.question, status=study.status
        ),
        trial_count=ps.trial_count,
        answered=len(answered),
        next_trial_index=service.next_trial_index(ps, answered),
        done=len(answered) >= ps.trial_count,
        completed=ps.status == "completed",
        completion_code=ps.completion_code,
        redirect_url=study.redirect_url if ps.status == "completed" else None,
        resumed=resumed,
    )


@router.post(
    "/studies/{slug}/sessions",
    response_model=SessionOut,
    status_code=201,
    responses={200: {"model": SessionOut, "description": "resumed"}},
)
def start_session(
    slug: Annotated[str, Path(max_length=64)],
    request: Request,
    response: Response,
    session: SessionDep,
    body: Annotated[SessionStart | None, Body()] = None,
) -> SessionOut:
    limit(request, SESSIONS)
    ps, study, resumed = service.start_session(
        session=session,
        slug=slug,
        external_id=body.external_id if body else None,
        slot_timeout_s=request.app.state.settings.session_slot_timeout_s,
    )
    if resumed:
        response.status_code = 200
    out = _session_out(session, SessionContext(ps, study), resumed=resumed)
    session.close()  # give the connection back on this thread (see backend/db.py)
    return out


@router.get("/sessions/{token}", response_model=SessionOut)
def get_session(ctx: ParticipantDep, session: SessionDep) -> SessionOut:
    out = _session_out(session, ctx)
    session.close()
    return out


def _ref(token: str, stimulus_id: int, frozen: bool) -> StimulusRef:
    base = f"/api/sessions/{token}/media/{stimulus_id}"
    return StimulusRef(
        stimulus_id=stimulus_id, fap_url=f"{base}.fap", csv_url=f"{base}.csv", frozen=frozen
    )


@router.get("/sessions/{token}/trials/{index}", response_model=TrialOut)
def get_trial(
    ctx: ParticipantDep, session: SessionDep, index: Annotated[int, Path(ge=0, le=100_000)]
) -> TrialOut:
    ps, study = ctx.ps, ctx.study
    trial = service.get_trial(ps=ps, index=index)
    answered = next((b for b in ps.ballots if b.trial_index == index), None)
    session.close()
    block_order = list(dict.fromkeys(t["block_position"] for t in ps.trials))
    return TrialOut(
        trial_index=index,
        trial_count=ps.trial_count,
        practice=trial.kind == "practice",
        block=block_order.index(trial.block_position) + 1,
        question=study.question,
        left=_ref(ps.token, trial.left_stimulus_id, trial.left_frozen),
        right=_ref(ps.token, trial.right_stimulus_id, trial.right_frozen),
        audio_url=f"/api/sessions/{ps.token}/media/{trial.left_stimulus_id}.wav",
        playback=PlaybackRules(min_plays=1, max_replays=study.max_replays),
        answered_choice=answered.choice if answered else None,
    )


@router.post(
    "/sessions/{token}/ballots",
    response_model=BallotOut,
    status_code=201,
    responses={200: {"model": BallotOut, "description": "already stored (a retry)"}},
)
def post_ballot(
    body: BallotIn, ctx: ParticipantDep, request: Request, response: Response, session: SessionDep
) -> BallotOut:
    limit(request, BALLOTS, key=ctx.ps.token)
    result = service.submit_ballot(session=session, ps=ctx.ps, study=ctx.study, ballot_in=body)
    if not result.stored:
        response.status_code = 200
    answered = service.answered_indices(session=session, ps=ctx.ps)
    session.close()  # the connection goes back before the response is written
    return BallotOut(
        trial_index=body.trial_index,
        choice=result.ballot.choice,
        stored=result.stored,
        answered=len(answered),
        trial_count=ctx.ps.trial_count,
        next_trial_index=service.next_trial_index(ctx.ps, answered),
    )


@router.post("/sessions/{token}/complete", response_model=CompletionOut)
def complete(ctx: ParticipantDep, session: SessionDep) -> CompletionOut:
    ps = service.complete_session(session=session, ps=ctx.ps, study=ctx.study)
    return CompletionOut(completion_code=ps.completion_code, redirect_url=ctx.study.redirect_url)


@router.get(
    "/sessions/{token}/media/{stimulus_id}.{ext}",
    response_class=FileResponse,
    responses={200: {"content": {"application/octet-stream": {}}}},
)
def get_media(
    ctx: ParticipantDep,
    request: Request,
    session: SessionDep,
    stimulus_id: Annotated[int, Path(ge=1, le=2**31 - 1)],
    ext: Literal["fap", "csv", "wav"],
) -> FileResponse:
    """A stimulus file, only to a session that has this stimulus in one of its trials."""
    allowed = {t["left_stimulus_id"] for t in ctx.ps.trials} | {
        t["right_stimulus_id"] for t in ctx.ps.trials
    }
    stimulus = session.get(Stimulus, stimulus_id) if stimulus_id in allowed else None
    if stimulus is None:
        raise NotFound(f"stimulus {stimulus_id} is not part of this session")
    media = {"fap": stimulus.fap_media, "csv": stimulus.csv_media, "wav": stimulus.audio_media}[ext]
    path = MediaStore(request.app.state.settings.media_dir).path(media)
    if not path.is_file():
        raise NotFound(f"the {ext} file of stimulus {stimulus_id} is missing from the store")
    return FileResponse(
        path,
        media_type=MEDIA_TYPES[ext],
        headers={"Cache-Control": "private, max-age=86400, immutable"},
    )
