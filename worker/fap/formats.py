"""FAP stream files: the MPEG-4 FAP text format (.fap) and a CSV table (.csv).

.fap (what Xface, Greta and other MPEG-4 players read)::

    2.1 NAME FPS NFRAMES
    <68 mask flags 0/1, space separated>      # frame 0
    0 <one integer per flagged FAP>
    <68 mask flags>                           # frame 1
    1 <...>

No comments, LF line endings. The reader accepts what other tools write as well: CRLF,
trailing blank lines, ``#`` comment lines, and a mask that changes between frames (a FAP
absent from a frame keeps its last transmitted value, 0 before the first, as MPEG-4 decoders
hold them); the stream's mask is then the union.

.csv: ``frame,time_s,fap4,fap5,...``, one row per frame, the masked FAPs in ascending order,
values as floats (exact round trip). All writers are atomic (worker/fileio.py).
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from pathlib import Path

import numpy as np

from worker.errors import VisproError
from worker.fap.stream import N_FAPS, FapStream
from worker.fap.table import fap_number
from worker.fileio import write_text_atomic

FAP_VERSION = "2.1"
FAP_EXTENSIONS = (".fap", ".csv")
_INT = re.compile(r"[+-]?\d+\Z")


def _check_name(name: str) -> str:
    if not name or any(c.isspace() for c in name):
        raise VisproError(f"FAP stream name must be non-empty without spaces, got {name!r}")
    return name


def _format_fps(fps: float) -> str:
    if not (math.isfinite(fps) and fps > 0):
        raise VisproError(f"FAP stream fps must be a positive number, got {fps}")
    return f"{fps:.6g}"


def _finite_values(stream: FapStream) -> np.ndarray:
    values = stream.values[:, stream.mask]
    bad = ~np.isfinite(values)
    if bad.any():
        frame, col = (int(i[0]) for i in np.nonzero(bad))
        number = int(np.flatnonzero(stream.mask)[col]) + 1
        raise VisproError(f"FAP {number} is not finite at frame {frame}; nothing written")
    return values


# --- .fap ---------------------------------------------------------------------------------


def format_fap(stream: FapStream) -> str:
    """The .fap text of a stream (values rounded to the nearest integer)."""
    name = _check_name(stream.name)
    values = np.rint(_finite_values(stream)).astype(np.int64)
    mask_line = " ".join("1" if m else "0" for m in stream.mask)
    lines = [f"{FAP_VERSION} {name} {_format_fps(stream.fps)} {stream.n_frames}"]
    for i in range(stream.n_frames):
        lines.append(mask_line)
        lines.append(" ".join([str(i), *map(str, values[i].tolist())]))
    return "\n".join(lines) + "\n"


def write_fap(path: str | os.PathLike[str], stream: FapStream) -> None:
    """Write ``stream`` as an MPEG-4 .fap text file, atomically."""
    write_text_atomic(path, format_fap(stream))


def _read_text(path: str | os.PathLike[str]) -> str:
    p = Path(path)
    if not p.is_file():
        raise VisproError(f"{p}: no such FAP file")
    try:
        return p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise VisproError(f"{p}: not a text FAP file (byte {exc.start} is not UTF-8)") from None
    except OSError as exc:
        raise VisproError(f"{p}: cannot read: {exc.strerror}") from None


def _check_expected(
    where: str, stream: FapStream, expected_frames: int | None, expected_fps: float | None
) -> None:
    if expected_frames is not None and stream.n_frames != expected_frames:
        raise VisproError(f"{where}: has {stream.n_frames} frames, expected {expected_frames}")
    if expected_fps is not None and abs(stream.fps - expected_fps) > 1e-3 * expected_fps:
        raise VisproError(f"{where}: is at {stream.fps:g} fps, expected {expected_fps:g}")


def parse_fap(text: str, *, where: str = "<fap>") -> FapStream:
    """Parse .fap text; errors name ``where`` and the line number (from 1)."""
    lines = [(n, line.strip()) for n, line in enumerate(text.split("\n"), start=1)]
    lines = [(n, s) for n, s in lines if not s.startswith("#")]
    while lines and not lines[-1][1]:
        lines.pop()
    if not lines:
        raise VisproError(f"{where}: empty FAP file")
    n, header = lines[0]
    fields = header.split()
    if len(fields) != 4 or fields[0] != FAP_VERSION:
        raise VisproError(
            f"{where}: line {n}: header must be "
            f"'{FAP_VERSION} NAME FPS NFRAMES', got {header[:60]!r}"
        )
    try:
        fps = float(fields[2])
    except ValueError:
        fps = float("nan")
    if not (math.isfinite(fps) and fps > 0):
        raise VisproError(f"{where}: line {n}: frame rate {fields[2]!r} is not a positive number")
    if not _INT.match(fields[3]) or int(fields[3]) < 0:
        raise VisproError(
            f"{where}: line {n}: frame count {fields[3]!r} is not a non-negative integer"
        )
    n_frames = int(fields[3])
    body = lines[1:]
    if len(body) != 2 * n_frames:
        raise VisproError(
            f"{where}: the header announces {n_frames} frames "
            f"({2 * n_frames} lines after it) but the file has {len(body)}"
        )
    values = np.zeros((n_frames, N_FAPS))
    union = np.zeros(N_FAPS, dtype=bool)
    held = np.zeros(N_FAPS)
    for i in range(n_frames):
        (mn, mask_text), (vn, value_text) = body[2 * i], body[2 * i + 1]
        flags = mask_text.split()
        if len(flags) != N_FAPS or any(f not in ("0", "1") for f in flags):
            raise VisproError(
                f"{where}: line {mn}: mask of frame {i} must be {N_FAPS} flags "
                f"0/1, got {len(flags)} token(s)"
            )
        mask = np.array([f == "1" for f in flags])
        tokens = value_text.split()
        if not tokens or not _INT.match(tokens[0]):
            raise VisproError(f"{where}: line {vn}: expected frame index {i} first")
        if int(tokens[0]) != i:
            raise VisproError(
                f"{where}: line {vn}: frame index {tokens[0]} out of sequence, expected {i}"
            )
        if len(tokens) - 1 != int(mask.sum()):
            raise VisproError(
                f"{where}: line {vn}: frame {i} has {len(tokens) - 1} value(s) "
                f"but its mask flags {int(mask.sum())}"
            )
        for tok in tokens[1:]:
            if not _INT.match(tok):
                raise VisproError(f"{where}: line {vn}: FAP value {tok!r} is not an integer")
        held[mask] = [int(t) for t in tokens[1:]]
        values[i] = held
        union |= mask
    name = fields[1]
    return FapStream(values * union, union, fps, name)


def read_fap(
    path: str | os.PathLike[str],
    *,
    expected_frames: int | None = None,
    expected_fps: float | None = None,
) -> FapStream:
    """Read an MPEG-4 .fap text file.

    Parameters
    ----------
    path : path-like
    expected_frames, expected_fps : optional
        Raise :class:`VisproError` when the file's frame count / rate differ (an uploaded
        stream must match the capture it replaces).

    Returns
    -------
    FapStream
    """
    stream = parse_fap(_read_text(path), where=str(path))
    _check_expected(str(path), stream, expected_frames, expected_fps)
    return stream


# --- .csv ---------------------------------------------------------------------------------


def format_fap_csv(stream: FapStream) -> str:
    """The CSV text of a stream: ``frame,time_s,fapN...`` (masked FAPs, ascending)."""
    _format_fps(stream.fps)
    values = _finite_values(stream)
    numbers = np.flatnonzero(stream.mask) + 1
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["frame", "time_s", *(f"fap{k}" for k in numbers)])
    for i in range(stream.n_frames):
        writer.writerow([i, f"{i / stream.fps:.6f}", *(repr(float(v)) for v in values[i])])
    return buf.getvalue()


def write_fap_csv(path: str | os.PathLike[str], stream: FapStream) -> None:
    """Write ``stream`` as CSV, atomically."""
    write_text_atomic(path, format_fap_csv(stream))


def parse_fap_csv(
    text: str, *, where: str = "<csv>", name: str = "vispro", fps: float | None = None
) -> FapStream:
    """Parse FAP CSV text. ``fps`` defaults to the rate implied by the ``time_s`` column."""
    rows = list(csv.reader(io.StringIO(text)))
    while rows and not any(cell.strip() for cell in rows[-1]):
        rows.pop()
    if not rows:
        raise VisproError(f"{where}: empty FAP CSV file")
    header = [h.strip() for h in rows[0]]
    if header[:2] != ["frame", "time_s"]:
        raise VisproError(
            f"{where}: line 1: header must start with 'frame,time_s', got {','.join(header[:2])!r}"
        )
    try:
        numbers = [fap_number(h) for h in header[2:]]
    except KeyError as exc:
        raise VisproError(f"{where}: line 1: {exc.args[0]}") from None
    if len(set(numbers)) != len(numbers):
        raise VisproError(f"{where}: line 1: a FAP column appears twice")
    body = rows[1:]
    values = np.zeros((len(body), N_FAPS))
    times = np.zeros(len(body))
    cols = np.array(numbers, dtype=int) - 1
    for i, row in enumerate(body):
        line = i + 2
        if len(row) != len(header):
            raise VisproError(f"{where}: line {line}: {len(row)} fields, expected {len(header)}")
        if not _INT.match(row[0].strip()) or int(row[0]) != i:
            raise VisproError(
                f"{where}: line {line}: frame {row[0]!r} out of sequence, expected {i}"
            )
        try:
            numbers_row = [float(c) for c in row[1:]]
        except ValueError:
            raise VisproError(f"{where}: line {line}: a value is not a number") from None
        if not all(math.isfinite(v) for v in numbers_row):
            raise VisproError(f"{where}: line {line}: a value is not finite")
        times[i] = numbers_row[0]
        values[i, cols] = numbers_row[1:]
    if fps is None:
        if len(body) < 2 or times[-1] <= times[0]:
            raise VisproError(
                f"{where}: cannot infer the frame rate from time_s "
                "(fewer than two frames); give fps"
            )
        step = float(np.median(np.diff(times)))  # robust to one bad time stamp
        if not step > 0:
            raise VisproError(f"{where}: time_s does not increase")
        fps = round(1.0 / step, 3)
    expected = np.arange(len(body)) / fps
    off = np.abs(times - expected) > 0.5 / fps
    if off.any():
        i = int(np.argmax(off))
        raise VisproError(
            f"{where}: line {i + 2}: time_s {times[i]:g} is not frame {i} at {fps:g} fps"
        )
    mask = np.zeros(N_FAPS, dtype=bool)
    mask[cols] = True
    return FapStream(values, mask, float(fps), name)


def read_fap_csv(
    path: str | os.PathLike[str],
    *,
    fps: float | None = None,
    expected_frames: int | None = None,
    expected_fps: float | None = None,
) -> FapStream:
    """Read a FAP CSV file; the stream is named after the file's stem."""
    p = Path(path)
    name = re.sub(r"\s+", "_", p.stem) or "vispro"
    stream = parse_fap_csv(_read_text(p), where=str(p), name=name, fps=fps)
    _check_expected(str(p), stream, expected_frames, expected_fps)
    return stream


# --- by extension -------------------------------------------------------------------------


def _extension(path: str | os.PathLike[str]) -> str:
    ext = Path(path).suffix.lower()
    if ext not in FAP_EXTENSIONS:
        raise VisproError(
            f"{path}: unknown FAP file type {ext or '(none)'!r}; use {' or '.join(FAP_EXTENSIONS)}"
        )
    return ext


def read_fap_any(
    path: str | os.PathLike[str],
    *,
    expected_frames: int | None = None,
    expected_fps: float | None = None,
) -> FapStream:
    """Read a .fap or .csv FAP file, chosen by the extension."""
    reader = read_fap if _extension(path) == ".fap" else read_fap_csv
    return reader(path, expected_frames=expected_frames, expected_fps=expected_fps)


def write_fap_any(path: str | os.PathLike[str], stream: FapStream) -> None:
    """Write a .fap or .csv FAP file, chosen by the extension."""
    writer = write_fap if _extension(path) == ".fap" else write_fap_csv
    writer(path, stream)
