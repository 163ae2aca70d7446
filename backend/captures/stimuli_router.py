"""HTTP routes of segments, uploaded FAP conditions and stimuli (previews and downloads)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from fastapi.responses import FileResponse
from starlette.concurrency import run_in_threadpool

from backend.auth.deps import AdminUser, ExperimenterUser
from backend.captures import service
from backend.captures.deps import Id, SettingsDep, StoreDep
from backend.captures.schemas import (
    FapStreamOut,
    FapUploadOut,
    SegmentDetail,
    StimuliRequest,
    StimulusOut,
)
from backend.captures.uploads import (
    FileRule,
    receive_form,
)
from backend.captures.views import segment_detail, stimulus_out
from backend.db import SessionDep
from backend.jobs.schemas import JobOut
from backend.routing import OneHopRoute

# under the captures router's /api prefix
router = APIRouter(tags=["stimuli"], route_class=OneHopRoute)
FAP_DOC = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file", "name"],
                    "properties": {
                        "file": {"type": "string", "format": "binary"},
                        "name": {"type": "string"},
                    },
                }
            }
        },
    }
}


@router.get("/segments/{segment_id}", response_model=SegmentDetail)
def get_segment(segment_id: Id, _user: ExperimenterUser, session: SessionDep):
    return segment_detail(session, service.get_segment(session=session, segment_id=segment_id))


@router.delete("/segments/{segment_id}", status_code=204)
def delete_segment(segment_id: Id, _user: AdminUser, session: SessionDep, store: StoreDep):
    service.delete_segment(session=session, store=store, segment_id=segment_id)
    return Response(status_code=204)


@router.post("/segments/{segment_id}/stimuli", status_code=202, response_model=JobOut)
def request_stimuli(
    segment_id: Id,
    body: StimuliRequest,
    _user: ExperimenterUser,
    session: SessionDep,
    settings: SettingsDep,
):
    return service.request_stimuli(
        session=session,
        settings=settings,
        segment_id=segment_id,
        conditions=body.conditions,
        uploaded=body.uploaded,
        normalize=body.normalize,
        exaggerate=body.exaggerate,
        seed=body.seed,
    )


@router.post(
    "/segments/{segment_id}/faps",
    status_code=201,
    response_model=FapUploadOut,
    openapi_extra=FAP_DOC,
)
async def upload_fap(
    segment_id: Id, request: Request, _user: ExperimenterUser, session: SessionDep, store: StoreDep
):
    form = await receive_form(
        request,
        store=store,
        max_bytes=service.FAP_UPLOAD_MAX_BYTES,
        files={"file": FileRule("FAP file", None)},
        text_fields={"name"},
    )
    return await run_in_threadpool(
        service.add_fap_upload,
        session=session,
        store=store,
        segment_id=segment_id,
        name=form.fields.get("name", ""),
        staged=service.staged(form.files["file"]),
    )


@router.get("/stimuli/{stimulus_id}", response_model=StimulusOut)
def get_stimulus(stimulus_id: Id, _user: ExperimenterUser, session: SessionDep):
    return stimulus_out(service.get_stimulus(session=session, stimulus_id=stimulus_id))


@router.get("/stimuli/{stimulus_id}/faps.json", response_model=FapStreamOut)
def stimulus_faps(stimulus_id: Id, _user: ExperimenterUser, session: SessionDep, store: StoreDep):
    stimulus = service.get_stimulus(session=session, stimulus_id=stimulus_id)
    return service.stimulus_faps_json(session=session, store=store, stimulus=stimulus)


@router.get("/stimuli/{stimulus_id}/{file}", response_class=FileResponse)
def stimulus_file(
    stimulus_id: Id, file: str, _user: ExperimenterUser, session: SessionDep, store: StoreDep
):
    stimulus = service.get_stimulus(session=session, stimulus_id=stimulus_id)
    path, media_type, filename = service.stimulus_file(
        session=session, store=store, stimulus=stimulus, file=file
    )
    return FileResponse(path, media_type=media_type, filename=filename)
