"""Capture input: the frame grid, the codec matrix, damaged files, audio in and out."""

from __future__ import annotations

import wave
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
import pytest

from worker.capture import (
    check_audio_duration,
    grid_slot_count,
    iter_grid_frames,
    load_audio,
    probe_video,
    write_wav,
)
from worker.errors import VisproError

NTSC = Fraction(30000, 1001)


def write_video(
    path: Path,
    frames,
    *,
    codec: str,
    pix_fmt: str,
    pts=None,
    time_base=Fraction(1, 30),
    rate=Fraction(30),
    fmt=None,
    audio=None,
) -> None:
    """Encode ``frames`` (grey HxW or RGB HxWx3 uint8) with explicit timestamps."""
    c = av.open(str(path), "w", format=fmt)
    s = c.add_stream(codec, rate=rate)
    s.width, s.height, s.pix_fmt = frames[0].shape[1], frames[0].shape[0], pix_fmt
    s.codec_context.time_base = time_base
    a = None
    if audio is not None:
        a = c.add_stream("pcm_s16le", rate=audio[1], layout="mono")
    for k, img in enumerate(frames):
        f = av.VideoFrame.from_ndarray(img, format="gray" if img.ndim == 2 else "rgb24")
        if f.format.name != pix_fmt:
            f = f.reformat(format=pix_fmt)
        f.pts = k if pts is None else pts[k]
        f.time_base = time_base
        for p in s.encode(f):
            c.mux(p)
    for p in s.encode():
        c.mux(p)
    if a is not None:
        x, sr = audio
        af = av.AudioFrame.from_ndarray(
            (x * 32767).astype(np.int16)[None, :], format="s16", layout="mono"
        )
        af.sample_rate, af.pts, af.time_base = sr, 0, Fraction(1, sr)
        for p in a.encode(af):
            c.mux(p)
        for p in a.encode():
            c.mux(p)
    c.close()


def numbered_frame(k: int, *, w: int = 64, h: int = 48) -> np.ndarray:
    """A grey frame carrying the number k (left half k % 256, right half k // 256)."""
    img = np.empty((h, w), np.uint8)
    img[:, : w // 2] = k % 256
    img[:, w // 2 :] = k // 256
    return img


def read_number(img: np.ndarray) -> int:
    return int(img[0, 0]) + 256 * int(img[0, -1])


# ---------------------------------------------------------------------------------------
# The grid rule

N_SOURCE = 620
DROPPED = {100, 101, 102, 400}


def _expected_slots(times_num: list[int], den: int, *, period_num: int) -> list[int]:
    """Grid rule in exact integers: times t_k = num_k / den s, source period period_num/den.

    slot i gets the last k with t_k <= i/30 + T/2, i.e. 60 num_k <= 2 den i + 30 period_num;
    slots exist while i/30 < t_last + T/2.
    """
    slots, k = [], 0
    i = 0
    while 2 * den * i < 60 * times_num[-1] + 30 * period_num:
        while k + 1 < len(times_num) and 60 * times_num[k + 1] <= 2 * den * i + 30 * period_num:
            k += 1
        slots.append(k)
        i += 1
    return slots


@pytest.fixture(scope="module")
def ntsc_videos(tmp_path_factory):
    """A 29.97 fps capture with dropped frames (pts gaps) in MOV (exact) and MKV (ms)."""
    d = tmp_path_factory.mktemp("ntsc")
    kept = [k for k in range(N_SOURCE) if k not in DROPPED]
    frames = [numbered_frame(k) for k in kept]
    mov, mkv = d / "ntsc.mov", d / "ntsc.mkv"
    tb = Fraction(1001, 30000)
    write_video(mov, frames, codec="png", pix_fmt="gray", pts=kept, time_base=tb, rate=NTSC)
    write_video(mkv, frames, codec="ffv1", pix_fmt="gray", pts=kept, time_base=tb, rate=NTSC)
    return {"mov": mov, "mkv": mkv, "kept": kept}


def test_grid_of_a_2997_fps_capture_with_drops_exact_timestamps(ntsc_videos):
    got = [read_number(f) for _, f in iter_grid_frames(ntsc_videos["mov"])]
    kept = ntsc_videos["kept"]
    # MOV keeps pts in 1/30000 s: t_k = 1001 k / 30000, T = 1001 / 30000.
    expected = [kept[j] for j in _expected_slots([1001 * k for k in kept], 30000, period_num=1001)]
    assert len(got) == 621  # 619 * 1001/30000 s + T/2 = 20.67 s -> slots 0..620
    assert got == expected
    # The three-frame gap repeats frame 99; frame 103 lands in its own slot.
    assert got[98:105] == [98, 99, 99, 99, 99, 103, 104]
    # 29.97 fps drifts by one slot per 1001 frames: slot 501 repeats frame 500.
    assert got[499:503] == [499, 500, 500, 501]
    assert got[399:402] == [399, 399, 401]
    assert got[-2:] == [618, 619]
    info = probe_video(ntsc_videos["mov"])
    assert info.n_frames == 621 and info.n_source_frames == 616
    assert info.source_fps == pytest.approx(29.97003, abs=1e-5)
    assert info.duration_s == pytest.approx(621 / 30)


def test_grid_of_a_2997_fps_capture_with_drops_in_mkv(ntsc_videos):
    """MKV rounds timestamps to milliseconds; the rule applies to the stored times."""
    kept = ntsc_videos["kept"]
    ms = [(2 * 1001 * k + 30) // 60 for k in kept]  # round(1001 k / 30) ms, halves up
    got = [read_number(f) for _, f in iter_grid_frames(ntsc_videos["mkv"])]
    exact, k = [], 0
    for i in range(621):
        while k + 1 < len(ms) and Fraction(ms[k + 1], 1000) <= Fraction(i, 30) + 1 / (2 * NTSC):
            k += 1
        exact.append(kept[k])
    assert got == exact
    assert len(got) == 621 == probe_video(ntsc_videos["mkv"]).n_frames
    mov = [read_number(f) for _, f in iter_grid_frames(ntsc_videos["mov"])]
    # Only near-ties move, around the drift slot 500 where t_k and i/30 + T/2 nearly meet:
    # frame 498 (16.61660 s) is stored as 16.617 s, past slot 498's limit 16.61668 s.
    assert [i for i in range(621) if got[i] != mov[i]] == [495, 498, 502, 503, 505, 508, 511, 514]
    assert (got[498], mov[498]) == (497, 498)
    assert got[98:105] == [98, 99, 99, 99, 99, 103, 104]


def test_grid_slot_count_follows_the_half_period_rule():
    # 30 fps source, 300 frames: exactly 300 slots.
    assert (
        grid_slot_count(last_time_s=Fraction(299, 30), source_period_s=Fraction(1, 30), fps=30)
        == 300
    )
    # 25 fps source of 100 frames (4 s) on a 30 fps grid: i/30 < 99/25 + 1/50 -> 119.4 -> 120
    assert (
        grid_slot_count(last_time_s=Fraction(99, 25), source_period_s=Fraction(1, 25), fps=30)
        == 120
    )
    assert grid_slot_count(last_time_s=0, source_period_s=Fraction(1, 30), fps=30) == 1


def test_a_25_fps_source_lands_by_time(tmp_path):
    frames = [numbered_frame(k) for k in range(50)]
    p = tmp_path / "pal.mkv"
    write_video(
        p, frames, codec="ffv1", pix_fmt="gray", time_base=Fraction(1, 25), rate=Fraction(25)
    )
    got = [read_number(f) for _, f in iter_grid_frames(p)]
    # slot i -> last k with k/25 <= i/30 + 1/50, i.e. k <= (5 i + 3) / 6
    assert got == [(5 * i + 3) // 6 for i in range(60)]


def test_frames_are_streamed_not_loaded(ntsc_videos):
    it = iter_grid_frames(ntsc_videos["mkv"])
    i, first = next(it)
    assert i == 0 and first.dtype == np.uint8 and first.shape == (48, 64)
    it.close()  # closing early releases the file


# ---------------------------------------------------------------------------------------
# Codec matrix


def _pattern(k: int, *, colour: bool) -> np.ndarray:
    """160x120 test frame: dark, a gradient, and a bright 9x9 square that moves with k."""
    h, w = 120, 160
    yy, xx = np.mgrid[0:h, 0:w]
    grey = (20 + 0.3 * xx + 0.2 * yy).astype(np.float64)
    x0, y0 = 10 + 6 * k, 20 + 3 * k
    grey[y0 : y0 + 9, x0 : x0 + 9] = 230
    if not colour:
        return np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    rgb = np.stack([grey, grey * 0.8 + 20 * np.sin(xx / 9.0), grey * 0.6 + 30], axis=-1)
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def _luma(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.array([0.299, 0.587, 0.114])  # BT.601, full range


MATRIX = [  # container, extension, codec, pixel format (grey input, colour input), lossless
    ("matroska", "mkv", "ffv1", ("gray", "bgr0"), True),
    ("mov", "mov", "png", ("gray", "rgb24"), True),
    ("mp4", "mp4", "libx264", ("yuv420p", "yuv420p"), False),
    ("avi", "avi", "mpeg4", ("yuv420p", "yuv420p"), False),
    ("avi", "avi", "mjpeg", ("yuvj420p", "yuvj420p"), False),
]


@pytest.mark.parametrize("colour", [False, True], ids=["grey", "colour"])
@pytest.mark.parametrize("fmt,ext,codec,pix,lossless", MATRIX, ids=[m[2] for m in MATRIX])
def test_codec_matrix_reads_back(tmp_path, fmt, ext, codec, pix, lossless, colour):
    if codec not in av.codecs_available:
        pytest.skip(f"{codec} encoder not in this PyAV build")
    frames = [_pattern(k, colour=colour) for k in range(20)]
    p = tmp_path / f"clip.{ext}"
    write_video(p, frames, codec=codec, pix_fmt=pix[int(colour)], fmt=fmt)
    info = probe_video(p)
    assert (info.width, info.height, info.n_frames) == (160, 120, 20)
    got = list(iter_grid_frames(p))
    assert [i for i, _ in got] == list(range(20))
    for k, (_, img) in enumerate(got):
        assert img.shape == (120, 160) and img.dtype == np.uint8
        want = _luma(frames[k].astype(float)) if colour else frames[k].astype(float)
        err = np.abs(img.astype(float) - want)
        if lossless and not colour:
            assert err.max() == 0
        elif lossless:
            assert err.max() <= 1.0  # RGB -> grey rounding
        else:
            assert err.mean() < 2.5, f"frame {k}: mean error {err.mean():.2f}"
        # The bright square is where it was drawn, whatever the codec.
        cx, cy = 14 + 6 * k, 24 + 3 * k
        win = img[cy - 9 : cy + 10, cx - 9 : cx + 10].astype(float)
        ys, xs = np.nonzero(win > 0.5 * (win.max() + np.median(win)))
        tol = 0.01 if lossless else 0.6  # lossy codecs soften the square's edges
        assert (xs.mean() - 9, ys.mean() - 9) == pytest.approx((0, 0), abs=tol)


# ---------------------------------------------------------------------------------------
# Damaged and wrong inputs


@pytest.fixture(scope="module")
def noisy_mkv(tmp_path_factory):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (48, 64), dtype=np.uint8) for _ in range(60)]
    p = tmp_path_factory.mktemp("damaged") / "video.mkv"
    write_video(p, frames, codec="ffv1", pix_fmt="gray")
    return p


def test_truncated_video_names_the_frame(noisy_mkv, tmp_path):
    cut = tmp_path / "video.mkv"
    data = noisy_mkv.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(
        VisproError,
        match=r"video\.mkv is truncated or corrupt at frame "
        r"\d+ \(\d+\.\d\d s\); re-export it",
    ):
        probe_video(cut)
    seen = []
    with pytest.raises(VisproError, match="truncated or corrupt at frame") as err:
        for i, _ in iter_grid_frames(cut):
            seen.append(i)
    frame_no = int(str(err.value).split("at frame ")[1].split()[0])
    assert 20 <= frame_no <= 35 and len(seen) >= frame_no - 1  # about half of the 60 frames


def test_truncated_mp4_is_refused(tmp_path):
    frames = [_pattern(k, colour=False) for k in range(20)]
    p = tmp_path / "clip.mp4"
    write_video(p, frames, codec="libx264", pix_fmt="yuv420p")
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(VisproError, match="clip.mp4 is not a readable video file"):
        probe_video(p)


def test_random_bytes_are_not_a_video(tmp_path):
    p = tmp_path / "noise.mkv"
    p.write_bytes(np.random.default_rng(1).integers(0, 256, 50_000, dtype=np.uint8).tobytes())
    with pytest.raises(VisproError, match="noise.mkv is not a readable video file"):
        probe_video(p)
    with pytest.raises(VisproError, match="not a readable video file"):
        next(iter_grid_frames(p))


def test_wav_passed_as_video(tmp_path):
    p = tmp_path / "speech.wav"
    write_wav(p, 0.3 * np.sin(np.arange(8000) / 5.0), 16000)
    with pytest.raises(VisproError, match="speech.wav has no video stream"):
        probe_video(p)
    with pytest.raises(VisproError, match="has no video stream"):
        list(iter_grid_frames(p))


def test_missing_video_and_bad_fps(tmp_path):
    with pytest.raises(VisproError, match="does not exist"):
        probe_video(tmp_path / "nope.mkv")
    with pytest.raises(VisproError, match="is a directory"):
        probe_video(tmp_path)
    with pytest.raises(VisproError, match="frame rate"):
        probe_video(tmp_path / "nope.mkv", fps=0)


# ---------------------------------------------------------------------------------------
# Audio


def _sine(sr: int, seconds: float, freq: float, amp: float) -> np.ndarray:
    t = np.arange(int(round(sr * seconds))) / sr
    return amp * np.sin(2 * np.pi * freq * t)


def _peak_hz(x: np.ndarray, sr: int) -> float:
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    return float(np.argmax(spec) * sr / len(x))


def test_stereo_44k_wav_to_16k_mono(tmp_path):
    sr = 44100
    left, right = _sine(sr, 1.0, 440, 0.5), _sine(sr, 1.0, 440, 0.3)
    p = tmp_path / "stereo.wav"
    with wave.open(str(p), "wb") as w:
        w.setnchannels(2)
        w.setsampwidth(2)
        w.setframerate(sr)
        w.writeframes((np.stack([left, right], 1) * 32767).astype("<i2").tobytes())
    x = load_audio(p)
    assert x.dtype == np.float32 and x.ndim == 1
    assert abs(len(x) - 16000) <= 16
    mid = x[1000:15000]
    assert np.max(np.abs(mid)) == pytest.approx(0.4, abs=0.01)  # channel average
    assert _peak_hz(mid, 16000) == pytest.approx(440, abs=2)


def test_flac_and_a_videos_own_audio_track(tmp_path):
    sr = 48000
    x = _sine(sr, 0.8, 300, 0.25)
    flac = tmp_path / "speech.flac"
    c = av.open(str(flac), "w")
    s = c.add_stream("flac", rate=sr, layout="mono")
    f = av.AudioFrame.from_ndarray(
        (x * 32767).astype(np.int16)[None, :], format="s16", layout="mono"
    )
    f.sample_rate, f.pts = sr, 0
    for pk in s.encode(f):
        c.mux(pk)
    for pk in s.encode():
        c.mux(pk)
    c.close()
    y = load_audio(flac)
    assert abs(len(y) - 12800) <= 16
    assert np.max(np.abs(y[500:-500])) == pytest.approx(0.25, abs=0.01)
    assert _peak_hz(y[500:-500], 16000) == pytest.approx(300, abs=2)

    frames = [_pattern(k, colour=False) for k in range(24)]
    mkv = tmp_path / "capture.mkv"
    write_video(
        mkv, frames, codec="ffv1", pix_fmt="gray", audio=(_sine(16000, 0.8, 500, 0.2), 16000)
    )
    assert probe_video(mkv).has_audio
    z = load_audio(mkv)
    assert len(z) == 12800
    assert _peak_hz(z, 16000) == pytest.approx(500, abs=2)


def test_audio_errors(tmp_path):
    empty = tmp_path / "empty.wav"
    with wave.open(str(empty), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(16000)
    with pytest.raises(VisproError, match="empty"):
        load_audio(empty)
    silent = tmp_path / "silent.wav"
    write_wav(silent, np.zeros(16000), 16000)
    with pytest.raises(VisproError, match="silent"):
        load_audio(silent)
    junk = tmp_path / "junk.wav"
    junk.write_bytes(np.random.default_rng(2).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    with pytest.raises(VisproError, match="not a readable audio file"):
        load_audio(junk)
    with pytest.raises(VisproError, match="does not exist"):
        load_audio(tmp_path / "missing.flac")
    mute = tmp_path / "mute.mkv"
    write_video(mute, [_pattern(0, colour=False)] * 3, codec="ffv1", pix_fmt="gray")
    with pytest.raises(VisproError, match="has no audio track"):
        load_audio(mute)


def test_write_wav_round_trip_and_atomic(tmp_path):
    p = tmp_path / "out.wav"
    x = np.array([0.0, 0.5, -0.5, 1.0, -1.0, 2.0])
    write_wav(p, x, 16000)
    with wave.open(str(p)) as w:
        assert (w.getnchannels(), w.getsampwidth(), w.getframerate()) == (1, 2, 16000)
        pcm = np.frombuffer(w.readframes(w.getnframes()), "<i2")
    assert pcm.tolist() == [0, 16384, -16384, 32767, -32767, 32767]  # round(x * 32767), clip
    before = p.read_bytes()
    with pytest.raises(VisproError, match="NaN"):
        write_wav(p, np.array([0.1, np.nan]), 16000)
    assert p.read_bytes() == before
    assert sorted(q.name for q in tmp_path.iterdir()) == ["out.wav"]  # no temporary left


def test_audio_duration_check():
    check_audio_duration(audio_s=9.6, video_s=10.0)  # 0.4 s short: within 5 % of 10 s
    with pytest.raises(VisproError, match="lasts 9.40 s but the video 10.00 s"):
        check_audio_duration(audio_s=9.4, video_s=10.0)
    check_audio_duration(audio_s=59.1, video_s=60.0)  # 0.9 s short: within 1 s
    with pytest.raises(VisproError, match="at most 1.00 s shorter"):
        check_audio_duration(audio_s=58.9, video_s=60.0)
    check_audio_duration(audio_s=75.0, video_s=60.0)  # longer audio is fine
