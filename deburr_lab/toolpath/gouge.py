"""The gouge check: does any cutter centre come closer than the radius to the nominal contour?"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from deburr_lab.toolpath.geometry import distance_to
from deburr_lab.toolpath.path import TOL, ToolPath

__all__ = ['GougeReport', 'gouge_check']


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
        rows.append(distance_to(model, centres, x_range))
    clearance = np.min(np.vstack(rows), axis=0)
    bad = clearance < radius - tol
    worst = int(np.argmin(clearance))
    return GougeReport(ok=not bad.any(), min_clearance=float(clearance[worst]), worst=worst,
                       n_violations=int(bad.sum()), radius=float(radius), tol=float(tol))
