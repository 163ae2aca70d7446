"""Tracking accuracy against the synthetic truth, both methods, several seeds.

Usage::

    .venv/bin/python benchmarks/eval_tracking.py [--seeds 1,2,3] [--seconds 120] [--work DIR]

For each seed a capture with sensor noise, occlusions and spurious reflections is rendered
(worker.synth.render_capture; reused when DIR already holds it) and tracked by each method.
Printed per seed and method, and pooled:

- label accuracy: the fraction of frames x markers whose tracked position is nearer to that
  marker's true position than to any other marker's (and within 3 px); interpolated frames
  count too;
- label errors on seen markers (a seen position nearest another marker: a swap or a glare
  taken for a marker) and the tracker's own count of detected swaps;
- RMS and maximum localisation error of seen markers (px), and the 99th percentile;
- seen flags against the truth's visibility: occluded frames flagged seen (should be 0) and
  visible frames missed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

LABEL_RADIUS_PX = 3.0


def capture_for(work: Path, seed: int, seconds: float) -> Path:
    from worker.synth import render_capture

    out = work / f"capture_{int(round(seconds))}s_seed{seed}"
    meta = out / "synth.json"
    if meta.exists():
        m = json.loads(meta.read_text())
        if m.get("seconds") == seconds and m.get("seed") == seed:
            return out
    render_capture(out, seconds=seconds, seed=seed)
    return out


def score(tracks, truth) -> dict:
    """Accuracy figures of one tracked capture against its truth (see module docstring)."""
    pos = tracks.positions
    true = truth.positions
    n, m, _ = pos.shape
    d_all = np.linalg.norm(pos[:, :, None, :] - true[:, None, :, :], axis=3)  # (n, 17, 17)
    own = d_all[:, np.arange(m), np.arange(m)]
    nearest = np.argmin(d_all, axis=2)
    correct = (nearest == np.arange(m)[None, :]) & (own <= LABEL_RADIUS_PX)
    seen = tracks.seen
    err = own[seen]
    return {
        "frames": int(n),
        "label_accuracy": float(correct.mean()),
        "label_errors_seen": int((~correct & seen).sum()),
        "swaps_detected": int(tracks.quality.swaps_detected or 0),
        "rms_seen_px": float(np.sqrt(np.mean(err**2))),
        "p99_seen_px": float(np.percentile(err, 99)),
        "max_seen_px": float(err.max()),
        "seen_but_occluded": int((seen & ~truth.visible).sum()),
        "visible_but_missed": int((~seen & truth.visible).sum()),
        "spurious_rejected": int(tracks.quality.spurious_rejected or 0),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="eval_tracking", description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--seconds", type=float, default=120.0)
    parser.add_argument("--methods", default="fast,thesis")
    parser.add_argument(
        "--work", default=os.path.join(tempfile.gettempdir(), "vispro_eval_tracking")
    )
    args = parser.parse_args(argv)

    from worker.synth import load_truth
    from worker.tracking import track_video

    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    methods = [s.strip() for s in args.methods.split(",") if s.strip()]
    pooled: dict[str, list[dict]] = {m: [] for m in methods}
    head = (
        f"{'seed':>5} {'method':>7} {'label acc':>10} {'lab.err':>8} {'swaps':>6} "
        f"{'rms px':>8} {'p99 px':>8} {'max px':>8} {'seen&occl':>10} {'missed':>7} "
        f"{'spurious':>9} {'s':>6}"
    )
    print(head)
    for seed in seeds:
        cap = capture_for(work, seed, args.seconds)
        truth = load_truth(cap / "truth.csv")
        for method in methods:
            t = time.perf_counter()
            tracks = track_video(cap / "video.mkv", method=method)
            s = score(tracks, truth)
            s["seconds"] = time.perf_counter() - t
            pooled[method].append(s)
            print(
                f"{seed:>5} {method:>7} {s['label_accuracy']:>10.5f} "
                f"{s['label_errors_seen']:>8d} {s['swaps_detected']:>6d} "
                f"{s['rms_seen_px']:>8.4f} {s['p99_seen_px']:>8.4f} {s['max_seen_px']:>8.3f} "
                f"{s['seen_but_occluded']:>10d} {s['visible_but_missed']:>7d} "
                f"{s['spurious_rejected']:>9d} {s['seconds']:>6.1f}",
                flush=True,
            )
    for method, rows in pooled.items():
        if not rows:
            continue
        frames = sum(r["frames"] for r in rows)
        acc = sum(r["label_accuracy"] * r["frames"] for r in rows) / frames
        rms = np.sqrt(sum(r["rms_seen_px"] ** 2 * r["frames"] for r in rows) / frames)
        print(
            f"pooled {method}: label accuracy {acc:.5f}, label errors on seen "
            f"{sum(r['label_errors_seen'] for r in rows)}, swaps detected "
            f"{sum(r['swaps_detected'] for r in rows)}, RMS seen {rms:.4f} px, max "
            f"{max(r['max_seen_px'] for r in rows):.3f} px over {frames} frames"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
