"""A pinhole view of the marker layout: the geometry behind the head-pose calibration.

Used by :func:`worker.fap.head.calibrate_ratio_constants` (what the perspective ratios of eq.
5-6 read at a known angle) and by the tests, which rotate a head one way and check the sign
of every FAP. Conventions are worker/markers.py's: head frame x to the subject's left, y up,
z out of the face towards the camera; the camera looks down -z, image x right, y down, and
a non-mirrored camera shows the subject's left on the image's right.
"""

from __future__ import annotations

import numpy as np

from worker.markers import MARKER_IDS, TYPICAL_LAYOUT_MM


def rotation_matrix(
    *, pitch_rad: float = 0.0, yaw_rad: float = 0.0, roll_rad: float = 0.0
) -> np.ndarray:
    """Head rotation in the head frame, ``R = Rz(roll) @ Ry(yaw) @ Rx(pitch)``.

    pitch > 0 bows the head down (frame top towards the camera), yaw > 0 turns it to the
    subject's left (nose towards +x), roll > 0 tilts it to the subject's right (top to -x).

    Returns
    -------
    ndarray [shape=(3, 3)]
    """
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return rz @ ry @ rx


def layout_array(layout_mm: dict[str, tuple[float, float, float]] | None = None) -> np.ndarray:
    """The layout as an array in MARKER_IDS order, shape (17, 3), millimetres."""
    layout_mm = TYPICAL_LAYOUT_MM if layout_mm is None else layout_mm
    return np.array([layout_mm[name] for name in MARKER_IDS], dtype=np.float64)


def project(
    points_mm: np.ndarray,
    *,
    rotation: np.ndarray,
    distance_mm: float,
    focal_px: float,
    centre_px: tuple[float, float] = (320.0, 240.0),
    offset_mm: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    """Project head-frame points through a pinhole camera on the head's z axis.

    Parameters
    ----------
    points_mm : ndarray [shape=(n, 3)]
        Points in the head frame, millimetres.
    rotation : ndarray [shape=(3, 3)]
        Head rotation about the head-frame origin (:func:`rotation_matrix`).
    distance_mm : float
        Camera to head-origin distance along the optical axis.
    focal_px : float
        Focal length in pixels.
    centre_px : tuple of float
        Principal point (x, y) in pixels.
    offset_mm : tuple of float
        Head translation (to the subject's left, up), millimetres.

    Returns
    -------
    ndarray [shape=(n, 2)]
        Image positions, pixels, x right and y down.
    """
    p = np.asarray(points_mm, dtype=np.float64) @ rotation.T
    depth = distance_mm - p[:, 2]
    u = centre_px[0] + focal_px * (p[:, 0] + offset_mm[0]) / depth
    v = centre_px[1] - focal_px * (p[:, 1] + offset_mm[1]) / depth
    return np.stack([u, v], axis=1)
