"""Marker tracking: segmentation, neutral-pose labelling, frame-to-frame tracking, CSV io."""

from worker.tracking.io import read_tracks_csv, write_tracks_csv
from worker.tracking.quality import TrackingQuality
from worker.tracking.track import Tracks, track_frames, track_video

__all__ = [
    "Tracks",
    "TrackingQuality",
    "read_tracks_csv",
    "track_frames",
    "track_video",
    "write_tracks_csv",
]
