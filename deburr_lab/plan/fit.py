"""Fitting a profile or a scan with a region plan: region k of every profile is one masked batch
through the engine (:func:`deburr_lab.engine.run`: its own model, threshold, epsilon, sensor and
cutter), tracked from profile to profile; the results keep the per-row JSON/NPZ contract.

Region ``k`` of profile ``i`` of a scan is seeded with ``default_rng(rng).spawn(n)[i]``'s child
``k`` (:meth:`deburr_lab.seeds.Seeds.split`), exactly as fitting each profile with
:func:`fit_with_plan` would.
"""
from __future__ import annotations

import math
import time
from collections import namedtuple
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.engine.batch import Batch
from deburr_lab.engine.options import Options
from deburr_lab.engine.results import (
    MM_DIGITS,
    PARAM_DIGITS,
    PVALUE_DIGITS,
    round_mm,
    round_sig,
)
from deburr_lab.engine.stages import run
from deburr_lab.engine.serialize import dumps_bytes, flag_list_bytes, mm_list_bytes, round_mm_array
from deburr_lab.errors import DataError, PlanError
from deburr_lab.plan.regions import RegionPlan, region_masks
from deburr_lab.seeds import Seeds

__all__ = ['RegionResult', 'PlanResult', 'ScanPlanResult', 'fit_with_plan', 'fit_scan_with_plan']


def _region_options(region):
    """The engine's options for one region (None = the engine's default)."""
    return Options(eps=region.eps, sensor=None if region.sensor is None else tuple(region.sensor),
                   threshold=region.threshold, tool_radius=region.tool_radius,
                   levels=False)   # the plan gives this region one model: a plateau is a burr


def _nan_to_none(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _finite_or_none(values):
    """``[_nan_to_none(v) for v in values]`` for an array, at list speed (the JSON's per-row
    distances: a plan scan's 356,400 calls were a third of ``scan --plan --json``)."""
    arr = np.asarray(values, dtype=np.float64)
    return [v if f else None for v, f in zip(arr.tolist(), np.isfinite(arr).tolist())]


def _failed_summary(region, lo, hi, n_points, n_valid, message):
    return {"name": region.name, "x_min": lo, "x_max": hi, "model": region.model, "params": {},
            "r2": None, "eps_mm": None, "iterations": 0, "n_points": int(n_points),
            "n_valid": int(n_valid), "burr_present": False, "pvalue": None, "burrs": [],
            "corner": None, "toolpath": [], "error": message}


class _Fitted:
    """Every region of every profile: one engine result per region, and the rows."""

    def __init__(self, batches, results, index, plan, too_few):
        self.batches = batches          # per region: Batch
        self.results = results          # per region: ScanResult
        self.index = index              # (N, M) region of each row, -1 outside
        self.plan = plan
        self.too_few = too_few          # per region: {profile: message}
        self._merged = None             # (inlier, burr, distance) (N, M), when first read

    def summary(self, k, i):
        region = self.plan.regions[k]
        lo, hi = self.plan.x_range(region)
        batch = self.batches[k]
        res = self.results[k]
        message = self.too_few[k].get(i)
        if message is not None or not res.ok[i]:
            return _failed_summary(region, lo, hi, batch.n_points[i], batch.n_valid[i],
                                   message or res.reason[i])
        vertex = res.vertex_of(i)
        return {"name": region.name, "x_min": lo, "x_max": hi, **_region_fields(res, i),
                "burrs": [{**b, "region": region.name} for b in _segments_json(res, i)],
                "corner": None if vertex is None else [round_mm(v) for v in vertex],
                "toolpath": res.toolpath_of(i).to_list(MM_DIGITS), "error": None}

    def fitted(self, k, i):
        return self.too_few[k].get(i) is None and bool(self.results[k].ok[i])

    def ok(self):
        """(N, R) bool: region k of profile i was fitted (:meth:`fitted` of every pair)."""
        ok = np.stack([res.ok for res in self.results], axis=1) if self.results else \
            np.zeros((self.index.shape[0], 0), dtype=bool)
        for k, few in enumerate(self.too_few):
            for i in few:
                ok[i, k] = False
        return ok

    def merged(self):
        """``(inlier, burr, distance)`` (N, M): each row from its region's fit where that
        region of the profile was fitted (False / NaN elsewhere), distances rounded to 1 nm;
        computed once for the whole scan (row by row it was a fifth of a plan's JSON)."""
        if self._merged is None:
            ok = self.ok()
            n, m = self.index.shape
            inlier = np.zeros((n, m), dtype=bool)
            burr = np.zeros((n, m), dtype=bool)
            distance = np.full((n, m), np.nan)
            for k, res in enumerate(self.results):
                rows = (self.index == k) & ok[:, k][:, None]
                inlier |= res.inlier & rows
                burr |= res.burr & rows
                distance = np.where(rows, res.distance, distance)
            self._merged = (inlier, burr, round_mm_array(distance))
        return self._merged


def _region_fields(res, i):
    """A region's fields of the per-profile JSON (``to_json_dict`` without its per-row lists)."""
    f = res.found
    return {"model": str(res.model[i]),
            "params": {k: round_sig(v, PARAM_DIGITS) for k, v in res.model_of(i).params.items()},
            "r2": round_mm(res.r2[i]), "eps_mm": round_mm(f.eps[i]),
            "iterations": int(res.iterations[i]), "n_points": int(res.batch.n_points[i]),
            "n_valid": int(res.batch.n_valid[i]), "burr_present": bool(f.present[i]),
            "pvalue": round_sig(f.pvalue[i], PVALUE_DIGITS)}


def _segments_json(res, i):
    return res.segments_json(i)


class RegionResult:
    """The fit of one region of one profile.

    ``summary`` is the region's entry of the ``regions`` list in the JSON output: ``name``,
    ``x_min``, ``x_max``, ``model`` (the fitted model, ``"auto"`` resolved), ``params``, ``r2``,
    ``eps_mm``, ``iterations``, ``n_points``, ``n_valid``, ``burr_present``, ``pvalue``, ``burrs``
    (each with ``region``), ``corner``, ``toolpath`` and ``error`` (None, or why the region could
    not be fitted, e.g. too few valid points). ``rows`` are the region's row indices in the
    profile; ``result`` the engine's :class:`~deburr_lab.engine.ProfileResult` (None when not
    fitted).
    """

    __slots__ = ("_fitted", "_k", "_i", "_summary")

    def __init__(self, fitted, k, i):
        self._fitted, self._k, self._i = fitted, int(k), int(i)
        self._summary = None

    @property
    def name(self):
        return self._fitted.plan.regions[self._k].name

    @property
    def rows(self):
        return self._fitted.batches[self._k].rows_of(self._i)

    @property
    def summary(self):
        if self._summary is None:
            self._summary = self._fitted.summary(self._k, self._i)
        return self._summary

    @property
    def result(self):
        if not self.ok:
            return None
        return self._fitted.results[self._k].profile(self._i)

    @property
    def model(self):
        return self.summary["model"]

    @property
    def r2(self):
        return self.summary["r2"]

    @property
    def ok(self):
        return self._fitted.fitted(self._k, self._i)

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
        Signed orthogonal distance to the row's region fit, mm, + on the sensor side (rounded to
        1 nm as in the JSON); NaN at dropouts, outside every region and in regions that could
        not be fitted.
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
        head, tail = self._json_parts()
        return {**head,
                "inlier": self.inlier.astype(int).tolist(),
                "burr": self.burr.astype(int).tolist(),
                "distance_mm": _finite_or_none(self.distance),
                **tail}

    def to_json_bytes(self, profile=None):
        """The bytes of ``json.dumps(`` :meth:`to_json_dict` ``, allow_nan=False,
        separators=(",", ":"))`` (with ``"profile": profile`` first when given), the per-row
        lists written by the engine's compiled writers instead of as Python lists
        (:func:`deburr_lab.engine.serialize.mm_list_bytes`): on StripGroove ``json.dumps`` of the
        lists of 648 rows was a quarter of ``scan --plan --json``."""
        head, tail = self._json_parts()
        if profile is not None:
            head = {"profile": int(profile), **head}
        return b"".join([dumps_bytes(head)[:-1], b',"inlier":', flag_list_bytes(self.inlier),
                         b',"burr":', flag_list_bytes(self.burr), b',"distance_mm":',
                         mm_list_bytes(self.distance), b",", dumps_bytes(tail)[1:]])

    def _json_parts(self):
        """The :meth:`to_json_dict` keys before the per-row lists, and those after them."""
        fitted = [r.summary for r in self.regions if r.ok]
        r2s = [s["r2"] for s in fitted if s["r2"] is not None]
        epss = [s["eps_mm"] for s in fitted if s["eps_mm"] is not None]
        pvalues = [s["pvalue"] for s in fitted if s["pvalue"] is not None]
        corners = [s["corner"] for s in fitted if s["corner"] is not None]
        params = {f"{s['name']}.{k}": v for s in fitted for k, v in s["params"].items()}
        head = {
            "model": "plan",
            "params": params,
            "r2": min(r2s) if r2s else None,
            "eps_mm": max(epss) if epss else None,
            "n_points": int(self.n_points),
            "n_valid": int(self.n_valid),
            "iterations": int(sum(s["iterations"] or 0 for s in fitted)),
        }
        tail = {
            "burrs": self.burr_segments,
            "corner": corners[0] if corners else None,
            "toolpath": [row for s in fitted for row in s["toolpath"]],
            "burr_present": any(bool(s["burr_present"]) for s in fitted),
            "pvalue": min(pvalues) if pvalues else None,
            "regions": [{k: v for k, v in r.summary.items()} for r in self.regions],
        }
        return head, tail


#: A scan's rows as the region runs read them (``(N, M)`` x, z, valid; ``(N,)`` counts, ids).
_Rows = namedtuple("_Rows", ["x", "z", "valid", "counts", "ids", "source"])


def _run_region(rows, index, k, plan, seeds, track, tracker=None, progress=None):
    """Region ``k`` of every profile through the engine: ``(batch, result, too few)``; profiles
    with fewer valid points than the region's ``min_points`` are not fitted (nor tracked
    through) and get the reason in ``too few`` ``{profile: message}``."""
    region = plan.regions[k]
    mine = index == k
    batch = Batch.from_arrays(rows.x, rows.z, rows.valid, rows.counts, rows.ids,
                              source=rows.source, region=mine)
    fit_batch, too_few = batch, {}
    if region.min_points is not None:
        sparse = np.flatnonzero(batch.n_valid < region.min_points)
        too_few = {int(i): f"only {int(batch.n_valid[i])} valid points; the plan asks for at "
                           f"least {region.min_points}" for i in sparse}
        if too_few:
            keep = np.ones(len(batch), dtype=bool)
            keep[sparse] = False
            fit_batch = Batch.from_arrays(rows.x, rows.z, rows.valid & keep[:, None],
                                          rows.counts, rows.ids, source=rows.source,
                                          region=mine)
    result = run(fit_batch, region.model, options=_region_options(region), seeds=seeds,
                 track=track, tracker=tracker, progress=progress)
    return batch, result, too_few


def _fit_regions(rows, plan, seeds, track, trackers=None, progress=None):
    """Every region of every profile of ``rows`` (:data:`_Rows`): one engine run per region."""
    m = rows.x.shape[1]
    inside = np.arange(m)[None, :] < rows.counts[:, None]
    index = np.where(inside, region_masks(rows.x, plan), -1)
    split = seeds.split(len(plan.regions))
    runs = [_run_region(rows, index, k, plan, split[k], track,
                        None if trackers is None else trackers[k], progress)
            for k in range(len(plan.regions))]
    return _Fitted([r[0] for r in runs], [r[1] for r in runs], index, plan, [r[2] for r in runs])


def _rows_of(fitted, i):
    """``(inlier, burr, distance)`` (M,) rows of profile ``i``, every region's rows merged
    (distances rounded to 1 nm as the JSON rounds them): rows of :meth:`_Fitted.merged`."""
    inlier, burr, distance = fitted.merged()
    return inlier[i].copy(), burr[i].copy(), distance[i].copy()


def _plan_result(fitted, i, x, n_valid):
    k_rows = int(fitted.batches[0].counts[i])
    inlier, burr, distance = _rows_of(fitted, i)
    return PlanResult(plan=fitted.plan,
                      regions=tuple(RegionResult(fitted, k, i) for k in range(len(fitted.results))),
                      region_index=fitted.index[i, :k_rows], inlier=inlier[:k_rows],
                      burr=burr[:k_rows], distance=distance[:k_rows], n_points=k_rows,
                      n_valid=int(n_valid), x=x)


def fit_with_plan(x, z, valid=None, plan=None, rng=None, trackers=None):
    """Fit each region of a profile with its own model, tolerances and cutter.

    Region k is fitted exactly as by hand:
    ``engine.process_profile(x[rows], z[rows], valid[rows], model=, eps=, sensor=, tool_radius=,
    threshold=, rng=np.random.default_rng(rng).spawn(len(plan.regions))[k])`` with ``rows`` the
    input rows inside the region's x-range (settings left at None in the plan are left to the
    engine's defaults). Results are scattered back to the input rows.

    Parameters
    ----------
    x, z : (M,) float arrays
        Profile coordinates, mm (z NaN at dropouts).
    valid : (M,) bool array, optional
        Valid rows (default: finite z).
    plan : RegionPlan
    rng : {numpy.random.Generator, int}, optional
        Seeds every region's RANSAC (one spawned child generator per region).
    trackers : sequence of fit.Tracker or None, optional
        One tracker per region (in plan order) carried from call to call along a scan (a
        caller fitting profile by profile; :func:`fit_scan_with_plan` tracks by itself).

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
    rows = _Rows(x[None, :], z[None, :], valid[None, :], np.array([x.size]),
                 np.zeros(1, dtype=np.int64), None)
    fitted = _fit_regions(rows, plan, Seeds.given([rng]), track=True, trackers=trackers,
                          progress=False)
    return _plan_result(fitted, 0, x, int(valid.sum()))


class _Profiles:
    """The :class:`PlanResult` of every profile, built when asked for."""

    def __init__(self, fitted, scan_x, n_valid):
        self._fitted, self._x, self._nv = fitted, scan_x, n_valid
        self._cache = {}

    def __len__(self):
        return self._x.shape[0]

    def __getitem__(self, i):
        if isinstance(i, slice):
            return tuple(self[j] for j in range(*i.indices(len(self))))
        i = int(i)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(i)
        if i not in self._cache:
            k = int(self._fitted.batches[0].counts[i])
            self._cache[i] = _plan_result(self._fitted, i, self._x[i, :k], self._nv[i])
        return self._cache[i]

    def __iter__(self):
        return (self[i] for i in range(len(self)))


@dataclass(frozen=True)
class ScanPlanResult:
    """Every profile of a scan fitted with one plan.

    Attributes
    ----------
    plan : RegionPlan
    profiles : sequence of PlanResult
        One per scan profile, in scan order (built when first read).
    ids : (N,) int array
        Profile ids.
    y : (N,) float array
        Profile positions along the scan, mm.
    width : int
        M, the scan's row count per profile (for the (N, M) arrays).
    elapsed_s : float
        Wall time of the fit, seconds (the only non-deterministic number; not compared).
    regions : tuple of ScanResult
        The engine's result of each region, as arrays.
    """

    plan: RegionPlan = field(repr=False)
    profiles: object = field(repr=False)
    ids: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    width: int = 0
    elapsed_s: float = field(default=0.0, compare=False)
    regions: tuple = field(default=(), repr=False, compare=False)
    _fitted: object = field(default=None, repr=False, compare=False)

    def __repr__(self):
        n_burrs = sum(len(r.found.segments) for r in self.regions)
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

    def to_json_bytes(self):
        """The ``scan --plan --json`` document: the bytes of ``json.dumps(`` :meth:`to_json_dict`
        ``, allow_nan=False, separators=(",", ":"))`` and a newline, each profile written by
        :meth:`PlanResult.to_json_bytes`."""
        parts = [result.to_json_bytes(pid) for pid, result in zip(self.ids.tolist(),
                                                                   self.profiles)]
        return b"".join([b'{"profiles":[', b",".join(parts), b'],"plan":',
                         dumps_bytes(self.plan.to_dict()), b"}\n"])

    def arrays(self):
        """The ``scan --npz`` arrays: ``inlier``, ``burr`` (N, M) bool, ``distance_mm`` (N, M)
        (NaN where undefined), ``region`` (N, M) int (-1 outside), per-profile ``model``
        ("plan"), ``r2``, ``eps_mm``, ``iterations``, ``burr_present``, ``profile`` (ids), ``y``,
        and per profile and region ``region_names`` (R,), ``region_model``, ``region_r2``,
        ``region_eps_mm``, ``region_iterations``, ``region_burr_present`` (N, R), and per burr
        segment (the JSON's order) ``segment_profile`` (id), ``segment_region`` (index) and
        ``segment_at_scan_edge``; values as the JSON rounds them."""
        fitted = self._fitted
        if fitted is None:
            return self._arrays_from_profiles()
        n, n_regions = len(self.profiles), len(self.plan.regions)
        ok = fitted.ok()
        inlier, burr, distance = fitted.merged()
        r2, eps = np.full((n, n_regions), np.nan), np.full((n, n_regions), np.nan)
        iterations = np.zeros((n, n_regions), dtype=np.int64)
        present = np.zeros((n, n_regions), dtype=bool)
        model = np.full((n, n_regions), "", dtype=object)
        for k, res in enumerate(fitted.results):
            okk = ok[:, k]
            r2[okk, k] = round_mm_array(res.r2[okk])
            eps[okk, k] = round_mm_array(res.found.eps[okk])
            iterations[okk, k] = res.iterations[okk]
            present[okk, k] = res.found.present[okk]
            model[okk, k] = res.model[okk]
        any_ok = ok.any(axis=1)
        with np.errstate(all="ignore"):
            r2_top = np.where(any_ok, np.fmin.reduce(np.where(ok, r2, np.nan), axis=1), np.nan)
            eps_top = np.where(any_ok, np.fmax.reduce(np.where(ok, eps, np.nan), axis=1),
                               np.nan)
        region = np.where(fitted.index >= 0, fitted.index, -1).astype(np.int16)
        return {
            "inlier": inlier.copy(), "burr": burr.copy(), "distance_mm": distance.copy(),
            "region": region, "model": np.array(["plan"] * n),
            "r2": r2_top, "eps_mm": eps_top,
            "iterations": iterations.sum(axis=1).astype(np.int64),
            "burr_present": present.any(axis=1),
            "profile": np.asarray(self.ids, dtype=np.int64), "y": np.asarray(self.y, dtype=float),
            "region_names": np.array(self.plan.names),
            "region_model": model.astype(str), "region_r2": r2, "region_eps_mm": eps,
            "region_iterations": iterations, "region_burr_present": present,
        }

    def _arrays_from_profiles(self):
        """:meth:`arrays` of a result put together by hand (profiles without the engine's
        region results): profile by profile."""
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
        seg_profile, seg_region, seg_edge = [], [], []
        names = {name: j for j, name in enumerate(self.plan.names)}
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
            for b in top["burrs"]:
                seg_profile.append(int(self.ids[i]))
                seg_region.append(names[b["region"]])
                seg_edge.append(bool(b["at_scan_edge"]))
            for j, region in enumerate(result.regions):
                s = region.summary
                out["region_model"][i, j] = s["model"] if region.ok else ""
                out["region_r2"][i, j] = np.nan if s["r2"] is None else s["r2"]
                out["region_eps_mm"][i, j] = np.nan if s["eps_mm"] is None else s["eps_mm"]
                out["region_iterations"][i, j] = s["iterations"] or 0
                out["region_burr_present"][i, j] = s["burr_present"]
        out["region_model"] = out["region_model"].astype(str)
        # per burr segment, in the JSON's order (issue 13 req. 6: keys added)
        out["segment_profile"] = np.array(seg_profile, dtype=np.int64)
        out["segment_region"] = np.array(seg_region, dtype=np.int16)
        out["segment_at_scan_edge"] = np.array(seg_edge, dtype=bool)
        return out

    def burr_height_map(self):
        """(N, M) burr height, mm: the sensor-side distance at burr rows, 0 elsewhere (NaN at
        rows that are not valid fitted data)."""
        arrays = self.arrays()
        height = np.where(arrays["burr"], arrays["distance_mm"], 0.0)
        height[~np.isfinite(arrays["distance_mm"])] = np.nan
        return height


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
        Carry each region's model from profile to profile (the region's fit on the previous
        profile seeds the next, :class:`deburr_lab.fit.Tracker`'s rules; this makes long scans
        fast).
    progress : bool, None or deburr_lab.progress.Reporter
        Progress on stderr (:func:`deburr_lab.progress.progress_bar`; None: a tqdm bar only on
        a terminal), over the profiles of each region.

    Returns
    -------
    ScanPlanResult
    """
    start = time.perf_counter()
    rows = _Rows(np.asarray(scan.x, dtype=np.float64), scan.z, scan.valid,
                 np.asarray(scan.counts, dtype=np.int64), np.asarray(scan.ids, dtype=np.int64),
                 scan.source)
    fitted = _fit_regions(rows, plan, Seeds.spawned(rng, len(scan)), track, progress=progress)
    elapsed = time.perf_counter() - start
    inside = np.arange(scan.x.shape[1])[None, :] < np.asarray(scan.counts)[:, None]
    n_valid = (np.asarray(scan.valid, dtype=bool) & np.isfinite(scan.z) & np.isfinite(scan.x)
               & inside).sum(axis=1)
    return ScanPlanResult(plan=plan, profiles=_Profiles(fitted, np.asarray(scan.x), n_valid),
                          ids=np.asarray(scan.ids), y=np.asarray(scan.y, dtype=float),
                          width=int(scan.x.shape[1]), elapsed_s=elapsed,
                          regions=tuple(fitted.results), _fitted=fitted)

