"""Cutter placement on the nominal contour (the paper's Section 2.3 step 3, Fig. 7).

Two placements of the end mill (radius ``r``, default 3 mm: the paper's 6 mm four-edge cutter):

- ``mode="end"``: the cutter's bottom sits on the contour, the tool axis along the contour normal
  ``n`` (Fig. 7a). A path row is the tool centre point (the foot point on the contour) and the axis.
- ``mode="flank"`` (default, used by the command line): the cutter axis is parallel to the contour
  direction, out of the section plane, and its centre is shifted by ``r`` along ``n1`` (Fig. 7b).
  A path row is the cutter centre ``foot + r * n`` and ``(nx, nz) = n``, the contact normal.

``n`` always points to the environment (sensor) side (:func:`deburr_lab.burrs.orientation`).
Points are sampled every ``step`` mm of arc length along the contour, over the burr segments
widened by ``lead`` mm on both sides (lead-in and lead-out), or over the whole visible contour.

The two-line corner is placed exactly: around a convex vertex the centre rolls on a circle of
radius ``r`` about the vertex; in a concave corner it stops where the two offset lines meet, so the
cutter keeps ``r`` from both faces. For other models, centres that come closer than ``r`` to the
contour (concave curvature tighter than the cutter) are removed and counted in ``ToolPath.clipped``.
:func:`gouge_check` verifies the clearance of any path against any set of nominal segments.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError

__all__ = ["ToolPath", "GougeReport", "cutter_path", "gouge_check", "TOL"]

# Clearance tolerance, mm: 1 um, the acceptance criterion of the cutter placement; far above the
# ~1e-12 mm round-off of the offsets and above the model projections' convergence tolerance.
TOL = 1e-6


@dataclass(frozen=True)
class ToolPath:
    """Cutter path of one profile.

    Attributes
    ----------
    points : (K, 4) float
        ``[x, z, nx, nz]`` per pose: the cutter centre (``flank``) or tool centre point on the
        contour (``end``), and the unit tool axis / contact normal (towards the sensor).
    feet : (K, 2) float
        Foot points on the nominal contour (the contact points).
    centres : (K, 2) float
        ``feet + radius * normal`` (the cutter centre in flank mode; the centre of the cutter's
        rounded envelope in end mode), used by :func:`gouge_check`.
    mode : str
    radius : float
    step : float
    clipped : int
        Candidate poses removed because they would gouge the contour.
    x_extent : (2,) tuple or None
        x range of the visible contour the path was built on (the nominal for gouge checks).
    """

    points: np.ndarray
    feet: np.ndarray
    centres: np.ndarray
    mode: str
    radius: float
    step: float
    clipped: int = 0
    x_extent: tuple | None = None

    def __len__(self):
        return int(self.points.shape[0])

    def __array__(self, dtype=None, copy=None):
        """``np.asarray(path)`` is the ``(K, 4)`` ``[x, z, nx, nz]`` array of docs/design.md."""
        return np.asarray(self.points, dtype=dtype)

    def __repr__(self):
        return (f"ToolPath(mode={self.mode!r}, poses={len(self)}, radius={self.radius:g}, "
                f"step={self.step:g}, clipped={self.clipped})")

    def to_list(self, ndigits=6):
        """``[[x, z, nx, nz], ...]`` rounded to ``ndigits`` (JSON)."""
        return [[round(float(v), ndigits) for v in row] for row in self.points]

    def to_dict(self):
        return {"mode": self.mode, "radius": float(self.radius), "step": float(self.step),
                "clipped": int(self.clipped), "points": self.to_list()}

    def to_csv(self, path):
        """Write ``x,z,nx,nz`` (mm, unit axis) with a header, 6 decimals; returns the path."""
        path = Path(path)
        lines = ["x,z,nx,nz"] + [",".join(f"{v:.6f}" for v in row) for row in self.points]
        path.write_text("\n".join(lines) + "\n")
        return path


@dataclass(frozen=True)
class GougeReport:
    """Result of :func:`gouge_check`; truthy when the path keeps the radius everywhere."""

    ok: bool
    min_clearance: float
    worst: int
    n_violations: int
    radius: float
    tol: float

    def __bool__(self):
        return bool(self.ok)

    def __repr__(self):
        return (f"GougeReport(ok={self.ok}, min_clearance={self.min_clearance:.6g}, "
                f"radius={self.radius:g}, n_violations={self.n_violations})")


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _perp(d):
    return np.array([-d[1], d[0]])


def _is_corner(model):
    return getattr(model, "name", None) == "corner"


def _corner_geometry(model):
    p = model.params
    vertex = np.array([p["xc"], p["zc"]], dtype=float)
    d1 = np.array([math.cos(p["phi1"]), math.sin(p["phi1"])])
    d2 = np.array([math.cos(p["phi2"]), math.sin(p["phi2"])])
    return vertex, d1, d2


def _ray_distance(points, vertex, direction):
    rel = np.asarray(points, dtype=float) - vertex
    t = np.clip(rel @ direction, 0.0, None)
    return np.hypot(*(rel - t[:, None] * direction).T)


# Vertex spacing of the dense nominal polyline used for distances, mm: a chord of length h sits at
# most h**2 / (8 R) from an arc of radius R: 5e-7 mm for R = 1 mm, below the 1 um tolerance.
DENSE_SPACING = 0.002


def _finite_rows(a):
    """Rows of ``a`` (N, 2) without NaN/inf: ``a`` itself when all are finite (the usual case),
    else the selected rows (np.take: numpy's 2-D boolean indexing costs ~5x more)."""
    ok = np.isfinite(a).all(axis=1)
    return a if ok.all() else np.take(a, np.flatnonzero(ok), axis=0)


def _point_segment_distance(p, a, b):
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    t = np.clip(np.sum((p - a) * ab, axis=1) / denom, 0.0, 1.0)
    return np.hypot(*(p - a - t[:, None] * ab).T)


def _polyline_distance(points, poly, chunk=64):
    """Distance of ``points`` (N, 2) to a polyline (P, 2): nearest vertex, then its two segments.

    Brute force over the vertices in chunks of points (no scipy.spatial import: the command line
    starts faster, and N is a few hundred poses).
    """
    points = np.asarray(points, dtype=float)
    poly = np.asarray(poly, dtype=float)
    if len(poly) == 1 or len(points) == 0:
        return np.hypot(*(points - poly[0]).T) if len(poly) else np.full(len(points), np.inf)
    idx = np.empty(len(points), dtype=np.intp)
    for start in range(0, len(points), chunk):
        block = points[start:start + chunk]
        d2 = (block[:, None, 0] - poly[None, :, 0]) ** 2 + (block[:, None, 1] - poly[None, :, 1]) ** 2
        idx[start:start + chunk] = np.argmin(d2, axis=1)
    lo = np.clip(idx - 1, 0, len(poly) - 2)
    hi = np.clip(idx, 0, len(poly) - 2)
    return np.minimum(_point_segment_distance(points, poly[lo], poly[lo + 1]),
                      _point_segment_distance(points, poly[hi], poly[hi + 1]))


def _dense_nominal(model, x_range, near=None):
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
        if getattr(model, "name", None) == "line":
            # A line's polyline is one straight segment: the distance to its end points' segment
            # is the distance to the polyline (to ~1e-16 mm), without a 64 x n vertex search.
            d = _point_segment_distance(probe_near, poly[:1], poly[-1:])
        else:
            d = _polyline_distance(probe_near, poly)
        if np.median(d) < 1e-6 * max(1.0, length):
            return poly
    if near is None or len(near) == 0:
        raise DataError(None, f"{getattr(model, 'name', 'model')}: no curve over x in [{lo:g}, {hi:g}]")
    return _projected_polyline(model, near, DENSE_SPACING)


def _distance_to(model, points, x_range=None):
    """Unsigned distance of ``points`` to one nominal segment over ``x_range`` (None: unbounded)."""
    if _is_corner(model):
        vertex, d1, d2 = _corner_geometry(model)
        return np.minimum(_ray_distance(points, vertex, d1), _ray_distance(points, vertex, d2))
    if getattr(model, "name", None) == "line" and x_range is None:
        return np.abs(np.asarray(model.residuals(points), dtype=float))
    if x_range is None:
        x_range = getattr(model, "x_range", None)
    if x_range is None:
        # Unbounded and no fitted extent: trust the model's own projection.
        return np.abs(np.asarray(model.residuals(points), dtype=float))
    return _polyline_distance(points, _dense_nominal(model, x_range))


def gouge_check(path, models, radius=None, tol=TOL):
    """Check that every cutter centre keeps at least ``radius`` from every nominal segment.

    Parameters
    ----------
    path : ToolPath or (K, 2) / (K, 4) array
        Cutter centres (a ToolPath's ``centres``; the first two columns of an array).
    models : CurveModel, (CurveModel, x_range) or a sequence of them
        Nominal segments. A corner model counts as its two rays; an ``x_range`` limits a curve to
        that piece (its ends then count as points). Without one, the path's visible extent
        (``ToolPath.x_extent``) or the model's fitted ``x_range`` is used: the nominal is what the
        sensor saw, not the model's extrapolation. Distances to curves are measured on a polyline
        with vertices every 2 um (error < 1e-6 mm), independently of the models' projections.
    radius : float, optional
        Cutter radius, mm (default: the path's).
    tol : float, optional
        Allowed shortfall, mm.

    Returns
    -------
    GougeReport
        Truthy when no centre is closer than ``radius - tol``.
    """
    if isinstance(path, ToolPath):
        centres = path.centres
        radius = path.radius if radius is None else radius
    else:
        centres = np.asarray(path, dtype=float)[:, :2]
    if radius is None:
        raise ValueError("radius is required when path is an array")
    if not isinstance(models, (list, tuple)) or (isinstance(models, tuple) and len(models) == 2
                                                 and not hasattr(models[1], "residuals")):
        models = [models]
    if len(centres) == 0:
        return GougeReport(True, math.inf, -1, 0, float(radius), float(tol))
    default_range = path.x_extent if isinstance(path, ToolPath) else None
    rows = []
    for m in models:
        model, x_range = m if isinstance(m, tuple) else (m, default_range)
        rows.append(_distance_to(model, centres, x_range))
    clearance = np.min(np.vstack(rows), axis=0)
    bad = clearance < radius - tol
    worst = int(np.argmin(clearance))
    return GougeReport(ok=not bad.any(), min_clearance=float(clearance[worst]), worst=worst,
                       n_violations=int(bad.sum()), radius=float(radius), tol=float(tol))


def _resample(polyline, step):
    """Points every ``step`` of arc length along a polyline (both ends kept)."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return polyline[:1]
    n = max(int(math.floor(s[-1] / step + 1e-9)), 1)
    targets = np.append(np.arange(n + 1) * step, s[-1]) if s[-1] - n * step > 1e-9 else np.arange(n + 1) * step
    return np.column_stack([np.interp(targets, s, polyline[:, 0]), np.interp(targets, s, polyline[:, 1])])


def _projected_polyline(model, points, step):
    """The visible contour from the projections of the profile points, every ``step`` mm."""
    feet = np.asarray(model.project(points), dtype=float)
    feet = _finite_rows(feet)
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
    dense = np.asarray(model.project(_resample(feet, step / 4.0)), dtype=float)
    return np.asarray(model.project(_resample(dense, step)), dtype=float)


def _snap(model, pts):
    """Points a chord's sagitta off the curve, put back on it (a polynomial exactly at z = f(x))."""
    if callable(model) and getattr(model, "name", "").startswith("poly"):
        return np.column_stack([pts[:, 0], model(pts[:, 0])])
    return np.asarray(model.project(pts), dtype=float)


def _contour_feet(model, points, step):
    """Points on the visible contour every ``step`` mm of arc length, and its dense polyline."""
    feet = np.asarray(model.project(points), dtype=float)
    feet = _finite_rows(feet)
    if len(feet) == 0:
        raise DataError(None, "the model does not project the profile points onto a contour")
    extent = (float(feet[:, 0].min()), float(feet[:, 0].max()))
    if extent[1] - extent[0] < 1e-9:
        return feet[:1], feet[:1], extent
    dense = _dense_nominal(model, extent, near=feet)
    if dense[0, 0] > dense[-1, 0]:
        dense = dense[::-1]
    return _snap(model, _resample(dense, step)), dense, extent


def _oriented_normals(model, feet, sign):
    n = sign * np.asarray(model.normal(feet), dtype=float)
    return n / np.linalg.norm(n, axis=1)[:, None]


def _corner_path(model, sign, points, radius, step):
    """Feet, normals and centres of the exact corner placement, ordered ray 1 -> vertex -> ray 2."""
    vertex, d1, d2 = _corner_geometry(model)
    rel = np.asarray(points, dtype=float) - vertex
    on1 = _ray_distance(points, vertex, d1) <= _ray_distance(points, vertex, d2)
    length1 = float(np.max(rel[on1] @ d1)) if on1.any() else 0.0
    length2 = float(np.max(rel[~on1] @ d2)) if (~on1).any() else 0.0
    length1, length2 = max(length1, 0.0), max(length2, 0.0)
    # Outward normals of the rays: away from the sector between them (the model's positive side).
    n1 = _perp(d1) if _perp(d1) @ d2 < 0 else -_perp(d1)
    n2 = _perp(d2) if _perp(d2) @ d1 < 0 else -_perp(d2)
    n1, n2 = sign * n1, sign * n2
    half = 0.5 * math.acos(float(np.clip(d1 @ d2, -1.0, 1.0)))
    if sign > 0:
        t_min = 0.0           # convex: the cutter reaches the vertex on both rays, then rolls
    else:
        t_min = radius / math.tan(half) if half > 1e-12 else math.inf   # concave: offsets meet
    feet, normals = [], []
    for direction, length, normal, reverse in ((d1, length1, n1, True), (d2, length2, n2, False)):
        if length < t_min:
            continue
        t = np.arange(t_min, length + 1e-12, step)
        if length - t[-1] > 1e-9:
            t = np.append(t, length)
        if reverse:
            t = t[::-1]
        piece = vertex + t[:, None] * direction
        feet.append(piece)
        normals.append(np.repeat(normal[None, :], len(t), axis=0))
        if reverse and sign > 0:
            # Roll around the convex vertex from n1 to n2 (the short way: outside the sector).
            a1, a2 = math.atan2(n1[1], n1[0]), math.atan2(n2[1], n2[0])
            turn = (a2 - a1 + math.pi) % (2 * math.pi) - math.pi
            k = max(int(math.ceil(abs(turn) * radius / step)), 1)
            angles = a1 + turn * np.arange(1, k) / k
            feet.append(np.repeat(vertex[None, :], len(angles), axis=0))
            normals.append(np.column_stack([np.cos(angles), np.sin(angles)]))
    if not feet:
        return np.empty((0, 2)), np.empty((0, 2))
    feet, normals = np.vstack(feet), np.vstack(normals)
    # The vertex pose appears at the end of ray 1 and the start of ray 2: keep one.
    keep = np.ones(len(feet), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(feet, axis=0)) > 1e-12, axis=1) | np.any(
        np.abs(np.diff(normals, axis=0)) > 1e-12, axis=1)
    return feet[keep], normals[keep]


def cutter_path(model, *, sensor, radius=3.0, step=0.1, mode="flank", x_ranges=None, lead=1.0,
                whole=False, points=None, tol=TOL):
    """Place the cutter along the nominal contour (Fig. 7).

    Parameters
    ----------
    model : CurveModel
        The fitted nominal boundary.
    sensor : (2,) array_like
        Sensor position; the tool sits on its side of the contour.
    radius : float, optional
        Cutter radius, mm (3 mm: a 6 mm end mill).
    step : float, optional
        Spacing of the poses along the contour, mm.
    mode : {"flank", "end"}, optional
        See the module docstring.
    x_ranges : sequence of (x_start, x_end), optional
        Where to cut (the burr segments); each is widened by ``lead``. Ignored when ``whole``.
    lead : float, optional
        Lead-in / lead-out margin, mm of x.
    whole : bool, optional
        Cut the whole visible contour.
    points : (N, 2) array, optional
        The profile's valid points: they set the visible extent of the contour (default: the
        model's own ``evaluate()`` range).
    tol : float, optional
        Gouge tolerance, mm.

    Returns
    -------
    ToolPath
        Empty (0 poses) when there is nothing to cut.
    """
    from deburr_lab.burrs import orientation

    if mode not in ("flank", "end"):
        raise ValueError(f"mode must be 'flank' or 'end', got {mode!r}")
    if not (radius > 0 and step > 0 and lead >= 0):
        raise ValueError(f"need radius > 0, step > 0, lead >= 0 (got {radius}, {step}, {lead})")
    if not whole and not x_ranges:
        empty = np.empty((0, 2))
        return ToolPath(np.empty((0, 4)), empty, empty, mode, float(radius), float(step), 0, None)
    sign = orientation(model, sensor)
    if points is None:
        points = np.asarray(model.evaluate(), dtype=float)
    points = np.asarray(points, dtype=float)
    points = _finite_rows(points)
    dense = None
    if _is_corner(model):
        feet, normals = _corner_path(model, sign, points, radius, step)
        extent = (float(points[:, 0].min()), float(points[:, 0].max())) if len(points) else None
    else:
        feet, dense, extent = _contour_feet(model, points, step)
        normals = _oriented_normals(model, feet, sign)
    if not whole and len(feet):
        keep = np.zeros(len(feet), dtype=bool)
        for lo, hi in x_ranges:
            lo, hi = sorted((float(lo), float(hi)))
            keep |= (feet[:, 0] >= lo - lead - 1e-9) & (feet[:, 0] <= hi + lead + 1e-9)
        feet, normals = feet[keep], normals[keep]
    centres = feet + radius * normals
    clipped = 0
    if dense is not None and len(centres):
        clearance = (np.abs(np.asarray(model.residuals(centres), dtype=float))
                     if getattr(model, "name", None) == "line" else _polyline_distance(centres, dense))
        fine = clearance >= radius - tol
        clipped = int((~fine).sum())
        feet, normals, centres = feet[fine], normals[fine], centres[fine]
    tcp = centres if mode == "flank" else feet
    return ToolPath(points=np.column_stack([tcp, normals]), feet=feet, centres=centres, mode=mode,
                    radius=float(radius), step=float(step), clipped=clipped, x_extent=extent)
