"""The curve-model protocol (:class:`CurveModel`), :class:`EstimateFailure`, the shared tolerances
(relative to centred, scaled data) and the helpers every model's fit uses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from deburr_lab.errors import DataError

__all__ = ['EstimateFailure', 'CurveModel', 'Capabilities', 'as_points', 'KERNEL_LINE',
           'KERNEL_POLY', 'KERNEL_CIRCLE']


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

                           # beyond 20 it only creeps along a degenerate valley (an axis growing
                           # without bound on parabola-like data, or the angle of a near-circle),
                           # where the cost no longer changes the verdict.
GN_RTOL = 1e-10            # relative step that ends a refinement: 1e-10 of a 20 mm part is 2 pm.

GN_COST_RTOL = 1e-10       # relative decrease of the squared distances that ends a refinement

# --- Codes of the compiled families ------------------------------------------------------------
# The RANSAC kernels (deburr_lab.fit) and the engine's residual kernels (deburr_lab.engine) run
# these three shapes in compiled loops; a model says which one it is in its capabilities.
KERNEL_LINE = 0
KERNEL_POLY = 1
KERNEL_CIRCLE = 2


@dataclass(frozen=True)
class Capabilities:
    """What a curve model can do, declared by the model so that callers never test its name
    (scikit-learn's estimator tags).

    Attributes
    ----------
    kernel : (int, int) or None
        ``(family code, degree)`` of the compiled RANSAC and residual kernels that run this model
        (:data:`KERNEL_LINE`, :data:`KERNEL_POLY`, :data:`KERNEL_CIRCLE`; degree 1-6 for a
        polynomial, else ignored); None: the model runs through its numpy protocol.
    sequential : bool
        Fitted as several RANSAC runs in a row (the corner: fit a line, remove its inliers, fit
        again, intersect) instead of one RANSAC on minimal samples.
    cutter : {"offset", "corner"}
        How the cutter is placed: ``"offset"`` by the radius along the contour normal, the gouging
        poses removed; ``"corner"`` exactly around a vertex (rolling round a convex one, stopping
        where the offset faces meet in a concave one).
    closed : bool
        A closed curve (circle, ellipse, superellipse): positive outside, several arcs can cover
        an x range.
    straight : bool
        The curve is a straight line: the distance to it is ``|residual|`` everywhere (no dense
        polyline needed for clearances).
    graph : bool
        The curve is the graph ``z = f(x)`` (callable as ``model(x)``): a point of the contour at
        x is ``(x, f(x))`` exactly.

    Examples
    --------
    >>> from deburr_lab.models import get_model
    >>> get_model("poly4").capabilities.kernel
    (1, 4)
    >>> get_model("corner").capabilities.cutter
    'corner'
    """

    kernel: tuple | None = None
    sequential: bool = False
    cutter: str = "offset"
    closed: bool = False
    straight: bool = False
    graph: bool = False

    @property
    def compiled(self):
        """True when the compiled kernels run the model (``kernel`` is set)."""
        return self.kernel is not None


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

def point_weights(weights, n):
    if weights is None:
        return None
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise DataError(None, f"weights: expected shape ({n},), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise DataError(None, "weights: must be finite and non-negative")
    return w

def normalise(points, weights=None):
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

def wrap_angle(angle):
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
    #: What the model can do (:class:`Capabilities`); the engine, the cutter placement and the
    #: fits read it instead of the model's name.
    capabilities: ClassVar[Capabilities] = Capabilities()

    x_range = None

    def degeneracy(self, points):
        """Why this fitted model is degenerate for ``points`` (a reason string), or None.

        The base protocol has no degeneracy test: every model that fits is taken as it is.
        Models that can fit a shape the data do not support (a conic with an axis ratio of
        thousands, a curve that does not span the points) override it.

        Parameters
        ----------
        points : (N, 2) float
            The points the model was fitted to.

        Returns
        -------
        str or None
        """
        return None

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

def gauss_newton(res_jac, p, sw, max_iter=GN_MAX_ITER, project=None):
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
