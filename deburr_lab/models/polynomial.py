"""Polynomials of degree 1-6 in a centred frame, ``z = sum a_k (x - x0)**k``, with exact orthogonal
distances (Newton foot points); positive above.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.models.base import (
    COINCIDENT_TOL,
    KERNEL_POLY,
    MAX_COND,
    Capabilities,
    CurveModel,
    EstimateFailure,
    as_points,
    point_weights,
)

__all__ = ['Polynomial', 'Poly1', 'Poly2', 'Poly3', 'Poly4', 'Poly5', 'Poly6']


                           # (the distances then change by < 1e-5 of their own size).
FOOT_NEWTON_ITER = 8       # Newton steps for a polynomial's foot point; quadratic convergence from

                           # the vertical foot gives machine precision after 3-5 steps.
FOOT_XTOL = 1e-12          # ... and they stop when every step is below 1e-12 of the x half-span.

# ----------------------------------------------------------------------------------------------
class Polynomial(CurveModel):
    """Polynomial ``z = sum_k a_k (x - x0)**k`` of degree 1-6 (``Polynomial.with_degree(d)``).

    Fitted by vertical least squares on centred, scaled x (``lstsq`` on a Vandermonde matrix);
    residuals are the signed *orthogonal* distance (foot point by vectorised Newton steps),
    positive above the curve.

    Internally the coefficients are kept for ``t = (x - x0) / scale`` (``coef_t``), which keeps
    evaluation exact for robot coordinates; :attr:`params` converts them to ``a_k``.
    """

    degree: ClassVar[int] = 0

    def __init__(self, x0, coef_t, scale=1.0):
        self.x0 = float(x0)
        self.scale = float(scale)
        self.coef_t = np.asarray(coef_t, dtype=np.float64).copy()
        self._ders = None          # coefficients of f, f', f'' in t, built on first use
        if self.coef_t.shape != (self.degree + 1,):
            raise DataError(None, f"{self.name}: expected {self.degree + 1} coefficients, "
                                  f"got {self.coef_t.shape}")

    @staticmethod
    def with_degree(degree):
        """The polynomial class of ``degree`` (1-6)."""
        if degree not in POLY_CLASSES:
            raise DataError(None, f"polynomial degree must be 1-6, got {degree!r}")
        return POLY_CLASSES[degree]

    @property
    def params(self):
        a = self.coef_t / self.scale ** np.arange(self.degree + 1)
        out = {"x0": self.x0}
        out.update({f"a{k}": float(a[k]) for k in range(self.degree + 1)})
        return out

    @property
    def coef(self):
        """``(degree + 1,)`` coefficients ``a_k`` of ``(x - x0)**k``."""
        return self.coef_t / self.scale ** np.arange(self.degree + 1)

    @classmethod
    def from_params(cls, **params):
        p = cls._check_params(params)
        return cls(p["x0"], [p[f"a{k}"] for k in range(cls.degree + 1)], 1.0)

    @classmethod
    def _design(cls, pts, w):
        x = pts[:, 0]
        if w is None:
            x0 = float(x.mean())
        else:
            x0 = float((w * x).sum() / w.sum())
        half = float(np.max(np.abs(x - x0)))
        return x0, half

    @classmethod
    def from_sample(cls, points):
        """Interpolating polynomial through exactly ``degree + 1`` points (more: least squares).

        Repeated (or near-repeated, ill-conditioned) x is a failure.
        """
        pts = as_points(points)
        n = pts.shape[0]
        if n < cls.min_samples:
            return EstimateFailure(f"{cls.name} needs {cls.min_samples} points, got {n}")
        xs = np.sort(pts[:, 0])
        spread = xs[-1] - xs[0]
        if spread <= COINCIDENT_TOL * max(1.0, abs(xs[0])) or np.any(
                np.diff(xs) <= COINCIDENT_TOL * spread):
            return EstimateFailure("repeated x in the sample")
        return cls.from_estimate(pts)

    @classmethod
    def from_estimate(cls, points, weights=None):
        """Vertical least squares (``lstsq`` on the centred, scaled Vandermonde matrix)."""
        pts = as_points(points)
        w = point_weights(weights, pts.shape[0])
        n = pts.shape[0]
        if n < cls.min_samples:
            return EstimateFailure(f"{cls.name} needs at least {cls.min_samples} points, got {n}")
        x0, half = cls._design(pts, w)
        if not half > COINCIDENT_TOL * max(1.0, abs(x0)):
            return EstimateFailure("repeated x: all points have the same x")
        t = (pts[:, 0] - x0) / half
        v = np.vander(t, cls.degree + 1, increasing=True)
        z = pts[:, 1]
        if w is not None:
            sw = np.sqrt(w)
            v, z = v * sw[:, None], z * sw
        coef, _, rank, sv = np.linalg.lstsq(v, z, rcond=None)
        if rank < cls.degree + 1 or sv[-1] <= sv[0] / MAX_COND:
            return EstimateFailure(f"repeated x: too few distinct x values for degree {cls.degree}")
        return cls(x0, coef, half)._with_range(pts)

    # z(x), dz/dx, d2z/dx2 through t = (x - x0)/scale
    def _eval(self, x, nder=0):
        t = (x - self.x0) / self.scale
        if self._ders is None:
            c, ders = self.coef_t, [self.coef_t]
            for _ in range(2):
                c = np.polynomial.polynomial.polyder(c) / self.scale
                ders.append(c)
            self._ders = ders
        return [_horner(t, self._ders[k]) for k in range(nder + 1)]

    def __call__(self, x):
        """``z`` of the polynomial at ``x`` (array-like)."""
        return self._eval(np.asarray(x, dtype=np.float64))[0]

    def _newton_foot(self, px, pz, x, vert):
        tol = FOOT_XTOL * self.scale
        for _ in range(FOOT_NEWTON_ITER):
            f, f1, f2 = self._eval(x, 2)
            g = (x - px) + (f - pz) * f1
            h = 1.0 + f1 * f1 + (f - pz) * f2
            # Gauss-Newton curvature where the full Hessian is not positive (far from the curve)
            h = np.where(h > 0.1 * (1.0 + f1 * f1), h, 1.0 + f1 * f1)
            # a foot point is never farther than the vertical distance: clip wild steps
            step = np.clip(g / h, -vert - 1e-300, vert + 1e-300)
            x = x - step
            if np.max(np.abs(step)) <= tol:
                break
        f = self._eval(x)[0]
        return x, np.hypot(x - px, f - pz)

    def _foot_x(self, pts):
        """Foot points' x by Newton on d/dx |p - (x, f(x))|^2 = 0, started at the vertical foot.

        A point beyond the centre of curvature (the vertical foot is then a local maximum of the
        distance) gets two more starts, half the vertical distance to either side.
        """
        px, pz = pts[:, 0], pts[:, 1]
        f, f1, f2 = self._eval(px, 2)
        vert = np.abs(pz - f)
        x, dist = self._newton_foot(px, pz, px.copy(), vert)
        far = np.flatnonzero(1.0 + f1 * f1 + (f - pz) * f2 <= 0)
        for side in (-0.5, 0.5):
            if far.size == 0:
                break
            xs, ds = self._newton_foot(px[far], pz[far], px[far] + side * vert[far], vert[far])
            better = ds < dist[far]
            x[far[better]], dist[far[better]] = xs[better], ds[better]
        # safe fall-back: the vertical foot is an upper bound of the orthogonal distance
        return np.where(dist <= vert, x, px)

    def project(self, points):
        """``(N, 2)`` foot points (orthogonal projection onto the curve)."""
        pts = as_points(points)
        x = self._foot_x(pts)
        return np.column_stack([x, self._eval(x)[0]])

    def _normal_at(self, x):
        f1 = self._eval(x, 1)[1]
        norm = np.sqrt(1.0 + f1 * f1)
        return np.column_stack([-f1 / norm, 1.0 / norm])

    def normal(self, points):
        """``(N, 2)`` unit normal at the foot point, pointing up (the positive side)."""
        pts = as_points(points)
        return self._normal_at(self._foot_x(pts))

    def residuals(self, points):
        """``(N,)`` signed orthogonal distance, positive above the curve."""
        pts = as_points(points)
        x = self._foot_x(pts)
        foot = np.column_stack([x, self._eval(x)[0]])
        return np.sum((pts - foot) * self._normal_at(x), axis=1)

    def vertical_residuals(self, points):
        """``(N,)`` ``z - f(x)``: the paper's residual ``e_i = y_i - f_i``."""
        pts = as_points(points)
        return pts[:, 1] - self._eval(pts[:, 0])[0]

    def evaluate(self, x_range=None, n=400):
        """``(n, 2)`` points ``(x, f(x))`` over ``x_range`` (default: the fitted extent)."""
        if x_range is None:
            x_range = self.x_range if self.x_range is not None else (self.x0 - 1.0, self.x0 + 1.0)
        x = np.linspace(float(x_range[0]), float(x_range[1]), n)
        return np.column_stack([x, self._eval(x)[0]])

def _horner(t, c):
    """``sum c_k t**k`` by Horner's rule (``c`` low order first)."""
    out = np.full_like(t, c[-1])
    for ck in c[-2::-1]:
        out *= t
        out += ck
    return out

def _make_poly(degree):
    cls = type(f"Poly{degree}", (Polynomial,), {
        "degree": degree, "name": f"poly{degree}", "min_samples": degree + 1,
        "n_params": degree + 1,
        "param_names": ("x0",) + tuple(f"a{k}" for k in range(degree + 1)),
        "capabilities": Capabilities(kernel=(KERNEL_POLY, degree), graph=True),
        "__doc__": f"Polynomial of degree {degree}: ``z = sum_k a_k (x - x0)**k``, "
                   f"k = 0..{degree}.",
        "__module__": __name__,
    })
    return cls

POLY_CLASSES = {d: _make_poly(d) for d in range(1, 7)}

Poly1, Poly2, Poly3, Poly4, Poly5, Poly6 = (POLY_CLASSES[d] for d in range(1, 7))
