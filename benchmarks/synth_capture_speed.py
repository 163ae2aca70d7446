"""Speed and memory of the synthetic renderer and of reading a capture back on the grid.

Renders a capture (default 120 s, 640x480, with noise), then probes it and streams every
grid frame, printing wall times, frames per second, file size and peak memory (RSS).

    .venv/bin/python benchmarks/synth_capture_speed.py [--seconds 120] [--seed 1]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from worker.capture import iter_grid_frames, load_audio, probe_video  # noqa: E402
from worker.synth import render_capture  # noqa: E402


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-noise", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0, c0 = time.perf_counter(), time.process_time()
        cap = render_capture(
            Path(tmp) / "cap", seconds=args.seconds, seed=args.seed, noise=not args.no_noise
        )
        t_render = time.perf_counter() - t0
        cpu_render = time.process_time() - c0
        size_mb = cap.video_path.stat().st_size / 1e6
        print(
            f"render+encode {cap.n_frames} frames: {t_render:.1f} s "
            f"({cap.n_frames / t_render:.0f} fps; CPU {cpu_render:.1f} s), video {size_mb:.0f} MB, "
            f"peak RSS {peak_rss_mb():.0f} MB"
        )
        t0 = time.perf_counter()
        info = probe_video(cap.video_path)
        print(f"probe_video: {time.perf_counter() - t0:.2f} s, {info.n_frames} grid frames")
        rss_before = peak_rss_mb()
        t0, c0 = time.perf_counter(), time.process_time()
        n = 0
        for _i, frame in iter_grid_frames(cap.video_path):
            n += int(frame[0, 0] >= 0)
        t_read = time.perf_counter() - t0
        cpu_read = time.process_time() - c0
        print(
            f"iter_grid_frames: {n} frames in {t_read:.1f} s ({n / t_read:.0f} fps; "
            f"CPU {cpu_read:.1f} s), "
            f"peak RSS {peak_rss_mb():.0f} MB (before {rss_before:.0f} MB)"
        )
        t0 = time.perf_counter()
        x = load_audio(cap.audio_path)
        print(f"load_audio: {len(x) / 16000:.1f} s of speech in {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
