"""Geometry shared by the cutter placement and its gouge check: dense nominal contours, distances
to polylines and rays, corner geometry.
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.models.base import KERNEL_CIRCLE, Capabilities
from deburr_lab.models.conic import ARC_COARSE
import deburr_lab.toolpath._geometry_kernels as GK


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)

def perp(d):
    return np.array([-d[1], d[0]])

def capabilities(model):
    """The model's :class:`~deburr_lab.models.Capabilities` (the defaults for a duck-typed model)."""
    return getattr(model, "capabilities", None) or Capabilities()

def is_corner(model):
    """The cutter is placed exactly around the model's vertex (``capabilities.cutter``)."""
    return capabilities(model).cutter == "corner"

def is_straight(model):
    return capabilities(model).straight

def corner_geometry(model):
    p = model.params
    vertex = np.array([p["xc"], p["zc"]], dtype=float)
    d1 = np.array([math.cos(p["phi1"]), math.sin(p["phi1"])])
    d2 = np.array([math.cos(p["phi2"]), math.sin(p["phi2"])])
    return vertex, d1, d2

def ray_distance(points, vertex, direction):
    rel = np.asarray(points, dtype=float) - vertex
    t = np.clip(rel @ direction, 0.0, None)
    return np.hypot(*(rel - t[:, None] * direction).T)

# Vertex spacing of the dense nominal polyline used for distances, mm: a chord of length h sits at
# most h**2 / (8 R) from an arc of radius R: 5e-7 mm for R = 1 mm, below the 1 um tolerance.
DENSE_SPACING = 0.002

def finite_rows(a):
    """Rows of ``a`` (N, 2) without NaN/inf: ``a`` itself when all are finite (the usual case),
    else the selected rows (np.take: numpy's 2-D boolean indexing costs ~5x more)."""
    if math.isfinite(float(np.add.reduce(a, axis=None))):
        # a finite sum: every value is finite (one reduction, no (N, 2) mask; a sum that
        # overflows on finite values only takes the exact test below)
        return a
    ok = np.isfinite(a).all(axis=1)
    return a if ok.all() else np.take(a, np.flatnonzero(ok), axis=0)

def point_segment_distance(p, a, b):
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    t = np.clip(np.sum((p - a) * ab, axis=1) / denom, 0.0, 1.0)
    return np.hypot(*(p - a - t[:, None] * ab).T)

def polyline_distance(points, poly):
    """Distance of ``points`` (N, 2) to a polyline (P, 2): nearest vertex, then its two segments.

    Compiled (``_geometry_kernels``; its numpy form, brute force over the vertices, is the test
    oracle in ``tests/test_toolpath.py``); the vertices are searched in blocks whose bounding
    boxes prune the far ones, so a dense nominal of 16,000 vertices costs a few blocks a point.
    """
    points = np.ascontiguousarray(points, dtype=float)
    poly = np.ascontiguousarray(poly, dtype=float)
    if len(poly) == 1 or len(points) == 0:
        return np.hypot(*(points - poly[0]).T) if len(poly) else np.full(len(points), np.inf)
    out = np.empty(len(points))
    GK.polyline_distance(points.reshape(-1, 2), poly, out)
    return out

def dense_nominal(model, x_range, near=None):
    """The nominal curve over ``x_range`` as a polyline with vertices every ~DENSE_SPACING mm.

    ``model.evaluate(x_range)`` is used (closed curves: the upper arc); when ``near`` (points on
    the visible contour) are given and that arc misses them, the visible part is rebuilt from the
    projections of ``near`` instead.
    """
    lo, hi = sorted(float(v) for v in x_range)
    probe = np.asarray(model.evaluate(x_range=(lo, hi), n=400), dtype=float)
    if len(probe) > 1:
        length = float(np.sum(np.hypot(*np.diff(probe, axis=0).T)))
        n = int(min(max(math.ceil(length / DENSE_SPACING) + 1, 400), 200_000))
        poly = np.asarray(model.evaluate(x_range=(lo, hi), n=n), dtype=float)
        if near is None or len(near) == 0:
            return poly
        probe_near = near[np.linspace(0, len(near) - 1, min(len(near), 64)).astype(int)]
        if is_straight(model):
            # A line's polyline is one straight segment: the distance to its end points' segment
            # is the distance to the polyline (to ~1e-16 mm), without a 64 x n vertex search.
            d = point_segment_distance(probe_near, poly[:1], poly[-1:])
        else:
            d = polyline_distance(probe_near, poly)
        if np.median(d) < 1e-6 * max(1.0, length):
            return poly
    if near is None or len(near) == 0:
        raise DataError(None, f"{getattr(model, 'name', 'model')}: no curve over x in [{lo:g}, {hi:g}]")
    return projected_polyline(model, near, DENSE_SPACING)

def distance_to(model, points, x_range=None):
    """Unsigned distance of ``points`` to one nominal segment over ``x_range`` (None: unbounded)."""
    if is_corner(model):
        vertex, d1, d2 = corner_geometry(model)
        return np.minimum(ray_distance(points, vertex, d1), ray_distance(points, vertex, d2))
    if is_straight(model) and x_range is None:
        return np.abs(np.asarray(model.residuals(points), dtype=float))
    if x_range is None:
        x_range = getattr(model, "x_range", None)
    if x_range is None:
        # Unbounded and no fitted extent: trust the model's own projection.
        return np.abs(np.asarray(model.residuals(points), dtype=float))
    return polyline_distance(points, dense_nominal(model, x_range))

def resample(polyline, step):
    """Points every ``step`` of arc length along a polyline (both ends kept).

    Compiled (``_geometry_kernels.resample``, numpy's arithmetic: ``hypot`` of the differences,
    their running sum, ``interp`` at ``arange(n + 1) * step`` and the end); the numpy form is
    ``tests/oracles/cutter_reference.py``'s ``resample_reference``. A closed curve's cutter path
    resamples a dense polyline of ~15,000 vertices: ~0.3 ms in numpy.
    """
    polyline = np.ascontiguousarray(polyline, dtype=np.float64)
    if polyline.shape[0] < 2:
        return polyline[:1].copy()
    return GK.resample(polyline, float(step))

def projected_polyline(model, points, step):
    """The visible contour from the projections of the profile points, every ``step`` mm."""
    feet = np.asarray(model.project(points), dtype=float)
    feet = finite_rows(feet)
    if len(feet) == 0:
        raise DataError(None, "the model does not project the profile points onto a contour")
    if len(feet) == 1:
        return feet
    # Order the feet along the contour: the main direction of the feet, so noise never folds back.
    centred = feet - feet.mean(axis=0)
    direction = np.linalg.svd(centred, full_matrices=False)[2][0]
    if direction[0] < 0 or (abs(direction[0]) < 1e-12 and direction[1] < 0):
        direction = -direction
    feet = feet[np.argsort(centred @ direction, kind="stable")]
    dense = np.asarray(model.project(resample(feet, step / 4.0)), dtype=float)
    return np.asarray(model.project(resample(dense, step)), dtype=float)

def snap(model, pts):
    """Points a chord's sagitta off the curve, put back on it (a polynomial exactly at z = f(x))."""
    if callable(model) and capabilities(model).graph:
        return np.column_stack([pts[:, 0], model(pts[:, 0])])
    return np.asarray(model.project(pts), dtype=float)


def line_or_graph(model):
    """The compiled placement's description of a straight line (``phi``, ``rho``), a
    polynomial graph (``coef_t``, ``x0``, ``scale``) or a circle (the compiled circle family:
    ``xc``, ``zc``, ``r``): a ``_geometry_kernels.Shape``, or None for any other model (those
    are placed in numpy)."""
    caps = capabilities(model)
    none = np.zeros(1)
    if caps.straight and hasattr(model, "phi") and hasattr(model, "rho"):
        t_range = getattr(model, "t_range", None)
        t0, t1 = (0.0, 0.0) if t_range is None else (float(t_range[0]), float(t_range[1]))
        return GK.Shape(0, none, none, 0.0, 1.0, math.cos(model.phi), math.sin(model.phi),
                        float(model.rho), t0, t1, t_range is not None, 0.0, 0.0, 0.0, 1)
    if caps.graph and hasattr(model, "coef_t"):
        c0 = np.ascontiguousarray(model.coef_t, dtype=float)
        # f' as Polynomial._eval builds it (numpy's polyder, then / scale)
        c1 = np.ascontiguousarray(np.polynomial.polynomial.polyder(c0) / model.scale)
        if c1.size == 0:
            c1 = np.zeros(1)
        return GK.Shape(1, c0, c1, float(model.x0), float(model.scale), 0.0, 0.0, 0.0, 0.0, 0.0,
                        False, 0.0, 0.0, 0.0, 1)
    if caps.kernel == (KERNEL_CIRCLE, 0) and all(hasattr(model, a) for a in ("xc", "zc", "r")):
        return GK.Shape(2, none, none, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, False,
                        float(model.xc), float(model.zc), float(model.r), int(ARC_COARSE))
    return None


def offset_path(shape, feet, ranges, *, sign, radius, step, lead, whole, tol):
    """:func:`deburr_lab.toolpath.cutter_path` on a line or graph (``_geometry_kernels``):
    ``(feet, normals, centres, clipped, extent)`` of the poses, or None where the contour has to
    be placed in numpy (a one-point contour, an evaluated arc that misses the feet)."""
    ranges = np.array([sorted((float(a), float(b))) for a, b in ranges], dtype=float).reshape(-1, 2)
    cut = GK.Cut(float(sign), float(radius), float(step), float(lead), bool(whole), float(tol),
                 DENSE_SPACING)
    status, f, n, c, clipped, lo, hi = GK.offset_path(
        shape, cut, np.ascontiguousarray(feet, dtype=float), np.ascontiguousarray(ranges))
    if status != GK.PATH_OK:
        return None
    return f, n, c, int(clipped), (float(lo), float(hi))
