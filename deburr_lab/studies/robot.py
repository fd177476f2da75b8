"""Simulated burred parts taken from burrs to a checked robot path (issue 15 requirement 3).

Four cases, each returning a :class:`RobotCase` with the path, its gouge/holder check against
the nominal part and the simulated removal of the burr volume:

- :func:`plate_case` - a plate with parting-line flash along a curved line (0.3-1.4 mm high:
  two passes) and a gate stub (bow loop, three passes), burrs given by their planted truth, end
  placement. No scan: fast, for the tests.
- :func:`fork_flash_case` - the fork blade of :mod:`deburr_lab.sim.fork` with flash on a stretch of
  its parting line: simulated LJ-X8080 scan, per-section RANSAC and burr test
  (:func:`deburr_lab.sweep.sweep`), :func:`~deburr_lab.robot.build.spans_from_sweep`, the
  in-plane flank placement ("across").
- :func:`edge_case` - a bead on a machined edge of a bundled CAD mesh (planted truth), the end
  face rolling over the edge in three passes, face to face.
- :func:`fork_gate_case` - the 3 mm gate stub on the fork crown (:func:`deburr_lab.studies.fork.run_gate_case`),
  scanned along a bow, the footprint from the burr sections, a bow loop over it, end placement.

(Case runners: they could move to :mod:`deburr_lab.studies` with the other case studies.)
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.io.mesh import load_mesh
from deburr_lab.paths import data_file
from deburr_lab.robot.build import build_toolpath, spans_from_sweep
from deburr_lab.robot.collision import check_path
from deburr_lab.robot.modifiers import bow_over
from deburr_lab.robot.path import BurrSpan
from deburr_lab.robot.removal import simulate_removal
from deburr_lab.robot.tool import Cutter
from deburr_lab.sim import mesh_burrs
from deburr_lab.sim.fork import ForkBlade
from deburr_lab.studies import fork as fork_study
from deburr_lab.studies.edge import pick_edge

__all__ = ["RobotCase", "plate_case", "fork_flash_case", "fork_gate_case", "edge_case",
           "check_case"]


@dataclass(frozen=True, repr=False)
class RobotCase:
    """A burred part, the path built for it and the two checks.

    Attributes
    ----------
    name : str
    nominal, burred : trimesh.Trimesh
    spans : list of BurrSpan
    path : RobotPath
    collision : CollisionReport
    removal : RemovalReport
    seconds : dict
        CPU seconds per stage.
    detail : dict
        Case-specific numbers (detection against truth, ...).
    """

    name: str
    nominal: object
    burred: object
    spans: list
    path: object
    collision: object
    removal: object
    seconds: dict
    detail: dict = field(default_factory=dict)

    def summary(self):
        c, r = self.collision, self.removal
        return {"case": self.name, "burrs": len(self.spans), "rows": len(self.path),
                "cut_rows": self.path.n_cut, "path_mm": float(self.path.s[-1]),
                "max_penetration_mm": c.max_penetration, "gouge_tol_mm": c.gouge_tol,
                "gouge_ok": bool(c.ok), "holder_rows": int(len(c.holder_rows)),
                "burr_mm3": r.before_mm3, "removed_mm3": r.removed_mm3, "left_mm3": r.left_mm3,
                "removed_pct": r.removed_pct, "max_left_mm": r.max_left_mm,
                "seconds": dict(self.seconds), **self.detail}

    def __repr__(self):
        s = self.summary()
        return (f"RobotCase({self.name!r}: {s['burrs']} burrs, {s['rows']} rows, removed "
                f"{s['removed_pct']:.2f} %, max penetration {s['max_penetration_mm']:.4f} mm, "
                f"holder rows {s['holder_rows']})")


def check_case(name, nominal, burred, spans, cutter, options=None, detail=None, seconds=None,
               pitch=0.05):
    """Build the path of ``spans`` and run both checks; returns a :class:`RobotCase`."""
    seconds = dict(seconds or {})
    t = time.process_time()
    path = build_toolpath(spans, cutter, options)
    seconds["path"] = time.process_time() - t
    t = time.process_time()
    collision = check_path(path, nominal, cutter)
    seconds["collision"] = time.process_time() - t
    t = time.process_time()
    removal = simulate_removal(burred, nominal, path, cutter, pitch=pitch)
    seconds["removal"] = time.process_time() - t
    return RobotCase(name, nominal, burred, list(spans), path, collision, removal, seconds,
                     dict(detail or {}))


def plate_case(length=55.0, stub_radius=3.0, rng=0, pitch=0.05):
    """A plate (80 x 50 x 10 mm) with flash along a curved line and a gate stub; end placement.

    The flash runs ``length`` mm along x (a sine in y), its height 0.3 -> 1.4 mm (seeded
    +/- 5 % jitter), 0.5 mm wide; the stub is ``stub_radius`` in radius and 2.5 mm high. The
    spans are the planted truth: contacts on the top face under the burrs, normal +z.
    """
    import trimesh

    gen = np.random.default_rng(rng)
    plate = trimesh.creation.box(extents=(80.0, 50.0, 10.0))
    top = 5.0
    x = np.linspace(-30.0, -30.0 + length, max(int(round(length / 0.25)), 2) + 1)
    path = np.column_stack([x, 5.0 * np.sin(x / 15.0) + 8.0, np.full_like(x, top)])
    tangent = np.gradient(path, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    up = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    across = np.cross(up, tangent)
    height = np.linspace(0.3, 1.4, len(x)) * (1 + 0.05 * gen.uniform(-1, 1, len(x)))
    width = np.full(len(x), 0.5)
    fins, _ = mesh_burrs.fin_along(path, up, across, height, width)
    stub_centre = np.array([20.0, -12.0, top])
    stub, _ = mesh_burrs.stub(stub_centre, [0.0, 0.0, 1.0], radius=stub_radius, height=2.5)
    burred = mesh_burrs.plant(plate, fins + [stub])
    # the fin's cross-section above the face: a trapezoid 0.5 mm wide at its root, 0.3 at its top
    area = 0.5 * (0.5 + 0.3) * height
    fin_span = BurrSpan(path, up, tangent, height, area, burr_id=0, edge=0)
    ring = np.linspace(0.0, 2.0 * np.pi, 32, endpoint=False)
    footprint = stub_centre + stub_radius * np.column_stack([np.cos(ring), np.sin(ring), 0 * ring])
    cutter = Cutter(placement="end")
    gate_span = bow_over(footprint, [0.0, 0.0, 1.0], 2.5, cutter.radius, burr_id=1, edge=1)
    # the stub is a 32-gon prism: its volume above the face, the removal's known answer
    detail = {"stub_mm3_truth": float(16 * stub_radius ** 2 * np.sin(np.pi / 16) * 2.5)}
    return check_case("plate", plate, burred, [fin_span, gate_span], cutter, detail=detail,
                      pitch=pitch)


def fork_flash_case(start=100.0, stop=130.0, step=1.0, rng=0, pitch=0.05, options=None,
                    placement="across"):
    """Flash on a stretch of the fork's parting line: scan, sweep, spans, flank path, checks.

    ``placement`` "across" (the in-plane flank, axis across the section) keeps the holder clear
    here; the brief's "flank" (axis along the path) puts the 22 mm holder 7.45 mm into the blade
    on every row of the 100-130 mm stretch and gouges 0.059 mm (docs/robot.md, "Placements").

    The flash (0.5-0.9 mm high, :func:`deburr_lab.studies.fork.default_flash_height`'s profile) is
    planted on one parting line only, between ``start + 3`` and ``stop - 3`` mm of arc length,
    so the whole burr lies inside the scanned stretch.
    """
    seconds = {}
    t = time.process_time()

    def flash(s):
        s = np.asarray(s, dtype=float)
        inside = (s > start + 3.0) & (s < stop - 3.0)
        return np.where(inside, 0.6 + 0.3 * np.sin(2.0 * np.pi * s / 90.0), 0.0)

    case = fork_study.fork_case(step=step, start=start, stop=stop, flash_height=flash, both_sides=False)
    run = fork_study.run_case(case=case, rng=rng)
    seconds["scan_and_sweep"] = time.process_time() - t
    spans = spans_from_sweep(run.result)
    s = run.summary()
    detail = {"sections": s["sections"], "burr_sections_found": s["found"],
              "burr_sections_planted": s["planted_sections"], "false_alarms": s["false_alarms"],
              "height_rel_err_max": s["height_rel_err_max"], "model": s["model"]}
    return check_case("fork-flash", case.nominal, case.mesh, spans, Cutter(placement=placement),
                      options, detail, seconds, pitch)


def fork_gate_case(rng=0, pitch=0.05, options=None):
    """The fork crown's gate stub: bow scan, sweep, footprint, bow loop (end placement), checks.

    The footprint is read from the burr sections: each holds the stub's chord, whose length is
    the burr's cross-section area over its height (a flat-topped stub), centred on the section's
    contact and along the section's local x.
    """
    seconds = {}
    t = time.process_time()
    gate = fork_study.run_gate_case(rng=rng)
    seconds["scan_and_sweep"] = time.process_time() - t
    r = gate.result
    hit = r.burr & r.ok
    chord = r.area[hit] / r.height[hit]
    x_axis = gate.frames[hit, :3, 0]
    footprint = np.vstack([r.contact[hit] + 0.5 * chord[:, None] * x_axis,
                           r.contact[hit] - 0.5 * chord[:, None] * x_axis])
    normal = np.mean(r.normal[hit], axis=0)
    normal /= np.linalg.norm(normal)
    height = float(np.median(r.height[hit]))
    cutter = Cutter(placement="end")
    span = bow_over(footprint, normal, height, cutter.radius, burr_id=0, edge=0)
    nominal = ForkBlade().mesh()
    s = gate.summary()
    detail = {"sections": s["sections"], "crossing_found": s["found"], "crossing": s["crossing"],
              "false_alarms": s["false_alarms"], "height_rel_err_max": s["height_rel_err_max"],
              "footprint_mm": float(np.max(np.linalg.norm(footprint - footprint.mean(0), axis=1)))}
    return check_case("fork-gate", nominal, gate.mesh, [span], cutter, options, detail, seconds,
                      pitch)


def edge_case(name="featuretype.STL", height=0.3, width=0.5, margin=4.0, roll=True, pitch=0.05):
    """A bead on the longest straight, square, convex machined edge of a bundled CAD mesh.

    The bead (:func:`deburr_lab.sim.mesh_burrs.plant_edge_burrs`) is given by its planted truth:
    contacts on the edge, the bisector as normal; with ``roll`` the cutter (end placement) rolls
    over the edge from one face to the other (``BurrSpan.roll_deg`` = 90 - half the interior
    angle), without it one pass on the bisector leaves the bead's flanks.
    """
    nominal = load_mesh(data_file("cad", name))
    region, angle = pick_edge(nominal)
    burred, truth = mesh_burrs.plant_edge_burrs(nominal, region, height, width, margin=margin)
    on = truth.height > 0
    contact = truth.path[on]
    area = 0.5 * width * truth.height[on]      # the bead's cross-section above the faces, roughly
    span = BurrSpan(contact, truth.up[on], np.gradient(contact, axis=0), truth.height[on], area,
                    burr_id=0, edge=0, roll_deg=90.0 - angle / 2.0 if roll else 0.0)
    return check_case(f"edge-{name}", nominal, burred, [span], Cutter(placement="end"),
                      detail={"edge_mm": float(region.length), "angle_deg": float(angle),
                              "roll": bool(roll)}, pitch=pitch)
