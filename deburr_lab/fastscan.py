"""The scan's NPZ arrays without the per-profile objects: the fast path of ``scan --npz``.

:func:`scan_arrays` gives exactly what ``cli._scan_arrays(scan, list(pipeline.process_scan(...)))``
gives for the compiled model families (``line``, ``poly1``..``poly6``, ``circle``), at a fraction
of the cost: per profile, one compiled call gathers the valid points, the tracked RANSAC fit calls
:func:`deburr_lab._ransac_kernels.run` directly (the logic of :meth:`deburr_lab.ransac.Tracker.fit`:
warm start from the previous model, accepted when it keeps >= 0.8 x the previous inlier ratio,
else a cold start and the better score wins; the first successful cold fit's automatic threshold
is kept), and one compiled call (:func:`deburr_lab._fastscan_kernels.finish`) computes the
oriented distances, epsilon, burr chains, p-value inputs and r2 straight into the output rows.
No model objects, results or Generators are made per profile; the cutter path (not part of the
NPZ) is not computed. The fits are sequential (each starts from the previous model); on scans of
:data:`THREAD_MIN_PROFILES` or more, the burr step of each batch of :data:`BATCH` fitted profiles
runs in a second thread while the next batch is fitted (compiled calls release the GIL; each
profile writes only its own rows, so the result does not depend on the timing).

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

__all__ = ["scan_arrays", "FAST_MODELS"]

#: Model names with a fast path.
FAST_MODELS = ("line", "poly1", "poly2", "poly3", "poly4", "poly5", "poly6", "circle")

# The pipeline's Tracker: warm result accepted at >= ACCEPT x the previous inlier ratio.
ACCEPT = 0.8
# Profiles per batch handed to the burr thread, and the smallest scan that starts the thread.
BATCH = 16
THREAD_MIN_PROFILES = 48
_LINE, _POLY, _CIRCLE = 0, 1, 2


def _family(name):
    if name == "line":
        return _LINE, 1, 2
    if name == "circle":
        return _CIRCLE, 0, 3
    deg = int(name[4:])
    return _POLY, deg, deg + 1


def _line_canonical(phi, rho):
    # models._line_canonical (a Line's constructor), operation by operation
    nx, nz = math.cos(phi), math.sin(phi)
    if abs(nz) <= 1e-15:
        return (0.0, rho) if nx > 0 else (0.0, -rho)
    if nz < 0:
        phi, rho = phi + math.pi, -rho
    return math.atan2(math.sin(phi), math.cos(phi)), rho


def _from_kernel(family, deg, w):
    """Kernel output ``w`` -> (prm for ``finish``, init for the next warm start), as
    ``ransac._build_model`` then ``ransac._kernel_vector`` give them: the residuals are the
    model's (a line's canonical ``phi``), the warm start is the kernel's own vector."""
    if family == _LINE:
        phi, rho = _line_canonical(math.atan2(float(w[1]), float(w[0])), float(w[2]))
        return np.array([math.cos(phi), math.sin(phi), rho]), w[:3]
    if family == _CIRCLE:
        return w[:3], w[:3]
    init = w[: deg + 2]
    prm = np.empty(deg + 3)
    prm[: deg + 2] = init
    prm[deg + 2] = 1.0
    return prm, init


def _from_model(family, deg, model, ransac_mod):
    """A fitted model object (from ``ransac.ransac``) -> (prm, init)."""
    init = ransac_mod._kernel_vector(family, deg, model)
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
    from deburr_lab.cli import _scan_arrays
    from deburr_lab.pipeline import process_scan

    results = list(process_scan(scan, model=model, rng=rng, eps=eps, sensor=sensor,
                                threshold=threshold, probability=probability, source=source,
                                progress=False))
    messages = [r.message for r in results if not hasattr(r, "burrs")]
    return _scan_arrays(scan, results), messages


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
    """The ``scan --npz`` arrays of a scan: ``cli._scan_arrays(scan, list(process_scan(...)))``.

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
        ``cli._scan_arrays``). A profile that cannot be processed keeps the empty values.
    """
    return _scan(scan, model, eps=eps, sensor=sensor, threshold=threshold,
                 probability=probability, rng=rng)[0]


def _scan(scan, model, *, eps="auto", sensor=None, threshold=None, probability=0.99, rng=None,
          source=None):
    """``(arrays, failure messages)``: :func:`scan_arrays` plus why profiles failed (in order)."""
    opts = _fast_options(model, eps, sensor, threshold, probability)
    if opts is None:
        return _reference(scan, model, eps, sensor, threshold, probability, rng, source)
    from deburr_lab import _fastscan_kernels as FK
    from deburr_lab import _ransac_kernels as RK
    from deburr_lab import burrs as burrs_mod
    from deburr_lab import models as models_mod
    from deburr_lab import ransac as ransac_mod
    from deburr_lab.pipeline import profile_seeds

    sensor, eps_value = opts
    name = model.lower()
    family, deg, ns = _family(name)
    need = max(2 * ns, 5)
    spread = family == _POLY
    log1mp = math.log1p(-probability)
    # ransac()'s defaults, as Tracker.fit uses them
    max_trials = int((getattr(ransac_mod.ransac, "__kwdefaults__", None) or {}).get(
        "max_trials", 10_000))
    lo_steps = int(getattr(ransac_mod, "LO_STEPS", 3))
    thr = None if threshold is None else float(threshold)
    eps_auto = eps_value is None
    eps_user = 0.0 if eps_auto else eps_value
    has_sensor = sensor is not None
    sx, sz = sensor if has_sensor else (0.0, 0.0)
    # detect_burrs' defaults (what the pipeline uses)
    bkw = burrs_mod.detect_burrs.__kwdefaults__
    k_eps, precision = float(bkw["k"]), float(bkw["sensor_precision"])
    min_points, max_gap, alpha = int(bkw["min_points"]), int(bkw["max_gap"]), bkw["alpha"]
    mad = float(burrs_mod.MAD_TO_SIGMA)
    iters_foot, xtol = int(models_mod.FOOT_NEWTON_ITER), float(models_mod.FOOT_XTOL)
    pvalue_of = burrs_mod.longest_run_pvalue
    sqrt2 = math.sqrt(2.0)
    run, finish, gather = RK.run, FK.finish, FK.gather
    no_init = np.zeros(1)

    X = np.ascontiguousarray(scan.x, dtype=np.float64)
    Z = np.ascontiguousarray(scan.z, dtype=np.float64)
    V = np.ascontiguousarray(scan.valid, dtype=np.bool_)
    counts = [int(c) for c in scan.counts]
    n, m = Z.shape
    inlier = np.zeros((n, m), dtype=bool)
    burr = np.zeros((n, m), dtype=bool)
    distance = np.full((n, m), np.nan)
    model_arr = np.full(n, "", dtype="<U12")
    r2, eps_out, pvalue = (np.full(n, np.nan) for _ in range(3))
    iterations = np.zeros(n, dtype=np.int64)
    present = np.zeros(n, dtype=bool)
    n_burrs = np.zeros(n, dtype=np.int64)
    masks = (np.empty(m, dtype=np.bool_), np.empty(m, dtype=np.bool_))
    seeds = profile_seeds(rng, n).tolist()
    messages = [None] * n

    def finish_batch(buf, items):
        """Burrs, distances and r2 of a batch of fitted profiles (one compiled call each)."""
        Pb, rowsb, maskb = buf
        for slot, (i, nv, prm, sx, sz, its) in enumerate(items):
            status, e, sigma, longest, nb, rr = finish(
                family, deg, prm, Pb[slot], nv, rowsb[slot], maskb[slot, :nv], sx, sz, eps_auto,
                eps_user, k_eps, precision, mad, max_gap, min_points, iters_foot, xtol,
                inlier[i], burr[i], distance[i])
            if status != FK.OK:
                messages[i] = (f"sensor {(float(sx), float(sz))} lies on the fitted boundary: "
                               "its side is undefined")
                continue
            if longest:
                if sigma > 0:
                    p0 = 0.5 * math.erfc(e / (sigma * sqrt2))
                else:
                    p0 = 0.0 if e > 0 else 0.5
                pv = pvalue_of(longest, nv, p0)
                present[i] = pv < alpha
            else:
                pv = 1.0
            model_arr[i] = name
            r2[i] = rr
            eps_out[i] = e
            pvalue[i] = pv
            iterations[i] = its
            n_burrs[i] = nb

    # The fits are sequential (each starts from the previous model); the burr step of a batch
    # of fitted profiles runs in a second thread while the next batch is fitted (both are
    # compiled calls that release the GIL). Results do not depend on the timing: every
    # profile's outputs go to its own rows.
    batch = BATCH
    threaded = n >= THREAD_MIN_PROFILES
    bufs = [(np.empty((batch, m, 2)), np.empty((batch, m), dtype=np.int64),
             np.empty((batch, m), dtype=np.bool_)) for _ in range(2 if threaded else 1)]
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
                        finish_batch(*job)
                except BaseException as exc:    # re-raised by the fitting thread
                    failed.append(exc)
                free.put(job[0])

        thread = threading.Thread(target=worker, name="fastscan-burrs", daemon=True)
        thread.start()

        def flush(buf, items):
            work.put((buf, items))
            if failed:
                raise failed[0]
            return free.get()
    else:
        def flush(buf, items):
            finish_batch(buf, items)
            return buf

    buf = bufs[0] if not threaded else free.get()
    items = []
    # Tracker state: the last good model (init vector for the kernel) and its inlier ratio.
    have_model = False
    init = no_init
    ratio = None
    try:
        for i in range(n):
            k = counts[i]
            if k == 0:
                messages[i] = "the profile has no points"
                continue
            slot = len(items)
            P = buf[0][slot]
            nv, dsx, dsz = gather(X, Z, V, i, k, P, buf[1][slot])
            if nv == 0:
                messages[i] = f"all {k} points are dropouts"
                continue
            if nv < need:
                messages[i] = f"only {nv} valid points: model {name!r} needs at least {need}"
                continue
            pts = P[:nv]
            seed = seeds[i]
            # --- Tracker.fit ---
            warm = None     # (w or result, mask, iterations, score, n_inliers)
            accepted = False
            if have_model:
                mk = masks[0][:nv]
                status, w, it, _t, cost, n_inl, n_deg, _r = run(
                    family, pts, deg, thr, log1mp, max_trials, True, True, seed, spread, init,
                    True, lo_steps, mk)
                if math.isfinite(cost) and not (n_inl == 0 and n_deg >= it) and n_inl >= need:
                    warm = (w, mk, it, float(cost), n_inl)
                    accepted = ratio is None or n_inl / nv >= ACCEPT * ratio
            from_kernel = True
            if accepted:
                best = warm
            else:
                reason = None
                cold = None
                if thr is None:
                    res = ransac_mod.ransac(pts, name, threshold=None, probability=probability,
                                            rng=seed)
                    if res:
                        cold = (res, res.inliers, res.iterations, res.score, res.n_inliers)
                    else:
                        reason = res.reason
                else:
                    mk = masks[1][:nv]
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
                    continue
            if from_kernel:
                best_prm, init = _from_kernel(family, deg, best[0])
            else:
                best_prm, init = _from_model(family, deg, best[0].model, ransac_mod)
            ratio = best[4] / nv
            have_model = True
            buf[2][slot, :nv] = best[1]
            if has_sensor:
                items.append((i, nv, best_prm, sx, sz, best[2]))
            else:
                items.append((i, nv, best_prm, dsx, dsz, best[2]))
            if len(items) == batch:
                buf = flush(buf, items)
                items = []
        if items:
            buf = flush(buf, items)
    finally:
        if threaded:
            work.put(None)
            thread.join()
    if threaded and failed:
        raise failed[0]
    messages = [msg for msg in messages if msg is not None]
    arrays = {"profile": np.asarray(scan.ids, dtype=np.int64), "inlier": inlier, "burr": burr,
              "distance_mm": distance, "model": model_arr, "r2": r2, "eps_mm": eps_out,
              "iterations": iterations, "burr_present": present, "pvalue": pvalue,
              "n_burrs": n_burrs}
    return arrays, messages
