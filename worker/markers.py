"""The 17 markers of the capture convention (shared/capture/markers.md), in one fixed order.

Arrays of marker positions everywhere in vispro use this order on their marker axis:
``positions : ndarray [shape=(n_frames, 17, 2)]`` with ``positions[:, MARKER_INDEX[id]]``.
Names use the subject's own left and right (MPEG-4): the subject's left appears on the
right of a non-mirrored image.
"""

MARKER_IDS: tuple[str, ...] = (
    "frame_top_left",
    "frame_top_right",
    "frame_bottom_left",
    "frame_bottom_right",
    "brow_inner_left",
    "brow_inner_right",
    "brow_mid_left",
    "brow_mid_right",
    "nose_bridge",
    "nose_tip",
    "cheek_left",
    "cheek_right",
    "lip_top",
    "lip_bottom",
    "lip_corner_left",
    "lip_corner_right",
    "chin",
)
N_MARKERS = len(MARKER_IDS)
MARKER_INDEX: dict[str, int] = {name: i for i, name in enumerate(MARKER_IDS)}

# Typical adult geometry in millimetres (markers.md): head frame with the origin at
# nose_bridge, x to the subject's left, y up, z out of the face towards a frontal camera.
TYPICAL_LAYOUT_MM: dict[str, tuple[float, float, float]] = {
    "nose_bridge": (0.0, 0.0, 0.0),
    "brow_inner_left": (13.0, 15.0, -3.0),
    "brow_inner_right": (-13.0, 15.0, -3.0),
    "brow_mid_left": (32.0, 20.0, -10.0),
    "brow_mid_right": (-32.0, 20.0, -10.0),
    "nose_tip": (0.0, -45.0, 20.0),
    "cheek_left": (42.0, -38.0, -18.0),
    "cheek_right": (-42.0, -38.0, -18.0),
    "lip_top": (0.0, -62.0, 12.0),
    "lip_bottom": (0.0, -76.0, 10.0),
    "lip_corner_left": (25.0, -69.0, -4.0),
    "lip_corner_right": (-25.0, -69.0, -4.0),
    "chin": (0.0, -105.0, 4.0),
    "frame_top_left": (75.0, 50.0, 30.0),
    "frame_top_right": (-75.0, 50.0, 30.0),
    "frame_bottom_left": (75.0, -125.0, 30.0),
    "frame_bottom_right": (-75.0, -125.0, 30.0),
}

# Head rotation conventions (MPEG-4 FAP 48-50 directions), in the head frame above:
#   pitch > 0: the head bows down (nose tip moves down, top of the frame towards the camera)
#   yaw   > 0: the head turns to the subject's left (nose tip moves towards +x)
#   roll  > 0: the head tilts to the subject's right (top of the head moves towards -x)
# The synthetic renderer and the FAP estimators both follow these; see docs/formulas.md.
