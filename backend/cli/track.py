"""`vispro track`: label and track the 17 markers of a capture video, write the tracks CSV."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from worker.errors import VisproError
from worker.fileio import write_text_atomic


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "track",
        help="track the markers of a capture video into a tracks CSV",
        description="Label the 17 markers in the neutral pose and track them through the "
        "video; write frame,time_s,marker,x,y,seen rows and print the quality report.",
    )
    p.add_argument("video", help="capture video (e.g. video.mkv)")
    p.add_argument("--out", required=True, help="tracks CSV to write")
    p.add_argument(
        "--method",
        choices=("fast", "thesis"),
        default="fast",
        help="segmentation: windowed sub-pixel (fast, default) or the thesis's "
        "density windows (reference)",
    )
    p.add_argument("--fps", type=float, default=30.0, help="frame grid rate (default 30)")
    p.add_argument("--quality", help="also write the quality report as JSON here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from worker.tracking import track_video, write_tracks_csv

    video = Path(args.video)
    if not video.exists():
        raise VisproError(f"{video}: no such file; pass the capture's video")
    if not video.is_file():
        raise VisproError(f"{video}: not a file; pass the capture's video")
    out = Path(args.out)
    if out.exists() and out.is_dir():
        raise VisproError(f"--out {out} is a directory; give a CSV file name")

    def progress(done: int, total: int) -> None:
        if sys.stderr.isatty():
            of = f"/{total}" if total else ""
            print(f"\rtracking: frame {done}{of}", end="", file=sys.stderr, flush=True)

    tracks = track_video(video, method=args.method, fps=args.fps, progress=progress)
    if sys.stderr.isatty():
        print(file=sys.stderr)
    write_tracks_csv(out, tracks)
    if args.quality:
        write_text_atomic(args.quality, json.dumps(tracks.quality.to_dict(), indent=2) + "\n")
    for line in tracks.quality.summary_lines():
        print(line)
    print(f"wrote {out}")
    return 0
