"""Labelling the 17 markers in the neutral pose, by topology alone.

The rules are those of markers.md ("Topology a tracker may rely on") and thesis section 3.1
("the frame markers are easily identified by selecting the two uppermost and the two
bottommost markers ..."); no millimetre figure is used:

1. the two uppermost blobs are the frame's top ends, the two bottommost its bottom ends;
   the subject's left appears on the image's right, so ``*_left`` is the one with larger x;
2. the image is de-rotated by the roll of the frame's posts, so the face rules below hold for
   a neutral pose that is not exactly level;
3. of the 13 face blobs, the four uppermost are the eyebrows: the outer two the middle
   eyebrows, the inner two the inner eyebrows;
4. the next one is nose_bridge (between and below the inner eyebrows);
5. the next three are nose_tip (the middle one) and the cheeks (outside it);
6. the lowest remaining blob is the chin; the last four are the lip diamond: the outer two
   the corners, then lip_top above lip_bottom.

The result is checked against the topology (:func:`topology_violations`); a neutral pose
that breaks it, or that does not show exactly 17 blobs, raises :class:`VisproError`.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from worker.errors import VisproError
from worker.markers import MARKER_IDS, MARKER_INDEX, N_MARKERS

NEUTRAL_LABEL_S = 1.0  # labelling uses the median of the first second of the neutral pose
# (2 s long, markers.md); one second leaves room for a late start of the pose
PERSIST_MATCH_PX = 3.0  # in the still neutral pose a marker moves < 3 px between frames
PERSIST_FRACTION = 0.5  # a blob seen in fewer frames than this is transient glare

# pairs (a, b): a is on the subject's left of b, i.e. further along the head's x axis
LEFT_OF: tuple[tuple[str, str], ...] = (
    ("frame_top_left", "frame_top_right"),
    ("frame_bottom_left", "frame_bottom_right"),
    ("brow_mid_left", "brow_inner_left"),
    ("brow_inner_left", "nose_bridge"),
    ("nose_bridge", "brow_inner_right"),
    ("brow_inner_right", "brow_mid_right"),
    ("cheek_left", "nose_tip"),
    ("nose_tip", "cheek_right"),
    ("lip_corner_left", "lip_top"),
    ("lip_top", "lip_corner_right"),
    ("lip_corner_left", "lip_bottom"),
    ("lip_bottom", "lip_corner_right"),
)
# pairs (a, b): a is above b along the head's up axis
ABOVE: tuple[tuple[str, str], ...] = (
    ("frame_top_left", "brow_mid_left"),
    ("frame_top_right", "brow_mid_right"),
    ("brow_inner_left", "nose_bridge"),
    ("brow_inner_right", "nose_bridge"),
    ("nose_bridge", "nose_tip"),
    ("nose_tip", "lip_top"),
    ("cheek_left", "lip_corner_left"),
    ("cheek_right", "lip_corner_right"),
    ("lip_top", "lip_bottom"),
    ("lip_bottom", "chin"),
    ("chin", "frame_bottom_left"),
    ("chin", "frame_bottom_right"),
)
_LEFT_IDX = np.array([[MARKER_INDEX[a], MARKER_INDEX[b]] for a, b in LEFT_OF])
_ABOVE_IDX = np.array([[MARKER_INDEX[a], MARKER_INDEX[b]] for a, b in ABOVE])


def head_axes(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Image directions of the head's x (subject's left) and up axes, from the frame markers.

    Parameters
    ----------
    positions : ndarray [shape=(..., 17, 2)]

    Returns
    -------
    ux, uy : ndarray [shape=(..., 2)]
        Unit vectors; ``ux`` points from the subject's right post to the left post,
        ``uy`` from the bottom ends to the top ends (up on the head).
    """
    p = np.asarray(positions, dtype=np.float64)
    tl, tr = p[..., MARKER_INDEX["frame_top_left"], :], p[..., MARKER_INDEX["frame_top_right"], :]
    bl = p[..., MARKER_INDEX["frame_bottom_left"], :]
    br = p[..., MARKER_INDEX["frame_bottom_right"], :]
    ux = (tl + bl) - (tr + br)
    uy = (tl + tr) - (bl + br)
    ux = ux / np.maximum(np.linalg.norm(ux, axis=-1, keepdims=True), 1e-9)
    uy = uy / np.maximum(np.linalg.norm(uy, axis=-1, keepdims=True), 1e-9)
    return ux, uy


def topology_violations(positions: np.ndarray) -> list[tuple[str, str, str]]:
    """The topology rules a labelled pose breaks.

    Parameters
    ----------
    positions : ndarray [shape=(17, 2)]

    Returns
    -------
    list of (relation, a, b)
        ``("left_of", a, b)`` when a is not on the subject's left of b, ``("above", a, b)``
        when a is not above b (along the head's axes from the frame markers).
    """
    p = np.asarray(positions, dtype=np.float64)
    ux, uy = head_axes(p)
    hx = p @ ux
    hy = p @ uy
    out: list[tuple[str, str, str]] = []
    for (a, b), (ia, ib) in zip(LEFT_OF, _LEFT_IDX, strict=True):
        if not hx[ia] > hx[ib]:
            out.append(("left_of", a, b))
    for (a, b), (ia, ib) in zip(ABOVE, _ABOVE_IDX, strict=True):
        if not hy[ia] > hy[ib]:
            out.append(("above", a, b))
    return out


def label_neutral(points_xy: np.ndarray, *, frame_hint: str = "the neutral pose") -> np.ndarray:
    """Assign the 17 marker ids to the 17 blobs of a neutral pose.

    Parameters
    ----------
    points_xy : ndarray [shape=(k, 2)]
        Blob centres (pixels, y down) of the neutral pose.
    frame_hint : str
        Where the points come from, for error messages (e.g. "frames 0-29").

    Returns
    -------
    positions : ndarray [shape=(17, 2), float64]
        In :data:`worker.markers.MARKER_IDS` order.

    Raises
    ------
    VisproError
        When k != 17 or the labelled pose breaks the topology.
    """
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    k = pts.shape[0]
    if k != N_MARKERS:
        missing = _guess_missing(pts) if k == N_MARKERS - 1 else None
        hint = f"; the missing one looks like {missing}" if missing else ""
        more = (
            " (spurious reflections that persist, or markers too close to separate?)"
            if k > N_MARKERS
            else " (a marker hidden, or too dim for the threshold?)"
        )
        raise VisproError(
            f"{frame_hint}: found {k} blobs, expected {N_MARKERS} markers{more}{hint}; "
            "every marker must be visible during the neutral pose (markers.md)"
        )
    out = _label_by_rules(pts)
    bad = topology_violations(out)
    if bad:
        rel, a, b = bad[0]
        what = "on the subject's left of" if rel == "left_of" else "above"
        raise VisproError(
            f"{frame_hint}: the 17 blobs do not match the marker topology ({a} is not {what} "
            f"{b}; {len(bad)} rule(s) broken); is the head frontal and upright in the neutral "
            "pose (markers.md)?"
        )
    return out


def _label_by_rules(pts: np.ndarray) -> np.ndarray:
    """The sort-based rules of the module docstring on exactly 17 points."""
    out = np.zeros((N_MARKERS, 2))
    order_y = np.argsort(pts[:, 1], kind="stable")
    top = order_y[:2]
    bottom = order_y[-2:]
    face = order_y[2:-2]

    def put_lr(left_name: str, right_name: str, idx: np.ndarray, xs: np.ndarray) -> None:
        # subject's left = larger head-x (image right when frontal)
        a, b = idx[np.argsort(xs)]
        out[MARKER_INDEX[right_name]] = pts[a]
        out[MARKER_INDEX[left_name]] = pts[b]

    put_lr("frame_top_left", "frame_top_right", top, pts[top, 0])
    put_lr("frame_bottom_left", "frame_bottom_right", bottom, pts[bottom, 0])
    ux, uy = head_axes(out)
    # head coordinates of the face points: hx towards the subject's left, hd downwards
    hx = pts[face] @ ux
    hd = -(pts[face] @ uy)
    rest = np.arange(face.size)

    def take_top(n: int) -> np.ndarray:
        nonlocal rest
        sel = rest[np.argsort(hd[rest], kind="stable")[:n]]
        rest = np.setdiff1d(rest, sel)
        return sel

    brows = take_top(4)
    bx = brows[np.argsort(hx[brows])]  # right mid, right inner, left inner, left mid
    for name, j in zip(
        ("brow_mid_right", "brow_inner_right", "brow_inner_left", "brow_mid_left"), bx, strict=True
    ):
        out[MARKER_INDEX[name]] = pts[face[j]]
    (bridge,) = take_top(1)
    out[MARKER_INDEX["nose_bridge"]] = pts[face[bridge]]
    mid = take_top(3)
    mx = mid[np.argsort(hx[mid])]
    for name, j in zip(("cheek_right", "nose_tip", "cheek_left"), mx, strict=True):
        out[MARKER_INDEX[name]] = pts[face[j]]
    chin = rest[np.argmax(hd[rest])]
    out[MARKER_INDEX["chin"]] = pts[face[chin]]
    rest = rest[rest != chin]
    lx = rest[np.argsort(hx[rest])]
    out[MARKER_INDEX["lip_corner_right"]] = pts[face[lx[0]]]
    out[MARKER_INDEX["lip_corner_left"]] = pts[face[lx[-1]]]
    inner = lx[1:3]
    inner = inner[np.argsort(hd[inner])]
    out[MARKER_INDEX["lip_top"]] = pts[face[inner[0]]]
    out[MARKER_INDEX["lip_bottom"]] = pts[face[inner[1]]]
    return out


def _guess_missing(pts: np.ndarray) -> str | None:
    """Which marker is missing from 16 blobs, when one choice clearly fits the topology.

    Each candidate marker is tried by adding a stand-in point for it: for a paired marker the
    mirror image, about the face's midline, of a point on the other side (the one whose
    mirror lands farthest from every blob, i.e. in the empty slot); for a midline marker a
    point on the midline between two midline blobs, or below the lowest. A candidate fits
    when the completed pose labels the stand-in as that marker, breaks no topology rule and
    stays nearly mirror-symmetric; the best fit is named when no other comes close.
    """
    width = float(np.ptp(pts[:, 0])) or 1.0
    fits: list[tuple[float, str]] = []
    for name in MARKER_IDS:
        for stand_in in _stand_ins(pts, name):
            full = np.vstack([pts, stand_in[None, :]])
            try:
                lab = _label_by_rules(full)
            except (ValueError, IndexError):
                continue
            if topology_violations(lab):
                continue
            if np.linalg.norm(lab[MARKER_INDEX[name]] - stand_in) > 1e-9:
                continue
            asym = _asymmetry(lab) / (len(_MIRROR) * width)
            if asym < ASYMMETRY_MAX:
                fits.append((asym, name))
    if not fits:
        return None
    fits.sort()
    best = fits[0]
    rivals = [f for f in fits[1:] if f[1] != best[1]]
    if rivals and rivals[0][0] < 1.5 * best[0]:
        return None  # ambiguous
    return best[1]


ASYMMETRY_MAX = 0.03  # mean mirror mismatch per marker, as a share of the face's width: real
# faces are not exactly symmetric, but a wrongly completed pose is off by far more

_MIRROR = {
    a: b
    for a, b in (
        ("frame_top_left", "frame_top_right"),
        ("frame_bottom_left", "frame_bottom_right"),
        ("brow_inner_left", "brow_inner_right"),
        ("brow_mid_left", "brow_mid_right"),
        ("cheek_left", "cheek_right"),
        ("lip_corner_left", "lip_corner_right"),
    )
}
_MIRROR.update({b: a for a, b in list(_MIRROR.items())})


def _stand_ins(pts: np.ndarray, name: str) -> list[np.ndarray]:
    """Plausible positions for the marker ``name`` missing from 16 points (see caller)."""
    mid_x = float(np.median(pts[:, 0]))  # robust midline with one point missing
    if name in _MIRROR:
        best = None
        best_gap = -1.0
        for p in pts:
            q = np.array([2 * mid_x - p[0], p[1]])
            if (q[0] > p[0]) != name.endswith("_left"):
                continue
            gap = float(np.min(np.linalg.norm(pts - q, axis=1)))
            if gap > best_gap:
                best_gap, best = gap, q
        return [] if best is None else [best]
    width = float(np.ptp(pts[:, 0])) or 1.0
    on_mid = np.sort(pts[np.abs(pts[:, 0] - mid_x) < 0.08 * width, 1])
    out = [np.array([mid_x, 0.5 * (a + b)]) for a, b in zip(on_mid[:-1], on_mid[1:], strict=True)]
    if on_mid.size >= 2:
        out.append(np.array([mid_x, on_mid[-1] + (on_mid[-1] - on_mid[-2])]))
    return out


def _asymmetry(lab: np.ndarray) -> float:
    """Mirror mismatch of the paired markers about the face's midline, in head axes (px)."""
    ux, uy = head_axes(lab)
    hx = lab @ ux
    hy = lab @ uy
    mid = float(np.mean(hx[[MARKER_INDEX[m] for m in ("nose_bridge", "nose_tip", "chin")]]))
    tot = 0.0
    for a, b in _MIRROR.items():
        ia, ib = MARKER_INDEX[a], MARKER_INDEX[b]
        tot += abs((hx[ia] - mid) + (hx[ib] - mid)) + abs(hy[ia] - hy[ib])
    return tot / 2


def neutral_reference(
    detections: list[np.ndarray], *, first_frame: int = 0
) -> tuple[np.ndarray, int]:
    """The persistent blobs of the first frames of the neutral pose, as median positions.

    Glare that flickers in a few frames is dropped: a blob counts when it is matched (within
    :data:`PERSIST_MATCH_PX`) in at least half of the frames. The reference frame is the
    first whose blob count equals the most common count among the frames.

    Parameters
    ----------
    detections : list of ndarray [shape=(k_i, 2)]
        Blob centres of consecutive frames starting at ``first_frame``.

    Returns
    -------
    points : ndarray [shape=(k, 2)]
        Median position of each persistent blob.
    ref_frame : int
        The frame whose blobs seeded the reference (for error messages).
    """
    if not detections:
        raise VisproError("the capture has no frames: cannot find the neutral pose")
    counts = np.array([d.shape[0] for d in detections])
    values, freq = np.unique(counts, return_counts=True)
    modal = values[np.argmax(freq)]
    ref = int(np.flatnonzero(counts == modal)[0])
    seeds = detections[ref]
    k = seeds.shape[0]
    if k == 0:
        return np.zeros((0, 2)), first_frame + ref
    stack = np.full((len(detections), k, 2), np.nan)
    for f, d in enumerate(detections):
        if d.shape[0] == 0:
            continue
        cost = np.linalg.norm(seeds[:, None, :] - d[None, :, :], axis=2)
        r, c = linear_sum_assignment(cost)
        ok = cost[r, c] <= PERSIST_MATCH_PX
        stack[f, r[ok]] = d[c[ok]]
    seen = np.isfinite(stack[..., 0]).mean(axis=0)
    keep = seen >= PERSIST_FRACTION
    pts = np.nanmedian(stack[:, keep], axis=0)
    return pts, first_frame + ref
