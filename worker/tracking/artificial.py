"""Drawn marker frames with a known answer, for the tracking tests and quick experiments.

Markers are Gaussian spots integrated over each pixel (so a sub-pixel centre is drawn
exactly), clipped at saturation like the retro-reflective markers of markers.md, on a dark
background with seeded sensor noise; glare is an extra spot. The full synthetic captures of
worker/synth/ (3-D head, FAPs, video file) are the end-to-end test; these frames test the
tracker alone.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import erf

from worker.markers import MARKER_IDS, TYPICAL_LAYOUT_MM


def draw_spots(
    shape: tuple[int, int],
    centres_xy: np.ndarray,
    *,
    sigma_px: float | np.ndarray = 1.6,
    peak: float = 320.0,
    background: float = 12.0,
    noise_sd: float = 0.0,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """Draw pixel-integrated Gaussian spots.

    Parameters
    ----------
    shape : (H, W)
    centres_xy : ndarray [shape=(k, 2)]
        Spot centres in pixels (pixel centres at integer coordinates).
    sigma_px : float or ndarray [shape=(k,)]
    peak : float
        Peak amplitude above the background before clipping at 255 (above 255 the spot
        saturates, as markers do).
    background : float
    noise_sd : float
        Gaussian sensor noise (grey levels), drawn from ``rng``.

    Returns
    -------
    frame : ndarray [shape=(H, W), uint8]
    """
    h, w = shape
    img = np.full((h, w), float(background))
    c = np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2)
    sig = np.broadcast_to(np.asarray(sigma_px, dtype=np.float64), (c.shape[0],))
    for (x, y), s in zip(c, sig, strict=True):
        r = int(math.ceil(4 * s + 2))
        x0, x1 = max(0, int(x) - r), min(w, int(x) + r + 2)
        y0, y1 = max(0, int(y) - r), min(h, int(y) + r + 2)
        if x0 >= x1 or y0 >= y1:
            continue
        k = s * math.sqrt(2.0)
        ex = np.arange(x0, x1 + 1) - 0.5
        ey = np.arange(y0, y1 + 1) - 0.5
        gx = 0.5 * np.diff(erf((ex - x) / k))
        gy = 0.5 * np.diff(erf((ey - y) / k))
        # normalise so the continuous peak equals `peak`
        amp = peak * 2 * math.pi * s * s
        img[y0:y1, x0:x1] += amp * np.outer(gy, gx)
    if noise_sd > 0:
        gen = rng if rng is not None else np.random.default_rng(0)
        img += gen.normal(0.0, noise_sd, size=img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def neutral_layout(
    *,
    rng: np.random.Generator,
    centre_xy: tuple[float, float] = (320.0, 250.0),
    px_per_mm: float = 1.6,
    roll_deg: float = 0.0,
    scale_jitter: float = 0.15,
    asymmetry_mm: float = 2.0,
) -> np.ndarray:
    """A neutral-pose marker layout in image pixels, for drawing test frames.

    The typical geometry of markers.md (orthographic, frontal) with every coordinate scaled by
    a factor within ``1 +- scale_jitter`` per axis, each marker moved by up to
    ``asymmetry_mm``, then rolled and placed. Only the drawing side uses millimetres; the
    tracker never does.

    Returns
    -------
    positions : ndarray [shape=(17, 2)]
        In :data:`worker.markers.MARKER_IDS` order.
    """
    mm = np.array([TYPICAL_LAYOUT_MM[m][:2] for m in MARKER_IDS])
    sx, sy = 1.0 + rng.uniform(-scale_jitter, scale_jitter, size=2)
    mm = mm * np.array([sx, sy]) + rng.uniform(-asymmetry_mm, asymmetry_mm, size=mm.shape)
    # head x (subject's left) is image +x for a non-mirrored camera; head y up is image -y
    xy = np.column_stack([mm[:, 0], -mm[:, 1]]) * px_per_mm
    xy -= xy.mean(axis=0)
    a = math.radians(roll_deg)
    # roll > 0 tilts the head to the subject's right (image: top moves towards -x)
    rot = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
    xy = xy @ rot.T
    return xy + np.asarray(centre_xy)


def moving_sequence(
    *,
    rng: np.random.Generator,
    n_frames: int,
    fps: float = 30.0,
    shape: tuple[int, int] = (480, 640),
    neutral_frames: int = 60,
    shift_px: float = 30.0,
    roll_deg: float = 8.0,
    lip_open_px: float = 20.0,
    noise_sd: float = 3.0,
    hidden: dict[int, tuple[int, int]] | None = None,
    glare: list[tuple[int, int, float, float]] | None = None,
    layout: np.ndarray | None = None,
):
    """A drawn capture: the neutral layout held still, then smooth head and lip motion.

    Parameters
    ----------
    rng : numpy Generator
    n_frames : int
    neutral_frames : int
        Frames of still neutral pose at the start (markers.md: 2 s).
    shift_px, roll_deg, lip_open_px : float
        Amplitudes of the slow translation, roll and lip opening after the neutral pose.
    hidden : dict marker index -> (first_frame, n_frames), optional
        Markers not drawn (occluded) over those frames.
    glare : list of (first_frame, n_frames, x, y), optional
        Extra spots (spurious reflections).

    Returns
    -------
    frames : list of ndarray [shape=(H, W), uint8]
    truth : ndarray [shape=(n_frames, 17, 2)]
    """
    from worker.markers import MARKER_INDEX

    base = layout if layout is not None else neutral_layout(rng=rng)
    centre = base.mean(axis=0)
    t = np.maximum(np.arange(n_frames) - neutral_frames, 0) / fps
    ramp = np.minimum(t / 1.0, 1.0)  # motion eases in over 1 s after the neutral pose
    sigma = rng.uniform(1.2, 2.0, size=base.shape[0])
    truth = np.zeros((n_frames, base.shape[0], 2))
    frames = []
    for i in range(n_frames):
        a = math.radians(roll_deg) * ramp[i] * math.sin(2 * math.pi * 0.4 * t[i])
        rot = np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
        p = base.copy()
        o = lip_open_px * ramp[i] * 0.5 * (1 - math.cos(2 * math.pi * 1.3 * t[i]))
        p[MARKER_INDEX["lip_top"], 1] -= 0.1 * o
        p[MARKER_INDEX["lip_bottom"], 1] += 0.9 * o
        p[MARKER_INDEX["lip_corner_left"], 1] += 0.4 * o
        p[MARKER_INDEX["lip_corner_right"], 1] += 0.4 * o
        p = (p - centre) @ rot.T + centre
        p += (
            ramp[i]
            * shift_px
            * np.array(
                [math.sin(2 * math.pi * 0.25 * t[i]), 0.5 * math.sin(2 * math.pi * 0.33 * t[i])]
            )
        )
        truth[i] = p
        vis = np.ones(base.shape[0], dtype=bool)
        for j, (f0, nf) in (hidden or {}).items():
            if f0 <= i < f0 + nf:
                vis[j] = False
        spots = [p[vis]]
        sig = [sigma[vis]]
        for f0, nf, gx, gy in glare or []:
            if f0 <= i < f0 + nf:
                spots.append(np.array([[gx, gy]]))
                sig.append(np.array([1.5]))
        frames.append(
            draw_spots(
                shape, np.vstack(spots), sigma_px=np.concatenate(sig), noise_sd=noise_sd, rng=rng
            )
        )
    return frames, truth
