"""One profile in, the full result out: model, robust fit, burrs, cutter path (Fig. 1, S130-S160).

:func:`process_profile` runs, for one laser line:

1. the model: a named family, or ``"auto"``: :func:`deburr_lab.selection.select_model` on the
   valid points picks the family (least-squares fits of the candidates in ``models.ORDER``, lowest
   order first, stopping at the first adequate one; when none is adequate, the one with the lowest
   BIC), then RANSAC fits that family: ``auto`` costs the selection plus one RANSAC run;
2. the robust fit: :func:`deburr_lab.fit.ransac` (``"corner"``: :func:`deburr_lab.fit.fit_corner`,
   the paper's two sequential line fits); families on the numpy path (corner, ellipse,
   superellipse) then get a least-squares polish on the consensus set, the compiled families
   (line, poly1..poly6, circle) keep the kernel's model (its loop ends with that refit);
3. burrs: :func:`deburr_lab.burrs.detect_burrs` (oriented sign test, epsilon, segments, p-value);
4. the cutter path: :func:`deburr_lab.toolpath.cutter_path` (flank placement over the burr
   segments plus a lead of 1 mm).

:meth:`ProfileResult.to_json_dict` is exactly the command line's per-profile JSON.
:func:`process_scan` runs every profile of a scan, tracking the model from profile to profile.
"""
from __future__ import annotations

import numpy as np

from deburr_lab import burrs as burrs_mod
from deburr_lab import fit as ransac_mod
from deburr_lab import toolpath as toolpath_mod
from deburr_lab.engine.auto import AUTO_MIN_POINTS, select_family
from deburr_lab.engine.results import ProfileFailure, ProfileResult
from deburr_lab.errors import DataError
from deburr_lab.models import get_model
from deburr_lab.progress import progress_bar
from deburr_lab.selection.residuals import r_squared

__all__ = ['process_profile', 'process_scan', 'profile_seeds', 'MODEL_NAMES', 'check_model_name']


#: Model names the pipeline accepts.
MODEL_NAMES = ("line", "poly1", "poly2", "poly3", "poly4", "poly5", "poly6", "circle", "ellipse",
               "superellipse", "corner", "auto")

def check_model_name(model, source=None):
    """Lower-cased model name, or DataError naming the known ones."""
    name = str(model).lower()
    if name not in MODEL_NAMES:
        raise DataError(source, f"unknown model {model!r}; choose from {', '.join(MODEL_NAMES)}")
    return name

def fit_r_squared(points, model, inliers):
    """The paper's ``1 - SS_res / SS_tot`` on the inliers (orthogonal residuals, observed z)."""

    # (np.take on row indices: numpy's 2-D boolean indexing costs ~5x more, same rows)
    pts = (np.take(points, np.flatnonzero(inliers), axis=0)
           if inliers is not None and inliers.any() else points)
    return float(r_squared(np.asarray(model.residuals(pts), dtype=float), pts[:, 1]))

def _fit(points, name, threshold, probability, rng, tracker, source):

    if isinstance(tracker, dict):      # process_scan: one tracker per family (model="auto")
        if name not in tracker:
            tracker[name] = ransac_mod.Tracker(name, threshold=threshold, probability=probability)
        tracker = tracker[name]
    if name == "corner":
        fit = ransac_mod.fit_corner(points, threshold=threshold, probability=probability, rng=rng)
        if tracker is not None and hasattr(tracker, "update"):
            tracker.update(fit)
    elif tracker is not None and getattr(tracker, "family", None) in (None, name):
        tracker.family = name
        fit = tracker.fit(points, rng=rng)
    else:
        fit = ransac_mod.ransac(points, name, threshold=threshold, probability=probability, rng=rng)
    model = getattr(fit, "model", None)
    if not fit or model is None:
        reason = getattr(fit, "reason", None) or "no model found"
        raise DataError(source, f"{name} fit failed: {reason}")
    if name in KERNEL_MODELS:
        # The compiled kernel already ends with a least-squares local optimisation on its
        # inliers: its model and mask are final (what deburr_lab.fastscan reproduces).
        return fit, model, np.asarray(fit.inliers, dtype=bool)
    return (fit, *_polish(points, model, fit))

#: Families fitted by the compiled RANSAC kernel (refine on): no extra least-squares polish.
KERNEL_MODELS = ("line", "poly1", "poly2", "poly3", "poly4", "poly5", "poly6", "circle")

def _polish(points, model, fit, rounds=2):
    """Least-squares refit on the consensus set, kept only when it lowers the MSAC cost.

    A model from a minimal sample (or a refit on a consensus set that missed points) can sit a
    fraction of the noise off the surface; near a corner's vertex that is enough to push runs of
    noise points above epsilon. One or two refits on the inliers fix it at the cost of a
    least-squares fit each.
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
    need = max(2 * int(type(model).min_samples), 5)
    for _ in range(rounds):
        if np.count_nonzero(inliers) < need:
            break
        candidate = type(model).from_estimate(np.take(points, np.flatnonzero(inliers), axis=0))
        if not candidate:
            break
        c, new_inliers = cost(candidate)
        if not c < best_cost:
            break
        model, best_cost, inliers = candidate, c, new_inliers
    return model, inliers

def process_profile(x, z, valid=None, *, source=None, **kwargs):
    """Fit, detect burrs and place the cutter on one profile.

    Parameters
    ----------
    x, z : (M,) array
        Profile rows, mm (z NaN at dropouts).
    valid : (M,) bool, optional
        Rows with a measurement (default: finite z).
    model : str, optional
        ``"line"`` (default), ``"poly1"``..``"poly6"``, ``"circle"``, ``"ellipse"``,
        ``"superellipse"``, ``"corner"`` or ``"auto"``.
    eps : float or "auto", optional
        Allowable boundary error, mm (:func:`deburr_lab.burrs.auto_epsilon`).
    sensor : (2,) array_like, optional
        Sensor position ``(x, z)``; default above the profile.
    tool_radius : float, optional
        Cutter radius, mm (default 3).
    threshold, probability : optional
        RANSAC inlier distance (None: automatic) and success probability (0.99).
    rng : {numpy.random.Generator, int}, optional
    tracker : ransac.Tracker or dict, optional
        Carries the previous profile's model (tracking along a scan: :meth:`ransac.Tracker.fit`
        tries it first and falls back to a cold start when the section changed). A dict maps
        family names to trackers and is filled as needed (what :func:`process_scan` passes).
    source : str, optional
        File name, used in error messages.
    step, lead, mode, whole : optional
        Cutter path options (:func:`deburr_lab.toolpath.cutter_path`; 0.1 mm, 1 mm, "flank", False).
    profile_id : int, optional

    Returns
    -------
    ProfileResult

    Raises
    ------
    DataError
        Mismatched arrays, all dropouts, fewer valid points than the model needs, unknown model,
        failed fit; always naming ``source``.
    """
    try:
        return _process_profile(x, z, valid, source=source, **kwargs)
    except DataError as err:
        if err.path is None and source is not None:
            raise DataError(source, err.message) from None
        raise

def _process_profile(x, z, valid=None, *, model="line", eps="auto", sensor=None, tool_radius=3.0,
                    threshold=None, probability=0.99, rng=None, tracker=None, source=None,
                    step=0.1, lead=1.0, mode="flank", whole=False, profile_id=None):

    requested = check_model_name(model, source)
    x = np.asarray(x, dtype=float).ravel()
    z = np.asarray(z, dtype=float).ravel()
    if x.shape != z.shape:
        raise DataError(source, f"x and z differ in length ({x.size} and {z.size})")
    valid = np.ones(x.shape, dtype=bool) if valid is None else np.asarray(valid, dtype=bool).ravel()
    if valid.shape != x.shape:
        raise DataError(source, f"valid has {valid.size} rows, x has {x.size}")
    valid = valid & np.isfinite(x) & np.isfinite(z)
    n_points, n_valid = int(x.size), int(valid.sum())
    if n_points == 0:
        raise DataError(source, "the profile has no points")
    if n_valid == 0:
        raise DataError(source, f"all {n_points} points are dropouts")
    points = np.column_stack([x[valid], z[valid]])
    if not (isinstance(tool_radius, (int, float)) and tool_radius > 0):
        raise DataError(source, f"tool radius must be > 0 mm, got {tool_radius!r}")

    selection = None
    if requested == "auto":
        if n_valid < AUTO_MIN_POINTS:
            raise DataError(source, f"only {n_valid} valid points: model 'auto' needs at least "
                                    f"{AUTO_MIN_POINTS}")
        name, selection = select_family(points, source, threshold, probability, rng)
    else:
        name = requested
    cls = get_model(name)
    need = max(int(cls.min_samples) * 2, 5)   # RANSAC's default minimum inlier count
    if n_valid < need:
        raise DataError(source, f"only {n_valid} valid points: model {name!r} needs at least {need}")

    fit, fitted, inl_valid = _fit(points, name, threshold, probability, rng, tracker, source)

    inlier = np.zeros(n_points, dtype=bool)
    inlier[np.flatnonzero(valid)] = inl_valid
    sensor = burrs_mod.default_sensor(points) if sensor is None else tuple(
        float(v) for v in np.ravel(sensor))
    burr = burrs_mod.detect_burrs(x, z, valid, fitted, eps=eps, sensor=sensor, inliers=inl_valid)
    path = toolpath_mod.cutter_path(
        fitted, sensor=sensor, radius=float(tool_radius), step=step, mode=mode,
        x_ranges=[(s.x_start, s.x_end) for s in burr.segments], lead=lead, whole=whole,
        points=points)
    corner = None
    if name == "corner":
        p = fitted.params
        corner = (float(p["xc"]), float(p["zc"]))
    return ProfileResult(model_name=name, model=fitted, fit=fit, inlier=inlier,
                         r2=fit_r_squared(points, fitted, inl_valid), burrs=burr, toolpath=path,
                         corner=corner, n_points=n_points, n_valid=n_valid, sensor=sensor,
                         requested=requested, selection=selection, profile_id=profile_id,
                         source=source)

def profile_seeds(rng, n):
    """``(n,)`` int64 seeds of a scan's profiles: ``np.random.default_rng(rng).integers(0, 2**32,
    size=n)`` (one draw for the whole scan; a Generator per profile costs ~26 us)."""
    return np.random.default_rng(rng).integers(0, 2**32, size=int(n))

def process_scan(scan, *, model="line", rng=None, track=True, progress=None, source=None, **kwargs):
    """Run :func:`process_profile` on every profile of a scan, in order.

    Parameters
    ----------
    scan : io.Scan
    model : str, optional
        As for :func:`process_profile` (``"auto"`` selects per profile).
    rng : {numpy.random.Generator, int}, optional
        Profile ``i`` gets the int seed :func:`profile_seeds` ``(rng, len(scan))[i]`` (one
        vectorised draw ``np.random.default_rng(rng).integers(0, 2**32, size=n)``; an int seeds
        the compiled sampler directly, so its warm and cold fits use the same seed).
    track : bool, optional
        Track the model from profile to profile (one :class:`ransac.Tracker` per family).
    progress : bool, None or deburr_lab.progress.Reporter, optional
        Progress on stderr (:func:`deburr_lab.progress.progress_bar`; None: a tqdm bar only on a
        terminal and for more than 20 profiles).
    source : str, optional
        File name for messages (default ``scan.source``).
    **kwargs
        Passed to :func:`process_profile` (eps, sensor, tool_radius, threshold, ...).

    Yields
    ------
    ProfileResult or ProfileFailure
        A profile that cannot be processed yields a :class:`ProfileFailure` with the reason.
    """
    source = scan.source if source is None else source
    requested = check_model_name(model, source)
    n = len(scan)
    seeds = profile_seeds(rng, n).tolist()
    trackers = {} if track else None
    with progress_bar(progress, n, unit="profile", min_total=20) as bar:
        for i in range(n):
            prof = scan.profile(i)
            try:
                yield process_profile(prof.x, prof.z, prof.valid, model=requested, rng=seeds[i],
                                      tracker=trackers, source=source, profile_id=int(prof.id),
                                      **kwargs)
            except DataError as err:
                yield ProfileFailure(message=err.message, n_points=prof.n_points,
                                     n_valid=prof.n_valid, profile_id=int(prof.id),
                                     requested=requested)
            bar.update(1)
