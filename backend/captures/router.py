"""HTTP routes: captures (admins manage; experimenters read processed ones), segments,
uploaded FAP conditions, stimuli and their media."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Path, Request, Response
from fastapi.responses import FileResponse, JSONResponse
from starlette.concurrency import run_in_threadpool

from backend.auth.deps import AdminUser, ExperimenterUser
from backend.captures import service
from backend.captures.schemas import (
    CaptureDetail,
    CaptureOut,
    FapStreamOut,
    FapUploadOut,
    SegmentDetail,
    SegmentIn,
    SegmentOut,
    StimuliRequest,
    StimulusOut,
)
from backend.captures.uploads import (
    ACCEPTED_AUDIO,
    ACCEPTED_VIDEO,
    AUDIO_TYPES,
    VIDEO_TYPES,
    FileRule,
    receive_form,
)
from backend.captures.views import capture_detail, segment_detail, stimulus_out
from backend.db import SessionDep
from backend.jobs import service as jobs
from backend.jobs.schemas import JobOut
from backend.media import MediaStore
from backend.settings import Settings, get_settings

router = APIRouter(prefix="/api", tags=["captures"])
# Ids are 32-bit integers in both databases: a larger one is simply not found (never a 500).
Id = Annotated[int, Path(ge=1, le=2**31 - 1)]


def _settings(request: Request) -> Settings:
    return getattr(request.app.state, "settings", None) or get_settings()


SettingsDep = Annotated[Settings, Depends(_settings)]


def _store(settings: SettingsDep) -> MediaStore:
    return MediaStore(settings.media_dir)


StoreDep = Annotated[MediaStore, Depends(_store)]
CAPTURE_FORM = {
    "video": FileRule("video", VIDEO_TYPES, ACCEPTED_VIDEO),
    "audio": FileRule("audio", AUDIO_TYPES, ACCEPTED_AUDIO, required=False),
}
MULTIPART_DOC = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["video"],
                    "properties": {
                        "video": {"type": "string", "format": "binary"},
                        "audio": {"type": "string", "format": "binary"},
                        "name": {"type": "string", "maxLength": 200},
                    },
                }
            }
        },
    }
}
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


@router.post(
    "/captures",
    status_code=201,
    response_model=CaptureDetail,
    openapi_extra=MULTIPART_DOC,
    responses={200: {"description": "already uploaded"}},
)
async def upload_capture(
    request: Request, user: AdminUser, session: SessionDep, settings: SettingsDep, store: StoreDep
):
    form = await receive_form(
        request,
        store=store,
        max_bytes=settings.max_upload_bytes,
        files=CAPTURE_FORM,
        text_fields={"name"},
    )
    video, audio = (service.staged(form.files.get(k)) for k in ("video", "audio"))
    capture, created = await run_in_threadpool(
        service.ingest_capture,
        session=session,
        settings=settings,
        store=store,
        name=form.fields.get("name", ""),
        video=video,
        audio=audio,
        owner_id=user.id,
    )
    body = capture_detail(session, capture).model_dump(mode="json")
    return JSONResponse(body, status_code=201 if created else 200)


@router.get("/captures", response_model=list[CaptureOut])
def list_captures(user: ExperimenterUser, session: SessionDep):
    return service.list_captures(session=session, processed_only=user.role != "admin")


@router.get("/captures/{capture_id}", response_model=CaptureDetail)
def get_capture(capture_id: Id, user: ExperimenterUser, session: SessionDep):
    capture = service.get_capture(
        session=session, capture_id=capture_id, processed_only=user.role != "admin"
    )
    return capture_detail(session, capture)


@router.delete("/captures/{capture_id}", status_code=204)
def delete_capture(capture_id: Id, _user: AdminUser, session: SessionDep, store: StoreDep):
    service.delete_capture(session=session, store=store, capture_id=capture_id)
    return Response(status_code=204)


@router.post("/captures/{capture_id}/process", status_code=202, response_model=JobOut)
def reprocess_capture(capture_id: Id, _user: AdminUser, session: SessionDep, settings: SettingsDep):
    service.get_capture(session=session, capture_id=capture_id)
    return jobs.submit(
        session=session,
        settings=settings,
        kind="process_capture",
        target_type="capture",
        target_id=capture_id,
    )


@router.get("/captures/{capture_id}/jobs", response_model=list[JobOut])
def capture_jobs(capture_id: Id, user: ExperimenterUser, session: SessionDep):
    service.get_capture(session=session, capture_id=capture_id, processed_only=user.role != "admin")
    return jobs.jobs_for(session=session, target_type="capture", target_id=capture_id)


@router.get("/captures/{capture_id}/files/{kind}", response_class=FileResponse)
def capture_file(
    capture_id: Id, kind: str, user: ExperimenterUser, session: SessionDep, store: StoreDep
):
    capture = service.get_capture(
        session=session, capture_id=capture_id, processed_only=user.role != "admin"
    )
    path, media_type, filename = service.capture_file(
        session=session, store=store, capture=capture, kind=kind
    )
    return FileResponse(path, media_type=media_type, filename=filename)


@router.post("/captures/{capture_id}/segments", status_code=201, response_model=SegmentOut)
def create_segment(capture_id: Id, body: SegmentIn, _user: AdminUser, session: SessionDep):
    return service.create_segment(
        session=session,
        capture_id=capture_id,
        start_s=body.start_s,
        end_s=body.end_s,
        label=body.label,
    )


@router.get("/captures/{capture_id}/segments", response_model=list[SegmentOut])
def list_segments(capture_id: Id, user: ExperimenterUser, session: SessionDep):
    return service.get_capture(
        session=session, capture_id=capture_id, processed_only=user.role != "admin"
    ).segments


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
    _user: AdminUser,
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
    segment_id: Id, request: Request, _user: AdminUser, session: SessionDep, store: StoreDep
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
