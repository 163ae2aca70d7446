"""Labelling the 17 markers from the neutral pose by topology alone."""

import numpy as np
import pytest

from worker.errors import VisproError
from worker.markers import MARKER_IDS, MARKER_INDEX
from worker.tracking import label
from worker.tracking.artificial import neutral_layout


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("roll_deg", [-3.0, 0.0, 3.0])
def test_labels_shuffled_layouts_exactly(seed, roll_deg):
    rng = np.random.default_rng(seed)
    truth = neutral_layout(
        rng=rng,
        roll_deg=roll_deg,
        centre_xy=(rng.uniform(220, 420), rng.uniform(200, 280)),
        px_per_mm=rng.uniform(1.2, 2.0),
    )
    shuffled = truth[rng.permutation(17)]
    np.testing.assert_array_equal(label.label_neutral(shuffled), truth)


def test_subject_left_is_image_right():
    truth = neutral_layout(rng=np.random.default_rng(0))
    lab = label.label_neutral(truth[::-1])
    for side in ("frame_top", "brow_inner", "brow_mid", "cheek", "lip_corner"):
        assert lab[MARKER_INDEX[f"{side}_left"], 0] > lab[MARKER_INDEX[f"{side}_right"], 0]


def test_wrong_count_names_frame_counts_and_missing_marker():
    truth = neutral_layout(rng=np.random.default_rng(3))
    sixteen = np.delete(truth, MARKER_INDEX["brow_mid_left"], axis=0)
    with pytest.raises(VisproError) as err:
        label.label_neutral(sixteen, frame_hint="frame 4")
    msg = str(err.value)
    assert "frame 4" in msg and "found 16 blobs, expected 17" in msg
    assert "brow_mid_left" in msg


def test_too_many_blobs():
    truth = neutral_layout(rng=np.random.default_rng(3))
    with pytest.raises(VisproError, match="found 18 blobs, expected 17"):
        label.label_neutral(np.vstack([truth, [[10.0, 10.0]]]))


def test_guess_never_names_a_wrong_marker():
    named = 0
    for seed in range(3):
        truth = neutral_layout(rng=np.random.default_rng(seed))
        for j, name in enumerate(MARKER_IDS):
            guess = label._guess_missing(np.delete(truth, j, axis=0))
            assert guess in (None, name)
            named += guess == name
    assert named >= 30  # every paired marker at least (12 per layout)


def test_topology_violation_is_reported():
    truth = neutral_layout(rng=np.random.default_rng(1))
    swapped = truth.copy()
    a, b = MARKER_INDEX["lip_top"], MARKER_INDEX["lip_bottom"]
    swapped[[a, b]] = swapped[[b, a]]
    assert label.topology_violations(truth) == []
    assert ("above", "lip_top", "lip_bottom") in label.topology_violations(swapped)


def test_neutral_reference_drops_transient_glare_and_takes_medians():
    rng = np.random.default_rng(5)
    truth = neutral_layout(rng=rng)
    dets = []
    for f in range(30):
        d = truth + rng.normal(0, 0.05, truth.shape)
        if 10 <= f < 14:  # glare in 4 of 30 frames
            d = np.vstack([d, [[50.0, 60.0]]])
        dets.append(d[rng.permutation(d.shape[0])])
    pts, ref = label.neutral_reference(dets, first_frame=0)
    assert ref == 0 and pts.shape == (17, 2)
    lab = label.label_neutral(pts)
    assert np.abs(lab - truth).max() < 0.05
