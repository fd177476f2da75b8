"""The scan's NPZ arrays without the per-profile objects: the fast path of ``scan --npz``.

:func:`scan_arrays` gives exactly what ``cli.results_to_arrays(scan, list(pipeline.process_scan(...)))``
gives for the compiled model families (``line``, ``poly1``..``poly6``, ``circle``), at a fraction
of the cost, in three whole-scan steps:

1. one compiled pass gathers every profile's valid points (:func:`_fastscan_kernels.gather_all`);
2. the tracked fits, with the rules of :meth:`deburr_lab.ransac.Tracker.fit` (warm start from the
   previous model, accepted when it keeps >= 0.8 x the previous inlier ratio, else a cold start
   and the better score wins): one call of :func:`deburr_lab._ransac_kernels.run_track` (the
   kernel of :func:`deburr_lab.ransac.track`) for the sweep. With the automatic threshold the
   first profile that fits goes through :func:`deburr_lab.ransac.ransac` (its threshold is kept;
   profiles before it are fitted here by one :func:`deburr_lab._ransac_kernels.run` call each, in
   chunks of :data:`CHUNK`, the burr step of a chunk in a second thread while the next is
   fitted), and ``run_track`` continues from that profile's model and inlier ratio - the
   Tracker's state;
3. one compiled call (:func:`_fastscan_kernels.finish_all`; two threads on scans of
   :data:`THREAD_MIN_PROFILES` or more, each profile writing only its own rows) computes the
   oriented distances, epsilon, burr chains, p-value inputs and r2 straight into the output rows.

No model objects, results or Generators are made per profile; the cutter path (not part of the
NPZ) is not computed.

The seeds are the pipeline's: profile ``i`` uses ``np.random.default_rng(rng).integers(0, 2**32,
size=n)[i]`` (:func:`deburr_lab.pipeline.profile_seeds`), the same int for its warm and cold fits.

Anything else (other families, ``"auto"``, malformed options) runs the reference path, so the
result is always the reference's.
"""
from __future__ import annotations

import math
import queue
import threading

import numpy as np

from deburr_lab import burrs as burrs_mod
from deburr_lab.engine import _kernels as FK
from deburr_lab.engine.arrays import results_to_arrays
from deburr_lab.engine.profile import process_scan, profile_seeds
from deburr_lab.fit import _ransac_kernels as RK
from deburr_lab.fit.consensus import LO_STEPS, ransac
from deburr_lab.fit.kernel import kernel_vector
from deburr_lab.models.line import line_canonical  # (a Line's constructor: the same phi)
from deburr_lab.models.polynomial import FOOT_NEWTON_ITER, FOOT_XTOL

__all__ = ["scan_arrays", "FAST_MODELS"]

#: Model names with a fast path.
FAST_MODELS = ("line", "poly1", "poly2", "poly3", "poly4", "poly5", "poly6", "circle")

# The pipeline's Tracker: warm result accepted at >= ACCEPT x the previous inlier ratio.
ACCEPT = 0.8
# Profiles fitted here per chunk (points kept in the cache from gathering to the burr step), and
# the smallest scan whose burr step runs in a second thread.
CHUNK = 16
THREAD_MIN_PROFILES = 48
_LINE, _POLY, _CIRCLE = 0, 1, 2


def _family(name):
    if name == "line":
        return _LINE, 1, 2
    if name == "circle":
        return _CIRCLE, 0, 3
    deg = int(name[4:])
    return _POLY, deg, deg + 1


def _from_kernel(family, deg, w):
    """Kernel output ``w`` -> (prm for ``finish``, init for the next warm start), as
    ``ransac.build_model`` then ``ransac.kernel_vector`` give them: the residuals are the
    model's (a line's canonical ``phi``), the warm start is the kernel's own vector."""
    if family == _LINE:
        phi, rho = line_canonical(math.atan2(float(w[1]), float(w[0])), float(w[2]))
        return np.array([math.cos(phi), math.sin(phi), rho]), w[:3]
    if family == _CIRCLE:
        return w[:3], w[:3]
    init = w[: deg + 2]
    prm = np.empty(deg + 3)
    prm[: deg + 2] = init
    prm[deg + 2] = 1.0
    return prm, init


def _from_model(family, deg, model):
    """A fitted model object (from ``ransac.ransac``) -> (prm, init)."""
    init = kernel_vector(family, deg, model)
    if family == _LINE:
        return np.array([math.cos(model.phi), math.sin(model.phi), model.rho]), init
    if family == _CIRCLE:
        return np.array([model.xc, model.zc, model.r]), init
    prm = np.empty(deg + 3)
    prm[: deg + 1] = model.coef_t
    prm[deg + 1] = model.x0
    prm[deg + 2] = model.scale
    return prm, init


def _reference(scan, model, eps, sensor, threshold, probability, rng, source):

    results = list(process_scan(scan, model=model, rng=rng, eps=eps, sensor=sensor,
                                threshold=threshold, probability=probability, source=source,
                                progress=False))
    messages = [r.message for r in results if not hasattr(r, "burrs")]
    return results_to_arrays(scan, results), messages


def _fast_options(model, eps, sensor, threshold, probability):
    """(sensor tuple or None, eps float or None) when the fast path applies, else None."""
    if not isinstance(model, str) or model.lower() not in FAST_MODELS:
        return None
    if isinstance(eps, str):
        if eps != "auto":
            return None
        eps_value = None
    else:
        try:
            eps_value = float(eps)
        except (TypeError, ValueError):
            return None
        if not (math.isfinite(eps_value) and eps_value >= 0):
            return None
    if sensor is not None:
        try:
            sensor = tuple(float(v) for v in np.ravel(sensor))
        except (TypeError, ValueError):
            return None
        if len(sensor) != 2:
            return None
    if threshold is not None:
        try:
            t = float(threshold)
        except (TypeError, ValueError):
            return None
        if not (math.isfinite(t) and t > 0):
            return None
    if isinstance(probability, bool) or not (0.0 < probability < 1.0):
        return None
    return sensor, eps_value


def scan_arrays(scan, model, *, eps="auto", sensor=None, threshold=None, probability=0.99,
                rng=None):
    """The ``scan --npz`` arrays of a scan: ``cli.results_to_arrays(scan, list(process_scan(...)))``.

    Parameters
    ----------
    scan : io.Scan
    model : str
        Fast for ``line``, ``poly1``..``poly6`` and ``circle``; any other name runs the
        reference pipeline.
    eps, sensor, threshold, probability, rng
        As for :func:`deburr_lab.pipeline.process_scan` (``rng``: an int, a Generator or None).

    Returns
    -------
    dict
        ``profile``, ``inlier``, ``burr``, ``distance_mm``, ``model``, ``r2``, ``eps_mm``,
        ``iterations``, ``burr_present``, ``pvalue``, ``n_burrs`` (keys, dtypes and shapes of
        ``cli.results_to_arrays``). A profile that cannot be processed keeps the empty values.
    """
    return scan_arrays_and_failures(scan, model, eps=eps, sensor=sensor, threshold=threshold,
                 probability=probability, rng=rng)[0]


def scan_arrays_and_failures(scan, model, *, eps="auto", sensor=None, threshold=None, probability=0.99, rng=None,
          source=None):
    """``(arrays, failure messages)``: :func:`scan_arrays` plus why profiles failed (in order)."""
    opts = _fast_options(model, eps, sensor, threshold, probability)
    if opts is None:
        return _reference(scan, model, eps, sensor, threshold, probability, rng, source)

    sensor, eps_value = opts
    name = model.lower()
    family, deg, ns = _family(name)
    need = max(2 * ns, 5)
    spread = family == _POLY
    log1mp = math.log1p(-probability)
    # ransac()'s defaults, as Tracker.fit uses them
    max_trials = int((getattr(ransac, "__kwdefaults__", None) or {}).get(
        "max_trials", 10_000))
    lo_steps = int(LO_STEPS)
    thr = None if threshold is None else float(threshold)
    eps_auto = eps_value is None
    eps_user = 0.0 if eps_auto else eps_value
    # detect_burrs' defaults (what the pipeline uses)
    bkw = burrs_mod.detect_burrs.__kwdefaults__
    k_eps, precision = float(bkw["k"]), float(bkw["sensor_precision"])
    min_points, max_gap, alpha = int(bkw["min_points"]), int(bkw["max_gap"]), bkw["alpha"]
    mad = float(burrs_mod.MAD_TO_SIGMA)
    iters_foot, xtol = int(FOOT_NEWTON_ITER), float(FOOT_XTOL)
    pvalue_of = burrs_mod.longest_run_pvalue
    sqrt2 = math.sqrt(2.0)
    run = RK.run
    no_init = np.zeros(1)

    X = np.ascontiguousarray(scan.x, dtype=np.float64)
    Z = np.ascontiguousarray(scan.z, dtype=np.float64)
    V = np.ascontiguousarray(scan.valid, dtype=np.bool_)
    counts = np.ascontiguousarray(scan.counts, dtype=np.int64)
    n, m = Z.shape
    inlier = np.zeros((n, m), dtype=bool)
    burr = np.zeros((n, m), dtype=bool)
    distance = np.empty((n, m))     # every row is written by finish_all (NaN where empty)
    model_arr = np.full(n, "", dtype="<U12")
    r2, eps_out, pvalue = (np.full(n, np.nan) for _ in range(3))
    iterations = np.zeros(n, dtype=np.int64)
    present = np.zeros(n, dtype=bool)
    n_burrs = np.zeros(n, dtype=np.int64)
    seeds = profile_seeds(rng, n)
    messages = [None] * n

    # Per-profile results gathered over the whole scan.
    NV = np.zeros(n, dtype=np.int64)
    SX, SZ = np.empty(n), np.empty(n)
    fitted = np.zeros(n, dtype=bool)
    st_o = np.zeros(n, dtype=np.int64)
    e_o, sg_o, r2_o = np.zeros(n), np.zeros(n), np.zeros(n)
    lg_o, nb_o = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    K = deg + 3 if family == _POLY else 3               # entries of finish's prm
    width = (deg + 2 if family == _POLY else 3) + 4 + (3 if family == _CIRCLE else 0)
    kw_ = deg + 2 if family == _POLY else 3             # entries of a kernel vector run() reads
    seeds2 = np.ascontiguousarray(np.column_stack((seeds, seeds)) % 2**32, dtype=np.int64)
    fail_stats = {}     # profile -> (cost, n_inl, n_deg, iterations) of a failed tracked fit

    def gather(lo, hi, P, rows):
        nv, sx_, sz_ = NV[lo:hi], SX[lo:hi], SZ[lo:hi]
        FK.gather_all(X[lo:hi], Z[lo:hi], V[lo:hi], counts[lo:hi], P, rows, nv, sx_, sz_)
        if sensor is not None:
            sx_[:] = sensor[0]
            sz_[:] = sensor[1]

    def finish_range(lo, hi, W, conv, PRM, P, rows, mask, a=0, b=None):
        """finish_all of profiles lo..hi-1, whose buffers (W, conv, PRM, P, rows, mask) start at
        lo; only their local rows a..b-1."""
        FK.finish_all(family, deg, W, conv, PRM, P, NV[lo:hi], counts[lo:hi], rows, mask, SX[lo:hi],
                      SZ[lo:hi], fitted[lo:hi], a, hi - lo if b is None else b, eps_auto,
                      eps_user, k_eps, precision, mad, max_gap, min_points, iters_foot, xtol,
                      inlier[lo:hi], burr[lo:hi], distance[lo:hi], st_o[lo:hi], e_o[lo:hi],
                      sg_o[lo:hi], lg_o[lo:hi], nb_o[lo:hi], r2_o[lo:hi])

    def track(P, nv, seeds_, kp, cost, st, mask):
        init0 = np.ascontiguousarray(state["init"], dtype=np.float64)
        ratio0 = 0.0 if state["ratio"] is None else float(state["ratio"])
        RK.run_track(family, P, nv, deg, thr, log1mp, max_trials, True, True, seeds_, spread,
                     lo_steps, ACCEPT, need, kp, cost, st, mask, init0, bool(state["have"]),
                     ratio0)

    # --- fits here (Tracker.fit's rules, one run() call each), in chunks of CHUNK profiles whose
    # points stay in the cache from the gathering to the burr step; the burr step of a chunk runs
    # in a second thread while the next one is fitted (scans of THREAD_MIN_PROFILES or more).
    state = dict(init=no_init, ratio=None, n_inl=0, have=False)

    def fit_here(i, P, mrow, j, wbuf, conv, prm_buf):
        """Profile ``i`` (points ``P[:nv]``, inliers into ``mrow[:nv]``), its model into row ``j``
        of the chunk's buffers (the kernel vector into ``wbuf`` with ``conv`` set, or finish's
        prm into ``prm_buf``); whether it fitted."""
        nonlocal thr
        nv = int(NV[i])
        if nv < need:
            return False
        pts = P[:nv]
        mv = mrow[:nv]
        seed = int(seeds[i])
        warm = None     # (w or result, mask, iterations, score, n_inliers)
        accepted = False
        if state["have"]:
            mk = mv
            status, w, it, _t, cost, n_inl, n_deg, _r = run(
                family, pts, deg, thr, log1mp, max_trials, True, True, seed, spread,
                state["init"], True, lo_steps, mk)
            if math.isfinite(cost) and not (n_inl == 0 and n_deg >= it) and n_inl >= need:
                warm = (w, mk, it, float(cost), n_inl)
                accepted = state["ratio"] is None or n_inl / nv >= ACCEPT * state["ratio"]
        from_kernel = True
        if accepted:
            best = warm
        else:
            reason = None
            cold = None
            if thr is None:
                res = ransac(pts, name, threshold=None, probability=probability,
                                        rng=seed)
                if res:
                    cold = (res, res.inliers, res.iterations, res.score, res.n_inliers)
                else:
                    reason = res.reason
            else:
                mk = np.empty(nv, dtype=np.bool_)
                status, w, it, _t, cost, n_inl, n_deg, _r = run(
                    family, pts, deg, thr, log1mp, max_trials, True, True, seed, spread,
                    no_init, False, lo_steps, mk)
                if not math.isfinite(cost) or (n_inl == 0 and n_deg >= it):
                    reason = "all samples degenerate"
                elif n_inl < need:
                    reason = f"too few inliers ({n_inl} < {need})"
                else:
                    cold = (w, mk, it, float(cost), n_inl)
            if warm is not None and (cold is None or warm[3] <= cold[3]):
                best = warm
            elif cold is not None:
                best = cold
                if thr is None:
                    from_kernel = False
                    thr = float(cold[0].threshold)
            else:
                messages[i] = f"{name} fit failed: {reason or 'no model found'}"
                return False
        if from_kernel:
            init = best[0][:kw_]
            wbuf[j, :kw_] = init
            conv[j] = True
        else:
            prm, init = _from_model(family, deg, best[0].model)
            init = np.asarray(init, dtype=np.float64)
            prm_buf[j] = prm
            conv[j] = False
        state["init"] = init
        state["ratio"] = best[4] / nv
        state["n_inl"] = best[4]
        state["have"] = True
        if best[1] is not mv:
            mv[:] = best[1]
        iterations[i] = best[2]
        fitted[i] = True
        return True

    chunk = CHUNK
    threaded = n >= THREAD_MIN_PROFILES
    start = n           # first profile left to run_track
    if True:  # (fit branch: run_track estimates each profile's automatic threshold itself)
        start = 0
    else:
        bufs = [(np.empty((chunk, m, 2)), np.empty((chunk, m), dtype=np.int64),
                 np.zeros((chunk, m), dtype=np.bool_), np.zeros((chunk, K)),
                 np.zeros((chunk, kw_)), np.zeros(chunk, dtype=np.bool_))
                for _ in range(2 if threaded else 1)]
        if threaded:
            free, work, failed = queue.SimpleQueue(), queue.SimpleQueue(), []
            for b in bufs:
                free.put(b)

            def worker():
                while True:
                    job = work.get()
                    if job is None:
                        return
                    try:
                        if not failed:
                            buf_, lo_, hi_ = job
                            finish_range(lo_, hi_, buf_[4], buf_[5], buf_[3], buf_[0],
                                         buf_[1], buf_[2])
                    except BaseException as exc:    # re-raised by the fitting thread
                        failed.append(exc)
                    free.put(job[0])

            helper = threading.Thread(target=worker, name="fastscan-burrs", daemon=True)
            helper.start()

            def flush(buf_, lo_, hi_):
                work.put((buf_, lo_, hi_))
                if failed:
                    raise failed[0]
                return free.get()
        else:
            def flush(buf_, lo_, hi_):
                finish_range(lo_, hi_, buf_[4], buf_[5], buf_[3], buf_[0], buf_[1], buf_[2])
                return buf_

        buf = bufs[0] if not threaded else free.get()
        try:
            for c0 in range(0, n, chunk):
                c1 = min(n, c0 + chunk)
                P, rows, mask, prm_buf, wbuf, conv = buf
                mask[:] = False
                gather(c0, c1, P[: c1 - c0], rows[: c1 - c0])
                for j in range(c1 - c0):
                    i = c0 + j
                    if not fit_here(i, P[j], mask[j], j, wbuf, conv, prm_buf):
                        continue
                    if thr is not None:
                        # the automatic threshold is known: run_track continues from this
                        # profile's model, with the Tracker's state
                        start = i + 1
                        break
                buf = flush(buf, c0, min(c1, start))
                if start < n:
                    break
        finally:
            if threaded:
                work.put(None)
                helper.join()
        if threaded and failed:
            raise failed[0]

    if start < n:
        # --- the rest of the sweep: one run_track call, continuing the Tracker's state ---
        lo = start
        rest = n - lo
        P = np.empty((rest, m, 2))
        rows = np.empty((rest, m), dtype=np.int64)
        gather(lo, n, P, rows)      # (profile lo, if fitted above, gets the same values again)
        KP = np.full((rest, width), np.nan)
        COST = np.full(rest, np.inf)
        ST = np.zeros((rest, 7), dtype=np.int64)
        MASK = np.zeros((rest, m), dtype=bool)
        track(P, NV[lo:], seeds2[lo:], KP, COST, ST, MASK)
        a = start - lo
        ok_k = ST[a:, 0] == RK.OK
        fitted[start:] = ok_k
        iterations[start:][ok_k] = ST[a:, 1][ok_k]
        PRM = np.zeros((rest, K))
        conv = np.ones(rest, dtype=np.bool_)
        for j in np.flatnonzero(~ok_k).tolist():
            fail_stats[start + j] = (float(COST[a + j]), int(ST[a + j, 3]), int(ST[a + j, 4]),
                                     int(ST[a + j, 1]))
        # --- burrs, distances, r2 (two threads on long scans) ---
        if threaded and rest - a >= 2:
            half = a + (rest - a) // 2
            errors = []

            def second_half():
                try:
                    finish_range(lo, n, KP, conv, PRM, P, rows, MASK, half, rest)
                except BaseException as exc:    # re-raised here
                    errors.append(exc)

            helper = threading.Thread(target=second_half, name="fastscan-burrs", daemon=True)
            helper.start()
            try:
                finish_range(lo, n, KP, conv, PRM, P, rows, MASK, a, half)
            finally:
                helper.join()
            if errors:
                raise errors[0]
        else:
            finish_range(lo, n, KP, conv, PRM, P, rows, MASK, a, rest)
    nv_list = NV.tolist()

    # messages (in profile order, as the pipeline yields them)
    for i in range(n):
        if fitted[i] or messages[i] is not None:
            continue
        k = int(counts[i])
        nv = nv_list[i]
        if k == 0:
            messages[i] = "the profile has no points"
        elif nv == 0:
            messages[i] = f"all {k} points are dropouts"
        elif nv < need:
            messages[i] = f"only {nv} valid points: model {name!r} needs at least {need}"
        elif i in fail_stats:
            cost, n_inl, n_deg, it = fail_stats[i]
            if not math.isfinite(cost) or (n_inl == 0 and n_deg >= it):
                reason = "all samples degenerate"
            else:
                reason = f"too few inliers ({n_inl} < {need})"
            messages[i] = f"{name} fit failed: {reason}"
    bad = fitted & (st_o != FK.OK)
    for i in np.flatnonzero(bad):
        messages[i] = (f"sensor {(float(SX[i]), float(SZ[i]))} lies on the fitted boundary: "
                       "its side is undefined")
    ok = fitted & ~bad
    model_arr[ok] = name
    r2[ok] = r2_o[ok]
    eps_out[ok] = e_o[ok]
    n_burrs[ok] = nb_o[ok]
    iterations[~ok] = 0
    pvalue[ok] = 1.0
    for i in np.flatnonzero(ok & (lg_o > 0)).tolist():
        e, sigma = float(e_o[i]), float(sg_o[i])
        if sigma > 0:
            p0 = 0.5 * math.erfc(e / (sigma * sqrt2))
        else:
            p0 = 0.0 if e > 0 else 0.5
        pv = pvalue_of(int(lg_o[i]), nv_list[i], p0)
        pvalue[i] = pv
        present[i] = pv < alpha
    messages = [msg for msg in messages if msg is not None]
    arrays = {"profile": np.asarray(scan.ids, dtype=np.int64), "inlier": inlier, "burr": burr,
              "distance_mm": distance, "model": model_arr, "r2": r2, "eps_mm": eps_out,
              "iterations": iterations, "burr_present": present, "pvalue": pvalue,
              "n_burrs": n_burrs}
    return arrays, messages
