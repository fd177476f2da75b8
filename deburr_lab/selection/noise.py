"""Robust scale and the sensor-noise estimate of a profile (second differences)."""
from __future__ import annotations

import math

import numpy as np

from deburr_lab import models as _models
from deburr_lab.errors import DataError

__all__ = ['estimate_noise', 'robust_scale', 'fast_median']


                           # (the noise estimate itself scatters by a few % on 3,200 points).
NOISE_FLOOR = 1e-9         # noise sigma used at least, relative to the profile's extent: exact

                           # float64 round-off of a right model is ~1e-15 of it, sensors ~1e-4.
MAD_TO_SIGMA = 1.482602218505602   # 1 / Phi^-1(3/4): MAD of a Gaussian -> its sigma

def fast_median(values):
    """``np.median`` of a 1-D float array (the same number) by one partition: without
    np.median's NaN checks and dispatch, which cost more than the selection itself on the few
    hundred residuals of a model-selection candidate."""
    v = np.asarray(values, dtype=np.float64)
    n = v.shape[0]
    if n == 0:
        return math.nan
    k = n // 2
    if n % 2:
        return float(np.partition(v, k)[k])
    part = np.partition(v, (k - 1, k))
    return 0.5 * (float(part[k - 1]) + float(part[k]))


def robust_scale(values):
    """``1.4826 * MAD``: the standard deviation of Gaussian values, robust to outliers."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        return math.nan
    return MAD_TO_SIGMA * fast_median(np.abs(v - fast_median(v)))

def estimate_noise(points):
    """Model-free noise estimate of an ordered profile, mm.

    For every interior point the signed distance of ``p_i`` from the chord ``p_{i-1} p_{i+1}``
    is ``e_i - (e_{i-1} + e_{i+1}) / 2`` plus a slowly varying curvature term, so its robust
    scale (MAD about the median, which removes the curvature) divided by ``sqrt(1.5)`` is the
    noise sigma. On an evenly sampled flat face this is the brief's "MAD of second differences of
    z / sqrt(6)"; using distances from the chord makes it independent of the slope, the sampling
    and a rotation of the profile.

    Parameters
    ----------
    points : (N, 2) array
        Profile points in scan order (N >= 3).

    Returns
    -------
    float
        Estimated noise sigma, mm (0 for a noiseless profile).
    """
    pts = _models.as_points(points, min_rows=3)
    a, b, c = pts[:-2], pts[1:-1], pts[2:]
    chord = c - a
    length = np.hypot(chord[:, 0], chord[:, 1])
    ok = length > 0
    if not ok.any():
        raise DataError(None, "estimate_noise: all points coincide")
    d = (chord[ok, 0] * (b[ok, 1] - a[ok, 1]) - chord[ok, 1] * (b[ok, 0] - a[ok, 0])) / length[ok]
    return robust_scale(d) / math.sqrt(1.5)
