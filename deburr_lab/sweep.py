"""The 3D sweep: scanned sections -> per-section fit, burrs, cutter -> one tool path in the part frame.

The sections go through the engine as one batch (:func:`deburr_lab.engine.run`): the model
chosen from the CAD section (paper step 1, :func:`cad_models`), RANSAC on each scanned profile
seeded with the previous section's model (tracking), the oriented burr test. The sweep then
keeps one cutter pose per section: at the middle of the tallest burr, or at the region's path
point (local ``x = x_path``) where the section has no burr, so the path is continuous along the
region; the pose is placed on the model at the profile point nearest that x (foot ``p - d n``,
centre ``foot + r n``), for every section at once (a corner: rolled around its vertex by
:func:`deburr_lab.toolpath.cutter_path`). The in-plane poses are then mapped to the part frame,
all sections at once:

- a profile point ``(x, z)`` is the part point ``pose @ hand_eye @ [x, 0, z, 1]``, where ``pose``
  is the robot flange pose at the scan and ``hand_eye`` the sensor -> flange transform (identity:
  ``pose`` is the sensor pose itself, as :func:`deburr_lab.cad.sensor.sensor_poses` gives);
- ``mode="flank"``: position = cutter centre ``foot + r n``, tool axis = the path tangent (the
  profile frame's y, Fig. 7b); ``mode="end"``: position = the contact point, axis = ``n`` (Fig. 7a).

Lead distance (Fig. 10): the spindle trails the laser line by ``lead`` mm along the path, so the
cutter works on section ``k`` while the laser scans section ``k + lead_steps``
(``lead_steps = ceil(lead / step)``). The exported path says it explicitly: column ``cut_step`` is
the scan index at which the cutter reaches each row (``section + lead_steps``); a section's fit
is always finished before its cut (``lead_steps >= 1``) as long as ``lead >= step``.

CSV export (:meth:`SweepResult.to_csv`): columns ``x, y, z, i, j, k`` (position, tool axis) first,
then ``nx, ny, nz`` (contact normal), ``section, s_mm, cut_step, burr, engaged, height_mm``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from deburr_lab.engine.batch import Batch
from deburr_lab.engine.options import Options
from deburr_lab.engine.stages import run
from deburr_lab.errors import DataError
from deburr_lab.seeds import Seeds
from deburr_lab.selection.select import select_model
from deburr_lab.toolpath.cutter import cutter_path, offset
from deburr_lab.toolpath.geometry import is_corner

__all__ = ['SweepResult', 'SectionResult', 'sweep', 'cad_models', 'to_part', 'removal_residual', 'CSV_COLUMNS']


CSV_COLUMNS = ("x", "y", "z", "i", "j", "k", "nx", "ny", "nz", "section", "s_mm", "cut_step",
               "burr", "engaged", "height_mm")

def to_part(poses, points, hand_eye=None):
    """Map profile points ``(x, z)`` (one per pose) to the part frame.

    Parameters
    ----------
    poses : (F, 4, 4) float
        Flange poses (or sensor poses when ``hand_eye`` is None).
    points : (F, 2) float
        One profile point per pose.
    hand_eye : (4, 4) float, optional
        Sensor -> flange transform.

    Returns
    -------
    (F, 3) float
    """
    T = _sensor_poses(poses, hand_eye)
    p = np.asarray(points, dtype=float)
    return T[:, :3, 0] * p[:, :1] + T[:, :3, 2] * p[:, 1:2] + T[:, :3, 3]

def _sensor_poses(poses, hand_eye):
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise DataError(None, f"poses must be (F, 4, 4), got shape {poses.shape}")
    if hand_eye is None:
        return poses
    H = np.asarray(hand_eye, dtype=float)
    if H.shape != (4, 4) or not np.isfinite(H).all():
        raise DataError(None, f"hand_eye must be a finite (4, 4) transform, got shape {H.shape}")
    return poses @ H

@dataclass(frozen=True, repr=False)
class SweepResult:
    """A sweep's 3D tool path and per-section findings (all arrays have one row per section).

    Attributes
    ----------
    s : (F,) float
        Arc length of each section along the path (mm).
    ok : (F,) bool
        The section was processed (fit found); other rows are NaN.
    model : tuple of str
        Fitted model family per section ("" where not ok).
    burr : (F,) bool
        The burr test found a burr.
    height : (F,) float
        Height of the tallest burr segment (mm, 0 without burr).
    area : (F,) float
        Its cross-section area (mm^2).
    x_cut : (F,) float
        Local x of the cutter contact (the burr peak, or the path point).
    centre_local, normal_local : (F, 2) float
        In-plane cutter centre and contact normal ``(x, z)``.
    position, axis, normal, contact : (F, 3) float
        Tool point, unit tool axis, unit contact normal and contact point in the part frame.
    eps, inlier_ratio : (F,) float
    iterations : (F,) int
    mode : str
    radius, step, lead : float
    lead_steps : int
    engaged : (F,) bool
        Spindle engaged: burr sections widened by ``engage_margin`` mm both ways (lead-in and
        lead-out); the tool is lifted off elsewhere.
    tracking : dict
        ``{family: {"warm": n, "cold": n}}``: sections fitted from the previous section's model
        and from scratch (``{}`` without tracking).
    timings : dict
        Seconds spent per stage (``fit_burr_path``, ``pose``, ``total``) and per section.
    errors : tuple of str
        Messages of the sections that failed ("" where ok).
    results : tuple
        The per-section :class:`SectionResult` (or None), when ``keep=True``.
    """

    s: np.ndarray
    ok: np.ndarray
    model: tuple
    burr: np.ndarray
    height: np.ndarray
    area: np.ndarray
    x_cut: np.ndarray
    centre_local: np.ndarray
    normal_local: np.ndarray
    position: np.ndarray
    axis: np.ndarray
    normal: np.ndarray
    contact: np.ndarray
    eps: np.ndarray
    inlier_ratio: np.ndarray
    iterations: np.ndarray
    mode: str
    radius: float
    step: float
    lead: float
    lead_steps: int
    engaged: np.ndarray = None
    timings: dict = field(default_factory=dict)
    tracking: dict = field(default_factory=dict)
    errors: tuple = ()
    results: tuple = ()

    def __len__(self):
        return len(self.s)

    @property
    def cut_step(self):
        """(F,) int: scan index at which the cutter reaches each section (Fig. 10 time shift)."""
        return np.arange(len(self.s)) + self.lead_steps

    def __repr__(self):
        return (f"SweepResult(sections={len(self.s)}, ok={int(self.ok.sum())}, "
                f"burr_sections={int(self.burr.sum())}, max_height={np.nanmax(self.height, initial=0):.3f} mm, "
                f"mode={self.mode!r}, radius={self.radius:g}, lead={self.lead:g} mm "
                f"({self.lead_steps} steps), total={self.timings.get('total', float('nan')):.2f} s)")

    def table(self):
        """The exported path as an ``(F, 15)`` float array in :data:`CSV_COLUMNS` order."""
        return np.column_stack([self.position, self.axis, self.normal,
                                np.arange(len(self.s)), self.s, self.cut_step,
                                self.burr.astype(float), self.engaged.astype(float), self.height])

    def to_csv(self, path, only_ok=True):
        """Write the 3D path as CSV (header :data:`CSV_COLUMNS`); returns the path.

        Rows of failed sections are left out when ``only_ok`` (the robot skips them).
        """
        path = Path(path)
        rows = self.table()
        if only_ok:
            rows = rows[self.ok]
        path.parent.mkdir(parents=True, exist_ok=True)
        fmt = ["%.6f"] * 9 + ["%d", "%.6f", "%d", "%d", "%d", "%.6f"]
        np.savetxt(path, rows, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt=fmt)
        return path

    def burr_map(self):
        """Points and heights for a 3D burr map: ``(contact (F, 3), height (F,))`` of ok rows."""
        return self.contact[self.ok], np.where(self.burr, self.height, 0.0)[self.ok]

    def to_dict(self):
        def clean(a):
            return [None if not np.isfinite(v) else float(v) for v in np.ravel(a)]
        return {"n_sections": int(len(self.s)), "ok": self.ok.astype(int).tolist(),
                "model": list(self.model), "burr": self.burr.astype(int).tolist(),
                "height_mm": clean(self.height), "s_mm": clean(self.s),
                "position": [clean(p) for p in self.position],
                "axis": [clean(p) for p in self.axis], "mode": self.mode,
                "radius": self.radius, "step": self.step, "lead": self.lead,
                "lead_steps": self.lead_steps, "engaged": self.engaged.astype(int).tolist(),
                "timings": dict(self.timings), "tracking": dict(self.tracking),
                "errors": list(self.errors)}

def _section_models(models, n):
    if models is None:
        return ["line"] * n
    if isinstance(models, str) or isinstance(models, type):
        return [models] * n
    models = list(models)
    if len(models) != n:
        raise DataError(None, f"need one model per section ({n}), got {len(models)}")
    return models

def sweep(x, z, valid, poses, *, models="line", s=None, eps="auto", sensor=None, tool_radius=3.0,
          mode="flank", hand_eye=None, lead=0.0, step=None, x_path=0.0, window=None,
          threshold=None, track=True, keep=False, rng=None, progress=None, pose_step=0.02,
          decimate=1, engage_margin=1.0):
    """Process a scanned sweep section by section and chain the cutter poses into a 3D path.

    Parameters
    ----------
    x, z : (F, M) float
        Scanned profiles (one row per section), mm; z NaN at dropouts (``io.Scan.x/z``).
    valid : (F, M) bool or None
        Rows with a measurement (default: finite z).
    poses : (F, 4, 4) float
        Flange poses at each scan (sensor poses when ``hand_eye`` is None).
    models : str or CurveModel class or sequence, optional
        Model family for all sections, or one per section (e.g. from :func:`cad_models`).
    s : (F,) float, optional
        Arc length of the sections (default: cumulative distance between pose origins).
    eps, sensor, threshold : optional
        The engine's options (:class:`deburr_lab.engine.Options`; sensor in profile
        coordinates).
    tool_radius : float
        Cutter radius (mm).
    mode : {"flank", "end"}
    hand_eye : (4, 4) float, optional
        Sensor -> flange transform.
    lead : float
        Distance (mm) the cutter trails the laser line (Fig. 10).
    step : float, optional
        Section spacing for ``lead_steps`` (default: the median spacing of ``s``).
    x_path : float
        Local x of the region's path in the profile (where to place the cutter without burr).
    window : (2,) float, optional
        Keep only rows with ``window[0] <= x <= window[1]`` (the scan centred on the burr, Fig. 4).
    track : bool
        Seed every fit with the previous section's model (the rules of
        :class:`deburr_lab.fit.Tracker` per family: warm start, cold start when the section
        changed, threshold kept from the first cold fit).
    keep : bool
        Keep a :class:`SectionResult` per section in ``results``.
    rng : {numpy.random.Generator, int}, optional
        Section ``k`` uses child ``k`` of ``default_rng(rng).spawn(F)``.
    progress : bool, None or deburr_lab.progress.Reporter
        Progress (:func:`deburr_lab.progress.progress_bar`; None: a tqdm bar only on a terminal,
        for more than 20 sections).
    pose_step : float
        Contour sampling (mm) of a corner's cutter placement.
    decimate : int
        Use every ``decimate``-th valid point of a profile (1 = all).
    engage_margin : float
        Lead-in / lead-out (mm of path) around burr sections where the spindle is engaged.

    Returns
    -------
    SweepResult
    """
    t_start = time.perf_counter()
    x, z, valid, T = _arrays(x, z, valid, poses, hand_eye)
    F = x.shape[0]
    if mode not in ("flank", "end"):
        raise DataError(None, f"mode must be 'flank' or 'end', got {mode!r}")
    if not (tool_radius > 0):
        raise DataError(None, f"tool radius must be > 0 mm, got {tool_radius!r}")
    if not (lead >= 0):
        raise DataError(None, f"lead must be >= 0 mm, got {lead!r}")
    s, step = _stations(T, s, step)
    lead_steps = int(math.ceil(lead / step - 1e-9)) if lead > 0 else 0
    valid = _rows_used(x, valid, window, decimate)
    names = [getattr(m, "name", m) for m in _section_models(models, F)]
    options = Options(eps=eps, sensor=sensor, threshold=threshold, tool_radius=tool_radius,
                      mode=mode, step=pose_step,
                      levels=False)      # each section's model is the CAD's: a plateau is a burr
    batch = Batch.from_arrays(x, z, valid)
    t_loop = time.perf_counter()
    res = run(batch, names, options=options, seeds=Seeds.spawned(rng, F), track=track,
              progress=progress)
    burr, height, area, target = _tallest(res, float(x_path))
    feet, normals, centres = _poses(res, target, float(tool_radius), mode, pose_step)
    ok = res.ok & np.isfinite(feet).all(axis=1)
    errors = ["" if res.ok[k] else res.reason[k] for k in range(F)]
    for k in np.flatnonzero(res.ok & ~ok).tolist():
        errors[k] = "no cutter pose at the target (the fitted contour does not reach it there)"
    burr &= ok
    height = np.where(ok, height, 0.0)
    area = np.where(ok, area, 0.0)
    x_cut = np.where(ok, target, np.nan)
    nan2 = np.full((F, 2), np.nan)
    feet, normals, centres = (np.where(ok[:, None], a, nan2) for a in (feet, normals, centres))
    t_pose = time.perf_counter()
    contact = to_part(T, feet)
    centre3 = to_part(T, centres)
    n3 = T[:, :3, 0] * normals[:, :1] + T[:, :3, 2] * normals[:, 1:2]
    if mode == "flank":
        position, axis = centre3, T[:, :3, 1].copy()
    else:
        position, axis = contact, n3.copy()
    axis[~ok] = np.nan
    engaged = _engaged(burr, ok, int(math.ceil(engage_margin / step - 1e-9))
                       if engage_margin > 0 else 0)
    nv = np.maximum(batch.n_valid, 1)
    ratio = np.where(ok, res.n_inliers / nv, np.nan)
    results = _section_results(res, ok, burr, height, area, x_cut, feet, normals, centres) \
        if keep else ()
    t_end = time.perf_counter()
    timings = {"setup": t_loop - t_start, "fit_burr_path": t_pose - t_loop,
               "pose_to_part": t_end - t_pose, "total": t_end - t_start,
               "per_section_ms": 1e3 * (t_end - t_start) / F}
    return SweepResult(s=s, ok=ok, model=tuple(str(m) if o else "" for m, o in zip(res.model, ok)),
                       burr=burr, height=height, area=area, x_cut=x_cut, centre_local=centres,
                       normal_local=normals, position=position, axis=axis, normal=n3,
                       contact=contact, eps=np.where(ok, res.found.eps, np.nan),
                       inlier_ratio=ratio, iterations=np.where(ok, res.iterations, 0),
                       mode=mode, radius=float(tool_radius), step=float(step), lead=float(lead),
                       lead_steps=lead_steps, engaged=engaged, timings=timings,
                       tracking=res.tracking() if track else {}, errors=tuple(errors),
                       results=results)

def _arrays(x, z, valid, poses, hand_eye):
    """The sweep's (F, M) rows and sensor poses, checked."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    z = np.atleast_2d(np.asarray(z, dtype=float))
    if x.shape != z.shape:
        raise DataError(None, f"x and z must have the same (F, M) shape, got {x.shape}, {z.shape}")
    F = x.shape[0]
    if F == 0 or x.shape[1] == 0:
        raise DataError(None, "the sweep has no sections (empty scan)")
    valid = np.isfinite(z) if valid is None else np.asarray(valid, dtype=bool) & np.isfinite(z)
    if valid.shape != x.shape:
        raise DataError(None, f"valid must be (F, M) = {x.shape}, got {valid.shape}")
    poses = np.asarray(poses, dtype=float)
    if poses.shape != (F, 4, 4):
        raise DataError(None, f"need one (4, 4) pose per section: expected ({F}, 4, 4), "
                              f"got {poses.shape}")
    if not np.isfinite(poses).all():
        raise DataError(None, "poses contain NaN or inf")
    return x, z, valid, _sensor_poses(poses, hand_eye)

def _stations(T, s, step):
    """Arc length of each section along the path (default: between the pose origins) and the
    section step (default: its median spacing)."""
    F = T.shape[0]
    if s is None:
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1))])
    s = np.asarray(s, dtype=float)
    if s.shape != (F,):
        raise DataError(None, f"s must have one value per section ({F}), got {s.shape}")
    if step is None:
        step = float(np.median(np.diff(s))) if F > 1 else 1.0
    if not step > 0:
        raise DataError(None, f"section step must be > 0 mm, got {step!r}")
    return s, step

def _rows_used(x, valid, window, decimate):
    """The valid rows inside ``window``, every ``decimate``-th of each section."""
    if int(decimate) < 1:
        raise DataError(None, f"decimate must be >= 1, got {decimate!r}")
    if window is not None:
        lo, hi = sorted(float(v) for v in window)
        valid = valid & (x >= lo) & (x <= hi)
    if decimate > 1:
        rank = np.cumsum(valid, axis=1) - 1
        valid = valid & (rank % int(decimate) == 0)
    return valid

def _engaged(burr, ok, margin):
    """Burr sections widened by ``margin`` sections both ways (lead-in and lead-out), fitted."""
    engaged = burr.copy()
    for shift in range(1, margin + 1):
        engaged[shift:] |= burr[:-shift]
        engaged[:-shift] |= burr[shift:]
    return engaged & ok

@dataclass(frozen=True, repr=False)
class SectionResult:
    """What the sweep keeps of one section (``keep=True``).

    Attributes
    ----------
    model_name : str
    model : CurveModel
        The fitted nominal boundary (profile coordinates).
    fit : RansacResult or CornerResult
    inlier : (M,) bool
        Fit inliers per profile row.
    burrs : burrs.BurrResult
        Per profile row (``mask``, ``distance``) with the burr segments.
    burr : bool
    height, area, x_cut : float
        Tallest burr segment and the local x where the cutter touches.
    pose : tuple of (2,) arrays or None
        In-plane ``(foot, normal, centre)`` of the cutter.
    toolpath : ToolPath or None
        The cutter path over the burr segments (:func:`deburr_lab.toolpath.cutter_path`).
    """

    model_name: str
    model: object
    fit: object
    inlier: np.ndarray
    burrs: object
    burr: bool
    height: float
    area: float
    x_cut: float
    pose: tuple | None
    toolpath: object = None

    def __repr__(self):
        return (f"SectionResult(model={self.model_name!r}, burr={self.burr}, "
                f"height={self.height:.4f} mm, x_cut={self.x_cut:.3f})")

def _section_results(res, ok, burr, height, area, x_cut, feet, normals, centres):
    """A :class:`SectionResult` per section (None where the section failed)."""
    out = []
    for k in range(len(res)):
        if not ok[k]:
            out.append(None)
            continue
        prof = res.profile(k)
        out.append(SectionResult(prof.model_name, prof.model, prof.fit, prof.inlier, prof.burrs,
                                 bool(burr[k]), float(height[k]), float(area[k]),
                                 float(x_cut[k]), (feet[k], normals[k], centres[k]),
                                 prof.toolpath))
    return tuple(out)

def _tallest(res, x_path):
    """Per section ``(burr, height, area, x target)``: the tallest burr segment of a section with
    a burr (the first of equal ones) and the middle of its x range, else the path point.

    The cutter aims at the middle of the segment's x-range, not at its highest point: on a
    flat-topped fin the highest point wanders across the top with the noise, and the path would
    zigzag by the fin's width from section to section.
    """
    n = len(res)
    t = res.found.segments
    burr = np.zeros(n, dtype=bool)
    height, area = np.zeros(n), np.zeros(n)
    target = np.full(n, x_path)
    if len(t):
        present = res.found.present[t.profile] & res.ok[t.profile]
        # the tallest segment of each profile: sort by (profile, -height, order), take the first
        order = np.lexsort((np.arange(len(t)), -t.height, t.profile))
        first = order[np.r_[True, t.profile[order][1:] != t.profile[order][:-1]]]
        first = first[present[first]]
        p = t.profile[first]
        burr[p] = True
        height[p] = t.height[first]
        area[p] = t.area[first]
        target[p] = 0.5 * (t.x_start[first] + t.x_end[first])
    return burr, height, area, target

def _poses(res, target, radius, mode, pose_step):
    """In-plane ``(foot, normal, centre)`` (F, 2) of every section's cutter at its target x
    (NaN where there is none): on the model at the profile point nearest the target (the model's
    foot ``p - d n`` of that point, the normal turned to the sensor); a corner rolled around its
    vertex by :func:`deburr_lab.toolpath.cutter_path` on the points near the target."""
    batch = res.batch
    n = len(res)
    feet = np.full((n, 2), np.nan)
    normals = np.full((n, 2), np.nan)
    centres = np.full((n, 2), np.nan)
    nearest = batch.nearest(target)
    for name, backend in res.backends.items():
        mine = np.flatnonzero(res.ok & (res.model == name))
        if mine.size == 0:
            continue
        if is_corner(res.model_of(int(mine[0]))):
            for k in mine.tolist():
                feet[k], normals[k], centres[k] = _corner_pose(res, k, target[k], radius, mode,
                                                               pose_step)
            continue
        j = nearest[mine]
        p = batch.points[mine, j]
        sign = res.sign[mine].astype(float)
        d = sign * res.packed_distance[mine, j]          # the model's own residual
        own = backend.normals(batch, mine, j)
        foot = p - d[:, None] * own
        nrm = sign[:, None] * own
        length = np.hypot(nrm[:, 0], nrm[:, 1])
        good = np.isfinite(foot).all(axis=1) & (length > 0)
        nrm = nrm / np.where(length > 0, length, 1.0)[:, None]
        _, centre = offset(foot, nrm, radius, mode)
        rows = mine[good]
        feet[rows], normals[rows], centres[rows] = foot[good], nrm[good], centre[good]
    return feet, normals, centres

# Half width (mm of local x) of the profile stretch a corner's cutter pose is placed on.
_POSE_HALF_WIDTH = 0.5

def _corner_pose(res, k, x_target, radius, mode, step):
    """``cutter_path`` on the points near ``x_target``; the pose nearest it (NaN: none)."""
    points = res.batch.points_of(k)
    near = points[np.abs(points[:, 0] - x_target) <= _POSE_HALF_WIDTH]
    if len(near) < 2:
        near = points
    tp = cutter_path(res.model_of(k), sensor=res.sensor_of(k), radius=radius, step=step,
                     mode=mode, x_ranges=[(x_target, x_target)], lead=2.0 * step, points=near,
                     sign=int(res.sign[k]))
    if len(tp) == 0:
        nan = np.full(2, np.nan)
        return nan, nan, nan
    j = int(np.argmin(np.abs(tp.feet[:, 0] - x_target)))
    return tp.feet[j], tp.points[j, 2:], tp.centres[j]

def cad_models(sections, window=None, depth=None, n_select=5, candidates=None, noise=0.002,
               rng=0):
    """Model family from the CAD sections (paper step 1): ``select_model`` on a few sections.

    Parameters
    ----------
    sections : list of sections.Section
        CAD cuts along the region (:func:`deburr_lab.sections.cut_sections`).
    window : (2,) float, optional
        Local x range the sensor sees (the same window given to :func:`sweep`).
    depth : float, optional
        Keep only contour points with ``z >= -depth`` (the side facing the sensor).
    n_select : int
        Sections (evenly spaced) the selection runs on; the majority family is used for all.
    candidates : sequence of str, optional
        Passed to ``select_model`` when given.
    noise : float
        Gaussian noise sigma (mm) added to the densified CAD points, and given to
        ``select_model`` as the noise level. A CAD section is noise-free, so without it the
        residual randomness tests would reject every approximating family; 2 um is the noise the
        sensor and the cast surface give in practice (it makes the fork's +/- 4 mm window select
        poly4, the paper's choice; 0.5 um selects poly6, which sees poly4's 1.5 um bias).
    rng : {numpy.random.Generator, int}, optional
        Seeds that noise.

    Returns
    -------
    name : str
        The chosen family.
    votes : dict
        ``{family: count}`` over the sampled sections.
    """

    if not sections:
        raise DataError(None, "no CAD sections to choose a model from")
    idx = np.unique(np.linspace(0, len(sections) - 1, min(n_select, len(sections))).astype(int))
    votes = {}
    gen = np.random.default_rng(rng)
    for i in idx:
        pts = sections[i].polylines[0] if sections[i].polylines else np.empty((0, 2))
        keep = np.ones(len(pts), bool)
        if window is not None:
            lo, hi = sorted(window)
            keep &= (pts[:, 0] >= lo) & (pts[:, 0] <= hi)
        if depth is not None:
            keep &= pts[:, 1] >= -depth
        pts = pts[keep]
        if len(pts) < 8:
            continue
        pts = _densify(pts)
        if noise:
            pts = pts + np.column_stack([np.zeros(len(pts)), gen.normal(0.0, noise, len(pts))])
        kwargs = {} if candidates is None else {"candidates": candidates}
        sel = select_model(pts, noise=noise or None, **kwargs)
        name = getattr(sel, "name", None) or getattr(getattr(sel, "model", None), "name", None)
        if name:
            votes[name] = votes.get(name, 0) + 1
    if not votes:
        raise DataError(None, "model selection failed on every CAD section (too few points "
                              "in the window?)")
    name = max(sorted(votes), key=lambda k: votes[k])
    return name, votes

def _densify(points, n=400):
    """Resample a CAD polyline to ``n`` points uniform in x (selection wants a scan-like sample)."""
    order = np.argsort(points[:, 0], kind="stable")
    px, pz = points[order, 0], points[order, 1]
    px, first = np.unique(px, return_index=True)
    pz = pz[first]
    xs = np.linspace(px[0], px[-1], n)
    return np.column_stack([xs, np.interp(xs, px, pz)])

def removal_residual(truth_height, truth_width, s_truth, result, surface_distance=None):
    """Burr height left after the cutter passed (simulated removal, Fig. 12b).

    The flank cutter (a cylinder of radius ``r`` along the path) removes everything inside it. A
    thin fin standing at lateral offset ``delta`` from the contact keeps what lies below the
    cylinder: ``max(0, (d - r) + delta**2 / (2 r))`` above the nominal surface, where ``d`` is the
    cutter centre's true distance to the nominal surface (``r`` when the fit is perfect) and
    ``delta = |x_fin - x_cut| + width / 2`` (the fin at the path point, local x = 0). The cutter
    only cuts between two consecutive sections that are both engaged (``result.engaged``: burr
    sections widened by the engage margin); elsewhere the burr stays whole. Outside the swept
    range nothing is cut.

    Parameters
    ----------
    truth_height, truth_width : (K,) float
        Planted height and base width at truth stations ``s_truth`` (mm).
    s_truth : (K,) float
    result : SweepResult
    surface_distance : (F,) float, optional
        True distance of each cutter centre to the nominal surface (default: ``radius``).

    Returns
    -------
    (K,) float
        Residual height at the truth stations.
    """
    h = np.asarray(truth_height, dtype=float)
    w = np.asarray(truth_width, dtype=float)
    st = np.asarray(s_truth, dtype=float)
    r = result.radius
    d = np.full(len(result.s), r) if surface_distance is None else np.asarray(surface_distance)
    right = np.clip(np.searchsorted(result.s, st), 1, len(result.s) - 1)
    left = right - 1
    nearest = np.where(np.abs(st - result.s[left]) <= np.abs(result.s[right] - st), left, right)
    inside = (st >= result.s[0]) & (st <= result.s[-1])
    engaged = result.engaged & result.ok
    cut = engaged[left] & engaged[right] & inside
    delta = np.abs(np.nan_to_num(result.x_cut[nearest])) + w / 2.0
    left_over = np.maximum(0.0, (d[nearest] - r) + delta**2 / (2.0 * r))
    return np.where(cut, np.minimum(h, left_over), h)
