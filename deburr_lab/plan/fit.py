"""Fitting a profile or a scan with a region plan: region k of a profile is the engine's
:func:`~deburr_lab.engine.process_profile` on its rows (its own model, threshold, epsilon, sensor and
cutter), tracked from profile to profile; the results keep the per-row JSON/NPZ contract.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.engine.profile import process_profile
from deburr_lab.errors import DataError, PlanError
from deburr_lab.plan.regions import RegionPlan, region_masks
from deburr_lab.progress import progress_bar

__all__ = ['RegionResult', 'PlanResult', 'ScanPlanResult', 'fit_with_plan', 'fit_scan_with_plan']


def _region_kwargs(region):
    """Keyword arguments of ``pipeline.process_profile`` for one region (None = pipeline default)."""
    kwargs = {"model": region.model, "eps": region.eps, "tool_radius": region.tool_radius}
    if region.threshold is not None:
        kwargs["threshold"] = region.threshold
    if region.sensor is not None:
        kwargs["sensor"] = tuple(region.sensor)
    return kwargs

def _nan_to_none(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None

@dataclass(frozen=True)
class RegionResult:
    """The fit of one region of one profile.

    ``summary`` is the region's entry of the ``regions`` list in the JSON output: ``name``,
    ``x_min``, ``x_max``, ``model`` (the fitted model, ``"auto"`` resolved), ``params``, ``r2``,
    ``eps_mm``, ``iterations``, ``n_points``, ``n_valid``, ``burr_present``, ``pvalue``, ``burrs``
    (each with ``region``), ``corner``, ``toolpath`` and ``error`` (None, or why the region could
    not be fitted, e.g. too few valid points). ``rows`` are the region's row indices in the profile.
    """

    name: str
    rows: np.ndarray = field(repr=False)
    summary: dict = field(repr=False)
    result: object = field(default=None, repr=False, compare=False)

    @property
    def model(self):
        return self.summary["model"]

    @property
    def r2(self):
        return self.summary["r2"]

    @property
    def ok(self):
        return self.summary["error"] is None

    def __repr__(self):
        s = self.summary
        if not self.ok:
            return f"RegionResult({self.name!r}, error={s['error']!r})"
        return (f"RegionResult({self.name!r}, model={s['model']!r}, r2={s['r2']}, "
                f"eps_mm={s['eps_mm']}, n_burrs={len(s['burrs'])})")

@dataclass(frozen=True)
class PlanResult:
    """A profile fitted region by region.

    Attributes
    ----------
    plan : RegionPlan
    regions : tuple of RegionResult
        In plan order.
    region_index : (M,) int array
        Region of each input row (index into ``plan.regions``), -1 outside every region.
    inlier, burr : (M,) bool arrays
        Per input row; False outside every region.
    distance : (M,) float array
        Signed orthogonal distance to the row's region fit, mm, + on the sensor side; NaN at
        dropouts, outside every region and in regions that could not be fitted.
    n_points, n_valid : int
    x : (M,) float array
        The input x (for plotting and residual order).
    """

    plan: RegionPlan = field(repr=False)
    regions: tuple
    region_index: np.ndarray = field(repr=False)
    inlier: np.ndarray = field(repr=False)
    burr: np.ndarray = field(repr=False)
    distance: np.ndarray = field(repr=False)
    n_points: int = 0
    n_valid: int = 0
    x: np.ndarray = field(default=None, repr=False, compare=False)

    @property
    def burr_segments(self):
        """All burr segments, each with its ``region``, in plan order."""
        return [b for r in self.regions for b in r.summary["burrs"]]

    def to_json_dict(self):
        """The CLI profile JSON contract, plus ``regions`` and a ``region`` on every burr segment.

        Top-level keys describe the whole plan: ``model`` is ``"plan"``; ``params`` holds every
        region's parameters as ``"<region>.<param>"``; ``r2`` is the worst (smallest) region R^2;
        ``eps_mm`` the largest region epsilon; ``iterations`` the sum over regions; ``corner`` the
        first region corner found (or null); ``toolpath`` the region tool paths concatenated in
        plan (x) order; ``burr_present`` is true if any region has burrs and ``pvalue`` is the
        smallest region p-value (not corrected for the number of regions). Regions that could not
        be fitted are left out of these aggregates (their ``error`` says why).
        """
        fitted = [r.summary for r in self.regions if r.ok]
        r2s = [s["r2"] for s in fitted if s["r2"] is not None]
        epss = [s["eps_mm"] for s in fitted if s["eps_mm"] is not None]
        pvalues = [s["pvalue"] for s in fitted if s["pvalue"] is not None]
        corners = [s["corner"] for s in fitted if s["corner"] is not None]
        params = {f"{s['name']}.{k}": v for s in fitted for k, v in s["params"].items()}
        return {
            "model": "plan",
            "params": params,
            "r2": min(r2s) if r2s else None,
            "eps_mm": max(epss) if epss else None,
            "n_points": int(self.n_points),
            "n_valid": int(self.n_valid),
            "iterations": int(sum(s["iterations"] or 0 for s in fitted)),
            "inlier": self.inlier.astype(int).tolist(),
            "burr": self.burr.astype(int).tolist(),
            "distance_mm": [_nan_to_none(d) for d in self.distance],
            "burrs": self.burr_segments,
            "corner": corners[0] if corners else None,
            "toolpath": [row for s in fitted for row in s["toolpath"]],
            "burr_present": any(bool(s["burr_present"]) for s in fitted),
            "pvalue": min(pvalues) if pvalues else None,
            "regions": [{k: v for k, v in r.summary.items()} for r in self.regions],
        }

def _failed_summary(region, lo, hi, rows, n_valid, message):
    return {"name": region.name, "x_min": lo, "x_max": hi, "model": region.model, "params": {},
            "r2": None, "eps_mm": None, "iterations": 0, "n_points": int(len(rows)),
            "n_valid": int(n_valid), "burr_present": False, "pvalue": None, "burrs": [],
            "corner": None, "toolpath": [], "error": message}

def fit_with_plan(x, z, valid=None, plan=None, rng=None, trackers=None):
    """Fit each region of a profile with its own model, tolerances and cutter.

    Region k is fitted exactly as by hand:
    ``pipeline.process_profile(x[rows], z[rows], valid[rows], model=, eps=, sensor=, tool_radius=,
    threshold=, rng=np.random.default_rng(rng).spawn(len(plan.regions))[k], tracker=trackers[k])``
    with ``rows`` the input rows inside the region's x-range (settings left at None in the plan are
    left to the pipeline's defaults). Results are scattered back to the input rows.

    Parameters
    ----------
    x, z : (M,) float arrays
        Profile coordinates, mm (z NaN at dropouts).
    valid : (M,) bool array, optional
        Valid rows (default: finite z).
    plan : RegionPlan
    rng : {numpy.random.Generator, int}, optional
        Seeds every region's RANSAC (one spawned child generator per region).
    trackers : sequence or None, optional
        One pipeline tracker per region (in plan order), carried from profile to profile along a
        scan: a :class:`deburr_lab.ransac.Tracker`, or a dict (family -> Tracker) as
        :func:`deburr_lab.pipeline.process_scan` uses.

    Returns
    -------
    PlanResult
        A region with too few points (or other bad data) gets an ``error`` instead of a fit; the
        other regions are unaffected.

    Raises
    ------
    DataError
        Arrays of different lengths.
    """

    if plan is None:
        raise PlanError(None, "fit_with_plan needs a plan")
    x = np.asarray(x, dtype=float)
    z = np.asarray(z, dtype=float)
    valid = np.isfinite(z) if valid is None else np.asarray(valid, dtype=bool)
    if not (x.ndim == 1 and x.shape == z.shape == valid.shape):
        raise DataError(None, f"x, z and valid must be 1-D arrays of one length, got shapes "
                              f"{x.shape}, {z.shape}, {valid.shape}")
    valid = valid & np.isfinite(z) & np.isfinite(x)
    n_regions = len(plan.regions)
    if trackers is not None and len(trackers) != n_regions:
        raise DataError(None, f"need one tracker per region ({n_regions}), got {len(trackers)}")
    rngs = np.random.default_rng(rng).spawn(n_regions)
    index = region_masks(x, plan)
    inlier = np.zeros(x.shape, dtype=bool)
    burr = np.zeros(x.shape, dtype=bool)
    distance = np.full(x.shape, np.nan)
    results = []
    for k, region in enumerate(plan.regions):
        lo, hi = plan.x_range(region)
        rows = np.flatnonzero(index == k)
        n_valid = int(valid[rows].sum())
        if region.min_points is not None and n_valid < region.min_points:
            message = (f"only {n_valid} valid points; the plan asks for at least "
                       f"{region.min_points}")
            results.append(RegionResult(region.name, rows,
                                        _failed_summary(region, lo, hi, rows, n_valid, message)))
            continue
        try:
            res = process_profile(x[rows], z[rows], valid[rows], rng=rngs[k],
                                  tracker=None if trackers is None else trackers[k],
                                  **_region_kwargs(region))
        except DataError as err:
            results.append(RegionResult(region.name, rows,
                                        _failed_summary(region, lo, hi, rows, n_valid,
                                                        err.message)))
            continue
        d = res.to_json_dict()
        inlier[rows] = np.asarray(d["inlier"], dtype=bool)
        burr[rows] = np.asarray(d["burr"], dtype=bool)
        distance[rows] = np.array([np.nan if v is None else v for v in d["distance_mm"]],
                                  dtype=float)
        summary = {
            "name": region.name, "x_min": lo, "x_max": hi, "model": d["model"],
            "params": d["params"], "r2": d["r2"], "eps_mm": d["eps_mm"],
            "iterations": d["iterations"], "n_points": d["n_points"], "n_valid": d["n_valid"],
            "burr_present": bool(d["burr_present"]), "pvalue": d["pvalue"],
            "burrs": [{**b, "region": region.name} for b in d["burrs"]],
            "corner": d["corner"], "toolpath": d["toolpath"], "error": None,
        }
        results.append(RegionResult(region.name, rows, summary, res))
    return PlanResult(plan=plan, regions=tuple(results), region_index=index, inlier=inlier,
                      burr=burr, distance=distance, n_points=int(x.size),
                      n_valid=int(valid.sum()), x=x)

@dataclass(frozen=True)
class ScanPlanResult:
    """Every profile of a scan fitted with one plan.

    Attributes
    ----------
    plan : RegionPlan
    profiles : tuple of PlanResult
        One per scan profile, in scan order.
    ids : (N,) int array
        Profile ids.
    y : (N,) float array
        Profile positions along the scan, mm.
    width : int
        M, the scan's row count per profile (for the (N, M) arrays).
    elapsed_s : float
        Wall time of the fit, seconds (the only non-deterministic number; not compared).
    """

    plan: RegionPlan = field(repr=False)
    profiles: tuple = field(repr=False)
    ids: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    width: int = 0
    elapsed_s: float = field(default=0.0, compare=False)

    def __repr__(self):
        n_burrs = sum(len(p.burr_segments) for p in self.profiles)
        return (f"ScanPlanResult(plan={self.plan.name!r}, n_profiles={len(self.profiles)}, "
                f"regions={list(self.plan.names)}, n_burr_segments={n_burrs}, "
                f"elapsed_s={self.elapsed_s:.2f})")

    def __len__(self):
        return len(self.profiles)

    def to_json_dict(self):
        """``{"profiles": [...]}`` (each profile's :meth:`PlanResult.to_json_dict` plus ``profile``,
        its id) and ``plan`` (the plan as in its file)."""
        profiles = []
        for pid, result in zip(self.ids, self.profiles):
            profiles.append({"profile": int(pid), **result.to_json_dict()})
        return {"profiles": profiles, "plan": self.plan.to_dict()}

    def arrays(self):
        """The ``scan --npz`` arrays: ``inlier``, ``burr`` (N, M) bool, ``distance_mm`` (N, M)
        (NaN where undefined), ``region`` (N, M) int (-1 outside), per-profile ``model``
        ("plan"), ``r2``, ``eps_mm``, ``iterations``, ``burr_present``, ``profile`` (ids), ``y``,
        and per profile and region ``region_names`` (R,), ``region_model``, ``region_r2``,
        ``region_eps_mm``, ``region_iterations``, ``region_burr_present`` (N, R)."""
        n, m, n_regions = len(self.profiles), self.width, len(self.plan.regions)
        out = {
            "inlier": np.zeros((n, m), dtype=bool), "burr": np.zeros((n, m), dtype=bool),
            "distance_mm": np.full((n, m), np.nan), "region": np.full((n, m), -1, dtype=np.int16),
            "model": np.array(["plan"] * n), "r2": np.full(n, np.nan), "eps_mm": np.full(n, np.nan),
            "iterations": np.zeros(n, dtype=np.int64), "burr_present": np.zeros(n, dtype=bool),
            "profile": np.asarray(self.ids, dtype=np.int64), "y": np.asarray(self.y, dtype=float),
            "region_names": np.array(self.plan.names),
            "region_model": np.full((n, n_regions), "", dtype=object),
            "region_r2": np.full((n, n_regions), np.nan),
            "region_eps_mm": np.full((n, n_regions), np.nan),
            "region_iterations": np.zeros((n, n_regions), dtype=np.int64),
            "region_burr_present": np.zeros((n, n_regions), dtype=bool),
        }
        for i, result in enumerate(self.profiles):
            k = result.n_points
            out["inlier"][i, :k] = result.inlier
            out["burr"][i, :k] = result.burr
            out["distance_mm"][i, :k] = result.distance
            out["region"][i, :k] = result.region_index
            top = result.to_json_dict()
            out["r2"][i] = np.nan if top["r2"] is None else top["r2"]
            out["eps_mm"][i] = np.nan if top["eps_mm"] is None else top["eps_mm"]
            out["iterations"][i] = top["iterations"]
            out["burr_present"][i] = top["burr_present"]
            for j, region in enumerate(result.regions):
                s = region.summary
                out["region_model"][i, j] = s["model"] if region.ok else ""
                out["region_r2"][i, j] = np.nan if s["r2"] is None else s["r2"]
                out["region_eps_mm"][i, j] = np.nan if s["eps_mm"] is None else s["eps_mm"]
                out["region_iterations"][i, j] = s["iterations"] or 0
                out["region_burr_present"][i, j] = s["burr_present"]
        out["region_model"] = out["region_model"].astype(str)
        return out

    def burr_height_map(self):
        """(N, M) burr height, mm: the sensor-side distance at burr rows, 0 elsewhere (NaN at
        rows that are not valid fitted data)."""
        arrays = self.arrays()
        height = np.where(arrays["burr"], arrays["distance_mm"], 0.0)
        height[~np.isfinite(arrays["distance_mm"])] = np.nan
        return height

def _make_trackers(n):
    # What pipeline.process_scan passes as ``tracker``: a dict family -> ransac.Tracker that the
    # pipeline fills on first use (with the region's threshold), so a region is tracked exactly
    # as a whole profile is, also with model "auto".
    return [{} for _ in range(n)]

def fit_scan_with_plan(scan, plan, rng=None, track=True, progress=None):
    """Fit every profile of a scan with a plan, tracking each region's model along the scan.

    Parameters
    ----------
    scan : deburr_lab.io.Scan
    plan : RegionPlan
    rng : {numpy.random.Generator, int}, optional
        Profile i uses ``np.random.default_rng(rng).spawn(len(scan))[i]`` as its ``rng`` in
        :func:`fit_with_plan`.
    track : bool
        Carry one tracker per region from profile to profile (the region's fit on the previous
        profile seeds the next, :class:`deburr_lab.ransac.Tracker`; this makes long scans fast).
    progress : bool, None or deburr_lab.progress.Reporter
        Progress on stderr (:func:`deburr_lab.progress.progress_bar`; None: a tqdm bar only on
        a terminal).

    Returns
    -------
    ScanPlanResult
    """
    import time

    n = len(scan)
    rngs = np.random.default_rng(rng).spawn(n)
    trackers = _make_trackers(len(plan.regions)) if track else None
    start = time.perf_counter()
    results = []
    with progress_bar(progress, n, unit="profile", desc=f"plan {plan.name}") as bar:
        for i in range(n):
            prof = scan.profile(i)
            results.append(fit_with_plan(prof.x, prof.z, prof.valid, plan, rng=rngs[i],
                                         trackers=trackers))
            bar.update(1)
    elapsed = time.perf_counter() - start
    return ScanPlanResult(plan=plan, profiles=tuple(results), ids=np.asarray(scan.ids),
                          y=np.asarray(scan.y, dtype=float), width=int(scan.x.shape[1]),
                          elapsed_s=elapsed)
