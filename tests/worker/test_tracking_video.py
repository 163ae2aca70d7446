"""End to end on a synthetic capture (worker.synth) and the `vispro track` command."""

import json
from fractions import Fraction

import av
import numpy as np
import pytest

from backend.cli import main
from worker.markers import MARKER_IDS
from worker.synth import load_truth, render_capture
from worker.tracking import read_tracks_csv, track_video


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    return render_capture(tmp_path_factory.mktemp("cap"), seconds=6.0, seed=3)


@pytest.mark.parametrize(("method", "max_rms_px"), [("fast", 0.1), ("thesis", 0.25)])
def test_synthetic_capture_is_tracked(capture, method, max_rms_px):
    truth = load_truth(capture.truth_path)
    calls = []
    tracks = track_video(
        capture.video_path, method=method, progress=lambda d, t: calls.append((d, t))
    )
    assert tracks.positions.shape == truth.positions.shape
    err = np.linalg.norm(tracks.positions - truth.positions, axis=2)
    assert np.sqrt(np.mean(err[tracks.seen] ** 2)) < max_rms_px
    assert err[tracks.seen].max() < 1.0  # every seen marker carries its own label
    assert not (tracks.seen & ~truth.visible).any()  # an occluded marker is never "seen"
    assert calls[-1] == (180, 180)


def _write_video(path, frames):
    with av.open(str(path), "w") as out:
        stream = out.add_stream("ffv1", rate=30)
        stream.width, stream.height = frames[0].shape[1], frames[0].shape[0]
        stream.pix_fmt = "gray"
        stream.codec_context.time_base = Fraction(1, 30)
        for i, f in enumerate(frames):
            vf = av.VideoFrame.from_ndarray(f, format="gray")
            vf.pts = i
            vf.time_base = Fraction(1, 30)
            out.mux(stream.encode(vf))
        out.mux(stream.encode())


def test_cli_writes_tracks_and_quality(capture, tmp_path, capsys):
    out = tmp_path / "tracks.csv"
    qual = tmp_path / "quality.json"
    code = main(["track", str(capture.video_path), "--out", str(out), "--quality", str(qual)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "markers seen per frame" in printed and "spurious blobs rejected" in printed
    tracks = read_tracks_csv(out)
    assert tracks.positions.shape == (180, 17, 2)
    report = json.loads(qual.read_text())
    assert report["frames"] == 180 and report["method"] == "fast"
    assert list(report["markers"]) == list(MARKER_IDS)


def test_cli_missing_video(tmp_path, capsys):
    out = tmp_path / "tracks.csv"
    code = main(["track", str(tmp_path / "nope.mkv"), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "nope.mkv: no such file" in err
    assert not out.exists()


def test_cli_video_without_markers(tmp_path, capsys):
    video = tmp_path / "dark.mkv"
    _write_video(video, [np.full((120, 160), 8, np.uint8) for _ in range(40)])
    out = tmp_path / "tracks.csv"
    code = main(["track", str(video), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "no marker blobs found" in err
    assert list(tmp_path.iterdir()) == [video]
