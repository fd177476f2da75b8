"""Noise and the automatic RANSAC inlier distance, per profile.

- :func:`estimate_threshold`: a first guess from the raw points (second differences);
- :func:`band_sigma`: the noise sigma from a fitted model's residuals inside a band around it,
  corrected for the band's truncation - so that a threshold below the real scatter (a stale one
  carried from another profile) does not shrink the estimate it is replaced by;
- :func:`threshold_from_fit`: three such sigmas, the threshold the automatic rule converges to;
- :func:`local_noise_scale`: the noise along one profile (a shiny band of 3-5x the noise beside
  matte surface), a robust scale of second differences per block of points, for an epsilon that
  follows it.
"""
from __future__ import annotations

import math

import numpy as np

import deburr_lab.fit._noise_kernels as NK

__all__ = ['estimate_threshold', 'noise_from_differences', 'band_sigma', 'threshold_from_fit',
           'local_noise_scale', 'local_noise_scales', 'THRESHOLD_FLOOR', 'THRESHOLD_SIGMAS',
           'THRESHOLD_CAP', 'BAND_FACTOR']


# Smallest automatic threshold, mm: about the repeatability of an LJ-X8080-class sensor (2-3 um),
# so noise-free synthetic data still gets a usable inlier band.
THRESHOLD_FLOOR = 0.003

# Automatic threshold = this many robust noise sigmas (chi-square 1 dof: 3 sigma keeps 99.7 %).
THRESHOLD_SIGMAS = 3.0

# The noise is re-estimated from the residuals within BAND_FACTOR x the current threshold of the
# model: wide enough that a threshold of half the real noise still sees +-1 sigma of it (and the
# truncation correction below recovers sigma), narrow enough that burr flanks and clutter near
# the surface stay mostly out (2 x 3 sigma: 0-5 % high with 50 % outliers on the benchmark
# mix, 3 x: up to 15 %); a right threshold loses nothing to truncation.
BAND_FACTOR = 2.0

# The q-quantile of |N(0, 1)| is Phi^-1((1 + q) / 2): 0.12566 (q = 0.1), 0.31864 (0.25),
# 0.67449 (0.5). The first guess takes the 10 % quantile of |second differences|; on quantised
# heights (real SICK rows: z steps of 4.5 um) that is 0 and the 25 % and then 50 % quantiles
# stand in.
ABS_NORMAL_Q10 = 0.12566134685507402

ABS_NORMAL_Q25 = 0.31863936396437514

ABS_NORMAL_Q50 = 0.6744897501960817

_NOISE_QUANTILES = ((0.1, ABS_NORMAL_Q10), (0.25, ABS_NORMAL_Q25), (0.5, ABS_NORMAL_Q50))

# Second differences (and residuals, for a band's noise) read from a profile: a strided
# subsample of at most this many (their 10 % quantile and median are within ~8 % and ~5 % of
# the noise, and the automatic rule's rounds only need to tell 15 %; the compiled fits read
# the same subsample).
NOISE_SUBSAMPLE = 512

# Automatic threshold: rounds of "3 sigmas of the residuals in a band around the model
# (threshold_from_fit), refit from the model" after the first guess, until the threshold moves
# by at most THRESHOLD_SETTLE of itself. A first guess below the noise widens by up to
# 1 / 0.25 x BAND_FACTOR = 8x a round; one above it shrinks to the noise in one or two.
MAX_THRESHOLD_ROUNDS = 4

THRESHOLD_SETTLE = 0.15

# The first round only has to place the band: at most this many hypotheses (a first guess below
# the noise leaves few inliers and a 7-point sample's t_max at the 10,000 cap: 5-10 ms on real
# textured rows); a round that then moves the threshold runs in full.
FIRST_ROUND_TRIALS = 1000

# The automatic threshold stays below THRESHOLD_CAP x sigmas x the noise from the median of
# |second differences| (which outliers can only raise): residuals spread evenly over the band
# of a model that does not fit (a line on a curve, one face of a corner) look like noise wider
# than the band and would widen the threshold until it covers the misfit (0.41 mm on a parabola
# with 5 um noise). Real textured faces scatter by 2-3x what their second differences say (the
# texture is correlated over a few pixels: StripGroove's top face, +-0.15 mm around a line, 20
# um from second differences): 4, not 3, keeps a line on most of such a face.
THRESHOLD_CAP = 4.0


def _truncation_table(c_lo=0.25, c_hi=12.0, size=96):
    """``(rho, c)``: the median of ``|r|`` over ``|r| < B`` divided by ``B``, for Gaussian
    residuals of sigma ``B / c`` (``rho = Phi^-1(1/4 + Phi(c) / 2) / c``), on a log grid of c
    (rho decreasing). Computed once at import from math.erf (Phi) and bisection (Phi^-1)."""
    def phi(v):
        return 0.5 * (1.0 + math.erf(v / math.sqrt(2.0)))

    def phi_inv(p):
        lo, hi = -10.0, 10.0
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if phi(mid) < p:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    c = np.geomspace(c_lo, c_hi, size)
    rho = np.array([phi_inv(0.25 + 0.5 * phi(v)) / v for v in c])
    return rho, c


#: rho(c) of :func:`band_sigma` (rho decreasing in c), and the same in increasing rho (for
#: np.interp).
TRUNC_RHO, TRUNC_C = _truncation_table()

TRUNC_RHO_ASC = np.ascontiguousarray(TRUNC_RHO[::-1])

TRUNC_C_ASC = np.ascontiguousarray(TRUNC_C[::-1])


def estimate_threshold(points, sigmas=THRESHOLD_SIGMAS, floor=THRESHOLD_FLOOR):
    """First-guess inlier threshold from the raw profile, mm: ``max(sigmas * sigma_hat, floor)``.

    ``sigma_hat`` comes from second differences of z along x: for white noise of std sigma,
    ``z[i-1] - 2 z[i] + z[i+1]`` has std ``sqrt(6) sigma``, and smooth curves sampled every ~10 um
    add almost nothing. Outliers scattered among the points spoil most triples (3 per outlier),
    so instead of the median the 10 % quantile of ``|d2|`` is used (``/ 0.12566``, the 10 %
    quantile of ``|N(0, 1)|``; the 25 % or 50 % quantile when it is 0 on quantised heights);
    with heavy contamination it still overestimates, which :func:`ransac` corrects from the
    fit's residuals (:func:`threshold_from_fit`).

    Parameters
    ----------
    points : (N, 2) float array
        Profile points (x, z), mm.
    sigmas, floor : float
        Multiplier and lower bound (mm).

    Returns
    -------
    float

    Examples
    --------
    >>> x = np.linspace(0.0, 30.0, 3000)
    >>> z = np.random.default_rng(0).normal(0.0, 0.005, x.size)
    >>> round(estimate_threshold(np.column_stack((x, z))), 3)     # 3 x 5 um
    0.015
    """
    sigma, _ = noise_from_differences(points)
    return float(max(sigmas * sigma, floor))


def noise_from_differences(points):
    """``(sigma_q, sigma_median)``, mm: the noise from second differences of z along x (see
    :func:`estimate_threshold`) - from their 10 % quantile (25 %, 50 % when it is 0: quantised
    heights), and from their median (a bound that scattered outliers can only raise). Both 0
    for fewer than 5 points."""
    pts = np.asarray(points, dtype=float)
    if pts.shape[0] < 5:
        return 0.0, 0.0
    x = pts[:, 0]
    z = pts[:, 1]
    if np.any(x[1:] < x[:-1]):
        z = z[np.argsort(x, kind="stable")]
    d2 = np.abs(z[:-2] - 2.0 * z[1:-1] + z[2:])
    d2 = d2[:: max(1, d2.shape[0] // NOISE_SUBSAMPLE)]
    m = d2.shape[0] - 1
    ks = [int(q * m) for q, _ in _NOISE_QUANTILES]
    part = np.partition(d2, ks)
    scale = 1.0 / math.sqrt(6.0)
    med = float(part[ks[-1]]) / _NOISE_QUANTILES[-1][1] * scale
    for k, (_, absq) in zip(ks, _NOISE_QUANTILES):
        if part[k] > 0.0:
            return float(part[k]) / absq * scale, med
    return 0.0, med


def band_sigma(residuals, band):
    """Noise sigma from residuals to a fitted model, counting only those within ``band`` of it.

    The median of ``|r|`` over ``|r| < band`` is matched to that of a Gaussian truncated at
    ``band`` (:data:`TRUNC_RHO`): for ``band`` >> sigma it is the usual ``median |r| / 0.6745``;
    for a band of about the noise or less the truncated median would say far less than the noise
    - the bias of a MAD over the inliers of a too-small threshold -, and the correction undoes
    it. Residuals spread evenly over the band (noise at least as wide as the band) give
    ``band / 0.25`` (a lower bound; the caller widens the band and looks again).

    Parameters
    ----------
    residuals : (N,) float array
        Signed distances to the model, mm (all points: the band picks).
    band : float
        Half-width of the band, mm.

    Returns
    -------
    float
        Sigma, mm; NaN with fewer than 5 residuals inside the band.

    Examples
    --------
    >>> r = np.random.default_rng(1).normal(0.0, 0.01, 20000)
    >>> round(band_sigma(r, 0.1), 3), round(band_sigma(r, 0.02), 3)   # band 10 and 2 sigma
    (0.01, 0.01)
    """
    r = np.abs(np.asarray(residuals, dtype=float))
    band = float(band)
    a = r[r < band]
    if a.shape[0] < 5 or not band > 0.0:
        return math.nan
    k = a.shape[0] // 2
    med = float(np.partition(a, k)[k])
    return _sigma_from_ratio(med / band, band)



def _sigma_from_ratio(rho, band):
    if rho >= TRUNC_RHO_ASC[-1]:
        return band / TRUNC_C_ASC[-1]
    if rho <= TRUNC_RHO_ASC[0]:
        return rho * band / ABS_NORMAL_Q50
    return band / float(np.interp(rho, TRUNC_RHO_ASC, TRUNC_C_ASC))


def threshold_from_fit(model, points, threshold, sigmas=THRESHOLD_SIGMAS,
                       floor=THRESHOLD_FLOOR, max_points=NOISE_SUBSAMPLE, cap=math.inf):
    """``clip(sigmas * band_sigma(r, BAND_FACTOR * threshold), floor, cap)`` over the residuals
    of ``points`` (a strided subsample of at most ``max_points``: the median of 1,000 residuals
    is within ~4 % of the noise) to ``model``; ``threshold`` itself when the band is empty."""
    pts = np.asarray(points, dtype=float)
    step = max(1, pts.shape[0] // max_points)
    res = np.asarray(model.residuals(pts[::step]), float)
    sigma = band_sigma(res, BAND_FACTOR * float(threshold))
    if not math.isfinite(sigma):
        return float(threshold)
    return float(max(min(sigmas * sigma, cap), floor))


# Points per block of :func:`local_noise_scale` (its resolution along the profile; the median of
# 128 |residuals| is within ~11 % of the noise), and the half-width, in points, of the chord
# that gives the local slope.
LOCAL_BLOCK = 128

LOCAL_SLOPE_HALF = 8


def local_noise_scale(points, block=LOCAL_BLOCK, floor=0.0):
    """Noise sigma along one profile: (N,) mm, a robust scale per block of points.

    For each interior point, its vertical distance from the straight line through its two
    neighbours (``z_i`` minus their linear interpolation at ``x_i``) is divided by that
    distance's standard deviation for independent z-noise of sigma 1 (``sqrt(1 + w1**2 +
    w2**2)`` with the interpolation weights; sqrt(1.5) for even spacing) and turned into an
    orthogonal distance by ``cos`` of the local slope (from a chord of 2 x LOCAL_SLOPE_HALF
    points, so that noise comparable to the point spacing - a shiny band's 20-50 um over 10 um
    columns - does not tilt it). Per block of ``block`` points the median of their absolute
    values gives the block's sigma (``/ 0.6745``); the largest of each block and its two
    neighbours is kept (a block across a band's edge does not lower the band's scale), and the
    values are interpolated linearly between block centres. The burr stage can use ``k *
    local_noise_scale(...)`` as a local epsilon.

    Parameters
    ----------
    points : (N, 2) float array
        Profile points in scan order (N >= 3).
    block : int
        Points per block (>= 8).
    floor : float
        Smallest sigma returned, mm.

    Returns
    -------
    (N,) float array

    Examples
    --------
    >>> x = np.linspace(0.0, 30.0, 3000)
    >>> noise = np.where((x > 10) & (x < 20), 0.02, 0.005)      # a shiny band, 4x the noise
    >>> z = np.random.default_rng(2).normal(0.0, 1.0, x.size) * noise
    >>> s = local_noise_scale(np.column_stack((x, z)))
    >>> [round(float(np.median(s[m]) / sd), 1) for m, sd in ((x < 8, 0.005),
    ...                                                     ((x > 12) & (x < 18), 0.02))]
    [1.2, 1.1]

    (10-20 % above the noise: the largest of three blocks' estimates, a conservative epsilon.)
    """
    pts = np.asarray(points, dtype=float)
    n = pts.shape[0]
    if n < 3:
        return np.full(n, max(floor, 0.0))
    out = np.empty(n)
    NK.local_scale(np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1]),
                   max(8, int(block)), int(LOCAL_SLOPE_HALF), ABS_NORMAL_Q50, float(floor), out)
    return out


def local_noise_scales(x, z, n_valid, block=LOCAL_BLOCK, floor=0.0, relative=False):
    """:func:`local_noise_scale` of every profile of a packed batch, in one compiled call.

    Parameters
    ----------
    x, z : (N, M) float arrays
        Profile ``i``'s points in ``[:n_valid[i]]`` of its row, in scan order (for the burr
        stage: its points' x and their oriented distances).
    n_valid : (N,) int
    block, floor :
        As for :func:`local_noise_scale`.
    relative : bool
        Divide each profile's scale by its median (the shape of the noise along the profile:
        1 at its typical level; what :func:`deburr_lab.burrs.find_burrs` takes as
        ``local_scale``).

    Returns
    -------
    (N, M) float array
        NaN past ``n_valid[i]``, and on profiles of fewer than 3 points.

    Examples
    --------
    >>> x = np.tile(np.linspace(0.0, 30.0, 3000), (2, 1))
    >>> z = np.random.default_rng(2).normal(0.0, 1.0, x.shape) * np.where(x > 20, 0.02, 0.005)
    >>> s = local_noise_scales(x, z, np.array([3000, 2]), relative=True)
    >>> round(float(np.median(s[0, 2400:])), 1), bool(np.isnan(s[1]).all())
    (3.6, True)

    (The band has 4x the noise; the typical level is read ~10 % high - the largest of three
    blocks' estimates.)
    """
    xs = np.ascontiguousarray(x, dtype=np.float64)
    zs = np.ascontiguousarray(z, dtype=np.float64)
    out = np.empty(xs.shape)
    NK.local_scales(xs, zs, np.ascontiguousarray(n_valid, dtype=np.int64), max(8, int(block)),
                    int(LOCAL_SLOPE_HALF), ABS_NORMAL_Q50, float(floor), bool(relative), out)
    return out


def take_rows(a, sel):
    """``a[sel]`` for an (N, 2) array and a boolean or integer selection: ``np.take`` on the
    row indices is ~5x faster than numpy's fancy indexing of a 2-D array (same rows)."""
    sel = np.asarray(sel)
    return np.take(a, np.flatnonzero(sel) if sel.dtype == bool else sel, axis=0)
