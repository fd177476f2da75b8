"""The robot tool path of an inspection (issue 15 req. 1, 3, 5): ``DIR/toolpath.csv`` and its checks.

From :func:`deburr_lab.inspect.inspect`'s 3D burrs to a checked robot path:

1. :func:`burr_spans` - each 3D burr becomes a :class:`~deburr_lab.robot.path.BurrSpan`: its
   points' feet on the reference (``point - signed distance * normal``) are ordered along the
   burr by geodesic distance over the burr's own neighbour graph (a burr along a curved edge is
   followed round it), binned, and each bin gives a contact on the reference (the feet's centroid
   lifted to the highest foot along the normal, so that on a convex edge the contact is the edge
   and not a point inside the part), the mean reference normal, the local edge direction, the
   burr height (95th percentile) and its cross-section area (volume per mm). A burr whose normals
   span two faces of a convex edge rolls the cutter over it (``roll_deg``); a compact burr (a
   gate, a riser) is covered by a bow-shaped loop of the end face (:func:`~deburr_lab.robot.
   modifiers.bow_over`). ``burr_id`` is ``burrs.csv``'s; ``edge`` (for the ordering along the
   part's edges) is the burr's reference patch.
2. :func:`plan_toolpath` - :func:`~deburr_lab.robot.build.build_toolpath` (placement, spacing,
   smoothing, leads, passes, feed, ordering, links lifted clear of the part; rolled edge burrs as
   one span per roll orientation), then the check of
   the cutter, shank and holder against the part (:func:`~deburr_lab.robot.collision.check_path`:
   the reference mesh; a golden scan, or a mesh that is not closed, as the solid under its
   surface seen from the sensor, :func:`heightfield_solid`). Where the cutter gouges, line burrs
   lose those contacts (per roll orientation) and gouging bow loops are dropped; the path is
   rebuilt and checked again (twice at most). Then the coverage of the measured burr
   (:func:`~deburr_lab.robot.removal.removal_from_points`: the scan's burr points as dexels) and,
   when a burred mesh is given (simulated parts), the removal of its burr volume
   (:func:`~deburr_lab.robot.removal.simulate_removal`).
3. :func:`toolpath_files` - ``toolpath.csv`` (:meth:`~deburr_lab.robot.path.RobotPath.to_csv`'s
   bytes), ``toolpath.json`` (the numbers), the 3D view ``toolpath_3d.png``, the before/after
   figures, the 3D scene as an interactive page ``toolpath_scene.html`` and as ``.vtp`` files,
   and
   :func:`report_section`, the part of ``report.html`` that shows them.

The laser-to-spindle lead of Fig. 10 is the sweep's (``deburr_lab.sweep``'s ``cut_step``): an
inspection has the whole scan before it plans, so the path carries no lead.
"""
from __future__ import annotations

import html
import io
import json
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from deburr_lab.errors import DataError
from deburr_lab.robot.build import PathOptions, build_toolpath
from deburr_lab.robot.collision import GOUGE_TOL, check_path, distance_function
from deburr_lab.robot.modifiers import bow_over, roll_normals
from deburr_lab.robot.path import COLUMNS, BurrSpan
from deburr_lab.robot.removal import plot_removal, removal_from_points, simulate_removal
from deburr_lab.robot.tool import Cutter

__all__ = ["ToolpathResult", "burr_spans", "plan_toolpath", "heightfield_solid", "part_solid",
           "toolpath_files", "report_section", "point_areas", "EDGE_ROLL_MIN_DEG"]

#: A burr whose reference normals turn by more than twice this about its direction lies on an
#: edge between two faces: the cutter rolls over it. 10 degrees: a casting's draft (1-3 deg) or
#: a gently curved face is no edge; a chamfer (45 deg) or a square edge (90) are.
EDGE_ROLL_MIN_DEG = 10.0
# A burr no longer than this many cutter radii (or shorter than 3x its width) is a patch - a gate,
# a riser, a blob - and is covered by a bow loop of the end face rather than followed as a line.
_AREA_LENGTH_RADII = 2.0
_AREA_ASPECT = 3.0
# Bins along a line burr: this many scan pitches long, at least _BIN_MM (a bin must hold a point
# of every profile that crosses it).
_BIN_PITCHES = 2.0
_BIN_MM = 0.5
# A slice centroid this far (mm, or 4 bin widths) from every burr point means the burr's
# parametrisation folded back on itself (a closed loop).
_FOLD_MM = 2.0
# Rounds of trimming gouging contacts off line burrs (and dropping gouging bow loops), each
# followed by a new path and check: the second catches what the first round's new links and
# leads touch.
_TRIM_ROUNDS = 2
# A path row belongs to the roll orientation whose normal is within ~8 deg of its own (the roll
# passes of a square edge are 45 deg apart; the axis smoothing turns normals by less).
_SAME_NORMAL_COS = 0.99
# Largest number of cells of a golden scan's height field (memory and ray-casting time).
_MAX_FIELD_CELLS = 400_000


def point_areas(result):
    """(K,) surface area each scan point stands for, mm^2: its cell in the scan plane over the
    cosine of the reference surface's tilt to the sensor (as ``inspect`` measures burrs)."""
    R = np.asarray(result.registration.transform, float)[:3, :3]
    nz = np.abs(np.asarray(result.normal, float) @ R[:, 2])
    return result.scan.pitch_area / np.maximum(nz, 0.2)


def _double_sweep(points, radius):
    """Position of each point along the burr: graph distance from one end of its longest path
    (two sweeps of Dijkstra over the radius graph, the usual double sweep for a tree's diameter);
    pieces the graph does not join follow each other along the burr's main axis."""
    n = len(points)
    c = points - points.mean(0)
    u = c @ np.linalg.svd(c, full_matrices=False)[2][0] if n >= 2 else np.zeros(n)
    if n < 3:
        return u - u.min()
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    w = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
    g = coo_matrix((w, (pairs[:, 0], pairs[:, 1])), shape=(n, n)).tocsr()
    _, comp = connected_components(g, directed=False)
    pos = np.empty(n)
    order = sorted(np.unique(comp), key=lambda k: float(np.mean(u[comp == k])))
    offset = 0.0
    for k in order:
        idx = np.flatnonzero(comp == k)
        sub = g[idx][:, idx]
        d0 = dijkstra(sub, directed=False, indices=int(np.argmin(u[idx])))
        end = int(np.argmax(np.where(np.isfinite(d0), d0, -1.0)))
        d1 = dijkstra(sub, directed=False, indices=end)
        far = int(np.argmax(np.where(np.isfinite(d1), d1, -1.0)))
        d2 = np.nan_to_num(dijkstra(sub, directed=False, indices=far), nan=0.0, posinf=0.0)
        # run the same way as the main axis (repeatable whatever the first pick)
        if len(idx) > 2 and np.ptp(u[idx]) > 0 and np.ptp(d2) > 0 \
                and np.corrcoef(d2, u[idx])[0, 1] < 0:
            d2 = d2.max() - d2
        pos[idx] = offset + d2
        offset = float(pos[idx].max()) + radius
    return pos


def _folded(points, s, width, tree):
    """A closed loop parametrised from one point comes back on itself: the centroid of a slice
    holds points of both branches and lies between them, off the burr."""
    bins = np.floor((s - s.min()) / width).astype(np.int64)
    _, inv = np.unique(bins, return_inverse=True)
    cnt = np.bincount(inv).astype(float)
    cen = np.stack([np.bincount(inv, points[:, d]) for d in range(3)], 1) / cnt[:, None]
    d, _ = tree.query(cen, k=1)
    return float(d.max()) > max(_FOLD_MM, 4.0 * width)


def _order_along(points, radius, width):
    """Position of each point along its burr (mm); a burr round a closed loop (an edge all round
    a boss) is cut open beside one of its points first."""
    s = _double_sweep(points, radius)
    tree = cKDTree(points)
    if len(points) < 10 or not _folded(points, s, width, tree):
        return s
    cut = s - s.min() < 2.0 * width
    keep = ~cut
    s_keep = _double_sweep(points[keep], radius)
    out = np.empty(len(points))
    out[keep] = s_keep
    _, j = cKDTree(points[keep]).query(points[cut], k=1)
    out[cut] = s_keep[j]
    return out


def _rotate(v, axis, angle):
    """Rows of ``v`` turned about unit ``axis`` rows by ``angle`` (radians), Rodrigues."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * c + np.cross(axis, v) * s + axis * np.sum(axis * v, axis=1, keepdims=True) * (1 - c)


def _edge_bisectors(reference, contact, normal, direction, reach=1.0, n_probe=13):
    """Per contact: the bisector of the faces meeting there and half their angle (deg).

    Points on a fan ``reach`` mm out from the contact in its section plane (on the sensor side)
    are looked up on the reference: on a flat face all land on it (one normal, angle 0); over
    a convex edge they land on both faces, whose normals turn about the edge direction. A
    concave edge (its faces lean towards each other) gets angle 0: rolling there would gouge.
    """
    m = len(contact)
    side = np.cross(direction, normal)
    theta = np.linspace(0.0, np.pi, n_probe)
    probe = (contact[:, None, :] + reach * (np.cos(theta)[None, :, None] * side[:, None, :]
                                            + np.sin(theta)[None, :, None] * normal[:, None, :]))
    c = reference.closest(probe.reshape(-1, 3))
    n = c.normal.reshape(m, n_probe, 3)
    foot = c.foot.reshape(m, n_probe, 3)
    ok = np.isfinite(n).all(axis=2) & (np.linalg.norm(n, axis=2) > 0.5)
    alpha = np.arctan2(np.einsum("mpk,mk->mp", n, side), np.einsum("mpk,mk->mp", n, normal))
    across = np.einsum("mpk,mk->mp", foot - contact[:, None, :], side)
    alpha = np.where(ok, alpha, np.nan)
    lo, hi = np.nanmin(alpha, axis=1), np.nanmax(alpha, axis=1)
    lo, hi = np.nan_to_num(lo), np.nan_to_num(hi)
    roll = 0.5 * np.degrees(hi - lo)
    # convex: the face whose normal leans to +side lies on the +side of the contact
    k_lo = np.nanargmin(np.where(ok, alpha, np.inf), axis=1)
    k_hi = np.nanargmax(np.where(ok, alpha, -np.inf), axis=1)
    rows = np.arange(m)
    convex = across[rows, k_hi] - across[rows, k_lo] > 0
    roll = np.where(convex, roll, 0.0)
    bisector = _rotate(normal, direction, 0.5 * (lo + hi))
    return bisector, roll


def _lifted(foot, centroid, normal, inv, m):
    """Bin centroids lifted along their normals to the highest feet (90th percentile): on a
    convex edge that is the edge line, on a face the face itself."""
    up = np.sum((foot - centroid[inv]) * normal[inv], axis=1)
    lift = np.zeros(m)
    for k in range(m):
        u = up[inv == k]
        lift[k] = float(np.percentile(u, 90.0)) if len(u) >= 10 else float(u.max())
    return centroid + np.maximum(lift, 0.0)[:, None] * normal


def _line_span(foot, top, normal, dev, area, burr_id, edge, pitch, step_hint, s, reference):
    """A line burr's span (see the module docstring) from its points' positions ``s`` along it,
    or None when it collapses to one bin."""
    width = max(_BIN_PITCHES * pitch, _BIN_MM, step_hint)
    bins = np.floor((s - s.min()) / width).astype(np.int64)
    used, inv = np.unique(bins, return_inverse=True)
    m = len(used)
    cnt = np.bincount(inv, minlength=m).astype(float)
    centroid = np.stack([np.bincount(inv, foot[:, d], m) for d in range(3)], 1) / cnt[:, None]
    nbar = np.stack([np.bincount(inv, normal[:, d], m) for d in range(3)], 1)
    nbar /= np.maximum(np.linalg.norm(nbar, axis=1, keepdims=True), 1e-12)
    if m >= 2:
        direction = np.gradient(centroid, axis=0)
    else:
        c = foot - foot.mean(0)
        direction = np.linalg.svd(c, full_matrices=False)[2][:1]
    direction = direction - np.sum(direction * nbar, axis=1, keepdims=True) * nbar
    bad = np.linalg.norm(direction, axis=1) < 1e-9
    if bad.any():
        good = np.flatnonzero(~bad)
        if not len(good):
            return None
        direction[bad] = direction[good[np.argmin(np.abs(good[:, None] - np.flatnonzero(bad)),
                                                  axis=0)]]
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    contact = _lifted(foot, centroid, nbar, inv, m)
    bisector, roll = _edge_bisectors(reference, contact, nbar, direction)
    edge_bins = roll > EDGE_ROLL_MIN_DEG
    roll_deg = 0.0
    if edge_bins.mean() >= 0.5:
        # an edge burr: every contact on the bisector, the cutter rolling face to face
        nbar = np.where(edge_bins[:, None], bisector, nbar)
        roll_deg = float(min(np.median(roll[edge_bins]), 89.0))
        contact = _lifted(foot, centroid, nbar, inv, m)
    height = np.zeros(m)
    for k in range(m):
        h = dev[inv == k]
        height[k] = float(np.percentile(h, 95.0)) if len(h) >= 20 else float(h.max())
    volume = np.bincount(inv, area * np.maximum(dev, 0.0), m)
    cross = volume / width
    return BurrSpan(contact, nbar, direction, np.maximum(height, 0.0), cross, burr_id=burr_id,
                    kind="line", edge=edge, roll_deg=roll_deg)


def burr_spans(result, cutter=None, step=None):
    """The burrs of an inspection as :class:`~deburr_lab.robot.path.BurrSpan` s (reference frame).

    Parameters
    ----------
    result : InspectResult
    cutter : Cutter, optional
        Its radius decides which burrs are patches (bow loops).
    step : float, optional
        Contact spacing the path will use (the bins are never shorter), mm.

    Returns
    -------
    list of BurrSpan
        One per burr of ``burrs.csv``, in its order, ``burr_id`` the same.
    """
    cutter = cutter or Cutter()
    step = PathOptions().step if step is None else float(step)
    top = result.points_ref()
    normal = np.asarray(result.normal, float)
    # the feet on the reference (beyond an edge a point's foot is the edge, not p - signed n)
    foot = np.full_like(top, np.nan)
    burr = result.burr_id >= 0
    if burr.any():
        foot[burr] = result.reference.closest(top[burr]).foot
    dev = np.asarray(result.deviation, float)
    area = point_areas(result)
    pitch = float(result.scan.pitch)
    spans = []
    for b in result.burrs:
        bid = int(b["burr_id"])
        idx = np.flatnonzero(result.burr_id == bid)
        if not len(idx):
            continue
        f, n, d = foot[idx], normal[idx], np.nan_to_num(dev[idx], nan=0.0)
        edge = int(b["region"])
        # patch or line: the burr's length along itself against its mean width (footprint / length)
        width_bin = max(_BIN_PITCHES * pitch, _BIN_MM, step)
        s = _order_along(top[idx], max(2.5 * pitch, 1e-3), width_bin) if len(idx) >= 2 \
            else np.zeros(1)
        length = float(np.ptp(s))
        mean_width = float(area[idx].sum()) / max(length, 1e-9)
        compact = length <= _AREA_LENGTH_RADII * cutter.radius or length < _AREA_ASPECT * mean_width
        span = None
        if not compact:
            span = _line_span(f, top[idx], n, d, area[idx], bid, edge, pitch, step, s,
                              result.reference)
        if span is None:
            span = _area_span(f, n, d, bid, edge, cutter.radius)
        spans.append(span)
    return spans


def _area_span(foot, normal, dev, burr_id, edge, radius):
    """A patch burr (gate, riser) as a bow loop of the end face, on the plane of its highest feet."""
    nbar = normal.mean(axis=0)
    nbar /= np.linalg.norm(nbar)
    up = (foot - foot.mean(0)) @ nbar
    lifted = foot + (up.max() - up)[:, None] * nbar
    h = float(np.percentile(dev, 95.0)) if len(dev) >= 20 else float(dev.max())
    return bow_over(lifted, nbar, max(h, 0.0), radius, burr_id=burr_id, edge=edge)


def heightfield_solid(points, cell=None, floor=5.0, max_cells=_MAX_FIELD_CELLS):
    """The solid under a surface seen from +z (a golden scan): a closed triangle mesh.

    The points are binned on an (x, y) grid of ``cell`` mm (highest point per cell); cells
    inside the scanned outline without a point (shadows) take their nearest filled cell's
    height; outside the outline the field drops to ``floor`` mm below the lowest point (no
    material there). The top grid, four walls and a bottom make a watertight mesh, so that a
    cutter, shank or holder below the surface is inside the part (the collision check needs
    inside and outside).

    Parameters
    ----------
    points : (K, 3) float
    cell : float, optional
        mm (default: the points' median spacing, coarsened to at most ``max_cells`` cells).

    Returns
    -------
    trimesh.Trimesh
    """
    import trimesh
    from scipy import ndimage

    p = np.asarray(points, float)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) < 10:
        raise DataError(None, "too few reference points to mesh the golden scan")
    lo, hi = p.min(0), p.max(0)
    if cell is None:
        d, _ = cKDTree(p[:: max(len(p) // 5000, 1)]).query(p[:: max(len(p) // 5000, 1)], k=2)
        cell = float(np.median(d[:, 1])) if len(d) else 1.0
    area = float((hi[0] - lo[0]) * (hi[1] - lo[1]))
    cell = max(float(cell), math.sqrt(area / max_cells), 1e-3)
    nx = int(math.ceil((hi[0] - lo[0]) / cell)) + 3
    ny = int(math.ceil((hi[1] - lo[1]) / cell)) + 3
    ix = np.floor((p[:, 0] - lo[0]) / cell).astype(np.int64) + 1
    iy = np.floor((p[:, 1] - lo[1]) / cell).astype(np.int64) + 1
    z = np.full((ny, nx), -np.inf)
    np.maximum.at(z, (iy, ix), p[:, 2])
    have = np.isfinite(z)
    inside = ndimage.binary_fill_holes(ndimage.binary_closing(have, iterations=2)) | have
    inside[[0, -1], :] = False
    inside[:, [0, -1]] = False
    _, (jy, jx) = ndimage.distance_transform_edt(~have, return_indices=True)
    bottom = float(lo[2]) - float(floor)
    field = np.where(inside, z[jy, jx], bottom)
    gx = lo[0] + (np.arange(nx) - 0.5) * cell
    gy = lo[1] + (np.arange(ny) - 0.5) * cell
    X, Y = np.meshgrid(gx, gy)
    top = np.column_stack([X.ravel(), Y.ravel(), field.ravel()])
    base = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, bottom - 1.0)])
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    quads = np.column_stack([a.ravel(), b.ravel(), c.ravel(), d.ravel()])
    tri_top = np.vstack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    off = nx * ny
    tri_bot = np.vstack([quads[:, [0, 2, 1]], quads[:, [0, 3, 2]]]) + off
    ring = np.concatenate([idx[0, :], idx[1:, -1], idx[-1, -2::-1], idx[-2:0:-1, 0]])
    r0, r1 = ring, np.roll(ring, -1)
    walls = np.vstack([np.column_stack([r0, r0 + off, r1]), np.column_stack([r1, r0 + off, r1 + off])])
    mesh = trimesh.Trimesh(np.vstack([top, base]), np.vstack([tri_top, tri_bot, walls]),
                           process=True)
    trimesh.repair.fix_normals(mesh)
    mesh.metadata["source"] = "height field of the golden scan"
    mesh.metadata["cell_mm"] = cell
    return mesh


def part_solid(reference):
    """``(mesh, how)``: the solid the path is checked against - the reference mesh when it is
    closed, else (a golden scan, an open mesh) the height field under its sensor-side surface."""
    mesh = getattr(reference, "mesh", None)
    if mesh is not None and mesh.is_watertight:
        return mesh, "reference mesh"
    if mesh is not None:
        pts, _ = reference.view_points(0.25)
        return heightfield_solid(pts, cell=0.25), "height field of the (open) reference mesh"
    return heightfield_solid(reference.points, cell=getattr(reference, "pitch", None)), \
        "height field of the golden scan"


@dataclass(frozen=True, repr=False)
class ToolpathResult:
    """An inspection's tool path and its checks.

    Attributes
    ----------
    spans : list of BurrSpan
    path : RobotPath or None
        None when there is no burr.
    collision : CollisionReport or None
    coverage : RemovalReport or None
        The measured burr (the scan's burr points as dexels) cut by the path.
    removal : RemovalReport or None
        The burred mesh's burr volume cut by the path (simulated parts).
    solid : trimesh.Trimesh or None
        What the path was checked against; ``solid_kind`` says which.
    cutter : Cutter
    options : PathOptions
    gouge_tol : float
    n_burrs : int
        Burrs of the inspection.
    seconds : dict
        CPU seconds per stage (not written to any file).
    skipped : list of int
        Burrs left out because cutting them entered the part beyond ``gouge_tol``: bow loops
        that gouged, and line burrs whose every contact was trimmed (the path was rebuilt and
        checked again without them).
    """

    spans: list
    path: object
    collision: object
    coverage: object
    removal: object
    solid: object
    solid_kind: str
    cutter: Cutter
    options: PathOptions
    gouge_tol: float
    n_burrs: int
    seconds: dict = field(default_factory=dict)
    skipped: list = field(default_factory=list)

    def summary(self):
        """JSON-able numbers of the path and its checks (rounded: byte-stable)."""
        def r(v, k=6):
            return None if v is None or not math.isfinite(float(v)) else round(float(v), k)

        out = {"n_burrs": self.n_burrs, "n_spans": len(self.spans),
               "placement": self.cutter.placement, "tool_radius_mm": self.cutter.radius,
               "gouge_tol_mm": self.gouge_tol, "options": self.options.to_dict()}
        if self.path is None:
            out.update({"rows": 0, "burrs_skipped_gouge": list(self.skipped)})
            return out
        p = self.path
        cut_burrs = np.unique(p.burr_id[p.is_cut])
        out.update({"rows": len(p), "cut_rows": p.n_cut, "path_mm": r(p.s[-1], 3),
                    "kinds": {k: int(np.sum(p.kind == k)) for k in ("approach", "lead_in", "cut",
                                                                  "lead_out", "retract", "link")},
                    "burrs_cut": int(len(cut_burrs)),
                    "burrs_without_cut": sorted(set(int(s.burr_id) for s in self.spans)
                                                - set(cut_burrs.tolist())),
                    "burrs_skipped_gouge": list(self.skipped),
                    "checked_against": self.solid_kind})
        c = self.collision
        if c is not None:
            out["gouge"] = {"ok": bool(c.ok), "max_penetration_mm": r(c.max_penetration),
                            "worst_row": int(c.worst_row), "gouge_rows": int(len(c.gouge_rows)),
                            "holder_clear": bool(c.holder_clear),
                            "holder_rows": int(len(c.holder_rows)),
                            "max_holder_penetration_mm": r(c.holder_penetration.max(initial=0.0)),
                            "deep_rows": int(len(c.deep_rows)), "poses": int(c.n_poses)}
        for key, rep in (("coverage", self.coverage), ("removal", self.removal)):
            if rep is not None:
                out[key] = {"before_mm3": r(rep.before_mm3), "removed_mm3": r(rep.removed_mm3),
                            "left_mm3": r(rep.left_mm3), "removed_pct": r(rep.removed_pct, 4),
                            "max_left_mm": r(rep.max_left_mm)}
        return out

    def csv_bytes(self):
        """``toolpath.csv``: the path's rows, or the header alone when there is no burr."""
        if self.path is None:
            return (",".join(COLUMNS) + "\n").encode("ascii")
        return (",".join(COLUMNS) + "\n" + "\n".join(self.path.table()) + "\n").encode("ascii")

    def __repr__(self):
        s = self.summary()
        g = s.get("gouge", {})
        cov = s.get("coverage", {})
        return (f"ToolpathResult({s['n_burrs']} burrs, {s['rows']} rows, placement "
                f"{s['placement']}, max penetration {g.get('max_penetration_mm')} mm, holder rows "
                f"{g.get('holder_rows')}, coverage {cov.get('removed_pct')} %)")


def plan_toolpath(result, cutter=None, options=None, gouge_tol=GOUGE_TOL, check=True,
                  burred=None, nominal=None, removal_pitch=0.05):
    """The robot path over every burr of an inspection, checked against the part.

    Parameters
    ----------
    result : InspectResult
    cutter : Cutter, optional
        Default ``Cutter()`` (flank placement, 6 mm end mill).
    options : PathOptions, optional
    gouge_tol : float
        mm (``--gouge-tol``).
    check : bool
        Run the gouge/holder check and the coverage (False: the path only).
    burred, nominal : trimesh.Trimesh, optional
        The burred part and its nominal (reference frame; ``nominal`` defaults to the
        reference mesh): adds the simulated removal of the burr volume.
    removal_pitch : float
        Dexel spacing of that removal, mm.

    Returns
    -------
    ToolpathResult
    """
    cutter = cutter or Cutter()
    opts = options or PathOptions()
    seconds = {}
    t0 = time.process_time()
    spans = burr_spans(result, cutter, opts.step)
    seconds["spans"] = time.process_time() - t0
    if not spans:
        return ToolpathResult(spans, None, None, None, None, None, "", cutter, opts,
                              float(gouge_tol), len(result.burrs), seconds)
    t0 = time.process_time()
    solid, how = part_solid(result.reference)
    seconds["solid"] = time.process_time() - t0
    t0 = time.process_time()
    if check:
        spans = _unrolled(spans, opts)
    path = build_toolpath(spans, cutter, opts, avoid=distance_function(solid))
    seconds["path"] = time.process_time() - t0
    collision = coverage = removal = None
    skipped = []
    if check:
        t0 = time.process_time()
        collision = check_path(path, solid, cutter, gouge_tol=gouge_tol)
        for _ in range(_TRIM_ROUNDS):
            skipped_now = _gouging_burrs(path, collision, spans)
            trimmed = _trim_gouging(spans, path, collision, cutter, opts)
            if not skipped_now and trimmed is None:
                break
            # a patch the end face cannot reach without cutting the part (a bow loop in a
            # corner narrower than the tool) is left for a smaller tool, and listed; a line
            # burr loses the contacts where the cutter would gouge (the ends of an edge that
            # runs into the next feature) and keeps the rest
            before = {sp.burr_id for sp in spans}
            skipped += skipped_now
            spans = [sp for sp in (trimmed if trimmed is not None else spans)
                     if sp.burr_id not in set(skipped)]
            # a line burr trimmed away whole is left out too
            skipped += sorted(before - {sp.burr_id for sp in spans} - set(skipped))
            if not spans:
                return ToolpathResult([], None, None, None, None, solid, how, cutter, opts,
                                      float(gouge_tol), len(result.burrs), seconds,
                                      sorted(skipped))
            path = build_toolpath(spans, cutter, opts, avoid=distance_function(solid))
            collision = check_path(path, solid, cutter, gouge_tol=gouge_tol)
        skipped = sorted(skipped)
        seconds["collision"] = time.process_time() - t0
        t0 = time.process_time()
        coverage = _coverage(result, path, cutter)
        seconds["coverage"] = time.process_time() - t0
        if burred is not None:
            t0 = time.process_time()
            nom = nominal if nominal is not None else getattr(result.reference, "mesh", solid)
            removal = simulate_removal(burred, nom, path, cutter, pitch=removal_pitch)
            seconds["removal"] = time.process_time() - t0
    return ToolpathResult(spans, path, collision, coverage, removal, solid, how, cutter, opts,
                          float(gouge_tol), len(result.burrs), seconds, skipped)


def _unrolled(spans, opts):
    """Rolled edge spans as one span per roll orientation (what ``build_toolpath`` makes of them
    anyway), so that trimming a gouging orientation keeps the others."""
    out = []
    for sp in spans:
        if sp.roll_deg <= 0:
            out.append(sp)
            continue
        normals = roll_normals(sp.normal, sp.direction, sp.roll_deg, opts.roll_passes)
        out += [BurrSpan(sp.contact, n, sp.direction, sp.height, sp.area / len(normals),
                         sp.burr_id, sp.kind, sp.edge, 0.0, sp.placement) for n in normals]
    return out


def _trim_gouging(spans, path, collision, cutter, opts):
    """Line spans without the contacts whose cut rows gouge; None when no cut row of a line
    span gouges.

    A gouging cut row's contact is recovered from its TCP (end: the TCP less its pass offset;
    flank/across: ``TCP - r n' + flank_shift a``); span contacts within one contact spacing plus
    ``max_depth`` of one are dropped, and what is left splits into runs of >= 3 contacts (the
    same ``burr_id``).
    """
    pen = np.asarray(collision.penetration)
    bad = (pen > collision.gouge_tol) & np.asarray(path.is_cut)
    line = {sp.burr_id for sp in spans if sp.kind == "line"}
    bad &= np.isin(np.asarray(path.burr_id), list(line))
    if not bad.any():
        return None
    tcp, axis = np.asarray(path.position)[bad], np.asarray(path.axis)[bad]
    n = np.asarray(path.normal)[bad]
    if cutter.placement == "end":
        contact = tcp
    else:
        placed = n - np.sum(n * axis, axis=1, keepdims=True) * axis
        placed /= np.maximum(np.linalg.norm(placed, axis=1, keepdims=True), 1e-12)
        contact = tcp - cutter.radius * placed + cutter.flank_shift * axis
    ids = np.asarray(path.burr_id)[bad]
    reach = float(opts.max_depth or 1.0)
    out = []
    for sp in spans:
        mine = ids == sp.burr_id
        if sp.kind != "line" or not mine.any():
            out.append(sp)
            continue
        gap = np.linalg.norm(np.diff(sp.contact, axis=0), axis=1)
        spacing = float(np.median(gap)) if len(gap) else 0.0
        # this span's rows only: a burr's roll orientations share its contacts
        _, j = cKDTree(sp.contact).query(contact[mine], k=1)
        own = np.sum(n[mine] * sp.normal[j], axis=1) > _SAME_NORMAL_COS
        if not own.any():
            out.append(sp)
            continue
        d, _ = cKDTree(contact[mine][own]).query(sp.contact, k=1)
        keep = d > spacing + reach
        edges = np.diff(np.concatenate([[0], keep.astype(np.int8), [0]]))
        for i0, i1 in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            if i1 - i0 >= 3:
                sl = slice(i0, i1)
                out.append(BurrSpan(sp.contact[sl], sp.normal[sl], sp.direction[sl],
                                    sp.height[sl], sp.area[sl], sp.burr_id, sp.kind, sp.edge,
                                    sp.roll_deg, sp.placement))
    return out


def _gouging_burrs(path, collision, spans):
    """Ids of the bow-loop (``kind="area"``) burrs whose own rows (approach to retract) enter
    the part beyond the tolerance."""
    bad = np.asarray(collision.penetration) > collision.gouge_tol
    ids = set(np.unique(np.asarray(path.burr_id)[bad]).tolist())
    return sorted(int(sp.burr_id) for sp in spans if sp.kind == "area" and sp.burr_id in ids)


def _coverage(result, path, cutter):
    """The scan's burr points as dexels (top, thickness = deviation, along -normal) cut by the path."""
    burr = result.burr & np.isfinite(result.deviation) & (result.deviation > 0)
    if not burr.any():
        return None
    top = result.points_ref()[burr]
    return removal_from_points(top, result.deviation[burr], -np.asarray(result.normal)[burr],
                               path, cutter, cell_area=point_areas(result)[burr],
                               burr_id=result.burr_id[burr])


def _burr_view(result):
    b = result.burr
    return result.points_ref()[b], np.asarray(result.deviation)[b]


def _scene(tp, result, window_size=(1100, 760)):
    from deburr_lab.viz.pathview import path_plotter

    pts, h = _burr_view(result)
    return path_plotter(tp.solid, tp.path, pts, h, window_size=window_size,
                        title=f"tool path ({tp.cutter.placement} placement) over the part, "
                              f"burrs by height")


def toolpath_files(tp, result, figures=True, scene=True):
    """``{name: bytes}`` of the tool path's files in the inspection folder.

    ``toolpath.csv`` always (header only without burrs) and ``toolpath.json``; with
    ``figures``: ``toolpath_3d.png`` (pyvista, off screen), ``toolpath_coverage.png`` and, with
    a burred mesh, ``toolpath_removal.png`` (before/after); with ``scene``: the same 3D view as
    an interactive page, ``toolpath_scene.html`` (vtk.js, offline, byte-stable:
    :func:`deburr_lab.viz.scenehtml.scene_html`), and ``toolpath_scene_part.vtp``,
    ``_burrs.vtp``, ``_path.vtp`` (ParaView).
    """
    files = {"toolpath.csv": tp.csv_bytes(),
             "toolpath.json": (json.dumps(tp.summary(), indent=1, allow_nan=False) + "\n")
             .encode("ascii")}
    if tp.path is None or not (figures or scene):
        return files
    from deburr_lab.viz.images import png_bytes
    from deburr_lab.viz.scenehtml import available as scene_available
    from deburr_lab.viz.scenehtml import scene_html
    from deburr_lab.viz.style import house_style

    plotter = _scene(tp, result)
    try:
        if figures:
            files["toolpath_3d.png"] = png_bytes(plotter.screenshot(return_img=True))
        if scene and scene_available():
            files["toolpath_scene.html"] = scene_html(
                plotter, title="deburr-lab: tool path over the part")
    finally:
        plotter.close()
    if figures:
        with house_style():
            for name, rep, title in (("toolpath_coverage.png", tp.coverage,
                                      "the scan's burr points cut by the path"),
                                     ("toolpath_removal.png", tp.removal,
                                      "the burred part's burr volume cut by the path")):
                if rep is not None:
                    files[name] = _fig_bytes(plot_removal(rep, title=title))
    if scene:
        files.update(_scene_files(tp, result))
    return files


def _fig_bytes(fig):
    import matplotlib.pyplot as plt

    from deburr_lab.viz.style import SCREEN_DPI

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=SCREEN_DPI, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _scene_files(tp, result):
    """The 3D scene as ``.vtp`` files (part, burr points with their heights, path with kinds)."""
    from deburr_lab.viz.pathview import path_polydata
    from deburr_lab.viz.render3d import pyvista, to_pyvista

    pv = pyvista()
    pts, h = _burr_view(result)
    cloud = pv.PolyData(pts)
    cloud.point_data["burr_height_mm"] = h
    out = {}
    for name, poly in (("toolpath_scene_part.vtp", to_pyvista(tp.solid)),
                       ("toolpath_scene_burrs.vtp", cloud),
                       ("toolpath_scene_path.vtp", path_polydata(tp.path))):
        out[name] = _vtp_bytes(poly)
    return out


def _vtp_bytes(poly):
    import os
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        f = os.path.join(d, "x.vtp")
        poly.save(f, binary=True)
        with open(f, "rb") as fh:
            return fh.read()


def report_section(tp, names=()):
    """The tool-path part of ``report.html``: the numbers, the figures, the files."""
    s = tp.summary()
    if tp.path is None:
        why = (f"every burr would gouge the part ({s['burrs_skipped_gouge']})"
               if s.get("burrs_skipped_gouge") else "no burr")
        return (f"<h2>Tool path</h2><p>Nothing to cut: {html.escape(why)} "
                "(<code>toolpath.csv</code> has its header only).</p>")
    rows = [("rows / cut rows", f"{s['rows']} / {s['cut_rows']}"),
            ("path length", f"{s['path_mm']:.1f} mm"),
            ("burrs with a cut", f"{s['burrs_cut']} of {s['n_burrs']}"
             + (f" (none for {s['burrs_without_cut']})" if s["burrs_without_cut"] else "")),
            ("burrs left out (every cut of them would gouge the part)",
             f"{len(s['burrs_skipped_gouge'])}: {s['burrs_skipped_gouge']}"
             if s["burrs_skipped_gouge"] else "none"),
            ("placement, cutter radius", f"{s['placement']}, {s['tool_radius_mm']:g} mm"),
            ("checked against", s["checked_against"])]
    g = s.get("gouge")
    if g:
        verdict = "ok" if g["ok"] else "GOUGE"
        rows += [("largest penetration of the part",
                  f"{g['max_penetration_mm'] * 1000:.2f} µm at row {g['worst_row']} "
                  f"(tolerance {tp.gouge_tol * 1000:g} µm: {verdict}; {g['gouge_rows']} rows beyond)"),
                 ("shank/holder collisions",
                  "none" if g["holder_clear"] else
                  f"{g['holder_rows']} rows, up to {g['max_holder_penetration_mm']:.3f} mm deep")]
    for key, what in (("coverage", "measured burr (scan points) cut"),
                      ("removal", "burred part's burr volume removed")):
        c = s.get(key)
        if c:
            rows.append((what, f"{c['removed_pct']:.3f} % of {c['before_mm3']:.4f} mm³ "
                               f"({c['left_mm3']:.4f} mm³ left, at most "
                               f"{c['max_left_mm'] * 1000:.1f} µm thick)"))
    table = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>"
                    for k, v in rows)
    figs = []
    if "toolpath_3d.png" in names:
        turn = (" (<a href='toolpath_scene.html'>turn it in 3D</a>)"
                if "toolpath_scene.html" in names else "")
        figs.append(f"<h3>The path over the part{turn}</h3>"
                    "<img src='toolpath_3d.png' width='900'>")
    for name, what in (("toolpath_coverage.png", "Measured burr before and after"),
                       ("toolpath_removal.png", "Burred part before and after")):
        if name in names:
            figs.append(f"<h3>{what}</h3><img src='{name}' width='900'>")
    links = ["<a href='toolpath.csv'>toolpath.csv</a>", "<a href='toolpath.json'>toolpath.json</a>"]
    links += [f"<a href='{n}'>{n}</a>" for n in sorted(names)
              if n.endswith(".vtp") or n == "toolpath_scene.html"]
    return (f"<h2>Tool path (issue 15)</h2><p>{' · '.join(links)}; "
            f"<code>deburr-lab export toolpath.csv --format krl|rapid|urscript|gcode --out FILE</code>"
            f"</p><table>{table}</table>{''.join(figs)}")
