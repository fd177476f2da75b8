"""The cutter along the whole path against the part: gouges and holder/shank collisions.

The tool (:class:`~deburr_lab.robot.tool.Cutter`) is three coaxial cylinders on the tool axis:
the cutter (``radius``, from the tip to ``flute_length``, with its flat end face), the shank (up
to ``stick_out``) and the holder. The path is interpolated densely (every ``dense_step`` mm and
``dense_angle_deg`` of axis turn along each move, so link and lead moves are checked too), and at
every pose each cylinder is probed with rays cast in open3d's ``RaycastingScene`` against the
reference mesh (the nominal part):

- **radial rays** from the axis, every ``resolution`` mm around the circumference and
  ``resolution_along`` mm along the axis (both end rings included), as long as the radius;
- **axial rays** from inside the cylinder down onto its end face (a polar grid every
  ``resolution`` mm).

A ray that enters the part at ``t`` before its end has its end - a point of the tool's surface -
inside the material, ``(reach - t) |cos a|`` below the face it hit (``a`` between the ray and the
face normal). That is the point's depth wherever the material near it is bounded by that face
(a flat face; a curved one at the scale of the penetration), whatever the ray's slant: a tilted
end face's rim is measured as deep as it is. At the two placements' contacts the deepest point
is on a ray (the bottom line of a flank cutter, the end face on a face). Between samples a
smooth contact can hide at most about ``resolution**2 / (8 radius)`` (0.4 um for 0.1 mm on a
3 mm cutter). A ray that starts inside the material (it leaves the part at its hit: a deep
gouge) counts its origin's distance to the surface, a lower bound of the depth; the rows where
that happens are reported as ``deep_rows``.

Per row of the path the report gives the largest penetration over the moves into it; the path
passes when the cutter's largest penetration is at most ``gouge_tol`` (0.01 mm, issue 15). The
shank and holder have no tolerance for cutting: any penetration beyond ``gouge_tol`` is a
collision, reported per row.

Examples
--------
>>> import trimesh
>>> from deburr_lab.robot.path import RobotPath
>>> from deburr_lab.robot.tool import Cutter, slerp_rows
>>> box = trimesh.creation.box(extents=(40, 40, 10))          # top face at z = 5
>>> rows = dict(axis=[[0, 0, 1.0]] * 2, normal=[[0, 0, 1.0]] * 2, feed=[10.0] * 2,
...             burr_id=[0, 0], pass_no=[1, 1], kind=["cut", "cut"])
>>> on_face = RobotPath(position=[[-5, 0, 5.0], [5, 0, 5.0]], **rows)
>>> check_path(on_face, box, Cutter(placement="end")).max_penetration < 1e-4
True
>>> dug_in = RobotPath(position=[[-5, 0, 4.95], [5, 0, 4.95]], **rows)
>>> round(check_path(dug_in, box, Cutter(placement="end")).max_penetration, 3)
0.05
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.robot.tool import Cutter, slerp_rows
from deburr_lab.sim.mesh_burrs import validate_mesh

__all__ = ["CollisionReport", "check_path", "dense_poses", "distance_function", "make_scene",
           "GOUGE_TOL"]

#: Gouge tolerance, mm: the largest penetration of the cutter into the reference part that
#: still passes (issue 15 requirement 3, ``--gouge-tol``).
GOUGE_TOL = 0.01

# Rays are cast in batches of about this many (open3d's float32 rays: 24 bytes each).
_BATCH_RAYS = 2_000_000
# |cos| between a ray and the surface it hits below which the hit is grazing (0.06 degrees).
_GRAZE_COS = 1e-3
# Tool points inside the part at most this far from its surface are as deep as that distance
# (mm): ten times the gouge tolerance, so that every pass/fail against it is exact.
_SHALLOW_MM = 0.1
# A point this close to the surface (mm) is on it (open3d's float32 hits on a part a few hundred
# mm across are good to ~0.03 um).
_ON_SURFACE_MM = 1e-3
# Radial rays start this far above the tip (mm): a ring in the plane of the end face would lie
# in the face a contact of the end placement sits on; the axial rays probe the face itself.
_RING_LIFT = 0.02


def make_scene(mesh):
    """An open3d ``RaycastingScene`` holding ``mesh`` (a trimesh.Trimesh), and its watertightness."""
    import open3d as o3d

    info = validate_mesh(mesh)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
    return scene, info["watertight"]


def distance_function(mesh):
    """``f(points (K, 3)) -> (K,)`` unsigned distance to ``mesh`` (for lifting link moves)."""
    import open3d as o3d

    scene, _ = make_scene(mesh)

    def distance(points):
        pts = o3d.core.Tensor(np.asarray(points, dtype=np.float32).reshape(-1, 3))
        return scene.compute_distance(pts).numpy().astype(float)

    return distance


def dense_poses(position, axis, dense_step=0.25, dense_angle_deg=1.0):
    """Poses along every move of a path, at most ``dense_step`` mm and ``dense_angle_deg`` apart.

    Parameters
    ----------
    position, axis : (N, 3) float
        TCPs and unit tool axes of the rows.

    Returns
    -------
    position, axis : (M, 3) float
        Row 0, then for each move ``i-1 -> i`` the poses after row ``i-1`` up to row ``i``.
    row : (M,) int
        The row each pose belongs to (the move that ends there).
    """
    p = np.asarray(position, dtype=float)
    a = np.asarray(axis, dtype=float)
    if len(p) == 0:
        return p, a, np.zeros(0, dtype=np.int64)
    d = np.linalg.norm(np.diff(p, axis=0), axis=1)
    ang = np.degrees(np.arccos(np.clip(np.sum(a[:-1] * a[1:], axis=1), -1.0, 1.0)))
    m = np.maximum(np.maximum(np.ceil(d / dense_step - 1e-9), np.ceil(ang / dense_angle_deg - 1e-9)),
                   1).astype(np.int64)
    move = np.repeat(np.arange(len(m)), m)
    first = np.repeat(np.cumsum(m) - m, m)
    f = (np.arange(len(move)) - first + 1) / m[move]
    pos = p[move] + f[:, None] * (p[move + 1] - p[move])
    ax = slerp_rows(a[move], a[move + 1], f)
    return (np.vstack([p[:1], pos]), np.vstack([a[:1], ax]),
            np.concatenate([[0], move + 1]).astype(np.int64))


def _frames(axis):
    """(M, 3, 3) orthonormal frames with the tool axis as third column."""
    a = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    seed = np.eye(3)[np.argmin(np.abs(a), axis=1)]
    e1 = np.cross(a, seed)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(a, e1)
    return np.stack([e1, e2, a], axis=2)


@dataclass(frozen=True)
class _Probe:
    """Rays of one cylinder in tool coordinates (x, y across, z = tool axis from the tip)."""

    origin: np.ndarray      # (R, 3)
    direction: np.ndarray   # (R, 3)
    reach: np.ndarray       # (R,): ray length inside the cylinder
    radius: float


def _cylinder_probe(z0, z1, radius, around, along, face):
    """Radial rays from the axis every ``around`` mm of circumference between heights z0 < z1,
    and, when ``face``, axial rays onto the end face at z0 on a polar grid every ``around``."""
    n_phi = max(int(math.ceil(2 * math.pi * radius / around)), 8)
    phi = 2 * math.pi * np.arange(n_phi) / n_phi
    n_z = max(int(math.ceil((z1 - z0) / along - 1e-9)), 1)
    zs = np.linspace(z0 + (_RING_LIFT if face else 0.0), z1, n_z + 1)
    zz, pp = np.meshgrid(zs, phi, indexing="ij")
    origin = np.column_stack([np.zeros(zz.size), np.zeros(zz.size), zz.ravel()])
    direction = np.column_stack([np.cos(pp.ravel()), np.sin(pp.ravel()), np.zeros(zz.size)])
    reach = np.full(zz.size, radius)
    if face:
        h0 = min(radius, 0.5 * (z1 - z0))
        rings = np.linspace(0.0, radius, max(int(math.ceil(radius / around)), 1) + 1)
        pts = [[0.0, 0.0]]
        for rho in rings[1:]:
            k = max(int(math.ceil(2 * math.pi * rho / around)), 6)
            ang = 2 * math.pi * np.arange(k) / k
            pts.extend(np.column_stack([rho * np.cos(ang), rho * np.sin(ang)]).tolist())
        pts = np.asarray(pts)
        face_origin = np.column_stack([pts, np.full(len(pts), z0 + h0)])
        origin = np.vstack([origin, face_origin])
        direction = np.vstack([direction, np.tile([0.0, 0.0, -1.0], (len(pts), 1))])
        reach = np.concatenate([reach, np.full(len(pts), h0)])
    return _Probe(origin, direction, reach, float(radius))


def _probe_depths(scene, probe, tip, frames):
    """(M,) largest ray depth of the probe at each pose, and the poses with a ray starting inside.

    A ray that leaves the material at its hit (the hit face points along the ray) started
    inside the part: that ray's origin, a point of the tool, is as deep as its distance to the
    surface, which is computed for those origins only. Hits that graze the surface (ray within
    0.06 degrees of the surface) are ignored: a ray in the plane of a face - a radial ring at the
    height of the face - finds its edges, not a penetration.
    """
    import open3d as o3d

    n_rays = len(probe.origin)
    per_batch = max(_BATCH_RAYS // n_rays, 1)
    depth = np.zeros(len(tip))
    deep = np.zeros(len(tip), dtype=bool)
    local_o = probe.origin.T.astype(np.float32)     # (3, R)
    local_d = probe.direction.T.astype(np.float32)
    for lo in range(0, len(tip), per_batch):
        hi = min(lo + per_batch, len(tip))
        R = frames[lo:hi].astype(np.float32)
        rays = np.empty((hi - lo, n_rays, 6), dtype=np.float32)
        rays[:, :, :3] = np.matmul(R, local_o).transpose(0, 2, 1) + tip[lo:hi, None, :]
        rays[:, :, 3:] = np.matmul(R, local_d).transpose(0, 2, 1)
        rays = rays.reshape(-1, 6)
        hit = scene.cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy().reshape(hi - lo, n_rays)
        normals = hit["primitive_normals"].numpy()
        cos = (normals[:, 0] * rays[:, 3] + normals[:, 1] * rays[:, 4]
               + normals[:, 2] * rays[:, 5]).reshape(t.shape)
        found = (t < probe.reach[None, :]) & (np.abs(cos) > _GRAZE_COS)
        entering = found & (cos < 0)
        # the ray's end, a point of the tool's surface, lies this far below the face it hit
        pen = np.zeros(t.shape)
        reach = np.broadcast_to(probe.reach[None, :], t.shape)
        pen[entering] = (reach[entering] - t[entering]) * -cos[entering]
        if entering.any():
            # that is the depth below the face's plane; near an edge of the face (the tool's
            # rim over a wall it touches) the end is nearer another face. An end inside the
            # part within _SHALLOW_MM of its surface is as deep as that distance (the exact
            # penetration, what decides a gouge against the tolerance); deeper ends keep the
            # plane's depth (through a plate, the distance to its far side is no depth)
            idx = np.flatnonzero(entering.ravel())
            ends = rays[idx, :3] + rays[idx, 3:] * np.repeat(probe.reach[None, :], hi - lo,
                                                             axis=0).ravel()[idx, None]
            ends_t = o3d.core.Tensor(np.ascontiguousarray(ends, dtype=np.float32))
            occ = scene.compute_occupancy(ends_t, nsamples=3).numpy() >= 0.5
            dist = scene.compute_distance(ends_t).numpy()
            flat = pen.ravel()
            near = occ & (dist <= _SHALLOW_MM)
            # a ray running in the plane of a face from its edge (a cutter's rim on the wall it
            # touches) 'enters' the face it starts on: its end and the middle of its run inside
            # are on the surface, not in the part
            out = np.flatnonzero(~occ & (dist <= _ON_SURFACE_MM))
            if len(out):
                o, d = rays[idx[out], :3], rays[idx[out], 3:]
                run = 0.5 * (t.ravel()[idx[out]] + np.linalg.norm(ends[out] - o, axis=1))
                mids = o + d * run[:, None]
                dmid = scene.compute_distance(o3d.core.Tensor(
                    np.ascontiguousarray(mids, dtype=np.float32))).numpy()
                flat_on = dmid <= _ON_SURFACE_MM
                near[out[flat_on]] = True
                dist[out[flat_on]] = np.maximum(dist[out[flat_on]], dmid[flat_on])
            flat[idx[near]] = np.minimum(flat[idx[near]], dist[near])
        inside = np.isfinite(t) & (cos > _GRAZE_COS)
        if inside.any():
            # a ray that runs exactly in the plane of a face (an axis at the height of a face,
            # on a contact on an edge) can slip past the face it enters through and first hit
            # one from behind: confirm the origin is inside by the scene's occupancy (rays cast
            # in three other directions, majority vote)
            idx = np.flatnonzero(inside.ravel())
            occ = scene.compute_occupancy(o3d.core.Tensor(rays[idx, :3]), nsamples=3).numpy()
            inside.ravel()[idx[occ < 0.5]] = False
        if inside.any():
            origins = rays[inside.ravel(), :3]
            dist = scene.compute_distance(o3d.core.Tensor(origins)).numpy()
            pen[inside] = np.maximum(pen[inside], dist)
            deep[lo:hi] |= inside.any(axis=1)
        depth[lo:hi] = pen.max(axis=1)
    return depth, deep


@dataclass(frozen=True, repr=False)
class CollisionReport:
    """Gouge and holder/shank check of a path (truthy when both pass).

    Attributes
    ----------
    penetration : (N,) float
        Per row, the cutter's largest penetration into the part over the move into the row, mm.
    holder_penetration : (N,) float
        The same for the shank and holder.
    gouge_tol : float
    max_penetration : float
    worst_row : int
        Row of the largest cutter penetration.
    gouge_rows : (G,) int
        Rows whose penetration exceeds ``gouge_tol``.
    holder_rows : (H,) int
        Rows where the shank or holder enters the part by more than ``gouge_tol``.
    deep_rows : (D,) int
        Rows where a probe ray of the cutter starts inside the part (a deep gouge).
    n_poses : int
        Dense poses checked.
    watertight : bool
        The reference mesh is closed (inside/outside is defined).
    seconds : float
        CPU time of the check.
    """

    penetration: np.ndarray
    holder_penetration: np.ndarray
    gouge_tol: float
    max_penetration: float
    worst_row: int
    gouge_rows: np.ndarray
    holder_rows: np.ndarray
    deep_rows: np.ndarray
    n_poses: int
    watertight: bool
    seconds: float
    settings: dict = field(default_factory=dict)

    @property
    def ok(self):
        """The cutter never enters the part deeper than ``gouge_tol``."""
        return self.max_penetration <= self.gouge_tol

    @property
    def holder_clear(self):
        return len(self.holder_rows) == 0

    def __bool__(self):
        return bool(self.ok and self.holder_clear)

    def __repr__(self):
        return (f"CollisionReport(ok={self.ok}, max_penetration={self.max_penetration:.4f} mm "
                f"at row {self.worst_row}, gouge_rows={len(self.gouge_rows)}, "
                f"holder_rows={len(self.holder_rows)}, poses={self.n_poses}, "
                f"tol={self.gouge_tol:g} mm)")

    def to_dict(self):
        return {"ok": bool(self.ok), "holder_clear": bool(self.holder_clear),
                "gouge_tol_mm": self.gouge_tol, "max_penetration_mm": self.max_penetration,
                "worst_row": self.worst_row, "gouge_rows": self.gouge_rows.tolist(),
                "holder_rows": self.holder_rows.tolist(), "deep_rows": self.deep_rows.tolist(),
                "max_holder_penetration_mm": float(self.holder_penetration.max(initial=0.0)),
                "n_poses": self.n_poses, "watertight": self.watertight, "seconds": self.seconds,
                "settings": dict(self.settings)}


def check_path(path, mesh, cutter=None, gouge_tol=GOUGE_TOL, dense_step=0.25,
               dense_angle_deg=1.0, resolution=0.1, resolution_along=0.5, holder_resolution=1.0,
               holder=True):
    """Check the cutter, shank and holder along the whole path against a reference mesh.

    Parameters
    ----------
    path : RobotPath
    mesh : trimesh.Trimesh
        The nominal part (watertight, so that inside is defined), in the path's frame, mm.
    cutter : Cutter, optional
        Default: the path's own (``path.meta["cutter"]``), else ``Cutter()``.
    gouge_tol : float
        mm.
    dense_step, dense_angle_deg : float
        Interpolation of every move.
    resolution, resolution_along : float
        Ray spacing on the cutter around / along its axis, mm (see the module docstring).
    holder_resolution : float
        Ray spacing on the shank and holder, mm.
    holder : bool
        Check the shank and holder too.

    Returns
    -------
    CollisionReport
    """
    t0 = time.process_time()
    if cutter is None:
        cutter = Cutter(**path.meta["cutter"]) if "cutter" in path.meta else Cutter()
    for name, v in (("gouge_tol", gouge_tol), ("dense_step", dense_step),
                    ("dense_angle_deg", dense_angle_deg), ("resolution", resolution),
                    ("resolution_along", resolution_along), ("holder_resolution", holder_resolution)):
        if not (np.isfinite(v) and v > 0):
            raise DataError(None, f"{name} must be a finite number > 0, got {v!r}")
    scene, watertight = make_scene(mesh)
    if not watertight:
        raise DataError(None, "the reference mesh is not watertight: inside and outside (and so "
                              "penetration) are undefined; repair or close it first")
    tip, axis, row = dense_poses(path.position, path.axis, dense_step, dense_angle_deg)
    frames = _frames(axis)
    cut_probe = _cylinder_probe(0.0, cutter.flute_length, cutter.radius, resolution,
                                resolution_along, face=True)
    depth, deep = _probe_depths(scene, cut_probe, tip, frames)
    n = len(path)
    pen = np.zeros(n)
    np.maximum.at(pen, row, depth)
    hpen = np.zeros(n)
    if holder:
        probes = [_cylinder_probe(cutter.flute_length, cutter.stick_out, cutter.shank_radius,
                                  holder_resolution, holder_resolution, face=False),
                  _cylinder_probe(cutter.stick_out, cutter.stick_out + cutter.holder_length,
                                  cutter.holder_radius, holder_resolution, holder_resolution,
                                  face=True)]
        for probe in probes:
            hd, _ = _probe_depths(scene, probe, tip, frames)
            np.maximum.at(hpen, row, hd)
    deep_rows = np.unique(row[deep])
    worst = int(np.argmax(pen))
    settings = {"dense_step": dense_step, "dense_angle_deg": dense_angle_deg,
                "resolution": resolution, "resolution_along": resolution_along,
                "holder_resolution": holder_resolution, "holder": bool(holder),
                "cutter": cutter.to_dict()}
    return CollisionReport(penetration=pen, holder_penetration=hpen, gouge_tol=float(gouge_tol),
                           max_penetration=float(pen[worst]), worst_row=worst,
                           gouge_rows=np.flatnonzero(pen > gouge_tol),
                           holder_rows=np.flatnonzero(hpen > gouge_tol), deep_rows=deep_rows,
                           n_poses=int(len(tip)), watertight=bool(watertight),
                           seconds=time.process_time() - t0, settings=settings)
