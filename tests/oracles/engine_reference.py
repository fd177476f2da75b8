"""The engine as it was, one profile at a time in numpy: the test oracle of :func:`deburr_lab.engine.run`.

Profile by profile: the fit through the public API of :mod:`deburr_lab.fit` (a
:class:`~deburr_lab.fit.Tracker` per family carried along the scan, ``fit_corner`` for a sequential
model), the least-squares polish of the numpy-path families, the numpy burr detector
(``burrs_reference``), r2 by :func:`deburr_lab.selection.residuals.r_squared` on the inliers. The
arrays are those of ``scan --npz`` (``reference_arrays``); ``tests/test_engine.py`` holds the
compiled batch engine against them.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from deburr_lab import fit as fit_api
from deburr_lab.burrs import LEVEL_SHARE, LEVEL_SIGMAS, LEVEL_SPREAD, SENSOR_PRECISION
from deburr_lab.engine.auto import AUTO_MIN_POINTS, select_family
from deburr_lab.errors import DataError
from deburr_lab.models import AUTO, get_model
from deburr_lab.seeds import profile_seeds
from deburr_lab.selection.residuals import r_squared

from oracles.burrs_reference import detect_burrs_reference


def _polish(points, model, fit, rounds=2):
    threshold = getattr(fit, "threshold", None)
    if not threshold or not hasattr(type(model), "from_estimate"):
        return model, np.asarray(fit.inliers, dtype=bool)
    t2 = float(threshold) ** 2

    def cost(m):
        r2 = np.asarray(m.residuals(points), dtype=float) ** 2
        return float(np.minimum(r2, t2).sum()), r2 < t2

    best, inliers = cost(model)
    need = max(2 * int(type(model).min_samples), 5)
    for _ in range(rounds):
        if np.count_nonzero(inliers) < need:
            break
        cand = type(model).from_estimate(points[inliers])
        if not cand or cand.degeneracy(points) is not None:
            break
        c, new = cost(cand)
        if not c < best:
            break
        model, best, inliers = cand, c, new
    return model, inliers


def _fit(points, name, threshold, probability, rng, trackers, fallback=True):
    cls = get_model(name)
    if cls.capabilities.sequential:
        fit = fit_api.fit_corner(points, threshold=threshold, probability=probability, rng=rng)
    elif trackers is not None:
        tracker = trackers.setdefault(name, fit_api.Tracker(name, threshold=threshold,
                                                            probability=probability))
        fit = tracker.fit(points, rng=rng)
    else:
        fit = fit_api.ransac(points, name, threshold=threshold, probability=probability, rng=rng)
    model = getattr(fit, "model", None)
    if (not fit or model is None) and fallback and getattr(fit, "fallback_model", None) is not None:
        # a corner without a second face: its stated stand-in, polished on its own inliers
        return (fit, *_polish(points, fit.fallback_model,
                              SimpleNamespace(inliers=fit.fallback_inliers,
                                              threshold=fit.threshold)))
    if not fit or model is None:
        raise DataError(None, f"{name} fit failed: {getattr(fit, 'reason', None) or 'no model found'}")
    if cls.capabilities.kernel is not None or cls.capabilities.sequential:
        # (fit_corner polishes its two faces itself)
        return fit, model, np.asarray(fit.inliers, dtype=bool)
    return (fit, *_polish(points, model, fit))


def _second_level(burrs, n_valid):
    """The engine's "model does not fit" rule (issue 13 req. 5) on one profile's BurrResult:
    burr segments mostly at the burr points' median height, beyond LEVEL_SIGMAS noise, holding at
    least LEVEL_SHARE of the valid points; the reason or None."""
    mask = burrs.mask
    n_burr = int(mask.sum())
    if n_burr == 0 or n_burr < LEVEL_SHARE * n_valid:
        return None
    med = float(np.median(burrs.distance[mask]))
    if med <= LEVEL_SIGMAS * max(burrs.sigma, SENSOR_PRECISION):
        return None
    with np.errstate(invalid="ignore"):
        at = np.abs(burrs.distance - med) <= LEVEL_SPREAD * med
    n_level = 0
    for s in burrs.segments:
        seg = slice(s.start, s.stop + 1)
        k = int(np.count_nonzero(at[seg] & mask[seg]))
        n_level += k if 2 * k >= int(np.count_nonzero(mask[seg])) else 0
    if n_level < LEVEL_SHARE * n_valid:
        return None
    return (f"model does not fit: a second level above the fitted surface "
            f"({n_level} of {n_valid} points at {med:.3g} mm)")


def reference_profile(x, z, valid, model, eps, sensor, threshold, probability, rng, trackers):
    """One profile: ``(family, fit, model, inliers (rows), burrs, r2)``; DataError on failure."""
    n_points = x.size
    valid = valid & np.isfinite(x) & np.isfinite(z)
    n_valid = int(valid.sum())
    if n_points == 0:
        raise DataError(None, "the profile has no points")
    if n_valid == 0:
        raise DataError(None, f"all {n_points} points are dropouts")
    points = np.column_stack([x[valid], z[valid]])
    if model == AUTO:
        if n_valid < AUTO_MIN_POINTS:
            raise DataError(None, f"only {n_valid} valid points: model 'auto' needs at least "
                                  f"{AUTO_MIN_POINTS}")
        name, _ = select_family(points, None, threshold, probability, rng)
    else:
        name = model
    need = max(int(get_model(name).min_samples) * 2, 5)
    if n_valid < need:
        raise DataError(None, f"only {n_valid} valid points: model {name!r} needs at least {need}")
    fit, fitted, inl = _fit(points, name, threshold, probability, rng, trackers,
                            fallback=model != AUTO)
    inlier = np.zeros(n_points, dtype=bool)
    inlier[np.flatnonzero(valid)] = inl
    burrs = detect_burrs_reference(x, z, valid, fitted, eps=eps, sensor=sensor, inliers=inl,
                                   local_scale=True, hidden_arc=True)
    level = _second_level(burrs, n_valid)
    if level is not None:
        raise DataError(None, level)
    pts = points[inl] if inl.any() else points
    r2 = float(r_squared(np.asarray(fitted.residuals(pts), dtype=float), pts[:, 1]))
    return name, fit, fitted, inlier, burrs, r2


def reference_arrays(scan, model, *, eps="auto", sensor=None, threshold=None, probability=0.99,
                     rng=None, track=True):
    """``scan --npz``'s arrays of the scan, and the reason of each profile without a model."""
    n, m = scan.z.shape
    seeds = profile_seeds(rng, n).tolist()
    trackers = {} if track else None
    out = {"inlier": np.zeros((n, m), dtype=bool), "burr": np.zeros((n, m), dtype=bool),
           "distance_mm": np.full((n, m), np.nan), "model": np.full(n, "", dtype="<U12"),
           "r2": np.full(n, np.nan), "eps_mm": np.full(n, np.nan),
           "iterations": np.zeros(n, dtype=np.int64), "burr_present": np.zeros(n, dtype=bool),
           "pvalue": np.full(n, np.nan), "n_burrs": np.zeros(n, dtype=np.int64),
           "fallback": np.full(n, "", dtype="<U12")}
    reasons = []
    for i in range(n):
        p = scan.profile(i)
        try:
            name, fit, _, inlier, burrs, r2 = reference_profile(
                p.x, p.z, p.valid, model, eps, sensor, threshold, probability, seeds[i], trackers)
        except DataError as err:
            reasons.append(err.message)
            continue
        k = p.n_points
        out["inlier"][i, :k] = inlier
        out["burr"][i, :k] = burrs.mask
        out["distance_mm"][i, :k] = np.round(burrs.distance, 6)
        out["model"][i] = name
        out["r2"][i], out["eps_mm"][i], out["pvalue"][i] = r2, burrs.eps, burrs.test.pvalue
        out["iterations"][i] = int(getattr(fit, "iterations", 0))
        out["burr_present"][i] = burrs.test.burr_present
        out["n_burrs"][i] = len(burrs.segments)
        out["fallback"][i] = "" if fit else (getattr(fit, "fallback", None) or "")
    out["profile"] = np.asarray(scan.ids, dtype=np.int64)
    return out, reasons
