"""The engine: a batch of profiles through every stage, each stage once, for every family.

:func:`run` takes a :class:`~deburr_lab.engine.batch.Batch` (a scan, a plan region's rows of a
scan, a sweep, one profile) and returns a :class:`~deburr_lab.engine.results.ScanResult`:

1. the family of each profile: the one asked for, or ``"auto"``:
   :func:`deburr_lab.engine.auto.select_family` per profile; profiles that cannot be fitted (no
   points, too few) get their reason here; with ``"auto"``, a profile whose selected family does
   not fit takes the next candidate (it is never dropped because one candidate failed);
2. the fit, family by family, each profile in order, tracked (the backend of the family, chosen
   by :func:`~deburr_lab.engine.backends.backend_for` from the model's capabilities);
3. the side of the sensor and the oriented distances (the backend);
4. epsilon, the burr chains, segments and test of every fitted profile at once
   (:func:`deburr_lab.burrs.find_burrs`), the segments' areas from the backend's foot points;
5. r2 (the backend) and the rows of the ``(N, M)`` outputs, when first read.

The cutter path (:func:`deburr_lab.toolpath.cutter_path`) is placed per profile when asked for
(``ScanResult.toolpath_of``, the JSON, ``ProfileResult.toolpath``): the NPZ does not carry it.
"""
from __future__ import annotations

import numpy as np

from deburr_lab.burrs import find_burrs, second_levels, segment_areas
import deburr_lab.engine._kernels as K
from deburr_lab.engine.auto import AUTO_MIN_POINTS, AUTO_PREFILTER, select_family
from deburr_lab.engine.backends import FitState, backend_for, min_points_for
from deburr_lab.engine.options import Options, check_model_name
from deburr_lab.engine.results import ScanResult
from deburr_lab.errors import DataError
from deburr_lab.fit.threshold import local_noise_scales
from deburr_lab.models import AUTO, MODELS, get_model
from deburr_lab.progress import progress_bar
from deburr_lab.seeds import Seeds, profile_seeds

__all__ = ["run"]

# An automatic epsilon follows the noise along each profile (burrs.find_burrs' local_scale,
# fit.threshold.local_noise_scales of the residuals relative to their median): on the independent world generator
# (shiny bands of 3-5x, slope-dependent noise; seed 1313, 10 clean + 8 planted profiles per
# family) clean profiles with a false segment went from 5/8/8/6 of 10 (line, poly4, circle,
# corner) to 0/0/2/1, precision from 27/38, 23/69, 24/47, 22/83 to 27/28, 19/19, 24/24, 18/21,
# recall 16/16, 12/12, 16/16, 15/15 -> 16/16, 12/12, 16/16, 14/15; synthetic unchanged (0 false,
# recall 64/64). The scale is read from ALL residuals, not the inliers': a stale or tight
# threshold truncates the inliers of a shiny band (from the inliers: 4/2/6/2 of 10 false).
LOCAL_EPSILON = True


def run(batch, model="line", *, options=None, seeds=None, track=True, tracker=None,
        progress=None):
    """Every stage of the engine on a batch of profiles (see the module docstring).

    Parameters
    ----------
    batch : Batch
    model : str
        A family of :data:`deburr_lab.models.MODELS`, or ``"auto"``.
    options : Options, optional
        Epsilon, sensor, threshold, probability, cutter.
    seeds : Seeds, optional
        Per-profile seeds (default: :func:`profile_seeds` of fresh entropy).
    track : bool
        Start each profile's fit from the previous profile's model of its family.
    tracker : deburr_lab.fit.Tracker, optional
        A tracker carried over from earlier calls (one profile at a time, as a caller that
        fits section by section keeps it); the family's fits go through it.
    progress : bool, None or deburr_lab.progress.Reporter
        Progress over the profiles on stderr (:func:`deburr_lab.progress.progress_bar`; None:
        a tqdm bar only on a terminal and for more than 20 profiles).

    Returns
    -------
    ScanResult
    """
    source = batch.source
    n, m = len(batch), batch.width
    if isinstance(model, str) or not hasattr(model, "__len__"):
        requested = check_model_name(model, source)
    else:
        if len(model) != n:
            raise DataError(source, f"need one model per profile ({n}), got {len(model)}")
        requested = tuple(check_model_name(name, source) for name in model)
        if len(set(requested)) == 1 and n:
            requested = requested[0]
    options = Options() if options is None else options
    seeds = Seeds.ints(profile_seeds(None, n)) if seeds is None else seeds
    with progress_bar(progress, n, unit="profile", min_total=20) as bar:
        state = FitState(n, m)
        names, selections = _families(batch, requested, options, seeds, state, bar)
        backends, members = {}, {}
        for name in dict.fromkeys(x for x in names if x):
            index = np.flatnonzero(names == name)
            backend = backend_for(get_model(name))
            if tracker is not None and getattr(tracker, "family", None) in (None, name):
                backend.tracker = tracker
            if hasattr(backend, "fallback_ok"):
                # "auto" falls back to its next candidate (_fall_back), a family asked for to
                # the fit's own stand-in
                backend.fallback_ok = _asked(requested, n)
            backend.fit(batch, index, options, seeds, state, track=track)
            backends[name], members[name] = backend, index
            if not isinstance(requested, str) or requested != AUTO:
                bar.update(index.size)
        for i in [i for i in selections if not state.ok[i] and names[i]]:
            _fall_back(batch, i, names, selections[i], options, seeds, state, backends, members)
        return _finish(batch, requested, options, state, names, selections, backends, members)


def _asked(requested, n):
    """(N,) bool: the profiles whose family was asked for (not chosen by ``"auto"``)."""
    wanted = requested if isinstance(requested, tuple) else (requested,) * n
    return np.array([w != AUTO for w in wanted], dtype=bool)


def _fall_back(batch, i, names, selection, options, seeds, state, backends, members):
    """``model="auto"``: a profile whose selected family does not fit takes the next candidate
    of its selection (lowest BIC first), then the flexible prefit's family: one candidate that
    fails never drops the profile."""
    tried = {names[i]}
    rows = [r for r in getattr(selection, "table", ()) if r.get("bic") is not None
            and np.isfinite(r["bic"])]
    order = [r["name"] for r in sorted(rows, key=lambda r: r["bic"])] + [AUTO_PREFILTER]
    for name in dict.fromkeys(order):
        if name in tried or name not in MODELS:
            continue
        tried.add(name)
        if batch.n_valid[i] < min_points_for(get_model(name)):
            continue
        backend = backends.get(name)
        if backend is None:
            backend = backends[name] = backend_for(get_model(name))
            members[name] = np.zeros(0, dtype=np.int64)
            if hasattr(backend, "fallback_ok"):
                backend.fallback_ok = np.zeros(len(batch), dtype=bool)    # (auto's own order)
        if backend.fit_one(batch, i, options, seeds, state):
            first = names[i]
            members[first] = members[first][members[first] != i]
            names[i] = name
            members[name] = np.append(members[name], i)
            return


def _families(batch, requested, options, seeds, state, bar):
    """The family of each profile ("" where it cannot be fitted, the reason in ``state``)."""
    n = len(batch)
    names = np.full(n, "", dtype=object)
    selections = {}
    nv, n_points = batch.n_valid, batch.n_points
    for i in np.flatnonzero((n_points == 0) | (nv == 0)).tolist():
        state.fail(i, "the profile has no points" if n_points[i] == 0 else
                   f"all {int(n_points[i])} points are dropouts")
    eligible = (n_points > 0) & (nv > 0)
    wanted = np.array(requested if isinstance(requested, tuple) else [requested] * n,
                      dtype=object)
    auto = wanted == AUTO
    if auto.any():
        few = eligible & auto & (nv < AUTO_MIN_POINTS)
        for i in np.flatnonzero(few).tolist():
            state.fail(i, f"only {int(nv[i])} valid points: model 'auto' needs at least "
                          f"{AUTO_MIN_POINTS}")
        for i in np.flatnonzero(eligible & auto & ~few).tolist():
            try:
                name, selections[i] = select_family(
                    batch.points_of(i), batch.source, options.threshold, options.probability,
                    seeds.rng(i))
            except DataError as err:
                state.fail(i, err.message)
            else:
                names[i] = name
            bar.update(1)
    names[eligible & ~auto] = wanted[eligible & ~auto]
    for name in dict.fromkeys(x for x in names if x):
        need = min_points_for(get_model(name))
        for i in np.flatnonzero((names == name) & (nv < need)).tolist():
            state.fail(i, f"only {int(nv[i])} valid points: model {name!r} needs at least {need}")
            names[i] = ""
    return names, selections


def _finish(batch, requested, options, state, names, selections, backends, members):
    """Stages 3-5: distances, burrs, r2, the rows."""
    n, m = len(batch), batch.width
    sensor = batch.default_sensor.copy() if options.sensor is None else \
        np.tile(np.asarray(options.sensor, dtype=np.float64), (n, 1))
    d = np.empty((n, m))            # (read only in [:n_valid] of a fitted profile)
    xfoot = np.empty((n, m))
    sign = np.zeros(n, dtype=np.int8)
    for name, backend in backends.items():
        index = members[name]
        s, status = backend.distances(batch, index, sensor, d, xfoot, state)
        sign[index] = s[index]
        for i in index[status[index] == K.SENSOR_ON_BOUNDARY].tolist():
            state.fail(i, f"sensor {(float(sensor[i, 0]), float(sensor[i, 1]))} lies on the "
                          "fitted boundary: its side is undefined")
    ok = state.ok.copy()
    nv = np.where(ok, batch.n_valid, 0)

    def local_scale(nv):
        # an automatic epsilon follows the noise along each profile (a shiny band)
        if LOCAL_EPSILON and np.isnan(options.eps_value):
            return local_noise_scales(batch.points[:, :, 0], d, nv, relative=True)
        return None

    found = find_burrs(d, batch.points[:, :, 0], nv, state.flags, options.eps_value,
                       local_scale=local_scale(nv))
    # a second level (a step, a plate) is a face the model does not describe, not a burr over
    # a third of the profile: the profile fails with that reason (issue 13 req. 5)
    levels = second_levels(found, d) if options.levels else {}
    if levels:
        for i, why in levels.items():
            state.fail(i, why)
        ok = state.ok.copy()
        nv = np.where(ok, batch.n_valid, 0)
        found = find_burrs(d, batch.points[:, :, 0], nv, state.flags, options.eps_value,
                           local_scale=local_scale(nv))
    table = found.segments
    family_of = np.full(n, -1)
    for g, name in enumerate(backends):
        family_of[members[name]] = g
    for g, backend in enumerate(backends.values()):
        rows = np.flatnonzero(family_of[table.profile] == g)
        if rows.size:
            _, pairs = table.point_rows(rows)
            segment_areas(table, d, backend.feet(batch, pairs), rows)
    model = np.where(ok, names, "").astype("<U12")
    return ScanResult(batch, requested, options, model,
                      tuple(None if ok[i] else state.reason[i] for i in range(n)), ok,
                      np.where(ok, state.iterations, 0), found, np.where(ok, sign, 0), sensor,
                      d, backends, members, selections,
                      fallback=tuple(f if ok[i] else None for i, f in enumerate(state.fallback)))
