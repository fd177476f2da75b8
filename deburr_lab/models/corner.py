"""The two-line corner of a processed edge (paper Fig. 13): two rays from a vertex; positive
outside the sector (< 180 deg) between them.
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.models.base import (
    PARALLEL_TOL,
    Capabilities,
    CurveModel,
    EstimateFailure,
    as_points,
    normalise,
    point_weights,
    wrap_angle,
)
from deburr_lab.models.line import Line

__all__ = ['Corner']


# ----------------------------------------------------------------------------------------------
class Corner(CurveModel):
    """Two rays from a vertex ``(xc, zc)`` in directions ``phi1``, ``phi2`` (a V or an edge).

    Residuals: signed distance to the two-ray polyline, positive outside the sector (< 180 deg)
    between the rays. ``from_estimate`` splits the x-ordered points at the best index into two
    total-least-squares lines (all splits at once from cumulative moments), vertex at their
    intersection. ``from_sample``: 4 points, pairs (0, 1) and (2, 3) in x order.
    """

    name = "corner"
    min_samples = 4
    n_params = 4
    param_names = ("xc", "zc", "phi1", "phi2")
    capabilities = Capabilities(sequential=True, cutter="corner")

    def __init__(self, xc, zc, phi1, phi2):
        self.xc, self.zc = float(xc), float(zc)
        self.phi1, self.phi2 = wrap_angle(float(phi1)), wrap_angle(float(phi2))

    @property
    def params(self):
        return {"xc": self.xc, "zc": self.zc, "phi1": self.phi1, "phi2": self.phi2}

    @classmethod
    def from_params(cls, **params):
        p = cls._check_params(params)
        if abs(math.sin(p["phi2"] - p["phi1"])) <= PARALLEL_TOL:
            raise DataError(None, "corner: the two rays are parallel")
        return cls(**p)

    @property
    def vertex(self):
        """``(2,)`` the vertex."""
        return np.array([self.xc, self.zc])

    @property
    def lines(self):
        """``(Line, Line)`` through the vertex along ray 1 and ray 2."""
        out = []
        for phi in (self.phi1, self.phi2):
            nx, nz = -math.sin(phi), math.cos(phi)
            out.append(Line(math.atan2(nz, nx), nx * self.xc + nz * self.zc))
        return tuple(out)

    @property
    def angle(self):
        """Opening angle between the rays, radians in (0, pi)."""
        return abs(wrap_angle(self.phi2 - self.phi1))

    @classmethod
    def _from_lines(cls, l1, l2, pts1, pts2):
        v = l1.intersect(l2)
        if isinstance(v, EstimateFailure):
            return EstimateFailure("parallel lines: no corner")
        phis = []
        for line, part in ((l1, pts1), (l2, pts2)):
            d = line.direction
            if float(np.mean((part - v) @ d)) < 0:
                d = -d
            phis.append(math.atan2(d[1], d[0]))
        if abs(math.sin(phis[1] - phis[0])) <= PARALLEL_TOL:
            return EstimateFailure("the two rays are collinear: no corner")
        return cls(v[0], v[1], phis[0], phis[1])

    @classmethod
    def from_sample(cls, points):
        """Corner from 4 points: lines through x-ordered pairs (0, 1) and (2, 3)."""
        pts = as_points(points)
        if pts.shape[0] < 4:
            return EstimateFailure(f"corner needs 4 points, got {pts.shape[0]}")
        if pts.shape[0] > 4:
            return cls.from_estimate(pts)
        pts = pts[np.argsort(pts[:, 0], kind="stable")]
        l1, l2 = Line.from_sample(pts[:2]), Line.from_sample(pts[2:])
        if not l1 or not l2:
            return EstimateFailure("coincident sample points")
        model = cls._from_lines(l1, l2, pts[:2], pts[2:])
        return model._with_range(pts) if model else model

    @classmethod
    def from_estimate(cls, points, weights=None, min_points=2):
        """Best split of the x-ordered points into two TLS lines; vertex at their intersection."""
        pts = as_points(points)
        w = point_weights(weights, pts.shape[0])
        n = pts.shape[0]
        if n < max(4, 2 * min_points):
            need = max(4, 2 * min_points)
            return EstimateFailure(f"corner needs at least {need} points, got {n}")
        order = np.argsort(pts[:, 0], kind="stable")
        pts = pts[order]
        w = np.ones(n) if w is None else w[order]
        centre, scale = normalise(pts)
        if not scale > 0:
            return EstimateFailure("all points coincide")
        q = (pts - centre) / scale
        sse = _split_sse(q, w)
        k_all = np.arange(1, n)                      # split after index k-1: left = [0, k)
        ok = (k_all >= min_points) & (n - k_all >= min_points)
        sse = np.where(ok, sse, np.inf)
        k = int(k_all[np.argmin(sse)])
        l1 = Line.from_estimate(pts[:k], w[:k])
        l2 = Line.from_estimate(pts[k:], w[k:])
        if not l1 or not l2:
            return EstimateFailure("a side of the corner has coincident points")
        model = cls._from_lines(l1, l2, pts[:k], pts[k:])
        return model._with_range(pts) if model else model

    def _rays(self):
        return (np.array([math.cos(self.phi1), math.sin(self.phi1)]),
                np.array([math.cos(self.phi2), math.sin(self.phi2)]))

    def _geometry(self, pts):
        d1, d2 = self._rays()
        rel = pts - self.vertex
        feet, dists = [], []
        for d in (d1, d2):
            t = np.maximum(rel @ d, 0.0)
            f = np.outer(t, d)
            feet.append(f)
            dists.append(np.hypot(*(rel - f).T))
        take2 = dists[1] < dists[0]
        foot = np.where(take2[:, None], feet[1], feet[0])
        dist = np.where(take2, dists[1], dists[0])
        cross12 = d1[0] * d2[1] - d1[1] * d2[0]
        c1 = d1[0] * rel[:, 1] - d1[1] * rel[:, 0]
        c2 = d2[0] * rel[:, 1] - d2[1] * rel[:, 0]
        inside = (c1 * cross12 > 0) & (c2 * -cross12 > 0)
        sign = np.where(inside, -1.0, 1.0)
        # outward normals of the rays (pointing away from the other ray)
        n1 = np.array([-d1[1], d1[0]]) * (-np.sign(cross12) or 1.0)
        n2 = np.array([-d2[1], d2[0]]) * (np.sign(cross12) or 1.0)
        nrm = np.where(take2[:, None], n2, n1)
        at_vertex = np.all(foot == 0.0, axis=1) & (dist > 0)
        radial = sign[:, None] * rel / np.where(dist > 0, dist, 1.0)[:, None]
        nrm = np.where(at_vertex[:, None], radial, nrm)
        return self.vertex + foot, sign * dist, nrm

    def residuals(self, points):
        """``(N,)`` signed distance to the two rays, positive outside the sector between them."""
        return self._geometry(as_points(points))[1]

    def project(self, points):
        return self._geometry(as_points(points))[0]

    def normal(self, points):
        """``(N, 2)`` unit normal at the foot point, pointing outside the sector."""
        return self._geometry(as_points(points))[2]

    def evaluate(self, x_range=None, n=400):
        """``(n, 2)`` points along ray 1 (reversed), the vertex, then ray 2.

        Each ray runs to the x limit of ``x_range`` (default: the fitted extent) on its side,
        or 1 mm for a ray that never reaches it.
        """
        if x_range is None:
            x_range = self.x_range if self.x_range is not None else (self.xc - 1.0, self.xc + 1.0)
        lo, hi = float(min(x_range)), float(max(x_range))
        lengths = []
        for d in self._rays():
            if d[0] > 1e-9:
                lengths.append(max((hi - self.xc) / d[0], 0.0))
            elif d[0] < -1e-9:
                lengths.append(max((lo - self.xc) / d[0], 0.0))
            else:
                lengths.append(1.0)
        d1, d2 = self._rays()
        h = n // 2
        t1 = np.linspace(lengths[0], 0.0, h)
        t2 = np.linspace(0.0, lengths[1], n - h)
        return np.vstack([self.vertex + np.outer(t1, d1), self.vertex + np.outer(t2, d2)])

def _split_sse(q, w):
    """Total least squares SSE of left [0, k) plus right [k, n) for every k = 1..n-1 at once."""
    x, z = q[:, 0], q[:, 1]
    cols = np.column_stack([w, w * x, w * z, w * x * x, w * z * z, w * x * z])
    left = np.cumsum(cols, axis=0)[:-1]
    total = cols.sum(axis=0)
    right = total - left

    def sse(m):
        s = np.maximum(m[:, 0], 1e-300)
        mx, mz = m[:, 1] / s, m[:, 2] / s
        cxx = m[:, 3] - s * mx * mx
        czz = m[:, 4] - s * mz * mz
        cxz = m[:, 5] - s * mx * mz
        # smallest eigenvalue of the 2x2 scatter = TLS sum of squared distances
        tr, det = cxx + czz, cxx * czz - cxz * cxz
        return np.maximum(0.5 * tr - np.sqrt(np.maximum(0.25 * tr * tr - det, 0.0)), 0.0)

    return sse(left) + sse(right)
