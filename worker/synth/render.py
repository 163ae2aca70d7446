"""Drawing synthetic infrared frames: marker blobs, a faint face glow and sensor noise.

A marker is a Gaussian spot of standard deviation ``sigma`` integrated over each pixel's
area (so its intensity-weighted centroid is its true centre), evaluated only in a small
window around the centre. Motion blur averages the spot over the sub-frame positions of the
exposure. Pixel (column i, row j) has its centre at ``(i, j)``.
"""

from __future__ import annotations

import numpy as np
from scipy.special import erf

BACKGROUND_LEVEL = 5.0  # grey level of the dark IR background
GLOW_PEAK = 14.0  # faint skin reflection of the IR light: far below any marker threshold


def _pixel_profile(
    centre: np.ndarray, origin: np.ndarray, sigma: np.ndarray, width: int
) -> np.ndarray:
    """Share of a 1-D Gaussian falling in each of ``width`` pixels from ``origin``.

    Parameters
    ----------
    centre : ndarray [shape=(...)]
        Spot centre (px); ``origin`` and ``sigma`` broadcast against it.

    Returns
    -------
    ndarray [shape=(..., width)]
    """
    edges = origin[..., None] + np.arange(width + 1) - 0.5
    z = (edges - centre[..., None]) / (np.sqrt(2.0) * sigma[..., None])
    cdf = 0.5 * erf(z)
    return np.diff(cdf, axis=-1)


def blob_patches(
    centres_px: np.ndarray, *, sigma_px: np.ndarray, peak: np.ndarray, half_px: int
) -> tuple[np.ndarray, np.ndarray]:
    """Windows of blurred marker spots.

    Parameters
    ----------
    centres_px : ndarray [shape=(n, k, 2)]
        ``k`` sub-frame positions (x, y) of each of ``n`` spots; the spot is their average.
    sigma_px : ndarray [shape=(n,)]
        Spot size (standard deviation, px).
    peak : ndarray [shape=(n,)]
        Peak grey level of a still spot.
    half_px : int
        The window is ``2 * half_px + 1`` pixels wide, centred on the rounded mean position.

    Returns
    -------
    origins : ndarray [shape=(n, 2), dtype=int64]
        Top-left pixel (x0, y0) of each window.
    patches : ndarray [shape=(n, w, w), dtype=float32]
        Grey levels to add, ``w = 2 * half_px + 1``.
    """
    c = np.asarray(centres_px, dtype=np.float64)
    w = 2 * half_px + 1
    origins = np.rint(c.mean(axis=1)).astype(np.int64) - half_px
    sig = np.asarray(sigma_px, dtype=np.float64)[:, None]
    gx = _pixel_profile(c[..., 0], origins[:, None, 0].astype(float), sig, w)  # (n, k, w)
    gy = _pixel_profile(c[..., 1], origins[:, None, 1].astype(float), sig, w)
    # A continuous spot A exp(-r^2 / 2 sigma^2) holds A 2 pi sigma^2 in total.
    amp = np.asarray(peak, float) * 2.0 * np.pi * np.asarray(sigma_px, float) ** 2 / c.shape[1]
    patches = np.einsum("nky,nkx->nyx", gy, gx) * amp[:, None, None]
    return origins, patches.astype(np.float32)


def add_patch(image: np.ndarray, origin: np.ndarray, patch: np.ndarray) -> None:
    """Add ``patch`` [shape=(h, w)] into ``image`` at ``origin`` (x0, y0), clipped at the edges."""
    x0, y0 = int(origin[0]), int(origin[1])
    h, w = patch.shape
    H, W = image.shape
    xa, ya = max(x0, 0), max(y0, 0)
    xb, yb = min(x0 + w, W), min(y0 + h, H)
    if xa >= xb or ya >= yb:
        return
    image[ya:yb, xa:xb] += patch[ya - y0 : yb - y0, xa - x0 : xb - x0]


class NoiseBank:
    """Gaussian sensor noise for whole frames at almost no cost per frame.

    Holds two frames' worth of N(0, sigma^2) samples; each frame takes a contiguous window
    at a random offset (a view, no copy). Neighbouring frames get differently shifted noise,
    which no tracker can tell from fresh noise, and drawing ~300k normals per frame (the
    slowest step otherwise) is avoided.
    """

    def __init__(self, rng: np.random.Generator, *, height: int, width: int, sigma: float) -> None:
        self._rng = rng
        self._n = height * width
        self._shape = (height, width)
        self._buffer = rng.normal(0.0, sigma, size=2 * self._n).astype(np.float32)

    def take(self) -> np.ndarray:
        """A noise frame [shape=(height, width), float32], read-only view."""
        offset = int(self._rng.integers(0, self._n))
        return self._buffer[offset : offset + self._n].reshape(self._shape)


def glow(
    image: np.ndarray,
    *,
    centre_px: tuple[float, float],
    radii_px: tuple[float, float],
    peak: float = GLOW_PEAK,
) -> None:
    """Write the dark background plus a faint elliptic face glow into ``image`` (float32)."""
    H, W = image.shape
    gx = np.exp(-0.5 * ((np.arange(W, dtype=np.float32) - centre_px[0]) / radii_px[0]) ** 2)
    gy = np.exp(-0.5 * ((np.arange(H, dtype=np.float32) - centre_px[1]) / radii_px[1]) ** 2)
    np.multiply.outer(gy * np.float32(peak), gx, out=image)
    image += np.float32(BACKGROUND_LEVEL)


def to_uint8(image: np.ndarray) -> np.ndarray:
    """Round and saturate a float frame to 8-bit grey (the sensor clips at 255)."""
    np.clip(image, 0.0, 255.0, out=image)
    image += 0.5
    return image.astype(np.uint8)
