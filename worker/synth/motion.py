"""The synthetic subject's motion: rigid head pose, lips and eyebrows, as functions of time.

Everything is a smooth function that can be evaluated at any time (the renderer samples
sub-frame times for motion blur). After ``neutral_s`` seconds of exact neutral pose (zero
rotation and translation, lips closed, brows relaxed) a smoothstep ramp of ``RAMP_S`` blends
the motion in. docs/capture.md gives the formulas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from worker.markers import MARKER_INDEX
from worker.synth.speech import HOP_S, f0_peaks, lowpass

RAMP_S = 1.0  # s: the motion fades in over one second after the neutral window

# Soft limits (tanh) of the head channels: pitch, yaw, roll (rad), then x, y, z (mm).
# Angles are the thesis's calibrated limits [thesis 3.2.2] and markers.md's roll limit;
# the translations are "a few centimetres" of a seated speaker.
HEAD_LIMITS = np.array([np.radians(17.0), np.radians(8.0), np.radians(15.0), 20.0, 15.0, 30.0])
# Typical spread of each channel as a fraction of its limit (drawn per seed in this range).
HEAD_SPREAD = (0.30, 0.42)
# Nodding with loudness: pitch gains this fraction of its limit per unit of slow envelope.
NOD_GAIN = 0.30

MAX_OPENING_MM = 30.0
MAX_STRETCH_MM = 8.0
MAX_BROW_MM = 10.0
CHIN_FOLLOWS_OPENING = 0.6  # the chin rides on the jaw: down 0.6 mm per mm of opening


@dataclass(frozen=True)
class MotionSample:
    """The motion at ``n`` times.

    Attributes
    ----------
    angles_rad : ndarray [shape=(n, 3)]
        pitch, yaw, roll (worker.markers signs).
    translation_mm : ndarray [shape=(n, 3)]
        Head translation in world x (subject's left), y (up), z (towards the camera).
    opening_mm, stretch_mm, brow_mm : ndarray [shape=(n,)]
        Lip opening o, lip stretch s and eyebrow raise r of docs/contracts.md.
    """

    angles_rad: np.ndarray
    translation_mm: np.ndarray
    opening_mm: np.ndarray
    stretch_mm: np.ndarray
    brow_mm: np.ndarray


def _sinusoids(
    rng: np.random.Generator,
    n_channels: int,
    *,
    n_terms: int,
    f_lo: float,
    f_hi: float,
    slope: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random sums of sinusoids with unit standard deviation per channel.

    Frequencies are log-uniform in [f_lo, f_hi] Hz, amplitudes ``~ f ** -slope`` (more slow
    sway than fast jitter, as in real head motion), phases uniform.
    """
    freqs = np.exp(rng.uniform(np.log(f_lo), np.log(f_hi), size=(n_channels, n_terms)))
    amps = freqs**-slope * rng.uniform(0.5, 1.0, size=(n_channels, n_terms))
    amps /= np.sqrt(0.5 * (amps**2).sum(axis=1, keepdims=True))  # unit std
    phases = rng.uniform(0, 2 * np.pi, size=(n_channels, n_terms))
    return freqs, amps, phases


def _eval_sinusoids(params: tuple[np.ndarray, np.ndarray, np.ndarray], t: np.ndarray) -> np.ndarray:
    freqs, amps, phases = params
    out = np.zeros((len(t), freqs.shape[0]))
    for k in range(freqs.shape[1]):  # a few terms: a loop keeps memory at O(n)
        out += amps[:, k] * np.sin(2 * np.pi * freqs[:, k] * t[:, None] + phases[:, k])
    return out


def smoothstep_ramp(t: np.ndarray, *, start_s: float, length_s: float = RAMP_S) -> np.ndarray:
    """0 before ``start_s``, ``3u^2 - 2u^3`` over the ramp, 1 after."""
    u = np.clip((np.asarray(t, float) - start_s) / length_s, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


class FaceMotion:
    """A seeded motion model of one capture (see the module doc).

    Parameters
    ----------
    rng : numpy.random.Generator
    envelope : ndarray [shape=(n_hops,)]
        Speech loudness every 10 ms (speech.loudness_envelope).
    f0 : ndarray [shape=(n_hops,)]
        F0 in Hz every 10 ms (0 = unvoiced).
    duration_s : float
    neutral_s : float
        Length of the neutral pose at the start.
    """

    def __init__(
        self,
        rng: np.random.Generator,
        *,
        envelope: np.ndarray,
        f0: np.ndarray,
        duration_s: float,
        neutral_s: float,
    ) -> None:
        self.neutral_s = float(neutral_s)
        self.duration_s = float(duration_s)
        self.head_scale = 1.0  # lowered by the renderer if a pose would leave the image
        self._head = _sinusoids(rng, 6, n_terms=7, f_lo=0.04, f_hi=1.2, slope=0.6)
        self._spread = rng.uniform(*HEAD_SPREAD, size=6) * HEAD_LIMITS
        rate = 1.0 / HOP_S
        self._hop_t = np.arange(len(envelope)) * HOP_S
        slow = lowpass(envelope, cutoff_hz=1.5, rate_hz=rate)
        self._nod = slow - (slow.mean() if len(slow) else 0.0)
        # Lips follow syllables: the envelope smoothed at 7 Hz (syllables come at ~4-5 Hz).
        self._lip = np.clip(lowpass(envelope, cutoff_hz=7.0, rate_hz=rate), 0.0, None)
        self._open_max = float(rng.uniform(20.0, MAX_OPENING_MM))
        self._stretch = _sinusoids(rng, 1, n_terms=6, f_lo=0.3, f_hi=2.5, slope=0.3)
        self._stretch_gain = float(rng.uniform(0.8, 1.4))
        self._flashes = self._draw_flashes(rng, f0)

    def _draw_flashes(self, rng: np.random.Generator, f0: np.ndarray) -> np.ndarray:
        """Eyebrow flashes ``(onset_s, amplitude_mm, rise_s, hold_s, fall_s)`` [shape=(m, 5)].

        60 % of the prominent F0 peaks raise the brows 50 ms before the peak (the thesis's
        rule links brow raises to F0 rises [thesis 4.3.4.1]); random flashes come at 0.08
        per second besides. Onsets closer than 0.8 s to the previous one are dropped.
        """
        first = self.neutral_s + 0.3
        peaks = f0_peaks(f0) - 0.05
        peaks = peaks[rng.random(len(peaks)) < 0.6]
        n_random = rng.poisson(0.08 * max(self.duration_s - first, 0.0))
        onsets = np.sort(np.concatenate([peaks, rng.uniform(first, self.duration_s, n_random)]))
        onsets = onsets[onsets >= first]
        kept: list[float] = []
        for t in onsets:
            if not kept or t - kept[-1] >= 0.8:
                kept.append(float(t))
        m = len(kept)
        return (
            np.column_stack(
                [
                    np.asarray(kept, float),
                    rng.uniform(3.0, MAX_BROW_MM, m),
                    rng.uniform(0.08, 0.15, m),
                    rng.uniform(0.30, 0.60, m),
                    rng.uniform(0.15, 0.30, m),
                ]
            )
            if m
            else np.zeros((0, 5))
        )

    @property
    def flashes(self) -> np.ndarray:
        return self._flashes.copy()

    def _brow(self, t: np.ndarray) -> np.ndarray:
        out = np.zeros(len(t))
        order = np.argsort(t)
        ts = t[order]
        for onset, amp, rise, hold, fall in self._flashes:
            lo, hi = np.searchsorted(ts, [onset, onset + rise + hold + fall])
            if lo == hi:
                continue
            u = ts[lo:hi] - onset
            shape = np.where(u < rise, 0.5 - 0.5 * np.cos(np.pi * u / rise), 1.0)
            down = np.clip((u - rise - hold) / fall, 0.0, 1.0)
            shape = shape * (0.5 + 0.5 * np.cos(np.pi * down))
            seg = order[lo:hi]
            out[seg] = np.maximum(out[seg], amp * shape)  # overlapping flashes do not add up
        return np.minimum(out, MAX_BROW_MM)

    def evaluate(self, times_s: np.ndarray) -> MotionSample:
        """The motion at ``times_s`` [shape=(n,)] seconds."""
        t = np.asarray(times_s, dtype=np.float64)
        ramp = smoothstep_ramp(t, start_s=self.neutral_s)
        raw = _eval_sinusoids(self._head, t) * self._spread
        raw[:, 0] += NOD_GAIN * HEAD_LIMITS[0] * np.interp(t, self._hop_t, self._nod)
        head = HEAD_LIMITS * np.tanh(raw / HEAD_LIMITS) * (ramp * self.head_scale)[:, None]
        lip = np.interp(t, self._hop_t, self._lip)
        opening = np.clip(self._open_max * np.clip(lip, 0.0, 1.0) ** 0.8, 0.0, MAX_OPENING_MM)
        opening *= ramp
        active = np.clip(2.0 * lip, 0.0, 1.0)
        stretch = (
            MAX_STRETCH_MM
            * np.tanh(self._stretch_gain * _eval_sinusoids(self._stretch, t)[:, 0])
            * active
            * ramp
        )
        return MotionSample(
            angles_rad=head[:, :3],
            translation_mm=head[:, 3:],
            opening_mm=opening,
            stretch_mm=stretch,
            brow_mm=self._brow(t),
        )


def deform_layout(layout_mm: np.ndarray, sample: MotionSample) -> np.ndarray:
    """The face's non-rigid motion in the head frame (docs/contracts.md's truth definition).

    Lip opening ``o`` moves lip_top up ``0.1 o``, lip_bottom down ``0.9 o``, both corners
    down ``0.4 o`` (the split of the thesis's eq. 16-19) and the chin down ``0.6 o``; the
    stretch ``s`` moves each corner outward by ``s / 2``; a brow raise ``r`` lifts the four
    eyebrow markers by ``r`` along the head's y.

    Parameters
    ----------
    layout_mm : ndarray [shape=(17, 3)]
    sample : MotionSample of n times

    Returns
    -------
    ndarray [shape=(n, 17, 3)]
    """
    o, s, r = sample.opening_mm, sample.stretch_mm, sample.brow_mm
    pts = np.repeat(layout_mm[None, :, :], len(o), axis=0)
    i = MARKER_INDEX
    pts[:, i["lip_top"], 1] += 0.1 * o
    pts[:, i["lip_bottom"], 1] -= 0.9 * o
    pts[:, i["lip_corner_left"], 1] -= 0.4 * o
    pts[:, i["lip_corner_right"], 1] -= 0.4 * o
    pts[:, i["chin"], 1] -= CHIN_FOLLOWS_OPENING * o
    pts[:, i["lip_corner_left"], 0] += 0.5 * s
    pts[:, i["lip_corner_right"], 0] -= 0.5 * s
    for name in ("brow_inner_left", "brow_inner_right", "brow_mid_left", "brow_mid_right"):
        pts[:, i[name], 1] += r
    return pts
