"""The paper's square-ellipse, ``|u/a|**p + |v/b|**p = 1`` (p = 2: the ellipse), with exact distances
(the compiled foot-point solver of models.conic) and robust starts for its fits.
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.models.base import (
    COLLINEAR_TOL,
    MAX_COND,
    MAX_RADIUS_FACTOR,
    EstimateFailure,
    as_points,
    normalise,
    point_weights,
    wrap_angle,
)
from deburr_lab.models.conic import ClosedCurve, closed_curve_eval, conic_to_ellipse

__all__ = ['Superellipse']


SUPER_SAMPLE_NFEV = 40     # MINPACK evaluations of a six-point superellipse hypothesis.

SUPER_SAMPLE_TOL = 1e-3    # ... whose largest distance to its points (scaled) must end below it:

                           # 1e-4 of a ~10 mm sample is 1 um, below the sensor noise.
SUPER_SUBSAMPLE = 300      # points of the superellipse fit's coarse stage (choice of start) ...

SUPER_COARSE_NFEV = 60     # ... and its function evaluations per start (10-40 when it converges);

SUPER_FINE_NFEV = 12       # evaluations of the polish on every point (2-6 from the coarse fit).

SUPER_MIN_AXIS = 1e-6      # a semi-axis below this (scaled: 1e-6 of the points' spread) has

                           # collapsed onto a line: the fit is a failure.
SUPER_XTOL = 1e-8          # MINPACK's relative step (1e-8 of a 20 mm part is 0.2 nm) and cost

SUPER_FTOL = 1e-10         # decrease (distances change by < 1e-5 of themselves) that end a fit.

SUPER_POOR_FACTOR = 2.0    # a coarse fit whose RMS distance exceeds this times the points' scatter

                           # (their noise) is poor: the next start is tried.
SUPER_P_BOUNDS = (1.0, 12.0)  # superellipse exponents: convex shapes, up to nearly a rectangle.

# ----------------------------------------------------------------------------------------------
class Superellipse(ClosedCurve):
    """Superellipse (the paper's square-ellipse) ``|u/a|^p + |v/b|^p = 1`` in a rotated frame.

    Parameters ``xc, zc, a, b, theta, p`` (``p = 2`` is the ellipse, large p nears a rectangle).
    Residuals are exact orthogonal distances (foot points by a safeguarded Newton iteration on
    the curve, :func:`_super_kernel_py`; ~1e-11 mm on points of the curve), positive outside,
    for the convex shapes ``p >= 1`` that the fits are bounded to (:data:`SUPER_P_BOUNDS`); for
    a star-shaped ``p < 1`` (only via :meth:`from_params`) they are the distance to a point of
    the curve that is locally nearest, an upper bound.
    ``from_sample`` (6 points, ~1.5 ms): the conic through them as the ellipse start (or a
    symmetric arc over their chord when that conic is no ellipse), then MINPACK
    Levenberg-Marquardt in all six parameters. ``from_estimate`` (~20 ms on 3,000 points):
    ranked starts refined on a subsample until one fits within the points' noise, then polished
    on every point (see :data:`SUPER_POOR_FACTOR`). The distance kernel is compiled with numba
    on first use (~1 s once, cached on disk).
    """

    name = "superellipse"
    min_samples = 6
    n_params = 6
    param_names = ("xc", "zc", "a", "b", "theta", "p")

    def __init__(self, xc, zc, a, b, theta, p):
        self.xc, self.zc, self.a, self.b = float(xc), float(zc), float(a), float(b)
        self.theta, self.p = float(theta), float(p)

    @property
    def params(self):
        return {"xc": self.xc, "zc": self.zc, "a": self.a, "b": self.b, "theta": self.theta,
                "p": self.p}

    @classmethod
    def from_params(cls, **params):
        p = cls._check_params(params)
        if not (p["a"] > 0 and p["b"] > 0 and p["p"] > 0):
            raise DataError(None, f"superellipse: a, b, p must be > 0, got {p}")
        return cls(**p)

    @classmethod
    def from_sample(cls, points):
        """Superellipse through six points (a cheap RANSAC hypothesis); more points: a fit.

        The conic through the points, when it is an ellipse, starts ``p`` at 2; otherwise a
        symmetric arc over the chord of the outermost points starts it at 4. Then at most
        :data:`SUPER_SAMPLE_NFEV` MINPACK Levenberg-Marquardt evaluations in all six parameters. A failure
        (with the reason) when the sample is degenerate or the steps do not reach the points.
        """
        pts = as_points(points)
        if pts.shape[0] < 6:
            return EstimateFailure(f"superellipse needs 6 points, got {pts.shape[0]}")
        if pts.shape[0] > 6:
            return cls.from_estimate(pts)
        centre, scale = normalise(pts)
        if not scale > 0:
            return EstimateFailure("coincident sample points")
        q = (pts - centre) / scale
        q = q[np.argsort(q[:, 0], kind="stable")]
        x, z = q[:, 0], q[:, 1]
        d = np.column_stack([x * x, x * z, z * z, x, z, np.ones(6)])
        _, sv, vt = np.linalg.svd(d)
        if sv[4] <= sv[0] / MAX_COND:       # rank < 5: the points fix no unique conic
            return EstimateFailure("degenerate sample (points on a line or a line pair)")
        ell = conic_to_ellipse(vt[-1], np.zeros(2), 1.0)
        if ell:
            x0 = np.array([ell.xc, ell.zc, ell.a, ell.b, ell.theta, 2.0])
        else:
            starts = _superellipse_starts(q, factors=(1.2,), powers=(4.0,))
            if not starts:
                return EstimateFailure("degenerate sample (no arc over the chord)")
            x0 = starts[0]
        prm = _super_lm(q, np.ones(6), x0, SUPER_SAMPLE_NFEV)
        if prm is None:
            return EstimateFailure("superellipse steps diverged")
        if min(prm[2], prm[3]) <= SUPER_MIN_AXIS:
            return EstimateFailure("degenerate superellipse (an axis collapsed: points on a line)")
        res = _super_res_jac(q, prm, want_jac=False)[0]
        if not np.max(np.abs(res)) <= SUPER_SAMPLE_TOL:
            return EstimateFailure("superellipse steps did not reach the sample points")
        return cls._from_normalised(prm, centre, scale, pts)

    @classmethod
    def from_estimate(cls, points, weights=None):
        """Least squares of the orthogonal distances (MINPACK Levenberg-Marquardt, exact Jacobian).

        Starts (:func:`_super_fit_starts`): the least-squares conic's ellipse (``p = 2``) and
        symmetric arcs over the chord of the end points, ranked by their cost on a subsample of
        :data:`SUPER_SUBSAMPLE` points. Starts are refined on that subsample in this order until
        one reaches an RMS distance within :data:`SUPER_POOR_FACTOR` times the points' own
        scatter (:func:`_scatter_noise`; the top arc of a superellipse has several local minima,
        so a poor result is not final); the best is then polished on every point.
        """
        pts = as_points(points)
        w = point_weights(weights, pts.shape[0])
        if pts.shape[0] < 6:
            return EstimateFailure(f"superellipse needs at least 6 points, got {pts.shape[0]}")
        centre, scale = normalise(pts, w)
        if not scale > 0:
            return EstimateFailure("all points coincide")
        q = (pts - centre) / scale
        sw = np.ones(q.shape[0]) if w is None else np.sqrt(w)
        n = q.shape[0]
        spread = np.linalg.svd(q * sw[:, None], compute_uv=False)
        if spread[1] <= COLLINEAR_TOL * spread[0]:
            return EstimateFailure("collinear points")
        sub = np.unique(np.linspace(0, n - 1, min(n, SUPER_SUBSAMPLE)).astype(int))
        qs, sws = q[sub], sw[sub]
        starts = _super_fit_starts(q, qs, sws)
        if not starts:
            return EstimateFailure("no starting shape (points nearly collinear)")
        costs = [_super_cost(qs, sws, s) for s in starts]
        good = SUPER_POOR_FACTOR ** 2 * _scatter_noise(q) ** 2 * float(np.sum(sws * sws))
        best, best_cost = None, math.inf
        for k in sorted(range(len(starts)), key=costs.__getitem__):
            prm = _super_lm(qs, sws, starts[k], SUPER_COARSE_NFEV)
            if prm is None:
                continue
            cost = _super_cost(qs, sws, prm)
            if cost < best_cost:
                best, best_cost = prm, cost
            if best_cost <= good:
                break                         # within the noise: the other starts can't matter
        if best is None:
            return EstimateFailure("superellipse fit failed at every start")
        if sub.size < n:
            fine = _super_lm(q, sw, best, SUPER_FINE_NFEV)
            if fine is not None and _super_cost(q, sw, fine) <= _super_cost(q, sw, best):
                best = fine
        if min(best[2], best[3]) <= SUPER_MIN_AXIS:
            return EstimateFailure("degenerate superellipse (an axis collapsed: points on a line)")
        return cls._from_normalised(best, centre, scale, pts)

    @classmethod
    def _from_normalised(cls, prm, centre, scale, pts):
        xc, zc, a, b, th, pw = prm
        cc = centre + scale * np.array([xc, zc])
        return cls(cc[0], cc[1], a * scale, b * scale, wrap_angle(th), pw)._fit_arc(pts)

    # curve C(t) = (a sgn(cos t)|cos t|^(2/p), b sgn(sin t)|sin t|^(2/p)) in the frame
    def _frame_curve(self, t):
        ct, st = np.cos(t), np.sin(t)
        e = 2.0 / self.p
        return (self.a * np.sign(ct) * np.abs(ct) ** e, self.b * np.sign(st) * np.abs(st) ** e)

    def _frame(self, pts):
        c, s = math.cos(self.theta), math.sin(self.theta)
        d = pts - np.array([self.xc, self.zc])
        return np.column_stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c])

    def _implicit(self, uv):
        return np.abs(uv[:, 0] / self.a) ** self.p + np.abs(uv[:, 1] / self.b) ** self.p - 1.0

    def _eval(self, pts, want_jac=False):
        """(res, foot, normal, jac) of ``(N, 2)`` points: the compiled kernel's outputs."""
        return closed_curve_eval(pts, self.xc, self.zc, self.a, self.b, self.theta, self.p, want_jac)

    def _res_jac(self, pts):
        res, _, _, jac = self._eval(pts, True)
        return res, jac

    def residuals(self, points):
        """``(N,)`` signed orthogonal distance (exact foot points), positive outside."""
        return self._eval(as_points(points))[0]

    def project(self, points):
        """``(N, 2)`` foot points on the curve."""
        return self._eval(as_points(points))[1]

    def normal(self, points):
        """``(N, 2)`` outward unit normal at the foot point."""
        return self._eval(as_points(points))[2]

    def _angle_of(self, pts):
        uv = self._frame(pts)
        return np.arctan2(uv[:, 1] / self.b, uv[:, 0] / self.a)

    def _semi_axes(self):
        return max(self.a, self.b), min(self.a, self.b)

    def _x_extent(self):
        # (sampled: a superellipse's extreme x has no closed form for every p and theta; 1,024
        # samples put it within 2e-5 of the semi-axis)
        x = self._param_points(np.linspace(0.0, 2 * math.pi, 1024, endpoint=False))[:, 0]
        return float(x.min()), float(x.max())

    def _param_points(self, t):
        u, v = self._frame_curve(t)
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.column_stack([self.xc + u * c - v * s, self.zc + u * s + v * c])

def _super_res_jac(q, prm, want_jac=True):
    res, _, _, jac = closed_curve_eval(q, *prm, want_jac)
    return res, jac

def _super_cost(q, sw, prm):
    res = _super_res_jac(q, prm, want_jac=False)[0]
    return float(np.sum((sw * res) ** 2))

def _super_lm(q, sw, x0, max_nfev):
    """MINPACK Levenberg-Marquardt (``scipy.optimize.least_squares(method="lm")``) of a
    superellipse's weighted distances from ``x0``; None when it fails or leaves finite values.

    The curve depends on ``|a|``, ``|b|`` and ``p`` clipped to :data:`SUPER_P_BOUNDS`; the
    result is returned in that canonical form.
    """
    from scipy.optimize import least_squares

    lo, hi = SUPER_P_BOUNDS

    def canon(pp):
        out = pp.copy()
        out[2:4] = np.maximum(np.abs(out[2:4]), 1e-9)
        out[5] = min(max(out[5], lo), hi)
        return out

    def fun(pp):
        return sw * _super_res_jac(q, canon(pp), want_jac=False)[0]

    def jac(pp):
        jm = _super_res_jac(q, canon(pp))[1] * sw[:, None]
        jm[:, 2:4] *= np.where(pp[2:4] < 0, -1.0, 1.0)
        if not lo <= pp[5] <= hi:
            jm[:, 5] = 0.0
        return jm

    try:
        with np.errstate(all="ignore"):
            sol = least_squares(fun, x0, jac=jac, method="lm", x_scale="jac", max_nfev=max_nfev,
                                xtol=SUPER_XTOL, ftol=SUPER_FTOL)
    except (ValueError, np.linalg.LinAlgError):
        return None
    prm = canon(sol.x)
    if not np.all(np.isfinite(prm)) or prm[2] > MAX_RADIUS_FACTOR or prm[3] > MAX_RADIUS_FACTOR:
        return None
    return prm

def _super_fit_starts(q, qs, sws):
    """Starting parameters of a superellipse fit (normalised points ``q``, subsample ``qs``).

    The ellipse of the least-squares conic through the subsample (``p = 2``) when it is one,
    then :func:`_superellipse_starts` over the chord of the end points.
    """
    x, z = qs[:, 0], qs[:, 1]
    d = np.column_stack([x * x, x * z, z * z, x, z, np.ones_like(x)]) * sws[:, None]
    out = []
    if qs.shape[0] >= 6:
        _, sv, vt = np.linalg.svd(d, full_matrices=False)
        if sv[4] > sv[0] / MAX_COND:
            ell = conic_to_ellipse(vt[-1], np.zeros(2), 1.0)
            if ell:
                out.append(np.array([ell.xc, ell.zc, ell.a, ell.b, ell.theta, 2.0]))
    return out + _superellipse_starts(q)

def _scatter_noise(q):
    """Robust noise scale of points in scan order: the distances of each point from the chord
    of its two neighbours (``1.5 sigma**2`` variance for independent noise), MAD-scaled.

    On points out of scan order it overestimates (neighbours far apart): the fit's "poor"
    test then never fires, the cheap path is kept.
    """
    if q.shape[0] < 5:
        return math.inf
    a, m, b = q[:-2], q[1:-1], q[2:]
    ch = b - a
    ln = np.hypot(ch[:, 0], ch[:, 1])
    ok = ln > 0
    h = np.abs(ch[ok, 0] * (m[ok, 1] - a[ok, 1]) - ch[ok, 1] * (m[ok, 0] - a[ok, 0])) / ln[ok]
    if h.size == 0:
        return math.inf
    return float(np.median(h)) * 1.4826 / math.sqrt(1.5)

def _superellipse_starts(q, factors=(1.05, 1.2, 1.5), powers=(2.5, 4.0, 7.0)):
    """Initial superellipse parameters for an arc seen from one side (normalised points).

    In the frame of the chord between the end points, a symmetric superellipse through both ends
    with its top at the highest point over the chord; half-width ``a`` = ``factors`` times half
    the chord, exponent ``p`` in ``powers``.
    """
    chord = q[-1] - q[0]
    half = 0.5 * math.hypot(chord[0], chord[1])
    if not half > 0:
        return []
    d = chord / (2 * half)
    nrm = np.array([-d[1], d[0]])
    mid = 0.5 * (q[0] + q[-1])
    v = (q - mid) @ nrm
    if abs(v.max()) < abs(v.min()):
        nrm, v = -nrm, -v
    top = float(v.max())
    if not top > 0:
        return []
    theta = math.atan2(nrm[1], nrm[0]) - math.pi / 2
    out = []
    for f in factors:
        for p in powers:
            g = (1.0 - f ** -p) ** (1.0 / p)
            b = top / (1.0 - g)
            c = mid + (top - b) * nrm
            out.append(np.array([c[0], c[1], f * half, b, theta, p]))
    return out
