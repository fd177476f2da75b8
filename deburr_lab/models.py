"""Curve models of a profile's boundary: line, polynomial, circle, ellipse, superellipse, corner.

Every model follows one small protocol (docs/design.md, "Curve models"), in the style of
scikit-image's ``measure`` models: ``from_sample`` (minimal sample, for RANSAC),
``from_estimate`` (least squares on many points), ``residuals`` (signed *orthogonal* distance),
``project``, ``normal``, ``evaluate``, named ``params`` and ``from_params``. A degenerate input
returns a falsy :class:`EstimateFailure` with a reason; it never raises, warns or returns NaN.

Every fit centres and scales the points first, so a profile in robot coordinates (x near 700 mm,
5 um noise) fits as well as one near the origin. Linear fits use ``numpy.linalg.lstsq`` (QR/SVD),
never normal equations; circle and ellipse are refined geometrically (orthogonal distances) after
their algebraic fit, which is biased.

Sign conventions: line and polynomials are positive above (z larger; +x for a vertical line);
circle, ellipse and superellipse positive outside; corner positive outside the sector (< 180 deg)
between its two rays.
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from deburr_lab.errors import DataError

__all__ = [
    "EstimateFailure", "CurveModel", "Line", "Polynomial", "Poly1", "Poly2", "Poly3", "Poly4",
    "Poly5", "Poly6", "Circle", "Ellipse", "Superellipse", "Corner", "MODELS", "ORDER",
    "get_model", "as_points",
]

# --- Tolerances (one place; all relative to the centred, scaled data unless said otherwise) ------
# Scaled coordinates have unit RMS spread, so these read as fractions of the profile's size.
COINCIDENT_TOL = 1e-9      # two sample points closer than this (x spread) are one point: 1e-9 of a
                           # 10 mm sample is 10 pm, far below any sensor's resolution (~1 um).
COLLINEAR_TOL = 1e-9       # |sin| of the angle at a 3-point sample's middle below it: collinear.
MAX_COND = 1e10            # condition number of a scaled Vandermonde / design matrix above which a
                           # fit loses > 6 of float64's 16 digits: treated as a degenerate sample.
MAX_RADIUS_FACTOR = 1e4    # circle radius (or ellipse axis) > 1e4 x the data's extent: the points
                           # are effectively collinear; a line describes them better.
PARALLEL_TOL = 1e-9        # |sin| of the angle between a corner's two lines below it: parallel.
GN_MAX_ITER = 50           # Gauss-Newton/LM iterations of the geometric refinements.
ELLIPSE_MAX_ITER = 20      # the ellipse's refinement converges in 3-5 steps on elliptic data;
                           # beyond 20 it only creeps along a degenerate valley (an axis growing
                           # without bound on parabola-like data, or the angle of a near-circle),
                           # where the cost no longer changes the verdict.
GN_RTOL = 1e-10            # relative step that ends a refinement: 1e-10 of a 20 mm part is 2 pm.
GN_COST_RTOL = 1e-10       # relative decrease of the squared distances that ends a refinement
                           # (the distances then change by < 1e-5 of their own size).
FOOT_NEWTON_ITER = 8       # Newton steps for a polynomial's foot point; quadratic convergence from
                           # the vertical foot gives machine precision after 3-5 steps.
FOOT_XTOL = 1e-12          # ... and they stop when every step is below 1e-12 of the x half-span.
ELLIPSE_ROOT_ITER = 60     # safeguarded Newton steps of Eberly's ellipse distance (normalised
                           # data): converges in 5-16; bisection alone would reach 2**-60.
ELLIPSE_ROOT_RTOL = 1e-13  # relative step that ends it: 1e-13 of a unit ellipse, 2 pm at 20 mm.
SUPER_FOOT_ITER = 60       # safeguarded Newton steps of a superellipse foot point: 3-6 from the
                           # point's own coordinate; bisection alone would reach 2**-60.
SUPER_FOOT_XTOL = 1e-14    # ... ending when a step is below 1e-14 of the semi-axis (0.3 pm at 30 mm).
SUPER_DEEP = 0.1           # a point with |u/a|^p + |v/b|^p < 1 - SUPER_DEEP is deep inside: its
SUPER_SCAN = 16            # foot is bracketed by a scan of each piece at SUPER_SCAN + 1 points.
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


class EstimateFailure:
    """A failed estimate: falsy, with the reason in ``message`` (skimage's ``FailedEstimation``).

    Parameters
    ----------
    message : str
        Why the estimate failed ("collinear sample", "repeated x", ...).
    """

    __slots__ = ("message",)

    def __init__(self, message):
        self.message = str(message)

    def __bool__(self):
        return False

    def __repr__(self):
        return f"EstimateFailure({self.message!r})"

    __str__ = __repr__


def as_points(points, *, name="points", min_rows=0):
    """Check and convert ``points`` to a ``(N, 2)`` float64 array of finite ``(x, z)``.

    Raises
    ------
    DataError
        If the array is not ``(N, 2)``, holds NaN/inf, or has fewer than ``min_rows`` rows.
    """
    try:
        arr = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DataError(None, f"{name}: cannot be read as a float array ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise DataError(None, f"{name}: expected an (N, 2) array of (x, z), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr).all(axis=1)))
        raise DataError(None, f"{name}: {bad} row(s) hold NaN or inf; drop dropouts first "
                              "(Profile.points gives the valid points)")
    if arr.shape[0] < min_rows:
        raise DataError(None, f"{name}: need at least {min_rows} points, got {arr.shape[0]}")
    return arr


def _weights(weights, n):
    if weights is None:
        return None
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise DataError(None, f"weights: expected shape ({n},), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise DataError(None, "weights: must be finite and non-negative")
    return w


def _normalise(points, weights=None):
    """Centre (weighted mean) and scale (RMS distance) of the points; returns (centre, scale)."""
    if weights is None:
        centre = points.mean(axis=0)
        scale = math.sqrt(float(np.mean(np.sum((points - centre) ** 2, axis=1))))
    else:
        wsum = weights.sum()
        centre = (weights[:, None] * points).sum(axis=0) / wsum
        scale = math.sqrt(float(np.sum(weights * np.sum((points - centre) ** 2, axis=1)) / wsum))
    return centre, scale


def _rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _wrap(angle):
    """Angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class CurveModel:
    """Base of the curve models: the protocol of docs/design.md and shared helpers.

    Subclasses set ``name``, ``min_samples``, ``n_params``, ``param_names`` and implement
    ``from_sample``, ``from_estimate``, ``residuals``, ``project``, ``normal`` and ``evaluate``.
    ``x_range`` (set by the estimators) is the x extent of the points a model was fitted to; it
    is the default range of :meth:`evaluate`.
    """

    name: ClassVar[str] = "curve"
    min_samples: ClassVar[int] = 0
    n_params: ClassVar[int] = 0
    param_names: ClassVar[tuple[str, ...]] = ()

    x_range = None

    @property
    def params(self):
        """Named parameters, ``{name: float}``, in profile coordinates (mm, radians)."""
        raise NotImplementedError

    @classmethod
    def from_params(cls, **params):
        """Build a model from its named parameters (the inverse of :attr:`params`)."""
        raise NotImplementedError

    def to_dict(self):
        """JSON-able ``{"name": ..., "params": {...}}``."""
        return {"name": self.name, "params": {k: float(v) for k, v in self.params.items()}}

    def __repr__(self):
        inner = ", ".join(f"{k}={v:.6g}" for k, v in self.params.items())
        return f"{type(self).__name__}({inner})"

    def _with_range(self, points):
        self.x_range = (float(points[:, 0].min()), float(points[:, 0].max()))
        return self

    @classmethod
    def _check_params(cls, params):
        missing = [k for k in cls.param_names if k not in params]
        extra = [k for k in params if k not in cls.param_names]
        if missing or extra:
            raise DataError(None, f"{cls.name}: parameters are {list(cls.param_names)}; "
                                  f"missing {missing}, unexpected {extra}")
        vals = {k: float(params[k]) for k in cls.param_names}
        if not all(math.isfinite(v) for v in vals.values()):
            raise DataError(None, f"{cls.name}: parameters must be finite, got {vals}")
        return vals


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

    def __init__(self, phi, rho, t_range=None):
        self.phi, self.rho = _line_canonical(float(phi), float(rho))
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
        w = _weights(weights, pts.shape[0])
        if pts.shape[0] < 2:
            return EstimateFailure(f"line needs at least 2 points, got {pts.shape[0]}")
        centre, scale = _normalise(pts, w)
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


def _line_canonical(phi, rho):
    """Flip (phi, rho) so the normal has nz >= 0 (nx > 0 when nz == 0)."""
    nx, nz = math.cos(phi), math.sin(phi)
    if abs(nz) <= 1e-15:                      # vertical line: the normal is +x
        return (0.0, rho) if nx > 0 else (0.0, -rho)
    if nz < 0:
        phi, rho = phi + math.pi, -rho
    return math.atan2(math.sin(phi), math.cos(phi)), rho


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
        if degree not in _POLY_CLASSES:
            raise DataError(None, f"polynomial degree must be 1-6, got {degree!r}")
        return _POLY_CLASSES[degree]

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
        w = _weights(weights, pts.shape[0])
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
        "__doc__": f"Polynomial of degree {degree}: ``z = sum_k a_k (x - x0)**k``, "
                   f"k = 0..{degree}.",
        "__module__": __name__,
    })
    return cls


_POLY_CLASSES = {d: _make_poly(d) for d in range(1, 7)}
Poly1, Poly2, Poly3, Poly4, Poly5, Poly6 = (_POLY_CLASSES[d] for d in range(1, 7))


# ----------------------------------------------------------------------------------------------
class _ClosedCurve(CurveModel):
    """Helpers of closed curves (circle, ellipse, superellipse): evaluation over an x range."""

    arc = None   # (theta_start, theta_end) of the fitted points, for evaluate()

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
        t = np.linspace(0.0, 2 * math.pi, 16 * n, endpoint=False)
        pts = self._param_points(t)
        inside = (pts[:, 0] >= lo) & (pts[:, 0] <= hi)
        if not inside.any():
            return np.empty((0, 2))
        if inside.all():
            return self._param_points(np.linspace(0.0, 2 * math.pi, n))
        # runs of consecutive inside samples on the closed curve; keep the highest one
        start = int(np.argmin(inside))          # an outside sample: runs don't wrap from here
        roll = np.roll(inside, -start)
        idx = np.roll(np.arange(t.size), -start)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], roll.astype(int), [0]])))
        runs = [(edges[i], edges[i + 1]) for i in range(0, edges.size, 2)]
        best = max(runs, key=lambda r: pts[idx[r[0]:r[1]], 1].mean())
        ta, tb = t[idx[best[0]]], t[idx[best[1] - 1]]
        if tb < ta:
            tb += 2 * math.pi
        return self._param_points(np.linspace(ta, tb, n))


class Circle(_ClosedCurve):
    """Circle with centre ``(xc, zc)`` and radius ``r``; residuals positive outside.

    ``from_estimate``: algebraic (Kasa) fit on centred, scaled data, then geometric
    Gauss-Newton refinement of the orthogonal distances (the algebraic fit is biased on arcs).
    """

    name = "circle"
    min_samples = 3
    n_params = 3
    param_names = ("xc", "zc", "r")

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
        centre, scale = _normalise(pts)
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
        w = _weights(weights, pts.shape[0])
        if pts.shape[0] < 3:
            return EstimateFailure(f"circle needs at least 3 points, got {pts.shape[0]}")
        centre, scale = _normalise(pts, w)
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
        p = _gauss_newton(lambda pp: _circle_res_jac(q, pp), p, sw)
        if p is None or not p[2] > 0 or p[2] > MAX_RADIUS_FACTOR:
            return EstimateFailure("geometric refinement failed (points nearly collinear)")
        cc = centre + scale * p[:2]
        return cls(cc[0], cc[1], p[2] * scale)._fit_arc(pts)

    def _angle_of(self, pts):
        return np.arctan2(pts[:, 1] - self.zc, pts[:, 0] - self.xc)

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


def _gauss_newton(res_jac, p, sw, max_iter=GN_MAX_ITER, project=None):
    """Levenberg-Marquardt on ``res_jac(p) -> (res, jac)``, row weights ``sw``; None on failure.

    Each damped step is solved as an augmented least-squares problem (``lstsq``), not through
    the normal equations.
    """
    res, jac = res_jac(p)
    cost = float(np.sum((sw * res) ** 2))
    lam = 1e-8
    for _ in range(max_iter):
        jw, rw = jac * sw[:, None], res * sw
        damp = math.sqrt(lam) * np.diag(np.maximum(np.linalg.norm(jw, axis=0), 1e-12))
        step = np.linalg.lstsq(np.vstack([jw, damp]), np.concatenate([-rw, np.zeros(p.size)]),
                               rcond=None)[0]
        if np.linalg.norm(step) <= GN_RTOL * (1.0 + np.linalg.norm(p)):
            break
        trial = p + step if project is None else project(p + step)
        tres, tjac = res_jac(trial)
        tcost = float(np.sum((sw * tres) ** 2))
        if np.all(np.isfinite(tres)) and tcost <= cost:
            converged = cost - tcost <= GN_COST_RTOL * cost
            p, res, jac, cost = trial, tres, tjac, tcost
            lam = max(lam / 10.0, 1e-12)
            if converged:
                break
        elif np.all(np.isfinite(tres)) and tcost - cost <= GN_COST_RTOL * cost:
            break                       # at the minimum: the step only stirs rounding errors
        else:
            lam *= 10.0
            if lam > 1e6:
                break
    return p if np.all(np.isfinite(p)) else None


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


class Ellipse(_ClosedCurve):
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
        centre, scale = _normalise(pts)
        if not scale > 0:
            return EstimateFailure("coincident sample points")
        q = (pts - centre) / scale
        x, z = q[:, 0], q[:, 1]
        d = np.column_stack([x * x, x * z, z * z, x, z, np.ones(5)])
        _, s, vt = np.linalg.svd(d)
        if s[-1] <= s[0] / MAX_COND:       # 5 x 6: rank 5 means one conic through the points
            return EstimateFailure("degenerate sample (no unique conic)")
        model = _conic_to_ellipse(vt[-1], centre, scale)
        if isinstance(model, EstimateFailure):
            return model
        return model._fit_arc(pts)

    @classmethod
    def from_estimate(cls, points, weights=None):
        """Halir-Flusser direct fit, then geometric refinement."""
        pts = as_points(points)
        w = _weights(weights, pts.shape[0])
        if pts.shape[0] < 5:
            return EstimateFailure(f"ellipse needs at least 5 points, got {pts.shape[0]}")
        centre, scale = _normalise(pts, w)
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
        model = _conic_to_ellipse(conic, np.zeros(2), 1.0)
        if isinstance(model, EstimateFailure):
            return model
        p = np.array([model.xc, model.zc, model.a, model.b, model.theta])
        p = _gauss_newton(lambda pp: _ellipse_res_jac(q, pp), p, sw, max_iter=ELLIPSE_MAX_ITER,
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

    def residuals(self, points):
        """``(N,)`` signed orthogonal distance, positive outside."""
        pts = as_points(points)
        u, v, fu, fv = self._foot(pts)
        nu, nv = self._normal_frame(fu, fv)
        return (u - fu) * nu + (v - fv) * nv

    def project(self, points):
        pts = as_points(points)
        _, _, fu, fv = self._foot(pts)
        return self._to_world(fu, fv)

    def normal(self, points):
        """``(N, 2)`` outward unit normal at the foot point."""
        pts = as_points(points)
        _, _, fu, fv = self._foot(pts)
        nu, nv = self._normal_frame(fu, fv)
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.column_stack([nu * c - nv * s, nu * s + nv * c])

    def _angle_of(self, pts):
        u, v = self._frame(pts)
        return np.arctan2(v / self.b, u / self.a)

    def _param_points(self, t):
        return self._to_world(self.a * np.cos(t), self.b * np.sin(t))


def _wrap_half(theta):
    """Axis angle modulo pi, in [-pi/2, pi/2)."""
    return (theta + math.pi / 2) % math.pi - math.pi / 2


def _conic_to_ellipse(conic, centre, scale):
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


# --- superellipse distances (compiled with numba on first use) ----------------------------------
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
        deep = (qu / a) ** p + (qv / b) ** p < 1.0 - SUPER_DEEP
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
                    h = max(1.0 - r ** p, 0.0)
                    dj = (x - X) ** 2 + (B * h ** (1.0 / p) - Y) ** 2
                    if dj < dbest:
                        jbest, dbest = j, dj
                step = hi / SUPER_SCAN
                x, lo, hi = step * jbest, step * max(jbest - 1, 0), step * min(jbest + 1, SUPER_SCAN)
            else:
                # the far end first: when the squared distance still falls there, the foot lies
                # on the other piece (or at the split point) and this piece needs no iteration
                x = hi
                r = x / A
                rp1 = r ** (p - 1.0)
                h = max(1.0 - rp1 * r, 1e-300)
                hq = h ** (1.0 / p)
                g = B * hq
                g1 = -B / A * rp1 * hq / h
                iterate = (x - X) + (g - Y) * g1 > 0.0
                if iterate:
                    x = min(max(X, lo), hi)
            if iterate:
                for _ in range(SUPER_FOOT_ITER):
                    r = x / A
                    rp1 = r ** (p - 1.0)
                    h = max(1.0 - rp1 * r, 1e-300)
                    hq = h ** (1.0 / p)
                    g = B * hq
                    g1 = -B / A * rp1 * hq / h
                    d1 = (x - X) + (g - Y) * g1
                    if d1 < 0.0:
                        lo = x
                    else:
                        hi = x
                    g2 = -B * (p - 1.0) / (A * A) * r ** (p - 2.0) * hq / (h * h)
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
            wa, wb = ra ** p, rb ** p
            ga, gb = ra ** (p - 1.0) / a, rb ** (p - 1.0) / b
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


# ----------------------------------------------------------------------------------------------
class Superellipse(_ClosedCurve):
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
        centre, scale = _normalise(pts)
        if not scale > 0:
            return EstimateFailure("coincident sample points")
        q = (pts - centre) / scale
        q = q[np.argsort(q[:, 0], kind="stable")]
        x, z = q[:, 0], q[:, 1]
        d = np.column_stack([x * x, x * z, z * z, x, z, np.ones(6)])
        _, sv, vt = np.linalg.svd(d)
        if sv[4] <= sv[0] / MAX_COND:       # rank < 5: the points fix no unique conic
            return EstimateFailure("degenerate sample (points on a line or a line pair)")
        ell = _conic_to_ellipse(vt[-1], np.zeros(2), 1.0)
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
        w = _weights(weights, pts.shape[0])
        if pts.shape[0] < 6:
            return EstimateFailure(f"superellipse needs at least 6 points, got {pts.shape[0]}")
        centre, scale = _normalise(pts, w)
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
        return cls(cc[0], cc[1], a * scale, b * scale, _wrap(th), pw)._fit_arc(pts)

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
        return _super_eval(pts, self.xc, self.zc, self.a, self.b, self.theta, self.p, want_jac)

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

    def _param_points(self, t):
        u, v = self._frame_curve(t)
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.column_stack([self.xc + u * c - v * s, self.zc + u * s + v * c])


def _super_eval(pts, xc, zc, a, b, theta, p, want_jac):
    n = pts.shape[0]
    res, foot, nrm = np.empty(n), np.empty((n, 2)), np.empty((n, 2))
    jac = np.empty((n if want_jac else 0, 6))
    _super_kernel()(np.ascontiguousarray(pts, dtype=np.float64), float(xc), float(zc), float(a),
                    float(b), float(theta), float(p), bool(want_jac), res, foot, nrm, jac)
    return res, foot, nrm, jac


def _super_res_jac(q, prm, want_jac=True):
    res, _, _, jac = _super_eval(q, *prm, want_jac)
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
            ell = _conic_to_ellipse(vt[-1], np.zeros(2), 1.0)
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

    def __init__(self, xc, zc, phi1, phi2):
        self.xc, self.zc = float(xc), float(zc)
        self.phi1, self.phi2 = _wrap(float(phi1)), _wrap(float(phi2))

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
        return abs(_wrap(self.phi2 - self.phi1))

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
        w = _weights(weights, pts.shape[0])
        n = pts.shape[0]
        if n < max(4, 2 * min_points):
            need = max(4, 2 * min_points)
            return EstimateFailure(f"corner needs at least {need} points, got {n}")
        order = np.argsort(pts[:, 0], kind="stable")
        pts = pts[order]
        w = np.ones(n) if w is None else w[order]
        centre, scale = _normalise(pts)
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


# ----------------------------------------------------------------------------------------------
MODELS = {cls.name: cls for cls in (Line, *(_POLY_CLASSES[d] for d in range(1, 7)), Circle,
                                     Ellipse, Superellipse, Corner)}

#: Candidates from lowest to highest order, the order the selector tries them in. Sorted by the
#: number of free parameters (``n_params``); at equal count the linear fit comes first (poly2
#: before circle, poly4 before ellipse: cheaper, and the paper's default family), and the
#: superellipse (6) comes last although poly6 has 7, because it generalises the ellipse and is a
#: slow nonlinear fit. ``poly1`` is left out: the line is the same curve with orthogonal
#: (rotation-invariant) residuals. The corner is not a smooth-curve candidate; the selector
#: considers it only when asked (``candidates=[..., "corner"]``).
ORDER = ("line", "poly2", "circle", "poly3", "poly4", "ellipse", "poly5", "poly6", "superellipse")


def get_model(name):
    """The model class registered as ``name`` (a class is passed through).

    Raises
    ------
    ValueError
        For an unknown name, listing the known ones.
    """
    if isinstance(name, type) and issubclass(name, CurveModel):
        return name
    try:
        return MODELS[str(name).lower()]
    except KeyError:
        raise DataError(None, f"unknown curve model {name!r}; known: {sorted(MODELS)}") from None
