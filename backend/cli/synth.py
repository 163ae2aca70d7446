"""`vispro synth-capture`: render a synthetic marker capture with its ground truth."""

from __future__ import annotations

import argparse
import sys
import time

from worker.synth import render_capture


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "synth-capture",
        help="render a synthetic marker capture (video.mkv, audio.wav, truth.csv)",
        description="Render a synthetic infrared marker capture with known ground truth: "
        "video.mkv (FFV1 grey), audio.wav (16 kHz mono), truth.csv (true marker positions, "
        "head angles and FAPs) and synth.json. The first 2 s are the neutral pose.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--seconds", required=True, type=float, help="length in seconds (>= 3)")
    p.add_argument("--seed", required=True, type=int, help="random seed (>= 0)")
    p.add_argument(
        "--audio",
        metavar="FILE",
        default=None,
        help="speech WAV/FLAC to use (default: the ARCTIC example sentence tiled)",
    )
    p.add_argument("--width", type=int, default=640, help="image width in pixels (640)")
    p.add_argument("--height", type=int, default=480, help="image height in pixels (480)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate (30)")
    p.add_argument(
        "--no-noise",
        action="store_true",
        help="clean capture: no sensor noise, reflections or occlusions",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    cap = render_capture(
        args.out,
        seconds=args.seconds,
        seed=args.seed,
        audio_path=args.audio,
        width=args.width,
        height=args.height,
        fps=args.fps,
        noise=not args.no_noise,
    )
    elapsed = time.perf_counter() - start
    print(
        f"wrote {cap.video_path}, {cap.audio_path.name}, {cap.truth_path.name}, "
        f"{cap.meta_path.name}: {cap.n_frames} frames {cap.width}x{cap.height} at "
        f"{cap.fps:g} fps in {elapsed:.1f} s",
        file=sys.stdout,
    )
    return 0
