"""The numpy cutter placement: the test oracle of :func:`deburr_lab.toolpath.cutter_path`, whose lines and
polynomial graphs run compiled (``toolpath._geometry_kernels.offset_path``). Cutter placement on the
nominal contour (the paper's Section 2.3 step 3, Fig. 7).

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
:func:`deburr_lab.toolpath.gouge_check` verifies the clearance of any path against any set of nominal segments.
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.burrs import orientation
from deburr_lab.toolpath.cutter import _corner_path, offset
from deburr_lab.errors import DataError
from deburr_lab.toolpath.geometry import (
    corner_geometry,
    dense_nominal,
    finite_rows,
    is_corner,
    is_straight,
    perp,
    polyline_distance,
    ray_distance,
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

__all__ = ['cutter_path_reference', 'resample_reference']


def resample_reference(polyline, step):
    """Points every ``step`` of arc length along a polyline (both ends kept): the numpy form of
    ``geometry.resample``."""
    seg = np.hypot(*np.diff(polyline, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return polyline[:1]
    n = max(int(math.floor(s[-1] / step + 1e-9)), 1)
    targets = np.append(np.arange(n + 1) * step, s[-1]) if s[-1] - n * step > 1e-9 else np.arange(n + 1) * step
    return np.column_stack([np.interp(targets, s, polyline[:, 0]), np.interp(targets, s, polyline[:, 1])])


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
    return snap(model, resample_reference(dense, step)), dense, extent

def _oriented_normals(model, feet, sign):
    n = sign * np.asarray(model.normal(feet), dtype=float)
    return n / np.linalg.norm(n, axis=1)[:, None]

def cutter_path_reference(model, *, sensor, radius=DEFAULT_RADIUS, step=DEFAULT_STEP, mode="flank",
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
        empty = np.empty((0, 2))
        return ToolPath(np.empty((0, 4)), empty, empty, mode, float(radius), float(step), 0, None)
    sign = orientation(model, sensor) if sign is None else int(sign)
    if points is None:
        points = np.asarray(model.evaluate(), dtype=float)
    points = np.asarray(points, dtype=float)
    points = finite_rows(points)
    dense = None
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
