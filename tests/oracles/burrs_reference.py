"""The pure-numpy burr detector: the test oracle of :func:`deburr_lab.burrs.detect_burrs` (whose
chains, epsilon and areas run in the compiled burr stage, ``deburr_lab._burr_kernels``). This is
the detector as it was before the stage was compiled, step for step; the tests check that the
compiled stage gives the same masks, segments and test to the bit.
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.burrs import (
    EPS_K,
    SENSOR_PRECISION,
    BurrResult,
    BurrSegment,
    BurrTest,
    default_sensor,
    longest_run_pvalue,
    orientation,
    robust_scale,
)
from deburr_lab.errors import DataError
from deburr_lab.fit.threshold import band_sigma, local_noise_scale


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


def _stands_out(d, first, last, sigma_here, k, min_points, max_gap, window=64):
    """The re-test of a burr chain against the noise beside it (burrs.beside_noise): on each
    side the truncation-corrected median scale of up to ``window`` distances past ``max_gap``
    guard points, those below 0 and within 2 k x the chain's median sigma; at least
    ``min_points`` of the chain above k x the larger of the chain's sigma and the sides' mean."""
    left = d[max(0, first - max_gap - window): max(0, first - max_gap)]
    right = d[last + 1 + max_gap: last + 1 + max_gap + window]
    here = np.asarray(sigma_here, dtype=float)
    band = 2.0 * k * float(np.median(here))
    sides = [band_sigma(r[r < 0.0], band) if np.any(r < 0.0) else math.nan for r in (left, right)]
    sides = [v for v in sides if math.isfinite(v)]
    if sides:
        here = np.maximum(here, sum(sides) / len(sides))
    v = d[first: last + 1]
    above = v > k * here
    # a lone spike run (burrs.SPIKE_GROSS): the only run of consecutive exceedances all beyond
    # 3 epsilons, shorter than min_points, is not counted
    runs, start = [], None
    for j, flag in enumerate(list(above) + [False]):
        if flag and start is None:
            start = j
        elif not flag and start is not None:
            runs.append((start, j))
            start = None
    gross = [(s, e) for s, e in runs if all(v[s:e] > 3.0 * k * here[s:e])]
    count = int(np.sum(above))
    if len(gross) == 1 and gross[0][1] - gross[0][0] < min_points:
        count -= gross[0][1] - gross[0][0]
    return count >= min_points


def detect_burrs_reference(x, z, valid=None, model=None, *, eps="auto", sensor=None, inliers=None,
                 min_points=4, max_gap=2, sensor_precision=SENSOR_PRECISION, k=EPS_K, alpha=0.01,
                 local_scale=False, hidden_arc=False, significance=True):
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
    if hidden_arc and getattr(getattr(type(model), "capabilities", None), "closed", False):
        # the engine's rule for closed curves of its numpy path: a point whose foot is on the
        # arc the sensor cannot see is below the surface, never a burr
        feet = np.asarray(model.project(points), dtype=float)
        nrm = np.asarray(model.normal(points), dtype=float)
        hidden = sign * np.sum(nrm * (np.asarray(sensor, dtype=float) - feet), axis=1) < 0
        d = np.where(hidden, -np.abs(d), d)
    # the distances the chains and the noise are read from: with ``local_scale`` and an
    # automatic epsilon, divided by the residuals' local noise relative to its median
    # (find_burrs' local_scale, the engine's); heights and areas stay on d
    dn = d
    rel = np.ones(n_valid)
    if local_scale and isinstance(eps, str) and n_valid >= 3:
        s = local_noise_scale(np.column_stack([points[:, 0], d]))
        m = float(np.median(s))
        if m > 0 and np.all(np.isfinite(s / m)) and np.all(s / m > 0):
            rel = s / m
            dn = d / rel

    if inliers is None:
        scale_from = dn
    else:
        inliers = np.asarray(inliers, dtype=bool).ravel()
        if inliers.size == x.size:
            inliers = inliers[rows]
        elif inliers.size != n_valid:
            raise DataError(None, f"inliers has {inliers.size} entries; expected {x.size} rows "
                                  f"or {n_valid} valid points")
        scale_from = dn[inliers] if inliers.any() else dn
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

    exceed = dn > eps_value
    burr_v = np.zeros(n_valid, dtype=bool)
    spike_v = np.zeros(n_valid, dtype=bool)
    feet = None
    segments = []
    longest = 0
    for first, last in _chains(exceed, max_gap):
        chain = slice(first, last + 1)
        count = int(exceed[chain].sum())
        if count < min_points or (significance and isinstance(eps, str) and not _stands_out(
                d, first, last, max(sigma, float(sensor_precision)) * rel[chain], k, min_points,
                max_gap)):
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


