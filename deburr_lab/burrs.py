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

from deburr_lab.errors import DataError

__all__ = [
    "BurrSegment", "BurrTest", "BurrResult", "default_sensor", "orientation", "oriented_distance",
    "robust_scale", "auto_epsilon", "workpiece_region", "detect_burrs", "longest_run_pvalue",
    "plant_bumps", "detect", "EPS_K", "SENSOR_PRECISION",
]

# k in eps = k * sigma: 3 sigma keeps a single noise point above eps at p0 = 0.00135 (one-sided),
# and four in a row (min_points) at ~3e-12 per position.
EPS_K = 3.0
# 1-sigma precision floor of the sensor, mm: 1 um, twice the 0.5 um repeatability of the paper's
# Keyence LJ-X8080. It only matters for (nearly) noise-free data; real profile noise is 2-10 um.
SENSOR_PRECISION = 0.001
# MAD -> standard deviation for normal noise: 1 / Phi^-1(3/4).
MAD_TO_SIGMA = 1.482602218505602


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


def _chains(exceed, max_gap):
    """Chains of True in ``exceed`` (1-D), merging chains separated by <= max_gap False values.

    Returns a list of (first, last) index pairs (inclusive) of exceedances.
    """
    idx = np.flatnonzero(exceed)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > max_gap + 1)
    starts = np.concatenate([[0], breaks + 1])
    stops = np.concatenate([breaks, [idx.size - 1]])
    return [(int(idx[a]), int(idx[b])) for a, b in zip(starts, stops)]


def _longest_run(exceed):
    e = np.asarray(exceed, dtype=bool).ravel()
    if not e.any():
        return 0
    # run lengths from the edges of the True runs (no Python loop over the points)
    edges = np.flatnonzero(np.diff(np.concatenate(([False], e, [False])).astype(np.int8)))
    return int((edges[1::2] - edges[::2]).max())


def detect_burrs(x, z, valid=None, model=None, *, eps="auto", sensor=None, inliers=None,
                 min_points=4, max_gap=2, sensor_precision=SENSOR_PRECISION, k=EPS_K, alpha=0.01):
    """Find burrs on one profile with the oriented sign test (Section 2.3, Figs. 5-6).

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

    if inliers is None:
        scale_from = d
    else:
        inliers = np.asarray(inliers, dtype=bool).ravel()
        if inliers.size == x.size:
            inliers = inliers[rows]
        elif inliers.size != n_valid:
            raise DataError(None, f"inliers has {inliers.size} entries; expected {x.size} rows "
                                  f"or {n_valid} valid points")
        scale_from = d[inliers] if inliers.any() else d
    sigma = robust_scale(scale_from)
    if isinstance(eps, str):
        if eps != "auto":
            raise DataError(None, f"eps must be a number of mm or 'auto', got {eps!r}")
        if sensor_precision < 0 or k <= 0:
            raise ValueError("sensor_precision must be >= 0 and k > 0")
        # auto_epsilon(scale_from) without computing the same MAD a second time
        eps_value = float(k * max(sigma, float(sensor_precision)))
        eps_rule = f"auto: {k:g} * max(1.4826 MAD(inlier residuals), sensor precision {sensor_precision:g} mm)"
    else:
        eps_value = float(eps)
        if not math.isfinite(eps_value) or eps_value < 0:
            raise DataError(None, f"eps must be a finite number >= 0, got {eps!r}")
        eps_rule = "user"

    exceed = d > eps_value
    burr_v = np.zeros(n_valid, dtype=bool)
    spike_v = np.zeros(n_valid, dtype=bool)
    feet = None
    segments = []
    longest = 0
    for first, last in _chains(exceed, max_gap):
        chain = slice(first, last + 1)
        count = int(exceed[chain].sum())
        if count < min_points:
            spike_v[chain] = exceed[chain]
            continue
        burr_v[chain] = exceed[chain]
        longest = max(longest, _longest_run(exceed[chain]))
        if feet is None:
            feet = np.asarray(model.project(points), dtype=float) if hasattr(model, "project") else points
        seg_feet = feet[chain]
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(seg_feet, axis=0).T))])
        h = np.clip(d[chain], 0.0, None)
        area = float(np.sum(0.5 * (h[1:] + h[:-1]) * np.diff(s))) if h.size > 1 else 0.0
        xs = points[chain, 0][exceed[chain]]
        segments.append(BurrSegment(
            x_start=float(xs.min()), x_end=float(xs.max()), height_mm=float(d[chain].max()),
            area_mm2=area, start=int(rows[first]), stop=int(rows[last]), n_points=count))

    if sigma > 0:
        p0 = 0.5 * math.erfc(eps_value / (sigma * math.sqrt(2.0)))
    else:
        p0 = 0.0 if eps_value > 0 else 0.5
    pvalue = longest_run_pvalue(longest, n_valid, p0) if longest else 1.0
    test = BurrTest(statistic=int(longest), n=n_valid, n_exceed=int(exceed.sum()), p0=float(p0),
                    pvalue=float(pvalue), alpha=float(alpha),
                    burr_present=bool(longest > 0 and pvalue < alpha))

    mask = np.zeros(x.size, dtype=bool)
    mask[rows] = burr_v
    spikes = np.zeros(x.size, dtype=bool)
    spikes[rows] = spike_v
    distance = np.full(x.size, np.nan)
    distance[rows] = d
    return BurrResult(mask=mask, spikes=spikes, distance=distance, segments=tuple(segments),
                      eps=eps_value, eps_rule=eps_rule, sigma=sigma, sign=sign, sensor=sensor,
                      test=test)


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
