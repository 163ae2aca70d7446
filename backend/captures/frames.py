"""One video frame of a capture, on its constant frame grid, for the studio's quality view.

The studio draws the tracked markers over the frame the tracker saw (thesis Fig. 6b). The
frame must be *the same* image the pipeline tracked as grid slot ``i``, so the grid rule of
:mod:`worker.capture.video` is applied here too: slot ``i`` shows the last source frame ``k``
with ``t_k <= i / fps + T / 2`` (``t_k`` relative to the first frame, ``T`` the source
period). Instead of decoding the video from the start (what ``iter_grid_frames`` does), the
container is seeked to the keyframe before that time and decoded forward from there, so a
frame late in an hour-long capture costs one GOP of decoding, and nothing but the one frame
is held in memory.
"""

from __future__ import annotations

import os
from fractions import Fraction

import av
import cv2
import numpy as np

from worker.capture.video import _open_video, _source_period, frame_to_grey
from worker.errors import VisproError

# A seek lands on a keyframe at or before the target. If the demuxer's index is coarse and
# the first frame decoded is already past the target, seek this much earlier and try again
# (doubling), down to the start of the stream.
_RESEEK_FIRST_S = 1.0


def _first_pts(container, stream) -> int | None:
    """Timestamp of the stream's first frame (``t_0`` of the grid rule), in time-base units."""
    if stream.start_time is not None:
        return int(stream.start_time)
    for frame in container.decode(stream):
        return frame.pts
    return None


def grid_frame(
    path: str | os.PathLike[str], *, index: int, fps: float, n_frames: int
) -> np.ndarray:
    """Decode grid slot ``index`` of a video (the frame ``iter_grid_frames`` yields for it).

    Parameters
    ----------
    path : path-like
        The capture's video.
    index : int
        Grid slot, ``0 <= index < n_frames`` (at ``index / fps`` seconds).
    fps : float
        The grid's rate in frames per second (the capture's ``fps``).
    n_frames : int
        Number of grid slots of the capture (its ``n_frames``), to refuse an index outside it.

    Returns
    -------
    frame : ndarray [shape=(height, width), dtype=uint8]
        The grey frame, as the tracker saw it.

    Raises
    ------
    VisproError
        An index outside the capture, or a video that cannot be opened or decoded there.
    """
    if not 0 <= index < n_frames:
        raise VisproError(
            f"frame {index} is outside the capture: it has {n_frames} frames (0 to {n_frames - 1})"
        )
    grid_fps = Fraction(fps)
    container, stream = _open_video(path)
    try:
        tb = Fraction(stream.time_base) if stream.time_base else None
        period = _source_period(stream, grid_fps)
        t0 = _first_pts(container, stream)
        if tb is None or t0 is None:
            raise VisproError(
                f"{os.path.basename(path)} has no frame timestamps; the frame cannot be sought"
            )
        due = Fraction(index) / grid_fps + period / 2  # grid rule: the last frame due by then
        back = Fraction(0)
        step = Fraction(_RESEEK_FIRST_S)
        while True:
            seek_to = max(Fraction(0), due - back)
            container.seek(int(t0 + seek_to / tb), stream=stream, backward=True, any_frame=False)
            found, started_late = _decode_until(container, stream, t0=t0, tb=tb, due=due)
            if found is not None and not started_late:
                return frame_to_grey(found)
            if seek_to == 0:
                if found is not None:  # the first frame of the stream is due after all
                    return frame_to_grey(found)
                raise VisproError(
                    f"{os.path.basename(path)}: no decodable frame at or before frame {index}"
                )
            back = back + step
            step *= 2
    except av.error.FFmpegError as exc:
        raise VisproError(
            f"{os.path.basename(path)} cannot be decoded at frame {index} ({exc}); "
            "re-export the capture"
        ) from exc
    finally:
        container.close()


def _decode_until(container, stream, *, t0: int, tb: Fraction, due: Fraction):
    """Decode forward from the current position; return (last frame due by ``due``, late).

    ``late`` is True when the first frame decoded was already after ``due`` (the seek landed
    too far on): the caller then seeks earlier.
    """
    best = None
    first = True
    for frame in container.decode(stream):
        if frame.pts is None:
            continue
        t = (Fraction(frame.pts) - t0) * tb
        if t > due:
            return best, first and best is None
        best = frame
        first = False
    return best, False  # the end of the stream: the last frame holds the remaining slots


def encode_png(frame: np.ndarray) -> bytes:
    """A grey ``uint8`` frame of shape ``(height, width)`` as PNG bytes (lossless)."""
    ok, buf = cv2.imencode(".png", frame, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise VisproError("the frame could not be encoded as PNG")
    return buf.tobytes()
