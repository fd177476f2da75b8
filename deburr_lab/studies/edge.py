"""Case study: a bead planted on the longest machined edge of a bundled CAD mesh, scanned by the
simulated sensor and swept into a tool path (two-line corner sections, paper Fig. 13).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from deburr_lab.cad import sensor as sensor_mod
from deburr_lab.cad.regions import Region, sharp_edges
from deburr_lab.cad.sections import section_frames
from deburr_lab.errors import DataError
from deburr_lab.io.mesh import load_mesh
from deburr_lab.paths import data_file
from deburr_lab.sim import mesh_burrs
from deburr_lab.sim.mesh_burrs import edge_geometry
from deburr_lab.sweep import SweepResult, sweep

__all__ = ['EdgeRun', 'pick_edge', 'run_edge_case']


@dataclass(frozen=True, repr=False)
class EdgeRun:
    """A real CAD mesh sectioned along a sharp edge with a planted bead: scan, sweep, truth.

    Attributes
    ----------
    name : str
        Mesh file in ``data/cad``.
    mesh, burred : trimesh.Trimesh
        Nominal part (mm) and the part with the planted bead.
    region : sections.Region
    angle_deg : float
        Interior angle of the edge (from the section).
    truth : mesh_burrs.BurrTruth
    s : (F,) float
        Arc length of the sections along the edge.
    frames, poses : (F, 4, 4) float
    x, z, valid : (F, M) arrays
    result : SweepResult
    true_height : (F,) float
    """

    name: str
    mesh: object
    burred: object
    region: object
    angle_deg: float
    truth: object
    s: np.ndarray
    frames: np.ndarray
    poses: np.ndarray
    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    result: SweepResult
    true_height: np.ndarray

    def surface_distance(self):
        """(F,) distance of each cutter centre to the nominal mesh (NaN where no pose), mm.

        Closest point on the nominal triangles (exact for the planar faces of a machined edge).
        """
        import trimesh

        d = np.full(len(self.s), np.nan)
        ok = self.result.ok
        if ok.any():
            _, dist, _ = trimesh.proximity.closest_point(self.mesh, self.result.position[ok])
            d[ok] = dist
        return d

    def summary(self, min_height=0.1):
        """Detection, height and cutter-to-surface numbers against the planted bead."""
        r, h = self.result, self.true_height
        planted = (h >= min_height) & r.ok
        found = r.burr & planted
        rel = np.abs(r.height[found] - h[found]) / h[found]
        # the corner cutter rolls about the vertex: its centre is r from the nearest nominal face
        err = np.abs(self.surface_distance()[r.ok] - r.radius)
        return {"mesh": self.name, "edge": self.region.name, "edge_length_mm": self.region.length,
                "angle_deg": self.angle_deg, "sections": int(len(h)), "ok": int(r.ok.sum()),
                "planted_sections": int(planted.sum()), "found": int(found.sum()),
                "height_rel_err_median": float(np.median(rel)) if len(rel) else None,
                "height_rel_err_max": float(rel.max()) if len(rel) else None,
                "centre_to_surface_err_max_um": float(1e3 * err.max()) if len(err) else None,
                "timings": dict(r.timings)}

    def __repr__(self):
        return (f"EdgeRun({self.name!r}, {self.region!r}, angle={self.angle_deg:.1f} deg, "
                f"{self.result!r})")

def pick_edge(mesh, angle_deg=60.0, min_length=20.0, straightness=0.999, right_angle_tol=5.0):
    """The longest straight, convex, right-angled sharp edge of a mesh (a machined edge).

    Returns
    -------
    region : sections.Region
    angle : float
        Its interior angle (deg).

    Raises
    ------
    DataError
        No edge qualifies.
    """

    for region in sharp_edges(mesh, angle_deg):
        if region.length < min_length:
            continue
        chord = np.linalg.norm(region.path[-1] - region.path[0])
        if chord < straightness * region.length:
            continue
        try:
            convex, angle = edge_geometry(mesh, region)
        except DataError:
            continue
        if convex and abs(angle - 90.0) <= right_angle_tol:
            return region, angle
    raise DataError(None, f"no straight convex right-angle edge longer than {min_length} mm")

def run_edge_case(name, step=1.0, height=None, width=0.5, margin=4.0, window=(-3.0, 3.0),
                  lead=20.0, radius=3.0, rng=0, progress=None):
    """A bundled CAD mesh: plant a bead along its longest machined edge, scan and sweep it.

    Parameters
    ----------
    name : str
        File in ``data/cad`` (units from :data:`deburr_lab.sections.KNOWN_UNITS`).
    step : float
        Section spacing along the edge (mm).
    height : callable(s) -> (K,) float, optional
        Bead height along the edge (default ``0.3 + 0.1 sin(2 pi s / 40)`` mm).
    width : float
        Bead width (mm).
    margin : float
        Sections and bead stop this far (mm) from the edge's ends, where the section plane
        meets the neighbouring faces.
    window, lead, radius, rng, progress : see :func:`sweep`.

    Returns
    -------
    EdgeRun
    """

    gen = np.random.default_rng(rng)
    scan_rng, sweep_rng = gen.spawn(2)
    mesh = load_mesh(data_file("cad", name))
    region, angle = pick_edge(mesh)
    if height is None:
        def height(s):
            return 0.3 + 0.1 * np.sin(2.0 * np.pi * np.asarray(s) / 40.0)
    burred, truth = mesh_burrs.plant_edge_burrs(mesh, region, height, width, margin=margin)
    frames = section_frames(region, step)
    s = np.arange(len(frames)) * step
    inside = (s >= margin + step) & (s <= region.length - margin - step)
    frames, s = frames[inside], s[inside]
    if len(s) == 0:
        raise DataError(None, f"{name}: edge {region.name} is too short for margin {margin} mm")
    poses = sensor_mod.sensor_poses(frames)
    scanned = sensor_mod.scan_mesh(burred, poses, sensor_mod.LJX8080, rng=scan_rng)
    scan = scanned.scan
    x, z, valid = np.asarray(scan.x), np.asarray(scan.z), np.asarray(scan.valid)
    result = sweep(x, z, valid, scanned.poses, models="corner", s=s, window=window, lead=lead,
                   tool_radius=radius, rng=sweep_rng, progress=progress)
    return EdgeRun(name=name, mesh=mesh, burred=burred, region=Region("edge", region.path,
                   region.up, region.name), angle_deg=angle, truth=truth, s=s, frames=frames,
                   poses=scanned.poses, x=x, z=z, valid=valid, result=result,
                   true_height=truth.height_at(s))
