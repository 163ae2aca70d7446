"""Rendering a whole synthetic capture: video.mkv, audio.wav and truth.csv with its truth.

The pieces: a subject and camera (geometry.py), speech (speech.py), the motion it drives
(motion.py), occlusions and reflections (artifacts.py), the frame drawing (render.py) and
the truth file (truth.py). Every random choice comes from its own child of
``numpy.random.SeedSequence(seed)``, so the same seed gives the same capture, and turning
the noise off leaves the motion and the truth positions unchanged.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import av
import numpy as np

from worker.capture.audio import DEFAULT_SR, write_wav
from worker.errors import VisproError
from worker.fileio import atomic_path, write_text_atomic
from worker.markers import MARKER_IDS, N_MARKERS
from worker.synth import artifacts, render
from worker.synth.geometry import (
    FRAME_MARKERS,
    Camera,
    Subject,
    head_rotation,
    make_camera,
    make_subject,
    pose_points,
)
from worker.synth.motion import FaceMotion, MotionSample, deform_layout
from worker.synth.speech import f0_contour, fitted_speech, loudness_envelope, tiled_speech
from worker.synth.truth import Truth, true_faps, write_truth_csv

MIN_SECONDS = 3.0  # the 2 s neutral pose plus at least one second of motion
NEUTRAL_S = 2.0  # markers.md: the first 2 seconds are the neutral pose
MARGIN_PX = 12.0  # every marker centre stays this far inside the image
EXPOSURE_FRACTION = 1.0 / 3.0  # shutter open a third of the frame period: slight blur
SUBFRAMES = 3  # blur = average of the spot at the start, middle and end of the exposure
NOISE_SIGMA = 2.5  # grey levels of additive sensor noise, a typical analogue CCD camera
# Marker spot sizes (standard deviation of the spot on the face, mm): 3-10 px across at
# 650 mm with f = 800 px; the frame's markers are larger discs.
FACE_SPOT_MM = 1.3
FRAME_SPOT_MM = 1.8
CHUNK_FRAMES = 64  # frames rendered per vectorised batch


@dataclass
class SynthCapture:
    """A rendered synthetic capture: its files and its ground truth.

    Attributes
    ----------
    out_dir, video_path, audio_path, truth_path, meta_path : Path
    fps : float
    width, height : int
    seed : int
    time_s : ndarray [shape=(n,)]
    positions : ndarray [shape=(n, 17, 2)]
        True projected marker centres (px), MARKER_IDS order.
    visible : ndarray [shape=(n, 17), dtype=bool]
    angles : ndarray [shape=(n, 3)]
        pitch, yaw, roll (rad).
    translation_mm : ndarray [shape=(n, 3)]
    opening_mm, stretch_mm, brow_mm : ndarray [shape=(n,)]
    faps : dict of int -> ndarray [shape=(n,)]
        The true FAPs (truth.TRUTH_FAPS).
    fapu_mm : dict of str -> float
        ENS0, MNS0, MW0, ES0 of the true 3D neutral geometry.
    subject : geometry.Subject
    camera : geometry.Camera
    """

    out_dir: Path
    video_path: Path
    audio_path: Path
    truth_path: Path
    meta_path: Path
    fps: float
    width: int
    height: int
    seed: int
    time_s: np.ndarray
    positions: np.ndarray
    visible: np.ndarray
    angles: np.ndarray
    translation_mm: np.ndarray
    opening_mm: np.ndarray
    stretch_mm: np.ndarray
    brow_mm: np.ndarray
    faps: dict[int, np.ndarray]
    fapu_mm: dict[str, float]
    subject: Subject
    camera: Camera
    meta: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def truth(self) -> Truth:
        return Truth(
            time_s=self.time_s,
            positions=self.positions,
            visible=self.visible,
            angles=self.angles,
            faps=self.faps,
        )


def _check_out_dir(out_dir: str | os.PathLike[str]) -> Path:
    p = Path(out_dir)
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=p, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise VisproError(
            f"cannot write to the output directory {p} ({exc.strerror}); choose a writable --out"
        ) from exc
    return p


def _check_args(*, seconds: float, seed: int, width: int, height: int, fps: float) -> None:
    if not (isinstance(seconds, int | float) and math.isfinite(seconds)):
        raise VisproError(f"--seconds must be a number, got {seconds!r}")
    if seconds < MIN_SECONDS:
        raise VisproError(
            f"--seconds must be at least {MIN_SECONDS:g} (a {NEUTRAL_S:g} s "
            f"neutral pose, then motion), got {seconds:g}"
        )
    if not (isinstance(seed, int | np.integer) and seed >= 0):
        raise VisproError(f"--seed must be a non-negative integer, got {seed!r}")
    if not (
        isinstance(width, int | np.integer)
        and isinstance(height, int | np.integer)
        and 160 <= width <= 4096
        and 120 <= height <= 4096
    ):
        raise VisproError(
            f"the image must be between 160x120 and 4096x4096 pixels, got {width}x{height}"
        )
    if not (isinstance(fps, int | float) and math.isfinite(fps) and 5 <= fps <= 240):
        raise VisproError(f"--fps must be between 5 and 240, got {fps!r}")


def _marker_world(subject: Subject, sample: MotionSample) -> np.ndarray:
    """World positions [shape=(n, 17, 3)] of the markers for a motion sample."""
    rot = head_rotation(sample.angles_rad[:, 0], sample.angles_rad[:, 1], sample.angles_rad[:, 2])
    return pose_points(
        deform_layout(subject.layout_mm, sample), rot, sample.translation_mm, subject.pivot_mm
    )


def _project_times(
    motion: FaceMotion, subject: Subject, camera: Camera, times_s: np.ndarray
) -> np.ndarray:
    """Marker pixels [shape=(n, 17, 2)] at ``times_s``, in blocks to bound the memory."""
    out = np.empty((len(times_s), N_MARKERS, 2))
    for lo in range(0, len(times_s), 8192):
        hi = min(len(times_s), lo + 8192)
        out[lo:hi] = camera.project(_marker_world(subject, motion.evaluate(times_s[lo:hi])))
    return out


def _inside(uv: np.ndarray, *, width: int, height: int) -> bool:
    return bool(
        np.all(
            (uv[..., 0] >= MARGIN_PX)
            & (uv[..., 0] <= width - 1 - MARGIN_PX)
            & (uv[..., 1] >= MARGIN_PX)
            & (uv[..., 1] <= height - 1 - MARGIN_PX)
        )
    )


def _open_encoder(path: Path, *, width: int, height: int, fps: float):
    rate = Fraction(fps).limit_denominator(100000)
    # bitexact: no random segment id or date in the header, so a seed gives the same bytes.
    container = av.open(str(path), mode="w", format="matroska", options={"fflags": "+bitexact"})
    # FFV1 version 3 in 4 slices, so that a reader can decode the slices in parallel.
    stream = container.add_stream("ffv1", rate=rate, options={"level": "3", "slices": "4"})
    stream.width, stream.height, stream.pix_fmt = width, height, "gray"
    # MKV keeps milliseconds: with both time bases set the stored pts are i * 1000 / fps
    # rounded to the millisecond (toolchain-notes), well inside half a frame.
    stream.codec_context.time_base = 1 / rate
    return container, stream, 1 / rate


@dataclass
class CapturePlan:
    """Everything about a capture except its pixels (what :func:`plan_capture` decides).

    Attributes
    ----------
    audio : ndarray [shape=(n_samples,), dtype=float32]
    sr : int
    fps : float
    times_s : ndarray [shape=(n,)]
    sample : MotionSample
        The motion at the frame times.
    positions : ndarray [shape=(n, 17, 2)]
        True marker centres (px) at the frame times.
    sub_positions : ndarray [shape=(n, SUBFRAMES, 17, 2)]
        Marker centres over each frame's exposure (motion blur).
    depth_mm : ndarray [shape=(n, 17)]
        Distance of each marker in front of the camera.
    visible : ndarray [shape=(n, 17), dtype=bool]
    glares : ndarray [shape=(m, 6)]
        artifacts.draw_glares rows.
    faps : dict of int -> ndarray [shape=(n,)]
    subject, camera, motion
    spot_rng : numpy.random.Generator
        Draws the markers' brightness when the frames are drawn.
    noise_rng : numpy.random.Generator or None
        Sensor noise (None: clean capture).
    """

    audio: np.ndarray
    sr: int
    fps: float
    times_s: np.ndarray
    sample: MotionSample
    positions: np.ndarray
    sub_positions: np.ndarray
    depth_mm: np.ndarray
    visible: np.ndarray
    glares: np.ndarray
    faps: dict[int, np.ndarray]
    subject: Subject
    camera: Camera
    motion: FaceMotion
    spot_rng: np.random.Generator
    noise_rng: np.random.Generator | None
    noise_sigma: float = NOISE_SIGMA

    @property
    def n_frames(self) -> int:
        return int(self.times_s.shape[0])


def plan_capture(
    *,
    seconds: float,
    seed: int,
    audio_path: str | os.PathLike[str] | None = None,
    width: int = 640,
    height: int = 480,
    fps: float = 30.0,
    noise: bool = True,
    noise_sigma: float = NOISE_SIGMA,
    sr: int = DEFAULT_SR,
) -> CapturePlan:
    """Decide a capture's speech, subject, camera, motion, occlusions and truth (no pixels).

    Parameters are those of :func:`render_capture`; this is its first half, cheap enough to
    run on many seeds.
    """
    _check_args(seconds=seconds, seed=seed, width=width, height=height, fps=fps)
    if not (isinstance(noise_sigma, int | float) and 0.0 <= noise_sigma <= 20.0):
        raise VisproError(f"the sensor noise must be 0-20 grey levels, got {noise_sigma!r}")
    if audio_path is not None and not Path(audio_path).is_file():
        raise VisproError(f"--audio {audio_path} does not exist; pass a WAV/FLAC file")
    n_frames = int(round(seconds * fps))
    n_samples = int(round(n_frames * sr / fps))
    duration = n_frames / fps
    seeds = np.random.SeedSequence(int(seed)).spawn(8)
    rng_subject, rng_camera, rng_speech, rng_motion, rng_occl, rng_glare, rng_noise, rng_spot = (
        np.random.default_rng(s) for s in seeds
    )

    if audio_path is None:
        audio = tiled_speech(rng_speech, n_samples=n_samples, sr=sr, neutral_s=NEUTRAL_S)
    else:
        audio = fitted_speech(audio_path, n_samples=n_samples, sr=sr)
    subject = make_subject(rng_subject)
    camera = make_camera(rng_camera, subject, width=int(width), height=int(height))
    motion = FaceMotion(
        rng_motion,
        envelope=loudness_envelope(audio, sr),
        f0=f0_contour(audio, sr),
        duration_s=duration,
        neutral_s=NEUTRAL_S,
    )

    times = np.arange(n_frames) / fps
    exposure = EXPOSURE_FRACTION / fps
    offsets = np.linspace(-exposure / 2, exposure / 2, SUBFRAMES)
    sub_times = (times[:, None] + offsets[None, :]).ravel()
    # Keep every marker inside the image: shrink the head motion (never the face's) until
    # the whole capture fits. The default ranges fit; this guards odd seeds and sizes.
    for _attempt in range(12):
        sample = motion.evaluate(times)
        world = _marker_world(subject, sample)
        positions = camera.project(world)
        sub_uv = _project_times(motion, subject, camera, sub_times).reshape(
            n_frames, SUBFRAMES, N_MARKERS, 2
        )
        if _inside(sub_uv, width=camera.width, height=camera.height):
            break
        motion.head_scale *= 0.85
    else:
        raise VisproError(
            f"a {width}x{height} image is too small for the face; use at least 320x240"
        )

    if noise:
        visible = artifacts.draw_occlusions(
            rng_occl, n_frames=n_frames, fps=fps, neutral_s=NEUTRAL_S
        )
        glares = artifacts.draw_glares(
            rng_glare,
            positions=positions,
            fps=fps,
            neutral_s=NEUTRAL_S,
            width=camera.width,
            height=camera.height,
        )
    else:
        visible = np.ones((n_frames, N_MARKERS), dtype=bool)
        glares = np.zeros((0, 6))
    faps = true_faps(
        opening_mm=sample.opening_mm,
        stretch_mm=sample.stretch_mm,
        brow_mm=sample.brow_mm,
        angles_rad=sample.angles_rad,
        fapu_mm=subject.fapu_mm(),
    )
    return CapturePlan(
        audio=audio,
        sr=sr,
        fps=float(fps),
        times_s=times,
        sample=sample,
        positions=positions,
        sub_positions=sub_uv,
        depth_mm=camera.position_mm[2] - world[..., 2],
        visible=visible,
        glares=glares,
        faps=faps,
        subject=subject,
        camera=camera,
        motion=motion,
        spot_rng=rng_spot,
        noise_rng=rng_noise if noise else None,
        noise_sigma=float(noise_sigma),
    )


def _encode_frames(
    plan: CapturePlan, path: Path, progress: Callable[[int, int], None] | None
) -> None:
    """Draw every frame of ``plan`` and stream it into an FFV1 MKV at ``path``."""
    camera, n_frames = plan.camera, plan.n_frames
    spot_mm = np.where([m in FRAME_MARKERS for m in MARKER_IDS], FRAME_SPOT_MM, FACE_SPOT_MM)
    sigma_px = camera.focal_px * spot_mm[None, :] / plan.depth_mm
    peaks = plan.spot_rng.uniform(232.0, 252.0, size=N_MARKERS)
    blur = np.abs(plan.sub_positions - plan.positions[:, None]).max()
    half_px = int(np.clip(np.ceil(3.5 * max(sigma_px.max(), 2.2) + blur), 4, 24))
    noise_bank = (
        render.NoiseBank(
            plan.noise_rng, height=camera.height, width=camera.width, sigma=plan.noise_sigma
        )
        if plan.noise_rng is not None
        else None
    )
    face = [i for i, m in enumerate(MARKER_IDS) if m not in FRAME_MARKERS]
    glares = plan.glares
    container, stream, tb = _open_encoder(
        path, width=camera.width, height=camera.height, fps=plan.fps
    )
    try:
        canvas = np.empty((camera.height, camera.width), dtype=np.float32)
        for c0 in range(0, n_frames, CHUNK_FRAMES):
            c1 = min(n_frames, c0 + CHUNK_FRAMES)
            m = c1 - c0
            flicker = plan.spot_rng.uniform(0.985, 1.0, m * N_MARKERS)
            origins, patches = render.blob_patches(
                plan.sub_positions[c0:c1]
                .transpose(0, 2, 1, 3)
                .reshape(m * N_MARKERS, SUBFRAMES, 2),
                sigma_px=sigma_px[c0:c1].ravel(),
                peak=np.tile(peaks, m) * flicker,
                half_px=half_px,
            )
            origins = origins.reshape(m, N_MARKERS, 2)
            patches = patches.reshape(m, N_MARKERS, *patches.shape[1:])
            for j in range(m):
                i = c0 + j
                fp = plan.positions[i, face]
                lo, hi = fp.min(axis=0), fp.max(axis=0)
                render.glow(
                    canvas,
                    centre_px=tuple((lo + hi) / 2),
                    radii_px=(max(0.6 * (hi[0] - lo[0]), 20.0), max(0.6 * (hi[1] - lo[1]), 20.0)),
                )
                if noise_bank is not None:
                    canvas += noise_bank.take()
                for k in np.flatnonzero(plan.visible[i]):
                    render.add_patch(canvas, origins[j, k], patches[j, k])
                for g in glares[(glares[:, 0] <= i) & (i < glares[:, 1])]:
                    go, gp = render.blob_patches(
                        g[None, None, 2:4], sigma_px=g[None, 4], peak=g[None, 5], half_px=8
                    )
                    render.add_patch(canvas, go[0], gp[0])
                frame = av.VideoFrame.from_ndarray(render.to_uint8(canvas), format="gray")
                frame.pts = i
                frame.time_base = tb
                for packet in stream.encode(frame):
                    container.mux(packet)
            if progress is not None:
                progress(c1, n_frames)
        for packet in stream.encode():
            container.mux(packet)
    finally:
        container.close()


def render_capture(
    out_dir: str | os.PathLike[str],
    *,
    seconds: float,
    seed: int,
    audio_path: str | os.PathLike[str] | None = None,
    width: int = 640,
    height: int = 480,
    fps: float = 30.0,
    noise: bool = True,
    noise_sigma: float = NOISE_SIGMA,
    sr: int = DEFAULT_SR,
    progress: Callable[[int, int], None] | None = None,
) -> SynthCapture:
    """Render a synthetic marker capture with its ground truth (docs/capture.md).

    Parameters
    ----------
    out_dir : path-like
        Directory for video.mkv (FFV1 grey), audio.wav (16-bit mono), truth.csv, synth.json.
    seconds : float
        Length (>= 3 s); the grid has ``round(seconds * fps)`` frames.
    seed : int
        Seeds everything: subject, camera, speech, motion, occlusions, reflections, noise.
    audio_path : path-like, optional
        Speech to use instead of the tiled ARCTIC sentence (resampled, cut or zero-padded).
    width, height : int
        Image size (px); the focal length scales with it.
    fps : float
        Frame rate of the video and the truth.
    noise : bool
        False renders a clean capture: no sensor noise, no reflections, no occlusions
        (the motion, the blur and the truth positions are the same as with noise).
    noise_sigma : float
        Standard deviation of the additive sensor noise in grey levels.
    sr : int
        Audio sampling rate (Hz).
    progress : callable(done_frames, total_frames), optional

    Returns
    -------
    SynthCapture
    """
    # Cheap checks first, so a bad --out fails before the planning work.
    _check_args(seconds=seconds, seed=seed, width=width, height=height, fps=fps)
    if audio_path is not None and not Path(audio_path).is_file():
        raise VisproError(f"--audio {audio_path} does not exist; pass a WAV/FLAC file")
    out = _check_out_dir(out_dir)
    plan = plan_capture(
        seconds=seconds,
        seed=seed,
        audio_path=audio_path,
        width=width,
        height=height,
        fps=fps,
        noise=noise,
        noise_sigma=noise_sigma,
        sr=sr,
    )
    video_path = out / "video.mkv"
    with atomic_path(video_path) as tmp:
        _encode_frames(plan, tmp, progress)
    audio_out = out / "audio.wav"
    write_wav(audio_out, plan.audio, plan.sr)
    sample, subject, camera = plan.sample, plan.subject, plan.camera
    truth_path = out / "truth.csv"
    write_truth_csv(
        truth_path,
        Truth(
            time_s=plan.times_s,
            positions=plan.positions,
            visible=plan.visible,
            angles=sample.angles_rad,
            faps=plan.faps,
        ),
    )
    meta = {
        "seed": int(seed),
        "seconds": plan.n_frames / plan.fps,
        "fps": plan.fps,
        "n_frames": plan.n_frames,
        "width": camera.width,
        "height": camera.height,
        "sample_rate": plan.sr,
        "noise": bool(noise),
        "audio": str(audio_path) if audio_path else "arctic_a0007 tiled",
        "neutral_s": NEUTRAL_S,
        "subject_scale": subject.scale,
        "fapu_mm": subject.fapu_mm(),
        "focal_px": camera.focal_px,
        "camera_mm": camera.position_mm.tolist(),
        "head_motion_scale": plan.motion.head_scale,
        "n_brow_flashes": len(plan.motion.flashes),
        "n_occluded_frames": int((~plan.visible).any(axis=1).sum()),
        "n_glares": len(plan.glares),
        "noise_sigma": plan.noise_sigma if noise else 0.0,
    }
    meta_path = out / "synth.json"
    write_text_atomic(meta_path, json.dumps(meta, indent=2) + "\n")
    return SynthCapture(
        out_dir=out,
        video_path=video_path,
        audio_path=audio_out,
        truth_path=truth_path,
        meta_path=meta_path,
        fps=plan.fps,
        width=camera.width,
        height=camera.height,
        seed=int(seed),
        time_s=plan.times_s,
        positions=plan.positions,
        visible=plan.visible,
        angles=sample.angles_rad,
        translation_mm=sample.translation_mm,
        opening_mm=sample.opening_mm,
        stretch_mm=sample.stretch_mm,
        brow_mm=sample.brow_mm,
        faps=plan.faps,
        fapu_mm=subject.fapu_mm(),
        subject=subject,
        camera=camera,
        meta=meta,
    )
