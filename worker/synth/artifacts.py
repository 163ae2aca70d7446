"""What goes wrong in a real capture: markers lost for a few frames, spurious reflections.

Neither ever happens in the neutral pose, which a tracker needs clean to label the markers.
"""

from __future__ import annotations

import numpy as np

from worker.markers import N_MARKERS

OCCLUSION_RATE_PER_S = 0.35  # one lost marker every ~3 s of motion
OCCLUSION_FRAMES = (1, 6)  # a marker vanishes for 1 to 6 frames (markers.md: "a few")
MAX_OCCLUDED = 2  # at most a couple of markers are lost at once

GLARE_RATE_PER_S = 0.5
GLARE_FRAMES = (1, 5)
GLARE_NEAR_FRACTION = 0.4  # share of the reflections that appear next to a marker
GLARE_NEAR_PX = (9.0, 18.0)  # distance from that marker's centre
GLARE_AWAY_PX = 25.0  # the others keep at least this far from every marker


def draw_occlusions(
    rng: np.random.Generator, *, n_frames: int, fps: float, neutral_s: float
) -> np.ndarray:
    """Which markers are visible in each frame.

    Occlusion events start at a Poisson rate of :data:`OCCLUSION_RATE_PER_S` after the
    neutral pose; each hides one marker (uniformly drawn) for 1-6 frames; an event that
    would hide a third marker at once, or overlaps the same marker's, is skipped.

    Returns
    -------
    visible : ndarray [shape=(n_frames, 17), dtype=bool]
    """
    visible = np.ones((n_frames, N_MARKERS), dtype=bool)
    first = int(np.ceil(neutral_s * fps))
    span = n_frames - first
    if span <= 0:
        return visible
    n_events = rng.poisson(OCCLUSION_RATE_PER_S * span / fps)
    starts = np.sort(rng.integers(first, n_frames, size=n_events))
    for start in starts:
        marker = int(rng.integers(0, N_MARKERS))
        length = int(rng.integers(OCCLUSION_FRAMES[0], OCCLUSION_FRAMES[1] + 1))
        stop = min(n_frames, start + length)
        window = visible[start:stop]
        if not window[:, marker].all():
            continue
        if ((~window).sum(axis=1) >= MAX_OCCLUDED).any():
            continue
        window[:, marker] = False
    return visible


def draw_glares(
    rng: np.random.Generator,
    *,
    positions: np.ndarray,
    fps: float,
    neutral_s: float,
    width: int,
    height: int,
) -> np.ndarray:
    """Spurious reflections: ``(start, stop, x, y, sigma_px, peak)`` rows [shape=(m, 6)].

    Events start at a Poisson rate of :data:`GLARE_RATE_PER_S` after the neutral pose and
    last 1-5 frames (frame ``start`` to ``stop - 1``), fixed in the image. 40 % appear 9-18 px
    from a random marker (where a tracker may take them for it), the rest anywhere in the
    image at least 25 px from every marker. Size sigma 0.8-2.2 px, peak 110-250 grey levels.

    Parameters
    ----------
    positions : ndarray [shape=(n_frames, 17, 2)]
        True marker positions (px), to place the reflections relative to the markers.
    """
    n_frames = positions.shape[0]
    first = int(np.ceil(neutral_s * fps))
    span = n_frames - first
    if span <= 0:
        return np.zeros((0, 6))
    rows = []
    for _ in range(rng.poisson(GLARE_RATE_PER_S * span / fps)):
        start = int(rng.integers(first, n_frames))
        stop = min(n_frames, start + int(rng.integers(GLARE_FRAMES[0], GLARE_FRAMES[1] + 1)))
        here = positions[start]
        if rng.random() < GLARE_NEAR_FRACTION:
            angle = rng.uniform(0, 2 * np.pi)
            dist = rng.uniform(*GLARE_NEAR_PX)
            x, y = here[int(rng.integers(0, N_MARKERS))] + dist * np.array(
                [np.cos(angle), np.sin(angle)]
            )
        else:
            for _try in range(20):
                x, y = rng.uniform(10, width - 10), rng.uniform(10, height - 10)
                if np.min(np.hypot(here[:, 0] - x, here[:, 1] - y)) >= GLARE_AWAY_PX:
                    break
            else:
                continue
        if not (3 <= x <= width - 4 and 3 <= y <= height - 4):
            continue
        rows.append((start, stop, x, y, rng.uniform(0.8, 2.2), rng.uniform(110, 250)))
    return np.asarray(rows, dtype=np.float64).reshape(-1, 6)
