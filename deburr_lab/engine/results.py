"""What the engine returns: a :class:`ScanResult` of arrays (a batch's ``(N, M)`` masks and
distances, per-profile arrays, the burr segments as a table), from which a :class:`ProfileResult`
(or a :class:`ProfileFailure` with the reason) is built on demand, with the command line's
per-profile JSON (:data:`JSON_KEYS`, deterministic rounding).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from deburr_lab.burrs import BurrResult, edge_flags
import deburr_lab.engine._kernels as K
from deburr_lab.toolpath.cutter import cutter_path
from deburr_lab.toolpath.path import ToolPath

__all__ = ['ScanResult', 'ProfileResult', 'ProfileFailure', 'JSON_KEYS', 'round_mm', 'round_sig']


#: Keys of the per-profile JSON, in output order (the command line's contract).
JSON_KEYS = ("model", "params", "r2", "eps_mm", "n_points", "n_valid", "iterations", "inlier",
             "burr", "distance_mm", "burrs", "corner", "toolpath", "burr_present", "pvalue",
             "fallback")

# Output rounding: coordinates and distances to 1 nm (6 decimals of mm) - far below any sensor's
# noise, and it makes the JSON byte-stable across platforms; parameters keep 12 significant digits
# (polynomial coefficients of high order are tiny); p-values keep 6 significant digits.
MM_DIGITS = 6
PARAM_DIGITS = 12
PVALUE_DIGITS = 6


def round_mm(v):
    v = float(v)
    return round(v, MM_DIGITS) if math.isfinite(v) else None


def round_sig(v, digits):
    v = float(v)
    return float(f"{v:.{digits}g}") if math.isfinite(v) else None


class ScanResult:
    """Every profile of a batch, as arrays (the engine's output; :func:`deburr_lab.engine.run`).

    The row arrays (``inlier``, ``burr``, ``spikes``, ``distance``) and ``r2`` are computed when
    first read: a sweep, which needs neither, does not pay for them.

    Attributes
    ----------
    batch : Batch
        The input (rows, gathered points).
    requested : str or tuple of str
        The model asked for (a family or ``"auto"``; or one per profile).
    options : Options
    model : (N,) str array
        The family fitted per profile ("" where there is no model).
    reason : tuple of (str or None)
        Why a profile has no model (None where it has one).
    ok : (N,) bool
        The profile has a model, distances and burrs.
    iterations : (N,) int
    inlier, burr, spikes : (N, M) bool
        Per input row (False outside a profile's rows and at dropouts).
    distance : (N, M) float
        Oriented distance to the model, mm, + on the sensor side (NaN where undefined).
    found : burrs.BurrArrays
        The burr stage (epsilon, sigma, test, segments, point flags) on the packed points.
    r2 : (N,) float
    sign : (N,) int
        The factor that turned the model's residuals to the sensor side (0 without a model).
    sensor : (N, 2) float
    packed_distance : (N, M) float
        The distances of each profile's valid points, packed (the burr stage's input).
    backends : dict
        Family -> the backend that fitted it (models and fit results on demand).
    members : dict
        Family -> the profiles it fitted.
    selections : dict
        Profile -> the model selection of ``model="auto"``.
    fallback : tuple of (str or None)
        Where the family's own fit found no model but a stand-in was fitted (``model`` stays
        the family; a ``"corner"`` without a second face: ``"line"`` or ``"poly3"``, see
        :func:`deburr_lab.fit.fit_corner`), its name; None elsewhere.
    """

    def __init__(self, batch, requested, options, model, reason, ok, iterations, found, sign,
                 sensor, packed_distance, backends, members, selections, fallback=None):
        self.batch, self.requested, self.options = batch, requested, options
        self.model, self.reason, self.ok, self.iterations = model, reason, ok, iterations
        self.found, self.sign, self.sensor = found, sign, sensor
        self.packed_distance, self.backends, self.members = packed_distance, backends, members
        self.selections = selections
        self.fallback = (None,) * len(batch) if fallback is None else tuple(fallback)
        self._cache = {}

    @property
    def r2(self):
        """(N,) ``1 - SS_res / SS_tot`` of each fit on its inliers (NaN without a model)."""
        r2 = self._cache.get("r2")
        if r2 is None:
            n = len(self)
            r2 = np.full(n, np.nan)
            for name, backend in self.backends.items():
                index = self.members[name]
                r2[index] = backend.r2(self.batch, index, self.ok, self.found.flags,
                                       self.packed_distance)[index]
            r2 = self._cache["r2"] = np.where(self.ok, r2, np.nan)
        return r2

    @property
    def n_inliers(self):
        """(N,) int: the fit's inliers per profile."""
        out = np.zeros(len(self), dtype=np.int64)
        K.count_flag(self.found.flags, self.batch.n_valid, K.INLIER, out)
        return np.where(self.ok, out, 0)

    def _rows(self):
        rows = self._cache.get("rows")
        if rows is None:
            rows = self._cache["rows"] = _scatter(self)
        return rows

    inlier = property(lambda self: self._rows()[0], doc="(N, M) bool: fit inliers per row.")
    burr = property(lambda self: self._rows()[1], doc="(N, M) bool: burr points per row.")
    spikes = property(lambda self: self._rows()[2], doc="(N, M) bool: spike points per row.")
    distance = property(lambda self: self._rows()[3],
                        doc="(N, M) float: oriented distances per row (NaN where none).")

    def __len__(self):
        return len(self.batch)

    def __iter__(self):
        return (self.profile(i) for i in range(len(self)))

    def __getitem__(self, i):
        return self.profile(int(i))

    def __repr__(self):
        return (f"ScanResult(profiles={len(self)}, fitted={int(self.ok.sum())}, "
                f"model={self.requested!r}, burr_segments={len(self.found.segments)})")

    # ------------------------------------------------------------------ per profile
    def profile(self, i):
        """Profile ``i``: a :class:`ProfileResult`, or a :class:`ProfileFailure` with the reason."""
        b = self.batch
        if not self.ok[i]:
            return ProfileFailure(message=self.reason[i], n_points=int(b.n_points[i]),
                                  n_valid=int(b.n_valid[i]), profile_id=int(b.ids[i]),
                                  requested=self.requested_of(i))
        return ProfileResult(self, i)

    def requested_of(self, i):
        """The model asked for on profile ``i``."""
        return self.requested if isinstance(self.requested, str) else self.requested[i]

    def tracking(self):
        """``{family: {"warm": n, "cold": n}}``: fits started from the previous profile's model
        of the family, and from scratch."""
        return {name: b.tracking() for name, b in self.backends.items()}

    def failures(self):
        """``[(profile index, reason)]`` of the profiles without a model, in order."""
        return [(i, self.reason[i]) for i in np.flatnonzero(~self.ok).tolist()]

    def model_of(self, i):
        """The fitted model object of profile ``i`` (built on demand)."""
        key = ("model", i)
        if key not in self._cache:
            self._cache[key] = self.backends[self.model[i]].model(i, self.batch)
        return self._cache[key]

    def fit_of(self, i):
        """The robust fit of profile ``i`` (``RansacResult`` or ``CornerResult``)."""
        return self.backends[self.model[i]].result(i)

    def vertex_of(self, i):
        """The model's vertex ``(x, z)`` (a corner) or None."""
        return self.backends[self.model[i]].vertex(i, self.batch)

    @property
    def at_scan_edge(self):
        """(C,) bool per burr segment (rows of ``found.segments``): it lies at the scan's edge
        (:func:`deburr_lab.burrs.edge_flags`: on a ragged edge profile, at a profile's first or
        last row, or next to a dropout). The ragged edge profiles of a scan are the leading
        and trailing ones with fewer than half the median valid points (the laser line entering
        and leaving the part); a batch of one profile has none."""
        flags = self._cache.get("at_scan_edge")
        if flags is None:
            b = self.batch
            n, m = len(b), b.width
            inside = np.arange(m)[None, :] < b.counts[:, None]
            if b.region is not None:
                inside &= b.region
            flags = self._cache["at_scan_edge"] = edge_flags(
                self.found.segments, b.rows, inside & ~b.valid, b.counts,
                ragged_edges(b.n_valid) if n > 1 else np.zeros(n, dtype=bool))
        return flags

    def segment_rows(self, i):
        """``slice`` of profile ``i``'s rows of ``found.segments`` (the table is in profile
        order; ``SegmentTable.rows_of`` without a search per call)."""
        offsets = self._cache.get("segment_offsets")
        if offsets is None:
            counts = np.bincount(self.found.segments.profile, minlength=len(self))
            offsets = self._cache["segment_offsets"] = np.r_[0, np.cumsum(counts)].tolist()
        return slice(offsets[i], offsets[i + 1])

    def segments_json(self, i):
        """Profile ``i``'s burr entries of the JSON: ``x_start, x_end, height_mm, area_mm2``
        (rounded to 1 nm) and ``at_scan_edge``."""
        sl = self.segment_rows(i)
        if sl.start == sl.stop:
            return []
        t = self.found.segments
        # the keys of BurrSegment.to_dict, from the table's columns (no segment objects)
        return [{"x_start": round_mm(a), "x_end": round_mm(b), "height_mm": round_mm(h),
                 "area_mm2": round_mm(s), "at_scan_edge": e}
                for a, b, h, s, e in zip(t.x_start[sl].tolist(), t.x_end[sl].tolist(),
                                         t.height[sl].tolist(), t.area[sl].tolist(),
                                         self.at_scan_edge[sl].tolist())]

    def segments_of(self, i):
        """The :class:`~deburr_lab.burrs.BurrSegment` tuple of profile ``i`` (rows of its own)."""
        return self.found.segment_list(i, self.batch.local_rows(i))

    def row_slice(self, arr, i):
        """Profile ``i``'s rows of an ``(N, M)`` row array (its region's rows, for a region)."""
        b = self.batch
        if b.region is None:
            return arr[i, : int(b.counts[i])]
        return arr[i, b.rows_of(i)]

    def burrs_of(self, i):
        """The :class:`~deburr_lab.burrs.BurrResult` of profile ``i``."""
        f = self.found
        return BurrResult(mask=self.row_slice(self.burr, i).copy(),
                          spikes=self.row_slice(self.spikes, i).copy(),
                          distance=self.row_slice(self.distance, i).copy(),
                          segments=self.segments_of(i), eps=float(f.eps[i]),
                          eps_rule=self._eps_rule(), sigma=float(f.sigma[i]),
                          sign=int(self.sign[i]), sensor=self.sensor_of(i), test=f.test(i))

    def _eps_rule(self):
        from deburr_lab.burrs import eps_rule

        return eps_rule(self.options.eps)

    def sensor_of(self, i):
        return (float(self.sensor[i, 0]), float(self.sensor[i, 1]))

    def toolpath_of(self, i):
        """The cutter path of profile ``i`` (:func:`deburr_lab.toolpath.cutter_path` over its
        burr segments, or the whole contour with ``options.whole``); computed once."""
        key = ("toolpath", i)
        path = self._cache.get(key)
        if path is None:
            o = self.options
            sl = self.segment_rows(i)
            if sl.start == sl.stop and not o.whole:
                # nothing to cut (cutter_path's own answer, without building the model)
                path = self._cache[key] = ToolPath.empty(o.mode, o.tool_radius, o.step)
                return path
            t = self.found.segments
            ranges = list(zip(t.x_start[sl].tolist(), t.x_end[sl].tolist()))
            path = cutter_path(self.model_of(i), sensor=self.sensor_of(i),
                               radius=float(o.tool_radius), step=o.step, mode=o.mode,
                               x_ranges=ranges, lead=o.lead, whole=o.whole,
                               points=self.batch.points_of(i), sign=int(self.sign[i]),
                               feet=self._feet(i) if (ranges or o.whole) else None)
            self._cache[key] = path
        return path

    def _feet(self, i):
        """Foot points of profile ``i``'s valid points (its backend's: compiled, or the model's
        ``project``)."""
        backend = self.backends[self.model[i]]
        nv = int(self.batch.n_valid[i])
        pairs = np.column_stack([np.full(nv, i), np.arange(nv)])
        return backend.feet(self.batch, pairs)

    # ------------------------------------------------------------------ arrays
    def arrays(self):
        """The ``scan --npz`` arrays: ``profile``, ``inlier``, ``burr``, ``distance_mm`` (N, M;
        rounded to 1 nm), per profile ``model``, ``r2``, ``eps_mm``, ``iterations``,
        ``burr_present``, ``pvalue``, ``n_burrs``, ``reason`` ("" where fitted, else why
        the profile has no model), ``fallback`` ("" where the family's own fit stands, else
        the stand-in that was fitted: :attr:`fallback`), and per burr segment (in profile
        order, as in the JSON) ``segment_profile`` (its profile id) and
        ``segment_at_scan_edge``."""
        ok = self.ok
        f = self.found
        n = len(self)
        model = np.full(n, "", dtype="<U12")
        model[ok] = self.model[ok]
        r2 = np.where(ok, self.r2, np.nan)
        eps = np.where(ok, f.eps, np.nan)
        pvalue = np.where(ok, f.pvalue, np.nan)
        reason = np.array(["" if r is None else r for r in self.reason], dtype=str) if n else \
            np.zeros(0, dtype="<U1")
        return {"profile": np.asarray(self.batch.ids, dtype=np.int64), "inlier": self.inlier,
                "burr": self.burr, "distance_mm": np.round(self.distance, MM_DIGITS),
                "model": model, "r2": r2, "eps_mm": eps,
                "iterations": np.where(ok, self.iterations, 0).astype(np.int64),
                "burr_present": f.present & ok, "pvalue": pvalue,
                "n_burrs": np.where(ok, f.n_burrs, 0).astype(np.int64), "reason": reason,
                "segment_profile": np.asarray(self.batch.ids, dtype=np.int64)[
                    f.segments.profile].astype(np.int64),
                "segment_at_scan_edge": self.at_scan_edge.astype(bool),
                "fallback": np.array(["" if v is None else v for v in self.fallback],
                                     dtype="<U12")}


def ragged_edges(n_valid, fraction=0.5, run=0.05):
    """(N,) bool: the scan's ragged edges, where the laser line enters and leaves the part.

    A profile is full when it has at least ``fraction`` of the median valid points (of the
    profiles with any); the ragged edge is every profile before the first run of
    ``max(5, run * N)`` full profiles, and after the last one; the first and last profile always.
    StripGroove's groove floor: profiles 2-8 full, 9-27 empty, full from 28 on: 0-27 ragged
    (its left face's tallest "burrs" are there).
    """
    nv = np.asarray(n_valid)
    n = nv.size
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out
    pos = nv[nv > 0]
    full = nv >= fraction * float(np.median(pos)) if pos.size else np.zeros(n, dtype=bool)
    k = min(n, max(5, int(math.ceil(run * n))))
    # runs[j]: profiles j .. j + k - 1 all full
    runs = np.convolve(full.astype(np.int64), np.ones(k, dtype=np.int64), "valid") == k
    if runs.any():
        first = int(np.argmax(runs))
        last = int(np.flatnonzero(runs)[-1]) + k
        out[:first] = True
        out[last:] = True
    else:
        out[:] = True
    out[0] = out[-1] = True
    return out


def _scatter(result):
    """The packed per-point flags and distances of ``result`` back on the input rows."""
    b = result.batch
    n, m = len(b), b.width
    rows = K.Rows(np.zeros((n, m), dtype=bool), np.zeros((n, m), dtype=bool),
                  np.zeros((n, m), dtype=bool), np.empty((n, m)))
    K.scatter_rows(result.found.flags, result.packed_distance, b.rows,
                   K.Packed(b.points, b.n_valid, result.ok), rows)
    return rows


class ProfileResult:
    """Everything the engine found on one profile (a view of a :class:`ScanResult` row; the
    objects are built when first asked for).

    Attributes
    ----------
    model_name : str
        The family used (the selected one for ``model="auto"``).
    fallback : str or None
        The stand-in fitted where the family's own fit found no model (``model`` is then that
        stand-in: a line or polynomial for a corner without a second face); None otherwise.
    model : CurveModel
        The fitted nominal boundary.
    fit : RansacResult or CornerResult
        The robust fit (``iterations``, ``threshold``...). ``model`` may differ from ``fit.model``
        for the numpy-path families: the engine polishes it by least squares on the consensus
        set (kept only when the MSAC cost drops).
    inlier : (M,) bool
        Points within the fit's threshold of ``model``, per input row (False at dropouts).
    r2 : float
        Coefficient of determination of the fit on its inliers.
    burrs : BurrResult
    toolpath : ToolPath
    corner : (2,) tuple or None
        Vertex of the corner model.
    n_points, n_valid : int
    sensor : (2,) tuple
    requested : str
        The model asked for (``"auto"`` or the family).
    selection : object or None
        The selector's result for ``model="auto"``.
    profile_id : int or None
    source : str or None
    """

    __slots__ = ("_scan", "_i", "_burrs")

    def __init__(self, scan, i):
        self._scan = scan
        self._i = int(i)
        self._burrs = None

    model_name = property(lambda self: str(self._scan.model[self._i]))
    model = property(lambda self: self._scan.model_of(self._i))
    fit = property(lambda self: self._scan.fit_of(self._i))
    inlier = property(lambda self: self._scan.row_slice(self._scan.inlier, self._i).copy())
    r2 = property(lambda self: float(self._scan.r2[self._i]))
    toolpath = property(lambda self: self._scan.toolpath_of(self._i))
    corner = property(lambda self: self._scan.vertex_of(self._i))
    n_points = property(lambda self: int(self._scan.batch.n_points[self._i]))
    n_valid = property(lambda self: int(self._scan.batch.n_valid[self._i]))
    sensor = property(lambda self: self._scan.sensor_of(self._i))
    requested = property(lambda self: self._scan.requested_of(self._i))
    selection = property(lambda self: self._scan.selections.get(self._i))
    profile_id = property(lambda self: int(self._scan.batch.ids[self._i]))
    fallback = property(lambda self: self._scan.fallback[self._i])
    source = property(lambda self: self._scan.batch.source)

    @property
    def burrs(self):
        if self._burrs is None:
            self._burrs = self._scan.burrs_of(self._i)
        return self._burrs

    @property
    def iterations(self):
        return int(self._scan.iterations[self._i])

    @property
    def burr_present(self):
        return bool(self._scan.found.present[self._i])

    def __repr__(self):
        f, i = self._scan.found, self._i
        return (f"ProfileResult(model={self.model_name!r}, n_valid={self.n_valid}/{self.n_points}, "
                f"r2={self.r2:.6f}, eps={float(f.eps[i]):.4g}, burrs={int(f.n_burrs[i])}, "
                f"burr_present={self.burr_present}, pvalue={float(f.pvalue[i]):.3g}, "
                f"poses={len(self.toolpath)})")

    def to_json_dict(self):
        """The command line's per-profile JSON object (keys :data:`JSON_KEYS`, deterministic floats)."""
        b = self.burrs
        return {
            "model": self.model_name,
            "params": {k: round_sig(v, PARAM_DIGITS) for k, v in self.model.params.items()},
            "r2": round_mm(self.r2),
            "eps_mm": round_mm(b.eps),
            "n_points": int(self.n_points),
            "n_valid": int(self.n_valid),
            "iterations": self.iterations,
            "inlier": self.inlier.astype(int).tolist(),
            "burr": b.mask.astype(int).tolist(),
            "distance_mm": [round_mm(v) for v in b.distance],
            "burrs": self._scan.segments_json(self._i),
            "corner": None if self.corner is None else [round_mm(v) for v in self.corner],
            "toolpath": self.toolpath.to_list(MM_DIGITS),
            "burr_present": bool(b.test.burr_present),
            "pvalue": round_sig(b.test.pvalue, PVALUE_DIGITS),
            "fallback": self.fallback,
        }

    to_dict = to_json_dict


@dataclass(frozen=True)
class ProfileFailure:
    """A profile of a scan that could not be processed (too few points, failed fit...)."""

    message: str
    n_points: int
    n_valid: int
    profile_id: int | None = None
    requested: str | None = None

    burr_present = False

    @property
    def reason(self):
        """Why the profile has no model (the same as ``message``)."""
        return self.message

    def to_json_dict(self):
        """Same keys as :meth:`ProfileResult.to_json_dict` (empty/null values) plus ``error``."""
        m = int(self.n_points)
        return {"model": None, "params": {}, "r2": None, "eps_mm": None, "n_points": m,
                "n_valid": int(self.n_valid), "iterations": 0, "inlier": [0] * m, "burr": [0] * m,
                "distance_mm": [None] * m, "burrs": [], "corner": None, "toolpath": [],
                "burr_present": False, "pvalue": None, "fallback": None, "error": self.message}

    to_dict = to_json_dict
