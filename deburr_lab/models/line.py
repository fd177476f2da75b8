"""Straight line ``x cos(phi) + z sin(phi) = rho``: total least squares, positive above."""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.models.base import (
    COINCIDENT_TOL,
    KERNEL_LINE,
    PARALLEL_TOL,
    Capabilities,
    CurveModel,
    EstimateFailure,
    as_points,
    normalise,
    point_weights,
)

__all__ = ['Line']


# ----------------------------------------------------------------------------------------------
class Line(CurveModel):
    """Straight line ``x cos(phi) + z sin(phi) = rho``; unit normal ``(cos phi, sin phi)``, nz >= 0.

    Residuals are positive above the line (on the normal's side; +x for a vertical line).

    Examples
    --------
    >>> pts = np.array([[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]])
    >>> line = Line.from_estimate(pts)
    >>> np.round(line.residuals([[0.0, 2.0]]), 6).tolist()
    [0.707107]
    """

    name = "line"
    min_samples = 2
    n_params = 2
    param_names = ("phi", "rho")
    capabilities = Capabilities(kernel=(KERNEL_LINE, 1), straight=True)

    def __init__(self, phi, rho, t_range=None):
        self.phi, self.rho = line_canonical(float(phi), float(rho))
        self.t_range = t_range

    @property
    def params(self):
        return {"phi": self.phi, "rho": self.rho}

    @classmethod
    def from_params(cls, **params):
        p = cls._check_params(params)
        return cls(p["phi"], p["rho"])

    @property
    def unit_normal(self):
        """``(2,)`` unit normal ``(cos phi, sin phi)``."""
        return np.array([math.cos(self.phi), math.sin(self.phi)])

    @property
    def direction(self):
        """``(2,)`` unit direction: the normal turned by -90 deg (+x-wards unless vertical)."""
        return np.array([math.sin(self.phi), -math.cos(self.phi)])

    @classmethod
    def from_sample(cls, points):
        """Line through two points; coincident points are a failure."""
        pts = as_points(points)
        if pts.shape[0] < 2:
            return EstimateFailure(f"line needs 2 points, got {pts.shape[0]}")
        if pts.shape[0] > 2:
            return cls.from_estimate(pts)
        d = pts[1] - pts[0]
        length = math.hypot(d[0], d[1])
        scale = max(np.abs(pts).max(), 1.0)
        if length <= COINCIDENT_TOL * scale:
            return EstimateFailure("coincident sample points")
        nx, nz = -d[1] / length, d[0] / length
        phi = math.atan2(nz, nx)
        return cls(phi, nx * pts[0, 0] + nz * pts[0, 1])._fit_range(pts)

    @classmethod
    def from_estimate(cls, points, weights=None):
        """Total least squares line: SVD of the (weighted) centred points."""
        pts = as_points(points)
        w = point_weights(weights, pts.shape[0])
        if pts.shape[0] < 2:
            return EstimateFailure(f"line needs at least 2 points, got {pts.shape[0]}")
        centre, scale = normalise(pts, w)
        if not scale > 0:
            return EstimateFailure("all points coincide")
        q = (pts - centre) / scale
        if w is not None:
            q = q * np.sqrt(w)[:, None]
        _, s, vt = np.linalg.svd(q, full_matrices=False)
        if s[0] <= COINCIDENT_TOL * math.sqrt(pts.shape[0]):
            return EstimateFailure("all points coincide")
        n = vt[-1]
        phi = math.atan2(n[1], n[0])
        return cls(phi, float(n @ centre))._fit_range(pts)

    def _fit_range(self, pts):
        t = pts @ self.direction
        self.t_range = (float(t.min()), float(t.max()))
        return self._with_range(pts)

    def residuals(self, points):
        """``(N,)`` signed distance, positive on the normal's side (above)."""
        pts = as_points(points)
        return pts @ self.unit_normal - self.rho

    def project(self, points):
        """``(N, 2)`` foot points."""
        pts = as_points(points)
        return pts - np.outer(self.residuals(pts), self.unit_normal)

    def normal(self, points):
        """``(N, 2)`` unit normal (the same everywhere)."""
        pts = as_points(points)
        return np.tile(self.unit_normal, (pts.shape[0], 1))

    def evaluate(self, x_range=None, n=400):
        """``(n, 2)`` points on the line over ``x_range`` (or the fitted extent along the line)."""
        d, nrm = self.direction, self.unit_normal
        foot = self.rho * nrm
        if x_range is not None and abs(d[0]) > 1e-6:
            t0, t1 = ((np.asarray(x_range, dtype=float) - foot[0]) / d[0])
        elif self.t_range is not None:
            t0, t1 = self.t_range
        else:
            t0, t1 = -1.0, 1.0
        t = np.linspace(t0, t1, n)
        return foot + np.outer(t, d)

    def intersect(self, other):
        """Intersection ``(2,)`` with another line, or :class:`EstimateFailure` when parallel."""
        a = np.array([self.unit_normal, other.unit_normal])
        det = float(np.linalg.det(a))
        if abs(det) <= PARALLEL_TOL:
            return EstimateFailure("parallel lines")
        return np.linalg.solve(a, np.array([self.rho, other.rho]))

def line_canonical(phi, rho):
    """Flip (phi, rho) so the normal has nz >= 0 (nx > 0 when nz == 0)."""
    nx, nz = math.cos(phi), math.sin(phi)
    if abs(nz) <= 1e-15:                      # vertical line: the normal is +x
        return (0.0, rho) if nx > 0 else (0.0, -rho)
    if nz < 0:
        phi, rho = phi + math.pi, -rho
    return math.atan2(math.sin(phi), math.cos(phi)), rho
