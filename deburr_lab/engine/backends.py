"""The two backends of the engine's model stages, chosen in one place (:func:`backend_for`) from
the model's declared capabilities, as trimesh chooses its ray engine.

A backend does, for the profiles of one family in a batch:

- ``fit``: the robust fit of each profile, tracked from profile to profile (the rules of
  :class:`deburr_lab.fit.Tracker`), through the public API of :mod:`deburr_lab.fit`;
- ``distances``: the side of the sensor and the oriented distances of every point;
- ``feet``: the points' foot points on the model (burr areas, cutter placement);
- ``model`` / ``result``: the model object and the fit's result of one profile, on demand.

:class:`KernelBackend` runs the compiled families (``capabilities.kernel`` set: line, poly1-6,
circle): the first fit with :func:`~deburr_lab.fit.ransac` (it sets the automatic threshold),
the rest of the sweep in one :func:`~deburr_lab.fit.track` call, and the distances in one compiled
pass (``engine._kernels``). No model object is made unless asked for.

:class:`ProtocolBackend` runs every other model through its numpy protocol, one profile at a
time: :class:`~deburr_lab.fit.Tracker` (or :func:`~deburr_lab.fit.fit_corner` for a
``sequential`` model), then a least-squares polish on the consensus set, then
``model.residuals`` and ``model.project``.
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab import fit as fit_api
from deburr_lab.burrs import orientation
import deburr_lab.engine._kernels as K
from deburr_lab.errors import DataError
from deburr_lab.fit.consensus import min_inlier_count
from deburr_lab.models.base import KERNEL_POLY
from deburr_lab.models.polynomial import FOOT_NEWTON_ITER, FOOT_XTOL

__all__ = ["backend_for", "FitState", "KernelBackend", "ProtocolBackend", "min_points_for"]


def min_points_for(cls):
    """Fewest valid points worth fitting: RANSAC's default minimum inlier count."""
    return min_inlier_count(None, int(cls.min_samples))


class FitState:
    """Per-profile fit outcomes of a batch, filled by the backends (rows of their profiles).

    Attributes
    ----------
    ok : (N,) bool
        The fit succeeded.
    reason : list of (str or None)
        Why a profile has no model (``"poly4 fit failed: ..."``, ``"only 3 valid points ..."``).
    iterations : (N,) int
    flags : (N, M) uint8
        Bit 0: the point is an inlier of the fit (packed valid points).
    fallback : list of (str or None)
        The model that stands in where the family's own fit found none (a corner without a
        second face: ``"line"``, ``"poly3"``, ``"nominal"``; :func:`~deburr_lab.fit.fit_corner`).
    """

    def __init__(self, n, m):
        self.ok = np.zeros(n, dtype=bool)
        self.reason = [None] * n
        self.fallback = [None] * n
        self.iterations = np.zeros(n, dtype=np.int64)
        self.flags = np.zeros((n, m), dtype=np.uint8)

    def fail(self, i, message):
        self.ok[i] = False
        self.reason[i] = message


class _Sections:
    """``sections[j]``: the points of profile ``index[j]`` (what ``TrackResult.model`` reads)."""

    def __init__(self, batch, index):
        self.batch, self.index = batch, index

    def __getitem__(self, j):
        return self.batch.points_of(int(self.index[j]))


def _hidden_arc_below(model, points, sensor, sign, d):
    """A closed curve's points whose foot lies on the arc the sensor cannot see (the outward
    normal there, times ``sign``, points away from it) get ``-|d|``: they are below the
    workpiece surface - a ghost under a flat face past a sliver ellipse's ends, clutter under
    the section - never a burr (issue 13 req. 4: 737 and 1654 such burr points on 10 flat
    world profiles fitted by an ellipse and a superellipse)."""
    feet = np.asarray(model.project(points), dtype=float)
    normals = np.asarray(model.normal(points), dtype=float)
    facing = sign * np.einsum("ij,ij->i", normals, np.asarray(sensor, dtype=float) - feet)
    hidden = facing < 0
    d[hidden] = -np.abs(d[hidden])


def _degenerate(model, points):
    """Whether ``model`` declares itself unfit for ``points`` (``CurveModel.degeneracy``)."""
    check = getattr(model, "degeneracy", None)
    return check is not None and check(points) is not None


class _Consensus:
    """The ``inliers`` and ``threshold`` of a fit (what :meth:`ProtocolBackend._polish` reads)."""

    def __init__(self, inliers, threshold):
        self.inliers, self.threshold = np.asarray(inliers, dtype=bool), threshold


class KernelBackend:
    """The compiled families (see the module docstring)."""

    def __init__(self, cls):
        self.cls = cls
        self.name = cls.name
        self.family, self.deg = cls.capabilities.kernel
        self.curve = K.Curve(self.family, self.deg, int(FOOT_NEWTON_ITER), float(FOOT_XTOL))
        self.width = self.deg + 3 if self.family == KERNEL_POLY else 3
        self.single = {}        # profile -> RansacResult of a one-by-one fit
        self.tracks = []        # (TrackResult, batch rows of its sections)
        self.where = None       # (N, 2): profile -> (track number, section), -1 for none
        self.prm = None
        self.threshold = None

    # ------------------------------------------------------------------ fit
    def fit(self, batch, index, options, seeds, state, track=True):
        """Fit the profiles ``index`` (batch rows, in order) into ``state``."""
        n = len(batch)
        self.prm = np.zeros((n, self.width))
        self.where = np.full((n, 2), -1, dtype=np.int64)
        thr = None if options.threshold is None else float(options.threshold)
        p = float(options.probability)
        index = np.asarray(index, dtype=np.int64)
        tracker = getattr(self, "tracker", None)
        if tracker is not None:
            # a tracker carried over by the caller: every profile through it
            for i in index.tolist():
                res = tracker.fit(batch.points_of(i), rng=seeds.rng(i))
                if res:
                    self._keep_single(i, res, state)
                else:
                    state.fail(i, f"{self.name} fit failed: {res.reason or 'no model found'}")
            self.threshold = tracker.threshold
            return
        k = 0
        initial = ratio = None
        # one by one until the first fit (it sets the automatic threshold), then the sweep in
        # one call, continuing from that fit's model and inlier ratio - the Tracker's state
        while k < index.size and (initial is None or not track):
            i = int(index[k])
            res = fit_api.ransac(batch.points_of(i), self.name, threshold=thr, probability=p,
                                 rng=seeds.rng(i))
            k += 1
            if not res:
                state.fail(i, f"{self.name} fit failed: {res.reason or 'no model found'}")
                continue
            self._keep_single(i, res, state)
            if track:
                initial, ratio = res.model, res.n_inliers / res.inliers.shape[0]
        # without a threshold every section gets its own automatic one (fit.track's rule): a
        # threshold carried from the first fit truncates the inliers where the noise grows along
        # the scan, and epsilon from their MAD then calls clean profiles burred (issue 13)
        self.threshold = thr
        if k < index.size:
            self._track(batch, index[k:], thr, p, seeds, initial, ratio, state)

    def fit_one(self, batch, i, options, seeds, state):
        """Fit profile ``i`` alone (untracked, :func:`~deburr_lab.fit.ransac`); whether it got
        a model."""
        if self.prm is None:
            self.prm = np.zeros((len(batch), self.width))
            self.where = np.full((len(batch), 2), -1, dtype=np.int64)
        res = fit_api.ransac(batch.points_of(i), self.name, threshold=options.threshold,
                             probability=float(options.probability), rng=seeds.rng(i))
        if not res:
            state.fail(i, f"{self.name} fit failed: {res.reason or 'no model found'}")
            return False
        state.reason[i] = None
        state.flags[i, :] = 0
        self._keep_single(i, res, state)
        return True

    def _keep_single(self, i, res, state):
        self.single[i] = res
        state.ok[i] = True
        state.iterations[i] = int(res.iterations)
        nv = res.inliers.shape[0]
        state.flags[i, :nv] = res.inliers
        m = res.model
        row = self.prm[i]
        if self.family == KERNEL_POLY:
            row[: self.deg + 1] = m.coef_t
            row[self.deg + 1] = m.x0
            row[self.deg + 2] = m.scale
        elif self.cls.capabilities.straight:
            row[:] = (math.cos(m.phi), math.sin(m.phi), m.rho)
        else:
            row[:] = (m.xc, m.zc, m.r)

    def _track(self, batch, rest, thr, p, seeds, initial, ratio, state):
        lo, n = int(rest[0]), len(batch)
        span = np.arange(lo, n)
        others = np.setdiff1d(span, rest)
        if not np.any(batch.n_valid[others] >= min_points_for(self.cls)):
            # the usual case, one family for the whole batch: the batch's own arrays, no copy
            # (profiles left out have too few points: the sweep skips them, state untouched)
            sections, counts, rows = batch.points[lo:], batch.n_valid[lo:], span
        else:
            sections, counts, rows = batch.points[rest], batch.n_valid[rest], rest
        member = np.isin(rows, rest)
        tr = fit_api.track(sections, self.name, threshold=thr, counts=counts, probability=p,
                           seeds=seeds.kernel_pairs(rows), initial=initial,
                           initial_ratio=ratio)
        number = len(self.tracks)
        self.tracks.append((tr, rows))
        ok = tr.success & member
        m = sections.shape[1]
        sections = np.flatnonzero(member)
        self.where[rows[sections], 0] = number
        self.where[rows[sections], 1] = sections
        good = rows[ok]
        state.ok[good] = True
        state.iterations[good] = tr.iterations[ok]
        state.flags[good, :m] = tr.inliers[ok]
        sub = np.zeros((rows.size, self.width))
        K.prm_from_kernels(self.family, self.deg, np.ascontiguousarray(tr.kernel),
                           np.flatnonzero(ok).astype(np.int64), sub)
        self.prm[good] = sub[ok]
        for j in np.flatnonzero(member & ~tr.success).tolist():
            state.fail(int(rows[j]), f"{self.name} fit failed: {self._why(tr, j)}")

    def _why(self, tr, j):
        need = min_points_for(self.cls)
        if not math.isfinite(float(tr.score[j])) or (
                tr.n_inliers[j] == 0 and tr.trials_degenerate[j] >= tr.iterations[j]):
            return "all samples degenerate"
        if tr.reason[j] and "NaN" in tr.reason[j]:
            return tr.reason[j]
        return f"too few inliers ({int(tr.n_inliers[j])} < {need})"

    # ------------------------------------------------------------------ distances
    def distances(self, batch, index, sensor, d, xfoot, state):
        """Oriented distances of the fitted profiles ``index`` into ``d`` (packed rows); returns
        ``(sign, status)`` (N,) over the batch (rows of other profiles untouched: 0, NOT_FITTED)."""
        n = len(batch)
        fitted = np.zeros(n, dtype=bool)
        fitted[index] = state.ok[index]
        out = K.Distances(d, xfoot, np.zeros(n, dtype=np.int8), np.full(n, K.NOT_FITTED,
                                                                          dtype=np.int64))
        K.residuals_all(self.curve, self.prm, K.Packed(batch.points, batch.n_valid, fitted),
                        sensor, out)
        self._xfoot = xfoot
        if self.cls.capabilities.closed:
            self._hidden_arc_below(batch, out.sign, out.status, sensor, d)
        return out.sign, out.status

    def _hidden_arc_below(self, batch, sign, status, sensor, d):
        """The numpy path's rule for closed curves (:func:`_hidden_arc_below`) on the compiled
        distances: the side of a point is decided by the normal at its own foot point, not by
        one sign per profile (issue 13 req. 4) - a point whose foot lies on the arc facing away
        from the sensor is below the surface, ``-|d|``."""
        fitted = np.flatnonzero(status == K.OK)
        if fitted.size == 0:
            return
        counts = batch.n_valid[fitted]
        which = np.repeat(fitted, counts)
        point = np.arange(which.size) - np.repeat(np.cumsum(counts) - counts, counts)
        feet = self.feet(batch, np.column_stack([which, point]))
        normals = self.normals(batch, which, point)
        facing = sign[which] * np.einsum("ij,ij->i", normals, sensor[which] - feet)
        hidden = facing < 0
        if hidden.any():
            w, j = which[hidden], point[hidden]
            d[w, j] = -np.abs(d[w, j])

    def feet(self, batch, pairs):
        """Foot points (P, 2) of the points ``pairs`` (P, 2) = (profile, point), after
        :meth:`distances`."""
        pairs = np.ascontiguousarray(pairs, dtype=np.int64)
        feet = np.empty((pairs.shape[0], 2))
        K.feet_at(self.curve, self.prm, K.Packed(batch.points, batch.n_valid, None),
                  K.Distances(None, self._xfoot, None, None), pairs, feet)
        return feet

    def normals(self, batch, which, point):
        """The model's own unit normals at the feet of the points ``point[k]`` of the profiles
        ``which[k]`` (after :meth:`distances`): (K, 2)."""
        which = np.asarray(which, dtype=np.int64)
        out = np.empty((which.size, 2))
        K.normals_at(self.curve, self.prm, K.Packed(batch.points, batch.n_valid, None),
                     K.Distances(None, self._xfoot, None, None), which,
                     np.asarray(point, dtype=np.int64), out)
        return out

    def tracking(self):
        """``{"warm": n, "cold": n}``: profiles whose model came from the previous profile's, or
        from a start from scratch (the first fit, changed sections)."""
        cold = len(self.single)
        warm = 0
        for tr, rows in self.tracks:
            ok = tr.success
            cold += int(np.count_nonzero(ok & tr.cold))
            warm += int(np.count_nonzero(ok & ~tr.cold))
        return {"warm": warm, "cold": cold}

    def r2(self, batch, index, ok, flags, d):
        """(N,) r2 of the fitted profiles ``index`` (NaN elsewhere)."""
        fitted = np.zeros(len(batch), dtype=bool)
        fitted[index] = ok[index]
        out = np.full(len(batch), np.nan)
        K.r2_all(self.curve, self.prm, K.Packed(batch.points, batch.n_valid, fitted), flags, d,
                 out)
        return out

    # ------------------------------------------------------------------ objects on demand
    def result(self, i):
        """The fit of profile ``i`` as a :class:`~deburr_lab.fit.RansacResult`."""
        if i in self.single:
            return self.single[i]
        number, j = self.where[i].tolist()
        return self.tracks[number][0].result(j)

    def model(self, i, batch):
        """The fitted model of profile ``i`` (with its fitted extent)."""
        if i in self.single:
            return self.single[i].model
        number, j = self.where[i].tolist()
        tr, rows = self.tracks[number]
        return tr.model(j, _Sections(batch, rows))

    def vertex(self, i, batch):
        return None


class ProtocolBackend:
    """Every model through its numpy protocol (see the module docstring)."""

    # Least-squares refits of the consensus set kept while the MSAC cost drops.
    POLISH_ROUNDS = 2

    def __init__(self, cls):
        self.cls = cls
        self.name = cls.name
        self.models = {}
        self.results = {}
        self.threshold = None
        # (N,) bool or None (all): the profiles whose failed sequential fit may take the fit's
        # fallback model (the engine turns it off where "auto" has candidates of its own)
        self.fallback_ok = None

    def fit(self, batch, index, options, seeds, state, track=True):
        thr = options.threshold
        p = float(options.probability)
        sequential = self.cls.capabilities.sequential
        tracker = getattr(self, "tracker", None)
        if tracker is None and track and not sequential:
            tracker = fit_api.Tracker(self.name, threshold=thr, probability=p)
        for i in np.asarray(index, dtype=np.int64).tolist():
            self._fit_profile(batch, i, thr, p, seeds, state, tracker)
        self.threshold = getattr(tracker, "threshold", thr)
        self._tracker = tracker

    def fit_one(self, batch, i, options, seeds, state):
        """Fit profile ``i`` alone (untracked); whether it got a model."""
        return self._fit_profile(batch, i, options.threshold, float(options.probability), seeds,
                                 state, None)

    def _fit_profile(self, batch, i, thr, p, seeds, state, tracker):
        pts = batch.points_of(i)
        rng = seeds.rng(i)
        if self.cls.capabilities.sequential:
            res = fit_api.fit_corner(pts, threshold=thr, probability=p, rng=rng)
            if tracker is not None:
                tracker.update(res)
        elif tracker is not None:
            res = tracker.fit(pts, rng=rng)
        else:
            res = fit_api.ransac(pts, self.name, threshold=thr, probability=p, rng=rng)
        model = getattr(res, "model", None)
        fallback = None
        if (not res or model is None) and self._may_fall_back(i, res):
            # no corner, but a stated stand-in (the single face, a polynomial): the profile
            # keeps a model and the result says which (issue 13: 421 of 426 real profiles were
            # dropped silently)
            fallback, model = res.fallback, res.fallback_model
        elif not res or model is None:
            reason = getattr(res, "reason", None) or "no model found"
            state.fail(i, f"{self.name} fit failed: {reason}")
            return False
        if fallback is None and self.cls.capabilities.sequential:
            # fit_corner's own last step is this polish, jointly: each point to the nearer ray,
            # both faces refitted by total least squares while the two-ray MSAC cost drops; a
            # second one (Corner.from_estimate on the consensus set, twice) cost ~5 ms of the
            # ~6 ms of a corner profile
            inliers = np.asarray(res.inliers, dtype=bool)
        else:
            model, inliers = self._polish(pts, model, res if fallback is None else
                                          _Consensus(res.fallback_inliers, res.threshold))
        self.models[i] = model
        self.results[i] = res
        state.fallback[i] = fallback
        state.ok[i] = True
        state.reason[i] = None
        state.iterations[i] = int(getattr(res, "iterations", 0))
        state.flags[i, :] = 0
        state.flags[i, : inliers.shape[0]] = inliers
        return True

    def _may_fall_back(self, i, res):
        if getattr(res, "fallback_model", None) is None:
            return False
        return self.fallback_ok is None or bool(self.fallback_ok[i])

    def _polish(self, points, model, fit):
        """Least-squares refit on the consensus set, kept only when it lowers the MSAC cost.

        A model from a minimal sample (or a refit on a consensus set that missed points) can
        sit a fraction of the noise off the surface; near a corner's vertex that is enough to
        push runs of noise points above epsilon. One or two refits on the inliers fix it at the
        cost of a least-squares fit each.
        """
        threshold = getattr(fit, "threshold", None)
        if not threshold or not hasattr(type(model), "from_estimate"):
            return model, np.asarray(fit.inliers, dtype=bool)
        t2 = float(threshold) ** 2

        def cost(m):
            r = np.asarray(m.residuals(points), dtype=float)
            r2 = r * r
            return float(np.minimum(r2, t2).sum()), r2 < t2

        best_cost, inliers = cost(model)
        need = min_points_for(type(model))
        for _ in range(self.POLISH_ROUNDS):
            if np.count_nonzero(inliers) < need:
                break
            candidate = type(model).from_estimate(
                np.take(points, np.flatnonzero(inliers), axis=0))
            if not candidate or _degenerate(candidate, points):
                # (a least-squares conic of a near-flat face slides to a sliver - axis ratio
                # 160-3700 on 9 of 10 flat world profiles - that RANSAC had turned down)
                break
            c, new_inliers = cost(candidate)
            if not c < best_cost:
                break
            model, best_cost, inliers = candidate, c, new_inliers
        return model, inliers

    def distances(self, batch, index, sensor, d, xfoot, state):
        n = len(batch)
        sign = np.zeros(n, dtype=np.int8)
        status = np.full(n, K.NOT_FITTED, dtype=np.int64)
        for i in np.asarray(index, dtype=np.int64).tolist():
            if not state.ok[i]:
                continue
            model = self.models[i]
            try:
                s = orientation(model, sensor[i])
            except DataError:
                status[i] = K.SENSOR_ON_BOUNDARY
                continue
            nv = int(batch.n_valid[i])
            pts = batch.points_of(i)
            d[i, :nv] = s * np.asarray(model.residuals(pts), dtype=float)
            if self.cls.capabilities.closed:
                _hidden_arc_below(model, pts, sensor[i], s, d[i, :nv])
            sign[i] = s
            status[i] = K.OK
        return sign, status

    def feet(self, batch, pairs):
        """Foot points (P, 2) of the points ``pairs`` = (profile, point): each profile's
        ``model.project`` of all its points (one call, as the model's own projection runs),
        then the points asked for."""
        pairs = np.asarray(pairs, dtype=np.int64)
        feet = np.empty((pairs.shape[0], 2))
        profiles = pairs[:, 0]
        for i in np.unique(profiles).tolist():
            model = self.models[i]
            pts = batch.points_of(i)
            full = model.project(pts) if hasattr(model, "project") else pts
            sel = profiles == i
            feet[sel] = np.asarray(full, dtype=float)[pairs[sel, 1]]
        return feet

    def r2(self, batch, index, ok, flags, d):
        n = len(batch)
        fitted = np.zeros(n, dtype=bool)
        fitted[index] = ok[index]
        out = np.full(n, np.nan)
        generic = K.Curve(-1, 0, 0, 0.0)
        K.r2_all(generic, np.zeros((n, 1)), K.Packed(batch.points, batch.n_valid, fitted), flags,
                 d, out)
        return out

    def normals(self, batch, which, point):
        which = np.asarray(which, dtype=np.int64)
        out = np.empty((which.size, 2))
        for k, (i, j) in enumerate(zip(which.tolist(), np.asarray(point).tolist())):
            p = batch.points[i, j: j + 1]
            out[k] = np.asarray(self.models[i].normal(p), dtype=float)[0]
        return out

    def tracking(self):
        tracker = getattr(self, "_tracker", None)
        if tracker is None:
            return {"warm": 0, "cold": 0}
        return {"warm": int(tracker.n_warm), "cold": int(tracker.n_cold)}

    def result(self, i):
        return self.results[i]

    def model(self, i, batch):
        return self.models[i]

    def vertex(self, i, batch):
        v = getattr(self.models[i], "vertex", None)
        return None if v is None else (float(v[0]), float(v[1]))


def backend_for(cls):
    """The backend that runs model class ``cls``: :class:`KernelBackend` when the compiled
    kernels run it (``cls.capabilities.kernel``), else :class:`ProtocolBackend`. The one place
    where that choice is made."""
    if cls.capabilities.kernel is not None:
        return KernelBackend(cls)
    return ProtocolBackend(cls)
