"""Placeholder captures, segments and stimuli written straight into the database.

For tests, benchmarks and load studies only. The rows look like those of a processed
capture (a capture, its segments, one stimulus per condition and segment, every file in the
content-addressed :class:`~backend.media.MediaStore` and registered as a
:class:`~backend.media.MediaObject`), so studies can be built on them and published, but the
files are small stand-ins, not real stimuli: nothing here tracks, synthesises or renders
anything. Real stimuli come from the capture pipeline (``worker/``) and ``vispro demo``.
"""

from __future__ import annotations

import secrets
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sqlalchemy.orm import Session

from backend.captures.models import PROCESSED, Capture, Segment, Stimulus
from backend.media import MediaObject, MediaStore, register
from backend.studies.schemas import BlockIn

# What each kind of file is registered as.
CONTENT_TYPES = {
    "video": "video/x-matroska",
    "audio": "audio/wav",  # one per segment, shared by its stimuli
    "fap": "text/plain",
    "csv": "text/csv",
}

FileContents = Callable[[str, str | None, int | None], bytes]
"""``files(kind, condition, segment_index) -> bytes``: the contents of one placeholder file.

``kind`` is a key of :data:`CONTENT_TYPES`. ``condition`` is None for the video and the
audio; ``segment_index`` (0-based) is None for the video.
"""


def random_files(kind: str, condition: str | None, segment: int | None) -> bytes:
    """A few random bytes, with the kind, condition and segment in the text files.

    Different on every call, so no two stimuli share a file (the store would otherwise keep
    identical bytes once and tests that remove one stimulus' file would remove another's).
    """
    if kind == "video":
        return b"video-" + secrets.token_bytes(8)
    if kind == "audio":
        return b"RIFF" + secrets.token_bytes(32)
    if kind == "fap":
        return f"fap {condition} {segment} {secrets.token_hex(4)}".encode()
    return f"frame,{condition}\n0,{segment}\n".encode() + secrets.token_bytes(4)


@dataclass(frozen=True)
class PlaceholderStimuli:
    """What :func:`add_placeholder_stimuli` created."""

    capture_id: int
    segments: list[tuple[int, dict[str, int]]]  # (segment id, {condition: stimulus id})

    def blocks(self) -> list[BlockIn]:
        """One study block per segment, labelled like the segment, with all its stimuli."""
        return [
            BlockIn(label=f"S{k + 1}", segment_id=segment_id, stimuli=dict(ids))
            for k, (segment_id, ids) in enumerate(self.segments)
        ]


def add_placeholder_stimuli(
    session: Session,
    store: MediaStore,
    *,
    n_segments: int,
    conditions: Sequence[str],
    segment_frames: int,
    fps: float = 30.0,
    segment_stride: int | None = None,
    capture_frames: int | None = None,
    name: str = "placeholder",
    source: str = "demo",
    variant: str = "default",
    files: FileContents = random_files,
) -> PlaceholderStimuli:
    """Add a processed capture with ``n_segments`` segments and their stimuli; flush, no commit.

    Segment ``k`` (labelled ``S{k + 1}``) starts at frame ``k * segment_stride`` (the stride
    defaults to ``segment_frames``: segments back to back) and is ``segment_frames`` long;
    its times are those frames at ``fps``. Each segment gets one stimulus per condition
    (``variant``, no params) with its own FAP and CSV file and the segment's audio file. The
    capture is ``capture_frames`` long, by default the segments and one stride more.
    ``files`` gives every file's bytes (default: :func:`random_files`); callers whose files
    are read back (the load tests parse them) pass real, small contents.

    The caller commits, so the rows can share a transaction with what it adds next.
    """
    stride = segment_frames if segment_stride is None else segment_stride
    if capture_frames is None:
        capture_frames = stride * (n_segments + 1)

    def media(kind: str, condition: str | None, segment: int | None) -> MediaObject:
        data = files(kind, condition, segment)
        return register(session, store.put_bytes(data), content_type=CONTENT_TYPES[kind])

    video = media("video", None, None)
    capture = Capture(
        name=name,
        status=PROCESSED,
        source=source,
        video_media_id=video.id,
        width=640,
        height=480,
        n_frames=capture_frames,
        fps=fps,
        duration_s=capture_frames / fps,
        codec="ffv1",
    )
    session.add(capture)
    session.flush()
    out = []
    for k in range(n_segments):
        start = stride * k
        segment = Segment(
            capture_id=capture.id,
            label=f"S{k + 1}",
            start_s=start / fps,
            end_s=(start + segment_frames) / fps,
            start_frame=start,
            n_frames=segment_frames,
        )
        session.add(segment)
        session.flush()
        audio = media("audio", None, k)
        ids = {}
        for cond in conditions:
            fap = media("fap", cond, k)
            csv = media("csv", cond, k)
            stim = Stimulus(
                segment_id=segment.id,
                condition=cond,
                variant=variant,
                params={},
                fap_media_id=fap.id,
                csv_media_id=csv.id,
                audio_media_id=audio.id,
                n_frames=segment_frames,
                fps=fps,
            )
            session.add(stim)
            session.flush()
            ids[cond] = stim.id
        out.append((segment.id, ids))
    return PlaceholderStimuli(capture.id, out)
