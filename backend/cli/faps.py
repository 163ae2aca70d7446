"""``vispro faps``: a capture video (and its speech) to an MPEG-4 FAP file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from worker.errors import VisproError
from worker.fap.compute import PRESETS
from worker.fap.formats import FAP_EXTENSIONS


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "faps",
        help="track a capture and write its MPEG-4 FAP stream",
        description="Track the markers of a capture video and write its FAP stream "
        "(.fap MPEG-4 text or .csv, chosen by the extension of --out).",
    )
    p.add_argument("video", help="capture video (markers.md conventions)")
    p.add_argument("--audio", help="speech as WAV/FLAC (default: the video's audio track)")
    p.add_argument("--out", required=True, help="output FAP file, OUT.fap or OUT.csv")
    p.add_argument(
        "--method",
        choices=("fast", "thesis"),
        default="fast",
        help="tracking method (default fast)",
    )
    p.add_argument(
        "--fap-method",
        choices=PRESETS,
        default="vispro",
        help="FAP estimator: the thesis's constants or vispro's calibrated "
        "refinements (default vispro; docs/formulas.md)",
    )
    p.add_argument(
        "--focal-px",
        type=float,
        default=None,
        help="camera focal length in pixels (default 800 per 640 px of width)",
    )
    p.add_argument("--tracks", help="also write the marker tracks to this CSV")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from worker.fap.formats import write_fap_any
    from worker.pipeline import process_capture
    from worker.tracking import write_tracks_csv

    out = Path(args.out)
    if out.suffix.lower() not in FAP_EXTENSIONS:
        raise VisproError(
            f"--out {out}: unknown FAP file type {out.suffix or '(none)'!r}; "
            f"use {' or '.join(FAP_EXTENSIONS)}"
        )
    if args.tracks and Path(args.tracks).suffix.lower() != ".csv":
        raise VisproError(f"--tracks {args.tracks}: must be a .csv file")

    def progress(done: int, total: int) -> None:
        if total:
            print(f"\rtracking {done}/{total} frames", end="", file=sys.stderr, flush=True)

    result = process_capture(
        args.video,
        args.audio,
        method=args.method,
        fap_method=args.fap_method,
        focal_px=args.focal_px,
        progress=progress if sys.stderr.isatty() else None,
    )
    if sys.stderr.isatty():
        print(file=sys.stderr)
    # Everything is computed before the first file is written, and each write is atomic.
    if args.tracks:
        write_tracks_csv(args.tracks, result.tracks)
    write_fap_any(out, result.faps)
    if result.tracks.quality is not None:
        for line in result.tracks.quality.summary_lines():
            print(line)
    fap = result.quality["fap"]
    print(
        f"FAP stream: {result.faps.n_frames} frames, {int(result.faps.mask.sum())} FAPs, "
        f"method {fap['method']} (k_pitch {fap['k_pitch']:.4f}, k_yaw {fap['k_yaw']:.4f})"
    )
    print(
        f"audio: {result.quality['audio']['duration_s']:.2f} s from "
        f"{result.quality['audio']['source']}"
    )
    print(f"wrote {out}" + (f" and {args.tracks}" if args.tracks else ""))
    return 0
