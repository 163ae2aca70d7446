"""Whole capture pipeline against the synthetic truth: render -> track -> FAPs -> correlate.

    .venv/bin/python benchmarks/eval_capture.py [--seeds 0 1 2] [--seconds 120]
        [--methods vispro thesis] [--positions]

Per seed: a synthetic capture with noise, glare and occlusions (worker.synth), tracked with
the fast tracker, FAPs computed with each FAP preset, then Pearson r (roll, lip opening
fap5, eyebrows 31-34, stretch 6/7) and Spearman rho (pitch, yaw) against truth.csv. The sign
is MPEG-4's on both sides, so every figure must be positive. ``--positions`` skips video and
tracking and feeds the true projected positions, which separates estimator from tracker
error. Prints one table per seed and the minimum over seeds, with the targets.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.stats import pearsonr, spearmanr

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from worker.fap import FapOptions, compute_faps  # noqa: E402
from worker.pipeline import process_capture  # noqa: E402
from worker.synth import render_capture  # noqa: E402

# (label, FAP number, statistic, target)
METRICS = (
    ("roll fap50", 50, "pearson", 0.97),
    ("lip opening fap5", 5, "pearson", 0.97),
    ("inner brow L fap31", 31, "pearson", 0.95),
    ("inner brow R fap32", 32, "pearson", 0.95),
    ("mid brow L fap33", 33, "pearson", 0.95),
    ("mid brow R fap34", 34, "pearson", 0.95),
    ("stretch L fap6", 6, "pearson", None),
    ("stretch R fap7", 7, "pearson", None),
    ("pitch fap48", 48, "spearman", 0.90),
    ("yaw fap49", 49, "spearman", 0.90),
)


def score(estimate, truth: dict[int, np.ndarray]) -> dict[str, float]:
    out = {}
    for label, number, stat, _ in METRICS:
        fn = pearsonr if stat == "pearson" else spearmanr
        out[label] = float(fn(estimate.fap(number), truth[number])[0])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--methods", nargs="+", default=["vispro", "thesis"])
    ap.add_argument("--tracker", default="fast", choices=("fast", "thesis"))
    ap.add_argument(
        "--positions",
        action="store_true",
        help="use the true projected positions (no video, no tracking)",
    )
    args = ap.parse_args(argv)

    results: dict[str, list[dict[str, float]]] = {m: [] for m in args.methods}
    for seed in args.seeds:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            cap = render_capture(Path(tmp) / "cap", seconds=args.seconds, seed=seed)
            print(f"\nseed {seed}: rendered {args.seconds:g} s in {time.perf_counter() - t0:.1f} s")
            rows = {}
            for method in args.methods:
                t0 = time.perf_counter()
                if args.positions:
                    opts = FapOptions.preset(method, focal_px=cap.camera.focal_px)
                    faps = compute_faps(cap.positions, fps=cap.fps, options=opts)
                else:
                    faps = process_capture(
                        cap.video_path,
                        cap.audio_path,
                        method=args.tracker,
                        fps=cap.fps,
                        fap_method=method,
                    ).faps
                rows[method] = score(faps, cap.faps)
                results[method].append(rows[method])
                print(f"  {method}: {time.perf_counter() - t0:.1f} s")
        print(f"  {'metric':<20}" + "".join(f"{m:>10}" for m in args.methods) + "  target")
        for label, _, stat, target in METRICS:
            cells = "".join(f"{rows[m][label]:>10.3f}" for m in args.methods)
            tgt = f">= {target:.2f} ({stat})" if target else f"({stat})"
            print(f"  {label:<20}{cells}  {tgt}")

    source = "true positions" if args.positions else "tracked"
    print(f"\nminimum over seeds {args.seeds} ({source})")
    print(f"  {'metric':<20}" + "".join(f"{m:>10}" for m in args.methods) + "  target")
    ok = {m: True for m in args.methods}
    for label, _, _stat, target in METRICS:
        mins = {m: min(r[label] for r in results[m]) for m in args.methods}
        for m in args.methods:
            if target is not None and mins[m] < target:
                ok[m] = False
        cells = "".join(f"{mins[m]:>10.3f}" for m in args.methods)
        print(f"  {label:<20}{cells}  {f'>= {target:.2f}' if target else ''}")
    for m in args.methods:
        print(f"  {m}: {'all targets met' if ok[m] else 'TARGETS MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
