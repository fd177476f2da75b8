"""One profile in, the full result out: model, robust fit, burrs, cutter path (Fig. 1, S130-S160).

:func:`process_profile` runs, for one laser line:

1. the model: a named family, or ``"auto"``: :func:`deburr_lab.selection.select_model` on the
   valid points picks the family (least-squares fits of the candidates in ``models.ORDER``, lowest
   order first, stopping at the first adequate one; when none is adequate, the one with the lowest
   BIC), then RANSAC fits that family: ``auto`` costs the selection plus one RANSAC run;
2. the robust fit: :func:`deburr_lab.ransac.ransac` (``"corner"``: :func:`deburr_lab.ransac.fit_corner`,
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

import math
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.errors import DataError

__all__ = ["ProfileResult", "ProfileFailure", "process_profile", "process_scan", "profile_seeds",
           "JSON_KEYS", "MODEL_NAMES", "check_model_name"]

#: Keys of the per-profile JSON, in output order (the command line's contract).
JSON_KEYS = ("model", "params", "r2", "eps_mm", "n_points", "n_valid", "iterations", "inlier",
             "burr", "distance_mm", "burrs", "corner", "toolpath", "burr_present", "pvalue")

#: Model names the pipeline accepts.
MODEL_NAMES = ("line", "poly1", "poly2", "poly3", "poly4", "poly5", "poly6", "circle", "ellipse",
               "superellipse", "corner", "auto")

# The model selector's residual tests need at least this many points.
AUTO_MIN_POINTS = 12

# Output rounding: coordinates and distances to 1 nm (6 decimals of mm) - far below any sensor's
# noise, and it makes the JSON byte-stable across platforms; parameters keep 12 significant digits
# (polynomial coefficients of high order are tiny); p-values keep 6 significant digits.
_MM_DIGITS = 6


def _mm(v):
    v = float(v)
    return round(v, _MM_DIGITS) if math.isfinite(v) else None


def _sig(v, digits):
    v = float(v)
    return float(f"{v:.{digits}g}") if math.isfinite(v) else None


def check_model_name(model, source=None):
    """Lower-cased model name, or DataError naming the known ones."""
    name = str(model).lower()
    if name not in MODEL_NAMES:
        raise DataError(source, f"unknown model {model!r}; choose from {', '.join(MODEL_NAMES)}")
    return name


@dataclass(frozen=True, repr=False)
class ProfileResult:
    """Everything the pipeline found on one profile.

    Attributes
    ----------
    model_name : str
        The family used (the selected one for ``model="auto"``).
    model : CurveModel
        The fitted nominal boundary.
    fit : RansacResult or CornerResult
        The robust fit (``iterations``, ``threshold``...). ``model`` may differ from ``fit.model``
        for the numpy-path families: the pipeline polishes it by least squares on the consensus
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

    model_name: str
    model: object
    fit: object
    inlier: np.ndarray
    r2: float
    burrs: object
    toolpath: object
    corner: tuple | None
    n_points: int
    n_valid: int
    sensor: tuple
    requested: str
    selection: object = field(default=None)
    profile_id: int | None = None
    source: str | None = None

    @property
    def iterations(self):
        return int(getattr(self.fit, "iterations", 0))

    @property
    def burr_present(self):
        return bool(self.burrs.test.burr_present)

    def __repr__(self):
        return (f"ProfileResult(model={self.model_name!r}, n_valid={self.n_valid}/{self.n_points}, "
                f"r2={self.r2:.6f}, eps={self.burrs.eps:.4g}, burrs={len(self.burrs.segments)}, "
                f"burr_present={self.burr_present}, pvalue={self.burrs.test.pvalue:.3g}, "
                f"poses={len(self.toolpath)})")

    def to_json_dict(self):
        """The command line's per-profile JSON object (keys :data:`JSON_KEYS`, deterministic floats)."""
        b = self.burrs
        return {
            "model": self.model_name,
            "params": {k: _sig(v, 12) for k, v in self.model.params.items()},
            "r2": _mm(self.r2),
            "eps_mm": _mm(b.eps),
            "n_points": int(self.n_points),
            "n_valid": int(self.n_valid),
            "iterations": self.iterations,
            "inlier": self.inlier.astype(int).tolist(),
            "burr": b.mask.astype(int).tolist(),
            "distance_mm": [_mm(v) for v in b.distance],
            "burrs": [{k: _mm(v) for k, v in s.to_dict().items()} for s in b.segments],
            "corner": None if self.corner is None else [_mm(v) for v in self.corner],
            "toolpath": self.toolpath.to_list(_MM_DIGITS),
            "burr_present": bool(b.test.burr_present),
            "pvalue": _sig(b.test.pvalue, 6),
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

    def to_json_dict(self):
        """Same keys as :meth:`ProfileResult.to_json_dict` (empty/null values) plus ``error``."""
        m = int(self.n_points)
        return {"model": None, "params": {}, "r2": None, "eps_mm": None, "n_points": m,
                "n_valid": int(self.n_valid), "iterations": 0, "inlier": [0] * m, "burr": [0] * m,
                "distance_mm": [None] * m, "burrs": [], "corner": None, "toolpath": [],
                "burr_present": False, "pvalue": None, "error": self.message}

    to_dict = to_json_dict


def _r_squared(points, model, inliers):
    """The paper's ``1 - SS_res / SS_tot`` on the inliers (orthogonal residuals, observed z)."""
    from deburr_lab.selection import r_squared

    # (np.take on row indices: numpy's 2-D boolean indexing costs ~5x more, same rows)
    pts = (np.take(points, np.flatnonzero(inliers), axis=0)
           if inliers is not None and inliers.any() else points)
    return float(r_squared(np.asarray(model.residuals(pts), dtype=float), pts[:, 1]))


#: Candidates for ``model="auto"``: :data:`deburr_lab.models.ORDER` with the two-line corner
#: (4 parameters) after the cubic, so a processed edge is recognised as such.
AUTO_CANDIDATES = ("line", "poly2", "circle", "poly3", "corner", "poly4", "ellipse", "poly5",
                   "poly6", "superellipse")
#: The flexible family whose RANSAC inliers the selection is run on (burrs, clutter and spikes
#: would otherwise fail every candidate's residual tests).
AUTO_PREFILTER = "poly6"


def _select_family(points, source, threshold=None, probability=0.99, rng=None):
    """Pick the family for ``model="auto"``: select on the consensus set of a flexible robust fit.

    Run on the raw points, the selector sees the burrs as structure in the residuals and rejects
    every candidate (then it also pays for the superellipse). A RANSAC fit of a sixth-order
    polynomial first removes burrs, clutter and spikes; the selector then judges the candidates
    on what is left. Cost: one compiled RANSAC run plus the selection (tens of ms).
    """
    try:
        from deburr_lab import ransac as ransac_mod
        from deburr_lab.selection import estimate_noise, select_model
    except ImportError as err:
        raise DataError(source, f"model 'auto' needs deburr_lab.selection ({err})") from None
    # A sharp edge is no polynomial: the sixth-order consensus then holds one face only, so the
    # two-line corner is tried as a second prefilter and the larger consensus set wins.
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    best = None
    for fit in (ransac_mod.ransac(points, AUTO_PREFILTER, threshold=threshold,
                                  probability=probability, rng=gen),
                ransac_mod.fit_corner(points, threshold=threshold, probability=probability,
                                      rng=gen)):
        inliers = getattr(fit, "inliers", None)
        if not fit or inliers is None:
            continue
        inliers = np.asarray(inliers, dtype=bool)
        if best is None or np.count_nonzero(inliers) > np.count_nonzero(best):
            best = inliers
    pts = points
    if best is not None and int(np.count_nonzero(best)) >= AUTO_MIN_POINTS:
        pts = points[best]
    selection = select_model(pts, candidates=AUTO_CANDIDATES, noise=estimate_noise(points))
    name = getattr(selection, "name", None) or getattr(getattr(selection, "model", None), "name", None)
    if not name:
        raise DataError(source, "model selection found no adequate model")
    return name, selection


def _fit(points, name, threshold, probability, rng, tracker, source):
    from deburr_lab import ransac as ransac_mod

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
    if name in _KERNEL_MODELS:
        # The compiled kernel already ends with a least-squares local optimisation on its
        # inliers: its model and mask are final (what deburr_lab.fastscan reproduces).
        return fit, model, np.asarray(fit.inliers, dtype=bool)
    return (fit, *_polish(points, model, fit))


#: Families fitted by the compiled RANSAC kernel (refine on): no extra least-squares polish.
_KERNEL_MODELS = ("line", "poly1", "poly2", "poly3", "poly4", "poly5", "poly6", "circle")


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
    from deburr_lab import burrs as burrs_mod
    from deburr_lab import toolpath as toolpath_mod
    from deburr_lab.models import get_model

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
        name, selection = _select_family(points, source, threshold, probability, rng)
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
                         r2=_r_squared(points, fitted, inl_valid), burrs=burr, toolpath=path,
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
    progress : bool or None, optional
        tqdm progress bar on stderr (None: only on a terminal and for more than 20 profiles).
    source : str, optional
        File name for messages (default ``scan.source``).
    **kwargs
        Passed to :func:`process_profile` (eps, sensor, tool_radius, threshold, ...).

    Yields
    ------
    ProfileResult or ProfileFailure
        A profile that cannot be processed yields a :class:`ProfileFailure` with the reason.
    """
    from tqdm import tqdm

    source = scan.source if source is None else source
    requested = check_model_name(model, source)
    n = len(scan)
    seeds = profile_seeds(rng, n).tolist()
    trackers = {} if track else None
    disable = (not progress) if progress is not None else (None if n > 20 else True)
    with tqdm(total=n, disable=disable, unit="profile", leave=False) as bar:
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
