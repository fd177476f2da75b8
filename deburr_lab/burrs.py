"""Burr detection on one profile: the oriented sign test of the paper's Section 2.3.

A fitted boundary model ``f`` (any :mod:`deburr_lab.models` curve) splits the section plane in two.
The sign of ``f`` at the sensor decides which side is the environment (Fig. 5a): the model is flipped
so that the sensor side is positive and the workpiece is where ``f <= 0``. For a boundary made of
several segments, the workpiece is where every ``f_i <= 0`` (Fig. 5b, :func:`workpiece_region`).
A point with ``f > epsilon`` is material where there should be none: a burr (Fig. 6).

Rules used here (and reported with every result):

- ``epsilon="auto"``: ``eps = k * max(sigma, sensor_precision)`` with ``k = 3`` and
  ``sigma = 1.4826 * MAD`` of the fit's inlier residuals (the robust scale of the noise; 1.4826 makes
  the MAD a consistent estimate of a normal standard deviation). The sensor precision (1 sigma, mm)
  is a floor so that quantised or synthetic noise-free data do not get ``eps = 0``.
- Exceedances (``f > eps``) are chained along the profile (valid points in input order, dropouts
  skipped: a dropout is never a burr). Chains separated by at most ``max_gap`` points below ``eps``
  are merged. A chain with at least ``min_points`` exceedances is a burr segment; shorter chains
  are isolated spikes (sensor outliers, reflections), reported apart.
- With an automatic epsilon each burr chain is re-tested against the noise measured beside it
  (:func:`beside_noise`: at least ``min_points`` of its points above ``k`` times the noise of
  its neighbours, where that is larger); a chain that is noise goes with the spikes.
  ``find_burrs(significance=False)`` keeps the paper's rule alone.
- The decision (:class:`BurrTest`): under H0 (no burr) each valid point exceeds ``eps`` independently
  with ``p0 = P(N(0, sigma) > eps)``. The statistic is the longest run of consecutive exceedances
  inside a burr segment; its p-value ``P(longest run >= L)`` uses the Poisson clumping approximation
  ``1 - exp(-p0**L * (1 + (n - L) * (1 - p0)))`` (Arratia, Gordon & Waterman 1990; exact to within
  a few per cent when the p-value is small, see ``tests/test_burrs.py``). A profile has a burr when
  it has a burr segment and ``pvalue < alpha`` (default 0.01).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from deburr_lab import _burr_kernels as K
from deburr_lab.errors import DataError
from deburr_lab.fit.threshold import band_sigma

__all__ = [
    "BurrSegment", "BurrTest", "BurrResult", "default_sensor", "orientation", "oriented_distance",
    "robust_scale", "auto_epsilon", "workpiece_region", "detect_burrs", "longest_run_pvalue",
    "plant_bumps", "detect", "EPS_K", "SENSOR_PRECISION", "MIN_POINTS", "MAX_GAP", "ALPHA",
    "find_burrs", "segment_areas", "BurrArrays", "SegmentTable", "check_eps", "eps_rule",
    "burr_result", "exceedance_probability", "second_levels", "LEVEL_SHARE", "LEVEL_SIGMAS",
    "LEVEL_SPREAD", "edge_flags", "beside_noise", "BESIDE_WINDOW", "SPIKE_GROSS",
]

# k in eps = k * sigma: 3 sigma keeps a single noise point above eps at p0 = 0.00135 (one-sided),
# and four in a row (min_points) at ~3e-12 per position.
EPS_K = 3.0
# 1-sigma precision floor of the sensor, mm: 1 um, twice the 0.5 um repeatability of the paper's
# Keyence LJ-X8080. It only matters for (nearly) noise-free data; real profile noise is 2-10 um.
SENSOR_PRECISION = 0.001
# MAD -> standard deviation for normal noise: 1 / Phi^-1(3/4).
MAD_TO_SIGMA = 1.482602218505602
# A burr has at least this many points above epsilon (four noise points in a row above 3 sigma:
# ~3e-12 per position); chains closer than MAX_GAP points below epsilon are one chain; the burr
# test decides at level ALPHA.
MIN_POINTS = 4
MAX_GAP = 2
ALPHA = 0.01
# A second level (issue 13 req. 5): burr points at one height - within LEVEL_SPREAD of their
# median, which is beyond LEVEL_SIGMAS noise sigmas - on at least LEVEL_SHARE of a profile's valid
# points are a face the model does not describe (a step, a plate on a base), not a burr. The
# height test alone cannot tell a level from a flat-topped burr (a 0.8 mm box burr in a 9.5 mm plan
# region is 8 % of its points, tests/test_explorer.py), so the share is a fifth: the world
# generator's steps and plates leave 28-72 % of the points on the other level, a burr a few
# per cent; its ribs (1-4 mm, 3-11 %) stay burrs. 30 % of clutter spread over +-6 mm puts 20 % of
# its points within 25 % of their median height, within 5 % far fewer (tests/test_engine.py).
LEVEL_SHARE = 0.2
# Reference points on each side of a burr chain for its re-test against the noise beside it
# (beside_noise): the engine's local-scale block (fit.threshold.LOCAL_BLOCK) split in two, about
# 0.6 mm at the LJ-X8080's pitch - narrower than a shiny band (1-6 mm), and the median of
# 128 |distances| is within ~11 % of the noise.
BESIDE_WINDOW = 64
# A run of consecutive exceedances all beyond this many epsilons (9 noise sigmas: 1e-19 for one
# noise point) is no noise; alone in a chain and shorter than MIN_POINTS it is a sensor spike
# (beside_noise). On the world generator the spike runs that chained with one noise point stood
# 13-290 sigmas high (8 of the 11 false segments left in 800 clean profiles).
SPIKE_GROSS = 3.0
LEVEL_SIGMAS = 10.0
LEVEL_SPREAD = 0.05


@dataclass(frozen=True)
class BurrSegment:
    """One burr: a chain of points above epsilon along the profile.

    Attributes
    ----------
    x_start, x_end : float
        Smallest and largest x of the points above epsilon, mm.
    height_mm : float
        Largest oriented distance above the nominal contour, mm.
    area_mm2 : float
        Cross-section area between the points and the nominal contour (trapezoid rule over the
        arc length of the foot points, distances clipped at 0), mm^2.
    start, stop : int
        Input rows of the first and last point of the chain (inclusive).
    n_points : int
        Points above epsilon in the chain.
    """

    x_start: float
    x_end: float
    height_mm: float
    area_mm2: float
    start: int
    stop: int
    n_points: int

    def to_dict(self):
        """The CLI's burr entry: ``{"x_start", "x_end", "height_mm", "area_mm2"}`` (floats)."""
        return {"x_start": float(self.x_start), "x_end": float(self.x_end),
                "height_mm": float(self.height_mm), "area_mm2": float(self.area_mm2)}


@dataclass(frozen=True)
class BurrTest:
    """Decision whether a profile has a burr, in the style of ``scipy.stats.binomtest``.

    Attributes
    ----------
    statistic : int
        Longest run of consecutive points above epsilon inside a burr segment (0 if none).
    n : int
        Valid points tested.
    n_exceed : int
        Points above epsilon (burrs and spikes).
    p0 : float
        Probability of one noise point above epsilon under H0.
    pvalue : float
        ``P(longest run >= statistic)`` under H0 (1.0 when there is no burr segment).
    alpha : float
        Level of the decision.
    burr_present : bool
        ``statistic > 0 and pvalue < alpha``.
    """

    statistic: int
    n: int
    n_exceed: int
    p0: float
    pvalue: float
    alpha: float
    burr_present: bool

    def __repr__(self):
        return (f"BurrTest(statistic={self.statistic}, n={self.n}, n_exceed={self.n_exceed}, "
                f"p0={self.p0:.3g}, pvalue={self.pvalue:.3g}, burr_present={self.burr_present})")

    def ci(self, confidence_level=0.95):
        """Clopper-Pearson interval of the fraction of points above epsilon.

        Returns
        -------
        ci : scipy.stats._result_classes.ConfidenceInterval
            ``low``, ``high``; compare with ``p0`` (the fraction expected from noise alone).
        """
        from scipy.stats import binomtest

        if self.n == 0:
            raise ValueError("no valid points: the interval is undefined")
        return binomtest(self.n_exceed, self.n).proportion_ci(confidence_level=confidence_level)

    def to_dict(self):
        return {"statistic": int(self.statistic), "n": int(self.n), "n_exceed": int(self.n_exceed),
                "p0": float(self.p0), "pvalue": float(self.pvalue), "alpha": float(self.alpha),
                "burr_present": bool(self.burr_present)}


@dataclass(frozen=True)
class BurrResult:
    """Burrs of one profile. Per-row arrays have the length of the input (dropouts included).

    Attributes
    ----------
    mask : (M,) bool
        Point is burr (above epsilon, in a burr segment). Never true at a dropout.
    spikes : (M,) bool
        Point is above epsilon in an isolated chain shorter than ``min_points``.
    distance : (M,) float
        Oriented distance to the nominal, mm (+ on the sensor side), NaN at dropouts.
    segments : tuple of BurrSegment
    eps : float
        Epsilon used, mm.
    eps_rule : str
        How epsilon was set ("auto: 3 * max(1.4826 MAD, sensor precision)" or "user").
    sigma : float
        Robust noise scale of the residuals (1.4826 MAD), mm.
    sign : int
        +1 or -1: the factor applied to the model's own residuals (:func:`orientation`).
    sensor : (2,) tuple of float
    test : BurrTest
    """

    mask: np.ndarray
    spikes: np.ndarray
    distance: np.ndarray
    segments: tuple
    eps: float
    eps_rule: str
    sigma: float
    sign: int
    sensor: tuple
    test: BurrTest = field(repr=False)

    @property
    def burr_present(self):
        return self.test.burr_present

    @property
    def pvalue(self):
        return self.test.pvalue

    def __repr__(self):
        return (f"BurrResult(n_burrs={len(self.segments)}, burr_points={int(self.mask.sum())}, "
                f"spikes={int(self.spikes.sum())}, eps={self.eps:.4g}, sign={self.sign:+d}, "
                f"{self.test!r})")

    def to_dict(self):
        return {"mask": self.mask.astype(int).tolist(), "spikes": self.spikes.astype(int).tolist(),
                "distance": [None if not np.isfinite(d) else float(d) for d in self.distance],
                "segments": [s.to_dict() for s in self.segments], "eps": float(self.eps),
                "eps_rule": self.eps_rule, "sigma": float(self.sigma), "sign": int(self.sign),
                "sensor": [float(v) for v in self.sensor], "test": self.test.to_dict()}


def _as_points(points):
    points = np.asarray(points, dtype=float)
    if points.ndim == 1 and points.shape[0] == 2:
        points = points[None, :]
    if points.ndim != 2 or points.shape[1] != 2:
        raise DataError(None, f"points must be an (N, 2) array of (x, z), got shape {points.shape}")
    return points


def default_sensor(points):
    """Sensor position used when none is given: above the profile (+z), as for a sensor looking down.

    Parameters
    ----------
    points : (N, 2) array
        Valid profile points.

    Returns
    -------
    sensor : (2,) tuple of float
        ``(mean x, max z + max(x span, z span, 10 mm))``: high enough to be outside any convex
        boundary fitted to the points, close enough that polynomials are still evaluated near the data.
    """
    points = _as_points(points)
    points = points[np.all(np.isfinite(points), axis=1)]
    if len(points) == 0:
        raise DataError(None, "no valid points: cannot place a default sensor")
    span = max(float(np.ptp(points[:, 0])), float(np.ptp(points[:, 1])), 10.0)
    return (float(points[:, 0].mean()), float(points[:, 1].max() + span))


def orientation(model, sensor):
    """Factor (+1 or -1) that makes the model's signed distance positive on the sensor side (Fig. 5a).

    Parameters
    ----------
    model : CurveModel
        Fitted boundary with ``residuals(points)``.
    sensor : (2,) array_like
        Sensor position ``(x, z)`` in profile coordinates, mm.

    Returns
    -------
    sign : int
        ``+1`` if ``model.residuals(sensor) > 0`` else ``-1``.

    Raises
    ------
    DataError
        If the sensor lies on the boundary (its side is undefined).

    Examples
    --------
    A line's own convention is positive above; a sensor below flips it:

    >>> from types import SimpleNamespace
    >>> import numpy as np
    >>> flat = SimpleNamespace(residuals=lambda p: np.asarray(p, float)[:, 1])   # z = 0
    >>> orientation(flat, (0.0, 50.0)), orientation(flat, (0.0, -50.0))
    (1, -1)
    """
    sensor = _as_points(sensor)
    value = float(np.asarray(model.residuals(sensor), dtype=float).ravel()[0])
    if not math.isfinite(value) or abs(value) < 1e-12:
        raise DataError(None, f"sensor {tuple(sensor[0].tolist())} lies on the fitted boundary: "
                              "its side is undefined")
    return 1 if value > 0 else -1


def oriented_distance(model, points, sensor):
    """Signed orthogonal distance of ``points`` to ``model``, positive on the sensor side, mm.

    Parameters
    ----------
    model : CurveModel
    points : (N, 2) array
    sensor : (2,) array_like

    Returns
    -------
    distance : (N,) float
    """
    return orientation(model, sensor) * np.asarray(model.residuals(_as_points(points)), dtype=float)


def robust_scale(residuals):
    """``1.4826 * median(|r - median(r)|)`` of the finite residuals (0.0 when there are none), mm."""
    r = np.asarray(residuals, dtype=float).ravel()
    r = r[np.isfinite(r)]
    if r.size == 0:
        return 0.0
    return float(MAD_TO_SIGMA * np.median(np.abs(r - np.median(r))))


def auto_epsilon(residuals, sensor_precision=SENSOR_PRECISION, k=EPS_K):
    """Allowable boundary error from the noise: ``k * max(1.4826 * MAD(residuals), sensor_precision)``.

    Parameters
    ----------
    residuals : (N,) array
        Residuals of the fit's inliers, mm (the paper's "residual plot error values").
    sensor_precision : float, optional
        One-sigma precision of the sensor, mm (the floor).
    k : float, optional
        Multiple of the noise scale (3 by default).

    Returns
    -------
    eps : float, mm

    Examples
    --------
    >>> r = np.random.default_rng(0).normal(0, 0.05, 20000)
    >>> round(auto_epsilon(r), 2)          # ~3 * 0.05
    0.15
    >>> auto_epsilon(np.zeros(10))         # noise-free: the sensor floor
    0.003
    """
    if sensor_precision < 0 or k <= 0:
        raise ValueError("sensor_precision must be >= 0 and k > 0")
    return float(k * max(robust_scale(residuals), float(sensor_precision)))


def workpiece_region(models, points, sensor, eps=0.0):
    """Points inside the workpiece of a boundary made of several segments (Fig. 5b).

    Each model is oriented on its own with the sensor; the workpiece is where every oriented
    ``f_i <= eps``.

    Parameters
    ----------
    models : sequence of CurveModel or of (CurveModel, x_range)
        Boundary segments (an ``x_range`` entry, as a region plan gives it, is accepted and ignored:
        the half-spaces of Fig. 5b extend beyond their segment).
    points : (N, 2) array
    sensor : (2,) array_like
    eps : float, optional
        Tolerance, mm.

    Returns
    -------
    inside : (N,) bool
    """
    points = _as_points(points)
    inside = np.ones(len(points), dtype=bool)
    for entry in models:
        model = entry[0] if isinstance(entry, tuple) else entry
        inside &= oriented_distance(model, points, sensor) <= eps
    return inside


def longest_run_pvalue(length, n, p0):
    """``P(longest run of successes >= length)`` in ``n`` Bernoulli(``p0``) trials.

    Poisson clumping approximation (Arratia, Gordon & Waterman, Ann. Stat. 1990): the number of
    runs of at least ``length`` is about Poisson with mean ``p0**L * (1 + (n - L) * (1 - p0))``.
    """
    if length <= 0:
        return 1.0
    if length > n:
        return 0.0
    if p0 <= 0.0:
        return 0.0
    if p0 >= 1.0:
        return 1.0
    log_term = length * math.log(p0)
    lam = math.exp(log_term) * (1.0 + (n - length) * (1.0 - p0)) if log_term > -745 else 0.0
    return float(-math.expm1(-lam))


def check_eps(eps):
    """The user's epsilon as a float, or NaN for ``"auto"``; DataError for anything else."""
    if isinstance(eps, str):
        if eps != "auto":
            raise DataError(None, f"eps must be a number of mm or 'auto', got {eps!r}")
        return math.nan
    try:
        value = float(eps)
    except (TypeError, ValueError):
        raise DataError(None, f"eps must be a number of mm or 'auto', got {eps!r}") from None
    if not math.isfinite(value) or value < 0:
        raise DataError(None, f"eps must be a finite number >= 0, got {eps!r}")
    return value


def eps_rule(eps, k=EPS_K, sensor_precision=SENSOR_PRECISION):
    """How epsilon was set, in words (``BurrResult.eps_rule``)."""
    if isinstance(eps, str) or eps != eps:
        return (f"auto: {k:g} * max(1.4826 MAD(inlier residuals), sensor precision "
                f"{sensor_precision:g} mm)")
    return "user"


@dataclass(frozen=True, repr=False)
class SegmentTable:
    """The burr segments of a batch of profiles, one row per segment, in profile order.

    Attributes
    ----------
    profile : (C,) int
        Profile (row of the batch) of each segment.
    first, last : (C,) int
        Its first and last point, as indices into the profile's valid points.
    n_points : (C,) int
        Points above epsilon in it.
    x_start, x_end, height, area : (C,) float
        As :class:`BurrSegment` (``area`` NaN until :func:`segment_areas` filled it).
    """

    profile: np.ndarray
    first: np.ndarray
    last: np.ndarray
    n_points: np.ndarray
    x_start: np.ndarray
    x_end: np.ndarray
    height: np.ndarray
    area: np.ndarray

    def __len__(self):
        return int(self.profile.shape[0])

    def rows_of(self, i):
        """``slice`` of the rows of profile ``i``."""
        lo, hi = np.searchsorted(self.profile, [i, i + 1])
        return slice(int(lo), int(hi))

    def point_rows(self, rows):
        """``(offsets (K + 1,), points (P, 2))`` of the segments ``rows``: their points
        ``first .. last`` one after the other, as ``(profile, point)`` pairs, segment ``k``'s at
        ``offsets[k]:offsets[k + 1]``."""
        rows = np.asarray(rows, dtype=np.int64)
        n = self.last[rows] - self.first[rows] + 1
        offsets = np.r_[0, np.cumsum(n)]
        prof = np.repeat(self.profile[rows], n)
        point = np.repeat(self.first[rows] - offsets[:-1], n) + np.arange(offsets[-1])
        return offsets, np.column_stack([prof, point])


@dataclass(frozen=True, repr=False)
class BurrArrays:
    """The burr stage of a batch of profiles (:func:`find_burrs`), as arrays.

    Points are a profile's valid points in order (``[:n_valid[i]]`` of each row).

    Attributes
    ----------
    eps, sigma : (N,) float
        Epsilon used and robust noise scale, mm.
    flags : (N, M) uint8
        Per point: ``INLIER`` (1, input), ``BURR`` (2), ``SPIKE`` (4).
    longest, n_burrs, n_exceed, n_spikes : (N,) int
        Longest run of exceedances in a burr segment, burr segments, points above epsilon, spike
        points.
    segments : SegmentTable
    n_valid : (N,) int
    p0, pvalue : (N,) float
        The burr test (:class:`BurrTest`): noise exceedance probability (NaN where a profile
        has no burr segment: :meth:`test` computes it) and p-value.
    present : (N,) bool
    alpha : float
    """

    eps: np.ndarray
    sigma: np.ndarray
    flags: np.ndarray
    longest: np.ndarray
    n_burrs: np.ndarray
    n_exceed: np.ndarray
    n_spikes: np.ndarray
    segments: SegmentTable
    n_valid: np.ndarray
    p0: np.ndarray
    pvalue: np.ndarray
    present: np.ndarray
    alpha: float

    def burr(self, i):
        """(n_valid,) bool: the burr points of profile ``i``."""
        return (self.flags[i, : self.n_valid[i]] & K.BURR) != 0

    def spikes(self, i):
        """(n_valid,) bool: the spike points of profile ``i``."""
        return (self.flags[i, : self.n_valid[i]] & K.SPIKE) != 0

    def test(self, i):
        """The :class:`BurrTest` of profile ``i``."""
        p0 = float(self.p0[i])
        if p0 != p0:
            p0 = exceedance_probability(float(self.eps[i]), float(self.sigma[i]))
        return BurrTest(statistic=int(self.longest[i]), n=int(self.n_valid[i]),
                        n_exceed=int(self.n_exceed[i]), p0=p0,
                        pvalue=float(self.pvalue[i]), alpha=float(self.alpha),
                        burr_present=bool(self.present[i]))

    def segment_list(self, i, rows=None):
        """The :class:`BurrSegment` tuple of profile ``i``; ``rows`` maps its valid points to
        input rows (default: the points' own indices)."""
        t = self.segments
        sl = t.rows_of(i)
        out = []
        for c in range(sl.start, sl.stop):
            first, last = int(t.first[c]), int(t.last[c])
            out.append(BurrSegment(
                x_start=float(t.x_start[c]), x_end=float(t.x_end[c]),
                height_mm=float(t.height[c]), area_mm2=float(t.area[c]),
                start=first if rows is None else int(rows[first]),
                stop=last if rows is None else int(rows[last]), n_points=int(t.n_points[c])))
        return tuple(out)


def exceedance_probability(eps, sigma):
    """``P(N(0, sigma) > eps)``: the chance of one noise point above epsilon (0.5 at eps = 0 and
    sigma = 0, 0 for eps > 0 and sigma = 0)."""
    if sigma > 0:
        return 0.5 * math.erfc(eps / (sigma * math.sqrt(2.0)))
    return 0.0 if eps > 0 else 0.5


def find_burrs(distance, x, n_valid, inliers, eps, *, feet=None, min_points=MIN_POINTS,
               max_gap=MAX_GAP, sensor_precision=SENSOR_PRECISION, k=EPS_K, alpha=ALPHA,
               local_scale=None, significance=True):
    """The burr stage of a batch of profiles (Section 2.3): epsilon, chains, segments and test.

    The one implementation behind :func:`detect_burrs` (a batch of one) and the engine (a scan,
    a region of a plan, a sweep): compiled (``deburr_lab._burr_kernels``); its numpy form is the
    oracle ``tests/oracles/burrs_reference.py``.

    Parameters
    ----------
    distance : (N, M) float
        Oriented distances (+ on the sensor side) of each profile's valid points, packed:
        profile ``i`` in ``[:n_valid[i]]``.
    x : (N, M) float
        The points' x, packed the same way.
    n_valid : (N,) int
    inliers : (N, M) bool or uint8, or None
        The fit's inliers (the noise scale uses them; all points where a profile has none).
    eps : float, "auto" or (N,) float
        Epsilon, mm; NaN entries (or ``"auto"``) are automatic.
    feet : callable, optional
        ``feet(i) -> (n_valid[i], 2)``: the foot points of profile ``i``'s points on the
        nominal contour (for the segment areas; called for the profiles with a segment only).
        None leaves the areas NaN (:func:`segment_areas` fills them).
    min_points, max_gap, sensor_precision, k, alpha : optional
        As for :func:`detect_burrs`.
    local_scale : (N, M) float, optional
        The noise along each profile relative to its typical level (packed like ``distance``,
        1 at the typical level: :func:`deburr_lab.fit.threshold.local_noise_scales` of the
        distances with ``relative=True``): an automatic epsilon then follows it, ``eps_j = k *
        sigma * local_scale[j]`` (a shiny band with 3-5x the noise gets 3-5x the epsilon). The
        chains and sigma are found on the distances divided by it; heights, areas and the
        returned distances are those of ``distance``; ``eps`` and ``sigma`` are those at the
        typical level. Ignored for a profile with a user's epsilon and for a profile whose
        scale is not finite and > 0 on all its points.
    significance : bool, optional
        Re-test each burr chain of an automatic epsilon against the noise measured beside it
        (:func:`beside_noise`); a chain that fails is reported with the spikes. False keeps
        the paper's rule alone (every chain of ``min_points`` above epsilon is a burr).

    Returns
    -------
    BurrArrays
    """
    if sensor_precision < 0 or k <= 0:
        raise ValueError("sensor_precision must be >= 0 and k > 0")
    d = np.asarray(distance, dtype=np.float64)
    n, m = d.shape
    nv = np.ascontiguousarray(n_valid, dtype=np.int64)
    if isinstance(eps, str):
        eps_in = np.full(n, check_eps(eps))
    else:
        eps_in = np.ascontiguousarray(np.broadcast_to(np.asarray(eps, dtype=np.float64), (n,)))
    d_in = d
    scaled = None
    if local_scale is not None:
        local_scale = np.asarray(local_scale, dtype=np.float64)
        d, used = _relative_distances(d, nv, local_scale, eps_in)
        scaled = np.where(used[:, None], local_scale, np.nan)
    flags = np.zeros((n, m), dtype=np.uint8)
    if inliers is not None:
        inl = np.asarray(inliers)
        flags[:, : inl.shape[1]] = inl.astype(bool).view(np.uint8) if inl.dtype == bool else \
            (inl & K.INLIER)
    rules = K.BurrRules(float(k), float(sensor_precision), int(max_gap), int(min_points),
                        MAD_TO_SIGMA)
    cap = max(64, 8 * n)
    while True:
        out = K.BurrOut(np.empty(n), np.empty(n), np.zeros((n, 4), np.int64),
                        np.empty((cap, 4), np.int64), np.empty((cap, 3)))
        total = K.burr_stage(K.BurrBatch(d, np.asarray(x, dtype=np.float64), nv, flags, eps_in),
                             rules, out)
        if total <= cap:
            break
        cap = total
    ci, cf = out.chain_i[:total], out.chain_f[:total]
    if d is not d_in:
        d = d_in
        for r in range(total):          # (the few chains: heights on the real distances)
            cf[r, K.F_HEIGHT] = d[ci[r, K.C_PROFILE], ci[r, K.C_FIRST]: ci[r, K.C_LAST] + 1].max()
    stats = out.stats
    if total and significance:
        keep = beside_noise(d, ci, out.sigma, eps_in, scaled, k=k, min_points=min_points,
                            max_gap=max_gap, sensor_precision=sensor_precision)
        if not keep.all():
            _demote(flags, stats, ci[~keep])
            ci, cf, total = ci[keep], cf[keep], int(keep.sum())
    table = SegmentTable(profile=ci[:, K.C_PROFILE], first=ci[:, K.C_FIRST],
                         last=ci[:, K.C_LAST], n_points=ci[:, K.C_COUNT],
                         x_start=cf[:, K.F_XSTART], x_end=cf[:, K.F_XEND],
                         height=cf[:, K.F_HEIGHT], area=np.full(total, np.nan))
    if feet is not None and total:
        segment_areas(table, d, feet)
    longest = stats[:, K.S_LONGEST]
    p0 = np.full(n, np.nan)
    pvalue = np.ones(n)
    present = np.zeros(n, dtype=bool)
    eps_out, sigma = out.eps, out.sigma
    # (the profiles with a burr segment, one at a time in Python's math: numpy's vectorised
    # exp/erfc may differ in the last bit, and the p-values are stored as they are; p0 of the
    # others is computed when their test is asked for)
    for i in np.flatnonzero(longest > 0).tolist():
        p0[i] = exceedance_probability(float(eps_out[i]), float(sigma[i]))
        pv = longest_run_pvalue(int(longest[i]), int(nv[i]), float(p0[i]))
        pvalue[i] = pv
        present[i] = pv < alpha
    return BurrArrays(eps=eps_out, sigma=sigma, flags=flags, longest=longest,
                      n_burrs=stats[:, K.S_BURRS], n_exceed=stats[:, K.S_EXCEED],
                      n_spikes=stats[:, K.S_SPIKES], segments=table, n_valid=nv, p0=p0,
                      pvalue=pvalue, present=present, alpha=float(alpha))


def beside_noise(distance, chains, sigma, eps, local_scale=None, *, k=EPS_K,
                 min_points=MIN_POINTS, max_gap=MAX_GAP, window=BESIDE_WINDOW,
                 sensor_precision=SENSOR_PRECISION):
    """Which burr chains of an automatic epsilon stand out of the noise measured beside them.

    The automatic epsilon reads the noise from the whole profile (and its shape along it from
    second differences, ``local_scale``); where that reads low - in the world generator's
    shiny bands the local sigma came out at 0.55-0.9 of the true one, and a band the fit's
    threshold truncated lowers the level - noise points chain above it. Each chain is re-tested as a radar detector tests a cell against its
    reference cells (ordered-statistic CFAR: H. Rohling, "Radar CFAR thresholding in clutter
    and multiple target situations", IEEE Trans. AES 19(4), 1983): the noise sigma of the
    ``window`` points on each side (the ``max_gap`` points next to the chain left out as
    guard cells), the mean of the two sides' (cell-averaging of the two halves; the
    "greatest-of" of the two, for clutter edges, cost 10 of 1,551 planted world burrs beside
    shiny bands for 3 fewer false profiles in 800), each the median of the side's distances
    below the surface and within ``2 x`` the chain's epsilon of it, corrected for that band's
    truncation (:func:`deburr_lab.fit.threshold.band_sigma`).
    Only the side below is read: the noise is symmetric about a right fit, and material above
    it - the rest of a wide low burr split into several chains, a neighbour of a cluster -
    would read as noise; ghosts far below stay out of the band. The chain is a burr when at
    least ``min_points`` of its points lie above ``k`` times the larger of that mean and the
    sigma its epsilon was set from, not counting a lone spike run in it (1-3 points all beyond
    :data:`SPIKE_GROSS` epsilons, the only such run of the chain: a sensor spike merged over
    the gap with a noise point). The test only ever removes chains, never adds one.

    On the world generator (tests/world, seed 1313, 200 clean + 200 planted profiles a
    family) it took clean profiles with a false segment from 4.5 / 4.0 / 9.5 / 7.5 % (line,
    poly4, circle, corner) to 0.5 / 1.0 / 0.5 / 1.0 % (1.0 / 2.0 / 1.0 / 1.5 % without the
    spike-run rule); planted burrs found 384 / 387 / 392 / 383 -> 383 / 387 / 392 / 383;
    synthetic: false profiles 1 -> 0 of 800, recall 1600 of 1600.

    Parameters
    ----------
    distance : (N, M) float
        Oriented distances, packed (profile ``i``'s valid points in ``[:n]``).
    chains : (C, 4) int
        Rows ``(profile, first, last, count)`` of the burr chains (the compiled stage's).
    sigma : (N,) float
        Noise sigma epsilon was set from (at the typical level with a local scale), mm.
    eps : (N,) float
        The user's epsilon, NaN where automatic (only those chains are re-tested).
    local_scale : (N, M) float, optional
        The relative local scale the epsilon followed (1 at the typical level; NaN on a
        profile whose epsilon did not follow one).
    k, min_points, max_gap, sensor_precision : optional
        As for :func:`find_burrs`.
    window : int, optional
        Reference points on each side.

    Returns
    -------
    keep : (C,) bool

    Examples
    --------
    Twelve points 2.5 sigma high inside a band of four times the noise, found with the matte
    part's sigma (the chain's epsilon 0.6 of the band's noise), are noise; a 10-sigma bump is not:

    >>> gen = np.random.default_rng(0)
    >>> d = gen.normal(0.0, 0.004, 600); d[200:212] = 0.010; d[400:412] = 0.040
    >>> chains = np.array([[0, 200, 211, 12], [0, 400, 411, 12]])
    >>> beside_noise(d[None], chains, np.array([0.0025]), np.array([np.nan])).tolist()
    [False, True]
    """
    d = np.asarray(distance, dtype=np.float64)
    chains = np.asarray(chains, dtype=np.int64)
    keep = np.ones(len(chains), dtype=bool)
    for c in range(len(chains)):
        i, a, b = (int(v) for v in chains[c, :3])
        if not math.isnan(float(eps[i])):
            continue
        here = np.full(b - a + 1, max(float(sigma[i]), float(sensor_precision)))
        if local_scale is not None and np.all(np.isfinite(local_scale[i, a: b + 1])):
            here = here * local_scale[i, a: b + 1]
        row = d[i]
        lo = max(0, a - max_gap - window)
        band = 2.0 * k * float(np.median(here))
        sides = []
        for ref in (row[lo: max(lo, a - max_gap)], row[b + 1 + max_gap: b + 1 + max_gap + window]):
            ref = ref[ref < 0.0]              # (NaN < 0 is False)
            beside = band_sigma(ref, band) if ref.size else math.nan
            if math.isfinite(beside):
                sides.append(beside)
        if sides:
            here = np.maximum(here, sum(sides) / len(sides))
        above = row[a: b + 1] > k * here
        above &= ~_lone_spike_run(row[a: b + 1], above, k * here, min_points)
        keep[c] = int(np.count_nonzero(above)) >= min_points
    return keep


def _lone_spike_run(v, above, eps, min_points):
    """(L,) bool: the chain's one run of consecutive exceedances that is a sensor spike - every
    point beyond SPIKE_GROSS epsilons, fewer than ``min_points`` of them, and no other such run
    in the chain. A spike run of 1-3 points merged over the gap with one noise point near
    epsilon is not a burr (the ``min_points`` rule would call the run alone a spike); a burr's
    tall top keeps its flanks' points, and two or more tall runs (a sawtooth's teeth) are
    material, kept whole."""
    runs = np.flatnonzero(np.diff(np.concatenate(([0], above.astype(np.int8), [0]))))
    gross = [(s, e) for s, e in zip(runs[::2].tolist(), runs[1::2].tolist())
             if np.all(v[s:e] > SPIKE_GROSS * eps[s:e])]
    out = np.zeros(v.size, dtype=bool)
    if len(gross) == 1 and gross[0][1] - gross[0][0] < min_points:
        out[gross[0][0]: gross[0][1]] = True
    return out


def _demote(flags, stats, chains):
    """Chains that failed :func:`beside_noise`: their points become spikes; the per-profile
    statistics (burr chains, spike points, the longest run in a burr chain) follow."""
    for i, a, b, count in chains.tolist():
        seg = flags[i, a: b + 1]
        burr = (seg & K.BURR) != 0
        seg[burr] = (seg[burr] & ~np.uint8(K.BURR)) | np.uint8(K.SPIKE)
        stats[i, K.S_BURRS] -= 1
        stats[i, K.S_SPIKES] += count
    for i in np.unique(chains[:, 0]).tolist():
        burr = ((flags[i] & K.BURR) != 0).astype(np.int8)
        edges = np.flatnonzero(np.diff(np.concatenate(([0], burr, [0]))))
        stats[i, K.S_LONGEST] = int((edges[1::2] - edges[::2]).max()) if edges.size else 0


def second_levels(found, distance, share=None, sigmas=LEVEL_SIGMAS, spread=LEVEL_SPREAD):
    """Profiles whose burr points are a second level, not burrs (issue 13 req. 5).

    Epsilon is set on the fit's inliers (the fitted face), so a step or a plate on a base does
    not widen it; instead the other level's points all stand above epsilon, a "burr" over a
    large share of the profile at one consistent height: burr segments at least half of whose
    points lie within ``spread`` of the burr points' median height, beyond ``sigmas`` noise,
    holding at least ``share`` of the valid points. Such a profile has no single model:
    the caller reports it as "model does not fit" (the engine) instead of thousands of burr
    points.

    Parameters
    ----------
    found : BurrArrays
        The burr stage of the batch (:func:`find_burrs`).
    distance : (N, M) float
        The packed oriented distances it was run on.
    share, sigmas, spread : float, optional
        :data:`LEVEL_SHARE`, :data:`LEVEL_SIGMAS`, :data:`LEVEL_SPREAD`.

    Returns
    -------
    dict of int -> str
        Profile -> the reason (``"model does not fit: a second level above the fitted surface
        (1200 of 3000 points at 2 mm)"``: the points at the level's height); profiles
        without a second level are absent.

    Examples
    --------
    >>> x = np.linspace(0.0, 30.0, 3000)
    >>> d = np.random.default_rng(0).normal(0.0, 0.005, x.size)
    >>> d[:1200] += 2.0                      # 40 % of the points on a level 2 mm up
    >>> found = find_burrs(d[None], x[None], np.array([x.size]), d[None] < 1.0, "auto")
    >>> second_levels(found, d[None])[0]
    'model does not fit: a second level above the fitted surface (1200 of 3000 points at 2 mm)'
    """
    share = LEVEL_SHARE if share is None else share
    d = np.asarray(distance, dtype=np.float64)
    n_burr = np.zeros(len(found.n_valid), dtype=np.int64)
    cand = np.flatnonzero(found.n_burrs > 0)
    out = {}
    for i in cand.tolist():
        nv = int(found.n_valid[i])
        mask = found.burr(i)
        n_burr[i] = int(mask.sum())
        if nv == 0 or n_burr[i] < share * nv:
            continue
        h = d[i, :nv][mask]
        med = float(np.median(h))
        if med <= sigmas * max(float(found.sigma[i]), SENSOR_PRECISION):
            continue
        # the level's points: those at its height in segments that are mostly at it (a
        # plateau; clutter spread in height also has a few points at any one height)
        at = np.abs(d[i, :nv] - med) <= spread * med
        t = found.segments
        n_level = 0
        for c in range(t.rows_of(i).start, t.rows_of(i).stop):
            a, b = int(t.first[c]), int(t.last[c]) + 1
            k = int(np.count_nonzero(at[a:b] & mask[a:b]))
            n_level += k if 2 * k >= int(np.count_nonzero(mask[a:b])) else 0
        if n_level < share * nv:
            continue
        out[i] = (f"model does not fit: a second level above the fitted surface "
                  f"({n_level} of {nv} points at {med:.3g} mm)")
    return out


def edge_flags(table, rows, dropout, counts, edge_profile):
    """Which burr segments lie at the scan's edge (issue 13 req. 6): on an edge profile (the
    scan's first or last ones), at a profile's first or last rows, or next to a dropout (within
    ``MAX_GAP + 1`` rows of either end). A ragged
    edge or a shadow's rim reads as a tall burr there, so such a burr is flagged, not trusted.

    Parameters
    ----------
    table : SegmentTable
    rows : (N, M) int
        The input row of each packed valid point (``Batch.rows``).
    dropout : (N, M) bool
        Rows of a profile without a measurement (rows outside a plan region are not dropouts).
    counts : (N,) int
        Rows per profile.
    edge_profile : (N,) bool
        The profile is at the scan's start or end.

    Returns
    -------
    (C,) bool

    Examples
    --------
    >>> t = SegmentTable(profile=np.array([0, 0]), first=np.array([2, 6]), last=np.array([3, 7]),
    ...                  n_points=np.array([2, 2]), x_start=np.zeros(2), x_end=np.zeros(2),
    ...                  height=np.zeros(2), area=np.zeros(2))
    >>> rows = np.arange(10)[None]
    >>> gap = np.zeros((1, 10), bool); gap[0, 5] = True      # row 5 a dropout before point 6
    >>> edge_flags(t, rows, gap, np.array([10]), np.array([False])).tolist()
    [True, True]
    >>> t2 = SegmentTable(profile=np.array([0]), first=np.array([4]), last=np.array([5]),
    ...                   n_points=np.array([2]), x_start=np.zeros(1), x_end=np.zeros(1),
    ...                   height=np.zeros(1), area=np.zeros(1))
    >>> rows = np.arange(20)[None]; gap = np.zeros((1, 20), bool); gap[0, 12] = True
    >>> edge_flags(t2, rows, gap, np.array([20]), np.array([False])).tolist()
    [False]
    """
    out = np.zeros(len(table), dtype=bool)
    # "next to": within the chain's own reach (a burr's foot below epsilon, up to max_gap points,
    # may stand between its last exceedance and the gap)
    reach = MAX_GAP + 1
    for c in range(len(table)):
        i = int(table.profile[c])
        ra, rb = int(rows[i, table.first[c]]), int(rows[i, table.last[c]])
        n = int(counts[i])
        out[c] = bool(edge_profile[i]) or ra < reach or rb > n - 1 - reach or \
            bool(dropout[i, ra - reach: ra].any()) or bool(dropout[i, rb + 1: rb + 1 + reach].any())
    return out


def _relative_distances(d, nv, scale, eps_in):
    """``(d / scale, used)``: the distances divided by the scale on the valid points of the
    profiles with an automatic epsilon and a usable scale (the rest as it is), and (N,) bool
    those profiles.

    Only the shape of the scale is used: its level stays the MAD of the fit's inliers. The
    second differences' scale reads correlated noise low (the world generator's AR(1) range
    noise: the median epsilon fell from 2.75 to 2.29 true sigmas), so as the level it added
    false burrs (world line, clean profiles with a false segment 0/10 -> 4/10); as the shape
    along the profile it carries a shiny band's 3-5x.
    """
    cols = np.arange(d.shape[1])[None, :] < nv[:, None]
    with np.errstate(invalid="ignore"):
        usable = ~np.any(cols & ~(np.isfinite(scale) & (scale > 0)), axis=1)
    used = usable & np.isnan(eps_in)
    return np.divide(d, scale, out=d.copy(), where=cols & used[:, None]), used


def segment_areas(table, distance, feet, rows=None):
    """Fill ``table.area`` from the foot points: the trapezoid rule over the arc length of the
    feet of each segment's points, the distances clipped at 0 (mm^2).

    Parameters
    ----------
    table : SegmentTable
    distance : (N, M) float
        The packed oriented distances the segments were found on.
    feet : (P, 2) float or callable
        The foot points of the segments ``rows`` (their points ``first .. last``) one after the
        other (:meth:`SegmentTable.point_rows`), or ``feet(i) -> (n_valid[i], 2)``, the feet of
        all of profile ``i``'s points (called once per profile with a segment).
    rows : (K,) int, optional
        The segments to fill (default: all).
    """
    rows = np.arange(len(table)) if rows is None else np.asarray(rows, dtype=np.int64)
    if rows.size == 0:
        return
    if callable(feet):
        parts = []
        for i, sel in _by_profile(table.profile[rows]):
            f = np.asarray(feet(int(i)), dtype=np.float64)
            parts += [f[a: b + 1] for a, b in zip(table.first[rows[sel]].tolist(),
                                                   table.last[rows[sel]].tolist())]
        feet = np.concatenate(parts)
    chains = np.column_stack([table.profile, table.first, table.last, table.n_points])
    area = np.empty(rows.size)
    K.segment_areas(np.asarray(distance, dtype=np.float64), chains, rows,
                    np.ascontiguousarray(feet, dtype=np.float64), area)
    table.area[rows] = area


def _by_profile(profiles):
    """``[(profile, positions)]`` of a sorted array of profile numbers."""
    cuts = np.flatnonzero(np.diff(profiles)) + 1
    starts = np.r_[0, cuts]
    stops = np.r_[cuts, profiles.size]
    return [(profiles[a], np.arange(a, b)) for a, b in zip(starts.tolist(), stops.tolist())]


def detect_burrs(x, z, valid=None, model=None, *, eps="auto", sensor=None, inliers=None,
                 min_points=MIN_POINTS, max_gap=MAX_GAP, sensor_precision=SENSOR_PRECISION,
                 k=EPS_K, alpha=ALPHA):
    """Find burrs on one profile with the oriented sign test (Section 2.3, Figs. 5-6).

    A batch of one through :func:`find_burrs`.

    Parameters
    ----------
    x, z : (M,) array
        Profile rows, mm; z is NaN at dropouts.
    valid : (M,) bool, optional
        Rows with a measurement (default: finite z).
    model : CurveModel
        The fitted nominal boundary.
    eps : float or "auto", optional
        Allowable error, mm, or ``"auto"`` (:func:`auto_epsilon` on the inlier residuals).
    sensor : (2,) array_like, optional
        Sensor position ``(x, z)``; default :func:`default_sensor` (above the profile).
    inliers : (M,) or (K,) bool, optional
        Inliers of the fit, per input row or per valid point; the noise scale uses them
        (default: all valid points).
    min_points : int, optional
        Fewest points above epsilon that make a burr; shorter chains are spikes.
    max_gap : int, optional
        Chains separated by at most this many points below epsilon are one chain.
    sensor_precision, k : float, optional
        See :func:`auto_epsilon`.
    alpha : float, optional
        Level of the burr decision.

    Returns
    -------
    BurrResult

    Raises
    ------
    DataError
        Mismatched shapes, no valid point, a model without ``residuals``, a negative epsilon.

    Examples
    --------
    A flat face with a 0.1 mm bump, 2 um noise, the sensor above:

    >>> from deburr_lab.models import Line
    >>> x = np.linspace(0.0, 10.0, 1001)
    >>> z = np.random.default_rng(0).normal(0.0, 0.002, x.size)
    >>> z[500:520] += 0.1
    >>> res = detect_burrs(x, z, model=Line(np.pi / 2, 0.0), sensor=(5.0, 50.0))
    >>> [(round(s.x_start, 2), round(s.x_end, 2)) for s in res.segments], res.burr_present
    ([(5.0, 5.19)], True)
    """
    x = np.asarray(x, dtype=float).ravel()
    z = np.asarray(z, dtype=float).ravel()
    if x.shape != z.shape:
        raise DataError(None, f"x and z differ in length ({x.size} and {z.size})")
    valid = np.isfinite(z) & np.isfinite(x) if valid is None else (
        np.asarray(valid, dtype=bool).ravel() & np.isfinite(z) & np.isfinite(x))
    if valid.shape != x.shape:
        raise DataError(None, f"valid has {valid.size} rows, x has {x.size}")
    if model is None or not hasattr(model, "residuals"):
        raise DataError(None, "detect_burrs needs a fitted model with residuals()")
    n_valid = int(valid.sum())
    if n_valid == 0:
        raise DataError(None, "no valid points (all dropouts)")
    rows = np.flatnonzero(valid)
    points = np.column_stack([x[rows], z[rows]])
    sensor = default_sensor(points) if sensor is None else tuple(float(v) for v in np.ravel(sensor))
    if len(sensor) != 2:
        raise DataError(None, f"sensor must be two numbers (x, z), got {sensor}")
    sign = orientation(model, sensor)
    d = sign * np.asarray(model.residuals(points), dtype=float)
    inl = None
    if inliers is not None:
        inl = np.asarray(inliers, dtype=bool).ravel()
        if inl.size == x.size:
            inl = inl[rows]
        elif inl.size != n_valid:
            raise DataError(None, f"inliers has {inl.size} entries; expected {x.size} rows "
                                  f"or {n_valid} valid points")
        inl = inl[None, :]
    eps_value = check_eps(eps)
    if sensor_precision < 0 or k <= 0:
        raise ValueError("sensor_precision must be >= 0 and k > 0")
    has_project = hasattr(model, "project")
    found = find_burrs(d[None, :], points[None, :, 0], np.array([n_valid]), inl, eps_value,
                       feet=lambda i: model.project(points) if has_project else points,
                       min_points=min_points, max_gap=max_gap, sensor_precision=sensor_precision,
                       k=k, alpha=alpha)
    return burr_result(found, 0, rows, x.size, d, sign, sensor, eps_rule(eps, k, sensor_precision))


def burr_result(found, i, rows, n_rows, d, sign, sensor, rule):
    """Profile ``i`` of a :class:`BurrArrays` as a :class:`BurrResult` over its ``n_rows`` input
    rows (``rows``: the input row of each valid point; ``d`` its oriented distances)."""
    nv = int(found.n_valid[i])
    mask = np.zeros(n_rows, dtype=bool)
    mask[rows] = found.burr(i)
    spikes = np.zeros(n_rows, dtype=bool)
    spikes[rows] = found.spikes(i)
    distance = np.full(n_rows, np.nan)
    distance[rows] = d[:nv]
    return BurrResult(mask=mask, spikes=spikes, distance=distance,
                      segments=found.segment_list(i, rows), eps=float(found.eps[i]),
                      eps_rule=rule, sigma=float(found.sigma[i]), sign=int(sign),
                      sensor=tuple(sensor), test=found.test(i))


#: The name docs/design.md gives the detector.
detect = detect_burrs


def plant_bumps(x, z, valid=None, bumps=()):
    """Add parabolic bumps along +z to a profile (burrs planted on real data where the part has none).

    Parameters
    ----------
    x, z : (M,) array
        Profile, mm (NaN z at dropouts stays NaN; dropouts get no bump).
    valid : (M,) bool, optional
    bumps : sequence of (x_centre, width, height)
        Each bump adds ``height * (1 - (2 (x - x_centre) / width)**2)`` to z where that is positive, mm.

    Returns
    -------
    z_new : (M,) float
    truth : (M,) bool
        Valid rows raised by a bump.

    Examples
    --------
    >>> z, truth = plant_bumps(np.arange(5.0), np.zeros(5), bumps=[(2.0, 2.0, 0.5)])
    >>> z.tolist(), truth.tolist()
    ([0.0, 0.0, 0.5, 0.0, 0.0], [False, False, True, False, False])
    """
    x = np.asarray(x, dtype=float)
    z = np.array(z, dtype=float)
    valid = np.isfinite(z) if valid is None else np.asarray(valid, dtype=bool) & np.isfinite(z)
    truth = np.zeros(x.shape, dtype=bool)
    for centre, width, height in bumps:
        u = 2.0 * (x - centre) / width
        h = np.where(np.abs(u) < 1.0, height * (1.0 - u ** 2), 0.0)
        h[~valid] = 0.0
        z = z + h
        truth |= h > 0
    return z, truth
