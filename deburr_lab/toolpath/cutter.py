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

Lines, polynomial graphs and circles are placed by one compiled call with the numpy steps'
arithmetic (``toolpath._geometry_kernels.offset_path``; the numpy placement is the test oracle
``tests/oracles/cutter_reference.py``). The two-line corner is placed exactly: around a convex vertex the centre rolls on a circle of
radius ``r`` about the vertex; in a concave corner it stops where the two offset lines meet, so the
cutter keeps ``r`` from both faces. For other models, centres that come closer than ``r`` to the
contour (concave curvature tighter than the cutter) are removed and counted in ``ToolPath.clipped``.
:func:`deburr_lab.toolpath.gouge_check` verifies the clearance of any path against any set of nominal segments.
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.burrs import orientation
from deburr_lab.errors import DataError
from deburr_lab.toolpath.geometry import (
    corner_geometry,
    dense_nominal,
    finite_rows,
    is_corner,
    is_straight,
    line_or_graph,
    offset_path,
    perp,
    polyline_distance,
    ray_distance,
    resample,
    snap,
)
from deburr_lab.toolpath.path import (
    DEFAULT_LEAD,
    DEFAULT_RADIUS,
    DEFAULT_STEP,
    MODES,
    TOL,
    ToolPath,
)

__all__ = ['cutter_path', 'offset']


def offset(feet, normals, radius, mode):
    """The cutter on contact points (Fig. 7): ``(tcp, centres)`` (K, 2) for ``feet`` and unit
    ``normals`` (K, 2) towards the sensor - the centre ``foot + r n``; the tool point the centre
    (``mode="flank"``) or the contact point itself (``"end"``)."""
    centres = feet + radius * normals
    return (centres if mode == "flank" else feet), centres

def _contour_feet(model, points, step, feet=None):
    """Points on the visible contour every ``step`` mm of arc length, and its dense polyline
    (``feet``: the projections of ``points``, when the caller has them)."""
    feet = np.asarray(model.project(points) if feet is None else feet, dtype=float)
    feet = finite_rows(feet)
    if len(feet) == 0:
        raise DataError(None, "the model does not project the profile points onto a contour")
    extent = (float(feet[:, 0].min()), float(feet[:, 0].max()))
    if extent[1] - extent[0] < 1e-9:
        return feet[:1], feet[:1], extent
    dense = dense_nominal(model, extent, near=feet)
    if dense[0, 0] > dense[-1, 0]:
        dense = dense[::-1]
    return snap(model, resample(dense, step)), dense, extent

def _oriented_normals(model, feet, sign):
    n = sign * np.asarray(model.normal(feet), dtype=float)
    return n / np.linalg.norm(n, axis=1)[:, None]

def _corner_path(model, sign, points, radius, step):
    """Feet, normals and centres of the exact corner placement, ordered ray 1 -> vertex -> ray 2."""
    vertex, d1, d2 = corner_geometry(model)
    rel = np.asarray(points, dtype=float) - vertex
    on1 = ray_distance(points, vertex, d1) <= ray_distance(points, vertex, d2)
    length1 = float(np.max(rel[on1] @ d1)) if on1.any() else 0.0
    length2 = float(np.max(rel[~on1] @ d2)) if (~on1).any() else 0.0
    length1, length2 = max(length1, 0.0), max(length2, 0.0)
    # Outward normals of the rays: away from the sector between them (the model's positive side).
    n1 = perp(d1) if perp(d1) @ d2 < 0 else -perp(d1)
    n2 = perp(d2) if perp(d2) @ d1 < 0 else -perp(d2)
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

def cutter_path(model, *, sensor, radius=DEFAULT_RADIUS, step=DEFAULT_STEP, mode="flank",
                x_ranges=None, lead=DEFAULT_LEAD, whole=False, points=None, tol=TOL, sign=None,
                feet=None):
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
    sign : {+1, -1}, optional
        :func:`deburr_lab.burrs.orientation` of the model and sensor, when the caller has it.
    feet : (N, 2) array, optional
        ``model.project(points)``, when the caller has it (the engine's compiled foot points).

    Returns
    -------
    ToolPath
        Empty (0 poses) when there is nothing to cut.
    """

    if mode not in MODES:
        raise ValueError(f"mode must be 'flank' or 'end', got {mode!r}")
    if not (radius > 0 and step > 0 and lead >= 0):
        raise ValueError(f"need radius > 0, step > 0, lead >= 0 (got {radius}, {step}, {lead})")
    if not whole and not x_ranges:
        return ToolPath.empty(mode, radius, step)
    sign = orientation(model, sensor) if sign is None else int(sign)
    if points is None:
        points = np.asarray(model.evaluate(), dtype=float)
    points = np.asarray(points, dtype=float)
    points = finite_rows(points)
    dense = None
    shape = None if is_corner(model) else line_or_graph(model)
    if shape is not None:
        # a line, a polynomial graph or a circle: the compiled placement (the same steps, in one
        # call)
        f = finite_rows(np.asarray(model.project(points) if feet is None else feet, dtype=float))
        placed = offset_path(shape, f, x_ranges or [], sign=sign, radius=radius, step=step,
                             lead=lead, whole=whole, tol=tol) if len(f) else None
        if placed is not None:
            feet, normals, centres, clipped, extent = placed
            tcp = centres if mode == "flank" else feet
            return ToolPath(points=np.column_stack([tcp, normals]), feet=feet, centres=centres,
                            mode=mode, radius=float(radius), step=float(step), clipped=clipped,
                            x_extent=extent)
    if is_corner(model):
        feet, normals = _corner_path(model, sign, points, radius, step)
        extent = (float(points[:, 0].min()), float(points[:, 0].max())) if len(points) else None
    else:
        feet, dense, extent = _contour_feet(model, points, step,
                                            None if feet is None else finite_rows(feet))
        normals = _oriented_normals(model, feet, sign)
    if not whole and len(feet):
        keep = np.zeros(len(feet), dtype=bool)
        for lo, hi in x_ranges:
            lo, hi = sorted((float(lo), float(hi)))
            keep |= (feet[:, 0] >= lo - lead - 1e-9) & (feet[:, 0] <= hi + lead + 1e-9)
        feet, normals = feet[keep], normals[keep]
    tcp, centres = offset(feet, normals, radius, mode)
    clipped = 0
    if dense is not None and len(centres):
        clearance = (np.abs(np.asarray(model.residuals(centres), dtype=float))
                     if is_straight(model) else polyline_distance(centres, dense))
        fine = clearance >= radius - tol
        clipped = int((~fine).sum())
        feet, normals, centres, tcp = feet[fine], normals[fine], centres[fine], tcp[fine]
    return ToolPath(points=np.column_stack([tcp, normals]), feet=feet, centres=centres, mode=mode,
                    radius=float(radius), step=float(step), clipped=clipped, x_extent=extent)
