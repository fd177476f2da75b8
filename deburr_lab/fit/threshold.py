"""The automatic RANSAC inlier distance: robust noise estimates from second differences and from a
first fit's residuals (three robust sigmas, never below the floor).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ['estimate_threshold', 'THRESHOLD_FLOOR']


# Smallest automatic threshold, mm: about the repeatability of an LJ-X8080-class sensor (2-3 um),
# so noise-free synthetic data still gets a usable inlier band.
THRESHOLD_FLOOR = 0.003

# Automatic threshold = this many robust noise sigmas (chi-square 1 dof: 3 sigma keeps 99.7 %).
THRESHOLD_SIGMAS = 3.0

# The q-quantile of |N(0, 1)| is Phi^-1((1 + q) / 2); q = 0.1 gives 0.12566.
_NOISE_QUANTILE = 0.1

_ABS_NORMAL_Q = 0.12566134685507402

def estimate_threshold(points, sigmas=THRESHOLD_SIGMAS, floor=THRESHOLD_FLOOR):
    """First-guess inlier threshold from the raw profile, mm: ``max(sigmas * sigma_hat, floor)``.

    ``sigma_hat`` comes from second differences of z along x: for white noise of std sigma,
    ``z[i-1] - 2 z[i] + z[i+1]`` has std ``sqrt(6) sigma``, and smooth curves sampled every ~10 um
    add almost nothing. Outliers scattered among the points spoil most triples (3 per outlier),
    so instead of the median the 10 % quantile of ``|d2|`` is used (``/ 0.12566``, the 10 %
    quantile of ``|N(0, 1)|``); with heavy contamination it still overestimates, which
    :func:`ransac` corrects from the inliers' residuals (see there).

    Parameters
    ----------
    points : (N, 2) float array
        Profile points (x, z), mm.
    sigmas, floor : float
        Multiplier and lower bound (mm).

    Returns
    -------
    float
    """
    pts = np.asarray(points, dtype=float)
    if pts.shape[0] < 5:
        return float(floor)
    x = pts[:, 0]
    z = pts[:, 1]
    if np.any(x[1:] < x[:-1]):
        z = z[np.argsort(x, kind="stable")]
    d2 = np.abs(z[:-2] - 2.0 * z[1:-1] + z[2:])
    k = int(_NOISE_QUANTILE * (d2.shape[0] - 1))
    sigma = float(np.partition(d2, k)[k]) / _ABS_NORMAL_Q / math.sqrt(6.0)
    return float(max(sigmas * sigma, floor))

def _median(a):
    k = a.shape[0] // 2
    return float(np.partition(a, k)[k])

def _robust_threshold(fit, pts, idx, sigmas=THRESHOLD_SIGMAS, floor=THRESHOLD_FLOOR):
    """``max(sigmas * 1.4826 * MAD(r), floor)`` over the residuals of rows ``idx`` to ``fit.model``."""
    res = np.asarray(fit.model.residuals(take_rows(pts, idx)), float)
    sigma = 1.4826 * _median(np.abs(res - _median(res)))
    return max(sigmas * sigma, floor)

def threshold_from_inliers(fit, pts):
    """Robust threshold over the inliers' orthogonal residuals (at most ~500 of them, a strided
    subsample: the MAD of 500 normal residuals is within ~5 % of the noise, and the threshold only
    needs that)."""
    idx = np.flatnonzero(fit.inliers)
    return _robust_threshold(fit, pts, idx[:: max(1, idx.shape[0] // 500)])

def threshold_from_all(fit, pts):
    """Robust threshold over every point's residual (strided subsample of ~1,000): robust while
    fewer than half the points are outliers."""
    return _robust_threshold(fit, pts, np.arange(0, pts.shape[0], max(1, pts.shape[0] // 1000)))

def take_rows(a, sel):
    """``a[sel]`` for an (N, 2) array and a boolean or integer selection: ``np.take`` on the
    row indices is ~5x faster than numpy's fancy indexing of a 2-D array (same rows)."""
    sel = np.asarray(sel)
    return np.take(a, np.flatnonzero(sel) if sel.dtype == bool else sel, axis=0)
