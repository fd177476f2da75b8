"""Simulated removal: how much of the burr volume the path cuts, and what it leaves (dexels).

The burr is what the burred part has and the nominal part has not. It is measured on
**dexels**: parallel rays, one every ``pitch`` mm on a grid across each burr, cast along the
nominal surface's inward normal there (open3d ``RaycastingScene``, both meshes). On each ray the
burr is the stretch between the first hit on the burred part (the burr's top) and the first hit
on the nominal part (the surface under it) - or, if the ray leaves the burred part before that (a burr
over a pocket, a bead past an edge), that exit - and stands for a prism of ``pitch**2``
cross-section: ``volume = sum(length) * pitch**2``. The burred part may be one solid or the part with burr
bodies concatenated (:func:`deburr_lab.sim.mesh_burrs.plant`); rays only see outer surfaces.

The cutter (radius ``r``, flute length ``L`` from the tip, flat end face) removes what lies
inside it at any of the path's poses, densely interpolated (every ``sweep_step`` mm: between two
positions of a cutter moving sideways the union leaves a cusp of ``sweep_step**2 / (8 r)``,
0.4 um at 0.1 mm). Each ray meets each cylinder in one interval (a line and a convex solid);
the union of these intervals inside the burr stretch is the removed length. Shank and holder
do not cut.

Where the rays go: the burred part's vertices farther than ``tol`` from the nominal (with its
faces split to at most ``cell / 2`` so that large flat caps are covered) are grouped into burrs
(3D clusters ``cell`` apart); each burr's rays run along the mean nominal normal at those
points, on the grid cells (``cell`` mm) its points fall in and their neighbours.

Examples
--------
>>> import numpy as np, trimesh
>>> from deburr_lab.sim import mesh_burrs
>>> from deburr_lab.robot.build import build_toolpath
>>> from deburr_lab.robot.modifiers import bow_span
>>> from deburr_lab.robot.tool import Cutter
>>> plate = trimesh.creation.box(extents=(40, 40, 10))
>>> stub, truth = mesh_burrs.stub([0, 0, 5.0], [0, 0, 1.0], radius=2.0, height=1.0)
>>> burred = mesh_burrs.plant(plate, [stub])
>>> span = bow_span([0, 0, 5.0], [0, 0, 1.0], size=(10.0, 4.0), step_over=2.0, height=1.0)
>>> path = build_toolpath([span], Cutter(placement="end"))
>>> rep = simulate_removal(burred, plate, path, pitch=0.1)
>>> polygon = 16 * 2.0**2 * np.sin(np.pi / 16)   # the stub is a 32-gon prism, 1 mm high
>>> round(float(rep.before_mm3 / polygon), 2), rep.removed_pct > 99.0
(1.0, True)
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.robot.collision import dense_poses, make_scene
from deburr_lab.robot.tool import Cutter
from deburr_lab.viz.images import save_png
from deburr_lab.viz.style import burr_cmap, figsize, format_length

__all__ = ["RemovalReport", "BurrRegion", "simulate_removal", "removal_from_points", "plot_removal",
           "save_removal_png"]

# Pairs (ray, cutter pose) evaluated at once, and consecutive poses per chunk (a chunk's
# bounding box picks its rays: 32 poses at 0.1 mm keep it a few mm longer than the cutter).
_PAIR_BATCH = 400_000
_POSE_CHUNK = 32
# Rays start this far above the highest burr point along their direction, mm.
_RAY_MARGIN = 1.0
# A second ray starts this far inside the burr to find where it leaves the burred part, mm:
# ~30x the float32 resolution of open3d's ray hits on a part a few hundred mm across.
_STEP_IN = 1e-3
# The figure leaves out dexels with less burr than this, mm: 1 um, the float32 resolution of the
# ray hits on a part a few hundred mm across is ~0.03 um, the cusps between cutter poses < 1 um.
_VISIBLE_MM = 1e-3


@dataclass(frozen=True, repr=False)
class BurrRegion:
    """One burr's dexels.

    Attributes
    ----------
    direction : (3,) float
        Unit direction the rays run along (into the part).
    uv : (R, 2) float
        Ray positions in the plane across ``direction``, mm.
    thickness : (R,) float
        Burr length along each ray before cutting, mm.
    left : (R,) float
        Burr length left after the path, mm.
    top : (R, 3) float
        Where each ray enters the burr.
    pitch : float
    """

    direction: np.ndarray
    uv: np.ndarray
    thickness: np.ndarray
    left: np.ndarray
    top: np.ndarray
    pitch: float

    @property
    def before_mm3(self):
        return float(self.thickness.sum() * self.pitch ** 2)

    @property
    def left_mm3(self):
        return float(self.left.sum() * self.pitch ** 2)

    def to_dict(self):
        before, left = self.before_mm3, self.left_mm3
        return {"direction": self.direction.tolist(), "n_dexels": int(len(self.thickness)),
                "centroid": self.top.mean(axis=0).tolist() if len(self.top) else None,
                "before_mm3": before, "left_mm3": left,
                "removed_pct": 100.0 * (1 - left / before) if before > 0 else None,
                "max_height_mm": float(self.thickness.max(initial=0.0)),
                "max_left_mm": float(self.left.max(initial=0.0))}


@dataclass(frozen=True, repr=False)
class RemovalReport:
    """Burr volume before, removed by the path, and left (mm^3 and %), per burr and in total."""

    regions: tuple
    pitch: float
    sweep_step: float
    n_poses: int
    seconds: float
    settings: dict = field(default_factory=dict)

    @property
    def before_mm3(self):
        return float(sum(r.before_mm3 for r in self.regions))

    @property
    def left_mm3(self):
        return float(sum(r.left_mm3 for r in self.regions))

    @property
    def removed_mm3(self):
        return self.before_mm3 - self.left_mm3

    @property
    def removed_pct(self):
        b = self.before_mm3
        return 100.0 * self.removed_mm3 / b if b > 0 else 100.0

    @property
    def left_pct(self):
        return 100.0 - self.removed_pct

    @property
    def max_left_mm(self):
        """Largest burr thickness left on any dexel, mm."""
        return float(max((r.left.max(initial=0.0) for r in self.regions), default=0.0))

    def __repr__(self):
        return (f"RemovalReport(burrs={len(self.regions)}, before={self.before_mm3:.4f} mm^3, "
                f"removed={self.removed_mm3:.4f} mm^3 ({self.removed_pct:.2f} %), "
                f"left={self.left_mm3:.4f} mm^3 (max {self.max_left_mm:.4f} mm))")

    def to_dict(self):
        return {"before_mm3": self.before_mm3, "removed_mm3": self.removed_mm3,
                "left_mm3": self.left_mm3, "removed_pct": self.removed_pct,
                "left_pct": self.left_pct, "max_left_mm": self.max_left_mm,
                "pitch_mm": self.pitch, "sweep_step_mm": self.sweep_step,
                "n_poses": self.n_poses, "seconds": self.seconds,
                "burrs": [r.to_dict() for r in self.regions], "settings": dict(self.settings)}

    def figure(self, title=None):
        """The before/after figure (:func:`plot_removal`)."""
        return plot_removal(self, title=title)


def _tensor(a):
    import open3d as o3d

    return o3d.core.Tensor(np.ascontiguousarray(a, dtype=np.float32))


def _burr_points(burred, scene_nominal, tol, cell):
    """Points covering the burr bodies: vertices off the nominal, faces split to cell / 2."""
    import trimesh

    v = np.asarray(burred.vertices, dtype=float)
    off = scene_nominal.compute_distance(_tensor(v)).numpy() > tol
    faces = np.asarray(burred.faces)
    faces = faces[off[faces].any(axis=1)]
    if len(faces) == 0:
        return np.empty((0, 3))
    sv, sf = trimesh.remesh.subdivide_to_size(v, faces, max_edge=cell / 2.0)
    return np.asarray(sv)[np.unique(sf)]


def _clusters(points, cell):
    """Labels of 3D clusters of ``points`` (linked when closer than ``cell``)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(cell, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(points), len(points)))
    return connected_components(graph, directed=False)[1]


def _basis(direction):
    seed = np.eye(3)[int(np.argmin(np.abs(direction)))]
    e1 = np.cross(direction, seed)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(direction, e1)


def _dexel_rays(points, direction, pitch, cell):
    """Ray grid (uv (R, 2), origins (R, 3)) over the cells the points fall in, plus neighbours."""
    e1, e2 = _basis(direction)
    uv = np.column_stack([points @ e1, points @ e2])
    per_cell = max(int(round(cell / pitch)), 1)
    cells = np.unique(np.floor(uv / (per_cell * pitch)).astype(np.int64), axis=0)
    ring = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)])
    cells = np.unique((cells[:, None, :] + ring[None]).reshape(-1, 2), axis=0)
    k = np.arange(per_cell)
    ii, jj = np.meshgrid(k, k, indexing="ij")
    local = np.column_stack([ii.ravel(), jj.ravel()])
    idx = (cells[:, None, :] * per_cell + local[None]).reshape(-1, 2)
    ray_uv = (idx + 0.5) * pitch
    height = float((points @ direction).min()) - _RAY_MARGIN
    origins = ray_uv[:, :1] * e1 + ray_uv[:, 1:] * e2 + height * direction
    return ray_uv, origins


def _first_hits(scene, origins, direction):
    rays = np.hstack([origins, np.broadcast_to(direction, origins.shape)])
    return scene.cast_rays(_tensor(rays))["t_hit"].numpy().astype(float)


def _line_cylinder(o, w, tip, axis, radius, length):
    """Intervals (lo, hi) of the parallel lines ``o + t w`` inside the cylinders (tip, axis).

    Parameters
    ----------
    o : (K, 3) float
        Points on the lines; ``w`` (3,) their common unit direction.
    tip, axis : (M, 3) float
        Cylinders of ``radius`` from ``tip`` along unit ``axis`` for ``length``.

    Returns
    -------
    lo, hi : (K, M) float
        Empty intervals have ``lo > hi``. With ``m = o - tip``, the line is inside the radius
        where ``|m_perp + t w_perp|^2 <= r^2`` (perp: normal to the axis) and inside the slab
        where ``0 <= m.a + t w.a <= L``; every product is a (K, 3) @ (3, M) matrix product.
    """
    wd = axis @ w                                   # (M,)
    wp = w[None, :] - wd[:, None] * axis            # (M, 3), normal to each axis
    a = np.einsum("mi,mi->m", wp, wp)               # (M,)
    md = o @ axis.T - np.einsum("mi,mi->m", tip, axis)[None, :]
    b = o @ wp.T - np.einsum("mi,mi->m", tip, wp)[None, :]
    m2 = (np.einsum("ki,ki->k", o, o)[:, None] - 2.0 * (o @ tip.T)
          + np.einsum("mi,mi->m", tip, tip)[None, :])
    c = m2 - md * md - radius ** 2
    parallel = (a < 1e-12)[None, :]
    safe = np.where(parallel, 1.0, a[None, :])
    disc = b * b - safe * c
    root = np.sqrt(np.maximum(disc, 0.0))
    lo = np.where(parallel, np.where(c <= 0, -np.inf, np.inf), (-b - root) / safe)
    hi = np.where(parallel, np.where(c <= 0, np.inf, -np.inf), (-b + root) / safe)
    miss = ~parallel & (disc < 0)
    lo, hi = np.where(miss, np.inf, lo), np.where(miss, -np.inf, hi)
    along = (np.abs(wd) < 1e-12)[None, :]
    sw = np.where(along, 1.0, wd[None, :])
    t1, t2 = -md / sw, (length - md) / sw
    inside = (md >= 0) & (md <= length)
    s_lo = np.where(along, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    s_hi = np.where(along, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return np.maximum(lo, s_lo), np.minimum(hi, s_hi)


def _removed_length(start, direction, tip, axis, cutter, seg_lo, seg_hi):
    """Length of each ray's burr stretch [seg_lo, seg_hi] inside the union of the cutters."""
    w = np.asarray(direction, dtype=float)
    # each cylinder lies in the box of its two end discs' centres grown by the radius
    far = tip + cutter.flute_length * axis
    low, high = np.minimum(tip, far) - cutter.radius, np.maximum(tip, far) + cutter.radius
    top = start + seg_lo[:, None] * w
    bottom = start + seg_hi[:, None] * w
    ray_min, ray_max = np.minimum(top, bottom), np.maximum(top, bottom)
    pieces = []
    for lo in range(0, len(tip), _POSE_CHUNK):
        box_min = low[lo:lo + _POSE_CHUNK].min(axis=0)
        box_max = high[lo:lo + _POSE_CHUNK].max(axis=0)
        near = np.flatnonzero(np.all((ray_max >= box_min) & (ray_min <= box_max), axis=1))
        step = max(_PAIR_BATCH // _POSE_CHUNK, 1)
        for k0 in range(0, len(near), step):
            sel = near[k0:k0 + step]
            a, b = _line_cylinder(start[sel], w, tip[lo:lo + _POSE_CHUNK],
                                  axis[lo:lo + _POSE_CHUNK], cutter.radius, cutter.flute_length)
            a = np.maximum(a, seg_lo[sel, None])
            b = np.minimum(b, seg_hi[sel, None])
            keep = b > a
            if keep.any():
                kk, _ = np.nonzero(keep)
                pieces.append(np.column_stack([sel[kk], a[keep], b[keep]]))
    covered = np.zeros(len(start))
    if not pieces:
        return covered
    iv = np.vstack(pieces)
    order = np.lexsort((iv[:, 1], iv[:, 0]))
    ray, a, b = iv[order, 0].astype(np.int64), iv[order, 1], iv[order, 2]
    # union length per ray: offset each ray's intervals so that one running max serves all rays
    span = float(np.max(seg_hi - seg_lo)) + 1.0
    shift = ray * span - seg_lo[ray]
    a, b = a + shift, b + shift
    run = np.maximum.accumulate(b)
    prev = np.concatenate([[-np.inf], run[:-1]])
    new_ray = np.concatenate([[True], ray[1:] != ray[:-1]])
    prev = np.where(new_ray, -np.inf, prev)
    gain = np.maximum(b - np.maximum(a, prev), 0.0)
    np.add.at(covered, ray, gain)
    return np.minimum(covered, seg_hi - seg_lo)


def simulate_removal(burred, nominal, path, cutter=None, pitch=0.05, sweep_step=0.1,
                     sweep_angle_deg=1.0, cell=2.0, tol=1e-3):
    """Simulate the path's cut on the burred part and measure the burr volume removed and left.

    Parameters
    ----------
    burred : trimesh.Trimesh
        The part with its burrs (one solid, or the part and burr bodies concatenated).
    nominal : trimesh.Trimesh
        The part as designed, same frame (mm).
    path : RobotPath
    cutter : Cutter, optional
        Default: the path's (``path.meta["cutter"]``), else ``Cutter()``.
    pitch : float
        Dexel spacing, mm.
    sweep_step, sweep_angle_deg : float
        Interpolation of the path's moves for the cutter's sweep.
    cell : float
        Grouping distance of burr points and size of the ray-grid cells, mm.
    tol : float
        Burred-part vertices farther than this from the nominal belong to burrs, mm.

    Returns
    -------
    RemovalReport
    """
    t0 = time.process_time()
    if cutter is None:
        cutter = Cutter(**path.meta["cutter"]) if "cutter" in path.meta else Cutter()
    for name, v in (("pitch", pitch), ("sweep_step", sweep_step), ("cell", cell), ("tol", tol),
                    ("sweep_angle_deg", sweep_angle_deg)):
        if not (np.isfinite(v) and v > 0):
            raise DataError(None, f"{name} must be a finite number > 0, got {v!r}")
    if cell < 2 * pitch:
        raise DataError(None, f"cell ({cell:g} mm) must be at least two pitches ({2 * pitch:g} mm)")
    scene_b, _ = make_scene(burred)
    scene_n, _ = make_scene(nominal)
    pts = _burr_points(burred, scene_n, tol, cell)
    tip, axis, _ = dense_poses(path.position, path.axis, sweep_step, sweep_angle_deg)
    regions = []
    if len(pts):
        labels = _clusters(pts, cell)
        closest = scene_n.compute_closest_points(_tensor(pts))
        normals = closest["primitive_normals"].numpy().astype(float)
        for lab in range(labels.max() + 1):
            mine = labels == lab
            up = normals[mine].mean(axis=0)
            if np.linalg.norm(up) < 1e-6:
                raise DataError(None, "a burr's nominal normals cancel out (a burr wrapped round "
                                      "the part?): no dexel direction")
            direction = -up / np.linalg.norm(up)
            regions.append(_region(pts[mine], direction, scene_b, scene_n, tip, axis, cutter,
                                   pitch, cell))
    regions = tuple(r for r in regions if len(r.thickness))
    regions = tuple(sorted(regions, key=lambda r: -r.before_mm3))
    settings = {"pitch": pitch, "sweep_step": sweep_step, "sweep_angle_deg": sweep_angle_deg,
                "cell": cell, "tol": tol, "cutter": cutter.to_dict()}
    return RemovalReport(regions=regions, pitch=float(pitch), sweep_step=float(sweep_step),
                         n_poses=int(len(tip)), seconds=time.process_time() - t0,
                         settings=settings)


def removal_from_points(top, thickness, direction, path, cutter=None, cell_area=None,
                        burr_id=None, sweep_step=0.1, sweep_angle_deg=1.0):
    """Simulated removal for burrs measured as points (a scan), not as a burred mesh.

    Each point is a dexel: the burr's top ``top[k]``, its thickness ``thickness[k]`` along
    ``direction`` (into the part, down to the nominal: the scan's deviation from it), standing
    for ``cell_area[k]`` mm^2 (a scan's pixel, or the dexel pitch squared). What ``inspect``
    has for a real part: ``points.npz``'s deviation at the burr points, the reference's normals.

    Parameters
    ----------
    top : (K, 3) float
    thickness : (K,) float
        mm, > 0.
    direction : (3,) or (K, 3) float
        Unit directions into the part; points are grouped by ``burr_id`` and each group's rays
        run along its mean direction.
    path : RobotPath
    cell_area : float or (K,) float, optional
        Default: the mean spacing of the points squared.
    burr_id : (K,) int, optional
        Groups (default: one).

    Returns
    -------
    RemovalReport
        One region per burr id, ``pitch`` the square root of the mean cell area.
    """
    t0 = time.process_time()
    top = np.atleast_2d(np.asarray(top, dtype=float))
    thick = np.asarray(thickness, dtype=float).reshape(-1)
    if top.shape[1:] != (3,) or len(thick) != len(top) or not np.isfinite(top).all() \
            or not np.all(np.isfinite(thick) & (thick > 0)):
        raise DataError(None, "burr points need finite (K, 3) tops and (K,) thicknesses > 0")
    if cutter is None:
        cutter = Cutter(**path.meta["cutter"]) if "cutter" in path.meta else Cutter()
    dirs = np.broadcast_to(np.asarray(direction, dtype=float), top.shape)
    ids = np.zeros(len(top), np.int64) if burr_id is None else np.asarray(burr_id, np.int64)
    if cell_area is None:
        from scipy.spatial import cKDTree

        d, _ = cKDTree(top).query(top, k=2)
        cell_area = float(np.mean(d[:, 1])) ** 2 if len(top) > 1 else 1.0
    area = np.broadcast_to(np.asarray(cell_area, dtype=float), thick.shape)
    tip, axis, _ = dense_poses(path.position, path.axis, sweep_step, sweep_angle_deg)
    pitch = float(np.sqrt(area.mean()))
    regions = []
    for b in np.unique(ids):
        mine = ids == b
        w = dirs[mine].mean(axis=0)
        w /= np.linalg.norm(w)
        start = top[mine] - _RAY_MARGIN * w
        lo = np.full(int(mine.sum()), _RAY_MARGIN)
        removed = _removed_length(start, w, tip, axis, cutter, lo, lo + thick[mine])
        # weight each dexel by its own area: thickness and left scaled to the common pitch
        scale = area[mine] / pitch ** 2
        e1, e2 = _basis(w)
        regions.append(BurrRegion(direction=w, uv=np.column_stack([top[mine] @ e1, top[mine] @ e2]),
                                  thickness=thick[mine] * scale,
                                  left=np.maximum(thick[mine] - removed, 0.0) * scale,
                                  top=top[mine], pitch=pitch))
    regions = tuple(sorted(regions, key=lambda r: -r.before_mm3))
    return RemovalReport(regions=regions, pitch=pitch, sweep_step=float(sweep_step),
                         n_poses=int(len(tip)), seconds=time.process_time() - t0,
                         settings={"source": "points", "cutter": cutter.to_dict()})


def _region(points, direction, scene_b, scene_n, tip, axis, cutter, pitch, cell):
    uv, origins = _dexel_rays(points, direction, pitch, cell)
    t_b = _first_hits(scene_b, origins, direction)
    t_n = _first_hits(scene_n, origins, direction)
    # a ray that misses the nominal (through a hole) has burr down to where it leaves the burr
    keep = np.isfinite(t_b)
    uv, origins, t_b, t_n = uv[keep], origins[keep], t_b[keep], t_n[keep]
    keep = ~(t_n - t_b <= 1e-6)
    uv, origins, t_b, t_n = uv[keep], origins[keep], t_b[keep], t_n[keep]
    # the burr ends where the ray leaves the burred part, if that comes before the nominal (a
    # burr over a pocket or past an edge has air under it, not burr)
    inside = origins + (t_b + _STEP_IN)[:, None] * direction
    t_out = t_b + _STEP_IN + _first_hits(scene_b, inside, direction)
    t_n = np.minimum(t_n, t_out)
    thick = np.where(np.isfinite(t_n), t_n - t_b, 0.0)
    burr = thick > 1e-6
    uv, origins, t_b, t_n, thick = uv[burr], origins[burr], t_b[burr], t_n[burr], thick[burr]
    removed = _removed_length(origins, direction, tip, axis, cutter, t_b, t_n)
    left = np.maximum(thick - removed, 0.0)
    return BurrRegion(direction=direction, uv=uv, thickness=thick, left=left,
                      top=origins + t_b[:, None] * direction, pitch=float(pitch))


def _unrolled(uv, pitch):
    """Plot coordinates of a burr's dexels and the raster bin sizes.

    Compact burrs: the ray grid's own plane coordinates (bins = pitch, one ray per bin).
    Elongated ones (main extent > 4x the other): along and across the centre line (binned
    medians along the main direction), with bins wide enough to hold a ray each.
    """
    centred = uv - uv.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    if len(sv) < 2 or sv[1] <= 0 or sv[0] / sv[1] < 4.0:
        return uv[:, 0], uv[:, 1], (pitch, pitch), False
    p = centred @ vt.T
    along = p[:, 0] - p[:, 0].min()
    bins = np.floor(along).astype(np.int64)
    used = np.unique(bins)
    centre = np.array([np.median(p[bins == b, 1]) for b in used])
    line = np.interp(along, used + 0.5, centre)
    size = (max(2.0 * pitch, float(along.max()) / 1000.0), 1.5 * pitch)
    return along, p[:, 1] - line, size, True


def _raster(x, y, value, size):
    """Max of ``value`` on a grid of ``size = (dx, dy)`` cells: image, extent."""
    dx, dy = size
    ix = np.floor((x - x.min()) / dx + 1e-9).astype(np.int64)
    iy = np.floor((y - y.min()) / dy + 1e-9).astype(np.int64)
    img = np.full((iy.max() + 1, ix.max() + 1), np.nan)
    np.fmax.at(img, (iy, ix), value)
    extent = (x.min(), x.min() + (ix.max() + 1) * dx, y.min(), y.min() + (iy.max() + 1) * dy)
    return img, extent


def plot_removal(report, title=None, max_burrs=3):
    """Before/after figure: each burr's thickness map before the cut and what is left.

    Elongated burrs are shown unrolled along their centre line (x: mm along the burr, y: mm
    across it); compact ones in the plane across their rays. Dexels with less than 1 um of burr
    are left blank.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    regions = report.regions[:max_burrs]
    n = max(len(regions), 1)
    fig, axes = plt.subplots(n, 2, figsize=figsize("double", 48.0 * n + 14.0), squeeze=False,
                             layout="constrained")
    for row, reg in zip(axes, regions):
        x, y, size, unrolled = _unrolled(reg.uv, reg.pitch)
        vmax = float(reg.thickness.max())
        for ax, value, what in ((row[0], reg.thickness, "before"), (row[1], reg.left, "after")):
            img, extent = _raster(x, y, np.where(value > _VISIBLE_MM, value, np.nan), size)
            im = ax.imshow(img, origin="lower", extent=extent, vmin=0.0, vmax=vmax,
                           cmap=burr_cmap(), interpolation="nearest",
                           aspect="auto" if unrolled else "equal")
            d = reg.to_dict()
            mm3 = d["before_mm3"] if what == "before" else d["left_mm3"]
            ax.set_title(f"{what}: {mm3:.3f} mm³" + ("" if what == "before" else
                         f" left ({100 - d['removed_pct']:.2f} %), max "
                         f"{format_length(d['max_left_mm'])}"))
            ax.set_xlabel("along the burr (mm)" if unrolled else "u (mm)")
            ax.set_ylabel("across (mm)" if unrolled else "v (mm)")
            ax.set_facecolor("#f2f2f2")
        fig.colorbar(im, ax=row.tolist(), label="burr thickness (mm)", shrink=0.9)
    if not regions:
        axes[0, 0].text(0.5, 0.5, "no burr volume found", ha="center", transform=axes[0, 0].transAxes)
    head = title or "simulated removal along the tool path"
    fig.suptitle(f"{head}: {report.before_mm3:.3f} mm³ of burr, {report.removed_pct:.2f} % "
                 f"removed, {report.left_mm3:.4f} mm³ left")
    return fig


def save_removal_png(report, path, title=None):
    """Write the before/after figure as a byte-stable PNG (:func:`deburr_lab.viz.images.save_png`)."""
    return save_png(plot_removal(report, title=title), path)
