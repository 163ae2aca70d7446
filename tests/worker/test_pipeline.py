"""The capture pipeline end to end on a short synthetic capture, and the `vispro faps` CLI."""

import json
import wave

import cv2
import numpy as np
import pytest
from scipy.stats import pearsonr, spearmanr

from backend.cli import main
from worker.capture import load_audio, write_wav
from worker.errors import VisproError
from worker.fap import read_fap, read_fap_csv
from worker.pipeline import OUTPUT_FILES, process_capture, write_capture_outputs
from worker.synth import render_capture
from worker.tracking import read_tracks_csv
from worker.tracking.artificial import draw_spots, neutral_layout

SECONDS = 10.0


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    return render_capture(tmp_path_factory.mktemp("cap"), seconds=SECONDS, seed=3)


@pytest.fixture(scope="module")
def result(capture):
    return process_capture(capture.video_path, capture.audio_path)


def test_pipeline_tracks_the_truth(capture, result):
    assert result.faps.n_frames == int(SECONDS * 30) and result.sr == 16000
    assert len(result.audio) == pytest.approx(SECONDS * 16000, abs=160)
    r = {k: pearsonr(result.faps.fap(k), capture.faps[k])[0] for k in (50, 5, 31, 33, 6)}
    rho = {k: spearmanr(result.faps.fap(k), capture.faps[k])[0] for k in (48, 49)}
    assert r[50] > 0.97 and r[5] > 0.97  # positive: MPEG-4 signs on both sides
    assert r[31] > 0.9 and r[33] > 0.9
    assert r[6] > 0.9
    assert rho[48] > 0.9 and rho[49] > 0.85
    assert result.quality["fap"]["method"] == "vispro"
    assert result.quality["tracking"]["frames"] == int(SECONDS * 30)


def test_write_capture_outputs(result, tmp_path):
    paths = write_capture_outputs(result, tmp_path / "out")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(OUTPUT_FILES)
    fap = read_fap(paths["faps.fap"], expected_frames=result.faps.n_frames, expected_fps=30.0)
    np.testing.assert_array_equal(fap.values, np.rint(result.faps.values) * result.faps.mask)
    np.testing.assert_array_equal(read_fap_csv(paths["faps.csv"]).values, result.faps.values)
    assert read_tracks_csv(paths["tracks.csv"]).n_frames == result.faps.n_frames
    assert json.loads(paths["quality.json"].read_text())["audio"]["sr"] == 16000


def test_cli_writes_fap_and_tracks(capture, tmp_path, capsys):
    out, tracks = tmp_path / "take.fap", tmp_path / "tracks.csv"
    code = main(
        [
            "faps",
            str(capture.video_path),
            "--audio",
            str(capture.audio_path),
            "--out",
            str(out),
            "--tracks",
            str(tracks),
            "--fap-method",
            "thesis",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "markers seen per frame" in text and "method thesis" in text
    assert read_fap(out).n_frames == int(SECONDS * 30)
    assert tracks.is_file()


# --- bad input: exit code 2, one line, no output file -----------------------------------------


def _write_video(path, frames):
    writer = cv2.VideoWriter(
        str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30.0, (640, 480), isColor=False
    )
    for f in frames:
        writer.write(f)
    writer.release()


@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory, capture):
    d = tmp_path_factory.mktemp("bad")
    rng = np.random.default_rng(0)
    black = [np.full((480, 640), 10, np.uint8)] * 90
    _write_video(d / "black.mkv", black)
    layout = neutral_layout(rng=rng)
    missing = np.delete(layout, 12, axis=0)  # 16 markers
    spots = draw_spots((480, 640), missing)
    _write_video(d / "sixteen.mkv", [np.clip(spots, 0, 255).astype(np.uint8)] * 90)
    data = capture.video_path.read_bytes()
    (d / "truncated.mkv").write_bytes(data[: len(data) // 3])
    (d / "garbage.mkv").write_bytes(rng.integers(0, 255, 5000, dtype=np.uint8).tobytes())
    speech = load_audio(capture.audio_path)
    write_wav(d / "silent.wav", np.zeros(len(speech), np.float32), 16000)
    write_wav(d / "short.wav", speech[:16000], 16000)
    with wave.open(str(d / "empty.wav"), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(16000)
    write_wav(d / "speech.wav", speech, 16000)
    return d


@pytest.mark.parametrize(
    ("video", "audio", "out", "match"),
    [
        ("nope.mkv", "speech.wav", "o.fap", "does not exist"),
        ("GOOD", "speech.wav", "o.txt", "unknown FAP file type"),
        ("GOOD", "nope.wav", "o.fap", "does not exist"),
        ("GOOD", "empty.wav", "o.fap", ""),
        ("GOOD", "silent.wav", "o.fap", ""),
        ("GOOD", "short.wav", "o.csv", "lasts"),
        ("GOOD", None, "o.fap", "no audio track"),
        ("truncated.mkv", "speech.wav", "o.fap", ""),
        ("garbage.mkv", "speech.wav", "o.fap", ""),
        ("black.mkv", "speech.wav", "o.fap", ""),
        ("sixteen.mkv", "speech.wav", "o.fap", ""),
    ],
)
def test_cli_bad_input_exits_2_without_output(
    bad_inputs, capture, tmp_path, capsys, video, audio, out, match
):
    video_path = capture.video_path if video == "GOOD" else bad_inputs / video
    argv = ["faps", str(video_path), "--out", str(tmp_path / out)]
    if audio:
        argv += ["--audio", str(bad_inputs / audio)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("vispro faps: error:") and "\n" not in err
    assert match in err
    assert list(tmp_path.iterdir()) == []


def test_process_capture_refuses_unknown_fap_method(capture):
    with pytest.raises(VisproError, match="unknown FAP method"):
        process_capture(capture.video_path, capture.audio_path, fap_method="magic")
