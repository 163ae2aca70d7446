"""Tracks CSV: exact round trip, LF endings, atomic writing, validation naming the line."""

import numpy as np
import pytest

from worker.errors import VisproError
from worker.markers import MARKER_IDS
from worker.tracking import Tracks, read_tracks_csv, write_tracks_csv
from worker.tracking.io import HEADER


def _tracks(n=5, seed=0):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0, 640, size=(n, 17, 2))
    seen = rng.random((n, 17)) > 0.2
    return Tracks(positions=pos, seen=seen, fps=30.0)


def test_round_trip_is_exact(tmp_path):
    t = _tracks()
    path = tmp_path / "tracks.csv"
    write_tracks_csv(path, t)
    raw = path.read_bytes()
    assert b"\r" not in raw
    lines = raw.decode().splitlines()
    assert lines[0] == ",".join(HEADER)
    assert len(lines) == 1 + 5 * 17
    assert lines[1].startswith(f"0,0.000000,{MARKER_IDS[0]},")
    back = read_tracks_csv(path)
    np.testing.assert_array_equal(back.positions, np.round(t.positions, 4))
    np.testing.assert_array_equal(back.seen, t.seen)
    assert back.fps == 30.0
    assert back.quality.frames == 5 and back.quality.swaps_detected is None
    again = tmp_path / "again.csv"
    write_tracks_csv(again, back)
    assert again.read_bytes() == raw


def test_fps_is_read_from_the_times(tmp_path):
    t = _tracks(n=40)
    t.fps = 25.0
    write_tracks_csv(tmp_path / "t.csv", t)
    assert read_tracks_csv(tmp_path / "t.csv").fps == 25.0


def test_failed_write_leaves_no_file(tmp_path):
    t = _tracks()
    t.positions[2, 3, 0] = np.nan
    path = tmp_path / "tracks.csv"
    with pytest.raises(VisproError, match="frame 2, marker " + MARKER_IDS[3]):
        write_tracks_csv(path, t)
    assert list(tmp_path.iterdir()) == []


def _write_lines(tmp_path, lines):
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(lines) + "\n")
    return p


def _good_lines():
    rows = [",".join(HEADER)]
    for name in MARKER_IDS:
        rows.append(f"0,0.000000,{name},1.0000,2.0000,1")
    return rows


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda r: [r[0].replace(",seen", "")] + [x.rsplit(",", 1)[0] for x in r[1:]],
            "line 1: missing column.* seen",
        ),
        (
            lambda r: r[:3] + [r[3].replace("frame_bottom_left", "ear_left")] + r[4:],
            "line 4: unknown marker 'ear_left'",
        ),
        (lambda r: r[:5] + [r[5].replace("1.0000", "abc")] + r[6:], "line 6: non-numeric"),
        (lambda r: r[:5] + [r[5].replace("2.0000", "nan")] + r[6:], "line 6: non-finite"),
        (lambda r: r[:2] + [r[2][:-1] + "7"] + r[3:], "line 3: seen must be 0 or 1"),
        (lambda r: r[:2] + [r[2] + ",9"] + r[3:], "line 3: 7 fields, expected 6"),
        (lambda r: r[:-1], "16 rows is not a whole number"),
        (lambda r: r[:2] + [r[1]] + r[3:], "line 3: marker frame_top_left given twice"),
        (lambda r: r[:1], "no rows"),
    ],
)
def test_validation_names_the_line(tmp_path, edit, message):
    p = _write_lines(tmp_path, edit(_good_lines()))
    with pytest.raises(VisproError, match=message):
        read_tracks_csv(p)


def test_good_minimal_file_and_missing_file(tmp_path):
    t = read_tracks_csv(_write_lines(tmp_path, _good_lines()))
    assert t.positions.shape == (1, 17, 2) and t.seen.all() and t.fps == 30.0
    with pytest.raises(VisproError, match="not found"):
        read_tracks_csv(tmp_path / "none.csv")
