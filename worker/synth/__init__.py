"""Synthetic marker captures with ground truth (docs/capture.md, "Synthetic captures")."""

from worker.synth.capture import SynthCapture, render_capture
from worker.synth.truth import TRUTH_FAPS, Truth, load_truth, truth_columns

__all__ = ["TRUTH_FAPS", "SynthCapture", "Truth", "load_truth", "render_capture", "truth_columns"]
