"""Simulated inspections with known answers: a CAD part, misplaced, burred, on a table.

A part from ``data/cad`` is given burrs (:mod:`deburr_lab.sim.mesh_burrs`: beads on convex edges,
flash along a parting line across a face, a gate stub), placed in the sensor's frame by a
known pose (any turn about the sensor axis, a tilt, a shift), set on a table beside two fixture
blocks the CAD model does not have, and scanned by a wide laser line sensor
(:func:`deburr_lab.cad.sensor.scan_mesh`) along a straight line: a height map of the scene, as a
SICK Ruler or a Keyence LJ-X with a long field would give.

The truth of every valid point comes from the noise-free scan: its distance to the nominal
part (0 on designed surfaces), whether it lies on a burr body, or on the table/fixture.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from deburr_lab.cad.regions import sharp_edges
from deburr_lab.cad.sensor import LaserLineSensor, scan_mesh
from deburr_lab.inspect.reference import MeshReference
from deburr_lab.inspect.scanpoints import from_scan
from deburr_lab.io import Scan
from deburr_lab.sim.mesh_burrs import edge_geometry, fin_along, plant, plant_edge_burrs, stub

__all__ = ["WIDE", "SimulatedInspection", "pose_matrix", "plant_burrs", "simulate_scan"]

#: A long-field laser line sensor that sees a 150 mm part whole: 3,200 points over 150-170 mm
#: (~50 um pitch), range 250 +/- 40 mm, 5 um noise (a cast or milled surface; the LJ-X8080's
#: 0.5 um is an ideal target, sensor.py).
WIDE = LaserLineSensor(n_points=3200, standoff=250.0, range_half=40.0, width_near=150.0,
                       width_far=170.0, noise=0.005, name="wide-field line sensor")

# Truth classes of simulated points (mm): closer than this to a body's surface is on it.
_ON_SURFACE = 1e-4


def pose_matrix(yaw_deg=0.0, tilt_x_deg=0.0, tilt_y_deg=0.0, shift=(0.0, 0.0, 0.0)):
    """(4, 4) pose: a turn about z, then tilts about x and y, then a shift (mm).

    >>> pose_matrix(90.0)[:2, :2].round(6).tolist()
    [[0.0, -1.0], [1.0, 0.0]]
    """
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [tilt_x_deg, tilt_y_deg, 0.0], degrees=True).as_matrix() \
        @ Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    T[:3, 3] = shift
    return T


def plant_burrs(mesh, heights=(0.05, 0.3, 1.0), flash=0.5, gate=0.8):
    """The part with edge beads, a flash line and a gate stub on its sensor side.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Nominal part, mm, sensor side +z.
    heights : sequence of float
        Bead heights (mm) on the longest convex edges that face the sensor, one each.
    flash : float or None
        Height (mm) of a fin along a line across the top face (a parting line).
    gate : float or None
        Height (mm) of a cylinder stub (r = 1.5 mm) on the top face.

    Returns
    -------
    burred : trimesh.Trimesh
    truths : list of deburr_lab.mesh_burrs.BurrTruth
    """
    truths, burred, used, paths = [], mesh, 0, []
    for e in _bead_edges(mesh):
        if used == len(heights):
            break
        if any(np.median(cKDTree(q).query(e.path, k=1)[0]) < 1.0 for q in paths):
            continue                   # the same edge again, found at the lower angle
        try:
            convex, _ = edge_geometry(mesh, e)
        except Exception:              # an edge whose middle section misses the mesh
            continue
        if not convex:
            continue
        burred, t = plant_edge_burrs(burred, e, heights[used], 2.0 * max(heights[used], 0.1),
                                     name=f"bead-{used}")
        truths.append(t)
        paths.append(e.path)
        used += 1
    pieces = []
    top = mesh.bounds[1, 2]
    lo, hi = mesh.bounds
    if flash:
        # a line across the top face, inset from the ends, where a mould would part
        yl = lo[1] + 0.25 * (hi[1] - lo[1])
        path = np.column_stack([np.linspace(lo[0] + 8, lo[0] + 0.45 * (hi[0] - lo[0]), 40),
                                np.full(40, yl), np.full(40, top)])
        path = _on_top(mesh, path)
        if path is not None:
            up = np.tile([0.0, 0.0, 1.0], (len(path), 1))
            across = np.tile([0.0, 1.0, 0.0], (len(path), 1))
            p, t = fin_along(path, up, across, flash, 0.6, name="flash")
            pieces += p
            truths.append(t)
    if gate:
        base = _flat_spot(mesh, top, radius=1.5 + 1.5)
        if base is not None:
            cyl, t = stub(base, [0.0, 0.0, 1.0], 1.5, gate, name="gate")
            pieces.append(cyl)
            truths.append(t)
    return (plant(burred, pieces) if pieces else burred), truths


def _bead_edges(mesh):
    """Edges that face the sensor, longest first: sharp ones (60 degrees) first, then the
    45-degree chamfer edges of a part that has few sharp ones (idler_riser.STL: one sharp
    convex edge, so one bead of three before)."""
    for angle in _BEAD_EDGE_DEG:
        edges = [e for e in sharp_edges(mesh, angle_deg=angle, min_length=15.0)
                 if e.up[:, 2].mean() > 0.3]
        edges.sort(key=lambda e: -e.length)
        yield from edges


# degrees of dihedral angle for the bead edges: sharp edges first, then chamfers
_BEAD_EDGE_DEG = (60.0, 40.0)


def _flat_spot(mesh, top, radius):
    """A point of the top face (z = top) with flat top face all around within ``radius``."""
    lo, hi = mesh.bounds
    ring = radius * np.column_stack([np.cos(np.linspace(0, 2 * np.pi, 16, endpoint=False)),
                                     np.sin(np.linspace(0, 2 * np.pi, 16, endpoint=False)),
                                     np.zeros(16)])
    for fx in (0.7, 0.3, 0.5, 0.85, 0.15):
        for fy in (0.3, 0.7, 0.5, 0.15, 0.85):
            c = np.array([lo[0] + fx * (hi[0] - lo[0]), lo[1] + fy * (hi[1] - lo[1]), top])
            got = _on_top(mesh, np.vstack([c, c + ring, c + 0.5 * ring]))
            if got is not None and np.allclose(got[:, 2], top):
                return got[0]
    return None


def _on_top(mesh, path):
    """Path points dropped onto the mesh from above; None if any misses or is not on a flat top."""
    import trimesh

    origins = np.asarray(path, float) + [0.0, 0.0, 5.0]
    loc, ray, tri = mesh.ray.intersects_location(origins, np.tile([0, 0, -1.0], (len(origins), 1)),
                                                 multiple_hits=False)
    if len(ray) != len(origins):
        return None
    out = np.empty_like(origins)
    out[ray] = loc
    n = mesh.face_normals[tri]
    if np.any(n[:, 2] < 0.999) or np.ptp(out[:, 2]) > 1e-6:
        return None
    del trimesh
    return out


@dataclass(frozen=True, eq=False)
class SimulatedInspection:
    """A simulated scan and its answers.

    Attributes
    ----------
    points : ScanPoints
        The scan (scan frame).
    scan : deburr_lab.io.Scan
    pose : (4, 4) float
        CAD -> scan frame; the registration's answer is ``inv(pose)``.
    reference : MeshReference
        The nominal part (CAD frame).
    height : (K,) float
        Noise-free distance of each valid point to the nominal part, + outside; NaN off the part.
    on_burr, on_part, background : (K,) bool
        The point lies on a planted burr body / the nominal part / the table or fixture.
    truths : list of BurrTruth
    """

    points: object
    scan: object
    pose: np.ndarray
    reference: MeshReference
    height: np.ndarray
    on_burr: np.ndarray
    on_part: np.ndarray
    background: np.ndarray
    truths: list


def _scene(part, fixture):
    """Table (and fixture blocks) under and beside a placed part."""
    import trimesh

    lo, hi = part.bounds
    size = hi - lo
    table = trimesh.creation.box(extents=[size[0] + 80, size[1] + 80, 5.0])
    table.apply_translation([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2] - 2.5])
    bodies = [table]
    if fixture:
        for sx in (-1, 1):
            b = trimesh.creation.box(extents=[8.0, 0.5 * size[1], 10.0])
            b.apply_translation([(lo[0] + hi[0]) / 2 + sx * (size[0] / 2 + 9.0),
                                 (lo[1] + hi[1]) / 2, lo[2] + 5.0])
            bodies.append(b)
    return bodies


def simulate_scan(mesh, pose, burrs=True, n_profiles=1000, sensor=WIDE, fixture=True, rng=None):
    """Scan a (burred) part placed by ``pose`` on a table; return it with its truth.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The nominal part, mm (CAD frame).
    pose : (4, 4) float
        CAD -> scan frame (:func:`pose_matrix`).
    burrs : bool or tuple
        Plant burrs (:func:`plant_burrs`; a tuple gives the bead heights).
    n_profiles : int
    sensor : LaserLineSensor
    fixture : bool
        Two fixture blocks beside the part.
    rng : {numpy.random.Generator, int}, optional
        Noise (the sensor's sigma on z).

    Returns
    -------
    SimulatedInspection
    """
    import trimesh

    rng = np.random.default_rng(rng)
    truths = []
    part = mesh
    if burrs:
        part, truths = plant_burrs(mesh, **({} if burrs is True else {"heights": burrs}))
    placed = part.copy()
    placed.apply_transform(pose)
    nominal_placed = mesh.copy()
    nominal_placed.apply_transform(pose)
    background = _scene(nominal_placed, fixture)
    scene = trimesh.util.concatenate([placed, *background])
    lo, hi = nominal_placed.bounds
    y = np.linspace(lo[1] - 3.0, hi[1] + 3.0, n_profiles)
    poses = np.tile(np.eye(4), (n_profiles, 1, 1))
    poses[:, 0, 3] = 0.5 * (lo[0] + hi[0])
    poses[:, 1, 3] = y
    poses[:, 2, 3] = 0.5 * (lo[2] + hi[2])
    clean = scan_mesh(scene, poses, dataclasses.replace(sensor, noise=0.0), rng=rng).scan
    # the scan frame: x across = world x - origin; shift x so that scan coordinates are world ones
    x = np.where(clean.valid, clean.x + poses[:, 0, 3][:, None], np.nan)
    z0 = np.where(clean.valid, clean.z + poses[:, 2, 3][:, None], np.nan)
    z = z0 + rng.normal(0.0, sensor.noise, z0.shape)
    z = np.where(clean.valid, z, np.nan)
    scan = Scan(np.where(clean.valid, x, 0.0), z, clean.valid, y=y, source="simulated",
                meta={"reader": "simulated", "units": "mm"})
    sp = from_scan(scan)
    ref = MeshReference(mesh)
    truth_pts = np.column_stack([x[clean.valid], np.broadcast_to(y[:, None], x.shape)[clean.valid],
                                 z0[clean.valid]])
    Ti = np.linalg.inv(pose)
    c = ref.closest(truth_pts @ Ti[:3, :3].T + Ti[:3, 3])
    on_part = np.abs(c.signed) < _ON_SURFACE
    bg = np.zeros(len(sp), bool)
    for b in background:
        bg |= np.abs(MeshReference(b).closest(truth_pts).distance) < _ON_SURFACE
    bg &= ~on_part
    on_burr = ~on_part & ~bg
    height = np.where(bg, np.nan, c.signed)
    return SimulatedInspection(sp, scan, np.asarray(pose, float), ref, height, on_burr, on_part,
                               bg, truths)
