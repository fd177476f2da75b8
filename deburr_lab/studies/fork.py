"""Case study: the bicycle fork of the paper's Sec. 3 (Figs. 11, 12): flash planted on the parting
line of :class:`deburr_lab.sim.fork.ForkBlade`, a simulated LJ-X8080 scan, the sweep into a tool path and
the burr map against truth; and a gate stub on the crown covered by a bow-shaped path.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from deburr_lab import sweep as sweep_mod
from deburr_lab.cad import sensor as sensor_mod
from deburr_lab.cad.regions import gate_region
from deburr_lab.cad.sections import cut_sections, section_frames
from deburr_lab.sim import mesh_burrs
from deburr_lab.sim.fork import ForkBlade

__all__ = ['fork_case', 'ForkCase', 'default_flash_height', 'ForkRun', 'run_case', 'scan_case', 'GateRun', 'run_gate_case']


@dataclass(frozen=True)
class ForkCase:
    """The fork case study: nominal blade, the casting with flash, section stations and truth.

    Attributes
    ----------
    blade : ForkBlade
    nominal : trimesh.Trimesh
        Nominal casting (no burrs).
    mesh : trimesh.Trimesh
        Casting with the planted flash (outer surface is what a sensor sees).
    truth : list of mesh_burrs.BurrTruth
        Planted flash on each side, heights and widths along parting-line arc length.
    t : (F,) float
        Section parameters along the scanned side.
    s : (F,) float
        Parting-line arc length of each section (mm).
    frames : (F, 4, 4) float
        Section frames on the scanned side (``side = +1``).
    side : int
    """

    blade: ForkBlade
    nominal: object
    mesh: object
    truth: list
    t: np.ndarray
    s: np.ndarray
    frames: np.ndarray
    side: int = 1

    def section_params(self):
        """Exact superellipse parameters (local ``(x, z)``) of every section."""
        return self.blade.section_params(self.t)

    def true_height(self, s=None):
        """True flash height (mm) on the scanned side at arc length ``s`` (default: the sections)."""
        s = self.s if s is None else np.asarray(s, dtype=float)
        return self.truth[0].height_at(s)

    def __repr__(self):
        return (f"ForkCase(sections={len(self.s)}, s=[{self.s[0]:.1f}, {self.s[-1]:.1f}] mm, "
                f"faces={len(self.mesh.faces)}, flash={[t.name for t in self.truth]})")

    def to_dict(self):
        return {"blade": self.blade.to_dict(), "n_sections": int(len(self.s)),
                "s": self.s.tolist(), "truth": [t.to_dict() for t in self.truth]}

def default_flash_height(s, total):
    """The flash height profile of the case study (mm) along arc length ``s``.

    A 0.5 mm fin swelling to ~0.9 mm, with a clean stretch (no flash) between 40 % and 50 % of the
    parting line so the sweep must also report "no burr".
    """
    s = np.asarray(s, dtype=float)
    h = 0.6 + 0.3 * np.sin(2.0 * np.pi * s / 90.0)
    gap = (s > 0.40 * total) & (s < 0.50 * total)
    return np.where(gap, 0.0, h)

def fork_case(step=1.0, blade=None, flash_height=None, flash_width=None, both_sides=True,
              n_around=256, n_along=241, start=None, stop=None, rng=None):
    """Build the fork case: blade + crown, flash along the parting line, section frames, truth.

    Parameters
    ----------
    step : float
        Section spacing along the parting line (mm).
    blade : ForkBlade, optional
    flash_height, flash_width : callable(s) -> (N,) float, optional
        Height / base width of the flash (mm) along parting-line arc length ``s``. Defaults:
        `default_flash_height`; width ``0.5 + 0.2 cos(2 pi s / 70)`` mm.
    both_sides : bool
        Plant flash on both parting lines (a real casting has both); the sweep scans ``side = +1``.
    n_around, n_along : int
        Mesh resolution of the blade.
    start, stop : float, optional
        Arc-length range of the sections (default: clear of the crown to 2 mm before the tip).
    rng : {numpy.random.Generator, int}, optional
        Adds a small seeded jitter (+/- 5 %) to the flash heights when given; None = smooth profile.

    Returns
    -------
    ForkCase
    """

    blade = ForkBlade() if blade is None else blade
    total = float(blade.arclength([1.0])[0])
    if flash_height is None:
        def flash_height(s):
            return default_flash_height(s, total)
    if flash_width is None:
        def flash_width(s):
            return 0.5 + 0.2 * np.cos(2.0 * np.pi * np.asarray(s, dtype=float) / 70.0)
    nominal = blade.mesh(n_around, n_along)
    # flash stations: dense enough that linear interpolation of h(s) between them is < 1 um off
    t_f = np.linspace(0.0, 1.0, 1201)
    jitter = None
    if rng is not None:
        jitter = 1.0 + 0.05 * np.random.default_rng(rng).uniform(-1, 1, size=len(t_f))
    pieces, truths = [], []
    for side in ((1, -1) if both_sides else (1,)):
        F = blade.frames(t_f, side)
        s_f = blade.arclength(t_f, side)
        h = np.asarray(flash_height(s_f), dtype=float)
        if jitter is not None:
            h = h * jitter
        w = np.asarray(flash_width(s_f), dtype=float)
        meshes, truth = mesh_burrs.fin_along(F[:, :3, 3], F[:, :3, 2], F[:, :3, 0], h, w,
                                              s=s_f, kind="flash",
                                              name="flash+" if side > 0 else "flash-")
        pieces += meshes
        truths.append(truth)
    mesh = mesh_burrs.plant(nominal, pieces)
    t, s = blade.section_t(step, start, stop, side=1)
    return ForkCase(blade=blade, nominal=nominal, mesh=mesh, truth=truths, t=t, s=s,
                    frames=blade.frames(t, 1), side=1)

@dataclass(frozen=True, repr=False)
class ForkRun:
    """One run of the fork case study: scan of the burred casting, sweep, comparison with truth.

    Attributes
    ----------
    case : ForkCase
    x, z, valid : (F, M) arrays
        The simulated scan (one laser profile per section).
    poses : (F, 4, 4) float
        Profile -> part transforms of the scan (``pose @ [x, 0, z, 1]``).
    result : sweep.SweepResult
    model : str
        The model family used (chosen from the CAD sections when ``model="cad"``).
    true_height : (F,) float
        Planted flash height at each section.
    surface_distance : (F,) float
        True distance of every cutter centre to the nominal surface (mm; ``radius`` is perfect).
    residual : (K,) float
        Flash height left after the simulated removal at the truth stations ``case.truth[0].s``.
    seconds : dict
        Wall time of the stages (case, scan, sweep).
    """

    case: ForkCase
    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    poses: np.ndarray
    result: object
    model: str
    true_height: np.ndarray
    surface_distance: np.ndarray
    residual: np.ndarray
    seconds: dict

    def summary(self, min_height=0.1):
        """Numbers to report: height errors, detection counts, cutter-to-surface error, timings.

        Sections within 1 mm of a flash start/end are left out of the height statistics (there
        the fin ends inside the laser line's footprint and the planted height is ambiguous).
        """
        r, h = self.result, self.true_height
        edge = near_change(self.case.s, self.case.truth[0], 1.0)
        planted = (h >= min_height) & ~edge & r.ok
        clean = (h == 0) & ~edge & r.ok
        rel = (r.height[planted] - h[planted]) / h[planted]
        found = r.burr[planted]
        dist_err = np.abs(self.surface_distance[r.ok] - r.radius)
        return {
            "sections": int(len(h)), "ok": int(r.ok.sum()), "model": self.model,
            "planted_sections": int(planted.sum()), "found": int(found.sum()),
            "false_alarms": int(r.burr[clean].sum()), "clean_sections": int(clean.sum()),
            "height_rel_err_median": float(np.median(np.abs(rel[found]))) if found.any() else None,
            "height_rel_err_max": float(np.max(np.abs(rel[found]))) if found.any() else None,
            "centre_to_surface_err_max_um": float(1e3 * dist_err.max()) if len(dist_err) else None,
            "centre_to_surface_err_median_um": float(1e3 * np.median(dist_err)) if len(dist_err) else None,
            "residual_max_mm": float(self.residual[(self.case.truth[0].s >= self.case.s[0])
                                                   & (self.case.truth[0].s <= self.case.s[-1])].max()),
            "seconds": dict(self.seconds),
        }

    def __repr__(self):
        return f"ForkRun({self.case!r}, {self.result!r})"

def near_change(s, truth, margin):
    """(F,) bool: sections within ``margin`` mm of a station where the flash starts or stops."""
    present = truth.height > 0
    change = truth.s[1:][present[1:] != present[:-1]]
    if len(change) == 0:
        return np.zeros(len(s), bool)
    return np.min(np.abs(np.asarray(s)[:, None] - change[None, :]), axis=1) <= margin

def run_case(step=1.0, window=(-4.0, 4.0), model="cad", lead=20.0, radius=3.0, noise=None,
             rng=0, progress=None, case=None, keep=False):
    """The fork case study end to end: casting with flash -> simulated scan -> sweep -> truth.

    Parameters
    ----------
    step : float
        Section spacing along the parting line (mm).
    window : (2,) float
        Local x range of the profile that is processed (the scan centred on the parting line,
        Fig. 4). Over +/- 4 mm a 4th-order polynomial matches the superellipse section to 1.5 um
        (the paper's own model choice for the fork, Sec. 2.2 step 3).
    model : str
        Model family, or ``"cad"``: chosen by :func:`sweep.cad_models` on the CAD sections.
    lead : float
        Laser line -> cutter distance along the path (mm, Fig. 10).
    radius : float
        Cutter radius (mm; the paper's 6 mm end mill).
    noise : float, optional
        Sensor noise sigma (mm) passed to the sensor model when it takes one.
    rng : {numpy.random.Generator, int}, optional
    progress : bool or None
    case : ForkCase, optional
        Reuse a built case (its ``step`` wins).
    keep : bool
        Keep per-section pipeline results (for figures).

    Returns
    -------
    ForkRun
    """
    import time


    gen = np.random.default_rng(rng)
    scan_rng, sweep_rng = gen.spawn(2)
    t0 = time.perf_counter()
    case = fork_case(step=step) if case is None else case
    t1 = time.perf_counter()
    x, z, valid, poses = scan_case(case, rng=scan_rng, noise=noise)
    t2 = time.perf_counter()
    # paper step 1: the family comes from the CAD (nominal) sections over the sensor's window
    if model == "cad":

        cad = cut_sections(case.nominal, case.frames[:: max(1, len(case.frames) // 5)],
                           half_width=max(abs(window[0]), abs(window[1])) + 1.0, split=False)
        model, _ = sweep_mod.cad_models(cad, window=window)
    t_select = time.perf_counter()
    result = sweep_mod.sweep(x, z, valid, poses, models=model, s=case.s, lead=lead,
                             tool_radius=radius, window=window, rng=sweep_rng, progress=progress,
                             keep=keep)
    t3 = time.perf_counter()
    dist = np.full(len(case.s), np.nan)
    dist[result.ok] = case.blade.nominal_distance(result.position[result.ok], case.t[result.ok])
    truth = case.truth[0]
    residual = sweep_mod.removal_residual(truth.height, truth.width, truth.s, result,
                                          surface_distance=np.nan_to_num(dist, nan=radius))
    return ForkRun(case=case, x=x, z=z, valid=valid, poses=poses, result=result, model=str(model),
                   true_height=case.true_height(), surface_distance=dist, residual=residual,
                   seconds={"case": t1 - t0, "scan": t2 - t1, "model_selection": t_select - t2,
                            "sweep": t3 - t_select})

def scan_case(case, rng=None, noise=None):
    """Simulated laser scan of the burred casting, one profile per section frame.

    Uses :func:`deburr_lab.sensor.scan_mesh` with the LJ-X8080 preset looking along each frame's
    local -z from :func:`deburr_lab.sensor.sensor_poses`.

    Returns
    -------
    x, z, valid : (F, M) arrays
    poses : (F, 4, 4) float
        Profile -> part transforms.
    """

    preset = sensor_mod.LJX8080
    if noise is not None and hasattr(preset, "__dataclass_fields__") and "noise" in preset.__dataclass_fields__:
        import dataclasses

        preset = dataclasses.replace(preset, noise=noise)
    poses = sensor_mod.sensor_poses(case.frames, standoff=getattr(preset, "standoff", 41.0))
    scanned = sensor_mod.scan_mesh(case.mesh, poses, preset, rng=rng)
    scan = scanned.scan
    return np.asarray(scan.x), np.asarray(scan.z), np.asarray(scan.valid), np.asarray(scanned.poses)

@dataclass(frozen=True, repr=False)
class GateRun:
    """A gate stub on the crown's free face, swept with a bow-shaped gate region.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        The casting with the stub.
    truth : mesh_burrs.BurrTruth
        The stub (one station: height and diameter).
    region : sections.Region
    frames, poses : (F, 4, 4) float
    offset : (F,) float
        Distance (mm) of the stub's axis from each section plane.
    true_height : (F,) float
        Stub height where the section plane cuts the stub (``offset < radius``), else 0.
    result : sweep.SweepResult
    """

    mesh: object
    truth: object
    region: object
    frames: np.ndarray
    poses: np.ndarray
    offset: np.ndarray
    true_height: np.ndarray
    result: object

    def summary(self, edge=0.3):
        """Detection and height numbers; sections within ``edge`` mm of the stub's rim are left out."""
        r, h = self.result, self.true_height
        radius = self.truth.width[0] / 2.0
        crossing = (self.offset < radius - edge) & r.ok
        clear = (self.offset > radius + edge) & r.ok
        rel = np.abs(r.height[crossing] - h[crossing]) / h[crossing]
        return {"sections": int(len(h)), "ok": int(r.ok.sum()),
                "crossing": int(crossing.sum()), "found": int(r.burr[crossing].sum()),
                "clear": int(clear.sum()), "false_alarms": int(r.burr[clear].sum()),
                "height_rel_err_max": float(rel.max()) if len(rel) else None}

    def __repr__(self):
        return f"GateRun({self.region!r}, {self.result!r})"

def run_gate_case(blade=None, radius=4.0, height=3.0, size=(16.0, 14.0), pass_step=3.5,
                  step=0.5, window=(-8.0, 8.0), rng=0, progress=None):
    """Gate stub on the crown's free face (paper Fig. 2c): plant, scan along a bow, sweep.

    The crown's free face is the plane ``Z = -crown_size[2]`` (outward normal -Z); a cylinder
    stub of ``radius`` stands ``height`` mm proud at its centre. The sensor follows a
    back-and-forth region over ``size`` mm (:func:`deburr_lab.sections.gate_region`), sections
    every ``step`` mm, and the flat face is the model ("line").

    Returns
    -------
    GateRun
    """

    blade = ForkBlade() if blade is None else blade
    gen = np.random.default_rng(rng)
    scan_rng, sweep_rng = gen.spawn(2)
    face = np.array([0.0, 0.0, -float(blade.crown_size[2])])
    normal = np.array([0.0, 0.0, -1.0])
    piece, truth = mesh_burrs.stub(face, normal, radius, height, name="gate")
    mesh = mesh_burrs.plant(blade.mesh(), [piece])
    region = gate_region(centre=face, size=size, step=pass_step, normal=normal,
                         direction=(1.0, 0.0, 0.0))
    frames = section_frames(region, step)
    poses = sensor_mod.sensor_poses(frames)
    scanned = sensor_mod.scan_mesh(mesh, poses, sensor_mod.LJX8080, rng=scan_rng)
    scan = scanned.scan
    x, z, valid = np.asarray(scan.x), np.asarray(scan.z), np.asarray(scan.valid)
    offset = np.abs(np.einsum("ij,ij->i", face - frames[:, :3, 3], frames[:, :3, 1]))
    true_height = np.where(offset < radius, height, 0.0)
    result = sweep_mod.sweep(x, z, valid, scanned.poses, models="line", window=window,
                             rng=sweep_rng, progress=progress, step=step)
    return GateRun(mesh=mesh, truth=truth, region=region, frames=frames, poses=scanned.poses,
                   offset=offset, true_height=true_height, result=result)
