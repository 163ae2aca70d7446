"""Conditions from outside: a FAP file (.fap or CSV) produced by another generator.

Researchers test their own models against the built-in baselines by uploading the segment's
FAP stream. The file must cover the segment exactly (same frame count and rate). Only its
visual-prosody FAPs (31-34, 48-50) are used; all other FAPs, the lips above all, stay the
ground truth so that every condition of a study shares the same lip motion (thesis 4.3).
"""

from __future__ import annotations

import os

import numpy as np

from worker.errors import VisproError
from worker.fap.formats import read_fap_any
from worker.fap.stream import FapStream
from worker.prosody.conditions import PROSODY_FAPS, with_prosody


def external_condition(
    source: str | os.PathLike[str] | FapStream,
    ground_truth_segment: FapStream,
    *,
    name: str,
) -> tuple[FapStream, dict]:
    """Build a condition from a FAP file or stream for the segment.

    Parameters
    ----------
    source : path-like or FapStream
        A .fap or .csv file, or an already-read stream.
    ground_truth_segment : FapStream
        The segment's ground truth; supplies every non-prosody FAP.
    name : str

    Returns
    -------
    stream : FapStream
    report : dict
        Source, FAPs taken, prosody FAPs the file lacked (left neutral).

    Raises
    ------
    VisproError
        Wrong frame count or rate, malformed file, no prosody FAP at all, non-finite values.
    """
    n, fps = ground_truth_segment.n_frames, ground_truth_segment.fps
    if isinstance(source, FapStream):
        where = f"external condition {name}"
        stream = source
        if stream.n_frames != n:
            raise VisproError(f"{where}: has {stream.n_frames} frames, expected {n}")
        if abs(stream.fps - fps) > 1e-3 * fps:
            raise VisproError(f"{where}: is at {stream.fps:g} fps, expected {fps:g}")
    else:
        where = str(source)
        stream = read_fap_any(source, expected_frames=n, expected_fps=fps)
    present = [k for k in PROSODY_FAPS if stream.mask[k - 1]]
    if not present:
        raise VisproError(
            f"{where}: carries none of the visual-prosody FAPs {', '.join(map(str, PROSODY_FAPS))}"
        )
    values = {k: stream.fap(k) for k in present}
    for k, series in values.items():
        if not np.all(np.isfinite(series)):
            raise VisproError(
                f"{where}: FAP {k} is not finite at frame {int(np.argmax(~np.isfinite(series)))}"
            )
    missing = [k for k in PROSODY_FAPS if k not in present]
    values.update({k: np.zeros(n) for k in missing})
    out = with_prosody(ground_truth_segment, values, name=name)
    return out, {"source": where, "faps_used": present, "faps_missing_set_neutral": missing}
