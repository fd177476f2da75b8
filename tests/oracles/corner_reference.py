"""The pure-numpy two-line corner fit: the test oracle of deburr_lab.fit.corner.fit_corner
(same guards in the same order, the same CornerResult up to float rounding)."""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.fit.consensus import check_points, ransac
from deburr_lab.fit.corner import (
    CORNER_MAX_X_OVERLAP,
    CORNER_MIN_SIN,
    CORNER_RAY_FRACTION,
    CORNER_TOP_COVER,
    CORNER_TOP_FRACTION,
    CornerResult,
)
from deburr_lab.fit.threshold import take_rows


def _nearest(pts, v):
    """Distance from ``v`` to the nearest of ``pts`` (N, 2), mm (column arithmetic: no (N, 2)
    temporaries)."""
    dx = pts[:, 0] - v[0]
    dz = pts[:, 1] - v[1]
    return math.sqrt(float(np.min(dx * dx + dz * dz)))

def _line_cov_terms(line, pts):
    """Centroid, unit direction, residual variance, n and S_tt of a TLS line's inliers."""
    d = line.direction
    nrm = line.unit_normal
    n = pts.shape[0]
    x = pts[:, 0]
    z = pts[:, 1]
    c = np.array([x.sum() / n, z.sum() / n])
    qx = x - c[0]
    qz = z - c[1]
    # Column arithmetic (no (N, 2) temporaries or matrix-vector products: ~2x faster).
    r = qx * nrm[0] + qz * nrm[1]  # residuals about the centroid: the TLS line passes through it
    t = qx * d[0] + qz * d[1]
    var = float(r @ r) / max(n - 2, 1)
    return c, d, var, n, float(t @ t)

def _vertex_cov(l1, p1, l2, p2, vertex):
    """First-order covariance of the intersection of two TLS lines.

    A line fitted to n points with residual variance s**2 moves along its normal, at a point
    a distance u from its centroid, by e with var(e) = s**2 (1/n + u**2 / S_tt). The vertex solves
    n1 . v = rho1, n2 . v = rho2, so dv = N^-1 (e1, e2) and Cov(v) = N^-1 diag(var e) N^-T.
    """
    var_e = []
    for line, pts in ((l1, p1), (l2, p2)):
        c, d, var, n, stt = _line_cov_terms(line, pts)
        u = float((vertex[0] - c[0]) * d[0] + (vertex[1] - c[1]) * d[1])
        var_e.append(var * (1.0 / n + (u * u / stt if stt > 0 else 0.0)))
    # N^-1 of the 2 x 2 normal matrix in closed form (np.linalg.inv costs more than the fit of
    # a face's covariance terms); columns of N^-1 are g1, g2: Cov = var1 g1 g1^T + var2 g2 g2^T.
    (a, b), (c2, d2) = (float(v) for v in l1.unit_normal), (float(v) for v in l2.unit_normal)
    det = a * d2 - b * c2
    if det == 0.0:
        raise np.linalg.LinAlgError("Singular matrix")
    g1 = (d2 / det, -c2 / det)
    g2 = (-b / det, a / det)
    v1, v2 = var_e
    cxx = v1 * g1[0] * g1[0] + v2 * g2[0] * g2[0]
    cxz = v1 * g1[0] * g1[1] + v2 * g2[0] * g2[1]
    czz = v1 * g1[1] * g1[1] + v2 * g2[1] * g2[1]
    return np.array([[cxx, cxz], [cxz, czz]])

def _thin(a, k=256):
    """Every m-th element so that about k remain: quantiles of a face's inliers from a subsample
    (a strided subsample of a profile keeps its spatial spread; exact order statistics of
    thousands of points cost more than the fit)."""
    step = max(1, a.shape[0] // k)
    return a[::step]

def _ray_angle(line, pts, vertex):
    """Direction angle of the ray from ``vertex`` along ``line`` towards ``pts``; and the fraction
    of pts on that side."""
    d = line.direction
    t = (pts[:, 0] - vertex[0]) * d[0] + (pts[:, 1] - vertex[1]) * d[1]
    side = 1.0 if np.count_nonzero(t >= 0) * 2 >= t.shape[0] else -1.0
    frac = float(np.count_nonzero(t * side > 0)) / max(t.shape[0], 1)
    return math.atan2(side * d[1], side * d[0]), frac

def _span(x):
    """2-98 % range of x (order statistics of a subsample; np.percentile's overhead is larger
    than the whole fit)."""
    t = np.sort(_thin(x))
    m = t.shape[0] - 1
    return float(t[int(0.02 * m)]), float(t[int(math.ceil(0.98 * m))])

def _x_overlap(a, b):
    """Fraction of the x of ``b`` inside the 2-98 % x-span of ``a``."""
    lo, hi = _span(a)
    return float(np.count_nonzero((b >= lo) & (b <= hi))) / max(b.shape[0], 1)

def fit_corner_reference(points, *, threshold=None, probability=0.99, max_trials=10_000, rng=None,
               max_gap=None, max_candidates=4, min_face=None, refine=True):
    """The numpy implementation of :func:`deburr_lab.corner.fit_corner` (same parameters, guards
    and results; see its docstring), kept as the readable reference that tests/test_corner.py
    checks the compiled one against. ``ransac.fit_corner`` is the compiled one.
    """
    from deburr_lab import models

    pts = check_points(points)  # (non-finite points: the first ransac call raises)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = pts.shape[0]
    min_face = max(10, n // 100) if min_face is None else int(min_face)
    if max_gap is None:
        max_gap = max(2.0, 0.2 * float(np.ptp(pts[:, 0]))) if n else 2.0
    empty = np.zeros(n, bool)
    nan2 = np.full(2, np.nan)

    def fail(reason, thr, fits=(), in1=empty, rejected=(), iters=0):
        return CornerResult(model=None, lines=tuple(f.model for f in fits), fits=tuple(fits),
                            inliers1=in1, inliers2=empty, corner=nan2,
                            corner_cov=np.full((2, 2), np.nan), success=False, reason=reason,
                            threshold=float(thr if thr is not None else np.nan),
                            rejected=tuple(rejected), iterations=iters)

    kw = dict(probability=probability, max_trials=max_trials, refine=refine, min_inliers=min_face)
    fit1 = ransac(pts, "line", threshold=threshold, rng=gen, **kw)
    if not fit1:
        return fail(f"first face: {fit1.reason}", fit1.threshold, iters=fit1.iterations)
    thr = fit1.threshold
    in1 = fit1.inliers
    l1 = fit1.model
    p1 = take_rows(pts, in1)
    iters = fit1.iterations
    rejected = []
    remaining = np.flatnonzero(~in1)
    for _ in range(int(max_candidates)):
        if remaining.size < min_face:
            break
        sub = take_rows(pts, remaining)
        fit2 = ransac(sub, "line", threshold=thr, rng=gen, **kw)
        iters += fit2.iterations
        if not fit2:
            rejected.append(f"second face: {fit2.reason}")
            break
        l2 = fit2.model
        p2 = take_rows(sub, fit2.inliers)
        drop = remaining[fit2.inliers]
        why = None
        n1, n2 = l1.unit_normal, l2.unit_normal
        sin = abs(float(n1[0] * n2[1] - n1[1] * n2[0]))
        if sin < CORNER_MIN_SIN:
            why = f"parallel to the first face (|sin| = {sin:.3f})"
        elif _x_overlap(p1[:, 0], p2[:, 0]) > CORNER_MAX_X_OVERLAP:
            why = "ghost: lies under the first face (x-spans overlap)"
        else:
            # Points above the candidate within its x-span, not on either face.
            lo, hi = _span(p2[:, 0])
            rest = remaining[~fit2.inliers]
            r = take_rows(pts, rest)
            above = take_rows(r, (r[:, 0] >= lo) & (r[:, 0] <= hi) & (l2.residuals(r) > thr))
            if above.shape[0] >= max(min_face, CORNER_TOP_FRACTION * p2.shape[0]):
                top = ransac(above, "line", threshold=thr, rng=gen, **kw)
                iters += top.iterations
                if top and top.n_inliers >= CORNER_TOP_FRACTION * p2.shape[0]:
                    xt = above[top.inliers, 0]
                    if (xt.max() - xt.min()) >= CORNER_TOP_COVER * (hi - lo):
                        why = "clutter: a surface lies above it across its x-span"
        if why is None:
            v = l1.intersect(l2)
            if not isinstance(v, np.ndarray):
                why = "parallel to the first face"
            else:
                g1 = _nearest(p1, v)
                g2 = _nearest(p2, v)
                a1, f1 = _ray_angle(l1, p1, v)
                a2, f2 = _ray_angle(l2, p2, v)
                if max(g1, g2) > max_gap:
                    why = f"faces meet {max(g1, g2):.2f} mm from the data (> {max_gap:.3g} mm)"
                elif min(f1, f2) < CORNER_RAY_FRACTION:
                    why = "a face extends across the vertex (not a corner)"
        if why is not None:
            rejected.append(why)
            remaining = np.setdiff1d(remaining, drop, assume_unique=True)
            continue
        in2 = np.zeros(n, bool)
        in2[drop] = True
        # A face is a ray: points near a line's extension beyond the vertex (clutter under the
        # other face, spikes) are not on that face.
        u1 = np.array([math.cos(a1), math.sin(a1)])
        u2 = np.array([math.cos(a2), math.sin(a2)])
        rx = pts[:, 0] - v[0]
        rz = pts[:, 1] - v[1]
        in1 = in1 & (rx * u1[0] + rz * u1[1] > -thr)
        in2 &= rx * u2[0] + rz * u2[1] > -thr
        p1, p2 = take_rows(pts, in1), take_rows(pts, in2)
        cov = _vertex_cov(l1, p1, l2, p2, v)
        corner = models.Corner.from_params(xc=float(v[0]), zc=float(v[1]), phi1=a1, phi2=a2)
        return CornerResult(model=corner, lines=(l1, l2), fits=(fit1, fit2), inliers1=in1,
                            inliers2=in2, corner=np.asarray(v, float), corner_cov=cov,
                            success=True, reason=None, threshold=thr, rejected=tuple(rejected),
                            iterations=iters)
    reason = "no second face" + (f" ({'; '.join(rejected)})" if rejected else "")
    return fail(reason, thr, (fit1,), in1, rejected, iters)
