"""Circle and ellipse (closed curves, positive outside): algebraic fits refined geometrically, exact
orthogonal distances (Eberly's ellipse distance).
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.models.base import (
    COINCIDENT_TOL,
    COLLINEAR_TOL,
    KERNEL_CIRCLE,
    MAX_COND,
    MAX_RADIUS_FACTOR,
    Capabilities,
    CurveModel,
    EstimateFailure,
    as_points,
    gauss_newton,
    normalise,
    point_weights,
)

__all__ = ['Circle', 'Ellipse']


ELLIPSE_MAX_ITER = 20      # the ellipse's refinement converges in 3-5 steps on elliptic data;

ELLIPSE_ROOT_ITER = 60     # safeguarded Newton steps of Eberly's ellipse distance (normalised

                           # data): converges in 5-16; bisection alone would reach 2**-60.
ELLIPSE_ROOT_RTOL = 1e-13  # relative step that ends it: 1e-13 of a unit ellipse, 2 pm at 20 mm.

# Gauss-Newton steps of a circle's geometric refinement: 3-6 on circular data; on points that
# are no circle (a candidate in model selection) it creeps towards a line for all 50 of
# GN_MAX_ITER (2 ms on a real row), and 20 leave it just as rejected.
CIRCLE_MAX_ITER = 20

# Refinement steps from a direct fit that is a sliver already (axis ratio above half the
# degenerate one): it only creeps along the degenerate valley (20 steps on StripGroove's rows,
# 4.5 ms, to end at ratios of 200-270), and 5 say where it goes.
ELLIPSE_SLIVER_ITER = 5

SUPER_FOOT_ITER = 60       # safeguarded Newton steps of a superellipse foot point: 3-6 from the

                           # point's own coordinate; bisection alone would reach 2**-60.
SUPER_FOOT_XTOL = 1e-14    # ... ending when a step is below 1e-14 of the semi-axis (0.3 pm at 30 mm).

SUPER_DEEP = 0.1           # a point with |u/a|^p + |v/b|^p < 1 - SUPER_DEEP is deep inside: its

SUPER_SCAN = 16            # foot is bracketed by a scan of each piece at SUPER_SCAN + 1 points.

# Degenerate closed curves (issue 13 req. 4; ClosedCurve.degeneracy). A near-flat face fitted by
# an ellipse came out a = 24 mm, b = 0.07 mm (ratio 340): its ends curl back within 0.1 mm of
# the face, so points below the face past them get positive ("outside") distances.
DEGENERATE_AXIS_RATIO = 100.0   # longer / shorter semi-axis above this: a sliver, not a section
DEGENERATE_RADIUS_FACTOR = 1000.0  # a semi-axis above this x the points' extent: its sagitta over
                                   # the points is < 1/8000 of their extent (1.3 um over 10 mm),
                                   # a line within the noise
DEGENERATE_SIDE = 0.025         # more than this share of the points beside the curve's x-extent
                                # on one side: the curve does not span them (a sensor sees a
                                # closed curve's upper arc only between its extreme x)

# --- closed-curve distances (compiled with numba on first use) ---------------------------------
# The superellipse |u/a|^p + |v/b|^p = 1 (p = 2: the ellipse), used by Ellipse and Superellipse.
def _super_kernel_py(pts, xc, zc, a, b, theta, p, want_jac, res, foot, nrm, jac):
    """Signed distances of ``pts`` to a superellipse, with foot points, outward unit normals (world)
    and, when ``want_jac``, the Jacobian ``d res / d(xc, zc, a, b, theta, p)``; fills the outputs.

    Each quadrant of the curve is split where its slope is -1 into a top piece, the graph
    ``v = b (1 - (u/a)^p)^(1/p)`` over ``u``, and a side piece, the same graph with u and v (and a
    and b) swapped; on each piece ``|slope| <= 1``, so the foot parameter is well conditioned.
    A point is folded into the first quadrant (the nearest point of a symmetric convex curve lies
    in the point's own quadrant); on each piece a safeguarded Newton iteration (bisection when a
    step leaves the bracket) finds the zero of the squared distance's derivative, starting from
    the point's own coordinate; the nearer of the two pieces' feet is the foot point. The sign
    (positive outside) comes from the implicit function. The Jacobian uses the envelope theorem:
    pose derivatives are ``-n . dC``, shape derivatives the curve's normal displacement
    ``dF/dq / |grad F|`` at the foot (``F = |u/a|^p + |v/b|^p - 1``).
    """
    c, s = math.cos(theta), math.sin(theta)
    p2 = p == 2.0          # an ellipse: squares and square roots instead of pow (3x faster)
    if p > 1.0 + 1e-9:
        lr = min(max(math.log(b / a) / (p - 1.0), -60.0), 60.0)
    else:                                  # p = 1 (a rhombus): one piece covers the quadrant
        lr = -60.0 if b < a else 60.0
    e = p * lr
    l1p = e + math.log1p(math.exp(-e)) if e > 0.0 else math.log1p(math.exp(e))
    ls = -l1p / p                          # split point: (u/a, v/b) = (exp(ls), exp(ls + lr))
    ends = (a * math.exp(ls), b * math.exp(ls + lr))
    for i in range(pts.shape[0]):
        dx, dz = pts[i, 0] - xc, pts[i, 1] - zc
        u, v = dx * c + dz * s, -dx * s + dz * c
        qu, qv = abs(u), abs(v)
        best = math.inf
        fu = fv = nu = nv = 0.0
        # deep inside, the squared distance along a piece may have several minima: a coarse scan
        # picks the bracket; elsewhere it has one and the point's own coordinate is the seed
        deep = ((qu / a) ** 2 + (qv / b) ** 2 if p2 else (qu / a) ** p + (qv / b) ** p) \
            < 1.0 - SUPER_DEEP
        for k in range(2):
            if k == 0:
                X, Y, A, B, lo, hi = qu, qv, a, b, 0.0, ends[0]
            else:
                X, Y, A, B, lo, hi = qv, qu, b, a, 0.0, ends[1]
            iterate = True
            if deep:
                jbest, dbest = 0, math.inf
                for j in range(SUPER_SCAN + 1):
                    x = hi * j / SUPER_SCAN
                    r = x / A
                    h = max(1.0 - (r * r if p2 else r ** p), 0.0)
                    dj = (x - X) ** 2 + (B * (math.sqrt(h) if p2 else h ** (1.0 / p)) - Y) ** 2
                    if dj < dbest:
                        jbest, dbest = j, dj
                step = hi / SUPER_SCAN
                x, lo, hi = step * jbest, step * max(jbest - 1, 0), step * min(jbest + 1, SUPER_SCAN)
            else:
                # the far end first: when the squared distance still falls there, the foot lies
                # on the other piece (or at the split point) and this piece needs no iteration
                x = hi
                r = x / A
                rp1 = r if p2 else r ** (p - 1.0)
                h = max(1.0 - rp1 * r, 1e-300)
                hq = math.sqrt(h) if p2 else h ** (1.0 / p)
                g = B * hq
                g1 = -B / A * rp1 * hq / h
                iterate = (x - X) + (g - Y) * g1 > 0.0
                if iterate:
                    x = min(max(X, lo), hi)
            if iterate:
                for _ in range(SUPER_FOOT_ITER):
                    r = x / A
                    rp1 = r if p2 else r ** (p - 1.0)
                    h = max(1.0 - rp1 * r, 1e-300)
                    hq = math.sqrt(h) if p2 else h ** (1.0 / p)
                    g = B * hq
                    g1 = -B / A * rp1 * hq / h
                    d1 = (x - X) + (g - Y) * g1
                    if d1 < 0.0:
                        lo = x
                    else:
                        hi = x
                    g2 = -B * (p - 1.0) / (A * A) * (1.0 if p2 else r ** (p - 2.0)) * hq / (h * h)
                    d2 = 1.0 + g1 * g1 + (g - Y) * g2
                    xn = 0.5 * (lo + hi)
                    if d2 > 0.0 and d2 < math.inf:
                        xt = x - d1 / d2
                        if lo <= xt <= hi:
                            xn = xt
                    if abs(xn - x) <= SUPER_FOOT_XTOL * A or hi - lo <= SUPER_FOOT_XTOL * A:
                        break              # x, g, g1 agree to within the (tiny) last step
                    x = xn
            d = (x - X) ** 2 + (g - Y) ** 2
            if d < best:
                best = d
                if k == 0:
                    fu, fv, nu, nv = x, g, -g1, 1.0
                else:
                    fu, fv, nu, nv = g, x, 1.0, -g1
        ln = math.sqrt(nu * nu + nv * nv)
        nu, nv = nu / ln, nv / ln
        dist = math.sqrt(best)
        # the foot is the nearest point of a convex curve: the point is outside iff it lies on
        # the outward normal's side
        res[i] = dist if (qu - fu) * nu + (qv - fv) * nv >= 0.0 else -dist
        ra, rb = fu / a, fv / b            # first quadrant, before the signs are restored
        if u < 0.0:
            fu, nu = -fu, -nu
        if v < 0.0:
            fv, nv = -fv, -nv
        nx, nz = nu * c - nv * s, nu * s + nv * c
        foot[i, 0], foot[i, 1] = xc + fu * c - fv * s, zc + fu * s + fv * c
        nrm[i, 0], nrm[i, 1] = nx, nz
        if want_jac:
            jac[i, 0] = -nx
            jac[i, 1] = -nz
            jac[i, 4] = nu * fv - nv * fu      # rotating the curve moves the foot by (-fv, fu)
            wa, wb = (ra * ra, rb * rb) if p2 else (ra ** p, rb ** p)
            ga, gb = (ra / a, rb / b) if p2 else (ra ** (p - 1.0) / a, rb ** (p - 1.0) / b)
            gn = math.sqrt(ga * ga + gb * gb)
            if gn > 0.0 and gn < math.inf:
                la = wa * math.log(ra) if ra > 0.0 else 0.0
                lb = wb * math.log(rb) if rb > 0.0 else 0.0
                jac[i, 2] = -wa / (a * gn)
                jac[i, 3] = -wb / (b * gn)
                jac[i, 5] = (la + lb) / (p * gn)
            else:
                jac[i, 2] = jac[i, 3] = jac[i, 5] = 0.0

_SUPER_KERNEL = []

def _super_kernel():
    """The compiled :func:`_super_kernel_py` (numba, cached on disk; compiled on first use)."""
    if not _SUPER_KERNEL:
        from numba import njit

        _SUPER_KERNEL.append(njit(cache=True, nogil=True, error_model="numpy")(_super_kernel_py))
    return _SUPER_KERNEL[0]

def closed_curve_eval(pts, xc, zc, a, b, theta, p, want_jac):
    """``(res, foot, normal, jac)`` of ``(N, 2)`` points and the superellipse ``xc, zc, a, b,
    theta, p`` (``p = 2``: an ellipse): signed distances (positive outside), foot points, outward
    unit normals and, with ``want_jac``, the (N, 6) Jacobian of the distances
    (:func:`_super_kernel_py`, compiled)."""
    n = pts.shape[0]
    res, foot, nrm = np.empty(n), np.empty((n, 2)), np.empty((n, 2))
    jac = np.empty((n if want_jac else 0, 6))
    _super_kernel()(np.ascontiguousarray(pts, dtype=np.float64), float(xc), float(zc), float(a),
                    float(b), float(theta), float(p), bool(want_jac), res, foot, nrm, jac)
    return res, foot, nrm, jac

# ----------------------------------------------------------------------------------------------
# ClosedCurve.evaluate's coarse search grid: about this many angles around the curve (public:
# the compiled cutter placement of a circle, toolpath._geometry_kernels, searches the same grid)
ARC_COARSE = 6400
_ARC_COARSE = ARC_COARSE


class ClosedCurve(CurveModel):
    """Helpers of closed curves (circle, ellipse, superellipse): evaluation over an x range,
    the degeneracy test."""

    arc = None   # (theta_start, theta_end) of the fitted points, for evaluate()
    capabilities = Capabilities(closed=True)

    def _semi_axes(self):
        """(longer, shorter) semi-axis, mm."""
        raise NotImplementedError

    def _x_extent(self):
        """(xmin, xmax) of the whole closed curve, mm."""
        raise NotImplementedError

    def degeneracy(self, points):
        """Why this curve cannot stand for the profile ``points``, or None when it can.

        - axis ratio > :data:`DEGENERATE_AXIS_RATIO` (a sliver: its ends curl back within a
          fraction of a millimetre of the points);
        - a semi-axis > :data:`DEGENERATE_RADIUS_FACTOR` x the diagonal of the points' bounding
          box (the points are as good as straight);
        - more than :data:`DEGENERATE_SIDE` of the points beside the curve's x-extent on one
          side (the curve does not span them: points past its ends get distances to its far
          side).

        Parameters
        ----------
        points : (N, 2) float array
            The profile (or the points the curve is to describe), mm.

        Returns
        -------
        str or None

        Examples
        --------
        >>> Ellipse(0.0, 0.0, 24.0, 0.07, 0.0).degeneracy(np.array([[-20.0, 0.07], [20.0, 0.07]]))
        'axis ratio 343 > 100'
        >>> Circle(0.0, 0.0, 10.0).degeneracy(np.array([[-25.0, 0.0], [-5.0, 9.0], [5.0, 9.0]]))
        'does not span the points: 33 % of them beside its x-extent [-10, 10] mm'
        >>> print(Circle(0.0, 0.0, 10.0).degeneracy(np.array([[-5.0, 8.7], [5.0, 8.7]])))
        None
        """
        pts = as_points(points)
        big, small = self._semi_axes()
        if not small > 0 or big / small > DEGENERATE_AXIS_RATIO:
            ratio = math.inf if not small > 0 else big / small
            return f"axis ratio {ratio:.0f} > {DEGENERATE_AXIS_RATIO:.0f}"
        if pts.shape[0] == 0:
            return None
        extent = float(math.hypot(*np.ptp(pts, axis=0)))
        if big > DEGENERATE_RADIUS_FACTOR * extent:
            return (f"semi-axis {big:.4g} mm > {DEGENERATE_RADIUS_FACTOR:.0f} x the points' "
                    f"extent ({extent:.3g} mm)")
        lo, hi = self._x_extent()
        n = pts.shape[0]
        beside = max(np.count_nonzero(pts[:, 0] < lo), np.count_nonzero(pts[:, 0] > hi)) / n
        if beside > DEGENERATE_SIDE:
            return (f"does not span the points: {100 * beside:.0f} % of them beside its x-extent "
                    f"[{lo:.3g}, {hi:.3g}] mm")
        return None

    def _param_points(self, t):
        raise NotImplementedError

    def _angle_of(self, pts):
        raise NotImplementedError

    def _fit_arc(self, pts):
        ang = self._angle_of(pts)
        # smallest arc covering every point's angle: cut the circle at the largest gap
        a = np.sort(np.mod(ang, 2 * math.pi))
        gaps = np.diff(np.concatenate([a, [a[0] + 2 * math.pi]]))
        k = int(np.argmax(gaps))
        start = a[(k + 1) % a.size]
        end = start + 2 * math.pi - gaps[k]
        self.arc = (float(start), float(end))
        return self._with_range(pts)

    def _arc_ends(self, lo, hi, size, stride):
        """Angles ``(ta, tb)`` of the first and last grid angle ``2 pi k / size`` of the highest
        run of consecutive grid angles whose points have ``lo <= x <= hi``; ``None`` when no grid
        point is inside, ``"all"`` when all are.

        With ``stride > 1`` the grid is first evaluated at every ``stride``-th angle; an interval
        between two such angles whose ends lie, by more than twice the longest chord between
        neighbouring coarse points, inside the range (or outside on one side) is inside (outside)
        at every grid angle; only the others are evaluated at every grid angle. A run's height
        is the mean z of its grid angles (a decided interval's first point standing for its
        angles).
        """
        step = 2 * math.pi / size
        kc = np.arange(0, size, stride)
        pc = self._param_points(kc * step)
        lengths = np.diff(np.append(kc, size))
        if stride == 1:
            start, length, inside, z = kc, lengths, (pc[:, 0] >= lo) & (pc[:, 0] <= hi), pc[:, 1]
        else:
            nxt = np.roll(pc, -1, axis=0)
            margin = 2.0 * float(np.max(np.hypot(*(nxt - pc).T)))
            x0, x1 = np.minimum(pc[:, 0], nxt[:, 0]), np.maximum(pc[:, 0], nxt[:, 0])
            sure = (x0 - margin >= lo) & (x1 + margin <= hi)
            unsure = ~sure & (x1 + margin >= lo) & (x0 - margin <= hi)
            # elements: a decided interval, or one grid angle of an undecided interval
            first = np.repeat(kc[unsure], lengths[unsure])
            k = first + np.arange(first.size) - np.repeat(np.cumsum(lengths[unsure])
                                                          - lengths[unsure], lengths[unsure])
            pk = self._param_points(k * step)
            start = np.concatenate([kc[~unsure], k])
            order = np.argsort(start, kind="stable")
            start = start[order]
            length = np.concatenate([lengths[~unsure], np.ones(k.size, dtype=np.int64)])[order]
            inside = np.concatenate([sure[~unsure], (pk[:, 0] >= lo) & (pk[:, 0] <= hi)])[order]
            z = np.concatenate([pc[~unsure, 1], pk[:, 1]])[order]
        if not inside.any():
            return None
        if inside.all():
            return "all"
        # runs of consecutive inside elements on the closed curve; keep the highest one (mean z
        # of its grid angles, a decided interval counted by its first point)
        begin = int(np.argmin(inside))          # an outside element: runs don't wrap from here
        roll = np.roll(inside, -begin)
        idx = np.roll(np.arange(inside.size), -begin)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], roll.astype(int), [0]])))
        runs = [(edges[i], edges[i + 1]) for i in range(0, edges.size, 2)]
        wz = (length * z)[idx]
        w = length[idx]
        best = max(runs, key=lambda r: wz[r[0]:r[1]].sum() / w[r[0]:r[1]].sum())
        ka = int(start[idx[best[0]]])
        last = idx[best[1] - 1]
        kb = int(start[last] + length[last] - 1)
        ta, tb = ka * step, kb * step
        if tb < ta:
            tb += 2 * math.pi
        return ta, tb

    def evaluate(self, x_range=None, n=400):
        """``(n, 2)`` points along the curve.

        With ``x_range`` None: the arc covered by the fitted points (the full curve for a model
        built from parameters). With ``x_range``: the upper (sensor side, larger z) arc of the
        curve over that x range, as seen by a sensor looking down.
        """
        if x_range is None:
            t0, t1 = self.arc if self.arc is not None else (0.0, 2 * math.pi)
            return self._param_points(np.linspace(t0, t1, n))
        lo, hi = float(min(x_range)), float(max(x_range))
        size = 16 * n
        # The arc's ends are found on a grid of 16 n angles. A dense nominal asks for n in the
        # thousands (2 um spacing): the grid is searched coarsely first and evaluated in full
        # only near the range's ends (the same ends, at a fraction of the cost).
        ends = self._arc_ends(lo, hi, size, max(1, size // _ARC_COARSE))
        if ends is None:
            return np.empty((0, 2))
        if ends == "all":
            return self._param_points(np.linspace(0.0, 2 * math.pi, n))
        ta, tb = ends
        return self._param_points(np.linspace(ta, tb, n))

class Circle(ClosedCurve):
    """Circle with centre ``(xc, zc)`` and radius ``r``; residuals positive outside.

    ``from_estimate``: algebraic (Kasa) fit on centred, scaled data, then geometric
    Gauss-Newton refinement of the orthogonal distances (the algebraic fit is biased on arcs).
    """

    name = "circle"
    min_samples = 3
    n_params = 3
    param_names = ("xc", "zc", "r")
    capabilities = Capabilities(kernel=(KERNEL_CIRCLE, 0), closed=True)

    def __init__(self, xc, zc, r):
        self.xc, self.zc, self.r = float(xc), float(zc), float(r)

    @property
    def params(self):
        return {"xc": self.xc, "zc": self.zc, "r": self.r}

    @classmethod
    def from_params(cls, **params):
        p = cls._check_params(params)
        if not p["r"] > 0:
            raise DataError(None, f"circle: radius must be > 0, got {p['r']}")
        return cls(**p)

    @classmethod
    def from_sample(cls, points):
        """Circle through three points; collinear or coincident points are a failure."""
        pts = as_points(points)
        if pts.shape[0] < 3:
            return EstimateFailure(f"circle needs 3 points, got {pts.shape[0]}")
        if pts.shape[0] > 3:
            return cls.from_estimate(pts)
        centre, scale = normalise(pts)
        if not scale > 0:
            return EstimateFailure("coincident sample points")
        q = (pts - centre) / scale
        a, b, c = q
        ab, ac = b - a, c - a
        cross = ab[0] * ac[1] - ab[1] * ac[0]
        lens = np.linalg.norm([ab, ac, c - b], axis=1)
        if lens.min() <= COINCIDENT_TOL:
            return EstimateFailure("coincident sample points")
        if abs(cross) <= COLLINEAR_TOL * lens.max() ** 2:
            return EstimateFailure("collinear sample")
        rhs = 0.5 * np.array([ab @ (a + b), ac @ (a + c)])
        m = np.array([ab, ac])
        cq = np.linalg.solve(m, rhs)
        r = float(np.linalg.norm(a - cq))
        if r > MAX_RADIUS_FACTOR:
            return EstimateFailure("collinear sample (radius too large)")
        cc = centre + scale * cq
        return cls(cc[0], cc[1], r * scale)._fit_arc(pts)

    @classmethod
    def from_estimate(cls, points, weights=None):
        """Least squares circle: Kasa on normalised data, then geometric Gauss-Newton."""
        pts = as_points(points)
        w = point_weights(weights, pts.shape[0])
        if pts.shape[0] < 3:
            return EstimateFailure(f"circle needs at least 3 points, got {pts.shape[0]}")
        centre, scale = normalise(pts, w)
        if not scale > 0:
            return EstimateFailure("all points coincide")
        q = (pts - centre) / scale
        sw = np.ones(q.shape[0]) if w is None else np.sqrt(w)
        # Kasa: x^2 + z^2 + D x + E z + F = 0, linear in (D, E, F)
        a = np.column_stack([q, np.ones(q.shape[0])]) * sw[:, None]
        rhs = -np.sum(q * q, axis=1) * sw
        sol, _, rank, sv = np.linalg.lstsq(a, rhs, rcond=None)
        if rank < 3 or sv[-1] <= sv[0] / MAX_COND:
            return EstimateFailure("collinear points")
        c = -0.5 * sol[:2]
        r2 = float(c @ c - sol[2])
        if not r2 > 0 or math.sqrt(r2) > MAX_RADIUS_FACTOR:
            return EstimateFailure("collinear points (radius too large)")
        p = np.array([c[0], c[1], math.sqrt(r2)])
        p = gauss_newton(lambda pp: _circle_res_jac(q, pp), p, sw, max_iter=CIRCLE_MAX_ITER)
        if p is None or not p[2] > 0 or p[2] > MAX_RADIUS_FACTOR:
            return EstimateFailure("geometric refinement failed (points nearly collinear)")
        cc = centre + scale * p[:2]
        return cls(cc[0], cc[1], p[2] * scale)._fit_arc(pts)

    def _angle_of(self, pts):
        return np.arctan2(pts[:, 1] - self.zc, pts[:, 0] - self.xc)

    def _semi_axes(self):
        return self.r, self.r

    def _x_extent(self):
        return self.xc - self.r, self.xc + self.r

    def _param_points(self, t):
        return np.column_stack([self.xc + self.r * np.cos(t), self.zc + self.r * np.sin(t)])

    def _radial(self, pts):
        d = pts - np.array([self.xc, self.zc])
        rho = np.hypot(d[:, 0], d[:, 1])
        # the centre itself: any direction is a foot direction; take +z (the sensor side)
        safe = rho > 0
        u = np.where(safe[:, None], d / np.where(safe, rho, 1.0)[:, None], np.array([0.0, 1.0]))
        return rho, u

    def residuals(self, points):
        """``(N,)`` signed distance ``|p - c| - r`` (positive outside)."""
        pts = as_points(points)
        return self._radial(pts)[0] - self.r

    def project(self, points):
        pts = as_points(points)
        return np.array([self.xc, self.zc]) + self.r * self._radial(pts)[1]

    def normal(self, points):
        """``(N, 2)`` outward unit normal at the foot point."""
        pts = as_points(points)
        return self._radial(pts)[1]

def _circle_res_jac(q, p):
    d = q - p[:2]
    rho = np.hypot(d[:, 0], d[:, 1])
    rho = np.where(rho > 0, rho, 1e-300)
    res = rho - p[2]
    jac = np.column_stack([-d[:, 0] / rho, -d[:, 1] / rho, -np.ones_like(rho)])
    return res, jac

# ----------------------------------------------------------------------------------------------
def _ellipse_foot(u, v, a, b):
    """Foot points on the axis-aligned ellipse ``(u/a)^2 + (v/b)^2 = 1`` (Eberly's robust method).

    ``u, v`` are ``(N,)`` coordinates in the ellipse frame. Returns ``(fu, fv)``.
    References: D. Eberly, "Distance from a Point to an Ellipse, an Ellipsoid, or a
    Hyperellipsoid" (Geometric Tools, 2013): bisection on the root of
    ``(a u / (t + a^2))^2 + (b v / (t + b^2))^2 = 1`` in the first quadrant (here by Newton
    steps safeguarded by his bisection bracket).
    """
    swap = b > a
    if swap:
        u, v, a, b = v, u, b, a
    su, sv = np.where(u < 0, -1.0, 1.0), np.where(v < 0, -1.0, 1.0)
    y0, y1 = np.abs(u), np.abs(v)
    fu = np.empty_like(y0)
    fv = np.empty_like(y1)
    pos = y1 > 0
    if pos.any():
        e0, e1 = y0[pos], y1[pos]
        z0, z1 = e0 / a, e1 / b
        g = z0 * z0 + z1 * z1 - 1.0
        r0 = (a / b) ** 2
        # root of G(s) = (r0 z0/(s+r0))^2 + (z1/(s+1))^2 - 1 in Eberly's bracket [s0, s1];
        # Newton steps, bisection whenever a step would leave the shrinking bracket (rtsafe)
        lo = z1 - 1.0
        hi = np.where(g < 0, 0.0, np.hypot(r0 * z0, z1) - 1.0)
        s = np.clip(0.0, lo, hi)          # s = 0 is the root for a point on the ellipse
        act = np.arange(s.size)           # points still iterating
        for _ in range(ELLIPSE_ROOT_ITER):
            sa, la, ha, a0, a1 = s[act], lo[act], hi[act], z0[act], z1[act]
            n0, n1 = r0 * a0 / (sa + r0), a1 / (sa + 1.0)
            gs = n0 * n0 + n1 * n1 - 1.0
            dg = -2.0 * (n0 * n0 / (sa + r0) + n1 * n1 / (sa + 1.0))
            above = gs > 0
            la = np.where(above, sa, la)
            ha = np.where(above, ha, sa)
            newton = sa - gs / np.where(dg < 0, dg, -1.0)
            inside = (newton >= la) & (newton <= ha)
            tol = ELLIPSE_ROOT_RTOL * (1.0 + np.abs(sa))
            done = (np.abs(newton - sa) <= tol) | (ha - la <= tol)
            s[act] = np.where(inside, newton, 0.5 * (la + ha))
            lo[act], hi[act] = la, ha
            act = act[~done]
            if act.size == 0:
                break
        fu[pos] = r0 * e0 / (s + r0)
        fv[pos] = e1 / (s + 1.0)
        on = g == 0
        fu[pos] = np.where(on, e0, fu[pos])
        fv[pos] = np.where(on, e1, fv[pos])
    zero = ~pos
    if zero.any():
        e0 = y0[zero]
        numer, denom = a * e0, a * a - b * b
        inner = numer < denom
        x0 = np.where(inner, a * a * e0 / np.where(denom > 0, denom, 1.0), a)
        x0 = np.minimum(x0, a)
        fu[zero] = x0
        fv[zero] = np.where(inner, b * np.sqrt(np.maximum(0.0, 1.0 - (x0 / a) ** 2)), 0.0)
    fu, fv = su * fu, sv * fv
    if swap:
        fu, fv = fv, fu
    return fu, fv

class Ellipse(ClosedCurve):
    """Ellipse: centre ``(xc, zc)``, semi-axes ``a``, ``b``, ``theta`` = a-axis angle from +x.

    ``from_estimate``: Halir-Flusser direct least-squares fit (Fitzgibbon's ellipse-specific
    constraint) on normalised data, then geometric Levenberg-Marquardt on the orthogonal
    distances (foot points by Eberly's method). Residuals are positive outside.
    """

    name = "ellipse"
    min_samples = 5
    n_params = 5
    param_names = ("xc", "zc", "a", "b", "theta")

    def __init__(self, xc, zc, a, b, theta):
        self.xc, self.zc, self.a, self.b = float(xc), float(zc), float(a), float(b)
        self.theta = _wrap_half(float(theta))

    @property
    def params(self):
        return {"xc": self.xc, "zc": self.zc, "a": self.a, "b": self.b, "theta": self.theta}

    @classmethod
    def from_params(cls, **params):
        p = cls._check_params(params)
        if not (p["a"] > 0 and p["b"] > 0):
            raise DataError(None, f"ellipse: semi-axes must be > 0, got a={p['a']}, b={p['b']}")
        return cls(**p)

    @classmethod
    def from_sample(cls, points):
        """Conic through five points; a failure unless it is a (real) ellipse."""
        pts = as_points(points)
        if pts.shape[0] < 5:
            return EstimateFailure(f"ellipse needs 5 points, got {pts.shape[0]}")
        if pts.shape[0] > 5:
            return cls.from_estimate(pts)
        centre, scale = normalise(pts)
        if not scale > 0:
            return EstimateFailure("coincident sample points")
        q = (pts - centre) / scale
        x, z = q[:, 0], q[:, 1]
        d = np.column_stack([x * x, x * z, z * z, x, z, np.ones(5)])
        _, s, vt = np.linalg.svd(d)
        if s[-1] <= s[0] / MAX_COND:       # 5 x 6: rank 5 means one conic through the points
            return EstimateFailure("degenerate sample (no unique conic)")
        model = conic_to_ellipse(vt[-1], centre, scale)
        if isinstance(model, EstimateFailure):
            return model
        return model._fit_arc(pts)

    @classmethod
    def from_estimate(cls, points, weights=None):
        """Halir-Flusser direct fit, then geometric refinement."""
        pts = as_points(points)
        w = point_weights(weights, pts.shape[0])
        if pts.shape[0] < 5:
            return EstimateFailure(f"ellipse needs at least 5 points, got {pts.shape[0]}")
        centre, scale = normalise(pts, w)
        if not scale > 0:
            return EstimateFailure("all points coincide")
        q = (pts - centre) / scale
        sw = np.ones(q.shape[0]) if w is None else np.sqrt(w)
        x, z = q[:, 0], q[:, 1]
        d1 = np.column_stack([x * x, x * z, z * z]) * sw[:, None]
        d2 = np.column_stack([x, z, np.ones_like(x)]) * sw[:, None]
        # Halir & Flusser (1998): eliminate the linear part by least squares (QR via lstsq)
        if np.linalg.matrix_rank(d2) < 3:
            return EstimateFailure("collinear points")
        tmat = -np.linalg.lstsq(d2, d1, rcond=None)[0]          # (3, 3): a2 = T a1
        m = d1 + d2 @ tmat
        s = d1.T @ m                                            # reduced scatter (3x3, small)
        c1inv = np.array([[0.0, 0.0, 0.5], [0.0, -1.0, 0.0], [0.5, 0.0, 0.0]])
        mm = c1inv @ s
        evals, evecs = np.linalg.eig(mm)
        evecs = np.real(evecs)
        cond = 4 * evecs[0] * evecs[2] - evecs[1] ** 2
        ok = np.flatnonzero(cond > 0)
        if ok.size == 0:
            return EstimateFailure("no ellipse fits the points (direct fit gave no ellipse)")
        a1 = evecs[:, ok[np.argmin(np.abs(np.real(evals[ok])))]]
        conic = np.concatenate([a1, tmat @ a1])
        model = conic_to_ellipse(conic, np.zeros(2), 1.0)
        if isinstance(model, EstimateFailure):
            return model
        p = np.array([model.xc, model.zc, model.a, model.b, model.theta])
        # A direct fit that is a sliver already (half the degenerate axis ratio) only creeps
        # along the degenerate valley in its refinement: a few steps say where it goes.
        sliver = max(p[2], p[3]) > 0.5 * DEGENERATE_AXIS_RATIO * min(p[2], p[3])
        steps = ELLIPSE_SLIVER_ITER if sliver else ELLIPSE_MAX_ITER
        p = gauss_newton(lambda pp: _ellipse_res_jac(q, pp), p, sw, max_iter=steps,
                          project=lambda pp: np.r_[pp[:2], np.abs(pp[2:4]), pp[4]])
        if p is None or min(p[2], p[3]) <= 0 or max(p[2], p[3]) > MAX_RADIUS_FACTOR:
            return EstimateFailure("geometric refinement failed (degenerate ellipse)")
        cc = centre + scale * p[:2]
        return cls._canonical(cc[0], cc[1], p[2] * scale, p[3] * scale, p[4])._fit_arc(pts)

    def canonical(self):
        """The same ellipse with ``a >= b`` and ``theta`` in [-pi/2, pi/2) (how fits report it)."""
        return self._canonical(self.xc, self.zc, self.a, self.b, self.theta)

    @classmethod
    def _canonical(cls, xc, zc, a, b, theta):
        """a >= b, theta in [-pi/2, pi/2)."""
        if b > a:
            a, b, theta = b, a, theta + math.pi / 2
        return cls(xc, zc, a, b, theta)

    def _frame(self, pts):
        c, s = math.cos(self.theta), math.sin(self.theta)
        d = pts - np.array([self.xc, self.zc])
        return d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c

    def _foot(self, pts):
        u, v = self._frame(pts)
        fu, fv = _ellipse_foot(u, v, self.a, self.b)
        return u, v, fu, fv

    def _to_world(self, fu, fv):
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.column_stack([self.xc + fu * c - fv * s, self.zc + fu * s + fv * c])

    def _normal_frame(self, fu, fv):
        gu, gv = fu / self.a ** 2, fv / self.b ** 2
        g = np.hypot(gu, gv)
        return gu / g, gv / g

    def _eval(self, pts):
        """(res, foot, normal): the compiled closed-curve kernel at p = 2 (exact foot points,
        ~20x the vectorised numpy form :func:`_ellipse_foot` on a few hundred points)."""
        res, foot, nrm, _ = closed_curve_eval(pts, self.xc, self.zc, self.a, self.b, self.theta,
                                              2.0, False)
        return res, foot, nrm

    def residuals(self, points):
        """``(N,)`` signed orthogonal distance, positive outside."""
        return self._eval(as_points(points))[0]

    def project(self, points):
        return self._eval(as_points(points))[1]

    def normal(self, points):
        """``(N, 2)`` outward unit normal at the foot point."""
        return self._eval(as_points(points))[2]

    def _angle_of(self, pts):
        u, v = self._frame(pts)
        return np.arctan2(v / self.b, u / self.a)

    def _semi_axes(self):
        return max(self.a, self.b), min(self.a, self.b)

    def _x_extent(self):
        # x of the rotated ellipse: xc + a cos t cos(theta) - b sin t sin(theta), whose
        # amplitude is hypot(a cos(theta), b sin(theta))
        half = math.hypot(self.a * math.cos(self.theta), self.b * math.sin(self.theta))
        return self.xc - half, self.xc + half

    def _param_points(self, t):
        return self._to_world(self.a * np.cos(t), self.b * np.sin(t))

def _wrap_half(theta):
    """Axis angle modulo pi, in [-pi/2, pi/2)."""
    return (theta + math.pi / 2) % math.pi - math.pi / 2

def conic_to_ellipse(conic, centre, scale):
    """Ellipse from conic ``A x^2 + B xz + C z^2 + D x + E z + F = 0`` in normalised coordinates."""
    a, b, c, d, e, f = conic
    disc = b * b - 4 * a * c
    if not disc < 0:
        return EstimateFailure("the conic through the points is not an ellipse")
    m0 = np.array([[a, b / 2], [b / 2, c]])
    ctr = np.linalg.solve(m0, [-d / 2, -e / 2])
    fc = f + 0.5 * (d * ctr[0] + e * ctr[1])
    evals, evecs = np.linalg.eigh(m0)
    axes2 = -fc / evals
    if not np.all(axes2 > 0):
        return EstimateFailure("the conic through the points is an imaginary ellipse")
    ax = np.sqrt(axes2)
    if ax.max() > MAX_RADIUS_FACTOR:
        return EstimateFailure("degenerate ellipse (axis too long)")
    # evals ascending -> the larger axis belongs to the smaller eigenvalue (first column)
    theta = math.atan2(evecs[1, 0], evecs[0, 0])
    cc = centre + scale * ctr
    return Ellipse._canonical(cc[0], cc[1], ax[0] * scale, ax[1] * scale, theta)

def _ellipse_res_jac(q, p):
    """Distances of the normalised points ``q`` to the ellipse ``p = (xc, zc, a, b, theta)``
    and their Jacobian (the compiled kernel at p = 2; the envelope theorem, see
    :func:`_ellipse_res_jac_numpy` for the same in numpy)."""
    xc, zc, a, b, th = p
    res, _, _, jac = closed_curve_eval(q, xc, zc, abs(a), abs(b), th, 2.0, True)
    jac = jac[:, :5]
    jac[:, 2] *= 1.0 if a >= 0 else -1.0
    jac[:, 3] *= 1.0 if b >= 0 else -1.0
    return res, jac


def _ellipse_res_jac_numpy(q, p):
    """:func:`_ellipse_res_jac` from :func:`_ellipse_foot` in numpy (the reference form)."""
    xc, zc, a, b, th = p
    e = Ellipse(xc, zc, abs(a), abs(b), th)
    e.theta = th                          # keep the unwrapped angle for a smooth Jacobian
    u, v, fu, fv = e._foot(q)
    nu, nv = e._normal_frame(fu, fv)
    res = (u - fu) * nu + (v - fv) * nv
    c, s = math.cos(th), math.sin(th)
    nx, nz = nu * c - nv * s, nu * s + nv * c
    # envelope theorem: d(res)/dp = -n . dC/dp at the foot's curve parameter (cos t = fu/a, ...)
    ct, st = fu / abs(a), fv / abs(b)
    dth_x, dth_z = -fu * s - fv * c, fu * c - fv * s
    jac = np.column_stack([
        -nx, -nz,
        -(nx * ct * c + nz * ct * s),
        -(-nx * st * s + nz * st * c),
        -(nx * dth_x + nz * dth_z),
    ])
    return res, jac
